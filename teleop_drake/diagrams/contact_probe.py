"""Simulated contact-probe experiments of thesis ch. 7 (§7.4.4, §7.5.5, §7.6).

``MakeContactProbeDiagram(config) -> (diagram, handles)`` builds a
position-controlled 1-DOF probe pushed into a contact material, with noisy
quantised sensors and online estimators in the loop::

    reference x_d(t) ──► controller (PID, discrete, held output u_k) ──u──┐
         ▲ x_m                                                            ▼
    position_sensor ◄──x── probe (m, b; continuous) ◄── probe_inputs [u, f_env]
                            │ [x, v]                          ▲ f_env (on the probe)
                            └──────► environment ─────────────┘
                                          │ −f_env = F (on the material)
                                     force_sensor ──F_m──► estimators ◄── x_m (and v)

* **Coordinates.** The probe coordinate ``x`` *is* the penetration: the
  material's surface is at ``x = 0`` (every environment's ``wall_position``
  must be 0) and ``x > 0`` is inside.
* **Probe.** The Twin-Pantograph slave of eq. (5.24) by default
  (``m = 0.29 kg``, ``b = 0.38 N·s/m``), a continuous ``LinearSystem``
  (:func:`~teleop_drake.systems.manipulators.MakeSlavePlant`).
* **Controller.** A discrete PID at ``T`` (1 kHz) on the measured position
  whose output is a state: the force computed from the samples at ``t_k``
  is held over ``[t_k, t_{k+1})``. That is the exact sampled-data wiring (an
  ideal ZOH with no extra delay; the controller samples its own inputs, so
  no separate sampler).
* **Sensors.** :class:`~teleop_drake.systems.sensors.NoisyQuantizingSampler`
  in feedthrough form: every discrete consumer at ``t_k`` reads
  ``Q(u(t_k) + w_k)``.
* **Environment.** :class:`~teleop_drake.systems.environments.HuntCrossleyEnvironment`
  or :class:`~teleop_drake.systems.environments.KelvinVoigtEnvironment`, or
  the time-varying
  :class:`~teleop_drake.systems.varying_environments.SwitchingContactEnvironment`
  (palpation, §7.6.5) and
  :class:`~teleop_drake.systems.varying_environments.DeflatingKelvinVoigtEnvironment`
  (bubble wrap, §7.4.5).
* **Estimators.** Any number of
  :class:`~teleop_drake.systems.estimators.OnlineEstimator`\\ s, each built
  from a :class:`ContactEstimatorConfig`.

:func:`simulate_contact` builds and runs it through
:func:`~teleop_drake.diagrams.simulation.simulate` (a diverging run is a
result with ``status = "unstable"``, not a crash); the signals are aligned on
the samples ``t_k = k T``.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    Gain,
    LinearSystem,
    LogVectorOutput,
    Multiplexer,
)

from teleop_drake.diagrams.simulation import Record, Signal, simulate
from teleop_drake.estimation.blmf import BLMF
from teleop_drake.estimation.blms import BLMS
from teleop_drake.estimation.bls import BLS
from teleop_drake.estimation.contact import (
    OUTSIDE_CONTACT,
    ContactEstimateRun,
    KelvinVoigtContactEstimator,
)
from teleop_drake.estimation.ewrls import EWRLS, ExponentialForgetting
from teleop_drake.estimation.hunt_crossley import (
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
)
from teleop_drake.estimation.sprls import SPRLS
from teleop_drake.systems.environments import (
    HuntCrossleyEnvironment,
    HuntCrossleyParams,
    KelvinVoigtEnvironment,
    KelvinVoigtParams,
)
from teleop_drake.systems.estimators import OnlineEstimator
from teleop_drake.systems.manipulators import MakeSlavePlant, ManipulatorParams
from teleop_drake.systems.sensors import AddNoisyQuantizingSampler, SensorParams
from teleop_drake.systems.varying_environments import (
    DeflatingKelvinVoigtEnvironment,
    SwitchingContactEnvironment,
)
from teleop_drake.validation import check_real

__all__ = [
    "CORES",
    "ENVIRONMENT_KINDS",
    "ESTIMATOR_MODELS",
    "MATERIALS",
    "TRAJECTORY_KINDS",
    "VELOCITY_SOURCES",
    "ContactEnvironmentConfig",
    "ContactEstimatorConfig",
    "ContactProbeConfig",
    "ContactProbeHandles",
    "MakeContactProbeDiagram",
    "OnlineEstimateTrace",
    "ProbeControllerParams",
    "ProbeReference",
    "ProbeTrajectoryParams",
    "default_estimators",
    "make_contact_estimator",
    "material_params",
    "pid_state_space",
    "probe_reference",
    "simulate_contact",
]

TRAJECTORY_KINDS = ("sines", "square_pulses")
ENVIRONMENT_KINDS = (
    "hunt_crossley",
    "kelvin_voigt",
    "switching",
    "deflating_kelvin_voigt",
)
ESTIMATOR_MODELS = (
    "hunt_crossley_single_stage",
    "hunt_crossley_double_stage",
    "kelvin_voigt",
)
CORES = ("ewrls", "sprls", "bls", "blms", "blmf")
VELOCITY_SOURCES = ("filtered_difference", "true")

# Stand-in materials (Kc N/m^n, Bc N·s/m^(n+1), n). The thesis plots the
# identified HC parameters (figs. 7.16–7.30) but tabulates only initial values
# (Tables 7.5, 7.7, 7.9: "Set III" = 2–3× the identified steady state). These
# are this project's values, consistent with the text: the rubber ball has Kc
# and Bc of one order and n ≈ 1, the sponge Bc ≈ 10 Kc and n ≈ 1 (so (7.35)
# fails at the probe's speeds), the PVC n ≈ 2 (and (7.35) marginal), the
# inclusion is several times stiffer.
_MATERIALS = {
    "rubber_ball": (1000.0, 1000.0, 1.2),
    "sponge": (600.0, 6000.0, 1.0),
    "pvc": (4000.0, 8000.0, 1.8),
    "pvc_inclusion": (15000.0, 15000.0, 1.8),
}
MATERIALS = tuple(_MATERIALS)


def material_params(name):
    """Hunt–Crossley parameters of a stand-in contact material (a new instance).

    Parameters
    ----------
    name : str
        One of :data:`MATERIALS`: ``"rubber_ball"`` (§7.6.1), ``"sponge"``
        (§7.6.2), ``"pvc"`` (§7.6.3) or ``"pvc_inclusion"`` (§7.6.5).

    Returns
    -------
    HuntCrossleyParams
        With ``wall_position = 0``. The values are this project's choice (the
        thesis tabulates only initial values); see the module source.
    """
    if name not in _MATERIALS:
        raise ValueError(f"name must be one of {MATERIALS}; got {name!r}")
    kc, bc, n = _MATERIALS[name]
    return HuntCrossleyParams(stiffness=kc, damping=bc, exponent=n, wall_position=0.0)


# --------------------------------------------------------------------------- reference


@dataclass
class ProbeTrajectoryParams:
    """The desired probe position ``x_d(t)`` (m).

    The defaults are §7.5.5's three sines,
    ``x_d = 1 sin(4τ) + 1.8 sin(11τ) + 1.8 sin(15τ) + x0`` (mm), ``x0 ≈ 10 mm``,
    after a 2 s delay.

    Attributes
    ----------
    kind : str
        ``"sines"`` (§7.5.5, §7.6.4) or ``"square_pulses"`` (eq. (7.25)).
    start_position : float
        ``x_s`` (m): the position held during the delay (and the pulses'
        low level).
    bias : float
        ``x0`` (m): the mean penetration of the sines (and the pulses' high
        level).
    delay : float
        ``t_0`` (s), ≥ 0: the command starts at ``t_0``.
    ramp_duration : float
        ``R`` (s), ≥ 0: the smooth push-in (and fade-in of the sines).
    amplitudes : list of float
        ``a_i`` (m), finite.
    frequencies : list of float
        ``ω_i`` (rad/s), finite; as many as ``amplitudes``.
    pulse_period : float
        ``P`` (s), > 0 (``"square_pulses"``).
    pulse_duty : float
        ``D`` in (0, 1]: the pulse starts rising at the period's start and
        starts falling at ``D P`` (``"square_pulses"``).
    pulse_edge : float
        ``E`` (s), ≥ 0, with ``E ≤ D P`` and ``D P + E ≤ P``: duration of
        each smoothed edge (``"square_pulses"``).
    """

    kind: str = "sines"
    start_position: float = 0.0  # m
    bias: float = 0.010  # m
    delay: float = 2.0  # s
    ramp_duration: float = 1.0  # s
    amplitudes: list[float] = field(
        default_factory=lambda: [1.0e-3, 1.8e-3, 1.8e-3]
    )  # m
    frequencies: list[float] = field(default_factory=lambda: [4.0, 11.0, 15.0])  # rad/s
    pulse_period: float = 20.0  # s
    pulse_duty: float = 0.5  # fraction of the period
    pulse_edge: float = 1.0  # s

    @classmethod
    def three_sines(cls):
        """§7.5.5: ``1 sin 4t + 1.8 sin 11t + 1.8 sin 15t + x0`` (mm), 2 s delay."""
        return cls()

    @classmethod
    def two_sines(cls):
        """§7.6.4: ``x0 + 1.8 sin 11t + 1.8 sin 15t`` (mm)."""
        return cls(amplitudes=[1.8e-3, 1.8e-3], frequencies=[11.0, 15.0])

    @classmethod
    def one_sine(cls):
        """§7.6.4: ``x0 + 1.8 sin 11t`` (mm)."""
        return cls(amplitudes=[1.8e-3], frequencies=[11.0])

    @classmethod
    def square_pulses(cls):
        """Eq. (7.25): smoothed square pulses ``f(t)`` plus ``a sin(20πt)``.

        Our values (the thesis gives none): ``f`` between −15 mm (out of
        contact) and +5 mm with a 20 s period, 50 % duty and 1 s edges;
        ``a = 1 mm`` (10 Hz, §7.4.4).

        Returns
        -------
        ProbeTrajectoryParams
            A new instance.
        """
        return cls(
            kind="square_pulses",
            start_position=-0.015,
            bias=0.005,
            delay=2.0,
            ramp_duration=1.0,
            amplitudes=[1.0e-3],
            frequencies=[20.0 * math.pi],
            pulse_period=20.0,
            pulse_duty=0.5,
            pulse_edge=1.0,
        )


def _smoothstep(u):
    """Quintic ``10u³ − 15u⁴ + 6u⁵`` on [0, 1] (C²), clipped outside."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _check_trajectory(p):
    if p.kind not in TRAJECTORY_KINDS:
        raise ValueError(
            f"trajectory.kind must be one of {TRAJECTORY_KINDS}; got {p.kind!r}"
        )
    for name in ("start_position", "bias"):
        check_real(f"trajectory.{name}", getattr(p, name), unit="m")
    check_real("trajectory.delay", p.delay, low=0.0, unit="s")
    check_real("trajectory.ramp_duration", p.ramp_duration, low=0.0, unit="s")
    a = np.asarray(p.amplitudes, dtype=float)
    w = np.asarray(p.frequencies, dtype=float)
    if (
        a.ndim != 1
        or a.shape != w.shape
        or not (np.all(np.isfinite(a)) and np.all(np.isfinite(w)))
    ):
        raise ValueError(
            "trajectory.amplitudes (m) and trajectory.frequencies (rad/s) must "
            f"be finite lists of one length; got {p.amplitudes!r}, "
            f"{p.frequencies!r}"
        )
    if p.kind == "square_pulses":
        period = check_real(
            "trajectory.pulse_period", p.pulse_period, low=0.0, strict=True, unit="s"
        )
        duty = check_real("trajectory.pulse_duty", p.pulse_duty, low=0.0, strict=True)
        edge = check_real("trajectory.pulse_edge", p.pulse_edge, low=0.0, unit="s")
        if duty > 1 or edge > duty * period or duty * period + edge > period + 1e-12:
            raise ValueError(
                "trajectory.pulse_duty must be in (0, 1] and trajectory."
                "pulse_edge (s) must satisfy edge <= duty·period and "
                f"duty·period + edge <= period; got duty={duty}, edge={edge}, "
                f"period={period}"
            )


