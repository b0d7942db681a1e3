"""Control-affine models ``ẋ = f(x) + G(x) u`` of Drake systems, by ``AutoDiffXd`` (§8.5).

:class:`ControlAffineModel` extracts ``f``, ``G`` and the exact Jacobians
``Df``, ``DG_i`` from any Drake ``System`` with continuous state;
:func:`thesis_cnl_fields` and :func:`accessibility_fields` give the bracket
sets of the CNL matrix (8.23) for
:func:`~teleop_drake.controllability.brackets.accessibility_report`.
"""

import numpy as np
from pydrake.autodiffutils import (
    AutoDiffXd,
    ExtractGradient,
    ExtractValue,
    InitializeAutoDiff,
)

from teleop_drake.controllability.brackets import (
    VectorField,
    bracket_field,
    iterated_bracket,
)

__all__ = [
    "ControlAffineModel",
    "accessibility_fields",
    "thesis_cnl_fields",
]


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
        bracket_field(g1, g1g2, state_scale, step),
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
