"""Watch a needle insertion in Meshcat in real time (the ``teleop-drake needle --meshcat`` command).

An application beside the CLI, like :mod:`teleop_drake.live`: it builds
:func:`~teleop_drake.diagrams.needle_insertion.MakeNeedleInsertionDiagram`
with its Meshcat scene (the needle's visual geometry through
``MeshcatVisualizer``, the deformed FE tissue and the cut path through
:class:`~teleop_drake.systems.needle_meshcat.TissueMeshcatDrawer`) and
advances a Simulator at a target real-time rate.
"""

from dataclasses import replace

from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from teleop_drake.diagrams.needle_insertion import MakeNeedleInsertionDiagram
from teleop_drake.validation import check_real

__all__ = ["watch_insertion"]


def watch_insertion(
    config, duration, *, meshcat=None, realtime_rate=1.0, accuracy=1e-3
):
    """Run an insertion in Meshcat at ``realtime_rate`` (the ``teleop-drake needle`` command).

    Parameters
    ----------
    config : NeedleInsertionConfig
        The insertion; drawn in Meshcat whatever ``config.meshcat`` says.
    duration : float
        Simulated time (s), > 0.
    meshcat : pydrake.geometry.Meshcat, optional
        Where to draw (default: a new ``StartMeshcat()``).
    realtime_rate : float
        ``Simulator.set_target_realtime_rate`` (≥ 0; 1 is real time, 0 as
        fast as possible).
    accuracy : float
        Error-control accuracy of the RK3 integrator (as
        :func:`~teleop_drake.diagrams.needle_insertion.simulate_insertion`).

    Returns
    -------
    (Diagram, NeedleInsertionHandles, Simulator)
        The diagram, its handles (``handles.meshcat``) and the simulator at
        ``duration``; ``handles.record(simulator.get_context(), duration)``
        gives the logs.
    """

    duration = check_real("duration", duration, low=0.0, strict=True, unit="s")
    rate = check_real("realtime_rate", realtime_rate, low=0.0, unit="1")
    diagram, handles = MakeNeedleInsertionDiagram(
        replace(config, meshcat=True), meshcat=meshcat
    )
    sim = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3",
            accuracy=accuracy,
            max_step_size=handles.time_step,
            use_error_control=True,
            target_realtime_rate=rate,
        ),
        sim,
    )
    sim.Initialize()
    sim.AdvanceTo(duration)
    return diagram, handles, sim
