"""How a Monte Carlo run evaluates its samples, for :mod:`teleop_drake.montecarlo`.

In this process (:func:`_run_in_process`), in local worker processes fed batch by
batch (:class:`_WorkerPool`: SIGINT ignored, death with the parent, per-sample
timeouts, crash isolation), on the run-wide pool this process is a worker of
(:func:`_run_on_task_pool`), or on a Dask cluster (:func:`_run_dask`). Every
outcome is the JSON tail of a record (``"result":{...}`` or ``"error":{...}``)
with the seconds spent in ``evaluate``; :mod:`teleop_drake.montecarlo` gives
the guarantees and :mod:`teleop_drake.montecarlo_store` the file format.
"""

import contextlib
import ctypes
import json
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
import traceback

import numpy as np

__all__ = []

_SEP = (",", ":")
_CRASH_MESSAGE = (
    "the worker process died while evaluating this sample "
    "(os._exit, a segfault or a C++ abort), again when re-run alone"
)
_BATCH_SECONDS = 0.05  # s of evaluation per batch: amortises the messages
_MAX_BATCH = 4096  # samples per batch, whatever their cost
_WATCHDOG_PERIOD = 0.5  # s between a worker's checks that its parent lives


def _json_default(obj):
    if isinstance(obj, (np.ndarray, np.generic)):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _make_encoder():
    """``json.dumps(obj, separators=_SEP, default=_json_default)`` without the
    per-call set-up: one C encoder object (json's own) reused for every record.

    No circular-reference check: a circular result raises ``RecursionError``,
    recorded as that sample's failure.
    """
    c_make_encoder = getattr(json.encoder, "c_make_encoder", None)
    if c_make_encoder is None:  # pragma: no cover - json built without its C part
        return json.JSONEncoder(separators=_SEP, default=_json_default).encode
    chunks = c_make_encoder(
        None,
        _json_default,
        json.encoder.encode_basestring_ascii,
        None,
        _SEP[1],
        _SEP[0],
        False,
        False,
        True,
    )
    return lambda obj: "".join(chunks(obj, 0))


_encode = _make_encoder()

_scan = json.JSONDecoder().scan_once


def _decode(text):
    """``json.loads`` of the runner's own compact JSON (no surrounding whitespace)."""
    return _scan(text, 0)[0]


def _error_tail(type_name, message, trace=""):
    error = {"type": type_name, "message": message, "traceback": trace}
    return '"error":' + json.dumps(error, separators=_SEP)


def _exception_tail(exc):
    return _error_tail(
        type(exc).__name__, str(exc), "".join(traceback.format_exception(exc))
    )


def _result_tail(result, what):
    if not isinstance(result, dict):
        raise TypeError(f"{what} must return a dict; got {type(result).__name__}")
    return '"result":' + _encode(result)


def _timeout_tail(timeout):
    return _error_tail("Timeout", f"timeout after {timeout:g} s")


def _crash_tail():
    return _error_tail("WorkerCrash", _CRASH_MESSAGE)


def _evaluate(spec, params_json):
    """Evaluate one sample: ``(record_tail, failed, seconds)``; never raises but
    :class:`KeyboardInterrupt`.

    The parameters are parsed afresh from their JSON text, so an ``evaluate``
    that mutates its argument cannot change the record.
    """
    t0 = time.perf_counter()
    try:
        tail, failed = (
            _result_tail(spec.evaluate(_decode(params_json)), "evaluate"),
            False,
        )
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - a failing sample is data
        tail, failed = _exception_tail(exc), True
    return tail, failed, time.perf_counter() - t0


def _evaluate_batch(spec, params_jsons):
    """``spec.evaluate_batch`` over several samples, each timed at an even share.

    If the batch call raises, every sample is evaluated alone instead, so that
    each failure is attributed to its own sample.
    """
    t0 = time.perf_counter()
    try:
        results = spec.evaluate_batch([_decode(p) for p in params_jsons])
        if len(results) != len(params_jsons):
            raise ValueError("evaluate_batch returned the wrong number of results")
        tails = [_result_tail(r, "evaluate_batch") for r in results]
    except Exception:  # noqa: BLE001 - attributed below, sample by sample
        return [_evaluate(spec, p) for p in params_jsons]
    seconds = (time.perf_counter() - t0) / len(tails)
    return [(tail, False, seconds) for tail in tails]


