"""Diagram factories returning ``(diagram, handles)`` (Drake tutorial style).

Every diagram runs through the one
:func:`~teleop_drake.diagrams.simulation.simulate`, which returns one
:class:`~teleop_drake.diagrams.simulation.SimulationResult`; the handles
protocol is documented in :mod:`~teleop_drake.diagrams.simulation`. The
names below are re-exported here (imported on first use).

* :mod:`~teleop_drake.diagrams.simulation` — the one run path:
  :func:`simulate`, :class:`SimulationResult`, :func:`AddDivergenceMonitor`.
* :mod:`~teleop_drake.diagrams.teleoperation` — the bilateral teleoperator of
  chs. 2–5: :func:`MakeTeleoperationDiagram`, :class:`TeleoperationConfig`,
  :class:`TeleoperationHandles`; its configuration
  (:mod:`~teleop_drake.diagrams.teleoperation_config`: :class:`TeleoperationConfig`,
  :class:`IntentConfig`, :class:`EnvironmentConfig`, :func:`four_channel_architecture`)
  and the named-port wiring every teleoperation diagram shares
  (:mod:`~teleop_drake.diagrams.teleoperator_wiring`).
* :mod:`~teleop_drake.diagrams.haptic_rendering` — the sampled haptic wall of
  ch. 6: :func:`MakeHapticRenderingDiagram`, :class:`HapticRenderingConfig`,
  :func:`simulate_haptic`.
* :mod:`~teleop_drake.diagrams.contact_probe` — the simulated contact-probe
  experiments of ch. 7: :func:`MakeContactProbeDiagram`,
  :class:`ContactProbeConfig`, :func:`simulate_contact`.
* :mod:`~teleop_drake.diagrams.needle_insertion` — the ch. 8 needle insertion
  loop of fig. 8.5: :func:`MakeNeedleInsertionDiagram`,
  :class:`NeedleInsertionConfig`, :func:`simulate_insertion`.
* :mod:`~teleop_drake.diagrams.adaptive_teleoperation` — online estimate →
  BIAS margin → gain under delay (§9.2.1):
  :func:`MakeAdaptiveTeleoperationDiagram`; its configuration
  :class:`AdaptiveTeleoperationConfig` is in
  :mod:`~teleop_drake.diagrams.adaptive_teleoperation_config` and its online
  stability monitor (:func:`AddBiasMonitor`) in
  :mod:`~teleop_drake.diagrams.adaptive_monitor`.
* :mod:`~teleop_drake.diagrams.haptic_passivity` and
  :mod:`~teleop_drake.diagrams.teleoperation_passivity` — the time-domain
  passivity benchmark: :func:`MakeHapticPassivityDiagram`,
  :func:`MakeTeleoperationPassivityDiagram`.
* :mod:`~teleop_drake.diagrams.live` — a live, tunable Meshcat view of a
  scenario: :func:`MakeLiveTeleoperationDiagram`, :func:`AddLiveSliders`.
* :mod:`~teleop_drake.diagrams.registry` — every diagram by name
  (:data:`DIAGRAMS`, :func:`MakeRegisteredDiagram`), for generic tests and
  ``teleop-drake graph NAME``.
* :mod:`~teleop_drake.diagrams.graphviz` — :func:`WriteDiagramGraphviz`.
"""

from teleop_drake._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "adaptive_monitor": ("AddBiasMonitor", "BiasMonitor"),
        "adaptive_teleoperation": (
            "AdaptiveTeleoperationHandles",
            "MakeAdaptiveTeleoperationDiagram",
            "simulate_adaptive_teleoperation",
        ),
        "adaptive_teleoperation_config": (
            "AdaptiveTeleoperationConfig",
            "FourChannelBenchmarkConfig",
            "SwitchingEnvironmentConfig",
        ),
        "contact_probe": (
            "ContactEnvironmentConfig",
            "ContactEstimatorConfig",
            "ContactProbeConfig",
            "ContactProbeHandles",
            "MakeContactProbeDiagram",
            "ProbeControllerConfig",
            "ProbeTrajectoryConfig",
            "simulate_contact",
        ),
        "graphviz": ("WriteDiagramGraphviz",),
        "haptic_rendering": (
            "DeviceModel",
            "HapticRenderingConfig",
            "HapticRenderingHandles",
            "MakeHapticRenderingDiagram",
            "MakeHapticSimulator",
            "simulate_haptic",
        ),
        "live": (
            "AddLiveSliders",
            "LiveHandles",
            "LiveOptions",
            "MakeLiveTeleoperationDiagram",
        ),
        "needle_insertion": (
            "MakeNeedleInsertionDiagram",
            "NeedleInsertionConfig",
            "NeedleInsertionHandles",
            "TissueBlockConfig",
            "simulate_insertion",
        ),
        "haptic_passivity": (
            "HapticPassivityConfig",
            "HapticPassivityHandles",
            "MakeHapticPassivityDiagram",
            "simulate_haptic_passivity",
        ),
        "teleoperation_passivity": (
            "MakeTeleoperationPassivityDiagram",
            "TeleoperationPassivityConfig",
            "TeleoperationPassivityHandles",
            "simulate_teleoperation_passivity",
        ),
        "registry": ("DIAGRAMS", "MakeRegisteredDiagram"),
        "simulation": (
            "AddDivergenceMonitor",
            "DivergenceMonitor",
            "Record",
            "Signal",
            "SimulationHandles",
            "SimulationResult",
            "TeleoperatorRecord",
            "simulate",
        ),
        "teleoperation": (
            "MakeTeleoperationDiagram",
            "TeleoperationHandles",
        ),
        "teleoperation_config": (
            "ARCHITECTURES",
            "EnvironmentConfig",
            "IntentConfig",
            "TeleoperationConfig",
            "four_channel_architecture",
            "intent_trajectory",
        ),
        "teleoperator_wiring": (
            "AddEnvironment",
            "AddMeasurementChannels",
            "AddOperatorSources",
            "AddTeleoperatorRecord",
            "MakeOperatorSources",
        ),
    },
)
