"""Pinned claims: every claim's expected status and value band, checked in one place.

A pin table maps a claim id to ``(status, low, high)``. The bands are built by
the helpers below, each named for the reason of its width; the test files say
which applies to which claim:

* :func:`roundoff` — the claim measures the difference of two exact formulas,
  so its value is round-off; the band is ``[0, bound]`` with ``bound`` well
  above the round-off and well below the claim's own tolerance.
* :func:`near` with ``rel=GRID`` (1e-6) — a deterministic number from fixed
  grids, bisections (stopped at ≤ 1e-9 relative) or fixed-step simulations of
  stable loops; 1e-6 leaves three orders of magnitude for BLAS/libm
  differences between machines and still catches any change of method, grid,
  parameter or seed.
* :func:`exact` — an integer count or an exact ratio of counts.
* a string instead of ``(status, band)`` — the claim is not pinned, and the
  string says why (a wall-clock timing: tests assert nothing round-off or load
  can flip); only its presence and note are checked.

A value outside its band or a changed status fails with every mismatch listed,
so a regression (e.g. ``reproduced`` → ``differs``) cannot pass silently.
"""

import math
import types

import pytest

from teleop_drake import reproduce

GRID = 1e-6


def near(value, rel):
    """Band ``value · (1 ± rel)``."""
    low, high = value * (1 - rel), value * (1 + rel)
    return (min(low, high), max(low, high))


def exact(value):
    """Band ``[value, value]`` (also for ``±inf``)."""
    return (value, value)


def roundoff(bound):
    """Band ``[0, bound]`` for a value that is round-off."""
    return (0.0, bound)


def check_pinned(claims, table):
    """Assert the claims' ids are the table's and each status and value is as pinned.

    Parameters
    ----------
    claims : iterable of teleop_drake.claims.Claim
    table : dict
        ``id → (status, (low, high))``, or ``id → reason`` for a claim that
        is not pinned; ``status`` may be a tuple of accepted statuses, for a
        claim whose status round-off can flip (the test says why).
    """
    got = {c.id: c for c in claims}
    assert set(got) == set(table), (
        f"missing {sorted(set(table) - set(got))}, unexpected {sorted(set(got) - set(table))}"
    )
    wrong = []
    for cid, pin in table.items():
        c = got[cid]
        assert c.note, f"{cid} has no note"
        if isinstance(pin, str):
            continue
        status, (low, high) = pin
        statuses = (status,) if isinstance(status, str) else status
        value_ok = (low <= c.value <= high) or (math.isnan(low) and math.isnan(c.value))
        if c.status not in statuses or not value_ok:
            wrong.append(
                f"{cid}: {c.status} {c.value!r}; pinned {status} in [{low!r}, {high!r}]"
            )
    assert not wrong, "\n".join(wrong)


@pytest.fixture
def pinned():
    """The helpers of this module (``check``, ``near``, ``exact``, ``roundoff``, ``GRID``)."""
    return types.SimpleNamespace(
        check=check_pinned, near=near, exact=exact, roundoff=roundoff, GRID=GRID
    )


@pytest.fixture(scope="module", autouse=True)
def figure_formats(request):
    """Write the experiments' figures as ``reproduce --quick`` does: PNG only.

    The experiments here run on their quick grids but are called directly, not
    through :func:`teleop_drake.reproduce.run_experiments`, which is what makes a
    quick run write PNG only; without this they would also render every PDF
    copy (as long again as the PNGs). A module that checks the PDF copies sets
    ``FIGURE_FORMATS = ("png", "pdf")``; the PDF writer itself is tested in
    tests/test_figure_style.py, and full runs writing both in tests/test_reproduce.py.
    """
    formats = getattr(request.module, "FIGURE_FORMATS", ("png",))
    with reproduce._default_formats(formats):
        yield formats
