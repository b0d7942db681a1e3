"""Contact-model estimators: the common interface, Kelvin–Voigt, velocity (7.18), RMSE%.

Every contact estimator here maps one sample ``(x_k, ẋ_k, F_k)`` to physical
parameters of a contact model, as the thesis's online identification of
ch. 7 does:

* ``x`` is the **penetration** (m): ``x > 0`` inside the environment;
* ``ẋ`` is the penetration rate (m/s), e.g. from :func:`filtered_difference`
  (eq. (7.18));
* ``F`` is the force (N) the probe exerts **on the environment**, the
  thesis's ``F`` of (7.16) and (7.26): ≥ 0 while the environment pushes
  back. This is ``−force`` of the environment blocks of
  :mod:`teleop_drake.systems.environments`, which report the force on the
  slave.

:class:`ContactEstimator` holds the parts shared by every model: input
checks, the contact gate, the a-priori force prediction error, ``hold`` /
``reset`` outside contact, and the batch :meth:`~ContactEstimator.run`. The
Hunt–Crossley estimators are in :mod:`teleop_drake.estimation.hunt_crossley`.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §7.4 (eqs. (7.16)–(7.18)),
§7.6 (RMSE%, footnote 3 of §7.6.1).
"""

import copy
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

__all__ = [
    "OUTSIDE_CONTACT",
    "ContactEstimateRun",
    "ContactEstimator",
    "FilteredDifference",
    "KelvinVoigtContactEstimator",
    "filtered_difference",
    "rmse_percent",
]

OUTSIDE_CONTACT = ("hold", "reset")
_IMMUTABLE = frozenset({float, int, bool, str, type(None)})


_PLAIN = {}


def _is_plain(kind):
    """Whether instances of ``kind`` deep-copy as "new object, copied ``__dict__``"."""
    plain = _PLAIN.get(kind)
    if plain is None:
        plain = (
            not hasattr(kind, "__deepcopy__")
            and not any("__slots__" in c.__dict__ for c in kind.__mro__[:-1])
            and kind.__reduce_ex__ is object.__reduce_ex__
            and kind.__reduce__ is object.__reduce__
            and getattr(kind, "__getstate__", object.__getstate__)
            is object.__getstate__
            and not hasattr(kind, "__setstate__")
            and kind.__new__ is object.__new__
        )
        _PLAIN[kind] = plain
    return plain


def _fast_deepcopy(value, memo):
    """``copy.deepcopy`` with fast paths for the types estimators are made of.

    Immutable scalars are shared; arrays, lists, dicts, tuples and plain
    Python objects (no custom copy or pickle protocol, no ``__slots__``) are
    copied recursively, keeping aliasing through ``memo``; anything else goes
    to ``copy.deepcopy``.
    """
    kind = type(value)
    if kind in _IMMUTABLE:
        return value
    key = id(value)
    if key in memo:
        return memo[key]
    if kind is np.ndarray:
        new = value.copy()
    elif kind is tuple:
        new = tuple(_fast_deepcopy(item, memo) for item in value)
    elif kind is list:
        new = []
        memo[key] = new
        new.extend(_fast_deepcopy(item, memo) for item in value)
    elif kind is dict:
        new = {}
        memo[key] = new
        for k, item in value.items():
            new[_fast_deepcopy(k, memo)] = _fast_deepcopy(item, memo)
    elif hasattr(value, "__dict__") and _is_plain(kind):
        return _fast_deepcopy_object(value, memo)
    else:
        return copy.deepcopy(value, memo)
    memo[key] = new
    return new


def _fast_deepcopy_object(value, memo):
    new = object.__new__(type(value))
    memo[id(value)] = new
    new.__dict__.update({k: _fast_deepcopy(v, memo) for k, v in value.__dict__.items()})
    return new


def _check_nonnegative(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a real number ({unit}); got {value!r}"
        ) from None
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0 ({unit}); got {value!r}")
    return v


def _check_finite_sample(x, v, force):
    values = []
    for name, value in (("x", x), ("v", v), ("F", force)):
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a real number; got {value!r}") from None
        if not math.isfinite(f):
            raise ValueError(f"{name} must be finite; got {value!r}")
        values.append(f)
    return values


def _exp(value):
    try:
        return math.exp(value)
    except OverflowError:
        return math.inf


