"""Haptic rendering: the virtual wall's realisations and timing, and sampled-data exactness (§6.3).

What makes the exactness comparison exact. The reference is the exact ZOH
recursion ``s_{k+1} = Φ s_k + Γ F_k``. It uses ``scipy.signal.cont2discrete``
of the device (+ hand) plant written out here, and the wall's difference
equations in the thesis's own forms, not the module's minimal realisation.
On the Drake side:

* ``"discrete"``: the plant is ``DiscreteTimeApproximation`` (the same ZOH
  matrices). It is wired straight to the wall's feedthrough output, so it
  samples ``F_k`` itself at ``t_k`` and there is no extra hold. The error is
  round-off.
* ``"continuous"``: the plant is integrated with fixed-step RK5 at
  ``h = T/4``, with the force held by the wall's sampled-output state.
  Between samples ``ẋ = A x + B F_k`` with constant ``F_k``. RK5 then
  reproduces the degree-5 Taylor polynomial of ``exp(A h)``, whose error per
  step is about ``(λ h)⁶/720``. Here ``λ ≤ 16 s⁻¹`` (the hand's
  ``√(kh/M)``), so that is ``(4e-3)⁶/720 ≈ 6e-18`` per step. The stiff
  virtual spring is in the discrete wall and never integrated. At
  ``h = T`` the hand case gives about 2.5e-12, which is why ``T/4`` is used.

The tolerance is 1e-12 relative to each signal's peak over 1 s (1000
samples): a few hundred ulps of accumulated round-off.
"""

import itertools

import numpy as np
import pytest
from pydrake.systems.analysis import DiscreteTimeApproximation, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    Multiplexer,
)
from scipy.signal import cont2discrete

from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
    haptic_energy,
    simulate_haptic,
)
from teleop_drake.diagrams.simulation import SimulationHandles, simulate
from teleop_drake.haptics.device import device_state_space
from teleop_drake.haptics.wall import (
    VirtualWallConfig,
    check_virtual_wall,
    virtual_wall_response,
    wall_difference_equation,
    wall_initial_state,
)
from teleop_drake.systems.manipulators import (
    MakeMasterPlant,
    ManipulatorConfig,
    OperatorConfig,
)
from teleop_drake.systems.sampling import MakeVirtualWall
from teleop_drake.twoport.fourchannel import TransferFunction

CASES = list(
    itertools.product(("position", "velocity"), ("backward_difference", "tustin"))
)
HAND = OperatorConfig(mass=0.5, damping=5.0, stiffness=200.0)  # OperatorConfig defaults


def thesis_h(sampling, method, K, B, T, z):
    """The thesis's H(z) or Hv(z): eqs. (6.5), (6.7), (6.14), (6.16)."""
    zi = 1 / z
    if sampling == "position":
        if method == "backward_difference":
            return K + B * (1 - zi) / T
        return K + 2 * B / T * (1 - zi) / (1 + zi)
    if method == "backward_difference":
        return K * T / (1 - zi) + B
    return T / 2 * K * (1 + zi) / (1 - zi) + B


@pytest.mark.parametrize("sampling, method", CASES)
def test_realisation_is_the_thesis_transfer_function(sampling, method):
    p = VirtualWallConfig(1e4, 20.0, 1e-3, sampling, method)
    z = np.exp(1j * np.linspace(0.1, 3.0, 9))  # unit circle, away from the poles ±1
    # rational identities evaluated in floating point: round-off of |H| ~ 4e4 N/m
    np.testing.assert_allclose(
        virtual_wall_response(p, z),
        thesis_h(sampling, method, 1e4, 20.0, 1e-3, z),
        rtol=1e-12,
    )


