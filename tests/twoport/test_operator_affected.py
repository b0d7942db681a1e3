"""Operator-affected stability (thesis ch. 4, app. A): OA-ES circles, Theorem 6, P_min."""

import numpy as np
import pytest
from twoport_helpers import EPS, complex_normal, random_network

from teleop_drake.twoport import TransferFunction as T
from teleop_drake.twoport import (
    absolute_stability_damping,
    four_channel_network,
    input_impedance,
    llewellyn_eta,
    position_position,
    robust_stability_parameter,
    stability_circle,
    stability_mu,
    transparency_optimized,
)


def s_parts(tp):
    s = tp.s
    s11, s12, s21, s22 = s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1]
    return s11, s12, s21, s22, s11 * s22 - s12 * s21


def test_dhe_identity_and_the_sign_error_of_4_11(rng):
    """Eq. (4.6) regroups as De + P|S22 - Δ|² = De + P|S12 S21 - S22(S11 - 1)|².

    The printed (4.9)–(4.11) have S22(S11 + 1): that form is wrong (it differs
    by O(1) on random networks), the corrected one matches to round-off.
    """
    tp = random_network(rng, np.logspace(-1, 1, 300))
    s11, s12, s21, s22, d = s_parts(tp)
    for p in (0.3, 2.0, 17.0):
        circ = stability_circle(tp, operator_damping=p)
        de = np.abs(s22) ** 2 - np.abs(d) ** 2
        corrected = de + p * np.abs(s12 * s21 - s22 * (s11 - 1)) ** 2
        printed = de + p * np.abs(s12 * s21 - s22 * (s11 + 1)) ** 2
        scale = (1 + p) * (1 + np.abs(s11) + np.abs(s22) + np.abs(s12 * s21)) ** 2
        # corrected form: the same quantity, round-off of a few products
        np.testing.assert_array_less(np.abs(circ.d - corrected), 64 * EPS * scale)
        assert (
            np.median(np.abs(circ.d - printed) / scale) > 1e-3
        )  # the typo is not round-off
        # Che = Ce + P (S22 - Δ)(1 - S11*) and the constant of (A.8)
        che = (s22 - d * np.conj(s11)) + p * (s22 - d) * (1 - np.conj(s11))
        np.testing.assert_allclose(circ.centre, np.conj(che) / circ.d, rtol=1e-9)


def test_theorem_6_region_grows_with_p(rng):
    """Theorem 6 on 240 seeded random networks: Γe stable at P1 stays stable at P2 > P1."""
    n_net, n_env = 240, 40
    omega = np.array([1.0])
    worst = np.inf
    for _ in range(n_net):
        tp = random_network(rng, omega)
        g = complex_normal(rng, (1, n_env)) * 1.2  # Γe inside and outside the unit disk
        z = (1 + g) / (1 - g)
        p1, p2 = np.sort(rng.uniform(0, 5, 2))
        gam1 = robust_stability_parameter(tp.with_operator_damping(p1), z)
        gam2 = robust_stability_parameter(tp.with_operator_damping(p2), z)
        stable1 = gam1 > 1e-9  # strictly inside the P1 region (away from round-off)
        assert np.all(gam2[stable1] > -1e-9), "a stable environment became unstable"
        re = input_impedance(tp, z).real
        # the same statement in impedance terms: Re Zin ≥ -P1 ⇒ Re Zin ≥ -P2
        np.testing.assert_array_equal(re[stable1] >= -p2, True)
        worst = min(worst, gam2[stable1].min(initial=np.inf))
    assert np.isfinite(worst)


