r"""Time-domain passivity of a delayed teleoperator: the time-delay power network (TDPN).

One port of the TDPN PO/PC of Ryu, Artigas & Preusche (2010) for a
teleoperator with communication delay, as a periodic discrete Drake block
(:class:`TwoPortPassivityController`): each port counts its input and output
energy separately, sends its input energy to the other side with its data,
and its PC keeps the energy it lets out below the energy that has entered at
the other side and arrived through the delay.
:func:`AddTwoPortPassivityControl` adds both ports and the energy channels.

Why the TDPN for the delayed two-port: Ryu, Kwon & Hannaford's two-port PO
(2004) sums the power of *both* ports at each tick, which no site can do
in real time when the ports are ``N`` samples apart; the TDPN replaces the
sum by two local inequalities between delayed, separately counted energies.

The sign convention, the accountings, the damping credit and the timing are
those of the one-port blocks (:mod:`teleop_drake.systems.passivity_energy`,
:mod:`teleop_drake.systems.passivity`); the settings
(:class:`~teleop_drake.systems.passivity_energy.TwoPortPassivityControllerConfig`)
and the replay over recorded samples
(:func:`~teleop_drake.systems.passivity_energy.run_two_port_passivity_controller`)
are in :mod:`teleop_drake.systems.passivity_energy`.

References
----------
.. [1] J.-H. Ryu, D.-S. Kwon and B. Hannaford, "Stable teleoperation with
   time-domain passivity control," IEEE Trans. Robot. Autom.,
   20(2):365–373, 2004 (two-port PO/PC without delay).
.. [2] J.-H. Ryu, J. Artigas and C. Preusche, "A passive bilateral control
   scheme for a teleoperator with time-varying communication delay,"
   Mechatronics, 20(7):812–823, 2010 (time-delay power network).
.. [3] J. Artigas, J.-H. Ryu and C. Preusche, "Time domain passivity control
   for position-position teleoperation architectures," Presence,
   19(5):482–497, 2010 (impedance-type PCs at both ports).
"""

from dataclasses import dataclass

from teleop_drake.systems.communication import AddDelayLine, delay_samples
from teleop_drake.systems.passivity import PassivityBlock
from teleop_drake.systems.passivity_energy import (
    check_finite,
    check_two_port_config,
    port_power,
    settle_two_port,
    two_port_step,
)

__all__ = [
    "AddTwoPortPassivityControl",
    "TwoPortPassivityControl",
    "TwoPortPassivityController",
]


