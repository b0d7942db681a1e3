"""The exact ZOH-discretised loop of a haptic device against a sampled virtual wall (§6.3).

One implementation of the sampled-data loop of figs. 6.1 and 6.4, plain numpy.
The continuous device (+ hand) ``ẋ = A x + B F`` (:mod:`teleop_drake.haptics.device`),
held at the wall force ``F_k`` over ``[t_k, t_{k+1})``, gives
``s_{k+1} = Φ s_k + Γ F_k`` with ``[Φ Γ; 0 1] = exp([A B; 0 0] T)``. The wall
(:mod:`teleop_drake.haptics.wall`) gives ``w_{k+1} = a w_k + b_w y_k`` and
``F_k = c w_k + d y_k`` with ``y_k = C_y s_k``, so the loop is::

    [s; w]_{k+1} = M [s; w]_k,   M = [[Φ + Γ d C_y, Γ c], [b_w C_y, a]]

Everything here computes the increment ``M − I``, not ``M``: with
``Ψ = ∫₀ᵀ e^{As} ds`` (from ``exp([[A, I], [0, 0]] T) = [[Φ, Ψ], [0, I]]``),
``Φ − I = A Ψ`` and ``Γ = Ψ B`` hold to full relative precision, and the
eigenvalues ``μ`` of ``M − I`` give ``|1 + μ| − 1`` accurately even for modes
near ``z = 1`` (slow devices: ``ρ − 1 ~ 10⁻⁸``).

* :func:`zoh_increment`: ``(Φ − I, Γ)`` of any device, by ``expm``.
* :func:`released_zoh_increment`: the same for the released device
  ``1/(m s² + b s)`` in closed form, vectorised over a batch of devices
  (Monte Carlo verdicts); it equals :func:`zoh_increment` to round-off.
* :func:`closed_loop_increment`: ``M − I`` from ``(Φ − I, Γ)`` and the wall,
  broadcasting over a batch.
* :func:`loop_increment`: ``M − I`` of one loop with the structural
  ``z = 1`` modes deflated (:mod:`teleop_drake.haptics.critical`).

The Drake diagram :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
is the time-domain realisation of the same loop; the tests check its samples
against ``M``.
"""

import math

import numpy as np
from scipy.linalg import expm, svd

from teleop_drake.haptics.device import device_state_space
from teleop_drake.haptics.wall import (
    VirtualWallConfig,
    wall_coefficients,
    wall_difference_equation,
)
from teleop_drake.manipulator_models import OperatorConfig
from teleop_drake.twoport.fourchannel import TransferFunction
from teleop_drake.validation import check_real

__all__ = [
    "check_sampled_loop",
    "closed_loop_increment",
    "loop_increment",
    "radius_minus_one",
    "released_zoh_increment",
    "sampled_output",
    "zoh_increment",
]


def check_sampled_loop(
    device_mass, stiffness, damping, time_step, sampling, method, operator
):
    """Validate one loop's parameters; return ``(m, VirtualWallConfig)``.

    Parameters
    ----------
    device_mass : float
        ``m`` (kg, > 0).
    stiffness, damping, time_step : float
        The wall's ``K`` (N/m, ≥ 0), ``B`` (N·s/m, finite), ``T`` (s, > 0).
    sampling : {"position", "velocity"}
    method : {"backward_difference", "tustin"}
    operator : OperatorConfig, TransferFunction or None
        The grasping hand; ``None`` is the released device.

    Raises
    ------
    ValueError
        Naming the parameter and its accepted range.
    TypeError
        ``operator`` of another type.
    """
    m = check_real("device_mass", device_mass, low=0.0, strict=True, unit="kg")
    wall = VirtualWallConfig(stiffness, damping, time_step, sampling, method)
    wall_difference_equation(wall)  # validates K, B, T, sampling, method
    if operator is not None and not isinstance(
        operator, (OperatorConfig, TransferFunction)
    ):
        raise TypeError(
            "operator must be None, OperatorConfig or a TransferFunction impedance; "
            f"got {type(operator).__name__}"
        )
    return m, wall


