"""Where the CPU of a pooled ``teleop-drake reproduce`` goes, without a profiler.

cProfile slows matplotlib and the Python estimators several times over (see
``profile_reproduce.py``), so its shares mislead. This script runs the real
pipeline (``--jobs N``, default 2) and records every task the pool runs (an
experiment, a trial of one, a figure render) in its worker: the task's
function, start and end (s from the start of the run) and CPU time
(``time.process_time`` of the worker over the task). It prints the CPU by
task function, the tasks longer than ``--longer`` s in start order (the
schedule), and the run's wall and CPU time (``os.wait4`` of the run, workers
included). An experiment's CPU includes the trials its worker ran itself while
waiting for the others (the pool's nesting rule), so the function rows overlap;
the tasks are recorded by wrapping ``teleop_drake.montecarlo_pool._run_payload``
before the pool forks its workers. The wrapper unpickles each task once more to
name it (a figure's pickle included): that CPU is outside the task's record but
inside the run's total. Run:
``python benchmarks/trace_reproduce.py [--quick] [--jobs N] [--only NAME ...]
[--trace FILE]``.
"""

import argparse
import collections
import json
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path


def _label(item):
    """What a task item names: an experiment (``"[ch7]"``) or a data set's function."""
    head = item[0] if isinstance(item, tuple) and item else None
    if isinstance(head, str):
        return f"[{head}]"
    return f"[{head.__qualname__}]" if callable(head) else ""


def _child(out, trace, argv):
    """In the forked run: wrap the pool's task runner, then run ``reproduce``."""
    from teleop_drake import montecarlo_pool
    from teleop_drake.cli import main

    run_payload = montecarlo_pool._run_payload
    start = time.time()

    def traced(payload):
        function, item = pickle.loads(payload)
        w0, c0 = time.time(), time.process_time()
        outcome = run_payload(payload)
        record = {
            "pid": os.getpid(),
            "task": f"{function.__module__}.{function.__qualname__}{_label(item)}",
            "start": w0 - start,
            "end": time.time() - start,
            "cpu": time.process_time() - c0,
        }
        with open(
            trace, "a"
        ) as f:  # one short line per task: appends do not interleave
            f.write(json.dumps(record) + "\n")
        return outcome

    montecarlo_pool._run_payload = traced
    return main(["reproduce", "--out", str(out), *argv])


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="the --quick grids")
    parser.add_argument("--jobs", type=int, default=2, help="pool workers (default 2)")
    parser.add_argument("--only", nargs="+", metavar="NAME")
    parser.add_argument("--trace", help="keep the task records (JSON lines) here")
    parser.add_argument(
        "--longer", type=float, default=5.0, help="list tasks longer than this (s)"
    )
    args = parser.parse_args(argv)
    if args.jobs < 2:
        parser.error("--jobs must be >= 2 (with 1 the pool runs nothing)")
    reproduce_args = ["--jobs", str(args.jobs)]
    reproduce_args += ["--quick"] if args.quick else []
    reproduce_args += ["--only", *args.only] if args.only else []
    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(args.trace or Path(tmp) / "trace.jsonl")
        trace.unlink(missing_ok=True)
        print(f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
        t0 = time.perf_counter()
        pid = os.fork()
        if pid == 0:  # the run, in a child so that os.wait4 gives its CPU
            sys.stdout = open(os.devnull, "w")
            code = 1
            try:
                code = _child(Path(tmp) / "out", trace, reproduce_args)
            finally:
                os._exit(code)
        _, status, usage = os.wait4(pid, 0)
        wall = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            sys.exit(f"reproduce exited with {os.waitstatus_to_exitcode(status)}")
        records = [json.loads(line) for line in trace.read_text().splitlines()]
    by_task = collections.defaultdict(lambda: [0, 0.0])
    for r in records:
        by_task[r["task"]][0] += 1
        by_task[r["task"]][1] += r["cpu"]
    cpu = usage.ru_utime + usage.ru_stime
    print(f"run: {wall:.1f} s wall, {cpu:.1f} s CPU (workers included)")
    print(f"{'task function':62s} {'tasks':>5s} {'CPU (s)':>8s} {'share':>6s}")
    for task, (n, seconds) in sorted(by_task.items(), key=lambda kv: -kv[1][1]):
        print(f"{task:62s} {n:5d} {seconds:8.1f} {100 * seconds / cpu:5.0f}%")
    print(f"tasks longer than {args.longer:g} s (worker, start-end s, CPU s):")
    for r in sorted(records, key=lambda r: r["start"]):
        if r["end"] - r["start"] > args.longer:
            print(
                f"  {r['pid']:7d} {r['start']:6.1f}-{r['end']:6.1f} "
                f"{r['cpu']:6.1f}  {r['task']}"
            )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
