"""Command line.

* ``teleop-drake reproduce [--only NAME ...] [--out DIR] [--quick] [--jobs N]``
* ``teleop-drake graph NAME --out FILE [--max-depth N]`` (``.dot``, ``.svg``, ``.png``)
* ``teleop-drake montecarlo SPEC --samples N --seed S --workers W --out FILE [--resume]``
  (see :mod:`teleop_drake.montecarlo`; ``SPEC`` modules are imported from the current
  directory first, with the console script as with ``python -m teleop_drake``)
* ``teleop-drake simulate SCENARIO --out DIR [--duration S] [--graphviz FILE]``: run a
  scenario file (:mod:`teleop_drake.scenario`) in the time domain
* ``teleop-drake analyze SCENARIO --out DIR``: its frequency-domain view
* ``teleop-drake live SCENARIO [--duration S] [--port N]``: run it in real time in a
  Meshcat scene with sliders (:mod:`teleop_drake.diagrams.live`)
* ``teleop-drake needle [--coupling static|dynamic] [--duration S] [--meshcat [--port N]
  [--realtime-rate R]]``: the ch. 8 bevel-tip insertion into the 525-node block
  (:mod:`teleop_drake.diagrams.needle_insertion`), printed, or watched in Meshcat

``SCENARIO`` is a YAML file or the name of a shipped scenario (``--list``).
A bad scenario exits with status 2 and a message naming the offending key.

Bad paths and arguments of ``graph`` and ``montecarlo`` end with a one-line
``teleop-drake COMMAND: error: …`` on stderr and exit code 2; an interrupted
``montecarlo`` exits with 130.
"""

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["main"]


def _registry():
    from teleop_drake.experiments import REGISTRY

    return REGISTRY


def main(argv=None):
    """Entry point of the ``teleop-drake`` console script; returns the exit code.

    ``argv`` is the argument list (default: ``sys.argv[1:]``).
    """
    registry = _registry()
    parser = argparse.ArgumentParser(
        prog="teleop-drake",
        description="Bilateral teleoperation and haptics toolkit (Haddadi 2011 reproduction).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="run the experiments; write figures, results.json, claims.json and report.md",
    )
    rep.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        choices=sorted(registry),
        help=f"run only these experiments (choices: {', '.join(sorted(registry))})",
    )
    rep.add_argument(
        "--out", default="out", metavar="DIR", help="output folder (default: out/)"
    )
    rep.add_argument(
        "--quick",
        action="store_true",
        help="coarser grids for a fast check (same claims, looser numerics)",
    )
    rep.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="processes running the experiments and their independent trials "
        "(default: every CPU this process may use; 1: everything in this process; "
        "the claims do not depend on N)",
    )
    graph = sub.add_parser(
        "graph", help="write a registered diagram's graph (.dot/.svg/.png)"
    )
    graph.add_argument(
        "name", help="diagram name (see `teleop-drake graph --list`)", nargs="?"
    )
    graph.add_argument("--out", metavar="FILE", help="output file (.dot, .svg or .png)")
    graph.add_argument(
        "--max-depth",
        type=int,
        default=1,
        metavar="N",
        help="depth of nested diagrams to expand (>= 0, default 1)",
    )
    graph.add_argument(
        "--list", action="store_true", help="list the registered diagrams"
    )
    _add_montecarlo_parser(sub)
    _add_scenario_parsers(sub)
    _add_live_parser(sub)
    _add_needle_parser(sub)
    args = parser.parse_args(argv)
    if args.command == "graph":
        return _graph(parser, args)
    if args.command == "montecarlo":
        return _montecarlo(parser, args)
    if args.command == "simulate":
        return _simulate(args)
    if args.command == "analyze":
        return _analyze(args)
    if args.command == "live":
        return _live(args)
    if args.command == "needle":
        return _needle(parser, args)

    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs must be an integer >= 1; got {args.jobs}")
    # One BLAS thread per process, whatever N (the parallelism is the processes,
    # and the same BLAS partitioning for every N keeps the claims identical).
    # This works only before numpy is first imported; set the variables to override.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from teleop_drake.montecarlo_pool import usable_cpus
    from teleop_drake.reproduce import run_experiments

    jobs = usable_cpus() if args.jobs is None else args.jobs

    names = args.only or list(registry)
    try:
        _, failures = run_experiments(
            registry,
            names,
            args.out,
            quick=args.quick,
            log=lambda m: print(m, flush=True),
            jobs=jobs,
        )
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: {args.out}/claims.json records the experiments finished so far",
            file=sys.stderr,
        )
        return 130
    if failures:
        print(
            f"experiments failed: {', '.join(failures)} (the reasons are in "
            f"{args.out}/report.md)",
            file=sys.stderr,
        )
        return 1
    return 0


