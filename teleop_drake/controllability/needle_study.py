"""The needle controllability study of §8.7.2, used by the ch8 experiment.

:func:`needle_controllability_study` analyses the RP2R plant of
:mod:`teleop_drake.systems.needle` with linear node springs as the tissue
(:class:`~teleop_drake.systems.node_spring_tissue.NodeSpringTissue`) at an operating
point and one-at-a-time deviations, with the linear
(:mod:`~teleop_drake.controllability.linear`) and nonlinear
(:mod:`~teleop_drake.controllability.brackets`,
:mod:`~teleop_drake.controllability.control_affine`) tools.

What the study finds at the §8.7.2 operating point is stated, computed, by
the claims ``ch8.rigid_controllable``, ``ch8.flexible_linear_rank``,
``ch8.flexible_nonlinear_rank`` and ``ch8.controllability_condition_number``
of ``experiments/ch8_needle_insertion.py``, and asserted by
``tests/test_controllability.py``. One structural fact shapes the nonlinear
part: for any mechanical system whose input fields are ``(0, M⁻¹(q) B)``,
the columns ``[g1, g2]`` and ``[g1, [g1, g2]]`` of the CNL matrix (8.23)
vanish identically (``g_1`` has no ``q`` part and ``g_2`` depends only on
``q``), so (8.23) has rank ≤ 6 < 8 at every state; the study therefore also
evaluates the order-3 accessibility distribution
``[g, ad_f g, ad_f² g, ad_f³ g]``.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import (
    FirstOrderTaylorApproximation,
    IsControllable,
    LinearSystem,
)

from teleop_drake.controllability.brackets import (
    AccessibilityReport,
    accessibility_report,
)
from teleop_drake.controllability.control_affine import (
    ControlAffineModel,
    accessibility_fields,
    thesis_cnl_fields,
)
from teleop_drake.controllability.linear import (
    LinearControllabilityReport,
    balance_pair,
    linear_controllability_report,
)
from teleop_drake.controllability.symbolic import (
    RigidNeedleSymbolicResult,
    rigid_needle_symbolic_controllability,
)
from teleop_drake.diagrams.needle_spring_tissue import MakeNeedleSpringTissueDiagram
from teleop_drake.systems.needle import NeedleConfig, needle_coordinate_names
from teleop_drake.systems.needle_kinematics import needle_node_positions

__all__ = [
    "DEFAULT_DEVIATIONS",
    "CharacteristicScales",
    "NeedleControllabilityPoint",
    "NeedleControllabilityStudy",
    "NeedleOperatingPoint",
    "needle_characteristic_scales",
    "needle_controllability_study",
]


# The needle study (§8.7.2)
# ----------------------------------------------------------------------------


@dataclass
class CharacteristicScales:
    """Characteristic magnitudes used to nondimensionalise the needle.

    Attributes
    ----------
    length : float
        ``ℓ`` (m): the link length ``L``.
    mass : float
        ``μ`` (kg): the link mass ``m`` (the masses that carry the springs).
    time : float
        ``τ`` (s): ``√(μ/k)`` with ``k`` the stiffest spring on a link mass
        (the tissue ``k`` or the bending ``kb/L²``): the fastest physical
        time scale, so that the nondimensional ``‖τ A‖`` is O(1)
        (``τ = 0.16 ms`` for 10 kN/m).

    Notes
    -----
    The force scale ``μ ℓ/τ² = k ℓ`` is the spring force for a displacement
    of one link length (500 N for 10 kN/m and 50 mm); torques scale with
    ``k ℓ²``. Angles are already dimensionless (1 rad).
    """

    length: float
    mass: float
    time: float

    @property
    def force(self):
        """Force scale ``μ ℓ/τ²`` (N)."""
        return self.mass * self.length / self.time**2

    def state_scale(self, params):
        """Per-state magnitudes ``[q, v]`` in the plant's order.

        Parameters
        ----------
        params : NeedleConfig
            For the coordinate order.

        Returns
        -------
        numpy.ndarray, shape (2 nq,)
            ``ℓ`` for ``α``, 1 rad for angles; ``ℓ/τ`` and ``1/τ`` for the
            velocities.
        """
        q = np.array(
            [
                self.length if c == "alpha" else 1.0
                for c in needle_coordinate_names(params)
            ]
        )
        return np.r_[q, q / self.time]

    def input_scale(self):
        """``[μ ℓ/τ² (N), μ ℓ²/τ² (N·m)]`` for ``[F_in, τ_in]``."""
        return np.array([self.force, self.force * self.length])


def needle_characteristic_scales(params, tissue_stiffness):
    """The :class:`CharacteristicScales` of a needle in a spring tissue.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters.
    tissue_stiffness : float
        Largest node spring (N/m), ≥ 0.

    Returns
    -------
    CharacteristicScales
        ``ℓ = L``, ``μ = m``, ``τ = √(m / max(k, kb/L²))``.
    """
    k = max(float(tissue_stiffness), params.bending_stiffness / params.link_length**2)
    return CharacteristicScales(
        length=params.link_length,
        mass=params.link_mass,
        time=float(np.sqrt(params.link_mass / k)),
    )


@dataclass
class NeedleOperatingPoint:
    """A state and input of the RP2R needle (thesis order; SI units).

    The defaults are the §8.7.2 point ``[2 cm, π/4 rad, 0, 0, 0.2 cm/s,
    0.04 rad/s, 0, 0]`` with zero input.

    Attributes
    ----------
    alpha : float
        ``α`` (m).
    theta : float
        ``θ`` (rad).
    gamma : tuple of float
        ``γ_1 …`` (rad), one per pseudo joint.
    alpha_dot : float
        ``α̇`` (m/s).
    theta_dot : float
        ``θ̇`` (rad/s).
    gamma_dot : tuple of float
        ``γ̇_1 …`` (rad/s).
    insertion_force : float
        ``F_in`` (N) of the linearization (enters ``A`` via ``∂g/∂x u``, (8.25)).
    insertion_torque : float
        ``τ_in`` (N·m).
    """

    alpha: float = 0.02  # m, §8.7.2
    theta: float = np.pi / 4  # rad, §8.7.2
    gamma: tuple = (0.0, 0.0)  # rad, §8.7.2
    alpha_dot: float = 0.002  # m/s, §8.7.2 (0.2 cm/s)
    theta_dot: float = 0.04  # rad/s, §8.7.2
    gamma_dot: tuple = (0.0, 0.0)  # rad/s, §8.7.2
    insertion_force: float = 0.0  # N
    insertion_torque: float = 0.0  # N·m

    def state(self, params):
        """The plant state ``[q, v]`` in the plant's order.

        Parameters
        ----------
        params : NeedleConfig
            For the coordinate order and the number of pseudo joints.

        Returns
        -------
        numpy.ndarray, shape (2 nq,)
            Positions then velocities.
        """
        names = needle_coordinate_names(params)
        n_pseudo = len(names) - 2
        if len(self.gamma) < n_pseudo or len(self.gamma_dot) < n_pseudo:
            raise ValueError(f"gamma and gamma_dot need {n_pseudo} entries")
        pos = {"alpha": self.alpha, "theta": self.theta}
        vel = {"alpha": self.alpha_dot, "theta": self.theta_dot}
        for k in range(n_pseudo):
            pos[f"gamma{k + 1}"] = self.gamma[k]
            vel[f"gamma{k + 1}"] = self.gamma_dot[k]
        return np.array([pos[c] for c in names] + [vel[c] for c in names])

    def input(self):
        """``[F_in, τ_in]`` (N, N·m)."""
        return np.array([self.insertion_force, self.insertion_torque])


@dataclass
class NeedleControllabilityPoint:
    """Controllability results at one state of the needle.

    Attributes
    ----------
    label : str
        E.g. ``"nominal"`` or ``"theta=0"``.
    state : numpy.ndarray, shape (2 nq,)
        Plant-order ``[q, v]``.
    input : numpy.ndarray, shape (2,)
        ``[F_in, τ_in]`` of the linearization.
    tissue_stiffness : float
        ``k`` (N/m) used.
    bending_stiffness : float
        ``kb`` (N·m/rad) used.
    linear : LinearControllabilityReport
        Of ``FirstOrderTaylorApproximation`` at ``(state, input)``.
    drake_is_controllable : bool
        ``pydrake.systems.primitives.IsControllable`` of the raw pair.
    cnl : AccessibilityReport
        The thesis's CNL (8.23) at ``state``, drift ``f = ẋ(x, 0)``.
    accessibility : AccessibilityReport
        ``[g, ad_f g, ad_f² g, ad_f³ g]`` at ``state``, same drift.
    """

    label: str
    state: np.ndarray
    input: np.ndarray
    tissue_stiffness: float
    bending_stiffness: float
    linear: LinearControllabilityReport
    drake_is_controllable: bool
    cnl: AccessibilityReport
    accessibility: AccessibilityReport

    def summary(self):
        """One flat dict of the headline numbers (for tables and claims).

        Returns
        -------
        dict
            ``raw_rank`` (``numpy.linalg.matrix_rank`` of the raw Kalman
            matrix), ``matlab_rank`` and ``raw_cond`` (MATLAB tolerance),
            ``drake_is_controllable``, ``scaled_*`` and ``balanced_*`` rank
            and condition number, ``staircase_raw``/``staircase_scaled``,
            ``pbh_min_sigma`` and its ``pbh_eigenvalue`` (1/s),
            ``distance_to_uncontrollability`` (relative), and the MATLAB,
            scaled, balanced and certified ranks of the CNL (8.23) and of the
            order-3 accessibility matrix.
        """
        lin = self.linear
        sigma, lam = lin.pbh.min_sigma
        return {
            "label": self.label,
            "raw_rank": lin.kalman_raw.numpy_rank,
            "matlab_rank": lin.kalman_raw.rank,
            "raw_cond": lin.kalman_raw.condition_number,
            "drake_is_controllable": self.drake_is_controllable,
            "scaled_rank": lin.kalman_scaled.rank,
            "scaled_cond": lin.kalman_scaled.condition_number,
            "balanced_rank": lin.kalman_balanced.rank,
            "balanced_cond": lin.kalman_balanced.condition_number,
            "staircase_raw": lin.staircase_raw,
            "staircase_scaled": lin.staircase_scaled,
            "pbh_min_sigma": sigma,
            "pbh_eigenvalue": lam,
            "distance_to_uncontrollability": lin.distance,
            "cnl_matlab_rank": self.cnl.raw.rank,
            "cnl_scaled_rank": self.cnl.scaled.rank,
            "cnl_certified_rank": self.cnl.certified_rank,
            "accessibility_matlab_rank": self.accessibility.raw.rank,
            "accessibility_scaled_rank": self.accessibility.scaled.rank,
            "accessibility_balanced_rank": self.accessibility.balanced.rank,
            "accessibility_certified_rank": self.accessibility.certified_rank,
        }


@dataclass
class NeedleControllabilityStudy:
    """Result of :func:`needle_controllability_study`.

    Attributes
    ----------
    params : NeedleConfig
        Nominal needle.
    tissue_stiffness : float
        Nominal ``k`` (N/m).
    scales : CharacteristicScales
        Nominal scales.
    points : list of NeedleControllabilityPoint
        The nominal point first, then one per deviation.
    path : list of NeedleControllabilityPoint
        States sampled along a short simulated push into the spring tissue
        (with the defaults ``α`` moves by at most 0.25 mm: the anchored
        springs hold the needle).
    rigid_symbolic : RigidNeedleSymbolicResult
        (8.12)–(8.13) exactly.
    rigid_numeric : AccessibilityReport
        ``[g1, g2, ad_f g1, ad_f g2]`` of the rigid MBP variant with the
        same tissue at the nominal point.
    """

    params: NeedleConfig
    tissue_stiffness: float
    scales: CharacteristicScales
    points: list = field(default_factory=list)
    path: list = field(default_factory=list)
    rigid_symbolic: RigidNeedleSymbolicResult = None
    rigid_numeric: AccessibilityReport = None

    def table(self):
        """``summary()`` of every point, then of every path point.

        Returns
        -------
        list of dict
            See :meth:`NeedleControllabilityPoint.summary`.
        """
        return [p.summary() for p in self.points + self.path]


DEFAULT_DEVIATIONS = (
    ("alpha", 0.01),
    ("alpha", 0.04),
    ("theta", 0.0),
    ("theta", np.pi / 8),
    ("theta", np.pi / 2),
    ("gamma1", 0.05),
    ("gamma2", -0.05),
    ("alpha_dot", 0.0),
    ("alpha_dot", 0.01),
    ("theta_dot", 0.0),
    ("theta_dot", 0.2),
    ("gamma1_dot", 0.1),
    ("insertion_force", 1.0),
    ("insertion_torque", 1e-3),
    ("tissue_stiffness", 1e3),
    ("tissue_stiffness", 1e5),
    ("bending_stiffness", 5e-4),
    ("bending_stiffness", 5e-2),
)
"""One-at-a-time deviations from the §8.7.2 point, ``(name, value)``."""


def _apply(point, name, value):
    """A copy of ``point`` with field ``name`` set (``gamma1`` … allowed)."""
    values = dict(point.__dict__)
    if name.startswith("gamma") and name[5:].split("_")[0].isdigit():
        index = int(name[5:].split("_")[0]) - 1
        key = "gamma_dot" if name.endswith("_dot") else "gamma"
        entries = list(values[key])
        entries[index] = value
        values[key] = tuple(entries)
    elif name in values:
        values[name] = value
    else:
        raise ValueError(f"unknown operating-point field {name!r}")
    return NeedleOperatingPoint(**values)


def _analyse(label, params, k, anchors, nodes, state, u, *, step, order):
    diagram, _ = MakeNeedleSpringTissueDiagram(params, k, anchors, nodes)
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(state)
    diagram.get_input_port(0).FixValue(context, u)
    taylor = FirstOrderTaylorApproximation(
        diagram,
        context,
        input_port_index=diagram.get_input_port(0).get_index(),
        output_port_index=diagram.get_output_port(0).get_index(),
    )
    A, B = taylor.A(), taylor.B()
    scales = needle_characteristic_scales(params, k)
    sx, su, tau = scales.state_scale(params), scales.input_scale(), scales.time
    linear = linear_controllability_report(
        A, B, state_scale=sx, input_scale=su, time_scale=tau
    )
    n = A.shape[0]
    raw_system = LinearSystem(A, B, np.zeros((0, n)), np.zeros((0, 2)))
    model = ControlAffineModel(diagram, context, diagram.get_input_port(0))
    _, _, tx, _ = balance_pair(A, B)
    kw = {
        "state_scale": sx,
        "input_scale": su,
        "time_scale": tau,
        "input_names": ("g1", "g2"),
    }
    cnl = accessibility_report(
        thesis_cnl_fields(model, state_scale=sx, step=step),
        state,
        balancing_scale=tx,
        **kw,
    )
    access = accessibility_report(
        accessibility_fields(model, order, state_scale=sx, step=step),
        state,
        balancing_scale=tx,
        **kw,
    )
    point = NeedleControllabilityPoint(
        label=label,
        state=np.array(state),
        input=np.array(u),
        tissue_stiffness=float(np.max(k)),
        bending_stiffness=params.bending_stiffness,
        linear=linear,
        drake_is_controllable=bool(IsControllable(raw_system)),
        cnl=cnl,
        accessibility=access,
    )
    return point


def needle_controllability_study(
    params=None,
    tissue_stiffness=1e4,
    operating_point=None,
    deviations=DEFAULT_DEVIATIONS,
    *,
    tissue_nodes=None,
    path_input=(2.0, 1e-3),
    path_duration=0.02,
    path_samples=4,
    step=1e-3,
):
    """Linear and nonlinear controllability of the RP2R needle at the §8.7.2 points.

    Parameters
    ----------
    params : NeedleConfig, optional
        Nominal needle (flexible). Default ``NeedleConfig()``.
    tissue_stiffness : float
        Node spring ``k`` (N/m) along and perpendicular to the needle
        (§8.7.2: 10 kN/m).
    operating_point : NeedleOperatingPoint, optional
        Nominal point; default the §8.7.2 point.
    deviations : sequence of (str, float)
        One-at-a-time changes: a :class:`NeedleOperatingPoint` field
        (``gamma1``, ``gamma1_dot`` … address single pseudo joints),
        ``"tissue_stiffness"`` (N/m) or ``"bending_stiffness"`` (N·m/rad).
        Default :data:`DEFAULT_DEVIATIONS`.
    tissue_nodes : sequence of int, optional
        Nodes inside the tissue (0-based). Default: all, as in §8.5 where
        all three nodes carry tissue forces.
    path_input : tuple of float
        Constant ``[F_in (N), τ_in (N·m)]`` of the simulated push.
    path_duration : float
        Length (s) of the simulated push from the nominal state.
    path_samples : int
        Number of states sampled along it (end points included).
    step : float
        Relative difference step of the higher brackets.

    Returns
    -------
    NeedleControllabilityStudy
        See its attributes; ``table()`` gives the headline numbers.

    Notes
    -----
    The tissue anchors are the node positions of the nominal configuration:
    the tissue is at rest there, and a deviation of ``α``, ``θ`` or ``γ``
    preloads the springs. The state is not an equilibrium (``α̇, θ̇ ≠ 0``),
    so the linearization is ``FirstOrderTaylorApproximation`` (the thesis's
    (8.24)–(8.26)); ``A`` depends on the input through ``∂g/∂x u`` (8.25).
    """
    params = NeedleConfig() if params is None else params
    if params.rigid:
        raise ValueError("params must describe the flexible needle (rigid=False)")
    op = NeedleOperatingPoint() if operating_point is None else operating_point
    nodes = (
        tuple(range(params.n_links)) if tissue_nodes is None else tuple(tissue_nodes)
    )
    nq = len(needle_coordinate_names(params))
    anchors = needle_node_positions(params, op.state(params)[:nq])
    study = NeedleControllabilityStudy(
        params=params,
        tissue_stiffness=float(tissue_stiffness),
        scales=needle_characteristic_scales(params, tissue_stiffness),
    )
    cases = [("nominal", op, params, tissue_stiffness)]
    for name, value in deviations:
        label = f"{name}={value:g}"
        if name == "tissue_stiffness":
            cases.append((label, op, params, value))
        elif name == "bending_stiffness":
            changed = NeedleConfig(**{**params.__dict__, "bending_stiffness": value})
            cases.append((label, op, changed, tissue_stiffness))
        else:
            cases.append((label, _apply(op, name, value), params, tissue_stiffness))
    for label, point, prm, k in cases:
        result = _analyse(
            label,
            prm,
            k,
            anchors,
            nodes,
            point.state(prm),
            point.input(),
            step=step,
            order=3,
        )
        study.points.append(result)
    # A short push into the spring tissue, from the nominal state.
    diagram, _ = MakeNeedleSpringTissueDiagram(params, tissue_stiffness, anchors, nodes)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetContinuousState(op.state(params))
    u_path = np.asarray(path_input, dtype=float)
    diagram.get_input_port(0).FixValue(context, u_path)
    simulator.Initialize()
    for t in np.linspace(0.0, path_duration, path_samples):
        simulator.AdvanceTo(t)
        x = context.get_continuous_state_vector().CopyToVector()
        result = _analyse(
            f"path t={t:g}s",
            params,
            tissue_stiffness,
            anchors,
            nodes,
            x,
            u_path,
            step=step,
            order=3,
        )
        study.path.append(result)
    study.rigid_symbolic = rigid_needle_symbolic_controllability()
    rigid = NeedleConfig(**{**params.__dict__, "rigid": True})
    rigid_diagram, _ = MakeNeedleSpringTissueDiagram(
        rigid, tissue_stiffness, anchors, nodes
    )
    rigid_context = rigid_diagram.CreateDefaultContext()
    x_rigid = op.state(rigid)
    rigid_context.SetContinuousState(x_rigid)
    rigid_model = ControlAffineModel(
        rigid_diagram, rigid_context, rigid_diagram.get_input_port(0)
    )
    scales = needle_characteristic_scales(rigid, tissue_stiffness)
    study.rigid_numeric = accessibility_report(
        accessibility_fields(rigid_model, 1),
        x_rigid,
        state_scale=scales.state_scale(rigid),
        input_scale=scales.input_scale(),
        time_scale=scales.time,
        input_names=("g1", "g2"),
    )
    return study
