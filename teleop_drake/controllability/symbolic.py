"""Exact symbolic Lie brackets with ``pydrake.symbolic``: the rigid needle (8.6)–(8.13).

:func:`symbolic_lie_bracket` brackets fields of ``Expression``s (they may
hold uninterpreted functions, e.g. tissue forces);
:func:`rigid_needle_symbolic_controllability` does the rigid needle exactly.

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
from pydrake.symbolic import Expression, Variable, uninterpreted_function

__all__ = [
    "RigidNeedleSymbolicResult",
    "rigid_needle_symbolic_controllability",
    "symbolic_lie_bracket",
]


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
    m, L, I, Bf = (Variable(s) for s in ("m", "L", "I", "Bf"))  # noqa: E741 - thesis symbols
    a, b, c = (Variable(s) for s in ("a", "b", "c"))
    definitions = {
        "a": 1 / (3 * m),
        "b": 1 / (14 * m * L**2 + 3 * I),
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
        parameters={"m": m, "L": L, "I": I, "Bf": Bf, "a": a, "b": b, "c": c},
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
