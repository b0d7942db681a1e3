"""The public surface resolves: every ``__all__`` name exists and every documented name imports.

Each package ``__init__`` lists its exports in ``__all__`` (some lazily, via
:mod:`teleop_drake._exports`); a stale entry would only fail when a user
touches it. Documentation names objects as ``teleop_drake.x.y`` (README.md,
experiments/README.md and the library's docstrings and comments): each must
resolve to a module or an attribute, so a rename or a move cannot leave a
dangling reference.
"""

import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import teleop_drake

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(
    m.name
    for m in pkgutil.walk_packages(teleop_drake.__path__, "teleop_drake.")
    if m.ispkg
)
DOCUMENTS = [
    ROOT / "README.md",
    ROOT / "experiments" / "README.md",
    *sorted((ROOT / "teleop_drake").rglob("*.py")),
    *sorted((ROOT / "experiments").glob("*.py")),
]
# a dotted name starting at the package; a trailing sentence dot is not part of it
DOTTED = re.compile(r"\bteleop_drake(?:\.[A-Za-z_]\w*)+")


def resolve(dotted):
    """Import the longest module prefix of ``dotted`` and read the rest as attributes."""
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ModuleNotFoundError as exc:
            if exc.name is None or not ".".join(parts[:n]).startswith(exc.name):
                raise
            continue
        for attr in parts[n:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def documented_names():
    found = {}
    for path in DOCUMENTS:
        for name in DOTTED.findall(path.read_text(encoding="utf-8")):
            found.setdefault(name, str(path.relative_to(ROOT)))
    return sorted(found.items())


def test_packages_found():
    # the walk must see the subpackages, or the parametrised tests below are vacuous
    assert {
        "teleop_drake.systems",
        "teleop_drake.diagrams",
        "teleop_drake.estimation",
        "teleop_drake.twoport",
    } <= set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_all_names_exist(package):
    module = importlib.import_module(package)
    names = getattr(module, "__all__", [])
    assert len(set(names)) == len(names), f"{package}.__all__ repeats a name"
    missing = [n for n in names if not hasattr(module, n)]
    assert not missing, f"{package}.__all__ names that do not exist: {missing}"
    assert set(names) <= set(dir(module)), f"{package}: dir() omits exported names"


@pytest.mark.parametrize(("name", "where"), documented_names())
def test_documented_name_resolves(name, where):
    try:
        resolve(name)
    except (ImportError, AttributeError) as exc:
        pytest.fail(f"{where} documents {name}, which does not resolve: {exc}")


def test_lazy_exports_are_the_defining_objects():
    from teleop_drake import diagrams, systems
    from teleop_drake.diagrams.teleoperation import MakeTeleoperationDiagram
    from teleop_drake.systems.environments import KelvinVoigtEnvironment

    assert systems.KelvinVoigtEnvironment is KelvinVoigtEnvironment
    assert diagrams.MakeTeleoperationDiagram is MakeTeleoperationDiagram
    with pytest.raises(AttributeError, match="has no attribute 'nonexistent'"):
        systems.nonexistent  # noqa: B018


def test_estimation_keeps_internal_helpers_private():
    import teleop_drake.estimation as estimation

    assert "nint" not in estimation.__all__
