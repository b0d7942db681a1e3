"""OperatorDampingEstimator: the Drake form of eqs. (4.2)–(4.3) (thesis §4.3.2).

Structure, one-step updates (``EvalUniquePeriodicDiscreteUpdate`` with
``FixValue``, as Drake's ``primitives_test.py``), sample-by-sample agreement
with :func:`teleop_drake.estimation.min_operator_damping`, and a closed loop:
an operator hand ``(M, B, K)`` held rigidly on a device of mass ``m_d``,

    (M + m_d) q̈ + B q̇ + K q = u(t),

driven by a seeded multi-sine ``u``. The hand's passive force follows from
the device equation ``m_d q̈ = u − G``:

    G = M q̈ + B q̇ + K q = (M u + m_d (B q̇ + K q)) / (M + m_d),

a linear output of the plant's state and input, fed to the estimator.
"""

import inspect
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    LinearSystem,
    LogVectorOutput,
    MatrixGain,
    Sine,
    VectorLogSink,
)

from teleop_drake.estimation import min_operator_damping
from teleop_drake.systems import (
    OperatorDampingEstimator,
    OperatorDampingEstimatorConfig,
)

H = 1e-3  # s, the thesis's 1 kHz loop (§5.7.1)
SENSOR_RESOLUTION = 0.125  # N, the ATI Nano-25's 1/8 N (§5.7.1)
DEVICE_MASS = 0.5  # kg
FREQUENCIES_HZ = np.linspace(0.5, 5.0, 10)  # the multi-sine's "rich" band
FORCE_AMPLITUDE = 1.0  # N per sine: hand motion of a few cm
WINDOW_SEC = 4.0
DURATION = 8.0  # s: 2 windows; the estimates have settled by 5.4 s


@dataclass
class HandDeviceHandles:
    """What :func:`make_hand_device_diagram` added (loggers and systems)."""

    plant: LinearSystem
    estimator: OperatorDampingEstimator
    estimate_log: VectorLogSink  # damping_estimate (N·s/m)
    plant_log: VectorLogSink  # [q̇ (m/s), G (N), q (m)]


def make_hand_device_diagram(mass, damping, stiffness, phases, params):
    """Hand (kg, N·s/m, N/m) on the device, multi-sine ``u``, estimator, loggers.

    The plant ``x = [q, q̇]`` outputs ``[q̇, G, q]``; ``phases`` (rad) are the
    multi-sine's, one per ``FREQUENCIES_HZ``.
    """
    total = mass + DEVICE_MASS
    plant = LinearSystem(
        A=[[0.0, 1.0], [-stiffness / total, -damping / total]],
        B=[[0.0], [1.0 / total]],
        C=[
            [0.0, 1.0],
            [DEVICE_MASS * stiffness / total, DEVICE_MASS * damping / total],
            [1.0, 0.0],
        ],
        D=[[0.0], [mass / total], [0.0]],
    )
    builder = DiagramBuilder()
    builder.AddNamedSystem("hand_on_device", plant)
    omega = 2 * np.pi * FREQUENCIES_HZ
    sines = builder.AddNamedSystem(
        "sines", Sine(np.full(omega.size, FORCE_AMPLITUDE), omega, np.asarray(phases))
    )
    force_sum = builder.AddNamedSystem("u", MatrixGain(np.ones((1, omega.size))))
    split = builder.AddNamedSystem("split", Demultiplexer(3, 1))
    estimator = builder.AddNamedSystem("estimator", OperatorDampingEstimator(params))
    builder.Connect(sines.get_output_port(0), force_sum.get_input_port())
    builder.Connect(force_sum.get_output_port(), plant.get_input_port())
    builder.Connect(plant.get_output_port(), split.get_input_port())
    builder.Connect(split.get_output_port(0), estimator.get_velocity_input_port())
    builder.Connect(split.get_output_port(1), estimator.get_force_input_port())
    estimate_log = LogVectorOutput(
        estimator.get_damping_estimate_output_port(), builder, publish_period=H
    )
    plant_log = LogVectorOutput(plant.get_output_port(), builder, publish_period=H)
    diagram = builder.Build()
    diagram.set_name("hand_device_estimator")
    return diagram, HandDeviceHandles(plant, estimator, estimate_log, plant_log)


