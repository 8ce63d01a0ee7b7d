"""Region slack: how far a candidate feature pair is from satisfying its region tests (Numba).

A candidate pair's core gap (:func:`prism.contact.narrowphase.core_gap`) ignores the features'
Voronoi regions, and in a face–face interface nearly every pair of the two faces' features is
within the margin: two resting cubes give about 80 candidates per interface for 4–8 contacts.
Most of those pairs fail a region test by far — a vertex of the upper cube lies 2r above the end
of the lower cube's vertical edge, a rim is a whole face width away from the far face's boundary.
The *region slack* ``S`` of a pair bounds that: while the nodes of body A have moved at most
``d_A`` and those of body B at most ``d_B`` since the positions where ``S`` was computed, with
``d_A + d_B < S``, one of the pair's region tests still fails, so the pair makes no contact. The
broadphase drops pairs with ``S`` at least the margin (they cannot touch before the next refresh,
the same argument as for the gap), and the narrowphase skips the others while their bodies'
displacements stay below ``S`` (together with the gap: ``max(gap, S)``). Skipping or dropping
a pair that cannot touch changes nothing else: the touching set, the forces and their summation
order are those of the full candidate list, bit for bit.

Every test used is a node ``p`` of one body against a plane of the other, ``V = (p − f)·u > 0``
meaning the test fails (the tie rules of the narrowphase only fail more often). ``f`` is a point of
the plane that moves with the plane's body (a node, a point at a fixed parameter ``s`` of an edge
line, or at fixed barycentrics of a face), ``u`` a unit direction of that body's frame. With
``|Δp| ≤ d_P``, ``|Δf| ≤ m·d_Q`` (``m`` = 1 for a node, ``|s| + |1 − s|`` on an edge line, ``Σ|β|``
on a face) and ``|Δu| ≤ c·d_Q``,

    V' − V = (Δp − Δf)·u' + (p − f)·(u' − u),   |V' − V| ≤ d_P + (m + |p − f|·c)·d_Q,

so ``V / max(1, m + |p − f|·c)`` is a slack of that test. The direction bounds are exact (not first
order), from ``|x'/|x'| − x/|x|| ≤ 2|x' − x|/|x|``: an edge's unit direction (length ``L``)
``c = 4/L``; an edge's in-plane inward normal in a face (third node at ``w`` from the edge's first
node, altitude ``h``) ``c = (8 + 16|w|/L)/h``; a face normal (edges ``|ab|``, ``|ac|``, twice the
area ``a2``) ``c = 4(|ab| + |ac| + 2d)/a2`` with ``d`` the largest displacement allowed (the
margin). A pair's slack is the largest of its tests' slacks (any failing test suffices).

Tests per pair type (those of :func:`prism.contact.narrowphase.pair_geometry` that reject):

* vertex–vertex: each vertex in the other's cone, ``(p − x_v)·(x_j − x_v) ≤ 0`` for v's neighbours
  ``j`` (not at a wire vertex, whose weight is 1 − n, not 0, outside the cone);
* vertex–edge: the vertex beyond neither end of the edge, and behind both adjacent faces' in-plane
  inward normals;
* vertex–face: in front of the face, and inside each of its edges;
* edge–edge: neither edge entirely beyond an end of the other (then the closest point of it to that
  end lies beyond it too, the end test fails), and neither edge entirely over one of the other's
  adjacent faces (its part in the other's wedge is empty).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..numba_options import NJ, NJ_NO_NRT
from .narrowphase import EV, FV, VE, VF, VV

__all__ = ["region_slack", "prune_by_region", "SlackArrays", "SLACK_ARRAY_FIELDS", "slack_arrays"]

#: (field, what it holds) of :class:`SlackArrays`, the arrays the slacks read: the contact
#: topology's (named as in :class:`prism.contact.kernel_arrays.ContactArrays`, which can be passed
#: in its place) and the surface frames at the positions the slacks are computed at
SLACK_ARRAY_FIELDS = (
    ("vert_node", "node of each vertex feature"),
    ("vert_nbr_ptr", "CSR offsets of each vertex's neighbours along connections"),
    ("vert_nbr", "those neighbour nodes"),
    ("vert_wire", "1 for a wire vertex (its connections have no pfacet)"),
    ("edge_nodes", "the two nodes of each edge feature"),
    ("edge_faces", "the pfacets on either side of each edge (-1 none)"),
    ("edge_third", "the third node of each of those pfacets (-1 none)"),
    ("face_nodes", "the three nodes of each pfacet"),
    ("face_edges", "the edge feature of each pfacet's edge (k, k + 1)"),
    ("face_flat_sign", "flat edges: +1 where this pfacet owns the boundary, -1 else (±2: owned by distance); 0 real"),
    ("face_edge_slot", "the slot of the in-plane inward vector each region test reads"),
    ("edge_inward", "(edges, 2, 3) each edge's in-plane inward vectors of its two pfacets"),
    ("face_normal", "(faces, 4) each pfacet's unit outward normal, and twice its area [m^2]"),
    ("node_radius", "radius of every node [m]"),
)

SlackArrays = namedtuple("SlackArrays", [f[0] for f in SLACK_ARRAY_FIELDS])
SlackArrays.__doc__ = "The region slacks' arrays by name (:data:`SLACK_ARRAY_FIELDS`)."


def slack_arrays(topology, edge_inward, face_normal, node_radius) -> SlackArrays:
    """The :class:`SlackArrays` of a contact topology (:mod:`prism.contact.topology`) with the
    surface frames ``edge_inward``, ``face_normal``
    (:func:`prism.contact.narrowphase.surface_frames`) and the nodes' radii."""
    t = topology
    return SlackArrays(t.vert_node, t.vert_nbr_ptr, t.vert_nbr, t.vert_wire, t.edge_nodes, t.edge_faces, t.edge_third,
                       t.face_nodes, t.face_edges, t.face_flat_sign, t.face_edge_slot, edge_inward, face_normal,
                       node_radius)

