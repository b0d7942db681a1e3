"""Geometry of environment stability regions built from stability circles.

The stable set of the environment reflection coefficient ``Γe`` at one
frequency is the inside (``D_e < 0``) or the outside (``D_e > 0``) of its
stability circle (eqs. (3.1), (3.3)–(3.7)); the region over a band is the
intersection. For a network whose region contains the origin, e.g. the
delay-robust TOC (5.23) of §5.5:

* at each ω the largest origin-centred disk in the stable set has radius
  ``r − |c|`` (origin inside) or ``|c| − r`` (origin outside)
  (:func:`origin_disk_radius`), so the largest disk in the region is its
  minimum over ω (:func:`refine_grid_minimum` finds it on a fine grid);
* the region is star-shaped about the origin, i.e.
  ``{t e^{jθ}: 0 ≤ t < t_max(θ)}``, ``t_max`` the first circle crossing
  along each ray, minimised over ω (:func:`stability_region`).

Plain numpy (no pydrake).
"""

import numpy as np

__all__ = [
    "origin_disk_radius",
    "refine_grid_minimum",
    "region_grid",
    "stability_region",
]


def origin_disk_radius(circle):
    """Per ω: radius of the largest origin-centred disk inside the stable set.

    Parameters
    ----------
    circle : StabilityCircle
        Environment stability circles, shape (n_freq,) (eqs. (3.3)–(3.7)).

    Returns
    -------
    ndarray, shape (n_freq,)
        ``r − |c|`` where the stable set is the inside of the circle
        (``sign < 0``, origin inside), ``|c| − r`` where it is the outside
        (``sign > 0``, origin outside); 0 where the origin is not stable
        or the circle degenerates (non-finite).
    """
    ac = np.abs(circle.centre)
    d = np.where(circle.sign < 0, circle.radius - ac, ac - circle.radius)
    return np.where(np.isfinite(d), np.maximum(d, 0.0), 0.0)


def region_grid(omega_min, omega_max, delay, points_per_period):
    """Frequencies for a delayed network's stability region: log to 1/Td, then linear.

    The circles vary on the scale of the period π/Td of e^{-2jωTd} at high
    frequency; ``points_per_period`` sets the linear step.

    Parameters
    ----------
    omega_min, omega_max : float
        Band (rad/s), ``0 < omega_min < omega_max``.
    delay : float
        One-way delay ``Td`` (s), > 0.
    points_per_period : float
        Grid points per period π/Td above ``1/Td``.

    Returns
    -------
    ndarray, shape (n_freq,)
        Sorted, unique frequencies (rad/s): 300 log-spaced to
        ``min(1/Td, omega_max)``, then linear.
    """
    knee = min(1.0 / delay, omega_max)
    low = np.logspace(np.log10(omega_min), np.log10(knee), 300)
    n = int(np.ceil((omega_max - knee) / (np.pi / delay) * points_per_period)) + 1
    return np.unique(np.concatenate([low, np.linspace(knee, omega_max, max(n, 2))]))


def refine_grid_minimum(f, x, values, iterations=40):
    """Global minimum of a vectorised ``f`` from its samples on a grid.

    Every interior local minimum of ``values`` (``values[i] ≤`` both
    neighbours) is refined by a golden-section search between its grid
    neighbours, all brackets at once: one call of ``f`` per iteration on an
    array of points, each bracket shrinking by ``(√5 − 1)/2``. Refining only
    the grid's smallest sample can pick the wrong basin when several minima
    are close (e.g. one per period of a delayed network's circles).

    Parameters
    ----------
    f : callable
        ``f(ndarray (n,)) -> ndarray (n,)``, elementwise.
    x : ndarray, shape (n,)
        Sorted grid.
    values : ndarray, shape (n,)
        ``f(x)``.
    iterations : int
        Golden-section steps per bracket.

    Returns
    -------
    (float, float)
        ``(f_min, x_min)``: the smallest of the refined values and the grid
        minimum, and where it is.
    """
    k = int(np.argmin(values))
    inner = values[1:-1]
    cand = np.flatnonzero((inner <= values[:-2]) & (inner <= values[2:])) + 1
    lo, hi = x[cand - 1], x[cand + 1]
    ratio = (np.sqrt(5) - 1) / 2
    x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):  # bracket × 0.618 per iteration
        left = f1 <= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x2n = np.where(left, x1, lo + ratio * (hi - lo))
        x1n = np.where(left, hi - ratio * (hi - lo), x2)
        fn = f(np.where(left, x1n, x2n))
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = x1n, x2n
    xs = np.concatenate([x1, x2, x[[k]]])
    fs = np.concatenate([f1, f2, values[[k]]])
    j = int(np.argmin(fs))
    return float(fs[j]), float(xs[j])


