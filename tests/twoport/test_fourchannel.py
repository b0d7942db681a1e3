"""Four-channel architecture (thesis §2.5, §3.7, §5.3): H formulas and closed forms.

The generic hybrid matrix is checked against a direct solve of the port
equations (2.3)/(2.4); the thesis controllers against their closed forms:
TOC with acceleration is ideally transparent (§3.7.1), TOC without
acceleration has h22 = 0, the delay-robust TOC gives Γin = Γe e^{-2sTd}
(eq. (5.17)) and Zin from eq. (5.19).
"""

from dataclasses import replace

import numpy as np
import pytest
from twoport_helpers import EPS, complex_normal

from teleop_drake.twoport import (
    FourChannel,
    TransferFunction,
    delay_robust_toc,
    delay_robust_toc_nonideal,
    force_position,
    four_channel_network,
    input_impedance,
    input_reflection,
    llewellyn_eta,
    position_position,
    stability_circle,
    stability_mu,
    transparency_optimized,
)

S = TransferFunction([1.0, 0.0])  # the Laplace variable s
OMEGA = np.logspace(-2, 3, 300)  # rad/s, the band of thesis figs 3.10-3.11

# §3.7.1 parameters
ZM, ZS = 0.7 * S, 0.5 * S
CM, CS = TransferFunction.pd(29.4, 630.0), TransferFunction.pd(1300.0, 25000.0)

# Twin-Pantograph values used in ch. 5 (eq. (5.24))
TP_ZM, TP_ZS = (
    TransferFunction.mass_damper(0.28, 0.27),
    TransferFunction.mass_damper(0.29, 0.38),
)
TP_CM, TP_CS = TransferFunction.pd(3.65, 28.1), TransferFunction.pd(3.72, 29.3)

TOC_IDEAL_H = np.array([[0.0, 1.0], [-1.0, 0.0]])


def toc_round_off():
    """Absolute round-off of the TOC hybrid entries that cancel to 0 or ±1.

    h11 = (Zcm Zcs + C1 C4)/Den with C1 C4 = -Zcs Zcm evaluated from
    separately combined polynomials: each product is accurate to a few eps,
    so |h11| ≲ 16 eps |Zcm Zcs|/|Zcm + Zcs| (≈ 2e-10 at ω = 1e-2 rad/s, where
    the integral gains make |Zcm Zcs| large). The same bounds h12 - 1, h21 + 1.
    """
    s = 1j * OMEGA
    zcm, zcs = (ZM + CM)(s), (ZS + CS)(s)
    return 16 * EPS * np.max(abs(zcm * zcs / (zcm + zcs)))


@pytest.fixture(scope="module")
def toc():
    return four_channel_network(
        OMEGA, transparency_optimized(ZM, ZS, CM, CS, acceleration=True)
    )


# ---------------------------------------------------------------- generic H


def random_tf(rng, num_order, den_order):
    """A random stable-looking rational block with positive coefficients."""
    return TransferFunction(
        rng.uniform(0.2, 2.0, num_order + 1), rng.uniform(0.2, 2.0, den_order + 1)
    )


