"""Closed-loop roots with an exact delay, the critical delay and the sampled-data roots.

Reference numbers for (5.23) with the grasping operator ``Zh = 0.5 s + 5 +
200/s`` and the plants/controllers (5.24)–(5.25), free motion, ideal
derivatives: issue 13 states them as independently checked (rightmost roots
≈ +0.28 ± 11.2j at Td = 0.1 s and +0.09 ± 7.6j at Td = 1 s, critical delay
≈ 0.08 s), and they are asserted to the digits printed there. The finer
checks are independent of this code's derivation: Padé approximants of
rising order (``numpy.roots``) converge to the exact roots, the delay-free
loop matches ``numpy.roots`` of a characteristic polynomial written out by
hand, and the sampled-data roots equal the eigenvalues of the full lifted
matrix (delay buffers included) built explicitly.
"""

import math

import numpy as np
import pytest

from teleop_drake.twoport import (
    TransferFunction,
    characteristic_quasi_polynomial,
    closed_loop_roots,
    critical_delay,
    delay_robust_toc_nonideal,
    dominant_mode,
    position_position,
    sampled_loop,
)
from teleop_drake.twoport import quasi_polynomial as qpm

T = TransferFunction
ZM, ZS = T.mass_damper(0.28, 0.27), T.mass_damper(0.29, 0.38)  # (5.24)
CM, CS = T.pd(3.65, 28.1), T.pd(3.72, 29.3)  # (5.25)
OPERATOR = T([0.5, 5.0, 200.0], [1.0, 0.0])
ARCH = delay_robust_toc_nonideal(ZM, ZS, CM, CS)


def residual(arch, zh, ze, td, s):
    a, b = characteristic_quasi_polynomial(arch, zh, ze)
    return abs(np.polyval(a, s) + np.polyval(b, s) * np.exp(-2 * td * s)) / (
        abs(np.polyval(a, s)) + abs(np.polyval(b, s) * np.exp(-2 * td * s))
    )


@pytest.mark.parametrize(
    ("td", "sigma", "omega", "unstable"), [(0.1, 0.28, 11.2, 2), (1.0, 0.09, 7.6, 8)]
)
def test_523_rightmost_roots_reproduce_issue_13(td, sigma, omega, unstable):
    r = closed_loop_roots(ARCH, OPERATOR, 0.0, td)
    # the issue prints two significant digits: ±0.005 on σ, ±0.05 on ω
    assert (
        abs(r.rightmost.real - sigma) < 0.005 and abs(r.rightmost.imag - omega) < 0.05
    )
    assert r.unstable == unstable and not r.stable
    # a root of the exact quasi-polynomial to round-off (relative to its terms)
    assert residual(ARCH, OPERATOR, 0.0, td, r.rightmost) < 1e-12
    # C2, C5 integrate Fe ≡ 0 and one more integrator mode stays at s = 0
    assert r.zero_roots == 3
    # every root listed lies right of the abscissa, conjugate pairs complete
    assert np.all(r.roots.real > r.abscissa)
    assert np.allclose(np.sort_complex(r.roots), np.sort_complex(r.roots.conj()))


def test_critical_delay_is_the_first_axis_crossing():
    c = critical_delay(ARCH, OPERATOR, 0.0)
    assert abs(c.delay - 0.08) < 0.005  # issue 13: "≈ 0.08 s"
    # boundary test: 1e-6 relative either side flips the unstable count 0 → 2
    assert closed_loop_roots(ARCH, OPERATOR, 0.0, c.delay * (1 - 1e-6)).unstable == 0
    above = closed_loop_roots(ARCH, OPERATOR, 0.0, c.delay * (1 + 1e-6))
    assert above.unstable == 2
    # the crossing root sits at jω_c (|σ| ~ 1e-6 Td-relative change × dσ/dTd)
    assert abs(above.rightmost.imag - c.frequency) < 1e-4 * c.frequency
    assert 0 < above.rightmost.real < 1e-4


@pytest.mark.parametrize("td", [0.05, 0.1, 0.5, 1.0])
def test_exact_roots_against_pade(td):
    """Padé [m/m] of e^{-2sTd}: the rightmost root converges to the exact one, counts agree."""
    r = closed_loop_roots(ARCH, OPERATOR, 0.0, td)
    a, b, _, _ = qpm.split_zero_roots(
        *characteristic_quasi_polynomial(ARCH, OPERATOR, 0.0)
    )
    qp = qpm.QuasiPolynomial(a, b, 2 * td)
    errors = []
    for m in (4, 8, 16):
        p = qp.pade_seeds(m)
        p = p[np.abs(p.imag) < 40]  # the band where [16/16] is accurate for Td ≤ 1 s
        errors.append(np.min(np.abs(p - r.rightmost)))
        if m == 16:
            assert np.sum(p.real > 0) == r.unstable
    assert errors[2] < 1e-6 * abs(r.rightmost) and errors[2] < errors[0]


