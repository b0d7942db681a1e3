"""Needle–tissue interaction (thesis §8.5.1, §8.6): force laws, J^T F, FE coupling, events.

* bevel-tip forces (8.17)–(8.18) at hand-computed values, the symmetric tip,
  the parameter ranges;
* the friction law (8.15) and its smoothed stick band;
* ``τ = J_pᵀ F`` against Drake's ``ExternallyAppliedSpatialForce``;
* static coupling against the condensed stiffness of (8.5) and a direct
  constrained solve; dynamic coupling has the static solution as equilibrium;
* one-step engage/cut events (``EvalUniquePeriodicDiscreteUpdate``);
* the controller's command equations.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce

from teleop_drake.diagrams.needle_insertion import (
    TissueBlockConfig,
    make_insertion_tissue,
)
from teleop_drake.systems.needle import (
    MakeNeedlePlant,
    NeedleConfig,
    needle_coordinate_names,
)
from teleop_drake.systems.needle_control import (
    NeedlePoseSensor,
    TipTargetingConfig,
    TipTargetingController,
)
from teleop_drake.systems.needle_cut_state import NODE_STATUS
from teleop_drake.systems.needle_forces import (
    BevelTipConfig,
    ShaftFrictionConfig,
    bevel_tip_forces,
    point_generalized_force,
    shaft_friction_force,
    tip_forces,
)
from teleop_drake.systems.needle_kinematics import (
    needle_base_position,
    needle_kinematics,
    node_jacobians,
)
from teleop_drake.systems.needle_presets import refine_needle
from teleop_drake.systems.needle_tissue import (
    SUMMARY_FIELDS,
    InteractionConfig,
    NeedleTissueInteraction,
)

# Closed forms evaluated two ways: rounding only.
EXACT = 1e-14


# ---------------------------------------------------------------- bevel tip
def test_bevel_forces_hand_computed():
    # eq. (8.17)–(8.18) in the printed tan form, λ = 30°, β = 3° (β/λ = 0.1),
    # K_T = 8 kN/m², a = 0.5 mm, b = 1.8 mm
    KT, a, b, lam, beta = 8e3, 0.5e-3, 1.8e-3, math.radians(30), math.radians(3)
    ratio = (math.tan(lam) - math.tan(beta)) / (1 + math.tan(lam) * math.tan(beta))
    P_ref = KT * b**2 / 2 * math.sin(lam) * ratio
    Q_ref = KT * b**2 / 2 * math.cos(lam) * ratio - KT * a**2 / 2 * math.tan(beta)
    P, Q = bevel_tip_forces(KT, a, b, lam, beta)
    assert P == pytest.approx(P_ref, rel=EXACT)
    assert Q == pytest.approx(Q_ref, rel=EXACT)
    # the same numbers written out: 0.01296 N · tan 27° · (sin 30°, cos 30°)
    assert P == pytest.approx(0.01296 * 0.5095254494944288 * 0.5, rel=1e-13)
    assert Q == pytest.approx(
        0.01296 * 0.5095254494944288 * math.sqrt(3) / 2 - 1e-3 * 0.05240777928304121,
        rel=1e-13,
    )


def test_bevel_forces_special_angles():
    # λ = 45°, β = 0: tan(λ − β) = 1, P = Q = K_T b²/2 · √2/2 (no edge-a load)
    P, Q = bevel_tip_forces(1e4, 2e-3, 1e-3, math.pi / 4, 0.0)
    assert P == pytest.approx(5e-3 * math.sqrt(0.5), rel=EXACT)
    assert Q == pytest.approx(P, rel=EXACT)
    # β = λ: the face load vanishes, only the edge-a term is left
    P, Q = bevel_tip_forces(1e4, 2e-3, 1e-3, math.pi / 4, math.pi / 4)
    assert P == 0.0
    assert Q == pytest.approx(-1e4 * 4e-6 / 2, rel=EXACT)
    # units: K_T (N/m²) × area (m²) = N, linear in K_T
    assert bevel_tip_forces(2e4, 1e-3, 1e-3, 0.5, 0.05)[0] == pytest.approx(
        2 * bevel_tip_forces(1e4, 1e-3, 1e-3, 0.5, 0.05)[0], rel=EXACT
    )


def test_symmetric_tip_has_no_lateral_force():
    bevel = BevelTipConfig()
    sym = BevelTipConfig(kind="symmetric")
    assert tip_forces(sym)[1] == 0.0
    assert tip_forces(sym)[0] == tip_forces(bevel)[0]  # same axial P
    assert tip_forces(bevel)[1] > 0.0  # default bevel pushes towards +n


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"KT": -1.0}, "KT"),
        ({"KT": float("nan")}, "KT"),
        ({"a": -1e-3}, "a"),
        ({"b": -1e-3}, "b"),
        ({"bevel_angle": 0.0}, "bevel_angle"),
        ({"bevel_angle": math.pi / 2}, "bevel_angle"),
        ({"beta": -0.01}, "beta"),
        ({"beta": 0.6}, "beta"),
    ],
)
def test_bevel_forces_reject_nonsense(kwargs, name):
    args = {"KT": 8e3, "a": 5e-4, "b": 1.8e-3, "bevel_angle": 0.5, "beta": 0.05}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        bevel_tip_forces(**args)


def test_tip_params_validation():
    with pytest.raises(ValueError, match="kind"):
        tip_forces(BevelTipConfig(kind="conical"))
    with pytest.raises(ValueError, match="side"):
        tip_forces(BevelTipConfig(side=0))


# ----------------------------------------------------------------- friction
def test_friction_law():
    cn, bn, vs, d = 2.0, 20.0, 1e-3, 0.04
    # eq. (8.15) during insertion faster than the stick band: exact
    assert shaft_friction_force(0.01, d, cn, bn, vs) == pytest.approx(
        (cn + bn * 0.01) * d, rel=EXACT
    )
    # withdrawal: the mirror image (friction opposes the motion)
    assert shaft_friction_force(-0.01, d, cn, bn, vs) == pytest.approx(
        -(cn + bn * 0.01) * d, rel=EXACT
    )
    # stick band: linear ramp through 0, continuous at ±v_s
    assert shaft_friction_force(0.0, d, cn, bn, vs) == 0.0
    assert shaft_friction_force(0.5 * vs, d, cn, bn, vs) == pytest.approx(
        (0.5 * cn + bn * 0.5 * vs) * d, rel=EXACT
    )
    assert shaft_friction_force(vs, d, cn, bn, vs) == pytest.approx(
        (cn + bn * vs) * d, rel=EXACT
    )
    # no contact, no friction; v_s = 0 is the discontinuous Coulomb sign
    assert shaft_friction_force(0.01, 0.0, cn, bn, vs) == 0.0
    assert shaft_friction_force(1e-9, d, cn, 0.0, 0.0) == pytest.approx(
        cn * d, rel=EXACT
    )
    with pytest.raises(ValueError, match="contact_length"):
        shaft_friction_force(0.01, -1e-3, cn, bn, vs)
    with pytest.raises(ValueError, match="stick_velocity"):
        shaft_friction_force(0.01, d, cn, bn, -1.0)


# --------------------------------------------------------- kinematics, J^T F
PARAMS = [
    NeedleConfig(),
    NeedleConfig(base_order="RP"),
    NeedleConfig(rigid=True),
    NeedleConfig(n_links=4, link_length=0.04),
]
IDS = ["PR", "RP", "rigid", "4links"]


@pytest.mark.parametrize("params", PARAMS, ids=IDS)
def test_kinematics_match_needle_module(params, rng):
    nq = len(needle_coordinate_names(params))
    for _ in range(5):
        q = rng.normal(scale=0.4, size=nq)
        pts, _, _, jac = needle_kinematics(params, q)
        np.testing.assert_allclose(pts[0], needle_base_position(params, q), atol=EXACT)
        np.testing.assert_allclose(jac[1:], node_jacobians(params, q), atol=EXACT)
        # the base Jacobian against central differences (truncation ~h² = 1e-12)
        h = 1e-6
        fd = np.column_stack(
            [
                (
                    needle_base_position(params, q + h * e)
                    - needle_base_position(params, q - h * e)
                )
                / (2 * h)
                for e in np.eye(nq)
            ]
        )
        np.testing.assert_allclose(jac[0], fd, atol=1e-9)


@pytest.mark.parametrize("params", PARAMS, ids=IDS)
def test_generalized_force_equals_drake_spatial_force(params, rng):
    """J_pᵀ F equals Drake's response to the same ExternallyAppliedSpatialForce."""
    plant, h = MakeNeedlePlant(params)
    ctx = plant.CreateDefaultContext()
    nq = plant.num_positions()
    plant.get_actuation_input_port().FixValue(ctx, np.zeros(2))
    plant.get_applied_generalized_force_input_port().FixValue(ctx, np.zeros(nq))
    for _ in range(4):
        q = rng.normal(scale=0.3, size=nq)
        plant.SetPositionsAndVelocities(ctx, np.concatenate([q, rng.normal(size=nq)]))
        link = int(rng.integers(params.n_links))
        ell = float(rng.uniform(-0.2, 1.2) * params.link_length)
        F = rng.normal(size=2)

        def accel(force, link=link, ell=ell):
            f = ExternallyAppliedSpatialForce()
            f.body_index = h.link_bodies[link].index()
            f.p_BoBq_B = [0.0, -ell, 0.0]
            f.F_Bq_W = SpatialForce(np.zeros(3), [force[0], force[1], 0.0])
            plant.get_applied_spatial_force_input_port().FixValue(
                ctx, AbstractValue.Make([f])
            )
            return plant.EvalTimeDerivatives(ctx).CopyToVector()[nq:]

        tau_drake = plant.CalcMassMatrix(ctx) @ (accel(F) - accel(np.zeros(2)))
        tau = point_generalized_force(params, q, link, ell, F)
        # both exact; M (v̇_F − v̇_0) loses digits to the 0.25 g link masses (M ~ 1e-7)
        np.testing.assert_allclose(
            tau, tau_drake, rtol=1e-10, atol=1e-10 * np.abs(tau).max()
        )


