"""BIAS stability observer cores (thesis §9.2.1): margins, boxes, gain schedule.

* the precomputed margins equal the offline region γe of §3.6
  (:func:`region_robust_stability_parameter`), at ``P = 0`` and through the
  OA-ES circles of (4.4)–(4.6) against MSN+P, ``H + diag(P, 0)`` (4.13);
* on the §4.6 position–position family the OA margin of the whole passive
  box reproduces the largest stabilising gain ``Kc_max(P)`` of fig. 4.6;
* Hunt–Crossley linearisation (7.26) against finite differences, and the
  parameter-box enclosure against brute force;
* the gain schedule's invariants on seeded random margin sequences.
"""

import numpy as np
import pytest
from twoport_helpers import EPS, conversion_condition, random_network

from teleop_drake.systems.environments import HuntCrossleyConfig, hunt_crossley_force
from teleop_drake.twoport import (
    ImpedanceBox,
    TwoPort,
    four_channel_network,
    is_bias,
    position_position,
    region_robust_stability_parameter,
    stability_circle,
)
from teleop_drake.twoport import TransferFunction as T
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    GainSchedule,
    box_from_estimate,
    box_from_hunt_crossley,
    kv_from_hunt_crossley,
    sampled_network_delay,
)

THESIS_BAND = np.logspace(-3, 3, 200)  # rad/s, 0.001 < ω < 1000 (§4.5.1)
KC_GRID = np.linspace(1.0, 25000 / 630, 40)  # §4.6: Kc ∈ [1, 39.68]

BOXES = [
    ImpedanceBox(),  # free space: the single point Ze = 0 (Γe = -1)
    ImpedanceBox((0.2, 0.2), (1.0, 1.0)),  # one damper–spring
    ImpedanceBox((0.0, 3.0), (0.0, 10.0), (0.0, 1.0)),  # with a mass range
    ImpedanceBox((1.0, 2.0), (2.0, 5.0), (0.5, 0.5)),  # a fixed mass
    ImpedanceBox((0.0, 1.0), (3.0, 3.0)),  # a fixed stiffness: Im Ze = -3/ω
    ImpedanceBox((0.0, 0.0), (0.0, np.inf)),  # any spring (Γe on the unit circle)
    ImpedanceBox((0.5, np.inf), (0.0, np.inf)),  # unbounded: Ze = ∞ in the closure
    ImpedanceBox((0.0, np.inf), (0.0, 0.0), (0.0, np.inf)),  # any damper–mass
    ImpedanceBox((0.0, np.inf), (0.0, np.inf), (0.0, np.inf)),  # every passive Ze
]


def random_boxes(rng, n):
    """Boxes with random ranges; each range is a point with probability 1/2."""
    out = []
    for _ in range(n):
        lo = rng.uniform(0, 3, 3) * np.array([1.0, 5.0, 0.3])
        width = rng.uniform(0, 3, 3) * np.array([1.0, 5.0, 0.3]) * rng.integers(0, 2, 3)
        hi = lo + width
        out.append(ImpedanceBox((lo[0], hi[0]), (lo[1], hi[1]), (lo[2], hi[2])))
    return out


def offline(networks, box, p):
    """The offline region γe of MSN+P for every network, shape (n_freq, n_gain)."""
    return np.stack(
        [
            region_robust_stability_parameter(tp.with_operator_damping(p), box)
            for tp in networks
        ],
        axis=1,
    )


def pp_network(omega, kc):
    """§4.6 position–position law, Cm = 29.4 √Kc + 630 Kc/s, Cs = 1300 + 25000/s."""
    return four_channel_network(
        omega,
        position_position(
            T.mass_damper(0.7),
            T.mass_damper(0.5),
            T.pd(29.4 * np.sqrt(kc), 630 * kc),
            T.pd(1300, 25000),
        ),
    )


@pytest.fixture(scope="module")
def pp_family():
    nets = [pp_network(THESIS_BAND, k) for k in KC_GRID]
    return nets, BiasMarginEvaluator(nets, KC_GRID)


