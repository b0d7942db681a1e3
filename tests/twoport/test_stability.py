"""Absolute-stability criteria and stability circles (thesis Theorem 2, §3.3, §3.6).

Checks Llewellyn's η against its impedance form and Rollett's K, the
Edwards–Sinsky μ against the literal circle form (3.8)/(3.9), the circles
(3.3)–(3.7) against direct evaluation of |Γin| and |Γout|, and the point form
of the robust stability parameter γe (3.15).
"""

import numpy as np
import pytest
from twoport_helpers import EPS, complex_normal, conversion_condition

from teleop_drake.twoport import (
    TwoPort,
    impedance_from_reflection,
    input_impedance,
    input_reflection,
    llewellyn_eta,
    reflection,
    robust_stability_parameter,
    stability_circle,
    stability_mu,
)

N_FREQ = 400


def s_parts(tp):
    s = tp.s
    s11, s12, s21, s22 = s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1]
    return s11, s12, s21, s22, s11 * s22 - s12 * s21


def rollett_k(tp):
    """K = (1 - |S11|² - |S22|² + |Δ|²) / (2 |S12 S21|) (Rollett 1962)."""
    s11, s12, s21, s22, delta = s_parts(tp)
    return (1 - abs(s11) ** 2 - abs(s22) ** 2 + abs(delta) ** 2) / (2 * abs(s12 * s21))


def eta_scale(m):
    """Round-off scale of (2 Re m11 Re m22 - Re(m12 m21)) / |m12 m21|."""
    p = abs(m[:, 0, 1] * m[:, 1, 0])
    return (2 * abs(m[:, 0, 0] * m[:, 1, 1]) + p) / p


def gamma_out(tp, gamma_h):
    """Γout = S22 + S12 S21 Γh / (1 - S11 Γh), evaluated directly."""
    s11, s12, s21, s22, _ = (x[:, None] for x in s_parts(tp))
    return s22 + s12 * s21 * gamma_h / (1 - s11 * gamma_h)


# ------------------------------------------------------------------ η and K


@pytest.mark.parametrize("b", [1.0, 3.0])
def test_eta_equals_impedance_form_and_rollett_k(random_twoport, b):
    tp = random_twoport(N_FREQ, b)
    eta = llewellyn_eta(tp)
    z = tp.z
    p = z[:, 0, 1] * z[:, 1, 0]
    eta_z = (2 * z[:, 0, 0].real * z[:, 1, 1].real - p.real) / abs(p)
    h = tp.h
    amp_z = (1 + np.abs(z).max(axis=(1, 2)) / np.abs(h).max(axis=(1, 2))) ** 2
    # tolerance: each form loses a few eps times its own cancellation scale
    # (eta_scale); Z adds its conversion amplification from H. 64 eps leaves
    # a factor > 10 over the worst seeded sample (≈ 3 eps·scale).
    assert np.all(abs(eta - eta_z) <= 64 * EPS * amp_z * (eta_scale(z) + eta_scale(h)))
    s11, s12, s21, s22, delta = s_parts(tp)
    k_scale = (1 + abs(s11) ** 2 + abs(s22) ** 2 + abs(delta) ** 2) / (
        2 * abs(s12 * s21)
    )
    # tolerance: the same, with the H -> S conversion's condition number.
    tol_k = 64 * EPS * conversion_condition(tp) * (k_scale + eta_scale(h))
    assert np.all(abs(eta - rollett_k(tp)) <= tol_k)


def test_eta_mu_closed_form_active_line():
    """S = [[0, 2], [2, 0]] (a gain-2 line): K = 17/8 > 1 but |Δ| = 4, μ = 1/4.

    Rollett's K alone would call this network stable; Edwards–Sinsky's μ does
    not, because K > 1 must be paired with |Δ| < 1. Its hybrid matrix is
    Hn = (I - FS)^-1 (I + FS) = [[-3, 4], [-4, -3]] / 5 (Re h11 < 0: active).
    """
    tp = TwoPort.from_scattering([1.0], np.array([[0, 2], [2, 0]], complex))
    # tolerance: rational closed forms; 2×2 solves of well-conditioned
    # matrices (κ = 1) give a few eps.
    np.testing.assert_allclose(
        tp.h[0], np.array([[-3, 4], [-4, -3]]) / 5, rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        llewellyn_eta(tp), 17 / 8, rtol=1e-14
    )  # few-eps rational
    np.testing.assert_allclose(stability_mu(tp), 0.25, rtol=1e-14)  # few-eps rational
    np.testing.assert_allclose(stability_mu(tp, "operator"), 0.25, rtol=1e-14)  # same


