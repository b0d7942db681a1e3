"""Controllability tools and the §8.5/§8.7 needle study (thesis ch. 8).

Rank reports on matrices of known rank and bad scaling; PBH, staircase and
distance to uncontrollability on pairs that are (un)controllable by
construction; Lie brackets of linear fields (``ad_f^k g = (−A)^k b``), the
unicycle and a pendulum with state-dependent input gain, against exact
symbolic brackets; the control-affine extraction from Drake systems against
closed forms and ``FirstOrderTaylorApproximation``; the rigid needle's
``Ψ`` (8.13) exactly; and the §8.7.2 study.
"""

import numpy as np
import pytest
from pydrake.symbolic import Variable, cos, sin
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    FirstOrderTaylorApproximation,
    Integrator,
    LinearSystem,
    SymbolicVectorSystem,
)

from teleop_drake.controllability import (
    VectorField,
    accessibility_report,
    balance_pair,
    controllable_subspace_dimension,
    distance_to_uncontrollability,
    iterated_bracket,
    kalman_matrix,
    lie_bracket,
    linear_controllability_report,
    pbh_test,
    rank_report,
    scale_pair,
)
from teleop_drake.controllability.control_affine import (
    ControlAffineModel,
    accessibility_fields,
    thesis_cnl_fields,
)
from teleop_drake.controllability.needle_study import (
    NeedleOperatingPoint,
    needle_characteristic_scales,
    needle_controllability_study,
)
from teleop_drake.controllability.symbolic import (
    rigid_needle_symbolic_controllability,
    symbolic_lie_bracket,
)
from teleop_drake.diagrams.needle_spring_tissue import MakeNeedleSpringTissueDiagram
from teleop_drake.systems.needle import NeedleConfig
from teleop_drake.systems.needle_kinematics import needle_node_positions

EPS = np.finfo(float).eps


# ---------------------------------------------------------------- rank_report


def test_rank_report_matlab_tolerance_and_scaling():
    # MATLAB: tol = max(size)·eps(σ_max) = 2·2.2e-16 for σ_max = 1, so the
    # 1e-17 entry is "zero" (rank 1, cond 1e17) although the matrix is
    # nonsingular. Rows in their own units (scale 1 and 1e-17) give the
    # identity: rank 2, cond 1.
    M = np.diag([1.0, 1e-17])
    raw = rank_report(M)
    assert raw.tolerance == 2 * np.spacing(1.0)
    assert raw.rank == 1 and raw.numpy_rank == 1
    assert raw.condition_number == pytest.approx(1e17, rel=1e-12)
    scaled = rank_report(M, row_scale=[1.0, 1e-17])
    assert scaled.rank == 2
    assert scaled.condition_number == pytest.approx(1.0, abs=1e-15)
    # Column scaling does the same from the other side.
    assert rank_report(M, column_scale=[1.0, 1e17]).rank == 2


def test_rank_report_true_deficiency_survives_scaling(rng):
    # A rank-1 outer product stays rank 1 under any diagonal scaling.
    M = np.outer(rng.normal(size=4), rng.normal(size=3))
    assert rank_report(M).rank == 1
    assert (
        rank_report(M, row_scale=[1, 1e-6, 1e6, 3], column_scale=[1e3, 1, 1e-3]).rank
        == 1
    )
    assert rank_report(np.zeros((2, 2))).condition_number == np.inf


def test_rank_report_rejects_empty():
    with pytest.raises(ValueError, match="non-empty 2-D"):
        rank_report(np.zeros(3))


# ------------------------------------------------------------------ (A, B)


def test_kalman_matrix_blocks(rng):
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    C = kalman_matrix(A, B)
    expected = np.hstack([B, A @ B, A @ A @ B])
    np.testing.assert_allclose(C, expected, rtol=1e-14, atol=1e-14)


