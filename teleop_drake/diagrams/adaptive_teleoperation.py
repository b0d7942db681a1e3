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
  :func:`~teleop_drake.diagrams.passivity.MakeTeleoperationPassivityDiagram`)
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
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Multiplexer,
)

from teleop_drake.diagrams.passivity import feedthrough_controller
from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    TeleoperatorRecord,
    simulate,
)
from teleop_drake.diagrams.teleoperation import (
    ARCHITECTURES,
    AddLocalMeasurements,
    AddTeleoperatorLoggers,
    ConnectTeleoperatorCommands,
    IntentConfig,
    TeleoperationConfig,
    four_channel_architecture,
    intent_trajectory,
)
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    make_contact_estimator,
)
from teleop_drake.systems.communication import AddDelayLine, delay_samples
from teleop_drake.systems.controllers import MakeFourChannelController
from teleop_drake.systems.environments import KelvinVoigtConfig
from teleop_drake.systems.estimate_uncertainty import (
    EstimateUncertainty,
    EstimateUncertaintyConfig,
)
from teleop_drake.systems.estimators import OnlineEstimator
from teleop_drake.systems.manipulators import (
    MakeMasterPlant,
    MakeSlavePlant,
    ManipulatorConfig,
    OperatorConfig,
)
from teleop_drake.systems.passivity_energy import TwoPortPassivityControllerConfig
from teleop_drake.systems.sensors import AddNoisyQuantizingSampler, SensorConfig
from teleop_drake.systems.stability_observer import (
    GainScheduler,
    GainSchedulerConfig,
    ScheduledMasterController,
    ScheduledPositionPositionConfig,
    StabilityObserver,
    StabilityObserverConfig,
)
from teleop_drake.systems.two_port_passivity import AddTwoPortPassivityControl
from teleop_drake.systems.varying_environments import SwitchingContactEnvironment
from teleop_drake.systems.wave_variable import (
    AddWaveVariableController,
    WaveVariableConfig,
)
from teleop_drake.twoport.fourchannel import four_channel_network
from teleop_drake.twoport.observer import BiasMarginEvaluator, sampled_network_delay
from teleop_drake.validation import check_real

__all__ = [
    "SCHEMES",
    "AdaptiveTeleoperationConfig",
    "AdaptiveTeleoperationHandles",
    "FourChannelBenchmarkConfig",
    "MakeAdaptiveTeleoperationDiagram",
    "SwitchingEnvironmentConfig",
    "make_margin_evaluator",
    "reaction_latency_bounds",
    "simulate_adaptive_teleoperation",
]

SCHEMES = ("adaptive", "fixed", "passivity", "four_channel", "wave_variable")
"""Values of :attr:`AdaptiveTeleoperationConfig.scheme` (module docstring)."""

_SCHEDULED = ("adaptive", "fixed")  # the scheduled §4.6 master controller
_TOP_KC = 25000.0 / 630.0  # §4.6: the top of the Kc range, km = ks at the nominal law


# ------------------------------------------------------------------ configuration


def _default_law():
    # Slave PD 40 + 5000/s; master PD 38.10·√Kc + 126.0·Kc/s, so that at the
    # top of the §4.6 range (Kc = 25000/630) the master stiffness equals the
    # slave's (km = ks, the "tight PD" transparency of (4.17)) with six times
    # its damping. The scenario search behind these values is summarised in
    # the docstring of experiments/beyond_adaptive.py.
    return ScheduledPositionPositionConfig(
        master_mass=0.7,
        slave_mass=0.5,
        master_kd=6 * 40.0 / math.sqrt(_TOP_KC),
        master_kp=5000.0 / _TOP_KC,
        slave_kd=40.0,
        slave_kp=5000.0,
        filter_tau=2e-3,
        time_step=1e-3,
        discretisation="bilinear",
    )


def _default_gains():
    return np.geomspace(0.05, _TOP_KC, 28).tolist()


