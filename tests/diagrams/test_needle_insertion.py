"""The needle insertion diagram (thesis Fig. 8.5): structure, straight and bevel paths, cuts.

Simulations are short (≤ 1.2 s) on the small default mesh; the tip starts
1 mm above the tissue.
"""

import numpy as np
import pytest

from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz
from teleop_drake.diagrams.needle_insertion import (
    MakeNeedleInsertionDiagram,
    NeedleInsertionConfig,
    TissueBlockConfig,
    simulate_insertion,
)
from teleop_drake.systems.needle import NeedleConfig
from teleop_drake.systems.needle_control import TipTargetingConfig
from teleop_drake.systems.needle_cut_state import NODE_STATUS
from teleop_drake.systems.needle_forces import BevelTipConfig
from teleop_drake.systems.needle_tissue import SUMMARY_FIELDS, InteractionConfig

GAP = 1e-3  # m, tip above the surface at t = 0 (surface 5 mm below the tip at α = 0)


def config(kind="bevel", side=1, rigid=False, coupling="static", **tissue):
    return NeedleInsertionConfig(
        needle=NeedleConfig(rigid=rigid),
        tissue=TissueBlockConfig(**tissue),
        interaction=InteractionConfig(
            tip=BevelTipConfig(kind=kind, side=side), coupling=coupling
        ),
        controller=TipTargetingConfig(insertion_speed=0.02),
        initial_insertion=0.005 - GAP,
    )


@pytest.fixture(scope="module")
def rigid_symmetric():
    return simulate_insertion(config("symmetric", rigid=True, ny=21), 1.0)


@pytest.fixture(scope="module")
def bevel_runs():
    return {
        side: simulate_insertion(config("bevel", side=side), 0.8) for side in (1, -1)
    }


def test_structure_and_ports():
    diagram, h = MakeNeedleInsertionDiagram(config())
    names = [s.get_name() for s in diagram.GetSystems()]
    for n in ("needle_plant", "interaction", "controller", "pose_sensor"):
        assert n in names, f"{n} missing from {names}"
    outputs = [
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    ]
    assert outputs == [
        "needle_state",
        "tip_pose",
        "base_pose",
        "tissue_displacement",
        "interaction",
        "actuation",
        "cut_state",
    ]
    assert diagram.GetOutputPort("tissue_displacement").size() == h.tissue.n_dofs
    assert diagram.GetOutputPort("interaction").size() == len(SUMMARY_FIELDS)
    assert h.time_step == 1e-3
    assert h.tissue.mesh.n_nodes == 99
    # the cut path is the free part of the insertion line, top first
    y = h.tissue.mesh.nodes[h.path_nodes, 1]
    assert np.all(np.diff(y) < 0) and np.allclose(
        h.tissue.mesh.nodes[h.path_nodes, 0], 0.0
    )
    ctx = diagram.CreateDefaultContext()
    q = h.plant.GetPositions(h.plant.GetMyContextFromRoot(ctx))
    assert q[0] == pytest.approx(0.005 - GAP)


def test_insertion_needle_has_joints_inside_the_tissue():
    """The studies' insertion needle: the thesis EI in 15 links of 10 mm, with a hub."""
    from teleop_drake.diagrams.needle_insertion import insertion_needle
    from teleop_drake.systems.needle_presets import flexural_rigidity

    assert NeedleInsertionConfig().needle == NeedleConfig(), (
        "the config keeps the thesis preset"
    )
    needle = insertion_needle()
    assert flexural_rigidity(needle) == pytest.approx(
        flexural_rigidity(NeedleConfig()), rel=1e-14
    )
    # pseudo joints k L from the tip: three within a 35 mm insertion
    inside = [
        k * needle.link_length
        for k in range(1, needle.n_links)
        if k * needle.link_length < 0.035
    ]
    assert len(inside) == 3 and needle.hub_inertia > 0.0


def test_large_mesh_option():
    _, h = MakeNeedleInsertionDiagram(config(nx=21, ny=25))
    assert h.tissue.mesh.n_nodes == 525


