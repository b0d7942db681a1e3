"""Drake LeafSystems of the time-domain side (thesis Ch. 4–8).

* :class:`OperatorDampingEstimator` — minimum available operator damping
  ``P``, eqs. (4.2)–(4.3), as a periodic discrete update.
* :func:`MakeNeedlePlant` / :func:`AddNeedlePlant` — the RP2R robot–needle
  ``MultibodyPlant`` of Fig. 8.4(a), eq. (8.14), with :class:`NeedleParams`,
  :class:`NeedlePlantHandles` and the :class:`NodeSpringTissue` springs.
* :class:`NeedleTissueInteraction` — the FE tissue, stick–slip cutting,
  bevel-tip forces (8.17)–(8.18) and shaft friction (8.15) of §8.6, with
  :class:`TipTargetingController` and :class:`NeedlePoseSensor`.
* :class:`StabilityObserver`, :class:`GainScheduler`,
  :class:`ScheduledMasterController` — the real-time BIAS stability
  observer and adaptive gain schedule of §9.2.1 (§3.6, §4.6), for the
  position–position (:class:`ScheduledPositionPositionParams`) and
  force–position (:class:`ScheduledForcePositionParams`) laws.
* :class:`OnlineEstimator` — any ch. 7 contact estimator as a periodic
  update, :class:`EstimateUncertainty` — the standard deviations of its
  Kelvin–Voigt estimate for the stability observer;
  :class:`NoisyQuantizingSampler` — seeded noisy quantised sensors;
  :class:`SwitchingContactEnvironment`, :class:`DeflatingKelvinVoigtEnvironment`
  — time-varying contact materials (§7.6.5, §7.4.5).
* :class:`PassivityObserver`, :class:`PassivityController`,
  :class:`TwoPortPassivityController` — time-domain passivity observers and
  controllers (Hannaford & Ryu 2002; Ryu, Artigas & Preusche 2010), with
  their ``Add*`` helpers.
"""

from .estimate_uncertainty import EstimateUncertainty, EstimateUncertaintyParams
from .estimators import OnlineEstimator
from .needle import (
    AddNeedlePlant,
    MakeNeedlePlant,
    NeedleParams,
    NeedlePlantHandles,
    NodeSpringTissue,
)
from .needle_tissue import (
    BevelTipParams,
    InteractionParams,
    NeedlePoseSensor,
    NeedleTissueInteraction,
    ShaftFrictionParams,
    TipTargetingController,
    TipTargetingParams,
)
from .operator_damping import OperatorDampingEstimator, OperatorDampingEstimatorParams
from .passivity import (
    AddPassivityController,
    AddPassivityObserver,
    AddTwoPortPassivityControl,
    PassivityController,
    PassivityControllerParams,
    PassivityObserver,
    PassivityObserverParams,
    TwoPortPassivityController,
    TwoPortPassivityControllerParams,
)
from .sensors import NoisyQuantizingSampler, SensorParams
from .stability_observer import (
    GainScheduler,
    GainSchedulerParams,
    ScheduledForcePositionParams,
    ScheduledMasterController,
    ScheduledPositionPositionParams,
    StabilityObserver,
    StabilityObserverParams,
)
from .varying_environments import (
    DeflatingKelvinVoigtEnvironment,
    SwitchingContactEnvironment,
)

__all__ = [
    "AddNeedlePlant",
    "AddPassivityController",
    "AddPassivityObserver",
    "AddTwoPortPassivityControl",
    "BevelTipParams",
    "DeflatingKelvinVoigtEnvironment",
    "EstimateUncertainty",
    "EstimateUncertaintyParams",
    "GainScheduler",
    "GainSchedulerParams",
    "InteractionParams",
    "MakeNeedlePlant",
    "NeedleParams",
    "NeedlePlantHandles",
    "NeedlePoseSensor",
    "NeedleTissueInteraction",
    "NodeSpringTissue",
    "NoisyQuantizingSampler",
    "OnlineEstimator",
    "OperatorDampingEstimator",
    "OperatorDampingEstimatorParams",
    "PassivityController",
    "PassivityControllerParams",
    "PassivityObserver",
    "PassivityObserverParams",
    "ScheduledForcePositionParams",
    "ScheduledMasterController",
    "ScheduledPositionPositionParams",
    "SensorParams",
    "ShaftFrictionParams",
    "StabilityObserver",
    "StabilityObserverParams",
    "SwitchingContactEnvironment",
    "TipTargetingController",
    "TipTargetingParams",
    "TwoPortPassivityController",
    "TwoPortPassivityControllerParams",
]
