"""NoisyQuantizingSampler: exactness, timing, noise statistics, determinism, errors."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine, ZeroOrderHold

from teleop_drake.systems.sensors import (
    AddNoisyQuantizingSampler,
    NoisyQuantizingSampler,
    SensorConfig,
    draw_sensor_noise,
    quantize,
)

T = 1e-3  # s


def run(sampler, duration=0.5, amplitude=0.01, frequency=7.0):
    """Sine → sampler, with the sampler's output and the true input logged every T."""
    b = DiagramBuilder()
    source = b.AddNamedSystem(
        "source", Sine(amplitude, frequency, 0.3, sampler.get_u_input_port().size())
    )
    block = b.AddNamedSystem("sensor", sampler)
    b.Connect(source.get_output_port(0), block.get_u_input_port())
    zoh = b.AddNamedSystem("zoh", ZeroOrderHold(T, block.get_u_input_port().size()))
    b.Connect(source.get_output_port(0), zoh.get_input_port())
    logs = [
        LogVectorOutput(p, b, publish_period=T)
        for p in (
            block.get_y_output_port(),
            source.get_output_port(0),
            zoh.get_output_port(),
        )
    ]
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return [lg.FindLog(ctx).data() for lg in logs], logs[0].FindLog(ctx).sample_times()


def test_quantize():
    # dyadic values: exact ratios, so the ties are real ties (halves round up)
    np.testing.assert_array_equal(
        quantize([0.1, 0.125, 0.375, 0.3, -0.125, -0.126], 0.25),
        [0.0, 0.25, 0.5, 0.25, 0.0, -0.25],
    )
    assert quantize(0.49999999999999994, 1.0) == 0.0  # ⌊q + ½⌋ would give 1
    # 0.075 / 0.05 rounds to 1.4999999999999998 (0.075 < 1.5 · 0.05 in binary)
    assert quantize(0.075, 0.05) == 0.05
    np.testing.assert_array_equal(
        quantize([1.234, -5.0], 0.0), [1.234, -5.0]
    )  # r = 0: identity
    np.testing.assert_array_equal(quantize([0.3, 0.3], [0.0, 0.25]), [0.3, 0.25])


def test_ideal_feedthrough_sampler_is_exact():
    (y, u, _), _ = run(NoisyQuantizingSampler(T, 2))
    np.testing.assert_array_equal(y, u)  # zero noise, zero resolution: y ≡ u


def test_ideal_held_sampler_equals_zero_order_hold():
    (y, _, zoh), _ = run(NoisyQuantizingSampler(T, 2, held_output=True))
    np.testing.assert_array_equal(y, zoh)  # sample for sample, incl. the initial 0


def test_noisy_quantized_samples_and_timing():
    # Feedthrough form: the log at t_k (read before the updates at t_k, like a
    # discrete consumer) is exactly Q(u(t_k) + w_k) with row k of the table.
    sampler = NoisyQuantizingSampler(
        T, 1, noise_std=2e-4, resolution=1e-4, n_samples=600, seed=7
    )
    (y, u, _), t = run(sampler)
    w = draw_sensor_noise([2e-4], 600, 7)
    np.testing.assert_array_equal(t, np.arange(t.size) * T)
    np.testing.assert_array_equal(y[0], quantize(u[0] + w[: t.size, 0], 1e-4))
    np.testing.assert_array_equal(sampler.noise_table(), w)
    # held form: the log at t_k shows y_{k-1} (0 at t = 0)
    held = NoisyQuantizingSampler(
        T, 1, noise_std=2e-4, resolution=1e-4, n_samples=600, seed=7, held_output=True
    )
    (yh, _, _), _ = run(held)
    assert yh[0, 0] == 0.0
    np.testing.assert_array_equal(yh[0, 1:], y[0, :-1])


