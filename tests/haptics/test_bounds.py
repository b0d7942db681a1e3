"""Ch. 6 minimum device damping: walls, alias sums, general conditions, printed forms.

References are to the thesis (Haddadi 2011), ch. 6 and Appendix C. The printed
closed forms are checked against the *general* conditions (6.4), (6.9),
(6.13), (6.19). Those are evaluated as ``−Re{r(jω) H(e^{jωT})}`` in complex
arithmetic, independently of the trigonometric simplifications. Where a
printed form does not follow, a test asserts the size of the discrepancy.
"""

import inspect
import sys

import numpy as np
import pytest

from teleop_drake.haptics import (
    METHODS,
    MODELS,
    SAMPLINGS,
    aliasing_sum,
    digital_integrator,
    minimum_device_damping,
    rotation_scaling_factor,
    small_gain_satisfied,
    virtual_wall_frequency_response,
    virtual_wall_transfer_function,
    worst_case_device_damping,
)
from teleop_drake.haptics import bounds as hb
from teleop_drake.haptics import printed_forms as pf
from teleop_drake.haptics.bounds import eq_6_4, eq_6_9, eq_6_13, eq_6_19
from teleop_drake.haptics.printed_forms import (
    FIGURES,
    PRINTED_FORMS,
    THESIS_CHECK_PARAMETERS,
    closed_form_checks,
    eq_6_6,
    figure_surfaces,
)

T = 0.005  # s, sampling period of figs. 6.2–6.6
CASES = [(s, m, mo) for s in SAMPLINGS for m in METHODS for mo in MODELS]
THETA = np.pi * np.arange(1, 2049) / 2048  # ωT grid on (0, π], π included
# Relative tolerance for a printed form that "follows": both sides are a few
# trigonometric operations on O(KT/2 + B) terms (rounding ~1e-15); 1e-9 leaves
# six orders of margin and is still far below the smallest real discrepancy.
FOLLOWS = 1e-9
FORMS = {f.equation: f for f in PRINTED_FORMS}


def scale(k, b, t):
    """Natural size of every bound term, KT/2 + B (N·s/m)."""
    return 0.5 * k * t + b


# ------------------------------------------------------------ walls H(z), Hv(z)
def impulse_response(k, b, t, sampling, method, n):
    """Impulse response of the wall from its difference equation (§6.3, App. C)."""
    u = np.zeros(n)
    u[0] = 1.0
    f = np.zeros(n)
    state = 0.0  # derivative estimate (position Tustin) or integrated position
    prev = 0.0
    for i in range(n):
        if sampling == "position" and method == "backward_difference":
            f[i] = k * u[i] + b * (u[i] - prev) / t
        elif sampling == "position":
            state = -state + (2.0 / t) * (u[i] - prev)  # Tustin derivative
            f[i] = k * u[i] + b * state
        elif method == "backward_difference":
            state = state + t * u[i]  # x[k] = x[k-1] + T v[k]
            f[i] = k * state + b * u[i]
        else:
            state = state + 0.5 * t * (
                u[i] + prev
            )  # x[k] = x[k-1] + T/2 (v[k] + v[k-1])
            f[i] = k * state + b * u[i]
        prev = u[i]
    return f


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "k, b, t", [(1e4, 20.0, 0.005), (5e4, 200.0, 0.001), (0.0, 3.0, 0.1)]
)
def test_wall_is_z_transform_of_its_difference_equation(sampling, method, k, b, t):
    n = 400
    h = impulse_response(k, b, t, sampling, method, n)
    z = np.array([1.25, -1.25, 1.25j, 2.0 * np.exp(0.7j), 1.5 * np.exp(-2.9j)])
    powers = z[:, None] ** -np.arange(n)[None, :]
    direct = powers @ h
    # The impulse responses are bounded (poles on |z| = 1), so the tail after
    # 400 terms is ≤ max|h| 1.25^-400 / (1 - 1/1.25) ~ 1e-35 max|h|; what is
    # left is rounding of a 400-term sum, ≤ 400 eps Σ|terms| < 1e-12 relative.
    got = virtual_wall_transfer_function(z, k, b, t, sampling=sampling, method=method)
    bound = 1e-12 * (np.abs(powers) @ np.abs(h))
    assert np.all(np.abs(got - direct) <= bound)


