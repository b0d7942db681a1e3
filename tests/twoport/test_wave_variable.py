"""Wave-domain closed forms of ch. 5: λD (5.18), Zin of the delay-robust TOC (5.19),
and the Anderson–Spong benchmark (5.26)–(5.29).

The benchmark's one-port closed form (5.27) is checked against an independent
two-port built by solving the port equations (5.26) + master/slave dynamics,
and against (5.29) at Td = 0.
"""

import inspect

import numpy as np
import pytest
from twoport_helpers import EPS

from teleop_drake.twoport import (
    TransferFunction,
    delay_robust_toc,
    four_channel_network,
    impedance_from_reflection,
    input_impedance,
    reflection,
    z_width,
    zin_max,
    zin_min,
)
from teleop_drake.twoport import wave_variable as wv
from teleop_drake.twoport.wave_variable import (
    delay_robust_input_impedance,
    performance_delay_factor,
    wave_variable_input_impedance,
    wave_variable_network,
)

OMEGA = np.logspace(-2, 3, 300)  # rad/s, the band of figs. 5.2–5.5
DELAYS = (0.0, 0.001, 0.1, 1.0)  # s
# Twin-Pantograph, eqs. (5.24)–(5.25)
TP = (
    TransferFunction.mass_damper(0.28, 0.27),
    TransferFunction.mass_damper(0.29, 0.38),
    TransferFunction.pd(3.65, 28.1),
    TransferFunction.pd(3.72, 29.3),
)
# §5.6 benchmark gains with the (5.24) masses; α = 0 (§5.6 gives no value)
BENCH = {
    "master_mass": 0.28,
    "master_damping": 0.37,
    "slave_mass": 0.29,
    "slave_damping": 0.37,
    "coordinating_damping": 3.75,
    "coordinating_stiffness": 29.0,
    "alpha": 0.0,
}


def random_passive_impedances(rng, shape):
    """Passive Ze (N·s/m) of every magnitude: images of Γe uniform in the unit disk."""
    g = np.sqrt(rng.uniform(0, 1, shape)) * np.exp(
        2j * np.pi * rng.uniform(0, 1, shape)
    )
    return impedance_from_reflection(g)


def random_benchmark(rng):
    """Random benchmark parameters (kg, N·s/m, N/m) around the §5.6 magnitudes."""
    return {
        "master_mass": rng.uniform(0.05, 2),
        "master_damping": rng.uniform(0, 5),
        "slave_mass": rng.uniform(0.05, 2),
        "slave_damping": rng.uniform(0, 5),
        "coordinating_damping": rng.uniform(0.5, 50),
        "coordinating_stiffness": rng.uniform(1, 1000),
        "alpha": rng.uniform(-0.5, 2),
        "wave_impedance": rng.uniform(0.2, 5),
    }


# ------------------------------------------------------------------ λD, (5.18)–(5.22)


@pytest.mark.parametrize("delay", DELAYS)
def test_delay_factor_is_the_printed_ratio(delay):
    lam = performance_delay_factor(OMEGA, delay)
    e2 = np.exp(-2j * OMEGA * delay)
    printed = (1 - e2) / (1 + e2)  # eq. (5.18) as printed
    # the printed ratio loses eps/|1 ± e^{-2jωTd}| relative (cancellation / poles)
    cond = np.minimum(np.abs(1 + e2), np.maximum(np.abs(1 - e2), EPS))
    assert np.all(np.abs(lam - printed) <= 8 * EPS * np.abs(lam) / cond + 1e-300)
    assert np.all(lam.real == 0)  # j tan(ωTd): lossless


def test_first_order_pade_of_round_trip_gives_exact_s_td():
    """Eq. (5.21): e^{-2sTd} ≈ (1 - sTd)/(1 + sTd) turns λD into sTd exactly."""
    s = 1j * OMEGA
    for td in DELAYS[1:]:
        pade = (1 - s * td) / (1 + s * td)
        lam = (1 - pade) / (1 + pade)
        # pade carries an absolute error of ~eps; 1 - pade cancels for small |sTd| and
        # 1 + pade ≈ 2/(1 + sTd) for large |sTd|, so |error| ≲ eps (1 + |sTd|)²
        err = np.abs(lam - s * td)
        assert np.all(err <= 4 * EPS * (1 + np.abs(s * td)) ** 2)


