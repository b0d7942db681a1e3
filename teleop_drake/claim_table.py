"""Table-driven claims: one row per thesis statement, evaluated on a result.

An experiment states its claims as a tuple of :class:`ClaimSpec` rows — id,
thesis location, thesis value, unit, tolerance, comparison rule and the
function that measures the computed value — and builds its ledger rows with
:func:`evaluate_claims`. The status is derived by
:func:`~teleop_drake.claims.make_claim` from the row, never set by hand.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from .claims import make_claim

__all__ = ["ClaimSpec", "Measured", "evaluate_claims"]


class Measured(NamedTuple):
    """What a claim's ``measure`` returns.

    Attributes
    ----------
    value : float
        The computed value, in the row's unit.
    note : str
        What was computed, the tolerance's justification, and the details.
    thesis : float or None
        The thesis value when it is itself computed (e.g. a count over a
        printed table); ``None`` takes the row's ``thesis``.
    tolerance : float or None
        A tolerance derived from the data (e.g. a Monte-Carlo spread);
        ``None`` takes the row's ``tolerance``.
    """

    value: float
    note: str
    thesis: Any = None
    tolerance: Any = None


@dataclass(frozen=True)
class ClaimSpec:
    """One row of a claims table.

    Attributes
    ----------
    id : str
        ``"<experiment>.<name>"``.
    source : str
        Thesis location, e.g. ``"Table 7.1, §7.4.5"``.
    thesis : float or None
        The printed number (or the bound, for ``relation != "approx"``);
        ``None`` when ``measure`` computes it from a printed table.
    unit : str
        Unit of the value.
    tolerance : float or None
        Absolute tolerance in ``unit`` (justified in the note); ``None`` when
        ``measure`` derives it from the data.
    relation : str
        Status rule: ``"approx"`` (``|value − thesis| ≤ tolerance``), or
        ``"lt"``, ``"le"``, ``"gt"``, ``"ge"`` (value against the bound).
    measure : callable
        ``measure(data) -> Measured``, ``data`` the experiment's result.
    """

    id: str
    source: str
    thesis: Any
    unit: str
    tolerance: Any
    relation: str
    measure: Callable[[Any], Measured]


def evaluate_claims(table, data):
    """Evaluate every row of ``table`` on ``data``, in order.

    Parameters
    ----------
    table : iterable of ClaimSpec
    data : object
        Passed to each row's ``measure``.

    Returns
    -------
    list of Claim
    """
    out = []
    for spec in table:
        m = spec.measure(data)
        thesis = spec.thesis if m.thesis is None else m.thesis
        tolerance = spec.tolerance if m.tolerance is None else m.tolerance
        if thesis is None or tolerance is None:
            raise ValueError(
                f"{spec.id}: thesis value and tolerance must be given by the row "
                "or by its measure"
            )
        out.append(
            make_claim(
                spec.id,
                spec.source,
                thesis,
                m.value,
                spec.unit,
                tolerance,
                m.note,
                relation=spec.relation,
            )
        )
    return out
