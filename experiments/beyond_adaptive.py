"""Beyond the thesis (§9.2.1–9.2.2): online estimate → BIAS margin → adaptive gain, under delay.

The thesis proposes (§9.2.1) to combine the stability circles of ch. 3–4
with the fast online identification of ch. 7 into a real-time *stability
observer*, and to tune the controller for transparency exactly as far as
the BIAS analysis allows. This experiment runs that loop in Drake
(:mod:`teleop_drake.diagrams.adaptive_teleoperation`) on a palpation task
in the spirit of §7.6.5: the slave presses into soft tissue, is moved onto a
hard inclusion, and back, under a one-way delay of 10 ms. The observer's
networks carry the channel delay plus one sample,
:func:`~teleop_drake.twoport.observer.sampled_network_delay`.

Two laws, one pipeline (:func:`run_case`)
----------------------------------------
* **Force–position** (§3.7.2, the case that shows the scheme): the
  scheduled gain is the force-feedback gain ``Kf`` (``C2 = Kf``, ideal
  reflection at ``Kf = 1``), slave PD ``Cs = 40 + 5000/s``, master local
  damping ``Cm = 20 N·s/m`` (:class:`ScheduledForcePositionConfig` with
  ``master_kd = 20``; the smallest of 0, 2, 5, 10, 20, 25, 30, 40 N·s/m at
  which the full reflection ``Kf = 1`` is BIAS-safe on the soft box with
  ``P = 5 N·s/m``). Candidates ``Kf ∈ [0.05, 1]``.
* **Position–position** (§4.6, the honest negative example): the scheduled
  gain scales the master PD, ``Cm = kd √Kc + kp Kc/s``, with the scenario's
  PDs (:mod:`teleop_drake.diagrams.adaptive_teleoperation_config` defaults).

For each law: the BIAS-safe gains on the nominal soft and hard boxes (the
soft-tuned *aggressive* gain, the *conservative* gain safe on both),
fixed-material time-domain runs of both, a bisection for the time-domain
stability onset on hard with this hand (its last stable candidate is the
*best hand-specific fixed gain*, a reference no BIAS design can know), and
switching runs of the adaptive scheme and the three fixed gains.

Verdicts and metrics
--------------------
A run *fails* on a material if it diverges there (``|x| > 0.1 m``), if the
force left after removing the intent's harmonics exceeds
``oscillation_limit`` of rms ``Fe`` (chatter), or if contact is lost after
the approach (:func:`material_metrics`). Per material, over the settled
second half of its phases: the force error ``rms(Fh − Fe)`` in N, the
static force ratio ``mean Fh / mean Fe``, and the felt stiffness and
damping at the intent frequency (lock-in of ``Fh/xm``, with the master's
own inertia ``mm ω²`` added back) beside the true ``K, B``; the hard/soft
contrast is the ratio of felt stiffnesses.

Scenario (found with the frequency-domain tools)
-----------------------------------------------
* Masses ``Zm = 0.7 s``, ``Zs = 0.5 s`` (§4.6), 2 ms derivative (and, for
  F–P, reflected-force) filters, 1 kHz, one-way delay ``Td = 10 ms``.
  P–P: with the §4.6 gains themselves (``Cs = 1300 + 25000/s``) no ``Kc`` in
  [1, 39.68] is BIAS-safe (``P = 5 N·s/m``) for any Kelvin–Voigt box with
  ``K ∈ [100, 3·10⁴] N/m`` at ``Td`` = 10–100 ms, so the slave PD is
  ``40 + 5000/s`` and the master PD ``38.10 √Kc + 126.0 Kc/s`` (at the top
  of the §4.6 range ``km = ks``, (4.17), with six times the slave damping);
  the F–P law shares the slave PD.
* Hand: ``Zh = 0.5 s + 5 + 200/s`` (the project's default operator); the
  observer uses its damping ``P = 5 N·s/m`` (OA-ES circles, Theorem 5).
* Soft tissue ``K = 300 N/m``, ``B = 10 N·s/m``; hard inclusion
  ``K = 10⁴ N/m`` (33×), ``B = 5 N·s/m``; switching every 5 s from 7 s
  (§7.6.5's schedule), surface 2 mm in front of the slave; the operator
  pushes 8 mm (master) with a ±2 mm, 1 Hz sine for persistent excitation.
* Slave-side KV estimator: SPRLS (§7.6.5's self-perturbing RLS with
  ``P0 = 1e8 I``, ``β = 1e7``), noisy quantised penetration and force,
  filtered-difference velocity (7.18).

P–P runs also include the time-domain passivity benchmark (TDPN PO/PC at
the aggressive gain), the delay-robust four-channel law (5.23), the
wave-variable benchmark with their ch. 5 gains, and the adaptive scheme at
50 Hz (full run only). ``--quick`` compresses the schedule (soft 0–2.5 s,
hard 2.5–5.5 s, soft 5.5–8.5 s: the settled half of a hard phase starts
1.5 s after the switch, when the contact transient of a stable gain has
rung down) and skips those four runs; every claim keeps its status.

Cost
----
Only the adaptive runs carry the slave-side estimator and the observer
(most of a run's cost); the fixed-gain runs are unmonitored, which leaves
their loop unchanged (the monitor does not act on it), so their margin
traces are not drawn. The two cases run on two forked processes
(``BeyondConfig.workers``).

The thesis has no numbers for any of this: the claims' thesis values are
the qualitative expectations, relation-encoded.
"""

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from teleop_drake.experiments.ch7_contact_data import run_data_sets

from teleop_drake import plotting
from teleop_drake.claims import make_claim
from teleop_drake.diagrams.adaptive_teleoperation import (
    MakeAdaptiveTeleoperationDiagram,
    reaction_latency_bounds,
    simulate_adaptive_teleoperation,
)
from teleop_drake.diagrams.adaptive_teleoperation_config import (
    AdaptiveTeleoperationConfig,
    benchmark_architecture,
    make_margin_evaluator,
)
from teleop_drake.estimation import rmse_percent
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.systems.stability_observer import (
    ScheduledForcePositionConfig,
    StabilityObserver,
)
from teleop_drake.twoport import four_channel_network, input_impedance
from teleop_drake.twoport.observer import GainSchedule, box_from_estimate
from teleop_drake.twoport.wave_variable import wave_variable_network

CASES = ("force_position", "position_position")
"""The two laws (module docstring)."""

SCHEMES = ("adaptive", "fixed_aggressive", "fixed_conservative", "fixed_best")
"""Switching runs of every case."""

BENCHMARKS = ("passivity", "delay_robust_4ch", "wave_variable", "adaptive_50hz")
"""Further switching runs of the position–position case (full run only)."""


def _force_position_config():
    return AdaptiveTeleoperationConfig(
        law=ScheduledForcePositionConfig(master_kd=20.0),
        gains=np.geomspace(0.05, 1.0, 28).tolist(),
        fixed_gain=1.0,
    )


