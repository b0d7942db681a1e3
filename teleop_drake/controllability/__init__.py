"""Controllability and accessibility (thesis §8.5, §8.7).

Plain numpy, imported here:

* :mod:`~teleop_drake.controllability.linear`: rank, scaling, PBH, distance
  to uncontrollability and the staircase for a pair ``(A, B)`` (8.27);
* :mod:`~teleop_drake.controllability.brackets`: vector fields, Lie brackets
  and the accessibility rank (8.10)–(8.25).

Drake-based (import them explicitly):

* :mod:`~teleop_drake.controllability.control_affine`: ``ẋ = f(x) + G(x) u``
  and its exact Jacobians from any Drake ``System`` by ``AutoDiffXd``;
* :mod:`~teleop_drake.controllability.symbolic`: exact symbolic brackets and
  the rigid needle (8.6)–(8.13);
* :mod:`~teleop_drake.controllability.needle_study`: the §8.7.2 study of the
  flexible needle that the ch8 experiment runs.
"""

from .brackets import (
    AccessibilityReport,
    VectorField,
    accessibility_report,
    iterated_bracket,
    lie_bracket,
)
from .linear import (
    LinearControllabilityReport,
    PBHReport,
    RankReport,
    balance_pair,
    controllable_subspace_dimension,
    distance_to_uncontrollability,
    kalman_matrix,
    linear_controllability_report,
    pbh_test,
    rank_report,
    scale_pair,
)

__all__ = [
    "AccessibilityReport",
    "LinearControllabilityReport",
    "PBHReport",
    "RankReport",
    "VectorField",
    "accessibility_report",
    "balance_pair",
    "controllable_subspace_dimension",
    "distance_to_uncontrollability",
    "iterated_bracket",
    "kalman_matrix",
    "lie_bracket",
    "linear_controllability_report",
    "pbh_test",
    "rank_report",
    "scale_pair",
]
