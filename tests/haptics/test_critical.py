"""Critical device damping of the sampled virtual wall.

Eigenvalues vs Drake, closed forms, worst hands.

References: thesis §6.3 (figs. 6.1 and 6.4; (6.5)–(6.7), (6.14)–(6.17)). The
released-device thresholds are derived in
:mod:`teleop_drake.haptics.critical` from the characteristic polynomials,
using the Jury test.
"""

import itertools
import math
import time

import numpy as np
import pytest
from scipy.optimize import brentq

from teleop_drake.haptic_stability import (
    SimulationSettings,
    simulated_critical_device_damping,
    simulation_verdict,
)
from teleop_drake.haptics import critical
from teleop_drake.haptics.critical import (
    StabilityIntervalWarning,
    closed_loop_eigenvalues,
    closed_loop_spectral_radius,
    critical_device_damping,
    released_position_bd_threshold,
    released_velocity_threshold,
    worst_passive_operator,
)
from teleop_drake.manipulator_models import OperatorConfig
from teleop_drake.twoport.fourchannel import TransferFunction

BD, TU = "backward_difference", "tustin"
HAND = OperatorConfig(mass=0.2, damping=0.5, stiffness=500.0)  # a lightly damped grasp

# (m kg, K N/m, B N·s/m, T s, sampling, method, hand); every set has 0 < b* < ∞.
# The default tier keeps one set of each (sampling, method, hand) combination and
# the edge cases; the other sets of a combination run in the slow tier.
_SLOW = pytest.mark.slow
AGREEMENT_SETS = [
    pytest.param((0.1, 1e4, 0.0, 1e-3, "position", BD, None), marks=_SLOW),
    pytest.param((0.1, 1e3, 0.0, 1e-3, "position", BD, None), marks=_SLOW),
    pytest.param((1.0, 1e4, 2.0, 1e-3, "position", BD, None), marks=_SLOW),
    pytest.param((0.1, 1e4, 2.0, 1e-3, "position", BD, HAND), marks=_SLOW),
    (1.0, 1e4, 20.0, 5e-3, "position", BD, None),  # thesis fig. 6.6 wall (T = 5 ms)
    (1.0, 1e4, 20.0, 5e-3, "position", BD, HAND),
    (1.0, 1e4, 0.0, 5e-3, "position", TU, HAND),  # B = 0: the Tustin wall is the gain K
    pytest.param((0.1, 1e4, 2.0, 1e-3, "velocity", TU, None), marks=_SLOW),
    pytest.param((1.0, 1e4, 0.0, 1e-3, "velocity", TU, HAND), marks=_SLOW),
    (1.0, 1e4, 20.0, 5e-3, "velocity", TU, None),
    (0.1, 1e4, 20.0, 5e-3, "velocity", TU, HAND),
    (0.1, 1e4, 20.0, 5e-3, "velocity", BD, None),  # (6.15) says any b > 0; it is not
]


def _id(case):
    m, K, B, T, s, meth, hand = case
    return (
        f"{s[:3]}-{meth[:2]}-m{m:g}-K{K:g}-B{B:g}-T{T:g}-{'hand' if hand else 'free'}"
    )


@pytest.mark.parametrize("case", AGREEMENT_SETS, ids=_id)
def test_eigenvalue_and_simulation_solvers_agree(case):
    """Done-when: both methods agree to 1e-3 relative (measured: ≤ 1.1e-5).

    The simulation solver's own tolerance is 1e-4 (Brent on the measured
    growth rate), and its growth-rate bias is at most 3e-4/L per sample for
    Hann windows of 10 energy cycles (``simulation_verdict`` Notes). That is
    below 1e-5 relative in ``b`` for these sets. So 1e-3 holds with a margin
    of 10 or more.
    """
    eig = critical_device_damping(*case, full_output=True)
    sim = simulated_critical_device_damping(*case, full_output=True)
    assert 0 < eig.damping < math.inf and eig.interval
    rel = abs(sim.damping - eig.damping) / eig.damping
    assert rel <= 1e-3, (
        f"eigenvalue b* = {eig.damping:.7g}, simulation b* = {sim.damping:.7g}"
    )
    assert all(
        v.reason in ("converged", "horizon", "diverged", "decayed")
        for _, v in sim.verdicts
    )


@pytest.mark.parametrize("m", [0.05, 0.1, 1.0, 10.0])
@pytest.mark.parametrize("B", [0.0, 2.0, 10.0])
def test_released_position_bd_matches_jury_threshold(m, B):
    """Eigenvalue solver vs the Jury conditions of the cubic (no eigenvalues used)."""
    K, T = 1e4, 1e-3
    b_eig = critical_device_damping(m, K, B, T, "position", BD)
    b_jury = released_position_bd_threshold(m, K, B, T)
    # both are roots of exact smooth conditions, so they agree to round-off. The
    # eigen root's error is ~1e-16/(dρ/db) with dρ/db ≈ T/2m, 1e-10 relative at most
    assert b_eig == pytest.approx(b_jury, rel=1e-9)


