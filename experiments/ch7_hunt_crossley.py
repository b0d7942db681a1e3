"""Chapter 7, §7.5–7.6: Hunt–Crossley identification, single vs double stage.

Recomputes Tables 7.6, 7.8, 7.10 (single-stage vs double-stage Hunt–Crossley
vs KV with the initial-value sets of Tables 7.5, 7.7, 7.9, §7.5.5–7.6.3) and
the experiments of §7.6.4 (one vs two sines), §7.6.5 (palpation, fig. 7.30)
and fig. 7.21 (negative KV force), with figures in the style of figs.
7.16–7.30. Every estimator runs offline on one simulated data set per
material, trajectory and noise seed (:mod:`ch7_contact_data`, which also
holds the settings :class:`~ch7_contact_data.Ch7Config`); one short run with
the three §7.6 estimators *in* the Drake loop (:func:`in_loop_demo`)
demonstrates that the in-loop estimate equals the offline one (the maximum
difference is recorded in ``results["in_loop"]``).

Materials and settings (ours; the thesis gives none of them)
------------------------------------------------------------
* **HC materials**: the library's stand-ins (rubber ball 1000, 1000,
  1.2; sponge 600, 6000, 1.0; PVC 4000, 8000, 1.8; PVC with inclusion
  15000, 15000, 1.8), whose KV equivalents match the thesis's KV initial
  sets (e.g. the ball's KV stiffness ≈ 400 N/m against Table 7.5's
  "2–3× final" K0 = 800 N/m). Trajectory §7.5.5 (three sines about
  ``x0 = 10`` mm after a 2 s delay) starting 2 mm *off* the surface, so the
  force-sensor bias could be measured without load during the delay and
  identification starts at contact (≈ 2.35 s). 1 kHz estimators, ``P0 =
  100 I``, ``λ = 1 − 0.01 exp(−5 t_c)`` with ``t_c`` the time in contact
  (:func:`~teleop_drake.estimation.contact_config.default_estimators`).
  60 s runs instead of the thesis's 120 s: the single-stage and KV
  estimates settle within ≈ 10 s here (the one-sine run of §7.6.4 is 120 s).
* **Velocity noise**: (7.18) at 1 kHz on the 0.1 mm encoder gives
  ``ẋ̂`` with ≈ 0.016 m/s of noise against a 0.02–0.03 m/s signal, so every
  damping estimate is attenuated (errors in variables: the ball's B̂c ≈
  0.7 Bc with three sines, ≈ 0.45 Bc with one). The thesis's hardware has
  the same kind of sensor; its noise level is unknown.
* **Fig. 7.21**: the §7.5.5 sines at three times their frequencies
  (12, 33, 45 rad/s) about ``x0 = 3`` mm, so that the probe comes close to
  (and briefly leaves) the surface at up to ≈ 0.17 m/s.

Convergence and statistics (definitions the thesis leaves open)
---------------------------------------------------------------
* Convergence time (footnote 4): "the time required for the estimates
  of a parameter for all initial conditions to converge within 5 %
  difference": the time after contact onset from which the spread
  ``(max − min)/|median|`` across the initial sets stays ≤ 5 % for every
  parameter. Also reported: the settling time to within 5 % of each run's
  own final value (used for §7.6.4, where the question is convergence, not
  agreement).
* RMSE% (:func:`~teleop_drake.estimation.contact.rmse_percent`): after
  0.2 s of contact (footnote 3).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, ch. 7, §7.5–7.6 (Tables
7.5–7.10, figs. 7.16–7.30).
"""

import math
import time
from dataclasses import asdict, replace

import numpy as np
from teleop_drake.experiments import ch7_contact_data as shared

from teleop_drake import plotting
from teleop_drake.claim_table import ClaimSpec, Measured, evaluate_claims
from teleop_drake.diagrams.contact_probe import (
    ContactEnvironmentConfig,
    material_params,
)
from teleop_drake.estimation.contact import filtered_difference, rmse_percent
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    default_estimators,
    make_contact_estimator,
)
from teleop_drake.estimation.metrics import agreement_time, settling_time
from teleop_drake.reproduce import ExperimentOutput, experiment_main
from teleop_drake.systems.probe import ProbeTrajectoryConfig

__all__ = [
    "CLAIMS",
    "HC_MATERIALS",
    "HC_SETS",
    "claims",
    "figures",
    "hc_estimator_specs",
    "hc_material_run",
    "in_loop_demo",
    "main",
    "negative_force_run",
    "palpation_run",
    "reproduce",
    "run",
    "tables",
]

HC_MATERIALS = ("rubber_ball", "sponge", "pvc")
"""The §7.6.1–7.6.3 materials."""

HC_SETS = ("I", "II", "III")
"""Initial-value sets of Tables 7.5, 7.7, 7.9 (KV: I and III)."""


# --------------------------------------------------------------------------- data sets


def hc_estimator_specs(cfg, material):
    """The §7.6 estimators of one material: HC single/double stage × sets, KV.

    Parameters
    ----------
    cfg : Ch7Config
        ``hc_initial_covariance``.
    material : str
        One of :data:`HC_MATERIALS` (the initial sets of Tables 7.5, 7.7, 7.9).

    Returns
    -------
    dict
        Name → :class:`ContactEstimatorConfig`: ``single I`` … ``double III``,
        ``kv I``, ``kv III``; EWRLS with ``λ = 1 − 0.01 exp(−5 t_c)`` (the
        defaults of :func:`default_estimators`), ``P0 = p0 I``.
    """
    sets = shared.THESIS_TABLES["initial_sets"][material]
    p0 = cfg.hc_initial_covariance
    specs = {}
    for s in HC_SETS:
        kc, bc, n = sets[s]
        for method, model in (
            ("single", "hunt_crossley_single_stage"),
            ("double", "hunt_crossley_double_stage"),
        ):
            specs[f"{method} {s}"] = ContactEstimatorConfig(
                name=f"{method}_{s}",
                model=model,
                initial_stiffness=kc,
                initial_damping=bc,
                initial_exponent=n,
                initial_covariance=p0,
            )
    for s in ("I", "III"):
        k, b = sets[f"KV {s}"]
        specs[f"kv {s}"] = ContactEstimatorConfig(
            name=f"kv_{s}",
            model="kelvin_voigt",
            initial_stiffness=k,
            initial_damping=b,
            initial_covariance=p0,
        )
    return specs


def _hc_trajectory(cfg, kind):
    base = {
        "three_sines": ProbeTrajectoryConfig.three_sines,
        "two_sines": ProbeTrajectoryConfig.two_sines,
        "one_sine": ProbeTrajectoryConfig.one_sine,
    }[kind]()
    return replace(base, start_position=cfg.hc_start_position)


