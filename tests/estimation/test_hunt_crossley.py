"""Hunt–Crossley estimators: single stage (7.31)–(7.37), double stage (7.27)–(7.28)."""

import copy
import math

import numpy as np
import pytest

from teleop_drake.estimation import EWRLS
from teleop_drake.estimation.contact import rmse_percent
from teleop_drake.estimation.hunt_crossley import (
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
    log_linearisation_residual,
    thesis_forgetting_factor,
)

T = 1e-3  # s
KC, BC, N = 1000.0, 1000.0, 1.2  # the project's stand-in rubber ball (Kc ~ Bc, n ~ 1)


def probe_motion(
    duration, amplitudes=(1e-3, 1.8e-3, 1.8e-3), frequencies=(4.0, 11.0, 15.0)
):
    """§7.5.5's three sines about x0 = 10 mm (always in contact): x (m), ẋ (m/s)."""
    t = np.arange(0.0, duration, T)
    a, w = np.asarray(amplitudes), np.asarray(frequencies)
    x = 0.010 + np.sin(np.outer(t, w)) @ a
    v = np.cos(np.outer(t, w)) @ (a * w)
    return t, x, v


def hc(x, v, kc=KC, bc=BC, n=N):
    return kc * x**n + bc * x**n * v  # eq. (7.26)


def regressor(x, v):
    return np.column_stack([np.ones_like(x), v, np.log(x)])  # φ of (7.37)


def regularised_ls(phi, y, theta0, p0):
    """θ̂_N of RLS with λ = 1 (EWRLS Notes): (P0⁻¹ + ΦᵀΦ)⁻¹(P0⁻¹θ0 + ΦᵀY)."""
    info = np.eye(phi.shape[1]) / p0 + phi.T @ phi
    return np.linalg.solve(info, theta0 / p0 + phi.T @ y)


def test_thesis_forgetting_factor():
    f = thesis_forgetting_factor(T)
    assert (f.initial, f.rate, f.time_step) == (0.99, 5.0, T)
    assert f.factor(0) == 0.99 and f.factor(1000) == pytest.approx(
        1 - 0.01 * math.exp(-5)
    )


