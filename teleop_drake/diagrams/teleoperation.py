"""Bilateral teleoperation diagram: operator, master, controllers, delay lines, slave, environment.

``MakeTeleoperationDiagram(config) -> (diagram, handles)`` in the style of
Drake's diagram tutorials: every system is named, handles give direct access
to the parts and their loggers. The controller is described once, as a
:class:`~teleop_drake.twoport.fourchannel.FourChannel`, by
:func:`four_channel_architecture`; the frequency-domain two-port of the same
description is ``four_channel_network(omega, four_channel_architecture(cfg))``.

Signal flow (all forces in N, positions in m), every arrow a connection
between named ports (:mod:`teleop_drake.systems.ports`)::

    operator ─[intent = (x_ref, v_ref), external_force]─► master
    master ─[position, hand_force]─► delay_master_to_slave_{position, force} ─► slave_controller
    slave_controller ─command─► slave ─[position, velocity]─► environment ─force─► slave
    slave ─[position, contact_force = -f_env]─► delay_slave_to_master_{position, force}
          ─► master_controller
    master_controller ─command─► master      (each controller also reads its own side)

:func:`MakeTeleoperationDiagram` takes a user's controllers, environment or
operator model in place of the built-in blocks (same port names). The
wiring helpers :func:`AddLocalMeasurements`, :func:`ConnectTeleoperatorCommands`
and :func:`AddTeleoperatorLoggers` serve the passivity and adaptive diagrams,
which still wire the packed ``LinearSystem`` plants.
"""

import math
import typing
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from teleop_drake.diagrams.simulation import (
    DEFAULT_CHECK_EVERY,
    AddDivergenceMonitor,
    TeleoperatorRecord,
)
from teleop_drake.systems.communication import AddMeasurementChannel, delay_samples
from teleop_drake.systems.controllers import (
    SIDES,
    AddFourChannelController,
    filtered_architecture,
)
from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    HuntCrossleyEnvironment,
    KelvinVoigtConfig,
    KelvinVoigtEnvironment,
    MakeSymbolicHuntCrossleyEnvironment,
    MakeSymbolicKelvinVoigtEnvironment,
    SetSymbolicEnvironmentParameters,
)
from teleop_drake.systems.manipulators import (
    MakeHandForceSensor,
    MakeMasterManipulator,
    MakeSlaveManipulator,
    ManipulatorConfig,
    OperatorConfig,
)
from teleop_drake.systems.ports import (
    ConnectInputsByName,
    MakeNamedPortDiagram,
    MakeSignalBundle,
)
from teleop_drake.systems.wave_variable import (
    AddWaveVariableController,
    WaveVariableConfig,
)
from teleop_drake.twoport import fourchannel as fc
from teleop_drake.twoport.fourchannel import FourChannel

__all__ = [
    "ARCHITECTURES",
    "AddLocalMeasurements",
    "AddTeleoperatorLoggers",
    "ConnectTeleoperatorCommands",
    "EnvironmentConfig",
    "IntentConfig",
    "MakeOperatorSources",
    "MakeTeleoperationDiagram",
    "TeleoperationConfig",
    "TeleoperationHandles",
    "TeleoperatorMeasurements",
    "AddEnvironment",
    "four_channel_architecture",
    "intent_trajectory",
]

WAVE_VARIABLE = "wave_variable"
ARCHITECTURES = {
    "toc": lambda zm, zs, cm, cs: fc.transparency_optimized(
        zm, zs, cm, cs, acceleration=True
    ),
    "toc_no_acceleration": lambda zm, zs, cm, cs: fc.transparency_optimized(
        zm, zs, cm, cs, acceleration=False
    ),
    "force_position": fc.force_position,
    "position_position": fc.position_position,
    "delay_robust_toc": fc.delay_robust_toc,
    "delay_robust_toc_nonideal": fc.delay_robust_toc_nonideal,
}
ENVIRONMENTS = ("none", "linear", "kelvin_voigt", "hunt_crossley", "port")


@dataclass
class IntentConfig:
    """The operator's intended master trajectory (§5.7: ±25 mm at ≈ 0.5 Hz about operating points).

    Attributes
    ----------
    amplitude : float
        m (≥ 0).
    frequency_hz : float
        Frequency ``f`` of the sinusoid, in Hz as §5.7 states it (≥ 0).
    operating_points : list of float
        Centres visited in turn (m), each for ``dwell`` s; the switch between
        centres is a raised-cosine blend over ``blend`` s.
    dwell : float
        s (> 0).
    blend : float
        s (≥ 0, < dwell).
    """

    amplitude: float = 0.025
    frequency_hz: float = 0.5
    operating_points: list[float] = field(default_factory=lambda: [0.0])
    dwell: float = 20.0
    blend: float = 2.0


