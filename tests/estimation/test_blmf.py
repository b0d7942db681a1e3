"""BLMF, thesis eqs. (7.9)–(7.12), Theorem 8 and the Cardano solution.

References: exact rational arithmetic (``fractions``) for Theorem 8 and for
bracketing the exact root of the given floating-point cubic, ``np.roots``
(companion-matrix eigenvalues), and ``scipy.optimize.minimize_scalar`` on the
block cost itself.
"""

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from teleop_drake.estimation import BLMF, blmf_gain, cubic_real_root

from .test_linear_estimators import APPENDIX_B_THETA, KV_THETA, appendix_b_data, kv_data

EPS = np.finfo(float).eps


def coefficients(a, e):
    """``A, B, C, D`` of eq. (7.12), as derived: ``D = −Σ a e³``."""
    return (
        np.sum(a**4),
        -3 * np.sum(a**3 * e),
        3 * np.sum(a**2 * e**2),
        -np.sum(a * e**3),
    )


def exact_coefficients(a, e):
    fa = [Fraction(x) for x in np.asarray(a).tolist()]
    fe = [Fraction(x) for x in np.asarray(e).tolist()]
    return (
        sum(x**4 for x in fa),
        -3 * sum(x**3 * y for x, y in zip(fa, fe, strict=True)),
        3 * sum(x**2 * y**2 for x, y in zip(fa, fe, strict=True)),
        -sum(x * y**3 for x, y in zip(fa, fe, strict=True)),
    )


def exact_value(coeffs, lam):
    A, B, C, D = (Fraction(c) for c in coeffs)
    x = Fraction(lam)
    return ((A * x + B) * x + C) * x + D


def root_condition(coeffs, lam):
    """Condition number ``κ = Σ |c_i λ^i| / |λ G'(λ)|`` of a simple root ``λ ≠ 0``."""
    A, B, C, D = coeffs
    size = abs(A * lam**3) + abs(B * lam**2) + abs(C * lam) + abs(D)
    return size / abs(lam * (3 * A * lam**2 + 2 * B * lam + C))


def assert_brackets(exact, lam, tol):
    """The exact root of the cubic ``exact`` lies within ``tol |λ|`` of ``lam``."""
    lo, hi = sorted([lam * (1 - tol), lam * (1 + tol)])
    assert exact_value(exact, lo) * exact_value(exact, hi) <= 0, (exact, lam, tol)


def assert_backward_stable(coeffs, lam):
    """``lam`` is an exact root of the cubic with coefficients perturbed ≤ 8 ε.

    Equivalently ``|G(λ)| ≤ 8 ε Σ |c_i λ^i|``, evaluated exactly. Horner
    evaluation of G carries an error ≲ 6 ε Σ|c_i λ^i|, the floor a polished
    root reaches; this is the best a solver working from the coefficients can
    promise. Where the root is simple it implies the forward bound
    ``|δλ| ≲ 8 ε κ |λ|``; near a triple root ``|δλ| ~ ε^{1/3}``.
    """
    size = sum(
        abs(Fraction(c)) * abs(Fraction(lam)) ** i for i, c in enumerate(coeffs[::-1])
    )
    assert abs(exact_value(coeffs, lam)) <= 8 * Fraction(EPS) * size, (coeffs, lam)


def assert_gain_brackets_exact_gain(a, e, lam):
    """``blmf_gain(a, e)`` is within the data-rounding bound of the exact minimiser.

    At the root ``J'(λ) = −Σ a_j r_j³`` with ``r_j = e_j − λ a_j``. Rounding the
    residuals and the n-term sums perturbs ``J'`` by
    ``≲ (n + 6) ε Σ |a_j| r_j² (|e_j| + |λ a_j|)``, and ``J'' = 3 Σ a_j² r_j²``,
    so the attainable accuracy is their ratio (floor 8 ε: an exact fit,
    ``r = 0``, is a triple root the refinement resolves to a few ulps). This
    is the conditioning of the minimiser in the data, which stays small near
    a triple root where the cubic's coefficients are ill-conditioned
    (``|δλ| ~ ε^{1/3}``).
    """
    r = e - lam * a
    curvature = 3 * np.sum(a**2 * r**2)
    spread = np.sum(np.abs(a) * r**2 * (np.abs(e) + np.abs(lam * a)))
    bound = (len(a) + 6) * EPS * spread / curvature if curvature > 0 else 0.0
    assert_brackets(exact_coefficients(a, e), lam, max(bound / abs(lam), 8 * EPS))


