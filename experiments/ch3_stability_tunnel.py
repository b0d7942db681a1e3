"""Chapter 3: Bounded-Impedance Absolute Stability of TOC and force–position laws (§3.7).

Regenerates figs. 3.7, 3.8 and 3.10–3.15 and checks the numbers of §3.7:

* TOC with acceleration is marginally absolutely stable: η = 1, S11 = S22 = 0.
* TOC without acceleration is potentially unstable (η < 1 on 0.01–1000 rad/s)
  but BIAS for damper–spring environments with Be above a bound (1.45 N·s/m).
* Force–position law: Ze = 10 + 0.7/s gives γe > 0 on 0–1000 rad/s; the box
  0 < Be < 10, 0 < Ke < K_max is BIAS up to K_max = 264 N/m, the route of
  (Be = 0, Ke = K_max) touching the stability tunnel near 330 rad/s.

Parameters (§3.7.1): Zm = 0.7 s, Zs = 0.5 s, Cm = 29.4 + 630/s,
Cs = 1300 + 25000/s. §3.7.2 prints Cm = "0.1 + 6s" and Cs = "1300 + 250s";
both are read as PD position controllers acting on velocity (6/s, 250/s), the
form of every other controller in the thesis; the claims record the readings.
"""

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from teleop_drake.claims import make_claim
from teleop_drake.plotting import (
    axis_label,
    figsize,
    format_number,
    format_range,
    legend_outside,
    series,
    subplots,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.twoport import (
    ImpedanceBox,
    TransferFunction,
    bias_parameter_bound,
    force_position,
    four_channel_network,
    impedance_route,
    llewellyn_eta,
    mass_damper_spring,
    max_stabilizing_stiffness,
    min_bias_damping,
    region_robust_stability_parameter,
    robust_stability_parameter,
    stability_circle,
    transparency_optimized,
)


@dataclass
class Ch3Config:
    """Parameters of §3.7 (SI units).

    Attributes
    ----------
    master_mass, slave_mass : float
        kg; Zm = 0.7 s, Zs = 0.5 s (§3.7.1).
    cm_kd, cm_kp, cs_kd, cs_kp : float
        Four-channel PD gains (N·s/m, N/m): Cm = 29.4 + 630/s, Cs = 1300 + 25000/s.
    fp_cm_kd, fp_cm_kp, fp_cs_kd, fp_cs_kp : float
        Force–position gains, Cm = 0.1 + 6/s, Cs = 1300 + 250/s (§3.7.2 as read).
    omega_min, omega_max : float
        Analysis band in rad/s (0.01–1000, figs. 3.10–3.11; 0–1000, figs. 3.13–3.15).
    fp_env_damping, fp_env_stiffness : float
        The single environment of fig. 3.14: Ze = 10 + 0.7/s.
    fp_damping_range : (float, float)
        Damping range of fig. 3.15 (N·s/m).
    """

    master_mass: float = 0.7
    slave_mass: float = 0.5
    cm_kd: float = 29.4
    cm_kp: float = 630.0
    cs_kd: float = 1300.0
    cs_kp: float = 25000.0
    fp_cm_kd: float = 0.1
    fp_cm_kp: float = 6.0
    fp_cs_kd: float = 1300.0
    fp_cs_kp: float = 250.0
    omega_min: float = 0.01
    omega_max: float = 1000.0
    fp_env_damping: float = 10.0
    fp_env_stiffness: float = 0.7
    fp_damping_range: tuple = (0.0, 10.0)


def _manipulators(cfg):
    T = TransferFunction
    return T.mass_damper(cfg.master_mass), T.mass_damper(cfg.slave_mass)


def toc_architectures(cfg):
    """TOC with and without acceleration (§3.7.1)."""
    zm, zs = _manipulators(cfg)
    cm = TransferFunction.pd(cfg.cm_kd, cfg.cm_kp)
    cs = TransferFunction.pd(cfg.cs_kd, cfg.cs_kp)
    return (
        transparency_optimized(zm, zs, cm, cs, acceleration=True),
        transparency_optimized(zm, zs, cm, cs, acceleration=False),
    )


def fp_architecture(cfg, cs_kp=None, cs_derivative=False):
    """Force–position law of §3.7.2; ``cs_derivative`` reads "250s" literally."""
    zm, zs = _manipulators(cfg)
    kp = cfg.fp_cs_kp if cs_kp is None else cs_kp
    cs = (
        TransferFunction([kp, cfg.fp_cs_kd])
        if cs_derivative
        else TransferFunction.pd(cfg.fp_cs_kd, kp)
    )
    return force_position(zm, zs, TransferFunction.pd(cfg.fp_cm_kd, cfg.fp_cm_kp), cs)


def _refined_grid(omega, centre, width):
    """The grid plus a dense patch around ``centre`` (rad/s) for tangency searches."""
    lo, hi = max(centre - width, omega[0]), min(centre + width, omega[-1])
    return np.union1d(omega, np.linspace(lo, hi, 2001))


def max_stiffness_refined(arch, omega, damping):
    """Largest BIAS stiffness on ``omega``, refined on a dense patch at the tangency."""
    bound = max_stabilizing_stiffness(four_channel_network(omega, arch), damping)
    if not np.isfinite(bound.value):
        return bound
    step = np.max(np.diff(omega))
    fine = _refined_grid(omega, bound.omega_critical, 5 * step)
    return max_stabilizing_stiffness(four_channel_network(fine, arch), damping)


def run(cfg, quick=False, progress=print):
    """Compute every number and curve of §3.7; returns a dict of arrays and scalars."""
    n_log = 400 if quick else 4001
    n_lin = 2000 if quick else 20000
    w_log = np.logspace(np.log10(cfg.omega_min), np.log10(cfg.omega_max), n_log)
    w_lin = np.linspace(cfg.omega_max / n_lin, cfg.omega_max, n_lin)
    r = {"config": asdict(cfg), "omega_log": w_log, "omega_lin": w_lin}

    progress("TOC with and without acceleration (§3.7.1)")
    toc_acc, toc_noacc = toc_architectures(cfg)
    tp_acc = four_channel_network(w_log, toc_acc)
    tp_noacc = four_channel_network(w_log, toc_noacc)
    r["toc_eta"] = llewellyn_eta(tp_acc)
    r["toc_s11_max"] = float(np.max(np.abs(tp_acc.s[:, 0, 0])))
    r["toc_s22_max"] = float(np.max(np.abs(tp_acc.s[:, 1, 1])))
    eta_n = llewellyn_eta(tp_noacc)
    r["toc_noacc_eta"] = eta_n
    # h22 = C51 C61 - C2 C3 = 0 exactly here, so η = cos φ with φ = arg(-h12 h21);
    # 1 - η = 2 sin²(φ/2) resolves the deficit where η rounds to 1.
    h = tp_noacc.h
    r["toc_noacc_h22_max"] = float(np.max(np.abs(h[:, 1, 1])))
    phi = np.angle(-h[:, 0, 1] * h[:, 1, 0])
    r["toc_noacc_eta_deficit"] = 2 * np.sin(phi / 2) ** 2
    circ = stability_circle(tp_noacc)
    r["toc_noacc_sign_de"] = circ.sign
    r["toc_noacc_circle_wmax"] = (complex(circ.centre[-1]), float(circ.radius[-1]))

    progress("minimum BIAS damping of TOC without acceleration (fig. 3.12)")
    damper_spring = min_bias_damping(tp_noacc)
    r["toc_noacc_min_damping"] = damper_spring.value
    r["toc_noacc_min_damping_omega"] = damper_spring.omega_critical
    any_mass = min_bias_damping(tp_noacc, mass=(0.0, np.inf))
    r["toc_noacc_min_damping_any_mass"] = any_mass.value
    thesis_b = 1.45
    mass_bound = bias_parameter_bound(
        tp_noacc,
        lambda m: ImpedanceBox((thesis_b, np.inf), (0.0, np.inf), (0.0, m)),
        grows=True,
        start=0.0,
        limit=1e4,
    )
    r["toc_noacc_max_mass_at_1p45"] = mass_bound.value

    progress("force–position law: single environment (fig. 3.14)")
    fp = fp_architecture(cfg)
    tp_fp_lin = four_channel_network(w_lin, fp)
    tp_fp_log = four_channel_network(w_log, fp)
    ze = mass_damper_spring(w_lin, 0.0, cfg.fp_env_damping, cfg.fp_env_stiffness)
    r["fp_gamma_single"] = robust_stability_parameter(tp_fp_lin, ze)
    ze_log = mass_damper_spring(w_log, 0.0, cfg.fp_env_damping, cfg.fp_env_stiffness)
    r["fp_gamma_single_log_min"] = float(
        robust_stability_parameter(tp_fp_log, ze_log).min()
    )
    r["fp_eta"] = llewellyn_eta(tp_fp_lin)

    progress("force–position law: largest stabilising stiffness (fig. 3.15)")
    kb = max_stiffness_refined(fp, w_lin, cfg.fp_damping_range)
    r["fp_max_stiffness"] = kb.value
    r["fp_tangent_frequency"] = kb.omega_critical
    r["fp_box_gamma"] = region_robust_stability_parameter(
        tp_fp_lin, ImpedanceBox(cfg.fp_damping_range, (0.0, kb.value))
    )
    # Alternative readings of the printed gains, for the claims' notes.
    r["fp_max_stiffness_cs_25000"] = max_stiffness_refined(
        fp_architecture(cfg, cs_kp=cfg.cs_kp), w_lin, cfg.fp_damping_range
    ).value
    alt = fp_architecture(cfg, cs_derivative=True)
    r["fp_max_stiffness_cs_derivative"] = max_stabilizing_stiffness(
        four_channel_network(w_lin, alt), cfg.fp_damping_range, limit=1e7
    ).value
    g330 = robust_stability_parameter(
        four_channel_network(np.array([kb.omega_critical, 330.0]), fp),
        mass_damper_spring(np.array([kb.omega_critical, 330.0]), 0.0, 0.0, kb.value),
    )
    r["fp_gamma_route_at_tangent_and_330"] = g330
    r["tp"] = {
        "toc_acc": tp_acc,
        "toc_noacc": tp_noacc,
        "fp_lin": tp_fp_lin,
        "fp_log": tp_fp_log,
    }
    return r


def claims(r, quick=False):
    """The §3.7 claims from ``run``'s result."""
    grid = "quick grid" if quick else "full grid"
    out = []
    eta = r["toc_eta"]
    worst = float(eta[np.argmax(np.abs(eta - 1))])
    out.append(
        make_claim(
            "ch3.toc_eta_unity",
            "§3.7.1, fig. 3.10(b)",
            1.0,
            worst,
            "",
            1e-9,
            f"η farthest from 1 over 0.01–1000 rad/s ({grid}); max|S11| = {r['toc_s11_max']:.1e}, "
            f"max|S22| = {r['toc_s22_max']:.1e}. Tolerance 1e-9: TOC cancels exactly, the "
            "residual is round-off of H entries of size ~1e4.",
        )
    )
    eta_n = r["toc_noacc_eta"]
    deficit = r["toc_noacc_eta_deficit"]
    out.append(
        make_claim(
            "ch3.toc_noacc_eta_min",
            "§3.7.1, fig. 3.11(b)",
            1.0,
            float(eta_n.min()),
            "",
            0.0,
            f"min η over 0.01–1000 rad/s (fig. 3.11(b) spans 0.99–1.002); η < 1 at every "
            f"frequency: 1 − η = 2 sin²(φ/2) > 0 with min {deficit.min():.2e} (at 0.01 rad/s, "
            "below double-precision resolution of η itself, hence the exact form; "
            f"h22 = 0 exactly, max|h22| = {r['toc_noacc_h22_max']:.0e}).",
            relation="lt",
        )
        if np.all(deficit > 0)
        else make_claim(
            "ch3.toc_noacc_eta_min",
            "§3.7.1, fig. 3.11(b)",
            1.0,
            float(eta_n.max()),
            "",
            0.0,
            "η reaches 1 at some frequency: the claim η < 1 ∀ω fails.",
            relation="lt",
        )
    )
    bmin = r["toc_noacc_min_damping"]
    out.append(
        make_claim(
            "ch3.toc_noacc_min_damping",
            "§3.7.1, fig. 3.12",
            1.45,
            bmin,
            "N·s/m",
            0.005,
            f"Exact smallest Be making every Ze = Be + Ke/s (Ke ≥ 0, Me = 0) BIAS on 0.01–1000 "
            f"rad/s: {bmin:.4f} N·s/m, bound set at ω = {r['toc_noacc_min_damping_omega']:.0f} "
            "rad/s (the smallest stability circle). Tolerance 0.005 = half a unit of the printed "
            "last digit. The thesis's 1.45 is sufficient but 2.4 % conservative (read off fig. "
            "3.12). 'Any mass' does not hold: with Me unbounded no finite damping is BIAS "
            f"(search gives {r['toc_noacc_min_damping_any_mass']}); at Be ≥ 1.45 the family stays "
            f"BIAS for Me ≤ {r['toc_noacc_max_mass_at_1p45']:.4g} kg (any Ke).",
        )
    )
    g = r["fp_gamma_single"]
    w = r["omega_lin"]
    band = w >= 1.0
    out.append(
        make_claim(
            "ch3.fp_gamma_positive",
            "§3.7.2, fig. 3.14",
            0.0,
            float(g[band].min()),
            "",
            0.0,
            "min γe for Ze = 10 + 0.7/s on 1–1000 rad/s (fig. 3.14's linear axis; "
            "0.37–0.38 as plotted). γe stays > 0 down to 0.01 rad/s (min "
            f"{r['fp_gamma_single_log_min']:.2e}: γe → 0+ as ω → 0 because Γe → 1 "
            "on the unit circle). Cs = 1300 + 250/s (printed '250s'); the sign of "
            "γe is the same for either reading.",
            relation="gt",
        )
    )
    k = r["fp_max_stiffness"]
    out.append(
        make_claim(
            "ch3.fp_max_stiffness",
            "§3.7.2, fig. 3.15",
            264.0,
            k,
            "N/m",
            1.0,
            f"Box 0 ≤ Be ≤ 10, 0 ≤ Ke ≤ K is BIAS on 0–1000 rad/s up to K = {k:.3f} "
            "N/m (region γe, bisection to 1e-10, refined grid at the tangency). "
            "Tolerance 1 N/m: the thesis prints an integer bound ('0 < Ke < 264'). "
            "Other readings: Cs = 1300 + 25000/s (§3.7.1's Cs) gives "
            f"{r['fp_max_stiffness_cs_25000']:.2f} N/m; Cs = 1300 + 250 s (literal) "
            f"gives {r['fp_max_stiffness_cs_derivative']} N/m. Cm's stiffness term "
            "does not enter (only Re Cm = 0.1 does), so '6s' vs 6/s is immaterial.",
            correction="§3.7.2 prints Cs = 1300 + 250s; read as 1300 + 250/s (a PD position "
            "controller, like every Cm/Cs in the thesis).",
        )
    )
    wt = r["fp_tangent_frequency"]
    g_t, g_330 = r["fp_gamma_route_at_tangent_and_330"]
    out.append(
        make_claim(
            "ch3.fp_tangent_frequency",
            "§3.7.2, fig. 3.15",
            330.0,
            wt,
            "rad/s",
            33.0,
            f"Frequency where the route Be = 0, Ke = K_max touches the tunnel (argmin of region "
            f"γe at the bound): {wt:.1f} rad/s. Tolerance 10 % for the thesis's '≈ 330'. The "
            f"minimum is shallow: point γe of that route is {g_t:.1e} at the tangency and "
            f"{g_330:.1e} at 330 rad/s, below what fig. 3.15(b)'s 0–0.05 axis resolves, which "
            "may explain the reading; the exact computation does not support 330.",
        )
    )
    return out


def _drawn_range(circles):
    """``"ω_min–ω_max rad/s"`` of the circles a :func:`plot_stability_circles` drew."""
    return format_range(circles.get_array(), "rad/s")


def figures(r, out_dir):
    """Write figs. 3.7, 3.8, 3.10–3.15 (PNG and PDF); returns ``[(path, caption), ...]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teleop_drake.twoport import plotting as tpl

    out_dir = Path(out_dir)
    cfg = Ch3Config(**r["config"])
    tps = r["tp"]
    writer = FigureWriter(out_dir)
    save = writer.save
    omega_label = axis_label("ω", "rad/s")

    every_log = max(1, tps["toc_noacc"].n_freq // 40)

    fig, ax = subplots(columns=1, aspect=1.0)
    tpl.smith_chart(ax)
    save(
        fig,
        "fig3_07_smith_circles.png",
        "Fig. 3.7: Smith circles of the Γe plane: constant damping Re Ze = 0, 0.25, 0.5, 1, 2 "
        "N·s/m and constant reactance Im Ze = ±0.25, ±0.5, ±1, ±2 N·s/m (b = 1 N·s/m).",
    )

    w = r["omega_lin"]
    fig = plt.figure(figsize=figsize(2, 0.42), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)  # room for the 3-D axes' ω label
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for i, k in enumerate((500.0, 10.0)):
        g = impedance_route(w, 0.0, 1.5, k)
        ax3.plot(g.real, g.imag, w, **series(i))
        tpl.plot_route(ax2, w, g, label=f"Ke = {k:g} N/m", **series(i))
    ax3.set_xlabel("Re(Γe)")
    ax3.set_ylabel("Im(Γe)")
    ax3.set_zlabel(omega_label)
    ax3.set_title("(a) impedance routes")
    ax2.set_title("(b) impedance circle (top view)")
    ax2.set_xlabel("Re(Γe)")
    ax2.set_ylabel("Im(Γe)")
    legend_outside(ax2, where="below", ncols=2)
    save(
        fig,
        "fig3_08_impedance_routes.png",
        f"Fig. 3.8: routes of Ze = 1.5 + Ke/s (Be = 1.5 N·s/m, Ke = 10 and 500 N/m) for "
        f"ω = {format_range(w, 'rad/s')}: (a) in (Γe, ω), (b) top view, the Be = 1.5 "
        "impedance circle.",
    )

    for key, name, fig_no, title, eta_lim in (
        ("toc_acc", "fig3_10_toc.png", "3.10", "TOC with acceleration", (0.0, 2.0)),
        (
            "toc_noacc",
            "fig3_11_toc_noacc.png",
            "3.11",
            "TOC without acceleration",
            (0.99, 1.002),
        ),
    ):
        fig, (a, b) = subplots(1, 2, aspect=0.42)
        sm = tpl.plot_stability_circles(a, tps[key], every=every_log)
        fig.colorbar(sm, ax=a, label=omega_label)
        a.set_title("(a) stability circles (top view)")
        tpl.plot_eta(b, tps[key], color="k")
        b.set_ylim(*eta_lim)
        b.set_title("(b) Llewellyn's η")
        save(
            fig,
            name,
            f"Fig. {fig_no}: {title}: (a) environment stability circles at "
            f"{len(sm.get_paths())} of the {tps[key].n_freq} grid frequencies, ω = "
            f"{_drawn_range(sm)} (colour), inside the unit passivity circle (black); (b) "
            f"Llewellyn's η over {format_range(tps[key].omega, 'rad/s')}, dashed η = 1.",
        )

    fig, ax = subplots(columns=1, aspect=1.1)
    tpl.smith_chart(ax, resistances=(0,), reactances=())
    c, rad = r["toc_noacc_circle_wmax"]
    t = np.linspace(0, 2 * np.pi, 400)
    w_max = tps["toc_noacc"].omega[-1]
    ax.plot(
        c.real + rad * np.cos(t),
        c.imag + rad * np.sin(t),
        color="k",
        ls="--",
        label=f"stability circle, ω = {format_number(w_max)} rad/s",
    )
    bmin = r["toc_noacc_min_damping"]
    for i, bd in enumerate((bmin, 2 * bmin, 5 * bmin)):
        tpl.plot_impedance_circle(
            ax, bd, half="lower", label=f"Be = {bd:.3g} N·s/m", **series(i)
        )
    legend_outside(ax, where="below", ncols=2)
    save(
        fig,
        "fig3_12_toc_noacc_bound.png",
        f"Fig. 3.12: TOC without acceleration: damper–spring environments Ze = Be + Ke/s "
        f"(lower half circles) with Be ≥ {bmin:.4f} N·s/m lie inside the smallest stability "
        f"circle, that of ω = {format_number(w_max)} rad/s, inside the unit passivity circle.",
    )

    tp_fp = tps["fp_lin"]
    every_lin = max(1, tp_fp.n_freq // 40)
    route = impedance_route(w, 0.0, cfg.fp_env_damping, cfg.fp_env_stiffness)
    ze_label = f"Ze = {cfg.fp_env_damping:g} + {cfg.fp_env_stiffness:g}/s"
    fig = plt.figure(figsize=figsize(2, 0.5), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    a = fig.add_subplot(1, 2, 1)
    sm = tpl.plot_stability_circles(a, tp_fp, every=every_lin)
    fig.colorbar(sm, ax=a, label=omega_label)
    tpl.plot_impedance_circle(
        a,
        cfg.fp_env_damping,
        half="lower",
        color="k",
        ls=":",
        label=f"Be = {cfg.fp_env_damping:g} N·s/m impedance circle",
    )
    tpl.plot_route(a, w, route, color=series(1)["color"], lw=2.0, label=ze_label)
    legend_outside(a, where="below")
    a.set_title("(a) 2-D (top) view")
    b3 = fig.add_subplot(1, 2, 2, projection="3d")
    tunnel = tpl.plot_stability_tunnel(
        b3, tp_fp, every=every_lin, routes=[(route, ze_label)]
    )
    b3.set_title("(b) 3-D view")
    save(
        fig,
        "fig3_13_fp_tunnel.png",
        f"Fig. 3.13: force–position law without acceleration: (a) environment stability "
        f"circles at {len(sm.get_paths())} of the {tp_fp.n_freq} grid frequencies, ω = "
        f"{_drawn_range(sm)} (colour), and the route of {ze_label} (N·s/m, N/m) on its "
        f"impedance circle; (b) the stability tunnel (circles at ω = "
        f"{format_range(tunnel.omega, 'rad/s')}) and the same route in (Γe, ω).",
    )

    fig, ax = subplots(columns=1, aspect=0.7)
    tpl.plot_gamma(ax, w, r["fp_gamma_single"], color=series(0)["color"])
    ax.set_title(f"{ze_label}: γe(ω) > 0 means stability")
    ax.grid(True)
    save(
        fig,
        "fig3_14_fp_gamma.png",
        f"Fig. 3.14: robust stability parameter γe(ω) of the force–position law for "
        f"{ze_label}, ω = {format_range(w, 'rad/s')} (linear axis).",
    )

    k = r["fp_max_stiffness"]
    lo, hi = cfg.fp_damping_range
    fig = plt.figure(figsize=figsize(2, 0.55), layout="constrained")
    fig.get_layout_engine().set(wspace=0.12)
    gs = fig.add_gridspec(2, 2)
    a3 = fig.add_subplot(gs[:, 0], projection="3d")
    routes = [
        (impedance_route(w, 0.0, bd, k), f"Be = {bd:g} N·s/m, Ke = {k:.1f} N/m")
        for bd in (lo, hi)
    ]
    tunnel = tpl.plot_stability_tunnel(a3, tp_fp, every=every_lin, routes=routes)
    a3.set_title("(a) tunnel and routes")
    top = fig.add_subplot(gs[0, 1])
    tpl.plot_eta(top, tp_fp, color="k")
    top.set_xscale("linear")
    top.set_xlabel("")
    top.set_ylim(0.92, 1.02)
    top.set_title("(b) top: Llewellyn's η; bottom: region γe")
    bot = fig.add_subplot(gs[1, 1], sharex=top)
    tpl.plot_gamma(bot, w, r["fp_box_gamma"], color=series(0)["color"])
    wt = r["fp_tangent_frequency"]
    bot.axvline(wt, color="k", ls=":", lw=0.8)
    bot.annotate(
        f"min at ω = {wt:.0f} rad/s",
        (wt, 0.0),
        xytext=(6, 30),
        textcoords="offset points",
        fontsize="small",
        arrowprops={"arrowstyle": "-", "linewidth": 0.5},
    )
    save(
        fig,
        "fig3_15_fp_box.png",
        f"Fig. 3.15: force–position law, box 0 ≤ Be ≤ {hi:g} N·s/m, 0 ≤ Ke ≤ {k:.1f} N/m: "
        f"(a) stability tunnel (circles at ω = {format_range(tunnel.omega, 'rad/s')}) and the "
        f"routes of the corners Be = {lo:g}, {hi:g} with Ke = {k:.1f}; (b) Llewellyn's η "
        f"(top) and the region γe of the box (bottom) over ω = {format_range(w, 'rad/s')}, "
        f"minimum at ω = {wt:.0f} rad/s.",
    )
    return writer.figures


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: run, check the claims, draw the figures."""
    r = run(Ch3Config(), quick=quick, progress=progress)
    progress("figures")
    figs = figures(r, out_dir)
    results = {k: v for k, v in r.items() if k != "tp"}
    return ExperimentOutput(claims=claims(r, quick), figures=figs, results=results)


def main(argv=None):
    """Run ch3 alone: ``python experiments/ch3_stability_tunnel.py --out out/ch3``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch3", argv)


if __name__ == "__main__":
    main()