@pytest.mark.parametrize("sampling, method", CASES)
def test_held_wall_one_step(sampling, method):
    """EvalUniquePeriodicDiscreteUpdate: F_k from the sample at t_k lands in the held state."""
    p = VirtualWallConfig(1e4, 20.0, 1e-3, sampling, method)
    a, b, c, d = wall_difference_equation(p)
    wall = MakeVirtualWall(p)
    assert not wall.HasAnyDirectFeedthrough(), (
        "the held output must not depend on the input"
    )
    ctx = wall.CreateDefaultContext()
    ctx.SetDiscreteState([0.3e-3, -7.0])  # [w_k, F_{k−1}]
    wall.get_input_port().FixValue(ctx, [1.2e-3, 0.05])
    y = 1.2e-3 if sampling == "position" else 0.05
    np.testing.assert_allclose(
        wall.get_output_port().Eval(ctx), [-7.0], rtol=0
    )  # still F_{k−1}
    new = wall.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    np.testing.assert_allclose(
        new, [a * 0.3e-3 + b * y, c * 0.3e-3 + d * y], rtol=1e-15
    )
    feed = MakeVirtualWall(p, held_output=False)
    assert feed.HasAnyDirectFeedthrough()
    fctx = feed.CreateDefaultContext()
    fctx.SetDiscreteState([0.3e-3])
    feed.get_input_port().FixValue(fctx, [1.2e-3, 0.05])
    np.testing.assert_allclose(
        feed.get_output_port().Eval(fctx), [c * 0.3e-3 + d * y], rtol=1e-15
    )


def test_initial_state_is_consistent():
    """The wall's first estimate equals the device's true value.

    As the docstring of wall_initial_state states.
    """
    x0, v0, T = 2e-3, 0.1, 1e-3
    bd = VirtualWallConfig(1e4, 20.0, T, "position", "backward_difference")
    assert (x0 - wall_initial_state(bd, x0, v0)) / T == pytest.approx(v0, rel=1e-12)
    tu = VirtualWallConfig(1e4, 20.0, T, "position", "tustin")
    assert 2 / T * (x0 - 2 * wall_initial_state(tu, x0, v0)) == pytest.approx(
        v0, rel=1e-12
    )
    vt = VirtualWallConfig(1e4, 20.0, T, "velocity", "tustin")
    assert wall_initial_state(vt, x0, v0) + T / 2 * v0 == pytest.approx(x0, rel=1e-15)
    held = MakeVirtualWall(tu, initial_state=(x0, v0))
    _, f0 = held.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    assert f0 == pytest.approx(
        -(1e4 * x0 + 20.0 * v0), rel=1e-12
    )  # F_0 = −(K x_0 + B d_0)


def test_force_is_held_from_the_current_sample():
    """Over [t_k, t_{k+1}) the device feels F_k computed from x(t_k): ZOH with no extra delay."""
    cfg = HapticRenderingConfig(initial_state=[1e-3, 0.1])
    diagram, _ = MakeHapticRenderingDiagram(cfg)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    K, B, T = cfg.stiffness, cfg.damping, cfg.time_step
    port = diagram.GetOutputPort("wall_force")
    state = diagram.GetOutputPort("device_state")
    x_prev = 1e-3 - T * 0.1  # BD wall at rest: D(x)_0 = v_0
    for k in range(4):
        sim.AdvanceTo(k * T)
        x_k = state.Eval(ctx)[0] if k else 1e-3
        sim.AdvanceTo((k + 0.5) * T)
        expected = -(K * x_k + B * (x_k - x_prev) / T)
        assert port.Eval(ctx)[0] == pytest.approx(expected, rel=1e-12), f"sample {k}"
        x_prev = x_k


def reference(cfg, n):
    """Exact ZOH recursion from scipy, with the walls written as in the thesis.

    The walls are those of the module docstring.
    """
    m, b = cfg.device_mass, cfg.device_damping
    op = cfg.operator
    mh, bh, kh = (
        (op.mass, op.damping, op.stiffness) if op is not None else (0.0, 0.0, 0.0)
    )
    M = m + mh
    A = np.array([[0.0, 1.0], [-kh / M, -(b + bh) / M]])
    Bm = np.array([[0.0], [1.0 / M]])
    Phi, Gam, *_ = cont2discrete(
        (A, Bm, np.eye(2), np.zeros((2, 1))), cfg.time_step, method="zoh"
    )
    K, B, T = cfg.stiffness, cfg.damping, cfg.time_step
    x0, v0 = cfg.initial_state
    s = np.array([x0, v0], dtype=float)
    # histories chosen so the first estimate is exact (wall_initial_state)
    x_prev, d_prev, xhat, v_prev = x0 - T * v0, v0, x0 - T * v0, v0
    states, forces = [], []
    for _ in range(n):
        x, v = s
        if cfg.sampling == "position":
            if cfg.method == "backward_difference":
                f = -(K * x + B * (x - x_prev) / T)  # (6.5)
            else:
                d_prev = -d_prev + 2 / T * (x - x_prev)  # Tustin derivative
                f = -(K * x + B * d_prev)  # (6.7)
            x_prev = x
        else:
            if cfg.method == "backward_difference":
                xhat = xhat + T * v  # (6.14)
            else:
                xhat = xhat + T / 2 * (v + v_prev)  # (6.16)
                v_prev = v
            f = -(K * xhat + B * v)
        states.append(s.copy())
        forces.append(f)
        s = Phi @ s + Gam[:, 0] * f
    return np.array(states), np.array(forces)


