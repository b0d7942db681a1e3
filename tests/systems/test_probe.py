"""The probe's blocks (teleop_drake.systems.probe): reference trajectories and PID."""

import math
from dataclasses import replace

import numpy as np
import pytest

from teleop_drake.systems.probe import (
    ProbeControllerConfig,
    ProbeReference,
    ProbeTrajectoryConfig,
    check_trajectory,
    pid_state_space,
    probe_reference,
)


def test_reference_trajectories():
    p = ProbeTrajectoryConfig.three_sines()
    assert probe_reference(1.99, p) == 0.0  # held during the 2 s delay (§7.5.5)
    t = np.array([3.0, 4.5, 7.25])  # after the 1 s ramp
    expected = (
        0.010
        + 1e-3 * np.sin(4 * (t - 2))
        + 1.8e-3 * (np.sin(11 * (t - 2)) + np.sin(15 * (t - 2)))
    )
    np.testing.assert_allclose(probe_reference(t, p), expected, rtol=1e-15)
    one = ProbeTrajectoryConfig.one_sine()
    assert probe_reference(5.0, one) == pytest.approx(
        0.010 + 1.8e-3 * math.sin(33.0), rel=1e-15
    )
    assert ProbeTrajectoryConfig.two_sines().frequencies == [11.0, 15.0]
    pulses = ProbeTrajectoryConfig.square_pulses()
    # (7.25): low −15 mm, high +5 mm after the 1 s edge, plus a sin(20πτ)
    tau = np.array([5.0, 15.0])
    x = probe_reference(2.0 + tau, pulses)
    np.testing.assert_allclose(
        x, [0.005, -0.015] + 1e-3 * np.sin(20 * np.pi * tau), rtol=0, atol=1e-15
    )
    with pytest.raises(ValueError, match="trajectory.kind"):
        probe_reference(0.0, replace(p, kind="ramp"))
    with pytest.raises(ValueError, match="pulse_edge"):
        probe_reference(0.0, replace(pulses, pulse_edge=15.0))


def test_reference_block_outputs_the_trajectory_at_the_context_time():
    p = ProbeTrajectoryConfig.three_sines()
    block = ProbeReference(p)
    context = block.CreateDefaultContext()
    for t in (0.0, 2.5, 7.25):
        context.SetTime(t)
        x = block.get_position_output_port().Eval(context)
        assert x[0] == probe_reference(t, p)  # the same function, bit for bit
    assert block.params() == p and block.params() is not p


def test_check_trajectory_names_the_field():
    with pytest.raises(ValueError, match="trajectory.delay"):
        check_trajectory(replace(ProbeTrajectoryConfig(), delay=-1.0))


def test_pid_one_step_is_the_printed_recursion():
    """One step of (A, B, C) from rest against the recursion in the docstring."""
    params = ProbeControllerConfig()
    T = 1e-3
    A, B, C, D = pid_state_space(params, T)
    e = 2e-3  # x_d − x_m at t_0, from z = 0
    z = A @ np.zeros(4) + B @ np.array([e, 0.0])
    alpha = math.exp(-params.derivative_cutoff * T)
    d = (1 - alpha) / T * e
    kp, kd, ki = (
        params.proportional_gain,
        params.derivative_gain,
        params.integral_gain,
    )
    u = kp * e + kd * d + ki * T * e
    # a handful of products of O(1e3) gains: round-off ~1e-12 relative
    np.testing.assert_allclose(z, [e, T * e, d, u], rtol=1e-12)
    assert (C @ z)[0] == z[3] and not D.any()
    with pytest.raises(ValueError, match="derivative_cutoff"):
        pid_state_space(replace(params, derivative_cutoff=0.0), T)