@pytest.mark.parametrize("b", [1.0, 3.7])
@pytest.mark.parametrize("p", [0.0, 0.3, 2.0, 17.0])
def test_margin_equals_offline_region_form(rng, b, p):
    """γe and its minimum equal the offline region form on random networks.

    Boxes: the fixed list (points, mass ranges, infinite bounds) and random
    ones. Tolerance 1e-9 relative to 1 + |γe|: the kernels differ only by
    round-off; the largest deviation seen is 1.4e-11 (P > 0: the OA-ES
    circle from the MSN's S against the circle of MSN+P's own S).
    """
    omega = np.logspace(-1, 1, 150)
    nets = [random_network(rng, omega, b) for _ in range(6)]
    ev = BiasMarginEvaluator(nets)
    for box in BOXES + random_boxes(rng, 25):
        ref = offline(nets, box, p)
        got = ev.gamma(box, p)
        assert got.shape == (omega.size, len(nets))
        np.testing.assert_array_less(
            np.abs(got - ref), 1e-9 * (1 + np.abs(ref)), err_msg=str(box)
        )
        mref = ref.min(axis=0)
        np.testing.assert_array_less(
            np.abs(ev.margin(box, p) - mref), 1e-9 * (1 + np.abs(mref))
        )


@pytest.mark.parametrize("p", [0.0, 10.0, 100.0, 268.0])
def test_margin_on_the_thesis_family_to_1e9(pp_family, p):
    """§4.6 P–P family, 40 gains × 200 frequencies on 0.001–1000 rad/s, KV box.

    The box is K = 1000 ± 3·100 N/m, B = 20 ± 3·5 N·s/m. Absolute tolerance
    1e-9 (the issue's "done when"); the γe deviations seen are ≤ 1.2e-10
    (P = 0, at γe = -8.5) and ≤ 7e-13 (P ≥ 10).
    """
    nets, ev = pp_family
    box = box_from_estimate(1000.0, 20.0, 100.0, 5.0, 3.0)
    ref = offline(nets, box, p)
    np.testing.assert_allclose(ev.gamma(box, p), ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ev.margin(box, p), ref.min(axis=0), rtol=0, atol=1e-9)


def test_margin_reuses_circles_only_at_the_same_operator_damping(pp_family):
    """Interleaved P on one evaluator: bit-identical to a fresh evaluator per call."""
    nets, ev = pp_family
    box = box_from_estimate(1000.0, 20.0, 100.0, 5.0, 3.0)
    for p in (10.0, 10.0, 0.0, 10.0, 268.0, 10.0):
        fresh = BiasMarginEvaluator(nets, KC_GRID).margin(box, p)
        np.testing.assert_array_equal(ev.margin(box, p), fresh)


def test_agreement_is_round_off_where_the_circle_is_nearly_a_line(pp_family):
    """All P: |Δγe| ≤ 64 eps κ (|c| + r)², the offline computation's own round-off.

    Where ``D`` (or ``Dhe``) crosses zero between grid points the circle is
    nearly a line and γe = d² − r² cancels: both the offline value and this
    one are then accurate to ~eps κ (|c| + r)² only, with κ the H → S
    conversion's condition (``conversion_condition``), and 1e-9 absolute is
    out of reach for any double-precision evaluation. Over this sweep the
    largest γe deviation is 1.0 (0.125 in the margin) at P = 1, Kc = 39.68,
    ω = 1.07e-3 rad/s, where r = 3.5e7; 5.7e-6 at P = 0.1 (r = 7.3e4). The
    largest |Δγe| / (eps κ (|c| + r)²) seen is 30.
    """
    nets, ev = pp_family
    box = box_from_estimate(1000.0, 20.0, 100.0, 5.0, 3.0)
    for p in np.concatenate([[1.0], np.logspace(-2, 2.5, 10)]):
        tps = [tp.with_operator_damping(p) for tp in nets]
        ref = np.stack(
            [region_robust_stability_parameter(tp, box) for tp in tps], axis=1
        )
        scale = np.stack(
            [
                (np.abs(c.centre) + c.radius) ** 2 * conversion_condition(tp)
                for tp in tps
                for c in [stability_circle(tp)]
            ],
            axis=1,
        )
        np.testing.assert_array_less(
            np.abs(ev.gamma(box, p) - ref), 64 * EPS * (1 + scale)
        )


