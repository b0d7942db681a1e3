"""The ch8 experiment in quick mode: four insertions, claims, figures, the controllability hook."""

import itertools
import math

import pytest
from teleop_drake.experiments import ch8_needle_insertion as ch8

IDS = [
    "ch8.bevel_deflects",
    "ch8.symmetric_tip_straight",
    "ch8.rigid_straight_path",
    "ch8.flexible_bends_more",
    "ch8.cuts_in_order",
]
STEERING_IDS = [
    "ch8.curvature_radius",
    "ch8.puncture_offset_share",
    "ch8.withdrawal_face_load",
]
CONTROLLABILITY_IDS = [
    "ch8.rigid_controllable",
    "ch8.flexible_linear_rank",
    "ch8.flexible_nonlinear_rank",
    "ch8.controllability_condition_number",
]


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch8")
    return out, ch8.reproduce(out, quick=True, progress=lambda m: None)


def test_claims(output):
    _, res = output
    claims = {c.id: c for c in res.claims}
    assert list(claims) == IDS + STEERING_IDS + CONTROLLABILITY_IDS
    for c in (claims[i] for i in IDS):
        assert c.note and math.isfinite(c.value)
        assert c.status == "reproduced", (c.id, c.value, c.note)
    # the bevel (side +1) deflects towards +x by micrometres; straight paths are round-off
    assert 1e-6 < claims["ch8.bevel_deflects"].value < 1e-3
    # round-off amplified by the 15-link chain (claim note): nanometres at most
    assert claims["ch8.symmetric_tip_straight"].value < 1e-7
    assert claims["ch8.rigid_straight_path"].value < 1e-12
    assert claims["ch8.flexible_bends_more"].value > 1.0
    # Steering (pinned bands of this model, the same window 2–10 mm in quick and
    # full mode; see the claims' notes): inside the tissue the path curves
    # towards the bevel with R inside the literature's 0.2–2 m (quick mesh
    # 1.84 m, full mesh 1.53 m: the band spans both), but most of the
    # deflection is the puncture offset (Q over the entry node's lateral
    # stiffness; 0.76 on both meshes), far above the (2 mm/10 mm)² of constant
    # curvature: an honest "differs".
    radius = claims["ch8.curvature_radius"]
    assert 1.0 < radius.value < 2.0 and radius.status == "reproduced", radius.note
    share = claims["ch8.puncture_offset_share"]
    assert 0.6 < share.value < 0.9 and share.status == "differs", share.note
    # withdrawn by more than b cos λ: no face load at all (exact)
    face = claims["ch8.withdrawal_face_load"]
    assert face.value == 0.0 and face.status == "reproduced", face.note
    # Controllability (§8.5.2, §8.7.2): the rigid distribution has rank 4; the
    # scaled linear rank is full (8) so the thesis's "< 8" differs; the CNL
    # (8.23) is structurally ≤ 6 so its "< 8" reproduces; the raw SI condition
    # number is far above the thesis's 1e16 (units, not controllability).
    assert claims["ch8.rigid_controllable"].value == 4
    assert claims["ch8.rigid_controllable"].status == "reproduced"
    assert claims["ch8.flexible_linear_rank"].value == 8
    assert claims["ch8.flexible_linear_rank"].status == "differs"
    assert claims["ch8.flexible_nonlinear_rank"].value == 6
    assert claims["ch8.flexible_nonlinear_rank"].status == "reproduced"
    assert claims["ch8.controllability_condition_number"].value > 1e16


def test_figures_and_results(output):
    out, res = output
    names = {p.name for p, _ in res.figures}
    assert names == {
        "fig8_tip_paths.png",
        "fig8_insertion_force.png",
        "fig8_tissue_deformation.png",
        "fig8_controllability.png",
        "fig8_steering.png",
        "fig8_withdrawal.png",
    }
    assert all(p.parent == out and p.stat().st_size > 10_000 for p, _ in res.figures)
    runs = res.results["insertion"]
    assert set(runs) == set(ch8.RUNS) | {"withdrawal"}
    assert res.results["steering_studies"] == [], "the sweeps are full mode only"
    assert all(r["status"] == "completed" for r in runs.values())
    ctrl = res.results["controllability"]
    assert ctrl["rigid_symbolic_rank"] == 4
    # nominal + 19 one-at-a-time deviations + the push path
    assert len(ctrl["points"]) >= 20 and ctrl["points"][0]["label"] == "nominal"


