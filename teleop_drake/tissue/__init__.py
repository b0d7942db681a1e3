"""Plain numpy/scipy 2-D linear-elastic FE soft tissue (thesis ch. 8, §8.3.1, §8.5.1, §8.6.2).

Imports no pydrake. Constant-strain triangles (plane stress by default),
lumped mass ``Me_ii = ρ ve / 3`` and damping ``Ce = c Me``; the
working/non-working split of eq. (8.5) with its static condensation
``Fw = [Kw1 - Kw2 Knw2⁻¹ Knw1] uw``, the dynamic blocks of eq. (8.16) and an
implicit stepper for the non-working nodes driven by the needle's working
nodes.

* :mod:`.mesh`: :class:`TriangleMesh`, :func:`rectangular_mesh`,
  :func:`nodes_along_line` (DOF order ``[u_x0, u_y0, u_x1, u_y1, ...]``);
* :mod:`.elements`: CST element matrices, edge tractions, :class:`TissueMaterial`;
* :mod:`.model`: :func:`assemble_tissue` → :class:`TissueModel` (static
  solve, condensation, frequencies);
* :mod:`.dynamics`: :class:`DynamicBlocks` of eq. (8.16),
  :func:`critical_time_step`, :class:`ImplicitTissueStepper`.

Forces ``F = K u`` are forces **on the tissue**; the needle feels ``-F_w``.
"""

from .dynamics import (
    EXPLICIT_METHODS,
    DynamicBlocks,
    ImplicitTissueStepper,
    critical_time_step,
)
from .elements import (
    TissueMaterial,
    cst_stiffness,
    cst_strain_displacement,
    edge_traction_forces,
    material_matrix,
)
from .mesh import TriangleMesh, nodes_along_line, rectangular_mesh
from .model import RestrictedMatrices, StaticSolution, TissueModel, assemble_tissue

__all__ = [
    "EXPLICIT_METHODS",
    "DynamicBlocks",
    "ImplicitTissueStepper",
    "RestrictedMatrices",
    "StaticSolution",
    "TissueMaterial",
    "TissueModel",
    "TriangleMesh",
    "assemble_tissue",
    "critical_time_step",
    "cst_stiffness",
    "cst_strain_displacement",
    "edge_traction_forces",
    "material_matrix",
    "nodes_along_line",
    "rectangular_mesh",
]