def test_hybrid_matrix_solves_port_equations(rng):
    """H of four_channel_network reproduces eqs. (2.3)/(2.4) with (2.22) for random blocks."""
    blocks = {
        k: random_tf(rng, 1, 1)
        for k in ("zm", "zs", "cm", "cs", "c1", "c2", "c3", "c4", "c5", "c6")
    }
    arch = FourChannel(**blocks, delay=0.05)
    omega = np.logspace(-1, 2, 50)
    tp = four_channel_network(omega, arch)
    s = 1j * omega
    v = {k: f(s) for k, f in blocks.items()}
    e = np.exp(-s * 0.05)
    vh, fe = complex_normal(rng, omega.size), complex_normal(rng, omega.size)
    # Unknowns (Fh, Ve):
    #   (1 + C6) Fh - C4 e Ve = (Zm + Cm) Vh + C2 e Fe          from (2.3)
    #   -C3 e Fh + (Zs + Cs) Ve = C1 e Vh - (1 + C5) Fe          from (2.4)
    a = np.empty((omega.size, 2, 2), complex)
    a[:, 0, 0], a[:, 0, 1] = 1 + v["c6"], -v["c4"] * e
    a[:, 1, 0], a[:, 1, 1] = -v["c3"] * e, v["zs"] + v["cs"]
    rhs = np.stack(
        [
            (v["zm"] + v["cm"]) * vh + v["c2"] * e * fe,
            v["c1"] * e * vh - (1 + v["c5"]) * fe,
        ],
        -1,
    )
    fh, ve = np.linalg.solve(a, rhs[..., None])[..., 0].T
    out = (tp.h @ np.stack([vh, fe], -1)[..., None])[..., 0]
    scale = np.abs(tp.h).max(axis=(1, 2)) * (abs(vh) + abs(fe))
    # tolerance: a 2×2 solve (κ < 1e3 here) against the closed-form entries:
    # relative 1e-12 of the port-variable scale.
    assert np.linalg.cond(a).max() < 1e3
    np.testing.assert_array_less(abs(out[:, 0] - fh), 1e-12 * scale)
    np.testing.assert_array_less(abs(out[:, 1] + ve), 1e-12 * scale)


def test_force_position_and_position_position_closed_forms():
    """Closed-form hybrid matrices of FP and PP (§3.7.2).

    FP: H = [[Zcm, 1], [-Cs/Zcs, 1/Zcs]]; PP: Zcm - Cs Cm/Zcs, Cm/Zcs, -Cs/Zcs, 1/Zcs.
    """
    cm, cs = TransferFunction.pd(0.1, 6.0), TransferFunction.pd(1300.0, 250.0)
    s = 1j * OMEGA
    zcm, zcs, vcm, vcs = (ZM + cm)(s), (ZS + cs)(s), cm(s), cs(s)
    fp = four_channel_network(OMEGA, force_position(ZM, ZS, cm, cs)).h
    expected = np.stack(
        [np.stack([zcm, np.ones_like(zcm)], -1), np.stack([-vcs / zcs, 1 / zcs], -1)],
        -2,
    )
    # tolerance: the same rational functions evaluated in a different
    # order; no cancellation, so a few eps relative (1e-13).
    np.testing.assert_allclose(fp, expected, rtol=1e-13)
    pp = four_channel_network(OMEGA, position_position(ZM, ZS, cm, cs)).h
    expected_pp = np.stack(
        [
            np.stack([zcm - vcs * vcm / zcs, vcm / zcs], -1),
            np.stack([-vcs / zcs, 1 / zcs], -1),
        ],
        -2,
    )
    # tolerance: as above for h12, h21, h22 ...
    np.testing.assert_allclose(pp[:, :, 1], expected_pp[:, :, 1], rtol=1e-13)
    np.testing.assert_allclose(pp[:, 1, 0], expected_pp[:, 1, 0], rtol=1e-13)
    # ... but h11 = Zcm - Cs Cm/Zcs cancels (the integral terms 6/s and
    # 250/s dominate both at low ω, |h11| ~ 1e-5 |Zcm|): 64 eps of the
    # size of the terms.
    cancel = abs(zcm) + abs(vcs * vcm / zcs)
    np.testing.assert_array_less(
        abs(pp[:, 0, 0] - expected_pp[:, 0, 0]), 64 * EPS * cancel
    )


# ---------------------------------------------------------------- TOC (§3.7.1)


