"""The ch7 contact-estimation experiment in quick mode: claims, tables, figures,
determinism, the in-loop == offline demonstration, and the helper statistics.

The §7.4 and §7.5–7.6 parts run once each (``parts``); the combined entry point
``ch7_contact_estimation.reproduce`` is checked on those outputs (``quick``)."""

import json
import math
from dataclasses import replace

import pytest
from teleop_drake.experiments import ch7_contact_data as shared
from teleop_drake.experiments import ch7_contact_estimation as ch7
from teleop_drake.experiments import ch7_hunt_crossley as ch7_hc
from teleop_drake.experiments import ch7_kv_identification as ch7_kv

from teleop_drake.reproduce import to_jsonable

KV_IDS = {
    "ch7.block_methods_converge_fastest",
    "ch7.block_methods_lowest_rmse",
    "ch7.ewrls_rmse_below_sprls_soft",
    "ch7.window_rmse_directions",
    "ch7.small_window_noisier",
    "ch7.blmf_less_noisy_than_bls_small_window",
    "ch7.blmf_highest_cost",
}
HC_IDS = {
    "ch7.single_stage_insensitive_to_initial_values",
    "ch7.double_stage_sensitive",
    "ch7.rmse_single_lt_double",
    "ch7.rmse_hc_lt_kv",
    "ch7.single_stage_converges_faster_than_double",
    "ch7.single_stage_repeatable",
    "ch7.validity_rubber_ball",
    "ch7.validity_sponge_after_5s",
    "ch7.validity_pvc",
    "ch7.one_sine_converges_slower",
    "ch7.one_sine_convergence_time",
    "ch7.sprls_tracks_inclusion",
    "ch7.kv_negative_force",
}
EXPECTED_IDS = KV_IDS | HC_IDS


def _silent(message):
    pass


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch7_contact")
    kv = ch7_kv.reproduce(out, quick=True, progress=_silent)
    hc = ch7_hc.reproduce(out, quick=True, progress=_silent)
    return out, kv, hc


@pytest.fixture(scope="module")
def quick(parts):
    # the combined entry point, with each part's reproduce answered by its run above
    out, kv, hc = parts
    calls = []

    def cached(output):
        def reproduce(out_dir, *, quick, progress):
            calls.append((out_dir, quick, progress))
            return output

        return reproduce

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ch7_kv, "reproduce", cached(kv))
        mp.setattr(ch7_hc, "reproduce", cached(hc))
        res = ch7.reproduce(out, quick=True, progress=_silent)
    assert calls == [(out, True, _silent)] * 2  # §7.4 first, then §7.5–7.6
    return out, res


def test_parts(parts, quick):
    _, kv, hc = parts
    _, res = quick
    assert [c.id for c in kv.claims] + [c.id for c in hc.claims] == [
        c.id for c in res.claims
    ]
    assert {c.id for c in kv.claims} == KV_IDS and {c.id for c in hc.claims} == HC_IDS
    assert res.figures == kv.figures + hc.figures
    assert list(kv.results["tables"]) == [
        "table_7_1",
        "table_7_2",
        "table_7_3",
        "table_7_4",
        "convergence_7_4",
    ]
    assert list(hc.results["tables"]) == [
        "tables_7_6_7_8_7_10",
        "final_estimates",
        "convergence_7_6",
    ]
    assert list(res.results["tables"]) == [*kv.results["tables"], *hc.results["tables"]]
    assert kv.results["config"] == hc.results["config"] == res.results["config"]
    assert res.results["thesis_tables_reference"] is shared.THESIS_TABLES
    for key in ("kv_trials", "kv_covariance_sensitivity"):
        assert res.results[key] is kv.results[key], key
    for key in ("hc", "repetitions", "sines", "palpation", "negative_force", "in_loop"):
        assert res.results[key] is hc.results[key], key
    assert res.results["task_seconds"] == {
        **hc.results["task_seconds"],
        **kv.results["task_seconds"],
    }


