"""Transparency measures of an MSN (thesis §2.4, eqs. (2.15)–(2.21))."""

import numpy as np

from .network import check_two_port
from .stability import input_impedance

__all__ = ["transparency_ratio", "z_width", "zin_max", "zin_min"]


def zin_min(tp):
    """Free-motion transmitted impedance ``Zin|Ze=0 = h11``, eq. (2.20). Shape (n_freq,)."""
    check_two_port(tp)
    return tp.h[:, 0, 0].copy()


def zin_max(tp):
    """Rigid-contact transmitted impedance ``Zin|Ze→∞ = h11 - h12 h21 / h22`` (N·s/m).

    ``inf`` where ``h22 = 0`` (e.g. the transparency-optimised law).
    """
    check_two_port(tp)
    return input_impedance(tp, np.full(tp.n_freq, np.inf))


def z_width(tp):
    """Dynamic range of transmitted impedance, eq. (2.21): ``-h12 h21 / h22``.

    ``inf`` where ``h22 = 0``.
    """
    check_two_port(tp)
    h = tp.h
    h22 = h[:, 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(
            h22 != 0, -h[:, 0, 1] * h[:, 1, 0] / np.where(h22 != 0, h22, 1), np.inf
        )


def transparency_ratio(tp, z_e):
    """Transparency transfer function ``Gt = Zin / Ze`` (§2.4, [52]); 1 is ideal.

    Parameters
    ----------
    z_e : array_like of complex, shape (n_freq, ...) or scalar
        Environment impedance in N·s/m (non-zero), frequency first.
    """
    z = np.asarray(z_e, dtype=complex)
    if np.any(z == 0) or not np.all(np.isfinite(z)):
        raise ValueError("z_e must be finite and non-zero for Zin/Ze")
    zin = input_impedance(tp, z)
    return zin / z