def simulate(mass, damping, stiffness, rng, holding_threshold=0.0, duration=DURATION):
    """Run the closed loop; return ``(logged P̂, [q̇, G, q])`` at ``t_k = k h``."""
    params = OperatorDampingEstimatorConfig(H, WINDOW_SEC, holding_threshold)
    phases = rng.uniform(0, 2 * np.pi, FREQUENCIES_HZ.size)
    diagram, handles = make_hand_device_diagram(
        mass, damping, stiffness, phases, params
    )
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    est_log = handles.estimate_log.FindLog(context)
    plant_log = handles.plant_log.FindLog(context)
    np.testing.assert_array_equal(
        est_log.sample_times(), np.arange(est_log.num_samples()) * H
    )
    return est_log.data()[0], plant_log.data()


def step(system, context, force, velocity):
    """One periodic update with the inputs fixed; returns the new estimate."""
    system.get_force_input_port().FixValue(context, [force])
    system.get_velocity_input_port().FixValue(context, [velocity])
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    return system.get_damping_estimate_output_port().Eval(context)[0]


# ------------------------------------------------------------- structure


def test_ports_state_and_event_structure():
    params = OperatorDampingEstimatorConfig(
        time_step=0.01, window_sec=0.5, holding_threshold=0.2
    )
    system = OperatorDampingEstimator(params)
    assert system.num_input_ports() == 2 and system.num_output_ports() == 1
    assert system.get_force_input_port().get_name() == "force"
    assert system.get_velocity_input_port().get_name() == "velocity"
    assert system.get_damping_estimate_output_port().get_name() == "damping_estimate"
    assert system.get_force_input_port().size() == 1
    assert system.get_velocity_input_port().size() == 1
    assert system.get_damping_estimate_output_port().size() == 1
    assert not system.HasAnyDirectFeedthrough(), "output must depend on state only"
    assert system.window_samples() == 50
    assert system.release_samples() == 5, "default 0.05 s at h = 0.01 s"
    context = system.CreateDefaultContext()
    assert context.num_discrete_state_groups() == 3
    assert context.get_discrete_state(0).size() == 1, "estimate group"
    assert context.get_discrete_state(1).size() == 2 * 50 + 3, "rings + slot, run, min"
    assert context.get_discrete_state(2).get_value().tolist() == [5.0], (
        "sub-threshold count starts saturated: released before t = 0"
    )
    timing = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == 0.01 and timing.offset_sec() == 0.0
    assert system.get_damping_estimate_output_port().Eval(context)[0] == 0.0


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("time_step", 0.0, "time_step must be finite and > 0"),
        ("time_step", np.nan, "time_step must be finite and > 0"),
        ("window_sec", 5e-4, "window_sec must be finite and ≥ time_step"),
        ("window_sec", np.inf, "window_sec must be finite and ≥ time_step"),
        ("holding_threshold", -1.0, "holding_threshold must be finite and ≥ 0"),
        ("release_sec", -1e-3, "release_sec must be finite and ≥ 0 s"),
        ("release_sec", np.nan, "release_sec must be finite and ≥ 0 s"),
        ("release_sec", np.inf, "release_sec must be finite and ≥ 0 s"),
    ],
)
def test_constructor_validates_params(field, value, match):
    params = OperatorDampingEstimatorConfig()
    setattr(params, field, value)
    with pytest.raises(ValueError, match=match):
        OperatorDampingEstimator(params)


# ------------------------------------------------------------ one step