def test_noise_statistics_and_determinism():
    n, sigma = 200_000, np.array([1e-4, 0.05])  # §7.4.4-scale channels (m, N)
    w = draw_sensor_noise(sigma, n, 123)
    np.testing.assert_array_equal(w, draw_sensor_noise(sigma, n, 123))
    assert not np.array_equal(w, draw_sensor_noise(sigma, n, 124))
    np.testing.assert_array_equal(
        draw_sensor_noise(sigma, 10, 123), w[:10]
    )  # prefix-stable
    # 4-sigma bounds of the sample mean (σ/√n) and standard deviation (σ/√(2n)).
    assert np.all(np.abs(w.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert np.all(np.abs(w.std(axis=0) / sigma - 1) < 4 / math.sqrt(2 * n))
    assert abs(np.corrcoef(w.T)[0, 1]) < 4 / math.sqrt(n)  # channels independent


def test_same_seed_same_samples_in_every_context():
    a = run(NoisyQuantizingSampler(T, 1, noise_std=1e-3, n_samples=600, seed=5))[0][0]
    b = run(NoisyQuantizingSampler(T, 1, noise_std=1e-3, n_samples=600, seed=5))[0][0]
    np.testing.assert_array_equal(a, b)


def test_running_past_the_table_raises():
    sampler = NoisyQuantizingSampler(T, 1, noise_std=1e-3, n_samples=10, seed=1)
    with pytest.raises(RuntimeError, match="noise table"):
        run(sampler, duration=0.05)


def test_add_helper_and_errors():
    from pydrake.systems.framework import DiagramBuilder as Builder

    b = Builder()
    s = AddNoisyQuantizingSampler(b, SensorConfig(0.0, 0.05), T, 10, 0, "force_sensor")
    assert (
        s.get_name() == "force_sensor"
        and not s.held_output()
        and s.noise_table() is None
    )
    with pytest.raises(ValueError, match="force_sensor.noise_std"):
        AddNoisyQuantizingSampler(
            Builder(), SensorConfig(-1.0, 0.0), T, 10, 0, "force_sensor"
        )
    with pytest.raises(ValueError, match="time_step"):
        NoisyQuantizingSampler(0.0, 1)
    with pytest.raises(ValueError, match="size"):
        NoisyQuantizingSampler(T, 0)
    with pytest.raises(ValueError, match="noise_std"):
        NoisyQuantizingSampler(T, 2, noise_std=[1.0])
    with pytest.raises(ValueError, match="resolution"):
        NoisyQuantizingSampler(T, 1, resolution=math.nan)
    with pytest.raises(ValueError, match="n_samples"):
        NoisyQuantizingSampler(T, 1, noise_std=1.0, seed=1)
    with pytest.raises(ValueError, match="seed"):
        NoisyQuantizingSampler(T, 1, noise_std=1.0, n_samples=10)
    with pytest.raises(ValueError, match="initial_output"):
        NoisyQuantizingSampler(T, 2, held_output=True, initial_output=[1.0])
    with pytest.raises(ValueError, match="n_samples"):
        draw_sensor_noise([1.0], 0, 1)


def test_one_channel_sampler_matches_the_array_quantiser_bit_for_bit():
    """A one-channel sampler computes in Python floats: its output is :func:`quantize` of
    the noisy input on arrays, bit for bit (ties, huge and tiny values, non-finite)."""
    rng = np.random.default_rng(7)
    r = 1e-4
    z = np.concatenate(
        [
            rng.normal(0.0, 0.01, 3000),
            (np.arange(-50, 50) + 0.5) * r,  # exact ties
            [0.49999999999999994 * r, -0.0, 1e300, -1e300, 5e-324],
        ]
    )
    for step, std in ((r, 0.0), (0.05, 0.0), (0.0, 0.0), (r, 1e-3)):
        sampler = NoisyQuantizingSampler(
            1e-3, 1, noise_std=std, resolution=step, n_samples=1, seed=3
        )
        context = sampler.CreateDefaultContext()
        w = 0.0 if std == 0 else sampler.noise_table()[0, 0]
        got = []
        for v in z:
            sampler.get_u_input_port().FixValue(context, [v])
            got.append(sampler.get_y_output_port().Eval(context)[0])
        expected = quantize(z + w if std else z, step)  # (-0.0 + 0.0 is +0.0)
        assert np.array_equal(np.array(got).view(np.int64), expected.view(np.int64))
    with np.errstate(invalid="ignore"):
        for v in (np.inf, -np.inf, np.nan):
            sampler.get_u_input_port().FixValue(context, [v])
            np.testing.assert_array_equal(
                sampler.get_y_output_port().Eval(context), quantize(v + w, r)
            )