def hc_material_run(
    cfg,
    material,
    seed,
    duration,
    trajectory="three_sines",
    names=None,
    keep_trace=False,
):
    """One §7.6 data set: simulate once, run the chosen HC/KV estimators offline.

    Parameters
    ----------
    cfg : Ch7Config
        Settings.
    material : str
        One of :data:`HC_MATERIALS`.
    seed : int
        Sensor-noise seed.
    duration : float
        Run length (s).
    trajectory : {"three_sines", "two_sines", "one_sine"}
        §7.5.5 or §7.6.4 command.
    names : sequence of str or None
        Estimators of :func:`hc_estimator_specs` to run (default all).
    keep_trace : bool
        Keep decimated traces for the figures.

    Returns
    -------
    dict
        ``truth`` ([Kc, Bc, n]), ``onset`` (s), ``rmse`` (name → %, after
        ``rmse_exclude`` s of contact), ``final`` (name → parameters at the
        end), ``at`` (name → parameters at ``repetition_duration`` if within
        the run), ``valid_ratio`` (name → fraction of in-contact samples
        satisfying (7.35); KV: 1), ``validity`` (single-stage set I: times and
        fractions, see :func:`claims`), ``agreement`` and ``settling`` (s,
        footnote 4 and own-final-value; per group ``single``, ``double``,
        ``kv``), ``max_speed`` (m/s) and ``trace`` (if kept).
    """
    specs = hc_estimator_specs(cfg, material)
    if names is not None:
        specs = {k: specs[k] for k in names}
    env = ContactEnvironmentConfig(
        kind="hunt_crossley", hunt_crossley=material_params(material)
    )
    run = shared.simulate_probe(
        cfg, env, _hc_trajectory(cfg, trajectory), duration, seed
    )
    T = cfg.time_step
    X, F = run.measured_penetration, run.measured_force
    V = filtered_difference(X, T, cfg.velocity_cutoff)
    hc = env.hunt_crossley
    out = {
        "truth": [hc.stiffness, hc.damping, hc.exponent],
        "rmse": {},
        "final": {},
        "at": {},
        "valid_ratio": {},
        "agreement": {},
        "settling": {},
    }
    results = {}
    onset = None
    for name, spec in specs.items():
        r = make_contact_estimator(spec, T).run(X, V, F)
        results[name] = r
        first = int(np.flatnonzero(r.in_contact)[0])
        onset = first if onset is None else min(onset, first)
        out["rmse"][name] = rmse_percent(
            F, F - r.prediction_error, T, r.in_contact, exclude_sec=cfg.rmse_exclude
        )
        out["final"][name] = r.params[-1].tolist()
        k_at = round(cfg.repetition_duration / T) - 1
        if k_at < X.size:
            out["at"][name] = r.params[k_at].tolist()
        out["valid_ratio"][name] = float(r.valid_ratio)
    out["onset"] = float(run.t[onset])
    in_contact = (X > 0) & (F > 0)
    out["max_speed"] = float(np.max(np.abs(V[in_contact])))
    for group in ("single", "double", "kv"):
        members = [n for n in specs if n.startswith(group + " ")]
        if not members:
            continue
        traces = [results[n].params[onset:] for n in members]
        out["agreement"][group] = (
            agreement_time(traces, T, cfg.agreement_tolerance)
            if len(members) > 1
            else math.nan
        )
        out["settling"][group] = max(
            settling_time(tr, T, cfg.agreement_tolerance) for tr in traces
        )
    if "single I" in results:
        out["validity"] = _validity(results["single I"], V, T, onset, cfg)
    if keep_trace:
        s = slice(0, None, cfg.plot_stride)
        trace = {
            "t": run.t[s],
            "x": X[s],
            "v": V[s],
            "F": F[s],
            "true_x": run.penetration[s],
            "true_F": run.force[s],
            "params": {n: r.params[s] for n, r in results.items()},
            "error": {n: r.prediction_error[s] for n, r in results.items()},
        }
        if "single I" in results:
            trace["valid"] = results["single I"].valid[s]
        out["trace"] = trace
    return out


def _validity(result, V, T, onset, cfg):
    """(7.35) with the online estimates, single stage set I (figs. 7.17, 7.23, 7.26)."""
    contact = result.in_contact.copy()
    contact[:onset] = False
    idx = np.flatnonzero(contact)
    rel = (idx - onset) * T  # s after contact onset
    valid = result.valid[idx]
    invalid = np.flatnonzero(~valid)
    after5 = rel >= cfg.sponge_validity_after
    after_short = rel >= shared.THESIS_TABLES["text"]["validity_pvc_s"]
    return {
        "last_violation_s": float(rel[invalid[-1]]) if invalid.size else 0.0,
        "first_valid_s": float(rel[np.flatnonzero(valid)[0]])
        if valid.any()
        else math.nan,
        "fraction_valid": float(valid.mean()),
        "fraction_valid_after_5s": float(valid[after5].mean())
        if after5.any()
        else math.nan,
        "fraction_violated_first_5s": float((~valid[~after5]).mean())
        if (~after5).any()
        else math.nan,
        "fraction_valid_after_0.3s": float(valid[after_short].mean())
        if after_short.any()
        else math.nan,
        "violations_after_0.3s": int(np.count_nonzero(~valid[after_short])),
        "max_speed": float(np.max(np.abs(V[idx]))),
        "final_threshold": float(0.1 * result.params[-1, 0] / result.params[-1, 1])
        if result.params[-1, 1] != 0
        else math.inf,
    }


def palpation_run(cfg, keep_trace=False):
    """§7.6.5: PVC ↔ PVC with inclusion every 5 s; single stage EWRLS vs its SP variant.

    Parameters
    ----------
    cfg : Ch7Config
        ``palpation_*``, ``tracking_*``.
    keep_trace : bool
        Keep decimated traces (fig. 7.30).

    Returns
    -------
    dict
        ``zones``: one entry per full zone after the first switch, with its
        ``start``/``end`` (s), the material index and the RMSE% of both
        estimators over its last ``tracking_window`` s; ``tracked`` (zones
        where SP ≤ level < EWRLS), ``n_zones``, ``final`` parameters, and
        ``trace``.
    """
    env = ContactEnvironmentConfig.palpation()
    run = shared.simulate_probe(
        cfg,
        env,
        _hc_trajectory(cfg, "three_sines"),
        cfg.palpation_duration,
        cfg.hc_seed,
    )
    T = cfg.time_step
    X, F = run.measured_penetration, run.measured_force
    V = filtered_difference(X, T, cfg.velocity_cutoff)
    base = ContactEstimatorConfig(
        name="ewrls", initial_covariance=cfg.hc_initial_covariance
    )
    specs = {
        "EWRLS": base,
        "SP": replace(
            base,
            name="sp",
            core="sprls",
            beta=cfg.palpation_beta,
            gamma=cfg.palpation_gamma,
            reset_forgetting_on_perturbation=True,
        ),
    }
    results = {k: make_contact_estimator(s, T).run(X, V, F) for k, s in specs.items()}
    zones = []
    start = env.first_switch_time
    j = 1
    while start + env.switch_period <= run.t[-1] + T / 2:
        end = start + env.switch_period
        mask = (run.t >= end - cfg.tracking_window) & (run.t < end)
        row = {"start": start, "end": end, "material": j % 2}
        for k, r in results.items():
            row[k] = rmse_percent(
                F, F - r.prediction_error, T, mask & r.in_contact, exclude_sec=0.0
            )
        zones.append(row)
        start, j = end, j + 1
    tracked = sum(z["SP"] <= cfg.tracking_level < z["EWRLS"] for z in zones)
    out = {
        "zones": zones,
        "tracked": tracked,
        "n_zones": len(zones),
        "final": {k: r.params[-1].tolist() for k, r in results.items()},
        "materials": [asdict(env.hunt_crossley), asdict(env.alternate)],
    }
    if keep_trace:
        s = slice(0, None, cfg.plot_stride)
        out["trace"] = {
            "t": run.t[s],
            "x": run.penetration[s],
            "params": {k: r.params[s] for k, r in results.items()},
            "error": {k: r.prediction_error[s] for k, r in results.items()},
            "first_switch": env.first_switch_time,
            "switch_period": env.switch_period,
        }
    return out


