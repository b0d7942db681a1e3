"""Drake blocks of the time-domain side (thesis ch. 2–9) and their ``Add*``/``Make*`` builders.

One module per physical part; every block takes a dataclass of parameters
with units. The names below are re-exported here (imported on first use).

* :mod:`~teleop_drake.systems.manipulators` — master and slave 1-DOF plants,
  eqs. (2.3)–(2.4), (5.24): :func:`MakeMasterPlant`, :func:`MakeSlavePlant`,
  :func:`MakeMasterManipulator`, :func:`MakeSlaveManipulator`,
  :func:`MakeHandForceSensor`, :class:`ManipulatorConfig`, :class:`OperatorConfig`.
* :mod:`~teleop_drake.systems.controllers` — the four-channel controller of
  fig. 2.3, §5.5.1: :func:`MakeFourChannelController`,
  :func:`AddFourChannelController`, :class:`TunableFourChannelController`.
* :mod:`~teleop_drake.systems.environments` — Kelvin–Voigt (7.16) and
  Hunt–Crossley (7.26) contact: :class:`KelvinVoigtEnvironment`,
  :class:`HuntCrossleyEnvironment` (and their ``_`` templates),
  :class:`KelvinVoigtConfig`, :class:`HuntCrossleyConfig`, the ``C++``
  symbolic forms :func:`MakeSymbolicKelvinVoigtEnvironment`,
  :func:`MakeSymbolicHuntCrossleyEnvironment`,
  :func:`SetSymbolicEnvironmentParameters`.
* :mod:`~teleop_drake.systems.varying_environments` — time-varying materials
  (§7.6.5, §7.4.5): :class:`SwitchingContactEnvironment`,
  :class:`DeflatingKelvinVoigtEnvironment`.
* :mod:`~teleop_drake.systems.communication` — delay lines between discrete
  controllers: :func:`AddDelayLine`, :func:`AddMeasurementChannel`,
  :class:`VariableDelayLine`, :class:`JitteryDelayLine`,
  :func:`AddJitteryDelayLine`, :class:`JitteryDelayConfig`, :class:`DelaySchedule`.
* :mod:`~teleop_drake.systems.wave_variable` — the wave-variable benchmark,
  eqs. (5.26)–(5.28): :class:`WaveVariableMaster`, :class:`WaveVariableSlave`,
  :func:`MakeWaveVariableMasterDiagram`, :func:`MakeWaveVariableSlaveDiagram`,
  :func:`AddWaveVariableController`, :class:`WaveVariableController`,
  :class:`WaveVariableConfig`.
* :mod:`~teleop_drake.systems.ports` — the teleoperator port contract and
  named-port wrappers: :func:`MakeNamedPortDiagram`, :func:`MakeConstantSource`,
  :func:`MakeSignalRouter`, :func:`MakeSignalBundle`, :func:`ConnectInputsByName`.
* :mod:`~teleop_drake.systems.sampling` — the sampled virtual wall of §6.3:
  :func:`MakeVirtualWall` (its parameters and difference equations are the numpy
  :mod:`teleop_drake.haptics.wall`).
* :mod:`~teleop_drake.systems.probe` — the ch. 7 contact probe's reference and PID
  blocks: :class:`ProbeReference`, :class:`ProbeTrajectoryConfig`,
  :class:`ProbeControllerConfig`.
* :mod:`~teleop_drake.systems.sensors` — seeded noisy quantised sensors
  (§7.4.4): :class:`NoisyQuantizingSampler`, :func:`AddNoisyQuantizingSampler`,
  :class:`SensorConfig`.
* :mod:`~teleop_drake.systems.operator_damping` — minimum available operator
  damping, eqs. (4.2)–(4.3): :class:`OperatorDampingEstimator`,
  :class:`OperatorDampingEstimatorConfig`.
* :mod:`~teleop_drake.systems.estimators` — any ch. 7 contact estimator as a
  periodic update: :class:`OnlineEstimator`.
* :mod:`~teleop_drake.systems.estimate_uncertainty` — the standard deviations
  of a Kelvin–Voigt estimate: :class:`EstimateUncertainty`,
  :class:`EstimateUncertaintyConfig`.
* :mod:`~teleop_drake.systems.stability_observer` — the BIAS stability
  observer and gain schedule of §9.2.1 (§3.6, §4.6): :class:`StabilityObserver`,
  :class:`GainScheduler`, :class:`ScheduledMasterController` and their params.
* :mod:`~teleop_drake.systems.passivity` — the one-port time-domain
  passivity observer and controller (Hannaford & Ryu 2002):
  :class:`PassivityObserver`, :class:`PassivityController`,
  :func:`AddPassivityObserver`, :func:`AddPassivityController`;
  :mod:`~teleop_drake.systems.two_port_passivity` — the time-delay power
  network of a delayed teleoperator (Ryu, Artigas & Preusche 2010):
  :class:`TwoPortPassivityController`, :func:`AddTwoPortPassivityControl`;
  :mod:`~teleop_drake.systems.passivity_energy` — their settings
  (:class:`PassivityObserverConfig`, :class:`PassivityControllerConfig`,
  :class:`TwoPortPassivityControllerConfig`) and the numpy energy recursions.
* :mod:`~teleop_drake.systems.needle` — the RP2R robot–needle
  ``MultibodyPlant`` of fig. 8.4(a), eq. (8.14): :func:`MakeNeedlePlant`,
  :func:`AddNeedlePlant`, :class:`NeedleConfig`, :class:`NeedlePlantHandles`;
  its planar kinematics in :mod:`~teleop_drake.systems.needle_kinematics`,
  gauge presets in :mod:`~teleop_drake.systems.needle_presets`, linear node
  springs (:class:`NodeSpringTissue`) in
  :mod:`~teleop_drake.systems.node_spring_tissue`.
* :mod:`~teleop_drake.systems.needle_tissue` — FE tissue and stick–slip cutting
  of §8.6: :class:`NeedleTissueInteraction`, :func:`AddNeedleTissueForce`; its
  forces at one state in :mod:`~teleop_drake.systems.needle_tissue_evaluation`,
  the bevel-tip forces (8.17)–(8.18) and shaft friction (8.15) in
  :mod:`~teleop_drake.systems.needle_forces`, the cut rules in
  :mod:`~teleop_drake.systems.needle_cut_state`, :class:`TipTargetingController`
  and :class:`NeedlePoseSensor` in :mod:`~teleop_drake.systems.needle_control`,
  :class:`TissueMeshcatDrawer` in :mod:`~teleop_drake.systems.needle_meshcat`.
* :mod:`~teleop_drake.systems.divergence_monitor` — the Drake termination of a
  diverging run: :class:`DivergenceMonitor`, :func:`AddDivergenceMonitor`.
* :mod:`~teleop_drake.systems.visualization` — Meshcat drawing of a
  teleoperation run: :class:`TeleoperationMeshcatVisualizer`,
  :class:`MeshcatSceneConfig`.

Numpy helpers (force laws, kinematics, difference equations) stay in their
modules' ``__all__``.
"""

