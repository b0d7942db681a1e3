"""Appendix B: BLMF vs BLMS vs EWRLS on the time-varying system (B.1), Table B.1.

Regenerates figs. B.1–B.6 and recomputes Table B.1 of thesis appendix B.1
(pp. 264–272) with the library's estimator cores
(:class:`~teleop_drake.estimation.BLMF`, eqs. (7.9)–(7.12);
:class:`~teleop_drake.estimation.BLMS`, eqs. (7.3)–(7.8);
:class:`~teleop_drake.estimation.EWRLS`, eqs. (7.20)–(7.22)).

The system (B.1) is

.. math::

    y_k = \\theta_{1k} + \\theta_{2k} u_{k-1} + \\theta_{3k} u_{k-1}^2
          + \\theta_{4k} y_{k-1} + n_k ,
    \\qquad
    \\varphi_k = [1,\\; u_{k-1},\\; u_{k-1}^2,\\; y_{k-1}]^T ,

with ``θ = (2, 2, 2, −0.1)`` on ``K1 = {k < 100} ∪ {k > 600}`` and
``θ = (5, 10, 20, −0.1)`` on ``K2 = {100 ≤ k ≤ 600}``, input ``u_k`` and noise
``n_k`` zero-mean white Gaussian with standard deviations 1 and 0.3, every
estimate initialised to zero, EWRLS with ``λ_f = L/(L + 1)``
(``λ_f/(1 − λ_f) = L``; 0.9091 for ``L = 10``).

Choices the thesis leaves open (each stated in the claims' notes):

* Time origin: ``k = 0, …, N − 1``; ``u_{−1}`` is drawn like every other
  input and ``y_{−1} = 0`` (the system at rest). The parameters change at
  ``k = 100`` (first sample of ``K2``) and back at ``k = 601`` (first sample
  of ``K1`` after it; the text says "at k = 600", the set definitions put
  ``k = 600`` in ``K2``). ``|θ4| = 0.1 < 1``, so the output stays bounded.
* Randomness: trial ``i`` draws its ``N`` inputs and then its ``N`` noise
  samples from ``default_rng(SeedSequence(2011).spawn(n)[i])`` (master seed
  ``AppendixBConfig.master_seed = 2011``); every method and window length
  sees the same data of a trial (common random numbers). The recomputed
  Table B.1 averages trials 0–4, as the thesis's 5 simulations; the claims
  use trials 0–39 (mean or median) and their spread for the tolerances.
* EWRLS ``P_0``: not given. ``P_0 = 10⁴ I``, a diffuse prior (``P_0⁻¹`` is
  ``10⁻⁴`` against ``Σ φφᵀ ≥ 1`` per sample); ``c I`` for ``c = 1 … 10⁶``
  changes no Table B.1 entry by more than the seed spread (results
  ``ewrls_initial_covariance``): by ``k = 100`` the prior is forgotten.
* Convergence (not defined by the thesis): iterations ``n = k_c − 100 + 1``
  (new-segment samples used) until ``θ̂_2`` *stays* within 10 % of the jump
  (``|θ̂_2 − 10| ≤ 0.8``) up to ``k = 600`` — primary, because a first-passage
  time counts a transient crossing as convergence (EWRLS crosses 9 within ~15
  samples, then swings), and 0.8 is ≥ 5× the largest post-convergence STD,
  so noise alone rarely leaves the band while 5 % (0.4) does. Also reported:
  the 5 % band, the first entry into the 10 % band and the thesis's rise time
  (the estimate first reaches 90 % of its final value, §B.1.1).
* STD after convergence: sample SD of ``θ̂_2 − θ_2`` over ``k = 400 … 600``,
  common to all methods, over the trials already converged by ``k = 400``;
  also ``k = 500 … 600``, from each trial's convergence to ``k = 600``, and a
  stationary 20 000-sample record (no transient at all).

What the computation shows (full run; the claims carry the numbers): BLMS
and EWRLS broadly match Table B.1's convergence columns, BLMF does not — its
θ2 takes ~130 iterations at ``L = 10`` (thesis 10) and ~160 at ``L = 50``
(thesis 32), under every criterion. The block steepest-descent methods are
slow on (B.1) because its regressors are badly scaled: on ``K2``
``E[y²_{k−1}] ≈ 1400`` against ≲ 3 for ``1, u, u²``, a Gram condition number
≈ 3 × 10³ whose weakest direction is mostly θ1 (the ``1`` and ``u²``
regressors are correlated); the quartic cost speeds BLMF up about 2× over BLMS at
the jumps, not the 8–18× of the text, and its correcting gain is ~1.3× that
of BLMS at ``L = 10``, not 25×. The one-step maps of the cores were checked
against an independent numpy implementation (tests).
"""

import functools
import itertools
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from teleop_drake.claim_table import ClaimSpec, Measured, evaluate_claims
from teleop_drake.estimation import BLMF, BLMS, EWRLS
from teleop_drake.estimation.metrics import convergence_iterations, first_run_below
from teleop_drake.montecarlo_pool import parallel_map
from teleop_drake.plotting import legend_outside, series, subplots
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main

__all__ = [
    "CRITERIA",
    "METHODS",
    "STEADY_STATE_KEY",
    "THESIS_TABLE_B1",
    "AppendixBConfig",
    "Track",
    "Trial",
    "aggregate",
    "change_events",
    "claim_table",
    "claims",
    "evaluate_trial",
    "figures",
    "generate_trial",
    "main",
    "make_estimator",
    "parameter_schedule",
    "regressor_conditioning",
    "reproduce",
    "run",
    "simulate_b1",
    "steady_state_std",
    "table_b1",
    "track",
    "trial_seeds",
]

METHODS = ("BLMF", "BLMS", "EWRLS")
N_PARAMS = 4

# Thesis Table B.1 (appendix B.1.3, p. 267): "Convergence – θ2 (number of
# iterations)" and "STD of error in θ2 estimate", means of 5 simulations.
# Keys: window length L; values: (BLMF, BLMS, EWRLS).
THESIS_TABLE_B1 = {
    "convergence": {10: (10, 180, 21), 50: (32, 226, 121), 100: (185, 251, 230)},
    "std": {
        10: (0.107, 0.105, 0.071),
        50: (0.069, 0.058, 0.039),
        100: (0.054, 0.039, 0.015),
    },
}

# Convergence criteria of θ̂2 after the jump at k = 100
# (teleop_drake.estimation.metrics.convergence_iterations).
CRITERIA = {
    "stay10": "stays within 10 % of the jump (|θ̂2 − θ2| ≤ 0.8) up to k = 600",
    "stay5": "stays within 5 % of the jump (|θ̂2 − θ2| ≤ 0.4) up to k = 600",
    "first10": "first enters the 10 % band (|θ̂2 − θ2| ≤ 0.8)",
    "rise90": "rise time: θ̂2 first reaches 90 % of its final value (9)",
}
PRIMARY = "stay10"


