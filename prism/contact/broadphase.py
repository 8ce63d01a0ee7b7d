"""Broadphase: sweep-and-prune over bodies, then feature pairs of overlapping bodies (Numba).

Level 1: every body's bounding box (its surface nodes and connections, each grown by its radius),
enlarged by half the Verlet margin, is swept along x with an insertion sort that keeps the order
of the previous call (O(N + swaps) for small motions; the first call sorts from scratch); pairs
overlapping on all three axes go on. Pairs inside one body never occur; pairs of two fixed bodies
are skipped (ground–ground).

Level 2: for a body pair, only the features of A whose box (also enlarged by half the margin)
overlaps B's box, then those of B overlapping the union of those features' boxes, then those of A
overlapping the union of B's (each step exact: a pair of overlapping feature boxes survives it),
are paired, and only when their own boxes overlap and a cheap lower bound of their gap is below the
margin: so candidates stay close to the real contacts. A body with ``GRID_MIN_FEATURES`` or more
features (a wire net, a large ground) is searched through a uniform grid of its feature boxes
built at each refresh (:func:`build_feature_grid`), with the same result in the same order.

The caller refreshes the candidates as soon as *any* node has moved more than half the margin since
the last refresh (Yade checks only an element's first node and misses contacts of elements rotating
about it). Two features whose gap is below the margin at a refresh therefore stay candidates until
they could have touched.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..numba_options import NJ, NJ_NO_NRT
from .narrowphase import EE, EV, FV, VE, VF, VV, core_gap

__all__ = ["body_boxes", "sweep_and_prune", "feature_candidates", "feature_candidates_in_chunks",
           "build_feature_grid", "max_displacement2", "GRID_MIN_FEATURES", "SearchArrays", "SEARCH_ARRAY_FIELDS",
           "search_arrays", "SearchWork", "SEARCH_WORK_FIELDS"]

#: (field, what it holds) of :class:`SearchArrays`, the arrays the feature search of a refresh reads:
#: the features' geometry (the contact topology's, named as in
#: :class:`prism.contact.kernel_arrays.ContactArrays`), each body's features, this refresh's boxes
#: and the grids of the bodies that have one (:func:`build_feature_grid`)
SEARCH_ARRAY_FIELDS = (
    ("node_radius", "radius of every node [m]"),
    ("vert_node", "node of each vertex feature"),
    ("edge_nodes", "the two nodes of each edge feature"),
    ("edge_radius", "radius of each edge feature [m]"),
    ("face_nodes", "the three nodes of each face feature"),
    ("body_vert_ptr", "CSR offsets of each body's vertices"),
    ("body_vert", "those vertices"),
    ("body_edge_ptr", "CSR offsets of each body's edges"),
    ("body_edge", "those edges"),
    ("body_face_ptr", "CSR offsets of each body's faces"),
    ("body_face", "those faces"),
    ("vbox", "(vertices, 6) each vertex's box (min xyz, max xyz) grown by half the margin [m]"),
    ("ebox", "(edges, 6) each edge's box [m]"),
    ("fbox", "(faces, 6) each face's box [m]"),
    ("bbox", "(bodies, 6) each body's box, the union of its features' [m]"),
    ("body_grid", "(bodies,) int64: the grid of each body (-1: none, its features are scanned)"),
    ("grid_geom", "(G, 7) each grid's origin, 1/h and box max corner (build_feature_grid)"),
    ("grid_dims", "(G, 4) int64: each grid's nx, ny, nz and the offset of its cells in cell_ptr"),
    ("cell_ptr", "CSR offsets of every grid cell's items, the grids one after the other"),
    ("items", "the cells' features, each type·2^40 + feature (type 0 vertex, 1 edge, 2 face)"),
)

SearchArrays = namedtuple("SearchArrays", [f[0] for f in SEARCH_ARRAY_FIELDS])
SearchArrays.__doc__ = "The feature search's arrays by name (:data:`SEARCH_ARRAY_FIELDS`)."

#: (field, what it holds) of :class:`SearchWork`, the feature search's work arrays (in the ranges of
#: :func:`feature_candidates_in_chunks`: one of each per range, stacked on a first axis)
SEARCH_WORK_FIELDS = (
    ("scratch", "int64, 6 × the largest body's feature count: the six feature lists of a body pair"),
    ("stamp", "(3, features) int64: the grid query that last saw each feature"),
    ("query", "(1,) int64: the grid queries' counter"),
    ("ubox", "(2, 6) the union boxes of A's and of B's selected features [m]"),
)

SearchWork = namedtuple("SearchWork", [f[0] for f in SEARCH_WORK_FIELDS])
SearchWork.__doc__ = "The feature search's work arrays by name (:data:`SEARCH_WORK_FIELDS`)."


def search_arrays(topology, node_radius, vbox, ebox, fbox, bbox, body_grid, grids) -> SearchArrays:
    """The :class:`SearchArrays` of a contact topology (:mod:`prism.contact.topology`), its nodes'
    radii, the boxes of a refresh, each body's grid (-1: none) and the grids ``(grid_geom,
    grid_dims, cell_ptr, items)``."""
    t = topology
    return SearchArrays(node_radius, t.vert_node, t.edge_nodes, t.edge_radius, t.face_nodes, t.body_vert_ptr,
                        t.body_vert, t.body_edge_ptr, t.body_edge, t.body_face_ptr, t.body_face, vbox, ebox, fbox,
                        bbox, body_grid, *grids)



@njit(**NJ)
def _grow(box, k, x, y, z, r):
    if x - r < box[k, 0]:
        box[k, 0] = x - r
    if y - r < box[k, 1]:
        box[k, 1] = y - r
    if z - r < box[k, 2]:
        box[k, 2] = z - r
    if x + r > box[k, 3]:
        box[k, 3] = x + r
    if y + r > box[k, 4]:
        box[k, 4] = y + r
    if z + r > box[k, 5]:
        box[k, 5] = z + r


@njit(**NJ)
def feature_boxes(pos, node_radius, vert_node, edge_nodes, edge_radius, face_nodes, half_margin,
                  vbox, ebox, fbox):
    """Boxes (min xyz, max xyz) of every vertex, edge and face, enlarged by half the margin."""
    for v in range(vert_node.shape[0]):
        i = vert_node[v]
        r = node_radius[i] + half_margin
        for k in range(3):
            vbox[v, k] = pos[i, k] - r
            vbox[v, 3 + k] = pos[i, k] + r
    for e in range(edge_nodes.shape[0]):
        a = edge_nodes[e, 0]
        b = edge_nodes[e, 1]
        r = edge_radius[e] + half_margin
        for k in range(3):
            lo = min(pos[a, k], pos[b, k])
            hi = max(pos[a, k], pos[b, k])
            ebox[e, k] = lo - r
            ebox[e, 3 + k] = hi + r
    for f in range(face_nodes.shape[0]):
        a = face_nodes[f, 0]
        b = face_nodes[f, 1]
        c = face_nodes[f, 2]
        r = node_radius[a] + half_margin
        for k in range(3):
            fbox[f, k] = min(pos[a, k], pos[b, k], pos[c, k]) - r
            fbox[f, 3 + k] = max(pos[a, k], pos[b, k], pos[c, k]) + r


@njit(inline="always", **NJ)
def _grow_by_box(out, fb, x):
    """Grow the box ``out`` (min xyz, max xyz) to contain feature box ``fb[x]``."""
    for k in range(3):
        if fb[x, k] < out[k]:
            out[k] = fb[x, k]
        if fb[x, 3 + k] > out[3 + k]:
            out[3 + k] = fb[x, 3 + k]


@njit(**NJ)
def body_boxes(n_bodies, body_vert_ptr, body_vert, body_edge_ptr, body_edge, body_face_ptr, body_face,
               vbox, ebox, fbox, bbox):
    for bdy in range(n_bodies):
        for k in range(3):
            bbox[bdy, k] = np.inf
            bbox[bdy, 3 + k] = -np.inf
        for ptr, lst, fb in ((body_vert_ptr, body_vert, vbox), (body_edge_ptr, body_edge, ebox),
                             (body_face_ptr, body_face, fbox)):
            for j in range(ptr[bdy], ptr[bdy + 1]):
                _grow_by_box(bbox[bdy], fb, lst[j])


@njit(inline="always", **NJ)
def _overlap(a, i, b, j):
    return (a[i, 0] <= b[j, 3] and b[j, 0] <= a[i, 3] and a[i, 1] <= b[j, 4] and b[j, 1] <= a[i, 4]
            and a[i, 2] <= b[j, 5] and b[j, 2] <= a[i, 5])


@njit(**NJ)
def sweep_and_prune(bbox, order, body_fixed, group, group_mask, pairs):
    """Body pairs (i < j) whose boxes overlap; ``order`` (persistent) is insertion-sorted by min x.

    A pair is skipped when both bodies are fixed, or when ``group_mask[group[i]] & (1 << group[j])``
    is 0 (collision groups). Returns the number of pairs written, or −(needed) if ``pairs`` is too
    short.
    """
    n = order.shape[0]
    for i in range(1, n):           # insertion sort, O(n + swaps) when nearly sorted
        k = order[i]
        key = bbox[k, 0]
        j = i - 1
        while j >= 0 and bbox[order[j], 0] > key:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = k
    m = 0
    cap = pairs.shape[0]
    for ii in range(n):
        a = order[ii]
        if not np.isfinite(bbox[a, 0]):
            continue
        for jj in range(ii + 1, n):
            b = order[jj]
            if bbox[b, 0] > bbox[a, 3]:
                break
            if body_fixed[a] and body_fixed[b]:
                continue
            if (group_mask[group[a]] >> group[b]) & 1 == 0:
                continue
            if bbox[a, 1] <= bbox[b, 4] and bbox[b, 1] <= bbox[a, 4] and bbox[a, 2] <= bbox[b, 5] \
                    and bbox[b, 2] <= bbox[a, 5]:
                if m < cap:
                    pairs[m, 0] = min(a, b)
                    pairs[m, 1] = max(a, b)
                m += 1
    return m if m <= cap else -m


#: bodies with at least this many surface features get a uniform grid of their feature boxes at
#: every refresh (a wire net or a large ground): pairing them with a stone then visits the cells the
#: stone's box covers, not every feature of the net
GRID_MIN_FEATURES = 256


@njit(**NJ)
def build_feature_grid(bdy, body_vert_ptr, body_vert, body_edge_ptr, body_edge, body_face_ptr, body_face,
                       vbox, ebox, fbox, bbox):
    """Uniform grid of body ``bdy``'s feature boxes: ``(geom, dims, cell_ptr, items)``.

    ``geom`` = (origin x, y, z, 1/h, box max x, y, z), the origin being the body box's min corner;
    ``dims`` = (nx, ny, nz); the items of cell ``(i, j, k)`` (flat index ``(i·ny + j)·nz + k``) are
    ``items[cell_ptr[c]:cell_ptr[c + 1]]``,
    each ``type·2^40 + feature`` (type 0 vertex, 1 edge, 2 face), in increasing feature order per
    type. The cell size h is at least the largest feature box extent, so a feature spans at most two
    cells per axis; it grows (× 1.25) until there are at most 8 cells per feature."""
    n_feat = 0
    h = 0.0
    for ptr, lst, fb in ((body_vert_ptr, body_vert, vbox), (body_edge_ptr, body_edge, ebox),
                         (body_face_ptr, body_face, fbox)):
        n_feat += ptr[bdy + 1] - ptr[bdy]
        for j in range(ptr[bdy], ptr[bdy + 1]):
            x = lst[j]
            for k in range(3):
                h = max(h, fb[x, 3 + k] - fb[x, k])
    geom = np.empty(7)
    dims = np.ones(3, dtype=np.int64)
    for k in range(3):
        geom[k] = bbox[bdy, k]
        geom[4 + k] = bbox[bdy, 3 + k]
    h = max(h, 1e-300)
    while True:
        for k in range(3):
            dims[k] = max(1, int(math.ceil((bbox[bdy, 3 + k] - bbox[bdy, k]) / h)))
        if dims[0] * dims[1] * dims[2] <= 8 * max(n_feat, 1):
            break
        h *= 1.25
    geom[3] = 1.0 / h
    n_cells = dims[0] * dims[1] * dims[2]
    count = np.zeros(n_cells + 1, dtype=np.int64)
    items = np.empty(0, dtype=np.int64)
    for t, (ptr, lst, fb) in enumerate(((body_vert_ptr, body_vert, vbox), (body_edge_ptr, body_edge, ebox),
                                        (body_face_ptr, body_face, fbox))):
        _grid_visit(bdy, t, ptr, lst, fb, geom, dims, count, items, False)
    for c in range(n_cells):
        count[c + 1] += count[c]
    items = np.empty(count[n_cells], dtype=np.int64)
    fill = count.copy()
    for t, (ptr, lst, fb) in enumerate(((body_vert_ptr, body_vert, vbox), (body_edge_ptr, body_edge, ebox),
                                        (body_face_ptr, body_face, fbox))):
        _grid_visit(bdy, t, ptr, lst, fb, geom, dims, fill, items, True)
    return geom, dims, count, items


@njit(inline="always", **NJ)
def _grid_visit(bdy, t, ptr, lst, fb, geom, dims, count, items, write):
    """Count (``write`` False: ``count[c + 1]``) or place (``items[count[c]]``, advancing it) the
    features of one type of body ``bdy`` in every cell their boxes cover."""
    for j in range(ptr[bdy], ptr[bdy + 1]):
        x = lst[j]
        i0, i1, j0, j1, k0, k1 = _cell_range(geom, dims, fb[x, 0], fb[x, 1], fb[x, 2], fb[x, 3], fb[x, 4], fb[x, 5])
        for ci in range(i0, i1 + 1):
            for cj in range(j0, j1 + 1):
                for ck in range(k0, k1 + 1):
                    c = (ci * dims[1] + cj) * dims[2] + ck
                    if write:
                        items[count[c]] = (t << 40) + x
                        count[c] += 1
                    else:
                        count[c + 1] += 1


@njit(inline="always", **NJ)
def _cell_range(geom, dims, x0, y0, z0, x1, y1, z1):
    """Cell index ranges (clamped to the grid) covering the box (x0, y0, z0)–(x1, y1, z1)."""
    inv = geom[3]
    i0 = min(max(int(math.floor((x0 - geom[0]) * inv)), 0), dims[0] - 1)
    i1 = min(max(int(math.floor((x1 - geom[0]) * inv)), 0), dims[0] - 1)
    j0 = min(max(int(math.floor((y0 - geom[1]) * inv)), 0), dims[1] - 1)
    j1 = min(max(int(math.floor((y1 - geom[1]) * inv)), 0), dims[1] - 1)
    k0 = min(max(int(math.floor((z0 - geom[2]) * inv)), 0), dims[2] - 1)
    k1 = min(max(int(math.floor((z1 - geom[2]) * inv)), 0), dims[2] - 1)
    return i0, i1, j0, j1, k0, k1


@njit(inline="always", **NJ)
def _box_overlap(a, i, box):
    return (a[i, 0] <= box[3] and box[0] <= a[i, 3] and a[i, 1] <= box[4] and box[1] <= a[i, 4]
            and a[i, 2] <= box[5] and box[2] <= a[i, 5])


@njit(inline="always", **NJ)
def _filter(src, lo, hi, fbox, box, out):
    """``src[lo:hi]``'s features whose boxes overlap ``box``, in order, into ``out``; returns their
    count. ``out`` may be ``src`` itself with ``lo`` = 0 (in-place: writes never pass the reads)."""
    n = 0
    for j in range(lo, hi):
        x = src[j]
        if _box_overlap(fbox, x, box):
            out[n] = x
            n += 1
    return n


@njit(inline="always", **NJ)
def _sort_ints(a, n):
    """Insertion sort of a[:n] (the lists are short and nearly sorted)."""
    for i in range(1, n):
        k = a[i]
        j = i - 1
        while j >= 0 and a[j] > k:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = k


@njit(inline="always", **NJ)
def _grid_select(g, sa, box, stamp, query, out_v, out_e, out_f):
    """The grid version of :func:`_filter` over a body's lists, for the three feature types at once:
    the same features in the same (increasing) order, those of grid ``g`` of ``sa``
    (:class:`SearchArrays`) whose boxes overlap ``box``, into ``out_v``, ``out_e``, ``out_f``.
    ``stamp`` (one row per type, one entry per feature) marks the features already seen by query
    ``query``."""
    grid_geom, grid_dims, cell_ptr, items = sa.grid_geom, sa.grid_dims, sa.cell_ptr, sa.items
    vbox, ebox, fbox = sa.vbox, sa.ebox, sa.fbox
    geom = grid_geom[g]
    dims = grid_dims[g, 0:3]
    off = grid_dims[g, 3]
    nv = 0
    ne = 0
    nf = 0
    if (box[3] < geom[0] or box[4] < geom[1] or box[5] < geom[2] or box[0] > geom[4] or box[1] > geom[5]
            or box[2] > geom[6]):
        return 0, 0, 0          # the query misses the body's box, so every feature box
    i0, i1, j0, j1, k0, k1 = _cell_range(geom, dims, box[0], box[1], box[2], box[3], box[4], box[5])
    for ci in range(i0, i1 + 1):
        for cj in range(j0, j1 + 1):
            for ck in range(k0, k1 + 1):
                c = off + (ci * dims[1] + cj) * dims[2] + ck
                for it in range(cell_ptr[c], cell_ptr[c + 1]):
                    code = items[it]
                    t = code >> 40
                    x = code - (t << 40)
                    if stamp[t, x] == query:
                        continue
                    stamp[t, x] = query
                    if t == 0:
                        if _box_overlap(vbox, x, box):
                            out_v[nv] = x
                            nv += 1
                    elif t == 1:
                        if _box_overlap(ebox, x, box):
                            out_e[ne] = x
                            ne += 1
                    elif _box_overlap(fbox, x, box):
                        out_f[nf] = x
                        nf += 1
    _sort_ints(out_v, nv)
    _sort_ints(out_e, ne)
    _sort_ints(out_f, nf)
    return nv, ne, nf


@njit(**NJ_NO_NRT)      # per body pair, at a refresh: out of line (two call sites)
def _select_all(bdy, box, sa, stamp, query, out_v, out_e, out_f):
    """Body ``bdy``'s vertices, edges and faces whose boxes overlap ``box``, in increasing order,
    into ``out_v``, ``out_e``, ``out_f`` (through its grid if it has one: ``stamp``, ``query`` its
    work arrays, :class:`SearchWork`): their three counts."""
    g = sa.body_grid[bdy]
    if g >= 0:
        query[0] += 1
        return _grid_select(g, sa, box, stamp, query[0], out_v, out_e, out_f)
    return (_filter(sa.body_vert, sa.body_vert_ptr[bdy], sa.body_vert_ptr[bdy + 1], sa.vbox, box, out_v),
            _filter(sa.body_edge, sa.body_edge_ptr[bdy], sa.body_edge_ptr[bdy + 1], sa.ebox, box, out_e),
            _filter(sa.body_face, sa.body_face_ptr[bdy], sa.body_face_ptr[bdy + 1], sa.fbox, box, out_f))


@njit(inline="always", **NJ)
def _union_box(lv, nv, le, ne, lf, nf, sa, out):
    """Bounding box of the boxes (those of ``sa``, :class:`SearchArrays`) of the listed features
    ``lv[:nv]``, ``le[:ne]``, ``lf[:nf]`` into ``out`` (empty: lo > hi)."""
    vbox, ebox, fbox = sa.vbox, sa.ebox, sa.fbox
    for k in range(3):
        out[k] = np.inf
        out[3 + k] = -np.inf
    for lst, n, fb in ((lv, nv, vbox), (le, ne, ebox), (lf, nf, fbox)):
        for i in range(n):
            _grow_by_box(out, fb, lst[i])


@njit(inline="always", **NJ)
def _edge_gap_bound(fa, fb, pos, edge_nodes, edge_radius):
    """A cheap lower bound of the core gap of edges fa and fb (below the true one by a rounding
    allowance): the larger of their separation along the line joining their midpoints and the
    distance between their lines (used only when they are not nearly parallel, where the cross
    product would lose its accuracy). It spares most edge pairs whose thick boxes overlap the exact
    segment–segment distance."""
    a0 = edge_nodes[fa, 0]
    a1 = edge_nodes[fa, 1]
    b0 = edge_nodes[fb, 0]
    b1 = edge_nodes[fb, 1]
    ux, uy, uz = pos[a1, 0] - pos[a0, 0], pos[a1, 1] - pos[a0, 1], pos[a1, 2] - pos[a0, 2]
    vx, vy, vz = pos[b1, 0] - pos[b0, 0], pos[b1, 1] - pos[b0, 1], pos[b1, 2] - pos[b0, 2]
    dx = 0.5 * ((pos[b0, 0] + pos[b1, 0]) - (pos[a0, 0] + pos[a1, 0]))
    dy = 0.5 * ((pos[b0, 1] + pos[b1, 1]) - (pos[a0, 1] + pos[a1, 1]))
    dz = 0.5 * ((pos[b0, 2] + pos[b1, 2]) - (pos[a0, 2] + pos[a1, 2]))
    lu = math.sqrt(ux * ux + uy * uy + uz * uz)
    lv = math.sqrt(vx * vx + vy * vy + vz * vz)
    dd = math.sqrt(dx * dx + dy * dy + dz * dz)
    best = -np.inf
    if dd > 0.0:
        best = dd - 0.5 * (abs(ux * dx + uy * dy + uz * dz) + abs(vx * dx + vy * dy + vz * dz)) / dd
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 1e-3 * lu * lv:
        best = max(best, abs(dx * nx + dy * ny + dz * nz) / nn)
    return best - 1e-9 * (dd + lu + lv) - edge_radius[fa] - edge_radius[fb]


@njit(**NJ_NO_NRT)
def feature_candidates(pairs, n_pairs, sa, pos, margin, work, cand, gap0):
    """Candidate feature pairs of the body pairs ``pairs[:n_pairs]``: rows (kind, feature of A,
    feature of B, A, B) into ``cand``, the features' arrays and boxes those of ``sa``
    (:class:`SearchArrays`) at the positions ``pos``.

    A pair is kept when the features' enlarged boxes overlap and the lower bound of their gap
    (:func:`prism.contact.narrowphase.core_gap`) is below the ``margin`` (edge pairs whose cheaper
    bound :func:`_edge_gap_bound` already reaches the margin are not computed); ``gap0`` receives
    that gap (the narrowphase skips the pair while the nodes' displacements since cannot have closed
    it).

    The features paired are narrowed in three exact steps: A's features overlapping B's box, then
    B's features overlapping the union U_A of those features' boxes, then A's overlapping the union
    U_B of B's — a pair of overlapping feature boxes survives every step, so the candidates (and
    their order) are those of pairing all features of A and B. Bodies with a grid
    (``sa.body_grid`` ≥ 0, :func:`build_feature_grid`) are searched through it.

    ``work`` (:class:`SearchWork`): ``scratch`` at least as long as the largest body's feature
    count × 6, ``stamp`` (3 × max feature count), ``query`` (1,) and ``ubox`` (2, 6).
    Returns the number of candidates written, or −(needed) if ``cand`` is too short.
    """
    return _candidates_of_pairs(np.int64(0), n_pairs, pairs, sa, pos, margin, work, cand, gap0)


@njit(parallel=True, **NJ_NO_NRT)
def feature_candidates_in_chunks(pair_split, pairs, sa, pos, margin, work, cand, gap0, counts):
    """:func:`feature_candidates` of the body pairs ``pair_split[c]:pair_split[c+1]`` for each
    range c on Numba's threads, into range c's own arrays ``cand[c]``, ``gap0[c]`` with its own work
    arrays (``work``: a :class:`SearchWork` of arrays with one row per range); ``counts[c]``
    receives its count (or −needed). Concatenated in range order they are the serial candidates, in
    the same order."""
    for ch in prange(pair_split.shape[0] - 1):
        own = SearchWork(work.scratch[ch], work.stamp[ch], work.query[ch], work.ubox[ch])
        counts[ch] = _candidates_of_pairs(pair_split[ch], pair_split[ch + 1], pairs, sa, pos, margin, own, cand[ch],
                                          gap0[ch])


@njit(**NJ_NO_NRT)
def _candidates_of_pairs(p0, p1, pairs, sa, pos, margin, work, cand, gap0):
    """The candidates of body pairs p0 <= p < p1 (see :func:`feature_candidates`)."""
    bbox, vbox, ebox, fbox = sa.bbox, sa.vbox, sa.ebox, sa.fbox
    node_radius, vert_node, edge_nodes, edge_radius, face_nodes = (sa.node_radius, sa.vert_node, sa.edge_nodes,
                                                                   sa.edge_radius, sa.face_nodes)
    scratch, stamp, query, ubox = work.scratch, work.stamp, work.query, work.ubox
    m = 0
    cap = cand.shape[0]
    nsc = scratch.shape[0] // 6
    va = scratch[0:nsc]
    ea = scratch[nsc:2 * nsc]
    fa = scratch[2 * nsc:3 * nsc]
    vb = scratch[3 * nsc:4 * nsc]
    eb = scratch[4 * nsc:5 * nsc]
    fb = scratch[5 * nsc:6 * nsc]
    ua = ubox[0]
    ub = ubox[1]
    for p in range(p0, p1):
        A = pairs[p, 0]
        B = pairs[p, 1]
        nva, nea, nfa = _select_all(A, bbox[B], sa, stamp, query, va, ea, fa)
        if nva + nea + nfa == 0:
            continue
        _union_box(va, nva, ea, nea, fa, nfa, sa, ua)
        nvb, neb, nfb = _select_all(B, ua, sa, stamp, query, vb, eb, fb)
        if nvb + neb + nfb == 0:
            continue
        _union_box(vb, nvb, eb, neb, fb, nfb, sa, ub)
        nva = _filter(va, 0, nva, vbox, ub, va)
        nea = _filter(ea, 0, nea, ebox, ub, ea)
        nfa = _filter(fa, 0, nfa, fbox, ub, fa)
        for kind in range(6):
            if kind == VV:
                la, na, boxa, lb, nb, boxb = va, nva, vbox, vb, nvb, vbox
            elif kind == VE:
                la, na, boxa, lb, nb, boxb = va, nva, vbox, eb, neb, ebox
            elif kind == EV:
                la, na, boxa, lb, nb, boxb = ea, nea, ebox, vb, nvb, vbox
            elif kind == VF:
                la, na, boxa, lb, nb, boxb = va, nva, vbox, fb, nfb, fbox
            elif kind == FV:
                la, na, boxa, lb, nb, boxb = fa, nfa, fbox, vb, nvb, vbox
            else:
                la, na, boxa, lb, nb, boxb = ea, nea, ebox, eb, neb, ebox
            for i in range(na):
                x = la[i]
                for j in range(nb):
                    y = lb[j]
                    if not _overlap(boxa, x, boxb, y):
                        continue
                    if kind == EE and _edge_gap_bound(x, y, pos, edge_nodes, edge_radius) >= margin:
                        continue            # the exact gap is larger still
                    g = core_gap(kind, x, y, pos, node_radius, vert_node, edge_nodes, edge_radius, face_nodes)
                    if g < margin:
                        if m < cap:
                            gap0[m] = g
                            cand[m, 0] = kind
                            cand[m, 1] = x
                            cand[m, 2] = y
                            cand[m, 3] = A
                            cand[m, 4] = B
                        m += 1
    return m if m <= cap else -m


@njit(**NJ)
def max_displacement2(pos, ref):
    """Largest squared displacement of any node since ``ref``."""
    best = 0.0
    for i in range(pos.shape[0]):
        d = (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2 + (pos[i, 2] - ref[i, 2]) ** 2
        if d > best:
            best = d
    return best
