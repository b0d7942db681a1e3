"""Pose sensor and tip-targeting controller of the needle insertion (thesis §8.6–§8.7).

* :class:`NeedlePoseSensor`: the planar tip and base poses from the plant
  state (pure kinematics, :class:`~teleop_drake.systems.needle_kinematics.NeedleKinematics`);
* :class:`TipTargetingController`: the sampled insertion-speed and
  base-rotation PD that drives ``[F_in, τ_in]`` of eq. (8.19), a sampler and
  zero-order hold in one discrete block.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §8.6.1 (the force along
and the torque about the needle base), §8.7 eq. (8.19).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

from teleop_drake.systems.needle_kinematics import NeedleKinematics
from teleop_drake.validation import check_real

__all__ = [
    "NeedlePoseSensor",
    "TipTargetingController",
    "TipTargetingConfig",
]


class NeedlePoseSensor(LeafSystem):
    """Planar poses of the needle tip and base from the plant state.

    Ports
    -----
    * input ``needle_state`` (2 nq): ``[q, v]`` in the plant's order.
    * output ``tip_pose`` (3): ``[x (m), y (m), heading φ_n (rad)]``, as
      :func:`~teleop_drake.systems.needle_kinematics.tip_pose`.
    * output ``base_pose`` (3): ``[x (m), y (m), θ (rad)]`` of the needle
      base (proximal end of link 1) and the base rotation.

    Both outputs have direct feedthrough from the input (pure kinematics).

    Parameters
    ----------
    needle : NeedleConfig
        Needle parameters.
    """

    def __init__(self, needle):
        super().__init__()
        self._kin = NeedleKinematics(needle)
        nq = self._kin.nq
        self._input = self.DeclareVectorInputPort("needle_state", 2 * nq)
        self._tip = self.DeclareVectorOutputPort("tip_pose", 3, self.CalcTipPose)
        self._base = self.DeclareVectorOutputPort("base_pose", 3, self.CalcBasePose)

    def get_needle_state_input_port(self):
        """Return the ``needle_state`` input port."""
        return self._input

    def get_tip_pose_output_port(self):
        """Return the ``tip_pose`` output port."""
        return self._tip

    def get_base_pose_output_port(self):
        """Return the ``base_pose`` output port."""
        return self._base

    def tip_pose_of(self, q):
        """``[x (m), y (m), φ_n (rad)]`` of the tip at positions ``q`` (the ``tip_pose`` output)."""
        tip, d, _ = self._kin.tip_and_base(q)
        (x, y), (dx, dy) = tip.tolist(), d.tolist()
        return [x, y, math.atan2(dx, -dy)]

    def base_pose_of(self, q):
        """``[x (m), y (m), θ (rad)]`` of the base at positions ``q`` (the ``base_pose`` output)."""
        theta = float(q[self._kin.i_theta])
        return [*self._kin.base_xy(float(q[self._kin.i_alpha]), theta), theta]

    def CalcTipPose(self, context, output):
        """Output ``[x, y, φ_n]`` of the tip."""
        output.SetFromVector(
            self.tip_pose_of(self._input.Eval(context)[: self._kin.nq])
        )

    def CalcBasePose(self, context, output):
        """Output ``[x, y, θ]`` of the base (no link kinematics needed)."""
        output.SetFromVector(self.base_pose_of(self._input.Eval(context)))


@dataclass
class TipTargetingConfig:
    """Gains of :class:`TipTargetingController` (SI units).

    The defaults hold the 0.2 kg carriage of
    :class:`~teleop_drake.systems.needle.NeedleConfig` on a 10 mm/s ramp
    (``ω ≈ 100 rad/s``, ``ζ ≈ 1``). The base-angle PD is sampled, so its
    gains are bounded by the *lightest* inertia it can excite: above the
    pseudo-joint frequencies the base rotates link 1 alone,
    ``I_1 = m L² = 6.25e-7 kg·m²``, and a held velocity feedback on an
    inertia is stable only for ``b_θ T / I_1 < 2``, i.e.
    ``b_θ < 1.25e-3 N·m·s/rad`` at 1 kHz (``b_θ = 3e-3`` diverges on the
    first tissue contact; the default is 2e-4), and ``k_θ = 0.05 N·m/rad``
    keeps ``ω T = √(k_θ/I_1) T ≈ 0.28``. The base is still ten times stiffer
    than one pseudo joint (``k_b = 5e-3``).

    Attributes
    ----------
    time_step : float
        Controller period ``T`` (s), > 0 (1 kHz).
    insertion_speed : float
        Commanded insertion speed ``v_ref`` (m/s), ≥ 0.
    insertion_depth : float
        Stroke (m), ≥ 0: the reference ramp stops at ``α_0 + insertion_depth``.
    withdrawal_depth : float
        Retraction (m), ≥ 0, after the stroke: the reference then ramps back
        at ``insertion_speed`` to ``α_0 + insertion_depth − withdrawal_depth``
        and stops (default 0: no withdrawal).
    position_gain : float
        ``k_α`` (N/m), ≥ 0, on the ramp error ``α_ref − α``.
    velocity_gain : float
        ``b_α`` (N·s/m), ≥ 0, on the speed error ``v_ref − α̇``.
    max_force : float
        ``|F_in|`` limit (N), > 0.
    angle_gain : float
        ``k_θ`` (N·m/rad), ≥ 0, of the base-angle PD.
    angle_damping : float
        ``b_θ`` (N·m·s/rad), ≥ 0.
    steering_gain : float
        ``k_ψ`` (rad/rad), finite, either sign: base-angle reference per
        radian of tip heading error towards the target, added to the aim
        (class docstring; default 0: aim only).
    max_steering_angle : float
        ``|θ_ref|`` limit (rad), ≥ 0.
    target : list of float
        Target ``[x, y]`` (m) in the world frame.
    """

    time_step: float = 1e-3  # s
    insertion_speed: float = 0.01  # m/s
    insertion_depth: float = 0.05  # m
    withdrawal_depth: float = 0.0  # m, pulled back after the stroke
    position_gain: float = 2000.0  # N/m
    velocity_gain: float = 40.0  # N·s/m
    max_force: float = 2.0  # N
    angle_gain: float = 0.05  # N·m/rad
    angle_damping: float = 2e-4  # N·m·s/rad
    steering_gain: float = 0.0  # rad/rad
    max_steering_angle: float = 0.1  # rad
    target: list[float] = field(default_factory=lambda: [0.0, -0.21])  # m


def _check_controller(p):
    time_step = check_real("time_step", p.time_step, low=0.0, strict=True, unit="s")
    out = {"time_step": time_step}
    for name, unit in (
        ("insertion_speed", "m/s"),
        ("insertion_depth", "m"),
        ("withdrawal_depth", "m"),
        ("position_gain", "N/m"),
        ("velocity_gain", "N·s/m"),
        ("angle_gain", "N·m/rad"),
        ("angle_damping", "N·m·s/rad"),
        ("max_steering_angle", "rad"),
    ):
        out[name] = check_real(name, getattr(p, name), low=0.0, unit=unit)
    out["steering_gain"] = check_real("steering_gain", p.steering_gain, unit="rad/rad")
    out["max_force"] = check_real(
        "max_force", p.max_force, low=0.0, strict=True, unit="N"
    )
    target = np.asarray(p.target, dtype=float)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(
            f"target must be two finite numbers [x, y] (m); got {p.target!r}"
        )
    out["target"] = target
    return out


class TipTargetingController(LeafSystem):
    """Sampled insertion-speed and base-rotation PD steering the tip towards a target.

    A discrete system with period ``T``: at ``t_k = k T`` it samples the
    needle state and sets the actuation held over ``[t_k, t_{k+1})`` (a
    sampler and zero-order hold in one block; the output is the state):

    .. math::

        α_{ref} &= α_0 + \\min(v_{ref} t_k,\\ D)
                   - \\mathrm{clip}(v_{ref} t_k - D,\\ 0,\\ W), \\qquad
        v_k = \\pm v_{ref}\\ \\text{while a ramp runs, else } 0,

        F_{in,k} &= \\mathrm{clip}\\bigl(k_α (α_{ref} − α_k) + b_α (v_k − α̇_k),
                    \\ ±F_{max}\\bigr),

        θ_{ref,k} &= \\mathrm{clip}\\bigl(ψ_{aim} + k_ψ\\, e_ψ,\\ ±θ_{max}\\bigr),

        ψ_{aim} &= \\mathrm{atan2}(Δx_b, −Δy_b), \\quad
        e_ψ = \\mathrm{wrap}\\bigl(\\mathrm{atan2}(Δx, −Δy) − φ_{n,k}\\bigr),

        τ_{in,k} &= k_θ (θ_{ref,k} − θ_k) − b_θ θ̇_k,

    with ``D`` and ``W`` the insertion and withdrawal depths, ``Δ_b`` and
    ``Δ`` the target minus the base and minus the tip, and
    ``φ_n`` the tip heading (angles from −y, counter-clockwise). ``ψ_aim``
    points the straight needle's axis at the target (the steering proper);
    ``k_ψ e_ψ`` adds optional feedback of the tip heading error. Mind its
    sign: once the needle is in the tissue it pivots about the entry point,
    so turning the base clockwise turns the embedded tip counter-clockwise —
    a positive ``k_ψ`` then *increases* the error, and strong feedback bends
    the needle into an S through centimetres of (linear!) tissue. Tip
    feedback stops (``e_ψ = 0``) once the tip is level with or below the
    target. A target on the insertion line (the default) gives
    ``θ_ref = 0``: the base is held straight.

    Ports
    -----
    * input ``needle_state`` (2 nq): the plant state ``[q, v]``.
    * output ``actuation`` (2): ``[F_in (N), τ_in (N·m)]`` held since the last
      tick (the discrete state; 0 before the tick at ``t = 0``, which the
      Simulator runs first, so ``u(0) = u_0``).

    Parameters
    ----------
    needle : NeedleConfig
        Needle parameters (kinematics).
    params : TipTargetingConfig
        Gains, ramp and target.
    initial_insertion : float
        ``α_0`` (m), the insertion coordinate at ``t = 0``.
    """

    def __init__(self, needle, params, initial_insertion=0.0):
        super().__init__()
        self._p = _check_controller(params)
        self._alpha0 = check_real("initial_insertion", initial_insertion, unit="m")
        self._target = tuple(self._p["target"].tolist())  # m
        self._kin = NeedleKinematics(needle)
        nq = self._kin.nq
        self._input = self.DeclareVectorInputPort("needle_state", 2 * nq)
        self._u = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._p["time_step"], offset_sec=0.0, update=self.Update
        )
        self._output = self.DeclareStateOutputPort("actuation", self._u)

    def get_needle_state_input_port(self):
        """Return the ``needle_state`` input port."""
        return self._input

    def get_actuation_output_port(self):
        """Return the ``actuation`` output port ``[F_in, τ_in]``."""
        return self._output

    def command(self, t, x):
        """The command ``[F_in, τ_in]`` for a sample ``x = [q, v]`` at time ``t``.

        Parameters
        ----------
        t : float
            Sample time ``t_k`` (s).
        x : array_like, shape (2 nq,)
            Plant state ``[q, v]``.

        Returns
        -------
        ndarray, shape (2,)
            ``[F_in (N), τ_in (N·m)]`` (class equations).
        """
        return np.array(self._command(t, np.asarray(x, dtype=float).tolist()))

    def _command(self, t, values):
        """:meth:`command` on the state as a list of Python floats (the same IEEE
        arithmetic as numpy scalars, cheaper); returns ``[F_in, τ_in]``."""
        p, kin = self._p, self._kin
        alpha, theta = values[kin.i_alpha], values[kin.i_theta]
        alpha_dot, theta_dot = (
            values[kin.nq + kin.i_alpha],
            values[kin.nq + kin.i_theta],
        )
        speed = p["insertion_speed"]
        ramp = speed * t
        depth, back = p["insertion_depth"], p["withdrawal_depth"]
        if ramp < depth:
            alpha_ref, v_ref = self._alpha0 + ramp, speed
        elif ramp - depth < back:
            alpha_ref, v_ref = self._alpha0 + 2.0 * depth - ramp, -speed
        else:
            alpha_ref, v_ref = self._alpha0 + depth - back, 0.0
        f_in = p["position_gain"] * (alpha_ref - alpha) + p["velocity_gain"] * (
            v_ref - alpha_dot
        )
        f_in = min(p["max_force"], max(-p["max_force"], f_in))
        base_x, base_y = kin.base_xy(alpha, theta)
        target_x, target_y = self._target
        aim_x, aim_y = target_x - base_x, target_y - base_y
        theta_ref = math.atan2(aim_x, -aim_y) if -aim_y > 0.0 else 0.0
        if p["steering_gain"] != 0.0:  # the tip only for its heading error
            tip, d, _ = (a.tolist() for a in kin.tip_and_base(values[: kin.nq]))
            delta_x, delta_y = target_x - tip[0], target_y - tip[1]
            if -delta_y > 0.0:
                err = math.atan2(delta_x, -delta_y) - math.atan2(d[0], -d[1])
                err = (err + math.pi) % (2.0 * math.pi) - math.pi
                theta_ref += p["steering_gain"] * err
        lim = p["max_steering_angle"]
        theta_ref = min(lim, max(-lim, theta_ref))
        tau = p["angle_gain"] * (theta_ref - theta) - p["angle_damping"] * theta_dot
        return [f_in, tau]

    def Update(self, context, discrete_state):
        """The tick at ``t_k``: sample, compute :meth:`command`, hold."""
        discrete_state.get_mutable_vector(self._u).SetFromVector(
            self._command(context.get_time(), self._input.Eval(context).tolist())
        )
