"""Simulated contact-probe experiments of thesis ch. 7 (§7.4.4, §7.5.5, §7.6).

``MakeContactProbeDiagram(config) -> (diagram, handles)`` builds a
position-controlled 1-DOF probe pushed into a contact material, with noisy
quantised sensors and online estimators in the loop::

    reference x_d(t) ──► controller (PID, discrete, held output u_k) ──u──┐
         ▲ x_m                                                            ▼
    position_sensor ◄──x── probe (m, b; continuous) ◄── probe_inputs [u, f_env]
                            │ [x, v]                          ▲ f_env (on the probe)
                            └──────► environment ─────────────┘
                                          │ −f_env = F (on the material)
                                     force_sensor ──F_m──► estimators ◄── x_m (and v)

* **Reference.** :class:`~teleop_drake.systems.probe.ProbeReference`, the
  desired penetration ``x_d(t)``
  (:class:`~teleop_drake.systems.probe.ProbeTrajectoryConfig`).
* **Coordinates.** The probe coordinate ``x`` *is* the penetration: the
  material's surface is at ``x = 0`` (every environment's ``wall_position``
  must be 0) and ``x > 0`` is inside.
* **Probe.** The Twin-Pantograph slave of eq. (5.24) by default
  (``m = 0.29 kg``, ``b = 0.38 N·s/m``), a continuous ``LinearSystem``
  (:func:`~teleop_drake.systems.manipulators.MakeSlavePlant`).
* **Controller.** A discrete PID
  (:func:`~teleop_drake.systems.probe.pid_state_space`) at ``T`` (1 kHz) on
  the measured position whose output is a state: the force computed from
  the samples at ``t_k`` is held over ``[t_k, t_{k+1})``. That is the
  exact sampled-data wiring (an ideal ZOH with no extra delay; the
  controller samples its own inputs, so no separate sampler).
* **Sensors.** :class:`~teleop_drake.systems.sensors.NoisyQuantizingSampler`
  in feedthrough form: every discrete consumer at ``t_k`` reads
  ``Q(u(t_k) + w_k)``.
* **Environment.** :class:`~teleop_drake.systems.environments.HuntCrossleyEnvironment`
  or :class:`~teleop_drake.systems.environments.KelvinVoigtEnvironment`, or
  the time-varying
  :class:`~teleop_drake.systems.varying_environments.SwitchingContactEnvironment`
  (palpation, §7.6.5) and
  :class:`~teleop_drake.systems.varying_environments.DeflatingKelvinVoigtEnvironment`
  (bubble wrap, §7.4.5).
* **Estimators.** Any number of
  :class:`~teleop_drake.systems.estimators.OnlineEstimator`\\ s, each built
  from a :class:`~teleop_drake.estimation.contact_config.ContactEstimatorConfig`.

:func:`simulate_contact` builds and runs it through
:func:`~teleop_drake.diagrams.simulation.simulate` (a diverging run is a
result with ``status = "unstable"``, not a crash); the signals are aligned on
the samples ``t_k = k T``.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    Gain,
    LinearSystem,
    LogVectorOutput,
    Multiplexer,
)

from teleop_drake.diagrams.simulation import Record, Signal, simulate
from teleop_drake.estimation.contact import ContactEstimateRun
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    default_estimators,
    make_contact_estimator,
)
from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    HuntCrossleyEnvironment,
    KelvinVoigtConfig,
    KelvinVoigtEnvironment,
)
from teleop_drake.systems.estimators import OnlineEstimator
from teleop_drake.systems.manipulators import MakeSlavePlant, ManipulatorConfig
from teleop_drake.systems.probe import (
    ProbeControllerConfig,
    ProbeReference,
    ProbeTrajectoryConfig,
    check_trajectory,
    pid_state_space,
    probe_reference,
)
from teleop_drake.systems.sensors import AddNoisyQuantizingSampler, SensorConfig
from teleop_drake.systems.varying_environments import (
    DeflatingKelvinVoigtEnvironment,
    SwitchingContactEnvironment,
)
from teleop_drake.validation import check_real

__all__ = [
    "ENVIRONMENT_KINDS",
    "MATERIALS",
    "VELOCITY_SOURCES",
    "ContactEnvironmentConfig",
    "ContactProbeConfig",
    "ContactProbeHandles",
    "MakeContactProbeDiagram",
    "OnlineEstimateTrace",
    "material_params",
    "simulate_contact",
]

ENVIRONMENT_KINDS = (
    "hunt_crossley",
    "kelvin_voigt",
    "switching",
    "deflating_kelvin_voigt",
)
VELOCITY_SOURCES = ("filtered_difference", "true")

# Stand-in materials (Kc N/m^n, Bc N·s/m^(n+1), n). The thesis plots the
# identified HC parameters (figs. 7.16–7.30) but tabulates only initial values
# (Tables 7.5, 7.7, 7.9: "Set III" = 2–3× the identified steady state). These
# are this project's values, consistent with the text: the rubber ball has Kc
# and Bc of one order and n ≈ 1, the sponge Bc ≈ 10 Kc and n ≈ 1 (so (7.35)
# fails at the probe's speeds), the PVC n ≈ 2 (and (7.35) marginal), the
# inclusion is several times stiffer.
_MATERIALS = {
    "rubber_ball": (1000.0, 1000.0, 1.2),
    "sponge": (600.0, 6000.0, 1.0),
    "pvc": (4000.0, 8000.0, 1.8),
    "pvc_inclusion": (15000.0, 15000.0, 1.8),
}
MATERIALS = tuple(_MATERIALS)


def material_params(name):
    """Hunt–Crossley parameters of a stand-in contact material (a new instance).

    Parameters
    ----------
    name : str
        One of :data:`MATERIALS`: ``"rubber_ball"`` (§7.6.1), ``"sponge"``
        (§7.6.2), ``"pvc"`` (§7.6.3) or ``"pvc_inclusion"`` (§7.6.5).

    Returns
    -------
    HuntCrossleyConfig
        With ``wall_position = 0``. The values are this project's choice (the
        thesis tabulates only initial values); see the module source.
    """
    if name not in _MATERIALS:
        raise ValueError(f"name must be one of {MATERIALS}; got {name!r}")
    kc, bc, n = _MATERIALS[name]
    return HuntCrossleyConfig(stiffness=kc, damping=bc, exponent=n, wall_position=0.0)


# ----------------------------------------------------------------- environment


@dataclass
class ContactEnvironmentConfig:
    """The contact material (all ``wall_position`` must be 0: the surface is ``x = 0``).

    Attributes
    ----------
    kind : str
        ``"hunt_crossley"`` (7.26), ``"kelvin_voigt"`` (7.16), ``"switching"``
        (§7.6.5: ``hunt_crossley`` and ``alternate`` in turn) or
        ``"deflating_kelvin_voigt"`` (§7.4.5's bubble wrap: ``kelvin_voigt``
        with a stiffness decaying in contact).
    hunt_crossley : HuntCrossleyConfig
        The HC material (default: the stand-in rubber ball,
        :func:`material_params`).
    kelvin_voigt : KelvinVoigtConfig
        The KV material (N/m, N·s/m); our default 300 N/m, 5 N·s/m is of
        the order of the §7.4 sponge (fig. 7.3).
    alternate : HuntCrossleyConfig
        The second set of ``"switching"`` (default: the stand-in PVC with a
        hard inclusion).
    first_switch_time : float
        ``"switching"``: the first switch (s), > 0; §7.6.5 enters the first
        phantom at 2 s and moves every 5 s, so 7 s.
    switch_period : float
        ``"switching"``: time between switches (s), > 0; 5 s in §7.6.5.
    final_stiffness : float
        ``"deflating_kelvin_voigt"``: ``K_∞`` (N/m), ≥ 0.
    decay_time_constant : float
        ``"deflating_kelvin_voigt"``: ``τ_d`` (s), > 0.
    no_pulling : bool
        Clamp the law so that it never attracts (default False: as printed).
    """

    kind: str = "hunt_crossley"
    hunt_crossley: HuntCrossleyConfig = field(
        default_factory=lambda: material_params("rubber_ball")
    )
    kelvin_voigt: KelvinVoigtConfig = field(
        default_factory=lambda: KelvinVoigtConfig(
            stiffness=300.0, damping=5.0, wall_position=0.0
        )
    )
    alternate: HuntCrossleyConfig = field(
        default_factory=lambda: material_params("pvc_inclusion")
    )
    first_switch_time: float = 7.0  # s
    switch_period: float = 5.0  # s
    final_stiffness: float = 100.0  # N/m
    decay_time_constant: float = 3.0  # s
    no_pulling: bool = False

    @classmethod
    def palpation(cls):
        """§7.6.5: PVC and PVC with a hard inclusion, switching every 5 s from 7 s."""
        return cls(
            kind="switching",
            hunt_crossley=material_params("pvc"),
            alternate=material_params("pvc_inclusion"),
        )

    @classmethod
    def bubble_wrap(cls):
        """§7.4.5: a KV wall, 1000 → 100 N/m, ``τ_d = 3`` s in contact (our values)."""
        return cls(
            kind="deflating_kelvin_voigt",
            kelvin_voigt=KelvinVoigtConfig(
                stiffness=1000.0, damping=10.0, wall_position=0.0
            ),
            final_stiffness=100.0,
            decay_time_constant=3.0,
        )


def _add_environment(builder, env, time_step):
    if env.kind not in ENVIRONMENT_KINDS:
        raise ValueError(
            f"environment.kind must be one of {ENVIRONMENT_KINDS}; got {env.kind!r}"
        )
    used = {
        "hunt_crossley": ["hunt_crossley"],
        "kelvin_voigt": ["kelvin_voigt"],
        "switching": ["hunt_crossley", "alternate"],
        "deflating_kelvin_voigt": ["kelvin_voigt"],
    }[env.kind]
    for name in used:
        params = getattr(env, name)
        if float(params.wall_position) != 0.0:
            raise ValueError(
                f"environment.{name}.wall_position must be 0 (the surface is "
                f"x = 0); got {params.wall_position!r}"
            )
    if env.kind == "hunt_crossley":
        system = HuntCrossleyEnvironment(env.hunt_crossley, no_pulling=env.no_pulling)
    elif env.kind == "kelvin_voigt":
        system = KelvinVoigtEnvironment(env.kelvin_voigt, no_pulling=env.no_pulling)
    elif env.kind == "switching":
        system = SwitchingContactEnvironment(
            [env.hunt_crossley, env.alternate],
            env.first_switch_time,
            env.switch_period,
            no_pulling=env.no_pulling,
        )
    else:
        system = DeflatingKelvinVoigtEnvironment(
            env.kelvin_voigt,
            env.final_stiffness,
            env.decay_time_constant,
            time_step,
            no_pulling=env.no_pulling,
        )
    return builder.AddNamedSystem("environment", system)


# --------------------------------------------------------------------------- diagram


@dataclass
class ContactProbeConfig:
    """Everything :func:`MakeContactProbeDiagram` needs (SI units).

    Attributes
    ----------
    time_step : float
        ``T`` (s), > 0: controller, sensors and estimators (1 kHz, §7.4.4).
    probe : ManipulatorConfig
        The probe's mass (kg) and damping (N·s/m); default the Twin-Pantograph
        slave of eq. (5.24).
    controller : ProbeControllerConfig
        PID gains.
    trajectory : ProbeTrajectoryConfig
        ``x_d(t)``.
    environment : ContactEnvironmentConfig
        The material.
    position_sensor : SensorConfig
        Encoder noise (m) and resolution (m); default §7.4.4's 0.1 mm, no noise.
    force_sensor : SensorConfig
        Force noise (N) and resolution (N); default §7.4.4's 0.05 N, no noise.
    velocity_source : str
        The estimators' ``ẋ``: ``"filtered_difference"`` of the measured
        penetration (eq. (7.18)) or the ``"true"`` probe velocity.
    velocity_cutoff : float
        Cutoff (rad/s) of (7.18)'s low-pass, > 0 (inf: none); our default
        2π·50 rad/s (the thesis gives none).
    estimators : list of ContactEstimatorConfig
        Online estimators in the loop (may be empty); default
        :func:`~teleop_drake.estimation.contact_config.default_estimators`.
    duration : float
        s, > 0: the planned run; sizes the sensors' noise tables.
    seed : int
        Seed of the sensor noise (``numpy.random.SeedSequence(seed)``, one
        child per sensor: position, then force).
    initial_state : list of float
        ``[x (m), v (m/s)]`` of the probe at ``t = 0``; ``None`` (default)
        starts at rest at the trajectory's start.
    """

    time_step: float = 1.0e-3  # s
    probe: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.29, 0.38)
    )
    controller: ProbeControllerConfig = field(default_factory=ProbeControllerConfig)
    trajectory: ProbeTrajectoryConfig = field(default_factory=ProbeTrajectoryConfig)
    environment: ContactEnvironmentConfig = field(
        default_factory=ContactEnvironmentConfig
    )
    position_sensor: SensorConfig = field(
        default_factory=lambda: SensorConfig(noise_std=0.0, resolution=1.0e-4)
    )
    force_sensor: SensorConfig = field(
        default_factory=lambda: SensorConfig(noise_std=0.0, resolution=0.05)
    )
    velocity_source: str = "filtered_difference"
    velocity_cutoff: float = 2.0 * math.pi * 50.0  # rad/s
    estimators: list[ContactEstimatorConfig] = field(default_factory=default_estimators)
    duration: float = 10.0  # s
    seed: int = 0
    initial_state: list[float] | None = None  # [m, m/s]


@dataclass
class ContactProbeHandles:
    """Named parts of a contact-probe diagram.

    Attributes
    ----------
    probe : LinearSystem
        State and output ``[x (m), v (m/s)]``; input ``[u, f_env]`` (N).
    controller : LinearSystem
        The PID (:func:`~teleop_drake.systems.probe.pid_state_space`); output
        ``u`` (N), held.
    reference : ProbeReference
        ``x_d(t)``.
    environment : LeafSystem
        The material; output ``force`` on the probe (N).
    position_sensor, force_sensor : NoisyQuantizingSampler
        Measured penetration (m) and force on the material (N).
    estimators : dict
        ``name → OnlineEstimator``, in config order.
    probe_log, reference_log, measured_penetration_log : VectorLogSink
        See below.
    contact_force_log, measured_force_log, command_log : VectorLogSink
        Logged every ``T`` at ``t_k``: ``[x, v]``, ``x_d``, ``x_m``, the true
        force on the material ``F = −f_env`` (N), ``F_m`` and ``u`` (the
        last one lags: ``u_{k−1}`` at ``t_k``).
    estimator_logs : dict
        ``name → VectorLogSink`` of the estimator's outputs stacked as
        ``[estimate (n_params), prediction_error, valid, contact,
        velocity_estimate]`` (lagging one sample).
    time_step : float
        ``T`` (s).
    n_samples : int
        Length of the sensors' noise tables.
    config : ContactProbeConfig
        The validated config.

    Notes
    -----
    Follows the :mod:`~teleop_drake.diagrams.simulation` handles protocol;
    :meth:`record` aligns the logs on the samples.
    """

    probe: object
    controller: object
    reference: object
    environment: object
    position_sensor: object
    force_sensor: object
    estimators: dict
    probe_log: object
    reference_log: object
    measured_penetration_log: object
    contact_force_log: object
    measured_force_log: object
    command_log: object
    estimator_logs: dict
    time_step: float
    n_samples: int
    config: ContactProbeConfig

    initialize_context = None
    monitored_signals = (("penetration", 0),)

    def monitored_positions(self, root_context):
        """The probe position ``x`` (m) in the run's ``root_context``."""
        ctx = self.probe.GetMyContextFromRoot(root_context)
        return np.array([ctx.get_continuous_state_vector().GetAtIndex(0)])

    def record(self, root_context, end_time):
        """The logs in ``root_context`` on the samples ``t_k = k T`` up to ``end_time``.

        The samples end earlier if the run stopped.

        Signals: ``reference`` ``x_d(t_k)`` (m), ``penetration`` ``x(t_k)``
        (m) and ``velocity`` ``v(t_k)`` (m/s) of the probe,
        ``measured_penetration`` ``x_m`` (m, what the controller and
        estimators read at ``t_k``), ``force`` the true force on the material
        ``F(t_k) = −f_env`` (N), ``measured_force`` ``F_m`` (N) and
        ``command`` ``u_k`` (N, held over ``[t_k, t_{k+1})``). Extra
        ``estimates``: ``name → OnlineEstimateTrace``.
        """
        ctx = root_context

        def data(logger):
            return logger.FindLog(ctx).data()

        # samples 0 … m−1; the lagging logs need their entry m (published at t_m)
        m = data(self.probe_log).shape[1] - 1
        state = data(self.probe_log)
        estimates = {}
        for name, logger in self.estimator_logs.items():
            d = data(logger)[:, 1 : m + 1]
            p = self.estimators[name].get_estimate_output_port().size()
            estimates[name] = OnlineEstimateTrace(
                params=d[:p].T.copy(),
                prediction_error=d[p].copy(),
                valid=d[p + 1] > 0.5,
                in_contact=d[p + 2] > 0.5,
                velocity=d[p + 3].copy(),
                param_names=self.estimators[name].param_names(),
            )
        return Record(
            self.probe_log.FindLog(ctx).sample_times()[:m].copy(),
            {
                "reference": Signal.of(data(self.reference_log)[0, :m].copy(), "m"),
                "penetration": Signal.of(state[0, :m].copy(), "m"),
                "velocity": Signal.of(state[1, :m].copy(), "m/s"),
                "measured_penetration": Signal.of(
                    data(self.measured_penetration_log)[0, :m].copy(), "m"
                ),
                "force": Signal.of(data(self.contact_force_log)[0, :m].copy(), "N"),
                "measured_force": Signal.of(
                    data(self.measured_force_log)[0, :m].copy(), "N"
                ),
                "command": Signal.of(data(self.command_log)[0, 1 : m + 1].copy(), "N"),
            },
            {"estimates": estimates},
        )


