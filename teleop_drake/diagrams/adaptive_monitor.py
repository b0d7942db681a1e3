"""The online stability monitor of the adaptive teleoperator (§9.2.1): :func:`AddBiasMonitor`.

Estimation at the slave (ch. 7: noisy quantizing sensors, the online
estimator, its uncertainty), the estimate's channel to the master (delay
``Td``), and at the master the BIAS stability observer (ch. 3–4) with the
gain scheduler or a constant gain; wired by
:func:`~teleop_drake.diagrams.adaptive_teleoperation.MakeAdaptiveTeleoperationDiagram`.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import AffineSystem

from teleop_drake.diagrams.adaptive_teleoperation_config import make_margin_evaluator
from teleop_drake.estimation.contact_config import make_contact_estimator
from teleop_drake.systems.communication import AddDelayLine
from teleop_drake.systems.estimate_uncertainty import EstimateUncertainty
from teleop_drake.systems.estimators import OnlineEstimator
from teleop_drake.systems.ports import (
    MakeConstantSource,
    MakeNamedPortDiagram,
    MakeSignalBundle,
    MakeSignalRouter,
)
from teleop_drake.systems.sensors import AddNoisyQuantizingSampler
from teleop_drake.systems.stability_observer import GainScheduler, StabilityObserver
from teleop_drake.twoport.observer import BiasMarginEvaluator

__all__ = ["AddBiasMonitor", "BiasMonitor"]


@dataclass
class BiasMonitor:
    """The blocks :func:`AddBiasMonitor` added.

    Attributes
    ----------
    estimator : OnlineEstimator
        Slave side, named after ``cfg.estimator.name``.
    uncertainty : EstimateUncertainty
        ``"estimate_uncertainty"``.
    observer : StabilityObserver
        ``"stability_observer"`` (master side).
    scheduler : GainScheduler or None
        ``"gain_scheduler"`` (``scheme="adaptive"``), else ``None``.
    gain_source : System
        The scheduler, or the constant ``"fixed_gain"``.
    gain_port : OutputPort
        The gain for the master controller's ``gain`` input.
    evaluator : BiasMarginEvaluator
        The observer's precomputed networks.
    """

    estimator: object
    uncertainty: object
    observer: object
    scheduler: object
    gain_source: object
    gain_port: object
    evaluator: object


def AddBiasMonitor(builder, cfg, slave, duration, evaluator=None):
    """Add the online stability monitor of the adaptive teleoperator (§9.2.1).

    At the slave, noisy quantizing sensors of the penetration ``x_e − x_wall``
    and of the contact force feed the online estimator (ch. 7) and its
    uncertainty; the packet ``[K̂, B̂, σK, σB]`` crosses to the master with the
    delay ``Td``; there the BIAS stability observer (ch. 3–4) computes each
    candidate gain's margin and the gain scheduler (``scheme="adaptive"``) or a
    constant (``"fixed"``) gives the gain.

    Parameters
    ----------
    builder : DiagramBuilder
        Holds ``slave``, a named-port manipulator.
    cfg : AdaptiveTeleoperationConfig
        With ``law.time_step`` set (the controller period ``T``, s).
    slave : System
    duration : float
        Length (s) of the planned run: it sizes the sensors' noise tables.
    evaluator : BiasMarginEvaluator or None
        The observer's precomputed networks (``None``: :func:`make_margin_evaluator`).

    Returns
    -------
    BiasMonitor

    Raises
    ------
    TypeError, ValueError
        An ``evaluator`` of another type or for other gains.
    """
    b = builder
    T = float(cfg.law.time_step)
    scheduler = None
    if evaluator is None:
        evaluator = make_margin_evaluator(cfg)
    elif not isinstance(evaluator, BiasMarginEvaluator):
        raise TypeError(
            f"evaluator must be a BiasMarginEvaluator or None; got "
            f"{type(evaluator).__name__}"
        )
    elif evaluator.n_gain != len(cfg.gains) or np.any(
        evaluator.gains != np.asarray(cfg.gains, dtype=float)
    ):
        raise ValueError("evaluator.gains must equal config.gains")
    # slave side: estimator and uncertainty on the local measurements
    wall = float(cfg.environment.parameter_sets[0].wall_position)
    # penetration x_e - x_wall, as the affine map 1 · x + (-x_wall)
    penetration = b.AddSystem(
        MakeNamedPortDiagram(
            AffineSystem(
                np.zeros((0, 0)),
                np.zeros((0, 1)),
                np.zeros(0),
                np.zeros((1, 0)),
                np.ones((1, 1)),
                [-wall],
            ),
            [("position", 1)],
            [("penetration", 1)],
            "penetration",
            "offset",
        )
    )
    b.Connect(slave.GetOutputPort("position"), penetration.GetInputPort("position"))
    n_samples = math.floor(float(duration) / T + 1e-9) + 2
    position_seed, force_seed = np.random.SeedSequence(int(cfg.seed)).spawn(2)
    x_sensor = AddNoisyQuantizingSampler(
        b, cfg.position_sensor, T, n_samples, position_seed, "penetration_sensor"
    )
    f_sensor = AddNoisyQuantizingSampler(
        b, cfg.force_sensor, T, n_samples, force_seed, "force_sensor"
    )
    b.Connect(penetration.GetOutputPort("penetration"), x_sensor.get_u_input_port())
    b.Connect(slave.GetOutputPort("contact_force"), f_sensor.get_u_input_port())
    source = "input" if cfg.velocity_source == "true" else "filtered_difference"
    estimator = b.AddNamedSystem(
        cfg.estimator.name,
        OnlineEstimator(
            make_contact_estimator(cfg.estimator, T),
            T,
            velocity_source=source,
            velocity_cutoff=cfg.velocity_cutoff,
        ),
    )
    b.Connect(x_sensor.get_y_output_port(), estimator.get_penetration_input_port())
    b.Connect(f_sensor.get_y_output_port(), estimator.get_force_input_port())
    if source == "input":
        b.Connect(slave.GetOutputPort("velocity"), estimator.get_velocity_input_port())
    uncertainty = b.AddNamedSystem(
        "estimate_uncertainty", EstimateUncertainty(cfg.uncertainty, T)
    )
    b.Connect(
        estimator.get_estimate_output_port(), uncertainty.get_estimate_input_port()
    )
    b.Connect(
        estimator.get_prediction_error_output_port(),
        uncertainty.get_prediction_error_input_port(),
    )
    b.Connect(x_sensor.get_y_output_port(), uncertainty.get_penetration_input_port())
    b.Connect(estimator.get_contact_output_port(), uncertainty.get_contact_input_port())
    # the channel: [K̂, B̂, σK, σB] slave -> master, delay Td
    packet = b.AddSystem(
        MakeSignalBundle(
            [("estimate", 2), ("uncertainty", 2)], "packet", "estimate_packet"
        )
    )
    b.Connect(estimator.get_estimate_output_port(), packet.GetInputPort("estimate"))
    b.Connect(
        uncertainty.get_uncertainty_output_port(),
        packet.GetInputPort("uncertainty"),
    )
    to_observer = AddDelayLine(b, cfg.delay, T, 4, "delay_estimate_to_master")
    b.Connect(packet.GetOutputPort("packet"), to_observer.get_input_port(0))
    unpack = b.AddSystem(
        MakeSignalRouter(
            [("packet", 4)],
            [
                ("estimate", [("packet", 0), ("packet", 1)]),
                ("uncertainty", [("packet", 2), ("packet", 3)]),
            ],
            "estimate_unpack",
        )
    )
    b.Connect(to_observer.get_output_port(0), unpack.GetInputPort("packet"))
    # master side: observer, scheduler (or a constant gain), controller gain
    observer = b.AddNamedSystem(
        "stability_observer", StabilityObserver(evaluator, cfg.observer)
    )
    b.Connect(
        unpack.GetOutputPort("estimate"),
        observer.get_environment_estimate_input_port(),
    )
    b.Connect(
        unpack.GetOutputPort("uncertainty"),
        observer.get_estimate_uncertainty_input_port(),
    )
    damping = b.AddSystem(
        MakeConstantSource([float(cfg.operator_damping)], "damping", "operator_damping")
    )
    b.Connect(
        damping.GetOutputPort("damping"),
        observer.get_operator_damping_input_port(),
    )
    if cfg.scheme == "adaptive":
        scheduler = b.AddNamedSystem(
            "gain_scheduler", GainScheduler(cfg.gains, cfg.scheduler)
        )
        b.Connect(observer.get_margin_output_port(), scheduler.get_margin_input_port())
        gain_source = scheduler
        gain_port = scheduler.get_gain_output_port()
    else:
        gain_source = b.AddSystem(
            MakeConstantSource([float(cfg.fixed_gain)], "gain", "fixed_gain")
        )
        gain_port = gain_source.GetOutputPort("gain")
    return BiasMonitor(
        estimator, uncertainty, observer, scheduler, gain_source, gain_port, evaluator
    )
