"""Shared machinery of the linear online estimator cores (thesis ch. 7, app. B).

Every core identifies the linear-in-parameters model of eqs. (7.1) and (7.17),

.. math::

    y_k = \\varphi_k^T \\theta + n_k ,

one sample ``(φ_k, y_k)`` at a time. This module holds what they share:

* :class:`LinearEstimator`, the base class with the ``step`` / ``run`` /
  ``reset`` contract and its input checks;
* :class:`SlidingWindow`, a doubled ring buffer that keeps the last ``W``
  samples ``z_k = [φ_kᵀ, y_k]`` as one contiguous ``(n, m + 1)`` view, used by
  the block methods BLS, BLMS and BLMF (eqs. (7.4), (7.23));
* :class:`GramWindow`, a :class:`SlidingWindow` that also maintains the
  augmented Gram matrix ``[Φ Y]ᵀ[Φ Y]`` by rank-one additions and removals,
  re-accumulated from the buffer often enough to bound round-off drift.

Timing convention (all cores): row ``k`` of :meth:`LinearEstimator.run`'s
output is the estimate *after* sample ``k``; the a-priori error of sample
``k`` is ``e_k = y_k − φ_kᵀ θ̂_{k−1}``, with ``θ̂_{−1}`` the initial estimate.
"""

import math
import numbers

import numpy as np

__all__ = [
    "GramWindow",
    "LinearEstimator",
    "SlidingWindow",
    "SteepestDescentEstimator",
    "WindowedEstimator",
]


def check_count(name, value, low, low_name=""):
    """Return ``int(value)`` for an integer ``value ≥ low``, else raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check; ``bool`` and non-integral types are rejected.
    low : int
        Smallest accepted value.
    low_name : str
        Name of the bound shown in the message (e.g. ``"n_params"``), if any.
    """
    bound = f"{low_name} = {low}" if low_name else f"{low}"
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Integral)
        or value < low
    ):
        raise ValueError(f"{name} must be an integer ≥ {bound}; got {value!r}")
    return int(value)


