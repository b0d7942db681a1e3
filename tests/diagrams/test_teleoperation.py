"""The teleoperation diagram: structure, cross-domain agreement, sampled-data exactness."""

import numpy as np
import pytest
from pydrake.systems.primitives import Linearize
from scipy.signal import cont2discrete

from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    ARCHITECTURES,
    EnvironmentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
)
from teleop_drake.manipulator_models import OperatorConfig, master_coefficients
from teleop_drake.systems.communication import delay_samples
from teleop_drake.systems.controllers import controller_state_space
from teleop_drake.twoport import four_channel_network


def test_every_system_is_named_and_ports_exported():
    d, h = MakeTeleoperationDiagram(TeleoperationConfig(delay=0.01), duration=1.0)
    names = {s.get_name() for s in d.GetSystems()}
    for expected in (
        "master",
        "slave",
        "master_controller",
        "slave_controller",
        "environment",
        "delay_master_to_slave_position",
        "delay_master_to_slave_force",
        "delay_slave_to_master_position",
        "delay_slave_to_master_force",
        "operator",
    ):
        assert expected in names, f"{expected} missing from {sorted(names)}"
    assert d.HasOutputPort("master_state_and_force") and d.HasOutputPort("slave_state")
    assert h.delay_steps == 10


@pytest.mark.parametrize("arch", sorted(ARCHITECTURES))
def test_linearised_diagram_matches_hybrid_matrix(arch):
    """Td = 0, continuous controllers: Drake's linearisation equals the two-port H.

    [Vh; Ve] = G [Fh; Fe] from the linearised diagram must satisfy
    Fh = h11 Vh + h12 Fe and -Ve = h21 Vh + h22 Fe with H from
    ``four_channel_network`` of the same (filtered) description. Residuals are
    normalised by the size of the terms; 1e-6 is the issue's bound (measured
    ~1e-9: round-off of (jωI - A)⁻¹ with |A| up to ~1e6 for the 2 ms filters).
    """
    cfg = TeleoperationConfig(
        architecture=arch,
        environment=EnvironmentConfig(kind="port"),
        continuous_controller=True,
    )
    d, h = MakeTeleoperationDiagram(cfg)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("port_forces").FixValue(ctx, np.zeros(2))
    lin = Linearize(
        d,
        ctx,
        input_port_index=d.GetInputPort("port_forces").get_index(),
        output_port_index=d.GetOutputPort("port_velocities").get_index(),
    )
    w = np.logspace(-1, 3, 61)
    n = lin.A().shape[0]
    G = np.array(
        [
            lin.C() @ np.linalg.solve(1j * wk * np.eye(n) - lin.A(), lin.B()) + lin.D()
            for wk in w
        ]
    )
    H = four_channel_network(w, h.architecture).h
    for j, (fh, fe) in enumerate(((1.0, 0.0), (0.0, 1.0))):
        vh, ve = G[:, 0, j], G[:, 1, j]
        r1 = fh - (H[:, 0, 0] * vh + H[:, 0, 1] * fe)
        r2 = -ve - (H[:, 1, 0] * vh + H[:, 1, 1] * fe)
        s1 = abs(fh) + abs(H[:, 0, 0] * vh) + abs(H[:, 0, 1] * fe)
        s2 = abs(ve) + abs(H[:, 1, 0] * vh) + abs(H[:, 1, 1] * fe)
        assert np.max(abs(r1) / s1) < 1e-6 and np.max(abs(r2) / s2) < 1e-6


