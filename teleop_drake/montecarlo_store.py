"""The results file of a Monte Carlo run: format, lock, durable writes, resuming.

:func:`~teleop_drake.montecarlo.run_monte_carlo` streams its records through
:class:`OrderedWriter` (index order, batched commits) into a
:class:`ResultsSink` under an :class:`OutputLock`, and resumes a file after
:func:`prepare_resume` has checked it. :func:`read_header` and
:func:`read_records` read a file back.

File format
-----------
``FILE`` starts with a header line, then holds one line per sample, **in
index order**, each a compact JSON object (``json.dumps(...,
separators=(",", ":"))``; Python's ``NaN`` and ``Infinity`` tokens are
allowed)::

    {"header": {"format": "teleop_drake.montecarlo/2", "seed": S, "spec": {...}}}
    {"index": i, "seed": s, "params": {...}, "result": {...}}
    {"index": i, "seed": s, "params": {...}, "error": {"type", "message", "traceback"}}

* ``header.spec`` is
  :func:`~teleop_drake.montecarlo_spec.spec_fingerprint`: the spec's class, its
  configuration (dataclass fields), digests of the source of its class and of
  its ``sample``/``evaluate`` code, and the package version. ``--resume``
  refuses a file whose header differs, naming what differs.
* ``seed`` is ``sample_seed(master_seed, i)``, a 64-bit integer: sample ``i``
  replays as ``spec.evaluate(record["params"])``, and its parameters redraw as
  ``spec.sample(numpy.random.default_rng(record["seed"]))``.
* ``params`` is ``null`` when ``sample`` itself raised.
* ``error`` records an exception raised by ``sample`` or ``evaluate`` (type
  name, ``str(exc)``, formatted traceback), a result that is not a JSON-able
  dict, ``"type": "Timeout"`` (message ``"timeout after … s"``) for an
  ``evaluate`` that exceeded ``timeout``, or ``"type": "WorkerCrash"`` when
  the worker process died twice while evaluating the sample (``os._exit``, a
  segfault, a C++ abort).

Nothing time-dependent is in ``FILE`` (timeouts aside), so identical
``(spec, N, seed)`` give byte-identical files whatever the worker count and
however often the run was interrupted and resumed. (The spec includes its
code: tracebacks name source files and lines, so the identity holds for the
same code at the same paths, and for error messages that print no memory
addresses.) Wall-clock costs go to the sidecar ``FILE.timing.jsonl``
(:func:`timing_path`), one ``{"index", "seconds"}`` line per sample, also in
index order (``seconds`` is the time spent in ``evaluate``, an even share of
an ``evaluate_batch`` call; ``NaN`` for crashed samples and for samples whose
``sample`` raised).

Integrity
---------
* **Lock**: a run holds an exclusive ``fcntl.flock`` on ``FILE.lock`` from
  start to end; a second run on the same ``FILE`` is refused at once
  (:class:`OutputLockedError`).
* **Writes**: records are appended in batches, each with one ``write`` per
  file and an ``fsync``; the timing lines of a batch are made durable *before*
  its records, so every record in ``FILE`` has its timing (the sidecar may be
  ahead, and :func:`prepare_resume` trims it).
* **New files and** ``overwrite``: the run writes ``FILE.partial`` and
  replaces ``FILE`` with it when the first record is written (or at the end
  of a run with nothing to write), so a run that fails before any sample
  leaves an existing ``FILE`` untouched.

Resuming
--------
With ``resume=True`` the existing ``FILE`` is read, a truncated last line (a
run killed mid-write) is discarded, the header is checked against the spec
and seed, the recorded samples (failures included) are checked against the
spec's draws and skipped, and the rest are appended. A file holding more
samples than ``n_samples`` is an error; holding fewer than asked just
continues, so a study can also be extended.
"""

import json
import math
import os
import time
from pathlib import Path

from teleop_drake.montecarlo_spec import draw_params, sample_draws
from teleop_drake.montecarlo_workers import _SEP, _sigint_blocked

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: runs are not locked
    fcntl = None

__all__ = [
    "FORMAT",
    "OutputLockedError",
    "read_header",
    "read_records",
    "timing_path",
]

FORMAT = "teleop_drake.montecarlo/2"
"""The ``header.format`` of the files this version writes and resumes."""

COMMIT_SECONDS = 0.5  # s between fsynced commits of the finished records


class OutputLockedError(RuntimeError):
    """Another run holds the lock of the results file (``FILE.lock``)."""


def timing_path(path):
    """Path of the timing sidecar of results file ``path`` (``path + ".timing.jsonl"``).

    Parameters
    ----------
    path : str or os.PathLike
        The JSONL results file.

    Returns
    -------
    pathlib.Path
    """
    return sibling_path(Path(path), ".timing.jsonl")


