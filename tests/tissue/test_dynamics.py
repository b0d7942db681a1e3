"""Explicit step limits and the implicit stepper of the FE tissue (thesis eq. (8.16), §8.6.2)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from teleop_drake.tissue import (
    EXPLICIT_METHODS,
    ImplicitTissueStepper,
    TissueMaterial,
    assemble_tissue,
    critical_time_step,
    nodes_along_line,
    rectangular_mesh,
)

W, H = 0.04, 0.03  # m
RK = {"explicit_euler": 1, "rk2": 2, "rk3": 3, "rk4": 4}


def small_model(damping_coefficient=0.2):
    mesh = rectangular_mesh(W, H, 5, 4, insertion_x=0.5 * W)
    material = TissueMaterial(damping_coefficient=damping_coefficient)
    model = assemble_tissue(mesh, material, mesh.boundary_nodes("bottom"))
    working = mesh.dofs(nodes_along_line(mesh, 0.5 * W)[:1])  # the entry node, x and y
    return model, working


# ----------------------------------------------------------- critical step
def test_critical_time_step_closed_forms():
    w = 1.3e3  # rad/s
    # Undamped imaginary-axis limits: RK3 sqrt(3), RK4 2 sqrt(2); leapfrog 2/omega.
    assert critical_time_step(w, 0.0, "rk3") == pytest.approx(np.sqrt(3) / w, rel=1e-12)
    assert critical_time_step(w, 0.0, "rk4") == pytest.approx(
        2 * np.sqrt(2) / w, rel=1e-12
    )
    assert critical_time_step(w, 0.0, "semi_explicit_euler") == pytest.approx(
        2 / w, rel=1e-15
    )
    # Explicit Euler and RK2 do not contain the imaginary axis near 0.
    assert critical_time_step(w, 0.0, "explicit_euler") == 0.0
    assert critical_time_step(w, 0.0, "rk2") == 0.0
    # Explicit Euler, underdamped: |1 + h lam| = 1 at h = -2 Re(lam)/|lam|² = c/omega².
    c = 0.2
    assert critical_time_step(w, c, "explicit_euler") == pytest.approx(
        c / w**2, rel=1e-10
    )
    zeta = c / (2 * w)
    assert critical_time_step(w, c, "semi_explicit_euler") == pytest.approx(
        2 / w * (np.sqrt(1 + zeta**2) - zeta), rel=1e-14
    )
    # No stiffness: lam = -c; real-axis limits 2, 2, 2.5127453266, 2.7852935634
    # (standard values, 10 digits).
    for method, limit in [
        ("explicit_euler", 2.0),
        ("rk2", 2.0),
        ("rk3", 2.5127453266),
        ("rk4", 2.7852935634),
    ]:
        assert critical_time_step(0.0, 50.0, method) == pytest.approx(
            limit / 50, rel=1e-10
        )
    assert critical_time_step(0.0, 50.0, "semi_explicit_euler") == pytest.approx(2 / 50)
    # Overdamped (omega < c/2): the most negative real root limits the step.
    lam = -5 - np.sqrt(24)  # roots of lam² + 10 lam + 1
    assert critical_time_step(1.0, 10.0, "explicit_euler") == pytest.approx(
        -2 / lam, rel=1e-12
    )
    assert critical_time_step(0.0, 0.0, "rk3") == np.inf
    assert critical_time_step(0.0, 0.0, "semi_explicit_euler") == np.inf


def test_critical_time_step_error_paths():
    with pytest.raises(ValueError, match="omega"):
        critical_time_step(-1.0, 0.2)
    with pytest.raises(ValueError, match="damping_coefficient"):
        critical_time_step(1.0, np.nan)
    with pytest.raises(ValueError, match="method"):
        critical_time_step(1.0, 0.2, "rk45")
    model, _ = small_model()
    with pytest.raises(ValueError, match="method"):
        model.stable_time_step("implicit_euler")


def one_step_matrix(method, h, stiffness, c):
    """Amplification matrix of x = [u, v] for u'' + c u' + Kt u = 0 (Kt = M^-1 K)."""
    n = stiffness.shape[0]
    eye = np.eye(n)
    if method == "semi_explicit_euler":
        return np.block(
            [
                [eye - h * h * stiffness, h * (1 - h * c) * eye],
                [-h * stiffness, (1 - h * c) * eye],
            ]
        )
    A = np.block([[np.zeros((n, n)), eye], [-stiffness, -c * eye]])
    R, term = np.eye(2 * n), np.eye(2 * n)
    for k in range(1, RK[method] + 1):
        term = term @ (h * A) / k
        R = R + term
    return R


