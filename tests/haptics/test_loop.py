"""The one numpy implementation of the sampled haptic loop (teleop_drake.haptics.loop)."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from teleop_drake.haptics.device import device_state_space
from teleop_drake.haptics.loop import (
    closed_loop_increment,
    loop_increment,
    released_zoh_increment,
    sampled_output,
    zoh_increment,
)
from teleop_drake.haptics.wall import VirtualWallConfig, wall_difference_equation
from teleop_drake.manipulator_models import OperatorConfig

CASES = [
    (s, m) for s in ("position", "velocity") for m in ("backward_difference", "tustin")
]


def test_released_closed_form_is_the_expm_discretisation():
    rng = np.random.default_rng(3)
    m = rng.uniform(0.05, 2.0, 200)
    b = np.where(rng.random(200) < 0.2, 0.0, rng.uniform(0.0, 50.0, 200))
    T = 10 ** rng.uniform(-4, -1, 200)
    dphi, gamma = released_zoh_increment(m, b, T)
    assert dphi.shape == (200, 2, 2) and gamma.shape == (200, 2, 1)
    for i in range(200):
        model = device_state_space(m[i], b[i])
        d_ref, g_ref = zoh_increment(model.A, model.B, T[i])
        ad, bd, *_ = cont2discrete(
            (model.A, model.B, np.eye(2), np.zeros((2, 1))), T[i], method="zoh"
        )
        # Two exact formulas evaluated differently (closed form vs Padé expm):
        # 1e-12 of each entry's scale is a few hundred ulp.
        np.testing.assert_allclose(
            dphi[i], d_ref, rtol=1e-12, atol=1e-12 * np.abs(d_ref).max()
        )
        np.testing.assert_allclose(gamma[i], g_ref, rtol=1e-12, atol=0)
        np.testing.assert_allclose(np.eye(2) + dphi[i], ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(gamma[i], bd, rtol=1e-12, atol=0)


def test_batched_increment_equals_each_loop_bit_for_bit():
    rng = np.random.default_rng(4)
    m, b = rng.uniform(0.2, 2, 7), rng.uniform(0, 4, 7)
    K, B, T = rng.uniform(1e3, 3e4, 7), rng.uniform(-5, 20, 7), 1e-3
    dphi, gamma = released_zoh_increment(m, b, T)
    from teleop_drake.haptics.wall import wall_coefficients

    batch = closed_loop_increment(
        dphi,
        gamma,
        sampled_output("position"),
        wall_coefficients(K, B, T, "position", "backward_difference"),
    )
    for i in range(7):
        one = closed_loop_increment(
            dphi[i],
            gamma[i],
            sampled_output("position"),
            wall_coefficients(K[i], B[i], T, "position", "backward_difference"),
        )
        np.testing.assert_array_equal(batch[i], one)


@pytest.mark.parametrize("sampling, method", CASES)
def test_loop_increment_is_the_difference_equation(sampling, method):
    """One step of ``M`` equals the plant update and the wall's equations written out."""
    hand = OperatorConfig(0.4, 3.0, 150.0)
    wall = VirtualWallConfig(2e4, 15.0, 1e-3, sampling, method)
    m, b = 0.3, 0.5
    model = device_state_space(m, b, hand)
    dphi, gamma = zoh_increment(model.A, model.B, wall.time_step)
    a, bw, c, d = wall_difference_equation(wall)
    c_y = sampled_output(sampling)
    M = np.eye(3) + closed_loop_increment(dphi, gamma, c_y, (a, bw, c, d))
    s, w = np.array([1e-3, -0.02]), 3e-4
    y = float((c_y @ s)[0])
    force = c * w + d * y
    expected = np.r_[s + dphi @ s + gamma[:, 0] * force, a * w + bw * y]
    np.testing.assert_allclose(M @ np.r_[s, w], expected, rtol=1e-14, atol=1e-18)
    # loop_increment drops no state here (c ≠ 0, hand spring, K > 0 only deflates velocity walls)
    D = loop_increment(b, m, wall, hand)
    assert D.shape == ((2, 2) if sampling == "velocity" else (3, 3))
