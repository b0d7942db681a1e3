r"""Time-domain passivity: passivity observers (PO) and controllers (PC).

The thesis (§2.6.1, ref. [140], "Ryu et al.") cites time-domain passivity
control as the energy-based alternative to a conservative frequency-domain
passivity design. This module implements it as periodic discrete Drake
blocks at the loop rate ``1/T``:

* :class:`PassivityObserver` — the one-port PO of Hannaford & Ryu (2002):
  the energy that has flowed into an element.
* :class:`PassivityController` — the one-port PO plus the series (impedance
  causality) or parallel (admittance causality) PC of Hannaford & Ryu
  (2002): an adaptive damper that, at each sample, dissipates exactly the
  energy deficit the PO reports.
* :class:`TwoPortPassivityController` — one port of the *time-delay power
  network* (TDPN) PO/PC of Ryu, Artigas & Preusche (2010) for a
  teleoperator with communication delay: each port counts its input and
  output energy separately, sends its input energy to the other side with
  its data, and its PC keeps the energy it lets out below the energy that
  has entered at the other side and arrived through the delay.
  :func:`AddTwoPortPassivityControl` adds both ports and the energy channels.

Why the TDPN for the delayed two-port: Ryu, Kwon & Hannaford's two-port PO
(2004) sums the power of *both* ports at each tick, which no site can do
in real time when the ports are ``N`` samples apart; the TDPN replaces the
sum by two local inequalities between delayed, separately counted energies.

Sign convention (all blocks)
----------------------------
``force`` is the force ``F`` (N) the observed *element* (virtual wall,
bilateral controller) exerts on the *device* (haptic device, master or
slave manipulator) along the device's ``+x``; ``velocity`` ``v`` (m/s) and
``position`` ``x`` (m) are the device's. The power flowing from the device
*into* the element is ``P = −F v`` (Hannaford & Ryu's ``f v`` with ``f = −F``
the force the device applies to the element), so a passive element has a
non-negative energy: a virtual spring ``F = −K x`` stores ``½ K x²``.

The one-port recursion (impedance causality)
--------------------------------------------
At every tick ``t_n = n T`` the block samples ``F1(n)`` (the element's
output computed from the samples of tick ``n``), ``v(n)`` and, for the
ZOH-exact accounting, ``x(n)``; with ``Δx(k) = x(k+1) − x(k)``,

.. math::

    S(n) &= \begin{cases} E(n-1) & \text{sampled accounting}\\
            S(n-1) - F_2(n-1)\,\Delta x(n-1) + b\,\Delta x(n-1)^2 / T &
            \text{ZOH-exact accounting}\end{cases}\\
    W(n) &= S(n) - T\,F_1(n)\,v(n) + b\,T\,v(n)^2\\
    \alpha(n) &= \begin{cases} \min\bigl(-W(n) / (T v(n)^2),\
            \alpha_{max}\bigr) & W(n) < 0,\ v(n) \ne 0\\
            0 & \text{otherwise}\end{cases}\\
    F_2(n) &= F_1(n) - \alpha(n)\,v(n)\\
    E(n) &= W(n) + \alpha(n)\,T\,v(n)^2

with ``S(0) = 0``. ``W(n)`` is the PO before the PC acts, ``E(n)`` the
observed energy including the PC's dissipation at tick ``n`` (J), ``α``
(N·s/m) the series damper (``f2 = f1 + α v`` in the paper's notation) and
``F2`` the force applied to the device. ``b`` (N·s/m, default 0) is an
optional credit for a *known* physical damper of the device at the port
(below). With sampled accounting and ``b = 0`` this is the paper verbatim:
``E(n) = −T Σ_{k≤n} F1(k) v(k) + T Σ_{k≤n} α(k) v(k)²
= −T Σ_{k≤n} F2(k) v(k)``, the PO with the PC's dissipation included. If
``α_max = ∞`` (default), ``E(n) = 0`` whenever the PC acts and
``E(n) = W(n) ≥ 0`` otherwise: ``E(n) ≥ 0`` at every tick up to round-off,
``|E(n)| ≤ 2ε |W(n)|`` (``ε = 2⁻⁵³``; ``W − W(1+δ₁)(1+δ₂)`` is exact by
Sterbenz). A tick with ``v(n) = 0`` exchanges no energy in the sampled
accounting, so ``W(n) = E(n−1)`` there.

Which samples, and the two accountings
--------------------------------------
Hannaford & Ryu pair the force and velocity *of the same tick*, ``F1(n)``
and ``v(n)``, and this module does too: ``F1(n)`` must be the output the
element computed at ``t_n`` from the samples of ``t_n`` (a feedthrough wall
or controller), ``v(n)`` the device velocity at ``t_n``. With a zero-order
hold (ZOH) between computer and continuous device, though, the energy
exchanged over ``[t_n, t_{n+1})`` is ``−F2(n) Δx(n)``, which ``−T F2(n) v(n)``
only approximates: it misses the energy the hold's half-sample lag
generates, Colgate's ``K T/2`` of negative damping (thesis §6.3). On a
stiff wall that the ZOH destabilises, the sampled PO stays within 0.1 mJ
of zero while the exact energy falls below −10⁴ J and the device diverges
(:mod:`teleop_drake.diagrams.haptic_passivity`).
``accounting="zoh_exact"`` keeps the same-tick PC but, once the next
position sample arrives, replaces each completed interval's predicted
increment by its exact value ``−F2(n) Δx(n)`` (the energy through a
sample-and-hold port, Colgate & Schenkel 1997; the sampled- versus
continuous-time distinction is that of Ryu, Kim & Hannaford 2004). ``S(n)``
is then the exact energy that has entered the port by ``t_n``, PC
included, and ``E(n)`` adds the same-tick prediction for the interval just
started: the exact ``S(n+1)`` differs from ``E(n)`` by that interval's
prediction error only,
``S(n+1) − E(n) = −F2(n) (Δx(n) − T v(n)) + b (Δx(n)² − T² v(n)²)/T``.
This pairing of a same-tick PC with a one-interval-late exact PO is this
project's, not the papers'.

Device damping credit
---------------------
Colgate & Schenkel's passivity of a sampled wall is that of the wall *in
parallel with the device's physical damper* ``b`` (``b > KT/2 + B`` for the
backward-difference wall, thesis eq. (6.6)). With ``device_damping = b``
the observed one-port includes that damper: sampled accounting adds
``b T v(n)²`` per tick; ZOH-exact accounting adds ``b Δx²/T`` per completed
interval, the least a damper ``b`` can dissipate while moving ``Δx`` in
``T`` (Cauchy–Schwarz, ``Δx² ≤ T ∫ v² dt``), so ``S(n)`` stays a lower bound
of the true energy. Credit only damping that is physically there.

Admittance causality (one port)
-------------------------------
For an element that *receives* the force and *returns* a velocity ``v1``
(e.g. an admittance-type virtual environment) the PC is a parallel
conductance ``β`` (m/(N·s)): ``W(n) = E(n−1) − T F(n) v1(n)``,
``β(n) = min(−W(n)/(T F(n)²), β_max)`` if ``W(n) < 0`` and ``F(n) ≠ 0``,
``v2(n) = v1(n) − β(n) F(n)`` and ``E(n) = W(n) + β(n) T F(n)²``: the
paper's ``α = −E/(ΔT f²)``. Only sampled accounting without credit applies
(the held quantity is a velocity).

Timing
------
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
.. [2] J.-H. Ryu, D.-S. Kwon and B. Hannaford, "Stable teleoperation with
   time-domain passivity control," IEEE Trans. Robot. Autom.,
   20(2):365–373, 2004 (two-port PO/PC without delay).
.. [3] J.-H. Ryu, J. Artigas and C. Preusche, "A passive bilateral control
   scheme for a teleoperator with time-varying communication delay,"
   Mechatronics, 20(7):812–823, 2010 (time-delay power network).
.. [4] J. Artigas, J.-H. Ryu and C. Preusche, "Time domain passivity control
   for position-position teleoperation architectures," Presence,
   19(5):482–497, 2010 (impedance-type PCs at both ports).
.. [5] J. E. Colgate and G. G. Schenkel, "Passivity of a class of
   sampled-data systems: application to haptic interfaces," J. Robot.
   Syst., 14(1):37–47, 1997.
.. [6] J.-H. Ryu, Y. S. Kim and B. Hannaford, "Sampled- and continuous-time
   passivity and stability of virtual environments," IEEE Trans. Robot.,
   20(4):772–776, 2004.
.. [7] A. Haddadi, PhD thesis, Queen's University, 2011, §2.6.1 and §6.3.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from teleop_drake.systems.communication import AddDelayLine, delay_samples
from teleop_drake.validation import check_real

__all__ = [
    "ACCOUNTINGS",
    "CAUSALITIES",
    "AddPassivityController",
    "AddPassivityObserver",
    "AddTwoPortPassivityControl",
    "PassivityController",
    "PassivityControllerConfig",
    "PassivityObserver",
    "PassivityObserverConfig",
    "PassivityRun",
    "TwoPortPassivityControl",
    "TwoPortPassivityController",
    "TwoPortPassivityControllerConfig",
    "TwoPortPassivityRun",
    "run_passivity_controller",
    "run_passivity_observer",
    "run_two_port_passivity_controller",
]

ACCOUNTINGS = ("sampled", "zoh_exact")
CAUSALITIES = ("impedance", "admittance")


@dataclass
class PassivityObserverConfig:
    """Settings of :class:`PassivityObserver`.

    Attributes
    ----------
    time_step : float
        Loop period ``T`` (s), finite and > 0; 1 ms is the thesis's 1 kHz
        loop rate (§5.7.1).
    accounting : str
        ``"sampled"`` (Hannaford & Ryu: ``−T F(n) v(n)`` per tick) or
        ``"zoh_exact"`` (each completed hold interval's exact energy
        ``−F(n)(x(n+1) − x(n))``; needs the ``position`` input). See the
        module docstring.
    device_damping : float
        Known physical damping ``b`` (N·s/m), finite and ≥ 0, of the device
        at the port, counted as part of the observed one-port (module
        docstring). Default 0: the element alone, as in the paper.
    """

    time_step: float = 1e-3  # s
    accounting: str = "sampled"
    device_damping: float = 0.0  # N·s/m


@dataclass
class PassivityControllerConfig:
    """Settings of :class:`PassivityController`.

    Attributes
    ----------
    time_step : float
        Loop period ``T`` (s), finite and > 0.
    causality : str
        ``"impedance"`` (the element returns a force: series PC, damper
        ``α`` in N·s/m) or ``"admittance"`` (the element returns a velocity:
        parallel PC, conductance ``β`` in m/(N·s)).
    accounting : str
        ``"sampled"``, or ``"zoh_exact"`` (impedance causality only), as in
        :class:`PassivityObserverConfig`.
    device_damping : float
        ``b`` (N·s/m), finite and ≥ 0, as in :class:`PassivityObserverConfig`;
        must be 0 for admittance causality.
    max_dissipation_coefficient : float
        ``α_max`` (N·s/m; m/(N·s) for admittance causality), ≥ 0, may be
        ``inf``. The exact coefficient grows as ``1/v²`` near ``v = 0``; a
        finite cap bounds the force the PC adds, at the price of leaving
        part of the deficit in ``E`` (which may then go negative). Default
        ``inf``: no limit (off). 0 disables the PC (an observer whose
        modified output equals its input).
    held_output : bool
        ``True`` (default): the modified force/velocity is a state output,
        held over ``[t_n, t_{n+1})`` (the ZOH, for a continuous device).
        ``False``: a feedthrough output for a discrete consumer.
    """

    time_step: float = 1e-3  # s
    causality: str = "impedance"
    accounting: str = "sampled"
    device_damping: float = 0.0  # N·s/m
    max_dissipation_coefficient: float = math.inf  # N·s/m or m/(N·s)
    held_output: bool = True


@dataclass
class TwoPortPassivityControllerConfig:
    """Settings of :class:`TwoPortPassivityController` (one port of the TDPN).

    Attributes
    ----------
    time_step : float
        Loop period ``T`` (s), finite and > 0.
    accounting : str
        ``"sampled"`` (Ryu, Artigas & Preusche 2010: ``−T F(n) v(n)`` per
        tick) or ``"zoh_exact"`` (each completed hold interval's exact
        energy; needs the ``position`` input). See the module docstring.
    device_damping : float
        Known physical damping ``b`` (N·s/m), finite and ≥ 0, of this port's
        manipulator, counted as part of the network. Default 0.
    max_dissipation_coefficient : float
        Cap ``α_max`` (N·s/m), ≥ 0, may be ``inf`` (default, no limit). 0
        disables the PC: the block is then the TDPN observer only.
    """

    time_step: float = 1e-3  # s
    accounting: str = "sampled"
    device_damping: float = 0.0  # N·s/m
    max_dissipation_coefficient: float = math.inf  # N·s/m


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}; got {value!r}")
    return value


def _check_limit(value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if math.isnan(v) or v < 0:
        raise ValueError(
            "max_dissipation_coefficient must be ≥ 0 (N·s/m, or m/(N·s) for "
            f"admittance causality; inf = no limit); got {value!r}"
        )
    return v


def _check_observer_params(params):
    """Validate the fields every block has; return ``(T, accounting, b)``."""
    T = check_real("time_step", params.time_step, low=0.0, strict=True, unit="s")
    accounting = _check_choice("accounting", params.accounting, ACCOUNTINGS)
    damping = check_real("device_damping", params.device_damping, low=0.0, unit="N·s/m")
    return T, accounting, damping


def _check_controller_params(params):
    """Validate :class:`PassivityControllerConfig`; return its values."""
    T, accounting, damping = _check_observer_params(params)
    causality = _check_choice("causality", params.causality, CAUSALITIES)
    if causality == "admittance" and accounting != "sampled":
        raise ValueError(
            "accounting must be 'sampled' for causality='admittance' (the held "
            f"quantity is a velocity); got accounting={accounting!r}"
        )
    if causality == "admittance" and damping != 0.0:
        raise ValueError(
            "device_damping must be 0 N·s/m for causality='admittance'; "
            f"got {params.device_damping!r}"
        )
    if not isinstance(params.held_output, (bool, np.bool_)):
        raise TypeError(f"held_output must be a bool; got {params.held_output!r}")
    limit = _check_limit(params.max_dissipation_coefficient)
    return T, causality, accounting, damping, limit, bool(params.held_output)


def _check_two_port_params(params):
    """Validate :class:`TwoPortPassivityControllerConfig`; return its values."""
    T, accounting, damping = _check_observer_params(params)
    return T, accounting, damping, _check_limit(params.max_dissipation_coefficient)


def _interval_energy(time_step, damping, modified, displacement):
    """Exact energy of one completed hold interval (ZOH-exact accounting).

    ``−F2 Δx`` into the element plus the damper credit ``b Δx² / T``, the
    least energy a damper ``b`` dissipates while moving ``Δx`` in ``T``
    (Cauchy–Schwarz: ``Δx² ≤ T ∫ v² dt``).
    """
    return -modified * displacement + damping * displacement * displacement / time_step


def _one_port_step(time_step, damping, limit, settled, signal, output):
    """The PC at one tick: ``(E(n), coefficient, modified output)``.

    ``signal`` is the element's input (``v`` for impedance, ``F`` for
    admittance causality), ``output`` its output (``F1`` or ``v1``); the power
    into the element is ``−signal · output`` either way, plus the damper
    credit ``b v²`` (impedance causality; ``b = 0`` for admittance).
    """
    denominator = time_step * signal * signal
    observed = settled - time_step * signal * output + damping * denominator
    coefficient = 0.0
    if observed < 0.0 and denominator > 0.0:
        coefficient = min(-observed / denominator, limit)
    return (
        observed + coefficient * denominator,
        coefficient,
        output - coefficient * signal,
    )


def _two_port_step(
    time_step, damping, limit, settled_in, settled_out, remote, velocity, force
):
    """One TDPN port at one tick: ``(E_in, E_out, W, α, F2)`` of tick ``n``."""
    denominator = time_step * velocity * velocity
    power = -time_step * force * velocity + damping * denominator
    energy_in = settled_in + max(power, 0.0)
    outflow = max(-power, 0.0)
    observed = remote - settled_out - outflow
    coefficient = 0.0
    if observed < 0.0 and power < 0.0 and denominator > 0.0:
        coefficient = min(min(-observed, -power) / denominator, limit)
    energy_out = settled_out + (outflow - coefficient * denominator)
    return (
        energy_in,
        energy_out,
        remote - energy_out,
        coefficient,
        force - coefficient * velocity,
    )


def _settle_two_port(
    accounting, time_step, damping, flows, settled, modified, position_prev, position
):
    """``(S_in(n), S_out(n))`` from tick ``n−1``'s flows, settled sums and output."""
    if accounting == "sampled":
        return flows
    q = _interval_energy(time_step, damping, modified, position - position_prev)
    return settled[0] + max(q, 0.0), settled[1] + max(-q, 0.0)


