"""Run the registered experiments and write the claims ledger and report.

Each experiment module (``teleop_drake.experiments.*``) provides
``reproduce(out_dir, *, quick, progress) -> ExperimentOutput``.
:func:`run_experiments` runs some of them and merges their claims into the
ledger ``claims.json`` of the output folder (:mod:`teleop_drake.claims`),
which it rewrites atomically after every experiment, so that the file on disk
always describes the results beside it, with its report
(:func:`teleop_drake.report.write_report`: ``report.md`` and a
self-contained ``report.html``).
"""

import contextlib
import importlib
import json
import math
import pickle
import time
import traceback
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from . import __version__
from .atomic_io import exclusive_lock, write_text_atomic
from .claims import Claim, ExperimentRecord, Ledger, read_ledger, write_ledger
from .montecarlo_pool import finish_background, pool_workers, run_in_background
from .report import write_report

__all__ = [
    "ExperimentOutput",
    "FigureWriter",
    "experiment_main",
    "run_experiments",
    "to_jsonable",
    "write_report",
]


@dataclass
class ExperimentOutput:
    """What one experiment produces.

    Attributes
    ----------
    claims : list of Claim
    figures : list of (Path, str)
        PNG files written into the experiment's folder, with captions; each
        has its vector copy (same stem, ``.pdf``) next to it
        (:class:`FigureWriter`).
    results : dict
        JSON-serialisable numbers (arrays allowed; converted to lists).
    """

    claims: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    results: dict = field(default_factory=dict)


_FORMATS = ("png", "pdf")  # FigureWriter's default formats (PNG only in quick runs)


@contextlib.contextmanager
def _default_formats(formats):
    global _FORMATS
    previous, _FORMATS = _FORMATS, tuple(formats)
    try:
        yield
    finally:
        _FORMATS = previous


class FigureWriter:
    """Saves matplotlib figures in the house style, as PNG and PDF, and collects captions.

    Creating a writer applies :func:`teleop_drake.plotting.apply_style` (the
    house rcParams), so figures an experiment draws after creating its writer
    share fonts, line widths and the greyscale-safe colour/dash cycle.

    Parameters
    ----------
    out_dir : path-like
        The experiment's folder (created if missing).
    dpi : int, optional
        Resolution of the PNGs (default :data:`teleop_drake.plotting.PNG_DPI`).
    formats : sequence of str or None
        File formats written for each figure, the raster first; the vector
        copies (PDF by default; ``"svg"`` also works) sit next to the PNG.
        ``None``: PNG and PDF, but PNG only in an experiment that
        :func:`run_experiments` runs on the quick grids (a fast check: the
        vector copies cost about as much as the PNGs).

    Attributes
    ----------
    figures : list of (Path, str)
        ``(png_path, caption)`` per saved figure, in order.
    """

    def __init__(self, out_dir, dpi=None, formats=None):
        from . import plotting

        formats = tuple(_FORMATS if formats is None else formats)
        if not formats or formats[0] != "png" or len(set(formats)) != len(formats):
            raise ValueError(
                f"formats must start with 'png' and not repeat; got {formats!r}"
            )
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.dpi = plotting.PNG_DPI if dpi is None else dpi
        self.formats = formats
        self.figures = []
        plotting.apply_style()

    def paths(self, name):
        """The files written for figure ``name`` (``"fig.png"`` or ``"fig"``), one per format."""
        stem = name.removesuffix(".png")
        return [self.out_dir / f"{stem}.{ext}" for ext in self.formats]

    def save(self, fig, name, caption):
        """Write ``fig`` in every format, close it, record ``(png_path, caption)``.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
        name : str
            File name, ``"fig3_10_toc.png"`` (the ``.png`` may be omitted).
        caption : str
            What the figure shows, for the grid actually drawn; non-empty.

        Returns
        -------
        Path
            The PNG.
        """
        import matplotlib.pyplot as plt

        if not caption or not caption.strip():
            raise ValueError(f"caption of {name!r} must be a non-empty string")
        paths = self.paths(name)
        job = (fig, paths, self.formats, self.dpi)
        try:
            # In a worker of `reproduce --jobs N` the files are rendered by the pool,
            # beside the experiment's own work, with the rcParams in force now.
            import matplotlib

            queued = (
                run_in_background(
                    _render_pickled,
                    (
                        pickle.dumps(fig, pickle.HIGHEST_PROTOCOL),
                        paths,
                        self.formats,
                        self.dpi,
                        dict(matplotlib.rcParams),
                    ),
                )
                if pool_workers() > 1
                else False
            )
        except (
            pickle.PicklingError,
            TypeError,
            AttributeError,
        ):  # an unpicklable artist
            queued = False
        try:
            if not queued:
                _render(*job)
        finally:
            plt.close(fig)
        self.figures.append((paths[0], caption))
        return paths[0]


