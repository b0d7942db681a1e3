"""Communication channels between synchronous discrete controllers.

* :func:`AddDelayLine` adds a constant delay of exactly ``N = Td / T`` samples,
  built on Drake's ``DiscreteTimeDelay``. This is the thesis's constant
  network delay ``Td`` (ch. 5).
* :func:`AddMeasurementChannel` is the same delay for named scalar signals
  (``position`` and ``force`` of one side, sent to the other), one block each.
* :class:`VariableDelayLine` is the same channel with ``N`` a numeric
  parameter (up to a fixed buffer), so a running simulation can change the
  delay between steps (the live view, :mod:`teleop_drake.diagrams.live`).
* :class:`JitteryDelayLine` goes beyond the thesis. Each sample gets its own
  delay, nominal plus jitter, and may be lost. The schedule is drawn once,
  at construction, from a seeded generator (:func:`draw_delay_schedule`).
  The output holds the newest sample that has arrived.

Timing convention used throughout
---------------------------------
A *synchronous discrete consumer* is a discrete system with period ``T`` and
offset 0 that samples its input in its update at ``t_k = k T``. Call
``u_k`` the value such a consumer would read at ``t_k`` if it were wired
straight to the producer. A channel has a delay of ``N`` samples if the
consumer reads ``u_{k−N}`` at ``t_k`` (and the initial value, zero, for
``k < N``). When the producer is itself a discrete system with a state
output, the direct wire already shows the consumer the value that the
producer computed at ``t_{k−1}``. That sample of latency is part of the
direct wire, not of the channel.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import DiscreteTimeDelay, PassThrough

__all__ = [
    "AddDelayLine",
    "AddJitteryDelayLine",
    "AddMeasurementChannel",
    "DelaySchedule",
    "JitteryDelayLine",
    "JitteryDelayConfig",
    "MeasurementChannel",
    "VariableDelayLine",
    "delay_samples",
    "draw_delay_schedule",
]

_MULTIPLE_TOLERANCE = 1e-9  # s: how far Td may be from an integer multiple of T


def delay_samples(delay_sec, time_step):
    """The delay ``Td`` as a whole number of samples ``N = Td / T``.

    Parameters
    ----------
    delay_sec : float
        ``Td`` (s), finite and ≥ 0.
    time_step : float
        ``T`` (s), finite and > 0.

    Returns
    -------
    int
        ``N ≥ 0`` with ``|Td − N T| ≤ 1e-9 s``.

    Raises
    ------
    ValueError
        If ``time_step`` ≤ 0, ``delay_sec`` < 0, either is not finite, or
        ``Td`` is not an integer multiple of ``T`` to within 1e-9 s.
    """
    for name, value in (("delay_sec", delay_sec), ("time_step", time_step)):
        if not (
            isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value)
        ):
            raise ValueError(f"{name} must be a finite real number (s); got {value!r}")
    if not time_step > 0:
        raise ValueError(f"time_step must be > 0 (s); got {time_step}")
    if delay_sec < 0:
        raise ValueError(f"delay_sec must be >= 0 (s); got {delay_sec}")
    n = round(delay_sec / time_step)
    if abs(delay_sec - n * time_step) > _MULTIPLE_TOLERANCE:
        raise ValueError(
            f"delay_sec must be an integer multiple of time_step={time_step} s "
            f"within {_MULTIPLE_TOLERANCE} s; got delay_sec={delay_sec} "
            f"(= {delay_sec / time_step:.6g} samples)"
        )
    return n


def _check_size(size):
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"size must be an integer >= 1; got {size!r}")
    return int(size)


def AddDelayLine(builder, delay_sec, time_step, size, name):
    """Add a constant delay of exactly ``N = delay_sec / time_step`` samples.

    The delay line is for a synchronous discrete consumer with period
    ``time_step`` (see the module's timing convention). At ``t_k`` the
    consumer reads ``u_{k−N}``, and zero for ``k < N``.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the block.
    delay_sec : float
        ``Td`` (s), an integer multiple ``N T`` of ``time_step``, ≥ 0.
    time_step : float
        ``T`` (s), the consumer's period, > 0.
    size : int
        Width of the signal, ≥ 1.
    name : str
        The block's name in the diagram.

    Returns
    -------
    DiscreteTimeDelay or PassThrough
        The block added. Input port 0 (``u``) takes the producer's signal and
        output port 0 (``delayed_u`` or ``y``) goes to the consumer.

    Raises
    ------
    ValueError
        See :func:`delay_samples`, or if ``size`` < 1.

    Notes
    -----
    ``DiscreteTimeDelay(T, M)`` samples its input at every ``t_k`` into an
    ``(M+1)``-slot buffer. Its output at ``t_k``, before the update that
    the consumer also sees, is ``u_{k−M−1}``: ``M + 1`` samples. So
    ``N ≥ 1`` uses ``delay_time_steps = N − 1``. ``N = 0`` adds a
    ``PassThrough``, a wire with direct feedthrough. The caller then wires
    every delay the same way, and the consumer reads ``u_k``. A state-output
    producer still shows the consumer its value from ``t_{k−1}``: that is
    the direct wire, as in the module's timing convention.

    Both blocks are C++, so the delay line is ``AutoDiffXd``- and
    ``Expression``-convertible and a tick costs no Python call (unlike the
    Python :class:`JitteryDelayLine`).
    """
    return builder.AddNamedSystem(name, _delay_block(delay_sec, time_step, size))


def _delay_block(delay_sec, time_step, size):
    n = delay_samples(delay_sec, time_step)
    size = _check_size(size)
    if n == 0:
        return PassThrough(size)
    return DiscreteTimeDelay(
        update_sec=time_step, delay_time_steps=n - 1, vector_size=size
    )


@dataclass(frozen=True)
class MeasurementChannel:
    """One direction's channel added by :func:`AddMeasurementChannel`: its ports by signal name.

    The delay blocks sit in the caller's diagram itself (no wrapping
    subdiagram: each nested ``Diagram`` adds its own context to every step's
    time, state and event propagation), one per signal, named
    ``f"{name}_{signal}"``.

    Attributes
    ----------
    name : str
        The channel's name, the prefix of its blocks' names.
    blocks : dict
        ``signal -> DiscreteTimeDelay`` (``PassThrough`` for ``N = 0``).
    """

    name: str
    blocks: dict

    def GetInputPort(self, signal):
        """The input port (``u``) of ``signal``'s delay block."""
        return self._block(signal).get_input_port(0)

    def GetOutputPort(self, signal):
        """The output port (``delayed_u``, or ``y`` for ``N = 0``) of ``signal``'s delay block."""
        return self._block(signal).get_output_port(0)

    def _block(self, signal):
        if signal not in self.blocks:
            raise ValueError(
                f"channel {self.name!r} carries {sorted(self.blocks)}; "
                f"no signal {signal!r}"
            )
        return self.blocks[signal]


