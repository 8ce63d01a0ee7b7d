"""Narrowphase: contact geometry of a candidate feature pair (Numba kernels).

For a pair of surface features of two bodies (see :mod:`prism.contact.topology`) the kernel finds
the closest points ``p_A``, ``p_B`` of their core primitives (point, segment, triangle), checks that
each lies in the other feature's Voronoi region, and returns the overlap
``δ = r_A + r_B − |p_B − p_A|``, the unit normal ``n`` from A to B, the contact point midway between
the two surfaces, and the nodes and weights that spread a force over each side (1 for a vertex, the
lever rule on a connection, barycentric on a pfacet).

Feature pair types: VV, VE, EV, VF, FV, EE (vertex, edge, face of body A first). Edge–face and
face–face touching appear as the manifold of VF/FV and EE contacts at their ends; two parallel
overlapping edges touch through the vertex–edge contacts at the two ends of their overlap.

Region tests use the same floating-point expressions on both sides of every boundary (vertex | edge:
``(P − x_a)·(x_b − x_a)``; edge | face: ``(P − x_lo)·t`` with ``t`` the face's unit in-plane
inward normal of the edge), so neighbouring features' tests are exact complements: a touching point
sliding from a face onto an edge or over a vertex is always owned by exactly one pair and the force
passes on continuously.
"""
from __future__ import annotations

import math

from numba import njit

from .distance import _pt_seg, _pt_tri, _seg_seg

__all__ = ["VV", "VE", "EV", "VF", "FV", "EE", "PAIR_NAMES", "pair_geometry", "core_gap",
           "vertex_region", "edge_region", "face_region"]

VV, VE, EV, VF, FV, EE = 0, 1, 2, 3, 4, 5
PAIR_NAMES = ("vertex-vertex", "vertex-edge", "edge-vertex", "vertex-face", "face-vertex", "edge-edge")

_NJ = dict(cache=True, error_model="numpy")


@njit(inline="always", **_NJ)
def _inward(pos, lo, hi, third):
    """Unit vector in the plane of (lo, hi, third), ⊥ to edge lo→hi, pointing towards ``third``."""
    ex, ey, ez = pos[hi, 0] - pos[lo, 0], pos[hi, 1] - pos[lo, 1], pos[hi, 2] - pos[lo, 2]
    wx, wy, wz = pos[third, 0] - pos[lo, 0], pos[third, 1] - pos[lo, 1], pos[third, 2] - pos[lo, 2]
    k = (wx * ex + wy * ey + wz * ez) / (ex * ex + ey * ey + ez * ez)
    tx, ty, tz = wx - k * ex, wy - k * ey, wz - k * ez
    inv = 1.0 / math.sqrt(tx * tx + ty * ty + tz * tz)
    return tx * inv, ty * inv, tz * inv


@njit(inline="always", **_NJ)
def vertex_region(pos, vert_node, vert_nbr_ptr, vert_nbr, v, px, py, pz):
    """P in vertex v's region: (P − x_v)·(x_nbr − x_v) ≤ 0 for every neighbour along connections."""
    i = vert_node[v]
    x0, x1, x2 = pos[i, 0], pos[i, 1], pos[i, 2]
    dx, dy, dz = px - x0, py - x1, pz - x2
    for k in range(vert_nbr_ptr[v], vert_nbr_ptr[v + 1]):
        j = vert_nbr[k]
        if dx * (pos[j, 0] - x0) + dy * (pos[j, 1] - x1) + dz * (pos[j, 2] - x2) > 0.0:
            return False
    return True


@njit(inline="always", **_NJ)
def edge_wedge(pos, edge_nodes, edge_faces, edge_third, e, px, py, pz):
    """P behind both adjacent faces' in-plane inward normals of edge e (always true for a wire)."""
    a = edge_nodes[e, 0]
    b = edge_nodes[e, 1]
    for slot in range(2):
        f = edge_faces[e, slot]
        if f < 0:
            continue
        tx, ty, tz = _inward(pos, a, b, edge_third[e, slot])
        if (px - pos[a, 0]) * tx + (py - pos[a, 1]) * ty + (pz - pos[a, 2]) * tz > 0.0:
            return False
    return True


