"""Bridges to python-control, scikit-rf and Touchstone files (optional extra ``interop``).

The mechanical two-port is read as an electrical one with **force ~ voltage,
velocity ~ current** (the impedance analogy): port 1 has ``V1 = Fh``,
``I1 = Vh``, port 2 has ``V2 = Fe``, ``I2 = -Ve`` (current into the port), so
the hybrid matrix of eq. (2.7), ``[Fh; -Ve] = H [Vh; Fe]``, is the RF
h-matrix ``[V1; I2] = H [I1; V2]``, the waves of eqs. (2.8)–(2.10) are the
RF waves ``a = (V + Z0 I)/2√Z0``, ``b = (V - Z0 I)/2√Z0`` and the reference
impedance ``Z0`` is the wave impedance ``b`` (N·s/m). Frequencies are stored in
Hz by scikit-rf and Touchstone, ``f = ω / 2π``; this module converts.

python-control and scikit-rf are imported lazily: the core package does not
depend on them (``pip install teleop-drake[interop]``).
"""

import numpy as np

from .network import TwoPort, check_wave_impedance

__all__ = [
    "from_frd",
    "from_network",
    "read_touchstone",
    "to_frd",
    "to_network",
    "write_touchstone",
]


def _import(name):
    try:
        return __import__(name)
    except ImportError as err:  # pragma: no cover - the extra is installed in CI
        raise ImportError(
            f"{name} is needed for this conversion: pip install 'teleop-drake[interop]'"
        ) from err


def to_frd(tp):
    """The hybrid matrix as a python-control ``FrequencyResponseData``.

    Parameters
    ----------
    tp : TwoPort

    Returns
    -------
    control.FrequencyResponseData
        Inputs ``[Vh, Fe]``, outputs ``[Fh, -Ve]`` (eq. (2.7)); ``frdata`` of
        shape ``(2, 2, n_freq)`` (python-control keeps frequency last),
        ``omega`` in rad/s.
    """
    control = _import("control")
    if not isinstance(tp, TwoPort):
        raise TypeError(f"tp must be a TwoPort; got {type(tp).__name__}")
    return control.FrequencyResponseData(
        np.moveaxis(tp.h, 0, -1), tp.omega, inputs=["Vh", "Fe"], outputs=["Fh", "-Ve"]
    )


def from_frd(frd, wave_impedance=1.0):
    """A :class:`TwoPort` from a 2×2 ``FrequencyResponseData`` holding the hybrid matrix.

    Parameters
    ----------
    frd : control.FrequencyResponseData
        Two inputs ``[Vh, Fe]`` and two outputs ``[Fh, -Ve]``; ``omega`` in rad/s.
    wave_impedance : float
        ``b`` of the returned network (N·s/m).

    Returns
    -------
    TwoPort
    """
    control = _import("control")
    if not isinstance(frd, control.FrequencyResponseData):
        raise TypeError(
            f"frd must be a control.FrequencyResponseData; got {type(frd).__name__}"
        )
    data = np.asarray(frd.frdata)
    if data.shape[:2] != (2, 2):
        raise ValueError(
            f"frd must have 2 inputs and 2 outputs (a hybrid matrix); got {data.shape[:2]}"
        )
    return TwoPort.from_hybrid(
        np.asarray(frd.omega, float), np.moveaxis(data, -1, 0), wave_impedance
    )


def to_network(tp, name=None):
    """The network as a scikit-rf ``Network`` (S at ``Z0 = b``, frequency in Hz).

    Parameters
    ----------
    tp : TwoPort
    name : str or None
        The ``Network`` name (also the Touchstone file stem).

    Returns
    -------
    skrf.Network
        ``f = ω/2π`` Hz, ``s`` of shape ``(n_freq, 2, 2)``, ``z0 = b`` on both
        ports (module docstring for the force/voltage reading).
    """
    skrf = _import("skrf")
    if not isinstance(tp, TwoPort):
        raise TypeError(f"tp must be a TwoPort; got {type(tp).__name__}")
    freq = skrf.Frequency.from_f(tp.omega / (2 * np.pi), unit="hz")
    return skrf.Network(frequency=freq, s=tp.s, z0=tp.wave_impedance, name=name)


def from_network(network):
    """A :class:`TwoPort` from a 2-port scikit-rf ``Network`` with one real reference impedance.

    Parameters
    ----------
    network : skrf.Network
        ``f`` in Hz (> 0), ``z0`` real, positive and the same on both ports
        and at every frequency (it becomes the wave impedance ``b``).

    Returns
    -------
    TwoPort
    """
    skrf = _import("skrf")
    if not isinstance(network, skrf.Network):
        raise TypeError(f"network must be a skrf.Network; got {type(network).__name__}")
    if network.nports != 2:
        raise ValueError(f"network must have 2 ports; got {network.nports}")
    z0 = np.asarray(network.z0)
    if np.any(z0.imag != 0) or np.ptp(z0.real) > 1e-12 * np.max(np.abs(z0.real)):
        raise ValueError(
            "network.z0 must be one real reference impedance (the wave impedance b)"
        )
    b = check_wave_impedance(float(z0.real.flat[0]))
    return TwoPort.from_scattering(
        2 * np.pi * np.asarray(network.f, float), network.s, b
    )


def write_touchstone(tp, path):
    """Write ``tp`` as a Touchstone ``.s2p`` file (S, real/imaginary, ``R = b``, Hz).

    Parameters
    ----------
    tp : TwoPort
    path : str or pathlib.Path
        File name; ``.s2p`` is appended by scikit-rf when missing.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from pathlib import Path

    path = Path(path)
    stem = path.name[:-4] if path.suffix.lower() == ".s2p" else path.name
    to_network(tp, name=stem).write_touchstone(
        filename=stem, dir=str(path.parent or "."), form="ri", r_ref=tp.wave_impedance
    )
    return path.parent / f"{stem}.s2p"


def read_touchstone(path):
    """Read a 2-port Touchstone file into a :class:`TwoPort` (``b`` = its reference ``R``).

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.s2p`` file (any of S/Z/Y/H/G parameters and formats scikit-rf reads).

    Returns
    -------
    TwoPort
    """
    skrf = _import("skrf")
    return from_network(skrf.Network(str(path)))
