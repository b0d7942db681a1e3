"""Floating-point operations in one iteration of BLS, BLMF and EWRLS (Table 7.4, §7.4.6).

Table 7.4 gives the wall time of one iteration of each method (MATLAB on a
3.2 GHz Pentium IV); what it compares is the work each method does per
sample, which §7.4.6 states as complexity: batch least squares on the window
at every sample is ``O(max(P³, W P²))`` for ``P`` parameters and ``W``
samples, EWRLS is ``O(P²)`` whatever the window, and BLMF costs more than BLS
"due to the heavy computations involved in finding the coefficients of the
cubic polynomial in (7.12)". The functions here count those operations
exactly, one flop for each scalar addition, subtraction, multiplication,
division, square root or cube root (a sign change is free), in the
formulations the thesis timed:

* BLS, eqs. (7.23)–(7.24): ``θ = (ΦᵀΦ)⁻¹ ΦᵀY`` formed and solved anew on the
  window at every sample (the symmetric ``ΦᵀΦ``, ``ΦᵀY``, a Cholesky
  factorisation and two triangular solves);
* EWRLS, eqs. (7.20)–(7.22): the gain, the a-priori error, the update of
  ``θ`` and of the symmetric covariance (divided by the forgetting factor);
* BLMF, eqs. (7.5), (7.9)–(7.12): the window's errors and their cubes, the
  gradient (7.10) and its norm, the direction ``u``, ``a_j = φ_jᵀu``, the four
  coefficients of the cubic (7.12), its real root by Cardano's formula and
  the step (7.5).

They count the thesis's formulations, not this package's implementation
(:class:`~teleop_drake.estimation.bls.BLS` updates its window sums
incrementally, :func:`~teleop_drake.estimation.blmf.blmf_gain` refines the
root from the data), so the counts are a machine-independent reading of
Table 7.4; ``benchmarks/bench_estimators.py`` times this package's cores.
"""

from ._core import check_count

__all__ = ["CARDANO_FLOPS", "bls_flops", "blmf_flops", "ewrls_flops", "iteration_flops"]

# The one real root of A λ³ + B λ² + C λ + D (Theorem 8) by Cardano's formula:
# b, c, d = B/A, C/A, D/A (3); p = c − b²/3 (3); q = 2b³/27 − bc/3 + d (6);
# Δ = (q/2)² + (p/3)³ (6); √Δ (1); ∛(−q/2 ± √Δ) (2 × 2); λ = u + v − b/3 (3).
CARDANO_FLOPS = 3 + 3 + 6 + 6 + 1 + 2 * 2 + 3


def _dot(n):
    """Flops of a dot product of two length-``n`` vectors."""
    return 2 * n - 1


def _check(n_params, window):
    check_count("n_params", n_params, 1)
    check_count("window", window, n_params, "n_params")


def bls_flops(n_params, window):
    """Flops of one BLS iteration, eqs. (7.23)–(7.24), solved anew on the window.

    Parameters
    ----------
    n_params : int
        Number ``P ≥ 1`` of parameters.
    window : int
        Window length ``W ≥ P`` (samples).

    Returns
    -------
    int
        ``P(P+1)/2`` dot products of length ``W`` for ``ΦᵀΦ`` (symmetric),
        ``P`` for ``ΦᵀY``, ``(2P³ + 3P² + P)/6`` for the Cholesky factor and
        ``2P²`` for the two triangular solves: ``10W + 8`` for ``P = 2``.

    Raises
    ------
    ValueError
        If ``n_params < 1`` or ``window < n_params``.
    """
    _check(n_params, window)
    p = n_params
    gram = p * (p + 1) // 2 * _dot(window)
    right_side = p * _dot(window)
    cholesky = (2 * p**3 + 3 * p**2 + p) // 6
    return gram + right_side + cholesky + 2 * p * p


def ewrls_flops(n_params):
    """Flops of one EWRLS iteration, eqs. (7.20)–(7.22) (no window).

    Parameters
    ----------
    n_params : int
        Number ``P ≥ 1`` of parameters.

    Returns
    -------
    int
        ``Pφ`` (``P(2P−1)``), ``φᵀPφ`` and ``λ + φᵀPφ`` (``2P``), the gain
        (``P`` divisions), the a-priori error (``2P``), ``θ + K e`` (``2P``) and
        ``(P − K(Pφ)ᵀ)/λ`` (``3P²``): ``5P² + 6P``, 32 for ``P = 2``.

    Raises
    ------
    ValueError
        If ``n_params < 1``.
    """
    check_count("n_params", n_params, 1)
    p = n_params
    return p * _dot(p) + 2 * p + p + 2 * p + 2 * p + 3 * p * p


def blmf_flops(n_params, window):
    """Flops of one BLMF iteration, eqs. (7.5), (7.9)–(7.12).

    Parameters
    ----------
    n_params : int
        Number ``P ≥ 1`` of parameters.
    window : int
        Window length ``W ≥ P`` (samples).

    Returns
    -------
    int
        The errors ``e_j = y_j − φ_jᵀθ`` (``2PW``), ``e_j²`` and ``e_j³``
        (``2W``), ``g = −Σ φ_j e_j³`` (``P(2W−1)``), ``‖g‖`` (``2P``),
        ``u = −g/‖g‖`` (``P``), ``a_j = φ_jᵀu`` (``W(2P−1)``), the coefficients
        of (7.12) (``a²``, ``a³``, ``a⁴``, ``a³e``, ``a²e²``: ``5W``; three sums
        and two factors 3: ``3W − 1``; ``D = −‖g‖`` free), the root
        (:data:`CARDANO_FLOPS`) and ``θ + λu`` (``2P``): ``21W + 33`` for
        ``P = 2``.

    Raises
    ------
    ValueError
        If ``n_params < 1`` or ``window < n_params``.
    """
    _check(n_params, window)
    p, w = n_params, window
    errors = w * 2 * p + 2 * w
    gradient = p * _dot(w) + 2 * p + p
    projections = w * _dot(p)
    coefficients = 5 * w + 3 * (w - 1) + 2
    return errors + gradient + projections + coefficients + CARDANO_FLOPS + 2 * p


def iteration_flops(method, n_params, window):
    """Flops of one iteration of ``method`` (``"BLS"``, ``"BLMF"`` or ``"EWRLS"``).

    Parameters
    ----------
    method : str
        ``"BLS"``, ``"BLMF"`` or ``"EWRLS"``.
    n_params : int
        Number ``P ≥ 1`` of parameters.
    window : int
        Window length ``W ≥ P`` (samples; EWRLS ignores it).

    Returns
    -------
    int
        :func:`bls_flops`, :func:`blmf_flops` or :func:`ewrls_flops`.

    Raises
    ------
    ValueError
        If ``method`` is not one of the three, or as the counting function.
    """
    if method == "BLS":
        return bls_flops(n_params, window)
    if method == "BLMF":
        return blmf_flops(n_params, window)
    if method == "EWRLS":
        return ewrls_flops(n_params)
    raise ValueError(f"method must be 'BLS', 'BLMF' or 'EWRLS'; got {method!r}")
