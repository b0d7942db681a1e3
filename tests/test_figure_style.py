"""The house figure style (teleop_drake.plotting) and FigureWriter's outputs.

Structural tests: sizes, styles and formats are exact (no round-off involved);
label placement is checked on rendered extents (pixels), where overlaps are
whole text heights, far above any rendering jitter.
"""

import ast
from itertools import pairwise
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from teleop_drake import plotting
from teleop_drake.reproduce import FigureWriter

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.fixture
def writer(tmp_path):
    return FigureWriter(tmp_path / "figs")


def test_page_widths_and_heights():
    assert plotting.figsize(1) == (3.5, 3.5 * 0.75)
    assert plotting.figsize(2, aspect=0.5) == (7.16, 3.58)
    assert plotting.figsize(2, height=2.0) == (7.16, 2.0)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"columns": 3}, "columns"),
        ({"aspect": 0}, "aspect"),
        ({"height": -1.0}, "height"),
    ],
)
def test_figsize_rejects_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        plotting.figsize(**kw)


def test_series_differ_in_colour_and_dash_pattern():
    """Greyscale-safe: any two of the first seven series differ in dash pattern."""
    styles = [plotting.series(i) for i in range(len(plotting.COLORS))]
    assert len({s["color"] for s in styles}) == len(styles)
    assert len({str(s["linestyle"]) for s in styles}) == len(styles)
    assert plotting.series(len(plotting.COLORS)) == styles[0]


def test_default_cycle_is_the_house_colours_and_explicit_colours_stay_solid(writer):
    fig, ax = plotting.subplots(columns=1)
    lines = [ax.plot([0, 1], [i, i])[0] for i in range(3)]
    for i, line in enumerate(lines):
        assert matplotlib.colors.same_color(line.get_color(), plotting.COLORS[i])
    # No dash pattern in the cycle: a line given only a colour is solid whatever
    # the call order, so an experiment's legend matches its lines.
    assert [
        ax.plot([0, 1], [0, 1], color="k")[0].get_linestyle() for _ in range(3)
    ] == ["-"] * 3
    plt.close(fig)


def test_axis_labels_and_ranges():
    assert plotting.axis_label("ω", "rad/s") == "ω (rad/s)"
    assert plotting.axis_label("η") == "η"
    omega = np.logspace(-2, 3, 400)
    assert plotting.format_range(omega, "rad/s") == "0.01–1000 rad/s"
    # every 10th of the grid stops below 1000: the caption says so
    assert plotting.format_range(omega[::10], "rad/s") == "0.01–771 rad/s"
    assert plotting.format_range([np.nan, 2.5e4, 3.0]) == "3–2.5e+04"
    with pytest.raises(ValueError, match="finite"):
        plotting.format_range([np.nan])
    with pytest.raises(ValueError, match="finite"):
        plotting.format_number(np.inf)


def test_writer_saves_png_and_pdf_with_the_caption(writer):
    fig, ax = plotting.subplots(columns=1)
    ax.plot([0, 1], [0, 1])
    png = writer.save(fig, "fig_x.png", "A caption.")
    pdf = png.with_suffix(".pdf")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert writer.figures == [(png, "A caption.")]
    assert not plt.fignum_exists(fig.number)


def test_writer_output_is_reproducible(writer):
    """No timestamps: rerunning an experiment rewrites identical files."""
    contents = []
    for _ in range(2):
        fig, ax = plotting.subplots(columns=1)
        ax.plot([0, 1], [1, 0], label="a")
        writer.save(fig, "same", "Same figure.")
        contents.append([p.read_bytes() for p in writer.paths("same")])
    assert contents[0] == contents[1]


def _busy_figure(layout):
    """Two axes, a log axis, a 3-D-free figure legend outside: what the experiments draw."""
    fig, axes = plotting.subplots(1, 2, columns=2, layout=layout)
    w = np.logspace(-1, 3, 50)
    for i, ax in enumerate(axes):
        ax.semilogx(w, np.sin(i + np.log(w)), label=f"series {i}", **plotting.series(i))
        ax.set_xlabel(plotting.axis_label("ω", "rad/s"))
        ax.set_title(f"panel {i}")
    axes[0].set_ylabel(plotting.axis_label("force", "N"))
    plotting.legend_outside(fig)
    return fig


@pytest.mark.parametrize("layout", ["constrained", None])
def test_writer_png_is_the_tight_savefig_byte_for_byte(writer, tmp_path, layout):
    """One layout and one box for every format: the PNG is what ``savefig(bbox_inches="tight")``
    writes, byte for byte, and the figure keeps its layout engine for later use."""
    fig = _busy_figure(layout)
    reference = tmp_path / "ref.png"
    fig.savefig(
        reference, dpi=writer.dpi, bbox_inches="tight", metadata={"Software": None}
    )
    plt.close(fig)
    fig = _busy_figure(layout)
    engine = fig.get_layout_engine()
    png = writer.save(fig, "busy", "A busy figure.")
    assert png.read_bytes() == reference.read_bytes()
    assert fig.get_layout_engine() is engine
    assert png.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"


@pytest.mark.parametrize("caption", ["", "   "])
def test_writer_requires_a_caption(writer, caption):
    fig = plt.figure()
    with pytest.raises(ValueError, match="caption"):
        writer.save(fig, "x.png", caption)
    plt.close(fig)


def test_writer_formats_start_with_png(tmp_path):
    with pytest.raises(ValueError, match="formats"):
        FigureWriter(tmp_path, formats=("pdf",))
    assert [
        p.name for p in FigureWriter(tmp_path, formats=("png", "svg")).paths("a.png")
    ] == ["a.png", "a.svg"]


def test_direct_labels_do_not_overlap():
    fig, ax = plotting.subplots(columns=1)
    lines = [
        ax.plot([0, 1], [0, 1 + 1e-3 * i], label=f"curve {i}")[0] for i in range(5)
    ]
    texts = plotting.label_lines(ax, lines)
    fig.canvas.draw()
    boxes = sorted((t.get_window_extent() for t in texts), key=lambda b: b.y0)
    assert all(lower.y1 <= upper.y0 + 0.5 for lower, upper in pairwise(boxes))
    assert [t.get_text() for t in texts] == [f"curve {i}" for i in range(5)]
    assert all(b.x0 >= ax.bbox.x1 for b in boxes), "labels must sit right of the data"
    plt.close(fig)


def test_legend_outside_the_axes():
    fig, ax = plotting.subplots(columns=1)
    ax.plot([0, 1], [0, 1], label="a")
    for where in ("right", "below"):
        legend = plotting.legend_outside(ax, where=where)
        fig.canvas.draw()
        box = legend.get_window_extent()
        assert box.x0 >= ax.bbox.x1 if where == "right" else box.y1 <= ax.bbox.y0
    with pytest.raises(ValueError, match="where"):
        plotting.legend_outside(ax, where="inside")
    plt.close(fig)


def _calls(tree, name):
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr == name
    ]


@pytest.mark.parametrize(
    "script", sorted(EXPERIMENTS.glob("*.py")), ids=lambda p: p.name
)
def test_experiments_save_figures_only_through_figure_writer(script):
    """Every experiment figure gets the house style and both formats."""
    tree = ast.parse(script.read_text(encoding="utf-8"))
    assert not _calls(tree, "savefig"), (
        f"{script.name} calls savefig outside FigureWriter"
    )
