"""Wave-variable benchmark controller (Anderson–Spong), eqs. (5.26)–(5.28).

The thesis's benchmark (§5.6) drives the master and the slave with

.. math::

    u_m = -(F_{md} + B_m V_h), \\qquad
    u_s = F_s - \\alpha F_e - B_{s2} V_e, \\qquad
    F_s = \\left(B_{s1} + \\frac{K_s}{s}\\right)(V_{sd} - V_e),

and couples them through the channel (5.26), with ``b = n²``:

.. math::

    F_{md}(t) = F_s(t - T_d) + b\\,\\big(V_h(t) - V_{sd}(t - T_d)\\big), \\qquad
    V_{sd}(t) = V_h(t - T_d) + \\tfrac{1}{b}\\big(F_{md}(t - T_d) - F_s(t)\\big).

The thesis prints ``V_sd(t − T)`` in the first line; it is ``t − Td``, as the
wave derivation below shows. Its text also writes ``Fs = Ks/s (Vh − Vsd) +
Bs1 (Vh − Vsd)``. The impedance (5.28), ``Z1 = (Ms s + Bs2 + Ze(1+α)) ||
(Bs1 + Ks/s)``, holds only if the coordinating spring–damper acts between the
desired and the actual slave velocity, ``Vsd − Ve``, and ``Vh`` is not
available at the slave in any case. That is the law implemented here.

Wave form = power form
----------------------
With the wave impedance ``b > 0``, each end of the channel maps its power
variables to a forward and a backward wave (units √W):

.. math::

    u_m = \\frac{F_{md} + b V_h}{\\sqrt{2b}},\\quad
    v_m = \\frac{F_{md} - b V_h}{\\sqrt{2b}},\\qquad
    u_s = \\frac{F_s + b V_{sd}}{\\sqrt{2b}},\\quad
    v_s = \\frac{F_s - b V_{sd}}{\\sqrt{2b}}.

Only waves are transmitted: ``u_s(t) = u_m(t − Td)`` and
``v_m(t) = v_s(t − Td)``. Solving the master map for ``F_md`` given ``V_h``
and ``v_m`` gives ``F_md = √(2b) v_m + b V_h``. Substituting
``v_m = v_s(t − Td)`` gives the first line of (5.26). Solving the slave map
for ``V_sd`` given ``u_s`` and ``F_s`` gives
``V_sd = (√(2b) u_s − F_s)/b``. Substituting ``u_s = u_m(t − Td)`` gives the
second line. The two forms are therefore the same, sample for sample.

Passivity. Since ``F V = (u² − v²)/2`` at each end,

.. math::

    \\sum_{j \\le k} (F_{md,j} V_{h,j} - F_{s,j} V_{sd,j})\\,T
    = \\frac{T}{2}\\sum_{j=k-d+1}^{k} (u_{m,j}^2 + v_{s,j}^2) \\;\\ge\\; 0 .

The energy put into the channel is the energy of the waves still in transit.
This holds for any delay ``d = Td/T`` and any signals.

Discrete-time implementation (period ``T``, ``Td = d T`` with ``d ≥ 1``)
-------------------------------------------------------------------------
Both sides are discrete systems with a periodic update at ``t_k = k T``.
Every output is part of the state: it is computed at ``t_k`` from samples at
``t_k`` and held on ``(t_k, t_{k+1}]``. That is a real-time controller with a
zero-order hold, so a continuous plant feels the new force at once. A
state-output producer wired straight to a synchronous consumer already gives
one sample of latency. :func:`AddWaveVariableController` therefore inserts
delay lines of ``d − 1`` samples, and the slave at ``t_k`` then reads
``u_m`` computed at ``t_{k−d}``.

* Master at ``t_k``: ``F_md = √(2b) v_m + b V_h``, ``u_m = v_m + √(2b) V_h``
  and ``u_m^cmd = −(F_md + Bm V_h)``.
* Slave at ``t_k``: ``w = √(2/b) u_s = V_h(t−Td) + F_md(t−Td)/b``. The
  spring is integrated by backward Euler, ``Δx_k = Δx_{k−1} + T ΔV_k``
  with ``ΔV = V_sd − Ve``. The law ``F_s = Bs1 ΔV_k + Ks Δx_k`` together
  with ``V_sd = w − F_s/b`` is a linear algebraic loop, solved exactly:

  .. math::

      F_s = \\frac{c\\,(w - V_e) + K_s \\Delta x_{k-1}}{1 + c/b},\\qquad
      c = B_{s1} + K_s T .

  Then ``v_s = u_s − √(2b) V_sd`` and ``u_s^cmd = F_s + α F_env − Bs2 Ve``.

Backward Euler keeps the discrete coupling passive: its real part on the
unit circle is ``Bs1 + Ks T/2 ≥ Bs1``. Initial state: all waves, forces and
``Δx`` are zero, and so are the delay lines. That is a channel at rest,
consistent with (5.26) for zero history.

Sign conventions. ``V_h`` and ``V_e`` are the master and slave velocities
along their ``+x`` axes. ``u_m^cmd`` and ``u_s^cmd`` are actuator forces
along ``+x``. The thesis's ``Fe`` is the force the slave applies to the
environment. The ``environment_force`` input is the force the environment
applies to the slave, ``F_env = −Fe``, the output of
:mod:`teleop_drake.systems.environments`. That is why the law reads
``+ α F_env``.

Two implementations with identical ports and samples are provided:
:class:`WaveVariableMaster` and :class:`WaveVariableSlave`, Python
``TemplateSystem``\\ s with the gains as numeric parameters, and
:func:`MakeWaveVariableMasterDiagram` and :func:`MakeWaveVariableSlaveDiagram`,
C++ discrete ``LinearSystem``\\ s with the gains fixed at construction,
which cost no Python call per tick.

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, §5.6, eqs. (5.26)–(5.28).
R. J. Anderson and M. W. Spong, "Bilateral control of teleoperators with
time delay", IEEE TAC 34(5), 1989. G. Niemeyer and J.-J. E. Slotine,
"Stable adaptive teleoperation", IEEE JOE 16(1), 1991.
"""

