"""Broadphase: sweep-and-prune over bodies, then feature pairs of overlapping bodies (Numba).

Level 1: every body's bounding box (its surface nodes and connections, each grown by its radius),
enlarged by half the Verlet margin, is swept along x with an insertion sort that keeps the order
of the previous call (O(N + swaps) for small motions; the first call sorts from scratch); pairs
overlapping on all three axes go on. Pairs inside one body never occur; pairs of two fixed bodies
are skipped (ground–ground).

Level 2: for a body pair, only the features of A whose box (also enlarged by half the margin)
overlaps B's box, and those of B overlapping A's box, are paired, and only when their own boxes
overlap and a cheap lower bound of their gap is below the margin: so candidates stay close to the
real contacts.

The caller refreshes the candidates as soon as *any* node has moved more than half the margin since
the last refresh (Yade checks only an element's first node and misses contacts of elements rotating
about it). Two features whose gap is below the margin at a refresh therefore stay candidates until
they could have touched.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .narrowphase import EE, EV, FV, VE, VF, VV, core_gap

__all__ = ["body_boxes", "sweep_and_prune", "feature_candidates", "max_displacement2"]

_NJ = dict(cache=True, error_model="numpy")
_NJ_NO_NRT = dict(_NJ, _nrt=False)      # kernels that allocate nothing: see prism.contact.law


@njit(**_NJ)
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


@njit(**_NJ)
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


@njit(**_NJ)
def body_boxes(n_bodies, body_vert_ptr, body_vert, body_edge_ptr, body_edge, body_face_ptr, body_face,
               vbox, ebox, fbox, bbox):
    for bdy in range(n_bodies):
        for k in range(3):
            bbox[bdy, k] = np.inf
            bbox[bdy, 3 + k] = -np.inf
        for ptr, lst, fb in ((body_vert_ptr, body_vert, vbox), (body_edge_ptr, body_edge, ebox),
                             (body_face_ptr, body_face, fbox)):
            for j in range(ptr[bdy], ptr[bdy + 1]):
                x = lst[j]
                for k in range(3):
                    if fb[x, k] < bbox[bdy, k]:
                        bbox[bdy, k] = fb[x, k]
                    if fb[x, 3 + k] > bbox[bdy, 3 + k]:
                        bbox[bdy, 3 + k] = fb[x, 3 + k]


@njit(inline="always", **_NJ)
def _overlap(a, i, b, j):
    return (a[i, 0] <= b[j, 3] and b[j, 0] <= a[i, 3] and a[i, 1] <= b[j, 4] and b[j, 1] <= a[i, 4]
            and a[i, 2] <= b[j, 5] and b[j, 2] <= a[i, 5])


@njit(**_NJ)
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


@njit(**_NJ)
def _select(ptr, lst, fbox, bdy, other_box, other, out):
    n = 0
    for j in range(ptr[bdy], ptr[bdy + 1]):
        x = lst[j]
        if _overlap(fbox, x, other_box, other):
            out[n] = x
            n += 1
    return n


@njit(**_NJ_NO_NRT)
def feature_candidates(pairs, n_pairs, bbox, body_vert_ptr, body_vert, body_edge_ptr, body_edge,
                       body_face_ptr, body_face, vbox, ebox, fbox, scratch, cand,
                       pos, node_radius, vert_node, edge_nodes, edge_radius, face_nodes, margin, gap0):
    """Candidate feature pairs of the body pairs: rows (kind, feature of A, feature of B, A, B).

    A pair is kept when the features' enlarged boxes overlap and the lower bound of their gap
    (:func:`prism.contact.narrowphase.core_gap`) is below the margin; ``gap0`` receives that gap
    (the narrowphase skips the pair while the nodes' displacements since cannot have closed it).

    ``scratch`` is an int64 work array at least as long as the largest body's feature count × 6.
    Returns the number of candidates written, or −(needed) if ``cand`` is too short.
    """
    m = 0
    cap = cand.shape[0]
    nsc = scratch.shape[0] // 6
    for p in range(n_pairs):
        A = pairs[p, 0]
        B = pairs[p, 1]
        va = scratch[0:nsc]
        ea = scratch[nsc:2 * nsc]
        fa = scratch[2 * nsc:3 * nsc]
        vb = scratch[3 * nsc:4 * nsc]
        eb = scratch[4 * nsc:5 * nsc]
        fb = scratch[5 * nsc:6 * nsc]
        nva = _select(body_vert_ptr, body_vert, vbox, A, bbox, B, va)
        nea = _select(body_edge_ptr, body_edge, ebox, A, bbox, B, ea)
        nfa = _select(body_face_ptr, body_face, fbox, A, bbox, B, fa)
        nvb = _select(body_vert_ptr, body_vert, vbox, B, bbox, A, vb)
        neb = _select(body_edge_ptr, body_edge, ebox, B, bbox, A, eb)
        nfb = _select(body_face_ptr, body_face, fbox, B, bbox, A, fb)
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


@njit(**_NJ)
def max_displacement2(pos, ref):
    """Largest squared displacement of any node since ``ref``."""
    best = 0.0
    for i in range(pos.shape[0]):
        d = (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2 + (pos[i, 2] - ref[i, 2]) ** 2
        if d > best:
            best = d
    return best
