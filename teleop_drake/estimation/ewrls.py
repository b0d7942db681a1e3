"""Exponentially weighted recursive least squares (EWRLS), thesis eqs. (7.19)–(7.22).

EWRLS (§7.4.2, B1; also appendix B.1.2 and eq. (7.38)) minimises the
exponentially weighted block cost (7.19) with ``W → ∞``,

.. math::

    J(\\theta) = \\tfrac12 \\sum_j \\lambda_f^{k-j} (y_j - \\varphi_j^T \\theta)^2 ,

recursively:

.. math::

    L_{k+1} &= \\frac{P_k \\varphi_{k+1}}
                     {\\lambda_f + \\varphi_{k+1}^T P_k \\varphi_{k+1}}
    && \\text{(7.20)} \\\\
    P_{k+1} &= \\frac{1}{\\lambda_f}
               \\left[P_k - L_{k+1} \\varphi_{k+1}^T P_k\\right]
    && \\text{(7.21)} \\\\
    \\hat\\theta_{k+1} &= \\hat\\theta_k
        + L_{k+1} \\left[y_{k+1} - \\varphi_{k+1}^T \\hat\\theta_k\\right]
    && \\text{(7.22)}

The forgetting factor is a constant ``λ_f ∈ (0, 1]`` or the exponential
schedule of §7.6.1, :class:`ExponentialForgetting`.

Covariance windup: with ``λ_f < 1`` and a regressor that leaves a direction
unexcited (a probe at rest, ``ẋ = 0``), (7.21) multiplies ``P`` by ``1/λ_f``
in that direction at every sample until it overflows and the estimate
becomes NaN (K. J. Åström and B. Wittenmark, *Adaptive Control*, 2nd ed.,
1995, ch. 11, "estimator windup"). :class:`EWRLS` therefore keeps
``P ≤ p_max I`` (``max_covariance``) by saturating the eigenvalues of
``P`` that would exceed ``p_max``, the upper half of the bounds
``α I ≤ P ≤ β I`` that M. E. Salgado, G. C. Goodwin and R. H. Middleton's
exponential forgetting and resetting algorithm guarantees ("Modified least
squares algorithm incorporating exponential resetting and forgetting",
*Int. J. Control* 47(2), 1988). Excited directions keep forgetting at
``λ_f``; below the bound every step is exactly (7.20)–(7.22), bit for bit.
"""

import dataclasses
import math

import numpy as np

from ._core import LinearEstimator, check_interval

__all__ = ["EWRLS", "ExponentialForgetting"]

DEFAULT_COVARIANCE_RATIO = 1e8
"""Default ``max_covariance`` of :class:`EWRLS`: this multiple of ``P_0``'s largest eigenvalue."""


@dataclasses.dataclass
class ExponentialForgetting:
    """Forgetting factor rising exponentially to one, §7.6.1 (Fig. 7.18).

    .. math::

        \\lambda_k = 1 - (1 - \\lambda_0)\\, e^{-\\beta k T},

    with ``k`` the number of samples since the estimator started (or was
    reset, or restarted the schedule); the first sample uses ``λ_0``. The
    thesis uses ``λ = 1 − 0.01 exp(−5 (t − 2))`` with identification starting
    at ``t = 2 s``: ``initial = 0.99``, ``rate = 5`` 1/s and ``time_step`` the
    sample period. Validated by the estimator that uses it.

    Parameters
    ----------
    initial : float
        ``λ_0`` in (0, 1] (dimensionless).
    rate : float
        ``β`` ≥ 0 (1/s).
    time_step : float
        Sample period ``T`` > 0 (s).
    """

    initial: float  # λ_0, dimensionless, (0, 1]
    rate: float  # β, 1/s, ≥ 0
    time_step: float  # T, s, > 0

    def factor(self, k):
        """``λ_k`` after ``k`` samples since the (re)start of the schedule.

        Parameters
        ----------
        k : int
            Samples since the start or the last restart, ≥ 0.

        Returns
        -------
        float
            ``1 − (1 − initial) exp(−rate k time_step)``.
        """
        return 1.0 - (1.0 - self.initial) * math.exp(-self.rate * k * self.time_step)


