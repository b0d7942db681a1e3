"""Vector fields, Lie brackets and accessibility rank; plain numpy.

Thesis §8.5, eqs. (8.10)–(8.25).

:class:`VectorField`, :func:`lie_bracket` and :func:`iterated_bracket` build
brackets (exact where every Jacobian is exact, central differences with a
Richardson error estimate otherwise); :func:`accessibility_report` ranks a
set of brackets with the error estimate taken into account.

Sign convention
---------------
``[X, Y](x) = DY(x) X(x) − DX(x) Y(x)``, the thesis's definition below
(8.10); ``ad_X^k Y = [X, ad_X^{k−1} Y]``. For a linear drift ``f = A x`` and
a constant ``g = b`` this gives ``ad_f^k g = (−A)^k b``. (8.12)–(8.13) write
``[f, g_i] = (∂f/∂X) g_i``, which is ``−[f, g_i]`` in that same convention;
the sign does not change any rank.
"""

from dataclasses import dataclass

import numpy as np

from teleop_drake.controllability.linear import RankReport, rank_report

__all__ = [
    "AccessibilityReport",
    "VectorField",
    "accessibility_report",
    "bracket_field",
    "iterated_bracket",
    "lie_bracket",
]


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


def bracket_field(X, Y, state_scale, step):
    """The field ``[X, Y]`` as a :class:`VectorField` (finite-difference Jacobian).

    Parameters ``X``, ``Y`` (VectorField), ``state_scale`` (array of the
    state's units or None) and ``step`` (relative difference step) as in
    :func:`lie_bracket`, which it evaluates (cached per state).
    """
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
        field_ = bracket_field(X, field_, state_scale, step)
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