def _render(fig, paths, formats, dpi):
    """Write ``fig`` to ``paths`` (one per format), with no timestamps in the files, so that
    reruns write identical vector copies.

    The layout engine runs once and the tight bounding box (padded by
    ``savefig.pad_inches``) is measured once, at ``dpi``; every format is then
    drawn once with that layout and box. ``savefig(bbox_inches="tight")``
    would lay out, draw without rendering and measure the box again for each
    format: the PNG is byte-identical to that, the vector copies share the
    raster copy's layout.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    metadata = {
        "png": {"Software": None},
        "pdf": {"CreationDate": None, "Producer": None},
        "svg": {"Date": None, "Creator": None},
    }
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)  # a Figure made without pyplot: measure with Agg
    engine, figure_dpi = fig.get_layout_engine(), fig.dpi
    fig.dpi = dpi
    try:
        if engine is not None:
            engine.execute(fig)
        bbox = fig.get_tightbbox(fig.canvas.get_renderer())
    finally:
        fig.dpi = figure_dpi
    bbox = bbox.padded(matplotlib.rcParams["savefig.pad_inches"])
    with matplotlib.rc_context(
        {"figure.autolayout": False, "figure.constrained_layout.use": False}
    ):
        fig.set_layout_engine(None)  # draw with the layout just computed
    try:
        for path, ext in zip(paths, formats, strict=True):
            fig.savefig(path, dpi=dpi, bbox_inches=bbox, metadata=metadata.get(ext))
    finally:
        if engine is not None:
            fig.set_layout_engine(engine)


def _render_pickled(job):
    """:func:`_render` of a pickled figure under the rcParams it was saved with (a pool task)."""
    import matplotlib
    import matplotlib.pyplot as plt

    data, paths, formats, dpi, rc = job
    matplotlib.use("Agg")
    with matplotlib.rc_context(rc):
        fig = pickle.loads(data)
        try:
            _render(fig, paths, formats, dpi)
        finally:
            plt.close(fig)


def experiment_main(reproduce, description, default_out, argv=None):
    """Command line of one experiment script: ``--out DIR --quick``, then print its claims.

    Parameters
    ----------
    reproduce : callable
        The experiment's ``reproduce(out_dir, *, quick, progress)``.
    description : str
        ``--help`` text (the script's docstring summary).
    default_out : str
        Default output folder.
    argv : list of str or None
        Arguments (default ``sys.argv[1:]``).
    """
    import argparse

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", default=default_out)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = reproduce(out, quick=args.quick, progress=print)
    width = max((len(c.id) for c in res.claims), default=10) + 2
    for c in res.claims:
        print(
            f"{c.id:{width}s} {c.status:28s} thesis {c.thesis_value!s:>8} "
            f"computed {c.value:.6g} {c.unit}"
        )


def to_jsonable(obj):
    """Convert ``obj`` (nested dicts/lists of numpy scalars and arrays) for JSON.

    Complex numbers become ``[re, im]``; inf/nan become strings.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (complex, np.complexfloating)):
        return [to_jsonable(float(obj.real)), to_jsonable(float(obj.imag))]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return (
            x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")
        )
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _now():
    return datetime.now(UTC).isoformat(timespec="milliseconds")


# --- running ----------------------------------------------------------------


def _relative(path, out_dir):
    path = Path(path)
    try:
        return path.resolve().relative_to(out_dir.resolve()).as_posix()
    except ValueError:
        return str(path.resolve())


def _check_claims(name, claims, ledger):
    """Raise if ``claims`` holds a non-Claim or an id repeated or owned by another experiment."""
    owners = {
        i: n for n, r in ledger.experiments.items() if n != name for i in r.claim_ids
    }
    seen = set()
    for c in claims:
        if not isinstance(c, Claim):
            raise TypeError(f"{name} returned a non-Claim in claims: {c!r}")
        if c.id in seen:
            raise ValueError(f"{name} returned the claim id {c.id!r} twice")
        if c.id in owners:
            raise ValueError(
                f"{name} returned the claim id {c.id!r}, which belongs to "
                f"experiment {owners[c.id]!r}"
            )
        seen.add(c.id)


def _save(ledger, registry, out_dir, claims=None):
    """Put experiments in registry order, set ``claims`` (id → Claim) in that order; write."""
    by_id = {c.id: c for c in ledger.claims} if claims is None else claims
    order = [n for n in registry if n in ledger.experiments]
    order += [n for n in ledger.experiments if n not in registry]
    ledger.experiments = {n: ledger.experiments[n] for n in order}
    ledger.claims = [
        by_id[i] for n in order for i in ledger.experiments[n].claim_ids if i in by_id
    ]
    write_ledger(ledger, out_dir / "claims.json")
    write_report(out_dir, ledger)


