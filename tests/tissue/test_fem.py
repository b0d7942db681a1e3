"""FE tissue: CST elements, assembly, statics, condensation (§8.3.1, §8.5.1, §8.6.2).

Closed forms are compared at 1e-12 relative (a handful of flops, or a
linear solve of a well-conditioned small system: cond(K) * eps); condensation
against the full solve at 1e-10 (two different sparse factorisations).
"""

import importlib
import inspect

import numpy as np
import pytest
import scipy.linalg as sla

from teleop_drake.tissue import (
    TissueMaterial,
    TriangleMesh,
    assemble_tissue,
    cst_stiffness,
    cst_strain_displacement,
    edge_traction_forces,
    material_matrix,
    nodes_along_line,
    rectangular_mesh,
)

E, NU, T = 20e3, 0.45, 0.01  # Pa, -, m
UNIFORM = {"self", "cls", "args", "kwargs"}  # as in tests/test_docstrings.py
W, H = 0.06, 0.04  # m


def rigid_modes(nodes):
    """Translations in x and y and the in-plane rotation (columns), DOF order x0, y0, ..."""
    n = nodes.shape[0]
    r = np.zeros((2 * n, 3))
    r[0::2, 0] = 1.0
    r[1::2, 1] = 1.0
    centre = nodes.mean(axis=0)
    r[0::2, 2] = -(nodes[:, 1] - centre[1])
    r[1::2, 2] = nodes[:, 0] - centre[0]
    return r


def perturbed_mesh(rng, nx=7, ny=6, amplitude=0.25):
    """Irregular mesh: interior nodes moved by up to amplitude * spacing (seeded)."""
    mesh = rectangular_mesh(W, H, nx, ny, pattern="right")
    nodes = mesh.nodes.copy()
    interior = np.setdiff1d(
        np.arange(mesh.n_nodes),
        np.concatenate(
            [mesh.boundary_nodes(s) for s in ("left", "right", "top", "bottom")]
        ),
    )
    spacing = np.array([W / (nx - 1), H / (ny - 1)])
    nodes[interior] += amplitude * spacing * rng.uniform(-1, 1, (interior.size, 2))
    return TriangleMesh(nodes, mesh.triangles)


# ------------------------------------------------------------- material matrix
def test_material_matrix_closed_forms_and_lame_form():
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = E / (2 * (1 + NU))
    # Thesis §8.3.1: 3-D C restricted to eps_zz = gamma_xz = gamma_yz = 0.
    strain = np.array([[lam + 2 * mu, lam, 0], [lam, lam + 2 * mu, 0], [0, 0, mu]])
    np.testing.assert_allclose(material_matrix(E, NU, "strain"), strain, rtol=1e-12)
    f = E / (1 - NU**2)
    stress = f * np.array([[1, NU, 0], [NU, 1, 0], [0, 0, (1 - NU) / 2]])
    np.testing.assert_allclose(material_matrix(E, NU), stress, rtol=1e-12)
    # Plane stress from the 3-D law with sigma_zz = 0: lambda* = 2 lam mu / (lam + 2 mu).
    lam_star = 2 * lam * mu / (lam + 2 * mu)
    np.testing.assert_allclose(
        material_matrix(E, NU, "stress"),
        [
            [lam_star + 2 * mu, lam_star, 0],
            [lam_star, lam_star + 2 * mu, 0],
            [0, 0, mu],
        ],
        rtol=1e-12,
    )


@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_engineering_shear(plane):
    """tau_xy = G gamma_xy with the engineering shear gamma = 2 eps_xy, G = E / 2(1+nu)."""
    gamma = 1e-3
    tau = material_matrix(E, NU, plane) @ [0.0, 0.0, gamma]
    np.testing.assert_allclose(tau, [0.0, 0.0, E / (2 * (1 + NU)) * gamma], rtol=1e-12)


def test_material_matrix_poisson_limits():
    d = material_matrix(E, 0.5, "stress")  # incompressible thin sheet: finite
    assert np.all(np.isfinite(d)) and np.all(np.linalg.eigvalsh(d) > 0)
    for nu in (0.5, 0.6, -1.0):
        with pytest.raises(ValueError, match="nu"):
            material_matrix(E, nu, "strain")
    for nu in (0.500001, -1.0, np.nan):
        with pytest.raises(ValueError, match="nu"):
            material_matrix(E, nu, "stress")
    for e in (0.0, -1.0, np.inf, "x"):
        with pytest.raises(ValueError, match="E must"):
            material_matrix(e, NU)
    with pytest.raises(ValueError, match="plane"):
        material_matrix(E, NU, "axisymmetric")