#: the kernels allocate nothing: compiled without reference counting (NJ_NO_NRT), and region_slack
#: inlined into prune_by_region's slack loop (_slacks_range) — a call of a Numba function with
#: fifteen array arguments costs more than the slack itself (measured per candidate at the 512
#: settling rigid cubes: 93 against 325 ns for vertex–vertex pairs, 246 against 465 ns for edge–edge
#: ones)

#: a slack is reduced by this fraction of the lengths it is computed from (rounding allowance)
_ROUNDING = 1e-9


@njit(inline="always", **NJ)
def _slack(v, m, lever, c, scale):
    """Slack of one plane test: violation v (> 0: fails), reference point motion factor m, lever
    |p − f|, direction rate c; ``scale`` sets the rounding allowance."""
    v -= _ROUNDING * scale
    if v <= 0.0:
        return 0.0
    k = m + lever * c
    return v / k if k > 1.0 else v


@njit(inline="always", **NJ)
def _end_slack(pos, p, a, b):
    """Slack of "node p beyond end a of edge a–b": V = −(p − a)·ê."""
    ex, ey, ez = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    dx, dy, dz = pos[p, 0] - pos[a, 0], pos[p, 1] - pos[a, 1], pos[p, 2] - pos[a, 2]
    dot = dx * ex + dy * ey + dz * ez
    if dot >= 0.0:          # the test holds (V ≤ 0): no slack, and no square roots
        return 0.0
    L = math.sqrt(ex * ex + ey * ey + ez * ez)
    v = -dot / L
    lever = math.sqrt(dx * dx + dy * dy + dz * dz)
    return _slack(v, 1.0, lever, 4.0 / L, lever + L)


@njit(inline="always", **NJ)
def _inward_rate(pos, a, b, third):
    """Direction rate c of edge a–b's in-plane inward normal towards ``third`` (module docstring)."""
    ex, ey, ez = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    wx, wy, wz = pos[third, 0] - pos[a, 0], pos[third, 1] - pos[a, 1], pos[third, 2] - pos[a, 2]
    L2 = ex * ex + ey * ey + ez * ez
    L = math.sqrt(L2)
    k = (wx * ex + wy * ey + wz * ez) / L2
    h = math.sqrt((wx - k * ex) ** 2 + (wy - k * ey) ** 2 + (wz - k * ez) ** 2)
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    return (8.0 + 16.0 * w / L) / h


