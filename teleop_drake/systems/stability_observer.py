"""Drake blocks of the BIAS stability observer and the adaptive gain schedule (§9.2.1).

* :class:`StabilityObserver` — a periodic discrete update (50–100 Hz) that
  turns an environment estimate and its uncertainty into an impedance box and
  the BIAS margin of every candidate controller gain, through a precomputed
  :class:`~teleop_drake.twoport.observer.BiasMarginEvaluator`;
* :class:`GainScheduler` — the largest candidate gain whose margin clears a
  threshold (:class:`~teleop_drake.twoport.observer.GainSchedule`: hysteresis,
  rate limit, immediate lowering);
* :class:`ScheduledMasterController` — the master side of a four-channel law
  whose blocks scale with a gain read from a ``gain`` input port, i.e. how a
  controller consumes the scheduled gain: the §4.6 position–position law
  ``Cm = 29.4 √Kc + 630 Kc / s`` (:class:`ScheduledPositionPositionConfig`)
  or the §3.7.2 force–position law with the reflected force scaled by ``Kf``
  (:class:`ScheduledForcePositionConfig`).

Typical wiring (the estimators of ch. 4 and ch. 7 upstream)::

    estimator ──[K, B], [σK, σB]──► StabilityObserver ──margin──► GainScheduler
    OperatorDampingEstimator ──P──┘                                  │ gain
    [xh, Fh, xe(t-Td), Fe(t-Td)] ──► ScheduledMasterController ──► um

All outputs are discrete state (no direct feedthrough), so the blocks can
close loops with the teleoperation diagram without algebraic loops. At
equal periods and offsets each block reads the previous block's value from
the preceding update (Drake's discrete-update semantics), a lag of one
observer period from estimate to gain.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §3.6 (region γe), §4.4,
(4.4)–(4.6), §4.6 ((4.13), the gain ``Kc`` versus ``P``), §7.5.1 ((7.26)),
§9.2.1–9.2.2.
"""

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from scipy.signal import cont2discrete

from teleop_drake.systems.controllers import (
    controller_state_space,
    filtered_architecture,
)
from teleop_drake.twoport.bias import ImpedanceBox
from teleop_drake.twoport.fourchannel import (
    TransferFunction,
    force_position,
    position_position,
)
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    GainSchedule,
    box_from_estimate,
    box_from_hunt_crossley,
)
from teleop_drake.twoport.sampled_loop import check_discretisation

__all__ = [
    "ENVIRONMENT_MODELS",
    "GainScheduler",
    "GainSchedulerConfig",
    "ScheduledForcePositionConfig",
    "ScheduledMasterController",
    "ScheduledPositionPositionConfig",
    "StabilityObserver",
    "StabilityObserverConfig",
]

ENVIRONMENT_MODELS = ("kelvin_voigt", "hunt_crossley")
"""Environment models of :class:`StabilityObserver`: (7.16) and (7.26)."""

_ESTIMATE_SIZE = {"kelvin_voigt": 2, "hunt_crossley": 3}


def _check_period(name, value):
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite period > 0 s; got {value!r}")
    return v


def _optional(port, context, size):
    """The port's value, or zeros if it is not connected (optional input)."""
    return port.Eval(context) if port.HasValue(context) else np.zeros(size)


@dataclass
class StabilityObserverConfig:
    """Settings of :class:`StabilityObserver` (the thesis gives none; project choices).

    Attributes
    ----------
    time_step : float
        Update period (s), > 0; 0.01 s is 100 Hz, ten 1 kHz control samples.
    n_sigma : float
        Half-width of the impedance box in standard deviations, ≥ 0: 3 covers
        ±3σ of each parameter.
    environment_model : str
        ``"kelvin_voigt"`` (estimate ``[K, B]``, (7.16)) or ``"hunt_crossley"``
        (estimate ``[Kc, Bc, n]``, (7.26), linearised at the measured
        penetration and velocity).
    mass : (float, float)
        Environment mass range of the box (kg); ``(0, 0)``: damper–spring.
    """

    time_step: float = 0.01  # s
    n_sigma: float = 3.0  # standard deviations
    environment_model: str = "kelvin_voigt"
    mass: tuple = (0.0, 0.0)  # kg


