"""Critical device damping of a sampled virtual wall, from the exact discretisation (§6.3).

The loop of figs. 6.1 and 6.4 has a continuous device ``m s + b`` with a
grasping hand ``Zh`` (``None``: released, ``Zh = 0``), a ZOH, and a virtual
wall ``H(z)`` sampling position or velocity
(:mod:`teleop_drake.haptics.wall`). The *critical device damping* is the
smallest ``b ≥ 0`` that makes this loop asymptotically stable. Here it is the
spectral radius of the exact ZOH-discretised closed loop
(:func:`closed_loop_spectral_radius`, :mod:`teleop_drake.haptics.loop`)::

      [s; w]_{k+1} = [[Φ + Γ d C_y, Γ c], [b_w C_y, a]] [s; w]_k

Plain numpy. The Drake verdict on the same loop (the energy of a simulation
of :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`)
is :func:`~teleop_drake.haptic_stability.simulated_critical_device_damping`,
which runs this module's scan (:func:`critical_damping_scan`) on it.

Structural unit-circle eigenvalues
----------------------------------
Some eigenvalues sit on ``|z| = 1`` for every ``b``. They are excluded (or
reported) as follows:

* A wall whose state does not reach the force (``c = 0``: position-Tustin
  with ``B = 0``, pole −1; velocity walls with ``K = 0``, pole 1;
  position-BD with ``B = 0``, pole 0) is replaced by its static gain.
* Velocity sampling never measures position. The device position is then
  an integrator outside the loop, and it is unobservable unless the hand
  has a spring (``Zh`` with a pole at ``s = 0``). If the hand has a spring
  and the wall has one too (``K > 0``), the loop has a one-parameter family
  of equilibria, where the hand's spring balances the wall's. The wall has
  no absolute position. Both cases give an eigenvalue at exactly ``z = 1``.
  So does position sampling with ``K = 0`` and no hand spring (a free
  position). Each such eigenvalue is removed by deflating its eigenvector
  (the null space of ``M − I``). Stability is then asymptotic stability
  modulo the equilibrium family. This is also what the thesis's
  characteristic equation (C.2) sees, where the integrator pole of ``Hv``
  cancels the zero of ``G'*`` at ``z = 1``.
* The position-Tustin wall's pole at ``z = −1`` is *not* structural when
  ``B ≠ 0``. For a pure mass (``b = 0``, released) it is cancelled by the
  ZOH sampling zero at ``z = −1``, so ``ρ = 1`` exactly. Any positive damping
  moves that zero inside the unit circle, and the root locus then leaves
  through ``z < −1``: ``1 + H G = 0`` near ``−1`` gives
  ``z + 1 ≈ (4B/T) G(−1) < 0``. Position-sampled Tustin walls with ``B > 0``
  are therefore never asymptotically stable for a released device. The
  critical damping is ``inf``, which contradicts the robust condition
  (6.7), ``b > KT/2 − B``. Eq. (6.4) needs ``H(z)`` without poles on the unit
  circle, and the Tustin differentiator has one at the Nyquist frequency.

A loop is declared stable when ``ρ < 1 − 1e-12``. The margin keeps exactly
marginal loops, such as the ``b = 0`` cancellations above, on the unstable
side despite rounding (``|λ| = 1 ± a few ulp``).

Released position-BD threshold (derived here)
---------------------------------------------
For ``Zh = 0`` and position sampling with BD, let ``δ = bT/m``,
``a = e^{−δ}`` and ``c = (m/b)(1 − a)``. The ZOH plant is
``G(z) = (g₁ z + g₀)/(b (z − 1)(z − a))``, with ``g₁ = T − c`` and
``g₀ = c − aT``. The wall is ``H(z) = ((KT + B) z − B)/(T z)``. The
characteristic polynomial ``T b z (z − 1)(z − a) + ((KT + B) z − B)(g₁ z + g₀)``
has coefficients::

    a₃ = T b,   a₂ = (KT + B) g₁ − T b (1 + a),
    a₁ = (KT + B) g₀ − B g₁ + T a b,   a₀ = −B g₀.

The Jury conditions for a cubic with ``a₃ > 0`` are ``P(1) = K T² (1 − a) > 0``
(always true), ``−P(−1) > 0``, ``|a₀| < a₃`` and ``a₃² − a₀² > |a₃ a₁ − a₀ a₂|``. The
loop loses stability when a complex pair crosses the unit circle, at
``a₃² − a₀² = a₃ a₁ − a₀ a₂`` (:func:`released_position_bd_threshold`). For
``B = 0``, ``a₀ = 0``, and the condition reduces to ``a₁ < a₃``, that is::

    K T < b · δ (1 − e^{−δ}) / (1 − e^{−δ} − δ e^{−δ}) = 2 b (1 + δ/6 + O(δ²)),

so ``b* = (KT/2)(1 − δ*/6 + …)``, which tends to Colgate's ``KT/2`` (6.6)
from below. For ``0 < B < KT/2``, ``b* → KT/2 − B`` as ``T → 0`` with ``KT``
fixed, with a relative error of order ``δ`` (``tests/haptics/test_critical.py``
measures it). The released device therefore
needs ``2B`` less damping than the robust bound ``KT/2 + B`` of (6.6): that
difference is what a passive hand can take away.

Released velocity-sampled thresholds (derived here)
---------------------------------------------------
With ``Zh = 0`` the device position is outside the loop. The loop is then
the ZOH velocity plant ``v_{k+1} = a v_k + g F_k``, with ``g = (1 − a)/b``,
together with the wall state ``w``. For the BD wall,
``F = −K w − (KT + B) v`` and ``w⁺ = w + T v``. The characteristic polynomial
is ``z² − (1 + a − g(KT + B)) z + (a − g B)``, so ``P(1) = g K T > 0`` and
``det = a − gB < 1``. The binding Jury condition is ``P(−1) > 0``, a real
root at ``z = −1``::

    b > (KT/2 + B) tanh(bT / 2m)             (BD; b > 0 if B = 0)

For the Tustin wall, ``F = −K w − (KT/2 + B) v``, ``det = a + g(KT/2 − B)``
and ``P(−1) = 2(1 + a − gB)``. Then ``det < 1`` and ``P(−1) > 0`` give, exactly::

    b > KT/2 − B   and   b > B tanh(bT / 2m)   (Tustin)

For the released device, the Tustin bound is exactly the
frequency-independent value of (6.17), whatever ``m``. The BD condition fails
whenever ``(KT/2 + B) T > 2m``: a light device needs damping even with
``B > 0``. This contradicts the robust claim (6.15), "any ``b > 0``", which
follows from (6.13)/(C.10) (:func:`released_velocity_threshold`). (C.5)–(C.9)
treat the region of the sampled admittance as the disk ``R₁`` scaled by
``r' ∝ Σ 1/(ω + n ω_s)``; each alias ``n`` contributes its own point of the
disk, so the region is the Minkowski sum of the disk scaled by the individual
terms, which equals the scaled disk only when the terms share one sign
(position sampling, ``1/(ω + n ω_s)²``). For velocity sampling the signs
alternate and (6.13) is not sufficient: :func:`worst_passive_operator` finds
passive hands that destabilise velocity-sampled BD walls at damping values
(6.15) declares safe (``tests/haptics/test_critical.py``; claim
``ch6.velocity_bd_always_stable``).
"""