@pytest.mark.parametrize(
    "p, stable_up_to", [(0.1, 1.0), (10.0, 3.98), (100.0, 18.85), (268.0, 39.68)]
)
def test_oa_margin_of_every_passive_environment_gives_fig_4_6(
    pp_family, p, stable_up_to
):
    """Absolute stability of MSN+P = BIAS of the whole passive box (§4.6, fig. 4.6).

    The closed form of the ch4 experiment, ``Kc_max(P) =
    ((bm1 ks + √(4 bs km1 ks P)) / (bs km1))²`` = 1.016, 4.010, 19.29, 43.80
    for P = 0.1, 10, 100, 268 N·s/m, puts the last stable candidate of the
    40-point grid at 1, 3.98, 18.85 and 39.68 (all). The margin of a
    stable gain is round-off (≤ 4e-13: the whole box touches Γe = 1 where
    |Γin| = 1), so the verdict uses is_bias's tolerance 1e-9.
    """
    nets, ev = pp_family
    every = ImpedanceBox((0.0, np.inf), (0.0, np.inf), (0.0, np.inf))
    m = ev.margin(every, p)
    stable = m >= -1e-9
    kc_max = ((29.4 * 25000 + np.sqrt(4 * 1300 * 630 * 25000 * p)) / (1300 * 630)) ** 2
    np.testing.assert_array_equal(stable, KC_GRID <= kc_max)
    assert KC_GRID[stable].max() == pytest.approx(stable_up_to, abs=5e-3)
    for i in (0, int(stable.sum()) - 1, min(int(stable.sum()), 39)):
        assert stable[i] == is_bias(nets[i].with_operator_damping(p), every)


def test_single_network_and_default_gains(rng):
    tp = random_network(rng, np.logspace(-1, 1, 20))
    ev = BiasMarginEvaluator(tp)
    assert ev.n_gain == 1 and ev.n_freq == 20 and ev.wave_impedance == 1.0
    np.testing.assert_array_equal(ev.gains, [0.0])
    box = ImpedanceBox((0.0, 1.0), (0.0, 2.0))
    assert ev.margin(box).shape == (1,)
    ev3 = BiasMarginEvaluator([tp, tp, tp])
    np.testing.assert_array_equal(ev3.gains, [0.0, 1.0, 2.0])
    # the same network three times gives three identical columns
    g = ev3.gamma(box, 0.5)
    np.testing.assert_array_equal(g[:, 0], g[:, 2])


def test_from_gain_family_builds_each_gain():
    omega = np.logspace(-1, 2, 30)
    ev = BiasMarginEvaluator.from_gain_family(
        lambda k: pp_network(omega, k), [1.0, 2.0]
    )
    np.testing.assert_array_equal(ev.gains, [1.0, 2.0])
    np.testing.assert_array_equal(ev.omega, omega)
    box = ImpedanceBox((0.0, 10.0), (0.0, 500.0))
    direct = region_robust_stability_parameter(pp_network(omega, 2.0), box)
    np.testing.assert_allclose(ev.gamma(box)[:, 1], direct, rtol=1e-12, atol=1e-12)