def _pulse(tau, p):
    t = tau % p.pulse_period
    high = p.pulse_duty * p.pulse_period
    edge = p.pulse_edge
    if t < edge:
        return _smoothstep(t / edge)
    if t < high:
        return 1.0
    if t < high + edge:
        return 1.0 - _smoothstep((t - high) / edge)
    return 0.0


def probe_reference(t, params):
    """The desired probe position ``x_d(t)`` (m).

    Parameters
    ----------
    t : float or array_like
        Time (s).
    params : ProbeTrajectoryParams
        The trajectory.

    Returns
    -------
    float or numpy.ndarray
        ``x_d`` (m), the shape of ``t``.

    Notes
    -----
    With ``τ = t − t_0``, ``s`` the quintic smoothstep ``10u³ − 15u⁴ + 6u⁵``
    on ``u = τ/R`` (``s = 1`` for ``R = 0``, ``τ ≥ 0``) and
    ``S(τ) = Σ a_i sin(ω_i τ)``: ``x_d = x_s`` for ``τ < 0``, and

    .. math::

        x_d = x_s + s(\\tau/R)\\,[x_0 - x_s + S(\\tau)]
        \\quad\\text{(sines)},\\qquad
        x_d = x_s + (x_0 - x_s)\\,p(\\tau) + s(\\tau/R)\\,S(\\tau)
        \\quad\\text{(square pulses)},

    where ``p`` is the periodic pulse: rising ``s(τ'/E)`` on ``[0, E)``, 1
    up to ``D P``, falling ``1 − s((τ' − D P)/E)`` on ``[D P, D P + E)``,
    then 0, with ``τ' = τ mod P``. Both are C² (C¹ at a hard edge ``E = 0``
    excluded). The smoothstep realises §7.5.5's "push the robot smoothly
    inside"; (7.25)'s "square pulses smoothed by low-pass filters" does not
    say which filter, and finite smoothed edges keep the levels exact.
    """
    _check_trajectory(params)
    a = np.asarray(params.amplitudes, dtype=float)
    w = np.asarray(params.frequencies, dtype=float)
    times = np.asarray(t, dtype=float)
    out = np.empty(times.shape)
    for index in np.ndindex(times.shape):
        out[index] = _reference_value(float(times[index]), params, a, w)
    return float(out) if out.ndim == 0 else out


