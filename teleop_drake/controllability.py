"""Controllability and accessibility of Drake systems; needle study (§8.5, §8.7).

Three layers.

1. **Linear tools** for a pair ``(A, B)``: the Kalman matrix (8.27),
   :func:`rank_report` (singular values, the MATLAB rank tolerance
   ``max(size)·eps(σ_max)``, condition number), physical scaling
   (:func:`scale_pair`) and diagonal balancing (:func:`balance_pair`), the
   PBH test (:func:`pbh_test`), an estimate of the distance to
   uncontrollability (:func:`distance_to_uncontrollability`) and the
   orthogonal staircase (:func:`controllable_subspace_dimension`), combined
   in :func:`linear_controllability_report`.
2. **Nonlinear tools**: :class:`ControlAffineModel` extracts
   ``ẋ = f(x) + G(x) u`` and the exact Jacobians ``Df``, ``DG_i`` from any
   Drake ``System`` with continuous state by ``AutoDiffXd``;
   :class:`VectorField`, :func:`lie_bracket` and :func:`iterated_bracket`
   build brackets (exact where every Jacobian is exact, central differences
   with a Richardson error estimate otherwise); :func:`accessibility_report`
   ranks a set of brackets with the error estimate taken into account.
   :func:`symbolic_lie_bracket` and :func:`rigid_needle_symbolic_controllability`
   do the rigid needle (8.6)–(8.13) exactly with ``pydrake.symbolic``.
3. **The needle study** :func:`needle_controllability_study`, for the RP2R
   plant of :mod:`teleop_drake.systems.needle` with linear node springs as
   the tissue (:class:`~teleop_drake.systems.needle.NodeSpringTissue`).

Sign convention
---------------
``[X, Y](x) = DY(x) X(x) − DX(x) Y(x)``, the thesis's definition below
(8.10); ``ad_X^k Y = [X, ad_X^{k−1} Y]``. For a linear drift ``f = A x`` and
a constant ``g = b`` this gives ``ad_f^k g = (−A)^k b``. (8.12)–(8.13) write
``[f, g_i] = (∂f/∂X) g_i``, which is ``−[f, g_i]`` in that same convention;
the sign does not change any rank.

Findings at the §8.7.2 operating point (default parameters, 10 kN/m springs at
all three nodes; 19 one-at-a-time points plus 4 along a short push; see
:func:`needle_controllability_study` and ``tests/test_controllability.py``)
-------------------------------------------------------------------------------
* Rigid needle: ``Ψ`` of (8.13) is reproduced exactly (up to the column
  sign above). It depends on neither the state nor the tissue forces, and
  ``det Ψ = 1/(9 m² (14 m L² + 3 I)²) ≠ 0``: rank 4 everywhere (claim
  ``ch8.rigid_controllable``). The rigid MBP variant with the same springs
  also has ``[g, ad_f g]`` of rank 4 (scaled condition number ≈ 58).
* Flexible needle, linearized: the raw SI Kalman matrix (8.27) has MATLAB
  rank 4–5 with condition number 1e21–1e25, and Drake's ``IsControllable``
  says no: the thesis's symptom (rank < 8, 1e13–1e16 with its unpublished
  parameters). Nondimensionalised (``ℓ = L``, ``μ = m``, ``τ = √(m/k)``)
  the rank is 8 at every point (condition 2e3–2e8); balanced with unit
  columns it is 8 (condition 17–7e4); the orthogonal staircase finds 8
  directions even on the raw SI pair. The PBH margin
  ``min_λ σ_min[A − λI, B]/‖[A, B]‖`` (nondimensional) is 4e-6–5e-4 and
  the distance to uncontrollability 2e-6–5e-4, ≥ 1e10 × ε. The weakest
  modes are the three lightly damped node–tissue oscillations near
  ``√(k/m) ≈ 6.3e3 rad/s``, which have almost the same frequency. The rank
  deficiency is a numerical artefact of the Kalman matrix of a stiff,
  badly scaled model, not a structural property.
* Nonlinear: the columns ``[g1, g2]`` and ``[g1, [g1, g2]]`` of the CNL
  matrix (8.23) are **identically zero** for any mechanical system whose
  input fields are ``(0, M⁻¹(q) B)``: ``g_1`` has no ``q`` part and ``g_2``
  depends only on ``q``. (8.23) therefore has rank ≤ 6 < 8 at every state,
  by construction (6 at every point here). Replacing them by
  ``ad_f³ g_1``, ``ad_f³ g_2`` gives rank 8 after scaling at every point
  (8 also within the difference-error bound at 22 of 23 points, 7 at
  ``θ = π/2``).
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.autodiffutils import (
    AutoDiffXd,
    ExtractGradient,
    ExtractValue,
    InitializeAutoDiff,
)
from pydrake.symbolic import Expression, Variable, uninterpreted_function
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    FirstOrderTaylorApproximation,
    IsControllable,
    LinearSystem,
)

from teleop_drake.systems.needle import (
    AddNeedlePlant,
    NeedleParams,
    NodeSpringTissue,
    needle_coordinate_names,
    needle_node_positions,
)

__all__ = [
    "DEFAULT_DEVIATIONS",
    "AccessibilityReport",
    "CharacteristicScales",
    "ControlAffineModel",
    "LinearControllabilityReport",
    "MakeNeedleSpringTissueDiagram",
    "NeedleControllabilityPoint",
    "NeedleControllabilityStudy",
    "NeedleOperatingPoint",
    "PBHReport",
    "RankReport",
    "RigidNeedleSymbolicResult",
    "VectorField",
    "accessibility_fields",
    "accessibility_report",
    "balance_pair",
    "controllable_subspace_dimension",
    "distance_to_uncontrollability",
    "iterated_bracket",
    "kalman_matrix",
    "lie_bracket",
    "linear_controllability_report",
    "needle_characteristic_scales",
    "needle_controllability_study",
    "pbh_test",
    "rank_report",
    "rigid_needle_symbolic_controllability",
    "scale_pair",
    "symbolic_lie_bracket",
    "thesis_cnl_fields",
]

_EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------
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


# ----------------------------------------------------------------------------
# Linear pairs (A, B)
# ----------------------------------------------------------------------------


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
    Bc = B.astype(complex)

    def objective(z):
        pencil = np.hstack([A - (z[0] + 1j * z[1]) * identity, Bc])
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
# Vector fields and Lie brackets
# ----------------------------------------------------------------------------


class VectorField:
    """A vector field ``X: ℝⁿ → ℝⁿ``, with its exact Jacobian if known.

    Parameters
    ----------
    value : callable
        ``value(x) -> ndarray (n,)``.
    jacobian : callable, optional
        ``jacobian(x) -> ndarray (n, n)``, exact. Without it, directional
        derivatives are central differences (:meth:`directional_derivative`).
    name : str
        Label, e.g. ``"[f,g1]"``.
    word : tuple of str
        The generators in the bracket, e.g. ``("f", "g1")``; used to scale
        its column (:func:`accessibility_report`). Default ``(name,)``.
    error : callable, optional
        ``error(x) -> ndarray (n,)``: componentwise estimate of the absolute
        error of ``value(x)``. Default: exact (zeros).
    """

    def __init__(self, value, jacobian=None, *, name="X", word=None, error=None):
        self._value = value
        self._jacobian = jacobian
        self.name = name
        self.word = tuple(word) if word is not None else (name,)
        self._error = error

    @property
    def has_exact_jacobian(self):
        """Whether :meth:`jacobian` is exact."""
        return self._jacobian is not None

    def __call__(self, x):
        """Evaluate ``X(x)`` at the point ``x`` (n,); see :meth:`evaluate`."""
        return np.asarray(self._value(np.asarray(x, dtype=float)), dtype=float)

    def evaluate(self, x):
        """Value and componentwise error estimate at a point.

        Parameters
        ----------
        x : array_like, shape (n,)
            Point.

        Returns
        -------
        value : numpy.ndarray, shape (n,)
            ``X(x)``.
        error : numpy.ndarray, shape (n,)
            Absolute error estimate (zeros for an exact field).
        """
        value = self(x)
        if self._error is None:
            return value, np.zeros_like(value)
        return value, np.abs(np.asarray(self._error(x), dtype=float))

    def jacobian(self, x):
        """Exact Jacobian ``DX(x)``.

        Parameters
        ----------
        x : array_like, shape (n,)
            Point.

        Returns
        -------
        numpy.ndarray, shape (n, n)
            ``∂X/∂x``. Raises ``ValueError`` if the field has none.
        """
        if self._jacobian is None:
            raise ValueError(f"{self.name} has no exact Jacobian")
        return np.asarray(self._jacobian(np.asarray(x, dtype=float)), dtype=float)

    def directional_derivative(self, x, direction, *, state_scale=None, step=1e-3):
        """``DX(x)·v`` and a componentwise error estimate.

        Exact if the Jacobian is known. Otherwise central differences at
        steps ``h`` and ``h/2`` combined by Richardson extrapolation,
        ``D_R = (4 D(h/2) − D(h))/3``; the error estimate is
        ``|D_R − D(h/2)|`` plus the errors of the evaluated ``X`` divided by
        the step.

        Parameters
        ----------
        x : array_like, shape (n,)
            Point.
        direction : array_like, shape (n,)
            ``v``.
        state_scale : array_like, shape (n,), optional
            Characteristic state magnitudes; ``h`` is chosen so that the
            step ``h v`` is ``step`` in the scaled infinity norm.
        step : float
            Relative step in scaled coordinates (default 1e-3: the
            Richardson truncation error is O(step⁴) and the rounding error
            O(ε/step)).

        Returns
        -------
        derivative : numpy.ndarray, shape (n,)
            ``DX(x) v``.
        error : numpy.ndarray, shape (n,)
            Componentwise absolute error estimate.
        """
        x = np.asarray(x, dtype=float)
        v = np.asarray(direction, dtype=float)
        if self._jacobian is not None:
            return self.jacobian(x) @ v, np.zeros_like(x)
        scale = np.ones_like(x) if state_scale is None else np.asarray(state_scale)
        size = np.max(np.abs(v) / scale)
        if size == 0.0:
            return np.zeros_like(x), np.zeros_like(x)
        h = step / size

        def central(hh):
            plus, e_plus = self.evaluate(x + hh * v)
            minus, e_minus = self.evaluate(x - hh * v)
            return (plus - minus) / (2 * hh), (e_plus + e_minus) / (2 * hh)

        d1, e1 = central(h)
        d2, e2 = central(h / 2)
        richardson = (4 * d2 - d1) / 3
        return richardson, np.abs(richardson - d2) + (4 * e2 + e1) / 3


def _relative_size(error, value, state_scale):
    """``‖e/s‖∞ / ‖v/s‖∞``: relative error of a direction (0 if exact)."""
    scale = np.ones_like(value) if state_scale is None else np.asarray(state_scale)
    size = np.max(np.abs(value) / scale)
    return 0.0 if size == 0.0 else float(np.max(error / scale) / size)


def lie_bracket(X, Y, x, *, state_scale=None, step=1e-3):
    """``[X, Y](x) = DY(x) X(x) − DX(x) Y(x)`` with an error estimate.

    Parameters
    ----------
    X : VectorField
        First field.
    Y : VectorField
        Second field.
    x : array_like, shape (n,)
        Point.
    state_scale : array_like, shape (n,), optional
        Characteristic state magnitudes for the difference steps.
    step : float
        Relative difference step (see :meth:`VectorField.directional_derivative`).

    Returns
    -------
    value : numpy.ndarray, shape (n,)
        The bracket; exact (up to rounding) if both fields have exact
        Jacobians and exact values.
    error : numpy.ndarray, shape (n,)
        Componentwise absolute error estimate: the difference errors plus
        the errors of ``X(x)`` and ``Y(x)`` carried through the derivatives
        (``|DX| e_Y`` with an exact Jacobian, a relative-direction estimate
        otherwise).
    """
    x = np.asarray(x, dtype=float)
    xv, xe = X.evaluate(x)
    yv, ye = Y.evaluate(x)
    dy, dy_err = Y.directional_derivative(x, xv, state_scale=state_scale, step=step)
    dx, dx_err = X.directional_derivative(x, yv, state_scale=state_scale, step=step)
    error = dy_err + dx_err
    if np.any(ye):
        if X.has_exact_jacobian:
            error = error + np.abs(X.jacobian(x)) @ ye
        else:
            error = error + np.abs(dx) * _relative_size(ye, yv, state_scale)
    if np.any(xe):
        error = error + np.abs(dy) * _relative_size(xe, xv, state_scale)
    return dy - dx, error


def _bracket_field(X, Y, state_scale, step):
    """The field ``[X, Y]`` as a :class:`VectorField` (finite-difference Jacobian)."""
    cache = {}

    def evaluate(x):
        key = np.asarray(x, dtype=float).tobytes()
        if key not in cache:
            cache[key] = lie_bracket(X, Y, x, state_scale=state_scale, step=step)
        return cache[key]

    return VectorField(
        lambda x: evaluate(x)[0],
        name=f"[{X.name},{Y.name}]",
        word=X.word + Y.word,
        error=lambda x: evaluate(x)[1],
    )


def iterated_bracket(X, Y, order, *, state_scale=None, step=1e-3):
    """``ad_X^k Y`` as a :class:`VectorField`, ``k = order`` (``ad_X^0 Y = Y``).

    Parameters
    ----------
    X : VectorField
        The field that acts (``f`` for ``ad_f^k g``).
    Y : VectorField
        The field acted on.
    order : int
        ``k`` ≥ 0.
    state_scale : array_like, shape (n,), optional
        Characteristic state magnitudes for difference steps.
    step : float
        Relative difference step.

    Returns
    -------
    VectorField
        ``ad_X^k Y``. The first bracket is exact when ``X`` and ``Y`` have
        exact Jacobians; each further level adds one central difference
        (error estimate carried along, see :meth:`VectorField.evaluate`).
    """
    if order < 0:
        raise ValueError(f"order must be >= 0, got {order}")
    field_ = Y
    for _ in range(order):
        field_ = _bracket_field(X, field_, state_scale, step)
    return field_


@dataclass
class AccessibilityReport:
    """Rank of a matrix of vector-field columns at one point.

    Attributes
    ----------
    names : list of str
        Column labels, e.g. ``"[f,[f,g1]]"``.
    matrix : numpy.ndarray, shape (n, k)
        The columns ``X_j(x)`` in physical units.
    errors : numpy.ndarray, shape (n, k)
        Componentwise error estimate of each column (physical units).
    raw : RankReport
        Of ``matrix``.
    scaled : RankReport
        Of the nondimensional matrix: rows divided by the state scale,
        column ``j`` multiplied by ``τ^{len(word)} Π S_u(g_i)``.
    balanced : RankReport
        Rows divided by the balancing state scale of the local
        linearization, columns normalised to unit length.
    certified_rank : int
        Number of scaled singular values above both the MATLAB tolerance
        and the Frobenius norm of the scaled error matrix (Weyl: then they
        are nonzero for the exact matrix, if the error estimates hold).
    """

    names: list
    matrix: np.ndarray
    errors: np.ndarray
    raw: RankReport
    scaled: RankReport
    balanced: RankReport
    certified_rank: int


def accessibility_report(
    fields,
    x,
    *,
    state_scale,
    input_scale,
    time_scale,
    input_names,
    balancing_scale=None,
):
    """Evaluate vector fields at ``x`` and report raw, scaled and balanced ranks.

    Parameters
    ----------
    fields : sequence of VectorField
        The columns, e.g. :func:`thesis_cnl_fields`.
    x : array_like, shape (n,)
        Point.
    state_scale : array_like, shape (n,)
        Characteristic state magnitudes ``S_x``.
    input_scale : array_like, shape (m,)
        Characteristic input magnitudes ``S_u``.
    time_scale : float
        Characteristic time ``τ`` (s).
    input_names : sequence of str
        Names of the input fields in the words (``("g1", "g2")``), in the
        order of ``input_scale``.
    balancing_scale : array_like, shape (n,), optional
        State scale for the balanced report (e.g. ``T_x`` of
        :func:`balance_pair` on the local linearization). Default:
        ``state_scale``.

    Returns
    -------
    AccessibilityReport
        See its attributes.
    """
    sx = np.asarray(state_scale, dtype=float)
    su = dict(zip(input_names, np.asarray(input_scale, dtype=float), strict=True))
    values, errors, column_scale = [], [], []
    for vf in fields:
        value, error = vf.evaluate(x)
        values.append(value)
        errors.append(error)
        c = time_scale ** len(vf.word)
        for letter in vf.word:
            c *= su.get(letter, 1.0)
        column_scale.append(c)
    matrix = np.column_stack(values)
    errors = np.column_stack(errors)
    column_scale = np.array(column_scale)
    scaled = rank_report(matrix, row_scale=sx, column_scale=column_scale)
    error_norm = np.linalg.norm(errors / sx[:, None] * column_scale[None, :])
    tb = sx if balancing_scale is None else np.asarray(balancing_scale, dtype=float)
    rows = matrix / tb[:, None]
    norms = np.linalg.norm(rows, axis=0)
    balanced = rank_report(rows[:, norms > 0] / norms[norms > 0])
    threshold = max(error_norm, scaled.tolerance)
    return AccessibilityReport(
        names=[vf.name for vf in fields],
        matrix=matrix,
        errors=errors,
        raw=rank_report(matrix),
        scaled=scaled,
        balanced=balanced,
        certified_rank=int(np.sum(scaled.singular_values > threshold)),
    )


# ----------------------------------------------------------------------------
# Control-affine models of Drake systems
# ----------------------------------------------------------------------------


class ControlAffineModel:
    """``ẋ = f(x) + G(x) u`` of a Drake ``System`` with continuous state.

    Parameters
    ----------
    system : pydrake.systems.framework.System
        A ``System_[float]`` that supports ``ToAutoDiffXd`` (a
        ``MultibodyPlant``, or a ``Diagram`` of scalar-convertible systems).
        Its state must be continuous only.
    context : pydrake.systems.framework.Context
        A context of ``system`` supplying the parameters, the time and the
        values of every input port other than ``input_port`` (fixed or
        connected). Its state is ignored.
    input_port : pydrake.systems.framework.InputPort
        The vector actuation input ``u`` (size m) of ``system``.

    Notes
    -----
    ``f``, ``Df`` and ``G = ∂ẋ/∂u`` come from one ``AutoDiffXd`` evaluation
    at ``u = 0`` with derivatives with respect to ``[x, u]``. ``DG_i`` is
    ``D_x ẋ(x, e_i) − D_x ẋ(x, 0)``, one more evaluation per input; it is
    exact for control-affine systems, which :meth:`affinity_defect` checks.
    Results are cached per point.
    """

    def __init__(self, system, context, input_port):
        if system.num_continuous_states() == 0:
            raise ValueError("system has no continuous state")
        if system.num_discrete_state_groups() != 0 or system.num_abstract_states() != 0:
            raise ValueError("system must have continuous state only")
        self._system = system
        self._context = context.Clone()
        self._port_index = input_port.get_index()
        self.num_states = system.num_continuous_states()
        self.num_inputs = input_port.size()
        port = system.get_input_port(self._port_index)
        port.FixValue(self._context, np.zeros(self.num_inputs))
        self._system_ad = system.ToAutoDiffXd()
        self._context_ad = self._system_ad.CreateDefaultContext()
        self._context_ad.SetTimeStateAndParametersFrom(self._context)
        self._system_ad.FixInputPortsFrom(system, self._context, self._context_ad)
        self._port_ad = self._system_ad.get_input_port(self._port_index)
        self._cache = {}

    def _derivatives(self, x, u, wrt_input):
        n, m = self.num_states, self.num_inputs
        if wrt_input:
            seeds = InitializeAutoDiff(np.r_[x, u]).ravel()
            x_ad, u_ad = seeds[:n], seeds[n:]
        else:
            x_ad = InitializeAutoDiff(x).ravel()
            u_ad = np.array([AutoDiffXd(float(ui)) for ui in u])
        self._context_ad.SetContinuousState(x_ad)
        self._port_ad.FixValue(self._context_ad, u_ad)
        xdot = self._system_ad.EvalTimeDerivatives(self._context_ad).CopyToVector()
        value = ExtractValue(xdot).ravel()
        gradient = ExtractGradient(xdot)
        width = n + m if wrt_input else n
        if gradient.shape[1] < width:  # constant entries carry no derivatives
            gradient = np.hstack([gradient, np.zeros((n, width - gradient.shape[1]))])
        return value, gradient

    def evaluate(self, x):
        """``f(x)``, ``Df(x)``, ``G(x)``, ``DG(x)`` (cached).

        Parameters
        ----------
        x : array_like, shape (n,)
            State.

        Returns
        -------
        f : numpy.ndarray, shape (n,)
            Drift ``ẋ(x, 0)``.
        Df : numpy.ndarray, shape (n, n)
            Its exact Jacobian.
        G : numpy.ndarray, shape (n, m)
            Input fields ``∂ẋ/∂u`` (exact).
        DG : numpy.ndarray, shape (m, n, n)
            Exact Jacobians of the columns of ``G``.
        """
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key not in self._cache:
            n, m = self.num_states, self.num_inputs
            f, grad = self._derivatives(x, np.zeros(m), True)
            Df, G = grad[:, :n], grad[:, n:]
            DG = np.empty((m, n, n))
            for i in range(m):
                _, Di = self._derivatives(x, np.eye(m)[i], False)
                DG[i] = Di - Df
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = (f, Df, G, DG)
        return self._cache[key]

    def xdot(self, x, u):
        """``ẋ(x, u)`` evaluated directly by the float system.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.
        u : array_like, shape (m,)
            Input.

        Returns
        -------
        numpy.ndarray, shape (n,)
            Time derivatives.
        """
        self._context.SetContinuousState(np.asarray(x, dtype=float))
        port = self._system.get_input_port(self._port_index)
        port.FixValue(self._context, np.asarray(u, dtype=float))
        return self._system.EvalTimeDerivatives(self._context).CopyToVector()

    def linearization(self, x, u):
        """Exact first-order Taylor terms ``A = ∂ẋ/∂x``, ``B = ∂ẋ/∂u`` at ``(x, u)``.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.
        u : array_like, shape (m,)
            Input.

        Returns
        -------
        A : numpy.ndarray, shape (n, n)
            ``Df + Σ u_i DG_i`` (8.25), by AutoDiff at ``(x, u)``.
        B : numpy.ndarray, shape (n, m)
            ``G(x)``.
        xdot : numpy.ndarray, shape (n,)
            ``ẋ(x, u)``, the affine term ``f0`` (nonzero off equilibrium).
        """
        n = self.num_states
        value, grad = self._derivatives(
            np.asarray(x, dtype=float), np.asarray(u, dtype=float), True
        )
        return grad[:, :n], grad[:, n:], value

    def affinity_defect(self, x, input_scale):
        """Largest relative deviation from ``ẋ = f + G u`` over test inputs.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.
        input_scale : array_like, shape (m,)
            Magnitude of each test input (input units).

        Returns
        -------
        float
            ``max ‖Δẋ − G u‖ / max(‖G u‖, ‖Δẋ‖)``, ``Δẋ = ẋ(x, u) − f``, over
            ``u = ±s_i e_i`` and ``u = s ⊙ (1, −1, 1, …)``; rounding level
            (~1e-15) for an affine system, O(1) for a strongly non-affine
            one.
        """
        f, _, G, _ = self.evaluate(x)
        s = np.asarray(input_scale, dtype=float)
        tests = [
            sign * s[i] * np.eye(self.num_inputs)[i]
            for i in range(len(s))
            for sign in (1.0, -1.0)
        ]
        tests.append(s * (-1.0) ** np.arange(len(s)))
        worst = 0.0
        for u in tests:
            Gu = G @ u
            change = self.xdot(x, u) - f
            size = max(np.linalg.norm(Gu), np.linalg.norm(change))
            if size > 0.0:
                worst = max(worst, np.linalg.norm(change - Gu) / size)
        return float(worst)

    def drift_field(self):
        """``f`` as a :class:`VectorField` with its exact Jacobian (name ``"f"``)."""
        return VectorField(
            lambda x: self.evaluate(x)[0],
            lambda x: self.evaluate(x)[1],
            name="f",
        )

    def input_field(self, i):
        """``g_{i+1}`` (column ``i`` of ``G``) as a :class:`VectorField`.

        Parameters
        ----------
        i : int
            0-based input index; the field is named ``"g{i+1}"``.

        Returns
        -------
        VectorField
            With its exact Jacobian ``DG_i``.
        """
        if not 0 <= i < self.num_inputs:
            raise ValueError(f"i must lie in [0, {self.num_inputs - 1}], got {i}")
        return VectorField(
            lambda x: self.evaluate(x)[2][:, i],
            lambda x: self.evaluate(x)[3][i],
            name=f"g{i + 1}",
        )


def thesis_cnl_fields(model, *, state_scale=None, step=1e-3):
    """The eight columns of the thesis's CNL matrix (8.23), two inputs.

    Parameters
    ----------
    model : ControlAffineModel
        A model with ``m = 2`` inputs.
    state_scale : array_like, shape (n,), optional
        Characteristic state magnitudes for the difference steps.
    step : float
        Relative difference step.

    Returns
    -------
    list of VectorField
        ``[g1, g2, ad_f g1, ad_f² g1, ad_f g2, ad_f² g2, [g1, g2],
        [g1, [g1, g2]]]`` in the order of (8.23).

    Notes
    -----
    For a mechanical system ``g_i = (0, M⁻¹(q) B e_i)``: ``g_i`` has no
    ``q`` component and depends only on ``q``, so ``[g1, g2] ≡ 0`` and
    ``[g1, [g1, g2]] ≡ 0``. Both columns come out as exact zeros here, and
    (8.23) has rank ≤ 6 for every state.
    """
    if model.num_inputs != 2:
        raise ValueError(f"(8.23) needs 2 inputs, the model has {model.num_inputs}")
    f = model.drift_field()
    g1, g2 = model.input_field(0), model.input_field(1)
    kw = {"state_scale": state_scale, "step": step}
    g1g2 = iterated_bracket(g1, g2, 1, **kw)
    return [
        g1,
        g2,
        iterated_bracket(f, g1, 1, **kw),
        iterated_bracket(f, g1, 2, **kw),
        iterated_bracket(f, g2, 1, **kw),
        iterated_bracket(f, g2, 2, **kw),
        g1g2,
        _bracket_field(g1, g1g2, state_scale, step),
    ]


def accessibility_fields(model, order, *, state_scale=None, step=1e-3):
    """``g_i, ad_f g_i, …, ad_f^order g_i`` for every input ``i``.

    Parameters
    ----------
    model : ControlAffineModel
        The system.
    order : int
        Highest ``k`` in ``ad_f^k g_i``, ≥ 0.
    state_scale : array_like, shape (n,), optional
        Characteristic state magnitudes for the difference steps.
    step : float
        Relative difference step.

    Returns
    -------
    list of VectorField
        Ordered by ``k`` then by input: ``g1, g2, ad_f g1, ad_f g2, …``.
        For a linear system the matrix is ``[B, −AB, A²B, …]``.
    """
    f = model.drift_field()
    gs = [model.input_field(i) for i in range(model.num_inputs)]
    return [
        iterated_bracket(f, g, k, state_scale=state_scale, step=step)
        for k in range(order + 1)
        for g in gs
    ]


# ----------------------------------------------------------------------------
# Exact symbolic brackets: the rigid needle (8.6)–(8.13)
# ----------------------------------------------------------------------------


def _expr(value):
    return value if isinstance(value, Expression) else Expression(value)


def _is_zero(expression):
    return _expr(expression).EqualTo(Expression(0.0))


def _depends_on(expression, variable):
    return any(v.EqualTo(variable) for v in _expr(expression).GetVariables())


def symbolic_lie_bracket(X, Y, variables):
    """Exact ``[X, Y] = (∂Y/∂x) X − (∂X/∂x) Y`` of symbolic vector fields.

    Parameters
    ----------
    X : sequence of pydrake.symbolic.Expression
        First field, one expression per state.
    Y : sequence of pydrake.symbolic.Expression
        Second field.
    variables : sequence of pydrake.symbolic.Variable
        The state variables ``x``.

    Returns
    -------
    numpy.ndarray of pydrake.symbolic.Expression, shape (n,)
        The bracket, expanded.

    Notes
    -----
    A partial derivative ``∂X_k/∂x_j`` is formed only when ``Y_j`` is not
    identically zero and ``X_k`` involves ``x_j`` (and likewise for ``Y``).
    Fields may therefore contain uninterpreted functions (e.g. tissue forces
    ``F(x1, x2)``) as long as no nonzero multiplier asks for their
    derivative.
    """
    n = len(variables)
    result = []
    for k in range(n):
        term = Expression(0.0)
        for j, var in enumerate(variables):
            if not _is_zero(X[j]) and _depends_on(Y[k], var):
                term += _expr(Y[k]).Differentiate(var) * X[j]
            if not _is_zero(Y[j]) and _depends_on(X[k], var):
                term -= _expr(X[k]).Differentiate(var) * Y[j]
        result.append(term.Expand())
    return np.array(result, dtype=object)


def _determinant(matrix):
    """Laplace expansion (small symbolic matrices)."""
    n = matrix.shape[0]
    if n == 1:
        return _expr(matrix[0, 0])
    total = Expression(0.0)
    for j in range(n):
        if _is_zero(matrix[0, j]):
            continue
        minor = np.delete(np.delete(matrix, 0, axis=0), j, axis=1)
        total += (-1) ** j * matrix[0, j] * _determinant(minor)
    return total.Expand()


@dataclass
class RigidNeedleSymbolicResult:
    """Exact controllability matrix of the rigid needle, (8.8)–(8.13).

    The model is written with the inverse inertias ``a = 1/(3m)``,
    ``b = 1/(14 m L² + 3 I)`` and ``c = Bf/(3m)`` as symbols, so every entry
    of ``Ψ`` is a polynomial and equality tests are exact.

    Attributes
    ----------
    state : list of pydrake.symbolic.Variable
        ``x1 = α, x2 = θ, x3 = α̇, x4 = θ̇``.
    parameters : dict of str to pydrake.symbolic.Variable
        ``m``, ``L``, ``I``, ``Bf`` and the symbols ``a``, ``b``, ``c``.
    definitions : dict of str to pydrake.symbolic.Expression
        ``a = 1/(3m)``, ``b = 1/(14 m L² + 3 I)``, ``c = Bf/(3m)``.
    drift : numpy.ndarray of Expression, shape (4,)
        ``f(X)`` of (8.8), with the tissue forces ``FN{i}x``, ``FN{i}y`` as
        uninterpreted functions of ``(x1, x2)``.
    input_fields : numpy.ndarray of Expression, shape (4, 2)
        ``g1 = a e3``, ``g2 = b e4`` of (8.9).
    psi : numpy.ndarray of Expression, shape (4, 4)
        ``Ψ = [g1, g2, [f, g1], [f, g2]]`` in the convention of this module.
    psi_thesis : numpy.ndarray of Expression, shape (4, 4)
        (8.13) as printed (``−Bf/(9m²) = −c a``).
    matches_thesis : bool
        ``Ψ = Ψ_thesis · diag(1, 1, −1, −1)`` entry by entry (the sign of
        (8.12), see the module docstring).
    determinant : pydrake.symbolic.Expression
        ``det Ψ`` in ``a, b`` (it is ``a² b²``).
    determinant_physical : pydrake.symbolic.Expression
        The same with the definitions substituted:
        ``1/(9 m² (14 m L² + 3 I)²)``.
    depends_on_state : bool
        Whether any entry of ``Ψ`` involves the state or the tissue forces.
    rank : int
        Generic rank: 4 iff ``det Ψ`` is not identically zero.
    """

    state: list
    parameters: dict
    definitions: dict
    drift: np.ndarray
    input_fields: np.ndarray
    psi: np.ndarray
    psi_thesis: np.ndarray
    matches_thesis: bool
    determinant: Expression
    determinant_physical: Expression
    depends_on_state: bool
    rank: int


def rigid_needle_symbolic_controllability():
    """Reproduce (8.12)–(8.13) exactly and decide the rank (``ch8.rigid_controllable``).

    Returns
    -------
    RigidNeedleSymbolicResult
        ``Ψ``, its comparison with (8.13), ``det Ψ`` and the rank.

    Notes
    -----
    (8.6)–(8.9), three nodes, with ``a = 1/(3m)``, ``b = 1/(14 m L² + 3I)``,
    ``c = B_f/(3m)``:

    .. math::

        f = \\begin{bmatrix} x_3 \\\\ x_4 \\\\
            -a \\sum_i F_{Niy} - c x_3 \\\\
            -b L \\sum_i i F_{Nix} \\end{bmatrix},
        \\quad g_1 = a e_3, \\quad g_2 = b e_4 .

    The tissue forces depend on ``(x1, x2)`` only, so ``[f, g_i]`` never
    differentiates them: ``Ψ`` is independent of the state and of the
    tissue, and ``det Ψ = a² b² > 0`` for every finite ``m > 0``.
    """
    x = [Variable(f"x{k + 1}") for k in range(4)]
    m, L, inertia, Bf = (Variable(s) for s in ("m", "L", "I", "Bf"))
    a, b, c = (Variable(s) for s in ("a", "b", "c"))
    definitions = {
        "a": 1 / (3 * m),
        "b": 1 / (14 * m * L**2 + 3 * inertia),
        "c": Bf / (3 * m),
    }
    fnx = [uninterpreted_function(f"FN{i}x", [x[0], x[1]]) for i in (1, 2, 3)]
    fny = [uninterpreted_function(f"FN{i}y", [x[0], x[1]]) for i in (1, 2, 3)]
    f = np.array(
        [
            Expression(x[2]),
            Expression(x[3]),
            -a * (fny[0] + fny[1] + fny[2]) - c * x[2],
            -b * L * (1 * fnx[0] + 2 * fnx[1] + 3 * fnx[2]),
        ],
        dtype=object,
    )
    zero = Expression(0.0)
    g1 = np.array([zero, zero, Expression(a), zero], dtype=object)
    g2 = np.array([zero, zero, zero, Expression(b)], dtype=object)
    psi = np.column_stack(
        [g1, g2, symbolic_lie_bracket(f, g1, x), symbolic_lie_bracket(f, g2, x)]
    )
    psi_thesis = np.array(
        [
            [zero, zero, Expression(a), zero],
            [zero, zero, zero, Expression(b)],
            [Expression(a), zero, -c * a, zero],
            [zero, Expression(b), zero, zero],
        ],
        dtype=object,
    )
    flip = np.array([1, 1, -1, -1])
    matches = all(
        (_expr(psi[r, col]) - flip[col] * psi_thesis[r, col]).Expand().EqualTo(zero)
        for r in range(4)
        for col in range(4)
    )
    det = _determinant(psi)
    state_ids = {v.get_id() for v in x}
    depends = any(
        any(v.get_id() in state_ids for v in _expr(e).GetVariables()) or "FN" in str(e)
        for e in psi.ravel()
    )
    physical = det.Substitute(
        {a: definitions["a"], b: definitions["b"], c: definitions["c"]}
    )
    return RigidNeedleSymbolicResult(
        state=x,
        parameters={"m": m, "L": L, "I": inertia, "Bf": Bf, "a": a, "b": b, "c": c},
        definitions=definitions,
        drift=f,
        input_fields=np.column_stack([g1, g2]),
        psi=psi,
        psi_thesis=psi_thesis,
        matches_thesis=bool(matches),
        determinant=det,
        determinant_physical=physical,
        depends_on_state=bool(depends),
        rank=4 if not _is_zero(det) else _nonzero_columns(psi),
    )


def _nonzero_columns(psi):
    """Number of not-identically-zero columns (an upper bound if det ≡ 0)."""
    return sum(not all(_is_zero(e) for e in psi[:, k]) for k in range(psi.shape[1]))


# ----------------------------------------------------------------------------
# The needle study (§8.7.2)
# ----------------------------------------------------------------------------


@dataclass
class CharacteristicScales:
    """Characteristic magnitudes used to nondimensionalise the needle.

    Attributes
    ----------
    length : float
        ``ℓ`` (m): the link length ``L``.
    mass : float
        ``μ`` (kg): the link mass ``m`` (the masses that carry the springs).
    time : float
        ``τ`` (s): ``√(μ/k)`` with ``k`` the stiffest spring on a link mass
        (the tissue ``k`` or the bending ``kb/L²``): the fastest physical
        time scale, so that the nondimensional ``‖τ A‖`` is O(1) (≈ 1.4 at
        the §8.7.2 point; ``τ = 0.16 ms`` for 10 kN/m).

    Notes
    -----
    The force scale ``μ ℓ/τ² = k ℓ`` is the spring force for a displacement
    of one link length (500 N for 10 kN/m and 50 mm); torques scale with
    ``k ℓ²``. Angles are already dimensionless (1 rad).
    """

    length: float
    mass: float
    time: float

    @property
    def force(self):
        """Force scale ``μ ℓ/τ²`` (N)."""
        return self.mass * self.length / self.time**2

    def state_scale(self, params):
        """Per-state magnitudes ``[q, v]`` in the plant's order.

        Parameters
        ----------
        params : NeedleParams
            For the coordinate order.

        Returns
        -------
        numpy.ndarray, shape (2 nq,)
            ``ℓ`` for ``α``, 1 rad for angles; ``ℓ/τ`` and ``1/τ`` for the
            velocities.
        """
        q = np.array(
            [
                self.length if c == "alpha" else 1.0
                for c in needle_coordinate_names(params)
            ]
        )
        return np.r_[q, q / self.time]

    def input_scale(self):
        """``[μ ℓ/τ² (N), μ ℓ²/τ² (N·m)]`` for ``[F_in, τ_in]``."""
        return np.array([self.force, self.force * self.length])


def needle_characteristic_scales(params, tissue_stiffness):
    """The :class:`CharacteristicScales` of a needle in a spring tissue.

    Parameters
    ----------
    params : NeedleParams
        Needle parameters.
    tissue_stiffness : float
        Largest node spring (N/m), ≥ 0.

    Returns
    -------
    CharacteristicScales
        ``ℓ = L``, ``μ = m``, ``τ = √(m / max(k, kb/L²))``.
    """
    k = max(float(tissue_stiffness), params.bending_stiffness / params.link_length**2)
    return CharacteristicScales(
        length=params.link_length,
        mass=params.link_mass,
        time=float(np.sqrt(params.link_mass / k)),
    )


@dataclass
class NeedleOperatingPoint:
    """A state and input of the RP2R needle (thesis order; SI units).

    The defaults are the §8.7.2 point ``[2 cm, π/4 rad, 0, 0, 0.2 cm/s,
    0.04 rad/s, 0, 0]`` with zero input.

    Attributes
    ----------
    alpha : float
        ``α`` (m).
    theta : float
        ``θ`` (rad).
    gamma : tuple of float
        ``γ_1 …`` (rad), one per pseudo joint.
    alpha_dot : float
        ``α̇`` (m/s).
    theta_dot : float
        ``θ̇`` (rad/s).
    gamma_dot : tuple of float
        ``γ̇_1 …`` (rad/s).
    insertion_force : float
        ``F_in`` (N) of the linearization (enters ``A`` via ``∂g/∂x u``, (8.25)).
    insertion_torque : float
        ``τ_in`` (N·m).
    """

    alpha: float = 0.02  # m, §8.7.2
    theta: float = np.pi / 4  # rad, §8.7.2
    gamma: tuple = (0.0, 0.0)  # rad, §8.7.2
    alpha_dot: float = 0.002  # m/s, §8.7.2 (0.2 cm/s)
    theta_dot: float = 0.04  # rad/s, §8.7.2
    gamma_dot: tuple = (0.0, 0.0)  # rad/s, §8.7.2
    insertion_force: float = 0.0  # N
    insertion_torque: float = 0.0  # N·m

    def state(self, params):
        """The plant state ``[q, v]`` in the plant's order.

        Parameters
        ----------
        params : NeedleParams
            For the coordinate order and the number of pseudo joints.

        Returns
        -------
        numpy.ndarray, shape (2 nq,)
            Positions then velocities.
        """
        names = needle_coordinate_names(params)
        n_pseudo = len(names) - 2
        if len(self.gamma) < n_pseudo or len(self.gamma_dot) < n_pseudo:
            raise ValueError(f"gamma and gamma_dot need {n_pseudo} entries")
        pos = {"alpha": self.alpha, "theta": self.theta}
        vel = {"alpha": self.alpha_dot, "theta": self.theta_dot}
        for k in range(n_pseudo):
            pos[f"gamma{k + 1}"] = self.gamma[k]
            vel[f"gamma{k + 1}"] = self.gamma_dot[k]
        return np.array([pos[c] for c in names] + [vel[c] for c in names])

    def input(self):
        """``[F_in, τ_in]`` (N, N·m)."""
        return np.array([self.insertion_force, self.insertion_torque])


def MakeNeedleSpringTissueDiagram(params, tissue_stiffness, anchors, nodes):
    """Needle plant with :class:`NodeSpringTissue` feedback, for analysis.

    Parameters
    ----------
    params : NeedleParams
        Needle parameters.
    tissue_stiffness : float or tuple of float
        ``k`` (N/m) both along and perpendicular to the needle, or
        ``(k_along, k_perpendicular)``.
    anchors : array_like, shape (n_links, 2)
        Tissue insertion points (m) of the nodes.
    nodes : sequence of int
        0-based nodes inside the tissue.

    Returns
    -------
    diagram : pydrake.systems.framework.Diagram
        Input ``actuation`` (``[F_in, τ_in]``), output ``state``; the
        continuous state is the plant's ``[q, v]``.
    plant : pydrake.multibody.plant.MultibodyPlant
        The needle plant inside it.
    """
    k_along, k_perp = np.broadcast_to(np.asarray(tissue_stiffness, dtype=float), (2,))
    builder = DiagramBuilder()
    plant, _ = AddNeedlePlant(builder, params)
    tissue = builder.AddNamedSystem(
        "tissue", NodeSpringTissue(params, anchors, k_along, k_perp, nodes)
    )
    builder.Connect(plant.get_state_output_port(), tissue.get_state_input_port())
    builder.Connect(
        tissue.get_generalized_force_output_port(),
        plant.get_applied_generalized_force_input_port(),
    )
    builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    diagram = builder.Build()
    diagram.set_name("needle_spring_tissue")
    return diagram, plant


@dataclass
class NeedleControllabilityPoint:
    """Controllability results at one state of the needle.

    Attributes
    ----------
    label : str
        E.g. ``"nominal"`` or ``"theta=0"``.
    state : numpy.ndarray, shape (2 nq,)
        Plant-order ``[q, v]``.
    input : numpy.ndarray, shape (2,)
        ``[F_in, τ_in]`` of the linearization.
    tissue_stiffness : float
        ``k`` (N/m) used.
    bending_stiffness : float
        ``kb`` (N·m/rad) used.
    linear : LinearControllabilityReport
        Of ``FirstOrderTaylorApproximation`` at ``(state, input)``.
    drake_is_controllable : bool
        ``pydrake.systems.primitives.IsControllable`` of the raw pair.
    cnl : AccessibilityReport
        The thesis's CNL (8.23) at ``state``, drift ``f = ẋ(x, 0)``.
    accessibility : AccessibilityReport
        ``[g, ad_f g, ad_f² g, ad_f³ g]`` at ``state``, same drift.
    """

    label: str
    state: np.ndarray
    input: np.ndarray
    tissue_stiffness: float
    bending_stiffness: float
    linear: LinearControllabilityReport
    drake_is_controllable: bool
    cnl: AccessibilityReport
    accessibility: AccessibilityReport

    def summary(self):
        """One flat dict of the headline numbers (for tables and claims).

        Returns
        -------
        dict
            ``raw_rank`` (``numpy.linalg.matrix_rank`` of the raw Kalman
            matrix), ``matlab_rank`` and ``raw_cond`` (MATLAB tolerance),
            ``drake_is_controllable``, ``scaled_*`` and ``balanced_*`` rank
            and condition number, ``staircase_raw``/``staircase_scaled``,
            ``pbh_min_sigma`` and its ``pbh_eigenvalue`` (1/s),
            ``distance_to_uncontrollability`` (relative), and the MATLAB,
            scaled, balanced and certified ranks of the CNL (8.23) and of the
            order-3 accessibility matrix.
        """
        lin = self.linear
        sigma, lam = lin.pbh.min_sigma
        return {
            "label": self.label,
            "raw_rank": lin.kalman_raw.numpy_rank,
            "matlab_rank": lin.kalman_raw.rank,
            "raw_cond": lin.kalman_raw.condition_number,
            "drake_is_controllable": self.drake_is_controllable,
            "scaled_rank": lin.kalman_scaled.rank,
            "scaled_cond": lin.kalman_scaled.condition_number,
            "balanced_rank": lin.kalman_balanced.rank,
            "balanced_cond": lin.kalman_balanced.condition_number,
            "staircase_raw": lin.staircase_raw,
            "staircase_scaled": lin.staircase_scaled,
            "pbh_min_sigma": sigma,
            "pbh_eigenvalue": lam,
            "distance_to_uncontrollability": lin.distance,
            "cnl_matlab_rank": self.cnl.raw.rank,
            "cnl_scaled_rank": self.cnl.scaled.rank,
            "cnl_certified_rank": self.cnl.certified_rank,
            "accessibility_matlab_rank": self.accessibility.raw.rank,
            "accessibility_scaled_rank": self.accessibility.scaled.rank,
            "accessibility_balanced_rank": self.accessibility.balanced.rank,
            "accessibility_certified_rank": self.accessibility.certified_rank,
        }


@dataclass
class NeedleControllabilityStudy:
    """Result of :func:`needle_controllability_study`.

    Attributes
    ----------
    params : NeedleParams
        Nominal needle.
    tissue_stiffness : float
        Nominal ``k`` (N/m).
    scales : CharacteristicScales
        Nominal scales.
    points : list of NeedleControllabilityPoint
        The nominal point first, then one per deviation.
    path : list of NeedleControllabilityPoint
        States sampled along a short simulated push into the spring tissue
        (with the defaults ``α`` moves by at most 0.25 mm: the anchored
        springs hold the needle).
    rigid_symbolic : RigidNeedleSymbolicResult
        (8.12)–(8.13) exactly.
    rigid_numeric : AccessibilityReport
        ``[g1, g2, ad_f g1, ad_f g2]`` of the rigid MBP variant with the
        same tissue at the nominal point.
    """

    params: NeedleParams
    tissue_stiffness: float
    scales: CharacteristicScales
    points: list = field(default_factory=list)
    path: list = field(default_factory=list)
    rigid_symbolic: RigidNeedleSymbolicResult = None
    rigid_numeric: AccessibilityReport = None

    def table(self):
        """``summary()`` of every point, then of every path point.

        Returns
        -------
        list of dict
            See :meth:`NeedleControllabilityPoint.summary`.
        """
        return [p.summary() for p in self.points + self.path]


DEFAULT_DEVIATIONS = (
    ("alpha", 0.01),
    ("alpha", 0.04),
    ("theta", 0.0),
    ("theta", np.pi / 8),
    ("theta", np.pi / 2),
    ("gamma1", 0.05),
    ("gamma2", -0.05),
    ("alpha_dot", 0.0),
    ("alpha_dot", 0.01),
    ("theta_dot", 0.0),
    ("theta_dot", 0.2),
    ("gamma1_dot", 0.1),
    ("insertion_force", 1.0),
    ("insertion_torque", 1e-3),
    ("tissue_stiffness", 1e3),
    ("tissue_stiffness", 1e5),
    ("bending_stiffness", 5e-4),
    ("bending_stiffness", 5e-2),
)
"""One-at-a-time deviations from the §8.7.2 point, ``(name, value)``."""


def _apply(point, name, value):
    """A copy of ``point`` with field ``name`` set (``gamma1`` … allowed)."""
    values = dict(point.__dict__)
    if name.startswith("gamma") and name[5:].split("_")[0].isdigit():
        index = int(name[5:].split("_")[0]) - 1
        key = "gamma_dot" if name.endswith("_dot") else "gamma"
        entries = list(values[key])
        entries[index] = value
        values[key] = tuple(entries)
    elif name in values:
        values[name] = value
    else:
        raise ValueError(f"unknown operating-point field {name!r}")
    return NeedleOperatingPoint(**values)


def _analyse(label, params, k, anchors, nodes, state, u, *, step, order):
    diagram, _ = MakeNeedleSpringTissueDiagram(params, k, anchors, nodes)
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(state)
    diagram.get_input_port(0).FixValue(context, u)
    taylor = FirstOrderTaylorApproximation(
        diagram,
        context,
        input_port_index=diagram.get_input_port(0).get_index(),
        output_port_index=diagram.get_output_port(0).get_index(),
    )
    A, B = taylor.A(), taylor.B()
    scales = needle_characteristic_scales(params, k)
    sx, su, tau = scales.state_scale(params), scales.input_scale(), scales.time
    linear = linear_controllability_report(
        A, B, state_scale=sx, input_scale=su, time_scale=tau
    )
    n = A.shape[0]
    raw_system = LinearSystem(A, B, np.zeros((0, n)), np.zeros((0, 2)))
    model = ControlAffineModel(diagram, context, diagram.get_input_port(0))
    _, _, tx, _ = balance_pair(A, B)
    kw = {
        "state_scale": sx,
        "input_scale": su,
        "time_scale": tau,
        "input_names": ("g1", "g2"),
    }
    cnl = accessibility_report(
        thesis_cnl_fields(model, state_scale=sx, step=step),
        state,
        balancing_scale=tx,
        **kw,
    )
    access = accessibility_report(
        accessibility_fields(model, order, state_scale=sx, step=step),
        state,
        balancing_scale=tx,
        **kw,
    )
    point = NeedleControllabilityPoint(
        label=label,
        state=np.array(state),
        input=np.array(u),
        tissue_stiffness=float(np.max(k)),
        bending_stiffness=params.bending_stiffness,
        linear=linear,
        drake_is_controllable=bool(IsControllable(raw_system)),
        cnl=cnl,
        accessibility=access,
    )
    return point


def needle_controllability_study(
    params=None,
    tissue_stiffness=1e4,
    operating_point=None,
    deviations=DEFAULT_DEVIATIONS,
    *,
    tissue_nodes=None,
    path_input=(2.0, 1e-3),
    path_duration=0.02,
    path_samples=4,
    step=1e-3,
):
    """Linear and nonlinear controllability of the RP2R needle at the §8.7.2 points.

    Parameters
    ----------
    params : NeedleParams, optional
        Nominal needle (flexible). Default ``NeedleParams()``.
    tissue_stiffness : float
        Node spring ``k`` (N/m) along and perpendicular to the needle
        (§8.7.2: 10 kN/m).
    operating_point : NeedleOperatingPoint, optional
        Nominal point; default the §8.7.2 point.
    deviations : sequence of (str, float)
        One-at-a-time changes: a :class:`NeedleOperatingPoint` field
        (``gamma1``, ``gamma1_dot`` … address single pseudo joints),
        ``"tissue_stiffness"`` (N/m) or ``"bending_stiffness"`` (N·m/rad).
        Default :data:`DEFAULT_DEVIATIONS`.
    tissue_nodes : sequence of int, optional
        Nodes inside the tissue (0-based). Default: all, as in §8.5 where
        all three nodes carry tissue forces.
    path_input : tuple of float
        Constant ``[F_in (N), τ_in (N·m)]`` of the simulated push.
    path_duration : float
        Length (s) of the simulated push from the nominal state.
    path_samples : int
        Number of states sampled along it (end points included).
    step : float
        Relative difference step of the higher brackets.

    Returns
    -------
    NeedleControllabilityStudy
        See its attributes; ``table()`` gives the headline numbers.

    Notes
    -----
    The tissue anchors are the node positions of the nominal configuration:
    the tissue is at rest there, and a deviation of ``α``, ``θ`` or ``γ``
    preloads the springs. The state is not an equilibrium (``α̇, θ̇ ≠ 0``),
    so the linearization is ``FirstOrderTaylorApproximation`` (the thesis's
    (8.24)–(8.26)); ``A`` depends on the input through ``∂g/∂x u`` (8.25).
    """
    params = NeedleParams() if params is None else params
    if params.rigid:
        raise ValueError("params must describe the flexible needle (rigid=False)")
    op = NeedleOperatingPoint() if operating_point is None else operating_point
    nodes = (
        tuple(range(params.n_links)) if tissue_nodes is None else tuple(tissue_nodes)
    )
    nq = len(needle_coordinate_names(params))
    anchors = needle_node_positions(params, op.state(params)[:nq])
    study = NeedleControllabilityStudy(
        params=params,
        tissue_stiffness=float(tissue_stiffness),
        scales=needle_characteristic_scales(params, tissue_stiffness),
    )
    cases = [("nominal", op, params, tissue_stiffness)]
    for name, value in deviations:
        label = f"{name}={value:g}"
        if name == "tissue_stiffness":
            cases.append((label, op, params, value))
        elif name == "bending_stiffness":
            changed = NeedleParams(**{**params.__dict__, "bending_stiffness": value})
            cases.append((label, op, changed, tissue_stiffness))
        else:
            cases.append((label, _apply(op, name, value), params, tissue_stiffness))
    for label, point, prm, k in cases:
        result = _analyse(
            label,
            prm,
            k,
            anchors,
            nodes,
            point.state(prm),
            point.input(),
            step=step,
            order=3,
        )
        study.points.append(result)
    # A short push into the spring tissue, from the nominal state.
    diagram, _ = MakeNeedleSpringTissueDiagram(params, tissue_stiffness, anchors, nodes)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetContinuousState(op.state(params))
    u_path = np.asarray(path_input, dtype=float)
    diagram.get_input_port(0).FixValue(context, u_path)
    simulator.Initialize()
    for t in np.linspace(0.0, path_duration, path_samples):
        simulator.AdvanceTo(t)
        x = context.get_continuous_state_vector().CopyToVector()
        result = _analyse(
            f"path t={t:g}s",
            params,
            tissue_stiffness,
            anchors,
            nodes,
            x,
            u_path,
            step=step,
            order=3,
        )
        study.path.append(result)
    study.rigid_symbolic = rigid_needle_symbolic_controllability()
    rigid = NeedleParams(**{**params.__dict__, "rigid": True})
    rigid_diagram, _ = MakeNeedleSpringTissueDiagram(
        rigid, tissue_stiffness, anchors, nodes
    )
    rigid_context = rigid_diagram.CreateDefaultContext()
    x_rigid = op.state(rigid)
    rigid_context.SetContinuousState(x_rigid)
    rigid_model = ControlAffineModel(
        rigid_diagram, rigid_context, rigid_diagram.get_input_port(0)
    )
    scales = needle_characteristic_scales(rigid, tissue_stiffness)
    study.rigid_numeric = accessibility_report(
        accessibility_fields(rigid_model, 1),
        x_rigid,
        state_scale=scales.state_scale(rigid),
        input_scale=scales.input_scale(),
        time_scale=scales.time,
        input_names=("g1", "g2"),
    )
    return study
