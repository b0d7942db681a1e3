"""The contract every linear estimation core keeps (thesis ch. 7, app. B).

Generic tests over a registry of all cores (in the spirit of dm_control's
suite tests): ``step`` equals ``run``, determinism, deep-copy independence,
``reset``, the a-priori error, shape and finiteness checks, and docstring
coverage. The data helpers here are shared by the per-method test modules.
"""

import copy
import importlib
import inspect

import numpy as np
import pytest

from teleop_drake.estimation import (
    BLMF,
    BLMS,
    BLS,
    EWRLS,
    SPRLS,
    ExponentialForgetting,
)

EPS = np.finfo(float).eps
PERIOD = 1e-3  # s, the 1 kHz control rate of §7.4.4
KV_THETA = np.array([300.0, 5.0])  # K (N/m), B (N·s/m): a soft contact (§7.4.5)
APPENDIX_B_THETA = np.array([2.0, 2.0, 2.0, -0.1])  # eq. (B.1) for k ∈ K1


def kv_data(rng, n, theta=KV_THETA, noise=0.0):
    """KV regression (7.17): ``φ = [x, ẋ]`` (m, m/s), ``F = Kx + Bẋ`` (N).

    Penetration 5 mm with a 10 Hz, 1 mm excitation (7.25) plus a 3.7 Hz,
    0.5 mm one (seeded random phases), sampled at ``PERIOD``; exact ``ẋ``.
    """
    t = np.arange(n) * PERIOD
    omega = 2 * np.pi * np.array([10.0, 3.7])  # rad/s
    amplitude = np.array([1e-3, 5e-4])  # m
    arg = np.outer(t, omega) + rng.uniform(0, 2 * np.pi, 2)
    x = 5e-3 + np.sin(arg) @ amplitude
    v = np.cos(arg) @ (amplitude * omega)
    phi = np.column_stack([x, v])
    return phi, phi @ theta + noise * rng.standard_normal(n)


def appendix_b_data(rng, n, theta=APPENDIX_B_THETA, noise=0.0):
    """Eq. (B.1) with constant parameters: ``φ_k = [1, u_{k−1}, u²_{k−1}, y_{k−1}]``.

    ``u ~ N(0, 1)`` and noise ``n_k ~ N(0, noise²)`` as in appendix B.1.1.
    """
    u = rng.standard_normal(n)
    phi = np.empty((n, 4))
    y = np.empty(n)
    previous = 0.0
    for k in range(n):
        phi[k] = [1.0, u[k - 1] if k else 0.0, u[k - 1] ** 2 if k else 0.0, previous]
        y[k] = phi[k] @ theta + noise * rng.standard_normal()
        previous = y[k]
    return phi, y


def gaussian_data(rng, n, m, noise=0.1, jump_at=None):
    """Gaussian regressors with noise; the parameters jump at ``jump_at``."""
    phi = rng.standard_normal((n, m))
    theta = np.tile(np.arange(1.0, m + 1), (n, 1))
    if jump_at is not None:
        theta[jump_at:] *= -3.0
    return phi, np.einsum("ij,ij->i", phi, theta) + noise * rng.standard_normal(n)


FACTORIES = {
    "EWRLS": lambda m: EWRLS(m, 0.98, 10.0, np.zeros(m)),
    "EWRLS-exponential": lambda m: EWRLS(
        m, ExponentialForgetting(0.99, 5.0, PERIOD), 10.0, np.zeros(m)
    ),
    "SPRLS": lambda m: SPRLS(m, 1.0, 10.0, np.zeros(m), 0.5, 2.0),
    "SPRLS-reset": lambda m: SPRLS(
        m,
        ExponentialForgetting(0.99, 5.0, PERIOD),
        10.0,
        np.zeros(m),
        0.5,
        2.0,
        reset_forgetting_on_perturbation=True,
    ),
    "BLS": lambda m: BLS(m, 12, np.zeros(m)),
    "BLMS": lambda m: BLMS(m, 12, np.zeros(m)),
    "BLMF": lambda m: BLMF(m, 12, np.zeros(m)),
}
CASES = [(name, m) for name in FACTORIES for m in (1, 2, 3)]


def make(name, m):
    """A fresh estimator from the registry."""
    return FACTORIES[name](m)


