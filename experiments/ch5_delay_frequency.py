"""Chapter 5, frequency domain: the delay-robust TOC under time delay (§5.3–§5.6).

Regenerates figs. 5.2–5.5 and checks the numbers of §5.5–§5.6:

* eq. (5.17): the delay-robust TOC (5.9) + (5.14) rotates the environment
  reflection coefficient, ``Γin = Γe e^{-2jωTd}`` (computed from the network);
* eq. (5.19): ``Zin = (Ze + λD)/(Ze λD + 1)``, ``λD = (1 - e^{-2jωTd})/(1 + e^{-2jωTd})``
  ``= j tan(ωTd)``; ``Zin,min = λD``, ``Zin,max = 1/λD`` (5.20), fig. 5.2;
* eqs. (5.21)–(5.22): ``λD ≈ jωTd``, a free-motion mass ``Td`` and a
  rigid-contact stiffness ``1/Td``;
* fig. 5.3: the thesis's statement that removing the derivative terms (5.23)
  changes only Zin,min and only for small delays (it holds below ~1.6 rad/s);
* fig. 5.4: its environment stability region at Td = 1 s (circles up to
  ω = 10⁴ rad/s) is smaller than the unit disk (largest origin disk r ≈ 0.197);
* fig. 5.5, eqs. (5.26)–(5.29): the Anderson–Spong wave-variable benchmark;
  the proposed controller has a lower Zin,min and a higher Z-width.

Parameters: Twin-Pantograph Zm = 0.28 s + 0.27, Zs = 0.29 s + 0.38 (5.24),
Cm = 3.65 + 28.1/s, Cs = 3.72 + 29.3/s (5.25); b = 1 N·s/m. Benchmark gains
(§5.6): Bs1 = 3.75 N·s/m, Ks = 29 N/m, Bm = Bs2 = 0.37 N·s/m, n = 1, α = 0.

Closed forms derived here (tested against the numerics):

* non-ideal controller (5.23), ω → 0:
  ``Zin,min ≈ jω (Td + bm/(2 km) + bs/(2 ks))`` with ``bm, bs`` the
  manipulator dampings and ``km, ks`` the PD stiffnesses: removing the
  derivatives adds a mass of 0.0113 kg, 11 × Td at Td = 0.001 s;
* benchmark, ω → 0: ``Zin,min → Bm + Bs2`` (a damper, any delay) and
  ``Z-width ≈ 1/(jω (Td + 1/Ks))`` (a spring ``1/(Td + 1/Ks)``);
* non-ideal controller, region: star-shaped about the origin; its largest
  origin disk and its radius along each ray come from the circles
  (:mod:`teleop_drake.twoport.region`).
"""

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from teleop_drake.claims import make_claim
from teleop_drake.plotting import (
    axis_label,
    format_range,
    legend_outside,
    series,
    subplots,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.twoport import (
    TransferFunction,
    delay_robust_toc,
    delay_robust_toc_nonideal,
    four_channel_network,
    impedance_from_reflection,
    input_impedance,
    input_reflection,
    stability_circle,
    stability_mu,
    z_width,
    zin_max,
    zin_min,
)
from teleop_drake.twoport.region import (
    origin_disk_radius,
    refine_grid_minimum,
    region_grid,
    stability_region,
)
from teleop_drake.twoport.wave_variable import (
    delay_robust_input_impedance,
    performance_delay_factor,
    wave_variable_input_impedance,
    wave_variable_network,
)

EPS = np.finfo(float).eps


@dataclass
class Ch5FrequencyConfig:
    """Parameters of §5.5–§5.6 (SI units).

    Attributes
    ----------
    master_mass, master_damping : float
        Zm = 0.28 s + 0.27 (kg, N·s/m), eq. (5.24).
    slave_mass, slave_damping : float
        Zs = 0.29 s + 0.38 (kg, N·s/m), eq. (5.24).
    cm_kd, cm_kp, cs_kd, cs_kp : float
        Local PD controllers Cm = 3.65 + 28.1/s, Cs = 3.72 + 29.3/s
        (N·s/m, N/m), eq. (5.25).
    wave_impedance : float
        b in N·s/m (§5.5: b = 1).
    delays : tuple of float
        One-way delays Td in s of figs. 5.2, 5.3, 5.5.
    omega_min, omega_max : float
        Band of figs. 5.2–5.5 in rad/s (0.01 < ω < 1000).
    region_delay : float
        Td of fig. 5.4 (s).
    region_omega_min : float
        Lowest frequency of the fig. 5.4 circles (rad/s).
    region_omega_max : float
        Highest frequency of the fig. 5.4 circles (§5.5.1: 10 000 rad/s).
    region_convergence_omega : tuple of float
        Upper frequencies of the convergence check (rad/s).
    region_points_per_period : int
        Frequencies per period π/Td of e^{-2jωTd} on the linear part of the
        grid of the inscribed radius; every period's minimum is then refined,
        so 8, 16 and 64 agree to 1e-10.
    region_figure_points_per_period : int
        The same for the drawn region (its boundary moves by < 1e-3 between
        16 and 64 points per period).
    wv_master_damping, wv_slave_damping : float
        Benchmark Bm, Bs2 = 0.37 N·s/m (§5.6).
    wv_coordinating_damping, wv_coordinating_stiffness : float
        Benchmark Bs1 = 3.75 N·s/m, Ks = 29 N/m (§5.6).
    wv_alpha : float
        Slave force-feedback gain α; §5.6 gives no value (see the claims).
    visible_ratio : float
        Magnitude ratio treated as a visible difference between the
        8-decade Bode plots of figs. 5.2, 5.3 and 5.5 (a factor 2 is 4 % of
        the axis height).
    seed : int
        Seed of the random environments and frequencies.
    """

    master_mass: float = 0.28
    master_damping: float = 0.27
    slave_mass: float = 0.29
    slave_damping: float = 0.38
    cm_kd: float = 3.65
    cm_kp: float = 28.1
    cs_kd: float = 3.72
    cs_kp: float = 29.3
    wave_impedance: float = 1.0
    delays: tuple = (0.001, 0.1, 1.0)
    omega_min: float = 0.01
    omega_max: float = 1000.0
    region_delay: float = 1.0
    region_omega_min: float = 1e-3
    region_omega_max: float = 1e4
    region_convergence_omega: tuple = (1e3, 1e4, 1e5)
    region_points_per_period: int = 16
    region_figure_points_per_period: int = 16
    wv_master_damping: float = 0.37
    wv_slave_damping: float = 0.37
    wv_coordinating_damping: float = 3.75
    wv_coordinating_stiffness: float = 29.0
    wv_alpha: float = 0.0
    visible_ratio: float = 2.0
    seed: int = 20111


def _blocks(cfg):
    T = TransferFunction
    return (
        T.mass_damper(cfg.master_mass, cfg.master_damping),
        T.mass_damper(cfg.slave_mass, cfg.slave_damping),
        T.pd(cfg.cm_kd, cfg.cm_kp),
        T.pd(cfg.cs_kd, cfg.cs_kp),
    )


def ideal_network(cfg, omega, delay):
    """Delay-robust TOC (5.9) + (5.14) on the Twin-Pantograph."""
    return four_channel_network(
        omega, delay_robust_toc(*_blocks(cfg), delay=delay), cfg.wave_impedance
    )


def nonideal_network(cfg, omega, delay):
    """Delay-robust TOC without derivative terms (5.23)."""
    return four_channel_network(
        omega, delay_robust_toc_nonideal(*_blocks(cfg), delay=delay), cfg.wave_impedance
    )


def benchmark_parameters(cfg):
    """Keyword arguments of the wave-variable functions for the §5.6 benchmark."""
    return {
        "master_mass": cfg.master_mass,
        "master_damping": cfg.wv_master_damping,
        "slave_mass": cfg.slave_mass,
        "slave_damping": cfg.wv_slave_damping,
        "coordinating_damping": cfg.wv_coordinating_damping,
        "coordinating_stiffness": cfg.wv_coordinating_stiffness,
        "alpha": cfg.wv_alpha,
        "wave_impedance": cfg.wave_impedance,
    }


def benchmark_network(cfg, omega, delay):
    """Anderson–Spong wave-variable teleoperator (5.26) as a two-port."""
    return wave_variable_network(omega, delay=delay, **benchmark_parameters(cfg))


def nonideal_free_motion_mass(cfg, delay):
    """Closed-form ω → 0 mass of Zin,min for (5.23) (module docstring), kg."""
    return (
        delay
        + cfg.master_damping / (2 * cfg.cm_kp)
        + cfg.slave_damping / (2 * cfg.cs_kp)
    )


def benchmark_contact_stiffness(cfg, delay):
    """Closed-form ω → 0 stiffness of the benchmark's Z-width, ``1/(Td + 1/Ks)`` (N/m)."""
    return 1.0 / (delay + 1.0 / cfg.wv_coordinating_stiffness)


def pade_relative_error(x):
    """``|jx - λD| / |λD|`` at ``x = ωTd`` (rad): error of the approximation (5.21)."""
    return np.abs(np.tan(x) - x) / np.abs(np.tan(x))


def inscribed_radius(cfg, omega_max, points_per_period, delay=None, iterations=40):
    """Largest origin-centred disk inside the (5.23) stability region on (0, omega_max].

    Every local minimum of the per-ω disk radius on the grid (about one per
    period π/Td) is refined (:func:`~teleop_drake.twoport.region.refine_grid_minimum`):
    the period minima differ by ~1e-7 near ``omega_max`` while a coarse grid
    misses each by ~1e-4, so refining only the grid's smallest minimum can
    pick the wrong period.

    Returns
    -------
    (radius, omega_at_min, grid_radius, n_freq)
    """
    td = cfg.region_delay if delay is None else delay
    w = region_grid(cfg.region_omega_min, omega_max, td, points_per_period)
    arch = delay_robust_toc_nonideal(*_blocks(cfg), delay=td)

    def f(x):
        out = np.empty(x.size)
        for i in range(0, x.size, 200_000):
            out[i : i + 200_000] = origin_disk_radius(
                stability_circle(
                    four_channel_network(x[i : i + 200_000], arch, cfg.wave_impedance)
                )
            )
        return out

    d = f(w)
    radius, omega = refine_grid_minimum(f, w, d, iterations)
    return radius, omega, float(d[int(np.argmin(d))]), w.size


def _log_ratio(a, b):
    return np.log10(np.abs(a) / np.abs(b))


def _agreement_limit(omega, ok):
    """Largest ω such that ``ok`` holds on the whole grid up to it (omega[0] if never)."""
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return float(omega[-1])
    return float(omega[max(bad[0] - 1, 0)])


def run(cfg, quick=False, progress=print):
    """Compute every number and curve of §5.5–§5.6."""
    rng = np.random.default_rng(cfg.seed)
    n = 801 if quick else 4001
    w = np.logspace(np.log10(cfg.omega_min), np.log10(cfg.omega_max), n)
    b = cfg.wave_impedance
    r = {"config": asdict(cfg), "omega": w}

    progress("delay-robust TOC: Γin = Γe e^{-2jωTd} (5.17), Zin (5.19), figs. 5.2–5.3")
    n_rand, n_env = (200, 8) if quick else (2000, 16)
    rot_err, rot_scaled, zin_err, zin_scaled, q_min = 0.0, 0.0, 0.0, 0.0, np.inf
    curves = {"ideal": {}, "nonideal": {}, "benchmark": {}}
    closed_err = 0.0
    for td in cfg.delays:
        wr = 10 ** rng.uniform(np.log10(cfg.omega_min), np.log10(cfg.omega_max), n_rand)
        tp = ideal_network(cfg, wr, td)
        g_e = np.sqrt(rng.uniform(0, 1, (n_rand, n_env))) * np.exp(
            2j * np.pi * rng.uniform(0, 1, (n_rand, n_env))
        )
        q = np.abs(1 + np.exp(-2j * wr * td))  # |1 + e^{-2jωTd}|: H's denominator
        err = np.abs(input_reflection(tp, g_e) - g_e * np.exp(-2j * wr * td)[:, None])
        rot_err = max(rot_err, float(err.max()))
        rot_scaled = max(rot_scaled, float((err.max(axis=1) * q).max()))
        z_e = impedance_from_reflection(g_e, b)
        expected = delay_robust_input_impedance(wr, z_e, td, b)
        rel = np.abs(input_impedance(tp, z_e) - expected) / np.abs(expected)
        zin_err = max(zin_err, float(rel.max()))
        zin_scaled = max(zin_scaled, float((rel.max(axis=1) * q).max()))
        q_min = min(q_min, float(q.min()))

        tp = ideal_network(cfg, w, td)
        lam = b * performance_delay_factor(w, td)
        zmin, zw = zin_min(tp), z_width(tp)
        # relative errors grow as eps/|1 ± e^{-2jωTd}| (H's denominator; h22 = λD → 0)
        cond = np.minimum(
            np.abs(1 + np.exp(-2j * w * td)), np.abs(1 - np.exp(-2j * w * td))
        )
        closed_err = max(
            closed_err,
            float(np.max(np.abs(zmin - lam) / np.abs(lam) * cond)),
            float(
                np.max(np.abs(zin_max(tp) - b * b / lam) * np.abs(lam) / b**2 * cond)
            ),
            float(
                np.max(
                    np.abs(zw - (b * b / lam - lam)) / np.abs(b * b / lam - lam) * cond
                )
            ),
        )
        curves["ideal"][td] = {"zin_min": zmin, "z_width": zw}
        tpn = nonideal_network(cfg, w, td)
        curves["nonideal"][td] = {"zin_min": zin_min(tpn), "z_width": z_width(tpn)}
        tpb = benchmark_network(cfg, w, td)
        curves["benchmark"][td] = {"zin_min": zin_min(tpb), "z_width": z_width(tpb)}
    r.update(
        rotation_err=rot_err,
        rotation_err_scaled=rot_scaled,
        zin_err=zin_err,
        zin_err_scaled=zin_scaled,
        min_den=q_min,
        closed_form_err=closed_err,
        curves=curves,
    )

    # rotation angle of fig. 5.1 at one (ω, Td) where 2ωTd and 2πωTd differ modulo 2π
    w_rot, td_rot = 0.5, 0.1
    tp = ideal_network(cfg, [w_rot], td_rot)
    g_e = 0.5 * np.exp(2j * np.pi * np.arange(8) / 8)[None, :]
    r["rotation_angle"] = float(-np.angle(np.mean(input_reflection(tp, g_e) / g_e)))
    r["rotation_angle_at"] = (w_rot, td_rot)

    progress("Padé approximation (5.21)–(5.22)")
    td_p = 0.1
    w_low = np.array([cfg.omega_min])
    tp = ideal_network(cfg, w_low, td_p)
    r["perceived_mass"] = float(zin_min(tp)[0].imag / w_low[0])
    r["perceived_stiffness"] = float(-zin_max(tp)[0].imag * w_low[0])
    r["perceived_mass_exact"] = float(np.tan(w_low[0] * td_p) / w_low[0])
    r["pade_error_at_1"] = float(pade_relative_error(1.0))
    r["pade_ratio_at_1"] = float(np.tan(1.0))
    r["pade_squared_error_at_1"] = float(
        abs(np.tan(1.0) - 1 / (1 - 0.25)) / np.tan(1.0)
    )
    r["pade_limit_10pct"] = float(
        brentq(lambda x: pade_relative_error(x) - 0.1, 1e-3, 1.4)
    )
    r["pade_limit_20pct"] = float(
        brentq(lambda x: pade_relative_error(x) - 0.2, 1e-3, 1.4)
    )
    r["pade_phase_error_single_at_1"] = float(abs(2 * np.arctan(0.5) - 1.0))

    progress("non-ideal controller (5.23) vs ideal (fig. 5.3)")
    vis = np.log10(cfg.visible_ratio)
    td0 = min(cfg.delays)
    r["nonideal_mass"] = {}
    r["nonideal_mass_closed"] = {}
    ok = np.ones(w.size, dtype=bool)
    for td in cfg.delays:
        ci, cn = curves["ideal"][td], curves["nonideal"][td]
        r["nonideal_mass"][td] = float(cn["zin_min"][0].imag / w[0])
        r["nonideal_mass_closed"][td] = nonideal_free_motion_mass(cfg, td)
        ok &= np.abs(_log_ratio(cn["z_width"], ci["z_width"])) < vis
        if td != min(cfg.delays):
            ok &= np.abs(_log_ratio(cn["zin_min"], ci["zin_min"])) < vis
    r["nonideal_small_delay_ratio"] = float(
        abs(curves["nonideal"][td0]["zin_min"][0])
        / abs(curves["ideal"][td0]["zin_min"][0])
    )
    r["nonideal_other_ratios"] = {
        td: float(
            abs(curves["nonideal"][td]["zin_min"][0])
            / abs(curves["ideal"][td]["zin_min"][0])
        )
        for td in cfg.delays
        if td != td0
    }
    r["nonideal_small_delay_visible_fraction"] = float(
        np.mean(
            np.abs(
                _log_ratio(
                    curves["nonideal"][td0]["zin_min"], curves["ideal"][td0]["zin_min"]
                )
            )
            >= vis
        )
    )
    hi = w >= 10.0
    r["nonideal_high_zwidth_ratio"] = float(
        max(
            np.max(
                np.abs(curves["nonideal"][td]["z_width"][hi])
                / np.abs(curves["ideal"][td]["z_width"][hi])
            )
            for td in cfg.delays
        )
    )
    r["nonideal_high_mass"] = float(curves["nonideal"][td0]["zin_min"][-1].imag / w[-1])
    r["nonideal_min_re_zin_min"] = {
        td: float(curves["nonideal"][td]["zin_min"].real.min()) for td in cfg.delays
    }
    r["nonideal_agreement_limit"] = _agreement_limit(w, ok)
    r["nonideal_agreement_fraction"] = float(np.mean(ok))

    progress("stability region of (5.23) at Td = 1 s (fig. 5.4)")
    ppp = 8 if quick else cfg.region_points_per_period
    conv = {}
    for wmax in cfg.region_convergence_omega:
        if quick and wmax > cfg.region_omega_max:
            continue  # the 10⁵ rad/s check costs ~1 s even on a coarse grid
        conv[wmax] = inscribed_radius(cfg, wmax, ppp)
    r["region_convergence"] = {k: v[0] for k, v in conv.items()}
    main = conv.get(cfg.region_omega_max) or inscribed_radius(
        cfg, cfg.region_omega_max, ppp
    )
    rad, w_at, rad_grid, n_w = main
    r.update(
        region_radius=rad,
        region_radius_omega=w_at,
        region_radius_grid=rad_grid,
        region_n_freq=n_w,
    )
    wg = region_grid(
        cfg.region_omega_min,
        cfg.region_omega_max,
        cfg.region_delay,
        8 if quick else cfg.region_figure_points_per_period,
    )
    circ = stability_circle(nonideal_network(cfg, wg, cfg.region_delay))
    dist = origin_disk_radius(circ)
    x = np.linspace(-1.0, 1.0, 101 if quick else 201)
    pts = (x[None, :] + 1j * x[:, None]).ravel()
    pts = pts[np.abs(pts) <= 1.0]
    theta, t_max, binding, stable = stability_region(
        circ, dist, 360 if quick else 1080, pts
    )
    r["region"] = {
        "theta": theta,
        "t_max": t_max,
        "points": pts,
        "stable": stable,
        "binding_omega": wg[binding],
    }
    r["region_binding"] = np.unique(binding)
    r["region_ray_min"] = float(t_max.min())
    r["region_ray_max"] = float(t_max.max())
    boundary = t_max * np.exp(1j * theta)
    r["region_extent"] = {
        "re": (float(boundary.real.min()), float(boundary.real.max())),
        "im": (float(boundary.imag.min()), float(boundary.imag.max())),
    }
    r["region_area_fraction"] = float(
        0.5 * np.sum(t_max**2) * (2 * np.pi / theta.size) / np.pi
    )
    ang = np.mod(np.angle(pts), 2 * np.pi)
    k = np.round(ang / (2 * np.pi / theta.size)).astype(int) % theta.size
    margin = np.abs(np.abs(pts) - t_max[k]) > 2 * (x[1] - x[0])
    in_rays = np.abs(pts) < t_max[k]
    r["region_star_mismatch"] = int(np.sum((stable != in_rays) & margin))
    r["region_circles"] = {
        "omega": wg,
        "centre": circ.centre,
        "radius": circ.radius,
        "sign": circ.sign,
        "distance": dist,
    }

    progress("Anderson–Spong benchmark (5.26)–(5.29) (fig. 5.5)")
    kw = benchmark_parameters(cfg)
    tp0 = benchmark_network(cfg, w, 0.0)
    s = 1j * w
    zmaster = cfg.master_mass * s + cfg.wv_master_damping
    zslave = cfg.slave_mass * s + cfg.wv_slave_damping
    coord = cfg.wv_coordinating_damping + cfg.wv_coordinating_stiffness / s
    min529 = zmaster + zslave * coord / (zslave + coord)
    max529 = zmaster + coord
    r["benchmark_529_err"] = float(
        max(
            np.max(np.abs(zin_min(tp0) - min529) / np.abs(min529)),
            np.max(np.abs(zin_max(tp0) - max529) / np.abs(max529)),
        )
    )
    # (5.28) read with || binding tighter than +: Z1 = Ms s + Bs2 + (1 + α)Ze || C, so
    # Ze = ∞ at Td = 0 would give Zin,max = Mm s + Bm + Ms s + Bs2 + Bs1 + Ks/s.
    literal_max = zmaster + zslave + coord
    r["benchmark_literal_max_ratio"] = float(np.max(np.abs(literal_max / max529)))
    wz_err, sv_max, mu_min = 0.0, 0.0, np.inf
    for td in (0.0,) + tuple(cfg.delays):
        wr = 10 ** rng.uniform(np.log10(cfg.omega_min), np.log10(cfg.omega_max), n_rand)
        tp = benchmark_network(cfg, wr, td)
        g_e = np.sqrt(rng.uniform(0, 1, (n_rand, n_env))) * np.exp(
            2j * np.pi * rng.uniform(0, 1, (n_rand, n_env))
        )
        z_e = impedance_from_reflection(g_e, b)
        z_e[:, 0], z_e[:, 1] = 0.0, np.inf
        expected = wave_variable_input_impedance(wr, z_e, delay=td, **kw)
        wz_err = max(
            wz_err,
            float(
                np.max(np.abs(input_impedance(tp, z_e) - expected) / np.abs(expected))
            ),
        )
        tpw = benchmark_network(cfg, w, td)
        sv_max = max(sv_max, float(np.linalg.svd(tpw.s, compute_uv=False)[:, 0].max()))
        mu_min = min(mu_min, float(stability_mu(tpw).min()))
    r.update(benchmark_zin_err=wz_err, benchmark_s_norm=sv_max, benchmark_mu_min=mu_min)
    r["benchmark_low_zin_min"] = {
        td: float(curves["benchmark"][td]["zin_min"][0].real) for td in cfg.delays
    }
    r["benchmark_low_stiffness"] = {
        td: float(-curves["benchmark"][td]["z_width"][0].imag * w[0])
        for td in cfg.delays
    }
    r["benchmark_low_stiffness_closed"] = {
        td: benchmark_contact_stiffness(cfg, td) for td in cfg.delays
    }
    alt = {**kw, "alpha": 0.5}
    a_err = 0.0
    for td in cfg.delays:
        tp_a = wave_variable_network(w, delay=td, **alt)
        ref = curves["benchmark"][td]
        a_err = max(
            a_err,
            float(
                np.max(np.abs(zin_min(tp_a) - ref["zin_min"]) / np.abs(ref["zin_min"]))
            ),
            float(
                np.max(np.abs(z_width(tp_a) - ref["z_width"]) / np.abs(ref["z_width"]))
            ),
        )
    r["benchmark_alpha_effect"] = a_err

    progress("proposed vs benchmark (figs. 5.3 vs 5.5)")
    cmp = {}
    for td in cfg.delays:
        prop, bench, ideal = (
            curves["nonideal"][td],
            curves["benchmark"][td],
            curves["ideal"][td],
        )
        cmp[td] = {
            "zin_min_ratio_low": float(
                abs(prop["zin_min"][0]) / abs(bench["zin_min"][0])
            ),
            "zin_min_lower_fraction": float(
                np.mean(np.abs(prop["zin_min"]) < np.abs(bench["zin_min"]))
            ),
            "z_width_ratio_low": float(
                abs(prop["z_width"][0]) / abs(bench["z_width"][0])
            ),
            "z_width_higher_fraction": float(
                np.mean(np.abs(prop["z_width"]) > np.abs(bench["z_width"]))
            ),
            "ideal_zin_min_lower_fraction": float(
                np.mean(np.abs(ideal["zin_min"]) < np.abs(bench["zin_min"]))
            ),
            "ideal_z_width_higher_fraction": float(
                np.mean(np.abs(ideal["z_width"]) > np.abs(bench["z_width"]))
            ),
        }
    r["comparison"] = cmp
    return r


def claims(r):
    """The §5.5–§5.6 frequency-domain claims from ``run``'s result."""
    cfg = r["config"]
    delays = cfg["delays"]
    td0 = min(delays)
    out = [
        make_claim(
            "ch5.gamma_rotation",
            "eq. (5.17), fig. 5.1",
            0.0,
            r["rotation_err"],
            "",
            1e-10,
            "max |Γin - Γe e^{-2jωTd}| with Γin from the delay-robust TOC network "
            "(5.9)+(5.14) (input_reflection on S), Γe uniform in the unit disk, "
            f"log-uniform ω in [{cfg['omega_min']:g}, {cfg['omega_max']:g}] rad/s, "
            f"Td ∈ {list(delays)} s. Round-off: H has the denominator Zcm Zcs (1 + "
            "e^{-2jωTd}), and the error times |1 + e^{-2jωTd}| is ≤ "
            f"{r['rotation_err_scaled']:.1e} (≈ "
            f"{r['rotation_err_scaled'] / EPS:.0f} eps); min |1 + e^{{-2jωTd}}| on "
            f"the sample is {r['min_den']:.1e}, so 1e-10 bounds the round-off with "
            "margin.",
        )
    ]
    w_rot, td_rot = r["rotation_angle_at"]
    out.append(
        make_claim(
            "ch5.rotation_angle",
            "fig. 5.1, §5.5",
            2 * np.pi * td_rot * w_rot,
            r["rotation_angle"],
            "rad",
            1e-12,
            "Clockwise rotation -arg(Γin/Γe) of the delay-robust TOC network at ω = "
            f"{w_rot:g} rad/s, Td = {td_rot:g} s: {r['rotation_angle']:.12f} rad = "
            "2ωTd, as (5.17) Γin = Γe e^{-2sTd} requires. Tolerance 1e-12: "
            "round-off.",
            correction="fig. 5.1 and §5.5 give the angle as Φ = 2πTd (caption) and Φ = 2πTdω "
            "(text); the thesis's own (5.17) gives Φ = 2ωTd.",
            corrected_value=2 * w_rot * td_rot,
        )
    )
    out.append(
        make_claim(
            "ch5.zin_formula",
            "eqs. (5.18)–(5.20)",
            0.0,
            r["zin_err"],
            "",
            1e-9,
            "max relative deviation of the network's Zin (2.16) from (5.19), Zin = "
            "(Ze + λD)/(Ze λD + 1), λD = (1 - e^{-2jωTd})/(1 + e^{-2jωTd}) = j "
            "tan(ωTd), for random passive Ze (the images of the Γe above) on the "
            "same frequencies; error × |1 + e^{-2jωTd}| ≤ "
            f"{r['zin_err_scaled']:.1e}. On the fig. 5.2 grid Zin,min = λD, Zin,max "
            f"= 1/λD and Z-width = 1/λD - λD hold to {r['closed_form_err']:.1e} "
            "relative, times min|1 ± e^{-2jωTd}| (round-off near the poles and "
            "zeros of λD). Tolerance 1e-9: round-off as for ch5.gamma_rotation, "
            "plus cancellation in 1 + λD Ze.",
        )
    )
    out.append(
        make_claim(
            "ch5.pade_perceived_mass",
            "eqs. (5.21)–(5.22), §5.5",
            0.1,
            r["perceived_mass"],
            "kg",
            1e-6,
            f"Im(Zin,min)/ω of the network at ω = {cfg['omega_min']:g} rad/s, Td = 0.1 s: "
            f"{r['perceived_mass']:.9f} kg (exact tan(ωTd)/ω = {r['perceived_mass_exact']:.9f}; "
            "the O((ωTd)²/3) = 3e-7 relative excess sets the tolerance). The rigid-contact "
            f"stiffness -ω Im(Zin,max) = ω cot(ωTd) is {r['perceived_stiffness']:.6f} N/m "
            "(thesis: 1/Td = 10 N/m).",
        )
    )
    out.append(
        make_claim(
            "ch5.pade_validity",
            "eq. (5.21), §5.5, §5.7.2",
            1.0,
            r["pade_limit_10pct"],
            "rad",
            0.0,
            "Largest ωTd up to which λD ≈ jωTd (5.21) is within 10 % of λD = j "
            f"tan(ωTd), i.e. 1 - x/tan x ≤ 0.1: {r['pade_limit_10pct']:.3f} rad (20 "
            f"%: {r['pade_limit_20pct']:.3f} rad). 'Valid for Tdω ≤ 1 rad' is read "
            "as that 10 % (our threshold; the thesis gives none). At ωTd = 1 the "
            f"error is {r['pade_error_at_1']:.3f} (tan 1 = "
            f"{r['pade_ratio_at_1']:.4f}: λD is 56 % above the approximation). λD = "
            "tanh(sTd) exactly; the first-order Padé of the round-trip delay, "
            "e^{-2sTd} ≈ (1 - sTd)/(1 + sTd), gives λD = sTd exactly, while the "
            "thesis's Padé of e^{-sTd}, squared, gives sTd/(1 + (sTd)²/4) "
            f"({r['pade_squared_error_at_1']:.3f} error at ωTd = 1). The ≤ 1 rad "
            "rule fits the Padé of e^{-sTd} itself (phase error "
            f"{r['pade_phase_error_single_at_1']:.3f} rad at 1 rad), not (5.21); "
            "§5.7.2's 'holds for Td ≤ 0.3 s' at ω ≈ π (ωTd ≤ 0.94) inherits it.",
            relation="ge",
        )
    )
    ratios = ", ".join(
        f"{v:.3f} at Td = {k:g} s" for k, v in r["nonideal_other_ratios"].items()
    )
    masses = ", ".join(
        f"{r['nonideal_mass'][td]:.5f} (closed form {r['nonideal_mass_closed'][td]:.5f})"
        for td in delays
    )
    out.append(
        make_claim(
            "ch5.nonideal_free_motion_small_delay",
            "§5.5.1, figs. 5.2–5.3",
            float(cfg["visible_ratio"]),
            r["nonideal_small_delay_ratio"],
            "",
            0.0,
            "|Zin,min| of (5.23) over that of (5.9)+(5.14) at ω = "
            f"{cfg['omega_min']:g} rad/s, Td = {td0:g} s: "
            f"{r['nonideal_small_delay_ratio']:.3f} — removing the derivatives adds "
            "a free-motion mass bm/(2km) + bs/(2ks) = "
            f"{nonideal_free_motion_mass_from(cfg, 0.0):.5f} kg (ω → 0 masses "
            f"{masses} kg for Td = {list(delays)} s), which dominates Td = {td0:g} "
            f"s; the ratio is {ratios}. Threshold: a factor "
            f"{cfg['visible_ratio']:g}, the smallest difference visible on the "
            "8-decade axes of figs. 5.2–5.3. It is visible over "
            f"{100 * r['nonideal_small_delay_visible_fraction']:.0f} % of the band "
            f"at Td = {td0:g} s.",
            relation="gt",
        )
    )
    out.append(
        make_claim(
            "ch5.nonideal_unaffected_band",
            "§5.5.1, figs. 5.2–5.3",
            float(cfg["omega_max"]),
            r["nonideal_agreement_limit"],
            "rad/s",
            0.0,
            "Highest ω up to which the removal of the derivatives 'only affects the "
            "transmitted impedance in free motion for small delays': Z-width for "
            f"all Td and Zin,min for Td > {td0:g} s of (5.23) within a factor "
            f"{cfg['visible_ratio']:g} of (5.9)+(5.14). The thesis states it over "
            f"the plotted band (to {cfg['omega_max']:g} rad/s); it holds up to "
            f"{r['nonideal_agreement_limit']:.3g} rad/s and on "
            f"{100 * r['nonideal_agreement_fraction']:.0f} % of the log band. Above "
            "~10 rad/s the non-ideal Zin,min tends to a mass Mm/kd,m (Im Zin,min/ω "
            f"= {r['nonideal_high_mass']:.4f} kg at {cfg['omega_max']:g} rad/s, Td "
            f"= {td0:g} s; no tan(ωTd) nulls) and the Z-widths differ by up to "
            f"{r['nonideal_high_zwidth_ratio']:.0f}×.",
            relation="ge",
        )
    )
    conv = ", ".join(f"{v:.7f} (ω ≤ {k:g})" for k, v in r["region_convergence"].items())
    ext = r["region_extent"]
    out.append(
        make_claim(
            "ch5.nonideal_region_inside_unit_disk",
            "§5.5.1, fig. 5.4",
            1.0,
            r["region_radius"],
            "",
            0.0,
            "Radius of the largest origin-centred disk inside the environment "
            f"stability region of (5.23) at Td = {cfg['region_delay']:g} s, circles "
            f"for {cfg['region_omega_min']:g} ≤ ω ≤ {cfg['region_omega_max']:g} "
            f"rad/s ({r['region_n_freq']} frequencies, refined at ω = "
            f"{r['region_radius_omega']:.2f} rad/s): {r['region_radius']:.5f} < 1, "
            "the region is smaller than the unit disk as stated. Convergence in ω: "
            f"{conv} — the infimum is approached as ω → ∞. The region (star-shaped "
            f"about the origin) spans Re Γe ∈ [{ext['re'][0]:.3f}, "
            f"{ext['re'][1]:.3f}], Im Γe ∈ [{ext['im'][0]:.3f}, {ext['im'][1]:.3f}] "
            f"(fig. 5.4's axes are ±0.5), farthest point {r['region_ray_max']:.3f}, "
            f"{100 * r['region_area_fraction']:.1f} % of the unit disk's area; the "
            f"grid and ray constructions disagree at {r['region_star_mismatch']} "
            "points away from the boundary. The ideal law (5.14) has the unit disk "
            "itself (ce = 0, re = 1). Free motion (Γe = -1) lies outside the "
            "region: the non-ideal Zin,min is active somewhere on the band for "
            "every delay (min Re Zin,min: "
            + ", ".join(
                f"{v:.3g} N·s/m at Td = {k:g} s"
                for k, v in r["nonideal_min_re_zin_min"].items()
            )
            + "), so stability in free motion is not guaranteed for every passive operator.",
            relation="lt",
        )
    )
    out.append(
        make_claim(
            "ch5.benchmark_td0_closed_form",
            "eq. (5.29)",
            0.0,
            r["benchmark_529_err"],
            "",
            1e-12,
            "max relative deviation of the benchmark network's Zin,min and Zin,max at Td = 0 "
            "(from the port equations (5.26) + master/slave dynamics, α = 0) from (5.29) read as "
            "Zin,min = Mm s + Bm + (Ms s + Bs2) || (Bs1 + Ks/s), Zin,max = Mm s + Bm + Bs1 + Ks/s. "
            "Tolerance 1e-12: a 5×5 solve per frequency, well conditioned on this band.",
        )
    )
    out.append(
        make_claim(
            "ch5.benchmark_zin_formula",
            "eqs. (5.26)–(5.28)",
            0.0,
            r["benchmark_zin_err"],
            "",
            1e-11,
            "max relative deviation of Zin from the 5×5 port-equation solve from "
            "(5.27) with Z1 = (Ms s + Bs2 + (1 + α)Ze) || (Bs1 + Ks/s), random "
            f"passive Ze plus Ze = 0, ∞, Td ∈ {[0.0] + list(delays)} s. (5.27) "
            "follows from (5.26) once the coordinating force is read as Fs = (Bs1 + "
            "Ks/s)(Vsd - Ve); the printed (Vh - Vsd) would use the undelayed master "
            "velocity at the slave. The printed (5.28) needs brackets: with || "
            "binding tighter than +, Zin,max at Td = 0 would be Mm s + Bm + Ms s + "
            f"Bs2 + Bs1 + Ks/s, up to {r['benchmark_literal_max_ratio']:.1f}× the "
            "(5.29) value. α (us = Fs - αFe - Bs2 Ve) has no value in §5.6; α = 0 "
            "is used. Zin,min and Zin,max (figs. 5.5) do not depend on α ≠ -1 (α = "
            "0.5 changes the network's Zin,min and Z-width by "
            f"{r['benchmark_alpha_effect']:.0e} relative). Tolerance 1e-11: "
            "round-off of the solve and of the closed form near its poles.",
            correction="Fs = Ks/s (Vh - Vsd) + Bs1 (Vh - Vsd) read as (Bs1 + Ks/s)(Vsd - Ve), "
            "and (5.28) grouped as (Ms s + Bs2 + Ze(1 + α)) || (Bs1 + Ks/s), the "
            "grouping (5.29) implies.",
        )
    )
    out.append(
        make_claim(
            "ch5.benchmark_passive",
            "§5.6",
            1.0,
            r["benchmark_s_norm"],
            "",
            1e-12,
            f"Largest singular value of the benchmark's S (b = 1) over the band and Td ∈ "
            f"{[0.0] + list(delays)} s: {r['benchmark_s_norm']:.9f} ≤ 1 — the master, channel and "
            "slave are passive, so coupled stability holds for any delay as §5.6 states "
            f"(min μe = {r['benchmark_mu_min']:.6f} ≥ 1). With the §5.6 damping Bm, Bs2 the "
            "passivity margin is small at low frequency, where S → lossless. Tolerance 1e-12: "
            "round-off.",
            relation="le",
        )
    )
    cmp = r["comparison"]
    zmin_low = max(v["zin_min_ratio_low"] for v in cmp.values())
    frac = ", ".join(
        f"{100 * v['zin_min_lower_fraction']:.0f} % (Td = {k:g})"
        for k, v in cmp.items()
    )
    bz = ", ".join(f"{v:.4f}" for v in r["benchmark_low_zin_min"].values())
    out.append(
        make_claim(
            "ch5.proposed_lower_zinmin",
            "§5.6, figs. 5.3 vs 5.5",
            1.0,
            zmin_low,
            "",
            0.0,
            f"Largest ratio over Td ∈ {list(delays)} s of |Zin,min| of the proposed "
            f"(non-ideal, (5.23)) to the benchmark at ω = {cfg['omega_min']:g} "
            f"rad/s: {zmin_low:.4f} < 1. At low frequency the proposed law gives a "
            "mass ≈ Td + 0.0113 kg, the benchmark a damper Bm + Bs2 = "
            f"{cfg['wv_master_damping'] + cfg['wv_slave_damping']:.2f} N·s/m "
            f"(computed Re Zin,min: {bz}). Fraction of the log band where the "
            f"proposed Zin,min is lower: {frac} — 'especially for lower "
            "frequencies' holds; the exceptions are the first resonance peaks of "
            "the proposed law near ωTd ≈ π/2 + kπ (1.3–17 rad/s).",
            relation="lt",
        )
    )
    zw_low = min(v["z_width_ratio_low"] for v in cmp.values())
    frac = ", ".join(
        f"{100 * v['z_width_higher_fraction']:.0f} % (Td = {k:g})"
        for k, v in cmp.items()
    )
    ks = ", ".join(
        f"{r['benchmark_low_stiffness'][td]:.4f} ({r['benchmark_low_stiffness_closed'][td]:.4f})"
        for td in delays
    )
    out.append(
        make_claim(
            "ch5.proposed_higher_zwidth",
            "§5.6, figs. 5.3 vs 5.5",
            1.0,
            zw_low,
            "",
            0.0,
            "Smallest ratio over Td of |Z-width| of the proposed (non-ideal) law to "
            f"the benchmark at ω = {cfg['omega_min']:g} rad/s: {zw_low:.4f} > 1. "
            "Both are springs there: 1/Td for the proposed law, 1/(Td + 1/Ks) for "
            f"the benchmark (computed {ks} N/m, closed form in brackets), so the "
            "margin shrinks to 1/(Ks Td) = 3 % at Td = 1 s. Fraction of the band "
            f"where the proposed Z-width is higher: {frac}.",
            relation="gt",
        )
    )
    return out


def nonideal_free_motion_mass_from(cfg_dict, delay):
    """:func:`nonideal_free_motion_mass` from the config as a dict (``run``'s result)."""
    return (
        delay
        + cfg_dict["master_damping"] / (2 * cfg_dict["cm_kp"])
        + cfg_dict["slave_damping"] / (2 * cfg_dict["cs_kp"])
    )


def _bode(axs, omega, curves, key, title, reference=None):
    ax_m, ax_p = axs
    for i, (td, c) in enumerate(curves.items()):
        z = c[key]
        style = series(i)
        ax_m.loglog(omega, np.abs(z), label=f"Td = {td:g} s", **style)
        ax_p.semilogx(omega, np.degrees(np.angle(z)), lw=0.8, **style)
        if reference is not None:
            ax_m.loglog(
                omega, np.abs(reference[td][key]), color=style["color"], lw=0.6, ls=":"
            )
    ax_m.set_title(title)
    ax_m.set_ylim(1e-5, 1e6)
    ax_m.set_ylabel(axis_label("magnitude", "N·s/m"))
    ax_p.set_ylabel(axis_label("phase", "deg"))
    ax_p.set_xlabel(axis_label("ω", "rad/s"))
    ax_p.set_ylim(-200, 200)
    for ax in axs:
        ax.grid(True)


def figures(r, out_dir):
    """Write figs. 5.2–5.5 (and the Padé check) as PNG; returns ``[(path, caption), ...]``."""
    import matplotlib

    matplotlib.use("Agg")

    from teleop_drake.twoport import plotting as tpl

    out_dir = Path(out_dir)
    writer = FigureWriter(out_dir)
    save = writer.save
    w = r["omega"]

    def perf(name, key, caption, title, reference=None):
        fig, axs = subplots(2, 2, aspect=0.62, sharex=True)
        _bode(axs[:, 0], w, r["curves"][key], "zin_min", f"{title}: Zin,min", reference)
        _bode(axs[:, 1], w, r["curves"][key], "z_width", f"{title}: Z-width", reference)
        legend_outside(fig, where="below", ncols=3)  # the labelled Td curves
        save(fig, name, f"{caption} ω = {format_range(w, 'rad/s')}.")

    perf(
        "fig5_02_toc_performance.png",
        "ideal",
        "Fig. 5.2: Zin,min = λD and Z-width = 1/λD − λD of the delay-robust TOC (5.9)+(5.14), "
        "Td = 0.001, 0.1, 1 s (from the network; the closed forms (5.20) agree to round-off).",
        "Delay-robust TOC (5.9)+(5.14)",
    )
    perf(
        "fig5_03_nonideal_performance.png",
        "nonideal",
        "Fig. 5.3: the same for the controller without derivative terms (5.23); dotted: the "
        "ideal law of fig. 5.2.",
        "Non-ideal gains (5.23)",
        reference=r["curves"]["ideal"],
    )

    fig, axs = subplots(1, 2, aspect=0.5)
    reg = r["region"]
    pts = reg["points"]
    bnd = reg["t_max"] * np.exp(1j * reg["theta"])
    th = np.linspace(0, 2 * np.pi, 361)
    rad = r["region_radius"]
    circ = r["region_circles"]
    binding = r["region_binding"]
    for ax, lim in zip(axs, (1.05, 0.5), strict=True):
        tpl.smith_chart(ax, resistances=(0,), reactances=())
        for k in binding[:: max(1, binding.size // 40)]:
            c, rr = circ["centre"][k], circ["radius"][k]
            ax.plot(
                c.real + rr * np.cos(th), c.imag + rr * np.sin(th), color="0.6", lw=0.4
            )
        ax.plot(
            pts[reg["stable"]].real,
            pts[reg["stable"]].imag,
            "s",
            color=series(2)["color"],
            ms=2.0,
            alpha=0.5,
            label="stable at every ω (grid)",
        )
        ax.plot(
            np.append(bnd.real, bnd.real[0]),
            np.append(bnd.imag, bnd.imag[0]),
            "k-",
            lw=1.2,
            label="region boundary (rays)",
        )
        ax.plot(
            rad * np.cos(th),
            rad * np.sin(th),
            color=series(1)["color"],
            ls="--",
            lw=1,
            label=f"largest origin disk, r = {rad:.4f}",
        )
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
    legend_outside(fig, handles=axs[0].get_lines()[-3:], where="below", ncols=3)
    axs[0].set_title("(a) Γe plane with the unit passivity circle")
    axs[1].set_title("(b) zoom to fig. 5.4's axes (±0.5)")
    save(
        fig,
        "fig5_04_nonideal_region.png",
        "Fig. 5.4: environment stability region of the non-ideal controller (5.23) "
        f"at Td = {r['config']['region_delay']:g} s, the intersection over ω ≤ "
        f"{r['config']['region_omega_max']:g} rad/s; grey: "
        f"{len(binding[:: max(1, binding.size // 40)])} of the {binding.size} "
        "circles that bind it.",
    )

    perf(
        "fig5_05_wave_variable_performance.png",
        "benchmark",
        "Fig. 5.5: Zin,min and Z-width of the Anderson–Spong wave-variable controller "
        "(5.26)–(5.28), Bs1 = 3.75, Ks = 29, Bm = Bs2 = 0.37, Td = 0.001, 0.1, 1 s; dotted: "
        "the proposed non-ideal law of fig. 5.3.",
        "Wave-variable benchmark",
        reference=r["curves"]["nonideal"],
    )

    fig, ax = subplots(columns=1, aspect=0.75)
    x = np.linspace(1e-3, 1.5, 600)
    ax.plot(x, np.tan(x), "k-", label="|λD| = tan(ωTd) (exact)")
    ax.plot(x, x, label="ωTd, eq. (5.21)", **series(1))
    ax.plot(x, x / (1 - x**2 / 4), label="Padé of e^{-sTd}, squared", **series(2))
    ax.axvline(1.0, color="0.5", lw=0.8)
    ax.set_ylim(0, 4)
    ax.set_xlabel(axis_label("ωTd", "rad"))
    ax.set_ylabel("|λD|")
    ax.legend(loc="upper left")  # the empty corner above the curves
    ax.grid(True)
    save(
        fig,
        "fig5_21_pade.png",
        "Eq. (5.21): |λD| = tan(ωTd) against ωTd; at the stated validity limit ωTd = 1 rad the "
        "exact value is 56 % larger.",
    )
    return writer.figures


def _jsonable_results(r, max_points=501):
    """``run``'s result without the bulky arrays: curves on at most ``max_points`` frequencies."""
    out = {
        k: v
        for k, v in r.items()
        if k not in ("omega", "curves", "region", "region_circles", "region_binding")
    }
    step = max(1, r["omega"].size // (max_points - 1))
    out["omega"] = r["omega"][::step]
    out["curves"] = {
        name: {str(td): {k: v[::step] for k, v in c.items()} for td, c in per.items()}
        for name, per in r["curves"].items()
    }
    out["region"] = {k: r["region"][k] for k in ("theta", "t_max", "binding_omega")}
    return out


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: run, check the claims, draw the figures."""
    r = run(Ch5FrequencyConfig(), quick=quick, progress=progress)
    progress("figures")
    figs = figures(r, out_dir)
    return ExperimentOutput(
        claims=claims(r), figures=figs, results=_jsonable_results(r)
    )


def main(argv=None):
    """Run the ch5 frequency-domain part alone: ``python experiments/ch5_delay_frequency.py``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch5_frequency", argv)


if __name__ == "__main__":
    main()
