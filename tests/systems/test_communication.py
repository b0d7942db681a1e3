"""Communication channels: the constant delay line (thesis ch. 5's ``Td``) and the
jittery, lossy channel beyond the thesis.

The reference signal is a discrete counter ``x_{k+1} = x_k + 1`` (``x_0 = 0``),
so a direct wire shows the consumer ``u_k = x_k = k`` at ``t_k``. The consumer
copies its input into its state (``z_{k+1} = u``), so after the update at
``t_k`` it holds the value it read there. A delay of ``N`` samples must then
give ``z = k − N`` after tick ``k``, and 0 before the first sample arrives.
All values are small integers, so the comparisons are exact.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    DiscreteTimeDelay,
    LinearSystem,
    LogVectorOutput,
    PassThrough,
)

from teleop_drake.systems.communication import (
    AddDelayLine,
    AddJitteryDelayLine,
    DelaySchedule,
    JitteryDelayConfig,
    JitteryDelayLine,
    delay_samples,
    draw_delay_schedule,
)

T = 1e-3  # s, the thesis's 1 kHz loop (§5.7.1)


def _run_counter_through(add_channel, ticks):
    """Counter → channel → copying consumer; its state after ticks 0…ticks−1."""
    builder = DiagramBuilder()
    one = builder.AddSystem(ConstantVectorSource([1.0]))
    counter = builder.AddSystem(LinearSystem([[1.0]], [[1.0]], [[1.0]], [[0.0]], T))
    consumer = builder.AddSystem(LinearSystem([[0.0]], [[1.0]], [[1.0]], [[0.0]], T))
    builder.Connect(one.get_output_port(), counter.get_input_port())
    channel = add_channel(builder)
    builder.Connect(counter.get_output_port(), channel.get_input_port(0))
    builder.Connect(channel.get_output_port(0), consumer.get_input_port())
    # A log at t_k records the state before the update at t_k, i.e. the value
    # after tick k − 1; log one tick past the end.
    log = LogVectorOutput(consumer.get_output_port(), builder, publish_period=T)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(ticks * T)
    data = log.FindLog(simulator.get_context()).data()[0]
    assert data.size == ticks + 1
    return data[1:]


def _expected(ticks, n):
    return np.maximum(np.arange(ticks) - n, 0.0)


def test_direct_wire_is_the_zero_delay_reference():
    ticks = 20
    z = _run_counter_through(lambda b: b.AddSystem(PassThrough(1)), ticks)
    np.testing.assert_array_equal(z, _expected(ticks, 0))


@pytest.mark.parametrize("n", [0, 1, 3, 100])
def test_delay_line_gives_exactly_n_samples(n):
    ticks = n + 30
    z = _run_counter_through(
        lambda b: AddDelayLine(b, n * T, T, 1, f"delay_{n}"), ticks
    )
    np.testing.assert_array_equal(z, _expected(ticks, n))


def test_delay_line_blocks_and_names():
    builder = DiagramBuilder()
    none = AddDelayLine(builder, 0.0, T, 2, "none")
    line = AddDelayLine(builder, 0.1, T, 2, "line")
    assert isinstance(none, PassThrough) and none.get_name() == "none"
    assert isinstance(line, DiscreteTimeDelay) and line.get_name() == "line"
    assert line.get_input_port(0).size() == 2 and line.get_output_port(0).size() == 2
    # 100 samples = 99 buffered + the one of DiscreteTimeDelay's sampling.
    context = line.CreateDefaultContext()
    assert context.get_discrete_state_vector().size() == 100 * 2


@pytest.mark.parametrize(
    "delay, step, match",
    [
        (0.0015, 1e-3, "integer multiple"),
        (-1e-3, 1e-3, "delay_sec"),
        (1e-3, 0.0, "time_step"),
        (np.nan, 1e-3, "delay_sec"),
        (1e-3, np.inf, "time_step"),
    ],
)
def test_delay_line_validation(delay, step, match):
    with pytest.raises(ValueError, match=match):
        AddDelayLine(DiagramBuilder(), delay, step, 1, "bad")


def test_delay_tolerance_boundary():
    # Within 1e-9 s of a multiple is accepted; 2e-9 s off is not.
    assert delay_samples(0.1 + 0.9e-9, 1e-3) == 100
    with pytest.raises(ValueError, match="integer multiple"):
        delay_samples(0.1 + 2e-9, 1e-3)
    with pytest.raises(ValueError, match="size"):
        AddDelayLine(DiagramBuilder(), 0.0, 1e-3, 0, "bad")


def _constant_schedule(n_samples, n):
    return DelaySchedule(
        delay_steps=np.full(n_samples, n, dtype=np.int64),
        lost=np.zeros(n_samples, dtype=bool),
    )


def test_jittery_line_structure():
    line = JitteryDelayLine(T, 2, _constant_schedule(10, 3))
    assert line.get_u_input_port().get_name() == "u"
    assert line.get_delayed_u_output_port().get_name() == "delayed_u"
    assert not line.HasAnyDirectFeedthrough(), "state output, no algebraic loop"
    assert line.n_samples() == 10


@pytest.mark.parametrize("n", [1, 3, 100])
def test_jittery_line_without_jitter_or_loss_equals_the_delay_line(n):
    ticks = n + 30
    params = JitteryDelayConfig(time_step=T, delay_sec=n * T)
    z = _run_counter_through(
        lambda b: AddJitteryDelayLine(b, params, 1, ticks, seed=7, name="net"), ticks
    )
    reference = _run_counter_through(
        lambda b: AddDelayLine(b, n * T, T, 1, "line"), ticks
    )
    np.testing.assert_array_equal(z, reference)
    np.testing.assert_array_equal(z, _expected(ticks, n))


def test_loss_after_the_first_sample_holds_it():
    # Sample 0 (value 0) is overwritten by sample 1 (value 1), which arrives
    # at tick 1 + 2; every later sample is lost, so the output holds 1.
    ticks = 30
    lost = np.ones(ticks, dtype=bool)
    lost[:2] = False
    schedule = DelaySchedule(np.full(ticks, 2, dtype=np.int64), lost)
    z = _run_counter_through(
        lambda b: b.AddSystem(JitteryDelayLine(T, 1, schedule)), ticks
    )
    np.testing.assert_array_equal(z[:3], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(z[3:], np.ones(ticks - 3))


def test_certain_loss_keeps_the_initial_value():
    ticks = 20
    params = JitteryDelayConfig(time_step=T, delay_sec=2 * T, loss_probability=1.0)
    z = _run_counter_through(
        lambda b: AddJitteryDelayLine(b, params, 1, ticks, seed=1, name="net"), ticks
    )
    np.testing.assert_array_equal(z, np.zeros(ticks))


def test_out_of_order_arrivals_are_dropped():
    # Sample 0 takes 5 samples, sample 1 takes 1: sample 1 arrives first (tick
    # 2) and the late sample 0 (tick 5) must not replace it.
    schedule = DelaySchedule(
        np.array([5, 1, 9, 9, 9, 9, 9, 9]), np.zeros(8, dtype=bool)
    )
    z = _run_counter_through(lambda b: b.AddSystem(JitteryDelayLine(T, 1, schedule)), 8)
    np.testing.assert_array_equal(z, [0, 0, 1, 1, 1, 1, 1, 1])


def _reference_channel(schedule, ticks):
    """The docstring's definition, evaluated directly: y_k = u_{j*(k)}, u_j = j."""
    y = np.zeros(ticks)
    for k in range(ticks):
        arrived = [
            j
            for j in range(min(k, schedule.delay_steps.size))
            if j + schedule.delay_steps[j] <= k and not schedule.lost[j]
        ]
        y[k] = max(arrived) if arrived else 0.0
    return y


