"""Block least mean squares (BLMS) with the optimal gain, thesis eqs. (7.3)–(7.8).

One steepest-descent step per sample on the block MSE (7.3) of the last
``L`` samples,

.. math::

    J_k = \\tfrac12 (Y_k - \\Phi_k \\theta_k)^T (Y_k - \\Phi_k \\theta_k), \\qquad
    \\theta_{k+1} = \\theta_k + \\lambda_{gk} u_k ,                  \\quad (7.5)

    g_k = -\\Phi_k^T E_k, \\quad u_k = -\\frac{g_k}{\\|g_k\\|}, \\quad (7.6)
    \\qquad
    \\lambda_{gk} = \\frac{u_k^T \\Phi_k^T E_k}{u_k^T \\Phi_k^T \\Phi_k u_k}
    = \\frac{\\|g_k\\|^3}{g_k^T \\Phi_k^T \\Phi_k g_k} ,             \\quad (7.8)

with ``E_k = Y_k − Φ_k θ_k``; (7.8) is the exact minimiser of ``J`` along
``u_k`` (7.7). The thesis's ``θ_{k+1}`` (computed from data up to ``k``)
is row ``k`` of :meth:`BLMS.run`. Appendix B compares BLMS with BLMF.
"""

import math
from operator import mul

import numpy as np

from ._core import GramWindow, SteepestDescentEstimator

__all__ = ["BLMS"]


class BLMS(SteepestDescentEstimator):
    """Block LMS: one optimal-gain steepest-descent step per sample, eqs. (7.5)–(7.8).

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    window : int
        Block length ``L ≥ m`` (samples); appendix B uses 10, 50 and 100.
        The window grows from empty to ``L`` after construction or
        :meth:`reset`.
    initial_theta : array_like, shape (m,)
        ``θ_0``, finite (appendix B starts from zero).

    Notes
    -----
    ``ΦᵀΦ`` and ``ΦᵀY`` are maintained incrementally
    (:class:`~teleop_drake.estimation._core.GramWindow`), so with
    ``S = ΦᵀΦ`` the gradient is ``g = Sθ − ΦᵀY`` and the step is
    ``θ ← θ − (gᵀg / gᵀSg) g``: O(m²) per sample (in Python floats, fast
    for the thesis's small ``m``), independent of ``L``.
    No update is made (and :attr:`last_gain` is 0) if ``g = 0`` or
    ``gᵀSg ≤ 0``; in exact arithmetic ``g ≠ 0`` implies ``gᵀSg > 0``, since
    ``g`` lies in the range of ``Φᵀ``, so the second case is round-off only.
    Starting from an empty window, the first step fits its single sample
    exactly (a normalised-LMS step).
    """

    window_type = GramWindow

    def _update(self, phi, y):
        self._a_priori_error(phi, y)
        self._window.push(phi, y)
        m = self.n_params
        normal = self._window.gram[:m]  # rows [ (ΦᵀΦ)_i, (ΦᵀY)_i ]
        theta = self._theta.tolist()
        g = [sum(map(mul, row, theta)) - row[m] for row in normal]  # (7.6): −ΦᵀE
        gg = sum(map(mul, g, g))
        curvature = sum(map(mul, g, [sum(map(mul, row, g)) for row in normal]))
        if not (gg > 0.0 and curvature > 0.0):
            self._last_gain = 0.0
            return
        step = gg / curvature
        self._theta = np.array([t - step * gi for t, gi in zip(theta, g, strict=True)])
        self._last_gain = math.sqrt(gg) * step  # eq. (7.8): ‖g‖³ / gᵀSg
