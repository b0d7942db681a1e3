"""Meshcat drawing of the FE tissue during a needle insertion (side effect only).

The needle itself is drawn by Drake's ``MeshcatVisualizer`` from the plant's
visual geometry (:func:`~teleop_drake.systems.needle.MakeNeedlePlant` with a
``scene_graph``); :class:`TissueMeshcatDrawer` adds what the plant does not
know: the deformed tissue mesh (thesis Fig. 8.5) and the cut path.

Meshcat paths (under ``/drake``):

* ``tissue/mesh``: the deformed triangle mesh, drawn as a wireframe in the
  ``x``–``y`` plane (``z = 0``);
* ``tissue/cut_path``: a line through the cut-path nodes already cut, top
  first (absent until the first cut);
* ``tissue/stick_node``: a small sphere on the node stuck to the tip
  (hidden while none sticks).
"""

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

__all__ = ["TISSUE_PATHS", "TissueMeshcatDrawer"]

TISSUE_PATHS = ("tissue/mesh", "tissue/cut_path", "tissue/stick_node")
"""Meshcat paths the drawer sets (relative to ``/drake``)."""

_TISSUE_RGBA = Rgba(0.85, 0.45, 0.45, 1.0)
_CUT_RGBA = Rgba(0.1, 0.1, 0.8, 1.0)


class TissueMeshcatDrawer(LeafSystem):
    """Publishes the deformed tissue mesh and the cut path to Meshcat.

    Ports
    -----
    * input ``tissue_displacement`` (n_dofs): nodal displacements (m), the
      interaction's output of the same name.
    * input ``cut_state`` (2 + 7 N_p): the interaction's ``cut_state``.

    A periodic publish event (no state, no outputs) at ``publish_period`` s.

    Parameters
    ----------
    meshcat : pydrake.geometry.Meshcat
        Where to draw.
    tissue : TissueModel
        The mesh (reference node positions and triangles).
    path_nodes : array_like of int
        The interaction's cut-path nodes, top first.
    publish_period : float
        Publish period (s), > 0 (e.g. 1/30 s).
    """

    def __init__(self, meshcat, tissue, path_nodes, publish_period):
        super().__init__()
        if not np.isfinite(publish_period) or publish_period <= 0.0:
            raise ValueError(
                f"publish_period must be finite and > 0 s; got {publish_period!r}"
            )
        self._meshcat = meshcat
        self._nodes = np.asarray(tissue.mesh.nodes, dtype=float)
        self._faces = np.asfortranarray(
            np.asarray(tissue.mesh.triangles, dtype=np.int32).T
        )
        self._path = np.asarray(path_nodes, dtype=np.intp)
        self._u = self.DeclareVectorInputPort("tissue_displacement", tissue.n_dofs)
        self._cut = self.DeclareVectorInputPort("cut_state", 2 + 7 * self._path.size)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self.Publish)
        meshcat.SetObject("tissue/stick_node", Sphere(1e-3), _CUT_RGBA)
        meshcat.SetProperty("tissue/stick_node", "visible", False)

    def get_tissue_displacement_input_port(self):
        """Return the ``tissue_displacement`` input port."""
        return self._u

    def get_cut_state_input_port(self):
        """Return the ``cut_state`` input port."""
        return self._cut

    def Publish(self, context):
        """Draw the mesh at its current displacement, the cut path and the stick node."""
        nodes = self._nodes + self._u.Eval(context).reshape(-1, 2)
        xyz = np.zeros((3, nodes.shape[0]))
        xyz[:2] = nodes.T
        self._meshcat.SetTriangleMesh(
            "tissue/mesh", xyz, self._faces, _TISSUE_RGBA, wireframe=True
        )
        cut = self._cut.Eval(context)
        status = cut[2::7]
        done = self._path[status >= 2]
        if done.size:
            line = np.zeros((3, done.size))
            line[:2] = nodes[done].T
            self._meshcat.SetLine("tissue/cut_path", line, 3.0, _CUT_RGBA)
        stick = round(cut[1])
        self._meshcat.SetProperty("tissue/stick_node", "visible", stick >= 0)
        if stick >= 0:
            p = nodes[self._path[stick]]
            self._meshcat.SetTransform(
                "tissue/stick_node", RigidTransform([p[0], p[1], 0.0])
            )