@pytest.mark.parametrize("method", METHODS)
def test_velocity_wall_is_position_wall_times_integrator(rng, method):
    # Appendix C, after (C.2): Hv(z) = H(z) I(z).
    z = rng.uniform(0.3, 3.0, 50) * np.exp(1j * rng.uniform(-3.0, 3.0, 50))
    k, b = 1e4, 20.0
    hv = virtual_wall_transfer_function(z, k, b, T, sampling="velocity", method=method)
    h = virtual_wall_transfer_function(z, k, b, T, sampling="position", method=method)
    # Two rational evaluations of the same function: a few ulps each.
    np.testing.assert_allclose(hv, h * digital_integrator(z, T, method), rtol=1e-12)


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("method", METHODS)
def test_frequency_response_is_wall_on_unit_circle(sampling, method):
    theta = np.linspace(0.01, 0.9 * np.pi, 300)
    rational = virtual_wall_transfer_function(
        np.exp(1j * theta), 1e4, 20.0, T, sampling=sampling, method=method
    )
    trig = virtual_wall_frequency_response(
        theta / T, 1e4, 20.0, T, sampling=sampling, method=method
    )
    # The rational form loses ~eps/θ near the velocity walls' pole z = 1 and
    # ~eps/(π − θ) near the Tustin position pole z = −1: ≤ 1e-13 on this grid.
    np.testing.assert_allclose(trig, rational, rtol=1e-11)


def test_printed_walls():
    # §6.3.1: H_BD = K + B(1 − z⁻¹)/T and H_T = K + (2B/T)(1 − z⁻¹)/(1 + z⁻¹);
    # §6.3.4: Hv_BD = KT/(1 − z⁻¹) + B and Hv_T = (T/2)K(1 + z⁻¹)/(1 − z⁻¹) + B.
    z, k, b = 0.3 + 1.1j, 7e3, 35.0
    zi = 1 / z
    expect = {
        ("position", "backward_difference"): k + b * (1 - zi) / T,
        ("position", "tustin"): k + 2 * b / T * (1 - zi) / (1 + zi),
        ("velocity", "backward_difference"): k * T / (1 - zi) + b,
        ("velocity", "tustin"): T / 2 * k * (1 + zi) / (1 - zi) + b,
    }
    for (s, m), v in expect.items():
        got = virtual_wall_transfer_function(z, k, b, T, sampling=s, method=m)
        assert got == pytest.approx(v, rel=1e-14), (s, m)  # same expression, reordered


# ------------------------------------------------------------------ alias sums
N_ALIAS = 2000
OMEGA = np.pi / T * np.array([1e-3, 0.1, 0.37, 0.5, 0.81, 0.999, 1.0])
WS = 2 * np.pi / T


def test_position_alias_sum_vs_direct_summation():
    n = np.arange(-N_ALIAS, N_ALIAS + 1)
    direct = np.sum(1.0 / (OMEGA[:, None] + n[None, :] * WS) ** 2, axis=1)
    closed = aliasing_sum(OMEGA, T, 2)
    # All terms are positive, so the truncated sum is below the closed form. With
    # |ω| ≤ ωs/2, each |n| > N term is ≤ 1/((|n| − ½)ωs)², so the tail is
    # ≤ 2/(ωs²(N − ½)). The 4e-16 relative slack covers summation rounding.
    tail = 2.0 / (WS**2 * (N_ALIAS - 0.5))
    deficit = closed - direct
    assert np.all(deficit >= -4e-16 * closed)
    assert np.all(deficit <= tail + 4e-16 * closed)
    # The tail is ≈ 2/(ωs² N) to leading order, so the bound is nearly tight.
    assert np.all(deficit >= 0.99 * 2.0 / (WS**2 * (N_ALIAS + 1)))