# ------------------------------------------------------------------ μ


@pytest.mark.parametrize("side", ["environment", "operator"])
def test_mu_equals_literal_circle_form(random_twoport, side):
    """μ (Edwards–Sinsky form) = sign(D)(|c| - r), eqs. (3.8)/(3.9)."""
    tp = random_twoport(N_FREQ)
    mu = stability_mu(tp, side)
    sc = stability_circle(tp, side)
    literal = np.sign(sc.d) * (abs(sc.centre) - sc.radius)
    s11, _, _, s22, delta = s_parts(tp)
    s_ii = abs(s22) ** 2 if side == "environment" else abs(s11) ** 2
    # tolerance: the literal form divides by D = |S_ii|² - |Δ|², whose
    # cancellation costs eps·(|S_ii|² + |Δ|²)/|D| relative, and then
    # subtracts |c| - r; 16 eps on that scale (measured ≤ 2 eps·scale).
    scale = (1 + abs(sc.centre) + sc.radius) * (
        1 + (s_ii + abs(delta) ** 2) / abs(sc.d)
    )
    assert np.all(abs(mu - literal) <= 16 * EPS * scale)


def test_mu_criterion_matches_rollett_and_llewellyn(random_twoport):
    """μ > 1 ⇔ unconditional stability ⇔ (K > 1 and |Δ| < 1) ⇔ Llewellyn.

    Edwards & Sinsky (1992): μ > 1 alone is necessary and sufficient, and
    μe > 1 ⇔ μh > 1. Rollett's K (= η) needs the auxiliary |Δ| < 1;
    Llewellyn's criterion in hybrid parameters needs Re h11 > 0, Re h22 > 0
    and η > 1.
    """
    tp = random_twoport(4000)
    mu_e, mu_h = stability_mu(tp), stability_mu(tp, "operator")
    eta = llewellyn_eta(tp)
    delta = s_parts(tp)[4]
    h = tp.h
    # Exclude samples within 1e-9 of any threshold: there the verdict is
    # decided by round-off (each quantity is accurate to ~1e-12 here).
    margin = np.minimum.reduce(
        [
            abs(mu_e - 1),
            abs(mu_h - 1),
            abs(eta - 1),
            abs(abs(delta) - 1),
            abs(h[:, 0, 0].real),
            abs(h[:, 1, 1].real),
        ]
    )
    keep = margin > 1e-9
    stable = (mu_e > 1)[keep]
    assert 0.2 < stable.mean() < 0.8  # both verdicts well represented
    np.testing.assert_array_equal(stable, (mu_h > 1)[keep])
    np.testing.assert_array_equal(stable, ((eta > 1) & (abs(delta) < 1))[keep])
    llewellyn = (eta > 1) & (h[:, 0, 0].real > 0) & (h[:, 1, 1].real > 0)
    np.testing.assert_array_equal(stable, llewellyn[keep])
    # η > 1 alone is not sufficient: some samples have η > 1 yet μ < 1.
    assert np.any((eta > 1)[keep] & ~stable)


# ------------------------------------------------------------------ circles


def circle_grid(sc):
    """Γ points per frequency: a grid scaled to each circle plus a fixed grid."""
    u = np.linspace(-2, 2, 21)
    unit = (u[:, None] + 1j * u[None, :]).ravel()
    rel = sc.centre[:, None] + sc.radius[:, None] * unit[None, :]
    fixed = np.broadcast_to(1.5 * unit, rel.shape)
    return np.concatenate([rel, fixed], axis=1)


def check_circle_classification(sc, gamma_t, gamma_reflected):
    """|Γreflected| < 1 exactly where (|Γt - c|² - r²) D > 0, eqs. (3.1)/(3.2)."""
    dist = abs(gamma_t - sc.centre[:, None]) - sc.radius[:, None]
    # Exclude points within 1e-9 (relative to the radius, when > 1) of the
    # circle: there |Γ| - 1 is O(1e-9) and round-off may decide.
    keep = abs(dist) > 1e-9 * np.maximum(1.0, sc.radius)[:, None]
    predicted = (dist * sc.d[:, None]) > 0
    assert keep.mean() > 0.95  # the band removes only points on the circle
    np.testing.assert_array_equal((abs(gamma_reflected) < 1)[keep], predicted[keep])
    return predicted[keep]


