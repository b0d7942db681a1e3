"""Meshcat drawing of a teleoperation run: master, slave, wall, hand force, traces.

:class:`TeleoperationMeshcatVisualizer` is a publish-only LeafSystem (side
effects, no state in the simulation's sense): every ``publish_period`` s it
moves the master and slave boxes along their rails, redraws the hand-force
arrow, colours the wall by the BIAS stability margin and redraws rolling
traces of the positions and forces. Scene paths (all under ``/teleop``)::

    /teleop/master  /teleop/slave  /teleop/wall  /teleop/rails
    /teleop/hand_force  (line segments: shaft and head)
    /teleop/traces/{position,force}/{frame,master,slave}

The scene lies in the x–z plane (the camera looks along +y): positions along
x (scaled by ``position_scale``), the master rail above the slave rail, the
trace panels above both (time to the right, the newest sample at the right
edge).
"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

__all__ = [
    "SCENE_PATHS",
    "MeshcatSceneConfig",
    "TeleoperationMeshcatVisualizer",
    "margin_colour",
]

SCENE_PATHS = (
    "/teleop/master",
    "/teleop/slave",
    "/teleop/wall",
    "/teleop/hand_force",
    "/teleop/traces",
)
"""The named objects of the scene (each a Meshcat path)."""

STABLE, AT_RISK, UNKNOWN = (
    Rgba(0.2, 0.75, 0.3, 1.0),
    Rgba(0.85, 0.15, 0.1, 1.0),
    Rgba(0.6, 0.6, 0.6, 1.0),
)
_MARGIN_TOLERANCE = 1e-9  # the round-off tolerance of twoport.bias.is_bias
_MASTER_Z, _SLAVE_Z = 0.12, 0.0  # rail heights in the scene (m)
_PANELS = {"position": 0.25, "force": 0.50}  # lower edge of each trace panel (m)
_PANEL_HEIGHT, _PANEL_WIDTH = 0.2, 0.6  # m
_ARROW = Rgba(0.1, 0.6, 0.2, 1.0)
_COLOURS = {"master": Rgba(0.15, 0.35, 0.8, 1.0), "slave": Rgba(0.9, 0.5, 0.1, 1.0)}


@dataclass
class MeshcatSceneConfig:
    """How a teleoperation run is drawn (display choices, not physics).

    Attributes
    ----------
    publish_period : float
        s (> 0) between redraws; in a sampled diagram a multiple of its
        period, so that redraws never split an integration step.
    position_scale : float
        Scene metres per metre of device travel (> 0): 10 draws ±25 mm as ±0.25 m.
    force_scale : float
        Arrow length per newton (m/N, > 0).
    trace_window : float
        s (> 0) of history in the traces.
    position_range : float
        m (> 0): the trace panel spans ±this.
    force_range : float
        N (> 0): the force panel spans ±this.
    wall_position : float or None
        m: where the wall is drawn on the slave rail; ``None``: no wall.
    """

    publish_period: float = 0.04  # s (25 Hz)
    position_scale: float = 10.0  # scene m per m
    force_scale: float = 0.05  # m/N
    trace_window: float = 5.0  # s
    position_range: float = 0.04  # m
    force_range: float = 5.0  # N
    wall_position: float | None = None  # m


def margin_colour(margin):
    """Wall colour of a BIAS margin: green ``≥ -1e-9`` (stable), red below, grey if NaN."""
    if not math.isfinite(margin):
        return UNKNOWN
    return STABLE if margin >= -_MARGIN_TOLERANCE else AT_RISK


def _positive(name, value, unit):
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be finite and > 0 {unit}; got {value!r}")
    return v


class TeleoperationMeshcatVisualizer(LeafSystem):
    """Draws a teleoperation diagram's outputs into Meshcat (module docstring).

    .. pydrake_system::

        name: TeleoperationMeshcatVisualizer
        input_ports:
        - master_state_and_force
        - slave_state
        - environment_force
        - margin

    Ports
    -----
    master_state_and_force : input, size 3
        ``[x_m (m), v_m (m/s), F_h (N)]``, the hand force on the handle.
    slave_state : input, size 2
        ``[x_s (m), v_s (m/s)]``.
    environment_force : input, size 1
        ``f_env`` (N), the environment's force on the slave.
    margin : input, size 1
        BIAS margin (dimensionless, :mod:`teleop_drake.twoport.observer`):
        the wall is green where ``≥ -1e-9``, red below, grey for NaN.

    Parameters
    ----------
    meshcat : Meshcat
        Where to draw; the scene under ``/teleop`` is (re)created here.
    params : MeshcatSceneConfig

    Notes
    -----
    A periodic publish event (from ``t = 0``) and a forced publish draw the
    inputs; the traces keep the last ``trace_window / publish_period``
    drawn samples (drawing history, not simulation state).
    """

    def __init__(self, meshcat, params):
        super().__init__()
        self._period = _positive("publish_period", params.publish_period, "s")
        for name, unit in (
            ("position_scale", ""),
            ("force_scale", "m/N"),
            ("trace_window", "s"),
            ("position_range", "m"),
            ("force_range", "N"),
        ):
            _positive(name, getattr(params, name), unit)
        if params.wall_position is not None and not math.isfinite(params.wall_position):
            raise ValueError(
                f"wall_position must be finite (m) or None; got "
                f"{params.wall_position!r}"
            )
        self._meshcat, self._params = meshcat, params
        self._master = self.DeclareVectorInputPort("master_state_and_force", 3)
        self._slave = self.DeclareVectorInputPort("slave_state", 2)
        self._force = self.DeclareVectorInputPort("environment_force", 1)
        self._margin = self.DeclareVectorInputPort("margin", 1)
        self.DeclarePeriodicPublishEvent(self._period, 0.0, self.Draw)
        self.DeclareForcedPublishEvent(self.Draw)
        n = max(2, round(params.trace_window / self._period) + 1)
        self._history = deque(maxlen=n)
        self._wall_colour = None
        self._build_scene()

    def _build_scene(self):
        m, p = self._meshcat, self._params
        m.Delete("/teleop")
        half = 0.04 * p.position_scale
        m.SetObject("/teleop/master", Box(0.04, 0.04, 0.04), _COLOURS["master"])
        m.SetObject("/teleop/slave", Box(0.04, 0.04, 0.04), _COLOURS["slave"])
        for side, z in (("master", _MASTER_Z), ("slave", _SLAVE_Z)):
            m.SetLine(
                f"/teleop/rails/{side}",
                np.array([[-half, 0, z - 0.02], [half, 0, z - 0.02]]).T,
                2.0,
                Rgba(0.3, 0.3, 0.3, 1.0),
            )
        if p.wall_position is not None:
            self._set_wall(UNKNOWN)
            m.SetTransform(
                "/teleop/wall",
                RigidTransform(
                    [p.wall_position * p.position_scale + 0.02 + 0.005, 0, _SLAVE_Z]
                ),
            )
        self._draw_arrow(0.0, 0.0)
        for panel, z0 in _PANELS.items():
            w, h = _PANEL_WIDTH, _PANEL_HEIGHT
            frame = np.array(
                [
                    [-w / 2, 0, z0],
                    [w / 2, 0, z0],
                    [w / 2, 0, z0 + h],
                    [-w / 2, 0, z0 + h],
                    [-w / 2, 0, z0],
                    [-w / 2, 0, z0 + h / 2],
                    [w / 2, 0, z0 + h / 2],
                ]
            ).T
            m.SetLine(
                f"/teleop/traces/{panel}/frame", frame, 1.0, Rgba(0.5, 0.5, 0.5, 1)
            )
        m.SetProperty("/Grid", "visible", False)
        m.SetProperty("/Axes", "visible", False)
        m.SetCameraPose([0.0, -0.95, 0.35], [0.0, 0.0, 0.33])

    def _set_wall(self, colour):
        if colour is not self._wall_colour:
            self._meshcat.SetObject("/teleop/wall", Box(0.01, 0.06, 0.08), colour)
            self._wall_colour = colour

    def Draw(self, context):
        """Move the bodies, the arrow and the wall colour; redraw the traces."""
        m, p = self._meshcat, self._params
        xm, _, fh = self._master.Eval(context)
        xs = self._slave.Eval(context)[0]
        fe = self._force.Eval(context)[0]
        margin = self._margin.Eval(context)[0]
        sample = np.array([context.get_time(), xm, xs, fh, fe])
        if not np.all(np.isfinite(sample[1:])):
            return
        m.SetTransform(
            "/teleop/master", RigidTransform([xm * p.position_scale, 0, _MASTER_Z])
        )
        m.SetTransform(
            "/teleop/slave", RigidTransform([xs * p.position_scale, 0, _SLAVE_Z])
        )
        if p.wall_position is not None:
            self._set_wall(margin_colour(margin))
        self._draw_arrow(xm * p.position_scale, fh * p.force_scale)
        self._history.append(sample)
        self._draw_traces()

    def _draw_arrow(self, x0, length):
        """Line segments: a shaft from the master along ±x of ``|length|`` m and a head."""
        z, tip = _MASTER_Z + 0.03, x0 + length
        back = tip - math.copysign(min(0.015, abs(length)), length)
        start = np.array([[x0, 0, z], [tip, 0, z], [tip, 0, z]]).T
        end = np.array([[tip, 0, z], [back, 0, z + 0.008], [back, 0, z - 0.008]]).T
        self._meshcat.SetLineSegments("/teleop/hand_force", start, end, 4.0, _ARROW)

    def _draw_traces(self):
        m, p = self._meshcat, self._params
        data = np.array(self._history)
        t = data[:, 0]
        x = (t - t[-1]) / p.trace_window * _PANEL_WIDTH + _PANEL_WIDTH / 2
        for panel, rows, full in (
            ("position", (1, 2), p.position_range),
            ("force", (3, 4), p.force_range),
        ):
            z0 = _PANELS[panel] + _PANEL_HEIGHT / 2
            for side, row in zip(("master", "slave"), rows, strict=True):
                z = z0 + np.clip(data[:, row] / full, -1, 1) * _PANEL_HEIGHT / 2
                m.SetLine(
                    f"/teleop/traces/{panel}/{side}",
                    np.vstack([x, np.zeros_like(x), z]),
                    2.0,
                    _COLOURS[side],
                )
