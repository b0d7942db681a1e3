"""Chapter 7, §7.4: linear Kelvin–Voigt identification on intermittent contact.

Recomputes Tables 7.1–7.4 (BLS, BLMF, SPRLS and EWRLS on soft, soft
time-varying and medium contact, §7.4.4–7.4.6) with figures in the style of
figs. 7.2–7.12. Every estimator runs offline on one simulated data set per
environment and noise seed (:mod:`ch7_contact_data`, which also holds the
settings :class:`~ch7_contact_data.Ch7Config`).

Materials and settings (ours; the thesis gives none of them)
------------------------------------------------------------
* **Soft contact**: KV 300 N/m, 5 N·s/m (library default): 1.5 N at the
  5 mm pulse level, as fig. 7.2 (0–2 N) and fig. 7.3 (K ≈ 200–300 N/m).
* **Soft contact with time-varying impedance (bubble wrap)**: the
  library's deflating KV wall with ``K0 = 800``, ``K∞ = 150`` N/m,
  ``τ_d = 5`` s, ``B = 10`` N·s/m instead of the library's 1000 → 100 N/m,
  3 s: fig. 7.6's identified stiffness falls from ≈ 800 to ≈ 200 N/m over
  the ≈ 10 s contact (ours: 800 → 243 N/m over 9.7 s).
* **Medium contact (hard foam)**: KV 10⁴ N/m, 20 N·s/m pushed by the
  probe's PD (integral gain 0): the thesis's arm "cannot faithfully track
  the desired position" (§7.4.5); with the PID's integrator any stiffness
  would be pushed to the commanded depth. The probe then penetrates
  ≈ 0.8 mm with ≈ 8 N (fig. 7.8: up to ≈ 10 N) and the 10 Hz excitation
  leaves ≈ 0.2 mm of motion, two encoder quanta: "velocity ≈ 0".
* **Trajectory** (7.25): the library's smoothed square pulses (−15 mm
  ↔ +5 mm, 20 s period, 1 s edges) plus ``1 mm sin(20πt)``; one pulse
  (15 s) per trial, five noise seeds (Table 7.1: "average of 5 trials").
  Control at 1 kHz, data decimated by 10 (§7.4.4), so the estimators run at
  100 Hz: W = 300 is **3 s** of data and ``1/(1 − 0.9967) ≈ 300`` samples
  is too. Velocity (7.18) is the filtered backward difference of the
  decimated penetration (T = 10 ms, cutoff 2π·50 rad/s). Estimation only
  in contact (measured force > 0 and penetration > 0), estimates reset to
  zero outside (§7.4.5).
* **EWRLS/SPRLS covariance**: ``P0 = 3000 I`` (N²/m² and N²s²/m²), not
  given by the thesis. It sets how fast a recursive method leaves the zero
  initial estimate: with 3000 the soft-contact EWRLS stiffness converges in
  ≈ 1 s, the time scale of figs. 7.3 and 7.7 ("converge in over 1
  second"); ``results["kv_covariance_sensitivity"]`` shows the convergence
  times for ``P0`` = 10² … 10⁶ (with 10⁶, RLS from zero is practically
  growing-window LS and as fast as BLS).

Convergence and statistics (definitions the thesis leaves open)
---------------------------------------------------------------
* Convergence time: from the onset of the trial's longest contact
  episode until the stiffness estimate first comes within 10 % of the true
  stiffness (for the bubble wrap, the true stiffness at that instant);
  censored (never) runs count as the episode's length.
* Table 7.3: STD of θ1 = K̂ from the first sample at 90 % of its final value
  (median of its last 1 s before the falling edge) to the falling edge.
* RMSE% (:func:`~teleop_drake.estimation.contact.rmse_percent`): from the
  beginning of the identification (Table 7.2's wording; also given
  excluding the first 0.2 s of every contact episode).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, ch. 7, §7.4 (Tables
7.1–7.4, figs. 7.2–7.12).
"""

import math
import time
from dataclasses import asdict, replace

import numpy as np
from teleop_drake.experiments import ch7_contact_data as shared

from teleop_drake import plotting
from teleop_drake.claim_table import ClaimSpec, Measured, evaluate_claims
from teleop_drake.diagrams.contact_probe import ContactEnvironmentConfig
from teleop_drake.estimation.contact import filtered_difference, rmse_percent
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    make_contact_estimator,
)
from teleop_drake.estimation.flops import iteration_flops
from teleop_drake.estimation.metrics import (
    contact_episodes,
    convergence_time,
    detrended_std,
    std_after_rise,
)
from teleop_drake.reproduce import ExperimentOutput, experiment_main
from teleop_drake.systems.environments import KelvinVoigtConfig
from teleop_drake.systems.probe import (
    ProbeControllerConfig,
    ProbeTrajectoryConfig,
)

__all__ = [
    "CLAIMS",
    "KV_ENVIRONMENTS",
    "KV_METHODS",
    "claims",
    "figures",
    "kv_estimator_specs",
    "kv_trial",
    "main",
    "reproduce",
    "run",
    "tables",
]

KV_ENVIRONMENTS = ("soft", "soft_tvi", "medium")
"""The §7.4 environments: sponge-like KV, bubble wrap, hard foam."""