@pytest.mark.parametrize("method", EXPLICIT_METHODS)
@pytest.mark.parametrize("c", [0.2, 300.0])
def test_stable_time_step_is_sharp_for_the_whole_mesh(method, c):
    """Spectral radius of the one-step matrix of the whole mesh: <= 1 just below h_crit
    and > 1 just above (the top mode limits the step, for every mode)."""
    model, working = small_model(c)
    f = model.free_dofs
    stiffness = model.K.toarray()[np.ix_(f, f)] / model.M[f][:, None]
    h = model.stable_time_step(method)
    assert h == critical_time_step(model.max_frequency(), c, method)
    below = np.abs(
        np.linalg.eigvals(one_step_matrix(method, 0.99 * h, stiffness, c))
    ).max()
    above = np.abs(
        np.linalg.eigvals(one_step_matrix(method, 1.01 * h, stiffness, c))
    ).max()
    assert below <= 1 + 1e-12 < above, (below, above)
    # Holding the working nodes removes modes: the step can only grow.
    assert model.stable_time_step(method, working) >= h


# --------------------------------------------------------------- implicit
def reference_solution(model, working, u_w, t_end):
    """Tight DOP853 solution of eq. (8.16)'s non-working rows, built from K, M, C."""
    nw = np.setdiff1d(model.free_dofs, working)
    Knn = model.K.toarray()[np.ix_(nw, nw)]
    Knw = model.K.toarray()[np.ix_(nw, working)]
    m, c = model.M[nw], model.C[nw]
    n = nw.size

    def rhs(t, x):
        u, v = x[:n], x[n:]
        return np.concatenate([v, -(Knn @ u + Knw @ u_w(t) + c * v) / m])

    sol = solve_ivp(
        rhs, (0.0, t_end), np.zeros(2 * n), method="DOP853", rtol=1e-13, atol=1e-18
    )
    return sol.y[:n, -1]


def run(stepper, u_w, t_end):
    h = stepper.time_step
    x = stepper.initial_state(u_w(0.0))
    for k in range(round(t_end / h)):
        x = stepper.advance(x, u_w((k + 1) * h))
    return x