def test_velocity_alias_sum_vs_symmetric_direct_summation():
    n = np.arange(-N_ALIAS, N_ALIAS + 1)
    direct = np.sum(1.0 / (OMEGA[:, None] + n[None, :] * WS), axis=1)
    closed = aliasing_sum(OMEGA, T, 1)
    # (C.8) holds for symmetric partial sums. Terms ±n pair into
    # 2ω/(ω² − n²ωs²), so the tail is ≤ 2ω Σ_{n>N} 1/(ωs²(n² − ¼))
    # = 2ω/(ωs²(N + ½)) (telescoping). Rounding: 4001 terms of size ≤ 1/ω.
    tail = 2.0 * OMEGA / (WS**2 * (N_ALIAS + 0.5))
    assert np.all(np.abs(closed - direct) <= tail + 4001 * 2.2e-16 / OMEGA)


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_rotation_factor_vs_definition(sampling):
    # (6.2)–(6.3) and (C.6): r = (1/T) Σ (1 − e^{−j(ω+nωs)T}) / (j(ω + nωs))^p,
    # summed term by term with each alias's own ZOH numerator.
    p = 2 if sampling == "position" else 1
    n = np.arange(-N_ALIAS, N_ALIAS + 1)
    wn = OMEGA[:, None] + n[None, :] * WS
    direct = np.sum((1 - np.exp(-1j * wn * T)) / (1j * wn) ** p, axis=1) / T
    got = rotation_scaling_factor(OMEGA, T, sampling=sampling, model="accurate")
    # Tail of the alias sum (tests above) times |1 − e^{−jωT}|/T. The velocity
    # tail bound is tight at ω = π/T, so 1e-6 relative slack is added. The
    # per-term exponentials (|ωn T| ≤ 2π(N + 1)) add rounding ≤ 1e-11 (2/T)/ω^p.
    zoh = 2.0 * np.sin(OMEGA * T / 2) / T
    tail = (
        (
            2.0 / (WS**2 * (N_ALIAS - 0.5))
            if p == 2
            else 2.0 * OMEGA / (WS**2 * (N_ALIAS + 0.5))
        )
        * zoh
        * (1 + 1e-6)
    )
    rounding = 1e-11 * (2.0 / T) / OMEGA**p
    assert np.all(np.abs(got - direct) <= tail + rounding)


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_approximate_model_is_zeroth_alias(sampling):
    # §6.3.2/§6.3.5: G* ≈ G/T, i.e. only the n = 0 term of (6.2)/(C.3).
    p = 2 if sampling == "position" else 1
    expect = (1 - np.exp(-1j * OMEGA * T)) / (1j * OMEGA) ** p / T
    got = rotation_scaling_factor(OMEGA, T, sampling=sampling, model="approximate")
    np.testing.assert_allclose(
        got, expect, rtol=1e-10
    )  # 1 − e^{−jθ} cancels at θ = π·1e-3


def test_sampler_models_agree_to_second_order_at_low_frequency():
    # (6.9) is (6.4) with 1 − cos θ ≈ θ²/2; accurate/approximate factor ratios
    # are (θ/2)²/sin²(θ/2) = 1 + θ²/12 + … (position) and
    # (θ/2) cot(θ/2) = 1 − θ²/12 − … (velocity). Next terms ~θ⁴/240 ≈ 4e-15.
    theta = 1e-3
    w = np.array([theta / T])
    for sampling, sign in (("position", 1.0), ("velocity", -1.0)):
        ratio = rotation_scaling_factor(
            w, T, sampling=sampling, model="accurate"
        ) / rotation_scaling_factor(w, T, sampling=sampling, model="approximate")
        assert ratio.real[0] - 1.0 == pytest.approx(sign * theta**2 / 12, rel=1e-5)
        assert abs(ratio.imag[0]) < 1e-15


