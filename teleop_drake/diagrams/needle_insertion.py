"""Needle insertion diagram: RP2R needle, FE tissue block, stick–slip interaction, tip-targeting PD.

``MakeNeedleInsertionDiagram(config) -> (diagram, handles)`` builds the
simulation loop of thesis Fig. 8.5 (§8.6.2)::

                  ┌──────────── controller (1 kHz, held) ◄───────────────┐
                  │ [F_in, τ_in]                                         │
                  ▼                                                      │
    needle_plant (MultibodyPlant RP2R, eq. (8.14)) ──[q, v]──┬───────────┤
        ▲ applied generalized force τ = Σ J_iᵀ F_i           │           │
        └────────── interaction (tissue FE, tip, friction) ◄─┘     pose_sensor
                                 │                                 [tip, base]
                    tissue_displacement, interaction summary

* ``needle_plant``: :func:`~teleop_drake.systems.needle.MakeNeedlePlant`,
  continuous (``time_step = 0``); it starts at rest at ``α = α_0``
  (``initial_insertion``), the tip ``(−n L − α_0) − surface`` above the
  tissue (5 mm with the defaults).
* ``interaction``: :class:`~teleop_drake.systems.needle_tissue.NeedleTissueInteraction`
  on a rectangular block (:class:`TissueBlockConfig`), cut path along the
  insertion line ``x = 0`` (the needle base line at ``θ = 0``), top first;
  fixed sides clamped.
* ``controller``: :class:`~teleop_drake.systems.needle_control.TipTargetingController`,
  a discrete PD at ``T`` whose state is the held command (a sampler and ZOH
  in one block; a separate hold would add a sample of delay, because a
  discrete update at ``t_k`` reads its inputs from before every update at
  ``t_k``).
* ``pose_sensor``: :class:`~teleop_drake.systems.needle_control.NeedlePoseSensor`.
* ``tissue_force`` (and, for the dynamic coupling, its ``clock``):
  :func:`~teleop_drake.systems.needle_tissue.AddNeedleTissueForce`, the
  interaction's affine force model about the last event, evaluated in C++ at
  every derivative evaluation (``force_model="affine"``, default); with
  ``force_model="full"`` the interaction's ``generalized_force`` output
  feeds the plant instead.

Exported outputs: ``needle_state``, ``tip_pose`` ``[x, y, φ_n]``,
``base_pose`` ``[x, y, θ]``, ``tissue_displacement`` (``n_dofs``, m),
``interaction`` (:data:`~teleop_drake.systems.needle_tissue.SUMMARY_FIELDS`;
``insertion_resistance`` is the insertion force the tissue opposes),
``actuation`` ``[F_in, τ_in]``, ``cut_state``.

:func:`simulate_insertion` runs it through
:func:`teleop_drake.diagrams.simulation.simulate`: a diverging run is a result
(``status = "unstable"``), not an exception.

Integration: error-controlled RK3 at accuracy 1e-3 (fixed-step RK3 at 1 ms
diverges with a dynamic tissue or with 10 mm links, implicit integrators are slow
with Python systems; radau3 and implicit Euler took 2.7–4.4× the derivative
evaluations of RK3 on this diagram). The periodic events (controller, cut logic) cut the steps, so
no step crosses a tick. The generic registry drivers run it with fixed-step
RK3 at ``h = T`` instead, which the static coupling of the small default
mesh tolerates for the first millimetres.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from teleop_drake.diagrams.simulation import Record, Signal, simulate
from teleop_drake.systems.needle import MakeNeedlePlant, NeedleConfig
from teleop_drake.systems.needle_control import (
    NeedlePoseSensor,
    TipTargetingConfig,
    TipTargetingController,
)
from teleop_drake.systems.needle_presets import refine_needle
from teleop_drake.systems.needle_tissue import (
    SUMMARY_FIELDS,
    AddNeedleTissueForce,
    InteractionConfig,
    NeedleTissueInteraction,
)
from teleop_drake.tissue import (
    TissueMaterial,
    assemble_tissue,
    nodes_along_line,
    rectangular_mesh,
)
from teleop_drake.validation import check_real

__all__ = [
    "FORCE_MODELS",
    "HUB_INERTIA",
    "INSERTION_LINKS",
    "MESHCAT_PERIOD",
    "MakeNeedleInsertionDiagram",
    "NeedleInsertionConfig",
    "NeedleInsertionHandles",
    "TissueBlockConfig",
    "insertion_needle",
    "make_insertion_tissue",
    "simulate_insertion",
]

_SIDES = ("left", "right", "top", "bottom")

MESHCAT_PERIOD = 1.0 / 30.0
"""Publish period (s) of the Meshcat drawing (30 frames per simulated second)."""

FORCE_MODELS = ("affine", "full")
"""Values of :attr:`NeedleInsertionConfig.force_model`."""

INSERTION_LINKS = 15
"""Links of :func:`insertion_needle`: 10 mm links put three pseudo joints
inside a 35 mm insertion."""

HUB_INERTIA = 6.25e-7
"""Hub/holder inertia (kg·m²) of :func:`insertion_needle`: a 5 g holder of
11 mm radius of gyration. The sampled base-angle PD is bounded by the lightest
inertia the base rotates alone (:class:`TipTargetingConfig`); this keeps that
bound at the thesis preset's ``m L²`` however short the links."""


