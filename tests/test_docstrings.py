"""Every public name documents itself, and every argument is described.

In the spirit of python-control's docstring test: a public function or class
in ``__all__`` must have a docstring, and each of its parameters (other than
``self``, ``tp``, ``ax``, ``ax3d`` and ``**kw``, which are uniform across the
library) must be named in it.
"""

import importlib
import inspect

import pytest

MODULES = [
    "teleop_drake.twoport.network",
    "teleop_drake.twoport.terminations",
    "teleop_drake.twoport.stability",
    "teleop_drake.twoport.transparency",
    "teleop_drake.twoport.fourchannel",
    "teleop_drake.twoport.bias",
    "teleop_drake.twoport.closed_loop",
    "teleop_drake.twoport.quasi_polynomial",
    "teleop_drake.twoport.sampled_loop",
    "teleop_drake.twoport.interop",
    "teleop_drake.twoport.measured",
    "teleop_drake.twoport.plotting",
    "teleop_drake.estimation.operator_damping",
    "teleop_drake.estimation.ewrls",
    "teleop_drake.estimation.sprls",
    "teleop_drake.estimation.bls",
    "teleop_drake.estimation.blms",
    "teleop_drake.estimation.blmf",
    "teleop_drake.systems.operator_damping",
    "teleop_drake.systems.controllers",
    "teleop_drake.systems.manipulators",
    "teleop_drake.systems.environments",
    "teleop_drake.systems.communication",
    "teleop_drake.systems.ports",
    "teleop_drake.systems.wave_variable",
    "teleop_drake.twoport.wave_variable",
    "teleop_drake.haptics.bounds",
    "teleop_drake.haptics.critical",
    "teleop_drake.systems.sampling",
    "teleop_drake.diagrams.haptic_rendering",
    "teleop_drake.diagrams.teleoperation",
    "teleop_drake.diagrams.live",
    "teleop_drake.live",
    "teleop_drake.systems.visualization",
    "teleop_drake.diagrams.simulation",
    "teleop_drake.diagrams.graphviz",
    "teleop_drake.diagrams.registry",
    "teleop_drake.validation",
    "teleop_drake.systems.needle_tissue",
    "teleop_drake.diagrams.needle_insertion",
    "teleop_drake.diagrams.adaptive_teleoperation",
    "teleop_drake.diagrams.adaptive_teleoperation_config",
    "teleop_drake.estimation.contact",
    "teleop_drake.estimation.hunt_crossley",
    "teleop_drake.systems.estimators",
    "teleop_drake.systems.estimate_uncertainty",
    "teleop_drake.systems.sensors",
    "teleop_drake.systems.varying_environments",
    "teleop_drake.diagrams.contact_probe",
    "teleop_drake.systems.probe",
    "teleop_drake.estimation.contact_config",
    "teleop_drake.estimation.metrics",
    "teleop_drake.twoport.region",
    "teleop_drake.claim_table",
    "teleop_drake.systems.passivity",
    "teleop_drake.systems.passivity_energy",
    "teleop_drake.systems.two_port_passivity",
    "teleop_drake.diagrams.haptic_passivity",
    "teleop_drake.diagrams.teleoperation_passivity",
    "teleop_drake.twoport.observer",
    "teleop_drake.systems.stability_observer",
    "teleop_drake.systems.needle",
    "teleop_drake.controllability.linear",
    "teleop_drake.controllability.brackets",
    "teleop_drake.controllability.control_affine",
    "teleop_drake.controllability.symbolic",
    "teleop_drake.controllability.needle_study",
    "teleop_drake.diagrams.needle_spring_tissue",
    "teleop_drake.haptics.wall",
    "teleop_drake.haptics.device",
    "teleop_drake.haptics.loop",
    "teleop_drake.haptic_stability",
    "teleop_drake.manipulator_models",
    "teleop_drake.tissue.mesh",
    "teleop_drake.tissue.elements",
    "teleop_drake.tissue.model",
    "teleop_drake.tissue.dynamics",
    "teleop_drake.montecarlo",
    "teleop_drake.montecarlo_examples",
    "teleop_drake.claims",
    "teleop_drake.reproduce",
    "teleop_drake.cli",
]
UNIFORM = {"self", "tp", "ax", "ax3d", "kw", "cls", "args", "kwargs"}


def public_objects():
    for name in MODULES:
        mod = importlib.import_module(name)
        assert mod.__doc__, f"{name} has no module docstring"
        for attr in getattr(mod, "__all__", []):
            yield f"{name}.{attr}", getattr(mod, attr)


@pytest.mark.parametrize(
    "qualname, obj", [pytest.param(q, o, id=q) for q, o in public_objects()]
)
def test_documented(qualname, obj):
    doc = inspect.getdoc(obj)
    assert doc and len(doc) > 20, f"{qualname} lacks a docstring"
    if not callable(obj) or not (inspect.isfunction(obj) or inspect.isclass(obj)):
        return
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        params = inspect.signature(target).parameters
    except (TypeError, ValueError):
        return
    class_doc = doc + (
        inspect.getdoc(obj.__init__) or "" if inspect.isclass(obj) else ""
    )
    missing = [p for p in params if p not in UNIFORM and p not in class_doc]
    assert not missing, f"{qualname}: parameters {missing} are not described"