# ------------------------------------------------------- the general conditions
@pytest.mark.parametrize(
    "sampling, model, fn",
    [
        ("position", "accurate", eq_6_4),
        ("position", "approximate", eq_6_9),
        ("velocity", "accurate", eq_6_13),
        ("velocity", "approximate", eq_6_19),
    ],
)
def test_general_conditions_as_printed(sampling, model, fn):
    # (6.4): T/(2(1 − cos θ)) Re{(1 − e^{−jθ})H};  (6.9): Re{(1 − e^{−jθ})H}/(Tω²);
    # (6.13): ½cot(θ/2) Re{j(1 − e^{−jθ})Hv};   (6.19): Re{j(1 − e^{−jθ})Hv}/(Tω).
    theta = np.linspace(0.05, 0.95 * np.pi, 200)
    w = theta / T
    for method in METHODS:
        h = virtual_wall_transfer_function(
            np.exp(1j * theta), 1e4, 20.0, T, sampling=sampling, method=method
        )
        q = 1 - np.exp(-1j * theta)
        if sampling == "position":
            num = np.real(q * h)
            expect = (
                T / 2 * num / (1 - np.cos(theta))
                if model == "accurate"
                else num / (T * w**2)
            )
        else:
            num = np.real(1j * q * h)
            expect = (
                0.5 / np.tan(theta / 2) * num if model == "accurate" else num / (T * w)
            )
        got = fn(w, h, T)
        assert np.allclose(got, expect, rtol=0, atol=1e-10 * scale(1e4, 20.0, T))
        np.testing.assert_allclose(
            minimum_device_damping(w, 1e4, 20.0, T, sampling, method, model),
            got,
            rtol=0,
            atol=1e-10 * scale(1e4, 20.0, T),
        )  # ~eps/0.05 from the rational H


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
@pytest.mark.parametrize("kbt", THESIS_CHECK_PARAMETERS)
def test_small_gain_test_reduces_to_real_part_condition(case, kbt, rng):
    # (C.10) |rH/(2b + rH)| < 1 ⇔ b > −Re{rH} for b > 0. Away from the Tustin
    # poles (ωT = π for position, ωT → 0 for velocity) both are well conditioned.
    k, b, t = kbt
    theta = np.linspace(0.02, 0.98 * np.pi, 400)
    bound = minimum_device_damping(theta / t, k, b, t, *case)
    s = scale(k, b, t)
    for trial in rng.uniform(1e-3, 2.0, 8) * s:
        near = np.abs(trial - bound) < 1e-9 * s  # verdict within rounding: skip
        sg = small_gain_satisfied(trial, theta / t, k, b, t, *case)
        assert np.array_equal(sg[~near], (trial > bound)[~near])


# -------------------------------------------------------------- printed forms
@pytest.mark.parametrize("eq", ["6.5", "6.7", "6.15", "6.20"])
@pytest.mark.parametrize(
    "kbt", THESIS_CHECK_PARAMETERS + ((0.0, 20.0, 0.005), (1e4, 0.0, 0.005))
)
def test_correct_printed_forms_follow_from_general_condition(eq, kbt):
    form = FORMS[eq]
    k, b, t = kbt
    general = minimum_device_damping(
        THETA / t, k, b, t, form.sampling, form.method, form.model
    )
    printed = form.printed(THETA / t, k, b, t)
    assert np.max(np.abs(printed - general)) <= FOLLOWS * scale(k, b, t)


# Printed form as printed: F(θ)·KT/2 − B g(θ); derived: F(θ)·(KT/2 − B g(θ)).
# The error general − printed = B g (1 − F), largest at θ = π.
DISCREPANCIES = {
    "6.10": (lambda th: np.sinc(th / (2 * np.pi)) ** 2, np.cos, -(1 - 4 / np.pi**2)),
    "6.12": (lambda th: np.sinc(th / (2 * np.pi)) ** 2, np.ones_like, 1 - 4 / np.pi**2),
    "6.17": (lambda th: np.cos(th / 2) ** 2, np.ones_like, 1.0),
    "6.22": (lambda th: np.sinc(th / np.pi), np.ones_like, 1.0),
}


@pytest.mark.parametrize("eq", sorted(DISCREPANCIES))
@pytest.mark.parametrize("kbt", THESIS_CHECK_PARAMETERS)
def test_printed_form_disagrees_by_grouping_error(eq, kbt):
    form = FORMS[eq]
    factor, g, at_pi = DISCREPANCIES[eq]
    k, b, t = kbt
    w = THETA / t
    general = minimum_device_damping(w, k, b, t, form.sampling, form.method, form.model)
    error = general - form.printed(w, k, b, t)
    # pointwise: exactly B g(θ)(1 − F(θ))
    assert np.max(
        np.abs(error - b * g(THETA) * (1 - factor(THETA)))
    ) <= FOLLOWS * scale(k, b, t)
    # size: max |error| is B(1 − 4/π²) ≈ 0.595 B for (6.10)/(6.12) and B for
    # (6.17)/(6.22), at ω = π/T (the last grid point)
    assert np.argmax(np.abs(error)) == THETA.size - 1
    assert error[-1] == pytest.approx(b * at_pi, rel=1e-12)
    # unsafe direction: the printed (6.12), (6.17), (6.22) lie below the true bound
    if eq != "6.10":
        assert np.all(error >= -FOLLOWS * scale(k, b, t))
    # and it vanishes at low frequency (the thesis's small-ωT remarks hold)
    assert abs(error[0]) <= b * THETA[0] ** 2
    # the corrected form is the general condition
    corrected = form.corrected(w, k, b, t)
    assert np.max(np.abs(corrected - general)) <= FOLLOWS * scale(k, b, t)


