"""Bounded-Impedance Absolute Stability (BIAS) tools (thesis §3.4–§3.7).

* Smith-chart maps of impedance bounds: constant-damping "impedance circles"
  (eq. (3.13)) and constant-reactance circles (eq. (3.14)); impedance routes.
* The region form of the robust stability parameter γe for an impedance box
  ``damping × stiffness × mass`` (§3.6, min/max distance construction),
  evaluated exactly: the box maps at each ω to a region of the Γe plane bounded
  by circular arcs, and the nearest and farthest points from the stability
  circle centre are found in closed form on each arc.
* Searches: the largest stabilising stiffness for a damping range and the
  smallest damping that makes a damper–spring(–mass) family BIAS.
"""

from dataclasses import dataclass

import numpy as np

from ._circles import Circles, circle_coefficients, region_gamma
from .network import check_omega, check_two_port, check_wave_impedance
from .terminations import mass_damper_spring, reflection

__all__ = [
    "BiasBound",
    "ImpedanceBox",
    "bias_parameter_bound",
    "impedance_circle",
    "impedance_route",
    "is_bias",
    "max_stabilizing_stiffness",
    "min_bias_damping",
    "natural_wave_impedance",
    "reactance_circle",
    "region_robust_stability_parameter",
]


def impedance_circle(damping, wave_impedance=1.0):
    """Γ-plane image of the line ``Re Z = damping``, eq. (3.13).

    Returns ``(centre, radius)`` = ``(B/(B+1), 1/(B+1))`` with ``B = damping/b``;
    ``damping`` in N·s/m must be > -b, ``wave_impedance`` is ``b`` (N·s/m).
    """
    b = check_wave_impedance(wave_impedance)
    bn = np.asarray(damping, dtype=float) / b
    if np.any(bn <= -1) or not np.all(np.isfinite(bn)):
        raise ValueError(f"damping must be finite and > -wave_impedance (= {-b} N·s/m)")
    return bn / (bn + 1), 1 / (bn + 1)


def reactance_circle(reactance, wave_impedance=1.0):
    """Γ-plane image of the line ``Im Z = reactance``, eq. (3.14).

    Returns ``(centre, radius)`` = ``(1 + j/X, 1/|X|)`` with ``X = reactance/b`` ≠ 0
    (``reactance`` in N·s/m, ``wave_impedance`` = ``b``).
    """
    b = check_wave_impedance(wave_impedance)
    xn = np.asarray(reactance, dtype=float) / b
    if np.any(xn == 0) or not np.all(np.isfinite(xn)):
        raise ValueError(
            "reactance must be finite and non-zero (X = 0 maps to the real axis)"
        )
    return 1 + 1j / xn, 1 / np.abs(xn)


def impedance_route(omega, mass=0.0, damping=0.0, stiffness=0.0, wave_impedance=1.0):
    """Impedance route Γe(jω) of ``M s + B + K/s`` (§3.4.1), shape ``(n_freq, ...)``.

    Parameters ``omega`` (rad/s), ``mass`` (kg), ``damping`` (N·s/m) and
    ``stiffness`` (N/m) as in :func:`~teleop_drake.twoport.mass_damper_spring`;
    ``wave_impedance`` is ``b`` (N·s/m).
    """
    return reflection(
        mass_damper_spring(omega, mass, damping, stiffness), wave_impedance
    )


def _check_range(name, rng):
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair; got {rng!r}") from None
    if np.isnan(lo) or np.isnan(hi) or lo < 0 or hi < lo or lo == np.inf:
        raise ValueError(
            f"{name} must satisfy 0 ≤ low ≤ high ≤ inf (finite low); got ({lo}, {hi})"
        )
    return lo, hi


@dataclass(frozen=True)
class ImpedanceBox:
    """Environments ``Ze = M s + B + K/s`` with each parameter in a closed range.

    Attributes
    ----------
    damping : (float, float)
        ``B`` range in N·s/m, ``0 ≤ low ≤ high ≤ inf``.
    stiffness : (float, float)
        ``K`` range in N/m.
    mass : (float, float)
        ``M`` range in kg; ``(0, 0)`` for damper–spring environments.

    At frequency ω the box is the rectangle ``Re Z ∈ [B_lo, B_hi]``,
    ``Im Z ∈ [M_lo ω - K_hi/ω, M_hi ω - K_lo/ω]``.
    """

    damping: tuple = (0.0, 0.0)
    stiffness: tuple = (0.0, 0.0)
    mass: tuple = (0.0, 0.0)

    def __post_init__(self):
        for name in ("damping", "stiffness", "mass"):
            object.__setattr__(self, name, _check_range(name, getattr(self, name)))

    def rectangle(self, omega):
        """``(r_lo, r_hi, x_lo, x_hi)`` in N·s/m at each ω (x arrays of shape (n_freq,))."""
        w = check_omega(omega)
        (blo, bhi), (klo, khi), (mlo, mhi) = self.damping, self.stiffness, self.mass
        return blo, bhi, mlo * w - khi / w, mhi * w - klo / w


