"""One process pool for a whole run: top-level tasks and the trials inside them.

:class:`TaskPool` forks its worker processes once. :meth:`TaskPool.map` runs
top-level tasks on them (``teleop-drake reproduce --jobs N``: one experiment
per task), and :func:`parallel_map` called *inside* such a task (an
experiment's independent trials) sends its items to the same pool: the parent
hands them out before any waiting top-level task, and the worker that asked
runs items itself while it waits for the others, so that no worker idles and
nesting cannot deadlock. Outside a pool, :func:`parallel_map` runs the items
in this process (``workers=1``) or on a pool of its own for the one call.

Results come back in item order whichever worker computed them (values travel
pickled, so floats are exact): when every task is a function of its argument
alone, a run's values do not depend on the number of workers. Tasks travel
pickled too, so their functions must be importable module-level functions.

Workers are forked (they inherit the parent's imports: import heavy modules
before creating the pool), ignore ``SIGINT`` (Ctrl-C is the parent's: it
kills the workers) and die with their parent. A worker that dies (a segfault,
``os._exit``) fails the tasks it was running with :class:`WorkerCrash` and is
replaced.
"""

import collections
import itertools
import multiprocessing.connection
import os
import pickle
import queue
import signal
import threading
import traceback

from teleop_drake.montecarlo_workers import (
    _die_with_parent,
    _mp_context,
    _sigint_blocked,
)

__all__ = [
    "TaskPool",
    "WorkerCrash",
    "finish_background",
    "parallel_map",
    "pool_log",
    "pool_workers",
    "run_in_background",
    "usable_cpus",
]

_PICKLE = pickle.HIGHEST_PROTOCOL
_CLIENT = None  # in a worker process of a TaskPool: its _Client


class WorkerCrash(RuntimeError):
    """The worker process running a task died (a segfault, ``os._exit``, a C++ abort)."""


def _run_payload(payload):
    """Run a pickled ``(function, item)``; the pickled outcome ``(True, value)`` or
    ``(False, exception, traceback text)``."""
    try:
        function, item = pickle.loads(payload)
        return pickle.dumps((True, function(item)), _PICKLE)
    except Exception as exc:  # noqa: BLE001 - re-raised where the task was submitted
        trace = traceback.format_exc()
        try:
            return pickle.dumps((False, exc, trace), _PICKLE)
        except Exception:  # noqa: BLE001 - an exception that does not pickle
            return pickle.dumps(
                (False, RuntimeError(f"{type(exc).__name__}: {exc}"), trace), _PICKLE
            )


def _unpack(blob):
    """The value of a pickled outcome, or raise its exception (with the worker's traceback)."""
    ok, *rest = pickle.loads(blob)
    if ok:
        return rest[0]
    exc, trace = rest
    exc.add_note(f"raised in a pool worker:\n{trace}")
    raise exc


def _crash_blob(tid):
    return pickle.dumps(
        (False, WorkerCrash(f"the worker process died running task {tid}"), ""), _PICKLE
    )


class _Client:
    """A worker's side of the pool: runs tasks, submits nested ones, forwards log lines.

    Every ``("want", ...)`` it sends is answered by exactly one ``run`` unless it
    withdraws it (``unwant``), which the parent answers with one ``ack``. The
    parent answers in the order it reads, so the k-th ``ack`` received answers
    the k-th ``unwant`` sent: a wait for an ``ack`` counts them rather than
    waiting for "the next one", because a task run while waiting (received
    before the ``ack``) may itself map, withdraw and receive acks.
    """

    def __init__(self, conn, slot, n_workers):
        self.conn, self.slot, self.n_workers = conn, slot, n_workers
        self.counter = itertools.count()
        self.results = {}  # task id -> pickled outcome, for tasks this worker submitted
        self.background = []  # ids of run_in_background tasks not yet finished
        self.unwants_sent = 0
        self.acks_received = 0

    def run(self, tid, payload):
        self.conn.send(("done", tid, _run_payload(payload)))

    def receive(self):
        """Handle one message (run a task, keep a result, count an ack); return its kind."""
        kind, *body = self.conn.recv()
        if kind == "run":
            self.run(*body)
        elif kind == "result":
            self.results[body[0]] = body[1]
        elif kind == "ack":
            self.acks_received += 1
        return kind

    def submit(self, function, items):
        """Queue ``function(item)`` for each item on the pool; return their task ids."""
        ids = [(self.slot, os.getpid(), next(self.counter)) for _ in items]
        payloads = [pickle.dumps((function, item), _PICKLE) for item in items]
        self.conn.send(("submit", list(zip(ids, payloads, strict=True))))
        return ids

    def collect(self, ids):
        """The pickled outcomes of tasks ``ids``, running queued tasks while they are out."""
        wanting = False
        while any(tid not in self.results for tid in ids):
            if not wanting:  # run queued nested tasks (ours or others') while we wait
                self.conn.send(("want", False))
                wanting = True
            if self.receive() == "run":
                wanting = False
        if (
            wanting
        ):  # withdraw the offer; run what the parent assigned before it saw that
            self.conn.send(("unwant",))
            self.unwants_sent += 1
            mine = self.unwants_sent
            while self.acks_received < mine:
                self.receive()
        return [self.results.pop(tid) for tid in ids]


