"""Monte Carlo runner: seeds, byte-identical files, failures, crashes, resume,
integrity (header, lock, interrupts, orphans, timeouts, durable timings, staged
overwrite, spec loading), CLI, Dask.

The toy specs below live in this module so that subprocesses (the kill,
interrupt and lock tests) and Dask workers can import them as
``test_montecarlo:NAME`` with this folder on ``PYTHONPATH``. Tests that need
another process to reach a given point wait for a file it writes (polled),
never for a fixed time.
"""

import importlib
import inspect
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from teleop_drake.cli import main
from teleop_drake.montecarlo import (
    FORMAT,
    MonteCarloSpec,
    OutputLockedError,
    _Progress,
    load_spec,
    read_header,
    read_records,
    run_monte_carlo,
    sample_seed,
    spec_fingerprint,
    timing_path,
)

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


@dataclass
class ToySpec:
    """A cheap spec: ``u ~ U(0, 1)``; ``evaluate`` fails or crashes for small ``u``."""

    fail_below: float = 0.0  # evaluate raises ValueError when u < fail_below
    crash_below: float = 0.0  # evaluate calls os._exit(7) when u < crash_below
    sample_fail_below: float = 0.0  # sample raises RuntimeError when its v < this
    sleep: float = 0.0  # s spent in evaluate
    hang_below: float = 0.0  # evaluate never returns when u < hang_below

    def sample(self, rng):
        u, v = rng.uniform(size=2)
        if v < self.sample_fail_below:
            raise RuntimeError(f"draw v = {v:.3f} rejected")
        return {"u": float(u), "n": int(rng.integers(0, 100))}

    def evaluate(self, params):
        if self.sleep:
            time.sleep(self.sleep)
        u = params["u"]
        while u < self.hang_below:
            time.sleep(3600)
        if u < self.crash_below:
            os._exit(7)
        if u < self.fail_below:
            raise ValueError(f"u = {u:.3f} is below {self.fail_below}")
        params["u"] = -1.0  # mutating the argument must not change the record
        # numpy types on purpose: the runner must turn them into JSON
        return {
            "square": np.float64(u * u),
            "pair": np.arange(2) * u,
            "big": np.bool_(u > 0.5),
        }


SLEEPY = ToySpec(sleep=0.04, fail_below=0.2)


@dataclass
class GateSpec:
    """Every ``evaluate`` announces itself (``gate/started-PID``) and then waits
    until ``gate/open`` exists: a test can act while workers are inside
    ``evaluate``."""

    gate: str = ""  # folder of the handshake files

    def sample(self, rng):
        return {"u": float(rng.uniform())}

    def evaluate(self, params):
        folder = Path(self.gate)
        (folder / f"started-{os.getpid()}").touch()
        deadline = time.monotonic() + 120
        while not (folder / "open").exists():
            if time.monotonic() > deadline:
                raise TimeoutError("the test never opened the gate")
            time.sleep(0.01)
        return {"square": params["u"] ** 2}


GATED = GateSpec(gate=os.environ.get("TELEOP_DRAKE_TEST_GATE", ""))

_INTERRUPTED = []  # the u of the sample InterruptOnceSpec interrupted


class _InterruptsWhenConverted:
    """Converting this to a float delivers SIGINT to this process, mid-conversion."""

    def __float__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10_000):  # the Python handler runs here, between bytecodes
            pass
        return 0.0


@dataclass
class InterruptOnceSpec(ToySpec):
    """The first sample with ``u > interrupt_above`` gets Ctrl-C inside pybind11's
    argument conversion, which turns the ``KeyboardInterrupt`` into a ``TypeError``."""

    interrupt_above: float = 0.5

    def evaluate(self, params):
        if params["u"] > self.interrupt_above and not _INTERRUPTED:
            from pydrake.math import sqrt

            _INTERRUPTED.append(params["u"])
            sqrt(_InterruptsWhenConverted())
        return super().evaluate(params)


def make_toy_spec() -> ToySpec:
    """A factory: annotated, so load_spec may call it."""
    return ToySpec(fail_below=0.5)


def make_no_spec() -> ToySpec:
    """A factory that breaks its promise."""
    return 3


_CALLED = []


def unannotated_factory():
    """load_spec must not call this: nothing says it returns a spec."""
    _CALLED.append(True)
    return ToySpec()


@dataclass
class CountingSpec(ToySpec):
    """Remembers the parameters it evaluated (meaningful in-process only)."""

    def __post_init__(self):
        self.seen = []

    def evaluate(self, params):
        self.seen.append(params["u"])
        return super().evaluate(params)


