"""The time-domain passivity benchmark (issue 8): haptic wall and delayed teleoperator.

Done-when: "the passivity controller keeps the observed energy non-negative
on a run that is unstable without it". The two runs:

* **Haptic wall** (Hannaford & Ryu's one-port): the released 0.28 kg device
  (``b = 0.27 N·s/m``) on a backward-difference position wall
  ``K = 3·10⁴ N/m``, ``B = 0`` at ``T = 1 ms``, from ``x = 0``,
  ``v = 0.1 m/s``. Colgate's bound asks ``b > KT/2 + B = 15 N·s/m``; the ZOH
  makes the loop diverge. The PO/PC uses ZOH-exact accounting with the
  device damping credit (the factory's defaults).
* **Delayed teleoperator** (the TDPN of Ryu, Artigas & Preusche 2010):
  position–position with ``Cm = Cs = 10 + 1000/s``, ``Td = 0.1 s`` each way,
  the default hand and a Kelvin–Voigt wall (2000 N/m, 5 N·s/m at 18 mm); it
  diverges at about 3.9 s without the PC.

Tolerances: "exact" comparisons of two Drake realisations of the same
sampled loop are at 1e-12 of the signal's peak (a few hundred ulps of
accumulated round-off over the run); ``E ≥ 0`` is asserted to the
recursion's own round-off, ``|E| ≤ 2ε|W|`` on active ticks (module
docstring of :mod:`teleop_drake.systems.passivity_energy`), taken as
``4 ε α T v²`` since ``|W| = α T v² (1 + O(ε))`` there.
"""

import math

import numpy as np
import pytest

from teleop_drake.diagrams.haptic_passivity import (
    HapticPassivityConfig,
    MakeHapticPassivityDiagram,
    simulate_haptic_passivity,
)
from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
    simulate_haptic,
)
from teleop_drake.diagrams.registry import DIAGRAMS
from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)
from teleop_drake.diagrams.teleoperation_passivity import (
    MakeTeleoperationPassivityDiagram,
    TeleoperationPassivityConfig,
    simulate_teleoperation_passivity,
)
from teleop_drake.systems.manipulators import OperatorConfig
from teleop_drake.systems.passivity_energy import (
    PassivityControllerConfig,
    TwoPortPassivityControllerConfig,
    run_passivity_controller,
    run_two_port_passivity_controller,
)
from teleop_drake.twoport.fourchannel import TransferFunction

EPS = 2.0**-53
T = 1e-3
HAND = OperatorConfig()  # mh = 0.5 kg, bh = 5 N·s/m, kh = 200 N/m


def unstable_wall(**kw):
    return HapticRenderingConfig(stiffness=3.0e4, damping=0.0, **kw)


def delayed_teleoperator(delay=0.1):
    return TeleoperationConfig(
        architecture="position_position",
        delay=delay,
        cm_gains=(10.0, 1000.0),
        cs_gains=(10.0, 1000.0),
        environment=EnvironmentConfig(
            kind="kelvin_voigt", stiffness=2000.0, damping=5.0, wall_position=0.018
        ),
    )


def haptic_run(haptic, duration, **kw):
    return simulate_haptic_passivity(
        *MakeHapticPassivityDiagram(HapticPassivityConfig(haptic, **kw)), duration
    )


def teleop_run(teleoperation, duration, **kw):
    diagram, handles = MakeTeleoperationPassivityDiagram(
        TeleoperationPassivityConfig(teleoperation, **kw), duration=duration
    )
    return simulate_teleoperation_passivity(
        diagram, handles, duration, check_every=10
    ), handles


def rounding_floor(result_coefficient, velocity):
    """``−4 ε α T v²``: how far below zero round-off may put ``E`` (module docstring)."""
    return -4 * EPS * result_coefficient * T * velocity**2


# ----------------------------------------------------------------- haptic
def test_haptic_structure():
    diagram, handles = MakeHapticPassivityDiagram(
        HapticPassivityConfig(unstable_wall())
    )
    names = [s.get_name() for s in diagram.GetSystems()]
    assert len(set(names)) == len(names) and all(names), names
    outputs = [
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    ]
    assert outputs == [
        "device_state",
        "wall_force",
        "applied_force",
        "observed_energy",
        "hand_force",
        "dissipation_coefficient",
    ]
    assert not handles.passivity.HasAnyDirectFeedthrough(), (
        "a continuous device gets the held (state) PC output"
    )
    assert handles.force_lag == 1 and handles.device_damping_credit == 0.27
    _, discrete = MakeHapticPassivityDiagram(
        HapticPassivityConfig(unstable_wall(device_model="discrete"))
    )
    assert discrete.force_lag == 0 and discrete.hold is None
    _, observer = MakeHapticPassivityDiagram(
        HapticPassivityConfig(unstable_wall(), controller=False)
    )
    assert observer.coefficient_log is None and observer.hold is not None


