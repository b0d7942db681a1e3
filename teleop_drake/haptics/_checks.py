"""Argument checks shared by the ch. 6 bounds and printed forms (private)."""

import numpy as np

# ω may exceed π/T by this relative amount (rounding of ``np.pi / time_step``).
NYQUIST_SLACK = 1e-12


def check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}; got {value!r}")
    return value


def check_period(time_step):
    try:
        t = float(time_step)
    except (TypeError, ValueError):
        raise ValueError(
            f"time_step must be a finite sampling period > 0 s; got {time_step!r}"
        ) from None
    if not np.isfinite(t) or t <= 0.0:
        raise ValueError(
            f"time_step must be a finite sampling period > 0 s; got {time_step!r}"
        )
    return t


def check_nonnegative(name, value, unit):
    v = np.asarray(value, dtype=float)
    bad = ~(np.isfinite(v) & (v >= 0.0))
    if np.any(bad):
        raise ValueError(
            f"{name} must be finite and ≥ 0 {unit} (a passive wall); "
            f"got {float(v[bad].flat[0])!r}"
        )
    return v


def check_omega(omega, time_step):
    w = np.asarray(omega, dtype=float)
    if w.size == 0:
        raise ValueError("omega must be non-empty (rad/s)")
    nyquist = np.pi / time_step
    bad = ~(np.isfinite(w) & (w > 0.0) & (w <= nyquist * (1.0 + NYQUIST_SLACK)))
    if np.any(bad):
        raise ValueError(
            f"omega must lie in (0, π/time_step] = (0, {nyquist:.6g}] rad/s; "
            f"got {float(w[bad].flat[0])!r}"
        )
    return w


def sample_angle(omega, time_step):
    """``θ = ωT`` clipped to π (undoes the Nyquist rounding slack)."""
    return np.minimum(omega * time_step, np.pi)


def check_scalar_wall(stiffness, damping, time_step):
    t = check_period(time_step)
    k = check_nonnegative("stiffness", stiffness, "N/m")
    b = check_nonnegative("damping", damping, "N·s/m")
    if k.ndim or b.ndim:
        raise ValueError("stiffness and damping must be scalars here")
    return float(k), float(b), t