def test_evaluator_errors(rng):
    omega = np.logspace(-1, 1, 10)
    a = random_network(rng, omega)
    with pytest.raises(ValueError, match="frequency grid"):
        BiasMarginEvaluator([a, random_network(rng, omega * 2)])
    with pytest.raises(ValueError, match="wave impedance"):
        BiasMarginEvaluator([a, a.with_wave_impedance(2.0)])
    with pytest.raises(ValueError, match="strictly increasing"):
        BiasMarginEvaluator([a, a], gains=[2.0, 1.0])
    with pytest.raises(ValueError, match="one gain per network"):
        BiasMarginEvaluator([a, a], gains=[1.0])
    with pytest.raises(TypeError, match="TwoPort"):
        BiasMarginEvaluator([])
    with pytest.raises(ValueError, match="non-empty"):
        BiasMarginEvaluator.from_gain_family(lambda k: a, [])
    # De = |S22|² - |Δ|² = 0: S = [[0, 0.5], [1, 0.5]], Δ = -0.5
    line = TwoPort.from_scattering([1.0], np.array([[0.0, 0.5], [1.0, 0.5]]))
    with pytest.raises(ValueError, match="De = 0"):
        BiasMarginEvaluator(line)
    # ideal TOC, H = [[0, 1], [-1, 0]]: S = [[0, 1], [1, 0]] exactly, Dhe = P - 1 (4.12)
    toc = BiasMarginEvaluator(TwoPort.from_hybrid([1.0], [[0.0, 1.0], [-1.0, 0.0]]))
    box = ImpedanceBox((0.0, 1.0))
    with pytest.raises(ValueError, match="Dhe = 0"):
        toc.margin(box, 1.0)
    assert toc.margin(box, 0.5)[0] == pytest.approx(
        region_robust_stability_parameter(
            TwoPort.from_hybrid([1.0], [[0.5, 1.0], [-1.0, 0.0]]), box
        )[0],
        rel=1e-12,
    )
    ev = BiasMarginEvaluator(a)
    with pytest.raises(TypeError, match="ImpedanceBox"):
        ev.margin((0.0, 1.0))
    with pytest.raises(ValueError, match="operator damping must be finite and ≥ 0"):
        ev.margin(box, -1.0)
    with pytest.raises(ValueError, match="operator_damping must be a scalar"):
        ev.margin(box, [1.0, 2.0])


