"""Linear node springs on the RP2R needle: the simplest tissue, for linearization (thesis §8.7.2).

:class:`NodeSpringTissue` ties needle nodes to fixed insertion points with
springs along and across their links (the "tissue effective stiffness along
the direction and perpendicular to the needle" of §8.7.2). It is scalar-type
templated (``float`` and ``AutoDiffXd``), so a plant with it can be
linearized, which the FE interaction of
:mod:`teleop_drake.systems.needle_tissue` cannot.
"""

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from teleop_drake.systems.needle import needle_coordinate_names, validate_needle_config
from teleop_drake.systems.needle_kinematics import (
    link_directions,
    needle_node_positions,
    node_jacobians,
)

__all__ = ["NodeSpringTissue", "NodeSpringTissue_"]


@TemplateSystem.define(
    "NodeSpringTissue_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def NodeSpringTissue_(T):
    """Scalar-type template of :class:`NodeSpringTissue`."""

    class Impl(LeafSystem_[T]):
        """Linear springs from needle nodes to their tissue insertion points.

        Node ``k`` (for ``k`` in ``nodes``) is tied to its insertion point
        ``a_k`` by a spring ``k_par`` along the link and ``k_perp`` normal to
        it, in the frame of link ``k`` (the thesis's "tissue effective
        stiffness along the direction and perpendicular to the needle",
        §8.7.2):

        .. math::

            F_k = -k_\\parallel (d_k·Δ_k) d_k - k_\\perp (n_k·Δ_k) n_k,
            \\quad Δ_k = p_k(q) - a_k,
            \\qquad τ = Σ_k J_k(q)^T F_k .

        ``τ`` is the generalized force on the plant (connect to
        ``applied_generalized_force``); it is the ``G`` of (8.21). The link
        frame makes ``τ`` depend on ``q`` through ``d_k``, ``n_k``, ``J_k``
        and ``p_k``, not only through ``Δ_k``.

        Ports
        -----
        * input ``state`` (nq + nv): the plant state ``[q, v]``.
        * output ``generalized_force`` (nv), N or N·m per coordinate.

        Parameters
        ----------
        params : NeedleConfig
            Needle parameters (for the kinematics).
        anchors : array_like, shape (n_links, 2)
            Insertion points ``a_k`` (m), one row per node; rows of nodes not
            in ``nodes`` are ignored.
        stiffness_along : float
            ``k_par`` (N/m), ≥ 0.
        stiffness_perpendicular : float
            ``k_perp`` (N/m), ≥ 0.
        nodes : sequence of int
            0-based indices of the nodes inside the tissue.
        converter : pydrake.systems.framework.SystemScalarConverter, optional
            Used by Drake for scalar conversion; leave ``None``.
        """

        def _construct(
            self,
            params,
            anchors,
            stiffness_along,
            stiffness_perpendicular,
            nodes,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            validate_needle_config(params)
            n = int(params.n_links)
            anchors = np.array(anchors, dtype=float)
            if anchors.shape != (n, 2):
                raise ValueError(
                    f"anchors must have shape ({n}, 2), got {anchors.shape}"
                )
            for name, value in (
                ("stiffness_along", stiffness_along),
                ("stiffness_perpendicular", stiffness_perpendicular),
            ):
                if not np.isfinite(value) or value < 0.0:
                    raise ValueError(f"{name} must be finite and >= 0, got {value}")
            nodes = tuple(int(k) for k in nodes)
            if any(k < 0 or k >= n for k in nodes):
                raise ValueError(f"nodes must lie in [0, {n - 1}], got {nodes}")
            self._args = (
                params,
                anchors,
                float(stiffness_along),
                float(stiffness_perpendicular),
                nodes,
            )
            self._nq = len(needle_coordinate_names(params))
            self._state = self.DeclareVectorInputPort("state", 2 * self._nq)
            self._force = self.DeclareVectorOutputPort(
                "generalized_force",
                BasicVector_[T](self._nq),
                self.CalcGeneralizedForce,
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._args, converter=converter)

        def get_state_input_port(self):
            """Return the ``state`` input port."""
            return self._state

        def get_generalized_force_output_port(self):
            """Return the ``generalized_force`` output port."""
            return self._force

        def CalcGeneralizedForce(self, context, output):
            """Evaluate ``τ = Σ J_kᵀ F_k`` (see the class docstring).

            Parameters
            ----------
            context : pydrake.systems.framework.Context
                This system's context (reads the ``state`` input).
            output : pydrake.systems.framework.BasicVector
                The ``generalized_force`` value (nv,), N or N·m.
            """
            params, anchors, k_par, k_perp, nodes = self._args
            x = self._state.Eval(context)
            q = np.array(x[: self._nq])
            positions = needle_node_positions(params, q)
            directions, normals = link_directions(params, q)
            jac = node_jacobians(params, q)
            tau = 0.0 * q
            for k in nodes:
                delta = positions[k] - anchors[k]
                force = -k_par * (directions[k] @ delta) * directions[k]
                force = force - k_perp * (normals[k] @ delta) * normals[k]
                tau = tau + jac[k].T @ force
            output.SetFromVector(tau)

    return Impl


NodeSpringTissue = NodeSpringTissue_[None]
NodeSpringTissue_.__doc__ = (
    "Scalar-type template of :class:`NodeSpringTissue` over ``T`` in "
    "``[float, AutoDiffXd]``; ``NodeSpringTissue_[AutoDiffXd]`` is what "
    "``ToAutoDiffXd()`` returns."
)
