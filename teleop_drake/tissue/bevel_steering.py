"""Bevel-needle steering analysis of a tip path: curvature fits and the kinematic model.

Plain numpy/scipy (imports no pydrake). A planar tip path is given as the
lateral position ``x`` (m) against the depth ``s`` (m) below the tissue
surface along the insertion line, for the insertion part of a run (``s``
increasing).

* :func:`fit_path_curvature`: ``x = c_0 + c_1 s + κ s² / 2`` by least
  squares over a depth window (the curvature the path has *inside* the
  tissue, whatever offset and slope it picked up at puncture);
* :func:`fit_kinematic_bevel_model`: the kinematic nonholonomic bevel model
  (the thesis's §8.4.1, its refs. [169] and [88]): from the entry point on
  the insertion line, heading along it, the tip moves on a circle of
  constant curvature ``κ``, ``x(s) = (1 − √(1 − κ² s²)) / κ``; ``κ`` fitted
  to the same path;
* :func:`deflection_share`: the share of the final deflection already made
  at a given depth.

References
----------
R. J. Webster III et al., "Nonholonomic modeling of needle steering",
Int. J. Robot. Res. 25(5–6), 2006 (thesis ref. [169]); A. Haddadi, PhD
thesis, Queen's University, 2011, §8.4.1.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = [
    "CurvatureFit",
    "KinematicFit",
    "arc_lateral_position",
    "deflection_share",
    "fit_kinematic_bevel_model",
    "fit_path_curvature",
]


def _path(depth, lateral):
    s = np.asarray(depth, dtype=float)
    x = np.asarray(lateral, dtype=float)
    if s.ndim != 1 or s.shape != x.shape or s.size < 3:
        raise ValueError(
            f"depth and lateral must be 1-D arrays of one length ≥ 3; got "
            f"shapes {s.shape} and {x.shape}"
        )
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(x))):
        raise ValueError("depth and lateral must be finite")
    return s, x


@dataclass
class CurvatureFit:
    """Result of :func:`fit_path_curvature` (SI units).

    Attributes
    ----------
    curvature : float
        ``κ`` (1/m); positive bends towards ``+x``.
    offset, slope : float
        ``c_0`` (m) and ``c_1`` (rad) of the fit, at ``s = 0``.
    rms_residual : float
        RMS of ``x − fit`` over the window (m).
    window : tuple of float
        ``(start, stop)`` depths (m) of the samples used.
    """

    curvature: float
    offset: float
    slope: float
    rms_residual: float
    window: tuple

    @property
    def radius(self):
        """``1/κ`` (m); ``inf`` unless the path bends towards ``+x`` (``κ > 0``)."""
        return 1.0 / self.curvature if self.curvature > 0.0 else float("inf")


def fit_path_curvature(depth, lateral, start, stop=None):
    """Least-squares ``x = c_0 + c_1 s + κ s²/2`` over ``start ≤ s ≤ stop``.

    Parameters
    ----------
    depth : array_like, shape (n,)
        Depth ``s`` (m) below the surface, increasing.
    lateral : array_like, shape (n,)
        Lateral tip position ``x`` (m).
    start : float
        First depth (m) of the window.
    stop : float, optional
        Last depth (m) of the window (default: the deepest sample).

    Returns
    -------
    CurvatureFit
    """
    s, x = _path(depth, lateral)
    stop = s.max() if stop is None else float(stop)
    keep = (s >= start) & (s <= stop)
    if keep.sum() < 3:
        raise ValueError(
            f"the window [{start!r}, {stop!r}] m holds fewer than 3 samples"
        )
    sw, xw = s[keep], x[keep]
    A = np.column_stack([np.ones_like(sw), sw, 0.5 * sw * sw])
    coef, *_ = np.linalg.lstsq(A, xw, rcond=None)
    res = xw - A @ coef
    return CurvatureFit(
        curvature=float(coef[2]),
        offset=float(coef[0]),
        slope=float(coef[1]),
        rms_residual=float(np.sqrt(np.mean(res**2))),
        window=(float(sw.min()), float(sw.max())),
    )


def arc_lateral_position(depth, curvature):
    """Lateral position (m) on the constant-curvature arc of the kinematic bevel model.

    Parameters
    ----------
    depth : array_like
        Depth ``s`` (m) below the entry point, ``|κ s| ≤ 1``.
    curvature : float
        ``κ`` (1/m), either sign.

    Returns
    -------
    ndarray
        ``x = (1 − √(1 − κ² s²)) / κ`` (``κ s² / 2`` to first order; 0 at
        ``κ = 0``): the circle through the entry point tangent to the
        insertion line.
    """
    s = np.asarray(depth, dtype=float)
    k = float(curvature)
    ks = k * s
    if np.any(np.abs(ks) > 1.0):
        raise ValueError("depth beyond a quarter circle: |κ s| must be ≤ 1")
    # (1 − √(1 − u²)) / κ = κ s² / (1 + √(1 − u²)), exact and regular at κ = 0
    return k * s * s / (1.0 + np.sqrt(1.0 - ks * ks))


@dataclass
class KinematicFit:
    """Result of :func:`fit_kinematic_bevel_model` (SI units).

    Attributes
    ----------
    curvature : float
        Fitted constant ``κ`` (1/m).
    rms_residual : float
        RMS of ``x − x_arc`` (m) over the fitted samples.
    max_residual : float
        Largest ``|x − x_arc|`` (m).
    """

    curvature: float
    rms_residual: float
    max_residual: float


def fit_kinematic_bevel_model(depth, lateral, stop=None):
    """Fit the constant curvature of the kinematic bevel model to a tip path.

    Parameters
    ----------
    depth : array_like, shape (n,)
        Depth ``s`` (m) below the entry point, increasing; samples with
        ``0 ≤ s ≤ stop`` are used.
    lateral : array_like, shape (n,)
        Lateral tip position ``x`` (m), measured from the insertion line.
    stop : float, optional
        Deepest sample used (m); default all.

    Returns
    -------
    KinematicFit
        ``κ`` minimising ``Σ (x − x_arc(s; κ))²`` with
        :func:`arc_lateral_position` (entry on the insertion line, heading
        along it: the model's only parameter is ``κ``).
    """
    s, x = _path(depth, lateral)
    stop = s.max() if stop is None else float(stop)
    keep = (s >= 0.0) & (s <= stop)
    if keep.sum() < 2:
        raise ValueError("fewer than 2 samples inside the tissue")
    sw, xw = s[keep], x[keep]
    # linear (small-angle) estimate, then the exact arc
    k0 = float(2.0 * np.sum(xw * sw**2) / max(np.sum(sw**4), 1e-300))
    limit = 0.999 / max(sw.max(), 1e-300)
    k0 = float(np.clip(k0, -limit, limit))
    fit = least_squares(
        lambda k: arc_lateral_position(sw, k[0]) - xw,
        [k0],
        bounds=([-limit], [limit]),
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
    )
    res = arc_lateral_position(sw, fit.x[0]) - xw
    return KinematicFit(
        curvature=float(fit.x[0]),
        rms_residual=float(np.sqrt(np.mean(res**2))),
        max_residual=float(np.abs(res).max()),
    )


def deflection_share(depth, lateral, at):
    """Share of the final lateral deflection already made at depth ``at``.

    Parameters
    ----------
    depth : array_like, shape (n,)
        Depth ``s`` (m), increasing.
    lateral : array_like, shape (n,)
        Lateral position ``x`` (m), measured from the insertion line.
    at : float
        Depth (m) inside ``[depth[0], depth[-1]]``.

    Returns
    -------
    float
        ``x(at) / x(s_end)`` (linear interpolation in ``s``).
    """
    s, x = _path(depth, lateral)
    if np.any(np.diff(s) < 0.0):
        raise ValueError("depth must be non-decreasing (the insertion part of a run)")
    if not s[0] <= at <= s[-1]:
        raise ValueError(
            f"at must lie in [{float(s[0])!r}, {float(s[-1])!r}] m; got {at!r}"
        )
    if x[-1] == 0.0:
        raise ValueError("the final deflection is zero: no share to compute")
    return float(np.interp(at, s, x) / x[-1])