@pytest.fixture(autouse=True)
def _restore_cli_environment(monkeypatch):
    """``teleop-drake montecarlo`` sets these if unset and puts the current
    directory on ``sys.path``; undo that after each test."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(var, os.environ.get(var, "1"))
    monkeypatch.setattr(sys, "path", list(sys.path))


def run(spec, n, out, **kw):
    kw.setdefault("seed", 7)
    kw.setdefault("quiet", True)
    return run_monte_carlo(spec, n, out=out, **kw)


# --- seeds -----------------------------------------------------------------


def test_sample_seed_is_spawn_child_and_independent_of_n():
    for n in (5, 12):
        children = np.random.SeedSequence(42).spawn(n)
        for i, child in enumerate(children):
            assert sample_seed(42, i) == int(child.generate_state(1, np.uint64)[0])
    seeds = [sample_seed(42, i) for i in range(1000)]
    assert len(set(seeds)) == 1000, "per-sample seeds must differ"
    assert sample_seed(43, 0) != sample_seed(42, 0)


# --- determinism -------------------------------------------------------------


def test_identical_bytes_for_any_worker_count(tmp_path):
    spec = ToySpec(fail_below=0.25, sample_fail_below=0.1)
    paths = []
    for workers in (1, 2, 3):
        path = tmp_path / f"w{workers}.jsonl"
        summary = run(spec, 30, path, workers=workers)
        assert summary.n_samples == 30 and summary.n_ok + summary.n_failed == 30
        paths.append(path)
    first = paths[0].read_bytes()
    assert all(p.read_bytes() == first for p in paths[1:]), (
        "worker count changed the file"
    )
    records = read_records(paths[0])
    assert [r["index"] for r in records] == list(range(30)), (
        "lines must be in index order"
    )
    assert [r["seed"] for r in records] == [sample_seed(7, i) for i in range(30)]
    # Replay from the file alone: the recorded seed redraws the recorded params.
    for r in records:
        if r["params"] is not None:
            assert r["params"] == ToySpec().sample(np.random.default_rng(r["seed"]))
    assert run(spec, 30, tmp_path / "s8.jsonl", seed=8).path.read_bytes() != first


def test_timings_go_to_the_sidecar_in_index_order(tmp_path):
    out = tmp_path / "t.jsonl"
    run(ToySpec(), 10, out, workers=2)
    assert "seconds" not in out.read_text()
    timings = [json.loads(line) for line in timing_path(out).read_text().splitlines()]
    assert [t["index"] for t in timings] == list(range(10))
    assert all(t["seconds"] >= 0 for t in timings)


def test_results_are_normalised_to_json(tmp_path):
    out = tmp_path / "n.jsonl"
    run(ToySpec(), 3, out, workers=1)
    for r in read_records(out):
        u = r["params"]["u"]  # the recorded params are not the mutated ones
        assert 0 <= u < 1
        assert r["result"] == {"square": u * u, "pair": [0.0, u], "big": u > 0.5}


# --- failures --------------------------------------------------------------


def test_failures_are_recorded_and_the_run_continues(tmp_path):
    spec = ToySpec(fail_below=0.3, sample_fail_below=0.15)
    out = tmp_path / "f.jsonl"
    summary = run(spec, 40, out, workers=2)
    records = read_records(out)
    assert len(records) == 40
    evaluate_failed = [
        r["index"]
        for r in records
        if r["params"] is not None and r["params"]["u"] < 0.3
    ]
    sample_failed = [r["index"] for r in records if r["params"] is None]
    assert evaluate_failed and sample_failed, (
        "seed 7 should exercise both failure kinds"
    )
    assert summary.failed_indices == tuple(sorted(evaluate_failed + sample_failed))
    assert summary.n_failed == len(summary.failed_indices)
    for r in records:
        if r["index"] in evaluate_failed:
            err = r["error"]
            assert err["type"] == "ValueError" and "is below 0.3" in err["message"]
            assert (
                "in evaluate" in err["traceback"]
                and "raise ValueError" in err["traceback"]
            )
            assert "result" not in r
        elif r["index"] in sample_failed:
            assert (
                r["error"]["type"] == "RuntimeError"
                and "rejected" in r["error"]["message"]
            )
        else:
            assert "error" not in r and r["result"]["square"] == r["params"]["u"] ** 2


def test_worker_crash_is_recorded_for_that_sample_only(tmp_path):
    spec = ToySpec(crash_below=0.2)
    out2, out3 = tmp_path / "c2.jsonl", tmp_path / "c3.jsonl"
    summary = run(spec, 16, out2, workers=2)
    run(spec, 16, out3, workers=3)
    assert out2.read_bytes() == out3.read_bytes()
    records = read_records(out2)
    crashed = [r["index"] for r in records if r["params"]["u"] < 0.2]
    assert crashed, "seed 7 should crash some samples"
    assert summary.failed_indices == tuple(crashed)
    for r in records:
        if r["index"] in crashed:
            assert r["error"]["type"] == "WorkerCrash"
        else:  # samples in flight when the pool broke were re-run, not lost
            assert r["result"]["square"] == r["params"]["u"] ** 2
    seconds = [
        json.loads(line)["seconds"]
        for line in timing_path(out2).read_text().splitlines()
    ]
    assert all(np.isnan(seconds[i]) for i in crashed)


def test_a_worker_that_died_idle_is_replaced_without_blame(tmp_path, monkeypatch):
    """A worker killed before its first batch (say by the OOM killer) costs a
    restart; no sample is blamed and the file is the same."""
    import teleop_drake.montecarlo_workers as workers

    start, killed = workers._WorkerPool._start, []

    def start_and_kill_one(self, slot):
        worker = start(self, slot)
        if not killed:
            killed.append(worker.process.pid)
            worker.process.kill()
            worker.process.join()
        return worker

    monkeypatch.setattr(workers._WorkerPool, "_start", start_and_kill_one)
    summary = run(ToySpec(), 30, tmp_path / "idle.jsonl", workers=2)
    assert killed and summary.n_failed == 0
    assert (
        summary.path.read_bytes()
        == run(ToySpec(), 30, tmp_path / "ref.jsonl", workers=1).path.read_bytes()
    )


# --- resume ----------------------------------------------------------------


def test_resume_after_kill_gives_identical_bytes(tmp_path):
    """Kill a CLI run mid-way (SIGKILL to its process group), resume, compare."""
    reference = tmp_path / "ref.jsonl"
    run(SLEEPY, 40, reference, seed=3, workers=2)
    out = tmp_path / "killed.jsonl"
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")]
        ),
    )
    cmd = [
        sys.executable,
        "-m",
        "teleop_drake",
        "montecarlo",
        "test_montecarlo:SLEEPY",
        "--samples",
        "40",
        "--seed",
        "3",
        "--workers",
        "2",
        "--out",
        str(out),
        "--quiet",
    ]
    proc = subprocess.Popen(
        cmd,
        env=env,
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 8:
                break
            time.sleep(0.005)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the run and its pool workers
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL, f"run was not killed: {err.decode()}"
    n_done = out.read_bytes().count(b"\n")
    assert 8 <= n_done < 40, "the kill must land mid-run"
    assert (
        main(
            [
                "montecarlo",
                "test_montecarlo:SLEEPY",
                "--samples",
                "40",
                "--seed",
                "3",
                "--workers",
                "2",
                "--out",
                str(out),
                "--resume",
                "--quiet",
            ]
        )
        == 0
    )
    assert out.read_bytes() == reference.read_bytes()
    indices = [
        json.loads(line)["index"] for line in timing_path(out).read_text().splitlines()
    ]
    assert indices == list(range(40))


def test_resume_discards_a_truncated_last_line(tmp_path):
    reference = tmp_path / "ref.jsonl"
    run(ToySpec(fail_below=0.3), 12, reference, workers=2)
    lines = reference.read_bytes().splitlines(keepends=True)
    out = tmp_path / "cut.jsonl"
    # lines[0] is the header, lines[1:6] samples 0-4, lines[6] sample 5
    for cut in (1, len(lines[6]) // 2, len(lines[6]) - 1):  # always without its newline
        out.write_bytes(b"".join(lines[:6]) + lines[6][:cut])
        summary = run(ToySpec(fail_below=0.3), 12, out, workers=2, resume=True)
        assert summary.n_resumed == 5
        assert out.read_bytes() == reference.read_bytes()


def test_resume_skips_recorded_samples_including_failures(tmp_path):
    out = tmp_path / "r.jsonl"
    first = run(CountingSpec(fail_below=0.3), 6, out, workers=1)
    assert first.n_failed > 0, "seed 7 should fail some of the first 6"
    spec = CountingSpec(fail_below=0.3)
    summary = run(spec, 15, out, workers=1, resume=True)
    records = read_records(out)
    assert spec.seen == [r["params"]["u"] for r in records[6:]], (
        "only samples 6-14 re-run"
    )
    assert summary.n_resumed == 6 and summary.n_samples == 15
    assert summary.n_failed == sum("error" in r for r in records)
    # (The spec is part of the file's identity: the tracebacks show its code.)
    assert (
        out.read_bytes()
        == run(
            CountingSpec(fail_below=0.3), 15, tmp_path / "full.jsonl", workers=2
        ).path.read_bytes()
    )
    again = run(CountingSpec(fail_below=0.3), 15, out, workers=2, resume=True)
    assert again.n_resumed == 15


def test_resume_refuses_foreign_or_corrupt_files(tmp_path):
    out = tmp_path / "x.jsonl"
    run(ToySpec(), 6, out, workers=1)
    before = out.read_bytes()
    with pytest.raises(FileExistsError, match="--resume"):
        run(ToySpec(), 6, out)
    with pytest.raises(ValueError, match="seed"):
        run(ToySpec(), 6, out, seed=8, resume=True)
    with pytest.raises(ValueError, match="more than"):
        run(ToySpec(), 5, out, resume=True)
    with pytest.raises(ValueError, match="spec"):
        run(ToySpec(sample_fail_below=0.5), 6, out, resume=True)
    assert out.read_bytes() == before, "a refused resume must not touch the file"
    lines = before.splitlines(keepends=True)
    out.write_bytes(lines[0] + b"{not json\n" + b"".join(lines[2:]))
    with pytest.raises(ValueError, match="x.jsonl:2"):
        run(ToySpec(), 6, out, resume=True)
    assert run(ToySpec(), 6, out, overwrite=True).path.read_bytes() == before


def test_bad_arguments_are_rejected(tmp_path):
    out = tmp_path / "b.jsonl"
    for kw in ({"workers": 0}, {"seed": -1}, {"seed": 1.5}):
        with pytest.raises(ValueError):
            run(ToySpec(), 3, out, **kw)
    with pytest.raises(ValueError, match="n_samples"):
        run(ToySpec(), -1, out)
    with pytest.raises(TypeError):
        run(object(), 3, out)


# --- integrity: one test per reproducer of issue 14 ---------------------------


def _wait_for(condition, what, timeout=60.0):
    """Poll ``condition`` (a file handshake) until true; generous for a loaded 2-core box."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


