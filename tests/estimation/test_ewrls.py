"""EWRLS, thesis eqs. (7.20)–(7.22), and the exponential forgetting of §7.6.1.

The reference for every step is the closed form of the recursion: with
``w_j = Π_{i=j+1}^{N} λ_i`` and ``w_0 = Π_{i=1}^{N} λ_i``,
``P_N⁻¹ = w_0 P_0⁻¹ + Σ w_j φ_j φ_jᵀ`` and
``θ_N = P_N (w_0 P_0⁻¹ θ_0 + Σ w_j φ_j y_j)`` — for ``λ = 1`` batch least
squares with the prior ``(θ_0, P_0)``.
"""

import copy
import math

import numpy as np
import pytest

from teleop_drake.estimation import EWRLS, ExponentialForgetting

from .test_linear_estimators import KV_THETA, PERIOD, kv_data

EPS = np.finfo(float).eps
P0 = np.array([[1e4, 30.0], [30.0, 50.0]])  # SPD, (N/m)² and (N·s/m)² per N²
THETA0 = np.array([100.0, 1.0])  # N/m, N·s/m


def weighted_ls(phi, y, factors, p0=P0, theta0=THETA0):
    """Per-step closed form of the recursion for forgetting factors ``factors[k]``."""
    n, m = phi.shape
    info = np.linalg.inv(p0)
    vector = info @ theta0
    thetas, covariances = np.empty((n, m)), np.empty((n, m, m))
    for k in range(n):
        info = factors[k] * info + np.outer(phi[k], phi[k])
        vector = factors[k] * vector + phi[k] * y[k]
        covariances[k] = np.linalg.inv(info)
        thetas[k] = np.linalg.solve(info, vector)
    return thetas, covariances


def run_with_covariances(est, phi, y):
    thetas, covariances = [], []
    for k in range(len(y)):
        thetas.append(est.step(phi[k], y[k]))
        covariances.append(est.covariance)
    return np.array(thetas), np.array(covariances)


def relative_error(actual, expected):
    return np.max(np.abs(actual - expected)) / np.max(np.abs(expected))


@pytest.mark.parametrize(
    "forgetting, factors",
    [
        (1.0, lambda k: 1.0),
        (0.95, lambda k: 0.95),
        (
            ExponentialForgetting(0.99, 5.0, PERIOD),
            lambda k: 1 - 0.01 * math.exp(-5e-3 * k),
        ),
    ],
    ids=["rls", "constant", "exponential"],
)
def test_recursion_equals_regularised_weighted_least_squares(rng, forgetting, factors):
    phi, y = kv_data(rng, 400, noise=0.05)
    est = EWRLS(2, forgetting, P0, THETA0)
    thetas, covariances = run_with_covariances(est, phi, y)
    ref_thetas, ref_covariances = weighted_ls(phi, y, [factors(k) for k in range(400)])
    # Two exact algorithms for the same numbers: they differ by round-off only,
    # at most ~ N ε cond(P_N⁻¹) (≈ 2e-11 here; observed ≈ 2e-15).
    tol = len(y) * EPS * np.linalg.cond(ref_covariances[-1])
    assert relative_error(thetas, ref_thetas) < tol
    for k in (0, 1, 10, 399):
        assert relative_error(covariances[k], ref_covariances[k]) < tol


def test_rls_equals_batch_least_squares_with_the_prior(rng):
    # λ = 1: after N samples θ̂ is argmin ‖Y − Φθ‖² + (θ − θ0)ᵀP0⁻¹(θ − θ0).
    phi, y = kv_data(rng, 1000, noise=0.05)
    theta = EWRLS(2, 1.0, P0, THETA0).run(phi, y)[-1]
    info = np.linalg.inv(P0)
    augmented = np.vstack([phi, np.linalg.cholesky(info).T])
    target = np.concatenate([y, np.linalg.cholesky(info).T @ THETA0])
    expected = np.linalg.lstsq(augmented, target, rcond=None)[0]
    # Round-off only, ≤ N ε cond(ΦᵀΦ + P0⁻¹) as above.
    tol = len(y) * EPS * np.linalg.cond(augmented.T @ augmented)
    np.testing.assert_allclose(theta, expected, rtol=tol)


