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
the records to a JSONL file.

File format
-----------
``FILE`` starts with a header line, then holds one line per sample, **in
index order**, each a compact JSON object (``json.dumps(...,
separators=(",", ":"))``; Python's ``NaN`` and ``Infinity`` tokens are
allowed)::

    {"header": {"format": "teleop_drake.montecarlo/2", "seed": S, "spec": {...}}}
    {"index": i, "seed": s, "params": {...}, "result": {...}}
    {"index": i, "seed": s, "params": {...}, "error": {"type", "message", "traceback"}}

* ``header.spec`` is :func:`spec_fingerprint`: the spec's class, its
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
  ahead, and :func:`run_monte_carlo` trims it on resume).
* **New files and** ``overwrite``: the run writes ``FILE.partial`` and
  replaces ``FILE`` with it when the first record is written (or at the end
  of a run with nothing to write), so a run that fails before any sample
  leaves an existing ``FILE`` untouched.
* **Interrupts**: workers ignore ``SIGINT``; on Ctrl-C the parent writes what
  has finished, kills the workers and raises :class:`KeyboardInterrupt`. A
  sample during which ``SIGINT`` arrived is never recorded (pybind11, for one,
  turns a ``KeyboardInterrupt`` raised during argument conversion into a
  ``TypeError``).
* **Orphans**: workers die with the parent (``PR_SET_PDEATHSIG`` on Linux and
  a parent-pid watchdog), so a killed run leaves no processes behind.

Resuming
--------
With ``resume=True`` the existing ``FILE`` is read, a truncated last line (a
run killed mid-write) is discarded, the header is checked against the spec
and seed, the recorded samples (failures included) are checked against the
spec's draws and skipped, and the rest are appended. A file holding more
samples than ``n_samples`` is an error; holding fewer than asked just
continues, so a study can also be extended.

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
imports, while ``spawn`` re-imports pydrake at about 2 s per worker. Import
heavy modules at the top of the spec's module, so that loading the spec
imports them once, before the workers fork. Parameters travel to the workers
as JSON text, never Drake objects.

Give each process one BLAS thread (``OPENBLAS_NUM_THREADS=1`` before numpy is
imported; ``teleop-drake montecarlo`` sets it unless it is set): the
parallelism is the workers, and on a loaded 2-vCPU VM OpenBLAS threads made
scipy's ``expm`` of a 3×3 matrix take 12 ms instead of 10 µs.