def test_log_linearisation_residual():
    a = np.array([-0.1, -1e-3, 0.0, 1e-3, 0.1])
    r = log_linearisation_residual(a, 1.0, 1.0)
    np.testing.assert_allclose(r, np.log1p(a) - a, rtol=1e-15)
    # −a²/2 + a³/3 − a⁴/4: the (7.35) threshold gives |r| ≤ 0.0054 ("0.005").
    np.testing.assert_allclose(r[1:4], -(a[1:4] ** 2) / 2 + a[1:4] ** 3 / 3, atol=1e-12)
    assert abs(r[0]) < 0.0054 and abs(r[-1]) < 0.0054
    assert math.isnan(log_linearisation_residual(-2.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="stiffness"):
        log_linearisation_residual(0.0, 0.0, 1.0)


# ----------------------------------------------------------------------- single stage


def test_single_stage_exact_on_log_linear_data():
    # Data obeying (7.34) exactly: F = Kc xⁿ exp((Bc/Kc) ẋ). With λ = 0.999 the
    # prior's weight is 0.999^20000 ≈ 2e-9 of 1/P0: the estimate is the truth
    # up to the round-off of 20 000 RLS updates on a regressor with cond ≈ 1e4.
    _, x, v = probe_motion(20.0)
    f = KC * x**N * np.exp(BC / KC * v)
    est = HuntCrossleySingleStage(
        0.1, 0.0, 1.0, forgetting_factor=0.999, initial_covariance=1e4
    )
    run = est.run(x, v, f)
    np.testing.assert_allclose(est.theta, [math.log(KC), BC / KC, N], rtol=1e-9)
    np.testing.assert_allclose(run.params[-1], [KC, BC, N], rtol=1e-8)
    assert run.valid.all()  # max |Bc ẋ / Kc| = 0.051 < 0.1 everywhere

    f0 = KC * x**N  # Bc = 0: (7.26) itself is log-linear
    est0 = HuntCrossleySingleStage(
        0.1, 0.0, 1.0, forgetting_factor=0.999, initial_covariance=1e4
    )
    params = est0.run(x, v, f0).params[-1]
    np.testing.assert_allclose(params[[0, 2]], [KC, N], rtol=1e-8)
    assert abs(params[1]) < 1e-8 * KC


def test_single_stage_bias_on_hunt_crossley_data_is_the_log_residual():
    # Noiseless HC data: ln F = φᵀθ + r with r = ln(1 + a) − a, a = Bc ẋ/Kc
    # (max |a| = 0.051, inside (7.35)). With λ = 0.999 the prior is forgotten
    # (weight 0.999^20000 ≈ 2e-9) and EWRLS returns the weighted LS of
    # Y = Φθ + r: its error is exactly (ΦᵀWΦ)⁻¹ΦᵀW r, W = diag(λ^(N−1−j)).
    _, x, v = probe_motion(20.0)
    f = hc(x, v)
    est = HuntCrossleySingleStage(
        0.1, 0.0, 1.0, forgetting_factor=0.999, initial_covariance=1e4
    )
    params = est.run(x, v, f).params[-1]
    phi = regressor(x, v)
    weights = 0.999 ** np.arange(x.size - 1, -1, -1)
    r = log_linearisation_residual(v, KC, BC)
    assert np.max(np.abs(r)) < 0.0014  # a²/2 with a = 0.051
    bias = np.linalg.solve(
        (phi * weights[:, None]).T @ phi, (phi * weights[:, None]).T @ r
    )
    truth = np.array([math.log(KC), BC / KC, N])
    # 1e-9: the round-off of 20 000 updates (cond(ΦᵀWΦ) ≈ 1e4) and the 2e-9 prior.
    np.testing.assert_allclose(est.theta - truth, bias, rtol=0, atol=1e-9)
    # Achieved accuracy = that bias, second order in a: Kc −0.065 %, Bc −0.27 %,
    # n −0.008 % (printed by the assertion below if it changes).
    rel = params / [KC, BC, N] - 1
    predicted = np.array(
        [
            math.expm1(bias[0]),
            (1 + bias[1] / (BC / KC)) * math.exp(bias[0]) - 1,
            bias[2] / N,
        ]
    )
    np.testing.assert_allclose(rel, predicted, rtol=1e-4, atol=1e-9)
    assert np.all(np.abs(rel) < [0.005, 0.01, 0.001]), rel


# Table 7.5's initial sets I, II, III (Kc0 N/m, Bc0 N·s/m, n0)
INITIAL_SETS = [(0.1, 0.0, 1.0), (0.1, 0.0, 2.0), (2000.0, 4000.0, 2.0)]


@pytest.fixture(scope="module")
def thesis_runs():
    """20 s of noiseless HC data and the single stage's runs from each initial set
    (thesis forgetting factor); shared by the tests that compare against them."""
    _, x, v = probe_motion(20.0)
    f = hc(x, v)
    runs = [
        HuntCrossleySingleStage(*s, forgetting_factor=thesis_forgetting_factor(T)).run(
            x, v, f
        )
        for s in INITIAL_SETS
    ]
    return (x, v, f), runs


def test_single_stage_thesis_forgetting_converges_from_every_initial_set(thesis_runs):
    # Table 7.5: the single stage's estimates agree whatever the initial set
    # (fig. 7.19, Table 7.6's identical 9.71 %).
    _, runs = thesis_runs
    finals = np.array([run.params[-1] for run in runs])
    np.testing.assert_allclose(finals, np.tile(finals[0], (3, 1)), rtol=1e-3)
    np.testing.assert_allclose(finals[0], [KC, BC, N], rtol=0.01)  # the O(a²) bias


def test_validity_flag_boundary_and_negative_damping():
    # A tiny P0 freezes θ (the update moves θ by ~P0 φ e = 1e-15), so
    # θ2 = Bc0/Kc0 = 0.5 s/m and (7.35) flips at |ẋ| = 0.1/0.5 = 0.2 m/s.
    def flag(bc0, velocity):
        est = HuntCrossleySingleStage(1000.0, bc0, 1.0, initial_covariance=1e-15)
        est.step(0.01, velocity, hc(0.01, velocity, 1000.0, bc0, 1.0))
        return est.valid

    assert flag(500.0, 0.2 * (1 - 1e-6)) and flag(500.0, -0.2 * (1 - 1e-6))
    assert not flag(500.0, 0.2 * (1 + 1e-6)) and not flag(500.0, -0.2 * (1 + 1e-6))
    assert flag(0.0, 5.0)  # Bc = 0: a = 0, always valid
    assert flag(-500.0, 0.2 * (1 - 1e-6)) and not flag(-500.0, -0.2 * (1 + 1e-6))


def test_single_stage_gates_and_outside_contact():
    est = HuntCrossleySingleStage(
        1000.0, 500.0, 1.5, min_penetration=1e-3, force_threshold=0.2
    )
    start = est.params
    for x, f in [(1e-3, 1.0), (0.005, 0.2), (-0.002, 0.0), (0.01, -1.0)]:
        est.step(x, 0.0, f)  # at a gate (strict) or beyond: no update, held
        assert not est.in_contact and not est.valid
        np.testing.assert_array_equal(est.params, start)
        assert math.isnan(est.last_log_error)
    assert est.last_prediction_error == pytest.approx(
        -1.0 - 1000.0 * 0.01**1.5, rel=1e-14
    )
    est.step(0.01, 0.01, 1.2)
    assert est.in_contact and not math.isnan(est.last_log_error)
    moved = est.params
    est.step(0.0, 0.0, 0.0)
    np.testing.assert_array_equal(est.params, moved)  # "hold"

    reset = HuntCrossleySingleStage(
        1000.0,
        500.0,
        1.5,
        outside_contact="reset",
        forgetting_factor=thesis_forgetting_factor(T),
    )
    reset.step(0.01, 0.01, 1.2)
    reset.step(0.0, 0.0, 0.0)
    np.testing.assert_allclose(reset.params, start, rtol=1e-15)  # exp(ln Kc0)
    fresh = HuntCrossleySingleStage(
        1000.0, 500.0, 1.5, forgetting_factor=thesis_forgetting_factor(T)
    )
    np.testing.assert_array_equal(
        reset.step(0.01, 0.01, 1.2), fresh.step(0.01, 0.01, 1.2)
    )


def test_single_stage_input_and_constructor_errors():
    est = HuntCrossleySingleStage(1000.0, 500.0, 1.5)
    with pytest.raises(ValueError, match="x must be finite"):
        est.step(math.nan, 0.0, 1.0)
    with pytest.raises(ValueError, match="F must be finite"):
        est.step(0.01, 0.0, math.inf)
    for kc0 in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="initial_stiffness"):
            HuntCrossleySingleStage(kc0, 0.0, 1.0)
    with pytest.raises(ValueError, match="estimator"):
        HuntCrossleySingleStage(1.0, 0.0, 1.0, estimator="rls")
    with pytest.raises(ValueError, match="initial_covariance"):
        HuntCrossleySingleStage(1.0, 0.0, 1.0, initial_covariance=-1.0)
    with pytest.raises(ValueError, match="validity_threshold"):
        HuntCrossleySingleStage(1.0, 0.0, 1.0, validity_threshold=0.0)
    with pytest.raises(ValueError, match="forgetting_factor"):
        HuntCrossleySingleStage(1.0, 0.0, 1.0, forgetting_factor=1.5)


