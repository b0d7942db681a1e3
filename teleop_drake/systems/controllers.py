"""The four-channel bilateral controller in the time domain (thesis fig. 2.3, §5.5.1).

One description serves both domains: a
:class:`~teleop_drake.twoport.fourchannel.FourChannel` (rational blocks
``Cm, Cs, C1 … C6``) is made realisable with :func:`filtered_architecture`
(the second remedy of §5.5.1: each derivative passes through
``1/(τ s + 1)``), and the *same* filtered object gives the analytic hybrid
matrix (``four_channel_network``) and the Drake controller here.

The controller measures positions (encoders) and forces, so a velocity
channel ``G(s) V`` is realised as ``G(s) s X``; with zero initial conditions
the two are identical in continuous time, and in discrete time the
derivative becomes a filtered difference. Each side is one MIMO linear system
(:func:`controller_state_space`):

* master: inputs ``[xh, Fh, xe(t-Td), Fe(t-Td)]``, output
  ``um = -Cm Vh + C6 Fh - C4 Ve(t-Td) - C2 Fe(t-Td)`` (eq. (2.22));
* slave: inputs ``[xe, Fe, xh(t-Td), Fh(t-Td)]``, output
  ``us = -Cs Ve - C5 Fe + C1 Vh(t-Td) + C3 Fh(t-Td)`` (the sign convention of
  eq. (2.24) and (5.1)–(5.4), see ``teleop_drake.twoport.fourchannel``).
"""

from dataclasses import replace

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, LinearSystem
from scipy.signal import cont2discrete, tf2ss

from teleop_drake.systems.ports import MakeNamedPortDiagram
from teleop_drake.twoport.fourchannel import FourChannel, TransferFunction
from teleop_drake.twoport.sampled_loop import check_discretisation, check_time_step

__all__ = [
    "CONTROLLER_INPUTS",
    "SIDES",
    "AddFourChannelController",
    "MakeFourChannelController",
    "TunableFourChannelController",
    "controller_state_space",
    "filtered_architecture",
]

SIDES = ("master", "slave")
_VELOCITY_CHANNELS = ("cm", "cs", "c1", "c4")
_FORCE_CHANNELS = ("c2", "c3", "c5", "c6")


def _degree(p):
    nz = np.flatnonzero(p)
    return -1 if nz.size == 0 else p.size - 1 - nz[0]


def _times_s(tf):
    """``G(s)·s``, cancelling an integrator of ``G`` instead of adding a zero."""
    if tf.den[-1] == 0:
        return TransferFunction(tf.num, tf.den[:-1])
    return TransferFunction(np.polymul(tf.num, [1.0, 0.0]), tf.den)


def _excess(tf):
    """How many orders ``tf`` is improper by (0 if proper)."""
    if _degree(tf.num) < 0:
        return 0
    return max(0, _degree(tf.num) - _degree(tf.den))


def filtered_architecture(arch, tau, force_tau=0.0):
    """Make every block realisable from position and force measurements (§5.5.1).

    Parameters
    ----------
    arch : FourChannel
    tau : float
        Time constant (s) of the derivative filter ``1/(τ s + 1)``; > 0.
    force_tau : float
        Time constant (s, ≥ 0) of a low-pass on every force measurement
        (``C2, C3, C5, C6`` times ``1/(τf s + 1)``): a force-sensor /
        anti-alias filter. 0 (default) adds none.

    Returns
    -------
    FourChannel
        Each velocity block ``G`` (``cm, cs, c1, c4``) is multiplied by
        ``1/(τ s + 1)^k`` with ``k`` the improperness of ``G(s) s``, each force
        block (``c2, c3, c5, c6``) by ``1/(τf s + 1)`` and by ``1/(τ s + 1)^k``
        with ``k`` the improperness of the block itself: the sensor filter is
        not counted as the derivative filter, so with ``τf > 0`` every force
        block is strictly proper (the ideal law's ``C6 = Zcm − 1`` would keep
        ``mm/τf`` at high frequency otherwise). Proper blocks only get the
        sensor filter, so a PD ``kd + kp/s`` becomes
        ``(kd s + kp)/(s (τ s + 1))``: a filtered-difference PD on position.
    """
    if not isinstance(arch, FourChannel):
        raise TypeError(f"arch must be a FourChannel; got {type(arch).__name__}")
    tau = float(tau)
    if not np.isfinite(tau) or tau <= 0:
        raise ValueError(f"tau must be a finite time constant > 0 s; got {tau!r}")
    force_tau = float(force_tau)
    if not np.isfinite(force_tau) or force_tau < 0:
        raise ValueError(
            f"force_tau must be a finite time constant ≥ 0 s; got {force_tau!r}"
        )
    lag = TransferFunction([1.0], [tau, 1.0])
    changes = {}
    for name in _VELOCITY_CHANNELS + _FORCE_CHANNELS:
        g = getattr(arch, name)
        # improperness of the block itself, counted before the sensor filter:
        # τf is a measurement filter, not a remedy for a derivative in G
        k = _excess(_times_s(g) if name in _VELOCITY_CHANNELS else g)
        if name in _FORCE_CHANNELS and force_tau > 0 and np.any(g.num):
            g = g * TransferFunction([1.0], [force_tau, 1.0])
        for _ in range(k):
            g = g * lag
        changes[name] = g
    label = f"τ = {tau:g} s" + (f", τf = {force_tau:g} s" if force_tau > 0 else "")
    return replace(arch, **changes, name=f"{arch.name} ({label})")