def _reference_value(t, p, a, w):
    tau = t - p.delay
    if tau < 0:
        return p.start_position
    ramp = 1.0 if p.ramp_duration == 0 else _smoothstep(tau / p.ramp_duration)
    sines = float(np.dot(a, np.sin(w * tau))) if a.size else 0.0
    if p.kind == "sines":
        return p.start_position + ramp * (p.bias - p.start_position + sines)
    return (
        p.start_position + (p.bias - p.start_position) * _pulse(tau, p) + ramp * sines
    )


class ProbeReference(LeafSystem):
    """Source of the desired probe position :func:`probe_reference` ``x_d(t)``.

    .. pydrake_system::

        name: ProbeReference
        output_ports:
        - position

    Ports
    -----
    position : output, size 1 (m)
        ``x_d(t)``; depends on time only.

    Parameters
    ----------
    params : ProbeTrajectoryParams
        The trajectory (copied).

    Raises
    ------
    ValueError
        If a trajectory field is out of range.
    """

    def __init__(self, params):
        super().__init__()
        _check_trajectory(params)
        self._params = replace(
            params,
            amplitudes=list(params.amplitudes),
            frequencies=list(params.frequencies),
        )
        self._a = np.asarray(params.amplitudes, dtype=float)
        self._w = np.asarray(params.frequencies, dtype=float)
        self._port = self.DeclareVectorOutputPort(
            "position", 1, self.CalcPosition, prerequisites_of_calc={self.time_ticket()}
        )

    def get_position_output_port(self):
        """Output port ``position`` (m)."""
        return self._port

    def params(self):
        """A copy of the trajectory parameters."""
        return replace(
            self._params,
            amplitudes=list(self._params.amplitudes),
            frequencies=list(self._params.frequencies),
        )

    def CalcPosition(self, context, output):
        """``x_d`` at the context's time."""
        output.SetAtIndex(
            0, _reference_value(context.get_time(), self._params, self._a, self._w)
        )


# --------------------------------------------------------------------------- controller


@dataclass
class ProbeControllerParams:
    """Discrete PID position controller of the probe (our gains; the thesis gives none).

    With the default probe the sampled loop's spectral radius is 0.988 in
    free motion and 0.993 against a 1000 N/m contact stiffness (stable).

    Attributes
    ----------
    proportional_gain : float
        ``kp`` (N/m), ≥ 0.
    integral_gain : float
        ``ki`` (N/(m·s)), ≥ 0.
    derivative_gain : float
        ``kd`` (N·s/m), ≥ 0.
    derivative_cutoff : float
        Cutoff ``ω_d`` (rad/s), > 0, of the derivative's first-order filter
        (the discretisation of
        :class:`~teleop_drake.estimation.contact.FilteredDifference`);
        ``inf`` is the plain backward difference. The default, 2π·100 rad/s,
        keeps the 0.1 mm quantisation of the encoder from kicking the
        probe.
    """

    proportional_gain: float = 2000.0  # N/m
    integral_gain: float = 2.0e4  # N/(m·s)
    derivative_gain: float = 30.0  # N·s/m
    derivative_cutoff: float = 2.0 * math.pi * 100.0  # rad/s


def pid_state_space(params, time_step):
    """The controller's discrete realisation with a held output.

    Parameters
    ----------
    params : ProbeControllerParams
        Gains.
    time_step : float
        ``T`` (s), > 0.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)`` of ``z_{k+1} = A z_k + B w_k``, ``u = C z``, ``D = 0``,
        with input ``w_k = [x_d(t_k), x_m(t_k)]`` and state
        ``z = [e_{k−1}, I_{k−1}, d_{k−1}, u_{k−1}]``.

    Notes
    -----
    With ``e_k = x_d − x_m``, ``α = exp(−ω_d T)`` and ``g = (1 − α)/T``:

    .. math::

        d_k = \\alpha d_{k-1} + g\\,(e_k - e_{k-1}), \\quad
        I_k = I_{k-1} + T e_k, \\quad
        u_k = k_p e_k + k_d d_k + k_i I_k .

    ``u_k`` is a state, held over ``[t_k, t_{k+1})``: the force computed
    from the samples at ``t_k`` acts at once, without direct feedthrough.
    """
    kp = check_real(
        "controller.proportional_gain", params.proportional_gain, low=0.0, unit="N/m"
    )
    ki = check_real(
        "controller.integral_gain", params.integral_gain, low=0.0, unit="N/(m·s)"
    )
    kd = check_real(
        "controller.derivative_gain", params.derivative_gain, low=0.0, unit="N·s/m"
    )
    try:
        cutoff = float(params.derivative_cutoff)
    except (TypeError, ValueError):
        cutoff = math.nan
    if not cutoff > 0:
        raise ValueError(
            "controller.derivative_cutoff must be > 0 (rad/s; inf: no filter); "
            f"got {params.derivative_cutoff!r}"
        )
    T = check_real("time_step", time_step, low=0.0, strict=True, unit="s")
    alpha = 0.0 if math.isinf(cutoff) else math.exp(-cutoff * T)
    g = (1.0 - alpha) / T
    c = np.array([[1.0, -1.0]])
    A = np.array(
        [
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [-g, 0.0, alpha, 0.0],
            [-kd * g, ki, kd * alpha, 0.0],
        ]
    )
    B = np.vstack([c, T * c, g * c, (kp + kd * g + ki * T) * c])
    C = np.array([[0.0, 0.0, 0.0, 1.0]])
    return A, B, C, np.zeros((1, 2))


