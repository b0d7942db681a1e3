"""The one run path: simulate()'s input checks, Drake termination, bounded-run verdict, outputs."""

import csv
import math
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
)
from teleop_drake.diagrams.registry import MakeRegisteredDiagram
from teleop_drake.diagrams.simulation import SimulationResult, growth_verdict, simulate
from teleop_drake.diagrams.teleoperation import (
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)

matplotlib.use("Agg")
DIAGRAMS = Path(__file__).resolve().parents[2] / "teleop_drake" / "diagrams"


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        (
            {"divergence_limit": math.nan},
            "divergence_limit",
        ),  # issue 14: reached 1e11, "completed"
        ({"divergence_limit": 0.0}, "divergence_limit"),
        ({"accuracy": -1.0}, "accuracy"),  # issue 14: was SystemExit
        ({"accuracy": math.nan}, "accuracy"),  # issue 14: was accepted
        ({"accuracy": math.inf}, "accuracy"),
        ({"check_every": 0}, "check_every"),
        ({"check_every": 2.5}, "check_every"),
        ({"substeps": 0}, "substeps"),
        ({"integration_scheme": "runge_kutta9"}, "integration_scheme"),
        ({"min_step_size": -1e-6}, "min_step_size"),
        (
            {"initial_state": {"master": [math.nan, 0.0]}},
            "initial_state",
        ),  # issue 14: was
        (
            {"initial_state": {"master": [0.0]}},
            "initial_state",
        ),  # "unstable at t = 0.05 s"
        ({"initial_state": {"nowhere": [0.0, 0.0]}}, "initial_state"),
    ],
)
def test_bad_input_is_a_value_error_naming_the_parameter(kw, name):
    diagram, handles = MakeRegisteredDiagram("teleoperation_free")
    with pytest.raises(ValueError, match=name):
        simulate(diagram, handles, 0.1, **kw)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_bad_duration(duration):
    with pytest.raises(ValueError, match="duration"):
        simulate(*MakeRegisteredDiagram("teleoperation_free"), duration)


def unstable_wall():
    """A released device on a K = 3e4 N/m, B = 0 wall: unstable (Colgate, b = 0.27 < KT/2)."""
    return MakeHapticRenderingDiagram(
        HapticRenderingConfig(stiffness=3.0e4, damping=0.0)
    )


@pytest.mark.parametrize("check_every", [1, 10])
def test_divergence_is_a_termination_at_the_first_check(check_every):
    """The monitor ends the run at the first check past the limit; the record stops there."""
    limit = 0.05
    r = simulate(
        *unstable_wall(),
        5.0,
        integration_scheme="runge_kutta5",
        divergence_limit=limit,
        check_every=check_every,
    )
    assert r.status == "unstable" and re.fullmatch(r"unstable at t = \S+ s", r.message)
    assert r.verdict == r.message and math.isnan(r.growth_rate)
    T = 1e-3
    # the record ends at the termination (t = k·T exactly: the periodic events cut the steps)
    assert r.time[-1] <= r.divergence_time < 5.0
    k = round(r.divergence_time / T)
    assert k % check_every == 0 and abs(r.divergence_time - k * T) < 1e-12
    # every earlier check (samples j·check_every < k) found the device inside the limit
    earlier = np.arange(check_every, k, check_every)
    np.testing.assert_array_equal(r.time[earlier], earlier * T)
    assert np.all(np.abs(r.position[earlier]) <= limit)


def test_limit_nan_state_is_unstable_not_completed():
    """A non-finite state ends the run as unstable (never "completed")."""
    r = simulate(
        *unstable_wall(),
        30.0,
        integration_scheme="runge_kutta5",
        divergence_limit=1e300,
        check_every=100,
    )
    assert r.status == "unstable"


def test_slowly_growing_oscillation_is_not_completed_without_comment():
    """Td = 0.1 s free motion stays < 1 m for 8 s.

    bench_teleop_rtf: ≈ 0.2 Hz, doubling every ≈ 2 s.
    """
    cfg = TeleoperationConfig(delay=0.1)
    r = simulate(*MakeTeleoperationDiagram(cfg, duration=8.0), 8.0)
    assert r.status == "completed"
    assert r.verdict.startswith("growing") and r.growth_rate > 0.1, r.verdict