def test_toc_with_acceleration_is_ideal(toc):
    """H = [[0, 1], [-1, 0]], S = [[0, 1], [1, 0]], η = μ = 1, ce = 0, re = 1, De = -1."""
    tol = toc_round_off()
    assert tol < 1e-9  # the ~1e-9 relative target of the closed form
    # tolerance: toc_round_off for H, and the same for every derived
    # quantity: H + I is well conditioned (κ = 1), so S, η, μ, the circle
    # data all inherit errors of the same size (factor 4 margin).
    np.testing.assert_allclose(
        toc.h, np.broadcast_to(TOC_IDEAL_H, toc.h.shape), rtol=0, atol=tol
    )
    np.testing.assert_allclose(
        toc.s, np.broadcast_to([[0, 1], [1, 0]], toc.s.shape), rtol=0, atol=4 * tol
    )
    np.testing.assert_allclose(llewellyn_eta(toc), 1.0, rtol=0, atol=4 * tol)
    for side in ("environment", "operator"):
        np.testing.assert_allclose(stability_mu(toc, side), 1.0, rtol=0, atol=4 * tol)
        sc = stability_circle(toc, side)
        np.testing.assert_allclose(sc.centre, 0.0, rtol=0, atol=4 * tol)
        np.testing.assert_allclose(sc.radius, 1.0, rtol=0, atol=4 * tol)
        np.testing.assert_allclose(sc.d, -1.0, rtol=0, atol=4 * tol)
    # exact: C51 C61 - C2 C3 = 1·1 - 1·1
    np.testing.assert_array_equal(toc.h[:, 1, 1], 0.0)


def test_toc_with_acceleration_transmits_the_environment(toc, rng):
    """Zin = Ze for any Ze (perfect transparency, eq. (2.25))."""
    z_e = complex_normal(rng, (toc.n_freq, 20)) * 100
    # tolerance: Zin = h11 + det·Ze exactly (h22 = 0), with |h11| and
    # |det - 1| ≤ toc_round_off-scale errors: atol (1 + |Ze|)·4·tol.
    tol = 4 * toc_round_off() * (1 + abs(z_e))
    np.testing.assert_array_less(abs(input_impedance(toc, z_e) - z_e), tol)


def test_toc_without_acceleration_has_no_impedance_matrix():
    tp = four_channel_network(
        OMEGA, transparency_optimized(ZM, ZS, CM, CS, acceleration=False)
    )
    # exact: h22 = C51 C61 - C2 C3 = 1 - 1 with C5 = C6 = 0
    np.testing.assert_array_equal(tp.h[:, 1, 1], 0.0)
    with pytest.raises(ValueError, match="impedance matrix Z does not exist: h22 = 0"):
        _ = tp.z
    eta = llewellyn_eta(tp)
    # Fig. 3.11(b): η ≤ 1 (→ 1 at low frequency), clearly below 1 in the
    # mid band: potentially unstable. 1e-12 absorbs round-off where η → 1.
    assert np.all(eta <= 1 + 1e-12) and eta.min() < 0.995
    # tolerance: printed axis of fig. 3.11(b) bottoms out at 0.99
    assert eta.min() > 0.99


def test_toc_gains():
    arch = transparency_optimized(ZM, ZS, CM, CS, acceleration=True, c5=0.5, c6=0.25)
    s = 1j * OMEGA
    # tolerance: equal rational functions with differently combined
    # coefficients; no cancellation, 1e-14 relative.
    np.testing.assert_allclose(arch.c1(s), (ZS + CS)(s), rtol=1e-14)
    np.testing.assert_allclose(arch.c4(s), -(ZM + CM)(s), rtol=1e-14)
    np.testing.assert_allclose(arch.c2(s), 1.25, rtol=1e-15)  # 1 + C6, exact sum
    np.testing.assert_allclose(arch.c3(s), 1.5, rtol=1e-15)  # 1 + C5, exact sum
    no_acc = transparency_optimized(ZM, ZS, CM, CS, acceleration=False)
    np.testing.assert_allclose(no_acc.c1(s), CS(s), rtol=1e-15)  # the same block
    np.testing.assert_allclose(
        no_acc.c4(s), -CM(s), rtol=1e-15
    )  # the same block, negated


# ---------------------------------------------------------------- delay-robust TOC (§5.3)


def lambda_d(omega, delay):
    """Performance delay factor λD = (1 - e^{-2jωTd})/(1 + e^{-2jωTd}), eq. (5.19)."""
    e2 = np.exp(-2j * omega * delay)
    return (1 - e2) / (1 + e2)


def delay_round_off(delay):
    """Round-off scale of the delay-robust TOC network.

    Den = Zcm Zcs (1 + e^{-2jωTd}) vanishes where ωTd = π/2 + kπ; the entries
    are ratios with that denominator, so they lose eps/|1 + e^{-2jωTd}|
    relative (this grid stays ≥ 1.6e-3 from those points: ≤ 1e-13 lost).
    """
    return 1e-11 / np.min(abs(1 + np.exp(-2j * OMEGA * delay)))