def stability_region(circle, distance, n_theta, points):
    """Star-shaped stability region from circles, and a point classification.

    Parameters
    ----------
    circle : StabilityCircle
        Environment stability circles, shape (n_freq,).
    distance : ndarray, shape (n_freq,)
        :func:`origin_disk_radius` of ``circle``.
    n_theta : int
        Number of rays.
    points : ndarray of complex, shape (n_points,)
        Γe points to classify (stable at every frequency or not).

    Returns
    -------
    theta, t_max : ndarray, shape (n_theta,)
        Ray directions (rad) and the region's radius along each.
    binding : ndarray of int, shape (n_theta,)
        Index of the frequency whose circle bounds each ray.
    stable : ndarray of bool, shape (n_points,)

    Notes
    -----
    Frequencies are visited by increasing ``distance``; a circle whose
    stable set contains the disk of radius ``distance`` cannot change a ray
    exit or a point inside that disk, so the scan stops once ``distance``
    exceeds every remaining ``t_max`` and stable point.
    """
    theta = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    u = np.exp(1j * theta)
    t_max = np.full(n_theta, np.inf)
    binding = np.zeros(n_theta, dtype=int)
    alive = np.arange(points.size)

    def apply(sel):
        nonlocal alive
        c = circle.centre[sel, None]
        r = circle.radius[sel, None]
        sg = circle.sign[sel, None]
        p = (np.conj(c) * u).real  # |t u - c|² - r² = t² - 2pt + c0
        c0 = np.abs(c) ** 2 - r * r
        disc = p * p - c0
        root = np.sqrt(np.maximum(disc, 0.0))
        exit_inside = p + root  # De < 0, origin inside: leave the disk
        # De > 0: enter it
        enter_outside = np.where((disc > 0) & (p > 0), p - root, np.inf)
        first = np.where(sg < 0, exit_inside, enter_outside)
        first = np.where(sg * c0 > 0, first, 0.0)  # origin unstable at this ω
        k = np.argmin(first, axis=0)
        better = first[k, np.arange(n_theta)] < t_max
        binding[better] = sel[k[better]]
        t_max[better] = first[k, np.arange(n_theta)][better]
        if alive.size:
            g = points[alive][None, :]
            alive = alive[np.all(sg * (np.abs(g - c) ** 2 - r * r) > 0, axis=0)]

    chunk = 512
    # A strided pass over the whole band first (every phase of e^{-2jωTd}) cuts
    # most points and rays; then every frequency by increasing distance.
    strided = np.arange(0, distance.size, max(1, distance.size // 2048))
    for i in range(0, strided.size, chunk):
        apply(strided[i : i + chunk])
    order = np.argsort(distance)
    for i in range(0, order.size, chunk):
        sel = order[i : i + chunk]
        reach = max(np.max(t_max), np.max(np.abs(points[alive])) if alive.size else 0.0)
        if distance[sel[0]] >= reach:
            break
        apply(sel)
    stable = np.zeros(points.size, dtype=bool)
    stable[alive] = True
    return theta, t_max, binding, stable