@dataclass
class AppendixBConfig:
    """Parameters of appendix B.1 (the system is dimensionless).

    Attributes
    ----------
    n_samples : int
        Samples ``N`` per trial (1000 in figs. B.1–B.6).
    change_start, change_end : int
        First and last ``k`` of ``K2`` (100 and 600).
    theta_k1, theta_k2 : tuple of float
        ``(θ1, θ2, θ3, θ4)`` on ``K1`` and on ``K2``.
    input_std, noise_std : float
        Standard deviations of ``u_k`` (1) and ``n_k`` (0.3).
    windows : tuple of int
        Window lengths ``L`` (10, 50, 100); EWRLS uses ``λ_f = L/(L + 1)``.
    table_trials : int
        Trials averaged in the recomputed Table B.1 (5, as the thesis).
    spread_trials : int
        Trials (the table's first) for the claims' means and spreads.
    master_seed : int
        Root of the :class:`numpy.random.SeedSequence` (2011).
    ewrls_covariance : float
        EWRLS ``P_0 = c I`` of the table and figures.
    covariance_sweep : tuple of float
        ``c`` values of the ``P_0`` sensitivity study.
    response_window : int
        Samples after a change over which the initial response is measured.
    error_threshold : float
        Prediction-error level of the "error drops below 1" statement.
    error_run : int
        Consecutive samples with ``|e| <`` threshold that count as "dropped".
    std_window : tuple of int
        ``(first, last)`` ``k`` of the primary STD window (all methods).
    late_std_window : tuple of int
        A later, shorter STD window, reported for comparison.
    """

    n_samples: int = 1000
    change_start: int = 100
    change_end: int = 600
    theta_k1: tuple = (2.0, 2.0, 2.0, -0.1)
    theta_k2: tuple = (5.0, 10.0, 20.0, -0.1)
    input_std: float = 1.0
    noise_std: float = 0.3
    windows: tuple = (10, 50, 100)
    table_trials: int = 5
    spread_trials: int = 40
    master_seed: int = 2011
    ewrls_covariance: float = 1e4
    covariance_sweep: tuple = (1e0, 1e2, 1e4, 1e6)
    response_window: int = 20
    error_threshold: float = 1.0
    error_run: int = 20
    std_window: tuple = (400, 600)
    late_std_window: tuple = (500, 600)


def change_events(cfg):
    """First samples after each change of ``θ``: the start, into ``K2``, back to ``K1``.

    Parameters
    ----------
    cfg : AppendixBConfig
        Uses ``change_start`` and ``change_end``.

    Returns
    -------
    dict
        ``{"start": 0, "jump": 100, "return": 601}`` for the thesis's system.
    """
    return {"start": 0, "jump": cfg.change_start, "return": cfg.change_end + 1}


def parameter_schedule(n_samples, change_start, change_end, theta_k1, theta_k2):
    """True parameters ``θ_k`` of (B.1), one row per sample.

    Parameters
    ----------
    n_samples : int
        ``N``.
    change_start, change_end : int
        ``K2 = {change_start ≤ k ≤ change_end}``; ``K1`` is the rest.
    theta_k1, theta_k2 : array_like, shape (4,)
        ``(θ1, θ2, θ3, θ4)`` on ``K1`` and ``K2``.

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        Row ``k`` is ``θ_k``.
    """
    theta = np.tile(np.asarray(theta_k1, dtype=float), (n_samples, 1))
    theta[change_start : change_end + 1] = np.asarray(theta_k2, dtype=float)
    return theta


def simulate_b1(theta, inputs, noise, initial_output=0.0):
    """Outputs and regressors of the system (B.1).

    Parameters
    ----------
    theta : array_like, shape (N, 4)
        True parameters, row ``k`` is ``θ_k``.
    inputs : array_like, shape (N,)
        ``inputs[k] = u_{k−1}`` (so ``inputs[0] = u_{−1}``).
    noise : array_like, shape (N,)
        Measurement noise ``n_k``.
    initial_output : float
        ``y_{−1}``.

    Returns
    -------
    phi : numpy.ndarray, shape (N, 4)
        Row ``k`` is ``φ_kᵀ = [1, u_{k−1}, u²_{k−1}, y_{k−1}]``.
    y : numpy.ndarray, shape (N,)
        ``y_k = φ_kᵀ θ_k + n_k``, eq. (B.1).
    """
    theta = np.asarray(theta, dtype=float)
    u = np.asarray(inputs, dtype=float)
    n = np.asarray(noise, dtype=float)
    phi = np.empty((u.size, N_PARAMS))
    phi[:, 0] = 1.0
    phi[:, 1] = u
    phi[:, 2] = u * u
    y = np.empty(u.size)
    previous = float(initial_output)
    for k in range(u.size):
        phi[k, 3] = previous
        previous = y[k] = float(phi[k] @ theta[k]) + n[k]
    return phi, y


@dataclass
class Trial:
    """One realisation of (B.1).

    Attributes
    ----------
    theta : numpy.ndarray, shape (N, 4)
        True parameters.
    inputs : numpy.ndarray, shape (N,)
        ``u_{k−1}``.
    noise : numpy.ndarray, shape (N,)
        ``n_k``.
    phi : numpy.ndarray, shape (N, 4)
        Regressors.
    y : numpy.ndarray, shape (N,)
        Outputs.
    """

    theta: np.ndarray
    inputs: np.ndarray
    noise: np.ndarray
    phi: np.ndarray
    y: np.ndarray


def trial_seeds(master_seed, n_trials):
    """Independent seeds of ``n_trials`` trials: ``SeedSequence(master_seed).spawn``.

    Parameters
    ----------
    master_seed : int
        Root entropy.
    n_trials : int
        Number of children; child ``i`` is the same for every ``n_trials > i``.

    Returns
    -------
    list of numpy.random.SeedSequence
    """
    return np.random.SeedSequence(master_seed).spawn(n_trials)


def generate_trial(seed, cfg):
    """Draw one trial: ``N`` inputs ``u_{−1} … u_{N−2}``, then ``N`` noise samples.

    Parameters
    ----------
    seed : numpy.random.SeedSequence or int
        Seed of the trial's :class:`numpy.random.Generator`.
    cfg : AppendixBConfig
        System parameters.

    Returns
    -------
    Trial
    """
    rng = np.random.default_rng(seed)
    n = cfg.n_samples
    inputs = rng.normal(0.0, cfg.input_std, n)
    noise = rng.normal(0.0, cfg.noise_std, n)
    theta = parameter_schedule(
        n, cfg.change_start, cfg.change_end, cfg.theta_k1, cfg.theta_k2
    )
    phi, y = simulate_b1(theta, inputs, noise)
    return Trial(theta, inputs, noise, phi, y)


def make_estimator(method, window, initial_covariance):
    """An estimator of appendix B, initialised to zero.

    Parameters
    ----------
    method : {"BLMF", "BLMS", "EWRLS"}
        Core to build.
    window : int
        Window length ``L``; EWRLS gets ``λ_f = L/(L + 1)``.
    initial_covariance : float
        EWRLS ``P_0 = c I`` (ignored by the block methods).

    Returns
    -------
    BLMF, BLMS or EWRLS
    """
    zero = np.zeros(N_PARAMS)
    if method == "BLMF":
        return BLMF(N_PARAMS, window, zero)
    if method == "BLMS":
        return BLMS(N_PARAMS, window, zero)
    if method == "EWRLS":
        return EWRLS(N_PARAMS, window / (window + 1.0), initial_covariance, zero)
    raise ValueError(f"method must be one of {METHODS}; got {method!r}")


