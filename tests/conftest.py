"""Shared pytest fixtures for the teleop_drake test suite.

One BLAS thread per process, as ``teleop-drake reproduce`` and ``teleop-drake
montecarlo`` run (set before numpy is first imported; set the variables to
override): the parallelism of the test run is its pytest-xdist workers, and
OpenBLAS threads beside them only oversubscribe the cores (on a loaded machine
they spin, and multiply the CPU time of the small solves the tests make many of).
It also gives the tests the BLAS partitioning the command-line runs use.

Ctrl-C works in the run: a shell without job control (a script's ``pytest &``,
``nohup``) starts it with ``SIGINT`` ignored, which its subprocesses inherit, and
the tests that interrupt a Monte Carlo run would then see no interrupt.
"""

import os
import signal
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the BLAS thread count)
import pytest  # noqa: E402

TESTS = Path(__file__).resolve().parent

# The files that build whole experiment runs in module fixtures, and the other
# long files, longest first (by the CPU time of their tests). With ``--dist
# loadfile`` a file runs on one worker, so a long file handed out last finishes
# alone; handing them out first lets the short files fill in around them
# (longest processing time first). The pytest options keep this order
# (``--no-loadscope-reorder``: xdist would otherwise hand out the files with the
# most tests first, which puts these few-test files last).
LONGEST_FIRST = (
    "experiments/test_ch7_contact.py",
    "experiments/test_beyond.py",
    "test_montecarlo.py",
    "experiments/test_ch7_appendix_b.py",
    "experiments/test_ch8.py",
    "diagrams/test_passivity.py",
    "experiments/test_ch3.py",
)
assert all((TESTS / name).is_file() for name in LONGEST_FIRST), LONGEST_FIRST


def pytest_configure(config):
    """Restore Python's ``SIGINT`` handler if the run was started with it ignored."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(items):
    """Run the files of ``LONGEST_FIRST`` first, in that order (stable otherwise)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item):
        try:
            name = item.path.relative_to(TESTS).as_posix()
        except ValueError:  # a test file outside this folder
            return len(rank)
        return rank.get(name, len(rank))

    items.sort(key=key)


@pytest.fixture
def rng():
    """A freshly seeded generator (seed 20111: the thesis year), one per test."""
    return np.random.default_rng(20111)