KV_METHODS = ("BLS", "BLMF", "SPRLS", "EWRLS")
"""The four §7.4 methods in Table 7.1's order."""

KV_PARAMS = 2
"""Parameters of the Kelvin–Voigt model (7.16): stiffness K and damping B."""

_TABLE_7_2_LABELS = ("BLS W=50", "BLMF W=50", "EWRLS λ=0.98")


# --------------------------------------------------------------------------- data sets


def _kv_environment(name):
    """(environment, controller) of a §7.4 environment (module docstring)."""
    if name == "soft":
        return ContactEnvironmentConfig(kind="kelvin_voigt"), ProbeControllerConfig()
    if name == "soft_tvi":
        env = replace(
            ContactEnvironmentConfig.bubble_wrap(),
            kelvin_voigt=KelvinVoigtConfig(
                stiffness=800.0, damping=10.0, wall_position=0.0
            ),
            final_stiffness=150.0,
            decay_time_constant=5.0,
        )
        return env, ProbeControllerConfig()
    if name == "medium":
        env = ContactEnvironmentConfig(
            kind="kelvin_voigt",
            kelvin_voigt=KelvinVoigtConfig(
                stiffness=1.0e4, damping=20.0, wall_position=0.0
            ),
        )
        return env, replace(ProbeControllerConfig(), integral_gain=0.0)
    raise ValueError(f"name must be one of {KV_ENVIRONMENTS}; got {name!r}")


def kv_estimator_specs(cfg, initial_covariance=None):
    """The §7.4 estimators: Tables 7.1–7.3's methods and window/forgetting variants.

    Parameters
    ----------
    cfg : Ch7Config
        Windows, forgetting factors, SPRLS gains.
    initial_covariance : float or None
        ``p0`` of EWRLS and SPRLS (default ``cfg.kv_initial_covariance``).

    Returns
    -------
    dict
        Label → :class:`ContactEstimatorConfig` (KV, zero initial estimate,
        reset outside contact): ``BLS``, ``BLMF``, ``SPRLS``, ``EWRLS``
        (W = 300, λ = 0.9967) and ``BLS W=50``, ``BLMF W=50``,
        ``EWRLS λ=0.98``.
    """
    p0 = cfg.kv_initial_covariance if initial_covariance is None else initial_covariance
    base = ContactEstimatorConfig(
        model="kelvin_voigt",
        initial_stiffness=0.0,
        initial_damping=0.0,
        forgetting_rate=0.0,
        initial_covariance=p0,
        outside_contact="reset",
        window=cfg.kv_window,
    )
    specs = {
        "BLS": replace(base, name="bls", core="bls"),
        "BLMF": replace(base, name="blmf", core="blmf"),
        "SPRLS": replace(
            base,
            name="sprls",
            core="sprls",
            forgetting_initial=1.0,
            beta=cfg.sprls_beta,
            gamma=cfg.sprls_gamma,
        ),
        "EWRLS": replace(
            base, name="ewrls", core="ewrls", forgetting_initial=cfg.kv_forgetting
        ),
        "BLS W=50": replace(base, name="bls50", core="bls", window=cfg.kv_small_window),
        "BLMF W=50": replace(
            base, name="blmf50", core="blmf", window=cfg.kv_small_window
        ),
        "EWRLS λ=0.98": replace(
            base,
            name="ewrls98",
            core="ewrls",
            forgetting_initial=cfg.kv_small_forgetting,
        ),
    }
    return specs


def _true_stiffness(run, environment):
    """True KV stiffness at every 1 kHz sample (the deflating wall's K(τ))."""
    k0 = environment.kelvin_voigt.stiffness
    if environment.kind != "deflating_kelvin_voigt":
        return np.full(run.t.size, k0)
    T = run.t[1] - run.t[0]
    tau = T * np.r_[0.0, np.cumsum(run.penetration > 0)[:-1]]
    k_inf = environment.final_stiffness
    return k_inf + (k0 - k_inf) * np.exp(-tau / environment.decay_time_constant)