@pytest.mark.parametrize("operator", [None, HAND], ids=["released", "hand"])
@pytest.mark.parametrize("device_model", ["continuous", "discrete"])
def test_observer_loop_is_the_haptic_factory(operator, device_model):
    # feedthrough wall + Drake ZOH (+ PO) against the factory's held wall
    haptic = HapticRenderingConfig(operator=operator, device_model=device_model)
    a = simulate_haptic(*MakeHapticRenderingDiagram(haptic), 1.0)
    b = haptic_run(haptic, 1.0, controller=False)
    for ref, got in (
        (a.position, b.position),
        (a.velocity, b.velocity),
        (a.force, b.force),
        (a.force, b.wall_force),
    ):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_pc_samples_what_the_wall_sampled():
    r = haptic_run(unstable_wall(), 1.0)
    # B = 0: the wall is F1(k) = -K x_k of the same sample x_k (eq. (6.5))
    np.testing.assert_array_equal(r.wall_force, -3.0e4 * r.position)
    # replaying the logged F1(k), v(k), x(k) reproduces the block's E, alpha, F2:
    # the PC read exactly these samples at t_k
    replay = run_passivity_controller(
        PassivityControllerConfig(
            time_step=T, accounting="zoh_exact", device_damping=0.27
        ),
        r.wall_force,
        r.velocity,
        r.position,
    )
    np.testing.assert_array_equal(replay.observed_energy, r.observed_energy)
    np.testing.assert_array_equal(
        replay.dissipation_coefficient, r.dissipation_coefficient
    )
    np.testing.assert_array_equal(replay.modified, r.force)
    np.testing.assert_allclose(
        replay.settled_energy,
        r.settled_energy,
        rtol=0,
        atol=64 * EPS * np.max(np.abs(r.settled_energy)),
    )


def test_haptic_benchmark_diverges_without_pc():
    r = simulate_haptic_passivity(
        *MakeHapticPassivityDiagram(
            HapticPassivityConfig(unstable_wall(), controller=False)
        ),
        2.0,
        check_every=10,
    )
    assert r.status == "unstable", "Colgate: b = 0.27 < KT/2 = 15 N·s/m"
    assert float(r.message.split("=")[1].split()[0]) < 0.5  # 0.324 s per tick
    # the exact energy through the ZOH falls far below the initial 1.4 mJ ...
    assert r.observed_energy.min() < -1e3 and r.settled_energy.min() < -1e3
    # ... while Hannaford & Ryu's same-tick PO on the same run stays within
    # 0.1 mJ of zero: the sampled accounting does not see the hold's energy
    same_tick = haptic_run(
        unstable_wall(),
        2.0,
        controller=False,
        accounting="sampled",
        credit_device_damping=False,
    )
    assert same_tick.status == "unstable"
    assert (
        same_tick.observed_energy.min() > -1e-4
        and same_tick.settled_energy.min() < -1e3
    )


def test_same_tick_pc_does_not_stabilise_the_zoh_instability():
    # the paper's PO/PC verbatim: E >= 0 throughout, yet the device diverges
    r = haptic_run(
        unstable_wall(), 2.0, accounting="sampled", credit_device_damping=False
    )
    assert r.status == "unstable"
    assert np.all(
        r.observed_energy >= rounding_floor(r.dissipation_coefficient, r.velocity)
    )


@pytest.mark.parametrize("operator", [None, HAND], ids=["released", "hand"])
def test_haptic_benchmark_pc_keeps_energy_nonnegative_and_motion_bounded(operator):
    r = haptic_run(unstable_wall(operator=operator), 5.0)
    assert r.status == "completed", r.message
    assert np.any(r.dissipation_coefficient > 0), "the PC must act on this run"
    # observed energy: >= 0 up to the recursion's round-off
    assert np.all(
        r.observed_energy >= rounding_floor(r.dissipation_coefficient, r.velocity)
    )
    # the exact energy at t_{n+1} is E(n) plus that interval's prediction error
    # (module docstring), so it is bounded below by minus that error
    step = np.diff(r.position)
    v, f = r.velocity[:-1], r.force[:-1]
    error = -f * (step - T * v) + 0.27 * (step**2 - (T * v) ** 2) / T
    np.testing.assert_allclose(
        r.settled_energy[1:] - r.observed_energy[:-1],
        error,
        rtol=0,
        atol=1e-9 * np.max(np.abs(r.settled_energy)),
    )
    # motion bounded: the free spring's peak is v0 sqrt(M/K) = 0.31 mm (0.51 mm
    # with the hand's mass); without the PC |x| passes 1 m within 1.5 s
    assert np.max(np.abs(r.position)) < 1e-3
    # and the loop's energy does not grow: last second below the first
    assert np.max(r.energy[-1000:]) <= np.max(r.energy[:1000])