def read_header(path):
    """The header of a results file written by :func:`run_monte_carlo`.

    Parameters
    ----------
    path : str or os.PathLike
        The JSONL results file.

    Returns
    -------
    dict or None
        ``{"format", "seed", "spec"}``; ``None`` for a file without a header
        (written before format 2).
    """
    return _parse(Path(path))[2]


def read_records(path):
    """Read the sample records of a results file written by :func:`run_monte_carlo`.

    Parameters
    ----------
    path : str or os.PathLike
        The JSONL results file.

    Returns
    -------
    list of dict
        One record per complete line after the header, in file (index)
        order; a truncated last line is ignored.

    Raises
    ------
    ValueError
        If a complete line is not valid JSON.
    """
    return _parse(Path(path))[0]


def sibling_path(path, suffix):
    return path.with_name(path.name + suffix)


def header_text(header):
    return json.dumps({"header": header}, separators=_SEP) + "\n"


def _canonical(obj):
    return json.dumps(obj, sort_keys=True)  # NaN-safe equality


def _header_mismatch(found, expected):
    """Why header ``found`` does not match ``expected`` (``None`` if it does)."""
    if found.get("format") != expected["format"]:
        return f"in format {found.get('format')!r}, not {expected['format']!r}"
    if found.get("seed") != expected["seed"]:
        return f"with seed {found.get('seed')}, not {expected['seed']}"
    old, new = found.get("spec") or {}, expected["spec"]
    diffs = []
    for key in ("name", "config", "code", "package"):
        a, b = old.get(key), new.get(key)
        if _canonical(a) == _canonical(b):
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            parts = [
                f"{k}: {a.get(k)!r} in the file, {b.get(k)!r} now"
                for k in sorted(set(a) | set(b))
                if _canonical(a.get(k)) != _canonical(b.get(k))
            ]
            diffs.append(f"{key} ({'; '.join(parts)})")
        else:
            diffs.append(f"{key} ({a!r} in the file, {b!r} now)")
    return "by another spec: " + ", ".join(diffs) if diffs else None


def _parse(path):
    """Complete records of ``path``, the byte length they occupy, and the header."""
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1  # bytes after the last newline: a truncated write
    records, header = [], None
    for lineno, line in enumerate(data[:end].splitlines(), 1):
        try:
            obj = json.loads(line)
        except ValueError as exc:
            raise ValueError(
                f"{path}:{lineno} is not a JSON line ({exc}); only a "
                "truncated last line can be repaired"
            ) from None
        if (
            lineno == 1
            and isinstance(obj, dict)
            and isinstance(obj.get("header"), dict)
        ):
            header = obj["header"]
        else:
            records.append(obj)
    return records, end, header


def prepare_resume(out, tpath, header, spec, n_samples):
    records, end, found = _parse(out)
    if found is None:
        raise ValueError(
            f"{out} has no header line (written by an older teleop-drake, "
            "or not by this runner), so its spec cannot be checked; start a "
            "new file, or replace it (--overwrite)"
        )
    problem = _header_mismatch(found, header)
    if problem:
        raise ValueError(
            f"{out} was written {problem}; resume with the spec and seed it "
            "was written with, or start a new file"
        )
    if len(records) > n_samples:
        raise ValueError(
            f"{out} already holds {len(records)} samples, more than "
            f"the {n_samples} asked for"
        )
    for (i, expected, rng), rec in zip(
        sample_draws(header["seed"], 0, len(records)), records, strict=True
    ):
        if not isinstance(rec, dict) or rec.get("index") != i:
            raise ValueError(f"{out}: line {i + 2} is not the record of sample {i}")
        if rec.get("seed") != expected:
            raise ValueError(
                f"{out}: sample {i} has seed {rec.get('seed')}, but seed "
                f"{header['seed']} gives {expected}; the file is corrupt"
            )
        params_json, _ = draw_params(spec, rng)
        if json.dumps(rec.get("params"), separators=_SEP) != (params_json or "null"):
            raise ValueError(
                f"{out}: the parameters of sample {i} differ from what "
                "the spec draws now; resume with the spec the file was "
                "written with"
            )
    os.truncate(out, end)
    # Keep the timings of the kept samples only (the sidecar may be ahead, or
    # truncated).
    kept = []
    if tpath.exists():
        for line in tpath.read_text(encoding="utf-8").splitlines(keepends=True):
            try:
                index = json.loads(line)["index"]
            except (ValueError, KeyError, TypeError):
                continue
            if line.endswith("\n") and index < len(records):
                kept.append(line)
    tmp = sibling_path(tpath, ".tmp")
    tmp.write_text("".join(kept), encoding="utf-8")
    os.replace(tmp, tpath)
    return records


