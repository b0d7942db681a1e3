"""The adaptive teleoperation diagram (issue 8, thesis §9.2.1): structure, one step, closed loop.

Structure (ports, names, the three channels, no algebraic loop) for every
scheme; one :class:`EstimateUncertainty` step against its equations; a short
closed-loop run on a compressed soft → hard → soft schedule whose logged
gains are exactly the numpy :class:`GainSchedule` of the logged margins and
never rise while the margin of the gain in use is below the threshold;
determinism; configuration errors.
"""

import importlib
import math
from dataclasses import replace

import numpy as np
import pytest

from teleop_drake.diagrams.adaptive_teleoperation import (
    MakeAdaptiveTeleoperationDiagram,
    reaction_latency_bounds,
    simulate_adaptive_teleoperation,
)
from teleop_drake.diagrams.adaptive_teleoperation_config import (
    SCHEMES,
    AdaptiveTeleoperationConfig,
    make_margin_evaluator,
)
from teleop_drake.systems.environments import KelvinVoigtConfig
from teleop_drake.systems.estimate_uncertainty import (
    EstimateUncertainty,
    EstimateUncertaintyConfig,
)
from teleop_drake.systems.manipulators import ManipulatorConfig
from teleop_drake.systems.ports import unnamed_ports
from teleop_drake.systems.stability_observer import ScheduledForcePositionConfig
from teleop_drake.twoport import four_channel_network
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    GainSchedule,
    box_from_estimate,
)

# A coarse observer (10 candidates, 150 frequencies) keeps the closed-loop
# runs short; the physics is the experiment's.
SMALL = AdaptiveTeleoperationConfig(
    n_omega=150, gains=np.geomspace(0.05, 25000 / 630, 10).tolist()
)
# soft 0–2.2 s (the intent reaches the tissue at ≈ 0.25 s and its operating
# point at 1.9 s), hard 2.2–3.2 s, soft 3.2–3.4 s
SWITCHING = replace(
    SMALL,
    environment=replace(SMALL.environment, first_switch_time=2.2, switch_period=1.0),
)


# The force–position law of the experiment (C2 = Kf, master damping 20 N·s/m) on
# 8 candidates Kf ∈ [0.05, 1]; soft 0–1.6 s, hard 1.6–2.6 s
FORCE_POSITION = replace(
    SMALL,
    law=ScheduledForcePositionConfig(master_kd=20.0),
    gains=np.geomspace(0.05, 1.0, 8).tolist(),
    fixed_gain=1.0,
    environment=replace(SMALL.environment, first_switch_time=1.6, switch_period=1.0),
)


def _names(system, kind):
    n = system.num_input_ports() if kind == "in" else system.num_output_ports()
    port = system.get_input_port if kind == "in" else system.get_output_port
    return [port(i).get_name() for i in range(n)]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_builds_without_algebraic_loop(scheme):
    # Build() raises on an algebraic loop: every loop-closing output is a state
    diagram, handles = MakeAdaptiveTeleoperationDiagram(
        replace(SMALL, scheme=scheme), 2.0
    )
    base = ["master_state_and_force", "slave_state", "environment_force", "commands"]
    monitored = scheme in ("adaptive", "fixed")  # fixed keeps the monitor by default
    expected = base + (["gain", "margin", "environment_estimate"] if monitored else [])
    assert _names(diagram, "out") == expected
    assert diagram.num_input_ports() == 0
    names = [s.get_name() for s in diagram.GetSystems()]
    assert len(set(names)) == len(names) and all(names), names
    assert handles.time_step == 1e-3 and handles.delay_steps == 10
    assert (handles.observer is not None) == monitored
    assert (handles.passivity is not None) == (scheme == "passivity")


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_has_named_ports_and_no_packing_blocks(scheme):
    """Issue 12's port contract holds for the adaptive diagram too (every scheme)."""
    diagram, _ = MakeAdaptiveTeleoperationDiagram(replace(SMALL, scheme=scheme), 2.0)
    for system in diagram.GetSystems():
        assert unnamed_ports(system) == [], (system.get_name(), unnamed_ports(system))
        assert type(system).__name__ not in ("Multiplexer", "Demultiplexer", "Adder")


