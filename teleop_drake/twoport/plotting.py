"""Matplotlib views of the scattering-domain stability analysis (thesis ch. 3).

Smith chart (fig. 3.7), stability circles in top view (figs 3.11(a), 3.13(a)),
impedance circles and routes (§3.4.1, fig. 3.8), the 3-D stability tunnel
(figs 3.6, 3.13(b), 3.15(a)), and the robust stability parameter γe(ω)
(figs 3.14, 3.15(b)) and Llewellyn's η(ω) (figs 3.10(b), 3.11(b)).

Every function draws on an axes it is given and returns what it drew; none
creates a figure or calls ``pyplot.show``. Reflection coefficients are in the
Γ plane of wave impedance ``b`` (``tp.wave_impedance``), frequencies in rad/s.
"""

from typing import NamedTuple

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm

from ..plotting import COLORS, DASHES, axis_label, format_number
from .bias import impedance_circle, reactance_circle
from .stability import llewellyn_eta, stability_circle
from .terminations import reflection

__all__ = [
    "SmithChartArtists",
    "StabilityTunnelArtists",
    "plot_eta",
    "plot_gamma",
    "plot_impedance_circle",
    "plot_route",
    "plot_stability_circles",
    "plot_stability_tunnel",
    "smith_chart",
]

_N_THETA = 361  # points per drawn circle in 2-D views (1° steps)
_GRID_COLOR = "0.8"  # light grey of the Smith-chart grid
_HALVES = {None: (0.0, 2 * np.pi), "upper": (0.0, np.pi), "lower": (-np.pi, 0.0)}


class SmithChartArtists(NamedTuple):
    """Lines drawn by :func:`smith_chart`.

    Attributes
    ----------
    unit_circle : matplotlib.lines.Line2D
        The unit passivity circle ``|Γe| = 1``.
    real_axis : matplotlib.lines.Line2D
        The diameter ``[-1, 1]``, image of ``Xe = 0``.
    resistance : list of matplotlib.lines.Line2D
        One constant-resistance circle per requested resistance, in order.
    reactance : list of (Line2D, Line2D)
        The ``(+X, -X)`` constant-reactance arcs per requested reactance.
    """

    unit_circle: object
    real_axis: object
    resistance: list
    reactance: list


class StabilityTunnelArtists(NamedTuple):
    """Artists drawn by :func:`plot_stability_tunnel`.

    Attributes
    ----------
    circles : list of mpl_toolkits.mplot3d.art3d.Line3D
        One stability circle per selected frequency with a finite radius.
    omega : ndarray, shape (n_circles,)
        The height (frequency in rad/s) of each circle in ``circles``.
    cylinder : mpl_toolkits.mplot3d.art3d.Poly3DCollection
        The unit passivity cylinder.
    routes : list of mpl_toolkits.mplot3d.art3d.Line3D
        One curve per impedance route, in the order given.
    """

    circles: list
    omega: np.ndarray
    cylinder: object
    routes: list


def _circle(centre, radius, theta):
    """Points ``centre + radius e^{jθ}`` (complex, the shape of ``theta``)."""
    return centre + radius * np.exp(1j * theta)


def _selected(n_freq, every):
    """Indices ``0, every, 2 every, …`` below ``n_freq``, and always the last one.

    The last frequency is kept so that the drawn circles span the whole grid
    (a caption's ``ω_min–ω_max`` is then what is drawn).
    """
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be a positive integer; got {every!r}")
    return np.unique(np.append(np.arange(0, n_freq, every), n_freq - 1))


def _finite_circles(tp, every, side, operator_damping):
    """``(omega, centre, radius)`` of the selected circles with a finite radius."""
    circles = stability_circle(tp, side, operator_damping)
    idx = _selected(tp.n_freq, every)
    idx = idx[np.isfinite(circles.radius[idx])]
    return tp.omega[idx], circles.centre[idx], circles.radius[idx]


def _frequency_series(omega, values):
    """Validate per-frequency ``values`` of shape ``(n_freq,)`` against ``omega``."""
    w = np.asarray(omega, dtype=float)
    v = np.asarray(values)
    if w.ndim != 1 or v.shape != w.shape:
        raise ValueError(
            "omega and the per-frequency values must be 1-D of equal length (n_freq,); "
            f"got shapes {w.shape} and {v.shape}"
        )
    return w, v