def _alive(pid):
    """Whether process ``pid`` exists and is not a zombie (Linux ``/proc``)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def _started(gate):
    return sorted(int(p.name.split("-")[1]) for p in gate.glob("started-*"))


def _n_lines(path):
    return path.read_bytes().count(b"\n") if path.exists() else 0


@pytest.fixture
def cli():
    """Start ``python -m teleop_drake montecarlo test_montecarlo:SPEC ...`` in its
    own session; every process group started is killed at the end."""
    procs = []

    def start(spec, out, *args, gate=None):
        env = dict(
            os.environ,
            TELEOP_DRAKE_TEST_GATE=str(gate or ""),
            PYTHONPATH=os.pathsep.join(
                [str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")]
            ),
        )
        cmd = [
            sys.executable,
            "-m",
            "teleop_drake",
            "montecarlo",
            f"test_montecarlo:{spec}",
            "--out",
            str(out),
            "--quiet",
            *args,
        ]
        proc = subprocess.Popen(
            cmd,
            env=env,
            cwd=out.parent,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)


def test_header_fingerprints_the_spec_and_resume_refuses_another(tmp_path, capsys):
    """Reproducer 1: the eigenvalue and simulation studies (one class, another
    ``verdict``) must not share a file."""
    from teleop_drake.montecarlo_examples import (
        HAPTIC_WALL_EIGENVALUE,
        HAPTIC_WALL_SIMULATION,
    )

    out = tmp_path / "f.jsonl"
    run(HAPTIC_WALL_EIGENVALUE, 50, out, seed=1, workers=1)
    header = read_header(out)
    assert header["format"] == FORMAT and header["seed"] == 1
    assert header["spec"] == spec_fingerprint(HAPTIC_WALL_EIGENVALUE)
    assert header["spec"]["name"] == "teleop_drake.montecarlo_examples.HapticWallSpec"
    assert header["spec"]["config"]["verdict"] == "eigenvalue"
    assert set(header["spec"]["code"]) == {
        "class",
        "sample",
        "evaluate",
        "evaluate_batch",
    }
    assert header["spec"]["package"].startswith("teleop-drake ")
    before = out.read_bytes()
    with pytest.raises(
        ValueError, match="verdict: 'eigenvalue' in the file, 'simulation' now"
    ):
        run(HAPTIC_WALL_SIMULATION, 100, out, seed=1, resume=True)
    argv = [
        "montecarlo",
        "teleop_drake.montecarlo_examples:HAPTIC_WALL_SIMULATION",
        "--samples",
        "100",
        "--seed",
        "1",
        "--out",
        str(out),
        "--resume",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another spec" in err
    assert out.read_bytes() == before, "a refused resume must not touch the file"
    # The same class and configuration with other evaluate code is another spec too.
    edited = type(
        "ToySpec", (ToySpec,), {"evaluate": lambda self, params: {"u": params["u"]}}
    )
    edited.__module__ = ToySpec.__module__
    toy = tmp_path / "toy.jsonl"
    run(ToySpec(), 4, toy)
    with pytest.raises(ValueError, match=r"code \(.*evaluate"):
        run(edited(), 8, toy, resume=True)
    # A file without a header (format 1) cannot be checked, so it is not resumed.
    old = tmp_path / "old.jsonl"
    old.write_bytes(b"".join(toy.read_bytes().splitlines(keepends=True)[1:]))
    with pytest.raises(ValueError, match="no header"):
        run(ToySpec(), 8, old, resume=True)


def test_a_concurrent_run_on_the_same_file_is_refused(tmp_path, capsys, cli):
    """Reproducer 2: a run and a concurrent --resume used to interleave 897 lines."""
    gate = tmp_path / "gate"
    gate.mkdir()
    out = tmp_path / "locked.jsonl"
    proc = cli(
        "GATED", out, "--samples", "6", "--seed", "2", "--workers", "2", gate=gate
    )
    _wait_for(lambda: _started(gate), "a worker inside evaluate")
    spec = GateSpec(gate=str(gate))
    with pytest.raises(OutputLockedError, match=f"pid {proc.pid}"):
        run(spec, 6, out, seed=2, resume=True)
    assert (
        main(
            [
                "montecarlo",
                "test_montecarlo:GATED",
                "--samples",
                "6",
                "--seed",
                "2",
                "--out",
                str(out),
                "--resume",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "being written by another run" in err
    (gate / "open").touch()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()
    assert not (tmp_path / "locked.jsonl.lock").exists(), "the lock file is removed"
    reference = run(spec, 6, tmp_path / "ref.jsonl", seed=2, workers=1)
    assert out.read_bytes() == reference.path.read_bytes()


@pytest.fixture(scope="module")
def sleepy_reference(tmp_path_factory):
    """The bytes of an uninterrupted 80-sample SLEEPY run (seed 4, 2 workers)."""
    path = tmp_path_factory.mktemp("sleepy") / "ref.jsonl"
    return run(SLEEPY, 80, path, seed=4, workers=2).path.read_bytes()


@pytest.mark.parametrize(
    "phase", ["workers inside evaluate", "results flowing", "results flowing, again"]
)
def test_ctrl_c_with_two_workers_exits_cleanly_and_resumes(
    tmp_path, cli, phase, request
):
    """Reproducer 3: Ctrl-C (SIGINT to the whole process group, as a terminal
    sends it) with two workers deadlocked in ~6 % of tries."""
    gate = tmp_path / "gate"
    gate.mkdir()
    out = tmp_path / "int.jsonl"
    if phase == "workers inside evaluate":
        spec, name, n = GateSpec(gate=str(gate)), "GATED", 8
        proc = cli(
            name, out, "--samples", str(n), "--seed", "4", "--workers", "2", gate=gate
        )
        _wait_for(lambda: len(_started(gate)) == 2, "both workers inside evaluate")
    else:
        # 80 samples of 40 ms on 2 workers: ≥ 1.6 s of work, records committed
        # every 0.5 s, so the interrupt lands mid-run even on a fast machine.
        spec, name, n = SLEEPY, "SLEEPY", 80
        proc = cli(name, out, "--samples", str(n), "--seed", "4", "--workers", "2")
        _wait_for(lambda: _n_lines(out) >= 5 or proc.poll() is not None, "4 records")
    assert proc.poll() is None, "the run ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert "interrupted" in err.decode() and "Traceback" not in err.decode()
    assert not [pid for pid in _started(gate) if _alive(pid)], (
        "workers outlived the run"
    )
    (gate / "open").touch()
    if name == "GATED":
        env_spec = GateSpec(gate=str(gate))
        reference = run(env_spec, n, tmp_path / "ref.jsonl", seed=4, workers=2)
        reference = reference.path.read_bytes()
    else:
        env_spec, reference = spec, request.getfixturevalue("sleepy_reference")
    run(env_spec, n, out, seed=4, workers=2, resume=True)
    assert out.read_bytes() == reference


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(tmp_path, cli, sig):
    """Reproducer 4: a killed run used to leave its workers running (≈ 130 MB each)."""
    gate = tmp_path / "gate"
    gate.mkdir()
    proc = cli(
        "GATED",
        tmp_path / "orphans.jsonl",
        "--samples",
        "8",
        "--seed",
        "0",
        "--workers",
        "2",
        gate=gate,
    )
    _wait_for(lambda: len(_started(gate)) == 2, "both workers inside evaluate")
    workers = _started(gate)
    assert all(_alive(pid) for pid in workers)
    os.kill(proc.pid, sig)  # the parent only, not its process group
    proc.communicate(timeout=60)
    assert proc.returncode == -sig
    _wait_for(lambda: not any(_alive(pid) for pid in workers), "the workers to die", 30)


def test_an_interrupt_swallowed_by_pybind11_is_not_recorded(tmp_path):
    """Reproducer 5: with workers=1, Ctrl-C inside pybind11 argument conversion
    was recorded as a TypeError failure (kept by resume) and the run went on."""
    _INTERRUPTED.clear()
    spec = InterruptOnceSpec()
    out = tmp_path / "i.jsonl"
    with pytest.raises(KeyboardInterrupt):
        run(spec, 10, out, workers=1)
    assert _INTERRUPTED, "seed 7 should reach a sample with u > 0.5"
    records = read_records(out) if out.exists() else []
    assert len(records) < 10 and not any("error" in r for r in records)
    run(spec, 10, out, workers=1, resume=True)
    reference = run(spec, 10, tmp_path / "ref.jsonl", workers=2)
    assert reference.n_failed == 0 and out.read_bytes() == reference.path.read_bytes()


@pytest.mark.parametrize(
    "workers", [2, 1]
)  # 1: a single worker process, not in-process
def test_a_sample_over_the_timeout_is_recorded_and_the_run_goes_on(tmp_path, workers):
    """Reproducer 6: an evaluate that never returned stalled the whole study."""
    spec = ToySpec(hang_below=0.1)
    out = tmp_path / "t.jsonl"
    # 1 s: toy samples take microseconds, so only the hanging ones can reach it.
    # 8 samples: seed 7 draws u < 0.1 at 3, 5 and 6 (each costs the 1 s timeout),
    # with samples before, between and after them.
    summary = run(spec, 8, out, workers=workers, timeout=1.0)
    records = read_records(out)
    hung = [r["index"] for r in records if r["params"]["u"] < 0.1]
    assert hung == [3, 5, 6], "seed 7 should draw u < 0.1 at 3, 5 and 6"
    assert summary.failed_indices == tuple(hung)
    seconds = [
        json.loads(line)["seconds"]
        for line in timing_path(out).read_text().splitlines()
    ]
    for r in records:
        if r["index"] in hung:
            assert r["error"]["type"] == "Timeout"
            assert r["error"]["message"] == "timeout after 1 s"
            assert seconds[r["index"]] >= 1.0
        else:  # the samples batched with a hanging one were re-run, not lost
            assert r["result"]["square"] == r["params"]["u"] ** 2


def test_bad_timeouts_are_rejected(tmp_path):
    for bad in (0, -1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(ValueError, match="timeout"):
            run(ToySpec(), 3, tmp_path / "b.jsonl", timeout=bad)
    with pytest.raises(ValueError, match="Dask"):
        run(
            ToySpec(),
            3,
            tmp_path / "b.jsonl",
            timeout=1.0,
            scheduler="tcp://127.0.0.1:1",
        )


_DIE_AT_FSYNC = """
import os, sys
import teleop_drake.montecarlo as mc
from test_montecarlo import ToySpec
real, calls = os.fsync, [0]
def fsync(fd):
    real(fd)
    calls[0] += 1
    if calls[0] == int(sys.argv[2]):
        os._exit(9)
