"""The ch5 frequency-domain experiment: claims against closed forms, region geometry, figures.

Runs the quick grids once per module (about 3 s).
"""

import itertools
import json
import math

import numpy as np
import pytest
from teleop_drake.experiments import ch5_delay_frequency as ch5

from teleop_drake.reproduce import to_jsonable
from teleop_drake.twoport import (
    input_reflection,
    stability_circle,
    zin_min,
)
from teleop_drake.twoport.region import region_grid

EPS = np.finfo(float).eps
CLAIM_IDS = {
    "ch5.gamma_rotation",
    "ch5.rotation_angle",
    "ch5.zin_formula",
    "ch5.pade_perceived_mass",
    "ch5.pade_validity",
    "ch5.nonideal_free_motion_small_delay",
    "ch5.nonideal_unaffected_band",
    "ch5.nonideal_region_inside_unit_disk",
    "ch5.benchmark_td0_closed_form",
    "ch5.benchmark_zin_formula",
    "ch5.benchmark_passive",
    "ch5.proposed_lower_zinmin",
    "ch5.proposed_higher_zwidth",
}
CFG = ch5.Ch5FrequencyConfig()


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5f")
    return out, ch5.reproduce(out, quick=True, progress=lambda msg: None)


@pytest.fixture(scope="module")
def claims(output):
    return {c.id: c for c in output[1].claims}


def test_claims_pinned(output, pinned):
    """Every claim's status and value on the quick grids (bands: tests/experiments/conftest.py)."""
    p = pinned
    assert {c.id for c in output[1].claims} == CLAIM_IDS
    # identities evaluated on the grids: round-off (observed ≤ 2.4e-13); 1e-11 is
    # 40x that, and at or below each claim's own tolerance
    identity = p.roundoff(1e-11)
    p.check(
        output[1].claims,
        {
            "ch5.gamma_rotation": ("reproduced", identity),
            # 2ωTd at ω = 0.5 rad/s, Td = 0.1 s: 0.1 rad to round-off
            "ch5.rotation_angle": (
                "reproduced-with-correction",
                (0.1 - 1e-13, 0.1 + 1e-13),
            ),
            "ch5.zin_formula": ("reproduced", identity),
            # tan(ωTd)/ω at ω = 0.01 rad/s, Td = 0.1 s = 0.100000033: a closed form on one
            # frequency, so 1e-9 relative is far above its round-off
            "ch5.pade_perceived_mass": (
                "reproduced",
                p.near(0.10000003333334667, 1e-9),
            ),
            "ch5.pade_validity": ("differs", p.near(0.5422808854157862, p.GRID)),
            "ch5.nonideal_free_motion_small_delay": (
                "reproduced",
                p.near(12.289313600421265, p.GRID),
            ),
            "ch5.nonideal_unaffected_band": (
                "differs",
                p.near(1.5622480814652906, p.GRID),
            ),
            "ch5.nonideal_region_inside_unit_disk": (
                "reproduced",
                p.near(0.19718588239508322, p.GRID),
            ),
            "ch5.benchmark_td0_closed_form": ("reproduced", p.roundoff(1e-12)),
            "ch5.benchmark_zin_formula": ("reproduced-with-correction", identity),
            # |S11| of the wave-variable benchmark: 1 − 4.7e-7 (≤ 1, passive); the band
            # keeps the distance from 1 to 1e-3 relative
            "ch5.benchmark_passive": (
                "reproduced",
                (1 - 4.679e-7 * 1.001, 1 - 4.679e-7 * 0.999),
            ),
            "ch5.proposed_lower_zinmin": (
                "reproduced",
                p.near(0.013662984430509052, p.GRID),
            ),
            "ch5.proposed_higher_zwidth": (
                "reproduced",
                p.near(1.0344584873992586, p.GRID),
            ),
        },
    )
    assert all(math.isfinite(c.value) for c in output[1].claims)


def test_exact_identities(claims):
    """Eqs. (5.17), (5.19), (5.27), (5.29): identities, so the values are round-off."""
    for key in (
        "gamma_rotation",
        "zin_formula",
        "benchmark_td0_closed_form",
        "benchmark_zin_formula",
    ):
        c = claims[f"ch5.{key}"]
        assert c.value <= c.tolerance and c.status.startswith("reproduced"), key
    assert claims["ch5.benchmark_zin_formula"].status == "reproduced-with-correction"


def test_rotation_angle_is_two_omega_td(claims):
    c = claims["ch5.rotation_angle"]
    assert c.value == pytest.approx(2 * 0.5 * 0.1, abs=1e-12)  # (5.17); round-off
    assert c.status == "reproduced-with-correction"  # printed 2πTdω differs


def test_perceived_mass_and_stiffness(output, claims):
    r = output[1].results
    td, w = 0.1, CFG.omega_min
    # tan(ωTd)/ω from the network: h11 = λD up to eps/|1 - e^{-2jωTd}| ≈ 5e3 eps relative
    assert claims["ch5.pade_perceived_mass"].value == pytest.approx(
        np.tan(w * td) / w, rel=1e-11
    )
    assert r["perceived_stiffness"] == pytest.approx(w / np.tan(w * td), rel=1e-11)
    assert claims["ch5.pade_perceived_mass"].status == "reproduced"


def test_pade_validity_limit(claims):
    x = claims["ch5.pade_validity"].value
    assert 1 - x / np.tan(x) == pytest.approx(0.1, abs=1e-12)  # brentq to its xtol
    assert claims["ch5.pade_validity"].status == "differs"  # 0.54 rad < 1 rad
    assert ch5.pade_relative_error(1.0) == pytest.approx(1 - 1 / np.tan(1.0), rel=1e-15)