def test_config_validation():
    with pytest.raises(ValueError, match="nx"):
        MakeNeedleInsertionDiagram(config(nx=10))
    with pytest.raises(ValueError, match="fixed_sides"):
        MakeNeedleInsertionDiagram(config(fixed_sides=["front"]))
    with pytest.raises(ValueError, match="duration"):
        simulate_insertion(config(), 0.0)


def test_graphviz(tmp_path):
    diagram, _ = MakeNeedleInsertionDiagram(config())
    (p,) = WriteDiagramGraphviz(diagram, tmp_path / "needle.dot")
    text = p.read_text()
    assert (
        text.startswith("digraph")
        and "interaction" in text
        and "generalized_force" in text
    )


def test_rigid_needle_straight_path(rigid_symmetric):
    r = rigid_symmetric
    assert r.status == "completed", r.message
    # mirror-symmetric mesh and tip: every lateral force is round-off
    assert np.abs(r.tip[0]).max() < 1e-12
    assert np.abs(r.tip[2]).max() < 1e-12
    # rigid kinematics: tip y = −n L − α exactly
    np.testing.assert_allclose(r.tip[1], -0.15 - r.q[0], atol=1e-15)
    # the ramp is tracked: 20 mm/s, the PD error stays below 0.2 mm
    ramp = 0.005 - GAP + 0.02 * r.t
    assert np.abs(r.q[0] - ramp).max() < 2e-4
    # deep in the tissue the bevel face is fully embedded: ℓ = b cos λ
    tip = BevelTipConfig()
    assert r.interaction[
        SUMMARY_FIELDS.index("bevel_embedded_length"), -1
    ] == pytest.approx(tip.edge_b * np.cos(tip.bevel_angle), rel=1e-12)


def test_cut_sequence_in_order(rigid_symmetric):
    r = rigid_symmetric
    idx = [k for _, k in r.cut_sequence]
    times = [t for t, _ in r.cut_sequence]
    assert len(idx) >= 5, idx
    assert idx == list(range(len(idx))), "nodes are cut top-down, none skipped"
    assert np.all(np.diff(times) > 0)
    stick = r.interaction[SUMMARY_FIELDS.index("stick_node")]
    engaged = stick[stick >= 0]
    assert np.all(np.diff(engaged) >= 0), "the tip node only advances"
    cut_count = r.interaction[SUMMARY_FIELDS.index("cut_count")]
    assert np.all(np.diff(cut_count) >= 0) and cut_count[-1] == len(idx)
    # each cut happens when the tip push reached F_cut (detected within one 1 ms period)
    axial = r.interaction[SUMMARY_FIELDS.index("tip_axial_force")]
    for t, _ in r.cut_sequence:
        i = np.searchsorted(r.t, t)
        assert axial[i - 1] > 0.9 * 0.05


def test_bevel_deflects_towards_its_side(bevel_runs):
    plus, minus = bevel_runs[1], bevel_runs[-1]
    assert plus.status == minus.status == "completed"
    assert plus.tip[0, -1] > 1e-6, "side=+1 pushes the tip towards +n = world +x"
    assert minus.tip[0, -1] < -1e-6
    # mirror images: the mesh is symmetric about x = 0 (integrator round-off only)
    np.testing.assert_allclose(
        minus.tip[0], -plus.tip[0], rtol=1e-6, atol=1e-9 * np.abs(plus.tip[0]).max()
    )


def test_symmetric_flexible_is_straight():
    r = simulate_insertion(config("symmetric"), 0.6)
    assert r.status == "completed"
    assert np.abs(r.tip[0]).max() < 1e-12 and np.abs(r.q[2:]).max() < 1e-10


def test_deterministic():
    a = simulate_insertion(config("bevel"), 0.4)
    b = simulate_insertion(config("bevel"), 0.4)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.interaction, b.interaction)
    np.testing.assert_array_equal(a.displacement, b.displacement)


