"""The code is formatted by ``ruff format`` and passes ``ruff check`` (rules in pyproject.toml)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["teleop_drake", "experiments", "tests", "benchmarks"]


def _ruff(*args):
    exe = shutil.which("ruff") or shutil.which(
        "ruff", path=str(Path(sys.executable).parent)
    )
    if exe is None:
        pytest.fail("ruff is not installed (it is part of the [test] extra)")
    return subprocess.run(
        [exe, *args, *PATHS], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_ruff_check_passes():
    run = _ruff("check", "--output-format", "concise")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]


def test_code_is_ruff_formatted():
    run = _ruff("format", "--check")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