@pytest.mark.parametrize("operator", [None, HAND], ids=["released", "hand"])
@pytest.mark.parametrize("v0", [0.1, -0.3])
@pytest.mark.parametrize("margin", [1.0, 1.1])
def test_pc_never_acts_inside_colgates_bound(operator, v0, margin):
    # b >= KT/2 (B = 0, x0 = 0): W(n) >= 0 for every motion (factory docstring),
    # so the PC never acts, with or without a hand
    K = 1.0e4
    haptic = HapticRenderingConfig(
        stiffness=K,
        damping=0.0,
        device_damping=margin * K * T / 2,
        operator=operator,
        initial_state=[0.0, v0],
    )
    r = haptic_run(haptic, 2.0)
    assert r.status == "completed"
    assert np.all(r.dissipation_coefficient == 0.0)
    assert np.all(r.observed_energy >= 0.0)
    # and the PO is the identity's sum of non-negative terms (to round-off)
    b, x, v = haptic.device_damping, r.position, r.velocity
    swept = np.concatenate([[0.0], np.cumsum(np.diff(x) ** 2)])[: x.size]
    identity = (
        0.5 * K * (x + T * v) ** 2
        + T * v**2 * (b - K * T / 2)
        + (b / T - K / 2) * swept
    )
    np.testing.assert_allclose(
        r.observed_energy, identity, rtol=0, atol=1e-12 * np.max(identity)
    )


@pytest.mark.parametrize("operator", [None, HAND], ids=["released", "hand"])
def test_pc_acts_just_outside_colgates_bound(operator):
    K = 1.0e4
    haptic = HapticRenderingConfig(
        stiffness=K, damping=0.0, device_damping=0.9 * K * T / 2, operator=operator
    )
    r = haptic_run(haptic, 2.0)
    assert np.any(r.dissipation_coefficient > 0)
    observer = haptic_run(haptic, 2.0, controller=False)
    assert observer.observed_energy.min() < 0, "the port is not passive there"


def test_continuous_and_discrete_devices_agree():
    # exact ZOH discretisation vs fixed-step RK5 at h = T, error (λT)⁶/720 with
    # λ = b/m ≈ 1 s⁻¹: the difference is round-off, amplified by the PC's 1/v²
    # over 3000 ticks; 1e-9 of the peak.
    a = haptic_run(unstable_wall(), 3.0)
    b = haptic_run(unstable_wall(device_model="discrete"), 3.0)
    np.testing.assert_allclose(
        a.position, b.position, rtol=0, atol=1e-9 * np.max(np.abs(b.position))
    )
    np.testing.assert_allclose(
        a.force, b.force, rtol=0, atol=1e-9 * np.max(np.abs(b.force))
    )


def test_haptic_pc_is_deterministic():
    a, b = (haptic_run(unstable_wall(operator=HAND), 1.0) for _ in range(2))
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.dissipation_coefficient, b.dissipation_coefficient)


def test_haptic_config_errors():
    with pytest.raises(TypeError, match="operator"):
        MakeHapticPassivityDiagram(
            HapticPassivityConfig(
                HapticRenderingConfig(operator=TransferFunction([5.0], [1.0]))
            )
        )
    with pytest.raises(ValueError, match="accounting"):
        MakeHapticPassivityDiagram(HapticPassivityConfig(accounting="exact"))
    with pytest.raises(TypeError, match="controller"):
        MakeHapticPassivityDiagram(HapticPassivityConfig(controller="yes"))
    with pytest.raises(ValueError, match="device_model"):
        MakeHapticPassivityDiagram(
            HapticPassivityConfig(HapticRenderingConfig(device_model="hybrid"))
        )
    with pytest.raises(ValueError, match="max_dissipation_coefficient"):
        MakeHapticPassivityDiagram(
            HapticPassivityConfig(max_dissipation_coefficient=-1.0)
        )
    with pytest.raises(ValueError, match="duration"):
        simulate_haptic_passivity(
            *MakeHapticPassivityDiagram(HapticPassivityConfig()), 0.0
        )


# ---------------------------------------------------------- teleoperation
def test_teleop_observer_loop_is_the_teleoperation_factory():
    cfg = delayed_teleoperator()
    ref = simulate(*MakeTeleoperationDiagram(cfg, duration=2.0), 2.0)
    got, _ = teleop_run(cfg, 2.0, controller=False)
    n = got.t.size
    for a, b in ((ref.master[:2, :n], got.master[:2]), (ref.slave[:, :n], got.slave)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.max(np.abs(a)))
    # the held commands are the controllers' outputs when the PC is off
    np.testing.assert_array_equal(got.commands, got.controller_forces)