def test_pbh_detects_decoupled_identical_modes():
    # Two identical decoupled modes driven by one input: uncontrollable.
    # PBH σ_min is exactly 0 at λ = −1; the left-eigenvector test misses it,
    # because the repeated eigenvalue has a whole plane of left eigenvectors
    # and eig returns e1, e2 (each with |wᴴB| = 1).
    A = np.diag([-1.0, -1.0])
    B = np.array([[1.0], [1.0]])
    report = pbh_test(A, B)
    assert report.min_sigma[0] < 1e-15
    assert np.all(report.left_eigenvector_relative > 0.5)
    assert controllable_subspace_dimension(A, B) == 1
    assert rank_report(kalman_matrix(A, B)).rank == 1
    assert distance_to_uncontrollability(A, B)[0] < 1e-15


def test_pbh_passes_a_controllable_pair():
    A = np.diag([-1.0, -2.0])
    B = np.array([[1.0], [1.0]])
    report = pbh_test(A, B)
    assert report.min_sigma[0] > 0.1
    assert np.all(report.left_eigenvector_relative > 0.5)
    assert controllable_subspace_dimension(A, B) == 2


def test_distance_to_uncontrollability_shrinks_with_coupling():
    # B = [1, ε]: the second mode is reached only through ε. The distance
    # is bounded by the PBH value at λ = −2, and vanishes linearly with ε.
    A = np.diag([-1.0, -2.0])
    d = []
    for eps in (1e-2, 1e-4):
        B = np.array([[1.0], [eps]])
        dist, lam = distance_to_uncontrollability(A, B)
        assert dist <= pbh_test(A, B).min_sigma[0] * (1 + 1e-12)
        assert abs(lam - (-2.0)) < 0.1
        d.append(dist)
    assert d[1] / d[0] == pytest.approx(1e-2, rel=0.05)


def test_scaling_and_balancing_preserve_eigenvalues_and_rank():
    # A badly scaled, controllable chain: raw Kalman rank fails, the
    # staircase and both rescalings do not.
    n = 6
    A = np.diag(np.logspace(0, 10, n - 1), -1) - np.diag(np.logspace(0, 3, n))
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    assert rank_report(kalman_matrix(A, B)).rank < n
    assert controllable_subspace_dimension(A, B) == n
    Ab, Bb, tx, _ = balance_pair(A, B)
    np.testing.assert_allclose(Ab, A * tx / tx[:, None], rtol=1e-15)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(Ab)),
        np.sort_complex(np.linalg.eigvals(A)),
        rtol=1e-9,
    )
    K = kalman_matrix(Ab, Bb)
    assert rank_report(K / np.linalg.norm(K, axis=0)).rank == n
    As, Bs = scale_pair(A, B, np.ones(n), [1.0], 2.0)
    np.testing.assert_allclose(As, 2.0 * A, rtol=1e-15)
    np.testing.assert_allclose(Bs, 2.0 * B, rtol=1e-15)
    report = linear_controllability_report(
        A, B, state_scale=np.ones(n), input_scale=[1.0], time_scale=1.0
    )
    assert report.staircase_raw == n and report.kalman_balanced.rank == n


# ------------------------------------------------------------ Lie brackets


def test_linear_fields_ad_f_k_g_is_minus_A_power_k_b(rng):
    # Convention [X, Y] = DY X − DX Y: ad_f^k g = (−A)^k b for f = A x,
    # g = b. k = 1 is exact (exact Jacobians); k ≥ 2 differences a field
    # that is constant, so it is exact up to rounding (1e-12 relative).
    A = rng.normal(size=(4, 4))
    b = rng.normal(size=4)
    f = VectorField(lambda x: A @ x, lambda x: A, name="f")
    g = VectorField(lambda x: b, lambda x: np.zeros((4, 4)), name="g")
    x = rng.normal(size=4)
    value, error = lie_bracket(f, g, x)
    np.testing.assert_array_equal(value, -A @ b)
    assert np.all(error == 0.0)
    for k in (2, 3):
        field = iterated_bracket(f, g, k)
        expected = np.linalg.matrix_power(-A, k) @ b
        np.testing.assert_allclose(
            field(x), expected, rtol=0, atol=1e-12 * np.linalg.norm(expected)
        )
        assert field.word == ("f",) * k + ("g",)
    assert iterated_bracket(f, g, 0) is g
    with pytest.raises(ValueError, match="order"):
        iterated_bracket(f, g, -1)


