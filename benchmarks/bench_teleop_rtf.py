"""Real-time factor of the ch5 contact diagram (1 kHz, Td = 0.1 s, Hunt–Crossley wall).

What is measured
----------------
The teleoperation diagram of
:func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram` with the
non-ideal delay-robust TOC (eq. (5.23)), ``T = 1 ms``, ``Td = 0.1 s``, the
default grasping operator, intent ``±25 mm`` at 0.25 Hz and a Hunt–Crossley
wall (eq. (7.26), ``n = 1.5``) at ``x_wall = 18 mm``. Each run is one call of
:func:`~teleop_drake.diagrams.simulation.simulate` (Simulator construction,
divergence check and 1 kHz loggers included; diagram construction not), so
the real-time factor is

.. math::

    \\mathrm{RTF} = \\frac{\\text{simulated time (s)}}{\\text{CPU time (s)}},

(CPU time, ``time.process_time``: on a shared machine wall-clock counts
other processes), best of ``--repeats`` runs in this process (one core: Drake's Simulator is
single-threaded). Integration is fixed-step with ``h = T`` (``simulate``'s
default RK3, and RK5), one step per controller period.

Variants
--------
* ``C++``: the library diagram, every block a C++ primitive (``LinearSystem``
  plants and controllers, ``DiscreteTimeDelay``, ``TrajectorySource``, the
  contact law as a ``SymbolicVectorSystem``) inside the named-port
  subdiagrams of :mod:`teleop_drake.systems.ports`;
* ``C++, bare Simulator``: the same diagram advanced without ``simulate``'s
  set-up (initial state, divergence limit) and result extraction, to show
  their share (the in-diagram divergence check, a periodic publish event
  every 50 samples, runs in both);
* ``C++ flat (before)``: the pre-rework wiring (:func:`MakeFlatDiagram`),
  the same C++ blocks as leaves of one diagram with packed ``u0``/``y0``
  ports and no in-diagram monitor; the last lines print the named-port
  diagram's CPU cost per step against it (the "does not regress" check);
* ``C++ + Python env``: the library diagram with
  ``environment.implementation = "python"`` (:class:`HuntCrossleyEnvironment`);
* ``Python-only`` (the baseline): the same dynamics from Python LeafSystems
  written here — plants with ``DoCalcTimeDerivatives``, the controllers as
  discrete systems holding the same ``Ad, Bd, Cd, Dd`` (``controller_state_space``
  + ``scipy.signal.cont2discrete``, sampled-output augmentation), delay lines
  as ring buffers (``N`` slots, as ``DiscreteTimeDelay(T, N − 1)``), the hand
  force sensor, the slave force sensor, the intent source evaluating the same
  ``PiecewisePolynomial`` and the library's Python ``HuntCrossleyEnvironment``.
  Only the loggers (``VectorLogSink``) and the divergence check are shared
  instrumentation.

The ratio column is RTF / RTF of the Python-only diagram with the same
integrator. The trajectory column is
``max_i max_t |x_i − x_i^C++| / max_t |x_i^C++|`` over the master and slave
positions, against the C++ diagram with the same integrator; the run exits
non-zero if it exceeds 1e-9 (the variants integrate the same equations with the
same steps, so they differ only by round-off) or if any run is not
``"completed"``. The integration error of fixed-step RK3 and RK5 is reported
against an error-controlled RK5 run at accuracy 1e-10.

Contact parameters
------------------
At ``Td = 0.1 s`` this loop with the default operator is *not* stable in free
motion (a ≈ 0.2 Hz master–slave oscillation that roughly doubles every 2 s; the
slave passes 1 m at t ≈ 14 s), nor against a stiff wall: ``Kc = 1e5 N/m^1.5``
with ``Bc ≤ 1e4 N·s/m^2.5`` and ``Kc = 1e6`` with ``Bc ≤ 1e5`` diverge within
1.6–3.1 s, and ``Kc = 1e5`` with ``Bc = 1e6–3e6`` completes but fixed-step RK3
at ``h = T`` is then 1e-3–2e-2 off a converged run. This is consistent with
the environment stability region of (5.23) being smaller than the unit disk
(fig. 5.4 shows it at Td = 1 s): free motion and a rigid wall both sit on the
unit circle. A soft, heavily damped contact keeps the run bounded, and
fixed-step RK3 at ``h = T`` is then accurate to ~2e-7: the defaults
``Kc = 1e3 N/m^1.5``, ``Bc = 1e5 N·s/m^2.5`` (peak penetration ≈ 1.8 mm, in
contact ≈ 25 % of a 15 s run, |f_env| ≤ 0.26 N).

Run: ``python benchmarks/bench_teleop_rtf.py [--duration 15 --repeats 3]``;
``--ablation`` instead prints where the per-step cost goes: the named-port
diagram without its divergence monitor and with idle loggers, and the flat
wiring with idle loggers (its leaves and their discrete events alone: the
framework's floor for these blocks, since every element stays its own system)
and plus an empty Python ``LeafSystem``, a Python leaf with a periodic event,
or a one-leaf ``Diagram`` wrapper.
"""