def kv_trial(cfg, environment_name, seed, keep_trace=False):
    """One §7.4 trial: simulate the pulse once, run every KV estimator offline.

    Parameters
    ----------
    cfg : Ch7Config
        Settings.
    environment_name : str
        One of :data:`KV_ENVIRONMENTS`.
    seed : int
        Sensor-noise seed.
    keep_trace : bool
        Keep the 100 Hz signals and estimates (for the figures).

    Returns
    -------
    dict
        ``rmse`` and ``rmse_excluding_onset`` (label → %), ``convergence``
        (label → s, NaN if never), ``std_theta1`` (label → N/m, Table 7.3's
        definition, :func:`~teleop_drake.estimation.metrics.std_after_rise`),
        ``steady_std_theta1`` (label → N/m, about a fitted line over the last
        ``kv_steady_window`` s of steady contact: the noise alone), ``final``
        (label → [K, B] at the end of the longest episode's steady part),
        ``episode`` (onset and end times, s),
        ``n_episodes``, ``sensitivity`` (``p0`` → EWRLS/SPRLS convergence, seed
        0 only) and ``trace`` (if kept).
    """
    env, controller = _kv_environment(environment_name)
    trajectory = ProbeTrajectoryConfig.square_pulses()
    run = shared.simulate_probe(cfg, env, trajectory, cfg.kv_duration, seed, controller)
    d = slice(0, None, cfg.kv_decimation)
    time_step = cfg.time_step * cfg.kv_decimation
    t, X, F = run.t[d], run.measured_penetration[d], run.measured_force[d]
    V = filtered_difference(X, time_step, cfg.velocity_cutoff)
    k_true = _true_stiffness(run, env)[d]
    gate = (X > 0) & (F > 0)
    episodes = contact_episodes(gate)
    a, b = max(episodes, key=lambda e: e[1] - e[0])
    fall = trajectory.delay + trajectory.pulse_duty * trajectory.pulse_period
    b_steady = min(b, int(np.searchsorted(t, fall)))
    out = {
        "rmse": {},
        "rmse_excluding_onset": {},
        "convergence": {},
        "std_theta1": {},
        "steady_std_theta1": {},
        "final": {},
        "episode": [float(t[a]), float(t[b - 1])],
        "n_episodes": len(episodes),
        "true_stiffness_at_onset": float(k_true[a]),
        "true_damping": float(env.kelvin_voigt.damping),
    }
    traces = {}
    for label, spec in kv_estimator_specs(cfg).items():
        r = make_contact_estimator(spec, time_step).run(X, V, F)
        if not np.array_equal(r.in_contact, gate):
            raise AssertionError("the KV contact gate is (x > 0) & (F > 0)")
        predicted = F - r.prediction_error
        out["rmse"][label] = rmse_percent(
            F, predicted, time_step, gate, exclude_sec=0.0
        )
        out["rmse_excluding_onset"][label] = rmse_percent(
            F, predicted, time_step, gate, exclude_sec=cfg.rmse_exclude
        )
        out["convergence"][label] = convergence_time(
            r.params[a:b, 0], k_true[a:b], time_step, cfg.kv_convergence_band
        )
        out["std_theta1"][label] = std_after_rise(r.params[a:b_steady, 0], time_step)
        n_steady = round(cfg.kv_steady_window / time_step)
        out["steady_std_theta1"][label] = detrended_std(
            t[max(a, b_steady - n_steady) : b_steady],
            r.params[max(a, b_steady - n_steady) : b_steady, 0],
        )
        out["final"][label] = r.params[b_steady - 1].tolist()
        traces[label] = (r.params, r.prediction_error)
    if seed == cfg.kv_seeds[0]:
        out["sensitivity"] = {}
        for p0 in cfg.kv_covariance_sweep:
            row = {}
            for label, spec in kv_estimator_specs(cfg, p0).items():
                if label not in ("SPRLS", "EWRLS"):
                    continue
                r = make_contact_estimator(spec, time_step).run(X, V, F)
                row[label] = convergence_time(
                    r.params[a:b, 0], k_true[a:b], time_step, cfg.kv_convergence_band
                )
                row[label + " rmse"] = rmse_percent(
                    F, F - r.prediction_error, time_step, gate, exclude_sec=0.0
                )
            out["sensitivity"][float(p0)] = row
    if keep_trace:
        out["trace"] = {
            "t": t,
            "x": X,
            "v": V,
            "F": F,
            "true_x": run.penetration[d],
            "true_v": run.velocity[d],
            "true_F": run.force[d],
            "true_K": k_true,
            "onset": int(a),
            "end": int(b),
            "params": {k: p for k, (p, _) in traces.items()},
            "error": {k: e for k, (_, e) in traces.items()},
        }
    return out


# --------------------------------------------------------------------------- run


def run(cfg, progress=print):
    """Simulate every §7.4 data set once and run every KV estimator on it.

    Parameters
    ----------
    cfg : Ch7Config
        Settings (:func:`~ch7_contact_data.quick_config` for tests).
    progress : callable
        Receives progress lines.

    Returns
    -------
    dict
        ``kv`` (environment → list of :func:`kv_trial` per seed), ``cfg``, ``task_seconds``
        (wall time of each data set, in its worker) and ``seconds``.
    """
    start = time.perf_counter()
    tasks = [
        (
            ("kv", env, seed),
            kv_trial,
            (cfg, env, seed),
            {"keep_trace": seed == cfg.kv_seeds[0]},
        )
        for env in KV_ENVIRONMENTS
        for seed in cfg.kv_seeds
    ]
    values, task_seconds = shared.run_data_sets(tasks, cfg.workers, progress)
    result = {
        "cfg": cfg,
        "kv": {
            e: [values[("kv", e, seed)] for seed in cfg.kv_seeds]
            for e in KV_ENVIRONMENTS
        },
        "task_seconds": task_seconds,
    }
    result["seconds"] = time.perf_counter() - start
    return result


# --------------------------------------------------------------------------- tables


def _mean(values):
    v = np.asarray(values, dtype=float)
    return float(np.mean(v)) if v.size else math.nan


def _censored(value, episode):
    """A convergence time, with "never" counted as the episode's length (s)."""
    return float(episode[1] - episode[0]) if math.isnan(value) else float(value)


