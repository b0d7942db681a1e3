"""The FE tissue seen through constraint rows on its cut-path nodes (thesis eqs. (8.5), (8.16)).

The needle prescribes components of the cut-path nodes' displacements
(constraint rows ``T``, unit vectors on the path DOFs); the tissue answers
with forces ``λ`` along the rows. :class:`PathCoupling` holds what one
sparse factorization over the free DOFs gives for this:

* **static** (eq. (8.5), ``F_nw = 0``): ``A_h = K``; the path compliance
  ``G = E^T K⁻¹ E`` (``E`` the path columns), so ``λ = (T G Tᵀ)⁻¹ c`` and
  the displacements are ``u = K⁻¹ E Tᵀ λ``;
* **dynamic** (eq. (8.16), lumped ``M``, ``C = c M``): one Newmark
  average-acceleration step of ``h`` (``β = 1/4``, ``γ = 1/2``,
  unconditionally stable) per event, ``A_h = K + M/(β h²) + γ C/(β h)``,
  with the constrained components carrying no inertia or damping of their
  own (a Woodbury update of the rows, :meth:`PathCoupling.row_matrices`).

Numpy and scipy only (no Drake); the Drake side is
:class:`~teleop_drake.systems.needle_tissue.NeedleTissueInteraction`, whose
module docstring derives the step.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ._sparse import factor_spd

__all__ = ["NEWMARK_BETA", "NEWMARK_GAMMA", "NewmarkStep", "PathCoupling"]

NEWMARK_BETA = 0.25
"""Newmark ``β`` of the dynamic coupling (average acceleration)."""

NEWMARK_GAMMA = 0.5
"""Newmark ``γ`` of the dynamic coupling (no numerical damping)."""


@dataclass
class NewmarkStep:
    """The Newmark predictors of a step from a tissue state (free DOFs)."""

    u_pred: np.ndarray  # (n_free,) ũ = u + h v + (½ − β) h² a (m)
    v_pred: np.ndarray  # (n_free,) ṽ = v + (1 − γ) h a (m/s)
    u_b: np.ndarray  # (n_free,) A_h⁻¹ b, the step without constraint force (m)
    u_b_path: np.ndarray  # (N_p, 2) u_b at the path DOFs (m)
    u_pred_path: np.ndarray  # (N_p, 2) ũ at the path DOFs (m)
    v_pred_path: np.ndarray  # (N_p, 2) ṽ at the path DOFs (m/s)


class PathCoupling:
    """Prefactored tissue operators for constraint rows on a cut path.

    Parameters
    ----------
    tissue : TissueModel
        The assembled tissue (:func:`~teleop_drake.tissue.model.assemble_tissue`).
    path_nodes : array_like of int
        Cut-path nodes (distinct, free), in visiting order.
    time_step : float or None
        ``None``: static coupling; else the Newmark step ``h`` (s), > 0
        (the tissue then needs a positive lumped mass at every free DOF).

    Attributes
    ----------
    free : ndarray of int
        Free DOFs (the order of free-DOF vectors).
    path_free : ndarray of int, shape (N_p, 2)
        Positions of the path DOFs in a free-DOF vector.
    G : ndarray, shape (2 N_p, 2 N_p)
        ``E^T A_h⁻¹ E`` (m/N), symmetric.
    H_free : ndarray, shape (n_free, 2 N_p)
        ``A_h⁻¹ E``: free displacements per unit path force.
    """

    def __init__(self, tissue, path_nodes, time_step=None):
        mesh = tissue.mesh
        path = np.asarray(path_nodes)
        if path.ndim != 1 or path.size < 1 or not np.issubdtype(path.dtype, np.integer):
            raise ValueError(
                f"path_nodes must be a non-empty 1-D array of node indices; "
                f"got {path_nodes!r}"
            )
        if (
            path.min() < 0
            or path.max() >= mesh.n_nodes
            or np.unique(path).size != path.size
        ):
            raise ValueError(
                f"path_nodes must be distinct node indices in [0, "
                f"{mesh.n_nodes - 1}]; got {path_nodes!r}"
            )
        path_dofs = mesh.dofs(path)
        fixed = np.intersect1d(path_dofs, tissue.fixed_dofs)
        if fixed.size:
            raise ValueError(
                f"path_nodes must be free nodes; node {int(fixed[0]) // 2} is "
                "fixed (drop the supported end of the line)"
            )
        self.path_dofs = path_dofs
        self.n_dofs = tissue.n_dofs
        free = tissue.free_dofs
        self.free = free
        self.n_free = free.size
        self.dynamic = time_step is not None
        pos = np.full(tissue.n_dofs, -1, dtype=np.intp)
        pos[free] = np.arange(free.size)
        self.path_free = pos[path_dofs].reshape(-1, 2)
        A_h = tissue.K[free][:, free].tocsc()
        if self.dynamic:
            M_ff, C_ff = tissue.M[free].copy(), tissue.C[free].copy()
            if np.any(M_ff <= 0.0):
                raise ValueError(
                    "tissue: dynamic coupling needs a positive lumped mass at "
                    "every free DOF"
                )
            h, beta, gamma = float(time_step), NEWMARK_BETA, NEWMARK_GAMMA
            self.h = h
            self._M_over = M_ff / (beta * h * h)  # M / (β h²)
            self._C = C_ff
            self._C_over = C_ff * (gamma / (beta * h))  # γ C / (β h)
            A_h = (A_h + sp.diags(self._M_over + self._C_over)).tocsc()
        self._lu = factor_spd(A_h)
        E = np.zeros((free.size, path_dofs.size))
        E[self.path_free.ravel(), np.arange(path_dofs.size)] = 1.0
        H_f = self._lu.solve(E)
        self.H_free = H_f
        G = H_f[self.path_free.ravel()]
        self.G = 0.5 * (G + G.T)
        if not self.dynamic:
            self.H = np.zeros((tissue.n_dofs, path_dofs.size))
            self.H[free] = H_f

    def predict(self, state, solve=True):
        """The :class:`NewmarkStep` from a state ``[u, v, a(, u_b)]`` (free DOFs).

        ``solve=False`` reads ``u_b`` from the state's fourth block instead
        of solving ``A_h u_b = b`` with
        ``b = M ũ/(β h²) + C (γ ũ/(β h) − ṽ)``.
        """
        nf, h = self.n_free, self.h
        u, v, a = state[:nf], state[nf : 2 * nf], state[2 * nf : 3 * nf]
        u_pred = u + h * v + ((0.5 - NEWMARK_BETA) * h * h) * a
        v_pred = v + ((1.0 - NEWMARK_GAMMA) * h) * a
        if solve:
            b = self._M_over * u_pred + self._C_over * u_pred - self._C * v_pred
            u_b = self._lu.solve(b)
        else:
            u_b = state[3 * nf :]
        pf = self.path_free
        return NewmarkStep(u_pred, v_pred, u_b, u_b[pf], u_pred[pf], v_pred[pf])

    def row_matrices(self, rows_node, T):
        """The rows' matrices ``(A, S, X, Y, d_row, c_row)``; the last four ``None`` if static.

        Parameters
        ----------
        rows_node : ndarray of int, shape (m,)
            Path node of each row (``m ≥ 1``).
        T : ndarray, shape (m, 2 N_p)
            The rows on the path DOFs.

        Returns
        -------
        tuple
            ``A = T G' Tᵀ`` and ``S = A⁻¹`` (symmetrised); dynamic:
            ``X = T G Tᵀ``, ``Y = (D⁻¹ − X)⁻¹`` with ``D = diag(d_row)``,
            ``d_row = M/(β h²) + γ C/(β h)`` and ``c_row = C`` at each row's
            node: removing ``D`` from ``A_h`` along the rows gives
            ``G' = G + G Tᵀ Y T G`` and ``A = X + X Y X``.
        """
        A = T @ self.G @ T.T
        A = 0.5 * (A + A.T)
        X = Y = d_row = c_row = None
        if self.dynamic:
            d_row, c_row = self.row_damping(rows_node)
            X = A
            Y = np.linalg.inv(np.diag(1.0 / d_row) - X)
            Y = 0.5 * (Y + Y.T)
            A = X + X @ Y @ X
            A = 0.5 * (A + A.T)
        S = np.linalg.inv(A)
        return A, 0.5 * (S + S.T), X, Y, d_row, c_row

    def row_damping(self, rows_node):
        """``(d_row, c_row)`` of rows on ``rows_node`` (dynamic; see :meth:`row_matrices`)."""
        dof = self.path_free[rows_node, 0]
        return self._M_over[dof] + self._C_over[dof], self._C[dof]

    @staticmethod
    def unconstrained_rows(step, rows_node, rows_dir, d_row, c_row, X, Y):
        """``(T u_b', w_b)``: the step without constraint force, rows without inertia.

        ``u_b' = u_b + A_h⁻¹ E Tᵀ w_b`` with ``w_b = Y T u_b − z − Y X z`` and
        ``z = D T ũ − C_row T ṽ`` (the rows' own inertia and damping terms
        removed from ``b``); on the rows, ``T u_b' = T u_b + X w_b``.
        """
        ub = (rows_dir * step.u_b_path[rows_node]).sum(axis=1)
        z = d_row * (rows_dir * step.u_pred_path[rows_node]).sum(axis=1) - c_row * (
            rows_dir * step.v_pred_path[rows_node]
        ).sum(axis=1)
        wb = Y @ ub - z - Y @ (X @ z)
        return ub + X @ wb, wb

    def complete(self, step, u):
        """``(a, v)`` at the end of a step that reached the free displacements ``u``."""
        a = (u - step.u_pred) * (1.0 / (NEWMARK_BETA * self.h * self.h))
        return a, step.v_pred + (NEWMARK_GAMMA * self.h) * a