# ----------------------------------------------------------------- environment


@dataclass
class ContactEnvironmentConfig:
    """The contact material (all ``wall_position`` must be 0: the surface is ``x = 0``).

    Attributes
    ----------
    kind : str
        ``"hunt_crossley"`` (7.26), ``"kelvin_voigt"`` (7.16), ``"switching"``
        (§7.6.5: ``hunt_crossley`` and ``alternate`` in turn) or
        ``"deflating_kelvin_voigt"`` (§7.4.5's bubble wrap: ``kelvin_voigt``
        with a stiffness decaying in contact).
    hunt_crossley : HuntCrossleyParams
        The HC material (default: the stand-in rubber ball,
        :func:`material_params`).
    kelvin_voigt : KelvinVoigtParams
        The KV material (N/m, N·s/m); our default 300 N/m, 5 N·s/m is of
        the order of the §7.4 sponge (fig. 7.3).
    alternate : HuntCrossleyParams
        The second set of ``"switching"`` (default: the stand-in PVC with a
        hard inclusion).
    first_switch_time : float
        ``"switching"``: the first switch (s), > 0; §7.6.5 enters the first
        phantom at 2 s and moves every 5 s, so 7 s.
    switch_period : float
        ``"switching"``: time between switches (s), > 0; 5 s in §7.6.5.
    final_stiffness : float
        ``"deflating_kelvin_voigt"``: ``K_∞`` (N/m), ≥ 0.
    decay_time_constant : float
        ``"deflating_kelvin_voigt"``: ``τ_d`` (s), > 0.
    no_pulling : bool
        Clamp the law so that it never attracts (default False: as printed).
    """

    kind: str = "hunt_crossley"
    hunt_crossley: HuntCrossleyParams = field(
        default_factory=lambda: material_params("rubber_ball")
    )
    kelvin_voigt: KelvinVoigtParams = field(
        default_factory=lambda: KelvinVoigtParams(
            stiffness=300.0, damping=5.0, wall_position=0.0
        )
    )
    alternate: HuntCrossleyParams = field(
        default_factory=lambda: material_params("pvc_inclusion")
    )
    first_switch_time: float = 7.0  # s
    switch_period: float = 5.0  # s
    final_stiffness: float = 100.0  # N/m
    decay_time_constant: float = 3.0  # s
    no_pulling: bool = False

    @classmethod
    def palpation(cls):
        """§7.6.5: PVC and PVC with a hard inclusion, switching every 5 s from 7 s."""
        return cls(
            kind="switching",
            hunt_crossley=material_params("pvc"),
            alternate=material_params("pvc_inclusion"),
        )

    @classmethod
    def bubble_wrap(cls):
        """§7.4.5: a KV wall, 1000 → 100 N/m, ``τ_d = 3`` s in contact (our values)."""
        return cls(
            kind="deflating_kelvin_voigt",
            kelvin_voigt=KelvinVoigtParams(
                stiffness=1000.0, damping=10.0, wall_position=0.0
            ),
            final_stiffness=100.0,
            decay_time_constant=3.0,
        )


def _add_environment(builder, env, time_step):
    if env.kind not in ENVIRONMENT_KINDS:
        raise ValueError(
            f"environment.kind must be one of {ENVIRONMENT_KINDS}; got {env.kind!r}"
        )
    used = {
        "hunt_crossley": ["hunt_crossley"],
        "kelvin_voigt": ["kelvin_voigt"],
        "switching": ["hunt_crossley", "alternate"],
        "deflating_kelvin_voigt": ["kelvin_voigt"],
    }[env.kind]
    for name in used:
        params = getattr(env, name)
        if float(params.wall_position) != 0.0:
            raise ValueError(
                f"environment.{name}.wall_position must be 0 (the surface is "
                f"x = 0); got {params.wall_position!r}"
            )
    if env.kind == "hunt_crossley":
        system = HuntCrossleyEnvironment(env.hunt_crossley, no_pulling=env.no_pulling)
    elif env.kind == "kelvin_voigt":
        system = KelvinVoigtEnvironment(env.kelvin_voigt, no_pulling=env.no_pulling)
    elif env.kind == "switching":
        system = SwitchingContactEnvironment(
            [env.hunt_crossley, env.alternate],
            env.first_switch_time,
            env.switch_period,
            no_pulling=env.no_pulling,
        )
    else:
        system = DeflatingKelvinVoigtEnvironment(
            env.kelvin_voigt,
            env.final_stiffness,
            env.decay_time_constant,
            time_step,
            no_pulling=env.no_pulling,
        )
    return builder.AddNamedSystem("environment", system)


# --------------------------------------------------------------------------- estimators


