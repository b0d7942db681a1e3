"""Contact-estimator interface, Kelvin–Voigt identification, (7.18) velocity, RMSE%."""

import copy
import importlib
import inspect
import math

import numpy as np
import pytest

from teleop_drake.estimation import BLMF, BLMS, BLS, EWRLS, SPRLS, ExponentialForgetting
from teleop_drake.estimation.contact import (
    FilteredDifference,
    KelvinVoigtContactEstimator,
    _fast_deepcopy,
    filtered_difference,
    rmse_percent,
)

T = 1e-3  # s, the thesis's 1 kHz (§7.4.4)
K_TRUE, B_TRUE = 300.0, 5.0  # N/m, N·s/m: a soft KV contact (order of fig. 7.3)


def kv_data(duration=5.0):
    """Noiseless KV data, x = 5 mm + 1 mm sin(20πt): (7.25)'s excitation in contact."""
    t = np.arange(0.0, duration, T)
    x = 0.005 + 1e-3 * np.sin(20 * np.pi * t)
    v = 1e-3 * 20 * np.pi * np.cos(20 * np.pi * t)
    return x, v, K_TRUE * x + B_TRUE * v


def make_cores():
    return {
        "ewrls": EWRLS(2, 0.99, 1e6, [0.0, 0.0]),
        "sprls": SPRLS(2, 0.99, 1e6, [0.0, 0.0], 100.0, 2.0),  # §7.4.5's β, γ
        "bls": BLS(2, 300, [0.0, 0.0]),
        "blms": BLMS(2, 300, [0.0, 0.0]),
        "blmf": BLMF(2, 300, [0.0, 0.0]),
    }


# ----------------------------------------------------------------------- KV estimator


@pytest.mark.parametrize("name", sorted(make_cores()))
def test_kelvin_voigt_recovers_parameters_with_every_core(name):
    x, v, f = kv_data()
    est = KelvinVoigtContactEstimator(make_cores()[name])
    run = est.run(x, v, f)
    # The data satisfy (7.17) exactly, so every core's fixed point is the truth.
    # EWRLS/SPRLS with λ = 0.99 forget the prior as 0.99^k (1e-22 after 5000
    # samples); BLS solves the window exactly; BLMS/BLMF converge geometrically
    # (< 1e-6 relative after ~150 samples here). 1e-9 relative leaves room for
    # the normal equations' round-off (cond ≈ 1e3).
    np.testing.assert_allclose(run.params[-1], [K_TRUE, B_TRUE], rtol=1e-9)
    assert run.in_contact.all() and run.valid.all() and run.valid_ratio == 1.0
    np.testing.assert_allclose(est.params, run.params[-1], rtol=0, atol=0)


def test_kelvin_voigt_with_exponential_forgetting_matches_closed_form():
    x, v, f = kv_data(2.0)
    schedule = ExponentialForgetting(0.99, 5.0, T)  # §7.6.1
    est = KelvinVoigtContactEstimator(EWRLS(2, schedule, 1e4, [0.0, 0.0]))
    theta = est.run(x, v, f).params[-1]
    # λ → 1 keeps a prior weight Π λ_k ≈ e^{-2}: the estimate is the
    # regularised LS of the EWRLS Notes, not the truth. Evaluate it directly.
    k = np.arange(x.size)
    lam = 1.0 - 0.01 * np.exp(-5.0 * k * T)
    after = np.concatenate([np.cumprod(lam[::-1])[::-1][1:], [1.0]])  # Π_{i>j} λ_i
    prior = np.prod(lam) / 1e4
    phi = np.column_stack([x, v])
    info = prior * np.eye(2) + (phi * after[:, None]).T @ phi
    expected = np.linalg.solve(info, (phi * after[:, None]).T @ f)
    np.testing.assert_allclose(theta, expected, rtol=1e-9)  # round-off of 2000 updates
    assert abs(theta[0] / K_TRUE - 1) < 1e-3  # the prior's residual pull (3e-4 here)


def test_prediction_error_is_a_priori_and_force_law():
    est = KelvinVoigtContactEstimator(EWRLS(2, 1.0, 1.0, [100.0, 2.0]))
    assert math.isnan(est.last_prediction_error)
    est.step(0.01, 0.05, 3.0)
    # F̂ with θ_{-1} = [100, 2]: 100·0.01 + 2·0.05 = 1.1 N (eq. (7.16)).
    assert est.last_prediction_error == pytest.approx(3.0 - 1.1, abs=1e-15)
    assert est.predict_force(-0.001, 1.0) == 0.0  # out of contact (x ≤ 0)
    k, b = est.params
    np.testing.assert_allclose(
        est.predict_force([0.01, -0.01], [0.1, 0.1]),
        [k * 0.01 + b * 0.1, 0.0],
        rtol=1e-15,
    )


