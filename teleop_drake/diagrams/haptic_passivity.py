r"""The time-domain passivity benchmark of a haptic wall: PO or PO/PC on the sampled loop.

:func:`MakeHapticPassivityDiagram` is Hannaford & Ryu's one-port setting,
built from the blocks of
:func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
(which has no hook for a block between the wall and the device) and the
passivity blocks of :mod:`teleop_drake.systems.passivity`::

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

Why ZOH-exact accounting and a damping credit
---------------------------------------------
The energy source of a sampled wall is the ZOH (thesis §6.3), which Hannaford
& Ryu's same-tick PO ``−T Σ F(n) v(n)`` does not see. The ZOH-exact
accounting charges each hold interval its exact energy
``−F2(n)(x(n+1) − x(n))``. The device's own damper is part of the port
(Colgate & Schenkel's passivity is that of the damper plus the sampled wall),
so by default the PO credits it with ``b Δx²/T`` per interval, a lower bound
of what it dissipates. Then the PC provably never acts inside Colgate's bound
``b > KT/2 + B``: for the backward-difference position wall with ``B = 0``,
``x(0) = 0`` and ``b ≥ K T/2``, the identity
``x_k Δx_k = ½Δ(x²)_k − ½Δx_k²`` gives, for any motion,

.. math::

    W(n) = \tfrac12 K\,(x_n + T v_n)^2 + T v_n^2\,(b - \tfrac{KT}{2})
           + (b/T - \tfrac{K}{2}) \textstyle\sum_{k<n} \Delta x_k^2 \ \ge 0 .

With ``B > 0`` the same argument (``|a b| ≤ (a² + b²)/2``) leaves
``W(n) ≥ −(B T/2) v(0)²`` from the wall's backward-difference memory at
``t = 0``; with ``x(0) ≠ 0`` the unobserved initial spring energy
``½ K x(0)²`` enters as well. (The identity holds while the PC has not
acted, ``F2 = F1``; by induction it never does.)
``credit_device_damping=False`` and ``accounting="sampled"`` give the
paper's PO on the wall alone. ``tests/diagrams/test_passivity.py`` runs a
wall that violates the bound with each accounting.

References
----------
Hannaford & Ryu (2002); Colgate & Schenkel (1997) — see
:mod:`teleop_drake.systems.passivity`. Thesis §2.6.1 (ref. [140]) and §6.3.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Multiplexer,
    ZeroOrderHold,
)

from teleop_drake.diagrams.haptic_rendering import (
    DEVICE_MODELS,
    HapticRenderingConfig,
    haptic_energy,
)
from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    last_sample_time,
    simulate,
)
from teleop_drake.haptics.wall import check_virtual_wall
from teleop_drake.systems.manipulators import (
    MakeHandForceSensor,
    MakeMasterPlant,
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
)
from teleop_drake.systems.sampling import MakeVirtualWall
from teleop_drake.validation import check_bool, check_choice

__all__ = [
    "HapticPassivityConfig",
    "HapticPassivityHandles",
    "MakeHapticPassivityDiagram",
    "simulate_haptic_passivity",
]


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
    check_bool("controller", config.controller)
    check_bool("credit_device_damping", config.credit_device_damping)
    check_choice("accounting", config.accounting, ACCOUNTINGS)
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
    return simulate(
        diagram,
        handles,
        last_sample_time(duration, handles.time_step),
        integration_scheme=integration_scheme,
        substeps=substeps,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
