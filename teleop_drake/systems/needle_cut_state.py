"""The stick–slip cut model of the needle–tissue interaction (thesis §8.5.1, §8.6.2).

The discrete state that :class:`~teleop_drake.systems.needle_tissue.NeedleTissueInteraction`
updates at each event, and the rules that update it, as plain numpy
(:func:`cut_structure` reads the state, :func:`advance_cut_state` applies the
rules; the interaction supplies the forces and positions they need).

The cut-path nodes (``nodes_along_line``, top first) are visited in order.
Each is, in turn, *intact* → *stick* (attached to the tip) → *cut* (on the
shaft), and possibly *released* (the tip was withdrawn past it). The state
changes only in a periodic discrete event every ``time_step`` (never
inside a derivative evaluation), so the forces are smooth between events
and error-controlled integration is not disturbed:

1. *Engage.* With no node at the tip, the next intact node ``j`` engages as
   soon as the tip has reached it along the tip heading,
   ``d_tip·(x_j − p_tip) ≤ 0`` with ``x_j = X_j + u_j`` its current
   position. From then on node ``j`` moves rigidly with the tip,
   ``x_j = p_tip + a_j``, with the offset ``a_j`` frozen at engagement (so
   neither the tissue nor the needle jumps).
2. *Stick.* Both displacement components of node ``j`` are working DOFs.
   The tip feels the FE reaction ``−F_{w,j}`` of the dragged tissue ahead of
   it (§8.5.1: "for the needle tip both ``F_Nix`` and ``F_Niy`` are
   applied") plus the bevel forces ``P`` and ``Q`` (§8.6.3), scaled by the
   embedded share of the bevel face (below).
3. *Slip (cut).* When the tip pushes the node harder than the cutting
   threshold along its heading, ``F_{w,j}·d_tip ≥ F_cut``, node ``j`` is cut:
   it is released from the tip and becomes a shaft node, and ``P`` is set to
   zero until the next node engages (§8.6.2: "in slip the bevel-tip forces
   along the needle link at the tip are set to zero"; ``Q`` stays while
   the face is embedded).
4. *Shaft nodes.* A cut node ``k`` lies in a channel whose axis ``d_k`` is
   the tip heading at the cut and whose axial station is
   ``s_k = d_k·x_k``. It is constrained across the channel only:
   ``n_k·x_k = n_k·c_k(q) + e_k``, with ``c_k(q)`` the point where the
   needle centre line crosses the station (``d_k·c_k = s_k``) and ``e_k``
   the lateral offset at the cut. Along the channel the node is free (a
   non-working DOF): the needle slides through it, and the axial FE force
   is replaced by friction (§8.5.1, §8.6.1). By virtual work, the reaction
   on the needle is normal to the link it touches, applied at the crossing
   point (exactly at the contact, where the thesis lumps it at "the first
   joint above"). The constraint is invariant under the needle sliding
   along its own axis, so a straight needle slides freely.
5. *Release.* A shaft node whose station lies ahead of a withdrawn tip is
   released (free tissue; it is never re-engaged). A stick node that the
   retracting tip pulls on (``F_{w,j}·d_tip < 0`` while the tip moves back
   along ``d_tip``) lets go and is intact again.

Lateral "plastic" behaviour follows from the frozen offsets: a tip that
meets node ``j`` off the mesh line keeps that offset instead of pulling the
node onto itself, so the cut path is the path the tip took, and a bevel
tip's deflection accumulates node after node.

The bevel face load follows the embedding: ``P`` and ``Q`` build over the
first ``b cos λ`` of depth, fall to zero within ``b cos λ`` of retraction,
and vanish outside the tissue (the Notes of
:class:`~teleop_drake.systems.needle_tissue_evaluation.InteractionEvaluator`).
The cut front, the deepest tip depth reached, is part of the discrete
state; no flag is latched.

The ``nodes`` state is ``[stick_node, then per cut-path node status, a_x,
a_y, d_x, d_y, s, e]`` (:data:`NODE_STATUS`, :data:`PER_NODE` numbers a
node): the stick offset ``a`` (m), and for a cut node its channel axis
``d``, station ``s`` (m) and lateral offset ``e`` (m).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.5.1 (working nodes,
the tip's ``F_Nix`` and ``F_Niy``), §8.6.2 (stick–slip, Fig. 8.5); the
working-node coupling and stick–slip thesis ref. [37].
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NODE_STATUS",
    "PER_NODE",
    "CutStructure",
    "advance_cut_state",
    "cut_structure",
]

NODE_STATUS = {"intact": 0, "stick": 1, "cut": 2, "released": 3}
"""Codes of the per-node status in the discrete state."""

PER_NODE = 7
"""Numbers per cut-path node in the ``nodes`` state: status, a_x, a_y, d_x, d_y, s, e."""

_INTACT, _STICK, _CUT, _RELEASED = 0, 1, 2, 3


@dataclass
class CutStructure:
    """What the ``nodes`` state fixes between events: the constraint rows.

    The interaction adds the rows' matrices (``A``, ``S`` and, for the
    dynamic coupling, ``X``, ``Y``, ``d_row``, ``c_row``; see
    :mod:`teleop_drake.systems.needle_tissue`).
    """

    stick: int  # stick node (path index), −1 if none
    n_stick: int  # 2 constraint rows if a node sticks to the tip, else 0
    stick_offset: object  # (2,) a_j − X_j of the stick node, or None
    cut: np.ndarray  # (m_c,) path indices of the cut (shaft) nodes
    rows_node: np.ndarray  # (m,) path node of each constraint row
    rows_dir: np.ndarray  # (m, 2) direction of each constraint row
    n_cut: int  # nodes cut so far (cut or released)
    first_intact: int  # the first intact node (path index), −1 if none
    # each cut node's channel axis d, normal n, station s (m) and lateral
    # offset minus n·X (m), as Python floats: (d_x, d_y, n_x, n_y, s, e − n·X)
    cut_rows: list
    T: np.ndarray  # (m, 2 N_p) constraint rows on the path DOFs
    A: object = None  # T G_h' Tᵀ (m, m), None without rows
    S: object = None  # its inverse (m, m)
    X: object = None  # dynamic: T G_h Tᵀ with the rows' inertia (m, m)
    Y: object = None  # dynamic: (D⁻¹ − X)⁻¹ (m, m)
    d_row: object = None  # dynamic: M/(β h²) + γ C/(β h) of each row's DOF
    c_row: object = None  # dynamic: C of each row's DOF


def cut_structure(nodes_state, reference):
    """The constraint rows of a ``nodes`` state.

    Parameters
    ----------
    nodes_state : ndarray, shape (1 + 7 N_p,)
        ``[stick_node, per node …]`` (module docstring).
    reference : ndarray, shape (N_p, 2)
        Reference positions ``X`` (m) of the cut-path nodes.

    Returns
    -------
    CutStructure
        Two Cartesian rows ``e_x, e_y`` on the stick node (if any), then one
        row along the channel normal of each cut node; no matrices.
    """
    n_path = reference.shape[0]
    nodes = nodes_state[1:].reshape(n_path, PER_NODE)
    status = nodes[:, 0]
    stick = round(nodes_state[0])
    cut = np.flatnonzero(status == _CUT)
    intact = np.flatnonzero(status == _INTACT)
    dc = nodes[cut, 3:5].copy()
    nc = np.column_stack([-dc[:, 1], dc[:, 0]])
    rows_node = np.concatenate([[stick, stick] if stick >= 0 else [], cut]).astype(
        np.intp
    )
    n_stick = 2 if stick >= 0 else 0
    rows_dir = (
        np.vstack([np.eye(2)[:n_stick], nc]) if rows_node.size else np.zeros((0, 2))
    )
    m = rows_node.size
    T = np.zeros((m, 2 * n_path))
    T[np.arange(m)[:, None], 2 * rows_node[:, None] + np.arange(2)] = rows_dir
    return CutStructure(
        stick=stick,
        n_stick=n_stick,
        stick_offset=(nodes[stick, 1:3] - reference[stick]) if stick >= 0 else None,
        cut=cut,
        rows_node=rows_node,
        rows_dir=rows_dir,
        n_cut=int(np.sum((status == _CUT) | (status == _RELEASED))),
        first_intact=int(intact[0]) if intact.size else -1,
        cut_rows=[
            tuple(row)
            for row in np.column_stack(
                (
                    dc,
                    nc,
                    nodes[cut, 5],
                    nodes[cut, 6] - np.sum(nc * reference[cut], axis=1),
                )
            ).tolist()
        ],
        T=T,
    )


def advance_cut_state(
    v,
    front,
    nodes_state,
    ev,
    position,
    evaluate,
    *,
    final,
    cutting_force,
    needle_length,
):
    """The engage/cut/release rules (module docstring) at one event.

    Parameters
    ----------
    v : ndarray, shape (nq,)
        Needle velocities (plant order).
    front : float
        Cut front (m) before the event.
    nodes_state : ndarray, shape (1 + 7 N_p,)
        The ``nodes`` state before the event.
    ev : object
        The interaction's evaluation at the event (``depth``, ``heading``,
        ``tip``, ``tip_jacobian``, ``lam``, ``sigma``, ``structure``).
    position : callable
        ``position(ev, k)``: current position (m) of cut-path node ``k``.
    evaluate : callable
        ``evaluate(front, nodes_state)``: the evaluation at a changed state
        (``nodes_state=None``: at the unchanged one).
    final : bool
        Whether ``ev`` already is the evaluation to return when nothing
        changes (else it is re-evaluated at the new front).
    cutting_force : float
        ``F_cut`` (N).
    needle_length : float
        ``n L`` (m): a channel station ahead of the tip (``σ > n L``) is
        released.

    Returns
    -------
    front : float
        The new cut front (m), ``max(front, depth)``.
    nodes_state : ndarray
        The new ``nodes`` state: a new array, or the ``nodes_state`` passed
        in (the same object) if nothing changed.
    ev : object
        The evaluation at the new state.
    """
    front = max(front, ev.depth)  # the cut front
    fresh = final
    # (a node cut at the tip has σ = n L to round-off: margin 1e-12 m)
    beyond_station = needle_length + 1e-12
    # the new nodes state: ``nodes_state`` itself until the first change,
    # then a copy (``nodes``: its per-node view)
    xd, nodes = nodes_state, None
    for _ in range(2 * (nodes_state.size // PER_NODE) + 2):
        st = ev.structure
        changed = False
        d_tip = ev.heading
        dx, dy = d_tip.tolist()
        # release shaft nodes whose station is ahead of a withdrawn tip
        if st.cut.size and max(ev.sigma.tolist()) > beyond_station:
            if nodes is None:
                xd = nodes_state.copy()
                nodes = xd[1:].reshape(-1, PER_NODE)
            nodes[st.cut[ev.sigma > beyond_station], 0] = _RELEASED
            changed = True
        if st.stick >= 0:
            stick = st.stick
            fx, fy = ev.lam[:2].tolist()  # stick rows: e_x, e_y (on the tissue)
            push = fx * dx + fy * dy
            if push < 0.0:
                vx, vy = (ev.tip_jacobian @ v).tolist()
                if vx * dx + vy * dy < 0.0:
                    # the retracting tip pulls on the uncut node: it lets go
                    # (and is not re-engaged in the same event)
                    if nodes is None:
                        xd = nodes_state.copy()
                        nodes = xd[1:].reshape(-1, PER_NODE)
                    nodes[stick, 0] = _INTACT
                    xd[0] = -1.0
                    return front, xd, evaluate(front, xd)
            if push >= cutting_force:
                if nodes is None:
                    xd = nodes_state.copy()
                    nodes = xd[1:].reshape(-1, PER_NODE)
                n_tip = np.array([-dy, dx])
                a = nodes[stick, 1:3].copy()
                nodes[stick, 0] = _CUT
                nodes[stick, 3:5] = d_tip
                nodes[stick, 5] = d_tip @ (ev.tip + a)
                nodes[stick, 6] = n_tip @ a
                xd[0] = -1.0
                changed = True
        elif st.first_intact >= 0:
            k = st.first_intact
            pos = position(ev, k)
            (px, py), (tx, ty) = pos.tolist(), ev.tip.tolist()
            if dx * (px - tx) + dy * (py - ty) <= 0.0:
                if nodes is None:
                    xd = nodes_state.copy()
                    nodes = xd[1:].reshape(-1, PER_NODE)
                nodes[k, 0] = _STICK
                nodes[k, 1:3] = pos - ev.tip
                xd[0] = float(k)
                changed = True
        if not changed:
            break
        ev = evaluate(front, xd)
        fresh = True
    if not fresh:
        ev = evaluate(front, None)
    return front, xd, ev
