"""One-port terminations: impedances and reflection coefficients.

Eq. (2.12): ``Γ = (Z - b) / (Z + b)`` with wave impedance ``b > 0`` (N·s/m).
"""

import numpy as np

from .network import check_omega, check_wave_impedance

__all__ = ["impedance_from_reflection", "mass_damper_spring", "reflection"]


def reflection(z, wave_impedance=1.0):
    """Reflection coefficient of an impedance, eq. (2.12).

    Parameters
    ----------
    z : array_like of complex
        Impedance(s) in N·s/m, any shape. ``inf`` maps to ``Γ = 1``.
    wave_impedance : float
        ``b > 0`` in N·s/m.

    Returns
    -------
    ndarray of complex, the shape of ``z``.
    """
    b = check_wave_impedance(wave_impedance)
    z = np.asarray(z, dtype=complex)
    finite = np.isfinite(z)
    if finite.all():
        out = z - b
        out /= z + b
        return out
    out = np.ones(z.shape, dtype=complex)
    zf = z[finite]
    out[finite] = (zf - b) / (zf + b)
    return out


def impedance_from_reflection(gamma, wave_impedance=1.0):
    """Impedance from a reflection coefficient, eq. (3.10): ``Z = b (1 + Γ)/(1 - Γ)``.

    Parameters
    ----------
    gamma : array_like of complex
        Reflection coefficient(s), any shape; ``Γ = 1`` (open circuit) gives ``inf``.
    wave_impedance : float
        ``b > 0`` in N·s/m.
    """
    b = check_wave_impedance(wave_impedance)
    g = np.asarray(gamma, dtype=complex)
    out = np.full(g.shape, np.inf, dtype=complex)
    ok = g != 1
    out[ok] = b * (1 + g[ok]) / (1 - g[ok])
    return out


def mass_damper_spring(omega, mass=0.0, damping=0.0, stiffness=0.0):
    """Impedance ``Z(jω) = M jω + B + K/(jω)`` of a mass–damper–spring (Remark 3, §3.4.1).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s, > 0.
    mass : float or array_like
        ``M`` in kg.
    damping : float or array_like
        ``B`` in N·s/m (negative values describe active environments).
    stiffness : float or array_like
        ``K`` in N/m.

    Returns
    -------
    ndarray of complex, shape ``(n_freq,) + broadcast(mass, damping, stiffness).shape``
        Frequency first, so it feeds :func:`robust_stability_parameter` directly.
    """
    w = check_omega(omega)
    m, bd, k = np.broadcast_arrays(
        np.asarray(mass, float),
        np.asarray(damping, float),
        np.asarray(stiffness, float),
    )
    for name, v in (("mass", m), ("damping", bd), ("stiffness", k)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite")
    wj = (1j * w).reshape((-1,) + (1,) * m.ndim)
    return m * wj + bd + k / wj