class StabilityObserver(LeafSystem):
    """Real-time BIAS margins of every candidate gain from an environment estimate.

    .. pydrake_system::

        name: StabilityObserver
        input_ports:
        - environment_estimate
        - estimate_uncertainty
        - penetration
        - velocity
        - operator_damping
        output_ports:
        - margin

    Ports
    -----
    environment_estimate : input
        ``[K (N/m), B (N·s/m)]`` (Kelvin–Voigt) or ``[Kc (N/mⁿ),
        Bc (N·s/mⁿ⁺¹), n]`` (Hunt–Crossley), e.g. an online estimator's
        parameter vector (ch. 7).
    estimate_uncertainty : input, optional
        Standard deviations of the estimate, same size and units, ≥ 0;
        unconnected: 0 (the box is the estimate itself).
    penetration : input, size 1 (m), Hunt–Crossley only
        ``δ`` (> 0 in contact).
    velocity : input, size 1 (m/s), Hunt–Crossley only
        Penetration rate ``δ̇``.
    operator_damping : input, size 1 (N·s/m), optional
        Minimum operator damping ``P`` ≥ 0 (e.g. the
        :class:`~teleop_drake.systems.OperatorDampingEstimator` output);
        unconnected: 0, the plain BIAS margin (operator released; by
        Theorem 6 the stable set only grows with ``P``).
    margin : output, size n_gain (dimensionless)
        ``evaluator.margin(box, P)``: ``min_ω γe`` per candidate gain
        (:mod:`teleop_drake.twoport.observer`), depends on state only.

    Parameters
    ----------
    evaluator : BiasMarginEvaluator
        The candidate networks, precomputed.
    params : StabilityObserverConfig
        Period, box width, environment model, mass range.

    Raises
    ------
    ValueError
        If a setting is out of range. During a simulation the update raises
        ``ValueError`` (naming the quantity) on a non-finite estimate, a
        negative standard deviation or operator damping, or ``n ≤ 0``.

    Notes
    -----
    At each update ``t_k = k · time_step`` (and at initialization, so the
    output is a computed margin from ``t = 0`` on) the inputs at ``t_k`` give
    the box

    * Kelvin–Voigt: :func:`~teleop_drake.twoport.observer.box_from_estimate`,
      ``[K ± nσ_K] × [B ± nσ_B]`` clipped at 0, times ``mass``;
    * Hunt–Crossley:
      :func:`~teleop_drake.twoport.observer.box_from_hunt_crossley`, the exact
      range of the local stiffness ``n Kc δ^(n−1) + n Bc δ^(n−1) δ̇`` and
      damping ``Bc δⁿ`` over ``[Kc ± nσ] × [Bc ± nσ] × [n ± nσ]``;

    and the state becomes ``m_k = evaluator.margin(box_k, P_k)``; the output
    holds ``m_k`` on ``(t_k, t_{k+1}]``. The default state (before
    initialization) is ``-inf``: "not observed", which a
    :class:`GainScheduler` treats as unsafe.
    """

    def __init__(self, evaluator, params):
        super().__init__()
        if not isinstance(evaluator, BiasMarginEvaluator):
            raise TypeError(
                f"evaluator must be a BiasMarginEvaluator; got "
                f"{type(evaluator).__name__}"
            )
        if params.environment_model not in ENVIRONMENT_MODELS:
            raise ValueError(
                f"environment_model must be one of {ENVIRONMENT_MODELS}; "
                f"got {params.environment_model!r}"
            )
        self._period = _check_period("time_step", params.time_step)
        n_sigma = float(params.n_sigma)
        if not (np.isfinite(n_sigma) and n_sigma >= 0):
            raise ValueError(f"n_sigma must be finite and ≥ 0; got {params.n_sigma!r}")
        self._evaluator = evaluator
        self._n_sigma = n_sigma
        self._mass = ImpedanceBox(mass=params.mass).mass  # validated (kg)
        self._model = params.environment_model
        size = _ESTIMATE_SIZE[self._model]
        self._size = size
        self._estimate = self.DeclareVectorInputPort("environment_estimate", size)
        self._uncertainty = self.DeclareVectorInputPort("estimate_uncertainty", size)
        if self._model == "hunt_crossley":
            self._penetration = self.DeclareVectorInputPort("penetration", 1)
            self._velocity = self.DeclareVectorInputPort("velocity", 1)
        else:
            self._penetration = self._velocity = None
        self._operator_damping = self.DeclareVectorInputPort("operator_damping", 1)
        self._margin_index = self.DeclareDiscreteState(
            BasicVector(np.full(evaluator.n_gain, -np.inf))
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self.Update
        )
        self.DeclareInitializationDiscreteUpdateEvent(update=self.Update)
        self._margin = self.DeclareStateOutputPort("margin", self._margin_index)

    def get_environment_estimate_input_port(self):
        """Input ``environment_estimate``: ``[K, B]`` or ``[Kc, Bc, n]``."""
        return self._estimate

    def get_estimate_uncertainty_input_port(self):
        """Input ``estimate_uncertainty`` (optional): standard deviations."""
        return self._uncertainty

    def get_penetration_input_port(self):
        """Input ``penetration`` (m); Hunt–Crossley model only."""
        if self._penetration is None:
            raise RuntimeError(
                "the penetration port exists for environment_model 'hunt_crossley' only"
            )
        return self._penetration

    def get_velocity_input_port(self):
        """Input ``velocity`` (m/s); Hunt–Crossley model only."""
        if self._velocity is None:
            raise RuntimeError(
                "the velocity port exists for environment_model 'hunt_crossley' only"
            )
        return self._velocity

    def get_operator_damping_input_port(self):
        """Input ``operator_damping`` (N·s/m, optional: 0 if unconnected)."""
        return self._operator_damping

    def get_margin_output_port(self):
        """Output ``margin``, one per candidate gain (state only)."""
        return self._margin

    def evaluator(self):
        """The :class:`~teleop_drake.twoport.observer.BiasMarginEvaluator` in use."""
        return self._evaluator

    def impedance_box(self, context):
        """The impedance box the inputs in ``context`` describe (Notes of the class).

        Parameters
        ----------
        context : Context
            This system's context.

        Returns
        -------
        ImpedanceBox
        """
        est = self._estimate.Eval(context)
        sig = _optional(self._uncertainty, context, self._size)
        if self._model == "kelvin_voigt":
            return box_from_estimate(
                est[0], est[1], sig[0], sig[1], self._n_sigma, self._mass
            )
        return box_from_hunt_crossley(
            est[0],
            est[1],
            est[2],
            self._penetration.Eval(context)[0],
            self._velocity.Eval(context)[0],
            sig[0],
            sig[1],
            sig[2],
            self._n_sigma,
            self._mass,
        )

    def Update(self, context, discrete_state):
        """Sample the inputs, set the margins (Notes of the class)."""
        damping = _optional(self._operator_damping, context, 1)[0]
        margins = self._evaluator.margin(self.impedance_box(context), damping)
        discrete_state.get_mutable_vector(self._margin_index).SetFromVector(margins)