import argparse
import functools
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import (
    ContinuousStateIndex,
    DiagramBuilder,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    TrajectorySource,
)
from scipy.signal import cont2discrete

from teleop_drake.diagrams.simulation import (
    DEFAULT_CHECK_EVERY,
    AddDivergenceMonitor,
    simulate,
)
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    IntentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
    TeleoperationHandles,
    four_channel_architecture,
    intent_trajectory,
)
from teleop_drake.systems.communication import AddDelayLine, delay_samples
from teleop_drake.systems.controllers import (
    MakeFourChannelController,
    controller_state_space,
)
from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    HuntCrossleyEnvironment,
    MakeSymbolicHuntCrossleyEnvironment,
    SetSymbolicEnvironmentParameters,
)
from teleop_drake.systems.manipulators import (
    MakeHandForceSensor,
    MakeMasterPlant,
    MakeSlavePlant,
)

AGREEMENT_TOLERANCE = 1e-9  # relative; same equations and steps, round-off only
TARGET_RTF = 50.0  # the issue's aim (× real time, one core)


# --------------------------------------------------------------------------
# Python LeafSystem counterparts of the C++ blocks (baseline only)
# --------------------------------------------------------------------------


class PyLinearPlant(LeafSystem):
    """Continuous ``ẋ = A x + B u``, ``u`` the input ports stacked in order.

    Output ``state`` is the continuous state ``[x (m), v (m/s)]``; a constant
    ``u_const`` (e.g. the master's ``F_ext``) may be appended to ``u``.
    """

    def __init__(self, A, B, inputs, u_const=()):
        super().__init__()
        self._A = np.array(A, float)
        self._B = np.array(B, float)
        self._const = np.array(u_const, float)
        self._ports = [self.DeclareVectorInputPort(n, s) for n, s in inputs]
        self.DeclareContinuousState(self._A.shape[0])
        self.DeclareStateOutputPort("state", ContinuousStateIndex(0))

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().get_value()
        u = np.concatenate([p.Eval(context) for p in self._ports] + [self._const])
        derivatives.get_mutable_vector().SetFromVector(self._A @ x + self._B @ u)


class PyIntentSource(LeafSystem):
    """Output ``intent`` = ``[x_ref (m), v_ref (m/s)]`` = ``trajectory.value(t)``."""

    def __init__(self, trajectory):
        super().__init__()
        self._trajectory = trajectory
        self.DeclareVectorOutputPort(
            "intent", 2, self.CalcIntent, prerequisites_of_calc={self.time_ticket()}
        )

    def CalcIntent(self, context, output):
        output.SetFromVector(self._trajectory.value(context.get_time())[:, 0])


class PyHandForceSensor(LeafSystem):
    """``Fh = row · [x, v, um, x_ref, v_ref, F_ext]`` (the library's sensor row).

    Outputs ``state_and_force`` ``[x, v, Fh]`` (logged) and
    ``local_measurement`` ``[xh, Fh]`` (master controller, delay line).
    """

    def __init__(self, row, f_ext):
        super().__init__()
        self._row = np.array(row, float).ravel()
        self._f_ext = float(f_ext)
        self._state = self.DeclareVectorInputPort("master_state", 2)
        self._force = self.DeclareVectorInputPort("control_force", 1)
        self._intent = self.DeclareVectorInputPort("intent", 2)
        tickets = {
            self.input_port_ticket(p.get_index())
            for p in (self._state, self._force, self._intent)
        }
        self.DeclareVectorOutputPort(
            "state_and_force", 3, self.CalcStateAndForce, prerequisites_of_calc=tickets
        )
        self.DeclareVectorOutputPort(
            "local_measurement", 2, self.CalcMeasurement, prerequisites_of_calc=tickets
        )

    def _hand_force(self, context):
        x = self._state.Eval(context)
        u = np.concatenate([x, self._force.Eval(context), self._intent.Eval(context)])
        return x, float(self._row[:5] @ u + self._row[5] * self._f_ext)

    def CalcStateAndForce(self, context, output):
        x, fh = self._hand_force(context)
        output.SetFromVector([x[0], x[1], fh])

    def CalcMeasurement(self, context, output):
        x, fh = self._hand_force(context)
        output.SetFromVector([x[0], fh])