def test_released_position_bd_closed_form_without_damper():
    """B = 0: K T = b δ (1 − e^{−δ})/(1 − e^{−δ} − δ e^{−δ}), δ = bT/m → b* ≈ (KT/2)(1 − δ/6)."""
    for m, K, T in [(0.1, 1e4, 1e-3), (1.0, 1e3, 1e-3), (0.3, 2e4, 5e-3)]:

        def condition(b, m=m, K=K, T=T):
            d = b * T / m
            return (
                b * d * -math.expm1(-d) / (-math.expm1(-d) - d * math.exp(-d)) - K * T
            )

        b_closed = brentq(condition, 1e-6, K * T, xtol=1e-300, rtol=1e-15)
        assert released_position_bd_threshold(m, K, 0.0, T) == pytest.approx(
            b_closed, rel=1e-12
        )
        assert critical_device_damping(m, K, 0.0, T, "position", BD) == pytest.approx(
            b_closed, rel=1e-9
        )
        d = b_closed * T / m
        # first-order expansion: the O(δ²) remainder is below δ² (checked for δ ≤ 0.4)
        assert b_closed == pytest.approx(K * T / 2 * (1 - d / 6), abs=K * T / 2 * d**2)


def test_released_position_bd_tends_to_colgate_minus_2b():
    """T → 0 with KT fixed: the released device needs KT/2 − B, not Colgate's KT/2 + B (6.6)."""
    B, m = 2.0, 1.0
    for T in (1e-3, 2e-4, 4e-5):
        K = 10.0 / T  # KT/2 − B = 3 N·s/m throughout
        b = released_position_bd_threshold(m, K, B, T)
        # first-order correction: measured (b − 3)/3 ≈ 0.83 δ with δ = bT/m
        assert b == pytest.approx(K * T / 2 - B, rel=b * T / m)


@pytest.mark.parametrize("method", [BD, TU])
@pytest.mark.parametrize(
    "m, K, B, T",
    [
        (0.1, 1e4, 20.0, 5e-3),
        (0.05, 1e4, 20.0, 5e-3),
        (0.01, 1e3, 20.0, 5e-3),
        (0.02, 2e3, 10.0, 5e-3),
        (0.1, 1e4, 2.0, 1e-3),
    ],
)
def test_released_velocity_closed_forms(m, K, B, T, method):
    """BD: b = (KT/2 + B) tanh(bT/2m); Tustin: max(KT/2 − B, root of b = B tanh(bT/2m))."""
    closed = released_velocity_threshold(m, K, B, T, method)
    eig = critical_device_damping(m, K, B, T, "velocity", method)
    # exact conditions, round-off only
    assert eig == pytest.approx(closed, rel=1e-9, abs=1e-12)


def test_velocity_bd_contradicts_6_15():
    """Thesis (6.15): every b > 0 is stable. The exact loop needs b > 24.8 N·s/m here."""
    m, K, B, T = 0.1, 1e4, 20.0, 5e-3
    assert (K * T / 2 + B) * T > 2 * m
    b_star = critical_device_damping(m, K, B, T, "velocity", BD)
    assert b_star == pytest.approx(24.8035123, rel=1e-8)  # closed form above
    assert closed_loop_spectral_radius(0.5 * b_star, m, K, B, T, "velocity", BD) > 1
    v = simulation_verdict(0.5 * b_star, m, K, B, T, "velocity", BD)
    assert not v.stable


def test_position_tustin_is_never_stable():
    """(6.7) promises b > KT/2 − B. The Tustin pole at −1 leaves the unit circle for any b > 0."""
    m, K, B, T = 1.0, 1e4, 20.0, 1e-3
    # b = 0: the ZOH sampling zero of 1/(m s²) at −1 cancels the pole exactly
    assert closed_loop_spectral_radius(
        0.0, m, K, B, T, "position", TU
    ) == pytest.approx(1.0, abs=1e-13)
    for b in (0.1, 1.0, 10.0, 100.0):
        ev = closed_loop_eigenvalues(b, m, K, B, T, "position", TU)
        lead = ev[np.argmax(np.abs(ev))]
        assert abs(lead) > 1 and lead.real < -1 and abs(lead.imag) < 1e-12, (b, ev)
    assert critical_device_damping(m, K, B, T, "position", TU) == math.inf
    v = simulation_verdict(10.0, m, K, B, T, "position", TU)
    assert not v.stable and v.growth_rate == pytest.approx(
        math.log(closed_loop_spectral_radius(10.0, m, K, B, T, "position", TU)),
        rel=1e-2,
    )


