"""Monte Carlo spec: stability of a sampled-data haptic wall.

A device of mass ``m`` and viscous damping ``b`` (``1 / (m s² + b s)``) touches
a virtual wall rendered at ``T = 1 ms``: the position is sampled, the wall
force is the backward-difference law

.. math:: F_k = -H(z)\\,x_k, \\qquad H(z) = K + B\\,\\frac{1 - z^{-1}}{T},

and a zero-order hold applies ``F_k`` over ``[kT, (k+1)T)``. Each sample draws
``m ∈ [0.2, 2] kg``, ``b ∈ [0, 4] N·s/m``, ``K ∈ [1e3, 3e4] N/m`` and
``B ∈ [−5, 20] N·s/m`` uniformly and gives two verdicts:

* **eigenvalue**: the spectral radius of the exact ZOH-discretised closed loop
  (:func:`haptic_wall_closed_loop`, the loop of :mod:`teleop_drake.haptics.loop`
  with the device's discretisation in closed form, vectorised) is below 1;
* **simulation**: the haptic rendering diagram
  (:func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`,
  released device, position-sampled BD wall) run for 2 s from
  ``x = 0, v = 0.1 m/s`` ends with less energy than it started with
  (:meth:`HapticWallSpec.evaluate`).

Use ``"teleop_drake.montecarlo_examples:HAPTIC_WALL"`` (both verdicts and
their agreement), ``…:HAPTIC_WALL_EIGENVALUE`` or ``…:HAPTIC_WALL_SIMULATION``
as the SPEC of ``teleop-drake montecarlo``.
"""

import math
from dataclasses import dataclass

import numpy as np

from teleop_drake.diagrams.haptic_rendering import (
    HapticRenderingConfig,
    MakeHapticRenderingDiagram,
    MakeHapticSimulator,
)
from teleop_drake.haptics.loop import (
    closed_loop_increment,
    radius_minus_one,
    released_zoh_increment,
    sampled_output,
)
from teleop_drake.haptics.wall import wall_coefficients

__all__ = [
    "HAPTIC_WALL",
    "HAPTIC_WALL_EIGENVALUE",
    "HAPTIC_WALL_SIMULATION",
    "HapticWallSpec",
    "haptic_wall_closed_loop",
    "haptic_wall_spectral_radius",
    "simulate_haptic_wall",
]

VERDICTS = ("both", "eigenvalue", "simulation")


def haptic_wall_closed_loop(mass, damping, stiffness, wall_damping, time_step):
    """Exact sampled closed loop of a mass-damper against a backward-difference wall.

    Every argument may be an array (they broadcast): one closed loop per
    element, so that a batch of samples is one vectorised call.

    Parameters
    ----------
    mass : float or array_like
        Device mass ``m`` (kg, > 0).
    damping : float or array_like
        Device viscous damping ``b`` (N·s/m).
    stiffness : float or array_like
        Wall stiffness ``K`` (N/m).
    wall_damping : float or array_like
        Wall damping ``B`` (N·s/m) of the backward difference.
    time_step : float or array_like
        Sampling period ``T`` (s, > 0).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``A_cl`` with ``z_{k+1} = A_cl z_k`` for ``z_k = [x_k, v_k, x_{k-1}]``
        (m, m/s, m); ``...`` is the broadcast shape of the arguments.

    Notes
    -----
    The ZOH discretisation of ``ẋ = v``, ``m v̇ = F − b v`` is, with
    ``x = −bT/m``, ``φ1(x) = (eˣ − 1)/x`` and ``φ2(x) = (eˣ − 1 − x)/x²``,

    .. math::

        A_d = \\begin{bmatrix} 1 & T φ_1 \\\\ 0 & e^{x} \\end{bmatrix}, \\qquad
        B_d = \\frac{1}{m} \\begin{bmatrix} T^2 φ_2 \\\\ T φ_1 \\end{bmatrix}

    (:func:`~teleop_drake.haptics.loop.released_zoh_increment`: ``expm`` of the
    augmented matrix in closed form; it matches
    ``scipy.signal.cont2discrete(..., method="zoh")`` to round-off, tested).
    With ``F_k = −(K + B/T) x_k + (B/T) x_{k−1}`` (the wall state is
    ``w_k = x_{k−1}``), :func:`~teleop_drake.haptics.loop.closed_loop_increment` gives:

    .. math::

        A_{cl} = \\begin{bmatrix} A_d - B_d [K + B/T,\\ 0] & B_d B/T \\\\
                 [1,\\ 0] & 0 \\end{bmatrix}.
    """
    phi, gamma = released_zoh_increment(mass, damping, time_step, increment=False)
    return _loop(phi, gamma, stiffness, wall_damping, time_step, increment=False)