@pytest.mark.parametrize("device_model", ["continuous", "discrete"])
@pytest.mark.parametrize("hand", [None, HAND], ids=["released", "held"])
@pytest.mark.parametrize("sampling, method", CASES)
def test_samples_equal_exact_zoh_recursion(sampling, method, hand, device_model):
    cfg = HapticRenderingConfig(
        sampling=sampling,
        method=method,
        operator=hand,
        device_model=device_model,
        initial_state=[1e-3, 0.1],
    )
    diagram, h = MakeHapticRenderingDiagram(cfg)
    r = simulate_haptic(diagram, h, 1.0, substeps=4)
    assert r.status == "completed" and r.t.size == 1000
    np.testing.assert_array_equal(
        r.t, np.arange(1000) * 1e-3
    )  # periodic log times exact
    X, F = reference(cfg, r.t.size)
    for name, sim, ref in (
        ("x", r.position, X[:, 0]),
        ("v", r.velocity, X[:, 1]),
        ("F", r.force, F),
    ):
        err = np.max(np.abs(sim - ref)) / np.max(np.abs(ref))
        assert err <= 1e-12, f"{name}: relative error {err:.2e}"


def test_discrete_plant_behind_a_hold_is_one_sample_late():
    """The pitfall the factory avoids: a discrete plant reading the held output sees F_{k−1}."""
    cfg = HapticRenderingConfig(initial_state=[1e-3, 0.1])
    b = DiagramBuilder()
    plant = DiscreteTimeApproximation(
        MakeMasterPlant(ManipulatorConfig(0.28, 0.27)), 1e-3
    )
    plant.configure_default_state([1e-3, 0.1])
    plant = b.AddSystem(plant)
    wall = b.AddSystem(
        MakeVirtualWall(cfg.wall(), held_output=True, initial_state=(1e-3, 0.1))
    )
    mux = b.AddSystem(Multiplexer([1, 3]))
    zero = b.AddSystem(ConstantVectorSource(np.zeros(3)))
    b.Connect(wall.get_output_port(), mux.get_input_port(0))
    b.Connect(zero.get_output_port(), mux.get_input_port(1))
    b.Connect(mux.get_output_port(), plant.get_input_port())
    b.Connect(plant.get_output_port(), wall.get_input_port())
    log = LogVectorOutput(plant.get_output_port(), b, publish_period=1e-3)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.2)
    x = log.FindLog(sim.get_context()).data()[0]
    X, _ = reference(cfg, x.size)
    err = np.max(np.abs(x - X[:, 0])) / np.max(np.abs(X[:, 0]))
    assert err > 1e-2, f"the wrong wiring should be visibly wrong; got {err:.2e}"


def test_structure_and_names():
    diagram, h = MakeHapticRenderingDiagram(HapticRenderingConfig(operator=HAND))
    names = [s.get_name() for s in diagram.GetSystems()]
    for n in (
        "device",
        "virtual_wall",
        "hand_force_sensor",
        "operator_intent",
        "device_log",
        "force_log",
    ):
        assert n in names, f"{n} missing from {names}"
    assert len(set(names)) == len(names)
    assert [
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    ] == ["device_state", "wall_force", "hand_force"]
    assert h.wall.time_period() == pytest.approx(1e-3)
    assert isinstance(h, SimulationHandles)
    assert h.force_lag == 1
    assert (
        MakeHapticRenderingDiagram(HapticRenderingConfig(device_model="discrete"))[
            1
        ].force_lag
        == 0
    )


