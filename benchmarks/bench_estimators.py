"""Per-sample cost of the linear estimator cores (thesis §7.4.5, Table 7.4).

What is measured
----------------
Each core of :mod:`teleop_drake.estimation` (EWRLS, SPRLS, BLS, BLMS, BLMF)
identifies the Kelvin–Voigt model (7.17), ``φ = [x, ẋ]``, ``m = 2``, on
seeded data: 5 mm penetration with 10 Hz and 3.7 Hz excitation at 1 kHz,
``K`` jumping 300 → 600 N/m halfway, 0.05 N noise. The cost per sample is
the CPU time of the best of ``--repeats`` passes over the record (per chunk
of 500 samples), through ``step`` (one call
per sample with its input checks, as a Drake system uses it) and through
``run`` (the batch loop), at window lengths ``W = 10`` and ``W = 300``,
single-threaded (the BLAS thread count is pinned to 1 before NumPy loads).

The thesis's Table 7.4 is printed alongside (MATLAB on a 3.2 GHz Pentium IV,
so only the ratios between methods compare). The BLS ratio is against a
baseline run in this process on the same data: per-step
``numpy.linalg.lstsq`` on the window (a doubled ring buffer, as the library's),
which solves the same problem without the incremental normal equations; the
two are checked to agree.

The drift of BLS's incrementally maintained Gram matrix is also measured:
the largest deviation of each entry from ``ΦᵀΦ`` recomputed from the window,
relative to ``√(M_ii M_jj)``, over a long record, with the library's
re-accumulation rule and with plain rank-one updates only, on stationary data
and after a transient 1e6 times larger leaves the window.

The ch. 7 contact estimators (HC single and double stage, KV; §7.5–7.6)
are timed on a seeded Hunt–Crossley record through their batch ``run``
(which checks the arrays once) against a loop of their public ``step``
(which checks every sample); the two must give identical estimates.

Run: ``python3 benchmarks/bench_estimators.py [--quick] [--samples N --repeats R]``.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"  # before NumPy is imported

import argparse
import time

import numpy as np

from teleop_drake.estimation import BLMF, BLMS, BLS, EWRLS, SPRLS
from teleop_drake.estimation._core import GramWindow, SlidingWindow
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    make_contact_estimator,
)

PERIOD = 1e-3  # s, 1 kHz (§7.4.4)
WINDOWS = (10, 300)

# Thesis Table 7.4 (§7.4.5, p. 162), "Effect of window size: minimum sampling
# time (ms.)": one iteration of soft-contact identification, 2 parameters,
# MATLAB on a 3.2 GHz Pentium IV; columns W = 10 and W = 300.
TABLE_7_4_MS = {
    "BLS": (0.24, 0.40),
    "BLMF": (0.41, 4.92),
    "EWRLS": (0.21, 0.21),
}
# Thesis Table B.2 (appendix B.1.3, p. 272): seconds per 1500 iterations of
# eq. (B.1) (4 parameters) at L = 10, 50, 100; the only thesis timing of BLMS.
TABLE_B_2_S_PER_1500 = {
    "BLMF": (0.6238, 1.4997, 2.5635),
    "BLMS": (0.1760, 0.1924, 0.2160),
    "EWRLS": (0.1344, 0.1322, 0.1351),
}

FACTORIES = {
    "EWRLS": lambda w: EWRLS(2, 0.9967, 1e6, np.zeros(2)),  # §7.4.5's λ_f
    "SPRLS": lambda w: SPRLS(2, 1.0, 1e6, np.zeros(2), 100.0, 2.0),  # §7.4.5's β, γ
    "BLS": lambda w: BLS(2, w, np.zeros(2)),
    "BLMS": lambda w: BLMS(2, w, np.zeros(2)),
    "BLMF": lambda w: BLMF(2, w, np.zeros(2)),
}


def kv_record(n, seed):
    """Seeded KV regression (7.17) with a stiffness jump; ``(Phi, F)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    omega = 2 * np.pi * np.array([10.0, 3.7])  # rad/s
    amplitude = np.array([1e-3, 5e-4])  # m
    arg = np.outer(t, omega) + rng.uniform(0, 2 * np.pi, 2)
    x = 5e-3 + np.sin(arg) @ amplitude
    v = np.cos(arg) @ (amplitude * omega)
    stiffness = np.where(np.arange(n) < n // 2, 300.0, 600.0)  # N/m
    force = stiffness * x + 5.0 * v + 0.05 * rng.standard_normal(n)  # N
    return np.column_stack([x, v]), force


CHUNK = 500  # samples per timed chunk


def best_per_sample(make, phi, force, repeats, use_step):
    """Per-sample CPU time (s): for each chunk of ``CHUNK`` samples the best of
    ``repeats`` passes over the whole record (a fresh estimator each pass),
    averaged over the chunks. Process CPU time of short chunks, each keeping
    its best, makes the figure robust to other load on a shared machine (on
    an idle one it equals the wall-clock time).
    """
    starts = range(0, len(force), CHUNK)
    best = np.full(len(starts), np.inf)
    for _ in range(repeats):
        est = make()
        for i, start in enumerate(starts):
            block = slice(start, start + CHUNK)
            t0 = time.process_time()
            if use_step:
                for row, f in zip(phi[block], force[block], strict=True):
                    est.step(row, f)
            else:
                est.run(phi[block], force[block])
            best[i] = min(best[i], time.process_time() - t0)
    return best.sum() / len(force)


class LstsqBLS:
    """Baseline: ``numpy.linalg.lstsq`` on the ring-buffered window at every step.

    Parameters
    ----------
    window : int
        Window length ``W`` (samples).
    """

    def __init__(self, window):
        self._buffer = SlidingWindow(2, window)
        self.theta = np.zeros(2)

    def run(self, phi, force):
        """Estimates after each sample, shape ``(N, 2)``, as :meth:`BLS.run`."""
        out = np.empty(phi.shape)
        buffer = self._buffer
        for k, (row, f) in enumerate(zip(phi, force.tolist(), strict=True)):
            buffer.push(row, f)
            if buffer.count >= 2:
                rows = buffer.rows
                self.theta = np.linalg.lstsq(rows[:, :2], rows[:, 2], rcond=None)[0]
            out[k] = self.theta
        return out


class PlainGramWindow(GramWindow):
    """The library's Gram window without re-accumulation (for the drift study)."""

    def refresh(self):
        """Do nothing: rank-one additions and removals only."""


def gram_drift(window_type, phi, force, window, every):
    """Largest entry drift of the maintained Gram matrix, relative to √(M_ii M_jj)."""
    gram_window = window_type(2, window)
    worst = 0.0
    for k, (row, f) in enumerate(zip(phi, force.tolist(), strict=True)):
        gram_window.push(row, f)
        if k >= window and k % every == 0:
            rows = gram_window.rows
            fresh = rows.T @ rows
            scale = np.sqrt(np.outer(np.diag(fresh), np.diag(fresh)))
            drift = np.abs(np.array(gram_window.gram) - fresh) / scale
            worst = max(worst, float(drift.max()))
    return worst


CONTACT_MODELS = (
    "hunt_crossley_single_stage",
    "hunt_crossley_double_stage",
    "kelvin_voigt",
)


def hc_record(n, seed):
    """Penetration (m), its rate (m/s) and force (N) of a sinusoidally pressed HC material."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    x = (
        0.004
        + 0.003 * np.sin(2 * np.pi * 1.3 * t)
        + 0.001 * np.sin(2 * np.pi * 4.1 * t)
    )
    v = np.gradient(x, PERIOD)
    force = x**1.4 * (2000.0 + 30.0 * v) + 0.01 * rng.standard_normal(n)
    return x, v, np.maximum(force, 0.0)


def contact_per_sample(model, n, seed, repeats):
    """CPU seconds per sample of ``run`` and of a ``step`` loop (µs), identical estimates."""
    x, v, force = hc_record(n, seed)
    config = ContactEstimatorConfig(
        name=model, model=model, initial_stiffness=100.0, initial_damping=1.0
    )
    best = {"run": np.inf, "step": np.inf}
    for _ in range(repeats):
        est = make_contact_estimator(config, PERIOD)
        start = time.process_time()
        batch = est.run(x, v, force).params
        best["run"] = min(best["run"], time.process_time() - start)
        est = make_contact_estimator(config, PERIOD)
        start = time.process_time()
        stepped = np.array(
            [est.step(*sample) for sample in zip(x, v, force, strict=True)]
        )
        best["step"] = min(best["step"], time.process_time() - start)
    if not np.array_equal(batch, stepped):
        raise SystemExit(f"{model}: run and the step loop disagree")
    return 1e6 * best["run"] / n, 1e6 * best["step"] / n


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short records (≈ 5 s)")
    parser.add_argument("--samples", type=int, default=None, help="samples per record")
    parser.add_argument("--repeats", type=int, default=None, help="best of this many")
    parser.add_argument("--seed", type=int, default=20111)
    args = parser.parse_args(argv)
    n = args.samples or (2_000 if args.quick else 10_000)
    repeats = args.repeats or (2 if args.quick else 5)
    phi, force = kv_record(n, args.seed)

    print(f"Per-sample cost (µs), m = 2, {n} samples, best of {repeats}, 1 thread")
    header = (
        f"{'method':7s}"
        + "".join(f"  step W={w:<4d}" for w in WINDOWS)
        + "".join(f"  run W={w:<4d} " for w in WINDOWS)
        + "  Table 7.4 W=10 / W=300 (MATLAB, P4)"
    )
    print(header)
    results = {}
    for name, factory in FACTORIES.items():
        step_us, run_us = [], []
        for w in WINDOWS:
            for use_step, out in ((True, step_us), (False, run_us)):
                cost = best_per_sample(
                    lambda w=w, factory=factory: factory(w),
                    phi,
                    force,
                    repeats,
                    use_step,
                )
                out.append(1e6 * cost)
        results[name] = step_us, run_us
        thesis = TABLE_7_4_MS.get(name)
        thesis_text = (
            "—" if thesis is None else f"{1e3 * thesis[0]:.0f} / {1e3 * thesis[1]:.0f}"
        )
        print(
            f"{name:7s}"
            + "".join(f"  {t:11.1f}" for t in step_us)
            + "".join(f"  {t:11.1f}" for t in run_us)
            + f"  {thesis_text}"
        )
    per_iteration = {
        k: [1e6 * s / 1500 for s in v] for k, v in TABLE_B_2_S_PER_1500.items()
    }
    print(
        "Table B.2 (m = 4, µs/iteration at L = 10/50/100): "
        + "; ".join(
            f"{k} " + "/".join(f"{t:.0f}" for t in v) for k, v in per_iteration.items()
        )
    )

    print("\nBLS (incremental) against per-step numpy.linalg.lstsq, same data")
    for i, w in enumerate(WINDOWS):
        baseline = best_per_sample(lambda w=w: LstsqBLS(w), phi, force, repeats, False)
        baseline *= 1e6
        incremental = results["BLS"][1][i]
        theta = BLS(2, w, np.zeros(2)).run(phi, force)
        difference = np.max(np.abs(theta - LstsqBLS(w).run(phi, force)) / [600.0, 5.0])
        print(
            f"  W = {w:3d}: BLS run {incremental:6.1f} µs, lstsq {baseline:6.1f} µs, "
            f"ratio {incremental / baseline:5.2f}; max |Δθ|/θ = {difference:.1e}"
        )
        if difference > 1e-6:
            raise SystemExit("incremental BLS and the lstsq baseline disagree")

    print(
        f"\nContact estimators, {n} samples of a Hunt–Crossley record, best of {repeats}"
    )
    for model in CONTACT_MODELS:
        run_us, step_us = contact_per_sample(model, n, args.seed, repeats)
        print(
            f"  {model:27s} run {run_us:6.1f} µs, step loop {step_us:6.1f} µs, "
            f"ratio {step_us / run_us:4.2f}"
        )

    long_n = 20_000 if args.quick else 200_000
    long_phi, long_force = kv_record(long_n, args.seed + 1)
    every = 97  # samples between checks (prime, so every ring position is visited)
    print(
        f"\nBLS Gram drift, W = 300, {long_n} samples, max over checks every {every}:"
    )
    for label, window_type in (
        ("re-accumulated", GramWindow),
        ("plain", PlainGramWindow),
    ):
        drift = gram_drift(window_type, long_phi, long_force, 300, every)
        print(f"  {label:15s} stationary: {drift:.1e}", end="")
        burst_phi, burst_force = long_phi[:2000].copy(), long_force[:2000].copy()
        burst_phi[500:600] *= 1e6
        burst_force[500:600] *= 1e6
        drift = gram_drift(window_type, burst_phi[900:], burst_force[900:], 300, 1)
        after = gram_drift(window_type, burst_phi, burst_force, 300, 1)
        print(f"   after a 1e6 transient: {after:.1e} (none: {drift:.1e})")


if __name__ == "__main__":
    main()