def _finite(name, *values):
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: inputs must be finite; got {values}")


class _PassivityBlock(LeafSystem):
    """Shared ports of the three blocks: ``force``, ``velocity``, ``position``."""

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
        _finite(self.get_name(), force, velocity, position)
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


class PassivityObserver(_PassivityBlock):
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
    The module docstring's recursion with ``α ≡ 0``: ``E(n) = W(n) =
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
        self._time_step, self._accounting, self._damping = _check_observer_params(
            params
        )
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
            settled += _interval_energy(
                self._time_step, self._damping, force_prev, position - position_prev
            )
        energy, _, _ = _one_port_step(
            self._time_step, self._damping, 0.0, settled, velocity, force
        )
        discrete_state.get_mutable_vector(self._energy_index).SetAtIndex(0, energy)
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(
            [settled, position, force]
        )


class PassivityController(_PassivityBlock):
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
    The recursion is the module docstring's. The modified output is held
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
        ) = _check_controller_params(params)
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
            settled += _interval_energy(
                self._time_step,
                self._damping,
                context.get_discrete_state(self._modified_index).GetAtIndex(0),
                position - position_prev,
            )
        if self._causality == "impedance":
            signal, output = velocity, force
        else:
            signal, output = force, velocity
        energy, coefficient, modified = _one_port_step(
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


class TwoPortPassivityController(_PassivityBlock):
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
    in the module docstring; ``E_in``, ``E_out`` start at zero.

    References
    ----------
    Ryu, Artigas & Preusche (2010); Artigas, Ryu & Preusche (2010); see the
    module's references.
    """

    def __init__(self, params):
        super().__init__()
        (self._time_step, self._accounting, self._damping, self._limit) = (
            _check_two_port_params(params)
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
        settled_in, settled_out = _settle_two_port(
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
        denominator = self._time_step * velocity * velocity
        power = -self._time_step * force * velocity + self._damping * denominator
        output.SetAtIndex(0, settled_in + max(power, 0.0))

    def Update(self, context, discrete_state):
        """Periodic update at ``t_n``: TDPN PO, PC and the held force."""
        settled_in, settled_out, position, force, velocity = self._local(context)
        remote = float(self._remote.Eval(context)[0])
        _finite(self.get_name(), remote)
        energy_in, energy_out, energy, coefficient, modified = _two_port_step(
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
class PassivityRun:
    """The one-port recursion over recorded samples (:func:`run_passivity_controller`).

    Attributes
    ----------
    observed_energy : ndarray, shape (n,)
        ``E(k)`` (J), PC dissipation included.
    dissipation_coefficient : ndarray, shape (n,)
        ``α(k)`` (N·s/m) or ``β(k)`` (m/(N·s)); zeros for an observer.
    modified : ndarray, shape (n,)
        ``F2(k)`` (N) or ``v2(k)`` (m/s); the input force for an observer.
    settled_energy : ndarray, shape (n,)
        ``S(k)`` (J): with ZOH-exact accounting the exact energy into the
        observed one-port by ``t_k``; with sampled accounting ``E(k−1)``.
    """

    observed_energy: np.ndarray
    dissipation_coefficient: np.ndarray
    modified: np.ndarray
    settled_energy: np.ndarray


@dataclass
class TwoPortPassivityRun:
    """One TDPN port over recorded samples (:func:`run_two_port_passivity_controller`).

    Attributes
    ----------
    input_energy, output_energy : ndarray, shape (n,)
        ``E_in(k)``, ``E_out(k)`` (J).
    observed_energy : ndarray, shape (n,)
        ``W(k) = R(k) − E_out(k)`` (J).
    dissipation_coefficient : ndarray, shape (n,)
        ``α(k)`` (N·s/m).
    modified_force : ndarray, shape (n,)
        ``F2(k)`` (N).
    """

    input_energy: np.ndarray
    output_energy: np.ndarray
    observed_energy: np.ndarray
    dissipation_coefficient: np.ndarray
    modified_force: np.ndarray


def _sequences(names, arrays, position, accounting):
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    shape = arrays[0].shape
    if len(shape) != 1 or any(a.shape != shape for a in arrays):
        raise ValueError(f"{', '.join(names)} must be 1-D arrays of one length")
    if accounting == "zoh_exact":
        if position is None:
            raise ValueError("position is required for accounting='zoh_exact'")
        position = np.asarray(position, dtype=float)
        if position.shape != shape:
            raise ValueError(f"position must have shape {shape}; got {position.shape}")
    else:
        position = np.zeros(shape)
    for name, a in zip((*names, "position"), (*arrays, position), strict=True):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    return arrays, position


def _run_one_port(T, causality, accounting, damping, limit, force, velocity, position):
    out = [np.zeros(force.size) for _ in range(4)]
    energy = settled = position_prev = modified = 0.0
    for k in range(force.size):
        if accounting == "sampled":
            settled = energy
        else:
            settled += _interval_energy(
                T, damping, modified, position[k] - position_prev
            )
        signal, output = (
            (velocity[k], force[k])
            if causality == "impedance"
            else (force[k], velocity[k])
        )
        energy, coefficient, modified = _one_port_step(
            T, damping, limit, settled, signal, output
        )
        position_prev = position[k]
        for a, value in zip(out, (energy, coefficient, modified, settled), strict=True):
            a[k] = value
    return PassivityRun(*out)


def run_passivity_observer(params, force, velocity, position=None):
    """The :class:`PassivityObserver` recursion over recorded samples.

    Parameters
    ----------
    params : PassivityObserverConfig
    force : array_like, shape (n,)
        ``F(k)`` (N), the element's force on the device at tick ``k``.
    velocity : array_like, shape (n,)
        ``v(k)`` (m/s).
    position : array_like, shape (n,), optional
        ``x(k)`` (m); required for ``accounting="zoh_exact"``.

    Returns
    -------
    PassivityRun
        The coefficient is zero and ``modified`` equals ``force``.
    """
    T, accounting, damping = _check_observer_params(params)
    (force, velocity), position = _sequences(
        ("force", "velocity"), (force, velocity), position, accounting
    )
    return _run_one_port(
        T, "impedance", accounting, damping, 0.0, force, velocity, position
    )


def run_passivity_controller(params, force, velocity, position=None):
    """The :class:`PassivityController` recursion over recorded samples.

    The inputs are replayed open loop (the modified output is not fed
    back), so this reproduces a block's outputs from its logged inputs.

    Parameters
    ----------
    params : PassivityControllerConfig
        ``held_output`` does not matter here.
    force : array_like, shape (n,)
        ``F1(k)`` (impedance) or ``F(k)`` (admittance causality), N.
    velocity : array_like, shape (n,)
        ``v(k)`` (impedance) or ``v1(k)`` (admittance causality), m/s.
    position : array_like, shape (n,), optional
        ``x(k)`` (m); required for ``accounting="zoh_exact"``.

    Returns
    -------
    PassivityRun
    """
    T, causality, accounting, damping, limit, _ = _check_controller_params(params)
    (force, velocity), position = _sequences(
        ("force", "velocity"), (force, velocity), position, accounting
    )
    return _run_one_port(
        T, causality, accounting, damping, limit, force, velocity, position
    )


def run_two_port_passivity_controller(
    params, force, velocity, remote_input_energy, position=None
):
    """The :class:`TwoPortPassivityController` recursion over recorded samples.

    Parameters
    ----------
    params : TwoPortPassivityControllerConfig
    force : array_like, shape (n,)
        ``F1(k)`` (N).
    velocity : array_like, shape (n,)
        ``v(k)`` (m/s).
    remote_input_energy : array_like, shape (n,)
        ``R(k)`` (J), the other port's ``E_in`` as received at tick ``k``.
    position : array_like, shape (n,), optional
        ``x(k)`` (m); required for ``accounting="zoh_exact"``.

    Returns
    -------
    TwoPortPassivityRun
    """
    T, accounting, damping, limit = _check_two_port_params(params)
    (force, velocity, remote), position = _sequences(
        ("force", "velocity", "remote_input_energy"),
        (force, velocity, remote_input_energy),
        position,
        accounting,
    )
    out = [np.zeros(force.size) for _ in range(5)]
    flows = settled = (0.0, 0.0)
    position_prev = modified = 0.0
    for k in range(force.size):
        settled = _settle_two_port(
            accounting, T, damping, flows, settled, modified, position_prev, position[k]
        )
        e_in, e_out, w, c, modified = _two_port_step(
            T, damping, limit, settled[0], settled[1], remote[k], velocity[k], force[k]
        )
        flows, position_prev = (e_in, e_out), position[k]
        for a, value in zip(out, (e_in, e_out, w, c, modified), strict=True):
            a[k] = value
    return TwoPortPassivityRun(*out)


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
    T = _check_two_port_params(master_params)[0]
    if _check_two_port_params(slave_params)[0] != T:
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
