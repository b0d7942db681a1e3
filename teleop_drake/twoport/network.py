"""Two-port master–slave networks (MSN) over a frequency grid.

One canonical matrix per network, as in scikit-rf: the hybrid matrix ``h`` of
shape ``(n_freq, 2, 2)``, frequency first. The scattering and impedance
matrices are derived from it by free functions that broadcast over the leading
axis (no frequency loops).

Conventions (thesis ch. 2):

* hybrid, eq. (2.7): ``[Fh; -Ve] = H [Vh; Fe]``;
* impedance, eq. (2.5): ``[Fh; Fe] = Z [Vh; -Ve]``;
* waves, eqs. (2.8)–(2.10), characteristic (wave) impedance ``b > 0``:
  ``a1 = (Fh + b Vh) / 2√b``, ``b1 = (Fh - b Vh) / 2√b``,
  ``a2 = (Fe - b Ve) / 2√b``, ``b2 = (Fe + b Ve) / 2√b`` and ``b = S a``.
  For ``b = 1`` this gives ``S = diag(1, -1) (H - I)(H + I)^-1`` [thesis §3.7.1];
  for general ``b`` the same formula is applied to the normalised hybrid
  matrix ``diag(b^-1/2, b^1/2) H diag(b^-1/2, b^1/2)``.

Forces are in N, velocities in m/s, impedances in N·s/m, ``omega`` in rad/s.
"""

import numpy as np

__all__ = [
    "TwoPort",
    "hybrid_to_impedance",
    "hybrid_to_scattering",
    "impedance_to_hybrid",
    "scattering_to_hybrid",
]

_FLIP = np.diag([1.0, -1.0])


def check_wave_impedance(wave_impedance):
    """Validate the wave impedance ``b``: a finite float > 0 (N·s/m), else ValueError."""
    b = float(wave_impedance)
    if not np.isfinite(b) or b <= 0.0:
        raise ValueError(
            f"wave_impedance must be a finite number > 0 (N·s/m); got {wave_impedance!r}"
        )
    return b


def _check_matrix(name, m, n_freq=None):
    m = np.asarray(m, dtype=complex)
    if m.ndim == 2:
        m = m[np.newaxis]
    if m.ndim != 3 or m.shape[1:] != (2, 2):
        raise ValueError(
            f"{name} must have shape (n_freq, 2, 2) (or (2, 2) for one frequency); "
            f"got shape {np.shape(m)}"
        )
    if n_freq is not None and m.shape[0] != n_freq:
        raise ValueError(
            f"{name} has {m.shape[0]} frequencies but omega has {n_freq}: shapes must match"
        )
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} contains NaN or infinite entries")
    return m


