"""The claims ledger: statuses are derived, never set by hand."""

import json
import math

import pytest

from teleop_drake.claims import (
    LEDGER_FORMAT,
    ExperimentRecord,
    Ledger,
    make_claim,
    read_ledger,
    write_ledger,
)


def test_status_from_tolerance():
    ok = make_claim("x.a", "eq. (1)", 264.0, 264.56, "N/m", 1.0, "n")
    bad = make_claim("x.b", "eq. (1)", 330.0, 245.6, "rad/s", 33.0, "n")
    assert ok.status == "reproduced"
    assert bad.status == "differs"


def test_correction_only_upgrades_a_match():
    fixed = make_claim("x.a", "s", 264.0, 264.5, "N/m", 1.0, "n", correction="typo")
    still_bad = make_claim("x.b", "s", 264.0, 300.0, "N/m", 1.0, "n", correction="typo")
    assert fixed.status == "reproduced-with-correction"
    assert fixed.note.startswith("Correction: typo")
    assert still_bad.status == "differs"


@pytest.mark.parametrize(
    "relation, value, expected",
    [
        ("lt", 0.99, "reproduced"),
        ("lt", 1.0, "differs"),
        ("gt", 0.1, "reproduced"),
        ("gt", -1e-12, "differs"),
        ("le", 1.0, "reproduced"),
        ("ge", 0.0, "reproduced"),
    ],
)
def test_relations(relation, value, expected):
    bound = 1.0 if relation in ("lt", "le") else 0.0
    assert (
        make_claim("x", "s", bound, value, "", 0.0, "n", relation=relation).status
        == expected
    )


def test_infinite_value_never_matches():
    assert make_claim("x", "s", 1.0, math.inf, "", 1e9, "n").status == "differs"


def test_bad_relation_and_tolerance():
    with pytest.raises(ValueError, match="relation"):
        make_claim("x", "s", 1.0, 1.0, "", 0.0, "n", relation="about")
    with pytest.raises(ValueError, match="tolerance"):
        make_claim("x", "s", 1.0, 1.0, "", -1.0, "n")


def _ledger():
    claims = [
        make_claim("x.a", "fig. 1", 1.0, math.inf, "m", 0.1, "n"),
        make_claim("x.b", "fig. 1", 1.0, 0.5, "m", 0.1, "n", relation="lt"),
    ]
    record = ExperimentRecord(
        "ok",
        "2026-01-01T00:00:00.000+00:00",
        "2026-01-01T00:00:01.000+00:00",
        1.0,
        True,
        "0.1.0",
        ["x.a", "x.b"],
        [{"path": "x/fig1_01.png", "caption": "c"}],
    )
    run = {
        "started": "2026-01-01T00:00:00.000+00:00",
        "finished": "",
        "state": "finished",
        "requested": ["x"],
        "quick": True,
        "package_version": "0.1.0",
    }
    return Ledger(["x", "y"], run, {"x": record}, claims)


def test_ledger_schema(tmp_path):
    path = tmp_path / "claims.json"
    write_ledger(_ledger(), path)
    doc = json.loads(path.read_text())
    assert set(doc) == {
        "format",
        "complete",
        "registered",
        "run",
        "experiments",
        "claims",
    }
    assert doc["format"] == LEDGER_FORMAT
    assert doc["complete"] is False  # "y" is registered but never ran
    rows = doc["claims"]
    assert isinstance(rows, list) and len(rows) == 2
    assert set(rows[0]) == {
        "id",
        "source",
        "thesis_value",
        "value",
        "unit",
        "tolerance",
        "status",
        "note",
    }
    assert rows[0]["value"] == "inf" and rows[1]["thesis_value"] == "< 1"


def test_ledger_round_trip(tmp_path):
    path = tmp_path / "claims.json"
    ledger = _ledger()
    write_ledger(ledger, path)
    back = read_ledger(path)
    assert back.experiments == ledger.experiments and back.run == ledger.run
    assert [c.id for c in back.claims] == ["x.a", "x.b"] and back.claims[
        0
    ].value == math.inf
    write_ledger(back, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == path.read_text()
    assert read_ledger(tmp_path / "absent.json") is None


def test_ledger_complete_and_stale():
    ledger = _ledger()
    ledger.registered = ["x"]
    assert ledger.complete and ledger.stale() == []
    ledger.run["started"] = (
        "2026-01-02T00:00:00.000+00:00"  # a later run that skipped x
    )
    assert ledger.stale() == ["x"]
    ledger.experiments["x"].status = "failed"
    assert not ledger.complete
    ledger.experiments["x"].status = "ok"
    ledger.run["state"] = "interrupted"
    assert not ledger.complete


@pytest.mark.parametrize(
    "text, match",
    [
        ("[]", "not a claims ledger"),
        ("{", "not a readable"),
        (json.dumps({"format": LEDGER_FORMAT, "registered": []}), "damaged"),
    ],
)
def test_read_ledger_rejects_other_files(tmp_path, text, match):
    path = tmp_path / "claims.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_ledger(path)


def test_corrected_value_is_compared_and_printed_value_kept():
    c = make_claim(
        "x",
        "s",
        1.0563,
        1.05609,
        "",
        5e-5,
        "n",
        correction="the printed radius contradicts the printed centre",
        corrected_value=1.0561,
    )
    assert c.status == "reproduced-with-correction" and c.thesis_value == 1.0563
    with pytest.raises(ValueError, match="correction"):
        make_claim("x", "s", 1.0, 1.0, "", 0.0, "n", corrected_value=1.0)