@dataclass
class GainSchedulerConfig:
    """Settings of :class:`GainScheduler` (project choices; the thesis gives none).

    Attributes
    ----------
    threshold : float
        Margin threshold (dimensionless γe units), finite; 0 is the BIAS
        boundary of (3.15) (see :mod:`teleop_drake.twoport.observer` for why
        the threshold is 0 on bands that reach ω → 0 with stiff boxes).
    hysteresis : float
        Extra margin needed to raise the gain, ≥ 0.
    max_rate : float
        Largest rise of the gain per second (gain units/s), > 0 (``inf``: no
        limit); 10/s sweeps the §4.6 range 1 ≤ Kc ≤ 39.68 in about 4 s.
        Lowering is immediate.
    time_step : float
        Update period (s), > 0.
    initial_gain : float
        Gain before the first update, inside the candidate range; 1 is the
        nominal ``Kc`` of §4.6 (``Cm = 29.4 + 630/s``).
    """

    threshold: float = 0.0  # dimensionless
    hysteresis: float = 0.0  # dimensionless
    max_rate: float = 10.0  # gain units / s
    time_step: float = 0.01  # s
    initial_gain: float = 1.0  # gain units


class GainScheduler(LeafSystem):
    """Largest candidate gain whose BIAS margin clears a threshold.

    .. pydrake_system::

        name: GainScheduler
        input_ports:
        - margin
        output_ports:
        - gain
        - current_margin

    Ports
    -----
    margin : input, size n_gain (dimensionless)
        Margin of every candidate gain (a :class:`StabilityObserver` output).
    gain : output, size 1 (gain units)
        The scheduled gain ``g_k``, state only.
    current_margin : output, size 1 (dimensionless)
        ``M(g_k)`` with the margins read at ``t_k`` (the margin of the gain
        in use, for logging), state only.

    Parameters
    ----------
    gains : array_like, shape (n_gain,)
        Candidate gains, finite, strictly increasing (the evaluator's
        ``gains``).
    params : GainSchedulerConfig
        Threshold, hysteresis, rate limit, period, initial gain.

    Notes
    -----
    At ``t_k = k · time_step`` the update reads the margins ``m_k`` and sets
    ``g_k = GainSchedule.step(g_{k-1}, m_k)``
    (:class:`~teleop_drake.twoport.observer.GainSchedule`: lower at once to
    the largest safe candidate when ``M(g_{k-1}) < threshold``; otherwise rise
    by at most ``max_rate · time_step`` through candidates whose margins are
    all ``≥ threshold + hysteresis``; else hold). The state starts at
    ``g_{-1} = initial_gain`` and ``M = -inf`` (none read yet); the output
    holds ``g_k`` on ``(t_k, t_{k+1}]``.
    """

    def __init__(self, gains, params):
        super().__init__()
        self._core = GainSchedule(
            gains,
            params.threshold,
            params.hysteresis,
            params.max_rate,
            params.time_step,
        )
        g0 = float(params.initial_gain)
        lo, hi = self._core.gains[0], self._core.gains[-1]
        if not lo <= g0 <= hi:
            raise ValueError(
                f"initial_gain must lie in the candidate range "
                f"[{lo:g}, {hi:g}]; got {params.initial_gain!r}"
            )
        n = self._core.gains.size
        self._margin_in = self.DeclareVectorInputPort("margin", n)
        self._gain_index = self.DeclareDiscreteState(BasicVector([g0]))
        self._current_index = self.DeclareDiscreteState(BasicVector([-np.inf]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=float(params.time_step), offset_sec=0.0, update=self.Update
        )
        self._gain_out = self.DeclareStateOutputPort("gain", self._gain_index)
        self._current_out = self.DeclareStateOutputPort(
            "current_margin", self._current_index
        )

    def get_margin_input_port(self):
        """Input ``margin``, one per candidate gain."""
        return self._margin_in

    def get_gain_output_port(self):
        """Output ``gain`` (state only)."""
        return self._gain_out

    def get_current_margin_output_port(self):
        """Output ``current_margin``: the margin of the gain in use (state only)."""
        return self._current_out

    def schedule(self):
        """The :class:`~teleop_drake.twoport.observer.GainSchedule` core."""
        return self._core

    def Update(self, context, discrete_state):
        """One scheduling step (Notes of the class)."""
        margins = self._margin_in.Eval(context)
        gain = context.get_discrete_state(self._gain_index).GetAtIndex(0)
        new = self._core.step(gain, margins)
        discrete_state.get_mutable_vector(self._gain_index).SetAtIndex(0, new)
        discrete_state.get_mutable_vector(self._current_index).SetAtIndex(
            0, self._core.margin_at(new, margins)
        )


def _check_law(law):
    """Validate the settings every scheduled law shares; return ``(τ, T)``."""
    tau = float(law.filter_tau)
    if not (np.isfinite(tau) and tau > 0):
        raise ValueError(
            f"filter_tau must be a finite time constant > 0 s; got {law.filter_tau!r}"
        )
    time_step = _check_period("time_step", law.time_step)
    check_discretisation(law.discretisation)
    return tau, time_step


def _check_nonnegative(law, names):
    for name in names:
        v = float(getattr(law, name))
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and ≥ 0; got {v!r}")


def _check_gain(gain, what):
    k = float(gain)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"gain must be finite and > 0 ({what}); got {gain!r}")
    return k


