"""Mesh generator and TriangleMesh helpers (thesis §8.3.2, Fig. 8.1(a); §8.6.2 cut path)."""

import numpy as np
import pytest

from teleop_drake.tissue import TriangleMesh, nodes_along_line, rectangular_mesh

W, H = 0.06, 0.04  # m


def signed_areas(nodes, tri):
    """Independent shoelace formula, 0.5 * sum over edges of (x_i y_j - x_j y_i)."""
    p = nodes[tri]
    x, y = p[..., 0], p[..., 1]
    return 0.5 * sum(
        x[:, i] * y[:, (i + 1) % 3] - x[:, (i + 1) % 3] * y[:, i] for i in range(3)
    )


@pytest.mark.parametrize("pattern", ["alternating", "union-jack", "right", "left"])
@pytest.mark.parametrize("nx, ny", [(2, 2), (5, 4), (25, 25)])
def test_counts_orientation_and_area(pattern, nx, ny):
    mesh = rectangular_mesh(W, H, nx, ny, pattern=pattern)
    assert mesh.n_nodes == nx * ny
    assert mesh.n_dofs == 2 * nx * ny
    assert mesh.n_elements == 2 * (nx - 1) * (ny - 1)
    assert mesh.triangles.shape == (mesh.n_elements, 3)
    area = signed_areas(mesh.nodes, mesh.triangles)
    assert np.all(area > 0.0), "every triangle must be counter-clockwise"
    # The shoelace sum cancels products of size ~W*H down to areas ~W*H/1152:
    # ~1e3 * eps relative.
    np.testing.assert_allclose(mesh.element_areas(), area, rtol=1e-11, atol=0)
    # Sum of ~1000 exact-ish areas: round-off only.
    np.testing.assert_allclose(area.sum(), W * H, rtol=1e-12)
    # Every cell is covered by exactly two triangles of half its area.
    np.testing.assert_allclose(area, W * H / (2 * (nx - 1) * (ny - 1)), rtol=1e-12)


def test_node_numbering_and_origin():
    nx, ny, origin = 4, 3, (-0.01, 0.02)
    mesh = rectangular_mesh(W, H, nx, ny, origin=origin)
    xs = np.linspace(origin[0], origin[0] + W, nx)
    ys = np.linspace(origin[1], origin[1] + H, ny)
    for j in range(ny):
        for i in range(nx):
            np.testing.assert_array_equal(mesh.nodes[j * nx + i], [xs[i], ys[j]])
    assert mesh.nodes[:, 1].max() == origin[1] + H, (
        "top edge must be exact (needle entry)"
    )


def _diagonal_of_cells(mesh, nx, ny):
    """+1 for a '/' cell (shares 00-11), -1 for a '\\' cell (shares 10-01)."""
    edges = set()
    for t in mesh.triangles:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            edges.add((min(a, b), max(a, b)))
    out = np.zeros((ny - 1, nx - 1), dtype=int)
    for j in range(ny - 1):
        for i in range(nx - 1):
            n00 = j * nx + i
            slash = (n00, n00 + nx + 1) in edges
            backslash = (n00 + 1, n00 + nx) in edges
            assert slash != backslash, "each cell has exactly one diagonal"
            out[j, i] = 1 if slash else -1
    return out


def test_patterns():
    nx, ny = 5, 4
    diag = {
        p: _diagonal_of_cells(rectangular_mesh(W, H, nx, ny, pattern=p), nx, ny)
        for p in ["right", "left", "alternating", "union-jack"]
    }
    assert np.all(diag["right"] == 1)
    assert np.all(diag["left"] == -1)
    j, i = np.mgrid[0 : ny - 1, 0 : nx - 1]
    np.testing.assert_array_equal(
        diag["alternating"], np.where((i + j) % 2 == 0, 1, -1)
    )
    np.testing.assert_array_equal(diag["union-jack"], diag["alternating"])


def _triangle_set(nodes, tri):
    return {tuple(sorted(map(tuple, np.round(nodes[t], 12)))) for t in tri}


def test_alternating_is_mirror_symmetric_about_the_needle_line():
    x_line = 0.5 * W
    mesh = rectangular_mesh(W, H, 7, 5, insertion_x=x_line)
    mirrored = mesh.nodes.copy()
    mirrored[:, 0] = 2 * x_line - mirrored[:, 0]
    assert _triangle_set(mesh.nodes, mesh.triangles) == _triangle_set(
        mirrored, mesh.triangles
    )


@pytest.mark.parametrize("x_line", [0.0, 0.013, 0.5 * W, 0.0471, W])
def test_insertion_line_nodes_exist_and_are_ordered(x_line):
    nx, ny = 9, 6
    mesh = rectangular_mesh(W, H, nx, ny, insertion_x=x_line)
    line = nodes_along_line(mesh, x_line)
    assert line.size == ny
    assert np.all(mesh.nodes[line, 0] == x_line), (
        "the column must lie exactly on the line"
    )
    y = mesh.nodes[line, 1]
    assert y[0] == H, "first node is the entry point on the top edge"
    assert np.all(np.diff(y) < 0), "ordered from the top downward"
    xs = np.unique(mesh.nodes[:, 0])
    assert xs.size == nx and xs[0] == 0.0 and xs[-1] == W


