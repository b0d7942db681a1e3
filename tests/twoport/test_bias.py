"""BIAS tools (thesis §3.4–§3.7): Smith-chart maps, the region form of γe, searches.

The region form of the robust stability parameter (§3.6) is checked against
a brute-force minimum of the point form (3.15) over dense samples of the
impedance box, and the BIAS searches against boundary flips and the closed
form of the force–position architecture (§3.7.2).
"""

import numpy as np
import pytest
from twoport_helpers import EPS, complex_normal, random_network

from teleop_drake.twoport import (
    ImpedanceBox,
    TransferFunction,
    TwoPort,
    bias_parameter_bound,
    force_position,
    four_channel_network,
    impedance_circle,
    impedance_from_reflection,
    impedance_route,
    input_impedance,
    is_bias,
    llewellyn_eta,
    mass_damper_spring,
    max_stabilizing_stiffness,
    min_bias_damping,
    reactance_circle,
    reflection,
    region_robust_stability_parameter,
    robust_stability_parameter,
    stability_circle,
    transparency_optimized,
)
from teleop_drake.twoport._circles import Circles, region_gamma

S = TransferFunction([1.0, 0.0])  # the Laplace variable s

# §3.7.1: Zm = 0.7 s, Zs = 0.5 s (kg); §3.7.2 reuses them with new controllers.
ZM, ZS = 0.7 * S, 0.5 * S


@pytest.fixture(scope="module")
def force_position_tp():
    """FP architecture of §3.7.2, Cm = 0.1 + 6/s, Cs = 1300 + 250/s, 1..1000 rad/s."""
    omega = np.linspace(1.0, 1000.0, 1000)
    arch = force_position(
        ZM, ZS, TransferFunction.pd(0.1, 6.0), TransferFunction.pd(1300.0, 250.0)
    )
    return four_channel_network(omega, arch)


@pytest.fixture(scope="module")
def toc_no_acceleration_tp():
    """TOC without acceleration, §3.7.1 (Cm = 29.4 + 630/s, Cs = 1300 + 25000/s)."""
    omega = np.logspace(-3, 3, 300)
    arch = transparency_optimized(
        ZM,
        ZS,
        TransferFunction.pd(29.4, 630.0),
        TransferFunction.pd(1300.0, 25000.0),
        acceleration=False,
    )
    return four_channel_network(omega, arch)


# ------------------------------------------------------------ Smith-chart maps


@pytest.mark.parametrize("b", [1.0, 4.0])
def test_impedance_circle_eq_3_13(rng, b):
    """Z = B + jX for any X lies on |Γ - B/(B+1)| = 1/(B+1) (B normalised by b)."""
    damping = np.array([0.0, 0.3, 1.0, 7.0]) * b
    centre, radius = impedance_circle(damping, b)
    x = rng.normal(scale=5 * b, size=(50, 1))
    g = reflection(damping + 1j * x, b)
    # tolerance: one Möbius map and one subtraction, a few eps of |Γ| ≤ 1.
    np.testing.assert_allclose(
        abs(g - centre), np.broadcast_to(radius, g.shape), atol=1e-14
    )
    bn = damping / b
    # tolerance: the same rational expression, a few eps.
    np.testing.assert_allclose(centre, bn / (bn + 1), rtol=1e-15)
    with pytest.raises(
        ValueError, match="damping must be finite and > -wave_impedance"
    ):
        impedance_circle(-b, b)


@pytest.mark.parametrize("b", [1.0, 4.0])
def test_reactance_circle_eq_3_14(rng, b):
    """Z = R + jX for any R lies on |Γ - (1 + j/X)| = 1/|X| (X normalised by b)."""
    reactance = np.array([-3.0, -0.2, 0.5, 2.0]) * b
    centre, radius = reactance_circle(reactance, b)
    r = rng.exponential(scale=2 * b, size=(50, 1))
    g = reflection(r + 1j * reactance, b)
    # tolerance: few-eps Möbius map; centres up to |1 + j/0.2| ≈ 5 → 1e-14.
    np.testing.assert_allclose(
        abs(g - centre), np.broadcast_to(radius, g.shape), atol=1e-14
    )
    with pytest.raises(ValueError, match="reactance must be finite and non-zero"):
        reactance_circle(0.0, b)


