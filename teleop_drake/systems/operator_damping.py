"""Drake block estimating the minimum available operator damping, eqs. (4.2)–(4.3).

The sampled-data form of :func:`teleop_drake.estimation.min_operator_damping`:
a periodic discrete update that keeps the last window of per-sample energies
in ring buffers, as a passivity observer does (thesis §4.3.2), and counts
sub-threshold samples to debounce the release of the device.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from teleop_drake.estimation.operator_damping import release_samples, window_samples

__all__ = ["OperatorDampingEstimator", "OperatorDampingEstimatorConfig"]


@dataclass
class OperatorDampingEstimatorConfig:
    """Settings of :class:`OperatorDampingEstimator`.

    The thesis gives no values for the window, the grasp threshold or the
    release debounce; the defaults are this project's choices.

    Attributes
    ----------
    time_step : float
        Sampling period ``h`` (s); 1 ms is the thesis's 1 kHz loop rate (§5.7.1).
    window_sec : float
        Window length ``T`` (s) of eq. (4.2), ≥ ``time_step``.
    holding_threshold : float
        Grasp threshold on ``|force|`` (N), ≥ 0; 0 treats every sample as
        grasped.
    release_sec : float
        Release debounce (s), finite and ≥ 0: the device counts as released
        only after ``|force| < holding_threshold`` for ``release_sec``
        continuously, from the ``max(1, round(release_sec / time_step))``-th
        consecutive sub-threshold sample on; 0 releases at every
        sub-threshold sample. 0.05 s (50 samples at 1 kHz) bridges the zero
        crossings of an oscillating grasp force but not a real release; see
        :func:`~teleop_drake.estimation.min_operator_damping`.
    """

    time_step: float = 1e-3  # s
    window_sec: float = 1.0  # s
    holding_threshold: float = 0.0  # N
    release_sec: float = 0.05  # s


class OperatorDampingEstimator(LeafSystem):
    """Running estimate of the operator's minimum available damping ``P``.

    .. pydrake_system::

        name: OperatorDampingEstimator
        input_ports:
        - force
        - velocity
        output_ports:
        - damping_estimate

    Ports
    -----
    force : input, size 1 (N)
        Force ``G`` of the operator's passive dynamics; ``force · velocity``
        is the power *absorbed* by the operator. For a passive operator
        pushed by the device, ``G = −Fh`` (minus the hand-on-device force
        along ``+q``; insert a ``Gain(-1)`` for a force-sensor signal).
    velocity : input, size 1 (m/s)
        Velocity ``q̇`` of the operator's hand.
    damping_estimate : output, size 1 (N·s/m)
        ``P̂``; depends on the discrete state only (no direct feedthrough).

    Parameters
    ----------
    params : OperatorDampingEstimatorConfig
        Sampling period, window length, grasp threshold and release debounce.

    Raises
    ------
    ValueError
        If a setting is out of range (see the params' attributes).

    Notes
    -----
    With ``n = round(T/h)`` and ``n_r = max(1, round(T_r/h))``
    (``T_r = release_sec``), the periodic update at ``t_k = k h`` samples
    ``f_k`` and ``v_k`` and computes, with ``e_j = f_j v_j h`` and
    ``s_j = v_j² h`` kept in ring buffers of length ``n``,

    .. math::

        d_k = \\begin{cases} \\min(d_{k-1} + 1, n_r) & |f_k| < f_{th}\\\\
        0 & \\text{otherwise}\\end{cases}, \\qquad
        g_k = (d_k < n_r),

    .. math::

        r_k = \\begin{cases} \\min(r_{k-1} + 1, n) & g_k\\\\
        0 & \\text{otherwise}\\end{cases}, \\qquad
        m_k = \\begin{cases} \\min(m_{k-1}, W_k / V_k) & r_k = n,\\ V_k > 0\\\\
        +\\infty & r_k = 0\\\\ m_{k-1} & \\text{otherwise}\\end{cases}

    where ``d`` counts consecutive sub-threshold samples (saturated at
    ``n_r``), ``g_k`` is the debounced grasp (a dip of fewer than ``n_r``
    samples stays grasped), ``W_k, V_k`` are the buffer sums (the last ``n``
    samples), ``r`` counts the grasped samples (so ``r_k = n`` means the
    whole window is grasped) and ``P̂_k = max(0, m_k)`` if ``r_k > 0`` and
    ``m_k`` is finite, else 0. This is eq. (4.3) over the windows of the
    current grasp: :func:`~teleop_drake.estimation.min_operator_damping`
    to round-off (ring-buffer sums against cumulative sums), its
    ``holding`` being ``g``. See there for the bound ``P̂ ≤ B`` and for the
    choice of ``release_sec``; with ``n_r = 1`` and ``holding_threshold >
    0`` every zero crossing of the force is a release. The block is
    ``float`` only (no AutoDiff): the running minimum has no useful
    linearisation.

    State groups: 0 holds ``P̂``; 1 the rings, the next slot, ``r`` and
    ``m``; 2 holds ``d``. Timing: state starts at ``P̂ = 0``, ``r = 0``,
    ``m = +∞`` and ``d = n_r`` (released before ``t = 0``, as in the plain
    function). The update at ``t_k`` reads the inputs at ``t_k`` (the first
    at ``t = 0``), so on ``(t_k, t_{k+1}]`` the output is ``P̂_k``, the
    plain function's sample ``k``; a periodic ``LogVectorOutput`` at
    ``t_k`` publishes before the update and records ``P̂_{k−1}`` (0 at
    ``t = 0``).

    References
    ----------
    A. Haddadi, PhD thesis, Queen's University, 2011, §4.3.2, eqs. (4.2)–(4.3).
    """

    def __init__(self, params):
        super().__init__()
        self._n = window_samples(
            params.time_step, params.window_sec, params.holding_threshold
        )
        self._n_release = release_samples(params.time_step, params.release_sec)
        self._h = float(params.time_step)
        self._threshold = float(params.holding_threshold)
        self._force = self.DeclareVectorInputPort("force", 1)
        self._velocity = self.DeclareVectorInputPort("velocity", 1)
        self._estimate_index = self.DeclareDiscreteState(1)
        # memory = [energy ring (n), v² ring (n), next slot, grasped run r,
        #           running min m]
        memory = np.zeros(2 * self._n + 3)
        memory[-1] = np.inf
        self._memory_index = self.DeclareDiscreteState(BasicVector(memory))
        # consecutive sub-threshold samples d, saturated at n_r; starts released
        self._below_index = self.DeclareDiscreteState(
            BasicVector([float(self._n_release)])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._h, offset_sec=0.0, update=self.Update
        )
        self._output = self.DeclareStateOutputPort(
            "damping_estimate", self._estimate_index
        )

    def get_force_input_port(self):
        """Input port ``force`` (N); ``force · velocity`` is the absorbed power."""
        return self._force

    def get_velocity_input_port(self):
        """Input port ``velocity`` (m/s) of the operator's hand."""
        return self._velocity

    def get_damping_estimate_output_port(self):
        """Output port ``damping_estimate`` (N·s/m), state only."""
        return self._output

    def window_samples(self):
        """Window length ``n = round(window_sec / time_step)`` in samples."""
        return self._n

    def release_samples(self):
        """Debounce ``n_r = max(1, round(release_sec / time_step))`` in samples."""
        return self._n_release

    def Update(self, context, discrete_state):
        """Periodic update at ``t_k``: sample the inputs, advance the window."""
        f = self._force.Eval(context)[0]
        v = self._velocity.Eval(context)[0]
        if not (np.isfinite(f) and np.isfinite(v)):
            raise ValueError(f"force and velocity must be finite; got {f}, {v}")
        n = self._n
        memory = context.get_discrete_state(self._memory_index).CopyToVector()
        slot = int(memory[2 * n])
        memory[slot] = f * v * self._h
        memory[n + slot] = v * v * self._h
        memory[2 * n] = (slot + 1) % n
        count = context.get_discrete_state(self._below_index).GetAtIndex(0)
        count = min(count + 1, self._n_release) if abs(f) < self._threshold else 0
        grasped = count < self._n_release
        run = min(memory[2 * n + 1] + 1, n) if grasped else 0
        running_min = memory[2 * n + 2] if grasped else np.inf
        if run == n:
            speed2 = memory[n : 2 * n].sum()
            if speed2 > 0:
                running_min = min(running_min, memory[:n].sum() / speed2)
        memory[2 * n + 1] = run
        memory[2 * n + 2] = running_min
        estimate = max(running_min, 0.0) if np.isfinite(running_min) else 0.0
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(memory)
        discrete_state.get_mutable_vector(self._below_index).SetAtIndex(0, count)
        discrete_state.get_mutable_vector(self._estimate_index).SetAtIndex(0, estimate)