@pytest.mark.parametrize("delay", [0.0, 0.1, 1.0])
def test_delay_robust_toc_rotates_reflection(delay, rng):
    """Γin = Γe e^{-2jωTd} (eq. (5.17)); the stability circle is the unit circle, De < 0."""
    tp = four_channel_network(
        OMEGA, delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS, delay=delay)
    )
    g_e = complex_normal(rng, (tp.n_freq, 10)) * 0.6
    expected = g_e * np.exp(-2j * OMEGA * delay)[:, None]
    tol = delay_round_off(delay)
    # tolerance: delay_round_off (1e-11 divided by min|1 + e^{-2jωTd}|).
    np.testing.assert_allclose(input_reflection(tp, g_e), expected, rtol=0, atol=tol)
    sc = stability_circle(tp)
    np.testing.assert_allclose(sc.centre, 0.0, rtol=0, atol=tol)  # delay_round_off
    np.testing.assert_allclose(sc.radius, 1.0, rtol=0, atol=tol)  # delay_round_off
    assert np.all(sc.d < 0)
    np.testing.assert_allclose(
        sc.d, -1.0, rtol=0, atol=tol
    )  # De = |S22|² - |Δ|² = 0 - 1


@pytest.mark.parametrize("delay", [0.1, 1.0])
def test_delay_robust_toc_transmitted_impedance(delay, rng):
    """Zin = (Ze + λD)/(Ze λD + 1) for b = 1 (eq. (5.19)); Zin,min = λD (eq. (5.20))."""
    tp = four_channel_network(
        OMEGA, delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS, delay=delay)
    )
    lam = lambda_d(OMEGA, delay)
    z_e = abs(complex_normal(rng, (tp.n_freq, 10))) * 5 + complex_normal(
        rng, (tp.n_freq, 10)
    )
    expected = (z_e + lam[:, None]) / (z_e * lam[:, None] + 1)
    # tolerance: relative delay_round_off (|λD| up to ~1e3 near the poles
    # of λD, where both sides scale alike).
    np.testing.assert_allclose(
        input_impedance(tp, z_e), expected, rtol=delay_round_off(delay)
    )
    np.testing.assert_allclose(
        tp.h[:, 0, 0], lam, rtol=delay_round_off(delay)
    )  # Zin,min = λD


def test_delay_robust_toc_is_transparent_without_delay(rng):
    tp = four_channel_network(OMEGA, delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS))
    z_e = complex_normal(rng, (tp.n_freq, 10)) * 10
    # tolerance: λD = 0 up to round-off of h11 = Zcm Zcs (1 - 1)/Den,
    # a few eps; 1e-12 (1 + |Ze|) covers it.
    np.testing.assert_array_less(
        abs(input_impedance(tp, z_e) - z_e), 1e-12 * (1 + abs(z_e))
    )


def test_delay_robust_gains():
    """Eqs. (5.9)+(5.14): C1 = C3 = Zcs, C2 = -C4 = Zcm, C5 = Zcs - 1, C6 = Zcm - 1;
    eq. (5.23): C1 = C3 = 1 + C5 = Cs, C2 = -C4 = 1 + C6 = Cm."""
    s = 1j * OMEGA
    zcm, zcs = (TP_ZM + TP_CM)(s), (TP_ZS + TP_CS)(s)
    arch = delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS, delay=0.2)
    assert arch.delay == 0.2
    # tolerance: equal rational functions combined differently, 1e-13.
    for got, want in [
        (arch.c1, zcs),
        (arch.c2, zcm),
        (arch.c3, zcs),
        (arch.c4, -zcm),
        (1 + arch.c5, zcs),
        (1 + arch.c6, zcm),
    ]:
        np.testing.assert_allclose(got(s), want, rtol=1e-13)
    non = delay_robust_toc_nonideal(TP_ZM, TP_ZS, TP_CM, TP_CS)
    cm, cs = TP_CM(s), TP_CS(s)
    for got, want in [
        (non.c1, cs),
        (non.c2, cm),
        (non.c3, cs),
        (non.c4, -cm),
        (1 + non.c5, cs),
        (1 + non.c6, cm),
    ]:
        np.testing.assert_allclose(got(s), want, rtol=1e-13)