@dataclass
class BeyondConfig:
    """Settings of the experiment (SI units; the thesis gives none).

    Attributes
    ----------
    teleoperation : AdaptiveTeleoperationConfig
        The position–position case: teleoperator, materials, estimator,
        observer and scheduler
        (:mod:`teleop_drake.diagrams.adaptive_teleoperation_config` defaults).
    force_position : AdaptiveTeleoperationConfig
        The force–position case: the same with
        :class:`~teleop_drake.systems.stability_observer.ScheduledForcePositionConfig`
        (``master_kd = 20`` N·s/m) and 28 candidates ``Kf`` from 0.05 to 1.
    duration : float
        s: soft 0–7 s, hard 7–12 s, soft 12–17 s.
    quick_duration, quick_first_switch_time, quick_switch_period : float
        s: the compressed schedule of ``quick`` (soft 0–2.5, hard 2.5–5.5,
        soft 5.5–8.5).
    verify_duration, quick_verify_duration : float
        s: fixed-material runs.
    divergence_limit : float
        ``|x|`` (m) at which a run is declared diverged: 12× the 8 mm
        operating point.
    contact_threshold : float
        ``Fe`` (N) above which a sample counts as in contact.
    oscillation_limit : float
        Largest :func:`oscillation_index` of a material called free of
        chatter, over the settled second half of its phases. Clean runs
        measure ≤ 0.02, chattering ones ≥ 0.3.
    operator_dampings : tuple of float
        ``P`` values (N·s/m) of the BIAS-safe gain's sensitivity to the
        operator damping the observer may assume.
    slow_observer_period : float
        s: the 50 Hz variant of the adaptive P–P run (full run only).
    cost_repeats : int
        Observer updates timed outside the loop.
    workers : int
        Worker processes for the two cases (1: in-process).
    """

    teleoperation: AdaptiveTeleoperationConfig = field(
        default_factory=AdaptiveTeleoperationConfig
    )
    force_position: AdaptiveTeleoperationConfig = field(
        default_factory=_force_position_config
    )
    duration: float = 17.0  # s
    quick_duration: float = 8.5  # s
    quick_first_switch_time: float = 2.5  # s
    quick_switch_period: float = 3.0  # s
    verify_duration: float = 6.0  # s
    quick_verify_duration: float = 4.0  # s
    divergence_limit: float = 0.1  # m
    contact_threshold: float = 0.05  # N
    slow_observer_period: float = 0.02  # s
    cost_repeats: int = 200
    workers: int = 2
    oscillation_limit: float = 0.05
    operator_dampings: tuple = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)  # N·s/m


# ------------------------------------------------------------------ analysis


def steady_sigma(tc, stiffness, damping):
    """``(σK, σB)`` of ``EstimateUncertainty`` at a converged, exact estimate (no innovation)."""
    u = tc.uncertainty
    return (
        u.relative_stiffness * stiffness + u.stiffness_floor,
        u.relative_damping * damping + u.damping_floor,
    )


def nominal_box(tc, material):
    """The observer's box at a converged estimate of ``material`` (KelvinVoigtConfig)."""
    sk, sb = steady_sigma(tc, material.stiffness, material.damping)
    return box_from_estimate(
        material.stiffness, material.damping, sk, sb, tc.observer.n_sigma
    )


def safe_prefix(gains, margins, threshold):
    """Largest candidate the scheduler can reach from the bottom: the top of the safe run.

    ``GainSchedule`` rises only through consecutive candidates that clear the
    threshold (with zero hysteresis), so this is the steady gain it settles
    at; ``nan`` if the lowest candidate is unsafe.
    """
    ok = np.asarray(margins) >= threshold
    if not ok[0]:
        return math.nan
    n = int(np.argmin(ok)) if not ok.all() else ok.size
    return float(gains[n - 1])


def zin_ratio(tp, material, omega):
    """``Zin/Ze`` of network ``tp`` (on ``omega``) for a KV ``material``."""
    ze = material.damping + material.stiffness / (1j * np.asarray(omega))
    return input_impedance(tp, ze) / ze