def check_scalar(name, value, requirement="a finite real scalar"):
    """Return ``float(value)`` for a finite real scalar, else raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check: a real number (not ``bool``, not a string) or a
        0-d array.
    requirement : str
        What ``value`` must be, for the message.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (real and math.isfinite(value)):
        raise ValueError(f"{name} must be {requirement}; got {value!r}")
    return float(value)


def check_interval(name, value, low, high, *, low_open=False, unit=""):
    """Return ``float(value)`` if finite and in the interval, else raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check: a real number (not ``bool``, not a string) or a
        0-d array.
    low : float
        Lower bound of the accepted interval.
    high : float
        Upper bound (inclusive); ``math.inf`` for none.
    low_open : bool
        Exclude ``low`` itself.
    unit : str
        Unit appended to the message, e.g. ``"s"``.
    """
    interval = (
        f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high == math.inf else ']'}"
    )
    requirement = f"a finite real scalar in {interval}" + (f" {unit}" if unit else "")
    v = check_scalar(name, value, requirement)
    if not ((v > low if low_open else v >= low) and v <= high):
        raise ValueError(f"{name} must be {requirement}; got {value!r}")
    return v


def check_vector(name, value, size):
    """Return a finite float copy of shape ``(size,)``, else raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : array_like
        The vector to check.
    size : int
        Required length.
    """
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real array of shape ({size},)") from None
    if v.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},); got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return v


class LinearEstimator:
    """Base class of the linear online estimator cores: ``step``, ``run``, ``reset``.

    Subclasses implement ``_update(phi, y)`` (one sample, already checked;
    ``phi`` is a float array that must not be stored, ``y`` a Python float),
    which sets ``self._theta`` and ``self._last_error``, and
    ``_reset_state()`` for their own state. Instances hold only NumPy arrays
    and Python scalars, so ``copy.deepcopy`` gives an independent estimator
    (a Drake ``LeafSystem`` keeps copies in abstract state).

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    initial_theta : array_like, shape (m,)
        Initial estimate ``θ̂_{−1}``, finite; :meth:`reset` returns to it.
    """

    def __init__(self, n_params, initial_theta):
        self._n_params = check_count("n_params", n_params, 1)
        self._initial_theta = check_vector(
            "initial_theta", initial_theta, self._n_params
        )
        self._theta = self._initial_theta.copy()
        self._last_error = math.nan

    @property
    def n_params(self):
        """Number ``m`` of parameters (int)."""
        return self._n_params

    @property
    def theta(self):
        """Current estimate ``θ̂``, a copy of shape ``(m,)``."""
        return self._theta.copy()

    @property
    def last_error(self):
        """A-priori error ``e_k = y_k − φ_kᵀ θ̂_{k−1}`` of the last step (NaN before one)."""
        return self._last_error

    def step(self, phi, y):
        """Use one sample; return the estimate after it.

        Parameters
        ----------
        phi : array_like, shape (m,)
            Regressor ``φ_k``, finite.
        y : float
            Output ``y_k`` (e.g. force, N), a finite scalar.

        Returns
        -------
        numpy.ndarray, shape (m,)
            The estimate ``θ̂_k`` after sample ``k`` (a copy).
        """
        try:
            phi = np.asarray(phi, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"phi must be a real array of shape ({self._n_params},)"
            ) from None
        if phi.shape != (self._n_params,):
            raise ValueError(
                f"phi must have shape ({self._n_params},); got shape {phi.shape}"
            )
        # (math.isfinite on the few entries: np.isfinite costs more than the update)
        if not all(map(math.isfinite, phi.tolist())):
            raise ValueError("phi must be finite (no NaN or inf)")
        if type(y) is not float or not math.isfinite(y):
            if np.ndim(y) != 0:
                raise ValueError(f"y must be a scalar; got shape {np.shape(y)}")
            y = check_scalar("y", y, "finite")
        self._update(phi, y)
        return self._theta.copy()

    def run(self, Phi, Y, return_errors=False):
        """Use the samples one by one (as repeated :meth:`step`); return every estimate.

        Parameters
        ----------
        Phi : array_like, shape (N, m)
            Regressors, row ``k`` is ``φ_kᵀ``; finite.
        Y : array_like, shape (N,)
            Outputs ``y_k``; finite.
        return_errors : bool
            Also return the a-priori errors.

        Returns
        -------
        Theta : numpy.ndarray, shape (N, m)
            Row ``k`` is the estimate after sample ``k``.
        E : numpy.ndarray, shape (N,)
            Only if ``return_errors``: ``E[k] = y_k − φ_kᵀ θ̂_{k−1}``.
        """
        try:
            Phi = np.array(Phi, dtype=float)
            Y = np.array(Y, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("Phi and Y must be real arrays") from None
        if Phi.ndim != 2 or Phi.shape[1] != self._n_params:
            raise ValueError(
                f"Phi must have shape (N, {self._n_params}); got shape {Phi.shape}"
            )
        if Y.shape != (Phi.shape[0],):
            raise ValueError(
                f"Y must have shape ({Phi.shape[0]},); got shape {Y.shape}"
            )
        if not (np.isfinite(Phi).all() and np.isfinite(Y).all()):
            raise ValueError("Phi and Y must be finite (no NaN or inf)")
        Theta = np.empty(Phi.shape)
        E = np.empty(Y.shape)
        for k, (phi, y) in enumerate(zip(Phi, Y.tolist(), strict=True)):
            self._update(phi, y)
            Theta[k] = self._theta
            E[k] = self._last_error
        return (Theta, E) if return_errors else Theta

    def reset(self):
        """Return to the constructor's initial values (used on contact loss)."""
        self._theta = self._initial_theta.copy()
        self._last_error = math.nan
        self._reset_state()

    def _a_priori_error(self, phi, y):
        """Set and return ``e_k = y_k − φ_kᵀ θ̂_{k−1}``."""
        self._last_error = e = y - float(phi @ self._theta)
        return e

    def _update(self, phi, y):
        raise NotImplementedError

    def _reset_state(self):
        raise NotImplementedError