def test_adaptive_structure_and_channels():
    diagram, h = MakeAdaptiveTeleoperationDiagram(SMALL, 2.0)
    names = {s.get_name() for s in diagram.GetSystems()}
    # slave side: sensors, estimator, uncertainty; the estimate crosses the
    # channel to the master-side observer and scheduler
    for n in (
        "penetration_sensor",
        "force_sensor",
        "kv_sprls",
        "estimate_uncertainty",
        "delay_estimate_to_master",
        "delay_master_to_slave_position",
        "delay_master_to_slave_force",
        "delay_slave_to_master_position",
        "delay_slave_to_master_force",
        "stability_observer",
        "gain_scheduler",
        "master_controller",
        "slave_controller",
    ):
        assert n in names, n
    assert _names(h.observer, "in") == [
        "environment_estimate",
        "estimate_uncertainty",
        "operator_damping",
    ]
    assert h.observer.get_margin_output_port().size() == 10
    assert _names(h.master_controller, "in") == ["measurements", "gain"]
    assert h.gain_source is h.scheduler
    assert h.observer_period == 0.01
    ctx = diagram.CreateDefaultContext()
    # a fixed scheme keeps the monitor (same networks) unless told not to
    _, hf = MakeAdaptiveTeleoperationDiagram(replace(SMALL, scheme="fixed"), 2.0)
    assert hf.observer is not None and hf.scheduler is None
    _, hn = MakeAdaptiveTeleoperationDiagram(
        replace(SMALL, scheme="fixed", monitor=False), 2.0
    )
    assert hn.observer is None and hn.gain_source is not None
    assert ctx.num_continuous_states() == 4  # master and slave [x, v]


def test_slave_side_does_not_depend_on_the_gain():
    """The diagram builds the slave controller at ``gains[0]``: §4.6 scales the master only."""
    from teleop_drake.systems.controllers import MakeFourChannelController

    law = SMALL.law
    a, b = (
        MakeFourChannelController(
            law.architecture(k), "slave", 1e-3, law.discretisation
        )
        for k in (SMALL.gains[0], SMALL.gains[-1])
    )
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(a, m)(), getattr(b, m)())


def test_latency_bounds():
    # 2 T + Td + P_o and one more observer period (module docstring)
    lo, hi = reaction_latency_bounds(SMALL)
    assert lo == pytest.approx(0.022, abs=1e-15) and hi == pytest.approx(
        0.032, abs=1e-15
    )


def test_uncertainty_one_step():
    p = EstimateUncertaintyConfig(
        relative_stiffness=0.1,
        relative_damping=0.2,
        stiffness_floor=10.0,
        damping_floor=0.5,
        innovation_time_constant=0.2,
        min_penetration=1e-3,
    )
    block = EstimateUncertainty(p, 1e-3)
    assert _names(block, "in") == [
        "estimate",
        "prediction_error",
        "penetration",
        "contact",
    ]
    assert _names(block, "out") == ["uncertainty"]
    assert not block.HasAnyDirectFeedthrough()
    ctx = block.CreateDefaultContext()
    np.testing.assert_array_equal(
        block.get_uncertainty_output_port().Eval(ctx), [10.0, 0.5]
    )
    block.get_estimate_input_port().FixValue(ctx, [-300.0, 10.0])
    block.get_prediction_error_input_port().FixValue(ctx, [-2.0])
    block.get_penetration_input_port().FixValue(ctx, [4e-3])
    block.get_contact_input_port().FixValue(ctx, [1.0])
    ctx.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(ctx))
    # η = |e|/x = 500 N/m; σK = 0.1·|−300| + 10 + 500, σB = 0.2·10 + 0.5 (exact in binary
    # to one rounding each)
    np.testing.assert_allclose(
        block.get_uncertainty_output_port().Eval(ctx), [540.0, 2.5], rtol=1e-15
    )
    # out of contact: the peak decays by exp(−T/τ) and no new innovation enters;
    # below x0 the innovation is divided by x0
    block.get_contact_input_port().FixValue(ctx, [0.0])
    ctx.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(ctx))
    decayed = 500.0 * math.exp(-1e-3 / 0.2)
    assert block.get_uncertainty_output_port().Eval(ctx)[0] == pytest.approx(
        40.0 + decayed, rel=1e-14
    )
    block.get_contact_input_port().FixValue(ctx, [1.0])
    block.get_penetration_input_port().FixValue(ctx, [1e-4])
    block.get_prediction_error_input_port().FixValue(ctx, [1.0])
    ctx.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert block.get_uncertainty_output_port().Eval(ctx)[0] == pytest.approx(
        40.0 + 1000.0, rel=1e-14
    )  # 1 N / max(0.1 mm, 1 mm)
    block.get_prediction_error_input_port().FixValue(ctx, [math.nan])
    with pytest.raises(ValueError, match="prediction_error must be finite"):
        block.EvalUniquePeriodicDiscreteUpdate(ctx)


