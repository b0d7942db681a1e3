"""Convergence, settling and agreement statistics (teleop_drake.estimation.metrics)."""

import math

import numpy as np
import pytest

from teleop_drake.estimation import metrics


def test_contact_episodes_and_convergence_time():
    contact = np.array([0, 1, 1, 0, 0, 1, 1, 1, 0, 1], bool)
    assert metrics.contact_episodes(contact) == [(1, 3), (5, 8), (9, 10)]
    est = np.array([0.0, 50.0, 95.0, 120.0, 101.0])
    # first sample within 10 % of 100: index 2 (95), at 2 T
    assert metrics.convergence_time(est, np.full(5, 100.0), 0.01, 0.10) == 0.02
    assert math.isnan(metrics.convergence_time(est[:2], np.full(2, 100.0), 0.01, 0.10))


def test_agreement_and_settling_times():
    T = 0.5
    a = np.array([[1.0, 10.0], [1.0, 10.0], [1.0, 10.0], [1.0, 10.0]])
    b = np.array([[2.0, 10.0], [1.2, 10.0], [1.04, 10.0], [1.01, 10.0]])
    # spreads (max − min)/|median|: 2/3·… > 5 % until row 2 (0.04/1.02 < 0.05)
    assert metrics.agreement_time([a, b], T, 0.05) == 1.0
    assert math.isnan(metrics.agreement_time([a, 2 * a], T, 0.05))
    # b within 5 % of its final row (1.01) from row 2 on
    assert metrics.settling_time(b, T, 0.05) == 1.0
    assert metrics.std_after_rise(np.r_[np.zeros(5), np.full(200, 3.0)], 0.01) == 0.0


def test_convergence_criteria_boundaries():
    # θ2 jumps 2 → 10 at k = 100 (band 0.8 / 0.4); hand-made estimate trajectory.
    est = np.full(601, 10.0)
    est[:100] = 2.0
    est[100:110] = 5.0
    est[130] = 10.0 - 0.8 - 1e-9  # just outside the 10 % band
    est[150] = 10.0 - 0.8 + 1e-9  # just inside
    est[200] = 10.0 + 0.41  # outside the 5 % band only
    iters = {
        c: metrics.convergence_iterations(est, 10.0, 100, 600, c, 2.0)
        for c in metrics.CONVERGENCE_CRITERIA
    }
    assert iters == {"stay10": 32.0, "stay5": 102.0, "first10": 11.0, "rise90": 11.0}
    est[600] = 0.0  # outside at the segment end: never converged
    never = metrics.convergence_iterations(est, 10.0, 100, 600, "stay10", 2.0)
    assert math.isnan(never)
    assert metrics.first_run_below([2, 0.5, 0.5, 3, 0.1, 0.2, 0.3], 1.0, 3) == 5.0


def test_convergence_iterations_rejects_an_unknown_criterion():
    with pytest.raises(ValueError, match="criterion must be one of"):
        metrics.convergence_iterations(np.ones(10), 1.0, 0, 9, "stay20", 0.0)


def test_detrended_std_removes_a_line():
    t = np.linspace(0.0, 1.0, 50)
    assert metrics.detrended_std(t, 3.0 + 2.0 * t) < 1e-12  # a line leaves round-off
    assert math.isnan(metrics.detrended_std(t[:3], t[:3]))