def insertion_needle():
    """The insertion needle of the studies: the thesis needle in :data:`INSERTION_LINKS` links.

    Returns
    -------
    NeedleConfig
        :func:`~teleop_drake.systems.needle_presets.refine_needle` of the thesis preset
        ``NeedleConfig()`` (150 mm, ``EI = kb L = 2.5e-4 N·m²``, 5 g/m) into
        15 links of 10 mm (``kb = EI / L = 0.025 N·m/rad``), with a holder of
        :data:`HUB_INERTIA` at the base.
    """
    return refine_needle(NeedleConfig(hub_inertia=HUB_INERTIA), INSERTION_LINKS)


@dataclass
class TissueBlockConfig:
    """A rectangular FE tissue block under the needle (SI units).

    The block spans ``x ∈ [−width/2, width/2]`` (the insertion line ``x = 0``
    is a node column, in the middle) and ``y ∈ [surface − height, surface]``.
    With ``pattern="alternating"`` and odd ``nx`` the mesh is mirror
    symmetric about the insertion line, so a symmetric tip meets a symmetric
    tissue. The default mesh is small (9 × 11 = 99 nodes) for tests; the
    benchmark and the experiment's full mode use ``nx = 21, ny = 25``
    (525 nodes).

    Attributes
    ----------
    width : float
        Block width (m), > 0.
    height : float
        Block depth (m), > 0.
    nx : int
        Node columns, odd ≥ 3.
    ny : int
        Node rows, ≥ 2 (spacing ``height / (ny − 1)`` along the cut path).
    surface : float
        ``y`` of the top surface (m). The needle tip is at
        ``y = −n_links · link_length`` at ``α = 0``.
    pattern : str
        Cell diagonals of :func:`~teleop_drake.tissue.mesh.rectangular_mesh`.
    material : TissueMaterial
        Elastic constants, density, slab thickness, damping ``c``.
    fixed_sides : list of str
        Sides whose nodes are clamped (``"left"``, ``"right"``, ``"top"``,
        ``"bottom"``); the default is a block resting on a table.
    """

    width: float = 0.06  # m
    height: float = 0.05  # m
    nx: int = 9  # -
    ny: int = 11  # -
    surface: float = -0.155  # m
    pattern: str = "alternating"
    material: TissueMaterial = field(default_factory=TissueMaterial)
    fixed_sides: list[str] = field(default_factory=lambda: ["bottom"])


