r"""Energy bookkeeping of the time-domain passivity blocks (plain numpy).

The thesis (§2.6.1, ref. [140], "Ryu et al.") cites time-domain passivity
control as the energy-based alternative to a conservative frequency-domain
passivity design. This module holds what the Drake blocks of
:mod:`teleop_drake.systems.passivity` (one port) and
:mod:`teleop_drake.systems.two_port_passivity` (the delayed two-port) compute,
without Drake:

* the blocks' settings, :class:`PassivityObserverConfig`,
  :class:`PassivityControllerConfig`, :class:`TwoPortPassivityControllerConfig`,
  and their validation (``check_*_config``);
* the per-tick recursions, :func:`one_port_step`, :func:`two_port_step`,
  :func:`port_power`, :func:`interval_energy`, :func:`settle_two_port`;
* their replay over recorded samples, :func:`run_passivity_observer`,
  :func:`run_passivity_controller`, :func:`run_two_port_passivity_controller`.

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
generates, Colgate's ``K T/2`` of negative damping (thesis §6.3), so on a
wall that the ZOH destabilises the sampled PO can stay near zero while the
device diverges (:mod:`teleop_drake.diagrams.haptic_passivity`).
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

from teleop_drake.validation import check_real

__all__ = [
    "ACCOUNTINGS",
    "CAUSALITIES",
    "PassivityControllerConfig",
    "PassivityObserverConfig",
    "PassivityRun",
    "TwoPortPassivityControllerConfig",
    "TwoPortPassivityRun",
    "check_controller_config",
    "check_finite",
    "check_observer_config",
    "check_two_port_config",
    "interval_energy",
    "one_port_step",
    "port_power",
    "run_passivity_controller",
    "run_passivity_observer",
    "run_two_port_passivity_controller",
    "settle_two_port",
    "two_port_step",
]

ACCOUNTINGS = ("sampled", "zoh_exact")
CAUSALITIES = ("impedance", "admittance")


@dataclass
class PassivityObserverConfig:
    """Settings of :class:`~teleop_drake.systems.passivity.PassivityObserver`.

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
    """Settings of :class:`~teleop_drake.systems.passivity.PassivityController`.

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
    """Settings of one port of the TDPN PO/PC.

    The block is
    :class:`~teleop_drake.systems.two_port_passivity.TwoPortPassivityController`.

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


def check_observer_config(params):
    """Validate the fields every passivity block has.

    Parameters
    ----------
    params : PassivityObserverConfig, PassivityControllerConfig or TwoPortPassivityControllerConfig
        Any of the three settings (their ``time_step``, ``accounting`` and
        ``device_damping`` are read).

    Returns
    -------
    tuple of (float, str, float)
        ``(T, accounting, b)``: period (s), accounting, damping credit (N·s/m).

    Raises
    ------
    ValueError
        If ``time_step`` is not finite and > 0, ``accounting`` not one of
        :data:`ACCOUNTINGS`, or ``device_damping`` not finite and ≥ 0.
    """
    T = check_real("time_step", params.time_step, low=0.0, strict=True, unit="s")
    accounting = _check_choice("accounting", params.accounting, ACCOUNTINGS)
    damping = check_real("device_damping", params.device_damping, low=0.0, unit="N·s/m")
    return T, accounting, damping


def check_controller_config(params):
    """Validate a :class:`PassivityControllerConfig`.

    Parameters
    ----------
    params : PassivityControllerConfig
        The one-port PO/PC settings.

    Returns
    -------
    tuple
        ``(T, causality, accounting, b, α_max, held_output)``: period (s),
        causality, accounting, damping credit (N·s/m), coefficient cap
        (N·s/m or m/(N·s)) and output form (bool).

    Raises
    ------
    ValueError
        If a field is out of range (see :class:`PassivityControllerConfig`),
        or admittance causality is combined with ZOH-exact accounting or a
        damping credit.
    TypeError
        If ``held_output`` is not a bool.
    """
    T, accounting, damping = check_observer_config(params)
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


