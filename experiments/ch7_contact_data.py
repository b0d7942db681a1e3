"""Chapter 7, shared machinery of the simulated contact experiments (§7.4–§7.6).

Used by :mod:`ch7_kv_identification` (§7.4, linear Kelvin–Voigt
identification, Tables 7.1–7.4) and :mod:`ch7_hunt_crossley` (§7.5–7.6,
Hunt–Crossley identification, Tables 7.5–7.10): the thesis's reference
values (:data:`THESIS_TABLES`), the settings (:class:`Ch7Config`), the
simulation of one probe data set (:func:`simulate_probe`), the worker pool
that produces the data sets (:func:`run_data_sets`) and the helpers of the
results and figures of both parts.

Design
------
The thesis applies every estimator "to the same set of collected data"
(§7.6.1). So do these experiments: the probe
(:func:`~teleop_drake.diagrams.contact_probe.simulate_contact`, a
position-controlled 1-DOF probe at 1 kHz with noisy, quantised sensors) is
simulated in Drake **once** per material, trajectory and noise seed, with no
estimator in the loop, and every estimator runs offline (numpy) on the
logged sensor samples. One short run with the three §7.6 estimators *in*
the loop (:class:`~teleop_drake.systems.estimators.OnlineEstimator`,
:func:`ch7_hunt_crossley.in_loop_demo`) demonstrates that the in-loop
estimate equals the offline one. Independent runs are spread over two
forked worker processes.

The thesis's experiments were on hardware; ours are simulations, so the
materials are ours and RMSE levels, convergence times and final estimates
are hardware-specific: they are compared qualitatively (orderings, counts,
directions), while every table is recomputed and printed next to the
thesis's (:data:`THESIS_TABLES`, reference values only).

Sensors (ours; the thesis gives no noise level): the §7.4.4 resolutions
(0.1 mm, 0.05 N) with Gaussian noise of 0.02 mm and 0.01 N before
quantisation; velocity (7.18) is the filtered backward difference of the
measured penetration (cutoff 2π·50 rad/s).

References
----------
A. Haddadi, PhD thesis, Queen's University, 2011, ch. 7 (pp. 146–195).
"""

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from teleop_drake.diagrams.contact_probe import (
    ContactProbeConfig,
    simulate_contact,
)
from teleop_drake.montecarlo_pool import parallel_map, pool_workers
from teleop_drake.reproduce import FigureWriter
from teleop_drake.systems.probe import ProbeControllerConfig
from teleop_drake.systems.sensors import SensorConfig

__all__ = [
    "THESIS_TABLES",
    "TRUTH_STYLE",
    "Ch7Config",
    "ClaimData",
    "axis_limits",
    "figure_writer",
    "format_row",
    "quick_config",
    "run_data_sets",
    "simulate_probe",
    "without_traces",
]

# --------------------------------------------------------------------------- thesis