@dataclass
class EnvironmentConfig:
    """The slave's environment.

    Attributes
    ----------
    kind : str
        ``"none"`` (free motion), ``"linear"`` (an always-engaged spring–damper
        ``f = -(K x + B v)``, for exactness checks), ``"kelvin_voigt"`` (7.16)
        or ``"hunt_crossley"`` (7.26) contact with a wall, or ``"port"``: the
        diagram is the bare two-port — input ``port_forces`` ``[Fh, Fe]`` (N),
        output ``port_velocities`` ``[Vh, Ve]`` (m/s) — for linearisation
        against the analytic hybrid matrix (operator and intent unused).
    stiffness : float
        N/m (KV, linear) or N/mⁿ (HC).
    damping : float
        N·s/m (KV, linear) or N·s/mⁿ⁺¹ (HC).
    exponent : float
        Hunt–Crossley exponent n.
    wall_position : float
        m; contact when the slave position exceeds it.
    implementation : str
        ``"cpp"`` (a ``SymbolicVectorSystem``; fastest, parameters written by
        ``handles.initialize_context``) or ``"python"`` (a scalar-convertible
        LeafSystem whose parameters are numeric parameters with these defaults,
        for Monte Carlo and ``Linearize``).
    no_pulling : bool
        Clamp the contact force so the wall never pulls (default off, as (7.16), (7.26)).
    """

    kind: str = "none"
    stiffness: float = 0.0
    damping: float = 0.0
    exponent: float = 1.5
    wall_position: float = 0.0
    implementation: str = "cpp"
    no_pulling: bool = False