def region_robust_stability_parameter(tp, box):
    """Region form of γe for an impedance box, §3.6.

    ``γe(ω) = min|Γe - ce|² - re²`` where ``De > 0`` (the region must avoid the
    circle's interior) and ``re² - max|Γe - ce|²`` where ``De < 0`` (it must lie
    inside), the min/max taken over the Γe-image of ``box`` at ω. This is the
    minimum of the point form (3.15) over the region scaled to the circle, so
    ``γe(ω) ≥ 0`` ∀ω ⇔ the box is BIAS on the frequency grid of ``tp``.

    Parameters
    ----------
    tp : TwoPort
    box : ImpedanceBox

    Returns
    -------
    ndarray, shape (n_freq,)
    """
    check_two_port(tp)
    if not isinstance(box, ImpedanceBox):
        raise TypeError(f"box must be an ImpedanceBox; got {type(box).__name__}")
    b = tp.wave_impedance
    r_lo, r_hi, x_lo, x_hi = box.rectangle(tp.omega)
    c_coef, d, k12, _ = circle_coefficients(tp, "environment")
    if np.any(d == 0):
        raise ValueError(
            "γe is undefined where De = 0 (the stability circle is a line)"
        )
    circ = Circles(np.conj(c_coef) / d, k12 / np.abs(d), d)
    return region_gamma(circ, r_lo / b, r_hi / b, x_lo / b, x_hi / b)


def natural_wave_impedance(tp):
    """The wave impedance the BIAS verdicts use: the network's own impedance scale (N·s/m).

    ``b* = exp(median_ω log sqrt(|h11| / |h22|))`` over the frequencies where
    both are nonzero (``h11`` is an impedance, ``h22`` an admittance), else
    the median of ``|h11|``, else ``tp.wave_impedance``. Scaling every
    impedance of the network (and of the box) by ``c`` scales ``b*`` by ``c``
    and leaves the normalised Γ-plane picture unchanged, so every BIAS
    answer (a sign of γe, eq. (3.15)) is independent of the arbitrary ``b``
    of ``tp`` and of the units.
    """
    check_two_port(tp)
    h11, h22 = np.abs(tp.h[:, 0, 0]), np.abs(tp.h[:, 1, 1])
    both = (h11 > 0) & (h22 > 0)
    if np.any(both):
        return float(np.exp(np.median(0.5 * np.log(h11[both] / h22[both]))))
    if np.any(h11 > 0):
        return float(np.exp(np.median(np.log(h11[h11 > 0]))))
    return tp.wave_impedance


def _normalised(tp):
    """``tp`` at :func:`natural_wave_impedance`, moved by a fixed factor if a circle degenerates.

    A port matched at ``b*`` has ``De = 0`` (a straight-line "circle");
    the factors keep the choice scale-invariant.
    """
    b = natural_wave_impedance(tp)
    for factor in (1.0, 1.7, 1 / 1.7, 2.9, 1 / 2.9):
        tp_n = tp.with_wave_impedance(b * factor)
        if np.all(circle_coefficients(tp_n, "environment")[1] != 0):
            return tp_n
    return tp


def is_bias(tp, box, atol=1e-9):
    """True if ``box`` is BIAS on ``tp``'s frequency grid: ``γe(ω) ≥ -atol`` ∀ω.

    γe is evaluated at :func:`natural_wave_impedance` (times a fixed factor
    where a port is matched there, ``De = 0``; BIAS does not depend
    on ``b``; the tolerance then does not either: the same verdict for every
    ``tp.wave_impedance`` and with all impedances scaled by any factor).
    ``atol`` absorbs round-off where the box touches the stability circle by
    construction (e.g. ``Ze → ∞`` for TOC without acceleration, where
    ``|Γin| = 1`` exactly).
    """
    return bool(
        np.all(region_robust_stability_parameter(_normalised(tp), box) >= -atol)
    )


