"""The four-channel (extended Lawrence) architecture in the frequency domain.

Blocks are rational transfer functions in ``s`` (coefficient arrays, highest
power first, as :func:`numpy.polyval`). ``Cm`` and ``Cs`` act on velocity, so
``29.4 + 630/s`` is a PD position controller with ``kd = 29.4 N·s/m`` and
``kp = 630 N/m``.

Sign convention (the one that reproduces eq. (2.24), the TOC law (2.25) and
eqs. (5.1)–(5.4); the printed eq. (2.23) has the signs of C1, C3 and C5
flipped)::

    Zm Vh =  Fh + um,   um = -Cm Vh + C6 Fh - C4 e^{-sTd} Ve - C2 e^{-sTd} Fe   (2.3), (2.22)
    Zs Ve = -Fe + us,   us = -Cs Ve - C5 Fe + C1 e^{-sTd} Vh + C3 e^{-sTd} Fh   (2.4)

which give, with ``Zcm = Zm + Cm``, ``Zcs = Zs + Cs``, ``C51 = 1 + C5``,
``C61 = 1 + C6``, ``E = e^{-sTd}`` and ``Den = C61 Zcs - C3 C4 E²``::

    H = 1/Den [[Zcm Zcs + C1 C4 E²,  E (C2 Zcs - C4 C51)],
               [-E (C3 Zcm + C1 C61), C51 C61 - C2 C3 E²]]

whose ``h12``/``h21`` numerators are α and β of eq. (5.2).
"""

import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from .network import TwoPort, check_omega

__all__ = [
    "BLOCKS",
    "FourChannel",
    "TransferFunction",
    "delay_robust_toc",
    "delay_robust_toc_nonideal",
    "force_position",
    "four_channel_network",
    "position_position",
    "transparency_optimized",
]


def _as_coeffs(name, c):
    a = np.atleast_1d(np.asarray(c, dtype=float))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a non-empty 1-D array of finite coefficients")
    a = np.trim_zeros(a, "f")
    return a if a.size else np.zeros(1)