# Reference values printed in the thesis, for comparison and notes only: no
# computed value is taken from here. Provenance: A. Haddadi, PhD thesis,
# Queen's University, 2011, chapter 7 (page numbers of the thesis).
THESIS_TABLES = {
    "table_7_1": {
        "source": "Table 7.1, p. 155: RMSE% for different environments (W=300), "
        "average of 5 trials",
        "unit": "%",
        "columns": ["soft", "soft_tvi", "medium"],
        "rows": {
            "BLS": [9.27, 5.97, 2.79],
            "BLMF": [8.99, 8.315, 1.72],
            "SPRLS": [16.02, 18.04, 4.24],
            "EWRLS": [12.96, 15.33, 6.29],
        },
    },
    "table_7_2": {
        "source": "Table 7.2, p. 160: effect of window size, RMSE% for soft "
        "contact (EWRLS: λ = 0.98 ↔ 'W = 50', λ = 0.9967 ↔ 'W = 300')",
        "unit": "%",
        "columns": ["W=50", "W=300"],
        "rows": {"BLS": [10.10, 9.27], "BLMF": [10.32, 9.35], "EWRLS": [11.49, 13.14]},
    },
    "table_7_3": {
        "source": "Table 7.3, p. 161: STD of θ1 (stiffness, N/m) for soft contact",
        "unit": "N/m",
        "columns": ["W=50", "W=300"],
        "rows": {"BLS": [28.38, 8.92], "BLMF": [25.01, 8.91], "EWRLS": [11.2, 6.00]},
    },
    "table_7_4": {
        "source": "Table 7.4, p. 162: minimum sampling time (ms), 3.2 GHz "
        "Pentium IV, MATLAB",
        "unit": "ms",
        "columns": ["W=10", "W=300"],
        "rows": {"BLS": [0.24, 0.40], "BLMF": [0.41, 4.92], "EWRLS": [0.21, 0.21]},
    },
    "initial_sets": {
        "source": "Tables 7.5 (p. 170), 7.7 (p. 180), 7.9 (p. 184): initial "
        "values (Kc0, Bc0, n0) of the HC sets I–III and (K0, B0) of the KV sets I and "
        "III",
        "rubber_ball": {
            "I": (0.1, 0.0, 1.0),
            "II": (0.1, 0.0, 2.0),
            "III": (2000.0, 4000.0, 2.0),
            "KV I": (0.0, 0.0),
            "KV III": (800.0, 20.0),
        },
        "sponge": {
            "I": (0.1, 0.0, 1.0),
            "II": (0.1, 0.0, 2.0),
            "III": (4000.0, 40000.0, 2.0),
            "KV I": (0.0, 0.0),
            "KV III": (600.0, 30.0),
        },
        "pvc": {
            "I": (0.1, 0.0, 1.0),
            "II": (0.1, 0.0, 2.0),
            "III": (10000.0, 20000.0, 2.0),
            "KV I": (0.0, 0.0),
            "KV III": (400.0, 20.0),
        },
    },
    "rmse_hc_kv": {
        "source": "Tables 7.6 (p. 179), 7.8 (p. 183), 7.10 (p. 187): RMSE% of "
        "the HC and KV models after 0.2 s of contact (KV set II: N/A)",
        "unit": "%",
        "columns": ["I", "II", "III"],
        "rubber_ball": {
            "single": [9.71, 9.71, 9.71],
            "double": [16.89, 16.47, 7.70],
            "kv": [12.39, None, 14.9],
        },
        "sponge": {
            "single": [10.38, 10.35, 10.38],
            "double": [22.19, 21.71, 11.38],
            "kv": [13.54, None, 14.96],
        },
        "pvc": {
            "single": [7.17, 6.98, 7.13],
            "double": [11.10, 12.27, 24.84],
            "kv": [11.46, None, 11.49],
        },
    },
    "text": {
        "source": "§7.4.5, §7.6.1–7.6.5, §7.7",
        "recursive_convergence_s": "SPRLS 'over 0.5 sec'; BLS, BLMF 'less than "
        "300 ms' (W = 300) (§7.7); recursive methods 'converge in over 1 second' "
        "(TVI, §7.4.5)",
        "validity_ball_s": 0.09,
        "validity_pvc_s": 0.3,
        "validity_sponge": "violated for the first 5 s of contact, met "
        "afterwards with a small margin",
        "one_sine_convergence_s": 500.0,
        "palpation_error_N": "EWRLS ≈ 0.5 N after the first switch; SP ≈ 0.05 N",
    },
}


