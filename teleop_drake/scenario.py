"""Scenario files: a :class:`~teleop_drake.diagrams.teleoperation.TeleoperationConfig` as YAML.

A scenario is the ``pydrake.common.yaml.yaml_dump_typed`` of a
``TeleoperationConfig`` (the pattern of Drake's ``examples/hardware_sim``);
:func:`load_scenario` reads it back with ``yaml_load_typed``. Keys left out
keep the config's defaults; an unknown key is an error. A custom controller
is an ``architecture: !FourChannel`` mapping whose blocks are transfer
functions written as coefficients (highest power first)::

    architecture: !FourChannel
      zm: {num: [0.5, 0.0], den: [1.0]}     # 0.5 s  (N·s/m)
      cm: {num: [5.0, 100.0], den: [1.0, 0.0]}  # 5 + 100/s
      ...

``intent: null`` is "no intended motion" (``yaml_dump_typed`` omits a
``None`` field, so :func:`save_scenario` writes it explicitly).

The scenarios shipped with the package are in ``examples/scenarios/``,
installed as ``teleop_drake.scenarios`` (:func:`shipped_scenarios`);
``teleop-drake simulate NAME`` accepts their names.

:func:`analyze_scenario` is the frequency-domain view of a scenario: the
two-port of its four-channel controller (:func:`four_channel_architecture`,
the same description the time domain realises) with Llewellyn's η (Theorem
2), the Edwards–Sinsky μ (eqs. (3.8)–(3.9)), the BIAS stiffness and damping
bounds (§3.7), the transmitted-impedance range (Z-width, eqs. (2.20)–(2.21))
and the transparency ``Zin/Ze`` against the scenario's linear environment.
"""

import dataclasses
import math
import types
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import (
    yaml_dump,
    yaml_dump_typed,
    yaml_load_data,
    yaml_load_typed,
)

