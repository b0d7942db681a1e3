"""Constant-strain-triangle (CST) elements and the tissue material (thesis §8.3.1, §8.6.2).

Plain numpy: the 2-D material matrix, the element strain–displacement and
stiffness matrices (vectorised over elements), the consistent nodal forces of
an edge traction, and :class:`TissueMaterial`.
:func:`~teleop_drake.tissue.model.assemble_tissue` assembles them into a
:class:`~teleop_drake.tissue.model.TissueModel`.

Conventions
-----------
* Units SI: m, N, Pa, kg/m³, s.
* Element DOF order ``[u_x1, u_y1, u_x2, u_y2, u_x3, u_y3]`` (vertices
  counter-clockwise); global order as in
  :class:`~teleop_drake.tissue.mesh.TriangleMesh`.
* Strain ``ε = [ε_xx, ε_yy, γ_xy]`` with the **engineering** shear strain
  ``γ_xy = ∂u_x/∂y + ∂u_y/∂x = 2 ε_xy``; stress ``σ = [σ_xx, σ_yy, τ_xy]``
  (Pa); ``σ = D ε`` (:func:`material_matrix`).
* Plane stress by default: a thin slab (phantom) free in z, as in the 2-D
  model of Fig. 8.1(a). It also keeps the CST free of volumetric locking for
  nearly incompressible tissue (ν → 0.5 is allowed, D stays finite); the
  plane-strain CST locks as ν → 0.5 and needs ν < 0.5 strictly.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §8.3.1 (elastostatics,
material matrix), §8.6.2 (lumped ``Me_ii = ρ ve / 3``, ``Ce = c Me``,
``c = 0.2``).
O. C. Zienkiewicz, R. L. Taylor, *The Finite Element Method*, vol. 1, ch. 6
(CST, plane stress/strain).
"""

from dataclasses import dataclass

import numpy as np

from .mesh import SIDES

__all__ = [
    "TissueMaterial",
    "cst_stiffness",
    "cst_strain_displacement",
    "edge_traction_forces",
    "material_matrix",
]

PLANES = ("stress", "strain")
"""Plane conditions known to :func:`material_matrix`."""


# --------------------------------------------------------------- validation
def _number(name, value, unit, *, low=None, high=None, low_open=True, high_open=True):
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = np.nan
    ok = np.isfinite(v)
    if ok and low is not None:
        ok = v > low if low_open else v >= low
    if ok and high is not None:
        ok = v < high if high_open else v <= high
    if not ok:
        parts = []
        if low is not None:
            parts.append(f"{'>' if low_open else '>='} {low:g}")
        if high is not None:
            parts.append(f"{'<' if high_open else '<='} {high:g}")
        rng = " and ".join(parts)
        raise ValueError(
            f"{name} must be finite{' and ' + rng if rng else ''} {unit}; got {value!r}"
        )
    return v


def _elastic(E, nu, plane, names=("E", "nu", "plane")):
    if plane not in PLANES:
        raise ValueError(f"{names[2]} must be one of {PLANES}; got {plane!r}")
    e = _number(names[0], E, "Pa", low=0.0)
    # Plane strain has 1/(1 - 2 nu): nu < 0.5 strictly. Plane stress stays
    # finite and positive definite up to the incompressible nu = 0.5.
    n = _number(
        names[1],
        nu,
        f"(plane {plane})",
        low=-1.0,
        high=0.5,
        high_open=plane == "strain",
    )
    return e, n


# ------------------------------------------------------------------ element
def material_matrix(E, nu, plane="stress"):
    """Isotropic elasticity matrix ``D`` with ``σ = D ε`` in 2-D (thesis §8.3.1).

    Parameters
    ----------
    E : float
        Young's modulus (Pa), > 0.
    nu : float
        Poisson's ratio: ``-1 < ν <= 0.5`` for plane stress,
        ``-1 < ν < 0.5`` for plane strain.
    plane : {"stress", "strain"}
        Plane stress (``σ_zz = 0``, thin slab) or plane strain
        (``ε_zz = 0``, long body).

    Returns
    -------
    ndarray, shape (3, 3)
        ``D`` (Pa) acting on ``[ε_xx, ε_yy, γ_xy]`` (engineering shear
        ``γ_xy = 2 ε_xy``) and giving ``[σ_xx, σ_yy, τ_xy]``.

    Notes
    -----
    Plane strain is the thesis's 3-D material matrix ``C`` (Lamé ``λ``,
    ``μ``) with ``ε_zz = γ_xz = γ_yz = 0``:

    .. math::

        D = \\begin{bmatrix} λ+2μ & λ & 0\\\\ λ & λ+2μ & 0\\\\ 0 & 0 & μ
        \\end{bmatrix}
        = \\frac{E}{(1+ν)(1-2ν)} \\begin{bmatrix} 1-ν & ν & 0\\\\ ν & 1-ν & 0
        \\\\ 0 & 0 & \\tfrac{1-2ν}{2} \\end{bmatrix},

    ``λ = E ν / ((1+ν)(1-2ν))``, ``μ = E / (2(1+ν))``. Plane stress
    eliminates ``ε_zz`` from ``σ_zz = 0``:
    ``D = E/(1-ν²) [[1, ν, 0], [ν, 1, 0], [0, 0, (1-ν)/2]]``.
    """
    e, n = _elastic(E, nu, plane)
    if plane == "stress":
        return (
            e
            / (1.0 - n * n)
            * np.array([[1.0, n, 0.0], [n, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - n)]])
        )
    return (
        e
        / ((1.0 + n) * (1.0 - 2.0 * n))
        * np.array([[1.0 - n, n, 0.0], [n, 1.0 - n, 0.0], [0.0, 0.0, 0.5 - n]])
    )