class PySlaveForceSensor(LeafSystem):
    """Output ``local_measurement`` ``[xe, Fe = −f_env]`` from the slave state and ``f_env``."""

    def __init__(self):
        super().__init__()
        self._state = self.DeclareVectorInputPort("slave_state", 2)
        self._env = self.DeclareVectorInputPort("environment_force", 1)
        self.DeclareVectorOutputPort(
            "local_measurement",
            2,
            self.CalcMeasurement,
            prerequisites_of_calc={
                self.input_port_ticket(p.get_index()) for p in (self._state, self._env)
            },
        )

    def CalcMeasurement(self, context, output):
        output.SetFromVector(
            [self._state.Eval(context)[0], -self._env.Eval(context)[0]]
        )


class PyRingBufferDelay(LeafSystem):
    """``N``-sample delay for a synchronous consumer: ``DiscreteTimeDelay(T, N − 1)``.

    State ``[N slots × size, head]``; the update at ``t_k`` writes ``u_k`` into
    slot ``head`` and advances it, the output (state only) is slot ``head``, the
    oldest sample, so a consumer reads ``u_{k−N}`` at ``t_k`` (zero for ``k < N``).
    """

    def __init__(self, time_step, n, size):
        super().__init__()
        if n < 1:
            raise ValueError(f"n must be >= 1 sample; got {n}")
        self._n, self._size = int(n), int(size)
        self._input = self.DeclareVectorInputPort("u", size)
        self._index = self.DeclareDiscreteState(self._n * self._size + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self.Update
        )
        self.DeclareVectorOutputPort(
            "delayed_u",
            size,
            self.CalcOutput,
            prerequisites_of_calc={self.discrete_state_ticket(self._index)},
        )

    def CalcOutput(self, context, output):
        s = context.get_discrete_state(self._index).get_value()
        i = int(s[-1]) * self._size
        output.SetFromVector(s[i : i + self._size])

    def Update(self, context, discrete_state):
        # discrete_state arrives holding the current values: write what changes
        s = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        head = int(s[-1])
        s[head * self._size : (head + 1) * self._size] = self._input.Eval(context)
        s[-1] = (head + 1) % self._n


class PyDiscreteController(LeafSystem):
    """One controller side: ``x⁺ = Ad x + Bd u``, ``y⁺ = Cd x + Dd u``, output ``y``.

    ``u = [local (2), remote (2)]`` as in the library; the output is the
    sampled state ``y`` (no feedthrough), as ``MakeFourChannelController``.
    """

    def __init__(self, ad, bd, cd, dd, time_step):
        super().__init__()
        self._ad, self._bd = np.array(ad, float), np.array(bd, float)
        self._cd, self._dd = np.array(cd, float), np.array(dd, float)
        self._local = self.DeclareVectorInputPort("local", 2)
        self._remote = self.DeclareVectorInputPort("remote", 2)
        self._x = self.DeclareDiscreteState(self._ad.shape[0])
        self._y = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self.Update
        )
        self.DeclareStateOutputPort("force", self._y)

    def Update(self, context, discrete_state):
        x = context.get_discrete_state(self._x).get_value()
        u = np.concatenate([self._local.Eval(context), self._remote.Eval(context)])
        discrete_state.get_mutable_vector(self._x).SetFromVector(
            self._ad @ x + self._bd @ u
        )
        discrete_state.get_mutable_vector(self._y).SetFromVector(
            self._cd @ x + self._dd @ u
        )


class PyCommandMux(LeafSystem):
    """Output ``commands`` ``[um, us]`` (N) for the command log."""

    def __init__(self):
        super().__init__()
        self._um = self.DeclareVectorInputPort("um", 1)
        self._us = self.DeclareVectorInputPort("us", 1)
        self.DeclareVectorOutputPort(
            "commands",
            2,
            self.CalcCommands,
            prerequisites_of_calc={
                self.input_port_ticket(p.get_index()) for p in (self._um, self._us)
            },
        )

    def CalcCommands(self, context, output):
        output.SetFromVector([self._um.Eval(context)[0], self._us.Eval(context)[0]])


