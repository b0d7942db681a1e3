"""Tests of teleop_drake.twoport.plotting: the drawn geometry is the library's.

Closed-form geometry (eqs. (3.13), (3.14), stability circles (3.3)–(3.7)) is
checked to 1e-12: the points are ``c + r e^{jθ}`` in double precision with
``|c|, r ≲ 1``, so only a few ULPs of round-off are expected.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import LogNorm

from teleop_drake.twoport import TransferFunction as T
from teleop_drake.twoport import (
    TwoPort,
    four_channel_network,
    impedance_circle,
    impedance_route,
    llewellyn_eta,
    reactance_circle,
    reflection,
    robust_stability_parameter,
    stability_circle,
    transparency_optimized,
)
from teleop_drake.twoport.plotting import (
    plot_eta,
    plot_gamma,
    plot_impedance_circle,
    plot_route,
    plot_stability_circles,
    plot_stability_tunnel,
    smith_chart,
)

ATOL = 1e-12  # closed-form geometry, see the module docstring
OMEGA = np.logspace(-2, 3, 50)


@pytest.fixture(scope="module")
def tp():
    """TOC without acceleration, thesis §3.7.1 (fig. 3.11)."""
    arch = transparency_optimized(
        T([0.7, 0]), T([0.5, 0]), T.pd(29.4, 630), T.pd(1300, 25000), acceleration=False
    )
    return four_channel_network(OMEGA, arch)


@pytest.fixture
def ax():
    fig, ax = plt.subplots()
    yield ax
    plt.close(fig)


@pytest.fixture
def ax3d():
    fig = plt.figure()
    yield fig.add_subplot(projection="3d")
    plt.close(fig)


def xy(line):
    return line.get_xdata() + 1j * line.get_ydata()


def assert_on_circle(points, centre, radius):
    np.testing.assert_allclose(np.abs(points - centre), radius, rtol=0, atol=ATOL)


def with_line_circles(tp, step):
    """``tp`` with ``H = I`` (so ``S = 0``, ``D = 0``) at every ``step``-th frequency."""
    h = tp.h.copy()
    h[::step] = np.eye(2)
    return TwoPort(tp.omega, h, tp.wave_impedance)


# --- stability circles, top view ----------------------------------------------


def test_one_path_per_selected_finite_circle(tp, ax):
    degenerate = with_line_circles(tp, 5)
    assert np.isinf(stability_circle(degenerate).radius[::5]).all()
    lines = plot_stability_circles(ax, degenerate, every=2)
    # Selected 0, 2, …, 48 and the last, 49 (26); infinite at 0, 10, 20, 30, 40 (5).
    selected = [i for i in [*range(0, 50, 2), 49] if i % 10]
    assert len(lines.get_segments()) == len(selected) == 21
    np.testing.assert_array_equal(lines.get_array(), OMEGA[selected])


@pytest.mark.parametrize(
    "side, damping", [("environment", 0.0), ("operator", 0.0), ("environment", 2.0)]
)
def test_drawn_circles_are_the_stability_circles(tp, ax, side, damping):
    lines = plot_stability_circles(ax, tp, side=side, operator_damping=damping)
    circle = stability_circle(tp, side, damping)
    segments = lines.get_segments()
    assert len(segments) == tp.n_freq
    for k in (0, 17, tp.n_freq - 1):
        points = segments[k][:, 0] + 1j * segments[k][:, 1]
        assert_on_circle(points, circle.centre[k], circle.radius[k])
        # Equally spaced points (closing point dropped) average to the centre.
        np.testing.assert_allclose(
            points[:-1].mean(), circle.centre[k], rtol=0, atol=ATOL
        )
    plane = "e" if side == "environment" else "h"
    assert (ax.get_xlabel(), ax.get_ylabel()) == (f"Re(Γ{plane})", f"Im(Γ{plane})")


def test_mappable_spans_the_whole_grid_in_rad_per_s(tp, ax):
    # every = 7 does not divide 49: the last frequency is still drawn, so the
    # colour bar (log scale, rad/s) spans the grid a caption states.
    lines = plot_stability_circles(ax, tp, every=7)
    colorbar = ax.figure.colorbar(lines, ax=ax)
    assert (colorbar.mappable.norm.vmin, colorbar.mappable.norm.vmax) == (
        OMEGA[0],
        OMEGA[49],
    )
    assert isinstance(colorbar.mappable.norm, LogNorm)


def test_unit_circle_drawn(tp, ax):
    plot_stability_circles(ax, tp, every=10)
    (unit,) = ax.get_lines()
    assert_on_circle(xy(unit), 0.0, 1.0)


@pytest.mark.parametrize(
    "label, expected",
    [
        (True, {"ω = 0.01 rad/s", "ω = 1000 rad/s"}),
        (False, set()),
    ],
)
def test_frequency_labels_on_extreme_circles(tp, ax, label, expected):
    plot_stability_circles(ax, tp, label_frequency=label)
    assert {t.get_text() for t in ax.texts} == expected


def test_frequency_labels_do_not_overlap_when_circles_coincide(ax):
    """TOC with acceleration: every circle is the unit circle (§3.7.1, fig. 3.10(a))."""
    same = TwoPort(OMEGA, np.broadcast_to([[0.5, 1.0], [-1.0, 0.0]], (50, 2, 2)).copy())
    plot_stability_circles(ax, same, every=5)
    ax.figure.canvas.draw()
    low, high = (t.get_window_extent() for t in ax.texts)
    assert low.x1 < high.x0, "the ω labels overlap"
    assert all(ax.bbox.contains(*corner) for t in (low, high) for corner in t.corners())


@pytest.mark.parametrize("every", [0, -1, 1.5, True])
def test_every_must_be_a_positive_integer(tp, ax, every):
    with pytest.raises(ValueError, match="every"):
        plot_stability_circles(ax, tp, every=every)


# --- Smith chart, fig. 3.7 ------------------------------------------------------


def test_smith_chart_resistance_circles_eq_3_13(ax):
    chart = smith_chart(ax, wave_impedance=2.0)
    assert_on_circle(xy(chart.unit_circle), 0.0, 1.0)
    for r, line in zip((0, 0.25, 0.5, 1, 2), chart.resistance, strict=True):
        bn = r / 2.0
        assert_on_circle(xy(line), bn / (bn + 1), 1 / (bn + 1))
    # R = 2 N·s/m at b = 2 is B = 1: centre 1/2, radius 1/2, through Γ = 0 and Γ = 1.
    unit_b = xy(chart.resistance[4])
    assert np.abs(unit_b).min() < ATOL
    assert np.abs(unit_b - 1).min() < ATOL
    labels = (ax.get_xlabel(), ax.get_ylabel(), ax.get_aspect())
    assert labels == ("Re(Γe)", "Im(Γe)", 1.0)


def test_smith_chart_reactance_arcs_eq_3_14_inside_the_disk(ax):
    chart = smith_chart(ax, reactances=(0.25, 0.5, 1, 2, 50))
    assert len(chart.reactance) == 5
    for x, pair in zip((0.25, 0.5, 1, 2, 50), chart.reactance, strict=True):
        for xs, line in zip((x, -x), pair, strict=True):
            points = xy(line)
            assert_on_circle(points, *reactance_circle(xs))
            assert np.all(np.abs(points) <= 1 + ATOL)
            assert np.all(np.sign(points.imag[1:-1]) == np.sign(xs))
            # From Z = ∞ (Γ = 1) to the pure reactance Z = jX on |Γ| = 1.
            np.testing.assert_allclose(
                points[[0, -1]], [1.0, reflection(1j * xs)], rtol=0, atol=ATOL
            )


def test_smith_chart_real_axis_is_x_zero(ax):
    chart = smith_chart(ax)
    np.testing.assert_array_equal(xy(chart.real_axis), [-1.0, 1.0])


# --- impedance circles and routes, §3.4.1 ------------------------------------------


@pytest.mark.parametrize("half", [None, "lower", "upper"])
def test_impedance_circle_halves(ax, half):
    line = plot_impedance_circle(ax, 1.45, half=half, wave_impedance=1.0, color="r")
    points = xy(line)
    assert_on_circle(points, *impedance_circle(1.45))
    assert line.get_color() == "r"
    if half == "lower":
        assert points.imag.max() <= ATOL
    elif half == "upper":
        assert points.imag.min() >= -ATOL
    else:
        assert points.imag.min() < -0.4 and points.imag.max() > 0.4


def test_impedance_circle_rejects_unknown_half(ax):
    with pytest.raises(ValueError, match="half"):
        plot_impedance_circle(ax, 1.0, half="left")


def test_route_data_and_remark_3(ax):
    """A damper–spring route lies on the lower half of its damping circle (Remark 3)."""
    gamma = impedance_route(OMEGA, damping=10.0, stiffness=0.7)
    line = plot_route(ax, OMEGA, gamma, label="Ze = 10 + 0.7/s")
    np.testing.assert_array_equal(xy(line), gamma)
    assert line.get_label() == "Ze = 10 + 0.7/s"
    assert_on_circle(xy(line), *impedance_circle(10.0))
    assert xy(line).imag.max() <= 0


def test_route_shape_must_match_omega(ax):
    with pytest.raises(ValueError, match="n_freq"):
        plot_route(ax, OMEGA, np.zeros(OMEGA.size - 1, complex))


# --- stability tunnel, figs 3.6, 3.13(b), 3.15(a) ----------------------------------


def test_tunnel_circles_at_their_frequencies(tp, ax3d):
    routes = [
        (impedance_route(OMEGA, damping=0.0, stiffness=264.0), "Be = 0, Ke = 264"),
        (impedance_route(OMEGA, damping=10.0), "Be = 10"),
    ]
    artists = plot_stability_tunnel(ax3d, tp, every=4, routes=routes, n_theta=30)
    circle = stability_circle(tp)
    selected = np.append(np.arange(0, 50, 4), 49)  # the last frequency is always drawn
    assert len(artists.circles) == selected.size
    np.testing.assert_array_equal(artists.omega, OMEGA[selected])
    for k, line in zip(selected, artists.circles, strict=True):
        x, y, z = line.get_data_3d()
        assert x.size == 30
        np.testing.assert_array_equal(z, OMEGA[k])
        assert_on_circle(x + 1j * y, circle.centre[k], circle.radius[k])
    for (gamma, label), line in zip(routes, artists.routes, strict=True):
        x, y, z = line.get_data_3d()
        np.testing.assert_array_equal(x + 1j * y, gamma)
        np.testing.assert_array_equal(z, OMEGA)
        assert line.get_label() == label
    assert artists.cylinder in ax3d.collections
    assert ax3d.get_zlabel() == "ω (rad/s)"


def test_tunnel_skips_infinite_circles(tp, ax3d):
    artists = plot_stability_tunnel(ax3d, with_line_circles(tp, 5))
    assert len(artists.circles) == 40
    assert not np.isin(artists.omega, OMEGA[::5]).any()


# --- γe and η ----------------------------------------------------------------


def test_gamma_line_and_zero_line(tp, ax):
    gamma = robust_stability_parameter(tp, 10.0 + 0.7 / (1j * OMEGA))
    line = plot_gamma(ax, OMEGA, gamma, label="Ze = 10 + 0.7/s")
    np.testing.assert_array_equal(line.get_xdata(), OMEGA)
    np.testing.assert_array_equal(line.get_ydata(), gamma)
    assert line.get_label() == "Ze = 10 + 0.7/s"
    assert any(np.array_equal(other.get_ydata(), [0, 0]) for other in ax.get_lines())
    labels = (ax.get_xscale(), ax.get_xlabel(), ax.get_ylabel())
    assert labels == ("linear", "ω (rad/s)", "γe")


def test_eta_line_and_unity_line(tp, ax):
    line = plot_eta(ax, tp)
    np.testing.assert_array_equal(line.get_xdata(), OMEGA)
    np.testing.assert_array_equal(line.get_ydata(), llewellyn_eta(tp))
    unity = [other for other in ax.get_lines() if other is not line]
    assert len(unity) == 1
    np.testing.assert_array_equal(unity[0].get_ydata(), [1, 1])
    assert unity[0].get_linestyle() == "--"
    assert (ax.get_xscale(), ax.get_ylabel()) == ("log", "η")


# --- rendering -----------------------------------------------------------------


def test_figure_renders_to_png(tp, tmp_path):
    fig = plt.figure(figsize=(8, 4))
    try:
        ax = fig.add_subplot(1, 2, 1)
        smith_chart(ax)
        fig.colorbar(plot_stability_circles(ax, tp, every=5), ax=ax, label="log10 ω")
        plot_impedance_circle(ax, 1.45, half="lower")
        ax3d = fig.add_subplot(1, 2, 2, projection="3d")
        route = impedance_route(OMEGA, damping=1.5, stiffness=10.0)
        plot_stability_tunnel(ax3d, tp, every=5, routes=[(route, "Ze")])
        path = tmp_path / "stability.png"
        fig.savefig(path)
    finally:
        plt.close(fig)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 1000