class SlidingWindow:
    """The last ``length`` samples ``z_j = [φ_jᵀ, y_j]`` in a doubled ring buffer.

    Each sample is written twice, at slots ``h`` and ``h + W`` of a
    ``(2W, m + 1)`` array, so the window (oldest first) is always the
    contiguous slice ``[h + W − n, h + W)``: no copy, no wrap-around. Before
    the buffer is full (``n < W``, the growing window after a contact or a
    :meth:`clear`) the window holds the ``n`` samples seen.

    Parameters
    ----------
    n_params : int
        Length ``m`` of ``φ``.
    length : int
        Window length ``W ≥ 1`` (samples).
    """

    def __init__(self, n_params, length):
        self.n_params = n_params
        self.length = length
        self._rows = np.zeros((2 * length, n_params + 1))
        self._head = 0
        self.count = 0

    def clear(self):
        """Empty the window: the next :meth:`push` starts a growing window."""
        self._head = 0
        self.count = 0

    def push(self, phi, y):
        """Append a sample; return the row ``[φᵀ, y]`` that left (a list), or None.

        Parameters
        ----------
        phi : numpy.ndarray, shape (m,)
            Regressor of the new sample.
        y : float
            Output of the new sample.
        """
        h, w = self._head, self.length
        rows = self._rows
        left = rows[h].tolist() if self.count == w else None
        row = rows[h]
        row[: self.n_params] = phi
        row[self.n_params] = y
        rows[h + w] = row
        self._head = h + 1 if h + 1 < w else 0
        if self.count < w:
            self.count += 1
        return left

    @property
    def rows(self):
        """The window ``[Φ Y]``, oldest sample first: a view of shape ``(n, m + 1)``."""
        end = self._head + self.length
        return self._rows[end - self.count : end]


