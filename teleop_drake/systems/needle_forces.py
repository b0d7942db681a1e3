"""Force laws of the needle–tissue interaction: bevel tip, shaft friction, point forces.

The force sources of thesis §8.6.1 that act on the RP2R needle of
:mod:`teleop_drake.systems.needle`, as plain functions and their parameter
dataclasses (no Drake system here; the interaction that applies them is
:class:`~teleop_drake.systems.needle_tissue.NeedleTissueInteraction`):

* **bevel-tip forces** ``P`` (along the shaft) and ``Q`` (across it),
  eqs. (8.17)–(8.18), :func:`bevel_tip_forces` and :func:`tip_forces`;
* **shaft friction** ``F_f = (C_n + b_n α̇) d``, eq. (8.15), with Karnopp's
  stick band smoothed, :func:`shaft_friction_force`;
* the **generalized force** ``τ = J_pᵀ F`` of a world force on a point of a
  link, :func:`point_generalized_force`.

Sign conventions are those of :mod:`teleop_drake.systems.needle_tissue`:
``P`` acts on the tip along ``−d_tip`` (it resists insertion) and ``Q``
along ``side · n_tip``.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.6.1 eq. (8.15),
§8.6.3 eqs. (8.17)–(8.18) and Fig. 8.6; the bevel model is thesis ref.
[116] (Misra et al.), the simplified Karnopp friction thesis ref. [130].
D. Karnopp, "Computer simulation of stick-slip friction in mechanical
dynamic systems", J. Dyn. Syst. Meas. Control 107, 1985 (the stick band).
"""

import math
from dataclasses import dataclass

import numpy as np

from teleop_drake.systems.needle_kinematics import NeedleKinematics
from teleop_drake.validation import check_real

__all__ = [
    "TIP_KINDS",
    "BevelTipConfig",
    "ShaftFrictionConfig",
    "bevel_tip_forces",
    "karnopp_friction",
    "point_generalized_force",
    "shaft_friction_force",
    "tip_forces",
]

TIP_KINDS = ("bevel", "symmetric")
"""Tip geometries of :class:`BevelTipConfig`."""


def bevel_tip_forces(KT, a, b, bevel_angle, beta):
    """Asymmetric bevel-tip forces ``P`` (along the shaft) and ``Q`` (across it).

    Eqs. (8.17)–(8.18), the macroscopic model of Misra et al. (thesis ref.
    [116]): triangular loads on the bevel edge ``b`` and on the edge ``a``,

    .. math::

        P = \\frac{K_T b^2}{2} \\sin λ \\,
            \\frac{\\tan λ - \\tan β}{1 + \\tan λ \\tan β}
          = \\frac{K_T b^2}{2} \\sin λ \\tan(λ - β),

        Q = \\frac{K_T b^2}{2} \\cos λ \\tan(λ - β)
            - \\frac{K_T a^2}{2} \\tan β .

    The first terms are the components, along and across the shaft, of the
    load on the bevel face (whose normal is tilted by ``λ`` from the shaft's
    normal); the second term of ``Q`` is the opposing load on edge ``a``.
    ``K_T`` (N/m²) times an area (m²) is a force (N). The printed fractions
    are read as ``(K_T b²/2) · sin λ`` (not ``K_T b² / (2 sin λ)``): the same
    layout as the edge-a term ``(K_T a²/2) tan β``, and the only reading in
    which ``P`` and ``Q``'s first term are the two components of one face
    load (``P/Q_face = tan λ``).

    Parameters
    ----------
    KT : float
        Tissue/needle constant ``K_T`` (N/m²), finite and ≥ 0. The thesis
        quotes ~4e3 to ~13e3 N/m² for gels (§8.6.3).
    a : float
        Length of the tip edge ``a`` (m), finite and ≥ 0 (Fig. 8.6).
    b : float
        Length of the bevel edge ``b`` (m), finite and ≥ 0 (Fig. 8.6).
    bevel_angle : float
        Bevel angle ``λ`` (rad), in the open interval (0, π/2).
    beta : float
        Angle ``β`` (rad) set by the acting point of the driving force, in
        ``[0, λ]`` (the thesis quotes ``β/λ`` ≈ 0.03–0.3). ``β > λ`` would
        make ``P < 0``, a tip pulled into the tissue, and is rejected.

    Returns
    -------
    P : float
        Axial tip force (N), ≥ 0; it resists insertion.
    Q : float
        Lateral tip force (N); positive pushes the tip towards the bevel's
        sharp point (see the module conventions for the side).

    Raises
    ------
    ValueError
        A parameter outside its range (the message names it).
    """
    KT = check_real("KT", KT, low=0.0, unit="N/m²")
    a = check_real("a", a, low=0.0, unit="m")
    b = check_real("b", b, low=0.0, unit="m")
    lam = check_real("bevel_angle", bevel_angle, unit="rad")
    if not 0.0 < lam < 0.5 * math.pi:
        raise ValueError(f"bevel_angle must lie in (0, π/2) rad; got {bevel_angle!r}")
    beta = check_real("beta", beta, low=0.0, unit="rad")
    if beta > lam:
        raise ValueError(
            f"beta must lie in [0, bevel_angle] = [0, {lam!r}] rad; got {beta!r}"
        )
    face = 0.5 * KT * b * b * math.tan(lam - beta)
    P = face * math.sin(lam)
    Q = face * math.cos(lam) - 0.5 * KT * a * a * math.tan(beta)
    return P, Q


