"""A Drake termination for diverging runs: :class:`DivergenceMonitor`.

The monitor of :func:`teleop_drake.diagrams.simulation.simulate`: a periodic
publish event that returns ``EventStatus.ReachedTermination`` when a monitored
position leaves ``±limit``.
"""

import math
import sys

from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, EventStatus, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = ["AddDivergenceMonitor", "DivergenceMonitor", "DivergenceMonitor_"]


@TemplateSystem.define(
    "DivergenceMonitor_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def DivergenceMonitor_(T):
    """Scalar types of :class:`DivergenceMonitor` (``float``, ``AutoDiffXd`` for ``Linearize``)."""

    class Impl(LeafSystem_[T]):
        """Ends a run when a monitored position leaves ``±limit``: a periodic publish event.

        Input ports ``state_0``, ``state_1``, … (sizes given); the monitored
        positions are the entries ``rows[i]`` of them (m). Every ``check_period`` s
        (from ``t = check_period``) the event returns
        ``EventStatus.ReachedTermination`` if a position is beyond the
        numeric parameter ``limit`` (m; default 1, :func:`simulate` writes
        its ``divergence_limit``) or not finite; one Python call per check,
        no cost per integration step. No output, so it never changes the
        dynamics (``Linearize`` of a diagram holding it is the diagram's).
        Its event times ``(j + 1) · check_period`` can differ from the controller
        ticks ``k T`` by an ulp, which splits off a step of ~1e-17 s (a
        round-off-level change, the same as the chunked ``AdvanceTo`` loop the
        teleoperation diagram had before); the step-counting ``Simulator``
        monitor adds no step.

        Parameters
        ----------
        sizes : sequence of int
            Sizes of the input ports.
        rows : sequence of int
            The monitored entry of each.
        check_period : float
            s (> 0).
        """

        def _construct(self, sizes, rows, check_period, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._sizes = [int(n) for n in sizes]
            self._rows = [int(r) for r in rows]
            self._inputs = [
                self.DeclareVectorInputPort(f"state_{i}", n)
                for i, n in enumerate(self._sizes)
            ]
            self._limit = self.DeclareNumericParameter(BasicVector_[T]([1.0]))
            self.check_period = float(check_period)
            self.DeclarePeriodicPublishEvent(
                self.check_period, self.check_period, self.Check
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._sizes, other._rows, other.check_period, converter=converter
            )

        def set_limit(self, context, limit):
            """Write ``limit`` (m) into this system's ``context``."""
            context.get_mutable_numeric_parameter(self._limit).SetAtIndex(
                0, float(limit)
            )

        def Check(self, context):
            """The periodic check (class docstring)."""
            limit = context.get_numeric_parameter(self._limit).GetAtIndex(0)
            for port, row in zip(self._inputs, self._rows, strict=True):
                x = port.Eval(context)[row]
                if not math.isfinite(x) or abs(x) > limit:
                    return EventStatus.ReachedTermination(self, "diverged")
            return EventStatus.DidNothing()

    return Impl


DivergenceMonitor = DivergenceMonitor_[None]
"""The ``float`` :class:`DivergenceMonitor_` (see its docstring).

``DivergenceMonitor(sizes, rows, check_period)``.
"""


def AddDivergenceMonitor(builder, states, check_period):
    """Add a :class:`DivergenceMonitor` named ``"divergence_monitor"`` watching ``states``.

    Parameters
    ----------
    builder : DiagramBuilder
    states : sequence of (OutputPort, int)
        Each port and the entry of it that is a position (m).
    check_period : float
        Check period (s), a multiple of the controller period.

    Returns
    -------
    DivergenceMonitor
    """
    monitor = builder.AddNamedSystem(
        "divergence_monitor",
        DivergenceMonitor(
            [p.size() for p, _ in states], [r for _, r in states], check_period
        ),
    )
    for i, (port, _) in enumerate(states):
        builder.Connect(port, monitor.get_input_port(i))
    return monitor