def test_box_from_estimate():
    box = box_from_estimate(1000.0, 20.0, 100.0, 5.0, 3.0, mass=(0.1, 0.2))
    assert box.stiffness == (700.0, 1300.0)
    assert box.damping == (5.0, 35.0)
    assert box.mass == (0.1, 0.2)
    # clipping at 0: a band reaching below 0, and a negative estimate
    assert box_from_estimate(100.0, 2.0, 50.0, 1.0, 3.0).stiffness == (0.0, 250.0)
    assert box_from_estimate(-10.0, -5.0, 1.0, 1.0, 2.0).damping == (0.0, 0.0)
    assert box_from_estimate(-10.0, -5.0, 1.0, 1.0, 2.0).stiffness == (0.0, 0.0)
    assert box_from_estimate(5.0, 1.0, 0.0, 0.0, 0.0) == ImpedanceBox(
        (1.0, 1.0), (5.0, 5.0)
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": np.nan}, "stiffness must be finite"),
        ({"damping": "x"}, "damping must be a real number"),
        ({"stiffness_sigma": -1.0}, r"stiffness_sigma must be finite and ≥ 0 \(N/m\)"),
        ({"damping_sigma": np.inf}, "damping_sigma must be finite"),
        ({"n_sigma": -0.5}, "n_sigma must be finite and ≥ 0"),
        ({"mass": (1.0, 0.5)}, "mass must satisfy 0 ≤ low ≤ high"),
    ],
)
def test_box_from_estimate_errors(kwargs, match):
    args = {
        "stiffness": 1.0,
        "damping": 1.0,
        "stiffness_sigma": 0.1,
        "damping_sigma": 0.1,
        "n_sigma": 2.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        box_from_estimate(**args)


def test_hunt_crossley_linearisation_matches_finite_differences(rng):
    """∂F/∂δ and ∂F/∂v of (7.26) against central differences of ``hunt_crossley_force``.

    Step h = 1e-7 of δ ≥ 1 mm (1e-5 m/s of v): truncation h²|F'''|/6 and
    round-off eps|F|/h are both ≲ 1e-7 relative; tolerance 1e-6.
    """
    for _ in range(50):
        kc, bc = rng.uniform(100, 5000), rng.uniform(0, 5000)
        n = rng.uniform(1.0, 2.0)
        delta, v = rng.uniform(1e-3, 2e-2), rng.uniform(-0.2, 0.2)
        params = HuntCrossleyConfig(kc, bc, n, 0.0)

        def force(x, vel, params=params):
            # F of (7.26): the environment pushes back, -force on the slave
            return -float(hunt_crossley_force(x, vel, params))

        h, hv = 1e-7, 1e-5
        k_fd = (force(delta + h, v) - force(delta - h, v)) / (2 * h)
        b_fd = (force(delta, v + hv) - force(delta, v - hv)) / (2 * hv)
        k, b = kv_from_hunt_crossley(kc, bc, n, delta, v)
        assert k == pytest.approx(k_fd, rel=1e-6, abs=1e-6)
        assert b == pytest.approx(b_fd, rel=1e-6, abs=1e-9)


def test_hunt_crossley_linearisation_closed_form_and_contact():
    k, b = kv_from_hunt_crossley([2000.0, 2000.0], 4000.0, 2.0, [0.01, -0.01], 0.1)
    np.testing.assert_allclose(
        k, [2 * 2000 * 0.01 + 2 * 4000 * 0.01 * 0.1, 0.0], rtol=1e-15
    )
    np.testing.assert_allclose(b, [4000 * 0.01**2, 0.0], rtol=1e-15)
    with pytest.raises(ValueError, match="exponent must be > 0"):
        kv_from_hunt_crossley(1.0, 1.0, 0.0, 0.01, 0.0)
    with pytest.raises(ValueError, match="must be finite"):
        kv_from_hunt_crossley(1.0, np.nan, 1.5, 0.01, 0.0)


@pytest.mark.parametrize(
    "delta, v", [(5e-3, 0.05), (5e-3, -0.3), (0.4, 0.02), (2.0, 0.1)]
)
def test_hunt_crossley_box_is_the_exact_range(rng, delta, v):
    """The box's ranges are min/max of (K, B) over the parameter box, by brute force.

    A 21³ grid of (Kc, Bc, n) that includes n* = -1/ln δ (the interior
    maximum of n δ^(n-1) for δ < 1) attains every extreme exactly; tolerance
    1e-12 relative (the same arithmetic). δ = 0.4 m puts n* = 1.09 inside
    the n range [0.5, 2.5]; v = -0.3 m/s makes h = Kc + Bc v change sign.
    """
    kc, bc, n = 2000.0, 4000.0, 1.5
    s = (300.0, 800.0, 0.5)
    box = box_from_hunt_crossley(kc, bc, n, delta, v, *s, n_sigma=2.0)
    ns = np.linspace(n - 2 * s[2], n + 2 * s[2], 21)
    if delta < 1:
        n_star = -1 / np.log(delta)
        ns = np.append(ns, n_star if ns[0] < n_star < ns[-1] else ns[0])
    grid = np.meshgrid(
        np.linspace(kc - 2 * s[0], kc + 2 * s[0], 21),
        np.linspace(bc - 2 * s[1], bc + 2 * s[1], 21),
        ns,
        indexing="ij",
    )
    k, b = kv_from_hunt_crossley(*grid, delta, v)
    expected_k = (max(k.min(), 0.0), max(k.max(), 0.0))
    np.testing.assert_allclose(box.stiffness, expected_k, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(box.damping, (b.min(), b.max()), rtol=1e-12)


def test_hunt_crossley_box_clipping_and_contact():
    # no contact: the point Ze = 0 (with the mass range)
    assert box_from_hunt_crossley(
        2000, 4000, 2, -1e-3, 0.1, 1, 1, 0.1, 3, mass=(0, 0.1)
    ) == ImpedanceBox(mass=(0.0, 0.1))
    # no uncertainty: the point linearisation
    k, b = kv_from_hunt_crossley(2000.0, 4000.0, 1.5, 0.01, 0.05)
    box = box_from_hunt_crossley(2000.0, 4000.0, 1.5, 0.01, 0.05, 10, 10, 0.1, 0.0)
    assert box.stiffness == (pytest.approx(float(k), rel=1e-15),) * 2
    assert box.damping == (pytest.approx(float(b), rel=1e-15),) * 2
    # fast unloading: local stiffness negative -> clipped to 0
    assert box_from_hunt_crossley(
        2000.0, 4000.0, 1.5, 0.01, -1.0, 0, 0, 0, 0
    ).stiffness == (0.0, 0.0)
    # a parameter band through 0 is clipped at 0 (n = 0 contributes K = 0, B = Bc)
    wide = box_from_hunt_crossley(2000.0, 4000.0, 0.5, 0.01, 0.0, 5000, 0, 1.0, 1.0)
    assert wide.stiffness[0] == 0.0 and wide.damping == (
        pytest.approx(4000 * 0.01**1.5),
        pytest.approx(4000.0),
    )


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("exponent", 0.0, "exponent must be > 0"),
        ("penetration", np.nan, "penetration must be finite"),
        ("velocity", np.inf, "velocity must be finite"),
        ("exponent_sigma", -1.0, "exponent_sigma must be finite and ≥ 0"),
        ("n_sigma", -1.0, "n_sigma must be finite and ≥ 0"),
    ],
)
def test_hunt_crossley_box_errors(name, value, match):
    args = {
        "stiffness": 1.0,
        "damping": 1.0,
        "exponent": 1.5,
        "penetration": 0.01,
        "velocity": 0.0,
        "stiffness_sigma": 0.1,
        "damping_sigma": 0.1,
        "exponent_sigma": 0.1,
        "n_sigma": 2.0,
    }
    args[name] = value
    with pytest.raises(ValueError, match=match):
        box_from_hunt_crossley(**args)


