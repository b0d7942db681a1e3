"""The closed forms printed in thesis §6.3, checked against the general condition.

Each ``eq_6_*`` function evaluates a frequency-dependent minimum device
damping exactly as printed (eqs. (6.5)–(6.22)); the ``*_corrected`` forms
are the simplifications the general condition
(:func:`~teleop_drake.haptics.bounds.general_condition`) actually gives
(the module docstring of :mod:`teleop_drake.haptics.bounds` tabulates the
eight cases; the notes of ``experiments/ch6_haptic_rendering.py`` say where
the printed forms go wrong). :data:`PRINTED_FORMS`
lists them, :func:`closed_form_checks` compares them over
:data:`THESIS_CHECK_PARAMETERS`, and :data:`FIGURES` /
:func:`figure_surfaces` give the surfaces of figs. 6.2, 6.3, 6.5 and 6.6.
Plain numpy.
"""

from dataclasses import dataclass, field

import numpy as np

from teleop_drake.haptics._checks import (
    check_nonnegative,
    check_omega,
    check_period,
    check_scalar_wall,
    sample_angle,
)
from teleop_drake.haptics.bounds import (
    minimum_device_damping,
    worst_case_device_damping,
)

__all__ = [
    "FIGURES",
    "PRINTED_FORMS",
    "THESIS_CHECK_PARAMETERS",
    "ClosedFormCheck",
    "FigureSpec",
    "FigureSurfaces",
    "PrintedForm",
    "closed_form_checks",
    "eq_6_5",
    "eq_6_6",
    "eq_6_7",
    "eq_6_10",
    "eq_6_10_corrected",
    "eq_6_12",
    "eq_6_12_corrected",
    "eq_6_15",
    "eq_6_17",
    "eq_6_17_corrected",
    "eq_6_20",
    "eq_6_22",
    "eq_6_22_corrected",
    "figure_surfaces",
]


def _printed_args(omega, stiffness, damping, time_step):
    t = check_period(time_step)
    w = check_omega(omega, t)
    k = check_nonnegative("stiffness", stiffness, "N/m")
    b = check_nonnegative("damping", damping, "N·s/m")
    return sample_angle(w, t), k, b, t


def _sinc2_half(theta):
    return np.sinc(theta / (2 * np.pi)) ** 2  # [sin(θ/2)/(θ/2)]²


def eq_6_5(omega, stiffness, damping, time_step):
    """Printed (6.5): position, BD, accurate, ``b > KT/2 − B cos ωT``. Correct.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``; broadcast with the rest.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return 0.5 * k * t - b * np.cos(th)


def eq_6_6(omega, stiffness, damping, time_step):
    """Printed (6.6): worst case of (6.5), ``b > KT/2 + B``. Correct (sup at ω = π/T).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]`` (the bound is constant;
        ``omega`` only sets the output shape).
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``KT/2 + B`` in N·s/m, broadcast shape.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return 0.5 * k * t + b + 0.0 * th


def eq_6_7(omega, stiffness, damping, time_step):
    """Printed (6.7): position, Tustin, accurate, ``b > KT/2 − B``. Correct.

    The intermediate ``B sin²(ωT)/(1 − cos²(ωT))`` equals ``B`` identically
    (0/0 at ωT = π, limit ``B``).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]`` (sets the output shape).
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        ``KT/2 − B`` in N·s/m, broadcast shape.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return 0.5 * k * t - b + 0.0 * th


def eq_6_10(omega, stiffness, damping, time_step):
    """Printed (6.10) as printed: ``[sin(ωT/2)/(ωT/2)]² KT/2 − B cos ωT``. Wrong.

    Claims to simplify (6.9) for the BD position wall. The factor belongs on the
    whole bracket, see :func:`eq_6_10_corrected`. The error is
    ``B cos ωT (1 − sinc²)``, up to ``B(1 − 4/π²)`` at ω = π/T.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m as printed.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return _sinc2_half(th) * 0.5 * k * t - b * np.cos(th)


