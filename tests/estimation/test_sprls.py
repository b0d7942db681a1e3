"""SPRLS, thesis §7.4.2 (B2) and §7.6.5.

``P_{k+1} = (1/λ)[P_k − L_{k+1} φ_{k+1}ᵀ P_k + β NINT(γ e_{k−1}²) I]`` with
``e_{k−1} = F_k − φ_kᵀ θ_{k−1}``, the a-priori error of the *previous* sample.
Reference values come from the EWRLS core on the same data (the kick is the
only difference) and from hand-computed NINT values.
"""

import numpy as np
import pytest

from teleop_drake.estimation import EWRLS, SPRLS, ExponentialForgetting
from teleop_drake.estimation.sprls import nint

from .test_linear_estimators import KV_THETA, PERIOD, kv_data

EPS = np.finfo(float).eps


def covariances(est, phi, y):
    out = []
    for k in range(len(y)):
        est.step(phi[k], y[k])
        out.append(est.covariance)
    return np.array(out)


@pytest.mark.parametrize(
    "forgetting", [1.0, 0.97, ExponentialForgetting(0.99, 5.0, PERIOD)], ids=str
)
@pytest.mark.parametrize("beta, gamma", [(100.0, 0.0), (0.0, 2.0)])
def test_without_perturbation_it_is_exactly_ewrls(rng, forgetting, beta, gamma):
    phi, y = kv_data(rng, 500, noise=1.0)  # large errors: γe² ≫ 0.5 often
    sp = SPRLS(2, forgetting, 1e3, np.zeros(2), beta, gamma)
    ew = EWRLS(2, forgetting, 1e3, np.zeros(2))
    np.testing.assert_array_equal(covariances(sp, phi, y), covariances(ew, phi, y))
    np.testing.assert_array_equal(sp.theta, ew.theta)


@pytest.mark.parametrize(
    "x, expected",
    [
        (0.0, 0.0),
        (0.49999999999999994, 0.0),  # ⌊x + 0.5⌋ would give 1 here
        (np.nextafter(0.5, 0.0), 0.0),
        (0.5, 1.0),  # tie: away from zero (Python's round gives 0)
        (1.5, 2.0),
        (2.5, 3.0),  # tie: away from zero (round-half-even gives 2)
        (2.4999999999999996, 2.0),
        (-0.5, -1.0),
        (-2.5, -3.0),
        (7.3, 7.0),
        (2.0**53 + 2.0, 2.0**53 + 2.0),
        (np.inf, np.inf),
    ],
)
def test_nint_rounds_ties_away_from_zero(x, expected):
    assert nint(x) == expected
    assert isinstance(nint(x), float)


def one_dimensional(beta, gamma, forgetting=1.0):
    return (
        SPRLS(1, forgetting, 2.0, np.zeros(1), beta, gamma),
        EWRLS(1, forgetting, 2.0, np.zeros(1)),
    )


@pytest.mark.parametrize(
    "first_output, kicks",
    [
        (0.5, 1.0),  # γe² = 2 · 0.25 = 0.5 exactly: NINT = 1
        (np.nextafter(0.5, 0.0), 0.0),  # γe² = 0.5 − 2⁻⁵³: dead zone
        (np.sqrt(1.25), 3.0),  # γe² ≈ 2.5: NINT = 3 (ties away from zero)
    ],
)
@pytest.mark.parametrize("forgetting", [1.0, 0.8])
def test_dead_zone_boundary_and_kick_size(first_output, kicks, forgetting):
    beta, gamma = 10.0, 2.0
    sp, ew = one_dimensional(beta, gamma, forgetting)
    # Sample 1 has the a-priori error e_1 = y_1 (θ0 = 0); no previous error yet.
    sp.step([1.0], first_output)
    ew.step([1.0], first_output)
    assert sp.last_perturbation == 0.0
    np.testing.assert_array_equal(sp.covariance, ew.covariance)
    # Sample 2 is the update kicked by e_1 (the previous sample's error).
    sp.step([1.0], first_output)
    ew.step([1.0], first_output)
    assert sp.last_perturbation == kicks
    # The kick enters inside the bracket of (7.21): P_sp − P_ew = β NINT / λ,
    # up to the rounding of one addition, one division and the difference
    # itself: a few ulps of P_sp.
    difference = sp.covariance - ew.covariance
    np.testing.assert_allclose(
        difference,
        [[beta * kicks / forgetting]],
        rtol=0,
        atol=4 * EPS * sp.covariance[0, 0],
    )
    if kicks == 0.0:
        np.testing.assert_array_equal(difference, [[0.0]])


