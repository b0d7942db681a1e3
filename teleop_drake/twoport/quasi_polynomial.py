"""The characteristic quasi-polynomial of a delayed four-channel loop (thesis ch. 2, 5).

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

:class:`QuasiPolynomial` evaluates ``a + b e^{-τ s}`` and its Newton step,
counts its roots right of the imaginary axis by the argument principle (the
axis plus a quarter arc on which ``|b e^{-τs}| < |a|``) and seeds Newton's
method from Padé approximants and from the branches of ``e^{-τ s} = -a/b``.
:func:`~teleop_drake.twoport.closed_loop.closed_loop_roots` and
:func:`~teleop_drake.twoport.closed_loop.critical_delay` are built on it.

Plain numpy (no pydrake).
"""

import math

import numpy as np

from .fourchannel import FourChannel, TransferFunction, as_transfer_function

__all__ = ["characteristic_quasi_polynomial"]

_VELOCITY_CHANNELS = ("cm", "cs", "c1", "c4")


def position_form(tf):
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
        blocks[k] = position_form(blocks[k])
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


def split_zero_roots(a, b):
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


class QuasiPolynomial:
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

        return QuasiPolynomial(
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