def _pow(base, exponent):
    try:
        return base**exponent
    except OverflowError:
        return math.inf


@dataclass
class ContactEstimateRun:
    """Per-sample record of :meth:`ContactEstimator.run`.

    Attributes
    ----------
    params : numpy.ndarray
        Shape ``(N, n_params)``: the physical parameters after sample ``k``
        (``ContactEstimator.param_names`` gives the columns and their units).
    prediction_error : numpy.ndarray
        Shape ``(N,)`` (N): the a-priori force prediction error
        ``F_k − F̂(x_k, ẋ_k; p_{k−1})``, made with the parameters *before*
        the update with sample ``k``.
    valid : numpy.ndarray
        Shape ``(N,)``, bool: the model's validity flag after sample ``k``
        (see each estimator's ``valid``); always False outside contact.
    in_contact : numpy.ndarray
        Shape ``(N,)``, bool: sample ``k`` passed the contact gate and
        updated the estimate.
    """

    params: np.ndarray
    prediction_error: np.ndarray
    valid: np.ndarray
    in_contact: np.ndarray

    @property
    def valid_ratio(self):
        """Fraction of in-contact samples flagged valid (in [0, 1]; NaN if none)."""
        n = int(np.count_nonzero(self.in_contact))
        if n == 0:
            return math.nan
        return int(np.count_nonzero(self.valid & self.in_contact)) / n