@dataclass
class TeleoperationConfig:
    """Everything :func:`MakeTeleoperationDiagram` needs (SI units).

    Attributes
    ----------
    architecture : str or FourChannel
        A key of :data:`ARCHITECTURES` (built from ``master``, ``slave``,
        ``cm_gains`` and ``cs_gains``), any
        :class:`~teleop_drake.twoport.fourchannel.FourChannel` (its own
        ``cm``/``cs`` blocks are used and ``cm_gains``/``cs_gains`` ignored; its
        ``zm``/``zs`` must be the impedances of ``master``/``slave`` and its
        delay 0 or ``delay``), or ``"wave_variable"`` for the
        Anderson–Spong / Niemeyer–Slotine benchmark (eqs. (5.26)–(5.28),
        gains ``wave`` ; needs ``delay ≥ time_step``). Both domains realise
        the description of :func:`four_channel_architecture`.
    master, slave : ManipulatorConfig
        Twin-Pantograph defaults, eq. (5.24).
    cm_gains, cs_gains : (float, float)
        ``(kd, kp)`` of ``Cm = kd + kp/s``, ``Cs`` (N·s/m, N/m); eq. (5.25) defaults.
    delay : float
        One-way communication delay ``Td`` (s), a multiple of ``time_step``.
    time_step : float
        Controller period ``T`` (s); 1 kHz as in the experiments.
    filter_tau : float
        Derivative filter time constant (s), §5.5.1.
    force_filter_tau : float
        Force-sensor low-pass time constant (s, ≥ 0), applied in both domains.
        With a rigidly grasped hand of mass ``mh`` the sensed ``Fh`` responds to
        the held command within one sample (``∂Fh/∂um = -mh/(mm + mh)``), so
        force feedback ``C6`` closes a one-sample loop of gain ≈
        ``|C6(∞)| mh/(mm + mh)``: above 1 (e.g. the non-ideal law (5.23), 2.65 ×
        0.64) it diverges unless the force measurement is filtered.
    discretisation : str
        Controller discretisation (``scipy.signal.cont2discrete`` method).
    operator : OperatorConfig
    intent : IntentConfig or None
        ``None``: no intended motion (``x_ref = v_ref = 0``).
    environment : EnvironmentConfig
    wave : WaveVariableConfig
        Benchmark gains (§5.6); its ``time_step`` is replaced by ``time_step``.
    external_force : float
        A constant exogenous force ``F_ext`` on the handle (N).
    continuous_controller : bool
        Use the continuous controllers (for linearisation); then ``delay`` must
        be 0. With a holding hand ``C6`` must be strictly proper (it is for
        every preset with ``force_filter_tau > 0``): each channel is then its
        own ``LinearSystem``, so the hand force sensor's feedthrough from
        ``um`` closes no algebraic loop.
    """

    # typing.Union, not `|`: the form pydrake.common.yaml reads
    architecture: typing.Union[str, FourChannel] = "delay_robust_toc_nonideal"  # noqa: UP007
    master: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.28, 0.27)
    )
    slave: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.29, 0.38)
    )
    cm_gains: list[float] = field(default_factory=lambda: [3.65, 28.1])
    cs_gains: list[float] = field(default_factory=lambda: [3.72, 29.3])
    delay: float = 0.0
    time_step: float = 1e-3
    filter_tau: float = 2e-3
    force_filter_tau: float = 2e-3
    discretisation: str = "bilinear"
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    intent: IntentConfig | None = field(default_factory=IntentConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    wave: WaveVariableConfig = field(default_factory=WaveVariableConfig)
    external_force: float = 0.0
    continuous_controller: bool = False


@dataclass
class TeleoperationHandles(TeleoperatorRecord):
    """Named parts of a teleoperation diagram.

    They follow the :mod:`~teleop_drake.diagrams.simulation` handles protocol.

    Attributes
    ----------
    master, slave, master_controller, slave_controller, environment : System
        The named-port blocks of :mod:`teleop_drake.systems.ports` (the
        plants are ``master.GetSubsystemByName("plant")``); ``environment``
        is the ``"port_forces"`` block in the two-port mode.
    master_log, slave_log, environment_log, command_log : VectorLogSink
        Master ``[x, v, Fh]``, slave ``[x, v]``, environment force on the
        slave ``f_env`` and commands ``[um, us]``, logged every ``time_step``.
    architecture : FourChannel or None
        The filtered description both domains use (``None`` for the wave-variable benchmark).
    delay_steps : int
        ``Td / T``.
    time_step : float
        Controller period ``T`` (s).
    initialize_context : callable
        ``initialize_context(root_context)`` writes what a new context needs
        (the C++ contact law's parameters); :func:`simulate` calls it.
    operator : System or None
        ``"operator"``: the intent and external-force sources of the built-in
        hand, or the user's operator model (``None`` in the two-port mode).
    divergence_monitor : DivergenceMonitor or None
        Checks ``|x_m|``, ``|x_s|`` every ``DEFAULT_CHECK_EVERY`` samples
        (:func:`~teleop_drake.diagrams.simulation.AddDivergenceMonitor`).
    """

    master: object
    slave: object
    master_controller: object
    slave_controller: object
    environment: object
    master_log: object
    slave_log: object
    environment_log: object
    command_log: object
    architecture: object
    delay_steps: int
    time_step: float
    initialize_context: object = None
    operator: object = None
    divergence_monitor: object = None


_CHECK_S = 1j * np.logspace(-2, 4, 7)  # rad/s: where a custom zm/zs is compared


def _same_impedance(tf, reference):
    """``tf`` and ``reference`` agree to 1e-12 relative at 7 frequencies (0.01–1e4 rad/s)."""
    a, r = tf(_CHECK_S), reference(_CHECK_S)
    return bool(np.all(np.abs(a - r) <= 1e-12 * np.abs(r)))


def four_channel_architecture(cfg):
    """The filtered four-channel description of ``cfg`` (both domains use it).

    Parameters
    ----------
    cfg : TeleoperationConfig
        ``architecture`` a preset name or a ``FourChannel``.

    Returns
    -------
    FourChannel
        ``filtered_architecture(arch.with_delay(cfg.delay), cfg.filter_tau,
        cfg.force_filter_tau)`` of the preset built from ``cfg`` or of the
        given ``FourChannel``; a ``FourChannel`` equal to a preset gives the
        same blocks, hence the same realisation, bit for bit.

    Raises
    ------
    ValueError
        An unknown name, or a ``FourChannel`` whose ``zm``/``zs``/delay
        contradict ``master``/``slave``/``delay``.
    """
    T = fc.TransferFunction
    zm = T.mass_damper(cfg.master.mass, cfg.master.damping)
    zs = T.mass_damper(cfg.slave.mass, cfg.slave.damping)
    if isinstance(cfg.architecture, FourChannel):
        arch = cfg.architecture
        for label, tf, ref, params in (
            ("zm", arch.zm, zm, "master"),
            ("zs", arch.zs, zs, "slave"),
        ):
            if not _same_impedance(tf, ref):
                raise ValueError(
                    f"architecture.{label} = {tf!r} is not the impedance of {params} "
                    f"(mass {getattr(cfg, params).mass!r} kg, damping "
                    f"{getattr(cfg, params).damping!r} N·s/m): set {params} to match"
                )
        if arch.delay not in (0.0, cfg.delay):
            raise ValueError(
                f"architecture.delay = {arch.delay!r} s differs from delay = "
                f"{cfg.delay!r} s (give it as 0 or equal)"
            )
    elif isinstance(cfg.architecture, str) and cfg.architecture in ARCHITECTURES:
        gains = {}
        for name in ("cm_gains", "cs_gains"):
            value = tuple(getattr(cfg, name))
            if len(value) != 2 or not all(math.isfinite(float(g)) for g in value):
                raise ValueError(
                    f"{name} must be two finite gains (kd N·s/m, kp N/m); got {value!r}"
                )
            gains[name] = T.pd(*value)
        arch = ARCHITECTURES[cfg.architecture](
            zm, zs, gains["cm_gains"], gains["cs_gains"]
        )
    else:
        raise ValueError(
            f"architecture must be one of {sorted(ARCHITECTURES)}, "
            f"{WAVE_VARIABLE!r} or a FourChannel; got {cfg.architecture!r}"
        )
    return filtered_architecture(
        arch.with_delay(cfg.delay), cfg.filter_tau, cfg.force_filter_tau
    )


def intent_trajectory(intent, duration, time_step):
    """``[x_ref, v_ref]`` of the operator's intended motion as a ``PiecewisePolynomial``.

    ``x_ref(t) = c(t) + A sin(2π f t)`` with ``c(t)`` stepping through the
    operating points every ``dwell`` s with a raised-cosine blend; sampled at
    ``time_step`` with exact derivatives (first-order hold between samples).
    ``intent`` is an :class:`IntentConfig`, ``duration`` the length covered (s).
    """
    for name in ("amplitude", "frequency_hz", "dwell", "blend"):
        value = getattr(intent, name)
        if not (
            isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value)
            and value >= 0
        ):
            raise ValueError(f"intent.{name} must be finite and ≥ 0; got {value!r}")
    if intent.dwell <= 0 or not 0 <= intent.blend < intent.dwell:
        raise ValueError("intent needs dwell > 0 and 0 ≤ blend < dwell (s)")
    t = np.arange(0.0, float(duration) + 2 * time_step, time_step)
    pts = np.asarray(intent.operating_points, dtype=float)
    if pts.ndim != 1 or pts.size == 0 or not np.all(np.isfinite(pts)):
        raise ValueError(
            "intent.operating_points must be a non-empty list of finite "
            f"positions (m); got {intent.operating_points!r}"
        )
    idx = np.minimum((t // intent.dwell).astype(int), pts.size - 1)
    centre = pts[idx].copy()
    dcentre = np.zeros_like(t)
    if intent.blend > 0 and pts.size > 1:
        tau = t - idx * intent.dwell
        prev = pts[np.maximum(idx - 1, 0)]
        blending = (idx > 0) & (tau < intent.blend)
        u = np.where(blending, tau / intent.blend, 1.0)
        w = 0.5 - 0.5 * np.cos(np.pi * u)
        centre = np.where(blending, prev + (centre - prev) * w, centre)
        dcentre = np.where(
            blending,
            (pts[idx] - prev) * 0.5 * np.pi * np.sin(np.pi * u) / intent.blend,
            0.0,
        )
    om = 2 * np.pi * intent.frequency_hz
    x = centre + intent.amplitude * np.sin(om * t)
    v = dcentre + intent.amplitude * om * np.cos(om * t)
    return PiecewisePolynomial.FirstOrderHold(t, np.vstack([x, v]))


_STATE_PORTS = [("position", 1), ("velocity", 1)]


def AddEnvironment(builder, cfg):
    """Add ``cfg.environment`` to ``builder`` as the system named ``"environment"``.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder the environment is added to.
    cfg : TeleoperationConfig
        Its ``environment`` (:class:`EnvironmentConfig`) selects the model.

    Returns
    -------
    (System or None, callable or None)
        The environment — inputs ``position`` (m), ``velocity`` (m/s) of the
        slave, output ``force`` (``f_env``, N), the contract of
        :mod:`teleop_drake.systems.ports`; the contact law is its subsystem
        ``"law"`` — and ``initialize(root_context)``, which writes the
        parameters of a symbolic (``"cpp"``) model into a root context
        (``None`` otherwise); ``(None, None)`` for ``kind == "port"``.

    Raises
    ------
    ValueError
        An unknown ``kind`` or ``implementation``, or invalid parameters.
    """
    env = cfg.environment
    if env.kind not in ENVIRONMENTS:
        raise ValueError(
            f"environment.kind must be one of {ENVIRONMENTS}; got {env.kind!r}"
        )
    if env.kind == "port":
        return None, None
    initialize = None
    if env.kind in ("none", "linear"):
        for name in ("stiffness", "damping"):
            value = getattr(env, name)
            if env.kind == "linear" and not (math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"environment.{name} must be finite and ≥ 0; got {value!r}"
                )
        gain = (
            np.zeros((1, 2))
            if env.kind == "none"
            else np.array([[-env.stiffness, -env.damping]])
        )
        law = MatrixGain(gain)
    else:
        if env.kind == "kelvin_voigt":
            params = KelvinVoigtConfig(env.stiffness, env.damping, env.wall_position)
            python, cpp = KelvinVoigtEnvironment, MakeSymbolicKelvinVoigtEnvironment
        else:
            params = HuntCrossleyConfig(
                env.stiffness, env.damping, env.exponent, env.wall_position
            )
            python, cpp = HuntCrossleyEnvironment, MakeSymbolicHuntCrossleyEnvironment
        if env.implementation not in ("cpp", "python"):
            raise ValueError(
                "environment.implementation must be 'cpp' or 'python'; "
                f"got {env.implementation!r}"
            )
        try:
            if env.implementation == "python":
                law = python(params, no_pulling=env.no_pulling)
            else:
                law = cpp(no_pulling=env.no_pulling)
                SetSymbolicEnvironmentParameters(
                    law, law.CreateDefaultContext(), params
                )
        except ValueError as error:
            raise ValueError(f"environment.{error}") from error
        if env.implementation == "cpp":

            def initialize(root):
                SetSymbolicEnvironmentParameters(
                    law, law.GetMyMutableContextFromRoot(root), params
                )

    system = builder.AddSystem(
        MakeNamedPortDiagram(law, _STATE_PORTS, [("force", 1)], "environment", "law")
    )
    return system, initialize


def MakeOperatorSources(intent, external_force, with_intent=True):
    """The exogenous inputs of the built-in operator, as a ``Diagram`` named ``"operator"``.

    Parameters
    ----------
    intent : Trajectory
        ``[x_ref, v_ref]`` (m, m/s), e.g. :func:`intent_trajectory`.
    external_force : float
        ``F_ext`` (N), constant.
    with_intent : bool
        Whether to output the intent (the master takes it only when the hand
        holds with a damping or stiffness).

    Returns
    -------
    Diagram
        Outputs ``intent`` ``[x_ref (m), v_ref (m/s)]`` (with ``with_intent``),
        then ``external_force`` (N): the master's inputs of the same names
        (:func:`~teleop_drake.systems.manipulators.MakeMasterManipulator`).
    """
    b = DiagramBuilder()
    if with_intent:
        source = b.AddNamedSystem("intent", TrajectorySource(intent))
        b.ExportOutput(source.get_output_port(), "intent")
    force = b.AddNamedSystem(
        "external_force", ConstantVectorSource([float(external_force)])
    )
    b.ExportOutput(force.get_output_port(), "external_force")
    diagram = b.Build()
    diagram.set_name("operator")
    return diagram


@dataclass
class TeleoperatorMeasurements:
    """The plants and local-measurement systems wired by :func:`AddLocalMeasurements`.

    Attributes
    ----------
    master, slave : System
        The manipulator plants ``"master"`` (input ``[um, x_ref, v_ref, F_ext]``,
        output ``[x, v]``) and ``"slave"`` (input ``[us, f_env]``, output ``[x, v]``).
    master_inputs : Multiplexer
        ``"master_inputs"`` ``[um | x_ref, v_ref | F_ext]`` into the master; its
        inputs are connected by :func:`ConnectTeleoperatorCommands`.
    master_measurement : Multiplexer
        ``"master_measurement_mux"``, output ``[x, v, Fh]``.
    hand_force_sensor : System or None
        ``"hand_force_sensor"`` (``None`` when ``Fh`` comes from a port).
    master_sensors, slave_sensors : MatrixGain
        ``"master_sensors"`` ``[xh, Fh]`` and ``"slave_sensors"``
        ``[xe, Fe = -f_env]``: the local measurements the controllers use.
    """

    master: object
    slave: object
    master_inputs: object
    master_measurement: object
    hand_force_sensor: object
    master_sensors: object
    slave_sensors: object


def AddLocalMeasurements(
    builder, master, slave, environment_force, master_params, operator, hand_force=None
):
    """Wire the local measurements of master and slave around the added plants.

    Adds ``"master_inputs"``, ``"master_measurement_mux"``, (unless
    ``hand_force`` is given) ``"hand_force_sensor_inputs"`` and
    ``"hand_force_sensor"``, then ``"master_sensors"``, ``"slave_sensor_mux"``
    and ``"slave_sensors"``, in that order, and connects them.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder holding the plants.
    master : System
        The master plant (``MakeMasterPlant``), already in ``builder``.
    slave : System
        The slave plant (``MakeSlavePlant``), already in ``builder``.
    environment_force : OutputPort
        ``f_env``, the environment's force on the slave (N).
    master_params : ManipulatorConfig
        The master, for the hand force sensor.
    operator : OperatorConfig
        The operator, for the hand force sensor.
    hand_force : OutputPort or None
        If given, ``Fh`` is taken from this port and no hand force sensor is
        added (the two-port mode).

    Returns
    -------
    TeleoperatorMeasurements
    """
    b = builder
    # local measurements: master [xh, Fh]; slave [xe, Fe = -f_env]
    m_mux = b.AddNamedSystem("master_inputs", Multiplexer([1, 2, 1]))
    b.Connect(m_mux.get_output_port(), master.get_input_port())
    m_meas = b.AddNamedSystem("master_measurement_mux", Multiplexer([2, 1]))
    b.Connect(master.get_output_port(), m_meas.get_input_port(0))
    if hand_force is not None:
        b.Connect(hand_force, m_meas.get_input_port(1))
        hand = None
    else:
        hand_in = b.AddNamedSystem("hand_force_sensor_inputs", Multiplexer([2, 4]))
        b.Connect(master.get_output_port(), hand_in.get_input_port(0))
        b.Connect(m_mux.get_output_port(), hand_in.get_input_port(1))
        hand = b.AddNamedSystem(
            "hand_force_sensor", MakeHandForceSensor(master_params, operator)
        )
        b.Connect(hand_in.get_output_port(), hand.get_input_port())
        b.Connect(hand.get_output_port(), m_meas.get_input_port(1))
    m_local = b.AddNamedSystem(
        "master_sensors", MatrixGain(np.array([[1.0, 0, 0], [0, 0, 1.0]]))
    )
    b.Connect(m_meas.get_output_port(), m_local.get_input_port())
    s_mux = b.AddNamedSystem("slave_sensor_mux", Multiplexer([2, 1]))
    b.Connect(slave.get_output_port(), s_mux.get_input_port(0))
    b.Connect(environment_force, s_mux.get_input_port(1))
    s_local = b.AddNamedSystem(
        "slave_sensors", MatrixGain(np.array([[1.0, 0, 0], [0, 0, -1.0]]))
    )
    b.Connect(s_mux.get_output_port(), s_local.get_input_port())
    return TeleoperatorMeasurements(
        master, slave, m_mux, m_meas, hand, m_local, s_local
    )


def ConnectTeleoperatorCommands(
    builder,
    measurements,
    master_force,
    slave_force,
    environment_force,
    intent,
    external_force,
):
    """Close the loop: operator sources and commands into the plants; export the outputs.

    Adds ``"operator_intent"``, (for a constant ``external_force``)
    ``"operator_external_force"``, ``"slave_inputs"`` and ``"commands"``, in
    that order, then exports ``master_state_and_force``, ``slave_state`` and
    ``environment_force`` (the caller exports ``commands`` if it wants it).

    Parameters
    ----------
    builder : DiagramBuilder
        The builder holding ``measurements``.
    measurements : TeleoperatorMeasurements
        From :func:`AddLocalMeasurements`.
    master_force, slave_force : OutputPort
        The commands ``um`` and ``us`` (N) applied to master and slave.
    environment_force : OutputPort
        ``f_env`` (N), the environment's force on the slave.
    intent : Trajectory
        ``[x_ref, v_ref]`` of the operator's intended motion.
    external_force : float or OutputPort
        ``F_ext`` (N) on the master: a constant, or a port connected directly.

    Returns
    -------
    Multiplexer
        ``"commands"``, output ``[um, us]``.
    """
    b = builder
    m_mux, m_meas = measurements.master_inputs, measurements.master_measurement
    # master inputs [um, x_ref, v_ref, F_ext]
    source = b.AddNamedSystem("operator_intent", TrajectorySource(intent))
    b.Connect(master_force, m_mux.get_input_port(0))
    b.Connect(source.get_output_port(), m_mux.get_input_port(1))
    if isinstance(external_force, OutputPort):
        b.Connect(external_force, m_mux.get_input_port(2))
    else:
        f_ext = b.AddNamedSystem(
            "operator_external_force", ConstantVectorSource([float(external_force)])
        )
        b.Connect(f_ext.get_output_port(), m_mux.get_input_port(2))
    sl_mux = b.AddNamedSystem("slave_inputs", Multiplexer([1, 1]))
    b.Connect(slave_force, sl_mux.get_input_port(0))
    b.Connect(environment_force, sl_mux.get_input_port(1))
    b.Connect(sl_mux.get_output_port(), measurements.slave.get_input_port())
    cmd = b.AddNamedSystem("commands", Multiplexer([1, 1]))
    b.Connect(master_force, cmd.get_input_port(0))
    b.Connect(slave_force, cmd.get_input_port(1))

    b.ExportOutput(m_meas.get_output_port(), "master_state_and_force")
    b.ExportOutput(measurements.slave.get_output_port(), "slave_state")
    b.ExportOutput(environment_force, "environment_force")
    return cmd


def AddTeleoperatorLoggers(
    builder, measurements, environment_force, commands, time_step
):
    """Log the four standard teleoperation signals every ``time_step``.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder holding ``measurements``.
    measurements : TeleoperatorMeasurements
        From :func:`AddLocalMeasurements`.
    environment_force : OutputPort
        ``f_env`` (N).
    commands : OutputPort
        ``[um, us]`` (N), e.g. of the ``"commands"`` mux.
    time_step : float
        Publish period (s).

    Returns
    -------
    list of VectorLogSink
        ``"master_log"`` ``[x, v, Fh]``, ``"slave_log"`` ``[x, v]``,
        ``"environment_log"`` and ``"command_log"``, in that order.
    """
    logs = [
        LogVectorOutput(p, builder, publish_period=time_step)
        for p in (
            measurements.master_measurement.get_output_port(),
            measurements.slave.get_output_port(),
            environment_force,
            commands,
        )
    ]
    for lg, name in zip(
        logs, ("master_log", "slave_log", "environment_log", "command_log"), strict=True
    ):
        lg.set_name(name)
    return logs


def _check_config(cfg, duration):
    if not isinstance(cfg, TeleoperationConfig):
        raise TypeError(f"cfg must be a TeleoperationConfig; got {type(cfg).__name__}")
    if not (
        isinstance(duration, (int, float, np.floating, np.integer))
        and math.isfinite(duration)
        and duration > 0
    ):
        raise ValueError(f"duration must be finite and > 0 s; got {duration!r}")
    for name in ("external_force", "time_step"):
        value = getattr(cfg, name)
        if not (
            isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value)
        ):
            raise ValueError(f"{name} must be a finite real number; got {value!r}")


def _add_user_system(builder, system, role):
    """Add a user's block under the role's name; it must output ``output``."""
    builder.AddNamedSystem(role, system)
    output = "command" if role.endswith("controller") else "force"
    if not system.HasOutputPort(output):
        raise ValueError(
            f"{role} must have an output port {output!r} (see "
            "teleop_drake.systems.ports); its outputs are "
            f"{[system.get_output_port(i).get_name() for i in range(system.num_output_ports())]}"
        )
    return system


def MakeTeleoperationDiagram(
    cfg,
    duration=60.0,
    *,
    master_controller=None,
    slave_controller=None,
    environment=None,
    operator=None,
    measurement_channel=AddMeasurementChannel,
):
    """Build the teleoperation diagram of ``cfg``, every block wired by port name.

    Parameters
    ----------
    cfg : TeleoperationConfig
    duration : float
        Length (s, > 0) of the intent trajectory source (it holds its last value after).
    master_controller, slave_controller : System or None
        A user's controllers (both or neither; each a new ``LeafSystem`` or
        ``Diagram`` with the controller ports of
        :mod:`teleop_drake.systems.ports`) in place of the four-channel law
        of ``cfg.architecture``; ``handles.architecture`` is then ``None``.
    environment : System or None
        A user's environment (ports ``position``, ``velocity`` → ``force``)
        in place of ``cfg.environment``.
    operator : System or None
        A user's operator model (ports ``position``, ``velocity`` → ``force``,
        the hand's force on the handle) in place of ``cfg.operator``,
        ``cfg.intent`` and ``cfg.external_force``; the master is then the bare
        manipulator, its sensor reading the operator's force.
    measurement_channel : callable
        ``measurement_channel(builder, delay, time_step, name)`` adds one
        direction's channel to ``builder`` and returns it: anything with
        ``GetInputPort(signal)`` and ``GetOutputPort(signal)`` for the
        signals ``position`` and ``force`` (a system with those ports, or a
        :class:`~teleop_drake.systems.communication.MeasurementChannel`);
        default :func:`AddMeasurementChannel` (one ``DiscreteTimeDelay`` per
        signal, named ``delay_master_to_slave_position`` etc.; the live view,
        :mod:`teleop_drake.diagrams.live`, passes a
        :class:`~teleop_drake.systems.communication.VariableDelayLine`).

    Returns
    -------
    (Diagram, TeleoperationHandles)

    Raises
    ------
    ValueError
        Invalid settings, or a user system with a port outside the contract.
    """
    _check_config(cfg, duration)
    T = float(cfg.time_step)
    n = delay_samples(cfg.delay, T)
    custom = master_controller is not None or slave_controller is not None
    if (master_controller is None) != (slave_controller is None):
        raise ValueError("give both master_controller and slave_controller, or neither")
    if cfg.continuous_controller and n:
        raise ValueError("continuous_controller needs delay = 0 (delays are sampled)")
    wave = isinstance(cfg.architecture, str) and cfg.architecture == WAVE_VARIABLE
    two_port = cfg.environment.kind == "port"
    if wave and (cfg.continuous_controller or two_port):
        raise ValueError(
            "the wave-variable benchmark is a sampled controller: no continuous/port mode"
        )
    if two_port and (environment is not None or operator is not None):
        raise ValueError(
            "the two-port mode (environment.kind = 'port') takes no user "
            "environment or operator"
        )
    arch = None if wave or custom else four_channel_architecture(cfg)
    b = DiagramBuilder()
    bare = two_port or operator is not None
    hand = OperatorConfig(0.0, 0.0, 0.0, True) if bare else cfg.operator
    master = b.AddSystem(MakeMasterManipulator(cfg.master, hand, "master"))
    slave = b.AddSystem(MakeSlaveManipulator(cfg.slave, "slave"))
    initialize = None
    if two_port:
        # [Fh, Fe] in; the environment's force on the slave is f_env = -Fe
        env = b.AddSystem(
            MakeNamedPortDiagram(
                MatrixGain(np.diag([1.0, -1.0])),
                [("forces", 2)],
                [("hand_force", 1), ("environment_force", 1)],
                "port_forces",
                "signs",
            )
        )
        b.ExportInput(env.GetInputPort("forces"), "port_forces")
        b.Connect(
            env.GetOutputPort("hand_force"), master.GetInputPort("external_force")
        )
        env_out = env.GetOutputPort("environment_force")
        op = None
    else:
        if environment is None:
            env, initialize = AddEnvironment(b, cfg)
        else:
            env = _add_user_system(b, environment, "environment")
        slave_motion = {
            "position": slave.GetOutputPort("position"),
            "velocity": slave.GetOutputPort("velocity"),
        }
        ConnectInputsByName(b, env, slave_motion, "environment")
        env_out = env.GetOutputPort("force")
        if operator is None:
            ref = (
                PiecewisePolynomial(np.zeros((2, 1)))
                if cfg.intent is None
                else intent_trajectory(cfg.intent, duration, T)
            )
            op = b.AddSystem(
                MakeOperatorSources(
                    ref, cfg.external_force, master.HasInputPort("intent")
                )
            )
            for i in range(op.num_output_ports()):
                port = op.get_output_port(i)
                b.Connect(port, master.GetInputPort(port.get_name()))
        else:
            op = _add_user_system(b, operator, "operator")
            ConnectInputsByName(
                b,
                op,
                {
                    "position": master.GetOutputPort("position"),
                    "velocity": master.GetOutputPort("velocity"),
                },
                "operator",
            )
            b.Connect(op.GetOutputPort("force"), master.GetInputPort("external_force"))
    b.Connect(env_out, slave.GetInputPort("environment_force"))

    if wave:
        wv = AddWaveVariableController(
            b, replace(cfg.wave, time_step=T), cfg.delay, name="wave"
        )
        mctl, sctl = wv.master, wv.slave
        b.Connect(master.GetOutputPort("state"), mctl.GetInputPort("master_state"))
        b.Connect(slave.GetOutputPort("state"), sctl.GetInputPort("slave_state"))
        b.Connect(env_out, sctl.GetInputPort("environment_force"))
        m_force, s_force = (
            mctl.GetOutputPort("master_force"),
            sctl.GetOutputPort("slave_force"),
        )
    else:
        if custom:
            mctl = _add_user_system(b, master_controller, "master_controller")
            sctl = _add_user_system(b, slave_controller, "slave_controller")
        else:
            step = None if cfg.continuous_controller else T
            if (
                step is None
                and not bare
                and cfg.operator is not None
                and cfg.operator.holding
            ):
                _check_continuous_hand_loop(arch)
            mctl, sctl = (
                AddFourChannelController(
                    b, arch, side, step, cfg.discretisation, f"{side}_controller"
                )
                for side in SIDES
            )
        sensed = {
            "master": (master, master.GetOutputPort("hand_force")),
            "slave": (slave, slave.GetOutputPort("contact_force")),
        }
        channel = {}
        for side, other in (("master", "slave"), ("slave", "master")):
            channel[side] = measurement_channel(
                b, cfg.delay, T, f"delay_{side}_to_{other}"
            )
            b.Connect(
                sensed[side][0].GetOutputPort("position"),
                channel[side].GetInputPort("position"),
            )
            b.Connect(sensed[side][1], channel[side].GetInputPort("force"))
        for side, other, ctl in (("master", "slave", mctl), ("slave", "master", sctl)):
            ConnectInputsByName(
                b,
                ctl,
                {
                    "position": sensed[side][0].GetOutputPort("position"),
                    "force": sensed[side][1],
                    "remote_position": channel[other].GetOutputPort("position"),
                    "remote_force": channel[other].GetOutputPort("force"),
                },
                f"{side}_controller",
            )
        m_force, s_force = mctl.GetOutputPort("command"), sctl.GetOutputPort("command")
    b.Connect(m_force, master.GetInputPort("command"))
    b.Connect(s_force, slave.GetInputPort("command"))
    cmd = b.AddSystem(
        MakeSignalBundle(
            [("master_command", 1), ("slave_command", 1)], "commands", "commands"
        )
    )
    b.Connect(m_force, cmd.GetInputPort("master_command"))
    b.Connect(s_force, cmd.GetInputPort("slave_command"))

    b.ExportOutput(master.GetOutputPort("state_and_force"), "master_state_and_force")
    b.ExportOutput(slave.GetOutputPort("state"), "slave_state")
    b.ExportOutput(env_out, "environment_force")
    if two_port:
        vel = b.AddSystem(
            MakeSignalBundle(
                [("hand_velocity", 1), ("environment_velocity", 1)],
                "velocities",
                "port_velocities",
            )
        )
        b.Connect(master.GetOutputPort("velocity"), vel.GetInputPort("hand_velocity"))
        b.Connect(
            slave.GetOutputPort("velocity"), vel.GetInputPort("environment_velocity")
        )
        b.ExportOutput(vel.GetOutputPort("velocities"), "port_velocities")
    logs = []
    for port, name in (
        (master.GetOutputPort("state_and_force"), "master_log"),
        (slave.GetOutputPort("state"), "slave_log"),
        (env_out, "environment_log"),
        (cmd.GetOutputPort("commands"), "command_log"),
    ):
        logs.append(LogVectorOutput(port, b, publish_period=T))
        logs[-1].set_name(name)
    monitor = AddDivergenceMonitor(
        b,
        [(master.GetOutputPort("position"), 0), (slave.GetOutputPort("position"), 0)],
        DEFAULT_CHECK_EVERY * T,
    )
    diagram = b.Build()
    label = (
        cfg.architecture.name
        if isinstance(cfg.architecture, FourChannel)
        else cfg.architecture
    )
    if custom:
        label = "user controllers"
    diagram.set_name(f"teleoperation ({label}, Td = {cfg.delay:g} s)")
    return diagram, TeleoperationHandles(
        master, slave, mctl, sctl, env, *logs, arch, n, T, initialize, op, monitor
    )


def _check_continuous_hand_loop(arch):
    """A biproper ``C6`` and a grasping hand form a true algebraic loop in continuous time."""
    c6 = arch.c6
    if np.any(c6.num) and c6.num.size >= c6.den.size:
        raise ValueError(
            "continuous_controller with a holding hand needs a strictly proper C6: the hand "
            "makes Fh respond to um at once (∂Fh/∂um = -mh/(mm + mh)), so C6(∞) ≠ 0 is an "
            "algebraic loop; set force_filter_tau > 0 (the sampled controller breaks it "
            "with its sampled output)"
        )