def test_point_generalized_force_validation():
    with pytest.raises(ValueError, match="link"):
        point_generalized_force(NeedleConfig(), np.zeros(4), 3, 0.0, [1.0, 0.0])
    with pytest.raises(ValueError, match="force"):
        point_generalized_force(NeedleConfig(), np.zeros(4), 0, 0.0, [1.0])


# ------------------------------------------------------------- FE coupling
STATIC_TOL = 1e-9  # dense inverses of ~1e3 N/m compliance blocks: ~1e-12 relative


@pytest.fixture(scope="module")
def tissue():
    return make_insertion_tissue(TissueBlockConfig())


def _state(
    n_path,
    stick=-1,
    offset=(0.0, 0.0),
    cut=(),
    axis=(0.0, -1.0),
    stations=None,
    lateral=None,
    front=0.0,
):
    xd = np.zeros(2 + 7 * n_path)
    xd[0], xd[1] = float(front), float(stick)
    nodes = xd[2:].reshape(n_path, 7)
    if stick >= 0:
        nodes[stick, 0] = NODE_STATUS["stick"]
        nodes[stick, 1:3] = offset
    for i, k in enumerate(cut):
        nodes[k, 0] = NODE_STATUS["cut"]
        nodes[k, 3:5] = axis
        nodes[k, 5] = stations[i]
        nodes[k, 6] = lateral[i]
    return xd