def negative_force_run(cfg, keep_trace=False):
    """Fig. 7.21: KV and HC identified on a profile reaching the surface at speed.

    Parameters
    ----------
    cfg : Ch7Config
        ``negative_*``.
    keep_trace : bool
        Keep the signals of the second half (fig. 7.21).

    Returns
    -------
    dict
        ``kv``/``hc`` final parameters, ``min_kv_force`` and ``min_hc_force``
        (N): minima of the final identified models evaluated on the measured
        ``(x, ẋ)`` with ``x > 0`` over the second half of the run;
        ``fraction_kv_negative``; ``fraction_out_of_contact``; ``trace``.
    """
    base = _hc_trajectory(cfg, "three_sines")
    trajectory = replace(
        base,
        bias=cfg.negative_bias,
        frequencies=[cfg.negative_frequency_scale * w for w in base.frequencies],
    )
    env = ContactEnvironmentConfig(
        kind="hunt_crossley", hunt_crossley=material_params("rubber_ball")
    )
    run = shared.simulate_probe(
        cfg, env, trajectory, cfg.negative_duration, cfg.hc_seed
    )
    T = cfg.time_step
    X, F = run.measured_penetration, run.measured_force
    V = filtered_difference(X, T, cfg.velocity_cutoff)
    specs = hc_estimator_specs(cfg, "rubber_ball")
    kv = make_contact_estimator(specs["kv I"], T)
    hc = make_contact_estimator(specs["single I"], T)
    kv.run(X, V, F)
    hc.run(X, V, F)
    late = (run.t >= run.t[-1] / 2) & (X > 0)
    f_kv = kv.predict_force(X[late], V[late])
    f_hc = hc.predict_force(X[late], V[late])
    out = {
        "kv": kv.params.tolist(),
        "hc": hc.params.tolist(),
        "min_kv_force": float(f_kv.min()),
        "min_hc_force": float(f_hc.min()),
        "fraction_kv_negative": float(np.mean(f_kv < 0)),
        "fraction_out_of_contact": float(
            np.mean(run.penetration[late.size // 2 :] < 0)
        ),
        "max_speed": float(np.max(np.abs(run.velocity))),
    }
    if keep_trace:
        out["trace"] = {
            "t": run.t[late],
            "x": X[late],
            "F": F[late],
            "kv": f_kv,
            "hc": f_hc,
            "t_all": run.t[:: cfg.plot_stride],
            "x_all": run.penetration[:: cfg.plot_stride],
        }
    return out


def in_loop_demo(cfg):
    """The §7.6 estimators (Set I) in the Drake loop vs the same estimators offline.

    Parameters
    ----------
    cfg : Ch7Config
        ``in_loop_duration`` (s), sensors, seed.

    Returns
    -------
    dict
        ``max_abs_difference`` over parameters and prediction errors of every
        estimator (0 when bit-identical), ``flags_equal``, ``estimators``,
        ``duration``, ``n_in_contact``.
    """
    env = ContactEnvironmentConfig(
        kind="hunt_crossley", hunt_crossley=material_params("rubber_ball")
    )
    specs = default_estimators()
    run = shared.simulate_probe(
        cfg,
        env,
        _hc_trajectory(cfg, "three_sines"),
        cfg.in_loop_duration,
        cfg.hc_seed,
        estimators=specs,
    )
    X, F = run.measured_penetration, run.measured_force
    V = filtered_difference(X, cfg.time_step, cfg.velocity_cutoff)
    worst, flags, n = 0.0, True, 0
    for spec in specs:
        off = make_contact_estimator(spec, cfg.time_step).run(X, V, F)
        on = run.estimates[spec.name]
        worst = max(
            worst,
            float(np.max(np.abs(on.params - off.params))),
            float(np.max(np.abs(on.prediction_error - off.prediction_error))),
            float(np.max(np.abs(on.velocity - V))),
        )
        flags &= bool(
            np.array_equal(on.valid, off.valid)
            and np.array_equal(on.in_contact, off.in_contact)
        )
        n = max(n, int(np.count_nonzero(off.in_contact)))
    return {
        "max_abs_difference": worst,
        "flags_equal": flags,
        "estimators": [s.name for s in specs],
        "duration": cfg.in_loop_duration,
        "n_in_contact": n,
        "wall_time": run.wall_time,
    }


# --------------------------------------------------------------------------- run


def run(cfg, progress=print):
    """Simulate every §7.6 data set once and run every HC/KV estimator on it.

    Parameters
    ----------
    cfg : Ch7Config
        Settings (:func:`~ch7_contact_data.quick_config` for tests).
    progress : callable
        Receives progress lines.

    Returns
    -------
    dict
        ``hc`` (material → :func:`hc_material_run`), ``repetitions`` (material →
        list of Set-I runs, one per extra seed), ``sines`` (``one_sine``,
        ``two_sines``), ``palpation``, ``negative_force``, ``in_loop``, ``cfg``,
        ``task_seconds`` (wall time of each data set, in its worker) and
        ``seconds``.
    """
    start = time.perf_counter()
    sine_names = ("single I", "single II", "single III", "kv I", "kv III")
    one_sine = (cfg, "rubber_ball", cfg.hc_seed, cfg.one_sine_duration, "one_sine")
    two_sines = (cfg, "rubber_ball", cfg.hc_seed, cfg.two_sines_duration, "two_sines")
    # the longest tasks first, so that the workers finish together
    tasks = [
        (
            ("sines", "one_sine"),
            hc_material_run,
            one_sine,
            {"names": sine_names, "keep_trace": True},
        ),
        *(
            (
                ("hc", material),
                hc_material_run,
                (cfg, material, cfg.hc_seed, cfg.hc_duration),
                {"keep_trace": True},
            )
            for material in HC_MATERIALS
        ),
        (
            ("sines", "two_sines"),
            hc_material_run,
            two_sines,
            {"names": sine_names, "keep_trace": True},
        ),
        (("palpation",), palpation_run, (cfg,), {"keep_trace": True}),
        *(
            (
                ("repetitions", material, seed),
                hc_material_run,
                (cfg, material, seed, cfg.repetition_duration),
                {"names": ("single I",), "keep_trace": True},
            )
            for material in HC_MATERIALS
            for seed in cfg.repetition_seeds
        ),
        (("negative_force",), negative_force_run, (cfg,), {"keep_trace": True}),
        (("in_loop",), in_loop_demo, (cfg,), {}),
    ]
    values, task_seconds = shared.run_data_sets(tasks, cfg.workers, progress)
    return {
        "cfg": cfg,
        "hc": {m: values[("hc", m)] for m in HC_MATERIALS},
        "sines": {k: values[("sines", k)] for k in ("one_sine", "two_sines")},
        "repetitions": {
            m: [values[("repetitions", m, seed)] for seed in cfg.repetition_seeds]
            for m in HC_MATERIALS
        },
        "palpation": values[("palpation",)],
        "negative_force": values[("negative_force",)],
        "in_loop": values[("in_loop",)],
        "task_seconds": task_seconds,
        "seconds": time.perf_counter() - start,
    }


# --------------------------------------------------------------------------- tables


def _spread(values):
    v = np.asarray([x for x in values if x is not None], dtype=float)
    return float((v.max() - v.min()) / np.mean(v))


def tables(result):
    """Tables 7.6, 7.8, 7.10 recomputed, next to the thesis's (reference values only).

    Parameters
    ----------
    result : dict
        :func:`run`'s output.

    Returns
    -------
    dict
        ``tables_7_6_7_8_7_10`` (``{"computed": …, "thesis": …, "columns": …,
        "note": …}``, material → model → RMSE% per initial set),
        ``final_estimates`` and ``convergence_7_6`` (material → footnote-4
        agreement and settling times per model).
    """
    hc = {}
    for material in HC_MATERIALS:
        rm = result["hc"][material]["rmse"]
        hc[material] = {
            "single": [rm[f"single {s}"] for s in HC_SETS],
            "double": [rm[f"double {s}"] for s in HC_SETS],
            "kv": [rm["kv I"], None, rm["kv III"]],
        }
    thesis_hc = shared.THESIS_TABLES["rmse_hc_kv"]
    return {
        "tables_7_6_7_8_7_10": {
            "computed": hc,
            "thesis": {m: thesis_hc[m] for m in HC_MATERIALS},
            "columns": list(HC_SETS),
            "unit": "%",
            "note": "RMSE% after 0.2 s of contact (footnote 3); KV has no set II",
        },
        "final_estimates": {
            m: {"truth": result["hc"][m]["truth"], **result["hc"][m]["final"]}
            for m in HC_MATERIALS
        },
        "convergence_7_6": {
            m: {
                "agreement_footnote_4": result["hc"][m]["agreement"],
                "settling_to_final": result["hc"][m]["settling"],
            }
            for m in HC_MATERIALS
        },
    }


# --------------------------------------------------------------------------- claims


def _hc_tables(d):
    t = d.tabs["tables_7_6_7_8_7_10"]
    return t["computed"], t["thesis"]


def _single_stage_insensitive(d):
    hc, hc_th = _hc_tables(d)
    spread = {m: _spread(hc[m]["single"]) for m in HC_MATERIALS}
    spread_th = {m: _spread(hc_th[m]["single"]) for m in HC_MATERIALS}
    final_spread = max(
        _spread([d.result["hc"][m]["final"][f"single {s}"][i] for s in HC_SETS])
        for m in HC_MATERIALS
        for i in range(3)
    )
    table_text = "; ".join(
        f"{m}: single {shared.format_row(hc[m]['single'], 4)}, double "
        f"{shared.format_row(hc[m]['double'])}, KV {shared.format_row(hc[m]['kv'])}"
        for m in HC_MATERIALS
    )
    return Measured(
        max(spread.values()),
        "Largest relative spread (max − min)/mean of the single-stage RMSE% over "
        "the initial sets I–III, over the three materials (thesis: "
        + ", ".join(f"{m} {v:.4f}" for m, v in spread_th.items())
        + "; here "
        + ", ".join(f"{m} {v:.2e}" for m, v in spread.items())
        + f"). The final estimates "
        f"(Kc, Bc, n after {d.cfg.hc_duration:g} s) of the three sets differ by at "
        f"most {final_spread:.2e} relative. Recomputed tables (%): {table_text}.",
        thesis=max(spread_th.values()),
    )


def _double_stage_sensitive(d):
    hc, hc_th = _hc_tables(d)
    dspread = {m: _spread(hc[m]["double"]) for m in HC_MATERIALS}
    dspread_th = {m: _spread(hc_th[m]["double"]) for m in HC_MATERIALS}
    return Measured(
        min(dspread.values()),
        "Smallest relative spread (max − min)/mean of the double-stage RMSE% over "
        "the initial sets, over the materials: 'substantially' sensitive means > "
        "10 % (the thesis's tables: "
        + ", ".join(f"{m} {v:.2f}" for m, v in dspread_th.items())
        + "; here "
        + ", ".join(f"{m} {v:.2f}" for m, v in dspread.items())
        + "). Sets "
        "I and II (Kc0 = 0.1) drive the double stage to a wrong solution with n̂ "
        "< 0 (final estimates in results), Set III stays near its start.",
    )


def _rmse_single_lt_double(d):
    hc, hc_th = _hc_tables(d)
    cells = [(m, j) for m in HC_MATERIALS for j in range(3)]
    ours = sum(hc[m]["single"][j] < hc[m]["double"][j] for m, j in cells)
    theirs = sum(hc_th[m]["single"][j] < hc_th[m]["double"][j] for m, j in cells)
    exceptions = [
        f"{m} set {HC_SETS[j]} ({hc_th[m]['double'][j]} < {hc_th[m]['single'][j]})"
        for m, j in cells
        if not hc_th[m]["single"][j] < hc_th[m]["double"][j]
    ]
    return Measured(
        ours,
        f"(material, initial set) cells, of {len(cells)}, where the single stage "
        "predicts the force better (lower RMSE%) than the double stage. The "
        "thesis's text says it does ('outperforms ... force prediction error'), "
        f"but its own tables have {theirs} of {len(cells)}: the exception is "
        + ", ".join(exceptions)
        + ". Our count is compared with the tables' "
        f"{theirs} as a lower bound.",
        thesis=theirs,
    )


def _rmse_hc_lt_kv(d):
    hc, hc_th = _hc_tables(d)
    kv_cells = [(m, j) for m in HC_MATERIALS for j in (0, 2)]
    ours = sum(hc[m]["single"][j] < hc[m]["kv"][j] for m, j in kv_cells)
    theirs = sum(hc_th[m]["single"][j] < hc_th[m]["kv"][j] for m, j in kv_cells)
    return Measured(
        ours,
        f"(material, set I or III) cells, of {len(kv_cells)}, where the "
        "single-stage HC model has a lower RMSE% than the KV model identified "
        "from the same data and initial-set strategy. Sponge: HC "
        + shared.format_row(hc["sponge"]["single"], 4)
        + " vs KV "
        + shared.format_row(hc["sponge"]["kv"], 4)
        + " %: the smallest margin is expected there, where (7.35) fails and "
        "biases the HC estimate.",
        thesis=theirs,
    )


def _single_faster_than_double(d):
    agree = {m: d.result["hc"][m]["agreement"] for m in HC_MATERIALS}
    faster = sum(
        agree[m]["single"]
        < (math.inf if math.isnan(agree[m]["double"]) else agree[m]["double"])
        for m in HC_MATERIALS
    )
    return Measured(
        faster,
        "Materials where the single stage's estimates for all initial sets come "
        "within 5 % of each other (footnote 4) sooner than the double stage's "
        "(never = ∞). Footnote-4 times (s after contact): "
        + "; ".join(
            f"{m}: single {agree[m]['single']:.3g}, double "
            f"{agree[m]['double']:.3g}, KV {agree[m]['kv']:.3g}"
            for m in HC_MATERIALS
        )
        + " (nan: not within the run). The thesis also finds the single stage "
        "faster than KV for the ball ('the convergence time is shorter for the "
        "single-stage method'); here single < KV in "
        + str(sum(agree[m]["single"] < agree[m]["kv"] for m in HC_MATERIALS))
        + " of 3.",
    )


def _single_stage_repeatable(d):
    rep_spread = 0.0
    for m in HC_MATERIALS:
        rows = [d.result["hc"][m]["at"]["single I"]] + [
            r["at"]["single I"] for r in d.result["repetitions"][m]
        ]
        for i in range(3):
            rep_spread = max(rep_spread, _spread([row[i] for row in rows]))
    return Measured(
        rep_spread,
        "Largest relative spread of the single-stage Set-I estimates (Kc, Bc, n) "
        f"over {1 + len(d.cfg.repetition_seeds)} noise seeds ('three repetitions of "
        f"the real-time experiment'), at t = {d.cfg.repetition_duration:g} s, over "
        "the three materials; the thesis shows agreement (ball, sponge) and "
        "'differences' for the PVC without a number, so the bound is footnote 4's "
        "5 %.",
        thesis=d.cfg.agreement_tolerance,
    )


def _validity_rubber_ball(d):
    val = d.result["hc"]["rubber_ball"]["validity"]
    return Measured(
        val["last_violation_s"],
        "Time after contact of the last sample violating (7.35), |ẋ| < 0.1 "
        "K̂c/B̂c with the online estimates (thesis: valid 'after approximately 90 "
        "ms'); tolerance: a transient under 0.5 s counts as agreeing. Fraction "
        f"valid: {val['fraction_valid']:.4f}; final 0.1 K̂c/B̂c = "
        f"{val['final_threshold']:.3f} m/s vs max |ẋ| = "
        f"{val['max_speed']:.3f} m/s.",
        thesis=d.th["text"]["validity_ball_s"],
    )


def _validity_sponge(d):
    sp = d.result["hc"]["sponge"]["validity"]
    sponge_truth = d.result["hc"]["sponge"]["truth"]
    sponge_final = d.result["hc"]["sponge"]["final"]["single I"]
    command = ProbeTrajectoryConfig.three_sines()
    command_speed = float(
        np.dot(np.abs(command.amplitudes), np.abs(command.frequencies))
    )
    return Measured(
        sp["fraction_valid_after_5s"],
        f"Fraction of in-contact samples after {d.cfg.sponge_validity_after:g} s of "
        "contact satisfying (7.35) for the sponge (thesis: violated for the first "
        "5 s, then met 'with a small margin'). The violation part agrees: "
        f"{sp['fraction_violated_first_5s']:.3f} of the first 5 s violates it. "
        f"After that it still fails: 0.1 K̂c/B̂c → {sp['final_threshold']:.4f} m/s "
        f"(our sponge has Bc = {sponge_truth[1] / sponge_truth[0]:g} Kc, as the "
        "thesis's 'about 10 times') while the §7.5.5 command reaches "
        f"{1e3 * command_speed:.1f} mm/s and our probe tracks it (max measured "
        f"|ẋ| {sp['max_speed']:.3f} m/s). The thesis is itself in tension here: "
        "its fig. 7.23 shows |ẋ| ≤ 20 mm/s, so its probe did not follow the "
        "command in the sponge, and with Bc ≈ 10 Kc the threshold 0.1 Kc/Bc ≈ 10 "
        "mm/s is below that. The bias shows in the estimates (B̂c/Bc = "
        f"{sponge_final[1] / sponge_truth[1]:.2f}, K̂c/Kc = "
        f"{sponge_final[0] / sponge_truth[0]:.2f}; velocity noise adds to it) and "
        "in the small HC-over-KV margin.",
    )


def _validity_pvc(d):
    pv = d.result["hc"]["pvc"]["validity"]
    return Measured(
        pv["fraction_valid_after_0.3s"],
        "Fraction of in-contact samples after 0.3 s of contact satisfying (7.35) "
        "for the PVC (thesis: valid after ≈ 300 ms, 'violated for a few samples "
        f"at t = 8.7 s'): {pv['violations_after_0.3s']} violating samples, the "
        f"final threshold 0.1 K̂c/B̂c = {pv['final_threshold']:.4f} m/s being just "
        "above the typical speed (Bc/Kc = 2 in our PVC, marginal as the "
        "thesis's).",
    )


def _one_sine_slower(d):
    one, two = d.result["sines"]["one_sine"], d.result["sines"]["two_sines"]
    t_one, t_two = one["settling"]["single"], two["settling"]["single"]
    return Measured(
        t_one / t_two,
        "Settling time (every single-stage estimate of every initial set within 5 "
        "% of its run's final value) with one sine over that with two sines, "
        f"rubber ball: {t_one:.3g} s / {t_two:.3g} s (footnote-4 agreement times "
        f"{one['agreement']['single']:.3g} / {two['agreement']['single']:.3g} s; "
        f"KV settling {one['settling']['kv']:.3g} / {two['settling']['kv']:.3g} "
        "s). The thesis's one-sine run needs ≈ 500 s.",
    )


def _one_sine_convergence_time(d):
    one, two = d.result["sines"]["one_sine"], d.result["sines"]["two_sines"]
    return Measured(
        one["settling"]["single"],
        "Single-stage settling time with the one-sine command (run of "
        f"{d.cfg.one_sine_duration:g} s; the time is measured against the run's "
        "final value, so it is meaningful only well below the run length). The "
        "thesis: 'the parameters still converge but at a substantially slower "
        "rate, i.e. after ∼ 500 s'; tolerance ±50 % ('∼'). Here the one-sine data "
        "identify all three parameters within seconds: with φ = [1, ẋ, ln x], one "
        "sinusoid already excites three independent regressors (a constant, ẋ ∝ "
        "cos ωt and ln x ≈ ln x0 + (a/x0) sin ωt + harmonics), so the rule of "
        "thumb 'two sines for three parameters' does not apply to this "
        "regression; the one-sine estimate of Bc is lower "
        f"({one['final']['single I'][1]:.0f} vs {two['final']['single I'][1]:.0f} "
        "N·s/m^(n+1) with two sines; truth 1000) because the encoder-noise "
        "velocity weighs more at the lower speed (errors-in-variables "
        "attenuation).",
        thesis=d.th["text"]["one_sine_convergence_s"],
    )


def _sprls_tracks_inclusion(d):
    pal = d.result["palpation"]
    return Measured(
        pal["tracked"],
        f"Palpation zones after the first switch (of {pal['n_zones']} full 5 s "
        f"zones) in which the SP single stage (β = {d.cfg.palpation_beta:g}, γ = "
        f"{d.cfg.palpation_gamma:g}, λ reset to 0.99) predicts within RMSE% ≤ "
        f"{d.cfg.tracking_level:g} % over the zone's last {d.cfg.tracking_window:g} s "
        "while plain EWRLS does not (RMSE% per zone, EWRLS/SP: "
        + ", ".join(f"{z['EWRLS']:.3g}/{z['SP']:.3g}" for z in pal["zones"])
        + " %). The thesis: "
        "EWRLS ≈ 0.5 N after the first switch, SP ≈ 0.05 N (on ≈ 1–4 N here).",
        thesis=pal["n_zones"],
    )


def _kv_negative_force(d):
    neg = d.result["negative_force"]
    return Measured(
        neg["min_kv_force"],
        "Smallest force predicted by the identified KV model (K = "
        f"{neg['kv'][0]:.0f} N/m, B = {neg['kv'][1]:.2f} N·s/m) on the measured "
        "(x, ẋ) with x > 0, second half of a rubber-ball run that reaches the "
        f"surface at up to {neg['max_speed']:.2f} m/s "
        f"({100 * neg['fraction_kv_negative']:.2f} % of those samples negative): "
        "the KV model pulls during the rebound. The HC model identified from the "
        f"same data never does (min {neg['min_hc_force']:.3f} N).",
    )


# thesis None: the measure supplies it (from the printed tables or text, or the config)
CLAIMS = (
    ClaimSpec(
        "ch7.single_stage_insensitive_to_initial_values",
        "Tables 7.6, 7.8, 7.10; §7.6.1–7.6.3",
        thesis=None,
        unit="",
        tolerance=0.0,
        relation="le",
        measure=_single_stage_insensitive,
    ),
    ClaimSpec(
        "ch7.double_stage_sensitive",
        "Tables 7.6, 7.8, 7.10; §7.6.1–7.6.3",
        thesis=0.1,
        unit="",
        tolerance=0.0,
        relation="gt",
        measure=_double_stage_sensitive,
    ),
    ClaimSpec(
        "ch7.rmse_single_lt_double",
        "Tables 7.6, 7.8, 7.10; §7.6.1–7.6.3",
        thesis=None,
        unit="cells",
        tolerance=0,
        relation="ge",
        measure=_rmse_single_lt_double,
    ),
    ClaimSpec(
        "ch7.rmse_hc_lt_kv",
        "Tables 7.6, 7.8, 7.10; §7.7",
        thesis=None,
        unit="cells",
        tolerance=0,
        relation="approx",
        measure=_rmse_hc_lt_kv,
    ),
    ClaimSpec(
        "ch7.single_stage_converges_faster_than_double",
        "§7.6.1–7.6.3, footnote 4",
        thesis=3,
        unit="materials",
        tolerance=0,
        relation="approx",
        measure=_single_faster_than_double,
    ),
    ClaimSpec(
        "ch7.single_stage_repeatable",
        "figs. 7.16, 7.22, 7.25",
        thesis=None,
        unit="",
        tolerance=0.0,
        relation="lt",
        measure=_single_stage_repeatable,
    ),
    ClaimSpec(
        "ch7.validity_rubber_ball",
        "§7.6.1, fig. 7.17, eq. (7.35)",
        thesis=None,
        unit="s",
        tolerance=0.41,
        relation="le",
        measure=_validity_rubber_ball,
    ),
    ClaimSpec(
        "ch7.validity_sponge_after_5s",
        "§7.6.2, fig. 7.23, eq. (7.35)",
        thesis=1.0,
        unit="",
        tolerance=0.01,
        relation="approx",
        measure=_validity_sponge,
    ),
    ClaimSpec(
        "ch7.validity_pvc",
        "§7.6.3, fig. 7.26, eq. (7.35)",
        thesis=0.99,
        unit="",
        tolerance=0.0,
        relation="ge",
        measure=_validity_pvc,
    ),
    ClaimSpec(
        "ch7.one_sine_converges_slower",
        "§7.6.4, figs. 7.28–7.29",
        thesis=1.0,
        unit="",
        tolerance=0.0,
        relation="gt",
        measure=_one_sine_slower,
    ),
    ClaimSpec(
        "ch7.one_sine_convergence_time",
        "§7.6.4, fig. 7.28",
        thesis=None,
        unit="s",
        tolerance=250.0,
        relation="approx",
        measure=_one_sine_convergence_time,
    ),
    ClaimSpec(
        "ch7.sprls_tracks_inclusion",
        "§7.6.5, fig. 7.30",
        thesis=None,
        unit="zones",
        tolerance=0,
        relation="approx",
        measure=_sprls_tracks_inclusion,
    ),
    ClaimSpec(
        "ch7.kv_negative_force",
        "§7.6.1, fig. 7.21",
        thesis=0.0,
        unit="N",
        tolerance=0.0,
        relation="lt",
        measure=_kv_negative_force,
    ),
)
"""The §7.5–7.6 claims, one :class:`~teleop_drake.claim_table.ClaimSpec` each."""


def claims(result, tabs=None):
    """The §7.5–7.6 claims: :data:`CLAIMS` evaluated on ``result``.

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

_SET_INDEX = {"I": 0, "II": 1, "III": 2}
_TITLES = {
    "rubber_ball": "rubber ball",
    "sponge": "sponge",
    "pvc": "PVC phantom",
}
_HC_FIGURES = {
    "rubber_ball": ("7.16", "7.17", "7.19"),
    "sponge": ("7.22", "7.23", "7.24"),
    "pvc": ("7.25", "7.26", "7.27"),
}


def _material_figures(result, writer):
    names = ("Kc (N/mⁿ)", "Bc (N·s/m^(n+1))", "exponent n")
    for material, (f_rep, f_val, f_methods) in _HC_FIGURES.items():
        data = result["hc"][material]
        truth = data["truth"]
        trace = data["trace"]
        # repetitions (figs. 7.16, 7.22, 7.25)
        fig, axs = plotting.subplots(1, 3, columns=2, height=2.4)
        runs = [("seed 0", trace)] + [
            (f"seed {s}", r["trace"])
            for s, r in zip(
                result["cfg"].repetition_seeds,
                result["repetitions"][material],
                strict=True,
            )
        ]
        for k, (label, tr) in enumerate(runs):
            for i in range(3):
                axs[i].plot(
                    tr["t"],
                    tr["params"]["single I"][:, i],
                    lw=0.8,
                    label=label,
                    **plotting.series(k),
                )
        for i in range(3):
            axs[i].axhline(truth[i], label="simulated material", **shared.TRUTH_STYLE)
            axs[i].set_title(names[i])
            axs[i].set_xlabel(plotting.axis_label("time", "s"))
            axs[i].set_ylim(
                *shared.axis_limits(tr["params"]["single I"][:, i], truth[i])
            )
        plotting.legend_outside(fig, where="below", ncols=len(runs) + 1)
        writer.save(
            fig,
            f"fig{f_rep.replace('.', '_')}_{material}_repetitions.png",
            f"Fig. {f_rep}: {_TITLES[material]}, single-stage HC estimates with Set I "
            f"for noise seeds {', '.join(lab.split()[1] for lab, _ in runs)} over "
            f"{plotting.format_range(trace['t'], 's')} (wide grey: the simulated "
            "material).",
        )
        # validity (figs. 7.17, 7.23, 7.26)
        fig, axs = plotting.subplots(
            1, 2, columns=2, height=2.4, gridspec_kw={"width_ratios": [3, 1]}
        )
        p = trace["params"]["single I"]
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(p[:, 1] != 0, 0.1 * p[:, 0] / p[:, 1], np.nan)
        contact = trace["x"] > 0
        for ax in axs:
            ax.plot(
                trace["t"][contact],
                np.abs(trace["v"][contact]),
                lw=0.4,
                label="|ẋ|",
                **plotting.series(0),
            )
            ax.plot(
                trace["t"][contact],
                bound[contact],
                lw=1.0,
                label="0.1 K̂c/B̂c",
                **plotting.series(1),
            )
            ax.set_xlabel(plotting.axis_label("time", "s"))
            ax.set_ylim(0, 2.5 * max(np.nanmax(np.abs(trace["v"][contact])), 1e-3))
        onset = data["onset"]
        axs[1].set_xlim(onset - 0.1, onset + 1.0)
        axs[0].set_ylabel(plotting.axis_label("speed", "m/s"))
        plotting.legend_outside(axs[1], where="right")
        axs[0].set_title(
            "(7.35) with the online estimates: valid in "
            f"{100 * data['validity']['fraction_valid']:.1f} % of the contact"
        )
        writer.save(
            fig,
            f"fig{f_val.replace('.', '_')}_{material}_validity.png",
            f"Fig. {f_val}: {_TITLES[material]}, validity condition (7.35) of the "
            "single stage, |ẋ| vs 0.1 K̂c/B̂c (Set I) in contact, "
            f"{plotting.format_range(trace['t'][contact], 's')} (left), and "
            f"{plotting.format_range([onset - 0.1, onset + 1.0], 's')} around the "
            "contact onset (right).",
        )
        # methods × sets (figs. 7.19, 7.24, 7.27)
        fig, axs = plotting.subplots(3, 4, columns=2, height=6.0, sharex=True)
        for row, (method, label) in enumerate(
            (
                ("single", "HC single stage"),
                ("double", "HC double stage"),
                ("kv", "KV (EWRLS)"),
            )
        ):
            sets = HC_SETS if method != "kv" else ("I", "III")
            for s in sets:
                name = f"{method} {s}"
                if name not in trace["params"]:
                    continue
                pr = trace["params"][name]
                for i in range(pr.shape[1]):
                    axs[row, i].plot(
                        trace["t"],
                        pr[:, i],
                        lw=0.8,
                        label=f"set {s}",
                        **plotting.series(_SET_INDEX[s]),
                    )
                axs[row, 3].plot(
                    trace["t"],
                    trace["error"][name],
                    lw=0.4,
                    **plotting.series(_SET_INDEX[s]),
                )
            columns = names if method != "kv" else ("K (N/m)", "B (N·s/m)")
            for i, title in enumerate(columns):
                if row == 0 or method == "kv":
                    axs[row, i].set_title(title)
                ref = [
                    trace["params"][f"{method} {s}"][:, i]
                    for s in sets
                    if f"{method} {s}" in trace["params"]
                ]
                axs[row, i].set_ylim(
                    *shared.axis_limits(
                        np.concatenate(ref), truth[i] if method != "kv" else None
                    )
                )
                if method != "kv":
                    axs[row, i].axhline(
                        truth[i], label="simulated material", **shared.TRUTH_STYLE
                    )
            if method == "kv":
                axs[row, 2].axis("off")
            axs[row, 3].set_ylim(-2, 2)
            axs[row, 0].set_ylabel(label)
        axs[0, 3].set_title("force prediction error (N)")
        for ax in axs[-1]:
            ax.set_xlabel(plotting.axis_label("time", "s"))
        plotting.legend_outside(fig, where="below", ncols=4)
        rm = data["rmse"]
        fig.suptitle(
            f"{_TITLES[material]}: RMSE% single "
            f"{shared.format_row([rm[f'single {s}'] for s in HC_SETS])}, double "
            f"{shared.format_row([rm[f'double {s}'] for s in HC_SETS])}, KV "
            f"{shared.format_row([rm['kv I'], rm['kv III']])}",
            fontsize=plotting.TITLE_SIZE,
        )
        writer.save(
            fig,
            f"fig{f_methods.replace('.', '_')}_{material}_methods.png",
            f"Fig. {f_methods}: {_TITLES[material]}, estimates and force prediction "
            "errors of the HC single stage, HC double stage and KV model for the "
            "initial sets of the thesis's table (KV: sets I and III), all on one "
            f"simulated data set, {plotting.format_range(trace['t'], 's')} (wide "
            "grey: the simulated material).",
        )


def _other_figures(result, writer):
    neg = result["negative_force"]["trace"]
    fig, axs = plotting.subplots(1, 2, columns=2, height=2.6)
    axs[0].plot(
        result["negative_force"]["trace"]["t_all"],
        1e3 * result["negative_force"]["trace"]["x_all"],
        "k",
        lw=0.5,
    )
    axs[0].set_xlabel(plotting.axis_label("time", "s"))
    axs[0].set_ylabel(plotting.axis_label("penetration", "mm"))
    for label, key, marker, color in (
        ("measured", "F", ".", "0.5"),
        ("KV model", "kv", "x", plotting.COLORS[1]),
        ("HC model", "hc", "+", plotting.COLORS[0]),
    ):
        axs[1].plot(
            1e3 * neg["x"],
            neg[key],
            marker,
            ms=1.5,
            color=color,
            label=label,
            ls="none",
        )
    axs[1].axhline(0, color="k", lw=0.6)
    axs[1].set_xlabel(plotting.axis_label("penetration x", "mm"))
    axs[1].set_ylabel(plotting.axis_label("force", "N"))
    plotting.legend_outside(axs[1], where="right", markerscale=4)
    writer.save(
        fig,
        "fig7_21_negative_force.png",
        "Fig. 7.21: rubber ball with a fast profile reaching the surface — "
        "penetration (left) and force–position hysteresis (right): measured, and the "
        "identified KV and HC models on the measured (x, ẋ); the KV model predicts "
        f"down to {result['negative_force']['min_kv_force']:.3f} N.",
    )
    fig, axs = plotting.subplots(2, 3, columns=2, height=4.0, sharex=True)
    for k, (label, key) in enumerate(
        (("2 sine components", "two_sines"), ("1 sine component", "one_sine"))
    ):
        tr = result["sines"][key]["trace"]
        for i in range(3):
            axs[0, i].plot(
                tr["t"],
                tr["params"]["single I"][:, i],
                lw=0.8,
                label=label,
                **plotting.series(k),
            )
        for i in range(2):
            axs[1, i].plot(
                tr["t"],
                tr["params"]["kv I"][:, i],
                lw=0.8,
                label=label,
                **plotting.series(k),
            )
    truth = result["sines"]["two_sines"]["truth"]
    for i, title in enumerate(("Kc", "Bc", "n")):
        axs[0, i].set_title(f"HC single stage (set I): {title}")
        axs[0, i].axhline(truth[i], label="simulated material", **shared.TRUTH_STYLE)
        axs[0, i].set_ylim(
            *shared.axis_limits(
                np.concatenate(
                    [
                        result["sines"][k]["trace"]["params"]["single I"][:, i]
                        for k in ("one_sine", "two_sines")
                    ]
                ),
                truth[i],
            )
        )
    for i, title in enumerate(("K (N/m)", "B (N·s/m)")):
        axs[1, i].set_title(f"KV (set I): {title}")
        axs[1, i].set_ylim(
            *shared.axis_limits(
                np.concatenate(
                    [
                        result["sines"][k]["trace"]["params"]["kv I"][:, i]
                        for k in ("one_sine", "two_sines")
                    ]
                )
            )
        )
    axs[1, 2].axis("off")
    axs[0, 2].xaxis.set_tick_params(labelbottom=True)
    for ax in (axs[1, 0], axs[1, 1], axs[0, 2]):
        ax.set_xlabel(plotting.axis_label("time", "s"))
    plotting.legend_outside(axs[1, 2], handles=axs[0, 0].get_lines(), where="right")
    writer.save(
        fig,
        "fig7_28_29_sines.png",
        "Figs. 7.28–7.29: rubber ball, HC single-stage (top; Kc in N/mⁿ, Bc in "
        "N·s/m^(n+1)) and KV (bottom) estimates with one and two sinusoidal "
        "components in the command (wide grey: the simulated material).",
    )
    pal = result["palpation"]["trace"]
    fig, axs = plotting.subplots(3, 4, columns=2, height=5.6)
    for row, key in enumerate(("EWRLS", "SP")):
        p = pal["params"][key]
        for i, title in enumerate(("Kc", "Bc", "n")):
            axs[row, i].plot(pal["t"], p[:, i], lw=0.8, **plotting.series(0))
            axs[row, i].set_title(f"({'ab'[row]}) {key}: {title}")
            axs[row, i].set_ylim(*shared.axis_limits(p[:, i]))
            for mat in result["palpation"]["materials"]:
                axs[row, i].axhline(
                    mat[("stiffness", "damping", "exponent")[i]], **shared.TRUTH_STYLE
                )
        axs[row, 3].plot(pal["t"], pal["error"][key], lw=0.4, **plotting.series(0))
        axs[row, 3].set_ylim(-2, 2)
        axs[row, 3].set_title(f"({'ab'[row]}) {key}: prediction error (N)")
    for a in axs[2]:
        a.remove()
    ax = fig.add_subplot(axs[0, 0].get_gridspec()[2, :])  # (c) across the page
    ax.plot(pal["t"], 1e3 * pal["x"], "k", lw=0.5)
    edges = np.arange(pal["first_switch"], pal["t"][-1], pal["switch_period"])
    for j, e in enumerate(edges):
        ax.axvline(e, color=plotting.COLORS[1], lw=0.6, ls="--")
        ax.text(
            e + 0.5 * pal["switch_period"],
            0.05,
            "21"[j % 2],
            ha="center",
            transform=ax.get_xaxis_transform(),
            clip_on=True,
        )
    ax.set_title("(c) zone 1: PVC, 2: PVC with inclusion")
    ax.set_ylabel(plotting.axis_label("penetration", "mm"))
    for a in axs[1]:
        a.set_xlabel(plotting.axis_label("time", "s"))
    ax.set_xlabel(plotting.axis_label("time", "s"))
    writer.save(
        fig,
        "fig7_30_palpation.png",
        "Fig. 7.30: palpation, PVC ↔ PVC with a hard inclusion every 5 s — single "
        "stage with EWRLS (a) and with the SP covariance kick (b); penetration and "
        f"zones (c), {plotting.format_range(pal['t'], 's')}. Kc in N/mⁿ, Bc in "
        "N·s/m^(n+1). Wide grey: the two simulated materials.",
    )


def figures(result, out_dir):
    """Draw the §7.6 figures (figs. 7.16–7.30) into ``out_dir``.

    Parameters
    ----------
    result : dict
        :func:`run`'s output (with traces).
    out_dir : path-like
        Folder of the PNGs.

    Returns
    -------
    list of (Path, str)
        The files with their captions.
    """
    writer = shared.figure_writer(out_dir)
    _material_figures(result, writer)
    _other_figures(result, writer)
    return writer.figures


# --------------------------------------------------------------------------- entry


def reproduce(out_dir, *, quick=False, progress=print):
    """Run §7.5–7.6 alone: simulate, recompute the tables, check claims, draw figures.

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
        Claims, figures and ``results``: ``config``, ``tables`` (Tables 7.6,
        7.8, 7.10 next to the thesis's, final estimates, convergence times),
        the per-data-set statistics ``hc``, ``repetitions``, ``sines``,
        ``palpation``, ``negative_force``, the ``in_loop`` check,
        ``task_seconds`` and ``seconds``.
    """
    cfg = shared.quick_config() if quick else shared.Ch7Config()
    start = time.perf_counter()
    result = run(cfg, progress=progress)
    tabs = tables(result)
    found = claims(result, tabs)
    progress("§7.6 figures")
    t_fig = time.perf_counter()
    figs = figures(result, out_dir)
    results = {
        "config": asdict(cfg),
        "tables": tabs,
        **{
            key: shared.without_traces(result[key])
            for key in ("hc", "repetitions", "sines", "palpation", "negative_force")
        },
        "in_loop": result["in_loop"],
        "task_seconds": result["task_seconds"],
        "seconds": {
            "simulation_and_estimation": result["seconds"],
            "figures": time.perf_counter() - t_fig,
            "total": time.perf_counter() - start,
        },
    }
    return ExperimentOutput(claims=found, figures=figs, results=results)


def main(argv=None):
    """Run alone: ``python experiments/ch7_hunt_crossley.py --out DIR``.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (``--out DIR``, ``--quick``).
    """
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch7_hunt_crossley", argv)


if __name__ == "__main__":
    main()