def _execute(task):
    """Run one experiment; a picklable outcome (runs in a pool worker or in this process).

    ``task`` is ``(name, module_name, exp_dir, quick, prefix, log)``. Returns
    ``(out, seconds, cpu_seconds, error, trace)``: ``out`` is the
    :class:`ExperimentOutput` (None if the experiment raised; then ``error``
    and ``trace`` say why).
    """
    name, module_name, exp_dir, quick, prefix, log = task
    exp_dir.mkdir(parents=True, exist_ok=True)
    log(f"{prefix}: start{' (quick)' if quick else ''}")
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        module = importlib.import_module(module_name)
        with _default_formats(("png",) if quick else ("png", "pdf")):
            out = module.reproduce(
                exp_dir, quick=quick, progress=_Prefixed(log, prefix)
            )
        finish_background()  # the figures the pool renders
        results = {
            "experiment": name,
            "quick": quick,
            "seconds": time.perf_counter() - t0,
            "claims": [asdict(c) for c in out.claims],
            **out.results,
        }
        write_text_atomic(
            exp_dir / "results.json",
            json.dumps(to_jsonable(results), indent=2, ensure_ascii=False) + "\n",
        )
        out.results = {}  # written; not sent back
    except Exception as exc:  # noqa: BLE001 -- a failed experiment is reported, the others run
        finish_background(raise_errors=False)
        return (
            None,
            time.perf_counter() - t0,
            time.process_time() - c0,
            f"{type(exc).__name__}: {exc}".splitlines()[0],
            traceback.format_exc(),
        )
    return out, time.perf_counter() - t0, time.process_time() - c0, "", ""


@dataclass
class _Prefixed:
    """``log`` with a prefix (picklable, for the pool's workers)."""

    log: object
    prefix: str

    def __call__(self, msg):
        self.log(f"{self.prefix}: {msg}")


def _start_record(name, ledger, registry, out_dir, quick):
    ledger.experiments[name] = ExperimentRecord(
        "running", _now(), quick=quick, package_version=__version__
    )
    _save(ledger, registry, out_dir)


def _finish_record(name, outcome, ledger, registry, out_dir, *, log, prefix):
    """Record an experiment's outcome in ``ledger`` and save; return its claims or None."""
    out, seconds, cpu, error, trace = outcome
    rec = ledger.experiments[name]
    if out is not None:
        try:
            _check_claims(name, out.claims, ledger)
        except (TypeError, ValueError) as exc:
            out, error, trace = (
                None,
                f"{type(exc).__name__}: {exc}".splitlines()[0],
                traceback.format_exc(),
            )
    rec.finished, rec.seconds = _now(), seconds
    if out is None:
        rec.status, rec.error, rec.traceback = "failed", error, trace
        log(f"{prefix}: FAILED\n{trace}")
        _save(ledger, registry, out_dir)
        return None
    rec.status = "ok"
    rec.claim_ids = [c.id for c in out.claims]
    rec.figures = [
        {"path": _relative(p, out_dir), "caption": str(c)} for p, c in out.figures
    ]
    _save(
        ledger,
        registry,
        out_dir,
        {**{c.id: c for c in ledger.claims}, **{c.id: c for c in out.claims}},
    )
    summary = ", ".join(f"{c.id.split('.', 1)[-1]}={c.status}" for c in out.claims)
    log(
        f"{prefix}: done in {seconds:.1f} s ({cpu:.1f} s CPU in its process); "
        f"{len(out.figures)} figures; {summary}"
    )
    return out.claims


def _longest_first(names, ledger):
    """``names`` by the run time their earlier ledger records give, longest first, so that
    the workers finish together; unrecorded ones go first, ranked by
    ``teleop_drake.experiments.EXPECTED_COST`` (unranked ones after them, in the given
    order)."""
    from teleop_drake.experiments import EXPECTED_COST

    def key(name):
        rec = ledger.experiments.get(name)
        if rec is not None and math.isfinite(rec.seconds):
            return (1, -rec.seconds)
        rank = (
            EXPECTED_COST.index(name) if name in EXPECTED_COST else len(EXPECTED_COST)
        )
        return (0, rank)

    return sorted(names, key=key)