def check_two_port_config(params):
    """Validate a :class:`TwoPortPassivityControllerConfig`.

    Parameters
    ----------
    params : TwoPortPassivityControllerConfig
        The settings of one TDPN port.

    Returns
    -------
    tuple of (float, str, float, float)
        ``(T, accounting, b, α_max)``: period (s), accounting, damping credit
        and coefficient cap (N·s/m).

    Raises
    ------
    ValueError
        If a field is out of range (see
        :class:`TwoPortPassivityControllerConfig`).
    """
    T, accounting, damping = check_observer_config(params)
    return T, accounting, damping, _check_limit(params.max_dissipation_coefficient)


def check_finite(name, *values):
    """Raise ``ValueError`` naming ``name`` unless every value is finite.

    Parameters
    ----------
    name : str
        The block (or input) to name in the message.
    *values : float
        The sampled inputs of one tick.

    Raises
    ------
    ValueError
        If a value is ``nan`` or ``±inf``.
    """
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: inputs must be finite; got {values}")


def interval_energy(time_step, damping, modified, displacement):
    """Exact energy of one completed hold interval (ZOH-exact accounting).

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0.
    damping : float
        Damping credit ``b`` (N·s/m), ≥ 0.
    modified : float
        ``F2(k)`` (N), the force held over ``[t_k, t_{k+1})``.
    displacement : float
        ``Δx(k) = x(k+1) − x(k)`` (m).

    Returns
    -------
    float
        ``−F2 Δx + b Δx²/T`` (J): the energy into the element plus the least
        energy a damper ``b`` dissipates while moving ``Δx`` in ``T``
        (Cauchy–Schwarz: ``Δx² ≤ T ∫ v² dt``).
    """
    return -modified * displacement + damping * displacement * displacement / time_step


