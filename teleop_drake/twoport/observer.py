"""Real-time BIAS stability observer and gain schedule, numpy cores (thesis §9.2.1).

The thesis's future work (§9.2.1) combines the stability circles of ch. 3–4
with online environment identification (ch. 7) into a *stability observer*
and a BIAS-based adaptive tuning of the controller. This module holds the
plain-numpy parts; the Drake blocks are in
:mod:`teleop_drake.systems.stability_observer`.

* :class:`BiasMarginEvaluator` — the stability margin of an impedance box for
  a family of networks (one per candidate controller gain), everything that
  does not depend on the environment precomputed once;
* :func:`box_from_estimate`, :func:`kv_from_hunt_crossley`,
  :func:`box_from_hunt_crossley` — impedance boxes from an identified
  Kelvin–Voigt model (7.16) with its uncertainty, or from a Hunt–Crossley
  model (7.26) linearised at the current penetration and velocity;
* :class:`GainSchedule` — the largest candidate gain whose margin clears a
  threshold, with hysteresis and a rate limit.

The margin
----------
For a box ``ℬ`` (damping × stiffness × mass ranges) and gain ``g`` the margin
is the minimum over the frequency grid of the region form of the robust
stability parameter (§3.6, the min/max-distance form of (3.15)),

.. math::

    m_g(ℬ, P) = \\min_{ω} γ_e(ω) , \\qquad
    γ_e(ω) = \\min_{Z_e ∈ ℬ(ω)} \\operatorname{sign}(D)
             \\left(|Γ_e - c|^2 - r^2\\right) ,

with ``c, r, D`` the environment stability circle of the network at gain
``g`` (eqs. (3.3)–(3.7)) when the operator damping ``P`` is 0, and the
operator-affected (OA-ES) circle of Theorem 5, eqs. (4.4)–(4.6) — the circle
of MSN+P, ``H + diag(P, 0)`` (4.13) — when ``P > 0``. ``m_g ≥ 0`` ⇔ the box is
BIAS on the grid (for ``P > 0``: stable with every operator whose minimum
damping is ``P``). It is dimensionless, the Γ-plane *power* of the box with
respect to the circle, and equals
``min(region_robust_stability_parameter(tp_g.with_operator_damping(P), box))``
(:func:`~teleop_drake.twoport.bias.region_robust_stability_parameter`).

``m_g ≥ τ`` (threshold ``τ ≥ 0``) means: at every ω the whole box lies
outside the circle concentric with the stability circle of squared radius
``r² + τ`` (``D > 0``), or inside the one of squared radius ``r² − τ``
(``D < 0``). Its magnitude depends on the wave impedance ``b`` of the
networks (the sign does not), and a box with stiffness reaches Γe = 1 as
ω → 0, where a position-tracking MSN has ``|Γin| → 1``: the margin of a
stable gain then falls like ω² towards the band's low end ``ω_lo``, whatever
the gain (≈ 2e-12 at ``ω_lo = 1e-3`` rad/s and ≈ 2e-8 at 0.1 rad/s for the
§4.6 position–position law with ``b = 1``, ``K ∈ [500, 1500]`` N/m,
``P ≥ 10`` N·s/m). Robustness against estimation error is therefore carried
by the box (``n_sigma``), and the threshold is the BIAS boundary ``τ = 0``
(or ``-1e-9``, the round-off tolerance of
:func:`~teleop_drake.twoport.bias.is_bias`) unless the band stays away from
that structural zero.

Accuracy
--------
:meth:`BiasMarginEvaluator.gamma` equals the offline region form to
round-off: ≤ 1.4e-11 relative on random networks and ≤ 1.2e-10 absolute on
the §4.6 family over 0.001–1000 rad/s at ``P ∈ {0, 10, 100, 268}``. Where
``D`` changes sign between grid points the circle is nearly a line and
``γe = d² − r²`` cancels; both computations are then accurate only to about
``eps κ (|c| + r)²`` (``κ`` the condition of the H → S conversion): on the
§4.6 family at ``P = 1`` the two differ by 1.0 in γe (0.125 in the margin)
at ``Kc = 39.68``, ω = 1.07e-3 rad/s, where ``r = 3.5e7`` — a limit of
double precision, not of either method (a 50-digit mpmath evaluation puts
both centres there 1e-5 off, relative: the H → S conversion of ``|H| ~ 1e6``
dominates).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §3.6 (region γe, (3.15)),
§4.4 (Theorem 5, (4.4)–(4.6)), §4.6 ((4.13), gain design versus ``P``),
§7.5.1 ((7.26)), §9.2.1–9.2.2 (stability observer, adaptive tuning).
"""