def test_one_step_by_hand():
    # m = 2, P0 = 2I, θ0 = 0, φ = [1, 1], y = 3, λ = 1/2:
    # φᵀPφ = 4, L = Pφ/(λ + 4) = [4/9, 4/9] (7.20), θ = 3L = [4/3, 4/3] (7.22),
    # P = (2I − L φᵀ P)/λ = 4I − (16/9)·1 (7.21).
    est = EWRLS(2, 0.5, 2.0, np.zeros(2))
    theta = est.step([1.0, 1.0], 3.0)
    # Each entry is a handful of correctly rounded operations: a few ulps.
    np.testing.assert_allclose(theta, [4 / 3, 4 / 3], rtol=4 * EPS)
    np.testing.assert_allclose(
        est.covariance, 4 * np.eye(2) - 16 / 9 * np.ones((2, 2)), rtol=8 * EPS
    )
    assert est.last_error == 3.0
    assert est.last_forgetting_factor == 0.5


def test_recovers_the_true_parameters_on_noiseless_data(rng):
    # The prior is forgotten as 0.98^N ≈ 4e-27 after N = 3000: only round-off is left.
    phi, y = kv_data(rng, 3000)
    theta = EWRLS(2, 0.98, 1e3, np.zeros(2)).run(phi, y)[-1]
    np.testing.assert_allclose(theta, KV_THETA, rtol=1e-8)


def test_covariance_stays_exactly_symmetric(rng):
    phi, y = kv_data(rng, 2000, noise=0.05)
    est = EWRLS(2, 0.9967, P0, THETA0)  # §7.4.5's λ_f
    est.run(phi, y)
    p = est.covariance
    np.testing.assert_array_equal(p, p.T)
    assert np.all(np.linalg.eigvalsh(p) > 0)


def test_exponential_forgetting_values():
    schedule = ExponentialForgetting(0.99, 5.0, PERIOD)
    assert schedule.factor(0) == 0.99  # 1 − (1 − 0.99) is exact (Sterbenz)
    # λ = 1 − 0.01 exp(−5 t) one second after the start "nearly reaches unity".
    assert math.isclose(schedule.factor(1000), 1 - 0.01 * math.exp(-5.0), rel_tol=EPS)
    assert 1 - schedule.factor(1000) < 1e-4
    assert ExponentialForgetting(0.9, 0.0, PERIOD).factor(10**6) == pytest.approx(0.9)
    est = EWRLS(1, schedule, 1.0, np.zeros(1))
    used = []
    for _ in range(5):
        est.step([1.0], 1.0)
        used.append(est.last_forgetting_factor)
    assert used == [schedule.factor(k) for k in range(5)]  # same expression: exact


def test_forgetting_restart_and_reset():
    schedule = ExponentialForgetting(0.99, 5.0, PERIOD)
    est = EWRLS(1, schedule, 1.0, np.zeros(1))
    for _ in range(3):
        est.step([1.0], 1.0)
    est.restart_forgetting()
    est.step([1.0], 1.0)
    assert est.last_forgetting_factor == 0.99
    est.step([1.0], 1.0)
    assert est.last_forgetting_factor == schedule.factor(1)
    est.reset()
    assert math.isnan(est.last_forgetting_factor)
    est.step([1.0], 1.0)
    assert est.last_forgetting_factor == 0.99
    constant = EWRLS(1, 0.9, 1.0, np.zeros(1))
    constant.restart_forgetting()  # a constant factor is unaffected
    constant.step([1.0], 1.0)
    assert constant.last_forgetting_factor == 0.9


def test_schedule_is_copied():
    schedule = ExponentialForgetting(0.99, 5.0, PERIOD)
    est = EWRLS(1, schedule, 1.0, np.zeros(1))
    schedule.initial = 0.5
    est.step([1.0], 1.0)
    assert est.last_forgetting_factor == 0.99
    held = est.forgetting_factor
    held.rate = 0.0
    assert est.forgetting_factor.rate == 5.0
    assert copy.deepcopy(est).forgetting_factor == ExponentialForgetting(
        0.99, 5.0, PERIOD
    )


