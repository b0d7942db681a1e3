"""Block (sliding-window) least squares, BLS, thesis eqs. (7.23)–(7.24).

Batch least squares over the last ``W`` samples (§7.4.2, B3):

.. math::

    \\hat\\theta_k = [\\Phi_k^T \\Phi_k]^{-1} \\Phi_k^T F_k ,
    \\qquad \\Phi_k = [\\varphi_k \\cdots \\varphi_{k-W+1}]^T,\\;
    F_k = [F_k \\cdots F_{k-W+1}]^T ,

computed incrementally: ``ΦᵀΦ`` and ``ΦᵀF`` are kept by rank-one additions
and removals over a ring buffer
(:class:`~teleop_drake.estimation._core.GramWindow`), so a step costs
O(m²) plus a tiny m × m solve instead of an O(W m²) least-squares solve.
"""

import math

import numpy as np

from ._core import GramWindow, WindowedEstimator, check_interval

__all__ = ["BLS"]

DEFAULT_MIN_RCOND = math.sqrt(np.finfo(float).eps)  # ≈ 1.49e-8


class BLS(WindowedEstimator):
    """Sliding-window batch least squares, eq. (7.24), updated incrementally.

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    window : int
        Window length ``W ≥ m`` (samples); §7.4.5 uses 50 and 300.
    initial_theta : array_like, shape (m,)
        Estimate held until the first window is solvable, finite.
    min_rcond : float
        Smallest accepted reciprocal condition number (in [0, 1]) of the
        equilibrated normal matrix; default ``√ε ≈ 1.49e-8`` (see Notes).

    Notes
    -----
    *Solvability.* With ``S = ΦᵀΦ``, ``D = diag(S)^{1/2}`` and the
    equilibrated normal matrix ``C = D^{-1} S D^{-1}`` (unit diagonal), the
    window is solved only if it holds ``n ≥ m`` samples, no column of ``Φ``
    is zero, and ``rcond(C) = λ_min(C) / λ_max(C) ≥ min_rcond``; otherwise the
    previous estimate is held (the initial one until a window is solvable,
    e.g. in the growing window after :meth:`reset`). ``C`` is used rather
    than ``S`` because the test must not depend on the units of the
    regressors (``x`` in m, ``v`` in m/s): ``rcond(C)`` is unchanged by any
    column scaling of ``Φ``, and by van der Sluis' theorem this scaling is
    within a factor ``m`` of the best one. The solve is done in the same
    equilibrated form, ``θ̂ = D^{-1} C^{-1} D^{-1} ΦᵀF``. Normal equations lose
    about ``cond(C) ε`` relative accuracy, so the default ``√ε`` threshold
    refuses windows where fewer than about half the digits would survive.
    :attr:`last_rcond` reports ``rcond(C)`` of the last window.

    *Implementation and drift.* For ``m = 2`` the 2 × 2 system is solved in
    closed form (``rcond(C) = (1 − |ρ|)/(1 + |ρ|)``, ``ρ = S₀₁/√(S₀₀S₁₁)``);
    otherwise by ``numpy.linalg.eigh`` of ``C``, which gives ``rcond(C)`` and
    the solution at once (the closed form avoids the ``eigh`` call). The Gram
    matrix is re-accumulated from the buffer when its drift budget is spent
    (see :class:`~teleop_drake.estimation._core.GramWindow`): stationary data
    every ≈ ``W`` samples, at once after the data magnitude collapses.
    Without re-accumulation, plain rank-one updates drift like a random walk
    and lose the small entries to cancellation once a large transient has
    left the window; ``benchmarks/bench_estimators.py`` measures that drift
    with and without the rule.
    """

    window_type = GramWindow

    def __init__(self, n_params, window, initial_theta, *, min_rcond=DEFAULT_MIN_RCOND):
        super().__init__(n_params, window, initial_theta)
        self._min_rcond = check_interval("min_rcond", min_rcond, 0.0, 1.0)
        self._last_rcond = math.nan

    @property
    def min_rcond(self):
        """Threshold on ``rcond(C)`` below which the estimate is held (float)."""
        return self._min_rcond

    @property
    def last_rcond(self):
        """``rcond(C)`` of the last window (0 with a zero column; NaN if ``n < m``)."""
        return self._last_rcond

    def _update(self, phi, y):
        self._a_priori_error(phi, y)
        self._window.push(phi, y)
        if self._window.count < self.n_params:
            self._last_rcond = math.nan
            return
        theta = self._solve_2() if self.n_params == 2 else self._solve()
        if theta is not None:
            self._theta = theta

    def _solve_2(self):
        """Closed-form equilibrated 2 × 2 solve; None if the window is refused."""
        (s00, s01, b0), (_, s11, b1) = self._window.gram[:2]
        if not (s00 > 0.0 and s11 > 0.0):
            self._last_rcond = 0.0
            return None
        d0, d1 = math.sqrt(s00), math.sqrt(s11)
        rho = s01 / (d0 * d1)
        r = abs(rho)
        self._last_rcond = rcond = (1.0 - r) / (1.0 + r)
        if not (rcond > 0.0 and rcond >= self._min_rcond):
            return None
        c0, c1 = b0 / d0, b1 / d1
        det = (1.0 - r) * (1.0 + r)  # = 1 − ρ², without cancellation
        return np.array([(c0 - rho * c1) / det / d0, (c1 - rho * c0) / det / d1])

    def _solve(self):
        """Equilibrated solve by ``eigh``; None if the window is refused."""
        m = self.n_params
        gram = np.array(self._window.gram)
        d = np.sqrt(gram.diagonal()[:m])
        if not (d > 0.0).all():
            self._last_rcond = 0.0
            return None
        w, v = np.linalg.eigh(gram[:m, :m] / np.outer(d, d))
        self._last_rcond = rcond = float(w[0] / w[-1])
        if not (rcond > 0.0 and rcond >= self._min_rcond):
            return None
        return (v @ ((gram[:m, m] / d) @ v / w)) / d