def test_environment_circle_matches_input_reflection(random_twoport):
    tp = random_twoport(200)
    sc = stability_circle(tp)
    assert np.any(sc.d > 0) and np.any(sc.d < 0)  # both circle orientations occur
    g = circle_grid(sc)
    predicted = check_circle_classification(sc, g, input_reflection(tp, g))
    assert 0.1 < predicted.mean() < 0.9  # stable and unstable points both tested


def test_operator_circle_matches_output_reflection(random_twoport):
    tp = random_twoport(200)
    sc = stability_circle(tp, "operator")
    assert np.any(sc.d > 0) and np.any(sc.d < 0)
    g = circle_grid(sc)
    predicted = check_circle_classification(sc, g, gamma_out(tp, g))
    assert 0.1 < predicted.mean() < 0.9


def test_circle_sign_is_sign_of_d(random_twoport):
    sc = stability_circle(random_twoport(50))
    np.testing.assert_array_equal(sc.sign, np.sign(sc.d))  # exact: definition


def test_degenerate_circle_is_a_line():
    """H = [[1, 0.5], [-0.5, 1]] (h11 = h22, h21 = -h12): S22 = -S11 and
    |Δ| = |S22|, so De = 0 and the circle is a line: centre, radius inf."""
    h = np.array([[1.0, 0.5], [-0.5, 1.0]], complex)
    tp = TwoPort([1.0, 2.0], np.tile(h, (2, 1, 1)))
    sc = stability_circle(tp)
    # exact: with b = 1 the conversion gives S = [[1, 4], [4, -1]]/17 with
    # mirrored round-off, so |S22|² - |Δ|² cancels to exactly 0.0 here.
    np.testing.assert_array_equal(sc.d, 0.0)
    assert np.all(np.isinf(sc.centre)) and np.all(np.isinf(sc.radius))
    with pytest.raises(ValueError, match="γe is undefined where De = 0"):
        robust_stability_parameter(tp, np.ones(2))


# ------------------------------------------------------------------ γe point form


def random_environments(rng, n_freq, n_env):
    """Impedances around the passivity boundary: Re in ~[-1.5, 2.5], N·s/m."""
    return complex_normal(rng, (n_freq, n_env)) * 1.5 + 0.5


@pytest.mark.parametrize("b", [1.0, 2.5])
def test_gamma_sign_matches_reflection_and_impedance(random_twoport, rng, b):
    """γe ≥ 0 ⇔ |Γin| ≤ 1 ⇔ Re Zin ≥ 0 (eq. (3.15), Lemma 1)."""
    tp = random_twoport(200, b)
    z_e = random_environments(rng, tp.n_freq, 60)
    gamma = robust_stability_parameter(tp, z_e)
    g_in = input_reflection(tp, reflection(z_e, b))
    z_in = input_impedance(tp, z_e)
    sc = stability_circle(tp)
    scale = 1 + abs(sc.centre[:, None]) ** 2 + sc.radius[:, None] ** 2
    # Exclude samples within 1e-9 of the boundary, where round-off decides.
    keep = (abs(abs(g_in) - 1) > 1e-9) & (abs(gamma) > 1e-9 * scale)
    assert keep.mean() > 0.99
    stable = (gamma >= 0)[keep]
    assert 0.1 < stable.mean() < 0.9  # both verdicts well represented
    np.testing.assert_array_equal(stable, (abs(g_in) <= 1)[keep])
    np.testing.assert_array_equal(stable, (z_in.real >= 0)[keep])


