"""The report of a claims ledger: ``report.md`` and a self-contained ``report.html``.

:func:`write_report` builds the report once as a list of blocks (the ledger's
state, a summary table, per experiment its figures each followed by the claims
that cite it, and the claims' notes) and renders it twice, as Markdown and as
HTML with the figures inlined. :func:`teleop_drake.reproduce.run_experiments`
rewrites it with the ledger after every experiment.
"""

import base64
import html
import math
import re
from pathlib import Path

from .atomic_io import write_text_atomic
from .claims import STATUSES

__all__ = ["write_report"]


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
