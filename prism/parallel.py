"""Contiguous ranges of a loop's items for running it on Numba's threads.

A loop over items 0 … n−1 (bonds, nodes) can run in C contiguous ranges concurrently, each range
in item order, and give the serial result to the bit when every group of items that touch a common
entry (the bonds of one node; a rigid body's master node and its surface nodes) lies in one range.
:func:`split_ranges` finds such ranges from each group's first and last item. The kernels that use
them (:func:`prism.bonds.bond_forces_in_chunks`, the node loops of
:func:`prism.integrate.leapfrog.advance`) sum their per-range totals (energies, work) in range
order, so those depend on the number of ranges, never on the number of threads.
"""
from __future__ import annotations

import numpy as np

__all__ = ["split_ranges"]


def split_ranges(n_items, first, last, n_chunks):
    """Boundaries ``split`` (C + 1,) of C <= ``n_chunks`` consecutive ranges
    ``split[c]:split[c+1]`` of the items 0 … ``n_items`` − 1, of about equal length, such that
    the items ``first[g]`` … ``last[g]`` of every group g lie in one range.

    A boundary s is allowed where no group straddles it (first < s <= last). For each wanted
    boundary (c·n/C) the nearest allowed one is taken (the lower one on a tie); where there is none,
    fewer ranges, down to one: ``[0, n]``. Raises ValueError if ``n_chunks`` is not a positive
    integer."""
    if isinstance(n_chunks, bool) or int(n_chunks) != n_chunks or n_chunks < 1:
        raise ValueError(f"the number of chunks must be a positive integer, got {n_chunks!r}")
    n, n_chunks = int(n_items), int(n_chunks)
    if n_chunks == 1 or n < 2:
        return np.array([0, n], dtype=np.int64)
    first = np.asarray(first, dtype=np.int64)
    last = np.asarray(last, dtype=np.int64)
    cover = np.zeros(n + 2, dtype=np.int64)          # cover[s]: groups with first < s <= last
    np.add.at(cover, first + 1, 1)
    np.add.at(cover, last + 1, -1)
    cover = np.cumsum(cover)
    allowed = np.flatnonzero(cover[1:n] == 0) + 1
    bounds = [0]
    for c in range(1, n_chunks):
        if not len(allowed):
            break
        want = n * c / n_chunks
        k = int(np.argmin(np.abs(allowed - want)))
        if allowed[k] > bounds[-1]:
            bounds.append(int(allowed[k]))
    bounds.append(n)
    return np.array(bounds, dtype=np.int64)