def test_delay_free_loop_matches_numpy_roots():
    """P–P against a stiff wall: det of the position equations written out by hand."""
    ze = T([50.0, 1e4], [1.0, 0.0])
    arch = position_position(ZM, ZS, CM, CS)
    zh_s, ze_s = np.array([0.5, 5.0, 200.0]), np.array([50.0, 1e4])
    cm_s, cs_s = np.array([3.65, 28.1]), np.array([3.72, 29.3])
    master = np.polyadd(np.polyadd([0.28, 0.27, 0.0], cm_s), zh_s)
    slave = np.polyadd(np.polyadd([0.29, 0.38, 0.0], cs_s), ze_s)
    char = np.polysub(np.polymul(master, slave), np.polymul(cm_s, cs_s))
    expected = np.sort_complex(np.roots(char))
    r = closed_loop_roots(arch, OPERATOR, ze, 0.0)
    assert r.zero_roots == 0
    # polynomial roots of a well-separated quartic: 1e-9 relative
    assert np.allclose(np.sort_complex(r.roots), expected, rtol=1e-9, atol=0)
    assert r.unstable == int(np.sum(expected.real > 0))


def _full_lifted(arch, zh, ze, T_, n_delay):
    p, q, meas = sampled_loop.lifted_map(arch, zh, ze, T_, "bilinear")
    return sampled_loop.dense_lifted(p, q, meas, n_delay)


@pytest.mark.parametrize("n_delay", [1, 20])
def test_sampled_roots_are_eigenvalues_of_the_lifted_matrix(n_delay):
    tau = 2e-3
    from teleop_drake.systems.controllers import filtered_architecture

    arch = filtered_architecture(ARCH, tau, tau)
    ze = T([50.0, 1e4], [1.0, 0.0])
    T_ = 1e-3
    r = closed_loop_roots(arch, OPERATOR, ze, n_delay * T_, time_step=T_)
    z = np.linalg.eigvals(_full_lifted(arch, OPERATOR, ze, T_, n_delay))
    z = z[np.abs(z) > math.exp(r.abscissa * T_)]
    z = np.delete(z, np.argsort(np.abs(z - 1))[: r.zero_roots])  # the modes at z = 1
    # dense eig of a well-conditioned map: 1e-9 relative in z
    assert z.size == r.z.size
    for zi in r.z:
        assert np.min(np.abs(z - zi)) < 1e-9
    assert r.unstable == int(np.sum(np.abs(z) > 1))


def _toc_sampled_roots(monkeypatch, *, newton):
    """The ideal delay-robust TOC of the diagram at Td = 0.1 s, T = 1 ms.

    Its sampled loop has two real negative ``z`` (``Im s = π/T``), one far
    outside the unit circle (``|z| ≈ 13``, an eigenvalue of ``P``). With
    ``newton`` the dense fallback is forbidden; without, Newton finds nothing
    and only the dense lifted matrix can answer.
    """
    from teleop_drake.diagrams.teleoperation import TeleoperationConfig
    from teleop_drake.diagrams.teleoperation_config import four_channel_architecture

    cfg = TeleoperationConfig(architecture="delay_robust_toc", delay=0.1, intent=None)
    arch = four_channel_architecture(cfg)
    with monkeypatch.context() as m:
        if newton:
            m.setattr(sampled_loop, "dense_lifted", None)  # any call fails
        else:
            m.setattr(
                sampled_loop, "newton_roots", lambda *a, **k: np.zeros(0, complex)
            )
        r = closed_loop_roots(arch, OPERATOR, 0.0, cfg.delay, time_step=cfg.time_step)
    return r, arch, cfg