@dataclass
class NeedleInsertionConfig:
    """Everything :func:`MakeNeedleInsertionDiagram` needs.

    Attributes
    ----------
    needle : NeedleConfig
        The RP2R needle (:class:`~teleop_drake.systems.needle.NeedleConfig`);
        default the thesis preset (3 × 50 mm, no pseudo joint inside a few
        centimetres of tissue). Insertion studies use :func:`insertion_needle`
        (the ch8 experiment does); its 10 mm links ring at up to ~1e4 rad/s,
        so it needs the error-controlled integration of
        :func:`simulate_insertion` (fixed-step RK3 at 1 ms diverges).
    tissue : TissueBlockConfig
        The tissue block.
    interaction : InteractionConfig
        Tip, friction, cutting threshold, coupling mode.
    controller : TipTargetingConfig
        Controller gains, ramp and target.
    initial_insertion : float
        ``α_0`` (m) at ``t = 0`` (the needle starts at rest).
    log_period : float
        Period (s), > 0, of the state, pose, command and interaction logs.
    snapshot_period : float
        Period (s), > 0, of the tissue-displacement log (``n_dofs`` numbers
        per sample).
    force_model : str
        How the plant receives the tissue's generalized force:
        ``"affine"`` (default) through
        :func:`~teleop_drake.systems.needle_tissue.AddNeedleTissueForce`, the
        interaction's affine model about the last event evaluated in C++;
        ``"full"`` from its ``generalized_force`` output, the full Python
        evaluation at every derivative evaluation (the reference, several
        times slower).
    meshcat : bool
        Draw the needle (plant visual geometry, ``MeshcatVisualizer``) and
        the deformed tissue with its cut path in Meshcat (off by default).
    """

    needle: NeedleConfig = field(default_factory=NeedleConfig)
    tissue: TissueBlockConfig = field(default_factory=TissueBlockConfig)
    interaction: InteractionConfig = field(default_factory=InteractionConfig)
    controller: TipTargetingConfig = field(default_factory=TipTargetingConfig)
    initial_insertion: float = 0.0  # m
    log_period: float = 1e-3  # s
    snapshot_period: float = 0.05  # s
    force_model: str = "affine"  # "affine" | "full"
    meshcat: bool = False