import numbers

import numpy as np

from ._circles import Circles, circle_coefficients, region_gamma, s_parts
from .bias import ImpedanceBox
from .network import TwoPort, check_operator_damping

__all__ = [
    "BiasMarginEvaluator",
    "GainSchedule",
    "box_from_estimate",
    "box_from_hunt_crossley",
    "kv_from_hunt_crossley",
    "sampled_network_delay",
]


def _finite(name, value, unit, *, minimum=None):
    """``float(value)``, finite (and ≥ ``minimum``), else ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a real number ({unit}); got {value!r}"
        ) from None
    if not np.isfinite(v) or (minimum is not None and v < minimum):
        bound = "" if minimum is None else f" and ≥ {minimum:g}"
        raise ValueError(f"{name} must be finite{bound} ({unit}); got {value!r}")
    return v


def sampled_network_delay(delay, time_step):
    """One-way delay (s) of the continuous networks that describe a sampled teleoperator.

    The observer's networks are continuous-time two-ports (eqs. (5.1)–(5.4)
    with ``e^{−s Td}`` on both channels), while the teleoperator they describe
    runs at ``T``: every command is held by a zero-order hold, whose
    response ``(1 − e^{−sT})/(sT)`` lags by ``ωT/2``, and the controllers'
    discretised filters lag their continuous blocks further near the
    Nyquist frequency. The networks therefore carry ``Td + T``: the channel
    delay plus one sample, an allowance for the sampled-data implementation
    in the direction that shrinks the stable set (more phase lag).

    Parameters
    ----------
    delay : float
        One-way channel delay ``Td`` (s), finite and ≥ 0.
    time_step : float
        Controller period ``T`` (s), finite and > 0.

    Returns
    -------
    float
        ``Td + T`` (s).
    """
    td = _finite("delay", delay, "s", minimum=0.0)
    t = _finite("time_step", time_step, "s")
    if t <= 0:
        raise ValueError(f"time_step must be finite and > 0 (s); got {time_step!r}")
    return td + t


def _check_gains(gains, n):
    g = np.asarray(gains, dtype=float)
    if g.shape != (n,):
        raise ValueError(
            f"gains must be a 1-D array with one gain per network ({n}); "
            f"got shape {g.shape}"
        )
    if not np.all(np.isfinite(g)) or np.any(np.diff(g) <= 0):
        raise ValueError(f"gains must be finite and strictly increasing; got {g}")
    return g


class BiasMarginEvaluator:
    """Precomputed BIAS margins of a family of networks, one per candidate gain.

    Everything that does not depend on the environment is computed once, in
    the constructor: per gain and frequency the environment stability circle
    (eqs. (3.3)–(3.7)) and the two terms that make the OA-ES circle of
    Theorem 5 affine in the operator damping ``P`` (§4.4),

    .. math::

        C_{he} = C_e + p\\,(S_{22} - Δ)(1 - S_{11}^*) , \\qquad
        D_{he} = D_e + p\\,|S_{22} - Δ|^2 , \\qquad p = P / b ,

    the regrouped eqs. (4.5)–(4.6) (the printed (4.9)–(4.11) carry a sign
    error, see ``tests/twoport/test_operator_affected.py``). A call then costs
    the box's boundary geometry per frequency and the distance of each centre
    to it, vectorised over ``(n_freq, n_gain)``.

    Parameters
    ----------
    networks : TwoPort or sequence of TwoPort
        One network per candidate gain, on the same frequency grid ``omega``
        (rad/s) and with the same wave impedance ``b`` (N·s/m).
    gains : array_like, shape (n_gain,), optional
        The candidate gains (any unit, e.g. the dimensionless ``Kc`` of §4.6),
        finite and strictly increasing, in the order of ``networks``.
        ``None``: ``0, 1, …, n_gain - 1`` (labels only).

    Raises
    ------
    ValueError
        If the networks do not share the grid and ``b``, if ``gains`` is
        not strictly increasing or does not match, or where ``De = 0`` (the
        stability circle is a line and γe is undefined, as offline).

    See Also
    --------
    teleop_drake.twoport.bias.region_robust_stability_parameter : the offline
        computation :meth:`gamma` equals (to round-off).
    """

    def __init__(self, networks, gains=None):
        nets = [networks] if isinstance(networks, TwoPort) else list(networks)
        if not nets or not all(isinstance(tp, TwoPort) for tp in nets):
            raise TypeError(
                "networks must be a TwoPort or a non-empty sequence of TwoPorts"
            )
        first = nets[0]
        for i, tp in enumerate(nets[1:], start=1):
            if tp.omega.shape != first.omega.shape or np.any(tp.omega != first.omega):
                raise ValueError(
                    f"networks must share one frequency grid: network {i} differs"
                )
            if tp.wave_impedance != first.wave_impedance:
                raise ValueError(
                    f"networks must share one wave impedance: network {i} has "
                    f"{tp.wave_impedance:g} N·s/m, network 0 "
                    f"{first.wave_impedance:g} N·s/m"
                )
        self._gains = (
            np.arange(len(nets), dtype=float)
            if gains is None
            else _check_gains(gains, len(nets))
        )
        self._omega = first.omega.copy()
        self._b = first.wave_impedance
        ce, de, k12 = (
            np.stack(v, axis=1)
            for v in zip(
                *(circle_coefficients(tp, "environment")[:3] for tp in nets),
                strict=False,
            )
        )
        bad = np.argwhere(de == 0)
        if bad.size:
            f, g = bad[0]
            raise ValueError(
                f"γe is undefined where De = 0 (the stability circle is a "
                f"line): network {g} at ω = {self._omega[f]:g} rad/s"
            )
        slope_c, slope_d = [], []
        for tp in nets:
            s11, _, _, s22, delta = s_parts(tp.s)
            slope_c.append((s22 - delta) * (1 - np.conj(s11)))
            slope_d.append(np.abs(s22 - delta) ** 2)
        self._ce, self._de, self._k12 = ce, de, k12
        self._slope_c = np.stack(slope_c, axis=1)
        self._slope_d = np.stack(slope_d, axis=1)
        self._released = Circles(np.conj(ce) / de, k12 / np.abs(de), de)
        self._last_circles = None  # (P, circles) of the last P > 0 asked for

    @classmethod
    def from_gain_family(cls, make_network, gains):
        """Evaluator for ``make_network(g)`` at each candidate gain ``g``.

        Parameters
        ----------
        make_network : callable ``float -> TwoPort``
            The network at one gain, e.g.
            ``lambda k: four_channel_network(omega, law.architecture(k))``.
        gains : array_like, shape (n_gain,)
            Candidate gains, finite and strictly increasing.

        Returns
        -------
        BiasMarginEvaluator
        """
        g = np.asarray(gains, dtype=float)
        if g.ndim != 1 or g.size == 0:
            raise ValueError(
                f"gains must be a non-empty 1-D array; got shape {g.shape}"
            )
        return cls([make_network(float(v)) for v in g], g)

    @property
    def gains(self):
        """Candidate gains, shape ``(n_gain,)`` (a copy)."""
        return self._gains.copy()

    @property
    def omega(self):
        """The shared frequency grid (rad/s), shape ``(n_freq,)`` (a copy)."""
        return self._omega.copy()

    @property
    def wave_impedance(self):
        """The shared wave impedance ``b`` (N·s/m)."""
        return self._b

    @property
    def n_gain(self):
        """Number of candidate gains."""
        return self._gains.size

    @property
    def n_freq(self):
        """Number of frequencies."""
        return self._omega.size

    def _circles(self, operator_damping):
        p = check_operator_damping(operator_damping)
        if p.ndim:
            raise ValueError(
                f"operator_damping must be a scalar (N·s/m); got shape {p.shape}"
            )
        if p == 0:
            return self._released
        if self._last_circles is not None and self._last_circles[0] == float(p):
            return self._last_circles[1]  # the observer asks at one P every update
        key, p = float(p), float(p) / self._b
        c = self._ce + p * self._slope_c
        d = self._de + p * self._slope_d
        bad = np.argwhere(d == 0)
        if bad.size:
            f, g = bad[0]
            raise ValueError(
                f"γe is undefined where Dhe = 0 (the OA-ES circle is a line): "
                f"gain index {g} at ω = {self._omega[f]:g} rad/s"
            )
        self._last_circles = (key, Circles(np.conj(c) / d, self._k12 / np.abs(d), d))
        return self._last_circles[1]

    def gamma(self, box, operator_damping=0.0):
        """Region γe(ω) (§3.6) of ``box`` at every candidate gain.

        Parameters
        ----------
        box : ImpedanceBox
            Environment damping (N·s/m), stiffness (N/m) and mass (kg) ranges.
        operator_damping : float
            Minimum operator damping ``P`` ≥ 0 (N·s/m). 0: the stability circle
            of the MSN (3.3)–(3.7); ``P > 0``: the OA-ES circle (4.4)–(4.6),
            i.e. the circle of MSN+P (4.13).

        Returns
        -------
        ndarray, shape (n_freq, n_gain)
            Column ``g`` equals
            ``region_robust_stability_parameter(tp_g.with_operator_damping(P), box)``
            to round-off.
        """
        if not isinstance(box, ImpedanceBox):
            raise TypeError(f"box must be an ImpedanceBox; got {type(box).__name__}")
        circ = self._circles(operator_damping)
        b = self._b
        r_lo, r_hi, x_lo, x_hi = box.rectangle(self._omega)
        return region_gamma(
            circ,
            r_lo / b,
            r_hi / b,
            (x_lo / b)[:, np.newaxis],
            (x_hi / b)[:, np.newaxis],
        )

    def margin(self, box, operator_damping=0.0):
        """BIAS margin ``min_ω γe(ω)`` of ``box`` at every candidate gain.

        Parameters
        ----------
        box : ImpedanceBox
            Environment damping (N·s/m), stiffness (N/m) and mass (kg) ranges.
        operator_damping : float
            Minimum operator damping ``P`` ≥ 0 (N·s/m), as in :meth:`gamma`.

        Returns
        -------
        ndarray, shape (n_gain,)
            Dimensionless; ``≥ 0`` ⇔ ``box`` is BIAS on the grid at that gain
            (module docstring for the meaning of ``margin ≥ threshold``).
        """
        return self.gamma(box, operator_damping).min(axis=0)


def box_from_estimate(
    stiffness, damping, stiffness_sigma, damping_sigma, n_sigma, mass=(0.0, 0.0)
):
    """Kelvin–Voigt impedance box ``estimate ± n_sigma σ``, clipped at 0 (eq. (7.16)).

    Parameters
    ----------
    stiffness : float
        Estimated ``K`` (N/m), finite (a negative estimate is clipped).
    damping : float
        Estimated ``B`` (N·s/m), finite.
    stiffness_sigma : float
        Standard deviation of ``K`` (N/m), finite and ≥ 0.
    damping_sigma : float
        Standard deviation of ``B`` (N·s/m), finite and ≥ 0.
    n_sigma : float
        Half-width of each range in standard deviations, finite and ≥ 0.
    mass : (float, float)
        Environment mass range (kg), ``0 ≤ low ≤ high``.

    Returns
    -------
    ImpedanceBox
        ``stiffness = (max(K - nσ_K, 0), max(K + nσ_K, 0))`` and likewise for
        the damping. The box holds passive environments only
        (:class:`~teleop_drake.twoport.bias.ImpedanceBox`), so an estimate
        that is negative by more than its band is read as 0.
    """
    k = _finite("stiffness", stiffness, "N/m")
    bd = _finite("damping", damping, "N·s/m")
    sk = _finite("stiffness_sigma", stiffness_sigma, "N/m", minimum=0.0)
    sb = _finite("damping_sigma", damping_sigma, "N·s/m", minimum=0.0)
    n = _finite("n_sigma", n_sigma, "standard deviations", minimum=0.0)
    return ImpedanceBox(
        damping=(max(bd - n * sb, 0.0), max(bd + n * sb, 0.0)),
        stiffness=(max(k - n * sk, 0.0), max(k + n * sk, 0.0)),
        mass=mass,
    )


def kv_from_hunt_crossley(stiffness, damping, exponent, penetration, velocity):
    """Local Kelvin–Voigt parameters of the Hunt–Crossley law (7.26).

    ``F = Kc δⁿ + Bc δⁿ δ̇`` for ``δ > 0`` (else 0), linearised about the
    current penetration ``δ`` and velocity ``v = δ̇``:

    .. math::

        K = \\frac{∂F}{∂δ} = n K_c δ^{n-1} + n B_c δ^{n-1} v , \\qquad
        B = \\frac{∂F}{∂v} = B_c δ^n .

    Parameters
    ----------
    stiffness : float or array_like
        ``Kc`` (N/mⁿ).
    damping : float or array_like
        ``Bc`` (N·s/mⁿ⁺¹).
    exponent : float or array_like
        ``n`` (dimensionless), > 0.
    penetration : float or array_like
        ``δ`` (m); ``δ ≤ 0`` is out of contact (``K = B = 0``).
    velocity : float or array_like
        Penetration rate ``v`` (m/s).

    Returns
    -------
    (K, B) : (ndarray, ndarray)
        Local stiffness (N/m) and damping (N·s/m), broadcast to a common
        shape. ``K < 0`` when the contact unloads fast (``v < -Kc/Bc``).
    """
    kc, bc, n, delta, v = np.broadcast_arrays(
        *(
            np.asarray(a, dtype=float)
            for a in (stiffness, damping, exponent, penetration, velocity)
        )
    )
    if not all(np.all(np.isfinite(a)) for a in (kc, bc, n, delta, v)):
        raise ValueError(
            "stiffness, damping, exponent, penetration and velocity must be finite"
        )
    if np.any(n <= 0):
        raise ValueError(f"exponent must be > 0 (dimensionless); got {exponent!r}")
    contact = delta > 0
    d = np.where(contact, delta, 1.0)
    k = np.where(contact, n * d ** (n - 1) * (kc + bc * v), 0.0)
    b = np.where(contact, bc * d**n, 0.0)
    return k, b


def box_from_hunt_crossley(
    stiffness,
    damping,
    exponent,
    penetration,
    velocity,
    stiffness_sigma,
    damping_sigma,
    exponent_sigma,
    n_sigma,
    mass=(0.0, 0.0),
):
    """Impedance box of the linearised Hunt–Crossley law over a parameter box.

    The parameters range over ``Kc ± nσ``, ``Bc ± nσ``, ``n ± nσ`` (each
    clipped at 0); the box's stiffness and damping ranges are the exact
    minimum and maximum of :func:`kv_from_hunt_crossley` over that parameter
    box at the measured ``δ`` and ``v`` (no first-order approximation): with
    ``K = g(n) h`` and ``B = Bc δⁿ``, ``g(n) = n δ^(n−1) ≥ 0`` and
    ``h = Kc + Bc v`` are interval products, ``h`` is extreme at corners of
    ``(Kc, Bc)``, ``g`` at the ends of the ``n`` range or at its interior
    maximum ``n* = −1/ln δ`` (``δ < 1`` m), and ``δⁿ`` is monotone in ``n``.
    Each range is tight; their product encloses the (correlated) pairs.
    Negative local stiffness (fast unloading) is clipped at 0 as in
    :func:`box_from_estimate`.

    Parameters
    ----------
    stiffness : float
        Estimated ``Kc`` (N/mⁿ), finite.
    damping : float
        Estimated ``Bc`` (N·s/mⁿ⁺¹), finite.
    exponent : float
        Estimated ``n``, finite and > 0.
    penetration : float
        Measured penetration ``δ`` (m), finite; ``δ ≤ 0``: out of contact,
        the box is the single point ``Ze = 0`` (with ``mass``).
    velocity : float
        Measured penetration rate ``v`` (m/s), finite.
    stiffness_sigma : float
        Standard deviation of ``Kc`` (N/mⁿ), finite and ≥ 0.
    damping_sigma : float
        Standard deviation of ``Bc`` (N·s/mⁿ⁺¹), finite and ≥ 0.
    exponent_sigma : float
        Standard deviation of ``n``, finite and ≥ 0.
    n_sigma : float
        Half-width of each parameter range in standard deviations, ≥ 0.
    mass : (float, float)
        Environment mass range (kg).

    Returns
    -------
    ImpedanceBox
    """
    kc = _finite("stiffness", stiffness, "N/m^n")
    bc = _finite("damping", damping, "N·s/m^(n+1)")
    n = _finite("exponent", exponent, "dimensionless")
    if n <= 0:
        raise ValueError(f"exponent must be > 0 (dimensionless); got {exponent!r}")
    delta = _finite("penetration", penetration, "m")
    v = _finite("velocity", velocity, "m/s")
    spread = _finite("n_sigma", n_sigma, "standard deviations", minimum=0.0)
    half = [
        spread * _finite(name, s, unit, minimum=0.0)
        for name, s, unit in (
            ("stiffness_sigma", stiffness_sigma, "N/m^n"),
            ("damping_sigma", damping_sigma, "N·s/m^(n+1)"),
            ("exponent_sigma", exponent_sigma, "dimensionless"),
        )
    ]
    if delta <= 0:
        return ImpedanceBox(mass=mass)
    (kc_lo, kc_hi), (bc_lo, bc_hi), (n_lo, n_hi) = (
        (max(c - h, 0.0), max(c + h, 0.0))
        for c, h in zip((kc, bc, n), half, strict=True)
    )
    h_lo = kc_lo + min(bc_lo * v, bc_hi * v)
    h_hi = kc_hi + max(bc_lo * v, bc_hi * v)
    ends = [n_lo, n_hi]
    g = [e * delta ** (e - 1) for e in ends]
    g_lo, g_hi = min(g), max(g)
    if delta < 1:
        n_star = -1.0 / np.log(delta)
        if n_lo < n_star < n_hi:
            g_hi = max(g_hi, n_star * delta ** (n_star - 1))
    k_products = [gg * hh for gg in (g_lo, g_hi) for hh in (h_lo, h_hi)]
    f = sorted(delta**e for e in ends)
    return ImpedanceBox(
        damping=(bc_lo * f[0], bc_hi * f[1]),
        stiffness=(max(min(k_products), 0.0), max(max(k_products), 0.0)),
        mass=mass,
    )


class GainSchedule:
    """Largest candidate gain with a sufficient margin: hysteresis and a rate limit.

    Gains move on ``[g_0, g_{N-1}]`` (the candidate grid, increasing); off
    the grid the margin of a gain ``g`` with ``g_i < g < g_{i+1}`` is taken as
    ``M(g) = min(m_i, m_{i+1})`` (on the grid, ``M(g_i) = m_i``). One
    :meth:`step` with margins ``m`` (one per candidate) from gain ``g``:

    1. **lower immediately** if ``M(g) < threshold``: jump to the largest
       candidate ``g_j ≤ g`` with ``m_j ≥ threshold`` (``g_0`` if none), not
       rate limited;
    2. otherwise **raise** towards ``g_k``, the top of the run of consecutive
       candidates from the one at or below ``g`` upwards whose margins are all
       ``≥ threshold + hysteresis``, by at most ``max_rate · time_step``:
       ``min(g_k, g + max_rate · time_step)``; every gain passed on the way,
       and the new gain, has ``M ≥ threshold + hysteresis``;
    3. otherwise hold ``g``.

    Hence the gain never rises while ``M(g) < threshold``, rises by at most
    ``max_rate · time_step`` per step, rises only to gains whose margin
    clears ``threshold + hysteresis`` (no chatter at the threshold), and never
    falls while ``M(g) ≥ threshold``.

    Parameters
    ----------
    gains : array_like, shape (n_gain,)
        Candidate gains (e.g. ``BiasMarginEvaluator.gains``), finite and
        strictly increasing.
    threshold : float
        Margin threshold ``τ``, finite, in the units of the margins
        (dimensionless γe of :meth:`BiasMarginEvaluator.margin`; 0 is the
        BIAS boundary, a small negative value acts as a round-off tolerance
        like :func:`~teleop_drake.twoport.bias.is_bias`'s ``atol``).
    hysteresis : float
        Extra margin needed to raise, finite and ≥ 0.
    max_rate : float
        Largest rise of the gain per second (gain units/s), > 0 (``inf``:
        no limit).
    time_step : float
        Time between steps (s), finite and > 0.
    """

    def __init__(self, gains, threshold, hysteresis, max_rate, time_step):
        g = np.asarray(gains, dtype=float)
        if g.ndim != 1 or g.size == 0:
            raise ValueError(
                f"gains must be a non-empty 1-D array; got shape {g.shape}"
            )
        self._gains = _check_gains(g, g.size)
        self._threshold = _finite("threshold", threshold, "margin units")
        self._hysteresis = _finite(
            "hysteresis", hysteresis, "margin units", minimum=0.0
        )
        rate = float(max_rate) if isinstance(max_rate, numbers.Real) else np.nan
        if not rate > 0:
            raise ValueError(
                f"max_rate must be > 0 (gain units/s; inf for no limit); "
                f"got {max_rate!r}"
            )
        time_step = _finite("time_step", time_step, "s")
        if time_step <= 0:
            raise ValueError(f"time_step must be finite and > 0 (s); got {time_step!r}")
        self._max_step = rate * time_step

    @property
    def gains(self):
        """Candidate gains, shape ``(n_gain,)`` (a copy)."""
        return self._gains.copy()

    @property
    def max_step(self):
        """Largest rise per step, ``max_rate · time_step`` (gain units)."""
        return self._max_step

    def _check_gain(self, gain):
        g = _finite("gain", gain, "gain units")
        lo, hi = self._gains[0], self._gains[-1]
        if not lo <= g <= hi:
            raise ValueError(
                f"gain must lie in the candidate range [{lo:g}, {hi:g}]; got {g!r}"
            )
        return g

    def _check_margins(self, margins):
        m = np.asarray(margins, dtype=float)
        if m.shape != self._gains.shape:
            raise ValueError(
                f"margins must have shape ({self._gains.size},), one per "
                f"candidate gain; got {m.shape}"
            )
        if np.any(np.isnan(m)):
            raise ValueError("margins must not be NaN")
        return m

    def _bracket(self, g):
        i = int(np.searchsorted(self._gains, g, side="right")) - 1
        return i, bool(g == self._gains[i])

    def margin_at(self, gain, margins):
        """``M(gain)``: the candidate margin at ``gain``, or the smaller bracketing one.

        Parameters
        ----------
        gain : float
            A gain in ``[g_0, g_{N-1}]``.
        margins : array_like, shape (n_gain,)
            One margin per candidate gain (not NaN).

        Returns
        -------
        float
        """
        g, m = self._check_gain(gain), self._check_margins(margins)
        i, on_grid = self._bracket(g)
        return float(m[i] if on_grid else min(m[i], m[i + 1]))

    def step(self, gain, margins):
        """One scheduling step (class docstring, rules 1–3).

        Parameters
        ----------
        gain : float
            Current gain, in ``[g_0, g_{N-1}]``.
        margins : array_like, shape (n_gain,)
            Current margin of every candidate gain (not NaN; ``±inf`` allowed).

        Returns
        -------
        float
            The new gain.
        """
        g, m = self._check_gain(gain), self._check_margins(margins)
        i, on_grid = self._bracket(g)
        current = m[i] if on_grid else min(m[i], m[i + 1])
        if current < self._threshold:
            safe = np.flatnonzero(m[: i + 1] >= self._threshold)
            return float(self._gains[safe[-1]] if safe.size else self._gains[0])
        clear = m >= self._threshold + self._hysteresis
        k = i
        while clear[k] and k + 1 < m.size and clear[k + 1]:
            k += 1
        if k == i:
            return g
        return float(min(self._gains[k], g + self._max_step))

    def run(self, initial_gain, margins):
        """Apply :meth:`step` to a sequence of margin vectors.

        Parameters
        ----------
        initial_gain : float
            Gain before the first step, in ``[g_0, g_{N-1}]``.
        margins : array_like, shape (n_steps, n_gain)
            Margins seen at each step.

        Returns
        -------
        ndarray, shape (n_steps,)
            The gain after each step.
        """
        seq = np.asarray(margins, dtype=float)
        if seq.ndim != 2:
            raise ValueError(
                f"margins must have shape (n_steps, n_gain); got {seq.shape}"
            )
        out = np.empty(seq.shape[0])
        g = self._check_gain(initial_gain)
        for k, m in enumerate(seq):
            g = out[k] = self.step(g, m)
        return out