def tables(result):
    """Tables 7.1–7.4 recomputed, next to the thesis's (reference values only).

    Parameters
    ----------
    result : dict
        :func:`run`'s output.

    Returns
    -------
    dict
        ``table_7_1`` … ``table_7_4`` and ``convergence_7_4``; each
        ``{"computed": …, "thesis": …, "columns": …, "note": …}`` (the
        convergence table has no thesis values) with rows keyed by method.
    """
    kv, cfg = result["kv"], result["cfg"]
    t71 = {
        m: [_mean([tr["rmse"][m] for tr in kv[e]]) for e in KV_ENVIRONMENTS]
        for m in KV_METHODS
    }
    t71x = {
        m: [
            _mean([tr["rmse_excluding_onset"][m] for tr in kv[e]])
            for e in KV_ENVIRONMENTS
        ]
        for m in KV_METHODS
    }
    t71sd = {
        m: [
            float(np.std([tr["rmse"][m] for tr in kv[e]], ddof=1))
            if len(kv[e]) > 1
            else math.nan
            for e in KV_ENVIRONMENTS
        ]
        for m in KV_METHODS
    }
    conv = {
        m: [
            _mean([_censored(tr["convergence"][m], tr["episode"]) for tr in kv[e]])
            for e in KV_ENVIRONMENTS
        ]
        for m in KV_METHODS + _TABLE_7_2_LABELS
    }
    never = {
        m: [
            int(sum(math.isnan(tr["convergence"][m]) for tr in kv[e]))
            for e in KV_ENVIRONMENTS
        ]
        for m in KV_METHODS
    }
    soft = kv["soft"]
    pairs = (
        ("BLS", "BLS W=50", "BLS"),
        ("BLMF", "BLMF W=50", "BLMF"),
        ("EWRLS", "EWRLS λ=0.98", "EWRLS"),
    )
    t72 = {
        row: [
            _mean([tr["rmse"][small] for tr in soft]),
            _mean([tr["rmse"][large] for tr in soft]),
        ]
        for large, small, row in pairs
    }
    t73 = {
        row: [
            _mean([tr["std_theta1"][small] for tr in soft]),
            _mean([tr["std_theta1"][large] for tr in soft]),
        ]
        for large, small, row in pairs
    }
    t73s = {
        row: [
            _mean([tr["steady_std_theta1"][small] for tr in soft]),
            _mean([tr["steady_std_theta1"][large] for tr in soft]),
        ]
        for large, small, row in pairs
    }
    windows = sorted(cfg.cost_windows)
    t74 = {
        m: [iteration_flops(m, KV_PARAMS, w) for w in windows]
        for m in ("BLS", "BLMF", "EWRLS")
    }
    n_seeds = len(kv["soft"])
    return {
        "table_7_1": {
            "computed": t71,
            "thesis": shared.THESIS_TABLES["table_7_1"]["rows"],
            "columns": list(KV_ENVIRONMENTS),
            "unit": "%",
            "computed_sd_over_seeds": t71sd,
            "computed_excluding_first_0.2s": t71x,
            "note": f"mean of {n_seeds} noise seeds, from the beginning of the "
            "identification (Table 7.2's definition); W = 300 at 100 Hz (3 s), EWRLS "
            "λ = 0.9967",
        },
        "table_7_2": {
            "computed": t72,
            "thesis": shared.THESIS_TABLES["table_7_2"]["rows"],
            "columns": ["W=50 (EWRLS λ=0.98)", "W=300 (EWRLS λ=0.9967)"],
            "unit": "%",
            "note": f"soft contact, mean of {n_seeds} seeds, from the beginning",
        },
        "table_7_3": {
            "computed": t73,
            "thesis": shared.THESIS_TABLES["table_7_3"]["rows"],
            "columns": ["W=50 (EWRLS λ=0.98)", "W=300 (EWRLS λ=0.9967)"],
            "unit": "N/m",
            "computed_steady": t73s,
            "note": "soft contact, STD of K̂ from its first entry into ±10 % of its "
            "final value to the pulse's falling edge, mean over seeds "
            "(computed_steady: noise only, the STD about a fitted line over the last "
            "kv_steady_window s before the falling edge)",
        },
        "table_7_4": {
            "computed": t74,
            "thesis": shared.THESIS_TABLES["table_7_4"]["rows"],
            "columns": [f"W={w}" for w in windows],
            "unit": "flops (thesis: ms)",
            "note": "floating-point operations of one iteration for the 2 KV "
            "parameters, counted in the formulations the thesis timed "
            "(teleop_drake.estimation.flops: BLS solved anew on the window, EWRLS "
            "recursive, BLMF's cubic (7.12) by Cardano); the thesis's column is "
            "MATLAB wall time",
        },
        "convergence_7_4": {
            "computed": conv,
            "never_converged": never,
            "columns": list(KV_ENVIRONMENTS),
            "unit": "s",
            "note": "time from the onset of the longest contact episode until K̂ "
            "first comes within 10 % of the true stiffness; mean over seeds, 'never' "
            "counted as the episode length (never_converged: count)",
        },
    }


# --------------------------------------------------------------------------- claims


