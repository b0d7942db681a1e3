"""Stability-region geometry (teleop_drake.twoport.region)."""

import numpy as np
import pytest

from teleop_drake.twoport import StabilityCircle
from teleop_drake.twoport.region import (
    origin_disk_radius,
    refine_grid_minimum,
    region_grid,
    stability_region,
)


def test_stability_region_on_known_circles():
    """Two circles: stable inside |Γ| < 0.5 and outside |Γ - 0.6| < 0.2."""
    circ = StabilityCircle(
        centre=np.array([0.0, 0.6]),
        radius=np.array([0.5, 0.2]),
        sign=np.array([-1.0, 1.0]),
        d=np.array([-1.0, 1.0]),
    )
    dist = origin_disk_radius(circ)
    np.testing.assert_allclose(dist, [0.5, 0.4])
    pts = np.array([0.0, 0.39, 0.41, -0.49, -0.51, 0.45j, 0.6])
    theta, t_max, binding, stable = stability_region(circ, dist, 4, pts)
    np.testing.assert_allclose(theta, [0, np.pi / 2, np.pi, 3 * np.pi / 2])
    # θ = 0 enters the outer-type circle at 0.4; other rays leave the disk at 0.5
    np.testing.assert_allclose(t_max, [0.4, 0.5, 0.5, 0.5], rtol=1e-15)
    np.testing.assert_array_equal(binding, [1, 0, 0, 0])
    np.testing.assert_array_equal(stable, [True, True, False, True, False, True, False])


def test_origin_disk_radius_is_zero_where_the_origin_is_unstable():
    # stable inside a circle that misses the origin; stable outside one that covers it
    circ = StabilityCircle(
        centre=np.array([1.0, 0.1]),
        radius=np.array([0.5, 0.5]),
        sign=np.array([-1.0, 1.0]),
        d=np.array([-1.0, 1.0]),
    )
    np.testing.assert_array_equal(origin_disk_radius(circ), [0.0, 0.0])


def test_refine_grid_minimum_picks_the_deepest_basin():
    """Two basins; the coarse grid's smallest sample lies in the shallower one."""

    def f(x):
        return np.minimum((x - 1.03) ** 2 + 0.0015, (x - 3.0) ** 2 + 0.001)

    x = np.linspace(0.0, 4.0, 11)  # step 0.4: samples 1.2 and 2.8
    values = f(x)
    assert abs(x[np.argmin(values)] - 1.2) < 1e-12  # the grid alone is misled
    f_min, x_min = refine_grid_minimum(f, x, values, iterations=60)
    # 60 golden steps shrink the 0.8 bracket by 0.618^60 ≈ 3e-13: x to ~1e-6
    # (the minimum is quadratic, so f is flat to round-off within √eps)
    assert x_min == pytest.approx(3.0, abs=1e-6)
    assert f_min == pytest.approx(0.001, abs=1e-14)


def test_region_grid_is_log_then_linear():
    w = region_grid(0.1, 100.0, 1.0, 4)
    assert w[0] == pytest.approx(0.1) and w[-1] == 100.0
    assert np.all(np.diff(w) > 0)
    above = w[w > 1.0]
    # linear above 1/Td = 1 rad/s with ≤ π/4 spacing (4 points per period π/Td)
    assert np.max(np.diff(above)) <= np.pi / 4 + 1e-12
