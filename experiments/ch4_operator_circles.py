"""Chapter 4: operator-affected environment stability regions and gain design (§4.5–§4.6).

Regenerates figs. 4.3–4.7 and checks:

* eq. (4.12): OA-ES circles of the ideal TOC, ``che = P/(P-1)``,
  ``rhe = 1/|P-1|``, ``Dhe = P - 1``, independent of frequency;
* eq. (4.14)–(4.15): the smallest OA-ES circle of TOC without acceleration on
  0 < ω < 1000 rad/s, ``che = (P - 1.4841 + 0.1335j)/(P - 2.5317)``,
  ``rhe = 1.0563/|P - 2.5317|``, centres on ``y = 0.1274 (x - 1)``;
* §4.5.1: TOC without acceleration stays potentially unstable for every P;
* §4.6: position–position law with ``Cm = 29.4√Kc + 630 Kc/s``: the operator
  damping needed for absolute stability at Kc = 1 (0.1) and Kc = 39.68
  (267–268), the largest stabilising Kc vs P (fig. 4.6), and the transparency
  ratio (4.16) (−73.7 dB at low frequency for Kc = 1, fig. 4.7).

Closed forms derived here (tested against the numerics):

* OA-ES coefficients regroup as ``Che = Ce + P (S22 - Δ)(1 - S11*)`` and
  ``Dhe = De + P |S22 - Δ|²``. With ``h22 = 0`` (TOC without acceleration)
  ``1 - S11 = S22 - Δ``, so at one frequency
  ``che = (P + Ce*/|u|²)/(P - P0)``, ``P0 = -De/|u|²``, ``rhe = |S12 S21|/|u|²/|P - P0|``
  with ``u = S22 - Δ``; every such circle passes through Γe = 1.
* Position–position, MSN+P absolutely stable iff ``P ≥ P_min(ω)``
  (:func:`~teleop_drake.twoport.absolute_stability_damping`); ``P_min`` is
  largest as ω → 0, where it tends to ``(bm ks - bs km)² / (4 bs km ks)``
  (independent of the masses). With ``bm = bm1 √Kc``, ``km = km1 Kc`` this
  inverts to ``Kc_max(P) = ((bm1 ks + √(4 bs km1 ks P)) / (bs km1))²``.
"""

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from teleop_drake.claims import make_claim
from teleop_drake.plotting import (
    axis_label,
    format_number,
    format_range,
    legend_outside,
    series,
    subplots,
)
from teleop_drake.reproduce import ExperimentOutput, FigureWriter, experiment_main
from teleop_drake.twoport import (
    TransferFunction,
    absolute_stability_damping,
    four_channel_network,
    input_impedance,
    llewellyn_eta,
    min_bias_damping,
    position_position,
    stability_circle,
    stability_mu,
    transparency_optimized,
)


@dataclass
class Ch4Config:
    """Parameters of §4.5–§4.6 (SI units).

    Attributes
    ----------
    master_mass, slave_mass : float
        kg (Zm = 0.7 s, Zs = 0.5 s).
    cm_kd, cm_kp : float
        Nominal master PD (N·s/m, N/m): 29.4 + 630/s; scaled as 29.4√Kc, 630 Kc.
    cs_kd, cs_kp : float
        Slave PD, 1300 + 25000/s (§4.5.1; §4.6 prints 300, evaluated as ``cs_kd_alt``).
    cs_kd_alt : float
        The §4.6 reading of the slave damping (N·s/m).
    omega_min, omega_max : float
        Band in rad/s (§4.5.1: 0.001 < ω < 1000).
    kc_range : (float, float)
        Tuning range [1, 25000/630] (§4.6).
    p_max : float
        Largest operator damping of fig. 4.6 (N·s/m).
    """

    master_mass: float = 0.7
    slave_mass: float = 0.5
    cm_kd: float = 29.4
    cm_kp: float = 630.0
    cs_kd: float = 1300.0
    cs_kp: float = 25000.0
    cs_kd_alt: float = 300.0
    omega_min: float = 1e-3
    omega_max: float = 1e3
    kc_range: tuple = (1.0, 25000.0 / 630.0)
    p_max: float = 300.0