@njit(inline="always", **_NJ)
def edge_region(pos, edge_nodes, edge_faces, edge_third, e, px, py, pz):
    """P in edge e's region: beyond neither end (the exact complement of the end vertices' cone
    tests), and behind both adjacent faces' inward normals."""
    a = edge_nodes[e, 0]
    b = edge_nodes[e, 1]
    if (px - pos[a, 0]) * (pos[b, 0] - pos[a, 0]) + (py - pos[a, 1]) * (pos[b, 1] - pos[a, 1]) \
            + (pz - pos[a, 2]) * (pos[b, 2] - pos[a, 2]) <= 0.0:
        return False
    if (px - pos[b, 0]) * (pos[a, 0] - pos[b, 0]) + (py - pos[b, 1]) * (pos[a, 1] - pos[b, 1]) \
            + (pz - pos[b, 2]) * (pos[a, 2] - pos[b, 2]) <= 0.0:
        return False
    return edge_wedge(pos, edge_nodes, edge_faces, edge_third, e, px, py, pz)


@njit(inline="always", **_NJ)
def _end_leads_inward(pos, end, other, s0, s1):
    """For the end node ``end`` of an edge (other end ``other``) and a second segment s0–s1: True if
    the closest point Q of s0–s1 to ``end`` satisfies (Q − x_end)·(x_other − x_end) > 0, i.e. the
    closest points of the two edges are not at this end (the same expression as the vertex cone
    test of that end: exact complements, no gap and no double contact)."""
    t, qx, qy, qz, d2 = _pt_seg(pos[end, 0], pos[end, 1], pos[end, 2], pos[s0, 0], pos[s0, 1], pos[s0, 2],
                                pos[s1, 0], pos[s1, 1], pos[s1, 2])
    x0, x1, x2 = pos[end, 0], pos[end, 1], pos[end, 2]
    return (qx - x0) * (pos[other, 0] - x0) + (qy - x1) * (pos[other, 1] - x1) \
        + (qz - x2) * (pos[other, 2] - x2) > 0.0