def test_gamma_equals_literal_distance_form(random_twoport, rng):
    """γe = sign(De)(|Γe - ce|² - re²), eq. (3.15), for random environments."""
    tp = random_twoport(200)
    z_e = random_environments(rng, tp.n_freq, 30)
    g = reflection(z_e)
    sc = stability_circle(tp)
    c, r = sc.centre[:, None], sc.radius[:, None]
    literal = sc.sign[:, None] * (abs(g - c) ** 2 - r**2)
    s22, delta = s_parts(tp)[3], s_parts(tp)[4]
    # tolerance: both forms suffer the cancellation of De = |S22|² - |Δ|²
    # (relative eps·(|S22|² + |Δ|²)/|De|) on values of size |Γ - c|² + r²;
    # 64 eps on that scale (measured ≤ 4 eps).
    cancel = 1 + ((abs(s22) ** 2 + abs(delta) ** 2) / abs(sc.d))[:, None]
    tol = 64 * EPS * cancel * (abs(g - c) ** 2 + r**2 + 1)
    assert np.all(abs(robust_stability_parameter(tp, z_e) - literal) <= tol)


def test_input_impedance_consistent_with_input_reflection(random_twoport, rng):
    """Γ(Zin(Ze)) = Γin(Γ(Ze)): eqs. (2.13) and (2.16) describe one network."""
    b = 2.0
    tp = random_twoport(200, b)
    z_e = random_environments(rng, tp.n_freq, 20)
    lhs = reflection(input_impedance(tp, z_e), b)
    rhs = input_reflection(tp, reflection(z_e, b))
    # tolerance: conversion round-off (conversion_condition) amplified by
    # the bilinear maps; relative 1e-9 of 1 + |Γin| covers κ up to ~1e5,
    # and κ < 1e4 on these samples (asserted).
    assert conversion_condition(tp).max() < 1e4
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9)


def test_gamma_flips_across_the_circle(random_twoport, rng):
    """A point on the circle moved by ±1e-6 along the radius flips the verdict."""
    tp = random_twoport(400)
    sc = stability_circle(tp)
    theta = rng.uniform(0, 2 * np.pi, tp.n_freq)
    u = np.exp(1j * theta)
    on = sc.centre + sc.radius * u
    # Keep well-posed frequencies: moderate circles and Ze not near ∞.
    ok = (
        (sc.radius > 0.05)
        & (sc.radius < 20)
        & (abs(sc.centre) < 20)
        & (abs(1 - on) > 0.1)
    )
    assert ok.sum() > 100 and np.any(sc.d[ok] > 0) and np.any(sc.d[ok] < 0)
    delta = 1e-6
    g = np.stack(
        [sc.centre + (sc.radius + delta) * u, sc.centre + (sc.radius - delta) * u], 1
    )
    gamma = robust_stability_parameter(tp, impedance_from_reflection(g))[ok]
    sign = sc.sign[ok]
    # Outside the circle γe has the sign of De, inside the opposite sign.
    np.testing.assert_array_equal(np.sign(gamma[:, 0]), sign)
    np.testing.assert_array_equal(np.sign(gamma[:, 1]), -sign)
    r = sc.radius[ok]
    expected = sign[:, None] * np.stack(
        [2 * r * delta + delta**2, -2 * r * delta + delta**2], 1
    )
    # tolerance: γe ≈ ±2 re δ ≥ 1e-7; the Γ -> Ze -> Γ trip (|1 - Γ| > 0.1)
    # and the γe evaluation (|c|, r < 20) err by < 1e-11, i.e. < 1e-4 relative.
    np.testing.assert_allclose(gamma, expected, rtol=1e-4)
    # and |Γin| crosses 1 at the same place
    g_in = abs(input_reflection(tp, g))[ok]
    np.testing.assert_array_equal(g_in[:, 0] < 1, sign > 0)
    np.testing.assert_array_equal(g_in[:, 1] < 1, sign < 0)


