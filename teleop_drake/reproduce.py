"""Run the registered experiments and write the claims ledger and report.

Each experiment module (``teleop_drake.experiments.*``) provides
``reproduce(out_dir, *, quick, progress) -> ExperimentOutput``.
:func:`run_experiments` runs some of them and merges their claims into the
ledger ``claims.json`` of the output folder (:mod:`teleop_drake.claims`),
which it rewrites atomically after every experiment, so that the file on disk
always describes the results beside it; :func:`write_report` renders a ledger
as ``report.md`` and a self-contained ``report.html``.
"""

import base64
import contextlib
import html
import importlib
import json
import math
import pickle
import re
import time
import traceback
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from . import __version__
from .atomic_io import exclusive_lock, write_text_atomic
from .claims import STATUSES, Claim, ExperimentRecord, Ledger, read_ledger, write_ledger
from .montecarlo_pool import finish_background, pool_workers, run_in_background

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
    reruns write identical vector copies."""
    metadata = {
        "png": {"Software": None},
        "pdf": {"CreationDate": None, "Producer": None},
        "svg": {"Date": None, "Creator": None},
    }
    for path, ext in zip(paths, formats, strict=False):
        fig.savefig(path, dpi=dpi, bbox_inches="tight", metadata=metadata.get(ext))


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


def _fmt(x):
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.6g}"
    return str(x)


# --- report -----------------------------------------------------------------
# The report is built once as a list of blocks and rendered twice, as Markdown
# and as HTML. Inline text uses three Markdown spans only: `code`, **bold** and
# links to anchors, [text](#anchor); headings carry GitHub's anchor names.

_NUMBER = r"(?:[A-Z]|\d+)\.\d+(?:\([a-z]\))?"
_FIGURE_CITATION = re.compile(
    rf"\b[Ff]igs?\.\s*({_NUMBER}(?:\s*(?:[–-]|,|and|vs\.?)\s*{_NUMBER})*)"
)
_FIGURE_FILE = re.compile(r"fig([A-Z]|\d+)_(\d+)(?:_(\d+)(?![^_.]))?")


def _cited_figures(source):
    """Figure numbers ``(chapter, n)`` a claim's source cites ("figs. 5.7–5.10" is four)."""
    cited = set()
    for group in _FIGURE_CITATION.finditer(source):
        text = group.group(1)
        cited.update((c, int(n)) for c, n in re.findall(r"([A-Z]|\d+)\.(\d+)", text))
        for ca, na, cb, nb in re.findall(
            r"([A-Z]|\d+)\.(\d+)\S*\s*[–-]\s*([A-Z]|\d+)\.(\d+)", text
        ):
            if ca == cb:
                cited.update((ca, n) for n in range(int(na), int(nb) + 1))
    return cited


def _figure_numbers(path):
    """Figure numbers a file shows: ``fig7_02_04_soft.png`` is figs. 7.2–7.4."""
    m = _FIGURE_FILE.match(Path(path).name)
    if not m:
        return set()
    first = int(m.group(2))
    last = int(m.group(3)) if m.group(3) and int(m.group(3)) > first else first
    return {(m.group(1), n) for n in range(first, last + 1)}


def _claims_table(claims):
    header = ["claim", "source", "thesis", "computed", "unit", "tolerance", "status"]
    rows = [
        [
            f"`{c.id}`",
            c.source,
            _fmt(c.thesis_value),
            _fmt(c.value),
            c.unit,
            _fmt(c.tolerance),
            f"**{c.status}**",
        ]
        for c in claims
    ]
    return ("table", header, rows)


def _status_counts(claims):
    return [sum(c.status == s for c in claims) for s in STATUSES]


