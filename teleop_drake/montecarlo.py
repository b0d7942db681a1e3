"""Seeded, resumable, parallel Monte Carlo runner: one JSON line per sample.

Drake's :class:`pydrake.systems.analysis.MonteCarloSimulation` runs Python
systems serially (its Python binding has no ``parallelism`` argument), so this
runner evaluates samples in worker processes instead. A study is a *spec*: any
object with

* ``sample(rng: numpy.random.Generator) -> dict``: the JSON-able parameters
  of one sample, drawn only from ``rng`` (valid during the call only: the
  runner re-seeds one generator for every sample);
* ``evaluate(params: dict) -> dict``: the JSON-able result (metrics, verdict)
  for those parameters, deterministic in ``params``;
* optionally ``evaluate_batch(params_list: list) -> list``: the results of
  many samples at once (a vectorised verdict), equal to ``evaluate`` on each.

:func:`run_monte_carlo` draws the parameters of sample ``i`` in the parent from
``numpy.random.default_rng(sample_seed(seed, i))``, evaluates them in worker
processes (in-process for ``workers=1``, or on a Dask cluster), and streams
the records to a JSONL file, in index order, byte-identical whatever the
worker count and however often the run was interrupted and resumed.

The family: :mod:`~teleop_drake.montecarlo_spec` (what a spec is, its
fingerprint, the seeded draws), :mod:`~teleop_drake.montecarlo_store` (the
results file: format, lock, durable writes, resuming),
:mod:`~teleop_drake.montecarlo_workers` (how samples are evaluated),
:mod:`~teleop_drake.montecarlo_seeds` (vectorised seeding),
:mod:`~teleop_drake.montecarlo_pool` (the run-wide process pool) and
:mod:`~teleop_drake.montecarlo_examples` (example specs). The public names of
the first two are re-exported here.

Running
-------
* **Interrupts**: workers ignore ``SIGINT``; on Ctrl-C the parent writes what
  has finished, kills the workers and raises :class:`KeyboardInterrupt`. A
  sample during which ``SIGINT`` arrived is never recorded (pybind11, for one,
  turns a ``KeyboardInterrupt`` raised during argument conversion into a
  ``TypeError``).
* **Orphans**: workers die with the parent (``PR_SET_PDEATHSIG`` on Linux and
  a parent-pid watchdog), so a killed run leaves no processes behind.

Worker crashes and timeouts
---------------------------
Each worker evaluates a batch of samples at a time and publishes, in shared
memory, which sample it is on and since when. When a worker dies, its batch is
re-queued: the sample it died on runs again alone in a fresh worker and is
recorded as ``WorkerCrash`` if it kills that one too. A sample running longer
than ``timeout`` has its worker killed and is recorded as ``Timeout``; the
rest of its batch is re-queued. With ``workers=1`` and no ``timeout`` the
samples run in this process (for debugging: breakpoints work, a crash ends the
run; resume it with ``workers >= 2``).

Notes
-----
The default start method on Linux is ``fork``: workers inherit the parent's
imports, while ``spawn`` re-imports pydrake in every worker. Import
heavy modules at the top of the spec's module, so that loading the spec
imports them once, before the workers fork. Parameters travel to the workers
as JSON text, never Drake objects.

Give each process one BLAS thread (``OPENBLAS_NUM_THREADS=1`` before numpy is
imported; ``teleop-drake montecarlo`` sets it unless it is set): the
parallelism is the workers, and BLAS threads of every worker competing for
the same cores slow small matrix operations down instead of speeding them up.

On Dask, a sample that kills its worker is retried by Dask on other workers
(``distributed.scheduler.allowed-failures``, default 3) and then alone by this
runner, so each crash costs several worker restarts; lower that setting for
crash-prone studies, or run them locally, where a crash costs one fork. A
cluster left without workers makes the run wait; interrupt it and resume.
Dask cannot stop a running task, so ``timeout`` needs local workers.
"""

import errno
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_drake.montecarlo_pool import pool_workers, usable_cpus
from teleop_drake.montecarlo_spec import (
    MonteCarloSpec,
    draw_params,
    is_spec,
    load_spec,
    sample_draws,
    sample_seed,
    spec_fingerprint,
)
from teleop_drake.montecarlo_store import (
    FORMAT,
    OrderedWriter,
    OutputLock,
    OutputLockedError,
    ResultsSink,
    header_text,
    prepare_resume,
    read_header,
    read_records,
    timing_path,
)
from teleop_drake.montecarlo_workers import (
    _InterruptGuard,
    _mp_context,
    _run_dask,
    _run_in_process,
    _run_on_task_pool,
    _WorkerPool,
)

__all__ = [
    "FORMAT",
    "MonteCarloSpec",
    "MonteCarloSummary",
    "OutputLockedError",
    "load_spec",
    "read_header",
    "read_records",
    "run_monte_carlo",
    "sample_seed",
    "spec_fingerprint",
    "timing_path",
]


