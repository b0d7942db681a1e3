"""House style of the teleop-drake figures: sizes, fonts, greyscale-safe lines, labels.

Every experiment draws through this module (and saves through
:class:`~teleop_drake.reproduce.FigureWriter`, which applies :func:`rc_params`),
so the figures of all chapters share one look that prints well in a paper:

* widths of a one-column (3.5 in) and a two-column (7.16 in) page, the IEEE
  and Elsevier text widths, at which the 8-pt text reads at its printed size;
* series styles that differ in colour (the Okabe–Ito colour-blind-safe
  palette) *and* in dash pattern, so curves stay distinct in greyscale;
* legends outside the data (:func:`legend_outside`) or direct labels at the
  line ends (:func:`label_lines`);
* axis labels written one way, ``quantity (unit)`` (:func:`axis_label`), and
  caption ranges from the data actually drawn (:func:`format_range`).

Nothing here changes matplotlib's global state except :func:`apply_style`.
"""

import math

import numpy as np

__all__ = [
    "COLORS",
    "DASHES",
    "ONE_COLUMN",
    "TWO_COLUMN",
    "apply_style",
    "axis_label",
    "figsize",
    "format_number",
    "format_range",
    "label_lines",
    "legend_outside",
    "rc_params",
    "series",
    "subplots",
]

ONE_COLUMN = 3.5  # in, single-column text width (IEEE, Elsevier: 88–90 mm)
TWO_COLUMN = 7.16  # in, full text width of a two-column page (IEEE: 182 mm)
FONT_SIZE = 8.0  # pt, tick labels, legends and annotations
LABEL_SIZE = 8.5  # pt, axis labels
TITLE_SIZE = 9.0  # pt, panel titles
PNG_DPI = 200  # dots per inch of the raster copy (1432 px across two columns)

#: Okabe & Ito (2008) colour-blind-safe palette without its black (kept for
#: references and truths: thesis values, zero lines, actual parameters).
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#56B4E9", "#E69F00", "#F0E442")
#: Dash patterns paired with :data:`COLORS`: each of the first seven series
#: differs from every other in colour and in dash pattern.
DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (3, 1, 1, 1)))


def rc_params():
    """The house style as matplotlib rcParams.

    Returns
    -------
    dict
        Font sizes (pt), line widths (pt), the colour cycle :data:`COLORS`
        (pair it with :data:`DASHES` through :func:`series`), light grids (where an axes asks for
        one), frameless legends, and
        the save settings (PNG at 200 dpi, tight bounding box, PDF fonts
        embedded as TrueType so text stays text).
    """
    from cycler import cycler

    return {
        "font.size": FONT_SIZE,
        "axes.titlesize": TITLE_SIZE,
        "axes.labelsize": LABEL_SIZE,
        "xtick.labelsize": FONT_SIZE,
        "ytick.labelsize": FONT_SIZE,
        "legend.fontsize": FONT_SIZE - 0.5,
        "figure.titlesize": TITLE_SIZE + 0.5,
        # Colours only: a dash pattern in the cycle would also be drawn for lines
        # given an explicit colour, varying with call order; use series(i).
        "axes.prop_cycle": cycler(color=COLORS),
        "axes.linewidth": 0.6,
        "grid.linewidth": 0.4,
        "grid.alpha": 0.5,
        "lines.linewidth": 1.0,
        "lines.markersize": 3.5,
        "xtick.major.width": 0.6,
        "ytick.major.width": 0.6,
        "legend.frameon": False,
        "legend.handlelength": 2.6,
        "figure.dpi": 100,
        "figure.figsize": figsize(1),
        "savefig.dpi": PNG_DPI,
        "savefig.bbox": "tight",
        "savefig.pad_inches": 0.03,
        "pdf.fonttype": 42,
        "svg.fonttype": "none",
        "svg.hashsalt": "teleop-drake",  # stable SVG ids across reruns
        "image.cmap": "viridis",
    }