def discrete_controller_matrices(arch, side, time_step, method):
    """``(Ad, Bd, Cd, Dd)`` of one side, as ``MakeFourChannelController`` computes them."""
    A, B, C, D = controller_state_space(arch, side)
    if A.shape[0] == 0:
        return A, B, C, D
    ad, bd, cd, dd, _ = cont2discrete((A, B, C, D), time_step, method=method)
    return ad, bd, cd, dd


def MakePythonOnlyDiagram(cfg, duration):
    """The diagram of ``cfg`` from Python LeafSystems (Hunt–Crossley wall only).

    Returns ``(diagram, TeleoperationHandles)`` usable with :func:`simulate`.
    """
    env = cfg.environment
    if env.kind != "hunt_crossley" or cfg.intent is None:
        raise ValueError(
            "the Python-only counterpart covers a Hunt–Crossley wall with intent"
        )
    T = float(cfg.time_step)
    n = delay_samples(cfg.delay, T)
    arch = four_channel_architecture(cfg)
    mplant = MakeMasterPlant(cfg.master, cfg.operator)
    splant = MakeSlavePlant(cfg.slave)
    row = MakeHandForceSensor(cfg.master, cfg.operator).D()

    b = DiagramBuilder()
    intent = b.AddNamedSystem(
        "operator_intent", PyIntentSource(intent_trajectory(cfg.intent, duration, T))
    )
    master = b.AddNamedSystem(
        "master",
        PyLinearPlant(
            mplant.A(),
            mplant.B(),
            [("control_force", 1), ("intent", 2)],
            u_const=[cfg.external_force],
        ),
    )
    slave = b.AddNamedSystem(
        "slave",
        PyLinearPlant(
            splant.A(), splant.B(), [("control_force", 1), ("environment_force", 1)]
        ),
    )
    hc = HuntCrossleyConfig(env.stiffness, env.damping, env.exponent, env.wall_position)
    environment = b.AddNamedSystem(
        "environment", HuntCrossleyEnvironment(hc, no_pulling=env.no_pulling)
    )
    hand = b.AddNamedSystem(
        "hand_force_sensor", PyHandForceSensor(row, cfg.external_force)
    )
    s_sensor = b.AddNamedSystem("slave_sensors", PySlaveForceSensor())
    ctl = {}
    for side in ("master", "slave"):
        mats = discrete_controller_matrices(arch, side, T, cfg.discretisation)
        ctl[side] = b.AddNamedSystem(
            f"{side}_controller", PyDiscreteController(*mats, T)
        )
    to_slave = b.AddNamedSystem("delay_master_to_slave", PyRingBufferDelay(T, n, 2))
    to_master = b.AddNamedSystem("delay_slave_to_master", PyRingBufferDelay(T, n, 2))
    cmd = b.AddNamedSystem("commands", PyCommandMux())

    um, us = ctl["master"].GetOutputPort("force"), ctl["slave"].GetOutputPort("force")
    b.Connect(um, master.GetInputPort("control_force"))
    b.Connect(intent.GetOutputPort("intent"), master.GetInputPort("intent"))
    b.Connect(master.GetOutputPort("state"), hand.GetInputPort("master_state"))
    b.Connect(um, hand.GetInputPort("control_force"))
    b.Connect(intent.GetOutputPort("intent"), hand.GetInputPort("intent"))
    b.Connect(us, slave.GetInputPort("control_force"))
    b.Connect(slave.GetOutputPort("state"), environment.get_state_input_port())
    b.Connect(
        environment.get_force_output_port(), slave.GetInputPort("environment_force")
    )
    b.Connect(slave.GetOutputPort("state"), s_sensor.GetInputPort("slave_state"))
    b.Connect(
        environment.get_force_output_port(), s_sensor.GetInputPort("environment_force")
    )
    m_local = hand.GetOutputPort("local_measurement")
    s_local = s_sensor.GetOutputPort("local_measurement")
    b.Connect(m_local, to_slave.GetInputPort("u"))
    b.Connect(s_local, to_master.GetInputPort("u"))
    b.Connect(m_local, ctl["master"].GetInputPort("local"))
    b.Connect(
        to_master.GetOutputPort("delayed_u"), ctl["master"].GetInputPort("remote")
    )
    b.Connect(s_local, ctl["slave"].GetInputPort("local"))
    b.Connect(to_slave.GetOutputPort("delayed_u"), ctl["slave"].GetInputPort("remote"))
    b.Connect(um, cmd.GetInputPort("um"))
    b.Connect(us, cmd.GetInputPort("us"))

    logs = [
        LogVectorOutput(p, b, publish_period=T)
        for p in (
            hand.GetOutputPort("state_and_force"),
            slave.GetOutputPort("state"),
            environment.get_force_output_port(),
            cmd.GetOutputPort("commands"),
        )
    ]
    for lg, name in zip(
        logs, ("master_log", "slave_log", "environment_log", "command_log"), strict=True
    ):
        lg.set_name(name)
    # the same divergence check as the library diagram (shared instrumentation)
    monitor = AddDivergenceMonitor(
        b,
        [(master.GetOutputPort("state"), 0), (slave.GetOutputPort("state"), 0)],
        DEFAULT_CHECK_EVERY * T,
    )
    diagram = b.Build()
    diagram.set_name("teleoperation, Python LeafSystems only")
    handles = TeleoperationHandles(
        master,
        slave,
        ctl["master"],
        ctl["slave"],
        environment,
        *logs,
        arch,
        n,
        T,
        None,
        monitor,
    )
    return diagram, handles


