r"""Adaptive bilateral teleoperation: online estimate → BIAS margin → gain, under delay (§9.2.1).

``MakeAdaptiveTeleoperationDiagram(config) -> (diagram, handles)`` closes the
loop the thesis proposes as future work (§9.2.1–9.2.2): the environment is
identified online at the slave (ch. 7), the identified impedance box is fed
to the bounded-impedance analysis of ch. 3–4 while the teleoperator runs,
and the scheduled gain of the controller is the largest candidate whose
BIAS margin clears the threshold: the master PD gain ``Kc`` of the §4.6
position–position law
(:class:`~teleop_drake.systems.stability_observer.ScheduledPositionPositionConfig`,
the default) or the force-feedback gain ``Kf`` of the §3.7.2
force–position law
(:class:`~teleop_drake.systems.stability_observer.ScheduledForcePositionConfig`).
Every block is an existing one (:mod:`teleop_drake.systems.stability_observer`,
:mod:`teleop_drake.systems.estimators`,
:mod:`teleop_drake.systems.varying_environments`,
:mod:`teleop_drake.systems.manipulators`,
:mod:`teleop_drake.systems.communication`, wired as in
:mod:`teleop_drake.diagrams.teleoperation`), and
:class:`~teleop_drake.systems.estimate_uncertainty.EstimateUncertainty`
turns the estimator's a-priori
prediction error into the standard deviations the observer's box needs
(:class:`~teleop_drake.systems.estimators.OnlineEstimator` has no
uncertainty output).

Signal flow (``scheme="adaptive"``; all channels delay ``Td = N T``)::

    intent ─► master plant ─[xh, Fh]──────► delay ─────────────► slave controller (Cs, fixed)
                  ▲ um                                                 │ us
    ScheduledMasterController ◄─ delay ◄─ [xe, Fe] ◄─ slave plant ◄─► switching
        ▲ gain Kc or Kf                                                │        environment
    GainScheduler ◄─margin─ StabilityObserver ◄─ delay ◄─[K̂, B̂, σK, σB]─┤
        (master side, 100 Hz)      ▲ P (operator damping)     OnlineEstimator (KV, 1 kHz)
                                                              + EstimateUncertainty

Where the estimate, the margin and the gain live
------------------------------------------------
The gain is applied at the **master** (the §4.6 law scales the master PD,
the force–position law the reflected force; the slave side, ``Cs``, does
not depend on the gain). The estimator needs the
slave's local penetration, velocity and contact force, so it runs at the
**slave**, at the control rate. The observer needs the estimate *and* the
operator's minimum damping ``P``, which is a master-side quantity (the hand
holds the master). The observer and the scheduler therefore run at the
master, and the estimate ``[K̂, B̂]`` with its standard deviations
``[σK, σB]`` crosses the channel: a third slave → master delay line of the
same ``Td`` as the data (``delay_estimate_to_master``). The scheduler's gain
output reacts to a change of environment (seen first through the
uncertainty's innovation term) after

* one control period (the estimator first samples the new material at the
  tick after the change),
* one control period (``σ`` is the uncertainty block's state: it enters
  the channel one tick after the estimate it is computed from),
* ``Td`` (the channel),
* up to one observer period (the observer samples the delayed packet at
  its next update), and
* one more observer period (the scheduler reads the margins the observer
  held from its previous update, Drake's discrete-update semantics);

the master controller applies the new gain from the following tick. With
``T = 1 ms``, ``Td = 10 ms`` and 100 Hz observer and scheduler this is
22–32 ms; :func:`reaction_latency_bounds` states it.

Schemes (``AdaptiveTeleoperationConfig.scheme``)
------------------------------------------------
* ``"adaptive"`` — the loop above (§9.2.1).
* ``"fixed"`` — the same diagram with the gain from a constant source
  (``fixed_gain``); estimator, uncertainty and observer still run as a
  *monitor*, so the margin of the fixed gain is logged too.
* ``"passivity"`` — the time-domain passivity benchmark: the §4.6 law at
  ``fixed_gain`` as the feedthrough realisation of
  :func:`~teleop_drake.systems.controllers.MakeFourChannelController`
  (the same matrices as
  :func:`~teleop_drake.diagrams.teleoperation_passivity.MakeTeleoperationPassivityDiagram`)
  with the TDPN PO/PC of Ryu, Artigas & Preusche at both actuator ports
  (:func:`~teleop_drake.systems.two_port_passivity.AddTwoPortPassivityControl`,
  sampled accounting, no damping credit, ``α_max = ∞``).
* ``"four_channel"`` — any architecture of
  :data:`~teleop_drake.diagrams.teleoperation.ARCHITECTURES` with its own
  PD gains (``four_channel``), e.g. the delay-robust law (5.23) of ch. 5.
* ``"wave_variable"`` — the Anderson–Spong / Niemeyer–Slotine benchmark
  (5.26)–(5.28) with ``wave`` gains.

The last three run without estimator and observer (their margin is not
that of the §4.6 family).

Timing (all discrete blocks at offset 0)
----------------------------------------
Controllers, delay lines, estimator and :class:`EstimateUncertainty` run at
``T``; the observer and the scheduler at ``observer.time_step`` (which must
equal ``scheduler.time_step`` and be a multiple of ``T``). The estimator's
update is unrestricted, so a discrete consumer at ``t_k`` (the uncertainty
block, the delay line) already sees sample ``k``
(:class:`~teleop_drake.systems.estimators.OnlineEstimator`, Notes). All
outputs that close loops are states, so the diagram has no algebraic loop.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §3.6, §4.4, §4.6 ((4.16),
(4.17)), §5.5–5.7, §7.4 ((7.16)–(7.17)), §7.6.5 (palpation, SPRLS),
§9.2.1–9.2.2. Ryu, Artigas & Preusche (2010) for the TDPN PO/PC.
"""

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    LogVectorOutput,
)