def test_sampled_toc_newton_finds_the_dense_eigenvalues(monkeypatch):
    from scipy.linalg import eig, matrix_balance

    fast, arch, cfg = _toc_sampled_roots(monkeypatch, newton=True)
    dense, _, _ = _toc_sampled_roots(monkeypatch, newton=False)
    assert fast.unstable == dense.unstable == 2
    assert fast.z.size == dense.z.size
    assert np.sum(np.isclose(fast.roots.imag, math.pi / cfg.time_step)) == 2
    # Tolerance per eigenvalue: the QR algorithm is backward stable on the
    # balanced matrix B = D⁻¹ L D it works on (backward error ≤ n ε ‖B‖, n the
    # size), so a simple eigenvalue moves by ≤ n ε ‖B‖ κ (Wilkinson; κ from the
    # left/right eigenvectors of B); Newton stops at |Δs| ≤ 1e-13 (1 + |s|),
    # |Δz| = |z| T |Δs|. (Unbalanced, ‖L‖ ≈ 1e10 would give no bound at all.)
    p, q, meas = sampled_loop.lifted_map(arch, OPERATOR, 0.0, cfg.time_step, "bilinear")
    b, _ = matrix_balance(sampled_loop.dense_lifted(p, q, meas, 100))
    w, left, right = eig(b, left=True, right=True)
    n_eps_b = b.shape[0] * np.finfo(float).eps * np.linalg.norm(b, 2)
    for z, s in zip(fast.z, fast.roots, strict=True):
        y, x = left[:, np.argmin(np.abs(w - z))], right[:, np.argmin(np.abs(w - z))]
        kappa = np.linalg.norm(y) * np.linalg.norm(x) / abs(np.vdot(y, x))
        tol = n_eps_b * kappa + abs(z) * cfg.time_step * 1e-13 * (1 + abs(s))
        assert np.min(np.abs(dense.z - z)) <= tol, (z, tol)


def test_dominant_mode_recovers_a_known_mode():
    t = np.arange(0.0, 5.0, 0.01)
    y = np.vstack(
        [
            np.exp(0.3 * t) * np.cos(11 * t + 0.2)
            + 0.5 * np.exp(-2 * t) * np.cos(30 * t),
            np.exp(0.3 * t) * np.sin(11 * t),
        ]
    )
    s = dominant_mode(t, y, order=6)
    # noiseless sum of exponentials: exact to the least-squares round-off
    assert abs(s - (0.3 + 11j)) < 1e-8


def test_bad_input():
    with pytest.raises(ValueError, match="delay"):
        closed_loop_roots(ARCH, OPERATOR, 0.0, -0.1)
    with pytest.raises(ValueError, match="n_roots"):
        closed_loop_roots(ARCH, OPERATOR, 0.0, 0.1, n_roots=0)
    with pytest.raises(ValueError, match="time_step"):
        closed_loop_roots(ARCH, OPERATOR, 0.0, 0.1, time_step=-1.0)
    with pytest.raises(ValueError, match="improper"):  # unfiltered PD on position
        closed_loop_roots(ARCH, OPERATOR, 0.0, 0.1, time_step=1e-3)
    with pytest.raises(ValueError, match="multiple"):
        from teleop_drake.systems.controllers import filtered_architecture

        closed_loop_roots(
            filtered_architecture(ARCH, 2e-3), OPERATOR, 0.0, 0.0105, time_step=1e-3
        )
    with pytest.raises(TypeError, match="FourChannel"):
        closed_loop_roots("toc", OPERATOR, 0.0, 0.1)


@pytest.mark.parametrize("td", [0.001, 0.005, 0.02, 0.1])
def test_stiff_wall_roots_and_counts(td):
    """(5.23) against a 1e4 N/m, 50 N·s/m wall: an offset mode at s = 0, clustered fast roots.

    Checks: every listed root solves the exact quasi-polynomial (round-off),
    and the unstable count equals the RHP count of the [24/24] Padé polynomial
    where that is accurate (|2 Td s| < 8 at the rightmost roots; the wall's
    unstable roots near 250–300 rad/s at Td = 0.1 s are beyond it).
    The critical delay with the wall is 0.0101 s; at 0.02 s the loop is stable
    again (a stability switch, which Padé confirms), at 0.1 s it is not.
    """
    ze = T([50.0, 1e4], [1.0, 0.0])
    r = closed_loop_roots(ARCH, OPERATOR, ze, td)
    assert (
        r.zero_roots == 3
    )  # C2, C5 integrators and the unrestored offset (a(0) + b(0) = 0)
    for s in r.roots[:8]:
        assert residual(ARCH, OPERATOR, ze, td, s) < 1e-9
    a, b, _, _ = qpm.split_zero_roots(
        *characteristic_quasi_polynomial(ARCH, OPERATOR, ze)
    )
    p = qpm.QuasiPolynomial(a, b, 2 * td).pade_seeds(24)
    if (
        2 * td * np.max(np.abs(r.roots[: max(r.unstable, 2)])) < 8
    ):  # Padé [24/24] accurate
        assert r.unstable == int(np.sum(p.real > 1e-9))
    if td < critical_delay(ARCH, OPERATOR, ze).delay:
        assert r.unstable == 0