def test_one_step_updates_by_hand():
    # n = 2 samples at h = 0.5 s, threshold 0.5 N. Exact binary arithmetic.
    system = OperatorDampingEstimator(OperatorDampingEstimatorConfig(0.5, 1.0, 0.5))
    context = system.CreateDefaultContext()
    memory = context.get_discrete_state(1).get_value()
    assert np.all(memory[:5] == 0.0) and memory[6] == np.inf
    assert step(system, context, 3.0, 2.0) == 0.0  # one sample: no complete window
    np.testing.assert_array_equal(
        context.get_discrete_state(1).get_value(),
        [3.0, 0.0, 2.0, 0.0, 1.0, 1.0, np.inf],
    )
    # W = (3·2 + 1·1)·0.5 = 3.5, V = (4 + 1)·0.5 = 2.5, W/V = 1.4
    assert step(system, context, 1.0, 1.0) == 3.5 / 2.5
    assert step(system, context, 4.0, 1.0) == 3.5 / 2.5  # W/V = 2.5: min keeps 1.4
    assert step(system, context, 0.25, 1.0) == 0.0  # |f| < 0.5 N: released
    assert context.get_discrete_state(1).get_value()[5:].tolist() == [0.0, np.inf]
    assert step(system, context, 2.0, 1.0) == 0.0  # regrasp, window straddles release
    assert step(system, context, -2.0, 1.0) == 0.0  # W/V = 0: estimate 0
    assert step(system, context, 6.0, 0.0) == 0.0  # V > 0, W/V = -1: clamped
    assert step(system, context, 6.0, 1.0) == 0.0  # min over the grasp stays -1


def test_release_default_matches_plain_function():
    default = inspect.signature(min_operator_damping).parameters["release_sec"]
    assert OperatorDampingEstimatorConfig().release_sec == default.default == 0.05