from teleop_drake.diagrams.adaptive_monitor import AddBiasMonitor
from teleop_drake.diagrams.adaptive_teleoperation_config import (
    benchmark_architecture,
    check_adaptive_config,
    is_monitored,
)
from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    TeleoperatorRecord,
    last_sample_time,
    simulate,
)
from teleop_drake.diagrams.teleoperation_passivity import feedthrough_controller
from teleop_drake.diagrams.teleoperator_wiring import (
    AddMeasurementChannels,
    AddOperatorSources,
    AddTeleoperatorRecord,
)
from teleop_drake.systems.controllers import (
    CONTROLLER_INPUTS,
    SIDES,
    AddFourChannelController,
)
from teleop_drake.systems.manipulators import (
    MakeMasterManipulator,
    MakeSlaveManipulator,
)
from teleop_drake.systems.passivity_energy import TwoPortPassivityControllerConfig
from teleop_drake.systems.ports import (
    ConnectInputsByName,
    MakeConstantSource,
    MakeNamedPortDiagram,
    MakeSignalBundle,
)
from teleop_drake.systems.stability_observer import (
    ScheduledMasterController,
)
from teleop_drake.systems.two_port_passivity import AddTwoPortPassivityControl
from teleop_drake.systems.varying_environments import SwitchingContactEnvironment
from teleop_drake.systems.wave_variable import (
    AddWaveVariableController,
)

__all__ = [
    "AdaptiveTeleoperationHandles",
    "MakeAdaptiveTeleoperationDiagram",
    "reaction_latency_bounds",
    "simulate_adaptive_teleoperation",
]

_SCHEDULED = ("adaptive", "fixed")  # the scheduled §4.6 master controller