os.fsync = fsync
mc.run_monte_carlo(ToySpec(fail_below=0.3), 30, seed=7, out=sys.argv[1], workers=1, quiet=True)
"""


@pytest.mark.parametrize("kill_at", [2, 4, 5])
def test_every_record_keeps_its_timing_whatever_write_the_kill_follows(
    tmp_path, kill_at
):
    """Reproducer 7: a kill between the result write and the timing write lost
    that sample's timing for good. The run is killed right after its
    ``kill_at``-th fsync (records and timings of a batch, the folder)."""
    out = tmp_path / "k.jsonl"
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")]
        ),
    )
    proc = subprocess.run(
        [sys.executable, "-c", _DIE_AT_FSYNC, str(out), str(kill_at)],
        env=env,
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 9, proc.stderr.decode()
    run(ToySpec(fail_below=0.3), 30, out, workers=1, resume=True)
    assert (
        out.read_bytes()
        == run(
            ToySpec(fail_below=0.3), 30, tmp_path / "ref.jsonl", workers=1
        ).path.read_bytes()
    )
    indices = [
        json.loads(line)["index"] for line in timing_path(out).read_text().splitlines()
    ]
    assert indices == list(range(30))


def test_load_spec_calls_only_specs_classes_and_declared_factories(capsys):
    """Reproducer 8: ``sys:exit`` exited 0 silently and ``os:abort`` aborted."""
    for ref in (
        "sys:exit",
        "os:abort",
        "os:getcwd",
        "test_montecarlo:unannotated_factory",
    ):
        with pytest.raises(TypeError, match="not a spec"):
            load_spec(ref)
    assert not _CALLED, "an unannotated function must not be called"
    assert load_spec("test_montecarlo:make_toy_spec") == ToySpec(fail_below=0.5)
    assert load_spec("test_montecarlo:ToySpec") == ToySpec()
    with pytest.raises(TypeError, match=r"make_no_spec\(\) returned a int"):
        load_spec("test_montecarlo:make_no_spec")
    assert (
        main(
            [
                "montecarlo",
                "sys:exit",
                "--samples",
                "1",
                "--seed",
                "0",
                "--out",
                "unused.jsonl",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a spec" in err


@dataclass
class InterruptAtFirstDrawSpec(ToySpec):
    """Ctrl-C before any sample finishes (as at the first draw)."""

    def sample(self, rng):
        raise KeyboardInterrupt


def test_overwrite_keeps_the_old_file_until_the_first_record(tmp_path):
    """Reproducer 9: --overwrite truncated first, so an unreachable scheduler
    destroyed the old results."""
    out = tmp_path / "o.jsonl"
    run(ToySpec(), 5, out)
    old, old_timing = out.read_bytes(), timing_path(out).read_bytes()
    with pytest.raises(KeyboardInterrupt):
        run(InterruptAtFirstDrawSpec(), 5, out, overwrite=True, workers=2)
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    with (
        dask.config.set({"distributed.comm.timeouts.connect": "0.3s"}),
        pytest.raises(OSError, match="connect"),
    ):
        run(
            ToySpec(fail_below=0.5),
            5,
            out,
            overwrite=True,
            scheduler="tcp://127.0.0.1:1",
        )
    assert out.read_bytes() == old and timing_path(out).read_bytes() == old_timing
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "o.jsonl",
        "o.jsonl.timing.jsonl",
    ]
    new = run(ToySpec(fail_below=0.5), 5, out, overwrite=True)
    assert new.n_failed > 0 and read_header(out)["spec"]["config"]["fail_below"] == 0.5


_CWD_SPEC = """
from dataclasses import dataclass