def test_boundary_flips_the_verdict():
    """Just inside and just outside the critical damping (python-control style boundary test)."""
    case = (0.1, 1e4, 0.0, 1e-3, "position", BD)
    b = critical_device_damping(*case)
    assert closed_loop_spectral_radius(b * (1 - 1e-6), *case) > 1
    assert closed_loop_spectral_radius(b * (1 + 1e-6), *case) < 1
    assert not simulation_verdict(b * (1 - 1e-3), *case).stable
    assert simulation_verdict(b * (1 + 1e-3), *case).stable


def test_simulation_growth_rate_is_log_radius():
    """The Hann-averaged energy growth measures ln ρ per sample (Notes of simulation_verdict)."""
    case = (1.0, 1e4, 2.0, 1e-3, "position", BD, HAND)
    for b in (2.0, 2.5, 3.0):
        v = simulation_verdict(b, *case)
        log_rho = math.log(closed_loop_spectral_radius(b, *case))
        assert v.growth_rate == pytest.approx(log_rho, rel=1e-3), (b, v)
        assert v.stable == (log_rho < 0)


def test_drift_mode_of_velocity_sampling_is_deflated():
    """Velocity sampling + hand spring: an equilibrium family at z = 1, removed exactly once."""
    args = (3.0, 1.0, 1e4, 0.0, 1e-3, "velocity", TU, HAND)
    ev = closed_loop_eigenvalues(*args)
    assert ev.size == 2  # [x, v] + wall − the drift mode
    assert np.min(np.abs(ev - 1)) > 1e-3
    released = closed_loop_eigenvalues(3.0, 1.0, 1e4, 0.0, 1e-3, "velocity", TU)
    assert released.size == 2  # position integrator removed instead


def test_transfer_function_hand_equals_operator_params():
    tf = TransferFunction([HAND.mass, HAND.damping, HAND.stiffness], [1.0, 0.0])
    for sampling, method in [("position", BD), ("velocity", TU), ("velocity", BD)]:
        a = closed_loop_spectral_radius(
            3.0, 0.1, 1e4, 2.0, 1e-3, sampling, method, HAND
        )
        b = closed_loop_spectral_radius(3.0, 0.1, 1e4, 2.0, 1e-3, sampling, method, tf)
        assert a == pytest.approx(b, rel=1e-12)


def test_hand_with_internal_dynamics_agrees():
    """Zh = 0.1 s + Maxwell element (2 N·s/m in series with 500 N/m): a state the energy omits."""
    maxwell = TransferFunction([0.1, 0.0]) + TransferFunction(
        [500.0 * 2.0], [2.0, 500.0]
    )
    case = (0.1, 1e4, 2.0, 1e-3, "position", BD, maxwell)
    eig = critical_device_damping(*case)
    sim = simulated_critical_device_damping(*case)
    assert eig == pytest.approx(1.93858445, rel=1e-7)  # below the released 3.07
    assert sim == pytest.approx(eig, rel=1e-3)  # measured 2.4e-5


def test_worst_operator_is_at_least_the_released_device():
    m, K, B, T = 1.0, 1e4, 20.0, 1e-3
    for sampling, method, b in [("position", BD, 25.5), ("velocity", TU, 8.0)]:
        released = closed_loop_spectral_radius(b, m, K, B, T, sampling, method)
        op, rho = worst_passive_operator(
            b, m, K, B, T, sampling, method, harmonics=1, n_random=0, maxiter=150
        )
        assert rho >= released
        if op is not None:
            assert rho == pytest.approx(
                closed_loop_spectral_radius(b, m, K, B, T, sampling, method, op),
                rel=1e-12,
            )


def test_worst_operator_destabilises_velocity_bd():
    """A lightly damped hand resonating above the Nyquist frequency defeats (6.15).

    The full search (``harmonics=4`` plus random starts) finds the resonance
    at 3 ω_N, an odd multiple, with ρ = 1.0017. This reduced search is
    faster and still finds a destabilising hand.
    """
    m, K, B, T, b = 1.0, 1e4, 20.0, 1e-3, 2.0
    assert closed_loop_spectral_radius(b, m, K, B, T, "velocity", BD) < 1
    op, rho = worst_passive_operator(
        b, m, K, B, T, "velocity", BD, harmonics=2, n_random=0, maxiter=300
    )
    assert rho > 1.0005, (op, rho)
    assert op.damping < 0.01 * b  # lightly damped
    resonance = math.sqrt(op.stiffness / (m + op.mass)) * T / math.pi
    assert resonance > 1, "the destabilising resonance is above the Nyquist frequency"