def AddMeasurementChannel(
    builder, delay_sec, time_step, name, signals=("position", "force")
):
    """Add a delay line of :func:`AddDelayLine` for each of the named scalar signals.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the delay blocks, named ``f"{name}_{signal}"``.
    delay_sec : float
        ``Td`` (s), an integer multiple of ``time_step``, ≥ 0.
    time_step : float
        ``T`` (s), the consumer's period, > 0.
    name : str
        The channel's name.
    signals : sequence of str
        One delay block per name, each of size 1; its output is its input
        delayed by ``N = Td / T`` samples (timing as :func:`AddDelayLine`).

    Returns
    -------
    MeasurementChannel
        The ports by signal name (``GetInputPort``/``GetOutputPort``, as a
        system's).
    """
    return MeasurementChannel(
        name,
        {
            signal: AddDelayLine(builder, delay_sec, time_step, 1, f"{name}_{signal}")
            for signal in signals
        },
    )


class VariableDelayLine(LeafSystem):
    """A delay of ``N`` samples with ``N`` a numeric parameter, ``0 ≤ N ≤ max_delay_steps``.

    .. pydrake_system::

        name: VariableDelayLine
        input_ports:
        - position
        - force
        output_ports:
        - position
        - force

    One scalar input and output port per signal name (the default names are
    those of :func:`AddMeasurementChannel`, so it takes that channel's place).
    For a synchronous discrete consumer (module timing convention) the output
    ``signal`` is the input delayed by ``N`` samples, exactly as
    :func:`AddDelayLine`: ``u_{k−N}`` at ``t_k`` (zero for ``k < N``); ``N = 0``
    is a wire.

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0: the consumer's period.
    max_delay_steps : int
        Buffer length ``M ≥ 1``: the largest ``N``.
    delay_steps : int
        Initial ``N`` (the parameter's default), ``0 ≤ N ≤ M``.
    signals : sequence of str
        Port names, one size-1 input and output each.

    Notes
    -----
    The discrete state is the last ``M`` samples ``[u_{k−1}, …, u_{k−M}]``
    (newest first), shifted in by a periodic update at ``t_k = k T``; the
    output reads slot ``N − 1`` (or the input for ``N = 0``). All ``M``
    samples are kept whatever ``N`` is, so setting ``N`` (with
    :meth:`set_delay`) between two steps makes the consumer read
    ``u_{k−N}`` from the next tick on — the channel of a constant delay
    ``N T`` that has been running since ``t = 0``.
    """

    def __init__(
        self, time_step, max_delay_steps, delay_steps=0, signals=("position", "force")
    ):
        super().__init__()
        self._time_step = float(time_step)
        delay_samples(0.0, self._time_step)  # validates time_step
        if (
            isinstance(max_delay_steps, bool)
            or not isinstance(max_delay_steps, (int, np.integer))
            or max_delay_steps < 1
        ):
            raise ValueError(
                f"max_delay_steps must be an integer ≥ 1; got {max_delay_steps!r}"
            )
        self._max = int(max_delay_steps)
        self._size = len(signals)
        self._inputs = [self.DeclareVectorInputPort(name, 1) for name in signals]
        self._buffer = self.DeclareDiscreteState(self._max * self._size)
        self._steps = self.DeclareNumericParameter(
            BasicVector([float(self._check(delay_steps))])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        for i, name in enumerate(signals):
            self.DeclareVectorOutputPort(
                name, 1, lambda c, out, i=i: self.CalcSignal(c, out, i)
            )

    def _check(self, steps):
        if (
            isinstance(steps, bool)
            or not isinstance(steps, (int, np.integer))
            or not (0 <= steps <= self._max)
        ):
            raise ValueError(
                f"delay_steps must be an integer in [0, {self._max}]; got {steps!r}"
            )
        return int(steps)

    @property
    def time_step(self):
        """``T`` (s)."""
        return self._time_step

    @property
    def max_delay_steps(self):
        """The buffer length ``M``."""
        return self._max

    def delay_steps(self, context):
        """``N`` in ``context`` (this system's)."""
        return round(context.get_numeric_parameter(self._steps).GetAtIndex(0))

    def set_delay(self, context, delay_sec):
        """Write ``N = delay_sec / T`` into this system's ``context``; returns ``N``.

        Raises
        ------
        ValueError
            ``delay_sec`` not a multiple of ``T`` (:func:`delay_samples`) or
            beyond ``M T``.
        """
        n = delay_samples(delay_sec, self._time_step)
        if n > self._max:
            raise ValueError(
                f"delay_sec must be ≤ {self._max * self._time_step:g} s (the "
                f"buffer of {self._max} samples); got {delay_sec!r}"
            )
        context.get_mutable_numeric_parameter(self._steps).SetAtIndex(0, float(n))
        return n

    def Update(self, context, discrete_state):
        """Shift the inputs sampled at ``t_k`` into the buffer."""
        old = context.get_discrete_state(self._buffer).get_value()
        new = np.empty_like(old)
        new[: self._size] = [port.Eval(context)[0] for port in self._inputs]
        new[self._size :] = old[: -self._size]
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(new)

    def CalcSignal(self, context, output, i):
        """``u_{k−N}`` of signal ``i`` (the class Notes)."""
        n = self.delay_steps(context)
        if n == 0:
            output.SetAtIndex(0, self._inputs[i].Eval(context)[0])
        else:
            output.SetAtIndex(
                0,
                context.get_discrete_state(self._buffer).GetAtIndex(
                    (n - 1) * self._size + i
                ),
            )


@dataclass
class JitteryDelayConfig:
    """Settings of a :class:`JitteryDelayLine` (a network beyond the thesis).

    Attributes
    ----------
    time_step : float
        ``T`` (s), > 0; 1 ms is the thesis's 1 kHz loop (§5.7.1).
    delay_sec : float
        Nominal delay ``Td`` (s), an integer multiple of ``time_step``,
        ≥ ``time_step``. The default, 0.1 s, is one of the thesis's delays
        (§5.7.2).
    jitter_sec : float
        Half-width ``J`` (s) of the uniform jitter, ≥ 0.
    loss_probability : float
        Probability that a sample is lost, in ``[0, 1]``. Losses are
        independent of each other.
    """

    time_step: float = 1e-3  # s
    delay_sec: float = 0.1  # s
    jitter_sec: float = 0.0  # s
    loss_probability: float = 0.0  # probability in [0, 1]


@dataclass
class DelaySchedule:
    """Per-sample delays and losses of a :class:`JitteryDelayLine`.

    Attributes
    ----------
    delay_steps : numpy.ndarray
        Shape ``(n_samples,)``, int, each ≥ 1. ``delay_steps[j]`` is the delay
        in samples of the sample taken at ``t_j``.
    lost : numpy.ndarray
        Shape ``(n_samples,)``, bool. ``lost[j]`` means the sample taken at
        ``t_j`` never arrives.
    """

    delay_steps: np.ndarray  # samples, shape (n_samples,)
    lost: np.ndarray  # bool, shape (n_samples,)


def _validate_jitter_params(params):
    n = delay_samples(params.delay_sec, params.time_step)
    if n < 1:
        raise ValueError(
            f"delay_sec must be >= time_step={params.time_step} s (one sample); "
            f"got {params.delay_sec}"
        )
    jitter = params.jitter_sec
    if (
        not (isinstance(jitter, (int, float, np.floating)) and math.isfinite(jitter))
        or jitter < 0
    ):
        raise ValueError(f"jitter_sec must be finite and >= 0 (s); got {jitter!r}")
    p = params.loss_probability
    if not (isinstance(p, (int, float, np.floating)) and 0.0 <= p <= 1.0):
        raise ValueError(f"loss_probability must be in [0, 1]; got {p!r}")
    return n


def draw_delay_schedule(params, n_samples, seed):
    """Draw per-sample delays and losses from a seeded generator.

    Parameters
    ----------
    params : JitteryDelayConfig
        The nominal delay, jitter and loss probability.
    n_samples : int
        Number of samples to schedule, ≥ 1. The channel can then run for
        ticks ``0 … n_samples − 1``, up to ``t = (n_samples − 1) T``.
    seed : int
        Seed of ``numpy.random.default_rng``. The same seed gives the same
        schedule.

    Returns
    -------
    DelaySchedule
        ``delay_steps[j] = max(1, rint((Td + J_j) / T))`` with
        ``J_j ~ U(−J, J)``, and ``lost[j] = (U_j < loss_probability)``
        with ``U_j ~ U[0, 1)``. All ``J_j`` are drawn first, then all
        ``U_j``, whatever the settings, so the loss pattern of a seed does
        not depend on ``jitter_sec``.

    Raises
    ------
    ValueError
        If a setting is out of range (see :class:`JitteryDelayConfig`) or
        ``n_samples`` < 1.
    """
    n_nominal = _validate_jitter_params(params)
    if (
        isinstance(n_samples, bool)
        or not isinstance(n_samples, (int, np.integer))
        or n_samples < 1
    ):
        raise ValueError(f"n_samples must be an integer >= 1; got {n_samples!r}")
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-params.jitter_sec, params.jitter_sec, size=n_samples)
    uniform = rng.random(size=n_samples)
    steps = np.rint(n_nominal + jitter / params.time_step).astype(np.int64)
    return DelaySchedule(
        delay_steps=np.maximum(steps, 1), lost=uniform < params.loss_probability
    )


