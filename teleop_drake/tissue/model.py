"""The assembled FE tissue and its static solutions (thesis §8.3.1, §8.5.1, §8.6.2).

:func:`assemble_tissue` sums the CST element matrices of
:mod:`teleop_drake.tissue.elements` into the global stiffness ``K`` and the
lumped ``M`` and ``C = c M`` of a :class:`TissueModel`, which solves the
static problem with prescribed displacements, condenses the tissue onto the
working nodes (eq. (8.5)), gives the dynamic blocks of eq. (8.16)
(:class:`~teleop_drake.tissue.dynamics.DynamicBlocks`) and the largest
natural frequency and stable explicit step.

Conventions
-----------
* Units SI: m, N, Pa, kg/m³, s.
* DOF order ``[u_x0, u_y0, u_x1, u_y1, ...]`` (see
  :class:`~teleop_drake.tissue.mesh.TriangleMesh`).
* ``F = K u`` (§8.3.1): ``F`` holds the external forces applied **on the
  tissue** at its nodes (N). A *reaction* at a prescribed DOF is the force
  the constraint (the needle, a clamp) applies on the tissue to hold it
  there, ``r = (K u - f_ext)`` at that DOF; the tissue pushes back on the
  constraint with ``-r``. The working forces ``F_w`` of eqs. (8.5)/(8.16)
  follow the same sign: force on the tissue.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §8.3.1 (elastostatics,
``F = K u``), §8.5.1 eq. (8.5) (working/non-working split and
condensation ``Fw = [Kw1 - Kw2 Knw2⁻¹ Knw1] uw``), §8.6.2 eq. (8.16)
(dynamic model; lumped ``Me_ii = ρ ve / 3``, ``Ce = c Me``, ``c = 0.2``).
"""

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from ._sparse import factor_spd
from .dynamics import EXPLICIT_METHODS, DynamicBlocks, critical_time_step
from .elements import TissueMaterial, cst_stiffness, cst_strain_displacement
from .mesh import TriangleMesh

__all__ = [
    "RestrictedMatrices",
    "StaticSolution",
    "TissueModel",
    "assemble_tissue",
]

# Condensations kept per model (keyed by the working-DOF tuple): the working
# set changes only when the needle reaches a new node.
_CONDENSATION_CACHE_SIZE = 16


def _dof_array(name, dofs, n_dofs):
    d = np.atleast_1d(np.asarray(dofs))
    if d.ndim != 1 or (d.size and not np.issubdtype(d.dtype, np.integer)):
        raise ValueError(
            f"{name} must be a 1-D array of integer DOF indices; got {dofs!r}"
        )
    d = d.astype(np.intp)
    if d.size and (d.min() < 0 or d.max() >= n_dofs):
        raise ValueError(
            f"{name} must be DOF indices in [0, {n_dofs - 1}]; "
            f"got [{d.min()}, {d.max()}]"
        )
    if np.unique(d).size != d.size:
        raise ValueError(f"{name} must not repeat a DOF")
    return d


# ------------------------------------------------------------------- results
class StaticSolution(NamedTuple):
    """Result of :meth:`TissueModel.static_solve`.

    Attributes
    ----------
    displacements : ndarray, shape (n_dofs,)
        ``u`` (m), global DOF order, 0 at fixed DOFs.
    reactions : ndarray, shape (n_prescribed,)
        ``r = (K u - f_ext)`` at the prescribed DOFs (N), in the order given:
        the force the constraint applies on the tissue.
    """

    displacements: np.ndarray
    reactions: np.ndarray


class RestrictedMatrices(NamedTuple):
    """``K``, ``M``, ``C`` restricted to a set of DOFs (:meth:`TissueModel.restricted`).

    Attributes
    ----------
    K : scipy.sparse.csr_matrix
        Stiffness block (N/m).
    M : ndarray
        Lumped mass diagonal (kg).
    C : ndarray
        Damping diagonal (N·s/m).
    """

    K: sp.csr_matrix
    M: np.ndarray
    C: np.ndarray