@pytest.mark.parametrize("eq", sorted(DISCREPANCIES))
def test_printed_form_is_right_without_wall_damping(eq):
    # The grouping error is proportional to B: with B = 0 the printed form is right.
    form = FORMS[eq]
    general = minimum_device_damping(
        THETA / T, 1e4, 0.0, T, form.sampling, form.method, form.model
    )
    assert (
        np.max(np.abs(form.printed(THETA / T, 1e4, 0.0, T) - general)) <= FOLLOWS * 25.0
    )


def test_closed_form_checks_verdicts():
    checks = {c.equation: c for c in closed_form_checks()}
    assert list(checks) == [
        "6.5",
        "6.7",
        "6.10",
        "6.12",
        "6.15",
        "6.17",
        "6.20",
        "6.22",
    ]
    for eq in ("6.5", "6.7", "6.15", "6.20"):
        assert checks[eq].follows and checks[eq].max_relative_deviation <= FOLLOWS
        assert (
            checks[eq].correction == ""
            and checks[eq].corrected_max_relative_deviation is None
        )
    for eq, (_, _, at_pi) in DISCREPANCIES.items():
        c = checks[eq]
        assert not c.follows and "whole bracket" in c.correction
        # largest relative error over the sets: |at_pi| B/(KT/2 + B), biggest for
        # (K, B, T) = (1e4, 200, 0.005), where KT/2 + B = 225 N·s/m
        expect = max(
            abs(at_pi) * b / scale(k, b, t) for k, b, t in THESIS_CHECK_PARAMETERS
        )
        assert c.max_relative_deviation == pytest.approx(expect, rel=1e-12)
        assert c.at_parameters == (1e4, 200.0, 0.005) and c.at_omega_t == pytest.approx(
            np.pi
        )
        assert c.max_deviation == pytest.approx(
            abs(at_pi) * 200.0, rel=1e-12
        )  # B = 200
        assert c.corrected_max_relative_deviation <= FOLLOWS


def test_eq_6_20_needs_the_integrating_velocity_wall():
    # §6.3.5 prints Hv = K + B(1 − z⁻¹)/T beside (6.20). That is the position
    # wall (N/m, not N·s/m). In (6.19) it gives −K sinθ/θ − (B/T)(2 sinθ −
    # sin2θ)/θ, not (6.20). Hv_BD = KT/(1 − z⁻¹) + B of §6.3.4 gives (6.20).
    k, b = 1e4, 20.0
    w = THETA / T
    printed_wall = virtual_wall_frequency_response(
        w, k, b, T, sampling="position", method="backward_difference"
    )
    velocity_wall = virtual_wall_frequency_response(
        w, k, b, T, sampling="velocity", method="backward_difference"
    )
    eq_6_20 = FORMS["6.20"].printed(w, k, b, T)
    assert np.max(np.abs(eq_6_19(w, velocity_wall, T) - eq_6_20)) <= FOLLOWS * scale(
        k, b, T
    )
    wrong = eq_6_19(w, printed_wall, T)
    expect = (
        -k * np.sin(THETA) - b / T * (2 * np.sin(THETA) - np.sin(2 * THETA))
    ) / THETA
    np.testing.assert_allclose(wrong, expect, rtol=0, atol=1e-9 * k)
    assert wrong[0] == pytest.approx(
        -k, rel=1e-5
    )  # ≈ −K = −1e4 as ω → 0, vs (6.20) → −B


