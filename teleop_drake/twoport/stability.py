"""Absolute-stability criteria and scattering-domain stability circles (thesis ch. 2–3).

All functions take a :class:`~teleop_drake.twoport.network.TwoPort` and return
arrays with frequency first.
"""

from dataclasses import dataclass

import numpy as np

from ._circles import circle_coefficients, s_parts
from .bias import ImpedanceBox, region_robust_stability_parameter
from .network import check_operator_damping, check_two_port

__all__ = [
    "AbsoluteStability",
    "StabilityCircle",
    "absolute_stability_damping",
    "absolutely_stable",
    "input_impedance",
    "input_reflection",
    "llewellyn_eta",
    "robust_stability_parameter",
    "stability_circle",
    "stability_mu",
]

_SIDES = ("environment", "operator")


def _check_side(side):
    if side not in _SIDES:
        raise ValueError(f"side must be one of {_SIDES}; got {side!r}")


def _frequency_first(values, tp, name):
    """Reshape per-frequency data ``(n_freq, ...)``, checking the leading axis."""
    v = np.asarray(values, dtype=complex)
    if v.ndim == 0:
        return np.broadcast_to(v, (tp.n_freq,)).copy()
    if v.shape[0] != tp.n_freq:
        raise ValueError(
            f"{name} must have the frequency axis first: shape (n_freq={tp.n_freq}, ...); "
            f"got {v.shape}"
        )
    return v


def _expand(per_freq, target):
    return per_freq.reshape(per_freq.shape + (1,) * (target.ndim - 1))


def llewellyn_eta(tp):
    """Llewellyn's stability parameter η(ω), Theorem 2.

    ``η = (2 Re z11 Re z22 - Re(z12 z21)) / |z12 z21|``. The same invariant
    written with hybrid parameters, ``(2 Re h11 Re h22 - Re(h12 h21)) / |h12 h21|``,
    is used so that η exists where ``Z`` does not (e.g. TOC, ``h22 = 0``).

    Returns
    -------
    ndarray, shape (n_freq,)
        Absolute stability needs ``η ≥ 1`` (and ``z11``, ``z22`` positive real).
    """
    check_two_port(tp)
    h = tp.h
    p = h[:, 0, 1] * h[:, 1, 0]
    mag = np.abs(p)
    if np.any(mag == 0):
        raise ValueError("η is undefined where h12 h21 = 0 (a unilateral network)")
    return (2 * h[:, 0, 0].real * h[:, 1, 1].real - p.real) / mag


@dataclass(frozen=True)
class AbsoluteStability:
    """Verdict of Llewellyn's criterion (Theorem 2), overall and per frequency.

    Truthy when ``stable``.

    Attributes
    ----------
    stable : bool
        All three conditions hold at every frequency of the grid.
    reason : str
        ``""`` when stable; otherwise the first failing condition and where.
    per_frequency : ndarray of bool, shape (n_freq,)
        All conditions hold at ω.
    re_h11, re_h22 : ndarray, shape (n_freq,)
        ``Re h11`` (N·s/m) and ``Re h22`` (m/(N·s)); conditions 1–2: ``≥ 0``.
    margin : ndarray, shape (n_freq,)
        ``2 Re h11 Re h22 - Re(h12 h21) - |h12 h21|``; condition 3 (η ≥ 1,
        written without the division): ``≥ 0``.
    """

    stable: bool
    reason: str
    per_frequency: np.ndarray
    re_h11: np.ndarray
    re_h22: np.ndarray
    margin: np.ndarray

    def __bool__(self):
        return self.stable