def _worker_main(conn, slot, n_workers, parent_pid):
    """Run tasks from ``conn`` until told to stop."""
    global _CLIENT
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _die_with_parent(parent_pid)
    _CLIENT = _Client(conn, slot, n_workers)
    kind = "run"
    while kind != "stop":
        if kind == "run":  # a result owed to a task that has gone asks for nothing
            conn.send(("want", True))
        try:
            kind = _CLIENT.receive()
        except EOFError:
            return


def _send_all(conn, outbox):
    """Send the messages of ``outbox`` on ``conn`` until ``None`` (a pool's sender thread)."""
    while (message := outbox.get()) is not None:
        try:
            conn.send(message)
        except OSError:  # the worker died: the parent sees it on the sentinel
            pass


class TaskPool:
    """Forked worker processes running top-level tasks and the tasks nested in them.

    Parameters
    ----------
    workers : int
        Worker processes, >= 1.
    log : callable
        Receives the lines tasks send with :func:`pool_log`.
    start_method : str or None
        ``multiprocessing`` start method (default ``"fork"`` on Linux).

    Use as a context manager; :meth:`close` stops the workers.
    """

    def __init__(self, workers, *, log=print, start_method=None):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
        self.n_workers, self.log = workers, log
        self._context = _mp_context(start_method)
        self._nested = collections.deque()  # (task id, payload): before top-level ones
        self._top = collections.deque()
        self._origin = {}  # task id -> slot of the worker that submitted it (None: us)
        self._running = {}  # slot -> task ids it runs
        self._wanting = {}  # slot -> whether it takes top-level tasks
        self._counter = itertools.count()
        self._workers = [None] * workers
        for slot in range(workers):  # fork them all before any sender thread runs
            self._start(slot, start_sender=False)
        for worker in self._workers:
            worker[3].start()

    def _start(self, slot, start_sender=True):
        parent_conn, child_conn = self._context.Pipe(duplex=True)
        process = self._context.Process(
            target=_worker_main,
            name=f"taskpool-worker-{slot}",
            daemon=True,
            args=(child_conn, slot, self.n_workers, os.getpid()),
        )
        with _sigint_blocked():  # until the worker has set SIGINT to be ignored
            process.start()
        child_conn.close()
        # Messages to a worker go through a sender thread: a worker may be blocked
        # sending a large message (a result, a figure) to us, and we must go on
        # reading it while our own large message to it waits in the pipe.
        outbox = queue.SimpleQueue()
        sender = threading.Thread(
            target=_send_all,
            args=(parent_conn, outbox),
            daemon=True,
            name=f"taskpool-sender-{slot}",
        )
        self._workers[slot] = (process, parent_conn, outbox, sender)
        self._running[slot] = set()
        self._wanting.pop(slot, None)
        if start_sender:
            sender.start()

    def _send(self, slot, message):
        self._workers[slot][2].put(message)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_):
        self.close(kill=exc_type is not None)

    def close(self, kill=False):
        """Stop the workers (``kill``: at once, abandoning running tasks)."""
        for process, _, outbox, _ in self._workers:
            if not kill:
                outbox.put(("stop",))
            elif process.is_alive():
                process.kill()
        for process, conn, outbox, sender in self._workers:
            process.join()
            outbox.put(None)
            sender.join()
            conn.close()
        self._workers = []

    def map(self, function, items, *, on_start=None, on_done=None):
        """``[function(item) for item in items]``, each call a top-level task.

        Parameters
        ----------
        function : callable
            A module-level function of one argument.
        items : iterable
            Its arguments (picklable); handed out in this order.
        on_start, on_done : callable or None
            ``on_start(k)`` when item ``k`` goes to a worker, ``on_done(k, value)``
            when its value is back (not called for a task that raised).

        Returns
        -------
        list
            The values, in item order.

        Raises
        ------
        Exception
            The exception of the first item (in order) whose call raised, once
            all have finished; :class:`WorkerCrash` if its worker died.
        """
        items = list(items)
        index = {}
        for k, item in enumerate(items):
            tid = ("top", next(self._counter))
            index[tid] = k
            self._origin[tid] = None
            self._top.append((tid, pickle.dumps((function, item), _PICKLE)))
        blobs = [None] * len(items)
        while any(b is None for b in blobs):
            for tid in self._dispatch():
                if on_start is not None and tid in index:
                    on_start(index[tid])
            for tid, blob in self._receive():
                k = index[tid]
                blobs[k] = blob
                if on_done is not None and pickle.loads(blob)[0]:
                    on_done(k, _unpack(blob))
        return [_unpack(b) for b in blobs]

    def _dispatch(self):
        """Give queued tasks to the workers that asked; return the ids handed out."""
        given = []
        for slot, takes_top in list(self._wanting.items()):
            queue = self._nested if self._nested else self._top if takes_top else None
            if not queue:
                continue
            tid, payload = queue.popleft()
            del self._wanting[slot]
            self._running[slot].add(tid)
            self._send(slot, ("run", tid, payload))
            given.append(tid)
        return given

    def _route(self, tid, blob):
        """Send a finished task's outcome to its submitter; yield it if that is us."""
        origin = self._origin.pop(tid)
        if origin is None:
            return [(tid, blob)]
        self._send(
            origin, ("result", tid, blob)
        )  # lost if the submitter died meanwhile
        return []

    def _receive(self):
        """Wait for messages from the workers; return the outcomes owed to the caller."""
        conns = {w[1]: slot for slot, w in enumerate(self._workers)}
        sentinels = {w[0].sentinel: slot for slot, w in enumerate(self._workers)}
        ready = multiprocessing.connection.wait([*conns, *sentinels])
        mine, dead = [], set()
        for obj in ready:
            slot = conns.get(obj, sentinels.get(obj))
            conn = self._workers[slot][1]
            try:
                while conn.poll():
                    mine += self._handle(slot, conn.recv())
            except (EOFError, OSError):
                dead.add(slot)
            if obj in sentinels:
                dead.add(slot)
        for slot in dead:
            lost = self._running[slot]
            process, conn, outbox, sender = self._workers[slot]
            process.join()
            outbox.put(None)
            sender.join()
            conn.close()
            self._start(slot)
            for tid in lost:
                mine += self._route(tid, _crash_blob(tid))
        return mine

    def _handle(self, slot, message):
        kind, *body = message
        if kind == "log":
            self.log(body[0])
        elif kind == "submit":
            for tid, payload in body[0]:
                self._origin[tid] = slot
                self._nested.append((tid, payload))
        elif kind == "want":
            self._wanting[slot] = body[0]
        elif kind == "unwant":
            self._wanting.pop(slot, None)
            self._send(slot, ("ack",))
        elif kind == "done":
            tid, blob = body
            self._running[slot].discard(tid)
            return self._route(tid, blob)
        return []


