"""Chapter 5: the delay-robust four-channel controller vs the wave-variable benchmark.

Frequency domain: :mod:`ch5_delay_frequency` (figs. 5.2–5.5, eqs. (5.17)–(5.29)).
Time domain (this module), simulated in Drake: the §5.7 experiments with the
non-ideal proposed controller (5.23) and the Anderson–Spong benchmark
(5.26)–(5.28) on the Twin-Pantograph model (5.24)–(5.25), 1 kHz, for
Td = 0.001, 0.1, 1, 5 s:

* free motion: the operator moves the master ±25 mm at ≈ 0.5 Hz (figs. 5.7,
  5.8), position tracking RMSE% (table 5.1);
* intermittent contact with a rigid wall 18 mm away at ≈ 0.25 Hz (figs. 5.9,
  5.10), force tracking RMSE% in contact (table 5.2).

How the simulation differs from the hardware: the operator is a linear
hand impedance (0.5 kg, 5 N·s/m, 200 N/m) tracking the intended motion, not a
person; the plant is the linear mass–damper model (5.24) without friction,
backlash or sensor noise; derivatives and forces pass through 2 ms filters;
the "steel" wall is a Kelvin–Voigt contact of 1e4 N/m and 50 N·s/m — the
stiffest the proposed controller stays stable against at Td = 1 ms in
simulation (1e5 N/m diverges), standing for the steel surface plus the
compliance of the pantograph and force sensor.

Closed-loop roots (beyond the thesis): the rightmost characteristic roots of
(5.23) with the operator, continuous with ideal derivatives and an exact delay,
and the critical delay (:func:`~teleop_drake.twoport.closed_loop_roots`,
:func:`~teleop_drake.twoport.critical_delay`); and, for runs released from a
1 mm master offset with no intent, the growth rate σ and frequency ω fitted
to the Drake simulation against the predicted sampled-data root of the same
filtered realisation.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from teleop_drake.experiments import ch5_delay_frequency as freq

from teleop_drake.claims import make_claim
from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    IntentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)
from teleop_drake.estimation import rmse_percent
from teleop_drake.montecarlo_pool import parallel_map
from teleop_drake.plotting import (
    axis_label,
    format_range,
    legend_outside,
    series,
    subplots,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.twoport import (
    TransferFunction,
    closed_loop_roots,
    critical_delay,
    delay_robust_toc_nonideal,
    dominant_mode,
    four_channel_network,
    zin_min,
)

CONTROLLERS = {"proposed": "delay_robust_toc_nonideal", "benchmark": "wave_variable"}


@dataclass
class Ch5TimeConfig:
    """The §5.7 experiments (SI units).

    Attributes
    ----------
    delays : list of float
        One-way delays Td (s).
    duration, quick_duration : float
        Simulated time per run (s); the thesis records ≈ 50 s.
    free_intent, contact_intent : IntentConfig
        ±25 mm at 0.5 Hz (free motion), 0.25 Hz (contact), §5.7.2.
    wall : EnvironmentConfig
        Rigid wall 18 mm from the start (§5.7.2), see the module docstring.
    contact_threshold : float
        Environment force (N) above which a sample counts as in contact.
    divergence_limit : float
        |position| (m) at which a run is declared unstable: 6× the ±25 mm
        motion, so a growing oscillation is caught within the run.
    """

    delays: list = field(default_factory=lambda: [0.001, 0.1, 1.0, 5.0])
    duration: float = 50.0
    quick_duration: float = 12.0
    free_intent: IntentConfig = field(default_factory=lambda: IntentConfig(0.025, 0.5))
    contact_intent: IntentConfig = field(
        default_factory=lambda: IntentConfig(0.025, 0.25)
    )
    wall: EnvironmentConfig = field(
        default_factory=lambda: EnvironmentConfig(
            kind="kelvin_voigt", stiffness=1e4, damping=50.0, wall_position=0.018
        )
    )
    contact_threshold: float = 0.05
    divergence_limit: float = 0.15


def apparent_impedance(t, v, force, omega, periods=4):
    """``F(jω)/V(jω)`` at the excitation ``omega`` (rad/s) over the last whole ``periods``.

    Lock-in demodulation; with a single-sine intent a least-squares mass/
    spring fit is ill-posed (``a = -ω² x``), but the complex impedance at ω
    is not. Its ``Im/ω`` is the apparent mass of (5.22) minus ``k/ω²``.
    """
    span = periods * 2 * np.pi / omega
    keep = t > t[-1] - span + 1e-12  # half-open: whole periods exactly
    ph = np.exp(-1j * omega * t[keep])
    return complex(np.sum(force[keep] * ph) / np.sum(v[keep] * ph))


def config(scenario, controller, delay, cfg):
    """The teleoperation configuration of one run."""
    intent = cfg.free_intent if scenario == "free" else cfg.contact_intent
    env = EnvironmentConfig() if scenario == "free" else cfg.wall
    return TeleoperationConfig(
        architecture=CONTROLLERS[controller],
        delay=delay,
        intent=intent,
        environment=env,
    )


def _simulate_run(job):
    """One run of :func:`run`: ``job = (scenario, controller, Td, cfg, duration)`` → metrics."""
    scenario, controller, td, cfg, duration = job
    tcfg = config(scenario, controller, td, cfg)
    diagram, handles = MakeTeleoperationDiagram(tcfg, duration=duration)
    res = simulate(diagram, handles, duration, divergence_limit=cfg.divergence_limit)
    xm, vm, fh = res.master
    xs = res.slave[0]
    fe = -res.environment_force
    out = {
        "status": res.status,
        "message": res.message,
        "t_end": float(res.t[-1]),
        "fh_peak": float(np.max(np.abs(fh))),
        "fh_rms": float(np.sqrt(np.mean(fh**2))),
    }
    if res.status == "completed":
        if scenario == "free":
            out["rmse"] = rmse_percent(xm, xs, tcfg.time_step, exclude_sec=0.0)
            w0 = 2 * np.pi * cfg.free_intent.frequency_hz
            out["impedance"] = apparent_impedance(res.t, vm, fh, w0)
            out["impedance_model"] = (
                complex(zin_min(four_channel_network([w0], handles.architecture))[0])
                if handles.architecture
                else None
            )
        else:
            c = fe > cfg.contact_threshold
            out["rmse"] = (
                rmse_percent(fe, fh, tcfg.time_step, c, exclude_sec=0.0)
                if c.any()
                else float("nan")
            )
            out["fe_peak"] = float(fe.max())
    stride = max(1, res.t.size // 2000)
    out["trace"] = {
        "t": res.t[::stride],
        "xm": xm[::stride],
        "xs": xs[::stride],
        "fh": fh[::stride],
        "fe": fe[::stride],
    }
    return out


def run(cfg, quick=False, progress=print):
    """Simulate every scenario × controller × delay; returns per-run metrics and traces.

    The runs are independent: they go through
    :func:`teleop_drake.montecarlo_pool.parallel_map` (the pool of ``reproduce --jobs``).
    """
    duration = cfg.quick_duration if quick else cfg.duration
    keys = [
        (scenario, controller, td)
        for scenario in ("free", "contact")
        for controller in CONTROLLERS
        for td in cfg.delays
    ]
    progress(
        f"{len(keys)} runs: free/contact × {', '.join(CONTROLLERS)} × Td = "
        f"{', '.join(f'{td:g}' for td in cfg.delays)} s"
    )
    outs = parallel_map(_simulate_run, [(*key, cfg, duration) for key in keys])
    return {
        "duration": duration,
        "delays": list(cfg.delays),
        "runs": dict(zip(keys, outs, strict=False)),
    }


def growth_cases(cfg, quick=False):
    """Released runs for the root cross-check: ``[(label, TeleoperationConfig, Ze, fit), ...]``.

    ``Ze`` is the environment impedance (N·s/m) of the linear analysis and
    ``fit = (duration, start, step, order)``: simulated s, fit window start s,
    fit sample step s, predictor order — long enough for the rightmost root
    to dominate the others (σ gaps of ≥ 0.03/s need tens of seconds).
    """
    wall = EnvironmentConfig(
        kind="linear", stiffness=cfg.wall.stiffness, damping=cfg.wall.damping
    )
    wall_z = TransferFunction([cfg.wall.damping, cfg.wall.stiffness], [1.0, 0.0])
    cases = [
        (
            "(5.23) free, Td = 0.1 s",
            TeleoperationConfig(delay=0.1, intent=None),
            0.0,
            (20.0, 5.0, 0.005, 8),
        ),
        (
            "position–position, wall, Td = 0.05 s",
            TeleoperationConfig(
                architecture="position_position",
                delay=0.05,
                intent=None,
                environment=wall,
            ),
            wall_z,
            (4.0, 1.0, 0.002, 8),
        ),
    ]
    if not quick:
        cases.append(
            (
                "(5.23) free, Td = 1 s",
                TeleoperationConfig(delay=1.0, intent=None),
                0.0,
                (60.0, 20.0, 0.05, 24),
            )
        )
    return cases


def _operator_impedance(op):
    return TransferFunction([op.mass, op.damping, op.stiffness], [1.0, 0.0])


def _growth_case(case):
    """One case of :func:`run_growth`."""
    label, tcfg, ze, (duration, start, step, order) = case
    diagram, handles = MakeTeleoperationDiagram(tcfg, duration=duration)
    res = simulate(
        diagram,
        handles,
        duration,
        initial_state={"master": [1e-3, 0.0]},
        divergence_limit=1e6,
    )
    keep = np.flatnonzero(res.t >= start)[:: round(step / tcfg.time_step)]
    fit = dominant_mode(
        res.t[keep], np.vstack([res.master[0], res.slave[0]])[:, keep], order=order
    )
    pred = closed_loop_roots(
        handles.architecture,
        _operator_impedance(tcfg.operator),
        ze,
        tcfg.delay,
        time_step=tcfg.time_step,
    )
    return {
        "case": label,
        "status": res.status,
        "predicted": pred.rightmost,
        "simulated": fit,
        "unstable": pred.unstable,
    }


def run_growth(cases, progress=print):
    """Predicted sampled-data root vs the dominant mode fitted to the Drake run, per case
    (the cases through :func:`~teleop_drake.montecarlo_pool.parallel_map`)."""
    progress("closed-loop roots: " + "; ".join(case[0] for case in cases))
    return parallel_map(_growth_case, cases)


def continuous_roots_523(cfg_t=None):
    """(5.23) on (5.24)–(5.25) with the default operator, free motion, ideal derivatives."""
    tcfg = cfg_t or TeleoperationConfig()
    T = TransferFunction
    arch = delay_robust_toc_nonideal(
        T.mass_damper(tcfg.master.mass, tcfg.master.damping),
        T.mass_damper(tcfg.slave.mass, tcfg.slave.damping),
        T.pd(*tcfg.cm_gains),
        T.pd(*tcfg.cs_gains),
    )
    zh = _operator_impedance(tcfg.operator)
    roots = {td: closed_loop_roots(arch, zh, 0.0, td) for td in (0.1, 1.0)}
    return roots, critical_delay(arch, zh, 0.0)


def root_claims(growth, roots, critical):
    """Claims of the closed-loop root analysis (beyond the thesis; issue 13's numbers)."""
    errs = [
        max(
            abs(g["simulated"].real / g["predicted"].real - 1),
            abs(g["simulated"].imag / g["predicted"].imag - 1),
        )
        for g in growth
    ]
    rows = "; ".join(
        f"{g['case']}: predicted σ = {g['predicted'].real:+.5f}/s, ω = {g['predicted'].imag:.5f} "
        f"rad/s ({g['unstable']} unstable roots), simulated σ = {g['simulated'].real:+.5f}/s, "
        f"ω = {g['simulated'].imag:.5f} rad/s"
        for g in growth
    )
    out = [
        make_claim(
            "ch5.sampled_root_predicts_simulated_growth",
            "beyond the thesis (issue 13), §5.7 setup",
            0.0,
            max(errs),
            "",
            0.005,
            "Largest relative difference (σ or ω) between the rightmost sampled-data root of the "
            "filtered realisation and the dominant mode fitted to the Drake run (released from a "
            "1 mm master offset, no intent). Tolerance 0.5 %, the issue's bound on ω (2 % on σ "
            f"is looser); the map is exact at the samples, RK3 at h = T is ~1e-8. {rows}.",
        )
    ]
    r1, r10 = roots[0.1].rightmost, roots[1.0].rightmost
    out.append(
        make_claim(
            "ch5.critical_delay_523",
            "beyond the thesis (issue 13), eqs. (5.23)–(5.25)",
            0.08,
            critical.delay,
            "s",
            0.005,
            "Smallest one-way delay with a closed-loop root on jω, (5.23) with the "
            "operator 0.5 s + 5 + 200/s, free motion, ideal derivatives "
            "(continuous, exact delay); issue 13 states ≈ 0.08 s (tolerance: its "
            f"last digit). Crossing at ω = {critical.frequency:.4f} rad/s. "
            f"Rightmost roots: Td = 0.1 s: {r1.real:+.4f} ± {r1.imag:.4f}j "
            f"({roots[0.1].unstable} unstable; issue: +0.28 ± 11.2j); Td = 1 s: "
            f"{r10.real:+.4f} ± {r10.imag:.4f}j ({roots[1.0].unstable} unstable; "
            "issue: +0.09 ± 7.6j).",
        )
    )
    return out


def _count_lower(r, scenario, delays):
    rows = []
    n = 0
    for td in delays:
        p, b = (
            r["runs"][(scenario, "proposed", td)],
            r["runs"][(scenario, "benchmark", td)],
        )
        if (
            p["status"] == "completed"
            and b["status"] == "completed"
            and p["rmse"] < b["rmse"]
        ):
            n += 1
        rows.append(
            f"Td = {td:g}: proposed {p.get('rmse', float('nan')):.2f} % ({p['status']}), "
            f"benchmark {b.get('rmse', float('nan')):.2f} % ({b['status']})"
        )
    return n, "; ".join(rows)


def claims(r):
    """Time-domain §5.7 claims."""
    out = []
    small = [td for td in r["delays"] if td <= 0.1]
    n, rows = _count_lower(r, "free", small)
    out.append(
        make_claim(
            "ch5.free_rmse_proposed_lt_benchmark",
            "§5.7.2, table 5.1, figs. 5.7–5.8",
            len(small),
            n,
            "",
            0,
            f"Delays (of {small}) at which the proposed controller's free-motion position RMSE% is "
            f"below the benchmark's, both runs stable: {rows}. Thesis (hardware): 16.13 vs 26.45 % "
            "(1 ms), 27.82 vs 37.98 % (0.1 s). A diverging run counts against the claim.",
        )
    )
    n, rows = _count_lower(r, "contact", small)
    out.append(
        make_claim(
            "ch5.contact_rmse_proposed_lt_benchmark",
            "§5.7.2, table 5.2, figs. 5.9–5.10",
            len(small),
            n,
            "",
            0,
            f"Delays (of {small}) at which the proposed controller's force RMSE% in "
            "contact (|Fh − Fe| relative to Fe, samples with Fe > 0.05 N) is below "
            f"the benchmark's: {rows}. Thesis (hardware): 22.12 vs 50.46 % (1 ms), "
            "31.02 vs 48.47 % (0.1 s).",
        )
    )
    at5 = [r["runs"][(s, c, 5.0)] for s in ("free", "contact") for c in CONTROLLERS]
    stable = sum(x["status"] == "completed" for x in at5)
    out.append(
        make_claim(
            "ch5.stable_at_5s",
            "§5.7.2, figs. 5.7–5.10",
            4,
            stable,
            "runs",
            0,
            "Runs at Td = 5 s (free/contact × proposed/benchmark) that stay bounded for the whole "
            f"{r['duration']:g} s: "
            + ", ".join(
                f"{s}/{c}: {r['runs'][(s, c, 5.0)]['status']}"
                for s in ("free", "contact")
                for c in CONTROLLERS
            )
            + ".",
        )
    )
    prop = {td: r["runs"][("free", "proposed", td)] for td in r["delays"]}
    ok = [td for td in r["delays"] if prop[td]["status"] == "completed"]
    w0 = 2 * np.pi * 0.5
    masses = ", ".join(
        f"Td = {td:g}: {prop[td]['impedance'].imag / w0:.4f} kg (two-port Zin,min: "
        f"{prop[td]['impedance_model'].imag / w0:.4f})"
        for td in ok
    )
    grows = (
        prop[max(ok)]["fh_peak"] / prop[min(ok)]["fh_peak"]
        if len(ok) > 1
        else float("nan")
    )
    thesis_ratio = 2.0 / 0.06  # "from 0.06 to 2 N" as Td goes 0.001 -> 5 s (§5.7.2)
    out.append(
        make_claim(
            "ch5.free_motion_force_grows_with_delay",
            "§5.7.2, eq. (5.22), fig. 5.7",
            thesis_ratio,
            grows,
            "",
            thesis_ratio / 2,
            "Tolerance: a factor 2 around the thesis's 2/0.06 (hardware vs a linear "
            "model; the thesis itself attributes the excess force to "
            f"nonlinearities). Peak operator force at Td = {max(ok):g} s over Td = "
            f"{min(ok):g} s (stable runs only), proposed controller, free motion: "
            + ", ".join(f"Td = {td:g}: {prop[td]['fh_peak']:.3f} N" for td in ok)
            + " (thesis: 0.06 → 2 N for 0.001 → 5 s). Apparent mass Im(F/V)/ω at 0.5 Hz, simulated "
            f"vs the filtered two-port's Zin,min: {masses}; (5.22) predicts ≈ Td + 0.0113 kg only "
            "while ωTd ≲ 0.5, i.e. Td ≲ 0.16 s at 0.5 Hz. At 1 and 5 s, λD = j tan(ωTd) is "
            "periodic in Td, so the force need not grow.",
        )
    )
    return out


def figures(r, out_dir):
    """Figs. 5.7–5.10 as PNG and the diagram graph; returns ``[(path, caption), ...]``."""
    import matplotlib

    matplotlib.use("Agg")

    out_dir = Path(out_dir)
    writer = FigureWriter(out_dir)
    for fig_no, scenario, controller in (
        ("5_07", "free", "proposed"),
        ("5_08", "free", "benchmark"),
        ("5_09", "contact", "proposed"),
        ("5_10", "contact", "benchmark"),
    ):
        fig, axs = subplots(
            2, len(r["delays"]), aspect=0.45, sharex="col", squeeze=False
        )
        for j, td in enumerate(r["delays"]):
            run_ = r["runs"][(scenario, controller, td)]
            tr = run_["trace"]
            axs[0, j].plot(tr["t"], 1e3 * tr["xm"], "k-", lw=0.8, label="master")
            axs[0, j].plot(
                tr["t"],
                1e3 * tr["xs"],
                color=series(1)["color"],
                ls="--",
                lw=0.8,
                label="slave",
            )
            axs[1, j].plot(tr["t"], tr["fh"], "k-", lw=0.8, label="Fh (operator)")
            if scenario == "contact":
                axs[1, j].plot(
                    tr["t"],
                    tr["fe"],
                    color=series(1)["color"],
                    ls="--",
                    lw=0.8,
                    label="Fe (environment)",
                )
            status = "" if run_["status"] == "completed" else f"\n{run_['message']}"
            axs[0, j].set_title(f"Td = {td:g} s{status}")
            axs[1, j].set_xlabel(axis_label("time", "s"))
        axs[0, 0].set_ylabel(axis_label("position", "mm"))
        axs[1, 0].set_ylabel(axis_label("force", "N"))
        for ax in axs.flat:
            ax.grid(True)
        # one entry per side: the same line style carries position (top) and force (bottom)
        legend_outside(
            fig,
            handles=axs[0, 0].get_lines(),
            labels=[
                "master: xm (top), Fh (bottom)",
                "slave: xs" + (" (top), Fe (bottom)" if scenario == "contact" else ""),
            ],
            where="below",
            ncols=2,
        )
        durations = sorted(
            {
                float(r["runs"][(scenario, controller, td)]["trace"]["t"][-1])
                for td in r["delays"]
            }
        )
        writer.save(
            fig,
            f"fig{fig_no}_{scenario}_{controller}.png",
            f"Fig. {fig_no.replace('_', '.')}: {scenario} motion, {controller} "
            f"controller, simulated for Td = "
            + ", ".join(f"{td:g}" for td in r["delays"])
            + f" s over {format_range(durations, 's')}: positions (top; solid master, "
            "dashed slave) and forces (bottom).",
        )
    from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz

    diagram, _ = MakeTeleoperationDiagram(
        config("contact", "proposed", 0.1, Ch5TimeConfig()), 1.0
    )
    try:
        paths = WriteDiagramGraphviz(diagram, out_dir / "ch5_diagram.svg")
        writer.figures.append(
            (paths[-1], "The ch5 contact diagram (proposed controller, Td = 0.1 s).")
        )
    except RuntimeError:  # no Graphviz: the .dot source is still written
        WriteDiagramGraphviz(diagram, out_dir / "ch5_diagram.dot")
    return writer.figures


def _results(r):
    table = {}
    for (s, c, td), v in r["runs"].items():
        table[f"{s}/{c}/Td={td:g}"] = {k: v[k] for k in v if k != "trace"}
        for k in ("impedance", "impedance_model"):
            if isinstance(v.get(k), complex):
                table[f"{s}/{c}/Td={td:g}"][k] = [v[k].real, v[k].imag]
    return {"duration": r["duration"], "runs": table}


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: the frequency-domain and the time-domain parts of chapter 5."""
    f = freq.reproduce(out_dir, quick=quick, progress=progress)
    cfg = Ch5TimeConfig()
    r = run(cfg, quick=quick, progress=progress)
    growth = run_growth(growth_cases(cfg, quick), progress)
    roots, critical = continuous_roots_523()
    progress("time-domain figures")
    figs = figures(r, out_dir)
    rows = [
        {
            "case": g["case"],
            "unstable": g["unstable"],
            "predicted": [g["predicted"].real, g["predicted"].imag],
            "simulated": [g["simulated"].real, g["simulated"].imag],
        }
        for g in growth
    ]
    return ExperimentOutput(
        claims=f.claims + claims(r) + root_claims(growth, roots, critical),
        figures=f.figures + figs,
        results={
            "frequency": f.results,
            "time": _results(r),
            "closed_loop_roots": rows,
        },
    )


def main(argv=None):
    """Run ch5 alone: ``python experiments/ch5_delay_robust.py --out out/ch5``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch5", argv)


if __name__ == "__main__":
    main()
