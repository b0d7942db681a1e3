r"""Time-domain passivity at one port: the passivity observer (PO) and controller (PC).

The one-port PO and PC of Hannaford & Ryu (2002) as periodic discrete Drake
blocks at the loop rate ``1/T``:

* :class:`PassivityObserver` — the energy that has flowed into an element
  (virtual wall, bilateral controller) from the device at its port;
* :class:`PassivityController` — the PO plus the series (impedance
  causality) or parallel (admittance causality) PC: an adaptive damper that,
  at each sample, dissipates exactly the energy deficit the PO reports;
* :func:`AddPassivityObserver`, :func:`AddPassivityController`.

The sign convention, the recursion, the two accountings (``"sampled"``,
``"zoh_exact"``) and the device damping credit are those of
:mod:`teleop_drake.systems.passivity_energy`, which also holds the settings
(:class:`~teleop_drake.systems.passivity_energy.PassivityObserverConfig`,
:class:`~teleop_drake.systems.passivity_energy.PassivityControllerConfig`)
and the replay of the recursion over recorded samples. The two-port
(teleoperator with delay) blocks are in
:mod:`teleop_drake.systems.two_port_passivity`.

Timing (all passivity blocks)
-----------------------------
The update at ``t_n`` reads the inputs at ``t_n`` before any discrete
update at ``t_n``: a feedthrough wall or controller shows its tick-``n``
output, a held output its tick-``n−1`` value. All state starts at zero, so
``S(0) = 0`` (the element is assumed to hold no energy at ``t = 0``) and
``F2(−1) = 0``. State outputs show tick ``n``'s values from the update at
``t_n`` until the update at ``t_{n+1}``; a periodic ``LogVectorOutput`` at
``t_n`` publishes before the update and records tick ``n−1`` (zero at
``t = 0``). The modified force is *held* — a state output, so the device
sees ``F2(n)`` over ``[t_n, t_{n+1})``: the ZOH with no extra delay and no
direct feedthrough — or, with ``held_output=False``, a feedthrough output
that computes ``F2(n)`` from the inputs at ``t_n`` with the update's
arithmetic (for a discrete device that samples the force itself: behind a
held output it would read the previous sample). The blocks are ``float`` only:
the PC's switching has no useful linearisation.

References
----------
.. [1] B. Hannaford and J.-H. Ryu, "Time-domain passivity control of haptic
   interfaces," IEEE Trans. Robot. Autom., 18(1):1–10, 2002 (PO, series and
   parallel PC).
.. [2] A. Haddadi, PhD thesis, Queen's University, 2011, §2.6.1 and §6.3.
"""

from pydrake.systems.framework import LeafSystem

from teleop_drake.systems.passivity_energy import (
    check_controller_config,
    check_finite,
    check_observer_config,
    interval_energy,
    one_port_step,
)

__all__ = [
    "AddPassivityController",
    "AddPassivityObserver",
    "PassivityBlock",
    "PassivityController",
    "PassivityObserver",
]


class PassivityBlock(LeafSystem):
    """Base of the passivity blocks: the ``force``, ``velocity``, ``position`` inputs.

    Subclassed by :class:`PassivityObserver`, :class:`PassivityController` and
    :class:`~teleop_drake.systems.two_port_passivity.TwoPortPassivityController`.
    """

    def _declare_inputs(self, accounting):
        self._force = self.DeclareVectorInputPort("force", 1)
        self._velocity = self.DeclareVectorInputPort("velocity", 1)
        self._position = None
        if accounting == "zoh_exact":
            self._position = self.DeclareVectorInputPort("position", 1)

    def _local_input_tickets(self):
        ports = [self._force, self._velocity]
        if self._position is not None:
            ports.append(self._position)
        return {self.input_port_ticket(p.get_index()) for p in ports}

    def _sample(self, context):
        """``(F(n), v(n), x(n))`` at the current tick (``x = 0`` if unused)."""
        force = float(self._force.Eval(context)[0])
        velocity = float(self._velocity.Eval(context)[0])
        position = (
            0.0 if self._position is None else float(self._position.Eval(context)[0])
        )
        check_finite(self.get_name(), force, velocity, position)
        return force, velocity, position

    def get_force_input_port(self):
        """Input port ``force`` (N), see the class docstring."""
        return self._force

    def get_velocity_input_port(self):
        """Input port ``velocity`` (m/s), see the class docstring."""
        return self._velocity

    def get_position_input_port(self):
        """Input port ``position`` (m); ``ValueError`` unless ``zoh_exact``."""
        if self._position is None:
            raise ValueError(
                "the position input exists only for accounting='zoh_exact'"
            )
        return self._position