def usable_cpus():
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def pool_workers():
    """The number of workers of the pool this process is a worker of (0: not in one)."""
    return 0 if _CLIENT is None else _CLIENT.n_workers


def run_in_background(function, item):
    """Queue ``function(item)`` on the pool and return at once (True), in a pool task.

    Outside a pool, returns False and runs nothing: the caller runs it itself.
    :func:`finish_background` waits for the queued calls (the task that
    queued them should call it before it returns).
    """
    if _CLIENT is None:
        return False
    _CLIENT.background += _CLIENT.submit(function, [item])
    return True


def finish_background(raise_errors=True):
    """Wait for this process's :func:`run_in_background` calls (running queued tasks
    meanwhile); raise the first exception one of them raised (if ``raise_errors``)."""
    if _CLIENT is None or not _CLIENT.background:
        return
    ids, _CLIENT.background = _CLIENT.background, []
    blobs = _CLIENT.collect(ids)
    if raise_errors:
        for blob in blobs:
            _unpack(blob)


def pool_log(text):
    """Send a progress line to the pool's ``log`` (printed here outside a pool)."""
    if _CLIENT is None:
        print(text, flush=True)
    else:
        _CLIENT.conn.send(("log", str(text)))


def parallel_map(function, items, *, workers=1):
    """``[function(item) for item in items]`` on parallel processes where there are some.

    Inside a task of a :class:`TaskPool` the items go to that pool (whatever
    ``workers`` says); elsewhere they run in this process when ``workers`` is
    1 and on a :class:`TaskPool` of ``min(workers, len(items))`` processes
    for this call otherwise.

    Parameters
    ----------
    function : callable
        A module-level function of one argument (it is pickled by name).
    items : iterable
        Its arguments: picklable. Put the longest first, so that the workers
        finish together.
    workers : int
        Processes outside a pool, >= 1.

    Returns
    -------
    list
        The values in item order (the first exception, in item order, is
        raised once all have run).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    items = list(items)
    if _CLIENT is not None:
        return [_unpack(b) for b in _CLIENT.collect(_CLIENT.submit(function, items))]
    if workers == 1 or len(items) <= 1:
        return [function(item) for item in items]
    with TaskPool(min(workers, len(items))) as pool:
        return pool.map(function, items)