def _kv_convergence_summary(result, statistic):
    """env → method → statistic (median or mean) of the censored convergence times."""
    f = np.median if statistic == "median" else np.mean
    return {
        e: {
            m: float(
                f(
                    [
                        _censored(tr["convergence"][m], tr["episode"])
                        for tr in result["kv"][e]
                    ]
                )
            )
            for m in KV_METHODS
        }
        for e in KV_ENVIRONMENTS
    }


def _blocks_win(values):
    """Both block methods strictly below both recursive ones."""
    return max(values["BLS"], values["BLMF"]) < min(values["SPRLS"], values["EWRLS"])


def _col(table, j):
    return {m: table[m][j] for m in KV_METHODS}


def _block_methods_converge_fastest(d):
    med = _kv_convergence_summary(d.result, "median")
    mean = _kv_convergence_summary(d.result, "mean")
    envs = KV_ENVIRONMENTS
    wins = sum(_blocks_win(med[e]) for e in envs)
    wins_mean = sum(_blocks_win(mean[e]) for e in envs)
    detail = "; ".join(
        f"{e}: " + ", ".join(f"{m} {med[e][m]:.2f}" for m in KV_METHODS) for e in envs
    )
    return Measured(
        wins,
        "Environments (soft, bubble wrap, hard foam) in which both BLS and BLMF "
        "converge faster than both SPRLS and EWRLS. Convergence time: from the "
        "onset of the longest contact episode until K̂ first comes within 10 % of "
        f"the true stiffness; median over {len(d.result['kv']['soft'])} noise seeds "
        f"(the thesis shows single trials) — {detail} s. With the mean instead the "
        f"count is {wins_mean} (BLMF has slow outlier trials: per-seed values in "
        "results). The thesis: BLS and BLMF 'less than 300 ms', SPRLS 'over 0.5 "
        "sec', EWRLS slowest (§7.7). EWRLS/SPRLS P0 = "
        f"{d.cfg.kv_initial_covariance:g} I (not given by the thesis): with P0 = 1e6 "
        "I, EWRLS from zero is as fast as BLS (kv_covariance_sensitivity).",
    )


def _block_methods_lowest_rmse(d):
    t71, t71_th = d.tabs["table_7_1"]["computed"], d.th["table_7_1"]["rows"]
    ours = sum(_blocks_win(_col(t71, j)) for j in range(3))
    theirs = sum(_blocks_win(_col(t71_th, j)) for j in range(3))
    return Measured(
        ours,
        "Columns of Table 7.1 (RMSE%, W = 300, mean of the seeds, from the start "
        "of the identification) in which both BLS and BLMF predict better than "
        "both SPRLS and EWRLS. Recomputed rows — "
        + "; ".join(f"{m}: {shared.format_row(t71[m])}" for m in KV_METHODS)
        + " (soft, TVI, medium; "
        "thesis: "
        + "; ".join(f"{m}: {shared.format_row(t71_th[m])}" for m in KV_METHODS)
        + "). BLS alone is lowest in "
        + str(
            sum(t71["BLS"][j] == min(t71[m][j] for m in KV_METHODS) for j in range(3))
        )
        + " of 3. BLMF's error is dominated by its onset transient (steepest "
        "descent from zero along a gradient dominated by the velocity regressor); "
        "excluding the first 0.2 s of each contact: "
        + shared.format_row(
            d.tabs["table_7_1"]["computed_excluding_first_0.2s"]["BLMF"]
        )
        + " %.",
        thesis=theirs,
    )


def _ewrls_rmse_below_sprls_soft(d):
    t71, t71_th = d.tabs["table_7_1"]["computed"], d.th["table_7_1"]["rows"]
    soft_cols = (0, 1)
    ours = sum(t71["EWRLS"][j] < t71["SPRLS"][j] for j in soft_cols)
    theirs = sum(t71_th["EWRLS"][j] < t71_th["SPRLS"][j] for j in soft_cols)
    return Measured(
        ours,
        "Soft contacts (soft, bubble wrap) in which EWRLS has a lower RMSE% than "
        "SPRLS although it converges more slowly ('One reason for this "
        "discrepancy is that the RMSE% is also affected by identified damping'). "
        f"EWRLS {shared.format_row(t71['EWRLS'][:2])} vs SPRLS "
        f"{shared.format_row(t71['SPRLS'][:2])} "
        "%. Both depend on the unstated P0 (kv_covariance_sensitivity).",
        thesis=theirs,
    )


def _window_directions(t):
    return [
        t["BLS"][0] > t["BLS"][1],
        t["BLMF"][0] > t["BLMF"][1],
        t["EWRLS"][0] < t["EWRLS"][1],
    ]


def _window_rmse_directions(d):
    t72, t72_th = d.tabs["table_7_2"]["computed"], d.th["table_7_2"]["rows"]
    lag = math.degrees(math.pi * 10.0 * d.cfg.time_step * d.cfg.kv_decimation)  # ωT/2
    return Measured(
        sum(_window_directions(t72)),
        "How many of Table 7.2's three directions hold: RMSE% higher at W = 50 "
        "than at W = 300 for BLS and for BLMF, and lower for EWRLS at λ = 0.98 "
        "than at λ = 0.9967. Recomputed (soft, W=50/W=300): BLS "
        f"{shared.format_row(t72['BLS'], 4)}, BLMF "
        f"{shared.format_row(t72['BLMF'], 4)}, EWRLS "
        f"{shared.format_row(t72['EWRLS'], 4)} % "
        f"(directions {_window_directions(t72)}). "
        "The block methods' RMSE% is dominated by the model error of the 100 Hz "
        f"backward-difference velocity (a {lag:.0f}° lag at 10 Hz) and by onset "
        "transients, not by estimator noise, so the window barely changes it.",
        thesis=sum(_window_directions(t72_th)),
    )