def run_experiments(registry, names, out_dir, *, quick=False, log=print, jobs=1):
    """Run experiments and merge their claims into the ledger ``out_dir/claims.json``.

    Each experiment writes into ``out_dir/NAME/`` (figures, ``results.json``).
    The ledger keeps the claims and records of the experiments not run now
    (the report marks them stale); an experiment run now replaces all the
    rows it owned. The ledger and the report are rewritten atomically when
    the run starts (state ``"running"``) and after every experiment, so an
    interrupted or killed run leaves a valid ledger that says it is
    incomplete and which experiment was running. A failed experiment is
    recorded with its error and the others still run.

    Parameters
    ----------
    registry : dict
        Experiment name → module path.
    names : list of str
        Experiments to run, in order; repeated names run once.
    out_dir : path-like
        Output folder (``out_dir/NAME/`` per experiment, ``claims.json``,
        ``report.md``, ``report.html``).
    quick : bool
        Use the experiments' coarse grids, and write their figures as PNG
        only (:class:`FigureWriter`).
    log : callable
        Receives progress lines.
    jobs : int
        Processes, >= 1. With 1 the experiments run here, one after the
        other; with more, on one :class:`~teleop_drake.montecarlo_pool.TaskPool`
        of ``jobs`` forked workers: the experiments (longest first, by their
        earlier records in the ledger) and the independent trials inside them
        (:func:`~teleop_drake.montecarlo_pool.parallel_map`). The claims do
        not depend on ``jobs``.

    Returns
    -------
    (claims, failures) : (list of Claim, list of str)
        The claims of the experiments run now, and the names of those that failed.

    Raises
    ------
    ValueError
        If a name is not registered, ``jobs`` is not an integer >= 1, or
        ``out_dir/claims.json`` exists but is not a ledger of this format
        (checked before anything runs).
    BlockingIOError
        If another ``run_experiments`` is writing into ``out_dir``.
    KeyboardInterrupt
        Re-raised after the ledger is saved with state ``"interrupted"``.
    """
    out_dir = Path(out_dir)
    names = list(dict.fromkeys(names))
    unknown = [n for n in names if n not in registry]
    if unknown:
        raise ValueError(
            f"unknown experiment(s) {unknown}; registered: {sorted(registry)}"
        )
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1; got {jobs!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out_dir / ".reproduce.lock", f"output folder {out_dir}"):
        ledger = read_ledger(out_dir / "claims.json") or Ledger(list(registry), {})
        ledger.registered = list(registry)
        ledger.run = {
            "started": _now(),
            "finished": "",
            "state": "running",
            "requested": names,
            "quick": quick,
            "package_version": __version__,
        }
        prefixes = {n: f"[{i}/{len(names)}] {n}" for i, n in enumerate(names, 1)}
        outs = {}
        try:
            if jobs == 1:
                for name in names:
                    _start_record(name, ledger, registry, out_dir, quick)
                    outcome = _execute(
                        (
                            name,
                            registry[name],
                            out_dir / name,
                            quick,
                            prefixes[name],
                            log,
                        )
                    )
                    outs[name] = _finish_record(
                        name,
                        outcome,
                        ledger,
                        registry,
                        out_dir,
                        log=log,
                        prefix=prefixes[name],
                    )
            else:
                _run_pooled(
                    _longest_first(names, ledger),
                    registry,
                    ledger,
                    out_dir,
                    outs,
                    quick=quick,
                    log=log,
                    jobs=jobs,
                    prefixes=prefixes,
                )
        except KeyboardInterrupt:
            for rec in ledger.experiments.values():
                if rec.status == "running":
                    rec.status, rec.finished = "interrupted", _now()
            ledger.run.update(state="interrupted", finished=_now())
            _save(ledger, registry, out_dir)
            log(
                f"interrupted: {out_dir / 'claims.json'} records the experiments finished so far"
            )
            raise
        ledger.run.update(state="finished", finished=_now())
        _save(ledger, registry, out_dir)
    log(
        f"wrote {out_dir / 'claims.json'}, {out_dir / 'report.md'} and {out_dir / 'report.html'}"
    )
    claims = [c for n in names if outs[n] is not None for c in outs[n]]
    return claims, [n for n in names if outs[n] is None]


def _run_pooled(order, registry, ledger, out_dir, outs, *, quick, log, jobs, prefixes):
    """Run the experiments ``order`` on one pool of ``jobs`` workers into ``outs``."""
    from .montecarlo_pool import TaskPool, pool_log

    for name in order:  # the workers fork with the experiments (and pydrake) imported
        importlib.import_module(registry[name])
    tasks = [(n, registry[n], out_dir / n, quick, prefixes[n], pool_log) for n in order]

    def started(k):
        _start_record(order[k], ledger, registry, out_dir, quick)

    def finished(k, outcome):
        name = order[k]
        outs[name] = _finish_record(
            name, outcome, ledger, registry, out_dir, log=log, prefix=prefixes[name]
        )

    with TaskPool(jobs, log=log) as pool:
        pool.map(_execute, tasks, on_start=started, on_done=finished)