@dataclass
class ContactEstimatorConfig:
    """One online estimator of the experiment (default: HC single stage, Set I).

    Attributes
    ----------
    name : str
        Unique, non-empty; the Drake system's name and the key of the results.
    model : str
        ``"hunt_crossley_single_stage"``, ``"hunt_crossley_double_stage"`` or
        ``"kelvin_voigt"``.
    core : str
        ``"ewrls"`` or ``"sprls"`` (HC single stage, KV), ``"bls"``,
        ``"blms"``, ``"blmf"`` (KV only); the double stage uses EWRLS.
    initial_stiffness : float
        ``Kc0`` (N/mⁿ; > 0 for the single stage) or ``K0`` (N/m).
    initial_damping : float
        ``Bc0`` (N·s/m^(n+1)) or ``B0`` (N·s/m).
    initial_exponent : float
        ``n0`` (–); unused by KV.
    forgetting_initial : float
        ``λ0`` in (0, 1].
    forgetting_rate : float
        ``β_λ`` (1/s), ≥ 0, of ``λ = 1 − (1 − λ0) exp(−β_λ t_c)`` with ``t_c``
        the time in contact
        (:func:`~teleop_drake.estimation.hunt_crossley.thesis_forgetting_factor`);
        0 is the constant ``λ0``. §7.6.1: ``λ0 = 0.99``, ``β_λ = 5``.
    initial_covariance : float
        ``p0`` (> 0) of ``P0 = p0 I`` (each stage of the double stage);
        recursive cores only.
    beta : float
        SPRLS ``β`` (§7.6.5: 0.05).
    gamma : float
        SPRLS ``γ`` (§7.6.5: 2.5).
    reset_forgetting_on_perturbation : bool
        SPRLS: restart ``λ`` at ``λ0`` on a perturbation (§7.6.5 does).
    window : int
        Window ``W`` (samples) of BLS, BLMS and BLMF (§7.4.5: 300).
    min_penetration : float
        Penetration gate (m), ≥ 0.
    force_threshold : float
        Force gate (N), ≥ 0.
    outside_contact : str
        ``"hold"`` or ``"reset"``.
    """

    name: str = "hc_single_stage"
    model: str = "hunt_crossley_single_stage"
    core: str = "ewrls"
    initial_stiffness: float = 0.1  # N/m^n (HC) or N/m (KV)
    initial_damping: float = 0.0  # N·s/m^(n+1) (HC) or N·s/m (KV)
    initial_exponent: float = 1.0  # dimensionless
    forgetting_initial: float = 0.99  # λ0
    forgetting_rate: float = 5.0  # 1/s
    initial_covariance: float = 100.0  # units of θ²
    beta: float = 0.05
    gamma: float = 2.5
    reset_forgetting_on_perturbation: bool = False
    window: int = 300  # samples
    min_penetration: float = 0.0  # m
    force_threshold: float = 0.0  # N
    outside_contact: str = "hold"


def default_estimators():
    """The three estimators of §7.6 (figs. 7.19, 7.24, 7.27), Set I initial values.

    Returns
    -------
    list of ContactEstimatorConfig
        ``hc_single_stage`` and ``hc_double_stage`` (``Kc0 = 0.1``, ``Bc0 = 0``,
        ``n0 = 1``) and ``kv`` (``K0 = B0 = 0``), all EWRLS with
        ``λ = 1 − 0.01 exp(−5 t_c)`` and ``P0 = 100 I``.
    """
    return [
        ContactEstimatorConfig(name="hc_single_stage"),
        ContactEstimatorConfig(
            name="hc_double_stage", model="hunt_crossley_double_stage"
        ),
        ContactEstimatorConfig(
            name="kv", model="kelvin_voigt", initial_stiffness=0.0, initial_damping=0.0
        ),
    ]


def _forgetting(cfg, time_step):
    lam0 = check_real(
        f"{cfg.name}.forgetting_initial", cfg.forgetting_initial, low=0.0, strict=True
    )
    if lam0 > 1:
        raise ValueError(f"{cfg.name}.forgetting_initial must be in (0, 1]; got {lam0}")
    rate = check_real(
        f"{cfg.name}.forgetting_rate", cfg.forgetting_rate, low=0.0, unit="1/s"
    )
    if rate == 0 or lam0 == 1:
        return lam0
    return ExponentialForgetting(lam0, rate, time_step)


def make_contact_estimator(config, time_step):
    """Build the numpy estimator described by ``config``.

    Parameters
    ----------
    config : ContactEstimatorConfig
        The estimator.
    time_step : float
        Sample period ``T`` (s), > 0: the forgetting schedule's time base.

    Returns
    -------
    ContactEstimator
        A fresh :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleySingleStage`,
        :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleyDoubleStage`
        or :class:`~teleop_drake.estimation.contact.KelvinVoigtContactEstimator`.

    Raises
    ------
    ValueError
        If a field is out of range or the model does not take the core.
    """
    T = check_real("time_step", time_step, low=0.0, strict=True, unit="s")
    if config.model not in ESTIMATOR_MODELS:
        raise ValueError(
            f"{config.name}.model must be one of {ESTIMATOR_MODELS}; "
            f"got {config.model!r}"
        )
    if config.core not in CORES:
        raise ValueError(
            f"{config.name}.core must be one of {CORES}; got {config.core!r}"
        )
    if config.outside_contact not in OUTSIDE_CONTACT:
        raise ValueError(
            f"{config.name}.outside_contact must be one of {OUTSIDE_CONTACT}; "
            f"got {config.outside_contact!r}"
        )
    gates = {
        "min_penetration": config.min_penetration,
        "force_threshold": config.force_threshold,
        "outside_contact": config.outside_contact,
    }
    p0 = check_real(
        f"{config.name}.initial_covariance",
        config.initial_covariance,
        low=0.0,
        strict=True,
    )
    if config.model == "hunt_crossley_single_stage":
        if config.core not in ("ewrls", "sprls"):
            raise ValueError(
                f"{config.name}.core must be 'ewrls' or 'sprls' for the HC "
                f"single stage; got {config.core!r}"
            )
        return HuntCrossleySingleStage(
            config.initial_stiffness,
            config.initial_damping,
            config.initial_exponent,
            estimator=config.core,
            forgetting_factor=_forgetting(config, T),
            initial_covariance=p0,
            beta=config.beta,
            gamma=config.gamma,
            reset_forgetting_on_perturbation=config.reset_forgetting_on_perturbation,
            **gates,
        )
    if config.model == "hunt_crossley_double_stage":
        if config.core != "ewrls":
            raise ValueError(
                f"{config.name}.core must be 'ewrls' for the HC double stage; "
                f"got {config.core!r}"
            )
        return HuntCrossleyDoubleStage(
            config.initial_stiffness,
            config.initial_damping,
            config.initial_exponent,
            forgetting_factor=_forgetting(config, T),
            initial_covariance=p0,
            exponent_initial_covariance=p0,
            **gates,
        )
    theta0 = np.array(
        [
            check_real(
                f"{config.name}.initial_stiffness", config.initial_stiffness, unit="N/m"
            ),
            check_real(
                f"{config.name}.initial_damping", config.initial_damping, unit="N·s/m"
            ),
        ]
    )
    if config.core == "ewrls":
        core = EWRLS(2, _forgetting(config, T), p0 * np.eye(2), theta0)
    elif config.core == "sprls":
        core = SPRLS(
            2,
            _forgetting(config, T),
            p0 * np.eye(2),
            theta0,
            config.beta,
            config.gamma,
            reset_forgetting_on_perturbation=config.reset_forgetting_on_perturbation,
        )
    else:
        core = {"bls": BLS, "blms": BLMS, "blmf": BLMF}[config.core](
            2, config.window, theta0
        )
    return KelvinVoigtContactEstimator(
        core,
        config.force_threshold,
        config.outside_contact,
        min_penetration=config.min_penetration,
    )