@dataclass
class SwitchingEnvironmentConfig:
    """Kelvin–Voigt materials visited in turn (§7.6.5's palpation, idealised).

    Attributes
    ----------
    parameter_sets : list of KelvinVoigtConfig
        Two or more sets, all with the same ``wall_position`` (the tissue
        surface; the estimator's penetration is ``x_s − wall_position``).
        Default: soft tissue ``K = 300 N/m``, ``B = 10 N·s/m`` and a hard
        inclusion ``K = 10⁴ N/m`` (33×), ``B = 5 N·s/m``, surface 2 mm in
        front of the slave's start.
    first_switch_time : float
        s, > 0: set 0 is active before it.
    switch_period : float
        s, > 0: time between switches (§7.6.5: 5 s).
    """

    parameter_sets: list = field(
        default_factory=lambda: [
            KelvinVoigtConfig(stiffness=300.0, damping=10.0, wall_position=0.002),
            KelvinVoigtConfig(stiffness=1.0e4, damping=5.0, wall_position=0.002),
        ]
    )
    first_switch_time: float = 7.0  # s
    switch_period: float = 5.0  # s


@dataclass
class FourChannelBenchmarkConfig:
    """The four-channel benchmark controller (``scheme="four_channel"``).

    Attributes
    ----------
    architecture : str
        A key of :data:`~teleop_drake.diagrams.teleoperation.ARCHITECTURES`;
        default the delay-robust law (5.23).
    cm_gains, cs_gains : (float, float)
        ``(kd, kp)`` of ``Cm``, ``Cs`` (N·s/m, N/m); default eq. (5.25).
    force_filter_tau : float
        Force-measurement low-pass (s), ≥ 0 (see
        :class:`~teleop_drake.diagrams.teleoperation.TeleoperationConfig`).
    """

    architecture: str = "delay_robust_toc_nonideal"
    cm_gains: tuple = (3.65, 28.1)  # N·s/m, N/m
    cs_gains: tuple = (3.72, 29.3)  # N·s/m, N/m
    force_filter_tau: float = 2e-3  # s


