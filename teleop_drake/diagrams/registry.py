"""Named diagram factories, so generic tests and ``teleop-drake graph NAME`` cover every diagram.

Each entry maps a name to a zero-argument callable returning
``(diagram, handles)``; the handles follow the handles protocol of
:mod:`~teleop_drake.diagrams.simulation`, so
:func:`~teleop_drake.diagrams.simulation.simulate` runs every entry.
"""

from teleop_drake.diagrams.adaptive_teleoperation import (
    MakeAdaptiveTeleoperationDiagram,
)
from teleop_drake.diagrams.adaptive_teleoperation_config import (
    AdaptiveTeleoperationConfig,
)
from teleop_drake.diagrams.contact_probe import (
    ContactEnvironmentConfig,
    ContactProbeConfig,
    MakeContactProbeDiagram,
)
from teleop_drake.diagrams.haptic_passivity import (
    HapticPassivityConfig,
    MakeHapticPassivityDiagram,
)
from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
)
from teleop_drake.diagrams.needle_insertion import (
    MakeNeedleInsertionDiagram,
    NeedleInsertionConfig,
)
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)
from teleop_drake.diagrams.teleoperation_passivity import (
    MakeTeleoperationPassivityDiagram,
    TeleoperationPassivityConfig,
)
from teleop_drake.estimation.contact_config import ContactEstimatorConfig
from teleop_drake.systems.manipulators import OperatorConfig

__all__ = ["DIAGRAMS", "MakeRegisteredDiagram"]


def _teleop(**kw):
    return lambda: MakeTeleoperationDiagram(TeleoperationConfig(**kw), duration=10.0)


DIAGRAMS = {
    "teleoperation_free": _teleop(delay=0.1),
    "teleoperation_contact": _teleop(
        delay=0.1,
        environment=EnvironmentConfig(
            kind="kelvin_voigt", stiffness=2000.0, damping=5.0, wall_position=0.018
        ),
    ),
    "teleoperation_linear": _teleop(
        architecture="position_position",
        environment=EnvironmentConfig(kind="linear", stiffness=500.0, damping=2.0),
    ),
    "two_port_toc": _teleop(
        architecture="toc",
        environment=EnvironmentConfig(kind="port"),
        continuous_controller=True,
    ),
    "haptic_position_backward_difference": lambda: MakeHapticRenderingDiagram(
        HapticRenderingConfig()
    ),
    "haptic_velocity_tustin_held": lambda: MakeHapticRenderingDiagram(
        HapticRenderingConfig(
            sampling="velocity", method="tustin", operator=OperatorConfig()
        )
    ),
    # ch. 7: the §7.6 comparison (HC single/double stage, KV; rubber ball) and
    # the §7.6.5 palpation with the SP single stage.
    "contact_probe_rubber_ball": lambda: MakeContactProbeDiagram(ContactProbeConfig()),
    "contact_probe_palpation": lambda: MakeContactProbeDiagram(
        ContactProbeConfig(
            environment=ContactEnvironmentConfig.palpation(),
            duration=30.0,
            estimators=[
                ContactEstimatorConfig(
                    name="hc_single_stage_sp",
                    core="sprls",
                    reset_forgetting_on_perturbation=True,
                )
            ],
        )
    ),
    # issue 8: the time-domain passivity benchmark (diagrams.haptic_passivity and
    # diagrams.teleoperation_passivity)
    "haptic_passivity_controller": lambda: MakeHapticPassivityDiagram(
        HapticPassivityConfig(HapticRenderingConfig(stiffness=3.0e4, damping=0.0))
    ),
    "teleoperation_passivity_controller": lambda: MakeTeleoperationPassivityDiagram(
        TeleoperationPassivityConfig(
            TeleoperationConfig(
                architecture="position_position",
                delay=0.1,
                cm_gains=(10.0, 1000.0),
                cs_gains=(10.0, 1000.0),
                environment=EnvironmentConfig(
                    kind="kelvin_voigt",
                    stiffness=2000.0,
                    damping=5.0,
                    wall_position=0.018,
                ),
            )
        ),
        duration=10.0,
    ),
    # ch. 8 (issue 7): tip 1 mm above the tissue, so the generic tests' 0.3 s
    # include the puncture and the first cuts
    "needle_insertion": lambda: MakeNeedleInsertionDiagram(
        NeedleInsertionConfig(initial_insertion=0.004)
    ),
    # issue 8 ("beyond"): online KV estimate -> BIAS margin -> scheduled §4.6 gain,
    # Td = 10 ms, soft tissue / hard inclusion (a coarse observer grid for speed)
    "adaptive_teleoperation": lambda: MakeAdaptiveTeleoperationDiagram(
        AdaptiveTeleoperationConfig(n_omega=150), duration=10.0
    ),
}


def MakeRegisteredDiagram(name):
    """Build the registered diagram ``name``; ``ValueError`` lists the names if unknown."""
    if name not in DIAGRAMS:
        raise ValueError(f"unknown diagram {name!r}; registered: {sorted(DIAGRAMS)}")
    return DIAGRAMS[name]()