# -------------------------------------------------------------------- element
@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_cst_right_triangle_by_hand(plane):
    """Right triangle (0,0), (a,0), (0,b): B and K_e written out by hand."""
    a, b = 0.013, 0.007
    xy = np.array([[0.0, 0.0], [a, 0.0], [0.0, b]])
    # u_x = u1 (1 - x/a - y/b) + u2 x/a + u3 y/b (same for u_y), so
    # eps_xx = (u2 - u1)/a, eps_yy = (v3 - v1)/b, gamma = (u3 - u1)/b + (v2 - v1)/a.
    B_hand = np.array(
        [
            [-1 / a, 0, 1 / a, 0, 0, 0],
            [0, -1 / b, 0, 0, 0, 1 / b],
            [-1 / b, -1 / a, 0, 1 / a, 1 / b, 0],
        ]
    )
    B, area = cst_strain_displacement(xy)
    np.testing.assert_allclose(B, B_hand, rtol=1e-12, atol=0)
    assert area == pytest.approx(a * b / 2, rel=1e-15)

    if plane == "stress":
        f = E / (1 - NU**2)
        d11 = d22 = f
        d12, d33 = f * NU, f * (1 - NU) / 2
    else:
        f = E / ((1 + NU) * (1 - 2 * NU))
        d11 = d22 = f * (1 - NU)
        d12, d33 = f * NU, f * (1 - 2 * NU) / 2
    D_hand = np.array([[d11, d12, 0], [d12, d22, 0], [0, 0, d33]])
    ta = T * a * b / 2
    Ke = cst_stiffness(xy, E, NU, T, plane)
    np.testing.assert_allclose(Ke, ta * B_hand.T @ D_hand @ B_hand, rtol=1e-12, atol=0)
    # A few entries in closed form (DOFs u1 v1 u2 v2 u3 v3 = 0..5).
    expected = {
        (0, 0): ta * (d11 / a**2 + d33 / b**2),
        (0, 1): ta * (d12 + d33) / (a * b),
        (1, 1): ta * (d22 / b**2 + d33 / a**2),
        (2, 2): ta * d11 / a**2,
        (3, 3): ta * d33 / a**2,
        (4, 4): ta * d33 / b**2,
        (5, 5): ta * d22 / b**2,
        (2, 5): ta * d12 / (a * b),
        (0, 2): -ta * d11 / a**2,
        (2, 3): 0.0,
    }
    for (i, j), v in expected.items():
        assert Ke[i, j] == pytest.approx(v, rel=1e-12, abs=1e-12 * abs(Ke).max()), (
            i,
            j,
        )


def test_cst_symmetry_rigid_modes_and_batching(rng):
    xy = np.array([[0.001, 0.002], [0.011, 0.0035], [0.004, 0.012]])
    Ke = cst_stiffness(xy, E, NU, T)
    np.testing.assert_array_equal(Ke, Ke.T)  # symmetrised: exactly symmetric
    scale = np.abs(Ke).max()
    np.testing.assert_allclose(Ke @ rigid_modes(xy), 0.0, atol=1e-12 * scale * 0.01)
    eig = np.linalg.eigvalsh(Ke)
    assert np.all(np.abs(eig[:3]) < 1e-12 * eig[-1]), "3 rigid-body modes"
    assert np.all(eig[3:] > 1e-3 * eig[-1]), "3 deformation modes"
    # Batched call equals element-by-element calls.
    batch = xy[None] + rng.uniform(-1e-3, 1e-3, (5, 3, 2))
    Kb = cst_stiffness(batch, E, NU, T, "strain")
    for e in range(5):
        np.testing.assert_array_equal(
            Kb[e], cst_stiffness(batch[e], E, NU, T, "strain")
        )


def test_cst_error_paths():
    ccw = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="clockwise"):
        cst_strain_displacement(ccw[::-1])
    with pytest.raises(ValueError, match="clockwise or degenerate"):
        cst_strain_displacement([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="xy must have shape"):
        cst_strain_displacement(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="xy must be finite"):
        cst_strain_displacement([[0.0, 0.0], [np.inf, 0.0], [0.0, 1.0]])
    for t in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="thickness"):
            cst_stiffness(ccw, E, NU, t)


