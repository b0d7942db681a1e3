"""Plain-numpy estimator cores (no pydrake), one module per method.

* :mod:`~teleop_drake.estimation.operator_damping` — minimum available
  operator damping ``P`` from force and velocity, thesis eqs. (4.2)–(4.3).
* :mod:`~teleop_drake.estimation.ewrls` — exponentially weighted RLS,
  eqs. (7.20)–(7.22), with the exponential forgetting schedule of §7.6.1.
* :mod:`~teleop_drake.estimation.sprls` — self-perturbing RLS, §7.4.2 (B2)
  and §7.6.5.
* :mod:`~teleop_drake.estimation.bls` — sliding-window batch least squares,
  eqs. (7.23)–(7.24), updated incrementally.
* :mod:`~teleop_drake.estimation.blms` — block LMS with the optimal gain,
  eqs. (7.3)–(7.8).
* :mod:`~teleop_drake.estimation.blmf` — block least mean fourth with the
  optimal gain by Cardano, eqs. (7.9)–(7.12) and Theorem 8.
* :mod:`~teleop_drake.estimation.contact` — the contact-estimator interface,
  Kelvin–Voigt identification with any core (7.16)–(7.17), the filtered
  difference velocity (7.18) and RMSE% (§7.6).
* :mod:`~teleop_drake.estimation.hunt_crossley` — Hunt–Crossley single-stage
  (7.31)–(7.37) and double-stage (7.27)–(7.28) identification.
* :mod:`~teleop_drake.estimation.metrics` — convergence, settling, agreement
  and noise statistics of estimate trajectories (§7.4–§7.6, appendix B).
* :mod:`~teleop_drake.estimation.flops` — floating-point operations of one
  BLS, BLMF or EWRLS iteration in the thesis's formulations (Table 7.4).

The linear cores share one contract (:mod:`~teleop_drake.estimation._core`):
``step(phi, y)``, ``run(Phi, Y, return_errors=False)``, ``reset()``,
``theta``, ``last_error`` and ``n_params``.
"""

from .blmf import BLMF, blmf_gain, cubic_real_root
from .blms import BLMS
from .bls import BLS
from .contact import (
    ContactEstimateRun,
    ContactEstimator,
    FilteredDifference,
    KelvinVoigtContactEstimator,
    filtered_difference,
    rmse_percent,
)
from .ewrls import EWRLS, ExponentialForgetting
from .flops import iteration_flops
from .hunt_crossley import (
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
    log_linearisation_residual,
    thesis_forgetting_factor,
)
from .metrics import (
    agreement_time,
    contact_episodes,
    convergence_iterations,
    convergence_time,
    detrended_std,
    first_run_below,
    settling_time,
    std_after_rise,
)
from .operator_damping import OperatorDampingEstimate, min_operator_damping
from .sprls import SPRLS

__all__ = [
    "BLMF",
    "BLMS",
    "BLS",
    "EWRLS",
    "SPRLS",
    "ContactEstimateRun",
    "ContactEstimator",
    "ExponentialForgetting",
    "FilteredDifference",
    "HuntCrossleyDoubleStage",
    "HuntCrossleySingleStage",
    "KelvinVoigtContactEstimator",
    "OperatorDampingEstimate",
    "agreement_time",
    "blmf_gain",
    "contact_episodes",
    "convergence_iterations",
    "convergence_time",
    "cubic_real_root",
    "detrended_std",
    "filtered_difference",
    "iteration_flops",
    "first_run_below",
    "log_linearisation_residual",
    "min_operator_damping",
    "rmse_percent",
    "settling_time",
    "std_after_rise",
    "thesis_forgetting_factor",
]
