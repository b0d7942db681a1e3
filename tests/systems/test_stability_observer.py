"""StabilityObserver, GainScheduler, scheduled P–P controller (thesis §9.2.1, §4.6).

Structure (names, sizes, no direct feedthrough), one-step updates with
``EvalUniquePeriodicDiscreteUpdate`` and ``FixValue`` against the numpy
cores, the scheduled controller against the LTI four-channel controller at a
constant gain, and a short simulation of estimate → observer → scheduler →
controller whose gain trajectory is the numpy schedule of the logged
margins.
"""

import importlib

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial
from scipy.signal import lfilter

from teleop_drake.systems.controllers import MakeFourChannelController
from teleop_drake.systems.stability_observer import (
    GainScheduler,
    GainSchedulerConfig,
    ScheduledForcePositionConfig,
    ScheduledMasterController,
    ScheduledPositionPositionConfig,
    StabilityObserver,
    StabilityObserverConfig,
)
from teleop_drake.twoport import four_channel_network
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    GainSchedule,
    box_from_estimate,
    box_from_hunt_crossley,
)

LAW = ScheduledPositionPositionConfig()
OMEGA = np.logspace(-1, 3, 80)  # rad/s
KC = np.linspace(1.0, 25000 / 630, 12)  # §4.6: Kc ∈ [1, 39.68]


@pytest.fixture(scope="module")
def evaluator():
    return BiasMarginEvaluator.from_gain_family(
        lambda k: four_channel_network(OMEGA, LAW.architecture(k)), KC
    )


