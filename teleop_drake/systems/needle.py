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

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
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
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = [
    "NEEDLE_GAUGES",
    "STEEL_DENSITY",
    "STEEL_YOUNGS_MODULUS",
    "VISUAL_RADIUS",
    "AddNeedlePlant",
    "MakeNeedlePlant",
    "NeedleKinematics",
    "NeedleConfig",
    "NeedlePlantHandles",
    "NodeSpringTissue",
    "NodeSpringTissue_",
    "flexural_rigidity",
    "link_angles",
    "link_directions",
    "needle_base_position",
    "needle_coordinate_names",
    "needle_kinematics",
    "needle_node_positions",
    "node_jacobians",
    "refine_needle",
    "solid_wire_diameter",
    "tip_pose",
    "tube_needle",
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
    wire of :func:`solid_wire_diameter` ``≈ 0.40 mm``, about 26× softer in
    bending than the 0.9 mm wire its mass implies. :func:`refine_needle`
    keeps that needle (``EI``, length, mass per length) in more links;
    :func:`tube_needle` builds a physical preset from a needle gauge.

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


def _validate(params):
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
    _validate(params)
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


STEEL_YOUNGS_MODULUS = 200e9
"""Young's modulus (Pa) of stainless steel used by :func:`tube_needle`."""

STEEL_DENSITY = 7850.0
"""Density (kg/m³) of stainless steel used by :func:`tube_needle`."""

NEEDLE_GAUGES = {
    "18G": (1.270e-3, 0.838e-3),
    "20G": (0.9081e-3, 0.603e-3),
    "22G": (0.7176e-3, 0.413e-3),
}
"""Nominal ``(outer, inner)`` diameters (m) of regular-wall hypodermic tubing
(ISO 9626) for :func:`tube_needle`."""


def flexural_rigidity(params):
    """Flexural rigidity ``EI = kb L`` (N·m²) of the beam a needle model discretises.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters (``bending_stiffness`` and ``link_length``).

    Returns
    -------
    float
        ``EI`` (N·m²): the angular spring model's ``kb = EI / L``.
    """
    _validate(params)
    return float(params.bending_stiffness) * float(params.link_length)


def solid_wire_diameter(rigidity, youngs_modulus=STEEL_YOUNGS_MODULUS):
    """Diameter (m) of the solid round wire of flexural rigidity ``EI``.

    Parameters
    ----------
    rigidity : float
        ``EI`` (N·m²), > 0.
    youngs_modulus : float
        ``E`` (Pa), > 0 (default steel).

    Returns
    -------
    float
        ``D = (64 EI / (π E))^(1/4)`` (m), from ``I = π D⁴ / 64``.
    """
    for name, value in (("rigidity", rigidity), ("youngs_modulus", youngs_modulus)):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    return float((64.0 * rigidity / (np.pi * youngs_modulus)) ** 0.25)


def refine_needle(params, n_links):
    """The same needle in ``n_links`` links: length, ``EI`` and mass per length kept.

    Parameters
    ----------
    params : NeedleConfig
        The needle to re-discretise (e.g. the thesis preset ``NeedleConfig()``).
    n_links : int
        New number of links, ≥ 1 (``n_links − 1`` pseudo joints).

    Returns
    -------
    NeedleConfig
        ``L' = n L / n'``, ``m' = m L' / L``, ``I' = I L' / L`` (the central
        moment of the distal mass scales with it), ``kb' = EI / L'``; every
        other field as in ``params``.
    """
    _validate(params)
    if isinstance(n_links, bool) or int(n_links) != n_links or n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    n_links = int(n_links)
    length = params.n_links * params.link_length / n_links
    ratio = length / params.link_length
    return replace(
        params,
        n_links=n_links,
        link_length=length,
        link_mass=params.link_mass * ratio,
        link_inertia=params.link_inertia * ratio,
        bending_stiffness=flexural_rigidity(params) / length,
    )


def tube_needle(
    outer_diameter,
    inner_diameter,
    needle_length,
    n_links,
    *,
    youngs_modulus=STEEL_YOUNGS_MODULUS,
    density=STEEL_DENSITY,
    **fields,
):
    """Physical preset: a hollow round needle of stated gauge in ``n_links`` links.

    Parameters
    ----------
    outer_diameter, inner_diameter : float
        Tube diameters (m), ``0 ≤ inner < outer`` (e.g. :data:`NEEDLE_GAUGES`).
    needle_length : float
        Free length (m), > 0, from the holder to the tip.
    n_links : int
        Number of links, ≥ 1.
    youngs_modulus : float
        ``E`` (Pa), > 0 (default steel).
    density : float
        ``ρ`` (kg/m³), > 0 (default steel).
    **fields
        Any other :class:`NeedleConfig` field (damping, carriage, hub, ...).

    Returns
    -------
    NeedleConfig
        ``L = needle_length / n``, ``I_A = π (D⁴ − d⁴) / 64``,
        ``kb = E I_A / L``, ``m = ρ π (D² − d²) L / 4`` at each link's
        distal end, ``link_inertia = m (D² + d²) / 8`` (the tube's polar
        radius of gyration, which only has to keep the body valid).
    """
    D = float(outer_diameter)
    d = float(inner_diameter)
    if not np.isfinite(D) or D <= 0.0:
        raise ValueError(
            f"outer_diameter must be finite and > 0 (m); got {outer_diameter!r}"
        )
    if not np.isfinite(d) or not 0.0 <= d < D:
        raise ValueError(
            f"inner_diameter must lie in [0, outer_diameter) (m); "
            f"got {inner_diameter!r}"
        )
    for name, value in (
        ("needle_length", needle_length),
        ("youngs_modulus", youngs_modulus),
        ("density", density),
    ):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    if isinstance(n_links, bool) or int(n_links) != n_links or n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    L = float(needle_length) / int(n_links)
    area_moment = np.pi * (D**4 - d**4) / 64.0
    mass = density * np.pi * (D * D - d * d) / 4.0 * L
    params = NeedleConfig(
        n_links=int(n_links),
        link_length=L,
        link_mass=mass,
        link_inertia=mass * (D * D + d * d) / 8.0,
        bending_stiffness=youngs_modulus * area_moment / L,
        **fields,
    )
    _validate(params)
    return params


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


# ----------------------------------------------------------------------------
# Pure-numpy planar kinematics. Every function accepts float arrays and also
# object arrays of AutoDiffXd (used by NodeSpringTissue for Linearize).
# ----------------------------------------------------------------------------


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


class NeedleKinematics:
    """Planar kinematics of the needle: the one implementation of the closed forms.

    Every function of this module and the tissue interaction
    (:mod:`teleop_drake.systems.needle_tissue`) evaluate the needle through
    this class. It is vectorised over the links (a handful of numpy
    operations whatever ``n_links``) and accepts ``float`` arrays and
    object arrays of ``AutoDiffXd`` alike (the dtype of ``q`` is kept).

    With ``φ_k = θ + γ_1 + … + γ_{k−1}``, ``d(φ) = (sin φ, −cos φ)``,
    ``n(φ) = (cos φ, sin φ)`` and ``S_k = L Σ_{j≤k} n(φ_j)`` (``S_0 = 0``),
    node ``k`` is at ``p_k = b + L Σ_{j≤k} d(φ_j)`` and its Jacobian column
    of angle ``a`` (``θ`` for ``a = 0``, ``γ_a`` otherwise) is ``S_k − S_a``
    for ``a < k`` and 0 otherwise; the column of ``α`` is ``(0, −1)``
    (``"PR"``) or ``d(θ)`` (``"RP"``, whose ``θ`` column adds ``α n(θ)``).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters; validated here.

    Attributes
    ----------
    n : int
        Number of links.
    L : float
        Link length (m).
    nq : int
        Number of generalized positions.
    i_alpha, i_theta : int
        Indices of ``α`` and ``θ`` in ``q`` (plant order).
    """

    def __init__(self, params):
        _validate(params)
        self.params = params
        self.n = int(params.n_links)
        self.L = float(params.link_length)
        self.nq = len(needle_coordinate_names(params))
        self.i_alpha, self.i_theta = (0, 1) if params.base_order == "PR" else (1, 0)
        self._pr = params.base_order == "PR"
        self._rigid = self.nq == 2
        n = self.n
        # angle a (0: θ, m ≥ 1: γ_m) and its column of q
        self._angle_cols = np.array(
            [self.i_theta] + list(range(2, self.nq)), dtype=np.intp
        )
        n_angles = self._angle_cols.size
        self._shape = (self.nq,)
        self._zero_row = np.zeros((1, 4))
        self._alpha_column = np.zeros((n + 1, 2, 1))
        self._alpha_column[:, 1, 0] = -1.0
        k, a = np.meshgrid(np.arange(n + 1), np.arange(n_angles), indexing="ij")
        self._below = (a < k).astype(float)  # (n + 1, n_angles)

    def _q(self, q):
        if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == self._shape:
            return q
        q = np.asarray(q)
        if q.shape != self._shape:
            raise ValueError(f"q must have shape ({self.nq},), got {q.shape}")
        return q if q.dtype == object else q.astype(float, copy=False)

    def angles(self, q):
        """Absolute link angles ``φ_k`` (rad), shape ``(n,)``."""
        q = self._q(q)
        if self._rigid:
            return np.full(self.n, q[self.i_theta], dtype=q.dtype)
        gammas = q[1:].copy()  # [·, γ_1, …, γ_{n−1}]
        gammas[0] = 0.0
        return np.add.accumulate(gammas) + q[self.i_theta]

    def frames(self, q):
        """``(points, frames, S)`` at ``q``.

        ``points`` (n + 1, 2): base, node 1, …, tip (m); ``frames`` (n, 4):
        ``[d, n]`` of each link; ``S`` (n + 1, 2): ``L Σ_{j≤k} n(φ_j)``.
        One cumulative sum gives the node positions and ``S``.
        """
        q = self._q(q)
        alpha = q[self.i_alpha]
        phis = self.angles(q)
        s, c = np.sin(phis), np.cos(phis)
        frames = np.empty((self.n, 4), dtype=q.dtype)
        frames[:, 0] = s
        frames[:, 1] = -c
        frames[:, 2] = c
        frames[:, 3] = s
        sums = np.concatenate(
            (self._zero_row, np.add.accumulate(frames, axis=0) * self.L)
        )
        if self._pr:
            points = sums[:, :2] - np.array([0.0, alpha])  # b = (0, −α)
        else:
            theta = q[self.i_theta]
            points = sums[:, :2] + np.array(
                [alpha * np.sin(theta), -alpha * np.cos(theta)]
            )
        return points, frames, sums[:, 2:]

    def tip_and_base(self, q):
        """``(tip, tip direction, base)`` (m, unit vector, m), no Jacobians."""
        points, frames, _ = self.frames(q)
        return points[-1], frames[-1, :2], points[0]

    def jacobians(self, q, S=None):
        """``∂p_k/∂q`` of the base and every node, shape ``(n + 1, 2, nq)``.

        ``S`` of :meth:`frames` at the same ``q`` may be passed to save
        recomputing it.
        """
        q = self._q(q)
        if S is None:
            S = self.frames(q)[2]
        na = self._angle_cols.size
        # angle columns: S_k − S_a below the diagonal
        angles = (S[:, :, None] - S[:na].T[None, :, :]) * self._below[:, None, :]
        if self._pr:  # [α, angles…]; the α column is (0, −1)
            return np.concatenate((self._alpha_column, angles), axis=2)
        J = np.zeros((self.n + 1, 2, self.nq), dtype=q.dtype)
        J[:, :, self._angle_cols] = angles
        ia, it = self.i_alpha, self.i_theta
        alpha, theta = q[ia], q[it]
        s0, c0 = np.sin(theta), np.cos(theta)
        J[:, 0, ia] = s0
        J[:, 1, ia] = -c0
        J[:, 0, it] += alpha * c0
        J[:, 1, it] += alpha * s0
        return J


def needle_kinematics(params, q):
    """Base and node positions, link frames and Jacobians of the needle.

    :class:`NeedleKinematics` in one call, with the needle base as an extra
    "node 0".

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    points : ndarray, shape (n_links + 1, 2)
        World positions (m) of the base ``p_0`` and the nodes ``p_1 … p_n``
        (``p_n`` is the tip).
    directions : ndarray, shape (n_links, 2)
        ``d(φ_k)`` of each link.
    normals : ndarray, shape (n_links, 2)
        ``n(φ_k)`` of each link.
    jacobians : ndarray, shape (n_links + 1, 2, nq)
        ``∂p_k/∂q`` for the base and every node (``v = q̇``).
    """
    kin = NeedleKinematics(params)
    points, frames, S = kin.frames(q)
    return points, frames[:, :2], frames[:, 2:], kin.jacobians(q, S)


def link_angles(params, q):
    """Absolute angle of each link, ``φ_k = θ + γ_1 + … + γ_{k−1}`` (rad).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order
        (:func:`needle_coordinate_names`).

    Returns
    -------
    numpy.ndarray, shape (n_links,)
        Angles from world ``−y``, counter-clockwise about ``+z``.
    """
    return NeedleKinematics(params).angles(q)


def link_directions(params, q):
    """Unit vectors along and normal to each link.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    directions : numpy.ndarray, shape (n_links, 2)
        ``d(φ_k) = (sin φ_k, −cos φ_k)``, from the proximal to the distal
        end of link ``k`` (the insertion direction).
    normals : numpy.ndarray, shape (n_links, 2)
        ``n(φ_k) = (cos φ_k, sin φ_k) = ∂d/∂φ``: ``d`` turned by +90° about
        ``z``.
    """
    frames = NeedleKinematics(params).frames(q)[1]
    return frames[:, :2], frames[:, 2:]


def needle_base_position(params, q):
    """World position (m) of the needle base (proximal end of link 1).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (2,)
        ``(0, −α)`` for ``"PR"``; ``α d(θ)`` for ``"RP"`` (pivot at origin).
    """
    return NeedleKinematics(params).frames(q)[0][0]


def needle_node_positions(params, q):
    """World positions (m) of the distal end of every link (the nodes).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (n_links, 2)
        ``p_k = b + L Σ_{j≤k} d(φ_j)``; row ``n − 1`` is the tip. Equal to
        ``plant.CalcPointsPositions(node_frames[k], 0, world)[:2]``.
    """
    return NeedleKinematics(params).frames(q)[0][1:]


def tip_pose(params, q):
    """Planar pose of the needle tip.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(x (m), y (m), heading (rad))``; the heading is ``φ_n``, the
        angle of the last link from world ``−y``, counter-clockwise.
    """
    kin = NeedleKinematics(params)
    p = kin.frames(q)[0][-1]
    return np.array([p[0], p[1], kin.angles(q)[-1]])


def node_jacobians(params, q):
    """Translational Jacobians ``∂p_k/∂q`` of the nodes (equal to ``∂ṗ_k/∂v``).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (n_links, 2, nq)
        ``J[k]`` maps ``v`` to the world velocity of node ``k``; equal to
        the ``x``, ``y`` rows of ``CalcJacobianTranslationalVelocity`` with
        ``JacobianWrtVariable.kV``. Columns: ``∂/∂α`` is ``(0, −1)``
        (``"PR"``) or ``d(θ)`` (``"RP"``); ``∂/∂θ = L Σ_{j≤k} n(φ_j)``
        (``+ α n(θ)`` for ``"RP"``); ``∂/∂γ_m = L Σ_{m<j≤k} n(φ_j)``.
    """
    return NeedleKinematics(params).jacobians(q)[1:]


# ----------------------------------------------------------------------------
# Linear node springs: the simplest tissue, for linearization and analysis.
# ----------------------------------------------------------------------------


@TemplateSystem.define("NodeSpringTissue_", T_list=[float, AutoDiffXd])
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
            _validate(params)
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
