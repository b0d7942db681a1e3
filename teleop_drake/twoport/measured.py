"""Measured two-ports: load (and write) hybrid, impedance or scattering data from CSV or Touchstone.

CSV format (UTF-8, comma-separated, ``#`` starts a comment line)::

    # parameter: h            one of h (eq. (2.7)), z (eq. (2.5)), s (eq. (2.10))
    # wave_impedance: 1.0     b in N·s/m (the reference of s; default 1)
    # provenance: free text   where the data came from
    omega,re11,im11,re12,im12,re21,im21,re22,im22
    0.1,1.234,-0.5,...

The first column is ``omega`` (rad/s) or ``frequency`` (Hz, converted by
2π); the eight others are the real and imaginary parts of the entries, row
major, in SI units (impedances N·s/m, admittances m/(N·s), force and velocity
gains dimensionless). Frequencies must be positive and strictly increasing.
A Touchstone file (``.s2p``, any format scikit-rf reads) is loaded through
:func:`~teleop_drake.twoport.interop.read_touchstone`.

Every analysis of the package then runs on the result (η, μ, circles, BIAS
bounds), on the measured frequency grid.
"""

import math
from pathlib import Path

import numpy as np

from .network import TwoPort, check_wave_impedance

__all__ = ["load_measured", "write_measured_csv"]

_PARAMETERS = ("h", "z", "s")
_ENTRIES = ("re11", "im11", "re12", "im12", "re21", "im21", "re22", "im22")
_FREQUENCY = {"omega": 1.0, "frequency": 2 * math.pi}


def _parse_header(lines, path):
    meta = {"parameter": "h", "wave_impedance": "1.0", "provenance": ""}
    body = []
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            key, sep, value = text[1:].partition(":")
            if sep and key.strip() in meta:
                meta[key.strip()] = value.strip()
            continue
        body.append((number, text))
    if not body:
        raise ValueError(f"{path}: no column header and no data rows")
    return meta, body


def load_measured(path):
    """Load a measured two-port from a CSV (module docstring) or Touchstone ``.s2p`` file.

    Parameters
    ----------
    path : str or pathlib.Path
        ``.csv`` (format above) or ``.s2p``.

    Returns
    -------
    TwoPort
        On the file's frequency grid (rad/s), with the file's wave impedance.

    Raises
    ------
    ValueError
        Unknown parameter, bad column header, a row with the wrong number of
        fields or a non-numeric/non-finite field (its line number is named),
        non-positive or non-increasing frequencies.
    """
    path = Path(path)
    if path.suffix.lower() == ".s2p":
        from .interop import read_touchstone

        return read_touchstone(path)
    meta, body = _parse_header(path.read_text(encoding="utf-8").splitlines(), path)
    parameter = meta["parameter"].lower()
    if parameter not in _PARAMETERS:
        raise ValueError(
            f"{path}: parameter must be one of {_PARAMETERS}; got {meta['parameter']!r}"
        )
    try:
        b = check_wave_impedance(float(meta["wave_impedance"]))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    number, header = body[0]
    columns = [c.strip().lower() for c in header.split(",")]
    if (
        len(columns) != 9
        or columns[0] not in _FREQUENCY
        or tuple(columns[1:]) != _ENTRIES
    ):
        raise ValueError(
            f"{path}:{number}: the column header must be 'omega' (rad/s) or 'frequency' (Hz) "
            f"followed by {','.join(_ENTRIES)}; got {header!r}"
        )
    rows = []
    for number, text in body[1:]:
        fields = text.split(",")
        if len(fields) != 9:
            raise ValueError(
                f"{path}:{number}: expected 9 comma-separated fields; got {len(fields)}"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ValueError(
                f"{path}:{number}: non-numeric field in {text!r}"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path}:{number}: NaN or infinite field in {text!r}")
        rows.append(values)
    if not rows:
        raise ValueError(f"{path}: no data rows")
    data = np.array(rows)
    omega = data[:, 0] * _FREQUENCY[columns[0]]
    if np.any(omega <= 0) or np.any(np.diff(omega) <= 0):
        raise ValueError(f"{path}: frequencies must be > 0 and strictly increasing")
    m = (data[:, 1::2] + 1j * data[:, 2::2]).reshape(-1, 2, 2)
    build = {
        "h": TwoPort.from_hybrid,
        "z": TwoPort.from_impedance,
        "s": TwoPort.from_scattering,
    }
    return build[parameter](omega, m, b)


def write_measured_csv(tp, path, parameter="h", provenance=""):
    """Write ``tp`` in the CSV format of :func:`load_measured` (``omega`` column, rad/s).

    Parameters
    ----------
    tp : TwoPort
    path : str or pathlib.Path
        Output file.
    parameter : {"h", "z", "s"}
        Which matrix to store (``s`` at ``tp.wave_impedance``).
    provenance : str
        One line stating where the data came from.

    Returns
    -------
    pathlib.Path
    """
    if parameter not in _PARAMETERS:
        raise ValueError(f"parameter must be one of {_PARAMETERS}; got {parameter!r}")
    if "\n" in provenance:
        raise ValueError("provenance must be a single line")
    m = {"h": tp.h, "z": tp.z if parameter == "z" else None, "s": tp.s}[parameter]
    lines = [
        f"# parameter: {parameter}",
        f"# wave_impedance: {tp.wave_impedance!r}",
        f"# provenance: {provenance}",
        "omega," + ",".join(_ENTRIES),
    ]
    flat = m.reshape(-1, 4)
    for w, row in zip(tp.omega, flat, strict=True):
        parts = [repr(float(w))]
        for v in row:
            parts += [repr(float(v.real)), repr(float(v.imag))]
        lines.append(",".join(parts))
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
