"""Contact environments of a 1-DOF slave: Kelvin–Voigt (7.16), Hunt–Crossley (7.26).

A wall sits at ``wall_position`` (m) on the positive side of the slave. The
penetration is ``δ = x − x_wall`` and contact means ``δ > 0``. Every block here
maps the slave state ``[x, v]`` to the force the environment exerts **on the
slave**. That force is ≤ 0 when the environment only pushes: it drives the
slave back out of the wall. It is zero out of contact.

Two implementations of each law are provided.

* :class:`KelvinVoigtEnvironment` and :class:`HuntCrossleyEnvironment` are
  Python ``LeafSystem``\\ s. They are scalar-convertible to ``AutoDiffXd``
  (``TemplateSystem``), so ``Linearize`` works on a diagram holding them, and
  their parameters are Drake numeric parameters.
* :func:`MakeSymbolicKelvinVoigtEnvironment` and
  :func:`MakeSymbolicHuntCrossleyEnvironment` build the same laws as a C++
  ``SymbolicVectorSystem`` for speed (a C++ evaluation, no Python call;
  ``benchmarks/bench_teleop_rtf.py`` compares the two). They
  need a dummy state (see their Notes), and :func:`SetSymbolicEnvironmentParameters`
  sets their parameters.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §7.4.1 eq. (7.16) and
§7.5.1 eq. (7.26); §5.7.2 for the hard (steel) contact experiment.
"""

import math
import sys
from dataclasses import dataclass, fields

import numpy as np
import pydrake.math as drake_math
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable, if_then_else
from pydrake.symbolic import max as symbolic_max
from pydrake.symbolic import pow as symbolic_pow
from pydrake.systems.framework import (
    BasicVector_,
    LeafSystem_,
    NumericParameterIndex,
)
from pydrake.systems.primitives import SymbolicVectorSystem
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = [
    "HuntCrossleyEnvironment",
    "HuntCrossleyEnvironment_",
    "HuntCrossleyConfig",
    "KelvinVoigtEnvironment",
    "KelvinVoigtEnvironment_",
    "KelvinVoigtConfig",
    "MakeSymbolicHuntCrossleyEnvironment",
    "MakeSymbolicKelvinVoigtEnvironment",
    "SetSymbolicEnvironmentParameters",
    "hunt_crossley_force",
    "kelvin_voigt_force",
]


@dataclass
class KelvinVoigtConfig:
    """Parameters of the Kelvin–Voigt wall, eq. (7.16).

    The defaults are the order of magnitude of the rubber ball in Table 7.5
    (set III: ``K0 = 800 N/m``, ``B0 = 20 N·s/m``). The thesis set those
    values to 2–3× the identified steady state, so they are a plausible
    soft contact, not a fitted one. For the hard contact of §5.7.2, see
    :meth:`steel`.

    Attributes
    ----------
    stiffness : float
        ``K`` (N/m), finite and ≥ 0.
    damping : float
        ``B`` (N·s/m), finite and ≥ 0.
    wall_position : float
        ``x_wall`` (m), finite. The wall occupies ``x > x_wall``.
    """

    stiffness: float = 800.0  # N/m
    damping: float = 20.0  # N·s/m
    wall_position: float = 0.0  # m

    @classmethod
    def steel(cls, wall_position=0.018):
        """A stand-in for the rigid steel contact of §5.7.2.

        ``K = 1e5 N/m`` and ``B = 150 N·s/m``. The thesis identifies no
        steel parameters, so these are our choice. The damping is what keeps
        a 0.29 kg slave (``Zs = 0.29 s + 0.38``, eq. (5.24)) stable at 1 kHz
        in every wiring we use. Each case below gives the spectral radius of
        the in-contact loop with ``B`` set to 0, 50 or 150 N·s/m:

        * a discrete, exact-ZOH plant with the wall sampled at ``T``:
          1.08, 1.00 and 0.81. This is the Colgate-type bound
          ``B ≳ K T / 2 = 50``;
        * the wall inside a continuous plant, explicit Euler with ``h = T``:
          1.16, 1.08 and 0.91;
        * the same with RK2 at ``h = T``: 1.01, 0.92 and 0.75;
        * the same with RK3 at ``h = T``: 0.995, 0.91 and 0.77.

        A radius above 1 is unstable. ``ζ = (0.38 + B)/(2√(K m)) = 0.44``,
        so the contact is well damped but still stiff: 1 N penetrates 10 µm.

        Parameters
        ----------
        wall_position : float
            Wall location (m). The default, 18 mm, is the distance of the steel
            surface from the slave's initial position (§5.7.2).

        Returns
        -------
        KelvinVoigtConfig
            A new instance (not shared).
        """
        return cls(stiffness=1e5, damping=150.0, wall_position=wall_position)


