"""Chapter 7 and appendix B: online environment estimation, in and out of the loop.

One registry entry (``teleop-drake reproduce --only ch7``) for two modules:

* :mod:`ch7_appendix_b` — the numerical evaluation of BLMF against BLMS and
  EWRLS on system (B.1) with parameter jumps: figs. B.1–B.6, Table B.1;
* :mod:`ch7_contact_estimation` — the simulated contact experiments on a
  position-controlled Drake probe: §7.4 Kelvin–Voigt identification (Tables
  7.1–7.3) and §7.5–7.6 Hunt–Crossley single-/double-stage identification
  (Tables 7.5–7.10, figs. 7.16–7.30).

Each part writes its figures into the same folder; ``results.json`` holds the
two parts' results under ``"appendix_b"`` and ``"contact"``.
"""

from teleop_drake.experiments import ch7_appendix_b as appendix_b
from teleop_drake.experiments import ch7_contact_estimation as contact

from teleop_drake.reproduce import ExperimentOutput, experiment_main


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: appendix B, then the contact experiments.

    Parameters
    ----------
    out_dir : path-like
        Folder for the figures of both parts.
    quick : bool
        Short runs and fewer seeds (tests, ``--quick``).
    progress : callable
        Receives progress lines.

    Returns
    -------
    ExperimentOutput
    """
    b = appendix_b.reproduce(out_dir, quick=quick, progress=progress)
    c = contact.reproduce(out_dir, quick=quick, progress=progress)
    return ExperimentOutput(
        claims=b.claims + c.claims,
        figures=b.figures + c.figures,
        results={"appendix_b": b.results, "contact": c.results},
    )


def main(argv=None):
    """Run ch7 alone: ``python experiments/ch7_estimation.py --out out/ch7``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch7", argv)


if __name__ == "__main__":
    main()