def analysis(tc, quick, progress, operator_dampings=(5.0,)):
    """BIAS margins of the nominal boxes, the chosen gains, grid check, g_max(K) and g_max(P)."""
    progress("frequency domain: BIAS margins of the soft and hard boxes")
    ev = make_margin_evaluator(tc)
    gains = ev.gains
    tau, P = tc.scheduler.threshold, tc.operator_damping
    soft, hard = tc.environment.parameter_sets[:2]
    m_soft = ev.margin(nominal_box(tc, soft), P)
    m_hard = ev.margin(nominal_box(tc, hard), P)
    aggressive = safe_prefix(gains, m_soft, tau)
    conservative = safe_prefix(gains, np.minimum(m_soft, m_hard), tau)
    if not (math.isfinite(aggressive) and math.isfinite(conservative)):
        raise ValueError(
            "no scenario: the lowest candidate gain is not BIAS-safe on the soft box "
            f"(largest safe {aggressive}) or on both boxes (largest safe {conservative})"
        )
    i_aggr = int(np.flatnonzero(gains == aggressive)[0])
    out = {
        "gains": gains,
        "omega_range": [tc.omega_min, tc.omega_max, tc.n_omega],
        "operator_damping": P,
        "threshold": tau,
        "margins_soft": m_soft,
        "margins_hard": m_hard,
        "gain_max_soft": aggressive,
        "gain_max_hard": safe_prefix(gains, m_hard, tau),
        "aggressive": aggressive,
        "conservative": conservative,
        "hard_margin_at_aggressive": float(m_hard[i_aggr]),
        "soft_margin_at_aggressive": float(m_soft[i_aggr]),
        "boxes": {
            name: asdict(nominal_box(tc, m))
            for name, m in (("soft", soft), ("hard", hard))
        },
    }
    progress("frequency domain: grid convergence of the BIAS-safe gains")
    checks = []
    grids = [(tc.omega_min, tc.omega_max, 4 * tc.n_omega)]
    if not quick:
        grids = (
            [(tc.omega_min, tc.omega_max, max(tc.n_omega // 2, 50))]
            + grids
            + [(tc.omega_min / 10, tc.omega_max * 10 / 3, 8 * tc.n_omega)]
        )
    for lo, hi, n in grids:
        e2 = make_margin_evaluator(replace(tc, omega_min=lo, omega_max=hi, n_omega=n))
        checks.append(
            {
                "omega_min": lo,
                "omega_max": hi,
                "n_omega": n,
                "gain_max_soft": safe_prefix(
                    gains, e2.margin(nominal_box(tc, soft), P), tau
                ),
                "gain_max_hard": safe_prefix(
                    gains, e2.margin(nominal_box(tc, hard), P), tau
                ),
            }
        )
    out["grid_check"] = checks
    progress("frequency domain: largest BIAS-safe gain vs environment stiffness")
    ks = np.geomspace(30.0, 3e4, 9 if quick else 25)
    curve = {}
    for b_env in (soft.damping, hard.damping):
        curve[b_env] = [
            safe_prefix(
                gains,
                ev.margin(
                    nominal_box(
                        tc, replace(soft, stiffness=float(k), damping=float(b_env))
                    ),
                    P,
                ),
                tau,
            )
            for k in ks
        ]
    out["gain_max_curve"] = {"stiffness": ks, "by_damping": curve}
    out["gain_max_vs_operator_damping"] = [
        {
            "P": float(p),
            "soft": safe_prefix(gains, ev.margin(nominal_box(tc, soft), p), tau),
            "hard": safe_prefix(gains, ev.margin(nominal_box(tc, hard), p), tau),
        }
        for p in operator_dampings
    ]
    return out, ev


# ------------------------------------------------------------------ time domain


def _phases(tc, duration):
    """``[(label, start, end, set index), ...]`` of the switching schedule up to ``duration``."""
    env = tc.environment
    n = len(env.parameter_sets)
    edges = [0.0]
    t = env.first_switch_time
    while t < duration:
        edges.append(t)
        t += env.switch_period
    edges.append(duration)
    names = ("soft", "hard") if n == 2 else tuple(f"set{j}" for j in range(n))
    return [
        (f"{names[j % n]}_{j}", edges[j], edges[j + 1], j % n)
        for j in range(len(edges) - 1)
    ]


def _run(tc, duration, divergence_limit, evaluator=None):
    diagram, handles = MakeAdaptiveTeleoperationDiagram(tc, duration + 1.0, evaluator)
    res = simulate_adaptive_teleoperation(
        diagram, handles, duration, divergence_limit=divergence_limit
    )
    return res, handles


def _gain_trace(res, tc):
    """The gain the master controller read every ``T``: logged, or the fixed gain; or ``None``."""
    if res.gain is not None:
        return res.gain
    if tc.scheme == "fixed":
        return np.full(res.t.size, float(tc.fixed_gain))
    return None


def _metrics(res, tc, cfg, duration, gains):
    """Stability, transparency and gain statistics of one run (module docstring).

    ``gains`` are the candidates (the gain histogram's bins); the observer's
    statistics (margins, reaction, estimate) exist for monitored runs only.
    """
    t = res.t
    g = _gain_trace(res, tc)
    xm, fh = res.master[0], res.master[2]
    xs, fe = res.slave[0], -res.environment_force
    m = {
        "status": res.status,
        "message": res.message,
        "t_end": float(t[-1]),
        "divergence_time": res.divergence_time,
        "max_network_energy": float(np.max(res.network_energy)),
        "final_network_energy": float(res.network_energy[-1]),
        "peak_fh": float(np.max(np.abs(fh))),
        "peak_fe": float(np.max(fe)),
        "peak_xs": float(np.max(np.abs(xs))),
        "wall_time": res.wall_time,
        "wall_per_sim_second": res.wall_time / max(float(t[-1]), 1e-9),
    }
    contact = fe > cfg.contact_threshold

    T = tc.time_step

    def rmse(sel):
        c = sel & contact
        return (
            rmse_percent(fe, fh, T, c, exclude_sec=0.0) if c.sum() > 10 else math.nan,
            rmse_percent(xm, xs, T, sel, exclude_sec=0.0)
            if sel.sum() > 10 and np.any(xm[sel])
            else math.nan,
        )

    m["rmse_force"], m["rmse_position"] = rmse(np.ones(t.size, bool))
    intent = tc.intent
    settled = intent.dwell * (len(intent.operating_points) - 1) + intent.blend + 0.5
    phases = {}
    for label, a, b, j in _phases(tc, duration):
        sel = (t >= a) & (t < b)
        complete = t[-1] >= b - 2 * tc.time_step
        f, p = rmse(sel) if sel.any() else (math.nan, math.nan)
        late = (t >= max(0.5 * (a + b), settled)) & (t < b)
        losses = int(np.count_nonzero(contact[:-1] & ~contact[1:] & late[1:]))
        ph = {
            "start": a,
            "end": b,
            "material": j,
            "complete": bool(complete),
            "rmse_force": f,
            "rmse_position": p,
            "oscillation": oscillation_index(t[late], fe[late], tc.intent.frequency_hz),
            "contact_losses_late": losses,
            "mean_fh": float(np.mean(fh[sel])) if sel.any() else math.nan,
            "mean_fe": float(np.mean(fe[sel])) if sel.any() else math.nan,
        }
        if g is not None and sel.any():
            ph["mean_gain"] = float(np.mean(g[sel]))
            ph["final_gain"] = float(g[sel][-1])
        phases[label] = ph
    m["phases"] = phases
    done = [ph for ph in phases.values() if ph["complete"]]
    m["phase_mean_rmse_force"] = (
        float(np.mean([ph["rmse_force"] for ph in phases.values()]))
        if len(done) == len(phases)
        else math.nan
    )
    m["phase_mean_rmse_position"] = (
        float(np.mean([ph["rmse_position"] for ph in phases.values()]))
        if len(done) == len(phases)
        else math.nan
    )
    m["max_oscillation"] = float(
        max((ph["oscillation"] for ph in done), default=math.nan)
    )
    m["contact_losses_late"] = int(sum(ph["contact_losses_late"] for ph in done))
    if g is not None:
        gains = np.asarray(gains, dtype=float)
        m["mean_gain"] = float(np.mean(g))
        idx = np.clip(
            np.searchsorted(gains, g * (1 + 1e-12), side="right") - 1, 0, gains.size - 1
        )
        counts = np.bincount(idx, minlength=gains.size) * tc.time_step
        m["time_at_gain"] = {
            f"{gains[i]:.4g}": float(counts[i]) for i in np.flatnonzero(counts)
        }
    if res.gain is not None:
        cm = res.current_margin
        m["margin_ok_fraction"] = float(np.mean(cm >= tc.scheduler.threshold))
        m["min_current_margin"] = float(np.min(cm))
        # reaction: first gain drop after each soft -> hard switch
        lat = []
        for _, a, _, j in _phases(tc, duration)[1:]:
            if j != 1 or a >= t[-1]:
                continue
            k0 = round(a / tc.time_step)
            drop = np.flatnonzero(g[k0:] < g[k0] * (1 - 1e-12))
            lat.append(float(drop[0] * tc.time_step) if drop.size else math.nan)
        m["reaction_latency"] = lat
        est = res.estimate
        m["estimate_final"] = {
            label: [
                float(est[0][round(b / tc.time_step) - 2]),
                float(est[1][round(b / tc.time_step) - 2]),
            ]
            for label, _, b, _ in _phases(tc, duration)
            if b - 2 * tc.time_step <= t[-1]
        }
    if res.passivity is not None:
        m["max_dissipation"] = [
            float(np.max(res.passivity[1])),
            float(np.max(res.passivity[3])),
        ]
        m["min_observed_energy"] = [
            float(np.min(res.passivity[0])),
            float(np.min(res.passivity[2])),
        ]
    m["materials"] = material_metrics(res, tc, cfg, duration)
    failed = {
        k: m["materials"][k]["failure"]
        for k in ("soft", "hard")
        if m["materials"][k]["failure"]
    }
    m["verdict"] = (
        "stable"
        if not failed
        else "; ".join(f"{k}: {', '.join(v)}" for k, v in failed.items())
    )
    return m


def harmonic_ratio(t, force, position, frequency):
    """``F(jω)/X(jω)`` at ``ω = 2π·frequency`` from a least-squares sine fit.

    Each signal is fitted by ``c + a sin ωt + b cos ωt`` (the window need not
    hold whole periods) and the ratio of the phasors ``b − j a``
    (``a sin ωt + b cos ωt = Re[(b − j a) e^{jωt}]``) is returned (N/m):
    ``K + jωB`` for ``F = K x + B ẋ``.
    """
    w = 2 * np.pi * frequency * np.asarray(t)
    basis = np.stack([np.ones(w.size), np.sin(w), np.cos(w)], axis=1)
    (_, af, bf), (_, ax, bx) = (
        np.linalg.lstsq(basis, np.asarray(y), rcond=None)[0] for y in (force, position)
    )
    return complex(bf, -af) / complex(bx, -ax)


def material_metrics(res, tc, cfg, duration):
    """Per material: failure modes and the absolute transparency metrics (module docstring).

    Over the settled second half of every complete phase of the material
    (from half the phase, and at least 0.5 s after the intent reaches its
    operating point; windows of at least one intent period): the force error
    ``rms(Fh − Fe)`` over contact samples (N), the static force ratio
    ``mean Fh / mean Fe``, the felt stiffness ``Re(Fh/Xm) + mm ω²`` (N/m) and
    damping ``Im(Fh/Xm)/ω`` (N·s/m) at the intent frequency (the window-length
    weighted mean of :func:`harmonic_ratio`), their true values, the largest
    :func:`oscillation_index` and the contact losses there. ``failure`` lists
    ``"diverged"`` (the divergence verdict fell in a phase of the material),
    ``"chatter"`` (oscillation above ``cfg.oscillation_limit``) and
    ``"contact loss"``.
    """
    t, T = res.t, tc.time_step
    xm, fh, fe = res.master[0], res.master[2], -res.environment_force
    contact = fe > cfg.contact_threshold
    intent = tc.intent
    settled = intent.dwell * (len(intent.operating_points) - 1) + intent.blend + 0.5
    omega = 2 * np.pi * intent.frequency_hz
    intent_period = 1.0 / intent.frequency_hz
    sets = tc.environment.parameter_sets
    slack = 50 * T  # the divergence check's granularity (simulate's check_every)
    out = {}
    for j, label in enumerate(("soft", "hard")):
        windows, diverged = [], False
        for _, a, b, jj in _phases(tc, duration):
            if jj != j:
                continue
            if (
                math.isfinite(res.divergence_time)
                and a <= res.divergence_time <= b + slack
            ):
                diverged = True
            start = max(0.5 * (a + b), settled)
            if t[-1] >= b - 2 * T and b - start >= intent_period - T / 2:
                windows.append((t >= start) & (t < b))
        row = {
            "stiffness_true": float(sets[j].stiffness),
            "damping_true": float(sets[j].damping),
            "n_windows": len(windows),
        }
        if windows:
            sel = np.any(windows, axis=0)
            c = sel & contact
            z = [
                harmonic_ratio(t[w], fh[w], xm[w], intent.frequency_hz) for w in windows
            ]
            weights = [w.sum() for w in windows]
            zf = complex(np.average(z, weights=weights))
            losses = sum(
                int(np.count_nonzero(contact[:-1] & ~contact[1:] & w[1:]))
                for w in windows
            )
            row.update(
                force_error=float(np.sqrt(np.mean((fh[c] - fe[c]) ** 2)))
                if c.any()
                else math.nan,
                rms_fe=float(np.sqrt(np.mean(fe[c] ** 2))) if c.any() else math.nan,
                static_force_ratio=float(np.mean(fh[sel]) / np.mean(fe[sel])),
                stiffness_felt=float(zf.real + tc.master.mass * omega**2),
                damping_felt=float(zf.imag / omega),
                oscillation=float(
                    max(
                        oscillation_index(t[w], fe[w], intent.frequency_hz)
                        for w in windows
                    )
                ),
                contact_losses=int(losses),
            )
        else:
            row.update(
                dict.fromkeys(
                    (
                        "force_error",
                        "rms_fe",
                        "static_force_ratio",
                        "stiffness_felt",
                        "damping_felt",
                        "oscillation",
                    ),
                    math.nan,
                ),
                contact_losses=0,
            )
        failure = []
        if diverged:
            failure.append("diverged")
        if row["oscillation"] > cfg.oscillation_limit:
            failure.append("chatter")
        if row["contact_losses"] > 0:
            failure.append("contact loss")
        row["failure"] = failure
        out[label] = row
    soft, hard = out["soft"]["stiffness_felt"], out["hard"]["stiffness_felt"]
    out["contrast"] = {
        "felt": hard / soft if soft else math.nan,
        "true": float(sets[1].stiffness / sets[0].stiffness),
    }
    return out


def oscillation_index(t, force, frequency, harmonics=3):
    """Relative RMS of ``force`` left after fitting the intent's harmonics period by period.

    The samples are cut into consecutive blocks of one intent period
    ``1/frequency`` (a shorter last block is kept if it holds ≥ 50 samples);
    in each block a constant and ``harmonics`` harmonics of ``frequency``
    (Hz) are fitted by least squares, and the index is
    ``rms(F − F̂) / rms(F)`` over all blocks. The response to the operator's
    intended motion (even with a slowly changing amplitude, e.g. while the
    gain ramps) is removed; what remains is motion the operator did not
    command: a sustained contact oscillation, chatter under a PC, bouncing.
    ``nan`` for fewer than 50 samples or a zero force.
    """
    t, f = np.asarray(t, dtype=float), np.asarray(force, dtype=float)
    if t.size < 50 or not np.any(f):
        return math.nan
    block = np.floor((t - t[0]) * frequency + 1e-9).astype(int)
    residual = []
    for b in np.unique(block):
        sel = block == b
        if sel.sum() < 50:
            continue
        w = 2 * np.pi * frequency * t[sel]
        cols = [np.ones(w.size)]
        for h in range(1, harmonics + 1):
            cols += [np.sin(h * w), np.cos(h * w)]
        basis = np.stack(cols, axis=1)
        coef, *_ = np.linalg.lstsq(basis, f[sel], rcond=None)
        residual.append(f[sel] - basis @ coef)
    if not residual:
        return math.nan
    r = np.concatenate(residual)
    return float(np.sqrt(np.mean(r**2)) / np.sqrt(np.mean(f**2)))


def _trace(res, tc, stride=5):
    out = {
        "t": res.t[::stride],
        "xm": res.master[0, ::stride],
        "xs": res.slave[0, ::stride],
        "fh": res.master[2, ::stride],
        "fe": -res.environment_force[::stride],
        "stiffness": res.stiffness[::stride],
        "damping": res.damping[::stride],
        "energy": res.network_energy[::stride],
    }
    g = _gain_trace(res, tc)
    if g is not None:
        out["gain"] = g[::stride]
    if res.gain is not None:
        out.update(
            k_hat=res.estimate[0, ::stride],
            b_hat=res.estimate[1, ::stride],
            sigma_k=res.uncertainty[0, ::stride],
            sigma_b=res.uncertainty[1, ::stride],
            observer_t=res.observer_t,
            current_margin=res.current_margin,
        )
    return out


def _scheme_config(tc, name, gains):
    if name == "adaptive":
        return replace(tc, scheme="adaptive")
    if name == "adaptive_50hz":
        return replace(
            tc,
            scheme="adaptive",
            observer=replace(tc.observer, time_step=gains["slow_period"]),
            scheduler=replace(tc.scheduler, time_step=gains["slow_period"]),
        )
    if name.startswith("fixed_"):
        # unmonitored: the monitor does not act on the loop, and its estimator
        # and observer are most of a run's cost
        return replace(
            tc, scheme="fixed", fixed_gain=gains[name[len("fixed_") :]], monitor=False
        )
    if name == "passivity":
        return replace(tc, scheme="passivity", fixed_gain=gains["aggressive"])
    if name == "delay_robust_4ch":
        return replace(tc, scheme="four_channel")
    if name == "wave_variable":
        return replace(tc, scheme="wave_variable")
    raise ValueError(f"unknown scheme {name!r}")


def _fixed_material(tc, j, gain, duration):
    """Fixed gain on material ``j`` only, one phase over the whole ``duration``."""
    m = tc.environment.parameter_sets[j]
    return replace(
        tc,
        scheme="fixed",
        fixed_gain=gain,
        monitor=False,
        environment=replace(
            tc.environment, parameter_sets=[m, m], first_switch_time=duration + 1.0
        ),
    )


def _fixed_material_run(tc, j, gain, cfg, duration):
    """One fixed-gain run on material ``j`` only: status, failure modes, energy."""
    sc = _fixed_material(tc, j, gain, duration)
    res, _ = _run(sc, duration, cfg.divergence_limit)
    mat = material_metrics(res, sc, cfg, duration)["soft"]  # the single phase
    return {
        "gain": float(gain),
        "status": res.status,
        "message": res.message,
        "failure": mat["failure"],
        "stable": not mat["failure"],
        "oscillation": mat["oscillation"],
        "contact_losses": mat["contact_losses"],
        "max_network_energy": float(np.max(res.network_energy)),
        "peak_xs": float(np.max(np.abs(res.slave[0]))),
    }


def verification(tc, a, cfg, duration, progress):
    """Fixed-material time-domain runs at the two BIAS-chosen gains."""
    out = {}
    for label, j in (("soft", 0), ("hard", 1)):
        for gname in ("aggressive", "conservative"):
            progress(f"time domain: fixed {gname} gain on the {label} material only")
            out[f"{gname}/{label}"] = _fixed_material_run(
                tc, j, a[gname], cfg, duration
            )
    return out


def time_domain_onset(tc, a, v, cfg, duration, progress):
    """Bisection over the candidates for the first one that fails on hard within ``duration``.

    Failure is any of :func:`material_metrics`' modes (divergence, chatter,
    contact loss). Assumes a single stable → failing transition between the
    conservative and the aggressive gain, whose fixed-material runs ``v``
    are the ends; if the aggressive gain does not fail on hard there is no
    onset in the range and the aggressive gain is the last stable one.
    """
    gains = np.asarray(a["gains"])
    lo = int(np.flatnonzero(gains == a["conservative"])[0])
    hi = int(np.flatnonzero(gains == a["aggressive"])[0])
    tried = {}
    if v["aggressive/hard"]["stable"]:
        return {
            "last_stable": float(gains[hi]),
            "first_unstable": math.nan,
            "tried": tried,
            "duration": duration,
        }
    while hi - lo > 1:
        mid = (lo + hi) // 2
        progress(f"time domain: onset bisection on hard, gain = {gains[mid]:.4g}")
        r = _fixed_material_run(tc, 1, float(gains[mid]), cfg, duration)
        tried[f"{gains[mid]:.4g}"] = ", ".join(r["failure"]) or "stable"
        if r["stable"]:
            lo = mid
        else:
            hi = mid
    return {
        "last_stable": float(gains[lo]),
        "first_unstable": float(gains[hi]),
        "tried": tried,
        "duration": duration,
    }


def observer_cost(tc, evaluator, repeats):
    """Seconds per :class:`StabilityObserver` update outside the loop (median of ``repeats``).

    Calls the block's ``Update`` (port evaluations, box, margins) on a fixed
    context; ``EvalUniquePeriodicDiscreteUpdate`` would return its cached
    result after the first call.
    """
    obs = StabilityObserver(evaluator, tc.observer)
    ctx = obs.CreateDefaultContext()
    soft = tc.environment.parameter_sets[0]
    obs.get_environment_estimate_input_port().FixValue(
        ctx, [soft.stiffness, soft.damping]
    )
    obs.get_estimate_uncertainty_input_port().FixValue(
        ctx, list(steady_sigma(tc, soft.stiffness, soft.damping))
    )
    obs.get_operator_damping_input_port().FixValue(ctx, [tc.operator_damping])
    state = obs.AllocateDiscreteVariables()
    times = []
    for _ in range(int(repeats)):
        t0 = time.perf_counter()
        obs.Update(ctx, state)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _benchmark_networks(tc, w):
    """The delay-robust four-channel and the wave-variable two-ports on ``w`` (rad/s)."""
    return {
        "delay_robust_4ch": four_channel_network(w, benchmark_architecture(tc)),
        "wave_variable": wave_variable_network(
            w,
            master_mass=tc.master.mass,
            master_damping=tc.master.damping + tc.wave.master_damping,
            slave_mass=tc.slave.mass,
            slave_damping=tc.slave.damping + tc.wave.slave_damping,
            coordinating_damping=tc.wave.coupling_damping,
            coordinating_stiffness=tc.wave.coupling_stiffness,
            alpha=tc.wave.force_feedforward,
            delay=tc.delay,
            wave_impedance=tc.wave.wave_impedance,
        ),
    }


def _law_network(tc, w, gain):
    """The scheduled law's network at ``gain`` with the channel delay ``Td``."""
    return four_channel_network(w, tc.law.architecture(gain).with_delay(tc.delay))


def frequency_transparency(tc, a, runs):
    """``|Zin/Ze|`` (dB) at ``omega_min`` and the intent frequency, at the final gains.

    The PO/PC run is listed at its LTI law (gain (a)): the PC makes it
    time-varying, so the entry only says what the law would transmit.
    """
    w = np.array([tc.omega_min, 2 * np.pi * tc.intent.frequency_hz])
    out = {}
    sets = tc.environment.parameter_sets
    nets = _benchmark_networks(tc, w)
    for name, run_ in runs.items():
        rows = {}
        for label, ph in run_["metrics"]["phases"].items():
            g = (
                a["aggressive"]
                if name == "passivity"
                else ph.get("final_gain", math.nan)
            )
            if name in nets:
                tp = nets[name]
            elif math.isfinite(g):
                tp = _law_network(tc, w, g)
            else:
                continue
            r = 20 * np.log10(np.abs(zin_ratio(tp, sets[ph["material"]], w)))
            rows[label] = {
                "gain": g,
                "db_at_omega_min": float(r[0]),
                "db_at_intent": float(r[1]),
                "time_varying": name == "passivity",
            }
        out[name] = rows
    return {"omega": w, "by_scheme": out}


def transparency_curves(tc, a, runs, with_benchmarks, n=200):
    """``|Zin/Ze|`` (dB) vs ω for each material: fixed gains, adaptive final gain, benchmarks."""
    w = np.logspace(np.log10(tc.omega_min), 3, n)
    nets = _benchmark_networks(tc, w) if with_benchmarks else {}
    out = {"omega": w}
    for j, label in ((0, "soft"), (1, "hard")):
        m = tc.environment.parameter_sets[j]
        g = tc.law.gain_name
        curves = {
            f"(a) {g} = {a['aggressive']:.3g}": _law_network(tc, w, a["aggressive"]),
            f"(b) {g} = {a['conservative']:.3g}": _law_network(
                tc, w, a["conservative"]
            ),
        }
        final = [
            ph.get("final_gain")
            for ph in runs["adaptive"]["metrics"]["phases"].values()
            if ph["material"] == j and ph["complete"]
        ]
        if final:
            curves[f"(c) adaptive, final {g} = {final[0]:.3g}"] = _law_network(
                tc, w, final[0]
            )
        if with_benchmarks:
            curves.update(nets)
        out[label] = {
            k: 20 * np.log10(np.abs(zin_ratio(tp, m, w))) for k, tp in curves.items()
        }
    return out


def _quick_config(tc, cfg):
    # the observer's grid is the full run's: on the P–P hard box a grid of 300
    # points or fewer gives another BIAS-safe gain than 600 … 4800 (grid_check)
    return replace(
        tc,
        environment=replace(
            tc.environment,
            first_switch_time=cfg.quick_first_switch_time,
            switch_period=cfg.quick_switch_period,
        ),
    )


def run_case(tc, cfg, quick, progress, benchmarks=False):
    """Every number of one law (module docstring): analysis, verification, onset, runs."""
    duration = cfg.quick_duration if quick else cfg.duration
    verify = cfg.quick_verify_duration if quick else cfg.verify_duration
    if quick:
        tc = _quick_config(tc, cfg)
    a, evaluator = analysis(tc, quick, progress, cfg.operator_dampings)
    r = {
        "duration": duration,
        "analysis": a,
        "teleoperation": tc,
        "reaction_latency_bounds": reaction_latency_bounds(tc),
        "phases": _phases(tc, duration),
    }
    r["verification"] = verification(tc, a, cfg, verify, progress)
    r["onset"] = time_domain_onset(tc, a, r["verification"], cfg, verify, progress)
    gains = {
        "aggressive": a["aggressive"],
        "conservative": a["conservative"],
        "best": r["onset"]["last_stable"],
        "slow_period": cfg.slow_observer_period,
    }
    names = list(SCHEMES) + (list(BENCHMARKS) if benchmarks and not quick else [])
    runs = {}
    for name in names:
        if name == "fixed_best" and gains["best"] == gains["conservative"]:
            runs[name] = runs["fixed_conservative"]  # the same run (deterministic)
            continue
        progress(f"switching run: {name}")
        sc = _scheme_config(tc, name, gains)
        # one evaluator for every monitored run (its networks do not depend on
        # the observer period)
        ev = evaluator if sc.scheme == "adaptive" else None
        res, handles = _run(sc, duration, cfg.divergence_limit, ev)
        runs[name] = {
            "metrics": _metrics(res, sc, cfg, duration, evaluator.gains),
            "trace": _trace(res, sc),
        }
        if name == "adaptive":
            # the closed-loop gain rule, from the logs (GainSchedule.run of the
            # margins the scheduler read: row j-1 at update j)
            core = GainSchedule(
                handles.evaluator.gains,
                tc.scheduler.threshold,
                tc.scheduler.hysteresis,
                tc.scheduler.max_rate,
                tc.scheduler.time_step,
            )
            stride = round(tc.scheduler.time_step / tc.time_step)
            logged = res.gain[::stride][: res.margins.shape[0]]
            replay = core.run(
                tc.scheduler.initial_gain,
                np.vstack([res.margins[:1], res.margins[:-1]]),
            )
            runs[name]["schedule_replay_max_error"] = float(
                np.max(np.abs(logged - replay))
            )
    r["runs"] = runs
    progress("observer cost")
    cost = {
        "observer_update_sec": observer_cost(tc, evaluator, cfg.cost_repeats),
        "n_freq": evaluator.n_freq,
        "n_gain": evaluator.n_gain,
        "wall_per_sim_second": {
            n: v["metrics"]["wall_per_sim_second"] for n, v in runs.items()
        },
    }
    if "adaptive_50hz" in runs:
        fast = runs["adaptive"]["metrics"]["wall_per_sim_second"]
        slow = runs["adaptive_50hz"]["metrics"]["wall_per_sim_second"]
        calls = 1 / tc.observer.time_step - 1 / cfg.slow_observer_period
        cost["in_loop_update_sec"] = (fast - slow) / calls
    r["observer_cost"] = cost
    r["frequency_transparency"] = frequency_transparency(tc, a, runs)
    r["transparency_curves"] = transparency_curves(
        tc, a, runs, "delay_robust_4ch" in runs
    )
    return r


def _quiet(message):
    """Progress sink of a worker process (the parent reports each case's time)."""


def _named_case(name, tc, cfg, quick, progress):
    return run_case(
        tc,
        cfg,
        quick,
        lambda m: progress(f"[{name}] {m}"),
        benchmarks=name == "position_position",
    )


def run(cfg, quick=False, progress=print):
    """Both cases (module docstring): ``{"quick", "cases": {name: run_case(...)}, ...}``.

    The two cases are independent and run on ``cfg.workers`` forked processes
    (:func:`~teleop_drake.experiments.ch7_contact_data.run_data_sets`, the
    experiments' one pool), the position–position case (the longer) first.
    """
    inner = progress if cfg.workers <= 1 else _quiet
    tasks = [
        ((name,), _named_case, (name, tc, cfg, quick, inner), {})
        for name, tc in (
            ("position_position", cfg.teleoperation),
            ("force_position", cfg.force_position),
        )
    ]
    values, seconds = run_data_sets(tasks, cfg.workers, progress)
    for name, sec in seconds.items():
        progress(f"case {name}: {sec:.1f} s")
    cases = {name: values[(name,)] for name in CASES}
    return {
        "quick": quick,
        "cases": cases,
        "contact_threshold": cfg.contact_threshold,
        "oscillation_limit": cfg.oscillation_limit,
        "case_seconds": seconds,
    }


# ------------------------------------------------------------------ claims


def _materials_txt(m):
    """One line of the per-material absolute metrics of a run's ``materials``."""
    parts = []
    for label in ("soft", "hard"):
        x = m[label]
        parts.append(
            f"{label}: force error {x['force_error']:.3g} N (rms Fe {x['rms_fe']:.3g} N), "
            f"static Fh/Fe {x['static_force_ratio']:.3g}, felt K {x['stiffness_felt']:.4g} "
            f"vs {x['stiffness_true']:.4g} N/m, felt B {x['damping_felt']:.3g} vs "
            f"{x['damping_true']:.3g} N·s/m, oscillation {x['oscillation']:.3g}, "
            f"{x['contact_losses']} contact losses"
            + (f" [{', '.join(x['failure'])}]" if x["failure"] else "")
        )
    return (
        "; ".join(parts) + f"; contrast felt hard/soft {m['contrast']['felt']:.3g} "
        f"(true {m['contrast']['true']:.3g})"
    )


def _onset_txt(case):
    a, onset, g = case["analysis"], case["onset"], case["teleoperation"].law.gain_name
    key = f"{onset['first_unstable']:.4g}"
    if not math.isfinite(onset["first_unstable"]):
        return (
            f"no failure on hard up to the aggressive {g} = {onset['last_stable']:.4g} "
            f"within {onset['duration']:g} s"
        )
    return (
        f"time-domain onset on hard with this hand between {g} = "
        f"{onset['last_stable']:.4g} (stable) and {onset['first_unstable']:.4g} "
        f"(fails within {onset['duration']:g} s: "
        f"{onset['tried'].get(key, 'the aggressive run')}), "
        f"{onset['last_stable'] / a['gain_max_hard']:.3g}–"
        f"{onset['first_unstable'] / a['gain_max_hard']:.3g}× the largest BIAS-safe "
        f"{g} = {a['gain_max_hard']:.4g}"
    )


def claims(r):
    """The five claims (module docstring): four on the F–P case, one on the P–P case."""
    fp, pp = r["cases"]["force_position"], r["cases"]["position_position"]
    a = fp["analysis"]
    runs = fp["runs"]
    ada, agg, con, best = (
        runs[n]["metrics"]
        for n in ("adaptive", "fixed_aggressive", "fixed_conservative", "fixed_best")
    )
    lim = r["oscillation_limit"]
    v = fp["verification"]
    ver = "; ".join(
        f"{k}: {', '.join(x['failure']) or 'stable'} (oscillation "
        f"{x['oscillation']:.3g}, {x['contact_losses']} contact losses)"
        for k, x in v.items()
    )
    fails = float(
        bool(agg["materials"]["hard"]["failure"])
        and not agg["materials"]["soft"]["failure"]
    )
    out = [
        make_claim(
            "beyond.fixed_aggressive_unstable_on_hard",
            "§9.2.1 (with §3.7.2, §7.6.5)",
            1.0,
            fails,
            "",
            0.0,
            "1 = the force–position law with the force-feedback gain tuned for the soft "
            "contact fails on the hard inclusion (diverges, chatters or loses contact) and not "
            f"on the soft tissue. Frequency domain: Kf = {a['aggressive']:.4g} is the largest "
            f"candidate BIAS-safe on the soft box (margin {a['soft_margin_at_aggressive']:.3g}) "
            f"and not on the hard box (margin {a['hard_margin_at_aggressive']:.3g}; largest "
            f"BIAS-safe Kf there {a['gain_max_hard']:.4g}), P = {a['operator_damping']:g} N·s/m, "
            f"networks with Td + T. Switching run at Kf = {a['aggressive']:.4g}: "
            f"{agg['verdict']} (oscillation limit {lim:g}). Fixed-material runs: {ver}. "
            f"{_onset_txt(fp)}: BIAS (every passive operator with damping ≥ P, every "
            "environment in the box) is sufficient, not necessary.",
            relation="ge",
        )
    ]
    stable = float(ada["verdict"] == "stable")
    out.append(
        make_claim(
            "beyond.adaptive_stable",
            "§9.2.1–9.2.2",
            1.0,
            stable,
            "",
            0.0,
            f"1 = the adaptive force–position run over {fp['duration']:g} s neither diverges "
            f"nor chatters (oscillation ≤ {lim:g} of rms Fe after removing the intent's "
            "harmonics) nor loses contact on either material: "
            f"{ada['verdict']}. Max network energy {ada['max_network_energy']:.3g} J. First "
            "gain drop after each soft → hard switch: "
            + ", ".join(f"{1e3 * x:.0f} ms" for x in ada["reaction_latency"])
            + f" (bounds {1e3 * fp['reaction_latency_bounds'][0]:.0f}–"
            f"{1e3 * fp['reaction_latency_bounds'][1]:.0f} ms); time at each Kf (> 0.1 s): "
            + ", ".join(
                f"{k}: {x:.2f} s" for k, x in ada["time_at_gain"].items() if x > 0.1
            )
            + f"; replay of the logged margins through GainSchedule matches the logged gains "
            f"to {runs['adaptive']['schedule_replay_max_error']:.1e}.",
            relation="ge",
        )
    )
    sa, sc = ada["materials"]["soft"], con["materials"]["soft"]
    ratio = sa["force_error"] / sc["force_error"]
    out.append(
        make_claim(
            "beyond.adaptive_force_error_ratio_soft",
            "§9.2.1, eqs. (4.16)–(4.17)",
            1.0,
            ratio,
            "",
            0.0,
            "Force error rms(Fh − Fe) in N on the soft tissue (settled second half of its "
            f"phases, contact samples), adaptive / fixed conservative Kf = "
            f"{a['conservative']:.4g}: {sa['force_error']:.4g} / {sc['force_error']:.4g} N. "
            f"Adaptive: {_materials_txt(ada['materials'])}. Conservative: "
            f"{_materials_txt(con['materials'])}. Best hand-specific fixed Kf = "
            f"{fp['onset']['last_stable']:.4g} (the last candidate stable in the "
            "fixed-material onset bisection on hard with this hand, a reference BIAS cannot "
            f"know): {_materials_txt(best['materials'])} ({best['verdict']}).",
            relation="lt",
        )
    )
    contrast = ada["materials"]["contrast"]["felt"]
    out.append(
        make_claim(
            "beyond.inclusion_contrast",
            "§9.2.1 (palpation, §7.6.5)",
            1.0,
            contrast,
            "",
            0.0,
            "Felt stiffness on the hard inclusion / on the soft tissue under the adaptive "
            "force–position scheme (Re(Fh/Xm) + mm ω² at the intent frequency, settled "
            f"phases): {ada['materials']['hard']['stiffness_felt']:.4g} / "
            f"{ada['materials']['soft']['stiffness_felt']:.4g} N/m (true "
            f"{ada['materials']['contrast']['true']:.3g}×): "
            + (
                "the inclusion feels stiffer, the palpation cue survives"
                if contrast > 1
                else "the inclusion does not feel stiffer than the tissue"
            )
            + ". Fixed conservative "
            f"{con['materials']['contrast']['felt']:.3g}, best fixed "
            f"{best['materials']['contrast']['felt']:.3g}.",
            relation="gt",
        )
    )
    pa = pp["analysis"]
    pruns = pp["runs"]
    pada, pcon, pbest = (
        pruns[n]["metrics"] for n in ("adaptive", "fixed_conservative", "fixed_best")
    )
    pcontrast = pada["materials"]["contrast"]["felt"]
    out.append(
        make_claim(
            "beyond.pp_inclusion_contrast",
            "§9.2.1 with §4.6",
            1.0,
            pcontrast,
            "",
            0.0,
            "The honest negative example: the same adaptive scheme scheduling the master PD "
            "gain Kc of the position–position law. Felt hard / felt soft stiffness "
            f"{pada['materials']['hard']['stiffness_felt']:.4g} / "
            f"{pada['materials']['soft']['stiffness_felt']:.4g} N/m: "
            + (
                "the inclusion feels stiffer"
                if pcontrast > 1
                else "the inclusion does not feel stiffer than the tissue (on hard the scheduler "
                "keeps Kc near its lowest candidates, where the master PD renders almost "
                "nothing; at 1 Hz the coupled slave inertia also enters what the hand feels)"
            )
            + f". BIAS is conservative here: largest BIAS-safe Kc on hard "
            f"{pa['gain_max_hard']:.4g}, "
            f"{_onset_txt(pp)}. Adaptive: {_materials_txt(pada['materials'])} "
            f"({pada['verdict']}). Conservative Kc = {pa['conservative']:.4g}: "
            f"{_materials_txt(pcon['materials'])}. Best hand-specific fixed Kc = "
            f"{pp['onset']['last_stable']:.4g}: {_materials_txt(pbest['materials'])} "
            f"({pbest['verdict']}).",
            relation="gt",
        )
    )
    return out


# ------------------------------------------------------------------ figures

#: Readable legend names of the switching runs (keys of ``r["runs"]``).
RUN_NAMES = {
    "adaptive": "adaptive",
    "fixed_aggressive": "fixed, (a) aggressive",
    "fixed_conservative": "fixed, (b) conservative",
    "fixed_best": "fixed, best hand-tuned",
    "passivity": "passivity observer",
    "delay_robust_4ch": "delay-robust 4-channel",
    "wave_variable": "wave variable",
    "adaptive_50hz": "adaptive, 50 Hz observer",
}


def _style(name):
    """House series style of a run, fixed by its place in ``SCHEMES + BENCHMARKS``.

    The house cycle has seven styles; the eighth run (full mode only) is dark grey, dotted.
    """
    i = (SCHEMES + BENCHMARKS).index(name)
    return (
        plotting.series(i)
        if i < len(plotting.COLORS)
        else {"color": "0.35", "linestyle": (0, (1, 2))}
    )


def _shade(ax, r):
    for _, a, b, j in r["phases"]:
        if j == 1:
            ax.axvspan(a, b, color="0.88", zorder=0, lw=0)


def _symlog_ticks(ax, linthresh, per_side=3):
    """Symlog y-axis with at most ``per_side`` labelled decades each side of 0."""
    from matplotlib.ticker import NullLocator

    ax.set_yscale("symlog", linthresh=linthresh)
    lo, hi = ax.get_ylim()
    k0 = math.floor(math.log10(linthresh))

    def decades(top):
        if top <= linthresh:
            return []
        k1 = math.floor(math.log10(top))
        step = max(1, math.ceil((k1 - k0 + 1) / per_side))
        return list(range(k1, k0 - 1, -step))[::-1]

    ticks = (
        [-(10.0**k) for k in decades(-lo)][::-1]
        + [0.0]
        + [10.0**k for k in decades(hi)]
    )
    labels = [
        (
            "0"
            if t == 0
            else f"{'−' if t < 0 else ''}$10^{{{round(math.log10(abs(t)))}}}$"
        )
        for t in ticks
    ]
    ax.set_yticks(ticks, labels)
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_ylim(lo, hi)


def figures(r, out_dir):
    """Every case's figures (:func:`case_figures`).

    The file names are prefixed ``beyond_fp_`` / ``beyond_pp_``.
    """
    writer = FigureWriter(Path(out_dir))
    for name, prefix in (
        ("force_position", "beyond_fp_"),
        ("position_position", "beyond_pp_"),
    ):
        case_figures(r["cases"][name], writer, prefix)
    return writer.figures


def case_figures(r, writer, prefix):
    """Margin and gain traces, estimate vs truth, forces, positions, energy, BIAS scenario."""
    import matplotlib

    matplotlib.use("Agg")

    a, runs = r["analysis"], r["runs"]
    gname = r["teleoperation"].law.gain_name
    shown = [n for n in runs if n.startswith(("adaptive", "fixed_"))]

    fig, ax = plotting.subplots(columns=1, aspect=0.8)
    curve = a["gain_max_curve"]
    for i, (b_env, kc) in enumerate(curve["by_damping"].items()):
        ax.loglog(
            curve["stiffness"],
            kc,
            marker="o",
            ms=2.5,
            label=f"B = {b_env:g} N·s/m",
            **plotting.series(i),
        )
    soft, hard = (r["teleoperation"].environment.parameter_sets[j] for j in (0, 1))
    ax.axvline(soft.stiffness, color="0.55", ls=":", lw=0.9, label="soft tissue K")
    ax.axvline(hard.stiffness, color="0.25", ls=":", lw=0.9, label="hard inclusion K")
    ax.axhline(a["aggressive"], color="k", ls="--", lw=0.8, label="(a) aggressive gain")
    ax.axhline(
        a["conservative"], color="k", ls="-.", lw=0.8, label="(b) conservative gain"
    )
    if math.isfinite(r["onset"]["first_unstable"]):
        ax.plot(
            [hard.stiffness],
            [r["onset"]["first_unstable"]],
            "kv",
            ms=5,
            ls="none",
            label="time-domain onset on hard",
        )
    ax.set_xlabel(plotting.axis_label("environment stiffness K", "N/m"))
    ax.set_ylabel(f"largest BIAS-safe {gname}")
    ax.grid(which="both")
    plotting.legend_outside(fig, where="below", ncols=2)
    writer.save(
        fig,
        f"{prefix}scenario.png",
        f"Largest BIAS-safe gain {gname} vs environment stiffness (observer box ±nσ at "
        f"a converged estimate; delay Td = {r['teleoperation'].delay * 1e3:g} ms, "
        f"operator damping P = {a['operator_damping']:g} N·s/m), the two fixed gains "
        "and the time-domain onset on hard.",
    )

    fig, axs = plotting.subplots(2, 1, columns=2, aspect=0.55, sharex=True)
    for n in shown:
        tr = runs[n]["trace"]
        if "current_margin" in tr:  # monitored runs (the adaptive ones)
            axs[0].plot(tr["observer_t"], tr["current_margin"], lw=0.8, **_style(n))
        axs[1].semilogy(tr["t"], tr["gain"], lw=0.9, label=RUN_NAMES[n], **_style(n))
    axs[0].axhline(
        r["teleoperation"].scheduler.threshold,
        color="k",
        lw=0.6,
        ls="--",
        label="threshold",
    )
    _symlog_ticks(axs[0], 1e-9)
    axs[0].set_ylabel("margin M of the gain in use")
    axs[1].set_ylabel(gname)
    axs[1].set_xlabel(plotting.axis_label("time", "s"))
    for ax in axs:
        _shade(ax, r)
        ax.grid()
    plotting.legend_outside(fig, where="right")
    writer.save(
        fig,
        f"{prefix}margin_gain.png",
        "Stability observer: margin M(Kc) of the gain in use in the adaptive runs "
        "(top, symlog, linear within ±1e-9; dashed: threshold) and the gain, adaptive "
        "vs fixed gains (bottom); grey bands: hard inclusion.",
    )

    fig, axs = plotting.subplots(2, 1, columns=2, aspect=0.5, sharex=True)
    tr = runs["adaptive"]["trace"]
    n_sig = r["teleoperation"].observer.n_sigma
    axs[0].fill_between(
        tr["t"],
        np.maximum(tr["k_hat"] - n_sig * tr["sigma_k"], 1.0),
        tr["k_hat"] + n_sig * tr["sigma_k"],
        color=plotting.COLORS[4],
        alpha=0.25,
        lw=0,
        zorder=1,
        label=f"K̂ ± {n_sig:g}σ (observer box)",
    )
    axs[0].semilogy(
        tr["t"], tr["stiffness"], color="k", ls="-", lw=1.6, zorder=2, label="true K"
    )
    axs[0].semilogy(
        tr["t"],
        np.maximum(tr["k_hat"], 1.0),
        lw=0.9,
        zorder=3,
        label="K̂ (slave)",
        **plotting.series(0),
    )
    axs[1].plot(tr["t"], tr["damping"], color="k", ls="-", lw=1.6, label="true B")
    axs[1].plot(tr["t"], tr["b_hat"], lw=0.9, label="B̂ (slave)", **plotting.series(1))
    axs[0].set_ylabel(plotting.axis_label("stiffness", "N/m"))
    axs[1].set_ylabel(plotting.axis_label("damping", "N·s/m"))
    axs[1].set_xlabel(plotting.axis_label("time", "s"))
    for ax in axs:
        _shade(ax, r)
        ax.grid()
        plotting.legend_outside(ax)
    writer.save(
        fig,
        f"{prefix}estimate.png",
        "Online KV estimate (SPRLS, slave side, adaptive run) vs the true material "
        "(black), with the observer's box; grey bands: hard inclusion.",
    )

    names = list(runs)
    for key, label, quantity, unit, scale, file in (
        (
            ("fh", "fe"),
            ("Fh (operator)", "Fe (environment)"),
            "force",
            "N",
            1.0,
            f"{prefix}forces.png",
        ),
        (
            ("xm", "xs"),
            ("master", "slave"),
            "position",
            "mm",
            1e3,
            f"{prefix}positions.png",
        ),
    ):
        fig, axs = plotting.subplots(
            len(names), 1, columns=2, height=1.3 * len(names) + 0.5, sharex=True
        )
        for ax, n in zip(axs, names, strict=True):
            tr = runs[n]["trace"]
            ax.plot(
                tr["t"],
                scale * tr[key[0]],
                lw=0.7,
                label=label[0],
                **plotting.series(0),
            )
            ax.plot(
                tr["t"],
                scale * tr[key[1]],
                lw=0.7,
                label=label[1],
                **plotting.series(1),
            )
            met = runs[n]["metrics"]
            ax.set_title(
                f"{RUN_NAMES[n]}: {met['verdict']} {met['message']}".strip(),
                loc="left",
                fontsize=plotting.FONT_SIZE,
            )
            ax.set_ylabel(plotting.axis_label(quantity, unit))
            _shade(ax, r)
            ax.grid()
            if key[0] == "fh":
                hi = max(1.0, np.nanpercentile(np.abs(scale * tr[key[1]]), 99.5) * 1.3)
                ax.set_ylim(-0.3 * hi, hi)
        axs[-1].set_xlabel(plotting.axis_label("time", "s"))
        plotting.legend_outside(fig, handles=axs[0].get_lines(), where="below", ncols=2)
        writer.save(
            fig,
            file,
            f"{'Forces' if key[0] == 'fh' else 'Positions'} of every "
            "scheme on the switching run (grey: hard inclusion).",
        )

    fig, ax = plotting.subplots(columns=2, aspect=0.4)
    for k, n in enumerate(names):
        tr = runs[n]["trace"]
        ax.plot(
            tr["t"],
            tr["energy"],
            lw=0.7,
            alpha=0.85,
            zorder=2 + k,
            label=RUN_NAMES[n],
            **_style(n),
        )
    _symlog_ticks(ax, 1e-3)
    ax.set_xlabel(plotting.axis_label("time", "s"))
    ax.set_ylabel(plotting.axis_label("network energy", "J"))
    _shade(ax, r)
    ax.grid()
    plotting.legend_outside(ax)
    writer.save(
        fig,
        f"{prefix}energy.png",
        "Energy the controllers and channel delivered to the manipulators "
        "(≤ 0 for a passive network; symlog, linear within ±1e-3 J); grey bands: "
        "hard inclusion.",
    )

    tcur = r["transparency_curves"]
    fig, axs = plotting.subplots(1, 2, columns=2, aspect=0.4, sharey=True)
    for ax, label in zip(axs, ("soft", "hard"), strict=True):
        for i, (k, db) in enumerate(tcur[label].items()):
            # (b) and (c) can coincide (adaptive final gain = conservative gain): (b)
            # carries hollow markers so it stays visible under (c)
            marks = (
                {"marker": "o", "ms": 3.5, "mfc": "none", "markevery": 12}
                if k.startswith("(b)")
                else {}
            )
            ax.semilogx(
                tcur["omega"], db, lw=1.0, label=k, **plotting.series(i), **marks
            )
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"{label} material")
        ax.set_xlabel(plotting.axis_label("ω", "rad/s"))
        ax.grid(which="both")
    axs[0].set_ylabel(plotting.axis_label("|Zin/Ze|", "dB"))
    plotting.legend_outside(fig, where="below", ncols=2)
    writer.save(
        fig,
        f"{prefix}transparency.png",
        "Transparency |Zin/Ze| of the delayed law at the fixed and the adaptive "
        "final gains (and the ch. 5 benchmarks when run; 0 dB: transparent).",
    )


def _jsonable_run(v):
    return {
        "metrics": v["metrics"],
        **{k: x for k, x in v.items() if k not in ("metrics", "trace")},
    }


def table(case):
    """The result table of one case: one row per switching run, per-material metrics."""
    rows = {}
    for n, v in case["runs"].items():
        m = v["metrics"]
        rows[n] = {
            "verdict": m["verdict"],
            "status": m["status"],
            "divergence_time": m["divergence_time"],
            "max_network_energy": m["max_network_energy"],
            "materials": m["materials"],
            "rmse_force_percent": m["rmse_force"],
            "phase_mean_rmse_force_percent": m["phase_mean_rmse_force"],
            "max_oscillation": m["max_oscillation"],
            "contact_losses_late": m["contact_losses_late"],
            "mean_gain": m.get("mean_gain", math.nan),
            "time_at_gain": m.get("time_at_gain", {}),
        }
    return rows


def _case_results(case):
    keys = (
        "analysis",
        "verification",
        "onset",
        "observer_cost",
        "frequency_transparency",
        "transparency_curves",
        "reaction_latency_bounds",
        "phases",
        "duration",
    )
    return {
        "table": table(case),
        **{k: case[k] for k in keys},
        "runs": {n: _jsonable_run(v) for n, v in case["runs"].items()},
        "config": asdict(case["teleoperation"]),
    }


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: run, claims, figures, results."""
    r = run(BeyondConfig(), quick=quick, progress=progress)
    progress("figures")
    figs = figures(r, out_dir)
    results = {name: _case_results(case) for name, case in r["cases"].items()}
    return ExperimentOutput(claims=claims(r), figures=figs, results=results)


def main(argv=None):
    """Run it alone: ``python experiments/beyond_adaptive.py --out out/beyond``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/beyond", argv)


if __name__ == "__main__":
    main()