class PassivityObserver(PassivityBlock):
    """Hannaford & Ryu's one-port passivity observer (PO).

    .. pydrake_system::

        name: PassivityObserver
        input_ports:
        - force
        - velocity
        - position (accounting="zoh_exact" only)
        output_ports:
        - observed_energy

    Ports
    -----
    force : input, size 1 (N)
        ``F(n)``: the force the observed element exerts on the device,
        computed at tick ``n`` and applied over ``[t_n, t_{n+1})`` (e.g. a
        feedthrough wall's output, held by a ZOH downstream).
    velocity : input, size 1 (m/s)
        The device velocity ``v(n)``.
    position : input, size 1 (m)
        The device position ``x(n)``; declared only for
        ``accounting="zoh_exact"``.
    observed_energy : output, size 1 (J)
        ``E(n)``, the energy that has flowed into the observed one-port;
        state only.

    Parameters
    ----------
    params : PassivityObserverConfig
        Period, accounting and device damping credit.

    Raises
    ------
    ValueError
        If a setting is out of range (see the params' attributes), or, from
        the simulator, if an input is not finite.

    Notes
    -----
    The recursion of :mod:`teleop_drake.systems.passivity_energy` with
    ``α ≡ 0``: ``E(n) = W(n) =
    S(n) − T F(n) v(n) + b T v(n)²``, i.e. with sampled accounting and
    ``b = 0``, ``E(n) = −T Σ_{k≤n} F(k) v(k)`` (Hannaford & Ryu 2002,
    ``E_obs(n) = ΔT Σ f(k) v(k)`` with ``f = −F``). The PO does not act on
    the loop. State groups: 0 holds ``E``; 1 holds ``[S, x, F]`` of the last
    tick. Timing as in the module docstring.

    References
    ----------
    Hannaford & Ryu (2002); see the module's references.
    """

    def __init__(self, params):
        super().__init__()
        self._time_step, self._accounting, self._damping = check_observer_config(params)
        self._declare_inputs(self._accounting)
        self._energy_index = self.DeclareDiscreteState(1)
        # memory = [S(n), x(n), F(n)]
        self._memory_index = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        self._output = self.DeclareStateOutputPort(
            "observed_energy", self._energy_index
        )

    def get_observed_energy_output_port(self):
        """Output port ``observed_energy`` (J), state only."""
        return self._output

    def Update(self, context, discrete_state):
        """Periodic update at ``t_n``: sample the inputs, advance ``E``."""
        force, velocity, position = self._sample(context)
        settled, position_prev, force_prev = context.get_discrete_state(
            self._memory_index
        ).CopyToVector()
        if self._accounting == "sampled":
            settled = context.get_discrete_state(self._energy_index).GetAtIndex(0)
        else:
            settled += interval_energy(
                self._time_step, self._damping, force_prev, position - position_prev
            )
        energy, _, _ = one_port_step(
            self._time_step, self._damping, 0.0, settled, velocity, force
        )
        discrete_state.get_mutable_vector(self._energy_index).SetAtIndex(0, energy)
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(
            [settled, position, force]
        )


