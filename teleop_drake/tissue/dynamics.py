"""Time stepping of the FE tissue driven by prescribed working-node motion (thesis eq. (8.16)).

With the lumped mass and mass-proportional damping of §8.6.2
(``M`` and ``C = c M`` diagonal, so ``Mw2 = Mnw1 = Cw2 = Cnw1 = 0``), the
non-working rows of eq. (8.16) with ``Fnw = 0`` read

.. math::

    M_{nw2}\\,\\ddot u_{nw} + C_{nw2}\\,\\dot u_{nw} + K_{nw2}\\,u_{nw}
    = -K_{nw1}\\,u_w(t),

so the working-node motion drives the tissue through stiffness only, and the
working rows give the force on the tissue at the working DOFs,
``F_w = Kw1 u_w + Kw2 u_nw + Cw1 u̇_w + Mw1 ü_w``.

* :class:`DynamicBlocks` holds the blocks of eq. (8.16) for one
  working/non-working split
  (:meth:`~teleop_drake.tissue.model.TissueModel.dynamic_matrices`), with the
  rows above and their first-order form;
* :func:`critical_time_step` is the largest stable step of an explicit
  scheme for a mode of frequency ``ω`` under ``C = c M``;
* :class:`ImplicitTissueStepper` advances the non-working DOFs with an
  unconditionally stable implicit scheme (Newmark average acceleration or
  backward Euler), prefactoring the effective matrix once. Its ``advance``
  is a pure function of a state vector, as a Drake discrete update needs.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ._sparse import factor_spd

__all__ = [
    "EXPLICIT_METHODS",
    "DynamicBlocks",
    "ImplicitTissueStepper",
    "critical_time_step",
]

# Stability polynomials R(z) (coefficients of z^0, z^1, ...) of the explicit
# Runge-Kutta methods with as many stages as their order: every such method
# has the truncated exponential as R(z), whatever its tableau (Drake's
# RungeKutta2/3 integrators included).
_RK_POLYNOMIALS = {
    "explicit_euler": (1.0, 1.0),
    "rk2": (1.0, 1.0, 1.0 / 2.0),
    "rk3": (1.0, 1.0, 1.0 / 2.0, 1.0 / 6.0),
    "rk4": (1.0, 1.0, 1.0 / 2.0, 1.0 / 6.0, 1.0 / 24.0),
}
EXPLICIT_METHODS = ("semi_explicit_euler", *_RK_POLYNOMIALS)
"""Explicit schemes known to :func:`critical_time_step`."""

IMPLICIT_METHODS = ("newmark", "backward_euler")

# Coefficients of |R(s mu)|^2 - 1 below this size (they are O(1)) are taken
# as exactly zero when deciding whether the scheme is stable for small steps.
_ZERO_COEFFICIENT = 1e-14
# A root of the stability polynomial counts as real when its imaginary part
# is below this fraction of its modulus (np.roots is accurate to ~1e-13 here).
_REAL_ROOT = 1e-8


def _nonnegative(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a finite number >= 0 {unit}; got {value!r}"
        ) from None
    if not np.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0 {unit}; got {value!r}")
    return v


def _rk_limit(coefficients, lam):
    """Largest ``h`` with ``|R(h' lam)| <= 1`` for all ``0 < h' <= h``."""
    modulus = abs(lam)
    mu = lam / modulus
    p = np.array(coefficients) * mu ** np.arange(len(coefficients))
    # |R(s mu)|^2 = sum_jk p_j conj(p_k) s^(j+k), real for real s.
    q = np.convolve(p, np.conj(p)).real
    q[0] -= 1.0
    q = q[1:]  # (|R|^2 - 1) / s, lowest power first; q(0) = 2 Re(mu)
    q[np.abs(q) <= _ZERO_COEFFICIENT] = 0.0
    leading = q[np.flatnonzero(q)[0]]
    if leading > 0.0:
        return 0.0  # unstable for every h > 0 (e.g. explicit Euler with c = 0)
    roots = np.roots(q[::-1])
    real = roots[np.abs(roots.imag) <= _REAL_ROOT * np.abs(roots)].real
    return float(real[real > 0.0].min()) / modulus


def critical_time_step(omega, damping_coefficient, method="rk3"):
    """Largest stable step of an explicit scheme for a damped FE mode.

    A mode ``ü + c u̇ + ω² u = 0`` (mass-proportional damping ``C = c M``,
    thesis §8.6.2) is integrated as the first-order system
    ``d/dt [u, v] = [v, -ω² u - c v]``; its eigenvalues are the roots of
    ``λ² + c λ + ω² = 0``. The step returned is the largest ``h`` such that
    the scheme is stable for every step in ``(0, h]``.

    Parameters
    ----------
    omega : float
        Modal frequency ``ω`` (rad/s), >= 0; pass the largest one,
        :meth:`~teleop_drake.tissue.model.TissueModel.max_frequency`.
    damping_coefficient : float
        ``c`` (1/s), >= 0 (thesis: 0.2).
    method : {"rk3", "rk2", "rk4", "explicit_euler", "semi_explicit_euler"}
        ``"rkN"``/``"explicit_euler"``: any explicit Runge-Kutta method of
        order N with N stages (Drake's ``RungeKutta2Integrator``,
        ``RungeKutta3Integrator`` at a fixed step, ``ExplicitEulerIntegrator``).
        ``"semi_explicit_euler"``: ``v' = v + h a(u, v)``, ``u' = u + h v'``
        (Drake's ``SemiExplicitEulerIntegrator``; the central-difference /
        leapfrog scheme with staggered velocities).

    Returns
    -------
    float
        ``h_crit`` (s); ``inf`` if nothing limits the step (``ω = c = 0``);
        ``0.0`` if the scheme is unstable for every ``h > 0`` (explicit
        Euler or RK2 with ``c = 0``).

    Notes
    -----
    * ``"semi_explicit_euler"``: the one-step matrix has determinant
      ``1 - h c`` and trace ``2 - h c - h² ω²``; the Jury conditions give
      ``h_crit = 4 / (c + √(c² + 4 ω²)) = (2/ω)(√(1 + ζ²) - ζ)`` with
      ``ζ = c / (2 ω)`` (the classical central-difference limit).
    * Runge-Kutta: ``h_crit`` is the first positive root of
      ``|R(h λ)|² = 1`` with ``R`` the method's stability polynomial; with
      ``c = 0`` it is ``√3 / ω`` for RK3 and ``2√2 / ω`` for RK4, and for
      explicit Euler ``-2 Re λ / |λ|² = c / ω²`` when ``ω > c / 2``.

    For ``C = c M`` every FE mode has the same ``Re λ = -c/2`` (when
    underdamped) and the limit above decreases with ``ω``, so the largest
    frequency sets the step of the whole mesh.
    """
    w = _nonnegative("omega", omega, "rad/s")
    c = _nonnegative("damping_coefficient", damping_coefficient, "1/s")
    if method not in EXPLICIT_METHODS:
        raise ValueError(f"method must be one of {EXPLICIT_METHODS}; got {method!r}")
    if method == "semi_explicit_euler":
        denominator = c + np.sqrt(c * c + 4.0 * w * w)
        return np.inf if denominator == 0.0 else float(4.0 / denominator)
    discriminant = c * c - 4.0 * w * w
    if discriminant < 0.0:
        eigenvalues = [complex(-0.5 * c, 0.5 * np.sqrt(-discriminant))]
    else:
        root = np.sqrt(discriminant)
        eigenvalues = [-0.5 * (c + root), -0.5 * (c - root)]
    limits = [
        _rk_limit(_RK_POLYNOMIALS[method], lam) for lam in eigenvalues if lam != 0
    ]
    return min(limits, default=np.inf)


@dataclass(eq=False)
class DynamicBlocks:
    """Blocks of eq. (8.16) for a working/non-working split of the free DOFs.

    With the lumped (diagonal) ``M`` and ``C = c M`` the off-diagonal blocks
    ``Mw2 = Mnw1 = Cw2 = Cnw1`` are zero, and the diagonal blocks are stored
    as 1-D arrays. Eq. (8.16) is then

    .. math::

        F_w = K_{w1} u_w + K_{w2} u_{nw} + C_{w1} \\dot u_w + M_{w1} \\ddot u_w,
        \\qquad
        F_{nw} = K_{nw1} u_w + K_{nw2} u_{nw} + C_{nw2} \\dot u_{nw}
        + M_{nw2} \\ddot u_{nw},

    with ``F_nw = 0`` (no load on the non-working nodes) in the thesis.

    Attributes
    ----------
    working_dofs : ndarray of int
        Working DOFs ``w`` (order of the rows of ``Kw1``, ``Kw2``).
    nonworking_dofs : ndarray of int
        Free non-working DOFs ``nw``, ascending.
    Kw1, Kw2, Knw1, Knw2 : scipy.sparse.csr_matrix
        ``K[w, w]``, ``K[w, nw]``, ``K[nw, w]``, ``K[nw, nw]`` (N/m).
    Mw1, Mnw2 : ndarray
        Mass diagonals (kg) at ``w`` and ``nw``.
    Cw1, Cnw2 : ndarray
        Damping diagonals (N·s/m) at ``w`` and ``nw``.
    """

    working_dofs: np.ndarray
    nonworking_dofs: np.ndarray
    Kw1: sp.csr_matrix
    Kw2: sp.csr_matrix
    Knw1: sp.csr_matrix
    Knw2: sp.csr_matrix
    Mw1: np.ndarray
    Mnw2: np.ndarray
    Cw1: np.ndarray
    Cnw2: np.ndarray

    def nonworking_accelerations(self, u_w, u_nw, v_nw, f_nw=None):
        """``ü_nw`` from the non-working rows of eq. (8.16).

        Parameters
        ----------
        u_w : ndarray, shape (n_w,)
            Working displacements (m).
        u_nw : ndarray, shape (n_nw,)
            Non-working displacements (m).
        v_nw : ndarray, shape (n_nw,)
            Non-working velocities (m/s).
        f_nw : ndarray, shape (n_nw,), optional
            External forces on the non-working DOFs (N); default 0 (thesis).

        Returns
        -------
        ndarray, shape (n_nw,)
            ``(f_nw - Knw1 u_w - Knw2 u_nw - Cnw2 v_nw) / Mnw2`` (m/s²).
        """
        rhs = -(self.Knw1 @ u_w) - self.Knw2 @ u_nw - self.Cnw2 * v_nw
        if f_nw is not None:
            rhs = rhs + f_nw
        return rhs / self.Mnw2

    def working_forces(self, u_w, u_nw, v_w=None, a_w=None):
        """``F_w`` from the working rows of eq. (8.16) (force on the tissue).

        Parameters
        ----------
        u_w : ndarray, shape (n_w,)
            Working displacements (m).
        u_nw : ndarray, shape (n_nw,)
            Non-working displacements (m).
        v_w : ndarray, shape (n_w,), optional
            Working velocities (m/s); default 0.
        a_w : ndarray, shape (n_w,), optional
            Working accelerations (m/s²); default 0.

        Returns
        -------
        ndarray, shape (n_w,)
            ``Kw1 u_w + Kw2 u_nw + Cw1 v_w + Mw1 a_w`` (N); the needle feels
            ``-F_w``.
        """
        f = self.Kw1 @ u_w + self.Kw2 @ u_nw
        if v_w is not None:
            f = f + self.Cw1 * v_w
        if a_w is not None:
            f = f + self.Mw1 * a_w
        return f

    def state_matrices(self):
        """First-order form ``ẋ = A x + B u_w`` of the non-working DOFs.

        Returns
        -------
        A : scipy.sparse.csr_matrix, shape (2 n_nw, 2 n_nw)
            With ``x = [u_nw, v_nw]``:
            ``[[0, I], [-Mnw2⁻¹ Knw2, -Mnw2⁻¹ Cnw2]]`` (1/s, 1/s²).
        B : scipy.sparse.csr_matrix, shape (2 n_nw, n_w)
            ``[[0], [-Mnw2⁻¹ Knw1]]`` (1/s²).
        """
        n, w = self.nonworking_dofs.size, self.working_dofs.size
        inv_m = sp.diags(1.0 / self.Mnw2)
        A = sp.bmat(
            [
                [None, sp.identity(n)],
                [-inv_m @ self.Knw2, sp.diags(-self.Cnw2 / self.Mnw2)],
            ],
            format="csr",
        )
        B = sp.vstack([sp.csr_matrix((n, w)), -inv_m @ self.Knw1], format="csr")
        return A, B


class ImplicitTissueStepper:
    """Unconditionally stable discrete-time FE tissue driven by working-node motion.

    Integrates the non-working free DOFs of eq. (8.16) (see the module
    notes) with a fixed step ``h``, given the prescribed working-DOF
    displacements at the end of each step. The effective matrix
    ``M + γ h C + β h² K`` restricted to the non-working free DOFs is
    factored once (sparse LU).

    The state is a flat vector ``[u_nw, v_nw, a_nw]`` of length
    ``3 n_nw`` (m, m/s, m/s²), in the order of
    ``blocks.nonworking_dofs``; :meth:`advance` maps it to the next state
    without touching the stepper, so it can back a Drake discrete update.

    Parameters
    ----------
    model : TissueModel
        The assembled tissue (:func:`~teleop_drake.tissue.model.assemble_tissue`).
    working_dofs : array_like of int
        Free DOFs whose motion is prescribed (the needle's working nodes).
    time_step : float
        ``h`` (s), > 0.
    method : {"newmark", "backward_euler"}
        ``"newmark"``: average acceleration (trapezoidal, ``β = 1/4``,
        ``γ = 1/2``), second order and non-dissipative, so undamped modes
        keep their amplitude. ``"backward_euler"``: first order, damps high
        frequencies numerically (``M + h C + h² K``).

    Notes
    -----
    Newmark, with ``f = -Knw1 u_w(t_{k+1})``::

        (M + γ h C + β h² K) a1 = f - C (v + (1-γ) h a) - K (u + h v + (1/2-β) h² a)
        v1 = v + h ((1-γ) a + γ a1),  u1 = u + h v + h² ((1/2-β) a + β a1)

    Backward Euler::

        (M + h C + h² K) v1 = M v + h (f - K u),  u1 = u + h v1,  a1 = (v1 - v) / h

    Both have the static condensation of eq. (8.5) as their fixed point for
    constant ``u_w``: ``u_nw = -Knw2⁻¹ Knw1 u_w`` and
    ``F_w = [Kw1 - Kw2 Knw2⁻¹ Knw1] u_w``.
    """

    def __init__(self, model, working_dofs, time_step, method="newmark"):
        try:
            h = float(time_step)
        except (TypeError, ValueError):
            h = np.nan
        if not np.isfinite(h) or h <= 0.0:
            raise ValueError(
                f"time_step must be a finite step > 0 s; got {time_step!r}"
            )
        if method not in IMPLICIT_METHODS:
            raise ValueError(
                f"method must be one of {IMPLICIT_METHODS}; got {method!r}"
            )
        self._model = model
        self._blocks = model.dynamic_matrices(working_dofs)
        self._h = h
        self._method = method
        self._beta, self._gamma = (0.25, 0.5) if method == "newmark" else (1.0, 1.0)
        b = self._blocks
        effective = (
            sp.diags(b.Mnw2 + self._gamma * h * b.Cnw2) + (self._beta * h * h) * b.Knw2
        )
        n = b.nonworking_dofs.size
        self._lu = factor_spd(effective) if n else None

    @property
    def blocks(self):
        """The :class:`DynamicBlocks` of eq. (8.16) used."""
        return self._blocks

    @property
    def time_step(self):
        """``h`` (s)."""
        return self._h

    @property
    def method(self):
        """``"newmark"`` or ``"backward_euler"``."""
        return self._method

    @property
    def n_nonworking(self):
        """Number of non-working free DOFs ``n_nw``."""
        return self._blocks.nonworking_dofs.size

    @property
    def state_size(self):
        """Length of the state vector, ``3 n_nw``."""
        return 3 * self.n_nonworking

    def _working(self, name, value, optional=False):
        w = self._blocks.working_dofs.size
        if optional and value is None:
            return np.zeros(w)
        v = np.asarray(value, dtype=float)
        if v.shape != (w,) or not np.all(np.isfinite(v)):
            raise ValueError(
                f"{name} must be a finite array of shape (n_working,) = ({w},); "
                f"got shape {v.shape}"
            )
        return v

    def _nonworking(self, name, value):
        n = self.n_nonworking
        if value is None:
            return np.zeros(n)
        v = np.asarray(value, dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ValueError(
                f"{name} must be a finite array of shape (n_nonworking,) = ({n},); "
                f"got shape {v.shape}"
            )
        return v

    def split_state(self, state):
        """Views ``(u_nw, v_nw, a_nw)`` of a state vector.

        Parameters
        ----------
        state : array_like, shape (3 n_nw,)
            ``[u_nw (m), v_nw (m/s), a_nw (m/s²)]``.

        Returns
        -------
        tuple of ndarray
            Three arrays of shape ``(n_nw,)``.
        """
        x = np.asarray(state, dtype=float)
        if x.shape != (self.state_size,):
            raise ValueError(
                f"state must have shape (3 n_nonworking,) = ({self.state_size},); "
                f"got {x.shape}"
            )
        n = self.n_nonworking
        return x[:n], x[n : 2 * n], x[2 * n :]

    def initial_state(self, u_w=None, u_nw=None, v_nw=None):
        """A state with the acceleration consistent with eq. (8.16).

        Parameters
        ----------
        u_w : array_like, shape (n_working,), optional
            Working-DOF displacements at the initial time (m); default 0.
        u_nw : array_like, shape (n_nw,), optional
            Non-working displacements (m); default 0 (undeformed).
        v_nw : array_like, shape (n_nw,), optional
            Non-working velocities (m/s); default 0 (at rest).

        Returns
        -------
        ndarray, shape (3 n_nw,)
            ``[u_nw, v_nw, a_nw]`` with
            ``a_nw = -(Knw1 u_w + Knw2 u_nw + Cnw2 v_nw) / Mnw2``.
        """
        uw = self._working("u_w", u_w, optional=True)
        u = self._nonworking("u_nw", u_nw)
        v = self._nonworking("v_nw", v_nw)
        a = self._blocks.nonworking_accelerations(uw, u, v)
        return np.concatenate([u, v, a])

    def steady_state(self, u_w):
        """The static equilibrium for constant working displacements (eq. (8.5)).

        Parameters
        ----------
        u_w : array_like, shape (n_working,)
            Working-DOF displacements (m).

        Returns
        -------
        ndarray, shape (3 n_nw,)
            ``[-Knw2⁻¹ Knw1 u_w, 0, 0]``.
        """
        uw = self._working("u_w", u_w)
        b = self._blocks
        u = self._model.condensed_displacements(b.working_dofs, uw)[b.nonworking_dofs]
        n = self.n_nonworking
        return np.concatenate([u, np.zeros(2 * n)])

    def advance(self, state, u_w_next):
        """One step: the state at ``t_{k+1}`` from the state at ``t_k``.

        Parameters
        ----------
        state : array_like, shape (3 n_nw,)
            ``[u_nw, v_nw, a_nw]`` at ``t_k``.
        u_w_next : array_like, shape (n_working,)
            Prescribed working-DOF displacements at ``t_{k+1}`` (m). The
            working velocities do not enter: ``Cnw1 = Mnw1 = 0``.

        Returns
        -------
        ndarray, shape (3 n_nw,)
            The state at ``t_{k+1}`` (a new array).
        """
        u, v, a = self.split_state(state)
        uw = self._working("u_w_next", u_w_next)
        b, h = self._blocks, self._h
        if self.n_nonworking == 0:
            return np.zeros(0)
        f = -(b.Knw1 @ uw)
        if self._method == "newmark":
            beta, gamma = self._beta, self._gamma
            u_pred = u + h * v + (0.5 - beta) * h * h * a
            v_pred = v + (1.0 - gamma) * h * a
            a1 = self._lu.solve(f - b.Cnw2 * v_pred - b.Knw2 @ u_pred)
            u1 = u_pred + beta * h * h * a1
            v1 = v_pred + gamma * h * a1
        else:
            v1 = self._lu.solve(b.Mnw2 * v + h * (f - b.Knw2 @ u))
            u1 = u + h * v1
            a1 = (v1 - v) / h
        return np.concatenate([u1, v1, a1])

    def working_forces(self, state, u_w, v_w=None, a_w=None):
        """Forces on the tissue at the working DOFs, the working rows of eq. (8.16).

        Parameters
        ----------
        state : array_like, shape (3 n_nw,)
            The tissue state.
        u_w : array_like, shape (n_working,)
            Working-DOF displacements at the same time (m).
        v_w : array_like, shape (n_working,), optional
            Working-DOF velocities (m/s); default 0 (no ``Cw1`` term).
        a_w : array_like, shape (n_working,), optional
            Working-DOF accelerations (m/s²); default 0 (no ``Mw1`` term).

        Returns
        -------
        ndarray, shape (n_working,)
            ``F_w = Kw1 u_w + Kw2 u_nw + Cw1 v_w + Mw1 a_w`` (N), the force
            the needle applies **on the tissue**; the tissue pushes back on
            the needle with ``-F_w``.
        """
        u, _, _ = self.split_state(state)
        return self._blocks.working_forces(
            self._working("u_w", u_w),
            u,
            self._working("v_w", v_w, optional=True),
            self._working("a_w", a_w, optional=True),
        )

    def full_displacement(self, state, u_w):
        """All nodal displacements, in the global DOF order.

        Parameters
        ----------
        state : array_like, shape (3 n_nw,)
            The tissue state.
        u_w : array_like, shape (n_working,)
            Working-DOF displacements (m).

        Returns
        -------
        ndarray, shape (n_dofs,)
            ``u`` (m): ``u_w`` at the working DOFs, ``u_nw`` at the others,
            0 at the fixed DOFs.
        """
        u, _, _ = self.split_state(state)
        b = self._blocks
        full = np.zeros(self._model.mesh.n_dofs)
        full[b.working_dofs] = self._working("u_w", u_w)
        full[b.nonworking_dofs] = u
        return full

    def full_velocity(self, state, v_w=None):
        """All nodal velocities, in the global DOF order.

        Parameters
        ----------
        state : array_like, shape (3 n_nw,)
            The tissue state.
        v_w : array_like, shape (n_working,), optional
            Working-DOF velocities (m/s); default 0.

        Returns
        -------
        ndarray, shape (n_dofs,)
            ``u̇`` (m/s): ``v_w`` at the working DOFs, ``v_nw`` at the others,
            0 at the fixed DOFs.
        """
        _, v, _ = self.split_state(state)
        b = self._blocks
        full = np.zeros(self._model.mesh.n_dofs)
        full[b.working_dofs] = self._working("v_w", v_w, optional=True)
        full[b.nonworking_dofs] = v
        return full

    def state_from_full(self, displacements, velocities=None):
        """A state of this stepper from full-DOF fields (e.g. another stepper's).

        Use it when the working set changes (the needle reaches a new node):
        build the new stepper and carry the tissue over with
        ``new.state_from_full(old.full_displacement(x, u_w), old.full_velocity(x))``.

        Parameters
        ----------
        displacements : array_like, shape (n_dofs,)
            ``u`` (m); its working entries are taken as ``u_w``.
        velocities : array_like, shape (n_dofs,), optional
            ``u̇`` (m/s); default 0.

        Returns
        -------
        ndarray, shape (3 n_nw,)
            ``[u_nw, v_nw, a_nw]`` with the acceleration of eq. (8.16), as
            :meth:`initial_state` (both schemes satisfy eq. (8.16) at every
            step, so the acceleration is a function of ``u``, ``v``, ``u_w``).
        """
        n_dofs = self._model.mesh.n_dofs
        fields = []
        for name, value in (
            ("displacements", displacements),
            ("velocities", velocities),
        ):
            v = np.zeros(n_dofs) if value is None else np.asarray(value, dtype=float)
            if v.shape != (n_dofs,) or not np.all(np.isfinite(v)):
                raise ValueError(
                    f"{name} must be finite with shape (n_dofs,) = ({n_dofs},); "
                    f"got shape {v.shape}"
                )
            fields.append(v)
        u, v = fields
        b = self._blocks
        return self.initial_state(
            u[b.working_dofs], u[b.nonworking_dofs], v[b.nonworking_dofs]
        )