# ----------------------------------------------------------------- worst cases
@pytest.mark.parametrize("kbt", THESIS_CHECK_PARAMETERS)
def test_colgate_bound_recovered(kbt):
    # (6.6), Colgate et al. [33]: position sampling, BD wall: b > KT/2 + B,
    # reached at the Nyquist frequency.
    k, b, t = kbt
    wc = worst_case_device_damping(
        k, b, t, "position", "backward_difference", "accurate"
    )
    assert wc.value == pytest.approx(0.5 * k * t + b, rel=1e-15)
    assert (wc.location, wc.attained, wc.omega) == ("nyquist", True, np.pi / t)
    assert eq_6_6(np.array([1.0]), k, b, t)[0] == wc.value
    # boundary test: ±1e-6 relative flips the verdict, at ω = π/T only
    w = THETA / t
    assert np.all(small_gain_satisfied(wc.value * (1 + 1e-6), w, k, b, t))
    trial = wc.value * (1 - 1e-6)
    below = small_gain_satisfied(trial, w, k, b, t)
    assert not below[-1] and below[0]
    # fails exactly where b(ω) > trial: a neighbourhood of ω = π/T
    assert np.array_equal(below, trial > minimum_device_damping(w, k, b, t))
    assert np.all(THETA[~below] > 0.99 * np.pi)


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
@pytest.mark.parametrize(
    "kbt",
    THESIS_CHECK_PARAMETERS
    + ((0.0, 20.0, 0.005), (1e4, 0.0, 0.005), (0.0, 0.0, 0.005), (8e3, 20.0, 0.005)),
)
def test_worst_case_is_sup_on_dense_grid(case, kbt):
    k, b, t = kbt
    theta = np.pi * np.arange(1, 200_001) / 200_000
    grid = minimum_device_damping(theta / t, k, b, t, *case)
    wc = worst_case_device_damping(k, b, t, *case)
    s = max(scale(k, b, t), 1.0)
    assert wc.bounded and np.isfinite(wc.value)
    # The supremum bounds the grid (rounding ~1e-15 s) …
    assert grid.max() <= wc.value + 1e-12 * s
    # … and the grid comes within: 0 where it is attained at π (on the grid);
    # b(θ_min) − b(0+) = O(s θ_min²) ≈ 2.5e-10 s for the ω → 0 limit; and
    # |b''| Δθ²/8 ≤ s Δθ² ≈ 2.5e-10 s for an interior maximum.
    assert wc.value - grid.max() <= 1e-9 * s
    if wc.location in ("nyquist", "all"):
        assert wc.attained and wc.omega == np.pi / t
    if wc.location == "zero_limit":
        assert not wc.attained and wc.omega == 0.0


def test_worst_case_locations_and_values():
    k, t = 1e4, T  # KT/2 = 25 N·s/m
    # position, Tustin, accurate: constant c = KT/2 − B (6.7)
    wc = worst_case_device_damping(k, 20.0, t, "position", "tustin", "accurate")
    assert (wc.value, wc.location) == (pytest.approx(5.0), "all")
    # position, Tustin, approximate with c < 0: (4/π²) c at π/T, not c
    wc = worst_case_device_damping(k, 200.0, t, "position", "tustin", "approximate")
    assert wc.location == "nyquist" and wc.value == pytest.approx(4 / np.pi**2 * -175.0)
    # velocity, BD: sup 0 at π/T for both models, K-independent (6.15), (6.20)
    for model in MODELS:
        for kk in (0.0, 1e4, 1e6):
            wc = worst_case_device_damping(
                kk, 20.0, t, "velocity", "backward_difference", model
            )
            assert wc.value == 0.0 and wc.location == "nyquist"
    # velocity, Tustin: c as ω → 0 when c > 0, else 0 at π/T
    wc = worst_case_device_damping(k, 20.0, t, "velocity", "tustin", "accurate")
    assert (wc.value, wc.location, wc.attained) == (
        pytest.approx(5.0),
        "zero_limit",
        False,
    )
    wc = worst_case_device_damping(k, 200.0, t, "velocity", "tustin", "approximate")
    assert (wc.value, wc.location) == (0.0, "nyquist")
    # position, BD, approximate: interior maximum for the fig. 6.2(a) wall; the
    # value/argmax are from a 2e5-point grid (spacing 1.6e-5 rad)
    wc = worst_case_device_damping(
        k, 20.0, t, "position", "backward_difference", "approximate"
    )
    theta = np.pi * np.arange(1, 200_001) / 200_000
    grid = minimum_device_damping(
        theta / t, k, 20.0, t, "position", "backward_difference", "approximate"
    )
    assert wc.location == "interior" and wc.attained
    assert wc.omega * t == pytest.approx(theta[np.argmax(grid)], abs=2e-5)
    assert wc.value == pytest.approx(24.1620954644, abs=1e-9)
    # and it exceeds both end values KT/2 − B = 5 and (4/π²)(KT/2 + B) = 18.24
    assert wc.value > max(5.0, 4 / np.pi**2 * 45.0)