def test_teleop_benchmark_diverges_without_pc():
    r, _ = teleop_run(delayed_teleoperator(), 6.0, controller=False)
    assert r.status == "unstable"
    assert 3.0 < float(r.message.split("=")[1].split()[0]) < 5.0
    assert r.observed_energy.min() < -100.0, "the TDPN observer sees the delay's energy"
    assert r.exchanged_energy.min() < -100.0


def _shifted(energy, steps):
    return np.concatenate([np.zeros(steps), energy[: energy.size - steps]])


@pytest.fixture(scope="module")
def pc_run():
    """10 s of the delayed benchmark with both PCs: shared by the tests that read it."""
    return teleop_run(delayed_teleoperator(), 10.0)


def test_teleop_benchmark_pc_keeps_energy_nonnegative_and_motion_bounded(pc_run):
    r, handles = pc_run
    assert r.status == "completed", r.message
    assert np.all(r.dissipation_coefficient.max(axis=1) > 0), "both PCs must act"
    n = handles.delay_steps
    assert n == 100
    received = np.vstack(
        [_shifted(r.input_energy[1], n), _shifted(r.input_energy[0], n)]
    )
    # the energy channels deliver E_in,remote(k - N): W = R - E_out exactly
    np.testing.assert_array_equal(r.observed_energy, received - r.output_energy)
    # W >= 0: round-off of the running sums, 4 eps max(R, E_out)
    tolerance = 4 * EPS * np.maximum(received, r.output_energy)
    assert np.all(r.observed_energy >= -tolerance)
    assert np.all(np.diff(r.input_energy, axis=1) >= 0)
    # motion bounded: the intent's ±25 mm about the 18 mm wall
    assert np.max(np.abs(r.master[0])) < 0.05 and np.max(np.abs(r.slave[0])) < 0.05


def test_teleop_pc_replay_matches_the_blocks(pc_run):
    r, handles = pc_run
    n = handles.delay_steps
    params = TwoPortPassivityControllerConfig(time_step=T)
    for side, velocity, other in ((0, r.master[1], 1), (1, r.slave[1], 0)):
        replay = run_two_port_passivity_controller(
            params,
            r.controller_forces[side],
            velocity,
            _shifted(r.input_energy[other], n),
        )
        np.testing.assert_array_equal(replay.modified_force, r.commands[side])
        np.testing.assert_array_equal(
            replay.dissipation_coefficient, r.dissipation_coefficient[side]
        )
        np.testing.assert_array_equal(replay.observed_energy, r.observed_energy[side])


def test_teleop_zero_delay_has_no_algebraic_loop():
    # E_in is feedthrough but not from remote_input_energy: N = 0 builds
    r, handles = teleop_run(delayed_teleoperator(delay=0.0), 1.0)
    assert handles.delay_steps == 0 and r.status == "completed"
    assert np.all(r.observed_energy >= -4 * EPS * np.max(r.input_energy))


def test_teleop_zoh_exact_accounting_also_stabilises():
    r, _ = teleop_run(delayed_teleoperator(), 5.0, accounting="zoh_exact")
    assert r.status == "completed"
    assert np.max(np.abs(r.master[0])) < 0.05


def test_teleop_pc_is_deterministic(pc_run):
    # A second, independent build (1 s) repeats the shared run's first second
    # bit for bit.
    a, _ = teleop_run(delayed_teleoperator(), 1.0)
    b, _ = pc_run
    n = a.t.size
    assert n == 1000
    np.testing.assert_array_equal(a.master, b.master[:, :n])
    np.testing.assert_array_equal(a.observed_energy, b.observed_energy[:, :n])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"architecture": "wave_variable"}, "four-channel"),
        ({"environment": EnvironmentConfig(kind="port")}, "port"),
        ({"continuous_controller": True}, "continuous_controller"),
    ],
)
def test_teleop_config_errors(change, match):
    cfg = TeleoperationConfig(**change)
    with pytest.raises(ValueError, match=match):
        MakeTeleoperationPassivityDiagram(TeleoperationPassivityConfig(cfg))


def test_teleop_flag_and_accounting_errors():
    with pytest.raises(TypeError, match="credit_device_damping"):
        MakeTeleoperationPassivityDiagram(
            TeleoperationPassivityConfig(credit_device_damping=1)
        )
    with pytest.raises(ValueError, match="accounting"):
        MakeTeleoperationPassivityDiagram(TeleoperationPassivityConfig(accounting="x"))


def test_registered():
    for name in ("haptic_passivity_controller", "teleoperation_passivity_controller"):
        assert name in DIAGRAMS
        _, handles = DIAGRAMS[name]()
        assert math.isclose(handles.time_step, T)