def test_nonideal_free_motion_mass_closed_form():
    """ω → 0: Im Zin,min / ω → Td + bm/(2 km) + bs/(2 ks); the error is O(ω²)."""
    for td in CFG.delays:
        errs = []
        for w in (1e-2, 1e-3):
            tp = ch5.nonideal_network(CFG, np.array([w]), td)
            errs.append(
                abs(zin_min(tp)[0].imag / w - ch5.nonideal_free_motion_mass(CFG, td))
            )
        # quadratic convergence: a decade in ω shrinks the error ~100×
        assert 50 < errs[0] / errs[1] < 200, (td, errs)


def test_nonideal_small_delay_claim(output, claims):
    r = output[1].results
    td0 = min(CFG.delays)
    m = ch5.nonideal_free_motion_mass(CFG, td0)
    # ratio of masses at ω = 0.01, O(ω²) = 1e-4 relative from the limit (previous test)
    assert claims["ch5.nonideal_free_motion_small_delay"].value == pytest.approx(
        m / td0, rel=1e-4
    )
    for td, ratio in r["nonideal_other_ratios"].items():
        assert ratio == pytest.approx(
            ch5.nonideal_free_motion_mass(CFG, td) / td, rel=1e-4
        )
    assert claims["ch5.nonideal_unaffected_band"].status == "differs"
    assert 1.0 < claims["ch5.nonideal_unaffected_band"].value < 10.0


def test_region_radius_boundary(output, claims):
    """The claimed radius is the boundary: just inside is stable, just outside is not."""
    r = output[1].results
    rad, w_at = (
        claims["ch5.nonideal_region_inside_unit_disk"].value,
        r["region_radius_omega"],
    )
    w = region_grid(CFG.region_omega_min, CFG.region_omega_max, CFG.region_delay, 8)
    w = np.sort(np.append(w, w_at))
    tp = ch5.nonideal_network(CFG, w, CFG.region_delay)
    ring = rad * (1 - 1e-4) * np.exp(2j * np.pi * np.arange(64) / 64)
    g_in = np.abs(input_reflection(tp, np.broadcast_to(ring, (w.size, ring.size))))
    assert np.all(g_in <= 1.0)
    # nearest point of the binding circle, 1e-4 further out: unstable at w_at
    tp1 = ch5.nonideal_network(CFG, np.array([w_at]), CFG.region_delay)
    circ = stability_circle(tp1)
    assert circ.sign[0] > 0  # De > 0: stable outside the circle
    direction = circ.centre[0] / abs(circ.centre[0])
    out = rad * (1 + 1e-4) * direction
    assert abs(input_reflection(tp1, np.array([out]))[0]) > 1.0
    assert claims["ch5.nonideal_region_inside_unit_disk"].status == "reproduced"


def test_region_radius_converges(output):
    conv = output[1].results["region_convergence"]
    vals = [conv[k] for k in sorted(conv)]
    # non-increasing in ω_max (a larger band can only shrink the region), and the
    # 10³ → 10⁴ change is already below 2e-4 relative
    assert all(a >= b - 1e-12 for a, b in itertools.pairwise(vals))
    assert abs(vals[0] - vals[-1]) < 2e-4 * vals[-1]


def test_region_is_star_shaped(output):
    r = output[1].results
    assert r["region_star_mismatch"] == 0
    assert r["region_ray_min"] == pytest.approx(
        r["region_radius"], rel=1e-3
    )  # ray and grid steps


def test_benchmark_passive_and_comparison(output, claims):
    r = output[1].results
    assert claims["ch5.benchmark_passive"].value <= 1 + 1e-12
    assert r["benchmark_mu_min"] >= 1 - 1e-9
    # low-frequency closed forms: proposed mass Td + 0.0113 kg vs benchmark damper
    # Bm + Bs2; Z-width springs 1/Td vs 1/(Td + 1/Ks); O(ω) = 1e-2 relative corrections
    # enter only through the imaginary parts, so 1e-3 relative
    bm_bs = CFG.wv_master_damping + CFG.wv_slave_damping
    low = max(
        CFG.omega_min * ch5.nonideal_free_motion_mass(CFG, td) / bm_bs
        for td in CFG.delays
    )
    assert claims["ch5.proposed_lower_zinmin"].value == pytest.approx(low, rel=1e-3)
    high = min(ch5.benchmark_contact_stiffness(CFG, td) ** -1 / td for td in CFG.delays)
    assert claims["ch5.proposed_higher_zwidth"].value == pytest.approx(high, rel=1e-4)
    for td in CFG.delays:
        # O(ω²) corrections to the 1/(jω) term at ω = 0.01 rad/s
        assert r["benchmark_low_stiffness"][td] == pytest.approx(
            ch5.benchmark_contact_stiffness(CFG, td), rel=1e-4
        )
    assert claims["ch5.proposed_lower_zinmin"].status == "reproduced"
    assert claims["ch5.proposed_higher_zwidth"].status == "reproduced"


def test_figures(output):
    out, res = output
    names = {p.name for p, _ in res.figures}
    assert all(p.parent == out for p, _ in res.figures)
    for n in ("5_02", "5_03", "5_04", "5_05"):
        assert any(f"fig{n}" in x for x in names)
    assert all(p.stat().st_size > 10_000 and cap for p, cap in res.figures)


def test_results_are_json(output):
    text = json.dumps(to_jsonable(output[1].results))
    assert len(text) < 2_000_000