@pytest.mark.parametrize(
    "forgetting, match",
    [
        (0.0, r"forgetting_factor must be a finite real scalar in \(0, 1\]"),
        (1.0 + 1e-12, r"forgetting_factor must be a finite real scalar in \(0, 1\]"),
        (-0.5, r"forgetting_factor must be a finite real scalar in \(0, 1\]"),
        (np.nan, r"forgetting_factor must be a finite real scalar in \(0, 1\]"),
        ("0.9", r"forgetting_factor must be a finite real scalar"),
        ([0.9], r"forgetting_factor must be a finite real scalar"),
        (
            ExponentialForgetting(0.0, 5.0, PERIOD),
            r"forgetting_factor.initial .* \(0, 1\]",
        ),
        (
            ExponentialForgetting(1.2, 5.0, PERIOD),
            r"forgetting_factor.initial .* \(0, 1\]",
        ),
        (
            ExponentialForgetting(0.99, -1.0, PERIOD),
            r"forgetting_factor.rate .* \[0, inf\)",
        ),
        (
            ExponentialForgetting(0.99, 5.0, 0.0),
            r"forgetting_factor.time_step .* \(0, inf\)",
        ),
        (ExponentialForgetting(0.99, 5.0, np.inf), r"forgetting_factor.time_step"),
    ],
)
def test_bad_forgetting_factor_raises(forgetting, match):
    with pytest.raises(ValueError, match=match):
        EWRLS(2, forgetting, 1.0, np.zeros(2))


@pytest.mark.parametrize(
    "covariance, match",
    [
        (0.0, r"initial_covariance must be a finite real scalar in \(0, inf\)"),
        (-1.0, r"initial_covariance must be a finite real scalar in \(0, inf\)"),
        (np.inf, r"initial_covariance must be a finite real scalar"),
        (
            np.eye(3),
            r"initial_covariance must be a positive scalar or have shape \(2, 2\)",
        ),
        (np.ones(2), r"initial_covariance must be a positive scalar or have shape"),
        (np.array([[1.0, 0.5], [0.4, 1.0]]), "initial_covariance must be symmetric"),
        (
            np.array([[1.0, 2.0], [2.0, 1.0]]),
            "initial_covariance must be positive definite",
        ),
        (np.array([[1.0, np.nan], [np.nan, 1.0]]), "initial_covariance must be finite"),
    ],
)
def test_bad_initial_covariance_raises(covariance, match):
    with pytest.raises(ValueError, match=match):
        EWRLS(2, 1.0, covariance, np.zeros(2))


def test_scalar_covariance_means_a_multiple_of_identity():
    est = EWRLS(3, 1.0, 7.0, np.zeros(3))
    np.testing.assert_array_equal(est.covariance, 7.0 * np.eye(3))
    matrix = EWRLS(2, 1.0, P0, THETA0)
    np.testing.assert_array_equal(matrix.covariance, P0)  # exactly symmetric: unchanged


# ------------------------------------------------------------ covariance windup


def test_unexcited_record_keeps_finite_sensible_estimates():
    """The issue-14 probe at rest: before, NaN parameters flagged valid after 13,748 samples.

    φ = [0.01, 0]: the damping direction is never excited, so without a bound
    P_BB grows as 0.95^-k and overflows. With it, the stiffness is the exact
    ratio F/x and the damping keeps its initial value.
    """
    from teleop_drake.estimation import KelvinVoigtContactEstimator

    est = KelvinVoigtContactEstimator(EWRLS(2, 0.95, 100.0, [100.0, 1.0]))
    run = est.run(np.full(14000, 0.01), np.zeros(14000), np.full(14000, 3.0))
    assert np.isfinite(run.params).all() and run.valid.all()
    # The excited direction still forgets at 0.95: the prior weighs 0.95^k ≈ 1e-312
    # at the end, so K = 3 / 0.01 to round-off; no update reaches B (P0 diagonal,
    # φ without an ẋ component), which keeps B0 = 1 to round-off.
    np.testing.assert_allclose(run.params[-1], [300.0, 1.0], rtol=1e-12)
    core = est.core
    assert core.bound_active
    assert core.max_covariance == 1e8 * 100.0  # the default: 1e8 × P0's eigenvalue
    # the saturated eigenvalue sits on the bound, to the round-off of one eigh
    np.testing.assert_allclose(
        np.linalg.eigvalsh(core.covariance)[-1], 1e10, rtol=1e-12
    )


