"""Contact estimators built from a configuration (thesis §7.4, §7.6).

:class:`ContactEstimatorConfig` names one online estimator of the ch. 7
experiments (model, core, initial values, forgetting, gates);
:func:`make_contact_estimator` builds the numpy estimator it describes and
:func:`default_estimators` lists the three of §7.6. The Drake wrapper is
:class:`~teleop_drake.systems.estimators.OnlineEstimator`.
"""

from dataclasses import dataclass

import numpy as np

from teleop_drake.estimation.blmf import BLMF
from teleop_drake.estimation.blms import BLMS
from teleop_drake.estimation.bls import BLS
from teleop_drake.estimation.contact import OUTSIDE_CONTACT, KelvinVoigtContactEstimator
from teleop_drake.estimation.ewrls import EWRLS, ExponentialForgetting
from teleop_drake.estimation.hunt_crossley import (
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
)
from teleop_drake.estimation.sprls import SPRLS
from teleop_drake.validation import check_real

__all__ = [
    "CORES",
    "ESTIMATOR_MODELS",
    "ContactEstimatorConfig",
    "default_estimators",
    "make_contact_estimator",
]

ESTIMATOR_MODELS = (
    "hunt_crossley_single_stage",
    "hunt_crossley_double_stage",
    "kelvin_voigt",
)
CORES = ("ewrls", "sprls", "bls", "blms", "blmf")


@dataclass
class ContactEstimatorConfig:
    """One online estimator of the experiment (default: HC single stage, Set I).

    Attributes
    ----------
    name : str
        Unique, non-empty; the Drake system's name and the key of the results.
    model : str
        ``"hunt_crossley_single_stage"``, ``"hunt_crossley_double_stage"`` or
        ``"kelvin_voigt"``.
    core : str
        ``"ewrls"`` or ``"sprls"`` (HC single stage, KV), ``"bls"``,
        ``"blms"``, ``"blmf"`` (KV only); the double stage uses EWRLS.
    initial_stiffness : float
        ``Kc0`` (N/mⁿ; > 0 for the single stage) or ``K0`` (N/m).
    initial_damping : float
        ``Bc0`` (N·s/m^(n+1)) or ``B0`` (N·s/m).
    initial_exponent : float
        ``n0`` (–); unused by KV.
    forgetting_initial : float
        ``λ0`` in (0, 1].
    forgetting_rate : float
        ``β_λ`` (1/s), ≥ 0, of ``λ = 1 − (1 − λ0) exp(−β_λ t_c)`` with ``t_c``
        the time in contact
        (:func:`~teleop_drake.estimation.hunt_crossley.thesis_forgetting_factor`);
        0 is the constant ``λ0``. §7.6.1: ``λ0 = 0.99``, ``β_λ = 5``.
    initial_covariance : float
        ``p0`` (> 0) of ``P0 = p0 I`` (each stage of the double stage);
        recursive cores only.
    beta : float
        SPRLS ``β`` (§7.6.5: 0.05).
    gamma : float
        SPRLS ``γ`` (§7.6.5: 2.5).
    reset_forgetting_on_perturbation : bool
        SPRLS: restart ``λ`` at ``λ0`` on a perturbation (§7.6.5 does).
    window : int
        Window ``W`` (samples) of BLS, BLMS and BLMF (§7.4.5: 300).
    min_penetration : float
        Penetration gate (m), ≥ 0.
    force_threshold : float
        Force gate (N), ≥ 0.
    outside_contact : str
        ``"hold"`` or ``"reset"``.
    """

    name: str = "hc_single_stage"
    model: str = "hunt_crossley_single_stage"
    core: str = "ewrls"
    initial_stiffness: float = 0.1  # N/m^n (HC) or N/m (KV)
    initial_damping: float = 0.0  # N·s/m^(n+1) (HC) or N·s/m (KV)
    initial_exponent: float = 1.0  # dimensionless
    forgetting_initial: float = 0.99  # λ0
    forgetting_rate: float = 5.0  # 1/s
    initial_covariance: float = 100.0  # units of θ²
    beta: float = 0.05
    gamma: float = 2.5
    reset_forgetting_on_perturbation: bool = False
    window: int = 300  # samples
    min_penetration: float = 0.0  # m
    force_threshold: float = 0.0  # N
    outside_contact: str = "hold"