@dataclass
class Ch7Config:
    """Settings of the chapter-7 contact experiments (SI units).

    One configuration for both parts; the module docstrings of
    :mod:`ch7_kv_identification` (``kv_*``, ``sprls_*``, ``cost_windows``) and
    :mod:`ch7_hunt_crossley` (``hc_*``, ``repetition_*``, ``palpation_*``, …)
    explain the choices.

    Attributes
    ----------
    time_step : float
        Control and sensor period (s): 1 kHz (§7.4.4).
    position_noise, position_resolution : float
        Encoder noise std and quantum (m).
    force_noise, force_resolution : float
        Force-sensor noise std and quantum (N).
    velocity_cutoff : float
        Cutoff of the (7.18) low-pass (rad/s).
    kv_decimation : int
        §7.4.4's down-sampling factor of the logged data (10).
    kv_duration : float
        Length of one §7.4 trial (s): one contact pulse.
    kv_seeds : tuple of int
        Sensor-noise seeds of the §7.4 trials (5: "average of 5 trials").
    kv_window, kv_small_window : int
        BLS/BLMF windows (samples at 100 Hz): 300 and 50 (Tables 7.1–7.3).
    kv_forgetting, kv_small_forgetting : float
        EWRLS λ: 0.9967 (≈ 300 samples) and 0.98 (≈ 50 samples).
    kv_initial_covariance : float
        ``p0`` of ``P0 = p0 I`` for EWRLS and SPRLS in §7.4.
    kv_covariance_sweep : tuple of float
        ``p0`` values of the sensitivity study (seed 0, soft and medium).
    sprls_beta, sprls_gamma : float
        §7.4.5's SPRLS ``β = 100``, ``γ = 2`` (with ``λ = 1``).
    kv_convergence_band : float
        Relative band of the §7.4 convergence time (0.10).
    kv_steady_window : float
        Last part (s) of the steady contact over which the noise STD of K̂ is
        measured.
    cost_windows : tuple of int
        Table 7.4's windows (10 and 300).
    hc_duration : float
        Length of the §7.6.1–7.6.3 runs (s).
    hc_seed : int
        Noise seed of the §7.6 runs.
    hc_start_position : float
        Probe position during the 2 s delay (m), off the surface.
    hc_initial_covariance : float
        ``p0`` of the §7.6 estimators (every stage).
    repetition_seeds : tuple of int
        Extra noise seeds of the "three repetitions" with Set I (figs. 7.16,
        7.22, 7.25), with ``hc_seed`` the first.
    repetition_duration : float
        Length of the repetition runs (s); compared at this time.
    rmse_exclude : float
        Excluded start of every contact episode in §7.6's RMSE% (s).
    agreement_tolerance : float
        Footnote 4's 5 %.
    one_sine_duration, two_sines_duration : float
        §7.6.4 run lengths (s).
    palpation_duration : float
        §7.6.5 run length (s).
    palpation_beta, palpation_gamma : float
        §7.6.5's SP variant: ``β = 0.05``, ``γ = 2.5`` (λ reset to 0.99).
    tracking_level : float
        RMSE% (over a zone's last ``tracking_window`` s) below which an
        estimator "tracks" the material of a palpation zone.
    tracking_window : float
        s.
    negative_bias : float
        Mean penetration of the fig. 7.21 run (m).
    negative_frequency_scale : float
        Factor on the §7.5.5 sine frequencies of the fig. 7.21 run.
    negative_duration : float
        s.
    in_loop_duration : float
        Length of the in-loop demonstration run (s).
    workers : int
        Worker processes when not run by a ``reproduce --jobs`` pool
        (1: in-process).
    plot_stride : int
        Decimation of the 1 kHz traces kept for the figures.
    sponge_validity_after : float
        Contact time (s) after which §7.6.2 says (7.35) holds for the sponge.
    """

    time_step: float = 1.0e-3  # s
    position_noise: float = 2.0e-5  # m
    position_resolution: float = 1.0e-4  # m
    force_noise: float = 0.01  # N
    force_resolution: float = 0.05  # N
    velocity_cutoff: float = 2.0 * math.pi * 50.0  # rad/s
    kv_decimation: int = 10
    kv_duration: float = 15.0  # s
    kv_seeds: tuple = (0, 1, 2, 3, 4)
    kv_window: int = 300  # samples
    kv_small_window: int = 50  # samples
    kv_forgetting: float = 0.9967
    kv_small_forgetting: float = 0.98
    kv_initial_covariance: float = 3000.0  # units of θ²
    kv_covariance_sweep: tuple = (1e2, 1e3, 3e3, 1e4, 1e6)
    sprls_beta: float = 100.0
    sprls_gamma: float = 2.0  # 1/N²
    kv_convergence_band: float = 0.10
    kv_steady_window: float = 5.0  # s
    cost_windows: tuple = (10, 300)  # samples
    hc_duration: float = 60.0  # s
    hc_seed: int = 0
    hc_start_position: float = -0.002  # m
    hc_initial_covariance: float = 100.0
    repetition_seeds: tuple = (1, 2)
    repetition_duration: float = 30.0  # s
    rmse_exclude: float = 0.2  # s
    agreement_tolerance: float = 0.05
    one_sine_duration: float = 120.0  # s
    two_sines_duration: float = 60.0  # s
    palpation_duration: float = 35.0  # s
    palpation_beta: float = 0.05
    palpation_gamma: float = 2.5
    tracking_level: float = 10.0  # %
    tracking_window: float = 2.0  # s
    negative_bias: float = 0.003  # m
    negative_frequency_scale: float = 3.0
    negative_duration: float = 20.0  # s
    in_loop_duration: float = 3.0  # s
    workers: int = 2
    plot_stride: int = 10
    sponge_validity_after: float = 5.0  # s of contact (§7.6.2)