def random_windows(rng, count):
    """Random ``(a, e)`` blocks of 1–60 samples over many orders of magnitude."""
    for _ in range(count):
        n = int(rng.integers(1, 61))
        yield (
            rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3),
            rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3),
        )


def converged_noisy_windows(rng):
    """``(a, e)`` of a running BLMF on noisy eq. (B.1): small gradient, large errors.

    The hard case for Cardano's shift ``λ = t − B/(3A)``: ``|λ| ≪ |B/(3A)|``.
    """
    phi, y = appendix_b_data(rng, 600, noise=0.3)
    est = BLMF(4, 50, np.zeros(4))
    for k in range(len(y)):
        theta = est.theta
        est.step(phi[k], y[k])
        rows = slice(max(0, k - 49), k + 1)
        e = y[rows] - phi[rows] @ theta
        g = -phi[rows].T @ e**3
        if k > 200 and np.linalg.norm(g) > 0:
            yield phi[rows] @ (-g / np.linalg.norm(g)), e


def test_theorem_8_holds_exactly_on_random_blocks(rng):
    # In exact arithmetic on the floating-point data: B² ≤ 3AC (Cauchy–Schwarz)
    # and the cubic discriminant is ≤ 0, i.e. one real root (and a complex
    # pair, or a multiple real root when it is 0).
    for a, e in random_windows(rng, 150):
        A, B, C, D = exact_coefficients(a, e)
        assert B * B <= 3 * A * C
        discriminant = 18 * A * B * C * D - 4 * B**3 * D + B**2 * C**2
        discriminant -= 4 * A * C**3 + 27 * A**2 * D**2
        assert discriminant <= 0


def test_theorem_8_equality_case_is_a_triple_root():
    # e_j = c a_j makes Cauchy–Schwarz tight: G = A (λ − c)³, λ* = c.
    a = np.array([1.0, -2.0, 0.5, 3.0])
    A, B, C, _ = exact_coefficients(a, 0.75 * a)
    assert B * B == 3 * A * C
    assert cubic_real_root(*coefficients(a, 0.75 * a)) == 0.75
    assert blmf_gain(a, 0.75 * a) == 0.75


def near_triple_windows(rng):
    """``e_j ≈ c a_j``: ratios equal up to a relative spread 0 … 1e-4."""
    for spread in (0.0, 1e-14, 1e-11, 1e-8, 1e-6, 1e-4):
        for _ in range(20):
            n = int(rng.integers(1, 30))
            a = rng.standard_normal(n)
            yield a, rng.uniform(-2, 2) * a * (1 + spread * rng.standard_normal(n))


FAMILIES = {
    "random": lambda rng: random_windows(rng, 300),
    "converged_noisy": converged_noisy_windows,
    "near_triple": near_triple_windows,
}


@pytest.mark.parametrize("family", FAMILIES)
def test_root_is_accurate_to_its_condition_number(rng, family):
    count = 0
    for a, e in FAMILIES[family](rng):
        coeffs = coefficients(a, e)
        assert_backward_stable(coeffs, cubic_real_root(*coeffs))
        assert_gain_brackets_exact_gain(a, e, blmf_gain(a, e))
        count += 1
    assert count >= 120


def test_gain_of_a_single_sample_fits_it():
    # The first step after a contact (n = 1) is a triple root, G = a⁴(λ − e/a)³:
    # the coefficients fix λ only to ~ε^{1/3}, the data refinement to an ulp.
    rng = np.random.default_rng(7)
    for a, e in rng.standard_normal((200, 2)):
        assert blmf_gain([a], [e]) == pytest.approx(e / a, rel=2 * EPS, abs=0)