def exact_recursion(cfg, h, K, B, slave0, duration):
    """The sampled-data loop built from scipy's exact ZOH discretisation."""
    T, N = cfg.time_step, h.delay_steps
    Am, Bm, row = master_coefficients(cfg.master, cfg.operator)
    Adm, Bdm, *_ = cont2discrete((Am, Bm, np.eye(2), np.zeros((2, 4))), T, "zoh")
    ms, bs = cfg.slave.mass, cfg.slave.damping
    As = np.array([[0, 1], [-K / ms, -(bs + B) / ms]])
    Ads, Bds, *_ = cont2discrete(
        (As, np.array([[0], [1 / ms]]), np.eye(2), np.zeros((2, 1))), T, "zoh"
    )
    ctl = {}
    for side in ("master", "slave"):
        A, Bc, C, D = controller_state_space(h.architecture, side)
        ctl[side] = cont2discrete((A, Bc, C, D), T, method=cfg.discretisation)[:4]
    X, S = np.zeros(2), np.asarray(slave0, float)
    xc = {s: np.zeros(ctl[s][0].shape[0]) for s in ctl}
    ym = ys = 0.0
    F = cfg.external_force
    lm_hist, ls_hist, out_m, out_s = [], [], [X], [S]
    for k in range(round(duration / T)):
        fh = row @ np.concatenate([X, [ym, 0.0, 0.0, F]])
        lm, ls = np.array([X[0], fh]), np.array([S[0], K * S[0] + B * S[1]])
        lm_hist.append(lm)
        ls_hist.append(ls)
        dm = lm_hist[k - N] if k - N >= 0 else np.zeros(2)
        ds = ls_hist[k - N] if k - N >= 0 else np.zeros(2)
        new = {}
        for side, u in (
            ("master", np.concatenate([lm, ds])),
            ("slave", np.concatenate([ls, dm])),
        ):
            a, b, c, d = ctl[side]
            new[side] = float((c @ xc[side] + d @ u)[0])
            xc[side] = a @ xc[side] + b @ u
        ym, ys = new["master"], new["slave"]
        X = Adm @ X + Bdm @ np.array([ym, 0.0, 0.0, F])
        S = Ads @ S + Bds @ np.array([ys])
        out_m.append(X)
        out_s.append(S)
    return np.array(out_m).T, np.array(out_s).T


@pytest.mark.parametrize(
    "arch, td",
    [
        ("delay_robust_toc_nonideal", 0.0),
        ("delay_robust_toc_nonideal", 0.005),
        ("position_position", 0.003),
        ("force_position", 0.0),
    ],
)
def test_sampled_data_loop_matches_exact_zoh(arch, td):
    """Simulated samples equal the exact ZOH recursion (plants by cont2discrete).

    Linear always-engaged environment, grasping operator, constant hand force and
    an initial slave offset. Tolerance 1e-9 relative to the motion: RK5 at
    accuracy 1e-12 integrates the continuous plants to ~5e-10 over 0.5 s.
    """
    K, B = 800.0, 2.0
    cfg = TeleoperationConfig(
        architecture=arch,
        delay=td,
        intent=None,
        external_force=0.5,
        environment=EnvironmentConfig(kind="linear", stiffness=K, damping=B),
    )
    d, h = MakeTeleoperationDiagram(cfg, duration=1.0)
    res = simulate(
        d,
        h,
        0.5,
        integration_scheme="runge_kutta5",
        accuracy=1e-12,
        initial_state={"slave": [0.01, 0.0]},
    )
    xm, xs = exact_recursion(cfg, h, K, B, [0.01, 0.0], 0.5)
    scale = max(np.abs(xm[0]).max(), np.abs(xs[0]).max())
    assert res.status == "completed"
    assert np.max(np.abs(res.master[0] - xm[0])) / scale < 1e-9
    assert np.max(np.abs(res.slave[0] - xs[0])) / scale < 1e-9


def test_divergence_is_reported_not_raised():
    """The ideal delay-robust law with a grasping hand diverges (one-sample force loop)."""
    cfg = TeleoperationConfig(architecture="delay_robust_toc", force_filter_tau=0.0)
    d, h = MakeTeleoperationDiagram(cfg, duration=2.0)
    res = simulate(d, h, 2.0)
    assert res.status == "unstable"
    assert res.message.startswith("unstable at t = ")
    assert res.t[-1] < 2.0


def test_same_config_same_numbers():
    cfg = TeleoperationConfig(
        delay=0.1, environment=EnvironmentConfig(kind="linear", stiffness=100.0)
    )
    runs = [
        simulate(*MakeTeleoperationDiagram(cfg, duration=1.0), 1.0) for _ in range(2)
    ]
    np.testing.assert_array_equal(
        runs[0].master, runs[1].master
    )  # deterministic: bitwise
    assert np.all(np.isfinite(runs[0].slave))


def test_bad_inputs():
    with pytest.raises(ValueError, match="multiple"):
        delay_samples(0.0015, 1e-3)
    with pytest.raises(ValueError, match="architecture must be one of"):
        MakeTeleoperationDiagram(TeleoperationConfig(architecture="magic"))
    with pytest.raises(ValueError, match="continuous_controller needs delay = 0"):
        MakeTeleoperationDiagram(
            TeleoperationConfig(delay=0.1, continuous_controller=True)
        )
    with pytest.raises(ValueError, match="environment.kind"):
        MakeTeleoperationDiagram(
            TeleoperationConfig(environment=EnvironmentConfig(kind="jelly"))
        )
    with pytest.raises(ValueError, match="operator.mass"):
        MakeTeleoperationDiagram(
            TeleoperationConfig(operator=OperatorConfig(mass=-1.0))
        )