def eq_6_10_corrected(omega, stiffness, damping, time_step):
    """Corrected (6.10): ``[sin(ωT/2)/(ωT/2)]² (KT/2 − B cos ωT)``, equal to (6.9).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.

    Notes
    -----
    ``Re{(1 − e^{−jθ})(K + B(1 − e^{−jθ})/T)} = (1 − cos θ)(K − 2B cos θ/T)``.
    Dividing by ``Tω² = θ²/T`` and using ``1 − cos θ = 2 sin²(θ/2)`` gives
    the form above.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return _sinc2_half(th) * (0.5 * k * t - b * np.cos(th))


def eq_6_12(omega, stiffness, damping, time_step):
    """Printed (6.12) as printed: ``[sin(ωT/2)/(ωT/2)]² KT/2 − B``. Wrong.

    Claims to simplify (6.9)/(6.11) for the Tustin position wall. The factor belongs
    on ``KT/2 − B``, see :func:`eq_6_12_corrected`. The printed form is lower
    by ``B(1 − sinc²)``, up to ``B(1 − 4/π²)`` at ω = π/T, so it is unsafe.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m as printed.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return _sinc2_half(th) * 0.5 * k * t - b


def eq_6_12_corrected(omega, stiffness, damping, time_step):
    """Corrected (6.12): ``[sin(ωT/2)/(ωT/2)]² (KT/2 − B)``, equal to (6.9).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.

    Notes
    -----
    ``Re{(1 − e^{−jθ}) j tan(θ/2)} = −(1 − cos θ)``, so
    ``Re{(1 − e^{−jθ}) H_T} = (1 − cos θ)(K − 2B/T)``.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return _sinc2_half(th) * (0.5 * k * t - b)


def eq_6_15(omega, stiffness, damping, time_step):
    """Printed (6.15): velocity, BD, accurate, ``b > −B cos²(ωT/2)``. Correct.

    It does not depend on ``K``. Its supremum is 0 at ω = π/T, so any
    ``b > 0`` is stable.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0); only sets the output shape.
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.
    """
    th, k, b, _ = _printed_args(omega, stiffness, damping, time_step)
    return -b * np.cos(th / 2) ** 2 + 0.0 * k


def eq_6_17(omega, stiffness, damping, time_step):
    """Printed (6.17) as printed: ``cos²(ωT/2) KT/2 − B``. Wrong.

    Claims to simplify (6.13)/(6.16) for the Tustin velocity wall. The factor
    belongs on ``KT/2 − B``, see :func:`eq_6_17_corrected`. The printed form
    is lower by ``B sin²(ωT/2)``, up to ``B`` at ω = π/T, so it is unsafe.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m as printed.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return np.cos(th / 2) ** 2 * 0.5 * k * t - b


def eq_6_17_corrected(omega, stiffness, damping, time_step):
    """Corrected (6.17): ``cos²(ωT/2) (KT/2 − B)``, equal to (6.13).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.

    Notes
    -----
    ``Hv_T(e^{jθ}) = −j (KT/2) cot(θ/2) + B``, so
    ``Re{j(1 − e^{−jθ}) Hv_T} = sin θ (KT/2 − B)``. Multiplying by
    ``½cot(θ/2)`` gives ``cos²(θ/2)(KT/2 − B)``. This is also the form the
    thesis's §6.4 difference ``(6.15) − (6.17) = −(KT/2) cos²(ωT/2)`` needs.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return np.cos(th / 2) ** 2 * (0.5 * k * t - b)


def eq_6_20(omega, stiffness, damping, time_step):
    """Printed (6.20): velocity, BD, approximate, ``b > −B sin(ωT)/(ωT)``. Correct.

    It follows from ``Hv = KT/(1 − z⁻¹) + B``, not from the wall printed
    beside it.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0); only sets the output shape.
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.
    """
    th, k, b, _ = _printed_args(omega, stiffness, damping, time_step)
    return -b * np.sinc(th / np.pi) + 0.0 * k


def eq_6_22(omega, stiffness, damping, time_step):
    """Printed (6.22) as printed: ``sin(ωT)/(ωT) KT/2 − B``. Wrong.

    Claims to simplify (6.19)/(6.21) for the Tustin velocity wall. The factor
    belongs on ``KT/2 − B``, see :func:`eq_6_22_corrected`. The printed form
    is lower by ``B(1 − sin ωT/ωT)``, up to ``B`` at ω = π/T, so it is unsafe.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m as printed.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return np.sinc(th / np.pi) * 0.5 * k * t - b