def test_reflection_round_trip_and_limits(rng):
    b = 3.0
    z = complex_normal(rng, 100) * 5 + 2
    # tolerance: two Möbius maps; |Z| ≤ ~20, |Z ± b| ≥ ~0.1 → ~1e-13 relative.
    np.testing.assert_allclose(
        impedance_from_reflection(reflection(z, b), b), z, rtol=1e-12
    )
    # exact: the conventions Z = ∞ ↔ Γ = 1, Z = b ↔ Γ = 0
    assert reflection(np.inf, b) == 1 and impedance_from_reflection(1.0, b) == np.inf
    assert reflection(b, b) == 0


def test_mass_damper_spring_and_route(rng):
    omega = np.array([0.5, 2.0, 10.0])
    z = mass_damper_spring(omega, mass=[0.0, 0.2], damping=1.5, stiffness=[3.0, 0.0])
    assert z.shape == (3, 2)  # frequency first, then the broadcast parameters
    expected = np.stack([1.5 + 3.0 / (1j * omega), 0.2j * omega + 1.5], axis=1)
    np.testing.assert_allclose(z, expected, rtol=1e-15)  # same arithmetic, ≤ 1 ulp
    route = impedance_route(omega, 0.2, 1.5, 3.0, wave_impedance=2.0)
    # exact: the route is the reflection of the same impedance
    np.testing.assert_array_equal(
        route, reflection(mass_damper_spring(omega, 0.2, 1.5, 3.0), 2.0)
    )
    with pytest.raises(ValueError, match="stiffness must be finite"):
        mass_damper_spring(omega, stiffness=np.inf)


def test_box_rectangle():
    box = ImpedanceBox(damping=(1.0, 2.0), stiffness=(3.0, 5.0), mass=(0.1, 0.4))
    r_lo, r_hi, x_lo, x_hi = box.rectangle([2.0])
    assert (r_lo, r_hi) == (1.0, 2.0)  # exact: stored range
    # tolerance: one product and one quotient, ≤ 1 ulp each.
    np.testing.assert_allclose(
        [x_lo[0], x_hi[0]], [0.1 * 2 - 5 / 2, 0.4 * 2 - 3 / 2], rtol=1e-15
    )


# ------------------------------------------------------------ region form


def parameter_samples(lo, hi, n, scale):
    """n samples of [lo, hi] including both edges; [lo, ∞) via lo + scale·t/(1 - t) and ∞."""
    if lo == hi:
        return np.array([lo])
    if np.isinf(hi):
        t = np.linspace(0.0, 1.0, n)[:-1]
        return np.append(lo + scale * t / (1 - t), np.inf)
    return np.linspace(lo, hi, n)


def _impedances(r, x):
    """Z = r + jx, with Z = ∞ wherever r or x is infinite (all map to Γ = 1)."""
    inf = np.isinf(r) | np.isinf(x)
    return np.where(
        inf, np.inf + 0j, np.where(inf, 0.0, r) + 1j * np.where(inf, 0.0, x)
    )


def _edge_allowance(g, centre, o, rho):
    """Bound on γ(sample) - γ(p*) for a stationary point p* of γ along one edge.

    ``g`` (n_freq, n): the samples along one edge, in order, on the circle
    |Γ - o| = rho. On that circle |Γ - c|² = |o - c|² + rho² +
    2 rho |o - c| cos φ (φ measured from the direction of c - o), so γ is
    stationary at φ = 0 or π and a sample within half the largest angular
    gap Δ of it differs by at most 2 rho |o - c| (1 - cos(Δ/2))
    = 4 rho |o - c| sin²(Δ/4) (the form evaluated, free of cancellation).
    """
    if g.shape[1] < 2:
        return np.zeros(g.shape[0])
    phi = np.unwrap(np.angle(g - o[:, None]), axis=1)
    gap = abs(np.diff(phi, axis=1)).max(axis=1)
    return 4 * rho * abs(o - centre) * np.sin(gap / 4) ** 2