def apply_style():
    """Set matplotlib's rcParams to :func:`rc_params` (for the rest of the process)."""
    import matplotlib

    matplotlib.rcParams.update(rc_params())


def figsize(columns=1, aspect=0.75, height=None):
    """Figure size for a one- or two-column page.

    Parameters
    ----------
    columns : {1, 2}
        Width :data:`ONE_COLUMN` (3.5 in) or :data:`TWO_COLUMN` (7.16 in).
    aspect : float
        Height over width, ``> 0`` (ignored when ``height`` is given).
    height : float, optional
        Height in inches, ``> 0``.

    Returns
    -------
    (float, float)
        Width and height in inches.
    """
    if columns not in (1, 2):
        raise ValueError(f"columns must be 1 or 2; got {columns!r}")
    width = ONE_COLUMN if columns == 1 else TWO_COLUMN
    if height is None:
        if not aspect > 0:
            raise ValueError(f"aspect must be > 0; got {aspect!r}")
        return width, width * aspect
    if not height > 0:
        raise ValueError(f"height must be > 0 inches; got {height!r}")
    return width, float(height)


def subplots(nrows=1, ncols=1, *, columns=2, aspect=None, height=None, **kw):
    """``pyplot.subplots`` at a page width with constrained layout.

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes.
    columns : {1, 2}
        Page width, see :func:`figsize`.
    aspect : float, optional
        Height over width; default ``0.75 nrows/ncols`` clipped to [0.3, 1.3].
    height : float, optional
        Height in inches (overrides ``aspect``).
    **kw
        Passed to ``pyplot.subplots`` (``sharex``, ``subplot_kw``, ...).

    Returns
    -------
    (matplotlib.figure.Figure, Axes or ndarray of Axes)
    """
    import matplotlib.pyplot as plt

    if aspect is None:
        aspect = min(1.3, max(0.3, 0.75 * nrows / ncols))
    kw.setdefault("layout", "constrained")
    return plt.subplots(nrows, ncols, figsize=figsize(columns, aspect, height), **kw)


def series(i):
    """Line style of the ``i``-th series: ``{"color", "linestyle"}`` from the house cycle.

    Parameters
    ----------
    i : int
        Series index ``≥ 0`` (wraps after seven).

    Returns
    -------
    dict
        Keyword arguments for ``Axes.plot``.
    """
    k = int(i) % len(COLORS)
    return {"color": COLORS[k], "linestyle": DASHES[k]}


def axis_label(quantity, unit=""):
    """An axis label in the one house form ``"quantity (unit)"``.

    Parameters
    ----------
    quantity : str
        Name or symbol, e.g. ``"ω"``, ``"force"``.
    unit : str
        SI unit, e.g. ``"rad/s"``; empty for a dimensionless quantity.

    Returns
    -------
    str
    """
    return f"{quantity} ({unit})" if unit else quantity


def format_number(x, digits=3):
    """``x`` to ``digits`` significant digits without exponent or trailing zeros.

    Parameters
    ----------
    x : float
        Finite value.
    digits : int
        Significant digits, ``≥ 1``.

    Returns
    -------
    str
        E.g. ``0.01``, ``771``, ``1000``, ``2.5e+04`` for values ≥ 1e4.
    """
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"x must be finite; got {x!r}")
    if x != 0 and abs(x) >= 1e4:
        return f"{x:.{digits}g}"
    return np.format_float_positional(x, digits, fractional=False, trim="-")


