"""Time budgets that used to be wall-clock asserts in the test suite.

What is measured
----------------
* **FE assembly**: :func:`~teleop_drake.tissue.assemble_tissue` of the
  25 × 25-node (625 nodes, 1152 CST triangles) block, bottom edge fixed;
  the project brief's budget is 0.5 s.
* **Controllability study**: the default
  :func:`~teleop_drake.controllability.needle_study.needle_controllability_study`
  (nominal point, 18 deviations, 4 path samples); budget 10 s.
* **Online estimator in Drake**: one 1 kHz tick of
  :class:`~teleop_drake.systems.estimators.OnlineEstimator` with the §7.6
  Hunt–Crossley single- and double-stage and the KV/EWRLS estimators, fixed
  inputs, in a ``Simulator``, against the bare numpy ``step`` of the same
  estimator in this process (the ratio is the Drake overhead); budget
  2 ms per tick (twice the period: the estimator must keep up with 1 kHz).

Every time is the best of ``--repeats`` runs. It is printed with its ratio to
a calibration workload measured in the same process (50 LU solves of a
200 × 200 system), so numbers from different machines compare, and with its
budget. The exit code is 1 if a budget is exceeded.

Run: ``python3 benchmarks/bench_budgets.py [--repeats R]``.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"  # before NumPy is imported

import argparse
import math
import sys
import time

import numpy as np

PERIOD = 1e-3  # s, the thesis's 1 kHz


def best_of(repeats, fn):
    """Smallest wall-clock time of ``repeats`` calls of ``fn`` (s)."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def calibration(repeats):
    """Time of 50 LU solves of a seeded 200 × 200 system (s)."""
    rng = np.random.default_rng(2011)
    a = rng.standard_normal((200, 200)) + 200 * np.eye(200)
    b = rng.standard_normal(200)
    return best_of(repeats, lambda: [np.linalg.solve(a, b) for _ in range(50)])


def fem_assembly(repeats):
    from teleop_drake.tissue import TissueMaterial, assemble_tissue, rectangular_mesh

    mesh = rectangular_mesh(0.1, 0.1, 25, 25, insertion_x=0.05)
    fixed = mesh.boundary_nodes("bottom")
    return best_of(repeats, lambda: assemble_tissue(mesh, TissueMaterial(), fixed))


def controllability_study(repeats):
    from teleop_drake.controllability.needle_study import needle_controllability_study

    return best_of(repeats, needle_controllability_study)


def _estimators():
    from teleop_drake.estimation import EWRLS, KelvinVoigtContactEstimator
    from teleop_drake.estimation.hunt_crossley import (
        HuntCrossleyDoubleStage,
        HuntCrossleySingleStage,
        thesis_forgetting_factor,
    )

    ff = thesis_forgetting_factor(PERIOD)
    return {
        "single": HuntCrossleySingleStage(0.1, 0.0, 1.0, forgetting_factor=ff),
        "double": HuntCrossleyDoubleStage(0.1, 0.0, 1.0, forgetting_factor=ff),
        "kv": KelvinVoigtContactEstimator(
            EWRLS(2, ff, 100.0, [0.0, 0.0]), 0.0, "reset"
        ),
    }


def estimator_ticks(repeats, ticks=2000):
    """Per-tick time in a Simulator and per-step time of the bare estimator (s), by name."""
    from pydrake.systems.analysis import Simulator

    from teleop_drake.systems.estimators import OnlineEstimator

    out = {}
    for name, est in _estimators().items():
        block = OnlineEstimator(est, PERIOD)
        sim = Simulator(block)
        ctx = sim.get_mutable_context()
        block.get_penetration_input_port().FixValue(ctx, [0.01])
        block.get_force_input_port().FixValue(ctx, [2.5])
        block.get_velocity_input_port().FixValue(ctx, [0.01])
        sim.Initialize()
        drake = (
            best_of(
                repeats,
                lambda s=sim: s.AdvanceTo(s.get_context().get_time() + ticks * PERIOD),
            )
            / ticks
        )
        bare = _estimators()[name]
        numpy_step = (
            best_of(
                repeats, lambda e=bare: [e.step(0.01, 0.01, 2.5) for _ in range(ticks)]
            )
            / ticks
        )
        out[name] = (drake, numpy_step)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be ≥ 1; got {args.repeats}")
    unit = calibration(args.repeats)
    print(f"calibration (50 LU solves, 200 × 200): {unit * 1e3:.2f} ms")
    rows = [
        ("FE assembly, 625 nodes", fem_assembly(args.repeats), 0.5),
        ("controllability study", controllability_study(1), 10.0),
    ]
    for name, (drake, bare) in estimator_ticks(args.repeats).items():
        label = (
            f"OnlineEstimator tick, {name} (numpy step {bare * 1e6:.0f} µs, "
            f"Drake/numpy {drake / bare:.1f})"
        )
        rows.append((label, drake, 2 * PERIOD))
    over = False
    for name, seconds, budget in rows:
        flag = "ok" if seconds <= budget else "OVER BUDGET"
        over |= seconds > budget
        print(
            f"{name}: {seconds * 1e3:.2f} ms = {seconds / unit:.3g} calibration units; "
            f"budget {budget * 1e3:g} ms ({seconds / budget:.2%}): {flag}"
        )
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