def test_generic_simulate_runs_the_haptic_diagram():
    """The one run path works on the haptic handles (the protocol, no aliases)."""
    r = simulate(*MakeHapticRenderingDiagram(HapticRenderingConfig(operator=HAND)), 0.2)
    assert r.status == "completed" and np.all(np.isfinite(r.position))


def test_hand_force_sensor_reads_the_hand():
    """Fh = −mh a − bh v − kh x at the sample instants (eq. (2.1) with a resting intent)."""
    cfg = HapticRenderingConfig(operator=HAND, initial_state=[1e-3, 0.1])
    diagram, _ = MakeHapticRenderingDiagram(cfg)
    sim = Simulator(diagram)
    sim.AdvanceTo(0.0105)
    ctx = sim.get_context()
    x, v = diagram.GetOutputPort("device_state").Eval(ctx)
    f = diagram.GetOutputPort("wall_force").Eval(ctx)[0]
    M = cfg.device_mass + HAND.mass
    a = (f - (cfg.device_damping + HAND.damping) * v - HAND.stiffness * x) / M
    fh = -HAND.mass * a - HAND.damping * v - HAND.stiffness * x
    assert diagram.GetOutputPort("hand_force").Eval(ctx)[0] == pytest.approx(
        fh, rel=1e-12
    )


