"""Scenario files (YAML TeleoperationConfigs) and the `simulate` / `analyze` commands."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from teleop_drake.cli import main
from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    EnvironmentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.scenario import (
    ScenarioError,
    analyze_scenario,
    load_scenario,
    save_scenario,
    shipped_scenarios,
)
from teleop_drake.twoport import fourchannel as fc

SHIPPED = shipped_scenarios()


def _time_domain_takes_four_channel():
    """Whether the diagrams accept a FourChannel architecture (the "ports" half of issue 12)."""
    try:
        four_channel_architecture(load_scenario("custom_position_force"))
    except TypeError:
        return False
    return True


needs_custom_controllers = pytest.mark.skipif(
    not _time_domain_takes_four_channel(),
    reason="the diagrams do not take a FourChannel architecture yet (issue 12, part 1)",
)


def custom(cfg):
    """``cfg`` on a hand-built FourChannel: skip the custom scenario until the diagrams take it."""
    if (
        isinstance(cfg.architecture, fc.FourChannel)
        and not _time_domain_takes_four_channel()
    ):
        pytest.skip(
            "the diagrams do not take a FourChannel architecture yet (issue 12, part 1)"
        )
    return cfg


def test_shipped_scenarios_are_installed():
    assert {
        "free_motion",
        "kelvin_voigt_wall",
        "hunt_crossley_contact",
        "custom_position_force",
    } <= set(SHIPPED)
    assert isinstance(
        load_scenario("custom_position_force").architecture, fc.FourChannel
    )


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_scenario_round_trip(name, tmp_path):
    cfg = load_scenario(SHIPPED[name])
    save_scenario(cfg, tmp_path / "again.yaml")
    assert load_scenario(tmp_path / "again.yaml") == cfg


def test_none_intent_survives_the_round_trip(tmp_path):
    cfg = TeleoperationConfig(intent=None)
    assert "intent" not in yaml_dump_typed(cfg)  # Drake omits None ...
    assert load_scenario(data=save_scenario(cfg)).intent is None  # ... we write `null`


@pytest.mark.parametrize(
    "arch", ["toc", "position_position", "delay_robust_toc_nonideal"]
)
def test_four_channel_yaml_round_trip_is_equal(arch):
    cfg = TeleoperationConfig(architecture=arch, delay=0.01)
    preset = four_channel_architecture(cfg)
    back = yaml_load_typed(schema=fc.FourChannel, data=yaml_dump_typed(preset))
    assert back == preset and back.name == preset.name
    for key in fc.BLOCKS:  # the coefficients are written with repr precision: exact
        np.testing.assert_array_equal(getattr(back, key).num, getattr(preset, key).num)


def test_yaml_round_trip_gives_the_same_run():
    cfg = TeleoperationConfig(
        delay=0.01,
        environment=EnvironmentConfig(
            kind="kelvin_voigt", stiffness=2000.0, damping=5.0, wall_position=0.018
        ),
    )
    loaded = load_scenario(data=save_scenario(cfg))
    a = simulate(*MakeTeleoperationDiagram(cfg, duration=0.5), 0.5)
    b = simulate(*MakeTeleoperationDiagram(loaded, duration=0.5), 0.5)
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name].values, b.signals[name].values)


@needs_custom_controllers
def test_custom_four_channel_equal_to_a_preset_runs_bit_identically():
    """The shipped custom law is the force-position preset with its gains (issue 12, Done when)."""
    custom_cfg = load_scenario("custom_position_force")
    preset = replace(
        custom_cfg,
        architecture="force_position",
        cm_gains=[5.0, 100.0],
        cs_gains=[40.0, 800.0],
    )
    a = simulate(*MakeTeleoperationDiagram(custom_cfg, duration=0.5), 0.5)
    b = simulate(*MakeTeleoperationDiagram(preset, duration=0.5), 0.5)
    c = simulate(
        *MakeTeleoperationDiagram(
            load_scenario(data=save_scenario(custom_cfg)), duration=0.5
        ),
        0.5,
    )
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name].values, b.signals[name].values)
        np.testing.assert_array_equal(a.signals[name].values, c.signals[name].values)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_cli_simulate_every_shipped_scenario(name, tmp_path, capsys):
    custom(load_scenario(name))
    out = tmp_path / "run"
    assert (
        main(
            [
                "simulate",
                name,
                "--out",
                str(out),
                "--duration",
                "0.5",
                "--graphviz",
                str(tmp_path / "g.dot"),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out.splitlines()
    with (out / "signals.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[1][0] == "t [s]" and len(rows) - 2 == 501  # samples 0 … 0.5 s at 1 kHz
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["t_end"] == 0.5
    assert printed[-1] == f"completed: {summary['verdict']}"
    for f in ("signals.png", "diagram.dot", "scenario.yaml"):
        assert (out / f).stat().st_size > 0
    assert (tmp_path / "g.dot").read_text().startswith("digraph")
    assert load_scenario(out / "scenario.yaml") == load_scenario(name)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_cli_analyze_every_shipped_scenario(name, tmp_path):
    custom(load_scenario(name))
    assert main(["analyze", name, "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "analysis.json").read_text())
    assert {"eta", "mu_e", "mu_h", "bias", "z_width"} <= set(summary)
    assert (tmp_path / "analysis.png").stat().st_size > 0


def test_analysis_matches_the_two_port_library():
    """The summary is the library's numbers for the same FourChannel (no second model)."""
    cfg = load_scenario("kelvin_voigt_wall")
    summary, curves = analyze_scenario(cfg)
    tp = fc.four_channel_network(curves["omega"], four_channel_architecture(cfg))
    np.testing.assert_array_equal(curves["tp"].h, tp.h)
    assert summary["mu_e"]["min"] == float(np.min(curves["mu_e"]))
    assert summary["delay"] == cfg.delay


