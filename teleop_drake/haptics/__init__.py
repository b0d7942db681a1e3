"""Haptic rendering: sampled virtual walls and their stability (thesis ch. 6). Plain numpy.

* :mod:`~teleop_drake.haptics.wall`: the virtual wall ``H(z)`` and its
  difference equations (position/velocity sampling, BD/Tustin);
* :mod:`~teleop_drake.haptics.device`: the device plus grasping hand as the
  wall sees it;
* :mod:`~teleop_drake.haptics.loop`: the exact ZOH-discretised closed loop;
* :mod:`~teleop_drake.haptics.critical`: the critical device damping of that
  loop (eigenvalues), the released-device thresholds and the worst passive
  hand;
* :mod:`~teleop_drake.haptics.bounds`: the minimum device damping for robust
  stability against every passive operator (the general condition of
  (6.4), (6.9), (6.13), (6.19) and its supremum);
* :mod:`~teleop_drake.haptics.printed_forms`: the closed forms as printed in
  §6.3 (``eq_6_5`` … ``eq_6_22``), their checks and the figure tables (import
  the module).

The Drake side is :mod:`teleop_drake.diagrams.haptic_rendering` (the loop as
a diagram) and :mod:`teleop_drake.haptic_stability` (its simulation
verdict).
"""

from .bounds import (
    METHODS,
    MODELS,
    SAMPLINGS,
    WorstCaseDamping,
    aliasing_sum,
    digital_integrator,
    general_condition,
    minimum_device_damping,
    rotation_scaling_factor,
    small_gain_satisfied,
    virtual_wall_frequency_response,
    virtual_wall_transfer_function,
    worst_case_device_damping,
)
from .critical import (
    CriticalDamping,
    StabilityIntervalWarning,
    closed_loop_eigenvalues,
    closed_loop_spectral_radius,
    critical_device_damping,
    released_position_bd_threshold,
    released_velocity_threshold,
    worst_passive_operator,
)
from .device import DeviceModel, device_state_space
from .wall import VirtualWallConfig, virtual_wall_response, wall_difference_equation

__all__ = [
    "METHODS",
    "MODELS",
    "SAMPLINGS",
    "CriticalDamping",
    "DeviceModel",
    "StabilityIntervalWarning",
    "VirtualWallConfig",
    "WorstCaseDamping",
    "aliasing_sum",
    "closed_loop_eigenvalues",
    "closed_loop_spectral_radius",
    "critical_device_damping",
    "device_state_space",
    "digital_integrator",
    "general_condition",
    "minimum_device_damping",
    "released_position_bd_threshold",
    "released_velocity_threshold",
    "rotation_scaling_factor",
    "small_gain_satisfied",
    "virtual_wall_frequency_response",
    "virtual_wall_response",
    "virtual_wall_transfer_function",
    "wall_difference_equation",
    "worst_case_device_damping",
    "worst_passive_operator",
]