@dataclass
class Study:
    scale: float = 2.0

    def sample(self, rng):
        return {"x": float(rng.uniform())}

    def evaluate(self, params):
        return {"y": self.scale * params["x"]}


STUDY = Study()
"""


def test_the_console_script_imports_a_spec_from_the_current_directory(tmp_path):
    """Reproducer 10: ``teleop-drake montecarlo myspec:STUDY`` failed to import
    ``myspec.py`` from the current directory, while ``python -m teleop_drake`` could."""
    script = Path(sys.executable).with_name("teleop-drake")
    if not script.exists():
        pytest.skip(
            "the teleop-drake console script is not installed in this environment"
        )
    (tmp_path / "myspec.py").write_text(_CWD_SPEC)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    for name, launcher in (
        ("script", [str(script)]),
        ("module", [sys.executable, "-m", "teleop_drake"]),
    ):
        proc = subprocess.run(
            [
                *launcher,
                "montecarlo",
                "myspec:STUDY",
                "--samples",
                "6",
                "--seed",
                "3",
                "--workers",
                "1",
                "--out",
                f"{name}.jsonl",
            ],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            timeout=120,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr.decode()
    assert (tmp_path / "script.jsonl").read_bytes() == (
        tmp_path / "module.jsonl"
    ).read_bytes()
    assert len(read_records(tmp_path / "script.jsonl")) == 6


# --- vectorised seeding and batched verdicts -----------------------------------


@pytest.mark.parametrize("master", [0, 1, 7, 2**32 + 1, 2**70 + 5])
def test_vectorised_seeds_and_generators_are_numpys(master):
    from teleop_drake.montecarlo_seeds import generator_states, sample_seeds

    seeds = sample_seeds(master, 3, 403).tolist()
    assert seeds == [sample_seed(master, i) for i in range(3, 403)]
    for seed, state in zip(seeds, generator_states(seeds), strict=True):
        assert state == np.random.PCG64(seed).state
    # A seed below 2**32 has one entropy word: left to numpy (None).
    assert generator_states([2**32 - 1, 2**32]) == [None, np.random.PCG64(2**32).state]
    with pytest.raises(ValueError, match="start"):
        sample_seeds(master, 5, 4)


@dataclass
class BatchedToySpec(ToySpec):
    """ToySpec with an evaluate_batch that fails as a whole for small u."""

    batch_fail_below: float = 0.0

    def evaluate_batch(self, params_list):
        if any(p["u"] < self.batch_fail_below for p in params_list):
            raise RuntimeError("one bad sample spoils the vectorised call")
        return [self.evaluate(p) for p in params_list]


@pytest.mark.parametrize("workers", [1, 2])
def test_batched_records_equal_per_sample_records(tmp_path, workers):
    """evaluate_batch is used for batches; a batch that raises or crashes is
    re-run sample by sample, so errors and crashes land on their own samples."""
    plain = read_records(
        run(
            ToySpec(fail_below=0.3, crash_below=0.05 * (workers > 1)),
            40,
            tmp_path / "plain.jsonl",
            workers=workers,
        ).path
    )
    batched = BatchedToySpec(
        fail_below=0.3, crash_below=0.05 * (workers > 1), batch_fail_below=0.1
    )
    records = read_records(
        run(batched, 40, tmp_path / "batched.jsonl", workers=workers).path
    )
    assert any(r["params"]["u"] < 0.1 for r in records), (
        "seed 7 should spoil some batches"
    )
    strip = [{k: v for k, v in r.items() if k != "error"} for r in records]
    assert strip == [{k: v for k, v in r.items() if k != "error"} for r in plain]
    assert [r.get("error", {}).get("type") for r in records] == [
        r.get("error", {}).get("type") for r in plain
    ]


def test_closed_form_zoh_matches_cont2discrete():
    from scipy.signal import cont2discrete

    from teleop_drake.montecarlo_examples import haptic_wall_closed_loop

    rng = np.random.default_rng(1)
    for _ in range(100):
        m, b, T = (
            rng.uniform(0.2, 2),
            rng.choice([0.0, rng.uniform(0, 4)]),
            rng.uniform(1e-4, 3),
        )
        a = np.array([[0.0, 1.0], [0.0, -b / m]])
        ad, bd, *_ = cont2discrete(
            (a, np.array([[0.0], [1 / m]]), np.eye(2), np.zeros((2, 1))),
            T,
            method="zoh",
        )
        # K = 0, B = T: column 1 of A_cl is A_d's (column 0 is [1, 0] in
        # both), column 2 is B_d (B/T = 1 exactly).
        a_cl = haptic_wall_closed_loop(m, b, 0.0, T, T)
        assert ad[0, 0] == 1.0 and ad[1, 0] == 0.0
        # scipy's expm (Pade, scaling and squaring) is good to ~1e-12 relative
        # up to |b T / m| = 60 (measured 7e-13); the closed form to a few ulp.
        np.testing.assert_allclose(a_cl[:2, 1], ad[:, 1], rtol=5e-12, atol=0)
        np.testing.assert_allclose(a_cl[:2, 2], bd[:, 0], rtol=5e-12, atol=0)


def test_batched_eigenvalue_verdict_is_the_per_sample_verdict_bit_for_bit():
    from teleop_drake.montecarlo_examples import HAPTIC_WALL, HAPTIC_WALL_EIGENVALUE

    rng = np.random.default_rng(5)
    params = [
        HAPTIC_WALL_EIGENVALUE.sample(rng) for _ in range(999)
    ]  # not a SIMD multiple
    assert HAPTIC_WALL_EIGENVALUE.evaluate_batch(params) == [
        HAPTIC_WALL_EIGENVALUE.evaluate(p) for p in params
    ]
    assert HAPTIC_WALL.evaluate_batch(params[:2]) == [
        HAPTIC_WALL.evaluate(p) for p in params[:2]
    ]


# --- loading, progress, CLI ------------------------------------------------


def test_load_spec():
    from teleop_drake.montecarlo_examples import HAPTIC_WALL, HapticWallSpec

    assert load_spec("teleop_drake.montecarlo_examples:HAPTIC_WALL") is HAPTIC_WALL
    assert isinstance(HAPTIC_WALL, MonteCarloSpec) and isinstance(
        ToySpec(), MonteCarloSpec
    )
    assert (
        load_spec("teleop_drake.montecarlo_examples:HapticWallSpec") == HapticWallSpec()
    )
    with pytest.raises(ValueError, match="module:name"):
        load_spec("teleop_drake.montecarlo_examples")
    with pytest.raises(TypeError, match="not a spec"):
        load_spec("teleop_drake.montecarlo:timing_path.__doc__")


def test_progress_bar_text_and_tty_only(tmp_path, capfd):
    stream = io.StringIO()
    bar = _Progress(total=4, done=1, failed=0, enabled=True, stream=stream)
    for ok in (True, False, True):
        bar.update(ok)
    bar.close()
    text = stream.getvalue()
    assert text.startswith("\rmontecarlo 1/4") and text.endswith("\n")
    assert "4/4 [########################] 100%  failed 1" in text
    run(
        ToySpec(), 5, tmp_path / "p.jsonl", workers=2, quiet=False
    )  # stderr is no TTY here
    assert capfd.readouterr().err == ""


def test_cli_runs_and_resumes(tmp_path, capsys):
    out = tmp_path / "cli.jsonl"
    argv = [
        "montecarlo",
        "teleop_drake.montecarlo_examples:HAPTIC_WALL_EIGENVALUE",
        "--samples",
        "50",
        "--seed",
        "5",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    records = read_records(out)
    n_ok = sum("result" in r for r in records)
    assert f"montecarlo: {n_ok} ok, 0 failed of 50 samples (0 resumed)" in text
    assert f"results: {out}" in text
    assert main(argv + ["--resume", "--samples", "60"]) == 0
    assert "(50 resumed)" in capsys.readouterr().out
    assert len(read_records(out)) == 60
    assert main(argv) == 2  # exists, neither --resume nor --overwrite
    err = capsys.readouterr().err
    assert err.startswith("teleop-drake montecarlo: error: ") and "--overwrite" in err
    assert err.count("\n") == 1, "one line"
    assert (
        main(
            [
                "montecarlo",
                "no_such_module:X",
                "--samples",
                "1",
                "--seed",
                "0",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "cannot load SPEC" in capsys.readouterr().err


# --- the haptic wall example ----------------------------------------------


def test_haptic_wall_closed_loop_matches_closed_form():
    from teleop_drake.montecarlo_examples import haptic_wall_closed_loop

    m, K, B, T = 0.7, 2e4, 3.0, 1e-3
    # b = 0: A_d = [[1, T], [0, 1]], B_d = [T²/(2m), T/m] exactly.
    bd = np.array([T**2 / (2 * m), T / m])
    expected = np.zeros((3, 3))
    expected[:2, :2] = np.array([[1, T], [0, 1]]) - np.outer(bd, [K + B / T, 0])
    expected[:2, 2] = bd * B / T
    expected[2, 0] = 1
    # 1e-12: a closed form against scipy's matrix exponential of O(1) entries.
    np.testing.assert_allclose(
        haptic_wall_closed_loop(m, 0.0, K, B, T), expected, rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize(
    "mass, damping, stiffness",
    [(1.0, 1.0, 1e4), (0.5, 0.0, 2e4), (2.0, 2.0, 3e4), (1.0, 0.0, 1e3)],
)
def test_haptic_wall_stability_boundary(mass, damping, stiffness):
    """Boundary b + B = K T / 2 of the backward-difference wall.

    Gil, Avello, Rubio & Flórez, IEEE Trans. Control Syst. Technol. 12(4), 2004.
    """
    from scipy.optimize import brentq

    from teleop_drake.montecarlo_examples import haptic_wall_spectral_radius

    T = 1e-3

    def margin(B):
        return haptic_wall_spectral_radius(mass, damping, stiffness, B, T) - 1

    b_star = brentq(margin, -20.0, 40.0, xtol=1e-12)
    # The condition is first order in T; the next term is O(K T² / m) (≤ 0.04
    # here), measured ≤ 2.1 % of K T / 2 over these cases.
    assert abs(b_star - (stiffness * T / 2 - damping)) <= 0.03 * stiffness * T / 2
    assert margin(b_star + 1e-6) < 0 < margin(b_star - 1e-6), "verdict flips at ±1e-6"


@pytest.mark.parametrize("wall_damping", [8.0, 1.0])  # stable, unstable (ρ > 1)
def test_haptic_wall_simulation_matches_exact_recursion(wall_damping):
    from teleop_drake.montecarlo_examples import (
        haptic_wall_closed_loop,
        simulate_haptic_wall,
    )

    m, b, K, T = 1.0, 0.5, 2e4, 1e-3
    t, state = simulate_haptic_wall(m, b, K, wall_damping, T, 2.0, 0.1)
    assert t.shape == (2001,) and state.shape == (2, 2001)
    np.testing.assert_array_equal(
        t, np.arange(2001) * T
    )  # periodic logs stamp exactly k·T
    a_cl = haptic_wall_closed_loop(m, b, K, wall_damping, T)
    z = np.array([0.0, 0.1, 0.0])
    exact = np.empty((2, 2001))
    for k in range(2001):
        exact[:, k] = z[:2]
        z = a_cl @ z
    # Between samples the continuous part is the device alone (poles 0 and
    # -b/m) under a held force, so fixed-step RK3 with h = T errs by
    # O((b T / m)^4) ≈ 6e-14 per step; 1e-6 of the largest |state| leaves margin
    # for 2000 steps. One sample of extra delay (wrong wiring) would give O(1) errors.
    scale = np.abs(exact).max(axis=1, keepdims=True)
    assert np.all(np.abs(state - exact) <= 1e-6 * scale)


def test_haptic_wall_runs_are_identical_across_workers_and_verdicts_agree(tmp_path):
    from teleop_drake.montecarlo_examples import HAPTIC_WALL

    out1, out2 = tmp_path / "w1.jsonl", tmp_path / "w2.jsonl"
    summary = run(HAPTIC_WALL, 24, out1, seed=11, workers=1)
    run(HAPTIC_WALL, 24, out2, seed=11, workers=2)
    assert summary.n_failed == 0
    assert out1.read_bytes() == out2.read_bytes()
    records = read_records(out1)
    for r in records:
        p, res = r["params"], r["result"]
        assert 0.2 <= p["mass"] <= 2 and 0 <= p["device_damping"] <= 4
        assert 1e3 <= p["wall_stiffness"] <= 3e4 and -5 <= p["wall_damping"] <= 20
        assert res["agree"] == (res["stable_eigenvalue"] == res["stable_simulation"])
    stable = [r["result"]["stable_eigenvalue"] for r in records]
    assert 0 < sum(stable) < len(stable), "seed 11 should give both verdicts"
    # The two verdicts can differ only for marginal samples (ρ ≈ 1, which
    # barely grow in 2 s); this seed gives 24/24, and one mismatch is tolerated.
    assert sum(r["result"]["agree"] for r in records) >= 23


def test_haptic_wall_spec_validates():
    from teleop_drake.montecarlo_examples import HapticWallSpec

    rng = np.random.default_rng(0)
    for bad in (
        {"verdict": "vote"},
        {"mass_range": (0.0, 1.0)},
        {"window": 3.0},
        {"wall_stiffness_range": (3e4, 1e3)},
    ):
        with pytest.raises(ValueError):
            HapticWallSpec(**bad).sample(rng)
    only = HapticWallSpec(verdict="eigenvalue")
    assert set(only.evaluate(only.sample(rng))) == {
        "spectral_radius",
        "stable_eigenvalue",
    }


MODULES = [
    "teleop_drake.montecarlo",
    "teleop_drake.montecarlo_examples",
    "teleop_drake.montecarlo_seeds",
    "teleop_drake.montecarlo_spec",
    "teleop_drake.montecarlo_store",
]
UNIFORM = {"self", "args", "kwargs"}


def pytest_generate_tests(metafunc):
    # The names are listed at collection, not at import: the CLI subprocesses and
    # Dask workers import this module for its toy specs, and importing
    # montecarlo_examples there would cost each one the pydrake and scipy imports.
    if "qualname" in metafunc.fixturenames:
        metafunc.parametrize(
            "qualname",
            [f"{m}:{a}" for m in MODULES for a in importlib.import_module(m).__all__],
        )


def test_public_names_are_documented(qualname):
    """The same rule as tests/test_docstrings.py, for the Monte Carlo modules."""
    module, attr = qualname.split(":")
    assert importlib.import_module(module).__doc__
    obj = getattr(importlib.import_module(module), attr)
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20, f"{qualname} lacks a docstring"
    if inspect.isfunction(obj):
        missing = [
            p
            for p in inspect.signature(obj).parameters
            if p not in UNIFORM and p not in doc
        ]
        assert not missing, f"{qualname}: parameters {missing} are not described"


# --- Dask ------------------------------------------------------------------


def test_dask_local_cluster_gives_the_same_file(tmp_path):
    distributed = pytest.importorskip("distributed")

    spec = ToySpec(fail_below=0.3)
    local = run(spec, 20, tmp_path / "local.jsonl", workers=2).path.read_bytes()
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=50,
    ) as cluster:
        with distributed.Client(cluster) as client:
            summary = run(spec, 20, tmp_path / "client.jsonl", scheduler=client)
            assert summary.path.read_bytes() == local
        out = tmp_path / "address.jsonl"
        out.write_bytes(b"".join(local.splitlines(keepends=True)[:7]))
        run(spec, 20, out, scheduler=cluster.scheduler_address, resume=True)
        assert out.read_bytes() == local


@pytest.mark.slow  # ~8 s: Dask retries the crashing sample on 4 workers, twice
def test_dask_worker_crash_is_recorded_for_that_sample_only(tmp_path):
    distributed = pytest.importorskip("distributed")

    spec = ToySpec(crash_below=0.1)  # seed 3: only sample 4 crashes
    local = run(spec, 10, tmp_path / "local.jsonl", seed=3, workers=2)
    assert local.failed_indices == (4,)
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=50,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        summary = run(spec, 10, tmp_path / "dask.jsonl", seed=3, scheduler=client)
    assert summary.failed_indices == (4,)
    assert summary.path.read_bytes() == local.path.read_bytes()