class ContactEstimator:
    """Base of the online contact-model estimators: gate, errors, hold/reset, batch run.

    Subclasses implement the model (its regression and its force law). The
    public interface, common to
    :class:`KelvinVoigtContactEstimator`,
    :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleySingleStage`
    and :class:`~teleop_drake.estimation.hunt_crossley.HuntCrossleyDoubleStage`,
    is :meth:`step`, :meth:`run`, :meth:`reset`, :meth:`predict_force` and the
    properties :attr:`params`, :attr:`valid`, :attr:`in_contact` and
    :attr:`last_prediction_error`. Instances are deep-copyable, which is how
    :class:`~teleop_drake.systems.estimators.OnlineEstimator` keeps
    independent copies per Drake context.

    Parameters
    ----------
    min_penetration : float
        Contact gate on the penetration (m), ≥ 0: a sample updates the
        estimate only if ``x > min_penetration``.
    force_threshold : float
        Contact gate on the force (N), ≥ 0: a sample updates the estimate
        only if ``F > force_threshold`` (§7.6.5: "a suitable force threshold
        ... below which the contact is considered to be lost").
    outside_contact : {"hold", "reset"}
        What a sample that fails the gate does. ``"hold"`` keeps the
        estimate (and the core's covariance and forgetting schedule) until
        contact resumes: the §7.6.5 "stopped ... and resumed" strategy.
        ``"reset"`` returns the estimator to its constructor initial values
        at the first such sample (§7.4.5: "at other times the stiffness and
        damping estimates are reset").

    Raises
    ------
    ValueError
        If a setting is out of range (the message names it).

    Notes
    -----
    One :meth:`step` with sample ``k`` does, in this order:

    1. check that ``x_k``, ``ẋ_k`` and ``F_k`` are finite (else ValueError);
    2. ``e_k = F_k − F̂(x_k, ẋ_k; p_{k−1})`` (:attr:`last_prediction_error`),
       with the parameters ``p_{k−1}`` entering the step;
    3. if ``x_k > min_penetration`` and ``F_k > force_threshold``: the
       model's update (``in_contact = True``) and its validity flag (never
       True unless every parameter is finite); otherwise
       ``in_contact = valid = False`` and, with ``"reset"``, the reset (once
       per loss of contact).
    """

    param_names = ()
    """Names of the physical parameters, in the order of :attr:`params`."""

    def __init__(
        self, *, min_penetration=0.0, force_threshold=0.0, outside_contact="hold"
    ):
        self._min_penetration = _check_nonnegative(
            "min_penetration", min_penetration, "m"
        )
        self._force_threshold = _check_nonnegative(
            "force_threshold", force_threshold, "N"
        )
        if outside_contact not in OUTSIDE_CONTACT:
            raise ValueError(
                f"outside_contact must be one of {OUTSIDE_CONTACT}; "
                f"got {outside_contact!r}"
            )
        self._outside_contact = outside_contact
        self._clear_flags()

    def __deepcopy__(self, memo):
        # OnlineEstimator copies the estimator once per sample: _fast_deepcopy
        # is the generic deepcopy's result at a fraction of its cost.
        return _fast_deepcopy_object(self, memo)

    def _clear_flags(self):
        self._valid = False
        self._in_contact = False
        self._error = math.nan
        self._moved = False

    # --- to implement in subclasses -------------------------------------
    def _update(self, x, v, force):
        """Advance the model with an in-contact sample."""
        raise NotImplementedError

    def _is_valid(self, x, v, force):
        """Validity flag after an in-contact update (default: True)."""
        return True

    def _reset_model(self):
        """Return the model to its constructor initial values."""
        raise NotImplementedError

    def _force(self, x, v):
        """Model force for ``x > 0`` (scalar floats)."""
        raise NotImplementedError

    def _params(self):
        """Current physical parameters as a tuple of floats."""
        raise NotImplementedError

    # --- public interface -----------------------------------------------
    @property
    def n_params(self):
        """Number of physical parameters (int)."""
        return len(self.param_names)

    @property
    def params(self):
        """Current physical parameters, shape ``(n_params,)`` (a new array)."""
        return np.array(self._params(), dtype=float)

    @property
    def valid(self):
        """Validity flag of the last step (bool); False outside contact."""
        return self._valid

    @property
    def in_contact(self):
        """Whether the last sample passed the contact gate and updated (bool)."""
        return self._in_contact

    @property
    def last_prediction_error(self):
        """A-priori force prediction error of the last step (N); NaN before any step."""
        return self._error

    @property
    def min_penetration(self):
        """Penetration gate (m)."""
        return self._min_penetration

    @property
    def force_threshold(self):
        """Force gate (N)."""
        return self._force_threshold

    @property
    def outside_contact(self):
        """``"hold"`` or ``"reset"``."""
        return self._outside_contact

    def predict_force(self, x, v):
        """Model force with the current parameters; 0 where ``x ≤ 0``.

        Parameters
        ----------
        x : float or array_like
            Penetration (m).
        v : float or array_like
            Penetration rate (m/s), broadcast with ``x``.

        Returns
        -------
        float or numpy.ndarray
            ``F̂`` (N), the force on the environment (thesis sign). A float
            for scalar inputs.
        """
        if np.ndim(x) == 0 and np.ndim(v) == 0:
            xf, vf = float(x), float(v)
            return self._force(xf, vf) if xf > 0 else 0.0
        xa, va = np.broadcast_arrays(np.asarray(x, float), np.asarray(v, float))
        out = np.zeros(xa.shape)
        for index in np.ndindex(xa.shape):
            if xa[index] > 0:
                out[index] = self._force(float(xa[index]), float(va[index]))
        return out

    def step(self, x, v, F):
        """Process one sample (see the class Notes for the order of operations).

        Parameters
        ----------
        x : float
            Penetration ``x_k`` (m).
        v : float
            Penetration rate ``ẋ_k`` (m/s).
        F : float
            Force on the environment ``F_k`` (N).

        Returns
        -------
        numpy.ndarray
            :attr:`params` after the step, shape ``(n_params,)``.

        Raises
        ------
        ValueError
            If an input is not finite.
        """
        self._advance(*_check_finite_sample(x, v, F))
        return self.params

    def _advance(self, x, v, force):
        """:meth:`step` on a checked sample (Python floats)."""
        self._start_step()
        self._error = force - (self._force(x, v) if x > 0 else 0.0)
        if x > self._min_penetration and force > self._force_threshold:
            self._update(x, v, force)
            self._in_contact = True
            self._moved = True
            self._valid = bool(self._is_valid(x, v, force)) and all(
                math.isfinite(p) for p in self._params()
            )
        else:
            self._in_contact = False
            self._valid = False
            if self._outside_contact == "reset" and self._moved:
                self._reset_model()
                self._moved = False

    def _start_step(self):
        """Clear what a subclass reports of the last step only (a hook of :meth:`step`)."""

    def reset(self):
        """Return to the constructor's initial values (model and flags)."""
        self._reset_model()
        self._clear_flags()

    def run(self, X, V, F):
        """Process a batch of samples with :meth:`step`, from the current state.

        The estimator is *not* reset first (call :meth:`reset` for a fresh
        run), so ``run`` on two halves equals ``run`` on the whole.

        Parameters
        ----------
        X : array_like
            Penetrations (m), shape ``(N,)``.
        V : array_like
            Penetration rates (m/s), shape ``(N,)``.
        F : array_like
            Forces on the environment (N), shape ``(N,)``.

        Returns
        -------
        ContactEstimateRun
            Per-sample parameters, prediction errors and flags.

        Raises
        ------
        ValueError
            If the arrays are not real, 1-D of one length, or a sample is not
            finite; all of it is checked before the first sample is used, so
            the estimator is unchanged when it raises.
        """
        arrays = []
        for name, a in zip(("X", "V", "F"), (X, V, F), strict=True):
            try:
                a = np.asarray(a, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a real array") from None
            if a.ndim != 1:
                raise ValueError(f"{name} must be 1-D; got shape {a.shape}")
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise ValueError(
                    f"{name} must be finite; {name}[{bad[0]}] = {float(a[bad[0]])!r}"
                    f" ({bad.size} non-finite sample{'s' if bad.size > 1 else ''})"
                )
            arrays.append(a)
        n = arrays[0].size
        if any(a.size != n for a in arrays):
            raise ValueError(
                f"X, V and F must have one length; got {[a.size for a in arrays]}"
            )
        params = np.empty((n, self.n_params))
        errors = np.empty(n)
        valid = np.zeros(n, dtype=bool)
        contact = np.zeros(n, dtype=bool)
        for k, (x, v, force) in enumerate(
            zip(*(a.tolist() for a in arrays), strict=True)
        ):
            self._advance(x, v, force)
            params[k] = self._params()
            errors[k] = self._error
            valid[k] = self._valid
            contact[k] = self._in_contact
        return ContactEstimateRun(params, errors, valid, contact)


def _check_core(core, n_params):
    for attr in ("step", "reset", "theta", "n_params"):
        if not hasattr(core, attr):
            raise ValueError(
                f"core must be a linear estimation core (EWRLS, SPRLS, BLS, BLMS, "
                f"BLMF) with `{attr}`; got {type(core).__name__}"
            )
    if core.n_params != n_params:
        raise ValueError(f"core must have n_params == {n_params}; got {core.n_params}")


class KelvinVoigtContactEstimator(ContactEstimator):
    """Online Kelvin–Voigt identification (7.16)–(7.17) with any linear core.

    The regression of (7.17) is ``y_k = F_k``, ``φ_k = [x_k, ẋ_k]``,
    ``θ = [K, B]``; the parameters are ``θ`` itself: stiffness ``K`` (N/m)
    and damping ``B`` (N·s/m). One class serves every core of §7.3–7.4
    (:class:`~teleop_drake.estimation.ewrls.EWRLS`,
    :class:`~teleop_drake.estimation.sprls.SPRLS`,
    :class:`~teleop_drake.estimation.bls.BLS`,
    :class:`~teleop_drake.estimation.blms.BLMS`,
    :class:`~teleop_drake.estimation.blmf.BLMF`); §7.6 uses EWRLS with the
    forgetting of the HC estimators for its KV comparison.

    Parameters
    ----------
    core : object
        A linear core with ``n_params == 2``; its ``initial_theta`` is
        ``[K0, B0]`` (Tables 7.5, 7.7, 7.9). A deep copy is kept, so the
        caller's object is never advanced.
    force_threshold : float
        Force gate (N), ≥ 0 (see :class:`ContactEstimator`). §7.4.5 runs the
        identification "only when the measured contact force is non-zero",
        which is the default 0.
    outside_contact : {"hold", "reset"}
        See :class:`ContactEstimator`. §7.4.5 resets the estimates outside
        contact (``"reset"`` with ``K0 = B0 = 0``).
    min_penetration : float
        Penetration gate (m), ≥ 0; (7.17) holds "∀ x_k > 0", the default 0.

    Raises
    ------
    ValueError
        If ``core`` is not a 2-parameter linear core, or a gate is out of range.

    Notes
    -----
    ``F̂(x, ẋ) = K x + B ẋ`` for ``x > 0`` and 0 otherwise, eq. (7.16) with
    the strict contact condition of
    :class:`~teleop_drake.systems.environments.KelvinVoigtEnvironment`.
    The model has no approximation condition, so :attr:`valid` equals
    :attr:`in_contact`.
    """

    param_names = ("stiffness", "damping")

    def __init__(
        self, core, force_threshold=0.0, outside_contact="hold", *, min_penetration=0.0
    ):
        super().__init__(
            min_penetration=min_penetration,
            force_threshold=force_threshold,
            outside_contact=outside_contact,
        )
        _check_core(core, 2)
        self._core = copy.deepcopy(core)
        self._theta = tuple(float(t) for t in self._core.theta)

    @property
    def core(self):
        """A deep copy of the linear core in its current state."""
        return copy.deepcopy(self._core)

    def _update(self, x, v, force):
        self._theta = tuple(self._core.step(np.array([x, v]), force).tolist())

    def _reset_model(self):
        self._core.reset()
        self._theta = tuple(float(t) for t in self._core.theta)

    def _force(self, x, v):
        stiffness, damping = self._theta
        return stiffness * x + damping * v

    def _params(self):
        return self._theta


def _smoothing_coefficient(time_step, cutoff):
    T = float(time_step)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"time_step must be finite and > 0 (s); got {time_step!r}")
    try:
        wc = float(cutoff)
    except (TypeError, ValueError):
        raise ValueError(
            f"cutoff must be a real number (rad/s); got {cutoff!r}"
        ) from None
    if not wc > 0 or math.isnan(wc):
        raise ValueError(
            f"cutoff must be > 0 (rad/s; inf for no filter); got {cutoff!r}"
        )
    return T, (0.0 if math.isinf(wc) else math.exp(-wc * T))


