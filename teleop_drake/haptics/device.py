"""The haptic device plus grasping hand as the virtual wall sees it (plain numpy, §6.3).

:func:`device_state_space` is the continuous model from the wall force ``F``
to ``[x, v]``: the device ``m s + b`` with the operator's hand rigidly
grasping it (eq. (2.1)), released (``Zh = 0``), or any passive impedance
``Zh(s)``. The exact sampled loop (:mod:`teleop_drake.haptics.loop`) and the
Drake diagram (:mod:`teleop_drake.diagrams.haptic_rendering`) both use it.
"""

import math
from dataclasses import dataclass

import numpy as np

from teleop_drake.manipulator_models import (
    ManipulatorConfig,
    OperatorConfig,
    master_coefficients,
)
from teleop_drake.twoport.fourchannel import TransferFunction

__all__ = ["DeviceModel", "device_state_space"]


@dataclass
class DeviceModel:
    """Continuous device plus grasping hand, as the wall sees it.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        Input: the wall force ``F`` (N).
    C : ndarray, shape (2, n)
        Outputs ``[x (m), v (m/s)]``. For an ``OperatorConfig`` hand the state
        is ``[x, v]`` itself and ``C = I``.
    hand_force : ndarray, shape (1, n + 1)
        ``Fh = hand_force @ [state; F]`` (N), the hand's force on the handle.
    moving_mass : float
        ``m + mh`` (kg): device plus the hand's rigidly attached mass.
    static_stiffness : float
        ``lim_{s→0} s Zh(s)`` (N/m): the hand's spring ``kh`` (0 if none).
    has_spring : bool
        ``Zh`` has a pole at ``s = 0``: the hand anchors the position.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    hand_force: np.ndarray
    moving_mass: float
    static_stiffness: float
    has_spring: bool


def _check_positive(name, value, *, strict):
    v = float(value)
    if not math.isfinite(v) or v < 0 or (strict and v == 0):
        raise ValueError(
            f"{name} must be finite and {'> 0' if strict else '≥ 0'}; got {value!r}"
        )
    return v


def _passive_impedance(zh):
    """Validate a passive impedance ``Zh(s) = N/D`` with at most a mass term; return (num, den)."""
    num, den = np.asarray(zh.num, float), np.asarray(zh.den, float)
    num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
    den = np.trim_zeros(den, "f")
    if num.size - den.size > 1:
        raise ValueError(
            "operator Zh(s) may be improper by at most one degree (a mass term)"
        )
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    if np.any(poles.real > 1e-9 * scale):
        raise ValueError(
            f"operator Zh(s) must have no poles with Re > 0 (passive); got {poles}"
        )
    if np.sum(np.abs(poles) <= 1e-12 * scale) > 1:
        raise ValueError(
            "operator Zh(s) may have at most a simple pole at s = 0 (passive)"
        )
    omega = np.logspace(-3, 7, 401)
    values = np.polyval(num, 1j * omega) / np.polyval(den, 1j * omega)
    finite = np.isfinite(values)
    if np.any(values[finite].real < -1e-9 * np.maximum(1.0, np.abs(values[finite]))):
        raise ValueError(
            "operator Zh(jω) must have Re ≥ 0 at all ω (passive); it is not"
        )
    if num.size == den.size + 1 and num[0] / den[0] < 0:
        raise ValueError("operator Zh(s) must have a non-negative mass term (passive)")
    return num, den


def device_state_space(device_mass, device_damping, operator=None):
    """The continuous device (+ hand) from the wall force ``F`` to ``[x, v]``.

    Parameters
    ----------
    device_mass : float
        ``m`` (kg, > 0).
    device_damping : float
        ``b`` (N·s/m, ≥ 0).
    operator : OperatorConfig, TransferFunction or None
        The grasping hand: ``OperatorConfig`` (``Zh = mh s + bh + kh/s``),
        a passive impedance ``Zh(s)`` improper by at most one degree, or
        ``None`` (released, ``Zh = 0``).

    Returns
    -------
    DeviceModel
        For ``None`` / ``OperatorConfig``, these are the matrices of
        :func:`~teleop_drake.manipulator_models.master_coefficients` (input
        ``um``), which the Drake master plant and hand force sensor wrap.
        For a transfer function ``Zh = N/D``, they are the controllable
        canonical realisation of ``x = D/(s P) F`` and ``v = D/P F``, with
        ``P = D (m s + b) + N``. When ``D(0) = 0``, the common factor ``s`` is
        cancelled.

    Raises
    ------
    ValueError
        Non-physical device parameters or a non-passive ``Zh``.
    TypeError
        ``operator`` of another type.
    """
    m = _check_positive("device_mass", device_mass, strict=True)
    b = _check_positive("device_damping", device_damping, strict=False)
    if operator is None or isinstance(operator, OperatorConfig):
        A, B, hand_force = master_coefficients(ManipulatorConfig(m, b), operator)
        holding = operator is not None and operator.holding
        mh = float(operator.mass) if holding else 0.0
        kh = float(operator.stiffness) if holding else 0.0
        return DeviceModel(
            A,
            B[:, :1].copy(),
            np.eye(2),
            hand_force[:3].reshape(1, 3),
            m + mh,
            kh,
            kh > 0,
        )
    if not isinstance(operator, TransferFunction):
        raise TypeError(
            "operator must be OperatorConfig, a TransferFunction impedance or None; "
            f"got {type(operator).__name__}"
        )
    num, den = _passive_impedance(operator)
    mh = num[0] / den[0] if num.size == den.size + 1 else 0.0
    P = np.polyadd(np.polymul(den, [m, b]), num)
    spring = abs(den[-1]) <= 1e-14 * np.max(np.abs(den))
    if spring:
        d1 = den[:-1]
        kh = float(np.polyval(num, 0.0) / np.polyval(d1, 0.0))
        nx, px = d1, P
    else:
        kh = 0.0
        nx, px = den, np.polymul(P, [1.0, 0.0])
    nv = np.polymul(nx, [1.0, 0.0])
    n = px.size - 1
    if nv.size > n:
        raise ValueError(
            "device admittance must be strictly proper (a positive moving mass)"
        )
    # controllable canonical form of 1/px: z = [q, q', …, q^(n−1)], px(s) q = F
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1] = -px[:0:-1] / px[0]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0 / px[0]
    C = np.zeros((2, n))
    C[0, : nx.size] = nx[::-1]
    C[1, : nv.size] = nv[::-1]
    cv = C[1:2]
    hand = np.hstack([m * cv @ A + b * cv, m * cv @ B - 1.0])
    return DeviceModel(A, B, C, hand, m + mh, kh, bool(spring))