import itertools
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize

from teleop_drake.haptics.device import device_state_space
from teleop_drake.haptics.loop import (
    check_sampled_loop,
    loop_increment,
    radius_minus_one,
)
from teleop_drake.manipulator_models import OperatorConfig
from teleop_drake.validation import check_real

__all__ = [
    "STABILITY_MARGIN",
    "CriticalDamping",
    "StabilityIntervalWarning",
    "closed_loop_eigenvalues",
    "closed_loop_spectral_radius",
    "critical_damping_scan",
    "critical_device_damping",
    "damping_scale",
    "released_position_bd_threshold",
    "released_velocity_threshold",
    "worst_passive_operator",
]

STABILITY_MARGIN = 1e-12  # stable ⇔ ρ < 1 − STABILITY_MARGIN (module docstring)


class StabilityIntervalWarning(RuntimeWarning):
    """The set of stabilising ``b`` on the scanned range is not one interval."""


def _increments(
    b, device_mass, stiffness, damping, time_step, sampling, method, operator
):
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, sampling, method, operator
    )
    b = check_real("b", b, low=0.0, unit="N·s/m")
    return np.linalg.eigvals(loop_increment(b, m, wall, operator))


def closed_loop_eigenvalues(
    b, device_mass, stiffness, damping, time_step, sampling, method, operator=None
):
    """Eigenvalues of the exact ZOH-discretised loop, structural ``z = 1`` modes removed.

    Parameters
    ----------
    b : float
        Device damping (N·s/m, ≥ 0).
    device_mass : float
        ``m`` (kg, > 0).
    stiffness, damping : float
        Virtual ``K`` (N/m, ≥ 0) and ``B`` (N·s/m, finite).
    time_step : float
        ``T`` (s, > 0).
    sampling : {"position", "velocity"}
    method : {"backward_difference", "tustin"}
    operator : OperatorConfig, TransferFunction or None
        The grasping hand; ``None`` is the released device.

    Returns
    -------
    ndarray of complex, shape (n,)
        ``n`` = device states + wall state (if it reaches the force) − deflated
        drift modes (module docstring).
    """
    return 1.0 + _increments(
        b, device_mass, stiffness, damping, time_step, sampling, method, operator
    )