def sampled_gamma(tp, box, n=81):
    """Brute-force min of the point form γe over a dense sample of the box.

    B, K and M are sampled on grids that include the range edges (and ∞ for
    unbounded ranges, the limit point Γ = 1). Returns the sampled minimum,
    a rigorous discretisation allowance and the ``centre_inside`` mask, all
    of shape (n_freq,). The exact minimiser p* of γe over
    the closed Γ-region is (i) a corner or Γ = 1 (sampled exactly), (ii) an
    interior point, only if De > 0 and ce lies in the region (then
    γe = -re², flagged in ``centre_inside`` and checked separately), or
    (iii) a stationary point of γe on one of the four edge arcs, within
    ``_edge_allowance`` of the nearest sample on that edge.
    """
    b = tp.wave_impedance
    # unbounded ranges are sampled on the scale of b (ω ≈ 1 rad/s here)
    # (when K and M both vary, their sum-set already gives ~n²/4 values of
    # Im Z, so each needs only n/2 samples)
    n_x = (
        n
        if box.stiffness[0] == box.stiffness[1] or box.mass[0] == box.mass[1]
        else n // 2 + 1
    )
    bs = parameter_samples(*box.damping, n, b)
    ks = parameter_samples(*box.stiffness, n_x, b)
    ms = parameter_samples(*box.mass, n_x, b)
    w = tp.omega[:, None, None]
    kf, mf = np.where(np.isinf(ks), 0.0, ks), np.where(np.isinf(ms), 0.0, ms)
    # Im Z = M ω - K/ω on the (K, M) grid; -∞ for K = ∞, +∞ for M = ∞ (the
    # (∞, ∞) pair is Z = ∞ either way).
    x = mf[None, None, :] * w - kf[None, :, None] / w
    x = np.where(np.isinf(ks)[None, :, None], -np.inf, x)
    x = np.where(np.isinf(ms)[None, None, :], np.inf, x)
    x = x.reshape(tp.n_freq, -1)
    z = _impedances(bs[None, :, None], x[:, None, :])  # (n_freq, nB, nK·nM)
    gamma = robust_stability_parameter(tp, z).reshape(tp.n_freq, -1)

    sc = stability_circle(tp)
    c = sc.centre
    xs = np.sort(x, axis=1)
    allowance = np.zeros(tp.n_freq)
    for r in {box.damping[0], box.damping[1]}:  # constant-resistance edges
        if np.isfinite(r):
            g = reflection(_impedances(np.full_like(xs, r), xs), b)
            rn = r / b
            o, rho = np.full(tp.n_freq, rn / (rn + 1)), 1 / (rn + 1)
            allowance = np.maximum(allowance, _edge_allowance(g, c, o, rho))
    for xe in (xs[:, 0], xs[:, -1]):  # constant-reactance edges
        if not np.all(np.isfinite(xe)):
            continue  # collapses to Γ = 1
        g = reflection(_impedances(bs[None, :], xe[:, None]), b)
        xn = xe / b
        line = xn == 0  # real-axis segment
        xsafe = np.where(line, 1.0, xn)
        arc = _edge_allowance(g, c, 1 + 1j / xsafe, 1 / abs(xsafe))
        seg = (abs(np.diff(g, axis=1)).max(axis=1) / 2) ** 2 if g.shape[1] > 1 else 0.0
        allowance = np.maximum(allowance, np.where(line, seg, arc))

    zc = impedance_from_reflection(c, b)
    centre_inside = (
        (sc.d > 0)
        & np.isfinite(zc)
        & (zc.real >= box.damping[0])
        & (zc.real <= box.damping[1])
        & (zc.imag >= xs[:, 0])
        & (zc.imag <= xs[:, -1])
    )
    return gamma.min(axis=1), allowance, centre_inside


def rounding_scale(tp):
    """Round-off scale of γe, shape (n_freq,).

    γe is a difference of numbers of size 1 + |ce|² + re²; the circle data
    and the expanded point form carry the cancellations of
    De = |S22|² - |Δ|² and 1 - |S11|², relative eps (1 + |S11|² + |S22|² +
    |Δ|²)/|De|.
    """
    sc = stability_circle(tp)
    s = tp.s
    s11, s22 = s[:, 0, 0], s[:, 1, 1]
    delta = s11 * s22 - s[:, 0, 1] * s[:, 1, 0]
    cancel = 1 + (1 + abs(s11) ** 2 + abs(s22) ** 2 + abs(delta) ** 2) / abs(sc.d)
    return (1 + abs(sc.centre) ** 2 + sc.radius**2) * cancel


def random_network_near_unit_frequency(rng, n_freq, b=1.0):
    """Random MSN (twoport_helpers.random_network) on ω ∈ [0.5, 2] rad/s.

    The network data do not depend on ω; keeping ω near 1 rad/s lets one
    (K, M) grid sample Im Z = M ω - K/ω finely at every frequency.
    """
    return random_network(rng, np.linspace(0.5, 2.0, n_freq), b)


