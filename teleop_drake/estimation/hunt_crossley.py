"""Online Hunt–Crossley identification: single (7.31)–(7.37), double (7.27)–(7.28).

The Hunt–Crossley (HC) contact model, eq. (7.26), for penetration ``x > 0``:

.. math::

    F = K_c x^n + B_c x^n \\dot x = K_c x^n (1 + (B_c/K_c)\\,\\dot x).

* :class:`HuntCrossleySingleStage` (the thesis's method, §7.5.4): taking
  ``ln`` and ``ln(1 + a) ≈ a`` for ``|a| = |B_c ẋ / K_c| ≪ 1`` (7.32)–(7.34)
  gives the linear regression (7.36)–(7.37)

  .. math::

      y_k = \\ln F_k, \\quad \\varphi_k = [1,\\ \\dot x_k,\\ \\ln x_k]^T, \\quad
      \\theta = [\\ln K_c,\\ B_c/K_c,\\ n]^T,

  identified by one EWRLS (7.38) or SPRLS (§7.6.5) core, with
  ``K̂c = e^{θ1}``, ``B̂c = e^{θ1} θ2``, ``n̂ = θ3``.
* :class:`HuntCrossleyDoubleStage` (Diolaiti et al. [42], §7.5.3): two RLS
  estimators fed by each other's estimates.

Both are :class:`~teleop_drake.estimation.contact.ContactEstimator`\\ s:
``step(x, ẋ, F)`` returns ``[Kc (N/mⁿ), Bc (N·s/m^(n+1)), n (–)]``.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §7.5–7.6. N. Diolaiti,
C. Melchiorri, S. Stramigioli, "Contact impedance estimation for robotic
systems", IEEE Trans. Robotics 21(5), 2005 (thesis ref. [42]).
"""

import copy
import math

import numpy as np

from teleop_drake.estimation.contact import ContactEstimator, _exp, _pow
from teleop_drake.estimation.ewrls import EWRLS, ExponentialForgetting
from teleop_drake.estimation.sprls import SPRLS

__all__ = [
    "ESTIMATORS",
    "HuntCrossleyDoubleStage",
    "HuntCrossleySingleStage",
    "log_linearisation_residual",
    "thesis_forgetting_factor",
]

ESTIMATORS = ("ewrls", "sprls")
_LOG_TOLERANCE = 1e-6  # |ln x| below which Γ2 has no information (x ≈ 1 m)


def thesis_forgetting_factor(time_step):
    """The forgetting schedule of §7.6.1, ``λ = 1 − 0.01 exp(−5 (t − 2))``.

    Parameters
    ----------
    time_step : float
        Sample period ``T`` (s), > 0: the schedule's time base.

    Returns
    -------
    ExponentialForgetting
        ``ExponentialForgetting(initial=0.99, rate=5.0, time_step=time_step)``:
        ``λ_k = 1 − 0.01 exp(−5 k T)``, ``k`` counting the core's updates.

    Notes
    -----
    The thesis starts the identification at contact, ``t = 2 s``. The cores
    count their own updates, so ``k T`` is the time *in contact* since the
    start (or the last reset), which is ``t − 2`` for the §7.6 experiments
    where the probe never leaves the material.
    """
    return ExponentialForgetting(0.99, 5.0, time_step)