def closed_loop_spectral_radius(
    b, device_mass, stiffness, damping, time_step, sampling, method, operator=None
):
    """Spectral radius of the exact ZOH-discretised loop (module docstring).

    Parameters
    ----------
    b, device_mass, stiffness, damping, time_step, sampling, method, operator
        As in :func:`closed_loop_eigenvalues`: ``b`` and ``m`` of the device
        (N·s/m, kg), the wall's ``K`` (N/m), ``B`` (N·s/m) and ``T`` (s), the
        sampled signal, the wall's discretisation, and the grasping hand.

    Returns
    -------
    float
        ``max |λ|``. The loop is asymptotically stable (modulo the
        equilibrium family of velocity-sampled walls) if and only if
        ``ρ < 1``.
    """
    mu = _increments(
        b, device_mass, stiffness, damping, time_step, sampling, method, operator
    )
    return 1.0 + radius_minus_one(mu)


def damping_scale(stiffness, damping, time_step, device_mass):
    """The damping scale of the scans: Colgate's ``KT/2 + |B|`` (6.6).

    Parameters
    ----------
    stiffness, damping, time_step, device_mass : float
        ``K`` (N/m), ``B`` (N·s/m), ``T`` (s), ``m`` (kg).

    Returns
    -------
    float
        ``KT/2 + |B|``, or ``10⁻³ m/T`` if that is zero (no wall) (N·s/m).
    """
    s = float(stiffness) * float(time_step) / 2.0 + abs(float(damping))
    return s if s > 0 else 1e-3 * float(device_mass) / float(time_step)


@dataclass
class CriticalDamping:
    """Details of a :func:`critical_device_damping` computation.

    Attributes
    ----------
    damping : float
        The critical ``b*`` (N·s/m). It is 0 if ``b = 0`` is already stable,
        or if the boundary is below ``resolution``. The second case covers
        loops that are marginal at ``b = 0`` and stable for every ``b > 0``,
        such as the velocity-BD wall with ``B = 0``. It is ``inf`` if no
        scanned ``b`` stabilises the loop.
    solver : str
    resolution : float
        Absolute resolution of ``b*`` (N·s/m). Eigenvalue solver:
        ``10 · STABILITY_MARGIN · 2M/T``, the shift in ``b`` that the margin's
        worth of rounding in ``ρ`` makes. Simulation solver:
        ``settings.resolution ×`` :func:`damping_scale`.
    bracket : (float, float)
        The last unstable and first stable ``b`` of the upward scan.
    stable_intervals : list of (float, float)
        Maximal runs of stable grid points: first and last stable grid
        value of each run (eigenvalue solver, or simulation with
        ``check_interval``). An empty list means the set was not checked
        beyond the first stable point, or nothing was stable.
    interval : bool or None
        ``True`` if the stable grid points form one run reaching the top of
        the scan. ``None`` if this was not checked.
    evaluations : int
        Spectral radii or simulations used.
    verdicts : list of (float, SimulationVerdict)
        Simulation solver only: every run, in order.
    elapsed : float
        Wall-clock seconds.
    """

    damping: float
    solver: str
    resolution: float
    bracket: tuple
    stable_intervals: list
    interval: object
    evaluations: int
    verdicts: list = field(default_factory=list)
    elapsed: float = 0.0


