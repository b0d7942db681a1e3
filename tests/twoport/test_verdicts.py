"""Verdicts users can trust: Llewellyn's conditions complete, BIAS independent of b and units."""

import numpy as np
import pytest

from teleop_drake.twoport import (
    ImpedanceBox,
    TransferFunction,
    TwoPort,
    absolutely_stable,
    force_position,
    four_channel_network,
    input_impedance,
    is_bias,
    llewellyn_eta,
    max_stabilizing_stiffness,
    min_bias_damping,
    robust_stability_parameter,
    transparency_optimized,
)

T = TransferFunction
OMEGA = np.logspace(-1, 3, 400)


def fp_network(scale=1.0, wave_impedance=1.0):
    """Force–position law on (5.24)–(5.25) with every impedance multiplied by ``scale``."""
    zm, zs = (
        T.mass_damper(0.28 * scale, 0.27 * scale),
        T.mass_damper(0.29 * scale, 0.38 * scale),
    )
    arch = force_position(
        zm, zs, T.pd(3.65 * scale, 28.1 * scale), T.pd(3.72 * scale, 29.3 * scale)
    )
    return four_channel_network(OMEGA, arch, wave_impedance)


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 100.0, 1e4])
@pytest.mark.parametrize("wave_impedance", [1e-4, 1.0, 1e4])
def test_bias_bounds_invariant_to_impedance_scaling(scale, wave_impedance):
    """Scaling every impedance (network and box) by c scales K_max and B_min by c.

    The reference is the unscaled network at b = 1. Tolerance 1e-9 relative (the
    issue's bound): the bisection stops at 1e-10 and the normalised Γ picture
    is the same up to round-off in the ×c products.
    """
    ref = max_stabilizing_stiffness(fp_network(), damping=(0.0, 10.0))
    got = max_stabilizing_stiffness(
        fp_network(scale, wave_impedance),
        damping=(0.0, 10.0 * scale),
        limit=1e9 * scale,
    )
    assert got.value / scale == pytest.approx(ref.value, rel=1e-9)
    assert got.omega_critical == ref.omega_critical
    toc = transparency_optimized(
        T.mass_damper(0.28, 0.27),
        T.mass_damper(0.29, 0.38),
        T.pd(3.65, 28.1),
        T.pd(3.72, 29.3),
        acceleration=False,
    )
    ref_b = min_bias_damping(four_channel_network(OMEGA, toc))
    scaled = transparency_optimized(
        T.mass_damper(0.28 * scale, 0.27 * scale),
        T.mass_damper(0.29 * scale, 0.38 * scale),
        T.pd(3.65 * scale, 28.1 * scale),
        T.pd(3.72 * scale, 29.3 * scale),
        acceleration=False,
    )
    got_b = min_bias_damping(
        four_channel_network(OMEGA, scaled, wave_impedance), limit=1e6 * scale
    )
    assert got_b.value / scale == pytest.approx(ref_b.value, rel=1e-9)


def test_is_bias_verdict_independent_of_wave_impedance():
    k = max_stabilizing_stiffness(fp_network(), damping=(0.0, 10.0)).value
    for b in (1e-4, 1.0, 1e4):
        tp = fp_network(wave_impedance=b)
        assert is_bias(tp, ImpedanceBox((0.0, 10.0), (0.0, k)))
        assert not is_bias(tp, ImpedanceBox((0.0, 10.0), (0.0, k * (1 + 1e-6))))


def test_absolutely_stable_passive_and_active():
    passive = TwoPort.from_scattering(
        OMEGA, 0.5 * np.tile(np.eye(2, dtype=complex), (OMEGA.size, 1, 1))
    )
    v = absolutely_stable(passive)
    assert v and v.stable and v.reason == "" and v.per_frequency.all()
    fp = absolutely_stable(fp_network())
    assert not fp and ("η < 1" in fp.reason or "Re h" in fp.reason)
    # condition 3 agrees with η ≥ 1 where both conditions 1–2 hold
    tp = fp_network()
    eta = llewellyn_eta(tp)
    ok12 = (fp.re_h11 >= 0) & (fp.re_h22 >= 0)
    assert np.array_equal((fp.margin >= 0)[ok12], (eta >= 1)[ok12])


def test_absolutely_stable_boundary_flips():
    """η = 1 exactly is stable; Re h22 = -1e-6 relative is not."""
    w = np.array([1.0, 2.0])
    h = np.empty((2, 2, 2), complex)
    h[:, 0, 0], h[:, 1, 1] = 1.0, 1.0
    h[:, 0, 1], h[:, 1, 0] = 1.0, 1.0  # 2·1·1 - 1 - 1 = 0: η = 1
    assert absolutely_stable(TwoPort(w, h))
    h2 = h.copy()
    h2[1, 1, 1] = -1e-6 + 1j
    v = absolutely_stable(TwoPort(w, h2))
    assert not v and v.reason.startswith("Re h22 < 0") and "ω = 2" in v.reason
    assert v.per_frequency.tolist() == [True, False]
    h3 = h.copy()
    h3[0, 0, 1] = 1.0 + 1e-6  # margin -1e-6·2: η just below 1
    assert not absolutely_stable(TwoPort(w, h3))


def test_absolutely_stable_where_z_does_not_exist():
    """TOC has h22 = 0: Z is unavailable but the verdict exists (condition 2 on the boundary)."""
    toc = transparency_optimized(
        T.mass_damper(0.28, 0.27),
        T.mass_damper(0.29, 0.38),
        T.pd(3.65, 28.1),
        T.pd(3.72, 29.3),
    )
    tp = four_channel_network(OMEGA, toc)
    with pytest.raises(ValueError):
        _ = tp.z
    v = absolutely_stable(tp)
    assert isinstance(v.stable, bool) and v.re_h22.shape == (OMEGA.size,)


def test_nan_environment_rejected():
    tp = fp_network()
    ze = np.full(OMEGA.size, 100.0 + 0j)
    ze[3] = np.nan
    with pytest.raises(ValueError, match="z_e contains NaN"):
        input_impedance(tp, ze)
    with pytest.raises(ValueError, match="z_e contains NaN"):
        robust_stability_parameter(tp, ze)
    # inf is still the open circuit
    assert np.all(np.isfinite(input_impedance(tp, np.full(OMEGA.size, np.inf))))
