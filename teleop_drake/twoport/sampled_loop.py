"""Characteristic roots of the sampled-data teleoperator with delay lines (thesis ch. 2, 5).

The loop of :mod:`teleop_drake.diagrams.teleoperation` with a sample period
``T``: exact ZOH plants (the hand and a linear environment inside the
continuous dynamics), controllers discretised with
``scipy.signal.cont2discrete`` and a held (state) output, delay lines of
``N = Td/T`` samples. Its lifted map ``w_{k+1} = P w_k + Q d_k``
(:func:`lifted_map`; ``d_k``: the measurements sent ``N`` samples ago) has the
eigenvalues ``z`` solving ``det(z I - P - z^{-N} Q M) = 0``;
:func:`sampled_roots` counts them by the winding of the determinant on
circles ``|z| = ρ``, finds them by Newton's method from seeds (the continuous
loop's roots, then the eigenvalues of ``P``, then those of ``P + w Q M`` on a
grid of ``w``; the eigenvalues of the dense lifted matrix are the last resort)
and reports them as ``s = ln z / T``. The public
entry point is :func:`~teleop_drake.twoport.closed_loop.closed_loop_roots`
with ``time_step``.

Plain numpy/scipy (no pydrake).
"""

import math

import numpy as np
from scipy.linalg import expm
from scipy.signal import cont2discrete, tf2ss

from ._root_search import (
    START_FACTOR,
    counting_abscissa,
    n_counted,
    newton_roots,
    unique_roots,
    with_conjugates,
)
from .fourchannel import as_transfer_function
from .quasi_polynomial import (
    QuasiPolynomial,
    characteristic_quasi_polynomial,
    position_form,
    split_zero_roots,
)

__all__ = [
    "DISCRETISATIONS",
    "check_discretisation",
    "check_time_step",
    "sampled_roots",
]

DISCRETISATIONS = ("bilinear", "backward_diff", "zoh", "foh", "euler")
"""``scipy.signal.cont2discrete`` methods of the sampled controllers."""


def check_time_step(time_step):
    """Return the sample period ``T = float(time_step)`` (s), or raise ``ValueError``.

    Parameters
    ----------
    time_step : float
        ``T`` (s), finite and > 0 (callers take ``None`` for continuous control
        before they call this).
    """
    T = float(time_step)
    if not np.isfinite(T) or T <= 0:
        raise ValueError(
            f"time_step must be a finite period > 0 s (or None); got {time_step!r}"
        )
    return T


def check_discretisation(discretisation):
    """Return ``discretisation`` if it is one of :data:`DISCRETISATIONS`, else ``ValueError``."""
    if discretisation not in DISCRETISATIONS:
        raise ValueError(
            f"discretisation must be one of {DISCRETISATIONS}; got {discretisation!r}"
        )
    return discretisation


def _termination(name, tf):
    """``(m, b, k)`` of an impedance ``m s + b + k/s`` (kg, N·s/m, N/m)."""
    p = position_form(tf)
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
        g = position_form(g) if on_position else g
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