def quick_config(cfg=None):
    """Short runs and one seed, for tests (same claims, looser numbers).

    Parameters
    ----------
    cfg : Ch7Config or None
        The full configuration (default ``Ch7Config()``).

    Returns
    -------
    Ch7Config
        ``cfg`` with durations cut to a few seconds of contact (the sponge
        run still has 0.6 s of contact after ``sponge_validity_after``), one
        §7.4 seed and one repetition seed.
    """
    cfg = Ch7Config() if cfg is None else cfg
    return replace(
        cfg,
        kv_duration=6.0,
        kv_seeds=(0,),
        kv_covariance_sweep=(1e2, 1e6),
        kv_steady_window=2.0,
        hc_duration=8.0,
        repetition_seeds=(1,),
        repetition_duration=4.0,
        one_sine_duration=7.0,
        two_sines_duration=7.0,
        palpation_duration=12.5,
        negative_duration=6.0,
        in_loop_duration=2.6,
        plot_stride=20,
    )


# --------------------------------------------------------------------------- data sets


def _sensors(cfg):
    return {
        "position_sensor": SensorConfig(cfg.position_noise, cfg.position_resolution),
        "force_sensor": SensorConfig(cfg.force_noise, cfg.force_resolution),
    }


def simulate_probe(
    cfg, environment, trajectory, duration, seed, controller=None, estimators=()
):
    """Simulate one probe data set in Drake (the sensors of ``cfg``).

    Parameters
    ----------
    cfg : Ch7Config
        ``time_step``, the sensor noise and resolutions, ``velocity_cutoff``.
    environment : ContactEnvironmentConfig
        The material.
    trajectory : ProbeTrajectoryConfig
        The commanded probe motion.
    duration : float
        Simulated time (s).
    seed : int
        Sensor-noise seed.
    controller : ProbeControllerConfig or None
        The probe's position controller (default ``ProbeControllerConfig()``).
    estimators : sequence of ContactEstimatorConfig
        Estimators run in the loop (default none: every estimator runs offline).

    Returns
    -------
    SimulationResult
        The logged signals of :func:`simulate_contact`.

    Raises
    ------
    RuntimeError
        If the simulation did not complete.
    """
    probe = ContactProbeConfig(
        time_step=cfg.time_step,
        controller=ProbeControllerConfig() if controller is None else controller,
        trajectory=trajectory,
        environment=environment,
        velocity_cutoff=cfg.velocity_cutoff,
        estimators=list(estimators),
        duration=duration,
        seed=seed,
        **_sensors(cfg),
    )
    run = simulate_contact(probe)
    if run.status != "completed":
        raise RuntimeError(f"contact-probe run failed: {run.message}")
    return run


