"""The ch6 experiment on reduced settings: analytic claims, figures, the time-domain pipeline."""

import math

import pytest
from teleop_drake.experiments import ch6_haptic_rendering as ch6

from teleop_drake.reproduce import FigureWriter


@pytest.fixture(scope="module")
def analysis():
    return ch6.run_analysis(ch6.Ch6Config(), quick=True)


@pytest.fixture(scope="module")
def time_domain(tmp_path_factory):
    cfg = ch6.Ch6Config(
        device_masses=(1.0,),
        monte_carlo_samples=20,
        random_hands=2,
        worst_hand_iterations=40,
    )
    return cfg, ch6.run_time_domain(
        cfg, tmp_path_factory.mktemp("ch6"), quick=True, progress=lambda m: None
    )


def test_claims(analysis, time_domain, pinned):
    """Every claim on the reduced settings (1 kg only, 20 Monte Carlo samples, 2 hands).

    The full quick run is pinned by the slow test below. Bands: see conftest.
    """
    cfg, td = time_domain
    claims = ch6.analysis_claims(analysis, td, cfg) + ch6.time_domain_claims(td, cfg)
    base = ch6.Ch6Config()
    p = pinned
    # Colgate's bound from the general condition, to round-off (closed form KT/2 + B)
    colgate = p.near(base.stiffness * base.time_step / 2 + base.damping, 1e-9)
    p.check(
        claims,
        {
            "ch6.position_bd_bound": ("reproduced", colgate),
            # no b stabilises the Tustin position wall
            "ch6.position_tustin_bound": ("differs", p.exact(math.inf)),
            # the 1 kg velocity/BD loop is stable without device damping
            "ch6.velocity_bd_always_stable": ("reproduced", p.roundoff(1e-12)),
            # B = 5 N·s/m found numerically (observed 5e-13 off): 1e-9 relative is far
            # above that and far below the claim's tolerance (4.5e-5 N·s/m)
            "ch6.velocity_tustin_bound": (
                "reproduced-with-correction",
                p.near(5.0, 1e-9),
            ),
            "ch6.approximate_forms": (
                "differs",
                p.exact(0.0),
            ),  # all four printed forms need correcting
            # released 1 kg device: the exact loop is stable below Colgate's bound
            "ch6.released_device_critical_b": (
                "reproduced",
                p.near(7.409819513988976, p.GRID),
            ),
            "ch6.approximate_model_unreliable": (
                "differs",
                p.near(0.9913534660256086, p.GRID),
            ),
            "ch6.bound_sufficient_monte_carlo": ("reproduced", p.exact(0.0)),
            "ch6.bound_tightness": ("differs", p.near(0.5335710282009812, p.GRID)),
            "ch6.velocity_less_conservative": ("reproduced", p.exact(1.0)),
        },
    )


@pytest.mark.slow
def test_quick_claims_pinned(tmp_path, pinned):
    """The claims of ``reproduce --quick`` (the ledger's): both masses, full Monte Carlo."""
    p = pinned
    p.check(
        ch6.reproduce(tmp_path, quick=True, progress=lambda m: None).claims,
        {
            "ch6.position_bd_bound": ("reproduced", p.near(45.0, 1e-9)),
            "ch6.position_tustin_bound": ("differs", p.exact(math.inf)),
            # the 0.1 kg device needs b = 24.8 N·s/m with the velocity/BD wall
            "ch6.velocity_bd_always_stable": (
                "differs",
                p.near(24.803512304681057, p.GRID),
            ),
            "ch6.velocity_tustin_bound": (
                "reproduced-with-correction",
                p.near(5.0, 1e-9),
            ),
            "ch6.approximate_forms": ("differs", p.exact(0.0)),
            "ch6.released_device_critical_b": (
                "reproduced",
                p.near(19.415335379076872, p.GRID),
            ),
            "ch6.approximate_model_unreliable": (
                "reproduced",
                p.near(1.032353484900649, p.GRID),
            ),
            "ch6.bound_sufficient_monte_carlo": ("reproduced", p.exact(0.0)),
            "ch6.bound_tightness": ("differs", p.near(0.8151826499070004, p.GRID)),
            "ch6.velocity_less_conservative": (
                "differs",
                p.exact(5 / 6),
            ),  # a ratio of counts
        },
    )


def test_figures(analysis, tmp_path):
    # two curves per panel (the smallest and largest swept values) draw every
    # element of the figures with one critical-damping search per panel, not three
    writer = FigureWriter(tmp_path, formats=("png",))
    ch6.analysis_figures(analysis, writer, n_curves=2)
    names = {p.name for p, _ in writer.figures}
    for n in ("6_02", "6_03", "6_05", "6_06"):
        assert any(f"fig{n}" in x for x in names)
    assert all(p.stat().st_size > 10_000 for p, _ in writer.figures)


def test_passive_operator_spec_is_deterministic():
    import numpy as np

    spec = ch6.PassiveOperatorSpec()
    a = spec.sample(np.random.default_rng(3))
    b = spec.sample(np.random.default_rng(3))
    assert a == b and all(v > 0 for v in a.values())
    assert spec.evaluate(a)["spectral_radius"] < 1  # 1.01 × Colgate's bound