@pytest.mark.parametrize("sigma", [0.3, -0.3])
def test_growth_verdict_recovers_a_known_rate(sigma):
    """e^{σt} sin(2π·5 t): the window maxima grow exactly as e^{σt} up to where the
    peak falls in the window (≤ one period, 0.2 s, of envelope: e^{0.3·0.2} − 1 ≈ 6 %
    per window, the same in every window), so the fitted slope is σ to < 1 %."""
    t = np.arange(0.0, 10.0, 1e-3)
    verdict, rate = growth_verdict(t, np.exp(sigma * t) * np.sin(2 * np.pi * 5 * t))
    assert abs(rate / sigma - 1) < 0.01
    assert verdict.startswith("growing" if sigma > 0 else "decaying")


def test_growth_verdict_bounded_and_at_rest():
    t = np.arange(0.0, 10.0, 1e-3)
    assert growth_verdict(t, 0.025 * np.sin(np.pi * t))[0].startswith("bounded")
    assert growth_verdict(t, np.zeros((2, t.size)))[0].startswith("at rest")
    assert growth_verdict(t[:10], np.ones(10))[0].startswith("too short")


def test_csv_and_plot(tmp_path):
    r = simulate(*MakeRegisteredDiagram("teleoperation_contact"), 0.2)
    path = r.to_csv(tmp_path / "run.csv")
    with path.open() as f:
        rows = list(csv.reader(f))
    assert rows[0][0].startswith("# status: completed")
    header, data = rows[1], np.array(rows[2:], dtype=float)
    assert header[:4] == ["t [s]", "master.x [m]", "master.v [m/s]", "master.Fh [N]"]
    assert data.shape == (r.time.size, len(r.columns()))
    # repr round trip of every float: the CSV holds the exact numbers
    np.testing.assert_array_equal(data[:, 0], r.time)
    np.testing.assert_array_equal(data[:, 1:4].T, r.master)
    fig = r.plot()
    assert len(fig.axes) == 4 and fig.axes[0].get_ylabel().startswith("master")
    with pytest.raises(ValueError, match="signals"):
        r.plot(["nope"])


def test_result_attributes():
    r = simulate(*MakeRegisteredDiagram("teleoperation_free"), 0.1)
    assert (
        type(r) is SimulationResult
        and r.t is r.time
        and r.slave is r.signals["slave"].values
    )
    with pytest.raises(AttributeError, match="nope"):
        _ = r.nope


def test_no_chunked_advance_loops_outside_the_run_path():
    """Divergence is a Drake termination in simulate(), not a loop per diagram family.

    No diagram module advances a simulator itself. The live view's runner
    (teleop_drake/live.py, an application beside the CLI) is the one real-time
    loop: it stops every update_period to write the sliders into the Context
    (parameters cannot be changed by an event) and ends on the
    DivergenceMonitor's termination.
    """
    offenders = [
        p.name
        for p in DIAGRAMS.glob("*.py")
        if p.name != "simulation.py" and ".AdvanceTo(" in p.read_text()
    ]
    assert offenders == []
    assert "kReachedTerminationCondition" in (DIAGRAMS.parent / "live.py").read_text()


def test_in_diagram_monitor_and_simulator_monitor_agree():
    """The teleoperation diagram's DivergenceMonitor (every 50 samples) and the Simulator
    monitor (any other check_every) end the same trajectory at their own checks."""
    cfg = TeleoperationConfig(
        delay=0.1
    )  # free motion at Td = 0.1 s grows (≈ doubling in 2 s)
    diagram, handles = MakeTeleoperationDiagram(cfg, duration=10.0)
    assert handles.divergence_monitor is not None
    built_in = simulate(diagram, handles, 10.0, divergence_limit=0.05)
    fallback = simulate(diagram, handles, 10.0, divergence_limit=0.05, check_every=7)
    assert built_in.status == fallback.status == "unstable"
    T = cfg.time_step
    for r, every in ((built_in, 50), (fallback, 7)):
        k = round(r.divergence_time / T)
        assert k % every == 0 and abs(r.divergence_time - k * T) < 1e-12
        assert (
            max(abs(r.master[0, k]), abs(r.slave[0, k])) > 0.05
        )  # beyond at the check
        prev = k - every  # inside at the one before
        assert max(abs(r.master[0, prev]), abs(r.slave[0, prev])) <= 0.05
    n = min(built_in.time.size, fallback.time.size)
    np.testing.assert_array_equal(built_in.master[:, :n], fallback.master[:, :n])