@pytest.fixture(scope="module")
def closed_loop():
    diagram, handles = MakeAdaptiveTeleoperationDiagram(SWITCHING, 3.5)
    return simulate_adaptive_teleoperation(diagram, handles, 3.4), handles


def test_closed_loop_gain_follows_the_schedule(closed_loop):
    res, h = closed_loop
    assert res.status == "completed", res.message
    sch = SWITCHING.scheduler
    stride = round(sch.time_step / SWITCHING.time_step)
    gains = res.gain[::stride][: res.margins.shape[0]]  # g_j after update j
    # update j reads the margins the observer held from update j−1 (row 0 at j = 0:
    # the observer's initialization equals its first update)
    read = np.vstack([res.margins[:1], res.margins[:-1]])
    core = GainSchedule(
        h.evaluator.gains, sch.threshold, sch.hysteresis, sch.max_rate, sch.time_step
    )
    np.testing.assert_array_equal(gains, core.run(sch.initial_gain, read))
    # the rule of the issue: never a rise while M(g_{j−1}) (margins read at j) < τ
    previous = np.concatenate([[sch.initial_gain], gains[:-1]])
    below = np.array(
        [
            core.margin_at(g, m) < sch.threshold
            for g, m in zip(previous, read, strict=True)
        ]
    )
    assert below.any(), "the hard inclusion must drive the margin below the threshold"
    assert np.all(gains[below] <= previous[below])
    # the scheduler's current_margin is M(g_j) with the margins it read
    np.testing.assert_array_equal(
        res.current_margin,
        [core.margin_at(g, m) for g, m in zip(gains, read, strict=True)],
    )


def test_closed_loop_reacts_to_the_hard_inclusion(closed_loop):
    res, _ = closed_loop
    T = SWITCHING.time_step
    k0 = round(2.2 / T)
    top = SWITCHING.gains[-1]
    assert res.gain[k0] == top, "on the soft tissue the adaptive gain reaches the top"
    drop = np.flatnonzero(res.gain[k0:] < top)[0] * T
    lo, hi = reaction_latency_bounds(SWITCHING)
    assert lo <= drop + 1e-9 and drop < hi + 1e-9
    hard = (res.t > 2.5) & (res.t < 3.2)
    assert res.gain[hard].max() < 0.2  # BIAS-safe on hard: Kc ≲ 0.1
    # the estimator sees the true stiffness (noisy sensors: 2 %)
    np.testing.assert_allclose(np.median(res.estimate[0, hard]), 1e4, rtol=0.02)
    assert np.all(res.stiffness[hard] == 1e4) and np.all(
        res.stiffness[res.t < 2.2] == 300
    )