def _graph(parser, args):
    from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz
    from teleop_drake.diagrams.registry import DIAGRAMS, MakeRegisteredDiagram

    if args.list:
        print("\n".join(sorted(DIAGRAMS)))
        return 0
    if not args.name or not args.out:
        parser.error("graph needs NAME and --out FILE (or --list)")
    if args.name not in DIAGRAMS:
        parser.error(
            f"unknown diagram {args.name!r}; choose from {', '.join(sorted(DIAGRAMS))}"
        )
    if args.max_depth < 0:
        return _fail(
            "graph", f"--max-depth must be an integer >= 0; got {args.max_depth}"
        )
    diagram, _ = MakeRegisteredDiagram(args.name)
    try:
        written = WriteDiagramGraphviz(diagram, args.out, max_depth=args.max_depth)
    except (OSError, ValueError, RuntimeError, subprocess.CalledProcessError) as exc:
        return _fail("graph", _describe(exc, args.out))
    for p in written:
        print(f"wrote {p}")
    return 0


def _fail(command, message):
    """Print ``teleop-drake COMMAND: error: MESSAGE`` as one line on stderr; return 2."""
    print(
        f"teleop-drake {command}: error: {' '.join(str(message).split())}",
        file=sys.stderr,
    )
    return 2


def _describe(exc, path):
    """A one-line account of ``exc`` (an ``OSError`` names the path it failed on)."""
    if isinstance(exc, subprocess.CalledProcessError):
        stderr = (exc.stderr or b"").decode(errors="replace").strip()
        return f"{exc.cmd[0]} failed on {path} (exit {exc.returncode}): {stderr}"
    if isinstance(exc, (FileExistsError, NotADirectoryError)) and exc.filename:
        files = [p for p in reversed(Path(path).parents) if p.is_file()]
        if files:
            return f"cannot write {path}: {files[0]} is a file, not a folder"
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        where = (
            f" ({exc.filename})"
            if exc.filename and str(exc.filename) != str(path)
            else ""
        )
        return f"cannot write {path}: {exc.strerror}{where}"
    return str(exc)


def _add_montecarlo_parser(sub):
    mc = sub.add_parser(
        "montecarlo",
        help="run a seeded, resumable Monte Carlo study in parallel (one JSON line per sample)",
        description="Run N seeded samples of SPEC (parameters -> evaluation) in worker "
        "processes and write one JSON line per sample to FILE, in index order; "
        "timings go to FILE.timing.jsonl. Identical SPEC, N and seed give "
        "identical files.",
    )
    mc.add_argument(
        "spec",
        metavar="SPEC",
        help="'package.module:name' of an object with sample(rng) and "
        "evaluate(params), of its class, or of a function annotated to "
        "return one, e.g. teleop_drake.montecarlo_examples:HAPTIC_WALL; "
        "modules are imported from the current directory first",
    )
    mc.add_argument(
        "--samples", type=int, required=True, metavar="N", help="number of samples"
    )
    mc.add_argument(
        "--seed", type=int, required=True, metavar="S", help="master seed (>= 0)"
    )
    mc.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="worker processes (default: all usable CPUs; 1 runs in-process)",
    )
    mc.add_argument("--out", required=True, metavar="FILE", help="JSONL results file")
    mode = mc.add_mutually_exclusive_group()
    mode.add_argument(
        "--resume",
        action="store_true",
        help="keep the samples already in FILE and run the rest",
    )
    mode.add_argument(
        "--overwrite", action="store_true", help="replace an existing FILE"
    )
    mc.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="record a sample whose evaluate runs longer as a Timeout failure "
        "(its worker is replaced)",
    )
    mc.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler address (tcp://host:port); needs the 'cluster' extra",
    )
    mc.add_argument("--quiet", action="store_true", help="no progress bar")