def test_unicycle_brackets():
    # x = (p_x, p_y, φ), g1 = (cos φ, sin φ, 0) (drive), g2 = e3 (turn):
    # [g1, g2] = (sin φ, −cos φ, 0) exactly (exact Jacobians);
    # [g2, [g1, g2]] = (cos φ, sin φ, 0) by differences (1e-10: Richardson
    # at step 1e-3 on a trigonometric field, O(h⁴) ≈ 1e-12 plus rounding).
    g1 = VectorField(
        lambda x: np.array([np.cos(x[2]), np.sin(x[2]), 0.0]),
        lambda x: np.array([[0, 0, -np.sin(x[2])], [0, 0, np.cos(x[2])], [0, 0, 0]]),
        name="g1",
    )
    g2 = VectorField(
        lambda x: np.array([0.0, 0.0, 1.0]), lambda x: np.zeros((3, 3)), name="g2"
    )
    x = np.array([0.3, -1.2, 0.7])
    value, _ = lie_bracket(g1, g2, x)
    np.testing.assert_allclose(
        value, [np.sin(0.7), -np.cos(0.7), 0.0], rtol=0, atol=1e-16
    )
    second = iterated_bracket(g2, g1, 2)  # [g2, [g2, g1]] = [g2, −[g1, g2]]
    expected = np.array([-np.cos(0.7), -np.sin(0.7), 0.0])
    np.testing.assert_allclose(second(x), expected, atol=1e-10)
    # The estimate |D_R − D(h/2)| is the O(h²) error of the unextrapolated
    # difference (h/2 = 5e-4: ≈ h²/6 ≈ 4e-8), so it bounds the actual error.
    value2, err = second.evaluate(x)
    assert np.all(np.abs(value2 - expected) <= err + 1e-16)
    assert np.all(err < 1e-7)
    # g1, g2, [g1, g2] span ℝ³ at every point (rank 3): the unicycle is
    # controllable although it has only two inputs.
    M = np.column_stack([g1(x), g2(x), value])
    assert rank_report(M).rank == 3


def _pendulum():
    """ẋ1 = x2, ẋ2 = −sin x1 + (1 + cos(x1)/2) u, as Drake system and symbols."""
    x = [Variable("x1"), Variable("x2")]
    u = Variable("u")
    gain = 1 + 0.5 * cos(x[0])
    dynamics = [x[1], -sin(x[0]) + gain * u]
    system = SymbolicVectorSystem(state=x, input=[u], dynamics=dynamics, output=x)
    f = np.array([x[1], -sin(x[0])], dtype=object)
    g = np.array([0.0 * x[0], gain], dtype=object)
    return system, x, f, g


def _evaluate(expressions, variables, point):
    env = dict(zip(variables, point, strict=True))
    return np.array([e.Evaluate(env) for e in expressions])


def test_control_affine_model_matches_closed_form():
    system = _pendulum()[0]
    model = ControlAffineModel(
        system, system.CreateDefaultContext(), system.get_input_port(0)
    )
    point = np.array([0.3, 0.5])
    f, Df, G, DG = model.evaluate(point)
    c1, s1 = np.cos(0.3), np.sin(0.3)
    # Exact AutoDiff against closed forms: rounding only.
    np.testing.assert_allclose(f, [0.5, -s1], rtol=1e-15)
    np.testing.assert_allclose(Df, [[0, 1], [-c1, 0]], rtol=1e-15)
    np.testing.assert_allclose(G[:, 0], [0, 1 + 0.5 * c1], rtol=1e-15)
    np.testing.assert_allclose(DG[0], [[0, 0], [-0.5 * s1, 0]], rtol=1e-15)
    assert model.affinity_defect(point, [1.0]) < 1e-14
    A, B, xdot = model.linearization(point, [2.0])
    np.testing.assert_allclose(A, Df + 2.0 * DG[0], rtol=1e-15)
    np.testing.assert_allclose(B, G, rtol=1e-15)
    np.testing.assert_allclose(xdot, f + 2.0 * G[:, 0], rtol=1e-15)