def test_single_stage_prediction_is_the_hc_law_with_estimates():
    est = HuntCrossleySingleStage(800.0, 400.0, 1.4)
    kc, bc, n = est.params
    assert (kc, bc, n) == pytest.approx((800.0, 400.0, 1.4), rel=1e-15)
    assert est.predict_force(0.01, 0.02) == pytest.approx(
        hc(0.01, 0.02, kc, bc, n), rel=1e-14
    )
    assert est.predict_force(-0.01, 0.02) == 0.0


def test_sp_variant_tracks_palpation_switches_where_ewrls_does_not():
    # §7.6.5: parameters switch every 5 s (stand-in PVC / PVC with inclusion).
    # EWRLS's gain has collapsed after the first convergence; SPRLS (β = 0.05,
    # γ = 2.5, λ reset to 0.99 on a perturbation) re-converges in each zone.
    t, x, v = probe_motion(15.0)
    zone = ((t // 5.0) % 2).astype(int)
    sets = np.array([[4000.0, 8000.0, 1.8], [15000.0, 15000.0, 1.8]])[zone]
    f = hc(x, v, sets[:, 0], sets[:, 1], sets[:, 2])
    errors = {}
    for name, kw in [
        ("ewrls", {}),
        (
            "sprls",
            {
                "estimator": "sprls",
                "beta": 0.05,
                "gamma": 2.5,
                "reset_forgetting_on_perturbation": True,
            },
        ),
    ]:
        est = HuntCrossleySingleStage(
            0.1, 0.0, 1.0, forgetting_factor=thesis_forgetting_factor(T), **kw
        )
        e = np.abs(est.run(x, v, f).prediction_error)
        errors[name] = [e[k - 1000 : k].mean() for k in (4999, 9999, 14999)]  # last 1 s
    # Zone 1: both converge (same core until the first perturbation).
    assert errors["ewrls"][0] < 0.01 and errors["sprls"][0] < 0.01
    # After the switches: SP back below the thesis's 0.05 N, EWRLS stuck far above.
    assert max(errors["sprls"][1:]) < 0.05
    assert min(errors["ewrls"][1:]) > 10 * max(errors["sprls"][1:])


# ----------------------------------------------------------------------- double stage


def test_double_stage_step_order_is_gamma1_then_gamma2():
    est = HuntCrossleyDoubleStage(900.0, 800.0, 1.1)
    x, v, f = 0.012, 0.03, hc(0.012, 0.03)
    params = est.step(x, v, f)
    g1 = EWRLS(2, 1.0, 100.0, [900.0, 800.0])
    g2 = EWRLS(1, 1.0, 100.0, [1.1])
    kc, bc = g1.step([x**1.1, x**1.1 * v], f)  # Γ1 with n̂_{k-1}
    (n,) = g2.step([math.log(x)], math.log(f / (kc + bc * v)))  # Γ2 with the new K̂, B̂
    np.testing.assert_array_equal(params, [kc, bc, n])
    assert est.exponent_updated and est.valid and est.in_contact
    assert est.last_prediction_error == pytest.approx(
        f - x**1.1 * (900 + 800 * v), rel=1e-14
    )


def test_double_stage_skips_gamma2_when_log_undefined():
    est = HuntCrossleyDoubleStage(1.0, 100.0, 1.5, initial_covariance=1e-12)
    est.step(0.01, -0.5, 0.1)  # K̂ + B̂ ẋ ≈ 1 − 50 < 0: ln undefined
    assert est.in_contact and not est.exponent_updated
    assert est.params[2] == 1.5


def test_double_stage_from_good_and_far_initial_values(thesis_runs):
    # Demonstration of §7.5.3 / fig. 7.20 on noiseless data (no tuning): from
    # ±5–10 % initial values the double stage lands near the truth with a
    # small force error; from Table 7.5's Set I it settles far away (the
    # coupled stages break Diolaiti's conditions (7.29)–(7.30)), while the
    # single stage, on the same data, converges from Set I.
    (x, v, f), single_runs = thesis_runs
    ff = thesis_forgetting_factor(T)

    def rmse(run):
        return run.params[-1], rmse_percent(f, f - run.prediction_error, T)

    good, good_rmse = rmse(
        HuntCrossleyDoubleStage(1050.0, 1050.0, 1.25, forgetting_factor=ff).run(x, v, f)
    )
    far, far_rmse = rmse(
        HuntCrossleyDoubleStage(0.1, 0.0, 1.0, forgetting_factor=ff).run(x, v, f)
    )
    single, single_rmse = rmse(single_runs[0])  # Set I
    # measured: good ≈ (1048, 1049, 1.21), RMSE ≈ 0.19 %; far ≈ (5, 6, 0.05),
    # RMSE ≈ 22 %; single stage ≈ (999, 997, 1.200), RMSE ≈ 0.07 %.
    np.testing.assert_allclose(good, [KC, BC, N], rtol=0.1)
    assert good_rmse < 1.0 and single_rmse < 1.0
    assert far[0] < 0.1 * KC and far_rmse > 10.0
    np.testing.assert_allclose(single, [KC, BC, N], rtol=0.01)


def test_double_stage_reset_and_copies():
    x, v = 0.01, 0.02
    est = HuntCrossleyDoubleStage(
        900.0,
        800.0,
        1.1,
        outside_contact="reset",
        forgetting_factor=thesis_forgetting_factor(T),
    )
    twin = copy.deepcopy(est)
    first = est.step(x, v, hc(x, v))
    est.step(-0.001, 0.0, 0.0)
    np.testing.assert_array_equal(est.params, [900.0, 800.0, 1.1])
    np.testing.assert_array_equal(est.step(x, v, hc(x, v)), first)
    np.testing.assert_array_equal(twin.step(x, v, hc(x, v)), first)
    with pytest.raises(ValueError, match="exponent_initial_covariance"):
        HuntCrossleyDoubleStage(1.0, 0.0, 1.0, exponent_initial_covariance=0.0)
    with pytest.raises(ValueError, match="initial_exponent"):
        HuntCrossleyDoubleStage(1.0, 0.0, math.inf)