@dataclass
class ScheduledPositionPositionConfig:
    """The §4.6 position–position law with the master PD scaled by a gain ``Kc``.

    ``Cm(Kc) = kd √Kc + kp Kc / s`` (fixed master damping ratio), ``Cs``
    fixed, ``C1 = Cs``, ``C4 = -Cm``, no force channels; every derivative
    filtered by ``1/(τ s + 1)`` (§5.5.1).

    Attributes
    ----------
    master_mass, slave_mass : float
        kg; ``Zm = 0.7 s``, ``Zs = 0.5 s`` (§4.5.1).
    master_kd, master_kp : float
        Nominal master PD at ``Kc = 1`` (N·s/m, N/m): ``29.4 + 630/s``.
    slave_kd, slave_kp : float
        Slave PD (N·s/m, N/m): ``1300 + 25000/s`` (§4.5.1; §4.6 prints 300
        N·s/m, inconsistent with its own P = 0.1 at Kc = 1, see the ch4 claims).
    filter_tau : float
        Derivative filter time constant (s), > 0.
    time_step : float
        Controller period (s), > 0; 1 kHz.
    discretisation : str
        ``scipy.signal.cont2discrete`` method, as
        :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.
    """

    master_mass: float = 0.7  # kg
    slave_mass: float = 0.5  # kg
    master_kd: float = 29.4  # N·s/m
    master_kp: float = 630.0  # N/m
    slave_kd: float = 1300.0  # N·s/m
    slave_kp: float = 25000.0  # N/m
    filter_tau: float = 2e-3  # s
    time_step: float = 1e-3  # s
    discretisation: str = "bilinear"

    gain_name = "Kc"
    """Symbol of the scheduled gain (labels)."""

    def _base(self, cm):
        T = TransferFunction
        return position_position(
            T.mass_damper(self.master_mass),
            T.mass_damper(self.slave_mass),
            cm,
            T.pd(self.slave_kd, self.slave_kp),
        )

    def architecture(self, gain):
        """The filtered law at gain ``Kc`` (> 0): both domains' description.

        ``four_channel_network(omega, params.architecture(k))`` is the network
        a :class:`~teleop_drake.twoport.observer.BiasMarginEvaluator` needs
        at candidate ``k``; :class:`ScheduledMasterController` realises its
        master side with ``Kc`` from a port, and
        ``MakeFourChannelController(params.architecture(k), "slave", ...)``
        its (gain-independent) slave side.

        Parameters
        ----------
        gain : float
            ``Kc`` (dimensionless), finite and > 0.

        Returns
        -------
        FourChannel
        """
        k = _check_gain(gain, "Kc of §4.6")
        arch = self._base(
            TransferFunction.pd(self.master_kd * np.sqrt(k), self.master_kp * k)
        )
        return filtered_architecture(arch, self.filter_tau)

    def master_parts(self):
        """The master side as ``[(FourChannel, exponent), ...]``: ``Σ Kc^p · part``.

        ``Cm(Kc) s/(τ s + 1) = √Kc · kd s/(τ s + 1) + Kc · kp/(τ s + 1)``: the
        damping part with exponent 1/2, the stiffness part with exponent 1
        (both on ``xh − xe(t−Td)``, ``C4 = −Cm``), each already filtered.

        Returns
        -------
        list of (FourChannel, float)
        """
        _check_law(self)
        _check_nonnegative(self, ("master_kd", "master_kp"))
        lag = TransferFunction([1.0], [self.filter_tau, 1.0])
        return [
            (self._base(TransferFunction.constant(self.master_kd) * lag), 0.5),
            (self._base(TransferFunction([self.master_kp], [1.0, 0.0]) * lag), 1.0),
        ]