def zoh_increment(A, B, time_step):
    """``(Φ − I, Γ)`` of the ZOH discretisation of ``ẋ = A x + B F`` at period ``T``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        Input: the held force ``F`` (N).
    time_step : float
        ``T`` (s, > 0).

    Returns
    -------
    (ndarray, ndarray)
        ``Φ − I = A Ψ``, shape (n, n), and ``Γ = Ψ B``, shape (n, 1), with
        ``Ψ = ∫₀ᵀ e^{As} ds`` the upper-right block of
        ``exp([[A, I], [0, 0]] T)`` (module docstring).
    """
    n = A.shape[0]
    aug = np.zeros((2 * n, 2 * n))
    aug[:n, :n], aug[:n, n:] = A, np.eye(n)
    psi = expm(aug * time_step)[:n, n:]
    return A @ psi, psi @ B


def _phi(x):
    """``φ1(x) = (eˣ − 1)/x`` and ``φ2(x) = (eˣ − 1 − x)/x²``, elementwise, to round-off.

    ``φ2`` by its Taylor series ``Σ xᵏ/(k+2)!`` (k ≤ 17) where ``|x| < 1``:
    the closed form cancels there (relative error ≈ 2ε/|x|); the series'
    truncation is below ``1/19! < 1e-17``.
    """
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        phi1 = np.where(x == 0.0, 1.0, np.expm1(x) / x)
        phi2 = (np.expm1(x) - x) / (x * x)
    series = np.zeros_like(x)
    for k in range(17, -1, -1):  # Horner: 1/(k+2)! + x (…)
        series = series * x + 1.0 / math.factorial(k + 2)
    return phi1, np.where(small, series, phi2)


def released_zoh_increment(mass, damping, time_step, *, increment=True):
    """:func:`zoh_increment` of the released device ``1/(m s² + b s)``, in closed form.

    Parameters
    ----------
    mass, damping, time_step : float or array_like
        ``m`` (kg, > 0), ``b`` (N·s/m), ``T`` (s, > 0); they broadcast to a
        batch shape ``(...)``.
    increment : bool
        ``True``: ``Φ − I``; ``False``: ``Φ`` itself, each entry to full
        relative precision (``e^x`` is not recovered from ``1 + (e^x − 1)``).

    Returns
    -------
    (ndarray, ndarray)
        ``Φ − I`` (or ``Φ``), shape ``(..., 2, 2)``, and ``Γ``, shape ``(..., 2, 1)``,
        for the state ``[x (m), v (m/s)]``. With ``x = −bT/m``,
        ``φ1 = (eˣ − 1)/x`` and ``φ2 = (eˣ − 1 − x)/x²``:
        ``Φ − I = [[0, T φ1], [0, x φ1]]`` and ``Γ = [T² φ2, T φ1]ᵀ / m``
        (the ``expm`` of the augmented matrix, by hand).
    """
    m, b, t = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (mass, damping, time_step))
    )
    x = -b * t / m
    phi1, phi2 = _phi(x)
    dphi = np.zeros(m.shape + (2, 2))
    dphi[..., 0, 1] = t * phi1
    dphi[..., 1, 1] = np.expm1(x) if increment else np.exp(x)
    if not increment:
        dphi[..., 0, 0] = 1.0
    gamma = np.zeros(m.shape + (2, 1))
    gamma[..., 0, 0] = t * t * phi2 / m
    gamma[..., 1, 0] = t * phi1 / m
    return dphi, gamma


def sampled_output(sampling):
    """``C_y``, shape (1, 2): the row of ``[x, v]`` the wall samples (``sampling`` is
    ``"position"`` or ``"velocity"``)."""
    return np.array([[1.0, 0.0]]) if sampling == "position" else np.array([[0.0, 1.0]])


