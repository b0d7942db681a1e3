"""Delay in the wave domain (ch. 5): λD, delay-robust TOC Zin, Anderson–Spong benchmark.

Closed forms of thesis §5.5–§5.6:

* the performance delay factor, eq. (5.18),
  ``λD = (1 - e^{-2jωTd}) / (1 + e^{-2jωTd}) = tanh(jωTd) = j tan(ωTd)``;
* the impedance transmitted by the delay-robust TOC (5.9) + (5.14), which
  rotates the environment reflection coefficient, ``Γin = Γe e^{-2sTd}``
  (5.17), i.e. ``Zin = (b Ze + b² λD) / (Ze λD + b)`` (5.18);
* the wave-variable controller of Anderson and Spong [8] used as the
  benchmark of §5.6, eqs. (5.26)–(5.28), as a one-port closed form and as a
  two-port built from its port equations.

Benchmark equations (§5.6, n² = b; forces in N, velocities in m/s)::

    master:   Mm s Vh = Fh - Fmd - Bm Vh                      (um = -(Fmd + Bm Vh))
    slave:    Ms s Ve = Fs - α Fe - Bs2 Ve - Fe               (us = Fs - α Fe - Bs2 Ve)
    coordinating force:  Fs = (Bs1 + Ks/s)(Vsd - Ve)
    channel (5.26):      Fmd = e^{-sTd} Fs + b (Vh - e^{-sTd} Vsd)
                         Vsd = e^{-sTd} Vh + (e^{-sTd} Fmd - Fs) / b

§5.6 prints ``Fs = Ks/s (Vh - Vsd) + Bs1 (Vh - Vsd)``; the slave cannot use
the undelayed master velocity ``Vh``, and only ``Vsd - Ve`` (the slave's
tracking error) reproduces the printed (5.27) and (5.29), so that reading is
used. Eliminating ``Fs``, ``Vsd`` and ``Fmd`` gives (5.27) with

    ``Z1 = Fs / Vsd = (Ms s + Bs2 + (1 + α) Ze) || (Bs1 + Ks/s)``,

where ``a || c = a c / (a + c)``: the slave and its environment in series,
in parallel with the coordinating PD. This is the grouping (5.29) implies
(``Zin,max = Mm s + Bm + Bs1 + Ks/s`` at ``Td = 0``); the printed (5.28)
"Ms s + Bs2 + Ze(1 + α) || Bs1 + Ks/s" has no brackets, and reading ``||``
as binding tighter than ``+`` contradicts (5.29).
"""

import numpy as np

from .network import TwoPort, check_omega, check_wave_impedance

__all__ = [
    "delay_robust_input_impedance",
    "performance_delay_factor",
    "wave_variable_input_impedance",
    "wave_variable_network",
]


def _check_delay(delay):
    td = float(delay)
    if not np.isfinite(td) or td < 0:
        raise ValueError(f"delay must be a finite time ≥ 0 s; got {delay!r}")
    return td


def _check_real(name, value, nonnegative=False):
    v = float(value)
    if not np.isfinite(v) or (nonnegative and v < 0):
        bound = "finite and ≥ 0" if nonnegative else "finite"
        raise ValueError(f"{name} must be {bound}; got {value!r}")
    return v


def _frequency_first(values, n_freq, name):
    v = np.asarray(values, dtype=complex)
    if v.ndim == 0:
        return np.broadcast_to(v, (n_freq,)).copy()
    if v.shape[0] != n_freq:
        raise ValueError(
            f"{name} must have the frequency axis first: shape (n_freq={n_freq}, ...); "
            f"got {v.shape}"
        )
    return v


def _expand(per_freq, target):
    return per_freq.reshape(per_freq.shape + (1,) * (target.ndim - 1))


def performance_delay_factor(omega, delay):
    """Performance delay factor λD(Td, ω), eq. (5.18).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s (> 0).
    delay : float
        One-way communication delay ``Td`` in s (≥ 0).

    Returns
    -------
    ndarray of complex, shape (n_freq,)
        ``λD = (1 - e^{-2jωTd}) / (1 + e^{-2jωTd})``, dimensionless (the
        thesis takes ``b = 1``; in N·s/m it is ``b λD``).

    Notes
    -----
    .. math:: \\lambda_D = \\tanh(j\\omega T_d) = j\\tan(\\omega T_d),

    evaluated in this form (exact, no cancellation at small ``ωTd``). It is
    purely imaginary, zero at ``ωTd = kπ`` and infinite at
    ``ωTd = π/2 + kπ``. The first-order Padé approximation of the
    round-trip delay ``e^{-2sTd} ≈ (1 - sTd)/(1 + sTd)`` turns it into
    ``sTd`` exactly, eq. (5.21).
    """
    w = check_omega(omega)
    td = _check_delay(delay)
    return 1j * np.tan(w * td)


