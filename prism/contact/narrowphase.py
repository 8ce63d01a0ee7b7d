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

Patch corners. Where a rim edge e_B crosses a rim edge e_A in a face–face interface (or an edge lies
on a face across the face's boundary edge), the two edges' common perpendicular is the faces'
normal, exactly on the boundary of each edge's wedge: a tilt of either sign moves a closest point
over the neighbouring face. The edge–edge test therefore clips each edge to the other's wedge
first and takes the closest points of the clipped segments: a point over the face is replaced by
the point where the edge leaves the face (the patch's end there), so the contact, its overlap and
its force are continuous through the tilt reversal. Its force is made the exact gradient of
``½kδ²`` by the clip terms (:func:`ee_clip_terms`).

Turning weights. Between two bodies that move rigidly a crossing in a face–face patch carries the
turning of the patch's outline there, in units of a right angle (:func:`turning_weight`), a
vertex–face row its corner's turning (:func:`corner_turning`: 1 for a right angle, 4/3 for a 60°
corner) and a vertex–edge row the rest of it (:func:`crossing_weight`): the outline of a
convex patch turns by 2π whatever its shape, so a corner passing over a rim (one point becoming two
crossings) or two rims lying along each other (a crossing that turns the outline by their small
angle) keep the energy ``Σ w·½kδ²``. The weights turn with the bodies; the law adds their couples
(docs/physics.md, "Turning weights"). Still open: where two corners meet, and on deformable bodies,
the manifold still gains or drops a point at finite overlap.

Region tests use the same floating-point expressions on both sides of every boundary (vertex | edge:
``(P − x_a)·(x_b − x_a)``; edge | face: ``(P − x_lo)·t`` with ``t`` the face's unit in-plane
inward normal of the edge), so neighbouring features' tests are exact complements: a touching point
sliding from a face onto an edge or over a vertex is always owned by exactly one pair and the force
passes on continuously. A vertex–vertex pair needs each vertex in the other's region; a
vertex–edge pair yields to an edge–edge contact that one of the vertex's own edges makes with that
edge (an edge crossing an edge near its end vertex is one contact, not two; its test at the vertex's
end is the vertex's cone test, so the handover is exact), but not to a crossing that is no contact:
two nearly parallel edges lying on each other touch through the vertex–edge pairs at the two ends
of their overlap. The vertex–edge pair reads that decision from the edge–edge pair's own candidate
row (evaluated first in its block), so the two cannot disagree and the decision is made once.

Wire junctions. A net has no pfacets, so the regions of two wires meeting at a node at an angle
below 180° overlap (the slab over one wire's interior and the slab over the other's): a point inside
that angle is in both, and a sphere over the junction would touch both wires *and* the junction is
one touching point. Where ``n`` ≥ 2 connections of a wire vertex claim the point, the vertex's pair
is kept with weight ``1 − n`` (inclusion–exclusion: the ``n`` wire contacts share the junction
sphere, counted once). The energy ``Σ w·½kδ²`` is then continuous: when the point enters a second
wire's slab, that wire's contact starts with the junction's overlap and normal, and the junction's
new −1 term cancels it exactly; far from the junction (out of reach of the node) two wires are two
touching points. The negative term is a normal spring only (the law gives it no damper and no
friction, which with a negative weight would make energy).
"""
from __future__ import annotations

import math

from numba import njit

from ..geometry.rotation import matrix_xyz
from ..numba_options import NJ, NJ_NO_NRT
from .distance import _pt_seg, _pt_tri, _seg_seg
from .slots import CAND_BODY_A, CAND_BODY_B, FACE_AREA2, GEO_CLIP_A, GEO_CLIP_B, GEO_TURN, GEO_WEIGHT, NODES_A, NODES_B

__all__ = ["VV", "VE", "EV", "VF", "FV", "EE", "PAIR_NAMES", "pair_geometry", "core_gap", "ee_clip_terms",
           "clip_plane_forces", "clip_slide_term", "surface_frames", "surface_frames_of_body", "rigid_surface_frames",
           "rigid_surface_frames_of_body",
           "vertex_weight", "crossing_weight", "edge_region", "face_region", "face_height"]

VV, VE, EV, VF, FV, EE = 0, 1, 2, 3, 4, 5
PAIR_NAMES = ("vertex-vertex", "vertex-edge", "edge-vertex", "vertex-face", "face-vertex", "edge-edge")

@njit(inline="always", **NJ)
def _inward(pos, lo, hi, third):
    """Unit vector in the plane of (lo, hi, third), ⊥ to edge lo→hi, pointing towards ``third``."""
    ex, ey, ez = pos[hi, 0] - pos[lo, 0], pos[hi, 1] - pos[lo, 1], pos[hi, 2] - pos[lo, 2]
    wx, wy, wz = pos[third, 0] - pos[lo, 0], pos[third, 1] - pos[lo, 1], pos[third, 2] - pos[lo, 2]
    k = (wx * ex + wy * ey + wz * ez) / (ex * ex + ey * ey + ez * ez)
    tx, ty, tz = wx - k * ex, wy - k * ey, wz - k * ez
    inv = 1.0 / math.sqrt(tx * tx + ty * ty + tz * tz)
    return tx * inv, ty * inv, tz * inv


@njit(inline="always", **NJ)
def vertex_weight(pos, vert_node, vert_nbr_ptr, vert_nbr, vert_wire, v, px, py, pz):
    """Weight of the contact of vertex v with a point P of the other feature's (a vertex): 1 in v's
    region, ``(P − x_v)·(x_nbr − x_v) ≤ 0`` for every neighbour along connections, else 0 (one of
    v's edges or faces owns P).

    At a wire vertex (a net junction, no pfacets) P can lie in the regions of ``n`` ≥ 2 of its
    connections at once (inside the angle between two wires): the weight is then ``1 − n``, and the
    ``n`` wire contacts and this vertex's count the one touching point once (inclusion–exclusion;
    module docstring)."""
    i = vert_node[v]
    x0, x1, x2 = pos[i, 0], pos[i, 1], pos[i, 2]
    dx, dy, dz = px - x0, py - x1, pz - x2
    n_in = 0
    for k in range(vert_nbr_ptr[v], vert_nbr_ptr[v + 1]):
        j = vert_nbr[k]
        if dx * (pos[j, 0] - x0) + dy * (pos[j, 1] - x1) + dz * (pos[j, 2] - x2) <= 0.0:
            continue
        if not vert_wire[v]:
            return 0.0
        n_in += 1
    return 1.0 - n_in


@njit(inline="always", **NJ)
def crossing_weight(vert_nbr_ptr, vert_wire, v, ee_ptr, ee_pos, ee_ok, blk_order, c_geo, row, visited_end,
                    turn):
    """Weight of the contact of vertex v with an edge e (vertex–edge row ``row``) and its gradient in
    body A's rotation: ``(w, gx, gy, gz)``. The crossings of v's own edges with e carry part of the
    touching point: the rest x = T − Σ w_c over those that are contacts (T, its gradient: ``turn``,
    v's corner turning, :func:`corner_turning`, 1 outside a face–face patch; w_c their weights,
    :func:`turning_weight`, 1 outside a face–face patch, so that one crossing takes the whole
    point there), 0 up to :data:`RESIDUAL_ZERO` = x₁ and rounded into x up to
    :data:`RESIDUAL_ROUNDING` = x₀ (a cubic, continuous in value and slope); the gradient is ∂w/∂x
    times −Σ ∂w_c/∂θ_A.
    At a wire vertex ``1 − n`` for ``n`` such crossings (as in :func:`vertex_weight`).

    "Makes an edge–edge contact" is the decision of that pair's own candidate row (the ``ok`` of
    :func:`_ee_closest` with the edges in the row's order, side A first), not a second evaluation:
    ``ee_pos[ee_ptr[row] + i]`` is the position (in the block's visiting order, see
    :func:`prism.contact.law.contact_forces`) of the edge–edge row of v's i-th connection and e in
    this row's block, -1 where there is none (a flat edge, or a pair the broadphase dropped: it
    cannot touch before the next refresh); ``ee_ok[p]`` that row's ``ok`` at this step for the
    positions ``p < visited_end``, evaluated before (a row skipped there cannot touch: not ok), and
    the weight and gradient of that row (``blk_order[p]``) in ``c_geo``, written this step (a crossing
    of weight 0 is not ok).

    No cone test of v is needed: an edge–edge pair is ok only if its closest points lie at neither
    end of either edge, and its test at v's end is v's cone test for that connection, the same
    expression of the same numbers ((Q − x_v)·(x_nbr − x_v) > 0, Q the point of e closest to v, by
    the same :func:`prism.contact.distance._pt_seg` call): a crossing that is ok lies in v's cone.
    So the weight needs no geometry and is taken first: the vertex–edge rows that yield to a
    crossing (in a settled pile of cubes about 1,400 a step, for none touching) cost a few
    look-ups, and the handover is exact (one decision serves both rows)."""
    n_in = 0
    w, gx, gy, gz = turn
    k0 = vert_nbr_ptr[v]
    for k in range(k0, vert_nbr_ptr[v + 1]):
        p = ee_pos[ee_ptr[row] + k - k0]
        if p < 0 or p >= visited_end or not ee_ok[p]:
            continue                    # no edge–edge contact of that connection with e
        if vert_wire[v]:
            n_in += 1
            continue
        c = blk_order[p]
        w -= c_geo[c, GEO_WEIGHT]
        if w <= 0.0:
            return 0.0, 0.0, 0.0, 0.0   # weights are ≥ 0: nothing is left
        gx -= c_geo[c, GEO_TURN]
        gy -= c_geo[c, GEO_TURN + 1]
        gz -= c_geo[c, GEO_TURN + 2]
    if vert_wire[v]:
        return 1.0 - n_in, 0.0, 0.0, 0.0
    if w <= RESIDUAL_ZERO:
        return 0.0, 0.0, 0.0, 0.0
    if w < RESIDUAL_ROUNDING:
        # the rest rounded into 0 (C¹; cubic Hermite from (x₁, 0) to (x₀, x₀), slopes 0 and 1): a
        # cube's corner overhanging the rim of the one below next to a crossing of one of its edges
        # has a rest of ±2/π times their relative turn, and a kink there, at the aligned rest
        # position, would make the cubes chatter about it; below x₁ the vertex yields whole, so the
        # aligned corners of a settled pile of cubes cost no extra contacts
        x0 = RESIDUAL_ROUNDING
        span = x0 - RESIDUAL_ZERO
        u = (w - RESIDUAL_ZERO) / span
        d = (x0 * (6.0 * u - 6.0 * u * u) + span * (3.0 * u * u - 2.0 * u)) / span
        return x0 * (3.0 * u * u - 2.0 * u * u * u) + span * (u * u * u - u * u), d * gx, d * gy, d * gz
    return w, gx, gy, gz


#: a vertex–edge row's rest x of its point (:func:`crossing_weight`) is 0 up to RESIDUAL_ZERO and
#: rounded into x up to RESIDUAL_ROUNDING (continuous in value and slope)
RESIDUAL_ZERO = 0.005
RESIDUAL_ROUNDING = 0.025

#: face–face patches: two faces whose normals are antiparallel to within PATCH_FULL_DEG form a patch,
#: whose edge crossings take the turning weight in full; beyond PATCH_NONE_DEG none (a smoothstep
#: in the cosine between)
PATCH_NONE_DEG = 25.0
PATCH_FULL_DEG = 5.0
_PATCH_C0 = math.cos(math.radians(PATCH_NONE_DEG))
_PATCH_C1 = math.cos(math.radians(PATCH_FULL_DEG))


@njit(inline="always", **NJ)
def patch_blend(c):
    """How much two faces whose normals' cosine is −c form a face–face patch: λ, a smoothstep of
    c from 0 at cos PATCH_NONE_DEG to 1 at cos PATCH_FULL_DEG, and dλ/dc: ``(λ, dλ/dc)``."""
    if c <= _PATCH_C0:
        return 0.0, 0.0
    x = (c - _PATCH_C0) / (_PATCH_C1 - _PATCH_C0)
    if x >= 1.0:
        return 1.0, 0.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x) / (_PATCH_C1 - _PATCH_C0)


@njit(inline="always", **NJ)
def corner_turning(vert_turn_ptr, vert_turn_face, vert_turn_coef, face_normal, v, f, v_on_a):
    """Turning of vertex v's corner against face f of the other body, in right angles, and its
    gradient in A's rotation (``v_on_a``: v is on side A): ``(T, gx, gy, gz)``.

    In a face–face patch the corner of v's face g that lies on f is a corner of the patch's
    outline and turns it by π − A (A: g's angle at v), (2 − 2A/π) right angles: 1 for a right angle,
    4/3 for a 60° corner; so that a vertex–face point carries what the two crossings it splits into
    at a rim carry (:func:`turning_weight`). T = 1 + Σ_g λ_g c_g over v's pfacets g, c_g = α_g/A −
    2α_g/π (α_g the pfacet's angle at v; its face's pfacets share 1 − 2A/π; static, from the
    topology's ``vert_turn_*``, which lists only the non-zero ones), λ_g = :func:`patch_blend` of
    −n_g·n_f; ∂(−n_A·n_B)/∂θ_A = −(n_A × n_B)."""
    w = 1.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    nfx, nfy, nfz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
    for k in range(vert_turn_ptr[v], vert_turn_ptr[v + 1]):
        g = vert_turn_face[k]
        ngx, ngy, ngz = face_normal[g, 0], face_normal[g, 1], face_normal[g, 2]
        lam, dlam = patch_blend(-(ngx * nfx + ngy * nfy + ngz * nfz))
        if lam == 0.0:
            continue
        cg = vert_turn_coef[k]
        w += cg * lam
        if dlam != 0.0:
            s_ = cg * dlam if v_on_a else -cg * dlam      # n_g × n_f, or n_f × n_g = −(n_g × n_f)
            gx -= s_ * (ngy * nfz - ngz * nfy)
            gy -= s_ * (ngz * nfx - ngx * nfz)
            gz -= s_ * (ngx * nfy - ngy * nfx)
    return w, gx, gy, gz


@njit(inline="always", **NJ)
def _has_corner_turning(ca, v, row):
    """Vertex v of row ``row`` has corner turning coefficients and both bodies move rigidly: its
    vertex–face and vertex–edge rows take :func:`corner_turning`."""
    return (ca.vert_turn_ptr[v + 1] > ca.vert_turn_ptr[v] and ca.body_unbonded[ca.cand[row, CAND_BODY_A]]
            and ca.body_unbonded[ca.cand[row, CAND_BODY_B]])


@njit(inline="always", **NJ)
def turning_weight(edge_faces, edge_inward, face_normal, fa, fb):
    """Weight of the crossing of edges fa (of A) and fb (of B) and its gradient in A's rotation
    (B's is the opposite): ``(w, gx, gy, gz)``.

    In a face–face patch the crossing is a corner of the patch's outline, and carries the outline's
    turning there, τ = the angle between the two faces' in-plane inward normals m_A, m_B, in units of
    a right angle: w = 2τ/π (two rim edges crossing at right angles: 1; two nearly parallel rims
    lying along each other: about their angle). The turning of a closed outline is 2π whatever its
    shape, and it is additive: a corner of A passing over B's rim splits into two crossings whose
    turnings add up to the corner's, so the patch's energy Σ w ½kδ² does not step there. Outside a
    patch (the faces' normals further than PATCH_NONE_DEG from antiparallel) w = 1; between, w
    blends with λ, a smoothstep of the cosine −n_A·n_B, over each pair of the edges' faces:
    w = 1 + Σ λ (2τ/π − 1). For bodies that move rigidly the vectors turn with their bodies, so
    ∂τ/∂θ_A = −(m_A × m_B)/|m_A × m_B| and ∂(−n_A·n_B)/∂θ_A = −(n_A × n_B)."""
    w = 1.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for i in range(2):
        f = edge_faces[fa, i]
        if f < 0:
            continue
        nax, nay, naz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        max_, may, maz = edge_inward[fa, i, 0], edge_inward[fa, i, 1], edge_inward[fa, i, 2]
        for j in range(2):
            g = edge_faces[fb, j]
            if g < 0:
                continue
            nbx, nby, nbz = face_normal[g, 0], face_normal[g, 1], face_normal[g, 2]
            c = -(nax * nbx + nay * nby + naz * nbz)
            if c <= _PATCH_C0:
                continue
            lam, dlam = patch_blend(c)
            mbx, mby, mbz = edge_inward[fb, j, 0], edge_inward[fb, j, 1], edge_inward[fb, j, 2]
            cm = max_ * mbx + may * mby + maz * mbz
            cx, cy, cz = may * mbz - maz * mby, maz * mbx - max_ * mbz, max_ * mby - may * mbx
            sm = math.sqrt(cx * cx + cy * cy + cz * cz)
            tau = math.atan2(sm, cm)
            # f = w − 1 of a full patch corner: 2τ/π − 1, except at a sliver's tip (the two faces
            # on opposite sides of nearly antiparallel rims, τ → π), where it returns to 0 over
            # the last quarter turn, so that two edges lying on each other keep weight 1
            if tau <= 0.75 * math.pi:
                f_ = 2.0 * tau / math.pi - 1.0
                df = 2.0 / math.pi
            else:
                f_ = 2.0 * (math.pi - tau) / math.pi
                df = -2.0 / math.pi
            w += lam * f_
            if dlam != 0.0:
                # ∂c/∂θ_A = −(n_A × n_B)
                gx -= dlam * f_ * (nay * nbz - naz * nby)
                gy -= dlam * f_ * (naz * nbx - nax * nbz)
                gz -= dlam * f_ * (nax * nby - nay * nbx)
            if sm > 0.0:
                s_ = lam * df / sm
                gx -= s_ * cx
                gy -= s_ * cy
                gz -= s_ * cz
    return w, gx, gy, gz


#: an edge is clipped at the boundary plane of a face only where it crosses that plane at an angle
#: whose sine is at least this: the clip point moves 1/sine times faster than the edge and the
#: contact's clip terms grow like 1/sine, so a nearly parallel crossing (two rim edges lying along
#: each other) keeps the plain wedge test instead (measured: without the bound a deformable
#: face-on collision gained 22 kJ in two steps through two nearly parallel rim edges)
CLIP_MIN_SINE = 0.1


@njit(inline="always", **NJ)
def _clip_to_wedge(pos, edge_nodes, edge_faces, edge_inward, e, x0, x1):
    """Part of segment x0–x1 (nodes) inside edge e's wedge (behind both adjacent faces' in-plane
    inward normals, the test of :func:`edge_wedge`): ``(lo, hi, slot_lo, slot_hi, hard)``, the
    parameter range (empty when lo > hi), which face's boundary plane bounds it at each end (-1:
    the segment's own end), and a bit mask of the slots whose plane the segment crosses at too
    shallow an angle to be clipped there (:data:`CLIP_MIN_SINE`): for those the closest point must
    pass the plain wedge test."""
    a = edge_nodes[e, 0]
    lo = 0.0
    hi = 1.0
    slot_lo = -1
    slot_hi = -1
    hard = 0
    ux, uy, uz = pos[x1, 0] - pos[x0, 0], pos[x1, 1] - pos[x0, 1], pos[x1, 2] - pos[x0, 2]
    length = math.sqrt(ux * ux + uy * uy + uz * uz)
    for slot in range(2):
        if edge_faces[e, slot] < 0:
            continue
        tx, ty, tz = edge_inward[e, slot, 0], edge_inward[e, slot, 1], edge_inward[e, slot, 2]
        c0 = (pos[x0, 0] - pos[a, 0]) * tx + (pos[x0, 1] - pos[a, 1]) * ty + (pos[x0, 2] - pos[a, 2]) * tz
        c1 = (pos[x1, 0] - pos[a, 0]) * tx + (pos[x1, 1] - pos[a, 1]) * ty + (pos[x1, 2] - pos[a, 2]) * tz
        # inside where c0 + τ (c1 − c0) ≤ 0
        if c0 > 0.0 and c1 > 0.0:
            return 1.0, 0.0, -1, -1, 0
        if (c0 > 0.0 or c1 > 0.0) and abs(c1 - c0) < CLIP_MIN_SINE * length:
            hard |= 1 << slot
        elif c0 > 0.0:
            tau = c0 / (c0 - c1)
            if tau > lo:
                lo = tau
                slot_lo = slot
        elif c1 > 0.0:
            tau = c0 / (c0 - c1)
            if tau < hi:
                hi = tau
                slot_hi = slot
    return lo, hi, slot_lo, slot_hi, hard


@njit(inline="always", **NJ)
def _behind(pos, edge_nodes, edge_inward, e, hard, px, py, pz):
    """P behind the boundary planes of edge e's faces in bit mask ``hard`` (the test of
    :func:`edge_wedge`, slot by slot)."""
    a = edge_nodes[e, 0]
    dx, dy, dz = px - pos[a, 0], py - pos[a, 1], pz - pos[a, 2]
    for slot in range(2):
        if hard & (1 << slot) and (dx * edge_inward[e, slot, 0] + dy * edge_inward[e, slot, 1]
                                   + dz * edge_inward[e, slot, 2]) > 0.0:
            return False
    return True


@njit(inline="always", **NJ)
def _seg_point(pos, i, j, s):
    """x_i + s (x_j − x_i); the node itself at s = 0 and s = 1 (bit for bit)."""
    if s == 0.0:
        return pos[i, 0], pos[i, 1], pos[i, 2]
    if s == 1.0:
        return pos[j, 0], pos[j, 1], pos[j, 2]
    return (pos[i, 0] + s * (pos[j, 0] - pos[i, 0]), pos[i, 1] + s * (pos[j, 1] - pos[i, 1]),
            pos[i, 2] + s * (pos[j, 2] - pos[i, 2]))


@njit(inline="always", **NJ)
def _ee_closest(pos, edge_nodes, edge_radius, edge_faces, edge_inward, fa, fb):
    """Edge–edge pair (fa, fb): ``(ok, s, t, p_A, p_B, slot_B, slot_A)``.

    The closest points of the two edges' cores, each edge first clipped to the other edge's wedge
    (its part that lies behind both of the other edge's adjacent faces): a crossing of two rim
    edges in a face–face interface lies exactly on the wedge boundaries (the common perpendicular
    is the faces' normal), and a tilt of either sign must give the same one contact at that patch
    corner, not switch it off (the clip point is the patch end: the edge leaves the face there).
    ``slot_B`` ≥ 0 when p_B lies on the boundary plane of fa's adjacent face ``edge_faces[fa,
    slot_B]`` (B clipped there), ``slot_A`` likewise for p_A on a plane of fb; -1 otherwise. An
    edge crossing a plane at a shallow angle (sine below :data:`CLIP_MIN_SINE`) is not clipped
    there; its closest point must then lie behind that plane, as in the plain wedge test.
    ok when the clipped closest points are a crossing (at neither end of either edge, tested with
    the expressions of the end vertices' cone tests), within reach and the edges not parallel."""
    a0 = edge_nodes[fa, 0]
    a1 = edge_nodes[fa, 1]
    b0 = edge_nodes[fb, 0]
    b1 = edge_nodes[fb, 1]
    tlo, thi, tslo, tshi, thard = _clip_to_wedge(pos, edge_nodes, edge_faces, edge_inward, fa, b0, b1)
    slo, shi, sslo, sshi, shard = _clip_to_wedge(pos, edge_nodes, edge_faces, edge_inward, fb, a0, a1)
    if tlo > thi or slo > shi:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1, -1
    # clipped segments (the original end nodes where not clipped, so that an unclipped pair gives
    # the same numbers as the plain segment–segment test)
    A0x, A0y, A0z = _seg_point(pos, a0, a1, slo)
    A1x, A1y, A1z = _seg_point(pos, a0, a1, shi)
    B0x, B0y, B0z = _seg_point(pos, b0, b1, tlo)
    B1x, B1y, B1z = _seg_point(pos, b0, b1, thi)
    sc, tc, pax, pay, paz, pbx, pby, pbz, d2, par = _seg_seg(A0x, A0y, A0z, A1x, A1y, A1z,
                                                             B0x, B0y, B0z, B1x, B1y, B1z)
    s = slo + sc * (shi - slo)
    t = tlo + tc * (thi - tlo)
    slot_b = tslo if tc == 0.0 else (tshi if tc == 1.0 else -1)
    slot_a = sslo if sc == 0.0 else (sshi if sc == 1.0 else -1)
    ra = edge_radius[fa]
    rb = edge_radius[fb]
    ok = True
    # parallel overlapping edges touch through the vertex–edge contacts at the overlap's ends
    if par or d2 >= (ra + rb) * (ra + rb):
        ok = False
    # planes crossed too shallowly to clip at: the plain wedge test
    elif (thard and not _behind(pos, edge_nodes, edge_inward, fa, thard, pbx, pby, pbz)) or \
            (shard and not _behind(pos, edge_nodes, edge_inward, fb, shard, pax, pay, paz)):
        ok = False
    # clipped: a closest point at an end of either edge belongs to that end's vertex (unclipped,
    # the end tests below decide as before)
    elif ((tlo > 0.0 or thi < 1.0 or slo > 0.0 or shi < 1.0)
          and ((slot_b < 0 and (tc == 0.0 or tc == 1.0)) or (slot_a < 0 and (sc == 0.0 or sc == 1.0)))):
        ok = False
    # crossing edges only: the closest points lie at neither end of either edge (tested with
    # the expressions of the end vertices' cone tests)
    elif not (_end_leads_inward(pos, a0, a1, b0, b1) and _end_leads_inward(pos, a1, a0, b0, b1)
              and _end_leads_inward(pos, b0, b1, a0, a1) and _end_leads_inward(pos, b1, b0, a0, a1)):
        ok = False
    return ok, s, t, pax, pay, paz, pbx, pby, pbz, slot_b, slot_a


@njit(**NJ)
def surface_frames(pos, edge_nodes, edge_faces, edge_third, face_nodes, edge_inward, face_normal):
    """Per-step frames the region tests read (computed once per force evaluation):

    ``edge_inward[e, slot]`` the unit in-plane inward normal of edge e in its adjacent face
    ``edge_faces[e, slot]`` (towards that face's third node; zero without a face);
    ``face_normal[f, 0:3]`` the unit outward normal of face f, ``face_normal[f, FACE_AREA2]`` = |ab × ac|
    (twice its area).
    Every region test of a boundary shared by two features reads the same stored vector, so the two
    sides' tests are exact complements.
    """
    for e in range(edge_nodes.shape[0]):
        _edge_frame(e, pos, edge_nodes, edge_faces, edge_third, edge_inward)
    for f in range(face_nodes.shape[0]):
        _face_frame(f, pos, face_nodes, face_normal)


@njit(**NJ_NO_NRT)      # allocates nothing; called once per body per step
def surface_frames_of_body(body, pos, edge_nodes, edge_faces, edge_third, face_nodes, body_framed_edge_ptr,
                           body_framed_edge, body_face_ptr, body_face, edge_inward, face_normal):
    """The frames of :func:`surface_frames` for one body only: its edges that have a pfacet
    (``body_framed_edge``, flat diagonals included; the others' frames are zero) and its pfacets.
    The same expressions, so the same bits."""
    for k in range(body_framed_edge_ptr[body], body_framed_edge_ptr[body + 1]):
        _edge_frame(body_framed_edge[k], pos, edge_nodes, edge_faces, edge_third, edge_inward)
    for k in range(body_face_ptr[body], body_face_ptr[body + 1]):
        _face_frame(body_face[k], pos, face_nodes, face_normal)


@njit(inline="always", **NJ)
def rigid_surface_frames_of_body(body, q, body_framed_edge_ptr, body_framed_edge, body_face_ptr, body_face,
                                 edge_inward_body, face_normal_body, edge_inward, face_normal):
    """The frames of :func:`surface_frames_of_body` for a rigid body of orientation ``q`` (unit
    quaternion): its frames in the body's own frame (``edge_inward_body``, ``face_normal_body``,
    fixed at set-up; zero for an edge side without a face) turned by the rotation matrix of q —
    nine multiply–adds per vector instead of a normalisation with its division and square root
    (harness, 512 rigid cubes: 237 µs per step for all frames against 761 computed from the
    positions, 409 with quaternion rotations). The same vectors up to round-off (the surface nodes
    are placed by the same rotation); a face's |ab × ac| is its constant."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = matrix_xyz(q[0], q[1], q[2], q[3])
    for k in range(body_framed_edge_ptr[body], body_framed_edge_ptr[body + 1]):
        e = body_framed_edge[k]
        for slot in range(2):
            a0, a1, a2 = edge_inward_body[e, slot, 0], edge_inward_body[e, slot, 1], edge_inward_body[e, slot, 2]
            edge_inward[e, slot, 0] = r00 * a0 + r01 * a1 + r02 * a2
            edge_inward[e, slot, 1] = r10 * a0 + r11 * a1 + r12 * a2
            edge_inward[e, slot, 2] = r20 * a0 + r21 * a1 + r22 * a2
    for k in range(body_face_ptr[body], body_face_ptr[body + 1]):
        f = body_face[k]
        a0, a1, a2 = face_normal_body[f, 0], face_normal_body[f, 1], face_normal_body[f, 2]
        face_normal[f, 0] = r00 * a0 + r01 * a1 + r02 * a2
        face_normal[f, 1] = r10 * a0 + r11 * a1 + r12 * a2
        face_normal[f, 2] = r20 * a0 + r21 * a1 + r22 * a2
        face_normal[f, FACE_AREA2] = face_normal_body[f, FACE_AREA2]


@njit(**NJ_NO_NRT)
def rigid_surface_frames(quat, body_master, body_framed_edge_ptr, body_framed_edge, body_face_ptr, body_face,
                         edge_inward_body, face_normal_body, edge_inward, face_normal):
    """:func:`rigid_surface_frames_of_body` for every rigid body (``body_master[b]`` ≥ 0: its
    master node), after :func:`surface_frames` at a refresh, so that the refresh and the steps
    read the same frames."""
    for b in range(body_master.shape[0]):
        m = body_master[b]
        if m >= 0:
            rigid_surface_frames_of_body(b, quat[m], body_framed_edge_ptr, body_framed_edge, body_face_ptr,
                                         body_face, edge_inward_body, face_normal_body, edge_inward, face_normal)


@njit(inline="always", **NJ)
def _edge_frame(e, pos, edge_nodes, edge_faces, edge_third, edge_inward):
    a = edge_nodes[e, 0]
    b = edge_nodes[e, 1]
    for slot in range(2):
        if edge_faces[e, slot] < 0:
            edge_inward[e, slot, 0] = 0.0
            edge_inward[e, slot, 1] = 0.0
            edge_inward[e, slot, 2] = 0.0
            continue
        tx, ty, tz = _inward(pos, a, b, edge_third[e, slot])
        edge_inward[e, slot, 0] = tx
        edge_inward[e, slot, 1] = ty
        edge_inward[e, slot, 2] = tz


@njit(inline="always", **NJ)
def _face_frame(f, pos, face_nodes, face_normal):
    a = face_nodes[f, 0]
    b = face_nodes[f, 1]
    c = face_nodes[f, 2]
    abx, aby, abz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    acx, acy, acz = pos[c, 0] - pos[a, 0], pos[c, 1] - pos[a, 1], pos[c, 2] - pos[a, 2]
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    face_normal[f, 0] = nx / nn
    face_normal[f, 1] = ny / nn
    face_normal[f, 2] = nz / nn
    face_normal[f, FACE_AREA2] = nn


@njit(inline="always", **NJ)
def edge_wedge(pos, edge_nodes, edge_faces, edge_inward, e, px, py, pz):
    """P behind both adjacent faces' in-plane inward normals of edge e (always true for a wire)."""
    a = edge_nodes[e, 0]
    dx, dy, dz = px - pos[a, 0], py - pos[a, 1], pz - pos[a, 2]
    for slot in range(2):
        if edge_faces[e, slot] < 0:
            continue
        if dx * edge_inward[e, slot, 0] + dy * edge_inward[e, slot, 1] + dz * edge_inward[e, slot, 2] > 0.0:
            return False
    return True


@njit(inline="always", **NJ)
def edge_region(pos, edge_nodes, edge_faces, edge_inward, e, px, py, pz):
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
    return edge_wedge(pos, edge_nodes, edge_faces, edge_inward, e, px, py, pz)


@njit(inline="always", **NJ)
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


@njit(inline="always", **NJ)
def face_height(pos, face_nodes, face_normal, f, px, py, pz):
    """Signed distance of P from face f's plane (positive in front)."""
    a = face_nodes[f, 0]
    return ((px - pos[a, 0]) * face_normal[f, 0] + (py - pos[a, 1]) * face_normal[f, 1]
            + (pz - pos[a, 2]) * face_normal[f, 2])


@njit(inline="always", **NJ)
def _edge_side(pos, ca, f, k, px, py, pz):
    """(P − x_lo)·t for edge k of face f, t the in-plane inward vector its region test reads
    (``face_edge_slot``: for a flat edge the one both pfacets read, so the two tests are exact
    complements)."""
    e = ca.face_edges[f, k]
    lo = ca.edge_nodes[e, 0]
    slot = ca.face_edge_slot[f, k]
    t = ca.edge_inward
    return (px - pos[lo, 0]) * t[e, slot, 0] + (py - pos[lo, 1]) * t[e, slot, 1] + (pz - pos[lo, 2]) * t[e, slot, 2]


@njit(inline="always", **NJ)
def _outside_edge(sgn, side):
    """P outside face f at an edge with flat sign ``sgn`` and side value ``side`` (:func:`_edge_side`):
    a real edge (0) excludes its boundary, a flat edge's owner (> 0) takes it."""
    if sgn == 0:
        return side <= 0.0
    if sgn > 0:
        return side < 0.0
    return side >= 0.0


@njit(inline="always", **NJ)
def _inside_real_edges(pos, ca, f, px, py, pz):
    """P strictly inside each real edge of face f (the side tests of :func:`face_region`), and
    whether f has a folding flat edge (flat sign ±2: see :func:`face_region`). Flat edges with
    sign ±1: the owning face takes the boundary."""
    fold = False
    for k in range(3):
        sgn = ca.face_flat_sign[f, k]
        if sgn == 2 or sgn == -2:
            fold = True
            continue
        if _outside_edge(sgn, _edge_side(pos, ca, f, k, px, py, pz)):
            return False, fold
    return True, fold


@njit(inline="always", **NJ)
def _face_d2(pos, face_nodes, f, px, py, pz):
    """_pt_tri of P and face f: (u, v, w, q, d²)."""
    a, b, c = face_nodes[f, 0], face_nodes[f, 1], face_nodes[f, 2]
    return _pt_tri(px, py, pz, pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2],
                   pos[c, 0], pos[c, 1], pos[c, 2])


@njit(inline="always", **NJ)
def face_region(pos, ca, f, px, py, pz, h, reach):
    """P (at height ``h`` > 0 in front of face f, see :func:`face_height`, below ``reach``, the sum of
    the radii) in face f's region: strictly inside each real edge; at a flat edge (a diagonal
    between coplanar pfacets at rest) the owning face takes the boundary. ``pos`` the positions,
    ``ca`` the contact arrays (:class:`prism.contact.kernel_arrays.ContactArrays`: the faces' edges,
    slots and flat signs, this step's ``edge_inward``/``face_normal``). Returns (inside, u, v, w)
    with the barycentrics of the face's point.

    A flat edge of a deformable body (flat sign ±2) folds as the body deforms, and the two pfacets'
    planes then give different heights at the diagonal: within ``reach`` of the diagonal's plane P
    belongs to the pfacet nearer to it (the point–triangle distances, the sign's owner taking ties)
    where both claim it (in front within reach, inside their real edges; where only one does, and
    farther from the diagonal, where the nearer is the one on P's side, the diagonal's plane splits
    as on a rigid body), and the face's point is then the nearest point of the pfacet, so the
    vertex's overlap is continuous as it passes the fold (and its force the gradient of the
    energy: the nearest point minimises the distance)."""
    inside, fold = _inside_real_edges(pos, ca, f, px, py, pz)
    if not inside:
        return False, 0.0, 0.0, 0.0
    face_nodes, face_normal = ca.face_nodes, ca.face_normal
    near = False            # decided by distance at some diagonal: the nearest point's barycentrics
    u = v = w = d2 = 0.0
    if fold:
        for k in range(3):
            sgn = ca.face_flat_sign[f, k]
            if sgn != 2 and sgn != -2:
                continue
            e = ca.face_edges[f, k]
            g = ca.edge_faces[e, 0] if ca.edge_faces[e, 0] != f else ca.edge_faces[e, 1]
            side = _edge_side(pos, ca, f, k, px, py, pz)    # the same number in both pfacets' rows
            claimed = False
            if abs(side) < reach:
                hg = face_height(pos, face_nodes, face_normal, g, px, py, pz)
                claimed = 0.0 < hg < reach and _inside_real_edges(pos, ca, g, px, py, pz)[0]
            if not claimed:
                # farther from the diagonal than the reach (the nearer pfacet is then the one on
                # P's side: P is within reach of its plane and farther from the other), or g does
                # not claim P (beyond the plane P belongs to g's rim): the plane splits as on a
                # rigid body
                if _outside_edge(sgn, side):
                    return False, 0.0, 0.0, 0.0
                continue
            if not near:
                u, v, w, qx, qy, qz, d2, _ = _face_d2(pos, face_nodes, f, px, py, pz)
                near = True
            d2g = _face_d2(pos, face_nodes, g, px, py, pz)[6]
            if d2g < d2 or (d2g == d2 and sgn < 0):
                return False, 0.0, 0.0, 0.0
    if near:
        return True, u, v, w
    # barycentrics of the projection s of P: u = area(s, b, c)/area, v = area(a, s, c)/area
    a = face_nodes[f, 0]
    b = face_nodes[f, 1]
    c = face_nodes[f, 2]
    nx, ny, nz, a2 = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2], face_normal[f, FACE_AREA2]
    sx, sy, sz = px - h * nx, py - h * ny, pz - h * nz
    bsx, bsy, bsz = sx - pos[b, 0], sy - pos[b, 1], sz - pos[b, 2]
    bcx, bcy, bcz = pos[c, 0] - pos[b, 0], pos[c, 1] - pos[b, 1], pos[c, 2] - pos[b, 2]
    u = ((bcy * bsz - bcz * bsy) * nx + (bcz * bsx - bcx * bsz) * ny + (bcx * bsy - bcy * bsx) * nz) / a2
    csx, csy, csz = sx - pos[c, 0], sy - pos[c, 1], sz - pos[c, 2]
    cax, cay, caz = pos[a, 0] - pos[c, 0], pos[a, 1] - pos[c, 1], pos[a, 2] - pos[c, 2]
    v = ((cay * csz - caz * csy) * nx + (caz * csx - cax * csz) * ny + (cax * csy - cay * csx) * nz) / a2
    u = min(max(u, 0.0), 1.0)
    v = min(max(v, 0.0), 1.0 - u)
    return True, u, v, 1.0 - u - v


@njit(inline="always", **NJ)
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


@njit(inline="always", **NJ)
def clip_slide_term(pos, edge_nodes, edge_inward, plane_edge, slot, edge, nx, ny, nz):
    """−σ t of a closest point on ``edge`` clipped by the boundary plane (unit normal t =
    ``edge_inward[plane_edge, slot]``) of the other body: σ = (n·d)/(t·d), d the edge's direction;
    zero when not clipped (slot < 0)."""
    if slot < 0:
        return 0.0, 0.0, 0.0
    e0 = edge_nodes[edge, 0]
    e1 = edge_nodes[edge, 1]
    tx, ty, tz = (edge_inward[plane_edge, slot, 0], edge_inward[plane_edge, slot, 1],
                  edge_inward[plane_edge, slot, 2])
    ux, uy, uz = pos[e1, 0] - pos[e0, 0], pos[e1, 1] - pos[e0, 1], pos[e1, 2] - pos[e0, 2]
    den = tx * ux + ty * uy + tz * uz
    if den == 0.0:
        return 0.0, 0.0, 0.0
    sig = (nx * ux + ny * uy + nz * uz) / den
    return -sig * tx, -sig * ty, -sig * tz


@njit(inline="always", **NJ)
def ee_clip_terms(pos, edge_nodes, edge_inward, fa, fb, slot_b, slot_a, nx, ny, nz, d):
    """The terms of an edge–edge contact at a clip point that make its force the exact gradient of
    its energy ``½kδ²``, δ = r_A + r_B − d, d = |p_B − p_A|: ``(e, c_A, c_B)`` (nine numbers).

    A closest point at a clip point slides along its edge as the bodies move: p_B = q on e_B where
    e_B crosses the boundary plane (unit normal t_A, through e_A) of a face of A. For a rigid
    motion of B, ḋ = g₁·v_B(q) + g₂·v_B(p_A) with g₁ = n − σ_B t_A, σ_B = (n·d_B)/(t_A·d_B)
    (d_B = x_b1 − x_b0), and, when p_A is clipped by a plane t_B of B, g₂ = −σ_A t_B,
    σ_A = (n·d_A)/(t_B·d_A); A feels the opposite forces at the same points. The law applies
    ``kδ·(n + e)`` with ``e = −σ_B t_A − σ_A t_B`` at the core points (the nodes' weights) and
    the couples that move each force to its own point: ``kδ·c_A`` on A, ``c_A = −d n × (−σ_B t_A)``,
    and ``kδ·c_B`` on B, ``c_B = −d n × (−σ_A t_B)``: total force and moment are zero (momentum
    conserved), and for rigid bodies the force is the exact gradient (energy conserved). Both σ
    vanish where the unclipped closest points reach the plane (n ⊥ both edges there), so the
    force is continuous. The narrowphase stores only the two slots (``c_geo[:, GEO_CLIP_B]``,
    ``c_geo[:, GEO_CLIP_A]``); the law
    calls this for the touching contacts that have one."""
    e1x, e1y, e1z = clip_slide_term(pos, edge_nodes, edge_inward, fa, slot_b, fb, nx, ny, nz)
    e2x, e2y, e2z = clip_slide_term(pos, edge_nodes, edge_inward, fb, slot_a, fa, nx, ny, nz)
    return (e1x + e2x, e1y + e2y, e1z + e2z,
            -d * (ny * e1z - nz * e1y), -d * (nz * e1x - nx * e1z), -d * (nx * e1y - ny * e1x),
            -d * (ny * e2z - nz * e2y), -d * (nz * e2x - nx * e2z), -d * (nx * e2y - ny * e2x))


@njit(inline="always", **NJ)
def clip_plane_forces(pos, edge_nodes, edge_third, edge_inward, plane_edge, slot, edge, p, n, coef, force):
    """The forces of an edge–edge contact (unit normal ``n``) on the three nodes of the pfacet whose
    boundary plane clips ``edge`` at P = ``p`` (the plane of ``edge_inward[plane_edge, slot]``,
    through the plane edge's first node a, along the plane edge and ⊥ to t, the in-plane inward
    unit vector towards the pfacet's third node), added into ``force``: ``coef`` · (σ t on a, minus
    σ ∂((P − a)·t)/∂x_j on each node j, P held), σ = (n·u)/(u·t), u the clipped edge's direction.
    With ``coef`` = kδ when the clipped edge is B's and −kδ when it is A's, these are the exact
    gradient of ½kδ² with respect to the plane's nodes (the clip point slides along the clipped
    edge as the plane moves and turns), for any motion of them: :func:`ee_clip_terms`' couple,
    exact for rigid motions only, is for rigid bodies and fully held pfacets. Returns nothing;
    their sum is coef · σ t (the plane's nodes turn t, they do not translate it)."""
    px, py, pz = p
    nx, ny, nz = n
    lo = edge_nodes[plane_edge, 0]
    hi = edge_nodes[plane_edge, 1]
    th = edge_third[plane_edge, slot]
    tx, ty, tz = edge_inward[plane_edge, slot, 0], edge_inward[plane_edge, slot, 1], edge_inward[plane_edge, slot, 2]
    e0 = edge_nodes[edge, 0]
    e1 = edge_nodes[edge, 1]
    ux, uy, uz = pos[e1, 0] - pos[e0, 0], pos[e1, 1] - pos[e0, 1], pos[e1, 2] - pos[e0, 2]
    den = tx * ux + ty * uy + tz * uz
    if den == 0.0:
        return
    sig = coef * (nx * ux + ny * uy + nz * uz) / den
    # t = m/|m|, m = w3 − k·e the part of w3 = x_third − x_lo ⊥ e = x_hi − x_lo; with w = P − x_lo
    # (w·t = 0): d(w·t) = w·dm/|m| = g3·dx_third + ge·dx_hi − (g3 + ge)·dx_lo
    ex, ey, ez = pos[hi, 0] - pos[lo, 0], pos[hi, 1] - pos[lo, 1], pos[hi, 2] - pos[lo, 2]
    w3x, w3y, w3z = pos[th, 0] - pos[lo, 0], pos[th, 1] - pos[lo, 1], pos[th, 2] - pos[lo, 2]
    wx, wy, wz = px - pos[lo, 0], py - pos[lo, 1], pz - pos[lo, 2]
    ee = ex * ex + ey * ey + ez * ez
    k = (w3x * ex + w3y * ey + w3z * ez) / ee
    mx, my, mz = w3x - k * ex, w3y - k * ey, w3z - k * ez
    inv_m = 1.0 / math.sqrt(mx * mx + my * my + mz * mz)
    r = (wx * ex + wy * ey + wz * ez) / ee
    g3x, g3y, g3z = (wx - r * ex) * inv_m, (wy - r * ey) * inv_m, (wz - r * ez) * inv_m
    gex = (-r * w3x + 2.0 * k * r * ex - k * wx) * inv_m
    gey = (-r * w3y + 2.0 * k * r * ey - k * wy) * inv_m
    gez = (-r * w3z + 2.0 * k * r * ez - k * wz) * inv_m
    force[th, 0] -= sig * g3x
    force[th, 1] -= sig * g3y
    force[th, 2] -= sig * g3z
    force[hi, 0] -= sig * gex
    force[hi, 1] -= sig * gey
    force[hi, 2] -= sig * gez
    force[lo, 0] += sig * (tx + g3x + gex)
    force[lo, 1] += sig * (ty + g3y + gey)
    force[lo, 2] += sig * (tz + g3z + gez)


@njit(inline="always", **NJ)
def _miss():
    """:func:`pair_geometry`'s result for a pair that does not touch."""
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(inline="always", **NJ)
def _no_points():
    """The per-kind tuple of a pair that a pass rejected (``ok`` False): (ok, p_A, r_A, p_B, r_B, nodes
    of A, weights of A, nodes of B, weights of B, weight, slot_B, slot_A), of the same types as a
    hit's, so that the passes' results unify."""
    return (False, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), 0.0, (-1, -1, -1), (0.0, 0.0, 0.0), (-1, -1, -1),
            (0.0, 0.0, 0.0), 1.0, -1, -1)


@njit(inline="always", **NJ)
def _vv_points(fa, fb, pos, ca):
    """Vertex–vertex pair (fa, fb): the closest points, radii, nodes and weights of each side
    (:func:`pair_geometry`'s per-kind tuple): each vertex in the other's region (its weight,
    :func:`vertex_weight`), within reach."""
    ia = ca.vert_node[fa]
    ib = ca.vert_node[fb]
    pa = (pos[ia, 0], pos[ia, 1], pos[ia, 2])
    pb = (pos[ib, 0], pos[ib, 1], pos[ib, 2])
    ra = ca.node_radius[ia]
    rb = ca.node_radius[ib]
    if (pb[0] - pa[0]) ** 2 + (pb[1] - pa[1]) ** 2 + (pb[2] - pa[2]) ** 2 >= (ra + rb) ** 2:
        return _no_points()
    weight = 1.0
    # the two weights, fb's at a then fa's at b (one call site: one inlined copy)
    for k in range(2):
        wv, wp = (fb, pa) if k == 0 else (fa, pb)
        weight *= vertex_weight(pos, ca.vert_node, ca.vert_nbr_ptr, ca.vert_nbr, ca.vert_wire, wv, wp[0], wp[1],
                                wp[2])
        if weight == 0.0:
            return _no_points()
    return True, pa, ra, pb, rb, (ia, -1, -1), (1.0, 0.0, 0.0), (ib, -1, -1), (1.0, 0.0, 0.0), weight, -1, -1


@njit(inline="always", **NJ)
def _ve_points(kind, fa, fb, pos, ca, row, visited_end):
    """Vertex–edge (VE) or edge–vertex (EV) pair (fa, fb), row ``row``: the per-kind tuple of
    :func:`pair_geometry`. An edge crossing one of the vertex's edges near it is one contact, the
    edge–edge one: decided first, without geometry (:func:`crossing_weight`); then the vertex in
    the edge's region (:func:`edge_region`) and within reach."""
    v, e = (fa, fb) if kind == VE else (fb, fa)
    turn = (1.0, 0.0, 0.0, 0.0)
    if _has_corner_turning(ca, v, row):
        # the corner's turning against each of e's faces (each adds its share above 1)
        t_, tx, ty, tz = 1.0, 0.0, 0.0, 0.0
        for i in range(2):
            f = ca.edge_faces[e, i]
            if f >= 0:
                wi, gxi, gyi, gzi = corner_turning(ca.vert_turn_ptr, ca.vert_turn_face, ca.vert_turn_coef,
                                                   ca.face_normal, v, f, kind == VE)
                t_ += wi - 1.0
                tx += gxi
                ty += gyi
                tz += gzi
        turn = (t_, tx, ty, tz)
    weight, gx, gy, gz = crossing_weight(ca.vert_nbr_ptr, ca.vert_wire, v, ca.ee_ptr, ca.ee_pos, ca.ee_ok,
                                         ca.blk_order, ca.c_geo, row, visited_end, turn)
    if weight == 0.0:
        return _no_points()
    edge_nodes = ca.edge_nodes
    iv = ca.vert_node[v]
    px, py, pz = pos[iv, 0], pos[iv, 1], pos[iv, 2]
    if not edge_region(pos, edge_nodes, ca.edge_faces, ca.edge_inward, e, px, py, pz):
        return _no_points()
    e0 = edge_nodes[e, 0]
    e1 = edge_nodes[e, 1]
    t, qx, qy, qz, d2 = _pt_seg(px, py, pz, pos[e0, 0], pos[e0, 1], pos[e0, 2],
                                pos[e1, 0], pos[e1, 1], pos[e1, 2])
    rv = ca.node_radius[iv]
    re = ca.edge_radius[e]
    if d2 > (rv + re) * (rv + re) * (1.0 + 1e-12):      # out of reach
        return _no_points()
    ca.c_geo[row, GEO_TURN], ca.c_geo[row, GEO_TURN + 1], ca.c_geo[row, GEO_TURN + 2] = gx, gy, gz
    if kind == VE:
        return (True, (px, py, pz), rv, (qx, qy, qz), re, (iv, -1, -1), (1.0, 0.0, 0.0), (e0, e1, -1),
                (1.0 - t, t, 0.0), weight, -1, -1)
    return (True, (qx, qy, qz), re, (px, py, pz), rv, (e0, e1, -1), (1.0 - t, t, 0.0), (iv, -1, -1),
            (1.0, 0.0, 0.0), weight, -1, -1)


@njit(inline="always", **NJ)
def _vf_points(kind, fa, fb, pos, ca, row):
    """Vertex–face (VF) or face–vertex (FV) pair (fa, fb), row ``row``: the per-kind tuple of
    :func:`pair_geometry`: the vertex in front of the face within reach of its plane, in its region
    (:func:`face_region`); the face's point is the barycentric combination of its nodes. Between
    bodies that move rigidly the weight is the vertex's corner turning (:func:`corner_turning`),
    its gradient in ``ca.c_geo[row, GEO_TURN:GEO_TURN + 3]``."""
    v, f = (fa, fb) if kind == VF else (fb, fa)
    iv = ca.vert_node[v]
    px, py, pz = pos[iv, 0], pos[iv, 1], pos[iv, 2]
    f0, f1, f2 = ca.face_nodes[f, 0], ca.face_nodes[f, 1], ca.face_nodes[f, 2]
    rv = ca.node_radius[iv]
    rf = ca.node_radius[f0]
    h = face_height(pos, ca.face_nodes, ca.face_normal, f, px, py, pz)
    if h <= 0.0 or h >= rv + rf:       # behind the face, or too far from its plane
        return _no_points()
    inside, u, w1, w2 = face_region(pos, ca, f, px, py, pz, h, rv + rf)
    if not inside:
        return _no_points()
    qx = u * pos[f0, 0] + w1 * pos[f1, 0] + w2 * pos[f2, 0]
    qy = u * pos[f0, 1] + w1 * pos[f1, 1] + w2 * pos[f2, 1]
    qz = u * pos[f0, 2] + w1 * pos[f1, 2] + w2 * pos[f2, 2]
    weight, gx, gy, gz = 1.0, 0.0, 0.0, 0.0
    if _has_corner_turning(ca, v, row):
        weight, gx, gy, gz = corner_turning(ca.vert_turn_ptr, ca.vert_turn_face, ca.vert_turn_coef,
                                            ca.face_normal, v, f, kind == VF)
    ca.c_geo[row, GEO_TURN], ca.c_geo[row, GEO_TURN + 1], ca.c_geo[row, GEO_TURN + 2] = gx, gy, gz
    if kind == VF:
        return (True, (px, py, pz), rv, (qx, qy, qz), rf, (iv, -1, -1), (1.0, 0.0, 0.0), (f0, f1, f2),
                (u, w1, w2), weight, -1, -1)
    return (True, (qx, qy, qz), rf, (px, py, pz), rv, (f0, f1, f2), (u, w1, w2), (iv, -1, -1),
            (1.0, 0.0, 0.0), weight, -1, -1)


@njit(inline="always", **NJ)
def _ee_points(fa, fb, pos, ca, row, at):
    """Edge–edge pair (fa, fb) at position ``at`` of its block's visiting order: the per-kind tuple
    of :func:`pair_geometry` from :func:`_ee_closest`, whose ``ok`` is left in ``ca.ee_ok[at]`` for
    the block's vertex–edge rows."""
    edge_nodes = ca.edge_nodes
    ok, s, t, pax, pay, paz, pbx, pby, pbz, slot_b, slot_a = _ee_closest(
        pos, edge_nodes, ca.edge_radius, ca.edge_faces, ca.edge_inward, fa, fb)
    ca.ee_ok[at] = ok
    if not ok:
        return _no_points()
    w, gx, gy, gz = 1.0, 0.0, 0.0, 0.0
    if ca.body_unbonded[ca.cand[row, CAND_BODY_A]] and ca.body_unbonded[ca.cand[row, CAND_BODY_B]]:
        # both bodies move rigidly (or are held): the turning weight of a patch corner
        w, gx, gy, gz = turning_weight(ca.edge_faces, ca.edge_inward, ca.face_normal, fa, fb)
        if w < 0.0:
            w = 0.0
    if w <= 1e-12:
        ca.ee_ok[at] = False            # a crossing of weight 0 takes nothing from the vertex rows
        return _no_points()
    # the weight and gradient the block's vertex–edge rows read (crossing_weight); written here, as
    # the geometry pass writes the weight only for a row whose overlap comes out positive
    ca.c_geo[row, GEO_WEIGHT] = w
    ca.c_geo[row, GEO_TURN], ca.c_geo[row, GEO_TURN + 1], ca.c_geo[row, GEO_TURN + 2] = gx, gy, gz
    return (True, (pax, pay, paz), ca.edge_radius[fa], (pbx, pby, pbz), ca.edge_radius[fb],
            (edge_nodes[fa, 0], edge_nodes[fa, 1], -1), (1.0 - s, s, 0.0), (edge_nodes[fb, 0], edge_nodes[fb, 1], -1),
            (1.0 - t, t, 0.0), w, slot_b, slot_a)


@njit(inline="always", **NJ)
def pair_geometry(kind, fa, fb, pos, ca, row, at, visited_end):
    """Geometry of candidate pair ``(kind, fa, fb)`` at the positions ``pos``; ``ca`` the contact
    arrays (:class:`prism.contact.kernel_arrays.ContactArrays`: the topology, this step's
    ``edge_inward``/``face_normal`` from :func:`surface_frames`, the rows written below).

    Returns ``(touching, overlap, nx, ny, nz, cx, cy, cz, weight)``; ``weight`` is 1, or a turning
    weight in (0, 2) between bodies that move rigidly (:func:`turning_weight`, :func:`crossing_weight`;
    its gradient in A's rotation goes to ``ca.c_geo[row, GEO_TURN:GEO_TURN + 3]``), or a wire
    junction's inclusion–exclusion term (≤ −1, :func:`vertex_weight`, :func:`crossing_weight`);
    ``touching`` is False when a closest point lies outside the other feature's region, the cores
    coincide, or the overlap is ≤ 0. The cheapest test that can reject a pair runs first (distance
    or plane height, then region tests; one pass per kind: :func:`_vv_points`, :func:`_ve_points`,
    :func:`_vf_points`, :func:`_ee_points`), so the many candidates that do not touch cost little.
    For a touching pair row ``row`` of ``ca.c_nodes``/``ca.c_w`` gets the nodes and weights (slots
    ``NODES_A`` …: side A, ``NODES_B`` …: side B; unused slots node -1, weight 0), and ``ca.c_geo[row,
    GEO_CLIP_B]``, ``[row, GEO_CLIP_A]`` the clip slots of an edge–edge contact at a patch corner
    (``slot_B``, ``slot_A`` of :func:`_ee_closest`, -1 for none; see :func:`ee_clip_terms`).
    An edge–edge row, at position ``at`` of its block's visiting order, leaves its ``ok`` in
    ``ca.ee_ok[at]`` for the weights of the block's vertex–edge rows evaluated after it (``ee_ptr``,
    ``ee_pos``, ``visited_end``: see :func:`crossing_weight`).
    """
    if kind == VV:
        g = _vv_points(fa, fb, pos, ca)
    elif kind == VE or kind == EV:
        g = _ve_points(kind, fa, fb, pos, ca, row, visited_end)
    elif kind == VF or kind == FV:
        g = _vf_points(kind, fa, fb, pos, ca, row)
    else:  # EE
        g = _ee_points(fa, fb, pos, ca, row, at)
    ok, pa, ra, pb, rb, na, wa, nb, wb, weight, slot_b, slot_a = g
    if not ok:
        return _miss()
    pax, pay, paz = pa
    pbx, pby, pbz = pb
    dx, dy, dz = pbx - pax, pby - pay, pbz - paz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    overlap = ra + rb - d
    if overlap <= 0.0 or d == 0.0:
        return _miss()
    c_nodes, c_w = ca.c_nodes, ca.c_w
    c_nodes[row, NODES_A], c_nodes[row, NODES_A + 1], c_nodes[row, NODES_A + 2] = na
    c_nodes[row, NODES_B], c_nodes[row, NODES_B + 1], c_nodes[row, NODES_B + 2] = nb
    c_w[row, NODES_A], c_w[row, NODES_A + 1], c_w[row, NODES_A + 2] = wa
    c_w[row, NODES_B], c_w[row, NODES_B + 1], c_w[row, NODES_B + 2] = wb
    nx, ny, nz = dx / d, dy / d, dz / d
    ca.c_geo[row, GEO_CLIP_B] = slot_b
    ca.c_geo[row, GEO_CLIP_A] = slot_a
    if kind == VV:
        # no turning weight (the edge and face passes wrote theirs)
        ca.c_geo[row, GEO_TURN], ca.c_geo[row, GEO_TURN + 1], ca.c_geo[row, GEO_TURN + 2] = 0.0, 0.0, 0.0
    h = ra - 0.5 * overlap          # contact point midway between the two surfaces
    return True, overlap, nx, ny, nz, pax + h * nx, pay + h * ny, paz + h * nz, weight