class _Condensation(NamedTuple):
    nonworking: np.ndarray
    response: np.ndarray  # Knw2⁻¹ Knw1, shape (n_nw, n_w)
    stiffness: np.ndarray  # Kw1 - Kw2 Knw2⁻¹ Knw1, shape (n_w, n_w)


# --------------------------------------------------------------------- model
@dataclass(eq=False)
class TissueModel:
    """An assembled FE tissue: ``K``, lumped ``M``, ``C = c M`` and its supports.

    Build it with :func:`assemble_tissue`; treat it as immutable (the
    condensations are cached per working set).

    Attributes
    ----------
    mesh : TriangleMesh
        The mesh.
    material : TissueMaterial
        The material.
    K : scipy.sparse.csr_matrix, shape (n_dofs, n_dofs)
        Global stiffness (N/m), symmetric, over **all** DOFs (supports not
        applied), ``F = K u`` (§8.3.1).
    M : ndarray, shape (n_dofs,)
        Lumped mass diagonal (kg): each node receives ``ρ t A / 3`` from each
        of its elements, in x and in y (thesis ``Me_ii = ρ ve / 3``).
    C : ndarray, shape (n_dofs,)
        Damping diagonal ``c M`` (N·s/m) (thesis ``Ce = c Me``).
    fixed_dofs : ndarray of int
        DOFs held at 0, ascending.
    free_dofs : ndarray of int
        The other DOFs, ascending.
    """

    mesh: TriangleMesh
    material: TissueMaterial
    K: sp.csr_matrix
    M: np.ndarray
    C: np.ndarray
    fixed_dofs: np.ndarray
    free_dofs: np.ndarray
    _condensations: OrderedDict = field(
        default_factory=OrderedDict, init=False, repr=False
    )
    _rigid_parts: tuple = field(default=None, init=False, repr=False)

    @property
    def n_dofs(self):
        """Number of DOFs, ``2 N``."""
        return self.K.shape[0]

    # ------------------------------------------------------------ helpers
    def _free_subset(self, name, dofs):
        d = _dof_array(name, dofs, self.n_dofs)
        clash = np.intersect1d(d, self.fixed_dofs)
        if clash.size:
            raise ValueError(f"{name} must be free DOFs; DOF {int(clash[0])} is fixed")
        return d

    def _parts(self):
        """Edge-connected element groups: ``(count, label per element)``."""
        if self._rigid_parts is None:
            tri = self.mesh.triangles
            n_el = tri.shape[0]
            edges = np.sort(
                np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), 1
            )
            keys = edges[:, 0] * self.mesh.n_nodes + edges[:, 1]
            owner = np.tile(np.arange(n_el), 3)
            order = np.argsort(keys, kind="stable")
            same = keys[order][1:] == keys[order][:-1]
            a, b = owner[order][:-1][same], owner[order][1:][same]
            graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(n_el, n_el))
            self._rigid_parts = connected_components(graph, directed=False)
        return self._rigid_parts

    def _check_constrained(self, constrained, name):
        """Raise unless the DOFs held leave no rigid-body motion free.

        Each edge-connected element group moves rigidly in the null space of
        ``K`` (3 modes in 2-D); groups sharing a node must agree there. ``K``
        restricted to the other DOFs is non-singular iff the only such motion
        vanishing at ``constrained`` is zero.
        """
        n_parts, label = self._parts()
        nodes = self.mesh.nodes
        centre = nodes.mean(axis=0)
        scale = np.ptp(nodes, axis=0).max()
        tri = self.mesh.triangles
        pairs = np.unique(np.column_stack([tri.ravel(), np.repeat(label, 3)]), axis=0)
        node, part = pairs[:, 0], pairs[:, 1]
        dx, dy = ((nodes[node] - centre) / scale).T
        held = np.zeros(self.n_dofs, dtype=bool)
        held[constrained] = True
        rows = []
        # Held DOFs: rigid motion (a_x, a_y, θ) of the node's group gives
        # u_x = a_x - θ dy and u_y = a_y + θ dx there.
        for k, lever in ((0, -dy), (1, dx)):
            sel = held[2 * node + k]
            r = np.zeros((sel.sum(), 3 * n_parts))
            i = np.arange(sel.sum())
            r[i, 3 * part[sel] + k] = 1.0
            r[i, 3 * part[sel] + 2] = lever[sel]
            rows.append(r)
        # Shared nodes: the motions of consecutive groups at that node agree.
        # (pairs are sorted by node, so a shared node's groups are adjacent).
        for s in np.flatnonzero(node[1:] == node[:-1]):
            p, q = part[s], part[s + 1]
            r = np.zeros((2, 3 * n_parts))
            r[0, 3 * p], r[0, 3 * q] = 1.0, -1.0
            r[1, 3 * p + 1], r[1, 3 * q + 1] = 1.0, -1.0
            r[0, 3 * p + 2], r[0, 3 * q + 2] = -dy[s], dy[s]
            r[1, 3 * p + 2], r[1, 3 * q + 2] = dx[s], -dx[s]
            rows.append(r)
        G = np.vstack(rows)
        if G.shape[0] < 3 * n_parts or np.linalg.matrix_rank(G) < 3 * n_parts:
            raise ValueError(
                f"{name}: together with the fixed DOFs they leave a rigid-body motion "
                "of the tissue free (translation or in-plane rotation), so K "
                "restricted to the other DOFs is singular; fix more DOFs"
            )

    def _condensation(self, working_dofs):
        w = self._free_subset("working_dofs", working_dofs)
        key = tuple(w.tolist())
        hit = self._condensations.get(key)
        if hit is not None:
            self._condensations.move_to_end(key)
            return w, hit
        self._check_constrained(np.concatenate([self.fixed_dofs, w]), "working_dofs")
        nw = np.setdiff1d(self.free_dofs, w)
        rows_w, rows_nw = self.K[w], self.K[nw]
        Kw1 = rows_w[:, w].toarray()
        if nw.size:
            # One factorisation of Knw2, one solve with n_w right-hand sides.
            response = factor_spd(rows_nw[:, nw]).solve(rows_nw[:, w].toarray())
            stiffness = Kw1 - rows_w[:, nw] @ response
        else:
            response, stiffness = np.zeros((0, w.size)), Kw1
        # Exactly symmetric in exact arithmetic; remove the round-off asymmetry.
        stiffness = 0.5 * (stiffness + stiffness.T)
        hit = _Condensation(nw, response, stiffness)
        self._condensations[key] = hit
        if len(self._condensations) > _CONDENSATION_CACHE_SIZE:
            self._condensations.popitem(last=False)
        return w, hit

    def _working_vector(self, name, u_w, n_w, allow_matrix=False):
        u = np.asarray(u_w, dtype=float)
        ok = u.shape == (n_w,) or (allow_matrix and u.ndim == 2 and u.shape[0] == n_w)
        if not ok or not np.all(np.isfinite(u)):
            shape = "(n_working,) or (n_working, k)" if allow_matrix else "(n_working,)"
            raise ValueError(
                f"{name} must be finite with shape {shape}, n_working = "
                f"{n_w}; got shape {u.shape}"
            )
        return u

    # ------------------------------------------------------------- public
    def restricted(self, dofs=None):
        """``K``, ``M``, ``C`` restricted to a set of DOFs.

        Parameters
        ----------
        dofs : array_like of int, optional
            DOF indices (any order, no repeats); default :attr:`free_dofs`.

        Returns
        -------
        RestrictedMatrices
            ``(K[dofs][:, dofs], M[dofs], C[dofs])``.
        """
        d = self.free_dofs if dofs is None else _dof_array("dofs", dofs, self.n_dofs)
        return RestrictedMatrices(self.K[d][:, d].tocsr(), self.M[d], self.C[d])

    def static_solve(self, prescribed_dofs, prescribed_values, external_forces=None):
        """Static equilibrium ``K u = f`` with prescribed displacements (§8.3.1).

        Parameters
        ----------
        prescribed_dofs : array_like of int
            Free DOFs with a prescribed displacement (no repeats; may be empty).
        prescribed_values : array_like, shape (n_prescribed,)
            Their displacements (m); a scalar applies to all.
        external_forces : array_like, shape (n_dofs,), optional
            Nodal forces on the tissue (N), e.g.
            :func:`~teleop_drake.tissue.elements.edge_traction_forces`;
            default 0. Entries at fixed DOFs go to the support; entries at
            prescribed DOFs are subtracted from the reactions.

        Returns
        -------
        StaticSolution
            ``(displacements, reactions)``: ``u`` (m) over all DOFs and
            ``r = (K u - f)`` at the prescribed DOFs (N), the force the
            constraint applies on the tissue.

        Raises
        ------
        ValueError
            If a DOF is invalid or fixed, or if the fixed and prescribed DOFs
            leave a rigid-body motion free.
        """
        p = self._free_subset("prescribed_dofs", prescribed_dofs)
        try:
            values = np.broadcast_to(
                np.asarray(prescribed_values, dtype=float), p.shape
            )
        except ValueError:
            raise ValueError(
                f"prescribed_values must have shape (n_prescribed,) = ({p.size},) or be "
                f"a scalar; got shape {np.shape(prescribed_values)}"
            ) from None
        if not np.all(np.isfinite(values)):
            raise ValueError("prescribed_values must be finite (m)")
        if external_forces is None:
            f = np.zeros(self.n_dofs)
        else:
            f = np.asarray(external_forces, dtype=float)
            if f.shape != (self.n_dofs,) or not np.all(np.isfinite(f)):
                raise ValueError(
                    f"external_forces must be finite with shape (n_dofs,) = "
                    f"({self.n_dofs},); got shape {f.shape}"
                )
        self._check_constrained(np.concatenate([self.fixed_dofs, p]), "prescribed_dofs")
        u = np.zeros(self.n_dofs)
        u[p] = values
        unknown = np.setdiff1d(self.free_dofs, p)
        if unknown.size:
            rows = self.K[unknown]
            rhs = f[unknown] - rows[:, p] @ values
            u[unknown] = factor_spd(rows[:, unknown]).solve(rhs)
        return StaticSolution(u, self.K[p] @ u - f[p])

    def condensed_stiffness(self, working_dofs):
        """Static condensation onto the working DOFs, eq. (8.5) with ``Fnw = 0``.

        Parameters
        ----------
        working_dofs : array_like of int
            Free DOFs of the working nodes (in the order wanted for the rows).

        Returns
        -------
        ndarray, shape (n_w, n_w)
            ``Kw1 - Kw2 Knw2⁻¹ Knw1`` (N/m) over the free non-working DOFs
            (fixed DOFs held at 0), symmetric positive definite. A copy of
            the cached result: ``Knw2`` is factored once (sparse LU) and
            solved with ``n_w`` right-hand sides, and the condensation is kept
            for the 16 most recent working sets.
        """
        _, cond = self._condensation(working_dofs)
        return cond.stiffness.copy()

    def working_forces(self, working_dofs, u_w):
        """Working-node forces of a static tissue, ``F_w = [Kw1 - Kw2 Knw2⁻¹ Knw1] u_w``.

        Parameters
        ----------
        working_dofs : array_like of int
            Free DOFs of the working nodes.
        u_w : array_like, shape (n_w,) or (n_w, k)
            Their displacements (m), or ``k`` columns of them.

        Returns
        -------
        ndarray, shape (n_w,) or (n_w, k)
            ``F_w`` (N): the force on the tissue at the working DOFs (the
            needle feels ``-F_w``), eq. (8.5).
        """
        w, cond = self._condensation(working_dofs)
        return cond.stiffness @ self._working_vector(
            "u_w", u_w, w.size, allow_matrix=True
        )

    def condensed_displacements(self, working_dofs, u_w):
        """Static displacement field for given working displacements (eq. (8.5)).

        Parameters
        ----------
        working_dofs : array_like of int
            Free DOFs of the working nodes.
        u_w : array_like, shape (n_w,)
            Their displacements (m).

        Returns
        -------
        ndarray, shape (n_dofs,)
            ``u`` (m): ``u_w`` at the working DOFs,
            ``u_nw = -Knw2⁻¹ Knw1 u_w`` at the other free DOFs, 0 at fixed DOFs.
        """
        w, cond = self._condensation(working_dofs)
        uw = self._working_vector("u_w", u_w, w.size)
        u = np.zeros(self.n_dofs)
        u[w] = uw
        u[cond.nonworking] = -(cond.response @ uw)
        return u

    def dynamic_matrices(self, working_dofs):
        """The blocks of eq. (8.16) for a working/non-working split.

        Parameters
        ----------
        working_dofs : array_like of int
            Free DOFs of the working nodes (their motion is prescribed).

        Returns
        -------
        DynamicBlocks
            Sparse stiffness blocks and mass/damping diagonals over the
            working DOFs and the free non-working DOFs.
        """
        w = self._free_subset("working_dofs", working_dofs)
        nw = np.setdiff1d(self.free_dofs, w)
        rows_w, rows_nw = self.K[w], self.K[nw]
        return DynamicBlocks(
            working_dofs=w,
            nonworking_dofs=nw,
            Kw1=rows_w[:, w].tocsr(),
            Kw2=rows_w[:, nw].tocsr(),
            Knw1=rows_nw[:, w].tocsr(),
            Knw2=rows_nw[:, nw].tocsr(),
            Mw1=self.M[w],
            Mnw2=self.M[nw],
            Cw1=self.C[w],
            Cnw2=self.C[nw],
        )

    def max_frequency(self, working_dofs=None):
        """Largest natural frequency ``ω_max`` of ``K φ = ω² M φ`` (rad/s).

        Parameters
        ----------
        working_dofs : array_like of int, optional
            If given, those DOFs are held too (their motion is prescribed),
            and the problem is over the free non-working DOFs; by default over
            all free DOFs.

        Returns
        -------
        float
            ``ω_max`` (rad/s), from ``scipy.sparse.linalg.eigsh`` on
            ``M^(-1/2) K M^(-1/2)`` (largest algebraic eigenvalue, to machine
            precision, deterministic start vector).
        """
        if working_dofs is None:
            dofs = self.free_dofs
        else:
            dofs = np.setdiff1d(
                self.free_dofs, self._free_subset("working_dofs", working_dofs)
            )
        if dofs.size == 0:
            return 0.0
        scale = sp.diags(1.0 / np.sqrt(self.M[dofs]))
        A = (scale @ self.K[dofs][:, dofs] @ scale).tocsr()
        if dofs.size <= 2:
            lam = sla.eigvalsh(A.toarray())[-1]
        else:
            start = np.random.default_rng(0).standard_normal(dofs.size)
            lam = spla.eigsh(
                A, k=1, which="LA", v0=start, tol=0.0, return_eigenvectors=False
            )[0]
        return float(np.sqrt(max(lam, 0.0)))

    def stable_time_step(self, method="rk3", working_dofs=None):
        """Largest stable fixed step of an explicit integrator for this tissue.

        Parameters
        ----------
        method : str
            One of :data:`~teleop_drake.tissue.dynamics.EXPLICIT_METHODS`
            (see :func:`~teleop_drake.tissue.dynamics.critical_time_step`).
        working_dofs : array_like of int, optional
            DOFs whose motion is prescribed (see :meth:`max_frequency`).

        Returns
        -------
        float
            ``h_crit`` (s) for ``ω = ω_max`` and ``c`` of the material: a
            step just above it diverges. Leave a margin.
        """
        if method not in EXPLICIT_METHODS:
            raise ValueError(
                f"method must be one of {EXPLICIT_METHODS}; got {method!r}"
            )
        return critical_time_step(
            self.max_frequency(working_dofs), self.material.damping_coefficient, method
        )

    def element_strains(self, u):
        """Constant strain of each element, ``ε_e = B_e u_e``.

        Parameters
        ----------
        u : array_like, shape (n_dofs,)
            Nodal displacements (m).

        Returns
        -------
        ndarray, shape (n_elements, 3)
            ``[ε_xx, ε_yy, γ_xy]`` per element (engineering shear).
        """
        d = np.asarray(u, dtype=float)
        if d.shape != (self.n_dofs,):
            raise ValueError(
                f"u must have shape (n_dofs,) = ({self.n_dofs},); got {d.shape}"
            )
        B, _ = cst_strain_displacement(self.mesh.element_coordinates())
        tri = self.mesh.triangles
        ue = d.reshape(-1, 2)[tri].reshape(-1, 6)
        return np.einsum("eij,ej->ei", B, ue)

    def element_stresses(self, u):
        """Constant stress of each element, ``σ_e = D ε_e``.

        Parameters
        ----------
        u : array_like, shape (n_dofs,)
            Nodal displacements (m).

        Returns
        -------
        ndarray, shape (n_elements, 3)
            ``[σ_xx, σ_yy, τ_xy]`` per element (Pa).
        """
        return self.element_strains(u) @ self.material.material_matrix().T