def _batch_size(n_done, seconds, limit):
    """Samples per batch so that a batch takes about ``_BATCH_SECONDS``."""
    per_sample = seconds / n_done if n_done else _BATCH_SECONDS
    return int(max(1, min(limit, _MAX_BATCH, _BATCH_SECONDS / max(per_sample, 1e-9))))


@contextlib.contextmanager
def _sigint_blocked():
    """Hold ``SIGINT`` pending in this thread (delivered on exit)."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class _InterruptGuard:
    """Notes any ``SIGINT`` during the run, so that an interrupt that user code
    swallowed (pybind11 argument conversion turns it into a ``TypeError``) still
    stops the run and its sample is not recorded."""

    def __init__(self):
        self.hit, self.previous = False, None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if callable(previous):
                self.previous = previous
                signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.hit = True
        self.previous(signum, frame)

    def check(self):
        if self.hit:
            raise KeyboardInterrupt

    def __exit__(self, *exc_info):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _run_in_process(spec, source, writer, guard):
    batched = callable(getattr(spec, "evaluate_batch", None))
    size = 1
    while source.remaining:
        jobs = source.take(size)
        outcomes = []
        try:
            if batched and len(jobs) > 1:
                outcomes = _evaluate_batch(spec, [job[2] for job in jobs])
                guard.check()
            else:
                for job in jobs:
                    outcome = _evaluate(spec, job[2])
                    guard.check()  # an interrupted sample is not recorded
                    outcomes.append(outcome)
        finally:
            for job, outcome in zip(
                jobs, outcomes, strict=False
            ):  # fewer if interrupted
                writer.add(job, *outcome)
        writer.commit(force=False)
        if outcomes:
            size = _batch_size(
                len(outcomes), sum(o[2] for o in outcomes), source.remaining
            )


def _evaluate_chunk(task):
    """The outcomes of ``(spec, params_jsons)``: one task of :func:`_run_on_task_pool`."""
    spec, params_jsons = task
    if len(params_jsons) > 1 and callable(getattr(spec, "evaluate_batch", None)):
        return _evaluate_batch(spec, params_jsons)
    return [_evaluate(spec, p) for p in params_jsons]


def _run_on_task_pool(spec, source, writer, n_workers):
    """Evaluate every job of ``source`` on the :class:`~teleop_drake.montecarlo_pool.TaskPool`
    this process is a worker of, in ``4 n_workers`` chunks (no crash isolation or
    timeouts there: a worker that dies fails the run)."""
    from teleop_drake.montecarlo_pool import parallel_map

    jobs = source.take(source.remaining)
    size = max(1, -(-len(jobs) // (4 * n_workers)))
    chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
    for chunk, outcomes in zip(
        chunks,
        parallel_map(
            _evaluate_chunk, [(spec, [job[2] for job in chunk]) for chunk in chunks]
        ),
        strict=False,
    ):
        for job, outcome in zip(chunk, outcomes, strict=False):
            writer.add(job, *outcome)
    writer.commit()


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _die_with_parent(parent_pid):
    """Make this worker die when its parent does (however the parent ends)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(
        target=_watch_parent,
        args=(parent_pid,),
        daemon=True,
        name="montecarlo-watchdog",
    ).start()


def _watch_parent(parent_pid):
    while os.getppid() == parent_pid:
        time.sleep(_WATCHDOG_PERIOD)
    os._exit(1)


