"""The main job's speed: ``teleop-drake reproduce`` with ``--jobs N`` against ``--jobs 1``.

Runs the registered experiments (``--quick`` grids by default; ``--full`` for
the full ones) once in one process (``jobs=1``, the baseline) and once on a
pool of ``--jobs`` workers, each in a fresh subprocess so that both pay the
same imports, and prints per experiment the wall time and, for the whole
run, wall and CPU time (the CPU of the run and of its workers, from
``os.wait4``) beside issue 18's targets (full run <= 3 min, ``--quick`` <= 20 s
on 2 cores). The claims of the two runs must be bit-identical (exit code 1
otherwise). On a shared VM the wall clock moves with other load:
the load average is printed with the results. Run:
``python benchmarks/bench_reproduce.py [--full] [--jobs N] [--only NAME ...]
[--against LEDGER]`` (``--against``: also list the claims that differ from another
tree's ``claims.json``).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(out, quick, jobs, only):
    """One ``reproduce`` in a subprocess: ``(wall s, CPU s of it and its children, ledger)``."""
    cmd = [
        sys.executable,
        "-m",
        "teleop_drake",
        "reproduce",
        "--out",
        str(out),
        "--jobs",
        str(jobs),
        *(["--quick"] if quick else []),
        *(["--only", *only] if only else []),
    ]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(
            f"{' '.join(cmd)} exited with {os.waitstatus_to_exitcode(status)}"
        )
    return (
        wall,
        usage.ru_utime + usage.ru_stime,
        json.loads((out / "claims.json").read_text()),
    )


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--full", action="store_true", help="the full grids (default: --quick)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="workers of the parallel run (default: all usable CPUs)",
    )
    parser.add_argument(
        "--only", nargs="+", metavar="NAME", help="these experiments only"
    )
    parser.add_argument(
        "--against",
        metavar="LEDGER",
        help="also compare the claims with this claims.json (e.g. from another tree)",
    )
    args = parser.parse_args(argv)
    quick = not args.full
    print(
        f"CPUs usable: {len(os.sched_getaffinity(0))}; load average before: "
        f"{os.getloadavg()[0]:.2f}; {'quick' if quick else 'full'} grids"
    )
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for jobs in (1, args.jobs):
            results[jobs] = run(Path(tmp) / f"jobs{jobs}", quick, jobs, args.only)
    (w1, c1, l1), (wn, cn, ln) = results[1], results[args.jobs]
    names = list(l1["experiments"])
    print(f"\n{'experiment':10s} {'jobs=1 (s)':>11s} {f'jobs={args.jobs} (s)':>11s}")
    for name in names:
        print(
            f"{name:10s} {l1['experiments'][name]['seconds']:11.1f} "
            f"{ln['experiments'][name]['seconds']:11.1f}"
        )
    target = 20.0 if quick else 180.0
    print(
        f"{'run':10s} {w1:11.1f} {wn:11.1f}   wall: {w1 / wn:.2f}x "
        f"({'meets' if wn <= target else 'over'} the {target:g} s target)"
    )
    print(f"{'CPU':10s} {c1:11.1f} {cn:11.1f}   (run and workers, user + system)")

    same = json.dumps(l1["claims"]) == json.dumps(ln["claims"])
    print(f"claims bit-identical: {same}")
    if args.against:  # the claims of the experiments run here, in both ledgers
        against = json.loads(Path(args.against).read_text())
        other = {c["id"]: c for c in against["claims"]}
        ours = {c["id"]: c for c in l1["claims"]}
        ids = set(ours) | {
            i
            for name in l1["experiments"]
            for i in against["experiments"].get(name, {}).get("claim_ids", [])
        }
        differ = sorted(i for i in ids if ours.get(i) != other.get(i))
        print(
            f"against {args.against}: {len(ids) - len(differ)} of {len(ids)} claims "
            f"identical in every field; differ or missing: {', '.join(differ) or 'none'}"
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