def delay_robust_input_impedance(omega, z_e, delay, wave_impedance=1.0):
    """Impedance transmitted by the delay-robust TOC (5.9) + (5.14), eq. (5.18).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s (> 0).
    z_e : array_like of complex, shape (n_freq, ...) or scalar
        Environment impedance in N·s/m, frequency first; ``inf`` (rigid
        contact) is allowed.
    delay : float
        One-way delay ``Td`` in s.
    wave_impedance : float
        ``b > 0`` in N·s/m.

    Returns
    -------
    ndarray of complex, the shape of ``z_e`` broadcast to ``(n_freq, ...)``
        ``Zin = (b Ze + b² λD) / (Ze λD + b)`` in N·s/m; ``Ze = 0`` gives
        ``Zin,min = b λD`` and ``Ze = ∞`` gives ``Zin,max = b / λD``, eq. (5.20).

    Notes
    -----
    Eq. (5.17), ``Γin = Γe e^{-2sTd}``, mapped through ``Γ = (Z - b)/(Z + b)``
    (2.12); it does not depend on the controller or the manipulators.
    """
    b = check_wave_impedance(wave_impedance)
    lam = performance_delay_factor(omega, delay)
    z = _frequency_first(z_e, lam.size, "z_e")
    lam = _expand(lam, z)
    inf = ~np.isfinite(z)
    zf = np.where(inf, 0.0, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        finite = (b * zf + b * b * lam) / (zf * lam + b)
        at_inf = b / lam
    return np.where(inf, at_inf, finite)


def _benchmark_blocks(
    omega,
    master_mass,
    master_damping,
    slave_mass,
    slave_damping,
    coordinating_damping,
    coordinating_stiffness,
    alpha,
    delay,
):
    w = check_omega(omega)
    mm = _check_real("master_mass", master_mass, nonnegative=True)
    bm = _check_real("master_damping", master_damping)
    ms = _check_real("slave_mass", slave_mass, nonnegative=True)
    bs2 = _check_real("slave_damping", slave_damping)
    bs1 = _check_real("coordinating_damping", coordinating_damping)
    ks = _check_real("coordinating_stiffness", coordinating_stiffness)
    a = _check_real("alpha", alpha)
    td = _check_delay(delay)
    s = 1j * w
    coordinating = bs1 + ks / s
    if np.any(coordinating == 0):
        raise ValueError("the coordinating controller Bs1 + Ks/s vanishes on omega")
    return w, mm * s + bm, ms * s + bs2, coordinating, a, np.exp(-s * td)


def wave_variable_input_impedance(
    omega,
    z_e,
    *,
    master_mass,
    master_damping,
    slave_mass,
    slave_damping,
    coordinating_damping,
    coordinating_stiffness,
    alpha,
    delay,
    wave_impedance=1.0,
):
    """Impedance transmitted by the Anderson–Spong wave-variable controller, eqs. (5.27)–(5.28).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s (> 0).
    z_e : array_like of complex, shape (n_freq, ...) or scalar
        Environment impedance in N·s/m, frequency first; ``inf`` allowed.
    master_mass : float
        ``Mm`` in kg.
    master_damping : float
        ``Bm`` in N·s/m, the master damping term of (5.27) (``um = -(Fmd + Bm Vh)``).
    slave_mass : float
        ``Ms`` in kg.
    slave_damping : float
        ``Bs2`` in N·s/m (``us = Fs - α Fe - Bs2 Ve``).
    coordinating_damping : float
        ``Bs1`` in N·s/m of the coordinating force ``Fs = (Bs1 + Ks/s)(Vsd - Ve)``.
    coordinating_stiffness : float
        ``Ks`` in N/m.
    alpha : float
        Dimensionless slave force-feedback gain α; the slave feels ``(1 + α) Fe``.
    delay : float
        One-way delay ``Td`` in s (≥ 0).
    wave_impedance : float
        Wave impedance ``n² = b > 0`` in N·s/m of (5.26); the thesis takes ``n = 1``.

    Returns
    -------
    ndarray of complex, the shape of ``z_e`` broadcast to ``(n_freq, ...)``
        ``Zin`` in N·s/m.

    Notes
    -----
    .. math::

        Z_{in} = M_m s + B_m + b\\,\\frac{Z_1 + b + e^{-2sT_d}(Z_1 - b)}
                                     {Z_1 + b - e^{-2sT_d}(Z_1 - b)},\\qquad
        Z_1 = (M_s s + B_{s2} + (1 + \\alpha) Z_e) \\parallel (B_{s1} + K_s/s)

    (module docstring: the grouping of ``Z1`` and the reading of ``Fs``).
    The delay line maps the reflection coefficient of ``Z1`` to
    ``e^{-2sTd} (Z1 - b)/(Z1 + b)`` at the master. For ``α ≠ -1``,
    ``Zin,min`` (``Ze = 0``) and ``Zin,max`` (``Ze = ∞``) do not depend on α.
    """
    b = check_wave_impedance(wave_impedance)
    w, zmaster, zslave, coordinating, a, e = _benchmark_blocks(
        omega,
        master_mass,
        master_damping,
        slave_mass,
        slave_damping,
        coordinating_damping,
        coordinating_stiffness,
        alpha,
        delay,
    )
    z = _frequency_first(z_e, w.size, "z_e")
    zmaster, zslave, coordinating, e2 = (
        _expand(x, z) for x in (zmaster, zslave, coordinating, e**2)
    )
    inf = ~np.isfinite(z)
    zf = np.where(inf, 0.0, z)
    series = zslave + (1 + a) * zf
    with np.errstate(divide="ignore", invalid="ignore"):
        z1 = series * coordinating / (series + coordinating)
    # Ze = ∞: the slave is blocked (Ve = 0), Z1 is the coordinating PD alone
    # (for α = -1 the environment force is cancelled and Ze drops out).
    z1_blocked = (
        coordinating if a != -1 else zslave * coordinating / (zslave + coordinating)
    )
    z1 = np.where(inf, z1_blocked, z1)
    with np.errstate(divide="ignore", invalid="ignore"):
        zmd = b * (z1 + b + e2 * (z1 - b)) / (z1 + b - e2 * (z1 - b))
    return zmaster + zmd


def wave_variable_network(
    omega,
    *,
    master_mass,
    master_damping,
    slave_mass,
    slave_damping,
    coordinating_damping,
    coordinating_stiffness,
    alpha,
    delay,
    wave_impedance=1.0,
):
    """Hybrid two-port of the Anderson–Spong teleoperator, from its port equations (§5.6).

    Solves, per frequency, the five linear equations of the module docstring
    (master, channel (5.26) ×2, coordinating force, slave) for
    ``(Fh, Fmd, Vsd, Fs, Ve)`` given ``(Vh, Fe)``, which gives the hybrid
    matrix ``[Fh; -Ve] = H [Vh; Fe]`` (2.7) without using (5.27).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s (> 0).
    master_mass, master_damping, slave_mass, slave_damping : float
        ``Mm`` (kg), ``Bm`` (N·s/m), ``Ms`` (kg), ``Bs2`` (N·s/m), as in
        :func:`wave_variable_input_impedance`.
    coordinating_damping, coordinating_stiffness : float
        ``Bs1`` (N·s/m) and ``Ks`` (N/m) of ``Fs = (Bs1 + Ks/s)(Vsd - Ve)``.
    alpha : float
        Slave force-feedback gain α (dimensionless).
    delay : float
        One-way delay ``Td`` in s (≥ 0).
    wave_impedance : float
        ``n² = b > 0`` in N·s/m, used both in (5.26) and for the scattering
        representation of the returned network.

    Returns
    -------
    TwoPort
        ``input_impedance(tp, Ze)`` equals :func:`wave_variable_input_impedance`.
    """
    b = check_wave_impedance(wave_impedance)
    w, zmaster, zslave, coordinating, a, e = _benchmark_blocks(
        omega,
        master_mass,
        master_damping,
        slave_mass,
        slave_damping,
        coordinating_damping,
        coordinating_stiffness,
        alpha,
        delay,
    )
    n = w.size
    # unknowns x = (Fh, Fmd, Vsd, Fs, Ve); right-hand sides for (Vh, Fe)
    m = np.zeros((n, 5, 5), dtype=complex)
    rhs = np.zeros((n, 5, 2), dtype=complex)
    m[:, 0, 0], m[:, 0, 1] = 1.0, -1.0  # Fh - Fmd = (Mm s + Bm) Vh
    rhs[:, 0, 0] = zmaster
    m[:, 1, 1], m[:, 1, 2], m[:, 1, 3] = 1.0, b * e, -e  # Fmd + b E Vsd - E Fs = b Vh
    rhs[:, 1, 0] = b
    m[:, 2, 1], m[:, 2, 2], m[:, 2, 3] = -e, b, 1.0  # b Vsd - E Fmd + Fs = b E Vh
    rhs[:, 2, 0] = b * e
    m[:, 3, 2], m[:, 3, 3], m[:, 3, 4] = (
        -coordinating,
        1.0,
        coordinating,
    )  # Fs = C (Vsd - Ve)
    m[:, 4, 3], m[:, 4, 4] = 1.0, -zslave  # Fs - (Ms s + Bs2) Ve = (1 + α) Fe
    rhs[:, 4, 1] = 1 + a
    x = np.linalg.solve(m, rhs)
    h = np.empty((n, 2, 2), dtype=complex)
    h[:, 0, :] = x[:, 0, :]
    h[:, 1, :] = -x[:, 4, :]
    return TwoPort.from_hybrid(w, h, b)
