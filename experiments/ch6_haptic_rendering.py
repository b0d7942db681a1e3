"""Chapter 6: minimum haptic-device damping for position- vs velocity-sampled rendering.

Analysis (:mod:`teleop_drake.haptics.bounds`): the eight cases of §6.3
(position/velocity sampling × backward-difference/Tustin wall × accurate
aliasing/approximate 1/T sampler model), figs. 6.2, 6.3, 6.5, 6.6 (T = 5 ms,
B = 20 and 200 N·s/m, K up to 5e4 N/m), and every printed closed form checked
against the general condition it simplifies.

Time domain (the evaluation the thesis leaves to future work, §9.2.3): the
exact sampled-data loop — its spectral radius and Drake simulation — gives
the critical device damping for the released device and for random passive
operators, overlaid on the analytic bounds.

Notes: readings of §6.3
-----------------------
The four printed forms (6.10), (6.12), (6.17) and (6.22) put the frequency
factor on ``KT/2`` alone, ``F(θ) KT/2 − B g(θ)``, where the general
condition gives ``F(θ) (KT/2 − B g(θ))``. The error is ``B g (1 − F)``: it
is zero as θ→0 and for ``B = 0``, and largest at ω = π/T, where it is
``B (1 − 4/π²) ≈ 0.595 B`` for (6.10) and (6.12) and ``B`` for (6.17) and
(6.22). The printed (6.12), (6.17) and (6.22) lie *below*
the true bound, so they are unsafe. The printed (6.10) lies below it for
ωT < π/2 and above it beyond. The thesis's own §6.4 difference
"−(KT/2) cos²" between (6.15) and (6.17) holds only for the bracketed form
(with argument ``ωT/2``). The thesis's frequency-independent statements
(``KT/2 − B`` after (6.12), (6.17) and (6.22), "always stable" for velocity
BD) still hold under its standing assumption ``b > 0``: each corrected
supremum is ``≤ max(c, 0)``.

Other readings: the BD velocity wall in §6.3.5 is printed
``Hv = K + B(1 − z⁻¹)/T`` (the position wall); (6.20) follows only from
``Hv = KT/(1 − z⁻¹) + B`` of §6.3.4. (6.11) cites "(6.10)" for the condition
it uses, which is (6.9). The intermediate form ``B sin²θ/(1 − cos²θ)`` in
(6.7) equals ``B`` identically. For velocity sampling the accurate factor
``½cot(θ/2)`` is *smaller* than the approximate ``1/θ`` (ratio
``(θ/2)cot(θ/2) ≤ 1``). Where a positive ``b`` is required, the ``1/T`` model
is therefore *more* conservative, not less as §6.3.6 and the legends of
fig. 6.5 state. For position sampling the opposite holds, as the thesis says.

Caveat on Appendix C: (C.5) scales the disk ``R1`` by the *signed* sum ``S1``.
This is what you get if ``[ms + b + Zh]⁻¹`` takes one common value at every
alias ``ω + nωs``. For Colgate's position case the weights
``1/(ω + nωs)²`` are positive, so convexity gives the region exactly. For
velocity sampling the weights change sign and ``Σ 1/|ω + nωs|`` diverges, so
(C.5) does not follow from the convexity argument for independent passive
values at the aliases. :mod:`teleop_drake.haptics.bounds` implements (6.13)
as the thesis states it; the exact loop (``ch6.velocity_bd_always_stable``)
needs ``b > 0`` for a light device.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_drake.claims import make_claim
from teleop_drake.haptic_stability import simulated_critical_device_damping
from teleop_drake.haptics import bounds as hb
from teleop_drake.haptics import critical as hc
from teleop_drake.haptics import printed_forms as pf
from teleop_drake.manipulator_models import OperatorConfig
from teleop_drake.montecarlo import read_records, run_monte_carlo
from teleop_drake.plotting import (
    axis_label,
    format_number,
    format_range,
    legend_outside,
    subplots,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main

_BD, _TU = "backward_difference", "tustin"


@dataclass
class Ch6Config:
    """Parameters of §6.3–§6.4 (SI units).

    Attributes
    ----------
    time_step : float
        Sampling period T (s), 0.005 in figs. 6.2–6.6.
    stiffness : float
        Wall stiffness K (N/m) of the bound claims (fig. 6.6 uses 1e4).
    damping : float
        Wall damping B (N·s/m) of the bound claims (figs. 6.2a, 6.3a, 6.5a: 20).
    device_masses : tuple of float
        Device masses (kg) of the released-device checks.
    monte_carlo_samples, monte_carlo_seed : int
        Random passive hands of the sufficiency check, and the master seed.
    bound_margin : float
        Device damping of the Monte Carlo check, as a multiple of KT/2 + B.
    random_hands : int
        Random hands of the position-vs-velocity comparison.
    worst_hand_iterations : int
        Nelder–Mead iterations per start of the worst-hand search.
    """

    time_step: float = 0.005
    stiffness: float = 1e4
    damping: float = 20.0
    device_masses: tuple = (0.1, 1.0)
    monte_carlo_samples: int = 1000
    monte_carlo_seed: int = 2011
    bound_margin: float = 1.01
    random_hands: int = 40
    worst_hand_iterations: int = 800


@dataclass
class PassiveOperatorSpec:
    """Monte Carlo study: random passive hands at one device damping (position/BD wall).

    Hands ``Zh = mh s + bh + kh/s`` with ``mh`` log-uniform in [1e-3, 2] kg, ``bh`` in
    [1e-3, 50] N·s/m and ``kh`` in [1, 1e6] N/m (lightly damped hands up to resonances far
    above the Nyquist frequency); the verdict is the spectral radius of the exact sampled loop.

    Attributes
    ----------
    b : float
        Device damping (N·s/m).
    device_mass, stiffness, damping, time_step : float
        kg, N/m, N·s/m, s.
    sampling, method : str
    """

    b: float = 45.45
    device_mass: float = 0.1
    stiffness: float = 1e4
    damping: float = 20.0
    time_step: float = 0.005
    sampling: str = "position"
    method: str = "backward_difference"

    def sample(self, rng):
        """A random passive hand (log-uniform ranges above)."""
        lo, hi = np.log10([1e-3, 1e-3, 1.0]), np.log10([2.0, 50.0, 1e6])
        mh, bh, kh = 10 ** rng.uniform(lo, hi)
        return {"mass": float(mh), "damping": float(bh), "stiffness": float(kh)}

    def evaluate(self, params):
        """Spectral radius of the exact ZOH closed loop with that hand."""
        op = OperatorConfig(
            params["mass"], params["damping"], params["stiffness"], True
        )
        rho = hc.closed_loop_spectral_radius(
            self.b,
            self.device_mass,
            self.stiffness,
            self.damping,
            self.time_step,
            self.sampling,
            self.method,
            op,
        )
        return {"spectral_radius": float(rho), "stable": bool(rho < 1)}


def run_analysis(cfg, quick=False):
    """Worst-case bounds, printed-form checks and figure surfaces."""
    K, B, T = cfg.stiffness, cfg.damping, cfg.time_step
    worst = {}
    for sampling in ("position", "velocity"):
        for method in (_BD, _TU):
            for model in ("accurate", "approximate"):
                worst[(sampling, method, model)] = hb.worst_case_device_damping(
                    K, B, T, sampling, method, model
                )
    n = 48 if quick else 128
    omega_t = np.pi * np.arange(1, n + 1) / n
    surfaces = {
        f: pf.figure_surfaces(
            f,
            omega_t=omega_t,
            swept_values=np.linspace(*pf.FIGURES[f].swept_range, 11 if quick else 26),
        )
        for f in pf.FIGURES
    }
    return {"worst": worst, "checks": pf.closed_form_checks(), "surfaces": surfaces}


def _released(td, sampling, method, cfg):
    """Largest released-device critical b over the device masses, and a per-mass text."""
    vals = {m: td["released"][(m, sampling, method)] for m in cfg.device_masses}
    text = ", ".join(f"m = {m:g} kg: {v:.4g}" for m, v in vals.items())
    return max(vals.values()), text


def analysis_claims(r, td, cfg):
    """The §6.3 bound claims: the analytic sup of each general condition, and the exact loop.

    The claim's value is the critical damping of the exact sampled loop with the released
    device (the time-domain evaluation of §9.2.3) where the thesis states a stability
    bound; the analytic supremum is in the note.
    """
    K, B, T = cfg.stiffness, cfg.damping, cfg.time_step
    w = r["worst"]
    checks = {c.equation: c for c in r["checks"]}
    out = []
    pb = w[("position", _BD, "accurate")]
    out.append(
        make_claim(
            "ch6.position_bd_bound",
            "eqs. (6.4)–(6.6)",
            K * T / 2 + B,
            pb.value,
            "N·s/m",
            1e-9 * (K * T / 2 + B),
            "sup over ω ∈ (0, π/T] of the general condition (6.4) with the BD wall, "
            f"K = {K:g} N/m, B = {B:g} N·s/m, T = {T:g} s ({pb.location}, ω = "
            f"{pb.omega:.4g} rad/s); thesis value is (6.6) KT/2 + B evaluated at "
            "these parameters. Tolerance: round-off (1e-9 relative). (6.5) follows "
            "from (6.4): max relative deviation "
            f"{checks['6.5'].max_relative_deviation:.1e}. The exact loop agrees: "
            "see ch6.released_device_critical_b, ch6.bound_sufficient_monte_carlo.",
        )
    )
    pt = w[("position", _TU, "accurate")]
    crit, text = _released(td, "position", _TU, cfg)
    out.append(
        make_claim(
            "ch6.position_tustin_bound",
            "eq. (6.7)",
            K * T / 2 - B,
            crit,
            "N·s/m",
            1e-6 * (K * T / 2 + B),
            "Critical b of the exact loop, released device, position-sampled Tustin "
            f"wall: {text} (inf: no b makes the loop asymptotically stable — the "
            "Tustin derivative (2/T)(1 − z⁻¹)/(1 + z⁻¹) has a pole at z = −1, the "
            "Nyquist frequency, which the closed loop keeps on the unit circle). "
            f"The analytic sup of (6.4) is {pt.value:.6g} = KT/2 − B "
            f"({pt.location}), so (6.7) follows from (6.4) (deviation "
            f"{checks['6.7'].max_relative_deviation:.1e}); the small-gain condition "
            "cannot see a marginal pole of H(z).",
        )
    )
    vb = w[("velocity", _BD, "accurate")]
    crit, text = _released(td, "velocity", _BD, cfg)
    out.append(
        make_claim(
            "ch6.velocity_bd_always_stable",
            "eqs. (6.13)–(6.15)",
            0.0,
            crit,
            "N·s/m",
            1e-9,
            "Critical b of the exact loop, released device, velocity-sampled BD "
            f"wall Hv = KT/(1 − z⁻¹) + B: {text}. The frequency-domain sup of "
            f"(6.13) is {vb.value:.3g} ({vb.location}, b(ω) = −B cos²(ωT/2)), as "
            "(6.15) says, but the exact loop needs b > 0 for a light device: (6.13) "
            "rests on app. C's convexity step, which fails for velocity sampling "
            "because the alias-sum terms 1/(ω + nωs) change sign.",
            relation="le",
        )
    )
    vt = w[("velocity", _TU, "accurate")]
    c17 = checks["6.17"]
    crit, text = _released(td, "velocity", _TU, cfg)
    out.append(
        make_claim(
            "ch6.velocity_tustin_bound",
            "eqs. (6.16)–(6.17)",
            K * T / 2 - B,
            crit,
            "N·s/m",
            1e-6 * (K * T / 2 + B),
            "Critical b of the exact loop, released device, velocity-sampled Tustin "
            f"wall: {text}; the sup of (6.13) is {vt.value:.6g} ({vt.location}): "
            "KT/2 − B. The printed frequency-dependent (6.17) does not follow (max "
            f"deviation {c17.max_deviation:.3g} N·s/m at ωT = "
            f"{c17.at_omega_t:.3g}): {c17.correction}. Tolerance 1e-6 relative: the "
            "eigenvalue bisection's precision.",
            correction="(6.17) as printed puts cos²(ωT/2) on KT/2 only; the bound uses the derived "
            "cos²(ωT/2)(KT/2 − B).",
        )
    )
    approx = [checks[e] for e in ("6.10", "6.12", "6.17", "6.22")]
    follows = sum(c.follows for c in approx)
    out.append(
        make_claim(
            "ch6.approximate_forms",
            "eqs. (6.10), (6.12), (6.17), (6.22)",
            4,
            follows,
            "forms",
            0,
            "How many of the four printed simplified forms follow from their general conditions "
            "(relative deviation ≤ 1e-9 on a 2048-point ωT grid, several (K, B, T)): "
            + "; ".join(
                f"({c.equation}) max deviation {c.max_deviation:.3g} N·s/m at ωT = "
                f"{c.at_omega_t:.3g} — {c.correction}"
                for c in approx
            )
            + ". The corrected forms agree to round-off.",
        )
    )
    return out


def run_time_domain(cfg, out_dir, quick=False, progress=print):
    """Critical damping of the exact loop (eigenvalues and Drake simulation), MC, worst hands."""
    K, B, T = cfg.stiffness, cfg.damping, cfg.time_step
    r = {"released": {}, "released_sim": {}}
    for m in cfg.device_masses:
        for sampling in ("position", "velocity"):
            for method in (_BD, _TU):
                r["released"][(m, sampling, method)] = hc.critical_device_damping(
                    m, K, B, T, sampling, method
                )
    progress("critical damping by Drake simulation (position/BD, velocity/Tustin)")
    for m in cfg.device_masses:
        for sampling, method in (("position", _BD), ("velocity", _TU)):
            r["released_sim"][(m, sampling, method)] = (
                simulated_critical_device_damping(m, K, B, T, sampling, method)
            )
    bound = K * T / 2 + B
    approx = hb.worst_case_device_damping(K, B, T, "position", _BD, "approximate").value
    b_mid = 0.5 * (approx + bound)
    progress(
        f"worst passive hand at b = {b_mid:.3g} N·s/m (between the approximate and exact bounds)"
    )
    it = min(80, cfg.worst_hand_iterations) if quick else cfg.worst_hand_iterations
    m0 = cfg.device_masses[0]
    worst_op, worst_rho = hc.worst_passive_operator(
        b_mid, m0, K, B, T, "position", _BD, maxiter=it
    )
    r.update(
        bound=bound,
        approx_bound=approx,
        b_mid=b_mid,
        worst_op=worst_op,
        worst_rho=worst_rho,
    )
    r["worst_op_critical"] = (
        hc.critical_device_damping(m0, K, B, T, "position", _BD, worst_op)
        if worst_op is not None
        else np.nan
    )
    progress(f"worst passive hand just below the bound (b = {0.99 * bound:.3g} N·s/m)")
    _, r["rho_below"] = hc.worst_passive_operator(
        0.99 * bound, m0, K, B, T, "position", _BD, maxiter=it
    )
    n = min(200, cfg.monte_carlo_samples) if quick else cfg.monte_carlo_samples
    progress(
        f"Monte Carlo: {n} random passive hands at b = {cfg.bound_margin:g} × bound"
    )
    spec = PassiveOperatorSpec(
        b=cfg.bound_margin * bound, device_mass=m0, stiffness=K, damping=B, time_step=T
    )
    out = Path(out_dir) / "monte_carlo_passive_hands.jsonl"
    summary = run_monte_carlo(
        spec,
        n,
        seed=cfg.monte_carlo_seed,
        out=out,
        workers=2,
        overwrite=True,
        quiet=True,
    )
    records = read_records(out)
    r["mc"] = {
        "n": n,
        "failed": summary.n_failed,
        "unstable": sum(
            not rec["result"]["stable"] for rec in records if "result" in rec
        ),
        "max_rho": max(
            rec["result"]["spectral_radius"] for rec in records if "result" in rec
        ),
        "file": out.name,
    }
    progress("position vs velocity sampling with random hands")
    rng = np.random.default_rng(cfg.monte_carlo_seed)
    pairs = []
    for _ in range(min(10, cfg.random_hands) if quick else cfg.random_hands):
        p = spec.sample(rng)
        op = OperatorConfig(p["mass"], p["damping"], p["stiffness"], True)
        for method in (_BD, _TU):
            pos = hc.critical_device_damping(
                m0, K, B, T, "position", method, op, check_interval=False
            )
            vel = hc.critical_device_damping(
                m0, K, B, T, "velocity", method, op, check_interval=False
            )
            pairs.append((method, pos, vel))
    r["pairs"] = pairs
    return r


def time_domain_claims(r, cfg):
    """The time-domain §6.3–§6.4 claims (evaluation the thesis leaves to §9.2.3)."""
    out = []
    rel = r["released"]
    sim = r["released_sim"]
    worst = max(rel[(m, "position", _BD)] for m in cfg.device_masses)
    agree = max(
        abs(sim[k] - rel[k]) / max(rel[k], 1e-12) for k in sim if np.isfinite(rel[k])
    )
    out.append(
        make_claim(
            "ch6.released_device_critical_b",
            "§6.3.1, eq. (6.6)",
            r["bound"],
            worst,
            "N·s/m",
            0.0,
            "Largest critical device damping of the released device (Zh = 0), position/BD, over "
            f"m ∈ {list(cfg.device_masses)} kg: "
            + ", ".join(
                f"m = {m:g}: {rel[(m, 'position', _BD)]:.4f}" for m in cfg.device_masses
            )
            + " N·s/m (eigenvalues of the exact ZOH loop); the Drake-simulation "
            f"bisection agrees to {agree:.1e} relative on the simulated cases. "
            "Colgate's bound KT/2 + B must be ≥ it (it covers every passive "
            "operator, the released device included).",
            relation="le",
        )
    )
    out.append(
        make_claim(
            "ch6.approximate_model_unreliable",
            "§6.3.2–§6.3.3, eq. (6.10)",
            1.0,
            r["worst_rho"],
            "",
            0.0,
            f"At b = {r['b_mid']:.3f} N·s/m the approximate (1/T) condition holds "
            f"(its bound is {r['approx_bound']:.3f}) but the exact loop with the "
            f"passive hand {r['worst_op']} has spectral radius {r['worst_rho']:.4f} "
            "> 1: the approximate model admits unstable designs.",
            relation="gt",
        )
    )
    mc = r["mc"]
    out.append(
        make_claim(
            "ch6.bound_sufficient_monte_carlo",
            "eq. (6.6)",
            0,
            mc["unstable"],
            "samples",
            0,
            f"Unstable samples among {mc['n']} random passive hands (log-uniform mh "
            "∈ [1e-3, 2] kg, bh ∈ [1e-3, 50] N·s/m, kh ∈ [1, 1e6] N/m) at b = "
            f"{cfg.bound_margin:g} × (KT/2 + B), m = {cfg.device_masses[0]:g} kg, "
            f"position/BD; largest spectral radius {mc['max_rho']:.6f} (file "
            f"{mc['file']}, seed {cfg.monte_carlo_seed}, 2 worker processes).",
        )
    )
    out.append(
        make_claim(
            "ch6.bound_tightness",
            "eq. (6.6)",
            1.0,
            r["worst_op_critical"] / r["bound"],
            "",
            0.05,
            f"Critical b with the worst hand found at b = {r['b_mid']:.3f} "
            f"({r['worst_op']}), over the bound KT/2 + B = {r['bound']:g}: the "
            "bound is tight if this is ≈ 1 (tolerance 5 %). Worst radius found at "
            f"0.99 × bound: {r['rho_below']:.5f} (a local, seeded search; a value < "
            "1 is evidence, not proof, that the bound is slightly conservative "
            "there).",
        )
    )
    rel_pairs = [(m, meth) for m in cfg.device_masses for meth in (_BD, _TU)]
    wins = sum(
        rel[(m, "velocity", meth)] <= rel[(m, "position", meth)]
        for m, meth in rel_pairs
    )
    wins += sum(vel <= pos for _, pos, vel in r["pairs"])
    total = len(rel_pairs) + len(r["pairs"])
    detail = "; ".join(
        f"m = {m:g} {meth}: position {rel[(m, 'position', meth)]:.4g}, velocity "
        f"{rel[(m, 'velocity', meth)]:.4g}"
        for m, meth in rel_pairs
    )
    bd_pairs = [(p, v) for meth, p, v in r["pairs"] if meth == _BD]
    out.append(
        make_claim(
            "ch6.velocity_less_conservative",
            "§6.4, §6.5",
            1.0,
            wins / total,
            "",
            0.0,
            "Fraction of cases where velocity sampling needs no more device damping "
            f"than position sampling (same wall method): released device — {detail} "
            "(N·s/m; inf: no b stabilises, the Tustin position wall has a pole at z "
            f"= −1); {len(r['pairs'])} random passive hands — velocity ≤ position "
            f"in {sum(v <= p for _, p, v in r['pairs'])} (BD: "
            f"{sum(v <= p for p, v in bd_pairs)} of {len(bd_pairs)}). The thesis's "
            "frequency-domain argument for velocity sampling rests on app. C's "
            "convexity step, which fails when the alias-sum terms change sign (see "
            "teleop_drake.haptics.bounds).",
            relation="ge",
        )
    )
    return out


_ROW_NAMES = {
    "accurate_worst_case": "accurate, frequency independent",
    "accurate": "accurate, frequency dependent",
    "approximate": "approximation",
    "backward_difference": "BD",
    "tustin": "Tustin",
}
_FIGURE_NAMES = {
    "6_02": "position sampling, BD",
    "6_03": "position sampling, Tustin",
    "6_05": "velocity sampling, Tustin",
    "6_06": "accurate relations",
}


def analysis_figures(r, writer, device_mass=0.1, n_curves=4):
    """Figs. 6.2, 6.3, 6.5, 6.6: minimum b vs ωT, one panel per surface of the thesis.

    The thesis draws each case as a surface over (ωT, K or B); here each
    surface is a panel (rows: the cases top to bottom as in the thesis; columns:
    its (a) and (b)) with ``n_curves`` values of the swept parameter as a
    dark-to-light line family (solid: the general condition; dotted: the
    printed form), and, on the first accurate row, the critical damping of the
    exact sampled loop with the released device of mass ``device_mass`` (kg)
    as dashed horizontal lines (frequency independent; not for the smallest
    swept value, to keep the eigenvalue searches to ``n_curves - 1`` per panel).
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    for fig_no, keys in (
        ("6_02", ("6.2a", "6.2b")),
        ("6_03", ("6.3a", "6.3b")),
        ("6_05", ("6.5a", "6.5b")),
        ("6_06", ("6.6a", "6.6b")),
    ):
        surfaces = [r["surfaces"][key] for key in keys]
        rows = surfaces[0].spec.curves
        fig, axs = subplots(
            len(rows), 2, aspect=0.3 * len(rows) + 0.1, sharex=True, squeeze=False
        )
        s0 = surfaces[0]
        picks = np.unique(
            np.linspace(0, s0.swept_values.size - 1, n_curves).astype(int)
        )
        shades = plt.cm.viridis(np.linspace(0.0, 0.8, picks.size))
        sym, unit = ("K", "N/m") if s0.spec.swept == "stiffness" else ("B", "N·s/m")
        for col, s in enumerate(surfaces):
            equations = s.spec.caption.split(": ")[-1].split(", ")
            exact_row = [model for _, _, model in s.spec.curves].index("accurate")
            for row, (label, method, _model) in enumerate(s.spec.curves):
                ax = axs[row, col]
                for shade, j in zip(shades, picks, strict=True):
                    ax.plot(s.omega_t, s.curves[label][:, j], color=shade, ls="-")
                    ax.plot(
                        s.omega_t, s.printed[label][:, j], color=shade, ls=":", lw=1.4
                    )
                    if row != exact_row or j == picks[0]:
                        continue
                    k, bw = (
                        (s.swept_values[j], s.spec.fixed)
                        if s.spec.swept == "stiffness"
                        else (s.spec.fixed, s.swept_values[j])
                    )
                    crit = hc.critical_device_damping(
                        device_mass,
                        k,
                        bw,
                        s.spec.time_step,
                        s.spec.sampling,
                        method,
                        check_interval=False,
                    )
                    if np.isfinite(crit):
                        ax.axhline(crit, color=shade, ls="--", lw=0.8)
                title = f"{equations[row]} {_ROW_NAMES[label]}"
                if row == 0:
                    title = f"({'ab'[col]}) {s.spec.caption.split(': ')[0]}\n{title}"
                ax.set_title(title, fontsize="medium")
                ax.grid(True)
                if col == 0:
                    ax.set_ylabel(axis_label("min. b", "N·s/m"))
            axs[-1, col].set_xlabel(axis_label("ωT", "rad"))
        swatches = [
            Line2D(
                [],
                [],
                color=shade,
                ls="-",
                label=f"{sym} = {format_number(s0.swept_values[j])} {unit}",
            )
            for shade, j in zip(shades, picks, strict=True)
        ]
        kinds = [
            Line2D([], [], color="0.3", ls="-", label="general condition"),
            Line2D([], [], color="0.3", ls=":", lw=1.4, label="printed form"),
            Line2D(
                [],
                [],
                color="0.3",
                ls="--",
                lw=0.8,
                label=f"exact sampled loop, released {device_mass:g} kg device",
            ),
        ]
        legend_outside(fig, handles=swatches + kinds, where="below", ncols=4)
        number = f"{fig_no[0]}.{int(fig_no[2:])}"
        writer.save(
            fig,
            f"fig{fig_no}_min_damping.png",
            f"Fig. {number}: minimum device damping b, {_FIGURE_NAMES[fig_no]}, "
            f"T = {s0.spec.time_step:g} s, against ωT = {format_range(s0.omega_t, 'rad')} "
            f"({s0.omega_t.size} points), for {sym} = "
            + ", ".join(format_number(s0.swept_values[j]) for j in picks)
            + f" {unit} ({picks.size} of the {s0.swept_values.size} computed); rows "
            "as the thesis's surfaces top to bottom. Solid: the general condition "
            "(corrected forms where the printed ones are wrong); dotted: the printed "
            "form; dashed: critical b of the exact sampled loop with the released "
            f"{device_mass:g} kg device (first accurate row, {sym} > 0).",
        )


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: analysis, claims and figures of chapter 6."""
    cfg = Ch6Config()
    progress("analytic bounds and printed forms (§6.3)")
    r = run_analysis(cfg, quick)
    writer = FigureWriter(Path(out_dir))
    progress("figures 6.2, 6.3, 6.5, 6.6")
    analysis_figures(r, writer)
    progress("time domain: critical damping of the exact sampled loop")
    td = run_time_domain(cfg, out_dir, quick, progress)
    results = {
        "worst_case": {
            "/".join(k): {"value": v.value, "omega": v.omega, "location": v.location}
            for k, v in r["worst"].items()
        },
        "closed_form_checks": [
            {
                "equation": c.equation,
                "follows": c.follows,
                "max_deviation": c.max_deviation,
            }
            for c in r["checks"]
        ],
    }
    results["time_domain"] = {
        "released_critical_b": {
            f"m={m:g}/{s}/{meth}": v for (m, s, meth), v in td["released"].items()
        },
        "released_critical_b_simulation": {
            f"m={m:g}/{s}/{meth}": v for (m, s, meth), v in td["released_sim"].items()
        },
        "worst_hand": str(td["worst_op"]),
        "worst_rho": td["worst_rho"],
        "monte_carlo": td["mc"],
        "position_vs_velocity_random_hands": [list(p) for p in td["pairs"]],
    }
    return ExperimentOutput(
        claims=analysis_claims(r, td, cfg) + time_domain_claims(td, cfg),
        figures=writer.figures,
        results=results,
    )


def main(argv=None):
    """Run ch6 alone: ``python experiments/ch6_haptic_rendering.py --out out/ch6``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch6", argv)


if __name__ == "__main__":
    main()