@dataclass
class MonteCarloSummary:
    """Outcome of :func:`run_monte_carlo`.

    Attributes
    ----------
    path : pathlib.Path
        The JSONL results file.
    timing_path : pathlib.Path
        The timing sidecar ``FILE.timing.jsonl``.
    n_samples : int
        Samples now in the file.
    n_ok : int
        Samples with a ``result`` (resumed ones included).
    n_failed : int
        Samples with an ``error`` (resumed ones included).
    n_resumed : int
        Samples that were already in the file and were skipped.
    failed_indices : tuple of int
        Indices of the failed samples, ascending.
    seconds : float
        Wall-clock time of this call (s).
    """

    path: Path
    timing_path: Path
    n_samples: int
    n_ok: int
    n_failed: int
    n_resumed: int
    failed_indices: tuple
    seconds: float


def run_monte_carlo(
    spec,
    n_samples,
    *,
    seed,
    out,
    workers=None,
    resume=False,
    overwrite=False,
    timeout=None,
    scheduler=None,
    start_method=None,
    quiet=False,
):
    """Run ``n_samples`` seeded samples of ``spec`` and stream them to ``out``.

    Parameters
    ----------
    spec : MonteCarloSpec or str
        The study, or its ``"package.module:name"`` (:func:`load_spec`).
    n_samples : int
        Number of samples (≥ 0); the file ends with indices ``0 … n_samples-1``.
    seed : int
        Master seed (≥ 0); sample ``i`` uses :func:`sample_seed` ``(seed, i)``.
    out : str or os.PathLike
        JSONL results file (format: :mod:`~teleop_drake.montecarlo_store`); its folder is
        created. Timings go to :func:`timing_path` ``(out)``; the lock is
        ``out + ".lock"``.
    workers : int or None
        Worker processes (≥ 1); ``None`` uses every CPU this process may run
        on. ``1`` without ``timeout`` evaluates in this process, without a
        pool (for debugging: breakpoints work, a crash ends the run). Ignored
        with ``scheduler``. Called in a task of a
        :class:`~teleop_drake.montecarlo_pool.TaskPool` (``teleop-drake
        reproduce --jobs N``), ``workers > 1`` without ``timeout`` evaluates
        on that pool's workers instead of starting a pool of its own (no
        crash isolation there: a crash fails the run).
    resume : bool
        Continue an existing ``out``: check its header, keep its samples
        (failures included), drop a truncated last line, append the rest. A
        missing ``out`` starts a new run.
    overwrite : bool
        Replace an existing ``out`` once the first new record is written
        (without it, and without ``resume``, an existing ``out`` is an error).
    timeout : float or None
        Per-sample limit on ``evaluate`` (s, finite, > 0); a sample over it is
        recorded as a ``Timeout`` failure and its worker replaced. ``None``:
        no limit. Needs local workers (with ``workers=1`` one worker process
        is used).
    scheduler : str, distributed.Client or None
        Run on a Dask cluster instead of local processes: a scheduler address
        such as ``"tcp://host:8786"`` (a client is opened and closed here) or
        an existing ``distributed.Client``. Needs the ``cluster`` extra
        (``dask[distributed]``); the spec must be picklable and importable on
        the workers. The output is identical to a local run's.
    start_method : str or None
        ``multiprocessing`` start method of the local workers; ``None`` means
        ``"fork"`` on Linux (workers inherit the imports; ``"spawn"``
        re-imports pydrake in every worker) and the platform default
        elsewhere.
    quiet : bool
        No progress bar. The bar (plain text on stderr) is shown only when
        stderr is a terminal.

    Returns
    -------
    MonteCarloSummary

    Raises
    ------
    FileExistsError
        If ``out`` exists and neither ``resume`` nor ``overwrite`` is set.
    OutputLockedError
        If another run is writing ``out``.
    ValueError
        For a bad argument, or when resuming a file that was written with
        another seed or spec (its header or its draws differ), has no header,
        holds more than ``n_samples`` samples, or is corrupt beyond a
        truncated last line.
    OSError
        If ``out`` cannot be created or written.
    KeyboardInterrupt
        On Ctrl-C, after the finished samples were written (resume to go on).
    """
    t_start = time.perf_counter()
    if isinstance(spec, str):
        spec = load_spec(spec)
    if isinstance(spec, type) or not is_spec(spec):
        raise TypeError(f"spec {spec!r} needs sample(rng) and evaluate(params) methods")
    n_samples = _non_negative_int("n_samples", n_samples)
    seed = _non_negative_int("seed", seed)
    if timeout is not None:
        if (
            isinstance(timeout, bool)
            or not isinstance(timeout, (int, float))
            or not 0 < timeout < math.inf
        ):
            raise ValueError(
                f"timeout must be a finite number of seconds > 0; got {timeout!r}"
            )
        if scheduler is not None:
            raise ValueError(
                "timeout needs local workers: Dask cannot stop a running task"
            )
    if scheduler is None:
        workers = usable_cpus() if workers is None else workers
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer ≥ 1; got {workers!r}")
    if resume and overwrite:
        raise ValueError("pass resume or overwrite, not both")
    out = Path(out)
    tpath = timing_path(out)
    header = {"format": FORMAT, "seed": seed, "spec": spec_fingerprint(spec)}
    out.parent.mkdir(parents=True, exist_ok=True)

    if out.is_dir():
        raise IsADirectoryError(errno.EISDIR, "it is a folder", str(out))
    with OutputLock(out):
        if out.exists() and not (resume or overwrite):
            raise FileExistsError(
                f"{out} exists: resume it (--resume) or replace it (--overwrite)"
            )
        existing = []
        if resume and out.exists():
            existing = prepare_resume(out, tpath, header, spec, n_samples)
            sink = ResultsSink(out, tpath, None)
        else:
            sink = ResultsSink(out, tpath, header_text(header))
        failed = [r["index"] for r in existing if "error" in r]
        n_resumed = len(existing)
        progress = _Progress(
            n_samples, n_resumed, len(failed), enabled=not quiet and sys.stderr.isatty()
        )
        writer = OrderedWriter(sink, n_resumed, failed, progress)
        complete = False
        try:
            with _InterruptGuard() as guard:
                source = _JobSource(spec, seed, n_resumed, n_samples, writer, guard)
                if scheduler is not None:
                    _run_dask(spec, source, writer, scheduler)
                elif workers == 1 and timeout is None:
                    _run_in_process(spec, source, writer, guard)
                elif timeout is None and pool_workers():
                    _run_on_task_pool(spec, source, writer, pool_workers())
                else:
                    _WorkerPool(spec, workers, _mp_context(start_method), timeout).run(
                        source, writer
                    )
            writer.commit()
            complete = True
        finally:
            if not complete:
                writer.salvage()
            sink.close(complete)
            progress.close()
        if writer.pending:
            raise RuntimeError(
                f"samples {sorted(writer.pending)} were evaluated but "
                "not written (an earlier sample is missing)"
            )
    return MonteCarloSummary(
        path=out,
        timing_path=tpath,
        n_samples=n_samples,
        n_ok=n_samples - len(failed),
        n_failed=len(failed),
        n_resumed=n_resumed,
        failed_indices=tuple(sorted(failed)),
        seconds=time.perf_counter() - t_start,
    )