def absolutely_stable(tp, rtol=1e-12):
    """Llewellyn's absolute-stability conditions, complete (Theorem 2).

    With the hybrid parameters (they exist for every architecture, also where
    ``Z`` does not), the network is absolutely stable iff, at every ω,

    1. ``Re h11 ≥ 0``, 2. ``Re h22 ≥ 0``, 3. ``2 Re h11 Re h22 - Re(h12 h21) ≥ |h12 h21|``

    (condition 3 is ``η ≥ 1`` multiplied by ``|h12 h21|``, so it also holds
    for unilateral networks, ``h12 h21 = 0``). Llewellyn's conditions are the
    same for any immittance description (z, y, h or g), and need the network
    itself to be stable with its ports open/short-circuited as ``H`` assumes
    — a property of the model, not visible in frequency data.

    Parameters
    ----------
    tp : TwoPort
    rtol : float
        Round-off allowance relative to the size of each condition's terms
        (``|h11|``, ``|h22|``, ``2|h11||h22| + 2|h12 h21|``), so that a network
        exactly on a boundary by construction (e.g. ``h22 = 0`` for TOC) is
        judged on its exact value; ``≥ 0``.

    Returns
    -------
    AbsoluteStability
    """
    check_two_port(tp)
    rtol = float(rtol)
    if not np.isfinite(rtol) or rtol < 0:
        raise ValueError(f"rtol must be finite and ≥ 0; got {rtol!r}")
    h = tp.h
    h11, h22, p = h[:, 0, 0], h[:, 1, 1], h[:, 0, 1] * h[:, 1, 0]
    margin = 2 * h11.real * h22.real - p.real - np.abs(p)
    c1 = h11.real >= -rtol * np.abs(h11)
    c2 = h22.real >= -rtol * np.abs(h22)
    c3 = margin >= -rtol * (2 * np.abs(h11) * np.abs(h22) + 2 * np.abs(p))
    per = c1 & c2 & c3
    reason = ""
    for ok, text in (
        (
            c1,
            ("Re h11 < 0 (the operator port is active with the environment port open)"),
        ),
        (
            c2,
            (
                "Re h22 < 0 (the environment port is active with the operator port "
                "shorted)"
            ),
        ),
        (c3, "η < 1 (Llewellyn's parameter, Theorem 2)"),
    ):
        if not ok.all():
            bad = np.flatnonzero(~ok)
            reason = (
                f"{text} at {bad.size} of {tp.n_freq} frequencies, first at "
                f"ω = {tp.omega[bad[0]]:.6g} rad/s"
            )
            break
    return AbsoluteStability(bool(per.all()), reason, per, h11.real, h22.real, margin)


def _check_no_nan(name, values):
    if np.any(np.isnan(values)):
        bad = np.argwhere(np.isnan(values))[0]
        raise ValueError(
            f"{name} contains NaN (first at index {tuple(int(i) for i in bad)}); impedances "
            "must be finite complex numbers in N·s/m or inf (an open circuit)"
        )


@dataclass(frozen=True)
class StabilityCircle:
    """Stability circle per frequency, eqs. (3.3)–(3.7).

    Attributes
    ----------
    centre : ndarray of complex, shape (n_freq,)
    radius : ndarray, shape (n_freq,)
    sign : ndarray, shape (n_freq,)
        ``sign(D)``: ``-1`` → the stable region ``|Γin| < 1`` is *inside* the
        circle, ``+1`` → *outside* (eq. (3.1)).
    d : ndarray, shape (n_freq,)
        ``D_e`` (or ``D_h``) itself.
    """

    centre: np.ndarray
    radius: np.ndarray
    sign: np.ndarray
    d: np.ndarray


def _operator_affected_coefficients(tp, operator_damping):
    """``(Che, Dhe, |S12 S21|, -g)`` of eqs. (4.5)–(4.6), (A.8), shape ``P.shape + (n_freq,)``.

    ``P`` is normalised by the wave impedance (the thesis takes ``b = 1``).
    ``-g = (1 - |S11|²) + P|1 - S11|²`` is the constant term of (A.8).
    """
    p = check_operator_damping(operator_damping) / tp.wave_impedance
    if p.ndim:
        p = p[:, np.newaxis]
    s11, s12, s21, s22, delta = s_parts(tp.s)
    che = (
        s22 * (1 + p)
        - delta * np.conj(s11) * (1 - p)
        - p * (delta + np.conj(s11) * s22)
    )
    dhe = (
        np.abs(s22) ** 2 * (1 + p)
        - np.abs(delta) ** 2 * (1 - p)
        - 2 * p * (delta * np.conj(s22)).real
    )
    minus_g = (1 - np.abs(s11) ** 2) + p * np.abs(1 - s11) ** 2
    k12 = np.broadcast_to(np.abs(s12 * s21), che.shape)
    return che, dhe, k12, minus_g