def test_small_delay_limit_is_mass_td():
    """Eq. (5.22): Im λD / ω → Td with a relative excess (ωTd)²/3 (tan series)."""
    w, td = np.array([1e-3]), 0.1
    m = performance_delay_factor(w, td).imag / w
    assert m[0] == pytest.approx(td * (1 + (w[0] * td) ** 2 / 3), rel=1e-12)


@pytest.mark.parametrize("delay", [0.001, 0.1, 1.0])
def test_delay_robust_zin_matches_network(delay, rng):
    """Eq. (5.19) against the four-channel network of (5.9) + (5.14), b = 1."""
    tp = four_channel_network(OMEGA, delay_robust_toc(*TP, delay=delay))
    z_e = random_passive_impedances(rng, (OMEGA.size, 6))
    z_e[:, 0], z_e[:, 1] = 0.0, np.inf
    expected = delay_robust_input_impedance(OMEGA, z_e, delay)
    # H's denominator Zcm Zcs (1 + e^{-2jωTd}) and h22 = λD → 0 at ωTd = kπ make the
    # relative round-off ~ eps / min|1 ± e^{-2jωTd}|; 1e4 eps covers the cancellation in
    # 1 + λD Ze (observed ≤ 1.1e3 eps after scaling).
    e2 = np.exp(-2j * OMEGA * delay)
    scale = 1e4 * EPS / np.minimum(np.abs(1 + e2), np.abs(1 - e2))
    rel = np.abs(input_impedance(tp, z_e) - expected) / np.abs(expected)
    assert np.all(rel <= scale[:, None])
    lam = performance_delay_factor(OMEGA, delay)
    assert np.all(np.abs(zin_min(tp) - lam) <= scale * np.abs(lam))  # (5.20)
    assert np.all(np.abs(zin_max(tp) - 1 / lam) <= scale / np.abs(lam))  # (5.20)
    assert np.all(
        np.abs(z_width(tp) - (1 / lam - lam)) <= scale * np.abs(1 / lam - lam)
    )


@pytest.mark.parametrize("b", [0.5, 1.0, 3.0])
def test_delay_robust_zin_rotates_reflection(b, rng):
    """(5.18) is (5.17) mapped through Γ = (Z - b)/(Z + b) for any wave impedance."""
    td = 0.1
    z_e = random_passive_impedances(rng, (OMEGA.size, 4)) * b
    zin = delay_robust_input_impedance(OMEGA, z_e, td, wave_impedance=b)
    e2 = np.exp(-2j * OMEGA * td)[:, None]
    # two Möbius maps, each a few eps times 1/|1 ± e^{-2jωTd}| (≥ 1e-3 on this grid)
    np.testing.assert_allclose(
        reflection(zin, b), reflection(z_e, b) * e2, rtol=0, atol=1e-11
    )


def test_delay_robust_zin_limits():
    lam = performance_delay_factor(OMEGA, 0.1)
    np.testing.assert_array_equal(delay_robust_input_impedance(OMEGA, 0.0, 0.1), lam)
    np.testing.assert_allclose(
        delay_robust_input_impedance(OMEGA, np.inf, 0.1), 1 / lam, rtol=EPS
    )  # one division
    np.testing.assert_allclose(
        delay_robust_input_impedance(OMEGA, 2.0 + 1j, 0.0), 2.0 + 1j, rtol=0, atol=0
    )  # Td = 0: transparent, λD = 0 exactly


# -------------------------------------------------------------- benchmark (5.26)–(5.29)


