"""The needle–tissue forces at one state: tip, friction, FE rows, and the force model's slopes.

The numpy side of :class:`~teleop_drake.systems.needle_tissue.NeedleTissueInteraction`
(thesis §8.5.1, §8.6; the model is that module's docstring):
:class:`InteractionEvaluator` maps a needle state ``[q, v]``, the cut front,
the constraint rows
(:class:`~teleop_drake.systems.needle_cut_state.CutStructure`) and, for the
dynamic coupling, the Newmark step to every tissue force on the needle —
the FE forces ``λ`` along the rows, the bevel-tip forces (8.17)–(8.18), the
shaft friction (8.15) — their generalized force ``τ = Σ J_iᵀ F_i`` and the
slopes ``∂τ/∂q``, ``∂τ/∂α̇`` of the affine force model. No Drake here: the
system holds the state and runs the events.

Every Jacobian is written in "S-space" (thesis §8.5, eqs. (8.2)–(8.4)):
with ``S_k = L Σ_{j<k} n(φ_j)``, a material point of link ``l`` is
``p = b + (C_y, −C_x)`` and ``∂p/∂q_a = C − S_a`` for the angles
``a ≤ l`` (0 for the later ones), so the generalized force of point forces
``F_p`` is ``Σ_{links ≥ a} Σ_p (C_p·F_p) − S_a·Σ_{links ≥ a} Σ_p F_p`` on angle
``a``: sums over the links from the tip down, in Python scalars, with numpy
only where a matrix is built (``G_q``, ``∂τ/∂q``). On needles of a few
links the evaluation is dominated by the cost of each numpy call, not by
its arithmetic.
"""

import math
from dataclasses import dataclass, replace

import numpy as np

from teleop_drake.systems.needle_forces import karnopp_friction
from teleop_drake.tissue.path_coupling import NewmarkStep, PathCoupling

__all__ = ["InteractionEvaluation", "InteractionEvaluator", "StepCoupling"]


@dataclass(slots=True)
class InteractionEvaluation:
    """Everything the interaction's ports and its event need at one state."""

    tau: np.ndarray  # (nq,) generalized force on the plant
    c: np.ndarray  # (m,) prescribed components
    Gq: np.ndarray  # (m, nq) ∂c/∂q
    summary: np.ndarray  # (8,) SUMMARY_FIELDS
    structure: object  # the CutStructure
    lam: np.ndarray  # (m,) force on the tissue along each row (N)
    sigma: np.ndarray  # (m_c,) arc length of each cut node's crossing (m)
    tip: np.ndarray  # (2,) tip position (m)
    heading: np.ndarray  # (2,) tip direction
    f_path: np.ndarray  # (2 N_p,) lam at the path DOFs (N)
    u_b: object  # (n_free,) the unconstrained step (dynamic) or None
    anchor: object  # (m,) the rows' anchor (dynamic) or None
    anchor_rate: object  # (m,) its rate (dynamic) or None
    f_tissue: np.ndarray  # (2 N_p,) force completing the tissue step (dynamic)
    depth: float  # tip depth (m) beyond the entry node
    tip_jacobian: np.ndarray  # (2, nq)
    force_gradient: np.ndarray  # (nq,) ∂τ/∂α̇ of the friction
    stiffness: np.ndarray  # (nq, nq) ∂τ/∂q of the force model
    needle_state: object = None  # (2 nq,) the state evaluated at, set by the system
    cut_state: object = None  # (2 + 7 N_p,) the cut state evaluated with, likewise


@dataclass
class StepCoupling:
    """How the dynamic rows' anchor enters an evaluation (the interaction's module docstring)."""

    step: NewmarkStep  # the step's predictors
    s: float  # (t − t_k) / h, the fraction of the step
    anchor: object  # (m,) r_k, the rows' anchor at the step's start, or None
    lam0: object  # (m,) the force carried into a step that starts now, or None