_FILTER_NOTES = """
    The difference equation, with ``α = exp(−ω_c T)`` (``α = 0`` for
    ``ω_c = ∞``), is

    .. math::

        d_k = \\frac{x_k - x_{k-1}}{T}, \\qquad
        v_k = (1 - \\alpha)\\, d_k + \\alpha\\, v_{k-1},

    i.e. ``V(z)/X(z) = (1 − α)(1 − z⁻¹) / (T (1 − α z⁻¹))``: the backward
    difference of (7.18) followed by the first-order low-pass ``L`` with
    unity DC gain and its pole at ``z = exp(−ω_c T)``, the exact image of
    the continuous pole ``s = −ω_c`` (pole matching, no added delay).
    The first sample starts at rest: ``x_{−1} := x_0`` and ``v_{−1} := 0``,
    so ``v_0 = 0``. The thesis gives neither the filter nor its cutoff.
"""


class FilteredDifference:
    __doc__ = (
        """Stateful (one-sample) filtered backward difference, eq. (7.18).

    Parameters
    ----------
    time_step : float
        Sample period ``T`` (s), > 0.
    cutoff : float
        Cutoff ``ω_c`` of the low-pass (rad/s), > 0; ``math.inf`` (the
        default) is the plain backward difference.

    Raises
    ------
    ValueError
        If ``time_step`` or ``cutoff`` is out of range.

    Notes
    -----
    Bit-identical to :func:`filtered_difference` on the same samples.
"""
        + _FILTER_NOTES
    )

    def __deepcopy__(self, memo):
        new = object.__new__(FilteredDifference)
        new.__dict__.update(self.__dict__)  # floats and None only
        return new

    def __init__(self, time_step, cutoff=math.inf):
        self._period, self._alpha = _smoothing_coefficient(time_step, cutoff)
        self._gain = 1.0 - self._alpha
        self.reset()

    @property
    def time_step(self):
        """``T`` (s)."""
        return self._period

    @property
    def alpha(self):
        """``α = exp(−ω_c T)`` (dimensionless)."""
        return self._alpha

    @property
    def value(self):
        """The last output ``v_k`` (m/s); 0 before the first sample."""
        return self._v

    def reset(self):
        """Forget the past: the next sample starts at rest."""
        self._x = None
        self._v = 0.0

    def step(self, x):
        """Take sample ``x_k`` and return ``v_k``.

        Parameters
        ----------
        x : float
            Position sample (m), finite.

        Returns
        -------
        float
            ``v_k`` (m/s).
        """
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"x must be finite; got {x!r}")
        previous = x if self._x is None else self._x
        d = (x - previous) / self._period
        self._v = self._gain * d + self._alpha * self._v
        self._x = x
        return self._v


