"""Convergence, settling, agreement and noise statistics of estimate trajectories.

Plain numpy (no pydrake). The definitions the thesis leaves open, as the
ch. 7 and appendix-B experiments read them:

* :func:`contact_episodes` — maximal runs of in-contact samples;
* :func:`convergence_time` — first entry into a relative band about the truth
  (§7.4.5's "convergence time");
* :func:`std_after_rise` — Table 7.3's STD once within 10 % of the final
  value; :func:`detrended_std` — the noise about a fitted line;
* :func:`agreement_time` — §7.6 footnote 4: the initial sets' estimates agree;
  :func:`settling_time` — every parameter stays near its final value;
* :func:`convergence_iterations` — appendix B's iterations after a parameter
  change, by one of :data:`CONVERGENCE_CRITERIA`; :func:`first_run_below` —
  first run of small errors (§B.1.1).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §7.4.5–§7.4.6 (Table 7.3),
§7.6.1 footnote 4, appendix B.1.
"""

import math

import numpy as np

__all__ = [
    "CONVERGENCE_CRITERIA",
    "agreement_time",
    "contact_episodes",
    "convergence_iterations",
    "convergence_time",
    "detrended_std",
    "first_run_below",
    "settling_time",
    "std_after_rise",
]

CONVERGENCE_CRITERIA = ("stay10", "stay5", "first10", "rise90")
"""Criteria of :func:`convergence_iterations`."""