class InteractionEvaluator:
    """The forces of the needle–tissue interaction at one state (module docstring).

    Parameters
    ----------
    kinematics : NeedleKinematics
        The needle's kinematics.
    params : InteractionConfig
        The interaction's parameters (tip geometry and side).
    forces : tuple of float
        ``(P, Q, C_n, b_n, v_s)``: the tip forces (N) of a fully embedded
        face, :func:`~teleop_drake.systems.needle_forces.tip_forces`, and the
        friction coefficients (8.15), already validated.
    coupling : PathCoupling
        The prefactored tissue (its Newmark step ``h`` if dynamic).
    reference : ndarray, shape (N_p, 2)
        Reference positions (m) of the cut-path nodes.

    Notes
    -----
    Bevel face load. The tip forces (8.17)–(8.18) are the loads of a fully
    embedded face. The face spans ``b cos λ`` along the shaft behind the
    tip; with the tip depth ``s = e·(p_tip − X_0)`` beyond the entry node
    ``X_0`` along the cut path's axis ``e`` and the cut front ``s_f`` (the
    deepest ``s`` reached, updated by the event), the loaded length is

    .. math::

        ℓ = \\mathrm{clip}\\bigl(\\min(s,\\ b\\cos λ - (s_f - s)),\\ 0,\\ b\\cos λ\\bigr),

    and ``P`` and ``Q`` are scaled by ``(ℓ / (b cos λ))²``: the embedded
    part of the face is a similar, smaller triangle of edges ``ℓ/cos λ``
    (and ``a ℓ/(b cos λ)``), and (8.17)–(8.18) are quadratic in the edges.
    The load builds over the first ``b cos λ`` of depth at puncture and,
    on retraction, falls to zero once the tip is ``b cos λ`` behind the
    front (withdrawing the wedge by ``δ`` relaxes the face's lateral
    compression by ``δ tan λ``, all of its ``b sin λ`` after ``b cos λ``);
    it is zero outside the tissue. ``P`` acts only while a node sticks to
    the tip (§8.6.2). ``ℓ`` is the same with ``s_f`` replaced by
    ``max(s_f, s)``, the front the next event stores.
    """

    def __init__(self, kinematics, params, forces, coupling, reference):
        self._kin = kinematics
        self._P, self._Q, self._cn, self._bn, self._vs = forces
        self._h = coupling.h if coupling.dynamic else None
        nq, n = kinematics.nq, kinematics.n
        self._nq = nq
        self._np = reference.shape[0]
        # (σ at each link's start, at its end) (m)
        self._link_spans = [
            (i * kinematics.L, i * kinematics.L + kinematics.L) for i in range(n)
        ]
        self._pr = kinematics.i_alpha == 0
        self._X = reference
        # angle columns of q and, for a pair of them, the later joint (the
        # geometric stiffness of the point forces in evaluate)
        self._angle_cols = np.array(
            [kinematics.i_theta] + list(range(2, nq)), dtype=np.intp
        )
        na = self._angle_cols.size
        self._na = na
        self._later_joint = np.maximum.outer(np.arange(na), np.arange(na))
        # the joint max(a, b) of row q_b, column a of the angle block; a on α
        self._row_joint = np.empty((nq, na), dtype=np.intp)
        self._row_joint[self._angle_cols] = self._later_joint
        self._row_joint[kinematics.i_alpha] = np.arange(na)
        self._row_index = np.arange(nq)[:, None]
        # (n, nq): 1 where q_a moves a point of link l (α always, the angles
        # a ≤ l; θ turns every link)
        self._link_mask = np.ones((n, nq))
        self._link_mask[:, self._angle_cols] = (
            np.arange(na)[None, :] <= np.arange(n)[:, None]
        )
        self._masks = {}  # _rows_mask
        self._ones_on_angles = [
            0.0 if k == kinematics.i_alpha else 1.0 for k in range(nq)
        ]
        self._empty = np.zeros(0)
        self._zero_path = np.zeros(2 * self._np)
        self._sideQ = float(params.tip.side) * self._Q
        # the entry node and the path axis measure the tip depth; the bevel
        # face spans ``b cos λ`` along the shaft behind the tip
        self._entry = self._X[0].copy()
        axis = self._X[-1] - self._X[0] if self._np > 1 else np.array([0.0, -1.0])
        self._axis = axis / np.linalg.norm(axis)
        self._face_length = float(params.tip.edge_b * math.cos(params.tip.bevel_angle))
        self._axis_xy = tuple(self._axis.tolist())
        self._entry_xy = tuple(self._entry.tolist())
        # the angle columns of the stiffness, zeros
        self._angle_index = (
            slice(1, nq) if kinematics.i_alpha == 0 else self._angle_cols
        )
        self._zero_q = np.zeros(nq)
        self._no_rows = np.zeros((0, nq))

    def embedded_length(self, depth, front):
        """Length (m) of the bevel face pressing on tissue, along the shaft.

        Parameters
        ----------
        depth : float
            Tip depth (m) beyond the entry node along the cut path.
        front : float
            Deepest tip depth (m) reached so far (the cut front).

        Returns
        -------
        float
            ``ℓ = clip(min(depth, b cos λ − (front − depth)), 0, b cos λ)``
            (class Notes).
        """
        face = self._face_length
        return min(face, max(0.0, min(depth, face - (front - depth))))

    def evaluate(self, x, front, st, coupling=None):
        """Every force at the needle state ``x`` (module docstring).

        Parameters
        ----------
        x : ndarray, shape (2 nq,)
            The needle state ``[q, v]`` (plant order).
        front : float
            The cut front (m) stored at the last event.
        st : CutStructure
            The constraint rows (with their matrices).
        coupling : StepCoupling, optional
            The dynamic coupling's step and row anchor (``None``: static).

        Returns
        -------
        InteractionEvaluation
        """
        kin = self._kin
        nq, n, L, ia, na = self._nq, kin.n, kin.L, kin.i_alpha, self._na
        sin_phi, cos_phi, Sx, Sy, px, py = kin.chain(x[:nq])
        # every Jacobian in S-space: a material point p = b + (C_y, −C_x) on
        # link l has ∂p/∂q_a = C − S_a for the angles a ≤ l, the column
        # ``a_col`` on α and, for "RP", ``α n(θ)`` more on θ
        if self._pr:
            a_col, theta_col = (0.0, -1.0), None
            theta_x = theta_y = 0.0
        else:
            theta = x.item(kin.i_theta)
            alpha = x.item(ia)
            c0, s0 = math.cos(theta), math.sin(theta)
            a_col, theta_col = (s0, -c0), (alpha * c0, alpha * s0)
            theta_x, theta_y = theta_col
        tx, ty = px[n], py[n]
        dx, dy, nx, ny = sin_phi[-1], -cos_phi[-1], cos_phi[-1], sin_phi[-1]
        Sn_x, Sn_y = Sx[n], Sy[n]
        n_stick, cut = st.n_stick, st.cut
        m, m_c = st.rows_node.size, cut.size
        # the prescribed components c(q) and G_q = ∂c/∂q, stick rows first;
        # the shaft rows: crossing of link l at ℓ, normal w ⟂ d_l (module docstring)
        Cs, Ws, sigma_list, c_list = [], [], [], []
        # each q column's coefficients of (w·C, w): (1, −S_b) on angle b, (0,
        # a_col) on α (and α n(θ) more on θ, "RP"), so that w·(C − S_b) and
        # w·a_col are their products (G_q's rows; the angle block below)
        coefficients = np.array(
            (
                self._ones_on_angles,
                self._place([-v for v in Sx[:na]], a_col[0], theta_x),
                self._place([-v for v in Sy[:na]], a_col[1], theta_y),
            )
        )  # (3, nq)
        # the tip's Jacobian: the rows w = e_x, e_y at C = S_n (on the last
        # link: every column), then the shaft rows
        w_rows = [(Sn_x, 1.0, 0.0), (Sn_y, 0.0, 1.0)]
        links = [n - 1, n - 1]
        if m_c:
            inner = list(zip(px[1:n], py[1:n], strict=True))  # nodes 1 … n − 1
            for dcx, dcy, ncx, ncy, s, lat0 in st.cut_rows:
                # the link crossing the station: the inner nodes before it
                j = sum(dcx * x_ + dcy * y_ < s for x_, y_ in inner)
                links.append(j)
                dlx, dly, nlx, nly = sin_phi[j], -cos_phi[j], cos_phi[j], sin_phi[j]
                dd = dcx * dlx + dcy * dly
                nd = ncx * dlx + ncy * dly
                ell = (s - (dcx * px[j] + dcy * py[j])) / dd
                sigma_list.append(j * L + ell)
                k = nd / dd
                wx, wy = ncx - k * dcx, ncy - k * dcy
                Cx, Cy = Sx[j] + ell * nlx, Sy[j] + ell * nly
                Ws.append((wx, wy))
                Cs.append((Cx, Cy))
                w_rows.append((wx * Cx + wy * Cy, wx, wy))
                c_list.append(ncx * px[j] + ncy * py[j] + ell * nd + lat0)
        # (w·C, w) of each row times the coefficients: w·(C − S_a) for a ≤ l,
        # w·a_col on α; the tip's Jacobian, then G_q of the shaft rows
        rows = np.array(w_rows) @ coefficients
        if min(links) < n - 1:  # a row before the last link: not moved by later angles
            rows *= self._rows_mask(links)
        J_tip = rows[:2]
        links = links[2:]
        if m_c:
            sigma = np.array(sigma_list)
            if n_stick:
                ox, oy = st.stick_offset.tolist()
                Gq = rows
                c = np.array([tx + ox, ty + oy] + c_list)
            else:
                Gq, c = rows[2:], np.array(c_list)
        else:
            sigma = self._empty
            if n_stick:
                Gq, c = J_tip, np.array((tx, ty)) + st.stick_offset
            else:
                Gq, c = self._no_rows, self._empty
        anchor = rate = None
        f_tissue = self._zero_path
        if m:
            if coupling is None:
                lam = st.S @ c
            else:
                # the unconstrained step with the rows' inertia removed,
                # u_b' = u_b + H Tᵀ w_b, and its rows T u_b' = T u_b + X w_b
                ub_rows, wb = PathCoupling.unconstrained_rows(
                    coupling.step,
                    st.rows_node,
                    st.rows_dir,
                    st.d_row,
                    st.c_row,
                    st.X,
                    st.Y,
                )
                # the row anchor r(t) runs from r_k to T u_b' over the step
                if coupling.lam0 is not None:  # the step starts here
                    lam = coupling.lam0
                    anchor = c - st.A @ lam
                else:
                    anchor = coupling.anchor
                    lam = st.S @ (
                        c - ((1.0 - coupling.s) * anchor + coupling.s * ub_rows)
                    )
                rate = (ub_rows - anchor) * (1.0 / self._h)
                # the tissue's displacement u_b + H f_tissue (f_tissue: path DOFs)
                f_tissue = (wb + lam + st.Y @ (st.X @ lam)) @ st.T
            f_path = lam @ st.T
            # the tissue seen through G_q (the force model's stiffness)
            stiffness = -(Gq.T @ (st.S @ Gq))
            tau_fe = -(lam @ Gq)
            lam_list = lam.tolist()
        else:
            lam, f_path, lam_list = self._empty, self._zero_path, []
            stiffness = np.zeros((nq, nq))
            tau_fe = self._zero_q

        # point forces on the needle, by link l: Σ C·F and Σ F (their
        # generalized force), Σ (F_x C_y − F_y C_x) (the geometric
        # stiffness), Σ T·C and Σ T of the forces' turning T = ∂F/∂φ_l
        cf, fxs, fys, cross = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        tc, txs, tys = [0.0] * n, [0.0] * n, [0.0] * n

        # tip: FE reaction (stick rows, e_x and e_y) + bevel forces
        fx, fy = (-lam_list[0], -lam_list[1]) if n_stick else (0.0, 0.0)
        (ax, ay), (ex, ey) = self._axis_xy, self._entry_xy
        depth = ax * (tx - ex) + ay * (ty - ey)
        embedded = self.embedded_length(depth, max(front, depth))
        bevel = None
        if embedded > 0.0:
            share = (embedded / self._face_length) ** 2
            P = self._P if n_stick else 0.0
            bx = share * (self._sideQ * nx - P * dx)
            by = share * (self._sideQ * ny - P * dy)
            bevel = (bx, by)
            fx, fy = fx + bx, fy + by
            # the turning of the tip forces with the tip heading
            tnx = -share * (self._sideQ * dx + P * nx)
            tny = -share * (self._sideQ * dy + P * ny)
            tc[n - 1] = tnx * Sn_x + tny * Sn_y
            txs[n - 1], tys[n - 1] = tnx, tny
            if embedded < self._face_length:
                # the face load grows with the depth, ∂ℓ/∂s = 1 inside the clip
                unit = np.array((self._sideQ * nx - P * dx, self._sideQ * ny - P * dy))
                slope = 2.0 * embedded / self._face_length**2
                stiffness += np.outer(J_tip.T @ unit, slope * (self._axis @ J_tip))
        cross[n - 1] = fx * Sn_y - fy * Sn_x
        fxs[n - 1], fys[n - 1] = fx, fy

        # friction (8.15) along the links beyond the entry channel, at each
        # link's distal node: per length (C_n sat + b_n α̇) share_i (−d_i)
        friction = contact = 0.0
        tau_rest = [0.0] * nq
        if bevel is not None:
            bx, by = bevel
            tau_rest = self._point_force(
                Sn_x, Sn_y, bx, by, na, Sx, Sy, a_col, theta_col
            )
        gradient = self._zero_q
        if m_c:
            entry = min(sigma_list)
            speed = x.item(nq + ia)
            per_length = karnopp_friction(speed, 1.0, self._cn, self._bn, self._vs)
            slope = self._bn + (self._cn / self._vs if abs(speed) < self._vs else 0.0)
            # g = Σ_i share_i J_{i+1}ᵀ d_i (the friction per unit per_length)
            gc, gx, gy = [0.0] * n, [0.0] * n, [0.0] * n
            for i, (lo, hi) in enumerate(self._link_spans):
                share_i = min(L, max(0.0, hi - max(entry, lo)))
                if share_i == 0.0:
                    continue
                contact += share_i
                dix, diy = sin_phi[i], -cos_phi[i]
                Cx, Cy = Sx[i + 1], Sy[i + 1]
                gx[i], gy[i] = share_i * dix, share_i * diy
                gc[i] = Cx * gx[i] + Cy * gy[i]
                w_i = -per_length * share_i
                Fx, Fy = w_i * dix, w_i * diy
                cf[i] += Cx * Fx + Cy * Fy
                cross[i] += Fx * Cy - Fy * Cx
                fxs[i] += Fx
                fys[i] += Fy
                Tx, Ty = w_i * cos_phi[i], w_i * sin_phi[i]
                tc[i] += Tx * Cx + Ty * Cy
                txs[i] += Tx
                tys[i] += Ty
            friction = per_length * contact
            g = self._reverse_sums(gc, gx, gy, Sx, Sy, a_col, theta_col)
            tau_rest = [t - per_length * gk for t, gk in zip(tau_rest, g, strict=True)]
            gradient = np.array([-slope * gk for gk in g])
            # the contact length grows as the entry crossing σ_r* moves up
            # the needle: ∂σ/∂q = −d_c·J_c/(d_c·d_l) of the top shaft row
            # (only while the entry lies on the needle, where ∂share/∂σ = −1)
            if 0.0 <= entry < n * L:
                r = sigma_list.index(entry)
                i = int(entry // L)
                dix, diy = sin_phi[i], -cos_phi[i]
                Cx, Cy = Sx[i + 1], Sy[i + 1]
                h_i = self._point_force(Cx, Cy, dix, diy, i, Sx, Sy, a_col, theta_col)
                dcx, dcy, _, _, _, _ = st.cut_rows[r]
                j = links[r]
                Cx, Cy = Cs[r]
                dd = dcx * sin_phi[j] - dcy * cos_phi[j]
                d_sigma = self._point_force(
                    Cx, Cy, dcx, dcy, j, Sx, Sy, a_col, theta_col
                )
                stiffness += np.array(h_i)[:, None] * np.array(
                    [(-per_length / dd) * v for v in d_sigma]
                )
            # the shaft rows' forces −λ_r w_r at their crossings
            for (wx, wy), (Cx, Cy), j, lam_r in zip(
                Ws, Cs, links, lam_list[n_stick:], strict=True
            ):
                Fx, Fy = -lam_r * wx, -lam_r * wy
                cross[j] += Fx * Cy - Fy * Cx
                fxs[j] += Fx
                fys[j] += Fy
        # the angle block: turning and geometric stiffness. For fixed world
        # forces F on material points, ∂²p/∂q_a∂q_b = −(p − p_j), j = max(a, b),
        # for the angles a, b ≤ l (rotations about nested joints at the base
        # p_0 and the nodes p_j), 0 otherwise and for α:
        # e_j = Σ_{points on links ≥ j} F·(p − p_j); the turning adds
        # Σ_{links ≥ j} T·(C − S_b) on row b
        blocks = []
        acc_t = acc_x = acc_y = acc_c = acc_fx = acc_fy = 0.0
        for j in range(n - 1, -1, -1):
            acc_t += tc[j]
            acc_x += txs[j]
            acc_y += tys[j]
            acc_c += cross[j]
            acc_fx += fxs[j]
            acc_fy += fys[j]
            if j < na:
                e_j = acc_c - (acc_fx * Sy[j] - acc_fy * Sx[j])
                blocks.append((acc_t - e_j, acc_x, acc_y))
        blocks.reverse()
        # R = (Σ T·C − e, Σ T_x, Σ T_y) at max(a, b) with the rows' coefficients:
        # rows × joints, then each entry at its joint max(a, b)
        at_joints = np.array(blocks) @ coefficients  # (na, nq)
        stiffness[:, self._angle_index] += at_joints[self._row_joint, self._row_index]
        tau = tau_fe + np.array(tau_rest)
        summary = np.array(
            [
                -tau.item(ia),
                friction,
                -(fx * dx + fy * dy),
                fx * nx + fy * ny,
                contact,
                st.n_cut,
                st.stick,
                embedded,
            ]
        )
        return InteractionEvaluation(
            tau=tau,
            c=c,
            Gq=Gq,
            summary=summary,
            structure=st,
            lam=lam,
            sigma=sigma,
            tip=np.array((tx, ty)),
            heading=np.array((dx, dy)),
            f_path=f_path,
            u_b=None if coupling is None else coupling.step.u_b,
            anchor=anchor,
            anchor_rate=rate,
            f_tissue=f_tissue,
            depth=depth,
            tip_jacobian=J_tip,
            force_gradient=gradient,
            stiffness=stiffness,
        )

    def _rows_mask(self, links):
        """``(len(links), nq)``: 1 where ``q_a`` moves a point of each row's link.

        Kept by the tuple of links (it changes when a crossing moves to
        another link, rarely; a pure function of the tuple).
        """
        key = tuple(links)
        mask = self._masks.get(key)
        if mask is None:
            if len(self._masks) > 256:
                self._masks.clear()
            mask = self._masks[key] = self._link_mask[links]
        return mask

    def _place(self, angle_part, alpha_part, theta_part):
        """A row over ``q`` (list, nq): ``angle_part`` on the angles, ``alpha_part`` on α.

        ``theta_part`` (the "RP" base's ``α n(θ)`` term; ignored for "PR") is
        added on θ.
        """
        if self._pr:
            return [alpha_part, *angle_part]
        out = [*angle_part[:1], alpha_part, *angle_part[1:]]
        out[self._kin.i_theta] += theta_part
        return out

    def _generalized_force(self, angle_part, Fx, Fy, a_col, theta_col):
        """``Jᵀ F`` (list, nq) from its angle entries and the force ``F`` (S-space Jacobians)."""
        theta_part = 0.0 if theta_col is None else theta_col[0] * Fx + theta_col[1] * Fy
        return self._place(angle_part, a_col[0] * Fx + a_col[1] * Fy, theta_part)

    def _point_force(self, Cx, Cy, Fx, Fy, link, Sx, Sy, a_col, theta_col):
        """``Jᵀ F`` (list, nq) of the force ``F`` at ``C`` on link ``link`` (S-space Jacobian)."""
        angle = [
            (Cx - Sx[a]) * Fx + (Cy - Sy[a]) * Fy if a <= link else 0.0
            for a in range(self._na)
        ]
        return self._generalized_force(angle, Fx, Fy, a_col, theta_col)

    def _reverse_sums(self, cf, fx, fy, Sx, Sy, a_col, theta_col):
        """``Σ_p J_pᵀ F_p`` (list, nq) of point forces summed by link (``Σ C·F``, ``Σ F``)."""
        na = self._na
        angle = [0.0] * na
        acc_c = acc_x = acc_y = 0.0
        for j in range(self._kin.n - 1, -1, -1):
            acc_c += cf[j]
            acc_x += fx[j]
            acc_y += fy[j]
            if j < na:
                angle[j] = acc_c - (Sx[j] * acc_x + Sy[j] * acc_y)
        return self._generalized_force(angle, acc_x, acc_y, a_col, theta_col)

    def start_step(self, ev, step):
        """The evaluation ``ev`` continued into the Newmark ``step`` that starts at its state.

        At the start of a step the forces are those carried over
        (``λ(t_k) = λ_k``, module docstring) and the needle state is the
        same, so only the rows' anchor, its rate and the tissue's completion
        force change: what :meth:`evaluate` with ``lam0 = λ_k`` gives, without
        recomputing the needle side.
        """
        st = ev.structure
        if not st.rows_node.size:
            return replace(ev, u_b=step.u_b)
        ub_rows, wb = PathCoupling.unconstrained_rows(
            step, st.rows_node, st.rows_dir, st.d_row, st.c_row, st.X, st.Y
        )
        lam = ev.lam
        anchor = ev.c - st.A @ lam
        return replace(
            ev,
            u_b=step.u_b,
            anchor=anchor,
            anchor_rate=(ub_rows - anchor) * (1.0 / self._h),
            f_tissue=(wb + lam + st.Y @ (st.X @ lam)) @ st.T,
        )
