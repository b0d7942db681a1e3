"""Closed-loop characteristic roots of a teleoperator with an exact delay (thesis ch. 2, 5).

The loop is a four-channel architecture
(:class:`~teleop_drake.twoport.fourchannel.FourChannel`, fig. 2.3) between an
operator impedance ``Zh`` and an environment impedance ``Ze``; its
characteristic function is the quasi-polynomial ``f(s) = a(s) + b(s)
e^{-2 s Td}`` of :mod:`~teleop_drake.twoport.quasi_polynomial`.

* :func:`closed_loop_roots` finds the rightmost roots: the number of roots
  right of a vertical line comes from the argument principle, the roots from
  Newton's method on the exact ``f`` seeded by Padé approximants (and a
  grid), and the two must agree. With a sample period ``T`` it gives the
  roots of the sampled-data loop instead
  (:mod:`~teleop_drake.twoport.sampled_loop`).
* :func:`critical_delay`: the smallest ``Td`` with a root on ``jω``. A root
  ``jω`` needs ``|a(jω)| = |b(jω)|``, a real polynomial equation in ω, and
  then ``e^{-2jωTd} = -a/b`` fixes ``Td``.
* :func:`dominant_mode`: the growth rate and frequency of the dominant mode
  of simulated responses, to compare a time-domain run with the roots.

Plain numpy/scipy (no pydrake).
"""

from dataclasses import dataclass

import numpy as np

from ._root_search import (
    START_FACTOR,
    counting_abscissa,
    n_counted,
    newton_roots,
    unique_roots,
    with_conjugates,
)
from .quasi_polynomial import (
    QuasiPolynomial,
    characteristic_quasi_polynomial,
    split_zero_roots,
)
from .sampled_loop import sampled_roots

__all__ = [
    "ClosedLoopRoots",
    "CriticalDelay",
    "closed_loop_roots",
    "critical_delay",
    "dominant_mode",
]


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
        :func:`~teleop_drake.twoport.quasi_polynomial.split_zero_roots`), not
        listed in ``roots`` and not counted as unstable.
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
    """``(roots, unstable, σ)``; the ``m`` roots at ``s = 0`` (``split_zero_roots``) divided out."""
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
    sigma, count = counting_abscissa(
        lambda x: qp.shifted(x).count_rhp(), -START_FACTOR / qp.tau, n_roots + m
    )
    count -= m

    def step(s):
        return qp.newton_step(s, m)

    seeds = [qp.branch_seeds(sigma)]
    for order in (4, 8, 16, 24):
        seeds.append(qp.pade_seeds(order))
        found = unique_roots(
            newton_roots(step, np.concatenate(seeds), lambda s: s.real > sigma), scale
        )
        if n_counted(found) == count:
            roots = with_conjugates(found)
            return roots, int(np.sum(roots.real > 0)), sigma
    raise RuntimeError(
        f"found {n_counted(found)} roots right of Re s = {sigma:g} but the argument "
        f"principle counts {count}"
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
        roots, unstable, sigma, z, k = sampled_roots(
            architecture, operator, environment, td, time_step, discretisation, n_roots
        )
        return ClosedLoopRoots(
            roots, unstable, sigma, td, float(time_step), z, zero_roots=k
        )
    a, b, k, m = split_zero_roots(
        *characteristic_quasi_polynomial(architecture, operator, environment)
    )
    roots, unstable, sigma = _continuous_roots(
        QuasiPolynomial(a, b, 2 * td), n_roots, m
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
    a, b, _, _m = split_zero_roots(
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
