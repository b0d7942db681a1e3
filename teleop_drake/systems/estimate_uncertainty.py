"""Standard deviations of an online Kelvin–Voigt estimate (input of the §9.2.1 stability observer).

:class:`EstimateUncertainty` turns the a-priori prediction error of an
:class:`~teleop_drake.systems.estimators.OnlineEstimator` (which has no
uncertainty output) into the ``[σ_K, σ_B]`` the
:class:`~teleop_drake.systems.stability_observer.StabilityObserver`'s
impedance box needs (eq. (7.16), the KV model of §7.4).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011: §7.4 ((7.16)), §9.2.1.
"""

import math
from dataclasses import dataclass

from pydrake.systems.framework import BasicVector, LeafSystem

from teleop_drake.validation import check_real

__all__ = ["EstimateUncertainty", "EstimateUncertaintyConfig"]


@dataclass
class EstimateUncertaintyConfig:
    """Settings of :class:`EstimateUncertainty` (project choices; the thesis gives none).

    Attributes
    ----------
    relative_stiffness : float
        ``ρ_K`` ≥ 0: the part of ``σ_K`` proportional to ``|K̂|``.
    relative_damping : float
        ``ρ_B`` ≥ 0: the part of ``σ_B`` proportional to ``|B̂|``.
    stiffness_floor : float
        ``σ_K,0`` (N/m), ≥ 0.
    damping_floor : float
        ``σ_B,0`` (N·s/m), ≥ 0.
    innovation_time_constant : float
        ``τ_e`` (s), > 0: decay of the innovation term's peak hold.
    min_penetration : float
        ``x_0`` (m), > 0: the penetration below which the innovation is
        divided by ``x_0`` instead of ``x`` (no blow-up at first touch).
    """

    relative_stiffness: float = 0.1  # dimensionless
    relative_damping: float = 0.1  # dimensionless
    stiffness_floor: float = 10.0  # N/m
    damping_floor: float = 0.5  # N·s/m
    innovation_time_constant: float = 0.2  # s
    min_penetration: float = 1e-3  # m