def cst_strain_displacement(xy):
    """Strain–displacement matrix ``B`` and area of constant-strain triangles.

    Parameters
    ----------
    xy : array_like, shape (3, 2) or (n_elements, 3, 2)
        Vertex coordinates (m), counter-clockwise.

    Returns
    -------
    B : ndarray, shape (3, 6) or (n_elements, 3, 6)
        ``ε = B u_e`` (1/m) with ``u_e = [u_x1, u_y1, u_x2, u_y2, u_x3, u_y3]``
        and ``ε = [ε_xx, ε_yy, γ_xy]``.
    area : float or ndarray, shape (n_elements,)
        ``A`` (m²), > 0.

    Notes
    -----
    With ``b_i = y_j - y_k``, ``c_i = x_k - x_j`` (``i, j, k`` cyclic) and
    ``2A = (x_2 - x_1)(y_3 - y_1) - (x_3 - x_1)(y_2 - y_1)``:

    .. math::

        B = \\frac{1}{2A}\\begin{bmatrix}
        b_1 & 0 & b_2 & 0 & b_3 & 0\\\\
        0 & c_1 & 0 & c_2 & 0 & c_3\\\\
        c_1 & b_1 & c_2 & b_2 & c_3 & b_3 \\end{bmatrix}.
    """
    p = np.asarray(xy, dtype=float)
    if p.ndim not in (2, 3) or p.shape[-2:] != (3, 2):
        raise ValueError(
            f"xy must have shape (3, 2) or (n_elements, 3, 2); got {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError("xy must be finite coordinates (m)")
    x, y = p[..., 0], p[..., 1]
    b = np.stack(
        [y[..., 1] - y[..., 2], y[..., 2] - y[..., 0], y[..., 0] - y[..., 1]], -1
    )
    c = np.stack(
        [x[..., 2] - x[..., 1], x[..., 0] - x[..., 2], x[..., 1] - x[..., 0]], -1
    )
    two_area = (x[..., 1] - x[..., 0]) * (y[..., 2] - y[..., 0]) - (
        x[..., 2] - x[..., 0]
    ) * (y[..., 1] - y[..., 0])
    bad = np.flatnonzero(~(np.atleast_1d(two_area) > 0.0))
    if bad.size:
        raise ValueError(
            f"xy: triangle {int(bad[0])} is clockwise or degenerate (signed area "
            f"{0.5 * np.atleast_1d(two_area)[bad[0]]!r} m²); list vertices "
            "counter-clockwise"
        )
    b = b / two_area[..., None]
    c = c / two_area[..., None]
    B = np.zeros(p.shape[:-2] + (3, 6))
    B[..., 0, 0::2] = b
    B[..., 1, 1::2] = c
    B[..., 2, 0::2] = c
    B[..., 2, 1::2] = b
    return B, 0.5 * two_area


def cst_stiffness(xy, E, nu, thickness, plane="stress"):
    """Element stiffness of constant-strain triangles, ``K_e = t A Bᵀ D B``.

    Parameters
    ----------
    xy : array_like, shape (3, 2) or (n_elements, 3, 2)
        Vertex coordinates (m), counter-clockwise.
    E : float
        Young's modulus (Pa), > 0.
    nu : float
        Poisson's ratio (see :func:`material_matrix`).
    thickness : float
        Out-of-plane thickness ``t`` (m), > 0.
    plane : {"stress", "strain"}
        Plane stress or plane strain.

    Returns
    -------
    ndarray, shape (6, 6) or (n_elements, 6, 6)
        ``K_e`` (N/m) on ``[u_x1, u_y1, u_x2, u_y2, u_x3, u_y3]``, exactly
        symmetric (the product is symmetrised, a round-off-level change).
    """
    D = material_matrix(E, nu, plane)
    t = _number("thickness", thickness, "m", low=0.0)
    B, area = cst_strain_displacement(xy)
    Ke = np.swapaxes(B, -1, -2) @ (D @ B)
    Ke = 0.5 * (Ke + np.swapaxes(Ke, -1, -2))
    return (t * np.asarray(area))[..., None, None] * Ke


def edge_traction_forces(mesh, side, traction, thickness):
    """Consistent nodal forces of a uniform traction on one side of a mesh.

    Each boundary segment of length ``L`` between consecutive nodes of the
    side carries ``t L traction``, half to each end node (exact for linear
    triangles).

    Parameters
    ----------
    mesh : TriangleMesh
        The mesh; consecutive nodes of the side must be joined by element edges.
    side : {"left", "right", "top", "bottom"}
        Side of the bounding box
        (:meth:`~teleop_drake.tissue.mesh.TriangleMesh.boundary_nodes`).
    traction : array_like, shape (2,)
        Traction vector ``(τ_x, τ_y)`` (Pa = N/m²) applied on the tissue.
    thickness : float
        Out-of-plane thickness ``t`` (m), > 0.

    Returns
    -------
    ndarray, shape (n_dofs,)
        Nodal forces (N) in the global DOF order.
    """
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}; got {side!r}")
    tr = np.asarray(traction, dtype=float)
    if tr.shape != (2,) or not np.all(np.isfinite(tr)):
        raise ValueError(
            f"traction must be a finite pair (τ_x, τ_y) in Pa; got {traction!r}"
        )
    t = _number("thickness", thickness, "m", low=0.0)
    nodes = mesh.boundary_nodes(side)
    a, b = nodes[:-1], nodes[1:]
    tri = mesh.triangles
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), 1)
    keys = set((edges[:, 0] * mesh.n_nodes + edges[:, 1]).tolist())
    seg = np.sort(np.column_stack([a, b]), 1)
    missing = [
        i for i, k in enumerate(seg[:, 0] * mesh.n_nodes + seg[:, 1]) if k not in keys
    ]
    if missing:
        i = missing[0]
        raise ValueError(
            f"side {side!r}: nodes {int(a[i])} and {int(b[i])} are consecutive on the "
            "side but not joined by an element edge"
        )
    length = np.linalg.norm(mesh.nodes[b] - mesh.nodes[a], axis=1)
    weight = np.zeros(mesh.n_nodes)
    np.add.at(weight, a, 0.5 * t * length)
    np.add.at(weight, b, 0.5 * t * length)
    return (weight[:, None] * tr[None, :]).ravel()