def check_controller_matrices(cfg, cpp_handles):
    """The baseline's augmented controller matrices equal the library's, exactly."""
    arch = four_channel_architecture(cfg)
    for side, block in (
        ("master", cpp_handles.master_controller),
        ("slave", cpp_handles.slave_controller),
    ):
        sys = block.GetSubsystemByName("law")
        ad, bd, cd, dd = discrete_controller_matrices(
            arch, side, cfg.time_step, cfg.discretisation
        )
        k = ad.shape[0]
        a_aug = np.block([[ad, np.zeros((k, 1))], [cd, np.zeros((1, 1))]])
        if not (
            np.array_equal(sys.A(), a_aug)
            and np.array_equal(sys.B(), np.vstack([bd, dd]))
        ):
            raise SystemExit(f"{side} controller matrices differ from the library's")


# --------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------


def run_bare(diagram, handles, duration, integration_scheme):
    """``simulate``'s fixed-step set-up, one bare ``AdvanceTo``; returns the logs."""
    sim = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme=integration_scheme,
            max_step_size=handles.time_step,
            use_error_control=False,
        ),
        sim,
    )
    if handles.initialize_context is not None:
        handles.initialize_context(sim.get_mutable_context())
    sim.Initialize()
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return (
        handles.master_log.FindLog(ctx).data()[0].copy(),
        handles.slave_log.FindLog(ctx).data()[0].copy(),
    )


def best_of(fn, repeats):
    """Smallest CPU time (s, ``time.process_time``) over ``repeats`` calls, and the last result.

    CPU time, not wall-clock: on a shared machine the wall clock counts
    other processes' time slices.
    """
    best, result = np.inf, None
    for _ in range(repeats):
        t0 = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t0)
    return best, result


def positions(result):
    """``(x_master, x_slave)`` (m) of a SimulationResult."""
    return result.master[0], result.slave[0]


# --------------------------------------------------------------------------
# The pre-named-port wiring (baseline only): packed plants, Mux/MatrixGain
# sensors, as MakeTeleoperationDiagram wired them before the rework
# --------------------------------------------------------------------------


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