# --- gain schedule -------------------------------------------------------------------

GAINS = np.array([1.0, 2.0, 4.0, 7.0, 10.0])


def random_margin_sequence(rng, n_steps, n_gain):
    """Margins falling with the gain plus seeded noise, with random level jumps.

    The level moves the crossing of 0 up and down the gain grid; the noise
    (σ = 0.05) occasionally breaks monotonicity, so non-monotone margins are
    exercised too; 5 % of the vectors hold ±inf entries.
    """
    level = np.cumsum(rng.normal(0, 0.15, n_steps))
    slope = rng.uniform(0.1, 0.4)
    m = (
        level[:, None]
        - slope * np.arange(n_gain)[None, :]
        + rng.normal(0, 0.05, (n_steps, n_gain))
    )
    wild = rng.random(n_steps) < 0.05
    m[wild, rng.integers(0, n_gain, wild.sum())] = rng.choice(
        [-np.inf, np.inf], wild.sum()
    )
    return m


def test_schedule_invariants_on_random_sequences(rng):
    """Property test: 200 seeded sequences of 300 steps, random settings.

    For every step from gain g to g' with margins m:
    never raises while M(g) < threshold; never lowers while M(g) ≥ threshold;
    a rise is ≤ max_rate · period and lands where M ≥ threshold + hysteresis
    (as do the candidates passed on the way); a fall lands on a candidate
    with m ≥ threshold, or on g_0 if there is none below g; g' stays in range.
    """
    for _ in range(200):
        threshold = rng.uniform(-0.2, 0.2)
        hysteresis = rng.choice([0.0, rng.uniform(0, 0.3)])
        rate, time_step = (
            rng.choice([0.5, 3.0, 50.0, np.inf]),
            0.01 * rng.integers(1, 5),
        )
        sch = GainSchedule(GAINS, threshold, hysteresis, rate, time_step)
        seq = random_margin_sequence(rng, 300, GAINS.size)
        g = float(rng.choice(GAINS))
        for m in seq:
            new = sch.step(g, m)
            cur = sch.margin_at(g, m)
            assert GAINS[0] <= new <= GAINS[-1]
            if cur < threshold:
                assert new <= g, "raised while the current margin is below threshold"
                below = GAINS[(GAINS <= g) & (m >= threshold)]
                assert new == (below.max() if below.size else GAINS[0])
            else:
                assert new >= g, (
                    "lowered while the current margin cleared the threshold"
                )
            if new > g:
                assert new - g <= sch.max_step * (1 + 1e-12)
                assert sch.margin_at(new, m) >= threshold + hysteresis
                passed = (GAINS > g) & (GAINS <= new)
                assert np.all(m[passed] >= threshold + hysteresis)
            g = new


def test_schedule_hysteresis_boundary():
    """Raise iff the next margin ≥ threshold + hysteresis (±1e-6 flips it)."""
    sch = GainSchedule(GAINS, 0.0, 0.1, np.inf, 0.01)
    for delta, expected in ((1e-6, 2.0), (-1e-6, 1.0)):
        m = np.array([0.5, 0.1 + delta, -1.0, -1.0, -1.0])
        assert sch.step(1.0, m) == expected
    # current margin between threshold and threshold + hysteresis: hold, no lowering
    assert sch.step(2.0, np.array([0.5, 0.05, 0.5, 0.5, 0.5])) == 2.0
    # the current margin just below the threshold: lower immediately
    assert sch.step(2.0, np.array([0.5, -1e-6, 0.5, 0.5, 0.5])) == 1.0


