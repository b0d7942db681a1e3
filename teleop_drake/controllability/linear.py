"""Linear controllability of a pair ``(A, B)`` (thesis §8.5, eq. (8.27)); plain numpy.

The Kalman matrix (8.27), :func:`rank_report` (singular values, the MATLAB
rank tolerance ``max(size)·eps(σ_max)``, condition number), physical scaling
(:func:`scale_pair`) and diagonal balancing (:func:`balance_pair`), the PBH
test (:func:`pbh_test`), an estimate of the distance to uncontrollability
(:func:`distance_to_uncontrollability`) and the orthogonal staircase
(:func:`controllable_subspace_dimension`), combined in
:func:`linear_controllability_report`.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

__all__ = [
    "LinearControllabilityReport",
    "PBHReport",
    "RankReport",
    "balance_pair",
    "controllable_subspace_dimension",
    "distance_to_uncontrollability",
    "kalman_matrix",
    "linear_controllability_report",
    "pbh_test",
    "rank_report",
    "scale_pair",
]

_EPS = np.finfo(float).eps


# Rank of a matrix
# ----------------------------------------------------------------------------


@dataclass
class RankReport:
    """Singular-value rank of one matrix.

    Attributes
    ----------
    singular_values : numpy.ndarray, shape (min(rows, cols),)
        Descending.
    tolerance : float
        The threshold used: MATLAB's ``rank`` default
        ``max(size)·eps(σ_max)`` unless another was given.
    rank : int
        Number of singular values above ``tolerance``.
    numpy_rank : int
        ``numpy.linalg.matrix_rank`` (threshold ``σ_max·max(size)·ε``; the
        same as MATLAB's up to the spacing of ``σ_max``).
    condition_number : float
        ``σ_max/σ_min`` (``inf`` if ``σ_min = 0``).
    """

    singular_values: np.ndarray
    tolerance: float
    rank: int
    numpy_rank: int
    condition_number: float


def rank_report(matrix, *, row_scale=None, column_scale=None, tolerance=None):
    """Rank, tolerance and condition number of ``diag(r)⁻¹ M diag(c)``.

    ``r = row_scale`` and ``c = column_scale`` (ones when omitted).

    Parameters
    ----------
    matrix : array_like, shape (r, c)
        The matrix ``M`` (real or complex).
    row_scale : array_like, shape (r,), optional
        Characteristic magnitude of each row's quantity; rows are divided by
        it (express each row in its own units). Default: no scaling.
    column_scale : array_like, shape (c,), optional
        Characteristic magnitude of each column's driving quantity; columns
        are multiplied by it. Default: no scaling.
    tolerance : float, optional
        Absolute singular-value threshold. Default: MATLAB's
        ``max(r, c)·eps(σ_max)``, with ``eps(x)`` the spacing of doubles at
        ``x`` (``numpy.spacing``).

    Returns
    -------
    RankReport
        Of the scaled matrix. Row and column scalings are nonsingular, so
        the exact rank is unchanged; the numerical rank is not.
    """
    M = np.array(matrix, dtype=complex if np.iscomplexobj(matrix) else float)
    if M.ndim != 2 or M.size == 0:
        raise ValueError(f"matrix must be a non-empty 2-D array, got shape {M.shape}")
    if row_scale is not None:
        M = M / np.asarray(row_scale, dtype=float)[:, np.newaxis]
    if column_scale is not None:
        M = M * np.asarray(column_scale, dtype=float)[np.newaxis, :]
    s = np.linalg.svd(M, compute_uv=False)
    if tolerance is None:
        tolerance = max(M.shape) * np.spacing(s[0])
    cond = s[0] / s[-1] if s[-1] > 0 else np.inf
    return RankReport(
        singular_values=s,
        tolerance=float(tolerance),
        rank=int(np.sum(s > tolerance)),
        numpy_rank=int(np.linalg.matrix_rank(M)),
        condition_number=float(cond),
    )


def kalman_matrix(A, B):
    """Kalman controllability matrix ``C_L = [B, AB, …, A^{n−1} B]``, eq. (8.27).

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.

    Returns
    -------
    numpy.ndarray, shape (n, n·m)
        Blocks ``A^k B`` for ``k = 0 … n−1``.
    """
    A = np.asarray(A, dtype=float)
    block = np.asarray(B, dtype=float)
    blocks = []
    for _ in range(A.shape[0]):
        blocks.append(block)
        block = A @ block
    return np.hstack(blocks)


def scale_pair(A, B, state_scale, input_scale, time_scale):
    """Nondimensionalise ``ẋ = A x + B u``: ``x = S_x z``, ``u = S_u w``, ``t = τ s``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix (1/s).
    B : array_like, shape (n, m)
        Input matrix (state units per second per input unit).
    state_scale : array_like, shape (n,)
        Characteristic magnitude of each state, ``S_x`` (state units).
    input_scale : array_like, shape (m,)
        Characteristic magnitude of each input, ``S_u`` (input units).
    time_scale : float
        Characteristic time ``τ`` (s), > 0.

    Returns
    -------
    A_scaled : numpy.ndarray, shape (n, n)
        ``τ S_x⁻¹ A S_x``.
    B_scaled : numpy.ndarray, shape (n, m)
        ``τ S_x⁻¹ B S_u``. ``dz/ds = A_scaled z + B_scaled w``; eigenvalues
        are multiplied by ``τ``.
    """
    sx = np.asarray(state_scale, dtype=float)
    su = np.asarray(input_scale, dtype=float)
    A_scaled = time_scale * np.asarray(A, dtype=float) * sx[np.newaxis, :] / sx[:, None]
    B_scaled = time_scale * np.asarray(B, dtype=float) * su[np.newaxis, :] / sx[:, None]
    return A_scaled, B_scaled


def balance_pair(A, B):
    """Diagonal balancing of ``[[A, B], [0, 0]]``, like MATLAB's ``ssbal``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.

    Returns
    -------
    A_balanced : numpy.ndarray, shape (n, n)
        ``T_x⁻¹ A T_x``.
    B_balanced : numpy.ndarray, shape (n, m)
        ``T_x⁻¹ B T_u``.
    state_scale : numpy.ndarray, shape (n,)
        ``diag(T_x)`` (powers of 2, from ``scipy.linalg.matrix_balance``
        without permutation).
    input_scale : numpy.ndarray, shape (m,)
        ``diag(T_u)``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    _, (scale, _) = scipy.linalg.matrix_balance(augmented, permute=False, separate=True)
    tx, tu = scale[:n], scale[n:]
    return (
        A * tx[np.newaxis, :] / tx[:, None],
        B * tu[np.newaxis, :] / tx[:, None],
        tx,
        tu,
    )


@dataclass
class PBHReport:
    """Popov–Belevitch–Hautus test of ``(A, B)`` at every eigenvalue of ``A``.

    Attributes
    ----------
    eigenvalues : numpy.ndarray, shape (n,)
        Eigenvalues ``λ`` of ``A`` (same units as ``A``).
    sigma_min_relative : numpy.ndarray, shape (n,)
        ``σ_min([A − λI, B]) / ‖[A, B]‖₂`` per eigenvalue; 0 means ``λ`` is an
        uncontrollable mode. Robust also for repeated eigenvalues.
    left_eigenvector_relative : numpy.ndarray, shape (n,)
        ``‖wᴴ B‖ / (‖w‖ ‖B‖)`` for the left eigenvector ``w`` of ``λ``. Only
        meaningful for simple eigenvalues (a defective ``A`` has no basis of
        left eigenvectors).
    """

    eigenvalues: np.ndarray
    sigma_min_relative: np.ndarray
    left_eigenvector_relative: np.ndarray

    @property
    def min_sigma(self):
        """Smallest ``sigma_min_relative`` and its eigenvalue, ``(float, complex)``."""
        k = int(np.argmin(self.sigma_min_relative))
        return float(self.sigma_min_relative[k]), complex(self.eigenvalues[k])


def pbh_test(A, B):
    """PBH rank test: ``rank [A − λI, B] = n`` for every eigenvalue ``λ`` of ``A``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.

    Returns
    -------
    PBHReport
        Relative ``σ_min`` and left-eigenvector measures per eigenvalue.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    norm = np.linalg.norm(np.hstack([A, B]), 2)
    eigenvalues, left = scipy.linalg.eig(A, left=True, right=False)
    sigma = np.empty(n)
    wb = np.empty(n)
    b_norm = np.linalg.norm(B, 2)
    for k, lam in enumerate(eigenvalues):
        pencil = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        sigma[k] = np.linalg.svd(pencil, compute_uv=False)[-1] / norm
        w = left[:, k]
        wb[k] = np.linalg.norm(w.conj() @ B) / (np.linalg.norm(w) * b_norm)
    return PBHReport(eigenvalues, sigma, wb)


def distance_to_uncontrollability(A, B):
    """Estimate ``min_{λ∈ℂ} σ_min([A − λI, B])`` (Eising), relative to ``‖[A, B]‖₂``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.

    Returns
    -------
    distance : float
        Relative distance: the smallest perturbation ``‖[ΔA, ΔB]‖₂`` that
        makes the pair uncontrollable, divided by ``‖[A, B]‖₂``.
    minimizer : complex
        The ``λ`` attaining it.

    Notes
    -----
    Eising's characterisation (complex perturbations). A local Nelder–Mead
    search over ``λ`` starts at every eigenvalue of ``A``, so the result is
    an upper bound, tight when the minimizer lies near an eigenvalue (the
    usual case for lightly coupled modes); it never exceeds the PBH value.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    norm = np.linalg.norm(np.hstack([A, B]), 2)
    identity = np.eye(n)
    # [A − λI, B], its A − λI block rewritten in place at every evaluation.
    pencil = np.hstack([A, B]).astype(complex)
    block = pencil[:, :n]

    def objective(z):
        np.subtract(A, (z[0] + 1j * z[1]) * identity, out=block)
        return np.linalg.svd(pencil, compute_uv=False)[-1] / norm

    best = (np.inf, 0j)
    for lam in np.linalg.eigvals(A):
        start = np.array([lam.real, lam.imag])
        size = 0.05 * max(abs(lam), norm * 1e-3)
        simplex = np.array([start, start + [size, 0.0], start + [0.0, size]])
        result = scipy.optimize.minimize(
            objective,
            start,
            method="Nelder-Mead",
            options={"initial_simplex": simplex, "xatol": 1e-10 * norm, "fatol": 1e-16},
        )
        at_start = objective(start)
        value, z = (
            (result.fun, result.x) if result.fun < at_start else (at_start, start)
        )
        if value < best[0]:
            best = (float(value), complex(z[0], z[1]))
    return best


def controllable_subspace_dimension(A, B, *, tolerance=None):
    """Dimension of the controllable subspace by the orthogonal staircase.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.
    tolerance : float, optional
        Absolute threshold for a new direction. Default:
        ``n·ε·max(‖A‖₁, ‖B‖₁)`` (MATLAB ``ctrbf`` uses ``n·ε·‖A‖₁``).

    Returns
    -------
    int
        ``dim span{B, AB, …}`` computed by block Arnoldi with full
        reorthogonalisation: each step keeps only the new orthonormal
        directions of ``A V_k`` (SVD rank decision), so powers of ``A`` are
        never formed. This is the numerically stable alternative to the
        Kalman rank (Varga, Paige 1981).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    if tolerance is None:
        tolerance = n * _EPS * max(np.linalg.norm(A, 1), np.linalg.norm(B, 1))
    basis = np.zeros((n, 0))
    block = B
    while basis.shape[1] < n:
        for _ in range(2):
            block = block - basis @ (basis.T @ block)
        U, s, _ = np.linalg.svd(block, full_matrices=False)
        new = U[:, : int(np.sum(s > tolerance))]
        if new.shape[1] == 0:
            break
        basis = np.hstack([basis, new])
        block = A @ new
    return basis.shape[1]


@dataclass
class LinearControllabilityReport:
    """Everything :func:`linear_controllability_report` computes for ``(A, B)``.

    Attributes
    ----------
    eigenvalues : numpy.ndarray, shape (n,)
        Eigenvalues of ``A`` (1/s).
    kalman_raw : RankReport
        Kalman matrix (8.27) of the pair as given.
    kalman_scaled : RankReport
        Kalman matrix of the nondimensional pair (:func:`scale_pair`).
    kalman_balanced : RankReport
        Kalman matrix of the balanced pair (:func:`balance_pair`) with every
        column normalised to unit length (a nonsingular right factor).
    staircase_raw : int
        :func:`controllable_subspace_dimension` of the raw pair.
    staircase_scaled : int
        The same for the nondimensional pair.
    pbh : PBHReport
        PBH test of the nondimensional pair; its ``eigenvalues`` are
        converted back to 1/s.
    distance : float
        :func:`distance_to_uncontrollability` of the nondimensional pair.
    distance_eigenvalue : complex
        Its minimizer, converted back to 1/s.
    """

    eigenvalues: np.ndarray
    kalman_raw: RankReport
    kalman_scaled: RankReport
    kalman_balanced: RankReport
    staircase_raw: int
    staircase_scaled: int
    pbh: PBHReport
    distance: float
    distance_eigenvalue: complex


def linear_controllability_report(A, B, *, state_scale, input_scale, time_scale):
    """Raw, scaled and balanced Kalman ranks, staircase, PBH and distance.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix (1/s).
    B : array_like, shape (n, m)
        Input matrix.
    state_scale : array_like, shape (n,)
        Characteristic state magnitudes (see :func:`scale_pair`).
    input_scale : array_like, shape (m,)
        Characteristic input magnitudes.
    time_scale : float
        Characteristic time (s).

    Returns
    -------
    LinearControllabilityReport
        See its attributes.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    As, Bs = scale_pair(A, B, state_scale, input_scale, time_scale)
    Ab, Bb, _, _ = balance_pair(A, B)
    balanced = kalman_matrix(Ab, Bb)
    balanced = balanced / np.linalg.norm(balanced, axis=0)[np.newaxis, :]
    distance, lam = distance_to_uncontrollability(As, Bs)
    pbh = pbh_test(As, Bs)
    pbh.eigenvalues = pbh.eigenvalues / time_scale
    return LinearControllabilityReport(
        eigenvalues=np.linalg.eigvals(A),
        kalman_raw=rank_report(kalman_matrix(A, B)),
        kalman_scaled=rank_report(kalman_matrix(As, Bs)),
        kalman_balanced=rank_report(balanced),
        staircase_raw=controllable_subspace_dimension(A, B),
        staircase_scaled=controllable_subspace_dimension(As, Bs),
        pbh=pbh,
        distance=distance,
        distance_eigenvalue=lam / time_scale,
    )


# ----------------------------------------------------------------------------