def eq_6_22_corrected(omega, stiffness, damping, time_step):
    """Corrected (6.22): ``sin(ωT)/(ωT) (KT/2 − B)``, equal to (6.19).

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s, in ``(0, π/time_step]``.
    stiffness : float or array_like
        ``K`` in N/m (≥ 0).
    damping : float or array_like
        ``B`` in N·s/m (≥ 0).
    time_step : float
        ``T`` in s (> 0).

    Returns
    -------
    ndarray of float
        Required ``b`` in N·s/m.
    """
    th, k, b, t = _printed_args(omega, stiffness, damping, time_step)
    return np.sinc(th / np.pi) * (0.5 * k * t - b)


@dataclass(frozen=True)
class PrintedForm:
    """A closed form printed in ch. 6 and the general condition it claims to simplify.

    Attributes
    ----------
    equation : str
        Thesis equation number, e.g. ``"6.10"``.
    sampling, method, model : str
        The case: ``sampling`` in :data:`SAMPLINGS`, ``method`` in
        :data:`METHODS`, ``model`` in :data:`MODELS`.
    general : str
        The general condition it simplifies.
    printed : callable
        ``f(omega, stiffness, damping, time_step)`` as printed.
    corrected : callable or None
        The correct simplification when the printed form is wrong.
    correction : str
        What is wrong and the fix; empty when the printed form is right.
    """

    equation: str
    sampling: str
    method: str
    model: str
    general: str
    printed: object
    corrected: object = None
    correction: str = ""


_GROUPING = (
    "the factor multiplies KT/2 alone; the general condition gives it on the whole "
    "bracket"
)
PRINTED_FORMS = (
    PrintedForm("6.5", "position", "backward_difference", "accurate", "(6.4)", eq_6_5),
    PrintedForm("6.7", "position", "tustin", "accurate", "(6.4)", eq_6_7),
    PrintedForm(
        "6.10",
        "position",
        "backward_difference",
        "approximate",
        "(6.9)",
        eq_6_10,
        eq_6_10_corrected,
        f"{_GROUPING}: [sin(ωT/2)/(ωT/2)]² (KT/2 − B cos ωT)",
    ),
    PrintedForm(
        "6.12",
        "position",
        "tustin",
        "approximate",
        "(6.9)/(6.11)",
        eq_6_12,
        eq_6_12_corrected,
        f"{_GROUPING}: [sin(ωT/2)/(ωT/2)]² (KT/2 − B)",
    ),
    PrintedForm(
        "6.15", "velocity", "backward_difference", "accurate", "(6.13)/(6.14)", eq_6_15
    ),
    PrintedForm(
        "6.17",
        "velocity",
        "tustin",
        "accurate",
        "(6.13)/(6.16)",
        eq_6_17,
        eq_6_17_corrected,
        f"{_GROUPING}: cos²(ωT/2) (KT/2 − B)",
    ),
    PrintedForm(
        "6.20", "velocity", "backward_difference", "approximate", "(6.19)", eq_6_20
    ),
    PrintedForm(
        "6.22",
        "velocity",
        "tustin",
        "approximate",
        "(6.19)/(6.21)",
        eq_6_22,
        eq_6_22_corrected,
        f"{_GROUPING}: sin(ωT)/(ωT) (KT/2 − B)",
    ),
)
"""The eight printed frequency-dependent forms of §6.3, in thesis order."""

THESIS_CHECK_PARAMETERS = (
    (1.0e4, 20.0, 0.005),
    (1.0e4, 200.0, 0.005),
    (5.0e4, 20.0, 0.005),
    (5.0e4, 200.0, 0.005),
    (1.0e3, 2.0, 0.001),
)
"""``(K [N/m], B [N·s/m], T [s])`` sets for :func:`closed_form_checks`.

The first four span figs. 6.2–6.6 (T = 0.005 s; B = 20 and 200 N·s/m;
K up to 5·10⁴ N/m). The last one changes ``T`` to exercise the ``KT``
scaling.
"""


