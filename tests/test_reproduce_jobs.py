"""The claims do not depend on ``reproduce --jobs``: bit-identical with 1 and 2 processes.

The default-tier test runs two small real experiments (appendix B's estimator
study on one window length, two master seeds: trials nested in experiments,
both levels on the pool) through :func:`run_experiments`; the slow test runs
every registered experiment on its quick grids.
"""

import json
import types
from dataclasses import replace

import pytest
from teleop_drake.experiments import REGISTRY
from teleop_drake.experiments import ch7_appendix_b as appb

from teleop_drake.reproduce import ExperimentOutput, run_experiments


def _appendix_b(seed):
    def reproduce(out_dir, *, quick, progress):
        cfg = replace(appb.AppendixBConfig(), windows=(10,), master_seed=seed)
        result = appb.run(cfg, quick=True, progress=progress)
        claims = [
            replace(c, id=c.id.replace("appB.", f"appB{seed}."))
            for c in appb.claims(result)
        ]
        return ExperimentOutput(claims=claims)

    module = types.ModuleType(f"jobs_appendix_b_{seed}")
    module.reproduce = reproduce
    return module


def _claims(out_dir):
    """The ledger's claims as JSON text (NaN-safe, bit-exact floats), all fields."""
    return json.dumps(json.loads((out_dir / "claims.json").read_text())["claims"])


def test_claims_identical_for_one_and_two_jobs(tmp_path, monkeypatch):
    registry = {}
    for seed in (11, 12):
        module = _appendix_b(seed)
        monkeypatch.setitem(__import__("sys").modules, module.__name__, module)
        registry[f"b{seed}"] = module.__name__
    runs = {}
    for jobs in (1, 2):
        out = tmp_path / f"jobs{jobs}"
        claims, failures = run_experiments(
            registry, list(registry), out, jobs=jobs, log=lambda m: None
        )
        assert failures == [] and len(claims) > 20
        runs[jobs] = _claims(out)
    assert runs[1] == runs[2]


def test_bad_jobs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="jobs must be an integer >= 1; got 0"):
        run_experiments({}, [], tmp_path, jobs=0)


@pytest.mark.slow
def test_every_quick_claim_identical_for_one_and_two_jobs(tmp_path):
    runs = {}
    for jobs in (1, 2):
        out = tmp_path / f"jobs{jobs}"
        _, failures = run_experiments(
            REGISTRY, list(REGISTRY), out, quick=True, jobs=jobs, log=lambda m: None
        )
        assert failures == []
        runs[jobs] = _claims(out)
    assert runs[1] == runs[2]