def closed_loop_increment(dphi, gamma, c_y, coefficients, *, increment=True):
    """``M − I`` of the sampled loop (module docstring), over a batch.

    Parameters
    ----------
    dphi : ndarray, shape (..., n, n)
        ``Φ − I`` (``Φ`` if not ``increment``).
    gamma : ndarray, shape (..., n, 1)
        ``Γ`` (per N).
    c_y : ndarray, shape (1, n) or (..., 1, n)
        The sampled output ``y = C_y s``.
    coefficients : (a, b_w, c, d)
        The wall's difference equation
        (:func:`~teleop_drake.haptics.wall.wall_coefficients`), floats or
        arrays of the batch shape ``(...)``.
    increment : bool
        ``False``: ``dphi`` is ``Φ`` and the result is ``M`` itself.

    Returns
    -------
    ndarray, shape (..., n + 1, n + 1)
        ``[[Φ − I + Γ d C_y, Γ c], [b_w C_y, a − 1]]`` for the state
        ``[s; w]`` (``M`` if not ``increment``).
    """
    a, bw, c, d = (
        np.asarray(v, dtype=float)[..., np.newaxis, np.newaxis] for v in coefficients
    )
    n = dphi.shape[-1]
    batch = np.broadcast_shapes(dphi.shape[:-2], a.shape[:-2], c_y.shape[:-2])
    out = np.empty(batch + (n + 1, n + 1))
    out[..., :n, :n] = dphi + d * gamma @ c_y
    out[..., :n, n:] = c * gamma
    out[..., n:, :n] = bw * c_y
    out[..., n:, n:] = a - 1.0 if increment else a
    return out


def loop_increment(b, m, wall, operator):
    """``M − I`` of one loop, wall state and structural ``z = 1`` modes removed.

    Parameters
    ----------
    b : float
        Device damping (N·s/m, ≥ 0).
    m : float
        Device mass (kg, > 0).
    wall : VirtualWallConfig
    operator : OperatorConfig, TransferFunction or None
        The grasping hand (:func:`~teleop_drake.haptics.device.device_state_space`).

    Returns
    -------
    ndarray, shape (k, k)
        A wall whose state does not reach the force (``c = 0``) is replaced
        by its static gain. Drift modes at exactly ``z = 1`` (velocity
        sampling without a hand spring or with a wall spring; a free
        position with ``K = 0``) are deflated: ``M − I`` restricted to the
        orthonormal complement of its null vector
        (:mod:`teleop_drake.haptics.critical`).
    """
    model = device_state_space(m, b, operator)
    dphi, gamma = zoh_increment(model.A, model.B, wall.time_step)
    coefficients = wall_coefficients(
        float(wall.stiffness),
        float(wall.damping),
        float(wall.time_step),
        wall.sampling,
        wall.method,
    )
    c_y = model.C[0:1] if wall.sampling == "position" else model.C[1:2]
    D = closed_loop_increment(dphi, gamma, c_y, coefficients)
    if coefficients[2] == 0.0:
        D = D[:-1, :-1]
    K = float(wall.stiffness)
    spring = model.has_spring
    if wall.sampling == "velocity":
        n_drift = int(not spring or K > 0)
    else:
        n_drift = int(K == 0 and not spring)
    if n_drift:
        _, sv, vt = svd(D)
        if sv[-1] > 1e-9 * (1.0 + np.linalg.norm(D)):
            raise RuntimeError(
                f"expected an eigenvalue at z = 1 (drift mode); smallest "
                f"singular value of M − I is {sv[-1]:.3g}"
            )
        Q = vt[:-n_drift].T  # orthonormal complement of the drift eigenvector
        D = Q.T @ D @ Q
    return D


def radius_minus_one(mu):
    """``max |1 + μ| − 1`` over the last axis, without cancellation.

    Parameters
    ----------
    mu : ndarray of complex, shape (..., k)
        Eigenvalues of ``M − I``.

    Returns
    -------
    float or ndarray, shape (...)
        ``ρ − 1`` (a float for 1-D ``mu``).
    """
    r = np.max((2 * mu.real + np.abs(mu) ** 2) / (np.abs(1 + mu) + 1), axis=-1)
    return float(r) if r.ndim == 0 else r