@dataclass
class HuntCrossleyConfig:
    """Parameters of the Hunt–Crossley wall, eq. (7.26).

    The defaults are the rubber ball's set III of Table 7.5 (``Kc0 = 2000``,
    ``Bc0 = 4000``, ``n0 = 2``), which the thesis set to 2–3× the identified
    steady state.

    Attributes
    ----------
    stiffness : float
        ``Kc`` (N/mⁿ), finite and ≥ 0.
    damping : float
        ``Bc`` (N·s/m^(n+1)), finite and ≥ 0.
    exponent : float
        ``n`` (dimensionless), finite and > 0. The thesis says it is
        "typically between 1 and 2". ``n < 1`` is accepted, but then the
        contact stiffness ``n Kc δ^(n−1)`` is unbounded at first touch.
    wall_position : float
        ``x_wall`` (m), finite. The wall occupies ``x > x_wall``.
    """

    stiffness: float = 2000.0  # N/m^n
    damping: float = 4000.0  # N·s/m^(n+1)
    exponent: float = 2.0  # dimensionless
    wall_position: float = 0.0  # m


def _check_finite(name, value):
    real = isinstance(value, (int, float, np.floating, np.integer))
    if not (real and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite real number; got {value!r}")


def _validate(params):
    """Raise ValueError naming the parameter and its accepted range."""
    if not isinstance(params, (KelvinVoigtConfig, HuntCrossleyConfig)):
        raise TypeError(
            "params must be KelvinVoigtConfig or HuntCrossleyConfig; got "
            f"{type(params).__name__}"
        )
    for f in fields(params):
        _check_finite(f.name, getattr(params, f.name))
    if params.stiffness < 0:
        raise ValueError(f"stiffness must be >= 0 (N/m); got {params.stiffness}")
    if params.damping < 0:
        raise ValueError(f"damping must be >= 0 (N·s/m); got {params.damping}")
    if isinstance(params, HuntCrossleyConfig) and not params.exponent > 0:
        raise ValueError(f"exponent must be > 0; got {params.exponent}")


def _to_float(value):
    return float(value.value()) if isinstance(value, AutoDiffXd) else float(value)


def _as_vector(params):
    return np.array([float(getattr(params, f.name)) for f in fields(params)])


def kelvin_voigt_force(x, v, params, no_pulling=False):
    """Kelvin–Voigt force on the slave, eq. (7.16), as a plain function.

    Parameters
    ----------
    x : float or numpy.ndarray
        Slave position (m).
    v : float or numpy.ndarray
        Slave velocity (m/s). The wall is fixed, so ``δ̇ = v``.
    params : KelvinVoigtConfig
        ``K``, ``B`` and ``x_wall``.
    no_pulling : bool
        If True, the contact force never attracts:
        ``−max(K δ + B δ̇, 0)``.

    Returns
    -------
    numpy.ndarray
        The force on the slave (N), broadcast to the shape of ``x`` and ``v``:
        ``−(K δ + B δ̇)`` for ``δ > 0``, else 0.
    """
    _validate(params)
    delta = np.asarray(x, float) - params.wall_position
    magnitude = params.stiffness * delta + params.damping * np.asarray(v, float)
    if no_pulling:
        magnitude = np.maximum(magnitude, 0.0)
    return np.where(delta > 0, -magnitude, 0.0)


def hunt_crossley_force(x, v, params, no_pulling=False):
    """Hunt–Crossley force on the slave, eq. (7.26), as a plain function.

    Parameters
    ----------
    x : float or numpy.ndarray
        Slave position (m).
    v : float or numpy.ndarray
        Slave velocity (m/s). The wall is fixed, so ``δ̇ = v``.
    params : HuntCrossleyConfig
        ``Kc``, ``Bc``, ``n`` and ``x_wall``.
    no_pulling : bool
        If True, the contact force never attracts:
        ``−δⁿ max(Kc + Bc δ̇, 0)``.

    Returns
    -------
    numpy.ndarray
        The force on the slave (N): ``−(Kc δⁿ + Bc δⁿ δ̇)`` for ``δ > 0``,
        else 0.
    """
    _validate(params)
    delta = np.asarray(x, float) - params.wall_position
    delta_n = np.maximum(delta, 0.0) ** params.exponent
    factor = params.stiffness + params.damping * np.asarray(v, float)
    if no_pulling:
        factor = np.maximum(factor, 0.0)
    return np.where(delta > 0, -delta_n * factor, 0.0)


_PORTS_DOC = """
    Ports
    -----
    state : input, size 2
        Slave state ``[x (m), v (m/s)]``, as a 1-DOF plant outputs it.
    force : output, size 1 (N)
        Force of the environment **on the slave**, along ``+x``. It is ≤ 0
        when the environment pushes the slave back out of the wall and zero
        for ``δ ≤ 0``. It has direct feedthrough from ``state`` and depends on
        the numeric parameters, but not on time or state.

    The numeric parameter group 0 is the params vector, in the dataclass's
    field order. Use :meth:`SetParameters` and :meth:`GetParameters` to
    access it.
"""


class _ContactMixin:
    """Shared port accessors and parameter I/O of the two contact laws."""

    def get_state_input_port(self):
        """Input port ``state`` = ``[x (m), v (m/s)]`` of the slave."""
        return self._state_port

    def get_force_output_port(self):
        """Output port ``force`` (N): the environment's force on the slave."""
        return self._force_port

    def no_pulling(self):
        """Whether the force is clamped so that it never attracts (bool)."""
        return self._no_pulling

    def SetParameters(self, context, params):
        """Validate ``params`` and write them into ``context``.

        Parameters
        ----------
        context : Context
            This system's context (use ``GetMyMutableContextFromRoot``).
        params : KelvinVoigtConfig or HuntCrossleyConfig
            Must be the type this system was built with.

        Raises
        ------
        ValueError
            If a value is out of range.
        TypeError
            If ``params`` is not the type this system was built with.
        """
        if not isinstance(params, self._params_type):
            raise TypeError(
                f"params must be {self._params_type.__name__}; got "
                f"{type(params).__name__}"
            )
        _validate(params)
        context.get_mutable_numeric_parameter(0).SetFromVector(_as_vector(params))

    def GetParameters(self, context):
        """The params stored in ``context`` (``float`` values, a new dataclass)."""
        values = context.get_numeric_parameter(0).CopyToVector()
        names = [f.name for f in fields(self._params_type)]
        return self._params_type(
            **{name: _to_float(val) for name, val in zip(names, values, strict=True)}
        )

    def _declare(self, T, params, no_pulling, calc):
        if not isinstance(params, self._params_type):
            raise TypeError(
                f"params must be {self._params_type.__name__}; got "
                f"{type(params).__name__}"
            )
        _validate(params)
        self._params = params
        self._no_pulling = bool(no_pulling)
        self._is_float = T is float
        index = self.DeclareNumericParameter(BasicVector_[T](_as_vector(params)))
        self._state_port = self.DeclareVectorInputPort("state", 2)
        self._force_port = self.DeclareVectorOutputPort(
            "force",
            1,
            calc,
            prerequisites_of_calc={
                self.input_port_ticket(self._state_port.get_index()),
                self.numeric_parameter_ticket(NumericParameterIndex(index)),
            },
        )

    def _read(self, context):
        state = self._state_port.Eval(context)
        parameter = context.get_numeric_parameter(0)
        values = parameter.get_value() if self._is_float else parameter.CopyToVector()
        return state[0], state[1], values


@TemplateSystem.define(
    "KelvinVoigtEnvironment_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def KelvinVoigtEnvironment_(T):
    """Scalar-type template of :class:`KelvinVoigtEnvironment`."""

    class Impl(_ContactMixin, LeafSystem_[T]):
        __doc__ = (
            """Kelvin–Voigt wall, eq. (7.16): the force on the slave from ``[x, v]``.

    .. pydrake_system::

        name: KelvinVoigtEnvironment
        input_ports:
        - state
        output_ports:
        - force
"""
            + _PORTS_DOC
            + """
    Parameters
    ----------
    params : KelvinVoigtConfig
        Default ``K``, ``B`` and ``x_wall``. They are copied into the
        numeric parameter, so a Monte Carlo run can vary them per context.
    no_pulling : bool
        If True, clamp the force to ``−max(K δ + B δ̇, 0)``: the wall never
        pulls a receding slave. The default is False, which keeps eq. (7.16)
        as printed: the damping term may attract while ``δ̇ < 0``.

    Raises
    ------
    ValueError
        If a parameter is out of range (see :class:`KelvinVoigtConfig`).
    TypeError
        If ``params`` is not a :class:`KelvinVoigtConfig`.

    Notes
    -----
    With ``δ = x − x_wall`` and ``δ̇ = v`` (the wall is fixed),

    .. math::

        F_{\\text{on slave}} = \\begin{cases} -(K\\delta + B\\dot\\delta)
        & \\delta > 0 \\\\ 0 & \\delta \\le 0 \\end{cases}

    which is ``−F(t)`` of (7.16): the thesis's ``F`` is the force *measured*
    on the environment. The thesis uses ``x ≥ 0`` as the contact condition.
    We use ``δ > 0`` so that ``δ = 0`` gives zero force. The two differ only
    on that measure-zero set, where (7.16) gives ``−B δ̇``. The force jumps
    by ``B v`` at first touch, as the model implies. The block is
    ``AutoDiffXd``-convertible, so ``Linearize`` gives ``∂F/∂[x, v] = [−K, −B]``
    in contact.
    """
        )

        def _construct(self, params=None, no_pulling=False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._params_type = KelvinVoigtConfig
            self._declare(
                T,
                KelvinVoigtConfig() if params is None else params,
                no_pulling,
                self.CalcForce,
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, other._no_pulling, converter=converter)

        def CalcForce(self, context, output):
            """Evaluate eq. (7.16) into ``output``."""
            x, v, (stiffness, damping, wall) = self._read(context)
            delta = x - wall
            if delta > 0:
                magnitude = stiffness * delta + damping * v
                if self._no_pulling and magnitude < 0:
                    magnitude = 0.0 * magnitude
                output.SetAtIndex(0, -magnitude)
            else:
                output.SetAtIndex(0, 0.0 * delta)

    return Impl


@TemplateSystem.define(
    "HuntCrossleyEnvironment_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def HuntCrossleyEnvironment_(T):
    """Scalar-type template of :class:`HuntCrossleyEnvironment`."""

    class Impl(_ContactMixin, LeafSystem_[T]):
        __doc__ = (
            """Hunt–Crossley wall, eq. (7.26): the force on the slave from ``[x, v]``.

    .. pydrake_system::

        name: HuntCrossleyEnvironment
        input_ports:
        - state
        output_ports:
        - force
"""
            + _PORTS_DOC
            + """
    Parameters
    ----------
    params : HuntCrossleyConfig
        Default ``Kc``, ``Bc``, ``n`` and ``x_wall``. They are copied into the
        numeric parameter.
    no_pulling : bool
        If True, clamp the force to ``−δⁿ max(Kc + Bc δ̇, 0)``: the wall
        never pulls. The default is False, eq. (7.26) as printed. Hunt–Crossley
        pulls only when ``δ̇ < −Kc/Bc``. The attraction vanishes with ``δⁿ``
        at separation, so the clamp matters much less than for Kelvin–Voigt.

    Raises
    ------
    ValueError
        If a parameter is out of range (see :class:`HuntCrossleyConfig`).
    TypeError
        If ``params`` is not a :class:`HuntCrossleyConfig`.

    Notes
    -----
    With ``δ = x − x_wall`` and ``δ̇ = v``,

    .. math::

        F_{\\text{on slave}} = \\begin{cases} -(K_c\\delta^n + B_c\\delta^n
        \\dot\\delta) & \\delta > 0 \\\\ 0 & \\delta \\le 0 \\end{cases}

    which is ``−F(t)`` of (7.26), with the thesis's symbols ``Kc``, ``Bc`` and
    ``n``. The force is continuous at first touch for ``n > 0``. ``δⁿ`` is
    evaluated as ``exp(n ln δ)`` for ``AutoDiffXd``, because pydrake has no
    ``pow(AutoDiffXd, AutoDiffXd)``. That gives the derivative with respect
    to ``n`` as well.
    """
        )

        def _construct(self, params=None, no_pulling=False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._params_type = HuntCrossleyConfig
            self._declare(
                T,
                HuntCrossleyConfig() if params is None else params,
                no_pulling,
                self.CalcForce,
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, other._no_pulling, converter=converter)

        def CalcForce(self, context, output):
            """Evaluate eq. (7.26) into ``output``."""
            x, v, (stiffness, damping, exponent, wall) = self._read(context)
            delta = x - wall
            if delta > 0:
                if self._is_float:
                    delta_n = delta**exponent
                else:
                    delta_n = drake_math.exp(exponent * drake_math.log(delta))
                factor = stiffness + damping * v
                if self._no_pulling and factor < 0:
                    factor = 0.0 * factor
                output.SetAtIndex(0, -delta_n * factor)
            else:
                output.SetAtIndex(0, 0.0 * delta)

    return Impl


KelvinVoigtEnvironment = KelvinVoigtEnvironment_[None]
HuntCrossleyEnvironment = HuntCrossleyEnvironment_[None]
KelvinVoigtEnvironment_.__doc__ = (
    "Scalar-type template of :class:`KelvinVoigtEnvironment` over ``T`` in "
    "``[float, AutoDiffXd]``; "
    "``KelvinVoigtEnvironment_[AutoDiffXd]`` is what ``ToAutoDiffXd()`` returns."
)
HuntCrossleyEnvironment_.__doc__ = (
    "Scalar-type template of :class:`HuntCrossleyEnvironment` over ``T`` in "
    "``[float, AutoDiffXd]``; "
    "``HuntCrossleyEnvironment_[AutoDiffXd]`` is what ``ToAutoDiffXd()`` returns."
)


_SYMBOLIC_NOTES = """
    The system has one continuous **dummy state** ``z`` with ``ż = 0``. It
    does not affect the output. It is there because a stateless
    ``SymbolicVectorSystem`` in a diagram with continuous state aborts the
    process: a ``DRAKE_DEMAND`` in ``SymbolicVectorSystem``'s
    ``DoCalcTimeDerivatives`` (``drake/systems/primitives/symbolic_vector_system.cc``)
    fails when the diagram asks a system without continuous state for its
    derivatives. The dummy state adds a zero row and column to a
    linearisation and contributes nothing to an integrator's error estimate.

    Ports are unnamed: input 0 (``u0``) is ``[x (m), v (m/s)]`` and output 0
    (``y0``) is the force on the slave (N), with the sign convention of the
    Python block. The output has direct feedthrough from the input.

    **The parameter defaults are NaN.** ``SymbolicVectorSystem`` declares its
    numeric parameter with NaN values, so every new or reset context needs
    :func:`SetSymbolicEnvironmentParameters`. That includes
    ``SetDefaultContext`` and ``SetRandomContext``, which Drake's
    ``RandomSimulation`` calls. The law is written so that a NaN
    ``x_wall`` gives a NaN force at every ``x``. A plain ``NaN > 0`` test
    would instead give a silent zero force. A NaN ``K``, ``B`` or ``n``
    with a finite wall gives a NaN force in contact.
"""


def _symbolic_contact(law, no_pulling):
    x, v, z = Variable("x"), Variable("v"), Variable("z")
    stiffness, damping, wall = Variable("K"), Variable("B"), Variable("x_wall")
    delta = x - wall
    if law == "kelvin_voigt":
        parameters = [stiffness, damping, wall]
        magnitude = stiffness * delta + damping * v
        if no_pulling:
            magnitude = symbolic_max(magnitude, 0.0)
    else:
        exponent = Variable("n")
        parameters = [stiffness, damping, exponent, wall]
        factor = stiffness + damping * v
        if no_pulling:
            factor = symbolic_max(factor, 0.0)
        magnitude = symbolic_pow(symbolic_max(delta, 0.0), exponent) * factor
    # The inner `delta` is reached only if `delta` is NaN (NaN fails both
    # comparisons): it propagates the NaN parameter defaults into the force
    # instead of a silent zero. (A NaN constant here would break the
    # symbolic feedthrough analysis: "NaN is detected during substitution".)
    force = if_then_else(
        delta > 0, -magnitude, if_then_else(delta <= 0, Expression(0.0), delta)
    )
    system = SymbolicVectorSystem(
        state=[z],
        input=[x, v],
        parameter=parameters,
        dynamics=[0.0 * z],
        output=[force],
    )
    system.set_name(law + "_environment")
    return system


def MakeSymbolicKelvinVoigtEnvironment(no_pulling=False):
    """Kelvin–Voigt wall (7.16) as a C++ ``SymbolicVectorSystem``.

    It gives the same force as :class:`KelvinVoigtEnvironment`, to round-off.
    The numeric parameter is ``[K (N/m), B (N·s/m), x_wall (m)]``.

    Parameters
    ----------
    no_pulling : bool
        Clamp the force to ``−max(K δ + B δ̇, 0)`` (default False, as (7.16)).

    Returns
    -------
    SymbolicVectorSystem
        Named ``"kelvin_voigt_environment"``.
    """
    return _symbolic_contact("kelvin_voigt", no_pulling)


def MakeSymbolicHuntCrossleyEnvironment(no_pulling=False):
    """Hunt–Crossley wall (7.26) as a C++ ``SymbolicVectorSystem``.

    It gives the same force as :class:`HuntCrossleyEnvironment`, to round-off.
    The numeric parameter is ``[Kc (N/mⁿ), Bc (N·s/m^(n+1)), n (–), x_wall (m)]``.

    Parameters
    ----------
    no_pulling : bool
        Clamp the force to ``−δⁿ max(Kc + Bc δ̇, 0)`` (default False, as (7.26)).

    Returns
    -------
    SymbolicVectorSystem
        Named ``"hunt_crossley_environment"``.
    """
    return _symbolic_contact("hunt_crossley", no_pulling)


for _factory in (
    MakeSymbolicKelvinVoigtEnvironment,
    MakeSymbolicHuntCrossleyEnvironment,
):
    _factory.__doc__ += "\n    Notes\n    -----" + _SYMBOLIC_NOTES
del _factory


def SetSymbolicEnvironmentParameters(system, context, params):
    """Validate ``params`` and write them into a symbolic environment's context.

    Parameters
    ----------
    system : SymbolicVectorSystem
        From :func:`MakeSymbolicKelvinVoigtEnvironment` (takes
        :class:`KelvinVoigtConfig`) or :func:`MakeSymbolicHuntCrossleyEnvironment`
        (takes :class:`HuntCrossleyConfig`).
    context : Context
        That system's own context (``system.GetMyMutableContextFromRoot(root)``).
    params : KelvinVoigtConfig or HuntCrossleyConfig
        The values, written in the dataclass's field order.

    Raises
    ------
    ValueError
        If a value is out of range, or the params type does not match the
        system's parameter count.
    TypeError
        If ``params`` is neither params dataclass.
    """
    _validate(params)
    values = _as_vector(params)
    parameter = context.get_mutable_numeric_parameter(0)
    if parameter.size() != values.size:
        raise ValueError(
            f"{type(params).__name__} has {values.size} values but the system "
            f"{system.get_name()!r} has {parameter.size()} parameters"
        )
    parameter.SetFromVector(values)