class TwoPortPassivityController(PassivityBlock):
    """One port of the time-delay power network (TDPN) PO/PC.

    .. pydrake_system::

        name: TwoPortPassivityController
        input_ports:
        - force
        - velocity
        - position (accounting="zoh_exact" only)
        - remote_input_energy
        output_ports:
        - modified_force
        - input_energy
        - energy_flows
        - observed_energy
        - dissipation_coefficient

    Ports
    -----
    force : input, size 1 (N)
        ``F1(n)``: the bilateral controller's force on this port's
        manipulator, computed at tick ``n`` (a *feedthrough* controller).
    velocity : input, size 1 (m/s)
        The manipulator velocity ``v(n)``.
    position : input, size 1 (m)
        The manipulator position ``x(n)``; declared only for
        ``accounting="zoh_exact"``.
    remote_input_energy : input, size 1 (J)
        ``R(n)``: the other port's ``E_in`` as received through the channel,
        ``E_in,remote(n − N)`` for an ``N``-sample delay.
    modified_force : output, size 1 (N)
        ``F2(n) = F1(n) − α(n) v(n)``, held (state only).
    input_energy : output, size 1 (J)
        ``E_in(n)``, to send to the other port with tick ``n``'s data. It
        depends on ``force``, ``velocity``, ``position`` and the state, not
        on ``remote_input_energy``: at ``t_n`` it shows tick ``n``'s value.
    energy_flows : output, size 2 (J)
        ``[E_in(n), E_out(n)]``; state only.
    observed_energy : output, size 1 (J)
        ``W(n) = R(n) − E_out(n)``, PC included; state only.
    dissipation_coefficient : output, size 1 (N·s/m)
        ``α(n) ≥ 0``; state only.

    Parameters
    ----------
    params : TwoPortPassivityControllerConfig
        Period, accounting, damping credit and coefficient cap.

    Raises
    ------
    ValueError
        If a setting is out of range (see the params' attributes), or, from
        the simulator, if an input is not finite.

    Notes
    -----
    The port power (manipulator → network) is ``P = −F v + b v²``. Ryu,
    Artigas & Preusche (2010) split the energy at each port into input and
    output, ``E_in(n) = T Σ_{k≤n} max(P(k), 0)`` and
    ``E_out(n) = T Σ_{k≤n} max(−P(k), 0)`` (after the PC), and call the
    delayed network passive if the energy leaving at each port never
    exceeds the energy that entered at the other port and has arrived:
    ``E_out,S(n) ≤ E_in,M(n − N)`` and ``E_out,M(n) ≤ E_in,S(n − N)``. With
    the settled energies ``S_in(n), S_out(n)`` (tick ``n−1``'s ``E_in,
    E_out`` with sampled accounting; with ZOH-exact accounting the sums of
    the completed intervals' exact energies
    ``q(k) = −F2(k) Δx(k) + b Δx(k)²/T``, ``Δx(k) = x(k+1) − x(k)``, split
    by sign), each tick computes

    .. math::

        p &= -T\\,F_1(n)\\,v(n) + b\\,T\\,v(n)^2, \\qquad
        E_{in}(n) = S_{in}(n) + \\max(p, 0)\\\\
        W^-(n) &= R(n) - S_{out}(n) - \\max(-p, 0)\\\\
        \\alpha(n) &= \\min\\bigl(\\min(-W^-(n), -p) / (T v(n)^2),\\
            \\alpha_{max}\\bigr) \\ \\text{if}\\ W^-(n) < 0,\\ p < 0,\\
            v(n) \\ne 0;\\ \\text{else}\\ 0\\\\
        F_2(n) &= F_1(n) - \\alpha(n)\\,v(n)\\\\
        E_{out}(n) &= S_{out}(n) + \\max(-p, 0) - \\alpha(n)\\,T\\,v(n)^2,
        \\qquad W(n) = R(n) - E_{out}(n).

    The PC acts only while the port lets energy out (``p < 0``) and
    reduces that outflow at most to zero, so ``E_in(n)`` depends neither on
    the PC's decision nor on ``R``: the two ports exchange ``E_in`` without
    an algebraic loop even for ``N = 0``. With sampled accounting and
    ``α_max = ∞``, ``R`` is non-decreasing, ``E_out(n−1) ≤ R(n−1) ≤ R(n)``,
    so ``min(−W⁻, −p) = −W⁻`` and ``W(n) ≥ 0`` at every tick (``W(n) = 0``
    when the PC acts): the paper's guarantee. State groups: 0 ``F2``,
    1 ``[E_in, E_out]``, 2 ``W``, 3 ``α``, 4 ``[S_in, S_out, x]``. Timing as
    in :mod:`teleop_drake.systems.passivity`; ``E_in``, ``E_out`` start at
    zero.

    References
    ----------
    Ryu, Artigas & Preusche (2010); Artigas, Ryu & Preusche (2010); see the
    module's references.
    """

    def __init__(self, params):
        super().__init__()
        (self._time_step, self._accounting, self._damping, self._limit) = (
            check_two_port_config(params)
        )
        self._declare_inputs(self._accounting)
        self._remote = self.DeclareVectorInputPort("remote_input_energy", 1)
        self._modified_index = self.DeclareDiscreteState(1)
        self._flows_index = self.DeclareDiscreteState(2)
        self._energy_index = self.DeclareDiscreteState(1)
        self._coefficient_index = self.DeclareDiscreteState(1)
        # memory = [S_in(n), S_out(n), x(n)]
        self._memory_index = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._time_step, offset_sec=0.0, update=self.Update
        )
        self._modified = self.DeclareStateOutputPort(
            "modified_force", self._modified_index
        )
        self._input_energy = self.DeclareVectorOutputPort(
            "input_energy",
            1,
            self.CalcInputEnergy,
            prerequisites_of_calc={self.xd_ticket()} | self._local_input_tickets(),
        )
        self._flows = self.DeclareStateOutputPort("energy_flows", self._flows_index)
        self._energy = self.DeclareStateOutputPort(
            "observed_energy", self._energy_index
        )
        self._coefficient = self.DeclareStateOutputPort(
            "dissipation_coefficient", self._coefficient_index
        )

    def get_remote_input_energy_input_port(self):
        """Input port ``remote_input_energy`` (J), the other port's delayed ``E_in``."""
        return self._remote

    def get_modified_force_output_port(self):
        """Output port ``modified_force`` (N), held (state only)."""
        return self._modified

    def get_input_energy_output_port(self):
        """Output port ``input_energy`` (J), tick ``n``'s ``E_in`` at ``t_n``."""
        return self._input_energy

    def get_energy_flows_output_port(self):
        """Output port ``energy_flows`` ``[E_in, E_out]`` (J), state only."""
        return self._flows

    def get_observed_energy_output_port(self):
        """Output port ``observed_energy`` ``W`` (J), state only."""
        return self._energy

    def get_dissipation_coefficient_output_port(self):
        """Output port ``dissipation_coefficient`` (N·s/m), state only."""
        return self._coefficient

    def _local(self, context):
        """``(S_in(n), S_out(n), x(n), F1(n), v(n))`` from the inputs and state."""
        force, velocity, position = self._sample(context)
        memory = context.get_discrete_state(self._memory_index).CopyToVector()
        settled_in, settled_out = settle_two_port(
            self._accounting,
            self._time_step,
            self._damping,
            context.get_discrete_state(self._flows_index).CopyToVector(),
            memory[:2],
            context.get_discrete_state(self._modified_index).GetAtIndex(0),
            memory[2],
            position,
        )
        return settled_in, settled_out, position, force, velocity

    def CalcInputEnergy(self, context, output):
        """Feedthrough ``E_in(n) = S_in(n) + max(p(n), 0)`` at ``t_n``."""
        settled_in, _, _, force, velocity = self._local(context)
        power = port_power(self._time_step, self._damping, velocity, force)
        output.SetAtIndex(0, settled_in + max(power, 0.0))

    def Update(self, context, discrete_state):
        """Periodic update at ``t_n``: TDPN PO, PC and the held force."""
        settled_in, settled_out, position, force, velocity = self._local(context)
        remote = float(self._remote.Eval(context)[0])
        check_finite(self.get_name(), remote)
        energy_in, energy_out, energy, coefficient, modified = two_port_step(
            self._time_step,
            self._damping,
            self._limit,
            settled_in,
            settled_out,
            remote,
            velocity,
            force,
        )
        discrete_state.get_mutable_vector(self._modified_index).SetAtIndex(0, modified)
        discrete_state.get_mutable_vector(self._flows_index).SetFromVector(
            [energy_in, energy_out]
        )
        discrete_state.get_mutable_vector(self._energy_index).SetAtIndex(0, energy)
        discrete_state.get_mutable_vector(self._coefficient_index).SetAtIndex(
            0, coefficient
        )
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(
            [settled_in, settled_out, position]
        )


