"""Wave-variable benchmark controller, eqs. (5.26)–(5.28), thesis §5.6.

Checks, in order:

* structure: the Python and C++ versions have the same ports in the same
  order, no direct feedthrough, and the §5.6 gains as defaults;
* one step of each side against the wave definitions (closed form);
* the wired controller with delay lines, driven by seeded random signals,
  against a direct recursion of the power-variable form (5.26), for both
  implementations and several delays;
* passivity of the channel as an exact energy identity;
* a closed loop with the Twin-Pantograph plants (5.24) at static contact,
  where the coordinating force must be the PD law and the master must feel
  it exactly;
* the transmitted impedance against (5.27)–(5.28) at two frequencies.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    Sine,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from teleop_drake.systems.wave_variable import (
    AddWaveVariableController,
    MakeWaveVariableMasterDiagram,
    MakeWaveVariableSlaveDiagram,
    WaveVariableConfig,
    WaveVariableMaster,
    WaveVariableSlave,
)

T = 1e-3  # s, the thesis's 1 kHz loop (§5.7.1)
# Twin-Pantograph dynamics, eq. (5.24): Zm = 0.28 s + 0.27, Zs = 0.29 s + 0.38.
MASTER_MASS, MASTER_DAMPING = 0.28, 0.27  # kg, N·s/m
SLAVE_MASS, SLAVE_DAMPING = 0.29, 0.38  # kg, N·s/m
# Non-default b and α so that every gain shows up in the checks.
ODD = WaveVariableConfig(wave_impedance=2.5, force_feedforward=0.5)
IMPLEMENTATIONS = ["python", "cpp"]


def _make(side, implementation, params):
    if implementation == "python":
        return (WaveVariableMaster if side == "master" else WaveVariableSlave)(params)
    make = (
        MakeWaveVariableMasterDiagram
        if side == "master"
        else MakeWaveVariableSlaveDiagram
    )
    return make(params)


def _port_names(system):
    inputs = [
        system.get_input_port(i).get_name() for i in range(system.num_input_ports())
    ]
    outputs = [
        system.get_output_port(i).get_name() for i in range(system.num_output_ports())
    ]
    return inputs, outputs


def test_defaults_are_the_thesis_gains():
    # §5.6: Bs1 = 3.75, Ks = 29, Bm = Bs2 = 0.37, n = 1; α is not given.
    p = WaveVariableConfig()
    assert (p.coupling_damping, p.coupling_stiffness) == (3.75, 29.0)
    assert p.master_damping == p.slave_damping == 0.37
    assert p.wave_impedance == 1.0 and p.force_feedforward == 0.0
    assert p.time_step == 1e-3


def test_structure_is_the_same_for_both_implementations():
    for side, inputs, outputs in [
        (
            "master",
            ["master_state", "received_wave"],
            ["sent_wave", "master_force", "power_variables"],
        ),
        (
            "slave",
            ["slave_state", "environment_force", "received_wave"],
            ["sent_wave", "slave_force", "power_variables", "position_error"],
        ),
    ]:
        for implementation in IMPLEMENTATIONS:
            system = _make(side, implementation, ODD)
            assert _port_names(system) == (inputs, outputs), (side, implementation)
            assert not system.HasAnyDirectFeedthrough(), "state outputs only"
            assert system.ToAutoDiffXd() is not None
    master = WaveVariableMaster(ODD)
    assert master.get_master_state_input_port().size() == 2
    assert master.get_power_variables_output_port().size() == 2
    assert master.num_numeric_parameter_groups() == 1


def _one_step(system, context, values):
    for port_name, value in values.items():
        system.GetInputPort(port_name).FixValue(context, value)
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state)
    return {
        system.get_output_port(i).get_name(): system.get_output_port(i)
        .Eval(context)
        .copy()
        for i in range(system.num_output_ports())
    }


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
def test_one_master_step_is_the_wave_transform(implementation):
    b, g = ODD.wave_impedance, np.sqrt(2 * ODD.wave_impedance)
    system = _make("master", implementation, ODD)
    context = system.CreateDefaultContext()
    received, velocity = 0.7, -0.3
    out = _one_step(
        system, context, {"master_state": [5.0, velocity], "received_wave": [received]}
    )
    force = out["power_variables"][0]
    # Closed forms to round-off:
    # v_m = (F_md − b V_h)/√(2b), u_m = (F_md + b V_h)/√(2b).
    assert (force - b * velocity) / g == pytest.approx(received, rel=1e-14)
    assert out["sent_wave"][0] == pytest.approx((force + b * velocity) / g, rel=1e-14)
    assert out["power_variables"][1] == velocity
    assert out["master_force"][0] == pytest.approx(
        -(force + ODD.master_damping * velocity), rel=1e-14
    )


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
def test_slave_steps_satisfy_the_wave_map_and_the_pd_law(implementation):
    b, g = ODD.wave_impedance, np.sqrt(2 * ODD.wave_impedance)
    system = _make("slave", implementation, ODD)
    context = system.CreateDefaultContext()
    error = 0.0
    for received, velocity, environment in [
        (0.4, 0.1, -2.0),
        (-0.2, 0.3, -1.0),
        (1.0, -0.5, 0.0),
    ]:
        out = _one_step(
            system,
            context,
            {
                "slave_state": [0.0, velocity],
                "environment_force": [environment],
                "received_wave": [received],
            },
        )
        force, desired = out["power_variables"]
        new_error = out["position_error"][0]
        # u_s = (F_s + b V_sd)/√(2b) (what arrived),
        # v_s = (F_s − b V_sd)/√(2b).
        assert (force + b * desired) / g == pytest.approx(received, rel=1e-13)
        assert out["sent_wave"][0] == pytest.approx(
            (force - b * desired) / g, rel=1e-13, abs=1e-15
        )
        # Backward-Euler spring and the PD law F_s = Bs1 ΔV + Ks Δx, exactly.
        assert new_error == pytest.approx(error + T * (desired - velocity), rel=1e-13)
        assert force == pytest.approx(
            ODD.coupling_damping * (desired - velocity)
            + ODD.coupling_stiffness * new_error,
            rel=1e-13,
        )
        assert out["slave_force"][0] == pytest.approx(
            force + ODD.force_feedforward * environment - ODD.slave_damping * velocity,
            rel=1e-13,
        )
        error = new_error


def _power_form_reference(
    params, d, master_velocity, slave_velocity, environment_force
):
    """Eq. (5.26) as a direct recursion in power variables; zero history.

    At each tick the slave's algebraic loop
    ``V_sd = V_h(k−d) + (F_md(k−d) − F_s)/b``, ``F_s = Bs1 ΔV + Ks Δx``,
    ``Δx = Δx_prev + T ΔV`` is solved with ``numpy.linalg.solve``,
    independently of the library's closed form.
    """
    b = params.wave_impedance
    n = master_velocity.size
    f_md, f_s, v_sd, dx = (np.zeros(n) for _ in range(4))
    previous = 0.0

    def past(x, k):
        return x[k - d] if k >= d else 0.0

    for k in range(n):
        f_md[k] = past(f_s, k) + b * (master_velocity[k] - past(v_sd, k))
        # Unknowns [F_s, V_sd]:
        #   F_s − (Bs1 + Ks T) V_sd = −(Bs1 + Ks T) Ve + Ks Δx_prev,
        #   F_s / b + V_sd = V_h(k−d) + F_md(k−d) / b.
        c = params.coupling_damping + params.coupling_stiffness * T
        a = np.array([[1.0, -c], [1.0 / b, 1.0]])
        rhs = [
            -c * slave_velocity[k] + params.coupling_stiffness * previous,
            past(master_velocity, k) + past(f_md, k) / b,
        ]
        f_s[k], v_sd[k] = np.linalg.solve(a, rhs)
        dx[k] = previous + T * (v_sd[k] - slave_velocity[k])
        previous = dx[k]
    master_force = -(f_md + params.master_damping * master_velocity)
    slave_force = (
        f_s
        + params.force_feedforward * environment_force
        - params.slave_damping * slave_velocity
    )
    return {
        "f_md": f_md,
        "f_s": f_s,
        "v_sd": v_sd,
        "dx": dx,
        "master_force": master_force,
        "slave_force": slave_force,
    }


def _sampled_source(builder, samples):
    """Outputs ``samples[:, k]`` at ``t_k``: ZOH segments centred on the ticks."""
    n = samples.shape[1]
    breaks = (np.arange(n + 1) - 0.5) * T
    values = np.hstack([samples, samples[:, -1:]])
    return builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, values))
    )


def _run_open_loop(params, d, implementation, signals):
    """Random V_h, Ve, F_env → wired controller; returns per-tick outputs."""
    master_velocity, slave_velocity, environment_force = signals
    n = master_velocity.size
    builder = DiagramBuilder()
    wave = AddWaveVariableController(builder, params, d * T, implementation)
    zeros = np.zeros(n)
    master_in = _sampled_source(builder, np.vstack([zeros, master_velocity]))
    slave_in = _sampled_source(builder, np.vstack([zeros, slave_velocity]))
    environment_in = _sampled_source(builder, environment_force[None, :])
    builder.Connect(
        master_in.get_output_port(), wave.master.GetInputPort("master_state")
    )
    builder.Connect(slave_in.get_output_port(), wave.slave.GetInputPort("slave_state"))
    builder.Connect(
        environment_in.get_output_port(), wave.slave.GetInputPort("environment_force")
    )
    logs = {}
    for side, port_name in [
        ("master", "power_variables"),
        ("master", "master_force"),
        ("master", "sent_wave"),
        ("slave", "power_variables"),
        ("slave", "slave_force"),
        ("slave", "sent_wave"),
        ("slave", "position_error"),
    ]:
        system = wave.master if side == "master" else wave.slave
        logs[side, port_name] = LogVectorOutput(
            system.GetOutputPort(port_name), builder, publish_period=T
        )
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(n * T)
    # A periodic log at t_k precedes the update at t_k: entry k + 1 is tick k.
    data = {
        key: log.FindLog(simulator.get_context()).data()[:, 1:]
        for key, log in logs.items()
    }
    assert wave.delay_steps == d
    return data


def _random_signals(rng, n):
    return (
        rng.normal(0.0, 0.2, n),  # V_h (m/s)
        rng.normal(0.0, 0.2, n),  # Ve (m/s)
        rng.normal(0.0, 2.0, n),  # F_env (N)
    )


@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
@pytest.mark.parametrize("d", [1, 4, 50])
def test_wave_channel_equals_the_power_form_recursion(rng, implementation, d):
    n = 400
    signals = _random_signals(rng, n)
    data = _run_open_loop(ODD, d, implementation, signals)
    ref = _power_form_reference(ODD, d, *signals)
    # Same linear recursion in two algebras; forces are O(1) N: 1e-11 absolute
    # allows round-off growth over 400 ticks with the Ks integrator.
    tol = {"rtol": 0, "atol": 1e-11}
    np.testing.assert_allclose(data["master", "power_variables"][0], ref["f_md"], **tol)
    np.testing.assert_allclose(data["master", "power_variables"][1], signals[0], **tol)
    np.testing.assert_allclose(
        data["master", "master_force"][0], ref["master_force"], **tol
    )
    np.testing.assert_allclose(data["slave", "power_variables"][0], ref["f_s"], **tol)
    np.testing.assert_allclose(data["slave", "power_variables"][1], ref["v_sd"], **tol)
    np.testing.assert_allclose(data["slave", "position_error"][0], ref["dx"], **tol)
    np.testing.assert_allclose(
        data["slave", "slave_force"][0], ref["slave_force"], **tol
    )


@pytest.mark.parametrize("d", [1, 7, 60])
def test_channel_is_passive_energy_in_transit(rng, d):
    # Σ_{j≤k} T (F_md V_h − F_s V_sd)
    #   = (T/2) Σ_{j=k−d+1..k} (u_m² + v_s²) ≥ 0
    # for every k: the scattering transformation's defining property.
    n = 600
    signals = _random_signals(rng, n)
    data = _run_open_loop(WaveVariableConfig(), d, "cpp", signals)
    f_md, v_h = data["master", "power_variables"]
    f_s, v_sd = data["slave", "power_variables"]
    u_m = data["master", "sent_wave"][0]
    v_s = data["slave", "sent_wave"][0]
    supplied = np.cumsum(T * (f_md * v_h - f_s * v_sd))
    in_flight = np.convolve(0.5 * T * (u_m**2 + v_s**2), np.ones(d))[:n]
    scale = np.cumsum(T * (np.abs(f_md * v_h) + np.abs(f_s * v_sd)))
    # Exact identity up to summation round-off (~n ε of the absolute sum).
    np.testing.assert_allclose(supplied, in_flight, rtol=0, atol=1e-13 * scale[-1] * n)
    assert supplied.min() >= -1e-13 * scale[-1] * n
    assert in_flight[-1] > 0, "random signals leave energy in transit"


def _plant(mass, damping, n_inputs):
    """1-DOF mass–damper with state/output [x, v]; inputs are summed forces."""
    return LinearSystem(
        A=[[0.0, 1.0], [0.0, -damping / mass]],
        B=[[0.0] * n_inputs, [1.0 / mass] * n_inputs],
        C=np.eye(2),
        D=np.zeros((2, n_inputs)),
    )


def _closed_loop(
    params,
    d,
    operator,
    env_stiffness,
    env_damping,
    duration,
    implementation="cpp",
    master_prescribed=False,
):
    """Master (5.24) + wave controller + slave (5.24) on a linear spring–damper.

    ``operator`` is a system whose output 0 is the hand force on the master
    (N), or, with ``master_prescribed``, the master state ``[x, V_h]``.
    """
    builder = DiagramBuilder()
    wave = AddWaveVariableController(builder, params, d * T, implementation)
    slave = builder.AddSystem(_plant(SLAVE_MASS, SLAVE_DAMPING, 2))
    environment = builder.AddSystem(
        MatrixGain(np.array([[-env_stiffness, -env_damping]]))
    )
    source = builder.AddSystem(operator)
    if master_prescribed:
        builder.Connect(
            source.get_output_port(0), wave.master.GetInputPort("master_state")
        )
        master = None
    else:
        master = builder.AddSystem(_plant(MASTER_MASS, MASTER_DAMPING, 2))
        master_mux = builder.AddSystem(Multiplexer([1, 1]))
        builder.Connect(source.get_output_port(0), master_mux.get_input_port(0))
        builder.Connect(
            wave.master.GetOutputPort("master_force"), master_mux.get_input_port(1)
        )
        builder.Connect(master_mux.get_output_port(), master.get_input_port())
        builder.Connect(
            master.get_output_port(), wave.master.GetInputPort("master_state")
        )
    slave_mux = builder.AddSystem(Multiplexer([1, 1]))
    builder.Connect(
        wave.slave.GetOutputPort("slave_force"), slave_mux.get_input_port(0)
    )
    builder.Connect(environment.get_output_port(), slave_mux.get_input_port(1))
    builder.Connect(slave_mux.get_output_port(), slave.get_input_port())
    builder.Connect(slave.get_output_port(), environment.get_input_port())
    builder.Connect(slave.get_output_port(), wave.slave.GetInputPort("slave_state"))
    builder.Connect(
        environment.get_output_port(), wave.slave.GetInputPort("environment_force")
    )
    logs = {
        "master_power": LogVectorOutput(
            wave.master.GetOutputPort("power_variables"), builder, publish_period=T
        ),
        "slave_power": LogVectorOutput(
            wave.slave.GetOutputPort("power_variables"), builder, publish_period=T
        ),
        "position_error": LogVectorOutput(
            wave.slave.GetOutputPort("position_error"), builder, publish_period=T
        ),
        "slave_state": LogVectorOutput(
            slave.get_output_port(), builder, publish_period=T
        ),
    }
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    data = {key: log.FindLog(context).data() for key, log in logs.items()}
    data["time"] = logs["slave_state"].FindLog(context).sample_times()
    return data


@pytest.mark.parametrize("d", [1, 20])
@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_static_contact_force_is_the_pd_law_and_is_reflected(d, alpha):
    # A 1 N hand force pushes the slave into a 200 N/m spring. At rest:
    # F_md = F_s (the channel transmits statics exactly, for any Td),
    # F_s = Bs1·0 + Ks Δx (PD law, ΔV = 0), the master balances F_h = F_md,
    # and the slave balances F_s = (1 + α) K_e x_s.
    params = WaveVariableConfig(force_feedforward=alpha)
    hand, k_env = 1.0, 200.0  # N, N/m
    data = _closed_loop(
        params, d, ConstantVectorSource([hand]), k_env, 2.0, duration=8.0
    )
    f_md, v_h = data["master_power"][:, -1]
    f_s, v_sd = data["slave_power"][:, -1]
    dx = data["position_error"][0, -1]
    x_s, v_s = data["slave_state"][:, -1]
    # Measured: |F_md − 1 N| < 1e-3 after 2 s for d = 20 and decays
    # geometrically (≈1e-15 at 12 s), so 1e-8 after 8 s has margin.
    assert max(abs(v_h), abs(v_sd), abs(v_s)) < 1e-8
    assert f_md == pytest.approx(hand, abs=1e-8)
    assert f_s == pytest.approx(f_md, abs=1e-8)
    assert f_s == pytest.approx(params.coupling_stiffness * dx, abs=1e-8)
    assert f_s == pytest.approx((1 + alpha) * k_env * x_s, abs=1e-8)


def _phasor(t, y, omega, window):
    """Complex amplitude of the ``omega`` component over the whole periods that
    fit in the last ``window`` seconds (a lock-in over samples t_k)."""
    time_step = 2 * np.pi / omega
    span = max(1, int(window // time_step)) * time_step
    keep = t > t[-1] - span + 1e-9
    return 2 * np.mean(y[keep] * np.exp(-1j * omega * t[keep]))


@pytest.mark.parametrize("omega", [2.0, 10.0])
def test_transmitted_impedance_matches_eq_5_27(omega):
    # Prescribed master velocity V_h = sin ωt, slave (5.24) on a spring–damper
    # Ze = Be + Ke/s. The channel's input impedance F_md/V_h must be (5.27)
    # without the master's own Mm s + Bm, with b = n² = 1:
    #   Zc = (Z1 + 1 + e^{−2sTd}(Z1 − 1)) / (Z1 + 1 − e^{−2sTd}(Z1 − 1)),
    #   Z1 = (Ms s + bs + Bs2 + (1 + α) Ze) || (Bs1 + Ks/s)    (5.28),
    # where bs = 0.38 is the slave's own damping, which (5.28) lumps into Bs2.
    params = WaveVariableConfig(force_feedforward=0.5)
    d, k_env, b_env = 50, 100.0, 3.0
    # Sine outputs [x, v] = [−cos ωt / ω, sin ωt] (amplitude 1 m/s).
    operator = Sine(
        amplitudes=[1.0 / omega, 1.0],
        frequencies=[omega, omega],
        phases=[-np.pi / 2, 0.0],
    )
    data = _closed_loop(
        params, d, operator, k_env, b_env, duration=12.0, master_prescribed=True
    )
    # Entry k + 1 of a log holds tick k's values, sampled at t_k.
    t = data["time"][:-1]
    f_md, v_h = data["master_power"][:, 1:]
    z_sim = _phasor(t, f_md, omega, 4.0) / _phasor(t, v_h, omega, 4.0)
    assert abs(_phasor(t, v_h, omega, 4.0)) == pytest.approx(1.0, rel=1e-3)
    s = 1j * omega
    z_e = b_env + k_env / s
    z_slave = SLAVE_MASS * s + SLAVE_DAMPING + params.slave_damping + (1 + 0.5) * z_e
    z_coupling = params.coupling_damping + params.coupling_stiffness / s
    z1 = z_slave * z_coupling / (z_slave + z_coupling)
    e = np.exp(-2 * s * d * T)
    z_thesis = (z1 + 1 + e * (z1 - 1)) / (z1 + 1 - e * (z1 - 1))
    # Sampling at 1 kHz adds O(ωT) = 0.2 %–1 % (ZOH half-sample lag, backward
    # Euler spring): measured 0.04 % at ω = 2 and 0.13 % at ω = 10 rad/s. The
    # window starts ≥ 5.7 s in, after the start-up transient has decayed.
    assert abs(z_sim - z_thesis) / abs(z_thesis) < 0.01, (z_sim, z_thesis)


def test_python_parameters_live_in_the_context():
    slave = WaveVariableSlave(WaveVariableConfig())
    context = slave.CreateDefaultContext()
    stiffer = WaveVariableConfig(coupling_stiffness=290.0, coupling_damping=0.0)
    slave.SetParameters(context, stiffer)
    context.get_mutable_discrete_state(3).SetAtIndex(0, 0.01)  # Δx_prev = 1 cm
    out = _one_step(
        slave,
        context,
        {"slave_state": [0.0, 0.0], "environment_force": [0.0], "received_wave": [0.0]},
    )
    force, _ = out["power_variables"]
    assert force == pytest.approx(290.0 * out["position_error"][0], rel=1e-13)
    with pytest.raises(ValueError, match="time_step"):
        slave.SetParameters(context, WaveVariableConfig(time_step=2e-3))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"wave_impedance": 0.0}, "wave_impedance"),
        ({"coupling_stiffness": -1.0}, "coupling_stiffness"),
        ({"master_damping": np.nan}, "master_damping"),
        ({"force_feedforward": -2.0}, "force_feedforward"),
        ({"time_step": 0.0}, "time_step"),
    ],
)
def test_validation(kwargs, match):
    params = WaveVariableConfig(**kwargs)
    with pytest.raises(ValueError, match=match):
        WaveVariableMaster(params)
    with pytest.raises(ValueError, match=match):
        MakeWaveVariableSlaveDiagram(params)


def test_controller_helper_validation():
    with pytest.raises(ValueError, match="d >= 1"):
        AddWaveVariableController(DiagramBuilder(), WaveVariableConfig(), 0.0)
    with pytest.raises(ValueError, match="integer multiple"):
        AddWaveVariableController(DiagramBuilder(), WaveVariableConfig(), 1.5e-3)
    with pytest.raises(ValueError, match="implementation"):
        AddWaveVariableController(
            DiagramBuilder(), WaveVariableConfig(), 1e-3, "matlab"
        )