def _siso(tf):
    a, b, c, d = tf2ss(tf.num, tf.den)
    return np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(c), np.atleast_2d(d)


_CHANNELS = {  # (block, sign, acts on a position) per input, module docstring order
    "master": (("cm", -1, True), ("c6", 1, False), ("c4", -1, True), ("c2", -1, False)),
    "slave": (("cs", -1, True), ("c5", -1, False), ("c1", 1, True), ("c3", 1, False)),
}
CONTROLLER_INPUTS = ("position", "force", "remote_position", "remote_force")


def _channel_blocks(arch, side):
    """Per input, the SISO ``(a, b, c, d)`` of its signed block (``None`` if zero)."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}; got {side!r}")
    blocks = []
    for name, sign, on_position in _CHANNELS[side]:
        g = getattr(arch, name)
        g = _times_s(g) if on_position else g
        if _excess(g):
            raise ValueError(
                f"block {name} is improper on its measured signal; filter it first "
                "(filtered_architecture)"
            )
        blocks.append(_siso(g * sign) if np.any(g.num) else None)
    return blocks


def controller_state_space(arch, side):
    """Continuous ``(A, B, C, D)`` of one side of a proper four-channel controller.

    Parameters
    ----------
    arch : FourChannel
        Blocks must already be realisable (see :func:`filtered_architecture`).
    side : {"master", "slave"}
        Inputs and output as in the module docstring (positions in m, forces
        in N, output force in N).

    Returns
    -------
    (A, B, C, D) : ndarrays
        ``B`` has 4 columns, ``C`` and ``D`` one row.
    """
    blocks = _channel_blocks(arch, side)
    n = sum(0 if b is None else b[0].shape[0] for b in blocks)
    A, B = np.zeros((n, n)), np.zeros((n, 4))
    C, D = np.zeros((1, n)), np.zeros((1, 4))
    i = 0
    for j, blk in enumerate(blocks):
        if blk is None:
            continue
        a, b, c, d = blk
        m = a.shape[0]
        A[i : i + m, i : i + m] = a
        B[i : i + m, j : j + 1] = b
        C[:, i : i + m] = c
        D[0, j] = d[0, 0]
        i += m
    return A, B, C, D


def MakeFourChannelController(arch, side, time_step=None, discretisation="bilinear"):
    """Drake ``LinearSystem`` for one side of the controller.

    Parameters
    ----------
    arch : FourChannel
        Realisable blocks (see :func:`filtered_architecture`).
    side : {"master", "slave"}
    time_step : float or None
        Sample period ``T`` in s. ``None``: the continuous controller (for
        :func:`~pydrake.systems.primitives.Linearize` and cross-domain
        checks). Otherwise the discretised controller with a *sampled* output:
        its state is ``[x; y]`` with ``x[k+1] = Ad x[k] + Bd u[k]`` and
        ``y[k+1] = Cd x[k] + Dd u[k]``, and the output is ``y``, so during
        ``[t_k, t_k + T)`` the controller holds the force computed from the
        measurements sampled at ``t_k`` — an ideal ZOH with no extra delay and
        no direct feedthrough (no algebraic loops with force sensors).
    discretisation : str
        ``scipy.signal.cont2discrete`` method: ``"bilinear"`` (Tustin,
        default), ``"backward_diff"``, ``"zoh"``, ``"foh"``, ``"euler"``.

    Returns
    -------
    LinearSystem
        Input: 4-vector (module docstring); output: the control force (N).
    """
    A, B, C, D = controller_state_space(arch, side)
    if time_step is None:
        return LinearSystem(A, B, C, D)
    T = check_time_step(time_step)
    check_discretisation(discretisation)
    n = A.shape[0]
    if n:
        ad, bd, cd, dd, _ = cont2discrete((A, B, C, D), T, method=discretisation)
    else:
        ad, bd, cd, dd = A, B, C, D
    a_aug = np.block([[ad, np.zeros((n, 1))], [cd, np.zeros((1, 1))]])
    b_aug = np.vstack([bd, dd])
    c_aug = np.hstack([np.zeros((1, n)), np.ones((1, 1))])
    return LinearSystem(a_aug, b_aug, c_aug, np.zeros((1, 4)), time_period=T)


def _continuous_channels(arch, side, name):
    """One ``LinearSystem`` per channel and an ``Adder``: exact per-port feedthrough."""
    b = DiagramBuilder()
    total = b.AddNamedSystem("sum", Adder(len(CONTROLLER_INPUTS), 1))
    zero = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))
    for k, (port, blk) in enumerate(
        zip(CONTROLLER_INPUTS, _channel_blocks(arch, side), strict=True)
    ):
        channel = b.AddNamedSystem(port, LinearSystem(*(zero if blk is None else blk)))
        b.ExportInput(channel.get_input_port(), port)
        b.Connect(channel.get_output_port(), total.get_input_port(k))
    b.ExportOutput(total.get_output_port(), "command")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram


def AddFourChannelController(builder, arch, side, time_step, discretisation, name):
    """Add one side of the four-channel controller with named ports.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the controller.
    arch : FourChannel
        Realisable blocks (see :func:`filtered_architecture`).
    side : {"master", "slave"}
    time_step : float or None
        As for :func:`MakeFourChannelController`; ``None`` (continuous) realises
        each channel as its own ``LinearSystem`` summed by an ``Adder``, so
        that ``force → command`` has direct feedthrough only if that channel
        has (``C6``/``C5`` biproper), not because another channel has.
    discretisation : str
        As for :func:`MakeFourChannelController`.
    name : str
        The controller's name in ``builder``.

    Returns
    -------
    Diagram
        Inputs ``position`` (m), ``force`` (N), ``remote_position`` (m),
        ``remote_force`` (N) and output ``command`` (N), the port contract of
        :mod:`teleop_drake.systems.ports`. Sampled: the ``LinearSystem`` of
        :func:`MakeFourChannelController` is its subsystem ``"law"``.
    """
    if time_step is None:
        system = _continuous_channels(arch, side, name)
    else:
        system = MakeNamedPortDiagram(
            MakeFourChannelController(arch, side, time_step, discretisation),
            [(port, 1) for port in CONTROLLER_INPUTS],
            [("command", 1)],
            name,
            "law",
        )
    return builder.AddSystem(system)


class TunableFourChannelController(LeafSystem):
    """One side of the sampled four-channel law with its matrices as numeric parameters.

    .. pydrake_system::

        name: TunableFourChannelController
        input_ports:
        - position
        - force
        - remote_position
        - remote_force
        output_ports:
        - command

    The same recursion as the sampled :func:`MakeFourChannelController`
    (state ``z = [x; y]``, ``z[k+1] = A z[k] + B u[k]``, output ``y``, held
    on ``[t_k, t_k + T)``), but ``A`` and ``B`` live in the Context, so
    :meth:`set_law` can change the controller (e.g. its gains) between two
    steps of a running simulation; the state carries over. Ports as
    :func:`AddFourChannelController` (m, N in; N out).

    Parameters
    ----------
    law : LinearSystem
        A sampled :func:`MakeFourChannelController` system: its ``A``, ``B``
        and period are the defaults.
    """

    def __init__(self, law):
        super().__init__()
        self._period = _sampled_period(law)
        self._shape = law.A().shape[0], law.B().shape[1]
        self._inputs = [self.DeclareVectorInputPort(p, 1) for p in CONTROLLER_INPUTS]
        self._law = self.DeclareNumericParameter(BasicVector(self._pack(law)))
        self._state = self.DeclareDiscreteState(self._shape[0])
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self.Update
        )
        self.DeclareVectorOutputPort(
            "command", 1, self.CalcCommand, prerequisites_of_calc={self.xd_ticket()}
        )

    def _pack(self, law):
        if (
            _sampled_period(law) != self._period
            or (law.A().shape[0], law.B().shape[1]) != self._shape
        ):
            raise ValueError(
                f"law must be sampled at {self._period:g} s with {self._shape[0]} states and "
                f"{self._shape[1]} inputs (the controller's order is fixed); got period "
                f"{law.time_period():g} s, A {law.A().shape}, B {law.B().shape}"
            )
        return np.hstack([law.A(), law.B()]).ravel()

    def set_law(self, context, law):
        """Write ``law``'s ``A``, ``B`` into this system's ``context``.

        Raises
        ------
        ValueError
            If ``law`` has another period, order or input count.
        """
        context.get_mutable_numeric_parameter(self._law).SetFromVector(self._pack(law))

    def Update(self, context, discrete_state):
        """``z[k+1] = A z[k] + B u[k]`` with ``u`` sampled at ``t_k``."""
        n, m = self._shape
        ab = context.get_numeric_parameter(self._law).get_value().reshape(n, n + m)
        u = np.array([port.Eval(context)[0] for port in self._inputs])
        z = context.get_discrete_state(self._state).get_value()
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            ab[:, :n] @ z + ab[:, n:] @ u
        )

    def CalcCommand(self, context, output):
        """The held command ``y`` (N), the last state."""
        output.SetAtIndex(
            0, context.get_discrete_state(self._state).GetAtIndex(self._shape[0] - 1)
        )


def _sampled_period(law):
    if (
        not isinstance(law, LinearSystem)
        or law.time_period() <= 0
        or law.C().shape[0] != 1
    ):
        raise ValueError("law must be a sampled MakeFourChannelController LinearSystem")
    c, d = law.C(), law.D()
    if np.any(c[0, :-1]) or c[0, -1] != 1 or np.any(d):
        raise ValueError(
            "law must output its last state (MakeFourChannelController, sampled)"
        )
    return law.time_period()