def assemble_tissue(mesh, material, fixed_nodes, *, fixed_dofs=None):
    """Assemble the FE tissue: ``K`` (§8.3.1), lumped ``M`` and ``C = c M`` (§8.6.2).

    The element matrices are computed for all triangles at once and
    assembled as COO triplets, summed into CSR.

    Parameters
    ----------
    mesh : TriangleMesh
        The mesh.
    material : TissueMaterial
        The material (validated here).
    fixed_nodes : array_like of int
        Nodes clamped in x and y (e.g. ``mesh.boundary_nodes("bottom")``);
        may be empty (a free body: ``K`` then has 3 rigid-body modes).
    fixed_dofs : array_like of int, optional
        Extra single DOFs held at 0 (rollers), e.g.
        ``mesh.dofs(nodes, "x")``.

    Returns
    -------
    TissueModel
        The assembled model.
    """
    if not isinstance(mesh, TriangleMesh):
        raise TypeError(f"mesh must be a TriangleMesh; got {type(mesh).__name__}")
    if not isinstance(material, TissueMaterial):
        raise TypeError(
            f"material must be a TissueMaterial; got {type(material).__name__}"
        )
    material.validate()
    try:
        held = mesh.dofs(fixed_nodes)
    except ValueError as err:
        raise ValueError(f"fixed_nodes: {err}") from None
    if fixed_dofs is not None:
        extra = np.atleast_1d(np.asarray(fixed_dofs))
        held = np.concatenate(
            [held, _dof_array("fixed_dofs", np.unique(extra), mesh.n_dofs)]
        )
    fixed = np.unique(held).astype(np.intp)
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)

    Ke = cst_stiffness(
        mesh.element_coordinates(),
        material.youngs_modulus,
        material.poisson_ratio,
        material.thickness,
        material.plane,
    )
    tri = mesh.triangles
    edofs = np.stack([2 * tri, 2 * tri + 1], axis=-1).reshape(-1, 6)
    rows = np.broadcast_to(edofs[:, :, None], Ke.shape).ravel()
    cols = np.broadcast_to(edofs[:, None, :], Ke.shape).ravel()
    n = mesh.n_dofs
    K = sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    # Duplicates are summed in an order that differs between (i, j) and
    # (j, i) by round-off; averaging with the transpose makes K exactly
    # symmetric.
    K = (0.5 * (K + K.T)).tocsr()
    K.sum_duplicates()

    lumped = material.density * material.thickness * mesh.element_areas() / 3.0
    node_mass = np.bincount(
        tri.ravel(), weights=np.repeat(lumped, 3), minlength=mesh.n_nodes
    )
    M = np.repeat(node_mass, 2)
    C = material.damping_coefficient * M
    return TissueModel(
        mesh=mesh, material=material, K=K, M=M, C=C, fixed_dofs=fixed, free_dofs=free
    )