import math
import sys
from dataclasses import dataclass, fields

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer
from pydrake.systems.scalar_conversion import TemplateSystem

from teleop_drake.systems.communication import AddDelayLine, delay_samples

__all__ = [
    "AddWaveVariableController",
    "MakeWaveVariableMasterDiagram",
    "MakeWaveVariableSlaveDiagram",
    "WaveVariableController",
    "WaveVariableMaster",
    "WaveVariableMaster_",
    "WaveVariableConfig",
    "WaveVariableSlave",
    "WaveVariableSlave_",
]


@dataclass
class WaveVariableConfig:
    """Gains of the wave-variable benchmark controller (§5.6).

    The defaults are the thesis's values, with the loop rate of §5.7.1.

    Attributes
    ----------
    time_step : float
        ``T`` (s), > 0. The default is 1 ms (1 kHz).
    wave_impedance : float
        ``b = n²`` (N·s/m), > 0. The thesis takes ``n = 1``.
    master_damping : float
        ``Bm`` (N·s/m), ≥ 0. The default is 0.37.
    coupling_damping : float
        ``Bs1`` (N·s/m), ≥ 0, the damper of the coordinating force ``Fs``.
        The default is 3.75.
    coupling_stiffness : float
        ``Ks`` (N/m), ≥ 0, the spring of ``Fs``. The default is 29.
    slave_damping : float
        ``Bs2`` (N·s/m), ≥ 0. The default is 0.37.
    force_feedforward : float
        ``α`` (dimensionless), ≥ −1, so that ``(1 + α) Ze`` stays passive.
        §5.6 gives no value for ``α``, so the default is 0.
    """

    time_step: float = 1e-3  # s
    wave_impedance: float = 1.0  # N·s/m (b = n², n = 1)
    master_damping: float = 0.37  # N·s/m (Bm)
    coupling_damping: float = 3.75  # N·s/m (Bs1)
    coupling_stiffness: float = 29.0  # N/m (Ks)
    slave_damping: float = 0.37  # N·s/m (Bs2)
    force_feedforward: float = 0.0  # dimensionless (α)


def _validate(params):
    if not isinstance(params, WaveVariableConfig):
        raise TypeError(
            f"params must be WaveVariableConfig; got {type(params).__name__}"
        )
    for f in fields(params):
        value = getattr(params, f.name)
        real = isinstance(value, (int, float, np.floating, np.integer))
        if not (real and not isinstance(value, bool) and math.isfinite(value)):
            raise ValueError(f"{f.name} must be a finite real number; got {value!r}")
    if not params.time_step > 0:
        raise ValueError(f"time_step must be > 0 (s); got {params.time_step}")
    if not params.wave_impedance > 0:
        raise ValueError(
            f"wave_impedance must be > 0 (N·s/m); got {params.wave_impedance}"
        )
    for name in (
        "master_damping",
        "coupling_damping",
        "coupling_stiffness",
        "slave_damping",
    ):
        if getattr(params, name) < 0:
            raise ValueError(f"{name} must be >= 0; got {getattr(params, name)}")
    if params.force_feedforward < -1:
        raise ValueError(
            f"force_feedforward must be >= -1; got {params.force_feedforward}"
        )