def _non_negative_int(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be an integer ≥ 0; got {value!r}")
    return int(value)


class _JobSource:
    """Draws the parameters of samples ``start … stop-1`` in order, in the parent.

    A ``sample`` that raises is recorded at once; :meth:`take` returns jobs
    ``(index, seed, params_json)`` to evaluate.
    """

    def __init__(self, spec, master_seed, start, stop, writer, guard):
        self.spec, self.master_seed, self.next, self.stop = (
            spec,
            master_seed,
            start,
            stop,
        )
        self.writer, self.guard = writer, guard

    @property
    def remaining(self):
        return self.stop - self.next

    def take(self, size):
        """Draw the next ``size`` samples (fewer at the end); return those to evaluate."""
        jobs = []
        stop = min(self.stop, self.next + size)
        for index, seed, rng in sample_draws(self.master_seed, self.next, stop):
            params_json, error_tail = draw_params(self.spec, rng)
            self.guard.check()
            self.next = index + 1
            if params_json is None:
                self.writer.add((index, seed, "null"), error_tail, True, math.nan)
            else:
                jobs.append((index, seed, params_json))
        return jobs


class _Progress:
    """A plain-text progress bar on stderr, redrawn at most 10 times a second."""

    def __init__(self, total, done, failed, enabled, stream=None):
        self.total, self.done, self.failed = total, done, failed
        self.start_done = done
        self.enabled = enabled and total > done
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = self.last = time.perf_counter()
        if self.enabled:
            self._draw()

    def update(self, ok):
        self.done += 1
        self.failed += not ok
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last >= 0.1 or self.done == self.total:
            self.last = now
            self._draw()

    def _draw(self):
        width = 24
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        elapsed = time.perf_counter() - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        if rate > 0:
            minutes, seconds = divmod(round((self.total - self.done) / rate), 60)
            eta = f"{minutes // 60}:{minutes % 60:02d}:{seconds:02d}"
        else:
            eta = "?:??:??"
        self.stream.write(
            f"\rmontecarlo {self.done:>{len(str(self.total))}}/{self.total} "
            f"[{bar}] {100 * frac:3.0f}%  failed {self.failed}  "
            f"{rate:6.1f} samples/s  ETA {eta}"
        )
        self.stream.flush()

    def close(self):
        if self.enabled:
            if self.done != self.total:  # interrupted: show where it stopped
                self._draw()
            self.stream.write("\n")
            self.stream.flush()