def _coefficients(tp, side, operator_damping):
    check_two_port(tp)
    _check_side(side)
    p = check_operator_damping(operator_damping)
    if side == "environment":
        return _operator_affected_coefficients(tp, p)
    if np.any(p != 0):
        raise ValueError("operator_damping applies to side='environment' only")
    return circle_coefficients(tp, side)


def stability_circle(tp, side="environment", operator_damping=0.0):
    """Environment (or operator) stability circle, eqs. (3.3)–(3.7) and (4.4)–(4.6).

    Parameters
    ----------
    tp : TwoPort
    side : {"environment", "operator"}
        ``"environment"``: circle in the Γe plane where ``|Γin| = 1``;
        ``"operator"``: circle in the Γh plane where ``|Γout| = 1``.
    operator_damping : float or array_like, shape (n_p,)
        Minimum operator damping ``P`` ≥ 0 in N·s/m (environment side only).
        ``P > 0`` gives the operator-affected (OA-ES) circle of Theorem 5,
        eqs. (4.4)–(4.6) — the circle of MSN+P, ``H + diag(P, 0)`` (4.13),
        bounding the environments with ``Re Zin > -P``. A 1-D array of P
        values is evaluated at once.

    Returns
    -------
    StabilityCircle
        ``centre = C*/D``, ``radius = |S12 S21| / |D|``, ``sign = sign(D)``;
        arrays of shape ``(n_freq,)``, or ``(n_p, n_freq)`` for an array of P.
        Where ``D = 0`` the circle degenerates to a line: centre and radius
        are ``inf`` there.
    """
    c, d, k12, _ = _coefficients(tp, side, operator_damping)
    with np.errstate(divide="ignore", invalid="ignore"):
        centre = np.where(d != 0, np.conj(c) / np.where(d != 0, d, 1), np.inf)
        radius = np.where(d != 0, k12 / np.abs(np.where(d != 0, d, 1)), np.inf)
    return StabilityCircle(centre=centre, radius=radius, sign=np.sign(d), d=d)


def stability_mu(tp, side="environment", operator_damping=0.0):
    """Edwards–Sinsky absolute-stability parameter μ(ω), eqs. (3.8)–(3.9).

    ``μe = sign(De)(|ce| - re)`` equals the Edwards–Sinsky form
    ``(1 - |S11|²) / (|S22 - Δ S11*| + |S12 S21|)`` (use of
    ``|Ce|² - |S12 S21|² = (1 - |S11|²) De``); the latter is evaluated because
    it stays finite where ``De → 0``. Absolute stability: ``μ > 1`` ∀ω.
    With an operator damping ``P`` (§4.6) the same construction on the OA-ES
    circle gives ``((1 - |S11|²) + P|1 - S11|²) / (|Che| + |S12 S21|)``, by
    ``|Che|² + g Dhe = |S12 S21|²`` (app. A, (A.8)).

    Parameters
    ----------
    tp : TwoPort
    side : {"environment", "operator"}
        ``μe`` (Γe plane, eq. (3.8)) or ``μh`` (Γh plane, eq. (3.9)).
    operator_damping : float or array_like, shape (n_p,)
        ``P`` ≥ 0 in N·s/m (environment side only), as in :func:`stability_circle`.

    Returns
    -------
    ndarray, shape (n_freq,) or (n_p, n_freq)
    """
    c, _, k12, k = _coefficients(tp, side, operator_damping)
    return k / (np.abs(c) + k12)