def MakeFlatDiagram(cfg, duration, extra=None, log_period=None):
    """The pre-named-port wiring of ``cfg`` (C++ blocks, flat, packed ports; baseline).

    The ``MakeTeleoperationDiagram`` of before the named-port rework, rebuilt
    from the packed wiring helpers it used (``AddLocalMeasurements``, kept above
    as the baseline, ``ConnectTeleoperatorCommands``, ``AddTeleoperatorLoggers``): the same
    C++ blocks as leaves of one diagram, no subdiagrams, one delay line of
    size 2 per direction, no in-diagram divergence monitor (``simulate``
    then checks with its Simulator monitor). Hunt–Crossley wall (C++) with
    intent only. ``extra(builder)``, if given, adds a part before ``Build``
    (:func:`ablation`); ``log_period`` (s; default the time step) is the
    loggers' publish period. Returns ``(diagram, TeleoperationHandles)``.
    """
    env = cfg.environment
    if env.kind != "hunt_crossley" or env.implementation != "cpp" or cfg.intent is None:
        raise ValueError(
            "the flat baseline covers a C++ Hunt–Crossley wall with intent"
        )
    T = float(cfg.time_step)
    n = delay_samples(cfg.delay, T)
    arch = four_channel_architecture(cfg)
    b = DiagramBuilder()
    master = b.AddNamedSystem("master", MakeMasterPlant(cfg.master, cfg.operator))
    slave = b.AddNamedSystem("slave", MakeSlavePlant(cfg.slave))
    law = b.AddNamedSystem(
        "environment", MakeSymbolicHuntCrossleyEnvironment(no_pulling=env.no_pulling)
    )
    params = HuntCrossleyConfig(
        env.stiffness, env.damping, env.exponent, env.wall_position
    )
    b.Connect(slave.get_output_port(), law.get_input_port())
    env_out = law.get_output_port()
    meas = AddLocalMeasurements(b, master, slave, env_out, cfg.master, cfg.operator)
    ctl, local, lines = (
        {},
        {"master": meas.master_sensors, "slave": meas.slave_sensors},
        {},
    )
    for side, other in (("master", "slave"), ("slave", "master")):
        ctl[side] = b.AddNamedSystem(
            f"{side}_controller",
            MakeFourChannelController(arch, side, T, cfg.discretisation),
        )
        lines[side] = AddDelayLine(b, cfg.delay, T, 2, f"delay_{side}_to_{other}")
        b.Connect(local[side].get_output_port(), lines[side].get_input_port(0))
    for side, other in (("master", "slave"), ("slave", "master")):
        mux = b.AddNamedSystem(f"{side}_controller_inputs", Multiplexer([2, 2]))
        b.Connect(local[side].get_output_port(), mux.get_input_port(0))
        b.Connect(lines[other].get_output_port(0), mux.get_input_port(1))
        b.Connect(mux.get_output_port(), ctl[side].get_input_port())
    cmd = ConnectTeleoperatorCommands(
        b,
        meas,
        ctl["master"].get_output_port(),
        ctl["slave"].get_output_port(),
        env_out,
        intent_trajectory(cfg.intent, duration, T),
        cfg.external_force,
    )
    logs = AddTeleoperatorLoggers(
        b, meas, env_out, cmd.get_output_port(), T if log_period is None else log_period
    )
    if extra is not None:  # the ablation's added part
        extra(b)
    diagram = b.Build()
    diagram.set_name("teleoperation, flat pre-rework wiring")

    def initialize(root):
        SetSymbolicEnvironmentParameters(
            law, law.GetMyMutableContextFromRoot(root), params
        )

    handles = TeleoperationHandles(
        master, slave, ctl["master"], ctl["slave"], law, *logs, arch, n, T, initialize
    )
    return diagram, handles


def relative_difference(a, b):
    """``max_i max_t |a_i − b_i| / max_t |b_i|`` over paired signals (inf if lengths differ)."""
    if any(x.shape != y.shape for x, y in zip(a, b, strict=True)):
        return np.inf
    return max(
        float(np.max(np.abs(x - y)) / np.max(np.abs(y)))
        for x, y in zip(a, b, strict=True)
    )


def make_config(stiffness, damping, implementation):
    """The ch5 contact configuration of the issue, with Hunt–Crossley ``Kc``, ``Bc``."""
    return TeleoperationConfig(
        architecture="delay_robust_toc_nonideal",
        delay=0.1,
        environment=EnvironmentConfig(
            kind="hunt_crossley",
            stiffness=stiffness,
            damping=damping,
            exponent=1.5,
            wall_position=0.018,
            implementation=implementation,
        ),
        intent=IntentConfig(0.025, 0.25),
    )


SCHEMES = {"RK3": "runge_kutta3", "RK5": "runge_kutta5"}


# --------------------------------------------------------------------------
# Where the per-step cost goes (--ablation)
# --------------------------------------------------------------------------


class _EmptyLeaf(LeafSystem):
    """A Python LeafSystem with no ports, state or events (its bare per-step cost)."""


class _PeriodicLeaf(LeafSystem):
    """A Python LeafSystem with only a periodic publish event every 50 samples."""

    def __init__(self, period):
        super().__init__()
        self.DeclarePeriodicPublishEvent(period, period, lambda context: None)