# --------------------------------------------------------------------------- diagram


@dataclass
class ContactProbeConfig:
    """Everything :func:`MakeContactProbeDiagram` needs (SI units).

    Attributes
    ----------
    time_step : float
        ``T`` (s), > 0: controller, sensors and estimators (1 kHz, §7.4.4).
    probe : ManipulatorParams
        The probe's mass (kg) and damping (N·s/m); default the Twin-Pantograph
        slave of eq. (5.24).
    controller : ProbeControllerParams
        PID gains.
    trajectory : ProbeTrajectoryParams
        ``x_d(t)``.
    environment : ContactEnvironmentConfig
        The material.
    position_sensor : SensorParams
        Encoder noise (m) and resolution (m); default §7.4.4's 0.1 mm, no noise.
    force_sensor : SensorParams
        Force noise (N) and resolution (N); default §7.4.4's 0.05 N, no noise.
    velocity_source : str
        The estimators' ``ẋ``: ``"filtered_difference"`` of the measured
        penetration (eq. (7.18)) or the ``"true"`` probe velocity.
    velocity_cutoff : float
        Cutoff (rad/s) of (7.18)'s low-pass, > 0 (inf: none); our default
        2π·50 rad/s (the thesis gives none).
    estimators : list of ContactEstimatorConfig
        Online estimators in the loop (may be empty); default
        :func:`default_estimators`.
    duration : float
        s, > 0: the planned run; sizes the sensors' noise tables.
    seed : int
        Seed of the sensor noise (``numpy.random.SeedSequence(seed)``, one
        child per sensor: position, then force).
    initial_state : list of float
        ``[x (m), v (m/s)]`` of the probe at ``t = 0``; ``None`` (default)
        starts at rest at the trajectory's start.
    """

    time_step: float = 1.0e-3  # s
    probe: ManipulatorParams = field(
        default_factory=lambda: ManipulatorParams(0.29, 0.38)
    )
    controller: ProbeControllerParams = field(default_factory=ProbeControllerParams)
    trajectory: ProbeTrajectoryParams = field(default_factory=ProbeTrajectoryParams)
    environment: ContactEnvironmentConfig = field(
        default_factory=ContactEnvironmentConfig
    )
    position_sensor: SensorParams = field(
        default_factory=lambda: SensorParams(noise_std=0.0, resolution=1.0e-4)
    )
    force_sensor: SensorParams = field(
        default_factory=lambda: SensorParams(noise_std=0.0, resolution=0.05)
    )
    velocity_source: str = "filtered_difference"
    velocity_cutoff: float = 2.0 * math.pi * 50.0  # rad/s
    estimators: list[ContactEstimatorConfig] = field(default_factory=default_estimators)
    duration: float = 10.0  # s
    seed: int = 0
    initial_state: list[float] | None = None  # [m, m/s]


@dataclass
class ContactProbeHandles:
    """Named parts of a contact-probe diagram.

    Attributes
    ----------
    probe : LinearSystem
        State and output ``[x (m), v (m/s)]``; input ``[u, f_env]`` (N).
    controller : LinearSystem
        The PID (:func:`pid_state_space`); output ``u`` (N), held.
    reference : ProbeReference
        ``x_d(t)``.
    environment : LeafSystem
        The material; output ``force`` on the probe (N).
    position_sensor, force_sensor : NoisyQuantizingSampler
        Measured penetration (m) and force on the material (N).
    estimators : dict
        ``name → OnlineEstimator``, in config order.
    probe_log, reference_log, measured_penetration_log : VectorLogSink
        See below.
    contact_force_log, measured_force_log, command_log : VectorLogSink
        Logged every ``T`` at ``t_k``: ``[x, v]``, ``x_d``, ``x_m``, the true
        force on the material ``F = −f_env`` (N), ``F_m`` and ``u`` (the
        last one lags: ``u_{k−1}`` at ``t_k``).
    estimator_logs : dict
        ``name → VectorLogSink`` of the estimator's outputs stacked as
        ``[estimate (n_params), prediction_error, valid, contact,
        velocity_estimate]`` (lagging one sample).
    time_step : float
        ``T`` (s).
    n_samples : int
        Length of the sensors' noise tables.
    config : ContactProbeConfig
        The validated config.

    Notes
    -----
    Follows the :mod:`~teleop_drake.diagrams.simulation` handles protocol;
    :meth:`record` aligns the logs on the samples.
    """

    probe: object
    controller: object
    reference: object
    environment: object
    position_sensor: object
    force_sensor: object
    estimators: dict
    probe_log: object
    reference_log: object
    measured_penetration_log: object
    contact_force_log: object
    measured_force_log: object
    command_log: object
    estimator_logs: dict
    time_step: float
    n_samples: int
    config: ContactProbeConfig

    initialize_context = None
    monitored_signals = (("penetration", 0),)

    def monitored_positions(self, root_context):
        """The probe position ``x`` (m) in the run's ``root_context``."""
        ctx = self.probe.GetMyContextFromRoot(root_context)
        return np.array([ctx.get_continuous_state_vector().GetAtIndex(0)])

    def record(self, root_context, end_time):
        """The logs in ``root_context`` on the samples ``t_k = k T`` up to ``end_time``.

        The samples end earlier if the run stopped.

        Signals: ``reference`` ``x_d(t_k)`` (m), ``penetration`` ``x(t_k)``
        (m) and ``velocity`` ``v(t_k)`` (m/s) of the probe,
        ``measured_penetration`` ``x_m`` (m, what the controller and
        estimators read at ``t_k``), ``force`` the true force on the material
        ``F(t_k) = −f_env`` (N), ``measured_force`` ``F_m`` (N) and
        ``command`` ``u_k`` (N, held over ``[t_k, t_{k+1})``). Extra
        ``estimates``: ``name → OnlineEstimateTrace``.
        """
        ctx = root_context

        def data(logger):
            return logger.FindLog(ctx).data()

        # samples 0 … m−1; the lagging logs need their entry m (published at t_m)
        m = data(self.probe_log).shape[1] - 1
        state = data(self.probe_log)
        estimates = {}
        for name, logger in self.estimator_logs.items():
            d = data(logger)[:, 1 : m + 1]
            p = self.estimators[name].get_estimate_output_port().size()
            estimates[name] = OnlineEstimateTrace(
                params=d[:p].T.copy(),
                prediction_error=d[p].copy(),
                valid=d[p + 1] > 0.5,
                in_contact=d[p + 2] > 0.5,
                velocity=d[p + 3].copy(),
                param_names=self.estimators[name].param_names(),
            )
        return Record(self.probe_log.FindLog(ctx).sample_times()[:m].copy(), {
            "reference": Signal.of(data(self.reference_log)[0, :m].copy(), "m"),
            "penetration": Signal.of(state[0, :m].copy(), "m"),
            "velocity": Signal.of(state[1, :m].copy(), "m/s"),
            "measured_penetration": Signal.of(
                data(self.measured_penetration_log)[0, :m].copy(), "m"),
            "force": Signal.of(data(self.contact_force_log)[0, :m].copy(), "N"),
            "measured_force": Signal.of(data(self.measured_force_log)[0, :m].copy(), "N"),
            "command": Signal.of(data(self.command_log)[0, 1 : m + 1].copy(), "N"),
        }, {"estimates": estimates})


