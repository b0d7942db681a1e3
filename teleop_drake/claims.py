"""The claims ledger: thesis numbers checked against values the code computes.

A claim's ``value`` is always computed; its ``status`` is derived here from
``value``, ``thesis_value`` and ``tolerance`` — never set by hand — except
that an experiment may state a correction (a thesis typo it had to read
around), which turns a match into ``reproduced-with-correction``.

The ledger file (``claims.json``, :func:`write_ledger`) holds the claims
together with a record of the run of each experiment that produced them
(:class:`ExperimentRecord`), so that a ledger merged from several runs, or
left by an interrupted or failed run, says so.
"""

import json
import math
from dataclasses import asdict, dataclass, field, fields

from .atomic_io import write_text_atomic

__all__ = [
    "EXPERIMENT_STATES",
    "LEDGER_FORMAT",
    "RUN_STATES",
    "STATUSES",
    "Claim",
    "ExperimentRecord",
    "Ledger",
    "make_claim",
    "read_ledger",
    "write_ledger",
]

STATUSES = ("reproduced", "reproduced-with-correction", "differs")
_RELATIONS = {
    "approx": "≈",
    "lt": "<",
    "le": "≤",
    "gt": ">",
    "ge": "≥",
}


@dataclass
class Claim:
    """One row of ``claims.json``.

    Attributes
    ----------
    id : str
        ``"<experiment>.<name>"``, e.g. ``"ch3.fp_max_stiffness"``.
    source : str
        Where the thesis states it, e.g. ``"§3.7.2, fig. 3.15"``.
    thesis_value : float or str
        The printed number, or a relation such as ``"< 1"``.
    value : float
        Computed by the code.
    unit : str
    tolerance : float
        Absolute, in ``unit``; justified in ``note``.
    status : str
        One of :data:`STATUSES`.
    note : str
    """

    id: str
    source: str
    thesis_value: object
    value: float
    unit: str
    tolerance: float
    status: str
    note: str


def _holds(relation, value, target, tolerance):
    if not math.isfinite(value) and relation == "approx":
        return False
    if relation == "approx":
        return abs(value - target) <= tolerance
    if relation == "lt":
        return value < target + tolerance
    if relation == "le":
        return value <= target + tolerance
    if relation == "gt":
        return value > target - tolerance
    if relation == "ge":
        return value >= target - tolerance
    raise ValueError(f"relation must be one of {sorted(_RELATIONS)}; got {relation!r}")


def make_claim(
    id,
    source,
    thesis_value,
    value,
    unit,
    tolerance,
    note,
    *,
    relation="approx",
    correction=None,
    corrected_value=None,
):
    """Build a :class:`Claim`, deriving its status.

    Parameters
    ----------
    id : str
        ``"<experiment>.<name>"``.
    source : str
        Thesis location, e.g. ``"fig. 3.15"``.
    thesis_value : float
        The thesis number (for ``relation != "approx"``, the bound).
    value : float
        Computed value.
    unit : str
        Unit of ``value``.
    tolerance : float
        Absolute tolerance (≥ 0) for the comparison.
    note : str
        Why the tolerance is what it is, and what the computation shows.
    relation : {"approx", "lt", "le", "gt", "ge"}
        How ``value`` is compared with ``thesis_value``.
    correction : str or None
        The thesis typo read around (in its parameters, or in the printed
        number itself); a match then has status ``reproduced-with-correction``.
    corrected_value : float or None
        With ``correction``: the number the thesis should have printed (from
        its own other results); ``value`` is compared with it instead of
        ``thesis_value``, which stays in the ledger as printed.
    """
    value = float(value)
    if tolerance < 0:
        raise ValueError(f"tolerance must be ≥ 0; got {tolerance}")
    if corrected_value is not None and not correction:
        raise ValueError("corrected_value needs a correction note")
    target = float(thesis_value if corrected_value is None else corrected_value)
    ok = _holds(relation, value, target, tolerance)
    if ok:
        status = "reproduced-with-correction" if correction else "reproduced"
    else:
        status = "differs"
    shown = (
        thesis_value
        if relation == "approx"
        else f"{_RELATIONS[relation]} {thesis_value:g}"
    )
    full_note = note if not correction else f"Correction: {correction} {note}"
    return Claim(id, source, shown, value, unit, float(tolerance), status, full_note)


def _json_number(x):
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return x


LEDGER_FORMAT = "teleop-drake claims ledger 2"
EXPERIMENT_STATES = ("ok", "failed", "running", "interrupted")
RUN_STATES = ("running", "finished", "interrupted")