def test_cardano_root_equals_the_real_root_of_np_roots(rng):
    for a, e in random_windows(rng, 300):
        coeffs = coefficients(a, e)
        roots = np.roots(coeffs)
        real = roots[roots.imag == 0].real
        assert real.size == 1  # Theorem 8: the other two are a complex pair
        lam = cubic_real_root(*coeffs)
        # np.roots (companion eigenvalues, balanced) is accurate to ~ε κ_c with
        # its own condition number; 1e3 ε κ covers it with a wide margin.
        kappa = max(root_condition(coeffs, lam), 1.0)
        assert abs(real[0] - lam) <= 1e3 * EPS * kappa * abs(lam)


def block_cost(a, e, lam):
    return 0.25 * np.sum((e - lam * a) ** 4)  # eq. (7.9) along u


def test_gain_minimises_the_block_cost_along_the_direction(rng):
    for a, e in random_windows(rng, 100):
        lam = blmf_gain(a, e)
        # Search in the relative variable s = λ/λ_g, so Brent's absolute floor
        # (1e-11) does not matter whatever the scale of λ.
        found = minimize_scalar(
            lambda s, a=a, e=e, lam=lam: block_cost(a, e, s * lam), bracket=(0.0, 2.0)
        )
        # Brent stops when the cost no longer changes above its rounding, so
        # near the flat bottom of the quartic it places s only to about
        # √(ε J / (J'' λ²)) (observed ≤ 1e-5); its cost is never below ours
        # beyond the rounding of the cost (a few ε relative).
        assert abs(found.x - 1.0) <= 1e-4
        assert block_cost(a, e, lam) <= block_cost(a, e, found.x * lam) * (1 + 8 * EPS)


def test_d_is_minus_the_gradient_norm_not_plus(rng):
    # With u = −g/‖g‖ the descent direction, Σ a_j e_j³ = −uᵀg = ‖g‖, so
    # D = −‖g‖ (the thesis prints +‖g‖): G(0) = dJ/dλ(0) < 0 and λ_g > 0.
    phi, y = kv_data(rng, 50, noise=0.1)
    e = y - phi @ np.array([200.0, 2.0])
    g = -phi.T @ e**3  # eq. (7.10)
    u = -g / np.linalg.norm(g)
    a = phi @ u
    A, B, C, D = coefficients(a, e)
    np.testing.assert_allclose(D, -np.linalg.norm(g), rtol=1e-12)  # two sums, rounding
    lam = blmf_gain(a, e)
    assert lam > 0
    assert block_cost(a, e, lam) < block_cost(a, e, 0.0)
    # With the printed sign the root is negative: a step that raises the cost.
    wrong = cubic_real_root(A, B, C, -D)
    assert wrong < 0
    assert block_cost(a, e, wrong) > block_cost(a, e, 0.0)


def test_each_step_is_the_exact_line_minimiser_on_its_window(rng):
    # Far from convergence (the first steps from θ = 0 on noisy eq. (B.1)) the
    # gradient is large against its round-off, so the direction the test
    # computes agrees with the estimator's to ~1e-14; the estimator's gain
    # must then be the exact minimiser of (7.9) along it, to the data bound.
    phi, y = appendix_b_data(rng, 60, noise=0.3)
    window = 10
    est = BLMF(4, window, np.zeros(4))
    for k in range(len(y)):
        theta = est.theta
        est.step(phi[k], y[k])
        rows = slice(max(0, k + 1 - window), k + 1)
        e = y[rows] - phi[rows] @ theta
        g = -phi[rows].T @ e**3  # eq. (7.10)
        rounding = (window + 4) * EPS * np.abs(phi[rows].T) @ np.abs(e) ** 3
        assert np.linalg.norm(rounding) < 1e-12 * np.linalg.norm(g)
        u = -g / np.linalg.norm(g)
        assert_gain_brackets_exact_gain(phi[rows] @ u, e, est.last_gain)
        step = est.theta - theta
        # θ_{k+1} = θ_k + λ_g u_k (7.5), up to the rounding of u and the sum.
        np.testing.assert_allclose(
            step,
            est.last_gain * u,
            rtol=0,
            atol=1e-12 * abs(est.last_gain) + 4 * EPS * np.max(np.abs(est.theta)),
        )