BOXES = {
    "finite": ImpedanceBox((0.2, 3.0), (0.0, 2.0), (0.0, 0.5)),
    "infinite stiffness": ImpedanceBox((0.5, 2.0), (0.3, np.inf), (0.0, 0.0)),
    "infinite mass": ImpedanceBox((0.0, 1.5), (0.0, 0.5), (0.2, np.inf)),
    "infinite damping": ImpedanceBox((1.0, np.inf), (0.0, 1.0), (0.0, 1.0)),
    "damper-spring family": ImpedanceBox((0.3, np.inf), (0.0, np.inf), (0.0, 0.0)),
    "all passive": ImpedanceBox((0.0, np.inf), (0.0, np.inf), (0.0, np.inf)),
    "fixed damping": ImpedanceBox((0.7, 0.7), (0.0, 3.0), (0.0, 0.0)),
    "dampers only": ImpedanceBox((0.0, 4.0), (0.0, 0.0), (0.0, 0.0)),
    "fixed reactance": ImpedanceBox((0.1, 2.0), (1.0, 1.0), (0.4, 0.4)),
}


@pytest.mark.parametrize("b", [1.0, 2.5])
@pytest.mark.parametrize("name", list(BOXES))
def test_region_form_is_min_over_box(rng, name, b):
    box = BOXES[name]
    tp = random_network_near_unit_frequency(rng, 24, b)
    sc = stability_circle(tp)
    assert np.any(sc.d > 0) and np.any(sc.d < 0)  # both circle orientations are tested
    region = region_robust_stability_parameter(tp, box)
    sampled, allowance, inside = sampled_gamma(tp, box)
    # tolerance: 64 eps of the round-off scale of γe (rounding_scale).
    tiny = 64 * EPS * rounding_scale(tp)
    # The region value is the exact minimum, so it lies below every sample ...
    assert np.all(region <= sampled + tiny)
    # ... and (away from an interior minimiser) at most the rigorous
    # second-order discretisation allowance of sampled_gamma below them.
    assert np.all((region >= sampled - allowance - tiny)[~inside])
    # An interior minimiser (De > 0, ce in the region) gives exactly -re².
    np.testing.assert_array_less(abs(region + sc.radius**2)[inside], tiny[inside])
    # The allowance is small enough for the comparison to mean something
    # (a first-order Lipschitz bound would be ~1 at these Γ spacings ~0.03):
    # ≪ 1 typically and ≪ the size 1 + |ce|² + re² of γe everywhere.
    assert np.median(allowance) < 1e-2
    assert np.all(allowance < 5e-3 * (1 + abs(sc.centre) ** 2 + sc.radius**2))
    # dispatch from the point-form entry point
    np.testing.assert_array_equal(robust_stability_parameter(tp, box), region)  # exact


def test_reactance_arcs_are_needed_only_where_sigma_re_c_minus_1_is_negative(rng):
    """region_gamma skips the constant-reactance arcs where σ Re(c − 1) ≥ 0.

    There their range test cannot pass, so γe with the arcs evaluated at every
    entry is bit-identical (the arithmetic per entry is the same); with no
    arc entries at all it is not (the arcs do hold candidates).
    """
    n_freq, n_gain = 120, 9
    omega = np.geomspace(0.1, 100.0, n_freq)
    centre = 1.5 * complex_normal(rng, (n_freq, n_gain))
    radius = np.abs(rng.normal(size=(n_freq, n_gain)))
    d = rng.normal(size=(n_freq, n_gain))
    circ = Circles(centre, radius, d)
    every = Circles(centre, radius, d)
    every.select_arc_entries(np.arange(n_freq * n_gain))
    none = Circles(centre, radius, d)
    none.select_arc_entries([])
    assert 0 < circ.arc_index.size < n_freq * n_gain
    arcs_matter = False
    for box in BOXES.values():
        r_lo, r_hi, x_lo, x_hi = box.rectangle(omega)
        args = (r_lo, r_hi, x_lo[:, np.newaxis], x_hi[:, np.newaxis])
        got = region_gamma(circ, *args)
        full = region_gamma(every, *args)
        assert np.array_equal(got, full) and np.array_equal(
            np.signbit(got), np.signbit(full)
        ), box
        arcs_matter |= not np.array_equal(region_gamma(none, *args), full)
    assert arcs_matter


