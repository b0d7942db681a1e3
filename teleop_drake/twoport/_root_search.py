"""Root search shared by the continuous and the sampled-data closed loops (private).

Count, then find: a vertical line ``Re s = σ`` with enough roots right of it
(:func:`counting_abscissa`, from a root count such as the argument principle),
Newton's method from seeds (:func:`newton_roots`), and the found roots
deduplicated to upper-half-plane representatives (:func:`unique_roots`), so
that their count (:func:`n_counted`, conjugates counted) can be checked
against the argument principle. Used by
:mod:`~teleop_drake.twoport.closed_loop` and
:mod:`~teleop_drake.twoport.sampled_loop`.
"""

import numpy as np

START_FACTOR = 0.9377
"""First counting line at ``-0.9377/τ``: an arbitrary factor keeps it off the round
values (``-1/τ`` with ``τ`` = a filter time constant) where a block pole may sit."""


def counting_abscissa(count, start, n_roots):
    """A line ``Re s = σ < 0`` with at least ``n_roots`` roots right of it, not many more.

    ``count(σ)`` is the number of roots right of ``σ`` (non-increasing in σ).
    Doubling from ``start`` brackets the first σ with enough roots, then a
    bisection moves it right to just left of the ``n_roots``-th root.
    """
    hi, lo, c_lo = 0.0, start, count(start)
    for _ in range(60):
        if c_lo >= n_roots:
            break
        hi, _c_hi = lo, c_lo
        lo *= 2
        c_lo = count(lo)
    else:
        raise RuntimeError(f"fewer than {n_roots} roots right of Re s = {lo:g}")
    for _ in range(8):
        if c_lo <= n_roots + 4 or hi - lo < 1e-3 * abs(lo):
            break
        mid = 0.5 * (lo + hi)
        c_mid = count(mid)
        if c_mid >= n_roots:
            lo, c_lo = mid, c_mid
        else:
            hi = mid
    return lo, c_lo


def newton_roots(step, seeds, accept, iterations=60, wrap=None):
    """Newton from each seed; returns the converged roots (``wrap``-ped) accepted by ``accept``."""
    s = np.unique(np.round(np.asarray(seeds, complex).ravel(), 10))
    s = s[np.isfinite(s) & (s.imag >= -1e-9 * (1 + np.abs(s)))]
    active = np.arange(s.size)
    done = np.zeros(s.shape, bool)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            if not active.size:
                break
            ds = step(s[active])
            bad = ~np.isfinite(ds)
            s[active] = s[active] + np.where(bad, 0.0, ds)
            conv = ~bad & (np.abs(ds) <= 1e-13 * (1 + np.abs(s[active])))
            done[active[conv]] = True
            active = active[~conv & ~bad]
        if active.size:
            # Newton stalls at the round-off floor of f (clustered filter poles):
            # accept a final step below 1e-7 relative, the accuracy then reached.
            ds = step(s[active])
            done[
                active[np.isfinite(ds) & (np.abs(ds) <= 1e-7 * (1 + np.abs(s[active])))]
            ] = True
    s = s[done & np.isfinite(s)]
    if wrap is not None:
        s = wrap(s)
    return s[accept(s)]


def _real(r, edge):
    """True for a root counted once: real, or (sampled loop) on the edge ``Im s = π/T``."""
    return r.imag == 0 or (edge is not None and r.imag == edge)


def unique_roots(roots, scale, edge=None):
    """Deduplicate roots (upper half-plane representatives) to ``1e-7`` relative.

    ``edge`` = ``π/T`` for the sampled loop: ``Im s = ±π/T`` is one negative real ``z``.
    """
    out = []
    for r in sorted(roots, key=lambda v: (-v.real, -v.imag)):
        r = complex(r.real, abs(r.imag))
        if abs(r.imag) <= 1e-9 * (1 + abs(r)):
            r = complex(r.real, 0.0)
        if edge is not None and abs(r.imag - edge) <= 1e-9 * edge:
            r = complex(r.real, edge)
        if all(abs(r - o) > 1e-7 * (scale + abs(r)) for o in out):
            out.append(r)
    return out


def with_conjugates(upper, edge=None):
    full = []
    for r in upper:
        full.append(r)
        if not _real(r, edge):
            full.append(r.conjugate())
    return np.array(sorted(full, key=lambda v: (-v.real, -v.imag)), complex)


def n_counted(upper, edge=None):
    return sum(1 if _real(r, edge) else 2 for r in upper)