def _report_blocks(ledger):
    by_id = {c.id: c for c in ledger.claims}
    owned = {
        n: [by_id[i] for i in r.claim_ids if i in by_id]
        for n, r in ledger.experiments.items()
    }
    stale = set(ledger.stale())
    run = ledger.run
    state = "complete" if ledger.complete else "incomplete"
    headline = (
        f"Ledger **{state}**: last run {run.get('state', '?')} "
        f"(started {run.get('started', '?')}, experiments "
        f"{', '.join(run.get('requested', [])) or 'none'}"
        f"{', quick grids' if run.get('quick') else ''}), "
        f"package version {run.get('package_version', '?')}."
    )
    blocks = [
        ("heading", 1, "teleop-drake: thesis reproduction report", "top"),
        ("text", headline),
    ]
    missing = [n for n in ledger.registered if n not in ledger.experiments]
    problems = [n for n, r in ledger.experiments.items() if r.status != "ok"]
    if problems:
        blocks.append(
            (
                "text",
                "**Not ok:** "
                + "; ".join(
                    f"`{n}` {ledger.experiments[n].status}"
                    + (
                        f" ({ledger.experiments[n].error})"
                        if ledger.experiments[n].error
                        else ""
                    )
                    for n in problems
                )
                + ".",
            )
        )
    if stale:
        blocks.append(
            (
                "text",
                "**Stale** (kept from an earlier run, not re-run by the last "
                "one): "
                + ", ".join(
                    f"`{n}` (run {ledger.experiments[n].started}, version "
                    f"{ledger.experiments[n].package_version})"
                    for n in ledger.experiments
                    if n in stale
                )
                + ".",
            )
        )
    if missing:
        blocks.append(
            ("text", "**Never run:** " + ", ".join(f"`{n}`" for n in missing) + ".")
        )
    rows, totals, seconds = [], [0] * len(STATUSES), 0.0
    for name, rec in ledger.experiments.items():
        counts = _status_counts(owned[name])
        totals = [a + b for a, b in zip(totals, counts, strict=True)]
        seconds += rec.seconds if math.isfinite(rec.seconds) else 0.0
        label = rec.status + (", stale" if name in stale else "")
        rows.append(
            [
                f"[`{name}`](#experiment-{name})",
                f"**{label}**" if label != "ok" else label,
                rec.started[:19].replace("T", " ") + (" (quick)" if rec.quick else ""),
                *map(str, counts),
                f"{rec.seconds:.1f}" if math.isfinite(rec.seconds) else "–",
            ]
        )
    rows.append(["all", "", "", *map(str, totals), f"{seconds:.1f}"])
    blocks += [
        ("heading", 2, "Summary", "summary"),
        (
            "table",
            ["experiment", "state", "started (UTC)", *STATUSES, "time (s)"],
            rows,
        ),
    ]
    for name, rec in ledger.experiments.items():
        blocks.append(("heading", 2, f"Experiment {name}", f"experiment-{name}"))
        when = (
            f"Run {rec.started} ({rec.seconds:.1f} s, "
            f"{'quick grids' if rec.quick else 'full grids'}, version {rec.package_version})"
            if math.isfinite(rec.seconds)
            else f"Started {rec.started}"
        )
        if name in stale:
            when += "; **stale**: not re-run by the last run"
        blocks.append(("text", when + "."))
        if rec.status != "ok":
            blocks.append(
                (
                    "text",
                    f"**{rec.status.capitalize()}**"
                    + (f": `{rec.error}`" if rec.error else "")
                    + "; this experiment has no claims in the ledger.",
                )
            )
            if rec.traceback:
                blocks.append(("code", "Traceback", rec.traceback))
            continue
        claims = owned[name]
        placed = {}
        for c in claims:
            cited = _cited_figures(c.source)
            home = next(
                (
                    i
                    for i, f in enumerate(rec.figures)
                    if _figure_numbers(f["path"]) & cited
                ),
                None,
            )
            placed.setdefault(home, []).append(c)
        if None in placed:
            blocks.append(_claims_table(placed[None]))
        for i, fig in enumerate(rec.figures):
            blocks.append(("figure", fig["path"], fig["caption"]))
            if i in placed:
                blocks.append(_claims_table(placed[i]))
        if claims:
            blocks.append(
                (
                    "details",
                    f"Notes on the {len(claims)} {name} claims",
                    [(f"`{c.id}`", c.note) for c in claims],
                )
            )
    return blocks


def _md_cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def _markdown(blocks):
    lines = []
    for kind, *args in blocks:
        if kind == "heading":
            level, text, _ = args
            lines += [f"{'#' * level} {text}", ""]
        elif kind == "text":
            lines += [args[0], ""]
        elif kind == "table":
            header, rows = args
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "---|" * len(header))
            lines += [
                "| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows
            ]
            lines.append("")
        elif kind == "figure":
            path, caption = args
            lines += [
                f"![{_md_cell(caption)}]({Path(path).as_posix()})",
                "",
                f"*{caption}*",
                "",
            ]
        elif kind == "details":
            summary, items = args
            lines += [f"<details><summary>{summary}</summary>", ""]
            lines += [f"- {label}: {text}" for label, text in items]
            lines += ["", "</details>", ""]
        elif kind == "code":
            summary, text = args
            lines += [
                f"<details><summary>{summary}</summary>",
                "",
                "```",
                text.rstrip(),
                "```",
                "",
                "</details>",
                "",
            ]
    return "\n".join(lines)