def _named_port_variant(cfg, duration, monitor=True, logging=True):
    """The library diagram without its divergence monitor and/or with idle loggers.

    The library's builder is called with ``AddDivergenceMonitor`` and
    ``LogVectorOutput`` (as its modules see them) replaced for the call:
    without the monitor, and with loggers whose publish period is the run's
    length (they stay in the diagram but record nothing per step).
    """
    from teleop_drake.diagrams import teleoperation, teleoperator_wiring

    saved = teleoperation.AddDivergenceMonitor, teleoperator_wiring.LogVectorOutput
    try:
        if not monitor:
            teleoperation.AddDivergenceMonitor = lambda *args, **kwargs: None
        if not logging:
            teleoperator_wiring.LogVectorOutput = lambda port, builder, publish_period: (
                saved[1](port, builder, publish_period=duration)
            )
        return MakeTeleoperationDiagram(cfg, duration=duration)
    finally:
        teleoperation.AddDivergenceMonitor, teleoperator_wiring.LogVectorOutput = saved


def _wrapped_master(builder):
    """Add a one-leaf ``Diagram`` (a pass-through ``Multiplexer``) fed by a constant."""
    inner = DiagramBuilder()
    core = inner.AddSystem(Multiplexer([1]))
    inner.ExportInput(core.get_input_port(0), "u")
    inner.ExportOutput(core.get_output_port(), "y")
    wrapper = builder.AddNamedSystem("wrapper", inner.Build())
    source = builder.AddNamedSystem("wrapper_source", ConstantVectorSource([0.0]))
    builder.Connect(source.get_output_port(), wrapper.get_input_port(0))


