"""RP2R robot–needle ``MultibodyPlant`` and its planar kinematics (thesis §8.5–8.7).

The needle of Fig. 8.4(a) is a chain of ``n_links`` rigid links of length
``L``. The mass of each link sits at its distal end (§8.6.1). The links are
joined by unactuated pseudo joints with torsional springs ``kb``. A
two-joint robot holds the needle base: an insertion (prismatic) joint driven
by ``F_in`` and a base rotation (revolute) joint driven by ``τ_in``, eq. (8.19).

Conventions (kept everywhere in the package)
--------------------------------------------
* Planar motion in the world ``x``–``y`` plane. Every rotation is about the
  world ``+z`` axis, counter-clockwise positive. Gravity is off.
* The insertion direction at ``θ = 0`` is world ``−y``: the needle enters
  the tissue from the top, going down. A link at absolute angle ``φ`` points
  along ``d(φ) = (sin φ, −cos φ)``; its left normal is
  ``n(φ) = (cos φ, sin φ) = ∂d/∂φ``. The thesis's frame ``(x_t, y_t)`` of
  Fig. 8.3, with ``y_t`` pointing down into the tissue, is ``(x, −y)``.
* Link ``k`` (1-based) has absolute angle ``φ_k = θ + γ_1 + … + γ_{k−1}``.
  The tip heading is ``φ_n``, measured from ``−y`` counter-clockwise.
* Node ``k`` is the distal end of link ``k``, where its mass sits; node
  ``n`` is the tip. ``p_k = b + L (d(φ_1) + … + d(φ_k))`` with ``b`` the
  needle base (the proximal end of link 1).
* ``base_order="PR"`` (default): world –P(−y)→ carriage –R(z)→ link 1. At
  ``α = 0`` the base is at the world origin, and ``b = (0, −α)``.
  ``base_order="RP"``: world –R(z) about a fixed pivot at the origin→ pivot
  arm –P(along the arm)→ carriage, welded to link 1; ``b = α d(θ)``.
* Generalized positions are in the **plant's** order, which is the order of
  the joints along the tree: ``[α, θ, γ_1, …]`` for ``"PR"`` and
  ``[θ, α, γ_1, …]`` for ``"RP"`` (Drake numbers the pivot joint first).
  :func:`needle_coordinate_names` gives the order. ``v = q̇`` for every joint.
* The actuation input is ``u = [F_in (N), τ_in (N·m)]`` in both orders.

The kinetic energy (8.2) is exact for neither fixed-joint order
---------------------------------------------------------------
Eq. (8.2), ``K = ½ Σ m (α̇² + i² L² θ̇²) + (3/2) I θ̇²``, comes from the
displacement ``δp_i = δα d(θ) + i L δθ n(θ)`` (the line above (8.2), in the
thesis frame). That is the velocity of a base that slides along the
needle's own current axis, ``ḃ = α̇ d(θ)``. This constraint is not
holonomic: with ``b = (b_x, b_y)`` the fields ``X_α = d(θ)·∂_b`` and
``X_θ = ∂_θ`` have the bracket ``[X_θ, X_α] = n(θ)·∂_b``, which is
independent of both, so no base position ``b(α, θ)`` has this velocity. (It
is the unicycle; α is "the sum of the needle displacements in the
direction of its base link", as the text below (8.4) says.) With a fixed
joint order the mass velocities are

* ``"PR"``: ``ṗ_i = −α̇ e_y + i L θ̇ n(θ)``, so
  ``K = ½ Σ m (α̇² + i² L² θ̇² − 2 i L α̇ θ̇ sin θ) + (3/2) I θ̇²``.
  The diagonal of the rigid mass matrix is exactly that of (8.3)–(8.4)
  (plus the carriage mass on ``α``). The cross term
  ``M_αθ = −(Σ i) m L sin θ`` (``−6 m L sin θ`` for three links) is absent
  from (8.3)–(8.4); it vanishes only at ``θ = 0``.
* ``"RP"``: ``ṗ_i = α̇ d(θ) + (α + i L) θ̇ n(θ)``, so
  ``K = ½ Σ m (α̇² + (α + i L)² θ̇²) + (3/2) I θ̇²`` (plus the carriage).
  The mass matrix is diagonal, like (8.3)–(8.4), but ``M_θθ`` depends on
  ``α`` and there is a centrifugal force ``m (α + i L) θ̇²`` along the
  needle. It reduces to (8.2) only at ``α = 0``.

The default is ``"PR"``. It keeps the insertion axis fixed (the needle
enters at the top and goes down), puts the rotation at the needle base as
§8.6.1 describes (a force "along" and a torque "about the needle base"),
reproduces the rotational inertia ``14 m L² + 3 I`` of (8.4) exactly and
differs from (8.3)–(8.4) by one configuration-dependent cross term. The
carriage is a real body that (8.3) omits; set ``carriage_mass`` small to
approach (8.3).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.5 eqs. (8.2)–(8.4),
§8.6.1 Fig. 8.4 and eq. (8.14), §8.7 eqs. (8.19)–(8.22) and §8.7.2.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    RevoluteJoint,
    RevoluteSpring,
    RotationalInertia,
    SpatialInertia,
    WeldJoint,
)

__all__ = [
    "VISUAL_RADIUS",
    "AddNeedlePlant",
    "MakeNeedlePlant",
    "NeedleConfig",
    "NeedlePlantHandles",
    "needle_coordinate_names",
    "validate_needle_config",
]

_BASE_ORDERS = ("PR", "RP")


@dataclass
class NeedleConfig:
    """Parameters of the RP2R robot–needle model (thesis Fig. 8.4(a), eq. (8.14)).

    The defaults are the **thesis preset**: three links (§8.5) joined by
    pseudo joints of ``kb = 5000 µN·m/rad`` (§8.7.2, from its ref. [60]).
    The thesis gives no link length or mass ("realistic system parameters
    [73]"); the defaults are a 150 mm needle in three 50 mm links of 0.25 g
    (the mass of a solid steel wire of about 0.9 mm diameter). The angular
    spring model discretises a beam of flexural rigidity ``EI`` with
    ``kb = EI / L`` (the moment ``EI κ`` at curvature ``κ ≈ γ / L``), so the
    thesis preset is a needle of ``EI = kb L = 2.5e-4 N·m²``: a solid steel
    wire of :func:`~teleop_drake.systems.needle_presets.solid_wire_diameter`
    ``≈ 0.40 mm``, about 26× softer in bending than the 0.9 mm wire its mass
    implies. :func:`~teleop_drake.systems.needle_presets.refine_needle` keeps
    that needle (``EI``, length, mass per length) in more links;
    :func:`~teleop_drake.systems.needle_presets.tube_needle` builds a physical
    preset from a needle gauge.

    Attributes
    ----------
    n_links : int
        Number of needle links ``n`` ≥ 1 (3, §8.5: "a 3-segment needle
        model"). There are ``n − 1`` pseudo joints.
    link_length : float
        ``L`` (m), > 0. Default 0.05.
    link_mass : float
        ``m`` (kg), > 0, concentrated at the distal end of each link
        (§8.6.1). Default 2.5e-4.
    link_inertia : float
        ``I`` (kg·m²), > 0: central moment of inertia about ``z`` of each
        link's distal mass, the ``I`` of (8.2)/(8.4). It only has to be
        positive for a valid body; the default 2.5e-11 is ``m r²/2`` of a
        0.9 mm wire cross-section, negligible against ``m L² = 6.25e-7``.
    bending_stiffness : float
        ``kb`` (N·m/rad), > 0, of every pseudo-joint spring. Default 5e-3
        (§8.7.2: ``kb = 5000 µN·m/rad``).
    pseudo_joint_damping : float
        Viscous damping (N·m·s/rad), ≥ 0, of every pseudo joint. Default
        2e-6.
    carriage_mass : float
        Mass (kg), > 0, of the robot carriage that holds the needle base.
        Default 0.2. (8.3) has no carriage.
    insertion_damping : float
        Viscous damping (N·s/m), ≥ 0, of the insertion joint. Default 2.0.
        Shaft friction (8.15) is a tissue force, not this.
    rotation_damping : float
        Viscous damping (N·m·s/rad), ≥ 0, of the base rotation joint.
        Default 1e-4.
    rigid : bool
        ``True`` welds the links together (no pseudo joints): the rigid
        needle of §8.5, ``nq = nv = 2`` (the 4-state model (8.6)).
    base_order : str
        ``"PR"`` (default) or ``"RP"``; see the module docstring.
    hub_inertia : float
        Rotational inertia (kg·m²), ≥ 0, about ``z`` at the needle base of
        the hub and holder turned by the base rotation joint (added to
        link 1). Default 0: the thesis model (8.4) has none.
    """

    n_links: int = 3  # -, §8.5
    link_length: float = 0.05  # m
    link_mass: float = 2.5e-4  # kg
    link_inertia: float = 2.5e-11  # kg·m², m r²/2 of a 0.9 mm wire
    bending_stiffness: float = 5e-3  # N·m/rad, §8.7.2 (5000 µN·m/rad)
    pseudo_joint_damping: float = 2e-6  # N·m·s/rad
    carriage_mass: float = 0.2  # kg
    insertion_damping: float = 2.0  # N·s/m
    rotation_damping: float = 1e-4  # N·m·s/rad
    rigid: bool = False  # -, True: §8.5 rigid needle
    base_order: str = "PR"  # "PR" or "RP", module docstring
    hub_inertia: float = 0.0  # kg·m², holder at the base; 0 in (8.4)


@dataclass
class NeedlePlantHandles:
    """What :func:`MakeNeedlePlant` added to the plant.

    Attributes
    ----------
    model_instance : pydrake.multibody.tree.ModelInstanceIndex
        The model instance ``"rp2r_needle"`` holding everything below.
    insertion_joint : pydrake.multibody.tree.PrismaticJoint
        ``"insertion"``, coordinate ``α`` (m), actuated by ``F_in``.
    rotation_joint : pydrake.multibody.tree.RevoluteJoint
        ``"rotation"``, coordinate ``θ`` (rad), actuated by ``τ_in``.
    pseudo_joints : list of pydrake.multibody.tree.RevoluteJoint
        ``"pseudo1"`` … with coordinates ``γ_1`` … (rad); empty if rigid.
    link_bodies : list of pydrake.multibody.tree.RigidBody
        ``"link1"`` … ``"link{n}"``; body frame at the proximal end.
    carriage_body : pydrake.multibody.tree.RigidBody
        ``"carriage"``, the body moved by the insertion joint.
    node_frames : list of pydrake.multibody.tree.Frame
        ``"node1"`` … ``"node{n}"``: the distal end of each link, where its
        mass sits (``[0, −L, 0]`` in the link frame); the last is the tip.
    pivot_body : pydrake.multibody.tree.RigidBody or None
        ``"pivot_arm"`` for ``base_order="RP"``, ``None`` for ``"PR"``.
    """

    model_instance: object
    insertion_joint: object
    rotation_joint: object
    pseudo_joints: list = field(default_factory=list)
    link_bodies: list = field(default_factory=list)
    carriage_body: object = None
    node_frames: list = field(default_factory=list)
    pivot_body: object = None


def validate_needle_config(params):
    """Check a needle's parameters.

    Parameters
    ----------
    params : NeedleConfig
        The needle.

    Raises
    ------
    ValueError
        A field outside its range (the message names it and the range).
    """
    if int(params.n_links) != params.n_links or params.n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {params.n_links}")
    for name in (
        "link_length",
        "link_mass",
        "link_inertia",
        "bending_stiffness",
        "carriage_mass",
    ):
        value = getattr(params, name)
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    for name in (
        "pseudo_joint_damping",
        "insertion_damping",
        "rotation_damping",
        "hub_inertia",
    ):
        value = getattr(params, name)
        if not np.isfinite(value) or value < 0.0:
            raise ValueError(f"{name} must be finite and >= 0, got {value}")
    if params.base_order not in _BASE_ORDERS:
        raise ValueError(
            f"base_order must be one of {_BASE_ORDERS}, got {params.base_order!r}"
        )


def _point_mass_body_inertia(mass, inertia, p_BoBcm):
    """Spatial inertia about the body origin of a mass with central inertia."""
    return SpatialInertia.MakeFromCentralInertia(
        mass, p_BoBcm, RotationalInertia(inertia, inertia, inertia)
    )


def MakeNeedlePlant(params, *, builder=None, time_step=0.0, scene_graph=None):
    """Build and finalize the RP2R robot–needle ``MultibodyPlant`` (Fig. 8.4(a)).

    Parameters
    ----------
    params : NeedleConfig
        Geometry, masses, springs and damping; validated here.
    builder : pydrake.systems.framework.DiagramBuilder, optional
        If given, the plant is added to it (named ``"needle_plant"``). Either
        way the plant is **finalized** before returning: the needle needs no
        further bodies, and tissue forces enter through the plant's
        ``applied_generalized_force`` or ``applied_spatial_force`` input.
    time_step : float
        Plant time step (s), ≥ 0. ``0.0`` (default) is a continuous plant,
        which ``Linearize`` and the controllability tools need.
    scene_graph : pydrake.geometry.SceneGraph, optional
        If given (it must be in ``builder``), the plant registers as its
        geometry source with visual geometry only: a cylinder of
        :data:`VISUAL_RADIUS` along each link and a box for the carriage,
        and the plant's pose and query ports are connected, as
        ``AddMultibodyPlantSceneGraph`` does, so a ``MeshcatVisualizer``
        on ``scene_graph`` draws the needle.

    Returns
    -------
    plant : pydrake.multibody.plant.MultibodyPlant
        Finalized; ``nq = nv = 2 + (n − 1)`` (2 if rigid), ``nu = 2``,
        actuation ``u = [F_in (N), τ_in (N·m)]``, gravity off.
    handles : NeedlePlantHandles
        Joints, bodies and node frames.

    Notes
    -----
    Each link body has its frame at the proximal end and its axis along
    local ``−y``. Its inertia is a mass ``m`` at ``[0, −L, 0]`` with central
    moment ``I`` (§8.6.1: the mass of each link at its distal end). Pseudo
    joint ``k`` joins node ``k`` to link ``k + 1`` about ``z`` with a
    ``RevoluteSpring`` of stiffness ``kb`` and zero nominal angle, so its
    generalized force is ``−kb γ_k − b γ̇_k``. Only the insertion and
    rotation joints are actuated, in that order.
    """
    validate_needle_config(params)
    if not np.isfinite(time_step) or time_step < 0.0:
        raise ValueError(f"time_step must be finite and >= 0, got {time_step}")
    if scene_graph is not None and builder is None:
        raise ValueError("scene_graph needs the builder that holds it")
    plant = MultibodyPlant(time_step=time_step)
    plant.set_name("needle_plant")
    if builder is not None:
        builder.AddSystem(plant)
    if scene_graph is not None:
        plant.RegisterAsSourceForSceneGraph(scene_graph)
    handles = _populate(plant, params)
    if scene_graph is not None:
        _register_visuals(plant, handles, params)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    if scene_graph is not None:
        builder.Connect(
            plant.get_geometry_pose_output_port(),
            scene_graph.get_source_pose_port(plant.get_source_id()),
        )
        builder.Connect(
            scene_graph.get_query_output_port(), plant.get_geometry_query_input_port()
        )
    return plant, handles


VISUAL_RADIUS = 0.45e-3
"""Radius (m) of the needle's visual cylinders (a 0.9 mm wire; drawing only)."""


def _register_visuals(plant, handles, params):
    """Visual geometry of :func:`MakeNeedlePlant` (no collision geometry)."""
    L = float(params.link_length)
    # a Cylinder lies along its z axis: turn it onto the link's −y axis
    along = RigidTransform(
        RotationMatrix.MakeXRotation(0.5 * np.pi), [0.0, -0.5 * L, 0.0]
    )
    steel = np.array([0.6, 0.6, 0.65, 1.0])
    for k, body in enumerate(handles.link_bodies):
        plant.RegisterVisualGeometry(
            body, along, Cylinder(VISUAL_RADIUS, L), f"link{k + 1}_visual", steel
        )
    plant.RegisterVisualGeometry(
        handles.carriage_body,
        RigidTransform([0.0, 0.01, 0.0]),
        Box(0.02, 0.02, 0.02),
        "carriage_visual",
        np.array([0.3, 0.3, 0.35, 1.0]),
    )


def AddNeedlePlant(builder, params, *, time_step=0.0):
    """Add the RP2R needle plant to ``builder``; see :func:`MakeNeedlePlant`.

    Parameters
    ----------
    builder : pydrake.systems.framework.DiagramBuilder
        The builder that receives the (finalized) plant.
    params : NeedleConfig
        Needle parameters.
    time_step : float
        Plant time step (s); 0.0 is continuous.

    Returns
    -------
    plant : pydrake.multibody.plant.MultibodyPlant
        The finalized plant, owned by ``builder``.
    handles : NeedlePlantHandles
        Joints, bodies and node frames.
    """
    return MakeNeedlePlant(params, builder=builder, time_step=time_step)


def _populate(plant, params):
    n = int(params.n_links)
    L = float(params.link_length)
    inst = plant.AddModelInstance("rp2r_needle")
    axis_down = np.array([0.0, -1.0, 0.0])
    carriage = plant.AddRigidBody(
        "carriage",
        inst,
        SpatialInertia.SolidBoxWithMass(params.carriage_mass, 0.02, 0.02, 0.02),
    )
    link_inertia = _point_mass_body_inertia(
        params.link_mass, params.link_inertia, L * axis_down
    )
    # a rotational inertia adds to the central one about any point
    first_inertia = _point_mass_body_inertia(
        params.link_mass, params.link_inertia + params.hub_inertia, L * axis_down
    )
    links = [
        plant.AddRigidBody(
            f"link{k + 1}", inst, first_inertia if k == 0 else link_inertia
        )
        for k in range(n)
    ]
    pivot = None
    if params.base_order == "PR":
        insertion = plant.AddJoint(
            PrismaticJoint(
                "insertion",
                plant.world_frame(),
                carriage.body_frame(),
                axis_down,
                damping=params.insertion_damping,
            )
        )
        rotation = plant.AddJoint(
            RevoluteJoint(
                "rotation",
                carriage.body_frame(),
                links[0].body_frame(),
                [0.0, 0.0, 1.0],
                damping=params.rotation_damping,
            )
        )
    else:
        # A light arm carries the prismatic guide; the carriage's own mass
        # and inertia dominate, so the arm's tiny inertia only keeps the body
        # valid.
        pivot = plant.AddRigidBody(
            "pivot_arm",
            inst,
            _point_mass_body_inertia(
                params.link_mass * 1e-3, params.link_inertia, np.zeros(3)
            ),
        )
        rotation = plant.AddJoint(
            RevoluteJoint(
                "rotation",
                plant.world_frame(),
                pivot.body_frame(),
                [0.0, 0.0, 1.0],
                damping=params.rotation_damping,
            )
        )
        insertion = plant.AddJoint(
            PrismaticJoint(
                "insertion",
                pivot.body_frame(),
                carriage.body_frame(),
                axis_down,
                damping=params.insertion_damping,
            )
        )
        plant.AddJoint(
            WeldJoint(
                "base_weld",
                carriage.body_frame(),
                links[0].body_frame(),
                RigidTransform(),
            )
        )
    nodes = []
    for k, link in enumerate(links):
        nodes.append(
            plant.AddFrame(
                FixedOffsetFrame(
                    f"node{k + 1}", link.body_frame(), RigidTransform(L * axis_down)
                )
            )
        )
    pseudo = []
    for k in range(n - 1):
        if params.rigid:
            plant.AddJoint(
                WeldJoint(
                    f"weld{k + 1}",
                    nodes[k],
                    links[k + 1].body_frame(),
                    RigidTransform(),
                )
            )
            continue
        joint = plant.AddJoint(
            RevoluteJoint(
                f"pseudo{k + 1}",
                nodes[k],
                links[k + 1].body_frame(),
                [0.0, 0.0, 1.0],
                damping=params.pseudo_joint_damping,
            )
        )
        plant.AddForceElement(
            RevoluteSpring(joint, nominal_angle=0.0, stiffness=params.bending_stiffness)
        )
        pseudo.append(joint)
    plant.AddJointActuator("insertion_actuator", insertion)
    plant.AddJointActuator("rotation_actuator", rotation)
    return NeedlePlantHandles(
        model_instance=inst,
        insertion_joint=insertion,
        rotation_joint=rotation,
        pseudo_joints=pseudo,
        link_bodies=links,
        carriage_body=carriage,
        node_frames=nodes,
        pivot_body=pivot,
    )


def needle_coordinate_names(params):
    """Names of the generalized positions in the plant's order.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters (``base_order``, ``rigid``, ``n_links``).

    Returns
    -------
    tuple of str
        ``("alpha", "theta", "gamma1", …)`` for ``"PR"`` and
        ``("theta", "alpha", "gamma1", …)`` for ``"RP"``; no ``gamma`` if
        rigid. The velocities have the same order (``v = q̇``).
    """
    base = ("alpha", "theta") if params.base_order == "PR" else ("theta", "alpha")
    n_pseudo = 0 if params.rigid else int(params.n_links) - 1
    return base + tuple(f"gamma{k + 1}" for k in range(n_pseudo))