@pytest.mark.parametrize("b", [1.0, 2.5])
def test_single_impedance_box_equals_point_form(rng, b):
    tp = random_network_near_unit_frequency(rng, 40, b)
    for damping, stiffness, mass in [
        (0.7, 2.0, 0.3),
        (0.0, 0.0, 0.0),
        (1.3, 0.0, 0.0),
        (0.2, 0.5, 0.0),
    ]:
        box = ImpedanceBox((damping, damping), (stiffness, stiffness), (mass, mass))
        point = robust_stability_parameter(
            tp, mass_damper_spring(tp.omega, mass, damping, stiffness)
        )
        # tolerance: 64 eps of the round-off scale of γe (rounding_scale).
        np.testing.assert_array_less(
            abs(region_robust_stability_parameter(tp, box) - point),
            64 * EPS * rounding_scale(tp),
        )


def test_region_form_on_thesis_network(force_position_tp):
    """Region form ≤ every point of the §3.7.2 box 0 ≤ Be ≤ 10, 0 ≤ Ke ≤ 264."""
    tp = force_position_tp
    box = ImpedanceBox((0.0, 10.0), (0.0, 264.0))
    region = region_robust_stability_parameter(tp, box)
    bs, ks = np.linspace(0, 10, 21), np.linspace(0, 264, 23)
    z = bs[None, :, None] + ks[None, None, :] / (1j * tp.omega[:, None, None])
    sampled = robust_stability_parameter(tp, z).reshape(tp.n_freq, -1).min(axis=1)
    # tolerance: 64 eps of the round-off scale of γe (rounding_scale; De is
    # as small as ~6e-6 near 1000 rad/s, which costs ~1e-10 there).
    assert np.all(region <= sampled + 64 * EPS * rounding_scale(tp))
    # the binding corner of the box is (Be, Ke) = (0, 264) (thesis §3.7.2):
    # there the region equals the point form to round-off.
    corner = robust_stability_parameter(tp, 264.0 / (1j * tp.omega))
    i = np.argmin(region)
    # tolerance: exact min over the box vs. the same point (rounding_scale).
    assert abs(region[i] - corner[i]) <= 64 * EPS * rounding_scale(tp)[i]


def test_fp_specific_environment_is_stable(force_position_tp):
    """§3.7.2, fig. 3.14: γe > 0 ∀ω for Ze = 10 + 0.7/s although η < 1 (fig. 3.15(b))."""
    tp = force_position_tp
    gamma = robust_stability_parameter(tp, 10.0 + 0.7 / (1j * tp.omega))
    assert np.all(gamma > 0)  # stable with every passive operator
    eta = llewellyn_eta(tp)
    # fig. 3.15(b)-top: η dips to ≈ 0.93 (axis 0.92–1.02, two printed digits)
    assert 0.92 < eta.min() < 0.95


# ------------------------------------------------------------ BIAS searches


def fp_re_zin(k, omega):
    """Closed-form Re Zin of the §3.7.2 FP network for Ze = K/s (Be = 0).

    Zin = Zcm + Cs Ze/(Zcs + Ze) with Zcm = 0.7s + 0.1 + 6/s, Cs = 1300 + 250/s,
    Zcs + Ze = 1300 + jX, X = 0.5ω - (250 + K)/ω, Cs Ze = -250K/ω² - j1300K/ω;
    the real part of Cs Ze (1300 - jX)/(1300² + X²) is
    -1300 K (250/ω² + X/ω)/(1300² + X²) = -1300 K (0.5 - K/ω²)/(1300² + X²).
    """
    x = 0.5 * omega - (250.0 + k) / omega
    return 0.1 - 1300.0 * k * (0.5 - k / omega**2) / (1300.0**2 + x**2)


def test_fp_closed_form_matches_network(force_position_tp, rng):
    tp = force_position_tp
    k = rng.uniform(0, 2000, 5)
    zin = input_impedance(tp, k[None, :] / (1j * tp.omega[:, None]))
    # tolerance: Re Zin = 0.1 - (a term up to ~0.1): absolute round-off of
    # h-products of size ≤ 1e3·|Ze| is ≲ 1e3·eps·|Zin| ≈ 1e-10 N·s/m.
    np.testing.assert_allclose(
        zin.real, fp_re_zin(k[None, :], tp.omega[:, None]), rtol=0, atol=1e-10
    )