def absolute_stability_damping(tp):
    """Smallest operator damping ``P`` (N·s/m) making MSN+P absolutely stable, per ω.

    MSN+P has hybrid matrix ``H + diag(P, 0)`` (eq. (4.13)); only ``h11``
    moves, so Llewellyn's condition ``η_P ≥ 1`` (Theorem 2) reads
    ``2 Re(h11 + P) Re h22 ≥ |h12 h21| + Re(h12 h21)``, i.e.

    ``P ≥ P_min(ω) = (|h12 h21| + Re(h12 h21)) / (2 Re h22) - Re h11``,

    with ``|p| + Re p`` evaluated as ``(Im p)² / (|p| - Re p)`` (no
    cancellation when ``p = h12 h21`` is nearly negative real, as at low
    frequency for position–position laws). ``P_min`` is ``inf`` where
    ``Re h22 ≤ 0`` and η < 1 (no damping helps: e.g. TOC without
    acceleration, ``h22 = 0``), and ``0`` where the MSN alone is absolutely
    stable. Open-circuit stability (condition 1 of Theorem 2) is assumed.

    Returns
    -------
    ndarray, shape (n_freq,)
        ``max(P_min(ω), 0)``; the network is absolutely stable for every
        ``P ≥ max_ω`` of it (on the grid of ``tp``).
    """
    check_two_port(tp)
    h = tp.h
    p = h[:, 0, 1] * h[:, 1, 0]
    mag = np.abs(p)
    if np.any(mag == 0):
        raise ValueError("P_min is undefined where h12 h21 = 0 (a unilateral network)")
    denom = mag - p.real
    need = np.where(denom > 0, p.imag**2 / np.where(denom > 0, denom, 1), 2 * mag)
    re22 = h[:, 1, 1].real
    with np.errstate(divide="ignore", invalid="ignore"):
        pmin = np.where(
            re22 > 0,
            need / (2 * np.where(re22 > 0, re22, 1)) - h[:, 0, 0].real,
            np.where(need == 0, -h[:, 0, 0].real, np.inf),
        )
    return np.maximum(pmin, 0.0)


def input_reflection(tp, gamma_e):
    """Input reflection coefficient Γin for an environment Γe, eq. (2.13).

    ``Γin = S11 + S12 S21 Γe / (1 - S22 Γe)``.

    Parameters
    ----------
    gamma_e : array_like of complex, shape (n_freq, ...) or scalar
        Frequency first; trailing axes (e.g. many environments) broadcast.
    """
    check_two_port(tp)
    g = _frequency_first(gamma_e, tp, "gamma_e")
    s11, s12, s21, s22, _ = (_expand(x, g) for x in s_parts(tp.s))
    return s11 + s12 * s21 * g / (1 - s22 * g)