def _interaction(tissue, coupling="static", kind="symmetric", needle=None):
    model, path = tissue
    needle = needle or NeedleConfig()
    params = InteractionConfig(tip=BevelTipConfig(kind=kind), coupling=coupling)
    return NeedleTissueInteraction(needle, model, path, params)


def _context(system, q, v, xd, tissue_state=None):
    ctx = system.CreateDefaultContext()
    system.get_needle_state_input_port().FixValue(ctx, np.concatenate([q, v]))
    system.set_cut_state(ctx, xd)
    if tissue_state is not None:
        system.set_tissue_state(ctx, *tissue_state)
    return ctx


def _cut_state(values):
    """The ``cut_state`` of an update's discrete values (group 0)."""
    return values.get_vector(0).CopyToVector()


def _straight_case(tissue):
    """Tip exactly on path node 2 (10 mm deep), nodes 0, 1 cut on the straight channel."""
    model, path = tissue
    X = model.mesh.nodes[path]
    alpha = -X[2, 1] - 0.15  # tip y = −0.15 − α
    q = np.array([alpha, 0.0, 0.0, 0.0])
    offset = np.array([1e-4, 2e-4])
    lateral = np.array([3e-5, -2e-5])
    xd = _state(
        path.size,
        stick=2,
        offset=offset,
        cut=(0, 1),
        stations=-X[:2, 1],
        lateral=lateral,
        front=X[0, 1] - X[2, 1],
    )
    wd = np.concatenate([model.mesh.dofs(path[:2], "x"), model.mesh.dofs(path[2])])
    uw = np.concatenate([lateral, offset])  # channel x = 0: u_x = e; tip on X_2: u = a
    return q, xd, wd, uw


def test_static_coupling_equals_condensed_stiffness(tissue):
    model, path = tissue
    sys_ = _interaction(tissue)
    q, xd, wd, uw = _straight_case(tissue)
    ctx = _context(sys_, q, np.zeros(4), xd)
    u = sys_.get_tissue_displacement_output_port().Eval(ctx)
    np.testing.assert_allclose(
        u, model.condensed_displacements(wd, uw), atol=STATIC_TOL * np.abs(uw).max()
    )
    Fw = model.working_forces(wd, uw)  # forces on the tissue, eq. (8.5)
    P, _ = sys_.tip_force_magnitudes
    needle = NeedleConfig()
    L = needle.link_length
    X = model.mesh.nodes[path]
    tip_y = -0.15 - q[0]
    # shaft nodes: −F_x at the crossing point of link 3; tip: −F_w − P d (d = −e_y)
    tau = sum(
        point_generalized_force(needle, q, 2, L - (X[k, 1] - tip_y), [-Fw[k], 0.0])
        for k in range(2)
    )
    tau = tau + point_generalized_force(
        needle, q, 2, L, -Fw[2:] - P * np.array([0, -1.0])
    )
    got = sys_.get_generalized_force_output_port().Eval(ctx)
    np.testing.assert_allclose(
        got, tau, rtol=STATIC_TOL, atol=STATIC_TOL * np.abs(tau).max()
    )
    summary = dict(
        zip(SUMMARY_FIELDS, sys_.get_interaction_output_port().Eval(ctx), strict=True)
    )
    assert summary["stick_node"] == 2 and summary["cut_count"] == 2
    assert summary["tip_axial_force"] == pytest.approx(
        -Fw[3] + P, rel=1e-9
    )  # −F·d, d = −e_y
    assert (
        summary["friction_force"] == 0.0
    )  # v = 0: inside the stick band, at its centre
    assert summary["contact_length"] == pytest.approx(X[0, 1] - tip_y, rel=1e-12)