def test_schedule_rate_limit_and_immediate_lowering():
    sch = GainSchedule(GAINS, 0.0, 0.0, 100.0, 0.01)  # 1 gain unit per step
    assert sch.max_step == pytest.approx(1.0)
    all_safe = np.ones((12, GAINS.size))
    ramp = sch.run(1.0, all_safe)
    np.testing.assert_allclose(
        ramp, np.minimum(1.0 + np.arange(1, 13), 10.0), rtol=1e-15
    )
    # off the grid (g = 4.5): the candidate above turning unsafe drops the gain to 4
    m = np.array([1.0, 1.0, 1.0, -0.1, 1.0])
    assert sch.margin_at(4.5, m) == -0.1
    assert sch.step(4.5, m) == 4.0
    # from the top to the bottom in one step when only g_0 is safe; g_0 if none is
    assert sch.step(10.0, np.array([0.1, -1, -1, -1, -1])) == 1.0
    assert sch.step(10.0, -np.ones(5)) == 1.0
    # a rise stops below an unsafe candidate even with margin to spare above it
    assert sch.step(1.0, np.array([1.0, 1.0, -1.0, 1.0, 1.0])) == 2.0


def test_schedule_run_equals_steps(rng):
    sch = GainSchedule(GAINS, 0.0, 0.05, 20.0, 0.01)
    seq = random_margin_sequence(rng, 100, GAINS.size)
    g, expected = 4.0, []
    for m in seq:
        g = sch.step(g, m)
        expected.append(g)
    np.testing.assert_array_equal(sch.run(4.0, seq), expected)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gains": [1.0, 1.0]}, "strictly increasing"),
        ({"gains": []}, "non-empty"),
        ({"threshold": np.nan}, "threshold must be finite"),
        ({"hysteresis": -0.1}, "hysteresis must be finite and ≥ 0"),
        ({"max_rate": 0.0}, r"max_rate must be > 0 \(gain units/s"),
        ({"max_rate": "fast"}, "max_rate must be > 0"),
        ({"time_step": 0.0}, r"time_step must be finite and > 0 \(s\)"),
    ],
)
def test_schedule_construction_errors(kwargs, match):
    args = {
        "gains": GAINS,
        "threshold": 0.0,
        "hysteresis": 0.0,
        "max_rate": 1.0,
        "time_step": 0.01,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        GainSchedule(**args)


def test_schedule_step_errors():
    sch = GainSchedule(GAINS, 0.0, 0.0, 1.0, 0.01)
    with pytest.raises(
        ValueError, match=r"gain must lie in the candidate range \[1, 10\]"
    ):
        sch.step(0.5, np.ones(5))
    with pytest.raises(ValueError, match=r"margins must have shape \(5,\)"):
        sch.step(1.0, np.ones(4))
    with pytest.raises(ValueError, match="NaN"):
        sch.step(1.0, [0, 0, np.nan, 0, 0])
    with pytest.raises(ValueError, match=r"shape \(n_steps, n_gain\)"):
        sch.run(1.0, np.ones(5))


def test_sampled_network_delay():
    # Td + T: the channel delay plus one sample (10 ms + 1 ms; one rounding)
    assert sampled_network_delay(0.01, 1e-3) == pytest.approx(0.011, rel=1e-15)
    assert sampled_network_delay(0.0, 1e-3) == 1e-3
    with pytest.raises(ValueError, match=r"delay must be finite and ≥ 0 \(s\)"):
        sampled_network_delay(-1e-3, 1e-3)
    with pytest.raises(ValueError, match=r"time_step must be finite and > 0 \(s\)"):
        sampled_network_delay(0.01, 0.0)
    with pytest.raises(ValueError, match="time_step must be finite"):
        sampled_network_delay(0.01, float("nan"))
