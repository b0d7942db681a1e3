"""One run path for every diagram: ``simulate(diagram, handles, duration) -> SimulationResult``.

Every diagram factory of this package returns ``(diagram, handles)`` whose
handles follow the :class:`SimulationHandles` protocol, so one function runs
any of them (the registry in :mod:`teleop_drake.diagrams.registry` lists them)
and one result type holds what a run produced.

The handles protocol
--------------------
``time_step`` : float
    The controller (sample) period ``T`` (s); the fixed integration step is
    ``T / substeps`` and the divergence check runs every ``check_every · T``.
``initialize_context`` : callable or None
    ``initialize_context(root_context)`` writes what a new context needs
    (e.g. the parameters of a symbolic contact law) before the run.
``monitored_signals`` : tuple of (str, int)
    ``(signal name, row)`` of the positions (m) whose growth the bounded-run
    verdict judges (:func:`growth_verdict`).
``monitored_positions(root_context) -> ndarray``
    The positions (m, or rad for a joint) checked against
    ``divergence_limit``; a non-finite entry also ends the run.
``record(root_context, end_time) -> Record``
    The logged signals of the run that ended at ``end_time`` (s), named,
    with units.
``divergence_monitor`` (optional) : DivergenceMonitor or None
    A monitor system in the diagram (:func:`AddDivergenceMonitor`); used
    when its period is ``check_every · T``.

:class:`TeleoperatorRecord` implements the last three for handles holding
``master``/``slave`` plants (state ``[x, v]``) and the four standard
teleoperation loggers.

Divergence is a Drake termination: at the first check (every ``check_every``
samples, and at the end) that finds a monitored position beyond the limit,
``EventStatus.ReachedTermination`` is returned by the diagram's
:class:`DivergenceMonitor` (a periodic publish event, no per-step cost) or,
for handles without one, by a ``Simulator`` monitor (a Python call per
step), so a
diverging simulation is a result (``status = "unstable"``, ``message =
"unstable at t = … s"``), not a crash. A bounded run ends ``"completed"`` with
a :func:`growth_verdict` of its monitored positions, so a slowly growing
oscillation is reported as such.
"""

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    GetIntegrationSchemes,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import EventStatus

from teleop_drake.systems.divergence_monitor import (
    AddDivergenceMonitor,
    DivergenceMonitor,
)
from teleop_drake.validation import check_real

__all__ = [
    "AddDivergenceMonitor",
    "DivergenceMonitor",
    "Record",
    "Signal",
    "SimulationHandles",
    "SimulationResult",
    "TeleoperatorRecord",
    "growth_verdict",
    "last_sample_time",
    "simulate",
]

# growth_verdict: the last half of the record in 8 windows; a growth of the
# positions' envelope by more than 1.5x over that half is "growing" (a
# sinusoid's window maxima vary by less than this once a window holds a period)
VERDICT_WINDOWS = 8
VERDICT_FRACTION = 0.5
VERDICT_FACTOR = 1.5
DEFAULT_CHECK_EVERY = 50  # samples between divergence checks (50 ms at 1 kHz)


@dataclass
class Signal:
    """A logged signal on the record's time base.

    Attributes
    ----------
    values : ndarray, shape (n,) or (k, n)
        Samples (one row per component).
    units : tuple of str
        Unit of each component.
    components : tuple of str
        Name of each component (``()`` for a scalar signal).
    """

    values: np.ndarray
    units: tuple
    components: tuple = ()

    @classmethod
    def of(cls, values, units, components=()):
        """A signal from ``values``, ``units`` and ``components``.

        ``units`` is one str for every row; ``components`` names the rows.
        """
        values = np.asarray(values)
        rows = 1 if values.ndim < 2 else values.shape[0]
        units = (units,) * rows if isinstance(units, str) else tuple(units)
        return cls(values, units, tuple(components))

    def rows(self):
        """The components as ``[(label, unit, values (n,))]``."""
        v = np.atleast_2d(self.values)
        names = self.components or ("",) * v.shape[0]
        return [
            (name, unit, row)
            for name, unit, row in zip(names, self.units, v, strict=True)
        ]


