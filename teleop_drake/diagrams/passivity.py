r"""The time-domain passivity benchmark: haptic wall and delayed teleoperator with PO/PC.

Two factories in the Drake tutorial style, built from the same blocks as
:func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
and :func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
(which have no hook for a block between the controller and the device),
with the passivity blocks of :mod:`teleop_drake.systems.passivity`:

* :func:`MakeHapticPassivityDiagram` — Hannaford & Ryu's one-port setting::

      device [x, v] ──► virtual wall (feedthrough) ──F1(n)──► PC ──F2(n), held──► device
            └──────────────── v(n), x(n) ────────────────────┘

  The wall is the *feedthrough* realisation of
  :func:`~teleop_drake.systems.sampling.MakeVirtualWall`, so the PC samples
  ``F1(n)`` — computed from the same ``x(n)`` the wall sampled — together
  with ``v(n)`` and ``x(n)`` at ``t_n``, and its held output is the ZOH (no
  extra delay). Without the PC (``controller=False``) a
  :class:`~teleop_drake.systems.passivity.PassivityObserver` samples the
  same signals and Drake's ``ZeroOrderHold`` holds the wall force: the loop
  is then exactly the haptic factory's. A ``"discrete"`` device
  (``DiscreteTimeApproximation``) samples the force itself, so it gets the
  PC's feedthrough output (or the wall's) with no hold.

* :func:`MakeTeleoperationPassivityDiagram` — the four-channel teleoperator
  with delay ``Td = N T`` and the time-delay power network (TDPN) PO/PC of
  Ryu, Artigas & Preusche (2010) at the two manipulator ports. The observed
  network is everything computed: both controllers and the channel; its
  ports are the master actuator ``(um, vm)`` and the slave actuator
  ``(us, vs)``. Each controller is the *feedthrough* realisation of
  :func:`~teleop_drake.systems.controllers.MakeFourChannelController`'s
  discretisation (the same matrices), its port's PC samples its output with
  the manipulator's ``[x, v]`` and holds the modified force, and each port's
  input energy ``E_in(n)`` travels to the other port through an
  :func:`~teleop_drake.systems.communication.AddDelayLine` of the data's
  delay. With the PC disabled (``controller=False``) the held forces equal
  the controllers', so the trajectories are the teleoperation factory's.

Why the haptic benchmark uses ZOH-exact accounting and a damping credit
-----------------------------------------------------------------------
A stiff wall ``K = 3·10⁴ N/m`` at ``T = 1 ms`` on the 0.28 kg device with
``b = 0.27 N·s/m`` violates Colgate's bound ``b > KT/2 + B`` (15 N·s/m for
``B = 0``) and diverges. The energy source is the ZOH (thesis §6.3), which
Hannaford & Ryu's same-tick PO ``−T Σ F(n) v(n)`` does not see: on that run
it stays near zero while the device diverges, and its PC barely acts
and does not prevent the divergence. The ZOH-exact accounting charges
each hold interval its exact energy ``−F2(n)(x(n+1) − x(n))`` and stabilises
the run. The device's own damper is part of the port (Colgate & Schenkel's
passivity is that of the damper plus the sampled wall), so by default the
PO credits it with ``b Δx²/T`` per interval, a lower bound of what it
dissipates. Then the PC provably never acts inside Colgate's bound: for the
backward-difference position wall with ``B = 0``, ``x(0) = 0`` and
``b ≥ K T/2``, the identity ``x_k Δx_k = ½Δ(x²)_k − ½Δx_k²`` gives, for any
motion,

.. math::

    W(n) = \tfrac12 K\,(x_n + T v_n)^2 + T v_n^2\,(b - \tfrac{KT}{2})
           + (b/T - \tfrac{K}{2}) \textstyle\sum_{k<n} \Delta x_k^2 \ \ge 0 .

With ``B > 0`` the same argument (``|a b| ≤ (a² + b²)/2``) leaves
``W(n) ≥ −(B T/2) v(0)²`` from the wall's backward-difference memory at
``t = 0``; with ``x(0) ≠ 0`` the unobserved initial spring energy
``½ K x(0)²`` enters as well. (The identity holds while the PC has not
acted, ``F2 = F1``; by induction it never does.)
``credit_device_damping=False`` and ``accounting="sampled"`` give the
paper's PO on the wall alone.

Why the teleoperator uses sampled accounting
--------------------------------------------
There the energy source is the delay, which the same-tick PO sees, and
sampled accounting is Ryu, Artigas & Preusche's TDPN verbatim, whose PC
keeps ``W ≥ 0`` at both ports by construction. ZOH-exact accounting is
available (the exact network energy then stays closer to zero) but its
one-interval corrections make ``W`` dip slightly below zero.

Outcomes
--------
``tests/diagrams/test_passivity.py`` asserts them (wall
``K = 3·10⁴ N/m``, ``B = 0``, ``T = 1 ms`` on the released or held device;
position–position teleoperator, ``Cm = Cs = 10 + 1000/s``,
``Td = 0.1 s``, Kelvin–Voigt wall): both diverge without the PC; the
same-tick haptic PO/PC does not prevent the divergence; the ZOH-exact haptic
PO/PC and the sampled TDPN PO/PC keep ``W ≥ 0`` and the motion bounded.

References
----------
Hannaford & Ryu (2002); Ryu, Artigas & Preusche (2010); Artigas, Ryu &
Preusche (2010); Colgate & Schenkel (1997) — see
:mod:`teleop_drake.systems.passivity_energy`. Thesis §2.6.1 (ref. [140]) and §6.3.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    LinearSystem,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from teleop_drake.diagrams.haptic_rendering import (
    DEVICE_MODELS,
    HapticRenderingConfig,
    haptic_energy,
)
from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    TeleoperatorRecord,
    simulate,
)
from teleop_drake.diagrams.teleoperation import (
    WAVE_VARIABLE,
    AddEnvironment,
    AddLocalMeasurements,
    AddTeleoperatorLoggers,
    ConnectTeleoperatorCommands,
    TeleoperationConfig,
    four_channel_architecture,
    intent_trajectory,
)
from teleop_drake.haptics.wall import check_virtual_wall
from teleop_drake.systems.communication import AddDelayLine, delay_samples
from teleop_drake.systems.controllers import MakeFourChannelController
from teleop_drake.systems.manipulators import (
    MakeHandForceSensor,
    MakeMasterPlant,
    MakeSlavePlant,
    ManipulatorConfig,
    OperatorConfig,
)
from teleop_drake.systems.passivity import (
    AddPassivityController,
    AddPassivityObserver,
)
from teleop_drake.systems.passivity_energy import (
    ACCOUNTINGS,
    PassivityControllerConfig,
    PassivityObserverConfig,
    TwoPortPassivityControllerConfig,
)
from teleop_drake.systems.ports import ConnectState
from teleop_drake.systems.sampling import MakeVirtualWall
from teleop_drake.systems.two_port_passivity import AddTwoPortPassivityControl
from teleop_drake.validation import check_real

__all__ = [
    "HapticPassivityConfig",
    "HapticPassivityHandles",
    "MakeHapticPassivityDiagram",
    "MakeTeleoperationPassivityDiagram",
    "TeleoperationPassivityConfig",
    "TeleoperationPassivityHandles",
    "feedthrough_controller",
    "simulate_haptic_passivity",
    "simulate_teleoperation_passivity",
]


def _check_flag(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool; got {value!r}")
    return bool(value)


def _check_accounting(value):
    if value not in ACCOUNTINGS:
        raise ValueError(f"accounting must be one of {ACCOUNTINGS}; got {value!r}")
    return value


# --------------------------------------------------------------------- haptic
@dataclass
class HapticPassivityConfig:
    """Everything :func:`MakeHapticPassivityDiagram` needs (SI units).

    Attributes
    ----------
    haptic : HapticRenderingConfig
        Device, hand, wall, period, initial state and device model, as for
        :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
        (the hand must be ``OperatorConfig`` or ``None``).
    controller : bool
        ``True``: the PC acts (:class:`~teleop_drake.systems.passivity.PassivityController`,
        impedance causality). ``False``: a passivity observer only.
    accounting : str
        ``"zoh_exact"`` (default; module docstring) or ``"sampled"``
        (Hannaford & Ryu's same-tick PO).
    credit_device_damping : bool
        Count the device's damping ``haptic.device_damping`` as part of the
        observed port (default ``True``; module docstring).
    max_dissipation_coefficient : float
        The PC's cap ``α_max`` (N·s/m), ≥ 0; ``inf`` (default) is no limit.
    """

    haptic: HapticRenderingConfig = field(default_factory=HapticRenderingConfig)
    controller: bool = True
    accounting: str = "zoh_exact"
    credit_device_damping: bool = True
    max_dissipation_coefficient: float = math.inf  # N·s/m


@dataclass
class HapticPassivityHandles:
    """Named parts of a haptic passivity diagram.

    Attributes
    ----------
    device : LinearSystem
        The device (+ hand), state and output ``[x, v]``.
    wall : LinearSystem
        The virtual wall, feedthrough form (output ``F1(n)`` at ``t_n``).
    passivity : PassivityController or PassivityObserver
        The PO/PC block.
    hold : ZeroOrderHold or None
        The hold of the wall force without PC and with a continuous device.
    hand_force_sensor : MatrixGain
        Output ``Fh`` (N).
    device_log, wall_force_log, force_log, energy_log : VectorLogSink
        ``[x, v]``, the wall's ``F1``, the force applied to the device and
        the observed energy ``E``, logged every ``T`` (at ``t_k``, before
        the updates at ``t_k``).
    coefficient_log : VectorLogSink or None
        ``α`` (N·s/m); ``None`` without PC.
    time_step : float
        ``T`` (s).
    force_lag : int
        Samples by which ``force_log`` lags ``F2(k)``: 1 for a held force
        (continuous device), 0 for a discrete device. ``energy_log`` and
        ``coefficient_log`` lag by 1, ``wall_force_log`` by 0.
    device_damping_credit : float
        The damping ``b`` (N·s/m) the PO counts (0 if not credited).
    config : HapticPassivityConfig

    Notes
    -----
    Follows the :mod:`~teleop_drake.diagrams.simulation` handles protocol;
    :meth:`record` realigns the logs to the ticks.
    """

    device: object
    wall: object
    passivity: object
    hold: object
    hand_force_sensor: object
    device_log: object
    wall_force_log: object
    force_log: object
    energy_log: object
    coefficient_log: object
    time_step: float
    force_lag: int
    device_damping_credit: float
    config: HapticPassivityConfig

    initialize_context = None
    monitored_signals = (("position", 0),)

    def _state(self, root_context):
        ctx = self.device.GetMyContextFromRoot(root_context)
        discrete = self.config.haptic.device_model == "discrete"
        return (
            ctx.get_discrete_state_vector()
            if discrete
            else ctx.get_continuous_state_vector()
        ).CopyToVector()

    def monitored_positions(self, root_context):
        """The device position ``x`` (m) in the run's ``root_context``.

        ``nan`` if any state is not finite.
        """
        state = self._state(root_context)
        return np.array([state[0] if np.all(np.isfinite(state)) else math.nan])

    def record(self, root_context, end_time):
        """Ticks ``k = 0 … n−1`` realigned from the logs in ``root_context``.

        Here ``n = ⌊end_time / T⌋``.

        Signals (at ``t_k = k T``): ``position`` ``x_k`` (m), ``velocity``
        ``v_k`` (m/s), ``wall_force`` ``F1(k)`` (N, computed from the samples of
        tick ``k``), ``force`` ``F2(k)`` (N, applied over ``[t_k, t_{k+1})``),
        ``observed_energy`` the block's ``E(k)`` (J),
        ``dissipation_coefficient`` ``α(k)`` (N·s/m; zeros without PC),
        ``exchanged_energy`` ``−Σ_{j<k} F2(j)(x_{j+1} − x_j)`` (J: the exact
        energy the device has delivered to the wall + hold (+ PC) by
        ``t_k``), ``settled_energy`` ``exchanged_energy + b Σ_{j<k}
        (x_{j+1} − x_j)²/T`` (J, with the credited damping ``b``: the ZOH-exact
        PO's ``S(k)``) and ``energy``, the loop's mechanical energy
        (:func:`~teleop_drake.diagrams.haptic_rendering.haptic_energy`, J).
        """
        T = self.time_step
        n_samples = math.floor(end_time / T + 1e-9)
        ctx = root_context
        device = self.device_log.FindLog(ctx)
        states, times = device.data(), device.sample_times()
        wall = self.wall_force_log.FindLog(ctx).data()[0]
        applied = self.force_log.FindLog(ctx).data()[0]
        energy = self.energy_log.FindLog(ctx).data()[0]
        lag = self.force_lag
        n = min(states.shape[1] - 1, applied.size - lag, energy.size - 1, n_samples)
        x, v = states[0, : n + 1], states[1, :n]
        force = applied[lag : lag + n]
        if self.coefficient_log is None:
            coefficient = np.zeros(n)
        else:
            coefficient = self.coefficient_log.FindLog(ctx).data()[0, 1 : n + 1]
        step = np.diff(x)
        exchanged = np.concatenate([[0.0], -np.cumsum(force * step)])[:n]
        credit = np.concatenate([[0.0], np.cumsum(step * step)])[:n]
        return Record(
            times[:n].copy(),
            {
                "position": Signal.of(x[:n].copy(), "m"),
                "velocity": Signal.of(v.copy(), "m/s"),
                "wall_force": Signal.of(wall[:n].copy(), "N"),
                "force": Signal.of(force.copy(), "N"),
                "observed_energy": Signal.of(energy[1 : n + 1].copy(), "J"),
                "dissipation_coefficient": Signal.of(coefficient.copy(), "N·s/m"),
                "exchanged_energy": Signal.of(exchanged, "J"),
                "settled_energy": Signal.of(
                    exchanged + self.device_damping_credit * credit / T, "J"
                ),
                "energy": Signal.of(
                    haptic_energy(self.config.haptic, x[:n], v, wall[:n]), "J"
                ),
            },
        )


def _check_haptic_config(config):
    haptic = config.haptic
    check_virtual_wall(haptic.wall())
    if haptic.device_model not in DEVICE_MODELS:
        raise ValueError(
            f"haptic.device_model must be one of {DEVICE_MODELS}; "
            f"got {haptic.device_model!r}"
        )
    if haptic.operator is not None and not isinstance(haptic.operator, OperatorConfig):
        raise TypeError(
            "haptic.operator must be OperatorConfig or None; got "
            f"{type(haptic.operator).__name__}"
        )
    state = np.asarray(haptic.initial_state, dtype=float)
    if state.shape != (2,) or not np.all(np.isfinite(state)):
        raise ValueError(
            "haptic.initial_state must be two finite numbers "
            f"[x0 (m), v0 (m/s)]; got {haptic.initial_state!r}"
        )
    _check_flag("controller", config.controller)
    _check_flag("credit_device_damping", config.credit_device_damping)
    _check_accounting(config.accounting)
    return state


def MakeHapticPassivityDiagram(config):
    """Build the haptic rendering loop with a PO or PO/PC (module docstring).

    Parameters
    ----------
    config : HapticPassivityConfig

    Returns
    -------
    (Diagram, HapticPassivityHandles)
        Exported outputs: ``device_state`` ``[x, v]``, ``wall_force`` ``F1``,
        ``applied_force`` ``F2``, ``observed_energy`` ``E``, ``hand_force``
        ``Fh`` and, with the PC, ``dissipation_coefficient`` ``α``.

    Raises
    ------
    ValueError
        Invalid parameters (naming the field).
    TypeError
        A transfer-function hand, or a non-bool flag.
    """
    x0 = _check_haptic_config(config)
    haptic = config.haptic
    T = float(haptic.time_step)
    discrete = haptic.device_model == "discrete"
    master = ManipulatorConfig(float(haptic.device_mass), float(haptic.device_damping))
    credit = float(haptic.device_damping) if config.credit_device_damping else 0.0
    b = DiagramBuilder()
    continuous = MakeMasterPlant(master, haptic.operator)
    plant = DiscreteTimeApproximation(continuous, T) if discrete else continuous
    plant.configure_default_state(x0)
    device = b.AddNamedSystem("device", plant)
    wall = b.AddNamedSystem(
        "virtual_wall",
        MakeVirtualWall(
            haptic.wall(),
            held_output=False,
            initial_state=x0,
            initial_offset=haptic.wall_state_offset,
        ),
    )
    split = b.AddNamedSystem("device_state_split", Demultiplexer(2))
    b.Connect(device.get_output_port(), wall.get_input_port())
    b.Connect(device.get_output_port(), split.get_input_port())
    hold = None
    if config.controller:
        block = AddPassivityController(
            b,
            PassivityControllerConfig(
                time_step=T,
                accounting=config.accounting,
                device_damping=credit,
                max_dissipation_coefficient=config.max_dissipation_coefficient,
                held_output=not discrete,
            ),
            name="passivity_controller",
        )
        applied = block.get_modified_output_port()
    else:
        block = AddPassivityObserver(
            b,
            PassivityObserverConfig(
                time_step=T, accounting=config.accounting, device_damping=credit
            ),
            name="passivity_observer",
        )
        applied = wall.get_output_port()
        if not discrete:
            hold = b.AddNamedSystem("zero_order_hold", ZeroOrderHold(T, 1))
            b.Connect(wall.get_output_port(), hold.get_input_port())
            applied = hold.get_output_port()
    b.Connect(wall.get_output_port(), block.get_force_input_port())
    b.Connect(split.get_output_port(1), block.get_velocity_input_port())
    if config.accounting == "zoh_exact":
        b.Connect(split.get_output_port(0), block.get_position_input_port())
    inputs = b.AddNamedSystem("device_inputs", Multiplexer([1, 3]))
    intent = b.AddNamedSystem("operator_intent", ConstantVectorSource(np.zeros(3)))
    b.Connect(applied, inputs.get_input_port(0))
    b.Connect(intent.get_output_port(), inputs.get_input_port(1))
    b.Connect(inputs.get_output_port(), device.get_input_port())
    sensor_in = b.AddNamedSystem("hand_force_sensor_inputs", Multiplexer([2, 4]))
    sensor = b.AddNamedSystem(
        "hand_force_sensor", MakeHandForceSensor(master, haptic.operator)
    )
    b.Connect(device.get_output_port(), sensor_in.get_input_port(0))
    b.Connect(inputs.get_output_port(), sensor_in.get_input_port(1))
    b.Connect(sensor_in.get_output_port(), sensor.get_input_port())
    energy_port = block.get_observed_energy_output_port()
    b.ExportOutput(device.get_output_port(), "device_state")
    b.ExportOutput(wall.get_output_port(), "wall_force")
    b.ExportOutput(applied, "applied_force")
    b.ExportOutput(energy_port, "observed_energy")
    b.ExportOutput(sensor.get_output_port(), "hand_force")
    logs = {}
    ports = {
        "device_log": device.get_output_port(),
        "wall_force_log": wall.get_output_port(),
        "force_log": applied,
        "energy_log": energy_port,
    }
    if config.controller:
        coefficient = block.get_dissipation_coefficient_output_port()
        b.ExportOutput(coefficient, "dissipation_coefficient")
        ports["coefficient_log"] = coefficient
    for name, port in ports.items():
        logs[name] = LogVectorOutput(port, b, publish_period=T)
        logs[name].set_name(name)
    diagram = b.Build()
    held = haptic.operator is not None and haptic.operator.holding
    diagram.set_name(
        f"haptic passivity ({'PO/PC' if config.controller else 'PO'}, "
        f"{config.accounting}, {haptic.sampling} sampled, {haptic.method}, "
        f"{'held' if held else 'released'}, {haptic.device_model} device)"
    )
    handles = HapticPassivityHandles(
        device,
        wall,
        block,
        hold,
        sensor,
        logs["device_log"],
        logs["wall_force_log"],
        logs["force_log"],
        logs["energy_log"],
        logs.get("coefficient_log"),
        T,
        0 if discrete else 1,
        credit,
        config,
    )
    return diagram, handles


def simulate_haptic_passivity(
    diagram,
    handles,
    duration,
    *,
    integration_scheme="runge_kutta5",
    substeps=1,
    divergence_limit=1.0,
    check_every=100,
):
    """Simulate a haptic passivity diagram for ``duration`` s.

    Parameters
    ----------
    diagram, handles
        From :func:`MakeHapticPassivityDiagram`.
    duration : float
        s (> 0). The run covers ticks ``0 … N−1``, ``N = ⌊duration / T⌋``.
    integration_scheme, substeps
        As for :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticSimulator`
        (fixed-step RK5 at ``h = T / substeps``: exact at the samples to
        round-off, the stiff spring being in the discrete wall).
    divergence_limit : float
        ``|x|`` (m) beyond which the run is declared unstable and stopped.
    check_every : int
        Ticks between divergence checks (≥ 1).

    Returns
    -------
    SimulationResult
        :meth:`HapticPassivityHandles.record`'s signals.
    """
    duration = check_real("duration", duration, low=0.0, strict=True, unit="s")
    n_samples = math.floor(duration / handles.time_step + 1e-9)
    return simulate(
        diagram,
        handles,
        n_samples * handles.time_step,
        integration_scheme=integration_scheme,
        substeps=substeps,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )


# -------------------------------------------------------------- teleoperation
@dataclass
class TeleoperationPassivityConfig:
    """Everything :func:`MakeTeleoperationPassivityDiagram` needs (SI units).

    Attributes
    ----------
    teleoperation : TeleoperationConfig
        The teleoperator (a four-channel architecture with sampled
        controllers; not the wave-variable benchmark, the bare two-port or
        continuous controllers).
    controller : bool
        ``True``: both ports' PCs act. ``False``: TDPN observers only
        (``max_dissipation_coefficient`` = 0), the teleoperation factory's
        loop.
    accounting : str
        ``"sampled"`` (default; Ryu, Artigas & Preusche 2010) or
        ``"zoh_exact"``.
    credit_device_damping : bool
        Count each manipulator's damping as part of its port (default
        ``False``: the network is the controllers and channel only).
    max_dissipation_coefficient : float
        Each PC's cap ``α_max`` (N·s/m), ≥ 0; ``inf`` (default) is no limit.
    """

    teleoperation: TeleoperationConfig = field(default_factory=TeleoperationConfig)
    controller: bool = True
    accounting: str = "sampled"
    credit_device_damping: bool = False
    max_dissipation_coefficient: float = math.inf  # N·s/m


@dataclass
class TeleoperationPassivityHandles(TeleoperatorRecord):
    """Named parts of a teleoperation passivity diagram.

    They follow the handles protocol of :mod:`~teleop_drake.diagrams.simulation`.

    Attributes
    ----------
    master, slave, master_controller, slave_controller, environment : System
        As in :class:`~teleop_drake.diagrams.teleoperation.TeleoperationHandles`;
        the controllers are the feedthrough realisations.
    master_passivity, slave_passivity : TwoPortPassivityController
        The TDPN PO/PC at each port.
    master_log, slave_log, environment_log, command_log : VectorLogSink
        Master ``[x, v, Fh]``, slave ``[x, v]``, ``f_env`` and the applied
        commands ``[um, us]`` (held: the log at ``t_k`` shows tick ``k−1``).
    controller_force_log : VectorLogSink
        The controllers' ``[F1_m, F1_s]`` (lag 0).
    passivity_log : VectorLogSink
        ``[W_m, α_m, E_in,m, E_out,m, W_s, α_s, E_in,s, E_out,s]`` (lag 1).
    delay_steps : int
        ``N = Td / T``.
    time_step : float
        ``T`` (s).
    initialize_context : callable or None
        Writes the C++ contact law's parameters into a new context.
    config : TeleoperationPassivityConfig
    """

    master: object
    slave: object
    master_controller: object
    slave_controller: object
    environment: object
    master_passivity: object
    slave_passivity: object
    master_log: object
    slave_log: object
    environment_log: object
    command_log: object
    controller_force_log: object
    passivity_log: object
    delay_steps: int
    time_step: float
    initialize_context: object
    config: TeleoperationPassivityConfig

    def record(self, root_context, end_time):
        """Ticks ``k = 0 … n−1`` realigned from the logs in ``root_context``.

        Here ``n = ⌊end_time / T⌋``.

        Signals (at ``t_k = k T``): ``master`` ``[x, v, Fh]``, ``slave``
        ``[x, v]``, ``environment_force`` ``f_env``; ``controller_forces``
        ``[F1_m(k), F1_s(k)]`` and ``commands`` ``[F2_m(k), F2_s(k)]`` (N, the
        applied forces held over ``[t_k, t_{k+1})``); ``observed_energy``
        ``[W_m(k), W_s(k)]`` (J), ``dissipation_coefficient``
        ``[α_m(k), α_s(k)]`` (N·s/m), ``input_energy``/``output_energy``
        ``E_in``, ``E_out`` of master and slave (J) and ``exchanged_energy``
        ``−Σ_{j<k} [F2_m(j) Δx_m(j) + F2_s(j) Δx_s(j)]`` (J: the exact energy
        both manipulators have delivered to the network by ``t_k``).
        """
        ctx = root_context
        n_samples = math.floor(end_time / self.time_step + 1e-9)
        master = self.master_log.FindLog(ctx)
        data = {
            name: getattr(self, name).FindLog(ctx).data()
            for name in (
                "slave_log",
                "environment_log",
                "command_log",
                "controller_force_log",
                "passivity_log",
            )
        }
        n = min(
            master.data().shape[1] - 1, data["passivity_log"].shape[1] - 1, n_samples
        )
        xm, xs = master.data()[0, : n + 1], data["slave_log"][0, : n + 1]
        commands = data["command_log"][:, 1 : n + 1]
        record = data["passivity_log"][:, 1 : n + 1]
        work = commands[0] * np.diff(xm) + commands[1] * np.diff(xs)
        sides = ("master", "slave")
        return Record(
            master.sample_times()[:n].copy(),
            {
                "master": Signal.of(
                    master.data()[:, :n].copy(), ("m", "m/s", "N"), ("x", "v", "Fh")
                ),
                "slave": Signal.of(
                    data["slave_log"][:, :n].copy(), ("m", "m/s"), ("x", "v")
                ),
                "environment_force": Signal.of(
                    data["environment_log"][0, :n].copy(), "N"
                ),
                "controller_forces": Signal.of(
                    data["controller_force_log"][:, :n].copy(), "N", ("F1_m", "F1_s")
                ),
                "commands": Signal.of(commands.copy(), "N", ("F2_m", "F2_s")),
                "observed_energy": Signal.of(record[[0, 4]].copy(), "J", sides),
                "dissipation_coefficient": Signal.of(
                    record[[1, 5]].copy(), "N·s/m", sides
                ),
                "input_energy": Signal.of(record[[2, 6]].copy(), "J", sides),
                "output_energy": Signal.of(record[[3, 7]].copy(), "J", sides),
                "exchanged_energy": Signal.of(
                    np.concatenate([[0.0], -np.cumsum(work)])[:n], "J"
                ),
            },
        )


def feedthrough_controller(arch, side, time_step, discretisation):
    """The feedthrough form of ``MakeFourChannelController``'s discretisation.

    The held controller's update ``[x; y] ← [Ad x + Bd u; Cd x + Dd u]`` holds
    ``y = Cd x_k + Dd u_k`` over ``[t_k, t_{k+1})``; this system outputs that
    same ``Cd x + Dd u`` at ``t_k`` (same matrices) for the PC to sample.

    Parameters
    ----------
    arch : FourChannel
        The controller description (e.g. of
        :func:`~teleop_drake.diagrams.teleoperation.four_channel_architecture`).
    side : str
        ``"master"`` or ``"slave"``.
    time_step : float
        Controller period ``T`` (s).
    discretisation : str
        As for :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.

    Returns
    -------
    LinearSystem or MatrixGain
        Discrete ``LinearSystem`` of period ``time_step`` (input ``[local (2),
        remote (2)]``, output the force, N), or a ``MatrixGain`` for a
        stateless controller.
    """
    held = MakeFourChannelController(arch, side, time_step, discretisation)
    A, B = held.A(), held.B()
    n = A.shape[0] - 1
    if n == 0:
        return MatrixGain(B[n:])
    return LinearSystem(A[:n, :n], B[:n], A[n:, :n], B[n:], time_period=time_step)


def _check_teleoperation_config(config):
    cfg = config.teleoperation
    if cfg.architecture == WAVE_VARIABLE:
        raise ValueError(
            "teleoperation.architecture must be a four-channel architecture "
            f"(the PO/PC observes its controllers); got {WAVE_VARIABLE!r}"
        )
    if cfg.environment.kind == "port":
        raise ValueError(
            "teleoperation.environment.kind must not be 'port' (the PO/PC "
            "needs a closed loop)"
        )
    if cfg.continuous_controller:
        raise ValueError(
            "teleoperation.continuous_controller must be False (the PO/PC is sampled)"
        )
    _check_flag("controller", config.controller)
    _check_flag("credit_device_damping", config.credit_device_damping)
    _check_accounting(config.accounting)


def _port_params(config, manipulator):
    limit = config.max_dissipation_coefficient if config.controller else 0.0
    damping = float(manipulator.damping) if config.credit_device_damping else 0.0
    return TwoPortPassivityControllerConfig(
        time_step=float(config.teleoperation.time_step),
        accounting=config.accounting,
        device_damping=damping,
        max_dissipation_coefficient=limit,
    )


def MakeTeleoperationPassivityDiagram(config, duration=60.0):
    """Build the delayed teleoperator with the TDPN PO/PC at both ports.

    Parameters
    ----------
    config : TeleoperationPassivityConfig
    duration : float
        Length (s) of the intent trajectory source (it holds its last value
        after).

    Returns
    -------
    (Diagram, TeleoperationPassivityHandles)
        Exported outputs: those of
        :func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
        (``master_state_and_force``, ``slave_state``, ``environment_force``)
        plus ``controller_forces`` ``[F1_m, F1_s]``, ``commands`` ``[um, us]``
        (applied), ``observed_energy`` ``[W_m, W_s]`` and
        ``dissipation_coefficient`` ``[α_m, α_s]``.

    Raises
    ------
    ValueError
        Invalid parameters, or a configuration without sampled four-channel
        controllers in a closed loop.
    TypeError
        A non-bool flag.
    """
    _check_teleoperation_config(config)
    cfg = config.teleoperation
    T = float(cfg.time_step)
    n = delay_samples(cfg.delay, T)
    arch = four_channel_architecture(cfg)
    b = DiagramBuilder()
    master = b.AddNamedSystem("master", MakeMasterPlant(cfg.master, cfg.operator))
    slave = b.AddNamedSystem("slave", MakeSlavePlant(cfg.slave))
    env, initialize = AddEnvironment(b, cfg)
    env_out = env.get_output_port()
    ConnectState(b, slave.get_output_port(), env)

    meas = AddLocalMeasurements(b, master, slave, env_out, cfg.master, cfg.operator)
    m_local, s_local = meas.master_sensors, meas.slave_sensors

    mctl = b.AddNamedSystem(
        "master_controller",
        feedthrough_controller(arch, "master", T, cfg.discretisation),
    )
    sctl = b.AddNamedSystem(
        "slave_controller", feedthrough_controller(arch, "slave", T, cfg.discretisation)
    )
    to_slave = AddDelayLine(b, cfg.delay, T, 2, "delay_master_to_slave")
    to_master = AddDelayLine(b, cfg.delay, T, 2, "delay_slave_to_master")
    b.Connect(m_local.get_output_port(), to_slave.get_input_port(0))
    b.Connect(s_local.get_output_port(), to_master.get_input_port(0))
    m_in = b.AddNamedSystem("master_controller_inputs", Multiplexer([2, 2]))
    b.Connect(m_local.get_output_port(), m_in.get_input_port(0))
    b.Connect(to_master.get_output_port(0), m_in.get_input_port(1))
    b.Connect(m_in.get_output_port(), mctl.get_input_port())
    s_in = b.AddNamedSystem("slave_controller_inputs", Multiplexer([2, 2]))
    b.Connect(s_local.get_output_port(), s_in.get_input_port(0))
    b.Connect(to_slave.get_output_port(0), s_in.get_input_port(1))
    b.Connect(s_in.get_output_port(), sctl.get_input_port())

    # the TDPN PO/PC at both actuator ports, energies sent with the data
    control = AddTwoPortPassivityControl(
        b,
        _port_params(config, cfg.master),
        _port_params(config, cfg.slave),
        cfg.delay,
        name="passivity",
    )
    for plant, controller, port, side in (
        (master, mctl, control.master, "master"),
        (slave, sctl, control.slave, "slave"),
    ):
        split = b.AddNamedSystem(f"{side}_state_split", Demultiplexer(2))
        b.Connect(plant.get_output_port(), split.get_input_port())
        b.Connect(controller.get_output_port(), port.get_force_input_port())
        b.Connect(split.get_output_port(1), port.get_velocity_input_port())
        if config.accounting == "zoh_exact":
            b.Connect(split.get_output_port(0), port.get_position_input_port())
    m_force = control.master.get_modified_force_output_port()
    s_force = control.slave.get_modified_force_output_port()

    ref = (
        PiecewisePolynomial(np.zeros((2, 1)))
        if cfg.intent is None
        else intent_trajectory(cfg.intent, duration, T)
    )
    cmd = ConnectTeleoperatorCommands(
        b, meas, m_force, s_force, env_out, ref, cfg.external_force
    )
    raw = b.AddNamedSystem("controller_forces", Multiplexer([1, 1]))
    b.Connect(mctl.get_output_port(), raw.get_input_port(0))
    b.Connect(sctl.get_output_port(), raw.get_input_port(1))
    energy = b.AddNamedSystem("observed_energies", Multiplexer([1, 1]))
    coefficient = b.AddNamedSystem("dissipation_coefficients", Multiplexer([1, 1]))
    record = b.AddNamedSystem("passivity_signals", Multiplexer([1, 1, 2, 1, 1, 2]))
    for i, port in enumerate((control.master, control.slave)):
        b.Connect(port.get_observed_energy_output_port(), energy.get_input_port(i))
        b.Connect(
            port.get_dissipation_coefficient_output_port(),
            coefficient.get_input_port(i),
        )
        b.Connect(port.get_observed_energy_output_port(), record.get_input_port(3 * i))
        b.Connect(
            port.get_dissipation_coefficient_output_port(),
            record.get_input_port(3 * i + 1),
        )
        b.Connect(port.get_energy_flows_output_port(), record.get_input_port(3 * i + 2))

    b.ExportOutput(raw.get_output_port(), "controller_forces")
    b.ExportOutput(cmd.get_output_port(), "commands")
    b.ExportOutput(energy.get_output_port(), "observed_energy")
    b.ExportOutput(coefficient.get_output_port(), "dissipation_coefficient")
    logs = AddTeleoperatorLoggers(b, meas, env_out, cmd.get_output_port(), T)
    for port, name in (
        (raw.get_output_port(), "controller_force_log"),
        (record.get_output_port(), "passivity_log"),
    ):
        logs.append(LogVectorOutput(port, b, publish_period=T))
        logs[-1].set_name(name)
    diagram = b.Build()
    diagram.set_name(
        f"teleoperation with TDPN {'PO/PC' if config.controller else 'PO'} "
        f"({cfg.architecture}, Td = {cfg.delay:g} s, {config.accounting})"
    )
    return diagram, TeleoperationPassivityHandles(
        master,
        slave,
        mctl,
        sctl,
        env,
        control.master,
        control.slave,
        *logs,
        n,
        T,
        initialize,
        config,
    )


def simulate_teleoperation_passivity(
    diagram,
    handles,
    duration,
    *,
    integration_scheme="runge_kutta3",
    divergence_limit=1.0,
    check_every=50,
):
    """Simulate a teleoperation passivity diagram for ``duration`` s.

    Parameters
    ----------
    diagram, handles
        From :func:`MakeTeleoperationPassivityDiagram`.
    duration : float
        s (> 0). The run covers ticks ``0 … N−1``, ``N = ⌊duration / T⌋``.
    integration_scheme : str
        Drake integrator, fixed step ``h = T`` (default RK3: ~1e-8 relative
        accuracy for this loop at 1 kHz).
    divergence_limit : float
        ``|x|`` (m) of master or slave beyond which the run is declared
        unstable and stopped.
    check_every : int
        Ticks between divergence checks (≥ 1).

    Returns
    -------
    SimulationResult
        :meth:`TeleoperationPassivityHandles.record`'s signals.
    """
    duration = check_real("duration", duration, low=0.0, strict=True, unit="s")
    n_samples = math.floor(duration / handles.time_step + 1e-9)
    return simulate(
        diagram,
        handles,
        n_samples * handles.time_step,
        integration_scheme=integration_scheme,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