@dataclass(init=False, eq=False, repr=False)
class TransferFunction:
    """Rational transfer function ``num(s) / den(s)``.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power first (``numpy.polyval``
        order). ``TransferFunction([29.4, 630], [1, 0])`` is ``29.4 + 630/s``.

    Notes
    -----
    The fields ``num`` and ``den`` are what ``pydrake.common.yaml`` writes
    and reads (``{num: [29.4, 630.0], den: [1.0, 0.0]}``); every assignment
    is checked (finite coefficients, ``den`` not zero), so a loaded value is
    valid. Two transfer functions are equal when their coefficients,
    normalised by the leading denominator coefficient, are equal.
    """

    num: list[float]
    den: list[float]

    def __init__(self, num=(0.0,), den=(1.0,)):
        self.num = num
        self.den = den

    def __setattr__(self, name, value):
        if name in ("num", "den"):
            value = _as_coeffs(name, value)
            if name == "den" and not np.any(value):
                raise ValueError("den must not be the zero polynomial")
        object.__setattr__(self, name, value)

    def __eq__(self, other):
        if not isinstance(other, TransferFunction):
            return NotImplemented
        a, b = self.den[0], other.den[0]
        return np.array_equal(self.num / a, other.num / b) and np.array_equal(
            self.den / a, other.den / b
        )

    __hash__ = None

    @classmethod
    def pd(cls, kd, kp):
        """Velocity-input PD position controller ``kd + kp/s`` (N·s/m, N/m).

        ``kp = 0`` is the static gain ``kd``: no cancelling pole–zero pair at
        ``s = 0`` (which would add an unobservable integrator to a realisation).
        """
        return cls([kd]) if kp == 0 else cls([kd, kp], [1.0, 0.0])

    @classmethod
    def mass_damper(cls, mass, damping=0.0):
        """Manipulator impedance ``M s + B`` (kg, N·s/m), e.g. eq. (5.24)."""
        return cls([mass, damping])

    @classmethod
    def constant(cls, value):
        """Static gain."""
        return cls([value])

    def __call__(self, s):
        """Evaluate at complex frequencies ``s`` (any shape)."""
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    @staticmethod
    def _lift(other):
        if isinstance(other, TransferFunction):
            return other
        if isinstance(other, numbers.Real):
            return TransferFunction([float(other)])
        return NotImplemented

    def __add__(self, other):
        o = self._lift(other)
        if o is NotImplemented:
            return o
        return TransferFunction(
            np.polyadd(np.polymul(self.num, o.den), np.polymul(o.num, self.den)),
            np.polymul(self.den, o.den),
        )

    __radd__ = __add__

    def __neg__(self):
        return TransferFunction(-self.num, self.den)

    def __sub__(self, other):
        o = self._lift(other)
        if o is NotImplemented:
            return o
        return self + (-o)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        o = self._lift(other)
        if o is NotImplemented:
            return o
        return TransferFunction(
            np.polymul(self.num, o.num), np.polymul(self.den, o.den)
        )

    __rmul__ = __mul__

    def __truediv__(self, other):
        o = self._lift(other)
        if o is NotImplemented:
            return o
        if not np.any(o.num):
            raise ZeroDivisionError("division by the zero transfer function")
        return TransferFunction(
            np.polymul(self.num, o.den), np.polymul(self.den, o.num)
        )

    def poles(self):
        """Roots of ``den`` (rad/s), as :func:`numpy.roots`."""
        return np.roots(self.den)

    def zeros(self):
        """Roots of ``num`` (rad/s), as :func:`numpy.roots`; empty for a zero or constant."""
        return np.roots(self.num) if np.any(self.num) else np.zeros(0, complex)

    def to_control(self):
        """The same rational function as a python-control ``TransferFunction``.

        Needs the ``interop`` extra.
        """
        import control

        return control.tf(self.num, self.den)

    @classmethod
    def from_control(cls, sys):
        """From a SISO continuous-time python-control ``TransferFunction`` (``sys.dt`` 0)."""
        import control

        if (
            not isinstance(sys, control.TransferFunction)
            or sys.ninputs != 1
            or sys.noutputs != 1
        ):
            raise TypeError(f"sys must be a SISO control.TransferFunction; got {sys!r}")
        if sys.dt not in (0, None):
            raise ValueError(
                f"sys must be continuous-time (dt = 0); got dt = {sys.dt!r}"
            )
        return cls(np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float))

    def __repr__(self):
        return f"TransferFunction(num={self.num.tolist()}, den={self.den.tolist()})"


def as_transfer_function(name, value):
    """``value`` as a :class:`TransferFunction` (a finite number is a constant).

    Raises TypeError naming ``name`` for anything else.
    """
    if isinstance(value, TransferFunction):
        return value
    if isinstance(value, numbers.Real) and np.isfinite(value):
        return TransferFunction.constant(float(value))
    raise TypeError(
        f"{name} must be a TransferFunction or a finite number; got {value!r}"
    )


_ZERO = TransferFunction.constant(0.0)


def _zero():
    return TransferFunction.constant(0.0)


BLOCKS = ("zm", "zs", "cm", "cs", "c1", "c2", "c3", "c4", "c5", "c6")
"""The transfer-function fields of :class:`FourChannel`, in order."""