def _small_window_noisier(d):
    t73, t73_th = d.tabs["table_7_3"]["computed"], d.th["table_7_3"]["rows"]
    steady = d.tabs["table_7_3"]["computed_steady"]
    return Measured(
        sum(steady[m][0] > steady[m][1] for m in steady),
        "Methods (BLS, BLMF, EWRLS) whose stiffness estimate is noisier with the "
        "short window (W = 50, λ = 0.98) than with W = 300 (λ = 0.9967), soft "
        "contact. The noise is measured as the STD of K̂ about a fitted line "
        "(EWRLS with λ = 0.9967 still creeps towards its final value) over the "
        f"last {d.cfg.kv_steady_window:g} s of steady contact (W=50/W=300: "
        + "; ".join(f"{m} {shared.format_row(steady[m])}" for m in steady)
        + " N/m). With Table 7.3's "
        "definition (STD from the first entry into ±10 % of the final value) the "
        "STD also holds the convergence tail, which dominates in this low-noise "
        "simulation: "
        + "; ".join(f"{m} {shared.format_row(t73[m])}" for m in t73)
        + " N/m (thesis "
        + "; ".join(f"{m} {shared.format_row(t73_th[m])}" for m in t73_th)
        + ").",
        thesis=sum(t73_th[m][0] > t73_th[m][1] for m in t73_th),
    )


def _blmf_less_noisy_than_bls(d):
    t73, t73_th = d.tabs["table_7_3"]["computed"], d.th["table_7_3"]["rows"]
    steady = d.tabs["table_7_3"]["computed_steady"]
    return Measured(
        steady["BLMF"][0] / steady["BLS"][0],
        "STD of K̂ with BLMF over that with BLS at W = 50 (steady soft contact; "
        f"thesis {t73_th['BLMF'][0]}/{t73_th['BLS'][0]} = "
        f"{t73_th['BLMF'][0] / t73_th['BLS'][0]:.3f}: 'BLMF is slightly more "
        "robust to noise than BLS for smaller window size'). With Table 7.3's "
        f"definition: {t73['BLMF'][0] / t73['BLS'][0]:.3f}.",
    )


def _costliest(t):
    return sum(t["BLMF"][j] > max(t["BLS"][j], t["EWRLS"][j]) for j in range(2))


def _blmf_highest_cost(d):
    t74, t74_th = d.tabs["table_7_4"]["computed"], d.th["table_7_4"]["rows"]
    ratios = [b / s for b, s in zip(t74["BLMF"], t74["BLS"], strict=True)]
    ratios_th = [b / s for b, s in zip(t74_th["BLMF"], t74_th["BLS"], strict=True)]
    return Measured(
        _costliest(t74),
        "Window sizes (W = 10, 300) at which one BLMF iteration costs more than "
        "one BLS and one EWRLS iteration, the cost being the floating-point "
        "operations of each method's formulation for the 2 KV parameters (BLS "
        "solved anew on the window, EWRLS recursive, BLMF with its cubic (7.12) "
        "solved by Cardano): "
        + "; ".join(f"{m} {shared.format_row(t74[m])}" for m in t74)
        + " flops (thesis, MATLAB wall time: "
        + "; ".join(f"{m} {shared.format_row(t74_th[m])}" for m in t74_th)
        + " ms). BLMF over BLS: "
        + shared.format_row(ratios)
        + " (thesis "
        + shared.format_row(ratios_th)
        + "): both counts grow like W, so BLMF's ratio stays near 2 where the "
        "thesis's grows from 1.7 to 12; its BLS time grows 1.7× for 30× the "
        "window, so a fixed cost per iteration, which no operation count "
        "models, dominates it.",
        thesis=_costliest(t74_th),
    )


# thesis None: the measure supplies it (from the printed tables or text, or the config)
CLAIMS = (
    ClaimSpec(
        "ch7.block_methods_converge_fastest",
        "§7.4.5, figs. 7.3, 7.7, 7.9; §7.7",
        thesis=3,
        unit="environments",
        tolerance=0,
        relation="approx",
        measure=_block_methods_converge_fastest,
    ),
    ClaimSpec(
        "ch7.block_methods_lowest_rmse",
        "Table 7.1, §7.4.5",
        thesis=None,
        unit="environments",
        tolerance=0,
        relation="approx",
        measure=_block_methods_lowest_rmse,
    ),
    ClaimSpec(
        "ch7.ewrls_rmse_below_sprls_soft",
        "§7.4.5, Table 7.1",
        thesis=None,
        unit="environments",
        tolerance=0,
        relation="approx",
        measure=_ewrls_rmse_below_sprls_soft,
    ),
    ClaimSpec(
        "ch7.window_rmse_directions",
        "Table 7.2, §7.4.6",
        thesis=None,
        unit="directions",
        tolerance=0,
        relation="approx",
        measure=_window_rmse_directions,
    ),
    ClaimSpec(
        "ch7.small_window_noisier",
        "Table 7.3, §7.4.6",
        thesis=None,
        unit="methods",
        tolerance=0,
        relation="approx",
        measure=_small_window_noisier,
    ),
    ClaimSpec(
        "ch7.blmf_less_noisy_than_bls_small_window",
        "Table 7.3, §7.4.6",
        thesis=1.0,
        unit="",
        tolerance=0.0,
        relation="lt",
        measure=_blmf_less_noisy_than_bls,
    ),
    ClaimSpec(
        "ch7.blmf_highest_cost",
        "Table 7.4, §7.4.6",
        thesis=None,
        unit="window sizes",
        tolerance=0,
        relation="approx",
        measure=_blmf_highest_cost,
    ),
)
"""The §7.4 claims, one :class:`~teleop_drake.claim_table.ClaimSpec` each."""