def _toc(cfg, acceleration):
    T = TransferFunction
    return transparency_optimized(
        T.mass_damper(cfg.master_mass),
        T.mass_damper(cfg.slave_mass),
        T.pd(cfg.cm_kd, cfg.cm_kp),
        T.pd(cfg.cs_kd, cfg.cs_kp),
        acceleration=acceleration,
    )


def pp_architecture(cfg, kc, cs_kd=None):
    """Position–position law of §4.6 with master gains scaled by ``kc``."""
    T = TransferFunction
    return position_position(
        T.mass_damper(cfg.master_mass),
        T.mass_damper(cfg.slave_mass),
        T.pd(cfg.cm_kd * np.sqrt(kc), cfg.cm_kp * kc),
        T.pd(cfg.cs_kd if cs_kd is None else cs_kd, cfg.cs_kp),
    )


def pp_damping_dc(cfg, kc, cs_kd):
    """Closed-form ω → 0 limit of ``P_min`` for the P–P law (module docstring)."""
    bm, km = cfg.cm_kd * np.sqrt(kc), cfg.cm_kp * kc
    return (bm * cfg.cs_kp - cs_kd * km) ** 2 / (4 * cs_kd * km * cfg.cs_kp)


def pp_kc_max_closed_form(cfg, p, cs_kd):
    """Largest Kc with MSN+P absolutely stable: inverse of :func:`pp_damping_dc`."""
    x = (cfg.cm_kd * cfg.cs_kp + np.sqrt(4 * cs_kd * cfg.cm_kp * cfg.cs_kp * p)) / (
        cs_kd * cfg.cm_kp
    )
    return x**2


def pp_damping_needed(cfg, kc, omega, cs_kd):
    """Numeric ``max_ω P_min(ω)`` for the P–P law at gain ``kc``."""
    return float(
        absolute_stability_damping(
            four_channel_network(omega, pp_architecture(cfg, kc, cs_kd))
        ).max()
    )