@dataclass(frozen=True)
class ClosedFormCheck:
    """A printed form compared with the general condition of its case.

    Attributes
    ----------
    equation : str
        Thesis equation number.
    case : tuple of str
        ``(sampling, method, model)``.
    max_deviation : float
        ``max |printed − general|`` in N·s/m over the grid and parameter sets.
    max_relative_deviation : float
        The same, divided by the scale ``KT/2 + B`` of each set.
    at_omega_t : float
        ``ωT`` (rad) where the largest relative deviation occurs.
    at_parameters : tuple of float
        ``(K, B, T)`` where it occurs.
    follows : bool
        Whether ``max_relative_deviation ≤ 1e-9``, i.e. the printed form is
        the general condition up to rounding.
    corrected_max_relative_deviation : float or None
        The same measure for the corrected form (``None`` if not needed).
    correction : str
        The recorded correction, empty when ``follows``.
    """

    equation: str
    case: tuple
    max_deviation: float
    max_relative_deviation: float
    at_omega_t: float
    at_parameters: tuple
    follows: bool
    corrected_max_relative_deviation: object
    correction: str


_FOLLOWS_TOLERANCE = 1e-9


def closed_form_checks(parameter_sets=None, *, n_grid=2048):
    r"""Compare each printed form of §6.3 with the general condition of its case.

    Parameters
    ----------
    parameter_sets : sequence of (float, float, float), optional
        ``(K [N/m], B [N·s/m], T [s])`` with ``KT/2 + B > 0``. Default
        :data:`THESIS_CHECK_PARAMETERS`.
    n_grid : int, optional
        Number of grid points ``ωT = π i / n_grid``, ``i = 1 … n_grid``
        (≥ 16), which covers (0, π] with ω = π/T included.

    Returns
    -------
    tuple of ClosedFormCheck
        One per entry of :data:`PRINTED_FORMS`, in thesis order.

    Notes
    -----
    The general condition is :func:`minimum_device_damping`: a complex
    evaluation of ``−Re{r H}`` with the alias sum in closed form. It is
    independent of the printed trigonometric simplifications. Deviations are
    relative to ``KT/2 + B``, the size of every term. The ``1e-9`` threshold
    leaves six orders of margin over the ~1e-15 rounding of a few
    trigonometric operations. The correct forms show about 1e-15, and the
    wrong ones at least about 1e-3 on the default sets.
    """
    sets = THESIS_CHECK_PARAMETERS if parameter_sets is None else tuple(parameter_sets)
    if len(sets) == 0:
        raise ValueError("parameter_sets must hold at least one (K, B, T) triple")
    if int(n_grid) != n_grid or n_grid < 16:
        raise ValueError(f"n_grid must be an integer ≥ 16; got {n_grid!r}")
    n_grid = int(n_grid)
    checked = []
    for entry in sets:
        if len(entry) != 3:
            raise ValueError(f"each parameter set must be (K, B, T); got {entry!r}")
        k, b, t = check_scalar_wall(*entry)
        scale = 0.5 * k * t + b
        if scale <= 0.0:
            raise ValueError(f"each parameter set needs KT/2 + B > 0; got {entry!r}")
        checked.append((k, b, t, scale))
    theta = np.pi * np.arange(1, n_grid + 1) / n_grid
    out = []
    for form in PRINTED_FORMS:
        worst_rel, worst_abs, worst_theta, worst_params = -1.0, 0.0, 0.0, None
        worst_corrected = 0.0
        for k, b, t, scale in checked:
            w = theta / t
            general = minimum_device_damping(
                w, k, b, t, form.sampling, form.method, form.model
            )
            dev = np.abs(form.printed(w, k, b, t) - general)
            i = int(np.argmax(dev))
            worst_abs = max(worst_abs, float(dev[i]))
            if dev[i] / scale > worst_rel:
                worst_rel, worst_theta, worst_params = (
                    float(dev[i] / scale),
                    theta[i],
                    (k, b, t),
                )
            if form.corrected is not None:
                cdev = np.max(np.abs(form.corrected(w, k, b, t) - general)) / scale
                worst_corrected = max(worst_corrected, float(cdev))
        out.append(
            ClosedFormCheck(
                equation=form.equation,
                case=(form.sampling, form.method, form.model),
                max_deviation=worst_abs,
                max_relative_deviation=worst_rel,
                at_omega_t=float(worst_theta),
                at_parameters=worst_params,
                follows=worst_rel <= _FOLLOWS_TOLERANCE,
                corrected_max_relative_deviation=(
                    worst_corrected if form.corrected is not None else None
                ),
                correction=form.correction,
            )
        )
    return tuple(out)