def test_max_stabilizing_stiffness_matches_closed_form(force_position_tp):
    """K_max for 0 ≤ Be ≤ 10 (§3.7.2, thesis value 264 N/m) by bisection on Re Zin."""
    tp = force_position_tp
    bound = max_stabilizing_stiffness(tp, damping=(0.0, 10.0))

    def worst(k):
        return fp_re_zin(k, tp.omega).min()

    ks = np.arange(0.0, 2000.0, 1.0)
    first_bad = np.argmax([worst(k) < 0 for k in ks])
    assert first_bad > 0  # the scan starts BIAS and finds a violation
    lo, hi = ks[first_bad - 1], ks[first_bad]
    while hi - lo > 1e-10 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst(mid) >= 0 else (lo, mid)
    # tolerance: the library stops where γe ≥ -1e-9 (is_bias atol), which
    # moves the root by ~1e-9/|dγe/dK| ≈ 1e-7 N/m, plus its 1e-10 bisection.
    assert bound.value == pytest.approx(lo, rel=1e-6)
    # thesis §3.7.2 prints 264 N/m (3 significant digits; its grid differs).
    assert bound.value == pytest.approx(264.0, rel=5e-3)
    assert bound.omega_critical == tp.omega[np.argmin(fp_re_zin(lo, tp.omega))]


def test_is_bias_flips_at_max_stiffness(force_position_tp):
    tp = force_position_tp
    k = max_stabilizing_stiffness(tp, damping=(0.0, 10.0)).value
    assert is_bias(tp, ImpedanceBox((0.0, 10.0), (0.0, k * (1 - 1e-6))))
    assert is_bias(tp, ImpedanceBox((0.0, 10.0), (0.0, k)))  # the bound itself is BIAS
    assert not is_bias(tp, ImpedanceBox((0.0, 10.0), (0.0, k * (1 + 1e-4))))


def test_is_bias_flips_at_min_damping(toc_no_acceleration_tp):
    """TOC without acceleration: damper–spring family BIAS above B_min (§3.7.1)."""
    tp = toc_no_acceleration_tp
    b_min = min_bias_damping(tp).value
    assert 1.0 < b_min < 2.0  # thesis: ≈ 1.45 N·s/m on its grid up to 1000 rad/s
    assert is_bias(tp, ImpedanceBox((b_min * (1 + 1e-6), np.inf), (0.0, np.inf)))
    assert not is_bias(tp, ImpedanceBox((b_min * (1 - 1e-4), np.inf), (0.0, np.inf)))


def test_no_finite_damping_when_any_mass_is_allowed(toc_no_acceleration_tp):
    """With masses allowed, TOC without acceleration has no BIAS damping bound.

    Checked without the region code: for each damping some mass–damper point
    has Re Zin < 0 (so |Γin| > 1).
    """
    tp = toc_no_acceleration_tp
    assert min_bias_damping(tp, mass=(0.0, np.inf)).value == np.inf
    masses = np.logspace(-4, 4, 200)
    for damping in (10.0, 100.0, 1000.0):
        z = mass_damper_spring(tp.omega, mass=masses, damping=damping)
        assert input_impedance(tp, z).real.min() < -1.0


def test_bound_search_rejects_infeasible_start(force_position_tp):
    with pytest.raises(ValueError, match="not BIAS; no bound exists"):
        bias_parameter_bound(
            force_position_tp,
            lambda k: ImpedanceBox((0.0, 10.0), (5000.0, 5000.0 + k)),
            grows=True,
            start=0.0,
            limit=1e4,
        )


def test_search_returns_inf_when_never_violated():
    """A passive network (S = 0.5 I) is BIAS for every passive box."""
    tp = TwoPort.from_scattering(
        np.logspace(-1, 1, 20), 0.5 * np.tile(np.eye(2, dtype=complex), (20, 1, 1))
    )
    assert max_stabilizing_stiffness(tp, damping=(0.0, 1.0), limit=1e3).value == np.inf


# ------------------------------------------------------------ error paths


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"damping": (2.0, 1.0)}, "damping must satisfy 0 ≤ low ≤ high"),
        ({"damping": (-1.0, 1.0)}, "damping must satisfy 0 ≤ low ≤ high"),
        ({"stiffness": (np.nan, 1.0)}, "stiffness must satisfy 0 ≤ low ≤ high"),
        ({"stiffness": (np.inf, np.inf)}, "stiffness must satisfy .*finite low"),
        ({"mass": (0.5, 0.1)}, "mass must satisfy 0 ≤ low ≤ high"),
        ({"mass": (1.0,)}, r"mass must be a \(low, high\) pair"),
        ({"mass": 3.0}, r"mass must be a \(low, high\) pair"),
    ],
)
def test_bad_box_ranges(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ImpedanceBox(**kwargs)


def test_region_form_needs_a_box(force_position_tp):
    with pytest.raises(TypeError, match="box must be an ImpedanceBox"):
        region_robust_stability_parameter(force_position_tp, (0.0, 1.0))