def _label_reflection_plane(ax, port="e"):
    """Equal aspect and ``Re(Γ<port>)``, ``Im(Γ<port>)`` axis labels."""
    ax.set_aspect("equal")
    ax.set_xlabel(f"Re(Γ{port})")
    ax.set_ylabel(f"Im(Γ{port})")


def smith_chart(
    ax,
    resistances=(0, 0.25, 0.5, 1, 2),
    reactances=(0.25, 0.5, 1, 2),
    wave_impedance=1.0,
):
    """Draw the Smith-chart grid of the Γe plane, thesis fig. 3.7.

    Constant-resistance circles ``Re Ze = R`` (eq. (3.13): centre
    ``B/(B+1)``, radius ``1/(B+1)``, ``B = R/b``) and constant-reactance arcs
    ``Im Ze = ±X`` (eq. (3.14): centre ``(1, ±1/X)``, radius ``1/|X|``,
    ``X`` normalised by ``b``) clipped to the unit passivity disk, in light grey.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    resistances : sequence of float
        Environment dampings ``R ≥ 0`` in N·s/m.
    reactances : sequence of float
        Reactance magnitudes ``X > 0`` in N·s/m; each gives the ``+X``
        (mass-like, upper) and ``-X`` (spring-like, lower) arc.
    wave_impedance : float
        ``b > 0`` in N·s/m.

    Returns
    -------
    SmithChartArtists
    """
    theta = np.linspace(0.0, 2 * np.pi, _N_THETA)
    grid = {"color": _GRID_COLOR, "linewidth": 0.6, "linestyle": "-"}
    unit = _circle(0.0, 1.0, theta)
    (unit_line,) = ax.plot(
        unit.real, unit.imag, color=_GRID_COLOR, linewidth=1.0, linestyle="-"
    )
    (axis_line,) = ax.plot([-1.0, 1.0], [0.0, 0.0], **grid)
    resistance = []
    for r in resistances:
        pts = _circle(*impedance_circle(r, wave_impedance), theta)
        resistance.append(ax.plot(pts.real, pts.imag, **grid)[0])
    # The arc inside the disk joins Γ = 1 (Z = ∞) to Γ(jX) on the unit circle;
    # it is the shorter arc because the reactance circle is orthogonal to |Γ| = 1.
    t = np.linspace(0.0, 1.0, _N_THETA)
    reactance = []
    for x in reactances:
        pair = []
        for xs in (x, -x):
            centre, radius = reactance_circle(xs, wave_impedance)
            start = np.angle(1.0 - centre)
            end = reflection(1j * xs, wave_impedance)
            sweep = np.angle((end - centre) / (1.0 - centre))
            pts = _circle(centre, radius, start + sweep * t)
            pair.append(ax.plot(pts.real, pts.imag, **grid)[0])
        reactance.append(tuple(pair))
    _label_reflection_plane(ax)
    return SmithChartArtists(unit_line, axis_line, resistance, reactance)