# ------------------------------------------------------------------ figures
@dataclass(frozen=True)
class FigureSpec:
    """Fixed parameters and the swept one of a ch. 6 surface figure.

    Attributes
    ----------
    figure : str
        ``"6.2a"`` … ``"6.6b"``.
    sampling : str
        Sampled signal.
    swept : str
        ``"stiffness"`` (K, N/m) or ``"damping"`` (B, N·s/m).
    swept_range : tuple of float
        Axis range of the swept parameter in the thesis figure.
    time_step : float
        ``T`` in s.
    fixed : float
        The other wall parameter (B in N·s/m, or K in N/m).
    curves : tuple of (str, str, str)
        ``(label, method, model)`` of each surface. The label
        ``"accurate_worst_case"`` is the frequency-independent (6.6).
    caption : str
        What the thesis plots.
    """

    figure: str
    sampling: str
    swept: str
    swept_range: tuple
    time_step: float
    fixed: float
    curves: tuple
    caption: str


_BD, _TU = "backward_difference", "tustin"
FIGURES = {
    "6.2a": FigureSpec(
        "6.2a",
        "position",
        "stiffness",
        (0.0, 5e4),
        0.005,
        20.0,
        (
            ("accurate_worst_case", _BD, "accurate"),
            ("accurate", _BD, "accurate"),
            ("approximate", _BD, "approximate"),
        ),
        "position, BD, B = 20 N·s/m: (6.6), (6.5), (6.10)",
    ),
    "6.2b": FigureSpec(
        "6.2b",
        "position",
        "stiffness",
        (0.0, 5e4),
        0.005,
        200.0,
        (
            ("accurate_worst_case", _BD, "accurate"),
            ("accurate", _BD, "accurate"),
            ("approximate", _BD, "approximate"),
        ),
        "position, BD, B = 200 N·s/m: (6.6), (6.5), (6.10)",
    ),
    "6.3a": FigureSpec(
        "6.3a",
        "position",
        "stiffness",
        (0.0, 5e4),
        0.005,
        20.0,
        (("accurate", _TU, "accurate"), ("approximate", _TU, "approximate")),
        "position, Tustin, B = 20 N·s/m: (6.7), (6.12)",
    ),
    "6.3b": FigureSpec(
        "6.3b",
        "position",
        "stiffness",
        (0.0, 5e4),
        0.005,
        200.0,
        (("accurate", _TU, "accurate"), ("approximate", _TU, "approximate")),
        "position, Tustin, B = 200 N·s/m: (6.7), (6.12)",
    ),
    "6.5a": FigureSpec(
        "6.5a",
        "velocity",
        "stiffness",
        (0.0, 5e4),
        0.005,
        20.0,
        (("accurate", _TU, "accurate"), ("approximate", _TU, "approximate")),
        "velocity, Tustin, B = 20 N·s/m: (6.17), (6.22)",
    ),
    "6.5b": FigureSpec(
        "6.5b",
        "velocity",
        "stiffness",
        (0.0, 5e4),
        0.005,
        200.0,
        (("accurate", _TU, "accurate"), ("approximate", _TU, "approximate")),
        "velocity, Tustin, B = 200 N·s/m: (6.17), (6.22)",
    ),
    "6.6a": FigureSpec(
        "6.6a",
        "position",
        "damping",
        (0.0, 200.0),
        0.005,
        1e4,
        (("backward_difference", _BD, "accurate"), ("tustin", _TU, "accurate")),
        "position, accurate, K = 1e4 N/m: (6.5), (6.7)",
    ),
    "6.6b": FigureSpec(
        "6.6b",
        "velocity",
        "damping",
        (0.0, 200.0),
        0.005,
        1e4,
        (("backward_difference", _BD, "accurate"), ("tustin", _TU, "accurate")),
        "velocity, accurate, K = 1e4 N/m: (6.15), (6.17)",
    ),
}
"""Specifications of figs. 6.2, 6.3, 6.5 and 6.6 (T = 0.005 s throughout)."""

_PRINTED_BY_CASE = {(f.sampling, f.method, f.model): f for f in PRINTED_FORMS}


