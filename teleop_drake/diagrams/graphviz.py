"""Diagram graphs for documentation: ``.dot`` always, SVG/PNG through Graphviz's ``dot``.

Drake's ``GetGraphvizString`` lays the graph out left to right; with
``max_depth=1`` the named-port blocks of a teleoperation diagram show as one
node each (ports by name), and instrumentation — loggers by default, constant
sources on request — can be left out so the graph reads like the signal-flow
sketch of :mod:`teleop_drake.diagrams.teleoperation`.
"""

import re
import shutil
import subprocess
from pathlib import Path

__all__ = ["WriteDiagramGraphviz", "hide_systems"]

_RENDERED = (".svg", ".png", ".pdf")
_NODE = re.compile(r"^(s\d+) \[shape=none.*?^>\];\n", re.DOTALL | re.MULTILINE)
_EDGE = re.compile(r"^(s\w+):\w+(?::\w)? -> (s\w+):\w+(?::\w)?\n", re.MULTILINE)


def hide_systems(dot, kinds):
    """Remove the nodes of the given Drake classes, and what only fed them, from a graph.

    Parameters
    ----------
    dot : str
        ``Diagram.GetGraphvizString()`` output.
    kinds : sequence of str
        Class names as Drake prints them (``"VectorLogSink"``,
        ``"ConstantVectorSource"``, …).

    Returns
    -------
    str
        The graph without those nodes and their edges; a node left with
        inputs but no outgoing edge because its only consumers were hidden
        (e.g. a signal bundle made for a logger) is removed too.
    """
    nodes = {m.group(1): m.group(0) for m in _NODE.finditer(dot)}
    hidden = {
        n
        for n, text in nodes.items()
        if any(f"<B>{kind}</B>" in text for kind in kinds)
    }
    edges = [(m.group(0), m.group(1), m.group(2)) for m in _EDGE.finditer(dot)]
    while True:
        kept = [e for e in edges if e[1] not in hidden and e[2] not in hidden]
        feeding = {e[1] for e in edges}
        dead = {
            n
            for n in nodes
            if n in feeding and n not in hidden and not any(e[1] == n for e in kept)
        }
        if not dead:
            break
        hidden |= dead
    for n in hidden:
        dot = dot.replace(nodes[n], "")
    for text, src, dst in edges:
        if src in hidden or dst in hidden:
            dot = dot.replace(text, "", 1)
    return dot


def WriteDiagramGraphviz(diagram, path, max_depth=1, hide=("VectorLogSink",)):
    """Write ``diagram``'s graph to ``path``.

    Parameters
    ----------
    diagram : Diagram
    path : path-like
        ``.dot`` (always possible), or ``.svg``/``.png``/``.pdf`` — then the
        ``.dot`` source is written beside it and rendered by Graphviz's ``dot``
        (Debian package ``graphviz``; ``.ci/run`` installs it).
    max_depth : int
        Depth of nested diagrams to expand (Drake's ``GetGraphvizString``).
    hide : sequence of str
        Drake class names left out (:func:`hide_systems`); ``()`` shows all.

    Returns
    -------
    list of Path
        The files written (the ``.dot`` first).

    Raises
    ------
    RuntimeError
        A rendered format was asked for and ``dot`` is not installed or fails.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix != ".dot" and suffix not in _RENDERED:
        raise ValueError(
            f"path must end in .dot, {', '.join(_RENDERED)}; got {path.name!r}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    dot_path = path if suffix == ".dot" else path.with_suffix(".dot")
    full = diagram.GetGraphvizString(max_depth=max_depth)
    dot = hide_systems(full, hide) if hide else full
    if suffix not in _RENDERED:
        dot_path.write_text(dot, encoding="utf-8")
        return [dot_path]
    exe = shutil.which("dot")
    if exe is None:
        raise RuntimeError(
            f"rendering {suffix} needs Graphviz's `dot` (apt-get install graphviz); "
            f"the source is in {dot_path}"
        )
    # Graphviz 2.42's spline router drops some feedback edges (command -> plant)
    # of one layout or another: `newrank` (whole-graph ranking) avoids it for
    # most graphs; the first layout that renders is kept, the hidden blocks
    # shown again only if no layout without them renders
    errors = []
    for variant in (
        g.replace("rankdir=LR\n", f"rankdir=LR\n{rank}", 1)
        for g in dict.fromkeys((dot, full))
        for rank in ("newrank=true\n", "")
    ):
        dot_path.write_text(variant, encoding="utf-8")
        run = subprocess.run(
            [exe, f"-T{suffix[1:]}", str(dot_path), "-o", str(path)],
            check=False,
            capture_output=True,
            text=True,
        )
        if run.returncode == 0:
            return [dot_path, path]
        errors.append(run.stderr.strip().splitlines()[-1:])
    raise RuntimeError(f"Graphviz `dot` could not render {dot_path}: {errors}")
