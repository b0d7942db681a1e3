"""The ch4 experiment: claims, closed forms vs numerics, figures (quick grids)."""

import numpy as np
import pytest
from teleop_drake.experiments import ch4_operator_circles as ch4

CLAIM_IDS = {
    "ch4.toc_oa_circle",
    "ch4.noacc_smallest_circle_centre",
    "ch4.noacc_smallest_circle_centre_imag",
    "ch4.noacc_P0",
    "ch4.noacc_smallest_circle_radius",
    "ch4.noacc_centre_slope",
    "ch4.noacc_potentially_unstable_all_P",
    "ch4.pp_P_at_kc1",
    "ch4.pp_P_at_kc_max",
    "ch4.pp_transparency_db",
}


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch4")
    return out, ch4.reproduce(out, quick=True, progress=lambda msg: None)


def test_claims_pinned(output, pinned):
    """Every claim's status and value on the quick grids (bands: tests/experiments/conftest.py)."""
    _, res = output
    p = pinned
    assert {c.id for c in res.claims} == CLAIM_IDS
    p.check(
        res.claims,
        {
            # deviation of the computed circles from the closed form (4.12): round-off
            # (observed 1.4e-13); 1e-11 is 70x that and 100x below the claim's tolerance
            "ch4.toc_oa_circle": ("reproduced", p.roundoff(1e-11)),
            "ch4.noacc_smallest_circle_centre": (
                "reproduced",
                p.near(1.4840905546149459, p.GRID),
            ),
            "ch4.noacc_smallest_circle_centre_imag": (
                "reproduced",
                p.near(0.1334517034149113, p.GRID),
            ),
            "ch4.noacc_P0": ("reproduced", p.near(2.531710145802109, p.GRID)),
            "ch4.noacc_smallest_circle_radius": (
                "reproduced-with-correction",
                p.near(1.0560853019630645, p.GRID),
            ),
            "ch4.noacc_centre_slope": (
                "reproduced",
                p.near(0.12738565080067257, p.GRID),
            ),
            # sup_P min_ω μe = 1 − 8.4e-9 (< 1, the thesis's "potentially unstable"):
            # the band keeps the distance from 1 to 1 %, far above round-off
            "ch4.noacc_potentially_unstable_all_P": (
                "reproduced",
                (1 - 8.431e-9 * 1.01, 1 - 8.431e-9 * 0.99),
            ),
            "ch4.pp_P_at_kc1": (
                "reproduced-with-correction",
                p.near(0.08615384594416824, p.GRID),
            ),
            "ch4.pp_P_at_kc_max": ("differs", p.near(238.99485774802093, p.GRID)),
            "ch4.pp_transparency_db": ("differs", p.near(-31.971989186307038, p.GRID)),
        },
    )


def test_figures(output):
    out, res = output
    names = {p.name for p, _ in res.figures}
    assert all(p.parent == out for p, _ in res.figures)
    for n in ("4_03", "4_04", "4_05", "4_06", "4_07"):
        assert any(f"fig{n}" in x for x in names)
    assert all(p.stat().st_size > 10_000 for p, _ in res.figures)


def test_kc_max_numeric_matches_closed_form(output):
    _, res = output
    r = res.results
    for tag in ("1300", "300"):
        num, closed = r[f"fig46_kc_{tag}"], r[f"fig46_kc_{tag}_closed"]
        # bisection to 1e-9 relative on a grid starting at ω = 1e-3, where P_min is
        # within ~1e-6 relative of its ω → 0 limit (slope of Kc in P is O(1)).
        np.testing.assert_allclose(num[1:], closed[1:], rtol=1e-5)
        # P = 0: P_min is quadratic about the matched gain, so the verdict's 1e-9 N·s/m
        # round-off allowance moves the numeric Kc by O(√1e-9) relative (≈ 3e-5).
        assert abs(num[0] - closed[0]) < 1e-4 * closed[0]


def test_noacc_constants_and_geometry(output):
    _, res = output
    c = res.results["noacc_constants"]
    assert abs(c["kappa"] - 1) < 1e-9  # 1 - S11 = S22 - Δ when h22 = 0
    assert res.results["noacc_form_err"] < 1e-9
    # every OA-ES circle passes through Γe = 1: rho = |P0 - a + b j|
    assert c["rho"] == pytest.approx(abs(c["p0"] - c["a"] + 1j * c["b"]), rel=1e-9)
    assert res.results["noacc_through_one_err"] < 1e-8


def test_pp_closed_forms_agree_with_numerics(output):
    _, res = output
    r = res.results
    for tag in ("1300", "300"):
        for key in ("P_kc1", "P_kc_max"):
            # numeric max over ω ≥ 1e-3 vs the ω → 0 limit: O(ω²) apart
            assert r[f"pp_{tag}_{key}"] == pytest.approx(
                r[f"pp_{tag}_{key}_dc"], rel=1e-5
            )