def test_benchmark_closed_form_matches_port_equations(rng):
    """(5.27) with Z1 = (Ms s + Bs2 + (1+α)Ze) || (Bs1 + Ks/s) vs the 5×5 port solve."""
    worst = 0.0
    for _ in range(20):
        par = random_benchmark(rng)
        td = float(rng.choice(DELAYS))
        tp = wave_variable_network(OMEGA, delay=td, **par)
        z_e = random_passive_impedances(rng, (OMEGA.size, 6)) * par["wave_impedance"]
        z_e[:, 0], z_e[:, 1] = 0.0, np.inf
        expected = wave_variable_input_impedance(OMEGA, z_e, delay=td, **par)
        worst = max(
            worst,
            np.max(np.abs(input_impedance(tp, z_e) - expected) / np.abs(expected)),
        )
    # the 5×5 solves and the Möbius forms each lose ~cond·eps; observed 2.2e-12 on
    # these draws (cond ≲ 1e4), 1e-10 keeps a margin of 50
    assert worst < 1e-10


def test_benchmark_thesis_values_match_port_equations(rng):
    for td in DELAYS:
        tp = wave_variable_network(OMEGA, delay=td, **BENCH)
        z_e = random_passive_impedances(rng, (OMEGA.size, 4))
        expected = wave_variable_input_impedance(OMEGA, z_e, delay=td, **BENCH)
        # as above; the §5.6 values are better conditioned (observed 4e-13)
        np.testing.assert_allclose(input_impedance(tp, z_e), expected, rtol=1e-11)


def test_benchmark_td0_is_eq_529():
    """Eq. (5.29), read with brackets: Zin,min = Mm s + Bm + (Ms s + Bs2) || (Bs1 + Ks/s),
    Zin,max = Mm s + Bm + Bs1 + Ks/s."""
    s = 1j * OMEGA
    zm = BENCH["master_mass"] * s + BENCH["master_damping"]
    zs = BENCH["slave_mass"] * s + BENCH["slave_damping"]
    c = BENCH["coordinating_damping"] + BENCH["coordinating_stiffness"] / s
    tp = wave_variable_network(OMEGA, delay=0.0, **BENCH)
    # a well-conditioned 5×5 solve per frequency: a few hundred eps at most
    np.testing.assert_allclose(zin_min(tp), zm + zs * c / (zs + c), rtol=1e-12)
    np.testing.assert_allclose(zin_max(tp), zm + c, rtol=1e-12)
    for ze in (0.0, np.inf):
        closed = wave_variable_input_impedance(OMEGA, ze, delay=0.0, **BENCH)
        np.testing.assert_allclose(
            closed, zm + zs * c / (zs + c) if ze == 0 else zm + c, rtol=1e-13
        )  # the same expression, reassociated
    # the other grouping of the printed (5.28) contradicts (5.29): its Zin,max would
    # add Ms s + Bs2, a change of up to 2x on this band
    literal = zm + zs + c
    assert np.max(np.abs(literal / (zm + c))) > 1.5


def test_benchmark_extremes_do_not_depend_on_alpha():
    """For α ≠ -1, Ze = 0 and Ze = ∞ see the same slave: figs. 5.5 are α-free."""
    ref = wave_variable_network(OMEGA, delay=0.1, **BENCH)
    for alpha in (-0.5, 0.5, 3.0):
        tp = wave_variable_network(OMEGA, delay=0.1, **{**BENCH, "alpha": alpha})
        # only the solve's round-off differs (h11 exactly α-free, h12 h21 / h22 scale
        # by (1 + α) and 1/(1 + α))
        np.testing.assert_allclose(zin_min(tp), zin_min(ref), rtol=1e-13)
        np.testing.assert_allclose(z_width(tp), z_width(ref), rtol=1e-12)
        ze = np.full(OMEGA.size, 5.0 + 2.0j)
        assert (
            np.max(np.abs(input_impedance(tp, ze) / input_impedance(ref, ze) - 1))
            > 1e-3
        )


def test_benchmark_alpha_minus_one_hides_the_environment():
    par = {**BENCH, "alpha": -1.0}
    z0 = wave_variable_input_impedance(OMEGA, 0.0, delay=0.1, **par)
    for ze in (3.0, 100.0 + 5j, np.inf):
        np.testing.assert_allclose(
            wave_variable_input_impedance(OMEGA, ze, delay=0.1, **par),
            z0,
            rtol=0,
            atol=0,
        )  # Ze drops out exactly