from teleop_drake._exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "communication": (
            "AddDelayLine",
            "AddJitteryDelayLine",
            "AddMeasurementChannel",
            "DelaySchedule",
            "JitteryDelayLine",
            "JitteryDelayConfig",
            "VariableDelayLine",
        ),
        "controllers": (
            "AddFourChannelController",
            "MakeFourChannelController",
            "TunableFourChannelController",
        ),
        "environments": (
            "HuntCrossleyEnvironment",
            "HuntCrossleyEnvironment_",
            "HuntCrossleyConfig",
            "KelvinVoigtEnvironment",
            "KelvinVoigtEnvironment_",
            "KelvinVoigtConfig",
            "MakeSymbolicHuntCrossleyEnvironment",
            "MakeSymbolicKelvinVoigtEnvironment",
            "SetSymbolicEnvironmentParameters",
        ),
        "estimate_uncertainty": ("EstimateUncertainty", "EstimateUncertaintyConfig"),
        "estimators": ("OnlineEstimator",),
        "manipulators": (
            "MakeHandForceSensor",
            "MakeMasterManipulator",
            "MakeMasterPlant",
            "MakeSlaveManipulator",
            "MakeSlavePlant",
            "ManipulatorConfig",
            "OperatorConfig",
        ),
        "needle": (
            "AddNeedlePlant",
            "MakeNeedlePlant",
            "NeedleConfig",
            "NeedlePlantHandles",
        ),
        "needle_control": (
            "NeedlePoseSensor",
            "TipTargetingController",
            "TipTargetingConfig",
        ),
        "needle_forces": ("BevelTipConfig", "ShaftFrictionConfig"),
        "needle_meshcat": ("TissueMeshcatDrawer",),
        "needle_tissue": (
            "AddNeedleTissueForce",
            "InteractionConfig",
            "NeedleTissueInteraction",
        ),
        "node_spring_tissue": ("NodeSpringTissue", "NodeSpringTissue_"),
        "operator_damping": (
            "OperatorDampingEstimator",
            "OperatorDampingEstimatorConfig",
        ),
        "passivity": (
            "AddPassivityController",
            "AddPassivityObserver",
            "PassivityController",
            "PassivityObserver",
        ),
        "passivity_energy": (
            "PassivityControllerConfig",
            "PassivityObserverConfig",
            "TwoPortPassivityControllerConfig",
        ),
        "ports": (
            "ConnectInputsByName",
            "MakeConstantSource",
            "MakeNamedPortDiagram",
            "MakeSignalBundle",
            "MakeSignalRouter",
        ),
        "probe": ("ProbeControllerConfig", "ProbeReference", "ProbeTrajectoryConfig"),
        "sampling": ("MakeVirtualWall",),
        "sensors": (
            "AddNoisyQuantizingSampler",
            "NoisyQuantizingSampler",
            "SensorConfig",
        ),
        "divergence_monitor": ("AddDivergenceMonitor", "DivergenceMonitor"),
        "stability_observer": (
            "GainScheduler",
            "GainSchedulerConfig",
            "ScheduledForcePositionConfig",
            "ScheduledMasterController",
            "ScheduledPositionPositionConfig",
            "StabilityObserver",
            "StabilityObserverConfig",
        ),
        "varying_environments": (
            "DeflatingKelvinVoigtEnvironment",
            "SwitchingContactEnvironment",
        ),
        "two_port_passivity": (
            "AddTwoPortPassivityControl",
            "TwoPortPassivityControl",
            "TwoPortPassivityController",
        ),
        "visualization": ("MeshcatSceneConfig", "TeleoperationMeshcatVisualizer"),
        "wave_variable": (
            "AddWaveVariableController",
            "MakeWaveVariableMasterDiagram",
            "MakeWaveVariableSlaveDiagram",
            "WaveVariableController",
            "WaveVariableMaster",
            "WaveVariableMaster_",
            "WaveVariableConfig",
            "WaveVariableSlave",
            "WaveVariableSlave_",
        ),
    },
)