def _montecarlo(parser, args):
    # The samples run in parallel processes, so each gets one BLAS thread: more
    # only oversubscribe the cores (threads of every worker compete for them and
    # slow small matrix operations such as scipy's expm down). This works only before
    # numpy is first imported; set the variables yourself to override it.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # SPEC modules are found in the current directory first, as `python -m
    # teleop_drake` does (a console script's sys.path starts with its bin/).
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    from teleop_drake.montecarlo import OutputLockedError, load_spec, run_monte_carlo

    try:
        spec = load_spec(args.spec)
    except (ImportError, AttributeError, ValueError, TypeError) as exc:
        return _fail("montecarlo", f"cannot load SPEC {args.spec!r}: {exc}")
    try:
        summary = run_monte_carlo(
            spec,
            args.samples,
            seed=args.seed,
            out=args.out,
            workers=args.workers,
            resume=args.resume,
            overwrite=args.overwrite,
            timeout=args.timeout,
            scheduler=args.scheduler,
            quiet=args.quiet,
        )
    except (OSError, ValueError, OutputLockedError) as exc:
        return _fail("montecarlo", _describe(exc, args.out))
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: the finished samples are in {args.out}; add --resume to "
            "continue",
            file=sys.stderr,
        )
        return 130
    print(
        f"montecarlo: {summary.n_ok} ok, {summary.n_failed} failed of {summary.n_samples} "
        f"samples ({summary.n_resumed} resumed) in {summary.seconds:.1f} s"
    )
    if summary.failed_indices:
        shown = ", ".join(map(str, summary.failed_indices[:10]))
        more = ", ..." if len(summary.failed_indices) > 10 else ""
        print(f"failed samples: {shown}{more}")
    print(f"results: {summary.path}")
    print(f"timings: {summary.timing_path}")
    return 0


def _add_scenario_parsers(sub):
    for name, help_text in (
        (
            "simulate",
            "run a scenario file in the time domain: signals (CSV), figure, graph",
        ),
        (
            "analyze",
            (
                "frequency-domain view of a scenario: η, μ, circles, BIAS bounds, "
                "Z-width, transparency (figure + JSON)"
            ),
        ),
    ):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument(
            "scenario",
            nargs="?",
            metavar="SCENARIO",
            help="a scenario YAML file or the name of a shipped one (see --list)",
        )
        p.add_argument("--out", metavar="DIR", help="output folder")
        p.add_argument("--list", action="store_true", help="list the shipped scenarios")
        if name == "simulate":
            p.add_argument(
                "--duration",
                type=float,
                default=10.0,
                metavar="S",
                help="simulated time in s (default 10)",
            )
            p.add_argument(
                "--graphviz",
                metavar="FILE",
                help="also write the diagram graph here (.dot, .svg or .png)",
            )


def _add_live_parser(sub):
    text = (
        "run a scenario in real time in a Meshcat scene: sliders for the delay, wall "
        "and gains; the wall's colour is the BIAS margin (green stable, red at risk)"
    )
    p = sub.add_parser("live", help=text, description=text)
    p.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="a scenario YAML file or the name of a shipped one (see --list)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated time in s (default: until Ctrl-C)",
    )
    p.add_argument(
        "--port",
        type=int,
        metavar="N",
        help="Meshcat's port (default: the first free one from 7000)",
    )
    p.add_argument(
        "--max-delay",
        type=float,
        default=0.2,
        metavar="S",
        help="range of the delay slider in s (default 0.2)",
    )
    p.add_argument("--list", action="store_true", help="list the shipped scenarios")


def _live(args):
    from pydrake.geometry import Meshcat, MeshcatParams

    from teleop_drake.diagrams.live import LiveOptions
    from teleop_drake.live import run_live

    cfg, code = _load_scenario_args(args, needs_out=False)
    if cfg is None:
        return code
    if args.duration is not None and not (
        math.isfinite(args.duration) and args.duration > 0
    ):
        return _scenario_error(
            f"--duration must be finite and > 0 s; got {args.duration!r}"
        )
    if args.port is not None and not 1 <= args.port <= 65535:
        return _scenario_error(f"--port must be in [1, 65535]; got {args.port!r}")

    def log(m):
        print(m, flush=True)

    try:
        meshcat = Meshcat(
            MeshcatParams(port=args.port) if args.port else MeshcatParams()
        )
        run_live(
            cfg,
            meshcat=meshcat,
            duration=args.duration,
            options=LiveOptions(max_delay=args.max_delay),
            log=log,
        )
    except (ValueError, TypeError) as err:
        return _scenario_error(err)
    except KeyboardInterrupt:
        log("stopped")
    return 0