@njit(inline="always", **_NJ)
def face_region(pos, face_nodes, face_edges, face_flat_sign, edge_nodes, edge_faces, edge_third, f,
                px, py, pz):
    """P in face f's region: in front of it, and strictly inside each real edge (flat edges: the
    owning face takes the boundary). Returns (inside, u, v, w) with the barycentrics of P's projection."""
    a = face_nodes[f, 0]
    b = face_nodes[f, 1]
    c = face_nodes[f, 2]
    abx, aby, abz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    acx, acy, acz = pos[c, 0] - pos[a, 0], pos[c, 1] - pos[a, 1], pos[c, 2] - pos[a, 2]
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    if (px - pos[a, 0]) * nx + (py - pos[a, 1]) * ny + (pz - pos[a, 2]) * nz <= 0.0:
        return False, 0.0, 0.0, 0.0
    for k in range(3):
        e = face_edges[f, k]
        lo = edge_nodes[e, 0]
        hi = edge_nodes[e, 1]
        sgn = face_flat_sign[f, k]
        if sgn == 0:
            third = face_nodes[f, (k + 2) % 3]
            tx, ty, tz = _inward(pos, lo, hi, third)
            if (px - pos[lo, 0]) * tx + (py - pos[lo, 1]) * ty + (pz - pos[lo, 2]) * tz <= 0.0:
                return False, 0.0, 0.0, 0.0
        else:
            # the shared in-plane vector of a flat edge, from its lower-index face
            slot = 0 if edge_faces[e, 0] < edge_faces[e, 1] else 1
            tx, ty, tz = _inward(pos, lo, hi, edge_third[e, slot])
            side = (px - pos[lo, 0]) * tx + (py - pos[lo, 1]) * ty + (pz - pos[lo, 2]) * tz
            if sgn > 0:
                if side < 0.0:
                    return False, 0.0, 0.0, 0.0
            elif side >= 0.0:
                return False, 0.0, 0.0, 0.0
    # barycentrics of the projection of P
    nn = nx * nx + ny * ny + nz * nz
    h = ((px - pos[a, 0]) * nx + (py - pos[a, 1]) * ny + (pz - pos[a, 2]) * nz) / nn
    sx, sy, sz = px - h * nx, py - h * ny, pz - h * nz
    # u = area(s, b, c)/area, v = area(a, s, c)/area
    bsx, bsy, bsz = sx - pos[b, 0], sy - pos[b, 1], sz - pos[b, 2]
    bcx, bcy, bcz = pos[c, 0] - pos[b, 0], pos[c, 1] - pos[b, 1], pos[c, 2] - pos[b, 2]
    u = ((bcy * bsz - bcz * bsy) * nx + (bcz * bsx - bcx * bsz) * ny + (bcx * bsy - bcy * bsx) * nz) / nn
    csx, csy, csz = sx - pos[c, 0], sy - pos[c, 1], sz - pos[c, 2]
    cax, cay, caz = pos[a, 0] - pos[c, 0], pos[a, 1] - pos[c, 1], pos[a, 2] - pos[c, 2]
    v = ((cay * csz - caz * csy) * nx + (caz * csx - cax * csz) * ny + (cax * csy - cay * csx) * nz) / nn
    u = min(max(u, 0.0), 1.0)
    v = min(max(v, 0.0), 1.0 - u)
    return True, u, v, 1.0 - u - v


@njit(inline="always", **_NJ)
def core_gap(kind, fa, fb, pos, node_radius, vert_node, edge_nodes, edge_radius, face_nodes):
    """Gap ``|p_B − p_A| − r_A − r_B`` of the closest points of a feature pair's cores, regions not
    considered (a lower bound of the gap of the contact the pair can make)."""
    if kind == VV or kind == VE or kind == VF:
        ia = vert_node[fa]
        px, py, pz = pos[ia, 0], pos[ia, 1], pos[ia, 2]
        ra = node_radius[ia]
        other = fb
        other_kind = 0 if kind == VV else (1 if kind == VE else 2)
    elif kind == EV or kind == FV:
        ib = vert_node[fb]
        px, py, pz = pos[ib, 0], pos[ib, 1], pos[ib, 2]
        ra = node_radius[ib]
        other = fa
        other_kind = 1 if kind == EV else 2
    else:
        a0, a1, b0, b1 = edge_nodes[fa, 0], edge_nodes[fa, 1], edge_nodes[fb, 0], edge_nodes[fb, 1]
        r = _seg_seg(pos[a0, 0], pos[a0, 1], pos[a0, 2], pos[a1, 0], pos[a1, 1], pos[a1, 2],
                     pos[b0, 0], pos[b0, 1], pos[b0, 2], pos[b1, 0], pos[b1, 1], pos[b1, 2])
        return math.sqrt(r[8]) - edge_radius[fa] - edge_radius[fb]
    if other_kind == 0:
        j = vert_node[other]
        d = math.sqrt((px - pos[j, 0]) ** 2 + (py - pos[j, 1]) ** 2 + (pz - pos[j, 2]) ** 2)
        return d - ra - node_radius[j]
    if other_kind == 1:
        b0, b1 = edge_nodes[other, 0], edge_nodes[other, 1]
        t, qx, qy, qz, d2 = _pt_seg(px, py, pz, pos[b0, 0], pos[b0, 1], pos[b0, 2], pos[b1, 0], pos[b1, 1],
                                    pos[b1, 2])
        return math.sqrt(d2) - ra - edge_radius[other]
    a, b, c = face_nodes[other, 0], face_nodes[other, 1], face_nodes[other, 2]
    r = _pt_tri(px, py, pz, pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2],
                pos[c, 0], pos[c, 1], pos[c, 2])
    return math.sqrt(r[6]) - ra - node_radius[a]


