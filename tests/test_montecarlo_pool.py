"""The run-wide process pool: nested maps, item order, errors, crashes."""

import contextlib
import os
import signal
import time

import pytest

from teleop_drake.montecarlo_pool import (
    TaskPool,
    WorkerCrash,
    parallel_map,
    pool_log,
    pool_workers,
)


def square(x):
    return x * x


def where(x):
    return x, os.getpid()


def nested(n):
    """A top-level task that maps over its own trials, twice deep."""
    pool_log(f"nested {n}")
    inner = parallel_map(where, range(n))
    deeper = parallel_map(sum_of_squares, range(3))
    return [v for v, _ in inner], deeper, pool_workers()


def sum_of_squares(k):
    return sum(parallel_map(square, range(k + 2)))


def fails(x):
    if x in (2, 4):
        raise ValueError(f"item {x} is bad")
    return x


def dies(x):
    if x == 1:
        os._exit(3)
    return x


def test_parallel_map_outside_a_pool_is_map_in_order():
    assert parallel_map(square, range(7)) == [x * x for x in range(7)]
    assert parallel_map(square, range(7), workers=2) == [x * x for x in range(7)]
    assert parallel_map(square, [], workers=2) == []
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        parallel_map(square, range(3), workers=0)


def test_nested_maps_share_the_pool_and_keep_item_order():
    lines, started, done = [], [], []
    with TaskPool(2, log=lines.append) as pool:
        values = pool.map(
            nested,
            [12, 0, 5],
            on_start=started.append,
            on_done=lambda k, v: done.append(k),
        )
    assert values == [(list(range(n)), [1, 5, 14], 2) for n in (12, 0, 5)]
    assert sorted(started) == sorted(done) == [0, 1, 2]
    assert sorted(lines) == ["nested 0", "nested 12", "nested 5"]


@contextlib.contextmanager
def _fails_after(seconds):
    """Raise TimeoutError in this (the main) thread if the block is still running after
    ``seconds``: a deadlocked pool fails the test instead of hanging the run."""

    def expire(signum, frame):
        raise TimeoutError(f"the pool did not finish within {seconds} s: deadlock")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_nested_maps_two_deep_never_deadlock():
    """A task received while its worker withdraws its offer (waiting for the parent's
    ack) maps itself and receives that ack: it must count it, not swallow it. Before,
    the outer wait then blocked forever on an ack already consumed (parent and worker
    both receiving), within the first two rounds in 5 tries of 5. The limit of 30 s
    is ~15x the rounds' time on a loaded 2-core machine."""
    expected = [(list(range(n)), [1, 5, 14], 2) for n in (12, 0, 5)]
    with _fails_after(30), TaskPool(2, log=list().append) as pool:
        for _ in range(30):
            assert pool.map(nested, [12, 0, 5]) == expected


def test_nested_items_run_on_several_workers(tmp_path):
    with TaskPool(2) as pool:
        [pairs] = pool.map(_spread, [tmp_path])
    values, pids = zip(*pairs, strict=True)
    assert values == tuple(range(40)) and len(set(pids)) == 2


def _spread(folder):
    return parallel_map(_waits_for_another_worker, [(x, folder) for x in range(40)])


def _waits_for_another_worker(job):
    """Item 0 waits until an item has run in another process, so that the test does
    not depend on the scheduler (the other worker could otherwise miss all 40 items
    on a loaded machine); the 20 s limit only stops a broken pool from hanging."""
    x, folder = job
    (folder / str(os.getpid())).touch()
    for _ in range(2000):
        if x != 0 or any(p.name != str(os.getpid()) for p in folder.iterdir()):
            break
        time.sleep(0.01)
    return x, os.getpid()


def test_first_error_in_item_order_is_raised_with_the_worker_traceback():
    with TaskPool(2) as pool:
        with pytest.raises(ValueError, match="item 2 is bad") as err:
            pool.map(fails, range(6))
        assert "raised in a pool worker" in "".join(err.value.__notes__)
        assert pool.map(square, [3]) == [9]  # the pool still works


def test_a_dead_worker_fails_its_task_and_is_replaced():
    with TaskPool(2) as pool:
        with pytest.raises(WorkerCrash):
            pool.map(dies, range(3))
        assert pool.map(square, range(4)) == [0, 1, 4, 9]


def test_bad_pool_size_is_refused():
    with pytest.raises(ValueError, match="workers must be an integer >= 1; got 0"):
        TaskPool(0)


def _monte_carlo_file(job):
    from teleop_drake.montecarlo import run_monte_carlo
    from teleop_drake.montecarlo_examples import HAPTIC_WALL_EIGENVALUE

    out, workers = job
    run_monte_carlo(
        HAPTIC_WALL_EIGENVALUE, 40, seed=7, out=out, workers=workers, quiet=True
    )
    return out.read_bytes()


@pytest.mark.slow  # ~4 s: two 40-sample studies of a Drake diagram
def test_monte_carlo_in_a_pool_task_uses_that_pool(tmp_path, monkeypatch):
    """No pool inside the pool: the study's samples go to the run-wide workers,
    and its file is byte-identical to an in-process run's."""
    from teleop_drake import montecarlo

    alone = _monte_carlo_file((tmp_path / "alone.jsonl", 1))

    def no_private_pool(*args, **kwargs):
        raise AssertionError(
            "run_monte_carlo started a pool of its own inside a pool task"
        )

    monkeypatch.setattr(
        montecarlo, "_WorkerPool", no_private_pool
    )  # inherited by the fork
    with TaskPool(2) as pool:
        [pooled] = pool.map(_monte_carlo_file, [(tmp_path / "pooled.jsonl", 2)])
    assert pooled == alone


def _echo(data):
    return data + b"!"


def _big_nested(n):
    """Large items and large values both ways at once, as figures and traces are."""
    blobs = parallel_map(_echo, [bytes([k]) * (2 << 20) for k in range(n)])
    return [len(b) for b in blobs]


def test_large_messages_both_ways_do_not_deadlock():
    """Before: the parent blocked sending a large message to a worker that was itself
    blocked sending a large one to the parent (both pipe buffers full)."""
    with TaskPool(2) as pool:
        values = pool.map(_big_nested, [6, 6, 6])
    assert values == [[(2 << 20) + 1] * 6] * 3