@dataclass(frozen=True)
class BiasBound:
    """Result of a monotone BIAS search.

    Attributes
    ----------
    value : float
        The bound (``inf`` if never violated up to the search limit, ``nan``
        never; an infeasible start raises).
    omega_critical : float
        Frequency (rad/s) where γe is smallest at the bound — where the
        impedance route touches the stability tunnel.
    gamma : ndarray, shape (n_freq,)
        Region γe(ω) at the bound.
    """

    value: float
    omega_critical: float
    gamma: np.ndarray


def bias_parameter_bound(tp, make_box, *, grows, start, limit, rtol=1e-10, atol=1e-9):
    """Monotone search for the BIAS boundary in one scalar box parameter.

    Parameters
    ----------
    tp : TwoPort
    make_box : callable ``float -> ImpedanceBox``
    grows : bool
        True if the box grows with the parameter (result: the largest value
        that is still BIAS); False if it shrinks (result: the smallest value
        that is BIAS).
    start : float
        Where the scan starts; it moves up in doubling steps until the verdict
        flips, then bisects to relative precision ``rtol``.
    limit : float
        Largest value scanned. If the verdict never flips, ``value = inf``
        (always BIAS when ``grows``; never BIAS otherwise).
    rtol : float
        Relative precision of the bisection.
    atol : float
        Tolerance of :func:`is_bias`.

    Returns
    -------
    BiasBound
    """
    tp_n = _normalised(tp)

    def ok(v):
        return bool(
            np.all(region_robust_stability_parameter(tp_n, make_box(v)) >= -atol)
        )

    def bound(v, at):
        g = region_robust_stability_parameter(tp, make_box(at))
        g_n = region_robust_stability_parameter(tp_n, make_box(at))
        return BiasBound(float(v), float(tp.omega[np.argmin(g_n)]), g)

    first = ok(start)
    if grows and not first:
        raise ValueError(
            f"the box at the start value {start} is not BIAS; no bound exists"
        )
    if not grows and first:
        return bound(start, start)
    lo, step = start, max(abs(start), 1.0)
    while True:
        if lo >= limit:
            return bound(np.inf, limit)
        hi = min(lo + step, limit)
        if ok(hi) != first:
            break
        lo, step = hi, 2 * step
    while hi - lo > rtol * max(abs(hi), 1e-300):
        mid = 0.5 * (lo + hi)
        if ok(mid) == first:
            lo = mid
        else:
            hi = mid
    value = lo if grows else hi
    return bound(value, value)


def max_stabilizing_stiffness(tp, damping, mass=(0.0, 0.0), *, limit=1e9, atol=1e-9):
    """Largest ``K_max`` such that ``damping × [0, K_max] × mass`` is BIAS (§3.7.2).

    The scan starts at ``K = 0`` and moves up: a stiff spring alone can look
    stable only because the frequency band is truncated, so the first
    violation from zero is the bound. Every box contains all softer springs,
    so γe is monotone in ``K_max`` and the bound is then refined by bisection.

    Parameters
    ----------
    tp : TwoPort
        The band is ``tp.omega``.
    damping : (float, float)
        ``B`` range in N·s/m.
    mass : (float, float)
        ``M`` range in kg.
    limit : float
        Largest stiffness scanned (N/m); ``value = inf`` if never violated.
    atol : float
        Tolerance of :func:`is_bias`.

    Returns
    -------
    BiasBound
        ``value`` in N/m and the tangent frequency ``omega_critical``.
    """
    return bias_parameter_bound(
        tp,
        lambda k: ImpedanceBox(damping, (0.0, k), mass),
        grows=True,
        start=0.0,
        limit=limit,
        atol=atol,
    )


def min_bias_damping(
    tp, stiffness=(0.0, np.inf), mass=(0.0, 0.0), *, limit=1e6, atol=1e-9
):
    """Smallest ``B_min`` such that ``[B_min, ∞) × stiffness × mass`` is BIAS (§3.7.1).

    With the default ranges this is the damper–spring family ``Be + Ke/s``
    with any stiffness. ``value = inf`` means no finite damping up to
    ``limit`` (N·s/m) suffices (e.g. when any mass is allowed for TOC without
    acceleration). ``stiffness`` (N/m) and ``mass`` (kg) are ranges; ``atol``
    is the tolerance of :func:`is_bias`.

    Returns
    -------
    BiasBound
        ``value`` in N·s/m.
    """
    return bias_parameter_bound(
        tp,
        lambda bmin: ImpedanceBox((bmin, np.inf), stiffness, mass),
        grows=False,
        start=0.0,
        limit=limit,
        atol=atol,
    )
