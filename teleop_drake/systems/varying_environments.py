"""Contact environments whose parameters change during a run (thesis §7.4.5, §7.6.5).

* :class:`SwitchingContactEnvironment`: piecewise-constant parameters that
  cycle through a list of sets at regular times. The §7.6.5 palpation
  experiment alternates every 5 s between a regular PVC phantom and a PVC
  phantom with a hard inclusion.
* :class:`DeflatingKelvinVoigtEnvironment`: a Kelvin–Voigt wall whose
  stiffness decays with the accumulated time in contact, a stand-in for the
  bubble-wrap sheet of §7.4.5 ("an impedance that changes with time after
  compression, due to the deflation of the bubbles").

Both have the ports and the sign convention of
:mod:`teleop_drake.systems.environments`: input ``state = [x, v]``, output
``force`` on the slave (≤ 0 while pushing). Their parameters are discrete
*state*, changed only by discrete update events, so between events the
continuous dynamics see constant coefficients: an integrator step never
mixes two parameter sets, and at the sample instants the force is exactly
the law of the active set.
"""

import math
from dataclasses import fields

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    KelvinVoigtConfig,
    hunt_crossley_force,
    kelvin_voigt_force,
)
from teleop_drake.validation import check_real

__all__ = ["DeflatingKelvinVoigtEnvironment", "SwitchingContactEnvironment"]


def _as_vector(params):
    return np.array([float(getattr(params, f.name)) for f in fields(params)])