@dataclass
class Track:
    """What one estimator did on one trial.

    Attributes
    ----------
    theta : numpy.ndarray, shape (N, 4)
        Row ``k``: estimate after sample ``k``.
    error : numpy.ndarray, shape (N,)
        A-priori prediction error ``e_k = y_k − φ_kᵀ θ̂_{k−1}`` (fig. B.2).
    gain : numpy.ndarray, shape (N,)
        Correcting gain ``λ_gk`` (fig. B.3); NaN for EWRLS.
    """

    theta: np.ndarray
    error: np.ndarray
    gain: np.ndarray


def track(estimator, phi, y):
    """Run ``estimator`` sample by sample, recording estimates, errors and gains.

    Parameters
    ----------
    estimator : BLMF, BLMS or EWRLS
        A fresh core.
    phi : numpy.ndarray, shape (N, 4)
        Regressors.
    y : numpy.ndarray, shape (N,)
        Outputs.

    Returns
    -------
    Track
        The block methods are stepped one sample at a time to read
        ``last_gain`` (``run`` returns no gains); EWRLS uses ``run``.
    """
    if not hasattr(estimator, "last_gain"):
        theta, error = estimator.run(phi, y, return_errors=True)
        return Track(theta, error, np.full(y.size, np.nan))
    theta = np.empty(phi.shape)
    error = np.empty(y.size)
    gain = np.empty(y.size)
    for k in range(y.size):
        theta[k] = estimator.step(phi[k], y[k])
        error[k] = estimator.last_error
        gain[k] = estimator.last_gain
    return Track(theta, error, gain)


def _censored(s, key, value, limit):
    """Store ``value`` (``limit`` if NaN: not met within the segment) and its flag."""
    s[key + "_censored"] = float(math.isnan(value))
    s[key] = float(limit) if math.isnan(value) else value


def evaluate_trial(trial, cfg, windows=None, covariances=()):
    """All appendix-B statistics of one trial, for every method and window length.

    Parameters
    ----------
    trial : Trial
        The data.
    cfg : AppendixBConfig
        Analysis settings.
    windows : sequence of int or None
        Window lengths (default ``cfg.windows``).
    covariances : sequence of float
        Extra EWRLS ``P_0 = c I`` scales (sensitivity study), evaluated as
        ``stats[L][f"EWRLS P0={c:g}"]``.

    Returns
    -------
    stats : dict
        ``stats[L][method][name]`` (float). Iteration counts not reached in
        their segment are censored at the segment length plus one, with
        ``name + "_censored"`` = 1.
    tracks : dict
        ``tracks[L][method]`` is the :class:`Track`.
    """
    windows = cfg.windows if windows is None else windows
    a, b, n = cfg.change_start, cfg.change_end, cfg.n_samples
    th1, th2 = np.asarray(cfg.theta_k1), np.asarray(cfg.theta_k2)
    events = change_events(cfg)
    before_after = {
        "start": (np.zeros(N_PARAMS), th1),
        "jump": (th1, th2),
        "return": (th2, th1),
    }
    segment_end = {"start": a - 1, "jump": b, "return": n - 1}
    stats, tracks = {}, {}
    for window in windows:
        stats[window], tracks[window] = {}, {}
        runs = [(m, m, cfg.ewrls_covariance) for m in METHODS]
        runs += [(f"EWRLS P0={c:g}", "EWRLS", c) for c in covariances]
        for label, method, cov in runs:
            tr = track(make_estimator(method, window, cov), trial.phi, trial.y)
            tracks[window][label] = tr
            err = tr.theta - trial.theta
            s = {}
            for c in CRITERIA:
                _censored(
                    s,
                    f"conv_{c}",
                    convergence_iterations(tr.theta[:, 1], th2[1], a, b, c, th1[1]),
                    b - a + 2,
                )
            _censored(
                s,
                "conv_return",
                convergence_iterations(
                    tr.theta[:, 1], th1[1], b + 1, n - 1, PRIMARY, th2[1]
                ),
                n - b,
            )
            converged_at = a + int(s[f"conv_{PRIMARY}"]) - 1  # first sample of the tail
            lo, hi = cfg.std_window
            s["converged_before_std_window"] = float(converged_at <= lo)
            s["std"] = (
                float(np.std(err[lo : hi + 1, 1], ddof=1))
                if s["converged_before_std_window"]
                else math.nan
            )
            s["bias"] = float(np.mean(err[lo : hi + 1, 1]))
            lo, hi = cfg.late_std_window
            s["std_late"] = float(np.std(err[lo : hi + 1, 1], ddof=1))
            tail = err[converged_at : b + 1, 1]
            s["std_from_convergence"] = (
                float(np.std(tail, ddof=1)) if tail.size > 2 else math.nan
            )
            for name, k0 in events.items():
                old, new = before_after[name]
                seg = slice(k0, k0 + cfg.response_window)
                relative = np.linalg.norm(err[seg], axis=1) / np.linalg.norm(new - old)
                s[f"response_{name}"] = float(np.mean(relative))
                s[f"peak_{name}"] = float(np.max(relative))
                s[f"gain_peak_{name}"] = float(np.max(tr.gain[seg]))
                e = tr.error[k0 : segment_end[name] + 1]
                _censored(
                    s,
                    f"error_below_{name}",
                    first_run_below(e, cfg.error_threshold, cfg.error_run),
                    e.size + 1,
                )
                above = np.flatnonzero(np.abs(e) >= cfg.error_threshold)
                s[f"error_last_above_{name}"] = (
                    float(above[-1] + 2) if above.size else 0.0
                )
            for i in range(3):
                _censored(
                    s,
                    f"rise_theta{i + 1}",
                    convergence_iterations(
                        tr.theta[:, i], th2[i], a, b, "rise90", th1[i]
                    ),
                    b - a + 2,
                )
                _censored(
                    s,
                    f"rise_start_theta{i + 1}",
                    convergence_iterations(
                        tr.theta[:, i], th1[i], 0, a - 1, "rise90", 0.0
                    ),
                    a + 1,
                )
            _censored(
                s,
                "stay_start_theta1",
                convergence_iterations(tr.theta[:, 0], th1[0], 0, a - 1, "stay10", 0.0),
                a + 1,
            )
            stats[window][label] = s
    return stats, tracks


def aggregate(per_trial):
    """Mean, sample SD, median, 5th/95th percentiles and values of each statistic.

    Parameters
    ----------
    per_trial : list of dict
        :func:`evaluate_trial` ``stats`` of each trial; only methods present
        in every trial are aggregated.

    Returns
    -------
    dict
        ``out[L][method][name]`` with ``"mean"``, ``"sd"``, ``"median"``,
        ``"p5"``, ``"p95"``, ``"n"`` (finite values), ``"values"``.
    """
    out = {}
    for window in per_trial[0]:
        out[window] = {}
        common = set.intersection(*(set(t[window]) for t in per_trial))
        for method in [m for m in per_trial[0][window] if m in common]:
            out[window][method] = {}
            for key in per_trial[0][window][method]:
                v = np.array([t[window][method][key] for t in per_trial])
                ok = v[np.isfinite(v)]
                nan = math.nan
                out[window][method][key] = {
                    "mean": float(ok.mean()) if ok.size else nan,
                    "sd": float(ok.std(ddof=1)) if ok.size > 1 else nan,
                    "median": float(np.median(ok)) if ok.size else nan,
                    "p5": float(np.percentile(ok, 5)) if ok.size else nan,
                    "p95": float(np.percentile(ok, 95)) if ok.size else nan,
                    "n": int(ok.size),
                    "values": v.tolist(),
                }
    return out


