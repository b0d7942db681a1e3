"""Stability-circle geometry shared by the absolute-stability and BIAS tools (private).

The coefficients of the environment/operator stability circles
(eqs. (3.5)–(3.7)) and the region form of γe (§3.6) over the Γ-image of an
impedance box, vectorised over frequencies and candidate gains. Used by
:mod:`~teleop_drake.twoport.stability`, :mod:`~teleop_drake.twoport.bias`
and :mod:`~teleop_drake.twoport.observer`.
"""

import numpy as np


def s_parts(s):
    """``(S11, S12, S21, S22, Δ = S11 S22 - S12 S21)`` of ``s``, shape (n_freq, 2, 2)."""
    s11, s12, s21, s22 = s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1]
    return s11, s12, s21, s22, s11 * s22 - s12 * s21


def circle_coefficients(tp, side):
    """``(C, D, |S12 S21|, 1 - |S_ii|^2)`` of eqs. (3.5)–(3.7) for one side."""
    s11, s12, s21, s22, delta = s_parts(tp.s)
    if side == "environment":
        c = s22 - delta * np.conj(s11)
        d = np.abs(s22) ** 2 - np.abs(delta) ** 2
        k = 1 - np.abs(s11) ** 2
    else:
        c = s11 - delta * np.conj(s22)
        d = np.abs(s11) ** 2 - np.abs(delta) ** 2
        k = 1 - np.abs(s22) ** 2
    return c, d, np.abs(s12 * s21), k