@pytest.mark.slow
def test_dynamic_coupling_close_to_static():
    """Quasi-static insertion: the dynamic tissue follows the static one (slow test)."""
    s = simulate_insertion(config("bevel"), 0.8)
    d = simulate_insertion(config("bevel", coupling="dynamic"), 0.8)
    assert d.status == "completed", d.message
    assert [k for _, k in d.cut_sequence] == [k for _, k in s.cut_sequence]
    # lateral deflection within 20 % (tissue inertia and damping c = 0.2 act in dynamic mode)
    assert d.tip[0, -1] == pytest.approx(s.tip[0, -1], rel=0.2)


def test_snapshots_and_node_status(bevel_runs):
    r = bevel_runs[1]
    assert r.displacement.shape[0] == 2 * 99
    assert r.snapshot_t.size == int(0.8 / 0.05) + 1
    # the bevel (side +1) pushes the needle and the cut channel towards +x
    u = r.displacement.reshape(-1, 2, r.snapshot_t.size)
    cut = [k for _, k in r.cut_sequence]
    assert np.all(u[r.path_nodes[cut], 0, -1] > 0)
    status = r.interaction[SUMMARY_FIELDS.index("cut_count"), -1]
    assert status == len(r.cut_sequence) and NODE_STATUS["cut"] == 2


def test_diverging_run_is_a_result():
    """A base-angle damping above the sampled bound 2 I_1 / T (class notes) diverges."""
    cfg = config("bevel")
    cfg.controller.angle_damping = 5e-3  # > 1.25e-3 N·m·s/rad at 1 kHz
    r = simulate_insertion(cfg, 1.0)
    assert r.status == "unstable"
    assert r.message.startswith("unstable at t = ")
    assert r.t[-1] < 1.0 and np.all(np.isfinite(r.q))


def test_config_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    cfg = yaml_load_typed(
        schema=NeedleInsertionConfig,
        data="""
        initial_insertion: 0.004
        tissue: {nx: 11, ny: 13, fixed_sides: [bottom, left],
                 material: {youngs_modulus: 30000.0}}
        interaction: {coupling: dynamic, tip: {kind: symmetric, side: -1}}
        controller: {target: [0.001, -0.2]}
        needle: {rigid: true}
    """,
    )
    assert cfg.tissue.material.youngs_modulus == 30000.0 and cfg.needle.rigid
    _, h = MakeNeedleInsertionDiagram(cfg)
    assert h.tissue.mesh.n_nodes == 143 and h.interaction.coupling == "dynamic"
    assert h.plant.num_positions() == 2


def test_meshcat_scene_holds_the_needle_and_the_tissue():
    """Headless Meshcat (a local server, no browser): the scene paths exist after a run."""
    from pydrake.geometry import Meshcat

    from teleop_drake.needle_live import watch_insertion
    from teleop_drake.systems.needle_meshcat import TISSUE_PATHS

    meshcat = Meshcat()
    cfg = config("bevel", coupling="dynamic")
    _, handles, sim = watch_insertion(cfg, 0.12, meshcat=meshcat, realtime_rate=0.0)
    assert handles.meshcat is meshcat
    assert sim.get_context().get_time() == pytest.approx(0.12)
    links = [
        f"/drake/visualizer/rp2r_needle/link{k + 1}" for k in range(cfg.needle.n_links)
    ]
    for path in links + ["/drake/visualizer/rp2r_needle/carriage"]:
        assert meshcat.HasPath(path), path
    for path in TISSUE_PATHS:
        assert meshcat.HasPath(f"/drake/{path}"), path


def test_needle_command_prints_a_summary(capsys):
    from teleop_drake.cli import main

    assert main(["needle", "--duration", "0.05", "--nx", "9", "--ny", "11"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("completed after 0.05 s (static coupling, 99 nodes)")
    assert main(["needle", "--duration", "-1"]) == 2
    assert "--duration must be finite and > 0 s" in capsys.readouterr().err
