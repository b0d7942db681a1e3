"""The sampled virtual wall of haptic rendering, as numbers (thesis §6.3, figs. 6.1 and 6.4).

The computer samples the device's position (fig. 6.1) or velocity (fig. 6.4)
every ``T`` seconds, evaluates a spring–damper virtual environment ``H(z)``
realised by the backward difference (BD) or the Tustin rule, and a
zero-order hold (ZOH) applies the force until the next sample. With the
sampled signal ``y_k`` (position ``x_k`` or velocity ``v_k``) the wall force
on the device is ``F = −H(z) y``:

=========  =========  ==================================  =======  ====  ==========  ===============
sampling   method     ``H(z)`` (thesis eq.)               ``a``    ``b``  ``c``       ``d``
=========  =========  ==================================  =======  ====  ==========  ===============
position   BD         ``K + B (1 − z⁻¹)/T``        (6.5)  0        1     ``B/T``     ``−(K+B/T)``
position   Tustin     ``K + (2B/T)(1 − z⁻¹)/(1 + z⁻¹)``    −1       1     ``4B/T``    ``−(K+2B/T)``
                      (6.7)
velocity   BD         ``K T/(1 − z⁻¹) + B``       (6.14)  1        T     ``−K``      ``−(KT+B)``
velocity   Tustin     ``(T/2) K (1 + z⁻¹)/(1 − z⁻¹) + B``  1        T     ``−K``      ``−(KT/2+B)``
                      (6.16)
=========  =========  ==================================  =======  ====  ==========  ===============

Each row is the minimal (first-order) realisation ``w_{k+1} = a w_k + b y_k``,
``F_k = c w_k + d y_k`` of ``−H(z)`` (:func:`wall_difference_equation`). What
the wall state ``w_k`` means:

* position, BD: ``w_k = x_{k−1}``, so ``F_k = −(K x_k + B (x_k − x_{k−1})/T)``.
* position, Tustin: ``F_k = −(K x_k + B d_k)`` with the Tustin derivative
  ``d_k = −d_{k−1} + (2/T)(x_k − x_{k−1})``; here ``d_k = (2/T)(x_k − 2 w_k)``
  and ``w_{k+1} = x_k − w_k``. This realisation has its pole at ``z = −1``, on the
  unit circle. With ``B = 0`` that mode is unobservable: the wall is the gain ``K``.
* velocity, BD (6.14): the spring acts on the BD-integrated velocity
  ``x̂_k = x̂_{k−1} + T v_k``, ``F_k = −(K x̂_k + B v_k)``; ``w_k = x̂_{k−1}``.
* velocity, Tustin (6.16): the spring acts on the trapezoidal integral
  ``x̂_k = x̂_{k−1} + (T/2)(v_k + v_{k−1})``; ``w_k = x̂_{k−1} + (T/2) v_{k−1}``, so
  ``x̂_k = w_k + (T/2) v_k``. Both velocity walls have a pole at ``z = 1``, the integrator.

§6.3.5 writes the velocity-sampled BD wall once as ``K + B (1 − z⁻¹)/T``
(before (6.20)). That is the position form and a slip: the accurate analysis
(6.14) and the text define ``Hv = H · I`` with a digital integrator ``I``
(eq. (C.2)). This module follows (6.14) and (6.16).

Plain numpy; the Drake block is
:func:`~teleop_drake.systems.sampling.MakeVirtualWall`.
"""

from dataclasses import dataclass

import numpy as np

from teleop_drake.validation import check_real

__all__ = [
    "METHODS",
    "SAMPLINGS",
    "VirtualWallConfig",
    "check_virtual_wall",
    "virtual_wall_response",
    "wall_coefficients",
    "wall_difference_equation",
    "wall_initial_state",
]

SAMPLINGS = ("position", "velocity")
METHODS = ("backward_difference", "tustin")


@dataclass
class VirtualWallConfig:
    """A sampled spring–damper virtual environment (thesis §6.3).

    Defaults are the thesis's fig. 6.6 values: ``K = 10⁴ N/m``, ``T = 5 ms``,
    with ``B = 20 N·s/m`` from figs. 6.2(a), 6.3(a) and 6.5(a).

    Attributes
    ----------
    stiffness : float
        Virtual spring ``K`` (N/m), finite and ≥ 0.
    damping : float
        Virtual damper ``B`` (N·s/m), finite. Negative values are allowed;
        the thesis assumes ``B > 0``.
    time_step : float
        Sample period ``T`` (s), finite and > 0.
    sampling : str
        ``"position"`` (fig. 6.1) or ``"velocity"`` (fig. 6.4).
    method : str
        ``"backward_difference"`` or ``"tustin"``.
    """

    stiffness: float = 1.0e4
    damping: float = 20.0
    time_step: float = 5.0e-3
    sampling: str = "position"
    method: str = "backward_difference"


