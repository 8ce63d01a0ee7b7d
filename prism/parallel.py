"""Contiguous ranges of a loop's items for running it on Numba's threads.

A loop over items 0 … n−1 (bonds, nodes) can run in C contiguous ranges concurrently, each range
in item order, and give the serial result to the bit when every group of items that touch a common
entry (the bonds of one node; a rigid body's master node and its surface nodes) lies in one range.
:func:`split_ranges` finds such ranges from each group's first and last item. The kernels that use
them (:func:`prism.bonds.kernel.bond_forces_in_chunks`, the node loops of
:func:`prism.integrate.leapfrog.advance`) sum their per-range totals (energies, work) in range
order, so those depend on the number of ranges, never on the number of threads.

The ranges of each loop: the bonds' (:func:`bond_ranges`, :func:`bond_chunk_split`,
:func:`bond_deferral`), the node loops' (:func:`node_chunk_split`) and the contact bodies' that go
with them (:func:`body_ranges`); the contact kernel's chunks of body-pair blocks are cut at each
step by its cost estimate (:func:`prism.contact.law.contact_forces`).
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

__all__ = ["ParallelRanges", "PARALLEL_RANGE_FIELDS", "split_ranges", "bond_chunk_split", "bond_ranges",
           "bond_deferral", "node_chunk_split", "body_ranges",
           "PARALLEL_BOND_CHUNKS", "PARALLEL_MIN_BONDS", "PARALLEL_NODE_CHUNKS", "PARALLEL_MIN_NODES"]

#: the bonds are evaluated in ``Simulation.bond_chunks`` ranges on Numba's threads, by default this
#: many, from ``PARALLEL_MIN_BONDS`` intact-or-not bonds on (below it serially: a parallel region's
#: start and join cost about as much as a few hundred bonds). Fixed numbers, not the machine's thread
#: count, so that results do not depend on the machine (see
#: :func:`prism.bonds.kernel.bond_forces_in_chunks`).
PARALLEL_BOND_CHUNKS = 2
PARALLEL_MIN_BONDS = 1024
#: the node loops of a step run in ``Simulation.node_chunks`` ranges on Numba's threads, by default
#: this many, from ``PARALLEL_MIN_NODES`` nodes on (see "node loops on threads" in
#: :mod:`prism.integrate.leapfrog`; fixed numbers, not the machine's thread count, so that results do
#: not depend on the machine)
PARALLEL_NODE_CHUNKS = 2
PARALLEL_MIN_NODES = 2048

#: (field, what it holds) of :class:`ParallelRanges`: the ranges of a step's loops on the threads
#: and their work arrays (one range: the loop runs serially)
PARALLEL_RANGE_FIELDS = (
    ("bond_split", "(C + 1,) int64: the bond ranges' boundaries (bond_ranges)"),
    ("bond_work", "the bond ranges' work arrays (prism.bonds.BondWork)"),
    ("node_split", "(C + 1,) int64: the node ranges' boundaries (node_chunk_split)"),
    ("node_work", "(C, 2+) per node range: the kicks' constraint work and dissipation (NODE_CHUNK_* slots)"),
    ("body_split", "(C + 1,) int64: the contact bodies of each node range (body_ranges)"),
)

ParallelRanges = namedtuple("ParallelRanges", [f[0] for f in PARALLEL_RANGE_FIELDS])
ParallelRanges.__doc__ = "The parallel ranges of a step's loops by name (:data:`PARALLEL_RANGE_FIELDS`)."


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


def bond_chunk_split(bond_nodes, n_chunks):
    """Boundaries ``split`` (C + 1,) of C <= ``n_chunks`` consecutive bond ranges
    ``split[c]:split[c+1]`` of about equal length such that no node has bonds in two ranges (so
    they can run concurrently and add each node's terms in the same order as one serial pass;
    :func:`split_ranges` with each node's first and last bond as a group).

    Boundaries fall between particles, as the scene builder adds each particle's bonds together;
    where there is none (one connected wire mesh numbered across), fewer ranges, down to one:
    ``[0, n]``."""
    bond_nodes = np.asarray(bond_nodes, dtype=np.int64)
    nb = len(bond_nodes)
    if not nb:
        return split_ranges(0, [], [], n_chunks)
    nodes = bond_nodes.ravel()
    idx = np.repeat(np.arange(nb), 2)
    n_nodes = int(nodes.max()) + 1
    first = np.full(n_nodes, nb, dtype=np.int64)
    last = np.full(n_nodes, -1, dtype=np.int64)
    np.minimum.at(first, nodes, idx)
    np.maximum.at(last, nodes, idx)
    used = last >= 0
    return split_ranges(nb, first[used], last[used], n_chunks)


def bond_ranges(bond_nodes, n_chunks):
    """Bond ranges for :func:`prism.bonds.kernel.bond_forces_in_chunks`: those of
    :func:`bond_chunk_split` (no node in two ranges) if it finds ``n_chunks``; else (one connected
    wire mesh numbered across, where it finds fewer) ``n_chunks`` ranges of equal length, whose
    shared nodes :func:`bond_deferral` handles."""
    split = bond_chunk_split(bond_nodes, n_chunks)
    nb = len(bond_nodes)
    if len(split) - 1 < n_chunks and nb >= 2 * n_chunks:
        split = (nb * np.arange(n_chunks + 1, dtype=np.int64)) // n_chunks
    return split


def bond_deferral(bond_nodes, split):
    """Which bond ends of the ranges ``split`` add their terms after the ranges: (``defer`` (nb, 2)
    uint8, 1 where the end's node (side 0: node i, 1: node j) has bonds in a lower range than the
    bond's; ``defer_list`` (m,) int64, those ends as 2·b + side in bond order). Empty where no two
    ranges share a node."""
    bond_nodes = np.asarray(bond_nodes, dtype=np.int64)
    nb = len(bond_nodes)
    if len(split) <= 2 or not nb:
        return np.zeros((nb, 2), dtype=np.uint8), np.zeros(0, dtype=np.int64)
    rng = np.searchsorted(split, np.arange(nb), side="right") - 1
    owner = np.full(int(bond_nodes.max()) + 1, len(split), dtype=np.int64)
    np.minimum.at(owner, bond_nodes[:, 0], rng)
    np.minimum.at(owner, bond_nodes[:, 1], rng)
    defer = (owner[bond_nodes] < rng[:, None]).astype(np.uint8)
    return defer, np.flatnonzero(defer.ravel()).astype(np.int64)


def node_chunk_split(node_master, n_chunks, node_body=None):
    """Node ranges (C + 1 boundaries, :func:`split_ranges`) for the node loops on threads: each
    rigid body's master node and surface nodes in one range, and with ``node_body`` (the contact
    topology's body of each node, -1 for none) each contact body's nodes too (the contact kernel's
    prologue then runs in the same ranges, see :func:`body_ranges`)."""
    node_master = np.asarray(node_master, dtype=np.int64)
    slaves = np.flatnonzero(node_master >= 0)
    masters = node_master[slaves]
    first, last = np.minimum(slaves, masters), np.maximum(slaves, masters)
    if node_body is not None:
        node_body = np.asarray(node_body, dtype=np.int64)
        on = np.flatnonzero(node_body >= 0)
        if len(on):
            nb = int(node_body[on].max()) + 1
            lo = np.full(nb, len(node_body), dtype=np.int64)
            hi = np.full(nb, -1, dtype=np.int64)
            np.minimum.at(lo, node_body[on], on)
            np.maximum.at(hi, node_body[on], on)
            has = hi >= 0
            first, last = np.concatenate([first, lo[has]]), np.concatenate([last, hi[has]])
    return split_ranges(len(node_master), first, last, n_chunks)


def body_ranges(split, node_body, n_bodies):
    """The contact bodies' ranges (C + 1 boundaries over 0 … ``n_bodies``) that go with the node
    ranges ``split``, for the contact kernel's prologue (:func:`prism.contact.law.contact_forces`):
    range c holds the bodies of the nodes of node range c (and bodies without nodes before the next
    range's first). Only if every body's nodes lie in one range and the bodies' numbers grow with
    their nodes' (particles built one after the other); otherwise, or with one node range,
    ``[0, n_bodies]``: the prologue runs serially."""
    split = np.asarray(split, dtype=np.int64)
    serial = np.array([0, n_bodies], dtype=np.int64)
    node_body = np.asarray(node_body, dtype=np.int64)
    on = node_body >= 0
    if len(split) <= 2 or np.any(np.diff(node_body[on]) < 0):
        return serial
    out = np.empty(len(split), dtype=np.int64)
    out[0], out[-1] = 0, n_bodies
    for c in range(len(split) - 2, 0, -1):
        bodies = node_body[split[c]:split[c + 1]]
        bodies = bodies[bodies >= 0]
        out[c] = bodies[0] if len(bodies) else out[c + 1]
    for c in range(1, len(split) - 1):
        bodies = node_body[split[c - 1]:split[c]]
        bodies = bodies[bodies >= 0]
        if len(bodies) and bodies[-1] >= out[c]:
            return serial                               # a body's nodes in two ranges
    return out