def claims(result, tabs=None):
    """The §7.4 claims: :data:`CLAIMS` evaluated on ``result``.

    Parameters
    ----------
    result : dict
        :func:`run`'s output.
    tabs : dict or None
        :func:`tables` of ``result`` (computed if None).

    Returns
    -------
    list of Claim
    """
    tabs = tables(result) if tabs is None else tabs
    data = shared.ClaimData(result, tabs, result["cfg"], shared.THESIS_TABLES)
    return evaluate_claims(CLAIMS, data)


# --------------------------------------------------------------------------- figures

_METHOD_INDEX = {"BLS": 0, "BLMF": 1, "SPRLS": 2, "EWRLS": 3}
_TITLES = {
    "soft": "soft contact",
    "soft_tvi": "soft contact, time-varying (bubble wrap)",
    "medium": "medium contact (hard foam)",
}


def _style(label, windows=False):
    """Line style of an estimator: the house series of its method, or, in the
    window comparison (``windows``), solid for the long and dashed for the short
    window / small forgetting factor."""
    k = _METHOD_INDEX[label.split()[0]]
    if not windows:
        return plotting.series(k)
    short = "50" in label or "0.98" in label
    return {"color": plotting.COLORS[k], "linestyle": "--" if short else "-"}


def _signals_axes(axs, trace):
    t = trace["t"]
    for ax, y, quantity, unit in zip(
        axs,
        (1e3 * trace["true_x"], trace["v"], trace["F"]),
        ("penetration", "velocity", "force"),
        ("mm", "m/s", "N"),
        strict=True,
    ):
        ax.plot(t, y, "k", lw=0.6)
        ax.set_ylabel(plotting.axis_label(quantity, unit))
    axs[2].set_xlabel(plotting.axis_label("time", "s"))


def _kv_zoom(trace, before=0.3, after=2.0):
    t = trace["t"]
    t0 = t[trace["onset"]]
    return (t >= t0 - before) & (t <= t0 + after)


def _kv_estimates_axes(ax_k, ax_e, trace, labels, zoom, ax_b=None, windows=False):
    t = trace["t"][zoom]
    for label in labels:
        style = _style(label, windows)
        p = trace["params"][label][zoom]
        ax_k.plot(t, p[:, 0], lw=0.9, label=label, **style)
        ax_e.plot(t, trace["error"][label][zoom], lw=0.7, **style)
        if ax_b is not None:
            ax_b.plot(t, p[:, 1], lw=0.9, label=label, **style)
    ax_k.plot(
        t, trace["true_K"][zoom], label="simulated material", **shared.TRUTH_STYLE
    )
    k_ref = float(np.max(trace["true_K"][zoom]))
    ax_k.set_ylim(-0.2 * k_ref, 1.8 * k_ref)
    ax_e.set_ylim(-0.8 * float(np.max(trace["F"])), 0.8 * float(np.max(trace["F"])))
    ax_k.set_ylabel(plotting.axis_label("stiffness K̂", "N/m"))
    ax_e.set_ylabel(plotting.axis_label("prediction error", "N"))
    ax_e.set_xlabel(plotting.axis_label("time", "s"))
    if ax_b is not None:
        b_all = np.concatenate([trace["params"][lab][zoom, 1] for lab in labels])
        ax_b.set_ylim(*shared.axis_limits(b_all))
        ax_b.set_ylabel(plotting.axis_label("damping B̂", "N·s/m"))
        ax_b.set_xlabel(plotting.axis_label("time", "s"))