def data(seed, m, n=200):
    """Noisy Gaussian data with a parameter jump (exercises SPRLS kicks)."""
    return gaussian_data(np.random.default_rng(seed), n, m, jump_at=n // 2)


@pytest.mark.parametrize("name, m", CASES)
def test_step_by_step_equals_run(name, m):
    phi, y = data(1, m)
    theta, errors = make(name, m).run(phi, y, return_errors=True)
    est = make(name, m)
    for k in range(len(y)):
        # Same arithmetic in the same order: bit-for-bit identical.
        np.testing.assert_array_equal(est.step(phi[k], y[k]), theta[k])
        assert est.last_error == errors[k]
    np.testing.assert_array_equal(est.theta, theta[-1])


@pytest.mark.parametrize("name, m", CASES)
def test_deterministic_and_shapes(name, m):
    phi, y = data(2, m)
    first = make(name, m).run(phi, y)
    second = make(name, m).run(phi, y)
    assert first.shape == (len(y), m)
    np.testing.assert_array_equal(first, second)
    assert np.isfinite(first).all()
    theta, errors = make(name, m).run(phi[:0], y[:0], return_errors=True)
    assert theta.shape == (0, m) and errors.shape == (0,)


@pytest.mark.parametrize("name, m", CASES)
def test_deepcopy_is_independent(name, m):
    phi, y = data(3, m)
    reference = make(name, m).run(phi, y)
    est = make(name, m)
    est.run(phi[:120], y[:120])
    clone = copy.deepcopy(est)
    other_phi, other_y = data(4, m)
    est.run(other_phi, other_y)  # must not disturb the clone
    np.testing.assert_array_equal(clone.run(phi[120:], y[120:]), reference[120:])


@pytest.mark.parametrize("name, m", CASES)
def test_reset_restores_the_initial_state(name, m):
    phi, y = data(5, m)
    est = make(name, m)
    initial = est.theta
    est.run(*data(6, m))
    est.reset()
    np.testing.assert_array_equal(est.theta, initial)
    assert np.isnan(est.last_error)
    np.testing.assert_array_equal(est.run(phi, y), make(name, m).run(phi, y))


@pytest.mark.parametrize("name, m", CASES)
def test_last_error_is_a_priori(name, m):
    phi, y = data(7, m)
    est = make(name, m)
    theta, errors = est.run(phi, y, return_errors=True)
    previous = np.vstack([np.zeros(m), theta[:-1]])
    expected = y - np.einsum("ij,ij->i", phi, previous)
    # e_k = y_k − φ_kᵀθ̂_{k−1}, summed in another order here: the two differ by
    # at most the rounding bound of an m-term dot product and one subtraction.
    scale = np.einsum("ij,ij->i", np.abs(phi), np.abs(previous)) + np.abs(y)
    assert np.all(np.abs(errors - expected) <= 2 * (m + 1) * EPS * scale)


@pytest.mark.parametrize("name", FACTORIES)
def test_returned_arrays_are_copies(name):
    est = make(name, 2)
    theta = est.step([1.0, 2.0], 3.0)
    held = est.theta
    theta[:] = 99.0
    held[:] = 99.0
    assert not np.any(est.theta == 99.0)


@pytest.mark.parametrize(
    "build",
    [
        lambda t: EWRLS(2, 1.0, 1.0, t),
        lambda t: SPRLS(2, 1.0, 1.0, t, 1.0, 1.0),
        lambda t: BLS(2, 5, t),
        lambda t: BLMS(2, 5, t),
        lambda t: BLMF(2, 5, t),
    ],
)
def test_constructor_copies_initial_theta(build):
    initial = np.array([0.5, -0.5])
    est = build(initial)
    initial[:] = 7.0
    est.step([1.0, 1.0], 0.0)
    est.reset()
    np.testing.assert_array_equal(est.theta, [0.5, -0.5])


@pytest.mark.parametrize("name", FACTORIES)
@pytest.mark.parametrize(
    "call, match",
    [
        (lambda e: e.step([1.0], 0.0), "phi must have shape"),
        (lambda e: e.step([[1.0, 2.0]], 0.0), "phi must have shape"),
        (lambda e: e.step([1.0, np.nan], 0.0), "phi must be finite"),
        (lambda e: e.step([1.0, 2.0], np.inf), "y must be finite"),
        (lambda e: e.step([1.0, 2.0], [1.0]), "y must be a scalar"),
        (lambda e: e.step([1.0, 2.0], "1"), "y must be finite"),
        (lambda e: e.step(["a", 2.0], 1.0), "phi must be a real array"),
        (lambda e: e.run([["a", 2.0]], [1.0]), "Phi and Y must be real arrays"),
        (lambda e: e.run(np.ones((3, 3)), np.ones(3)), "Phi must have shape"),
        (lambda e: e.run(np.ones(3), np.ones(3)), "Phi must have shape"),
        (lambda e: e.run(np.ones((3, 2)), np.ones(4)), "Y must have shape"),
        (lambda e: e.run(np.ones((3, 2)), [1.0, np.nan, 1.0]), "must be finite"),
    ],
)
def test_bad_samples_raise(name, call, match):
    est = make(name, 2)
    with pytest.raises(ValueError, match=match):
        call(est)
    # A rejected sample leaves the estimator untouched.
    np.testing.assert_array_equal(est.theta, np.zeros(2))
    assert np.isnan(est.last_error)


@pytest.mark.parametrize("cls", [EWRLS, SPRLS, BLS, BLMS, BLMF])
@pytest.mark.parametrize("n_params", [0, -1, 1.5, 2.0, True, "2"])
def test_bad_n_params_raises(cls, n_params):
    args = {
        EWRLS: (1.0, 1.0, np.zeros(2)),
        SPRLS: (1.0, 1.0, np.zeros(2), 1.0, 1.0),
        BLS: (5, np.zeros(2)),
        BLMS: (5, np.zeros(2)),
        BLMF: (5, np.zeros(2)),
    }[cls]
    with pytest.raises(ValueError, match=r"n_params must be an integer ≥ 1"):
        cls(n_params, *args)


@pytest.mark.parametrize("cls", [EWRLS, SPRLS, BLS, BLMS, BLMF])
@pytest.mark.parametrize(
    "initial_theta, match",
    [
        (np.zeros(3), r"initial_theta must have shape \(2,\)"),
        (np.zeros((2, 1)), r"initial_theta must have shape \(2,\)"),
        ([0.0, np.inf], "initial_theta must be finite"),
        (["a", 1.0], "initial_theta must be a real array"),
    ],
)
def test_bad_initial_theta_raises(cls, initial_theta, match):
    with pytest.raises(ValueError, match=match):
        if cls is EWRLS:
            cls(2, 1.0, 1.0, initial_theta)
        elif cls is SPRLS:
            cls(2, 1.0, 1.0, initial_theta, 1.0, 1.0)
        else:
            cls(2, 5, initial_theta)


@pytest.mark.parametrize("cls", [BLS, BLMS, BLMF])
@pytest.mark.parametrize("window", [1, 0, 2.5, None])
def test_window_shorter_than_n_params_raises(cls, window):
    with pytest.raises(ValueError, match=r"window must be an integer ≥ n_params = 2"):
        cls(2, window, np.zeros(2))


MODULES = [
    "teleop_drake.estimation._core",
    "teleop_drake.estimation.ewrls",
    "teleop_drake.estimation.sprls",
    "teleop_drake.estimation.bls",
    "teleop_drake.estimation.blms",
    "teleop_drake.estimation.blmf",
]


def documented_callables():
    for name in MODULES:
        module = importlib.import_module(name)
        assert module.__doc__ and "eq" in module.__doc__, f"{name}: module docstring"
        for attr in module.__all__:
            obj = getattr(module, attr)
            yield pytest.param(obj, id=f"{name}.{attr}")
            if inspect.isclass(obj):
                for method_name, method in vars(obj).items():
                    if inspect.isfunction(method) and not method_name.startswith("_"):
                        yield pytest.param(method, id=f"{name}.{attr}.{method_name}")


@pytest.mark.parametrize("obj", list(documented_callables()))
def test_every_parameter_is_documented(obj):
    # As tests/test_docstrings.py (which does not list these modules), extended
    # to public methods: a numpydoc entry "name :" for every parameter.
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20, f"{obj.__qualname__} lacks a docstring"
    target = obj.__init__ if inspect.isclass(obj) else obj
    params = [
        p for p in inspect.signature(target).parameters if p not in {"self", "cls"}
    ]
    missing = [p for p in params if f"{p} :" not in doc]
    assert not missing, f"{obj.__qualname__}: parameters {missing} are not described"
