"""What a Monte Carlo study is: the spec protocol, its identity and its seeded draws.

A spec (:class:`MonteCarloSpec`) draws one sample's parameters from a
generator and evaluates them; :func:`load_spec` imports one by name,
:func:`spec_fingerprint` is the identity a results file records, and
:func:`sample_seed` / :func:`sample_draws` give sample ``i`` its seed and
generator, independent of the sample and worker counts. Used by
:mod:`teleop_drake.montecarlo` (the runner) and
:mod:`teleop_drake.montecarlo_store` (resume checks).
"""

import dataclasses
import hashlib
import importlib
import inspect
import json
import marshal
from typing import Protocol, runtime_checkable

import numpy as np

from teleop_drake import __version__
from teleop_drake.montecarlo_seeds import generator_states, sample_seeds
from teleop_drake.montecarlo_workers import _encode, _exception_tail

__all__ = [
    "MonteCarloSpec",
    "load_spec",
    "sample_seed",
    "spec_fingerprint",
]


@runtime_checkable
class MonteCarloSpec(Protocol):
    """What :func:`run_monte_carlo` needs from a study (a structural type).

    Any object with these two methods is a spec; a ``@dataclass`` holding the
    study's ranges is the usual shape (see
    :class:`teleop_drake.montecarlo_examples.HapticWallSpec`). A spec may also
    define ``evaluate_batch(params_list) -> list of dict``, used for batches
    when present.
    """

    def sample(self, rng):
        """Draw one sample's parameters from ``rng`` (a ``numpy.random.Generator``).

        Must use no other source of randomness; returns a JSON-able dict.
        """

    def evaluate(self, params):
        """Return the JSON-able result dict for ``params`` (deterministic)."""


def sample_seed(master_seed, index):
    """Seed of sample ``index`` of a study with seed ``master_seed``.

    The seed is the first 64-bit word of
    ``numpy.random.SeedSequence(master_seed, spawn_key=(index,))``, which is
    ``SeedSequence(master_seed).spawn(N)[index]`` for every ``N > index``: it
    depends on neither the sample count nor the worker count.

    Parameters
    ----------
    master_seed : int
        The study's seed (≥ 0).
    index : int
        Sample index (≥ 0).

    Returns
    -------
    int
        In ``[0, 2**64)``; ``numpy.random.default_rng(seed)`` is the sample's
        generator.
    """
    child = np.random.SeedSequence(int(master_seed), spawn_key=(int(index),))
    return int(child.generate_state(1, dtype=np.uint64)[0])


def spec_fingerprint(spec):
    """The identity of ``spec`` recorded in a results file's header.

    Parameters
    ----------
    spec : MonteCarloSpec
        The study.

    Returns
    -------
    dict
        ``"name"`` (``module.Class``), ``"config"`` (the dataclass fields, or
        the public instance attributes of another object, as JSON), ``"code"``
        (SHA-256 prefixes of the source of the class and of its ``sample``,
        ``evaluate`` and ``evaluate_batch`` methods) and ``"package"``
        (``"teleop-drake <version>"``). Functions that those methods call are
        not digested; the package version covers this package's own code.
    """
    cls = type(spec)
    code = {"class": _digest(cls)}
    for name in ("sample", "evaluate", "evaluate_batch"):
        if hasattr(spec, name):
            code[name] = _digest(getattr(spec, name))
    return {
        "name": f"{cls.__module__}.{cls.__qualname__}",
        "config": json.loads(json.dumps(_spec_config(spec), default=_config_default)),
        "code": code,
        "package": f"teleop-drake {__version__}",
    }


