"""Configuration of the teleoperation diagram: architecture, intent, environment.

:class:`TeleoperationConfig` describes one teleoperator (manipulators,
controller gains or any :class:`~teleop_drake.twoport.fourchannel.FourChannel`,
delay, sample period, operator, intent, environment); it is the scenario a
YAML file holds (:mod:`teleop_drake.scenario`).
:func:`four_channel_architecture` turns it into the filtered four-channel
description both domains use, and :func:`intent_trajectory` into the
operator's intended motion. :func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
builds the diagram.
"""

import math
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from teleop_drake.systems.controllers import filtered_architecture
from teleop_drake.systems.manipulators import ManipulatorConfig, OperatorConfig
from teleop_drake.systems.wave_variable import WaveVariableConfig
from teleop_drake.twoport import fourchannel as fc
from teleop_drake.twoport.fourchannel import FourChannel

__all__ = [
    "ARCHITECTURES",
    "ENVIRONMENTS",
    "EnvironmentConfig",
    "IntentConfig",
    "TeleoperationConfig",
    "WAVE_VARIABLE",
    "check_teleoperation_config",
    "four_channel_architecture",
    "intent_trajectory",
]

WAVE_VARIABLE = "wave_variable"
ARCHITECTURES = {
    "toc": lambda zm, zs, cm, cs: fc.transparency_optimized(
        zm, zs, cm, cs, acceleration=True
    ),
    "toc_no_acceleration": lambda zm, zs, cm, cs: fc.transparency_optimized(
        zm, zs, cm, cs, acceleration=False
    ),
    "force_position": fc.force_position,
    "position_position": fc.position_position,
    "delay_robust_toc": fc.delay_robust_toc,
    "delay_robust_toc_nonideal": fc.delay_robust_toc_nonideal,
}
ENVIRONMENTS = ("none", "linear", "kelvin_voigt", "hunt_crossley", "port")


@dataclass
class IntentConfig:
    """The operator's intended master trajectory (§5.7: ±25 mm at ≈ 0.5 Hz about operating points).

    Attributes
    ----------
    amplitude : float
        m (≥ 0).
    frequency_hz : float
        Frequency ``f`` of the sinusoid, in Hz as §5.7 states it (≥ 0).
    operating_points : list of float
        Centres visited in turn (m), each for ``dwell`` s; the switch between
        centres is a raised-cosine blend over ``blend`` s.
    dwell : float
        s (> 0).
    blend : float
        s (≥ 0, < dwell).
    """

    amplitude: float = 0.025
    frequency_hz: float = 0.5
    operating_points: list[float] = field(default_factory=lambda: [0.0])
    dwell: float = 20.0
    blend: float = 2.0


@dataclass
class EnvironmentConfig:
    """The slave's environment.

    Attributes
    ----------
    kind : str
        ``"none"`` (free motion), ``"linear"`` (an always-engaged spring–damper
        ``f = -(K x + B v)``, for exactness checks), ``"kelvin_voigt"`` (7.16)
        or ``"hunt_crossley"`` (7.26) contact with a wall, or ``"port"``: the
        diagram is the bare two-port — input ``port_forces`` ``[Fh, Fe]`` (N),
        output ``port_velocities`` ``[Vh, Ve]`` (m/s) — for linearisation
        against the analytic hybrid matrix (operator and intent unused).
    stiffness : float
        N/m (KV, linear) or N/mⁿ (HC).
    damping : float
        N·s/m (KV, linear) or N·s/mⁿ⁺¹ (HC).
    exponent : float
        Hunt–Crossley exponent n.
    wall_position : float
        m; contact when the slave position exceeds it.
    implementation : str
        ``"cpp"`` (a ``SymbolicVectorSystem``; fastest, parameters written by
        ``handles.initialize_context``) or ``"python"`` (a scalar-convertible
        LeafSystem whose parameters are numeric parameters with these defaults,
        for Monte Carlo and ``Linearize``).
    no_pulling : bool
        Clamp the contact force so the wall never pulls (default off, as (7.16), (7.26)).
    """

    kind: str = "none"
    stiffness: float = 0.0
    damping: float = 0.0
    exponent: float = 1.5
    wall_position: float = 0.0
    implementation: str = "cpp"
    no_pulling: bool = False