@dataclass
class ScheduledForcePositionConfig:
    """The force–position law of §3.7.2 with the force feedback scaled by a gain ``Kf``.

    ``C1 = Cs`` (the slave tracks the delayed master position), ``C2 = Kf``
    (the delayed environment force reflected to the master, scaled),
    ``C3 = C4 = C5 = C6 = 0``, a local master PD ``Cm`` for damping; every
    derivative filtered by ``1/(τ s + 1)`` and the reflected force by
    ``1/(τf s + 1)`` (§5.5.1). ``Kf = 1`` is the ideal force reflection:
    in steady contact the operator holds ``Fh = Kf Fe``.

    Attributes
    ----------
    master_mass, slave_mass : float
        kg; ``Zm = mm s``, ``Zs = ms s``.
    master_kd, master_kp : float
        Local master PD ``Cm = kd + kp/s`` (N·s/m, N/m), ≥ 0.
    slave_kd, slave_kp : float
        Slave PD ``Cs`` (N·s/m, N/m), ≥ 0.
    filter_tau : float
        Derivative filter time constant (s), > 0.
    force_filter_tau : float
        Reflected-force low-pass time constant (s), ≥ 0 (0: none).
    time_step : float
        Controller period (s), > 0.
    discretisation : str
        ``scipy.signal.cont2discrete`` method, as
        :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.
    """

    master_mass: float = 0.7  # kg
    slave_mass: float = 0.5  # kg
    master_kd: float = 5.0  # N·s/m
    master_kp: float = 0.0  # N/m
    slave_kd: float = 40.0  # N·s/m
    slave_kp: float = 5000.0  # N/m
    filter_tau: float = 2e-3  # s
    force_filter_tau: float = 2e-3  # s
    time_step: float = 1e-3  # s
    discretisation: str = "bilinear"

    gain_name = "Kf"
    """Symbol of the scheduled gain (labels)."""

    def _full(self):
        _check_law(self)
        _check_nonnegative(
            self, ("master_kd", "master_kp", "slave_kd", "slave_kp", "force_filter_tau")
        )
        T = TransferFunction
        arch = force_position(
            T.mass_damper(self.master_mass),
            T.mass_damper(self.slave_mass),
            T.pd(self.master_kd, self.master_kp),
            T.pd(self.slave_kd, self.slave_kp),
        )
        return filtered_architecture(arch, self.filter_tau, self.force_filter_tau)

    def architecture(self, gain):
        """The filtered law at gain ``Kf`` (> 0): ``C2 = Kf/(τf s + 1)``.

        Parameters
        ----------
        gain : float
            ``Kf`` (dimensionless), finite and > 0.

        Returns
        -------
        FourChannel
        """
        k = _check_gain(gain, "Kf, the force-feedback gain")
        arch = self._full()
        return replace(arch, c2=arch.c2 * k)

    def master_parts(self):
        """The master side as ``[(FourChannel, exponent), ...]``: ``Cm`` fixed, ``Kf C2``.

        Returns
        -------
        list of (FourChannel, float)
            The local PD (exponent 0) and the reflected force (exponent 1).
        """
        arch = self._full()
        return [(replace(arch, c2=_ZERO_TF), 0.0), (replace(arch, cm=_ZERO_TF), 1.0)]