def _inline_html(text):
    text = html.escape(str(text), quote=False)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    text = re.sub(r"\[(.+?)\]\((#[\w-]+)\)", r"<a href='\2'>\1</a>", text)
    return re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)


_MIME = {
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".jpg": "image/jpeg",
    ".pdf": None,
}
_CSS = (
    "body{font-family:sans-serif;max-width:70em;margin:auto;padding:1em;line-height:1.4}"
    "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;"
    "padding:.2em .5em;vertical-align:top}th{background:#eee}img{max-width:100%}"
    "figure{margin:1em 0}figcaption{font-style:italic}pre{background:#f6f6f6;"
    "padding:.5em;overflow-x:auto}"
)


def _html(blocks, out_dir, title):
    parts = [
        (
            f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_CSS}</style></head><body>"
        )
    ]
    for kind, *args in blocks:
        if kind == "heading":
            level, text, anchor = args
            parts.append(
                f"<h{level} id='{html.escape(anchor)}'>{_inline_html(text)}</h{level}>"
            )
        elif kind == "text":
            parts.append(f"<p>{_inline_html(args[0])}</p>")
        elif kind == "table":
            header, rows = args
            parts.append(
                "<table><tr>"
                + "".join(f"<th>{_inline_html(h)}</th>" for h in header)
                + "</tr>"
                + "".join(
                    "<tr>"
                    + "".join(f"<td>{_inline_html(c)}</td>" for c in row)
                    + "</tr>"
                    for row in rows
                )
                + "</table>"
            )
        elif kind == "figure":
            path, caption = args
            file = out_dir / path
            mime = _MIME.get(file.suffix.lower())
            if mime and file.is_file():
                data = base64.b64encode(file.read_bytes()).decode("ascii")
                image = f"<img src='data:{mime};base64,{data}' alt='{html.escape(caption)}'>"
            else:
                image = f"<p>(figure file {html.escape(str(path))} is missing)</p>"
            parts.append(
                f"<figure>{image}<figcaption>{_inline_html(caption)}</figcaption></figure>"
            )
        elif kind == "details":
            summary, items = args
            parts.append(
                f"<details><summary>{_inline_html(summary)}</summary><ul>"
                + "".join(
                    f"<li>{_inline_html(label)}: {_inline_html(text)}</li>"
                    for label, text in items
                )
                + "</ul></details>"
            )
        elif kind == "code":
            summary, text = args
            parts.append(
                f"<details><summary>{_inline_html(summary)}</summary>"
                f"<pre>{html.escape(text)}</pre></details>"
            )
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report(out_dir, ledger):
    """Write ``out_dir/report.md`` and the self-contained ``out_dir/report.html``.

    Both start with the ledger's state (complete or not; failed, interrupted,
    stale and never-run experiments) and a summary table (per experiment: its
    state, when it ran, claims by status, run time), then give each
    experiment's figures, each followed by the claims whose source cites its
    figure number, and the claims' notes in a collapsible ``<details>``
    block. The HTML inlines the figures as base64 ``data:`` URIs. Both files
    are replaced atomically.

    Parameters
    ----------
    out_dir : path-like
        The ledger's folder; figure paths in the ledger are relative to it.
    ledger : teleop_drake.claims.Ledger
    """
    out_dir = Path(out_dir)
    blocks = _report_blocks(ledger)
    write_text_atomic(out_dir / "report.md", _markdown(blocks))
    write_text_atomic(out_dir / "report.html", _html(blocks, out_dir, blocks[0][2]))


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
    """``names`` by the run time their earlier ledger records give, longest first
    (unrecorded ones first, in the given order), so that the workers finish together."""

    def seconds(name):
        rec = ledger.experiments.get(name)
        return (
            rec.seconds if rec is not None and math.isfinite(rec.seconds) else math.inf
        )

    return sorted(names, key=lambda n: -seconds(n))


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