def _runs(grid, stable):
    """Maximal runs of stable grid points as ``(first, last)`` grid values."""
    runs, start, last = [], None, None
    for g, s in zip(grid, stable, strict=True):
        if s:
            start = g if start is None else start
            last = g
        elif start is not None:
            runs.append((start, last))
            start = None
    if start is not None:
        runs.append((start, last))
    return runs


def critical_damping_scan(
    rate,
    grid,
    *,
    solver,
    resolution,
    rtol,
    check_interval,
    b_max,
    margin=0.0,
    verdicts=None,
    start=None,
):
    """Smallest ``b`` with ``rate(b) < 0``.

    The scan and root search of :func:`critical_device_damping`.

    Parameters
    ----------
    rate : callable ``float -> float``
        Negative ⇔ stable at device damping ``b`` (N·s/m), continuous in ``b``
        across the stability boundary (``±inf`` allowed for early-exit
        verdicts). The eigenvalue solver passes ``ρ(b) − 1 + margin``; the
        Drake verdict
        (:func:`~teleop_drake.haptic_stability.simulated_critical_device_damping`)
        the measured energy growth rate.
    grid : ndarray, shape (n,)
        Increasing scan points (N·s/m); those above ``b_max`` are dropped.
    solver : str
        Recorded in the result.
    resolution : float
        ``b*`` at or below it is reported as 0 (N·s/m).
    rtol : float
        Relative tolerance of the root search.
    check_interval : bool
        Evaluate the rest of the grid to test that the stable set is an interval.
    b_max : float
        Top of the scan (N·s/m).
    margin : float
        ``rate``'s offset from the boundary itself: if the bracket's unstable
        end has ``rate ≥ margin``, the root of ``rate − margin`` is refined.
    verdicts : list or None
        Stored in the result (the caller's record of its evaluations).
    start : float or None
        ``time.perf_counter()`` at the start of the caller's computation.

    Returns
    -------
    CriticalDamping
    """
    start = time.perf_counter() if start is None else start
    verdicts = [] if verdicts is None else verdicts
    grid = grid[grid <= b_max * (1 + 1e-12)]
    evaluations = 0

    def value(b):
        nonlocal evaluations
        evaluations += 1
        return rate(b)

    def result(b_star, bracket, runs, interval):
        if 0 < b_star <= resolution:
            b_star = 0.0
        return CriticalDamping(
            b_star,
            solver,
            resolution,
            bracket,
            runs,
            interval,
            evaluations,
            verdicts,
            time.perf_counter() - start,
        )

    at_zero = value(0.0)
    if at_zero < 0:
        return result(0.0, (0.0, 0.0), [], None)
    lo, lo_value, hi_index = 0.0, at_zero, None
    for i, g in enumerate(grid):
        v = value(g)
        if v < 0:
            hi_index, hi_value = i, v
            break
        lo, lo_value = g, v
    if hi_index is None:
        return result(math.inf, (lo, math.inf), [], None)
    hi = grid[hi_index]
    fa = lo_value
    if not np.isfinite(fa) or not np.isfinite(hi_value):
        # an early-exit verdict (±inf): bisect on the verdict until both ends are finite
        for _ in range(200):
            if np.isfinite(fa) and np.isfinite(hi_value):
                break
            mid = 0.5 * (lo + hi)
            v = value(mid)
            if v < 0:
                hi, hi_value = mid, v
            else:
                lo, fa = mid, v
            if hi - lo <= rtol * hi:
                break
    if hi - lo > rtol * hi:
        target = value
        if margin and fa >= margin:
            # the boundary itself, ρ = 1 (the margin only guards the verdicts)
            def target(b):
                return value(b) - margin

        b_star = brentq(
            target,
            lo,
            hi,
            xtol=1e-300,
            rtol=max(rtol, 4 * np.finfo(float).eps),
            maxiter=200,
        )
    else:
        b_star = 0.5 * (lo + hi)
    runs, interval = [], None
    if check_interval:
        rest = grid[hi_index:]
        stable = [True] + [value(g) < 0 for g in rest[1:]]
        runs = _runs(rest, stable)
        interval = len(runs) == 1 and runs[0][1] == rest[-1]
        if not interval:
            warnings.warn(
                f"the stabilising set of b is not an interval on [0, {b_max:.4g}] N·s/m: "
                f"stable grid runs {[(round(a, 6), round(c, 6)) for a, c in runs]}",
                StabilityIntervalWarning,
                stacklevel=3,
            )
    return result(float(b_star), (float(lo), float(hi)), runs, interval)