class SwitchingContactEnvironment(LeafSystem):
    """A Kelvin–Voigt or Hunt–Crossley wall whose parameter set switches on a schedule.

    .. pydrake_system::

        name: SwitchingContactEnvironment
        input_ports:
        - state
        output_ports:
        - force

    Ports
    -----
    state : input, size 2
        Slave state ``[x (m), v (m/s)]``.
    force : output, size 1 (N)
        Force of the environment on the slave: ``−(Kc δⁿ + Bc δⁿ v)`` (HC,
        (7.26)) or ``−(K δ + B v)`` (KV, (7.16)) for ``δ = x − x_wall > 0``,
        else 0, with the parameters of the active set. Direct feedthrough
        from ``state``; depends on the discrete state (the active set).

    Parameters
    ----------
    parameter_sets : list of HuntCrossleyConfig or list of KelvinVoigtConfig
        Two or more sets of one type, visited in order and cyclically. Each
        set has its own ``wall_position``.
    first_switch_time : float
        ``t_1`` (s), > 0: set 0 is active before it.
    switch_period : float
        Time between switches (s), > 0: set ``j mod m`` is active after the
        ``j``-th switch, at ``t_j = t_1 + (j − 1) · switch_period``.
    no_pulling : bool
        Clamp the force so that it never attracts, as the fixed blocks'
        option (default False: the laws as printed).

    Raises
    ------
    ValueError
        If a set is out of range, there are fewer than two, or a time is not > 0.
    TypeError
        If the sets are not all of one params type.

    Notes
    -----
    The active set's index is a discrete state advanced by a periodic
    discrete update (period ``switch_period``, offset ``first_switch_time``).
    The simulator cuts its steps at those instants, so on
    ``(t_j, t_{j+1})`` the integrator sees set ``j mod m`` only. At
    ``t = t_j`` itself, whatever reads before the update (a periodic log,
    and every discrete update at ``t_j``: samplers, controllers,
    estimators) still sees the old set; it first sees the new set at the
    next sample. The switch is instantaneous: §7.6.5 moves the probe
    laterally between the two phantoms, which this idealises.
    """

    def __init__(
        self, parameter_sets, first_switch_time, switch_period, *, no_pulling=False
    ):
        super().__init__()
        sets = list(parameter_sets)
        if len(sets) < 2:
            raise ValueError(f"parameter_sets must hold >= 2 sets; got {len(sets)}")
        kind = type(sets[0])
        if kind not in (HuntCrossleyConfig, KelvinVoigtConfig) or any(
            type(s) is not kind for s in sets
        ):
            raise TypeError(
                "parameter_sets must be all HuntCrossleyConfig or all KelvinVoigtConfig"
            )
        for s in sets:  # validates each set (ValueError names the field)
            (hunt_crossley_force if kind is HuntCrossleyConfig else kelvin_voigt_force)(
                0.0, 0.0, s
            )
        self._sets = [
            type(s)(**{f.name: getattr(s, f.name) for f in fields(s)}) for s in sets
        ]
        # per set, its parameters as Python floats: CalcForce runs at every
        # derivative evaluation, and float arithmetic is numpy's (IEEE) without
        # the scalar overhead
        self._rows = [tuple(_as_vector(s).tolist()) for s in sets]
        self._hunt_crossley = kind is HuntCrossleyConfig
        self._first = check_real(
            "first_switch_time", first_switch_time, low=0.0, strict=True, unit="s"
        )
        self._period = check_real(
            "switch_period", switch_period, low=0.0, strict=True, unit="s"
        )
        self._no_pulling = bool(no_pulling)
        self._state_port = self.DeclareVectorInputPort("state", 2)
        self._index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=self._first, update=self.Update
        )
        self._force_port = self.DeclareVectorOutputPort(
            "force",
            1,
            self.CalcForce,
            prerequisites_of_calc={
                self.input_port_ticket(self._state_port.get_index()),
                self.discrete_state_ticket(self._index),
            },
        )

    def get_state_input_port(self):
        """Input port ``state`` = ``[x (m), v (m/s)]``."""
        return self._state_port

    def get_force_output_port(self):
        """Output port ``force`` (N): the environment's force on the slave."""
        return self._force_port

    def parameter_sets(self):
        """Copies of the parameter sets (list)."""
        return [
            type(s)(**{f.name: getattr(s, f.name) for f in fields(s)})
            for s in self._sets
        ]

    def active_set(self, time):
        """Index of the set the integrator sees at ``time`` (left-continuous).

        Parameters
        ----------
        time : float
            Simulation time (s).

        Returns
        -------
        int
            ``0`` for ``time ≤ t_1``, else ``j mod m`` with ``j`` the number
            of switches strictly before ``time``.
        """
        if time <= self._first:
            return 0
        switches = math.ceil((time - self._first) / self._period - 1e-12)
        return switches % len(self._sets)

    def GetActiveSet(self, context):
        """Index of the active set stored in ``context`` (int).

        Parameters
        ----------
        context : Context
            This system's context.
        """
        return int(context.get_discrete_state(self._index).GetAtIndex(0))

    def Update(self, context, discrete_state):
        """Switch event: activate the next set."""
        j = int(context.get_discrete_state(self._index).GetAtIndex(0))
        discrete_state.get_mutable_vector(self._index).SetAtIndex(
            0, (j + 1) % len(self._sets)
        )

    def CalcForce(self, context, output):
        """The active set's law at ``[x, v]``, as the fixed environment blocks."""
        x, v = self._state_port.Eval(context).tolist()
        p = self._rows[int(context.get_discrete_state(self._index).GetAtIndex(0))]
        if self._hunt_crossley:
            stiffness, damping, exponent, wall = p
            delta = x - wall
            if delta > 0:
                factor = stiffness + damping * v
                if self._no_pulling and factor < 0:
                    factor = 0.0
                output.SetAtIndex(0, -(delta**exponent) * factor)
                return
        else:
            stiffness, damping, wall = p
            delta = x - wall
            if delta > 0:
                magnitude = stiffness * delta + damping * v
                if self._no_pulling and magnitude < 0:
                    magnitude = 0.0
                output.SetAtIndex(0, -magnitude)
                return
        output.SetAtIndex(0, 0.0)


