"""Time γe (eq. (3.15)) over 10⁴ frequencies × 10³ environments.

The vectorised library call is timed against two per-frequency Python loops
run in this process on the same data:

* ``python loop``: per frequency, the 2×2 H → S conversion, the circle and the
  γe of every environment in plain Python (the baseline of the issue);
* ``numpy per frequency``: the same loop with the environments of one
  frequency handled by numpy (a stronger baseline).

Prints the ratios and checks all three agree.
Run: ``python benchmarks/bench_gamma.py [--n-freq N --n-env M --repeats R]``.
"""

import argparse
import time

import numpy as np

from teleop_drake.twoport import TransferFunction as T
from teleop_drake.twoport import (
    four_channel_network,
    mass_damper_spring,
    robust_stability_parameter,
    transparency_optimized,
)


def gamma_python_loop(omega, h, z_e):
    """Baseline: one frequency at a time, plain Python arithmetic throughout."""
    out = [[0.0] * z_e.shape[1] for _ in range(omega.size)]
    for k in range(omega.size):
        (h11, h12), (h21, h22) = h[k].tolist()
        # S = diag(1, -1)(H - I)(H + I)^-1 for b = 1, written out for 2×2.
        a11, a12, a21, a22 = h11 + 1, h12, h21, h22 + 1
        det = a11 * a22 - a12 * a21
        i11, i12, i21, i22 = a22 / det, -a12 / det, -a21 / det, a11 / det
        m11, m12, m21, m22 = h11 - 1, h12, h21, h22 - 1
        s11 = m11 * i11 + m12 * i21
        s12 = m11 * i12 + m12 * i22
        s21 = -(m21 * i11 + m22 * i21)
        s22 = -(m21 * i12 + m22 * i22)
        delta = s11 * s22 - s12 * s21
        d = abs(s22) ** 2 - abs(delta) ** 2
        centre = (s22 - delta * s11.conjugate()).conjugate() / d
        r2 = (abs(s12 * s21) / abs(d)) ** 2
        sign = 1.0 if d > 0 else -1.0
        row = out[k]
        for j, z in enumerate(z_e[k].tolist()):
            g = (z - 1) / (z + 1)
            row[j] = (abs(g - centre) ** 2 - r2) * sign
    return np.array(out)


def gamma_numpy_loop(omega, h, z_e):
    """Stronger baseline: one frequency at a time, environments with numpy."""
    out = np.empty(z_e.shape)
    eye = np.eye(2)
    flip = np.diag([1.0, -1.0])
    for k in range(omega.size):
        hk = h[k]
        s = flip @ (hk - eye) @ np.linalg.inv(hk + eye)
        s11, s12, s21, s22 = s[0, 0], s[0, 1], s[1, 0], s[1, 1]
        delta = s11 * s22 - s12 * s21
        d = abs(s22) ** 2 - abs(delta) ** 2
        centre = np.conj(s22 - delta * np.conj(s11)) / d
        radius = abs(s12 * s21) / abs(d)
        g = (z_e[k] - 1) / (z_e[k] + 1)
        out[k] = (np.abs(g - centre) ** 2 - radius**2) * np.sign(d)
    return out


def best_of(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-freq", type=int, default=10_000)
    parser.add_argument("--n-env", type=int, default=1_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2011)
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    omega = np.linspace(0.1, 1000.0, args.n_freq)
    arch = transparency_optimized(
        T([0.7, 0]), T([0.5, 0]), T.pd(29.4, 630), T.pd(1300, 25000), acceleration=False
    )
    tp = four_channel_network(omega, arch)
    z_e = mass_damper_spring(
        omega,
        rng.uniform(0, 2, args.n_env),
        rng.uniform(0, 20, args.n_env),
        rng.uniform(0, 5000, args.n_env),
    )

    def vectorised():
        tp._s = None  # include the H -> S conversion, as the loop does
        return robust_stability_parameter(tp, z_e)

    t_vec, g_vec = best_of(vectorised, args.repeats)
    t_np, g_np = best_of(lambda: gamma_numpy_loop(omega, tp.h, z_e), args.repeats)
    t_py, g_py = best_of(lambda: gamma_python_loop(omega, tp.h, z_e), 1)
    err = max(np.max(np.abs(g_vec - g) / (1 + np.abs(g))) for g in (g_np, g_py))
    print(f"γe over {args.n_freq} frequencies × {args.n_env} environments")
    print(f"  vectorised (best of {args.repeats})       {t_vec * 1e3:10.1f} ms")
    print(
        f"  numpy per frequency (best of {args.repeats})  {t_np * 1e3:10.1f} ms"
        f"   ratio {t_np / t_vec:7.1f} x"
    )
    print(
        f"  python loop (1 run)             {t_py * 1e3:10.1f} ms   ratio {t_py / t_vec:7.1f} x"
    )
    print(f"  max rel. difference             {err:10.2e}")
    if err > 1e-9:
        raise SystemExit("vectorised and loop results disagree")


if __name__ == "__main__":
    main()
