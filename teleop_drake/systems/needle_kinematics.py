"""Planar kinematics of the RP2R needle: node positions, link frames, Jacobians (thesis §8.5).

The closed forms behind every kinematic quantity of the needle of
:mod:`teleop_drake.systems.needle` (its conventions: planar ``x``–``y``
motion, insertion along world ``−y`` at ``θ = 0``, link angles
``φ_k = θ + γ_1 + … + γ_{k−1}``, ``d(φ) = (sin φ, −cos φ)`` and
``n(φ) = (cos φ, sin φ)``), as :class:`NeedleKinematics` and per-quantity
functions. Numpy only; the functions accept ``float`` arrays and object
arrays of ``AutoDiffXd`` alike (used by
:class:`~teleop_drake.systems.node_spring_tissue.NodeSpringTissue` for
``Linearize``).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.5 eqs. (8.2)–(8.4) and
Fig. 8.4(a).
"""

import math

import numpy as np

from teleop_drake.systems.needle import needle_coordinate_names, validate_needle_config

__all__ = [
    "NeedleKinematics",
    "link_angles",
    "link_directions",
    "needle_base_position",
    "needle_kinematics",
    "needle_node_positions",
    "node_jacobians",
    "tip_pose",
]


class NeedleKinematics:
    """Planar kinematics of the needle: the one implementation of the closed forms.

    Every function of this module and the tissue interaction
    (:mod:`teleop_drake.systems.needle_tissue`) evaluate the needle through
    this class. :meth:`chain` gives the per-link closed forms as Python
    scalars (a few numpy calls whatever ``n_links``: on needles of a few
    links each numpy call costs more than the arithmetic), :meth:`frames`
    and :meth:`jacobians` as arrays; all accept ``float`` arrays and object
    arrays of ``AutoDiffXd`` alike (the dtype of ``q`` is kept).

    With ``φ_k = θ + γ_1 + … + γ_{k−1}``, ``d(φ) = (sin φ, −cos φ)``,
    ``n(φ) = (cos φ, sin φ)`` and ``S_k = L Σ_{j≤k} n(φ_j)`` (``S_0 = 0``),
    node ``k`` is at ``p_k = b + L Σ_{j≤k} d(φ_j)`` and its Jacobian column
    of angle ``a`` (``θ`` for ``a = 0``, ``γ_a`` otherwise) is ``S_k − S_a``
    for ``a < k`` and 0 otherwise; the column of ``α`` is ``(0, −1)``
    (``"PR"``) or ``d(θ)`` (``"RP"``, whose ``θ`` column adds ``α n(θ)``).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters; validated here.

    Attributes
    ----------
    n : int
        Number of links.
    L : float
        Link length (m).
    nq : int
        Number of generalized positions.
    i_alpha, i_theta : int
        Indices of ``α`` and ``θ`` in ``q`` (plant order).
    """

    def __init__(self, params):
        validate_needle_config(params)
        self.params = params
        self.n = int(params.n_links)
        self.L = float(params.link_length)
        self.nq = len(needle_coordinate_names(params))
        self.i_alpha, self.i_theta = (0, 1) if params.base_order == "PR" else (1, 0)
        self._pr = params.base_order == "PR"
        self._rigid = self.nq == 2
        n = self.n
        # angle a (0: θ, m ≥ 1: γ_m) and its column of q
        self._angle_cols = np.array(
            [self.i_theta] + list(range(2, self.nq)), dtype=np.intp
        )
        n_angles = self._angle_cols.size
        self._shape = (self.nq,)
        self._alpha_column = np.zeros((n + 1, 2, 1))
        self._alpha_column[:, 1, 0] = -1.0
        k, a = np.meshgrid(np.arange(n + 1), np.arange(n_angles), indexing="ij")
        self._below = (a < k).astype(float)[:, None, :]  # (n + 1, 1, n_angles)

    def _q(self, q):
        if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == self._shape:
            return q
        q = np.asarray(q)
        if q.shape != self._shape:
            raise ValueError(f"q must have shape ({self.nq},), got {q.shape}")
        return q if q.dtype == object else q.astype(float, copy=False)

    def angles(self, q):
        """Absolute link angles ``φ_k`` (rad), shape ``(n,)``."""
        q = self._q(q)
        if self._rigid:
            return np.full(self.n, q[self.i_theta], dtype=q.dtype)
        gammas = q[1:].copy()  # [·, γ_1, …, γ_{n−1}]
        gammas[0] = 0.0
        return np.add.accumulate(gammas) + q[self.i_theta]

    def chain(self, q):
        """The closed forms at ``q`` as Python scalars, over the links and nodes.

        Returns
        -------
        sin_phi, cos_phi : list, n each
            ``sin φ_k``, ``cos φ_k`` of each link.
        S_x, S_y : list, n + 1 each
            ``S_k = L Σ_{j<k} n(φ_j)`` (m), ``S_0 = 0``.
        p_x, p_y : list, n + 1 each
            Base and nodes, ``p_k = b + (S_{k,y}, −S_{k,x})`` (m); ``p_n`` is the tip.

        Scalars of the dtype of ``q`` (``float`` or ``AutoDiffXd``); a few
        numpy calls however many links, so the per-link arithmetic of small
        needles runs at Python-float speed.
        """
        values = self._q(q).tolist()
        alpha, theta = values[self.i_alpha], values[self.i_theta]
        n, L = self.n, self.L
        if self._rigid:
            phis = [theta] * n
        else:  # φ_k = θ + γ_1 + … + γ_k
            acc = 0.0
            phis = [acc + theta]
            for gamma in values[2:]:
                acc = acc + gamma
                phis.append(acc + theta)
        if type(theta) is float:  # Python floats: math (numpy for AutoDiffXd)
            sin_phi = [math.sin(p) for p in phis]
            cos_phi = [math.cos(p) for p in phis]
        else:
            sin_phi, cos_phi = np.sin(phis).tolist(), np.cos(phis).tolist()
        S_x, S_y = [0.0], [0.0]
        sum_c, sum_s = cos_phi[0], sin_phi[0]
        S_x.append(sum_c * L)
        S_y.append(sum_s * L)
        for k in range(1, n):
            sum_c = sum_c + cos_phi[k]
            sum_s = sum_s + sin_phi[k]
            S_x.append(sum_c * L)
            S_y.append(sum_s * L)
        if self._pr:  # b = (0, −α)
            p_x = S_y
            p_y = [-sx - alpha for sx in S_x]
        else:  # b = α d(θ)
            bx, by = alpha * np.sin(theta), -alpha * np.cos(theta)
            p_x = [sy + bx for sy in S_y]
            p_y = [-sx + by for sx in S_x]
        return sin_phi, cos_phi, S_x, S_y, p_x, p_y

    def frames(self, q):
        """``(points, frames, S)`` at ``q``.

        ``points`` (n + 1, 2): base, node 1, …, tip (m); ``frames`` (n, 4):
        ``[d, n]`` of each link; ``S`` (n + 1, 2): ``L Σ_{j≤k} n(φ_j)``
        (:meth:`chain` as arrays).
        """
        sin_phi, cos_phi, S_x, S_y, p_x, p_y = self.chain(q)
        points = np.array((p_x, p_y)).T.copy()
        frames = np.array((sin_phi, [-c for c in cos_phi], cos_phi, sin_phi)).T.copy()
        return points, frames, np.array((S_x, S_y)).T.copy()

    def base_xy(self, alpha, theta):
        """The needle base ``b`` (m) from the scalars ``α``, ``θ``: no link kinematics.

        ``(0, −α)`` for ``"PR"``; ``α d(θ) = (α sin θ, −α cos θ)`` for ``"RP"``.
        """
        if self._pr:
            return 0.0, -alpha
        return alpha * math.sin(theta), -alpha * math.cos(theta)

    def tip_and_base(self, q):
        """``(tip, tip direction, base)`` (m, unit vector, m), no Jacobians."""
        points, frames, _ = self.frames(q)
        return points[-1], frames[-1, :2], points[0]

    def jacobians(self, q, S=None):
        """``∂p_k/∂q`` of the base and every node, shape ``(n + 1, 2, nq)``.

        ``S`` of :meth:`frames` at the same ``q`` may be passed to save
        recomputing it.
        """
        q = self._q(q)
        if S is None:
            S = self.frames(q)[2]
        na = self._angle_cols.size
        # angle columns: S_k − S_a below the diagonal
        angles = (S[:, :, None] - S[:na].T) * self._below
        if self._pr:  # [α, angles…]; the α column is (0, −1)
            return np.concatenate((self._alpha_column, angles), axis=2)
        J = np.zeros((self.n + 1, 2, self.nq), dtype=q.dtype)
        J[:, :, self._angle_cols] = angles
        ia, it = self.i_alpha, self.i_theta
        alpha, theta = q[ia], q[it]
        s0, c0 = np.sin(theta), np.cos(theta)
        J[:, 0, ia] = s0
        J[:, 1, ia] = -c0
        J[:, 0, it] += alpha * c0
        J[:, 1, it] += alpha * s0
        return J