def plot_stability_circles(
    ax,
    tp,
    every=1,
    side="environment",
    operator_damping=0.0,
    cmap="viridis",
    label_frequency=True,
):
    """Draw stability circles in top view, coloured by ω (figs 3.5, 3.11(a), 3.13(a)).

    One circle ``|Γin| = 1`` (eqs. (3.3)–(3.7)) per ``every``-th frequency of
    ``tp`` and the last one, coloured by ω on a log scale, over the unit
    passivity circle. Circles that degenerate to lines (``D = 0``, infinite
    radius) are skipped.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    tp : TwoPort
    every : int
        Draw every ``every``-th frequency of ``tp.omega``, starting at the
        first; the last frequency is always drawn.
    side : {"environment", "operator"}
        Γe-plane (environment) or Γh-plane (operator) circles.
    operator_damping : float or ndarray, shape (n_freq,)
        Operator damping ``P`` in N·s/m for the operator-affected circles (ch. 4),
        see :func:`~teleop_drake.twoport.stability.stability_circle`.
    cmap : str or matplotlib.colors.Colormap
    label_frequency : bool
        Label the lowest- and highest-frequency circles with their ω: the
        labels sit in the upper-left and upper-right corners of the axes, with
        arrows to the circles, so they never overlap each other (the circles
        of a transparent system coincide).

    Returns
    -------
    matplotlib.collections.LineCollection
        The circles, one path each, in the order of ``tp.omega``; its array
        is the drawn ω in rad/s with a log norm: pass it to
        ``Figure.colorbar`` for a colour bar in rad/s.
    """
    omega, centre, radius = _finite_circles(tp, every, side, operator_damping)
    theta = np.linspace(0.0, 2 * np.pi, _N_THETA)
    pts = _circle(centre[:, np.newaxis], radius[:, np.newaxis], theta)
    circles = LineCollection(
        np.stack([pts.real, pts.imag], axis=-1),
        cmap=cmap,
        norm=LogNorm(),
        linewidths=0.8,
    )
    circles.set_array(omega)
    circles.autoscale_None()
    ax.add_collection(circles)
    unit = _circle(0.0, 1.0, theta)
    ax.plot(unit.real, unit.imag, color="k", linewidth=1.0, linestyle="-")
    if label_frequency and omega.size:
        low, high = int(np.argmin(omega)), int(np.argmax(omega))
        corners = [(low, 0.02, "left", 0.75 * np.pi)]
        if high != low:
            corners.append((high, 0.98, "right", 0.25 * np.pi))
        for i, corner, ha, angle in corners:
            tip = centre[i] + radius[i] * np.exp(1j * angle)
            ax.annotate(
                f"ω = {format_number(omega[i])} rad/s",
                (tip.real, tip.imag),
                xytext=(corner, 0.98),
                textcoords="axes fraction",
                ha=ha,
                va="top",
                fontsize="small",
                arrowprops={"arrowstyle": "-", "linewidth": 0.5, "color": "0.3"},
            )
    _label_reflection_plane(ax, "e" if side == "environment" else "h")
    ax.autoscale_view()
    return circles


def plot_impedance_circle(ax, damping, half=None, wave_impedance=1.0, **kw):
    """Draw the impedance circle of constant damping ``Re Ze = damping``, eq. (3.13).

    By Remark 3 (§3.4.1) a damper–spring environment (``Me = 0``) lies on the
    lower half, a mass–damper (``Ke = 0``) on the upper half (fig. 3.12).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    damping : float
        ``Be`` in N·s/m, ``> -b``.
    half : {None, "lower", "upper"}
        ``"lower"``: ``Im Γe ≤ 0`` (spring-like); ``"upper"``: ``Im Γe ≥ 0``
        (mass-like); None: the full circle.
    wave_impedance : float
        ``b > 0`` in N·s/m.
    **kw
        Passed to ``Axes.plot``.

    Returns
    -------
    matplotlib.lines.Line2D
    """
    if half not in _HALVES:
        raise ValueError(f"half must be one of {tuple(_HALVES)}; got {half!r}")
    theta = np.linspace(*_HALVES[half], _N_THETA)
    pts = _circle(*impedance_circle(damping, wave_impedance), theta)
    (line,) = ax.plot(pts.real, pts.imag, **kw)
    return line


def plot_route(ax, omega, gamma, **kw):
    """Draw an impedance route Γe(jω) in top view, §3.4.1 (fig. 3.8).

    The top view of a route of constant damping is its impedance circle.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s at which ``gamma`` is sampled.
    gamma : array_like of complex, shape (n_freq,)
        Reflection coefficients, e.g. from
        :func:`~teleop_drake.twoport.bias.impedance_route`.
    **kw
        Passed to ``Axes.plot``.

    Returns
    -------
    matplotlib.lines.Line2D
    """
    _, g = _frequency_series(omega, gamma)
    (line,) = ax.plot(g.real, g.imag, **kw)
    return line