def test_one_step_release_debounce_by_hand():
    # n = 2, n_r = round(1.0 / 0.5) = 2 samples at h = 0.5 s, threshold 0.5 N:
    # one sub-threshold sample is a dip, two in a row a release. Exact
    # binary arithmetic; the plain function gives the same samples.
    params = OperatorDampingEstimatorConfig(0.5, 1.0, 0.5, release_sec=1.0)
    system = OperatorDampingEstimator(params)
    assert system.release_samples() == 2
    context = system.CreateDefaultContext()
    forces = [0.25, 3.0, 1.0, 0.25, 4.0, 0.0, 0.0, 2.0, 2.0]
    velocities = [1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    expected = [
        0.0,  # below at t = 0: released (count starts at n_r)
        0.0,  # grasped, one sample
        3.5 / 2.5,  # W = (6 + 1)·0.5, V = (4 + 1)·0.5
        0.625,  # dip, still grasped: W = (1 + 0.25)·0.5, V = 1
        0.625,  # W/V = 2.125: the minimum did not restart
        0.625,  # first sub-threshold sample: W/V = 2
        0.0,  # second in a row: released
        0.0,  # regrasp, window straddles the release
        2.0,  # minimum restarted
    ]
    counts = []
    for f, v, want in zip(forces, velocities, expected, strict=True):
        assert step(system, context, f, v) == want, (f, v)
        counts.append(context.get_discrete_state(2).GetAtIndex(0))
    assert counts == [2, 0, 0, 1, 0, 1, 2, 0, 0], "saturated sub-threshold count"
    plain = min_operator_damping(
        forces, velocities, 0.5, window_sec=1.0, holding_threshold=0.5, release_sec=1.0
    )
    np.testing.assert_array_equal(plain.estimate, expected)
    np.testing.assert_array_equal(plain.holding, np.array(counts) < 2)


def test_zero_motion_window_is_skipped():
    system = OperatorDampingEstimator(OperatorDampingEstimatorConfig(0.5, 1.0, 0.0))
    context = system.CreateDefaultContext()
    for _ in range(4):
        assert step(system, context, 1.0, 0.0) == 0.0
    assert context.get_discrete_state(1).get_value()[-1] == np.inf, (
        "V = 0 windows count"
    )


def test_nonfinite_input_raises():
    system = OperatorDampingEstimator(OperatorDampingEstimatorConfig())
    context = system.CreateDefaultContext()
    system.get_force_input_port().FixValue(context, [np.nan])
    system.get_velocity_input_port().FixValue(context, [1.0])
    with pytest.raises(ValueError, match="force and velocity must be finite"):
        system.EvalUniquePeriodicDiscreteUpdate(context)


@pytest.mark.parametrize("release_sec", [0.0, 0.05])
def test_matches_plain_function_sample_by_sample(rng, release_sec):
    # Grasped noise with damping-like, active and released stretches, n = 25;
    # release_sec = 0.05 s is n_r = 5 samples at h = 0.01 s.
    n_samples = 600
    params = OperatorDampingEstimatorConfig(0.01, 0.25, 0.3, release_sec)
    velocity = rng.normal(size=n_samples)
    force = 3.0 * velocity + rng.normal(scale=2.0, size=n_samples)
    force[150:170] = 0.1 * rng.normal(size=20)  # released (|f| < 0.3 N)
    force[300:400] = -velocity[300:400]  # active operator
    force[450:460] = 0.0
    velocity[500:540] = 0.0  # V = 0 windows
    force[500:540] = 1.0
    plain = min_operator_damping(
        force,
        velocity,
        params.time_step,
        window_sec=params.window_sec,
        holding_threshold=params.holding_threshold,
        release_sec=params.release_sec,
    )
    expected = plain.estimate
    below = np.abs(force) < params.holding_threshold
    if release_sec > 0:  # the debounce is exercised both ways
        assert np.any(plain.holding & below), "short dips bridged"
        # Released from the 5th sub-threshold sample in a row. The seeded
        # noise puts one 0.32 N sample at 156 inside [150, 170), so that
        # stretch releases at 154 and again at 161; [450, 460) at 454.
        np.testing.assert_array_equal(
            np.flatnonzero(~plain.holding), np.r_[154:156, 161:170, 454:460]
        )
    else:
        np.testing.assert_array_equal(plain.holding, ~below)
    assert (
        expected.max() > 1.0
        and np.any(expected[:150] == 0)
        and expected[170:].max() > 1
    )
    system = OperatorDampingEstimator(params)
    context = system.CreateDefaultContext()
    got = np.array(
        [step(system, context, f, v) for f, v in zip(force, velocity, strict=True)]
    )
    # Ring-buffer sums against cumulative-sum differences: ~n_samples·eps·|C|.
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


# ----------------------------------------------------------- closed loop

OPERATORS = [  # M (kg), B (N·s/m), K (N/m)
    (1.0, 2.0, 100.0),
    (2.0, 5.0, 300.0),
    (0.5, 10.0, 50.0),
]


# At the sensor resolution every operator's estimate is asserted bit-identical to
# the threshold-0 one, so every threshold-0 assertion below holds on that data; the
# threshold-0 block itself (in-loop log = offline run) runs for the first operator
# in the default tier and for the others in the slow tier.
CLOSED_LOOP_CASES = [
    (*op, threshold)
    if threshold > 0 or op == OPERATORS[0]
    else pytest.param(*op, threshold, marks=pytest.mark.slow)
    for op in OPERATORS
    for threshold in (0.0, SENSOR_RESOLUTION)
]


@pytest.mark.parametrize(
    "mass, damping, stiffness, holding_threshold", CLOSED_LOOP_CASES
)
def test_closed_loop_estimate_bounds_and_approaches_damping(
    rng, mass, damping, stiffness, holding_threshold
):
    logged, (velocity, force, position) = simulate(
        mass, damping, stiffness, rng, holding_threshold
    )
    n = round(WINDOW_SEC / H)
    # Timing: the log at t_k precedes the update at t_k, so it holds P̂_{k−1}.
    plain = min_operator_damping(
        force,
        velocity,
        H,
        window_sec=WINDOW_SEC,
        holding_threshold=holding_threshold,
    )
    assert logged[0] == 0.0
    np.testing.assert_allclose(logged[1:], plain.estimate[:-1], rtol=0, atol=1e-12)
    if holding_threshold > 0:
        # G crosses zero (no preload): 40–49 dips below 0.125 N, the longest
        # 37, 22 and 14 ms (measured), all shorter than the default release
        # (50 samples) and none at t = 0. So every sample is grasped and the
        # estimate is bit-identical to the threshold-0 one.
        below = np.abs(force) < holding_threshold
        edges = np.diff(np.concatenate(([0], below, [0])).astype(int))
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        assert runs.size > 20 and runs.max() < 50 and not below[0], runs
        assert plain.holding.all()
        ungated = min_operator_damping(
            force, velocity, H, window_sec=WINDOW_SEC, holding_threshold=0.0
        )
        np.testing.assert_array_equal(plain.estimate, ungated.estimate)
        # The per-sample grasp test (release_sec = 0) releases at every
        # crossing, less than 4 s apart: the estimate never leaves 0.
        per_sample = min_operator_damping(
            force,
            velocity,
            H,
            window_sec=WINDOW_SEC,
            holding_threshold=holding_threshold,
            release_sec=0.0,
        )
        assert np.all(per_sample.estimate == 0.0)

    # Energy identity W/V = B + ΔE/V from the logged state alone (not from G):
    # window of samples j..j+n−1 spans [t_j, t_{j+n}].
    energy = 0.5 * mass * velocity**2 + 0.5 * stiffness * position**2
    cumulative = np.concatenate(([0.0], np.cumsum(velocity**2 * H)))
    speed2 = cumulative[n:-1] - cumulative[: -n - 1]
    drop = energy[n:] - energy[:-n]
    predicted = damping + np.minimum.accumulate(drop / speed2)
    # The sums are rectangle rules of ∫ G q̇ and ∫ q̇²: ΔE is off by at most
    # h·max|Ė| (Euler–Maclaurin end terms), plus RK3's ~1e-8 relative state
    # error. Measured: 1.4e-3, 2.7e-3, 7.2e-4 against 5.7e-3, 1.1e-2, 8.7e-3.
    e_dot = np.abs(np.gradient(energy, H)).max()
    np.testing.assert_allclose(
        plain.estimate[n - 1 : -1],
        np.maximum(predicted, 0),
        rtol=0,
        atol=H * e_dot / speed2.min(),
    )

    # From rest the first windows gain energy (W/V ≥ B); once a window has lost
    # operator energy (by more than the quadrature error), P̂ < B for good.
    # Window j (samples j..j+n−1) gives P̂_{j+n−1}, logged at index j + n.
    # Measured: such windows first end at 5.02 s, 5.04 s and 4.13 s.
    first_drop = n + np.argmax(drop < -H * e_dot)
    assert first_drop * H < 1.5 * WINDOW_SEC
    assert logged[first_drop:].max() < damping
    # Rich motion, windows of 4 s: measured 12.4 %, 7.2 % and 0.5 % below B.
    assert 0.85 * damping < logged[-1] <= damping


@pytest.mark.parametrize("holding_threshold", [0.0, 0.125])
def test_released_device_estimates_exactly_zero(rng, holding_threshold):
    # M = B = K = 0: G = 0 exactly, the device moves freely under u.
    # 0.125 N is the force sensor's resolution (§5.7.1).
    logged, (velocity, force, _) = simulate(0.0, 0.0, 0.0, rng, holding_threshold, 6.0)
    assert np.all(force == 0.0) and np.abs(velocity).max() > 0.01
    assert np.all(logged == 0.0)


def test_closed_loop_is_deterministic():
    # Same seed, same phases: bit-identical logs (no hidden randomness).
    runs = [
        simulate(1.0, 2.0, 100.0, np.random.default_rng(7), duration=1.0)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