def test_gate_hold_and_reset():
    x, v, f = kv_data(0.5)
    hold = KelvinVoigtContactEstimator(
        EWRLS(2, 0.99, 1e6, [0.0, 0.0]), force_threshold=0.5
    )
    hold.run(x, v, f)
    before = hold.params
    hold.step(0.004, 0.0, 0.4)  # F ≤ threshold: contact lost
    assert not hold.in_contact and not hold.valid
    np.testing.assert_array_equal(hold.params, before)

    reset = KelvinVoigtContactEstimator(EWRLS(2, 0.99, 1e6, [1.0, 2.0]), 0.0, "reset")
    reset.run(x, v, f)
    reset.step(0.0, 0.0, 1.0)  # x ≤ 0: no contact → back to θ0 (§7.4.5)
    np.testing.assert_array_equal(reset.params, [1.0, 2.0])
    fresh = KelvinVoigtContactEstimator(EWRLS(2, 0.99, 1e6, [1.0, 2.0]))
    reset.step(x[0], v[0], f[0])
    fresh.step(x[0], v[0], f[0])
    np.testing.assert_array_equal(reset.params, fresh.params)  # covariance reset too

    gated = KelvinVoigtContactEstimator(
        EWRLS(2, 0.99, 1e6, [0.0, 0.0]), min_penetration=0.01
    )
    gated.step(0.01, 0.1, 5.0)  # x = min_penetration is outside (strict)
    assert not gated.in_contact


def test_run_equals_steps_and_continues():
    x, v, f = kv_data(0.6)
    a = KelvinVoigtContactEstimator(BLS(2, 50, [0.0, 0.0]))
    b = copy.deepcopy(a)
    whole = a.run(x, v, f)
    first = b.run(x[:300], v[:300], f[:300])
    second = b.run(x[300:], v[300:], f[300:])
    np.testing.assert_array_equal(
        whole.params, np.vstack([first.params, second.params])
    )
    np.testing.assert_array_equal(
        whole.prediction_error,
        np.concatenate([first.prediction_error, second.prediction_error]),
    )


def test_caller_core_is_not_advanced_and_copies_are_independent():
    core = EWRLS(2, 0.99, 1e6, [0.0, 0.0])
    est = KelvinVoigtContactEstimator(core)
    est.step(0.01, 0.1, 3.5)
    np.testing.assert_array_equal(core.theta, [0.0, 0.0])
    twin = copy.deepcopy(est)
    est.step(0.011, 0.1, 3.8)
    assert not np.array_equal(twin.params, est.params)
    twin.step(0.011, 0.1, 3.8)
    np.testing.assert_array_equal(twin.params, est.params)


def test_fast_deepcopy_behaves_as_deepcopy():
    x, v, f = kv_data(0.3)
    for core in make_cores().values():
        est = KelvinVoigtContactEstimator(core)
        est.run(x[:100], v[:100], f[:100])
        fast, slow = _fast_deepcopy(est, {}), copy.deepcopy(est)
        assert fast is not est and fast._core is not est._core
        a = fast.run(x[100:], v[100:], f[100:])
        b = slow.run(x[100:], v[100:], f[100:])
        c = est.run(x[100:], v[100:], f[100:])
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_array_equal(a.params, c.params)
    shared = np.zeros(2)
    holder = [shared, shared]
    copied = _fast_deepcopy(holder, {})
    assert copied[0] is copied[1] and copied[0] is not shared  # aliasing kept


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"x": math.nan}, "x must be finite"),
        ({"v": math.inf}, "v must be finite"),
        ({"F": math.nan}, "F must be finite"),
    ],
)
def test_non_finite_sample_raises(bad, match):
    est = KelvinVoigtContactEstimator(EWRLS(2, 1.0, 1.0, [0.0, 0.0]))
    sample = {"x": 0.01, "v": 0.0, "F": 1.0} | bad
    with pytest.raises(ValueError, match=match):
        est.step(**sample)