# ------------------------------------------------------------------- material
def test_tissue_material_defaults_and_validation():
    m = TissueMaterial()
    assert m.damping_coefficient == 0.2  # thesis §8.6.2, c = 0.2
    assert m.plane == "stress"
    assert m.validate() is m
    np.testing.assert_array_equal(m.material_matrix(), material_matrix(20e3, 0.45))
    TissueMaterial(poisson_ratio=0.5).validate()  # plane stress allows nu = 0.5
    TissueMaterial(damping_coefficient=0.0).validate()
    bad = [
        ({"youngs_modulus": 0.0}, "youngs_modulus"),
        ({"youngs_modulus": -5.0}, "youngs_modulus"),
        ({"poisson_ratio": 0.5, "plane": "strain"}, "poisson_ratio"),
        ({"poisson_ratio": -1.0}, "poisson_ratio"),
        ({"poisson_ratio": 0.51}, "poisson_ratio"),
        ({"density": 0.0}, "density"),
        ({"thickness": -0.01}, "thickness"),
        ({"damping_coefficient": -0.1}, "damping_coefficient"),
        ({"damping_coefficient": np.nan}, "damping_coefficient"),
        ({"plane": "3d"}, "plane"),
    ]
    for kwargs, name in bad:
        with pytest.raises(ValueError, match=name):
            TissueMaterial(**kwargs).validate()
    with pytest.raises(ValueError, match=r"< 0\.5 \(plane strain\)"):
        TissueMaterial(poisson_ratio=0.5, plane="strain").validate()
    with pytest.raises(ValueError, match=r"<= 0\.5 \(plane stress\)"):
        TissueMaterial(poisson_ratio=0.6).validate()


# ------------------------------------------------------------------- assembly
def naive_assembly(mesh, material):
    """Element loop into a dense matrix: an independent check of the COO indexing."""
    K = np.zeros((mesh.n_dofs, mesh.n_dofs))
    for tri in mesh.triangles:
        ke = cst_stiffness(
            mesh.nodes[tri],
            material.youngs_modulus,
            material.poisson_ratio,
            material.thickness,
            material.plane,
        )
        dofs = [d for n in tri for d in (2 * n, 2 * n + 1)]
        K[np.ix_(dofs, dofs)] += ke
    return K


@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_assembly_matches_element_loop_and_is_symmetric(rng, plane):
    mesh = perturbed_mesh(rng, 5, 4)
    mat = TissueMaterial(plane=plane, poisson_ratio=0.3)
    model = assemble_tissue(mesh, mat, [])
    K = model.K.toarray()
    np.testing.assert_array_equal(K, K.T)  # exactly symmetric
    # Summation order differs from the loop: round-off of the largest entry.
    np.testing.assert_allclose(
        K, naive_assembly(mesh, mat), rtol=0, atol=1e-13 * np.abs(K).max()
    )


def test_free_mesh_has_three_rigid_modes_and_clamped_mesh_is_positive_definite(rng):
    mesh = perturbed_mesh(rng, 5, 4)
    model = assemble_tissue(mesh, TissueMaterial(), [])
    K = model.K.toarray()
    eig = np.linalg.eigvalsh(K)
    # Zero eigenvalues come out at round-off of the largest one.
    assert np.all(np.abs(eig[:3]) < 1e-12 * eig[-1]), eig[:4]
    assert eig[3] > 1e-6 * eig[-1], "no further zero-energy modes"
    np.testing.assert_allclose(
        K @ rigid_modes(mesh.nodes), 0.0, atol=1e-12 * np.abs(K).max() * W
    )
    clamped = assemble_tissue(mesh, TissueMaterial(), mesh.boundary_nodes("bottom"))
    Kff = clamped.restricted().K.toarray()
    sla.cholesky(Kff)  # raises LinAlgError unless positive definite
    assert clamped.free_dofs.size == mesh.n_dofs - 2 * 5
    np.testing.assert_array_equal(
        clamped.fixed_dofs, mesh.dofs(mesh.boundary_nodes("bottom"))
    )