def test_transfer_function_hand_matches_operator_params():
    """Zh = (mh s² + bh s + kh)/s as a TransferFunction gives the same loop."""
    tf = TransferFunction([HAND.mass, HAND.damping, HAND.stiffness], [1.0, 0.0])
    model = device_state_space(0.28, 0.27, tf)
    assert model.has_spring and model.static_stiffness == pytest.approx(
        200.0, rel=1e-12
    )
    assert model.moving_mass == pytest.approx(0.78, rel=1e-12)
    ref = simulate_haptic(
        *MakeHapticRenderingDiagram(
            HapticRenderingConfig(operator=HAND, sampling="velocity", method="tustin")
        ),
        0.5,
        substeps=4,
    )
    got = simulate_haptic(
        *MakeHapticRenderingDiagram(
            HapticRenderingConfig(operator=tf, sampling="velocity", method="tustin")
        ),
        0.5,
        substeps=4,
    )
    # different state coordinates (canonical vs [x, v]): round-off of the change of basis
    np.testing.assert_allclose(got.position, ref.position, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(got.force, ref.force, rtol=1e-10, atol=1e-12)


def test_energy_definitions():
    cfg = HapticRenderingConfig(operator=HAND)
    x, v, f = np.array([1e-3]), np.array([0.2]), np.array([-3.0])
    e = haptic_energy(cfg, x, v, f)
    assert e[0] == pytest.approx(
        0.5 * 0.78 * 0.04 + 0.5 * (1e4 + 200.0) * 1e-6, rel=1e-14
    )
    # velocity sampling: a hand-vs-wall equilibrium (v = 0, F balancing kh x) has zero energy
    vel = HapticRenderingConfig(operator=HAND, sampling="velocity")
    assert haptic_energy(vel, [2e-3], [0.0], [HAND.stiffness * 2e-3])[
        0
    ] == pytest.approx(0.0, abs=1e-20)


def test_velocity_sampling_settles_on_the_equilibrium_family():
    """No absolute position: the hand's spring ends up balancing the wall (the z = 1 mode)."""
    cfg = HapticRenderingConfig(
        operator=HAND, sampling="velocity", initial_state=[1e-3, 0.1]
    )
    r = simulate_haptic(*MakeHapticRenderingDiagram(cfg), 3.0)
    assert abs(r.velocity[-1]) < 1e-9
    assert r.force[-1] == pytest.approx(HAND.stiffness * r.position[-1], rel=1e-6)
    assert abs(r.position[-1]) > 1e-6  # a non-zero resting deflection of the hand
    assert r.energy[-1] < 1e-12 * r.energy[0]


def test_validation():
    with pytest.raises(ValueError, match="sampling"):
        check_virtual_wall(VirtualWallConfig(sampling="acceleration"))
    with pytest.raises(ValueError, match="method"):
        check_virtual_wall(VirtualWallConfig(method="euler"))
    with pytest.raises(ValueError, match="time_step"):
        check_virtual_wall(VirtualWallConfig(time_step=0.0))
    with pytest.raises(ValueError, match="stiffness"):
        check_virtual_wall(VirtualWallConfig(stiffness=-1.0))
    with pytest.raises(ValueError, match="damping"):
        check_virtual_wall(VirtualWallConfig(damping=float("nan")))
    with pytest.raises(ValueError, match="device_model"):
        MakeHapticRenderingDiagram(HapticRenderingConfig(device_model="hybrid"))
    with pytest.raises(ValueError, match="initial_state"):
        MakeHapticRenderingDiagram(HapticRenderingConfig(initial_state=[0.0]))
    with pytest.raises(ValueError, match="device_mass"):
        MakeHapticRenderingDiagram(HapticRenderingConfig(device_mass=0.0))
    with pytest.raises(ValueError, match="passive"):
        device_state_space(1.0, 1.0, TransferFunction([-1.0]))  # negative damping
    with pytest.raises(ValueError, match="passive"):
        device_state_space(1.0, 1.0, TransferFunction([1.0], [1.0, -2.0]))  # RHP pole
    with pytest.raises(TypeError, match="operator"):
        device_state_space(1.0, 1.0, "hand")
    with pytest.raises(ValueError, match="duration"):
        simulate_haptic(*MakeHapticRenderingDiagram(HapticRenderingConfig()), 0.0)


def test_config_loads_from_yaml():
    """Every field is YAML-typed (Drake's yaml_load_typed, as the experiments load configs)."""
    from pydrake.common.yaml import yaml_load_typed

    text = """
device_mass: 0.3
device_damping: 1.0
stiffness: 5000.0
damping: 10.0
time_step: 0.001
sampling: velocity
method: tustin
operator: {mass: 0.4, damping: 2.0, stiffness: 100.0, holding: true}
initial_state: [0.0, 0.05]
device_model: discrete
wall_state_offset: 0.0
"""
    cfg = yaml_load_typed(
        schema=HapticRenderingConfig, data=text, allow_schema_with_no_yaml=False
    )
    assert cfg.operator == OperatorConfig(0.4, 2.0, 100.0, True)
    assert cfg.initial_state == [0.0, 0.05]
    assert simulate_haptic(*MakeHapticRenderingDiagram(cfg), 0.05).status == "completed"
    assert (
        yaml_load_typed(schema=HapticRenderingConfig, data="operator: null").operator
        is None
    )


@pytest.mark.parametrize("hand", [None, HAND], ids=["released", "held"])
@pytest.mark.parametrize("sampling, method", CASES)
def test_samples_equal_the_numpy_loop(sampling, method, hand):
    """The diagram (time-domain realisation) against the library's exact loop ``M``.

    ``M = I + closed_loop_increment(...)`` of :mod:`teleop_drake.haptics.loop`
    propagates ``[x, v, w]`` from the diagram's own initial state; RK5 at
    ``h = T/4`` and 1e-12 of each signal's peak as in the module docstring.
    """
    from teleop_drake.haptics.loop import (
        closed_loop_increment,
        sampled_output,
        zoh_increment,
    )

    cfg = HapticRenderingConfig(
        sampling=sampling,
        method=method,
        operator=hand,
        initial_state=[1e-3, 0.1],
        wall_state_offset=2e-4,
    )
    diagram, h = MakeHapticRenderingDiagram(cfg)
    r = simulate_haptic(diagram, h, 1.0, substeps=4)
    wall = cfg.wall()
    dphi, gamma = zoh_increment(h.model.A, h.model.B, cfg.time_step)
    M = np.eye(3) + closed_loop_increment(
        dphi, gamma, sampled_output(sampling), wall_difference_equation(wall)
    )
    z = np.r_[cfg.initial_state, wall_initial_state(wall, *cfg.initial_state) + 2e-4]
    states = np.empty((r.t.size, 3))
    for k in range(r.t.size):
        states[k] = z
        z = M @ z
    for name, sim, ref in (
        ("x", r.position, states[:, 0]),
        ("v", r.velocity, states[:, 1]),
    ):
        err = np.max(np.abs(sim - ref)) / np.max(np.abs(ref))
        assert err <= 1e-12, f"{name}: relative error {err:.2e}"
