"""Two-dimensional triangle meshes of a tissue slab (thesis §8.3.2, Fig. 8.1(a)).

A :class:`TriangleMesh` holds node coordinates (m) and counter-clockwise
linear triangles. Degrees of freedom (DOFs) are interleaved per node,
``[u_x0, u_y0, u_x1, u_y1, ...]``, so node ``n`` owns DOFs ``2 n`` (x) and
``2 n + 1`` (y); :meth:`TriangleMesh.dofs` does the mapping.

:func:`rectangular_mesh` builds a structured mesh of a rectangle. The needle
enters through the top edge (``y = y0 + height``) and moves in ``-y`` along
a vertical line ``x = insertion_x``; with ``insertion_x`` given, a column of
nodes lies exactly on that line, and :func:`nodes_along_line` returns those
nodes from the entry point downwards: the candidate working nodes of the cut
path (thesis §8.5.1, §8.6.2).
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    "TriangleMesh",
    "nodes_along_line",
    "rectangular_mesh",
]

SIDES = ("left", "right", "top", "bottom")

PATTERNS = ("alternating", "union-jack", "right", "left")

# Nodes count as "on" a side or line when within this fraction of the mesh's
# largest bounding-box extent (positions built by linspace are exact, so any
# small value works; 1e-9 leaves room for coordinates read from files).
_RELATIVE_TOL = 1e-9


def _signed_areas(nodes, triangles):
    p = nodes[triangles]
    d1 = p[:, 1] - p[:, 0]
    d2 = p[:, 2] - p[:, 0]
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


@dataclass
class TriangleMesh:
    """A mesh of linear (constant-strain) triangles in the plane.

    The arrays are copied and converted on construction, and the mesh is
    checked: every node must belong to a triangle and every triangle must be
    counter-clockwise with positive area. Treat a mesh as immutable once a
    :class:`~teleop_drake.tissue.model.TissueModel` has been assembled from it.

    Attributes
    ----------
    nodes : ndarray, shape (n_nodes, 2)
        Node coordinates ``(x, y)`` (m), finite.
    triangles : ndarray of int, shape (n_elements, 3)
        Node indices of each triangle, counter-clockwise.

    Notes
    -----
    DOF order is ``[u_x0, u_y0, u_x1, u_y1, ...]``: node ``n`` owns DOFs
    ``2 n`` and ``2 n + 1``.
    """

    nodes: np.ndarray
    triangles: np.ndarray

    def __post_init__(self):
        # A mesh is data, not a YAML-loaded config, so its invariants are
        # checked here: every method relies on them.
        nodes = np.array(self.nodes, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 2 or nodes.shape[0] < 3:
            raise ValueError(
                f"nodes must have shape (n_nodes, 2) with n_nodes >= 3; got {nodes.shape}"
            )
        if not np.all(np.isfinite(nodes)):
            raise ValueError("nodes must be finite coordinates (m)")
        tri = np.asarray(self.triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] < 1:
            raise ValueError(
                f"triangles must have shape (n_elements, 3) with n_elements >= 1; "
                f"got {tri.shape}"
            )
        if not np.issubdtype(tri.dtype, np.integer):
            raise ValueError(
                f"triangles must hold integer node indices; got {tri.dtype}"
            )
        tri = tri.astype(np.intp)
        if tri.min() < 0 or tri.max() >= nodes.shape[0]:
            raise ValueError(
                f"triangles must hold node indices in [0, {nodes.shape[0] - 1}]; "
                f"got [{tri.min()}, {tri.max()}]"
            )
        unused = np.setdiff1d(np.arange(nodes.shape[0]), tri)
        if unused.size:
            raise ValueError(
                f"nodes: every node must belong to a triangle; node {int(unused[0])} "
                f"does not ({unused.size} unused)"
            )
        area = _signed_areas(nodes, tri)
        bad = np.flatnonzero(~(area > 0.0))
        if bad.size:
            raise ValueError(
                f"triangles must be counter-clockwise with positive area; element "
                f"{int(bad[0])} has signed area {area[bad[0]]!r} m² ({bad.size} bad)"
            )
        self.nodes = nodes
        self.triangles = tri

    @property
    def n_nodes(self):
        """Number of nodes ``N``."""
        return self.nodes.shape[0]

    @property
    def n_dofs(self):
        """Number of DOFs, ``2 N``."""
        return 2 * self.nodes.shape[0]

    @property
    def n_elements(self):
        """Number of triangles ``E``."""
        return self.triangles.shape[0]

    def element_areas(self):
        """Areas of the triangles (m²), shape ``(n_elements,)``, all positive."""
        return _signed_areas(self.nodes, self.triangles)

    def element_coordinates(self):
        """Vertex coordinates per triangle (m), shape ``(n_elements, 3, 2)``."""
        return self.nodes[self.triangles]

    def nodes_on(self, predicate):
        """Indices of the nodes where a vectorised predicate holds.

        Parameters
        ----------
        predicate : callable
            ``predicate(x, y)`` receives the node coordinates as two arrays of
            shape ``(n_nodes,)`` (m) and returns a boolean array of the same
            shape, e.g. ``lambda x, y: y < 0.01``.

        Returns
        -------
        ndarray of int
            Node indices, ascending.
        """
        mask = np.asarray(predicate(self.nodes[:, 0], self.nodes[:, 1]))
        if mask.shape != (self.n_nodes,) or mask.dtype != bool:
            raise ValueError(
                "predicate must return a boolean array of shape (n_nodes,) = "
                f"({self.n_nodes},); got dtype {mask.dtype} and shape {mask.shape}"
            )
        return np.flatnonzero(mask)

    def boundary_nodes(self, side, tol=None):
        """Nodes on one side of the mesh's bounding box, ordered along that side.

        Parameters
        ----------
        side : {"left", "right", "top", "bottom"}
            ``x = x_min``, ``x = x_max``, ``y = y_max`` or ``y = y_min``.
        tol : float, optional
            Distance (m) within which a node counts as on the side. Default
            ``1e-9`` times the larger bounding-box extent.

        Returns
        -------
        ndarray of int
            Node indices ordered by increasing ``y`` (left, right) or
            increasing ``x`` (top, bottom).
        """
        if side not in SIDES:
            raise ValueError(f"side must be one of {SIDES}; got {side!r}")
        tol = self._tolerance(tol)
        x, y = self.nodes[:, 0], self.nodes[:, 1]
        coord, along = {
            "left": (x - x.min(), y),
            "right": (x.max() - x, y),
            "bottom": (y - y.min(), x),
            "top": (y.max() - y, x),
        }[side]
        on = np.flatnonzero(coord <= tol)
        return on[np.argsort(along[on], kind="stable")]

    def dofs(self, nodes, components="xy"):
        """DOF indices of nodes, in the global order ``[u_x0, u_y0, u_x1, ...]``.

        Parameters
        ----------
        nodes : int or array_like of int
            Node indices.
        components : {"xy", "x", "y"}
            ``"xy"`` gives ``[2 n0, 2 n0 + 1, 2 n1, 2 n1 + 1, ...]``; ``"x"``
            gives ``[2 n0, 2 n1, ...]``; ``"y"`` gives ``[2 n0 + 1, ...]``.

        Returns
        -------
        ndarray of int
            Shape ``(2 k,)`` for ``"xy"``, ``(k,)`` otherwise, for ``k`` nodes.
        """
        n = np.atleast_1d(np.asarray(nodes))
        if n.ndim != 1 or (n.size and not np.issubdtype(n.dtype, np.integer)):
            raise ValueError(f"nodes must be integer node indices; got {nodes!r}")
        n = n.astype(np.intp)
        if n.size and (n.min() < 0 or n.max() >= self.n_nodes):
            raise ValueError(
                f"nodes must be in [0, {self.n_nodes - 1}]; got [{n.min()}, {n.max()}]"
            )
        if components == "xy":
            return np.column_stack([2 * n, 2 * n + 1]).ravel()
        if components == "x":
            return 2 * n
        if components == "y":
            return 2 * n + 1
        raise ValueError(f"components must be 'xy', 'x' or 'y'; got {components!r}")

    def _tolerance(self, tol):
        if tol is None:
            extent = np.ptp(self.nodes, axis=0).max()
            return _RELATIVE_TOL * extent
        t = float(tol)
        if not np.isfinite(t) or t < 0.0:
            raise ValueError(f"tol must be finite and >= 0 m; got {tol!r}")
        return t


def _positive(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a finite number > 0 {unit}; got {value!r}"
        ) from None
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0 {unit}; got {value!r}")
    return v


def _count(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
        raise ValueError(f"{name} must be an integer >= 2 (nodes); got {value!r}")
    return int(value)


def _graded(start, stop, n_intervals, ratio):
    """``n_intervals + 1`` points from ``start`` to ``stop`` (both exact), spacings
    growing geometrically so that the last is ``ratio`` times the first."""
    if n_intervals == 1 or ratio == 1.0:
        return np.linspace(start, stop, n_intervals + 1)
    q = ratio ** (1.0 / (n_intervals - 1))
    steps = q ** np.arange(n_intervals)
    s = np.concatenate([[0.0], np.cumsum(steps) / steps.sum()])
    pts = start + (stop - start) * s
    pts[-1] = stop
    return pts


def _columns(x0, width, nx, insertion_x, refine_line):
    x1 = x0 + width
    if insertion_x is None:
        if refine_line is not None:
            raise ValueError(
                "refine_line requires insertion_x (the line to refine towards)"
            )
        return np.linspace(x0, x1, nx)
    try:
        xl = float(insertion_x)
    except (TypeError, ValueError):
        raise ValueError(
            f"insertion_x must be a finite x (m); got {insertion_x!r}"
        ) from None
    if not (np.isfinite(xl) and x0 <= xl <= x1):
        raise ValueError(
            f"insertion_x must lie in [x0, x0 + width] = [{x0!r}, {x1!r}] m; "
            f"got {insertion_x!r}"
        )
    ratio = 1.0
    if refine_line is not None:
        try:
            ratio = float(refine_line)
        except (TypeError, ValueError):
            ratio = np.nan
        if not (np.isfinite(ratio) and ratio >= 1.0):
            raise ValueError(
                "refine_line must be a finite spacing ratio >= 1 (outermost over "
                f"innermost column spacing; the line itself is insertion_x); "
                f"got {refine_line!r}"
            )
    if xl == x0:
        return _graded(x0, x1, nx - 1, ratio)
    if xl == x1:
        return _graded(x1, x0, nx - 1, ratio)[::-1]
    if nx < 3:
        raise ValueError(
            f"nx must be >= 3 for an interior insertion_x (a node column on the line); "
            f"got {nx}"
        )
    i_line = int(np.clip(round((xl - x0) / width * (nx - 1)), 1, nx - 2))
    left = _graded(xl, x0, i_line, ratio)[::-1]
    right = _graded(xl, x1, nx - 1 - i_line, ratio)
    return np.concatenate([left, right[1:]])


def rectangular_mesh(
    width,
    height,
    nx,
    ny,
    *,
    origin=(0.0, 0.0),
    pattern="alternating",
    insertion_x=None,
    refine_line=None,
):
    """A structured triangle mesh of the rectangle ``[x0, x0+width] × [y0, y0+height]``.

    Node ``j nx + i`` is in column ``i`` (left to right) and row ``j``
    (bottom to top); rows are evenly spaced. Each of the
    ``(nx - 1)(ny - 1)`` cells is split into two counter-clockwise triangles,
    so the mesh has ``nx ny`` nodes and ``2 (nx - 1)(ny - 1)`` elements.

    Parameters
    ----------
    width : float
        Extent in x (m), > 0.
    height : float
        Extent in y (m), > 0. The needle enters through the top edge
        ``y = y0 + height``.
    nx : int
        Nodes per row (columns), >= 2 (>= 3 for an interior ``insertion_x``).
    ny : int
        Nodes per column (rows), >= 2.
    origin : (float, float)
        Lower-left corner ``(x0, y0)`` (m).
    pattern : {"alternating", "union-jack", "right", "left"}
        Cell diagonals. ``"alternating"`` (also called ``"union-jack"``: the
        two names give the same mesh) flips the diagonal in a checkerboard,
        ``/`` when ``i + j`` is even and ``\\`` when odd, so the mesh is
        mirror-symmetric about every node column with mirror-symmetric
        spacing (a needle on the centre line then meets a symmetric tissue).
        ``"right"`` uses ``/`` (lower-left to upper-right) in every cell and
        ``"left"`` uses ``\\``.
    insertion_x : float, optional
        x (m) of the vertical needle line, in ``[x0, x0 + width]``. When
        given, the column nearest to it is moved onto it exactly, with even
        spacing on each side (graded if ``refine_line`` is given); see
        :func:`nodes_along_line`.
    refine_line : float, optional
        Grade the columns towards the needle line: spacings grow
        geometrically away from ``insertion_x``, the outermost being
        ``refine_line`` (>= 1) times the one next to the line on each side.
        Requires ``insertion_x``; ``None`` (or 1) means even spacing.

    Returns
    -------
    TriangleMesh
        The mesh.
    """
    w = _positive("width", width, "m")
    h = _positive("height", height, "m")
    nx = _count("nx", nx)
    ny = _count("ny", ny)
    o = np.asarray(origin, dtype=float)
    if o.shape != (2,) or not np.all(np.isfinite(o)):
        raise ValueError(f"origin must be a finite pair (x0, y0) in m; got {origin!r}")
    if pattern not in PATTERNS:
        raise ValueError(f"pattern must be one of {PATTERNS}; got {pattern!r}")
    xs = _columns(o[0], w, nx, insertion_x, refine_line)
    ys = np.linspace(o[1], o[1] + h, ny)
    gx, gy = np.meshgrid(xs, ys)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])

    j, i = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    n00 = (j * nx + i).ravel()
    n10, n01, n11 = n00 + 1, n00 + nx, n00 + nx + 1
    # "/" cells: (00, 10, 11) and (00, 11, 01); "\" cells: (00, 10, 01) and
    # (10, 11, 01). All four are counter-clockwise.
    slash = np.stack(
        [np.column_stack([n00, n10, n11]), np.column_stack([n00, n11, n01])], axis=1
    )
    backslash = np.stack(
        [np.column_stack([n00, n10, n01]), np.column_stack([n10, n11, n01])], axis=1
    )
    if pattern == "right":
        use_slash = np.ones(n00.size, dtype=bool)
    elif pattern == "left":
        use_slash = np.zeros(n00.size, dtype=bool)
    else:
        use_slash = ((i + j).ravel() % 2) == 0
    cells = np.where(use_slash[:, None, None], slash, backslash)
    return TriangleMesh(nodes=nodes, triangles=cells.reshape(-1, 3))


def nodes_along_line(mesh, x_line, tol=None):
    """Nodes on the vertical line ``x = x_line``, from the top (needle entry) down.

    These are the candidate working nodes of the cut path of a needle that
    enters through the top edge and moves in ``-y`` (thesis §8.5.1, §8.6.2).

    Parameters
    ----------
    mesh : TriangleMesh
        The mesh.
    x_line : float
        x (m) of the line.
    tol : float, optional
        Distance (m) within which a node counts as on the line. Default
        ``1e-9`` times the larger bounding-box extent of the mesh.

    Returns
    -------
    ndarray of int
        Node indices sorted by decreasing ``y``.

    Raises
    ------
    ValueError
        If no node lies on the line (build the mesh with
        ``rectangular_mesh(..., insertion_x=x_line)``).
    """
    try:
        xl = float(x_line)
    except (TypeError, ValueError):
        raise ValueError(f"x_line must be a finite x (m); got {x_line!r}") from None
    if not np.isfinite(xl):
        raise ValueError(f"x_line must be a finite x (m); got {x_line!r}")
    t = mesh._tolerance(tol)
    on = np.flatnonzero(np.abs(mesh.nodes[:, 0] - xl) <= t)
    if on.size == 0:
        raise ValueError(
            f"x_line = {xl!r} m: no mesh node lies within {t!r} m of the line; "
            "build the mesh with rectangular_mesh(..., insertion_x=x_line)"
        )
    return on[np.argsort(-mesh.nodes[on, 1], kind="stable")]
