"""Shared pytest fixtures for the teleop_drake test suite.

One BLAS thread per process, as ``teleop-drake reproduce`` and ``teleop-drake
montecarlo`` run (set before numpy is first imported; set the variables to
override): the parallelism of the test run is its pytest-xdist workers, and
OpenBLAS threads beside them only oversubscribe the cores (on a loaded machine
they spin, and multiply the CPU time of the small solves the tests make many of).
It also gives the tests the BLAS partitioning the command-line runs use.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the BLAS thread count)
import pytest  # noqa: E402


@pytest.fixture
def rng():
    """A freshly seeded generator (seed 20111: the thesis year), one per test."""
    return np.random.default_rng(20111)