def load_spec(ref):
    """Import a spec named ``"package.module:name"``.

    Parameters
    ----------
    ref : str
        Module path and attribute (dotted attributes allowed) separated by a
        colon. The attribute must be a spec, a spec class (called with no
        arguments) or a function annotated to return a spec class (a
        *factory*, called with no arguments); the object made is checked.
        Nothing else is called.

    Returns
    -------
    MonteCarloSpec

    Raises
    ------
    ValueError
        If ``ref`` is not of the form ``"module:name"``.
    TypeError
        If the named object is not a spec, a spec class or a factory, or the
        class or factory returned something else.
    """
    module_name, sep, attr = str(ref).partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"spec must be 'package.module:name'; got {ref!r}")
    obj = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    if is_spec(obj) and not isinstance(obj, type):
        return obj
    if not ((isinstance(obj, type) and is_spec(obj)) or _is_factory(obj)):
        raise TypeError(
            f"{ref} is a {type(obj).__name__}, not a spec: name an object with "
            "sample(rng) and evaluate(params), its class, or a function annotated "
            "to return one (-> MonteCarloSpec)"
        )
    spec = obj()
    if isinstance(spec, type) or not is_spec(spec):
        raise TypeError(
            f"{ref}() returned a {type(spec).__name__}, not a spec "
            "(an object with sample(rng) and evaluate(params))"
        )
    return spec


def is_spec(obj):
    return callable(getattr(obj, "sample", None)) and callable(
        getattr(obj, "evaluate", None)
    )


def _is_factory(obj):
    """A function of no required arguments annotated to return a spec class."""
    if not inspect.isfunction(obj):
        return False
    try:
        signature = inspect.signature(obj, eval_str=True)
    except Exception:  # noqa: BLE001 - an unresolvable annotation is no annotation
        return False
    required = [
        p
        for p in signature.parameters.values()
        if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    returns = signature.return_annotation
    return not required and isinstance(returns, type) and is_spec(returns)


def _spec_config(spec):
    if dataclasses.is_dataclass(spec):
        return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    attributes = getattr(spec, "__dict__", {})
    return {k: v for k, v in sorted(attributes.items()) if not k.startswith("_")}


def _config_default(obj):
    if isinstance(obj, (np.ndarray, np.generic)):
        return obj.tolist()
    text = repr(obj)
    # A default repr holds a memory address, which would differ in every run.
    return f"<{type(obj).__qualname__}>" if " at 0x" in text else text


def _digest(obj):
    func = getattr(obj, "__func__", obj)
    try:
        data = inspect.getsource(func).encode()
    except (OSError, TypeError):  # no source file (interactive, C, builtins)
        code = getattr(func, "__code__", None)
        data = marshal.dumps(code) if code is not None else repr(func).encode()
    return hashlib.sha256(data).hexdigest()[:16]


def sample_draws(master_seed, start, stop):
    """Yield ``(index, seed, rng)`` for samples ``start … stop-1``.

    ``rng`` equals ``numpy.random.default_rng(seed)`` but is one generator
    re-seeded for each sample (the seeds and states are computed for the
    whole range at once, :mod:`teleop_drake.montecarlo_seeds`): it is valid
    until the next sample is drawn.
    """
    if stop > 2**32:  # pragma: no cover - beyond the vectorised index range
        for index in range(start, stop):
            seed = sample_seed(master_seed, index)
            yield index, seed, np.random.default_rng(seed)
        return
    seeds = sample_seeds(master_seed, start, stop).tolist()
    shared = np.random.Generator(np.random.PCG64())
    for index, seed, state in zip(
        range(start, stop), seeds, generator_states(seeds), strict=True
    ):
        if state is None:  # a seed below 2**32 (one in 4e9): seed it the slow way
            yield index, seed, np.random.default_rng(seed)
        else:
            shared.bit_generator.state = state
            yield index, seed, shared


def draw_params(spec, rng):
    """``(params_json, None)`` for a draw, ``(None, error_tail)`` if ``sample`` raised."""
    try:
        params = spec.sample(rng)
        if not isinstance(params, dict):
            raise TypeError(f"sample must return a dict; got {type(params).__name__}")
        return _encode(params), None
    except Exception as exc:  # noqa: BLE001 - a failing sample is data
        return None, _exception_tail(exc)