@dataclass
class Record:
    """What ``handles.record`` returns.

    Attributes
    ----------
    time : ndarray, shape (n,)
        Sample times (s).
    signals : dict
        ``name → Signal`` on ``time``.
    extras : dict
        Anything on another time base or not a signal (e.g. estimator
        traces, tissue snapshots), by name.
    """

    time: np.ndarray
    signals: dict
    extras: dict = field(default_factory=dict)


@runtime_checkable
class SimulationHandles(Protocol):
    """The handles protocol :func:`simulate` relies on (module docstring)."""

    time_step: float
    initialize_context: object
    monitored_signals: tuple

    def monitored_positions(self, root_context):
        """Positions checked against the divergence limit (m) in the run's ``root_context``."""

    def record(self, root_context, end_time):
        """The run's :class:`Record` from ``root_context``, which ended at ``end_time`` (s)."""


class TeleoperatorRecord:
    """The protocol's methods for handles with master/slave plants and the four standard loggers.

    Needs ``master``, ``slave`` (continuous state ``[x, v]``) and
    ``master_log`` ``[x, v, Fh]``, ``slave_log`` ``[x, v]``,
    ``environment_log`` ``f_env`` and ``command_log`` ``[um, us]``.
    """

    monitored_signals = (("master", 0), ("slave", 0))

    def monitored_positions(self, root_context):
        """``[x_m, x_s]`` (m) in the run's ``root_context``."""
        return np.array(
            [
                p.GetMyContextFromRoot(root_context)
                .get_continuous_state_vector()
                .GetAtIndex(0)
                for p in (self.master, self.slave)
            ]
        )

    def record(self, root_context, end_time):
        """Signals ``master``, ``slave``, ``environment_force``, ``commands``.

        As logged in ``root_context``, all samples (``end_time`` is unused).
        """
        logs = [
            lg.FindLog(root_context)
            for lg in (
                self.master_log,
                self.slave_log,
                self.environment_log,
                self.command_log,
            )
        ]
        return Record(
            logs[0].sample_times().copy(),
            {
                "master": Signal.of(
                    logs[0].data().copy(), ("m", "m/s", "N"), ("x", "v", "Fh")
                ),
                "slave": Signal.of(logs[1].data().copy(), ("m", "m/s"), ("x", "v")),
                "environment_force": Signal.of(logs[2].data()[0].copy(), "N"),
                "commands": Signal.of(logs[3].data().copy(), ("N", "N"), ("um", "us")),
            },
        )


@dataclass
class SimulationResult:
    """What one :func:`simulate` run produced.

    Attributes
    ----------
    status : str
        ``"completed"`` or ``"unstable"``.
    message : str
        ``""`` or ``"unstable at t = … s"`` (with the reason if a block or
        the integrator stopped the run).
    time : ndarray, shape (n,)
        Sample times (s); also available as ``t``.
    signals : dict
        ``name → Signal``; ``result.<name>`` is ``signals[name].values``.
    verdict : str
        :func:`growth_verdict` of the monitored positions for a completed
        run; the message for an unstable one.
    growth_rate : float
        Fitted growth rate of the monitored positions' envelope (1/s), ``nan``
        if not judged.
    extras : dict
        Data on other time bases; ``result.<name>`` is ``extras[name]``.
    divergence_time : float
        When the run was found unstable (s), ``nan`` if completed.
    wall_time, cpu_time : float
        Wall-clock and process CPU seconds spent advancing the simulator.
    steps, derivative_evaluations : int
        Integrator statistics.
    """

    status: str
    message: str
    time: np.ndarray
    signals: dict
    verdict: str = ""
    growth_rate: float = math.nan
    extras: dict = field(default_factory=dict)
    divergence_time: float = math.nan
    wall_time: float = 0.0
    cpu_time: float = 0.0
    steps: int = 0
    derivative_evaluations: int = 0

    def __getattr__(self, name):
        if name == "t":
            return self.time
        d = self.__dict__
        if "signals" in d and name in d["signals"]:
            return d["signals"][name].values
        if "extras" in d and name in d["extras"]:
            return d["extras"][name]
        raise AttributeError(f"SimulationResult has no signal or attribute {name!r}")

    def columns(self):
        """``[(header, values (n,))]``: time, then every signal component with its unit."""
        cols = [("t [s]", self.time)]
        for name, sig in self.signals.items():
            for comp, unit, row in sig.rows():
                cols.append(
                    (f"{name}.{comp} [{unit}]" if comp else f"{name} [{unit}]", row)
                )
        return cols

    def to_csv(self, path):
        """Write :meth:`columns` to ``path`` (CSV, one row per sample); returns the path."""
        path = Path(path)
        cols = self.columns()
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([f"# status: {self.status}; {self.verdict or self.message}"])
            w.writerow([h for h, _ in cols])
            w.writerows(
                zip(
                    *(np.broadcast_to(v, self.time.shape).tolist() for _, v in cols),
                    strict=True,
                )
            )
        return path

    def plot(self, signals=None, fig=None):
        """One panel per signal against time (default: the first four signals).

        Parameters
        ----------
        signals : sequence of str or None
            Signal names, one panel each.
        fig : matplotlib Figure or None
            Drawn into (a new figure if ``None``).

        Returns
        -------
        matplotlib Figure
        """
        import matplotlib.pyplot as plt

        names = list(signals) if signals is not None else list(self.signals)[:4]
        unknown = [n for n in names if n not in self.signals]
        if unknown or not names:
            raise ValueError(
                f"signals must be names of {sorted(self.signals)}; got {names!r}"
            )
        fig = fig or plt.figure(figsize=(7.0, 1.9 * len(names) + 0.6))
        axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
        for ax, name in zip(axes, names, strict=True):
            rows = self.signals[name].rows()
            for comp, unit, row in rows:
                ax.plot(
                    self.time,
                    np.broadcast_to(row, self.time.shape),
                    label=f"{comp} ({unit})" if comp else unit,
                )
            units = sorted({u for _, u, _ in rows})
            ax.set_ylabel(f"{name}\n({', '.join(units)})")
            if len(rows) > 1:
                ax.legend(loc="upper right", fontsize="small")
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t (s)")
        axes[0].set_title(
            f"{self.status}: {self.verdict or self.message}", fontsize="small"
        )
        fig.tight_layout()
        return fig


