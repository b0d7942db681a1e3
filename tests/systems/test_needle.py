"""RP2R robot–needle plant and planar kinematics (thesis §8.5–8.7, Fig. 8.4(a)).

Structure (sizes, names, actuation order, both base orders, rigid variant),
the numpy kinematics against Drake's ``CalcPointsPositions`` and
``CalcJacobianTranslationalVelocity`` at seeded random configurations, a
hand-computed tip pose, the spring law ``−kb γ``, the rigid mass matrix
against (8.3)–(8.4) (and where it differs), the kinetic energy (8.2), and
the node-spring tissue (its force law and its ``AutoDiffXd`` conversion).
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize

from teleop_drake.systems.needle import (
    AddNeedlePlant,
    MakeNeedlePlant,
    NeedleConfig,
    needle_coordinate_names,
)
from teleop_drake.systems.needle_kinematics import (
    link_angles,
    link_directions,
    needle_base_position,
    needle_node_positions,
    node_jacobians,
    tip_pose,
)
from teleop_drake.systems.needle_presets import (
    NEEDLE_GAUGES,
    STEEL_YOUNGS_MODULUS,
    flexural_rigidity,
    refine_needle,
    solid_wire_diameter,
    tube_needle,
)
from teleop_drake.systems.node_spring_tissue import NodeSpringTissue

VARIANTS = [
    NeedleConfig(),
    NeedleConfig(base_order="RP"),
    NeedleConfig(rigid=True),
    NeedleConfig(rigid=True, base_order="RP"),
    NeedleConfig(n_links=5, link_length=0.03),
]
IDS = ["PR", "RP", "PR-rigid", "RP-rigid", "PR-5links"]
# Closed-form kinematics against Drake's tree: both are exact, so the only
# error is rounding on O(0.1 m) lengths.
KIN_TOL = 1e-12


@pytest.mark.parametrize("params", VARIANTS, ids=IDS)
def test_structure(params):
    plant, h = MakeNeedlePlant(params)
    n = params.n_links
    nq = 2 if params.rigid else 2 + (n - 1)
    assert plant.is_finalized()
    assert plant.num_positions() == nq, "nq: α, θ and one γ per pseudo joint"
    assert plant.num_velocities() == nq
    assert plant.num_actuators() == 2, "only insertion and rotation are actuated"
    assert plant.num_continuous_states() == 2 * nq, "time_step=0 is continuous"
    assert np.all(plant.gravity_field().gravity_vector() == 0.0)
    assert h.insertion_joint.name() == "insertion"
    assert h.rotation_joint.name() == "rotation"
    assert [j.name() for j in h.pseudo_joints] == (
        [] if params.rigid else [f"pseudo{k + 1}" for k in range(n - 1)]
    )
    assert [b.name() for b in h.link_bodies] == [f"link{k + 1}" for k in range(n)]
    assert [f.name() for f in h.node_frames] == [f"node{k + 1}" for k in range(n)]
    assert h.carriage_body.name() == "carriage"
    assert (h.pivot_body is None) == (params.base_order == "PR")
    names = needle_coordinate_names(params)
    assert h.insertion_joint.position_start() == names.index("alpha")
    assert h.rotation_joint.position_start() == names.index("theta")
    for k, joint in enumerate(h.pseudo_joints):
        assert joint.position_start() == names.index(f"gamma{k + 1}")
    # u = [F_in, τ_in] in both orders.
    B = plant.MakeActuationMatrix()
    expected = np.zeros((nq, 2))
    expected[names.index("alpha"), 0] = 1.0
    expected[names.index("theta"), 1] = 1.0
    np.testing.assert_array_equal(B, expected)


def test_builder_variant_is_finalized_and_owned():
    builder = DiagramBuilder()
    plant, _ = AddNeedlePlant(builder, NeedleConfig())
    assert plant.is_finalized()
    assert plant.get_name() == "needle_plant"
    diagram = builder.Build()
    assert diagram.num_continuous_states() == 8


@pytest.mark.parametrize("params", VARIANTS, ids=IDS)
def test_kinematics_match_drake(params, rng):
    plant, h = MakeNeedlePlant(params)
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, plant.num_positions())
        plant.SetPositions(context, q)
        positions = needle_node_positions(params, q)
        jacobians = node_jacobians(params, q)
        for k, frame in enumerate(h.node_frames):
            p = plant.CalcPointsPositions(context, frame, np.zeros(3), world).ravel()
            np.testing.assert_allclose(p[:2], positions[k], rtol=0, atol=KIN_TOL)
            assert p[2] == 0.0, "planar"
            J = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world
            )
            np.testing.assert_allclose(J[:2], jacobians[k], rtol=0, atol=KIN_TOL)
            assert np.all(J[2] == 0.0)
        # The base is link 1's body origin.
        X = plant.EvalBodyPoseInWorld(context, h.link_bodies[0])
        np.testing.assert_allclose(
            X.translation()[:2], needle_base_position(params, q), atol=KIN_TOL
        )
        # Link directions: the body's −y axis; normals: its +x axis.
        directions, normals = link_directions(params, q)
        for k, body in enumerate(h.link_bodies):
            R = plant.EvalBodyPoseInWorld(context, body).rotation().matrix()
            np.testing.assert_allclose(-R[:2, 1], directions[k], atol=KIN_TOL)
            np.testing.assert_allclose(R[:2, 0], normals[k], atol=KIN_TOL)


def test_tip_pose_closed_form():
    # Hand computation, L = 50 mm: base at (0, −α); link 1 straight down to
    # (0, −α − L); γ1 = π/2 turns links 2 and 3 to +x, so the tip is at
    # (2L, −α − L) with heading π/2.
    params = NeedleConfig()
    alpha, L = 0.01, params.link_length
    q = np.array([alpha, 0.0, np.pi / 2, 0.0])
    np.testing.assert_allclose(
        tip_pose(params, q), [2 * L, -alpha - L, np.pi / 2], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(link_angles(params, q), [0, np.pi / 2, np.pi / 2])
    # RP, q = [θ, α, γ1, γ2] = [π/2, α, −π/2, 0]: the base is α d(π/2) =
    # (α, 0); link 1 points along +x to (α + L, 0); links 2–3 point down.
    rp = NeedleConfig(base_order="RP")
    q = np.array([np.pi / 2, alpha, -np.pi / 2, 0.0])
    np.testing.assert_allclose(
        tip_pose(rp, q), [alpha + L, -2 * L, 0.0], rtol=0, atol=1e-15
    )


@pytest.mark.parametrize("order", ["PR", "RP"])
def test_springs_give_minus_kb_gamma(order, rng):
    # At v = 0 there are no Coriolis or damping forces, so M v̇ = τ_spring =
    # [0, 0, −kb γ1, −kb γ2] (the F of (8.14) without tissue or inputs).
    params = NeedleConfig(base_order=order)
    plant, _ = MakeNeedlePlant(params)
    context = plant.CreateDefaultContext()
    q = rng.uniform(-0.5, 0.5, 4)
    plant.SetPositions(context, q)
    plant.get_actuation_input_port().FixValue(context, np.zeros(2))
    vdot = plant.EvalTimeDerivatives(context).CopyToVector()[4:]
    tau = plant.CalcMassMatrix(context) @ vdot
    expected = np.r_[0.0, 0.0, -params.bending_stiffness * q[2:]]
    # M v̇ reproduces τ up to the conditioning of M (entries 6e-7 … 0.2).
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-14)


def test_rigid_mass_matrix_against_8_3_and_8_4():
    # (8.3)–(8.4): M = diag(3m, 14 m L² + 3 I). The PR plant adds the
    # carriage to M_αα and has the cross term M_αθ = −(1+2+3) m L sin θ,
    # which (8.3)–(8.4) omit (zero only at θ = 0). Exact sums of products:
    # 1e-15 relative to each entry.
    params = NeedleConfig(rigid=True)
    plant, _ = MakeNeedlePlant(params)
    context = plant.CreateDefaultContext()
    m, L, link_inertia, mc = (
        params.link_mass,
        params.link_length,
        params.link_inertia,
        params.carriage_mass,
    )
    for alpha, theta in [(0.0, 0.0), (0.02, np.pi / 4), (-0.03, 2.0)]:
        plant.SetPositions(context, [alpha, theta])
        M = plant.CalcMassMatrix(context)
        np.testing.assert_allclose(M[0, 0], 3 * m + mc, rtol=1e-14)
        np.testing.assert_allclose(
            M[1, 1], 14 * m * L**2 + 3 * link_inertia, rtol=1e-14
        )
        np.testing.assert_allclose(
            M[0, 1], -6 * m * L * np.sin(theta), rtol=1e-12, atol=1e-20
        )
    # RP: diagonal, but M_θθ = Σ m (α + iL)² + 3I + carriage + pivot arm.
    rp = NeedleConfig(rigid=True, base_order="RP")
    plant, _ = MakeNeedlePlant(rp)
    context = plant.CreateDefaultContext()
    box_izz = mc * (0.02**2 + 0.02**2) / 12.0  # 20 mm carriage cube
    for theta, alpha in [(0.0, 0.0), (np.pi / 4, 0.02)]:
        plant.SetPositions(context, [theta, alpha])
        M = plant.CalcMassMatrix(context)
        inertia = sum(m * (alpha + i * L) ** 2 for i in (1, 2, 3)) + 3 * link_inertia
        inertia += mc * alpha**2 + box_izz + link_inertia  # carriage, then pivot arm
        np.testing.assert_allclose(M[1, 1], 3 * m + mc, rtol=1e-14)
        np.testing.assert_allclose(M[0, 0], inertia, rtol=1e-12)
        assert abs(M[0, 1]) < 1e-18


def _thesis_kinetic_energy(params, alpha_dot, theta_dot):
    """Eq. (8.2) for n links, plus the carriage translating with α̇."""
    m, L, link_inertia = params.link_mass, params.link_length, params.link_inertia
    n = params.n_links
    links = sum(m * (alpha_dot**2 + (i * L * theta_dot) ** 2) for i in range(1, n + 1))
    return 0.5 * links + 0.5 * n * link_inertia * theta_dot**2


def test_kinetic_energy_8_2_holds_only_where_documented():
    # (8.2) assumes ḃ = α̇ d(θ). PR: exact at θ = 0 (d(0) = −e_y), off by
    # −Σ m i L α̇ θ̇ sin θ elsewhere. RP: exact at α = 0 (carriage inertia
    # aside), off by the (α + iL)² terms elsewhere.
    qdot = np.array([0.002, 0.04])  # §8.7.2: α̇ = 0.2 cm/s, θ̇ = 0.04 rad/s
    params = NeedleConfig(rigid=True, carriage_mass=1e-9)
    plant, _ = MakeNeedlePlant(params)
    context = plant.CreateDefaultContext()
    K_thesis = _thesis_kinetic_energy(params, *qdot)
    for theta, exact in [(0.0, True), (np.pi / 4, False)]:
        plant.SetPositions(context, [0.02, theta])
        K = 0.5 * qdot @ plant.CalcMassMatrix(context) @ qdot
        carriage = 0.5 * 1e-9 * qdot[0] ** 2
        cross = -6 * params.link_mass * params.link_length * qdot[0] * qdot[1]
        cross *= np.sin(theta)
        np.testing.assert_allclose(K, K_thesis + carriage + cross, rtol=1e-12)
        assert (abs(cross) < 1e-20) == exact


def test_node_spring_tissue_force_law(rng):
    params = NeedleConfig()
    q0 = np.array([0.02, np.pi / 4, 0.0, 0.0])
    anchors = needle_node_positions(params, q0)
    k_par, k_perp = 1e4, 3e3
    tissue = NodeSpringTissue(params, anchors, k_par, k_perp, [1, 2])
    context = tissue.CreateDefaultContext()
    q = q0 + rng.normal(scale=1e-3, size=4)
    tissue.get_state_input_port().FixValue(context, np.r_[q, np.zeros(4)])
    tau = tissue.get_generalized_force_output_port().Eval(context)
    positions = needle_node_positions(params, q)
    directions, normals = link_directions(params, q)
    jac = node_jacobians(params, q)
    expected = np.zeros(4)
    for k in (1, 2):
        K = k_par * np.outer(directions[k], directions[k])
        K += k_perp * np.outer(normals[k], normals[k])
        expected -= jac[k].T @ K @ (positions[k] - anchors[k])
    np.testing.assert_allclose(tau, expected, rtol=1e-13, atol=1e-18)
    tissue.get_state_input_port().FixValue(context, np.r_[q0, np.zeros(4)])
    np.testing.assert_array_equal(
        tissue.get_generalized_force_output_port().Eval(context), np.zeros(4)
    )


def test_node_spring_tissue_linearizes_with_the_plant():
    # Linearize needs AutoDiffXd conversion of every system in the diagram.
    params = NeedleConfig()
    builder = DiagramBuilder()
    plant, _ = AddNeedlePlant(builder, params)
    anchors = needle_node_positions(params, np.zeros(4))
    tissue = builder.AddSystem(NodeSpringTissue(params, anchors, 1e4, 1e4, [0, 1, 2]))
    builder.Connect(plant.get_state_output_port(), tissue.get_state_input_port())
    builder.Connect(
        tissue.get_generalized_force_output_port(),
        plant.get_applied_generalized_force_input_port(),
    )
    builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    diagram = builder.Build()
    assert tissue.ToAutoDiffXd() is not None
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, np.zeros(2))
    linear = Linearize(diagram, context)
    # With springs at every node there is no zero eigenvalue and every mode
    # is damped (joint damping), so the equilibrium is asymptotically stable.
    assert np.all(np.linalg.eigvals(linear.A()).real < 0)


def test_kinematics_accept_autodiff():
    params = NeedleConfig()
    q = np.array(
        [AutoDiffXd(v, np.eye(4)[i]) for i, v in enumerate([0.02, 0.3, 0.1, -0.2])]
    )
    tip = needle_node_positions(params, q)[-1]
    jac = node_jacobians(params, np.array([0.02, 0.3, 0.1, -0.2]))[-1]
    np.testing.assert_allclose(
        np.array([t.derivatives() for t in tip]), jac, rtol=0, atol=1e-15
    )


@pytest.mark.parametrize(
    "change, message",
    [
        ({"n_links": 0}, "n_links"),
        ({"link_length": 0.0}, "link_length"),
        ({"link_mass": -1.0}, "link_mass"),
        ({"bending_stiffness": float("nan")}, "bending_stiffness"),
        ({"insertion_damping": -1.0}, "insertion_damping"),
        ({"base_order": "PP"}, "base_order"),
    ],
)
def test_validation(change, message):
    with pytest.raises(ValueError, match=message):
        MakeNeedlePlant(NeedleConfig(**change))


def test_bad_q_shape():
    with pytest.raises(ValueError, match="q must have shape"):
        needle_node_positions(NeedleConfig(), np.zeros(3))


def test_thesis_base_motion_8_2_is_not_holonomic():
    # (8.2) moves the base along the needle's own axis: ḃ = α̇ d(θ). On
    # (b_x, b_y, θ) that is X_α = (sin θ, −cos θ, 0), X_θ = (0, 0, 1), and
    # [X_θ, X_α] = (cos θ, sin θ, 0) = n(θ) is independent of both, so by
    # Frobenius no holonomic base position b(α, θ) has this velocity.
    from teleop_drake.controllability import VectorField, lie_bracket, rank_report

    x_alpha = VectorField(
        lambda x: np.array([np.sin(x[2]), -np.cos(x[2]), 0.0]),
        lambda x: np.array(
            [[0, 0, np.cos(x[2])], [0, 0, np.sin(x[2])], [0, 0, 0]], dtype=float
        ),
        name="X_alpha",
    )
    x_theta = VectorField(
        lambda x: np.array([0.0, 0.0, 1.0]), lambda x: np.zeros((3, 3)), name="X_theta"
    )
    point = np.array([0.0, -0.02, np.pi / 4])
    bracket, _ = lie_bracket(x_theta, x_alpha, point)
    _, normals = link_directions(NeedleConfig(rigid=True), np.array([0.02, np.pi / 4]))
    np.testing.assert_allclose(bracket[:2], normals[0], atol=1e-16)
    columns = np.column_stack([x_alpha(point), x_theta(point), bracket])
    assert rank_report(columns).rank == 3


def test_thesis_preset_and_its_needle():
    """kb = 5000 µN·m/rad on 50 mm links (§8.7.2) is EI = kb L = 2.5e-4 N·m²."""
    p = NeedleConfig()
    assert flexural_rigidity(p) == pytest.approx(2.5e-4, rel=1e-15)
    # a solid steel wire of that EI: D = (64 EI / (π E))^(1/4) ≈ 0.40 mm
    D = solid_wire_diameter(flexural_rigidity(p))
    assert STEEL_YOUNGS_MODULUS * np.pi * D**4 / 64 == pytest.approx(2.5e-4, rel=1e-12)
    assert 0.39e-3 < D < 0.41e-3
    with pytest.raises(ValueError, match="rigidity"):
        solid_wire_diameter(0.0)


def test_refine_needle_keeps_the_beam():
    p = refine_needle(NeedleConfig(), 15)
    assert p.n_links == 15 and p.link_length == pytest.approx(0.01, rel=1e-15)
    # same EI, total length and mass per length (round-off of one division)
    assert flexural_rigidity(p) == pytest.approx(
        flexural_rigidity(NeedleConfig()), rel=1e-14
    )
    assert p.bending_stiffness == pytest.approx(0.025, rel=1e-14)
    assert p.n_links * p.link_mass == pytest.approx(
        3 * NeedleConfig().link_mass, rel=1e-14
    )
    with pytest.raises(ValueError, match="n_links"):
        refine_needle(NeedleConfig(), 0)


def test_tube_needle_22G():
    D, d = NEEDLE_GAUGES["22G"]
    p = tube_needle(D, d, 0.15, 10)
    area_moment = np.pi * (D**4 - d**4) / 64
    assert p.bending_stiffness * p.link_length == pytest.approx(
        200e9 * area_moment, rel=1e-14
    )
    assert p.link_mass == pytest.approx(
        7850 * np.pi * (D**2 - d**2) / 4 * 0.015, rel=1e-14
    )
    # the 22G steel tube is ~9× stiffer in bending than the thesis preset
    assert 8 < flexural_rigidity(p) / flexural_rigidity(NeedleConfig()) < 10
    with pytest.raises(ValueError, match="inner_diameter"):
        tube_needle(D, D, 0.15, 10)


def test_hub_inertia_adds_to_the_rotation():
    plain, _ = MakeNeedlePlant(NeedleConfig())
    hub, _ = MakeNeedlePlant(NeedleConfig(hub_inertia=1e-6))
    M0 = plain.CalcMassMatrix(plain.CreateDefaultContext())
    M1 = hub.CalcMassMatrix(hub.CreateDefaultContext())
    expected = M0.copy()
    expected[1, 1] += 1e-6  # θ is coordinate 1 ("PR")
    np.testing.assert_allclose(M1, expected, rtol=1e-12, atol=1e-18)
    with pytest.raises(ValueError, match="hub_inertia"):
        MakeNeedlePlant(NeedleConfig(hub_inertia=-1.0))