def check_omega(omega):
    """Validate a frequency grid: non-empty 1-D, finite, > 0 rad/s; returns a float array."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1 or w.size == 0:
        raise ValueError(
            f"omega must be a non-empty 1-D array (rad/s); got shape {np.shape(omega)}"
        )
    bad = ~(np.isfinite(w) & (w > 0.0))
    if np.any(bad):
        # Report the first offending value: np.nanmin would warn (and, with
        # warnings as errors, mask this ValueError) on an all-NaN omega.
        raise ValueError(
            "omega must hold finite frequencies > 0 rad/s (the MSN controllers have "
            "integrators, so omega = 0 is excluded); "
            f"got {float(w[bad][0])!r} at index {int(np.flatnonzero(bad)[0])}"
        )
    return w


def check_two_port(tp):
    """Raise TypeError unless ``tp`` is a :class:`TwoPort`."""
    if not isinstance(tp, TwoPort):
        raise TypeError(f"expected a TwoPort, got {type(tp).__name__}")


def check_operator_damping(damping):
    """Validate operator damping ``P``: finite, ≥ 0 N·s/m, scalar or 1-D; returns an array."""
    p = np.asarray(damping, dtype=float)
    if p.ndim > 1:
        raise ValueError(
            f"operator damping must be a scalar or a 1-D array of values; got shape {p.shape}"
        )
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError(
            f"operator damping must be finite and ≥ 0 N·s/m; got {damping!r}"
        )
    return p


def _normaliser(b):
    return np.diag([1.0 / np.sqrt(b), np.sqrt(b)])


def _solve_right(a, m):
    """Return ``a @ inv(m)`` for stacks of 2×2 matrices, raising if singular."""
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    if np.any(det == 0):
        raise ValueError(
            "representation does not exist: singular matrix at some frequency"
        )
    inv = np.empty_like(m)
    inv[..., 0, 0] = m[..., 1, 1]
    inv[..., 1, 1] = m[..., 0, 0]
    inv[..., 0, 1] = -m[..., 0, 1]
    inv[..., 1, 0] = -m[..., 1, 0]
    inv /= det[..., np.newaxis, np.newaxis]
    return a @ inv


def hybrid_to_scattering(h, wave_impedance=1.0):
    """Scattering matrix from the hybrid matrix.

    Parameters
    ----------
    h : array_like, shape (n_freq, 2, 2)
        Hybrid matrix, eq. (2.7).
    wave_impedance : float
        Characteristic wave impedance ``b > 0`` in N·s/m, eqs. (2.8)–(2.9).

    Returns
    -------
    s : ndarray, shape (n_freq, 2, 2)
        ``S = diag(1, -1)(Hn - I)(Hn + I)^-1`` with ``Hn`` the hybrid matrix
        normalised by ``b`` (thesis §3.7.1, after Anderson & Spong).
    """
    b = check_wave_impedance(wave_impedance)
    n = _normaliser(b)
    hn = n @ np.asarray(h, dtype=complex) @ n
    eye = np.eye(2)
    return _FLIP @ _solve_right(hn - eye, hn + eye)


def scattering_to_hybrid(s, wave_impedance=1.0):
    """Hybrid matrix from the scattering matrix (inverse of :func:`hybrid_to_scattering`).

    Parameters
    ----------
    s : array_like, shape (n_freq, 2, 2)
        Scattering matrix, eq. (2.10).
    wave_impedance : float
        ``b > 0`` in N·s/m.

    Notes
    -----
    With ``F = diag(1, -1)``, ``F S = (Hn - I)(Hn + I)^-1`` gives
    ``Hn = (I - F S)^-1 (I + F S)``; undone by the ``b`` normalisation.
    """
    b = check_wave_impedance(wave_impedance)
    fs = _FLIP @ np.asarray(s, dtype=complex)
    eye = np.eye(2)
    # Hn = (I - FS)^-1 (I + FS) = (I + FS)(I - FS)^-1 (the two factors commute).
    hn = _solve_right(eye + fs, eye - fs)
    ninv = np.linalg.inv(_normaliser(b))
    return ninv @ hn @ ninv


def hybrid_to_impedance(h):
    """Impedance matrix, eq. (2.5), from the hybrid matrix ``h`` (shape (n_freq, 2, 2)).

    ``Z11 = h11 - h12 h21 / h22``, ``Z12 = h12 / h22``, ``Z21 = -h21 / h22``,
    ``Z22 = 1 / h22``. Raises ``ValueError`` where ``h22 = 0`` (e.g. the
    transparency-optimised law), since Z does not exist there.
    """
    h = np.asarray(h, dtype=complex)
    h22 = h[..., 1, 1]
    if np.any(h22 == 0):
        raise ValueError(
            "the impedance matrix Z does not exist: h22 = 0 at some frequency "
            "(the network has no finite Z22 = 1/h22)"
        )
    z = np.empty_like(h)
    z[..., 0, 0] = h[..., 0, 0] - h[..., 0, 1] * h[..., 1, 0] / h22
    z[..., 0, 1] = h[..., 0, 1] / h22
    z[..., 1, 0] = -h[..., 1, 0] / h22
    z[..., 1, 1] = 1.0 / h22
    return z


def impedance_to_hybrid(z):
    """Hybrid matrix from the impedance matrix ``z`` (shape (n_freq, 2, 2)).

    Raises where ``Z22 = 0``.
    """
    z = np.asarray(z, dtype=complex)
    z22 = z[..., 1, 1]
    if np.any(z22 == 0):
        raise ValueError("the hybrid matrix does not exist: Z22 = 0 at some frequency")
    h = np.empty_like(z)
    h[..., 0, 0] = z[..., 0, 0] - z[..., 0, 1] * z[..., 1, 0] / z22
    h[..., 0, 1] = z[..., 0, 1] / z22
    h[..., 1, 0] = -z[..., 1, 0] / z22
    h[..., 1, 1] = 1.0 / z22
    return h


class TwoPort:
    """A linear two-port MSN sampled on a frequency grid.

    Build with :meth:`from_hybrid`, :meth:`from_scattering` or
    :meth:`from_impedance`. The hybrid matrix is the stored representation
    (it exists for every architecture in the thesis, including TOC where
    ``Z`` does not).

    Attributes
    ----------
    omega : ndarray, shape (n_freq,)
        Angular frequencies in rad/s (all > 0).
    h : ndarray, shape (n_freq, 2, 2)
        Hybrid matrix, eq. (2.7).
    s : ndarray, shape (n_freq, 2, 2)
        Scattering matrix at ``wave_impedance``, eq. (2.10).
    z : ndarray, shape (n_freq, 2, 2)
        Impedance matrix, eq. (2.5); raises ``ValueError`` where ``h22 = 0``.
    wave_impedance : float
        Characteristic wave impedance ``b`` in N·s/m.
    """

    def __init__(self, omega, h, wave_impedance=1.0):
        self.omega = check_omega(omega)
        self.h = _check_matrix("h", h, self.omega.size)
        self.wave_impedance = check_wave_impedance(wave_impedance)
        self._s = None

    @classmethod
    def from_hybrid(cls, omega, h, wave_impedance=1.0):
        """Network from its hybrid matrix ``h`` of shape ``(n_freq, 2, 2)``."""
        return cls(omega, h, wave_impedance)

    @classmethod
    def from_scattering(cls, omega, s, wave_impedance=1.0):
        """Network from its scattering matrix at wave impedance ``b`` (N·s/m)."""
        w = check_omega(omega)
        s = _check_matrix("s", s, w.size)
        return cls(w, scattering_to_hybrid(s, wave_impedance), wave_impedance)

    @classmethod
    def from_impedance(cls, omega, z, wave_impedance=1.0):
        """Network from its impedance matrix ``z`` of shape ``(n_freq, 2, 2)``."""
        w = check_omega(omega)
        z = _check_matrix("z", z, w.size)
        return cls(w, impedance_to_hybrid(z), wave_impedance)

    @property
    def n_freq(self):
        """Number of frequencies."""
        return self.omega.size

    @property
    def s(self):
        """Scattering matrix, shape ``(n_freq, 2, 2)`` (cached)."""
        if self._s is None:
            self._s = hybrid_to_scattering(self.h, self.wave_impedance)
        return self._s

    @property
    def z(self):
        """Impedance matrix, shape ``(n_freq, 2, 2)``; ``ValueError`` if ``h22 = 0``."""
        return hybrid_to_impedance(self.h)

    def with_wave_impedance(self, wave_impedance):
        """The same network described with another wave impedance ``b`` (N·s/m)."""
        return TwoPort(self.omega, self.h, wave_impedance)

    def with_operator_damping(self, damping):
        """The network MSN+P that absorbs an operator damping ``P`` (N·s/m).

        Eq. (4.13): ``Hp = H + diag(P, 0)``; ``damping`` is a scalar ≥ 0 (the
        minimum linear damping the operator's hand provides, §4.3.2).
        """
        p = check_operator_damping(damping)
        if p.ndim:
            raise ValueError(
                f"operator damping must be a scalar here; got shape {p.shape}"
            )
        hp = self.h.copy()
        hp[:, 0, 0] += float(p)
        return TwoPort(self.omega, hp, self.wave_impedance)

    def to_network(self, name=None):
        """scikit-rf ``Network`` (S at ``z0 = b``, Hz).

        See :func:`~teleop_drake.twoport.interop.to_network`.
        """
        from .interop import to_network

        return to_network(self, name)

    @classmethod
    def from_network(cls, network):
        """From a 2-port scikit-rf ``Network``.

        See :func:`~teleop_drake.twoport.interop.from_network`.
        """
        from .interop import from_network

        return from_network(network)

    def to_frd(self):
        """python-control ``FrequencyResponseData`` of ``h``.

        See :func:`~teleop_drake.twoport.interop.to_frd`.
        """
        from .interop import to_frd

        return to_frd(self)

    @classmethod
    def from_frd(cls, frd, wave_impedance=1.0):
        """From a 2×2 hybrid ``FrequencyResponseData`` (``wave_impedance`` ``b`` in N·s/m)."""
        from .interop import from_frd

        return from_frd(frd, wave_impedance)

    def __repr__(self):
        return (
            f"TwoPort(n_freq={self.n_freq}, omega=[{self.omega[0]:g}, {self.omega[-1]:g}] rad/s, "
            f"wave_impedance={self.wave_impedance:g})"
        )
