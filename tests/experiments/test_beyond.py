"""The ``beyond`` experiment (issue 17) in quick mode: claims, figures, results; helpers.

The quick schedule (soft 0–2.5 s, hard 2.5–5.5 s, soft 5.5–8.5 s) keeps every
claim's status of the full run (17 s); the value bands below hold for both.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from teleop_drake.experiments import beyond_adaptive as beyond

from teleop_drake.reproduce import to_jsonable

# id -> (expected status, value band); the bands are the quick and full runs'
# values widened by the run-to-run spread a change of schedule makes, far from
# the relation's threshold (1) so round-off cannot flip a status
CLAIMS = {
    "beyond.fixed_aggressive_unstable_on_hard": ("reproduced", (1.0, 1.0)),
    "beyond.adaptive_stable": ("reproduced", (1.0, 1.0)),
    # F–P on soft: adaptive Kf = 1 reflects Fe (error ≈ 0.06 N), conservative
    # Kf ≈ 0.3 leaves ≈ 70 % of Fe unfelt
    "beyond.adaptive_force_error_ratio_soft": ("reproduced", (0.01, 0.4)),
    # F–P: felt hard ≈ Kf ks Ke/(ks + Ke) ≈ 0.33 · 3333 N/m vs soft ≈ 283 N/m
    "beyond.inclusion_contrast": ("reproduced", (2.0, 8.0)),
    # P–P: the inclusion feels softer than the tissue
    "beyond.pp_inclusion_contrast": ("differs", (-1.0, 0.5)),
}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("beyond")
    return beyond.reproduce(out, quick=True, progress=lambda m: None), out


def test_quick_claims_have_the_full_runs_statuses(quick):
    res, _ = quick
    claims = {c.id: c for c in res.claims}
    assert set(claims) == set(CLAIMS)
    for cid, (status, (lo, hi)) in CLAIMS.items():
        c = claims[cid]
        assert c.status == status, (cid, c.value, c.note)
        assert lo <= c.value <= hi, (cid, c.value)
        assert c.note


def test_quick_results_are_complete_and_serialisable(quick):
    res, out = quick
    for name in beyond.CASES:
        case = res.results[name]
        table = case["table"]
        assert set(table) == set(beyond.SCHEMES), name
        for run, row in table.items():
            assert isinstance(row["verdict"], str), (name, run)
            assert math.isfinite(row["max_network_energy"]), (name, run)
            for label in ("soft", "hard"):
                # a diverged run ends before the later phases are complete
                mat = row["materials"][label]
                assert mat["n_windows"] >= 1 or "diverged" in row["verdict"], (
                    name,
                    run,
                    label,
                )
        a = case["analysis"]
        # the scenario: the soft-tuned gain is BIAS-safe on soft and not on hard
        assert (
            a["soft_margin_at_aggressive"]
            >= a["threshold"]
            > a["hard_margin_at_aggressive"]
        )
        assert a["conservative"] < a["aggressive"]
        # grid convergence of the BIAS-safe gains (quick: one 4× finer grid)
        for check in a["grid_check"]:
            assert check["gain_max_soft"] == a["gain_max_soft"], name
            assert check["gain_max_hard"] == a["gain_max_hard"], name
        # the best hand-specific fixed gain lies between the BIAS choices
        onset = case["onset"]
        assert a["conservative"] <= onset["last_stable"] <= a["aggressive"]
        assert case["observer_cost"]["observer_update_sec"] > 0
        assert case["runs"]["adaptive"]["schedule_replay_max_error"] == 0.0
    fp = res.results["force_position"]
    # F–P: the soft-tuned gain is the full reflection; the onset on hard is within
    # two candidates of the BIAS limit (BIAS nearly tight), P–P's is ≥ 10× above it
    assert fp["analysis"]["aggressive"] == 1.0
    ratio_fp = fp["onset"]["first_unstable"] / fp["analysis"]["gain_max_hard"]
    assert 1.0 < ratio_fp < 1.5
    pp = res.results["position_position"]
    assert pp["onset"]["last_stable"] / pp["analysis"]["gain_max_hard"] > 10
    json.dumps(to_jsonable(res.results))
    names = {p.name for p, _ in res.figures}
    assert names == {
        f"beyond_{c}_{f}.png"
        for c in ("fp", "pp")
        for f in (
            "scenario",
            "margin_gain",
            "estimate",
            "forces",
            "positions",
            "energy",
            "transparency",
        )
    }
    assert all((out / n).stat().st_size > 10_000 for n in names)


def test_safe_prefix():
    g = np.array([1.0, 2.0, 3.0, 4.0])
    tau = -1e-9
    assert beyond.safe_prefix(g, [1e-8, 1e-8, -1.0, 1e-8], tau) == 2.0  # no jump over 3
    assert beyond.safe_prefix(g, [1e-8] * 4, tau) == 4.0
    assert math.isnan(beyond.safe_prefix(g, [-1.0, 1e-8, 1e-8, 1e-8], tau))
    assert (
        beyond.safe_prefix(g, [-1e-9, -2e-9, 0, 0], tau) == 1.0
    )  # the boundary itself


def test_harmonic_ratio():
    # F = K x + B ẋ with x = x0 + A sin ωt: F/X = K + jωB exactly (least squares on
    # noiseless data, 1.3 periods: round-off only)
    t = np.arange(0.0, 1.3, 1e-3)
    w = 2 * np.pi
    x = 0.006 + 0.002 * np.sin(w * t)
    f = 300.0 * x + 10.0 * 0.002 * w * np.cos(w * t)
    z = beyond.harmonic_ratio(t, f, x, 1.0)
    assert z.real == pytest.approx(300.0, rel=1e-10)
    assert z.imag / w == pytest.approx(10.0, rel=1e-10)


def test_oscillation_index():
    t = np.arange(0.0, 2.0, 1e-3)
    intended = 1.0 + 0.5 * np.sin(2 * np.pi * t) + 0.1 * np.cos(4 * np.pi * t)
    # the intent's harmonics are removed exactly (least squares, round-off)
    assert beyond.oscillation_index(t, intended, 1.0) < 1e-12
    # a slow amplitude change is (nearly) removed block by block
    ramp = (1 + 0.5 * t) * np.sin(2 * np.pi * t) + 2.0
    assert beyond.oscillation_index(t, ramp, 1.0) < 0.02
    # 20 Hz chatter is not: its rms relative to the signal's, to the 1e-3 the
    # harmonics' leakage onto a 20 Hz sine over whole 1 s blocks allows
    chatter = intended + 0.2 * np.sin(2 * np.pi * 20 * t)
    expected = np.sqrt(0.02) / np.sqrt(np.mean(chatter**2))
    assert beyond.oscillation_index(t, chatter, 1.0) == pytest.approx(
        expected, rel=1e-3
    )
    assert math.isnan(beyond.oscillation_index(t[:10], chatter[:10], 1.0))


def test_material_metrics_count_chatter_and_contact_loss_as_failure():
    """A bounded run that chatters on hard is a failure there, not "stable"."""
    from types import SimpleNamespace

    cfg = beyond.BeyondConfig()
    tc = beyond._quick_config(cfg.force_position, cfg)  # soft 0–2.5, hard 2.5–5.5, soft
    t = np.arange(0.0, 8.5, tc.time_step)
    xm = 0.006 + 0.002 * np.sin(2 * np.pi * t)
    fe = 300.0 * (xm - 0.002)
    hard = (t >= 2.5) & (t < 5.5)
    # on hard: 25 Hz chatter that lifts the slave off the surface (Fe < 0 at troughs)
    fe = np.where(hard, fe + 2.0 * np.sin(2 * np.pi * 25 * t), fe)
    fe_contact = np.maximum(fe, 0.0)
    res = SimpleNamespace(
        t=t,
        master=np.stack([xm, np.zeros_like(t), fe_contact]),
        environment_force=-fe_contact,
        divergence_time=math.nan,
    )
    m = beyond.material_metrics(res, tc, cfg, 8.5)
    assert m["soft"]["failure"] == []
    assert m["hard"]["failure"] == ["chatter", "contact loss"]
    assert m["hard"]["oscillation"] > 10 * cfg.oscillation_limit
    # Fh = Fe exactly: zero force error and a static force ratio of 1 on soft
    assert m["soft"]["force_error"] == 0.0
    assert m["soft"]["static_force_ratio"] == pytest.approx(1.0, rel=1e-12)
    # the synthetic record has Fh/Xm = 300 N/m and no master dynamics, so the felt
    # stiffness (inertia mm ω² added back) is 300 + mm ω² to round-off
    omega = 2 * np.pi
    assert m["soft"]["stiffness_felt"] == pytest.approx(
        300.0 + tc.master.mass * omega**2, rel=1e-9
    )
    # a divergence verdict inside a hard phase is a failure of the hard material
    res.divergence_time = 3.0
    assert "diverged" in beyond.material_metrics(res, tc, cfg, 8.5)["hard"]["failure"]


def test_unmonitored_fixed_run_has_the_monitored_loop():
    """The fixed-gain runs leave out the monitor: it does not act on the loop.

    1.5 s of the F–P law at Kf = 1 on the soft tissue (past the first contact
    at ≈ 1.25 s): the manipulators' records are bit-identical with and without
    the estimator and observer.
    """
    cfg = beyond.BeyondConfig()
    tc = replace(cfg.force_position, scheme="fixed", fixed_gain=1.0)
    monitored, _ = beyond._run(tc, 1.5, cfg.divergence_limit)
    bare, _ = beyond._run(replace(tc, monitor=False), 1.5, cfg.divergence_limit)
    assert monitored.gain is not None and bare.gain is None
    for name in ("t", "master", "slave", "environment_force"):
        assert np.array_equal(getattr(monitored, name), getattr(bare, name)), name
    assert np.any(bare.environment_force != 0.0)