def check_forgetting(forgetting_factor):
    """Validate a forgetting factor; return a float or a private copy of the schedule.

    Parameters
    ----------
    forgetting_factor : float or ExponentialForgetting
        Constant ``λ_f`` in (0, 1], or a schedule whose ``initial`` is in
        (0, 1], ``rate`` ≥ 0 (1/s) and ``time_step`` > 0 (s).
    """
    if isinstance(forgetting_factor, ExponentialForgetting):
        return ExponentialForgetting(
            initial=check_interval(
                "forgetting_factor.initial",
                forgetting_factor.initial,
                0.0,
                1.0,
                low_open=True,
            ),
            rate=check_interval(
                "forgetting_factor.rate",
                forgetting_factor.rate,
                0.0,
                math.inf,
                unit="1/s",
            ),
            time_step=check_interval(
                "forgetting_factor.time_step",
                forgetting_factor.time_step,
                0.0,
                math.inf,
                low_open=True,
                unit="s",
            ),
        )
    return check_interval(
        "forgetting_factor", forgetting_factor, 0.0, 1.0, low_open=True
    )


def check_covariance(initial_covariance, n_params):
    """Return the initial covariance as an SPD ``(m, m)`` float array.

    Parameters
    ----------
    initial_covariance : float or array_like, shape (m, m)
        A positive finite scalar ``c`` (meaning ``c I``) or a symmetric
        positive definite matrix (symmetric to 1e-12 relative; it is stored
        as ``(P + Pᵀ)/2``, which leaves an exactly symmetric input unchanged).
    n_params : int
        ``m``.
    """
    if np.ndim(initial_covariance) == 0:
        c = check_interval(
            "initial_covariance", initial_covariance, 0.0, math.inf, low_open=True
        )
        return c * np.eye(n_params)
    try:
        p = np.array(initial_covariance, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            "initial_covariance must be a scalar or a real (m, m) array"
        ) from None
    if p.shape != (n_params, n_params):
        raise ValueError(
            f"initial_covariance must be a positive scalar or have shape "
            f"({n_params}, {n_params}); got shape {p.shape}"
        )
    if not np.isfinite(p).all():
        raise ValueError("initial_covariance must be finite (no NaN or inf)")
    if np.abs(p - p.T).max() > 1e-12 * np.abs(p).max():
        raise ValueError("initial_covariance must be symmetric")
    p = 0.5 * (p + p.T)
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        raise ValueError("initial_covariance must be positive definite") from None
    return p


