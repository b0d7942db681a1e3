"""Appendix B experiment: the (B.1) generator, estimator sanity, quick reproduce, determinism."""

import math
from dataclasses import replace

import numpy as np
import pytest
from teleop_drake.experiments import ch7_appendix_b as appb

CFG = appb.AppendixBConfig()
TH1, TH2 = np.array(CFG.theta_k1), np.array(CFG.theta_k2)

CLAIM_IDS = (
    {
        f"appB.convergence_L{w}{s}"
        for w in (10, 50, 100)
        for s in ("", "_blms", "_ewrls")
    }
    | {f"appB.std_L{w}{s}" for w in (10, 50, 100) for s in ("", "_blms", "_ewrls")}
    | {
        "appB.convergence_grows_with_L",
        "appB.ewrls_least_noise",
        "appB.ewrls_forgetting_L10",
        "appB.theta1_start_blmf",
        "appB.theta1_start_blms",
        "appB.rise_ratio_theta1",
        "appB.rise_ratio_theta2",
        "appB.rise_ratio_theta3",
        "appB.gain_ratio_at_jump",
        "appB.gain_ratio_at_return",
        "appB.error_below_one",
        "appB.error_below_one_blms",
        "appB.blmf_fastest_initial",
        "appB.blmf_beats_blms_at_jumps",
    }
)


def test_schedule_matches_k1_k2_definition():
    # App. B: K1 = {k < 100, k > 600}, K2 = {100 ≤ k ≤ 600}
    theta = appb.parameter_schedule(1000, 100, 600, TH1, TH2)
    for k, expected in (
        (0, TH1),
        (99, TH1),
        (100, TH2),
        (600, TH2),
        (601, TH1),
        (999, TH1),
    ):
        np.testing.assert_array_equal(theta[k], expected, err_msg=f"k = {k}")
    assert appb.change_events(CFG) == {"start": 0, "jump": 100, "return": 601}