@pytest.mark.parametrize(
    "method, order, steps",
    [
        ("newmark", 2, (2e-4, 1e-4, 5e-5)),
        ("backward_euler", 1, (1e-4, 5e-5, 2.5e-5)),
    ],
)
def test_implicit_stepper_converges_to_the_ode_solution(method, order, steps):
    """omega_max ~ 1.35e3 rad/s, so h omega_max <= 0.27: the asymptotic regime."""
    model, working = small_model()

    def u_w(t):  # a smooth press-and-release of the entry node (m)
        s = np.sin(2 * np.pi * 10 * t) ** 2
        return np.array([0.3e-3 * s, -1e-3 * s])

    t_end = 0.04
    ref = reference_solution(model, working, u_w, t_end)
    errors = []
    for h in steps:
        stepper = ImplicitTissueStepper(model, working, h, method)
        u, _, _ = stepper.split_state(run(stepper, u_w, t_end))
        errors.append(np.abs(u - ref).max() / np.abs(ref).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # Halving h divides the error by 2^order (measured 3.97, 3.99 / 1.83, 1.90).
    np.testing.assert_allclose(ratios, 2.0**order, rtol=0.1)
    assert errors[-1] < (1e-4 if order == 2 else 2e-2), errors


@pytest.mark.parametrize("method", ["newmark", "backward_euler"])
def test_steady_state_is_the_static_condensation(method):
    model, working = small_model()
    u_w = np.array([0.2e-3, -1e-3])
    stepper = ImplicitTissueStepper(model, working, 1e-3, method)
    x_static = stepper.steady_state(u_w)
    full = model.condensed_displacements(working, u_w)
    np.testing.assert_array_equal(stepper.full_displacement(x_static, u_w), full)
    fw = model.working_forces(working, u_w)
    scale = np.abs(fw).max()
    np.testing.assert_allclose(
        stepper.working_forces(x_static, u_w), fw, rtol=0, atol=1e-10 * scale
    )
    # The static equilibrium is a fixed point of one step. Round-off: the force
    # residual eps |K| |u| gives accelerations ~ eps omega_max² |u| and
    # velocities ~ h times that.
    u1, v1, a1 = stepper.split_state(stepper.advance(x_static, u_w))
    u0, _, _ = stepper.split_state(x_static)
    a_scale = model.max_frequency(working) ** 2 * np.abs(u0).max()
    np.testing.assert_allclose(u1, u0, rtol=0, atol=1e-12 * np.abs(u0).max())
    np.testing.assert_allclose(v1, 0.0, atol=1e-12 * a_scale * stepper.time_step)
    np.testing.assert_allclose(a1, 0.0, atol=1e-12 * a_scale)
    # Backward Euler with a long step converges to it from rest.
    if method == "backward_euler":
        slow = ImplicitTissueStepper(model, working, 0.5, method)
        x = slow.initial_state(u_w)
        for _ in range(60):
            x = slow.advance(x, u_w)
        np.testing.assert_allclose(
            slow.working_forces(x, u_w), fw, rtol=0, atol=1e-9 * scale
        )


def test_newmark_energy_never_grows_even_at_huge_steps():
    """Average-acceleration Newmark with constant load: the energy about the
    static state changes by -(h/4) (v0+v1)' C (v0+v1) <= 0 per step, for any h."""
    model, working = small_model(damping_coefficient=5.0)
    u_w = np.array([0.0, -1e-3])
    h = 100.0 / model.max_frequency(working)  # h omega_max = 100
    stepper = ImplicitTissueStepper(model, working, h, "newmark")
    b = stepper.blocks
    u_static, _, _ = stepper.split_state(stepper.steady_state(u_w))

    def energy(x):
        u, v, _ = stepper.split_state(x)
        d = u - u_static
        return 0.5 * d @ (b.Knw2 @ d) + 0.5 * v @ (b.Mnw2 * v)

    x = stepper.initial_state(u_w)
    e0 = previous = energy(x)
    for _ in range(200):
        x1 = stepper.advance(x, u_w)
        _, v0, _ = stepper.split_state(x)
        _, v1, _ = stepper.split_state(x1)
        dissipated = h / 4 * (v0 + v1) @ (b.Cnw2 * (v0 + v1))
        current = energy(x1)
        np.testing.assert_allclose(
            current, previous - dissipated, rtol=0, atol=1e-10 * e0
        )
        x, previous = x1, current
    assert previous <= e0


def test_advance_is_pure_and_validates():
    model, working = small_model()
    stepper = ImplicitTissueStepper(model, working, 1e-4)
    assert stepper.method == "newmark" and stepper.time_step == 1e-4
    assert stepper.state_size == 3 * stepper.n_nonworking
    assert stepper.n_nonworking == model.free_dofs.size - working.size
    x = stepper.initial_state([0.0, -1e-3])
    copy = x.copy()
    first = stepper.advance(x, [0.0, -1e-3])
    np.testing.assert_array_equal(x, copy)  # input untouched
    np.testing.assert_array_equal(
        stepper.advance(x, [0.0, -1e-3]), first
    )  # deterministic
    # Consistent initial acceleration: M a = -(Knw1 u_w) at rest and undeformed.
    _, _, a = stepper.split_state(x)
    b = stepper.blocks
    np.testing.assert_allclose(b.Mnw2 * a, -(b.Knw1 @ [0.0, -1e-3]), rtol=1e-13)
    with pytest.raises(ValueError, match="time_step"):
        ImplicitTissueStepper(model, working, 0.0)
    with pytest.raises(ValueError, match="method"):
        ImplicitTissueStepper(model, working, 1e-3, "rk3")
    with pytest.raises(ValueError, match="working_dofs"):
        ImplicitTissueStepper(model, [0], 1e-3)  # bottom node: fixed
    with pytest.raises(ValueError, match="state"):
        stepper.advance(x[:-1], [0.0, 0.0])
    with pytest.raises(ValueError, match="u_w_next"):
        stepper.advance(x, [0.0])
    with pytest.raises(ValueError, match="u_nw"):
        stepper.initial_state(u_nw=np.zeros(2))
    with pytest.raises(ValueError, match="v_w"):
        stepper.working_forces(x, [0.0, 0.0], v_w=[np.nan, 0.0])


@pytest.mark.parametrize("method", ["newmark", "backward_euler"])
def test_state_round_trips_through_full_fields_and_moves_to_a_new_working_set(method):
    """Both schemes satisfy eq. (8.16) at t_{k+1}, so a_nw is recomputed exactly
    (round-off) from u, v and u_w; the carried-over tissue keeps its fields."""
    model, working = small_model()
    mesh = model.mesh
    stepper = ImplicitTissueStepper(model, working, 2e-4, method)
    u_w = np.array([0.1e-3, -0.8e-3])
    x = stepper.initial_state()
    for _ in range(25):
        x = stepper.advance(x, u_w)
    u_full = stepper.full_displacement(x, u_w)
    v_full = stepper.full_velocity(x)
    again = stepper.state_from_full(u_full, v_full)
    _, _, a = stepper.split_state(x)
    np.testing.assert_array_equal(
        again[: 2 * stepper.n_nonworking], x[: 2 * stepper.n_nonworking]
    )
    np.testing.assert_allclose(
        stepper.split_state(again)[2], a, rtol=0, atol=1e-12 * np.abs(a).max()
    )  # round-off (measured 2e-15)
    # The needle reaches the next node down the line: it joins the working set.
    deeper = mesh.dofs(nodes_along_line(mesh, 0.5 * W)[:2])
    moved = ImplicitTissueStepper(model, deeper, 2e-4, method)
    y = moved.state_from_full(u_full, v_full)
    np.testing.assert_array_equal(moved.full_displacement(y, u_full[deeper]), u_full)
    np.testing.assert_array_equal(moved.full_velocity(y, v_full[deeper]), v_full)
    with pytest.raises(ValueError, match="velocities"):
        moved.state_from_full(u_full, np.zeros(3))
