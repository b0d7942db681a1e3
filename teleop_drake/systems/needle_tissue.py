"""Needle–tissue interaction: bevel-tip forces, shaft friction, stick–slip cutting, FE coupling.

The tissue side of the RP2R needle of :mod:`teleop_drake.systems.needle`
(thesis §8.5.1, §8.6, Fig. 8.5). Three force sources act on the needle
(§8.6.1):

* **bevel-tip forces** ``P`` (along the shaft) and ``Q`` (across it),
  eqs. (8.17)–(8.18), :func:`~teleop_drake.systems.needle_forces.bevel_tip_forces`;
* **shaft friction** ``F_f = (C_n + b_n α̇) d``, eq. (8.15),
  :func:`~teleop_drake.systems.needle_forces.shaft_friction_force`;
* **FE tissue forces** ``F_w`` at the working nodes, eqs. (8.5)/(8.16),
  computed by :class:`NeedleTissueInteraction` from a
  :class:`~teleop_drake.tissue.model.TissueModel`.

All of them enter the plant as one generalized force ``τ = Σ J_iᵀ F_i``
(the ``G`` and ``F_f`` of (8.21)) through
``plant.get_applied_generalized_force_input_port()``, which avoids building
a list of ``ExternallyAppliedSpatialForce`` objects in Python at every
evaluation.

Conventions
-----------
World ``x``–``y`` plane, the needle enters through the top surface of the
tissue going down (world ``−y``), exactly as in
:mod:`teleop_drake.systems.needle`: a link at absolute angle ``φ`` points
along ``d(φ) = (sin φ, −cos φ)`` and its *left normal* is
``n(φ) = (cos φ, sin φ)`` (``d`` turned by +90°). With the needle going
down, ``n`` at ``φ = 0`` is world ``+x``.

* ``P`` acts on the tip along ``−d_tip`` (it resists insertion) and ``Q``
  along ``side · n_tip``. ``BevelTipConfig.side = +1`` (default) is a bevel
  whose sharp point lies on the ``+n`` side, i.e. whose face looks towards
  ``−n``: the tissue compressed on the face pushes the tip along the
  face's inward normal, i.e. across the shaft towards the point and away
  from the bevel's heel — "bevel-tip needles bend towards the bevel tip".
  At ``θ = 0`` a ``side = +1`` bevel therefore deflects the tip towards
  world ``+x`` whenever ``Q > 0`` (the usual case, ``β`` small).
* A symmetric tip (``kind="symmetric"``) has the same axial ``P`` and
  ``Q = 0``: its two half-bevels push equally to both sides.
* ``F_w`` is the force the needle applies **on the tissue**; the needle
  feels ``−F_w`` (as :class:`~teleop_drake.tissue.dynamics.ImplicitTissueStepper`).

The stick–slip cut model
------------------------
The cut-path nodes are visited in order, each *intact* → *stick* (attached
to the tip) → *cut* (on the shaft), and possibly *released*, by a periodic
event (:mod:`teleop_drake.systems.needle_cut_state` describes the rules);
the forces are smooth between events. The bevel face load follows the
embedding (the Notes of
:class:`~teleop_drake.systems.needle_tissue_evaluation.InteractionEvaluator`).

Coupling modes
--------------
Both modes share one form. Over an event period ``h`` (``time_step``)
the forces on the tissue along the constraint rows ``T`` (unit vectors on
the working nodes' DOFs) are, with ``S = (T G_h Tᵀ)⁻¹``,

.. math::

    λ = (T G_h Tᵀ)⁻¹ \\bigl(c(q) − T\\,u_b\\bigr),
    \\qquad G_h = E^T A_h^{-1} E,

with ``c(q)`` the prescribed components, ``E`` the cut-path columns of the
free DOFs, ``A_h`` a constant sparse matrix factored once and ``u_b`` the
displacement the tissue would reach with no constraint force:

* ``"static"`` — eq. (8.5) with ``F_nw = 0``: ``A_h = K`` and ``u_b = 0``,
  so ``G_h = K⁻¹`` restricted to the path and, for Cartesian rows,
  ``(T G_h Tᵀ)⁻¹`` is the condensed stiffness ``K_w1 − K_w2 K_nw2⁻¹ K_nw1``.
  No tissue state.
* ``"dynamic"`` — eq. (8.16) with the lumped ``M`` and ``C = c M`` of
  §8.6.2, integrated implicitly by Newmark's average-acceleration rule
  (``β = 1/4``, ``γ = 1/2``; unconditionally stable, so the stiff tissue,
  ``ω_max h`` of several units, costs one sparse solve per period), the
  same scheme as :class:`~teleop_drake.tissue.dynamics.ImplicitTissueStepper`.
  The displacement at the end of the step solves
  ``A' u_{k+1} = b' + E Tᵀ λ`` with ``A_h = K + M/(β h²) + γ C/(β h)``
  (factored once) and ``b = M ũ/(β h²) + C (γ ũ/(β h) − ṽ)`` from the
  Newmark predictors ``ũ = u_k + h v_k + (½ − β) h² a_k``,
  ``ṽ = v_k + (1 − γ) h a_k``; the primes remove the inertia and damping
  of the constrained components themselves (the ``M_w1 ü_w`` and
  ``C_w1 u̇_w`` of (8.16), which would need the needle's acceleration and,
  carried as an implicit spring ``M/(β h²)``, make the needle–tissue
  coupling unstable for node masses comparable to the links'), by a
  Woodbury update of the rows: ``G_h' = G_h + G_h Tᵀ Y T G_h`` with
  ``Y = (D⁻¹ − T G_h Tᵀ)⁻¹`` and ``D`` the removed diagonal. So
  ``u_b = A'⁻¹ b'``. The discrete tissue state ``[u, v, a]`` (free DOFs)
  is completed at each event with the needle configuration at that
  instant, ``u_{k+1} = u_b + A'⁻¹ E Tᵀ λ``.

During a period the needle feels ``λ = S (c(q(t)) − r(t))``, with the row
anchor ``r(t)`` running linearly from ``r_k`` (the value that continues the
force at the start of the step, ``λ(t_k) = λ_k``) to ``T u_b`` (at the end
of the step: exactly the Newmark step's constraint force for the
configuration reached). The force is continuous, implicit in the tissue
and instantaneous in the needle: no sample of delay.

Between events, the needle's generalized force is the affine model
``τ(q, v) ≈ τ_k + A_k (q − q_k) + B_k (v − v_k)`` about the state at the
last event, with ``A_k = −G_qᵀ S G_q`` the tissue stiffness seen through
the constraint Jacobian ``G_q = ∂c/∂q`` and ``B_k`` the viscous slope of
the friction (8.15). It is exact at every event (``τ_k`` is the full
evaluation) and leaves out, within a period, the change of the Jacobians,
of the tip forces' direction and of the friction's direction: terms of the
size of the configuration change over one period times the forces. The
model's coefficients are this system's discrete state (``force_matrix``
and ``force_offset`` outputs), and the product runs in Drake's C++
(:func:`AddNeedleTissueForce`), so the integrator's derivative evaluations
call no Python. The full evaluation at any state is the
``generalized_force`` output.

The friction (8.15) acts along each link inside the tissue, in proportion
to the length of that link beyond the entry channel, at the link's distal
node (a force along a rigid link's axis gives the same generalized force
wherever it acts on the axis). Karnopp's stick band ``|α̇| < v_s`` is
replaced by a linear ramp (see
:func:`~teleop_drake.systems.needle_forces.shaft_friction_force`).

Deviations from the text, and why
---------------------------------
* §8.6.2 *replaces* the stick node's FE forces at the tip by ``P`` and ``Q``;
  here they are *added* (the FE reaction of §8.5.1 kept), so the work the
  tip does dragging its node is the energy the tissue stores, and the
  insertion force shows the stick build-up that the cut threshold acts on.
* The friction uses ``α̇`` for every link, as (8.15) is written, not each
  link's own axial slip speed.
* The cut path stays the mesh line in the material frame (no re-meshing):
  lateral deflection lives in the frozen offsets and the tissue strain.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.5.1 eq. (8.5),
§8.6.1 eqs. (8.14)–(8.15), §8.6.2 eq. (8.16) and Fig. 8.5, §8.6.3
eqs. (8.17)–(8.18) and Fig. 8.6; the bevel model is thesis ref. [116]
(Misra et al.), the working-node FE coupling and stick–slip thesis ref.
[37], the simplified Karnopp friction thesis ref. [130]. D. Karnopp,
"Computer simulation of stick-slip friction in mechanical dynamic systems",
J. Dyn. Syst. Meas. Control 107, 1985 (the stick band).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Integrator,
    LinearTransformDensity,
    Multiplexer,
)

from teleop_drake.systems.needle import NeedleConfig
from teleop_drake.systems.needle_cut_state import (
    PER_NODE,
    advance_cut_state,
    cut_structure,
)
from teleop_drake.systems.needle_forces import (
    BevelTipConfig,
    ShaftFrictionConfig,
    tip_forces,
)
from teleop_drake.systems.needle_kinematics import NeedleKinematics
from teleop_drake.systems.needle_tissue_evaluation import (
    InteractionEvaluator,
    StepCoupling,
)
from teleop_drake.tissue.path_coupling import PathCoupling
from teleop_drake.validation import check_real

__all__ = [
    "COUPLING_MODES",
    "SUMMARY_FIELDS",
    "AddNeedleTissueForce",
    "InteractionConfig",
    "NeedleTissueInteraction",
]

COUPLING_MODES = ("static", "dynamic")
"""Tissue coupling modes of :class:`InteractionConfig`."""

SUMMARY_FIELDS = (
    "insertion_resistance",
    "friction_force",
    "tip_axial_force",
    "tip_lateral_force",
    "contact_length",
    "cut_count",
    "stick_node",
    "bevel_embedded_length",
)
"""Entries of the ``interaction`` output port, in order (see the class docstring)."""


@dataclass
class InteractionConfig:
    """Parameters of :class:`NeedleTissueInteraction`.

    Attributes
    ----------
    tip : BevelTipConfig
        Tip geometry (bevel or symmetric).
    friction : ShaftFrictionConfig
        Shaft friction (8.15).
    cutting_force : float
        ``F_cut`` (N), > 0: the push of the tip on its stick node, along the
        tip heading, at which the node is cut (stick → slip). The default,
        0.05 N, stays below the ~0.1 N at which the thesis's flexible needle
        (``k_b = 5e-3 N·m/rad``, 50 mm links) buckles outside the tissue.
    coupling : str
        ``"static"`` or ``"dynamic"`` (module docstring).
    time_step : float
        Period ``h`` (s), > 0, of the engage/cut/release event, of the
        needle force model and, for ``"dynamic"``, the Newmark step of the
        tissue. A cut is detected at most one period late, overshooting
        ``F_cut`` by at most about ``k_tip · α̇ · time_step`` (2e-3 N for
        ``k_tip = 200 N/m``, 10 mm/s, 1 ms).
    """

    tip: BevelTipConfig = field(default_factory=BevelTipConfig)
    friction: ShaftFrictionConfig = field(default_factory=ShaftFrictionConfig)
    cutting_force: float = 0.05  # N
    coupling: str = "static"  # "static" | "dynamic"
    time_step: float = 1e-3  # s


def _check_params(params):
    if not isinstance(params, InteractionConfig):
        raise TypeError(
            f"params must be InteractionConfig; got {type(params).__name__}"
        )
    P, Q = tip_forces(params.tip)
    fr = params.friction
    cn = check_real(
        "friction.static_coefficient", fr.static_coefficient, low=0.0, unit="N/m"
    )
    bn = check_real(
        "friction.viscous_coefficient", fr.viscous_coefficient, low=0.0, unit="N·s/m²"
    )
    vs = check_real(
        "friction.stick_velocity", fr.stick_velocity, low=0.0, strict=True, unit="m/s"
    )
    fcut = check_real(
        "cutting_force", params.cutting_force, low=0.0, strict=True, unit="N"
    )
    if params.coupling not in COUPLING_MODES:
        raise ValueError(
            f"coupling must be one of {COUPLING_MODES}; got {params.coupling!r}"
        )
    time_step = check_real(
        "time_step", params.time_step, low=0.0, strict=True, unit="s"
    )
    return P, Q, cn, bn, vs, fcut, time_step


class NeedleTissueInteraction(LeafSystem):
    """Needle–tissue forces with stick–slip cutting and an FE tissue (thesis §8.5.1, §8.6).

    The model is described in the module docstring: bevel-tip forces
    (8.17)–(8.18), shaft friction (8.15), and the FE tissue (8.5) (static
    coupling) or (8.16) (dynamic coupling, Newmark), with the cut-path
    nodes visited in order by one periodic event.

    Ports
    -----
    * input ``needle_state`` (2 nq): the plant state ``[q, v]`` (plant order,
      :func:`~teleop_drake.systems.needle.needle_coordinate_names`).
    * output ``force_matrix`` (nq · 2 nq) and ``force_offset`` (nq): the
      affine force model ``τ = force_offset + F [q; v]`` about the last event
      (module docstring), ``F`` flattened column-major; both are discrete
      state (no feedthrough). :func:`AddNeedleTissueForce` turns them into
      the plant's generalized force.
    * output ``generalized_force`` (nq): the full evaluation of
      ``τ = Σ J_iᵀ F_i`` of every tissue force on the needle at the current
      state (N on ``α``, N·m on the angles); direct feedthrough from
      ``needle_state``. Equal to the affine model at every event.
    * output ``tissue_displacement`` (n_dofs): nodal displacements ``u`` (m)
      of the whole mesh, order ``[u_x0, u_y0, u_x1, …]`` (0 at fixed DOFs);
      for the dynamic coupling, those of the step that would end now.
    * output ``interaction`` (8): :data:`SUMMARY_FIELDS` —
      ``insertion_resistance`` (N, ``−τ_α``: the tissue's total force against
      the insertion joint, positive resisting), ``friction_force`` (N, ``F_f``
      of (8.15) summed over the links), ``tip_axial_force`` (N, total force
      of the tissue on the tip along ``−d_tip``), ``tip_lateral_force`` (N,
      along ``+n_tip``), ``contact_length`` ``d`` (m), ``cut_count``,
      ``stick_node`` (cut-path index, −1 if none), ``bevel_embedded_length``
      ``ℓ`` (m, the length of the bevel face loaded by tissue: the Notes of
      :class:`~teleop_drake.systems.needle_tissue_evaluation.InteractionEvaluator`).
    * output ``cut_state`` (2 + 7 N_p): ``[front, stick_node]``
      (``front``: the deepest tip depth reached, m) then per cut-path node
      ``[status, a_x, a_y, d_x, d_y, s, e]``
      (:data:`~teleop_drake.systems.needle_cut_state.NODE_STATUS`; the stick
      offset ``a`` (m); the channel axis ``d`` and station ``s`` (m) and the
      lateral offset ``e`` (m) of a cut node).

    State (all discrete, updated every ``time_step`` s at offset 0):
    ``cut`` (2 + 7 N_p: the ``cut_state`` output, whose front changes at
    every event and whose nodes change when a node changes status),
    ``force_matrix``, ``force_offset``, ``rows``
    (the constraint rows' ``m × m`` matrices, recomputed when the nodes
    change) and, for ``coupling="dynamic"``, the tissue ``[u, v, a]`` at the
    last event with the unconstrained step ``u_b`` from it (``4 n_free``: m,
    m/s, m/s², m; initially at rest, undeformed) and the step's start
    ``[t_k, r_k]`` (``3 + N_p``). Before the
    first event (``t = 0``, which the Simulator runs before it integrates)
    the force model is zero.

    Parameters
    ----------
    needle : NeedleConfig
        Needle parameters (kinematics).
    tissue : TissueModel
        The assembled tissue (:func:`~teleop_drake.tissue.model.assemble_tissue`).
    path_nodes : array_like of int
        Cut-path nodes in the order the tip meets them (top first, e.g.
        :func:`~teleop_drake.tissue.mesh.nodes_along_line`); all must be free.
    params : InteractionConfig
        Tip, friction, cutting threshold, coupling mode and event period.

    Notes
    -----
    The forces at one state are evaluated by
    :class:`~teleop_drake.systems.needle_tissue_evaluation.InteractionEvaluator`.
    ``G_h`` comes from one sparse LU of ``A_h`` over the free DOFs; for
    Cartesian rows and ``A_h = K``, ``(T G_h Tᵀ)⁻¹`` is the condensed
    stiffness ``K_w1 − K_w2 K_nw2⁻¹ K_nw1`` of (8.5), because
    ``(K⁻¹)_ww = (K_w1 − K_w2 K_nw2⁻¹ K_nw1)⁻¹``. Both Newmark schemes' fixed
    point for a needle at rest is that static condensation.

    The system is ``float`` only (no ``AutoDiffXd``): ``Linearize`` of the
    whole insertion diagram is not available; the controllability analysis
    uses the plant with :class:`~teleop_drake.systems.node_spring_tissue.NodeSpringTissue`.
    """

    def __init__(self, needle, tissue, path_nodes, params):
        super().__init__()
        if not isinstance(needle, NeedleConfig):
            raise TypeError(f"needle must be NeedleConfig; got {type(needle).__name__}")
        self._P, self._Q, self._cn, self._bn, self._vs, self._fcut, time_step = (
            _check_params(params)
        )
        self._kin = NeedleKinematics(needle)
        self._params = params
        nq = self._kin.nq
        self._nq = nq
        self._dynamic = params.coupling == "dynamic"
        fe = PathCoupling(tissue, path_nodes, time_step if self._dynamic else None)
        self._fe = fe
        self._path = np.asarray(path_nodes).astype(np.intp)
        self._np = self._path.size
        self._X = tissue.mesh.nodes[self._path].copy()  # (N_p, 2) reference positions
        self._path_dofs = fe.path_dofs
        self._n_dofs = tissue.n_dofs
        self._free = fe.free
        self._nf = fe.n_free
        self._path_free = fe.path_free  # (N_p, 2) positions in free vector
        if not self._dynamic:  # (N_p, 2, 2 N_p): path displacements per path force
            self._H_path = fe.H[fe.path_dofs].reshape(self._np, 2, -1)

        self._eval = InteractionEvaluator(
            self._kin,
            params,
            (self._P, self._Q, self._cn, self._bn, self._vs),
            fe,
            self._X,
        )

        # [front, stick node, per node …]: the cut_state output
        cut0 = np.zeros(2 + PER_NODE * self._np)
        cut0[1] = -1.0
        self._cut_index = self.DeclareDiscreteState(BasicVector(cut0))
        # the force model's input: [q, v] (static) or [q, v, t] (dynamic)
        self._model_inputs = 2 * nq + (1 if self._dynamic else 0)
        self._matrix_index = self.DeclareDiscreteState(nq * self._model_inputs)
        self._offset_index = self.DeclareDiscreteState(nq)
        # the rows' m × m matrices (A, S; dynamic also X, Y), m ≤ 2 + N_p,
        # computed when the nodes change (_row_matrices)
        self._m_max = 2 + self._np
        self._n_row_matrices = 4 if self._dynamic else 2
        self._rows_index = self.DeclareDiscreteState(
            self._n_row_matrices * self._m_max * self._m_max
        )
        self._state_input = self.DeclareVectorInputPort("needle_state", 2 * nq)
        if self._dynamic:
            # [u, v, a] at the last event and u_b of the step from it
            self._tissue_index = self.DeclareDiscreteState(4 * self._nf)
            # [t_k, r_k (one per constraint row, at most 2 + N_p)]: the step's start
            self._start_index = self.DeclareDiscreteState(3 + self._np)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self.Update
        )
        ticket = self.discrete_state_ticket
        # (bytes of a nodes state, its CutStructure): _cut_structure
        self._structure_memo = (None, None)
        eval_deps = {
            self.input_port_ticket(self._state_input.get_index()),
            ticket(self._cut_index),
        }
        if self._dynamic:
            self._step_cache = self.DeclareCacheEntry(
                description="Newmark predictors of the tissue state",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(object()),
                    calc=lambda context, value: value.set_value(
                        self._fe.predict(
                            context.get_discrete_state(self._tissue_index).get_value(),
                            solve=False,
                        )
                    ),
                ),
                prerequisites_of_calc={ticket(self._tissue_index)},
            )
            eval_deps |= {
                ticket(self._tissue_index),
                ticket(self._start_index),
                self.time_ticket(),
            }
        self._cache = self.DeclareCacheEntry(
            description="needle-tissue evaluation",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(object()), calc=self._CalcEvaluation
            ),
            prerequisites_of_calc=eval_deps,
        )
        deps = {self._cache.ticket()}
        self._matrix_output = self.DeclareStateOutputPort(
            "force_matrix", self._matrix_index
        )
        self._offset_output = self.DeclareStateOutputPort(
            "force_offset", self._offset_index
        )
        self._force_output = self.DeclareVectorOutputPort(
            "generalized_force",
            nq,
            self.CalcGeneralizedForce,
            prerequisites_of_calc=deps,
        )
        self._displacement_output = self.DeclareVectorOutputPort(
            "tissue_displacement",
            tissue.n_dofs,
            self.CalcTissueDisplacement,
            prerequisites_of_calc=deps,
        )
        self._summary_output = self.DeclareVectorOutputPort(
            "interaction",
            len(SUMMARY_FIELDS),
            self.CalcInteraction,
            prerequisites_of_calc=deps,
        )
        self._cut_state_output = self.DeclareStateOutputPort(
            "cut_state", self._cut_index
        )

    # ---- accessors ------------------------------------------------------
    def get_needle_state_input_port(self):
        """Return the ``needle_state`` input port."""
        return self._state_input

    def get_force_matrix_output_port(self):
        """Return the ``force_matrix`` output port (``F`` of the affine model, column-major)."""
        return self._matrix_output

    def get_force_offset_output_port(self):
        """Return the ``force_offset`` output port (``τ_0`` of the affine model)."""
        return self._offset_output

    def get_generalized_force_output_port(self):
        """Return the ``generalized_force`` output port (the full evaluation)."""
        return self._force_output

    def get_tissue_displacement_output_port(self):
        """Return the ``tissue_displacement`` output port."""
        return self._displacement_output

    def get_interaction_output_port(self):
        """Return the ``interaction`` output port (:data:`SUMMARY_FIELDS`)."""
        return self._summary_output

    def get_cut_state_output_port(self):
        """Return the ``cut_state`` output port ``[front, stick_node, per node …]``."""
        return self._cut_state_output

    @property
    def path_nodes(self):
        """Cut-path node indices, in visiting order (a copy)."""
        return self._path.copy()

    @property
    def coupling(self):
        """``"static"`` or ``"dynamic"``."""
        return self._params.coupling

    @property
    def tip_force_magnitudes(self):
        """``(P, Q)`` (N) of the tip, :func:`tip_forces`."""
        return self._P, self._Q

    def free_dofs(self):
        """Free tissue DOFs, the order of the dynamic tissue state (a copy)."""
        return self._free.copy()

    def set_cut_state(self, context, cut_state):
        """Set the ``front`` and ``nodes`` state of ``context`` from a ``cut_state`` vector.

        Parameters
        ----------
        context : Context
            This system's context.
        cut_state : array_like, shape (2 + 7 N_p,)
            The layout of the ``cut_state`` output.
        """
        x = np.asarray(cut_state, dtype=float)
        if x.shape != (2 + PER_NODE * self._np,):
            raise ValueError(
                f"cut_state must have shape ({2 + PER_NODE * self._np},); got {x.shape}"
            )
        context.SetDiscreteState(self._cut_index, x)
        context.SetDiscreteState(
            self._rows_index, self._row_matrices(self._structure(x[1:]))
        )

    def set_tissue_state(self, context, displacement, velocity, acceleration):
        """Set the dynamic tissue state ``[u, v, a]`` (free DOFs) of ``context``.

        Parameters
        ----------
        context : Context
            This system's context (``coupling="dynamic"``).
        displacement, velocity, acceleration : array_like, shape (n_free,)
            ``u`` (m), ``v`` (m/s), ``a`` (m/s²) in the order of :meth:`free_dofs`.
        """
        if not self._dynamic:
            raise ValueError("set_tissue_state needs coupling='dynamic'")
        x = np.concatenate(
            [
                np.asarray(a, dtype=float).ravel()
                for a in (displacement, velocity, acceleration)
            ]
        )
        if x.shape != (3 * self._nf,):
            raise ValueError(
                f"displacement, velocity, acceleration must each have shape "
                f"({self._nf},)"
            )
        context.SetDiscreteState(
            self._tissue_index, np.concatenate([x, self._fe.predict(x).u_b])
        )

    def tissue_state(self, values):
        """``(u, v, a)`` (free DOFs) of a context's or an update's discrete values."""
        x = values.get_vector(self._tissue_index).CopyToVector()
        nf = self._nf
        return x[:nf], x[nf : 2 * nf], x[2 * nf : 3 * nf]

    # ---- the evaluation -------------------------------------------------
    def _CalcEvaluation(self, context, value):
        x = self._state_input.Eval(context)
        cut = context.get_discrete_state(self._cut_index).CopyToVector()
        st = self._cut_structure(cut[1:], context)
        coupling = None
        if self._dynamic:
            start = context.get_discrete_state(self._start_index).get_value()
            s = (context.get_time() - start[0]) / self._fe.h
            coupling = StepCoupling(
                self._step_cache.Eval(context),
                s,
                start[1 : 1 + st.rows_node.size],
                None,
            )
        ev = self._eval.evaluate(x, cut.item(0), st, coupling)
        # the event reads its inputs from here (each context accessor costs
        # microseconds)
        ev.needle_state, ev.cut_state = x, cut
        value.set_value(ev)

    def _cut_structure(self, nodes_state, context):
        """The :class:`CutStructure` of a ``nodes`` state, from the ``rows`` state of ``context``.

        The structure is a function of the ``nodes`` vector alone (the
        ``rows`` state holds the matrices computed from it, written with it),
        which changes only when a node changes status, while every event
        changes the front beside it: the last structure is kept with the
        bytes of its ``nodes`` vector and returned while they are equal.
        """
        key = nodes_state.tobytes()
        memo_key, st = self._structure_memo
        if memo_key != key:
            rows = context.get_discrete_state(self._rows_index).get_value()
            st = self._structure(nodes_state, rows)
            self._structure_memo = (key, st)
        return st

    def _structure(self, nodes_state, stored=None):
        """The :class:`CutStructure` of the ``nodes`` state.

        ``stored``: the ``rows`` discrete state holding its matrices
        (:meth:`_row_matrices`); computed here if ``None``.
        """
        st = cut_structure(nodes_state, self._X)
        m = st.rows_node.size
        if not m:
            return st
        if stored is None:
            st.A, st.S, st.X, st.Y, st.d_row, st.c_row = self._fe.row_matrices(
                st.rows_node, st.T
            )
            return st
        # copies: the structure outlives the context values it was read from
        blocks = stored.reshape(self._n_row_matrices, self._m_max, self._m_max)[
            :, :m, :m
        ].copy()
        st.A, st.S = blocks[0], blocks[1]
        if self._dynamic:
            st.X, st.Y = blocks[2], blocks[3]
            st.d_row, st.c_row = self._fe.row_damping(st.rows_node)
        return st

    def _row_matrices(self, st):
        """The ``rows`` discrete state of a structure: ``A, S[, X, Y]`` padded to ``m_max``."""
        out = np.zeros((self._n_row_matrices, self._m_max, self._m_max))
        m = st.rows_node.size
        if m:
            mats = (st.A, st.S, st.X, st.Y) if self._dynamic else (st.A, st.S)
            for i, M in enumerate(mats):
                out[i, :m, :m] = M
        return out.ravel()

    # ---- outputs --------------------------------------------------------
    def CalcGeneralizedForce(self, context, output):
        """Output ``τ`` (nq): the tissue's generalized force on the plant (full evaluation)."""
        output.SetFromVector(self._cache.Eval(context).tau)

    def CalcInteraction(self, context, output):
        """Output the :data:`SUMMARY_FIELDS` vector."""
        output.SetFromVector(self._cache.Eval(context).summary)

    def _free_displacement(self, ev):
        """Free-DOF displacements (m) at ``ev``: ``u_b + H f_path`` (``u_b = 0`` static)."""
        if ev.u_b is None:
            return self._fe.H_free @ ev.f_path
        return ev.u_b + self._fe.H_free @ ev.f_tissue

    def CalcTissueDisplacement(self, context, output):
        """Output the nodal displacements ``u`` (m) of the whole mesh."""
        ev = self._cache.Eval(context)
        if self._dynamic:
            u = np.zeros(self._n_dofs)
            u[self._free] = self._free_displacement(ev)
        else:
            u = self._fe.H @ ev.f_path
        output.SetFromVector(u)

    # ---- the event ------------------------------------------------------
    def Update(self, context, discrete_state):
        """The periodic event: tissue step (dynamic), engage/cut/release, force model."""
        ev = self._cache.Eval(context)
        x, cut = ev.needle_state, ev.cut_state
        front, nodes_state = cut.item(0), cut[1:]
        old_nodes = nodes_state
        if self._dynamic:
            # complete the Newmark step with the configuration at this instant
            old = self._step_cache.Eval(context)
            u = self._free_displacement(ev)
            a, v = self._fe.complete(old, u)
            tissue = np.concatenate([u, v, a])
            path_u = u[self._path_free]  # (N_p, 2), the tissue now
            step = self._fe.predict(tissue)
            discrete_state.get_mutable_vector(self._tissue_index).SetFromVector(
                np.concatenate([tissue, step.u_b])
            )
            forces = ev.f_path.reshape(-1, 2)  # carried into the next step

            def position(_, k):
                return self._X[k] + path_u[k]

            now = ev

            def evaluate(front_, st):
                if st is now.structure:  # the same rows: the same state and forces
                    return self._eval.start_step(now, step)
                lam0 = (st.rows_dir * forces[st.rows_node]).sum(axis=1)
                return self._eval.evaluate(
                    x, front_, st, StepCoupling(step, 0.0, None, lam0)
                )
        else:

            def position(e, k):
                return self._X[k] + self._H_path[k] @ e.f_path

            def evaluate(front_, st):
                return self._eval.evaluate(x, front_, st)

        front, nodes_state, ev = advance_cut_state(
            x[self._nq :],
            front,
            nodes_state,
            ev,
            position,
            lambda front_, xd: evaluate(
                front_, ev.structure if xd is None else self._structure(xd)
            ),
            final=not self._dynamic,
            cutting_force=self._fcut,
            needle_length=self._kin.n * self._kin.L,
        )
        cut_state = discrete_state.get_mutable_vector(self._cut_index)
        if nodes_state is old_nodes:
            cut_state.SetAtIndex(0, front)
        else:
            cut_state.SetFromVector(np.concatenate(([front], nodes_state)))
            discrete_state.get_mutable_vector(self._rows_index).SetFromVector(
                self._row_matrices(ev.structure)
            )
            self._structure_memo = (nodes_state.tobytes(), ev.structure)
        # the affine force model about (q_k, v_k[, t_k]): F's columns (F is
        # stored column-major) written in place, τ_0 = τ_k − F w_k
        nq = self._nq
        columns = (
            discrete_state.get_mutable_vector(self._matrix_index)
            .get_mutable_value()
            .reshape(self._model_inputs, nq)
        )
        columns[:] = 0.0
        columns[:nq] = ev.stiffness.T
        columns[nq + self._kin.i_alpha] = ev.force_gradient
        offset = ev.tau - (
            ev.stiffness @ x[:nq] + ev.force_gradient * x.item(nq + self._kin.i_alpha)
        )
        if self._dynamic:
            t = context.get_time()
            start = np.zeros(3 + self._np)
            start[0] = t
            if ev.anchor is not None:
                start[1 : 1 + ev.anchor.size] = ev.anchor
                columns[-1] = ev.Gq.T @ (ev.structure.S @ ev.anchor_rate)
                offset -= columns[-1] * t
            discrete_state.get_mutable_vector(self._start_index).SetFromVector(start)
        discrete_state.get_mutable_vector(self._offset_index).SetFromVector(offset)