def test_generator_matches_b1_by_hand():
    # (B.1) y_k = θ1 + θ2 u_{k−1} + θ3 u²_{k−1} + θ4 y_{k−1} + n_k, y_{−1} = 0, worked by
    # hand with K2 parameters at k = 2 only. Exact decimals: tolerance 1e-12 (round-off).
    theta = appb.parameter_schedule(4, 2, 2, TH1, TH2)
    u = [0.5, -1.0, 2.0, 0.0]  # u_{−1}, u_0, u_1, u_2
    n = [0.1, -0.2, 0.0, 0.3]
    phi, y = appb.simulate_b1(theta, u, n)
    y0 = 2 + 2 * 0.5 + 2 * 0.25 - 0.1 * 0 + 0.1  # 3.6
    y1 = 2 - 2 + 2 - 0.1 * y0 - 0.2  # 1.44
    y2 = 5 + 10 * 2 + 20 * 4 - 0.1 * y1  # 104.856 (K2)
    y3 = 2 - 0.1 * y2 + 0.3  # −8.1856
    np.testing.assert_allclose(y, [3.6, 1.44, 104.856, -8.1856], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y, [y0, y1, y2, y3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        phi,
        [[1, 0.5, 0.25, 0], [1, -1, 1, y0], [1, 2, 4, y1], [1, 0, 0, y2]],
        rtol=0,
        atol=1e-12,
    )


def test_generate_trial_draws_inputs_then_noise():
    seed = appb.trial_seeds(CFG.master_seed, 3)[2]
    trial = appb.generate_trial(seed, CFG)
    rng = np.random.default_rng(seed)
    np.testing.assert_array_equal(
        trial.inputs, rng.normal(0, CFG.input_std, CFG.n_samples)
    )
    np.testing.assert_array_equal(
        trial.noise, rng.normal(0, CFG.noise_std, CFG.n_samples)
    )
    phi, y = appb.simulate_b1(trial.theta, trial.inputs, trial.noise)
    np.testing.assert_array_equal(trial.y, y)
    np.testing.assert_array_equal(trial.phi, phi)
    # |θ4| = 0.1 < 1: the AR part is stable; |y| is bounded by (|θ1| + |θ2||u| + |θ3|u² +
    # |n|)/(1 − |θ4|) sample by sample.
    th = trial.theta
    bound = (
        np.abs(th[:, 0])
        + np.abs(th[:, 1] * trial.inputs)
        + th[:, 2] * trial.inputs**2
        + np.abs(trial.noise)
    ).max() / (1 - 0.1)
    assert np.abs(trial.y).max() <= bound


def test_trial_seeds_are_prefix_stable():
    a = appb.trial_seeds(7, 3)
    b = appb.trial_seeds(7, 5)
    for sa, sb in zip(a, b, strict=False):  # a is a prefix of b
        assert np.array_equal(sa.generate_state(4), sb.generate_state(4))


@pytest.mark.parametrize("window", [10, 50, 100])
def test_noiseless_estimators_converge_in_each_segment(window):
    # Noiseless (B.1) with 1000-sample segments (K1, K2, K1), six seeds. What round-off
    # cannot flip is asserted; what it can is asserted only as a statistic over seeds.
    # On K2 the regressor Gram matrix has condition ≈ 3e3 (E[y²] ≈ 1400 against ≲ 3), and
    # one steepest-descent step per sample (BLMS, BLMF) creeps along its weakest direction
    # (mostly θ1): the late trajectory there is chaotic in the round-off (a 1e-15 relative
    # change of y moves the θ error at the end of K2 between 1e-3 and 0.1 for BLMS, L = 10).
    # Bounds, relative to the largest jump (θ3: 18):
    # * output error φ·(θ̂ − θ) over the last 100 samples of every segment, rms relative to
    #   rms(y): < 1e-2 for every method and seed (largest measured 7e-4, BLMS L = 10; the
    #   descent minimises exactly this error, so its size is not at the mercy of round-off);
    # * θ error at the end of each K1 segment (well conditioned: every core converges to
    #   ≲ 1e-10, except EWRLS at L = 100 whose long memory leaves 8e-3) and of every EWRLS
    #   segment (a contraction, not chaotic): < 1e-3·18;
    # * BLMS/BLMF θ error at the end of K2: median over the six seeds < 1e-2·18 (largest
    #   single value measured over seeds and 1e-15 perturbations of y: 0.10; medians ≲ 0.02).
    cfg = replace(
        CFG, noise_std=0.0, n_samples=3000, change_start=1000, change_end=1999
    )
    trials = [
        appb.generate_trial(np.random.SeedSequence(seed), cfg) for seed in range(1, 7)
    ]
    for method in appb.METHODS:
        k2_errors = []
        for seed, trial in enumerate(trials, start=1):
            tr = appb.track(
                appb.make_estimator(method, window, cfg.ewrls_covariance),
                trial.phi,
                trial.y,
            )
            for end in (999, 1999, 2999):
                s = slice(end - 99, end + 1)
                fit = np.einsum("ij,ij->i", trial.phi[s], tr.theta[s] - trial.theta[s])
                rel = np.sqrt(np.mean(fit**2) / np.mean(trial.y[s] ** 2))
                assert rel < 1e-2, (
                    f"{method}, L = {window}, seed {seed}, k = {end}: {rel:.3g}"
                )
                err = np.abs(tr.theta[end] - trial.theta[end]).max()
                if end == 1999 and method != "EWRLS":
                    k2_errors.append(err)
                else:
                    assert err < 1e-3 * 18, (
                        f"{method}, L = {window}, seed {seed}, k = {end}: error {err:.3g}"
                    )
        if k2_errors:
            median = float(np.median(k2_errors))
            assert median < 1e-2 * 18, (
                f"{method}, L = {window}: median K2 error {median:.3g}"
            )


def test_ewrls_steady_state_std_matches_theory():
    # Analytic check of generator + EWRLS: on stationary (B.1) data u ⟂ (1, u², y_{k−1}),
    # so (R⁻¹)_22 = 1/σ_u² and Var θ̂2 ≈ σ_n²/σ_u² (1 − λ)/(1 + λ) for long memory.
    # L = 50: theory 0.02985. Tolerance 15 %: 3× the sampling error of an SD from
    # ~39 000/101 ≈ 390 independent stretches (≈ 3.6 %), plus the finite-memory
    # correction of the formula (≈ (p + 1)/(2L) = 5 % at p = 4 parameters).
    window = 50
    cfg = replace(CFG, n_samples=40000, change_start=0, change_end=40000)
    std = appb.steady_state_std(replace(cfg, windows=(window,)), 40000)[window]["EWRLS"]
    lam = window / (window + 1)
    theory = CFG.noise_std / CFG.input_std * math.sqrt((1 - lam) / (1 + lam))
    assert std == pytest.approx(theory, rel=0.15)


def _reference_step(phi, y, theta, power):
    """Independent one step of BLMS (power 2) / BLMF (power 4), eqs. (7.5)–(7.12)."""
    e = y - phi @ theta
    g = -(phi.T @ e ** (power - 1))
    u = -g / np.linalg.norm(g)
    a = phi @ u
    if power == 2:
        return theta + (a @ e) / (a @ a) * u
    if a.size == 1:  # single sample: the quartic (e − λa)⁴ has its minimum at e/a
        return theta + e[0] / a[0] * u
    coeffs = [
        np.sum(a**4),
        -3 * np.sum(a**3 * e),
        3 * np.sum(a**2 * e**2),
        -np.sum(a * e**3),
    ]
    roots = np.roots(coeffs)
    lam = roots[np.argmin(np.abs(roots.imag))].real
    for _ in range(4):  # Newton on dJ/dλ = −Σ a (e − λa)³ from the data
        r = e - lam * a
        lam += np.sum(a * r**3) / (3 * np.sum(a**2 * r**2))
    return theta + lam * u


@pytest.mark.parametrize("method, power", [("BLMS", 2), ("BLMF", 4)])
def test_block_cores_match_an_independent_step(method, power):
    # One-step map of the cores against numpy on the window, from the core's own previous
    # estimate (whole trajectories diverge from round-off: the ill-conditioned descent
    # amplifies 1e-16 differences). Tolerance 1e-9 relative: round-off of the sums of
    # O(L) terms of size up to |y|⁴ ≈ 1e9 relative to the step.
    trial = appb.generate_trial(appb.trial_seeds(CFG.master_seed, 1)[0], CFG)
    window = 10
    tr = appb.track(appb.make_estimator(method, window, 0), trial.phi, trial.y)
    previous = np.vstack([np.zeros(4), tr.theta[:-1]])
    for k in range(0, CFG.n_samples, 7):
        s = slice(max(0, k - window + 1), k + 1)
        ref = _reference_step(trial.phi[s], trial.y[s], previous[k], power)
        scale = max(1.0, np.abs(tr.theta[k]).max())
        assert np.abs(ref - tr.theta[k]).max() <= 1e-9 * scale, f"k = {k}"
        step = np.linalg.norm(tr.theta[k] - previous[k])
        assert tr.gain[k] == pytest.approx(
            step, rel=1e-9, abs=1e-12
        )  # λ_g ≥ 0, ‖u‖ = 1


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    out = tmp_path_factory.mktemp("appB")
    return out, appb.reproduce(out, quick=True, progress=lambda msg: None)


def test_quick_reproduce_claims(output, pinned):
    """Every claim's status and value band on the quick run (3 trials).

    Bands (besides conftest's): BLMS and BLMF descend along an ill-conditioned
    cost, which amplifies round-off (a 1e-15 change grows to 0.1 by k ≈ 800),
    so their *steady-state* statistics are not reproducible to the digit: a
    1-ulp change of the noise moves ``std_L*`` (BLMF) and ``std_L*_blms`` by
    up to 29 % and ``gain_ratio_at_return`` by 1 %. Those get ``CHAOTIC``
    (factor 2 either way), or ``±10 %`` for the ratios; ``std_L100_blms``
    changes status under that perturbation, so either status is accepted —
    the claim itself is round-off-marginal. Their *transient* measures
    (convergence and rise counts, first errors below one) did not move at all
    under the perturbation: ``COUNT`` (±2 %, a few samples of a 3-trial
    mean). EWRLS is a contraction: GRID.
    """
    _, res = output
    p = pinned
    assert {c.id for c in res.claims} == CLAIM_IDS

    def chaotic(v):
        return (v / 2, 2 * v)

    def count(v):
        return p.near(v, 0.02)

    rep, dif = "reproduced", "differs"
    p.check(
        res.claims,
        {
            "appB.convergence_L10": (rep, count(114.66666666666667)),
            "appB.convergence_L10_blms": (rep, count(117.66666666666667)),
            "appB.convergence_L10_ewrls": (rep, p.near(29.333333333333332, p.GRID)),
            "appB.convergence_L50": (rep, count(108.33333333333333)),
            "appB.convergence_L50_blms": (dif, count(151.66666666666666)),
            "appB.convergence_L50_ewrls": (rep, p.near(112.33333333333333, p.GRID)),
            "appB.convergence_L100": (rep, count(251.66666666666666)),
            "appB.convergence_L100_blms": (dif, count(121.33333333333333)),
            "appB.convergence_L100_ewrls": (dif, p.near(172.66666666666666, p.GRID)),
            "appB.std_L10": (rep, chaotic(0.05551671516698961)),
            "appB.std_L10_blms": (dif, chaotic(0.0391132428710105)),
            "appB.std_L10_ewrls": (rep, p.near(0.06822439202021008, p.GRID)),
            "appB.std_L50": (dif, chaotic(0.027304524176742017)),
            "appB.std_L50_blms": (dif, chaotic(0.018595469376797482)),
            "appB.std_L50_ewrls": (rep, p.near(0.027773529682537938, p.GRID)),
            "appB.std_L100": (rep, chaotic(0.07813434166245915)),
            "appB.std_L100_blms": ((dif, rep), chaotic(0.0154411942568789)),
            "appB.std_L100_ewrls": (rep, p.near(0.05759736015419892, p.GRID)),
            "appB.convergence_grows_with_L": (dif, p.exact(1.0)),
            "appB.ewrls_least_noise": (dif, p.exact(0.0)),
            # λ_f = L/(L + 1) at L = 10 is 0.90909…, printed 0.9091 (4 decimals)
            "appB.ewrls_forgetting_L10": (rep, p.exact(10 / 11)),
            "appB.theta1_start_blmf": (dif, count(100.0)),
            "appB.theta1_start_blms": (rep, count(96.0)),
            "appB.rise_ratio_theta1": (rep, count(1.4285714285714286)),
            "appB.rise_ratio_theta2": (dif, count(1.5522388059701493)),
            "appB.rise_ratio_theta3": (dif, count(1.1538461538461537)),
            "appB.gain_ratio_at_jump": (dif, p.near(1.1538628541747553, p.GRID)),
            "appB.gain_ratio_at_return": (dif, p.near(1.0079445263494236, 0.1)),
            "appB.error_below_one": (dif, count(241.0)),
            "appB.error_below_one_blms": (dif, count(362.0)),
            "appB.blmf_fastest_initial": (dif, p.near(1.3477948856138178, 0.1)),
            "appB.blmf_beats_blms_at_jumps": (rep, p.near(0.9008482525213175, 0.1)),
        },
    )
    table = res.results["table_b1"]
    assert set(table["convergence"]) == set(appb.CRITERIA)
    for crit in appb.CRITERIA:
        for w in CFG.windows:
            assert set(table["convergence"][crit][w]) == set(appb.METHODS)


def test_quick_reproduce_figures(output):
    out, res = output
    names = {p.name for p, _ in res.figures}
    for n in ("01", "02", "03", "04", "05", "06"):
        assert any(x.startswith(f"figB_{n}") for x in names), n
    # appb.figures draws from the run's result (the reproduce entry point calls it)
    assert {"figB_01_blmf_blms.png", "figB_04_blmf_ewrls.png"} <= names
    assert all(p.parent == out and p.stat().st_size > 10_000 for p, _ in res.figures)
    assert all("Fig. B." in cap for p, cap in res.figures if p.name[5:7].isdigit())


SMALL = replace(CFG, windows=(10,))  # one window length: the cheap determinism runs


@pytest.fixture(scope="module")
def small_run():
    return appb.run(SMALL, quick=True, progress=lambda m: None)


def test_deterministic(small_run):
    # Same master seed → identical statistics (NaN-aware equality: EWRLS has no gain).
    again = appb.run(SMALL, quick=True, progress=lambda m: None)
    np.testing.assert_equal(again["table_b1"], small_run["table_b1"])
    np.testing.assert_equal(again["per_trial"], small_run["per_trial"])
    np.testing.assert_equal(again["steady_state_std"], small_run["steady_state_std"])
    other = appb.run(
        replace(SMALL, master_seed=SMALL.master_seed + 1),
        quick=True,
        progress=lambda m: None,
    )
    assert other["trial0"].y[0] != small_run["trial0"].y[0]
    assert other["table_b1"]["std"] != small_run["table_b1"]["std"]
