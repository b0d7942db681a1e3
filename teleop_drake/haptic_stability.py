"""Drake verdict on the stability of the haptic rendering loop (thesis §6.3).

The numpy side (:mod:`teleop_drake.haptics.critical`) judges the exact ZOH
discretisation by its eigenvalues. Here the same loop runs as a Drake
diagram, :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`,
with the continuous device integrated by fixed-step RK5, and the verdict for
one ``b`` comes from the growth or decay of the loop energy
(:func:`simulation_verdict`). :func:`simulated_critical_device_damping` runs
the numpy scan (:func:`~teleop_drake.haptics.critical.critical_damping_scan`)
on that verdict: two computations of ``b*`` that share only the problem
statement.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
    MakeHapticSimulator,
    haptic_energy,
)
from teleop_drake.haptics.critical import critical_damping_scan, damping_scale
from teleop_drake.haptics.loop import check_sampled_loop
from teleop_drake.validation import check_real

__all__ = [
    "SimulationSettings",
    "SimulationVerdict",
    "simulated_critical_device_damping",
    "simulation_verdict",
]

# Energy factor that ends a simulation verdict early. Amplitudes change by 1e12,
# which no transient of a stable loop reaches. With a generic initial state,
# every mode holds far more than 1e-24 of E₀. The factor also stays above the
# rounding floor of the velocity-sampled energy, whose springs cancel at an
# equilibrium: about 1e-30 E₀.
_EXIT = 1e24


@dataclass
class SimulationSettings:
    """How :func:`simulation_verdict` runs and judges a Drake simulation.

    Attributes
    ----------
    device_model : str
        ``"continuous"``: RK5 with fixed step ``T/substeps``. ``"discrete"``:
        Drake's ``DiscreteTimeApproximation``.
    substeps : int or None
        Fixed RK5 steps per period (≥ 1). ``None`` picks
        ``n = ⌈λ T / 0.05⌉``, with ``λ`` the largest ``|eigenvalue|`` of the
        device + hand. RK5's relative truncation error per step,
        ``(λ h)⁶ / 720``, is then below 2e-11. The stiff virtual spring is in
        the discrete wall and does not count.
    cycles : float
        Energy oscillations per window (≥ 2) in the initial window length;
        see :func:`simulation_verdict`.
    min_window, max_window : int
        Bounds on the window length ``L`` (samples).
    max_samples : int
        Horizon limit (samples).
    agreement : float
        Consecutive growth-rate estimates that agree to this relative
        tolerance end the run.
    resolution : float
        Absolute agreement floor, relative to the damping scale ``s`` of
        :func:`~teleop_drake.haptics.critical.damping_scale`. Estimates that agree to
        ``resolution · s · T/(2M)`` per sample also end the run. That is the
        growth rate a change of ``resolution · s`` in ``b`` makes (a damper on
        the moving mass ``M``). It is also the resolution of the simulation
        solver's ``b*``.
    initial_state : tuple of float
        Device ``(x_0 (m), v_0 (m/s))``.
    wall_state_offset : float
        Offset of the wall state from its consistent value (m). Together
        with ``initial_state`` this makes the initial state generic, so that
        every mode is excited. A mode can be nearly cancelled by a sampling
        zero, like the position-Tustin pole near ``z = −1``. The consistent
        initialisation barely excites such a mode, and a decaying transient
        would then hide it.
    """

    device_model: str = "continuous"
    substeps: object = None
    cycles: float = 10.0
    min_window: int = 32
    max_window: int = 8192
    max_samples: int = 60000
    agreement: float = 0.05
    resolution: float = 1e-5
    initial_state: tuple = (1.0e-3, 0.0137)
    wall_state_offset: float = 0.37e-3


@dataclass
class SimulationVerdict:
    """The outcome of one :func:`simulation_verdict` run.

    Attributes
    ----------
    stable : bool
    growth_rate : float
        Estimated ``ln ρ`` per sample: the growth exponent of the
        Hann-averaged energy divided by ``2L``. ``±inf`` for the early exits.
    samples : int
        Samples simulated.
    window : int
        Final window length ``L`` (samples).
    reason : str
        ``"converged"``: two consecutive estimates agree. ``"diverged"`` or
        ``"decayed"``: the energy left ``[1e-24, 1e24] × E₀``. ``"horizon"``:
        ``max_samples`` was reached and the last estimate is used.
    elapsed : float
        Wall-clock seconds, including building the diagram.
    """

    stable: bool
    growth_rate: float
    samples: int
    window: int
    reason: str
    elapsed: float


def _hann(n):
    return np.sin(np.pi * (np.arange(n) + 0.5) / n) ** 2


def simulation_verdict(
    b,
    device_mass,
    stiffness,
    damping,
    time_step,
    sampling,
    method,
    operator=None,
    settings=None,
):
    """Judge stability at ``b`` from the energy of a Drake simulation.

    Parameters
    ----------
    b, device_mass, stiffness, damping, time_step, sampling, method
        As in :func:`~teleop_drake.haptics.critical.closed_loop_eigenvalues`.
    operator : OperatorConfig, TransferFunction or None
        The grasping hand. The energy of a transfer-function hand counts its
        mass and static stiffness, not its internal states. Those states
        still act through ``v`` and the springs, which the energy observes.
    settings : SimulationSettings or None
        ``None``: defaults.

    Returns
    -------
    SimulationVerdict

    Notes
    -----
    The run simulates
    :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
    from a generic initial state, and records the loop energy ``E_k``
    (:func:`~teleop_drake.diagrams.haptic_rendering.haptic_energy`) at every
    sample. This is the physical energy of the device, the hand and the
    virtual springs, measured relative to the equilibrium family when velocity
    is sampled. Cut into windows of ``L`` samples, each window ``j`` gives a
    Hann-weighted mean ``Ē_j``, and ``g_j = ln(Ē_j / Ē_{j−1}) / (2L)``; window 0
    is transient and never used. The run stops when ``g_j`` and ``g_{j−1}``
    agree (``settings.agreement``, ``settings.resolution``), and the verdict
    is ``stable ⇔ g < 0``. If six windows pass without agreement, ``L`` is
    doubled, re-using the samples already simulated.

    Why the horizon is long enough. Once the faster modes have decayed, the
    energy of the dominant pair ``ρ e^{±jθ}`` is
    ``E_k = ρ^{2k} (α + β cos(2kθ + φ))`` with ``|β| ≤ α``. Equal Hann weights
    in every window give ``Ē_j / Ē_{j−1} = ρ^{2L} (1 + ε_j)``. The growth
    factor cancels exactly, and ``|ε_j| ≤ 2 |W(f)| ≈ 2/(π f (f² − 1))``, the
    Hann window's leakage at ``f = L·φ/(2π)`` energy oscillations per window,
    where ``φ = min(2θ mod 2π, 2π − 2θ mod 2π)``. For ``f = 10`` that is 6e-4,
    so ``ln ρ`` per sample is off by at most ``3e-4/L``.

    The first window is tied to the loop's slowest oscillation, the device on
    the virtual and hand springs at ``ω₀ = √((K + kh)/M)``:
    ``L = cycles · π/(ω₀ T)``. When the critical mode sits near the Nyquist
    frequency (``θ ≈ π``), the energy beats slowly and ``f`` is smaller than
    planned. The biases of consecutive windows then differ, the estimates
    disagree, and ``L`` doubles until they agree. Transients of the other
    modes bias ``g_j`` by a term that decays geometrically with ``j``; the
    same agreement test bounds it by about the difference of consecutive
    estimates.

    The critical mode's ``ln ρ`` changes with ``b`` at about ``T/(2M)`` per
    N·s/m. The agreement floor ``resolution · s · T/(2M)`` is therefore a
    resolution of ``resolution · s`` in ``b*`` (``s`` =
    :func:`~teleop_drake.haptics.critical.damping_scale`). With the defaults that is 1e-5 of
    ``KT/2 + |B|``.
    """
    settings = settings or SimulationSettings()
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, sampling, method, operator
    )
    b = check_real("b", b, low=0.0, unit="N·s/m")
    if float(settings.cycles) < 2 or int(settings.max_samples) < 4 * int(
        settings.min_window
    ):
        raise ValueError("settings need cycles ≥ 2 and max_samples ≥ 4 min_window")
    start = time.perf_counter()
    cfg = HapticRenderingConfig(
        device_mass=m,
        device_damping=b,
        stiffness=wall.stiffness,
        damping=wall.damping,
        time_step=wall.time_step,
        sampling=sampling,
        method=method,
        operator=operator,
        initial_state=list(settings.initial_state),
        device_model=settings.device_model,
        wall_state_offset=settings.wall_state_offset,
    )
    diagram, handles = MakeHapticRenderingDiagram(cfg)
    T = float(wall.time_step)
    substeps = settings.substeps
    if substeps is None:
        lam = float(np.max(np.abs(np.linalg.eigvals(handles.model.A))))
        substeps = max(1, math.ceil(lam * T / 0.05))
    sim = MakeHapticSimulator(diagram, handles, substeps=substeps)
    ctx = sim.get_mutable_context()
    M, kh = handles.model.moving_mass, handles.model.static_stiffness
    w0 = math.sqrt((float(wall.stiffness) + kh) / M)
    max_window = int(settings.max_window)
    L = max_window if w0 == 0 else math.ceil(settings.cycles * math.pi / (w0 * T))
    L = int(min(max(L, settings.min_window), max_window))
    floor = (
        float(settings.resolution)
        * damping_scale(wall.stiffness, wall.damping, T, m)
        * T
        / (2 * M)
    )
    lag = handles.force_lag
    energy = np.zeros(0)
    max_samples = int(settings.max_samples)

    def extend(n_target):
        """Simulate to sample ``n_target``; return an early-exit reason or None."""
        nonlocal energy
        while energy.size < n_target:
            n = min(n_target, energy.size + max(L, 256))
            sim.AdvanceTo(n * T)
            states = handles.device_log.FindLog(ctx).data()
            forces = handles.force_log.FindLog(ctx).data()[0]
            k = slice(energy.size, n)
            e = haptic_energy(
                cfg, states[0, k], states[1, k], forces[k.start + lag : n + lag]
            )
            energy = np.concatenate([energy, e])
            if not np.all(np.isfinite(e)) or np.max(e) > _EXIT * energy[0]:
                return "diverged"
            if np.max(e) < energy[0] / _EXIT:
                return "decayed"
        return None

    reason, g, stalled = "horizon", float("nan"), 0
    with np.errstate(all="ignore"):
        exit_reason = extend(4 * L)
        while exit_reason is None:
            n_w = energy.size // L
            weights = _hann(L)
            means = energy[: n_w * L].reshape(n_w, L) @ weights / weights.sum()
            rates = np.diff(np.log(means[1:])) / (2 * L)
            g = float(rates[-1])
            if abs(rates[-1] - rates[-2]) <= max(settings.agreement * abs(g), floor):
                reason = "converged"
                break
            stalled += 1
            if stalled >= 3 and 2 * L <= max_window:
                L, stalled = 2 * L, 0
                exit_reason = extend(max(4 * L, energy.size))
                continue
            if energy.size + L > max_samples:
                break
            exit_reason = extend(energy.size + L)
        if exit_reason is not None:
            reason, g = (
                exit_reason,
                (math.inf if exit_reason == "diverged" else -math.inf),
            )
    return SimulationVerdict(
        bool(g < 0), float(g), int(energy.size), L, reason, time.perf_counter() - start
    )


def simulated_critical_device_damping(
    device_mass,
    stiffness,
    damping,
    time_step,
    sampling,
    method,
    operator=None,
    *,
    rtol=1e-4,
    b_max=None,
    check_interval=False,
    settings=None,
    full_output=False,
):
    """:func:`~teleop_drake.haptics.critical.critical_device_damping` by Drake simulation.

    Parameters
    ----------
    device_mass, stiffness, damping, time_step, sampling, method, operator
        As in :func:`~teleop_drake.haptics.critical.critical_device_damping`:
        ``m`` (kg), the wall's ``K`` (N/m), ``B`` (N·s/m), ``T`` (s), the
        sampled signal, the wall's discretisation and the grasping hand.
    rtol : float
        Relative tolerance on ``b*``.
    b_max : float or None
        Top of the scan (N·s/m). Default ``10⁴ ×``
        :func:`~teleop_drake.haptics.critical.damping_scale`.
    check_interval : bool
        Keep scanning above ``b*`` (one run per grid point).
    settings : SimulationSettings or None
        ``None``: defaults.
    full_output : bool
        Return a :class:`~teleop_drake.haptics.critical.CriticalDamping`
        (with every run in ``verdicts``) instead of the float.

    Returns
    -------
    float or CriticalDamping
        ``b*`` (N·s/m), 0 or ``inf`` as for the eigenvalue solver.

    Notes
    -----
    The same scan as the eigenvalue solver, over ``b = s·2^j`` from
    ``2⁻¹⁰ s`` (one simulation per point), and Brent's method on the
    measured energy growth rate (:func:`simulation_verdict`). Early-exit
    verdicts (``±inf`` rates) are bisected until both ends are finite. The
    resolution is ``settings.resolution ×`` the damping scale ``s``.
    """
    start = time.perf_counter()
    m, wall = check_sampled_loop(
        device_mass, stiffness, damping, time_step, sampling, method, operator
    )
    scale = damping_scale(wall.stiffness, wall.damping, wall.time_step, m)
    b_max = (
        1e4 * scale
        if b_max is None
        else check_real("b_max", b_max, low=0.0, strict=True, unit="N·s/m")
    )
    rtol = check_real("rtol", rtol, low=0.0, strict=True)
    verdicts = []

    def rate(b):
        v = simulation_verdict(
            b,
            m,
            wall.stiffness,
            wall.damping,
            wall.time_step,
            sampling,
            method,
            operator,
            settings,
        )
        verdicts.append((b, v))
        return v.growth_rate

    out = critical_damping_scan(
        rate,
        scale * 2.0 ** np.arange(-10, 200, dtype=float),
        solver="simulation",
        resolution=float((settings or SimulationSettings()).resolution) * scale,
        rtol=rtol,
        check_interval=bool(check_interval),
        b_max=b_max,
        verdicts=verdicts,
        start=start,
    )
    return out if full_output else out.damping
