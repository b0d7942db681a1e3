"""Chapter 7: simulated contact estimation, KV (§7.4) and Hunt–Crossley (§7.5–7.6).

One entry point for the two independent studies on a simulated
position-controlled Drake probe:

* :mod:`ch7_kv_identification` — §7.4, linear Kelvin–Voigt identification
  with BLS, BLMF, SPRLS and EWRLS on intermittent contact: Tables 7.1–7.4,
  figs. 7.2–7.12;
* :mod:`ch7_hunt_crossley` — §7.5–7.6, single- vs double-stage Hunt–Crossley
  vs KV identification (Tables 7.5–7.10, figs. 7.16–7.30), one vs two sines
  (§7.6.4), palpation (§7.6.5), the negative KV force (fig. 7.21) and the
  in-loop == offline check;

with their shared settings, probe data sets and worker pool in
:mod:`ch7_contact_data`. Both parts write their figures into the same folder;
``results`` holds both parts' entries side by side (one ``tables`` dict, the
thesis's reference values under ``thesis_tables_reference``).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, ch. 7 (pp. 146–195).
"""

import time

from teleop_drake.experiments import ch7_contact_data as shared
from teleop_drake.experiments import ch7_hunt_crossley as hunt_crossley
from teleop_drake.experiments import ch7_kv_identification as kv_identification

from teleop_drake.reproduce import ExperimentOutput, experiment_main

__all__ = ["main", "reproduce"]


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: the §7.4 part, then the §7.5–7.6 part.

    Parameters
    ----------
    out_dir : path-like
        Output folder (figures of both parts).
    quick : bool
        :func:`~ch7_contact_data.quick_config` (short runs, one seed; for tests).
    progress : callable
        Receives progress lines.

    Returns
    -------
    ExperimentOutput
        The claims and figures of §7.4 then §7.5–7.6, and ``results``: the
        config, every recomputed table next to the thesis's, per-trial
        statistics, the in-loop check and the run times.
    """
    start = time.perf_counter()
    kv = kv_identification.reproduce(out_dir, quick=quick, progress=progress)
    hc = hunt_crossley.reproduce(out_dir, quick=quick, progress=progress)
    a, b = kv.results, hc.results
    results = {
        "config": a["config"],
        "thesis_tables_reference": shared.THESIS_TABLES,
        "tables": {**a["tables"], **b["tables"]},
        "kv_trials": a["kv_trials"],
        "kv_covariance_sensitivity": a["kv_covariance_sensitivity"],
        **{
            key: b[key]
            for key in (
                "hc",
                "repetitions",
                "sines",
                "palpation",
                "negative_force",
                "in_loop",
            )
        },
        "task_seconds": {**b["task_seconds"], **a["task_seconds"]},
        "seconds": {
            "simulation_and_estimation": a["seconds"]["simulation_and_estimation"]
            + b["seconds"]["simulation_and_estimation"],
            "figures": a["seconds"]["figures"] + b["seconds"]["figures"],
            "total": time.perf_counter() - start,
        },
    }
    return ExperimentOutput(
        claims=kv.claims + hc.claims, figures=kv.figures + hc.figures, results=results
    )


def main(argv=None):
    """Run alone: ``python experiments/ch7_contact_estimation.py --out DIR``.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (``--out DIR``, ``--quick``).
    """
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch7_contact", argv)


if __name__ == "__main__":
    main()