@dataclass(eq=False, repr=False)
class FourChannel:
    """A four-channel bilateral controller with its master and slave (fig. 2.3).

    Attributes
    ----------
    zm, zs : TransferFunction
        Master and slave impedances (e.g. ``0.7 s``), N·s/m.
    cm, cs : TransferFunction
        Local velocity-input position controllers (e.g. ``29.4 + 630/s``).
    c1, c2, c3, c4 : TransferFunction
        ``c1``: master velocity → slave; ``c2``: environment force → master;
        ``c3``: operator force → slave; ``c4``: slave velocity → master.
    c5, c6 : TransferFunction
        Slave and master local force feedback.

        A number given for any block is stored as the static gain
        ``TransferFunction.constant(value)``.
    delay : float
        One-way communication delay ``Td`` in s (≥ 0).
    name : str
        Label for plots and reports.

    Notes
    -----
    Equality is by blocks and delay, not by ``name``: a hand-built
    architecture equal to a preset is that preset. Every field has a default
    (zero blocks) so that ``pydrake.common.yaml.yaml_load_typed`` can build
    one; the consumers validate the blocks.
    """

    zm: TransferFunction = field(default_factory=_zero)
    zs: TransferFunction = field(default_factory=_zero)
    cm: TransferFunction = field(default_factory=_zero)
    cs: TransferFunction = field(default_factory=_zero)
    c1: TransferFunction = field(default_factory=_zero)
    c2: TransferFunction = field(default_factory=_zero)
    c3: TransferFunction = field(default_factory=_zero)
    c4: TransferFunction = field(default_factory=_zero)
    c5: TransferFunction = field(default_factory=_zero)
    c6: TransferFunction = field(default_factory=_zero)
    delay: float = 0.0
    name: str = "four-channel"

    def __post_init__(self):
        # numbers are static gains: store every block as a TransferFunction
        for key in BLOCKS:
            object.__setattr__(self, key, as_transfer_function(key, getattr(self, key)))

    def __eq__(self, other):
        if not isinstance(other, FourChannel):
            return NotImplemented
        return self.delay == other.delay and all(
            getattr(self, k) == getattr(other, k) for k in BLOCKS
        )

    def __repr__(self):
        """Name, delay and the non-zero blocks (the blocks themselves are the fields)."""
        nonzero = [k for k in BLOCKS if np.any(getattr(getattr(self, k), "num", 1.0))]
        return (
            f"<FourChannel {self.name!r}: delay {self.delay!r} s, "
            f"non-zero blocks {' '.join(nonzero) or 'none'}>"
        )

    def with_delay(self, delay):
        """Copy with another one-way delay ``Td`` (s)."""
        return replace(self, delay=delay)


def four_channel_network(omega, arch, wave_impedance=1.0):
    """Hybrid two-port of a four-channel architecture (module docstring; eqs. (5.1)–(5.4)).

    Parameters
    ----------
    omega : array_like, shape (n_freq,)
        Frequencies in rad/s (> 0).
    arch : FourChannel
    wave_impedance : float
        ``b`` in N·s/m for the scattering representation.

    Returns
    -------
    TwoPort
    """
    w = check_omega(omega)
    if not isinstance(arch, FourChannel):
        raise TypeError(f"arch must be a FourChannel; got {type(arch).__name__}")
    td = float(arch.delay)
    if not np.isfinite(td) or td < 0:
        raise ValueError(f"delay must be a finite time ≥ 0 s; got {arch.delay!r}")
    s = 1j * w
    blocks = {}
    for key in BLOCKS:
        blocks[key] = as_transfer_function(key, getattr(arch, key))(s)
    zcm = blocks["zm"] + blocks["cm"]
    zcs = blocks["zs"] + blocks["cs"]
    c1, c2, c3, c4 = blocks["c1"], blocks["c2"], blocks["c3"], blocks["c4"]
    c51, c61 = 1 + blocks["c5"], 1 + blocks["c6"]
    e = np.exp(-s * td)
    den = c61 * zcs - c3 * c4 * e**2
    if np.any(den == 0):
        raise ValueError(
            "the hybrid matrix does not exist: C61 Zcs - C3 C4 e^{-2sTd} = 0"
        )
    h = np.empty((w.size, 2, 2), dtype=complex)
    h[:, 0, 0] = zcm * zcs + c1 * c4 * e**2
    h[:, 0, 1] = e * (c2 * zcs - c4 * c51)
    h[:, 1, 0] = -e * (c3 * zcm + c1 * c61)
    h[:, 1, 1] = c51 * c61 - c2 * c3 * e**2
    h /= den[:, np.newaxis, np.newaxis]
    return TwoPort.from_hybrid(w, h, wave_impedance)