def update(system, context):
    """One periodic update in place."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


# ------------------------------------------------------------- structure


def test_observer_structure(evaluator):
    kv = StabilityObserver(evaluator, StabilityObserverConfig())
    assert [kv.get_input_port(i).get_name() for i in range(kv.num_input_ports())] == [
        "environment_estimate",
        "estimate_uncertainty",
        "operator_damping",
    ]
    assert kv.get_environment_estimate_input_port().size() == 2
    assert kv.get_estimate_uncertainty_input_port().size() == 2
    assert kv.get_operator_damping_input_port().size() == 1
    assert kv.get_margin_output_port().get_name() == "margin"
    assert kv.get_margin_output_port().size() == KC.size
    assert not kv.HasAnyDirectFeedthrough(), "margin must depend on state only"
    assert kv.evaluator() is evaluator
    with pytest.raises(RuntimeError, match="hunt_crossley"):
        kv.get_penetration_input_port()
    hc = StabilityObserver(
        evaluator, StabilityObserverConfig(environment_model="hunt_crossley")
    )
    assert [hc.get_input_port(i).get_name() for i in range(hc.num_input_ports())] == [
        "environment_estimate",
        "estimate_uncertainty",
        "penetration",
        "velocity",
        "operator_damping",
    ]
    assert hc.get_environment_estimate_input_port().size() == 3
    assert (
        hc.get_penetration_input_port().size()
        == hc.get_velocity_input_port().size()
        == 1
    )
    assert not hc.HasAnyDirectFeedthrough()
    ctx = kv.CreateDefaultContext()
    # before initialization: "not observed"
    np.testing.assert_array_equal(kv.get_margin_output_port().Eval(ctx), -np.inf)
    assert kv.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.01


def test_scheduler_and_controller_structure():
    sch = GainScheduler(KC, GainSchedulerConfig())
    assert sch.get_margin_input_port().get_name() == "margin"
    assert sch.get_margin_input_port().size() == KC.size
    assert sch.get_gain_output_port().get_name() == "gain"
    assert sch.get_current_margin_output_port().get_name() == "current_margin"
    assert not sch.HasAnyDirectFeedthrough()
    ctx = sch.CreateDefaultContext()
    assert (
        sch.get_gain_output_port().Eval(ctx)[0] == 1.0
    )  # initial_gain (§4.6's Kc = 1)
    ctl = ScheduledMasterController(LAW)
    assert ctl.get_measurements_input_port().get_name() == "measurements"
    assert ctl.get_measurements_input_port().size() == 4
    assert ctl.get_gain_input_port().get_name() == "gain"
    assert ctl.get_force_output_port().get_name() == "force"
    assert not ctl.HasAnyDirectFeedthrough()
    assert ctl.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == LAW.time_step


# ------------------------------------------------------------- one step


def test_observer_step_kelvin_voigt(evaluator):
    obs = StabilityObserver(
        evaluator, StabilityObserverConfig(n_sigma=2.0, mass=(0, 0.1))
    )
    ctx = obs.CreateDefaultContext()
    obs.get_environment_estimate_input_port().FixValue(ctx, [1500.0, 30.0])
    # optional ports unconnected: σ = 0, P = 0
    update(obs, ctx)
    expected = evaluator.margin(
        box_from_estimate(1500.0, 30.0, 0.0, 0.0, 2.0, (0, 0.1)), 0.0
    )
    np.testing.assert_array_equal(obs.get_margin_output_port().Eval(ctx), expected)
    obs.get_estimate_uncertainty_input_port().FixValue(ctx, [200.0, 4.0])
    obs.get_operator_damping_input_port().FixValue(ctx, [50.0])
    box = obs.impedance_box(ctx)
    assert box == box_from_estimate(1500.0, 30.0, 200.0, 4.0, 2.0, (0, 0.1))
    update(obs, ctx)
    np.testing.assert_array_equal(
        obs.get_margin_output_port().Eval(ctx), evaluator.margin(box, 50.0)
    )


def test_observer_step_hunt_crossley(evaluator):
    obs = StabilityObserver(
        evaluator, StabilityObserverConfig(environment_model="hunt_crossley")
    )
    ctx = obs.CreateDefaultContext()
    obs.get_environment_estimate_input_port().FixValue(ctx, [2000.0, 4000.0, 1.5])
    obs.get_estimate_uncertainty_input_port().FixValue(ctx, [100.0, 300.0, 0.05])
    obs.get_penetration_input_port().FixValue(ctx, [0.01])
    obs.get_velocity_input_port().FixValue(ctx, [-0.05])
    obs.get_operator_damping_input_port().FixValue(ctx, [10.0])
    update(obs, ctx)
    box = box_from_hunt_crossley(
        2000.0, 4000.0, 1.5, 0.01, -0.05, 100.0, 300.0, 0.05, 3.0
    )
    np.testing.assert_array_equal(
        obs.get_margin_output_port().Eval(ctx), evaluator.margin(box, 10.0)
    )


def test_observer_update_errors(evaluator):
    obs = StabilityObserver(evaluator, StabilityObserverConfig())
    ctx = obs.CreateDefaultContext()
    obs.get_environment_estimate_input_port().FixValue(ctx, [np.nan, 1.0])
    with pytest.raises(ValueError, match="stiffness must be finite"):
        obs.EvalUniquePeriodicDiscreteUpdate(ctx)
    obs.get_environment_estimate_input_port().FixValue(ctx, [1.0, 1.0])
    obs.get_estimate_uncertainty_input_port().FixValue(ctx, [1.0, -1.0])
    with pytest.raises(ValueError, match="damping_sigma must be finite and ≥ 0"):
        obs.EvalUniquePeriodicDiscreteUpdate(ctx)
    obs.get_estimate_uncertainty_input_port().FixValue(ctx, [1.0, 1.0])
    obs.get_operator_damping_input_port().FixValue(ctx, [-2.0])
    with pytest.raises(ValueError, match="operator damping must be finite and ≥ 0"):
        obs.EvalUniquePeriodicDiscreteUpdate(ctx)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"time_step": 0.0}, "time_step must be a finite period > 0 s"),
        ({"n_sigma": -1.0}, "n_sigma must be finite and ≥ 0"),
        ({"environment_model": "spring"}, "environment_model must be one of"),
        ({"mass": (0.2, 0.1)}, "mass must satisfy 0 ≤ low ≤ high"),
    ],
)
def test_observer_params_errors(evaluator, kwargs, match):
    with pytest.raises(ValueError, match=match):
        StabilityObserver(evaluator, StabilityObserverConfig(**kwargs))


def test_observer_needs_an_evaluator():
    with pytest.raises(TypeError, match="BiasMarginEvaluator"):
        StabilityObserver(None, StabilityObserverConfig())


def test_scheduler_step():
    params = GainSchedulerConfig(
        threshold=0.0,
        hysteresis=0.01,
        max_rate=50.0,
        time_step=0.02,
        initial_gain=KC[3],
    )
    sch = GainScheduler(KC, params)
    core = GainSchedule(KC, 0.0, 0.01, 50.0, 0.02)
    ctx = sch.CreateDefaultContext()
    rng = np.random.default_rng(3)
    g = KC[3]
    for _ in range(40):
        m = rng.normal(0.02, 0.05, KC.size)
        sch.get_margin_input_port().FixValue(ctx, m)
        update(sch, ctx)
        g = core.step(g, m)
        assert sch.get_gain_output_port().Eval(ctx)[0] == g
        assert sch.get_current_margin_output_port().Eval(ctx)[0] == core.margin_at(g, m)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"initial_gain": 0.5},
            r"initial_gain must lie in the candidate range \[1, 39.6825",
        ),
        ({"time_step": -1.0}, "time_step must be finite and > 0"),
        ({"max_rate": 0.0}, "max_rate must be > 0"),
        ({"hysteresis": -1.0}, "hysteresis must be finite and ≥ 0"),
    ],
)
def test_scheduler_params_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GainScheduler(KC, GainSchedulerConfig(**kwargs))


def run_controller(system, inputs, gains):
    """Step a master controller through ``inputs`` (n, 4); return the held outputs.

    ``gains`` (n,) feeds the ``gain`` port of the scheduled block; an LTI
    ``MakeFourChannelController`` block has a single input and ignores it.
    """
    ctx = system.CreateDefaultContext()
    scheduled = isinstance(system, ScheduledMasterController)
    out = []
    for u, g in zip(inputs, gains, strict=True):
        if scheduled:
            system.get_gain_input_port().FixValue(ctx, [g])
            system.get_measurements_input_port().FixValue(ctx, u)
        else:
            system.get_input_port().FixValue(ctx, u)
        update(system, ctx)
        out.append(system.get_output_port().Eval(ctx)[0])
    return np.array(out)


@pytest.mark.parametrize("discretisation", ["bilinear", "zoh", "backward_diff"])
@pytest.mark.parametrize("kc", [1.0, 7.3, 25000 / 630])
def test_constant_gain_equals_the_lti_controller(rng, kc, discretisation):
    """At a constant Kc: ``MakeFourChannelController`` of ``architecture(Kc)``.

    400 steps of seeded random measurements. The LTI block filters xh and
    xe(t-Td) in two states, this one filters their difference in one: the
    same transfer function, so equal up to round-off of the recursion
    (outputs ~1e4 N for unit inputs; tolerance 1e-9 relative).
    """
    law = ScheduledPositionPositionConfig(discretisation=discretisation)
    lti = MakeFourChannelController(
        law.architecture(kc), "master", law.time_step, discretisation
    )
    inputs = rng.normal(size=(400, 4))
    scheduled = run_controller(ScheduledMasterController(law), inputs, np.full(400, kc))
    reference = run_controller(lti, inputs, np.full(400, kc))
    np.testing.assert_allclose(
        scheduled, reference, rtol=1e-9, atol=1e-9 * np.abs(reference).max()
    )


@pytest.mark.parametrize("discretisation", ["bilinear", "zoh"])
@pytest.mark.parametrize("kf", [0.05, 0.37, 1.0])
def test_force_position_constant_gain_equals_the_lti_controller(
    rng, kf, discretisation
):
    """At a constant Kf: ``MakeFourChannelController`` of ``architecture(Kf)``.

    The scheduled block realises ``Cm`` and ``C2`` as two parts, the LTI
    block as one system of the same blocks: equal up to round-off of the
    recursions (tolerance 1e-9 relative to the largest output).
    """
    law = ScheduledForcePositionConfig(master_kp=30.0, discretisation=discretisation)
    lti = MakeFourChannelController(
        law.architecture(kf), "master", law.time_step, discretisation
    )
    inputs = rng.normal(size=(400, 4))
    scheduled = run_controller(ScheduledMasterController(law), inputs, np.full(400, kf))
    reference = run_controller(lti, inputs, np.full(400, kf))
    np.testing.assert_allclose(
        scheduled, reference, rtol=1e-9, atol=1e-9 * np.abs(reference).max()
    )


def test_force_position_gain_scales_the_reflected_force(rng):
    """A varying Kf multiplies the filtered delayed force only (class Notes).

    With ``Cm = 0`` the command is ``−Kf_k`` times the Tustin-filtered
    ``Fe(t−Td)``, ``1/(τf s + 1)`` → ``(1 + z⁻¹)/((1 + 2τf/T) + (1 − 2τf/T) z⁻¹)``
    run by ``lfilter``; the position inputs are ignored. Tolerance 1e-10
    relative: two recursions of one stable first-order filter.
    """
    law = ScheduledForcePositionConfig(master_kd=0.0, master_kp=0.0)
    inputs = rng.normal(size=(80, 4))
    kf = rng.uniform(0.05, 1.0, 80)
    got = run_controller(ScheduledMasterController(law), inputs, kf)
    ratio = 2 * law.force_filter_tau / law.time_step
    low = lfilter([1 / (1 + ratio)] * 2, [1.0, (1 - ratio) / (1 + ratio)], inputs[:, 3])
    np.testing.assert_allclose(
        got, -kf * low, rtol=1e-10, atol=1e-10 * np.abs(low).max()
    )


def test_gain_scales_the_filter_outputs(rng):
    """A varying Kc multiplies gain-independent filter outputs (Notes of the class).

    Independent reference: the Tustin transfer function of ``1/(τ s + 1)``,
    ``(1 + z⁻¹)/((1 + 2τ/T) + (1 − 2τ/T) z⁻¹)``, run by ``lfilter`` on
    ``e = xh − xe``; the derivative branch is ``(e − low)/τ`` (Tustin is
    linear in the transfer function). Tolerance 1e-10 relative: two
    recursions of the same stable first-order filter.
    """
    law = ScheduledPositionPositionConfig()
    inputs = rng.normal(size=(60, 4))
    kc = rng.uniform(1, 39, 60)
    got = run_controller(ScheduledMasterController(law), inputs, kc)
    ratio = 2 * law.filter_tau / law.time_step
    e = inputs[:, 0] - inputs[:, 2]
    low = lfilter([1 / (1 + ratio)] * 2, [1.0, (1 - ratio) / (1 + ratio)], e)
    derivative = (e - low) / law.filter_tau
    expected = -(29.4 * np.sqrt(kc) * derivative + 630 * kc * low)
    np.testing.assert_allclose(
        got, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max()
    )


def test_controller_errors():
    with pytest.raises(
        ValueError, match="filter_tau must be a finite time constant > 0"
    ):
        ScheduledMasterController(ScheduledPositionPositionConfig(filter_tau=0))
    with pytest.raises(ValueError, match="discretisation must be one of"):
        ScheduledMasterController(
            ScheduledPositionPositionConfig(discretisation="magic")
        )
    with pytest.raises(ValueError, match="time_step must be a finite period > 0"):
        ScheduledMasterController(ScheduledPositionPositionConfig(time_step=0))
    with pytest.raises(ValueError, match="master_kp must be finite and ≥ 0"):
        ScheduledMasterController(ScheduledPositionPositionConfig(master_kp=-1))
    with pytest.raises(ValueError, match="gain must be finite and > 0"):
        LAW.architecture(0.0)
    with pytest.raises(ValueError, match=r"gain must be finite and > 0 \(Kf"):
        ScheduledForcePositionConfig().architecture(float("nan"))
    with pytest.raises(ValueError, match="slave_kd must be finite and ≥ 0"):
        ScheduledMasterController(ScheduledForcePositionConfig(slave_kd=-1.0))
    ctl = ScheduledMasterController(LAW)
    ctx = ctl.CreateDefaultContext()
    ctl.get_measurements_input_port().FixValue(ctx, np.zeros(4))
    ctl.get_gain_input_port().FixValue(ctx, [-1.0])
    with pytest.raises(ValueError, match="gain must be finite and > 0"):
        ctl.EvalUniquePeriodicDiscreteUpdate(ctx)


# ------------------------------------------------------------- simulation


def test_short_simulation_follows_the_schedule(evaluator):
    """Estimate → observer → scheduler → controller, 3 s, P = 0 → 268 → 0 N·s/m.

    Box K = 800 ± 3·80 N/m, B = 20 ± 3·2 N·s/m. Observer, scheduler (max
    rate 50/s: 0.5 per 10 ms step) and loggers at 100 Hz. A log at ``t_k``
    publishes before the updates at ``t_k``, and the scheduler's update at
    ``t_k`` reads the margins the observer holds from ``t_{k-1}`` (the log),
    so the logged gain is the numpy :meth:`GainSchedule.run` of the logged
    margins, exactly. Physics: at P = 0 only Kc = 1 is BIAS for this box
    (margins of the others ≤ -0.05); at P = 268 every candidate is (fig. 4.6:
    Kc_max = 43.8 even for the whole passive set). P steps at t = 0.5 s:
    the observer sees it at update 50, the scheduler at update 51, so
    gains[k] = 1 + 0.5 (k - 51) from k = 52, capped at 39.68 from k = 129;
    P returns to 0 at update 200 and the gain drops to 1 at update 201.
    """
    time_step, duration = 0.01, 3.0
    b = DiagramBuilder()
    obs = b.AddNamedSystem(
        "observer",
        StabilityObserver(evaluator, StabilityObserverConfig(time_step=time_step)),
    )
    sch = b.AddNamedSystem(
        "scheduler",
        GainScheduler(
            KC, GainSchedulerConfig(threshold=-1e-9, max_rate=50.0, time_step=time_step)
        ),
    )
    ctl = b.AddNamedSystem("controller", ScheduledMasterController(LAW))
    est = b.AddNamedSystem("estimate", ConstantVectorSource([800.0, 20.0]))
    sig = b.AddNamedSystem("sigma", ConstantVectorSource([80.0, 2.0]))
    p_traj = PiecewisePolynomial.ZeroOrderHold(
        [0.0, 0.5, 2.0, 10.0], [[0.0, 268.0, 0.0, 0.0]]
    )
    damping = b.AddNamedSystem("operator_damping", TrajectorySource(p_traj))
    meas = b.AddNamedSystem("measurements", ConstantVectorSource([1e-3, 0.0, 0.0, 0.0]))
    b.Connect(est.get_output_port(), obs.get_environment_estimate_input_port())
    b.Connect(sig.get_output_port(), obs.get_estimate_uncertainty_input_port())
    b.Connect(damping.get_output_port(), obs.get_operator_damping_input_port())
    b.Connect(obs.get_margin_output_port(), sch.get_margin_input_port())
    b.Connect(sch.get_gain_output_port(), ctl.get_gain_input_port())
    b.Connect(meas.get_output_port(), ctl.get_measurements_input_port())
    margin_log = LogVectorOutput(
        obs.get_margin_output_port(), b, publish_period=time_step
    )
    gain_log = LogVectorOutput(sch.get_gain_output_port(), b, publish_period=time_step)
    force_log = LogVectorOutput(
        ctl.get_force_output_port(), b, publish_period=time_step
    )
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    log = gain_log.FindLog(ctx)
    np.testing.assert_allclose(
        log.sample_times(), np.arange(log.num_samples()) * time_step, atol=1e-12
    )
    margins = margin_log.FindLog(ctx).data().T  # row k: what update k reads
    gains = log.data()[0]  # gains[k] = g_{k-1}
    assert np.all(np.isfinite(margins)), "initialization computed the first margins"
    core = GainSchedule(KC, -1e-9, 0.0, 50.0, time_step)
    np.testing.assert_array_equal(gains[1:], core.run(1.0, margins[:-1]))
    k = np.arange(gains.size)
    np.testing.assert_array_equal(gains[:52], 1.0)
    ramp = (k >= 52) & (k < 129)
    np.testing.assert_allclose(gains[ramp], 1 + 0.5 * (k[ramp] - 51), rtol=1e-12)
    np.testing.assert_array_equal(gains[129:202], KC[-1])
    np.testing.assert_array_equal(gains[202:], 1.0)
    # the controller used the scheduled gain: um = -630 Kc e at steady state (e = 1 mm);
    # the filter has settled to round-off long before t = 1.5 s (τ = 2 ms)
    force = force_log.FindLog(ctx).data()[0]
    assert force[150] == pytest.approx(-630 * KC[-1] * 1e-3, rel=1e-9)
    assert force[250] == pytest.approx(-630 * 1.0 * 1e-3, rel=1e-9)


# ------------------------------------------------------------- docstrings


@pytest.mark.parametrize(
    "module",
    ["teleop_drake.twoport.observer", "teleop_drake.systems.stability_observer"],
)
def test_docstrings_cover_every_parameter(module):
    """The project's docstring check (``tests/test_docstrings.py``) on these modules."""
    check = importlib.import_module("test_docstrings").test_documented
    mod = importlib.import_module(module)
    assert mod.__doc__
    for name in mod.__all__:
        check(f"{module}.{name}", getattr(mod, name))