def test_jitter_and_loss_match_the_definition():
    ticks = 200
    params = JitteryDelayConfig(
        time_step=T, delay_sec=10 * T, jitter_sec=6 * T, loss_probability=0.3
    )
    schedule = draw_delay_schedule(params, ticks, seed=20111)
    # The draw spans the jitter (rint of U(−6, 6) around 10) and loses ~30 %.
    assert schedule.delay_steps.min() == 4 and schedule.delay_steps.max() == 16
    assert 0.2 < schedule.lost.mean() < 0.4  # binomial(200, 0.3): ±3.5 σ
    z = _run_counter_through(
        lambda b: b.AddSystem(JitteryDelayLine(T, 1, schedule)), ticks
    )
    np.testing.assert_array_equal(z, _reference_channel(schedule, ticks))
    assert np.all(np.diff(z) >= 0), "the newest-arrival rule never goes back in time"


def test_schedule_is_deterministic_per_seed():
    params = JitteryDelayConfig(
        time_step=T, delay_sec=5 * T, jitter_sec=3 * T, loss_probability=0.2
    )
    a = draw_delay_schedule(params, 500, seed=3)
    b = draw_delay_schedule(params, 500, seed=3)
    c = draw_delay_schedule(params, 500, seed=4)
    np.testing.assert_array_equal(a.delay_steps, b.delay_steps)
    np.testing.assert_array_equal(a.lost, b.lost)
    assert not np.array_equal(a.delay_steps, c.delay_steps)
    assert not np.array_equal(a.lost, c.lost)
    # The loss pattern of a seed does not depend on the jitter setting.
    no_jitter = JitteryDelayConfig(time_step=T, delay_sec=5 * T, loss_probability=0.2)
    np.testing.assert_array_equal(
        draw_delay_schedule(no_jitter, 500, seed=3).lost, a.lost
    )

    # And the simulated outputs follow.
    def run(seed):
        return _run_counter_through(
            lambda bld: AddJitteryDelayLine(bld, params, 1, 100, seed, "net"), 100
        )

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_running_past_the_schedule_raises():
    with pytest.raises(RuntimeError, match="schedule has 5 samples"):
        _run_counter_through(
            lambda b: b.AddSystem(JitteryDelayLine(T, 1, _constant_schedule(5, 1))), 8
        )


@pytest.mark.parametrize(
    "params, match",
    [
        (JitteryDelayConfig(delay_sec=0.0), "delay_sec"),
        (JitteryDelayConfig(delay_sec=0.0105), "integer multiple"),
        (JitteryDelayConfig(jitter_sec=-1e-3), "jitter_sec"),
        (JitteryDelayConfig(loss_probability=1.5), "loss_probability"),
        (JitteryDelayConfig(time_step=0.0), "time_step"),
    ],
)
def test_jittery_validation(params, match):
    with pytest.raises(ValueError, match=match):
        draw_delay_schedule(params, 10, seed=0)


def test_bad_schedules_are_rejected():
    with pytest.raises(ValueError, match="delay_steps"):
        JitteryDelayLine(T, 1, DelaySchedule(np.array([1, 0]), np.zeros(2, dtype=bool)))
    with pytest.raises(ValueError, match="same"):
        JitteryDelayLine(T, 1, DelaySchedule(np.array([1, 2]), np.zeros(3, dtype=bool)))
    with pytest.raises(ValueError, match="bool"):
        JitteryDelayLine(T, 1, DelaySchedule(np.array([1, 2]), np.zeros(2)))
    with pytest.raises(ValueError, match="n_samples"):
        draw_delay_schedule(JitteryDelayConfig(), 0, seed=0)
