"""Master and slave 1-DOF manipulators, continuous plants (thesis eqs. (2.3)–(2.4), (5.24)).

Both are Drake ``LinearSystem``s (C++, AutoDiff- and symbolic-convertible).
The master carries the operator's hand when the operator holds it: the hand's
mass moves rigidly with the handle, and the handle's force sensor reads the
hand force ``Fh`` (eq. (2.1)), which is then an output with direct
feedthrough from the control force — exact, and free of algebraic loops
because the controllers' outputs are sampled states.

:func:`MakeMasterManipulator` and :func:`MakeSlaveManipulator` are the
named-port forms the teleoperation diagrams use (ports in
:mod:`teleop_drake.systems.ports`); :func:`MakeMasterPlant` and
:func:`MakeSlavePlant` are the bare ``LinearSystem`` models inside them
(for ``DiscreteTimeApproximation`` and packed wiring).
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Gain, LinearSystem, MatrixGain, PassThrough

from teleop_drake.manipulator_models import (
    ManipulatorConfig,
    OperatorConfig,
    master_coefficients,
    slave_coefficients,
)
from teleop_drake.systems.ports import MakeSignalRouter

__all__ = [
    "MakeHandForceSensor",
    "MakeMasterManipulator",
    "MakeMasterPlant",
    "MakeSlaveManipulator",
    "MakeSlavePlant",
    "ManipulatorConfig",
    "OperatorConfig",
]


def MakeMasterPlant(master, operator=None):
    """Master manipulator, optionally grasped by the operator.

    Parameters
    ----------
    master : ManipulatorConfig
    operator : OperatorConfig or None
        ``None`` or ``holding=False``: the free master, ``Fh = 0``.

    Returns
    -------
    LinearSystem
        State and output ``[x, v]`` (m, m/s). Input ``[um, x_ref, v_ref, F_ext]``
        (N, m, m/s, N). With ``M = mm + mh``:
        ``M a = um + F_ext - (bm + bh) v - kh (x - x_ref) + bh v_ref``. The
        hand force is :func:`MakeHandForceSensor`.
    """
    A, B, _ = master_coefficients(master, operator)
    return LinearSystem(A, B, np.eye(2), np.zeros((2, 4)))


def MakeHandForceSensor(master, operator=None):
    """The handle's force sensor: ``Fh = mm a + bm v - um`` as a ``MatrixGain``.

    Parameters ``master`` (ManipulatorConfig) and ``operator`` (OperatorConfig
    or None) as in :func:`MakeMasterPlant`.

    Input ``[x, v, um, x_ref, v_ref, F_ext]`` (the master plant's state and
    input), output ``Fh`` (N), the hand's force on the handle (eq. (2.1)):
    ``F_ext - mh a - bh (v - v_ref) - kh (x - x_ref)`` while holding, 0 when
    released. A separate block so that the plant itself has no direct
    feedthrough.
    """
    _, _, row = master_coefficients(master, operator)
    return MatrixGain(row.reshape(1, 6))


def MakeSlavePlant(slave):
    """Slave manipulator, ``ms a = us + f_env - bs v`` (eq. (2.4) with ``Fe = -f_env``).

    Parameters
    ----------
    slave : ManipulatorConfig

    Returns
    -------
    LinearSystem
        State and output ``[x, v]``; input ``[us, f_env]`` (N) with ``f_env``
        the force the environment exerts *on* the slave (the sensor reads
        ``Fe = -f_env``).
    """
    A, B = slave_coefficients(slave)
    return LinearSystem(A, B, np.eye(2), np.zeros((2, 2)))


def _add_router(builder, plant, inputs, extra_inputs=(), extra_outputs=()):
    """Add the manipulator's ``signals`` router (:func:`MakeSignalRouter`) around ``plant``.

    Its inputs are the manipulator's exported ``inputs`` (stacked in order
    into the plant's input), the plant's ``state`` ``[x, v]`` and
    ``extra_inputs``; it exports ``position``, ``velocity`` and the plant's
    ``state``, and also computes ``extra_outputs`` (the connections of those
    are the caller's). One leaf instead of a Mux/Demux chain: a context less
    per block in every simulation step. Returns the router.
    """
    router = builder.AddNamedSystem(
        "signals",
        MakeSignalRouter(
            list(inputs) + [("state", 2)] + list(extra_inputs),
            [
                ("plant_input", [port for port, _ in inputs]),
                ("position", [("state", 0)]),
                ("velocity", [("state", 1)]),
            ]
            + list(extra_outputs),
            "signals",
        ),
    )
    for port, _ in inputs:
        builder.ExportInput(router.GetInputPort(port), port)
    builder.Connect(router.GetOutputPort("plant_input"), plant.get_input_port())
    builder.Connect(plant.get_output_port(), router.GetInputPort("state"))
    for port in ("position", "velocity"):
        builder.ExportOutput(router.GetOutputPort(port), port)
    builder.ExportOutput(plant.get_output_port(), "state")
    return router


def _holds_intent(operator):
    return (
        operator is not None
        and operator.holding
        and (operator.damping != 0 or operator.stiffness != 0)
    )


def _massless_hand(operator):
    return (
        operator is not None
        and operator.holding
        and operator.mass == operator.damping == operator.stiffness == 0
    )


def MakeMasterManipulator(master, operator=None, name="master"):
    """The master of :func:`MakeMasterPlant` with its hand force sensor, as named ports.

    Parameters
    ----------
    master : ManipulatorConfig
    operator : OperatorConfig or None
        The grasping hand (eq. (2.1)); ``None`` or ``holding=False``: the
        free master.
    name : str
        The diagram's name.

    Returns
    -------
    Diagram
        Inputs ``command`` (``um``, N), ``intent`` ``[x_ref (m), v_ref (m/s)]``
        — only when the hand holds with a damping or stiffness — and
        ``external_force`` (``F_ext``, N).
        Outputs ``position`` (m), ``velocity`` (m/s), ``hand_force``
        (``Fh``, N, :func:`MakeHandForceSensor`: direct feedthrough from
        ``command``), ``state`` ``[x, v]`` and ``state_and_force``
        ``[x, v, Fh]``. Subsystems ``"plant"`` and ``"hand_force_sensor"``
        (for a holding hand of zero impedance, ``OperatorConfig(0, 0, 0)``,
        a wire: ``Fh = F_ext`` exactly, the two-port and user-operator case).
    """
    A, B, row = master_coefficients(master, operator)
    # input columns of the plant: [um, x_ref, v_ref, F_ext]
    if _holds_intent(operator):
        columns, ports = (
            [0, 1, 2, 3],
            [("command", 1), ("intent", 2), ("external_force", 1)],
        )
    else:
        columns, ports = [0, 3], [("command", 1), ("external_force", 1)]
    b = DiagramBuilder()
    plant = b.AddNamedSystem(
        "plant", LinearSystem(A, B[:, columns], np.eye(2), np.zeros((2, len(columns))))
    )
    massless = _massless_hand(operator)
    # one router re-packs every signal: plant input, sensor input, state split
    router = _add_router(
        b,
        plant,
        ports,
        [("hand_force", 1)],
        [("state_and_force", ["state", "hand_force"])]
        + ([] if massless else [("sensor_input", ["state"] + [p for p, _ in ports])]),
    )
    if massless:
        # the sensor reads the applied force exactly (and has no feedthrough
        # from ``command``)
        sensor = b.AddNamedSystem("hand_force_sensor", PassThrough(1))
        b.ConnectInput("external_force", sensor.get_input_port())
    else:
        sensor = b.AddNamedSystem(
            "hand_force_sensor",
            MatrixGain(np.concatenate([row[:2], row[2:][columns]]).reshape(1, -1)),
        )
        b.Connect(router.GetOutputPort("sensor_input"), sensor.get_input_port())
    b.Connect(sensor.get_output_port(), router.GetInputPort("hand_force"))
    b.ExportOutput(sensor.get_output_port(), "hand_force")
    b.ExportOutput(router.GetOutputPort("state_and_force"), "state_and_force")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


def MakeSlaveManipulator(slave, name="slave"):
    """The slave of :func:`MakeSlavePlant` with its contact force sensor, as named ports.

    Parameters
    ----------
    slave : ManipulatorConfig
    name : str
        The diagram's name.

    Returns
    -------
    Diagram
        Inputs ``command`` (``us``, N) and ``environment_force`` (``f_env``,
        N, the environment's force on the slave). Outputs ``position`` (m),
        ``velocity`` (m/s), ``state`` ``[x, v]`` and ``contact_force``
        (``Fe = -f_env``, N: what the slave's force sensor reads, eq. (2.4)).
        Subsystem ``"plant"``.
    """
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", MakeSlavePlant(slave))
    _add_router(b, plant, [("command", 1), ("environment_force", 1)])
    sensor = b.AddNamedSystem("contact_force_sensor", Gain(-1.0, 1))
    b.ConnectInput("environment_force", sensor.get_input_port())
    b.ExportOutput(sensor.get_output_port(), "contact_force")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram
