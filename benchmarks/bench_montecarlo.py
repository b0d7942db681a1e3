"""Monte Carlo runner speed: overhead per sample, the batched verdict, 2 workers against 1.

Every figure is printed beside a baseline measured in the same run (issue 18's
targets in brackets):

* **runner overhead** [≤ 20 µs per sample for cheap verdicts]: a cheap spec
  (four uniform draws; a sum and a comparison) run through
  :func:`teleop_drake.montecarlo.run_monte_carlo` in-process (``workers=1``),
  per sample, minus its ``sample`` and ``evaluate`` called directly on the
  same number of samples (one generator, no runner). The overhead is the
  seeding, JSON, ordering and writing of each sample. Printed in wall-clock
  time and in this process's CPU time (``time.process_time``): on a shared VM
  the wall clock also counts the time spent waiting for a CPU (and the fsync
  every 0.5 s, which CPU time does not).
* **batched eigenvalue verdict** [≥ 20 000 samples/s]: ``evaluate_batch`` of
  the haptic wall's eigenvalue study (exact ZOH closed loops stacked, one
  ``numpy.linalg.eigvals`` call) against ``evaluate`` one sample at a time,
  on the same parameter sets; and the same study through the runner.
* **two workers** [≥ 1.8× one]: the Drake simulation verdict (2 s at 1 kHz
  per sample) with ``workers=2`` (forked pool) against ``workers=1``
  (in-process), alternated ``--repeats`` times, best of each; both files must
  be byte-identical. The same for the run-wide pool of ``teleop-drake
  reproduce --jobs`` (:func:`teleop_drake.montecarlo_pool.parallel_map` of
  the same evaluations nested in one top-level task of a two-worker
  :class:`~teleop_drake.montecarlo_pool.TaskPool`, against the calls in this
  process).

On a shared 2-vCPU VM the two-worker ratio moves with other load; the load
average is printed with the results. Run:
``python benchmarks/bench_montecarlo.py [--samples N --repeats R --cheap-samples M]``.
"""

import argparse
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

# As `teleop-drake montecarlo` does: one BLAS thread per process, set before
# numpy is imported (parallelism comes from the worker processes).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from teleop_drake.montecarlo import run_monte_carlo, timing_path
from teleop_drake.montecarlo_examples import (
    HAPTIC_WALL_EIGENVALUE,
    HAPTIC_WALL_SIMULATION,
)
from teleop_drake.montecarlo_pool import TaskPool, parallel_map


@dataclass
class CheapSpec:
    """A verdict costing about a microsecond: what the runner's overhead is measured on."""

    limit: float = 2.0  # "stable" when the sum of the draws is below this

    def sample(self, rng):
        return {
            "a": float(rng.random()),
            "b": float(rng.random()),
            "c": float(rng.random()),
            "d": float(rng.random()),
        }

    def evaluate(self, params):
        total = params["a"] + params["b"] + params["c"] + params["d"]
        return {"total": total, "stable": total < self.limit}


def timed_run(spec, n, seed, workers, out):
    t0 = time.perf_counter()
    summary = run_monte_carlo(
        spec, n, seed=seed, out=out, workers=workers, overwrite=True, quiet=True
    )
    seconds = time.perf_counter() - t0
    assert summary.n_failed == 0, f"failed samples: {summary.failed_indices}"
    inside = [
        json.loads(line)["seconds"]
        for line in timing_path(out).read_text().splitlines()
    ]
    return seconds, float(np.mean(inside)), Path(out).read_bytes()


def best_of(repeats, func, clock=time.perf_counter):
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        func()
        best = min(best, clock() - t0)
    return best


def simulate(params):
    """One Drake simulation verdict (a task of the run-wide pool)."""
    return HAPTIC_WALL_SIMULATION.evaluate(params)


def nested(params_list):
    """A top-level task that maps its samples over the pool, as an experiment's trials do."""
    return parallel_map(simulate, params_list)