class DeflatingKelvinVoigtEnvironment(LeafSystem):
    """A Kelvin–Voigt wall whose stiffness decays with the time spent in contact.

    .. pydrake_system::

        name: DeflatingKelvinVoigtEnvironment
        input_ports:
        - state
        output_ports:
        - force

    Ports
    -----
    state : input, size 2
        Slave state ``[x (m), v (m/s)]``.
    force : output, size 1 (N)
        ``−(K_k δ + B v)`` for ``δ = x − x_wall > 0``, else 0, with the
        stiffness ``K_k`` of the current sample period. Direct feedthrough
        from ``state``; depends on the discrete state.

    Parameters
    ----------
    params : KelvinVoigtConfig
        The fresh wall: ``params.stiffness`` is ``K_0`` (N/m), and ``B``
        and ``x_wall`` are constant.
    final_stiffness : float
        ``K_∞`` (N/m), ≥ 0: the stiffness after a long contact.
    time_constant : float
        ``τ_d`` (s), > 0: the decay time in contact.
    time_step : float
        ``T`` (s), > 0: the period at which the contact time is accumulated.
    no_pulling : bool
        Clamp the force so that it never attracts (default False).

    Raises
    ------
    ValueError
        If a parameter is out of range.
    TypeError
        If ``params`` is not a ``KelvinVoigtConfig``.

    Notes
    -----
    A periodic discrete update at ``t_k = k T`` counts the samples in
    contact and sets the stiffness of ``(t_k, t_{k+1}]``:

    .. math::

        \\tau_{k+1} = \\tau_k + T\\,[\\delta(t_k) > 0], \\qquad
        K = K_\\infty + (K_0 - K_\\infty)\\, e^{-\\tau_{k+1}/\\tau_d},

    with ``τ_0 = 0`` and ``K = K_0`` before the first update. The contact
    time never decreases: the bubbles stay deflated after release. The
    thesis gives no law for the bubble wrap; the exponential decay is this
    project's choice, matching "larger at the beginning and subsides later
    on for almost constant contact position" (fig. 7.5).
    """

    def __init__(
        self, params, final_stiffness, time_constant, time_step, *, no_pulling=False
    ):
        super().__init__()
        if not isinstance(params, KelvinVoigtConfig):
            raise TypeError(
                f"params must be KelvinVoigtConfig; got {type(params).__name__}"
            )
        kelvin_voigt_force(0.0, 0.0, params)  # validates
        self._k0 = float(params.stiffness)
        self._damping = float(params.damping)
        self._wall = float(params.wall_position)
        self._k_inf = check_real(
            "final_stiffness", final_stiffness, low=0.0, unit="N/m"
        )
        self._tau = check_real(
            "time_constant", time_constant, low=0.0, strict=True, unit="s"
        )
        self._time_step = check_real(
            "time_step", time_step, low=0.0, strict=True, unit="s"
        )
        self._no_pulling = bool(no_pulling)
        self._state_port = self.DeclareVectorInputPort("state", 2)
        # [contact time τ (s), stiffness K (N/m)]
        self._memory = self.DeclareDiscreteState(BasicVector([0.0, self._k0]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        self._force_port = self.DeclareVectorOutputPort(
            "force",
            1,
            self.CalcForce,
            prerequisites_of_calc={
                self.input_port_ticket(self._state_port.get_index()),
                self.discrete_state_ticket(self._memory),
            },
        )

    def get_state_input_port(self):
        """Input port ``state`` = ``[x (m), v (m/s)]``."""
        return self._state_port

    def get_force_output_port(self):
        """Output port ``force`` (N): the environment's force on the slave."""
        return self._force_port

    def stiffness(self, contact_time):
        """``K(τ) = K_∞ + (K_0 − K_∞) exp(−τ/τ_d)`` (N/m).

        Parameters
        ----------
        contact_time : float or array_like
            Accumulated time in contact ``τ`` (s).

        Returns
        -------
        float or numpy.ndarray
            The stiffness (N/m).
        """
        tau = np.asarray(contact_time, dtype=float)
        k = self._k_inf + (self._k0 - self._k_inf) * np.exp(-tau / self._tau)
        return float(k) if k.ndim == 0 else k

    def GetContactTime(self, context):
        """Accumulated contact time ``τ`` (s) in ``context``.

        Parameters
        ----------
        context : Context
            This system's context.
        """
        return float(context.get_discrete_state(self._memory).GetAtIndex(0))

    def Update(self, context, discrete_state):
        """Periodic update at ``t_k``: accumulate contact time, set the stiffness."""
        tau = context.get_discrete_state(self._memory).GetAtIndex(0)
        if self._state_port.Eval(context)[0] - self._wall > 0:
            tau += self._time_step
        stiffness = self._k_inf + (self._k0 - self._k_inf) * math.exp(-tau / self._tau)
        discrete_state.get_mutable_vector(self._memory).SetFromVector([tau, stiffness])

    def CalcForce(self, context, output):
        """Eq. (7.16) with the current stiffness."""
        x, v = self._state_port.Eval(context).tolist()
        stiffness = context.get_discrete_state(self._memory).GetAtIndex(1)
        delta = x - self._wall
        if delta > 0:
            magnitude = stiffness * delta + self._damping * v
            if self._no_pulling and magnitude < 0:
                magnitude = 0.0
            output.SetAtIndex(0, -magnitude)
        else:
            output.SetAtIndex(0, 0.0)