@pytest.mark.parametrize("window", [10, 50])
def test_recovers_the_true_parameters_on_appendix_b_data(rng, window):
    # Noiseless eq. (B.1): steepest descent with exact line search on the
    # quartic cost (homogeneous of degree 4 in θ − θ*) converges linearly;
    # measured, every estimate is within 1e-8 after 330 (L = 10) and 440
    # (L = 50) samples. 700 leaves a margin.
    phi, y = appendix_b_data(rng, 1200)
    theta = BLMF(4, window, np.zeros(4)).run(phi, y)
    error = np.max(np.abs(theta[700:] - APPENDIX_B_THETA) / np.abs(APPENDIX_B_THETA))
    assert error < 1e-8


def test_recovers_the_true_parameters_on_kv_data(rng):
    # Measured: within 1e-8 from sample 80 on (W = 300); 300 leaves a margin.
    phi, y = kv_data(rng, 1000)
    theta = BLMF(2, 300, np.zeros(2)).run(phi, y)
    np.testing.assert_allclose(theta[300:], np.tile(KV_THETA, (700, 1)), rtol=1e-8)


def test_no_update_when_all_errors_vanish():
    est = BLMF(2, 5, [1.0, 2.0])
    for phi in ([1.0, 0.0], [0.0, 1.0], [2.0, 3.0]):
        np.testing.assert_array_equal(est.step(phi, phi[0] + 2 * phi[1]), [1.0, 2.0])
        assert est.last_gain == 0.0


@pytest.mark.parametrize(
    "coeffs, root",
    [
        ((1.0, 0.0, 0.0, -8.0), 2.0),  # λ³ = 8
        ((-1.0, 0.0, 0.0, 8.0), 2.0),  # A < 0: same roots
        ((1.0, -6.0, 12.0, -8.0), 2.0),  # (λ − 2)³: p = q = 0
        ((1.0, 0.0, -3.0, 2.0), -2.0),  # (λ − 1)²(λ + 2): the simple root
        ((2.0, 0.0, 0.0, 0.0), 0.0),
        ((1.0, 0.0, 1.0, 0.0), 0.0),  # λ(λ² + 1)
        ((1.0, 0.0, 1e-200, -1e-300), None),  # tiny coefficients: no underflow
        ((1e-300, 1e-150, 1.0, -1.0), None),  # huge ratios: no overflow
    ],
)
def test_cubic_real_root_special_cases(coeffs, root):
    lam = cubic_real_root(*coeffs)
    if root is not None:
        assert lam == root  # every operation is exact for these
    else:
        assert math.isfinite(lam)
        assert_backward_stable(coeffs, lam)


@pytest.mark.parametrize(
    "coeffs, match",
    [
        ((0.0, 1.0, 1.0, 1.0), "A must be non-zero"),
        ((1.0, -6.0, 11.0, -6.0), "three distinct real roots"),  # (λ−1)(λ−2)(λ−3)
        ((1.0, np.nan, 0.0, 0.0), "B must be a finite real scalar"),
        ((1.0, 0.0, np.inf, 0.0), "C must be a finite real scalar"),
        ((1.0, 0.0, 0.0, [1.0]), "D must be a finite real scalar"),
        (("1", 0.0, 0.0, 0.0), "A must be a finite real scalar"),
    ],
)
def test_cubic_real_root_errors(coeffs, match):
    with pytest.raises(ValueError, match=match):
        cubic_real_root(*coeffs)


@pytest.mark.parametrize(
    "a, e, match",
    [
        (np.zeros(3), np.ones(3), "a must not be all zero"),
        (np.ones(3), np.ones(2), "a and e must be one-dimensional of the same shape"),
        (np.ones((2, 2)), np.ones((2, 2)), "a and e must be one-dimensional"),
        (np.ones(2), [1.0, np.nan], "a and e must be finite"),
    ],
)
def test_blmf_gain_errors(a, e, match):
    with pytest.raises(ValueError, match=match):
        blmf_gain(a, e)
