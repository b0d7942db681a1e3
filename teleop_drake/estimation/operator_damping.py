"""Minimum available operator damping ``P``, thesis eqs. (4.2)–(4.3) (§4.3.2).

An operator whose passive dynamics ``G`` keeps
``∫_T (G q̇ − P q̇²) dt ≥ 0`` over every period ``T`` (eq. (4.2)) can lend
the linear damping ``P`` to the master–slave network (Fig. 4.1). Eq. (4.3)
bounds it by the energy the operator absorbs, ``0 ≤ P ≤ W / ∫_T q̇² dt``;
this module estimates the largest such ``P`` from sampled force and velocity,
in the passivity-observer style the thesis points to, clamped to zero while
the device is released (``|force|`` below a threshold for longer than a short,
debounced dip).
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["OperatorDampingEstimate", "min_operator_damping"]


@dataclass
class OperatorDampingEstimate:
    """Per-sample result of :func:`min_operator_damping` (all arrays ``(n_samples,)``).

    Attributes
    ----------
    estimate : numpy.ndarray of float
        Running estimate ``P̂_k`` of the minimum available damping (N·s/m),
        using samples ``0..k``.
    holding : numpy.ndarray of bool
        The device counts as grasped at sample ``k``: ``|force_k| ≥
        holding_threshold``, or ``k`` lies in a sub-threshold dip that has
        not yet lasted ``release_sec`` (debounced; see
        :func:`min_operator_damping`).
    ratio : numpy.ndarray of float
        ``W / V`` (N·s/m) of the window that ends at sample ``k``; NaN where
        that window is incomplete, not fully grasped, or has ``V = 0``.
    """

    estimate: np.ndarray
    holding: np.ndarray
    ratio: np.ndarray


def window_samples(time_step, window_sec, holding_threshold):
    """Validate the estimator settings; return the window length in samples.

    Parameters
    ----------
    time_step : float
        Sampling period ``h`` (s), finite and > 0.
    window_sec : float
        Window length ``T`` (s), finite and ≥ ``time_step``.
    holding_threshold : float
        Grasp threshold on ``|force|`` (N), finite and ≥ 0.

    Returns
    -------
    int
        ``n = round(window_sec / time_step)`` ≥ 1.
    """
    h = float(time_step)
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"time_step must be finite and > 0 s; got {time_step!r}")
    t = float(window_sec)
    if not (np.isfinite(t) and t >= h):
        raise ValueError(
            f"window_sec must be finite and ≥ time_step (= {h} s); got {window_sec!r}"
        )
    thr = float(holding_threshold)
    if not (np.isfinite(thr) and thr >= 0):
        raise ValueError(
            f"holding_threshold must be finite and ≥ 0 N; got {holding_threshold!r}"
        )
    return max(1, round(t / h))


def release_samples(time_step, release_sec):
    """Validate the release debounce; return it in samples.

    Parameters
    ----------
    time_step : float
        Sampling period ``h`` (s), finite and > 0 (checked by
        :func:`window_samples`).
    release_sec : float
        Time ``|force|`` must stay below the grasp threshold before the
        device counts as released (s), finite and ≥ 0.

    Returns
    -------
    int
        ``n_r = max(1, round(release_sec / time_step))`` ≥ 1: the device
        counts as released from the ``n_r``-th consecutive sub-threshold
        sample on.
    """
    r = float(release_sec)
    if not (np.isfinite(r) and r >= 0):
        raise ValueError(f"release_sec must be finite and ≥ 0 s; got {release_sec!r}")
    return max(1, round(r / float(time_step)))


def _released(below, n_release):
    """Debounced release flags from the per-sample sub-threshold flags ``below``.

    Sample ``k`` is released when it ends a run of ≥ ``n_release``
    consecutive sub-threshold samples, or lies in a run that starts the
    record (before ``t = 0`` the device counts as released).
    """
    index = np.arange(below.size)
    last_above = np.maximum.accumulate(np.where(below, -1, index))
    return below & ((index - last_above >= n_release) | (last_above < 0))


def _check_signal(name, x):
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(
            f"{name} must be one-dimensional (n_samples,); got shape {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return x


def _grasp_runs(holding):
    """``(start, stop)`` index pairs of the maximal runs of ``holding``."""
    edges = np.diff(np.concatenate(([0], holding.astype(np.int8), [0])))
    return zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True)


def min_operator_damping(
    force, velocity, time_step, *, window_sec, holding_threshold, release_sec=0.05
):
    """Estimate the minimum available operator damping, eqs. (4.2)–(4.3).

    Parameters
    ----------
    force : array_like, shape (n_samples,)
        Force ``G`` of the operator's passive dynamics (N), sampled at
        ``t_k = k h``. Sign convention: ``force · velocity`` is the power
        *absorbed* by the operator. For a passive operator (``Fh* = 0`` in
        eq. (4.1)) pushed by the device this is ``G = −Fh``, minus the
        hand-on-device interaction force measured along ``+q``.
    velocity : array_like, shape (n_samples,)
        Velocity ``q̇`` of the operator's hand (m/s), same samples.
    time_step : float
        Sampling period ``h`` (s), > 0.
    window_sec : float
        Window length ``T`` (s) of eq. (4.2), ≥ ``time_step``; it is used as
        ``n = round(T / h)`` samples.
    holding_threshold : float
        Grasp threshold ``f_th`` on ``|force|`` (N), ≥ 0. A sample with
        ``|force_k| ≥ f_th`` is grasped; 0 treats every sample as grasped.
    release_sec : float, default 0.05
        Release debounce ``T_r`` (s), finite and ≥ 0: the device counts as
        released only once ``|force| < f_th`` has held for ``T_r``
        continuously, i.e. from the ``n_r``-th consecutive sub-threshold
        sample on, ``n_r = max(1, round(T_r / h))`` (each sample stands for
        one period ``h``); shorter dips count as grasped. ``T_r < 1.5 h``
        (``n_r = 1``), in particular 0, releases at every sub-threshold
        sample: the per-sample grasp test. The default, 50 samples at the
        thesis's 1 kHz, is justified in the Notes.

    Returns
    -------
    OperatorDampingEstimate
        ``estimate``, ``holding`` and ``ratio``, each of shape ``(n_samples,)``.

    Raises
    ------
    ValueError
        If a setting is out of range, or ``force`` and ``velocity`` are not
        finite one-dimensional arrays of the same shape.

    Notes
    -----
    With ``e_j = force_j velocity_j h`` and ``s_j = velocity_j² h``, the
    window that ends at sample ``k`` holds samples ``k−n+1..k`` and has
    (rectangle rule, as the passivity observer)

    .. math::

        W_k = \\sum_{j=k-n+1}^{k} e_j, \\qquad V_k = \\sum_{j=k-n+1}^{k} s_j .

    The window *counts* when all its samples are grasped (debounced, see
    below) and ``V_k > 0``.
    Eq. (4.2) holds for every counted window iff ``P ≤ W_k / V_k``, so the
    estimate is the largest ``P`` of eq. (4.3) consistent with the windows
    of the current grasp:

    .. math::

        \\hat P_k = \\max\\Big(0, \\min_{j \\le k,\\ j \\text{ counts}}
        \\frac{W_j}{V_j}\\Big),

    the minimum running over windows that started after the current grasp
    began. While not grasped ``P̂_k = 0`` and the minimum restarts at the
    next grasp; until a grasp has a counted window ``P̂_k = 0``.

    For a linear operator ``G = M q̈ + B q̇ + K q``,
    ``W/V = B + ΔE/V`` with ``E = ½ M q̇² + ½ K q²``: windows over which
    the stored energy drops give ``W/V ≤ B``, so once one has been seen
    ``P̂ ≤ B``, and ``B − P̂`` shrinks as ``V`` per window grows relative
    to the energy swings (longer windows, motion that keeps ``E`` steady).
    Scaling the motion leaves ``W/V`` unchanged.

    Release debounce: with ``d_k`` the number of consecutive samples up to
    ``k`` with ``|force| < f_th`` (``d_k = 0`` if ``|force_k| ≥ f_th``),
    sample ``k`` is released iff ``d_k ≥ n_r``. The device counts as
    released before ``t = 0``, so a sub-threshold run that starts the record
    is released from its first sample. A dip of fewer than ``n_r`` samples,
    such as the zero crossing of an oscillating ``G`` with no grip preload,
    stays grasped: its samples' ``e_j`` and ``s_j`` enter the windows and the
    minimum runs on. A release restarts the minimum at its ``n_r``-th
    sample. Its first ``n_r − 1`` samples, not yet known to be a release,
    still enter the windows (causality); that can only lower ``P̂`` (a
    running minimum), a conservative error for at most ``T_r``. With
    ``n_r = 1`` and ``f_th > 0`` every zero crossing of ``G`` is a release
    and restarts the minimum, so an oscillating grasp whose crossings are
    less than ``T`` apart never completes a window and ``P̂`` stays 0.

    The default ``T_r = 0.05 s`` is this project's choice (the thesis gives
    none). A force ``A sin(2π f t)`` stays below ``f_th`` for
    ``arcsin(f_th / A) / (π f)`` per zero crossing: under 0.05 s for
    ``f ≥ 0.5 Hz`` once ``A ≥ 12.8 f_th`` (1.6 N at the ATI Nano-25's
    resolution of 1/8 N, §5.7.1), with less amplitude needed at higher
    ``f``; at the thesis's 1 kHz (§5.7.1) that is ``n_r = 50`` samples. A
    real release (the hand off the device, then a new grasp) lasts far
    longer than 0.05 s, and the 0.05 s detection latency is short against
    windows ``T`` of seconds.

    A grip preload ``F0`` keeps ``G`` off zero but adds ``F0 Δq`` to
    ``ΔE``. This lowers ``P̂``, which is still a lower bound, by at most
    ``F0 (q_max − q_min) / V``, and the effect falls as 1/amplitude. A
    voluntary force (``Fh* ≠ 0`` in eq. (4.1)) in ``force`` cannot be told
    from ``G``. Pushing along the motion it lowers ``P̂``; resisting the
    motion it raises ``P̂`` above the passive damping. So the estimate
    assumes a passive operator while grasped.

    References
    ----------
    A. Haddadi, PhD thesis, Queen's University, 2011, §4.3.2, eqs. (4.1)–(4.3).
    """
    n = window_samples(time_step, window_sec, holding_threshold)
    n_release = release_samples(time_step, release_sec)
    f = _check_signal("force", force)
    v = _check_signal("velocity", velocity)
    if f.shape != v.shape:
        raise ValueError(
            f"force and velocity must have the same shape; got {f.shape} and {v.shape}"
        )
    h = float(time_step)
    holding = ~_released(np.abs(f) < holding_threshold, n_release)
    ratio = np.full(f.shape, np.nan)
    ends = np.arange(n, f.size + 1)  # one past the window's last sample
    if ends.size:
        energy = np.concatenate(([0.0], np.cumsum(f * v * h)))
        speed2 = np.concatenate(([0.0], np.cumsum(v * v * h)))
        released = np.concatenate(([0], np.cumsum(~holding)))
        w = energy[ends] - energy[ends - n]
        s = speed2[ends] - speed2[ends - n]
        counts = (released[ends] == released[ends - n]) & (s > 0)
        ratio[ends[counts] - 1] = w[counts] / s[counts]
    estimate = np.zeros(f.shape)
    candidate = np.where(np.isnan(ratio), np.inf, ratio)
    for start, stop in _grasp_runs(holding):
        running_min = np.minimum.accumulate(candidate[start:stop])
        estimate[start:stop] = np.where(
            np.isfinite(running_min), np.maximum(running_min, 0.0), 0.0
        )
    return OperatorDampingEstimate(estimate=estimate, holding=holding, ratio=ratio)