def _master_step(received, velocity, b, master_damping):
    """One master-side sample: returns ``(u_m, u_m^cmd, F_md)``."""
    g = (2 * b) ** 0.5
    force = g * received + b * velocity
    sent = received + g * velocity
    command = -(force + master_damping * velocity)
    return sent, command, force


def _slave_step(
    received, velocity, environment_force, position_error, gains, time_step
):
    """One slave-side sample: returns ``(v_s, u_s^cmd, F_s, V_sd, Δx_k)``."""
    b, coupling_damping, coupling_stiffness, slave_damping, alpha = gains
    g = (2 * b) ** 0.5
    w = 2 * received / g
    c = coupling_damping + coupling_stiffness * time_step
    force = (c * (w - velocity) + coupling_stiffness * position_error) / (1 + c / b)
    desired_velocity = w - force / b
    position_error = position_error + time_step * (desired_velocity - velocity)
    sent = received - g * desired_velocity
    command = force + alpha * environment_force - slave_damping * velocity
    return sent, command, force, desired_velocity, position_error


def _master_vector(params):
    return np.array([params.wave_impedance, params.master_damping])


def _slave_vector(params):
    return np.array(
        [
            params.wave_impedance,
            params.coupling_damping,
            params.coupling_stiffness,
            params.slave_damping,
            params.force_feedforward,
        ]
    )


class _WaveSideMixin:
    def _parameters(self, context):
        parameter = context.get_numeric_parameter(0)
        return parameter.get_value() if self._is_float else parameter.CopyToVector()

    def SetParameters(self, context, params):
        """Validate ``params`` and write this side's gains into ``context``.

        Parameters
        ----------
        context : Context
            This system's context.
        params : WaveVariableConfig
            Its ``time_step`` must equal the one the block was built with,
            because the update period is fixed at construction. Give both
            sides the same ``wave_impedance``, or the channel is no longer
            matched.

        Raises
        ------
        ValueError
            If a gain is out of range or ``time_step`` differs.
        TypeError
            If ``params`` is not a :class:`WaveVariableConfig`.
        """
        _validate(params)
        if params.time_step != self._time_step:
            raise ValueError(
                f"time_step must stay {self._time_step} s (the update period); "
                f"got {params.time_step}"
            )
        context.get_mutable_numeric_parameter(0).SetFromVector(self._vector(params))


_MASTER_DOC = """Master side of the wave controller: ``(V_h, v_m) → (u_m, u_m^cmd)``.

    .. pydrake_system::

        name: WaveVariableMaster
        input_ports:
        - master_state
        - received_wave
        output_ports:
        - sent_wave
        - master_force
        - power_variables

    Ports
    -----
    master_state : input, size 2
        ``[x_m (m), V_h (m/s)]``. Only ``V_h`` is used, sampled at ``t_k``.
    received_wave : input, size 1 (√W)
        ``v_m``, the wave from the slave, ``v_s(t − Td)``.
    sent_wave : output, size 1 (√W)
        ``u_m = (F_md + b V_h)/√(2b)``.
    master_force : output, size 1 (N)
        ``u_m^cmd = −(F_md + Bm V_h)``, the actuator force on the master
        along ``+x``.
    power_variables : output, size 2
        ``[F_md (N), V_h (m/s)]`` at this end of the channel;
        ``F_md V_h`` is the power into the channel.

    All outputs are discrete state, computed at ``t_k`` and held on
    ``(t_k, t_{k+1}]``. There is no direct feedthrough.

    Parameters
    ----------
    params : WaveVariableConfig
        Uses ``time_step``, ``wave_impedance`` and ``master_damping``. The
        numeric parameter 0 is ``[b, Bm]``.

    Raises
    ------
    ValueError
        If a gain is out of range (see :class:`WaveVariableConfig`).

    Notes
    -----
    At ``t_k``, ``F_md = √(2b) v_m + b V_h`` and ``u_m = v_m + √(2b) V_h``,
    which is eq. (5.26) in wave form (see the module docstring).
    """