@dataclass
class AdaptiveTeleoperationHandles(TeleoperatorRecord):
    """Named parts of an adaptive teleoperation diagram.

    They follow the handles protocol of :mod:`~teleop_drake.diagrams.simulation`.

    Attributes
    ----------
    master, slave : LinearSystem
        The continuous plants (state ``[x, v]``).
    environment : SwitchingContactEnvironment
    master_controller, slave_controller : System
    estimator : OnlineEstimator or None
        Slave side (with the monitor only, as are the next two and
        ``evaluator``).
    uncertainty : EstimateUncertainty or None
    observer : StabilityObserver or None
        Master side.
    scheduler : GainScheduler or None
        ``adaptive`` only.
    gain_source : System or None
        Whatever drives the controller's ``gain`` port (the scheduler or the
        constant ``"fixed_gain"``, a :func:`~teleop_drake.systems.ports.MakeConstantSource`).
    evaluator : BiasMarginEvaluator or None
    passivity : TwoPortPassivityControl or None
        ``passivity`` only.
    master_log, slave_log, environment_log, command_log : VectorLogSink
        Master ``[x, v, Fh]``, slave ``[x, v]``, ``f_env`` on the slave and
        the applied commands ``[um, us]`` (held: the log at ``t_k`` shows
        the command of ``[t_{k−1}, t_k)``), every ``T``.
    gain_log : VectorLogSink or None
        The gain the master controller reads, every ``T`` (monitor only).
    margin_log, current_margin_log : VectorLogSink or None
        The observer's margins (all candidates) and the scheduler's
        ``current_margin``, every observer period (the log at ``t_k`` shows
        the values held from the previous update).
    estimate_log, uncertainty_log : VectorLogSink or None
        Slave-side ``[K̂, B̂, e, valid, contact]`` and ``[σ_K, σ_B]``, every ``T``.
    passivity_log : VectorLogSink or None
        ``[W_m, α_m, W_s, α_s]`` (J, N·s/m), every ``T``.
    delay_steps : int
        ``N = Td / T``.
    time_step : float
        ``T`` (s).
    observer_period : float or None
        s.
    initialize_context : None
        Nothing to write into a new context.
    config : AdaptiveTeleoperationConfig
    """

    master: object
    slave: object
    environment: object
    master_controller: object
    slave_controller: object
    estimator: object
    uncertainty: object
    observer: object
    scheduler: object
    gain_source: object
    evaluator: object
    passivity: object
    master_log: object
    slave_log: object
    environment_log: object
    command_log: object
    gain_log: object
    margin_log: object
    current_margin_log: object
    estimate_log: object
    uncertainty_log: object
    passivity_log: object
    delay_steps: int
    time_step: float
    observer_period: object
    initialize_context: object
    config: object

    def record(self, root_context, end_time):
        """The logs in ``root_context`` realigned to the ticks ``k = 0 … n−1``.

        Here ``n = ⌊end_time / T⌋``.

        The held outputs are shifted by one sample (a periodic log at ``t_k``
        shows a held output's value from the previous tick). Signals (at
        ``t_k``): ``master`` ``[x (m), v (m/s), Fh (N)]``, ``slave``
        ``[x, v]``, ``environment_force`` ``f_env`` (N) on the slave
        (``Fe = −f_env``), ``commands`` ``[um, us]`` (N) applied over
        ``[t_k, t_{k+1})``; ``stiffness``, ``damping``: the true parameters of
        the material the slave faces over ``(t_{k−1}, t_k]`` (N/m, N·s/m;
        :meth:`SwitchingContactEnvironment.active_set`); ``network_energy``
        ``Σ_{j<k} [um(j) Δxm(j) + us(j) Δxs(j)]`` (J): the energy the computed
        part of the teleoperator (controllers, channel, PO/PC) has delivered
        to the two manipulators by ``t_k`` (exact for the held commands; a
        passive network keeps it ≤ 0). With the monitor: ``gain``, the gain
        source's output held on ``(t_k, t_{k+1}]`` (the master controller
        samples it at ``t_{k+1}``), ``estimate`` ``[K̂, B̂]`` after sample
        ``k``, the estimator's a-priori ``prediction_error`` (N) and
        ``contact`` flag, ``uncertainty`` ``[σ_K, σ_B]``; with PO/PC
        ``passivity`` ``[W_m, α_m, W_s, α_s]`` after tick ``k``. Absent ones
        are ``None`` extras, as are, without the monitor, ``observer_t``
        (observer update times ``t_j = j P_o``, s), ``margins`` (shape
        ``(m, n_gain)``, computed at ``t_j``) and ``current_margin``
        ``M(g_j)``, the margin of the gain in use after the update at ``t_j``
        (the scheduler's for ``adaptive``; for ``fixed`` computed from
        ``margins`` by :meth:`~teleop_drake.twoport.observer.GainSchedule.margin_at`'s rule).
        """
        ctx = root_context
        T = self.time_step
        n_samples = math.floor(end_time / T + 1e-9)

        def data(logger):
            return logger.FindLog(ctx).data()

        mlog = self.master_log.FindLog(ctx)
        n = min(mlog.data().shape[1] - 1, n_samples)
        t = mlog.sample_times()[:n].copy()
        xm, xs = mlog.data()[0, : n + 1], data(self.slave_log)[0, : n + 1]
        commands = data(self.command_log)[:, 1 : n + 1].copy()
        work = commands[0] * np.diff(xm) + commands[1] * np.diff(xs)
        sets = self.environment.parameter_sets()
        active = np.array([self.environment.active_set(tk) for tk in t], dtype=int)
        signals = {
            "master": Signal.of(
                mlog.data()[:, :n].copy(), ("m", "m/s", "N"), ("x", "v", "Fh")
            ),
            "slave": Signal.of(
                data(self.slave_log)[:, :n].copy(), ("m", "m/s"), ("x", "v")
            ),
            "environment_force": Signal.of(
                data(self.environment_log)[0, :n].copy(), "N"
            ),
            "commands": Signal.of(commands, "N", ("um", "us")),
            "stiffness": Signal.of([sets[j].stiffness for j in active], "N/m"),
            "damping": Signal.of([sets[j].damping for j in active], "N·s/m"),
            "network_energy": Signal.of(
                np.concatenate([[0.0], np.cumsum(work)])[:n], "J"
            ),
        }
        extras = dict.fromkeys(
            (
                "gain",
                "estimate",
                "prediction_error",
                "contact",
                "uncertainty",
                "observer_t",
                "margins",
                "current_margin",
                "passivity",
            )
        )
        if self.gain_log is not None:
            est = data(self.estimate_log)[:, 1 : n + 1]
            signals.update(
                gain=Signal.of(data(self.gain_log)[0, 1 : n + 1].copy(), "1"),
                estimate=Signal.of(est[:2].copy(), ("N/m", "N·s/m"), ("K", "B")),
                prediction_error=Signal.of(est[2].copy(), "N"),
                contact=Signal.of(est[4].copy(), "1"),
                uncertainty=Signal.of(
                    data(self.uncertainty_log)[:, 1 : n + 1].copy(),
                    ("N/m", "N·s/m"),
                    ("sigma_K", "sigma_B"),
                ),
            )
            mlog_o = self.margin_log.FindLog(ctx)
            m = mlog_o.data().T  # row j: held from update j-1
            stride = round(self.observer_period / T)
            n_obs = min(m.shape[0] - 1, (n - 1) // stride + 1)
            extras["observer_t"] = mlog_o.sample_times()[:n_obs].copy()
            extras["margins"] = m[1 : n_obs + 1].copy()
            if self.current_margin_log is not None:
                extras["current_margin"] = data(self.current_margin_log)[
                    0, 1 : n_obs + 1
                ].copy()
            else:
                extras["current_margin"] = _margin_of(
                    self.evaluator.gains,
                    float(self.config.fixed_gain),
                    extras["margins"],
                )
        if self.passivity_log is not None:
            signals["passivity"] = Signal.of(
                data(self.passivity_log)[:, 1 : n + 1].copy(),
                ("J", "N·s/m", "J", "N·s/m"),
                ("W_m", "alpha_m", "W_s", "alpha_s"),
            )
        for name in signals:
            extras.pop(name, None)
        return Record(t, signals, extras)


def reaction_latency_bounds(config):
    """Earliest and latest time (s) from an environment change to a new scheduled gain.

    Module docstring, "Where the estimate, the margin and the gain live":
    ``2 T + Td + [0, P_o) + P_o`` with ``P_o`` the observer period, until the
    scheduler's ``gain`` output changes (the controller applies it one tick
    later), assuming the change shows in the first sample's prediction error.

    Parameters
    ----------
    config : AdaptiveTeleoperationConfig

    Returns
    -------
    (float, float)
        ``(2 T + Td + P_o, 2 T + Td + 2 P_o)`` (s); the upper bound is
        approached, not reached.
    """
    T, po = float(config.time_step), float(config.observer.time_step)
    base = 2 * T + float(config.delay) + po
    return base, base + po


def _log(builder, port, publish_period, name):
    logger = LogVectorOutput(port, builder, publish_period=publish_period)
    logger.set_name(name)
    return logger


def MakeAdaptiveTeleoperationDiagram(config, duration=60.0, evaluator=None):
    """Build the delayed teleoperator of ``config`` (module docstring).

    Parameters
    ----------
    config : AdaptiveTeleoperationConfig
    duration : float
        Length (s) of the planned run: the intent trajectory covers it (and
        holds its last value after), and it sizes the sensors' noise tables
        (a longer simulation raises ``RuntimeError`` from the sensor).
    evaluator : BiasMarginEvaluator or None
        The observer's precomputed networks; ``None`` builds
        :func:`make_margin_evaluator` ``(config)`` (pass one to share it
        between runs of one configuration).

    Returns
    -------
    (Diagram, AdaptiveTeleoperationHandles)
        Exported outputs: ``master_state_and_force`` ``[x, v, Fh]``,
        ``slave_state`` ``[x, v]``, ``environment_force`` ``f_env``,
        ``commands`` ``[um, us]``; with the monitor also ``gain``,
        ``margin`` (one per candidate) and ``environment_estimate``
        ``[K̂, B̂]`` (slave side).

    Raises
    ------
    ValueError
        Invalid or inconsistent settings (the message names them).
    """
    T, n_delay = check_adaptive_config(config)
    cfg = replace(config, law=replace(config.law, time_step=T))
    law = cfg.law
    b = DiagramBuilder()
    master = b.AddSystem(MakeMasterManipulator(cfg.master, cfg.operator, "master"))
    slave = b.AddSystem(MakeSlaveManipulator(cfg.slave, "slave"))
    env = b.AddNamedSystem(
        "environment",
        SwitchingContactEnvironment(
            cfg.environment.parameter_sets,
            cfg.environment.first_switch_time,
            cfg.environment.switch_period,
        ),
    )
    env_out = env.get_force_output_port()
    b.Connect(slave.GetOutputPort("state"), env.get_state_input_port())
    b.Connect(env_out, slave.GetInputPort("environment_force"))
    AddOperatorSources(b, master, cfg.intent, 0.0, duration, T)

    scheme = cfg.scheme
    estimator = uncertainty = observer = scheduler = gain_source = None
    passivity = None
    if scheme == "wave_variable":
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
        if scheme in _SCHEDULED:
            mctl = b.AddNamedSystem("master_controller", ScheduledMasterController(law))
            bundle = b.AddSystem(
                MakeSignalBundle(
                    [(port, 1) for port in CONTROLLER_INPUTS],
                    "measurements",
                    "master_controller_inputs",
                )
            )
            b.Connect(
                bundle.GetOutputPort("measurements"),
                mctl.get_measurements_input_port(),
            )
            sctl = AddFourChannelController(
                b,
                law.architecture(cfg.gains[0]),
                "slave",
                T,
                law.discretisation,
                "slave_controller",
            )
            inputs = {"master": bundle, "slave": sctl}
            m_force = mctl.get_force_output_port()
        else:
            if scheme == "passivity":
                arch = law.architecture(cfg.fixed_gain)
            else:
                arch = benchmark_architecture(cfg)
            mctl, sctl = (
                b.AddSystem(
                    MakeNamedPortDiagram(
                        feedthrough_controller(arch, side, T, law.discretisation),
                        [(port, 1) for port in CONTROLLER_INPUTS],
                        [("command", 1)],
                        f"{side}_controller",
                        "law",
                    )
                )
                if scheme == "passivity"
                else AddFourChannelController(
                    b, arch, side, T, law.discretisation, f"{side}_controller"
                )
                for side in SIDES
            )
            inputs = {"master": mctl, "slave": sctl}
            m_force = mctl.GetOutputPort("command")
        s_force = sctl.GetOutputPort("command")
        sources = AddMeasurementChannels(b, master, slave, cfg.delay, T)
        for side in SIDES:
            ConnectInputsByName(b, inputs[side], sources[side], f"{side}_controller")
        if scheme == "passivity":
            port = TwoPortPassivityControllerConfig(
                time_step=T,
                accounting="sampled",
                device_damping=0.0,
                max_dissipation_coefficient=math.inf,
            )
            passivity = AddTwoPortPassivityControl(
                b, port, port, cfg.delay, name="passivity"
            )
            for manipulator, controller, pc in (
                (master, mctl, passivity.master),
                (slave, sctl, passivity.slave),
            ):
                b.Connect(
                    controller.GetOutputPort("command"), pc.get_force_input_port()
                )
                b.Connect(
                    manipulator.GetOutputPort("velocity"), pc.get_velocity_input_port()
                )
            m_force = passivity.master.get_modified_force_output_port()
            s_force = passivity.slave.get_modified_force_output_port()

    if is_monitored(cfg):
        monitor = AddBiasMonitor(b, cfg, slave, duration, evaluator)
        estimator, uncertainty, observer = (
            monitor.estimator,
            monitor.uncertainty,
            monitor.observer,
        )
        scheduler, gain_source, gain_port = (
            monitor.scheduler,
            monitor.gain_source,
            monitor.gain_port,
        )
        evaluator = monitor.evaluator
        b.Connect(gain_port, mctl.get_gain_input_port())
    elif scheme == "fixed":
        gain_source = b.AddSystem(
            MakeConstantSource([float(cfg.fixed_gain)], "gain", "fixed_gain")
        )
        b.Connect(gain_source.GetOutputPort("gain"), mctl.get_gain_input_port())

    b.Connect(m_force, master.GetInputPort("command"))
    b.Connect(s_force, slave.GetInputPort("command"))
    cmd, teleoperator_logs = AddTeleoperatorRecord(
        b, master, slave, env_out, m_force, s_force, T
    )
    b.ExportOutput(cmd.GetOutputPort("commands"), "commands")
    logs = {lg.get_name(): lg for lg in teleoperator_logs}
    logs.update(
        gain_log=None,
        margin_log=None,
        current_margin_log=None,
        estimate_log=None,
        uncertainty_log=None,
        passivity_log=None,
    )
    po = None
    if is_monitored(cfg):
        po = float(cfg.observer.time_step)
        b.ExportOutput(gain_port, "gain")
        b.ExportOutput(observer.get_margin_output_port(), "margin")
        b.ExportOutput(estimator.get_estimate_output_port(), "environment_estimate")
        logs["gain_log"] = _log(b, gain_port, T, "gain_log")
        logs["margin_log"] = _log(
            b, observer.get_margin_output_port(), po, "margin_log"
        )
        if scheduler is not None:
            logs["current_margin_log"] = _log(
                b, scheduler.get_current_margin_output_port(), po, "current_margin_log"
            )
        est = b.AddSystem(
            MakeSignalBundle(
                [
                    ("estimate", 2),
                    ("prediction_error", 1),
                    ("valid", 1),
                    ("contact", 1),
                ],
                "record",
                "estimate_record",
            )
        )
        for port in (
            estimator.get_estimate_output_port(),
            estimator.get_prediction_error_output_port(),
            estimator.get_valid_output_port(),
            estimator.get_contact_output_port(),
        ):
            b.Connect(port, est.GetInputPort(port.get_name()))
        logs["estimate_log"] = _log(b, est.GetOutputPort("record"), T, "estimate_log")
        logs["uncertainty_log"] = _log(
            b, uncertainty.get_uncertainty_output_port(), T, "uncertainty_log"
        )
    if passivity is not None:
        rec = b.AddSystem(
            MakeSignalBundle(
                [
                    (f"{side}_{signal}", 1)
                    for side in SIDES
                    for signal in ("energy", "coefficient")
                ],
                "record",
                "passivity_signals",
            )
        )
        for side, pc in zip(SIDES, (passivity.master, passivity.slave), strict=True):
            b.Connect(
                pc.get_observed_energy_output_port(),
                rec.GetInputPort(f"{side}_energy"),
            )
            b.Connect(
                pc.get_dissipation_coefficient_output_port(),
                rec.GetInputPort(f"{side}_coefficient"),
            )
        logs["passivity_log"] = _log(b, rec.GetOutputPort("record"), T, "passivity_log")
    diagram = b.Build()
    diagram.set_name(f"adaptive teleoperation ({scheme}, Td = {cfg.delay:g} s)")
    handles = AdaptiveTeleoperationHandles(
        master=master,
        slave=slave,
        environment=env,
        master_controller=mctl,
        slave_controller=sctl,
        estimator=estimator,
        uncertainty=uncertainty,
        observer=observer,
        scheduler=scheduler,
        gain_source=gain_source,
        evaluator=evaluator if is_monitored(cfg) else None,
        passivity=passivity,
        **logs,
        delay_steps=n_delay,
        time_step=T,
        observer_period=po,
        initialize_context=None,
        config=cfg,
    )
    return diagram, handles


# ------------------------------------------------------------------ simulation


def _margin_of(gains, gain, margins):
    """``M(gain)`` per row of ``margins`` (the GainSchedule rule, vectorised)."""
    i = int(np.searchsorted(gains, gain, side="right")) - 1
    i = min(max(i, 0), gains.size - 1)
    if gains[i] == gain or i == gains.size - 1:
        return margins[:, i].copy()
    return np.minimum(margins[:, i], margins[:, i + 1])


def simulate_adaptive_teleoperation(
    diagram,
    handles,
    duration,
    *,
    integration_scheme="runge_kutta3",
    divergence_limit=0.5,
    check_every=50,
):
    """Simulate an adaptive teleoperation diagram for ``duration`` s.

    Parameters
    ----------
    diagram, handles
        From :func:`MakeAdaptiveTeleoperationDiagram`.
    duration : float
        s (> 0); the run covers ticks ``0 … N−1``, ``N = ⌊duration / T⌋``.
    integration_scheme : str
        Drake integrator at fixed step ``h = T`` (default RK3: one step per
        tick, ~1e-8 relative accuracy for this 1 kHz loop).
    divergence_limit : float
        ``|x|`` (m) of master or slave beyond which the run is declared
        unstable and stopped (a diverging run is a result, not a crash).
    check_every : int
        Ticks between divergence checks (≥ 1): a reported time is within
        ``check_every · T`` after the state first left the limit.

    Returns
    -------
    SimulationResult
        :meth:`AdaptiveTeleoperationHandles.record`'s signals.
    """
    return simulate(
        diagram,
        handles,
        last_sample_time(duration, handles.time_step),
        integration_scheme=integration_scheme,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
