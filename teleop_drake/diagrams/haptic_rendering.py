"""Haptic rendering diagram (thesis §6.3).

Device (+ grasping hand) ← ZOH ← virtual wall H(z) ← sampler.

``MakeHapticRenderingDiagram(config) -> (diagram, handles)`` builds the
sampled-data loop of fig. 6.1 (position sampled) or fig. 6.4 (velocity
sampled)::

    operator_intent [x_ref, v_ref, F_ext] = 0 ─┐
                                               ▼
    virtual_wall ──F──► device_inputs ──► device (m, b; hand mh, bh, kh) ──[x, v]──┐
       ▲  (samples x or v at t_k = kT, holds F_k over [t_k, t_{k+1}))             │
       └──────────────────────────────────────────────────────────────────────────┘

The device is the ch. 5 master manipulator (:func:`MakeMasterPlant`) with the
operator's hand rigidly grasping it, ``Zh = mh s + bh + kh/s`` about a
resting intent (``x_ref = v_ref = F_ext = 0``). The wall force enters as the
control input ``um``. ``operator=None`` (or ``holding=False``) is the released
device, ``Zh = 0``. A passive
:class:`~teleop_drake.twoport.fourchannel.TransferFunction` ``Zh(s)`` is also
accepted; then the device is a generic ``LinearSystem`` with the same ports.

Two exact device models (``config.device_model``):

* ``"continuous"``: the continuous ``LinearSystem`` with the wall's *held*
  output as its input (the ZOH). At the sample instants it is exact up to the
  integrator's truncation error. Fixed-step RK5 (:func:`simulate_haptic`'s
  default) applied to ``ẋ = A x + B F_k`` with constant ``F_k`` is the degree-5
  Taylor polynomial of ``exp(A h)``. Its relative error per step is about
  ``(λ h)⁶/720``, with ``λ`` the largest ``|eigenvalue|`` of ``A`` (the
  device's ``(b + bh)/M``, the hand's ``√(kh/M)``). That is 1e-21 for
  ``λ h = 10⁻³``. Use ``substeps`` when ``λ T`` is not small. The stiff virtual
  spring lives in the discrete wall, not in ``A``.
* ``"discrete"``: Drake's ``DiscreteTimeApproximation`` of that plant (the
  exact ZOH discretisation), wired to the wall's *feedthrough* output with
  no hold. The plant samples the force itself. A hold in between would add
  one sample of delay (a discrete update at ``t_k`` reads the hold's value
  from before the updates at ``t_k``).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    DiscreteTimeApproximation,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
)

from teleop_drake.diagrams.simulation import (
    Record,
    Signal,
    last_sample_time,
    simulate,
)
from teleop_drake.haptics.device import DeviceModel, device_state_space
from teleop_drake.haptics.wall import VirtualWallConfig, check_virtual_wall
from teleop_drake.manipulator_models import ManipulatorConfig, OperatorConfig
from teleop_drake.systems.manipulators import MakeHandForceSensor, MakeMasterPlant
from teleop_drake.systems.sampling import MakeVirtualWall
from teleop_drake.twoport.fourchannel import TransferFunction

__all__ = [
    "DEVICE_MODELS",
    "HapticRenderingConfig",
    "HapticRenderingHandles",
    "MakeHapticRenderingDiagram",
    "haptic_energy",
    "MakeHapticSimulator",
    "simulate_haptic",
]

DEVICE_MODELS = ("continuous", "discrete")


@dataclass
class HapticRenderingConfig:
    """Everything :func:`MakeHapticRenderingDiagram` needs (SI units).

    The defaults are nominal values. The device is the Twin-Pantograph master
    of eq. (5.24). The wall is that of figs. 6.2(a) and 6.6 (``K = 10⁴ N/m``,
    ``B = 20 N·s/m``), sampled at the 1 kHz of the ch. 5 experiments.

    Attributes
    ----------
    device_mass : float
        Device mass ``m`` (kg, > 0).
    device_damping : float
        Device damping ``b`` (N·s/m, ≥ 0): inherent plus analog damping (§6.3.1).
    stiffness : float
        Virtual spring ``K`` (N/m, ≥ 0).
    damping : float
        Virtual damper ``B`` (N·s/m, finite).
    time_step : float
        Sample period ``T`` (s, > 0).
    sampling : str
        ``"position"`` (fig. 6.1) or ``"velocity"`` (fig. 6.4).
    method : str
        ``"backward_difference"`` or ``"tustin"``.
    operator : OperatorConfig or None
        The grasping hand (eq. (2.1)); ``None`` is the released device
        (``Zh = 0``). The factory also accepts a passive
        ``TransferFunction`` impedance ``Zh(s)`` (not loadable from YAML).
    initial_state : list of float
        Device ``[x_0 (m), v_0 (m/s)]`` at ``t = 0``. The wall is initialised
        consistently (:func:`~teleop_drake.haptics.wall.wall_initial_state`).
    device_model : str
        ``"continuous"`` or ``"discrete"`` (module docstring).
    wall_state_offset : float
        Added to the wall's consistent initial state (m). A nonzero value
        excites every loop mode (stability verdicts); 0 is consistent.
    """

    device_mass: float = 0.28
    device_damping: float = 0.27
    stiffness: float = 1.0e4
    damping: float = 20.0
    time_step: float = 1.0e-3
    sampling: str = "position"
    method: str = "backward_difference"
    operator: OperatorConfig | None = None
    initial_state: list[float] = field(default_factory=lambda: [0.0, 0.1])
    device_model: str = "continuous"
    wall_state_offset: float = 0.0

    def wall(self):
        """The :class:`~teleop_drake.haptics.wall.VirtualWallConfig` of this config."""
        return VirtualWallConfig(
            self.stiffness, self.damping, self.time_step, self.sampling, self.method
        )


@dataclass
class HapticRenderingHandles:
    """Named parts of a haptic rendering diagram.

    Attributes
    ----------
    device : LinearSystem
        The device (+ hand). State ``[x, v]`` (``OperatorConfig`` hand) or a
        canonical state (transfer-function hand); output ``[x, v]``.
    wall : LinearSystem
        The virtual wall (:func:`~teleop_drake.systems.sampling.MakeVirtualWall`).
    hand_force_sensor : MatrixGain
        Output ``Fh`` (N). For an ``OperatorConfig`` hand, its input is
        ``[x, v, um, x_ref, v_ref, F_ext]`` (:func:`MakeHandForceSensor`). For a
        transfer-function hand, it selects the device's third output.
    device_log, force_log : VectorLogSink
        ``[x, v]`` and the wall force, logged every ``T`` (at ``t_k``, before
        the updates at ``t_k``).
    time_step : float
        ``T`` (s).
    force_lag : int
        Samples by which ``force_log`` lags ``F_k``. It is 1 for the held
        wall: the log at ``t_k`` shows ``F_{k−1}``. It is 0 for the
        feedthrough wall.
    model : DeviceModel
    config : HapticRenderingConfig

    Notes
    -----
    Follows the :mod:`~teleop_drake.diagrams.simulation` handles protocol:
    :func:`~teleop_drake.diagrams.simulation.simulate` runs the diagram and
    :meth:`record` realigns the logs to the samples.
    """

    device: object
    wall: object
    hand_force_sensor: object
    device_log: object
    force_log: object
    time_step: float
    force_lag: int
    model: DeviceModel
    config: HapticRenderingConfig

    initialize_context = None
    monitored_signals = (("position", 0),)

    def monitored_positions(self, root_context):
        """The device position ``x`` (m) in the run's ``root_context``.

        ``nan`` if any state is not finite.
        """
        x = _device_state(self, root_context)
        return np.array([self.model.C[0] @ x if np.all(np.isfinite(x)) else math.nan])

    def record(self, root_context, end_time):
        """The logs in ``root_context`` at samples ``k = 0 … N−1``.

        Here ``N = ⌊end_time / T⌋``; fewer samples if the run stopped.

        Signals ``position`` ``x_k`` (m), ``velocity`` ``v_k`` (m/s) at
        ``t_k``, ``force`` ``F_k`` (N), the wall force held over
        ``[t_k, t_{k+1})`` (the logs realigned by ``force_lag``; ``F_{N−1}`` is
        the last force the held wall's log shows by ``t_N``), and ``energy``
        (:func:`haptic_energy`, J).
        """
        n_samples = math.floor(end_time / self.time_step + 1e-9)
        device = self.device_log.FindLog(root_context)
        states, times = device.data(), device.sample_times()
        forces = self.force_log.FindLog(root_context).data()[0]
        lag = self.force_lag
        n = min(states.shape[1], forces.size - lag, n_samples)
        x, v, f = (
            states[0, :n].copy(),
            states[1, :n].copy(),
            forces[lag : lag + n].copy(),
        )
        return Record(
            times[:n].copy(),
            {
                "position": Signal.of(x, "m"),
                "velocity": Signal.of(v, "m/s"),
                "force": Signal.of(f, "N"),
                "energy": Signal.of(haptic_energy(self.config, x, v, f), "J"),
            },
        )


def _check_config(cfg):
    check_virtual_wall(cfg.wall())
    if cfg.device_model not in DEVICE_MODELS:
        raise ValueError(
            f"device_model must be one of {DEVICE_MODELS}; got {cfg.device_model!r}"
        )
    state = np.asarray(cfg.initial_state, dtype=float)
    if state.shape != (2,) or not np.all(np.isfinite(state)):
        raise ValueError(
            f"initial_state must be two finite numbers [x0 (m), v0 (m/s)]; "
            f"got {cfg.initial_state!r}"
        )
    return state


def MakeHapticRenderingDiagram(config):
    """Build the haptic rendering loop of ``config`` (module docstring).

    Parameters
    ----------
    config : HapticRenderingConfig

    Returns
    -------
    (Diagram, HapticRenderingHandles)
        Exported outputs: ``device_state`` ``[x, v]``, ``wall_force`` ``F``
        and ``hand_force`` ``Fh``.

    Raises
    ------
    ValueError
        Invalid parameters (naming the field).
    """
    x0 = _check_config(config)
    T = float(config.time_step)
    operator = config.operator
    model = device_state_space(config.device_mass, config.device_damping, operator)
    discrete = config.device_model == "discrete"
    b = DiagramBuilder()
    if isinstance(operator, TransferFunction):
        # outputs [x, v, Fh]; Fh has feedthrough from the force (F and F_ext alike)
        n = model.A.shape[0]
        h = model.hand_force
        continuous = LinearSystem(
            model.A,
            np.hstack([model.B, np.zeros((n, 2)), model.B]),
            np.vstack([model.C, h[:, :-1]]),
            np.vstack(
                [
                    np.zeros((2, 4)),
                    np.hstack([h[:, -1:], np.zeros((1, 2)), h[:, -1:] + 1.0]),
                ]
            ),
        )
        x_init = np.linalg.lstsq(model.C, x0, rcond=None)[0]
        device = DiscreteTimeApproximation(continuous, T) if discrete else continuous
        device.configure_default_state(x_init)
        device = b.AddNamedSystem("device", device)
        state = b.AddNamedSystem("device_state_selector", MatrixGain(np.eye(2, 3)))
        b.Connect(device.get_output_port(), state.get_input_port())
        sensor = b.AddNamedSystem(
            "hand_force_sensor", MatrixGain(np.array([[0.0, 0.0, 1.0]]))
        )
        b.Connect(device.get_output_port(), sensor.get_input_port())
        state_port = state.get_output_port()
    else:
        master = ManipulatorConfig(
            float(config.device_mass), float(config.device_damping)
        )
        continuous = MakeMasterPlant(master, operator)
        device = DiscreteTimeApproximation(continuous, T) if discrete else continuous
        device.configure_default_state(x0)
        device = b.AddNamedSystem("device", device)
        sensor = b.AddNamedSystem(
            "hand_force_sensor", MakeHandForceSensor(master, operator)
        )
        state_port = device.get_output_port()
    wall = b.AddNamedSystem(
        "virtual_wall",
        MakeVirtualWall(
            config.wall(),
            held_output=not discrete,
            initial_state=x0,
            initial_offset=config.wall_state_offset,
        ),
    )
    inputs = b.AddNamedSystem("device_inputs", Multiplexer([1, 3]))
    intent = b.AddNamedSystem("operator_intent", ConstantVectorSource(np.zeros(3)))
    b.Connect(wall.get_output_port(), inputs.get_input_port(0))
    b.Connect(intent.get_output_port(), inputs.get_input_port(1))
    b.Connect(inputs.get_output_port(), device.get_input_port())
    b.Connect(state_port, wall.get_input_port())
    if not isinstance(operator, TransferFunction):
        sensor_in = b.AddNamedSystem("hand_force_sensor_inputs", Multiplexer([2, 4]))
        b.Connect(state_port, sensor_in.get_input_port(0))
        b.Connect(inputs.get_output_port(), sensor_in.get_input_port(1))
        b.Connect(sensor_in.get_output_port(), sensor.get_input_port())
    b.ExportOutput(state_port, "device_state")
    b.ExportOutput(wall.get_output_port(), "wall_force")
    b.ExportOutput(sensor.get_output_port(), "hand_force")
    device_log = LogVectorOutput(state_port, b, publish_period=T)
    device_log.set_name("device_log")
    force_log = LogVectorOutput(wall.get_output_port(), b, publish_period=T)
    force_log.set_name("force_log")
    diagram = b.Build()
    held = operator is not None and getattr(operator, "holding", True)
    diagram.set_name(
        f"haptic rendering ({config.sampling} sampled, {config.method}, "
        f"{'held' if held else 'released'}, {config.device_model} device)"
    )
    handles = HapticRenderingHandles(
        device,
        wall,
        sensor,
        device_log,
        force_log,
        T,
        0 if discrete else 1,
        model,
        config,
    )
    return diagram, handles


def haptic_energy(config, position, velocity, force):
    """The loop's mechanical energy at the sample instants (J).

    ``E_k = ½ M v_k² + S_k² / (2 (K + kh))``, where ``M = m + mh`` is the moving
    mass and ``S_k = K x̂_k + kh x_k`` is the total spring force. ``x̂_k`` is the
    position the virtual spring acts on: ``x_k`` when position is sampled, and
    the wall's integrated estimate ``K x̂_k = −F_k − B v_k`` when velocity is
    sampled. With position sampling this is ``½ M v² + ½ (K + kh) x²``, the
    kinetic energy plus both springs. With velocity sampling the wall has no
    absolute position. A held hand then leaves a one-parameter family of
    equilibria, where the hand's spring balances the wall's. ``E`` is the
    spring energy relative to that family: it is minimal over the offset
    ``x̂ − x`` that the continuous dynamics conserve, and it vanishes at every
    equilibrium. ``E = ½ M v²`` if ``K + kh = 0``.

    Parameters
    ----------
    config : HapticRenderingConfig
    position, velocity, force : array_like, shape (n,)
        ``x_k`` (m), ``v_k`` (m/s) and the force held from ``t_k``, ``F_k`` (N).

    Returns
    -------
    ndarray, shape (n,)
    """
    model = device_state_space(
        config.device_mass, config.device_damping, config.operator
    )
    x, v, f = (np.asarray(a, dtype=float) for a in (position, velocity, force))
    K, B = float(config.stiffness), float(config.damping)
    kh = model.static_stiffness
    wall_spring = K * x if config.sampling == "position" else -f - B * v
    energy = 0.5 * model.moving_mass * v**2
    if K + kh > 0:
        energy = energy + (wall_spring + kh * x) ** 2 / (2.0 * (K + kh))
    return energy


def MakeHapticSimulator(
    diagram, handles, *, integration_scheme="runge_kutta5", substeps=1
):
    """A ``Simulator`` with fixed-step integration at ``h = T / substeps``.

    Parameters
    ----------
    diagram, handles
        From :func:`MakeHapticRenderingDiagram`.
    integration_scheme : str
        Drake integrator name. The default is RK5: the module docstring
        explains why it is exact at the samples. A discrete device has no
        continuous state, so the integrator is never used.
    substeps : int
        Fixed steps per period (≥ 1).

    Returns
    -------
    Simulator
        Initialized.
    """
    if not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be an integer ≥ 1; got {substeps!r}")
    sim = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme=integration_scheme,
            max_step_size=handles.time_step / substeps,
            use_error_control=False,
        ),
        sim,
    )
    sim.Initialize()
    return sim


def _device_state(handles, context):
    ctx = handles.device.GetMyContextFromRoot(context)
    if handles.config.device_model == "discrete":
        return ctx.get_discrete_state_vector().CopyToVector()
    return ctx.get_continuous_state_vector().CopyToVector()


def simulate_haptic(
    diagram,
    handles,
    duration,
    *,
    integration_scheme="runge_kutta5",
    substeps=1,
    divergence_limit=1.0,
    check_every=100,
):
    """Simulate a haptic rendering diagram for ``duration`` s.

    Parameters
    ----------
    diagram, handles
        From :func:`MakeHapticRenderingDiagram`.
    duration : float
        s (> 0). The run ends at the last sample ``t_N ≤ duration``.
    integration_scheme, substeps
        See :func:`MakeHapticSimulator`.
    divergence_limit : float
        ``|x|`` (m) beyond which the run is declared unstable and stopped.
    check_every : int
        Samples between divergence checks (≥ 1).

    Returns
    -------
    SimulationResult
        :meth:`HapticRenderingHandles.record`'s signals up to ``t_N``,
        ``N = ⌊duration / T⌋``.
    """
    return simulate(
        diagram,
        handles,
        last_sample_time(duration, handles.time_step),
        integration_scheme=integration_scheme,
        substeps=substeps,
        divergence_limit=divergence_limit,
        check_every=check_every,
    )