def test_constructor_errors():
    with pytest.raises(ValueError, match="n_params == 2"):
        KelvinVoigtContactEstimator(EWRLS(3, 1.0, 1.0, [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="core must be"):
        KelvinVoigtContactEstimator(object())
    with pytest.raises(ValueError, match="force_threshold"):
        KelvinVoigtContactEstimator(EWRLS(2, 1.0, 1.0, [0.0, 0.0]), force_threshold=-1)
    with pytest.raises(ValueError, match="outside_contact"):
        KelvinVoigtContactEstimator(EWRLS(2, 1.0, 1.0, [0.0, 0.0]), 0.0, "zero")
    with pytest.raises(ValueError, match="min_penetration"):
        KelvinVoigtContactEstimator(
            EWRLS(2, 1.0, 1.0, [0.0, 0.0]), min_penetration=math.nan
        )
    est = KelvinVoigtContactEstimator(EWRLS(2, 1.0, 1.0, [0.0, 0.0]))
    with pytest.raises(ValueError, match="one length"):
        est.run([0.1, 0.2], [0.0], [1.0, 1.0])


# ------------------------------------------------------------------ velocity (7.18)


@pytest.mark.parametrize("cutoff", [math.inf, 2 * math.pi * 50.0, 30.0])
def test_filtered_difference_batch_equals_stateful(rng, cutoff):
    x = np.cumsum(rng.normal(size=3000)) * 1e-4
    batch = filtered_difference(x, T, cutoff)
    f = FilteredDifference(T, cutoff)
    stepped = np.array([f.step(xi) for xi in x])
    np.testing.assert_array_equal(batch, stepped)  # bit-identical by construction
    assert batch[0] == 0.0  # starts at rest


def test_filtered_difference_without_filter_is_backward_difference(rng):
    x = rng.normal(size=100)
    v = filtered_difference(x, T)
    np.testing.assert_array_equal(v[1:], (x[1:] - x[:-1]) / T)


def test_filtered_difference_against_analytic_derivative():
    # x = A sin(ωt): after the transient (α^k), v_k is exactly the steady-state
    # response A |H| sin(ωt_k + ∠H) with H(z) = (1−α)(1−z⁻¹)/(T(1−αz⁻¹)) at
    # z = e^{jωT}; and |H(e^{jωT}) − jω| A bounds its distance to ẋ = Aω cos ωt.
    A, w, wc = 1.8e-3, 15.0, 2 * math.pi * 50.0  # §7.5.5's fastest sine, our cutoff
    t = np.arange(0.0, 2.0, T)
    v = filtered_difference(A * np.sin(w * t), T, wc)
    alpha = math.exp(-wc * T)
    z = np.exp(1j * w * T)
    H = (1 - alpha) * (1 - 1 / z) / (T * (1 - alpha / z))
    steady = A * np.imag(H * np.exp(1j * w * t))
    late = t > 0.2  # α^200 = e^{-63}: transient gone
    # Round-off: each x_k carries ≤ ½ ulp ≈ ε A, and the difference divides it
    # by T: ~2 ε A / T = 8e-16 m/s per sample (the filter's gain sum is 1).
    np.testing.assert_allclose(
        v[late], steady[late], rtol=0, atol=10 * 2 * np.finfo(float).eps * A / T
    )
    bound = abs(H - 1j * w) * A
    error = np.max(np.abs(v[late] - A * w * np.cos(w * t[late])))
    assert error <= bound * (1 + 1e-9)
    assert bound / (A * w) < 0.06  # the phase lag ≈ ω/ω_c (4.8 %) dominates


def test_filtered_difference_errors():
    with pytest.raises(ValueError, match="time_step"):
        filtered_difference([0.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="cutoff"):
        filtered_difference([0.0, 1.0], T, 0.0)
    with pytest.raises(ValueError, match="cutoff"):
        FilteredDifference(T, math.nan)
    with pytest.raises(ValueError, match="finite"):
        filtered_difference([0.0, math.nan], T)


# ----------------------------------------------------------------------- RMSE%


def test_rmse_percent_definition_and_exclusion():
    n_skip = 200  # ⌈0.2 s / 1 ms⌉, footnote 3 of §7.6.1
    force = np.full(1000, 2.0)
    predicted = force.copy()
    predicted[:n_skip] = 100.0  # the first 0.2 s of contact: excluded
    predicted[n_skip:] = 1.9  # 0.1 N error everywhere else
    assert rmse_percent(force, predicted, T) == pytest.approx(5.0, rel=1e-12)
    # two contact episodes: each drops its first 200 samples
    contact = np.ones(1000, bool)
    contact[500:600] = False
    predicted2 = np.full(1000, 1.9)
    predicted2[600:800] = 50.0
    predicted2[:200] = 50.0
    predicted2[500:600] = 50.0  # out of contact: ignored
    assert rmse_percent(force, predicted2, T, contact) == pytest.approx(5.0, rel=1e-12)
    # Table 7.2 style: from the first sample
    assert rmse_percent([1.0, 2.0], [1.0, 1.0], T, exclude_sec=0.0) == pytest.approx(
        100 * math.sqrt(1 / 5), rel=1e-14
    )


def test_rmse_percent_errors():
    with pytest.raises(ValueError, match="no sample"):
        rmse_percent(np.ones(100), np.ones(100), T)  # shorter than 0.2 s
    with pytest.raises(ValueError, match="one shape"):
        rmse_percent(np.ones(3), np.ones(4), T)
    with pytest.raises(ValueError, match="rms"):
        rmse_percent(np.zeros(3), np.ones(3), T, exclude_sec=0.0)
    with pytest.raises(ValueError, match="exclude_sec"):
        rmse_percent(np.ones(3), np.ones(3), T, exclude_sec=-1)


# ----------------------------------------------------------------------- docstrings

MY_MODULES = [
    "teleop_drake.estimation.contact",
    "teleop_drake.estimation.hunt_crossley",
    "teleop_drake.systems.estimators",
    "teleop_drake.systems.sensors",
    "teleop_drake.systems.varying_environments",
    "teleop_drake.diagrams.contact_probe",
    "teleop_drake.systems.probe",
    "teleop_drake.estimation.contact_config",
    "teleop_drake.estimation.metrics",
]


def _public(modules):
    for name in modules:
        mod = importlib.import_module(name)
        assert mod.__doc__, name
        for attr in mod.__all__:
            yield f"{name}.{attr}", getattr(mod, attr)


@pytest.mark.parametrize(
    "qualname, obj", [pytest.param(q, o, id=q) for q, o in _public(MY_MODULES)]
)
def test_every_parameter_is_documented(qualname, obj):
    # The project's tests/test_docstrings.py rule, applied to the ch. 7 modules,
    # including public methods of the classes.
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20, f"{qualname} lacks a docstring"
    targets = []
    if inspect.isclass(obj):
        targets.append((obj.__init__, doc + (inspect.getdoc(obj.__init__) or "")))
        for attr, member in vars(obj).items():
            if inspect.isfunction(member) and not attr.startswith("_"):
                targets.append((member, inspect.getdoc(member) or ""))
    elif inspect.isfunction(obj):
        targets.append((obj, doc))
    for func, text in targets:
        assert text, f"{qualname}.{func.__name__} lacks a docstring"
        try:
            params = inspect.signature(func).parameters
        except (TypeError, ValueError):
            continue
        skip = {
            "self",
            "cls",
            "args",
            "kwargs",
            "context",
            "output",
            "discrete_state",
            "state",
        }
        missing = [p for p in params if p not in skip and p not in text]
        assert not missing, f"{qualname}.{func.__name__}: {missing} not described"


class _NaNCore:
    """A 2-parameter core that diverges: its estimate is NaN after any step."""

    n_params = 2
    theta = np.zeros(2)

    def step(self, phi, y):
        return np.full(2, math.nan)

    def reset(self):
        pass


def test_valid_is_never_true_on_nan():
    est = KelvinVoigtContactEstimator(_NaNCore())
    est.step(0.01, 0.0, 3.0)
    assert est.in_contact and not est.valid
    run = est.run(np.full(3, 0.01), np.zeros(3), np.full(3, 3.0))
    assert run.in_contact.all() and not run.valid.any()


def test_run_checks_the_whole_record_before_the_first_update():
    """Before: 1000 updates were applied, then the NaN at sample 1000 raised."""
    x, v, force = kv_data(2.0)
    force = force.copy()
    force[1000] = math.nan
    est = KelvinVoigtContactEstimator(EWRLS(2, 0.99, 1e6, [0.0, 0.0]))
    before = est.core.covariance
    with pytest.raises(
        ValueError, match=r"F must be finite; F\[1000\] = nan \(1 non-finite"
    ):
        est.run(x, v, force)
    np.testing.assert_array_equal(est.params, [0.0, 0.0])
    np.testing.assert_array_equal(est.core.covariance, before)
    assert math.isnan(est.last_prediction_error)
    with pytest.raises(ValueError, match="V must be a real array"):
        est.run(x, ["a"] * x.size, force)