def _write_all(fd, data):
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # not supported here (e.g. Windows)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class OutputLock:
    """Exclusive ``flock`` on ``FILE.lock`` (holder's pid inside), refused if taken."""

    def __init__(self, out):
        self.out, self.path, self.fd = out, sibling_path(out, ".lock"), None

    def __enter__(self):
        if fcntl is None:  # pragma: no cover - not POSIX: no locking
            return self
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise OutputLockedError(
                    f"{self.out} is being written by another run (pid {holder}; lock "
                    f"{self.path}); wait for it to end or choose another output file"
                ) from None
            # A finishing run unlinks the lock file: make sure ours is the one
            # at the path now, not an unlinked one.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc_info):
        if self.fd is not None:
            try:
                os.unlink(self.path)  # while still holding the lock (see __enter__)
            except FileNotFoundError:
                pass
            os.close(self.fd)
            self.fd = None


class ResultsSink:
    """The results file and its timing sidecar, appended batch by batch.

    A new file is written as ``FILE.partial`` (its header first) and moved
    over ``FILE`` at the first batch of records, or when a run with nothing to
    write ends; a resumed file is appended to in place.
    """

    def __init__(self, out, tpath, header_line):
        self.targets = (tpath, out)
        self.staged = header_line is not None
        if self.staged:
            self.paths = (
                sibling_path(tpath, ".partial"),
                sibling_path(out, ".partial"),
            )
            flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND
        else:
            self.paths = self.targets
            flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND
        self.fds = [os.open(self.paths[0], flags, 0o644)]
        try:
            self.fds.append(os.open(self.paths[1], flags, 0o644))
            if self.staged:
                _write_all(self.fds[1], header_line.encode())
        except BaseException:
            self.close(complete=False)
            raise

    def write(self, timings, records):
        """Append one batch: the timings made durable first, then the records."""
        for fd, data in zip(self.fds, (timings, records), strict=True):
            _write_all(fd, data)
            os.fsync(fd)
        if self.staged:
            self._publish()

    def _publish(self):
        for path, target in zip(self.paths, self.targets, strict=True):
            os.replace(path, target)
        _fsync_dir(self.targets[1].parent)
        self.staged = False

    def close(self, complete):
        try:
            if self.staged and complete and len(self.fds) == 2:
                for fd in self.fds:
                    os.fsync(fd)
                self._publish()
            elif self.staged:
                for path in self.paths:
                    path.unlink(missing_ok=True)
        finally:
            for fd in self.fds:
                os.close(fd)
            self.fds = []


class OrderedWriter:
    """Collects records, releases them in index order, commits them in batches."""

    def __init__(self, sink, next_index, failed, progress):
        self.sink, self.next, self.failed, self.progress = (
            sink,
            next_index,
            failed,
            progress,
        )
        self.pending = {}
        self.lines, self.timings = [], []
        self.last = time.monotonic()

    def add(self, job, tail, failed, seconds):
        """Record the outcome ``tail`` of ``job = (index, seed, params_json)``."""
        index, seed, params_json = job
        line = f'{{"index":{index},"seed":{seed},"params":{params_json},{tail}}}\n'
        self.pending[index] = (line, failed, seconds)
        while self.next in self.pending:
            line, failed, seconds = self.pending.pop(self.next)
            self.lines.append(line)
            seconds = "NaN" if math.isnan(seconds) else repr(seconds)  # as json.dumps
            self.timings.append(f'{{"index": {self.next}, "seconds": {seconds}}}\n')
            if failed:
                self.failed.append(self.next)
            self.progress.update(not failed)
            self.next += 1

    def commit(self, force=True):
        """Write the released records (one write and one fsync per file).

        Without ``force`` only if ``COMMIT_SECONDS`` passed since the last
        commit or the file is not yet published: fsync costs milliseconds on
        some disks, and a kill loses at most that much work (resume redoes it).
        Ctrl-C is held off meanwhile, so a batch is written once, whole.
        """
        now = time.monotonic()
        if not force and not self.sink.staged and now - self.last < COMMIT_SECONDS:
            return
        self.last = now
        if self.lines:
            timings, lines = (
                "".join(self.timings).encode(),
                "".join(self.lines).encode(),
            )
            self.lines.clear()
            self.timings.clear()
            with _sigint_blocked():
                self.sink.write(timings, lines)

    def salvage(self):
        """:meth:`commit` after an error or interrupt, ignoring a second error."""
        try:
            self.commit()
        except OSError:
            pass