def lifted_map(arch, operator, environment, time_step, discretisation):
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

    def _phase_and_rate(self, z):
        """``arg g`` (up to the ``(z - 1)^k`` factor) and ``|Re(z g'/g)|`` on points ``z``."""
        ph, rate = np.empty(z.size), np.empty(z.size)
        for i in range(0, z.size, _CHUNK):  # bounded memory for long delays
            zc = z[i : i + _CHUNK]
            tm = self.matrix(zc)
            sign, _ = np.linalg.slogdet(tm)
            ph[i : i + _CHUNK] = np.angle(sign)
            dt = np.eye(self.n) + self.N * zc[:, None, None] ** (-self.N - 1) * self.e
            rate[i : i + _CHUNK] = np.abs(
                (zc * np.trace(np.linalg.solve(tm, dt), axis1=-2, axis2=-1)).real
            )
        return ph, rate

    def count_outside(self, rho):
        """Zeros with ``|z| > ρ`` (``ρ < 1``): ``n - k - winding`` on ``|z| = ρ``.

        The winding is that of the upper half circle, doubled. The half circle
        is refined until the phase, and its rate ``d arg g / dθ = Re(z g'/g)``
        times the step, change by less than π/4 per step (no aliased turns
        near a root); each refinement evaluates the new midpoints only.
        """
        theta = np.linspace(0.0, np.pi, 4 * (self.n + 4 * self.N) + 1)
        ph, rate = self._phase_and_rate(rho * np.exp(1j * theta))
        for _ in range(39):
            h = np.diff(theta)
            jump = (np.abs(np.angle(np.exp(1j * np.diff(ph)))) > np.pi / 4) | (
                np.maximum(rate[1:], rate[:-1]) * h > np.pi / 4
            )
            if not jump.any():
                break
            mid = 0.5 * (theta[:-1] + theta[1:])[jump]
            ph_mid, rate_mid = self._phase_and_rate(rho * np.exp(1j * mid))
            order = np.argsort(np.concatenate([theta, mid]), kind="stable")
            theta = np.concatenate([theta, mid])[order]
            ph = np.concatenate([ph, ph_mid])[order]
            rate = np.concatenate([rate, rate_mid])[order]
        winding = 2 * (np.unwrap(ph)[-1] - ph[0]) / (2 * np.pi)
        return self.n - self.k - round(winding)


_DENSE_LIMIT = 2500  # lifted-matrix size up to which a dense eigensolve is the fallback


def dense_lifted(p, q, meas, n_delay):
    """The lifted one-step map ``[x; y_{k-1}; …; y_{k-N}]`` (N ≥ 1 delay samples) as a matrix."""
    n, m = p.shape[0], meas.shape[0]
    lifted = np.zeros((n + m * n_delay, n + m * n_delay))
    lifted[:n, :n] = p
    lifted[:n, n + m * (n_delay - 1) :] = q
    lifted[n : n + m, :n] = meas
    for i in range(1, n_delay):
        lifted[n + m * i : n + m * (i + 1), n + m * (i - 1) : n + m * i] = np.eye(m)
    return lifted