def format_range(values, unit="", digits=3):
    """The range ``min–max unit`` of the values actually drawn, for a caption.

    Parameters
    ----------
    values : array_like
        The plotted abscissae or frequencies (non-finite entries ignored).
    unit : str
        Unit appended after the range.
    digits : int
        Significant digits of each end.

    Returns
    -------
    str
        E.g. ``"0.01–1000 rad/s"``.
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("values must contain at least one finite entry")
    text = f"{format_number(v.min(), digits)}–{format_number(v.max(), digits)}"
    return f"{text} {unit}" if unit else text


def legend_outside(target, handles=None, labels=None, where="right", ncols=1, **kw):
    """A legend outside the data: beside or below an axes, or outside a figure.

    Parameters
    ----------
    target : matplotlib.axes.Axes or matplotlib.figure.Figure
        An axes gets the legend just outside its right edge or below its
        x-axis label; a figure (with constrained layout) gets it outside its
        axes grid, where the layout engine leaves room.
    handles, labels : list, optional
        Default: the artists with labels (of all axes for a figure, each
        label once); given handles without labels use their own labels.
    where : {"right", "below"}
        Side.
    ncols : int
        Legend columns.
    **kw
        Passed to ``legend``.

    Returns
    -------
    matplotlib.legend.Legend
    """
    from matplotlib.figure import Figure

    if where not in ("right", "below"):
        raise ValueError(f"where must be 'right' or 'below'; got {where!r}")
    if handles is None:
        if isinstance(target, Figure):
            seen = {}
            for ax in target.axes:
                for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                    seen.setdefault(lab, h)
            handles, labels = list(seen.values()), list(seen)
        else:
            handles, labels = target.get_legend_handles_labels()
    elif labels is None:
        labels = [h.get_label() for h in handles]
    if isinstance(target, Figure):
        loc = "outside right upper" if where == "right" else "outside lower center"
        return target.legend(handles, labels, loc=loc, ncols=ncols, **kw)
    if where == "right":
        return target.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            ncols=ncols,
            **kw,
        )
    return target.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.18),
        borderaxespad=0.0,
        ncols=ncols,
        **kw,
    )


def label_lines(ax, lines, labels=None, spacing=1.15):
    """Direct labels at the right end of each line, pushed apart so none overlap.

    Each label is written in its line's colour just right of the axes, at the
    height of the line's last finite point, then nudged vertically so that
    neighbouring labels are at least ``spacing`` text heights apart.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose limits are final (call after setting limits and scales).
    lines : sequence of matplotlib.lines.Line2D
    labels : sequence of str, optional
        Default: each line's label.
    spacing : float
        Minimum distance between label centres, in font heights.

    Returns
    -------
    list of matplotlib.text.Text
    """
    labels = [ln.get_label() for ln in lines] if labels is None else list(labels)
    if len(labels) != len(lines):
        raise ValueError(
            f"labels must match lines: {len(labels)} labels, {len(lines)} lines"
        )
    if not lines:
        return []
    ax.get_xlim(), ax.get_ylim()  # apply pending autoscaling before reading transData
    to_axes = ax.transAxes.inverted()
    heights = []
    for ln in lines:
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        ok = np.isfinite(x) & np.isfinite(y)
        if not ok.any():
            heights.append(np.nan)
            continue
        px = ax.transData.transform((x[ok][-1], y[ok][-1]))
        heights.append(to_axes.transform(px)[1])
    heights = np.clip(np.asarray(heights), 0.0, 1.0)
    fontsize = ax.figure.dpi / 72.0 * FONT_SIZE
    step = spacing * fontsize / max(ax.bbox.height, 1.0)
    order = np.argsort(np.nan_to_num(heights, nan=-1.0))
    placed = np.empty_like(heights)
    previous = -np.inf
    for k in order:
        h = heights[k] if np.isfinite(heights[k]) else 0.0
        placed[k] = previous = max(h, previous + step)
    overflow = max(0.0, placed.max() - 1.0)
    placed -= min(overflow, max(0.0, placed.min()))
    return [
        ax.text(
            1.02,
            placed[k],
            labels[k],
            transform=ax.transAxes,
            color=ln.get_color(),
            va="center",
            ha="left",
            fontsize=FONT_SIZE,
            clip_on=False,
        )
        for k, ln in enumerate(lines)
    ]