def test_brackets_of_a_drake_system_against_exact_symbolic_brackets():
    # AutoDiff-exact first bracket plus nested Richardson differences for
    # ad_f² g and ad_f³ g, against pydrake.symbolic differentiation. The
    # tolerance 1e-7 relative is ε/step² for two nested levels at step 1e-3
    # with a safety factor; the reported error estimate must cover the
    # actual error.
    system, x, f_sym, g_sym = _pendulum()
    model = ControlAffineModel(
        system, system.CreateDefaultContext(), system.get_input_port(0)
    )
    point = np.array([0.3, 0.5])
    exact = g_sym
    fields = accessibility_fields(model, 3)
    assert [fl.name for fl in fields] == [
        "g1",
        "[f,g1]",
        "[f,[f,g1]]",
        "[f,[f,[f,g1]]]",
    ]
    for k, fl in enumerate(fields):
        if k > 0:
            exact = symbolic_lie_bracket(f_sym, exact, x)
        expected = _evaluate(exact, x, point)
        value, error = fl.evaluate(point)
        actual = np.abs(value - expected)
        assert np.all(actual <= 1e-7 * np.linalg.norm(expected) + 1e-15), fl.name
        assert np.all(actual <= error + 1e-14), f"error estimate of {fl.name} too small"


def test_linear_drake_system_accessibility_is_signed_kalman(rng):
    # For ẋ = A x + B u the fields g, ad_f g, … are B, −AB, A²B, −A³B.
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    system = LinearSystem(A, B, np.eye(3), np.zeros((3, 2)))
    model = ControlAffineModel(
        system, system.CreateDefaultContext(), system.get_input_port(0)
    )
    x = rng.normal(size=3)
    fields = accessibility_fields(model, 2)
    M = np.column_stack([fl(x) for fl in fields])
    expected = np.column_stack([B, -A @ B, A @ A @ B])
    np.testing.assert_allclose(M, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
    single = LinearSystem(A, B[:, :1], np.eye(3), np.zeros((3, 1)))
    single_model = ControlAffineModel(
        single, single.CreateDefaultContext(), single.get_input_port(0)
    )
    with pytest.raises(ValueError, match="2 inputs"):
        thesis_cnl_fields(single_model)


def test_affinity_defect_flags_a_non_affine_system():
    x = Variable("x")
    u = Variable("u")
    system = SymbolicVectorSystem(state=[x], input=[u], dynamics=[u * u], output=[x])
    model = ControlAffineModel(
        system, system.CreateDefaultContext(), system.get_input_port(0)
    )
    assert model.affinity_defect(np.array([0.1]), [1.0]) > 0.5


def test_control_affine_model_rejects_bad_systems():
    discrete = LinearSystem(np.eye(1), np.eye(1), np.eye(1), np.eye(1), 0.1)
    with pytest.raises(ValueError, match="no continuous state"):
        ControlAffineModel(
            discrete, discrete.CreateDefaultContext(), discrete.get_input_port(0)
        )
    builder = DiagramBuilder()
    mixed_parts = [builder.AddSystem(Integrator(1)), builder.AddSystem(discrete)]
    builder.ExportInput(mixed_parts[0].get_input_port(0))
    builder.ExportInput(mixed_parts[1].get_input_port(0))
    mixed = builder.Build()
    with pytest.raises(ValueError, match="continuous state only"):
        ControlAffineModel(mixed, mixed.CreateDefaultContext(), mixed.get_input_port(0))
    integrator = Integrator(1)
    model = ControlAffineModel(
        integrator, integrator.CreateDefaultContext(), integrator.get_input_port(0)
    )
    with pytest.raises(ValueError, match="lie in"):
        model.input_field(1)


# ---------------------------------------------------------- rigid needle


def test_rigid_needle_psi_8_13_exact():
    result = rigid_needle_symbolic_controllability()
    assert result.matches_thesis, "Ψ = Ψ(8.13)·diag(1, 1, −1, −1)"
    assert not result.depends_on_state, "Ψ involves neither x nor the tissue forces"
    a, b = result.parameters["a"], result.parameters["b"]
    assert result.determinant.EqualTo(a**2 * b**2)
    assert result.rank == 4
    # det in physical parameters at a numeric point: 1/(9 m² (14 m L² + 3 I)²).
    p = result.parameters
    env = {p["m"]: 2.5e-4, p["L"]: 0.05, p["I"]: 2.5e-11, p["Bf"]: 3.0}
    expected = 1 / (9 * 2.5e-4**2 * (14 * 2.5e-4 * 0.05**2 + 3 * 2.5e-11) ** 2)
    assert result.determinant_physical.Evaluate(env) == pytest.approx(
        expected, rel=1e-14
    )


def test_symbolic_lie_bracket_unicycle():
    px, py, phi = Variable("px"), Variable("py"), Variable("phi")
    g1 = np.array([cos(phi), sin(phi), 0.0 * phi], dtype=object)
    g2 = np.array([0.0 * phi, 0.0 * phi, 1.0 + 0.0 * phi], dtype=object)
    bracket = symbolic_lie_bracket(g1, g2, [px, py, phi])
    assert bracket[0].EqualTo(sin(phi)) and bracket[1].EqualTo(-cos(phi))
    assert bracket[2].EqualTo(0.0 * phi)


# ------------------------------------------------------- needle with tissue


def _needle_model(params=None, k=1e4):
    params = NeedleConfig() if params is None else params
    op = NeedleOperatingPoint()
    x = op.state(params)
    nq = x.size // 2
    anchors = needle_node_positions(params, x[:nq])
    diagram, _ = MakeNeedleSpringTissueDiagram(
        params, k, anchors, range(params.n_links)
    )
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(x)
    diagram.get_input_port(0).FixValue(context, np.zeros(2))
    return diagram, context, x


def test_needle_model_matches_first_order_taylor_and_8_26_structure():
    diagram, context, x = _needle_model()
    model = ControlAffineModel(diagram, context, diagram.get_input_port(0))
    u = np.array([1.0, 1e-3])
    diagram.get_input_port(0).FixValue(context, u)
    taylor = FirstOrderTaylorApproximation(
        diagram,
        context,
        input_port_index=diagram.get_input_port(0).get_index(),
        output_port_index=diagram.get_output_port(0).get_index(),
    )
    A, B, xdot = model.linearization(x, u)
    # Both are AutoDiff of the same diagram: equal to rounding.
    np.testing.assert_allclose(A, taylor.A(), rtol=1e-12, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(B, taylor.B(), rtol=1e-12, atol=1e-12 * np.abs(B).max())
    # AffineSystem form ẋ ≈ A x + B u + f0 with f0 = ẋ(x0, u0) − A x0 − B u0.
    f0 = xdot - A @ x - B @ u
    np.testing.assert_allclose(
        taylor.f0(), f0, rtol=1e-12, atol=1e-12 * np.abs(f0).max()
    )
    # (8.26): A = [[0, I], [Φ1, Φ2]], B = [[0], [g1, g2]].
    np.testing.assert_array_equal(A[:4, :4], np.zeros((4, 4)))
    np.testing.assert_array_equal(A[:4, 4:], np.eye(4))
    np.testing.assert_array_equal(B[:4], np.zeros((4, 2)))
    scales = needle_characteristic_scales(NeedleConfig(), 1e4)
    assert model.affinity_defect(x, scales.input_scale()) < 1e-13


def test_needle_cnl_has_two_identically_zero_columns():
    # [g1, g2] ≡ 0 and [g1, [g1, g2]] ≡ 0 for g_i = (0, M⁻¹ B e_i): (8.23)
    # can never reach rank 8. The zeros are exact (no rounding at all).
    params = NeedleConfig()
    diagram, context, x = _needle_model(params)
    model = ControlAffineModel(diagram, context, diagram.get_input_port(0))
    scales = needle_characteristic_scales(params, 1e4)
    fields = thesis_cnl_fields(model, state_scale=scales.state_scale(params))
    report = accessibility_report(
        fields,
        x,
        state_scale=scales.state_scale(params),
        input_scale=scales.input_scale(),
        time_scale=scales.time,
        input_names=("g1", "g2"),
    )
    assert report.names[6:] == ["[g1,g2]", "[g1,[g1,g2]]"]
    np.testing.assert_array_equal(report.matrix[:, 6:], 0.0)
    assert report.scaled.rank == 6


@pytest.fixture(scope="module")
def study():
    # its 10 s time budget is checked by benchmarks/bench_budgets.py
    return needle_controllability_study()


def test_study_is_complete(study):
    assert study.points[0].label == "nominal"
    assert len(study.points) == 19 and len(study.path) == 4
    rows = study.table()
    assert len(rows) == 23 and "pbh_min_sigma" in rows[0]


def test_study_nominal_point_reproduces_thesis_symptom_and_resolves_it(study):
    s = study.points[0].summary()
    # §8.7.2: MATLAB rank < 8, condition number ≥ 1e13 (here ≈ 1e22: the
    # value depends on the units and on the unpublished link masses).
    assert s["matlab_rank"] < 8 and s["raw_cond"] > 1e13
    assert not s["drake_is_controllable"]
    # Nondimensional, balanced and staircase analyses: full rank 8.
    assert s["scaled_rank"] == 8 and s["balanced_rank"] == 8
    assert s["staircase_raw"] == 8 and s["staircase_scaled"] == 8
    # PBH margin ≫ ε: the nearest uncontrollable pair is ≈1e-5 away in
    # relative terms (the lightly damped tissue modes at ≈6.3e3 rad/s).
    assert s["pbh_min_sigma"] > 1e-7
    assert s["distance_to_uncontrollability"] > 1e-7
    assert abs(s["pbh_eigenvalue"]) == pytest.approx(6.3e3, rel=0.05)
    assert s["cnl_scaled_rank"] == 6
    assert s["accessibility_scaled_rank"] == 8
    assert s["accessibility_certified_rank"] == 8


def test_study_every_point_is_controllable_after_scaling(study):
    for row in study.table():
        assert row["scaled_rank"] == 8, row["label"]
        assert row["balanced_rank"] == 8, row["label"]
        assert row["staircase_scaled"] == 8, row["label"]
        assert row["pbh_min_sigma"] > 1e-7, row["label"]
        assert row["cnl_scaled_rank"] <= 6, row["label"]
        assert row["accessibility_scaled_rank"] == 8, row["label"]


def test_study_rigid_results(study):
    assert study.rigid_symbolic.rank == 4
    assert study.rigid_numeric.scaled.rank == 4
    assert study.rigid_numeric.certified_rank == 4


def test_study_validation():
    with pytest.raises(ValueError, match="unknown operating-point field"):
        needle_controllability_study(deviations=[("beta", 1.0)], path_samples=0)
    with pytest.raises(ValueError, match="flexible"):
        needle_controllability_study(NeedleConfig(rigid=True))


def test_study_is_deterministic(study):
    # A second, independent run (nominal point and the whole simulated path)
    # equals the shared study's rows bit for bit.
    again = needle_controllability_study(deviations=())
    rows = study.table()
    assert again.table() == rows[:1] + rows[len(study.points) :]