ESTIMATOR_PORTS = (
    "estimate",
    "prediction_error",
    "valid",
    "contact",
    "velocity_estimate",
)


def _check_config(cfg):
    T = check_real("time_step", cfg.time_step, low=0.0, strict=True, unit="s")
    if not isinstance(cfg.probe, ManipulatorConfig):
        raise TypeError(
            f"probe must be ManipulatorConfig; got {type(cfg.probe).__name__}"
        )
    check_trajectory(cfg.trajectory)
    pid_state_space(cfg.controller, T)
    if cfg.velocity_source not in VELOCITY_SOURCES:
        raise ValueError(
            f"velocity_source must be one of {VELOCITY_SOURCES}; "
            f"got {cfg.velocity_source!r}"
        )
    try:
        cutoff = float(cfg.velocity_cutoff)
    except (TypeError, ValueError):
        cutoff = math.nan
    if not cutoff > 0:
        raise ValueError(
            f"velocity_cutoff must be > 0 (rad/s; inf: none); "
            f"got {cfg.velocity_cutoff!r}"
        )
    duration = check_real("duration", cfg.duration, low=0.0, strict=True, unit="s")
    if (
        isinstance(cfg.seed, bool)
        or not isinstance(cfg.seed, (int, np.integer))
        or cfg.seed < 0
    ):
        raise ValueError(f"seed must be an integer >= 0; got {cfg.seed!r}")
    names = [e.name for e in cfg.estimators]
    if any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(
        names
    ):
        raise ValueError(f"estimators must have unique non-empty names; got {names}")
    reserved = {
        "probe",
        "controller",
        "controller_inputs",
        "reference",
        "environment",
        "position_sensor",
        "force_sensor",
        "probe_inputs",
        "probe_state_split",
        "force_sign",
    }
    clash = sorted(n for n in names if n in reserved or n.endswith("_outputs"))
    if clash:
        raise ValueError(
            f"estimator names {clash} are reserved system names (or end in "
            "'_outputs', the suffix of their loggers' mux)"
        )
    if cfg.initial_state is None:
        x0 = np.array([cfg.trajectory.start_position, 0.0])
    else:
        x0 = np.asarray(cfg.initial_state, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(
                "initial_state must be [x (m), v (m/s)], finite; "
                f"got {cfg.initial_state!r}"
            )
    return T, duration, x0


def MakeContactProbeDiagram(config):
    """Build the contact-probe experiment of ``config`` (module docstring).

    Parameters
    ----------
    config : ContactProbeConfig
        The experiment.

    Returns
    -------
    (Diagram, ContactProbeHandles)
        Exported outputs: ``probe_state`` ``[x, v]``, ``contact_force`` ``F``
        (N, on the material), ``measured_penetration``, ``measured_force``
        and ``<name>_estimate`` per estimator.

    Raises
    ------
    ValueError
        Invalid parameters (naming the field).
    TypeError
        If ``config.probe`` is not a ``ManipulatorConfig``.
    """
    T, duration, x0 = _check_config(config)
    n_samples = math.floor(duration / T + 1e-9) + 2
    position_seed, force_seed = np.random.SeedSequence(int(config.seed)).spawn(2)
    estimators = [(e.name, make_contact_estimator(e, T)) for e in config.estimators]

    b = DiagramBuilder()
    probe_model = MakeSlavePlant(config.probe)
    probe_model.configure_default_state(x0)
    probe = b.AddNamedSystem("probe", probe_model)
    split = b.AddNamedSystem("probe_state_split", Demultiplexer(2))
    environment = _add_environment(b, config.environment, T)
    inputs = b.AddNamedSystem("probe_inputs", Multiplexer([1, 1]))
    sign = b.AddNamedSystem("force_sign", Gain(-1.0, 1))
    reference = b.AddNamedSystem("reference", ProbeReference(config.trajectory))
    A, B, C, D = pid_state_space(config.controller, T)
    pid = LinearSystem(A, B, C, D, time_period=T)
    xd0 = probe_reference(0.0, config.trajectory)
    pid.configure_default_state([xd0 - x0[0], 0.0, 0.0, 0.0])
    controller = b.AddNamedSystem("controller", pid)
    position_sensor = AddNoisyQuantizingSampler(
        b, config.position_sensor, T, n_samples, position_seed, "position_sensor"
    )
    force_sensor = AddNoisyQuantizingSampler(
        b, config.force_sensor, T, n_samples, force_seed, "force_sensor"
    )
    mux_x = b.AddNamedSystem("controller_inputs", Multiplexer([1, 1]))

    b.Connect(probe.get_output_port(), split.get_input_port())
    b.Connect(probe.get_output_port(), environment.get_state_input_port())
    b.Connect(controller.get_output_port(), inputs.get_input_port(0))
    b.Connect(environment.get_force_output_port(), inputs.get_input_port(1))
    b.Connect(inputs.get_output_port(), probe.get_input_port())
    b.Connect(environment.get_force_output_port(), sign.get_input_port())
    b.Connect(split.get_output_port(0), position_sensor.get_u_input_port())
    b.Connect(sign.get_output_port(), force_sensor.get_u_input_port())
    b.Connect(reference.get_position_output_port(), mux_x.get_input_port(0))
    b.Connect(position_sensor.get_y_output_port(), mux_x.get_input_port(1))
    b.Connect(mux_x.get_output_port(), controller.get_input_port())

    online = {}
    estimator_logs = {}
    source = "input" if config.velocity_source == "true" else "filtered_difference"
    for name, estimator in estimators:
        block = b.AddNamedSystem(
            name,
            OnlineEstimator(
                estimator,
                T,
                velocity_source=source,
                velocity_cutoff=config.velocity_cutoff,
            ),
        )
        b.Connect(
            position_sensor.get_y_output_port(), block.get_penetration_input_port()
        )
        b.Connect(force_sensor.get_y_output_port(), block.get_force_input_port())
        if source == "input":
            b.Connect(split.get_output_port(1), block.get_velocity_input_port())
        online[name] = block
        # one logger per estimator, on a (C++) mux of its five outputs
        sizes = [block.GetOutputPort(port).size() for port in ESTIMATOR_PORTS]
        mux = b.AddNamedSystem(f"{name}_outputs", Multiplexer(sizes))
        for i, port in enumerate(ESTIMATOR_PORTS):
            b.Connect(block.GetOutputPort(port), mux.get_input_port(i))
        logger = LogVectorOutput(mux.get_output_port(), b, publish_period=T)
        logger.set_name(f"{name}_log")
        estimator_logs[name] = logger
        b.ExportOutput(block.get_estimate_output_port(), f"{name}_estimate")

    def log(port, name):
        logger = LogVectorOutput(port, b, publish_period=T)
        logger.set_name(name)
        return logger

    probe_log = log(probe.get_output_port(), "probe_log")
    reference_log = log(reference.get_position_output_port(), "reference_log")
    penetration_log = log(
        position_sensor.get_y_output_port(), "measured_penetration_log"
    )
    contact_force_log = log(sign.get_output_port(), "contact_force_log")
    measured_force_log = log(force_sensor.get_y_output_port(), "measured_force_log")
    command_log = log(controller.get_output_port(), "command_log")
    b.ExportOutput(probe.get_output_port(), "probe_state")
    b.ExportOutput(sign.get_output_port(), "contact_force")
    b.ExportOutput(position_sensor.get_y_output_port(), "measured_penetration")
    b.ExportOutput(force_sensor.get_y_output_port(), "measured_force")
    diagram = b.Build()
    diagram.set_name(
        f"contact probe ({config.environment.kind}, {config.trajectory.kind}, "
        f"{len(online)} estimators)"
    )
    handles = ContactProbeHandles(
        probe=probe,
        controller=controller,
        reference=reference,
        environment=environment,
        position_sensor=position_sensor,
        force_sensor=force_sensor,
        estimators=online,
        probe_log=probe_log,
        reference_log=reference_log,
        measured_penetration_log=penetration_log,
        contact_force_log=contact_force_log,
        measured_force_log=measured_force_log,
        command_log=command_log,
        estimator_logs=estimator_logs,
        time_step=T,
        n_samples=n_samples,
        config=config,
    )
    return diagram, handles


# --------------------------------------------------------------------------- simulation


@dataclass
class OnlineEstimateTrace(ContactEstimateRun):
    """One in-loop estimator's record on the samples.

    A :class:`~teleop_drake.estimation.contact.ContactEstimateRun`.

    Attributes
    ----------
    params : numpy.ndarray
        Shape ``(N, n_params)``: the estimate after sample ``k``.
    prediction_error : numpy.ndarray
        Shape ``(N,)`` (N): a-priori force prediction error of sample ``k``.
    valid : numpy.ndarray
        Shape ``(N,)``, bool.
    in_contact : numpy.ndarray
        Shape ``(N,)``, bool.
    velocity : numpy.ndarray
        Shape ``(N,)`` (m/s): the ``ẋ_k`` the estimator used.
    param_names : tuple
        Names of the ``params`` columns.
    """

    velocity: np.ndarray = None
    param_names: tuple = ()


def simulate_contact(
    config,
    *,
    duration=None,
    seed=None,
    integration_scheme="runge_kutta3",
    substeps=1,
    divergence_limit=1.0,
    check_every=100,
):
    """Build and simulate a contact-probe experiment.

    Parameters
    ----------
    config : ContactProbeConfig
        The experiment.
    duration : float or None
        s (> 0); ``None`` uses ``config.duration``. The run covers the
        samples ``k = 0 … N−1``, ``N = ⌊duration / T⌋``.
    seed : int or None
        Sensor-noise seed; ``None`` uses ``config.seed``.
    integration_scheme : str
        Drake integrator, fixed step ``h = T / substeps``. The default RK3
        takes one step per sample, ~1e-8 relative accuracy at 1 kHz for
        this loop (RK2 is ~300× less accurate for 10–30 % less time).
    substeps : int
        Integrator steps per sample (≥ 1): raise it for very damped or stiff
        materials, where ``|λ| h`` of the contact mode is not small.
    divergence_limit : float
        ``|x|`` (m) beyond which the run is declared unstable and stopped.
    check_every : int
        Samples between divergence checks (≥ 1).

    Returns
    -------
    SimulationResult
        :meth:`ContactProbeHandles.record`'s signals, up to the last logged
        sample if the run diverged: ``status = "unstable"`` when ``|x|`` passed
        ``divergence_limit`` at a check, or when a block refused a non-finite
        signal between checks (the probe state then being non-finite or beyond
        the limit; any other error is raised).
    """
    cfg = replace(
        config,
        duration=config.duration if duration is None else duration,
        seed=config.seed if seed is None else seed,
    )
    diagram, handles = MakeContactProbeDiagram(cfg)
    n = math.floor(float(cfg.duration) / handles.time_step + 1e-9)
    return simulate(
        diagram,
        handles,
        n * handles.time_step,
        integration_scheme=integration_scheme,
        substeps=substeps,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