def _loop(phi, gamma, stiffness, wall_damping, time_step, *, increment):
    """``A_cl`` or ``A_cl − I`` (:func:`~teleop_drake.haptics.loop.closed_loop_increment`)."""
    k, bw, t = (
        np.asarray(v, dtype=float) for v in (stiffness, wall_damping, time_step)
    )
    return closed_loop_increment(
        phi,
        gamma,
        sampled_output("position"),
        wall_coefficients(k, bw, t, "position", "backward_difference"),
        increment=increment,
    )


def haptic_wall_spectral_radius(mass, damping, stiffness, wall_damping, time_step):
    """Spectral radius of :func:`haptic_wall_closed_loop` (< 1: stable).

    Parameters
    ----------
    mass : float or array_like
        Device mass (kg).
    damping : float or array_like
        Device damping (N·s/m).
    stiffness : float or array_like
        Wall stiffness (N/m).
    wall_damping : float or array_like
        Wall damping (N·s/m).
    time_step : float or array_like
        Sampling period (s).

    Returns
    -------
    float or ndarray
        ``max |eig(A_cl)|``: a float for scalar arguments, else an array of
        their broadcast shape (``numpy.linalg.eigvals`` over the stack; each
        element equals the scalar call bit for bit).
    """
    dphi, gamma = released_zoh_increment(mass, damping, time_step)
    mu = np.linalg.eigvals(
        _loop(dphi, gamma, stiffness, wall_damping, time_step, increment=True)
    )
    rho = 1.0 + radius_minus_one(mu)
    return float(rho) if np.ndim(rho) == 0 else rho


def simulate_haptic_wall(
    mass, damping, stiffness, wall_damping, time_step, duration, initial_velocity
):
    """Simulate the device against the sampled wall in Drake.

    The diagram is
    :func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticRenderingDiagram`
    (released device, position-sampled backward-difference wall with a held
    output, the ZOH), integrated by fixed-step RK3 with ``h = T``
    (:func:`~teleop_drake.diagrams.haptic_rendering.MakeHapticSimulator`):
    between samples the device (poles 0 and ``−b/m``) sees a held force, so
    the step is exact to O((b T / m)^4), and unlike an error-controlled step
    it cannot collapse on a diverging sample.

    Parameters
    ----------
    mass : float
        Device mass (kg, > 0).
    damping : float
        Device damping (N·s/m).
    stiffness : float
        Wall stiffness (N/m).
    wall_damping : float
        Wall damping (N·s/m).
    time_step : float
        Sampling period ``T`` (s, > 0).
    duration : float
        Simulated time (s, > 0).
    initial_velocity : float
        ``v(0)`` (m/s); ``x(0) = 0`` and ``x_{−1} = 0``.

    Returns
    -------
    t : ndarray, shape (n,)
        Sample times ``kT`` (s), ``n = round(duration / T) + 1``.
    state : ndarray, shape (2, n)
        ``[x (m), v (m/s)]`` at ``t``.
    """
    config = HapticRenderingConfig(
        device_mass=mass,
        device_damping=damping,
        stiffness=stiffness,
        damping=wall_damping,
        time_step=time_step,
        sampling="position",
        method="backward_difference",
        operator=None,
        initial_state=[0.0, initial_velocity],
        device_model="continuous",
        wall_state_offset=time_step * initial_velocity,
    )  # x_{-1} = x_0 - T v_0 + T v_0 = 0
    diagram, handles = MakeHapticRenderingDiagram(config)
    simulator = MakeHapticSimulator(diagram, handles, integration_scheme="runge_kutta3")
    with np.errstate(all="ignore"):
        simulator.AdvanceTo(duration)
    log = handles.device_log.FindLog(simulator.get_context())
    return log.sample_times().copy(), log.data().copy()