@njit(inline="always", **NJ)
def _line_plane_slack(pos, p, a, b, ux, uy, uz, sign, third, offset=0.0):
    """Slack of ``sign·(p − a)·u > offset`` for a plane through edge line a–b (u ⊥ the edge, unit:
    the in-plane inward normal towards node ``third``), measured from the point f of the line
    nearest p."""
    dx, dy, dz = pos[p, 0] - pos[a, 0], pos[p, 1] - pos[a, 1], pos[p, 2] - pos[a, 2]
    v = sign * (dx * ux + dy * uy + dz * uz) - offset
    if v <= 0.0:            # the test holds: no slack (the rate and the lengths are not needed)
        return 0.0
    c = _inward_rate(pos, a, b, third)
    ex, ey, ez = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    L2 = ex * ex + ey * ey + ez * ez
    s = (dx * ex + dy * ey + dz * ez) / L2
    fx, fy, fz = dx - s * ex, dy - s * ey, dz - s * ez
    lever = math.sqrt(fx * fx + fy * fy + fz * fz)
    return _slack(v, abs(s) + abs(1.0 - s), lever, c, lever + math.sqrt(dx * dx + dy * dy + dz * dz)
                  + math.sqrt(L2))


@njit(inline="always", **NJ)
def _wedge_slack(pos, sa, e, p):
    """Largest slack of node p against edge e's wedge planes (over an adjacent face; ``sa``:
    :class:`SlackArrays`)."""
    edge_nodes, edge_faces, edge_third, edge_inward = sa.edge_nodes, sa.edge_faces, sa.edge_third, sa.edge_inward
    a = edge_nodes[e, 0]
    b = edge_nodes[e, 1]
    best = 0.0
    for slot in range(2):
        if edge_faces[e, slot] < 0:
            continue
        s = _line_plane_slack(pos, p, a, b, edge_inward[e, slot, 0], edge_inward[e, slot, 1],
                              edge_inward[e, slot, 2], 1.0, edge_third[e, slot])
        best = max(best, s)
    return best


@njit(inline="always", **NJ)
def _vertex_edge_slack(pos, sa, v, e):
    """Slack of the pair vertex v – edge e (``sa``: :class:`SlackArrays`)."""
    p = sa.vert_node[v]
    a = sa.edge_nodes[e, 0]
    b = sa.edge_nodes[e, 1]
    return max(_end_slack(pos, p, a, b), _end_slack(pos, p, b, a), _wedge_slack(pos, sa, e, p))


@njit(inline="always", **NJ)
def _cone_slack(pos, sa, v, p):
    """Largest slack of node p against vertex v's cone planes (none at a wire vertex; ``sa``:
    :class:`SlackArrays`)."""
    if sa.vert_wire[v]:
        return 0.0
    best = 0.0
    x = sa.vert_node[v]
    vert_nbr_ptr, vert_nbr = sa.vert_nbr_ptr, sa.vert_nbr
    for k in range(vert_nbr_ptr[v], vert_nbr_ptr[v + 1]):
        best = max(best, _cone_plane_slack(pos, p, x, vert_nbr[k]))
    return best


@njit(inline="always", **NJ)
def _cone_plane_slack(pos, p, x, j):
    """Slack of ``(p − x)·(x_j − x) > 0`` (p leaves vertex x's cone towards neighbour j)."""
    ex, ey, ez = pos[j, 0] - pos[x, 0], pos[j, 1] - pos[x, 1], pos[j, 2] - pos[x, 2]
    dx, dy, dz = pos[p, 0] - pos[x, 0], pos[p, 1] - pos[x, 1], pos[p, 2] - pos[x, 2]
    dot = dx * ex + dy * ey + dz * ez
    if dot <= 0.0:          # the test holds: no slack
        return 0.0
    L = math.sqrt(ex * ex + ey * ey + ez * ez)
    v = dot / L
    lever = math.sqrt(dx * dx + dy * dy + dz * dz)
    return _slack(v, 1.0, lever, 4.0 / L, lever + L)