@pytest.mark.parametrize("b", [1.0, 2.5])
def test_operator_affected_circle(random_twoport, rng, b):
    """OA-ES circle, eqs. (4.4)–(4.6), equals the circle of MSN+P (4.13); γe ≥ 0 ⇔ Re Zin ≥ -P."""
    tp = random_twoport(200, wave_impedance=b)
    ps = np.array([0.0, 0.3, 1.0, 4.0])
    sc = stability_circle(tp, operator_damping=ps)
    mu = stability_mu(tp, operator_damping=ps)
    assert sc.centre.shape == (ps.size, tp.n_freq) and mu.shape == (ps.size, tp.n_freq)
    for i, p in enumerate(ps):
        net = tp.with_operator_damping(p)
        direct = stability_circle(net)
        scale = conversion_condition(net) * (1 + np.abs(direct.centre) + direct.radius)
        # Two algebraically equal routes (closed form on S vs S of H + diag(P, 0));
        # round-off of the 2x2 conversions, amplified by their conditioning.
        np.testing.assert_array_less(
            np.abs(sc.centre[i] - direct.centre), 1e3 * EPS * scale
        )
        np.testing.assert_array_less(
            np.abs(sc.radius[i] - direct.radius), 1e3 * EPS * scale
        )
        np.testing.assert_array_equal(sc.sign[i], direct.sign)
        np.testing.assert_array_less(
            np.abs(mu[i] - stability_mu(net)),
            1e3 * EPS * conversion_condition(net) * (1 + np.abs(mu[i])),
        )
        z_e = random_environments(rng, tp.n_freq, 30)
        gamma = robust_stability_parameter(net, z_e)
        re_zin = input_impedance(tp, z_e).real
        keep = (abs(gamma) > 1e-9) & (abs(re_zin + p) > 1e-9)  # away from the boundary
        np.testing.assert_array_equal((gamma >= 0)[keep], (re_zin >= -p)[keep])


# ------------------------------------------------------------------ error paths


@pytest.fixture
def small_tp():
    h = np.array(
        [[1.0, 0.5], [-0.3, 2.0]], complex
    )  # De != 0 (h11 = h22, h21 = -h12 gives De = 0)
    return TwoPort([1.0, 2.0, 3.0], np.tile(h, (3, 1, 1)))


@pytest.mark.parametrize("side", ["env", "Environment", "", None])
def test_bad_side(small_tp, side):
    with pytest.raises(ValueError, match="side must be one of"):
        stability_circle(small_tp, side)
    with pytest.raises(ValueError, match="side must be one of"):
        stability_mu(small_tp, side)


def test_operator_damping_only_on_environment_side(small_tp):
    with pytest.raises(
        ValueError, match="operator_damping applies to side='environment' only"
    ):
        stability_circle(small_tp, "operator", operator_damping=1.0)


@pytest.mark.parametrize("shape", [(2,), (4,), (2, 3), (4, 3)])
def test_wrong_leading_axis(small_tp, shape):
    z = np.ones(shape)
    match = r"must have the frequency axis first: shape \(n_freq=3"
    with pytest.raises(ValueError, match="z_e " + match):
        robust_stability_parameter(small_tp, z)
    with pytest.raises(ValueError, match="z_e " + match):
        input_impedance(small_tp, z)
    with pytest.raises(ValueError, match="gamma_e " + match):
        input_reflection(small_tp, z)


def test_scalar_environment_broadcasts(small_tp):
    """A scalar Ze is the same environment at every frequency."""
    # exact: the same arithmetic on a broadcast copy
    np.testing.assert_array_equal(
        robust_stability_parameter(small_tp, 2.0),
        robust_stability_parameter(small_tp, np.full(3, 2.0)),
    )


def test_not_a_twoport():
    with pytest.raises(TypeError, match="expected a TwoPort"):
        llewellyn_eta(np.eye(2))
    with pytest.raises(TypeError, match="expected a TwoPort"):
        stability_mu(np.eye(2))


def test_eta_undefined_for_unilateral_network():
    h = np.array([[1.0, 0.0], [-1.0, 1.0]], complex)  # h12 = 0
    with pytest.raises(ValueError, match="η is undefined where h12 h21 = 0"):
        llewellyn_eta(TwoPort([1.0], h))


def test_gamma_of_huge_and_infinite_impedances(random_twoport):
    """|Ze|² overflows above ~1e154; those points go through Γe = (Ze - b)/(Ze + b).

    Γe(1e160) = 1 - 2e-160 is 1 in double precision, so γe equals the Ze = ∞
    limit up to round-off of the O(1) expanded form (a few eps).
    """
    tp = random_twoport(20)
    g_inf = robust_stability_parameter(tp, np.full(20, np.inf))
    for z in (1e160, 1e300j, -1e200 + 1e200j):
        g = robust_stability_parameter(tp, np.full(20, z))
        assert np.all(np.isfinite(g))
        np.testing.assert_allclose(
            g, g_inf, rtol=0, atol=1e-12 * (1 + np.abs(g_inf).max())
        )
