"""The needle plant closed by linear node springs (the tissue of the §8.7.2 controllability study).

A wiring of :func:`~teleop_drake.systems.needle.AddNeedlePlant` and
:class:`~teleop_drake.systems.node_spring_tissue.NodeSpringTissue`; the study is
:mod:`teleop_drake.controllability.needle_study`.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from teleop_drake.systems.needle import AddNeedlePlant
from teleop_drake.systems.node_spring_tissue import NodeSpringTissue

__all__ = ["MakeNeedleSpringTissueDiagram"]


def MakeNeedleSpringTissueDiagram(params, tissue_stiffness, anchors, nodes):
    """Needle plant with node-spring tissue feedback, for analysis.

    The tissue is :class:`~teleop_drake.systems.node_spring_tissue.NodeSpringTissue`.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    tissue_stiffness : float or tuple of float
        ``k`` (N/m) both along and perpendicular to the needle, or
        ``(k_along, k_perpendicular)``.
    anchors : array_like, shape (n_links, 2)
        Tissue insertion points (m) of the nodes.
    nodes : sequence of int
        0-based nodes inside the tissue.

    Returns
    -------
    diagram : pydrake.systems.framework.Diagram
        Input ``actuation`` (``[F_in, τ_in]``), output ``state``; the
        continuous state is the plant's ``[q, v]``.
    plant : pydrake.multibody.plant.MultibodyPlant
        The needle plant inside it.
    """
    k_along, k_perp = np.broadcast_to(np.asarray(tissue_stiffness, dtype=float), (2,))
    builder = DiagramBuilder()
    plant, _ = AddNeedlePlant(builder, params)
    tissue = builder.AddNamedSystem(
        "tissue", NodeSpringTissue(params, anchors, k_along, k_perp, nodes)
    )
    builder.Connect(plant.get_state_output_port(), tissue.get_state_input_port())
    builder.Connect(
        tissue.get_generalized_force_output_port(),
        plant.get_applied_generalized_force_input_port(),
    )
    builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    diagram = builder.Build()
    diagram.set_name("needle_spring_tissue")
    return diagram, plant