def _add_needle_parser(sub):
    text = (
        "run the ch. 8 needle insertion (flexible bevel-tip needle, 10 mm/s, FE tissue "
        "block); print its summary, or watch it in Meshcat with --meshcat"
    )
    p = sub.add_parser("needle", help=text, description=text)
    p.add_argument(
        "--coupling",
        choices=("static", "dynamic"),
        default="static",
        help="tissue coupling: static eq. (8.5) or dynamic eq. (8.16) (default static)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=4.0,
        metavar="S",
        help="simulated time in s (default 4: 39 mm deep)",
    )
    p.add_argument(
        "--nx", type=int, default=21, metavar="N", help="mesh columns, odd (21)"
    )
    p.add_argument("--ny", type=int, default=25, metavar="N", help="mesh rows (25)")
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="draw the needle and the deformed tissue in Meshcat (prints the URL)",
    )
    p.add_argument(
        "--port",
        type=int,
        metavar="N",
        help="Meshcat's port (default: the first free one from 7000)",
    )
    p.add_argument(
        "--realtime-rate",
        type=float,
        default=1.0,
        metavar="R",
        help="with --meshcat: target real-time rate, 0 as fast as possible (1)",
    )


def _needle(parser, args):
    from teleop_drake.diagrams.needle_insertion import (
        NeedleInsertionConfig,
        TissueBlockConfig,
        insertion_needle,
        simulate_insertion,
    )
    from teleop_drake.needle_live import watch_insertion
    from teleop_drake.systems.needle_tissue import InteractionConfig

    def fail(message):
        print(f"teleop-drake needle: error: {message}", file=sys.stderr)
        return 2

    if not (math.isfinite(args.duration) and args.duration > 0):
        return fail(f"--duration must be finite and > 0 s; got {args.duration!r}")
    if args.port is not None and not 1 <= args.port <= 65535:
        return fail(f"--port must be in [1, 65535]; got {args.port!r}")
    if not (math.isfinite(args.realtime_rate) and args.realtime_rate >= 0):
        return fail(
            f"--realtime-rate must be finite and >= 0; got {args.realtime_rate!r}"
        )
    cfg = NeedleInsertionConfig(
        needle=insertion_needle(),
        tissue=TissueBlockConfig(nx=args.nx, ny=args.ny),
        interaction=InteractionConfig(coupling=args.coupling),
        initial_insertion=0.004,
    )
    try:
        if args.meshcat:
            from pydrake.geometry import Meshcat, MeshcatParams

            meshcat = Meshcat(
                MeshcatParams(port=args.port) if args.port else MeshcatParams()
            )
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
            _, handles, sim = watch_insertion(
                cfg, args.duration, meshcat=meshcat, realtime_rate=args.realtime_rate
            )
            x = handles.state_log.FindLog(sim.get_context()).data()[:, -1]
            tip = handles.pose_sensor.tip_pose_of(x[: handles.plant.num_positions()])
            print(
                f"t = {sim.get_context().get_time():.3f} s: tip at ({tip[0] * 1e3:.4f}, "
                f"{tip[1] * 1e3:.3f}) mm, heading {tip[2] * 1e3:.3f} mrad"
            )
            return 0
        run = simulate_insertion(cfg, args.duration)
    except ValueError as err:
        return fail(err)
    except KeyboardInterrupt:
        print("stopped")
        return 130
    tip = run.tip[:, -1]
    print(
        f"{run.status} after {args.duration:g} s ({args.coupling} coupling, "
        f"{args.nx * args.ny} nodes): tip at ({tip[0] * 1e3:.4f}, {tip[1] * 1e3:.3f}) mm, "
        f"heading {tip[2] * 1e3:.3f} mrad, {len(run.cut_sequence)} nodes cut; "
        f"{run.steps} steps, CPU real-time factor {args.duration / run.cpu_time:.2f}"
    )
    return 0 if run.status == "completed" else 1


def _scenario_error(message):
    print(f"teleop-drake: bad scenario: {message}", file=sys.stderr)
    return 2