def check_virtual_wall(params):
    """Validate ``params`` and return ``(K, B, T, sampling, method)``.

    Parameters
    ----------
    params : VirtualWallConfig

    Returns
    -------
    tuple
        ``K`` (N/m), ``B`` (N·s/m), ``T`` (s) as floats, then ``sampling`` and ``method``.

    Raises
    ------
    ValueError
        Names the offending field and its accepted range.
    """
    K = check_real("stiffness", params.stiffness, low=0.0, unit="N/m")
    B = check_real("damping", params.damping, unit="N·s/m")
    T = check_real("time_step", params.time_step, low=0.0, strict=True, unit="s")
    if params.sampling not in SAMPLINGS:
        raise ValueError(
            f"sampling must be one of {SAMPLINGS}; got {params.sampling!r}"
        )
    if params.method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {params.method!r}")
    return K, B, T, params.sampling, params.method


def wall_difference_equation(params):
    """The wall's first-order difference equation (module table).

    Parameters
    ----------
    params : VirtualWallConfig

    Returns
    -------
    (a, b, c, d) : floats
        ``w_{k+1} = a w_k + b y_k`` and ``F_k = c w_k + d y_k``, with ``y_k`` the
        sampled position (m) or velocity (m/s), and ``F_k`` the force on the
        device (N) held over ``[t_k, t_{k+1})``.
    """
    return wall_coefficients(*check_virtual_wall(params))


def wall_coefficients(stiffness, damping, time_step, sampling, method):
    """:func:`wall_difference_equation` of unvalidated, broadcastable parameters.

    Parameters
    ----------
    stiffness, damping, time_step : float or ndarray
        ``K`` (N/m), ``B`` (N·s/m), ``T`` (s), already checked (a batch of walls
        broadcasts elementwise).
    sampling : {"position", "velocity"}
    method : {"backward_difference", "tustin"}

    Returns
    -------
    (a, b, c, d)
        As in :func:`wall_difference_equation`; floats for float arguments.
    """
    K, B, T = stiffness, damping, time_step
    if sampling == "position":
        if method == "backward_difference":
            return 0.0, 1.0, B / T, -(K + B / T)
        return -1.0, 1.0, 4.0 * B / T, -(K + 2.0 * B / T)
    if method == "backward_difference":
        return 1.0, T, -K, -(K * T + B)
    return 1.0, T, -K, -(K * T / 2.0 + B)


def virtual_wall_response(params, z):
    """``H(z) = −F(z)/Y(z)`` of the realisation (the thesis's ``H`` or ``Hv``).

    Parameters
    ----------
    params : VirtualWallConfig
    z : array_like of complex
        Points of the z-plane, any shape, away from the wall's pole.

    Returns
    -------
    ndarray of complex
        Same shape as ``z``: N/m (position sampling) or N·s/m (velocity sampling).
    """
    a, b, c, d = wall_difference_equation(params)
    z = np.asarray(z, dtype=complex)
    return -(c * b / (z - a) + d)


def wall_initial_state(params, position, velocity):
    """The wall state ``w_0`` consistent with the device's initial state.

    The wall's estimate at the first sample then equals the true value. For
    position sampling, the difference ``D(x)_0 = v_0``, as if the device had
    been moving steadily before ``t = 0``. For velocity sampling, the
    integrated position ``x̂_0 = x_0``, so the wall surface is at ``x = 0``.

    Parameters
    ----------
    params : VirtualWallConfig
    position, velocity : float
        Device ``x_0`` (m) and ``v_0`` (m/s) at ``t = 0``.

    Returns
    -------
    float
        ``w_0``: BD ``x_0 − T v_0`` (both samplings); position-Tustin
        ``(x_0 − T v_0 / 2)/2``; velocity-Tustin ``x_0 − T v_0 / 2`` (m).
    """
    _, _, T, sampling, method = check_virtual_wall(params)
    x0 = check_real("position", position, unit="m")
    v0 = check_real("velocity", velocity, unit="m/s")
    if method == "backward_difference":
        return x0 - T * v0
    if sampling == "position":
        return 0.5 * (x0 - 0.5 * T * v0)
    return x0 - 0.5 * T * v0