class PassivityController(PassivityBlock):
    """Hannaford & Ryu's one-port passivity observer and controller (PO/PC).

    .. pydrake_system::

        name: PassivityController
        input_ports:
        - force
        - velocity
        - position (accounting="zoh_exact" only)
        output_ports:
        - modified_force (impedance) | modified_velocity (admittance)
        - observed_energy
        - dissipation_coefficient

    Ports
    -----
    force : input, size 1 (N)
        Impedance causality: ``F1(n)``, the element's force on the device
        computed at tick ``n`` (wire a *feedthrough* wall or controller).
        Admittance causality: the measured force ``F(n)`` the element exerts
        on the device.
    velocity : input, size 1 (m/s)
        Impedance: the device velocity ``v(n)``. Admittance: the element's
        velocity output ``v1(n)``.
    position : input, size 1 (m)
        The device position ``x(n)``; declared only for
        ``accounting="zoh_exact"``.
    modified_force : output, size 1 (N)
        Impedance causality: ``F2(n) = F1(n) − α(n) v(n)``, to the device.
    modified_velocity : output, size 1 (m/s)
        Admittance causality: ``v2(n) = v1(n) − β(n) F(n)``.
    observed_energy : output, size 1 (J)
        ``E(n)``, PC dissipation included; state only.
    dissipation_coefficient : output, size 1 (N·s/m or m/(N·s))
        ``α(n)`` (``β(n)``), ≥ 0; state only.

    Parameters
    ----------
    params : PassivityControllerConfig
        Period, causality, accounting, damping credit, cap and output form.

    Raises
    ------
    ValueError
        If a setting is out of range (see the params' attributes), or, from
        the simulator, if an input is not finite.
    TypeError
        If ``held_output`` is not a bool.

    Notes
    -----
    The recursion is that of :mod:`teleop_drake.systems.passivity_energy`.
    The modified output is held
    (state) or feedthrough (``held_output=False``; it then depends on
    ``force``, ``velocity``, ``position`` and the state, and the update at
    ``t_n`` stores the value the output showed at ``t_n``). State groups:
    0 the applied output (``F2`` or ``v2``), 1 ``E``, 2 the coefficient,
    3 ``[S, x]`` of the last tick. A held output breaks every loop through
    the block; with the feedthrough form the consumer must not feed back
    into the inputs without a state in between.

    References
    ----------
    Hannaford & Ryu (2002); see the module's references.
    """

    def __init__(self, params):
        super().__init__()
        (
            self._time_step,
            self._causality,
            self._accounting,
            self._damping,
            self._limit,
            held,
        ) = check_controller_config(params)
        self._declare_inputs(self._accounting)
        self._modified_index = self.DeclareDiscreteState(1)
        self._energy_index = self.DeclareDiscreteState(1)
        self._coefficient_index = self.DeclareDiscreteState(1)
        # memory = [S(n), x(n)]
        self._memory_index = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        name = (
            "modified_force" if self._causality == "impedance" else "modified_velocity"
        )
        if held:
            self._modified = self.DeclareStateOutputPort(name, self._modified_index)
        else:
            self._modified = self.DeclareVectorOutputPort(
                name,
                1,
                self.CalcModified,
                prerequisites_of_calc={self.xd_ticket()} | self._local_input_tickets(),
            )
        self._energy = self.DeclareStateOutputPort(
            "observed_energy", self._energy_index
        )
        self._coefficient = self.DeclareStateOutputPort(
            "dissipation_coefficient", self._coefficient_index
        )

    def get_modified_output_port(self):
        """Output ``modified_force`` (N) or ``modified_velocity`` (m/s)."""
        return self._modified

    def get_observed_energy_output_port(self):
        """Output port ``observed_energy`` (J), state only."""
        return self._energy

    def get_dissipation_coefficient_output_port(self):
        """Output port ``dissipation_coefficient`` (α ≥ 0), state only."""
        return self._coefficient

    def _step(self, context):
        """``(S(n), x(n), E(n), coefficient, modified)`` at the current tick."""
        force, velocity, position = self._sample(context)
        if self._accounting == "sampled":
            settled = context.get_discrete_state(self._energy_index).GetAtIndex(0)
        else:
            settled, position_prev = context.get_discrete_state(
                self._memory_index
            ).CopyToVector()
            settled += interval_energy(
                self._time_step,
                self._damping,
                context.get_discrete_state(self._modified_index).GetAtIndex(0),
                position - position_prev,
            )
        if self._causality == "impedance":
            signal, output = velocity, force
        else:
            signal, output = force, velocity
        energy, coefficient, modified = one_port_step(
            self._time_step, self._damping, self._limit, settled, signal, output
        )
        return settled, position, energy, coefficient, modified

    def CalcModified(self, context, output):
        """Feedthrough output (``held_output=False``): ``F2(n)`` at ``t_n``."""
        output.SetAtIndex(0, self._step(context)[4])

    def Update(self, context, discrete_state):
        """Periodic update at ``t_n``: PO, PC and the applied output."""
        settled, position, energy, coefficient, modified = self._step(context)
        discrete_state.get_mutable_vector(self._modified_index).SetAtIndex(0, modified)
        discrete_state.get_mutable_vector(self._energy_index).SetAtIndex(0, energy)
        discrete_state.get_mutable_vector(self._coefficient_index).SetAtIndex(
            0, coefficient
        )
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(
            [settled, position]
        )


def AddPassivityObserver(builder, params, name="passivity_observer"):
    """Add a :class:`PassivityObserver` to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the block.
    params : PassivityObserverConfig
        Period, accounting and damping credit.
    name : str
        The block's name in the diagram.

    Returns
    -------
    PassivityObserver
        The block added; its inputs are left for the caller to connect.
    """
    return builder.AddNamedSystem(name, PassivityObserver(params))


def AddPassivityController(builder, params, name="passivity_controller"):
    """Add a :class:`PassivityController` to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the block.
    params : PassivityControllerConfig
        Period, causality, accounting, damping credit, cap and output form.
    name : str
        The block's name in the diagram.

    Returns
    -------
    PassivityController
        The block added; its inputs and output are left for the caller.
    """
    return builder.AddNamedSystem(name, PassivityController(params))