def growth_verdict(t, positions):
    """Growth of the positions' envelope over the last part of a bounded record.

    The last ``VERDICT_FRACTION`` of the record is cut into
    ``VERDICT_WINDOWS`` windows; the envelope ``e_i`` of a window is
    ``max |x − x̄|`` over the positions (``x̄``: their mean over that part), and
    ``σ`` is the least-squares slope of ``ln e_i`` against the window centres.
    The verdict is "growing" if ``e^{σ S}`` (``S`` the span of the centres)
    exceeds ``VERDICT_FACTOR``, "decaying" if it is below its inverse,
    "bounded" otherwise.

    Parameters
    ----------
    t : array_like, shape (n,)
        s.
    positions : array_like, shape (k, n)
        m.

    Returns
    -------
    (str, float)
        The verdict sentence and ``σ`` (1/s; ``nan`` if not judged).
    """
    t = np.asarray(t, dtype=float)
    x = np.atleast_2d(np.asarray(positions, dtype=float))
    start = int(t.size * (1.0 - VERDICT_FRACTION))
    n = (t.size - start) // VERDICT_WINDOWS
    if n < 2:
        return f"too short to judge growth ({t.size} samples)", math.nan
    tail = x[:, start : start + n * VERDICT_WINDOWS]
    dev = np.abs(tail - tail.mean(axis=1, keepdims=True)).max(axis=0)
    env = dev.reshape(VERDICT_WINDOWS, n).max(axis=1)
    if not np.all(np.isfinite(env)):
        return "not finite", math.nan
    if env.max() <= 1e-12 * max(1.0, float(np.abs(tail).max())):
        return "at rest over the last part of the record", 0.0
    centres = (
        t[start : start + n * VERDICT_WINDOWS].reshape(VERDICT_WINDOWS, n).mean(axis=1)
    )
    rate = float(np.polyfit(centres, np.log(np.maximum(env, env.max() * 1e-300)), 1)[0])
    span = float(centres[-1] - centres[0])
    factor = math.exp(rate * span)
    where = f"over the last {t[-1] - t[start]:.3g} s"
    if factor > VERDICT_FACTOR:
        doubling = math.log(2.0) / rate
        return (
            f"growing: the position envelope grows x{factor:.3g} {where} "
            f"(σ = {rate:.3g} 1/s, doubling every {doubling:.3g} s)"
        ), rate
    if factor < 1.0 / VERDICT_FACTOR:
        return (
            f"decaying: the position envelope shrinks x{factor:.3g} {where} (σ = {rate:.3g} 1/s)",
            rate,
        )
    return (
        f"bounded: the position envelope changes x{factor:.3g} {where} (σ = {rate:.3g} 1/s)",
        rate,
    )


