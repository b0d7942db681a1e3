"""Block least mean fourth (BLMF) with the optimal gain, thesis eqs. (7.9)–(7.12), Thm. 8.

One steepest-descent step (7.5) per sample on the block mean-fourth cost

.. math::

    J_k = \\tfrac14 \\sum_{j=k-L+1}^{k} (y_j - \\varphi_j^T \\theta_k)^4 ,
    \\qquad                                                         (7.9)
    g_k = -\\sum_j \\varphi_j e_j^3, \\quad u_k = -g_k / \\|g_k\\| ,
    \\qquad                                                         (7.10)

with ``e_j = y_j − φ_jᵀθ_k``. With ``a_j = φ_jᵀ u_k``, the gain that
minimises ``J`` along ``u_k`` solves (7.11)
``dJ/dλ = −Σ a_j (e_j − λ a_j)³ = 0``, i.e. the cubic (7.12)

.. math::

    G(\\lambda) = A\\lambda^3 + B\\lambda^2 + C\\lambda + D = 0, \\quad
    A = \\sum a_j^4,\\; B = -3\\sum a_j^3 e_j,\\;
    C = 3\\sum a_j^2 e_j^2,\\; D = -\\sum a_j e_j^3 = -\\|g_k\\| .

The thesis prints ``D_k = ‖g_k‖``; expanding (7.11) gives ``−Σ a_j e_j³``,
and ``Σ a_j e_j³ = u_kᵀ Σ φ_j e_j³ = −u_kᵀ g_k = +‖g_k‖``, so
``D_k = −‖g_k‖``: ``G(0) = dJ/dλ(0)`` is the (negative) slope of the cost
along the descent direction, and the root is positive. With the printed sign
the root would be ``−λ_g``, an ascent step.

Theorem 8 (one real root): ``G = dJ/dλ`` is the derivative of the convex
quartic ``λ ↦ J(θ_k + λ u_k)``, so ``G`` is non-decreasing; equivalently
``B² ≤ 3AC`` by Cauchy–Schwarz, ``(Σ a² · a e)² ≤ Σ a⁴ Σ a² e²``, which
makes ``G' = 3Aλ² + 2Bλ + C ≥ 0``. The root is found in closed form by
Cardano's formula (:func:`cubic_real_root`), made robust against
cancellation, and refined from the data where the coefficients alone fix it
poorly, near a triple root (:func:`blmf_gain`).
"""

import math

import numpy as np

from ._core import SlidingWindow, SteepestDescentEstimator, check_scalar

__all__ = ["BLMF", "blmf_gain", "cubic_real_root"]

EPS = np.finfo(float).eps
NEWTON_STEPS = 3  # polishing steps after Cardano; each stops once |G| stops falling
TRIPLE_SPLIT = 3.0 * (64.0 * EPS) ** (2 / 3)  # −p up to which 3 real roots are 1
REFINEMENTS = 3  # most data re-expansions in blmf_gain after the first solve
REFINED = EPS ** (2 / 3)  # stop once |correction| ≤ ε^(2/3) |λ| (then ≲ ε is left)