def test_toc_closed_form_4_12():
    w = np.logspace(-2, 3, 50)
    tp = four_channel_network(
        w,
        transparency_optimized(
            T.mass_damper(0.7), T.mass_damper(0.5), T.pd(29.4, 630), T.pd(1300, 25000)
        ),
    )
    ps = np.array([0.0, 0.5, 0.9, 1.1, 3.0])
    circ = stability_circle(tp, operator_damping=ps)
    p = ps[:, None]
    # TOC's S is ideal to ~1e-11 (H entries ~1e4 cancel); 1/|P-1|² ≤ 100 amplifies it.
    np.testing.assert_allclose(
        circ.centre, np.broadcast_to(p / (p - 1), circ.centre.shape), atol=1e-8
    )
    np.testing.assert_allclose(
        circ.radius, np.broadcast_to(1 / np.abs(p - 1), circ.radius.shape), rtol=1e-8
    )
    np.testing.assert_allclose(circ.d, np.broadcast_to(p - 1, circ.d.shape), atol=1e-9)
    # Llewellyn's η of MSN+P stays 1 for every P (h22 = 0), §4.5.1
    for pv in ps:
        np.testing.assert_allclose(
            llewellyn_eta(tp.with_operator_damping(pv)), 1, atol=1e-9
        )


def pp(kc, bs=1300.0):
    return position_position(
        T.mass_damper(0.7),
        T.mass_damper(0.5),
        T.pd(29.4 * np.sqrt(kc), 630 * kc),
        T.pd(bs, 25000),
    )


@pytest.mark.parametrize("kc", [1.0, 10.0, 25000 / 630])
def test_pmin_is_the_absolute_stability_boundary(kc):
    """At P_min(ω) Llewellyn's η_P is 1; 1 % below it η_P < 1 at the binding frequency."""
    w = np.logspace(-3, 3, 121)
    tp = four_channel_network(w, pp(kc))
    pmin = absolute_stability_damping(tp)
    for k in (0, 60, 120):
        net = tp.with_operator_damping(pmin[k])
        # η_P = 1 at the boundary: a few eps relative (the (Im p)²/(|p| - Re p) form
        # avoids the cancellation of |p| + Re p).
        assert abs(llewellyn_eta(net)[k] - 1) < 1e-12
        below = tp.with_operator_damping(0.99 * pmin[k])
        assert llewellyn_eta(below)[k] < 1
    # and μe with the OA form agrees on the verdict above the bound
    assert np.all(stability_mu(tp, operator_damping=1.01 * pmin.max()) >= 1 - 1e-12)


def test_pp_dc_closed_form():
    """P_min(ω → 0) = (bm ks - bs km)²/(4 bs km ks), independent of the masses."""
    for kc, bs in ((1.0, 1300.0), (25000 / 630, 1300.0), (1.0, 300.0), (5.0, 300.0)):
        w = np.array([1e-4])
        bm, km, ks = 29.4 * np.sqrt(kc), 630 * kc, 25000.0
        expected = (bm * ks - bs * km) ** 2 / (4 * bs * km * ks)
        got = absolute_stability_damping(four_channel_network(w, pp(kc, bs)))[0]
        # the O(ω²) correction at ω = 1e-4 is ~1e-8 relative (checked against 1e-5)
        assert got == pytest.approx(expected, rel=1e-6)


def test_no_damping_rescues_toc_without_acceleration():
    w = np.logspace(-2, 3, 30)
    tp = four_channel_network(
        w,
        transparency_optimized(
            T.mass_damper(0.7),
            T.mass_damper(0.5),
            T.pd(29.4, 630),
            T.pd(1300, 25000),
            acceleration=False,
        ),
    )
    assert np.all(np.isinf(absolute_stability_damping(tp)))
    # potentially unstable for each P: some frequency has μe < 1 (at low ω μe → 1⁻
    # below double precision, so the verdict is per P, not per frequency)
    assert np.all(
        stability_mu(tp, operator_damping=np.array([1.0, 1e3, 1e6])).min(axis=1) < 1
    )


def test_operator_damping_validation():
    tp = four_channel_network([1.0], pp(1.0))
    with pytest.raises(ValueError, match="≥ 0"):
        stability_circle(tp, operator_damping=-1.0)
    with pytest.raises(ValueError, match="1-D"):
        stability_mu(tp, operator_damping=np.ones((2, 2)))
    with pytest.raises(ValueError, match="environment"):
        stability_circle(tp, side="operator", operator_damping=1.0)
