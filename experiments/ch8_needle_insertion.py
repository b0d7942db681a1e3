"""Chapter 8: bevel-tip vs symmetric, flexible vs rigid needle insertion into an FE tissue block.

Model behaviour of §8.5–§8.6 (the thesis prints no numbers for these): the
RP2R needle of eq. (8.14) (:mod:`teleop_drake.systems.needle`) inserted at
10 mm/s into a uniform, mirror-symmetric FE block (plane-stress CST, lumped
``M``, ``C = 0.2 M``; static coupling, eq. (8.5)) through the stick–slip cut
model with bevel-tip forces (8.17)–(8.18), loaded over the embedded bevel
face, and shaft friction (8.15) (:mod:`teleop_drake.systems.needle_tissue`),
base held by the sampled PD of
:class:`~teleop_drake.systems.needle_control.TipTargetingController`. The
needle is the thesis's (``kb = 5000 µN·m/rad`` on 50 mm links, i.e.
``EI = 2.5e-4 N·m²``) in 15 links of 10 mm
(:func:`~teleop_drake.diagrams.needle_insertion.insertion_needle`), so
three pseudo joints are inside the tissue at 35 mm.

Four insertions — flexible/rigid × bevel/symmetric tip — and a withdrawal give:

* ``ch8.bevel_deflects``: the bevel tip deflects towards its sharp point
  (§8.6.3: the asymmetric tip forces "result in the needle bending during
  insertion"), by a computed amount, while the symmetric tip goes straight;
* ``ch8.symmetric_tip_straight`` and ``ch8.rigid_straight_path``: the
  straight paths (round-off only: every lateral force cancels by symmetry);
* ``ch8.flexible_bends_more``: the flexible needle deflects more than the
  rigid one at the same, stated base-angle PD (§8.6.1);
* ``ch8.cuts_in_order``: the stick–slip model cuts every node the tip
  passes, top-down (§8.5.1, §8.6.2);
* ``ch8.curvature_radius``: the radius of the tip path fitted inside the
  tissue (below the first 2 mm), against the 0.2–2 m that constant-curvature
  bevel steering gives in soft gels (§8.4.1, refs. [169], [88]), with the
  kinematic nonholonomic model (constant κ from the entry) fitted to the
  same run;
* ``ch8.puncture_offset_share``: the share of the final deflection made in
  the first 2 mm, against the constant-curvature share ``(2 mm / depth)²``;
* ``ch8.withdrawal_face_load``: the bevel face load once the tip has been
  withdrawn by more than the face length ``b cos λ`` (rigid bevel needle).

The steering claims analyse the path down to :data:`STEERING_DEPTH` in
both modes, so quick and full mode give the same verdicts. The full mode
adds the thesis's own 3 × 50 mm needle and the fitted curvature against
bevel angle and tissue stiffness, on the quick mesh to the same depth, with
the base run on both meshes as the sweeps' mesh check; a physical steel
needle (``kb = EI / L``) is opt-in (:attr:`Ch8Config.physical_gauge`).

Figures: tip paths, base rotation and needle bending; insertion force with
the cut events; the deformed tissue at the end of the bevel insertion; the
steering analysis (path, fits, sweeps); the withdrawal.

The controllability of §8.5.2/§8.7.2 is a separate part
(:func:`controllability_results`, wired to
``teleop_drake.controllability``), on the thesis's 3-link needle.
"""

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from teleop_drake import plotting
from teleop_drake.claims import make_claim
from teleop_drake.diagrams.needle_insertion import (
    NeedleInsertionConfig,
    insertion_needle,
    make_insertion_tissue,
    simulate_insertion,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.systems.needle import NeedleConfig
from teleop_drake.systems.needle_forces import tip_forces
from teleop_drake.systems.needle_kinematics import needle_kinematics
from teleop_drake.systems.needle_presets import (
    NEEDLE_GAUGES,
    flexural_rigidity,
    solid_wire_diameter,
    tube_needle,
)
from teleop_drake.systems.needle_tissue import SUMMARY_FIELDS
from teleop_drake.tissue.bevel_steering import (
    deflection_share,
    fit_kinematic_bevel_model,
    fit_path_curvature,
)

RUNS = {
    "flexible_bevel": (False, "bevel"),
    "flexible_symmetric": (False, "symmetric"),
    "rigid_bevel": (True, "bevel"),
    "rigid_symmetric": (True, "symmetric"),
}
# Mirror-symmetric mesh and tip: the lateral forces cancel to round-off, so a
# "straight" path deviates by ~1e-20 m; 1e-12 m leaves eight orders of margin
# and is still far below the bevel's micrometres.
STRAIGHT_TOL = 1e-12  # m
# The 15-link flexible needle under the stick-phase insertion force amplifies
# that round-off to ~1e-9 m (measured on the quick run); 0.1 µm still lies
# three orders of magnitude below the bevel's ≥ 100 µm.
FLEXIBLE_STRAIGHT_TOL = 1e-7  # m
PUNCTURE_DEPTH = 2e-3  # m, the "first 2 mm" of the puncture share
# Deepest point of the steering window: the curvature fit runs over
# PUNCTURE_DEPTH–STEERING_DEPTH and the puncture share is of the deflection at
# STEERING_DEPTH, in both modes (the quick run reaches 11 mm), so the steering
# claims measure the same thing in quick and full mode.
STEERING_DEPTH = 10e-3  # m
# Literature radius of constant-curvature bevel steering in soft gels: the
# upper end of 0.2–2 m is the bound of ch8.curvature_radius.
LITERATURE_RADIUS = 2.0  # m
# Allowance over the constant-curvature share (2 mm / depth)² for a puncture
# transient: 10 % of the final deflection.
PUNCTURE_ALLOWANCE = 0.1


@dataclass
class Ch8Config:
    """Parameters of the insertion experiment (SI units).

    Attributes
    ----------
    base : NeedleInsertionConfig
        The insertion (needle, tissue, interaction, controller); the needle
        is :func:`~teleop_drake.diagrams.needle_insertion.insertion_needle`.
        The runs change only ``needle.rigid`` and ``interaction.tip.kind``.
    duration : float
        Simulated time per run (s) in full mode: the tip starts 5 mm above
        the surface and is 35 mm deep at the end (10 mm/s).
    quick_duration : float
        Simulated time per run (s) in quick mode (11 mm deep).
    nx, ny : int
        Full-mode mesh (525 nodes; cut-path spacing 2.1 mm).
    quick_nx, quick_ny : int
        Quick-mode mesh (189 nodes; cut-path spacing 2.5 mm).
    accuracy : float
        Integrator accuracy (error-controlled RK3; see
        :func:`~teleop_drake.diagrams.needle_insertion.simulate_insertion`).
    withdrawal_stroke : float
        Insertion stroke (m) of the withdrawal run, which then pulls the
        needle back by the same stroke plus 2 mm (out of the tissue).
    controllability_needle : NeedleConfig
        The needle of the §8.7.2 controllability study: the thesis preset.
    physical_gauge : str or None
        Gauge (:data:`~teleop_drake.systems.needle_presets.NEEDLE_GAUGES`) of an
        opt-in physical steel needle study (``None``: not run). Its 15 stiff
        10 mm links bound the explicit integrator's step (65 k steps for
        4 s), so it is not part of the default full mode.
    study_duration : float
        Simulated time (s) of the full mode's studies: the tip reaches
        :data:`STEERING_DEPTH` (11 mm at the end), the depth the steering
        claims and the sweeps' curvature are measured to.
    bevel_angles : list of float
        Bevel angles ``λ`` (rad) of the full mode's sweep; the face length
        follows ``b = D / sin λ`` with the tip diameter ``D`` of the base tip.
    stiffness_factors : list of float
        Tissue stiffness factors of the full mode's sweep: ``E`` and the tip
        constant ``K_T`` (a property of the tissue sensed by the tip, §8.6.3)
        scaled together.
    """

    base: NeedleInsertionConfig = field(
        default_factory=lambda: NeedleInsertionConfig(needle=insertion_needle())
    )
    duration: float = 4.0  # s
    quick_duration: float = 1.6  # s
    nx: int = 21
    ny: int = 25
    quick_nx: int = 9
    quick_ny: int = 21
    accuracy: float = 1e-3
    withdrawal_stroke: float = 0.009  # m
    controllability_needle: NeedleConfig = field(default_factory=NeedleConfig)
    physical_gauge: str | None = None
    study_duration: float = 1.6  # s
    bevel_angles: list[float] = field(
        default_factory=lambda: [math.pi / 12, math.pi / 6, math.pi / 4]
    )  # rad
    stiffness_factors: list[float] = field(default_factory=lambda: [0.5, 1.0, 2.0])


def run_config(cfg, name, quick=False):
    """The :class:`NeedleInsertionConfig` of run ``name`` (a key of :data:`RUNS`).

    Parameters
    ----------
    cfg : Ch8Config
        The experiment.
    name : str
        Run name.
    quick : bool
        Use the quick mesh.

    Returns
    -------
    NeedleInsertionConfig
    """
    rigid, kind = RUNS[name]
    b = cfg.base
    nx, ny = (cfg.quick_nx, cfg.quick_ny) if quick else (cfg.nx, cfg.ny)
    return replace(
        b,
        needle=replace(b.needle, rigid=rigid),
        tissue=replace(b.tissue, nx=nx, ny=ny),
        interaction=replace(b.interaction, tip=replace(b.interaction.tip, kind=kind)),
    )


def withdrawal_config(cfg, quick=False):
    """The withdrawal run: the rigid bevel insertion, then pulled out of the tissue.

    The face load is a property of the interaction, not of the needle's
    flexibility; the rigid needle keeps the run cheap.

    Parameters
    ----------
    cfg : Ch8Config
        The experiment.
    quick : bool
        Use the quick mesh.

    Returns
    -------
    (NeedleInsertionConfig, float)
        The configuration and its duration (s): the stroke in, the stroke
        plus 2 mm back, 0.1 s at rest.
    """
    c = run_config(cfg, "rigid_bevel", quick)
    stroke = cfg.withdrawal_stroke
    c = replace(
        c,
        controller=replace(
            c.controller, insertion_depth=stroke, withdrawal_depth=stroke + 2e-3
        ),
    )
    return c, (2.0 * stroke + 2e-3) / c.controller.insertion_speed + 0.1


def study_configs(cfg):
    """The full mode's extra flexible bevel insertions (name → config).

    The studies run on the quick mesh for :attr:`Ch8Config.study_duration`:
    ``"study_base"`` is the base run there, so the sweeps compare like with
    like, and its curvature against the full-mesh base run is the mesh
    check of the sweeps (``mesh_check`` in the results).

    Parameters
    ----------
    cfg : Ch8Config
        The experiment.

    Returns
    -------
    dict
        ``"study_base"``, ``"thesis_3_links"`` (``NeedleConfig()`` with the
        insertion hub), ``"physical_<gauge>"`` if :attr:`Ch8Config.physical_gauge`
        is set (:func:`~teleop_drake.systems.needle_presets.tube_needle` of the same
        length and links), ``"bevel_<deg>"`` and ``"stiffness_x<f>"`` sweeps
        (the base values are ``"study_base"``).
    """
    base = run_config(cfg, "flexible_bevel", quick=True)
    needle, tip = base.needle, base.interaction.tip
    out = {
        "study_base": base,
        "thesis_3_links": replace(
            base, needle=replace(NeedleConfig(), hub_inertia=needle.hub_inertia)
        ),
    }
    if cfg.physical_gauge is not None:
        D, d = NEEDLE_GAUGES[cfg.physical_gauge]
        out[f"physical_{cfg.physical_gauge}"] = replace(
            base,
            needle=tube_needle(
                D,
                d,
                needle.n_links * needle.link_length,
                needle.n_links,
                hub_inertia=needle.hub_inertia,
            ),
        )
    diameter = tip.edge_b * math.sin(tip.bevel_angle)
    for lam in cfg.bevel_angles:
        if math.isclose(lam, tip.bevel_angle):
            continue
        out[f"bevel_{math.degrees(lam):.0f}deg"] = replace(
            base,
            interaction=replace(
                base.interaction,
                tip=replace(
                    tip,
                    bevel_angle=lam,
                    edge_b=diameter / math.sin(lam),
                    acting_angle=tip.acting_angle / tip.bevel_angle * lam,
                ),
            ),
        )
    for f in cfg.stiffness_factors:
        if math.isclose(f, 1.0):
            continue
        mat = base.tissue.material
        out[f"stiffness_x{f:g}"] = replace(
            base,
            tissue=replace(
                base.tissue,
                material=replace(mat, youngs_modulus=mat.youngs_modulus * f),
            ),
            interaction=replace(
                base.interaction, tip=replace(tip, tip_stiffness=tip.tip_stiffness * f)
            ),
        )
    return out


def run(cfg, quick=False, progress=print):
    """Simulate the four insertions, the withdrawal and (full mode) the studies.

    Parameters
    ----------
    cfg : Ch8Config
        The experiment.
    quick : bool
        Small mesh, shorter insertion, no studies.
    progress : callable
        Receives progress lines.

    Returns
    -------
    dict
        ``{name: SimulationResult}`` for :data:`RUNS`, ``"withdrawal"``, the
        studies (full mode), and ``"configs"``: ``{name: NeedleInsertionConfig}``.
    """
    duration = cfg.quick_duration if quick else cfg.duration
    jobs = {name: (run_config(cfg, name, quick), duration) for name in RUNS}
    jobs["withdrawal"] = withdrawal_config(cfg, quick)
    if not quick:
        jobs.update(
            {name: (c, cfg.study_duration) for name, c in study_configs(cfg).items()}
        )
    out = {"configs": {}}
    for name, (c, t) in jobs.items():
        progress(f"insertion {name}: {t:g} s, {c.tissue.nx * c.tissue.ny} tissue nodes")
        out[name] = simulate_insertion(c, t, accuracy=cfg.accuracy)
        out["configs"][name] = c
    return out


def tissue_path(run_, config):
    """Depth below the surface and lateral position of the tip while it advances.

    Parameters
    ----------
    run_ : SimulationResult
        An insertion.
    config : NeedleInsertionConfig
        Its configuration (the surface).

    Returns
    -------
    (ndarray, ndarray)
        Depth (m) and lateral position (m) of the samples inside the tissue
        at which the tip is deeper than ever before (the insertion part).
    """
    depth = config.tissue.surface - run_.tip[1]
    ahead = depth >= np.maximum.accumulate(depth)
    keep = ahead & (depth >= 0.0)
    keep[1:] &= np.diff(depth) > 0.0
    return depth[keep], run_.tip[0, keep]


def steering(run_, config, stop=STEERING_DEPTH, start=PUNCTURE_DEPTH):
    """Curvature fit inside the tissue, kinematic model and puncture share of a run.

    Parameters
    ----------
    run_ : SimulationResult
        A bevel insertion, at least ``stop`` deep.
    config : NeedleInsertionConfig
        Its configuration.
    stop : float
        Deepest point (m) of the analysed path (default :data:`STEERING_DEPTH`,
        the same in quick and full mode).
    start : float
        First depth (m) of the curvature fit (default :data:`PUNCTURE_DEPTH`).

    Returns
    -------
    dict
        ``depth``, ``lateral`` (m, the path down to ``stop``), ``side`` (the
        bevel side), ``fit``
        (:class:`~teleop_drake.tissue.bevel_steering.CurvatureFit` over
        ``start``–``stop``, on ``side · x``), ``kinematic``
        (:class:`~teleop_drake.tissue.bevel_steering.KinematicFit` from the
        entry to ``stop``), ``share`` (of the deflection at the deepest
        sample not below ``stop`` made in the first :data:`PUNCTURE_DEPTH`) and
        ``constant_curvature_share`` (``(PUNCTURE_DEPTH / that depth)²``).
    """
    depth, x = tissue_path(run_, config)
    if depth[-1] < stop:
        raise ValueError(
            f"stop must not exceed the run's depth {depth[-1]!r} m; got {stop!r}"
        )
    keep = depth <= stop
    depth, x = depth[keep], x[keep]
    side = config.interaction.tip.side
    xs = side * x
    return {
        "depth": depth,
        "lateral": x,
        "side": side,
        "fit": fit_path_curvature(depth, xs, start),
        "kinematic": fit_kinematic_bevel_model(depth, xs),
        "share": deflection_share(depth, xs, PUNCTURE_DEPTH),
        "constant_curvature_share": (PUNCTURE_DEPTH / depth[-1]) ** 2,
    }


def _entry_lateral_stiffness(config):
    """Lateral stiffness (N/m) of the tissue at the entry node (condensed, eq. (8.5))."""
    model, path = make_insertion_tissue(config.tissue)
    return float(model.condensed_stiffness(model.mesh.dofs(path[:1], "x"))[0, 0])


def claims(r, cfg):
    """The model-behaviour claims of §8.4–§8.6 (module docstring).

    Parameters
    ----------
    r : dict
        :func:`run`'s result.
    cfg : Ch8Config
        The experiment.

    Returns
    -------
    list of Claim
    """
    fb, fs = r["flexible_bevel"], r["flexible_symmetric"]
    rb, rs = r["rigid_bevel"], r["rigid_symmetric"]
    cb = r["configs"]["flexible_bevel"]
    depth = -(fb.tip[1, -1] - cb.tissue.surface)
    needle, tip, ctrl = cb.needle, cb.interaction.tip, cb.controller
    EI = flexural_rigidity(needle)
    mat = cb.tissue.material
    n_inside = int(np.sum(np.arange(1, needle.n_links) * needle.link_length < depth))
    out = []
    side = tip.side
    x_b = side * fb.tip[0, -1]
    out.append(
        make_claim(
            "ch8.bevel_deflects",
            "§8.6.3, eqs. (8.17)–(8.18)",
            0.0,
            x_b,
            "m",
            0.0,
            f"Lateral tip deflection of the flexible bevel-tip needle towards its sharp point "
            f"(+n side, world +x at θ = 0) after {depth * 1e3:.1f} mm in tissue: "
            f"{x_b * 1e6:.2f} µm (heading {fb.tip[2, -1] * 1e3:.3f} mrad, largest pseudo joint "
            f"{np.abs(fb.q[2:, -1]).max() * 1e3:.3f} mrad, {n_inside} of its "
            f"{needle.n_links - 1} pseudo joints inside); the symmetric tip: max |x| = "
            f"{np.abs(fs.tip[0]).max():.1e} m. The thesis states the direction only (the bevel "
            "forces 'result in the needle bending'); the magnitude is this model's "
            f"(needle EI = kb L = {EI:.3g} N·m² in {needle.n_links} links of "
            f"{needle.link_length * 1e3:.3g} mm, K_T = {tip.tip_stiffness:g} N/m², "
            f"λ = {math.degrees(tip.bevel_angle):.0f}°, β/λ = "
            f"{tip.acting_angle / tip.bevel_angle:.2g}, tissue E = {mat.youngs_modulus:g} Pa).",
            relation="gt",
        )
    )
    out.append(
        make_claim(
            "ch8.symmetric_tip_straight",
            "§8.5.1",
            0.0,
            np.abs(fs.tip[0]).max(),
            "m",
            FLEXIBLE_STRAIGHT_TOL,
            "Largest lateral tip deviation of the flexible needle with a symmetric tip in the "
            "uniform, mirror-symmetric block (Q = 0; every lateral force cancels). Tolerance "
            f"{FLEXIBLE_STRAIGHT_TOL:g} m: round-off of a symmetric model, amplified by the "
            f"{needle.n_links}-link needle under the insertion force (largest pseudo joint "
            f"{np.abs(fs.q[2:]).max():.1e} rad), far below the bevel's deflection.",
        )
    )
    out.append(
        make_claim(
            "ch8.rigid_straight_path",
            "§8.5.1",
            0.0,
            max(np.abs(rs.tip[0]).max(), np.abs(rs.tip[2]).max() * 0.15),
            "m",
            STRAIGHT_TOL,
            "Largest lateral deviation of the rigid needle (§8.5) with a symmetric tip, tip "
            "position and heading × needle length: the straight insertion path. Tip depth "
            "follows −nL − α exactly (rigid kinematics). Tolerance: round-off, as above.",
        )
    )
    ratio = abs(fb.tip[0, -1]) / max(abs(rb.tip[0, -1]), 1e-300)
    out.append(
        make_claim(
            "ch8.flexible_bends_more",
            "§8.6.1",
            1.0,
            ratio,
            "",
            0.0,
            f"Lateral tip deflection of the flexible over the rigid bevel-tip needle at the end, "
            f"both under the same base-angle PD (k_θ = {ctrl.angle_gain:g} N·m/rad, b_θ = "
            f"{ctrl.angle_damping:g} N·m·s/rad, θ_ref = 0): {abs(fb.tip[0, -1]) * 1e6:.2f} µm / "
            f"{abs(rb.tip[0, -1]) * 1e6:.2f} µm. The rigid needle deflects only through that "
            "PD's compliance, so the ratio measures the pseudo joints' compliance against k_θ "
            f"(kb = {needle.bending_stiffness:.3g} N·m/rad per joint) and changes with the gain.",
            relation="gt",
        )
    )
    passed, ordered = [], []
    for name in RUNS:
        run_ = r[name]
        model, path = make_insertion_tissue(r["configs"][name].tissue)
        y_nodes = model.mesh.nodes[path, 1]
        n_passed = int(np.sum(y_nodes > run_.tip[1, -1] + 1e-9))
        idx = [k for _, k in run_.cut_sequence]
        passed.append(n_passed)
        ordered.append(idx == list(range(len(idx))) and len(idx) >= n_passed - 1)
    out.append(
        make_claim(
            "ch8.cuts_in_order",
            "§8.5.1, §8.6.2",
            1.0,
            float(np.mean(ordered)),
            "",
            0.0,
            "Fraction of the four insertions in which the stick–slip model cut the cut-path "
            "nodes strictly top-down, none skipped, and every node above the final tip except "
            f"possibly the one being dragged (nodes passed: {passed}; cut: "
            f"{[len(r[n].cut_sequence) for n in RUNS]}).",
        )
    )
    st = steering(fb, cb)
    fit, kin = st["fit"], st["kinematic"]
    out.append(
        make_claim(
            "ch8.curvature_radius",
            "§8.4.1, refs. [169], [88]",
            LITERATURE_RADIUS,
            fit.radius,
            "m",
            0.0,
            f"Radius 1/κ of the flexible bevel needle's tip path inside the tissue: least "
            f"squares x = c0 + c1 s + κ s²/2 over s = {fit.window[0] * 1e3:.1f}–"
            f"{fit.window[1] * 1e3:.1f} mm gives c0 = {fit.offset * 1e6:.1f} µm, c1 = "
            f"{fit.slope * 1e3:.2f} mrad, κ = {fit.curvature:.3g} 1/m (rms residual "
            f"{fit.rms_residual * 1e6:.2g} µm). Constant-curvature bevel steering in soft gels "
            f"gives R ≈ 0.2–2 m; the bound is the upper end. The kinematic nonholonomic model "
            f"(constant κ from the entry, heading along the insertion line) fitted to the same "
            f"path needs κ = {kin.curvature:.3g} 1/m (R = {1 / kin.curvature:.3g} m) and misses "
            f"it by {kin.rms_residual * 1e6:.3g} µm rms ({kin.max_residual * 1e6:.3g} µm max) "
            f"of {st['lateral'][-1] * st['side'] * 1e6:.1f} µm: the puncture offset c0 is no "
            f"arc. The window ends at {STEERING_DEPTH * 1e3:g} mm in quick and full mode "
            f"alike (the quick run's depth); the path to {depth * 1e3:.1f} mm is in the "
            "results (radius_whole_path).",
            relation="le",
        )
    )
    k_entry = _entry_lateral_stiffness(cb)
    _, Q = tip_forces(tip)
    out.append(
        make_claim(
            "ch8.puncture_offset_share",
            "§8.4.1, refs. [169], [88]",
            st["constant_curvature_share"],
            st["share"],
            "",
            PUNCTURE_ALLOWANCE,
            f"Share of the lateral deflection at {st['depth'][-1] * 1e3:.2f} mm "
            f"({st['lateral'][-1] * st['side'] * 1e6:.1f} µm; the path is analysed to "
            f"{STEERING_DEPTH * 1e3:g} mm in both modes) made in the first "
            f"{PUNCTURE_DEPTH * 1e3:g} mm: "
            f"{st['share']:.3f}; a constant-curvature path from the entry makes "
            f"(2 mm / depth)² = {st['constant_curvature_share']:.4f} there, the tolerance "
            f"{PUNCTURE_ALLOWANCE:g} allows a puncture transient. Mechanism: after the surface "
            f"node is cut the tip crosses to the next cut-path node with the shaft held "
            f"laterally only by the entry node, whose condensed lateral stiffness is "
            f"{k_entry:.3g} N/m; the full face load Q = {Q * 1e3:.3g} mN (built over "
            f"b cos λ = {tip.edge_b * math.cos(tip.bevel_angle) * 1e3:.3g} mm) moves it by "
            f"Q/k = {Q / k_entry * 1e6:.3g} µm.",
            relation="le",
        )
    )
    w, cw = r["withdrawal"], r["configs"]["withdrawal"]
    face = tip.edge_b * math.cos(tip.bevel_angle)
    wd = cw.tissue.surface - w.tip[1]
    behind = np.maximum.accumulate(wd) - wd > face
    i_lat = SUMMARY_FIELDS.index("tip_lateral_force")
    i_emb = SUMMARY_FIELDS.index("bevel_embedded_length")
    load = (
        float(np.abs(w.interaction[i_lat, behind]).max()) if behind.any() else math.nan
    )
    out.append(
        make_claim(
            "ch8.withdrawal_face_load",
            "§8.6.2–§8.6.3",
            0.0,
            load,
            "N",
            0.0,
            f"Largest tissue force across the tip once the withdrawing tip is more than "
            f"b cos λ = {face * 1e3:.3g} mm behind its deepest point "
            f"({int(behind.sum())} samples; inserted {wd.max() * 1e3:.2f} mm, final depth "
            f"{wd[-1] * 1e3:.2f} mm): the face load built over the embedding is gone (peak "
            f"while inserting {np.abs(w.interaction[i_lat]).max() * 1e3:.3g} mN, embedded "
            f"length at the end {w.interaction[i_emb, -1]:.3g} m). Exact zero: no force "
            "acts.",
        )
    )
    return out


def controllability_results(cfg, writer):
    """Controllability of the rigid (§8.5.2) and flexible (§8.7.2) needle.

    Rigid: the distribution (8.11) of the analytic model (8.6)–(8.9),
    symbolically (``pydrake.symbolic``), and numerically on the rigid
    ``MultibodyPlant``. Flexible: at the §8.7.2 operating point
    ``[2 cm, π/4, 0, 0, 0.2 cm/s, 0.04 rad/s, 0, 0]`` with 10 kN/m tissue
    springs along and across the needle and ``kb = 5000 µN·m/rad``, one
    parameter deviating at a time, and along a short push: the Kalman matrix
    (8.27) of ``FirstOrderTaylorApproximation`` — raw (MATLAB ``rank``
    tolerance), physically scaled, balanced, orthogonal staircase, PBH — and
    the nonlinear CNL (8.23) plus the order-3 accessibility distribution
    ``[g, ad_f g, ad_f² g, ad_f³ g]`` (see
    :func:`teleop_drake.controllability.needle_study.needle_controllability_study`).

    Parameters
    ----------
    cfg : Ch8Config
        The experiment configuration (the thesis needle in
        ``cfg.controllability_needle``).
    writer : FigureWriter
        Receives the singular-value and rank figures.

    Returns
    -------
    dict
        ``{"claims": list of Claim, "figures": list of (Path, str),
        "results": dict}``.
    """

    from teleop_drake.controllability.needle_study import needle_controllability_study

    study = needle_controllability_study(cfg.controllability_needle)
    table = study.table()
    linear = [row for row in table if not row["label"].startswith("path")]
    rs = study.rigid_symbolic
    n_before = len(writer.figures)
    claims = [
        make_claim(
            "ch8.rigid_controllable",
            "§8.5.2, eqs. (8.11)–(8.13)",
            4.0,
            float(rs.rank),
            "",
            0.0,
            "Rank of Ψ = [g1, g2, [f, g1], [f, g2]] of (8.6)–(8.9), computed "
            "symbolically with unknown tissue forces FNi(α, θ): det Ψ = "
            f"{rs.determinant_physical} ≠ 0 for every state, so rank 4 everywhere "
            "(matches (8.13) up to the sign of the brackets: the printed (8.12) "
            "drops the minus sign of its own definition [f, g] = ∂g/∂X f − ∂f/∂X g; "
            "rank unaffected). The rigid MultibodyPlant with the same tissue "
            f"springs at the nominal point: rank {study.rigid_numeric.raw.rank}, "
            f"scaled cond {study.rigid_numeric.scaled.condition_number:.3g}.",
        )
    ]
    matlab = [row["matlab_rank"] for row in linear]
    scaled = [row["scaled_rank"] for row in linear]
    balanced = [row["balanced_rank"] for row in linear]
    pbh = [row["pbh_min_sigma"] for row in linear]
    raw_cond = [row["raw_cond"] for row in linear]
    claims.append(
        make_claim(
            "ch8.flexible_linear_rank",
            "§8.7.2, eq. (8.27)",
            8.0,
            float(min(scaled)),
            "",
            0.0,
            f"Rank of the linearised Kalman matrix (8.27) over {len(linear)} points "
            "(nominal §8.7.2 point and one-at-a-time deviations). The thesis's "
            "symptom reproduces on the raw SI pair: MATLAB-tolerance rank "
            f"{min(matlab)}–{max(matlab)}, cond "
            f"{min(raw_cond):.2g}–{max(raw_cond):.2g}, Drake IsControllable False. "
            "It is a scaling artefact, not structure: with lengths in link lengths, "
            f"time in √(m/k), forces in kL the rank is {min(scaled)}–{max(scaled)} "
            "(the value here is the minimum), balanced "
            f"{min(balanced)}–{max(balanced)}, the orthogonal staircase finds 8 "
            "even on the raw pair, and the PBH test's smallest relative σ_min([A − "
            f"λI, B]) is {min(pbh):.2g}–{max(pbh):.2g} (≈ 1e10 machine epsilons; "
            "weakest at the three node–tissue modes near √(k/m)). Verdict: the "
            "linearised flexible needle is controllable at every point.",
            relation="lt",
        )
    )
    cnl = [row["cnl_certified_rank"] for row in table]
    acc = [row["accessibility_certified_rank"] for row in table]
    claims.append(
        make_claim(
            "ch8.flexible_nonlinear_rank",
            "§8.7.2, eq. (8.23)",
            8.0,
            float(max(cnl)),
            "",
            0.0,
            f"Certified rank (singular values above the finite-difference error bound) of the "
            f"thesis's CNL (8.23) over {len(table)} points incl. {len(study.path)} along a push: "
            f"{min(cnl)}–{max(cnl)}, so '< 8' reproduces — but structurally, for the chosen "
            f"columns: for any mechanical system the input fields are (0, M⁻¹B), so [g1, g2] and "
            f"[g1, [g1, g2]] vanish identically and (8.23) can never exceed 6. The order-3 "
            f"accessibility distribution [g, ad_f g, ad_f² g, ad_f³ g] has certified rank "
            f"{min(acc)}–{max(acc)} (8 after scaling at every point): the needle is locally "
            f"accessible; '< 8' says nothing about controllability.",
            relation="lt",
        )
    )
    nominal = linear[0]
    claims.append(
        make_claim(
            "ch8.controllability_condition_number",
            "§8.7.2",
            1e16,
            float(nominal["raw_cond"]),
            "",
            0.0,
            "Condition number (2-norm) of the raw SI Kalman matrix at the nominal "
            "point; the thesis reports 1e13–1e16 in MATLAB. Ours is "
            f"{nominal['raw_cond']:.2g} (range "
            f"{min(raw_cond):.2g}–{max(raw_cond):.2g} over the points): the raw "
            "number measures the units (0.25 g links make input columns ~1e6× the "
            "position rows and A^k grows like (6e3 rad/s)^k), not controllability — "
            f"scaled {nominal['scaled_cond']:.2g}, balanced "
            f"{nominal['balanced_cond']:.2g}. The thesis's needle parameters [73] "
            "are not given, so its exact magnitude cannot be reproduced.",
            relation="le",
        )
    )
    # Figures: singular values of the nominal Kalman matrix, ranks per point.
    p0 = study.points[0].linear
    fig, axs = plotting.subplots(
        1, 2, columns=2, height=0.16 * len(table) + 0.9, width_ratios=(1.0, 1.2)
    )
    for i, (rep, label) in enumerate(
        (
            (p0.kalman_raw, "raw SI"),
            (p0.kalman_scaled, "scaled"),
            (p0.kalman_balanced, "balanced"),
        )
    ):
        sv = rep.singular_values / rep.singular_values[0]
        style = plotting.series(i)
        axs[0].semilogy(np.arange(1, sv.size + 1), sv, marker="o", label=label, **style)
        axs[0].axhline(
            rep.tolerance / rep.singular_values[0], color=style["color"], ls=":", lw=0.8
        )
    axs[0].set_xlabel("index i")
    axs[0].set_ylabel("σ_i / σ_1")
    plotting.legend_outside(axs[0], where="below", ncols=3)
    # Operating points down the y-axis so their names read horizontally; the four
    # ranks of a point sit side by side (offset) so equal ranks do not hide each other.
    y = np.arange(len(table))
    kinds = (
        ("matlab_rank", "raw, MATLAB tol", "o"),
        ("scaled_rank", "scaled", "s"),
        ("cnl_certified_rank", "CNL (8.23)", "^"),
        ("accessibility_certified_rank", "order-3 accessibility", "D"),
    )
    for i, (key, label, marker) in enumerate(kinds):
        axs[1].plot(
            np.array([row[key] for row in table]) + 0.12 * (i - 1.5),
            y,
            marker,
            color=plotting.COLORS[i],
            label=label,
            ms=3.0,
            ls="none",
        )
    axs[1].set_yticks(y, [row["label"] for row in table], fontsize=6)
    axs[1].invert_yaxis()
    axs[1].set_xlabel("rank")
    axs[1].set_xlim(3.5, 8.5)
    axs[1].set_xticks(range(4, 9))
    axs[1].grid(axis="x")
    plotting.legend_outside(axs[1], where="below", ncols=2)
    writer.save(
        fig,
        "fig8_controllability.png",
        "§8.7.2: left, singular values of the Kalman matrix (8.27) at the nominal "
        "point, raw vs scaled vs balanced (dotted: each rank tolerance); right, the "
        "ranks per operating point (markers offset sideways around each integer rank; "
        "raw MATLAB-tolerance rank < 8 is a scaling artefact).",
    )
    return {
        "claims": claims,
        "figures": writer.figures[n_before:],
        "results": {
            "points": table,
            "rigid_symbolic_rank": rs.rank,
            "rigid_symbolic_determinant": str(rs.determinant_physical),
        },
    }


def figures(r, writer):
    """Tip/base paths, insertion force, tissue deformation snapshot.

    Parameters
    ----------
    r : dict
        :func:`run`'s result.
    writer : FigureWriter
        Saves the PNGs and collects their captions.
    """

    styles = {
        "flexible_bevel": ("C0", "-"),
        "flexible_symmetric": ("C0", "--"),
        "rigid_bevel": ("C3", "-"),
        "rigid_symmetric": ("C3", "--"),
    }
    import matplotlib as mpl

    surface = r["configs"]["flexible_bevel"].tissue.surface
    fig, axs = plotting.subplots(1, 3, columns=2, height=2.6)
    deepest = 0.0
    for name, (color, ls) in styles.items():
        run_ = r[name]
        depth = (surface - run_.tip[1]) * 1e3
        deepest = max(deepest, float(np.nanmax(depth)))
        axs[0].plot(
            run_.tip[0] * 1e6, depth, color=color, ls=ls, label=name.replace("_", ", ")
        )
        axs[1].plot(run_.t, run_.base[2] * 1e3, color=color, ls=ls)
    fb = r["flexible_bevel"]
    n_joints = fb.q.shape[0] - 2
    cmap = mpl.colormaps["viridis"]
    colour = mpl.colors.Normalize(vmin=1, vmax=n_joints)
    for k in range(2, fb.q.shape[0]):
        axs[2].plot(fb.t, fb.q[k] * 1e3, color=cmap(colour(k - 1)), lw=0.8)
    axs[2].plot(fb.t, fb.tip[2] * 1e3, "k--", label="tip heading φ_n (right)")
    axs[0].set_ylim(deepest * 1.03, 0.0)  # inside the tissue only (depth ≥ 0, down)
    axs[0].set_xlabel(plotting.axis_label("tip lateral position x", "µm"))
    axs[0].set_ylabel(plotting.axis_label("tip depth below surface", "mm"))
    axs[1].set_xlabel(plotting.axis_label("time", "s"))
    axs[1].set_ylabel(plotting.axis_label("base rotation θ", "mrad"))
    axs[2].set_xlabel(plotting.axis_label("time", "s"))
    axs[2].set_ylabel(plotting.axis_label("angle", "mrad"))
    bar = fig.colorbar(
        mpl.cm.ScalarMappable(norm=colour, cmap=cmap),
        ax=axs[2],
        pad=0.02,
        ticks=sorted({1, (n_joints + 1) // 2, n_joints}),
    )
    bar.set_label("pseudo joint γ_k, k")
    for ax in axs:
        ax.grid(True)
    plotting.legend_outside(fig, where="below", ncols=5)
    writer.save(
        fig,
        "fig8_tip_paths.png",
        "Left: tip paths of the four insertions inside the tissue (bevel side +1: "
        "towards +x). Middle: base rotation θ (base at x = 0, y = −α; rotation held "
        "by the PD). Right: bending of the flexible bevel-tip needle, its "
        f"{n_joints} pseudo joints γ_k (colour: k) and the tip heading φ_n "
        "(thesis §8.6: bevel forces bend the needle).",
    )

    fig, ax = plotting.subplots(columns=1, aspect=0.7)
    i_res = SUMMARY_FIELDS.index("insertion_resistance")
    i_fric = SUMMARY_FIELDS.index("friction_force")
    for name in ("flexible_bevel", "flexible_symmetric"):
        run_ = r[name]
        color, ls = styles[name]
        ax.plot(
            run_.t,
            run_.interaction[i_res],
            color=color,
            ls=ls,
            label=f"{name.replace('_', ', ')}: tissue insertion force",
        )
    ax.plot(
        fb.t,
        fb.interaction[i_fric],
        color=plotting.COLORS[2],
        label="flexible, bevel: shaft friction (8.15)",
    )
    ax.plot(
        fb.t, fb.commands[0], "k:", lw=0.8, label="flexible, bevel: robot force F_in"
    )
    for t, _ in fb.cut_sequence:
        ax.axvline(t, color="0.8", lw=0.6)
    # The y-range covers the cutting phase: the start-up transient of F_in
    # (before half the first cut time) would flatten the cutting peaks.
    t_first = fb.cut_sequence[0][0] if fb.cut_sequence else fb.t[-1]
    late = fb.t >= 0.5 * t_first
    top = max(
        float(np.max(fb.commands[0][late])),
        *(
            float(np.max(r[n].interaction[i_res]))
            for n in ("flexible_bevel", "flexible_symmetric")
        ),
    )
    spike = float(np.max(fb.commands[0][~late])) if (~late).any() else 0.0
    ax.set_ylim(-0.05 * top, 1.1 * top)
    ax.set_xlabel(plotting.axis_label("time", "s"))
    ax.set_ylabel(plotting.axis_label("force", "N"))
    ax.grid(True)
    plotting.legend_outside(fig, where="below", ncols=1)
    clipped = (
        f" The start-up transient of F_in (peak {plotting.format_number(spike)} N at "
        f"t < {plotting.format_number(0.5 * t_first)} s) is cut off by the y-range."
        if spike > 1.1 * top
        else ""
    )
    writer.save(
        fig,
        "fig8_insertion_force.png",
        "Insertion force of the stick–slip model: cutting peaks at each node "
        "(§8.5.1; grey lines: node cuts, stick → slip) on the friction ramp (8.15)."
        + clipped,
    )

    cfg_b = r["configs"]["flexible_bevel"]
    model, path = make_insertion_tissue(cfg_b.tissue)
    u = fb.displacement[:, -1].reshape(-1, 2)
    scale = 0.002 / max(np.abs(u).max(), 1e-12)
    nodes = model.mesh.nodes + scale * u
    fig, ax = plotting.subplots(columns=1, aspect=0.95)
    ax.triplot(
        nodes[:, 0] * 1e3, nodes[:, 1] * 1e3, model.mesh.triangles, color="0.7", lw=0.5
    )
    pts = needle_kinematics(cfg_b.needle, fb.q[:, -1])[0]
    ax.plot(
        scale * pts[:, 0] * 1e3,
        pts[:, 1] * 1e3,
        "o-",
        color=plotting.COLORS[0],
        lw=1.5,
        label="needle (nodes; lateral deflection magnified alike)",
    )
    cut = [k for _, k in fb.cut_sequence]
    ax.plot(
        nodes[path[cut], 0] * 1e3,
        nodes[path[cut], 1] * 1e3,
        "x",
        color=plotting.COLORS[1],
        label="cut nodes",
    )
    ax.set_aspect("equal")
    half = 0.5 * cfg_b.tissue.width * 1e3
    ax.set_xlim(-half - 2, half + 2)
    ax.set_ylim(
        (cfg_b.tissue.surface - cfg_b.tissue.height) * 1e3 - 2,
        cfg_b.tissue.surface * 1e3 + 8,
    )
    ax.set_xlabel(plotting.axis_label("x", "mm"))
    ax.set_ylabel(plotting.axis_label("y", "mm"))
    plotting.legend_outside(fig, where="below", ncols=2)
    writer.save(
        fig,
        "fig8_tissue_deformation.png",
        f"Deformed FE tissue at the end of the flexible bevel-tip insertion "
        f"(t = {fb.snapshot_t[-1]:.2f} s; displacements and needle deflection "
        f"magnified × {scale:.3g}), the needle and the cut nodes.",
    )


def steering_figures(r, writer):
    """Steering analysis: tip path with its fits; κ against bevel angle and stiffness.

    Parameters
    ----------
    r : dict
        :func:`run`'s result.
    writer : FigureWriter
        Saves the PNGs and collects their captions.
    """

    st = steering(r["flexible_bevel"], r["configs"]["flexible_bevel"])
    s, x = tissue_path(r["flexible_bevel"], r["configs"]["flexible_bevel"])
    xs = st["side"] * x
    fit, kin = st["fit"], st["kinematic"]
    rows = study_curvatures(r)
    if rows:
        fig, axs = plotting.subplots(1, 2, columns=2, height=2.8)
    else:  # the sweeps run in full mode only: the path panel alone
        fig, ax = plotting.subplots(columns=1, aspect=0.7)
        axs = [ax]
    axs[0].plot(
        s * 1e3,
        xs * 1e6,
        color=plotting.COLORS[0],
        lw=1.5,
        label="mechanics model (this run)",
    )
    sw = s[(s >= fit.window[0]) & (s <= fit.window[1])]
    axs[0].plot(
        sw * 1e3,
        (fit.offset + fit.slope * sw + 0.5 * fit.curvature * sw**2) * 1e6,
        "k--",
        label=f"fit inside, R = {fit.radius:.3g} m",
    )
    from teleop_drake.tissue.bevel_steering import arc_lateral_position

    axs[0].plot(
        s * 1e3,
        arc_lateral_position(s, kin.curvature) * 1e6,
        color=plotting.COLORS[1],
        ls=":",
        label=f"kinematic model, κ = {kin.curvature:.3g} 1/m",
    )
    axs[0].axvline(PUNCTURE_DEPTH * 1e3, color="0.7", lw=0.8)
    axs[0].set_xlabel(plotting.axis_label("tip depth below surface", "mm"))
    axs[0].set_ylabel(plotting.axis_label("deflection towards bevel", "µm"))
    axs[0].grid(True)
    if rows:
        for i, (key, ax_label) in enumerate(
            (
                ("bevel", "bevel angle λ (deg)"),
                ("stiffness", "tissue stiffness factor (E, K_T)"),
            )
        ):
            pts = sorted((v, k) for kind, v, k in rows if kind == key)
            if pts:
                axs[1].plot(
                    *zip(*pts, strict=True),
                    marker="o",
                    label=ax_label,
                    **plotting.series(i + 1),
                )
        axs[1].set_xlabel("λ (deg) / stiffness factor")
        axs[1].set_ylabel(plotting.axis_label("fitted curvature κ inside", "1/m"))
        axs[1].grid(True)
    plotting.legend_outside(fig, where="below", ncols=1 if not rows else 3)
    sweeps = (
        "; right, the fitted curvature against bevel angle and tissue stiffness"
        if rows
        else " (the bevel-angle and stiffness sweeps run in full mode only)"
    )
    writer.save(
        fig,
        "fig8_steering.png",
        "Tip path of the flexible bevel needle with its curvature fitted inside the "
        "tissue and the kinematic constant-curvature model fitted to the same run "
        f"({st['share']:.0%} of the deflection in the first 2 mm; grey line: "
        f"puncture depth){sweeps}.",
    )

    w, cw = r["withdrawal"], r["configs"]["withdrawal"]
    fig, axs = plotting.subplots(1, 2, columns=2, height=2.4)
    lengths = [
        axs[0].plot(
            w.t, (cw.tissue.surface - w.tip[1]) * 1e3, color="k", label="tip depth"
        )[0],
        axs[0].plot(
            w.t,
            w.interaction[SUMMARY_FIELDS.index("bevel_embedded_length")] * 1e3,
            label="embedded face ℓ",
            **plotting.series(1),
        )[0],
    ]
    forces = [
        axs[1].plot(
            w.t,
            w.interaction[SUMMARY_FIELDS.index("tip_lateral_force")] * 1e3,
            label="lateral",
            **plotting.series(0),
        )[0],
        axs[1].plot(
            w.t,
            w.interaction[SUMMARY_FIELDS.index("tip_axial_force")] * 1e3,
            label="axial",
            **plotting.series(1),
        )[0],
    ]
    axs[0].set_ylabel(plotting.axis_label("length", "mm"))
    axs[1].set_ylabel(plotting.axis_label("tip force", "mN"))
    for ax, lines in ((axs[0], lengths), (axs[1], forces)):
        ax.set_xlabel(plotting.axis_label("time", "s"))
        ax.grid(True)
        plotting.label_lines(ax, lines)
    writer.save(
        fig,
        "fig8_withdrawal.png",
        "Withdrawal: left, the needle is inserted, then withdrawn out of the tissue "
        "(tip depth and embedded bevel-face length ℓ); right, the face load follows "
        "the embedding: it builds over b cos λ at puncture and is gone once the tip "
        "is b cos λ behind its deepest point.",
    )


def study_curvatures(r):
    """``(kind, value, κ)`` rows of the full mode's sweeps (empty in quick mode).

    Parameters
    ----------
    r : dict
        :func:`run`'s result.

    Returns
    -------
    list of tuple
        ``("bevel", λ in degrees, κ)`` and ``("stiffness", factor, κ)``, with the
        base run at λ = its bevel angle and factor 1. κ is fitted over the
        steering window; for a bevel whose face ``b cos λ`` is longer than
        :data:`PUNCTURE_DEPTH` from ``b cos λ`` on, so the fit
        does not see the face load still building up.
    """
    if "study_base" not in r:
        return []
    cb = r["configs"]["study_base"]
    base = steering(r["study_base"], cb)["fit"].curvature
    rows = [
        ("bevel", math.degrees(cb.interaction.tip.bevel_angle), base),
        ("stiffness", 1.0, base),
    ]
    for name, c in r["configs"].items():
        if name.startswith("bevel_"):
            tip = c.interaction.tip
            start = max(PUNCTURE_DEPTH, tip.edge_b * math.cos(tip.bevel_angle))
            rows.append(
                (
                    "bevel",
                    math.degrees(tip.bevel_angle),
                    steering(r[name], c, start=start)["fit"].curvature,
                )
            )
        elif name.startswith("stiffness_x"):
            factor = (
                c.tissue.material.youngs_modulus / cb.tissue.material.youngs_modulus
            )
            rows.append(("stiffness", factor, steering(r[name], c)["fit"].curvature))
    return rows


def mesh_check(r):
    """Curvature of the base run on the full and on the study mesh (full mode).

    Parameters
    ----------
    r : dict
        :func:`run`'s result.

    Returns
    -------
    dict or None
        ``{"nodes": [full, study], "curvature": [full, study]}`` (1/m, over
        the steering window), ``None`` in quick mode.
    """
    if "study_base" not in r:
        return None
    names = ("flexible_bevel", "study_base")
    cs = [r["configs"][n] for n in names]
    return {
        "nodes": [c.tissue.nx * c.tissue.ny for c in cs],
        "curvature": [
            steering(r[n], c)["fit"].curvature for n, c in zip(names, cs, strict=True)
        ],
    }


def _results(r):
    out = {}
    names = [n for n in r if n != "configs"]
    for name in names:
        x = r[name]
        out[name] = {
            "status": x.status,
            "message": x.message,
            "final_tip_pose": x.tip[:, -1],
            "max_abs_lateral": float(np.abs(x.tip[0]).max()),
            "final_q": x.q[:, -1],
            "cuts": [[t, k] for t, k in x.cut_sequence],
            "max_insertion_force": float(x.interaction[0].max()),
            "wall_time": x.wall_time,
            "steps": x.steps,
            "derivative_evaluations": x.derivative_evaluations,
            "tissue_nodes": int(x.displacement.shape[0] // 2),
        }
        c = r["configs"][name]
        if c.interaction.tip.kind == "bevel" and name != "withdrawal":
            st = steering(x, c)
            whole = steering(x, c, stop=tissue_path(x, c)[0][-1])["fit"]
            out[name]["steering"] = {
                "curvature_inside": st["fit"].curvature,
                "radius_inside": st["fit"].radius,
                "window": st["fit"].window,
                "radius_whole_path": whole.radius,
                "whole_path_window": whole.window,
                "offset": st["fit"].offset,
                "slope": st["fit"].slope,
                "kinematic_curvature": st["kinematic"].curvature,
                "kinematic_rms_residual": st["kinematic"].rms_residual,
                "puncture_share": st["share"],
                "flexural_rigidity": flexural_rigidity(c.needle),
                "equivalent_steel_wire_diameter": solid_wire_diameter(
                    flexural_rigidity(c.needle)
                ),
            }
    return out


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: the insertions, their claims and figures (+ controllability).

    Parameters
    ----------
    out_dir : path-like
        Folder for the figures.
    quick : bool
        Small mesh (189 nodes), 1.6 s insertions and no studies instead of
        525 nodes, 4 s and the studies.
    progress : callable
        Receives progress lines.

    Returns
    -------
    ExperimentOutput
    """
    cfg = Ch8Config()
    r = run(cfg, quick=quick, progress=progress)
    writer = FigureWriter(Path(out_dir))
    progress("figures")
    figures(r, writer)
    steering_figures(r, writer)
    progress("controllability (§8.5.2, §8.7.2)")
    ctrl = controllability_results(cfg, writer)
    return ExperimentOutput(
        claims=claims(r, cfg) + ctrl["claims"],
        figures=writer.figures,
        results={
            "insertion": _results(r),
            "steering_studies": study_curvatures(r),
            "mesh_check": mesh_check(r),
            "controllability": ctrl["results"],
        },
    )


def main(argv=None):
    """Run ch8 alone: ``python experiments/ch8_needle_insertion.py --out out/ch8``.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (default ``sys.argv[1:]``).
    """
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch8", argv)


if __name__ == "__main__":
    main()