ESTIMATOR_PORTS = (
    "estimate",
    "prediction_error",
    "valid",
    "contact",
    "velocity_estimate",
)


def _check_config(cfg):
    T = check_real("time_step", cfg.time_step, low=0.0, strict=True, unit="s")
    if not isinstance(cfg.probe, ManipulatorParams):
        raise TypeError(
            f"probe must be ManipulatorParams; got {type(cfg.probe).__name__}"
        )
    _check_trajectory(cfg.trajectory)
    pid_state_space(cfg.controller, T)
    if cfg.velocity_source not in VELOCITY_SOURCES:
        raise ValueError(
            f"velocity_source must be one of {VELOCITY_SOURCES}; "
            f"got {cfg.velocity_source!r}"
        )
    try:
        cutoff = float(cfg.velocity_cutoff)
    except (TypeError, ValueError):
        cutoff = math.nan
    if not cutoff > 0:
        raise ValueError(
            f"velocity_cutoff must be > 0 (rad/s; inf: none); "
            f"got {cfg.velocity_cutoff!r}"
        )
    duration = check_real("duration", cfg.duration, low=0.0, strict=True, unit="s")
    if (
        isinstance(cfg.seed, bool)
        or not isinstance(cfg.seed, (int, np.integer))
        or cfg.seed < 0
    ):
        raise ValueError(f"seed must be an integer >= 0; got {cfg.seed!r}")
    names = [e.name for e in cfg.estimators]
    if any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(
        names
    ):
        raise ValueError(f"estimators must have unique non-empty names; got {names}")
    reserved = {
        "probe",
        "controller",
        "controller_inputs",
        "reference",
        "environment",
        "position_sensor",
        "force_sensor",
        "probe_inputs",
        "probe_state_split",
        "force_sign",
    }
    clash = sorted(n for n in names if n in reserved or n.endswith("_outputs"))
    if clash:
        raise ValueError(
            f"estimator names {clash} are reserved system names (or end in "
            "'_outputs', the suffix of their loggers' mux)"
        )
    if cfg.initial_state is None:
        x0 = np.array([cfg.trajectory.start_position, 0.0])
    else:
        x0 = np.asarray(cfg.initial_state, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(
                "initial_state must be [x (m), v (m/s)], finite; "
                f"got {cfg.initial_state!r}"
            )
    return T, duration, x0


def MakeContactProbeDiagram(config):
    """Build the contact-probe experiment of ``config`` (module docstring).

    Parameters
    ----------
    config : ContactProbeConfig
        The experiment.

    Returns
    -------
    (Diagram, ContactProbeHandles)
        Exported outputs: ``probe_state`` ``[x, v]``, ``contact_force`` ``F``
        (N, on the material), ``measured_penetration``, ``measured_force``
        and ``<name>_estimate`` per estimator.

    Raises
    ------
    ValueError
        Invalid parameters (naming the field).
    TypeError
        If ``config.probe`` is not a ``ManipulatorParams``.
    """
    T, duration, x0 = _check_config(config)
    n_samples = math.floor(duration / T + 1e-9) + 2
    position_seed, force_seed = np.random.SeedSequence(int(config.seed)).spawn(2)
    estimators = [(e.name, make_contact_estimator(e, T)) for e in config.estimators]

    b = DiagramBuilder()
    probe_model = MakeSlavePlant(config.probe)
    probe_model.configure_default_state(x0)
    probe = b.AddNamedSystem("probe", probe_model)
    split = b.AddNamedSystem("probe_state_split", Demultiplexer(2))
    environment = _add_environment(b, config.environment, T)
    inputs = b.AddNamedSystem("probe_inputs", Multiplexer([1, 1]))
    sign = b.AddNamedSystem("force_sign", Gain(-1.0, 1))
    reference = b.AddNamedSystem("reference", ProbeReference(config.trajectory))
    A, B, C, D = pid_state_space(config.controller, T)
    pid = LinearSystem(A, B, C, D, time_period=T)
    xd0 = probe_reference(0.0, config.trajectory)
    pid.configure_default_state([xd0 - x0[0], 0.0, 0.0, 0.0])
    controller = b.AddNamedSystem("controller", pid)
    position_sensor = AddNoisyQuantizingSampler(
        b, config.position_sensor, T, n_samples, position_seed, "position_sensor"
    )
    force_sensor = AddNoisyQuantizingSampler(
        b, config.force_sensor, T, n_samples, force_seed, "force_sensor"
    )
    mux_x = b.AddNamedSystem("controller_inputs", Multiplexer([1, 1]))

    b.Connect(probe.get_output_port(), split.get_input_port())
    b.Connect(probe.get_output_port(), environment.get_state_input_port())
    b.Connect(controller.get_output_port(), inputs.get_input_port(0))
    b.Connect(environment.get_force_output_port(), inputs.get_input_port(1))
    b.Connect(inputs.get_output_port(), probe.get_input_port())
    b.Connect(environment.get_force_output_port(), sign.get_input_port())
    b.Connect(split.get_output_port(0), position_sensor.get_u_input_port())
    b.Connect(sign.get_output_port(), force_sensor.get_u_input_port())
    b.Connect(reference.get_position_output_port(), mux_x.get_input_port(0))
    b.Connect(position_sensor.get_y_output_port(), mux_x.get_input_port(1))
    b.Connect(mux_x.get_output_port(), controller.get_input_port())

    online = {}
    estimator_logs = {}
    source = "input" if config.velocity_source == "true" else "filtered_difference"
    for name, estimator in estimators:
        block = b.AddNamedSystem(
            name,
            OnlineEstimator(
                estimator,
                T,
                velocity_source=source,
                velocity_cutoff=config.velocity_cutoff,
            ),
        )
        b.Connect(
            position_sensor.get_y_output_port(), block.get_penetration_input_port()
        )
        b.Connect(force_sensor.get_y_output_port(), block.get_force_input_port())
        if source == "input":
            b.Connect(split.get_output_port(1), block.get_velocity_input_port())
        online[name] = block
        # one logger per estimator, on a (C++) mux of its five outputs
        sizes = [block.GetOutputPort(port).size() for port in ESTIMATOR_PORTS]
        mux = b.AddNamedSystem(f"{name}_outputs", Multiplexer(sizes))
        for i, port in enumerate(ESTIMATOR_PORTS):
            b.Connect(block.GetOutputPort(port), mux.get_input_port(i))
        logger = LogVectorOutput(mux.get_output_port(), b, publish_period=T)
        logger.set_name(f"{name}_log")
        estimator_logs[name] = logger
        b.ExportOutput(block.get_estimate_output_port(), f"{name}_estimate")

    def log(port, name):
        logger = LogVectorOutput(port, b, publish_period=T)
        logger.set_name(name)
        return logger

    probe_log = log(probe.get_output_port(), "probe_log")
    reference_log = log(reference.get_position_output_port(), "reference_log")
    penetration_log = log(
        position_sensor.get_y_output_port(), "measured_penetration_log"
    )
    contact_force_log = log(sign.get_output_port(), "contact_force_log")
    measured_force_log = log(force_sensor.get_y_output_port(), "measured_force_log")
    command_log = log(controller.get_output_port(), "command_log")
    b.ExportOutput(probe.get_output_port(), "probe_state")
    b.ExportOutput(sign.get_output_port(), "contact_force")
    b.ExportOutput(position_sensor.get_y_output_port(), "measured_penetration")
    b.ExportOutput(force_sensor.get_y_output_port(), "measured_force")
    diagram = b.Build()
    diagram.set_name(
        f"contact probe ({config.environment.kind}, {config.trajectory.kind}, "
        f"{len(online)} estimators)"
    )
    handles = ContactProbeHandles(
        probe=probe,
        controller=controller,
        reference=reference,
        environment=environment,
        position_sensor=position_sensor,
        force_sensor=force_sensor,
        estimators=online,
        probe_log=probe_log,
        reference_log=reference_log,
        measured_penetration_log=penetration_log,
        contact_force_log=contact_force_log,
        measured_force_log=measured_force_log,
        command_log=command_log,
        estimator_logs=estimator_logs,
        time_step=T,
        n_samples=n_samples,
        config=config,
    )
    return diagram, handles


# --------------------------------------------------------------------------- simulation


@dataclass
class OnlineEstimateTrace(ContactEstimateRun):
    """One in-loop estimator's record on the samples (a :class:`ContactEstimateRun`).

    Attributes
    ----------
    params : numpy.ndarray
        Shape ``(N, n_params)``: the estimate after sample ``k``.
    prediction_error : numpy.ndarray
        Shape ``(N,)`` (N): a-priori force prediction error of sample ``k``.
    valid : numpy.ndarray
        Shape ``(N,)``, bool.
    in_contact : numpy.ndarray
        Shape ``(N,)``, bool.
    velocity : numpy.ndarray
        Shape ``(N,)`` (m/s): the ``ẋ_k`` the estimator used.
    param_names : tuple
        Names of the ``params`` columns.
    """

    velocity: np.ndarray = None
    param_names: tuple = ()


def simulate_contact(
    config,
    *,
    duration=None,
    seed=None,
    integration_scheme="runge_kutta3",
    substeps=1,
    divergence_limit=1.0,
    check_every=100,
):
    """Build and simulate a contact-probe experiment.

    Parameters
    ----------
    config : ContactProbeConfig
        The experiment.
    duration : float or None
        s (> 0); ``None`` uses ``config.duration``. The run covers the
        samples ``k = 0 … N−1``, ``N = ⌊duration / T⌋``.
    seed : int or None
        Sensor-noise seed; ``None`` uses ``config.seed``.
    integration_scheme : str
        Drake integrator, fixed step ``h = T / substeps``. The default RK3
        takes one step per sample, ~1e-8 relative accuracy at 1 kHz for
        this loop (RK2 is ~300× less accurate for 10–30 % less time).
    substeps : int
        Integrator steps per sample (≥ 1): raise it for very damped or stiff
        materials, where ``|λ| h`` of the contact mode is not small.
    divergence_limit : float
        ``|x|`` (m) beyond which the run is declared unstable and stopped.
    check_every : int
        Samples between divergence checks (≥ 1).

    Returns
    -------
    SimulationResult
        :meth:`ContactProbeHandles.record`'s signals, up to the last logged
        sample if the run diverged: ``status = "unstable"`` when ``|x|`` passed
        ``divergence_limit`` at a check, or when a block refused a non-finite
        signal between checks (the probe state then being non-finite or beyond
        the limit; any other error is raised).
    """
    cfg = replace(
        config,
        duration=config.duration if duration is None else duration,
        seed=config.seed if seed is None else seed,
    )
    diagram, handles = MakeContactProbeDiagram(cfg)
    n = math.floor(float(cfg.duration) / handles.time_step + 1e-9)
    return simulate(diagram, handles, n * handles.time_step, integration_scheme=integration_scheme,
                    substeps=substeps, divergence_limit=divergence_limit, check_every=check_every)