_SLAVE_DOC = """Wave controller, slave side: ``(u_s, Ve, F_env) → (v_s, u_s^cmd)``.

    .. pydrake_system::

        name: WaveVariableSlave
        input_ports:
        - slave_state
        - environment_force
        - received_wave
        output_ports:
        - sent_wave
        - slave_force
        - power_variables
        - position_error

    Ports
    -----
    slave_state : input, size 2
        ``[x_s (m), Ve (m/s)]``. Only ``Ve`` is used, sampled at ``t_k``.
    environment_force : input, size 1 (N)
        ``F_env``, the force the environment exerts *on* the slave, which
        is ``−Fe`` in the thesis. It is used only for ``α ≠ 0``.
    received_wave : input, size 1 (√W)
        ``u_s``, the master's wave, ``u_m(t − Td)``.
    sent_wave : output, size 1 (√W)
        ``v_s = (F_s − b V_sd)/√(2b)``.
    slave_force : output, size 1 (N)
        ``u_s^cmd = F_s + α F_env − Bs2 Ve``, the actuator force on the
        slave along ``+x``.
    power_variables : output, size 2
        ``[F_s (N), V_sd (m/s)]`` at this end of the channel;
        ``F_s V_sd`` is the power out of the channel.
    position_error : output, size 1 (m)
        ``Δx``, the coordinating spring's extension, ``∫(V_sd − Ve) dt``.

    All outputs are discrete state, computed at ``t_k`` and held on
    ``(t_k, t_{k+1}]``. There is no direct feedthrough.

    Parameters
    ----------
    params : WaveVariableConfig
        Uses ``time_step``, ``wave_impedance``, ``coupling_damping``,
        ``coupling_stiffness``, ``slave_damping`` and ``force_feedforward``.
        The numeric parameter 0 is ``[b, Bs1, Ks, Bs2, α]``.

    Raises
    ------
    ValueError
        If a gain is out of range (see :class:`WaveVariableConfig`).

    Notes
    -----
    See the module docstring for the exact solution of the algebraic loop
    ``F_s ↔ V_sd`` and the backward-Euler spring. By construction
    ``F_s = Bs1 (V_sd − Ve) + Ks Δx`` at every sample.
    """


@TemplateSystem.define(
    "WaveVariableMaster_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def WaveVariableMaster_(T):
    """Scalar-type template of :class:`WaveVariableMaster`."""

    class Impl(_WaveSideMixin, LeafSystem_[T]):
        __doc__ = _MASTER_DOC

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = WaveVariableConfig() if params is None else params
            _validate(params)
            self._params = params
            self._time_step = float(params.time_step)
            self._is_float = T is float
            self._vector = _master_vector
            self.DeclareNumericParameter(BasicVector_[T](_master_vector(params)))
            self._state_port = self.DeclareVectorInputPort("master_state", 2)
            self._received_port = self.DeclareVectorInputPort("received_wave", 1)
            self._sent_index = self.DeclareDiscreteState(1)
            self._force_index = self.DeclareDiscreteState(1)
            self._power_index = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._time_step, offset_sec=0.0, update=self.Update
            )
            self._sent_port = self.DeclareStateOutputPort("sent_wave", self._sent_index)
            self._force_port = self.DeclareStateOutputPort(
                "master_force", self._force_index
            )
            self._power_port = self.DeclareStateOutputPort(
                "power_variables", self._power_index
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, converter=converter)

        def get_master_state_input_port(self):
            """Input port ``master_state`` = ``[x_m (m), V_h (m/s)]``."""
            return self._state_port

        def get_received_wave_input_port(self):
            """Input port ``received_wave`` ``v_m`` (√W)."""
            return self._received_port

        def get_sent_wave_output_port(self):
            """Output port ``sent_wave`` ``u_m`` (√W)."""
            return self._sent_port

        def get_master_force_output_port(self):
            """Output port ``master_force`` ``u_m^cmd`` (N) on the master."""
            return self._force_port

        def get_power_variables_output_port(self):
            """Output port ``power_variables`` ``[F_md (N), V_h (m/s)]``."""
            return self._power_port

        def Update(self, context, discrete_state):
            """Periodic update at ``t_k``: one master-side sample of (5.26)."""
            b, master_damping = self._parameters(context)
            velocity = self._state_port.Eval(context)[1]
            received = self._received_port.Eval(context)[0]
            sent, command, force = _master_step(received, velocity, b, master_damping)
            discrete_state.get_mutable_vector(self._sent_index).SetAtIndex(0, sent)
            discrete_state.get_mutable_vector(self._force_index).SetAtIndex(0, command)
            power = discrete_state.get_mutable_vector(self._power_index)
            power.SetAtIndex(0, force)
            power.SetAtIndex(1, velocity)

    return Impl