def input_impedance(tp, z_e):
    """Impedance transmitted to the operator, eq. (2.16).

    ``Zin = (h11 + (h11 h22 - h12 h21) Ze) / (1 + h22 Ze)``; ``Ze = inf``
    gives ``Zin,max``.

    Parameters
    ----------
    z_e : array_like of complex, shape (n_freq, ...) or scalar
        Environment impedance in N·s/m, frequency first.
    """
    check_two_port(tp)
    z = _frequency_first(z_e, tp, "z_e")
    _check_no_nan("z_e", z)
    h = tp.h
    h11, h12, h21, h22 = (
        _expand(h[:, i, j], z) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1))
    )
    det = h11 * h22 - h12 * h21
    inf = ~np.isfinite(z)
    zf = np.where(inf, 0.0, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        finite = (h11 + det * zf) / (1 + h22 * zf)
        at_inf = np.where(h22 != 0, det / np.where(h22 != 0, h22, 1), np.inf)
    return np.where(inf, at_inf, finite)


def robust_stability_parameter(tp, z_e):
    """Robust stability parameter γe(ω), eq. (3.15), or its region form (§3.6).

    Point form: ``γe = (|Γe - ce|² - re²) sign(De)``; ``γe ≥ 0`` ⇔ ``|Γin| ≤ 1``
    (eq. (3.1)), i.e. coupled stability with every passive operator. It is
    evaluated as ``(De|Γe|² - 2 Re(Ce Γe) + 1 - |S11|²) / |De|``, the same
    quantity expanded, which stays exact where the circle is large.

    Parameters
    ----------
    tp : TwoPort
    z_e : array_like of complex, shape (n_freq, ...), or ImpedanceBox
        Environment impedance(s) in N·s/m, frequency first; trailing axes
        (e.g. ``n_env`` environments) broadcast. An
        :class:`~teleop_drake.twoport.bias.ImpedanceBox` selects the region
        form (min/max distance construction of §3.6), see
        :func:`~teleop_drake.twoport.bias.region_robust_stability_parameter`.

    Returns
    -------
    ndarray, the shape of ``z_e`` (point form) or ``(n_freq,)`` (region form).
    """
    if isinstance(z_e, ImpedanceBox):
        return region_robust_stability_parameter(tp, z_e)
    check_two_port(tp)
    z = _frequency_first(z_e, tp, "z_e")
    _check_no_nan("z_e", z)
    c, d, _, k = circle_coefficients(tp, "environment")
    if np.any(d == 0):
        raise ValueError(
            "γe is undefined where De = 0 (the stability circle is a line)"
        )
    # With Γe = (Ze - b)/(Ze + b) and Ze = x + jy, eq. (3.15) times |Ze + b|² is
    # a quadratic in (x, y) with per-frequency coefficients:
    #   γe = (A|Ze|² + B x + C y + E) / (|Ze|² + 2 b x + b²),
    #   A = σ - 2ĉr + κ, B = 2b(κ - σ), C = 4b ĉi, E = b²(σ + 2ĉr + κ),
    # σ = sign(De), ĉ = Ce/|De|, κ = (1 - |S11|²)/|De|. Real arithmetic on
    # cache-sized blocks of frequencies: this is the hot loop of region scans
    # and Monte Carlo checks. Ze = ∞ (Γe = 1) gives the limit A.
    b = tp.wave_impedance
    scale = 1.0 / np.abs(d)
    sig, cr, ci, kap = np.sign(d), c.real * scale, c.imag * scale, k * scale
    coef = (
        sig - 2 * cr + kap,
        2 * b * (kap - sig),
        4 * b * ci,
        b * b * (sig + 2 * cr + kap),
    )
    direct = (sig, cr, ci, kap)
    out = np.empty(z.shape)
    rows = max(1, _BLOCK_ELEMENTS // max(1, z[0].size))
    for i in range(0, tp.n_freq, rows):
        sl = slice(i, i + rows)
        zb = z[sl]
        finite = np.isfinite(zb)
        # Ze = ∞ is replaced by the limit below; keep inf out of the
        # arithmetic (inf - inf would warn "invalid value").
        zf = zb if finite.all() else np.where(finite, zb, 0.0)
        x, y = zf.real, zf.imag
        ca, cb, cc, ce = (_expand(v[sl], zb) for v in coef)
        q = out[sl]
        with np.errstate(over="ignore", invalid="ignore"):
            r2 = x * x
            r2 += y * y
            num = ca * r2
            num += cb * x
            num += cc * y
            num += ce
            r2 += 2 * b * x
            r2 += b * b
            np.divide(num, r2, out=q)
        if not finite.all():
            q[...] = np.where(finite, q, ca)
        overflow = ~np.isfinite(q)
        if overflow.any():
            # |Ze| ≳ 1e154 overflows |Ze|²: evaluate those points through Γe
            # (numpy's complex division scales), eq. (3.15) expanded.
            g = (zb[overflow] - b) / (zb[overflow] + b)
            s_, r_, i_, k_ = (
                np.broadcast_to(_expand(v[sl], zb), zb.shape)[overflow] for v in direct
            )
            q[overflow] = (
                s_ * (g.real**2 + g.imag**2) - 2 * r_ * g.real + 2 * i_ * g.imag + k_
            )
    return out


_BLOCK_ELEMENTS = 16384