@dataclass
class AdaptiveTeleoperationConfig:
    """Everything :func:`MakeAdaptiveTeleoperationDiagram` needs (SI units).

    Attributes
    ----------
    scheme : str
        One of :data:`SCHEMES` (module docstring).
    time_step : float
        Control period ``T`` (s), > 0 (1 kHz).
    delay : float
        One-way delay ``Td`` (s), a multiple of ``T``; ≥ ``T`` for the
        wave-variable benchmark.
    master, slave : ManipulatorConfig
        Masses (kg) must equal ``law.master_mass`` / ``law.slave_mass`` and
        the dampings be 0 for the ``adaptive``, ``fixed`` and ``passivity``
        schemes (the §4.6 law's ``Zm = mm s``, ``Zs = ms s``), so that the
        observer's networks describe the simulated plant.
    operator : OperatorConfig
        The hand (eq. (2.1)); default 0.5 kg, 5 N·s/m, 200 N/m.
    intent : IntentConfig
        The operator's intended master motion: from 0 to the operating point
        into the tissue, with a small sine for persistent excitation.
    law : ScheduledPositionPositionConfig or ScheduledForcePositionConfig
        The scheduled law: the §4.6 position–position law with master gain
        ``Kc`` (default) or the §3.7.2 force–position law with
        force-feedback gain ``Kf`` (its ``time_step`` is replaced by
        ``time_step``).
    gains : list of float
        Candidate gains, strictly increasing (default: ``Kc`` from 0.05 to
        25000/630, 28 log-spaced).
    fixed_gain : float
        Gain of the ``fixed`` and ``passivity`` schemes (need not be a
        candidate, but must lie in the candidate range for ``fixed``).
    monitor : bool
        ``fixed`` only: run estimator, uncertainty and observer as a monitor
        (default), or leave them out (a faster loop with the same physics:
        the monitor does not act on it).
    omega_min, omega_max : float
        Band of the observer's frequency grid (rad/s), ``0 < min < max``.
    n_omega : int
        Log-spaced frequencies, ≥ 2.
    operator_damping : float
        The minimum operator damping ``P`` (N·s/m) the observer assumes, ≥ 0;
        default the hand's ``bh`` (``Re Zh = bh`` for ``Zh = mh s + bh + kh/s``).
    observer : StabilityObserverConfig
        Period, box half-width ``n_sigma``; the model must be
        ``"kelvin_voigt"``.
    scheduler : GainSchedulerConfig
        Threshold, hysteresis, rate limit, period, initial gain.
    estimator : ContactEstimatorConfig
        The slave-side online estimator (``model="kelvin_voigt"``), built by
        :func:`~teleop_drake.estimation.contact_config.make_contact_estimator`.
    uncertainty : EstimateUncertaintyConfig
        :class:`EstimateUncertainty` settings.
    position_sensor, force_sensor : SensorConfig
        Noise and resolution of the penetration (m) and force (N) the
        *estimator* reads (the controllers use the ideal signals); default
        10 µm and 0.05 N resolution (§7.4.4's force resolution; a finer
        encoder than its 0.1 mm) with 0.02 N of force noise (our choice).
    velocity_source : str
        The estimator's ``ẋ``: ``"filtered_difference"`` of the measured
        penetration (eq. (7.18)) or ``"true"`` (the slave's velocity).
    velocity_cutoff : float
        Cutoff (rad/s) of (7.18)'s low-pass, > 0 (inf: none).
    seed : int
        Seed of the sensor noise (``numpy.random.SeedSequence(seed)``, one
        child per sensor: penetration, then force).
    environment : SwitchingEnvironmentConfig
        The materials and the switching schedule.
    four_channel : FourChannelBenchmarkConfig
        ``scheme="four_channel"`` only.
    wave : WaveVariableConfig
        ``scheme="wave_variable"`` only (its ``time_step`` is replaced).
    """

    scheme: str = "adaptive"
    time_step: float = 1e-3  # s
    delay: float = 0.01  # s
    master: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.7, 0.0)
    )
    slave: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.5, 0.0)
    )
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    intent: IntentConfig = field(
        default_factory=lambda: IntentConfig(
            amplitude=0.002,
            frequency_hz=1.0,
            operating_points=[0.0, 0.008],
            dwell=1.0,
            blend=0.9,
        )
    )
    law: ScheduledPositionPositionConfig = field(default_factory=_default_law)
    gains: list = field(default_factory=_default_gains)
    fixed_gain: float = _TOP_KC
    monitor: bool = True
    omega_min: float = 0.1  # rad/s
    omega_max: float = 3000.0  # rad/s
    n_omega: int = 600
    operator_damping: float = 5.0  # N·s/m
    observer: StabilityObserverConfig = field(
        default_factory=lambda: StabilityObserverConfig(
            time_step=0.01, n_sigma=3.0, environment_model="kelvin_voigt"
        )
    )
    scheduler: GainSchedulerConfig = field(
        default_factory=lambda: GainSchedulerConfig(
            threshold=-1e-9,
            hysteresis=0.0,
            max_rate=20.0,
            time_step=0.01,
            initial_gain=0.05,
        )
    )
    estimator: ContactEstimatorConfig = field(
        default_factory=lambda: ContactEstimatorConfig(
            name="kv_sprls",
            model="kelvin_voigt",
            core="sprls",
            initial_stiffness=0.0,
            initial_damping=0.0,
            forgetting_initial=0.99,
            forgetting_rate=5.0,
            initial_covariance=1e8,
            beta=1e7,
            gamma=2.5,
            reset_forgetting_on_perturbation=True,
            force_threshold=0.05,
            outside_contact="hold",
        )
    )
    uncertainty: EstimateUncertaintyConfig = field(
        default_factory=EstimateUncertaintyConfig
    )
    position_sensor: SensorConfig = field(
        default_factory=lambda: SensorConfig(noise_std=0.0, resolution=1e-5)
    )
    force_sensor: SensorConfig = field(
        default_factory=lambda: SensorConfig(noise_std=0.02, resolution=0.05)
    )
    velocity_source: str = "filtered_difference"
    velocity_cutoff: float = 2.0 * math.pi * 50.0  # rad/s
    seed: int = 0
    environment: SwitchingEnvironmentConfig = field(
        default_factory=SwitchingEnvironmentConfig
    )
    four_channel: FourChannelBenchmarkConfig = field(
        default_factory=FourChannelBenchmarkConfig
    )
    wave: WaveVariableConfig = field(default_factory=WaveVariableConfig)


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
        Whatever drives the controller's ``gain`` port (the scheduler or a
        ``ConstantVectorSource``).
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