def test_kick_is_driven_by_the_previous_a_priori_error():
    sp = SPRLS(1, 1.0, 1.0, np.zeros(1), 1.0, 1.0)
    errors = []
    perturbations = []
    for y in [0.1, 3.0, 0.0, 0.0]:
        sp.step([1.0], y)
        errors.append(sp.last_error)
        perturbations.append(sp.last_perturbation)
    assert perturbations[0] == 0.0  # no previous error at the first step
    for k in range(1, 4):
        assert perturbations[k] == nint(errors[k - 1] ** 2)  # γ = 1
    assert (
        perturbations[1] == 0.0 and perturbations[2] > 0.0
    )  # the jump kicks one later
    sp.reset()
    sp.step([1.0], 0.0)
    assert sp.last_perturbation == 0.0  # reset forgets the previous error


def test_forgetting_restarts_on_perturbation():
    schedule = ExponentialForgetting(0.99, 5.0, PERIOD)
    ys = [0.1] * 5 + [5.0] + [0.1] * 3  # one large error at sample index 5
    restarting = SPRLS(1, schedule, 1.0, np.zeros(1), 1.0, 1.0, True)
    plain = SPRLS(1, schedule, 1.0, np.zeros(1), 1.0, 1.0, False)
    used = {True: [], False: []}
    perturbed = []
    for y in ys:
        for flag, est in ((True, restarting), (False, plain)):
            est.step([1.0], y)
            used[flag].append(est.last_forgetting_factor)
        perturbed.append(restarting.last_perturbation > 0)
    assert used[False] == [schedule.factor(k) for k in range(len(ys))]
    first = perturbed.index(True)
    assert first == 6  # the update after the large error
    assert used[True][:first] == used[False][:first]
    # The perturbed update already uses λ0, and the schedule runs on from there.
    assert used[True][first] == 0.99
    later = [k for k in range(first + 1, len(ys)) if not perturbed[k]]
    for k in later:
        restart = max(j for j in range(k + 1) if perturbed[j])
        assert used[True][k] == schedule.factor(k - restart)


def test_perturbation_speeds_up_tracking_after_a_jump(rng):
    # §7.4.5: once RLS has converged its gain vanishes and it cannot follow a
    # change; SPRLS's kick restores the gain. K jumps 300 → 600 N/m.
    phi, y = kv_data(rng, 4000)
    y[2000:] += 300.0 * phi[2000:, 0]
    noise = 0.01 * rng.standard_normal(4000)  # N, below the dead zone 1/√(2γ) = 0.5 N
    sp = SPRLS(2, 1.0, 1e6, np.zeros(2), 100.0, 2.0).run(phi, y + noise)
    rls = EWRLS(2, 1.0, 1e6, np.zeros(2)).run(phi, y + noise)
    after = 2000 + 200  # 0.2 s after the jump
    # Seeded and deterministic; observed |K̂ − 600| = 8.3 (SPRLS) and 273 N/m (RLS),
    # the bounds leave a margin of about 1.5× and 4.5×.
    assert abs(sp[after, 0] - 600.0) < 0.02 * 600.0
    assert abs(rls[after, 0] - 600.0) > 0.1 * 600.0


def test_recovers_the_true_parameters_on_noiseless_data(rng):
    # From θ0 = 0 the first errors (≈ 1.8 N) kick P (NINT(2e²) up to 7); once the
    # errors fall below the dead zone it is EWRLS with λ = 0.98, whose prior
    # and kicks are forgotten as 0.98^N: only round-off is left at N = 3000.
    phi, y = kv_data(rng, 3000)
    est = SPRLS(2, 0.98, 1e3, np.zeros(2), 100.0, 2.0)
    theta = est.run(phi, y)[-1]
    np.testing.assert_allclose(theta, KV_THETA, rtol=1e-8)


@pytest.mark.parametrize(
    "beta, gamma, match",
    [
        (-1.0, 1.0, r"beta must be a finite real scalar in \[0, inf\)"),
        (np.nan, 1.0, r"beta must be a finite real scalar"),
        (1.0, -1e-9, r"gamma must be a finite real scalar in \[0, inf\)"),
        (1.0, np.inf, r"gamma must be a finite real scalar"),
        (1.0, "2", r"gamma must be a finite real scalar"),
    ],
)
def test_bad_beta_gamma_raise(beta, gamma, match):
    with pytest.raises(ValueError, match=match):
        SPRLS(2, 1.0, 1.0, np.zeros(2), beta, gamma)