On Dask, a sample that kills its worker is retried by Dask on other workers
(``distributed.scheduler.allowed-failures``, default 3) and then alone by this
runner, so each crash costs several worker restarts; lower that setting for
crash-prone studies, or run them locally, where a crash costs one fork. A
cluster left without workers makes the run wait; interrupt it and resume.
Dask cannot stop a running task, so ``timeout`` needs local workers.
"""

import dataclasses
import errno
import hashlib
import importlib
import inspect
import json
import marshal
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from teleop_drake import __version__
from teleop_drake.montecarlo_pool import pool_workers, usable_cpus
from teleop_drake.montecarlo_seeds import generator_states, sample_seeds
from teleop_drake.montecarlo_workers import (
    _SEP,
    _encode,
    _exception_tail,
    _InterruptGuard,
    _mp_context,
    _run_dask,
    _run_in_process,
    _run_on_task_pool,
    _sigint_blocked,
    _WorkerPool,
)

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: runs are not locked
    fcntl = None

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

FORMAT = "teleop_drake.montecarlo/2"
"""The ``header.format`` of the files this version writes and resumes."""

_COMMIT_SECONDS = 0.5  # s between fsynced commits of the finished records


@runtime_checkable
class MonteCarloSpec(Protocol):
    """What :func:`run_monte_carlo` needs from a study (a structural type).

    Any object with these two methods is a spec; a ``@dataclass`` holding the
    study's ranges is the usual shape (see
    :class:`teleop_drake.montecarlo_examples.HapticWallSpec`). A spec may also
    define ``evaluate_batch(params_list) -> list of dict``, used for batches
    when present.
    """

    def sample(self, rng):
        """Draw one sample's parameters from ``rng`` (a ``numpy.random.Generator``).

        Must use no other source of randomness; returns a JSON-able dict.
        """

    def evaluate(self, params):
        """Return the JSON-able result dict for ``params`` (deterministic)."""


class OutputLockedError(RuntimeError):
    """Another run holds the lock of the results file (``FILE.lock``)."""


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


def sample_seed(master_seed, index):
    """Seed of sample ``index`` of a study with seed ``master_seed``.

    The seed is the first 64-bit word of
    ``numpy.random.SeedSequence(master_seed, spawn_key=(index,))``, which is
    ``SeedSequence(master_seed).spawn(N)[index]`` for every ``N > index``: it
    depends on neither the sample count nor the worker count.

    Parameters
    ----------
    master_seed : int
        The study's seed (≥ 0).
    index : int
        Sample index (≥ 0).

    Returns
    -------
    int
        In ``[0, 2**64)``; ``numpy.random.default_rng(seed)`` is the sample's
        generator.
    """
    child = np.random.SeedSequence(int(master_seed), spawn_key=(int(index),))
    return int(child.generate_state(1, dtype=np.uint64)[0])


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
    return _sibling(Path(path), ".timing.jsonl")


def spec_fingerprint(spec):
    """The identity of ``spec`` recorded in a results file's header.

    Parameters
    ----------
    spec : MonteCarloSpec
        The study.

    Returns
    -------
    dict
        ``"name"`` (``module.Class``), ``"config"`` (the dataclass fields, or
        the public instance attributes of another object, as JSON), ``"code"``
        (SHA-256 prefixes of the source of the class and of its ``sample``,
        ``evaluate`` and ``evaluate_batch`` methods) and ``"package"``
        (``"teleop-drake <version>"``). Functions that those methods call are
        not digested; the package version covers this package's own code.
    """
    cls = type(spec)
    code = {"class": _digest(cls)}
    for name in ("sample", "evaluate", "evaluate_batch"):
        if hasattr(spec, name):
            code[name] = _digest(getattr(spec, name))
    return {
        "name": f"{cls.__module__}.{cls.__qualname__}",
        "config": json.loads(json.dumps(_spec_config(spec), default=_config_default)),
        "code": code,
        "package": f"teleop-drake {__version__}",
    }


def load_spec(ref):
    """Import a spec named ``"package.module:name"``.

    Parameters
    ----------
    ref : str
        Module path and attribute (dotted attributes allowed) separated by a
        colon. The attribute must be a spec, a spec class (called with no
        arguments) or a function annotated to return a spec class (a
        *factory*, called with no arguments); the object made is checked.
        Nothing else is called.

    Returns
    -------
    MonteCarloSpec

    Raises
    ------
    ValueError
        If ``ref`` is not of the form ``"module:name"``.
    TypeError
        If the named object is not a spec, a spec class or a factory, or the
        class or factory returned something else.
    """
    module_name, sep, attr = str(ref).partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"spec must be 'package.module:name'; got {ref!r}")
    obj = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    if _is_spec(obj) and not isinstance(obj, type):
        return obj
    if not ((isinstance(obj, type) and _is_spec(obj)) or _is_factory(obj)):
        raise TypeError(
            f"{ref} is a {type(obj).__name__}, not a spec: name an object with "
            "sample(rng) and evaluate(params), its class, or a function annotated "
            "to return one (-> MonteCarloSpec)"
        )
    spec = obj()
    if isinstance(spec, type) or not _is_spec(spec):
        raise TypeError(
            f"{ref}() returned a {type(spec).__name__}, not a spec "
            "(an object with sample(rng) and evaluate(params))"
        )
    return spec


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
        JSONL results file (format in the module docstring); its folder is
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
        ``"fork"`` on Linux (workers inherit the imports; ``"spawn"`` costs
        about 2 s per worker to re-import pydrake) and the platform default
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
    if isinstance(spec, type) or not _is_spec(spec):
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
    with _OutputLock(out):
        if out.exists() and not (resume or overwrite):
            raise FileExistsError(
                f"{out} exists: resume it (--resume) or replace it (--overwrite)"
            )
        existing = []
        if resume and out.exists():
            existing = _prepare_resume(out, tpath, header, spec, n_samples)
            sink = _Sink(out, tpath, None)
        else:
            sink = _Sink(out, tpath, _header_line(header))
        failed = [r["index"] for r in existing if "error" in r]
        n_resumed = len(existing)
        progress = _Progress(
            n_samples, n_resumed, len(failed), enabled=not quiet and sys.stderr.isatty()
        )
        writer = _OrderedWriter(sink, n_resumed, failed, progress)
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


# --- specs and records -------------------------------------------------------


def _sibling(path, suffix):
    return path.with_name(path.name + suffix)


def _is_spec(obj):
    return callable(getattr(obj, "sample", None)) and callable(
        getattr(obj, "evaluate", None)
    )


def _is_factory(obj):
    """A function of no required arguments annotated to return a spec class."""
    if not inspect.isfunction(obj):
        return False
    try:
        signature = inspect.signature(obj, eval_str=True)
    except Exception:  # noqa: BLE001 - an unresolvable annotation is no annotation
        return False
    required = [
        p
        for p in signature.parameters.values()
        if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    returns = signature.return_annotation
    return not required and isinstance(returns, type) and _is_spec(returns)


def _spec_config(spec):
    if dataclasses.is_dataclass(spec):
        return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    attributes = getattr(spec, "__dict__", {})
    return {k: v for k, v in sorted(attributes.items()) if not k.startswith("_")}


def _config_default(obj):
    if isinstance(obj, (np.ndarray, np.generic)):
        return obj.tolist()
    text = repr(obj)
    # A default repr holds a memory address, which would differ in every run.
    return f"<{type(obj).__qualname__}>" if " at 0x" in text else text


def _digest(obj):
    func = getattr(obj, "__func__", obj)
    try:
        data = inspect.getsource(func).encode()
    except (OSError, TypeError):  # no source file (interactive, C, builtins)
        code = getattr(func, "__code__", None)
        data = marshal.dumps(code) if code is not None else repr(func).encode()
    return hashlib.sha256(data).hexdigest()[:16]


def _header_line(header):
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


def _non_negative_int(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be an integer ≥ 0; got {value!r}")
    return int(value)


def _draws(master_seed, start, stop):
    """Yield ``(index, seed, rng)`` for samples ``start … stop-1``.

    ``rng`` equals ``numpy.random.default_rng(seed)`` but is one generator
    re-seeded for each sample (vectorised seeding costs about 1/10 of
    building each): it is valid until the next sample is drawn.
    """
    if stop > 2**32:  # pragma: no cover - beyond the vectorised index range
        for index in range(start, stop):
            seed = sample_seed(master_seed, index)
            yield index, seed, np.random.default_rng(seed)
        return
    seeds = sample_seeds(master_seed, start, stop).tolist()
    shared = np.random.Generator(np.random.PCG64())
    for index, seed, state in zip(
        range(start, stop), seeds, generator_states(seeds), strict=True
    ):
        if state is None:  # a seed below 2**32 (one in 4e9): seed it the slow way
            yield index, seed, np.random.default_rng(seed)
        else:
            shared.bit_generator.state = state
            yield index, seed, shared


def _draw(spec, rng):
    """``(params_json, None)`` for a draw, ``(None, error_tail)`` if ``sample`` raised."""
    try:
        params = spec.sample(rng)
        if not isinstance(params, dict):
            raise TypeError(f"sample must return a dict; got {type(params).__name__}")
        return _encode(params), None
    except Exception as exc:  # noqa: BLE001 - a failing sample is data
        return None, _exception_tail(exc)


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


def _prepare_resume(out, tpath, header, spec, n_samples):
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
        _draws(header["seed"], 0, len(records)), records, strict=True
    ):
        if not isinstance(rec, dict) or rec.get("index") != i:
            raise ValueError(f"{out}: line {i + 2} is not the record of sample {i}")
        if rec.get("seed") != expected:
            raise ValueError(
                f"{out}: sample {i} has seed {rec.get('seed')}, but seed "
                f"{header['seed']} gives {expected}; the file is corrupt"
            )
        params_json, _ = _draw(spec, rng)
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
    tmp = _sibling(tpath, ".tmp")
    tmp.write_text("".join(kept), encoding="utf-8")
    os.replace(tmp, tpath)
    return records


# --- output ----------------------------------------------------------------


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


class _OutputLock:
    """Exclusive ``flock`` on ``FILE.lock`` (holder's pid inside), refused if taken."""

    def __init__(self, out):
        self.out, self.path, self.fd = out, _sibling(out, ".lock"), None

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


class _Sink:
    """The results file and its timing sidecar, appended batch by batch.

    A new file is written as ``FILE.partial`` (its header first) and moved
    over ``FILE`` at the first batch of records, or when a run with nothing to
    write ends; a resumed file is appended to in place.
    """

    def __init__(self, out, tpath, header_line):
        self.targets = (tpath, out)
        self.staged = header_line is not None
        if self.staged:
            self.paths = (_sibling(tpath, ".partial"), _sibling(out, ".partial"))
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


class _OrderedWriter:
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

        Without ``force`` only if ``_COMMIT_SECONDS`` passed since the last
        commit or the file is not yet published: fsync costs milliseconds on
        some disks, and a kill loses at most that much work (resume redoes it).
        Ctrl-C is held off meanwhile, so a batch is written once, whole.
        """
        now = time.monotonic()
        if not force and not self.sink.staged and now - self.last < _COMMIT_SECONDS:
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


# --- execution -------------------------------------------------------------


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
        for index, seed, rng in _draws(self.master_seed, self.next, stop):
            params_json, error_tail = _draw(self.spec, rng)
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