def make_margin_evaluator(config):
    """The observer's :class:`~teleop_drake.twoport.observer.BiasMarginEvaluator`.

    One network per candidate gain:
    ``four_channel_network(ω, law.architecture(g).with_delay(Td + T))`` on
    ``n_omega`` log-spaced frequencies of ``[omega_min, omega_max]``, wave
    impedance 1 N·s/m.

    Parameters
    ----------
    config : AdaptiveTeleoperationConfig

    Returns
    -------
    BiasMarginEvaluator
    """
    lo = check_real("omega_min", config.omega_min, low=0.0, strict=True, unit="rad/s")
    hi = check_real("omega_max", config.omega_max, low=lo, strict=True, unit="rad/s")
    n = config.n_omega
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n_omega must be an integer ≥ 2; got {n!r}")
    omega = np.logspace(np.log10(lo), np.log10(hi), int(n))
    law = replace(config.law, time_step=config.time_step)
    td = sampled_network_delay(config.delay, config.time_step)
    return BiasMarginEvaluator.from_gain_family(
        lambda k: four_channel_network(omega, law.architecture(k).with_delay(td)),
        config.gains,
    )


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


def _monitored(cfg):
    return cfg.scheme == "adaptive" or (cfg.scheme == "fixed" and cfg.monitor)