BAD = [
    ("stiffnes: 3\n", "stiffnes"),  # unknown key
    ("environment: {kind: kelvin_voigt, stifness: 3}\n", "environment.stifness"),
    ("delay: soon\n", "delay"),  # wrong type
    ("environment: {stiffness: [1, 2]}\n", "environment.stiffness"),
    (
        "architecture: !FourChannel {zm: {num: [1.0], den: [0.0]}}\n",
        "architecture.zm.den",
    ),
    ("architecture: !Controller {}\n", "architecture"),
    ("environment: {kind: wall}\n", "environment.kind"),  # invalid value
    ("architecture: telepathy\n", "architecture"),
]


@pytest.mark.parametrize(("text", "key"), BAD)
@pytest.mark.parametrize("command", ["simulate", "analyze"])
def test_cli_rejects_a_bad_scenario_naming_the_key(
    command, text, key, tmp_path, capsys
):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    assert (
        main(
            [
                command,
                str(bad),
                "--out",
                str(tmp_path / "out"),
                *(["--duration", "0.1"] if command == "simulate" else []),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("teleop-drake: bad scenario") and key in err, err
    assert not (tmp_path / "out").exists()


def test_load_errors():
    with pytest.raises(ScenarioError, match="no scenario file"):
        load_scenario("not_a_scenario")
    with pytest.raises(ScenarioError, match="key 'delay'"):
        load_scenario(data="delay: [1]\n")


def test_cli_list(capsys):
    assert main(["simulate", "--list"]) == 0
    assert "free_motion" in capsys.readouterr().out
    assert main(["simulate", "free_motion"]) == 2  # no --out


def test_old_key_names_its_new_name():
    """A scenario written before IntentConfig.frequency became frequency_hz fails and says so."""
    with pytest.raises(
        ScenarioError, match=r"key 'intent.frequency', renamed to 'intent.frequency_hz'"
    ):
        load_scenario(data="intent:\n  frequency: 0.5\n")
    assert (
        load_scenario(data="intent:\n  frequency_hz: 0.25\n").intent.frequency_hz
        == 0.25
    )
