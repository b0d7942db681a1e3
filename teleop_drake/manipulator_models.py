"""1-DOF manipulator and hand parameters and their linear models (plain numpy).

The master and slave of eqs. (2.3)–(2.4) with the Twin-Pantograph values of
eq. (5.24), the operator's hand ``Zh = mh s + bh + kh/s`` of eq. (2.1), and the
state-space coefficients that :mod:`teleop_drake.systems.manipulators` wraps
as Drake ``LinearSystem``s and :mod:`teleop_drake.haptics` discretises.
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ManipulatorConfig",
    "OperatorConfig",
    "master_coefficients",
    "slave_coefficients",
]


@dataclass
class ManipulatorConfig:
    """A 1-DOF mass–damper, ``Z = m s + b``.

    Attributes
    ----------
    mass : float
        kg (> 0). Twin-Pantograph master 0.28, slave 0.29 (eq. (5.24)).
    damping : float
        N·s/m (≥ 0). Master 0.27, slave 0.38 (eq. (5.24)).
    """

    mass: float = 0.28
    damping: float = 0.27


@dataclass
class OperatorConfig:
    """The operator's hand, ``Zh = mh s + bh + kh/s`` about an intended position (eq. (2.1)).

    The hand force on the handle is
    ``Fh = F_ext - mh a - bh (v - v_ref) - kh (x - x_ref)``: a passive
    impedance about the operator's intended trajectory ``x_ref(t)`` ("intent
    mode"), plus an exogenous force ``F_ext``; together they are the
    exogenous ``F*h = F_ext + bh v_ref + kh x_ref`` of eq. (2.1).

    Attributes
    ----------
    mass : float
        kg (≥ 0); hand/arm apparent mass, typically 0.1–2 kg.
    damping : float
        N·s/m (≥ 0); typically 1–20 N·s/m.
    stiffness : float
        N/m (≥ 0); typically 10–1000 N/m (Tsuji et al., Hogan; thesis §4.3.1).
    holding : bool
        ``False``: the device is released, ``Fh = 0`` and the hand is decoupled.
    """

    mass: float = 0.5
    damping: float = 5.0
    stiffness: float = 200.0
    holding: bool = True


def _check(name, value, *, positive=False):
    v = float(value)
    if not np.isfinite(v) or v < 0 or (positive and v == 0):
        rng = "> 0" if positive else "≥ 0"
        raise ValueError(f"{name} must be finite and {rng}; got {value!r}")
    return v


def master_coefficients(master, operator=None):
    """State-space coefficients of the master grasped by the hand, eqs. (2.1), (2.3).

    Parameters
    ----------
    master : ManipulatorConfig
    operator : OperatorConfig or None
        ``None`` or ``holding=False``: the free master, ``Fh = 0``.

    Returns
    -------
    A : ndarray, shape (2, 2)
        State ``[x (m), v (m/s)]``; ``M = mm + mh`` moves.
    B : ndarray, shape (2, 4)
        Input ``[um, x_ref, v_ref, F_ext]`` (N, m, m/s, N).
    hand_force : ndarray, shape (6,)
        ``Fh = hand_force @ [x, v, um, x_ref, v_ref, F_ext]`` (N), the hand's
        force on the handle (``mm a + bm v - um``).
    """
    mm = _check("master.mass", master.mass, positive=True)
    bm = _check("master.damping", master.damping)
    if operator is None or not operator.holding:
        mh = bh = kh = 0.0
        gain = 0.0  # a released device: the hand exerts no force
    else:
        mh = _check("operator.mass", operator.mass)
        bh = _check("operator.damping", operator.damping)
        kh = _check("operator.stiffness", operator.stiffness)
        gain = 1.0
    M = mm + mh
    A = np.array([[0.0, 1.0], [-kh / M, -(bh + bm) / M]])
    B = np.array([[0.0, 0.0, 0.0, 0.0], [1 / M, kh / M, bh / M, gain / M]])
    c_fh = mm * A[1] + np.array([0.0, bm])
    d_fh = mm * B[1] + np.array([-1.0, 0.0, 0.0, 0.0])
    return A, B, np.concatenate([c_fh, d_fh])


def slave_coefficients(slave):
    """State-space coefficients of the slave, ``ms a = us + f_env - bs v`` (eq. (2.4)).

    Parameters
    ----------
    slave : ManipulatorConfig

    Returns
    -------
    A : ndarray, shape (2, 2)
        State ``[x (m), v (m/s)]``.
    B : ndarray, shape (2, 2)
        Input ``[us, f_env]`` (N).
    """
    ms = _check("slave.mass", slave.mass, positive=True)
    bs = _check("slave.damping", slave.damping)
    A = np.array([[0.0, 1.0], [0.0, -bs / ms]])
    B = np.array([[0.0, 0.0], [1 / ms, 1 / ms]])
    return A, B
