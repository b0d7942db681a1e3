"""Profile ``teleop-drake reproduce`` per experiment (cProfile, CPU time).

Runs each experiment in this process (``jobs=1``) under :mod:`cProfile` with
``time.process_time`` as the clock (so that other load on the machine does not
count), writes ``NAME.prof`` and the top functions by cumulative time to
``NAME.txt`` in ``--profiles``, and prints per experiment its CPU time and the
shares spent saving figures (:class:`teleop_drake.reproduce.FigureWriter`) and
importing modules. Work done in other processes (a ``run_monte_carlo`` with
several workers) is not in the profile. cProfile slows Python-heavy code about
1.5–2×: compare shares, not seconds, with unprofiled runs. Run:
``python benchmarks/profile_reproduce.py [--full] [--only NAME ...] [--profiles DIR]``.
"""

import argparse
import cProfile
import io
import os
import pstats
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as `teleop-drake reproduce` does

import matplotlib

matplotlib.use("Agg")

from teleop_drake.experiments import REGISTRY

from teleop_drake.reproduce import run_experiments


def cumulative(stats, predicate):
    """Cumulative seconds of the functions ``predicate(file, line, name)`` selects."""
    return sum(v[3] for k, v in stats.stats.items() if predicate(*k))


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--full", action="store_true", help="the full grids (default: --quick)"
    )
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=sorted(REGISTRY))
    parser.add_argument(
        "--profiles", default="profiles", help="folder of the .prof/.txt files"
    )
    args = parser.parse_args(argv)
    folder = Path(args.profiles)
    folder.mkdir(parents=True, exist_ok=True)
    print(
        f"load average before: {os.getloadavg()[0]:.2f}; {'full' if args.full else 'quick'}"
    )
    print(f"{'experiment':10s} {'CPU (s)':>8s} {'figures':>8s} {'imports':>8s}")
    with tempfile.TemporaryDirectory() as out:
        for name in args.only or list(REGISTRY):
            profile = cProfile.Profile(time.process_time)
            profile.enable()
            run_experiments(
                REGISTRY, [name], out, quick=not args.full, log=lambda m: None
            )
            profile.disable()
            profile.dump_stats(folder / f"{name}.prof")
            text = io.StringIO()
            stats = pstats.Stats(profile, stream=text)
            stats.sort_stats("cumulative").print_stats(60)
            (folder / f"{name}.txt").write_text(text.getvalue())
            total = stats.total_tt
            figures = cumulative(
                stats, lambda f, _, n: n == "save" and f.endswith("reproduce.py")
            )
            imports = cumulative(
                stats,
                lambda f, _, n: (
                    n == "import_module"
                    and f.endswith(os.path.join("importlib", "__init__.py"))
                ),
            )
            print(
                f"{name:10s} {total:8.1f} {100 * figures / total:7.0f}% "
                f"{100 * imports / total:7.0f}%",
                flush=True,
            )
    print(f"profiles in {folder}/; load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