@pytest.mark.parametrize("delay", DELAYS)
def test_benchmark_is_passive(delay):
    """§5.6: passive master, channel and slave; ‖S‖₂ ≤ 1 at every frequency."""
    tp = wave_variable_network(OMEGA, delay=delay, **BENCH)
    sv = np.linalg.svd(tp.s, compute_uv=False)[:, 0]
    assert np.all(sv <= 1 + 1e-12)  # round-off of the H → S conversion


def test_benchmark_low_frequency_limits():
    """ω → 0: Zin,min → Bm + Bs2; Z-width → spring 1/(Td + 1/Ks) (module docstring)."""
    w = np.array([1e-4])
    for td in (0.001, 0.1, 1.0):
        tp = wave_variable_network(w, delay=td, **BENCH)
        # O(ω) corrections: ω (Mm + ...) ≈ 1e-4 relative to 0.74 N·s/m
        assert zin_min(tp)[0] == pytest.approx(0.74, rel=1e-3)
        k = -z_width(tp)[0].imag * w[0]
        # O(ω²) corrections relative to the 1/(jω) term
        assert k == pytest.approx(
            1 / (td + 1 / BENCH["coordinating_stiffness"]), rel=1e-6
        )


def test_benchmark_wave_impedance_enters_only_the_channel(rng):
    """With b ≠ 1 the one-port (5.27) generalises to b (1 + e^{-2sTd} Γ1)/(1 - e^{-2sTd} Γ1)."""
    b, td = 2.5, 0.1
    z_e = random_passive_impedances(rng, (OMEGA.size, 3))
    tp = wave_variable_network(OMEGA, delay=td, wave_impedance=b, **BENCH)
    s = 1j * OMEGA[:, None]
    c = 3.75 + 29.0 / s
    series = 0.29 * s + 0.37 + z_e
    z1 = series * c / (series + c)
    g1 = (z1 - b) / (z1 + b) * np.exp(-2 * s * td)
    expected = 0.28 * s + 0.37 + b * (1 + g1) / (1 - g1)
    np.testing.assert_allclose(
        input_impedance(tp, z_e), expected, rtol=1e-11
    )  # as above


# ------------------------------------------------------------------------ errors, docs


@pytest.mark.parametrize(
    "bad",
    [
        {"delay": -1.0},
        {"delay": np.nan},
        {"master_mass": -1.0},
        {"alpha": np.inf},
        {"coordinating_stiffness": np.nan},
    ],
)
def test_benchmark_rejects_bad_parameters(bad):
    par = {**BENCH, "delay": 0.1, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        wave_variable_input_impedance(OMEGA, 1.0, **par)
    with pytest.raises(ValueError, match=next(iter(bad))):
        wave_variable_network(OMEGA, **par)


def test_rejects_bad_shapes_and_delays():
    with pytest.raises(ValueError, match="frequency axis first"):
        delay_robust_input_impedance(OMEGA, np.ones(OMEGA.size + 1), 0.1)
    with pytest.raises(ValueError, match="frequency axis first"):
        wave_variable_input_impedance(OMEGA, np.ones(3), delay=0.1, **BENCH)
    with pytest.raises(ValueError, match="delay"):
        performance_delay_factor(OMEGA, -0.1)
    with pytest.raises(ValueError, match="omega"):
        performance_delay_factor([0.0, 1.0], 0.1)
    with pytest.raises(ValueError, match="wave_impedance"):
        delay_robust_input_impedance(OMEGA, 1.0, 0.1, wave_impedance=0.0)
    with pytest.raises(ValueError, match="coordinating controller"):
        wave_variable_network(
            OMEGA,
            **{**BENCH, "coordinating_damping": 0.0, "coordinating_stiffness": 0.0},
            delay=0.1,
        )


@pytest.mark.parametrize("name", wv.__all__)
def test_documented(name):
    """Docstring coverage, as tests/test_docstrings.py does for the other modules."""
    obj = getattr(wv, name)
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20
    missing = [p for p in inspect.signature(obj).parameters if p not in doc]
    assert not missing, f"{name}: parameters {missing} are not described"
