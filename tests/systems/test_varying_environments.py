"""Switching (palpation, §7.6.5) and deflating (bubble wrap, §7.4.5) environments."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    KelvinVoigtConfig,
    hunt_crossley_force,
    kelvin_voigt_force,
)
from teleop_drake.systems.varying_environments import (
    DeflatingKelvinVoigtEnvironment,
    SwitchingContactEnvironment,
)

T = 1e-3  # s
PVC = HuntCrossleyConfig(4000.0, 8000.0, 1.8, 0.0)
INCLUSION = HuntCrossleyConfig(15000.0, 15000.0, 1.8, 0.0)


class _Motion(LeafSystem):
    """[x, v] = [x0 + a sin(ωt), a ω cos(ωt)] (m, m/s)."""

    def __init__(self, x0, a=0.003, w=11.0):
        super().__init__()
        self._p = (x0, a, w)
        self.port = self.DeclareVectorOutputPort(
            "state", 2, self._calc, {self.time_ticket()}
        )

    def _calc(self, context, out):
        x0, a, w = self._p
        t = context.get_time()
        out.SetFromVector([x0 + a * math.sin(w * t), a * w * math.cos(w * t)])


def simulate(env, duration, x0):
    b = DiagramBuilder()
    motion = b.AddNamedSystem("motion", _Motion(x0))
    block = b.AddNamedSystem("env", env)
    b.Connect(motion.port, block.get_state_input_port())
    logs = [
        LogVectorOutput(p, b, publish_period=T)
        for p in (motion.port, block.get_force_output_port())
    ]
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return (
        logs[0].FindLog(ctx).sample_times(),
        logs[0].FindLog(ctx).data(),
        logs[1].FindLog(ctx).data()[0],
        block.GetMyContextFromRoot(ctx),
    )


def test_switching_force_is_the_active_sets_law():
    env = SwitchingContactEnvironment(
        [PVC, INCLUSION], first_switch_time=0.2, switch_period=0.1
    )
    t, state, force, _ = simulate(env, 0.45, 0.01)
    sets = [env.active_set(tk) for tk in t]
    # left-continuous: the sample at a switch time still sees the old set
    assert sets[199] == 0 and sets[200] == 0 and sets[201] == 1
    assert sets[300] == 1 and sets[301] == 0 and sets[401] == 1
    for j, p in enumerate((PVC, INCLUSION)):
        mask = np.array(sets) == j
        expected = hunt_crossley_force(state[0, mask], state[1, mask], p)
        np.testing.assert_allclose(
            force[mask], expected, rtol=1e-14, atol=0
        )  # pow ulps


def test_switching_state_and_kv_sets():
    kv = [
        KelvinVoigtConfig(300.0, 5.0, 0.0),
        KelvinVoigtConfig(900.0, 2.0, 0.0),
        KelvinVoigtConfig(100.0, 1.0, 0.0),
    ]
    env = SwitchingContactEnvironment(kv, first_switch_time=0.1, switch_period=0.1)
    t, state, force, ctx = simulate(env, 0.35, 0.005)
    assert env.GetActiveSet(ctx) == 0  # three switches (0.1, 0.2, 0.3) with 3 sets
    k = 250  # t = 0.25 s: set 2
    assert env.active_set(t[k]) == 2
    assert force[k] == pytest.approx(
        float(kelvin_voigt_force(state[0, k], state[1, k], kv[2])), rel=1e-15
    )
    _, _, outside, _ = simulate(SwitchingContactEnvironment(kv, 0.1, 0.1), 0.1, -0.01)
    assert np.all(outside == 0.0)  # never in contact


def test_switching_errors():
    with pytest.raises(ValueError, match=">= 2"):
        SwitchingContactEnvironment([PVC], 1.0, 1.0)
    with pytest.raises(TypeError, match="all"):
        SwitchingContactEnvironment([PVC, KelvinVoigtConfig()], 1.0, 1.0)
    with pytest.raises(ValueError, match="exponent"):
        SwitchingContactEnvironment([PVC, HuntCrossleyConfig(exponent=0.0)], 1.0, 1.0)
    with pytest.raises(ValueError, match="first_switch_time"):
        SwitchingContactEnvironment([PVC, INCLUSION], 0.0, 1.0)
    with pytest.raises(ValueError, match="switch_period"):
        SwitchingContactEnvironment([PVC, INCLUSION], 1.0, -1.0)


def test_deflating_stiffness_follows_contact_time():
    params = KelvinVoigtConfig(1000.0, 10.0, 0.0)
    env = DeflatingKelvinVoigtEnvironment(params, 100.0, 0.05, T)
    # x = 1 mm + 3 mm sin(11t): in contact on part of each cycle
    _t, state, force, ctx = simulate(env, 0.6, 0.001)
    contact = state[0] > 0
    # K on (t_k, t_{k+1}] uses τ_{k+1} = T·#{j ≤ k: δ_j > 0}; the log at t_k
    # (before the update at t_k) shows the force with K(τ_k).
    tau = T * np.concatenate([[0], np.cumsum(contact)[:-1]])
    stiffness = np.where(tau > 0, env.stiffness(tau), 1000.0)
    expected = np.where(contact, -(stiffness * state[0] + 10.0 * state[1]), 0.0)
    np.testing.assert_allclose(force, expected, rtol=1e-13, atol=1e-15)
    # AdvanceTo(0.6) ends before the update at 0.6: samples 0 … 599 counted
    assert env.GetContactTime(ctx) == pytest.approx(T * contact[:-1].sum(), abs=1e-12)
    assert env.stiffness(0.0) == 1000.0 and env.stiffness(1e3) == pytest.approx(100.0)


def test_deflating_errors():
    with pytest.raises(TypeError, match="KelvinVoigtConfig"):
        DeflatingKelvinVoigtEnvironment(PVC, 1.0, 1.0, T)
    with pytest.raises(ValueError, match="final_stiffness"):
        DeflatingKelvinVoigtEnvironment(KelvinVoigtConfig(), -1.0, 1.0, T)
    with pytest.raises(ValueError, match="time_constant"):
        DeflatingKelvinVoigtEnvironment(KelvinVoigtConfig(), 1.0, 0.0, T)
    with pytest.raises(ValueError, match="time_step"):
        DeflatingKelvinVoigtEnvironment(KelvinVoigtConfig(), 1.0, 1.0, 0.0)