def log_linearisation_residual(velocity, stiffness, damping):
    """The exact residual of the log-linearisation (7.34): ``ln(1 + a) − a``.

    Parameters
    ----------
    velocity : float or array_like
        ``ẋ`` (m/s).
    stiffness : float
        ``Kc`` (N/mⁿ), > 0.
    damping : float
        ``Bc`` (N·s/m^(n+1)).

    Returns
    -------
    numpy.ndarray or float
        ``r = ln(1 + a) − a`` with ``a = Bc ẋ / Kc``; ``r = −a²/2 + a³/3 − …``,
        so ``|r| ≤ 0.0054`` when ``|a| ≤ 0.1`` (the "0.005" of (7.35)).
        NaN where ``a ≤ −1`` (the HC force is not positive there).

    Notes
    -----
    For noiseless HC data, ``ln F_k = φ_kᵀ θ + r_k`` exactly, so a least
    squares fit has the bias ``(ΦᵀΦ)⁻¹ Φᵀ r``: second order in
    ``Bc ẋ / Kc``.
    """
    if not float(stiffness) > 0:
        raise ValueError(f"stiffness must be > 0 (N/m^n); got {stiffness!r}")
    a = float(damping) / float(stiffness) * np.asarray(velocity, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(a > -1, np.log1p(a) - a, np.nan)
    return float(r) if r.ndim == 0 else r


def _finite(name, value, unit, *, positive=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a real number ({unit}); got {value!r}"
        ) from None
    if not math.isfinite(v) or (positive and not v > 0):
        rng = "finite and > 0" if positive else "finite"
        raise ValueError(f"{name} must be {rng} ({unit}); got {value!r}")
    return v


def _covariance(name, value, n):
    P = np.asarray(value, dtype=float)
    if P.ndim == 0:
        if not (math.isfinite(float(P)) and float(P) > 0):
            raise ValueError(
                f"{name} must be > 0 (a scalar p0 for p0·I) or an SPD matrix; "
                f"got {value!r}"
            )
        return float(P) * np.eye(n)
    if P.shape != (n, n) or not np.all(np.isfinite(P)) or not np.allclose(P, P.T):
        raise ValueError(
            f"{name} must be a scalar > 0 or a symmetric ({n}, {n}) matrix; "
            f"got shape {P.shape}"
        )
    if np.min(np.linalg.eigvalsh(P)) <= 0:
        raise ValueError(f"{name} must be positive definite")
    return P.copy()


class HuntCrossleySingleStage(ContactEstimator):
    """Single-stage online Hunt–Crossley identification, eqs. (7.31)–(7.37).

    Parameters
    ----------
    initial_stiffness : float
        ``Kc0`` (N/mⁿ), finite and > 0: ``θ1 = ln Kc0``. The thesis uses
        0.1 where it means 0 (Table 7.5, footnote 2).
    initial_damping : float
        ``Bc0`` (N·s/m^(n+1)), finite: ``θ2 = Bc0 / Kc0``.
    initial_exponent : float
        ``n0`` (–), finite: ``θ3 = n0``.
    estimator : {"ewrls", "sprls"}
        The linear core: :class:`~teleop_drake.estimation.ewrls.EWRLS`
        (7.38), or :class:`~teleop_drake.estimation.sprls.SPRLS`, the SP
        variant of §7.6.5.
    forgetting_factor : float or ExponentialForgetting
        ``λ`` in (0, 1], or a schedule; §7.6 uses
        :func:`thesis_forgetting_factor`. The default 1 is plain RLS. A deep
        copy is given to the core.
    initial_covariance : float or array_like
        ``P0``: a scalar ``p0 > 0`` for ``p0 I₃`` or an SPD ``(3, 3)`` matrix
        (units of ``θ``²). The thesis reports that norms above 10 converge
        alike (§7.6.1) but gives no value; the default 100 is ours.
    beta : float
        SPRLS perturbation gain ``β`` (used with ``estimator="sprls"``);
        §7.6.5 uses 0.05.
    gamma : float
        SPRLS error gain ``γ`` (used with ``estimator="sprls"``); §7.6.5
        uses 2.5. The error it squares is the core's own a-priori residual,
        here in the log domain: ``e = ln F_k − φ_kᵀ θ_{k−1}``.
    reset_forgetting_on_perturbation : bool
        SPRLS only: restart the forgetting schedule at ``λ0`` whenever the
        perturbation fires, as §7.6.5 does ("reset to its initial λ0 = 0.99,
        whenever NINT(γ e²) > 0").
    min_penetration : float
        Penetration gate (m), ≥ 0. §7.5.4 asks for "a reasonable minimum
        penetration" so that ``|ε / (Kc xⁿ)|`` stays small; ``x > 0`` is
        always required (``ln x``).
    force_threshold : float
        Force gate (N), ≥ 0; ``F > 0`` is always required (``ln F``).
    outside_contact : {"hold", "reset"}
        See :class:`~teleop_drake.estimation.contact.ContactEstimator`.
    validity_threshold : float
        The threshold of (7.35), > 0; 0.1 in the thesis.

    Raises
    ------
    ValueError
        If a setting is out of range (the message names it).

    Notes
    -----
    **Update.** With ``x_k > min_penetration`` and ``F_k > force_threshold``
    the core steps with ``φ_k = [1, ẋ_k, ln x_k]`` and ``y_k = ln F_k``;
    then ``K̂c = e^{θ1}``, ``B̂c = e^{θ1} θ2``, ``n̂ = θ3`` (below (7.38)).
    (7.38) prints the innovation as ``F_{k+1} − φᵀθ_k``; it is
    ``y_{k+1} − φᵀθ_k = ln F_{k+1} − φᵀθ_k`` here, as (7.36) requires.

    **Force prediction.** ``F̂ = xⁿ̂ (K̂c + B̂c ẋ)``, the HC law (7.26) with
    the estimates, not ``exp(φᵀθ)``.

    **Validity (7.35).** ``‖ẋ‖∞ < 0.1 Kc/Bc`` is evaluated online with the
    estimates, as in figs. 7.17, 7.23 and 7.26: after an in-contact update,

    .. math::

        \\text{valid}_k = |\\hat\\theta_{2,k}\\, \\dot x_k| =
        |\\hat B_c \\dot x_k / \\hat K_c| < 0.1 .

    Written with ``θ2 = B̂c/K̂c`` it needs no division and keeps the meaning
    of (7.33), ``|Bc ẋ / Kc| ≪ 1``, for ``B̂c ≤ 0`` too (``θ2 = 0`` is
    always valid; a printed ``ẋ < 0.1 Kc/Bc`` would flip for ``Bc < 0``).
    ``K̂c = e^{θ1} > 0`` always. The flag is per sample; the thesis's
    ``‖·‖∞`` over a run is ``all(valid)`` over the in-contact samples, and
    :attr:`ContactEstimateRun.valid_ratio
    <teleop_drake.estimation.contact.ContactEstimateRun.valid_ratio>` is the
    fraction that holds.

    **Bias.** On noiseless HC data the regression residual is
    :func:`log_linearisation_residual`, ``−a²/2 + O(a³)`` with
    ``a = Bc ẋ/Kc``; it is exactly 0 if ``Bc = 0`` or if the data obey
    ``F = Kc xⁿ exp((Bc/Kc) ẋ)``.
    """

    param_names = ("stiffness", "damping", "exponent")

    def __init__(
        self,
        initial_stiffness,
        initial_damping,
        initial_exponent,
        *,
        estimator="ewrls",
        forgetting_factor=1.0,
        initial_covariance=100.0,
        beta=0.05,
        gamma=2.5,
        reset_forgetting_on_perturbation=False,
        min_penetration=0.0,
        force_threshold=0.0,
        outside_contact="hold",
        validity_threshold=0.1,
    ):
        super().__init__(
            min_penetration=min_penetration,
            force_threshold=force_threshold,
            outside_contact=outside_contact,
        )
        kc0 = _finite("initial_stiffness", initial_stiffness, "N/m^n", positive=True)
        bc0 = _finite("initial_damping", initial_damping, "N·s/m^(n+1)")
        n0 = _finite("initial_exponent", initial_exponent, "-")
        self._threshold = _finite(
            "validity_threshold", validity_threshold, "-", positive=True
        )
        if estimator not in ESTIMATORS:
            raise ValueError(
                f"estimator must be one of {ESTIMATORS}; got {estimator!r}"
            )
        self._estimator = estimator
        theta0 = np.array([math.log(kc0), bc0 / kc0, n0])
        P0 = _covariance("initial_covariance", initial_covariance, 3)
        ff = copy.deepcopy(forgetting_factor)
        if estimator == "ewrls":
            self._core = EWRLS(3, ff, P0, theta0)
        else:
            self._core = SPRLS(
                3,
                ff,
                P0,
                theta0,
                beta,
                gamma,
                reset_forgetting_on_perturbation=reset_forgetting_on_perturbation,
            )
        self._log_error = math.nan
        self._set_theta(self._core.theta)

    def _set_theta(self, theta):
        t1, t2, t3 = np.asarray(theta, dtype=float).tolist()
        self._theta = (t1, t2, t3)
        kc = _exp(t1)
        self._p = (kc, kc * t2, t3)

    @property
    def estimator(self):
        """``"ewrls"`` or ``"sprls"``."""
        return self._estimator

    @property
    def theta(self):
        """The regression vector ``[ln Kc, Bc/Kc, n]``, shape ``(3,)``."""
        return np.array(self._theta)

    @property
    def core(self):
        """A deep copy of the linear core in its current state."""
        return copy.deepcopy(self._core)

    @property
    def validity_threshold(self):
        """The threshold of (7.35) (–)."""
        return self._threshold

    @property
    def last_log_error(self):
        """Log-domain a-priori residual ``ln F_k − φ_kᵀθ_{k−1}`` of the last update.

        NaN if the last step made no update.
        """
        return self._log_error

    def _update(self, x, v, force):
        theta = self._core.step(np.array([1.0, v, math.log(x)]), math.log(force))
        self._log_error = float(self._core.last_error)
        self._set_theta(theta)

    def _is_valid(self, x, v, force):
        return abs(self._theta[1] * v) < self._threshold

    def _reset_model(self):
        self._core.reset()
        self._set_theta(self._core.theta)

    def reset(self):
        """Return to the constructor's initial values (core, flags, log error)."""
        super().reset()
        self._log_error = math.nan

    def _start_step(self):
        self._log_error = math.nan

    def _force(self, x, v):
        stiffness, damping, exponent = self._p
        return _pow(x, exponent) * (stiffness + damping * v)

    def _params(self):
        return self._p


class HuntCrossleyDoubleStage(ContactEstimator):
    """Double-stage online HC identification (Diolaiti et al.), eqs. (7.27)–(7.28).

    Parameters
    ----------
    initial_stiffness : float
        ``Kc0`` (N/mⁿ), finite.
    initial_damping : float
        ``Bc0`` (N·s/m^(n+1)), finite.
    initial_exponent : float
        ``n0`` (–), finite.
    forgetting_factor : float or ExponentialForgetting
        ``λ`` of Γ1 (the ``[Kc, Bc]`` stage); default 1 (RLS), as the single
        stage. A deep copy is given to the core.
    initial_covariance : float or array_like
        ``P0`` of Γ1: scalar ``p0 > 0`` (``p0 I₂``) or SPD ``(2, 2)``;
        default 100, as the single stage.
    exponent_forgetting_factor : float, ExponentialForgetting or None
        ``λ`` of Γ2 (the ``n`` stage); ``None`` (default) is a deep copy of
        ``forgetting_factor``.
    exponent_initial_covariance : float
        ``P0`` of Γ2 (scalar > 0); default 100, as the single stage.
    min_penetration : float
        Penetration gate (m), ≥ 0.
    force_threshold : float
        Force gate (N), ≥ 0; ``F > 0`` is always required (``ln F``).
    outside_contact : {"hold", "reset"}
        See :class:`~teleop_drake.estimation.contact.ContactEstimator`;
        ``"reset"`` resets both stages.

    Raises
    ------
    ValueError
        If a setting is out of range (the message names it).

    Notes
    -----
    Both stages are :class:`~teleop_drake.estimation.ewrls.EWRLS` cores.
    With ``(K̂c, B̂c, n̂)_{k−1}`` entering an in-contact sample ``k``:

    1. **Γ1** (7.27), using ``n̂_{k−1}``: ``φ = [xⁿ̂, xⁿ̂ ẋ]``, ``y = F``,
       ``θ = [Kc, Bc]`` → ``(K̂c, B̂c)_k``;
    2. **Γ2** (7.28), using the *new* ``(K̂c, B̂c)_k``: ``φ = ln x``,
       ``y = ln(F / (K̂c + B̂c ẋ))``, ``θ = n`` → ``n̂_k``.

    The stages therefore run in sequence (Gauss–Seidel) within a sample,
    Γ1 first. Γ2 is skipped, and ``n̂`` held, when ``K̂c + B̂c ẋ ≤ 0`` (the
    logarithm is undefined) or ``|ln x| < 1e-6`` (``x ≈ 1 m``: no
    information, and a skipped update avoids covariance wind-up under
    forgetting); :attr:`exponent_updated` reports it. The method has no
    online validity test (its conditions (7.29)–(7.30) need the unknown
    true parameters), so :attr:`valid` equals :attr:`in_contact`.
    ``F̂ = xⁿ̂ (K̂c + B̂c ẋ)``.
    """

    param_names = ("stiffness", "damping", "exponent")

    def __init__(
        self,
        initial_stiffness,
        initial_damping,
        initial_exponent,
        *,
        forgetting_factor=1.0,
        initial_covariance=100.0,
        exponent_forgetting_factor=None,
        exponent_initial_covariance=100.0,
        min_penetration=0.0,
        force_threshold=0.0,
        outside_contact="hold",
    ):
        super().__init__(
            min_penetration=min_penetration,
            force_threshold=force_threshold,
            outside_contact=outside_contact,
        )
        kc0 = _finite("initial_stiffness", initial_stiffness, "N/m^n")
        bc0 = _finite("initial_damping", initial_damping, "N·s/m^(n+1)")
        n0 = _finite("initial_exponent", initial_exponent, "-")
        P1 = _covariance("initial_covariance", initial_covariance, 2)
        p2 = _finite(
            "exponent_initial_covariance",
            exponent_initial_covariance,
            "-",
            positive=True,
        )
        ff2 = (
            forgetting_factor
            if exponent_forgetting_factor is None
            else exponent_forgetting_factor
        )
        self._stage1 = EWRLS(
            2, copy.deepcopy(forgetting_factor), P1, np.array([kc0, bc0])
        )
        self._stage2 = EWRLS(1, copy.deepcopy(ff2), np.array([[p2]]), np.array([n0]))
        self._exponent_updated = False
        self._sync()

    def _sync(self):
        kc, bc = (float(t) for t in self._stage1.theta)
        self._p = (kc, bc, float(self._stage2.theta[0]))

    @property
    def exponent_updated(self):
        """Whether Γ2 updated ``n̂`` in the last step (bool)."""
        return self._exponent_updated

    @property
    def stiffness_stage(self):
        """A deep copy of the Γ1 core (``θ = [Kc, Bc]``)."""
        return copy.deepcopy(self._stage1)

    @property
    def exponent_stage(self):
        """A deep copy of the Γ2 core (``θ = [n]``)."""
        return copy.deepcopy(self._stage2)

    def _start_step(self):
        self._exponent_updated = False

    def _update(self, x, v, force):
        exponent = self._p[2]
        xn = _pow(x, exponent)
        kc, bc = self._stage1.step(np.array([xn, xn * v]), force).tolist()
        denominator = kc + bc * v
        log_x = math.log(x)
        if denominator > 0 and abs(log_x) >= _LOG_TOLERANCE:
            exponent = float(
                self._stage2.step(np.array([log_x]), math.log(force / denominator))[0]
            )
            self._exponent_updated = True
        self._p = (kc, bc, exponent)

    def _reset_model(self):
        self._stage1.reset()
        self._stage2.reset()
        self._sync()

    def reset(self):
        """Return both stages to the constructor's initial values."""
        super().reset()
        self._exponent_updated = False

    def _force(self, x, v):
        stiffness, damping, exponent = self._p
        return _pow(x, exponent) * (stiffness + damping * v)

    def _params(self):
        return self._p
