"""The live view's tunable blocks, settings, margin and run (no browser; see test_live_browser)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.geometry import Meshcat

from teleop_drake.cli import main
from teleop_drake.diagrams.live import (
    LiveOptions,
    MakeLiveTeleoperationDiagram,
    MarginCache,
    _config_with,
    apply_settings,
    read_settings,
    stability_margin,
)
from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    MakeTeleoperationDiagram,
    four_channel_architecture,
)
from teleop_drake.live import run_live
from teleop_drake.scenario import load_scenario
from teleop_drake.systems.communication import VariableDelayLine
from teleop_drake.systems.controllers import (
    MakeFourChannelController,
    TunableFourChannelController,
)
from teleop_drake.systems.ports import unnamed_ports
from teleop_drake.systems.visualization import (
    AT_RISK,
    SCENE_PATHS,
    STABLE,
    UNKNOWN,
    MeshcatSceneConfig,
    TeleoperationMeshcatVisualizer,
    margin_colour,
)
from teleop_drake.twoport.bias import ImpedanceBox, is_bias
from teleop_drake.twoport.fourchannel import four_channel_network

T = 1e-3


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


@pytest.fixture(scope="module")
def wall():
    """The shipped position–position scenario against a Kelvin–Voigt wall, Td = 5 ms."""
    return load_scenario("kelvin_voigt_wall")


def _step(system, context):
    """One periodic discrete update of ``system`` in place (no Simulator)."""
    new = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(new.get_vector().CopyToVector())


def test_variable_delay_line_delays_by_the_parameter_and_switches_exactly():
    line = VariableDelayLine(T, 8, delay_steps=3)
    ctx = line.CreateDefaultContext()
    out = []
    for k in range(20):
        if k == 10:
            assert line.set_delay(ctx, 5 * T) == 5
        line.get_input_port(0).FixValue(ctx, [float(k)])
        line.get_input_port(1).FixValue(ctx, [-float(k)])
        out.append(
            (line.get_output_port(0).Eval(ctx)[0], line.get_output_port(1).Eval(ctx)[0])
        )
        _step(line, ctx)
    # u_{k−N} at t_k (0 before the first sample arrives), N = 3 then 5: the
    # buffer kept every sample, so the switch is exact from the next read on
    want = [max(k - (3 if k < 10 else 5), 0) for k in range(20)]
    assert [o[0] for o in out] == want
    assert [o[1] for o in out] == [-w for w in want]
    line.set_delay(ctx, 0.0)
    assert line.get_output_port(0).Eval(ctx)[0] == 19.0  # N = 0: a wire


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_delay_steps": 0}, "max_delay_steps"),
        (
            {"max_delay_steps": 4, "delay_steps": 5},
            r"delay_steps must be an integer in \[0, 4\]",
        ),
    ],
)
def test_variable_delay_line_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VariableDelayLine(T, **kwargs)


def test_variable_delay_line_bad_delay():
    line = VariableDelayLine(T, 4)
    ctx = line.CreateDefaultContext()
    with pytest.raises(ValueError, match=r"delay_sec must be ≤ 0.004 s"):
        line.set_delay(ctx, 5 * T)
    with pytest.raises(ValueError, match="integer multiple"):
        line.set_delay(ctx, 1.5 * T)


def test_tunable_controller_step_equals_the_linear_system(wall, rng):
    arch = four_channel_architecture(wall)
    law = MakeFourChannelController(arch, "slave", T)
    ctl = TunableFourChannelController(law)
    c1, c2 = ctl.CreateDefaultContext(), law.CreateDefaultContext()
    z, u = rng.standard_normal(law.A().shape[0]), rng.standard_normal(4)
    c1.SetDiscreteState(z)
    c2.SetDiscreteState(z)
    for i in range(4):
        ctl.get_input_port(i).FixValue(c1, [u[i]])
    law.get_input_port().FixValue(c2, u)
    a = ctl.EvalUniquePeriodicDiscreteUpdate(c1).get_vector().CopyToVector()
    b = law.EvalUniquePeriodicDiscreteUpdate(c2).get_vector().CopyToVector()
    # the same sum of a few O(1) products, in another order: a few ulps
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    assert (
        ctl.get_output_port().Eval(c1)[0] == law.get_output_port().Eval(c2)[0] == z[-1]
    )


def test_tunable_controller_takes_new_gains_and_refuses_another_order(wall):
    ctl = TunableFourChannelController(
        MakeFourChannelController(four_channel_architecture(wall), "master", T)
    )
    ctx = ctl.CreateDefaultContext()
    new = MakeFourChannelController(
        four_channel_architecture(replace(wall, cm_gains=[7.0, 50.0])), "master", T
    )
    ctl.set_law(ctx, new)
    np.testing.assert_array_equal(
        ctx.get_numeric_parameter(0).get_value(), np.hstack([new.A(), new.B()]).ravel()
    )
    other = MakeFourChannelController(
        four_channel_architecture(replace(wall, architecture="toc")), "master", T
    )
    assert other.A().shape != new.A().shape
    with pytest.raises(ValueError, match="order is fixed"):
        ctl.set_law(ctx, other)


def test_live_blocks_reproduce_the_default_diagram(wall, meshcat):
    default = simulate(*MakeTeleoperationDiagram(wall, 1.0), 1.0)
    # only the delay line swapped: copies of the same samples, bit for bit
    lines = simulate(
        *MakeTeleoperationDiagram(
            wall,
            1.0,
            measurement_channel=lambda b, d, t, name: b.AddNamedSystem(
                name, VariableDelayLine(t, 50, round(d / t))
            ),
        ),
        1.0,
    )
    for name, sig in default.signals.items():
        np.testing.assert_array_equal(
            lines.signals[name].values, sig.values, err_msg=name
        )
    # the whole live diagram at the scenario's settings: numpy's products in
    # place of Eigen's in the controllers, round-off only (measured ≤ 1.3e-13
    # of each signal's peak over 2 s on the shipped scenarios; 1e-11 leaves 75×)
    diagram, handles = MakeLiveTeleoperationDiagram(wall, meshcat, 1.0)
    teleoperation = diagram.GetSubsystemByName("teleoperation")
    for system in diagram.GetSystems() + teleoperation.GetSystems():
        assert unnamed_ports(system) == [], system.get_name()
    live = simulate(diagram, handles.teleoperation, 1.0)
    for name, sig in default.signals.items():
        np.testing.assert_allclose(
            live.signals[name].values,
            sig.values,
            rtol=0,
            atol=1e-11 * np.abs(sig.values).max(),
            err_msg=name,
        )


def test_apply_and_read_settings_round_trip(wall, meshcat):
    diagram, handles = MakeLiveTeleoperationDiagram(wall, meshcat, 1.0)
    ctx = diagram.CreateDefaultContext()
    handles.teleoperation.initialize_context(ctx)
    assert read_settings(handles, ctx) == pytest.approx(
        {"delay": 0.005, "stiffness": 2000.0, "damping": 5.0}
    )
    cfg = apply_settings(
        handles,
        ctx,
        {"delay": 0.12, "stiffness": 3500.0, "damping": 8.0, "cs_kp": 40.0},
    )
    assert read_settings(handles, ctx) == pytest.approx(
        {"delay": 0.12, "stiffness": 3500.0, "damping": 8.0}
    )
    assert cfg.cs_gains == [3.72, 40.0] and cfg.cm_gains == [3.65, 28.1]
    law = MakeFourChannelController(four_channel_architecture(cfg), "slave", T)
    ctl = handles.controllers["slave"]
    np.testing.assert_array_equal(
        ctl.GetMyContextFromRoot(ctx).get_numeric_parameter(0).get_value(),
        np.hstack([law.A(), law.B()]).ravel(),
    )


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"delay": 0.3}, r"delay_sec must be ≤ 0.2 s"),
        ({"stiffness": -1.0}, "stiffness"),
        ({"mass": 1.0}, "settings must be keys of"),
    ],
)
def test_apply_settings_bad_input(wall, meshcat, settings, match):
    diagram, handles = MakeLiveTeleoperationDiagram(wall, meshcat, 1.0)
    with pytest.raises(ValueError, match=match):
        apply_settings(handles, diagram.CreateDefaultContext(), settings)


def test_live_diagram_bad_options(wall, meshcat):
    with pytest.raises(ValueError, match="max_delay must be ≥ delay"):
        MakeLiveTeleoperationDiagram(wall, meshcat, 1.0, LiveOptions(max_delay=0.002))
    with pytest.raises(
        ValueError, match="scene.publish_period must be a positive multiple"
    ):
        MakeLiveTeleoperationDiagram(
            wall,
            meshcat,
            1.0,
            LiveOptions(scene=MeshcatSceneConfig(publish_period=1 / 30)),
        )
    with pytest.raises(ValueError, match="environment.kind = 'port'"):
        MakeLiveTeleoperationDiagram(
            replace(wall, environment=replace(wall.environment, kind="port")), meshcat
        )


@pytest.mark.parametrize(
    "delay, damping, stiffness",
    [
        (0.05, 0.0, 2000.0),
        (0.05, 0.0, 38_000.0),
        (0.005, 5.0, 2000.0),
        (0.005, 0.0, 44_400.0),
    ],
)
def test_margin_agrees_with_the_offline_bias_test(wall, delay, damping, stiffness):
    # released hand (P = 0): with Td = 50 ms and no wall damping the position–
    # position loop is BIAS only up to K ≈ 3.8e4 N/m, so both verdicts occur
    cfg = _config_with(
        replace(wall, operator=replace(wall.operator, holding=False)),
        {"delay": delay, "damping": damping, "stiffness": stiffness},
    )
    cache = MarginCache(LiveOptions().margin_band)
    margin = stability_margin(cfg, [0.02, 0.0], cache)
    tp = four_channel_network(
        cache.evaluator(cfg).omega, four_channel_architecture(cfg)
    )
    box = ImpedanceBox(damping=(damping, damping), stiffness=(stiffness, stiffness))
    assert (margin >= -1e-9) == is_bias(tp, box)
    assert margin_colour(margin) is (STABLE if is_bias(tp, box) else AT_RISK)


def test_margin_colour_thresholds():
    assert margin_colour(0.0) is STABLE and margin_colour(-1e-9) is STABLE
    assert margin_colour(-2e-9) is AT_RISK and margin_colour(math.nan) is UNKNOWN


def test_visualizer_bad_params(meshcat):
    with pytest.raises(ValueError, match="publish_period must be finite and > 0"):
        TeleoperationMeshcatVisualizer(meshcat, MeshcatSceneConfig(publish_period=0.0))
    with pytest.raises(ValueError, match="wall_position"):
        TeleoperationMeshcatVisualizer(
            meshcat, MeshcatSceneConfig(wall_position=math.inf)
        )


def test_run_live_draws_the_scene_and_ends(wall, meshcat):
    lines = []
    run = run_live(
        wall, meshcat=meshcat, duration=0.2, realtime_rate=50.0, log=lines.append
    )
    assert (
        run.message == ""
        and run.simulator.get_context().get_time() == pytest.approx(0.2)
    )
    for path in SCENE_PATHS:
        assert meshcat.HasPath(path), path
    assert math.isfinite(run.margin) and run.margin >= 0  # P = 5 N·s/m, Td = 5 ms: BIAS
    assert lines[0].startswith(f"live view at {meshcat.web_url()}")
    assert "delay" in lines[0] and "cs_kp" in lines[0]


def test_run_live_reports_divergence(wall, meshcat):
    # force feedback without its filter diverges within a second (TeleoperationConfig docs)
    cfg = replace(load_scenario("free_motion"), force_filter_tau=0.0)
    run = run_live(
        cfg, meshcat=meshcat, duration=3.0, realtime_rate=50.0, log=lambda m: None
    )
    assert run.message.startswith("unstable at t = ")


def test_run_live_bad_input(wall, meshcat):
    with pytest.raises(ValueError, match="duration must be finite and > 0"):
        run_live(wall, meshcat=meshcat, duration=-1.0)
    with pytest.raises(ValueError, match="realtime_rate"):
        run_live(wall, meshcat=meshcat, duration=1.0, realtime_rate=0.0)


def test_cli_live(capsys):
    assert main(["live", "kelvin_voigt_wall", "--duration", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "live view at http://" in out and "done at t = 0.1 s" in out
    assert main(["live", "kelvin_voigt_wall", "--duration", "nan"]) == 2
    assert main(["live", "kelvin_voigt_wall", "--port", "0"]) == 2
    assert main(["live"]) == 2