def critical_device_damping(
    device_mass,
    stiffness,
    damping,
    time_step,
    sampling,
    method,
    operator=None,
    *,
    rtol=1e-10,
    b_max=None,
    check_interval=True,
    full_output=False,
):
    """Smallest device damping ``b ≥ 0`` for which the exact sampled loop is asymptotically stable.

    Parameters
    ----------
    device_mass : float
        ``m`` (kg, > 0).
    stiffness, damping : float
        Virtual ``K`` (N/m, ≥ 0) and ``B`` (N·s/m).
    time_step : float
        ``T`` (s, > 0).
    sampling : {"position", "velocity"}
    method : {"backward_difference", "tustin"}
        The wall's discretisation.
    operator : OperatorConfig, TransferFunction or None
        ``None``: released device (``Zh = 0``). ``TransferFunction``: a passive
        ``Zh(s)``.
    rtol : float
        Relative tolerance on ``b*``.
    b_max : float or None
        Top of the scan (N·s/m). Default ``10⁴ ×`` :func:`damping_scale`.
    check_interval : bool
        Keep scanning above ``b*`` to test that the stable set is an
        interval.
    full_output : bool
        Return a :class:`CriticalDamping` instead of the float.

    Returns
    -------
    float or CriticalDamping
        ``b*`` (N·s/m). It is 0 if ``b = 0`` is stable, or if the boundary lies
        within the resolution of 0 (see :attr:`CriticalDamping.resolution`:
        loops marginal at ``b = 0`` and stable for every ``b > 0``). It is
        ``inf`` if nothing up to ``b_max`` is stable.

    Notes
    -----
    The verdict is the spectral radius of the exact ZOH discretisation
    (:func:`closed_loop_spectral_radius`); the Drake simulation verdict on the
    same loop is
    :func:`~teleop_drake.haptic_stability.simulated_critical_device_damping`.
    Stability need not be monotone in ``b``. The scan
    (:func:`critical_damping_scan`) therefore goes upward from ``b = 0``, over
    ``b = s·2^{j/8}``, with ``s`` = :func:`damping_scale` and ``b`` from
    ``10⁻⁶ s`` up to ``b_max``. The first stable grid point brackets ``b*``
    with the previous one. Brent's method (bisection safeguarded by secant
    steps) then refines the root of ``ρ(b) − 1``, a continuous function that
    changes sign at the stability boundary (the verdicts of the scan use
    the margin). If stable grid points above ``b*`` are followed by
    unstable ones, the stable set is not an interval and a
    :class:`StabilityIntervalWarning` is issued.
    """
    start = time.perf_counter()
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, sampling, method, operator
    )
    scale = damping_scale(wall.stiffness, wall.damping, wall.time_step, m)
    b_max = (
        1e4 * scale
        if b_max is None
        else check_real("b_max", b_max, low=0.0, strict=True, unit="N·s/m")
    )
    rtol = check_real("rtol", rtol, low=0.0, strict=True)

    def rate(b):
        mu = _increments(
            b,
            m,
            wall.stiffness,
            wall.damping,
            wall.time_step,
            sampling,
            method,
            operator,
        )
        return radius_minus_one(mu) + STABILITY_MARGIN

    moving = device_state_space(m, 0.0, operator).moving_mass
    out = critical_damping_scan(
        rate,
        scale * 2.0 ** (np.arange(-160, 1000) / 8.0),
        solver="eigenvalue",
        resolution=10 * STABILITY_MARGIN * 2 * moving / float(wall.time_step),
        rtol=rtol,
        check_interval=bool(check_interval),
        b_max=b_max,
        margin=STABILITY_MARGIN,
        start=start,
    )
    return out if full_output else out.damping


