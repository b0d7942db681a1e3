"""Run a scenario live: real time, a Meshcat scene and sliders (``teleop-drake live``).

The interactive runner of :mod:`teleop_drake.diagrams.live`. Meshcat slider
values are outside inputs that must become numeric parameters of the
Context, which an event cannot write, so the run advances in
``update_period`` steps and applies the sliders between them; divergence
still ends it through the diagram's
:class:`~teleop_drake.diagrams.simulation.DivergenceMonitor` (a Drake
termination), reported as "unstable at t = … s".
"""

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from teleop_drake.diagrams.live import (
    AddLiveSliders,
    LiveOptions,
    MakeLiveTeleoperationDiagram,
    MarginCache,
    apply_settings,
    read_settings,
    slider_label,
    stability_margin,
)

__all__ = ["LiveRun", "run_live"]


@dataclass
class LiveRun:
    """What :func:`run_live` leaves: the simulator and the last settings.

    Attributes
    ----------
    simulator : Simulator
    diagram : Diagram
    handles : LiveHandles
    settings : dict
        The slider settings applied during the run (key -> value; empty if
        none moved).
    margin : float
        The last BIAS margin drawn.
    message : str
        ``""``, or ``"unstable at t = … s"`` if the run diverged.
    wall_time : float
        s spent.
    """

    simulator: object
    diagram: object
    handles: object
    settings: dict
    margin: float
    message: str
    wall_time: float


def run_live(
    cfg, *, meshcat, duration=None, options=None, realtime_rate=1.0, log=print
):
    """Run ``cfg`` in real time with the Meshcat view and live sliders.

    Parameters
    ----------
    cfg : TeleoperationConfig
    meshcat : Meshcat
    duration : float or None
        Simulated s (> 0); ``None``: until interrupted (the intent covers
        300 s, then holds).
    options : LiveOptions or None
    realtime_rate : float
        ``Simulator.set_target_realtime_rate`` (> 0; 1 = real time).
    log : callable
        Receives the scene's URL, one line per setting change (the values
        set, then those read back from the Context: ``in effect: delay=…
        stiffness=… damping=…``) and the end message.

    Returns
    -------
    LiveRun
    """
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(
            f"duration must be finite and > 0 s (or None); got {duration!r}"
        )
    if not (math.isfinite(realtime_rate) and realtime_rate > 0):
        raise ValueError(f"realtime_rate must be finite and > 0; got {realtime_rate!r}")
    options = options or LiveOptions()
    diagram, handles = MakeLiveTeleoperationDiagram(
        cfg, meshcat, 300.0 if duration is None else duration, options
    )
    shown = AddLiveSliders(meshcat, cfg, options)
    settings = {}
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    th = handles.teleoperation
    if th.initialize_context is not None:
        th.initialize_context(ctx)
    sim.set_target_realtime_rate(realtime_rate)
    cache = MarginCache(options.margin_band)
    end = math.inf if duration is None else float(duration)
    current, message, margin = cfg, "", math.nan
    slave = th.slave
    log(f"live view at {meshcat.web_url()} (sliders: {', '.join(shown)})")
    t0 = time.perf_counter()
    sim.Initialize()
    with np.errstate(all="ignore"):
        while ctx.get_time() < end:
            read = {
                key: meshcat.GetSliderValue(slider_label(key, cfg)) for key in shown
            }
            changed = {k: v for k, v in read.items() if v != shown[k]}
            if changed:
                try:
                    current = apply_settings(handles, ctx, {**settings, **changed})
                    settings.update(changed)
                    log(
                        f"t = {ctx.get_time():.2f} s: set "
                        + ", ".join(f"{k} = {v:g}" for k, v in changed.items())
                        + "; in effect: "
                        + " ".join(
                            f"{k}={v:.6g}"
                            for k, v in read_settings(handles, ctx).items()
                        )
                    )
                except ValueError as err:
                    log(f"t = {ctx.get_time():.2f} s: not applied ({err})")
                shown.update(changed)
            x_s = slave.GetOutputPort("state").Eval(slave.GetMyContextFromRoot(ctx))
            margin = stability_margin(current, x_s, cache)
            handles.margin_source.get_mutable_source_value(
                handles.margin_source.GetMyMutableContextFromRoot(ctx)
            ).SetAtIndex(0, margin)
            status = sim.AdvanceTo(min(ctx.get_time() + options.update_period, end))
            if status.reason() == status.ReturnReason.kReachedTerminationCondition:
                message = f"unstable at t = {ctx.get_time():.4g} s"
                break
    log(message or f"done at t = {ctx.get_time():.4g} s")
    return LiveRun(
        sim, diagram, handles, dict(settings), margin, message, time.perf_counter() - t0
    )