def test_estimates_recover_after_a_rest(rng):
    """After 10 s at rest (bound active) excitation returns: the true KV parameters again."""
    rest = np.column_stack([np.full(10_000, 5e-3), np.zeros(10_000)])
    phi, y = kv_data(rng, 3000)
    est = EWRLS(2, 0.98, 1e3, np.zeros(2))
    est.run(rest, rest @ KV_THETA)
    assert est.bound_active
    theta = est.run(phi, y)[-1]
    assert not est.bound_active
    # noiseless data, the rest forgotten as 0.98^3000 ≈ 4e-27: round-off only
    np.testing.assert_allclose(theta, KV_THETA, rtol=1e-8)


def _rest_then_motion(rng):
    """200 samples at rest (P grows along ẋ), then the excited KV data."""
    rest = np.column_stack([np.full(200, 5e-3), np.zeros(200)])
    phi, y = kv_data(rng, 1000, noise=0.05)
    return np.vstack([rest, phi]), np.concatenate([rest @ KV_THETA, y])


def test_inactive_bound_is_bit_identical(rng):
    """Below the bound every step is (7.21) exactly: same bits whatever the bound."""
    phi, y = _rest_then_motion(rng)
    free = EWRLS(2, 0.98, 1.0, THETA0, max_covariance=1e300)
    thetas, peak = [], 0.0
    for k in range(len(y)):
        thetas.append(free.step(phi[k], y[k]))
        peak = max(peak, np.linalg.eigvalsh(free.covariance)[-1])
    thetas = np.array(thetas)
    assert peak > 50.0  # the rest wound P_BB up from 1 to 0.98^-200 ≈ 57
    same = EWRLS(2, 0.98, 1.0, THETA0, max_covariance=peak * (1 + 1e-9))
    np.testing.assert_array_equal(same.run(phi, y), thetas)
    capped = EWRLS(2, 0.98, 1.0, THETA0, max_covariance=peak * (1 - 1e-6))
    assert not np.array_equal(capped.run(phi, y), thetas)


def test_bound_caps_every_eigenvalue(rng):
    phi, y = _rest_then_motion(rng)
    est = EWRLS(2, 0.98, 1.0, THETA0, max_covariance=20.0)
    active = 0
    for k in range(len(y)):
        est.step(phi[k], y[k])
        active += est.bound_active
        p = est.covariance
        values = np.linalg.eigvalsh(p)
        # eigh reconstructs P to ~10 ε ‖P‖; P stays exactly symmetric and SPD
        assert values[-1] <= 20.0 * (1 + 1e-12) and values[0] > 0
        np.testing.assert_array_equal(p, p.T)
    assert active > 0  # 0.98^-k passes 20 at k = 149 of the 200 at rest


def test_default_bound_and_its_errors():
    from teleop_drake.estimation.ewrls import DEFAULT_COVARIANCE_RATIO

    largest = np.linalg.eigvalsh(P0)[-1]
    assert (
        EWRLS(2, 0.9, P0, THETA0).max_covariance == DEFAULT_COVARIANCE_RATIO * largest
    )
    for bad in (largest * (1 - 1e-9), math.nan, math.inf, "1e9"):
        with pytest.raises(
            ValueError,
            match=r"max_covariance must be a finite real scalar in "
            r"\[10000.1, inf\)",
        ):
            EWRLS(2, 0.9, P0, THETA0, max_covariance=bad)