@TemplateSystem.define(
    "WaveVariableSlave_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def WaveVariableSlave_(T):
    """Scalar-type template of :class:`WaveVariableSlave`."""

    class Impl(_WaveSideMixin, LeafSystem_[T]):
        __doc__ = _SLAVE_DOC

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = WaveVariableConfig() if params is None else params
            _validate(params)
            self._params = params
            self._time_step = float(params.time_step)
            self._is_float = T is float
            self._vector = _slave_vector
            self.DeclareNumericParameter(BasicVector_[T](_slave_vector(params)))
            self._state_port = self.DeclareVectorInputPort("slave_state", 2)
            self._environment_port = self.DeclareVectorInputPort("environment_force", 1)
            self._received_port = self.DeclareVectorInputPort("received_wave", 1)
            self._sent_index = self.DeclareDiscreteState(1)
            self._force_index = self.DeclareDiscreteState(1)
            self._power_index = self.DeclareDiscreteState(2)
            self._error_index = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._time_step, offset_sec=0.0, update=self.Update
            )
            self._sent_port = self.DeclareStateOutputPort("sent_wave", self._sent_index)
            self._force_port = self.DeclareStateOutputPort(
                "slave_force", self._force_index
            )
            self._power_port = self.DeclareStateOutputPort(
                "power_variables", self._power_index
            )
            self._error_port = self.DeclareStateOutputPort(
                "position_error", self._error_index
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, converter=converter)

        def get_slave_state_input_port(self):
            """Input port ``slave_state`` = ``[x_s (m), Ve (m/s)]``."""
            return self._state_port

        def get_environment_force_input_port(self):
            """Input port ``environment_force`` (N): environment force on the slave."""
            return self._environment_port

        def get_received_wave_input_port(self):
            """Input port ``received_wave`` ``u_s`` (√W)."""
            return self._received_port

        def get_sent_wave_output_port(self):
            """Output port ``sent_wave`` ``v_s`` (√W)."""
            return self._sent_port

        def get_slave_force_output_port(self):
            """Output port ``slave_force`` ``u_s^cmd`` (N) on the slave."""
            return self._force_port

        def get_power_variables_output_port(self):
            """Output port ``power_variables`` ``[F_s (N), V_sd (m/s)]``."""
            return self._power_port

        def get_position_error_output_port(self):
            """Output port ``position_error`` ``Δx`` (m)."""
            return self._error_port

        def Update(self, context, discrete_state):
            """Periodic update at ``t_k``: one slave-side sample of (5.26)."""
            gains = self._parameters(context)
            velocity = self._state_port.Eval(context)[1]
            environment_force = self._environment_port.Eval(context)[0]
            received = self._received_port.Eval(context)[0]
            previous_error = context.get_discrete_state(self._error_index).GetAtIndex(0)
            sent, command, force, desired_velocity, error = _slave_step(
                received,
                velocity,
                environment_force,
                previous_error,
                gains,
                self._time_step,
            )
            discrete_state.get_mutable_vector(self._sent_index).SetAtIndex(0, sent)
            discrete_state.get_mutable_vector(self._force_index).SetAtIndex(0, command)
            power = discrete_state.get_mutable_vector(self._power_index)
            power.SetAtIndex(0, force)
            power.SetAtIndex(1, desired_velocity)
            discrete_state.get_mutable_vector(self._error_index).SetAtIndex(0, error)

    return Impl


WaveVariableMaster = WaveVariableMaster_[None]
WaveVariableSlave = WaveVariableSlave_[None]
WaveVariableMaster_.__doc__ = (
    "Scalar-type template of :class:`WaveVariableMaster` over ``T`` in "
    "``[float, AutoDiffXd]``; "
    "``WaveVariableMaster_[AutoDiffXd]`` is what ``ToAutoDiffXd()`` returns."
)
WaveVariableSlave_.__doc__ = (
    "Scalar-type template of :class:`WaveVariableSlave` over ``T`` in "
    "``[float, AutoDiffXd]``; "
    "``WaveVariableSlave_[AutoDiffXd]`` is what ``ToAutoDiffXd()`` returns."
)