def test_lumped_mass_and_damping():
    mat = TissueMaterial(density=1050.0, thickness=0.008, damping_coefficient=0.2)
    mesh = rectangular_mesh(W, H, 6, 5, insertion_x=0.021, refine_line=2.0)
    model = assemble_tissue(mesh, mat, mesh.boundary_nodes("bottom"))
    total = mat.density * mat.thickness * W * H
    # Both DOFs of every node carry the node's mass: sum over DOFs is 2 rho t area.
    np.testing.assert_allclose(model.M[0::2].sum(), total, rtol=1e-12)  # rho t area
    np.testing.assert_allclose(model.M.sum(), 2 * total, rtol=1e-12)
    np.testing.assert_array_equal(model.M[0::2], model.M[1::2])
    expected = np.zeros(mesh.n_nodes)
    for tri, area in zip(mesh.triangles, mesh.element_areas(), strict=True):
        expected[tri] += mat.density * mat.thickness * area / 3  # Me_ii = rho ve / 3
    np.testing.assert_allclose(model.M[0::2], expected, rtol=1e-13)
    np.testing.assert_array_equal(model.C, mat.damping_coefficient * model.M)
    r = model.restricted(model.free_dofs[:4])
    np.testing.assert_array_equal(r.M, model.M[model.free_dofs[:4]])
    np.testing.assert_array_equal(r.C, model.C[model.free_dofs[:4]])
    np.testing.assert_array_equal(
        r.K.toarray(),
        model.K.toarray()[np.ix_(model.free_dofs[:4], model.free_dofs[:4])],
    )


def test_assembly_error_paths():
    mesh = rectangular_mesh(W, H, 4, 3)
    with pytest.raises(TypeError, match="mesh"):
        assemble_tissue(mesh.nodes, TissueMaterial(), [])
    with pytest.raises(TypeError, match="material"):
        assemble_tissue(mesh, {"youngs_modulus": E}, [])
    with pytest.raises(ValueError, match="density"):
        assemble_tissue(mesh, TissueMaterial(density=-1.0), [])
    with pytest.raises(ValueError, match="fixed_nodes"):
        assemble_tissue(mesh, TissueMaterial(), [12])
    with pytest.raises(ValueError, match="fixed_dofs"):
        assemble_tissue(mesh, TissueMaterial(), [], fixed_dofs=[24])
    roller = assemble_tissue(mesh, TissueMaterial(), [0], fixed_dofs=[6, 6, 1])
    np.testing.assert_array_equal(roller.fixed_dofs, [0, 1, 6])