def cubic_real_root(A, B, C, D):
    """Real root of ``A λ³ + B λ² + C λ + D`` (one real root) by Cardano, eq. (7.12).

    Parameters
    ----------
    A : float
        Cubic coefficient, finite and non-zero (``Σ a_j⁴`` for BLMF).
    B : float
        Quadratic coefficient, finite.
    C : float
        Linear coefficient, finite.
    D : float
        Constant coefficient, finite.

    Returns
    -------
    float
        The real root. If the cubic has a double root and a simple one
        (discriminant zero), the simple root.

    Raises
    ------
    ValueError
        If a coefficient is not finite, ``A = 0``, or the cubic has three
        distinct real roots (``q²/4 + p³/27 < 0``; impossible when
        ``B² ≤ 3AC``, the BLMF case of Theorem 8) farther apart than the
        splitting of a triple root by coefficient rounding (see Notes).

    Notes
    -----
    Thesis §7.3.2 (after Theorem 8), with ``b = B/(3A)``:
    ``p = C/A − 3b²``, ``q = D/A + 2b³ − (C/A) b``, ``m = ∛(q/2 ± √(q²/4 +
    p³/27))`` and ``λ = p/(3m) − m − b``. Made robust as follows:

    1. Cardano runs on the monic cubic in ``μ = λ/σ``, ``σ`` a power of two
       near the root bound ``max(|B/A|, |C/A|^{1/2}, |D/A|^{1/3})``, so
       ``p``, ``q``, ``q²`` and ``p³`` are O(1): no overflow or underflow.
    2. The sign in ``m`` is that of ``q``, so ``q/2 ± √·`` adds two numbers
       of the same sign (no cancellation); ``∛`` is the real cube root
       (``math.cbrt``, as ``numpy.cbrt``).
    3. ``p/(3m) − m`` cancels when ``m² ≈ p/3`` (small ``|q|``); it equals
       ``u + v`` for Cardano's ``u = p/(3m)``, ``v = −m`` with
       ``uv = −p/3`` and ``u³ + v³ = −q``, hence
       ``u + v = −q / (u² − uv + v²) = −q / (m² + p/3 + (p/(3m))²)``,
       whose denominator has no cancellation (``m = 0`` only if
       ``p = q = 0``: the triple root ``λ = −b``). When ``B² ≤ 3AC``,
       ``p ≥ 0`` in exact arithmetic and a round-off negative ``p`` is
       clamped to 0. So is a negative ``p`` above ``−3 (64 ε)^{2/3} ≈
       −1.7e-9`` (scaled): relative coefficient errors ``δ`` split a triple
       root into three real roots ``~δ^{1/3} σ`` apart, i.e.
       ``p ≈ −3 δ^{2/3}``, as BLMF sums rounded to ``≲ 64 ε`` can do.
    4. The shift ``λ = t − b`` still cancels when ``|λ| ≪ |b|``, e.g. in a
       converged BLMF with noise (small gradient, large errors); up to
       ``NEWTON_STEPS = 3`` Newton steps on the given cubic polish the root,
       each kept only while ``|G|`` decreases. The result is then as
       accurate as the evaluation of ``G`` allows: a relative error of a few
       ``ε κ``, ``κ = Σ|c_i λ^i| / |λ G'(λ)|`` the condition number of the
       root in the coefficients.

    Near a triple root (``B² ≈ 3AC``) ``κ`` is unbounded: ε-perturbations of
    the coefficients move the root by ``~ε^{1/3}`` relative, for any method
    that starts from the coefficients. :func:`blmf_gain` therefore refines
    the root from the data.
    """
    a, b, c, d = (check_scalar(n, v) for n, v in zip("ABCD", (A, B, C, D), strict=True))
    if a == 0.0:
        raise ValueError("A must be non-zero (the polynomial must be a cubic)")
    if a < 0.0:
        a, b, c, d = -a, -b, -c, -d
    root = _real_root(a, b, c, d, monotone=b * b <= 3.0 * a * c)
    if not math.isfinite(root):
        raise ValueError("the coefficient ratios B/A, C/A, D/A overflow")
    return root


def _real_root(a, b, c, d, monotone):
    """Cardano's real root of ``aλ³ + bλ² + cλ + d`` (``a > 0``), polished by Newton.

    NaN if the coefficient ratios overflow.
    """
    b1, c1, d1 = b / a, c / a, d / a
    bound = max(abs(b1), math.sqrt(abs(c1)), math.cbrt(abs(d1)))
    if bound == 0.0:
        return 0.0
    if not bound < math.inf:
        return math.nan
    sigma = math.ldexp(0.5, math.frexp(bound)[1])  # power of two in (bound/2, bound]
    # Monic cubic in μ = λ/σ with coefficients of magnitude ≤ 8 (σ a power of two).
    shift = b1 / sigma / 3.0  # the thesis's B/(3A), scaled
    cn = c1 / sigma / sigma
    p = cn - 3.0 * shift * shift
    if p < 0.0 and (monotone or p > -TRIPLE_SPLIT):
        p = 0.0
    q = d1 / sigma / sigma / sigma + 2.0 * shift * shift * shift - cn * shift
    disc = 0.25 * q * q + p * p * p / 27.0
    if disc < 0.0:
        raise ValueError(
            "the cubic has three distinct real roots (q²/4 + p³/27 < 0); "
            "cubic_real_root needs exactly one"
        )
    m = math.cbrt(0.5 * q + math.copysign(math.sqrt(disc), q))
    if m == 0.0:
        t = 0.0
    else:
        u = p / (3.0 * m)
        t = -q / (m * m + p / 3.0 + u * u)
    root = (t - shift) * sigma
    value = ((a * root + b) * root + c) * root + d
    for _ in range(NEWTON_STEPS):
        slope = (3.0 * a * root + 2.0 * b) * root + c
        if slope == 0.0:
            break
        trial = root - value / slope
        trial_value = ((a * trial + b) * trial + c) * trial + d
        if not abs(trial_value) < abs(value):
            break
        root, value = trial, trial_value
    return root


def _gain(a, e):
    """The BLMF gain for directions ``a`` and errors ``e``; NaN if ``A ∉ (0, ∞)``.

    Cardano on the cubic (7.12), then re-expansions of the cubic about the
    current root from the data, each solved by Cardano for the correction
    (see :func:`blmf_gain`). NaN also on overflow.
    """
    a2 = a * a
    a3 = a2 * a
    A = float(a2 @ a2)
    if not 0.0 < A < math.inf:
        return math.nan
    gain = 0.0
    r = e
    for _ in range(1 + REFINEMENTS):
        r2 = r * r
        # B, C, D of eq. (7.12) about λ = gain, with residuals r = e − gain a.
        correction = _real_root(
            A, -3.0 * float(a3 @ r), 3.0 * float(a2 @ r2), -float(a @ (r2 * r)), True
        )
        gain += correction
        if not abs(correction) > REFINED * abs(gain):
            break
        r = e - gain * a
    return gain


