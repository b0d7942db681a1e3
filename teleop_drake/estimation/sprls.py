"""Self-perturbing recursive least squares (SPRLS), thesis §7.4.2 (B2) and §7.6.5.

EWRLS (eqs. (7.20)–(7.22)) whose covariance update is kicked by the
prediction error (Park & Jun's SPRLS, thesis ref. [133]):

.. math::

    P_{k+1} = \\frac{1}{\\lambda}\\left[P_k - L_{k+1} \\varphi_{k+1}^T P_k
              + \\beta\\, \\mathrm{NINT}(\\gamma e_{k-1}^2)\\, I\\right],
    \\qquad e_{k-1} := F_k - \\varphi_k^T \\hat\\theta_{k-1} ,

§7.6.5's form; with ``λ = 1`` it is §7.4.2's. ``NINT(γe²) = 0`` while
``γe² < 0.5``: ``γ`` sets a dead zone for noise, ``β`` the size of the kick.
In §7.6.5 ``λ`` is an :class:`~teleop_drake.estimation.ExponentialForgetting`
schedule restarted at ``λ_0 = 0.99`` whenever ``NINT(γe²) > 0``.
"""

import math

from ._core import check_interval
from .ewrls import EWRLS

__all__ = ["SPRLS", "nint"]


def nint(x):
    """Nearest integer with ties rounded away from zero (Fortran ``NINT``, MATLAB ``round``).

    Parameters
    ----------
    x : float
        The value to round.

    Returns
    -------
    float
        The nearest integer to ``x`` (as a float; ``±inf`` and NaN pass
        through). ``nint(0.5) = 1``, ``nint(2.5) = 3``, ``nint(−0.5) = −1``,
        unlike NumPy's and Python's round-half-to-even.

    Notes
    -----
    Computed as ``⌊|x|⌋ + [|x| − ⌊|x|⌋ ≥ 0.5]`` with the sign of ``x``. The
    fractional part ``|x| − ⌊|x|⌋`` is exact in floating point, so the
    rounding is exact for every double; ``⌊x + 0.5⌋`` is not (it maps
    ``0.49999999999999994`` to 1).
    """
    x = float(x)
    if not math.isfinite(x):
        return x
    a = abs(x)
    whole = math.floor(a)
    return math.copysign(float(whole + (a - whole >= 0.5)), x)


class SPRLS(EWRLS):
    """Self-perturbing RLS: EWRLS with the covariance kick ``β NINT(γ e²) I``.

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    forgetting_factor : float or ExponentialForgetting
        As for :class:`~teleop_drake.estimation.EWRLS`: a constant ``λ`` in
        (0, 1] (``1`` is §7.4.2's SPRLS) or §7.6.5's exponential schedule.
    initial_covariance : float or array_like, shape (m, m)
        ``P_0``: a positive scalar ``c`` (``c I``) or an SPD matrix.
    initial_theta : array_like, shape (m,)
        ``θ̂_0``, finite.
    beta : float
        ``β ≥ 0``, covariance added per unit of ``NINT`` (units of ``P``);
        §7.4.5 uses 100, §7.6.5 uses 0.05.
    gamma : float
        ``γ ≥ 0`` (1/unit of ``y²``, e.g. 1/N²): a kick needs
        ``e² ≥ 0.5/γ``; §7.4.5 uses 2, §7.6.5 uses 2.5.
    reset_forgetting_on_perturbation : bool
        §7.6.5's mode: restart an exponential forgetting schedule at its
        ``λ_0`` whenever ``NINT(γ e²) > 0`` (a constant factor is unaffected).
    max_covariance : float or None
        Bound on the eigenvalues of ``P`` as for
        :class:`~teleop_drake.estimation.EWRLS` (None: the default ratio);
        it also caps repeated kicks.

    Notes
    -----
    *Which error kicks.* The kick in the update that uses sample ``k + 1`` is
    driven by ``e_{k−1} := F_k − φ_kᵀ θ̂_{k−1}``, the a-priori error of the
    *previous* sample ``k``, exactly as the thesis defines it (§7.4.2,
    §7.6.5) and as in Park & Jun's original SPRLS, where the perturbation of
    ``P(t)`` uses ``e(t − 1)``. We keep that one-sample lag rather than the
    current error so results compare sample for sample with the thesis and
    with independent implementations of SPRLS; the kick therefore enlarges
    the gain from the second sample after an error jump on. Because the
    driving error is known before the step, the perturbation test (and the
    restart of the schedule, so that this step already uses ``λ_0``) comes
    first. At the first step after construction or :meth:`reset` there is no
    previous error and no kick.

    *Rounding.* ``NINT`` rounds to the nearest integer with ties away from
    zero (:func:`nint`, Fortran's ``NINT``): ``γe² < 0.5`` gives no kick,
    ``γe² = 0.5`` gives ``β``, ``γe² = 1.5`` gives ``2β``.

    With ``γ = 0`` or ``β = 0`` (and ``reset_forgetting_on_perturbation``
    off) every step is exactly the EWRLS step.
    """

    def __init__(
        self,
        n_params,
        forgetting_factor,
        initial_covariance,
        initial_theta,
        beta,
        gamma,
        reset_forgetting_on_perturbation=False,
        max_covariance=None,
    ):
        super().__init__(
            n_params,
            forgetting_factor,
            initial_covariance,
            initial_theta,
            max_covariance,
        )
        self._beta = check_interval("beta", beta, 0.0, math.inf)
        self._gamma = check_interval("gamma", gamma, 0.0, math.inf)
        self._reset_forgetting = bool(reset_forgetting_on_perturbation)
        self._previous_error = 0.0
        self._last_perturbation = 0.0

    @property
    def beta(self):
        """``β`` (float)."""
        return self._beta

    @property
    def gamma(self):
        """``γ`` (float)."""
        return self._gamma

    @property
    def last_perturbation(self):
        """``NINT(γ e_{k−1}²)`` used by the last step (float; 0 before one)."""
        return self._last_perturbation

    def _update(self, phi, y):
        e = self._previous_error
        n = nint(self._gamma * (e * e))
        self._last_perturbation = n
        if n > 0 and self._reset_forgetting:
            self.restart_forgetting()
        self._rls_update(phi, y, self._beta * n)
        self._previous_error = self._last_error

    def _reset_state(self):
        super()._reset_state()
        self._previous_error = 0.0
        self._last_perturbation = 0.0