def test_static_coupling_rotated_channel(tissue):
    """A tilted channel: the lateral constraint along n_c against a direct KKT solve."""
    model, path = tissue
    sys_ = _interaction(tissue)
    phi = 0.1
    q = np.array([0.012, phi, 0.0, 0.0])
    d = np.array([math.sin(phi), -math.cos(phi)])
    n = np.array([math.cos(phi), math.sin(phi)])
    pts, _, _, _ = needle_kinematics(NeedleConfig(), q)
    X = model.mesh.nodes[path]
    stations = X[:2] @ d
    lateral = np.array([2e-5, 4e-5])
    xd = _state(path.size, cut=(0, 1), axis=d, stations=stations, lateral=lateral)
    ctx = _context(sys_, q, np.zeros(4), xd)
    u = sys_.get_tissue_displacement_output_port().Eval(ctx)
    # prescribed: n·(X_k + u_k) = n·c_k + e_k, c_k on the straight needle at station s_k
    c = (
        np.array([n @ (pts[0] + (s - d @ pts[0]) * d) for s in stations])
        + lateral
        - X[:2] @ n
    )
    free = model.free_dofs
    T = np.zeros((2, free.size))
    for r, k in enumerate(path[:2]):
        T[r, np.searchsorted(free, 2 * k)] = n[0]
        T[r, np.searchsorted(free, 2 * k + 1)] = n[1]
    K = model.K[free][:, free].toarray()
    kkt = np.block([[K, T.T], [T, np.zeros((2, 2))]])
    sol = sla.solve(kkt, np.concatenate([np.zeros(free.size), c]))
    expected = np.zeros(model.n_dofs)
    expected[free] = sol[: free.size]
    np.testing.assert_allclose(u, expected, atol=STATIC_TOL * np.abs(c).max())
    # no axial FE force on a channel node: the force on the tissue is along n only
    f_nodes = (model.K @ u).reshape(-1, 2)[path[:2]]
    np.testing.assert_allclose(f_nodes @ d, 0.0, atol=1e-9 * np.abs(f_nodes).max())


def test_dynamic_coupling_has_the_static_equilibrium(tissue):
    """A tissue at rest in the static solution is a fixed point of the Newmark step."""
    model, _ = tissue
    q, xd, wd, uw = _straight_case(tissue)
    static = _interaction(tissue)
    dyn = _interaction(tissue, coupling="dynamic")
    u_static = model.condensed_displacements(wd, uw)
    free = dyn.free_dofs()
    zero = np.zeros(free.size)
    ctx_d = _context(dyn, q, np.zeros(4), xd, (u_static[free], zero, zero))
    ctx_d.SetTime(1e-3)  # the end of the step from t_k = 0
    ctx_s = _context(static, q, np.zeros(4), xd)
    for port in ("generalized_force", "interaction", "tissue_displacement"):
        a = dyn.GetOutputPort(port).Eval(ctx_d)
        b = static.GetOutputPort(port).Eval(ctx_s)
        # two factorizations of well-conditioned SPD systems: round-off of the solves
        np.testing.assert_allclose(
            a, b, rtol=1e-8, atol=1e-8 * max(np.abs(b).max(), 1e-30)
        )
    u, _, acc = dyn.tissue_state(dyn.EvalUniquePeriodicDiscreteUpdate(ctx_d))
    np.testing.assert_allclose(u, u_static[free], atol=1e-8 * np.abs(u_static).max())
    scale = (
        np.abs(model.K @ u_static).max() / model.M[free].min()
    )  # accelerations' scale
    np.testing.assert_allclose(acc, 0.0, atol=1e-8 * scale)


