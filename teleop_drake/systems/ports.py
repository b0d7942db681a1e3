"""The port contract of a teleoperator, and named-port wrappers of Drake primitives.

Every block of :func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
is wired **by port name**. A user-written Drake system (a ``LeafSystem`` or a
``Diagram``, continuous or discrete) with the ports below can replace the
four-channel controllers, the environment or the operator (the
``master_controller=``, ``slave_controller=``, ``environment=`` and
``operator=`` arguments of ``MakeTeleoperationDiagram``). Every input is
optional: the diagram connects the inputs a system declares and rejects an
input name it does not provide (``ValueError`` naming it). All signals are
scalars in SI units, positive along the manipulators' common ``+x`` axis
(thesis fig. 2.2, eqs. (2.3)–(2.4)).

Controller (one per side)
-------------------------
========================  =====  ==========================================
input                     unit   meaning
========================  =====  ==========================================
``position``              m      local position: ``xh`` (master), ``xe`` (slave)
``force``                 N      local force sensor: ``Fh``, the hand's force on
                                 the handle (master); ``Fe``, the slave's force
                                 on the environment, ``= -f_env`` (slave)
``remote_position``       m      the other side's ``position``, ``Td`` late
``remote_force``          N      the other side's ``force``, ``Td`` late
========================  =====  ==========================================

Output ``command`` (N): the actuator force ``um`` / ``us`` on the own
manipulator (eqs. (2.3)–(2.4): ``Zm Vh = Fh + um``, ``Zs Ve = -Fe + us``).
A controller that holds the operator's hand must not have direct
feedthrough from ``force`` to ``command`` (the hand makes ``Fh`` respond to
``um`` at once): sample it, as the built-in controllers do (their output is
a sampled state).

Environment
-----------
Inputs ``position`` (m) and ``velocity`` (m/s) of the slave; output
``force`` (N): the force the environment exerts **on** the slave, ``f_env``
(``≤ 0`` for a wall that only pushes back).

Operator
--------
Inputs ``position`` (m) and ``velocity`` (m/s) of the handle; output
``force`` (N): the hand's force on the handle, ``Fh``. The handle's force
sensor reads it exactly; a hand mass must be part of the system's own
dynamics (an output depending on the handle's acceleration would be an
algebraic loop). The built-in operator (:class:`OperatorConfig`) instead
moves its mass rigidly with the handle, inside the master plant.

Manipulators (built by the package)
-----------------------------------
Master: inputs ``command`` (N), ``external_force`` (N) and, with a holding
impedance, ``intent`` ``[x_ref (m), v_ref (m/s)]``; outputs
``position``, ``velocity``, ``hand_force`` (``Fh``), ``state`` ``[x, v]``
and ``state_and_force`` ``[x, v, Fh]``. Slave: inputs ``command``,
``environment_force`` (``f_env``); outputs ``position``, ``velocity``,
``contact_force`` (``Fe = -f_env``) and ``state``.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    Multiplexer,
    Selector,
    SelectorParams,
)

__all__ = [
    "ConnectInputsByName",
    "MakeConstantSource",
    "MakeNamedPortDiagram",
    "MakeSignalBundle",
    "MakeSignalRouter",
    "unnamed_ports",
]


def MakeNamedPortDiagram(system, inputs, outputs, name, core_name="core"):
    """Give a one-input, one-output system named ports, as a small ``Diagram``.

    The packed input is assembled by a ``Multiplexer`` from the named inputs
    and the packed output is split by a ``Demultiplexer`` into the named
    outputs (a single named port is exported directly). Both are C++, so the
    diagram keeps the system's speed and scalar types (``AutoDiffXd`` for
    ``Linearize``).

    Parameters
    ----------
    system : System
        One vector input port (or none, with ``inputs=[]``) and one vector
        output port.
    inputs, outputs : list of (str, int)
        ``(name, size)`` in the order of the packed vector; sizes must add up
        to the system's input and output sizes.
    name : str
        The diagram's name.
    core_name : str
        The name of ``system`` inside the diagram.

    Returns
    -------
    Diagram
        Input and output ports named as given.

    Raises
    ------
    ValueError
        If the sizes do not add up.
    """
    b = DiagramBuilder()
    core = b.AddNamedSystem(core_name, system)
    for ports, count, get, label in (
        (inputs, system.num_input_ports(), system.get_input_port, "inputs"),
        (outputs, system.num_output_ports(), system.get_output_port, "outputs"),
    ):
        total = sum(size for _, size in ports)
        actual = get().size() if count else 0
        if count > 1 or total != actual:
            raise ValueError(
                f"{label} of {name!r} must add up to the size {actual} of the "
                f"system's single port; got {ports}"
            )
    if len(inputs) == 1:
        b.ExportInput(core.get_input_port(), inputs[0][0])
    elif inputs:
        mux = b.AddNamedSystem("inputs", Multiplexer([size for _, size in inputs]))
        b.Connect(mux.get_output_port(), core.get_input_port())
        for i, (port_name, _) in enumerate(inputs):
            b.ExportInput(mux.get_input_port(i), port_name)
    if len(outputs) == 1:
        b.ExportOutput(core.get_output_port(), outputs[0][0])
    else:
        split = b.AddNamedSystem(
            "outputs", Demultiplexer([size for _, size in outputs])
        )
        b.Connect(core.get_output_port(), split.get_input_port())
        for i, (port_name, _) in enumerate(outputs):
            b.ExportOutput(split.get_output_port(i), port_name)
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


def MakeSignalRouter(inputs, outputs, name):
    """Route named inputs into named outputs by copying entries: one Drake ``Selector``.

    A single C++ leaf with named ports that does every re-packing a
    ``Multiplexer``/``Demultiplexer`` chain would (stack, split, pick); it
    copies values (no arithmetic, so signals are bit-identical), and each
    output depends only on the inputs it selects from (no spurious
    feedthrough, so a router may sit on both sides of a plant). One leaf
    costs one context in a simulation step, where a chain of re-packing
    blocks costs one per block.

    Parameters
    ----------
    inputs : list of (str, int)
        ``(name, size)`` of each input port.
    outputs : list of (str, list)
        ``(name, items)`` of each output port; an item is an input name (all
        its entries, in order) or ``(input name, index)`` (one entry).
    name : str
        The system's name.

    Returns
    -------
    Selector

    Raises
    ------
    ValueError
        An item naming an unknown input or an index outside its size.
    """
    P = SelectorParams
    index = {port: (i, size) for i, (port, size) in enumerate(inputs)}

    def selections(items):
        for item in items:
            port, k = (item, None) if isinstance(item, str) else item
            if port not in index:
                raise ValueError(
                    f"{name!r}: output item {item!r} names no input; "
                    f"inputs are {sorted(index)}"
                )
            i, size = index[port]
            if k is not None and not 0 <= k < size:
                raise ValueError(
                    f"{name!r}: index {k} of input {port!r} must be in [0, {size - 1}]"
                )
            for j in range(size) if k is None else (k,):
                yield P.OutputSelection(input_port_index=i, input_offset=j)

    router = Selector(
        P(
            inputs=[P.InputPortParams(name=port, size=size) for port, size in inputs],
            outputs=[
                P.OutputPortParams(name=port, selections=list(selections(items)))
                for port, items in outputs
            ],
        )
    )
    router.set_name(name)
    return router


def MakeSignalBundle(inputs, output, name):
    """Stack named inputs into one named output (a :func:`MakeSignalRouter`).

    Parameters
    ----------
    inputs : list of (str, int)
        ``(name, size)`` of each input, in stacking order.
    output : str
        The output port's name.
    name : str
        The system's name.

    Returns
    -------
    Selector
        E.g. ``commands`` ``[um, us]`` from ``master_command`` and ``slave_command``.
    """
    return MakeSignalRouter(inputs, [(output, [port for port, _ in inputs])], name)


def MakeConstantSource(value, output, name):
    """A constant vector source with a named output, as a small ``Diagram``.

    Parameters
    ----------
    value : sequence of float
        The constant.
    output : str
        The output port's name.
    name : str
        The diagram's name; the ``ConstantVectorSource`` inside is ``"value"``.

    Returns
    -------
    Diagram
    """
    return MakeNamedPortDiagram(
        ConstantVectorSource(np.asarray(value, dtype=float)),
        [],
        [(output, len(value))],
        name,
        "value",
    )


def ConnectInputsByName(builder, system, sources, role):
    """Connect every input port of ``system`` to the source of the same name.

    Parameters
    ----------
    builder : DiagramBuilder
        Holds ``system`` and the sources.
    system : System
        Its input ports are looked up by name in ``sources``.
    sources : dict of str to OutputPort
        The signals this role is offered (see the module docstring).
    role : str
        Used in the error message, e.g. ``"master_controller"``.

    Raises
    ------
    ValueError
        An input of ``system`` that ``sources`` does not offer.
    """
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        if port.get_name() not in sources:
            raise ValueError(
                f"{role} {system.get_name()!r} has an input {port.get_name()!r}; "
                f"a {role} may have the inputs {sorted(sources)}"
            )
        builder.Connect(sources[port.get_name()], port)


def unnamed_ports(system):
    """Names of ``system``'s ports that are Drake's defaults ``u0, u1, … / y0, y1, …``.

    Parameters
    ----------
    system : System
        Any Drake system.

    Returns
    -------
    list of str
        ``"input u0"``-style labels (empty when every port is named).
    """
    found = []
    for kind, count, get in (
        ("input", system.num_input_ports(), system.get_input_port),
        ("output", system.num_output_ports(), system.get_output_port),
    ):
        for i in range(count):
            label = get(i).get_name()
            if label[:1] in "uy" and label[1:].isdigit():
                found.append(f"{kind} {label}")
    return found
