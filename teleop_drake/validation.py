"""Input validation shared by the Drake-side modules: clear errors naming the parameter."""

import math

import numpy as np

__all__ = ["check_bool", "check_choice", "check_real"]


def check_real(name, value, *, low=None, strict=False, unit=""):
    """Return ``float(value)`` or raise ``ValueError`` naming ``name`` and the accepted range.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check.
    low : float or None
        Lower bound (inclusive unless ``strict``).
    strict : bool
        Exclude ``low`` itself.
    unit : str
        Unit shown in the message.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a real number ({unit}); got {value!r}"
        ) from None
    if not math.isfinite(v) or (low is not None and (v < low or (strict and v == low))):
        rng = (
            "" if low is None else (f" and > {low:g}" if strict else f" and ≥ {low:g}")
        )
        raise ValueError(f"{name} must be finite{rng} ({unit}); got {value!r}")
    return v


def check_bool(name, value):
    """Return ``bool(value)`` for a bool or ``numpy.bool_``; else ``TypeError`` naming ``name``.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check (``0`` and ``1`` are refused: a flag is a bool).
    """
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool; got {value!r}")
    return bool(value)


def check_choice(name, value, choices):
    """Return ``value`` if it is one of ``choices``; ``ValueError`` naming ``name`` and them else.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
        The value to check.
    choices : tuple
        The accepted values.
    """
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}; got {value!r}")
    return value