_ZERO_TF = TransferFunction.constant(0.0)


class ScheduledMasterController(LeafSystem):
    """Master side of a four-channel law whose blocks scale with a scheduled gain.

    .. pydrake_system::

        name: ScheduledMasterController
        input_ports:
        - measurements
        - gain
        output_ports:
        - force

    Ports
    -----
    measurements : input, size 4
        ``[xh (m), Fh (N), xe(t-Td) (m), Fe(t-Td) (N)]``, the master input of
        :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.
    gain : input, size 1
        The scheduled gain ``g`` (> 0), e.g. a :class:`GainScheduler` output.
    force : output, size 1 (N)
        The master command ``um``, held over each period (state only).

    Parameters
    ----------
    law : ScheduledPositionPositionConfig or ScheduledForcePositionConfig
        Anything with ``master_parts()`` (a list of ``(FourChannel,
        exponent)``), ``time_step`` (s) and ``discretisation``.

    Notes
    -----
    With parts ``(A_i, p_i)``, the master command of eq. (2.22) is
    ``um = Σ_i g^{p_i} u_i`` with ``u_i`` the master-side output of part
    ``A_i`` (``-Cm Vh + C6 Fh - C4 Ve(t-Td) - C2 Fe(t-Td)``). Each part is
    realised by :func:`~teleop_drake.systems.controllers.controller_state_space`
    and discretised with ``cont2discrete`` to ``(Ad_i, Bd_i, Cd_i, Dd_i)``;
    at ``t_k``, with the measurements ``y_k`` and the gain ``g_k`` sampled at
    ``t_k``,

    .. math::

        x_{i,k+1} = A_{d,i} x_{i,k} + B_{d,i} y_k , \\qquad
        u_{k+1} = \\sum_i g_k^{p_i} \\left(C_{d,i} x_{i,k} + D_{d,i} y_k\\right),

    and the output is ``u`` (``u_{k+1}`` on ``(t_k, t_{k+1}]``, 0 before the
    first update), the sampled-output convention of
    :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.
    For a constant gain this is that block for ``law.architecture(g)`` (the
    discretisations are linear in the transfer function). The gain multiplies
    the parts' *outputs*, so a gain change takes effect in the next command
    without a transient in the filter states.
    """

    def __init__(self, law):
        super().__init__()
        parts = law.master_parts()
        self._period = _check_period("time_step", law.time_step)
        check_discretisation(law.discretisation)
        self._gain_label = f"{law.gain_name}"
        self._parts = []
        for arch, exponent in parts:
            p = float(exponent)
            if not (np.isfinite(p) and p >= 0):
                raise ValueError(
                    f"part exponents must be finite and ≥ 0; got {exponent!r}"
                )
            a, b, c, d = controller_state_space(arch, "master")
            if a.shape[0]:
                a, b, c, d, _ = cont2discrete(
                    (a, b, c, d), self._period, method=law.discretisation
                )
            self._parts.append((a, b, c[0], d[0], p))
        n = sum(part[0].shape[0] for part in self._parts)
        self._measurements = self.DeclareVectorInputPort("measurements", 4)
        self._gain = self.DeclareVectorInputPort("gain", 1)
        self._filter_index = self.DeclareDiscreteState(max(n, 1))
        self._force_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self.Update
        )
        self._force = self.DeclareStateOutputPort("force", self._force_index)

    def get_measurements_input_port(self):
        """Input ``measurements``: ``[xh, Fh, xe(t-Td), Fe(t-Td)]`` (m, N)."""
        return self._measurements

    def get_gain_input_port(self):
        """Input ``gain`` (> 0)."""
        return self._gain

    def get_force_output_port(self):
        """Output ``force``: the master command ``um`` (N), state only."""
        return self._force

    def Update(self, context, discrete_state):
        """Sample the inputs, advance the filters, compute the next command."""
        y = self._measurements.Eval(context)
        g = _check_gain(self._gain.Eval(context)[0], self._gain_label)
        x = context.get_discrete_state(self._filter_index).CopyToVector()
        x_next = np.zeros_like(x)
        u, i = 0.0, 0
        for a, b, c, d, p in self._parts:
            m = a.shape[0]
            xi = x[i : i + m]
            u += g**p * (c @ xi + d @ y)
            x_next[i : i + m] = a @ xi + b @ y
            i += m
        discrete_state.get_mutable_vector(self._filter_index).SetFromVector(x_next)
        discrete_state.get_mutable_vector(self._force_index).SetAtIndex(0, u)