def test_run_config_variants():
    cfg = ch8.Ch8Config()
    c = ch8.run_config(cfg, "rigid_bevel", quick=False)
    assert c.needle.rigid and c.interaction.tip.kind == "bevel"
    assert c.tissue.nx * c.tissue.ny >= 500
    assert not cfg.base.needle.rigid, "the base config is not modified"
    # the default needle puts three pseudo joints inside the 35 mm full insertion
    needle = c.needle
    assert sum(k * needle.link_length < 0.035 for k in range(1, needle.n_links)) == 3
    # the controllability study keeps the thesis's 3-link needle
    assert cfg.controllability_needle.n_links == 3
    studies = ch8.study_configs(cfg)
    assert {
        "study_base",
        "thesis_3_links",
        "bevel_15deg",
        "bevel_45deg",
        "stiffness_x0.5",
        "stiffness_x2",
    } == set(studies)
    # the studies run on the quick mesh, long enough to reach the steering window
    quick_base = ch8.run_config(cfg, "flexible_bevel", quick=True)
    assert studies["study_base"] == quick_base
    needle = quick_base.needle
    gap = (
        -needle.n_links * needle.link_length
        - quick_base.initial_insertion
        - quick_base.tissue.surface
    )
    reach = cfg.study_duration * quick_base.controller.insertion_speed - gap
    assert reach >= ch8.STEERING_DEPTH and cfg.quick_duration == cfg.study_duration
    # the physical steel needle is opt-in
    physical = ch8.study_configs(ch8.Ch8Config(physical_gauge="22G"))
    assert set(physical) == set(studies) | {"physical_22G"}
    assert physical["physical_22G"].needle.n_links == quick_base.needle.n_links
    w, duration = ch8.withdrawal_config(cfg, quick=True)
    assert w.controller.withdrawal_depth > w.controller.insertion_depth
    assert duration * w.controller.insertion_speed > 2 * w.controller.insertion_depth


@pytest.mark.slow
def test_full_mode_same_verdicts(output, tmp_path):
    """Full mode (525-node mesh, 35 mm, the studies) gives every quick-mode status."""
    _, quick = output
    full = ch8.reproduce(tmp_path, quick=False, progress=lambda m: None)
    q = {c.id: c.status for c in quick.claims}
    f = {c.id: c for c in full.claims}
    assert {i: f[i].status for i in q} == q
    # the steering window is the same in both modes; the finer mesh gives a
    # tighter radius (1.53 vs 1.84 m), inside the same band
    assert 1.0 < f["ch8.curvature_radius"].value < 2.0
    assert 0.6 < f["ch8.puncture_offset_share"].value < 0.9
    # the sweeps: study base on the quick mesh, two bevel angles, two stiffnesses
    rows = full.results["steering_studies"]
    assert sorted(k for k, _, _ in rows) == ["bevel"] * 3 + ["stiffness"] * 3
    # the literature's trends (measured κ: λ 15/30/45° → 0.93/0.54/0.36 1/m,
    # stiffness ×0.5/1/2 → 0.32/0.54/0.80 1/m; neighbours differ by ≥ 30 %):
    # a sharper bevel and a stiffer tissue curve more
    for kind, sign in (("bevel", -1.0), ("stiffness", 1.0)):
        kappa = [k for _, k in sorted((v, k) for kd, v, k in rows if kd == kind)]
        assert all(sign * (b - a) > 0.0 for a, b in itertools.pairwise(kappa)), (
            kind,
            kappa,
        )
    mesh = full.results["mesh_check"]
    assert mesh["nodes"] == [525, 189]
    # the study mesh's curvature lies within 25 % of the full mesh's (measured 17 %)
    assert abs(mesh["curvature"][1] / mesh["curvature"][0] - 1.0) < 0.25
