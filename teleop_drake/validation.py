"""Input validation shared by the Drake-side modules: clear errors naming the parameter."""

import math

__all__ = ["check_real"]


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