def _linear_side(
    name,
    input_names,
    input_sizes,
    output_names,
    output_sizes,
    step,
    n_memory,
    time_step,
):
    """A discrete ``LinearSystem`` holding ``step``'s outputs as its state.

    ``step(memory, inputs) -> outputs`` must be linear; its matrices are found
    by evaluating it on unit vectors (exact: the maps are affine with no
    constant). The first ``n_memory`` inputs of ``step`` are fed back from
    the last ``n_memory`` outputs.
    """
    n_in, n_out = sum(input_sizes), sum(output_sizes)
    columns = []
    for i in range(n_memory + n_in):
        unit = np.zeros(n_memory + n_in)
        unit[i] = 1.0
        columns.append(np.asarray(step(unit[:n_memory], unit[n_memory:]), float))
    gain = np.array(columns).T  # (n_out, n_memory + n_in)
    a = np.zeros((n_out, n_out))
    if n_memory:
        a[:, n_out - n_memory :] = gain[:, :n_memory]
    system = LinearSystem(
        A=a,
        B=gain[:, n_memory:],
        C=np.eye(n_out),
        D=np.zeros((n_out, n_in)),
        time_period=time_step,
    )
    builder = DiagramBuilder()
    linear = builder.AddNamedSystem("linear", system)
    mux = builder.AddNamedSystem("inputs", Multiplexer(list(input_sizes)))
    demux = builder.AddNamedSystem("outputs", Demultiplexer(list(output_sizes)))
    builder.Connect(mux.get_output_port(0), linear.get_input_port())
    builder.Connect(linear.get_output_port(), demux.get_input_port(0))
    for i, port_name in enumerate(input_names):
        builder.ExportInput(mux.get_input_port(i), port_name)
    for i, port_name in enumerate(output_names):
        builder.ExportOutput(demux.get_output_port(i), port_name)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def MakeWaveVariableMasterDiagram(params=None):
    """Master side as a C++ discrete ``LinearSystem`` (ports of the Python block).

    Parameters
    ----------
    params : WaveVariableConfig, optional
        The gains, fixed at construction. The defaults are the §5.6 values.

    Returns
    -------
    Diagram
        Named ``"wave_master"``, with input ports ``master_state`` and
        ``received_wave`` (in that order, as the Python block) and output
        ports ``sent_wave``, ``master_force`` and ``power_variables``. It
        gives the same samples as
        :class:`WaveVariableMaster` to round-off. The state
        ``[u_m, u_m^cmd, F_md, V_h]`` is the ``LinearSystem``'s, named
        ``"linear"``.

    Raises
    ------
    ValueError
        If a gain is out of range.
    """
    params = WaveVariableConfig() if params is None else params
    _validate(params)

    def step(memory, inputs):
        _, velocity, received = inputs
        sent, command, force = _master_step(
            received, velocity, params.wave_impedance, params.master_damping
        )
        return [sent, command, force, velocity]

    return _linear_side(
        "wave_master",
        ["master_state", "received_wave"],
        [2, 1],
        ["sent_wave", "master_force", "power_variables"],
        [1, 1, 2],
        step,
        n_memory=0,
        time_step=params.time_step,
    )


def MakeWaveVariableSlaveDiagram(params=None):
    """Slave side as a C++ discrete ``LinearSystem`` (ports of the Python block).

    Parameters
    ----------
    params : WaveVariableConfig, optional
        The gains, fixed at construction. The defaults are the §5.6 values.

    Returns
    -------
    Diagram
        Named ``"wave_slave"``, with input ports ``slave_state``,
        ``environment_force`` and ``received_wave`` (the Python block's
        order) and output ports
        ``sent_wave``, ``slave_force``, ``power_variables`` and
        ``position_error``. The state is
        ``[v_s, u_s^cmd, F_s, V_sd, Δx]``; only ``Δx`` feeds back.

    Raises
    ------
    ValueError
        If a gain is out of range.
    """
    params = WaveVariableConfig() if params is None else params
    _validate(params)
    gains = _slave_vector(params)

    def step(memory, inputs):
        _, velocity, environment_force, received = inputs
        return list(
            _slave_step(
                received,
                velocity,
                environment_force,
                memory[0],
                gains,
                params.time_step,
            )
        )

    return _linear_side(
        "wave_slave",
        ["slave_state", "environment_force", "received_wave"],
        [2, 1, 1],
        ["sent_wave", "slave_force", "power_variables", "position_error"],
        [1, 1, 2, 1],
        step,
        n_memory=1,
        time_step=params.time_step,
    )


