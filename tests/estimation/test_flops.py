"""Flop counts of one BLS, BLMF and EWRLS iteration: each formula equals the operations
of an implementation of that formulation run on counting scalars, and that
implementation computes the estimator (against lstsq, the library's EWRLS and
blmf_gain)."""

import math

import numpy as np
import pytest

from teleop_drake.estimation import EWRLS, blmf_gain
from teleop_drake.estimation.flops import (
    CARDANO_FLOPS,
    blmf_flops,
    bls_flops,
    ewrls_flops,
    iteration_flops,
)


class Counted(float):
    """A float whose arithmetic (+, −, ×, ÷; sign changes free) adds to ``Counted.flops``."""

    flops = 0

    def _op(self, value):
        Counted.flops += 1
        return Counted(value)

    def __add__(self, other):
        return self._op(float(self) + float(other))

    def __radd__(self, other):
        return self._op(float(other) + float(self))

    def __sub__(self, other):
        return self._op(float(self) - float(other))

    def __rsub__(self, other):
        return self._op(float(other) - float(self))

    def __mul__(self, other):
        return self._op(float(self) * float(other))

    def __rmul__(self, other):
        return self._op(float(other) * float(self))

    def __truediv__(self, other):
        return self._op(float(self) / float(other))

    def __neg__(self):
        return Counted(-float(self))


def sqrt(x):
    return x._op(math.sqrt(x))


def cbrt(x):
    return x._op(math.copysign(abs(float(x)) ** (1 / 3), float(x)))


def dot(u, v):
    total = u[0] * v[0]
    for a, b in zip(u[1:], v[1:], strict=True):
        total = total + a * b
    return total


def total(values):
    out = values[0]
    for v in values[1:]:
        out = out + v
    return out


def counted(array):
    return [[Counted(v) for v in row] for row in np.atleast_2d(array)]


def bls_iteration(Phi, Y):
    """θ = (ΦᵀΦ)⁻¹ΦᵀY: the symmetric Gram matrix, ΦᵀY, Cholesky, two solves."""
    p = len(Phi[0])
    cols = [[row[i] for row in Phi] for i in range(p)]
    G = {(i, k): dot(cols[i], cols[k]) for i in range(p) for k in range(i, p)}
    r = [dot(cols[i], Y) for i in range(p)]
    L = {}
    for j in range(p):
        s = G[(j, j)]
        for k in range(j):
            s = s - L[(j, k)] * L[(j, k)]
        L[(j, j)] = sqrt(s)
        for i in range(j + 1, p):
            s = G[(j, i)]
            for k in range(j):
                s = s - L[(i, k)] * L[(j, k)]
            L[(i, j)] = s / L[(j, j)]
    z = []
    for i in range(p):
        s = r[i]
        for k in range(i):
            s = s - L[(i, k)] * z[k]
        z.append(s / L[(i, i)])
    theta = [None] * p
    for i in reversed(range(p)):
        s = z[i]
        for k in range(i + 1, p):
            s = s - L[(k, i)] * theta[k]
        theta[i] = s / L[(i, i)]
    return theta


def ewrls_iteration(P, theta, phi, y, lam):
    Pphi = [dot(row, phi) for row in P]
    denominator = lam + dot(phi, Pphi)
    gain = [v / denominator for v in Pphi]
    e = y - dot(phi, theta)
    theta = [t + k * e for t, k in zip(theta, gain, strict=True)]
    P = [
        [(P[i][k] - gain[i] * Pphi[k]) / lam for k in range(len(phi))]
        for i in range(len(phi))
    ]
    return theta, P


def cardano(A, B, C, D):
    b, c, d = B / A, C / A, D / A
    b2 = b * b
    p = c - b2 / 3
    q = b2 * b * (2 / 27) - b * c / 3 + d
    h = q / 2
    r = p / 3
    s = sqrt(h * h + r * r * r)
    return cbrt(-h + s) + cbrt(-h - s) - b / 3


def blmf_iteration(Phi, Y, theta):
    W, p = len(Phi), len(theta)
    e = [y - dot(phi, theta) for phi, y in zip(Phi, Y, strict=True)]
    e2 = [v * v for v in e]
    e3 = [v * w for v, w in zip(e2, e, strict=True)]
    g = [-dot([Phi[j][i] for j in range(W)], e3) for i in range(p)]
    norm = sqrt(dot(g, g))
    u = [v / -norm for v in g]
    a = [dot(phi, u) for phi in Phi]
    a2 = [v * v for v in a]
    a3 = [v * w for v, w in zip(a2, a, strict=True)]
    a4 = [v * v for v in a2]
    A = total(a4)
    B = -(3 * total([v * w for v, w in zip(a3, e, strict=True)]))
    C = 3 * total([v * w for v, w in zip(a2, e2, strict=True)])
    gain = cardano(A, B, C, -norm)
    return [t + gain * v for t, v in zip(theta, u, strict=True)], gain, a, e


