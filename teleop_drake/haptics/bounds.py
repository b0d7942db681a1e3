r"""Minimum device damping for robust stability of sampled haptic walls (thesis ch. 6).

A haptic device ``m s + b`` held by any passive operator ``Zh`` renders a
damper–spring virtual wall (stiffness ``K`` in N/m, damping ``B`` in N·s/m)
computed at period ``T`` and output through a zero-order hold. Chapter 6 asks
for the smallest device damping ``b`` (N·s/m) that keeps the loop stable for
*every* passive ``Zh``, in eight cases: position or velocity sampled (figs. 6.1,
6.4), backward-difference (BD) or Tustin wall, accurate (aliasing) or
approximate (``1/T``) sampler model. Plain numpy; no pydrake import.

## One condition for all eight cases

With ``θ = ωT ∈ (0, π]`` the region of the sampled device-plus-operator
transfer function is ``r(jω) R1``, where ``R1`` is Colgate's disk (centre and
radius ``1/(2b)``) and (derived here from (6.2)–(6.3) and (C.3)–(C.9))

* position sampling: ``r(jω) = -(1 - e^{-jθ}) S2(ω) / T``,
  ``S2 = Σn 1/(ω + n ωs)² = (T/2)² / sin²(θ/2)``;
* velocity sampling: ``r'(jω) = -j (1 - e^{-jθ}) S1(ω) / T``,
  ``S1 = Σn 1/(ω + n ωs) = (T/2) cot(θ/2)`` (symmetric partial sums, (C.8)).

The approximate model keeps only the ``n = 0`` term (``S2 = 1/ω²``,
``S1 = 1/ω``), i.e. ``G* = G/T``. The small-gain test (C.10)
``|r H / (2b + r H)| < 1`` is, for ``b > 0``, exactly
**b > −Re{r(jω) H(e^{jθ})}**, which is (6.4), (6.9), (6.13) and (6.19):

| sampling | model | general condition | eq. |
|---|---|---|---|
| position | accurate | ``b > T/(2(1 − cos θ)) Re{(1 − e^{−jθ}) H}`` | (6.4) |
| position | approximate | ``b > Re{(1 − e^{−jθ}) H} / (T ω²)`` | (6.9) |
| velocity | accurate | ``b > ½ cot(θ/2) Re{j (1 − e^{−jθ}) Hv}`` | (6.13) |
| velocity | approximate | ``b > Re{j (1 − e^{−jθ}) Hv} / (T ω)`` | (6.19) |

Walls: ``H_BD = K + B(1 − z⁻¹)/T``, ``H_Tustin = K + (2B/T)(1 − z⁻¹)/(1 + z⁻¹)``;
``Hv = H · I`` with the matching integrator (Appendix C), i.e.
``Hv_BD = K T/(1 − z⁻¹) + B`` and ``Hv_Tustin = (K T/2)(1 + z⁻¹)/(1 − z⁻¹) + B``.

## The eight cases (``c = KT/2 − B``, ``sinc x = sin x / x``)

Each case: ``b(θ)`` from the general condition; its sup over θ ∈ (0, π]; the
printed equation; the verdict.

* pos, BD, acc: ``KT/2 − B cos θ``; ``KT/2 + B`` at ω = π/T; (6.5), (6.6); right.
* pos, Tustin, acc: ``KT/2 − B``; ``KT/2 − B``, every ω; (6.7); right.
* pos, BD, approx: ``sinc²(θ/2) (KT/2 − B cos θ)``; numeric, often interior;
  (6.10); **wrong**.
* pos, Tustin, approx: ``sinc²(θ/2) (KT/2 − B)``; ``c`` as ω→0 if c > 0, else
  ``4c/π²`` at π/T; (6.12); **wrong**.
* vel, BD, acc: ``−B cos²(θ/2)``; ``0`` at ω = π/T; (6.15); right.
* vel, Tustin, acc: ``cos²(θ/2) (KT/2 − B)``; ``c`` as ω→0 if c > 0, else 0 at
  π/T; (6.17); **wrong**.
* vel, BD, approx: ``−B sin θ / θ``; ``0`` at ω = π/T; (6.20); right.
* vel, Tustin, approx: ``(sin θ/θ) (KT/2 − B)``; ``c`` as ω→0 if c > 0, else 0
  at π/T; (6.22); **wrong**.

Every supremum is finite: the factors ``S2/T`` and ``S1/T`` diverge as ω→0,
but the ``Re{…}`` terms vanish as fast; the Tustin position wall has a pole
at ``z = −1`` (ω = π/T), but there ``Re{…}`` stays finite. The four printed
forms marked wrong put the frequency factor on ``KT/2`` alone,
``F(θ) KT/2 − B g(θ)``, where the derivation gives ``F(θ) (KT/2 − B g(θ))``;
claim ``ch6.approximate_forms`` states their deviations, and the notes of
``experiments/ch6_haptic_rendering.py`` discuss them and the other readings
of §6.3.

(6.13) is implemented as the thesis states it. For velocity sampling its
derivation, Appendix C's (C.5), scales the disk ``R1`` by the *signed* sum
``S1``, which the convexity argument does not support when the alias weights
``1/(ω + nωs)`` change sign (:mod:`teleop_drake.haptics.critical` gives the
exact thresholds of the released device; claim
``ch6.velocity_bd_always_stable`` compares).

The printed closed forms of §6.3 (``eq_6_5`` … ``eq_6_22_corrected``), their
checks against the general condition and the figure tables are in
:mod:`teleop_drake.haptics.printed_forms`.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from teleop_drake.haptics._checks import (
    check_choice,
    check_nonnegative,
    check_omega,
    check_period,
    check_scalar_wall,
    sample_angle,
)
from teleop_drake.haptics.wall import METHODS, SAMPLINGS

__all__ = [
    "METHODS",
    "MODELS",
    "SAMPLINGS",
    "WorstCaseDamping",
    "aliasing_sum",
    "digital_integrator",
    "eq_6_4",
    "eq_6_9",
    "eq_6_13",
    "eq_6_19",
    "general_condition",
    "minimum_device_damping",
    "rotation_scaling_factor",
    "small_gain_satisfied",
    "virtual_wall_frequency_response",
    "virtual_wall_transfer_function",
    "worst_case_device_damping",
]

MODELS = ("accurate", "approximate")

# Dense grid used to bracket the interior supremum of the one case without a
# closed-form supremum (position, BD, approximate): the maximand has at most
# one interior local maximum on (0, π] (checked numerically over K, B ≥ 0).
_SUP_GRID = 4096


def _one_minus_zinv(theta):
    """``1 − e^{−jθ} = 2j sin(θ/2) e^{−jθ/2}`` (no cancellation at small θ)."""
    return 2j * np.sin(theta / 2) * np.exp(-0.5j * theta)


# ------------------------------------------------------- walls, H(z), Hv(z)
def digital_integrator(z, time_step, method="backward_difference"):
    r"""Digital integrator ``I(z)`` relating ``Hv = H I`` (Appendix C, (C.2)).

    Parameters
    ----------
    z : array_like of complex
        Points of the z-plane (any shape, nonzero).
    time_step : float
        Sampling period ``T`` in s (> 0).
    method : {"backward_difference", "tustin"}
        ``"backward_difference"``: ``I = T/(1 − z⁻¹)``,
        i.e. ``y[k] = y[k−1] + T u[k]``; ``"tustin"``:
        ``I = (T/2)(1 + z⁻¹)/(1 − z⁻¹)``, i.e.
        ``y[k] = y[k−1] + (T/2)(u[k] + u[k−1])``.

    Returns
    -------
    ndarray of complex, shape of ``z``
        ``I(z)`` in s; non-finite at the pole ``z = 1``.

    Notes
    -----
    Each integrator is the inverse of the matching differentiator of the
    position-sampled wall, so that ``H(z) I(z)`` gives the velocity-sampled
    walls printed in §6.3.4: ``K T/(1 − z⁻¹) + B`` and
    ``(T/2) K (1 + z⁻¹)/(1 − z⁻¹) + B``.
    """
    t = check_period(time_step)
    check_choice("method", method, METHODS)
    zi = _check_z(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        if method == "backward_difference":
            return t / (1.0 - zi)
        return 0.5 * t * (1.0 + zi) / (1.0 - zi)


def _check_z(z):
    zz = np.asarray(z, dtype=complex)
    if np.any(zz == 0) or not np.all(np.isfinite(zz)):
        raise ValueError("z must hold finite, nonzero points of the z-plane")
    return 1.0 / zz


def virtual_wall_transfer_function(
    z,
    stiffness,
    damping,
    time_step,
    *,
    sampling="position",
    method="backward_difference",
):
    r"""Discrete damper–spring wall ``H(z)`` (position) or ``Hv(z)`` (velocity), §6.3.

    Parameters
    ----------
    z : array_like of complex
        Points of the z-plane (nonzero). Broadcast with ``stiffness`` and
        ``damping``.
    stiffness : float or array_like
        Wall stiffness ``K`` in N/m (≥ 0).
    damping : float or array_like
        Wall damping ``B`` in N·s/m (≥ 0).
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Signal the wall acts on: the sampled position (fig. 6.1) or the
        sampled velocity (fig. 6.4).
    method : {"backward_difference", "tustin"}
        Discretisation of the wall.

    Returns
    -------
    ndarray of complex
        Position sampling: ``H(z)`` in N/m, force per sampled position.
        Velocity sampling: ``Hv(z)`` in N·s/m, force per sampled velocity.
        Non-finite at the poles (``z = −1`` for the Tustin position wall,
        ``z = 1`` for both velocity walls).

    Notes
    -----
    Position sampling (§6.3.1):

    .. math::

        H_{BD}(z) = K + B\frac{1 - z^{-1}}{T}, \qquad
        H_{T}(z) = K + \frac{2B}{T}\frac{1 - z^{-1}}{1 + z^{-1}}.

    Velocity sampling (§6.3.4 and Appendix C, ``Hv = H I``): the spring
    integrates the sampled velocity and the damper is proportional:

    .. math::

        H_{v,BD}(z) = \frac{K T}{1 - z^{-1}} + B, \qquad
        H_{v,T}(z) = \frac{T}{2} K \frac{1 + z^{-1}}{1 - z^{-1}} + B.

    §6.3.5 prints ``Hv = K + B(1 − z⁻¹)/T`` for the BD case. That is the
    position wall: (6.20) follows only from ``H_{v,BD}`` above.
    """
    t = check_period(time_step)
    check_choice("sampling", sampling, SAMPLINGS)
    check_choice("method", method, METHODS)
    k = check_nonnegative("stiffness", stiffness, "N/m")
    b = check_nonnegative("damping", damping, "N·s/m")
    zi = _check_z(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        if sampling == "position":
            if method == "backward_difference":
                return k + b * (1.0 - zi) / t
            return k + (2.0 * b / t) * (1.0 - zi) / (1.0 + zi)
        return k * digital_integrator(z, t, method) + b


def virtual_wall_frequency_response(
    omega,
    stiffness,
    damping,
    time_step,
    *,
    sampling="position",
    method="backward_difference",
):
    r"""Wall response ``H(e^{jωT})`` or ``Hv(e^{jωT})`` on ω ∈ (0, π/T].

    Same walls as :func:`virtual_wall_transfer_function`, evaluated on the
    unit circle in trigonometric form. That form is exact up to the Tustin pole
    at ω = π/T, where a rational evaluation at ``z = e^{jωT}`` loses all
    digits.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``; broadcast with
        ``stiffness`` and ``damping`` (frequency first: pass
        ``omega[:, None]`` to sweep a parameter along the second axis).
    stiffness : float or array_like
        Wall stiffness ``K`` in N/m (≥ 0).
    damping : float or array_like
        Wall damping ``B`` in N·s/m (≥ 0).
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal (figs. 6.1, 6.4).
    method : {"backward_difference", "tustin"}
        Discretisation of the wall.

    Returns
    -------
    ndarray of complex
        N/m (position) or N·s/m (velocity), broadcast shape.

    Notes
    -----
    With ``θ = ωT``: ``1 − e^{−jθ} = 2j sin(θ/2) e^{−jθ/2}``,
    ``(1 − e^{−jθ})/(1 + e^{−jθ}) = j tan(θ/2)``, and
    ``T/(1 − e^{−jθ}) = T(½ − (j/2) cot(θ/2))``. At θ = π the Tustin position
    wall is ``K + j·(2B/T)·tan(π/2)``, which is huge but finite in floating point. Its
    product with ``1 − e^{−jπ}`` still has the right real part.
    """
    t = check_period(time_step)
    check_choice("sampling", sampling, SAMPLINGS)
    check_choice("method", method, METHODS)
    w = check_omega(omega, t)
    k = check_nonnegative("stiffness", stiffness, "N/m")
    b = check_nonnegative("damping", damping, "N·s/m")
    theta = sample_angle(w, t)
    if sampling == "position":
        if method == "backward_difference":
            return k + (b / t) * _one_minus_zinv(theta)
        return k + (2.0 * b / t) * 1j * np.tan(theta / 2)
    cot = 1.0 / np.tan(theta / 2)
    if method == "backward_difference":
        return k * t * (0.5 - 0.5j * cot) + b
    return k * (0.5 * t) * (-1j * cot) + b


# ----------------------------------------------- sampler model, r(jω), sums
def aliasing_sum(omega, time_step, power):
    r"""Closed form of the alias sum ``Σn 1/(ω + n ωs)^p``, ``ωs = 2π/T``.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    time_step : float
        Sampling period ``T`` in s (> 0).
    power : {1, 2}
        ``2`` for position sampling (Colgate's sum behind (6.4)), ``1`` for
        velocity sampling ((C.7)–(C.8)).

    Returns
    -------
    ndarray of float, shape of ``omega``
        ``p = 2``: ``(T/2)² / sin²(ωT/2)`` in s²;
        ``p = 1``: ``(T/2) cot(ωT/2)`` in s.

    Notes
    -----
    From the partial-fraction expansions ``π cot(πx) = Σ 1/(x + n)`` and
    ``π²/sin²(πx) = Σ 1/(x + n)²`` with ``x = ω/ωs``:

    .. math::

        \sum_{n=-\infty}^{\infty} \frac{1}{(\omega + n\omega_s)^2}
        = \frac{(T/2)^2}{\sin^2(\omega T/2)}, \qquad
        \sum_{n=-\infty}^{\infty} \frac{1}{\omega + n\omega_s}
        = \frac{T}{2}\cot\frac{\omega T}{2}\quad\text{(C.8)}.

    The first series converges absolutely. The second converges only as the
    symmetric limit ``Σ_{|n| ≤ N}``. Its terms pair into
    ``2ω/(ω² − n²ωs²)``, so the tail after ``N`` is at most
    ``2ω/(ωs²(N + ½))``. The approximate (``1/T``) sampler keeps only
    ``n = 0``: ``1/ω²`` and ``1/ω``.
    """
    t = check_period(time_step)
    w = check_omega(omega, t)
    if power not in (1, 2):
        raise ValueError(
            f"power must be 1 (velocity sampling) or 2 (position sampling); got {power!r}"
        )
    half = sample_angle(w, t) / 2
    if power == 2:
        return (0.5 * t) ** 2 / np.sin(half) ** 2
    return 0.5 * t / np.tan(half)


def rotation_scaling_factor(omega, time_step, *, sampling="position", model="accurate"):
    r"""Factor ``r(jω)`` with region of ``G*(jω)`` = ``r(jω) R1`` ((C.5)–(C.9)).

    ``R1`` is Colgate's disk of ``[m s + b + Zh]⁻¹`` over passive ``Zh``:
    centre and radius ``1/(2b)``.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal (figs. 6.1, 6.4).
    model : {"accurate", "approximate"}
        ``"accurate"``: all aliases, (6.2)/(C.3); ``"approximate"``:
        ``G* = G/T`` (§6.3.2, §6.3.5), the ``n = 0`` alias only.

    Returns
    -------
    ndarray of complex, shape of ``omega``
        Position sampling: ``r`` in s; velocity sampling: ``r'``,
        dimensionless.

    Notes
    -----
    From (6.3) and (C.4), with ``θ = ωT`` and the ZOH numerator
    ``1 − e^{−jθ}`` periodic in ``ωs``:

    .. math::

        r(j\omega) = \frac{1 - e^{-j\theta}}{T}\sum_n \frac{1}{(j(\omega + n\omega_s))^2}
                   = -\frac{1 - e^{-j\theta}}{T} S_2(\omega),\qquad
        r'(j\omega) = \frac{1 - e^{-j\theta}}{jT}\sum_n \frac{1}{\omega + n\omega_s}
                    = -j\frac{1 - e^{-j\theta}}{T} S_1(\omega),

    with ``S_p`` from :func:`aliasing_sum` (accurate) or ``1/ω^p``
    (approximate). The velocity form is (C.9).
    """
    t = check_period(time_step)
    check_choice("sampling", sampling, SAMPLINGS)
    check_choice("model", model, MODELS)
    w = check_omega(omega, t)
    q = _one_minus_zinv(sample_angle(w, t))
    power = 2 if sampling == "position" else 1
    s = aliasing_sum(w, t, power) if model == "accurate" else 1.0 / w**power
    return (-q if sampling == "position" else -1j * q) * s / t


def general_condition(
    omega, wall_response, time_step, *, sampling="position", model="accurate"
):
    r"""Minimum ``b`` from the general condition, ``b > −Re{r(jω) H(e^{jωT})}``.

    Use it for any wall response. For the damper–spring walls of ch. 6 use
    :func:`minimum_device_damping`.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    wall_response : array_like of complex
        ``H(e^{jωT})`` in N/m (position sampling) or ``Hv(e^{jωT})`` in
        N·s/m (velocity sampling), broadcastable against ``omega``.
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal (figs. 6.1, 6.4).
    model : {"accurate", "approximate"}
        Sampler model (aliasing sum, or ``1/T``).

    Returns
    -------
    ndarray of float
        Required ``b(ω)`` in N·s/m, broadcast shape. A negative value means
        any ``b = ε > 0`` suffices (§6.3.1).

    Notes
    -----
    The four branches are (6.4), (6.9), (6.13) and (6.19):

    .. math::

        b > \frac{T}{2}\frac{\mathrm{Re}\{(1-e^{-j\omega T})H\}}{1-\cos\omega T},\quad
        b > \frac{\mathrm{Re}\{(1-e^{-j\omega T})H\}}{T\omega^2},\quad
        b > \tfrac12\cot\tfrac{\omega T}{2}\,\mathrm{Re}\{j(1-e^{-j\omega T})H_v\},\quad
        b > \frac{\mathrm{Re}\{j(1-e^{-j\omega T})H_v\}}{T\omega}.

    For ``b > 0``, ``|x/(2b + x)| < 1 ⇔ Re x > −b`` with ``x = r H``. This is
    (C.10) and Colgate's small-gain test, see :func:`small_gain_satisfied`.
    """
    r = rotation_scaling_factor(omega, time_step, sampling=sampling, model=model)
    h = np.asarray(wall_response, dtype=complex)
    r = r.reshape(r.shape + (1,) * max(h.ndim - r.ndim, 0))
    return -np.real(r * h)


def eq_6_4(omega, wall_response, time_step):
    """General condition (6.4): position sampling, accurate sampler model.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    wall_response : array_like of complex
        ``H(e^{jωT})`` in N/m.
    time_step : float
        Sampling period ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``T/(2(1 − cos ωT)) Re{(1 − e^{−jωT}) H}`` in N·s/m.
    """
    return general_condition(
        omega, wall_response, time_step, sampling="position", model="accurate"
    )


def eq_6_9(omega, wall_response, time_step):
    """General condition (6.9): position sampling, approximate (``1/T``) sampler.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    wall_response : array_like of complex
        ``H(e^{jωT})`` in N/m.
    time_step : float
        Sampling period ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``Re{(1 − e^{−jωT}) H} / (T ω²)`` in N·s/m.
    """
    return general_condition(
        omega, wall_response, time_step, sampling="position", model="approximate"
    )


def eq_6_13(omega, wall_response, time_step):
    """General condition (6.13) (Theorem 7): velocity sampling, accurate sampler.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    wall_response : array_like of complex
        ``Hv(e^{jωT})`` in N·s/m.
    time_step : float
        Sampling period ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``½ cot(ωT/2) Re{j (1 − e^{−jωT}) Hv}`` in N·s/m.
    """
    return general_condition(
        omega, wall_response, time_step, sampling="velocity", model="accurate"
    )


def eq_6_19(omega, wall_response, time_step):
    """General condition (6.19): velocity sampling, approximate (``1/T``) sampler.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    wall_response : array_like of complex
        ``Hv(e^{jωT})`` in N·s/m.
    time_step : float
        Sampling period ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``Re{j (1 − e^{−jωT}) Hv} / (T ω)`` in N·s/m.
    """
    return general_condition(
        omega, wall_response, time_step, sampling="velocity", model="approximate"
    )


def minimum_device_damping(
    omega,
    stiffness,
    damping,
    time_step,
    sampling="position",
    method="backward_difference",
    model="accurate",
):
    r"""Minimum device damping ``b(ω)`` for stability against all passive operators.

    Evaluates the general condition of the case, (6.4), (6.9), (6.13) or
    (6.19), for a damper–spring wall. It does not use any printed closed form.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``. Broadcast with
        ``stiffness`` and ``damping`` (frequency first: ``omega[:, None]``
        against a row of ``K`` gives shape ``(n_omega, n_K)``).
    stiffness : float or array_like
        Wall stiffness ``K`` in N/m (≥ 0).
    damping : float or array_like
        Wall damping ``B`` in N·s/m (≥ 0).
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal (figs. 6.1, 6.4).
    method : {"backward_difference", "tustin"}
        Discretisation of the wall.
    model : {"accurate", "approximate"}
        Sampler model: alias sum in closed form, or ``1/T``.

    Returns
    -------
    ndarray of float
        Required ``b(ω)`` in N·s/m, broadcast shape; the loop is robustly
        stable iff ``b`` exceeds it at every ω. Negative values mean that any
        ``b = ε > 0`` suffices.

    Notes
    -----
    Closed forms (``θ = ωT``, ``c = KT/2 − B``), derived in the module
    docstring and checked by :func:`closed_form_checks`: position BD
    ``KT/2 − B cos θ`` (accurate) and ``sinc²(θ/2)(KT/2 − B cos θ)``
    (approximate); position Tustin ``c`` and ``sinc²(θ/2) c``; velocity BD
    ``−B cos²(θ/2)`` and ``−B sin θ/θ``; velocity Tustin ``cos²(θ/2) c``
    and ``(sin θ/θ) c``.

    Examples
    --------
    Colgate's bound (6.6) is reached at the Nyquist frequency:

    >>> import numpy as np
    >>> T = 0.005
    >>> float(minimum_device_damping(np.pi / T, 1e4, 20.0, T)[()])
    45.0
    """
    h = virtual_wall_frequency_response(
        omega, stiffness, damping, time_step, sampling=sampling, method=method
    )
    w = np.asarray(omega, dtype=float)
    r = rotation_scaling_factor(w, time_step, sampling=sampling, model=model)
    return -np.real(r * h)


def small_gain_satisfied(
    device_damping,
    omega,
    stiffness,
    damping,
    time_step,
    sampling="position",
    method="backward_difference",
    model="accurate",
):
    r"""Evaluate the small-gain test ``|r H / (2b + r H)| < 1`` literally, (C.10).

    This is an independent check on the reduction to ``b > −Re{r H}``. It is
    ill-conditioned within ~1e-3 rad of a Tustin pole (ωT → π for position,
    ωT → 0 for velocity), where ``|r H|`` swamps ``2b``.

    Parameters
    ----------
    device_damping : float
        Device damping ``b`` in N·s/m (> 0).
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        Wall stiffness ``K`` in N/m (≥ 0).
    damping : float or array_like
        Wall damping ``B`` in N·s/m (≥ 0).
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal.
    method : {"backward_difference", "tustin"}
        Discretisation of the wall.
    model : {"accurate", "approximate"}
        Sampler model.

    Returns
    -------
    ndarray of bool
        ``True`` where the small-gain inequality holds.
    """
    bd = float(device_damping)
    if not np.isfinite(bd) or bd <= 0.0:
        raise ValueError(
            f"device_damping must be finite and > 0 N·s/m; got {device_damping!r}"
        )
    h = virtual_wall_frequency_response(
        omega, stiffness, damping, time_step, sampling=sampling, method=method
    )
    x = rotation_scaling_factor(omega, time_step, sampling=sampling, model=model) * h
    return np.abs(x) < np.abs(2.0 * bd + x)


# ------------------------------------------------------------- worst cases
@dataclass(frozen=True)
class WorstCaseDamping:
    """Frequency-independent bound: ``sup`` of ``b(ω)`` over ω ∈ (0, π/T].

    Attributes
    ----------
    value : float
        The supremum in N·s/m.
    omega : float
        Where it occurs, in rad/s: ``0.0`` for the ω→0 limit, ``π/T`` at the
        Nyquist frequency, the maximiser when interior, ``π/T`` when ``b(ω)``
        is constant.
    location : str
        ``"zero_limit"`` (a limit, not attained on (0, π/T]), ``"nyquist"``,
        ``"interior"`` or ``"all"`` (``b(ω)`` is constant).
    attained : bool
        Whether some ω in (0, π/T] attains the supremum.
    bounded : bool
        Always ``True`` for the eight damper–spring cases (kept so callers
        need not assume it).
    expression : str
        The closed form of the supremum, or how it was found.
    """

    value: float
    omega: float
    location: str
    attained: bool
    bounded: bool
    expression: str


def _sign_split(c, t, positive_expr, nonpositive_value, nonpositive_expr):
    """Supremum of ``F(θ) c`` with ``F`` decreasing from 1 to ``F(π)`` on (0, π]."""
    nyq = np.pi / t
    if c > 0:
        return WorstCaseDamping(c, 0.0, "zero_limit", False, True, positive_expr)
    if c == 0:
        return WorstCaseDamping(0.0, nyq, "all", True, True, "0 (KT/2 = B)")
    return WorstCaseDamping(
        nonpositive_value, nyq, "nyquist", True, True, nonpositive_expr
    )


def _position_bd_approximate_sup(k, b, t):
    a = 0.5 * k * t

    def f(theta):
        s = np.sinc(theta / (2 * np.pi)) ** 2  # np.sinc(x) = sin(πx)/(πx)
        return s * (a - b * np.cos(theta))

    nyq = np.pi / t
    if b == 0.0:
        if a == 0.0:
            return WorstCaseDamping(0.0, nyq, "all", True, True, "0 (K = B = 0)")
        return WorstCaseDamping(a, 0.0, "zero_limit", False, True, "KT/2 (B = 0)")
    theta = np.pi * np.arange(1, _SUP_GRID + 1) / _SUP_GRID
    vals = f(theta)
    i = int(np.argmax(vals))
    candidates = [
        (a - b, 0.0, "zero_limit", False, "KT/2 − B (ω → 0 limit)"),
        (float(f(np.pi)), nyq, "nyquist", True, "(4/π²)(KT/2 + B) at ω = π/T"),
    ]
    if i < _SUP_GRID - 1:
        lo = theta[i - 1] if i > 0 else 0.5 * theta[0]
        res = minimize_scalar(
            lambda x: -f(x),
            bounds=(lo, theta[i + 1]),
            method="bounded",
            options={"xatol": 1e-13},
        )
        candidates.append(
            (
                float(-res.fun),
                float(res.x) / t,
                "interior",
                True,
                "max of sinc²(θ/2)(KT/2 − B cos θ), Brent on a 4096-point bracket",
            )
        )
    value, omega, location, attained, expr = max(candidates, key=lambda c: c[0])
    return WorstCaseDamping(value, omega, location, attained, True, expr)


def worst_case_device_damping(
    stiffness,
    damping,
    time_step,
    sampling="position",
    method="backward_difference",
    model="accurate",
):
    r"""Frequency-independent bound: ``sup`` of :func:`minimum_device_damping` on (0, π/T].

    Parameters
    ----------
    stiffness : float
        Wall stiffness ``K`` in N/m (≥ 0).
    damping : float
        Wall damping ``B`` in N·s/m (≥ 0).
    time_step : float
        Sampling period ``T`` in s (> 0).
    sampling : {"position", "velocity"}
        Sampled signal.
    method : {"backward_difference", "tustin"}
        Discretisation of the wall.
    model : {"accurate", "approximate"}
        Sampler model.

    Returns
    -------
    WorstCaseDamping
        The supremum in N·s/m, where it occurs and whether it is attained.

    Notes
    -----
    With ``c = KT/2 − B``:

    * position, BD, accurate: ``KT/2 + B`` at ω = π/T, which is Colgate's
      bound (6.6);
    * position, Tustin, accurate: ``c`` at every ω, (6.7);
    * position, BD, approximate: ``sup sinc²(θ/2)(KT/2 − B cos θ)``. The
      supremum is often at an interior ω (``tests/haptics/test_bounds.py``
      has an example), so it is found numerically.
      The thesis gives no frequency-independent form for this case;
    * position, Tustin, approximate: ``c`` (ω→0, not attained) if ``c > 0``,
      else ``4c/π²`` at π/T;
    * velocity, BD, accurate and approximate: ``0`` at π/T, so any ``b > 0``
      is stable (§6.3.4, §6.3.5);
    * velocity, Tustin, accurate and approximate: ``c`` (ω→0) if ``c > 0``,
      else ``0`` at π/T.

    For ``b > 0`` every one of these is the thesis's stated bound, or is
    implied by it (``KT/2 − B`` after (6.12), (6.17) and (6.22)). No case is
    unbounded.
    """
    k, b, t = check_scalar_wall(stiffness, damping, time_step)
    check_choice("sampling", sampling, SAMPLINGS)
    check_choice("method", method, METHODS)
    check_choice("model", model, MODELS)
    nyq = np.pi / t
    a = 0.5 * k * t
    c = a - b
    if sampling == "position" and method == "backward_difference":
        if model == "approximate":
            return _position_bd_approximate_sup(k, b, t)
        if b == 0.0:
            return WorstCaseDamping(a, nyq, "all", True, True, "KT/2 (B = 0), (6.6)")
        return WorstCaseDamping(a + b, nyq, "nyquist", True, True, "KT/2 + B, (6.6)")
    if sampling == "position":
        if model == "accurate":
            return WorstCaseDamping(c, nyq, "all", True, True, "KT/2 − B, (6.7)")
        return _sign_split(
            c,
            t,
            "KT/2 − B (ω → 0 limit)",
            4.0 * c / np.pi**2,
            "(4/π²)(KT/2 − B) at ω = π/T",
        )
    if method == "backward_difference":
        if b == 0.0:
            return WorstCaseDamping(0.0, nyq, "all", True, True, "0 (B = 0)")
        return WorstCaseDamping(
            0.0, nyq, "nyquist", True, True, "0 at ω = π/T: any b > 0"
        )
    return _sign_split(c, t, "KT/2 − B (ω → 0 limit)", 0.0, "0 at ω = π/T: any b > 0")


# ------------------------------------------------------- printed closed forms