def _load_scenario_args(args, needs_out=True):
    """``(config, None)`` or ``(None, exit code)`` after printing the error."""
    from teleop_drake.scenario import ScenarioError, load_scenario, shipped_scenarios

    if args.list:
        for name, path in shipped_scenarios().items():
            print(f"{name}\t{path}")
        return None, 0
    if not args.scenario or (needs_out and not args.out):
        print(
            "teleop-drake: needs SCENARIO"
            + (" and --out DIR" if needs_out else "")
            + " (or --list)",
            file=sys.stderr,
        )
        return None, 2
    try:
        return load_scenario(args.scenario), None
    except ScenarioError as err:
        return None, _scenario_error(err)


def _output_dir(path):
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        print(f"teleop-drake: cannot create --out {path}: {err}", file=sys.stderr)
        return None
    return out


def _simulate(args):
    import matplotlib

    matplotlib.use("Agg")
    from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz
    from teleop_drake.diagrams.simulation import simulate
    from teleop_drake.diagrams.teleoperation import MakeTeleoperationDiagram
    from teleop_drake.scenario import save_scenario

    cfg, code = _load_scenario_args(args)
    if cfg is None:
        return code
    if not (math.isfinite(args.duration) and args.duration > 0):
        return _scenario_error(
            f"--duration must be finite and > 0 s; got {args.duration!r}"
        )
    if cfg.environment.kind == "port":
        return _scenario_error(
            "environment.kind: 'port' is the bare two-port (use `analyze`); "
            "`simulate` needs an environment"
        )
    try:
        diagram, handles = MakeTeleoperationDiagram(cfg, duration=args.duration)
        result = simulate(diagram, handles, args.duration)
    except (ValueError, TypeError) as err:
        return _scenario_error(err)
    out = _output_dir(args.out)
    if out is None:
        return 2
    written = [
        save_scenario(cfg, out / "scenario.yaml") and out / "scenario.yaml",
        result.to_csv(out / "signals.csv"),
    ]
    fig = result.plot()
    fig.savefig(out / "signals.png", dpi=120)
    written.append(out / "signals.png")
    written += WriteDiagramGraphviz(diagram, out / "diagram.dot", max_depth=1)
    if args.graphviz:
        try:
            written += WriteDiagramGraphviz(diagram, args.graphviz, max_depth=1)
        except (ValueError, OSError, RuntimeError) as err:
            print(f"teleop-drake: --graphviz {args.graphviz}: {err}", file=sys.stderr)
            return 2
    summary = {
        "status": result.status,
        "message": result.message,
        "verdict": result.verdict,
        "growth_rate": result.growth_rate
        if math.isfinite(result.growth_rate)
        else None,
        "duration": args.duration,
        "t_end": float(result.time[-1]),
        "wall_time": result.wall_time,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    written.append(out / "summary.json")
    for p in written:
        print(f"wrote {p}")
    print(f"{result.status}: {result.verdict}")
    return 0


def _analyze(args):
    import matplotlib

    matplotlib.use("Agg")
    from teleop_drake.diagrams.teleoperation import MakeTeleoperationDiagram
    from teleop_drake.scenario import analyze_scenario, plot_analysis

    cfg, code = _load_scenario_args(args)
    if cfg is None:
        return code
    try:
        # the same checks as `simulate` (the diagram validates every parameter)
        MakeTeleoperationDiagram(cfg, duration=cfg.time_step)
        summary, curves = analyze_scenario(cfg)
    except (ValueError, TypeError) as err:
        return _scenario_error(err)
    out = _output_dir(args.out)
    if out is None:
        return 2
    (out / "analysis.json").write_text(json.dumps(summary, indent=2) + "\n")
    fig = plot_analysis(curves)
    fig.savefig(out / "analysis.png", dpi=120)
    print(f"wrote {out / 'analysis.json'}")
    print(f"wrote {out / 'analysis.png'}")
    eta = summary["eta"]
    stable = eta.get("absolutely_stable")
    print(
        f"{summary['architecture']}: η min {eta.get('min', 'undefined')} "
        f"({'absolutely stable' if stable else 'not absolutely stable'}), "
        f"μe min {summary['mu_e']['min']}, BIAS K_max {summary['bias']['max_stiffness']} N/m, "
        f"B_min {summary['bias']['min_damping']} N·s/m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
