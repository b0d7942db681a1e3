"""The time-domain passivity benchmark of a delayed teleoperator: TDPN PO/PC at both ports.

:func:`MakeTeleoperationPassivityDiagram` is the four-channel teleoperator of
:func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram` (which
has no hook for a block between the controller and the manipulator) with
delay ``Td = N T`` and the time-delay power network (TDPN) PO/PC of Ryu,
Artigas & Preusche (2010) at the two manipulator ports, from the blocks of
:mod:`teleop_drake.systems.passivity`. The observed network is everything
computed: both controllers and the channel; its ports are the master
actuator ``(um, vm)`` and the slave actuator ``(us, vs)``. Each controller is
the *feedthrough* realisation of
:func:`~teleop_drake.systems.controllers.MakeFourChannelController`'s
discretisation (:func:`feedthrough_controller`: the same matrices), its
port's PC samples its output with the manipulator's ``[x, v]`` and holds the
modified force, and each port's input energy ``E_in(n)`` travels to the other
port through an :func:`~teleop_drake.systems.communication.AddDelayLine` of
the data's delay. With the PC disabled (``controller=False``) the held forces
equal the controllers', so the trajectories are the teleoperation factory's.

Why sampled accounting
----------------------
Here the energy source is the delay, which the same-tick PO sees, and
sampled accounting is Ryu, Artigas & Preusche's TDPN verbatim, whose PC
keeps ``W ≥ 0`` at both ports by construction. ZOH-exact accounting is
available, but its corrections arrive one interval late, so it does not
guarantee ``W ≥ 0`` at every tick. ``tests/diagrams/test_passivity.py`` runs
a position–position teleoperator that diverges without the PC.

References
----------
Ryu, Artigas & Preusche (2010); Artigas, Ryu & Preusche (2010) — see
:mod:`teleop_drake.systems.passivity`. Thesis §2.6.1 (ref. [140]).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    LinearSystem,
    LogVectorOutput,
    MatrixGain,
)

from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    TeleoperatorRecord,
    last_sample_time,
    simulate,
)
from teleop_drake.diagrams.teleoperation_config import (
    WAVE_VARIABLE,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.diagrams.teleoperator_wiring import (
    AddEnvironment,
    AddMeasurementChannels,
    AddOperatorSources,
    AddTeleoperatorRecord,
)
from teleop_drake.systems.communication import delay_samples
from teleop_drake.systems.controllers import (
    CONTROLLER_INPUTS,
    SIDES,
    MakeFourChannelController,
)
from teleop_drake.systems.manipulators import (
    MakeMasterManipulator,
    MakeSlaveManipulator,
)
from teleop_drake.systems.passivity_energy import (
    ACCOUNTINGS,
    TwoPortPassivityControllerConfig,
)
from teleop_drake.systems.ports import (
    ConnectInputsByName,
    MakeNamedPortDiagram,
    MakeSignalBundle,
)
from teleop_drake.systems.two_port_passivity import AddTwoPortPassivityControl
from teleop_drake.validation import check_bool, check_choice

__all__ = [
    "MakeTeleoperationPassivityDiagram",
    "TeleoperationPassivityConfig",
    "TeleoperationPassivityHandles",
    "feedthrough_controller",
    "simulate_teleoperation_passivity",
]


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
    check_bool("controller", config.controller)
    check_bool("credit_device_damping", config.credit_device_damping)
    check_choice("accounting", config.accounting, ACCOUNTINGS)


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
    master = b.AddSystem(MakeMasterManipulator(cfg.master, cfg.operator, "master"))
    slave = b.AddSystem(MakeSlaveManipulator(cfg.slave, "slave"))
    env, initialize = AddEnvironment(b, cfg)
    ConnectInputsByName(
        b,
        env,
        {
            "position": slave.GetOutputPort("position"),
            "velocity": slave.GetOutputPort("velocity"),
        },
        "environment",
    )
    env_out = env.GetOutputPort("force")
    b.Connect(env_out, slave.GetInputPort("environment_force"))
    AddOperatorSources(b, master, cfg.intent, cfg.external_force, duration, T)

    mctl, sctl = (
        b.AddSystem(
            MakeNamedPortDiagram(
                feedthrough_controller(arch, side, T, cfg.discretisation),
                [(port, 1) for port in CONTROLLER_INPUTS],
                [("command", 1)],
                f"{side}_controller",
                "law",
            )
        )
        for side in SIDES
    )
    sources = AddMeasurementChannels(b, master, slave, cfg.delay, T)
    for side, ctl in (("master", mctl), ("slave", sctl)):
        ConnectInputsByName(b, ctl, sources[side], f"{side}_controller")

    # the TDPN PO/PC at both actuator ports, energies sent with the data
    control = AddTwoPortPassivityControl(
        b,
        _port_params(config, cfg.master),
        _port_params(config, cfg.slave),
        cfg.delay,
        name="passivity",
    )
    for manipulator, controller, port in (
        (master, mctl, control.master),
        (slave, sctl, control.slave),
    ):
        b.Connect(controller.GetOutputPort("command"), port.get_force_input_port())
        b.Connect(manipulator.GetOutputPort("velocity"), port.get_velocity_input_port())
        if config.accounting == "zoh_exact":
            b.Connect(
                manipulator.GetOutputPort("position"), port.get_position_input_port()
            )
    m_force = control.master.get_modified_force_output_port()
    s_force = control.slave.get_modified_force_output_port()
    b.Connect(m_force, master.GetInputPort("command"))
    b.Connect(s_force, slave.GetInputPort("command"))
    cmd, logs = AddTeleoperatorRecord(b, master, slave, env_out, m_force, s_force, T)

    raw = b.AddSystem(
        MakeSignalBundle(
            [("master_command", 1), ("slave_command", 1)],
            "controller_forces",
            "controller_forces",
        )
    )
    b.Connect(mctl.GetOutputPort("command"), raw.GetInputPort("master_command"))
    b.Connect(sctl.GetOutputPort("command"), raw.GetInputPort("slave_command"))
    sides = [("master", 1), ("slave", 1)]
    energy = b.AddSystem(
        MakeSignalBundle(sides, "observed_energy", "observed_energies")
    )
    coefficient = b.AddSystem(
        MakeSignalBundle(sides, "dissipation_coefficient", "dissipation_coefficients")
    )
    record = b.AddSystem(
        MakeSignalBundle(
            [
                (f"{side}_{signal}", size)
                for side in SIDES
                for signal, size in (("energy", 1), ("coefficient", 1), ("flows", 2))
            ],
            "passivity_signals",
            "passivity_signals",
        )
    )
    for side, port in zip(SIDES, (control.master, control.slave), strict=True):
        W = port.get_observed_energy_output_port()
        alpha = port.get_dissipation_coefficient_output_port()
        b.Connect(W, energy.GetInputPort(side))
        b.Connect(alpha, coefficient.GetInputPort(side))
        b.Connect(W, record.GetInputPort(f"{side}_energy"))
        b.Connect(alpha, record.GetInputPort(f"{side}_coefficient"))
        b.Connect(
            port.get_energy_flows_output_port(), record.GetInputPort(f"{side}_flows")
        )

    b.ExportOutput(raw.GetOutputPort("controller_forces"), "controller_forces")
    b.ExportOutput(cmd.GetOutputPort("commands"), "commands")
    b.ExportOutput(energy.GetOutputPort("observed_energy"), "observed_energy")
    b.ExportOutput(
        coefficient.GetOutputPort("dissipation_coefficient"), "dissipation_coefficient"
    )
    for port, name in (
        (raw.GetOutputPort("controller_forces"), "controller_force_log"),
        (record.GetOutputPort("passivity_signals"), "passivity_log"),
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
    return simulate(
        diagram,
        handles,
        last_sample_time(duration, handles.time_step),
        integration_scheme=integration_scheme,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