def needle_kinematics(params, q):
    """Base and node positions, link frames and Jacobians of the needle.

    :class:`NeedleKinematics` in one call, with the needle base as an extra
    "node 0".

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    points : ndarray, shape (n_links + 1, 2)
        World positions (m) of the base ``p_0`` and the nodes ``p_1 … p_n``
        (``p_n`` is the tip).
    directions : ndarray, shape (n_links, 2)
        ``d(φ_k)`` of each link.
    normals : ndarray, shape (n_links, 2)
        ``n(φ_k)`` of each link.
    jacobians : ndarray, shape (n_links + 1, 2, nq)
        ``∂p_k/∂q`` for the base and every node (``v = q̇``).
    """
    kin = NeedleKinematics(params)
    points, frames, S = kin.frames(q)
    return points, frames[:, :2], frames[:, 2:], kin.jacobians(q, S)


def link_angles(params, q):
    """Absolute angle of each link, ``φ_k = θ + γ_1 + … + γ_{k−1}`` (rad).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order
        (:func:`needle_coordinate_names`).

    Returns
    -------
    numpy.ndarray, shape (n_links,)
        Angles from world ``−y``, counter-clockwise about ``+z``.
    """
    return NeedleKinematics(params).angles(q)


def link_directions(params, q):
    """Unit vectors along and normal to each link.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    directions : numpy.ndarray, shape (n_links, 2)
        ``d(φ_k) = (sin φ_k, −cos φ_k)``, from the proximal to the distal
        end of link ``k`` (the insertion direction).
    normals : numpy.ndarray, shape (n_links, 2)
        ``n(φ_k) = (cos φ_k, sin φ_k) = ∂d/∂φ``: ``d`` turned by +90° about
        ``z``.
    """
    frames = NeedleKinematics(params).frames(q)[1]
    return frames[:, :2], frames[:, 2:]