@dataclass
class NeedleInsertionHandles:
    """Named parts of a needle insertion diagram.

    Attributes
    ----------
    plant : MultibodyPlant
        The needle plant.
    plant_handles : NeedlePlantHandles
        Its joints, bodies and node frames.
    interaction : NeedleTissueInteraction
    controller : TipTargetingController
    pose_sensor : NeedlePoseSensor
    tissue : TissueModel
        The assembled FE tissue.
    path_nodes : ndarray of int
        Cut-path nodes, top first.
    state_log, command_log, interaction_log, cut_state_log : VectorLogSink
        Logged every ``log_period`` (continuous states at ``t_k``; a held
        command logged at ``t_k`` is the one from ``t_{k−1}``: a periodic log
        publishes before the discrete updates at ``t_k``). The tip and base
        poses of :meth:`record` are the pose sensor's at the logged states
        (:meth:`~teleop_drake.systems.needle_control.NeedlePoseSensor.tip_pose_of`),
        computed after the run instead of logged: a Python output per log
        sample costs the run more than the loop over the samples afterwards.
    displacement_log : VectorLogSink
        Tissue displacements every ``snapshot_period``.
    time_step : float
        The controller period ``T`` (s).
    config : NeedleInsertionConfig
    meshcat : Meshcat or None
        The Meshcat instance when ``config.meshcat`` is set.

    Notes
    -----
    Follows the :mod:`~teleop_drake.diagrams.simulation` handles protocol.
    Plant state index 0 is the insertion coordinate (``base_order="PR"``).
    """

    plant: object
    plant_handles: object
    interaction: object
    controller: object
    pose_sensor: object
    tissue: object
    path_nodes: np.ndarray
    state_log: object
    command_log: object
    interaction_log: object
    cut_state_log: object
    displacement_log: object
    time_step: float
    config: NeedleInsertionConfig
    meshcat: object = None

    initialize_context = None
    monitored_signals = (("q", 0),)

    def monitored_positions(self, root_context):
        """The plant positions (m, rad) in the run's ``root_context``.

        ``nan`` if any continuous state is not finite.
        """
        if not np.all(
            np.isfinite(root_context.get_continuous_state_vector().CopyToVector())
        ):
            return np.array([math.nan])
        plant_ctx = self.plant.GetMyContextFromRoot(root_context)
        return plant_ctx.get_continuous_state_vector().CopyToVector()[
            : self.plant.num_positions()
        ]

    def record(self, root_context, end_time):
        """The logs in ``root_context``, every ``log_period`` up to ``end_time``.

        Signals: ``q``, ``v`` plant positions and velocities (plant order),
        ``tip`` ``[x (m), y (m), heading (rad)]``, ``base`` ``[x, y, θ]``,
        ``commands`` ``[F_in (N), τ_in (N·m)]`` as logged (the held command
        of the previous tick) and ``interaction``
        (:data:`~teleop_drake.systems.needle_tissue.SUMMARY_FIELDS`). Extras:
        ``cut_sequence``, ``(t, path index)`` of every cut in order (the first
        log time at which the node's status is "cut"), ``snapshot_t`` (s) and
        ``displacement`` (``(n_dofs, n_s)``, m) of the tissue snapshots, and
        ``path_nodes``.
        """

        def data(log):
            lg = log.FindLog(root_context)
            return lg.sample_times().copy(), lg.data().copy()

        nq = self.plant.num_positions()
        names = tuple(self.plant.GetPositionNames(add_model_instance_prefix=False))
        units = tuple(
            "m" if self.plant.get_joint(j).type_name() == "prismatic" else "rad"
            for j in self.plant.GetJointIndices()
            if self.plant.get_joint(j).num_positions()
        )
        t, x = data(self.state_log)
        q = x[:nq].T
        tip = np.array([self.pose_sensor.tip_pose_of(qk) for qk in q]).reshape(-1, 3).T
        base = (
            np.array([self.pose_sensor.base_pose_of(qk) for qk in q]).reshape(-1, 3).T
        )
        _, cmd = data(self.command_log)
        _, summary = data(self.interaction_log)
        _, cut_state = data(self.cut_state_log)
        ts, disp = data(self.displacement_log)
        status_rows = cut_state[2::7] if cut_state.size else np.zeros((0, 0))
        cuts = []
        for k in range(status_rows.shape[0]):
            hit = np.flatnonzero(status_rows[k] >= 2)
            if hit.size:
                cuts.append((float(t[hit[0]]), k))
        cuts.sort()
        return Record(
            t,
            {
                "q": Signal.of(x[:nq], units, names),
                "v": Signal.of(x[nq:], tuple(f"{u}/s" for u in units), names),
                "tip": Signal.of(tip, ("m", "m", "rad"), ("x", "y", "heading")),
                "base": Signal.of(base, ("m", "m", "rad"), ("x", "y", "theta")),
                "commands": Signal.of(cmd, ("N", "N·m"), ("F_in", "tau_in")),
                "interaction": Signal.of(
                    summary,
                    tuple(_SUMMARY_UNITS.get(f, "1") for f in SUMMARY_FIELDS),
                    SUMMARY_FIELDS,
                ),
            },
            {
                "cut_sequence": cuts,
                "snapshot_t": ts,
                "displacement": disp,
                "path_nodes": self.path_nodes,
            },
        )


_SUMMARY_UNITS = {
    "insertion_resistance": "N",
    "friction_force": "N",
    "tip_axial_force": "N",
    "tip_lateral_force": "N",
    "contact_length": "m",
}


def make_insertion_tissue(tissue):
    """Mesh, assemble and pick the cut path of a :class:`TissueBlockConfig`.

    Parameters
    ----------
    tissue : TissueBlockConfig
        The block; validated here.

    Returns
    -------
    model : TissueModel
        The assembled tissue.
    path_nodes : ndarray of int
        Free nodes on the insertion line ``x = 0``, top first.
    """
    width = check_real("tissue.width", tissue.width, low=0.0, strict=True, unit="m")
    height = check_real("tissue.height", tissue.height, low=0.0, strict=True, unit="m")
    surface = check_real("tissue.surface", tissue.surface, unit="m")
    nx, ny = tissue.nx, tissue.ny
    if (
        isinstance(nx, bool)
        or not isinstance(nx, (int, np.integer))
        or nx < 3
        or nx % 2 == 0
    ):
        raise ValueError(
            f"tissue.nx must be an odd integer ≥ 3 (a node column on the "
            f"insertion line, in the middle); got {nx!r}"
        )
    if isinstance(ny, bool) or not isinstance(ny, (int, np.integer)) or ny < 2:
        raise ValueError(f"tissue.ny must be an integer ≥ 2; got {ny!r}")
    sides = list(tissue.fixed_sides)
    bad = [s for s in sides if s not in _SIDES]
    if bad or not sides:
        raise ValueError(
            f"tissue.fixed_sides must be a non-empty list of {_SIDES}; "
            f"got {tissue.fixed_sides!r}"
        )
    mesh = rectangular_mesh(
        width,
        height,
        int(nx),
        int(ny),
        origin=(-0.5 * width, surface - height),
        pattern=tissue.pattern,
        insertion_x=0.0,
    )
    fixed = np.unique(np.concatenate([mesh.boundary_nodes(s) for s in sides]))
    model = assemble_tissue(mesh, tissue.material, fixed)
    line = nodes_along_line(mesh, 0.0)
    path = np.array([k for k in line if k not in set(fixed.tolist())], dtype=np.intp)
    if path.size == 0:
        raise ValueError("tissue: every node on the insertion line is fixed")
    return model, path


