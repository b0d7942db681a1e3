"""The position-controlled probe's own blocks (thesis ch. 7, §7.4.4, §7.5.5).

* :class:`ProbeTrajectoryConfig` and :func:`probe_reference` — the desired
  penetration ``x_d(t)``: a sum of sines about a bias (§7.5.5's three
  sines, §7.6.4's one and two sines) or smooth square pulses (§7.4.4);
  :class:`ProbeReference` is its Drake source block.
* :class:`ProbeControllerConfig` and :func:`pid_state_space` — the discrete
  PID with a held output, realised as a discrete ``LinearSystem`` by
  :func:`~teleop_drake.diagrams.contact_probe.MakeContactProbeDiagram`.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import LeafSystem

from teleop_drake.validation import check_real

__all__ = [
    "TRAJECTORY_KINDS",
    "ProbeControllerConfig",
    "ProbeReference",
    "ProbeTrajectoryConfig",
    "check_trajectory",
    "pid_state_space",
    "probe_reference",
]

TRAJECTORY_KINDS = ("sines", "square_pulses")


@dataclass
class ProbeTrajectoryConfig:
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
        ProbeTrajectoryConfig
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


def check_trajectory(p):
    """Validate a :class:`ProbeTrajectoryConfig`.

    Parameters
    ----------
    p : ProbeTrajectoryConfig

    Raises
    ------
    ValueError
        Naming the field (``trajectory.<field>``) and its accepted range.
    """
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
        pulse_period = check_real(
            "trajectory.pulse_period", p.pulse_period, low=0.0, strict=True, unit="s"
        )
        duty = check_real("trajectory.pulse_duty", p.pulse_duty, low=0.0, strict=True)
        edge = check_real("trajectory.pulse_edge", p.pulse_edge, low=0.0, unit="s")
        if (
            duty > 1
            or edge > duty * pulse_period
            or duty * pulse_period + edge > pulse_period + 1e-12
        ):
            raise ValueError(
                "trajectory.pulse_duty must be in (0, 1] and trajectory."
                "pulse_edge (s) must satisfy edge <= duty·period and "
                f"duty·period + edge <= period; got duty={duty}, edge={edge}, "
                f"pulse_period={pulse_period}"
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
    params : ProbeTrajectoryConfig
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
    check_trajectory(params)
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
    params : ProbeTrajectoryConfig
        The trajectory (copied).

    Raises
    ------
    ValueError
        If a trajectory field is out of range.
    """

    def __init__(self, params):
        super().__init__()
        check_trajectory(params)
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


@dataclass
class ProbeControllerConfig:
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
    params : ProbeControllerConfig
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
