"""Round trips to python-control, scikit-rf and Touchstone; cross-checks against scikit-rf."""

import numpy as np
import pytest
from twoport_helpers import EPS, conversion_condition

from teleop_drake.twoport import (
    TransferFunction,
    force_position,
    four_channel_network,
    interop,
    stability_circle,
    stability_mu,
    transparency_optimized,
)

control = pytest.importorskip("control")
skrf = pytest.importorskip("skrf")

T = TransferFunction
ZM, ZS = T.mass_damper(0.28, 0.27), T.mass_damper(0.29, 0.38)  # (5.24)
CM, CS = T.pd(3.65, 28.1), T.pd(3.72, 29.3)  # (5.25)
OMEGA = np.logspace(-1, 3, 200)
NETWORKS = {
    "force-position": force_position(ZM, ZS, CM, CS),
    "TOC without acceleration": transparency_optimized(
        ZM, ZS, CM, CS, acceleration=False
    ),
    "TOC, Td = 0.1 s": transparency_optimized(ZM, ZS, CM, CS, delay=0.1),
}


@pytest.fixture(params=list(NETWORKS), ids=list(NETWORKS))
def tp(request):
    return four_channel_network(OMEGA, NETWORKS[request.param], wave_impedance=1.0)


def test_transfer_function_to_and_from_control():
    g = T([0.5, 5.0, 200.0], [1.0, 0.0])
    sys = g.to_control()
    s = 1j * OMEGA
    # same polynomial ratio evaluated two ways: a few ulps of |G|
    np.testing.assert_allclose(sys(s), g(s), rtol=1e-14)
    back = T.from_control(sys)
    np.testing.assert_array_equal(back.num, g.num)
    np.testing.assert_array_equal(back.den, g.den)
    np.testing.assert_allclose(
        np.sort_complex(g.zeros()), np.sort_complex(sys.zeros()), rtol=1e-12
    )
    np.testing.assert_allclose(g.poles(), [0.0])
    assert T.constant(0.0).zeros().size == 0
    with pytest.raises(ValueError, match="continuous"):
        T.from_control(control.tf([1.0], [1.0, 0.5], 0.01))
    with pytest.raises(TypeError, match="SISO"):
        T.from_control(control.tf([[[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]]]))


def test_frd_round_trip(tp):
    frd = interop.to_frd(tp)
    assert frd.ninputs == frd.noutputs == 2
    back = interop.from_frd(frd, tp.wave_impedance)
    np.testing.assert_array_equal(back.omega, tp.omega)
    np.testing.assert_array_equal(back.h, tp.h)
    # python-control evaluates its FRD at the stored frequencies: the same h
    np.testing.assert_allclose(
        np.moveaxis(frd(1j * OMEGA[:3]), -1, 0), tp.h[:3], rtol=1e-14
    )


@pytest.mark.parametrize("b", [1.0, 37.5])
def test_network_round_trip_and_h_convention(tp, b):
    tpb = tp.with_wave_impedance(b)
    net = interop.to_network(tpb)
    np.testing.assert_allclose(net.f, OMEGA / (2 * np.pi), rtol=1e-15)
    # scikit-rf's own s→h conversion gives our hybrid matrix: force ~ voltage,
    # velocity ~ current. Tolerance: 100 eps times the round-off amplification
    # of the H ↔ S solves (large for TOC without acceleration, h22 = 0, |S| ≈ 1).
    tol = 100 * EPS * conversion_condition(tpb)[:, None, None] * np.abs(tpb.h).max()
    if np.all(np.abs(tpb.h[:, 1, 1]) > 0):
        # (skrf converts s → z → h; z does not exist for TOC without acceleration,
        # h22 ≡ 0, and its detour loses ~1e-5 there, so that network is skipped)
        assert np.all(np.abs(net.h - tpb.h) <= tol)
    back = interop.from_network(net)
    assert back.wave_impedance == b
    assert np.all(np.abs(back.h - tpb.h) <= tol)


def test_touchstone_round_trip(tp, tmp_path):
    path = interop.write_touchstone(tp.with_wave_impedance(50.0), tmp_path / "fp.s2p")
    assert path.exists() and path.suffix == ".s2p"
    back = interop.read_touchstone(path)
    assert back.wave_impedance == 50.0
    # scikit-rf writes 'ri' with repr precision: exact to round-off in S
    np.testing.assert_allclose(
        back.s, tp.with_wave_impedance(50.0).s, rtol=1e-12, atol=1e-15
    )
    np.testing.assert_allclose(back.omega, OMEGA, rtol=1e-12)


def test_stability_circle_and_mu_agree_with_scikit_rf(tp):
    """skrf's load circle (target port 1) is our environment circle at z0 = 1."""
    net = interop.to_network(tp)
    c = stability_circle(tp, "environment")
    loci = net.stability_circle(target_port=1, npoints=7)  # shape (7, n_freq)
    finite = np.isfinite(c.radius) & (c.radius < 1e6)
    dist = np.abs(loci[:, finite] - c.centre[finite])
    np.testing.assert_allclose(
        dist, np.broadcast_to(c.radius[finite], dist.shape), rtol=1e-9
    )
    # Edwards–Sinsky μ > 1  ⇔  Rollett K > 1 and |Δ| < 1 (skrf's `stability` is K)
    mu = stability_mu(tp)
    k = net.stability
    delta = np.abs(np.linalg.det(net.s))
    clear = (
        (np.abs(mu - 1) > 1e-9) & (np.abs(k - 1) > 1e-9) & (np.abs(delta - 1) > 1e-9)
    )
    np.testing.assert_array_equal((mu > 1)[clear], ((k > 1) & (delta < 1))[clear])


def test_twoport_methods_delegate(tp):
    # ω → f = ω/2π → 2π f: a few ulps
    np.testing.assert_allclose(
        type(tp).from_network(tp.to_network()).omega, tp.omega, rtol=1e-15
    )
    np.testing.assert_array_equal(type(tp).from_frd(tp.to_frd()).h, tp.h)


def test_interop_errors():
    with pytest.raises(TypeError):
        interop.to_network("not a network")
    net = skrf.Network(
        frequency=skrf.Frequency(1, 2, 3, unit="hz"),
        s=np.zeros((3, 2, 2)),
        z0=[[50.0, 75.0]] * 3,
    )
    with pytest.raises(ValueError, match="z0"):
        interop.from_network(net)
    one_port = skrf.Network(
        frequency=skrf.Frequency(1, 2, 3, unit="hz"), s=np.zeros((3, 1, 1))
    )
    with pytest.raises(ValueError, match="2 ports"):
        interop.from_network(one_port)