def contact_episodes(in_contact):
    """Maximal runs of consecutive in-contact samples.

    Parameters
    ----------
    in_contact : array_like of bool
        Shape ``(N,)``.

    Returns
    -------
    list of (int, int)
        ``(start, stop)`` index pairs (``stop`` exclusive), in time order.
    """
    c = np.asarray(in_contact, dtype=int)
    edges = np.flatnonzero(np.diff(np.r_[0, c, 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=False)]


def convergence_time(estimate, reference, time_step, band):
    """Time until an estimate first comes within a relative band of the truth.

    Parameters
    ----------
    estimate : array_like
        Estimates over one contact episode, shape ``(M,)``.
    reference : array_like
        True values at the same samples, shape ``(M,)``, non-zero.
    time_step : float
        Sample period (s).
    band : float
        Relative band, e.g. 0.10.

    Returns
    -------
    float
        ``k T`` of the first sample ``k`` (counted from the episode's first
        sample, 0) with ``|estimate − reference| ≤ band |reference|``; NaN if
        none.
    """
    est = np.asarray(estimate, dtype=float)
    ref = np.asarray(reference, dtype=float)
    inside = np.flatnonzero(np.abs(est - ref) <= band * np.abs(ref))
    return float(inside[0] * time_step) if inside.size else math.nan


def std_after_rise(estimate, time_step, settle=1.0):
    """Table 7.3's statistic: STD of an estimate once within 90 % of its final value.

    Parameters
    ----------
    estimate : array_like
        θ1 over the steady part of one contact episode, shape ``(M,)``.
    time_step : float
        Sample period (s).
    settle : float
        Length (s) of the end segment whose median is the "final value".

    Returns
    -------
    float
        Sample STD (``ddof=1``) of the estimate from its first sample within
        ±10 % of the final value (the band ``[0.9, 1.1] ×`` final, so that an
        onset overshoot does not count as convergence) to the end; NaN if
        fewer than 3 samples remain.
    """
    est = np.asarray(estimate, dtype=float)
    n_end = max(1, round(settle / time_step))
    final = float(np.median(est[-n_end:]))
    hits = np.flatnonzero(np.abs(est - final) <= 0.1 * abs(final))
    if hits.size == 0 or est.size - hits[0] < 3:
        return math.nan
    return float(np.std(est[hits[0] :], ddof=1))


def detrended_std(t, values):
    """STD (``ddof=2``) of ``values`` about their least-squares line in ``t``.

    The noise of an estimate that may still creep towards its final value
    (EWRLS with λ = 0.9967 leaves its start over ≈ 3 s time constants).
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if v.size < 4:
        return math.nan
    residual = v - np.polyval(np.polyfit(t - t[0], v, 1), t - t[0])
    return float(np.sqrt(np.sum(residual**2) / (v.size - 2)))


def agreement_time(estimates, time_step, tolerance):
    """Footnote 4: time from which the estimates of all initial sets agree.

    Parameters
    ----------
    estimates : list of numpy.ndarray
        One ``(M, n_params)`` array per initial set, sampled from contact
        onset (row 0) on.
    time_step : float
        Sample period (s).
    tolerance : float
        Relative spread, e.g. 0.05.

    Returns
    -------
    float
        ``k T`` (s after onset) from which, for every parameter, the spread
        ``(max − min) / |median|`` across the sets stays ≤ ``tolerance``
        to the end; NaN if it exceeds it at the last sample.
    """
    stack = np.stack([np.asarray(e, dtype=float) for e in estimates])  # (S, M, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = (stack.max(axis=0) - stack.min(axis=0)) / np.abs(
            np.median(stack, axis=0)
        )
    bad = ~(spread <= tolerance)  # NaN counts as disagreement
    bad = bad.any(axis=1)
    if bad[-1]:
        return math.nan
    last = np.flatnonzero(bad)
    return float((last[-1] + 1) * time_step) if last.size else 0.0


def settling_time(estimate, time_step, tolerance):
    """Time from which every parameter stays within a tolerance of its final value.

    Parameters
    ----------
    estimate : numpy.ndarray
        Shape ``(M, n_params)``, from contact onset (row 0) on.
    time_step : float
        Sample period (s).
    tolerance : float
        Relative band about the last row, e.g. 0.05.

    Returns
    -------
    float
        ``k T`` (s after onset); the value depends on the run's length
        through its final row.
    """
    est = np.asarray(estimate, dtype=float)
    final = est[-1]
    bad = (np.abs(est - final) > tolerance * np.abs(final)).any(axis=1)
    last = np.flatnonzero(bad)
    return float((last[-1] + 1) * time_step) if last.size else 0.0


def convergence_iterations(estimate, truth, start, end, criterion, old_value):
    """Iterations after a change at ``start`` until ``estimate`` converges to ``truth``.

    Parameters
    ----------
    estimate : numpy.ndarray, shape (N,)
        One parameter's estimates (row ``k`` after sample ``k``).
    truth : float
        True value on ``start ≤ k ≤ end``.
    start, end : int
        First and last sample of the segment.
    criterion : str
        One of :data:`CONVERGENCE_CRITERIA`: ``"stay10"``/``"stay5"`` (one plus the
        last sample outside the band ``b |truth − old_value|``, ``b`` =
        0.10 / 0.05), ``"first10"`` (first sample inside the 10 % band),
        ``"rise90"`` (first sample at or beyond ``0.9 truth`` coming from
        ``old_value``: the thesis's rise time, "the time for the estimate to
        reach 90 percent of its final value").
    old_value : float
        True value before the change (band width and direction).

    Returns
    -------
    float
        ``k_c − start + 1`` with ``k_c`` the convergence sample: the number
        of new-segment samples used (0 if inside the band throughout, for
        the ``stay`` criteria); NaN if the criterion is not met by ``end``.
    """
    seg = np.asarray(estimate[start : end + 1], dtype=float)
    jump = abs(truth - old_value)
    if criterion in ("stay10", "stay5", "first10"):
        band = (0.05 if criterion == "stay5" else 0.10) * jump
        outside = np.abs(seg - truth) > band
        if criterion == "first10":
            inside = np.flatnonzero(~outside)
            return float(inside[0] + 1) if inside.size else math.nan
        if outside[-1]:
            return math.nan
        return float(np.flatnonzero(outside)[-1] + 2) if outside.any() else 0.0
    if criterion == "rise90":
        level = 0.9 * truth
        reached = seg >= level if truth > old_value else seg <= level
        hits = np.flatnonzero(reached)
        return float(hits[0] + 1) if hits.size else math.nan
    raise ValueError(
        f"criterion must be one of {CONVERGENCE_CRITERIA}; got {criterion!r}"
    )


def first_run_below(values, threshold, run_length):
    """Samples until ``|values|`` first stays below ``threshold`` for a run of samples.

    Parameters
    ----------
    values : numpy.ndarray, shape (n,)
        E.g. prediction errors from a change on.
    threshold : float
        Level (1 for the text's "the error drops to less than 1").
    run_length : int
        Consecutive samples required.

    Returns
    -------
    float
        ``i + 1`` for the first run starting at index ``i``; NaN if none.
    """
    below = np.abs(np.asarray(values, dtype=float)) < threshold
    count = 0
    for i, b in enumerate(below):
        count = count + 1 if b else 0
        if count == run_length:
            return float(i - run_length + 2)
    return math.nan
