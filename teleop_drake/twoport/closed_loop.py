"""Closed-loop characteristic roots of a teleoperator with an exact delay (thesis ch. 2, 5).

A four-channel architecture (:class:`~teleop_drake.twoport.fourchannel.FourChannel`,
fig. 2.3) coupled to an operator impedance ``Zh`` (``Fh = -Zh Vh``, eq. (2.1)
without the exogenous force) and an environment impedance ``Ze``
(``Fe = Ze Ve``, eq. (2.2)) has, from eqs. (2.3)–(2.4) and (2.22) in
positions ``X`` (``V = s X``)::

    (Zcm + C61 Zh) s Xh + e^{-sTd} (C4 + C2 Ze) s Xe = 0
    -e^{-sTd} (C1 - C3 Zh) s Xh + (Zcs + C51 Ze) s Xe = 0

so its characteristic function is the retarded quasi-polynomial

.. math::  f(s) = a(s) + b(s)\\,e^{-2 s T_d},

``a = D (Zcm + C61 Zh) s (Zcs + C51 Ze) s`` and
``b = D (C4 + C2 Ze) s (C1 - C3 Zh) s``, with ``D`` the product of the
denominators of the blocks as the time-domain controller realises them (each
velocity channel acts on a measured position, ``G(s) s``, and a block appears
once in ``D`` however often it is used), so ``f`` is the characteristic
polynomial of the realisation when ``Td = 0``.

* :func:`closed_loop_roots` finds the rightmost roots: the number of roots
  right of a vertical line comes from the argument principle (the line plus a
  half-circle on which ``|b e^{-2sTd}| < |a|``), the roots from Newton's
  method on the exact ``f`` seeded by Padé approximants (and a grid), and the
  two must agree.
* With a sample period ``T`` the loop is the sampled-data one of
  :mod:`teleop_drake.diagrams.teleoperation`: exact ZOH plants (the hand and a
  linear environment inside the continuous dynamics), controllers discretised
  with ``scipy.signal.cont2discrete`` and a held (state) output, delay lines of
  ``N = Td/T`` samples. Its lifted map ``w_{k+1} = P w_k + Q d_k`` (``d_k``: the
  measurements sent ``N`` samples ago) has the eigenvalues ``z`` solving
  ``det(z I - P - z^{-N} Q M) = 0``; they are found the same way (winding of
  the determinant on circles ``|z| = ρ``, Newton from seeds) and reported as
  ``s = ln z / T``.
* :func:`critical_delay`: the smallest ``Td`` with a root on ``jω``. A root
  ``jω`` needs ``|a(jω)| = |b(jω)|``, a real polynomial equation in ω, and
  then ``e^{-2jωTd} = -a/b`` fixes ``Td``.

Plain numpy/scipy (no pydrake).
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.signal import cont2discrete, tf2ss

from .fourchannel import FourChannel, TransferFunction, as_transfer_function

__all__ = [
    "ClosedLoopRoots",
    "CriticalDelay",
    "characteristic_quasi_polynomial",
    "closed_loop_roots",
    "critical_delay",
    "dominant_mode",
]

_VELOCITY_CHANNELS = ("cm", "cs", "c1", "c4")
_DISCRETISATIONS = ("bilinear", "backward_diff", "zoh", "foh", "euler")


def _position_form(tf):
    """``G(s) s`` (the block acting on a measured position), cancelling an integrator of ``G``."""
    if tf.den[-1] == 0:
        return TransferFunction(tf.num, tf.den[:-1])
    return TransferFunction(np.polymul(tf.num, [1.0, 0.0]), tf.den)


def _blocks(arch, operator, environment):
    if not isinstance(arch, FourChannel):
        raise TypeError(
            f"architecture must be a FourChannel; got {type(arch).__name__}"
        )
    blocks = {
        k: as_transfer_function(k, getattr(arch, k))
        for k in ("zm", "zs", "cm", "cs", "c1", "c2", "c3", "c4", "c5", "c6")
    }
    blocks["zh"] = as_transfer_function("operator", operator)
    blocks["ze"] = as_transfer_function("environment", environment)
    for k in _VELOCITY_CHANNELS + ("zm", "zs", "zh", "ze"):
        blocks[k] = _position_form(blocks[k])
    return blocks


def characteristic_quasi_polynomial(architecture, operator, environment):
    """Coefficients of ``f(s) = a(s) + b(s) e^{-2 s Td}`` (module docstring).

    Parameters
    ----------
    architecture : FourChannel
        The blocks as realised (e.g. filtered by
        :func:`~teleop_drake.systems.controllers.filtered_architecture`);
        ``architecture.delay`` is not used.
    operator, environment : TransferFunction or float
        ``Zh`` and ``Ze`` in N·s/m (on velocity), e.g. ``0.5 s + 5 + 200/s``.

    Returns
    -------
    (a, b) : ndarrays
        Real polynomial coefficients, highest power first (``numpy.polyval``
        order), normalised so that ``a`` is monic.
    """
    bl = _blocks(architecture, operator, environment)
    # Terms of the four entries as (sign, blocks); the master and slave
    # plants enter the position equations as Zm s, Zs s.
    n11 = [(1, ("zm",)), (1, ("cm",)), (1, ("zh",)), (1, ("c6", "zh"))]
    n22 = [(1, ("zs",)), (1, ("cs",)), (1, ("ze",)), (1, ("c5", "ze"))]
    p = [(1, ("c4",)), (1, ("c2", "ze"))]
    q = [(1, ("c1",)), (-1, ("c3", "zh"))]
    names = sorted(bl)

    def expand(left, right):
        total = np.zeros(1)
        for s1, b1 in left:
            for s2, b2 in right:
                used = b1 + b2
                term = np.array([float(s1 * s2)])
                for name in names:
                    tf = bl[name]
                    term = np.polymul(term, tf.num if name in used else tf.den)
                total = np.polyadd(total, term)
        return total

    a, b = np.trim_zeros(expand(n11, n22), "f"), np.trim_zeros(expand(p, q), "f")
    if a.size == 0:
        raise ValueError(
            "the closed loop is degenerate: a(s) = 0 (no delay-free dynamics)"
        )
    lead = a[0]
    return a / lead, (b / lead if b.size else np.zeros(1))


def _split_zero_roots(a, b):
    """Roots at ``s = 0`` for every delay: ``(a / s^k, b / s^k, k, m)``.

    ``k`` is the common factor ``s^k`` of ``a`` and ``b`` (integrators of
    channels the loop leaves undriven, e.g. ``C2``, ``C5`` on ``Fe`` in free
    motion); ``m = 1`` when the reduced ``a(0) + b(0) = 0`` as well (a
    position offset the loop does not restore, e.g. the integrators of
    ``C1``–``C4`` against a spring wall), since ``e^{0} = 1`` for every delay.
    """
    k = 0
    while (
        a.size > 1
        and a[-1] == 0
        and (b.size == 1 and b[0] == 0 or b.size > 1 and b[-1] == 0)
    ):
        a = a[:-1]
        b = b[:-1] if b.size > 1 else b
        k += 1
    m = int(abs(a[-1] + b[-1]) <= 1e-12 * (abs(a[-1]) + abs(b[-1])))
    return a, b, k, m


# ----------------------------------------------------------------------------
# Roots of a + b e^{-τ s}
# ----------------------------------------------------------------------------


class _QuasiPolynomial:
    """``f(s) = a(s) + b(s) e^{-τ s}`` with its derivative and root counts."""

    def __init__(self, a, b, tau):
        self.a, self.b, self.tau = (
            np.asarray(a, float),
            np.asarray(b, float),
            float(tau),
        )
        self.da, self.db = np.polyder(self.a), np.polyder(self.b)
        na, nb = self.a.size - 1, np.trim_zeros(self.b, "f").size - 1
        if self.tau > 0 and nb > na:
            raise ValueError("the loop is of advanced type (deg b > deg a): not causal")
        self.neutral = self.tau > 0 and nb == na and np.any(self.b)
        self.neutral_ratio = abs(self.b[0] / self.a[0]) if self.neutral else 0.0
        if self.neutral_ratio >= 1:
            raise ValueError(
                "the loop is a neutral system with |b_n / a_n| ≥ 1: infinitely many roots "
                "at or right of the imaginary axis (no stability margin against delay)"
            )

    def __call__(self, s):
        s = np.asarray(s, complex)
        with np.errstate(over="ignore", invalid="ignore"):
            return np.polyval(self.a, s) + np.polyval(self.b, s) * np.exp(-self.tau * s)

    def newton_step(self, s, m=0):
        """Newton step for ``f(s) / s^m``: ``-f / (f' - m f / s)``.

        The ``m`` roots at 0 are divided out.
        """
        with np.errstate(all="ignore"):
            e = np.exp(-self.tau * s)
            f = np.polyval(self.a, s) + np.polyval(self.b, s) * e
            df = (
                np.polyval(self.da, s)
                + (np.polyval(self.db, s) - self.tau * np.polyval(self.b, s)) * e
            )
            if m:
                df = df - m * f / s
            return -f / df

    def shifted(self, sigma):
        """The same function of ``s - σ`` (roots right of ``Re s = σ`` → right half-plane)."""
        shift = np.polynomial.Polynomial([sigma, 1.0])

        def sh(c):
            return (np.polynomial.Polynomial(c[::-1])(shift)).coef[::-1]

        return _QuasiPolynomial(
            sh(self.a), sh(self.b) * math.exp(-self.tau * sigma), self.tau
        )

    def radius(self):
        """``R`` with ``|b(s)| ≤ q |a(s)|`` for ``|s| ≥ R`` (``q < 1``).

        No root lies beyond ``R``, so no winding is counted there.
        """
        q = 0.5 if not self.neutral else 0.5 * (1 + self.neutral_ratio)
        ra = np.abs(np.roots(self.a)) if self.a.size > 1 else np.zeros(1)
        rho = float(np.max(ra, initial=0.0))
        bk = np.abs(self.b[::-1])
        r = max(1.0, 2 * rho)
        for _ in range(200):
            lower = abs(self.a[0]) * np.prod(r - ra) if ra.size else abs(self.a[0])
            upper = float(np.sum(bk * r ** np.arange(bk.size)))
            if q * lower >= upper:
                return r
            r *= 2
        raise RuntimeError("no radius bounds the roots (check the coefficients)")

    def count_rhp(self):
        """Roots with ``Re s > 0`` by the argument principle (module docstring)."""
        r = self.radius()
        # Quarter arc R e^{jφ}, φ: 0 → π/2; arg f = arg a + arg(1 + w), |w| < 1.
        phi = np.linspace(0.0, 0.5 * np.pi, 64 * self.a.size + 1)
        s = r * np.exp(1j * phi)
        av = np.polyval(self.a, s)
        w = np.polyval(self.b, s) * np.exp(-self.tau * s) / av
        arc = np.unwrap(np.angle(av)) + np.angle(1 + w)
        # Imaginary axis ω: 0 → R, refined until no phase step exceeds π/4.
        step = min(r / 256, np.pi / (8 * self.tau) if self.tau > 0 else r / 256)
        om = np.linspace(0.0, r, int(np.ceil(r / step)) + 1)
        for _ in range(40):
            fv = self(1j * om)
            if np.any(np.abs(fv) == 0):
                raise ValueError(
                    "a closed-loop root lies on the imaginary axis (marginal case)"
                )
            # d arg f / dω = Re(f'/f) at s = jω; refine where phase or rate·step > π/4
            with np.errstate(all="ignore"):
                rate = np.abs((1.0 / self.newton_step(1j * om)).real)
            rate = np.where(np.isfinite(rate), rate, np.inf)
            jump = (np.abs(np.angle(fv[1:] / fv[:-1])) > np.pi / 4) | (
                np.maximum(rate[1:], rate[:-1]) * np.diff(om) > np.pi / 4
            )
            if not jump.any():
                break
            om = np.sort(np.concatenate([om, 0.5 * (om[:-1] + om[1:])[jump]]))
        axis = np.unwrap(np.angle(fv))
        # arc runs from f(R) to f(jR), the axis from f(0) to f(jR): Z = (Δarc - Δaxis)/π
        z = ((arc[-1] - arc[0]) - (axis[-1] - axis[0])) / np.pi
        return round(z)

    def branch_seeds(self, sigma, iterations=40):
        """Fixed points of ``s = -(Log(-a(s)/b(s)) + 2πjk)/τ``, one per branch ``k``.

        Every root solves ``e^{-τs} = -a(s)/b(s)``; the branches ``k`` cover the
        roots right of ``Re s = σ``, whose ``|ω|`` is below the radius of the
        quasi-polynomial shifted by ``σ``.
        """
        if self.tau == 0 or not np.any(self.b):
            return np.zeros(0, complex)
        wmax = self.shifted(sigma).radius()
        k = np.arange(-int(np.ceil(wmax * self.tau / (2 * np.pi))) - 1, 1)
        s = -2j * np.pi * k / self.tau + max(sigma, 0.0)
        with np.errstate(all="ignore"):
            for _ in range(iterations):
                s = (
                    -(
                        np.log(-np.polyval(self.a, s) / np.polyval(self.b, s))
                        + 2j * np.pi * k
                    )
                    / self.tau
                )
        return s[np.isfinite(s)]

    def pade_seeds(self, order):
        """Roots of ``a Q + b P`` with ``P/Q`` the ``order``-th Padé approximant of ``e^{-τ s}``."""
        # c_k = C(m, k) (2m - k)! / (2m)! τ^k ; Q(s) = Σ c_k s^k, P(s) = Σ (-1)^k c_k s^k
        k = np.arange(order + 1)
        c = np.array(
            [
                math.comb(order, int(i))
                * math.factorial(2 * order - int(i))
                / math.factorial(2 * order)
                * self.tau ** int(i)
                for i in k
            ]
        )
        qpoly = c[::-1]
        ppoly = (c * (-1.0) ** k)[::-1]
        return np.roots(
            np.polyadd(np.polymul(self.a, qpoly), np.polymul(self.b, ppoly))
        )


_START = 0.9377
"""First counting line at ``-0.9377/τ``: an arbitrary factor keeps it off the round
values (``-1/τ`` with ``τ`` = a filter time constant) where a block pole may sit."""


def _abscissa(count, start, n_roots):
    """A line ``Re s = σ < 0`` with at least ``n_roots`` roots right of it, not many more.

    ``count(σ)`` is the number of roots right of ``σ`` (non-increasing in σ).
    Doubling from ``start`` brackets the first σ with enough roots, then a
    bisection moves it right to just left of the ``n_roots``-th root.
    """
    hi, lo, c_lo = 0.0, start, count(start)
    for _ in range(60):
        if c_lo >= n_roots:
            break
        hi, _c_hi = lo, c_lo
        lo *= 2
        c_lo = count(lo)
    else:
        raise RuntimeError(f"fewer than {n_roots} roots right of Re s = {lo:g}")
    for _ in range(8):
        if c_lo <= n_roots + 4 or hi - lo < 1e-3 * abs(lo):
            break
        mid = 0.5 * (lo + hi)
        c_mid = count(mid)
        if c_mid >= n_roots:
            lo, c_lo = mid, c_mid
        else:
            hi = mid
    return lo, c_lo


def _refine(step, seeds, accept, iterations=60, wrap=None):
    """Newton from each seed; returns the converged roots (``wrap``-ped) accepted by ``accept``."""
    s = np.unique(np.round(np.asarray(seeds, complex).ravel(), 10))
    s = s[np.isfinite(s) & (s.imag >= -1e-9 * (1 + np.abs(s)))]
    active = np.arange(s.size)
    done = np.zeros(s.shape, bool)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            if not active.size:
                break
            ds = step(s[active])
            bad = ~np.isfinite(ds)
            s[active] = s[active] + np.where(bad, 0.0, ds)
            conv = ~bad & (np.abs(ds) <= 1e-13 * (1 + np.abs(s[active])))
            done[active[conv]] = True
            active = active[~conv & ~bad]
        if active.size:
            # Newton stalls at the round-off floor of f (clustered filter poles):
            # accept a final step below 1e-7 relative, the accuracy then reached.
            ds = step(s[active])
            done[
                active[np.isfinite(ds) & (np.abs(ds) <= 1e-7 * (1 + np.abs(s[active])))]
            ] = True
    s = s[done & np.isfinite(s)]
    if wrap is not None:
        s = wrap(s)
    return s[accept(s)]


def _real(r, edge):
    """True for a root counted once: real, or (sampled loop) on the edge ``Im s = π/T``."""
    return r.imag == 0 or (edge is not None and r.imag == edge)


def _unique(roots, scale, edge=None):
    """Deduplicate roots (upper half-plane representatives) to ``1e-7`` relative.

    ``edge`` = ``π/T`` for the sampled loop: ``Im s = ±π/T`` is one negative real ``z``.
    """
    out = []
    for r in sorted(roots, key=lambda v: (-v.real, -v.imag)):
        r = complex(r.real, abs(r.imag))
        if abs(r.imag) <= 1e-9 * (1 + abs(r)):
            r = complex(r.real, 0.0)
        if edge is not None and abs(r.imag - edge) <= 1e-9 * edge:
            r = complex(r.real, edge)
        if all(abs(r - o) > 1e-7 * (scale + abs(r)) for o in out):
            out.append(r)
    return out


def _with_conjugates(upper, edge=None):
    full = []
    for r in upper:
        full.append(r)
        if not _real(r, edge):
            full.append(r.conjugate())
    return np.array(sorted(full, key=lambda v: (-v.real, -v.imag)), complex)


def _n_counted(upper, edge=None):
    return sum(1 if _real(r, edge) else 2 for r in upper)


@dataclass(frozen=True)
class ClosedLoopRoots:
    """Rightmost characteristic roots of a closed teleoperation loop.

    Attributes
    ----------
    roots : ndarray of complex, shape (n,)
        Roots in rad/s, rightmost first (conjugate pairs adjacent, ``+jω``
        first): every root right of ``abscissa``.
    unstable : int
        Number of roots with ``Re s > 0`` (conjugates counted); the loop is
        stable iff 0.
    abscissa : float
        The vertical line ``Re s = abscissa`` (1/s) right of which ``roots``
        is complete (also verified by the argument principle).
    delay : float
        One-way delay ``Td`` (s).
    time_step : float or None
        ``T`` (s) of the sampled-data loop; ``None`` for the continuous one.
    z : ndarray of complex or None
        For the sampled-data loop, the eigenvalues ``e^{sT}`` of the lifted map.
    zero_roots : int
        Roots at ``s = 0`` for every delay (integrators the loop leaves
        undriven or an unrestored position offset, see
        ``_split_zero_roots``), not listed in ``roots`` and not counted as
        unstable.
    """

    roots: np.ndarray
    unstable: int
    abscissa: float
    delay: float
    time_step: object
    z: object = None
    zero_roots: int = 0

    @property
    def rightmost(self):
        """The rightmost root (``+jω`` of a pair), rad/s."""
        return complex(self.roots[0])

    @property
    def stable(self):
        """True when no root has ``Re s > 0``."""
        return self.unstable == 0


def _check_delay(delay):
    td = float(delay)
    if not np.isfinite(td) or td < 0:
        raise ValueError(f"delay must be a finite time ≥ 0 s; got {delay!r}")
    return td


def _check_n_roots(n_roots):
    if (
        isinstance(n_roots, bool)
        or not isinstance(n_roots, (int, np.integer))
        or n_roots < 1
    ):
        raise ValueError(f"n_roots must be an integer ≥ 1; got {n_roots!r}")
    return int(n_roots)


def _continuous_roots(qp, n_roots, m=0):
    """``(roots, unstable, σ)``; ``m`` roots at ``s = 0`` (``_split_zero_roots``) divided out."""
    scale = (
        1.0 + float(np.max(np.abs(np.roots(qp.a)), initial=0.0))
        if qp.a.size > 1
        else 1.0
    )
    if qp.tau == 0 or not np.any(qp.b):
        roots = np.roots(np.polyadd(qp.a, qp.b))
        roots = np.delete(roots, np.argsort(np.abs(roots))[:m])
        roots = np.array(sorted(roots, key=lambda v: (-v.real, -v.imag)), complex)
        return (
            roots,
            int(np.sum(roots.real > 0)),
            float(roots[-1].real - 1.0) if roots.size else 0.0,
        )
    sigma, count = _abscissa(
        lambda x: qp.shifted(x).count_rhp(), -_START / qp.tau, n_roots + m
    )
    count -= m

    def step(s):
        return qp.newton_step(s, m)

    seeds = [qp.branch_seeds(sigma)]
    for order in (4, 8, 16, 24):
        seeds.append(qp.pade_seeds(order))
        found = _unique(
            _refine(step, np.concatenate(seeds), lambda s: s.real > sigma), scale
        )
        if _n_counted(found) == count:
            roots = _with_conjugates(found)
            return roots, int(np.sum(roots.real > 0)), sigma
    raise RuntimeError(
        f"found {_n_counted(found)} roots right of Re s = {sigma:g} but the argument "
        f"principle counts {count}"
    )


# ----------------------------------------------------------------------------
# Sampled-data loop
# ----------------------------------------------------------------------------


def _termination(name, tf):
    """``(m, b, k)`` of an impedance ``m s + b + k/s`` (kg, N·s/m, N/m)."""
    p = _position_form(tf)
    if p.den.size != 1 or p.num.size > 3:
        raise ValueError(
            f"{name} must be a mass–damper–spring m s + b + k/s for the sampled-data loop "
            f"(it is realised inside the continuous plant); got {tf!r}"
        )
    num = np.concatenate([np.zeros(3 - p.num.size), p.num]) / p.den[0]
    return tuple(float(v) for v in num)


def _side_controller(arch, channels, time_step, discretisation):
    """Discretised ``(Ad, Bd, Cd, Dd)`` of one controller side, 4 inputs (block diagonal)."""
    blocks = []
    for name, sign, on_position in channels:
        g = getattr(arch, name)
        g = _position_form(g) if on_position else g
        if np.any(g.num) and np.trim_zeros(g.num, "f").size > g.den.size:
            raise ValueError(
                f"block {name} is improper on its measured signal: filter it first "
                "(teleop_drake.systems.controllers.filtered_architecture)"
            )
        blocks.append(tf2ss(sign * g.num, g.den) if np.any(g.num) else None)
    n = sum(0 if b is None else np.atleast_2d(b[0]).shape[0] for b in blocks)
    a, bm, c, d = np.zeros((n, n)), np.zeros((n, 4)), np.zeros((1, n)), np.zeros((1, 4))
    i = 0
    for j, blk in enumerate(blocks):
        if blk is None:
            continue
        ai, bi, ci, di = (np.atleast_2d(v) for v in blk)
        m = ai.shape[0]
        a[i : i + m, i : i + m], bm[i : i + m, j : j + 1], c[:, i : i + m] = ai, bi, ci
        d[0, j] = di[0, 0]
        i += m
    if n:
        a, bm, c, d, _ = cont2discrete((a, bm, c, d), time_step, method=discretisation)
    return a, bm, c, d


def _lifted_map(arch, operator, environment, time_step, discretisation):
    """``(P, Q, M)``: ``w_{k+1} = P w_k + Q d_k`` with ``d_k = M w_{k-N}``.

    ``w = [xm, vm, xs, vs, master controller state, um, slave controller state, us]``;
    ``d = [xh, Fh, xe, Fe]`` as sampled at ``t_k`` (before the update).
    """
    mh, bh, kh = _termination("operator", as_transfer_function("operator", operator))
    me, be, ke = _termination(
        "environment", as_transfer_function("environment", environment)
    )
    (mm, bm), (ms, bs) = (
        _termination(k, as_transfer_function(k, getattr(arch, k)))[:2]
        for k in ("zm", "zs")
    )
    T = time_step
    # Continuous plant: side i with M a = u - (b + bt) v - kt x.
    ac, bc = np.zeros((4, 4)), np.zeros((4, 2))
    for i, (m, b, mt, bt, kt) in enumerate(
        ((mm, bm, mh, bh, kh), (ms, bs, me, be, ke))
    ):
        tot = m + mt
        ac[2 * i, 2 * i + 1] = 1.0
        ac[2 * i + 1, 2 * i : 2 * i + 2] = [-kt / tot, -(b + bt) / tot]
        bc[2 * i + 1, i] = 1.0 / tot
    big = expm(np.block([[ac, bc], [np.zeros((2, 6))]]) * T)
    phi, gam = big[:4, :4], big[:4, 4:]
    master = _side_controller(
        arch,
        (("cm", -1, True), ("c6", 1, False), ("c4", -1, True), ("c2", -1, False)),
        T,
        discretisation,
    )
    slave = _side_controller(
        arch,
        (("cs", -1, True), ("c5", -1, False), ("c1", 1, True), ("c3", 1, False)),
        T,
        discretisation,
    )
    nm, ns = master[0].shape[0], slave[0].shape[0]
    iu, ius = 4 + nm, 5 + nm + ns
    n = ius + 1
    # Measurements before the update: Fh = -(mh a + bh v + kh x), Fe = me a + be v + ke x,
    # with a from the held command (the state um, us).
    meas = np.zeros((4, n))
    for row, (i, sign, mt, bt, kt, iu_) in enumerate(
        ((0, -1, mh, bh, kh, iu), (1, 1, me, be, ke, ius))
    ):
        meas[2 * row, 2 * i] = 1.0
        acc = np.zeros(n)
        acc[2 * i : 2 * i + 2] = ac[2 * i + 1, 2 * i : 2 * i + 2]
        acc[iu_] = bc[2 * i + 1, i]
        force = mt * acc
        force[2 * i] += kt
        force[2 * i + 1] += bt
        meas[2 * row + 1] = sign * force
    local_m, local_s = meas[:2], meas[2:]
    p, q = np.zeros((n, n)), np.zeros((n, 4))
    for (ad, bd, cd, dd), local, remote, xs, iy in (
        (master, local_m, slice(2, 4), slice(4, 4 + nm), iu),
        (slave, local_s, slice(0, 2), slice(iu + 1, iu + 1 + ns), ius),
    ):
        # controller input [local (current), remote (delayed)]
        p[xs, xs] = ad
        p[xs] += bd[:, :2] @ local
        q[xs, remote] = bd[:, 2:]
        p[iy, xs] = cd[0]
        p[iy] += dd[0, :2] @ local
        q[iy, remote] = dd[0, 2:]
    # plants: held commands are the updated um, us
    p[:4, :4] = phi
    p[:4] += gam[:, :1] @ p[iu : iu + 1] + gam[:, 1:] @ p[ius : ius + 1]
    q[:4] = gam[:, :1] @ q[iu : iu + 1] + gam[:, 1:] @ q[ius : ius + 1]
    return p, q, meas


_CHUNK = 2048  # frequencies per batched determinant/solve


class _SampledCharacteristic:
    """``g(z) = det(z I - P - z^{-N} E) / (z - 1)^k``, ``E = Q M``, of ``s = ln z / T``.

    The ``k`` integrator modes at ``z = 1`` (``zero_roots``) are divided out.
    """

    def __init__(self, p, e, n_delay, time_step, k):
        self.p, self.e, self.N, self.T, self.k = p, e, n_delay, time_step, k
        self.n = p.shape[0]

    def matrix(self, z):
        z = np.asarray(z, complex)[..., np.newaxis, np.newaxis]
        with np.errstate(over="ignore", invalid="ignore"):
            return z * np.eye(self.n) - self.p - z ** (-self.N) * self.e

    def newton_step(self, s):
        if s.size > _CHUNK:
            return np.concatenate(
                [self.newton_step(s[i : i + _CHUNK]) for i in range(0, s.size, _CHUNK)]
            )
        z = np.exp(s * self.T)
        tm = self.matrix(z)
        out = np.full(s.shape, np.nan + 0j)
        ok = np.all(np.isfinite(tm), axis=(-2, -1))
        if not ok.any():
            return out
        z, tm = z[ok], tm[ok]
        with np.errstate(all="ignore"):
            dt = np.eye(self.n) + self.N * z[..., None, None] ** (-self.N - 1) * self.e
            try:
                tr = np.trace(np.linalg.solve(tm, dt), axis1=-2, axis2=-1)
            except np.linalg.LinAlgError:  # a seed exactly on a root: solve one by one
                tr = np.array(
                    [
                        np.trace(np.linalg.lstsq(a, d, rcond=None)[0])
                        for a, d in zip(tm, dt, strict=True)
                    ]
                )
            out[ok] = -1.0 / ((tr - self.k / (z - 1)) * z * self.T)
        return out

    def count_outside(self, rho):
        """Zeros with ``|z| > ρ`` (``ρ < 1``): ``n - k - winding`` on ``|z| = ρ``.

        The winding is that of the upper half circle, doubled. The half circle
        is refined until the phase, and its rate ``d arg g / dθ = Re(z g'/g)``
        times the step, change by less than π/4 per step (no aliased turns
        near a root).
        """
        theta = np.linspace(0.0, np.pi, 4 * (self.n + 4 * self.N) + 1)
        for _ in range(40):
            ph, rate = np.empty(theta.size), np.empty(theta.size)
            for i in range(0, theta.size, _CHUNK):  # bounded memory for long delays
                z = rho * np.exp(1j * theta[i : i + _CHUNK])
                tm = self.matrix(z)
                sign, _ = np.linalg.slogdet(tm)
                ph[i : i + _CHUNK] = np.angle(sign)
                dt = (
                    np.eye(self.n) + self.N * z[:, None, None] ** (-self.N - 1) * self.e
                )
                rate[i : i + _CHUNK] = np.abs(
                    (z * np.trace(np.linalg.solve(tm, dt), axis1=-2, axis2=-1)).real
                )
            h = np.diff(theta)
            jump = (np.abs(np.angle(np.exp(1j * np.diff(ph)))) > np.pi / 4) | (
                np.maximum(rate[1:], rate[:-1]) * h > np.pi / 4
            )
            if not jump.any():
                break
            theta = np.sort(
                np.concatenate([theta, 0.5 * (theta[:-1] + theta[1:])[jump]])
            )
        winding = 2 * (np.unwrap(ph)[-1] - ph[0]) / (2 * np.pi)
        return self.n - self.k - round(winding)


_DENSE_LIMIT = 2500  # lifted-matrix size up to which a dense eigensolve is the fallback


def _dense_lifted(p, q, meas, n_delay):
    """The lifted one-step map ``[x; y_{k-1}; …; y_{k-N}]`` (N ≥ 1 delay samples) as a matrix."""
    n, m = p.shape[0], meas.shape[0]
    lifted = np.zeros((n + m * n_delay, n + m * n_delay))
    lifted[:n, :n] = p
    lifted[:n, n + m * (n_delay - 1) :] = q
    lifted[n : n + m, :n] = meas
    for i in range(1, n_delay):
        lifted[n + m * i : n + m * (i + 1), n + m * (i - 1) : n + m * i] = np.eye(m)
    return lifted


def _sampled_roots(
    arch, operator, environment, delay, time_step, discretisation, n_roots
):
    T = float(time_step)
    if not np.isfinite(T) or T <= 0:
        raise ValueError(
            f"time_step must be a finite period > 0 s (or None); got {time_step!r}"
        )
    if discretisation not in _DISCRETISATIONS:
        raise ValueError(
            f"discretisation must be one of {_DISCRETISATIONS}; got {discretisation!r}"
        )
    n_delay = round(delay / T)
    if abs(delay - n_delay * T) > 1e-9:
        raise ValueError(
            f"delay must be an integer multiple of time_step = {T:g} s; got {delay!r}"
        )
    a, b, k, m = _split_zero_roots(
        *characteristic_quasi_polynomial(arch, operator, environment)
    )
    k += m
    p, q, meas = _lifted_map(arch, operator, environment, T, discretisation)
    e = q @ meas
    if n_delay == 0:
        z = np.linalg.eigvals(p + e).astype(complex)
        z = np.delete(z, np.argsort(np.abs(z - 1))[:k])  # the integrator modes, z = 1
        s = np.log(z) / T
        order = np.lexsort((-s.imag, -s.real))
        return ClosedLoopRoots(
            s[order],
            int(np.sum(np.abs(z) > 1)),
            float(s.real.min()),
            delay,
            T,
            z[order],
            zero_roots=k,
        )
    g = _SampledCharacteristic(p, e, n_delay, T, k)
    # Count right of Re s = σ < 0 (a circle inside the unit circle, clear of z = 1).
    sigma, count = _abscissa(
        lambda x: g.count_outside(math.exp(x * T)), -_START / (2 * delay), n_roots
    )
    # Seeds: the continuous loop of the same blocks with the delay plus the
    # sampling latency (held output + ZOH ≈ 1.5 T), then a polar grid.
    qp = _QuasiPolynomial(a, b, 2 * delay + 1.5 * T)
    seeds = [qp.branch_seeds(sigma)] + [qp.pade_seeds(m) for m in (8, 16, 24)]

    def accept(s):
        return s.real > sigma

    def wrap(s):  # the principal branch, |Im s| ≤ π/T
        return np.log(np.exp(s * T)) / T

    scale, edge = 1.0 / T, np.pi / T
    found = _unique(
        _refine(g.newton_step, np.concatenate(seeds), accept, wrap=wrap), scale, edge
    )
    if _n_counted(found, edge) != count:
        # A root z solves z ∈ eig(P + w E) with w = z^{-N}: seed from the
        # eigenvalues on a grid of w (|w| up to ρ^{-N} = e^{-σ Td}, all phases).
        mags = np.concatenate(
            [[0.0], np.exp(np.linspace(math.log(1e-8), -sigma * delay, 24))]
        )
        w = (mags[:, None] * np.exp(2j * np.pi * np.arange(64) / 64)[None, :]).ravel()
        z = np.linalg.eigvals(p[None] + w[:, None, None] * e[None])
        with np.errstate(divide="ignore"):
            # keep eigenvalues whose |z^{-N}| is consistent with |w| (a factor e)
            lz = -n_delay * np.log(np.abs(z))
            consistent = np.where(
                (w == 0)[:, None],
                lz <= math.log(1e-8),
                np.abs(lz - np.log(np.maximum(np.abs(w), 1e-8))[:, None]) < 1.0,
            )
        z = z[consistent & (np.abs(z) > math.exp(sigma * T)) & (np.abs(z - 1) > 1e-6)]
        seeds.append(np.log(z) / T)
        found = _unique(
            _refine(g.newton_step, np.concatenate(seeds), accept, wrap=wrap),
            scale,
            edge,
        )
    if _n_counted(found, edge) != count:
        if p.shape[0] + meas.shape[0] * n_delay > _DENSE_LIMIT:
            raise RuntimeError(
                f"found {_n_counted(found, edge)} sampled-data roots right of Re s = {sigma:g} "
                f"but the argument principle counts {count}"
            )
        # Newton missed a root (e.g. a real negative z, Im s = π/T, where the
        # branches meet): the eigenvalues of the whole lifted matrix, exactly.
        z = np.linalg.eigvals(_dense_lifted(p, q, meas, n_delay)).astype(complex)
        z = np.delete(z, np.argsort(np.abs(z - 1))[:k])  # the integrator modes, z = 1
        z = z[np.abs(z) > math.exp(sigma * T)]
        if z.size != count:
            raise RuntimeError(
                f"the lifted map has {z.size} eigenvalues right of Re s = {sigma:g} but the "
                f"argument principle counts {count}"
            )
        roots = np.log(z) / T
        order = np.lexsort((-roots.imag, -roots.real))
        return ClosedLoopRoots(
            roots[order],
            int(np.sum(np.abs(z) > 1)),
            sigma,
            delay,
            T,
            z[order],
            zero_roots=k,
        )
    roots = _with_conjugates(found, edge)
    unstable = int(np.sum(roots.real > 0))
    return ClosedLoopRoots(
        roots, unstable, sigma, delay, T, np.exp(roots * T), zero_roots=k
    )


def closed_loop_roots(
    architecture,
    operator,
    environment,
    delay,
    *,
    time_step=None,
    discretisation="bilinear",
    n_roots=6,
):
    """Rightmost closed-loop roots of architecture + operator + environment at delay ``Td``.

    Parameters
    ----------
    architecture : FourChannel
        The controller and manipulators (eqs. (2.3)–(2.4), (2.22)); for the
        sampled-data loop the realisable (filtered) blocks the time-domain
        diagram uses, e.g. ``handles.architecture``. ``architecture.delay``
        is replaced by ``delay``.
    operator, environment : TransferFunction or float
        Impedances ``Zh`` (``Fh = -Zh Vh``) and ``Ze`` (``Fe = Ze Ve``) in
        N·s/m; ``0`` for a released master or free motion. For the sampled
        loop both must be mass–damper–springs ``m s + b + k/s``.
    delay : float
        One-way delay ``Td`` (s, ≥ 0); for the sampled loop a multiple of
        ``time_step``.
    time_step : float or None
        ``None``: the continuous loop, ``f(s) = a + b e^{-2sTd}`` (module
        docstring). A period ``T`` (s): the sampled-data loop (exact ZOH
        plants, controllers discretised by ``discretisation``, held outputs,
        ``N = Td/T`` delay samples).
    discretisation : str
        ``scipy.signal.cont2discrete`` method of the controllers (as
        :func:`~teleop_drake.systems.controllers.MakeFourChannelController`).
    n_roots : int
        Find at least this many of the rightmost roots (conjugates counted).

    Returns
    -------
    ClosedLoopRoots
        ``roots`` (rad/s, rightmost first) and ``unstable`` (count with
        ``Re s > 0``).

    Raises
    ------
    ValueError
        Bad parameters, a neutral loop with ``|b_n/a_n| ≥ 1``, a root exactly
        on the imaginary axis, or improper blocks in the sampled loop.
    """
    td = _check_delay(delay)
    n_roots = _check_n_roots(n_roots)
    if time_step is not None:
        return _sampled_roots(
            architecture, operator, environment, td, time_step, discretisation, n_roots
        )
    a, b, k, m = _split_zero_roots(
        *characteristic_quasi_polynomial(architecture, operator, environment)
    )
    roots, unstable, sigma = _continuous_roots(
        _QuasiPolynomial(a, b, 2 * td), n_roots, m
    )
    return ClosedLoopRoots(roots, unstable, sigma, td, None, zero_roots=k + m)


@dataclass(frozen=True)
class CriticalDelay:
    """Smallest one-way delay at which a closed-loop root reaches ``jω``.

    Attributes
    ----------
    delay : float
        ``Td`` in s; ``0`` if the delay-free loop is already unstable, ``inf``
        if no delay destabilises it (delay-independent stability).
    frequency : float
        Crossing frequency ω (rad/s) at ``delay``; ``nan`` if none.
    reason : str
        How the value arose.
    """

    delay: float
    frequency: float
    reason: str


def critical_delay(architecture, operator, environment):
    """Smallest ``Td ≥ 0`` with a root of ``a(s) + b(s) e^{-2sTd}`` on the imaginary axis.

    Parameters
    ----------
    architecture : FourChannel
        As in :func:`closed_loop_roots` (continuous loop).
    operator, environment : TransferFunction or float
        ``Zh``, ``Ze`` in N·s/m.

    Returns
    -------
    CriticalDelay

    Notes
    -----
    ``f(jω) = 0`` needs ``|a(jω)|² - |b(jω)|² = 0``, a real polynomial in ω
    whose positive roots are the candidate crossing frequencies; each gives
    ``Td = (arg(-b/a) + 2πk)/(2ω)`` with the least ``k`` making it ≥ 0
    (``e^{-2jωTd} = -a/b``).
    """
    a, b, _, _m = _split_zero_roots(
        *characteristic_quasi_polynomial(architecture, operator, environment)
    )
    r0 = closed_loop_roots(architecture, operator, environment, 0.0)
    if r0.unstable:
        return CriticalDelay(
            0.0, float("nan"), f"the delay-free loop has {r0.unstable} unstable roots"
        )

    def on_axis(c):
        k = np.arange(c.size - 1, -1, -1)
        return c * (1j) ** k  # coefficients of c(jω) in ω

    aj, bj = on_axis(a), on_axis(b)
    diff = np.polysub(np.polymul(aj, np.conj(aj)), np.polymul(bj, np.conj(bj))).real
    diff = np.trim_zeros(diff, "f")
    if diff.size < 2:
        return CriticalDelay(
            float("inf"), float("nan"), "|a(jω)| ≠ |b(jω)| for every ω > 0"
        )
    cand = np.roots(diff)
    cand = cand[(np.abs(cand.imag) <= 1e-9 * np.abs(cand)) & (cand.real > 0)].real
    best = (float("inf"), float("nan"))
    for w in np.unique(cand):
        ratio = -np.polyval(a, 1j * w) / np.polyval(b, 1j * w)
        theta = -np.angle(ratio)  # 2 ω Td ≡ -arg(-a/b) (mod 2π)
        td = (theta % (2 * np.pi)) / (2 * w)
        if td < best[0]:
            best = (float(td), float(w))
    if not np.isfinite(best[0]):
        return CriticalDelay(
            float("inf"), float("nan"), "|a(jω)| ≠ |b(jω)| for every ω > 0"
        )
    return CriticalDelay(
        best[0], best[1], "first crossing of the imaginary axis as Td grows"
    )


def dominant_mode(t, signals, *, order=8):
    """Growth rate and frequency of the dominant mode of sampled linear responses.

    A least-squares linear predictor of ``order`` (matrix-pencil/Prony form)
    on every row of ``signals``; the characteristic root of largest modulus
    gives ``s = ln z / Δt``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Uniform sample times (s).
    signals : array_like, shape (n_signals, n) or (n,)
        Responses of the same linear system (e.g. logged positions).
    order : int
        Predictor order (≥ 2); more than the number of modes still visible.

    Returns
    -------
    complex
        ``σ + jω`` (1/s, rad/s) with ``ω ≥ 0``.
    """
    t = np.asarray(t, float)
    y = np.atleast_2d(np.asarray(signals, float))
    if t.ndim != 1 or t.size < 4 * order or y.shape[1] != t.size:
        raise ValueError(
            f"t must be 1-D with ≥ 4·order samples matching signals; got {t.shape}, {y.shape}"
        )
    dt = float(np.mean(np.diff(t)))
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=0):
        raise ValueError("t must be uniformly sampled")
    y = y / np.max(np.abs(y), axis=1, keepdims=True)
    rows = [
        np.column_stack([yi[k : yi.size - order + k] for k in range(order)]) for yi in y
    ]
    lhs = np.vstack(rows)
    rhs = np.concatenate([yi[order:] for yi in y])
    coef, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    z = np.roots(np.concatenate([[1.0], -coef[::-1]]))
    zd = z[np.argmax(np.abs(z))]
    s = np.log(complex(zd)) / dt
    return complex(s.real, abs(s.imag))
