"""Table-driven claims (teleop_drake.claim_table)."""

import pytest

from teleop_drake.claim_table import ClaimSpec, Measured, evaluate_claims
from teleop_drake.claims import make_claim


def test_rows_give_the_same_claims_as_make_claim():
    data = {"n": 3, "ratio": 0.7, "printed": 4}
    table = (
        ClaimSpec(
            "x.count",
            "Table 1",
            3,
            "cells",
            0,
            "approx",
            lambda d: Measured(d["n"], f"{d['n']} cells"),
        ),
        ClaimSpec(
            "x.ratio", "§2", 1.0, "", 0.0, "lt", lambda d: Measured(d["ratio"], "r")
        ),
        # thesis value computed from a printed table, tolerance from the data
        ClaimSpec(
            "x.table",
            "Table 2",
            None,
            "",
            None,
            "ge",
            lambda d: Measured(d["n"], "t", thesis=d["printed"], tolerance=0.5),
        ),
    )
    got = evaluate_claims(table, data)
    assert got == [
        make_claim("x.count", "Table 1", 3, 3, "cells", 0, "3 cells"),
        make_claim("x.ratio", "§2", 1.0, 0.7, "", 0.0, "r", relation="lt"),
        make_claim("x.table", "Table 2", 4, 3, "", 0.5, "t", relation="ge"),
    ]
    assert [c.status for c in got] == ["reproduced", "reproduced", "differs"]


def test_a_row_without_thesis_or_tolerance_is_an_error():
    table = (
        ClaimSpec("x.bad", "§1", None, "", 0.0, "approx", lambda d: Measured(1.0, "n")),
    )
    with pytest.raises(ValueError, match="x.bad: thesis value and tolerance"):
        evaluate_claims(table, None)
