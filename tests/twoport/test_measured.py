"""Measured two-ports: the CSV loader, its error paths, and the whole analysis on a "measured" file.

``tests/data/measured_force_position.csv`` is synthesised (see
:func:`synthesise`): the force–position law on the Twin-Pantograph model
(5.24) with the gains (5.25), hybrid matrix on 120 log-spaced frequencies
0.1–1000 rad/s, each entry multiplied by ``1 + 0.005 (n1 + j n2)/√2`` with
``n1, n2`` standard normal from ``numpy.random.default_rng(13)`` — 0.5 %
complex measurement noise. The test regenerates it and checks the stored file.
"""

from pathlib import Path

import numpy as np
import pytest

from teleop_drake.twoport import (
    TransferFunction,
    force_position,
    four_channel_network,
    llewellyn_eta,
    max_stabilizing_stiffness,
    stability_circle,
    stability_mu,
)
from teleop_drake.twoport.measured import load_measured, write_measured_csv

DATA = Path(__file__).resolve().parents[1] / "data" / "measured_force_position.csv"
T = TransferFunction
PROVENANCE = (
    "synthesised: force_position on (5.24) with gains (5.25), h on "
    "logspace(-1, 3, 120) rad/s, each entry x (1 + 0.005 (n1 + j n2)/sqrt 2), "
    "numpy.random.default_rng(13)"
)


def model(omega):
    return four_channel_network(
        omega,
        force_position(
            T.mass_damper(0.28, 0.27),
            T.mass_damper(0.29, 0.38),
            T.pd(3.65, 28.1),
            T.pd(3.72, 29.3),
        ),
    )


def synthesise(path):
    omega = np.logspace(-1, 3, 120)
    rng = np.random.default_rng(13)
    noise = (
        rng.normal(size=(120, 2, 2)) + 1j * rng.normal(size=(120, 2, 2))
    ) / np.sqrt(2)
    tp = model(omega)
    noisy = type(tp)(omega, tp.h * (1 + 0.005 * noise))
    return write_measured_csv(noisy, path, "h", PROVENANCE)


def test_stored_file_is_the_stated_synthesis(tmp_path):
    fresh = load_measured(synthesise(tmp_path / "fresh.csv"))
    stored = load_measured(DATA)
    # repr() round-trips floats exactly; the model itself is elementwise numpy
    np.testing.assert_array_equal(stored.omega, fresh.omega)
    np.testing.assert_allclose(stored.h, fresh.h, rtol=1e-13)
    assert PROVENANCE in DATA.read_text(encoding="utf-8")


def test_analysis_on_measured_data_matches_the_model():
    meas = load_measured(DATA)
    exact = model(meas.omega)
    eta, eta0 = llewellyn_eta(meas), llewellyn_eta(exact)
    mu, mu0 = stability_mu(meas), stability_mu(exact)
    # 0.5 % entry noise moves η, μ by a few % at most (first-order propagation,
    # four noisy entries): verdicts far from the boundary are unchanged
    clear = np.abs(eta0 - 1) > 0.1
    assert np.array_equal((eta >= 1)[clear], (eta0 >= 1)[clear])
    assert np.all(np.abs(mu - mu0) <= 0.05 * np.abs(mu0) + 1e-3)
    c, c0 = stability_circle(meas), stability_circle(exact)
    assert c.centre.shape == c0.centre.shape == (120,)
    k = max_stabilizing_stiffness(meas, damping=(0.0, 10.0)).value
    k0 = max_stabilizing_stiffness(exact, damping=(0.0, 10.0)).value
    # K_max moves with the noise at the tangent frequency: within 5 %
    assert k == pytest.approx(k0, rel=0.05)


@pytest.mark.parametrize("parameter", ["h", "z", "s"])
def test_csv_round_trip(tmp_path, parameter):
    tp = model(np.logspace(-1, 3, 30)).with_wave_impedance(12.5)
    back = load_measured(
        write_measured_csv(tp, tmp_path / "x.csv", parameter, "unit test")
    )
    assert back.wave_impedance == 12.5
    # repr() is exact; z and s go through one 2×2 conversion each way
    np.testing.assert_allclose(back.h, tp.h, rtol=1e-9, atol=1e-12 * np.abs(tp.h).max())


def test_frequency_column_in_hz(tmp_path):
    p = tmp_path / "hz.csv"
    p.write_text(
        "frequency,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,0,0,0,0,1,0\n"
        "2,1,0,0.5,0,0.5,0,1,0\n",
        encoding="utf-8",
    )
    tp = load_measured(p)
    np.testing.assert_allclose(tp.omega, [2 * np.pi, 4 * np.pi], rtol=1e-15)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "# parameter: y\nomega,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,0,0,0,0,1,0\n",
            "parameter",
        ),
        ("omega,re11,im11\n1,1,0\n", "column header"),
        (
            "omega,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,0,0,0,0,1\n",
            r":2: expected 9",
        ),
        (
            "omega,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,0,0,x,0,1,0\n",
            r":2: non-numeric",
        ),
        (
            "omega,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,nan,0,0,0,1,0\n",
            r":2: NaN",
        ),
        (
            "omega,re11,im11,re12,im12,re21,im21,re22,im22\n2,1,0,0,0,0,0,1,0\n1,1,0,0,0,0,0,1,0\n",
            "increasing",
        ),
        (
            "# wave_impedance: -1\n"
            "omega,re11,im11,re12,im12,re21,im21,re22,im22\n1,1,0,0,0,0,0,1,0\n",
            "wave_impedance",
        ),
        ("# only a comment\n", "no column header"),
    ],
)
def test_bad_files(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=match):
        load_measured(p)