def test_with_delay_copies():
    arch = delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS)
    delayed = arch.with_delay(0.3)
    assert delayed.delay == 0.3 and arch.delay == 0.0 and delayed.c1 is arch.c1


# ---------------------------------------------------------------- TransferFunction


def test_transfer_function_arithmetic(rng):
    a = TransferFunction(rng.normal(size=3), rng.normal(size=3))
    b = TransferFunction(rng.normal(size=2), rng.normal(size=4))
    s = 1j * np.logspace(-1, 1, 30)
    va, vb = a(s), b(s)
    cases = {
        "a + b": (a + b, va + vb),
        "a - b": (a - b, va - vb),
        "a * b": (a * b, va * vb),
        "a / b": (a / b, va / vb),
        "-a": (-a, -va),
        "2 + a": (2 + a, 2 + va),
        "a + 2": (a + 2, va + 2),
        "3 - a": (3 - a, 3 - va),
        "a - 3": (a - 3, va - 3),
        "1.5 * a": (1.5 * a, 1.5 * va),
        "a * 1.5": (a * 1.5, va * 1.5),
        "a / 4": (a / 4, va / 4),
    }
    for label, (tf, direct) in cases.items():
        # tolerance: products of polynomials of degree ≤ 6 with O(1)
        # coefficients, evaluated at |s| ≤ 10: relative error ≲ 1e3 eps
        # unless the value itself cancels; 1e-11 relative to the size of
        # the operands covers both.
        scale = abs(va) + abs(vb) + abs(direct) + 1
        np.testing.assert_array_less(abs(tf(s) - direct), 1e-11 * scale, err_msg=label)


def test_transfer_function_constructors():
    s = np.array([0.5j, 2j, 1 + 1j])
    np.testing.assert_allclose(
        TransferFunction.pd(29.4, 630)(s), 29.4 + 630 / s, rtol=1e-15
    )  # ≤ 1 ulp
    np.testing.assert_allclose(
        TransferFunction.mass_damper(0.7, 0.2)(s), 0.7 * s + 0.2, rtol=1e-15
    )  # ≤ 1 ulp
    assert TransferFunction.constant(3.0)(s).tolist() == [3.0] * 3  # exact
    # leading zeros are trimmed; the zero polynomial stays [0]
    assert TransferFunction([0.0, 0.0, 2.0, 1.0]).num.tolist() == [2.0, 1.0]
    assert TransferFunction([0.0]).num.tolist() == [0.0]


