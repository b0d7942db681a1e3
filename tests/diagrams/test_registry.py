"""Generic tests over every registered diagram (dm_control-style registry tests)."""

import shutil

import numpy as np
import pytest

from teleop_drake.cli import main
from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz
from teleop_drake.diagrams.registry import DIAGRAMS, MakeRegisteredDiagram
from teleop_drake.diagrams.simulation import (
    SimulationHandles,
    SimulationResult,
    simulate,
)

RUNNABLE = [n for n in DIAGRAMS if not n.startswith("two_port")]


@pytest.mark.parametrize("name", sorted(DIAGRAMS))
def test_builds_with_named_systems(name):
    diagram, handles = MakeRegisteredDiagram(name)
    names = [s.get_name() for s in diagram.GetSystems()]
    assert all(n and not n.startswith("drake/") for n in names), names
    assert len(set(names)) == len(names)
    assert handles.time_step > 0


@pytest.mark.parametrize("name", sorted(RUNNABLE))
def test_one_run_path_one_result_type_deterministic(name):
    """Every registered diagram runs through the one simulate() into a SimulationResult.

    Same diagram factory, same seeds → bitwise the same numbers (exact
    equality: the run is deterministic, nothing for round-off to flip).
    """
    diagram, handles = MakeRegisteredDiagram(name)
    assert isinstance(handles, SimulationHandles)
    a = simulate(diagram, handles, 0.3)
    b = simulate(*MakeRegisteredDiagram(name), 0.3)
    assert type(a) is SimulationResult and a.status == "completed", a.message
    assert a.message == "" and a.verdict and a.time.ndim == 1 and a.time[-1] <= 0.3
    assert a.signals and set(a.signals) == set(b.signals)
    for sig_name, sig in a.signals.items():
        values = np.atleast_2d(sig.values)
        assert values.shape[-1] == a.time.size, sig_name
        assert len(sig.units) == values.shape[0], sig_name
        assert np.all(np.isfinite(values)), sig_name
        np.testing.assert_array_equal(sig.values, b.signals[sig_name].values)
    for sig_name, _row in handles.monitored_signals:
        assert sig_name in a.signals


def test_unknown_name():
    with pytest.raises(ValueError, match="registered"):
        MakeRegisteredDiagram("nope")


def test_dot_export(tmp_path):
    diagram, _ = MakeRegisteredDiagram("teleoperation_free")
    (p,) = WriteDiagramGraphviz(diagram, tmp_path / "g.dot")
    text = p.read_text()
    assert text.startswith("digraph") and "master_controller" in text
    with pytest.raises(ValueError, match=".dot"):
        WriteDiagramGraphviz(diagram, tmp_path / "g.txt")


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` not installed")
def test_svg_through_cli(tmp_path, capsys):
    out = tmp_path / "tele.svg"
    assert main(["graph", "teleoperation_free", "--out", str(out)]) == 0
    assert out.read_text().lstrip().startswith(("<?xml", "<svg"))
    assert "wrote" in capsys.readouterr().out


def test_cli_lists_and_rejects(capsys):
    assert main(["graph", "--list"]) == 0
    assert "teleoperation_free" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["graph", "nope", "--out", "x.dot"])