# --------------------------------------------------------------------- statics
@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_patch_test_linear_field_is_reproduced_exactly(rng, plane):
    """Boundary nodes follow u = A x + c; interior nodes and stresses must match."""
    mesh = perturbed_mesh(rng)
    mat = TissueMaterial(youngs_modulus=E, poisson_ratio=0.3, thickness=T, plane=plane)
    model = assemble_tissue(mesh, mat, [])
    A = np.array([[1.2e-3, -0.7e-3], [0.4e-3, -2.1e-3]])
    c = np.array([3e-5, -1e-5])
    exact = (mesh.nodes @ A.T + c).ravel()
    boundary = np.unique(
        np.concatenate(
            [mesh.boundary_nodes(s) for s in ("left", "right", "top", "bottom")]
        )
    )
    dofs = mesh.dofs(boundary)
    u, reactions = model.static_solve(dofs, exact[dofs])
    # Linear solve on a well-conditioned 30-node problem: cond * eps << 1e-12.
    np.testing.assert_allclose(u, exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    strain = np.array([A[0, 0], A[1, 1], A[0, 1] + A[1, 0]])  # engineering shear
    sigma = mat.material_matrix() @ strain
    np.testing.assert_allclose(
        model.element_strains(u),
        np.tile(strain, (mesh.n_elements, 1)),
        rtol=0,
        atol=1e-11 * np.abs(strain).max(),
    )
    np.testing.assert_allclose(
        model.element_stresses(u),
        np.tile(sigma, (mesh.n_elements, 1)),
        rtol=0,
        atol=1e-11 * np.abs(sigma).max(),
    )
    # Reactions are the consistent loads of the uniform traction sigma . n on
    # the four sides (divergence theorem, exact for constant stress).
    s = np.array([[sigma[0], sigma[2]], [sigma[2], sigma[1]]])
    normals = {"left": [-1, 0], "right": [1, 0], "top": [0, 1], "bottom": [0, -1]}
    loads = sum(
        edge_traction_forces(mesh, side, s @ n, T) for side, n in normals.items()
    )
    np.testing.assert_allclose(
        reactions, loads[dofs], rtol=0, atol=1e-11 * np.abs(loads).max()
    )
    np.testing.assert_allclose(
        reactions.reshape(-1, 2).sum(axis=0), 0.0, atol=1e-12 * np.abs(loads).max()
    )


@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_uniaxial_bar_under_traction(plane):
    """Left edge on rollers, one pin; traction sigma0 on the right edge.

    Plane stress: eps_xx = sigma0 / E, eps_yy = -nu sigma0 / E (free lateral
    edges). Plane strain (sigma_zz = nu sigma_xx): eps_xx = (1 - nu²) sigma0 / E,
    eps_yy = -nu (1 + nu) sigma0 / E. Linear fields: the CST is exact.
    """
    sigma0 = 150.0  # Pa
    mesh = rectangular_mesh(W, H, 9, 5, pattern="alternating")
    mat = TissueMaterial(youngs_modulus=E, poisson_ratio=NU, thickness=T, plane=plane)
    model = assemble_tissue(mesh, mat, [])
    left = mesh.boundary_nodes("left")
    prescribed = np.concatenate([mesh.dofs(left, "x"), mesh.dofs(left[:1], "y")])
    f = edge_traction_forces(mesh, "right", [sigma0, 0.0], T)
    assert f.sum() == pytest.approx(sigma0 * T * H, rel=1e-12)  # total load = sigma t H
    u, reactions = model.static_solve(prescribed, 0.0, external_forces=f)
    if plane == "stress":
        exx, eyy = sigma0 / E, -NU * sigma0 / E
    else:
        exx, eyy = (1 - NU**2) * sigma0 / E, -NU * (1 + NU) * sigma0 / E
    x, y = mesh.nodes.T
    scale = abs(exx) * W
    np.testing.assert_allclose(u[0::2], exx * x, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(
        u[1::2], eyy * (y - y[left[0]]), rtol=0, atol=1e-12 * scale
    )
    stresses = model.element_stresses(u)
    np.testing.assert_allclose(
        stresses,
        np.tile([sigma0, 0.0, 0.0], (mesh.n_elements, 1)),
        rtol=0,
        atol=1e-10 * sigma0,
    )
    # Reactions: the rollers push back with -sigma0 t H in total, the pin carries nothing.
    assert reactions[: left.size].sum() == pytest.approx(-sigma0 * T * H, rel=1e-10)
    assert abs(reactions[-1]) < 1e-10 * sigma0 * T * H


def test_static_solve_error_paths():
    mesh = rectangular_mesh(W, H, 4, 3)
    model = assemble_tissue(mesh, TissueMaterial(), mesh.boundary_nodes("bottom"))
    top = mesh.dofs(mesh.boundary_nodes("top"))
    with pytest.raises(ValueError, match="prescribed_dofs must be free"):
        model.static_solve([0], [0.0])
    with pytest.raises(ValueError, match="prescribed_dofs must not repeat"):
        model.static_solve([top[0], top[0]], [0.0, 0.0])
    with pytest.raises(ValueError, match="prescribed_dofs must be DOF indices"):
        model.static_solve([99], [0.0])
    with pytest.raises(ValueError, match="prescribed_dofs must be a 1-D"):
        model.static_solve([1.5], [0.0])
    with pytest.raises(ValueError, match="prescribed_values"):
        model.static_solve(top[:2], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="prescribed_values"):
        model.static_solve(top[:2], [0.0, np.nan])
    with pytest.raises(ValueError, match="external_forces"):
        model.static_solve(top[:2], 0.0, external_forces=np.zeros(3))
    free = assemble_tissue(mesh, TissueMaterial(), [])
    # One pinned node leaves the rotation about it free; two pins fix the body.
    with pytest.raises(ValueError, match="prescribed_dofs: .* rigid-body motion"):
        free.static_solve(mesh.dofs([0]), 0.0)
    free.static_solve(np.concatenate([mesh.dofs([0]), mesh.dofs([3], "y")]), 0.0)


def test_rigid_motion_check_finds_a_hinge():
    """Two triangles sharing one node only: a mechanism unless both are held."""
    nodes = [[0, 0], [1, 0], [0.5, 1], [1.5, 1], [1.0, 2]]
    mesh = TriangleMesh(np.array(nodes, float) * 0.01, [[0, 1, 2], [2, 3, 4]])
    model = assemble_tissue(mesh, TissueMaterial(), [0, 1])
    with pytest.raises(ValueError, match="rigid-body motion"):
        model.static_solve([], [])
    # Node 3 sits level with the hinge (node 2): holding its x leaves the
    # rotation of the upper triangle about node 2 free; holding its y stops it.
    with pytest.raises(ValueError, match="working_dofs: .* rigid-body motion"):
        model.condensed_stiffness(mesh.dofs([3], "x"))
    u, _ = model.static_solve(mesh.dofs([3], "y"), 1e-4)
    np.testing.assert_allclose(
        u[mesh.dofs([2])], 0.0, atol=1e-18
    )  # the hinge stays put


# ---------------------------------------------------------------- condensation
def needle_model(nx=9, ny=7, plane="stress"):
    mesh = rectangular_mesh(W, H, nx, ny, insertion_x=0.5 * W)
    mat = TissueMaterial(plane=plane)
    fixed = np.concatenate(
        [mesh.boundary_nodes(s) for s in ("bottom", "left", "right")]
    )
    return mesh, assemble_tissue(mesh, mat, np.unique(fixed))


@pytest.mark.parametrize("plane", ["stress", "strain"])
def test_condensation_equals_full_solve(rng, plane):
    mesh, model = needle_model(plane=plane)
    line = nodes_along_line(mesh, 0.5 * W)[:3]  # entry node and the next two (cut)
    w = mesh.dofs(line)
    u_w = rng.uniform(-1e-3, 1e-3, w.size)
    S = model.condensed_stiffness(w)
    np.testing.assert_array_equal(S, S.T)
    assert np.all(np.linalg.eigvalsh(S) > 0), "condensed stiffness is positive definite"
    full, reactions = model.static_solve(w, u_w)
    fw = model.working_forces(w, u_w)
    np.testing.assert_allclose(
        fw, reactions, rtol=0, atol=1e-10 * np.abs(reactions).max()
    )
    np.testing.assert_allclose(
        model.condensed_displacements(w, u_w),
        full,
        rtol=0,
        atol=1e-10 * np.abs(full).max(),
    )
    # Independent dense Schur complement over the free non-working DOFs (eq. (8.5)).
    K = model.K.toarray()
    nw = np.setdiff1d(model.free_dofs, w)
    schur = K[np.ix_(w, w)] - K[np.ix_(w, nw)] @ np.linalg.solve(
        K[np.ix_(nw, nw)], K[np.ix_(nw, w)]
    )
    np.testing.assert_allclose(S, schur, rtol=0, atol=1e-10 * np.abs(schur).max())
    # Several right-hand sides at once, and the caller's DOF order is kept.
    cols = rng.uniform(-1e-3, 1e-3, (w.size, 4))
    np.testing.assert_allclose(model.working_forces(w, cols), S @ cols, rtol=1e-13)
    perm = rng.permutation(w.size)
    np.testing.assert_allclose(
        model.condensed_stiffness(w[perm]),
        S[np.ix_(perm, perm)],
        rtol=0,
        atol=1e-10 * np.abs(S).max(),
    )


def test_condensation_returns_copies_and_validates():
    mesh, model = needle_model(5, 4)
    w = mesh.dofs(nodes_along_line(mesh, 0.5 * W)[:1])
    S = model.condensed_stiffness(w)
    S[:] = 0.0
    assert np.all(model.condensed_stiffness(w).diagonal() > 0), (
        "cache must not be shared"
    )
    with pytest.raises(ValueError, match="working_dofs must be free"):
        model.condensed_stiffness([0])
    with pytest.raises(ValueError, match="u_w"):
        model.working_forces(w, np.zeros(3))
    with pytest.raises(ValueError, match="u_w"):
        model.condensed_displacements(w, np.zeros((2, 1)))


def test_dynamic_blocks_are_the_partition_of_K_M_C(rng):
    mesh, model = needle_model(5, 4)
    w = mesh.dofs(nodes_along_line(mesh, 0.5 * W)[:2])
    b = model.dynamic_matrices(w)
    K = model.K.toarray()
    nw = np.setdiff1d(model.free_dofs, w)
    np.testing.assert_array_equal(b.nonworking_dofs, nw)
    for block, (r, c) in {
        "Kw1": (w, w),
        "Kw2": (w, nw),
        "Knw1": (nw, w),
        "Knw2": (nw, nw),
    }.items():
        np.testing.assert_array_equal(
            getattr(b, block).toarray(), K[np.ix_(r, c)], block
        )
    np.testing.assert_array_equal(b.Mw1, model.M[w])
    np.testing.assert_array_equal(b.Mnw2, model.M[nw])
    np.testing.assert_array_equal(b.Cw1, model.C[w])
    np.testing.assert_array_equal(b.Cnw2, model.C[nw])
    u_w, u_nw, v_nw = (rng.standard_normal(n) for n in (w.size, nw.size, nw.size))
    v_w, a_w = rng.standard_normal((2, w.size))
    a = b.nonworking_accelerations(u_w, u_nw, v_nw)
    np.testing.assert_allclose(
        model.M[nw] * a
        + model.C[nw] * v_nw
        + K[np.ix_(nw, nw)] @ u_nw
        + K[np.ix_(nw, w)] @ u_w,
        0.0,
        atol=1e-9 * np.abs(K).max(),
    )
    np.testing.assert_allclose(
        b.working_forces(u_w, u_nw, v_w, a_w),
        K[np.ix_(w, w)] @ u_w
        + K[np.ix_(w, nw)] @ u_nw
        + model.C[w] * v_w
        + model.M[w] * a_w,
        rtol=1e-12,
    )
    A, Bm = b.state_matrices()
    x = np.concatenate([u_nw, v_nw])
    np.testing.assert_allclose(A @ x + Bm @ u_w, np.concatenate([v_nw, a]), rtol=1e-12)


# ------------------------------------------------------------------- frequency
def test_max_frequency_matches_dense_generalized_eigenproblem():
    mesh, model = needle_model(7, 5)
    f = model.free_dofs
    lam = sla.eigh(
        model.K.toarray()[np.ix_(f, f)], np.diag(model.M[f]), eigvals_only=True
    )
    omega = model.max_frequency()
    # eigsh at tol = 0 converges to machine precision.
    assert omega == pytest.approx(np.sqrt(lam[-1]), rel=1e-10)
    assert model.max_frequency() == omega, "deterministic (seeded start vector)"
    w = mesh.dofs(nodes_along_line(mesh, 0.5 * W)[:2])
    nw = np.setdiff1d(f, w)
    lam_nw = sla.eigh(
        model.K.toarray()[np.ix_(nw, nw)], np.diag(model.M[nw]), eigvals_only=True
    )
    assert model.max_frequency(w) == pytest.approx(np.sqrt(lam_nw[-1]), rel=1e-10)
    A, _ = model.dynamic_matrices(w).state_matrices()
    # First-order eigenvalues: -c/2 ± i sqrt(omega² - c²/4); the largest modulus is omega_max.
    assert np.abs(np.linalg.eigvals(A.toarray())).max() == pytest.approx(
        model.max_frequency(w), rel=1e-9
    )


def test_docstrings_document_every_parameter():
    """Same rule as tests/test_docstrings.py, applied to the tissue modules."""
    for name in (
        "teleop_drake.tissue",
        "teleop_drake.tissue.mesh",
        "teleop_drake.tissue.elements",
        "teleop_drake.tissue.model",
        "teleop_drake.tissue.dynamics",
    ):
        mod = importlib.import_module(name)
        assert mod.__doc__, name
        for attr in mod.__all__:
            obj = getattr(mod, attr)
            doc = inspect.getdoc(obj)
            assert doc and len(doc) > 20, f"{name}.{attr} lacks a docstring"
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            members = [obj] + (
                [
                    m
                    for _, m in inspect.getmembers(obj, inspect.isfunction)
                    if not m.__name__.startswith("_")
                ]
                if inspect.isclass(obj)
                else []
            )
            for member in members:
                target = member.__init__ if inspect.isclass(member) else member
                text = inspect.getdoc(member) or ""
                if inspect.isclass(member):
                    text += inspect.getdoc(member.__init__) or ""
                params = inspect.signature(target).parameters
                missing = [p for p in params if p not in UNIFORM and p not in text]
                assert not missing, (
                    f"{name}.{attr}.{member.__name__}: {missing} undocumented"
                )