def test_transfer_function_errors():
    with pytest.raises(ValueError, match="den must not be the zero polynomial"):
        TransferFunction([1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="num must be a non-empty 1-D array of finite"):
        TransferFunction([1.0, np.nan])
    with pytest.raises(ValueError, match="den must be a non-empty 1-D array of finite"):
        TransferFunction([1.0], [])
    with pytest.raises(
        ZeroDivisionError, match="division by the zero transfer function"
    ):
        S / TransferFunction([0.0])
    with pytest.raises(TypeError):
        S + "s"


# ---------------------------------------------------------------- error paths


@pytest.mark.parametrize("delay", [-0.1, np.nan, np.inf])
def test_bad_delay(delay):
    with pytest.raises(ValueError, match="delay must be a finite time ≥ 0 s"):
        four_channel_network(
            OMEGA, delay_robust_toc(TP_ZM, TP_ZS, TP_CM, TP_CS, delay=delay)
        )


def test_bad_architecture_and_blocks():
    with pytest.raises(TypeError, match="arch must be a FourChannel"):
        four_channel_network(OMEGA, {"zm": ZM})
    with pytest.raises(
        TypeError, match="zm must be a TransferFunction or a finite number"
    ):
        transparency_optimized("0.7s", ZS, CM, CS)
    with pytest.raises(
        TypeError, match="cs must be a TransferFunction or a finite number"
    ):
        delay_robust_toc(ZM, ZS, CM, np.nan)
    with pytest.raises(ValueError, match="omega must hold finite frequencies > 0"):
        four_channel_network([0.0, 1.0], transparency_optimized(ZM, ZS, CM, CS))


def test_singular_denominator_is_reported():
    """Den = C61 Zcs - C3 C4 e^{-2sTd} = 0 (here 1·1 - 1·1, no delay): no H."""
    arch = FourChannel(
        TransferFunction.constant(1.0),
        TransferFunction.constant(1.0),
        TransferFunction.constant(0.0),
        TransferFunction.constant(0.0),
        c3=TransferFunction.constant(1.0),
        c4=TransferFunction.constant(1.0),
    )
    # Den = C61 Zcs - C3 C4 = 1 - 1 = 0 exactly (no delay)
    with pytest.raises(ValueError, match="the hybrid matrix does not exist"):
        four_channel_network(OMEGA, arch)


def test_transfer_function_equality_is_by_normalised_coefficients():
    """Equal as rational functions with the same denominator degree: exact, no tolerance."""
    assert TransferFunction([2.0, 4.0], [2.0, 0.0]) == TransferFunction(
        [1.0, 2.0], [1.0, 0.0]
    )
    assert TransferFunction([0.0, 1.0, 2.0]) == TransferFunction(
        [1.0, 2.0]
    )  # leading zeros
    assert TransferFunction([1.0]) != TransferFunction([2.0])
    assert TransferFunction([1.0], [1.0, 1.0]) != TransferFunction([1.0], [1.0, 2.0])
    with pytest.raises(TypeError):
        hash(TransferFunction([1.0]))


def test_transfer_function_fields_are_checked_on_assignment():
    """The checks run on every assignment (what a YAML load does), not only in __init__."""
    tf = TransferFunction([1.0])
    with pytest.raises(ValueError, match="num"):
        tf.num = [1.0, np.nan]
    with pytest.raises(ValueError, match="den"):
        tf.den = [0.0]
    tf.num = [3.0, 1.0]
    assert isinstance(tf.num, np.ndarray) and tf(0.0) == 1.0


def test_four_channel_equality_by_blocks_not_name():
    zm, zs = TransferFunction.mass_damper(0.5), TransferFunction.mass_damper(2.0)
    cm, cs = TransferFunction.pd(5.0, 100.0), TransferFunction.pd(40.0, 800.0)
    preset = force_position(zm, zs, cm, cs)
    hand_built = FourChannel(
        zm=TransferFunction([0.5, 0.0]),
        zs=TransferFunction([2.0, 0.0]),
        cm=cm,
        cs=cs,
        c1=TransferFunction([40.0, 800.0], [1.0, 0.0]),
        c2=1.0,
        name="mine",
    )
    assert hand_built == preset and hand_built.name != preset.name
    assert hand_built != replace(preset, c6=TransferFunction([0.1]))
    assert hand_built != preset.with_delay(0.01)
    assert (
        FourChannel().zm is not FourChannel().zm
    )  # fresh default blocks (YAML merges into them)


def test_pd_without_kp_is_a_static_gain():
    """``kd + 0/s`` is ``kd``: no zero numerator term and no pole at s = 0 to cancel."""
    tf = TransferFunction.pd(5.0, 0.0)
    assert tf.num.tolist() == [5.0] and tf.den.tolist() == [1.0]
    assert tf == TransferFunction.constant(5.0) and tf.poles().size == 0
    assert TransferFunction.pd(5.0, 100.0).den.tolist() == [1.0, 0.0]


def test_four_channel_repr_is_short():
    zm, zs = TransferFunction.mass_damper(0.5), TransferFunction.mass_damper(2.0)
    arch = force_position(
        zm, zs, TransferFunction.pd(5.0, 100.0), TransferFunction.pd(40.0, 800.0)
    )
    text = repr(arch.with_delay(0.01))
    assert text == (
        f"<FourChannel {arch.name!r}: delay 0.01 s, non-zero blocks zm zs cm cs c1 c2>"
    ), text
    assert (
        repr(FourChannel())
        == "<FourChannel 'four-channel': delay 0.0 s, non-zero blocks none>"
    )