def test_deterministic_and_seeded():
    def once(seed):
        d, h = MakeAdaptiveTeleoperationDiagram(replace(SMALL, seed=seed), 1.0)
        return simulate_adaptive_teleoperation(d, h, 0.5)

    a, b, c = once(0), once(0), once(1)
    for name in ("master", "slave", "gain", "estimate", "margins", "uncertainty"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(a.estimate, c.estimate), (
        "the seed drives the sensor noise"
    )


def test_evaluator_networks_carry_the_sampling_delay():
    """The observer's networks have the delay Td + T (``sampled_network_delay``)."""
    ev = make_margin_evaluator(SMALL)
    law = replace(SMALL.law, time_step=SMALL.time_step)
    box = box_from_estimate(1e4, 5.0, 1010.0, 1.0, 3.0)
    for delay, same in ((SMALL.delay + SMALL.time_step, True), (SMALL.delay, False)):
        ref = BiasMarginEvaluator.from_gain_family(
            lambda k, d=delay: four_channel_network(
                ev.omega, law.architecture(k).with_delay(d)
            ),
            SMALL.gains,
        )
        got, expected = ev.margin(box, 5.0), ref.margin(box, 5.0)
        # the same networks give identical margins; one sample less delay does not
        assert np.array_equal(got, expected) == same, delay


def test_force_position_scheme_lowers_kf_on_hard():
    """F–P: full reflection Kf = 1 on soft, a drop within the latency bounds on hard."""
    d, h = MakeAdaptiveTeleoperationDiagram(FORCE_POSITION, 2.7)
    res = simulate_adaptive_teleoperation(d, h, 2.6)
    assert res.status == "completed", res.message
    T = FORCE_POSITION.time_step
    k0 = round(1.6 / T)
    assert res.gain[k0] == 1.0, "on the soft tissue the adaptive Kf reaches 1"
    drop = np.flatnonzero(res.gain[k0:] < 1.0)[0] * T
    lo, hi = reaction_latency_bounds(FORCE_POSITION)
    assert lo <= drop + 1e-9 and drop < hi + 1e-9
    hard = (res.t > 2.0) & (res.t < 2.6)
    # BIAS-safe on the hard box: Kf well below 1, above the lowest candidate
    assert 0.05 < res.gain[hard].max() < 0.6


def test_evaluator_matches_the_config():
    ev = make_margin_evaluator(SMALL)
    assert ev.n_freq == 150 and ev.n_gain == 10 and ev.wave_impedance == 1.0
    np.testing.assert_array_equal(ev.gains, SMALL.gains)
    with pytest.raises(ValueError, match="evaluator.gains"):
        MakeAdaptiveTeleoperationDiagram(replace(SMALL, gains=SMALL.gains[:9]), 1.0, ev)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"scheme": "nope"}, "scheme must be one of"),
        ({"master": ManipulatorConfig(0.28, 0.27)}, "master must be ManipulatorConfig"),
        ({"delay": 0.0105}, "integer multiple"),
        ({"fixed_gain": 100.0, "scheme": "fixed"}, "fixed_gain must lie"),
        ({"velocity_source": "magic"}, "velocity_source"),
        ({"n_omega": 1}, "n_omega"),
    ],
)
def test_config_errors(change, match):
    with pytest.raises(ValueError, match=match):
        MakeAdaptiveTeleoperationDiagram(replace(SMALL, **change), 1.0)


def test_environment_errors():
    env = SMALL.environment
    walls = [KelvinVoigtConfig(300.0, 10.0, 0.002), KelvinVoigtConfig(1e4, 5.0, 0.003)]
    with pytest.raises(ValueError, match="share one wall_position"):
        MakeAdaptiveTeleoperationDiagram(
            replace(SMALL, environment=replace(env, parameter_sets=walls)), 1.0
        )
    with pytest.raises(ValueError, match="scheduler.time_step must equal"):
        MakeAdaptiveTeleoperationDiagram(
            replace(SMALL, scheduler=replace(SMALL.scheduler, time_step=0.02)), 1.0
        )


def test_docstrings_cover_every_parameter():
    """The project's docstring check (``tests/test_docstrings.py``) on this module."""
    check = importlib.import_module("test_docstrings").test_documented
    for name in (
        "teleop_drake.diagrams.adaptive_teleoperation",
        "teleop_drake.diagrams.adaptive_teleoperation_config",
    ):
        mod = importlib.import_module(name)
        assert mod.__doc__
        for attr in mod.__all__:
            check(f"{name}.{attr}", getattr(mod, attr))
