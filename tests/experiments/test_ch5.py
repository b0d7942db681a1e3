"""The ch5 time-domain experiment on a short configuration (two delays, 3 s)."""

import numpy as np
import pytest
from teleop_drake.experiments import ch5_delay_robust as ch5


@pytest.fixture(scope="module")
def result():
    cfg = ch5.Ch5TimeConfig(delays=[0.001, 5.0], quick_duration=3.0)
    return ch5.run(cfg, quick=True, progress=lambda m: None)


def test_every_run_recorded(result):
    assert len(result["runs"]) == 2 * 2 * 2
    for key, run in result["runs"].items():
        # both laws are stable at both delays (the claim ch5.stable_at_5s): a run
        # that diverges here is a regression, not an accepted outcome
        assert run["status"] == "completed", key
        assert run["trace"]["t"].size > 100


def test_small_delay_tracking_and_force(result):
    """At Td = 1 ms the proposed law tracks position better than the wave benchmark."""
    p = result["runs"][("free", "proposed", 0.001)]
    b = result["runs"][("free", "benchmark", 0.001)]
    assert p["status"] == b["status"] == "completed"
    assert p["rmse"] < b["rmse"]
    assert (
        result["runs"][("contact", "proposed", 0.001)]["fe_peak"] > 0.1
    )  # the wall is reached


def test_claims_pinned(result, pinned):
    """The time-domain claims on this short configuration (3 s, Td = 1 ms and 5 s).

    The counts are exact. The free-motion force ratio (peak hand force at
    Td = 5 s over Td = 1 ms) is 1 on these 3 s; the full quick run is pinned
    by the slow test below.
    """
    p = pinned
    p.check(
        ch5.claims(result),
        {
            "ch5.free_rmse_proposed_lt_benchmark": ("reproduced", p.exact(1.0)),
            "ch5.contact_rmse_proposed_lt_benchmark": ("reproduced", p.exact(1.0)),
            "ch5.stable_at_5s": ("reproduced", p.exact(4.0)),
            # fixed-step simulations of stable loops: GRID (see conftest)
            "ch5.free_motion_force_grows_with_delay": ("differs", p.near(1.0, p.GRID)),
        },
    )


@pytest.mark.slow
def test_quick_claims_pinned(pinned):
    """The time-domain claims of ``reproduce --quick`` (the ledger's)."""
    p = pinned
    r = ch5.run(ch5.Ch5TimeConfig(), quick=True, progress=lambda m: None)
    p.check(
        ch5.claims(r),
        {
            "ch5.free_rmse_proposed_lt_benchmark": ("differs", p.exact(1.0)),
            "ch5.contact_rmse_proposed_lt_benchmark": ("differs", p.exact(1.0)),
            "ch5.stable_at_5s": ("reproduced", p.exact(4.0)),
            "ch5.free_motion_force_grows_with_delay": (
                "differs",
                p.near(1.0345540138526819, p.GRID),
            ),
        },
    )


def test_impedance_fit():
    t = np.linspace(0, 10, 10001)
    x = 0.02 * np.sin(np.pi * t)
    v = 0.02 * np.pi * np.cos(np.pi * t)
    a = -0.02 * np.pi**2 * np.sin(np.pi * t)
    z = ch5.apparent_impedance(t, v, 0.3 * a + 2.0 * v + 50.0 * x, np.pi)
    # exact sinusoids over whole periods on a 1 ms grid: Riemann-sum error ~1e-6
    assert z == pytest.approx(2.0 + 1j * (0.3 * np.pi - 50.0 / np.pi), rel=1e-5)


def test_root_claims_predicted_vs_simulated():
    """The Td = 0.1 s (5.23) run: Drake grows at the predicted sampled-data root."""
    cfg = ch5.Ch5TimeConfig()
    cases = [c for c in ch5.growth_cases(cfg, quick=True) if "0.1 s" in c[0]]
    growth = ch5.run_growth(cases, progress=lambda m: None)
    roots, critical = ch5.continuous_roots_523()
    by_id = {c.id: c for c in ch5.root_claims(growth, roots, critical)}
    # measured agreement ~1e-7; the claim's tolerance is 0.5 %
    assert by_id["ch5.sampled_root_predicts_simulated_growth"].status == "reproduced"
    assert by_id["ch5.sampled_root_predicts_simulated_growth"].value < 1e-4
    assert by_id["ch5.critical_delay_523"].status == "reproduced"
    assert growth[0]["unstable"] == 2 and growth[0]["predicted"].real > 0
