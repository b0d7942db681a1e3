"""The numpy analysis layers import without pydrake (issue 15: Drake may import numpy, never the reverse).

Each package is imported in a fresh interpreter whose ``sys.meta_path`` starts
with a finder that raises on ``pydrake`` and every ``pydrake.*``, so an
import of Drake anywhere below it fails the test with the importing module
named in the traceback.
"""

import subprocess
import sys

import pytest

NUMPY_MODULES = [
    "teleop_drake.twoport",
    "teleop_drake.estimation",
    "teleop_drake.tissue",
    "teleop_drake.haptics",
    "teleop_drake.haptics.bounds",
    "teleop_drake.haptics.printed_forms",
    "teleop_drake.haptics.critical",
    "teleop_drake.haptics.device",
    "teleop_drake.haptics.loop",
    "teleop_drake.haptics.wall",
    "teleop_drake.controllability",
    "teleop_drake.controllability.linear",
    "teleop_drake.controllability.brackets",
    "teleop_drake.manipulator_models",
]

BLOCKER = """
import importlib, sys

class NoDrake:
    def find_spec(self, name, path=None, target=None):
        if name == "pydrake" or name.startswith("pydrake."):
            raise ImportError(f"pydrake is blocked in the numpy layers: {name}")
        return None

sys.meta_path.insert(0, NoDrake())
for name in sys.argv[1:]:
    importlib.import_module(name)
assert not any(m == "pydrake" or m.startswith("pydrake.") for m in sys.modules)
"""


def test_blocker_rejects_pydrake():
    """The finder really blocks Drake (else the test below could not fail)."""
    run = subprocess.run([sys.executable, "-c", BLOCKER, "teleop_drake.systems"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and "pydrake is blocked" in run.stderr


@pytest.mark.parametrize("module", NUMPY_MODULES)
def test_numpy_module_imports_without_pydrake(module):
    run = subprocess.run([sys.executable, "-c", BLOCKER, module],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, f"{module} needs pydrake:\n{run.stderr[-2000:]}"
