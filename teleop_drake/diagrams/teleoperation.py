"""Bilateral teleoperation diagram: operator, master, controllers, delay lines, slave, environment.

``MakeTeleoperationDiagram(config) -> (diagram, handles)`` in the style of
Drake's diagram tutorials: every system is named, handles give direct access
to the parts and their loggers. The controller is described once, as a
:class:`~teleop_drake.twoport.fourchannel.FourChannel`, by
:func:`four_channel_architecture`; the frequency-domain two-port of the same
description is ``four_channel_network(omega, four_channel_architecture(cfg))``.
The configuration lives in :mod:`~teleop_drake.diagrams.teleoperation_config`
and the wiring shared with the passivity and adaptive diagrams in
:mod:`~teleop_drake.diagrams.teleoperator_wiring`; both are importable from here.

Signal flow (all forces in N, positions in m), every arrow a connection
between named ports (:mod:`teleop_drake.systems.ports`)::

    operator ─[intent = (x_ref, v_ref), external_force]─► master
    master ─[position, hand_force]─► delay_master_to_slave_{position, force} ─► slave_controller
    slave_controller ─command─► slave ─[position, velocity]─► environment ─force─► slave
    slave ─[position, contact_force = -f_env]─► delay_slave_to_master_{position, force}
          ─► master_controller
    master_controller ─command─► master      (each controller also reads its own side)

:func:`MakeTeleoperationDiagram` takes a user's controllers, environment or
operator model in place of the built-in blocks (same port names).
"""

from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain

from teleop_drake.diagrams.simulation import (
    DEFAULT_CHECK_EVERY,
    AddDivergenceMonitor,
    TeleoperatorRecord,
)
from teleop_drake.diagrams.teleoperation_config import (
    ARCHITECTURES,
    WAVE_VARIABLE,
    EnvironmentConfig,
    IntentConfig,
    TeleoperationConfig,
    check_teleoperation_config,
    four_channel_architecture,
    intent_trajectory,
)
from teleop_drake.diagrams.teleoperator_wiring import (
    AddEnvironment,
    AddMeasurementChannels,
    AddOperatorSources,
    AddTeleoperatorRecord,
    MakeOperatorSources,
)
from teleop_drake.systems.communication import AddMeasurementChannel, delay_samples
from teleop_drake.systems.controllers import SIDES, AddFourChannelController
from teleop_drake.systems.manipulators import (
    MakeMasterManipulator,
    MakeSlaveManipulator,
    OperatorConfig,
)
from teleop_drake.systems.ports import (
    ConnectInputsByName,
    MakeNamedPortDiagram,
    MakeSignalBundle,
)
from teleop_drake.systems.wave_variable import AddWaveVariableController
from teleop_drake.twoport.fourchannel import FourChannel

__all__ = [
    "ARCHITECTURES",
    "AddEnvironment",
    "EnvironmentConfig",
    "IntentConfig",
    "MakeOperatorSources",
    "MakeTeleoperationDiagram",
    "TeleoperationConfig",
    "TeleoperationHandles",
    "four_channel_architecture",
    "intent_trajectory",
]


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
    check_teleoperation_config(cfg, duration)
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
            op = AddOperatorSources(
                b, master, cfg.intent, cfg.external_force, duration, T
            )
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
        sources = AddMeasurementChannels(
            b, master, slave, cfg.delay, T, measurement_channel
        )
        for side, ctl in (("master", mctl), ("slave", sctl)):
            ConnectInputsByName(b, ctl, sources[side], f"{side}_controller")
        m_force, s_force = mctl.GetOutputPort("command"), sctl.GetOutputPort("command")
    b.Connect(m_force, master.GetInputPort("command"))
    b.Connect(s_force, slave.GetInputPort("command"))
    _, logs = AddTeleoperatorRecord(b, master, slave, env_out, m_force, s_force, T)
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