class EWRLS(LinearEstimator):
    """Exponentially weighted recursive least squares, eqs. (7.20)–(7.22).

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    forgetting_factor : float or ExponentialForgetting
        Constant ``λ_f`` in (0, 1] (1 gives plain RLS; the data weight is
        about the last ``1/(1 − λ_f)`` samples), or an
        :class:`ExponentialForgetting` schedule (copied).
    initial_covariance : float or array_like, shape (m, m)
        ``P_0``: a positive scalar ``c`` (``c I``) or an SPD matrix, in units
        of ``θ²`` per unit of ``y²``.
    initial_theta : array_like, shape (m,)
        ``θ̂_0``, finite.
    max_covariance : float or None
        Bound ``p_max`` on the eigenvalues of ``P_k`` (units of ``P``),
        finite and ≥ the largest eigenvalue of ``P_0``; None (the default) is
        ``DEFAULT_COVARIANCE_RATIO`` times that eigenvalue. See the Notes.

    Notes
    -----
    *Covariance bound.* After (7.21) (and SPRLS's perturbation), if
    ``tr P_{k+1} > p_max`` — necessary for an eigenvalue above ``p_max``,
    and a cheap test — ``P_{k+1} = V Λ Vᵀ`` is decomposed and replaced by
    ``V min(Λ, p_max) Vᵀ``; the step is otherwise untouched. ``θ̂`` is
    updated by (7.20), (7.22) before, so the bound changes only the gain
    of later samples along the saturated directions, whose estimates stay
    finite and keep their last excited values. :attr:`bound_active` tells
    whether the last step saturated an eigenvalue. The default bound lets
    ``P`` grow 10⁸-fold beyond ``P_0``, far beyond what the identification
    runs of the thesis (and of this package's experiments) reach, so it
    changes none of them; it only stops the exponential windup, which
    reaches that scale after ``−ln(10⁸) / ln λ_f`` unexcited samples
    (≈ 360 at ``λ_f = 0.95``, ≈ 5600 at §7.4.5's 0.9967).

    With ``λ_k`` the factor used at sample ``k`` (``k = 1..N``), the recursion
    is exactly the regularised weighted least squares

    .. math::

        P_N^{-1} = \\Big(\\prod_{i=1}^N \\lambda_i\\Big) P_0^{-1}
          + \\sum_{j=1}^N \\Big(\\prod_{i=j+1}^N \\lambda_i\\Big)
            \\varphi_j \\varphi_j^T, \\qquad
        \\hat\\theta_N = P_N \\Big[\\Big(\\prod_{i=1}^N \\lambda_i\\Big)
            P_0^{-1} \\hat\\theta_0 + \\sum_{j=1}^N
            \\Big(\\prod_{i=j+1}^N \\lambda_i\\Big) \\varphi_j y_j\\Big],

    so with ``λ_f = 1`` it is batch least squares with the prior
    ``(θ̂_0, P_0)`` (while the covariance bound is inactive). The covariance
    update (7.21) is evaluated as ``(P − (Pφ)(Pφ)ᵀ / (λ + φᵀPφ)) / λ``, which equals
    ``(P − L φᵀ P) / λ`` for symmetric ``P`` and keeps ``P`` exactly
    symmetric in floating point.

    The schedule counter ``k`` starts at 0 at construction and after
    :meth:`reset` or :meth:`restart_forgetting`.
    """

    def __init__(
        self,
        n_params,
        forgetting_factor,
        initial_covariance,
        initial_theta,
        max_covariance=None,
    ):
        super().__init__(n_params, initial_theta)
        self._forgetting = check_forgetting(forgetting_factor)
        self._initial_covariance = check_covariance(initial_covariance, self.n_params)
        largest = float(np.linalg.eigvalsh(self._initial_covariance)[-1])
        if max_covariance is None:
            max_covariance = DEFAULT_COVARIANCE_RATIO * largest
        self._max_covariance = check_interval(
            "max_covariance", max_covariance, largest, math.inf
        )
        self._covariance = self._initial_covariance.copy()
        self._forgetting_count = 0
        self._last_forgetting_factor = math.nan
        self._bound_active = False

    @property
    def covariance(self):
        """Current covariance ``P_k``, a copy of shape ``(m, m)``."""
        return self._covariance.copy()

    @property
    def forgetting_factor(self):
        """The constant ``λ_f`` (float) or a copy of the :class:`ExponentialForgetting`."""
        f = self._forgetting
        return f if isinstance(f, float) else dataclasses.replace(f)

    @property
    def max_covariance(self):
        """The bound ``p_max`` on the eigenvalues of ``P_k`` (float, units of ``P``)."""
        return self._max_covariance

    @property
    def bound_active(self):
        """Whether the last step saturated an eigenvalue of ``P`` at :attr:`max_covariance`."""
        return self._bound_active

    @property
    def last_forgetting_factor(self):
        """Forgetting factor ``λ`` used by the last step (NaN before one)."""
        return self._last_forgetting_factor

    def restart_forgetting(self):
        """Restart the :class:`ExponentialForgetting` schedule at ``λ_0`` (no-op if constant).

        The next step uses ``λ_0``; used by :class:`~teleop_drake.estimation.SPRLS`
        after a perturbation (§7.6.5).
        """
        self._forgetting_count = 0

    def _update(self, phi, y):
        self._rls_update(phi, y, 0.0)

    def _rls_update(self, phi, y, perturbation):
        """Eqs. (7.20)–(7.22), with ``perturbation · I`` added inside the bracket of (7.21)."""
        f = self._forgetting
        lam = f if isinstance(f, float) else f.factor(self._forgetting_count)
        self._forgetting_count += 1
        self._last_forgetting_factor = lam
        p = self._covariance
        p_phi = p @ phi
        denominator = lam + float(phi @ p_phi)
        gain = p_phi / denominator  # L_{k+1}, eq. (7.20)
        self._theta = self._theta + gain * self._a_priori_error(phi, y)  # eq. (7.22)
        p = p - p_phi[:, None] * p_phi / denominator  # P − L φᵀ P (outer product)
        if perturbation:
            p.flat[:: self.n_params + 1] += perturbation
        p = p / lam  # eq. (7.21)
        self._bound_active = False
        if p.trace() > self._max_covariance:
            values, vectors = np.linalg.eigh(p)
            if values[-1] > self._max_covariance:
                p = (vectors * np.minimum(values, self._max_covariance)) @ vectors.T
                p = 0.5 * (p + p.T)
                self._bound_active = True
        self._covariance = p

    def _reset_state(self):
        self._covariance = self._initial_covariance.copy()
        self._forgetting_count = 0
        self._last_forgetting_factor = math.nan
        self._bound_active = False