from teleop_drake.diagrams.teleoperation import (
    WAVE_VARIABLE,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.twoport.bias import max_stabilizing_stiffness, min_bias_damping
from teleop_drake.twoport.fourchannel import four_channel_network
from teleop_drake.twoport.stability import (
    absolute_stability_damping,
    llewellyn_eta,
    stability_mu,
)
from teleop_drake.twoport.transparency import (
    transparency_ratio,
    z_width,
    zin_max,
    zin_min,
)
from teleop_drake.validation import check_real

__all__ = [
    "AnalysisSettings",
    "ScenarioError",
    "analyze_scenario",
    "load_scenario",
    "plot_analysis",
    "save_scenario",
    "shipped_scenarios",
]


class ScenarioError(ValueError):
    """A scenario file that cannot be read as a ``TeleoperationConfig``.

    The message names the key.
    """


def shipped_scenarios():
    """``{name: path}`` of the scenario files shipped with the package."""
    root = resources.files("teleop_drake.scenarios")
    return {
        p.name[:-5]: Path(str(p))
        for p in sorted(root.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".yaml")
    }


def _resolve(path):
    path = Path(path)
    if path.exists() or path.suffix:
        return path
    shipped = shipped_scenarios()
    if str(path) in shipped:
        return shipped[str(path)]
    raise ScenarioError(
        f"no scenario file {str(path)!r} (shipped: {', '.join(shipped)})"
    )


def load_scenario(path=None, *, data=None):
    """Read a scenario into a :class:`TeleoperationConfig`.

    Parameters
    ----------
    path : str or Path or None
        A YAML file, or the name of a shipped scenario.
    data : str or None
        YAML text instead of a file.

    Returns
    -------
    TeleoperationConfig

    Raises
    ------
    ScenarioError
        Unreadable YAML, an unknown key, a value of the wrong type or an
        invalid transfer function; the message names the key.
    """
    if (path is None) == (data is None):
        raise ValueError("give exactly one of path and data")
    where = "scenario"
    if path is not None:
        path = _resolve(path)
        where = str(path)
        try:
            data = path.read_text()
        except OSError as err:
            raise ScenarioError(f"cannot read scenario {where}: {err}") from None
    try:
        return yaml_load_typed(schema=TeleoperationConfig, data=data)
    except _LOAD_ERRORS as err:
        try:
            key = _offending_key(TeleoperationConfig, yaml_load_data(data))
        except _LOAD_ERRORS:
            key = None
        at = f" (key {key!r})" if key else ""
        if key in RENAMED_KEYS:
            at = f" (key {key!r}, renamed to {RENAMED_KEYS[key]!r})"
        raise ScenarioError(f"{where}{at}: {err}") from None


# keys of older scenario files: old dotted key -> its new name
RENAMED_KEYS = {"intent.frequency": "intent.frequency_hz"}


# yaml's parser errors, Drake's schema errors (RuntimeError) and the field
# checks (ValueError, TypeError from a conversion)
_LOAD_ERRORS = (RuntimeError, ValueError, TypeError, KeyError, yaml.YAMLError)


def _nested_schema(schema, value):
    """The dataclass a YAML mapping ``value`` is read into for a field of type ``schema``."""
    options = (
        typing.get_args(schema)
        if typing.get_origin(schema) in (typing.Union, types.UnionType)
        else (schema,)
    )
    options = [o for o in options if dataclasses.is_dataclass(o)]
    if isinstance(value, dict) and "_tag" in value:
        options = [o for o in options if "!" + o.__name__ == value["_tag"]]
    return options[0] if options else None


def _offending_key(schema, node, prefix=""):
    """The dotted key of the first entry of ``node`` that ``schema`` rejects (or None)."""
    if not isinstance(node, dict):
        return prefix.rstrip(".") or None
    hints = typing.get_type_hints(schema)
    for key, value in node.items():
        if key == "_tag":
            continue
        path = f"{prefix}{key}"
        if key not in hints:
            return path
        try:
            yaml_load_typed(schema=schema, data=yaml_dump({key: value}))
        except _LOAD_ERRORS:
            sub = _nested_schema(hints[key], value)
            if sub is None or not isinstance(value, dict):
                return path
            inner = {k: v for k, v in value.items() if k != "_tag"}
            return _offending_key(sub, inner, path + ".") or path
    return None


def save_scenario(config, path=None):
    """Write ``config`` as a scenario (``yaml_dump_typed``; ``None`` fields as ``null``).

    Returns the YAML text (and writes it to ``path`` if given).
    """
    text = yaml_dump_typed(config)
    hints = typing.get_type_hints(type(config))
    for f in dataclasses.fields(config):
        if getattr(config, f.name) is None and type(None) in typing.get_args(
            hints[f.name]
        ):
            text += f"{f.name}: null\n"
    if path is not None:
        Path(path).write_text(text)
    return text


@dataclass
class AnalysisSettings:
    """The frequency grid of :func:`analyze_scenario`.

    Attributes
    ----------
    omega_min, omega_max : float
        Band (rad/s), 0 < omega_min < omega_max; default 0.1–500 Hz.
    n_omega : int
        Log-spaced points (≥ 16).
    transparency_band : float
        Upper end (rad/s) of the band over which the transparency error is
        summarised; default 10 Hz, the band of operator motion.
    """

    omega_min: float = 2 * math.pi * 0.1  # rad/s
    omega_max: float = 2 * math.pi * 500.0  # rad/s
    n_omega: int = 400
    transparency_band: float = 2 * math.pi * 10.0  # rad/s


def _number(x):
    x = float(x)
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")


def _minimum(omega, values):
    i = int(np.argmin(values))
    return {"min": _number(values[i]), "omega_at_min": _number(omega[i])}


def analyze_scenario(config, settings=None):
    """The frequency-domain view of a scenario.

    Parameters
    ----------
    config : TeleoperationConfig
        A four-channel scenario (not the wave-variable benchmark).
    settings : AnalysisSettings or None

    Returns
    -------
    (dict, dict)
        A JSON-ready summary and the curves: ``omega`` (rad/s), ``tp`` (the
        :class:`~teleop_drake.twoport.network.TwoPort`), ``eta``, ``mu_e``,
        ``mu_h``, ``zin_min``, ``zin_max``, ``z_width`` (N·s/m) and, with a
        linear/Kelvin–Voigt environment, ``transparency`` ``Zin/Ze``.
    """
    s = settings or AnalysisSettings()
    lo = check_real("omega_min", s.omega_min, low=0.0, strict=True, unit="rad/s")
    hi = check_real("omega_max", s.omega_max, low=lo, strict=True, unit="rad/s")
    if isinstance(s.n_omega, bool) or not isinstance(s.n_omega, int) or s.n_omega < 16:
        raise ValueError(f"n_omega must be an integer ≥ 16; got {s.n_omega!r}")
    if config.architecture == WAVE_VARIABLE:
        raise ValueError(
            "architecture: the frequency-domain analysis needs a four-channel "
            f"controller, not {WAVE_VARIABLE!r}"
        )
    arch = four_channel_architecture(config)
    omega = np.geomspace(lo, hi, s.n_omega)
    tp = four_channel_network(omega, arch)
    curves = {
        "omega": omega,
        "tp": tp,
        "mu_e": stability_mu(tp, "environment"),
        "mu_h": stability_mu(tp, "operator"),
        "zin_min": zin_min(tp),
        "zin_max": zin_max(tp),
        "z_width": z_width(tp),
    }
    summary = {
        "architecture": arch.name,
        "delay": arch.delay,
        "band_rad_s": [lo, hi],
        "n_omega": s.n_omega,
    }
    try:
        curves["eta"] = llewellyn_eta(tp)
        p_min = absolute_stability_damping(tp)
        summary["eta"] = {
            **_minimum(omega, curves["eta"]),
            "absolutely_stable": bool(np.all(curves["eta"] >= 1.0)),
        }
        summary["absolute_stability_operator_damping"] = _number(np.max(p_min))
    except ValueError as err:  # a unilateral network (h12 h21 = 0)
        summary["eta"] = {"undefined": str(err)}
    summary["mu_e"] = _minimum(omega, curves["mu_e"])
    summary["mu_h"] = _minimum(omega, curves["mu_h"])
    env = config.environment
    damping = float(env.damping) if env.kind in ("linear", "kelvin_voigt") else 0.0
    summary["bias"] = {"environment_damping": damping}
    for key, search in (
        ("max_stiffness", lambda: max_stabilizing_stiffness(tp, (damping, damping))),
        ("min_damping", lambda: min_bias_damping(tp)),
    ):
        try:
            bound = search()
            summary["bias"][key] = _number(bound.value)
            summary["bias"][f"{key}_omega"] = _number(bound.omega_critical)
        except ValueError as err:  # not BIAS even at the start of the search
            summary["bias"][key] = f"none ({err})"
    width = np.abs(curves["z_width"])
    summary["z_width"] = {
        "abs_min": _number(width.min()),
        "abs_max": _number(width.max()),
        "zin_min_abs_at_omega_min": _number(abs(curves["zin_min"][0])),
        "zin_max_abs_at_omega_min": _number(abs(curves["zin_max"][0])),
    }
    if env.kind in ("linear", "kelvin_voigt") and (env.stiffness or env.damping):
        ze = env.damping + env.stiffness / (1j * omega)
        curves["transparency"] = transparency_ratio(tp, ze)
        band = omega <= s.transparency_band
        err = np.abs(20 * np.log10(np.abs(curves["transparency"][band])))
        summary["transparency"] = {
            "environment": {"stiffness": env.stiffness, "damping": damping},
            "max_abs_db_error_in_band": _number(err.max()),
            "band_rad_s": _number(s.transparency_band),
        }
    return summary, curves


def plot_analysis(curves, fig=None):
    """η, μ, stability circles and the transmitted impedances of :func:`analyze_scenario`.

    Returns the matplotlib Figure (2 × 2 panels).
    """
    import matplotlib.pyplot as plt

    from teleop_drake.twoport.plotting import plot_stability_circles, smith_chart

    omega, tp = curves["omega"], curves["tp"]
    fig = fig or plt.figure(figsize=(10.0, 8.0))
    ax = fig.subplots(2, 2)
    f = omega / (2 * math.pi)
    if "eta" in curves:
        ax[0, 0].semilogx(f, curves["eta"], label="η (Llewellyn)")
    ax[0, 0].semilogx(f, curves["mu_e"], label="μe")
    ax[0, 0].semilogx(f, curves["mu_h"], label="μh")
    ax[0, 0].axhline(1.0, ls="--", c="k", lw=0.8)
    ax[0, 0].set(xlabel="f (Hz)", ylabel="η, μ", title="absolute stability (> 1)")
    ax[0, 0].legend(fontsize="small")
    smith_chart(ax[0, 1])
    plot_stability_circles(ax[0, 1], tp, every=max(1, tp.n_freq // 40))
    ax[0, 1].set_title("environment-side stability circles")
    for key, label in (
        ("zin_min", "Zin,min (free)"),
        ("zin_max", "Zin,max (rigid)"),
        ("z_width", "Z-width"),
    ):
        ax[1, 0].loglog(f, np.abs(curves[key]), label=label)
    ax[1, 0].set(xlabel="f (Hz)", ylabel="|Z| (N·s/m)", title="transmitted impedance")
    ax[1, 0].legend(fontsize="small")
    if "transparency" in curves:
        ax[1, 1].semilogx(f, 20 * np.log10(np.abs(curves["transparency"])))
        ax[1, 1].set(xlabel="f (Hz)", ylabel="|Zin/Ze| (dB)", title="transparency")
    else:
        ax[1, 1].text(
            0.5,
            0.5,
            "no linear environment:\nno transparency curve",
            ha="center",
            va="center",
            transform=ax[1, 1].transAxes,
        )
        ax[1, 1].set_axis_off()
    fig.tight_layout()
    return fig