def _check_config(cfg):
    if not isinstance(cfg, NeedleInsertionConfig):
        raise TypeError(
            f"config must be NeedleInsertionConfig; got {type(cfg).__name__}"
        )
    check_real("initial_insertion", cfg.initial_insertion, unit="m")
    check_real("log_period", cfg.log_period, low=0.0, strict=True, unit="s")
    check_real("snapshot_period", cfg.snapshot_period, low=0.0, strict=True, unit="s")
    if cfg.force_model not in FORCE_MODELS:
        raise ValueError(
            f"force_model must be one of {FORCE_MODELS}; got {cfg.force_model!r}"
        )


def MakeNeedleInsertionDiagram(config, *, meshcat=None):
    """Build the needle insertion loop of ``config`` (module docstring, thesis Fig. 8.5).

    Parameters
    ----------
    config : NeedleInsertionConfig
        Needle, tissue, interaction and controller; validated here
        (``ValueError`` naming the field).
    meshcat : pydrake.geometry.Meshcat, optional
        Where ``config.meshcat`` draws (default: a new ``StartMeshcat()``):
        the plant's visual geometry through a ``SceneGraph`` and
        ``MeshcatVisualizer`` (prefix ``visualizer``), the tissue through
        :class:`~teleop_drake.systems.needle_meshcat.TissueMeshcatDrawer`.

    Returns
    -------
    (Diagram, NeedleInsertionHandles)
        The built diagram (named) and its parts; the plant context starts at
        ``q = [α_0, 0, …]``, at rest.
    """
    _check_config(config)
    needle = config.needle
    model, path = make_insertion_tissue(config.tissue)
    b = DiagramBuilder()
    scene_graph = None
    if config.meshcat:
        from pydrake.geometry import SceneGraph

        scene_graph = b.AddNamedSystem("scene_graph", SceneGraph())
    plant, ph = MakeNeedlePlant(needle, builder=b, scene_graph=scene_graph)
    interaction = b.AddNamedSystem(
        "interaction", NeedleTissueInteraction(needle, model, path, config.interaction)
    )
    controller = b.AddNamedSystem(
        "controller",
        TipTargetingController(needle, config.controller, config.initial_insertion),
    )
    sensor = b.AddNamedSystem("pose_sensor", NeedlePoseSensor(needle))
    state = plant.get_state_output_port()
    b.Connect(state, interaction.get_needle_state_input_port())
    if config.force_model == "affine":
        AddNeedleTissueForce(
            b, interaction, state, plant.get_applied_generalized_force_input_port()
        )
    else:
        b.Connect(
            interaction.get_generalized_force_output_port(),
            plant.get_applied_generalized_force_input_port(),
        )
    b.Connect(state, controller.get_needle_state_input_port())
    b.Connect(controller.get_actuation_output_port(), plant.get_actuation_input_port())
    b.Connect(state, sensor.get_needle_state_input_port())
    exported = {
        "needle_state": state,
        "tip_pose": sensor.get_tip_pose_output_port(),
        "base_pose": sensor.get_base_pose_output_port(),
        "tissue_displacement": interaction.get_tissue_displacement_output_port(),
        "interaction": interaction.get_interaction_output_port(),
        "actuation": controller.get_actuation_output_port(),
        "cut_state": interaction.get_cut_state_output_port(),
    }
    for name, port in exported.items():
        b.ExportOutput(port, name)
    logs = {}
    for name, port in (
        ("state_log", state),
        ("command_log", exported["actuation"]),
        ("interaction_log", exported["interaction"]),
        ("cut_state_log", exported["cut_state"]),
    ):
        logs[name] = LogVectorOutput(port, b, publish_period=config.log_period)
        logs[name].set_name(name)
    logs["displacement_log"] = LogVectorOutput(
        exported["tissue_displacement"], b, publish_period=config.snapshot_period
    )
    logs["displacement_log"].set_name("displacement_log")
    if config.meshcat:
        from pydrake.geometry import MeshcatVisualizer, StartMeshcat

        from teleop_drake.systems.needle_meshcat import TissueMeshcatDrawer

        meshcat = meshcat if meshcat is not None else StartMeshcat()
        MeshcatVisualizer.AddToBuilder(b, scene_graph, meshcat)
        drawer = b.AddNamedSystem(
            "tissue_drawer", TissueMeshcatDrawer(meshcat, model, path, MESHCAT_PERIOD)
        )
        b.Connect(
            exported["tissue_displacement"], drawer.get_tissue_displacement_input_port()
        )
        b.Connect(exported["cut_state"], drawer.get_cut_state_input_port())
    else:
        meshcat = None
    diagram = b.Build()
    tip = config.interaction.tip.kind
    diagram.set_name(
        f"needle insertion ({'rigid' if needle.rigid else 'flexible'} needle, "
        f"{tip} tip, {config.interaction.coupling} tissue, "
        f"{model.mesh.n_nodes} nodes)"
    )
    q0 = np.zeros(plant.num_positions())
    q0[ph.insertion_joint.position_start()] = config.initial_insertion
    plant.SetDefaultPositions(q0)
    handles = NeedleInsertionHandles(
        plant=plant,
        plant_handles=ph,
        interaction=interaction,
        controller=controller,
        pose_sensor=sensor,
        tissue=model,
        path_nodes=path,
        time_step=config.controller.time_step,
        config=config,
        meshcat=meshcat,
        **logs,
    )
    return diagram, handles