def table_b1(agg, windows):
    """Table B.1 from aggregated statistics: every criterion and every STD window.

    Parameters
    ----------
    agg : dict
        :func:`aggregate` output.
    windows : sequence of int
        Window lengths to include.

    Returns
    -------
    dict
        ``{"convergence": {criterion: {L: {method: mean}}}, "std": {L: {method:
        mean}}, "std_late": …, "std_from_convergence": …, "censored":
        {criterion: {L: {method: fraction}}}}``.
    """
    out = {
        "convergence": {c: {} for c in CRITERIA},
        "censored": {c: {} for c in CRITERIA},
    }
    keys = ("std", "std_late", "std_from_convergence")
    out.update({k: {} for k in keys})
    for window in windows:
        by = agg[window]
        for c in CRITERIA:
            out["convergence"][c][window] = {
                m: by[m][f"conv_{c}"]["mean"] for m in METHODS
            }
            out["censored"][c][window] = {
                m: by[m][f"conv_{c}_censored"]["mean"] for m in METHODS
            }
        for k in keys:
            out[k][window] = {m: by[m][k]["mean"] for m in METHODS}
    return out


def regressor_conditioning(trial, cfg):
    """Conditioning of the regressors of (B.1) on each parameter segment of a trial.

    Parameters
    ----------
    trial : Trial
        The data.
    cfg : AppendixBConfig
        Segment boundaries.

    Returns
    -------
    dict
        For ``"K1"`` (``k < change_start``) and ``"K2"``: ``condition`` (of
        ``ΦᵀΦ``), ``second_moments`` (diagonal of ``ΦᵀΦ / n``) and
        ``weakest_direction`` (unit eigenvector of the smallest eigenvalue).
    """
    out = {}
    for name, rows in (
        ("K1", slice(0, cfg.change_start)),
        ("K2", slice(cfg.change_start, cfg.change_end + 1)),
    ):
        phi = trial.phi[rows]
        gram = phi.T @ phi / phi.shape[0]
        w, v = np.linalg.eigh(gram)
        weakest = v[:, 0] * np.sign(v[np.argmax(np.abs(v[:, 0])), 0])
        out[name] = {
            "condition": float(w[-1] / w[0]),
            "second_moments": np.diag(gram).tolist(),
            "weakest_direction": weakest.tolist(),
        }
    return out


STEADY_STATE_KEY = 1_000_000  # spawn key of the steady-state run's seed (no trial's)


def steady_state_std(cfg, n_samples, discard=1000):
    """SD of θ̂2 − θ2 of each method and ``L`` on stationary data with the ``K2`` parameters.

    The "STD after convergence" free of transients: one long record of (B.1)
    with ``θ = theta_k2`` throughout, seeded by
    ``SeedSequence(master_seed, spawn_key=(STEADY_STATE_KEY,))``.

    Parameters
    ----------
    cfg : AppendixBConfig
        System and estimator settings.
    n_samples : int
        Record length.
    discard : int
        Initial samples left out (the start-up transient).

    Returns
    -------
    dict
        ``{L: {method: SD}}``.
    """
    steady = replace(cfg, n_samples=n_samples, change_start=0, change_end=n_samples)
    seed = np.random.SeedSequence(cfg.master_seed, spawn_key=(STEADY_STATE_KEY,))
    trial = generate_trial(seed, steady)
    out = {}
    for window in cfg.windows:
        out[window] = {}
        for method in METHODS:
            theta = make_estimator(method, window, cfg.ewrls_covariance).run(
                trial.phi, trial.y
            )
            out[window][method] = float(
                np.std(theta[discard:, 1] - trial.theta[discard:, 1], ddof=1)
            )
    return out


def _run_trial(job):
    """Trial ``i`` of :func:`run` (one task of the run's process pool).

    ``job`` is ``(i, seed, cfg)``; returns ``(stats, max |y_k|, figure data)``,
    the figure data ``(tracks, trial)`` for trial 0 only (None otherwise).
    """
    i, seed, cfg = job
    trial = generate_trial(seed, cfg)
    stats, tracks = evaluate_trial(trial, cfg, covariances=cfg.covariance_sweep)
    return stats, float(np.max(np.abs(trial.y))), (tracks, trial) if i == 0 else None


def run(cfg, quick=False, progress=print):
    """Simulate every trial and evaluate every method, window and criterion.

    The trials are independent: they run through
    :func:`teleop_drake.montecarlo_pool.parallel_map` (on the pool of
    ``teleop-drake reproduce --jobs N``, in this process otherwise).

    Parameters
    ----------
    cfg : AppendixBConfig
        Settings; ``quick`` overrides the trial counts.
    quick : bool
        2 table trials, 3 spread trials, ``P_0`` sweep {1, 10⁶}, a short
        steady-state record (tests).
    progress : callable
        Receives progress lines.

    Returns
    -------
    dict
        ``cfg`` (as used), ``table`` and ``spread`` (:func:`aggregate` over
        the first ``table_trials`` / ``spread_trials``), ``table_b1`` (5-trial
        table), ``table_b1_spread`` (same over the spread trials),
        ``steady_state_std`` (:func:`steady_state_std`, 20 000 samples; 3000
        if ``quick``), ``conditioning`` (:func:`regressor_conditioning` of
        trial 0), ``per_trial`` stats, ``max_abs_y`` (largest ``|y_k|`` of
        each trial),
        ``tracks`` and ``trial0`` (trial 0, figures).
    """
    if quick:
        cfg = replace(cfg, table_trials=2, spread_trials=3, covariance_sweep=(1e0, 1e6))
    n = max(cfg.table_trials, cfg.spread_trials)
    progress(f"{n} trials")
    outs = parallel_map(
        _run_trial,
        [(i, seed, cfg) for i, seed in enumerate(trial_seeds(cfg.master_seed, n))],
    )
    per_trial = [stats for stats, _, _ in outs]
    max_abs_y = [peak for _, peak, _ in outs]
    tracks, trial0 = outs[0][2]
    progress("steady-state STD (stationary K2 record)")
    steady = steady_state_std(cfg, 3000 if quick else 20000)
    table = aggregate(per_trial[: cfg.table_trials])
    spread = aggregate(per_trial[: cfg.spread_trials])
    return {
        "cfg": cfg,
        "table": table,
        "spread": spread,
        "table_b1": table_b1(table, cfg.windows),
        "table_b1_spread": table_b1(spread, cfg.windows),
        "steady_state_std": steady,
        "conditioning": regressor_conditioning(trial0, cfg),
        "per_trial": per_trial,
        "max_abs_y": max_abs_y,
        "tracks": tracks,
        "trial0": trial0,
    }


def _table_tolerance(stat, half_unit, table_trials):
    """2σ of (our mean − thesis 5-trial mean), plus half the printed unit."""
    return (
        2.0 * stat["sd"] * math.sqrt(1.0 / table_trials + 1.0 / stat["n"]) + half_unit
    )