@dataclass(frozen=True)
class FigureSurfaces:
    """Minimum-``b`` surfaces of one figure, frequency first.

    Attributes
    ----------
    spec : FigureSpec
        The figure's parameters.
    omega_t : ndarray, shape (n_omega,)
        ``ωT`` in rad, in (0, π].
    omega : ndarray, shape (n_omega,)
        ω in rad/s.
    swept_values : ndarray, shape (n_swept,)
        K in N/m or B in N·s/m.
    curves : dict of str to ndarray, shape (n_omega, n_swept)
        Required ``b`` in N·s/m from the general condition of each curve
        (corrected forms where the printed ones are wrong).
    printed : dict of str to ndarray, shape (n_omega, n_swept)
        The same curves from the printed forms, as printed, for overlay.
    """

    spec: FigureSpec
    omega_t: np.ndarray
    omega: np.ndarray
    swept_values: np.ndarray
    curves: dict = field(default_factory=dict)
    printed: dict = field(default_factory=dict)


def figure_surfaces(figure, omega_t=None, swept_values=None):
    r"""Surfaces of figs. 6.2, 6.3, 6.5, 6.6: minimum ``b`` versus ``ωT`` and K or B.

    Parameters
    ----------
    figure : str
        One of the keys of :data:`FIGURES` (``"6.2a"`` … ``"6.6b"``).
    omega_t : array_like, shape (n_omega,), optional
        ``ωT`` in rad, in (0, π]. Default 64 points ``π i/64``, i = 1…64.
    swept_values : array_like, shape (n_swept,), optional
        K in N/m (figs. 6.2–6.5) or B in N·s/m (fig. 6.6), ≥ 0. Default is
        21 points over the thesis axis range.

    Returns
    -------
    FigureSurfaces
        Curves of shape ``(n_omega, n_swept)`` from the general conditions,
        and the printed forms for comparison.

    Notes
    -----
    Fig. 6.6's captions use (6.5)/(6.7) and (6.15)/(6.17). The §6.4
    differences are ``BD − Tustin = B(1 − cos ωT) ≥ 0`` (position) and
    ``−(KT/2) cos²(ωT/2) ≤ 0`` (velocity, corrected (6.17); the thesis prints
    ``cos²(ωT)``).
    """
    if figure not in FIGURES:
        raise ValueError(f"figure must be one of {tuple(FIGURES)}; got {figure!r}")
    spec = FIGURES[figure]
    t = spec.time_step
    th = (
        np.pi * np.arange(1, 65) / 64
        if omega_t is None
        else np.atleast_1d(np.asarray(omega_t, dtype=float))
    )
    if th.ndim != 1:
        raise ValueError(f"omega_t must be 1-D (rad); got shape {th.shape}")
    w = check_omega(th / t, t)
    sv = (
        np.linspace(*spec.swept_range, 21)
        if swept_values is None
        else np.atleast_1d(np.asarray(swept_values, dtype=float))
    )
    if sv.ndim != 1:
        raise ValueError(f"swept_values must be 1-D; got shape {sv.shape}")
    unit = "N/m" if spec.swept == "stiffness" else "N·s/m"
    check_nonnegative("swept_values", sv, unit)
    if spec.swept == "stiffness":
        k, b = sv[np.newaxis, :], spec.fixed
    else:
        k, b = spec.fixed, sv[np.newaxis, :]
    wc = w[:, np.newaxis]
    shape = (w.size, sv.size)
    curves, printed = {}, {}
    for label, method, model in spec.curves:
        if label == "accurate_worst_case":
            ks = np.broadcast_to(k, (1, sv.size))[0]
            bs = np.broadcast_to(b, (1, sv.size))[0]
            sup = np.array(
                [
                    worst_case_device_damping(
                        ki, bi, t, spec.sampling, method, model
                    ).value
                    for ki, bi in zip(ks, bs, strict=False)
                ]
            )
            curves[label] = np.broadcast_to(sup, shape).copy()
            printed[label] = np.broadcast_to(eq_6_6(wc, k, b, t), shape).copy()
            continue
        curves[label] = np.broadcast_to(
            minimum_device_damping(wc, k, b, t, spec.sampling, method, model), shape
        ).copy()
        printed[label] = np.broadcast_to(
            _PRINTED_BY_CASE[(spec.sampling, method, model)].printed(wc, k, b, t), shape
        ).copy()
    return FigureSurfaces(spec, th, w, sv, curves, printed)
