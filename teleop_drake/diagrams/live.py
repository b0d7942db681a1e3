"""A live Meshcat view of a teleoperation scenario, tunable while it runs.

The blocks and wiring of the live view; :func:`teleop_drake.live.run_live`
runs it in real time (``Simulator.set_target_realtime_rate(1)``), drawn with a
:class:`~teleop_drake.systems.visualization.TeleoperationMeshcatVisualizer`.
Meshcat sliders set, while the run goes on,

* the one-way delay ``Td`` — the two channels are
  :class:`~teleop_drake.systems.communication.VariableDelayLine` s whose
  sample count is a numeric parameter (up to ``LiveOptions.max_delay``);
* the wall stiffness and damping — the contact law's numeric parameters;
* the PD gains ``Cm = kd + kp/s``, ``Cs`` (eq. (5.25)) of a preset
  architecture — the controllers are
  :class:`~teleop_drake.systems.controllers.TunableFourChannelController` s
  whose sampled matrices are numeric parameters, recomputed from the gains
  exactly as :func:`~teleop_drake.systems.controllers.MakeFourChannelController`.

Every ``update_period`` s of simulated time the loop stops, reads the
sliders, writes the changed parameters into the Context and recomputes the
BIAS margin (§3.6, :mod:`teleop_drake.twoport.observer`) of the current
controller, delay and wall for the wall's colour. With the sliders at the
scenario's values the live diagram computes what
:func:`~teleop_drake.diagrams.teleoperation.MakeTeleoperationDiagram`
computes (same recursions; the controller product is numpy's instead of
Eigen's, a round-off difference), and the default diagram is unchanged.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from teleop_drake.diagrams.teleoperation import (
    ARCHITECTURES,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.systems.communication import VariableDelayLine, delay_samples
from teleop_drake.systems.controllers import (
    SIDES,
    MakeFourChannelController,
    TunableFourChannelController,
)
from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    KelvinVoigtConfig,
    SetSymbolicEnvironmentParameters,
)
from teleop_drake.systems.ports import MakeConstantSource
from teleop_drake.systems.visualization import (
    MeshcatSceneConfig,
    TeleoperationMeshcatVisualizer,
)
from teleop_drake.twoport.fourchannel import four_channel_network
from teleop_drake.twoport.observer import (
    BiasMarginEvaluator,
    box_from_estimate,
    box_from_hunt_crossley,
)

__all__ = [
    "SLIDERS",
    "AddLiveSliders",
    "LiveHandles",
    "LiveOptions",
    "MakeLiveTeleoperationDiagram",
    "MarginCache",
    "apply_settings",
    "read_settings",
    "slider_label",
    "stability_margin",
]

SLIDERS = {
    "delay": "delay Td (s)",
    "stiffness": "wall stiffness",
    "damping": "wall damping",
    "cm_kd": "Cm kd (N·s/m)",
    "cm_kp": "Cm kp (N/m)",
    "cs_kd": "Cs kd (N·s/m)",
    "cs_kp": "Cs kp (N/m)",
}
"""Setting -> Meshcat slider label."""

_WALLS = ("kelvin_voigt", "hunt_crossley")


@dataclass
class LiveOptions:
    """Settings of the live view (project choices).

    Attributes
    ----------
    max_delay : float
        s (≥ the scenario's delay, a multiple of its time step): the delay
        slider's range and the channels' buffer.
    update_period : float
        s of simulated time (> 0, a multiple of the time step) between slider
        reads; like ``scene.publish_period`` (also a multiple) it stops the
        integration only where a fixed step ends anyway.
    margin_band : (float, float, int)
        ``(ω_lo, ω_hi, n)``: the log-spaced grid (rad/s) of the BIAS margin.
    gain_range : float
        The gain sliders span ``(0, gain_range × default]`` (> 1); the wall
        sliders ``[0, gain_range × default]``.
    scene : MeshcatSceneConfig
        The drawing (its ``wall_position`` is taken from the scenario).
    """

    max_delay: float = 0.2  # s
    update_period: float = 0.05  # s
    margin_band: tuple = (0.1, 1000.0, 120)  # rad/s, rad/s, count
    gain_range: float = 4.0  # × the scenario's value
    scene: MeshcatSceneConfig = field(default_factory=MeshcatSceneConfig)


@dataclass
class LiveHandles:
    """Parts of the live diagram.

    Attributes
    ----------
    teleoperation : TeleoperationHandles
        Of the inner teleoperation diagram (the subsystem ``"teleoperation"``).
    channels : dict of str -> VariableDelayLine
        ``"master_to_slave"``, ``"slave_to_master"`` (absent for the wave-variable benchmark).
    controllers : dict of str -> TunableFourChannelController
        Per side, for a preset architecture (else empty).
    environment_law : System or None
        The contact law holding the wall parameters (``None`` without a wall).
    margin_source : ConstantVectorSource
        The source (subsystem ``"value"`` of the named-port block
        ``"stability_margin"``, output ``margin``) of the margin the wall's
        colour shows.
    visualizer : TeleoperationMeshcatVisualizer
    config : TeleoperationConfig
        The scenario.
    """

    teleoperation: object
    channels: dict
    controllers: dict
    environment_law: object
    margin_source: object
    visualizer: object
    config: object


def _check_options(cfg, options):
    T = float(cfg.time_step)
    max_steps = delay_samples(options.max_delay, T)
    if max_steps < max(1, delay_samples(cfg.delay, T)):
        raise ValueError(
            f"max_delay must be ≥ delay = {cfg.delay!r} s and ≥ time_step; got "
            f"{options.max_delay!r}"
        )
    for name, value in (
        ("update_period", options.update_period),
        ("scene.publish_period", options.scene.publish_period),
    ):
        # multiples of T: the run stops and redraws only between integration steps
        try:
            ok = delay_samples(value, T) > 0
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(
                f"{name} must be a positive multiple of time_step = {T:g} s; "
                f"got {value!r}"
            )
    if not (math.isfinite(options.gain_range) and options.gain_range > 1):
        raise ValueError(
            f"gain_range must be finite and > 1; got {options.gain_range!r}"
        )
    return max_steps


def _tunable_gains(cfg):
    return isinstance(cfg.architecture, str) and cfg.architecture in ARCHITECTURES


def _laws(cfg):
    arch = four_channel_architecture(cfg)
    return {
        side: MakeFourChannelController(arch, side, cfg.time_step, cfg.discretisation)
        for side in SIDES
    }


def MakeLiveTeleoperationDiagram(cfg, meshcat, duration=300.0, options=None):
    """The teleoperation diagram of ``cfg`` with tunable parts and a Meshcat visualizer.

    Parameters
    ----------
    cfg : TeleoperationConfig
        A scenario with an environment (not ``"port"``), sampled controller.
    meshcat : Meshcat
    duration : float
        s (> 0) covered by the operator's intent (it holds its last value after).
    options : LiveOptions or None

    Returns
    -------
    (Diagram, LiveHandles)

    Raises
    ------
    ValueError
        The two-port or continuous mode, or an option out of range.
    """
    if not isinstance(cfg, TeleoperationConfig):
        raise TypeError(f"cfg must be a TeleoperationConfig; got {type(cfg).__name__}")
    options = options or LiveOptions()
    if cfg.environment.kind == "port" or cfg.continuous_controller:
        raise ValueError(
            "the live view needs a sampled controller and an environment "
            "(not environment.kind = 'port' or continuous_controller)"
        )
    max_steps = _check_options(cfg, options)
    channels = {}

    def channel(builder, delay, time_step, name):
        line = VariableDelayLine(time_step, max_steps, delay_samples(delay, time_step))
        channels[name.removeprefix("delay_")] = line
        return builder.AddNamedSystem(name, line)

    controllers = {}
    if _tunable_gains(cfg):
        controllers = {
            side: TunableFourChannelController(law) for side, law in _laws(cfg).items()
        }
        for side, ctl in controllers.items():
            ctl.set_name(f"{side}_controller")
    teleop, th = MakeTeleoperationDiagram(
        cfg,
        duration,
        master_controller=controllers.get("master"),
        slave_controller=controllers.get("slave"),
        measurement_channel=channel,
    )
    b = DiagramBuilder()
    b.AddNamedSystem("teleoperation", teleop)
    wall = cfg.environment.kind in _WALLS
    scene = replace(
        options.scene, wall_position=cfg.environment.wall_position if wall else None
    )
    vis = b.AddNamedSystem(
        "meshcat_visualizer", TeleoperationMeshcatVisualizer(meshcat, scene)
    )
    margin_face = b.AddSystem(
        MakeConstantSource([math.nan], "margin", "stability_margin")
    )
    margin = margin_face.GetSubsystemByName("value")
    for port in ("master_state_and_force", "slave_state", "environment_force"):
        b.Connect(teleop.GetOutputPort(port), vis.GetInputPort(port))
    b.Connect(margin_face.GetOutputPort("margin"), vis.GetInputPort("margin"))
    diagram = b.Build()
    diagram.set_name(f"live {teleop.get_name()}")
    law = th.environment.GetSubsystemByName("law") if wall else None
    return diagram, LiveHandles(th, channels, controllers, law, margin, vis, cfg)


def AddLiveSliders(meshcat, cfg, options=None):
    """Add the sliders of :data:`SLIDERS` that apply to ``cfg``, at the scenario's values.

    Parameters
    ----------
    meshcat : Meshcat
        Receives the sliders (a previous live run's sliders are removed).
    cfg : TeleoperationConfig
        The scenario: the delay slider spans ``[0, max_delay]`` in steps of
        ``time_step``; wall and gain sliders exist for a Kelvin–Voigt or
        Hunt–Crossley wall and a preset architecture.
    options : LiveOptions or None

    Returns
    -------
    dict of str -> float
        Setting name (the keys of :data:`SLIDERS` the scenario can change)
        -> the slider's value (the scenario's, rounded to the slider step).
    """
    options = options or LiveOptions()
    T, r = float(cfg.time_step), options.gain_range
    added = {}

    for name in meshcat.GetSliderNames():  # a previous live run's
        if name.startswith(tuple(SLIDERS.values())):
            meshcat.DeleteSlider(name)

    def slider(key, low, high, step, value):
        added[key] = meshcat.AddSlider(slider_label(key, cfg), low, high, step, value)

    if not _is_wave(cfg):
        slider("delay", 0.0, options.max_delay, T, cfg.delay)
    if cfg.environment.kind in _WALLS:
        for key, value, fallback in (
            ("stiffness", cfg.environment.stiffness, 1000.0),
            ("damping", cfg.environment.damping, 10.0),
        ):
            high = r * (value if value > 0 else fallback)
            slider(key, 0.0, high, high / 1000, value)
    if _tunable_gains(cfg):
        for prefix, gains in (("cm", cfg.cm_gains), ("cs", cfg.cs_gains)):
            for key, value in zip((f"{prefix}_kd", f"{prefix}_kp"), gains, strict=True):
                step = value / 100 if value > 0 else 0.01
                slider(key, step, r * max(value, step), step, value)
    return added


def slider_label(key, cfg):
    """The Meshcat slider label of setting ``key`` (a :data:`SLIDERS` key) for ``cfg``.

    Parameters
    ----------
    key : str
    cfg : TeleoperationConfig
    """
    if key in ("stiffness", "damping"):
        unit = (
            ("N/m" if cfg.environment.kind == "kelvin_voigt" else "N/m^n")
            if (key == "stiffness")
            else "N·s/m"
        )
        return f"{SLIDERS[key]} ({unit})"
    return SLIDERS[key]


def _is_wave(cfg):
    return isinstance(cfg.architecture, str) and cfg.architecture not in ARCHITECTURES


def _config_with(cfg, settings):
    """``cfg`` with the live ``settings`` (keys of :data:`SLIDERS`)."""
    env = replace(
        cfg.environment,
        stiffness=settings.get("stiffness", cfg.environment.stiffness),
        damping=settings.get("damping", cfg.environment.damping),
    )
    new = replace(cfg, delay=settings.get("delay", cfg.delay), environment=env)
    if _tunable_gains(cfg):
        new = replace(
            new,
            cm_gains=[
                settings.get("cm_kd", cfg.cm_gains[0]),
                settings.get("cm_kp", cfg.cm_gains[1]),
            ],
            cs_gains=[
                settings.get("cs_kd", cfg.cs_gains[0]),
                settings.get("cs_kp", cfg.cs_gains[1]),
            ],
        )
    return new


def apply_settings(handles, root_context, settings):
    """Write live ``settings`` into a live diagram's ``root_context``.

    Parameters
    ----------
    handles : LiveHandles
    root_context : Context
        Of the diagram of :func:`MakeLiveTeleoperationDiagram`.
    settings : dict of str -> float
        Any keys of :data:`SLIDERS` (s, N/m or N/mⁿ, N·s/m, gains as ``cm_gains``).

    Returns
    -------
    TeleoperationConfig
        The scenario with these settings.

    Raises
    ------
    ValueError
        A setting out of range (named), or gains that change the controller's order.
    """
    unknown = set(settings) - set(SLIDERS)
    if unknown:
        raise ValueError(
            f"settings must be keys of {sorted(SLIDERS)}; got {sorted(unknown)}"
        )
    cfg = _config_with(handles.config, settings)
    if "delay" in settings:
        if not handles.channels:
            raise ValueError(
                "delay cannot be changed live for the wave-variable benchmark"
            )
        for line in handles.channels.values():
            line.set_delay(line.GetMyMutableContextFromRoot(root_context), cfg.delay)
    if {"stiffness", "damping"} & set(settings):
        if handles.environment_law is None:
            raise ValueError(
                "stiffness/damping need a kelvin_voigt or hunt_crossley wall"
            )
        env = cfg.environment
        params = (
            KelvinVoigtConfig(env.stiffness, env.damping, env.wall_position)
            if env.kind == "kelvin_voigt"
            else HuntCrossleyConfig(
                env.stiffness, env.damping, env.exponent, env.wall_position
            )
        )
        law = handles.environment_law
        SetSymbolicEnvironmentParameters(
            law, law.GetMyMutableContextFromRoot(root_context), params
        )
    if {"cm_kd", "cm_kp", "cs_kd", "cs_kp"} & set(settings):
        if not handles.controllers:
            raise ValueError("gains can be changed live for a preset architecture only")
        for side, law in _laws(cfg).items():
            ctl = handles.controllers[side]
            ctl.set_law(ctl.GetMyMutableContextFromRoot(root_context), law)
    return cfg


def read_settings(handles, root_context):
    """The delay (s) and wall parameters in effect in ``root_context`` (read back from it).

    Parameters
    ----------
    handles : LiveHandles
    root_context : Context
        Of the diagram of :func:`MakeLiveTeleoperationDiagram`.

    Returns
    -------
    dict
        ``"delay"`` (s, from the channels' parameter) if tunable, and
        ``"stiffness"``, ``"damping"`` (from the contact law's parameters) with a wall.
    """
    out = {}
    if handles.channels:
        steps = {
            line.delay_steps(line.GetMyContextFromRoot(root_context))
            for line in handles.channels.values()
        }
        (n,) = steps
        out["delay"] = n * float(handles.config.time_step)
    if handles.environment_law is not None:
        law = handles.environment_law
        values = (
            law.GetMyContextFromRoot(root_context).get_numeric_parameter(0).get_value()
        )
        out["stiffness"], out["damping"] = float(values[0]), float(values[1])
    return out


class MarginCache:
    """A :class:`BiasMarginEvaluator` of the current controller and delay, rebuilt on change.

    Parameters
    ----------
    band : tuple
        ``(ω_low, ω_high, n)``: the log-spaced grid (rad/s) of the margins.
    """

    def __init__(self, band):
        lo, hi, n = band
        self._omega = np.logspace(math.log10(lo), math.log10(hi), int(n))
        self._key, self._evaluator = None, None

    def evaluator(self, cfg):
        key = (cfg.delay, tuple(cfg.cm_gains), tuple(cfg.cs_gains))
        if key != self._key:
            self._evaluator = BiasMarginEvaluator(
                four_channel_network(self._omega, four_channel_architecture(cfg))
            )
            self._key = key
        return self._evaluator


def stability_margin(cfg, slave_state, cache):
    """BIAS margin (§3.6) of ``cfg``'s controller, delay and environment.

    NaN for the wave benchmark.

    The environment box is the wall's own ``K``, ``B`` (Kelvin–Voigt or
    linear), the Hunt–Crossley law (7.26) linearised at the slave's
    penetration and velocity, or ``Ze = 0`` in free motion; the operator
    damping is the hand's ``bh`` while it holds the device (Theorem 5).

    Parameters
    ----------
    cfg : TeleoperationConfig
    slave_state : array_like, shape (2,)
        ``[x_s (m), v_s (m/s)]``.
    cache : MarginCache

    Returns
    -------
    float
        ``min_ω γe`` (dimensionless, ≥ 0: BIAS on the grid).
    """
    if _is_wave(cfg):
        return math.nan
    env = cfg.environment
    if env.kind == "hunt_crossley":
        box = box_from_hunt_crossley(
            env.stiffness,
            env.damping,
            env.exponent,
            slave_state[0] - env.wall_position,
            slave_state[1],
            0.0,
            0.0,
            0.0,
            0.0,
        )
    elif env.kind == "none":
        box = box_from_estimate(0.0, 0.0, 0.0, 0.0, 0.0)
    else:
        box = box_from_estimate(env.stiffness, env.damping, 0.0, 0.0, 0.0)
    hand = cfg.operator
    damping = hand.damping if hand is not None and hand.holding else 0.0
    return float(cache.evaluator(cfg).margin(box, damping)[0])