def plot_stability_tunnel(
    ax3d, tp, every=1, routes=(), n_theta=90, operator_damping=0.0
):
    """Draw the 3-D stability tunnel in (Re Γe, Im Γe, ω), figs 3.6, 3.13(b), 3.15(a).

    Each selected environment stability circle is drawn at height ω, inside a
    translucent unit passivity cylinder ``|Γe| = 1`` spanning ``tp.omega``;
    impedance routes are drawn as curves ``(Re Γe(jω), Im Γe(jω), ω)``.

    Parameters
    ----------
    ax3d : mpl_toolkits.mplot3d.axes3d.Axes3D
        From ``fig.add_subplot(projection="3d")``.
    tp : TwoPort
    every : int
        Draw every ``every``-th frequency of ``tp.omega``; circles with an
        infinite radius (``De = 0``) are skipped.
    routes : sequence of (array_like of complex, shape (n_freq,), str)
        ``(gamma, label)`` pairs: Γe sampled on ``tp.omega`` and a legend label;
        route ``i`` is drawn in house colour ``i + 1`` with dash pattern ``i``
        (:mod:`teleop_drake.plotting`).
    n_theta : int
        Points per circle (and around the cylinder).
    operator_damping : float or ndarray, shape (n_freq,)
        Operator damping ``P`` in N·s/m for the operator-affected tunnel (ch. 4).

    Returns
    -------
    StabilityTunnelArtists
    """
    omega, centre, radius = _finite_circles(tp, every, "environment", operator_damping)
    theta = np.linspace(0.0, 2 * np.pi, n_theta)
    circles = []
    for w, c, r in zip(omega, centre, radius, strict=True):
        pts = _circle(c, r, theta)
        circles.append(
            ax3d.plot(
                pts.real,
                pts.imag,
                np.full(n_theta, w),
                color=COLORS[0],
                linestyle="-",
                alpha=0.45,
                linewidth=0.7,
            )[0]
        )
    grid_theta, grid_omega = np.meshgrid(theta, tp.omega[[0, -1]])
    cylinder = ax3d.plot_surface(
        np.cos(grid_theta),
        np.sin(grid_theta),
        grid_omega,
        color="0.5",
        alpha=0.15,
        linewidth=0,
    )
    drawn = []
    for i, (gamma, label) in enumerate(routes):
        _, g = _frequency_series(tp.omega, gamma)
        drawn.append(
            ax3d.plot(
                g.real,
                g.imag,
                tp.omega,
                label=label,
                linewidth=2.0,
                color=COLORS[(i + 1) % len(COLORS)],
                linestyle=DASHES[i % len(DASHES)],
            )[0]
        )
    if routes:
        ax3d.legend(loc="upper left")  # the empty corner outside the tunnel's box
    ax3d.set_xlabel("Re(Γe)")
    ax3d.set_ylabel("Im(Γe)")
    ax3d.set_zlabel(axis_label("ω", "rad/s"))
    return StabilityTunnelArtists(circles, omega, cylinder, drawn)


def plot_gamma(ax, omega, gamma, label=None, **kw):
    """Plot the robust stability parameter γe(ω), eq. (3.15), figs 3.14 and 3.15(b).

    Linear frequency axis with a zero line: ``γe ≥ 0`` ∀ω means stability
    with every passive operator.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s.
    gamma : array_like, shape (n_freq,)
        γe(ω), e.g. from
        :func:`~teleop_drake.twoport.stability.robust_stability_parameter`.
    label : str, optional
        Legend label.
    **kw
        Passed to ``Axes.plot``.

    Returns
    -------
    matplotlib.lines.Line2D
    """
    w, g = _frequency_series(omega, gamma)
    (line,) = ax.plot(w, g, label=label, **kw)
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel(axis_label("ω", "rad/s"))
    ax.set_ylabel("γe")
    return line


def plot_eta(ax, tp, **kw):
    """Plot Llewellyn's stability parameter η(ω), figs 3.10(b) and 3.11(b).

    Log frequency axis with a dashed line at ``η = 1``, the absolute-stability
    limit (Theorem 2).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    tp : TwoPort
    **kw
        Passed to ``Axes.semilogx``.

    Returns
    -------
    matplotlib.lines.Line2D
    """
    (line,) = ax.semilogx(tp.omega, llewellyn_eta(tp), **kw)
    ax.axhline(1.0, color="k", linestyle="--", linewidth=0.8)
    ax.set_xlabel(axis_label("ω", "rad/s"))
    ax.set_ylabel("η")
    return line
