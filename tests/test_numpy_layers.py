"""The numpy analysis layers import without pydrake.

Issue 15: Drake may import numpy, never the reverse.

The packages are imported in a fresh interpreter whose ``sys.meta_path``
starts with a finder that raises on ``pydrake`` and every ``pydrake.*``, so an
import of Drake anywhere below them fails the test with the importing module
named in the traceback.
"""

import subprocess
import sys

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
    "teleop_drake.systems.passivity_energy",
]

BLOCKER = """
import importlib, sys, traceback

class NoDrake:
    def find_spec(self, name, path=None, target=None):
        if name == "pydrake" or name.startswith("pydrake."):
            raise ImportError(f"pydrake is blocked in the numpy layers: {name}")
        return None

sys.meta_path.insert(0, NoDrake())
failed = []
for name in sys.argv[1:]:
    try:
        importlib.import_module(name)
    except ImportError:
        failed.append(name)
        traceback.print_exc()
assert not any(m == "pydrake" or m.startswith("pydrake.") for m in sys.modules)
sys.exit(f"need pydrake: {failed}" if failed else 0)
"""


def test_blocker_rejects_pydrake():
    """The finder really blocks Drake (else the test below could not fail)."""
    run = subprocess.run(
        [sys.executable, "-c", BLOCKER, "teleop_drake.systems.ports"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode != 0 and "pydrake is blocked" in run.stderr


def test_numpy_modules_import_without_pydrake():
    """One fresh interpreter imports every numpy module; each failure is named."""
    run = subprocess.run(
        [sys.executable, "-c", BLOCKER, *NUMPY_MODULES],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]


def test_no_leaf_system_is_defined_in_diagrams():
    """``diagrams/`` only wires: every block (a ``LeafSystem`` subclass) lives in ``systems/``."""
    import ast
    from pathlib import Path

    import teleop_drake.diagrams as diagrams

    found = []
    for path in sorted(Path(diagrams.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = ast.unparse(node).split("\n", 1)[0]
                if "LeafSystem" in bases or "VectorSystem" in bases:
                    found.append(f"{path.name}:{node.lineno} {node.name}")
    assert found == []