def blmf_gain(a, e):
    """Optimal BLMF correcting gain ``λ_g``: the minimiser of ``¼ Σ (e_j − λ a_j)⁴``.

        Parameters
        ----------
        a : array_like, shape (n,)
            Step directions ``a_j = φ_jᵀ u`` of the window's samples along the unit
            search direction ``u`` (units of ``y`` per unit of ``θ``); finite, not
            all zero.
        e : array_like, shape (n,)
            Prediction errors ``e_j = y_j − φ_jᵀ θ`` (units of ``y``); finite.

        Returns
        -------
        float
            ``λ_g``, the unique real root of the cubic (7.12) (Theorem 8).
            Positive when ``u`` is a descent direction (``Σ a_j e_j³ > 0``).

        Notes
        -----
        The coefficients of (7.12) are summed from the data and the cubic is
        solved by :func:`cubic_real_root`'s robust Cardano. That is accurate to
        ``ε κ`` in the coefficients, but close to a triple root, which occurs
        whenever the ratios ``e_j / a_j`` are nearly equal (always for a single
        sample, the first step after a contact, and often when the error is
        nearly along the search direction), the coefficients determine the root
        only to ``~ε^{1/3}``, while the data still determine it to a few ε. So
        the cubic is then re-expanded about the current root ``λ₀`` from the
        data, ``G(λ₀ + τ) = −Σ a_j (r_j − τ a_j)³`` with ``r_j = e_j − λ₀ a_j``
        (the same coefficient formulas with ``e`` replaced by ``r``), and solved
        again for the correction ``τ``. After a correction the error left is
        ``≲ ε^{1/3} |τ|`` even at a triple root, so the re-expansions stop once
        ``|τ| ≤ ε^{2/3} |λ|``: one (O(n)) in the usual case, at most
        ``TRIPLE_SPLIT = 3.0 * (64.0 * EPS) ** (2 / 3)  # −p up to which 3 real roots are 1
    REFINEMENTS = 3`` (three gain ``ε^{1/3}`` each at a triple root). The
        result is accurate to the conditioning of the minimiser in the data,
        ``~n ε Σ|a_j| r_j² (|e_j| + |λ a_j|) / (3 Σ a_j² r_j²)``.
    """
    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    if a.ndim != 1 or e.shape != a.shape:
        raise ValueError(
            f"a and e must be one-dimensional of the same shape; got {a.shape} and {e.shape}"
        )
    if not (np.isfinite(a).all() and np.isfinite(e).all()):
        raise ValueError("a and e must be finite (no NaN or inf)")
    if not np.any(a):
        raise ValueError("a must not be all zero (then A = Σ a_j⁴ = 0)")
    gain = _gain(a, e)
    if not math.isfinite(gain):
        raise ValueError("the sums of eq. (7.12) overflow or underflow")
    return gain


class BLMF(SteepestDescentEstimator):
    """Block least mean fourth: one optimal-gain steepest-descent step per sample.

    Eqs. (7.5), (7.9)–(7.12); the gain is :func:`blmf_gain` on the window.

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    window : int
        Block length ``L ≥ m`` (samples); appendix B uses 10, 50 and 100,
        §7.4.5 uses 50 and 300. The window grows from empty to ``L`` after
        construction or :meth:`reset`.
    initial_theta : array_like, shape (m,)
        ``θ_0``, finite (appendix B starts from zero).

    Notes
    -----
    Each step is O(L m): the errors, their cubes, the gradient (7.10) and
    the four sums of (7.12) over the window (a contiguous view of a doubled
    ring buffer), once more for the data refinement of :func:`blmf_gain`
    (twice or three times more near a triple root). No update is made (and
    :attr:`last_gain` is 0) if ``g = 0`` (all errors zero) or ``A = Σ a_j⁴`` vanishes or a sum
    overflows; in exact arithmetic ``g ≠ 0`` implies ``A > 0``, since
    ``Σ a_j e_j³ = ‖g‖``. As for BLMS, the thesis's ``θ_{k+1}`` is row ``k``
    of :meth:`run`.
    """

    window_type = SlidingWindow

    def _update(self, phi, y):
        self._a_priori_error(phi, y)
        self._window.push(phi, y)
        m = self.n_params
        rows = self._window.rows
        phis = rows[:, :m]
        e = rows[:, m] - phis @ self._theta
        g = -((e * e * e) @ phis)  # eq. (7.10)
        norm = math.sqrt(float(g @ g))
        self._last_gain = 0.0
        if not 0.0 < norm < math.inf:
            return
        u = g / -norm  # eq. (7.6)
        a = phis @ u
        gain = _gain(a, e)
        if math.isfinite(gain):
            self._theta = self._theta + gain * u  # eq. (7.5)
            self._last_gain = gain