def pp_kc_max(cfg, p, omega, cs_kd, rtol=1e-9, atol=1e-9):
    """Largest Kc whose P–P network is absolutely stable with operator damping ``p`` (bisection).

    ``P_min`` vanishes where the two PD zeros match (``bm/km = bs/ks``) and
    grows on either side; the search runs on the upper branch from there.
    ``atol`` (N·s/m) absorbs round-off of ``P_min`` (≈ 1e-14 at the match).
    """

    def ok(kc):
        return pp_damping_needed(cfg, kc, omega, cs_kd) <= p + atol

    lo = (cfg.cm_kd * cfg.cs_kp / (cs_kd * cfg.cm_kp)) ** 2
    if not ok(lo):
        return float("nan")
    hi = 2 * lo
    while ok(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def noacc_circle_constants(tp, index=-1):
    """Constants of eq. (4.14) at one frequency of a TOC-without-acceleration network.

    Returns a dict with ``a`` and ``b`` (``che = (P - a + b j)/(P - P0)``),
    ``p0``, ``rho`` (``rhe = rho/|P - P0|``), ``slope`` of the centre line
    (4.15) and ``kappa = conj(u)(1 - S11)/|u|²`` (1 when the form holds).
    """
    s = tp.s[index]
    s11, s12, s21, s22 = s[0, 0], s[0, 1], s[1, 0], s[1, 1]
    delta = s11 * s22 - s12 * s21
    u = s22 - delta
    ce = s22 - delta * np.conj(s11)
    de = abs(s22) ** 2 - abs(delta) ** 2
    alpha = np.conj(ce) / abs(u) ** 2
    p0 = -de / abs(u) ** 2
    return {
        "a": float(-alpha.real),
        "b": float(alpha.imag),
        "p0": float(p0),
        "rho": float(abs(s12 * s21) / abs(u) ** 2),
        "slope": float(alpha.imag / (p0 + alpha.real)),
        "kappa": complex(np.conj(u) * (1 - s11) / abs(u) ** 2),
    }


FIG43_P = (0.0, 0.2, 0.5, 0.7, 0.8, 1.2, 1.3, 1.5, 1.8, 2.0, 10.0)
FIG44_P = (0.0, 0.1, 0.4, 1.0, 1.4, 5.0, 10.0)


def run(cfg, quick=False, progress=print):
    """Compute every number and curve of §4.5–§4.6."""
    n = 241 if quick else 2401
    w = np.logspace(np.log10(cfg.omega_min), np.log10(cfg.omega_max), n)
    r = {"config": asdict(cfg), "omega": w}

    progress("ideal TOC: OA-ES circles vs eq. (4.12)")
    tp_acc = four_channel_network(w, _toc(cfg, True))
    ps = np.array(FIG43_P)
    oa = stability_circle(tp_acc, operator_damping=ps)
    pc = ps[:, None]
    c412, r412 = pc / (pc - 1), 1 / np.abs(pc - 1)
    r["toc_oa_centre_err"] = float(
        np.max(np.abs(oa.centre - c412) / (1 + np.abs(c412)))
    )
    r["toc_oa_radius_err"] = float(np.max(np.abs(oa.radius - r412) / r412))
    r["toc_oa_sign_ok"] = bool(np.all(oa.sign == np.sign(pc - 1)))
    r["toc_oa_d_err"] = float(np.max(np.abs(oa.d - (pc - 1))))
    r["fig43"] = {"P": ps, "centre": oa.centre[:, -1], "radius": oa.radius[:, -1]}

    progress("TOC without acceleration: smallest OA-ES circle, eqs. (4.14)–(4.15)")
    tp_na = four_channel_network(w, _toc(cfg, False))
    const = noacc_circle_constants(tp_na)
    r["noacc_constants"] = const
    p_check = np.array([0.1, 1.0, 5.0, 10.0])
    oa_na = stability_circle(tp_na, operator_damping=p_check)
    pred_c = (p_check - const["a"] + 1j * const["b"]) / (p_check - const["p0"])
    pred_r = const["rho"] / np.abs(p_check - const["p0"])
    r["noacc_form_err"] = float(
        max(
            np.max(np.abs(oa_na.centre[:, -1] - pred_c)),
            np.max(np.abs(oa_na.radius[:, -1] - pred_r)),
        )
    )
    mus = stability_mu(tp_na, operator_damping=p_check)
    r["noacc_smallest_at_wmax"] = bool(np.all(np.argmin(mus, axis=1) == w.size - 1))
    p_all = np.concatenate(
        [[0.0], np.logspace(-3, 6, 91 if quick else 361), [const["p0"]]]
    )
    mu_all = stability_mu(tp_na, operator_damping=p_all).min(axis=1)
    r["noacc_mu_sup"] = float(mu_all.max())
    r["noacc_mu_sup_p"] = float(p_all[np.argmax(mu_all)])
    # away from P0 and for P ≤ 100 the check is not swamped by cancellation
    # (|che - 1| ≈ rhe both large near P0; both tiny against |che| ≈ 1 for large P)
    p_far = p_all[(np.abs(p_all - const["p0"]) > 0.02) & (p_all <= 100)]
    circ = stability_circle(tp_na, operator_damping=p_far)
    through_one = (
        np.abs(np.abs(circ.centre[:, -1] - 1) - circ.radius[:, -1]) / circ.radius[:, -1]
    )
    r["noacc_through_one_err"] = float(through_one.max())
    r["noacc_crossing_angle_deg"] = float(
        np.degrees(np.arctan2(const["b"], const["p0"] - const["a"]))
    )
    r["noacc_h22_max"] = float(np.max(np.abs(tp_na.h[:, 1, 1])))
    r["noacc_eta_max"] = float(llewellyn_eta(tp_na).max())
    r["noacc_bias_damping"] = min_bias_damping(tp_na).value
    r["fig44"] = {
        "P": np.array(FIG44_P),
        "centre": stability_circle(tp_na, operator_damping=np.array(FIG44_P)).centre[
            :, -1
        ],
        "radius": stability_circle(tp_na, operator_damping=np.array(FIG44_P)).radius[
            :, -1
        ],
    }

    progress("position–position law: damping needed and largest Kc (figs. 4.5–4.6)")
    kc1, kc2 = cfg.kc_range
    for tag, bs in (("1300", cfg.cs_kd), ("300", cfg.cs_kd_alt)):
        r[f"pp_{tag}_P_kc1"] = pp_damping_needed(cfg, kc1, w, bs)
        r[f"pp_{tag}_P_kc_max"] = pp_damping_needed(cfg, kc2, w, bs)
        r[f"pp_{tag}_P_kc1_dc"] = pp_damping_dc(cfg, kc1, bs)
        r[f"pp_{tag}_P_kc_max_dc"] = pp_damping_dc(cfg, kc2, bs)
    p_grid = np.linspace(0.0, cfg.p_max, 7 if quick else 31)
    r["fig46_P"] = p_grid
    for tag, bs in (("1300", cfg.cs_kd), ("300", cfg.cs_kd_alt)):
        r[f"fig46_kc_{tag}"] = np.array([pp_kc_max(cfg, p, w, bs) for p in p_grid])
        r[f"fig46_kc_{tag}_closed"] = pp_kc_max_closed_form(cfg, p_grid, bs)
    r["pp_kc_at_p268"] = float(pp_kc_max_closed_form(cfg, 268.0, cfg.cs_kd))
    tp_pp1 = four_channel_network(w, pp_architecture(cfg, kc1))
    r["pp_mu_p0"] = {
        "kc1": float(stability_mu(tp_pp1).min()),
        "kc_max": float(
            stability_mu(four_channel_network(w, pp_architecture(cfg, kc2))).min()
        ),
    }

    progress("transparency ratio (4.16) (fig. 4.7)")
    s = 1j * w
    kcs = np.array([kc1, 5.0, 10.0, 20.0, kc2])
    printed, exact = [], []
    ze_exact = 1000.0 / s
    for kc in kcs:
        arch = pp_architecture(cfg, kc)
        cs, cm, zcs = arch.cs(s), arch.cm(s), arch.zs(s) + arch.cs(s)
        printed.append(cs * cm / (zcs * zcs))  # eq. (4.16) with Ze = 0
        exact.append(
            input_impedance(four_channel_network(w, arch), ze_exact) / ze_exact
        )
    r["fig47"] = {
        "kc": kcs,
        "printed_db": 20 * np.log10(np.abs(printed)),
        "exact_db": 20 * np.log10(np.abs(exact)),
    }
    r["pp_transparency_db_kc1"] = float(r["fig47"]["printed_db"][0][0])
    r["pp_transparency_db_dc"] = float(20 * np.log10(cfg.cm_kp * kc1 / cfg.cs_kp))
    r["pp_stiffness_for_73p7db"] = float(
        cfg.cm_kp * kc1 * 10 ** (73.7 / 20) - cfg.cs_kp
    )
    r["tp"] = {
        "toc_na": tp_na,
        "pp_kc1": tp_pp1,
        "pp_kc_max": four_channel_network(w, pp_architecture(cfg, kc2)),
    }
    return r


def claims(r):
    """The §4.5–§4.6 claims from ``run``'s result."""
    c = r["noacc_constants"]
    out = [
        make_claim(
            "ch4.toc_oa_circle",
            "eq. (4.12), fig. 4.3",
            0.0,
            max(r["toc_oa_centre_err"], r["toc_oa_radius_err"]),
            "",
            1e-9,
            "Largest relative deviation of the OA-ES circles of the ideal TOC (eqs. (4.4)–(4.6) "
            f"on the computed S, P ∈ {list(FIG43_P)}, 0.001–1000 rad/s) from (4.12) "
            f"che = P/(P-1), rhe = 1/|P-1|; Dhe = P - 1 to {r['toc_oa_d_err']:.1e}, "
            f"sign(Dhe) = sign(P-1): {r['toc_oa_sign_ok']}. Tolerance 1e-9: TOC's S11 = S22 = 0 "
            "holds to ~1e-11, amplified by 1/|P-1|² ≤ 25.",
        )
    ]
    out.append(
        make_claim(
            "ch4.noacc_smallest_circle_centre",
            "eq. (4.14)",
            1.4841,
            c["a"],
            "",
            5e-5,
            f"Real offset a of che = (P - a + bj)/(P - P0) at ω = 1000 rad/s (the smallest circle "
            f"for every P checked: {r['noacc_smallest_at_wmax']}); the form holds to "
            f"{r['noacc_form_err']:.1e} against eqs. (4.4)–(4.6) (κ = {c['kappa'].real:.12f}). "
            "Tolerance: half a unit of the printed 4th decimal.",
        )
    )
    out.append(
        make_claim(
            "ch4.noacc_smallest_circle_centre_imag",
            "eq. (4.14)",
            0.1335,
            c["b"],
            "",
            5e-5,
            "Imaginary offset b of che = (P - a + bj)/(P - P0) at ω = 1000 rad/s. Tolerance: "
            "half a unit of the printed 4th decimal.",
        )
    )
    out.append(
        make_claim(
            "ch4.noacc_P0",
            "eq. (4.14), §4.5.1",
            2.5317,
            c["p0"],
            "N·s/m",
            5e-5,
            "P0 = -De/|S22 - Δ|² at ω = 1000 rad/s, where Dhe changes sign and the OA-ES "
            "circle is a line. Tolerance: half a unit of the printed 4th decimal.",
        )
    )
    thesis_rho = float(np.hypot(2.5317 - 1.4841, 0.1335))
    out.append(
        make_claim(
            "ch4.noacc_smallest_circle_radius",
            "eq. (4.14)",
            1.0563,
            c["rho"],
            "",
            5e-5,
            f"rho of rhe = rho/|P - P0|: {c['rho']:.6f}. Every OA-ES circle of this law passes "
            f"through Γe = 1 (| |che - 1| - rhe | / rhe ≤ {r['noacc_through_one_err']:.1e} for "
            "0 ≤ P ≤ 100, |P - P0| > 0.02), so rho = |P0 - a + bj|; the thesis's own a, b, P0 give "
            f"{thesis_rho:.5f}. Tolerance: half a unit of the 4th decimal.",
            correction="the printed 1.0563 contradicts the printed centre constants of (4.14), "
            "which imply 1.0561.",
            corrected_value=round(thesis_rho, 4),
        )
    )
    out.append(
        make_claim(
            "ch4.noacc_centre_slope",
            "eq. (4.15)",
            0.1274,
            c["slope"],
            "",
            5e-5,
            "Slope of the line through the centres, b/(P0 - a). Tolerance: half a unit of the "
            "printed 4th decimal.",
        )
    )
    out.append(
        make_claim(
            "ch4.noacc_potentially_unstable_all_P",
            "§4.5.1, fig. 4.4",
            1.0,
            r["noacc_mu_sup"],
            "",
            0.0,
            "sup over P ∈ {0} ∪ [1e-3, 1e6] ∪ {P0} of min_ω μe(P) (OA form): "
            f"{r['noacc_mu_sup']:.10f} (at P = {r['noacc_mu_sup_p']:.3g}) < 1. "
            "Exact argument: every OA-ES circle passes through Γe = 1 with its "
            "centre off the real axis, crossing the unit circle there at "
            f"{r['noacc_crossing_angle_deg']:.2f}°, so part of the passive disk "
            "next to Γe = 1 is unstable for every finite P; Llewellyn agrees (h22 = "
            f"0 exactly, max|h22| = {r['noacc_h22_max']:.0e}, so η_P = η ≤ "
            f"{r['noacc_eta_max']:.6f} for all P).",
            relation="lt",
        )
    )
    out.append(
        make_claim(
            "ch4.pp_P_at_kc1",
            "§4.6, fig. 4.5(a)",
            0.1,
            r["pp_1300_P_kc1"],
            "N·s/m",
            0.05,
            "max_ω P_min for Kc = 1 with Cs = 1300 + 25000/s: "
            f"{r['pp_1300_P_kc1']:.6f} (ω → 0 closed form (bm ks - bs km)²/(4 bs km "
            f"ks) = {r['pp_1300_P_kc1_dc']:.6f}). Tolerance 0.05: the thesis prints "
            "one significant digit. With §4.6's printed Cs = 300 + 25000/s it is "
            f"{r['pp_300_P_kc1']:.3f}, which contradicts 'P = 0.1'.",
            correction="§4.6 prints Cs = 300 + 25,000/s; the §4.5.1 value 1300 + 25000/s is used, "
            "the only reading consistent with P = 0.1 at Kc = 1 and with fig. 4.6's scale.",
        )
    )
    out.append(
        make_claim(
            "ch4.pp_P_at_kc_max",
            "§4.6, fig. 4.5(b), fig. 4.6",
            267.5,
            r["pp_1300_P_kc_max"],
            "N·s/m",
            0.5,
            "max_ω P_min for Kc = 25000/630 (Cs = 1300 + 25000/s): "
            f"{r['pp_1300_P_kc_max']:.4f} (closed form "
            f"{r['pp_1300_P_kc_max_dc']:.4f}; binding as ω → 0, independent of the "
            "masses). The thesis gives 267 (fig. 4.5) and 268 (§4.6): tolerance "
            "covers that range. The exact value is 10.7 % lower; with 268 N·s/m the "
            f"largest stabilising gain is Kc = {r['pp_kc_at_p268']:.2f}. The Cs = "
            f"300 reading gives {r['pp_300_P_kc_max']:.3f}.",
        )
    )
    out.append(
        make_claim(
            "ch4.pp_transparency_db",
            "eq. (4.16), fig. 4.7",
            -73.7,
            r["pp_transparency_db_kc1"],
            "dB",
            0.05,
            "20 log10|Zin/Ze| of (4.16) at ω = 1e-3 rad/s, Kc = 1, Ze = 0 (free "
            f"motion): {r['pp_transparency_db_kc1']:.2f} dB. At low frequency "
            "(4.16) tends to km/(ks + ke) for Ze = Be + ke/s (any Be, Me), i.e. "
            f"{r['pp_transparency_db_dc']:.2f} dB for ke ≪ ks; −73.7 dB would need "
            f"ke ≈ {r['pp_stiffness_for_73p7db']:.3g} N/m. The exact Zin/Ze of the "
            "P–P network equals (4.16) only as ω → 0 (fig. 4.7 shows both). "
            "Tolerance: half a unit of the printed decimal.",
        )
    )
    return out


def figures(r, out_dir):
    """Write figs. 4.3–4.7 as PNG; returns ``[(path, caption), ...]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teleop_drake.twoport import plotting as tpl

    out_dir = Path(out_dir)
    writer = FigureWriter(out_dir)
    save = writer.save
    theta = np.linspace(0, 2 * np.pi, 721)
    omega_label = axis_label("ω", "rad/s")

    def circles(ax, centres, radii, labels, styles):
        for cc, rr, lab, style in zip(centres, radii, labels, styles, strict=True):
            if np.isfinite(rr):
                ax.plot(
                    cc.real + rr * np.cos(theta),
                    cc.imag + rr * np.sin(theta),
                    label=lab,
                    **style,
                )

    fig, ax = subplots(columns=1, aspect=0.8)
    tpl.smith_chart(ax, resistances=(0,), reactances=())
    d = r["fig43"]
    # Eleven P values: a dark-to-light family, solid below P = 1, dashed above.
    shades = plt.cm.viridis(np.linspace(0.0, 0.85, d["P"].size))
    circles(
        ax,
        d["centre"],
        d["radius"],
        [f"P = {p:g} N·s/m" for p in d["P"]],
        [
            {"color": c, "ls": "-" if p < 1 else "--"}
            for c, p in zip(shades, d["P"], strict=True)
        ],
    )
    ax.set_xlim(-4, 4)
    ax.set_ylim(-4, 4)
    legend_outside(ax, where="right")
    w43 = format_number(r["omega"][-1])
    save(
        fig,
        "fig4_03_toc_oa_circles.png",
        f"Fig. 4.3: operator-affected environment stability (OA-ES) circles (4.12) of the "
        f"ideal TOC at ω = {w43} rad/s for P = "
        + ", ".join(f"{p:g}" for p in d["P"])
        + " N·s/m, with the unit passivity circle (grey).",
    )

    fig, ax = subplots(columns=2, aspect=0.5)
    tpl.smith_chart(ax, resistances=(0,), reactances=())
    d = r["fig44"]
    circles(
        ax,
        d["centre"],
        d["radius"],
        [f"P = {p:g} N·s/m" for p in d["P"]],
        [series(i) for i in range(d["P"].size)],
    )
    ax.plot(d["centre"].real, d["centre"].imag, "kx", label="circle centres")
    x = np.linspace(-1, 2, 10)
    c = r["noacc_constants"]
    ax.plot(
        x,
        c["slope"] * (x - 1),
        color="k",
        ls="--",
        lw=0.8,
        label=f"y = {c['slope']:.4f}(x − 1), eq. (4.15)",
    )
    tpl.plot_impedance_circle(
        ax,
        r["noacc_bias_damping"],
        color="0.3",
        ls=":",
        label=f"Be = {r['noacc_bias_damping']:.3f} N·s/m",
    )
    ax.set_xlim(-1, 2)
    ax.set_ylim(-1, 1)
    legend_outside(ax, where="right")
    save(
        fig,
        "fig4_04_noacc_oa_circles.png",
        "Fig. 4.4: smallest OA-ES circles (ω = 1000 rad/s) of TOC without acceleration for P = "
        + ", ".join(f"{p:g}" for p in d["P"])
        + " N·s/m; centres (×) on the line (4.15), and "
        "the impedance circle of the BIAS damping bound.",
    )

    fig, axs = subplots(1, 2, aspect=0.42)
    drawn = []
    for ax, key, title in (
        (axs[0], "pp_kc1", "(a) Kc = 1"),
        (axs[1], "pp_kc_max", "(b) Kc = 39.68"),
    ):
        tp = r["tp"][key]
        drawn.append(tpl.plot_stability_circles(ax, tp, every=max(1, tp.n_freq // 40)))
        ax.set_xlim(-3, 3)
        ax.set_ylim(-2, 2)
        ax.set_title(f"{title}, P = 0")
    fig.colorbar(drawn[-1], ax=axs, label=omega_label)
    save(
        fig,
        "fig4_05_pp_regions.png",
        f"Fig. 4.5: environment stability circles of the P–P law at P = 0 for (a) Kc = 1 and "
        f"(b) Kc = 39.68, at {len(drawn[0].get_paths())} of the {r['tp']['pp_kc1'].n_freq} grid "
        f"frequencies, ω = {format_range(drawn[0].get_array(), 'rad/s')} (colour).",
    )

    fig, ax = subplots(columns=1, aspect=0.75)
    p = r["fig46_P"]
    ax.plot(
        p,
        r["fig46_kc_1300_closed"],
        label="Cs = 1300 + 25000/s, closed form",
        **series(0),
    )
    ax.plot(
        p,
        r["fig46_kc_1300"],
        "o",
        color=series(0)["color"],
        ms=3,
        label="numeric (μe / Llewellyn on MSN+P)",
    )
    ax.plot(
        p,
        r["fig46_kc_300_closed"],
        label="Cs = 300 + 25000/s (§4.6 as printed)",
        **series(1),
    )
    ax.set_ylim(0, 60)
    ax.set_xlabel(axis_label("minimum operator damping P", "N·s/m"))
    ax.set_ylabel("maximum stabilising Kc")
    ax.grid(True)
    legend_outside(ax, where="below")
    save(
        fig,
        "fig4_06_kc_max.png",
        f"Fig. 4.6: largest absolutely stabilising Kc against the minimum operator damping "
        f"P = {format_range(p, 'N·s/m')}, closed form and numeric check.",
    )

    fig, axs = subplots(1, 2, aspect=0.4, sharey=True)
    d = r["fig47"]
    for ax, key, title in (
        (axs[0], "printed_db", "(a) eq. (4.16) as printed, Ze = 0"),
        (axs[1], "exact_db", "(b) exact Zin/Ze, Ze = 1000/s"),
    ):
        for i, (kc, y) in enumerate(zip(d["kc"], d[key], strict=True)):
            ax.semilogx(r["omega"], y, label=f"Kc = {kc:.4g}", **series(i))
        ax.set_title(title)
        ax.set_xlabel(omega_label)
        ax.grid(True)
    axs[0].set_ylabel(axis_label("|Zin/Ze|", "dB"))
    legend_outside(fig, handles=axs[0].get_lines(), where="right")
    save(
        fig,
        "fig4_07_transparency.png",
        "Fig. 4.7: transparency ratio |Zin/Ze| of the P–P law for Kc = "
        + ", ".join(f"{kc:.4g}" for kc in d["kc"])
        + f" over ω = {format_range(r['omega'], 'rad/s')}: (a) the printed (4.16) with Ze = 0, "
        "(b) the exact ratio of the network with Ze = 1000/s.",
    )
    return writer.figures


def reproduce(out_dir, *, quick=False, progress=print):
    """Registry entry: run, check the claims, draw the figures."""
    r = run(Ch4Config(), quick=quick, progress=progress)
    progress("figures")
    figs = figures(r, out_dir)
    results = {k: v for k, v in r.items() if k != "tp"}
    return ExperimentOutput(claims=claims(r), figures=figs, results=results)


def main(argv=None):
    """Run ch4 alone: ``python experiments/ch4_operator_circles.py --out out/ch4``."""
    experiment_main(reproduce, __doc__.splitlines()[0], "out/ch4", argv)


if __name__ == "__main__":
    main()