def released_position_bd_threshold(device_mass, stiffness, damping, time_step):
    """Critical damping of the released, position-sampled BD wall, from the Jury test.

    Parameters
    ----------
    device_mass : float
        ``m`` (kg, > 0).
    stiffness, damping : float
        ``K`` (N/m, ≥ 0), ``B`` (N·s/m).
    time_step : float
        ``T`` (s, > 0).

    Returns
    -------
    float
        The smallest ``b ≥ 0`` satisfying every Jury condition of the cubic in
        the module docstring (N·s/m). This uses no eigenvalues. At the
        boundary ``a₃² − a₀² = a₃ a₁ − a₀ a₂``, a complex pair is on the unit
        circle. Returns 0 if ``b → 0⁺`` is already stable.
    """
    m, wall = check_sampled_loop(
        device_mass,
        stiffness,
        damping,
        time_step,
        "position",
        "backward_difference",
        None,
    )
    K, B, T = float(wall.stiffness), float(wall.damping), float(wall.time_step)

    def margins(b):
        delta = b * T / m
        a = math.exp(-delta)
        c = T * (-math.expm1(-delta)) / delta  # (m/b)(1 − a), accurate for small δ
        g1, g0 = T - c, c - a * T
        a3 = T * b
        a2 = (K * T + B) * g1 - T * b * (1 + a)
        a1 = (K * T + B) * g0 - B * g1 + T * a * b
        a0 = -B * g0
        p_minus = -a3 + a2 - a1 + a0
        return (-p_minus, a3 - abs(a0), a3 * a3 - a0 * a0 - abs(a3 * a1 - a0 * a2))

    def stable(b):
        return all(v > 0 for v in margins(b))

    scale = damping_scale(K, B, T, m)
    grid = scale * 2.0 ** (np.arange(-160, 200) / 8.0)
    if stable(grid[0]):
        return 0.0
    for lo, hi in itertools.pairwise(grid):  # noqa: B007 (lo is used after the loop)
        if stable(hi):
            break
    else:
        return math.inf
    worst = int(np.argmin(margins(lo)))
    return float(brentq(lambda b: margins(b)[worst], lo, hi, xtol=1e-300, rtol=1e-13))


def released_velocity_threshold(device_mass, stiffness, damping, time_step, method):
    """Critical damping of the released, velocity-sampled wall, in closed form (module docstring).

    Parameters
    ----------
    device_mass : float
        ``m`` (kg, > 0).
    stiffness, damping : float
        ``K`` (N/m, ≥ 0), ``B`` (N·s/m, ≥ 0).
    time_step : float
        ``T`` (s, > 0).
    method : {"backward_difference", "tustin"}

    Returns
    -------
    float
        BD: the positive root of ``b = (KT/2 + B) tanh(bT/2m)`` if
        ``(KT/2 + B) T > 2m``, else 0. Tustin: ``max(KT/2 − B, b_v)``, where
        ``b_v`` is the positive root of ``b = B tanh(bT/2m)`` if ``BT > 2m``,
        else 0 (N·s/m). A result of 0 means ``b → 0⁺`` is stable. The loop is
        marginal at ``b = 0`` itself when ``B = 0``.
    """
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, "velocity", method, None
    )
    K, B, T = float(wall.stiffness), float(wall.damping), float(wall.time_step)
    if B < 0:
        raise ValueError(f"damping must be ≥ 0 for the closed form; got {B!r}")

    def fixed_point(gain):
        # positive root of b = gain·tanh(bT/2m); exists iff gain·T/(2m) > 1
        if gain * T <= 2 * m:
            return 0.0
        return brentq(
            lambda b: b - gain * math.tanh(b * T / (2 * m)),
            1e-300,
            gain,
            xtol=1e-300,
            rtol=1e-15,
        )

    if method == "backward_difference":
        return fixed_point(K * T / 2 + B)
    return max(K * T / 2 - B, fixed_point(B))


