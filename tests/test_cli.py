"""`teleop-drake reproduce` end to end on the quick grids; path errors of the sub-commands."""

import json
import os
import sys
from pathlib import Path

import pytest

from teleop_drake.cli import main


def test_reproduce_quick_writes_ledger_and_report(tmp_path, capsys):
    # ch4: the registered experiment of the shortest quick run (its claims and
    # figures are checked in tests/experiments/test_ch4.py)
    assert main(["reproduce", "--only", "ch4", "--quick", "--out", str(tmp_path)]) == 0
    claims = json.loads((tmp_path / "claims.json").read_text())["claims"]
    assert {c["id"].split(".")[0] for c in claims} == {"ch4"}
    report = (tmp_path / "report.md").read_text()
    assert "fig4_07_transparency.png" in report
    for c in claims:
        assert f"`{c['id']}`" in report
    results = json.loads((tmp_path / "ch4" / "results.json").read_text())
    assert results["experiment"] == "ch4" and results["quick"] is True
    assert "[1/1] ch4: done" in capsys.readouterr().out  # progress is shown


def test_unknown_experiment_is_rejected(capsys):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--only", "nope"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


# --- path errors: one line on stderr, exit code 2, no traceback --------------


def _unwritable_folder(tmp_path):
    """A folder this process cannot create files in (root ignores permissions,
    but not sysfs, which refuses new files to everyone)."""
    if os.geteuid() == 0:
        return Path("/sys")
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o500)
    return folder


def _one_line_error(capsys, command):
    err = capsys.readouterr().err
    assert err.startswith(f"teleop-drake {command}: error: "), err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


MC = [
    "montecarlo",
    "teleop_drake.montecarlo_examples:HAPTIC_WALL_EIGENVALUE",
    "--samples",
    "3",
    "--seed",
    "0",
    "--workers",
    "1",
    "--quiet",
]


@pytest.mark.parametrize(
    "case", ["under a file", "deeper under a file", "unwritable folder", "a folder"]
)
def test_montecarlo_path_errors_are_one_line(tmp_path, capsys, monkeypatch, case):
    monkeypatch.setattr(sys, "path", list(sys.path))  # montecarlo adds the cwd
    (tmp_path / "afile").write_text("")
    out = {
        "under a file": tmp_path / "afile" / "r.jsonl",
        "deeper under a file": tmp_path / "afile" / "sub" / "r.jsonl",
        "unwritable folder": _unwritable_folder(tmp_path) / "sub" / "r.jsonl",
        "a folder": tmp_path,
    }[case]
    assert main([*MC, "--out", str(out)]) == 2
    err = _one_line_error(capsys, "montecarlo")
    assert f"cannot write {out}" in err
    if "file" in case:
        assert f"{tmp_path / 'afile'} is a file, not a folder" in err


@pytest.mark.parametrize(
    "case",
    [
        "no extension",
        "unknown extension",
        "under a file",
        "unwritable folder",
        "negative depth",
        "no Graphviz",
    ],
)
def test_graph_path_errors_are_one_line(tmp_path, capsys, monkeypatch, case):
    (tmp_path / "afile").write_text("")
    out, extra, expected = {
        "no extension": (tmp_path / "graph", [], "must end in .dot"),
        "unknown extension": (tmp_path / "graph.txt", [], "must end in .dot"),
        "under a file": (tmp_path / "afile" / "g.dot", [], "is a file, not a folder"),
        "unwritable folder": (
            _unwritable_folder(tmp_path) / "g.dot",
            [],
            "cannot write",
        ),
        "negative depth": (
            tmp_path / "g.dot",
            ["--max-depth", "-1"],
            "--max-depth must be",
        ),
        "no Graphviz": (tmp_path / "g.svg", [], "needs Graphviz"),
    }[case]
    if case == "no Graphviz":
        monkeypatch.setenv("PATH", str(tmp_path))  # a PATH without `dot`
    assert main(["graph", "teleoperation_free", "--out", str(out), *extra]) == 2
    assert expected in _one_line_error(capsys, "graph")