class JitteryDelayLine(LeafSystem):
    """A channel with a per-sample delay and packet loss; holds the newest arrival.

    .. pydrake_system::

        name: JitteryDelayLine
        input_ports:
        - u
        output_ports:
        - delayed_u

    Ports
    -----
    u : input, size ``size``
        The producer's signal, sampled at every ``t_k = k T``.
    delayed_u : output, size ``size``
        The newest sample that has arrived. This is the state only: no direct
        feedthrough. Units are those of ``u``.

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0: the period of the sampling, and of the consumer.
    size : int
        Signal width, ≥ 1.
    schedule : DelaySchedule
        Per-sample delays (≥ 1 sample) and loss flags. See
        :func:`draw_delay_schedule`.

    Raises
    ------
    ValueError
        If ``time_step``, ``size`` or ``schedule`` is invalid.
    RuntimeError
        From the simulator, if an update runs past the schedule (tick
        ``k ≥ n_samples``).

    Notes
    -----
    Sample ``u_j`` (taken at ``t_j``) with delay ``d_j`` *arrives at*
    ``t_{j+d_j}``. A synchronous consumer may use it from its update at
    ``t_{j+d_j}`` on, unless ``lost[j]``. At ``t_k`` the consumer reads

    .. math::

        y_k = u_{j^*(k)}, \\qquad j^*(k) = \\max\\{ j : j + d_j \\le k,
        \\ \\neg\\,\\mathrm{lost}_j \\},

    and the initial value, zero, while that set is empty. The output is
    therefore the newest sample (by send time) that has arrived. A lost
    packet, or one overtaken by a newer packet (out-of-order arrival), does
    not change the output: it holds the last sample. With ``d_j ≡ N`` and
    no losses, ``y_k = u_{k−N}``, exactly :func:`AddDelayLine` with
    ``Td = N T``. One sample is the least delay, because the output is a
    state.

    Implementation: a periodic update at ``t_k`` writes ``u_k`` into a ring
    buffer of ``R = max d_j`` slots. It moves ``j*`` to the newest sample
    arriving at ``t_{k+1}``, if that is newer, and copies ``u_{j*}`` into
    the output state. Which sample arrives when is tabulated at
    construction, so no random number is drawn during a simulation. The
    tick counter ``k`` is part of the state, so the block must start at
    ``t = 0`` with the default state. The block is ``float`` only; a
    time-varying delay has no useful linearisation.
    """

    def __init__(self, time_step, size, schedule):
        super().__init__()
        delay_samples(0.0, time_step)  # validates time_step
        self._size = _check_size(size)
        delays = np.asarray(schedule.delay_steps)
        lost = np.asarray(schedule.lost)
        if delays.ndim != 1 or delays.size < 1 or lost.shape != delays.shape:
            raise ValueError(
                "schedule.delay_steps and schedule.lost must be 1-D of the same "
                f"length >= 1; got shapes {delays.shape} and {lost.shape}"
            )
        if not np.issubdtype(delays.dtype, np.integer) or delays.min() < 1:
            raise ValueError("schedule.delay_steps must be integers >= 1 (samples)")
        if lost.dtype != bool:
            raise ValueError("schedule.lost must be a bool array")
        self._time_step = float(time_step)
        self._n_samples = delays.size
        self._ring = int(delays.max())
        # arrival[k]: newest j whose sample becomes readable at t_{k+1}, i.e.
        # j + d_j = k + 1, or -1 if none. Ticks run to n_samples + R - 1.
        arrival = np.full(self._n_samples + self._ring, -1, dtype=np.int64)
        sent = np.arange(self._n_samples)
        kept = ~lost
        np.maximum.at(arrival, (sent + delays - 1)[kept], sent[kept])
        self._arrival = arrival
        self._input = self.DeclareVectorInputPort("u", self._size)
        self._output_index = self.DeclareDiscreteState(self._size)
        # memory = [ring (R × size, row-major), tick k, newest arrived j*]
        memory = np.zeros(self._ring * self._size + 2)
        memory[-1] = -1.0
        self._memory_index = self.DeclareDiscreteState(BasicVector(memory))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        self._output = self.DeclareStateOutputPort("delayed_u", self._output_index)

    def get_u_input_port(self):
        """Input port ``u``: the producer's signal."""
        return self._input

    def get_delayed_u_output_port(self):
        """Output port ``delayed_u``: the newest arrived sample (state only)."""
        return self._output

    def n_samples(self):
        """Number of scheduled samples; ticks ``0 … n_samples − 1`` may run."""
        return self._n_samples

    def Update(self, context, discrete_state):
        """Periodic update at ``t_k``: store ``u_k``, deliver the newest arrival."""
        memory = context.get_discrete_state(self._memory_index).CopyToVector()
        ring_size = self._ring * self._size
        k = int(memory[ring_size])
        if k >= self._n_samples:
            raise RuntimeError(
                f"JitteryDelayLine {self.get_name()!r}: the schedule has "
                f"{self._n_samples} samples (up to t = "
                f"{(self._n_samples - 1) * self._time_step:g} s); tick {k} is past it"
            )
        slot = (k % self._ring) * self._size
        memory[slot : slot + self._size] = self._input.Eval(context)
        newest = int(memory[ring_size + 1])
        arriving = int(self._arrival[k])
        memory[ring_size] = k + 1
        if arriving > newest:
            memory[ring_size + 1] = arriving
            source = (arriving % self._ring) * self._size
            discrete_state.get_mutable_vector(self._output_index).SetFromVector(
                memory[source : source + self._size]
            )
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(memory)


def AddJitteryDelayLine(builder, params, size, n_samples, seed, name):
    """Draw a schedule and add a :class:`JitteryDelayLine` to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the block.
    params : JitteryDelayConfig
        Nominal delay, jitter, loss probability and ``time_step``.
    size : int
        Signal width, ≥ 1.
    n_samples : int
        Ticks to schedule, ≥ 1. Use ``ceil(duration / T) + 1`` for a run of
        ``duration`` seconds.
    seed : int
        Seed of the schedule (see :func:`draw_delay_schedule`).
    name : str
        The block's name in the diagram.

    Returns
    -------
    JitteryDelayLine
        The block added.
    """
    schedule = draw_delay_schedule(params, n_samples, seed)
    return builder.AddNamedSystem(
        name, JitteryDelayLine(params.time_step, size, schedule)
    )
