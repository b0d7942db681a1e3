"""Figure saving: the FigureWriter against ``savefig(bbox_inches="tight")`` per format.

Runs experiments on their quick grids (``--only``, default ``ch3 ch4``)
with their figures captured instead of saved, then writes every captured
figure twice, each time from a fresh copy: as matplotlib writes it with
``savefig(..., bbox_inches="tight")`` once per format (the baseline: for each
format a layout, a draw without rendering, a tight-box measurement and the
draw), and as the writer does (one layout and one tight box for all formats,
then one draw per format). Prints per figure and in total the CPU seconds of
both and their ratio, for PNG only (the quick runs and the tests) and PNG +
PDF (the full run); the PNG-only files of the two must be byte-identical
(exit code 1 otherwise). Run: ``python3 benchmarks/bench_figures.py [--only NAME ...]``.
"""

import argparse
import os
import pickle
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from teleop_drake.experiments import REGISTRY

from teleop_drake import reproduce

METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None}}


def capture(names):
    """``[(name, pickled figure, rcParams, dpi)]`` of the experiments' quick runs."""
    captured = []

    def keep(fig, paths, formats, dpi):
        captured.append(
            (paths[0].stem, pickle.dumps(fig), dict(matplotlib.rcParams), dpi)
        )

    render, reproduce._render = reproduce._render, keep  # the writer's one drawing call
    try:
        with tempfile.TemporaryDirectory() as out:
            reproduce.run_experiments(
                REGISTRY, names, Path(out), quick=True, log=lambda m: None, jobs=1
            )
    finally:
        reproduce._render = render
    return captured


def tight_savefig(fig, paths, formats, dpi):
    """The baseline: ``savefig(bbox_inches="tight")`` once per format."""
    for path, ext in zip(paths, formats, strict=True):
        fig.savefig(path, dpi=dpi, bbox_inches="tight", metadata=METADATA.get(ext))


def timed(write, blob, rc, paths, formats, dpi):
    """CPU seconds of ``write`` on a fresh copy of the figure, under its rcParams."""
    with matplotlib.rc_context(rc):
        fig = pickle.loads(blob)
        start = time.process_time()
        write(fig, paths, formats, dpi)
        seconds = time.process_time() - start
        plt.close(fig)
    return seconds


def same_on_retry(blob, rc, dpi, out):
    """Whether the two PNGs agree when drawn again in this process, writer first.

    In one process, two draws of the same figure can rarely differ (seen for the
    baseline itself: two ``savefig(bbox_inches="tight")`` of one copy gave
    different bytes after other figures were drawn); drawn again, the two agree
    unless the writer really differs.
    """
    pngs = []
    for write in (reproduce._render, tight_savefig):
        path = out / "retry.png"
        timed(write, blob, rc, [path], ("png",), dpi)
        pngs.append(path.read_bytes())
    return pngs[0] == pngs[1]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only", nargs="+", default=["ch3", "ch4"], choices=sorted(REGISTRY)
    )
    args = parser.parse_args(argv)
    figures = capture(args.only)
    print(f"load average: {os.getloadavg()[0]:.2f}; {len(figures)} figures")
    print(
        f"{'figure':34s} {'PNG: tight':>10s} {'writer':>7s} {'PNG+PDF':>8s} {'writer':>7s}"
    )
    totals = [0.0] * 4
    identical = True
    with tempfile.TemporaryDirectory() as out:
        out = Path(out)
        for name, blob, rc, dpi in figures:
            row = []
            for formats in (("png",), ("png", "pdf")):
                pngs = []
                for label, write in (
                    ("tight", tight_savefig),
                    ("writer", reproduce._render),
                ):
                    paths = [out / f"{label}.{ext}" for ext in formats]
                    row.append(timed(write, blob, rc, paths, formats, dpi))
                    pngs.append(paths[0].read_bytes())
                if formats == ("png",) and pngs[0] != pngs[1]:
                    identical &= same_on_retry(blob, rc, dpi, out)
            totals = [a + b for a, b in zip(totals, row, strict=True)]
            print(
                f"{name:34s} "
                + " ".join(
                    f"{t:{w}.3f}" for t, w in zip(row, (10, 7, 8, 7), strict=True)
                )
            )
    print(
        f"{'total (s)':34s} "
        + " ".join(f"{t:{w}.2f}" for t, w in zip(totals, (10, 7, 8, 7), strict=True))
    )
    print(
        f"ratio tight/writer: PNG {totals[0] / totals[1]:.2f}, "
        f"PNG+PDF {totals[2] / totals[3]:.2f}; PNGs byte-identical: {identical}"
    )
    if not identical:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