def last_sample_time(duration, time_step):
    """The last sample instant ``N T ≤ duration``, ``N = ⌊duration / T⌋`` (s).

    The family wrappers (``simulate_haptic`` …) run ``simulate`` to it, so a
    run covers whole controller periods.

    Parameters
    ----------
    duration : float
        s (> 0).
    time_step : float
        Sample period ``T`` (s).

    Raises
    ------
    ValueError
        A ``duration`` that is not a finite positive number.
    """
    duration = check_real("duration", duration, low=0.0, strict=True, unit="s")
    return math.floor(duration / time_step + 1e-9) * time_step


def _count(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer ≥ 1; got {value!r}")
    return int(value)


def simulate(
    diagram,
    handles,
    duration,
    *,
    integration_scheme="runge_kutta3",
    accuracy=None,
    substeps=1,
    divergence_limit=1.0,
    initial_state=None,
    check_every=None,
    min_step_size=None,
):
    """Simulate any diagram of this package for ``duration`` s.

    Parameters
    ----------
    diagram, handles
        From a ``Make*Diagram`` factory; ``handles`` follows
        :class:`SimulationHandles`.
    duration : float
        End time (s, finite, > 0).
    integration_scheme : str
        A Drake integrator (``GetIntegrationSchemes()``). The default
        fixed-step RK3 with ``h = T`` takes one step per controller period
        (~1e-8 relative accuracy at 1 kHz for the teleoperation loop).
    accuracy : float or None
        If given (> 0), error-controlled integration at this accuracy with
        maximum step ``T / substeps``; otherwise a fixed step ``T / substeps``.
    substeps : int
        Integration steps per period (≥ 1).
    divergence_limit : float
        |position| (m) beyond which the run is declared unstable and stopped
        (finite, > 0).
    initial_state : dict or None
        ``{handle name: continuous state}``, e.g. ``{"slave": [x, v]}``.
    check_every : int or None
        Samples between divergence checks (≥ 1): the reported time is within
        ``check_every · T`` after a position first left the limit. ``None``:
        the period of ``handles.divergence_monitor`` if there is one, else
        ``DEFAULT_CHECK_EVERY`` (50).
    min_step_size : float or None
        Smallest error-controlled step (s, > 0). A diverging run makes error
        control shrink the step without bound; a step below this size ends
        the run as unstable.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        A parameter outside its range (named in the message).
    """
    duration = check_real("duration", duration, low=0.0, strict=True, unit="s")
    if accuracy is not None:
        accuracy = check_real(
            "accuracy", accuracy, low=0.0, strict=True, unit="relative"
        )
    limit = check_real(
        "divergence_limit", divergence_limit, low=0.0, strict=True, unit="m"
    )
    min_step = (
        None
        if min_step_size is None
        else check_real("min_step_size", min_step_size, low=0.0, strict=True, unit="s")
    )
    T = float(handles.time_step)
    built_in = getattr(handles, "divergence_monitor", None)
    if check_every is None:
        check_every = (
            DEFAULT_CHECK_EVERY
            if built_in is None
            else round(built_in.check_period / T)
        )
    substeps, check_every = (
        _count("substeps", substeps),
        _count("check_every", check_every),
    )
    if integration_scheme not in GetIntegrationSchemes():
        raise ValueError(
            f"integration_scheme must be one of {GetIntegrationSchemes()}; "
            f"got {integration_scheme!r}"
        )
    sim = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme=integration_scheme,
            max_step_size=T / substeps,
            use_error_control=accuracy is not None,
            accuracy=accuracy if accuracy is not None else 1e-4,
        ),
        sim,
    )
    if min_step is not None:
        integrator = sim.get_mutable_integrator()
        integrator.set_requested_minimum_step_size(min_step)
        integrator.set_throw_on_minimum_step_size_violation(True)
    ctx = sim.get_mutable_context()
    if handles.initialize_context is not None:
        handles.initialize_context(ctx)
    use_built_in = (
        built_in is not None
        and abs(built_in.check_period - check_every * T) <= 1e-9 * T
    )
    if (
        built_in is not None
    ):  # disabled (limit ∞) when the Simulator monitor checks instead
        built_in.set_limit(
            built_in.GetMyMutableContextFromRoot(ctx),
            limit if use_built_in else math.inf,
        )
    for name, value in (initial_state or {}).items():
        sub = getattr(handles, name, None)
        if sub is None or not hasattr(sub, "GetMyMutableContextFromRoot"):
            raise ValueError(
                f"initial_state[{name!r}]: the handles have no system {name!r}"
            )
        sub_ctx = sub.GetMyMutableContextFromRoot(ctx)
        n = sub_ctx.num_continuous_states()
        try:
            x0 = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(
                f"initial_state[{name!r}] must be {n} real numbers; got {value!r}"
            ) from None
        if x0.size != n or not np.all(np.isfinite(x0)):
            raise ValueError(
                f"initial_state[{name!r}] must be {n} finite numbers "
                f"(the continuous state of {name!r}); got {value!r}"
            )
        sub_ctx.SetContinuousState(x0)

    def diverged(root):
        x = handles.monitored_positions(root)
        return not np.all(np.isfinite(x)) or bool(np.any(np.abs(x) > limit))

    # The check runs at t = j · check_every · T. The monitor is called after
    # every step, so it only counts steps until a check is due (returning
    # None is Drake's "did nothing"): with a fixed step
    # T / substeps a check is due every check_every · substeps steps, with
    # error control the time is read at every step.
    chunk = check_every * T
    tol = 1e-9 * T
    per_check = 1 if accuracy is not None else check_every * substeps
    checks = {"steps": 0, "next": 1, "at": None}

    def monitor(root):
        checks["steps"] += 1
        if checks["steps"] < per_check:
            return None
        t = root.get_time()
        if t + tol < checks["next"] * chunk:
            return None
        checks["steps"] = 0
        checks["next"] = math.floor((t + tol) / chunk) + 1
        if diverged(root):
            checks["at"] = t
            return EventStatus.ReachedTermination(diagram, "diverged")
        return None

    message = ""
    t0, c0 = time.perf_counter(), time.process_time()
    with np.errstate(all="ignore"):
        sim.Initialize()
        if not use_built_in:
            sim.set_monitor(
                monitor
            )  # after Initialize: count the steps of the run only
        try:
            status = sim.AdvanceTo(duration)
            if (
                use_built_in
                and status.reason() == status.ReturnReason.kReachedTerminationCondition
            ):
                checks["at"] = ctx.get_time()
            if checks["at"] is None and diverged(ctx):
                checks["at"] = ctx.get_time()
            if checks["at"] is not None:
                message = f"unstable at t = {checks['at']:.4g} s"
        except (RuntimeError, ValueError) as error:
            now = checks["at"] = ctx.get_time()
            if min_step is not None and "step" in str(error).lower():
                message = f"unstable at t = {now:.4g} s (integration step below {min_step:g} s)"
            elif diverged(ctx):
                # a block refusing non-finite signals between checks
                message = f"unstable at t ≈ {now:.4g} s ({error})"
            else:
                raise
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    with np.errstate(all="ignore"):
        rec = handles.record(sim.get_context(), duration)
    status = "unstable" if message else "completed"
    if message:
        verdict, rate = message, math.nan
    else:
        with np.errstate(all="ignore"):
            pos = [
                np.atleast_2d(rec.signals[name].values)[row]
                for name, row in handles.monitored_signals
            ]
            verdict, rate = growth_verdict(
                rec.time[: min(p.size for p in pos)],
                [p[: min(q.size for q in pos)] for p in pos],
            )
    integ = sim.get_integrator()
    return SimulationResult(
        status=status,
        message=message,
        time=rec.time,
        signals=rec.signals,
        verdict=verdict,
        growth_rate=rate,
        extras=rec.extras,
        divergence_time=math.nan if checks["at"] is None else float(checks["at"]),
        wall_time=wall,
        cpu_time=cpu,
        steps=int(integ.get_num_steps_taken()),
        derivative_evaluations=int(integ.get_num_derivative_evaluations()),
    )