def _single_run(values, thesis, half_unit):
    """Median, 90 %-range tolerance and a note for a statement read off one thesis run."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    median = float(np.median(v))
    p5, p95 = np.percentile(v, [5, 95])
    above = thesis >= median
    tol = float(p95 - median if above else median - p5) + half_unit
    beyond = np.mean(v >= thesis) if above else np.mean(v <= thesis)
    note = (
        f"Median over {v.size} single runs {median:.3g} (mean {v.mean():.3g}, "
        f"5–95 % range {p5:.3g}–{p95:.3g}); {100 * beyond:.0f} % of runs are at or "
        f"beyond the thesis's {thesis:g}. The thesis number comes from one run (one "
        "figure), so the tolerance is the distance from the median to the 5th or "
        f"95th percentile on the thesis's side, plus {half_unit:g} (printed "
        "precision): 'reproduced' means the printed run lies in the central 90 % of "
        "single runs, a weak test."
    )
    return median, tol, note


def _single_run_row(claim_id, source, thesis, unit, measure_for):
    """A claim read off one thesis run: ``measure_for(thesis)`` gets the row's number.

    The tolerance comes from the spread of single runs (:func:`_single_run`),
    so the row's own tolerance is ``None``; the thesis number is written once.
    """
    return ClaimSpec(
        claim_id,
        source,
        thesis=thesis,
        unit=unit,
        tolerance=None,
        relation="approx",
        measure=measure_for(thesis),
    )


def _ratios(result, window, key, numerator, denominator):
    """Per-trial ratios ``numerator[key] / denominator[key]`` over the spread trials."""
    n = result["cfg"].spread_trials
    trials = result["per_trial"][:n]
    return np.array(
        [t[window][numerator][key] / t[window][denominator][key] for t in trials]
    )


def _suffix(method):
    return "" if method == "BLMF" else f"_{method.lower()}"


def _convergence(window, j, method):
    def measure(result):
        cfg = result["cfg"]
        st = result["spread"][window][method]
        conv = st[f"conv_{PRIMARY}"]
        tab = result["table_b1"]
        others = ", ".join(
            f"{c} {result['table_b1_spread']['convergence'][c][window][method]:.1f}"
            for c in CRITERIA
            if c != PRIMARY
        )
        censored = st[f"conv_{PRIMARY}_censored"]["mean"]
        crit = CRITERIA[PRIMARY]
        return Measured(
            conv["mean"],
            f"{method}, L = {window}: iterations after the jump at k = 100 until θ̂2 "
            f"{crit} (primary criterion), mean over {conv['n']} trials (SD "
            f"{conv['sd']:.3g}; the thesis-protocol 5-trial mean is "
            f"{tab['convergence'][PRIMARY][window][method]:.1f}; "
            f"{100 * censored:.0f} % of trials never converge, counted as 502). "
            f"Other criteria ({conv['n']}-trial means): {others}. Tolerance: 2σ of "
            "the difference between our mean and the thesis's 5-trial mean, "
            "2·SD·√(1/5 + 1/n), plus 0.5 (integer print).",
            thesis=THESIS_TABLE_B1["convergence"][window][j],
            tolerance=_table_tolerance(conv, 0.5, cfg.table_trials),
        )

    return measure


def _std(window, j, method):
    def measure(result):
        cfg = result["cfg"]
        st = result["spread"][window][method]
        std = st["std"]
        tab = result["table_b1"]
        lam = window / (window + 1.0)
        theory = cfg.noise_std / cfg.input_std * math.sqrt((1 - lam) / (1 + lam))
        return Measured(
            std["mean"],
            f"{method}, L = {window}: sample SD of θ̂2 − θ2 over k = "
            f"{cfg.std_window[0]}…{cfg.std_window[1]} (a window common to all "
            "methods), mean over the "
            f"{std['n']} of {cfg.spread_trials} trials converged (primary criterion) "
            f"by k = {cfg.std_window[0]} (SD {std['sd']:.3g}; 5-trial "
            f"{tab['std'][window][method]:.3f}). Other windows: k = "
            f"{cfg.late_std_window[0]}…{cfg.late_std_window[1]} "
            f"{st['std_late']['mean']:.3f}; from the primary convergence to k = 600 "
            f"{st['std_from_convergence']['mean']:.3f} (this one includes the "
            "residual creep inside the band). Steady state (one stationary "
            "record with the K2 parameters, no transient): "
            f"{result['steady_state_std'][window][method]:.4f}; large-memory EWRLS "
            f"theory σ_n/σ_u·√((1 − λ)/(1 + λ)) = {theory:.4f} at λ = {lam:.4f}. "
            "The SD over a 201-sample window of an estimate with memory ~L is "
            "biased low (roughly by √(1 − (2L + 1)/201)). Tolerance: "
            "2·SD·√(1/5 + 1/n) plus 0.0005 (3-decimal print).",
            thesis=THESIS_TABLE_B1["std"][window][j],
            tolerance=_table_tolerance(std, 0.0005, cfg.table_trials),
        )

    return measure


def _convergence_grows_with_l(result):
    cfg, spread = result["cfg"], result["spread"]
    conv = {
        m: [spread[w][m][f"conv_{PRIMARY}"]["mean"] for w in cfg.windows]
        for m in METHODS
    }
    grows = sum(all(b > a for a, b in itertools.pairwise(v)) for v in conv.values())
    return Measured(
        grows,
        "Methods whose mean primary convergence iterations increase with L over "
        f"L = {list(cfg.windows)}: "
        + "; ".join(
            f"{m} " + " → ".join(f"{x:.0f}" for x in v) for m, v in conv.items()
        )
        + f" ({spread[cfg.windows[0]]['BLMF'][f'conv_{PRIMARY}']['n']}-trial means). "
        "The thesis: 'short window lengths result in higher convergence rates for all "
        "block-wise methods', and its Table B.1 grows with L for all three.",
    )


def _ewrls_least_noise(result):
    cfg, spread = result["cfg"], result["spread"]
    stds = {w: {m: spread[w][m]["std"]["mean"] for m in METHODS} for w in cfg.windows}
    least = sum(min(d, key=d.get) == "EWRLS" for d in stds.values())
    return Measured(
        least,
        "Window lengths at which EWRLS has the smallest mean θ2-error SD (window "
        f"k = {cfg.std_window[0]}…{cfg.std_window[1]}): "
        + "; ".join(
            f"L = {w}: " + ", ".join(f"{m} {x:.3f}" for m, x in d.items())
            for w, d in stds.items()
        )
        + ". The thesis: 'EWRLS has the minimum sensitivity to noise'.",
        thesis=len(cfg.windows),
    )


def _ewrls_forgetting_l10(result):
    return Measured(
        make_estimator("EWRLS", 10, result["cfg"].ewrls_covariance).forgetting_factor,
        "λ_f of the EWRLS built for L = 10 by λ_f/(1 − λ_f) = L, i.e. L/(L + 1); "
        "tolerance half the 4th printed decimal. (§B.1.3 instead says the equivalent "
        "window is 1/(1 − λ_f) = L + 1: the two readings differ by one sample.)",
    )


def _theta1_start(method, thesis):
    def measure(result):
        cfg = result["cfg"]
        l10 = cfg.windows[0]
        trials = result["per_trial"][: cfg.spread_trials]
        v = [t[l10][method]["stay_start_theta1"] for t in trials]
        first = result["spread"][l10][method]["rise_start_theta1"]
        med, tol, note = _single_run(v, thesis, 0.5)
        return Measured(
            med,
            f"{method}, L = {l10}: samples from k = 0 (θ̂ = 0) until θ̂1 stays within "
            "[1.8, 2.2] (10 % of θ1 = 2) up to k = 99 — the text: 'θ1 converges to 1.8 "
            "in about 10 time steps using BLMF, whereas with BLMS … about 50'. "
            + note
            + " First reaching 1.8 is no measure here: the first step fits the single "
            "sample in the window exactly and often overshoots (median "
            f"{first['median']:.1f}, mean {first['mean']:.1f}).",
            tolerance=tol,
        )

    return measure


def _rise_ratio(i, text, tail):
    def measure(result):
        spread = result["spread"]
        l10 = result["cfg"].windows[0]
        q = _ratios(result, l10, f"rise_theta{i}", "BLMS", "BLMF")
        f = spread[l10]["BLMF"][f"rise_theta{i}"]["mean"]
        s = spread[l10]["BLMS"][f"rise_theta{i}"]["mean"]
        med = float(np.median(q))
        p5, p95 = np.percentile(q, [5, 95])
        return Measured(
            med,
            f"BLMS/BLMF rise time (first reaching 90 % of the final value after "
            f"the jump at k = 100), L = {l10}, per-run ratio: median {med:.3g}, "
            f"5–95 % {p5:.3g}–{p95:.3g}, {100 * np.mean(q >= 8):.0f} % of runs ≥ 8; "
            f"mean rise times BLMF {f:.1f}, BLMS {s:.1f} (ratio of means "
            f"{s / f:.3g}). Thesis: {text}." + tail,
        )

    return measure


def _gain_ratio(event, thesis):
    def measure(result):
        cfg = result["cfg"]
        l10 = cfg.windows[0]
        q = _ratios(result, l10, f"gain_peak_{event}", "BLMF", "BLMS")
        med, tol, note = _single_run(q, thesis, 0.5)
        by_l = ", ".join(
            f"L = {w}: {np.median(_ratios(result, w, f'gain_peak_{event}', 'BLMF', 'BLMS')):.3g}"
            for w in cfg.windows
        )
        k0 = change_events(cfg)[event]
        return Measured(
            med,
            f"Ratio of the peak correcting gains λ_g, BLMF over BLMS, over the "
            f"{cfg.response_window} samples from k = {k0} ('at the beginning of the "
            "parameter change' / 'at the end of the change period'), L = "
            f"{l10}. " + note + f" Median ratio by window length: {by_l} (the ratio "
            "grows with L: the quartic cost weights the new large errors, the "
            "quadratic one dilutes them in the window).",
            tolerance=tol,
        )

    return measure


def _error_below_one(method, thesis):
    def measure(result):
        cfg, spread = result["cfg"], result["spread"]
        l10 = cfg.windows[0]
        cond = result["conditioning"]
        trials = result["per_trial"][: cfg.spread_trials]
        v = [t[l10][method]["error_below_jump"] for t in trials]
        med, tol, note = _single_run(v, thesis, 0.5)
        ret = spread[l10][method]["error_below_return"]
        cens = spread[l10][method]["error_below_jump_censored"]["mean"]
        return Measured(
            med,
            f"{method}, L = {l10}: samples after the jump at k = 100 until the a-priori "
            f"error |e_k| first stays below {cfg.error_threshold:g} for "
            f"{cfg.error_run} consecutive samples ({100 * cens:.0f} % of runs never do "
            "before k = 600, counted as 502). " + note + " After the return at "
            f"k = 601: median {ret['median']:.1f}. The slow part is θ1: on K2 the "
            f"regressor Gram matrix has condition number ≈ {cond['K2']['condition']:.0f} "
            f"(≈ {cond['K1']['condition']:.0f} on K1; y_(k−1) has second moment ≈ "
            f"{cond['K2']['second_moments'][3]:.0f} against ≲ 3 for 1, u, u²) and its "
            "weakest direction is mostly θ1, along which one steepest-descent step "
            "per sample creeps (figs. B.1, B.5, B.6).",
            tolerance=tol,
        )

    return measure


def _blmf_fastest_initial(result):
    cfg, spread = result["cfg"], result["spread"]
    resp = {}
    for w in cfg.windows:
        resp[w] = {
            m: np.mean(
                [spread[w][m][f"response_{e}"]["mean"] for e in change_events(cfg)]
            )
            for m in METHODS
        }
    ratio = {w: d["BLMF"] / min(d["BLMS"], d["EWRLS"]) for w, d in resp.items()}
    by_p0 = {}
    for c in cfg.covariance_sweep:
        label = f"EWRLS P0={c:g}"
        by_p0[c] = max(
            resp[w]["BLMF"]
            / min(
                resp[w]["BLMS"],
                np.mean(
                    [
                        spread[w][label][f"response_{e}"]["mean"]
                        for e in change_events(cfg)
                    ]
                ),
            )
            for w in cfg.windows
        )
    peaks = "; ".join(
        f"{e}: "
        + ", ".join(
            f"L={w} "
            + "/".join(f"{spread[w][m][f'peak_{e}']['mean']:.2f}" for m in METHODS)
            for w in cfg.windows
        )
        for e in ("start", "jump")
    )
    detail = "; ".join(
        f"L = {w}: " + ", ".join(f"{m} {x:.3f}" for m, x in d.items())
        for w, d in resp.items()
    )
    per_event = "; ".join(
        f"{e}: "
        + ", ".join(
            f"L={w} "
            + "/".join(f"{spread[w][m][f'response_{e}']['mean']:.2f}" for m in METHODS)
            for w in cfg.windows
        )
        for e in change_events(cfg)
    )
    return Measured(
        max(ratio.values()),
        "Initial-response statistic: mean over the first "
        f"{cfg.response_window} samples after each change (k = 0, 100, 601) of "
        "‖θ̂_k − θ_k‖/‖Δθ‖ (the fraction of the change not yet tracked), averaged "
        f"over the three changes and {cfg.spread_trials} trials: {detail}. Value: the "
        "largest over "
        "L of BLMF over the better of BLMS and EWRLS (the thesis: BLMF 'shows faster "
        "initial convergence rate in all cases'); ratios "
        + ", ".join(f"L = {w}: {x:.3f}" for w, x in ratio.items())
        + f". Per change (BLMF/BLMS/EWRLS) — {per_event}. EWRLS's start depends on "
        "P_0; the value with each P_0 = c I of the sweep: "
        + ", ".join(f"c = {c:g}: {x:.3f}" for c, x in by_p0.items())
        + ". 'Less fluctuations at k = 0 and k = 100' (fig. B.4): mean peak of the "
        f"same normalised error over the {cfg.response_window} samples (BLMF/BLMS/"
        f"EWRLS) — {peaks}. Tolerance 0: the verdict is the sign of our "
        "Monte-Carlo mean difference.",
    )


def _blmf_beats_blms_at_jumps(result):
    cfg, spread = result["cfg"], result["spread"]
    jump_ratio = {
        w: np.mean(
            [
                spread[w]["BLMF"][f"response_{e}"]["mean"]
                / spread[w]["BLMS"][f"response_{e}"]["mean"]
                for e in ("jump", "return")
            ]
        )
        for w in cfg.windows
    }
    return Measured(
        max(jump_ratio.values()),
        "BLMF over BLMS initial-response statistic (as appB.blmf_fastest_initial) at "
        "the two abrupt changes k = 100 and 601, mean of the two ratios, largest over "
        "L: "
        + ", ".join(f"L = {w}: {x:.3f}" for w, x in jump_ratio.items())
        + ". The thesis: BLMF 'shows superior performance compared to BLMS … when an "
        "abrupt change occurs'.",
    )


_ALMOST_EQUAL = (
    " Tolerance 0.5: 'almost equal' read as within ±50 %, the thesis "
    "contrasting it with 8–18× for θ2, θ3."
)
_AT_LEAST = (
    " Relation: the median run's ratio is at least the lower end of the printed range."
)


def claim_table(windows):
    """The appendix-B claims, one :class:`~teleop_drake.claim_table.ClaimSpec` each.

    Parameters
    ----------
    windows : sequence of int
        Window lengths ``L`` of Table B.1 (one convergence and one STD row
        per ``L`` and method).

    Returns
    -------
    tuple of ClaimSpec
        Thesis or tolerance ``None``: the measure supplies it (Table B.1's
        entry with its Monte-Carlo tolerance, or a single-run statement's
        percentile band).
    """
    b1, b11 = "Table B.1", "§B.1.1, fig. B.1"
    return (
        *(
            ClaimSpec(
                f"appB.convergence_L{w}{_suffix(m)}",
                b1,
                thesis=None,
                unit="iterations",
                tolerance=None,
                relation="approx",
                measure=_convergence(w, j, m),
            )
            for w in windows
            for j, m in enumerate(METHODS)
        ),
        *(
            ClaimSpec(
                f"appB.std_L{w}{_suffix(m)}",
                b1,
                thesis=None,
                unit="",
                tolerance=None,
                relation="approx",
                measure=_std(w, j, m),
            )
            for w in windows
            for j, m in enumerate(METHODS)
        ),
        ClaimSpec(
            "appB.convergence_grows_with_L",
            "§B.1.3 item 1, Table B.1",
            thesis=3,
            unit="methods",
            tolerance=0,
            relation="approx",
            measure=_convergence_grows_with_l,
        ),
        ClaimSpec(
            "appB.ewrls_least_noise",
            "§B.1.3 item 2, Table B.1",
            thesis=None,
            unit="window lengths",
            tolerance=0,
            relation="approx",
            measure=_ewrls_least_noise,
        ),
        ClaimSpec(
            "appB.ewrls_forgetting_L10",
            "§B.1.2",
            thesis=0.9091,
            unit="",
            tolerance=5e-5,
            relation="approx",
            measure=_ewrls_forgetting_l10,
        ),
        _single_run_row(
            "appB.theta1_start_blmf",
            b11,
            10,
            "iterations",
            functools.partial(_theta1_start, "BLMF"),
        ),
        _single_run_row(
            "appB.theta1_start_blms",
            b11,
            50,
            "iterations",
            functools.partial(_theta1_start, "BLMS"),
        ),
        ClaimSpec(
            "appB.rise_ratio_theta1",
            b11,
            thesis=1.0,
            unit="",
            tolerance=0.5,
            relation="approx",
            measure=_rise_ratio(1, "'almost equal'", _ALMOST_EQUAL),
        ),
        ClaimSpec(
            "appB.rise_ratio_theta2",
            b11,
            thesis=8.0,
            unit="",
            tolerance=0.0,
            relation="ge",
            measure=_rise_ratio(2, "'8 to 18 times'", _AT_LEAST),
        ),
        ClaimSpec(
            "appB.rise_ratio_theta3",
            b11,
            thesis=8.0,
            unit="",
            tolerance=0.0,
            relation="ge",
            measure=_rise_ratio(3, "'8 to 18 times'", _AT_LEAST),
        ),
        _single_run_row(
            "appB.gain_ratio_at_jump",
            "§B.1.1, fig. B.3",
            25.0,
            "",
            functools.partial(_gain_ratio, "jump"),
        ),
        _single_run_row(
            "appB.gain_ratio_at_return",
            "§B.1.1, fig. B.3",
            17.0,
            "",
            functools.partial(_gain_ratio, "return"),
        ),
        _single_run_row(
            "appB.error_below_one",
            "§B.1.1, fig. B.2",
            50,
            "iterations",
            functools.partial(_error_below_one, "BLMF"),
        ),
        _single_run_row(
            "appB.error_below_one_blms",
            "§B.1.1, fig. B.2",
            200,
            "iterations",
            functools.partial(_error_below_one, "BLMS"),
        ),
        ClaimSpec(
            "appB.blmf_fastest_initial",
            "§B.1.2, fig. B.4; §B.1.3, figs. B.5–B.6",
            thesis=1.0,
            unit="",
            tolerance=0.0,
            relation="lt",
            measure=_blmf_fastest_initial,
        ),
        ClaimSpec(
            "appB.blmf_beats_blms_at_jumps",
            b11,
            thesis=1.0,
            unit="",
            tolerance=0.0,
            relation="lt",
            measure=_blmf_beats_blms_at_jumps,
        ),
    )


def claims(result):
    """The appendix-B claims (Table B.1, §B.1.1–§B.1.3): :func:`claim_table` evaluated.

    Parameters
    ----------
    result : dict
        :func:`run` output.

    Returns
    -------
    list of Claim
    """
    return evaluate_claims(claim_table(result["cfg"].windows), result)


_STYLE = {m: {**series(i), "lw": 1.0} for i, m in enumerate(("BLMF", "BLMS", "EWRLS"))}


def _parameter_figure(result, window, methods, writer, name, caption):
    """θ1…θ4 estimates of trial 0 with the actual parameters (figs. B.1, B.4–B.6)."""
    trial, tracks = result["trial0"], result["tracks"][window]
    k = np.arange(trial.y.size)
    fig, axs = subplots(4, 1, columns=1, aspect=1.35, sharex=True)
    for i, ax in enumerate(axs):
        ax.plot(k, trial.theta[:, i], "k--", lw=1.2, label="Actual")
        for m in methods:
            ax.plot(k, tracks[m].theta[:, i], label=m, **_STYLE[m])
        ax.set_ylabel(f"θ{i + 1}")
        ax.grid(True)
    axs[3].set_ylim(-1, 3)
    axs[-1].set_xlabel("Number of iterations k")
    legend_outside(
        fig, handles=axs[0].get_lines(), where="below", ncols=len(methods) + 1
    )
    axs[0].set_title(
        f"L = {window}"
        + (f", EWRLS λ_f = {window / (window + 1):.4f}" if "EWRLS" in methods else "")
    )
    writer.save(fig, name, caption)


def figures(result, writer):
    """Figs. B.1–B.6 (trial 0), the ``P_0`` sensitivity and the Table B.1 spread.

    Parameters
    ----------
    result : dict
        :func:`run` output.
    writer : FigureWriter
        Collects the PNGs and captions.
    """
    import matplotlib.pyplot as plt

    cfg = result["cfg"]
    l10 = cfg.windows[0]
    tracks = result["tracks"]
    k = np.arange(cfg.n_samples)
    seed_text = f"trial 0 of master seed {cfg.master_seed}"
    _parameter_figure(
        result,
        l10,
        ("BLMF", "BLMS"),
        writer,
        "figB_01_blmf_blms.png",
        f"Fig. B.1: BLMF vs BLMS with optimal gains, L = {l10}, actual θ "
        f"dashed ({seed_text}).",
    )
    fig, axs = subplots(2, 2, aspect=0.6, sharex=True)
    for row, m in enumerate(("BLMS", "BLMF")):
        e = np.abs(tracks[l10][m].error)
        for col, zoom in enumerate((False, True)):
            ax = axs[row, col]
            ax.plot(k, e, **_STYLE[m])
            ax.axhline(cfg.error_threshold, color="k", ls=":", lw=0.8)
            if zoom:
                ax.set_ylim(0, 10)
            ax.set_title(f"{m}{' (zoomed)' if zoom else ''}")
            ax.set_ylabel("|e_k|")
            ax.grid(True)
    for ax in axs[-1]:
        ax.set_xlabel("Number of iterations k")
    writer.save(
        fig,
        "figB_02_prediction_error.png",
        f"Fig. B.2: absolute a-priori prediction error |y_k − φ_kᵀθ̂_(k−1)|, BLMS "
        f"and BLMF, L = {l10}; right: zoomed, dotted line |e| = 1 ({seed_text}).",
    )
    fig, axs = subplots(2, 1, columns=1, aspect=0.9, sharex=True)
    for ax, m in zip(axs, ("BLMS", "BLMF"), strict=True):
        ax.plot(k, tracks[l10][m].gain, **_STYLE[m])
        ax.set_ylabel(f"λ_g ({m})")
        ax.grid(True)
    axs[-1].set_xlabel("Number of iterations k")
    writer.save(
        fig,
        "figB_03_correcting_gain.png",
        f"Fig. B.3: optimal correcting gain λ_gk (7.8) of BLMS and (7.12) of BLMF "
        f"per step, L = {l10} ({seed_text}).",
    )
    _parameter_figure(
        result,
        l10,
        ("BLMF", "EWRLS"),
        writer,
        "figB_04_blmf_ewrls.png",
        f"Fig. B.4: BLMF vs EWRLS (λ_f = L/(L + 1), P_0 = "
        f"{cfg.ewrls_covariance:g} I), L = {l10} ({seed_text}).",
    )
    for fig_no, window in (("05", 50), ("06", 100)):
        if window in cfg.windows:
            _parameter_figure(
                result,
                window,
                METHODS,
                writer,
                f"figB_{fig_no}_window_{window}.png",
                f"Fig. B.{int(fig_no)}: BLMF, BLMS and EWRLS, L = {window} "
                f"({seed_text}).",
            )
    sweep = [m for m in tracks[l10] if m.startswith("EWRLS P0=")]
    fig, axs = subplots(2, len(cfg.windows), aspect=0.55, squeeze=False)
    for col, window in enumerate(cfg.windows):
        for row, (i, span) in enumerate(((0, slice(0, 60)), (1, slice(90, 400)))):
            ax = axs[row, col]
            ax.plot(
                k[span], result["trial0"].theta[span, i], "k--", lw=1.2, label="Actual"
            )
            for j, m in enumerate(sweep):
                ax.plot(
                    k[span],
                    tracks[window][m].theta[span, i],
                    lw=0.9,
                    color=plt.cm.viridis(j / max(len(sweep) - 1, 1)),
                    label=m.replace("EWRLS P0=", "P_0 = ") + " I",
                )
            ax.set_ylabel(f"θ{i + 1}")
            ax.set_title(f"EWRLS, L = {window}")
            ax.set_xlabel("Number of iterations k")
            ax.grid(True)
    legend_outside(fig, handles=axs[0, 0].get_lines(), where="right")
    writer.save(
        fig,
        "figB_ewrls_p0_sensitivity.png",
        "EWRLS initial covariance P_0 = c I (not given in the thesis): θ̂1 from "
        "the start and θ̂2 after the jump at k = 100, for each c "
        f"({seed_text}).",
    )
    fig, axs = subplots(1, len(cfg.windows), aspect=0.4, squeeze=False)
    for ax, window in zip(axs[0], cfg.windows, strict=True):
        data = [
            result["spread"][window][m][f"conv_{PRIMARY}"]["values"] for m in METHODS
        ]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(METHODS) + 1), METHODS)
        ax.plot(
            range(1, 4),
            THESIS_TABLE_B1["convergence"][window],
            "r*",
            ms=12,
            label="thesis Table B.1",
        )
        ax.plot(range(1, 4), [np.mean(d) for d in data], "kD", ms=5, label="mean")
        ax.set_title(f"L = {window}")
        ax.set_ylabel("θ2 convergence (iterations)")
        ax.grid(True)
    legend_outside(fig, handles=axs[0, 0].get_lines()[-2:], where="below", ncols=2)
    writer.save(
        fig,
        "figB_table1_convergence_spread.png",
        f"Table B.1, convergence columns: θ2 iterations after k = 100 until it "
        f"{CRITERIA[PRIMARY]}, over {cfg.spread_trials} trials (boxes), their "
        "mean (diamonds) and the thesis's 5-trial means (stars).",
    )


def _sensitivity(result):
    """EWRLS statistics for each ``P_0`` of the sweep (means over the spread trials)."""
    cfg, table = result["cfg"], result["spread"]
    keys = [f"conv_{c}" for c in CRITERIA] + ["std", "response_start", "response_jump"]
    out = {}
    for window in cfg.windows:
        out[window] = {}
        for label, d in table[window].items():
            if label.startswith("EWRLS P0="):
                out[window][label.split("=", 1)[1]] = {k: d[k]["mean"] for k in keys}
    return out


def _summary(agg):
    """Aggregated statistics without the per-trial value lists (for results.json)."""
    return {
        w: {
            m: {k: {q: v for q, v in d.items() if q != "values"} for k, d in by.items()}
            for m, by in per.items()
        }
        for w, per in agg.items()
    }


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: simulate, check the claims, draw figs. B.1–B.6.

    Parameters
    ----------
    out_dir : path-like
        Folder for the figures.
    quick : bool
        Fewer trials (see :func:`run`).
    progress : callable
        Receives progress lines.

    Returns
    -------
    ExperimentOutput
    """
    result = run(AppendixBConfig(), quick=quick, progress=progress)
    cfg = result["cfg"]
    progress("figures B.1–B.6")
    writer = FigureWriter(Path(out_dir))
    figures(result, writer)
    results = {
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        "primary_criterion": {PRIMARY: CRITERIA[PRIMARY]},
        "criteria": CRITERIA,
        "thesis_table_b1": THESIS_TABLE_B1,
        "table_b1": result["table_b1"],
        "table_b1_spread_trials": result["table_b1_spread"],
        "statistics_spread_trials": _summary(result["spread"]),
        "primary_convergence_per_trial": {
            w: {m: result["spread"][w][m][f"conv_{PRIMARY}"]["values"] for m in METHODS}
            for w in cfg.windows
        },
        "ewrls_initial_covariance": _sensitivity(result),
        "steady_state_std": result["steady_state_std"],
        "regressor_conditioning_trial0": result["conditioning"],
        "ewrls_steady_state_std_theory": {
            w: cfg.noise_std / cfg.input_std * math.sqrt(1.0 / (2 * w + 1))
            for w in cfg.windows
        },
        "max_abs_output_per_trial": result["max_abs_y"],
    }
    return ExperimentOutput(
        claims=claims(result), figures=writer.figures, results=results
    )


def main(argv=None):
    """Run appendix B alone: ``python experiments/ch7_appendix_b.py --out out/appB``.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (default ``sys.argv[1:]``).
    """
    experiment_main(reproduce, __doc__.splitlines()[0], "out/appB", argv)


if __name__ == "__main__":
    main()