def transparency_optimized(
    zm, zs, cm, cs, *, acceleration=True, c5=0.0, c6=0.0, delay=0.0
):
    """Transparency-optimised control (TOC), eq. (2.25) / §3.7.1.

    With acceleration: ``C1 = Zs + Cs``, ``C4 = -(Zm + Cm)``; without (Lawrence's
    practical form): ``C1 = Cs``, ``C4 = -Cm``. Always ``C2 = 1 + C6``,
    ``C3 = 1 + C5``.

    Parameters
    ----------
    zm, zs : TransferFunction or float
        Master and slave impedances (N·s/m).
    cm, cs : TransferFunction or float
        Local PD position controllers acting on velocity.
    acceleration : bool
        Transmit acceleration (the ideal law) or not.
    c5, c6 : TransferFunction or float
        Local force feedback gains (default 0).
    delay : float
        One-way delay ``Td`` in s.

    Returns
    -------
    FourChannel
    """
    zm, zs, cm, cs = (
        as_transfer_function(n, v)
        for n, v in (("zm", zm), ("zs", zs), ("cm", cm), ("cs", cs))
    )
    c5, c6 = as_transfer_function("c5", c5), as_transfer_function("c6", c6)
    c1 = zs + cs if acceleration else cs
    c4 = -(zm + cm) if acceleration else -cm
    return FourChannel(
        zm,
        zs,
        cm,
        cs,
        c1=c1,
        c2=1 + c6,
        c3=1 + c5,
        c4=c4,
        c5=c5,
        c6=c6,
        delay=delay,
        name="TOC" if acceleration else "TOC without acceleration",
    )


def force_position(zm, zs, cm, cs, *, delay=0.0):
    """Force–position architecture, §3.7.2: TOC without acceleration with ``C3 = C4 = 0``.

    ``C1 = Cs`` (master velocity to the slave), ``C2 = 1`` (environment force
    to the master), ``C5 = C6 = 0``. Parameters ``zm, zs, cm, cs, delay`` as in
    :func:`transparency_optimized`.
    """
    arch = transparency_optimized(zm, zs, cm, cs, acceleration=False, delay=delay)
    return replace(arch, c3=_ZERO, c4=_ZERO, name="force-position")


def position_position(zm, zs, cm, cs, *, delay=0.0):
    """Position–position architecture (§2.5.1, §4.6): ``C1 = Cs``, ``C4 = -Cm``, no force channels.

    Parameters ``zm, zs, cm, cs, delay`` as in :func:`transparency_optimized`.
    """
    arch = transparency_optimized(zm, zs, cm, cs, acceleration=False, delay=delay)
    return replace(arch, c2=_ZERO, c3=_ZERO, name="position-position")


def delay_robust_toc(zm, zs, cm, cs, *, delay=0.0):
    """Nominally transparent, delay-robust TOC, eqs. (5.9) + (5.14).

    ``C1 = C3 = Zcs``, ``C2 = -C4 = Zcm``, hence ``C5 = Zcs - 1``,
    ``C6 = Zcm - 1``; gives ``Γin = Γe e^{-2 s Td}`` (eq. (5.17)). Parameters
    ``zm, zs, cm, cs, delay`` as in :func:`transparency_optimized`.
    """
    zm, zs, cm, cs = (
        as_transfer_function(n, v)
        for n, v in (("zm", zm), ("zs", zs), ("cm", cm), ("cs", cs))
    )
    zcm, zcs = zm + cm, zs + cs
    return FourChannel(
        zm,
        zs,
        cm,
        cs,
        c1=zcs,
        c2=zcm,
        c3=zcs,
        c4=-zcm,
        c5=zcs - 1,
        c6=zcm - 1,
        delay=delay,
        name="delay-robust TOC",
    )


def delay_robust_toc_nonideal(zm, zs, cm, cs, *, delay=0.0):
    """Delay-robust TOC without derivative terms, eq. (5.23).

    ``C1 = C3 = C51 = Cs``, ``C2 = -C4 = C61 = Cm``. Parameters
    ``zm, zs, cm, cs, delay`` as in :func:`transparency_optimized`.
    """
    zm, zs, cm, cs = (
        as_transfer_function(n, v)
        for n, v in (("zm", zm), ("zs", zs), ("cm", cm), ("cs", cs))
    )
    return FourChannel(
        zm,
        zs,
        cm,
        cs,
        c1=cs,
        c2=cm,
        c3=cs,
        c4=-cm,
        c5=cs - 1,
        c6=cm - 1,
        delay=delay,
        name="delay-robust TOC (non-ideal, (5.23))",
    )
