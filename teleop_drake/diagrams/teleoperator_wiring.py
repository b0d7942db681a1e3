"""Named-port wiring shared by the teleoperation diagrams.

The teleoperator of :func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
and its variants (the TDPN passivity diagram of
:mod:`teleop_drake.diagrams.teleoperation_passivity`, the adaptive diagram of
:mod:`teleop_drake.diagrams.adaptive_teleoperation`) are built from the same
named-port blocks (:mod:`teleop_drake.systems.ports`), wired here once:

* :func:`AddEnvironment` — the environment of an :class:`EnvironmentConfig`;
* :func:`MakeOperatorSources` / :func:`AddOperatorSources` — the built-in
  operator's intent and external force;
* :func:`AddMeasurementChannels` — the local measurements of both sides
  through the communication channel, returned as each controller's inputs;
* :func:`AddTeleoperatorRecord` — the applied commands, the exported
  outputs and the four standard loggers.
"""

import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from teleop_drake.diagrams.teleoperation_config import (
    ENVIRONMENTS,
    intent_trajectory,
)
from teleop_drake.systems.communication import AddMeasurementChannel
from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    HuntCrossleyEnvironment,
    KelvinVoigtConfig,
    KelvinVoigtEnvironment,
    MakeSymbolicHuntCrossleyEnvironment,
    MakeSymbolicKelvinVoigtEnvironment,
    SetSymbolicEnvironmentParameters,
)
from teleop_drake.systems.ports import MakeNamedPortDiagram, MakeSignalBundle

__all__ = [
    "AddEnvironment",
    "AddMeasurementChannels",
    "AddOperatorSources",
    "AddTeleoperatorRecord",
    "MakeOperatorSources",
    "TELEOPERATOR_LOGS",
]

TELEOPERATOR_LOGS = ("master_log", "slave_log", "environment_log", "command_log")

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


def AddOperatorSources(builder, master, intent, external_force, duration, time_step):
    """Add the built-in operator's sources and connect them to ``master``.

    Parameters
    ----------
    builder : DiagramBuilder
        Holds ``master``.
    master : System
        A :func:`~teleop_drake.systems.manipulators.MakeMasterManipulator`
        (inputs ``intent`` — if it has one — and ``external_force``).
    intent : IntentConfig or None
        The intended motion (:func:`intent_trajectory`); ``None`` holds
        ``x_ref = v_ref = 0``.
    external_force : float
        ``F_ext`` (N), constant.
    duration : float
        Length (s) of the intent trajectory (it holds its last value after).
    time_step : float
        Controller period ``T`` (s), the trajectory's knot spacing.

    Returns
    -------
    Diagram
        The :func:`MakeOperatorSources` named ``"operator"``.
    """
    ref = (
        PiecewisePolynomial(np.zeros((2, 1)))
        if intent is None
        else intent_trajectory(intent, duration, time_step)
    )
    op = builder.AddSystem(
        MakeOperatorSources(ref, external_force, master.HasInputPort("intent"))
    )
    for i in range(op.num_output_ports()):
        port = op.get_output_port(i)
        builder.Connect(port, master.GetInputPort(port.get_name()))
    return op


def AddMeasurementChannels(
    builder, master, slave, delay, time_step, measurement_channel=AddMeasurementChannel
):
    """Send each side's local measurements to the other side; return each controller's inputs.

    The master measures ``position`` and ``hand_force`` (``Fh``), the slave
    ``position`` and ``contact_force`` (``Fe = -f_env``); one channel per
    direction, named ``delay_master_to_slave`` / ``delay_slave_to_master``,
    carries both signals ``Td`` late (eqs. (5.1)–(5.2)).

    Parameters
    ----------
    builder : DiagramBuilder
        Holds ``master`` and ``slave`` (named-port manipulators).
    master, slave : System
    delay : float
        One-way delay ``Td`` (s), a multiple of ``time_step``.
    time_step : float
        Sample period ``T`` (s).
    measurement_channel : callable
        ``measurement_channel(builder, delay, time_step, name)`` adds one
        direction and returns anything with ``GetInputPort(signal)`` /
        ``GetOutputPort(signal)`` for ``"position"`` and ``"force"``
        (default :func:`~teleop_drake.systems.communication.AddMeasurementChannel`).

    Returns
    -------
    dict
        ``{"master": sources, "slave": sources}``, each a dict of the
        controller inputs of :mod:`teleop_drake.systems.ports` (``position``,
        ``force``, ``remote_position``, ``remote_force``) to the output
        ports that feed them (for :func:`~teleop_drake.systems.ports.ConnectInputsByName`).
    """
    local = {
        "master": {
            "position": master.GetOutputPort("position"),
            "force": master.GetOutputPort("hand_force"),
        },
        "slave": {
            "position": slave.GetOutputPort("position"),
            "force": slave.GetOutputPort("contact_force"),
        },
    }
    channel = {}
    for side, other in (("master", "slave"), ("slave", "master")):
        channel[side] = measurement_channel(
            builder, delay, time_step, f"delay_{side}_to_{other}"
        )
        for signal, port in local[side].items():
            builder.Connect(port, channel[side].GetInputPort(signal))
    return {
        side: {
            **local[side],
            "remote_position": channel[other].GetOutputPort("position"),
            "remote_force": channel[other].GetOutputPort("force"),
        }
        for side, other in (("master", "slave"), ("slave", "master"))
    }


def AddTeleoperatorRecord(
    builder, master, slave, environment_force, master_command, slave_command, time_step
):
    """Bundle the applied commands, export the standard outputs, add the four loggers.

    Exports ``master_state_and_force`` ``[x, v, Fh]``, ``slave_state``
    ``[x, v]`` and ``environment_force`` (``f_env``), in that order.

    Parameters
    ----------
    builder : DiagramBuilder
        Holds the named-port manipulators ``master`` and ``slave``.
    master, slave : System
    environment_force : OutputPort
        ``f_env`` (N), the environment's force on the slave.
    master_command, slave_command : OutputPort
        ``um``, ``us`` (N) as applied to the manipulators.
    time_step : float
        Publish period (s) of the loggers.

    Returns
    -------
    (Selector, list of VectorLogSink)
        ``"commands"`` (output ``commands`` ``[um, us]``) and the loggers
        named as in :data:`TELEOPERATOR_LOGS`: master ``[x, v, Fh]``, slave
        ``[x, v]``, ``f_env`` and ``[um, us]``.
    """
    b = builder
    cmd = b.AddSystem(
        MakeSignalBundle(
            [("master_command", 1), ("slave_command", 1)], "commands", "commands"
        )
    )
    b.Connect(master_command, cmd.GetInputPort("master_command"))
    b.Connect(slave_command, cmd.GetInputPort("slave_command"))
    b.ExportOutput(master.GetOutputPort("state_and_force"), "master_state_and_force")
    b.ExportOutput(slave.GetOutputPort("state"), "slave_state")
    b.ExportOutput(environment_force, "environment_force")
    logs = []
    for port, name in zip(
        (
            master.GetOutputPort("state_and_force"),
            slave.GetOutputPort("state"),
            environment_force,
            cmd.GetOutputPort("commands"),
        ),
        TELEOPERATOR_LOGS,
        strict=True,
    ):
        logs.append(LogVectorOutput(port, b, publish_period=time_step))
        logs[-1].set_name(name)
    return cmd, logs