@dataclass
class TwoPortPassivityControl:
    """What :func:`AddTwoPortPassivityControl` added.

    Attributes
    ----------
    master, slave : TwoPortPassivityController
        The PO/PC at the master and at the slave port.
    master_to_slave, slave_to_master : System
        The energy channels
        (:func:`~teleop_drake.systems.communication.AddDelayLine`): the
        master's ``E_in`` to the slave's ``remote_input_energy``, and back.
    delay_steps : int
        ``N = Td / T`` samples each way.
    """

    master: object
    slave: object
    master_to_slave: object
    slave_to_master: object
    delay_steps: int


def AddTwoPortPassivityControl(
    builder, master_params, slave_params, delay_sec, name="passivity"
):
    """Add the two TDPN ports and the energy channels between them.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the blocks.
    master_params, slave_params : TwoPortPassivityControllerConfig
        Settings of each port (e.g. each manipulator's damping credit); the
        periods must be equal, and are the channels' sample period.
    delay_sec : float
        One-way delay ``Td`` (s), an integer multiple ``N T`` of the period:
        the data channels' delay, so that ``E_in(n)`` travels with tick
        ``n``'s data.
    name : str
        Prefix of the block names: ``{name}_master``, ``{name}_slave``,
        ``{name}_energy_master_to_slave``, ``{name}_energy_slave_to_master``.

    Returns
    -------
    TwoPortPassivityControl
        The blocks, each port's ``input_energy`` wired through its channel
        to the other port's ``remote_input_energy``. Forces, velocities (and
        positions) are left for the caller.

    Raises
    ------
    ValueError
        If a setting is invalid or the two periods differ.

    Notes
    -----
    A channel of :func:`~teleop_drake.systems.communication.AddDelayLine`
    shows its consumer at ``t_n`` the value its producer showed at
    ``t_{n−N}``; ``input_energy`` is a feedthrough output showing ``E_in(k)``
    at ``t_k``, so each port receives exactly ``E_in,remote(n − N)``.
    """
    T = check_two_port_config(master_params)[0]
    if check_two_port_config(slave_params)[0] != T:
        raise ValueError(
            "master_params.time_step and slave_params.time_step must be equal; got "
            f"{master_params.time_step!r} and {slave_params.time_step!r}"
        )
    steps = delay_samples(delay_sec, T)
    master = builder.AddNamedSystem(
        f"{name}_master", TwoPortPassivityController(master_params)
    )
    slave = builder.AddNamedSystem(
        f"{name}_slave", TwoPortPassivityController(slave_params)
    )
    channels = []
    for source, sink, label in (
        (master, slave, "master_to_slave"),
        (slave, master, "slave_to_master"),
    ):
        line = AddDelayLine(builder, delay_sec, T, 1, f"{name}_energy_{label}")
        builder.Connect(source.get_input_energy_output_port(), line.get_input_port(0))
        builder.Connect(
            line.get_output_port(0), sink.get_remote_input_energy_input_port()
        )
        channels.append(line)
    return TwoPortPassivityControl(master, slave, *channels, steps)