@njit(inline="always", **NJ)
def _vertex_face_slack(pos, sa, v, f, dmax):
    """Slack of the pair vertex v – face f (``sa``: :class:`SlackArrays`; ``dmax``: see
    :func:`region_slack`)."""
    edge_nodes, edge_third, face_nodes, face_edges = sa.edge_nodes, sa.edge_third, sa.face_nodes, sa.face_edges
    face_flat_sign, face_edge_slot, edge_inward, face_normal = (sa.face_flat_sign, sa.face_edge_slot, sa.edge_inward,
                                                                sa.face_normal)
    p = sa.vert_node[v]
    a = face_nodes[f, 0]
    b = face_nodes[f, 1]
    c = face_nodes[f, 2]
    # behind the face: V = −h, measured from p's projection (fixed barycentrics)
    nx, ny, nz, a2 = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2], face_normal[f, 3]
    dx, dy, dz = pos[p, 0] - pos[a, 0], pos[p, 1] - pos[a, 1], pos[p, 2] - pos[a, 2]
    h = dx * nx + dy * ny + dz * nz
    best = 0.0
    if h < 0.0:             # behind the plane (in front, V = −h ≤ 0: no slack)
        abx, aby, abz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
        acx, acy, acz = pos[c, 0] - pos[a, 0], pos[c, 1] - pos[a, 1], pos[c, 2] - pos[a, 2]
        lab = math.sqrt(abx * abx + aby * aby + abz * abz)
        lac = math.sqrt(acx * acx + acy * acy + acz * acz)
        sx, sy, sz = dx - h * nx, dy - h * ny, dz - h * nz         # projection, relative to a
        # barycentrics of the projection (β_b, β_c from the 2×2 normal equations)
        g11 = abx * abx + aby * aby + abz * abz
        g12 = abx * acx + aby * acy + abz * acz
        g22 = acx * acx + acy * acy + acz * acz
        r1 = sx * abx + sy * aby + sz * abz
        r2 = sx * acx + sy * acy + sz * acz
        det = g11 * g22 - g12 * g12
        bb = (r1 * g22 - r2 * g12) / det
        bc = (r2 * g11 - r1 * g12) / det
        m = abs(1.0 - bb - bc) + abs(bb) + abs(bc)
        best = _slack(-h, m, abs(h), 4.0 * (lab + lac + 2.0 * dmax) / a2,
                      abs(h) + math.sqrt(dx * dx + dy * dy + dz * dz) + lab + lac)
    # outside one of its edges
    for k in range(3):
        e = face_edges[f, k]
        slot = face_edge_slot[f, k]
        lo = edge_nodes[e, 0]
        hi = edge_nodes[e, 1]
        sign = -1.0 if face_flat_sign[f, k] >= 0 else 1.0
        # a folding diagonal (flat sign ±2): within reach of its plane ownership goes by distance
        # (narrowphase.face_region), so the face fails for sure only beyond it by the reach
        offset = 0.0
        if face_flat_sign[f, k] == 2 or face_flat_sign[f, k] == -2:
            offset = sa.node_radius[p] + sa.node_radius[a]
        best = max(best, _line_plane_slack(pos, p, lo, hi, edge_inward[e, slot, 0], edge_inward[e, slot, 1],
                                           edge_inward[e, slot, 2], sign, edge_third[e, slot], offset))
    return best