def _call(task):
    function, args, kwargs = task
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start


def run_data_sets(tasks, workers, progress=print):
    """Run independent data-set tasks in order, in parallel processes.

    The tasks go through :func:`teleop_drake.montecarlo_pool.parallel_map`:
    to the pool of ``teleop-drake reproduce --jobs N`` when this runs in one
    of its workers, else to ``workers`` forked processes.

    Parameters
    ----------
    tasks : list of (tuple, callable, tuple, dict)
        ``(key, function, args, kwargs)``; ``key`` is a tuple of str and int
        naming the data set, e.g. ``("kv", "soft", 0)``; ``function`` is a
        module-level function. Put the longest tasks first, so that the
        workers finish together.
    workers : int
        Worker processes outside a pool (1: in-process).
    progress : callable
        Receives progress lines.

    Returns
    -------
    values : dict
        ``key → function(*args, **kwargs)``, in the order of ``tasks``.
    task_seconds : dict
        ``"/".join(key) →`` wall time (s) of the task in its worker.
    """
    n = pool_workers() or workers
    progress(f"{len(tasks)} simulated data sets on {n} worker(s)")
    calls = [(function, args, kwargs) for _, function, args, kwargs in tasks]
    outputs = parallel_map(_call, calls, workers=max(1, workers))
    values, task_seconds = {}, {}
    for (key, *_), (value, seconds) in zip(tasks, outputs, strict=True):
        values[key] = value
        task_seconds["/".join(str(k) for k in key)] = seconds
    return values, task_seconds


# --------------------------------------------------------------------------- output


def without_traces(obj):
    """``obj`` without the traces (for results.json).

    Parameters
    ----------
    obj : object
        A data-set result: nested dicts and lists.

    Returns
    -------
    object
        ``obj`` with every ``"trace"`` entry of its dicts left out.
    """
    if isinstance(obj, dict):
        return {k: without_traces(v) for k, v in obj.items() if k != "trace"}
    if isinstance(obj, list):
        return [without_traces(v) for v in obj]
    return obj


def format_row(row, digits=3):
    """One table row for a claim's note or a figure title.

    Parameters
    ----------
    row : sequence of float or None
        The values (None: no value, printed as "—").
    digits : int
        Significant digits.

    Returns
    -------
    str
        The values, comma-separated.
    """
    return ", ".join("—" if v is None else f"{v:.{digits}g}" for v in row)


TRUTH_STYLE = {"color": "0.6", "linestyle": "-", "lw": 2.2, "zorder": 1}
"""Line style of the simulated material's true parameters (wide grey, behind)."""


class ClaimData(NamedTuple):
    """What the §7.4 and §7.5–7.6 claim measures read.

    Attributes
    ----------
    result : dict
        The experiment's ``run`` output.
    tabs : dict
        Its recomputed tables.
    cfg : Ch7Config
        The settings.
    th : dict
        :data:`THESIS_TABLES`.
    """

    result: dict
    tabs: dict
    cfg: object
    th: dict


def figure_writer(out_dir):
    """A :class:`FigureWriter` for the figures of one part (Agg backend).

    Parameters
    ----------
    out_dir : path-like
        Folder of the PNGs.

    Returns
    -------
    FigureWriter
    """
    import matplotlib

    matplotlib.use("Agg")
    return FigureWriter(Path(out_dir))


def axis_limits(values, truth=None, pad=0.15):
    """Axis limits around the bulk of ``values`` (1st–99th percentile) and ``truth``.

    Parameters
    ----------
    values : array_like
        The plotted values (non-finite ones are ignored).
    truth : float or None
        A reference value that must be inside the limits.
    pad : float
        Margin, as a fraction of the span, on either side.

    Returns
    -------
    (float, float)
        Lower and upper limit.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo, hi = np.percentile(v, [1, 99]) if v.size else (0.0, 1.0)
    if truth is not None:
        lo, hi = min(lo, truth), max(hi, truth)
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span