def _check_config(cfg):
    if cfg.scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}; got {cfg.scheme!r}")
    if not isinstance(cfg.monitor, bool):
        raise TypeError(f"monitor must be a bool; got {cfg.monitor!r}")
    T = check_real("time_step", cfg.time_step, low=0.0, strict=True, unit="s")
    n = delay_samples(cfg.delay, T)
    env = cfg.environment
    sets = list(env.parameter_sets)
    if len(sets) < 2 or not all(isinstance(s, KelvinVoigtConfig) for s in sets):
        raise ValueError("environment.parameter_sets must be ≥ 2 KelvinVoigtConfig")
    walls = {float(s.wall_position) for s in sets}
    if len(walls) != 1:
        raise ValueError(
            f"environment.parameter_sets must share one wall_position (the "
            f"tissue surface); got {sorted(walls)}"
        )
    if cfg.scheme in ("adaptive", "fixed", "passivity"):
        law = cfg.law
        for side, plant, mass in (
            ("master", cfg.master, law.master_mass),
            ("slave", cfg.slave, law.slave_mass),
        ):
            if float(plant.mass) != float(mass) or float(plant.damping) != 0.0:
                raise ValueError(
                    f"{side} must be ManipulatorConfig({mass!r}, 0.0) to match the §4.6 "
                    f"law's Z = m s (law.{side}_mass); got {plant!r}"
                )
    if _monitored(cfg):
        if cfg.velocity_source not in ("filtered_difference", "true"):
            raise ValueError(
                f"velocity_source must be 'filtered_difference' or 'true'; "
                f"got {cfg.velocity_source!r}"
            )
        if cfg.observer.environment_model != "kelvin_voigt":
            raise ValueError(
                "observer.environment_model must be 'kelvin_voigt' (the "
                "estimator identifies (7.16))"
            )
        if cfg.estimator.model != "kelvin_voigt":
            raise ValueError(
                f"estimator.model must be 'kelvin_voigt'; got {cfg.estimator.model!r}"
            )
        po = check_real(
            "observer.time_step", cfg.observer.time_step, low=0.0, strict=True, unit="s"
        )
        if float(cfg.scheduler.time_step) != po:
            raise ValueError(
                f"scheduler.time_step must equal observer.time_step "
                f"({po:g} s); got {cfg.scheduler.time_step!r}"
            )
        ratio = po / T
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"observer.time_step must be a whole multiple of time_step "
                f"({T:g} s); got {po:g} s"
            )
        check_real("operator_damping", cfg.operator_damping, low=0.0, unit="N·s/m")
    if cfg.scheme in ("fixed", "passivity"):
        gain = check_real("fixed_gain", cfg.fixed_gain, low=0.0, strict=True)
        lo, hi = min(cfg.gains), max(cfg.gains)
        if cfg.scheme == "fixed" and not lo <= gain <= hi:
            raise ValueError(
                f"fixed_gain must lie in the candidate range [{lo:g}, {hi:g}]; "
                f"got {cfg.fixed_gain!r}"
            )
    arch = (
        cfg.four_channel.architecture
    )  # a name or a FourChannel (validated when built)
    if (
        cfg.scheme == "four_channel"
        and isinstance(arch, str)
        and arch not in ARCHITECTURES
    ):
        raise ValueError(
            f"four_channel.architecture must be one of {sorted(ARCHITECTURES)}; "
            f"got {cfg.four_channel.architecture!r}"
        )
    if cfg.scheme == "wave_variable" and n < 1:
        raise ValueError("the wave-variable benchmark needs delay ≥ time_step")
    return T, n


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
    T, n_delay = _check_config(config)
    cfg = replace(config, law=replace(config.law, time_step=T))
    law = cfg.law
    b = DiagramBuilder()
    master = b.AddNamedSystem("master", MakeMasterPlant(cfg.master, cfg.operator))
    slave = b.AddNamedSystem("slave", MakeSlavePlant(cfg.slave))
    env = b.AddNamedSystem(
        "environment",
        SwitchingContactEnvironment(
            cfg.environment.parameter_sets,
            cfg.environment.first_switch_time,
            cfg.environment.switch_period,
        ),
    )
    env_out = env.get_force_output_port()
    b.Connect(slave.get_output_port(), env.get_state_input_port())

    meas = AddLocalMeasurements(b, master, slave, env_out, cfg.master, cfg.operator)
    m_local, s_local = meas.master_sensors, meas.slave_sensors

    scheme = cfg.scheme
    estimator = uncertainty = observer = scheduler = gain_source = None
    passivity = None
    if scheme == "wave_variable":
        wv = AddWaveVariableController(
            b, replace(cfg.wave, time_step=T), cfg.delay, name="wave"
        )
        mctl, sctl = wv.master, wv.slave
        b.Connect(master.get_output_port(), mctl.GetInputPort("master_state"))
        b.Connect(slave.get_output_port(), sctl.GetInputPort("slave_state"))
        b.Connect(env_out, sctl.GetInputPort("environment_force"))
        m_force, s_force = (
            mctl.GetOutputPort("master_force"),
            sctl.GetOutputPort("slave_force"),
        )
    else:
        to_slave = AddDelayLine(b, cfg.delay, T, 2, "delay_master_to_slave")
        to_master = AddDelayLine(b, cfg.delay, T, 2, "delay_slave_to_master")
        b.Connect(m_local.get_output_port(), to_slave.get_input_port(0))
        b.Connect(s_local.get_output_port(), to_master.get_input_port(0))
        m_in = b.AddNamedSystem("master_controller_inputs", Multiplexer([2, 2]))
        b.Connect(m_local.get_output_port(), m_in.get_input_port(0))
        b.Connect(to_master.get_output_port(0), m_in.get_input_port(1))
        s_in = b.AddNamedSystem("slave_controller_inputs", Multiplexer([2, 2]))
        b.Connect(s_local.get_output_port(), s_in.get_input_port(0))
        b.Connect(to_slave.get_output_port(0), s_in.get_input_port(1))
        if scheme in _SCHEDULED:
            mctl = b.AddNamedSystem("master_controller", ScheduledMasterController(law))
            b.Connect(m_in.get_output_port(), mctl.get_measurements_input_port())
            sctl = b.AddNamedSystem(
                "slave_controller",
                MakeFourChannelController(
                    law.architecture(cfg.gains[0]), "slave", T, law.discretisation
                ),
            )
            b.Connect(s_in.get_output_port(), sctl.get_input_port())
            m_force, s_force = mctl.get_force_output_port(), sctl.get_output_port()
        else:
            if scheme == "passivity":
                arch = law.architecture(cfg.fixed_gain)
                make = feedthrough_controller
                disc = law.discretisation
            else:
                fcp = cfg.four_channel
                arch = four_channel_architecture(
                    TeleoperationConfig(
                        architecture=fcp.architecture,
                        master=cfg.master,
                        slave=cfg.slave,
                        cm_gains=fcp.cm_gains,
                        cs_gains=fcp.cs_gains,
                        delay=cfg.delay,
                        time_step=T,
                        filter_tau=law.filter_tau,
                        force_filter_tau=fcp.force_filter_tau,
                        discretisation=law.discretisation,
                    )
                )
                make = MakeFourChannelController
                disc = law.discretisation
            mctl = b.AddNamedSystem("master_controller", make(arch, "master", T, disc))
            sctl = b.AddNamedSystem("slave_controller", make(arch, "slave", T, disc))
            b.Connect(m_in.get_output_port(), mctl.get_input_port())
            b.Connect(s_in.get_output_port(), sctl.get_input_port())
            m_force, s_force = mctl.get_output_port(), sctl.get_output_port()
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
            for plant, controller, pc, side in (
                (master, mctl, passivity.master, "master"),
                (slave, sctl, passivity.slave, "slave"),
            ):
                split = b.AddNamedSystem(f"{side}_state_split", Demultiplexer(2))
                b.Connect(plant.get_output_port(), split.get_input_port())
                b.Connect(controller.get_output_port(), pc.get_force_input_port())
                b.Connect(split.get_output_port(1), pc.get_velocity_input_port())
            m_force = passivity.master.get_modified_force_output_port()
            s_force = passivity.slave.get_modified_force_output_port()

    if _monitored(cfg):
        if evaluator is None:
            evaluator = make_margin_evaluator(cfg)
        elif not isinstance(evaluator, BiasMarginEvaluator):
            raise TypeError(
                f"evaluator must be a BiasMarginEvaluator or None; got "
                f"{type(evaluator).__name__}"
            )
        elif evaluator.n_gain != len(cfg.gains) or np.any(
            evaluator.gains != np.asarray(cfg.gains, dtype=float)
        ):
            raise ValueError("evaluator.gains must equal config.gains")
        # slave side: estimator and uncertainty on the local measurements
        wall = float(cfg.environment.parameter_sets[0].wall_position)
        s_split = b.AddNamedSystem("slave_state_split", Demultiplexer(2))
        b.Connect(slave.get_output_port(), s_split.get_input_port())
        f_split = b.AddNamedSystem("slave_sensor_split", Demultiplexer(2))
        b.Connect(s_local.get_output_port(), f_split.get_input_port())
        surface = b.AddNamedSystem("tissue_surface", ConstantVectorSource([-wall]))
        penetration = b.AddNamedSystem("penetration", Adder(2, 1))
        b.Connect(s_split.get_output_port(0), penetration.get_input_port(0))
        b.Connect(surface.get_output_port(), penetration.get_input_port(1))
        n_samples = math.floor(float(duration) / T + 1e-9) + 2
        position_seed, force_seed = np.random.SeedSequence(int(cfg.seed)).spawn(2)
        x_sensor = AddNoisyQuantizingSampler(
            b, cfg.position_sensor, T, n_samples, position_seed, "penetration_sensor"
        )
        f_sensor = AddNoisyQuantizingSampler(
            b, cfg.force_sensor, T, n_samples, force_seed, "force_sensor"
        )
        b.Connect(penetration.get_output_port(), x_sensor.get_u_input_port())
        b.Connect(f_split.get_output_port(1), f_sensor.get_u_input_port())
        source = "input" if cfg.velocity_source == "true" else "filtered_difference"
        estimator = b.AddNamedSystem(
            cfg.estimator.name,
            OnlineEstimator(
                make_contact_estimator(cfg.estimator, T),
                T,
                velocity_source=source,
                velocity_cutoff=cfg.velocity_cutoff,
            ),
        )
        b.Connect(x_sensor.get_y_output_port(), estimator.get_penetration_input_port())
        b.Connect(f_sensor.get_y_output_port(), estimator.get_force_input_port())
        if source == "input":
            b.Connect(s_split.get_output_port(1), estimator.get_velocity_input_port())
        uncertainty = b.AddNamedSystem(
            "estimate_uncertainty", EstimateUncertainty(cfg.uncertainty, T)
        )
        b.Connect(
            estimator.get_estimate_output_port(), uncertainty.get_estimate_input_port()
        )
        b.Connect(
            estimator.get_prediction_error_output_port(),
            uncertainty.get_prediction_error_input_port(),
        )
        b.Connect(
            x_sensor.get_y_output_port(), uncertainty.get_penetration_input_port()
        )
        b.Connect(
            estimator.get_contact_output_port(), uncertainty.get_contact_input_port()
        )
        # the channel: [K̂, B̂, σK, σB] slave -> master, delay Td
        packet = b.AddNamedSystem("estimate_packet", Multiplexer([2, 2]))
        b.Connect(estimator.get_estimate_output_port(), packet.get_input_port(0))
        b.Connect(uncertainty.get_uncertainty_output_port(), packet.get_input_port(1))
        to_observer = AddDelayLine(b, cfg.delay, T, 4, "delay_estimate_to_master")
        b.Connect(packet.get_output_port(), to_observer.get_input_port(0))
        unpack = b.AddNamedSystem("estimate_unpack", Demultiplexer([2, 2]))
        b.Connect(to_observer.get_output_port(0), unpack.get_input_port())
        # master side: observer, scheduler (or a constant gain), controller gain
        observer = b.AddNamedSystem(
            "stability_observer", StabilityObserver(evaluator, cfg.observer)
        )
        b.Connect(
            unpack.get_output_port(0), observer.get_environment_estimate_input_port()
        )
        b.Connect(
            unpack.get_output_port(1), observer.get_estimate_uncertainty_input_port()
        )
        damping = b.AddNamedSystem(
            "operator_damping", ConstantVectorSource([float(cfg.operator_damping)])
        )
        b.Connect(damping.get_output_port(), observer.get_operator_damping_input_port())
        if scheme == "adaptive":
            scheduler = b.AddNamedSystem(
                "gain_scheduler", GainScheduler(cfg.gains, cfg.scheduler)
            )
            b.Connect(
                observer.get_margin_output_port(), scheduler.get_margin_input_port()
            )
            gain_source = scheduler
            gain_port = scheduler.get_gain_output_port()
        else:
            gain_source = b.AddNamedSystem(
                "fixed_gain", ConstantVectorSource([float(cfg.fixed_gain)])
            )
            gain_port = gain_source.get_output_port()
        b.Connect(gain_port, mctl.get_gain_input_port())
    elif scheme == "fixed":
        gain_source = b.AddNamedSystem(
            "fixed_gain", ConstantVectorSource([float(cfg.fixed_gain)])
        )
        b.Connect(gain_source.get_output_port(), mctl.get_gain_input_port())

    cmd = ConnectTeleoperatorCommands(
        b,
        meas,
        m_force,
        s_force,
        env_out,
        intent_trajectory(cfg.intent, duration, T),
        0.0,
    )
    b.ExportOutput(cmd.get_output_port(), "commands")
    logs = {
        lg.get_name(): lg
        for lg in AddTeleoperatorLoggers(b, meas, env_out, cmd.get_output_port(), T)
    }
    logs.update(
        gain_log=None,
        margin_log=None,
        current_margin_log=None,
        estimate_log=None,
        uncertainty_log=None,
        passivity_log=None,
    )
    po = None
    if _monitored(cfg):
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
        est = b.AddNamedSystem("estimate_record", Multiplexer([2, 1, 1, 1]))
        b.Connect(estimator.get_estimate_output_port(), est.get_input_port(0))
        b.Connect(estimator.get_prediction_error_output_port(), est.get_input_port(1))
        b.Connect(estimator.get_valid_output_port(), est.get_input_port(2))
        b.Connect(estimator.get_contact_output_port(), est.get_input_port(3))
        logs["estimate_log"] = _log(b, est.get_output_port(), T, "estimate_log")
        logs["uncertainty_log"] = _log(
            b, uncertainty.get_uncertainty_output_port(), T, "uncertainty_log"
        )
    if passivity is not None:
        rec = b.AddNamedSystem("passivity_signals", Multiplexer([1, 1, 1, 1]))
        for i, pc in enumerate((passivity.master, passivity.slave)):
            b.Connect(pc.get_observed_energy_output_port(), rec.get_input_port(2 * i))
            b.Connect(
                pc.get_dissipation_coefficient_output_port(),
                rec.get_input_port(2 * i + 1),
            )
        logs["passivity_log"] = _log(b, rec.get_output_port(), T, "passivity_log")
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
        evaluator=evaluator if _monitored(cfg) else None,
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
