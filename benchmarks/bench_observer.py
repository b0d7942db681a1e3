"""Update cost of the BIAS stability observer against its period (thesis §9.2.1).

What is measured
----------------
The §4.6 position–position family (``Cm = 29.4 √Kc + 630 Kc/s``, filtered as
the Drake controller realises it, :class:`ScheduledPositionPositionConfig`)
on ``--n-gain`` candidate gains ``1 ≤ Kc ≤ 39.68`` and ``--n-freq``
frequencies on 0.1–1000 rad/s. One observer update turns an environment
estimate into a Kelvin–Voigt box (``K ± 3σ``, ``B ± 3σ``) and the margin
``min_ω γe`` of every gain (§3.6), at ``P = 0`` (BIAS) and at ``P > 0``
through the OA-ES circles (4.4)–(4.6). A seeded stream of ``--updates``
estimates (K ≈ 800 N/m, B ≈ 20 N·s/m with noise) is fed in turn:

* ``evaluator``: :meth:`BiasMarginEvaluator.margin` (circles precomputed);
* ``Drake update``: :class:`StabilityObserver`'s periodic update through
  ``EvalUniquePeriodicDiscreteUpdate`` (ports, box, evaluator, state);
* ``offline`` (the baseline, same process): per gain the un-precomputed
  computation from the hybrid matrix, ``TwoPort(omega, h + diag(P, 0))``
  (the H → S conversion included) and
  :func:`region_robust_stability_parameter`, then the minimum.

Each time is the best of ``--repeats`` passes over the stream, per update,
with one BLAS/OpenMP thread. The ratio column is the update cost over the
observer period (10 ms and 20 ms: 100 and 50 Hz); the run exits non-zero if
the evaluator's margins differ from the baseline's by more than 1e-9.

Run: ``python benchmarks/bench_observer.py [--quick] [--n-freq N --n-gain G]``.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import time

import numpy as np

from teleop_drake.systems.stability_observer import (
    ScheduledPositionPositionConfig,
    StabilityObserver,
    StabilityObserverConfig,
)
from teleop_drake.twoport import (
    TwoPort,
    four_channel_network,
    region_robust_stability_parameter,
)
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    box_from_estimate,
)

PERIODS = (0.01, 0.02)  # s: 100 Hz and 50 Hz observers
N_SIGMA = 3.0


def estimate_stream(rng, n):
    """``n`` rows ``[K, B, σK, σB]``: an identified soft contact with noise."""
    k = 800.0 + rng.normal(0, 40, n)
    b = 20.0 + rng.normal(0, 2, n)
    return np.column_stack([k, b, np.full(n, 80.0), np.full(n, 2.0)])


def offline_margins(networks, box, operator_damping):
    """Baseline: every gain from its hybrid matrix, no precomputation."""
    out = np.empty(len(networks))
    for i, tp in enumerate(networks):
        h = tp.h.copy()
        h[:, 0, 0] += operator_damping
        fresh = TwoPort(tp.omega, h, tp.wave_impedance)
        out[i] = region_robust_stability_parameter(fresh, box).min()
    return out


def best_per_update(fn, stream, repeats):
    """Best over ``repeats`` passes of the mean time per element of ``stream`` (s)."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for row in stream:
            fn(row)
        best = min(best, (time.perf_counter() - t0) / len(stream))
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-freq", type=int, default=200)
    parser.add_argument("--n-gain", type=int, default=40)
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--operator-damping", type=float, default=100.0, help="P of the OA case (N·s/m)"
    )
    parser.add_argument("--seed", type=int, default=2011)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="same grid, 5 updates and 2 repeats (offline 1 repeat)",
    )
    args = parser.parse_args(argv)
    updates, repeats = (5, 2) if args.quick else (args.updates, args.repeats)

    law = ScheduledPositionPositionConfig()
    omega = np.logspace(-1, 3, args.n_freq)
    gains = np.linspace(1.0, 25000 / 630, args.n_gain)
    t0 = time.perf_counter()
    networks = [four_channel_network(omega, law.architecture(k)) for k in gains]
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluator = BiasMarginEvaluator(networks, gains)
    t_pre = time.perf_counter() - t0
    stream = estimate_stream(np.random.default_rng(args.seed), updates)
    observer = StabilityObserver(evaluator, StabilityObserverConfig(n_sigma=N_SIGMA))
    context = observer.CreateDefaultContext()

    print(
        f"BIAS observer update: {args.n_gain} gains × {args.n_freq} frequencies "
        f"(0.1–1000 rad/s), {updates} estimates, best of {repeats}, 1 thread"
    )
    print(
        f"  networks built in {t_build * 1e3:.1f} ms; precomputation "
        f"{t_pre * 1e3:.1f} ms (once)"
    )
    print(
        f"  {'case':<16}{'path':<20}{'µs/update':>10}{'/10 ms':>9}{'/20 ms':>9}"
        f"{'speed-up':>10}"
    )
    worst = 0.0
    for label, p in (
        ("BIAS, P = 0", 0.0),
        (f"OA, P = {args.operator_damping:g}", args.operator_damping),
    ):

        def box(row):
            return box_from_estimate(row[0], row[1], row[2], row[3], N_SIGMA)

        def drake_update(row, p=p):
            observer.get_environment_estimate_input_port().FixValue(context, row[:2])
            observer.get_estimate_uncertainty_input_port().FixValue(context, row[2:])
            observer.get_operator_damping_input_port().FixValue(context, [p])
            observer.EvalUniquePeriodicDiscreteUpdate(context)

        t_eval = best_per_update(
            lambda row, p=p: evaluator.margin(box(row), p), stream, repeats
        )
        t_drake = best_per_update(drake_update, stream, repeats)
        t_off = best_per_update(
            lambda row, p=p: offline_margins(networks, box(row), p),
            stream,
            1 if args.quick else max(1, repeats // 2),
        )
        for row in stream:
            diff = evaluator.margin(box(row), p) - offline_margins(
                networks, box(row), p
            )
            worst = max(worst, float(np.max(np.abs(diff))))
        for name, t in (
            ("evaluator", t_eval),
            ("Drake update", t_drake),
            ("offline (baseline)", t_off),
        ):
            print(
                f"  {label:<16}{name:<20}{t * 1e6:10.0f}{t / PERIODS[0]:9.3f}"
                f"{t / PERIODS[1]:9.3f}{t_off / t:9.1f}x"
            )
    print(f"  max |margin - offline margin| = {worst:.2e}")
    if worst > 1e-9:
        raise SystemExit("evaluator and offline margins disagree by more than 1e-9")


if __name__ == "__main__":
    main()