@dataclass
class ExperimentRecord:
    """How the claims of one experiment in a ledger were produced.

    Attributes
    ----------
    status : str
        One of :data:`EXPERIMENT_STATES`: ``"ok"`` (its claims are in the
        ledger), ``"failed"`` (it raised; ``error`` says why, it has no
        claims), ``"running"`` (the run writing the ledger was killed while
        this experiment ran; no claims) or ``"interrupted"`` (stopped by
        SIGINT; no claims).
    started : str
        Start time, ISO 8601 UTC.
    finished : str
        End time, ISO 8601 UTC (``""`` while running).
    seconds : float
        Wall-clock duration (s); NaN while running.
    quick : bool
        Run on the coarse (``--quick``) grids.
    package_version : str
        ``teleop_drake.__version__`` of the run.
    claim_ids : list of str
        Ids of the ledger rows this experiment owns, in its order.
    figures : list of dict
        ``{"path": str, "caption": str}``, paths relative to the ledger's folder.
    error : str
        ``"ExceptionType: message"`` of a failure (``""`` otherwise).
    traceback : str
        Its full traceback (``""`` otherwise).
    """

    status: str
    started: str
    finished: str = ""
    seconds: float = math.nan
    quick: bool = False
    package_version: str = ""
    claim_ids: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    error: str = ""
    traceback: str = ""


@dataclass
class Ledger:
    """Contents of ``claims.json``.

    Attributes
    ----------
    registered : list of str
        The experiments the package registers, in order; the ledger is
        complete when each has status ``"ok"`` and the last run finished.
    run : dict
        The last run that wrote the ledger: ``started``/``finished`` (ISO
        8601 UTC), ``state`` (one of :data:`RUN_STATES`), ``requested`` (the
        experiments it ran, in order), ``quick``, ``package_version``.
    experiments : dict
        Experiment name → :class:`ExperimentRecord` of its last attempt,
        in the order of ``registered`` (names no longer registered last).
    claims : list of Claim
        In the order of ``experiments``, each experiment's in its own order.
    """

    registered: list
    run: dict
    experiments: dict = field(default_factory=dict)
    claims: list = field(default_factory=list)

    @property
    def complete(self):
        """Whether the last run finished and every registered experiment is ``"ok"``."""
        return self.run.get("state") == "finished" and all(
            name in self.experiments and self.experiments[name].status == "ok"
            for name in self.registered
        )

    def stale(self):
        """Experiments whose record predates the last run (not re-run by it), in order."""
        start = self.run.get("started", "")
        return [name for name, rec in self.experiments.items() if rec.started < start]


def _row(claim):
    return {k: _json_number(v) for k, v in asdict(claim).items()}


def write_ledger(ledger, path):
    """Write ``ledger`` to ``path`` as JSON, atomically (all or nothing).

    The document is ``{"format", "complete", "registered", "run",
    "experiments", "claims"}``; ``claims`` is the list of claim rows (the
    fields of :class:`Claim`). Non-finite numbers are written as the
    strings ``"inf"``, ``"-inf"``, ``"nan"``.

    Parameters
    ----------
    ledger : Ledger
    path : path-like
    """
    doc = {
        "format": LEDGER_FORMAT,
        "complete": ledger.complete,
        "registered": list(ledger.registered),
        "run": dict(ledger.run),
        "experiments": {
            name: {k: _json_number(v) for k, v in asdict(rec).items()}
            for name, rec in ledger.experiments.items()
        },
        "claims": [_row(c) for c in ledger.claims],
    }
    write_text_atomic(path, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")


def _float(x):
    return float(x) if isinstance(x, (int, float, str)) else math.nan


def read_ledger(path):
    """Read a ledger written by :func:`write_ledger`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Ledger or None
        None if ``path`` does not exist.

    Raises
    ------
    ValueError
        If the file is not such a ledger (invalid JSON, another format, or
        rows that do not match the claims' record); the message names the
        file and the problem.
    """
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a readable claims ledger: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != LEDGER_FORMAT:
        raise ValueError(
            f"{path} is not a claims ledger of format {LEDGER_FORMAT!r} (an older "
            "version's or another file): move it away or write to another folder"
        )
    try:
        record_names = {f.name for f in fields(ExperimentRecord)}
        experiments = {}
        for name, rec in doc["experiments"].items():
            rec = {k: v for k, v in rec.items() if k in record_names}
            rec["seconds"] = _float(rec.get("seconds"))
            experiments[name] = ExperimentRecord(**rec)
        claims = []
        for row in doc["claims"]:
            row = dict(
                row, value=_float(row["value"]), tolerance=_float(row["tolerance"])
            )
            claims.append(Claim(**row))
        return Ledger(list(doc["registered"]), dict(doc["run"]), experiments, claims)
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise ValueError(f"{path} is a damaged claims ledger: {exc!r}") from None