class GramWindow(SlidingWindow):
    """A :class:`SlidingWindow` with its augmented Gram matrix ``M = [Φ Y]ᵀ[Φ Y]``.

    ``M[:m][:m] = ΦᵀΦ`` and ``M[i][m] = (ΦᵀY)_i`` (eqs. (7.6), (7.24))
    follow each :meth:`push` by the rank-one addition of the new row and
    removal of the row that left: O(m²) per sample instead of O(W m²). For
    the small ``m`` of the thesis (2–4) the ``(m + 1)²`` entries are kept as
    Python floats (a list of lists, exactly symmetric), which avoids NumPy's
    per-call overhead on 3 × 3 arrays.

    Round-off drift: the update ``M_ij ← (M_ij + z_i z_j) − o_i o_j`` (new
    row ``z``, outgoing row ``o``) perturbs ``M_ij`` by at most about
    ``2ε √(B_i B_j)`` with ``B_i = M_ii + z_i²`` its largest operand
    (Cauchy–Schwarz bounds the off-diagonal operands by the diagonal ones).
    Each diagonal therefore keeps a budget ``b_i = Σ B_i`` over the updates
    since the last exact re-accumulation, and ``M`` is recomputed from the
    buffer (one O(W m²) product) as soon as some ``b_i > W M_ii`` after an
    update. Until then the accumulated error of ``M_ij`` stays below about
    ``2 W ε √(M_ii M_jj)``, i.e. ~``W ε`` relative to the Cauchy–Schwarz
    scale of the entry (the scale that matters for the equilibrated normal
    equations), whatever the data. Stationary data trigger it about every
    ``W`` samples (O(m²) amortised); a collapse of the data magnitude (a
    large transient leaving the window) triggers it at once, exactly when
    cancellation would otherwise wipe out the small remaining sums. While
    the window grows nothing is removed, ``B_i`` is the new ``M_ii`` and
    ``b_i ≤ n M_ii ≤ W M_ii``: no re-accumulation.

    Parameters
    ----------
    n_params : int
        Length ``m`` of ``φ``.
    length : int
        Window length ``W ≥ 1`` (samples).
    """

    def __init__(self, n_params, length):
        super().__init__(n_params, length)
        self.refreshes = 0
        self.clear()

    def clear(self):
        """Empty the window and zero its Gram matrix."""
        super().clear()
        size = self.n_params + 1
        self.gram = [[0.0] * size for _ in range(size)]
        self._budget = [0.0] * size
        self._nothing = [0.0] * size

    def push(self, phi, y):
        """Append a sample and update ``M``; return the row that left, or None.

        Parameters
        ----------
        phi : numpy.ndarray, shape (m,)
            Regressor of the new sample.
        y : float
            Output of the new sample.
        """
        left = super().push(phi, y)
        out = self._nothing if left is None else left
        z = phi.tolist()
        z.append(y)
        gram, budget, w = self.gram, self._budget, self.length
        spent = False
        for i, (row, zi, oi) in enumerate(zip(gram, z, out, strict=True)):
            budget[i] += row[i] + zi * zi  # the largest operand of this update
            for j in range(i, len(z)):
                row[j] = gram[j][i] = row[j] + zi * z[j] - oi * out[j]
            spent = spent or budget[i] > w * row[i]
        if spent:
            self.refresh()
        return left

    def refresh(self):
        """Re-accumulate ``M`` exactly from the buffer and zero the drift budget."""
        rows = self.rows
        gram = rows.T @ rows
        self.gram = (0.5 * (gram + gram.T)).tolist()
        self._budget = [0.0] * (self.n_params + 1)
        self.refreshes += 1


class WindowedEstimator(LinearEstimator):
    """Base class of the block methods: a :class:`LinearEstimator` with a window.

    The window grows from empty (at construction and after :meth:`reset`,
    i.e. after a contact starts, §7.4) to ``window`` samples, then slides.

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    window : int
        Window length ``W ≥ m`` (samples).
    initial_theta : array_like, shape (m,)
        Initial estimate, finite.
    """

    window_type = SlidingWindow

    def __init__(self, n_params, window, initial_theta):
        super().__init__(n_params, initial_theta)
        length = check_count("window", window, self.n_params, "n_params")
        self._window = self.window_type(self.n_params, length)

    @property
    def window(self):
        """Window length ``W`` (samples)."""
        return self._window.length

    @property
    def samples_in_window(self):
        """Number of samples ``n ≤ W`` in the window now."""
        return self._window.count

    def _reset_state(self):
        self._window.clear()


class SteepestDescentEstimator(WindowedEstimator):
    """Base class of BLMS and BLMF: one steepest-descent step (7.5) per sample.

    ``θ̂ ← θ̂ + λ_g u`` with ``u = −g/‖g‖`` the unit descent direction of the
    block cost on the current window and ``λ_g`` its optimal correcting gain;
    :attr:`last_gain` records ``λ_g`` (appendix Fig. B.3).

    Parameters
    ----------
    n_params : int
        Number ``m ≥ 1`` of parameters.
    window : int
        Window length ``L = W ≥ m`` (samples).
    initial_theta : array_like, shape (m,)
        Initial estimate, finite.
    """

    def __init__(self, n_params, window, initial_theta):
        super().__init__(n_params, window, initial_theta)
        self._last_gain = math.nan

    @property
    def last_gain(self):
        """Correcting gain ``λ_g`` of the last step (0 if it made no update; NaN before one)."""
        return self._last_gain

    def _reset_state(self):
        super()._reset_state()
        self._last_gain = math.nan