def _count(function, *args):
    Counted.flops = 0
    out = function(*args)
    return out, Counted.flops


def _data(p, w, seed):
    rng = np.random.default_rng(seed)
    Phi = rng.normal(size=(w, p))
    Y = Phi @ rng.normal(size=p) + 0.1 * rng.normal(size=w)
    return Phi, Y


@pytest.mark.parametrize("p, w", [(1, 1), (2, 10), (2, 37), (3, 12), (4, 9)])
def test_bls_count_is_the_batch_solve_on_the_window(p, w):
    Phi, Y = _data(p, w, seed=10 * p + w)
    theta, flops = _count(bls_iteration, counted(Phi), counted(Y)[0])
    assert flops == bls_flops(p, w)
    expected = np.linalg.lstsq(Phi, Y, rcond=None)[0]
    # well-conditioned Gram matrices: the normal equations lose only ~κ ε
    np.testing.assert_allclose(np.array(theta, float), expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("p", [1, 2, 3, 5])
def test_ewrls_count_is_one_library_step(p):
    rng = np.random.default_rng(p)
    phi, y, theta0 = rng.normal(size=p), float(rng.normal()), rng.normal(size=p)
    M = rng.normal(size=(p, p))
    P0 = M @ M.T + p * np.eye(p)
    (theta, P), flops = _count(
        ewrls_iteration, counted(P0), counted(theta0)[0], counted(phi)[0], y, 0.98
    )
    assert flops == ewrls_flops(p)
    lib = EWRLS(p, 0.98, P0, theta0, max_covariance=1e12)
    lib.step(phi, y)
    # the same formulas in another order: agreement to a few ulps
    np.testing.assert_allclose(np.array(theta, float), lib.theta, rtol=1e-12)
    np.testing.assert_allclose(np.array(P, float), lib.covariance, rtol=1e-12)


@pytest.mark.parametrize("p, w", [(1, 3), (2, 10), (2, 300), (3, 17)])
def test_blmf_count_is_one_optimal_gain_step(p, w):
    Phi, Y = _data(p, w, seed=p + w)
    theta0 = np.zeros(p)
    (theta, gain, a, e), flops = _count(
        blmf_iteration, counted(Phi), counted(Y)[0], counted(theta0)[0]
    )
    assert flops == blmf_flops(p, w)
    a, e = np.array(a, float), np.array(e, float)
    # plain Cardano against the library's refined root: both are the cubic's one
    # real root, far from a triple root on random data (relative error ~1e-14)
    assert float(gain) == pytest.approx(blmf_gain(a, e), rel=1e-9)
    cost = lambda t: np.sum((Y - Phi @ t) ** 4)  # noqa: E731
    assert cost(np.array(theta, float)) < cost(theta0)


def test_cardano_count():
    root, flops = _count(cardano, *map(Counted, (1.0, -6.0, 12.0, -7.0)))
    assert flops == CARDANO_FLOPS
    assert float(root) == pytest.approx(1.0, rel=1e-12)  # (λ − 2)³ + 1 = 0


def test_thesis_parameters_two():
    """The §7.4 KV model (P = 2) at Table 7.4's windows: BLMF costs most at both."""
    assert [bls_flops(2, w) for w in (10, 300)] == [108, 3008]
    assert [blmf_flops(2, w) for w in (10, 300)] == [243, 6333]
    assert ewrls_flops(2) == 32
    assert iteration_flops("EWRLS", 2, 300) == 32


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="method must be 'BLS', 'BLMF' or 'EWRLS'"):
        iteration_flops("RLS", 2, 10)
    with pytest.raises(ValueError, match="n_params must be an integer ≥ 1; got 0"):
        ewrls_flops(0)
    with pytest.raises(ValueError, match="window must be an integer ≥ n_params = 3"):
        bls_flops(3, 2)
    with pytest.raises(ValueError, match="window must be an integer ≥ n_params = 2"):
        blmf_flops(2, 1.5)
