"""Contact-probe diagram (ch. 7): structure, exact sampled loop, force law, sensors,
in-loop estimators, time-varying materials, determinism, divergence, config errors."""

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from scipy.signal import cont2discrete

from teleop_drake.diagrams.contact_probe import (
    ContactEnvironmentConfig,
    ContactProbeConfig,
    MakeContactProbeDiagram,
    material_params,
    simulate_contact,
)
from teleop_drake.diagrams.registry import MakeRegisteredDiagram
from teleop_drake.diagrams.simulation import SimulationHandles
from teleop_drake.estimation.contact import filtered_difference, rmse_percent
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    default_estimators,
    make_contact_estimator,
)
from teleop_drake.systems.environments import hunt_crossley_force
from teleop_drake.systems.probe import (
    ProbeTrajectoryConfig,
    pid_state_space,
    probe_reference,
)
from teleop_drake.systems.sensors import SensorConfig, draw_sensor_noise, quantize

T = 1e-3
IDEAL = SensorConfig()


def test_structure_and_names():
    diagram, handles = MakeContactProbeDiagram(ContactProbeConfig())
    names = [s.get_name() for s in diagram.GetSystems()]
    assert len(names) == len(set(names)) and all(
        n and not n.startswith("drake/") for n in names
    )
    for expected in (
        "probe",
        "controller",
        "reference",
        "environment",
        "position_sensor",
        "force_sensor",
        "hc_single_stage",
        "hc_double_stage",
        "kv",
    ):
        assert expected in names, expected
    outputs = [
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    ]
    assert {
        "probe_state",
        "contact_force",
        "measured_penetration",
        "measured_force",
        "kv_estimate",
    } <= set(outputs)
    assert handles.estimators["kv"].param_names() == ("stiffness", "damping")
    assert isinstance(handles, SimulationHandles)
    assert handles.monitored_signals == (("penetration", 0),)
    assert diagram.num_input_ports() == 0


def _closed_loop(cfg):
    """The exact sampled loop out of contact: ξ = [x, v, z], input x_d(t_k)."""
    m, b = cfg.probe.mass, cfg.probe.damping
    ad, bd, *_ = cont2discrete(
        (
            np.array([[0, 1], [0, -b / m]]),
            np.array([[0], [1 / m]]),
            np.eye(2),
            np.zeros((2, 1)),
        ),
        T,
        method="zoh",
    )
    A, B, C, _ = pid_state_space(cfg.controller, T)
    # z' = A z + B [r, x];  u = C z';  s' = ad s + bd u
    M = np.zeros((6, 6))
    N = np.zeros((6, 1))
    M[2:, 2:] = A
    M[2:, 0] = B[:, 1]
    N[2:, 0] = B[:, 0]
    M[:2, :2] = ad
    M[:2] += bd @ (C @ M[2:])
    N[:2] += bd @ (C @ N[2:])
    return M, N