def filtered_difference(x, time_step, cutoff=math.inf):
    """Velocity from sampled positions by a filtered backward difference, eq. (7.18).

    Parameters
    ----------
    x : array_like
        Positions ``x_0 … x_{N−1}`` (m), shape ``(N,)``, finite.
    time_step : float
        Sample period ``T`` (s), > 0.
    cutoff : float
        Cutoff ``ω_c`` of the first-order low-pass (rad/s), > 0;
        ``math.inf`` (default) is no filter.

    Returns
    -------
    numpy.ndarray
        ``v_0 … v_{N−1}`` (m/s), shape ``(N,)``.

    Raises
    ------
    ValueError
        If ``x`` is not 1-D and finite, or ``time_step`` / ``cutoff`` is out of
        range.

    Notes
    -----
    Bit-identical to :class:`FilteredDifference` stepped over ``x``.
    """
    T, alpha = _smoothing_coefficient(time_step, cutoff)
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D; got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x must be finite")
    d = np.zeros(x.size)
    d[1:] = (x[1:] - x[:-1]) / T
    if alpha == 0.0:
        return d
    return lfilter([1.0 - alpha], [1.0, -alpha], d)


filtered_difference.__doc__ += _FILTER_NOTES


def rmse_percent(force, predicted_force, time_step, in_contact=None, exclude_sec=0.2):
    """Relative RMS force prediction error in percent (RMSE%, §7.4.5 and §7.6).

    Parameters
    ----------
    force : array_like
        Measured force ``F_k`` (N), shape ``(N,)``.
    predicted_force : array_like
        Prediction ``F̂_k`` (N), shape ``(N,)``; for an online estimator the
        a-priori prediction, i.e. ``force − ContactEstimateRun.prediction_error``.
    time_step : float
        Sample period ``T`` (s), > 0.
    in_contact : array_like of bool or None
        Samples in contact, shape ``(N,)``; ``None`` means all.
    exclude_sec : float
        Excluded start of every contact episode (s), ≥ 0. The default 0.2 s
        is footnote 3 of §7.6.1 ("after 0.2 s of contact").

    Returns
    -------
    float
        ``100 · rms(F − F̂) / rms(F)`` over the kept samples (%).

    Raises
    ------
    ValueError
        If the shapes differ, no sample is kept, or ``rms(F)`` is 0 over
        the kept samples.

    Notes
    -----
    An episode is a maximal run of consecutive in-contact samples starting
    at ``k_0``; sample ``k`` of it is kept iff ``(k − k_0) T ≥ exclude_sec``,
    i.e. its first ``⌈exclude_sec / T⌉`` samples are dropped (200 at 1 kHz).
    With ``S`` the kept set,

    .. math::

        \\mathrm{RMSE\\%} = 100\\,\\sqrt{\\frac{\\sum_{k\\in S}(F_k-\\hat F_k)^2}
        {\\sum_{k\\in S}F_k^2}}.

    The thesis does not print its normalisation; normalising by the RMS of
    the measured force is this project's reading of "percent relative
    root-mean-square-error". §7.4.5's Table 7.2 measures "from the
    beginning of the identification process": ``exclude_sec=0``.
    """
    f = np.asarray(force, dtype=float)
    fh = np.asarray(predicted_force, dtype=float)
    if f.ndim != 1 or f.shape != fh.shape:
        raise ValueError(
            "force and predicted_force must be 1-D of one shape; "
            f"got {f.shape}, {fh.shape}"
        )
    T = float(time_step)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"time_step must be finite and > 0 (s); got {time_step!r}")
    exclude = _check_nonnegative("exclude_sec", exclude_sec, "s")
    contact = (
        np.ones(f.size, bool) if in_contact is None else np.asarray(in_contact, bool)
    )
    if contact.shape != f.shape:
        raise ValueError(f"in_contact must have shape {f.shape}; got {contact.shape}")
    n_skip = math.ceil(exclude / T - 1e-9)
    keep = np.zeros(f.size, bool)
    run = 0
    for k in range(f.size):
        run = run + 1 if contact[k] else 0
        keep[k] = run > n_skip
    if not keep.any():
        raise ValueError("no sample is kept (no contact longer than exclude_sec)")
    denominator = float(np.sum(f[keep] ** 2))
    if denominator == 0.0:
        raise ValueError("rms(force) is 0 over the kept samples")
    return 100.0 * math.sqrt(float(np.sum((f[keep] - fh[keep]) ** 2)) / denominator)
