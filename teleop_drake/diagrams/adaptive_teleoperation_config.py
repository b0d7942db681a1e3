"""The configuration of the adaptive teleoperator of §9.2.1, its checks and the observer's networks.

:class:`AdaptiveTeleoperationConfig` (with :class:`SwitchingEnvironmentConfig`
and :class:`FourChannelBenchmarkConfig`) is everything
:func:`~teleop_drake.diagrams.adaptive_teleoperation.MakeAdaptiveTeleoperationDiagram`
needs; :func:`check_adaptive_config` validates one (every message names the
setting), and :func:`make_margin_evaluator` builds the observer's
:class:`~teleop_drake.twoport.observer.BiasMarginEvaluator` from it (plain
numpy: one four-channel network per candidate gain). The schemes
(:data:`SCHEMES`) are described in
:mod:`~teleop_drake.diagrams.adaptive_teleoperation`.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §3.7.2, §4.6 ((4.16),
(4.17)), §5.5–5.7, §7.4 ((7.16)–(7.18)), §7.6.5, §9.2.1.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from teleop_drake.diagrams.teleoperation_config import (
    ARCHITECTURES,
    IntentConfig,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
)
from teleop_drake.systems.communication import delay_samples
from teleop_drake.systems.environments import KelvinVoigtConfig
from teleop_drake.systems.estimate_uncertainty import (
    EstimateUncertaintyConfig,
)
from teleop_drake.systems.manipulators import (
    ManipulatorConfig,
    OperatorConfig,
)
from teleop_drake.systems.sensors import SensorConfig
from teleop_drake.systems.stability_observer import (
    GainSchedulerConfig,
    ScheduledPositionPositionConfig,
    StabilityObserverConfig,
)
from teleop_drake.systems.wave_variable import (
    WaveVariableConfig,
)
from teleop_drake.twoport.fourchannel import four_channel_network
from teleop_drake.twoport.observer import BiasMarginEvaluator, sampled_network_delay
from teleop_drake.validation import check_real

__all__ = [
    "SCHEMES",
    "AdaptiveTeleoperationConfig",
    "FourChannelBenchmarkConfig",
    "SwitchingEnvironmentConfig",
    "benchmark_architecture",
    "check_adaptive_config",
    "is_monitored",
    "make_margin_evaluator",
]

SCHEMES = ("adaptive", "fixed", "passivity", "four_channel", "wave_variable")
"""Values of :attr:`AdaptiveTeleoperationConfig.scheme` (described in
:mod:`~teleop_drake.diagrams.adaptive_teleoperation`)."""

_TOP_KC = 25000.0 / 630.0  # §4.6: the top of the Kc range, km = ks at the nominal law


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
        One of :data:`SCHEMES`.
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


def benchmark_architecture(config):
    """The filtered four-channel law of ``config.four_channel`` (the ``"four_channel"`` scheme).

    :func:`~teleop_drake.diagrams.teleoperation_config.four_channel_architecture`
    of the teleoperation configuration with the benchmark's architecture and
    gains, the adaptive configuration's manipulators and delay, and the
    filters of ``config.law`` (position) and ``config.four_channel`` (force).

    Parameters
    ----------
    config : AdaptiveTeleoperationConfig

    Returns
    -------
    FourChannel
    """
    fcp = config.four_channel
    return four_channel_architecture(
        TeleoperationConfig(
            architecture=fcp.architecture,
            master=config.master,
            slave=config.slave,
            cm_gains=fcp.cm_gains,
            cs_gains=fcp.cs_gains,
            delay=config.delay,
            time_step=config.time_step,
            filter_tau=config.law.filter_tau,
            force_filter_tau=fcp.force_filter_tau,
            discretisation=config.law.discretisation,
        )
    )


def is_monitored(config):
    """True when estimator, uncertainty and observer run.

    They run for ``scheme="adaptive"``, and for ``"fixed"`` with ``monitor``.

    Parameters
    ----------
    config : AdaptiveTeleoperationConfig
    """
    return config.scheme == "adaptive" or (config.scheme == "fixed" and config.monitor)


def check_adaptive_config(cfg):
    """Validate ``cfg``; return ``(T, N)``, the control period (s) and the delay in samples.

    Parameters
    ----------
    cfg : AdaptiveTeleoperationConfig

    Raises
    ------
    ValueError, TypeError
        Invalid or inconsistent settings (the message names them).
    """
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
    if is_monitored(cfg):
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