def AddNeedleTissueForce(builder, interaction, needle_state, generalized_force_input):
    """Add the C++ product ``τ = τ_0 + F w`` of the interaction's force model.

    A ``LinearTransformDensity`` (``w_out = A w_in + b``, with ``A`` and ``b``
    from input ports; its density output is unused) evaluates the affine
    model of :class:`NeedleTissueInteraction` at every derivative
    evaluation without calling Python (module docstring). Its input ``w`` is
    the plant state ``[q, v]``; for the dynamic coupling also the time
    ``t``, from a clock (an ``Integrator`` of a constant 1, so simulations
    start at ``t = 0``).

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the systems (named ``"tissue_force"`` and, dynamic,
        ``"clock"``, ``"clock_rate"``, ``"force_model_input"``).
    interaction : NeedleTissueInteraction
        Already added to ``builder``; its ``force_matrix`` and
        ``force_offset`` outputs are connected.
    needle_state : OutputPort
        The plant state ``[q, v]`` (also the interaction's input).
    generalized_force_input : InputPort
        Where ``τ`` goes (the plant's applied generalized force input).

    Returns
    -------
    LinearTransformDensity
        The added product.
    """
    nq = interaction.get_force_offset_output_port().size()
    n_in = interaction.get_force_matrix_output_port().size() // nq
    force = builder.AddNamedSystem(
        "tissue_force", LinearTransformDensity(RandomDistribution.kGaussian, n_in, nq)
    )
    if n_in == 2 * nq:
        builder.Connect(needle_state, force.get_input_port_w_in())
    else:
        rate = builder.AddNamedSystem("clock_rate", ConstantVectorSource([1.0]))
        clock = builder.AddNamedSystem("clock", Integrator(1))
        mux = builder.AddNamedSystem("force_model_input", Multiplexer([2 * nq, 1]))
        builder.Connect(rate.get_output_port(), clock.get_input_port())
        builder.Connect(needle_state, mux.get_input_port(0))
        builder.Connect(clock.get_output_port(), mux.get_input_port(1))
        builder.Connect(mux.get_output_port(), force.get_input_port_w_in())
    builder.Connect(
        interaction.get_force_matrix_output_port(), force.get_input_port_A()
    )
    builder.Connect(
        interaction.get_force_offset_output_port(), force.get_input_port_b()
    )
    builder.Connect(force.get_output_port_w_out(), generalized_force_input)
    return force