def sampled_roots(
    arch, operator, environment, delay, time_step, discretisation, n_roots
):
    """Rightmost roots ``s = ln z / T`` of the sampled-data loop (module docstring).

    Parameters
    ----------
    arch : FourChannel
        The realisable (filtered) blocks; ``arch.delay`` is not used.
    operator, environment : TransferFunction or float
        ``Zh``, ``Ze`` (N·s/m), mass–damper–springs ``m s + b + k/s``.
    delay : float
        One-way delay ``Td`` (s, ≥ 0), a multiple of ``time_step``.
    time_step : float
        Sample period ``T`` (s, > 0).
    discretisation : str
        ``scipy.signal.cont2discrete`` method of the controllers.
    n_roots : int
        At least this many of the rightmost roots (conjugates counted).

    Returns
    -------
    (roots, unstable, abscissa, z, zero_roots)
        The fields of :class:`~teleop_drake.twoport.closed_loop.ClosedLoopRoots`
        for this loop: roots (rad/s, rightmost first), the count with
        ``|z| > 1``, the line ``Re s = abscissa`` (1/s) right of which the
        roots are complete, the eigenvalues ``z`` and the integrator modes
        at ``z = 1`` left out.
    """
    T = check_time_step(time_step)
    check_discretisation(discretisation)
    n_delay = round(delay / T)
    if abs(delay - n_delay * T) > 1e-9:
        raise ValueError(
            f"delay must be an integer multiple of time_step = {T:g} s; got {delay!r}"
        )
    a, b, k, m = split_zero_roots(
        *characteristic_quasi_polynomial(arch, operator, environment)
    )
    k += m
    p, q, meas = lifted_map(arch, operator, environment, T, discretisation)
    e = q @ meas
    if n_delay == 0:
        z = np.linalg.eigvals(p + e).astype(complex)
        z = np.delete(z, np.argsort(np.abs(z - 1))[:k])  # the integrator modes, z = 1
        s = np.log(z) / T
        order = np.lexsort((-s.imag, -s.real))
        return s[order], int(np.sum(np.abs(z) > 1)), float(s.real.min()), z[order], k
    g = _SampledCharacteristic(p, e, n_delay, T, k)
    # Count right of Re s = σ < 0 (a circle inside the unit circle, clear of z = 1).
    sigma, count = counting_abscissa(
        lambda x: g.count_outside(math.exp(x * T)), -START_FACTOR / (2 * delay), n_roots
    )
    # Seeds: the continuous loop of the same blocks with the delay plus the
    # sampling latency (held output + ZOH ≈ 1.5 T), inside the strip
    # |Im s| ≤ π/T of the sampled roots (above it a continuous root has no
    # sampled counterpart); then eigenvalue seeds.
    qp = QuasiPolynomial(a, b, 2 * delay + 1.5 * T)
    seeds = np.concatenate(
        [qp.branch_seeds(sigma)] + [qp.pade_seeds(m) for m in (8, 16, 24)]
    )
    seeds = seeds[np.abs(seeds.imag) <= np.pi / T * (1 + 1e-9)]

    def accept(s):
        return s.real > sigma

    def wrap(s):  # the principal branch, |Im s| ≤ π/T
        return np.log(np.exp(s * T)) / T

    scale, edge = 1.0 / T, np.pi / T

    def search(seeds, found=()):
        """``found`` and the roots Newton reaches from ``seeds``, deduplicated."""
        new = newton_roots(g.newton_step, seeds, accept, wrap=wrap)
        return unique_roots(
            np.concatenate([np.asarray(found, complex), new]), scale, edge
        )

    def z_seeds(z):
        """Seeds ``s = ln z / T`` of eigenvalues ``z`` right of the counting circle.

        Folded to the upper half-plane (the roots come in conjugate pairs):
        a real negative ``z`` has ``Im s = ±π/T`` by the sign of its
        round-off imaginary part, and Newton drops lower-half seeds.
        """
        z = z[(np.abs(z) > math.exp(sigma * T)) & (np.abs(z - 1) > 1e-6)]
        s = np.log(z) / T
        return s.real + 1j * np.abs(s.imag)

    found = search(seeds)
    if n_counted(found, edge) != count:
        # A root far outside the unit circle has |z^{-N}| ≈ 0: it is an eigenvalue
        # of P (w = 0 below), e.g. the real negative z of a mode at the sampling
        # limit, which the continuous loop has no counterpart of.
        found = search(z_seeds(np.linalg.eigvals(p).astype(complex)), found)
    if n_counted(found, edge) != count:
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
        found = search(z_seeds(z[consistent]), found)
    if n_counted(found, edge) != count:
        if p.shape[0] + meas.shape[0] * n_delay > _DENSE_LIMIT:
            raise RuntimeError(
                f"found {n_counted(found, edge)} sampled-data roots right of Re s = {sigma:g} "
                f"but the argument principle counts {count}"
            )
        # Newton missed a root: the eigenvalues of the whole lifted matrix.
        z = np.linalg.eigvals(dense_lifted(p, q, meas, n_delay)).astype(complex)
        z = np.delete(z, np.argsort(np.abs(z - 1))[:k])  # the integrator modes, z = 1
        z = z[np.abs(z) > math.exp(sigma * T)]
        if z.size != count:
            raise RuntimeError(
                f"the lifted map has {z.size} eigenvalues right of Re s = {sigma:g} but the "
                f"argument principle counts {count}"
            )
        roots = np.log(z) / T
        order = np.lexsort((-roots.imag, -roots.real))
        return roots[order], int(np.sum(np.abs(z) > 1)), sigma, z[order], k
    roots = with_conjugates(found, edge)
    unstable = int(np.sum(roots.real > 0))
    return roots, unstable, sigma, np.exp(roots * T), k