def test_claims_ids_and_values(quick, pinned):
    _, res = quick
    ids = [c.id for c in res.claims]
    assert len(ids) == len(set(ids)) and set(ids) == EXPECTED_IDS
    for c in res.claims:
        assert math.isfinite(c.value), c.id
    p = pinned
    rep, dif = "reproduced", "differs"
    # Every status and value on the quick run. Counts of environments, cells or
    # runs are exact; the rest come from seeded, quantised sensor data through
    # fixed-step simulations and contracting estimators: GRID (see conftest).
    p.check(
        res.claims,
        {
            "ch7.block_methods_converge_fastest": (dif, p.exact(2.0)),
            "ch7.block_methods_lowest_rmse": (dif, p.exact(0.0)),
            "ch7.ewrls_rmse_below_sprls_soft": (dif, p.exact(0.0)),
            "ch7.window_rmse_directions": (dif, p.exact(2.0)),
            "ch7.small_window_noisier": (dif, p.exact(2.0)),
            "ch7.blmf_less_noisy_than_bls_small_window": (
                dif,
                p.near(1.0067692215761659, p.GRID),
            ),
            "ch7.blmf_highest_cost": (rep, p.exact(2.0)),  # flop counts
            "ch7.single_stage_insensitive_to_initial_values": (
                rep,
                p.near(0.004392735293854617, p.GRID),
            ),
            "ch7.double_stage_sensitive": (rep, p.near(0.1995460564463305, p.GRID)),
            "ch7.rmse_single_lt_double": (rep, p.exact(9.0)),
            "ch7.rmse_hc_lt_kv": (rep, p.exact(6.0)),
            "ch7.single_stage_converges_faster_than_double": (rep, p.exact(3.0)),
            "ch7.single_stage_repeatable": (dif, p.near(0.09487698195274036, p.GRID)),
            "ch7.validity_rubber_ball": (
                rep,
                p.exact(0.0),
            ),  # no sample violates (7.35)
            "ch7.validity_sponge_after_5s": (dif, p.near(0.5415430267062314, p.GRID)),
            "ch7.validity_pvc": (rep, p.near(0.9988778754441743, p.GRID)),
            "ch7.one_sine_converges_slower": (rep, p.near(1.173379363252781, p.GRID)),
            "ch7.one_sine_convergence_time": (dif, p.near(3.059, p.GRID)),
            "ch7.sprls_tracks_inclusion": (rep, p.exact(1.0)),
            "ch7.kv_negative_force": (rep, p.near(-0.085426893883224, p.GRID)),
        },
    )
    claims = {c.id: c for c in res.claims}
    # the thesis side of a count claim is derived from the reference tables:
    # Table 7.6's ball set III (2-stage 7.70 < 1-stage 9.71) leaves 8 of 9 cells
    assert claims["ch7.rmse_single_lt_double"].thesis_value == "≥ 8"
    assert claims["ch7.rmse_hc_lt_kv"].thesis_value == 6


def test_tables_shape(quick):
    _, res = quick
    tabs = res.results["tables"]
    t71 = tabs["table_7_1"]
    assert list(t71["computed"]) == list(ch7_kv.KV_METHODS)
    assert all(len(row) == 3 for row in t71["computed"].values())
    assert t71["thesis"] == shared.THESIS_TABLES["table_7_1"]["rows"]
    for key in ("table_7_2", "table_7_3", "table_7_4"):
        rows = tabs[key]["computed"]
        assert set(rows) == {"BLS", "BLMF", "EWRLS"}, key
        assert all(len(r) == 2 and all(v > 0 for v in r) for r in rows.values()), key
    hc = tabs["tables_7_6_7_8_7_10"]["computed"]
    assert list(hc) == list(ch7_hc.HC_MATERIALS)
    for material, rows in hc.items():
        assert len(rows["single"]) == len(rows["double"]) == 3
        assert rows["kv"][1] is None and rows["kv"][0] > 0 and rows["kv"][2] > 0
        assert tabs["tables_7_6_7_8_7_10"]["thesis"][material]["kv"][1] is None
    json.dumps(to_jsonable(res.results))  # results.json must serialise


def test_in_loop_equals_offline(quick):
    # OnlineEstimator in the Drake loop vs the numpy estimators on the logged
    # samples: bit for bit (the same floating-point operations in the same order)
    _, res = quick
    demo = res.results["in_loop"]
    assert demo["max_abs_difference"] == 0.0
    assert demo["flags_equal"] and demo["n_in_contact"] > 0


def test_figures(quick):
    out, res = quick
    names = {p.name for p, _ in res.figures}
    for number in (
        "7_02",
        "7_05",
        "7_08",
        "7_10",
        "7_16",
        "7_17",
        "7_19",
        "7_21",
        "7_22",
        "7_23",
        "7_24",
        "7_25",
        "7_26",
        "7_27",
        "7_28",
        "7_30",
    ):
        assert any(n.startswith(f"fig{number}") for n in names), number
    for path, caption in res.figures:
        assert path.parent == out and path.stat().st_size > 5_000
        assert caption.startswith("Fig"), caption


def test_determinism():
    cfg = replace(shared.quick_config(), kv_duration=4.0)  # 1.3 s of contact suffice
    a = ch7_kv.kv_trial(cfg, "medium", 3)
    b = ch7_kv.kv_trial(cfg, "medium", 3)
    assert a == b  # plain floats and lists: exact equality
    c = ch7_kv.kv_trial(cfg, "medium", 4)
    assert c["rmse"] != a["rmse"]
    run = {"duration": 3.0, "names": ("single I", "kv I")}
    x = ch7_hc.hc_material_run(cfg, "pvc", 5, **run)
    y = ch7_hc.hc_material_run(cfg, "pvc", 5, **run)
    assert x == y and x["rmse"]["single I"] > 0