class EstimateUncertainty(LeafSystem):
    """Standard deviations of a Kelvin–Voigt estimate, from its size and its innovation.

    .. pydrake_system::

        name: EstimateUncertainty
        input_ports:
        - estimate
        - prediction_error
        - penetration
        - contact
        output_ports:
        - uncertainty

    Ports
    -----
    estimate : input, size 2
        ``[K̂ (N/m), B̂ (N·s/m)]`` (an
        :class:`~teleop_drake.systems.estimators.OnlineEstimator` output).
    prediction_error : input, size 1 (N)
        The a-priori force prediction error ``e_k = F_k − K̂_{k−1} x_k −
        B̂_{k−1} ẋ_k``.
    penetration : input, size 1 (m)
        ``x_k``.
    contact : input, size 1
        1.0 if sample ``k`` passed the estimator's contact gate.
    uncertainty : output, size 2
        ``[σ_K (N/m), σ_B (N·s/m)]``, held (state only), for
        :class:`~teleop_drake.systems.stability_observer.StabilityObserver`'s
        ``estimate_uncertainty``.

    Parameters
    ----------
    params : EstimateUncertaintyConfig
        Relative parts, floors, decay and penetration floor.
    time_step : float
        Update period ``T`` (s), > 0: the estimator's.

    Notes
    -----
    At ``t_k = k T``, with the inputs of sample ``k`` (the estimator's
    update is unrestricted, so it has already run at ``t_k``),

    .. math::

        η_k &= \\max\\left(c_k \\frac{|e_k|}{\\max(x_k, x_0)},\\;
               e^{-T/τ_e} η_{k-1}\\right), \\qquad η_{-1} = 0,\\\\
        σ_{K,k} &= ρ_K |K̂_k| + σ_{K,0} + η_k, \\qquad
        σ_{B,k} = ρ_B |B̂_k| + σ_{B,0},

    with ``c_k`` the contact flag. ``|e_k| / x_k`` is the stiffness error
    that alone explains the prediction error (``e = ΔK x`` when only ``K``
    is off), so a sudden stiffening of the environment widens the
    observer's box within one sample, long before the estimate itself has
    converged; the peak hold keeps it wide while the estimator catches up
    and forgets it with ``τ_e`` once the prediction is good again. The
    output holds ``σ_k`` on ``(t_k, t_{k+1}]``; before the first update it
    is ``[σ_K,0, σ_B,0]``. Negative and non-finite inputs: ``|·|`` makes
    ``σ ≥ 0``; a non-finite input raises ``ValueError`` naming it.
    """

    def __init__(self, params, time_step):
        super().__init__()
        self._rho_k = check_real(
            "relative_stiffness", params.relative_stiffness, low=0.0
        )
        self._rho_b = check_real("relative_damping", params.relative_damping, low=0.0)
        self._floor_k = check_real(
            "stiffness_floor", params.stiffness_floor, low=0.0, unit="N/m"
        )
        self._floor_b = check_real(
            "damping_floor", params.damping_floor, low=0.0, unit="N·s/m"
        )
        tau = check_real(
            "innovation_time_constant",
            params.innovation_time_constant,
            low=0.0,
            strict=True,
            unit="s",
        )
        self._x0 = check_real(
            "min_penetration", params.min_penetration, low=0.0, strict=True, unit="m"
        )
        self._period = check_real(
            "time_step", time_step, low=0.0, strict=True, unit="s"
        )
        self._decay = math.exp(-self._period / tau)
        self._estimate = self.DeclareVectorInputPort("estimate", 2)
        self._error = self.DeclareVectorInputPort("prediction_error", 1)
        self._penetration = self.DeclareVectorInputPort("penetration", 1)
        self._contact = self.DeclareVectorInputPort("contact", 1)
        self._peak_index = self.DeclareDiscreteState(1)
        self._sigma_index = self.DeclareDiscreteState(
            BasicVector([self._floor_k, self._floor_b])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self.Update
        )
        self._sigma = self.DeclareStateOutputPort("uncertainty", self._sigma_index)

    def get_estimate_input_port(self):
        """Input ``estimate`` ``[K̂, B̂]``."""
        return self._estimate

    def get_prediction_error_input_port(self):
        """Input ``prediction_error`` (N)."""
        return self._error

    def get_penetration_input_port(self):
        """Input ``penetration`` (m)."""
        return self._penetration

    def get_contact_input_port(self):
        """Input ``contact`` (1.0 / 0.0)."""
        return self._contact

    def get_uncertainty_output_port(self):
        """Output ``uncertainty`` ``[σ_K, σ_B]`` (state only)."""
        return self._sigma

    def Update(self, context, discrete_state):
        """One update (class Notes)."""
        k_hat, b_hat = self._estimate.Eval(context)
        error = self._error.Eval(context)[0]
        x = self._penetration.Eval(context)[0]
        contact = self._contact.Eval(context)[0]
        for name, value in (
            ("estimate", k_hat),
            ("estimate", b_hat),
            ("penetration", x),
            ("contact", contact),
        ):
            if not math.isfinite(value):
                raise ValueError(
                    f"{self.get_name()}: {name} must be finite; got {value!r}"
                )
        peak = self._decay * context.get_discrete_state(self._peak_index).GetAtIndex(0)
        if contact > 0.5:
            if not math.isfinite(error):
                raise ValueError(
                    f"{self.get_name()}: prediction_error must be finite; got {error!r}"
                )
            peak = max(peak, abs(error) / max(x, self._x0))
        discrete_state.get_mutable_vector(self._peak_index).SetAtIndex(0, peak)
        discrete_state.get_mutable_vector(self._sigma_index).SetFromVector(
            [
                self._rho_k * abs(k_hat) + self._floor_k + peak,
                self._rho_b * abs(b_hat) + self._floor_b,
            ]
        )