def worst_passive_operator(
    b,
    device_mass,
    stiffness,
    damping,
    time_step,
    sampling,
    method,
    *,
    seed=0,
    harmonics=4,
    n_random=8,
    max_hand_mass=2.0,
    min_hand_damping=1e-4,
    maxiter=800,
):
    """Search for the passive hand ``Zh = mh s + bh + kh/s`` that maximises ``ρ`` at ``b``.

    Parameters
    ----------
    b : float
        Device damping (N·s/m, ≥ 0).
    device_mass, stiffness, damping, time_step, sampling, method
        As in :func:`closed_loop_eigenvalues`.
    seed : int
        Seed of the random starting points (``numpy.random.default_rng``).
    harmonics : int
        Structured starts put the loop resonance ``√(kh/(m + mh))`` just
        below and just above ``(2j + 1) ω_N`` for ``j < harmonics``, where
        ``ω_N = π/T``. These are the odd multiples of the Nyquist frequency,
        which alias onto it. Each start uses three hand masses and a light
        damping.
    n_random : int
        Extra starts, uniform in the log-parameter box.
    max_hand_mass : float
        Upper bound on ``mh`` (kg). The default 2 kg is the top of the
        hand/arm range in :class:`OperatorConfig`. An unbounded, undamped
        heavy hand makes ``ρ → 1⁻`` trivially.
    min_hand_damping : float
        Lower bound on ``bh`` (N·s/m, > 0).
    maxiter : int
        Nelder–Mead iterations per start.

    Returns
    -------
    (OperatorConfig or None, float)
        The worst hand found and its spectral radius. If the released device
        (``Zh = 0``, the family's corner) is at least as bad, it returns
        ``(None, ρ_released)``, so the radius is never below the released
        one.

    Notes
    -----
    Each start runs Nelder–Mead in ``(log₁₀ mh, log₁₀ bh, log₁₀ kh)`` within
    ``mh ∈ [10⁻⁴ kg, max_hand_mass]``, ``bh ∈ [min_hand_damping, 10³]`` and
    ``kh ∈ [10⁻², (m + max_hand_mass)(2·harmonics·ω_N)²]``. The objective is
    :func:`closed_loop_spectral_radius`. The search is local and seeded.
    A radius above 1 proves that the bound tested is not robust; a radius
    below 1 is evidence, not proof, that it is.
    """
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, sampling, method, None
    )
    b = check_real("b", b, low=0.0, unit="N·s/m")
    mh_max = check_real(
        "max_hand_mass", max_hand_mass, low=1e-4, strict=True, unit="kg"
    )
    bh_min = check_real(
        "min_hand_damping", min_hand_damping, low=0.0, strict=True, unit="N·s/m"
    )
    harmonics, n_random, maxiter = int(harmonics), int(n_random), int(maxiter)
    if harmonics < 1 or n_random < 0 or maxiter < 1:
        raise ValueError("need harmonics ≥ 1, n_random ≥ 0, maxiter ≥ 1")
    wn = math.pi / float(wall.time_step)
    lo = np.array([-4.0, math.log10(bh_min), -2.0])
    hi = np.array(
        [math.log10(mh_max), 3.0, math.log10((m + mh_max) * (2 * harmonics * wn) ** 2)]
    )
    if np.any(hi <= lo):
        raise ValueError(
            "empty search box: raise max_hand_mass or lower min_hand_damping"
        )
    args = (m, wall.stiffness, wall.damping, wall.time_step, sampling, method)

    def radius(p):
        mh, bh, kh = 10.0 ** np.clip(p, lo, hi)
        return closed_loop_spectral_radius(b, *args, OperatorConfig(mh, bh, kh))

    starts = []
    for j in range(harmonics):
        for mh in (0.05 * mh_max, 0.25 * mh_max, mh_max):
            for detune in (0.97, 1.03):
                kh = (m + mh) * ((2 * j + 1) * wn * detune) ** 2
                starts.append(np.clip(np.log10([mh, 10 * bh_min, kh]), lo, hi))
    rng = np.random.default_rng(seed)
    starts += list(rng.uniform(lo, hi, size=(n_random, 3)))
    best_op, best = None, closed_loop_spectral_radius(b, *args, None)
    for x0 in starts:
        r = minimize(
            lambda p: -radius(p),
            x0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi, strict=True)),
            options={"maxiter": maxiter, "xatol": 1e-4, "fatol": 1e-12},
        )
        if -r.fun > best:
            best = float(-r.fun)
            mh, bh, kh = 10.0 ** np.clip(r.x, lo, hi)
            best_op = OperatorConfig(float(mh), float(bh), float(kh))
    return best_op, best