@dataclass
class HapticWallSpec:
    """Sampled haptic wall stability study (a :class:`~teleop_drake.montecarlo.MonteCarloSpec`).

    Parameters are drawn uniformly from the ranges (``(low, high)``); the
    result of :meth:`evaluate` depends on ``verdict``.

    Attributes
    ----------
    mass_range : tuple of float
        Device mass ``m`` (kg).
    device_damping_range : tuple of float
        Device damping ``b`` (N·s/m).
    wall_stiffness_range : tuple of float
        Wall stiffness ``K`` (N/m).
    wall_damping_range : tuple of float
        Wall damping ``B`` (N·s/m).
    time_step : float
        Sampling period ``T`` (s).
    duration : float
        Simulated time (s).
    initial_velocity : float
        Device velocity at contact (m/s).
    window : float
        Final window (s) over which the simulated energy peak is taken; at
        least the slowest oscillation period, ``2π √(2 / 1e3) ≈ 0.28 s``.
    verdict : str
        ``"both"``, ``"eigenvalue"`` or ``"simulation"``.
    """

    mass_range: tuple = (0.2, 2.0)  # kg
    device_damping_range: tuple = (0.0, 4.0)  # N·s/m
    wall_stiffness_range: tuple = (1e3, 3e4)  # N/m
    wall_damping_range: tuple = (-5.0, 20.0)  # N·s/m
    time_step: float = 1e-3  # s
    duration: float = 2.0  # s
    initial_velocity: float = 0.1  # m/s
    window: float = 0.3  # s
    verdict: str = "both"

    def _validate(self):
        for name in (
            "mass_range",
            "device_damping_range",
            "wall_stiffness_range",
            "wall_damping_range",
        ):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(
                    f"{name} must be finite (low, high) with low ≤ high; "
                    f"got {getattr(self, name)!r}"
                )
        if self.mass_range[0] <= 0:
            raise ValueError(f"mass_range must be > 0 kg; got {self.mass_range!r}")
        if not self.time_step > 0 or not self.duration > 0:
            raise ValueError("time_step and duration must be > 0 s")
        if not 0 < self.window <= self.duration:
            raise ValueError(f"window must be in (0, duration]; got {self.window!r}")
        if not self.initial_velocity:
            raise ValueError(
                "initial_velocity must be non-zero (it sets the energy scale)"
            )
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}; got {self.verdict!r}")

    def sample(self, rng):
        """Draw ``{"mass", "device_damping", "wall_stiffness", "wall_damping"}`` from ``rng``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The sample's generator; four uniform draws, in that order.

        Returns
        -------
        dict
            SI values (kg, N·s/m, N/m, N·s/m).
        """
        self._validate()
        ranges = (
            self.mass_range,
            self.device_damping_range,
            self.wall_stiffness_range,
            self.wall_damping_range,
        )
        names = ("mass", "device_damping", "wall_stiffness", "wall_damping")
        return {
            n: float(rng.uniform(lo, hi))
            for n, (lo, hi) in zip(names, ranges, strict=True)
        }

    def evaluate(self, params):
        """Stability verdicts of one sample (:meth:`evaluate_batch` of one).

        Parameters
        ----------
        params : dict
            As drawn by :meth:`sample`.

        Returns
        -------
        dict
            ``"spectral_radius"`` and ``"stable_eigenvalue"`` (ρ < 1) for the
            eigenvalue verdict; ``"energy_growth"`` and ``"stable_simulation"``
            (growth < 1) for the simulation verdict; with both, also
            ``"agree"``. The growth is ``sqrt(max E / E0)`` with
            ``E = m v²/2 + K x²/2`` over the final ``window`` and
            ``E0 = m v0²/2``; ``None`` (unstable) if the run overflowed.
        """
        return self.evaluate_batch([params])[0]

    def evaluate_batch(self, params_list):
        """:meth:`evaluate` of several samples; the eigenvalue verdict is vectorised.

        Parameters
        ----------
        params_list : list of dict
            As drawn by :meth:`sample`.

        Returns
        -------
        list of dict
            ``evaluate(p)`` for each ``p``, bit for bit (one stacked
            eigenvalue call; the simulations run one by one).
        """
        self._validate()
        results = [{} for _ in params_list]
        if self.verdict in ("both", "eigenvalue"):
            columns = [
                np.array([p[name] for p in params_list], dtype=float)
                for name in ("mass", "device_damping", "wall_stiffness", "wall_damping")
            ]
            rho = haptic_wall_spectral_radius(*columns, self.time_step)
            for result, r in zip(results, rho.tolist(), strict=True):
                result.update(spectral_radius=r, stable_eigenvalue=r < 1.0)
        if self.verdict in ("both", "simulation"):
            for result, p in zip(results, params_list, strict=True):
                result.update(self._simulation_verdict(p))
        if self.verdict == "both":
            for result in results:
                result["agree"] = (
                    result["stable_eigenvalue"] == result["stable_simulation"]
                )
        return results

    def _simulation_verdict(self, params):
        m, k = params["mass"], params["wall_stiffness"]
        _, state = simulate_haptic_wall(
            m,
            params["device_damping"],
            k,
            params["wall_damping"],
            self.time_step,
            self.duration,
            self.initial_velocity,
        )
        n_window = round(self.window / self.time_step) + 1
        x, v = state[:, -n_window:]
        with np.errstate(all="ignore"):
            energy = 0.5 * m * v**2 + 0.5 * k * x**2
            growth = float(np.sqrt(energy.max() / (0.5 * m * self.initial_velocity**2)))
        finite = bool(np.isfinite(growth))
        return {
            "energy_growth": growth if finite else None,
            "stable_simulation": finite and growth < 1.0,
        }


HAPTIC_WALL = HapticWallSpec()
"""The study with both verdicts and their agreement."""

HAPTIC_WALL_EIGENVALUE = HapticWallSpec(verdict="eigenvalue")
"""Eigenvalue verdict only (vectorised over a batch of samples)."""

HAPTIC_WALL_SIMULATION = HapticWallSpec(verdict="simulation")
"""Drake simulation verdict only (one simulation per sample)."""