def figures(result, out_dir):
    """Draw the §7.4 figures (figs. 7.2–7.12) into ``out_dir``.

    Parameters
    ----------
    result : dict
        :func:`run`'s output (with traces).
    out_dir : path-like
        Folder of the figures.

    Returns
    -------
    list of (Path, str)
        The files with their captions.
    """
    writer = shared.figure_writer(out_dir)  # the Agg backend first
    for env, (name, numbers) in {
        "soft": ("fig7_02_04_soft.png", "7.2, 7.3, 7.4 (top)"),
        "soft_tvi": ("fig7_05_07_tvi.png", "7.5, 7.6, 7.7, 7.4 (bottom)"),
        "medium": ("fig7_08_09_medium.png", "7.8, 7.9"),
    }.items():
        trace = result["kv"][env][0]["trace"]
        fig, axs = plotting.subplots(3, 2, columns=2, height=5.6)
        _signals_axes(axs[:, 0], trace)
        zoom = _kv_zoom(trace)
        t_zoom = trace["t"][zoom]
        if env == "soft_tvi":
            _kv_estimates_axes(axs[0, 1], axs[1, 1], trace, KV_METHODS, zoom)
            full = slice(trace["onset"], trace["end"])
            ax = axs[2, 1]
            for m in KV_METHODS:
                ax.plot(
                    trace["t"][full], trace["params"][m][full, 0], lw=0.8, **_style(m)
                )
            ax.plot(trace["t"][full], trace["true_K"][full], **shared.TRUTH_STYLE)
            ax.set_ylabel(plotting.axis_label("K̂, whole contact", "N/m"))
            ax.set_xlabel(plotting.axis_label("time", "s"))
            ax.set_ylim(0, 1.5 * trace["true_K"][full].max())
            bottom = (
                "whole-contact stiffness "
                f"({plotting.format_range(trace['t'][full], 's')}) against the "
                "deflating truth K(τ) (bottom right)"
            )
        else:
            _kv_estimates_axes(axs[0, 1], axs[1, 1], trace, KV_METHODS, zoom, axs[2, 1])
            axs[2, 1].axhline(
                result["kv"][env][0]["true_damping"],
                label="simulated material",
                **shared.TRUTH_STYLE,
            )
            bottom = "damping (bottom right)"
        plotting.legend_outside(fig, where="below", ncols=6)
        writer.save(
            fig,
            name,
            f"Figs. {numbers}: {_TITLES[env]}, noise seed 0 — penetration, "
            "velocity (7.18) and force (left); stiffness and force prediction error "
            "of BLS, BLMF (W = 300), SPRLS and EWRLS (λ = 0.9967) at 100 Hz over "
            f"{plotting.format_range(t_zoom, 's')} around the contact onset "
            f"(right), {bottom}.",
        )
    trace = result["kv"]["soft"][0]["trace"]
    zoom = _kv_zoom(trace)
    fig, axs = plotting.subplots(2, 3, columns=2, height=3.8, sharex=True)
    for j, (large, small) in enumerate(
        (("BLS", "BLS W=50"), ("BLMF", "BLMF W=50"), ("EWRLS", "EWRLS λ=0.98"))
    ):
        _kv_estimates_axes(
            axs[0, j], axs[1, j], trace, (large, small), zoom, windows=True
        )
        long = "λ=0.9967" if large == "EWRLS" else "W=300"
        axs[0, j].set_title(f"{large}\n{long} solid, {small.split()[1]} dashed")
        if j:
            axs[0, j].set_ylabel("")
            axs[1, j].set_ylabel("")
    writer.save(
        fig,
        "fig7_10_12_window.png",
        "Figs. 7.10–7.12: effect of the window on the soft contact (noise seed 0), "
        f"{plotting.format_range(trace['t'][zoom], 's')} — BLS and BLMF with "
        "W = 300 (solid) and 50 (dashed), EWRLS with λ = 0.9967 (solid) and 0.98 "
        "(dashed): stiffness (top, wide grey: the simulated K) and force "
        "prediction error (bottom).",
    )
    return writer.figures


# --------------------------------------------------------------------------- entry


def reproduce(out_dir, *, quick=False, progress=print):
    """Run §7.4 alone: simulate, recompute Tables 7.1–7.4, check claims, draw figures.

    Parameters
    ----------
    out_dir : path-like
        Output folder (figures).
    quick : bool
        :func:`~ch7_contact_data.quick_config` (short runs, one seed; for tests).
    progress : callable
        Receives progress lines.

    Returns
    -------
    ExperimentOutput
        Claims, figures and ``results``: ``config``, ``tables`` (Tables
        7.1–7.4 and the §7.4 convergence times next to the thesis's),
        ``kv_trials`` (per-trial statistics), ``kv_covariance_sensitivity``,
        ``task_seconds`` and ``seconds``.
    """
    cfg = shared.quick_config() if quick else shared.Ch7Config()
    start = time.perf_counter()
    result = run(cfg, progress=progress)
    tabs = tables(result)
    found = claims(result, tabs)
    progress("§7.4 figures")
    t_fig = time.perf_counter()
    figs = figures(result, out_dir)
    results = {
        "config": asdict(cfg),
        "tables": tabs,
        "kv_trials": shared.without_traces(result["kv"]),
        "kv_covariance_sensitivity": {
            e: result["kv"][e][0].get("sensitivity") for e in KV_ENVIRONMENTS
        },
        "task_seconds": result["task_seconds"],
        "seconds": {
            "simulation_and_estimation": result["seconds"],
            "figures": time.perf_counter() - t_fig,
            "total": time.perf_counter() - start,
        },
    }
    return ExperimentOutput(claims=found, figures=figs, results=results)


def main(argv=None):
    """Run alone: ``python experiments/ch7_kv_identification.py --out DIR``.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (``--out DIR``, ``--quick``).
    """
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch7_kv", argv)


if __name__ == "__main__":
    main()