def test_tracks_the_reference_out_of_contact_exactly():
    # Free motion (the material never reached), ideal sensors: the Drake run
    # must equal the exact ZOH recursion of plant + PID at the samples, to the
    # RK3 truncation (|A h| ≈ 1e-3: ~1e-12 relative per step).
    cfg = ContactProbeConfig(
        trajectory=replace(
            ProbeTrajectoryConfig.three_sines(),
            start_position=-0.02,
            bias=-0.01,
            delay=0.2,
            ramp_duration=0.5,
        ),
        position_sensor=IDEAL,
        force_sensor=IDEAL,
        estimators=[],
    )
    run = simulate_contact(cfg, duration=4.0)
    assert run.status == "completed" and np.all(run.force == 0.0)
    M, N = _closed_loop(cfg)
    xi = np.zeros(6)
    xi[0] = -0.02
    xi[2] = run.reference[0] - xi[0]
    x = np.empty(run.t.size)
    for k, r in enumerate(run.reference):
        x[k] = xi[0]
        xi = M @ xi + N[:, 0] * r
    np.testing.assert_allclose(run.penetration, x, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(run.reference, probe_reference(run.t, cfg.trajectory))
    # Tracking after the transients (ρ(M) = 0.988 per sample: e^{-24} by 2 s
    # after the ramp): |e| ≤ Σ a_i |S(e^{jω_i T})|, S the loop's sensitivity.
    z = np.exp(1j * np.array([4.0, 11.0, 15.0]) * T)
    bound = 0.0
    for zi, a in zip(z, [1e-3, 1.8e-3, 1.8e-3], strict=True):
        h = np.linalg.solve(zi * np.eye(6) - M, N)[0, 0]  # x/x_d
        bound += a * abs(1 - h)
    late = run.t > 2.7
    error = np.max(np.abs(run.penetration[late] - run.reference[late]))
    assert error <= bound + 1e-9
    assert bound < 1e-4  # < 0.1 mm against 4.6 mm of excitation


def test_logged_force_is_the_environment_law_and_sensors_are_exact():
    cfg = ContactProbeConfig(
        position_sensor=SensorConfig(2e-5, 1e-4),
        force_sensor=SensorConfig(0.01, 0.05),
        estimators=[],
        seed=11,
    )
    run = simulate_contact(cfg, duration=3.5)
    params = cfg.environment.hunt_crossley
    # F = −f_env: hunt_crossley_force evaluates the same law in numpy (pow may
    # differ from Python's by an ulp): 1e-14 relative.
    np.testing.assert_allclose(
        run.force,
        -hunt_crossley_force(run.penetration, run.velocity, params),
        rtol=1e-14,
        atol=0,
    )
    # before the push (t < 2 s) the probe rests on the surface, only jittered
    # into it by the controller's reaction to the encoder noise
    assert (
        run.force.max() > 1.0 and np.max(np.abs(run.force[run.t < 2.0])) < 0.02
    )  # 5 mN
    # sensors: Q(u(t_k) + w_k), the tables from SeedSequence(11).spawn(2)
    n = math.floor(3.5 / T + 1e-9) + 2
    pos_seed, force_seed = np.random.SeedSequence(11).spawn(2)
    wx = draw_sensor_noise([2e-5], n, pos_seed)[: run.t.size, 0]
    wf = draw_sensor_noise([0.01], n, force_seed)[: run.t.size, 0]
    np.testing.assert_array_equal(
        run.measured_penetration, quantize(run.penetration + wx, 1e-4)
    )
    np.testing.assert_array_equal(run.measured_force, quantize(run.force + wf, 0.05))


@pytest.fixture(scope="module")
def noisy_run():
    """Noisy, quantised sensors and the (7.18) velocity, seed 3, 3 s: shared by
    the determinism and the in-loop-equals-offline tests."""
    cfg = ContactProbeConfig(
        position_sensor=SensorConfig(2e-5, 1e-4),
        force_sensor=SensorConfig(0.01, 0.05),
        seed=3,
        duration=3.0,
    )
    return cfg, simulate_contact(cfg)


def test_determinism_and_seed(noisy_run):
    cfg, a = noisy_run
    b = simulate_contact(cfg)
    for name in ("penetration", "measured_penetration", "measured_force", "command"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in a.estimates:
        np.testing.assert_array_equal(
            a.estimates[name].params, b.estimates[name].params
        )
    # Another seed, another noise: the first second already differs (the force
    # noise, σ = 0.01 N, crosses a 0.05 N quantum boundary in ≈ 1 % of the
    # 1000 samples even before contact).
    c = simulate_contact(cfg, seed=1, duration=1.0)
    n = c.measured_force.size
    assert n > 900
    assert not np.array_equal(a.measured_force[:n], c.measured_force)


def test_in_loop_estimators_equal_offline_runs(noisy_run):
    # Every in-loop estimate equals the numpy estimator run offline on the
    # logged samples, bit for bit.
    cfg, run = noisy_run
    v = filtered_difference(run.measured_penetration, T, cfg.velocity_cutoff)
    for spec in cfg.estimators:
        offline = make_contact_estimator(spec, T).run(
            run.measured_penetration, v, run.measured_force
        )
        trace = run.estimates[spec.name]
        np.testing.assert_array_equal(trace.params, offline.params, err_msg=spec.name)
        np.testing.assert_array_equal(trace.prediction_error, offline.prediction_error)
        np.testing.assert_array_equal(trace.valid, offline.valid)
        np.testing.assert_array_equal(trace.in_contact, offline.in_contact)
        np.testing.assert_array_equal(trace.velocity, v)


def test_true_velocity_source():
    cfg = ContactProbeConfig(
        velocity_source="true",
        estimators=default_estimators()[:1],
        position_sensor=IDEAL,
        force_sensor=IDEAL,
    )
    run = simulate_contact(cfg, duration=2.5)
    np.testing.assert_array_equal(
        run.estimates["hc_single_stage"].velocity, run.velocity
    )


def test_palpation_environment_switches():
    env = replace(
        ContactEnvironmentConfig.palpation(), first_switch_time=2.6, switch_period=0.4
    )
    cfg = ContactProbeConfig(
        environment=env, estimators=[], position_sensor=IDEAL, force_sensor=IDEAL
    )
    run = simulate_contact(cfg, duration=3.5)
    block = MakeContactProbeDiagram(cfg)[1].environment
    sets = np.array([block.active_set(t) for t in run.t])
    assert set(sets[run.t > 2.0]) == {0, 1}
    for j, p in enumerate((material_params("pvc"), material_params("pvc_inclusion"))):
        mask = sets == j
        np.testing.assert_allclose(
            run.force[mask],
            -hunt_crossley_force(run.penetration[mask], run.velocity[mask], p),
            rtol=1e-14,
            atol=0,
        )


def test_bubble_wrap_environment_builds_and_softens():
    cfg = ContactProbeConfig(
        environment=ContactEnvironmentConfig.bubble_wrap(),
        trajectory=replace(
            ProbeTrajectoryConfig.three_sines(),
            bias=0.005,
            amplitudes=[],
            frequencies=[],
        ),
        estimators=[],
        position_sensor=IDEAL,
        force_sensor=IDEAL,
    )
    run = simulate_contact(cfg, duration=6.0)
    # constant 5 mm push from t = 3 s: the force decays as K(τ) (figs. 7.5–7.6)
    f = run.force
    assert f[3500] > f[4500] > f[5900] > 0


def test_divergence_is_a_result():
    # kd = 2000 N·s/m with the backward difference: the sampled loop is unstable
    cfg = ContactProbeConfig(
        controller=replace(ContactProbeConfig().controller, derivative_gain=2000.0),
        estimators=default_estimators()[:1],
        position_sensor=IDEAL,
        force_sensor=IDEAL,
        initial_state=[0.001, 0.0],
    )
    run = simulate_contact(cfg, duration=2.0, divergence_limit=0.05)
    assert run.status == "unstable" and run.message.startswith("unstable at t")
    assert 0 < run.t.size < 2000
    # between checks the state overflows and the estimator refuses inf: still
    # a result, with the samples logged so far
    run = simulate_contact(cfg, duration=2.0, check_every=2000)
    assert run.status == "unstable" and "finite" in run.message
    assert (
        run.t.size > 0
        and run.estimates["hc_single_stage"].params.shape[0] == run.t.size
    )


@pytest.mark.parametrize(
    "change, match",
    [
        ({"time_step": 0.0}, "time_step"),
        ({"velocity_source": "encoder"}, "velocity_source"),
        ({"velocity_cutoff": 0.0}, "velocity_cutoff"),
        ({"duration": -1.0}, "duration"),
        ({"seed": -1}, "seed"),
        ({"initial_state": [0.0]}, "initial_state"),
        ({"environment": ContactEnvironmentConfig(kind="spring")}, "environment.kind"),
        (
            {
                "environment": ContactEnvironmentConfig(
                    hunt_crossley=replace(material_params("pvc"), wall_position=0.01)
                )
            },
            "environment.hunt_crossley.wall_position",
        ),
        (
            {"estimators": [ContactEstimatorConfig(), ContactEstimatorConfig()]},
            "unique",
        ),
        ({"estimators": [ContactEstimatorConfig(name="probe")]}, "reserved"),
        ({"estimators": [ContactEstimatorConfig(core="bls")]}, "hc_single_stage.core"),
        (
            {"estimators": [ContactEstimatorConfig(forgetting_initial=1.5)]},
            "forgetting_initial",
        ),
        (
            {
                "estimators": [
                    ContactEstimatorConfig(model="kelvin_voigt", core="blmf", window=1)
                ]
            },
            "window",
        ),
        (
            {
                "controller": replace(
                    ContactProbeConfig().controller, proportional_gain=-1.0
                )
            },
            "controller.proportional_gain",
        ),
        ({"position_sensor": SensorConfig(-1.0, 0.0)}, "position_sensor.noise_std"),
    ],
)
def test_config_errors(change, match):
    with pytest.raises(ValueError, match=match):
        MakeContactProbeDiagram(replace(ContactProbeConfig(), **change))


def test_yaml_config_loads():
    cfg = yaml_load_typed(
        schema=ContactProbeConfig,
        data="""
duration: 2.0
velocity_cutoff: .inf
environment: {kind: kelvin_voigt, kelvin_voigt: {stiffness: 500.0, damping: 4.0,
              wall_position: 0.0}}
estimators:
  - {name: kv_bls, model: kelvin_voigt, core: bls, window: 300,
     initial_stiffness: 0.0, outside_contact: reset}
""",
    )
    _diagram, handles = MakeContactProbeDiagram(cfg)
    assert list(handles.estimators) == ["kv_bls"] and handles.n_samples == 2002


def test_registry_entries_build():
    for name in ("contact_probe_rubber_ball", "contact_probe_palpation"):
        _diagram, handles = MakeRegisteredDiagram(name)
        assert handles.time_step == T and handles.estimators


@pytest.mark.slow
def test_realtime_factor_three_estimators():
    # 10 s at 1 kHz with the three §7.6 estimators (report's timing).
    cfg = ContactProbeConfig(
        position_sensor=SensorConfig(2e-5, 1e-4), force_sensor=SensorConfig(0.01, 0.05)
    )
    best = math.inf
    for _ in range(2):
        start = time.perf_counter()
        run = simulate_contact(cfg, duration=10.0)
        best = min(best, run.wall_time)
        assert run.status == "completed"
    print(
        f"real-time factor {10.0 / best:.2f} (wall {best:.2f} s, total "
        f"{time.perf_counter() - start:.2f} s)"
    )
    F = run.measured_force
    for name, trace in run.estimates.items():
        print(
            name,
            trace.params[-1],
            rmse_percent(F, F - trace.prediction_error, T, trace.in_contact),
        )