@pytest.mark.parametrize(
    "sampling, method, model",
    [
        ("position", "tustin", "approximate"),
        ("velocity", "tustin", "accurate"),
        ("velocity", "tustin", "approximate"),
    ],
)
@pytest.mark.parametrize("b", [0.0, 5.0, 20.0, 25.0, 200.0])
def test_thesis_frequency_independent_bound_suffices_for_positive_b(
    sampling, method, model, b
):
    # After (6.12), (6.17) and (6.22) the thesis states b > KT/2 − B. The true
    # supremum is max(c, 0)-bounded, so b > KT/2 − B with b > 0 is sufficient,
    # and it is the supremum whenever c > 0.
    c = 0.5 * 1e4 * T - b
    wc = worst_case_device_damping(1e4, b, T, sampling, method, model)
    assert wc.value <= max(c, 0.0) + 1e-15
    if c > 0:
        assert wc.value == pytest.approx(c, rel=1e-15)


LIMITS_AT_ZERO = {  # b(ω → 0+) from the closed forms (c = KT/2 − B)
    ("position", "backward_difference"): lambda k, b, t: 0.5 * k * t - b,
    ("position", "tustin"): lambda k, b, t: 0.5 * k * t - b,
    ("velocity", "backward_difference"): lambda k, b, t: -b,
    ("velocity", "tustin"): lambda k, b, t: 0.5 * k * t - b,
}


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
def test_bounds_are_finite_as_omega_goes_to_zero(case):
    # S2/T ~ T/θ² and S1/T ~ 1/θ diverge, but Re{…} vanishes as fast: no case
    # is unbounded. At θ = 1e-6 the O(θ²) Taylor terms are ~1e-12 of the scale;
    # rounding of the small-θ products stays at ~eps relative.
    k, b, t = 1e4, 20.0, T
    got = minimum_device_damping(np.array([1e-6 / t]), k, b, t, *case)[0]
    assert got == pytest.approx(
        LIMITS_AT_ZERO[case[:2]](k, b, t), abs=1e-9 * scale(k, b, t)
    )


def test_velocity_sampling_approximate_model_is_more_conservative():
    # Accurate/approximate factor: (θ/2)cot(θ/2) ≤ 1 for velocity sampling, so
    # where a positive b is needed (c > 0) the 1/T model asks for MORE damping.
    # This contradicts §6.3.6 ("less conservative but invalid") and the legends
    # of fig. 6.5. For position sampling the ratio is (θ/2)²/sin²(θ/2) ≥ 1, as the
    # thesis says.
    w = THETA[:-1] / T  # at θ = π both velocity Tustin bounds are 0
    acc = minimum_device_damping(w, 1e4, 20.0, T, "velocity", "tustin", "accurate")
    app = minimum_device_damping(w, 1e4, 20.0, T, "velocity", "tustin", "approximate")
    assert np.all(app > acc)
    acc = minimum_device_damping(
        w, 1e4, 20.0, T, "position", "backward_difference", "accurate"
    )
    app = minimum_device_damping(
        w, 1e4, 20.0, T, "position", "backward_difference", "approximate"
    )
    assert np.all(app[acc > 0] < acc[acc > 0])


# --------------------------------------------------------------------- figures
@pytest.mark.parametrize("figure", sorted(FIGURES))
def test_figure_surfaces_are_general_conditions(figure):
    spec = FIGURES[figure]
    theta = np.linspace(0.05, np.pi, 17)
    swept = np.linspace(*spec.swept_range, 5)
    fs = figure_surfaces(figure, theta, swept)
    assert fs.omega_t.shape == (17,) and fs.swept_values.shape == (5,)
    for label, method, model in spec.curves:
        assert fs.curves[label].shape == (17, 5) and fs.printed[label].shape == (17, 5)
        for j, v in enumerate(swept):
            k, b = (v, spec.fixed) if spec.swept == "stiffness" else (spec.fixed, v)
            if label == "accurate_worst_case":
                expect = worst_case_device_damping(
                    k, b, T, spec.sampling, method, model
                ).value
            else:
                expect = minimum_device_damping(
                    theta / T, k, b, T, spec.sampling, method, model
                )
            np.testing.assert_allclose(
                fs.curves[label][:, j], expect, rtol=0, atol=1e-12
            )