def verdict(ok):
    return "meets" if ok else "below"


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--samples", type=int, default=200, help="simulation samples per run"
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration")
    parser.add_argument(
        "--cheap-samples",
        type=int,
        default=20000,
        help="samples of the cheap and eigenvalue studies",
    )
    parser.add_argument("--seed", type=int, default=2011)
    args = parser.parse_args(argv)

    cpus = len(os.sched_getaffinity(0))
    print(
        f"CPUs usable: {cpus}; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}; "
        f"load average before: {os.getloadavg()[0]:.2f}"
    )
    n = args.cheap_samples
    with tempfile.TemporaryDirectory() as tmp:
        # --- runner overhead on a cheap verdict, in wall-clock and in CPU time
        cheap = CheapSpec()
        rng = np.random.default_rng(args.seed)
        print(
            f"\nrunner overhead, {n} cheap samples, workers=1, best of {args.repeats}:"
        )
        for label, clock in (
            ("wall-clock", time.perf_counter),
            ("CPU time", time.process_time),
        ):
            direct = (
                best_of(
                    args.repeats,
                    lambda: [cheap.evaluate(cheap.sample(rng)) for _ in range(n)],
                    clock,
                )
                / n
            )
            runner = (
                best_of(
                    args.repeats,
                    lambda: run_monte_carlo(
                        cheap,
                        n,
                        seed=args.seed,
                        out=Path(tmp) / "cheap.jsonl",
                        workers=1,
                        overwrite=True,
                        quiet=True,
                    ),
                    clock,
                )
                / n
            )
            overhead = runner - direct
            print(
                f"  {label:10s}: sample + evaluate {1e6 * direct:6.2f} us, through the "
                f"runner {1e6 * runner:6.2f} us: overhead {1e6 * overhead:6.2f} us per sample "
                f"({verdict(overhead <= 20e-6)} the 20 us target)"
            )

        # --- the batched eigenvalue verdict
        eig = HAPTIC_WALL_EIGENVALUE
        rng = np.random.default_rng(args.seed)
        params = [eig.sample(rng) for _ in range(n)]
        single_n = max(1, n // 20)
        print(
            f"\neigenvalue verdict (exact ZOH loop, spectral radius), best of {args.repeats}:"
        )
        for label, clock in (
            ("wall-clock", time.perf_counter),
            ("CPU time", time.process_time),
        ):
            single = (
                best_of(
                    args.repeats,
                    lambda: [eig.evaluate(p) for p in params[:single_n]],
                    clock,
                )
                / single_n
            )
            batched = (
                best_of(args.repeats, lambda: eig.evaluate_batch(params), clock) / n
            )
            through = (
                best_of(
                    args.repeats,
                    lambda: run_monte_carlo(
                        eig,
                        n,
                        seed=args.seed,
                        out=Path(tmp) / "eig.jsonl",
                        workers=1,
                        overwrite=True,
                        quiet=True,
                    ),
                    clock,
                )
                / n
            )
            print(
                f"  {label:10s}: evaluate one at a time {1 / single:9,.0f} samples/s; "
                f"evaluate_batch of {n} {1 / batched:9,.0f} samples/s "
                f"({single / batched:.0f}x, {verdict(1 / batched >= 20e3)} the 20 000/s "
                f"target); through run_monte_carlo {1 / through:8,.0f} samples/s"
            )

        # --- two workers against one, Drake simulation verdict
        sim = HAPTIC_WALL_SIMULATION
        for p in params[:5]:  # warm-up: first Drake simulator, imports
            sim.evaluate(p)
        best = {1: (np.inf, 0.0), 2: (np.inf, 0.0)}
        files = {}
        for _ in range(args.repeats):
            for workers in (1, 2):
                out = Path(tmp) / f"w{workers}.jsonl"
                seconds, inside, data = timed_run(
                    sim, args.samples, args.seed, workers, out
                )
                files[workers] = data
                if seconds < best[workers][0]:
                    best[workers] = (seconds, inside)
        assert files[1] == files[2], "1 and 2 workers wrote different files"
        rate = {w: args.samples / best[w][0] for w in best}
        print(
            f"\nthroughput, {args.samples} simulation samples, best of {args.repeats}:"
        )
        for w in (1, 2):
            label = "in-process" if w == 1 else "forked pool"
            print(
                f"  {w} worker{'s' if w > 1 else ' '} ({label:11s}): {rate[w]:6.1f} samples/s  "
                f"(mean {1e3 * best[w][1]:.1f} ms inside evaluate)"
            )
        ratio = rate[2] / rate[1]
        print(
            f"  ratio 2 / 1 workers: {ratio:.2f}x ({verdict(ratio >= 1.8)} the 1.8x target); "
            "files identical"
        )

        # --- the same evaluations on the run-wide task pool (reproduce --jobs 2)
        sims = params[: args.samples]
        best_pool = {1: np.inf, 2: np.inf}
        values = {}
        with TaskPool(2) as pool:
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                values[1] = [simulate(p) for p in sims]
                best_pool[1] = min(best_pool[1], time.perf_counter() - t0)
                t0 = time.perf_counter()
                [values[2]] = pool.map(nested, [sims])
                best_pool[2] = min(best_pool[2], time.perf_counter() - t0)
        assert values[1] == values[2], "the pool returned other values"
        pool_ratio = best_pool[1] / best_pool[2]
        print(
            f"\ntask pool (reproduce --jobs), {len(sims)} simulations nested in one task, "
            f"best of {args.repeats}:"
        )
        print(
            f"  in this process {len(sims) / best_pool[1]:6.1f} samples/s; 2 workers "
            f"{len(sims) / best_pool[2]:6.1f} samples/s: {pool_ratio:.2f}x "
            f"({verdict(pool_ratio >= 1.8)} the 1.8x target); values identical"
        )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
