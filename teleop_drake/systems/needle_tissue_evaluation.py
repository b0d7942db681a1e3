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
    tau_rest: np.ndarray  # (nq,) its tip and friction part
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
        self._link_starts = np.arange(n) * kinematics.L  # m, σ of each link's start
        self._X = reference
        # angle columns of q and, for a pair of them, the later joint (the
        # geometric stiffness of the point forces in evaluate)
        self._angle_cols = np.array(
            [kinematics.i_theta] + list(range(2, nq)), dtype=np.intp
        )
        na = self._angle_cols.size
        self._later_joint = np.maximum.outer(np.arange(na), np.arange(na))
        # (n, na): 1 where angle a turns link i (a ≤ i; θ turns every link)
        self._link_angles = (np.arange(na)[None, :] <= np.arange(n)[:, None]).astype(
            float
        )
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
        # constants of the evaluation: j ≤ l masks of the geometric stiffness
        # (joint j, link l), the angle block of the stiffness, zeros
        self._joint_index = np.arange(n)
        self._on_own_link = self._joint_index[None, :] <= self._joint_index[:, None]
        self._angle_index = (
            slice(1, nq) if kinematics.i_alpha == 0 else self._angle_cols
        )
        self._zero_angle_part = np.zeros((nq, na))
        self._zero2 = np.zeros(2)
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
        nq, n, L = self._nq, self._kin.n, self._kin.L
        q = x[:nq]
        pts, frames, S_sum = self._kin.frames(q)
        jac = self._kin.jacobians(q, S_sum)
        dirs = frames[:, :2]
        tip, d_tip, n_tip = pts[-1], dirs[-1], frames[-1, 2:]
        J_tip = jac[-1]
        n_stick, cut = st.n_stick, st.cut
        m = st.rows_node.size
        # the prescribed components c(q) and G_q = ∂c/∂q, stick rows first
        if cut.size:
            dc, nc, s = st.dc, st.nc, st.s
            proj = dc @ pts.T  # (m_c, n + 1)
            link = (proj[:, 1:n] < s[:, None]).sum(axis=1)  # 0-based link index
            d_link = dirs[link]
            dd = (dc * d_link).sum(axis=1)
            nd = (nc * d_link).sum(axis=1)
            ell = (s - proj[st.rng, link]) / dd
            sigma = link * L + ell
            w = nc - (nd / dd)[:, None] * dc  # ⟂ to the link
            # J_c = (1 − r) J_l + r J_{l+1}: the material point of link l at ell
            J0 = jac[link]  # (m_c, 2, nq)
            Jc = J0 + (ell / L)[:, None, None] * (jac[link + 1] - J0)
            Gq = (w[:, :, None] * Jc).sum(axis=1)
            c = (nc * pts[link]).sum(axis=1) + ell * nd + st.lat0
            if n_stick:
                Gq = np.concatenate((J_tip, Gq))
                c = np.concatenate((tip + st.stick_offset, c))
        else:
            sigma = self._empty
            if n_stick:
                Gq, c = J_tip, tip + st.stick_offset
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
            SG = st.S @ Gq
            # the tissue seen through G_q (the force model's stiffness)
            stiffness = -(Gq.T @ SG)
            tau = -(lam @ Gq)
        else:
            lam, f_path = self._empty, self._zero_path
            stiffness = np.zeros((nq, nq))
            tau = np.zeros(nq)
        tau_fe = tau

        # tip: FE reaction (stick rows, e_x and e_y) + bevel forces; the
        # geometric stiffness (below) of all forces at the tip, F_tip
        F_tip = -lam[:2] if n_stick else self._zero2
        tip_list, d_list, n_list = tip.tolist(), d_tip.tolist(), n_tip.tolist()
        (ax, ay), (ex, ey) = self._axis_xy, self._entry_xy
        depth = ax * (tip_list[0] - ex) + ay * (tip_list[1] - ey)
        embedded = self.embedded_length(depth, max(front, depth))
        tau_rest = self._zero_q
        angle_part = self._zero_angle_part
        if embedded > 0.0:
            share = face_share = (embedded / self._face_length) ** 2
            bx, by = share * self._sideQ * n_list[0], share * self._sideQ * n_list[1]
            if n_stick:
                bx -= share * self._P * d_list[0]
                by -= share * self._P * d_list[1]
            tau_rest = bx * J_tip[0] + by * J_tip[1]
            F_tip = F_tip + np.array([bx, by])
            # the turning of the tip forces with the tip heading
            turn = -face_share * (
                self._sideQ * d_tip + (self._P * n_tip if n_stick else 0.0)
            )
            angle_part = angle_part + (J_tip.T @ turn)[:, None]
            if embedded < self._face_length:
                # the face load grows with the depth, ∂ℓ/∂s = 1 inside the clip
                unit = self._sideQ * n_tip - (self._P * d_tip if n_stick else 0.0)
                slope = 2.0 * embedded / self._face_length**2
                stiffness += np.outer(J_tip.T @ unit, slope * (self._axis @ J_tip))
        fx, fy = F_tip.tolist()
        # geometric stiffness ∂(J_pᵀ F)/∂q at fixed world forces F on
        # material points: for a point on link l, ∂²p/∂q_a∂q_b = −(p − p_j),
        # j = max(a, b), for the angles a, b ≤ l (rotations about nested
        # joints at the base p_0 and the nodes p_j), 0 otherwise and for α;
        # e_j = Σ_{points on links ≥ j} F·(p − p_j)
        joints = pts[:n]
        e = (tip - joints) @ F_tip

        # friction (8.15) along the links beyond the entry channel
        friction = contact = 0.0
        ia = self._kin.i_alpha
        gradient = self._zero_q
        if cut.size:
            entry = sigma.min().item()
            speed = x[nq + ia].item()
            per_length = karnopp_friction(speed, 1.0, self._cn, self._bn, self._vs)
            lo = self._link_starts
            share = np.minimum(L, np.maximum(0.0, lo + L - np.maximum(entry, lo)))
            contact = sum(share.tolist())
            friction = per_length * contact
            g = (share[:, None] * dirs).ravel() @ jac[1:].reshape(2 * n, nq)
            tau_rest = tau_rest - per_length * g
            slope = self._bn + (self._cn / self._vs if abs(speed) < self._vs else 0.0)
            gradient = -slope * g
            # the friction turns with each link: ∂F_i/∂φ_i, φ_i depends on
            # the angles a ≤ i with unit slope
            turn = -(per_length * share)[:, None] * frames[:, 2:]
            per_link = np.matmul(turn[:, None, :], jac[1:])[:, 0]  # (n, nq)
            angle_part = angle_part + per_link.T @ self._link_angles
            # the contact length grows as the entry crossing σ_r* moves up
            # the needle: ∂σ/∂q = −d_c·J_c/(d_c·d_l) of the top shaft row
            # (only while the entry lies on the needle, where ∂share/∂σ = −1)
            if 0.0 <= entry < n * L:
                r = int(sigma.argmin())
                i = int(entry // L)
                h_i = jac[i + 1].T @ dirs[i]
                dsigma = -(dc[r] @ Jc[r]) / dd[r]
                stiffness += per_length * np.outer(h_i, dsigma)
            # geometric stiffness of the shaft rows' and the friction forces
            F_rows = -lam[n_stick:, None] * w
            p_rows = pts[link] + ell[:, None] * d_link
            on_link = self._joint_index <= link[:, None]  # (m_c, n): j ≤ l
            e += (
                ((p_rows * F_rows).sum(axis=1)[:, None] - F_rows @ joints.T) * on_link
            ).sum(axis=0)
            F_fric = -(per_length * share)[:, None] * dirs  # at node i + 1 of link i
            e += (
                ((F_fric * pts[1:]).sum(axis=1)[:, None] - F_fric @ joints.T)
                * self._on_own_link
            ).sum(axis=0)
        # the angle columns: tip and friction turning, geometric stiffness
        geometric = np.zeros((nq, self._angle_cols.size))
        geometric[self._angle_cols] = e[self._later_joint]
        stiffness[:, self._angle_index] += angle_part - geometric
        tau = tau_rest + tau_fe
        summary = np.array(
            [
                -tau[ia],
                friction,
                -(fx * d_list[0] + fy * d_list[1]),
                fx * n_list[0] + fy * n_list[1],
                contact,
                st.n_cut,
                st.stick,
                embedded,
            ]
        )
        return InteractionEvaluation(
            tau=tau,
            tau_rest=tau_rest,
            c=c,
            Gq=Gq,
            summary=summary,
            structure=st,
            lam=lam,
            sigma=sigma,
            tip=tip,
            heading=d_tip,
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
