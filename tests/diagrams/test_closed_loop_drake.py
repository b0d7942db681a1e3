"""Cross-domain proof: Drake simulations grow or decay at the predicted sampled-data root.

For each case the teleoperation diagram runs from a 1 mm master offset with no
intent; the dominant mode of the logged master and slave positions (a
least-squares linear predictor on the late part of the run) must match the
rightmost root of :func:`teleop_drake.twoport.closed_loop_roots` with the
diagram's own filtered architecture and ``time_step = T``: σ to 2 % and ω
to 0.5 % (the issue's bounds). The lifted map is exact at the sample instants,
so the agreement is limited by the fixed-step RK3 integration (~1e-8) and by
the modes the fit leaves out; measured agreement is 1e-5 or better.

Cases whose realisation is right today: the non-ideal law (5.23) in free motion
at Td = 0.02 s (decays), 0.1 s and 0.2 s (diverge), against a 1e4 N/m wall at
Td = 1 ms (decays, real root), and position–position against the same wall at
Td = 0.05 s (decays). The ideal delay-robust TOC is left out: its Drake
realisation has the fast force-channel artefact of issue 14, which another
change removes. (5.23) at Td = 1 s (σ ≈ 0.096/s) needs a 60 s run and is
marked slow.
"""

import numpy as np
import pytest

from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)
from teleop_drake.twoport import TransferFunction, closed_loop_roots, dominant_mode

OPERATOR = TransferFunction([0.5, 5.0, 200.0], [1.0, 0.0])  # the default OperatorConfig
WALL = EnvironmentConfig(kind="linear", stiffness=1e4, damping=50.0)
WALL_IMPEDANCE = TransferFunction([50.0, 1e4], [1.0, 0.0])


def simulated_and_predicted_mode(cfg, environment, duration, start, step, order):
    """Simulate ``cfg`` in Drake and fit its dominant mode; also predict it.

    Returns ``(fitted σ + jω, predicted rightmost root, predicted unstable count)``;
    the fit uses master and slave positions from ``start`` s, every ``step`` s.
    """
    diagram, handles = MakeTeleoperationDiagram(cfg, duration=duration)
    res = simulate(
        diagram,
        handles,
        duration,
        initial_state={"master": [1e-3, 0.0]},
        divergence_limit=1e6,
    )
    assert res.status == "completed", res.message
    stride = round(step / cfg.time_step)
    keep = np.flatnonzero(res.t >= start)[::stride]
    fit = dominant_mode(
        res.t[keep], np.vstack([res.master[0], res.slave[0]])[:, keep], order=order
    )
    pred = closed_loop_roots(
        handles.architecture, OPERATOR, environment, cfg.delay, time_step=cfg.time_step
    )
    return fit, pred.rightmost, pred.unstable


CASES = {
    "(5.23) free, Td = 0.02 s": (
        TeleoperationConfig(delay=0.02, intent=None),
        0.0,
        6.0,
        2.0,
        0.002,
        8,
        0,
    ),
    "(5.23) free, Td = 0.1 s": (
        TeleoperationConfig(delay=0.1, intent=None),
        0.0,
        20.0,
        5.0,
        0.005,
        8,
        2,
    ),
    "(5.23) free, Td = 0.2 s": (
        TeleoperationConfig(delay=0.2, intent=None),
        0.0,
        20.0,
        5.0,
        0.01,
        16,
        None,
    ),
    "(5.23) wall, Td = 1 ms": (
        TeleoperationConfig(delay=0.001, intent=None, environment=WALL),
        WALL_IMPEDANCE,
        4.0,
        1.0,
        0.002,
        8,
        0,
    ),
    "P-P wall, Td = 0.05 s": (
        TeleoperationConfig(
            architecture="position_position", delay=0.05, intent=None, environment=WALL
        ),
        WALL_IMPEDANCE,
        4.0,
        1.0,
        0.002,
        8,
        0,
    ),
    "(5.23) free, Td = 1 s": pytest.param(
        TeleoperationConfig(delay=1.0, intent=None),
        0.0,
        60.0,
        20.0,
        0.05,
        24,
        8,
        marks=pytest.mark.slow,
    ),
}


@pytest.mark.parametrize(
    ("cfg", "environment", "duration", "start", "step", "order", "unstable"),
    list(CASES.values()),
    ids=list(CASES),
)
def test_drake_growth_matches_sampled_root(
    cfg, environment, duration, start, step, order, unstable
):
    fit, root, n_unstable = simulated_and_predicted_mode(
        cfg, environment, duration, start, step, order
    )
    if unstable is not None:
        assert n_unstable == unstable
    assert (fit.real > 0) == (root.real > 0) == (n_unstable > 0)
    # issue 13's bounds: σ to 2 %, ω to 0.5 % (ω = 0 for a real root)
    assert abs(fit.real - root.real) <= 0.02 * abs(root.real), (fit, root)
    assert abs(fit.imag - root.imag) <= 0.005 * max(abs(root.imag), abs(root.real)), (
        fit,
        root,
    )


def test_ideal_delay_robust_toc_verdict_agrees_with_drake():
    """The ideal preset (5.9)+(5.14) at Td = 0.1 s: the sampled analysis and Drake agree.

    With the realisation of today, the continuous filtered loop is stable but the
    sampled loop has a real negative eigenvalue |z| ≈ 13 (a mode at the sampling
    limit, issue 14's artefact) and Drake diverges within 0.05 s; once the
    realisation is fixed both must say stable. Either way the verdicts match.
    """
    cfg = TeleoperationConfig(architecture="delay_robust_toc", delay=0.1, intent=None)
    diagram, handles = MakeTeleoperationDiagram(cfg, duration=0.5)
    res = simulate(diagram, handles, 0.5, initial_state={"master": [1e-3, 0.0]})
    pred = closed_loop_roots(
        handles.architecture, OPERATOR, 0.0, cfg.delay, time_step=cfg.time_step
    )
    assert (res.status == "unstable") == (pred.unstable > 0), (
        res.message,
        pred.roots[:2],
    )
    assert (
        closed_loop_roots(handles.architecture, OPERATOR, 0.0, cfg.delay).unstable == 0
    )