def _worker_main(conn, slots, slot, spec, parent_pid):
    """Evaluate batches from ``conn`` until told to stop (``None``).

    ``slots[2 slot]`` is the index of the sample being evaluated (−1 between
    batches) and ``slots[2 slot + 1]`` its start (``time.monotonic``, 0 while
    the index changes), for the parent's crash and timeout handling.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _die_with_parent(parent_pid)
    i_slot, t_slot = 2 * slot, 2 * slot + 1
    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        vectorise, jobs = message
        outcomes = []
        try:
            if vectorise:
                slots[t_slot], slots[i_slot], slots[t_slot] = (
                    0.0,
                    jobs[0][0],
                    time.monotonic(),
                )
                outcomes = _evaluate_batch(spec, [params for _, params in jobs])
            else:
                for index, params_json in jobs:
                    slots[t_slot], slots[i_slot], slots[t_slot] = (
                        0.0,
                        index,
                        time.monotonic(),
                    )
                    outcomes.append(_evaluate(spec, params_json))
        except KeyboardInterrupt:  # raised by the spec itself: stop the run
            conn.send(("interrupted", None))
            return
        slots[t_slot], slots[i_slot] = 0.0, -1.0
        conn.send(("done", outcomes))


class _Worker:
    """A worker process, its pipe, and the batch it holds (``jobs``, or ``None``)."""

    def __init__(self, process, conn):
        self.process, self.conn = process, conn
        self.jobs, self.vectorise = None, False

    def stop(self, kill):
        if kill and self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


class _WorkerPool:
    """Local worker processes fed batch by batch through one pipe each."""

    def __init__(self, spec, n_workers, context, timeout):
        self.spec, self.n, self.context, self.timeout = (
            spec,
            n_workers,
            context,
            timeout,
        )
        self.batched = callable(getattr(spec, "evaluate_batch", None))
        self.slots = context.RawArray("d", 2 * n_workers)
        self.workers = []

    def _start(self, slot):
        parent_conn, child_conn = self.context.Pipe(duplex=True)
        process = self.context.Process(
            target=_worker_main,
            name=f"montecarlo-worker-{slot}",
            args=(child_conn, self.slots, slot, self.spec, os.getpid()),
        )
        self.slots[2 * slot], self.slots[2 * slot + 1] = -1.0, 0.0
        with _sigint_blocked():  # until the worker has set SIGINT to be ignored
            process.start()
        child_conn.close()
        return _Worker(process, parent_conn)

    def run(self, source, writer):
        """Evaluate every job of ``source``, recording outcomes in ``writer``."""
        retry = []  # batches to run again before new ones (after a crash or timeout)
        crashes = {}  # index -> times its worker died on it
        size = 1
        completed = False
        try:
            self.workers = [self._start(slot) for slot in range(self.n)]
            while True:
                for slot, worker in enumerate(self.workers):
                    if worker.jobs is None:
                        if retry:
                            jobs, vectorise = retry.pop(), False
                        else:
                            share = -(-source.remaining // self.n)
                            jobs = source.take(min(size, max(1, share)))
                            vectorise = self.batched and len(jobs) > 1
                        if jobs:
                            worker.jobs, worker.vectorise = jobs, vectorise
                            try:
                                worker.conn.send(
                                    (vectorise, [(j[0], j[2]) for j in jobs])
                                )
                            except (
                                OSError
                            ):  # it died idle (the OOM killer?): no suspect
                                worker.stop(kill=True)
                                self.workers[slot] = self._start(slot)
                                retry.append(jobs)
                busy = [w for w in self.workers if w.jobs is not None]
                writer.commit(force=False)
                if not busy:
                    if not source.remaining and not retry:
                        break
                    continue
                ready = multiprocessing.connection.wait(
                    [w.conn for w in busy] + [w.process.sentinel for w in busy],
                    timeout=self._wait_time(busy),
                )
                for slot, worker in enumerate(self.workers):
                    if worker.jobs is None or not (
                        worker.conn in ready or worker.process.sentinel in ready
                    ):
                        continue
                    try:
                        message = worker.conn.recv() if worker.conn.poll() else None
                    except (EOFError, OSError):
                        message = None
                    if message is None:
                        self._replace(slot, retry, crashes, writer, timed_out=None)
                    elif message[0] == "interrupted":
                        raise KeyboardInterrupt
                    else:
                        outcomes = message[1]
                        for job, outcome in zip(worker.jobs, outcomes, strict=True):
                            writer.add(job, *outcome)
                        worker.jobs = None
                        size = _batch_size(
                            len(outcomes),
                            sum(o[2] for o in outcomes),
                            max(1, source.remaining),
                        )
                if self.timeout is not None:
                    self._check_timeouts(retry, crashes, writer)
            for worker in self.workers:
                worker.conn.send(None)
            completed = True
        finally:
            for worker in self.workers:
                worker.stop(kill=not completed)

    def _wait_time(self, busy):
        if self.timeout is None:
            return None
        now, wait = time.monotonic(), self.timeout
        for worker in busy:
            started = self.slots[2 * self.workers.index(worker) + 1]
            if started > 0:
                wait = min(wait, started + self.timeout - now)
        return max(wait, 1e-3)

    def _check_timeouts(self, retry, crashes, writer):
        now = time.monotonic()
        for slot, worker in enumerate(self.workers):
            if worker.jobs is None:
                continue
            started = self.slots[2 * slot + 1]
            index = self.slots[2 * slot]
            if (
                started > 0
                and started == self.slots[2 * slot + 1]
                and now - started > self.timeout
            ):
                self._replace(
                    slot, retry, crashes, writer, timed_out=(int(index), now - started)
                )

    def _replace(self, slot, retry, crashes, writer, timed_out):
        """Replace a dead (``timed_out=None``) or overdue worker; re-queue its batch.

        ``timed_out`` is ``(index, seconds)`` of the overdue sample. A sample a
        worker died on runs again alone; dying on it twice is a ``WorkerCrash``.
        """
        worker = self.workers[slot]
        index = timed_out[0] if timed_out else int(self.slots[2 * slot])
        worker.stop(kill=True)
        jobs, vectorise = worker.jobs, worker.vectorise
        self.workers[slot] = self._start(slot)
        if vectorise:  # the batch call failed as a whole: run its samples one by one
            retry.append(jobs)
            return
        position = next((p for p, job in enumerate(jobs) if job[0] == index), 0)
        suspect, rest = jobs[position], jobs[:position] + jobs[position + 1 :]
        if rest:
            retry.append(rest)
        if timed_out:
            writer.add(suspect, _timeout_tail(self.timeout), True, timed_out[1])
            return
        crashes[suspect[0]] = crashes.get(suspect[0], 0) + 1
        if crashes[suspect[0]] >= 2:
            writer.add(suspect, _crash_tail(), True, math.nan)
        else:
            retry.append([suspect])  # alone, and first


def _dask_task(spec, params_json):
    return _evaluate(spec, params_json)


def _mp_context(start_method):
    if start_method is None:
        start_method = "fork" if sys.platform.startswith("linux") else None
    return multiprocessing.get_context(start_method)


def _run_dask(spec, source, writer, scheduler):
    """Evaluate the jobs of ``source`` on a Dask cluster (``scheduler``: address or Client).

    Dask retries a task whose worker died on other workers and gives up with
    ``KilledWorker`` after ``distributed.scheduler.allowed-failures`` deaths
    (3 by default). Innocent tasks queued on the same workers can hit that
    limit too, so every ``KilledWorker`` sample is re-run alone, once nothing
    else is in flight; only one that still kills its workers is a crash.
    """
    try:
        from distributed import Client, KilledWorker, wait
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "a Dask scheduler needs the 'cluster' extra: "
            "pip install 'teleop-drake[cluster]'"
        ) from exc
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler

    def submit(job):
        # The spec goes with every task (it is small): scattered data would be
        # lost for good when the workers holding it die.
        return client.submit(_dask_task, spec, job[2], pure=False)

    def collect(done, futures):
        suspects = []
        for fut in done:
            job = futures.pop(fut)
            try:
                outcome = fut.result()
            except KilledWorker:
                suspects.append(job)
                continue
            finally:
                fut.release()
            writer.add(job, *outcome)
        writer.commit(force=False)
        return suspects

    try:
        limit = 2 * max(1, sum(client.nthreads().values()))
        futures = {}  # future -> job
        while True:
            while len(futures) < limit and source.remaining:
                for job in source.take(1):
                    futures[submit(job)] = job
            writer.commit(force=False)
            if not futures:
                return
            done, _ = wait(list(futures), return_when="FIRST_COMPLETED")
            suspects = collect(done, futures)
            if suspects:
                while futures:  # let the rest finish, so that each suspect runs alone
                    done, _ = wait(list(futures))
                    suspects += collect(done, futures)
                for job in sorted(suspects):
                    alone = {submit(job): job}
                    if collect(list(alone), alone):
                        writer.add(job, _crash_tail(), True, math.nan)
                        writer.commit()
    finally:
        if own:
            client.close()