@njit(inline="always", **NJ)
def _edge_edge_slack(pos, sa, ea, eb):
    """Slack of the pair edge ea – edge eb (``sa``: :class:`SlackArrays`)."""
    edge_nodes, edge_faces, edge_third, edge_inward = sa.edge_nodes, sa.edge_faces, sa.edge_third, sa.edge_inward
    a0 = edge_nodes[ea, 0]
    a1 = edge_nodes[ea, 1]
    b0 = edge_nodes[eb, 0]
    b1 = edge_nodes[eb, 1]
    # an edge entirely beyond an end of the other: both of its nodes beyond it
    best = max(min(_end_slack(pos, b0, a0, a1), _end_slack(pos, b1, a0, a1)),
               min(_end_slack(pos, b0, a1, a0), _end_slack(pos, b1, a1, a0)),
               min(_end_slack(pos, a0, b0, b1), _end_slack(pos, a1, b0, b1)),
               min(_end_slack(pos, a0, b1, b0), _end_slack(pos, a1, b1, b0)))
    # an edge entirely over one of the other's adjacent faces: both nodes in front of that plane
    for side in range(2):
        e, x0, x1 = (ea, b0, b1) if side == 0 else (eb, a0, a1)
        lo = edge_nodes[e, 0]
        hi = edge_nodes[e, 1]
        for slot in range(2):
            if edge_faces[e, slot] < 0:
                continue
            third = edge_third[e, slot]
            tx, ty, tz = edge_inward[e, slot, 0], edge_inward[e, slot, 1], edge_inward[e, slot, 2]
            best = max(best, min(_line_plane_slack(pos, x0, lo, hi, tx, ty, tz, 1.0, third),
                                 _line_plane_slack(pos, x1, lo, hi, tx, ty, tz, 1.0, third)))
    return best


@njit(inline="always", **NJ_NO_NRT)
def region_slack(kind, fa, fb, pos, sa, dmax):
    """Region slack [m] of candidate ``(kind, fa, fb)`` at ``pos`` (0 when no test fails by a
    margin); ``sa`` (:class:`SlackArrays`): the topology and the surface frames ``edge_inward``,
    ``face_normal`` from :func:`prism.contact.narrowphase.surface_frames` at ``pos``; ``dmax`` the
    largest node displacement the slack must hold for (the margin)."""
    if kind == VV:
        vert_node = sa.vert_node
        return max(_cone_slack(pos, sa, fb, vert_node[fa]), _cone_slack(pos, sa, fa, vert_node[fb]))
    # one call site per slack function (its inlined body then appears once in the compiled code)
    if kind == VE or kind == EV:
        v, e = (fa, fb) if kind == VE else (fb, fa)
        return _vertex_edge_slack(pos, sa, v, e)
    if kind == VF or kind == FV:
        v, f = (fa, fb) if kind == VF else (fb, fa)
        return _vertex_face_slack(pos, sa, v, f, dmax)
    return _edge_edge_slack(pos, sa, fa, fb)


@njit(**NJ_NO_NRT)
def _slacks_range(c0, c1, cand, pos, sa, margin, slack):
    """``slack[c]`` = the region slack of candidates c0 <= c < c1 (region_slack inlined here, its one
    call site; ``sa``: :class:`SlackArrays`)."""
    for c in range(c0, c1):
        slack[c] = region_slack(cand[c, 0], cand[c, 1], cand[c, 2], pos, sa, margin)


@njit(parallel=True, **NJ_NO_NRT)
def _slacks_in_chunks(n_chunks, n, cand, pos, sa, margin, slack):
    """:func:`_slacks_range` of the first ``n`` candidates in ``n_chunks`` equal ranges on the threads."""
    for ch in prange(n_chunks):
        _slacks_range(n * ch // n_chunks, n * (ch + 1) // n_chunks, cand, pos, sa, margin, slack)


@njit(**NJ_NO_NRT)
def prune_by_region(n, cand, gap0, skip0, pos, sa, margin, slack, n_chunks):
    """Drop the first ``n`` candidates whose region slack at ``pos`` reaches the margin (compacting
    ``cand`` and ``gap0`` in place, order kept) and set ``skip0`` = max(gap, slack) of the others:
    the narrowphase skips a pair while its two bodies' displacements sum to less. Returns the new
    count. ``sa``: the topology and surface frames (:class:`SlackArrays`).

    ``slack`` is a work array (at least n); with ``n_chunks`` > 1 the slacks are computed in that
    many equal ranges of candidates on Numba's threads (each candidate's alone: the same result)."""
    if n_chunks > 1:
        _slacks_in_chunks(n_chunks, n, cand, pos, sa, margin, slack)
    else:
        _slacks_range(np.int64(0), n, cand, pos, sa, margin, slack)
    m = 0
    for c in range(n):
        s = slack[c]
        if s >= margin:
            continue
        for k in range(5):
            cand[m, k] = cand[c, k]
        gap0[m] = gap0[c]
        skip0[m] = max(gap0[c], s)
        m += 1
    return m