class Circles:
    """Stability circles of every (frequency, gain), shape ``(n_freq, n_gain)``.

    ``cr, ci`` are the centre's parts, ``rad2`` the squared radius, ``sign``
    is ``sign(D)`` (``+1``: stable region outside the circle), ``zr, zi``
    the normalised impedance ``(1 + c)/(1 - c)`` of the centre (NaN where not
    finite), for the test "centre inside the box".
    """

    def __init__(self, centre, radius, d):
        self.cr, self.ci = centre.real, centre.imag
        self.rad2 = radius**2
        self.sign = np.where(d > 0, 1.0, -1.0)
        self.signed_ci = self.sign * self.ci
        # parts of region_gamma's arc tests that do not depend on the box
        self.signed_ci_sq = self.signed_ci**2
        self.signed_rad2 = self.sign * self.rad2
        # a constant-reactance arc can hold the candidate only where
        # σ Re(c - 1) < 0 (region_gamma)
        self.select_arc_entries(np.flatnonzero(self.sign * (self.cr - 1) < 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (1 + centre) / (1 - centre)
        finite = np.isfinite(z)
        self.zr = np.where(finite, z.real, np.nan)
        self.zi = np.where(finite, z.imag, np.nan)

    def select_arc_entries(self, index):
        """Evaluate :func:`region_gamma`'s constant-reactance arcs at ``index`` only.

        ``index`` holds flat indices into ``(n_freq, n_gain)``; the default,
        set by the constructor, is every entry with ``σ Re(c - 1) < 0``, the
        only ones where an arc can hold the candidate.
        """
        self.arc_index = np.asarray(index, dtype=np.intp)
        self.arc_row = self.arc_index // (self.cr.shape[1] if self.cr.ndim == 2 else 1)
        cr_m1 = self.cr - 1
        signed_cr_m1 = self.sign * cr_m1
        self.arc_parts = tuple(
            v.reshape(-1)[self.arc_index]
            for v in (
                cr_m1,
                self.ci,
                self.sign,
                signed_cr_m1,
                signed_cr_m1**2,
                cr_m1**2 + self.ci**2,
                2 * self.ci,
                self.sign > 0,
            )
        )


def _corner(r, x):
    """Γ of the normalised corner ``r + jx`` (1 if a coordinate is infinite)."""
    finite = np.isfinite(r) & np.isfinite(x)
    z = np.where(finite, r, 0.0) + 1j * np.where(finite, x, 0.0)
    return np.where(finite, (z - 1) / (z + 1), 1.0 + 0j)


def _per_row(v, shape):
    """``v`` (one value per frequency, broadcastable to ``shape``) as shape (n_freq,)."""
    return np.broadcast_to(v, shape[:1] + (1,) * (len(shape) - 1)).reshape(-1)


def region_gamma(circ, r_lo, r_hi, x_lo, x_hi):
    """Region γe (§3.6) of the Γ-image of a normalised rectangle, per (ω, gain).

    ``r_lo ≤ r_hi`` are scalars (``r_lo`` finite), ``x_lo ≤ x_hi`` arrays of
    shape ``(n_freq, 1)``. With ``σ = sign(D)``, §3.6's
    ``min|Γ - c|² - r²`` (``D > 0``) and ``r² - max|Γ - c|²`` (``D < 0``) are
    both ``min_Γ σ|Γ - c|² - σ r²`` over the region, so one running minimum
    over candidate points serves both; a candidate that is merely *in* the
    region never undercuts the extreme, so only the extreme must be among
    them. As in
    :func:`~teleop_drake.twoport.bias.region_robust_stability_parameter`,
    the candidates are the corners (Γ = 1, the closure point ``Ze = ∞``, for
    an infinite corner), the centre if it lies in the box (``D > 0``), and on
    each boundary arc the circle point in the direction ``e = σ(c - o)/|c - o|``
    from the arc's centre ``o`` (the nearest point for ``σ = 1``, the farthest
    for ``σ = -1``), if it lies on the arc. The arcs are fixed per frequency
    while the centres vary along the gain axis:

    * constant resistance ``r`` (eq. (3.13)): ``o = r/(r+1)``, ``ρ = 1/(r+1)``;
      the point has reactance ``(r+1) Im e / (1 - Re e)``;
    * constant reactance ``x ≠ 0`` (eq. (3.14)): ``o = 1 + j/x``,
      ``ρ = 1/|x|``; the point has resistance
      ``-1 - |x| Re e / (1 + sign(x) Im e)``; ``x = 0`` is the real-axis
      segment ``[Γ(r_lo), Γ(r_hi)]``, whose nearest point is a clip.

    The range tests are written without division, with the denominators in
    the forms free of cancellation.
    """
    cr, ci, sign = circ.cr, circ.ci, circ.sign
    best = np.full(cr.shape, np.inf)  # min over candidates of σ|Γ - c|²

    def offer(d2, ok=None):
        # np.where, not minimum(..., where=ok): the same minimum, several times
        # faster on these array sizes (min(b, inf) = b, NaN included)
        value = sign * d2
        if ok is not None:
            value = np.where(ok, value, np.inf)
        np.minimum(best, value, out=best)

    for r in (r_lo, r_hi):
        for x in (x_lo, x_hi):
            g = _corner(r, x)
            offer((cr - g.real) ** 2 + (ci - g.imag) ** 2)

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ui = circ.signed_ci
        for r in sorted({r_lo, r_hi}):
            if not np.isfinite(r):
                continue
            o, rho, a = r / (r + 1), 1 / (r + 1), r + 1
            ur = sign * (cr - o)
            mag = np.hypot(ur, ui)
            # t = |u|(1 - Re e) = mag - ur; (mag - ur)(mag + ur) = ui²
            t = np.where(ur > 0, circ.signed_ci_sq / (mag + ur), mag - ur)
            aui = a * ui
            ok = (t > 0) & (x_lo * t <= aui) & (aui <= x_hi * t)
            offer((mag - sign * rho) ** 2, ok)

        # q > 0 and (r_lo + 1) q + |x| ur ≤ 0 need ur < 0: the arc terms are
        # evaluated on those entries only (circ.arc_index), elementwise as on
        # the full grid
        index, row = circ.arc_index, circ.arc_row
        cr_m1, ci_a, sign_a, ur, ur_sq, power0, ci2, outside = circ.arc_parts
        flat = best.reshape(-1)
        for x in (x_lo, x_hi):
            arc = np.isfinite(x) & (x != 0)
            if index.size and np.any(arc):
                arc = _per_row(arc, cr.shape)[row]
                xs = np.where(arc, _per_row(x, cr.shape)[row], 1.0)
                ax, rho = np.abs(xs), 1 / np.abs(xs)
                ui0 = ci_a - 1 / xs
                mag = np.hypot(cr_m1, ui0)
                sui = np.sign(xs) * sign_a * ui0
                # q = |u|(1 + sign(x) Im e); (mag + sui)(mag - sui) = ur²
                q = np.where(sui >= 0, mag + sui, ur_sq / (mag - sui))
                axur = ax * ur
                ok = (
                    arc
                    & (q > 0)
                    & ((r_lo + 1) * q + axur <= 0)
                    & ((r_hi + 1) * q + axur >= 0)
                )
                # nearest: |u| - ρ = (|u|² - ρ²)/(|u| + ρ), with
                # |u|² - ρ² = |c - 1|² - 2 Im c / x (no cancellation for large ρ)
                power = power0 - ci2 / xs
                d = np.where(outside, power / (mag + rho), mag + rho)
                value = np.where(ok, sign_a * d**2, np.inf)
                flat[index] = np.minimum(flat[index], value)
            zero = x == 0
            if np.any(zero):
                g_lo = (r_lo - 1) / (r_lo + 1)
                g_hi = 1.0 if not np.isfinite(r_hi) else (r_hi - 1) / (r_hi + 1)
                offer((cr - np.clip(cr, g_lo, g_hi)) ** 2 + ci**2, zero)

    inside = (
        (circ.zr >= r_lo) & (circ.zr <= r_hi) & (circ.zi >= x_lo) & (circ.zi <= x_hi)
    )
    offer(0.0, inside)
    return best - circ.signed_rad2