def test_engage_then_cut_events(tissue):
    """One event at a time: the tip engages node 0, then cuts it past F_cut."""
    model, path = tissue
    sys_ = _interaction(tissue)
    X0 = model.mesh.nodes[path[0]]
    # tip 0.1 mm past the surface node, nothing engaged yet
    alpha = -X0[1] - 0.15 + 1e-4
    q = np.array([alpha, 0.0, 0.0, 0.0])
    xd = _state(path.size)
    ctx = _context(sys_, q, np.zeros(4), xd)
    new = _cut_state(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert new[1] == 0 and new[2] == NODE_STATUS["stick"]
    assert new[0] == pytest.approx(1e-4, abs=EXACT), "the front is the tip depth"
    np.testing.assert_allclose(
        new[3:5], X0 - np.array([0.0, -0.15 - alpha]), atol=EXACT
    )
    # push the engaged node down until its force exceeds F_cut: it is cut
    sys_.set_cut_state(ctx, new)
    k_yy = model.condensed_stiffness(model.mesh.dofs(path[0]))[1, 1]
    depth = 1.2 * sys_._fcut / k_yy
    q_push = q.copy()
    q_push[0] = alpha + depth
    sys_.get_needle_state_input_port().FixValue(
        ctx, np.concatenate([q_push, np.zeros(4)])
    )
    summary = dict(
        zip(SUMMARY_FIELDS, sys_.get_interaction_output_port().Eval(ctx), strict=True)
    )
    assert summary["tip_axial_force"] > sys_._fcut
    cut = _cut_state(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
    node0 = cut[2:9]
    assert cut[0] == pytest.approx(1e-4 + depth, abs=EXACT), "the front follows the tip"
    assert node0[0] == NODE_STATUS["cut"]
    np.testing.assert_allclose(
        node0[3:5], [0.0, -1.0], atol=EXACT
    )  # channel axis = heading
    assert node0[6] == pytest.approx(new[3], abs=EXACT)  # lateral offset kept
    assert cut[1] == -1, "node 1 lies 5 mm deeper: not reached, so nothing is engaged"


def test_node_cut_at_the_tip_stays_cut(tissue):
    """Boundary of the release rule: a channel station exactly at the tip (σ = n L)."""
    from dataclasses import replace

    from teleop_drake.diagrams.needle_insertion import insertion_needle

    model, path = tissue
    needle = replace(insertion_needle(), rigid=True)
    sys_ = _interaction(tissue, needle=needle)
    X = model.mesh.nodes[path]
    q = np.array([-X[2, 1] - 0.15, 0.0])
    tip = needle_kinematics(needle, q)[0][-1]
    xd = _state(path.size, cut=(2,), stations=[-tip[1]], lateral=[0.0], front=0.01)
    ctx = _context(sys_, q, np.zeros(2), xd)
    new = _cut_state(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert new[2 + 7 * 2] == NODE_STATUS["cut"]
    # station 1 µm deeper than the (withdrawn) tip: released
    xd = _state(
        path.size, cut=(2,), stations=[-tip[1] + 1e-6], lateral=[0.0], front=0.01
    )
    ctx = _context(sys_, q, np.zeros(2), xd)
    new = _cut_state(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert new[2 + 7 * 2] == NODE_STATUS["released"]


def test_retracting_tip_lets_go_of_its_stick_node(tissue):
    """The straight case's stick node is pulled up (u_y = +0.2 mm): tension on it."""
    sys_ = _interaction(tissue)
    q, xd, _, _ = _straight_case(tissue)
    for speed, status in ((0.0, "stick"), (-0.01, "intact")):
        ctx = _context(sys_, q, np.array([speed, 0.0, 0.0, 0.0]), xd)
        new = _cut_state(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
        assert new[2 + 7 * 2] == NODE_STATUS[status], (speed, new[:2])
        assert new[1] == (2.0 if status == "stick" else -1.0)


@pytest.mark.parametrize(
    "depth, front, expected",
    [
        (-1e-3, 0.0, 0.0),  # above the surface
        (0.5e-3, 0.5e-3, 0.5e-3),  # puncture: the face fills up with depth
        (5e-3, 5e-3, "face"),  # fully embedded
        (5e-3, 4.99e-3, "face"),  # ahead of the front between two events
        (4.5e-3, 5e-3, "face - 0.5e-3"),  # retracted 0.5 mm from the front
        (3e-3, 5e-3, 0.0),  # retracted by more than b cos λ: no face load
    ],
)
def test_bevel_face_load_follows_the_embedding(tissue, depth, front, expected):
    """Q scales with (ℓ / b cos λ)², ℓ the embedded face length (class notes)."""
    model, path = tissue
    sys_ = _interaction(tissue, kind="bevel")
    tip = BevelTipConfig()
    face = tip.edge_b * math.cos(tip.bevel_angle)
    ell = {"face": face, "face - 0.5e-3": face - 0.5e-3}.get(expected, expected)
    X0 = model.mesh.nodes[path[0]]
    q = np.array([-X0[1] - 0.15 + depth, 0.0, 0.0, 0.0])
    ctx = _context(sys_, q, np.zeros(4), _state(path.size, front=front))
    summary = dict(
        zip(SUMMARY_FIELDS, sys_.get_interaction_output_port().Eval(ctx), strict=True)
    )
    _, Q = sys_.tip_force_magnitudes
    # closed forms on exact inputs: a few ulps of the products
    assert summary["bevel_embedded_length"] == pytest.approx(ell, rel=1e-12, abs=1e-18)
    assert summary["tip_lateral_force"] == pytest.approx(
        Q * (ell / face) ** 2, rel=1e-12, abs=1e-18
    )
    assert summary["tip_axial_force"] == 0.0, "P acts only while a node sticks"
    got = sys_.get_generalized_force_output_port().Eval(ctx)
    want = point_generalized_force(
        NeedleConfig(), q, 2, NeedleConfig().link_length, [Q * (ell / face) ** 2, 0.0]
    )
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-18)


def test_interaction_validation(tissue):
    model, path = tissue
    with pytest.raises(ValueError, match="coupling"):
        NeedleTissueInteraction(
            NeedleConfig(), model, path, InteractionConfig(coupling="x")
        )
    with pytest.raises(ValueError, match="cutting_force"):
        NeedleTissueInteraction(
            NeedleConfig(), model, path, InteractionConfig(cutting_force=0.0)
        )
    with pytest.raises(ValueError, match="stick_velocity"):
        NeedleTissueInteraction(
            NeedleConfig(),
            model,
            path,
            InteractionConfig(friction=ShaftFrictionConfig(stick_velocity=0.0)),
        )
    bottom = model.mesh.boundary_nodes("bottom")
    with pytest.raises(ValueError, match="path_nodes"):
        NeedleTissueInteraction(NeedleConfig(), model, bottom[:1], InteractionConfig())


def test_ports_are_named(tissue):
    sys_ = _interaction(tissue)
    assert [
        sys_.get_input_port(i).get_name() for i in range(sys_.num_input_ports())
    ] == ["needle_state"]
    names = [sys_.get_output_port(i).get_name() for i in range(sys_.num_output_ports())]
    assert names == [
        "force_matrix",
        "force_offset",
        "generalized_force",
        "tissue_displacement",
        "interaction",
        "cut_state",
    ]
    assert not sys_.HasDirectFeedthrough(
        0, sys_.get_cut_state_output_port().get_index()
    )
    sensor = NeedlePoseSensor(NeedleConfig())
    assert [sensor.get_output_port(i).get_name() for i in range(2)] == [
        "tip_pose",
        "base_pose",
    ]


# -------------------------------------------------------------- controller
def test_controller_one_step():
    needle = NeedleConfig()
    p = TipTargetingConfig(steering_gain=0.5, target=[0.01, -0.2])
    ctrl = TipTargetingController(needle, p, initial_insertion=0.002)
    ctx = ctrl.CreateDefaultContext()
    q = np.array([0.003, 0.01, 0.0, 0.0])
    v = np.array([0.008, 0.1, 0.0, 0.0])
    ctx.SetTime(0.05)
    ctrl.get_needle_state_input_port().FixValue(ctx, np.concatenate([q, v]))
    u = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    f_in = p.position_gain * (0.002 + 0.01 * 0.05 - q[0]) + p.velocity_gain * (
        0.01 - v[0]
    )
    pts = needle_kinematics(needle, q)[0]
    base, tip = pts[0], pts[-1]
    aim = math.atan2(0.01 - base[0], -(-0.2 - base[1]))  # base → target
    err = math.atan2(0.01 - tip[0], -(-0.2 - tip[1])) - 0.01  # tip heading error
    theta_ref = min(p.max_steering_angle, aim + 0.5 * err)
    tau = p.angle_gain * (theta_ref - q[1]) - p.angle_damping * v[1]
    assert u[0] == pytest.approx(f_in, rel=EXACT)
    assert u[1] == pytest.approx(tau, rel=1e-12)
    # the ramp ends at the stroke; the force saturates
    ctx.SetTime(10.0)
    u = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    assert u[0] == pytest.approx(p.max_force)
    # withdrawal: after the 50 mm stroke the reference ramps back at −v_ref
    pw = TipTargetingConfig(withdrawal_depth=0.02)
    ctrl = TipTargetingController(needle, pw, initial_insertion=0.002)
    ctx = ctrl.CreateDefaultContext()
    for t, alpha_ref, v_ref in ((6.0, 0.002 + 0.04, -0.01), (10.0, 0.002 + 0.03, 0.0)):
        qw = q.copy()
        qw[0] = alpha_ref - 2e-4  # near the reference: the force does not saturate
        ctrl.get_needle_state_input_port().FixValue(ctx, np.concatenate([qw, v]))
        ctx.SetTime(t)
        u = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
        f_in = pw.position_gain * 2e-4 + pw.velocity_gain * (v_ref - v[0])
        assert abs(f_in) < pw.max_force and u[0] == pytest.approx(f_in, rel=1e-9)
    with pytest.raises(ValueError, match="withdrawal_depth"):
        TipTargetingController(needle, TipTargetingConfig(withdrawal_depth=-1.0))
    with pytest.raises(ValueError, match="angle_damping"):
        TipTargetingController(needle, TipTargetingConfig(angle_damping=-1.0))
    with pytest.raises(ValueError, match="target"):
        TipTargetingController(needle, TipTargetingConfig(target=[0.0]))


def test_dynamic_step_solves_the_constrained_newmark_equations(tissue, rng):
    """One event from a random tissue state against a dense KKT solve of (8.16) + Newmark."""
    from teleop_drake.tissue.path_coupling import NEWMARK_BETA, NEWMARK_GAMMA

    model, path = tissue
    q, xd, _, _ = _straight_case(tissue)
    v = np.array([0.01, 0.02, -0.1, 0.05])
    dyn = _interaction(tissue, coupling="dynamic")
    free = dyn.free_dofs()
    nf = free.size
    state = (
        1e-4 * rng.normal(size=nf),
        1e-3 * rng.normal(size=nf),
        rng.normal(size=nf),
    )
    ctx = _context(dyn, q, v, xd, state)
    ctx.SetTime(1e-3)  # the end of the step from t_k = 0
    u1, v1, a1 = dyn.tissue_state(dyn.EvalUniquePeriodicDiscreteUpdate(ctx))
    # independent: the constraint rows and values at q, then the dense KKT system
    pos = {d: i for i, d in enumerate(free)}
    pts, _, _, _ = needle_kinematics(NeedleConfig(), q)
    X = model.mesh.nodes[path]
    rows, values = [], []
    for axis in range(2):  # stick node 2: tip + a − X
        e = np.zeros(nf)
        e[pos[2 * path[2] + axis]] = 1.0
        a = xd[2 + 7 * 2 + 1 : 2 + 7 * 2 + 3]
        rows.append(e)
        values.append((pts[-1] + a - X[2])[axis])
    for k in (0, 1):  # channel x = 0, lateral e_k along +x
        e = np.zeros(nf)
        e[pos[2 * path[k]]] = 1.0
        rows.append(e)
        values.append(pts[2, 0] + xd[2 + 7 * k + 6])
    T = np.array(rows)
    h, beta, gamma = 1e-3, NEWMARK_BETA, NEWMARK_GAMMA
    u0, v0, a0 = state
    u_p = u0 + h * v0 + (0.5 - beta) * h * h * a0
    v_p = v0 + (1 - gamma) * h * a0
    M, C = np.diag(model.M[free]), np.diag(model.C[free])
    K = model.K[free][:, free].toarray()
    # M a1 + C v1 + K u1 = Tᵀ λ with a1 = (u1 − ũ)/(β h²), v1 = ṽ + γ h a1; T u1 = c;
    # the constrained components carry no inertia or damping (their rows of M, C
    # removed: the rows here are single DOFs)
    R = np.diag(T.sum(axis=0))  # 1 on the constrained DOFs
    M, C = M - R @ M, C - R @ C
    A = M / (beta * h * h) + C * gamma / (beta * h) + K
    rhs = M @ u_p / (beta * h * h) + C @ (gamma / (beta * h) * u_p - v_p)
    m = T.shape[0]
    sol = sla.solve(
        np.block([[A, -T.T], [T, np.zeros((m, m))]]), np.concatenate([rhs, values])
    )
    # dense vs sparse LU of the same SPD system: round-off (amplified by 1/(β h²) in a)
    np.testing.assert_allclose(
        u1, sol[:nf], rtol=1e-9, atol=1e-9 * np.abs(sol[:nf]).max()
    )
    a_ref = (sol[:nf] - u_p) / (beta * h * h)
    np.testing.assert_allclose(a1, a_ref, rtol=1e-6, atol=1e-6 * np.abs(a_ref).max())
    v_ref = v_p + gamma * h * a_ref
    np.testing.assert_allclose(v1, v_ref, rtol=1e-6, atol=1e-6 * np.abs(v_ref).max())


@pytest.mark.parametrize("base_order", ["PR", "RP"])
def test_evaluation_jacobians_are_the_derivatives(tissue, base_order):
    """The S-space Jacobians of the evaluation: J_tip, G_q = ∂c/∂q, ∂τ/∂α̇.

    A bent flexible needle, a stick node and two shaft rows on tilted
    channels: the tip Jacobian equals the kinematics' closed form, and the
    rows' ``G_q`` and the friction's ``∂τ/∂α̇`` equal central differences of
    ``c`` and ``τ`` (``c`` is smooth in ``q`` and ``τ`` affine in ``α̇``
    inside the stick band: truncation ~h² |c‴| and rounding ~1e-16 |c| / h
    at h = 1e-7 m or rad, well below 1e-6 of the entries).
    """
    from dataclasses import replace

    # 7.1 mm links: the shaft rows 5 and 10 mm above the tip on two links
    needle = refine_needle(replace(NeedleConfig(), base_order=base_order), 21)
    sys_ = _interaction(tissue, kind="bevel", needle=needle)
    kin = sys_._kin
    q0, xd, _, _ = _straight_case(tissue)
    q = np.zeros(kin.nq)
    q[kin.i_alpha] = q0[0]
    q[kin.i_theta] = 0.01
    q[2:] = 0.004 * np.sin(np.arange(2, kin.nq))  # bent
    nodes = xd[2:].reshape(-1, 7)
    for k, tilt in ((0, 0.05), (1, -0.04)):  # tilted channels
        nodes[k, 3:5] = (math.sin(tilt), -math.cos(tilt))
    v = np.zeros(kin.nq)
    v[kin.i_alpha] = 1e-4  # inside the stick band
    x = np.concatenate([q, v])
    st = sys_._structure(xd[1:])
    ev = sys_._eval.evaluate(x, xd[0], st)
    assert st.n_stick == 2 and st.cut.size == 2
    assert ev.sigma[0] // kin.L != ev.sigma[1] // kin.L  # rows on two links
    J = node_jacobians(needle, q)[-1]
    np.testing.assert_allclose(ev.tip_jacobian, J, rtol=0, atol=EXACT * np.abs(J).max())
    h = 1e-7

    def central(column):
        dx = np.zeros_like(x)
        dx[column] = h
        plus, minus = (sys_._eval.evaluate(x + s * dx, xd[0], st) for s in (1, -1))
        return plus, minus

    for j in range(kin.nq):
        plus, minus = central(j)
        np.testing.assert_allclose(
            ev.Gq[:, j],
            (plus.c - minus.c) / (2 * h),
            rtol=0,
            atol=1e-6 * np.abs(ev.Gq).max(),
        )
    plus, minus = central(kin.nq + kin.i_alpha)
    assert np.abs(ev.force_gradient).max() > 0.0
    np.testing.assert_allclose(
        ev.force_gradient,
        (plus.tau - minus.tau) / (2 * h),
        rtol=0,
        atol=1e-6 * np.abs(ev.force_gradient).max(),
    )


def test_force_model_is_exact_at_the_event_and_first_order_nearby(tissue, rng):
    """``force_offset + force_matrix [q; v]`` against the full evaluation (module docstring)."""
    sys_ = _interaction(tissue, kind="bevel")
    q, xd, _, _ = _straight_case(tissue)
    v = np.array([0.01, 0.0, 0.0, 0.0])
    x = np.concatenate([q, v])
    ctx = _context(sys_, q, v, xd)
    values = sys_.EvalUniquePeriodicDiscreteUpdate(ctx)
    F = values.get_vector(1).CopyToVector().reshape(4, 8, order="F")
    b = values.get_vector(2).CopyToVector()
    sys_.set_cut_state(ctx, _cut_state(values))
    tau = sys_.get_generalized_force_output_port().Eval(ctx)
    # exact at the event: round-off of τ − F x + F x
    np.testing.assert_allclose(b + F @ x, tau, rtol=0, atol=1e-12 * np.abs(F @ x).max())
    for _ in range(3):
        dx = np.concatenate([1e-7 * rng.normal(size=4), 1e-4 * rng.normal(size=4)])
        sys_.get_needle_state_input_port().FixValue(ctx, x + dx)
        moved = sys_.get_generalized_force_output_port().Eval(ctx)
        # second order in dx: the model's error is well below the change it predicts
        assert np.abs(b + F @ (x + dx) - moved).max() < 0.05 * np.abs(moved - tau).max()


def test_cut_structure_memo_follows_the_nodes_state(tissue):
    """The structure is reused while the nodes are unchanged, rebuilt when they change."""
    model, path = tissue
    sys_ = _interaction(tissue)
    q, xd, _, _ = _straight_case(tissue)
    ctx = _context(sys_, q, np.zeros(4), xd)
    first = sys_._cache.Eval(ctx).structure
    sys_.set_cut_state(ctx, xd)  # new values, the same numbers
    assert sys_._cache.Eval(ctx).structure is first
    moved = xd.copy()
    moved[1] = -1.0  # release the stick node: two rows fewer
    moved[2 + 7 * 2] = NODE_STATUS["intact"]
    sys_.set_cut_state(ctx, moved)
    st = sys_._cache.Eval(ctx).structure
    fresh = sys_._structure(moved[1:])
    assert st.rows_node.tolist() == fresh.rows_node.tolist() == [0, 1]
    np.testing.assert_array_equal(st.S, fresh.S)
    # a structure written by the event is the one the next evaluation reads
    values = sys_.EvalUniquePeriodicDiscreteUpdate(ctx)
    sys_.set_cut_state(ctx, values.get_vector(0).CopyToVector())
    again = sys_._cache.Eval(ctx).structure
    recomputed = sys_._structure(values.get_vector(0).CopyToVector()[1:])
    assert again.rows_node.tolist() == recomputed.rows_node.tolist()
    np.testing.assert_array_equal(again.S, recomputed.S)
    np.testing.assert_array_equal(again.A, recomputed.A)


def test_dynamic_step_start_equals_the_full_evaluation(tissue, rng):
    """The evaluation carried into a new Newmark step equals a full one (round-off)."""
    from teleop_drake.systems.needle_tissue_evaluation import StepCoupling

    q, xd, _, _ = _straight_case(tissue)
    v = np.array([0.01, 0.02, -0.1, 0.05])
    dyn = _interaction(tissue, coupling="dynamic", kind="bevel")
    nf = dyn.free_dofs().size
    state = (
        1e-4 * rng.normal(size=nf),
        1e-3 * rng.normal(size=nf),
        rng.normal(size=nf),
    )
    ctx = _context(dyn, q, v, xd, state)
    ctx.SetTime(1e-3)
    ev = dyn._cache.Eval(ctx)
    step = dyn._fe.predict(np.concatenate([s + 1e-6 for s in state]))  # another step
    st = ev.structure
    lam0 = (st.rows_dir * ev.f_path.reshape(-1, 2)[st.rows_node]).sum(axis=1)
    front = max(xd[0], ev.depth)
    full = dyn._eval.evaluate(
        np.concatenate([q, v]), front, st, StepCoupling(step, 0.0, None, lam0)
    )
    carried = dyn._eval.start_step(ev, step)
    for name in ("tau", "stiffness", "lam", "anchor", "anchor_rate", "f_tissue", "u_b"):
        want = getattr(full, name)
        # λ carried as T Tᵀ λ: unit rows up to round-off, 1e-12 relative is ample
        np.testing.assert_allclose(
            getattr(carried, name), want, rtol=0, atol=1e-12 * np.abs(want).max()
        )