@dataclass
class TeleoperationConfig:
    """Everything :func:`MakeTeleoperationDiagram` needs (SI units).

    Attributes
    ----------
    architecture : str or FourChannel
        A key of :data:`ARCHITECTURES` (built from ``master``, ``slave``,
        ``cm_gains`` and ``cs_gains``), any
        :class:`~teleop_drake.twoport.fourchannel.FourChannel` (its own
        ``cm``/``cs`` blocks are used and ``cm_gains``/``cs_gains`` ignored; its
        ``zm``/``zs`` must be the impedances of ``master``/``slave`` and its
        delay 0 or ``delay``), or ``"wave_variable"`` for the
        Anderson–Spong / Niemeyer–Slotine benchmark (eqs. (5.26)–(5.28),
        gains ``wave`` ; needs ``delay ≥ time_step``). Both domains realise
        the description of :func:`four_channel_architecture`.
    master, slave : ManipulatorConfig
        Twin-Pantograph defaults, eq. (5.24).
    cm_gains, cs_gains : (float, float)
        ``(kd, kp)`` of ``Cm = kd + kp/s``, ``Cs`` (N·s/m, N/m); eq. (5.25) defaults.
    delay : float
        One-way communication delay ``Td`` (s), a multiple of ``time_step``.
    time_step : float
        Controller period ``T`` (s); 1 kHz as in the experiments.
    filter_tau : float
        Derivative filter time constant (s), §5.5.1.
    force_filter_tau : float
        Force-sensor low-pass time constant (s, ≥ 0), applied in both domains.
        With a rigidly grasped hand of mass ``mh`` the sensed ``Fh`` responds to
        the held command within one sample (``∂Fh/∂um = -mh/(mm + mh)``), so
        force feedback ``C6`` closes a one-sample loop of gain ≈
        ``|C6(∞)| mh/(mm + mh)``: above 1 (e.g. the non-ideal law (5.23), 2.65 ×
        0.64) it diverges unless the force measurement is filtered.
    discretisation : str
        Controller discretisation (``scipy.signal.cont2discrete`` method).
    operator : OperatorConfig
    intent : IntentConfig or None
        ``None``: no intended motion (``x_ref = v_ref = 0``).
    environment : EnvironmentConfig
    wave : WaveVariableConfig
        Benchmark gains (§5.6); its ``time_step`` is replaced by ``time_step``.
    external_force : float
        A constant exogenous force ``F_ext`` on the handle (N).
    continuous_controller : bool
        Use the continuous controllers (for linearisation); then ``delay`` must
        be 0. With a holding hand ``C6`` must be strictly proper (it is for
        every preset with ``force_filter_tau > 0``): each channel is then its
        own ``LinearSystem``, so the hand force sensor's feedthrough from
        ``um`` closes no algebraic loop.
    """

    # typing.Union, not `|`: the form pydrake.common.yaml reads
    architecture: typing.Union[str, FourChannel] = "delay_robust_toc_nonideal"  # noqa: UP007
    master: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.28, 0.27)
    )
    slave: ManipulatorConfig = field(
        default_factory=lambda: ManipulatorConfig(0.29, 0.38)
    )
    cm_gains: list[float] = field(default_factory=lambda: [3.65, 28.1])
    cs_gains: list[float] = field(default_factory=lambda: [3.72, 29.3])
    delay: float = 0.0
    time_step: float = 1e-3
    filter_tau: float = 2e-3
    force_filter_tau: float = 2e-3
    discretisation: str = "bilinear"
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    intent: IntentConfig | None = field(default_factory=IntentConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    wave: WaveVariableConfig = field(default_factory=WaveVariableConfig)
    external_force: float = 0.0
    continuous_controller: bool = False


_CHECK_S = 1j * np.logspace(-2, 4, 7)  # rad/s: where a custom zm/zs is compared


def _same_impedance(tf, reference):
    """``tf`` and ``reference`` agree to 1e-12 relative at 7 frequencies (0.01–1e4 rad/s)."""
    a, r = tf(_CHECK_S), reference(_CHECK_S)
    return bool(np.all(np.abs(a - r) <= 1e-12 * np.abs(r)))


def four_channel_architecture(cfg):
    """The filtered four-channel description of ``cfg`` (both domains use it).

    Parameters
    ----------
    cfg : TeleoperationConfig
        ``architecture`` a preset name or a ``FourChannel``.

    Returns
    -------
    FourChannel
        ``filtered_architecture(arch.with_delay(cfg.delay), cfg.filter_tau,
        cfg.force_filter_tau)`` of the preset built from ``cfg`` or of the
        given ``FourChannel``; a ``FourChannel`` equal to a preset gives the
        same blocks, hence the same realisation, bit for bit.

    Raises
    ------
    ValueError
        An unknown name, or a ``FourChannel`` whose ``zm``/``zs``/delay
        contradict ``master``/``slave``/``delay``.
    """
    T = fc.TransferFunction
    zm = T.mass_damper(cfg.master.mass, cfg.master.damping)
    zs = T.mass_damper(cfg.slave.mass, cfg.slave.damping)
    if isinstance(cfg.architecture, FourChannel):
        arch = cfg.architecture
        for label, tf, ref, params in (
            ("zm", arch.zm, zm, "master"),
            ("zs", arch.zs, zs, "slave"),
        ):
            if not _same_impedance(tf, ref):
                raise ValueError(
                    f"architecture.{label} = {tf!r} is not the impedance of {params} "
                    f"(mass {getattr(cfg, params).mass!r} kg, damping "
                    f"{getattr(cfg, params).damping!r} N·s/m): set {params} to match"
                )
        if arch.delay not in (0.0, cfg.delay):
            raise ValueError(
                f"architecture.delay = {arch.delay!r} s differs from delay = "
                f"{cfg.delay!r} s (give it as 0 or equal)"
            )
    elif isinstance(cfg.architecture, str) and cfg.architecture in ARCHITECTURES:
        gains = {}
        for name in ("cm_gains", "cs_gains"):
            value = tuple(getattr(cfg, name))
            if len(value) != 2 or not all(math.isfinite(float(g)) for g in value):
                raise ValueError(
                    f"{name} must be two finite gains (kd N·s/m, kp N/m); got {value!r}"
                )
            gains[name] = T.pd(*value)
        arch = ARCHITECTURES[cfg.architecture](
            zm, zs, gains["cm_gains"], gains["cs_gains"]
        )
    else:
        raise ValueError(
            f"architecture must be one of {sorted(ARCHITECTURES)}, "
            f"{WAVE_VARIABLE!r} or a FourChannel; got {cfg.architecture!r}"
        )
    return filtered_architecture(
        arch.with_delay(cfg.delay), cfg.filter_tau, cfg.force_filter_tau
    )


def intent_trajectory(intent, duration, time_step):
    """``[x_ref, v_ref]`` of the operator's intended motion as a ``PiecewisePolynomial``.

    ``x_ref(t) = c(t) + A sin(2π f t)`` with ``c(t)`` stepping through the
    operating points every ``dwell`` s with a raised-cosine blend; sampled at
    ``time_step`` with exact derivatives (first-order hold between samples).
    ``intent`` is an :class:`IntentConfig`, ``duration`` the length covered (s).
    """
    for name in ("amplitude", "frequency_hz", "dwell", "blend"):
        value = getattr(intent, name)
        if not (
            isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value)
            and value >= 0
        ):
            raise ValueError(f"intent.{name} must be finite and ≥ 0; got {value!r}")
    if intent.dwell <= 0 or not 0 <= intent.blend < intent.dwell:
        raise ValueError("intent needs dwell > 0 and 0 ≤ blend < dwell (s)")
    t = np.arange(0.0, float(duration) + 2 * time_step, time_step)
    pts = np.asarray(intent.operating_points, dtype=float)
    if pts.ndim != 1 or pts.size == 0 or not np.all(np.isfinite(pts)):
        raise ValueError(
            "intent.operating_points must be a non-empty list of finite "
            f"positions (m); got {intent.operating_points!r}"
        )
    idx = np.minimum((t // intent.dwell).astype(int), pts.size - 1)
    centre = pts[idx].copy()
    dcentre = np.zeros_like(t)
    if intent.blend > 0 and pts.size > 1:
        tau = t - idx * intent.dwell
        prev = pts[np.maximum(idx - 1, 0)]
        blending = (idx > 0) & (tau < intent.blend)
        u = np.where(blending, tau / intent.blend, 1.0)
        w = 0.5 - 0.5 * np.cos(np.pi * u)
        centre = np.where(blending, prev + (centre - prev) * w, centre)
        dcentre = np.where(
            blending,
            (pts[idx] - prev) * 0.5 * np.pi * np.sin(np.pi * u) / intent.blend,
            0.0,
        )
    om = 2 * np.pi * intent.frequency_hz
    x = centre + intent.amplitude * np.sin(om * t)
    v = dcentre + intent.amplitude * om * np.cos(om * t)
    return PiecewisePolynomial.FirstOrderHold(t, np.vstack([x, v]))


def check_teleoperation_config(cfg, duration):
    """Check ``cfg`` and the run length before a diagram is built.

    Parameters
    ----------
    cfg : TeleoperationConfig
    duration : float
        Length of the run (s, finite, > 0).

    Raises
    ------
    TypeError
        ``cfg`` is not a :class:`TeleoperationConfig`.
    ValueError
        A non-finite ``duration``, ``external_force`` or ``time_step``.
    """
    if not isinstance(cfg, TeleoperationConfig):
        raise TypeError(f"cfg must be a TeleoperationConfig; got {type(cfg).__name__}")
    if not (
        isinstance(duration, (int, float, np.floating, np.integer))
        and math.isfinite(duration)
        and duration > 0
    ):
        raise ValueError(f"duration must be finite and > 0 s; got {duration!r}")
    for name in ("external_force", "time_step"):
        value = getattr(cfg, name)
        if not (
            isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value)
        ):
            raise ValueError(f"{name} must be a finite real number; got {value!r}")