@njit(inline="always", **_NJ)
def pair_geometry(kind, fa, fb, pos, node_radius, vert_node, vert_nbr_ptr, vert_nbr, edge_nodes,
                  edge_radius, edge_faces, edge_third, face_nodes, face_edges, face_flat_sign,
                  c_nodes, c_w, row):
    """Geometry of candidate pair ``(kind, fa, fb)`` (callers first reject pairs whose
    :func:`core_gap` is ≥ 0, except edge–edge pairs, which this function checks itself).

    Fills row ``row`` of ``c_nodes``/``c_w`` (slots 0–2: side A, 3–5: side B; unused slots get
    node -1, weight 0) and
    returns ``(touching, overlap, nx, ny, nz, cx, cy, cz)``; ``touching`` is False when a closest
    point lies outside the other feature's region, the cores coincide, or the overlap is ≤ 0.
    """
    for k in range(6):
        c_nodes[row, k] = -1
        c_w[row, k] = 0.0
    ra = 0.0
    rb = 0.0
    if kind == VV or kind == VE or kind == VF:
        ia = vert_node[fa]
        pax, pay, paz = pos[ia, 0], pos[ia, 1], pos[ia, 2]
        ra = node_radius[ia]
        c_nodes[row, 0] = ia
        c_w[row, 0] = 1.0
        if kind == VV:
            ib = vert_node[fb]
            pbx, pby, pbz = pos[ib, 0], pos[ib, 1], pos[ib, 2]
            rb = node_radius[ib]
            c_nodes[row, 3] = ib
            c_w[row, 3] = 1.0
            if not vertex_region(pos, vert_node, vert_nbr_ptr, vert_nbr, fb, pax, pay, paz):
                return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        elif kind == VE:
            b0 = edge_nodes[fb, 0]
            b1 = edge_nodes[fb, 1]
            if not edge_region(pos, edge_nodes, edge_faces, edge_third, fb,
                               pax, pay, paz):
                return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            t, pbx, pby, pbz, d2 = _pt_seg(pax, pay, paz, pos[b0, 0], pos[b0, 1], pos[b0, 2],
                                           pos[b1, 0], pos[b1, 1], pos[b1, 2])
            rb = edge_radius[fb]
            c_nodes[row, 3] = b0
            c_nodes[row, 4] = b1
            c_w[row, 3] = 1.0 - t
            c_w[row, 4] = t
        else:  # VF
            inside, u, v, w = face_region(pos, face_nodes, face_edges, face_flat_sign, edge_nodes,
                                          edge_faces, edge_third, fb, pax, pay, paz)
            if not inside:
                return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            f0, f1, f2 = face_nodes[fb, 0], face_nodes[fb, 1], face_nodes[fb, 2]
            pbx = u * pos[f0, 0] + v * pos[f1, 0] + w * pos[f2, 0]
            pby = u * pos[f0, 1] + v * pos[f1, 1] + w * pos[f2, 1]
            pbz = u * pos[f0, 2] + v * pos[f1, 2] + w * pos[f2, 2]
            rb = node_radius[f0]
            c_nodes[row, 3], c_nodes[row, 4], c_nodes[row, 5] = f0, f1, f2
            c_w[row, 3], c_w[row, 4], c_w[row, 5] = u, v, w
        if kind == VV and not vertex_region(pos, vert_node, vert_nbr_ptr, vert_nbr, fa, pbx, pby, pbz):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    elif kind == EV or kind == FV:
        ib = vert_node[fb]
        pbx, pby, pbz = pos[ib, 0], pos[ib, 1], pos[ib, 2]
        rb = node_radius[ib]
        c_nodes[row, 3] = ib
        c_w[row, 3] = 1.0
        if kind == EV:
            a0 = edge_nodes[fa, 0]
            a1 = edge_nodes[fa, 1]
            if not edge_region(pos, edge_nodes, edge_faces, edge_third, fa,
                               pbx, pby, pbz):
                return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            t, pax, pay, paz, d2 = _pt_seg(pbx, pby, pbz, pos[a0, 0], pos[a0, 1], pos[a0, 2],
                                           pos[a1, 0], pos[a1, 1], pos[a1, 2])
            ra = edge_radius[fa]
            c_nodes[row, 0] = a0
            c_nodes[row, 1] = a1
            c_w[row, 0] = 1.0 - t
            c_w[row, 1] = t
        else:  # FV
            inside, u, v, w = face_region(pos, face_nodes, face_edges, face_flat_sign, edge_nodes,
                                          edge_faces, edge_third, fa, pbx, pby, pbz)
            if not inside:
                return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            f0, f1, f2 = face_nodes[fa, 0], face_nodes[fa, 1], face_nodes[fa, 2]
            pax = u * pos[f0, 0] + v * pos[f1, 0] + w * pos[f2, 0]
            pay = u * pos[f0, 1] + v * pos[f1, 1] + w * pos[f2, 1]
            paz = u * pos[f0, 2] + v * pos[f1, 2] + w * pos[f2, 2]
            ra = node_radius[f0]
            c_nodes[row, 0], c_nodes[row, 1], c_nodes[row, 2] = f0, f1, f2
            c_w[row, 0], c_w[row, 1], c_w[row, 2] = u, v, w
    else:  # EE
        a0 = edge_nodes[fa, 0]
        a1 = edge_nodes[fa, 1]
        b0 = edge_nodes[fb, 0]
        b1 = edge_nodes[fb, 1]
        s, t, pax, pay, paz, pbx, pby, pbz, d2, par = _seg_seg(
            pos[a0, 0], pos[a0, 1], pos[a0, 2], pos[a1, 0], pos[a1, 1], pos[a1, 2],
            pos[b0, 0], pos[b0, 1], pos[b0, 2], pos[b1, 0], pos[b1, 1], pos[b1, 2])
        ra = edge_radius[fa]
        rb = edge_radius[fb]
        if d2 >= (ra + rb) * (ra + rb):        # not touching: skip the region tests
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        # crossing edges only: the closest points lie at neither end of either edge (tested with
        # the expressions of the end vertices' cone tests) and the edges are not parallel
        # (parallel overlapping edges touch through the vertex–edge contacts at the overlap's ends)
        if par or not (_end_leads_inward(pos, a0, a1, b0, b1) and _end_leads_inward(pos, a1, a0, b0, b1)
                       and _end_leads_inward(pos, b0, b1, a0, a1)
                       and _end_leads_inward(pos, b1, b0, a0, a1)):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if not edge_wedge(pos, edge_nodes, edge_faces, edge_third, fa, pbx, pby, pbz):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if not edge_wedge(pos, edge_nodes, edge_faces, edge_third, fb, pax, pay, paz):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        c_nodes[row, 0], c_nodes[row, 1] = a0, a1
        c_w[row, 0], c_w[row, 1] = 1.0 - s, s
        c_nodes[row, 3], c_nodes[row, 4] = b0, b1
        c_w[row, 3], c_w[row, 4] = 1.0 - t, t
    dx, dy, dz = pbx - pax, pby - pay, pbz - paz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    overlap = ra + rb - d
    if overlap <= 0.0 or d == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    nx, ny, nz = dx / d, dy / d, dz / d
    h = ra - 0.5 * overlap          # contact point midway between the two surfaces
    return True, overlap, nx, ny, nz, pax + h * nx, pay + h * ny, paz + h * nz