def test_figure_6_6_differences():
    # §6.4: position BD − Tustin = B(1 − cos ωT) ≥ 0; velocity BD − Tustin =
    # −(KT/2) cos²(ωT/2) ≤ 0 (printed with cos²(ωT); holds only for the
    # corrected (6.17)). K = 1e4 N/m, T = 0.005 s, so KT/2 = 25 N·s/m.
    a = figure_surfaces("6.6a")
    th, b = a.omega_t[:, None], a.swept_values[None, :]
    diff = a.curves["backward_difference"] - a.curves["tustin"]
    np.testing.assert_allclose(diff, b * (1 - np.cos(th)), rtol=0, atol=1e-12)
    v = figure_surfaces("6.6b")
    diff = v.curves["backward_difference"] - v.curves["tustin"]
    np.testing.assert_allclose(
        diff,
        np.broadcast_to(-25.0 * np.cos(th / 2) ** 2, diff.shape),
        rtol=0,
        atol=1e-12,
    )
    printed = v.printed["backward_difference"] - v.printed["tustin"]
    assert np.max(np.abs(printed - diff)) == pytest.approx(
        200.0, rel=1e-12
    )  # B sin²(π/2), B = 200


def test_figure_6_2_worst_case_dominates():
    for fig in ("6.2a", "6.2b"):
        fs = figure_surfaces(fig)
        assert np.all(fs.curves["accurate_worst_case"] >= fs.curves["accurate"] - 1e-12)
        np.testing.assert_allclose(
            fs.curves["accurate_worst_case"],
            fs.printed["accurate_worst_case"],
            rtol=1e-15,
        )


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"omega": 0.0}, "omega"),
        ({"omega": -1.0}, "omega"),
        ({"omega": np.nan}, "omega"),
        ({"omega": np.pi / T * (1 + 1e-9)}, r"omega must lie in \(0, π/time_step\]"),
        ({"omega": []}, "omega"),
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": np.inf}, "stiffness"),
        ({"damping": -0.1}, "damping"),
        ({"time_step": 0.0}, "time_step"),
        ({"time_step": -T}, "time_step"),
        ({"time_step": np.nan}, "time_step"),
        ({"time_step": "fast"}, "time_step"),
        ({"sampling": "pos"}, "sampling"),
        ({"method": "euler"}, "method"),
        ({"model": "exact"}, "model"),
    ],
)
def test_minimum_device_damping_validation(kwargs, match):
    args = {"omega": 100.0, "stiffness": 1e4, "damping": 20.0, "time_step": T}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        minimum_device_damping(**args)


def test_nyquist_frequency_is_accepted():
    # np.pi / T may round above π/T; the documented 1e-12 slack admits it.
    assert np.isfinite(
        minimum_device_damping(np.pi / T, 1e4, 20.0, T, method="tustin")
    ).all()


def test_other_validation_errors():
    with pytest.raises(ValueError, match="power"):
        aliasing_sum(100.0, T, 3)
    with pytest.raises(ValueError, match="z must"):
        virtual_wall_transfer_function(0.0, 1e4, 20.0, T)
    with pytest.raises(ValueError, match="method"):
        digital_integrator(1.5, T, "forward")
    with pytest.raises(ValueError, match="device_damping"):
        small_gain_satisfied(0.0, 100.0, 1e4, 20.0, T)
    with pytest.raises(ValueError, match="scalars"):
        worst_case_device_damping([1e4, 2e4], 20.0, T)
    with pytest.raises(ValueError, match="damping"):
        worst_case_device_damping(1e4, -20.0, T)
    with pytest.raises(ValueError, match="n_grid"):
        closed_form_checks(n_grid=4)
    with pytest.raises(ValueError, match="parameter_sets"):
        closed_form_checks([])
    with pytest.raises(ValueError, match="KT/2"):
        closed_form_checks([(0.0, 0.0, T)])
    with pytest.raises(ValueError, match="figure"):
        figure_surfaces("6.4")
    with pytest.raises(ValueError, match="swept_values"):
        figure_surfaces("6.2a", swept_values=[-1.0])
    with pytest.raises(ValueError, match="omega"):
        figure_surfaces("6.2a", omega_t=[0.0, 1.0])


# -------------------------------------------------------------- house keeping
def test_public_names_documented():
    # Same rule as tests/test_docstrings.py, for the haptics modules.
    for mod in (hb, pf, sys.modules["teleop_drake.haptics"]):
        assert mod.__doc__
    for mod, name in [(m, n) for m in (hb, pf) for n in m.__all__]:
        obj = getattr(mod, name)
        doc = inspect.getdoc(obj)
        assert doc and len(doc) > 20, name
        if inspect.isfunction(obj):
            missing = [p for p in inspect.signature(obj).parameters if p not in doc]
            assert not missing, f"{name}: {missing} undocumented"