def test_refine_line_grades_columns_geometrically():
    x_line, ratio, nx = 0.02, 4.0, 12
    mesh = rectangular_mesh(W, H, nx, 3, insertion_x=x_line, refine_line=ratio)
    xs = np.unique(mesh.nodes[:, 0])
    assert xs.size == nx and xs[0] == 0.0 and xs[-1] == W and x_line in xs
    k = int(np.flatnonzero(xs == x_line)[0])
    left = np.diff(xs[: k + 1])[::-1]  # spacings from the line outward
    right = np.diff(xs[k:])
    for side in (left, right):
        assert side.size >= 2
        # Geometric growth: constant ratio, extremes in the requested ratio
        # (cumulative-sum round-off only).
        np.testing.assert_allclose(side[-1] / side[0], ratio, rtol=1e-10)
        np.testing.assert_allclose(
            side[1:] / side[:-1], ratio ** (1 / (side.size - 1)), rtol=1e-10
        )
    even = np.unique(rectangular_mesh(W, H, nx, 3, insertion_x=x_line).nodes[:, 0])
    assert np.allclose(np.diff(even[: k + 1]), np.diff(even[: k + 1])[0], rtol=1e-12)


def test_boundary_nodes_dofs_and_predicates():
    nx, ny = 4, 3
    mesh = rectangular_mesh(W, H, nx, ny)
    np.testing.assert_array_equal(mesh.boundary_nodes("bottom"), np.arange(nx))
    np.testing.assert_array_equal(
        mesh.boundary_nodes("top"), np.arange(nx) + nx * (ny - 1)
    )
    np.testing.assert_array_equal(mesh.boundary_nodes("left"), np.arange(ny) * nx)
    np.testing.assert_array_equal(
        mesh.boundary_nodes("right"), np.arange(ny) * nx + nx - 1
    )
    np.testing.assert_array_equal(mesh.dofs([3, 0]), [6, 7, 0, 1])
    np.testing.assert_array_equal(mesh.dofs([3, 0], "x"), [6, 0])
    np.testing.assert_array_equal(mesh.dofs(5, "y"), [11])
    assert mesh.dofs([]).size == 0
    np.testing.assert_array_equal(
        mesh.nodes_on(lambda x, y: (x > 0.5 * W) & (y < 1e-9)), [2, 3]
    )


def test_triangle_mesh_rejects_bad_input():
    nodes = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    good = TriangleMesh(nodes, [[0, 1, 2], [1, 3, 2]])
    assert good.nodes.dtype == float and good.triangles.dtype == np.intp
    with pytest.raises(ValueError, match="counter-clockwise"):
        TriangleMesh(nodes, [[0, 2, 1], [1, 3, 2]])
    with pytest.raises(ValueError, match="node indices"):
        TriangleMesh(nodes, [[0, 1, 4], [1, 3, 2]])
    with pytest.raises(ValueError, match="belong to a triangle"):
        TriangleMesh(nodes, [[0, 1, 2]])
    with pytest.raises(ValueError, match="triangles must hold integer"):
        TriangleMesh(nodes, [[0.0, 1.0, 2.0], [1.0, 3.0, 2.0]])
    with pytest.raises(ValueError, match="nodes must have shape"):
        TriangleMesh(np.zeros((4, 3)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="nodes must be finite"):
        TriangleMesh([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]], [[0, 1, 2]])
    with pytest.raises(ValueError, match="side"):
        good.boundary_nodes("front")
    with pytest.raises(ValueError, match="nodes must be in"):
        good.dofs([4])
    with pytest.raises(ValueError, match="components"):
        good.dofs([0], "z")
    with pytest.raises(ValueError, match="predicate"):
        good.nodes_on(lambda x, y: x)
    with pytest.raises(ValueError, match="tol"):
        good.boundary_nodes("left", tol=-1.0)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"width": 0.0}, "width"),
        ({"height": -1.0}, "height"),
        ({"height": "a"}, "height"),
        ({"nx": 1}, "nx"),
        ({"ny": 3.0}, "ny"),
        ({"nx": True}, "nx"),
        ({"origin": (0.0,)}, "origin"),
        ({"pattern": "crossed"}, "pattern"),
        ({"insertion_x": 1.0}, "insertion_x"),
        ({"insertion_x": np.nan}, "insertion_x"),
        ({"insertion_x": 0.03, "refine_line": 0.5}, "refine_line"),
        ({"refine_line": 2.0}, "refine_line"),
        ({"nx": 2, "insertion_x": 0.03}, "nx"),
    ],
)
def test_rectangular_mesh_error_paths(kwargs, name):
    args = {"width": W, "height": H, "nx": 5, "ny": 4} | kwargs
    with pytest.raises(ValueError, match=name):
        rectangular_mesh(
            args.pop("width"),
            args.pop("height"),
            args.pop("nx"),
            args.pop("ny"),
            **args,
        )


def test_nodes_along_line_without_a_column_raises():
    mesh = rectangular_mesh(W, H, 5, 4)
    with pytest.raises(ValueError, match="x_line"):
        nodes_along_line(mesh, 0.001)
    with pytest.raises(ValueError, match="x_line"):
        nodes_along_line(mesh, np.inf)
    # A tolerance wide enough catches the nearest column (x = 0).
    np.testing.assert_array_equal(
        nodes_along_line(mesh, 0.001, tol=0.002), [15, 10, 5, 0]
    )
