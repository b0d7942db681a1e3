"""Sampled sensors with seeded Gaussian noise and quantisation (thesis §7.4.4).

:class:`NoisyQuantizingSampler` models an encoder or a force sensor read by a
computer every ``T`` seconds: the sample ``y_k = Q(u(t_k) + w_k)`` with
Gaussian noise ``w_k`` and the uniform quantiser ``Q`` of a given
resolution. §7.4.4 gives the resolutions of the thesis's test bed: 0.1 mm
of penetration and 0.05 N of force.

The noise is drawn once, at construction, from
``numpy.random.default_rng(seed)``; no random number is drawn during a
simulation, and the same seed gives the same samples in every context.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = [
    "AddNoisyQuantizingSampler",
    "NoisyQuantizingSampler",
    "SensorConfig",
    "draw_sensor_noise",
    "quantize",
]


@dataclass
class SensorConfig:
    """Noise and resolution of one sampled sensor channel.

    The defaults are an ideal sensor. §7.4.4 gives 0.1 mm (``1e-4`` m) for
    the penetration and 0.05 N for the force; the thesis reports no noise
    level.

    Attributes
    ----------
    noise_std : float
        Standard deviation of the additive Gaussian noise (signal units, e.g.
        m or N), ≥ 0.
    resolution : float
        Quantisation step (signal units), ≥ 0; 0 is no quantisation.
    """

    noise_std: float = 0.0  # signal units (m or N)
    resolution: float = 0.0  # signal units (m or N); 0: none


def _check_channels(name, value, size):
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(
            f"{name} must be finite and >= 0, a scalar or {size} values; got {value!r}"
        )
    return arr


def quantize(value, resolution):
    """Uniform mid-tread quantiser: ``z`` to the nearest multiple of ``r``, halves up.

    Parameters
    ----------
    value : float or array_like
        Signal ``z``.
    resolution : float or array_like
        Step ``r`` ≥ 0, broadcast with ``value``; ``r = 0`` leaves ``z``
        unchanged.

    Returns
    -------
    numpy.ndarray
        ``Q(z) = r (m + [f ≥ 1/2])`` with ``q = z / r`` (rounded division),
        ``m = ⌊q⌋`` and ``f = q − m``: the nearest multiple of ``r`` to ``q r``,
        ties rounded up (towards +∞). ``f`` is exact in floating point, unlike
        ``⌊q + 1/2⌋``, which maps ``q = 0.49999999999999994`` to 1.
    """
    z = np.asarray(value, dtype=float)
    r = np.asarray(resolution, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = z / r
        m = np.floor(q)
        quantized = r * (m + (q - m >= 0.5))
    return np.where(r > 0, quantized, z)


def _quantize_float(z, r):
    """:func:`quantize` of one finite float ``z`` with step ``r`` (same operations)."""
    if not r > 0:
        return z
    q = z / r
    if not math.isfinite(q):
        return float(quantize(z, r))
    m = float(math.floor(q))
    return r * (m + (1.0 if q - m >= 0.5 else 0.0))


def draw_sensor_noise(noise_std, n_samples, seed):
    """The noise table of a sampler: ``w[k, i] = σ_i · N(0, 1)``.

    Parameters
    ----------
    noise_std : array_like
        ``σ_i`` per channel, shape ``(size,)``, ≥ 0.
    n_samples : int
        Number of samples ``k = 0 … n_samples − 1``, ≥ 1.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    numpy.ndarray
        Shape ``(n_samples, size)``: ``default_rng(seed).standard_normal((n_samples,
        size)) * σ``, drawn row by row (sample-major), so a longer table starts
        with the shorter one.
    """
    std = np.asarray(noise_std, dtype=float)
    n = int(n_samples)
    if n < 1:
        raise ValueError(f"n_samples must be an integer >= 1; got {n_samples!r}")
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, std.size)) * std


class NoisyQuantizingSampler(LeafSystem):
    """A sensor read every ``T``: ``y_k = Q(u(t_k) + w_k)`` with pre-drawn noise.

    .. pydrake_system::

        name: NoisyQuantizingSampler
        input_ports:
        - u
        output_ports:
        - y

    Ports
    -----
    u : input, size ``size``
        The true signal (units of the quantity: m, N, …).
    y : output, size ``size``
        The measurement (same units); see Notes for its timing.

    Parameters
    ----------
    time_step : float
        Sample period ``T`` (s), > 0.
    size : int
        Number of channels, ≥ 1.
    noise_std : float or array_like
        Noise standard deviation per channel (units of ``u``), ≥ 0.
    resolution : float or array_like
        Quantisation step per channel (units of ``u``), ≥ 0 (0: none).
    n_samples : int or None
        Length of the noise table: samples ``k = 0 … n_samples − 1``. Needed
        (≥ 1) when some ``noise_std > 0``; ignored otherwise (no table, any
        length of run).
    seed : int or None
        Seed of the table (:func:`draw_sensor_noise`). Needed when some
        ``noise_std > 0``.
    held_output : bool
        ``False`` (default): ``y`` has direct feedthrough,
        ``y(t) = Q(u(t) + w_k)`` with ``w_k`` the noise of the current sample
        period, so a discrete consumer updating at ``t_k`` reads exactly
        ``y_k`` (no delay). ``True``: ``y`` is a state, the sample held over
        ``(t_k, t_{k+1}]``, as a ``ZeroOrderHold``; a consumer updating at
        ``t_k`` then reads ``y_{k−1}`` (one sample late: Drake's discrete updates at
        ``t_k`` all read the values from before any of them).
    initial_output : float or array_like or None
        With ``held_output``: ``y`` before the first update (default 0).

    Raises
    ------
    ValueError
        If a setting is out of range (the message names it).
    RuntimeError
        During a simulation, if a sample beyond the noise table is needed.

    Notes
    -----
    With ``k`` the index of the current sample,

    .. math::

        y_k = Q(u(t_k) + w_k), \\qquad Q(z) \\approx r \\lfloor z / r + 1/2 \\rfloor
        \\ (\\text{see } :func:`quantize`),

    and ``w_k`` row ``k`` of the table. State: the index ``k`` (and, held,
    ``y``), advanced by a periodic discrete update at ``t_k`` (offset 0).
    Feedthrough form: the noise index advances at the update at ``t_k``, so
    ``w_k`` applies on ``[t_k, t_{k+1})`` *as seen by the updates at t_k*
    and by a periodic log at ``t_k``, which both read before the update;
    between samples ``y`` follows ``u`` continuously. Held form: the update
    at ``t_k`` stores ``y_k``; a log at ``t_k`` records ``y_{k−1}``.

    With every ``noise_std = 0`` and ``resolution = 0`` the block is an exact
    sampler: the feedthrough form passes ``u`` through (a discrete consumer
    samples ``u(t_k)``), and the held form equals ``ZeroOrderHold(T, size)``
    sample for sample.
    """

    def __init__(
        self,
        time_step,
        size,
        *,
        noise_std=0.0,
        resolution=0.0,
        n_samples=None,
        seed=None,
        held_output=False,
        initial_output=None,
    ):
        super().__init__()
        T = float(time_step)
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"time_step must be finite and > 0 (s); got {time_step!r}")
        if (
            isinstance(size, bool)
            or not isinstance(size, (int, np.integer))
            or size < 1
        ):
            raise ValueError(f"size must be an integer >= 1; got {size!r}")
        self._size = int(size)
        self._time_step = T
        self._std = _check_channels("noise_std", noise_std, self._size)
        self._resolution = _check_channels("resolution", resolution, self._size)
        self._held = bool(held_output)
        if np.any(self._std > 0):
            if (
                n_samples is None
                or isinstance(n_samples, bool)
                or not isinstance(n_samples, (int, np.integer))
                or n_samples < 1
            ):
                raise ValueError(
                    "n_samples must be an integer >= 1 when noise_std > 0; "
                    f"got {n_samples!r}"
                )
            if seed is None:
                raise ValueError(
                    "seed must be given when noise_std > 0 (explicit seeding)"
                )
            self._noise = draw_sensor_noise(self._std, n_samples, seed)
        else:
            self._noise = None
        self._quantized = bool(np.any(self._resolution > 0))
        # One channel: the measurement in Python floats (IEEE + and / as numpy's).
        self._scalar = self._size == 1
        self._noise_list = None if self._noise is None else self._noise[:, 0].tolist()
        self._resolution_float = float(self._resolution[0])
        self._input = self.DeclareVectorInputPort("u", self._size)
        self._tick_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=T, offset_sec=0.0, update=self.Update
        )
        if self._held:
            y0 = (
                np.zeros(self._size)
                if initial_output is None
                else np.asarray(initial_output, dtype=float).reshape(-1)
            )
            if y0.shape != (self._size,) or not np.all(np.isfinite(y0)):
                raise ValueError(
                    f"initial_output must be {self._size} finite values; "
                    f"got {initial_output!r}"
                )
            self._held_index = self.DeclareDiscreteState(BasicVector(y0))
            self._output = self.DeclareStateOutputPort("y", self._held_index)
        else:
            self._held_index = None
            self._output = self.DeclareVectorOutputPort(
                "y",
                self._size,
                self.CalcMeasurement,
                prerequisites_of_calc={
                    self.input_port_ticket(self._input.get_index()),
                    self.discrete_state_ticket(self._tick_index),
                },
            )

    def get_u_input_port(self):
        """Input port ``u``: the true signal."""
        return self._input

    def get_y_output_port(self):
        """Output port ``y``: the measurement."""
        return self._output

    def time_step(self):
        """Sample period ``T`` (s)."""
        return self._time_step

    def held_output(self):
        """Whether ``y`` is a held state (bool)."""
        return self._held

    def noise_table(self):
        """A copy of the noise table, ``(n_samples, size)``; ``None`` if noiseless."""
        return None if self._noise is None else self._noise.copy()

    def _measure(self, u, k):
        if self._noise is not None:
            if k >= self._noise.shape[0]:
                raise RuntimeError(
                    f"NoisyQuantizingSampler {self.get_name()!r}: the noise table has "
                    f"{self._noise.shape[0]} samples; sample {k} is past it "
                    "(raise n_samples)"
                )
            u = u + self._noise[k]
        if self._quantized:
            u = quantize(u, self._resolution)
        return u

    def _measure_float(self, u, k):
        if self._noise_list is not None:
            if k >= len(self._noise_list):
                return self._measure(np.array([u]), k)[0]  # raises past the table
            u = u + self._noise_list[k]
        return _quantize_float(u, self._resolution_float) if self._quantized else u

    def CalcMeasurement(self, context, output):
        """Feedthrough output ``y = Q(u(t) + w_k)``."""
        k = int(context.get_discrete_state(self._tick_index).GetAtIndex(0))
        if self._scalar:
            output.SetAtIndex(0, self._measure_float(self._input.Eval(context)[0], k))
            return
        output.SetFromVector(self._measure(self._input.Eval(context), k))

    def Update(self, context, discrete_state):
        """Periodic update at ``t_k``: advance the sample index (and hold ``y_k``)."""
        k = int(context.get_discrete_state(self._tick_index).GetAtIndex(0))
        if self._held:
            held = discrete_state.get_mutable_vector(self._held_index)
            if self._scalar:
                held.SetAtIndex(0, self._measure_float(self._input.Eval(context)[0], k))
            else:
                held.SetFromVector(self._measure(self._input.Eval(context), k))
        discrete_state.get_mutable_vector(self._tick_index).SetAtIndex(0, k + 1)


def AddNoisyQuantizingSampler(
    builder, params, time_step, n_samples, seed, name, *, held_output=False
):
    """Add a one-channel :class:`NoisyQuantizingSampler` built from ``params``.

    Parameters
    ----------
    builder : DiagramBuilder
        Where to add it.
    params : SensorConfig
        Noise standard deviation and resolution.
    time_step : float
        Sample period (s), > 0.
    n_samples : int
        Length of the noise table (≥ 1; used if ``params.noise_std > 0``).
    seed : int
        Seed of the noise table.
    name : str
        The system's name.
    held_output : bool
        See :class:`NoisyQuantizingSampler`.

    Returns
    -------
    NoisyQuantizingSampler
        The added system.
    """
    if not isinstance(params, SensorConfig):
        raise TypeError(f"params must be SensorConfig; got {type(params).__name__}")
    for field in ("noise_std", "resolution"):
        value = getattr(params, field)
        try:
            ok = math.isfinite(float(value)) and float(value) >= 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"{name}.{field} must be finite and >= 0; got {value!r}")
    sampler = NoisyQuantizingSampler(
        time_step,
        1,
        noise_std=params.noise_std,
        resolution=params.resolution,
        n_samples=n_samples,
        seed=seed,
        held_output=held_output,
    )
    return builder.AddNamedSystem(name, sampler)
