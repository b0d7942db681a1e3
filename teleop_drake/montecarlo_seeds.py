"""Per-sample seeds and generators of the Monte Carlo runner, vectorised.

:func:`teleop_drake.montecarlo.sample_seed` gives sample ``i`` the seed
``SeedSequence(master, spawn_key=(i,)).generate_state(1, uint64)[0]`` and the
generator ``numpy.random.default_rng(seed)``. Built one at a time, the two
can cost more than a cheap verdict (``benchmarks/bench_montecarlo.py``
measures it). This module computes
the same numbers for a whole batch with numpy arithmetic on ``uint32`` words:
numpy's ``SeedSequence`` hash (entropy mixing, then ``generate_state``) and
``PCG64``'s seeding (two LCG steps of the 128-bit state from the
``SeedSequence`` words), bit for bit (tested against numpy).

References
----------
numpy ``numpy/random/bit_generator.pyx`` (``SeedSequence``, after M. E. O'Neill's
``seed_seq_fe``) and ``numpy/random/src/pcg64/pcg64.h`` (``pcg64_set_seed``).
"""

import numpy as np

__all__ = ["generator_states", "sample_seeds"]

_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_M32 = 0xFFFFFFFF
_POOL = 4
_PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341
_M128 = (1 << 128) - 1
_SHIFT = np.uint32(16)


def _words(n):
    """``SeedSequence``'s coercion of an int ≥ 0 to little-endian uint32 words."""
    out = [] if n else [0]
    while n > 0:
        out.append(n & _M32)
        n >>= 32
    return out


def _pools(entropy):
    """``SeedSequence`` pools (4 arrays of uint32, shape (n,)) of the rows of ``entropy``.

    The hash constants depend only on the word position, so they are scalars
    shared by every row; array arithmetic wraps modulo 2**32 as the C code does.
    """
    n, length = entropy.shape
    h = _INIT_A

    def hashmix(value):
        nonlocal h
        value = value ^ np.uint32(h)
        h = (h * _MULT_A) & _M32
        value = value * np.uint32(h)
        return value ^ (value >> _SHIFT)

    def mix(x, y):
        r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
        return r ^ (r >> _SHIFT)

    zero = np.zeros(n, np.uint32)
    pool = [hashmix(entropy[:, i] if i < length else zero) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(_POOL, length):
        for dst in range(_POOL):
            pool[dst] = mix(pool[dst], hashmix(entropy[:, src]))
    return pool


def _generate_uint64(pool, n_words):
    """``SeedSequence.generate_state(n_words, uint64)`` of each pool row, shape (n, n_words)."""
    h = _INIT_B
    words = []
    for i in range(2 * n_words):
        value = pool[i % _POOL] ^ np.uint32(h)
        h = (h * _MULT_B) & _M32
        value = value * np.uint32(h)
        words.append(value ^ (value >> _SHIFT))
    low = np.stack(words[0::2], axis=-1).astype(np.uint64)
    high = np.stack(words[1::2], axis=-1).astype(np.uint64)
    return low | (high << np.uint64(32))


def sample_seeds(master_seed, start, stop):
    """Seeds of samples ``start … stop-1``: ``sample_seed(master_seed, i)`` for each.

    Parameters
    ----------
    master_seed : int
        The study's seed (≥ 0).
    start, stop : int
        Sample indices, ``0 ≤ start ≤ stop ≤ 2**32``.

    Returns
    -------
    ndarray of uint64, shape (stop - start,)
    """
    if not 0 <= start <= stop <= 2**32:
        raise ValueError(f"need 0 <= start <= stop <= 2**32; got {start}, {stop}")
    run = _words(int(master_seed))
    run += [0] * (_POOL - len(run))  # padded to the pool size when spawn keys follow
    entropy = np.empty((stop - start, len(run) + 1), np.uint32)
    entropy[:, :-1] = np.array(run, np.uint32)
    # Indices below 2**32 are one word each (0 included).
    entropy[:, -1] = np.arange(start, stop, dtype=np.uint64).astype(np.uint32)
    return _generate_uint64(_pools(entropy), 1)[:, 0]


def generator_states(seeds):
    """``PCG64`` states of ``numpy.random.default_rng(seed)`` for each seed.

    Parameters
    ----------
    seeds : array_like of uint64, shape (n,)
        Seeds ≥ 2**32 (two entropy words; a smaller seed has one word, and
        ``None`` is returned for it: build its generator with numpy).

    Returns
    -------
    list of dict or None
        For each seed, the ``bit_generator.state`` dict of its generator.
    """
    seeds = np.asarray(seeds, np.uint64)
    entropy = np.stack(
        [
            (seeds & np.uint64(_M32)).astype(np.uint32),
            (seeds >> np.uint64(32)).astype(np.uint32),
        ],
        axis=1,
    )
    words = _generate_uint64(_pools(entropy), 4).tolist()
    states = []
    for seed, (s0, s1, i0, i1) in zip(seeds.tolist(), words, strict=True):
        if seed < 2**32:
            states.append(None)
            continue
        inc = ((((i0 << 64) | i1) << 1) | 1) & _M128
        state = (
            (inc + ((s0 << 64) | s1)) * _PCG_MULT + inc
        ) & _M128  # two LCG steps from 0
        states.append(
            {
                "bit_generator": "PCG64",
                "state": {"state": state, "inc": inc},
                "has_uint32": 0,
                "uinteger": 0,
            }
        )
    return states