# ----------------------------------------------------------------- material
@dataclass
class TissueMaterial:
    """Linear-elastic, lumped-mass, mass-proportionally damped tissue (thesis §8.6.2).

    The thesis fixes only ``c = 0.2`` (§8.6.2). The other defaults are our
    choice for a soft gel phantom, not thesis values: ``E = 20 kPa`` and
    ``ν = 0.45`` (soft tissue and gels are 1–100 kPa and nearly
    incompressible), water-like density, a 10 mm slab.

    Call :meth:`validate` (as :func:`assemble_tissue` does) before use.

    Attributes
    ----------
    youngs_modulus : float
        ``E`` (Pa), > 0.
    poisson_ratio : float
        ``ν``: ``-1 < ν <= 0.5`` in plane stress, ``-1 < ν < 0.5`` in plane
        strain.
    density : float
        ``ρ`` (kg/m³), > 0.
    thickness : float
        Out-of-plane thickness ``t`` (m), > 0; the element volume is
        ``ve = t A``.
    damping_coefficient : float
        ``c`` (1/s), >= 0, in ``Ce = c Me`` (thesis: 0.2).
    plane : str
        ``"stress"`` (default: thin slab, no CST locking as ν → 0.5) or
        ``"strain"``.
    """

    youngs_modulus: float = 20e3  # Pa
    poisson_ratio: float = 0.45  # -
    density: float = 1000.0  # kg/m^3
    thickness: float = 0.01  # m
    damping_coefficient: float = 0.2  # 1/s, thesis §8.6.2
    plane: str = "stress"

    def validate(self):
        """Check every field; raise ``ValueError`` naming the first bad one.

        Returns
        -------
        TissueMaterial
            ``self``, for chaining.
        """
        _elastic(
            self.youngs_modulus,
            self.poisson_ratio,
            self.plane,
            names=("youngs_modulus", "poisson_ratio", "plane"),
        )
        _number("density", self.density, "kg/m³", low=0.0)
        _number("thickness", self.thickness, "m", low=0.0)
        _number(
            "damping_coefficient",
            self.damping_coefficient,
            "1/s",
            low=0.0,
            low_open=False,
        )
        return self

    def material_matrix(self):
        """``D`` (Pa), shape ``(3, 3)``; see :func:`material_matrix`."""
        return material_matrix(self.youngs_modulus, self.poisson_ratio, self.plane)