@dataclass
class WaveVariableController:
    """What :func:`AddWaveVariableController` added to the builder.

    Attributes
    ----------
    master : WaveVariableMaster or Diagram
        The master side. Wire ``master_state`` in and ``master_force`` out.
    slave : WaveVariableSlave or Diagram
        The slave side. Wire ``slave_state`` and ``environment_force`` in and
        ``slave_force`` out.
    master_to_slave : System
        Delay line for ``u_m`` (``DiscreteTimeDelay``, or a ``PassThrough``
        for ``d = 1``).
    slave_to_master : System
        Delay line for ``v_s``.
    delay_steps : int
        ``d = Td / T``, the one-way delay in samples.
    """

    master: object
    slave: object
    master_to_slave: object
    slave_to_master: object
    delay_steps: int


def AddWaveVariableController(
    builder, params, delay_sec, implementation="cpp", name="wave"
):
    """Add both sides of the wave controller and the two delay lines, wired.

    Parameters
    ----------
    builder : DiagramBuilder
        Receives the four blocks.
    params : WaveVariableConfig
        The controller's gains and ``time_step``.
    delay_sec : float
        One-way delay ``Td = d T`` (s) with ``d ≥ 1``. The slave at ``t_k``
        uses the master's wave from ``t_{k−d}``, and the master uses the
        slave's wave from ``t_{k−d}``.
    implementation : str
        ``"cpp"`` (default) for :func:`MakeWaveVariableMasterDiagram` and
        :func:`MakeWaveVariableSlaveDiagram`, which are fast and have fixed
        gains. ``"python"`` for :class:`WaveVariableMaster` and
        :class:`WaveVariableSlave`, whose gains are numeric parameters.
    name : str
        Prefix of the blocks' names: ``{name}_master``, ``{name}_slave``,
        ``{name}_master_to_slave`` and ``{name}_slave_to_master``.

    Returns
    -------
    WaveVariableController
        Handles to the blocks added.

    Raises
    ------
    ValueError
        If ``delay_sec`` is not a whole number ``d ≥ 1`` of samples, a gain
        is out of range, or ``implementation`` is unknown.

    Notes
    -----
    Each side's wave output is a state, so the direct wire carries one
    sample of latency. The delay lines therefore add ``d − 1`` samples (see
    :func:`~teleop_drake.systems.communication.AddDelayLine`). Drake has no
    ``Td = 0``: the channel would become an algebraic loop. ``Td = T`` is
    the closest, and it gives ``F_md = F_s`` and ``V_sd = V_h`` to
    ``O(T)``.
    """
    _validate(params)
    d = delay_samples(delay_sec, params.time_step)
    if d < 1:
        raise ValueError(
            f"delay_sec must be >= time_step={params.time_step} s (d >= 1 sample); "
            f"got {delay_sec}"
        )
    if implementation == "cpp":
        master = MakeWaveVariableMasterDiagram(params)
        slave = MakeWaveVariableSlaveDiagram(params)
    elif implementation == "python":
        master, slave = WaveVariableMaster(params), WaveVariableSlave(params)
    else:
        raise ValueError(
            f"implementation must be 'cpp' or 'python'; got {implementation!r}"
        )
    master = builder.AddNamedSystem(f"{name}_master", master)
    slave = builder.AddNamedSystem(f"{name}_slave", slave)
    extra = (d - 1) * params.time_step
    forward = AddDelayLine(
        builder, extra, params.time_step, 1, f"{name}_master_to_slave"
    )
    backward = AddDelayLine(
        builder, extra, params.time_step, 1, f"{name}_slave_to_master"
    )
    builder.Connect(master.GetOutputPort("sent_wave"), forward.get_input_port(0))
    builder.Connect(forward.get_output_port(0), slave.GetInputPort("received_wave"))
    builder.Connect(slave.GetOutputPort("sent_wave"), backward.get_input_port(0))
    builder.Connect(backward.get_output_port(0), master.GetInputPort("received_wave"))
    return WaveVariableController(master, slave, forward, backward, d)