def simulate_insertion(
    config,
    duration,
    *,
    accuracy=1e-3,
    integration_scheme="runge_kutta3",
    divergence_limit=1.0,
    check_every=50,
    min_step_size=1e-7,
    diagram=None,
    handles=None,
):
    """Simulate a needle insertion for ``duration`` s.

    Parameters
    ----------
    config : NeedleInsertionConfig
        The insertion (ignored if ``diagram`` and ``handles`` are given).
    duration : float
        Simulated time (s), > 0.
    accuracy : float
        Error-control accuracy of the integrator (> 0); the maximum step is
        the controller period. The steps are accuracy-limited (RK3's
        ``accuracy^(−1/3)``); ``benchmarks/bench_needle_rtf.py`` prints the
        final tip deflection at 1e-3, 1e-4 and 1e-5.
    integration_scheme : str
        Drake integrator (default RK3, module docstring).
    divergence_limit : float
        A run is unstable once a plant position leaves ``±divergence_limit``
        (m or rad; 1 rad of pseudo-joint bending is far outside the model)
        or any continuous state is not finite.
    check_every : int
        Controller periods between divergence checks (≥ 1).
    min_step_size : float
        Smallest integration step (s), > 0. A diverging run makes error
        control shrink the step without bound long before a position
        reaches ``divergence_limit`` (minutes of wall time in 0.1 s of
        simulated time); a step below this size ends the run as unstable.
        Stable insertions step at 0.06–1 ms (dynamic–static coupling).
    diagram, handles : optional
        A diagram built by :func:`MakeNeedleInsertionDiagram` to reuse.

    Returns
    -------
    SimulationResult
        :meth:`NeedleInsertionHandles.record`'s signals and extras.
    """
    if diagram is None or handles is None:
        diagram, handles = MakeNeedleInsertionDiagram(config)
    return simulate(
        diagram,
        handles,
        duration,
        integration_scheme=integration_scheme,
        accuracy=accuracy,
        divergence_limit=divergence_limit,
        check_every=check_every,
        min_step_size=min_step_size,
    )