def shaft_friction_force(
    insertion_speed,
    contact_length,
    static_coefficient,
    viscous_coefficient,
    stick_velocity,
):
    """Shaft friction magnitude along the needle, eq. (8.15) with a smoothed stick band.

    .. math::

        F_f = \\bigl(C_n\\,\\mathrm{sat}(α̇ / v_s) + b_n α̇\\bigr)\\, d,
        \\qquad \\mathrm{sat}(x) = \\max(-1, \\min(1, x)).

    For insertion faster than ``v_s`` this is exactly (8.15),
    ``F_f = (C_n + b_n α̇) d``. For withdrawal faster than ``v_s`` it is its
    mirror image, ``−(C_n + b_n |α̇|) d`` (friction opposes the motion; the
    thesis states (8.15) for insertion only). Inside Karnopp's stick band
    ``|α̇| < v_s`` the Coulomb part ramps linearly through zero instead of
    holding the needle exactly: the law stays continuous (Lipschitz, with
    slope ``(C_n/v_s + b_n) d``), so an error-controlled integrator needs no
    event at ``α̇ = 0``. The price is a slow creep under a force below
    ``C_n d``.

    Parameters
    ----------
    insertion_speed : float
        ``α̇`` (m/s), positive into the tissue.
    contact_length : float
        ``d`` (m), ≥ 0: length of needle inside the tissue.
    static_coefficient : float
        ``C_n`` (N/m), ≥ 0: Coulomb friction per unit contact length.
    viscous_coefficient : float
        ``b_n`` (N·s/m²), ≥ 0: viscous friction per unit length and speed.
    stick_velocity : float
        ``v_s`` (m/s), ≥ 0: half-width of the stick band; 0 gives the
        discontinuous ``C_n sign(α̇)`` (with ``F_f(0) = 0``).

    Returns
    -------
    float
        ``F_f`` (N): positive resists insertion (acts along ``−d`` of each
        link inside the tissue).
    """
    v = check_real("insertion_speed", insertion_speed, unit="m/s")
    d = check_real("contact_length", contact_length, low=0.0, unit="m")
    cn = check_real("static_coefficient", static_coefficient, low=0.0, unit="N/m")
    bn = check_real("viscous_coefficient", viscous_coefficient, low=0.0, unit="N·s/m²")
    vs = check_real("stick_velocity", stick_velocity, low=0.0, unit="m/s")
    return karnopp_friction(v, d, cn, bn, vs)


def karnopp_friction(v, d, cn, bn, vs):
    """Unchecked kernel of :func:`shaft_friction_force` (same arguments, same result).

    For inner loops whose arguments were validated once (the interaction's
    parameters); returns ``(C_n sat(v / v_s) + b_n v) d`` (N).
    """
    if vs > 0.0:
        sat = min(1.0, max(-1.0, v / vs))
    else:
        sat = float(np.sign(v))
    return (cn * sat + bn * v) * d