def one_port_step(time_step, damping, limit, settled, signal, output):
    """The one-port PO/PC at one tick (the module docstring's recursion).

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0.
    damping : float
        Damping credit ``b`` (N·s/m), ≥ 0 (0 for admittance causality).
    limit : float
        Coefficient cap ``α_max`` (N·s/m, or m/(N·s)), ≥ 0, may be ``inf``;
        0 makes the step an observer.
    settled : float
        ``S(n)`` (J).
    signal : float
        The element's input: ``v(n)`` (m/s, impedance) or ``F(n)`` (N,
        admittance causality).
    output : float
        The element's output: ``F1(n)`` (N) or ``v1(n)`` (m/s). The power
        into the element is ``−signal · output``, plus ``b v²``.

    Returns
    -------
    tuple of (float, float, float)
        ``(E(n), α(n), F2(n))`` (J, N·s/m, N), or ``(E(n), β(n), v2(n))``
        for admittance causality.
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


def port_power(time_step, damping, velocity, force):
    """Energy ``p(n)`` from a manipulator into the TDPN over tick ``n``.

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0.
    damping : float
        Damping credit ``b`` (N·s/m), ≥ 0.
    velocity : float
        ``v(n)`` (m/s).
    force : float
        ``F1(n)`` (N), the controller's force on the manipulator.

    Returns
    -------
    float
        ``p = −T F1 v + b T v²`` (J): positive while energy enters the
        network at this port.
    """
    return -time_step * force * velocity + damping * (time_step * velocity * velocity)


def two_port_step(
    time_step, damping, limit, settled_in, settled_out, remote, velocity, force
):
    """One port of the time-delay power network (TDPN) at one tick.

    Parameters
    ----------
    time_step : float
        ``T`` (s), > 0.
    damping : float
        Damping credit ``b`` (N·s/m), ≥ 0.
    limit : float
        Coefficient cap ``α_max`` (N·s/m), ≥ 0, may be ``inf``.
    settled_in, settled_out : float
        ``S_in(n)``, ``S_out(n)`` (J), from :func:`settle_two_port`.
    remote : float
        ``R(n)`` (J), the other port's ``E_in`` as received at tick ``n``.
    velocity : float
        ``v(n)`` (m/s).
    force : float
        ``F1(n)`` (N).

    Returns
    -------
    tuple of float
        ``(E_in(n), E_out(n), W(n), α(n), F2(n))`` (J, J, J, N·s/m, N).

    Notes
    -----
    With ``p = −T F1 v + b T v²``: ``E_in = S_in + max(p, 0)``,
    ``W⁻ = R − S_out − max(−p, 0)``, ``α = min(min(−W⁻, −p)/(T v²), α_max)``
    if ``W⁻ < 0``, ``p < 0`` and ``v ≠ 0`` (else 0), ``F2 = F1 − α v``,
    ``E_out = S_out + max(−p, 0) − α T v²`` and ``W = R − E_out``
    (Ryu, Artigas & Preusche 2010).
    """
    denominator = time_step * velocity * velocity
    power = port_power(time_step, damping, velocity, force)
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


def settle_two_port(
    accounting, time_step, damping, flows, settled, modified, position_prev, position
):
    """The settled energies ``(S_in(n), S_out(n))`` of one TDPN port.

    Parameters
    ----------
    accounting : str
        ``"sampled"`` or ``"zoh_exact"``.
    time_step : float
        ``T`` (s), > 0.
    damping : float
        Damping credit ``b`` (N·s/m), ≥ 0.
    flows : tuple of (float, float)
        ``(E_in(n−1), E_out(n−1))`` (J).
    settled : tuple of (float, float)
        ``(S_in(n−1), S_out(n−1))`` (J).
    modified : float
        ``F2(n−1)`` (N).
    position_prev, position : float
        ``x(n−1)``, ``x(n)`` (m).

    Returns
    -------
    tuple of (float, float)
        Sampled accounting: ``flows``. ZOH-exact accounting: ``settled``
        plus the completed interval's exact energy
        ``q = −F2(n−1) Δx + b Δx²/T`` split by sign (``max(q, 0)`` in,
        ``max(−q, 0)`` out), J.
    """
    if accounting == "sampled":
        return flows
    q = interval_energy(time_step, damping, modified, position - position_prev)
    return settled[0] + max(q, 0.0), settled[1] + max(-q, 0.0)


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
            settled += interval_energy(
                T, damping, modified, position[k] - position_prev
            )
        signal, output = (
            (velocity[k], force[k])
            if causality == "impedance"
            else (force[k], velocity[k])
        )
        energy, coefficient, modified = one_port_step(
            T, damping, limit, settled, signal, output
        )
        position_prev = position[k]
        for a, value in zip(out, (energy, coefficient, modified, settled), strict=True):
            a[k] = value
    return PassivityRun(*out)


def run_passivity_observer(params, force, velocity, position=None):
    """The passivity observer's recursion over recorded samples.

    What :class:`~teleop_drake.systems.passivity.PassivityObserver` computes.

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
    T, accounting, damping = check_observer_config(params)
    (force, velocity), position = _sequences(
        ("force", "velocity"), (force, velocity), position, accounting
    )
    return _run_one_port(
        T, "impedance", accounting, damping, 0.0, force, velocity, position
    )


def run_passivity_controller(params, force, velocity, position=None):
    """The one-port PO/PC recursion over recorded samples.

    What :class:`~teleop_drake.systems.passivity.PassivityController` computes.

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
    T, causality, accounting, damping, limit, _ = check_controller_config(params)
    (force, velocity), position = _sequences(
        ("force", "velocity"), (force, velocity), position, accounting
    )
    return _run_one_port(
        T, causality, accounting, damping, limit, force, velocity, position
    )


def run_two_port_passivity_controller(
    params, force, velocity, remote_input_energy, position=None
):
    """One TDPN port's recursion over recorded samples.

    What
    :class:`~teleop_drake.systems.two_port_passivity.TwoPortPassivityController`
    computes.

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
    T, accounting, damping, limit = check_two_port_config(params)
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
        settled = settle_two_port(
            accounting, T, damping, flows, settled, modified, position_prev, position[k]
        )
        e_in, e_out, w, c, modified = two_port_step(
            T, damping, limit, settled[0], settled[1], remote[k], velocity[k], force[k]
        )
        flows, position_prev = (e_in, e_out), position[k]
        for a, value in zip(out, (e_in, e_out, w, c, modified), strict=True):
            a[k] = value
    return TwoPortPassivityRun(*out)