def test_non_interval_stable_set_is_reported(monkeypatch):
    """A synthetic ρ(b) stable on [1, 2] and [4, ∞): the scan warns and lists both runs."""

    def fake(b, *args):
        stable = 1.0 <= b <= 2.0 or b >= 4.0
        return np.array([-1e-3 if stable else 1e-3])

    monkeypatch.setattr(critical, "_increments", fake)
    with pytest.warns(StabilityIntervalWarning, match="not an interval"):
        r = critical_device_damping(
            1.0, 1e3, 0.0, 1e-3, "position", BD, b_max=100.0, full_output=True
        )
    assert r.damping == pytest.approx(1.0, rel=1e-3)
    assert len(r.stable_intervals) == 2 and r.interval is False


def test_stable_at_zero_and_timing_fields():
    r = critical_device_damping(1.0, 1e4, 20.0, 1e-3, "position", BD, full_output=True)
    assert r.damping == 0.0 and r.evaluations == 1
    t0 = time.perf_counter()
    v = simulation_verdict(1.0, 1.0, 1e4, 20.0, 1e-3, "position", BD)
    assert v.stable and 0 < v.elapsed <= time.perf_counter() - t0


def test_validation():
    good = (1.0, 1e4, 20.0, 1e-3, "position", BD)
    with pytest.raises(ValueError, match="rtol"):
        critical_device_damping(*good, rtol=0.0)
    with pytest.raises(ValueError, match="b must"):
        closed_loop_spectral_radius(-1.0, *good)
    with pytest.raises(ValueError, match="device_mass"):
        critical_device_damping(0.0, *good[1:])
    with pytest.raises(ValueError, match="sampling"):
        critical_device_damping(1.0, 1e4, 20.0, 1e-3, "force", BD)
    with pytest.raises(ValueError, match="time_step"):
        critical_device_damping(1.0, 1e4, 20.0, -1e-3, "position", BD)
    with pytest.raises(TypeError, match="operator"):
        critical_device_damping(*good, operator="hand")
    with pytest.raises(ValueError, match="passive"):
        closed_loop_spectral_radius(1.0, *good, TransferFunction([1.0], [1.0, -1.0]))
    with pytest.raises(ValueError, match="max_samples"):
        simulation_verdict(1.0, *good, settings=SimulationSettings(max_samples=10))
    with pytest.raises(ValueError, match="harmonics"):
        worst_passive_operator(1.0, *good, harmonics=0)
    with pytest.raises(ValueError, match="damping must be ≥ 0"):
        released_velocity_threshold(1.0, 1e4, -1.0, 1e-3, BD)


SWEEP = [
    case
    for case in itertools.product(
        (0.05, 0.1, 0.3, 1.0),
        (1e3, 1e4, 3e4),
        (0.0, 2.0, 20.0),
        (1e-3, 5e-3),
        (("position", BD), ("position", TU), ("velocity", BD), ("velocity", TU)),
        (None, HAND),
    )
]


@pytest.mark.slow
@pytest.mark.parametrize("device_model", ["continuous", "discrete"])
def test_solvers_agree_on_a_sweep(device_model):
    """576 combinations; each whose b* is resolvable is compared (about 2 min per device model).

    Sets with b* = ∞ (position-Tustin walls with B > 0) are skipped, because
    the simulation scan would run up to ``b_max``. Sets where the eigenvalue
    solver gives b* = 0 must give 0 in simulation too. For the rest the
    tolerance is 1e-3 relative. Sets with b* at or below 1e-3 of the damping
    scale get an absolute tolerance of 1e-3 × scale instead: degenerate
    edges such as ``BT = 2m``, where the energy growth resolution (1e-5 of
    the scale) dominates.
    """
    settings = SimulationSettings(device_model=device_model)
    worst, compared = 0.0, 0
    for m, K, B, T, (sampling, method), hand in SWEEP:
        case = (m, K, B, T, sampling, method, hand)
        eig = critical_device_damping(*case)
        if eig == math.inf:
            continue
        sim = simulated_critical_device_damping(*case, settings=settings)
        scale = critical.damping_scale(K, B, T, m)
        if eig <= 1e-3 * scale:
            assert sim <= 1e-3 * scale, (case, eig, sim)
            continue
        rel = abs(sim - eig) / eig
        worst, compared = max(worst, rel), compared + 1
        assert rel <= 1e-3, (case, eig, sim)
    assert compared >= 100 and worst <= 1e-3