@dataclass
class BevelTipConfig:
    """Needle tip geometry and its tissue constant (thesis §8.6.3, Fig. 8.6).

    The thesis gives ``K_T`` ≈ 4–13 kN/m² and ``β/λ`` ≈ 0.03–0.3 (from
    [116]) and no needle dimensions. The defaults are mid-range values for
    the 0.9 mm wire of :class:`~teleop_drake.systems.needle.NeedleConfig`
    with a 30° bevel: face length ``b = D / sin λ = 1.8 mm``.

    Attributes
    ----------
    kind : str
        ``"bevel"`` (eqs. (8.17)–(8.18)) or ``"symmetric"`` (same ``P``,
        ``Q = 0``).
    tip_stiffness : float
        ``K_T`` (N/m²), ≥ 0.
    edge_a : float
        Edge ``a`` (m), ≥ 0.
    edge_b : float
        Bevel edge ``b`` (m), ≥ 0.
    bevel_angle : float
        ``λ`` (rad), in (0, π/2).
    acting_angle : float
        ``β`` (rad), in [0, λ].
    side : int
        ``+1``: the lateral force acts along the tip's left normal ``+n``
        (towards world ``+x`` at ``θ = 0``); ``−1``: along ``−n``.
    """

    kind: str = "bevel"  # "bevel" | "symmetric"
    tip_stiffness: float = 8.0e3  # N/m², §8.6.3: ~4e3–13e3
    edge_a: float = 0.5e-3  # m
    edge_b: float = 1.8e-3  # m, 0.9 mm / sin 30°
    bevel_angle: float = math.pi / 6  # rad (30°)
    acting_angle: float = 0.1 * math.pi / 6  # rad, β/λ = 0.1 (§8.6.3: 0.03–0.3)
    side: int = 1  # +1: Q along +n (world +x at θ = 0), −1: along −n


@dataclass
class ShaftFrictionConfig:
    """Parameters of the shaft friction (8.15) (thesis §8.6.1).

    The thesis prints no values ("realistic system parameters [73]"). The
    defaults give 0.08 N of Coulomb friction at 40 mm depth and a viscous
    part of 0.008 N at 10 mm/s: the total insertion force must stay well
    below the ~0.1–0.3 N at which the thesis's flexible needle
    (``kb = 5e-3 N·m/rad`` on 50 mm links) buckles outside the tissue.

    Attributes
    ----------
    static_coefficient : float
        ``C_n`` (N/m), ≥ 0.
    viscous_coefficient : float
        ``b_n`` (N·s/m²), ≥ 0.
    stick_velocity : float
        ``v_s`` (m/s), > 0: half-width of the smoothed Karnopp stick band.
    """

    static_coefficient: float = 2.0  # N/m
    viscous_coefficient: float = 20.0  # N·s/m²
    stick_velocity: float = 1e-3  # m/s


def tip_forces(tip):
    """``(P, Q)`` of a tip: (8.17)–(8.18) for a bevel, ``(P, 0)`` for a symmetric tip.

    Parameters
    ----------
    tip : BevelTipConfig
        Tip geometry; validated here.

    Returns
    -------
    P : float
        Axial force (N), ≥ 0, resisting insertion.
    Q : float
        Lateral force (N) along ``side · n_tip`` (0 for a symmetric tip).
    """
    if tip.kind not in TIP_KINDS:
        raise ValueError(f"tip.kind must be one of {TIP_KINDS}; got {tip.kind!r}")
    if tip.side not in (1, -1):
        raise ValueError(f"tip.side must be +1 or -1; got {tip.side!r}")
    P, Q = bevel_tip_forces(
        tip.tip_stiffness, tip.edge_a, tip.edge_b, tip.bevel_angle, tip.acting_angle
    )
    return P, (Q if tip.kind == "bevel" else 0.0)


def point_generalized_force(params, q, link, distance, force):
    """Generalized force ``τ = J_pᵀ F`` of a world force on a point of a link.

    The point is on link ``link`` (0-based) at ``distance`` from its
    proximal end along its axis, ``p = p_{k−1} + distance · d_k``; its
    Jacobian is ``J_p = (1 − distance/L) J_{k−1} + (distance/L) J_k`` (exact:
    the link is rigid). This is the mapping the interaction uses for every
    tissue force; it equals Drake's result for the same force applied as an
    ``ExternallyAppliedSpatialForce`` at ``p_BoBq_B = [0, −distance, 0]`` of
    ``link_bodies[link]``.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    q : array_like, shape (nq,)
        Generalized positions in the plant's order.
    link : int
        Link index, ``0 … n_links − 1``.
    distance : float
        Distance (m) from the link's proximal end (any real: the axis line).
    force : array_like, shape (2,)
        World force (N) in the ``x``–``y`` plane.

    Returns
    -------
    ndarray, shape (nq,)
        ``τ`` (N for ``α``, N·m for the angles).
    """
    model = NeedleKinematics(params)
    link = int(link)
    if not 0 <= link < model.n:
        raise ValueError(f"link must be in [0, {model.n - 1}]; got {link}")
    ell = check_real("distance", distance, unit="m")
    F = np.asarray(force, dtype=float)
    if F.shape != (2,) or not np.all(np.isfinite(F)):
        raise ValueError(f"force must be two finite numbers (N); got {force!r}")
    jac = model.jacobians(q)
    r = ell / model.L
    J = (1.0 - r) * jac[link] + r * jac[link + 1]
    return J.T @ F