def ablation(cfg, duration, repeats):
    """Print the CPU per step (µs) of the named-port diagram with parts removed.

    And of the flat wiring with parts added, all in one interleaved loop.
    """
    variants = {
        "named-port (library)": MakeTeleoperationDiagram(cfg, duration=duration),
        "  without the divergence monitor": _named_port_variant(
            cfg, duration, monitor=False
        ),
        "  without monitor, loggers idle": _named_port_variant(
            cfg, duration, monitor=False, logging=False
        ),
        "flat (before)": MakeFlatDiagram(cfg, duration),
        "  loggers idle (its leaves and events alone)": MakeFlatDiagram(
            cfg, duration, log_period=duration
        ),
        "  + an empty Python LeafSystem": MakeFlatDiagram(
            cfg, duration, lambda b: b.AddSystem(_EmptyLeaf())
        ),
        "  + a Python leaf with a periodic event": MakeFlatDiagram(
            cfg, duration, lambda b: b.AddSystem(_PeriodicLeaf(50 * cfg.time_step))
        ),
        "  + a one-leaf Diagram wrapper (and its source)": MakeFlatDiagram(
            cfg, duration, _wrapped_master
        ),
    }
    best = dict.fromkeys(variants, np.inf)
    for _ in range(repeats):  # interleaved: drift of a shared machine hits all alike
        for name, (diagram, handles) in variants.items():
            t0 = time.process_time()
            run_bare(diagram, handles, duration, "runge_kutta3")
            best[name] = min(best[name], time.process_time() - t0)
    steps = round(duration / cfg.time_step)
    print(f"where the cost goes (RK3, bare Simulator, best of {repeats}, interleaved):")
    for name, cpu in best.items():
        print(f"  {name:48s} {cpu / steps * 1e6:6.1f} µs CPU per step")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=15.0, help="simulated s")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs")
    parser.add_argument(
        "--stiffness", type=float, default=1e3, help="Hunt–Crossley Kc (N/m^1.5)"
    )
    parser.add_argument(
        "--damping", type=float, default=1e5, help="Hunt–Crossley Bc (N·s/m^2.5)"
    )
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="only print where the per-step cost goes (parts removed/added)",
    )
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.repeats < 1:
        parser.error("--duration must be > 0 s and --repeats >= 1")
    D, R = args.duration, args.repeats
    if args.ablation:
        ablation(make_config(args.stiffness, args.damping, "cpp"), D, R)
        return

    cfg = make_config(args.stiffness, args.damping, "cpp")
    diagrams = {
        "C++": MakeTeleoperationDiagram(cfg, duration=D),
        "C++ + Python env": MakeTeleoperationDiagram(
            make_config(args.stiffness, args.damping, "python"), duration=D
        ),
        "Python-only": MakePythonOnlyDiagram(cfg, D),
        "C++ flat (before)": MakeFlatDiagram(cfg, D),
    }
    check_controller_matrices(cfg, diagrams["C++"][1])

    # (diagram, integrator, through simulate()?) in the order printed
    plan = [
        ("C++", "RK3", True),
        ("C++", "RK3", False),
        ("C++ flat (before)", "RK3", True),
        ("C++ flat (before)", "RK3", False),
        ("C++", "RK5", True),
        ("C++ + Python env", "RK3", True),
        ("C++ + Python env", "RK5", True),
        ("Python-only", "RK3", True),
        ("Python-only", "RK3", False),
        ("Python-only", "RK5", True),
    ]
    walls, trajectories, failures = {}, {}, []
    for key in plan:
        name, label, monitored = key
        dh, scheme = diagrams[name], SCHEMES[label]
        if monitored:
            run = functools.partial(simulate, *dh, D, integration_scheme=scheme)
            wall, res = best_of(run, R)
            if res.status != "completed":
                failures.append(f"{name} {label}: {res.status} ({res.message})")
            trajectories[key] = positions(res)
        else:
            wall, trajectories[key] = best_of(
                functools.partial(run_bare, *dh, D, scheme), R
            )
        walls[key] = wall
    reference = simulate(
        *diagrams["C++"], D, integration_scheme=SCHEMES["RK5"], accuracy=1e-10
    )

    print(
        f"ch5 contact diagram: delay-robust TOC (5.23), T = {cfg.time_step * 1e3:g} ms, "
        f"Td = {cfg.delay:g} s, Hunt–Crossley Kc = {args.stiffness:g} N/m^1.5, "
        f"Bc = {args.damping:g} N·s/m^2.5, n = 1.5, x_wall = 18 mm"
    )
    print(
        f"{D:g} s simulated, fixed step h = T, best of {R}; ratio = RTF / RTF of the "
        "Python-only diagram run the same way; Δx against the C++ diagram"
    )
    print(
        f"  {'variant':44s} {'CPU (s)':>8s} {'RTF':>7s} {'ratio':>7s} "
        f"{'max rel. Δx':>12s}"
    )
    worst = 0.0
    for key in plan:
        name, label, monitored = key
        rtf = D / walls[key]
        ratio = rtf * walls[("Python-only", label, monitored)] / D
        if key == ("C++", label, True):
            diff = "reference"
        else:
            d = relative_difference(
                trajectories[key], trajectories[("C++", label, True)]
            )
            worst = max(worst, d)
            diff = f"{d:.2e}"
        how = "simulate()" if monitored else "bare Simulator"
        variant = f"{name}, {label}, {how}"
        print(f"  {variant:44s} {walls[key]:8.3f} {rtf:7.1f} {ratio:6.2f}x {diff:>12s}")
    ref_pos = positions(reference)
    print(
        "  integration error of the C++ diagram vs RK5 at accuracy 1e-10 (error control):"
    )
    for label in SCHEMES:
        err = relative_difference(trajectories[("C++", label, True)], ref_pos)
        print(f"    {label}, h = T: {err:.2e}")
    contact = reference.slave[0] - cfg.environment.wall_position
    print(
        f"  contact: peak penetration {contact.max() * 1e3:.2f} mm, in contact "
        f"{np.mean(contact > 0) * 100:.0f} % of samples, "
        f"max |f_env| {np.abs(reference.environment_force).max():.3g} N"
    )
    steps = round(D / cfg.time_step)
    for how, monitored in (("simulate()", True), ("bare Simulator", False)):
        new, old = (
            walls[("C++", "RK3", monitored)],
            walls[("C++ flat (before)", "RK3", monitored)],
        )
        print(
            f"  named-port vs flat pre-rework wiring, RK3, {how}: {new / steps * 1e6:.1f} vs "
            f"{old / steps * 1e6:.1f} µs CPU per step (cost ratio {new / old:.2f})"
        )
    cpp_rtf = D / walls[("C++", "RK3", True)]
    verdict = "met" if cpp_rtf >= TARGET_RTF else "NOT met"
    print(f"  target ≥ {TARGET_RTF:g}x real time (C++, RK3, simulate()): {verdict}")
    if failures or reference.status != "completed":
        raise SystemExit(
            "runs did not complete: " + "; ".join(failures or ["reference"])
        )
    if worst > AGREEMENT_TOLERANCE:
        raise SystemExit(
            f"trajectories disagree: max relative difference {worst:.3g} > "
            f"{AGREEMENT_TOLERANCE:g}"
        )


if __name__ == "__main__":
    main()
