"""The ch3 experiment: claims computed, statuses honest, figures written.

Runs the quick grids once per module (about 2 s).
"""

import json
import math

import numpy as np
import pytest
from teleop_drake.experiments import ch3_stability_tunnel as ch3

from teleop_drake.twoport import (
    ImpedanceBox,
    four_channel_network,
    is_bias,
)

CLAIM_IDS = {
    "ch3.toc_eta_unity",
    "ch3.toc_noacc_eta_min",
    "ch3.toc_noacc_min_damping",
    "ch3.fp_gamma_positive",
    "ch3.fp_max_stiffness",
    "ch3.fp_tangent_frequency",
}

# this module also checks the PDF copies (tests/experiments/conftest.py: figure_formats)
FIGURE_FORMATS = ("png", "pdf")


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch3")
    return out, ch3.reproduce(out, quick=True, progress=lambda msg: None)


def by_id(claims):
    return {c.id: c for c in claims}


def test_claims_pinned(output, pinned):
    """Every claim's status and value on the quick grids (bands: tests/experiments/conftest.py)."""
    _, res = output
    p = pinned
    assert {c.id for c in res.claims} == CLAIM_IDS
    p.check(
        res.claims,
        {
            # η ≡ 1 for the ideal TOC (an identity): the value farthest from 1 is round-off
            "ch3.toc_eta_unity": ("reproduced", (1 - 1e-12, 1 + 1e-12)),
            "ch3.toc_noacc_eta_min": ("reproduced", p.near(0.9919838759789703, p.GRID)),
            "ch3.toc_noacc_min_damping": (
                "differs",
                p.near(1.4166311544831842, p.GRID),
            ),
            "ch3.fp_gamma_positive": (
                "reproduced",
                p.near(0.37250165143881786, p.GRID),
            ),
            "ch3.fp_max_stiffness": (
                "reproduced-with-correction",
                p.near(264.5622416883707, p.GRID),
            ),
            # the tangent frequency is picked on the 2001-point refinement grid around the
            # critical ω (step ≈ 5e-3 rad/s) from a flat curve: the wave-impedance-invariant
            # BIAS evaluation (issue 13) moved it one step, 245.6425 → 245.6375 rad/s, so
            # the band is ±2 steps (5e-5 relative)
            "ch3.fp_tangent_frequency": ("differs", p.near(245.64, 5e-5)),
        },
    )
    assert all(math.isfinite(c.value) for c in res.claims)


def test_figures_written(output):
    out, res = output
    names = {p.name for p, _ in res.figures}
    assert all(p.parent == out for p, _ in res.figures)
    for fig in ("3_07", "3_08", "3_10", "3_11", "3_12", "3_13", "3_14", "3_15"):
        assert any(f"fig{fig}" in n for n in names), f"fig. {fig} missing"
    for p, caption in res.figures:
        assert p.stat().st_size > 10_000, p  # a real plot, not an empty canvas
        assert caption


def test_figures_in_both_formats_with_captions_of_the_drawn_grid(output):
    """Quick grids: the circles span the whole grid and the captions say which."""
    _, res = output
    assert all(p.with_suffix(".pdf").stat().st_size > 0 for p, _ in res.figures)
    captions = {p.name: c for p, c in res.figures}
    w_log = np.logspace(-2, 3, 400)  # the quick logarithmic grid of ch3.run
    for name in ("fig3_10_toc.png", "fig3_11_toc_noacc.png"):
        assert (
            f"of the {w_log.size} grid frequencies, ω = 0.01–1000 rad/s"
            in captions[name]
        )
    assert (
        "ω = 0.5–1000 rad/s" in captions["fig3_13_fp_tunnel.png"]
    )  # linear grid 0.5…1000


def test_max_stiffness_bound_is_tight():
    """K_max from the claim: the box is BIAS just below it and not just above."""
    cfg = ch3.Ch3Config()
    w = np.linspace(0.5, 1000.0, 2000)
    arch = ch3.fp_architecture(cfg)
    bound = ch3.max_stiffness_refined(arch, w, cfg.fp_damping_range)
    fine = ch3._refined_grid(w, bound.omega_critical, 2.5)
    tp = four_channel_network(fine, arch)
    # 1e-6 relative below: BIAS; 1e-4 above: γe < 0 by ~1e-7, well beyond atol 1e-9.
    assert is_bias(
        tp, ImpedanceBox(cfg.fp_damping_range, (0, bound.value * (1 - 1e-6)))
    )
    assert not is_bias(
        tp, ImpedanceBox(cfg.fp_damping_range, (0, bound.value * (1 + 1e-4)))
    )


def test_min_damping_binds_at_pure_damper():
    """The 1.45 bound: at B_min the pure damper Ze = B_min sits on the ω_max circle.

    Re Zin(Ze = B_min, ω = 1000) = 0 follows from fig. 3.12's geometry (the half
    impedance circle touches the stability circle at its Ke = 0 end); this is
    an independent closed-form check of the BIAS search.
    """
    from teleop_drake.twoport import input_impedance, min_bias_damping

    cfg = ch3.Ch3Config()
    _, noacc = ch3.toc_architectures(cfg)
    w = np.logspace(-2, 3, 400)
    tp = four_channel_network(w, noacc)
    bmin = min_bias_damping(tp).value
    zin = input_impedance(tp, np.full(w.size, bmin + 0j))
    # Bisection stops at 1e-10 relative; Re Zin has slope O(1) in Be there.
    assert abs(zin[-1].real) < 1e-8 * abs(zin[-1])
    assert np.all(zin.real >= -1e-8 * np.abs(zin))


def test_results_json_serialisable(output):
    from teleop_drake.reproduce import to_jsonable

    _, res = output
    text = json.dumps(to_jsonable(res.results))
    assert "fp_max_stiffness" in text