def needle_base_position(params, q):
    """World position (m) of the needle base (proximal end of link 1).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (2,)
        ``(0, −α)`` for ``"PR"``; ``α d(θ)`` for ``"RP"`` (pivot at origin).
    """
    return NeedleKinematics(params).frames(q)[0][0]


def needle_node_positions(params, q):
    """World positions (m) of the distal end of every link (the nodes).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (n_links, 2)
        ``p_k = b + L Σ_{j≤k} d(φ_j)``; row ``n − 1`` is the tip. Equal to
        ``plant.CalcPointsPositions(node_frames[k], 0, world)[:2]``.
    """
    return NeedleKinematics(params).frames(q)[0][1:]


def tip_pose(params, q):
    """Planar pose of the needle tip.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(x (m), y (m), heading (rad))``; the heading is ``φ_n``, the
        angle of the last link from world ``−y``, counter-clockwise.
    """
    kin = NeedleKinematics(params)
    p = kin.frames(q)[0][-1]
    return np.array([p[0], p[1], kin.angles(q)[-1]])


def node_jacobians(params, q):
    """Translational Jacobians ``∂p_k/∂q`` of the nodes (equal to ``∂ṗ_k/∂v``).

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.

    Returns
    -------
    numpy.ndarray, shape (n_links, 2, nq)
        ``J[k]`` maps ``v`` to the world velocity of node ``k``; equal to
        the ``x``, ``y`` rows of ``CalcJacobianTranslationalVelocity`` with
        ``JacobianWrtVariable.kV``. Columns: ``∂/∂α`` is ``(0, −1)``
        (``"PR"``) or ``d(θ)`` (``"RP"``); ``∂/∂θ = L Σ_{j≤k} n(φ_j)``
        (``+ α n(θ)`` for ``"RP"``); ``∂/∂γ_m = L Σ_{m<j≤k} n(φ_j)``.
    """
    return NeedleKinematics(params).jacobians(q)[1:]