def default_estimators():
    """The three estimators of §7.6 (figs. 7.19, 7.24, 7.27), Set I initial values.

    Returns
    -------
    list of ContactEstimatorConfig
        ``hc_single_stage`` and ``hc_double_stage`` (``Kc0 = 0.1``, ``Bc0 = 0``,
        ``n0 = 1``) and ``kv`` (``K0 = B0 = 0``), all EWRLS with
        ``λ = 1 − 0.01 exp(−5 t_c)`` and ``P0 = 100 I``.
    """
    return [
        ContactEstimatorConfig(name="hc_single_stage"),
        ContactEstimatorConfig(
            name="hc_double_stage", model="hunt_crossley_double_stage"
        ),
        ContactEstimatorConfig(
            name="kv", model="kelvin_voigt", initial_stiffness=0.0, initial_damping=0.0
        ),
    ]


def _forgetting(cfg, time_step):
    lam0 = check_real(
        f"{cfg.name}.forgetting_initial", cfg.forgetting_initial, low=0.0, strict=True
    )
    if lam0 > 1:
        raise ValueError(f"{cfg.name}.forgetting_initial must be in (0, 1]; got {lam0}")
    rate = check_real(
        f"{cfg.name}.forgetting_rate", cfg.forgetting_rate, low=0.0, unit="1/s"
    )
    if rate == 0 or lam0 == 1:
        return lam0
    return ExponentialForgetting(lam0, rate, time_step)


def make_contact_estimator(config, time_step):
    """Build the numpy estimator described by ``config``.

    Parameters
    ----------
    config : ContactEstimatorConfig
        The estimator.
    time_step : float
        Sample period ``T`` (s), > 0: the forgetting schedule's time base.

    Returns
    -------
    ContactEstimator
        A fresh :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleySingleStage`,
        :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleyDoubleStage`
        or :class:`~teleop_drake.estimation.contact.KelvinVoigtContactEstimator`.

    Raises
    ------
    ValueError
        If a field is out of range or the model does not take the core.
    """
    T = check_real("time_step", time_step, low=0.0, strict=True, unit="s")
    if config.model not in ESTIMATOR_MODELS:
        raise ValueError(
            f"{config.name}.model must be one of {ESTIMATOR_MODELS}; "
            f"got {config.model!r}"
        )
    if config.core not in CORES:
        raise ValueError(
            f"{config.name}.core must be one of {CORES}; got {config.core!r}"
        )
    if config.outside_contact not in OUTSIDE_CONTACT:
        raise ValueError(
            f"{config.name}.outside_contact must be one of {OUTSIDE_CONTACT}; "
            f"got {config.outside_contact!r}"
        )
    gates = {
        "min_penetration": config.min_penetration,
        "force_threshold": config.force_threshold,
        "outside_contact": config.outside_contact,
    }
    p0 = check_real(
        f"{config.name}.initial_covariance",
        config.initial_covariance,
        low=0.0,
        strict=True,
    )
    if config.model == "hunt_crossley_single_stage":
        if config.core not in ("ewrls", "sprls"):
            raise ValueError(
                f"{config.name}.core must be 'ewrls' or 'sprls' for the HC "
                f"single stage; got {config.core!r}"
            )
        return HuntCrossleySingleStage(
            config.initial_stiffness,
            config.initial_damping,
            config.initial_exponent,
            estimator=config.core,
            forgetting_factor=_forgetting(config, T),
            initial_covariance=p0,
            beta=config.beta,
            gamma=config.gamma,
            reset_forgetting_on_perturbation=config.reset_forgetting_on_perturbation,
            **gates,
        )
    if config.model == "hunt_crossley_double_stage":
        if config.core != "ewrls":
            raise ValueError(
                f"{config.name}.core must be 'ewrls' for the HC double stage; "
                f"got {config.core!r}"
            )
        return HuntCrossleyDoubleStage(
            config.initial_stiffness,
            config.initial_damping,
            config.initial_exponent,
            forgetting_factor=_forgetting(config, T),
            initial_covariance=p0,
            exponent_initial_covariance=p0,
            **gates,
        )
    theta0 = np.array(
        [
            check_real(
                f"{config.name}.initial_stiffness", config.initial_stiffness, unit="N/m"
            ),
            check_real(
                f"{config.name}.initial_damping", config.initial_damping, unit="N·s/m"
            ),
        ]
    )
    if config.core == "ewrls":
        core = EWRLS(2, _forgetting(config, T), p0 * np.eye(2), theta0)
    elif config.core == "sprls":
        core = SPRLS(
            2,
            _forgetting(config, T),
            p0 * np.eye(2),
            theta0,
            config.beta,
            config.gamma,
            reset_forgetting_on_perturbation=config.reset_forgetting_on_perturbation,
        )
    else:
        core = {"bls": BLS, "blms": BLMS, "blmf": BLMF}[config.core](
            2, config.window, theta0
        )
    return KelvinVoigtContactEstimator(
        core,
        config.force_threshold,
        config.outside_contact,
        min_penetration=config.min_penetration,
    )
