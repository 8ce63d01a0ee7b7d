"""Exact closest points between the core primitives of swept spheres (Numba kernels).

A PRISM particle is a union of swept spheres: a node is a sphere around a point, a connection a
capsule around a segment, a pfacet a rounded triangle around a triangle. Two swept spheres of radii
``r1``, ``r2`` touch when the distance between their *core* primitives is below ``r1 + r2``; the
closest points of the cores give the overlap, the normal and the contact point
(:func:`swept_sphere_contact`).

All public kernels are ``@njit(cache=True)`` scalar code in float64. Point arguments are 1-D float64
arrays of length 3 (only read, never written; the private kernels take scalar coordinates or (x, y, z)
tuples of floats); nothing is allocated; results are flat tuples of floats
(and one int). ``d2`` is always the *squared* distance ``|q − p|²`` recomputed from the returned
points, so the points reproduce it exactly.

Conventions
-----------
Segments
    A point of segment ``(a, b)`` is ``(1 − t)·a + t·b`` with ``t ∈ [0, 1]`` (``t = 0`` gives ``a`` and
    ``t = 1`` gives ``b`` bit-exactly). A zero-length segment (``a == b``) is the point ``a``, ``t = 0``.
Triangles
    A point of triangle ``(a, b, c)`` is ``u·a + v·b + w·c`` with ``u, v, w ≥ 0``, ``u + v + w = 1``
    (to round-off). A triangle is treated as *degenerate* when its height is below ``1e-12`` times its
    longest edge (``|ab × ac|² ≤ 1e-24·max|edge|⁴``, which includes zero area, coincident vertices and
    collinear vertices): it is then the union of its three edges, and nothing is divided by its area.
Voronoi region codes of :func:`closest_point_triangle` (Ericson, *Real-Time Collision Detection*
    §5.1.5): 0 face interior, 1/2/3 vertex a/b/c, 4/5/6 edge ab/bc/ca. The code names the feature
    whose relative interior holds the closest point ``q``; a point exactly on a region boundary gets
    the lower-dimensional feature (a point on edge ab is region 4, not 0; the corner of a vertex
    region is the vertex), as Ericson's ``<=`` tests do.
Parallel segments (:func:`closest_segment_segment`)
    Segments whose directions make an angle with ``sin θ ≤ 1e-13`` (tested on ``|d1 × d2|``, which
    is accurate for nearly parallel directions) are treated as parallel. When their projections
    overlap, every point of the overlap has the same distance to the other segment, so the kernel
    returns the pair at the **midpoint of the overlap interval** (measured on the first segment,
    the second point is its projection). This is deterministic, symmetric in the roles of the two
    endpoints of either segment, and continuous while one segment slides along the other; when the
    overlap shrinks to a point it joins continuously the endpoint-to-endpoint pair of disjoint
    parallel segments. Collinear segments are a special case (overlap → ``d2 = 0`` at the overlap's
    midpoint).
Segment parallel to a triangle (:func:`closest_segment_triangle`)
    By the same rule, a segment parallel to a (non-degenerate) triangle's plane (``sin ≤ 1e-13``)
    whose projection meets the triangle returns the midpoint of the part of the segment lying over
    the triangle, and the projection of that point onto the triangle (also for a segment lying in
    the plane: then ``d2 = 0``).
Ties
    Candidate pairs are evaluated in a fixed order (given in each kernel's docstring). A later
    candidate replaces the best so far only if its ``d2`` is smaller by more than a round-off
    margin (``1e-14·d·S + 1e-28·S²``, ``S`` the size plus position scale of the configuration), or
    if it ties within that margin and comes from the parallel overlap-midpoint rule while the best
    does not. Exact ties and ties blurred by rounding are therefore broken the same way (the earlier
    candidate wins, midpoint pairs are preferred), which keeps the choice reproducible under rigid
    motions; the returned ``d2`` exceeds the true minimum by at most the margin.

All kernels return finite numbers for finite input (degenerate primitives included).
"""
from __future__ import annotations

import math

from numba import njit

from ..numba_options import NJ_PYTHON_ERROR_MODEL

__all__ = ["closest_point_segment", "closest_segment_segment", "closest_point_triangle",
           "closest_segment_triangle", "closest_triangle_triangle", "swept_sphere_contact",
           "REGION_FACE", "REGION_VERTEX_A", "REGION_VERTEX_B", "REGION_VERTEX_C",
           "REGION_EDGE_AB", "REGION_EDGE_BC", "REGION_EDGE_CA"]

#: region codes of :func:`closest_point_triangle`
REGION_FACE = 0
REGION_VERTEX_A = 1
REGION_VERTEX_B = 2
REGION_VERTEX_C = 3
REGION_EDGE_AB = 4
REGION_EDGE_BC = 5
REGION_EDGE_CA = 6

_PAR_SIN2 = 1e-26      # sin² of the angle below which directions count as parallel
_AREA_TOL = 1e-24      # |ab × ac|² ≤ _AREA_TOL · max|edge|⁴  →  degenerate triangle
_TIE_EPS = 1e-14       # tie margin on d2: _TIE_EPS·d·S + _TIE_ABS·S² (S: size and position scale)
_TIE_ABS = 1e-28


# ----------------------------------------------------------------------------- scalar helpers
@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _clamp01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _dot(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _margin(best, scale2):
    """Round-off margin of a squared distance ``best`` in a configuration of squared scale S²."""
    return _TIE_EPS * math.sqrt(best * scale2) + _TIE_ABS * scale2


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _better(d2, par, best, best_par, scale2):
    """Does candidate (d2, par) replace the best so far (best, best_par)?

    Yes if it is smaller beyond round-off, or if it ties within round-off and comes from the
    parallel overlap-midpoint rule while the best does not.
    """
    m = _margin(best, scale2)
    return d2 < best - m or (par and not best_par and d2 <= best + m)


@njit(**NJ_PYTHON_ERROR_MODEL)
def _pt_seg(px, py, pz, ax, ay, az, bx, by, bz):
    """Closest point of segment ab to p → (t, qx, qy, qz, d2)."""
    dx, dy, dz = bx - ax, by - ay, bz - az
    dd = _dot(dx, dy, dz, dx, dy, dz)
    t = 0.0
    if dd > 0.0:
        t = _clamp01(_dot(px - ax, py - ay, pz - az, dx, dy, dz) / dd)
    s = 1.0 - t
    qx, qy, qz = s * ax + t * bx, s * ay + t * by, s * az + t * bz
    ex, ey, ez = px - qx, py - qy, pz - qz
    return t, qx, qy, qz, _dot(ex, ey, ez, ex, ey, ez)


@njit(**NJ_PYTHON_ERROR_MODEL)
def _seg_seg(a0x, a0y, a0z, a1x, a1y, a1z, b0x, b0y, b0z, b1x, b1y, b1z):
    """Closest points of segments a0a1 and b0b1 → (s, t, px, py, pz, qx, qy, qz, d2, par).

    ``par`` is True when the pair comes from the overlap-midpoint rule of parallel segments.
    """
    par = False
    d1x, d1y, d1z = a1x - a0x, a1y - a0y, a1z - a0z
    d2x, d2y, d2z = b1x - b0x, b1y - b0y, b1z - b0z
    rx, ry, rz = a0x - b0x, a0y - b0y, a0z - b0z
    a = _dot(d1x, d1y, d1z, d1x, d1y, d1z)
    e = _dot(d2x, d2y, d2z, d2x, d2y, d2z)
    f = _dot(d2x, d2y, d2z, rx, ry, rz)
    s = 0.0
    t = 0.0
    if a <= 0.0:
        if e > 0.0:
            t = _clamp01(f / e)
    elif e <= 0.0:
        s = _clamp01(-_dot(d1x, d1y, d1z, rx, ry, rz) / a)
    else:
        c = _dot(d1x, d1y, d1z, rx, ry, rz)
        b = _dot(d1x, d1y, d1z, d2x, d2y, d2z)
        nx, ny, nz = _cross(d1x, d1y, d1z, d2x, d2y, d2z)
        nn = _dot(nx, ny, nz, nx, ny, nz)
        if nn > _PAR_SIN2 * a * e:
            # line–line parameter s = n·(d2 × r)/|n|² (the cross-product form of Ericson's
            # (bf − ce)/(ae − b²), better conditioned), then Ericson's clamping sequence
            cx, cy, cz = _cross(d2x, d2y, d2z, rx, ry, rz)
            s = _clamp01(_dot(nx, ny, nz, cx, cy, cz) / nn)
            tnom = b * s + f
            if tnom < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif tnom > e:
                t = 1.0
                s = _clamp01((b - c) / a)
            else:
                t = tnom / e
        else:
            # parallel: parameters of b0 and b1 on the first segment's line
            sb0 = -c / a
            sb1 = (b - c) / a
            lo = min(sb0, sb1)
            hi = max(sb0, sb1)
            olo = max(lo, 0.0)
            ohi = min(hi, 1.0)
            if olo <= ohi:
                s = 0.5 * (olo + ohi)      # midpoint of the overlap
                par = True
            elif hi < 0.0:
                s = 0.0
            else:
                s = 1.0
            t = _clamp01((b * s + f) / e)
    s1 = 1.0 - s
    t1 = 1.0 - t
    px, py, pz = s1 * a0x + s * a1x, s1 * a0y + s * a1y, s1 * a0z + s * a1z
    qx, qy, qz = t1 * b0x + t * b1x, t1 * b0y + t * b1y, t1 * b0z + t * b1z
    ex, ey, ez = qx - px, qy - py, qz - pz
    return s, t, px, py, pz, qx, qy, qz, _dot(ex, ey, ez, ex, ey, ez), par


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _max_edge2(abx, aby, abz, acx, acy, acz, bcx, bcy, bcz):
    return max(_dot(abx, aby, abz, abx, aby, abz), _dot(acx, acy, acz, acx, acy, acz),
               _dot(bcx, bcy, bcz, bcx, bcy, bcz))


@njit(**NJ_PYTHON_ERROR_MODEL)
def _edge_bary(k, t):
    """Barycentrics (u, v, w) of parameter t on edge k (0: a→b, 1: b→c, 2: c→a)."""
    if k == 0:
        return 1.0 - t, t, 0.0
    if k == 1:
        return 0.0, 1.0 - t, t
    return t, 0.0, 1.0 - t


@njit(**NJ_PYTHON_ERROR_MODEL)
def _edge_region(k, t):
    if k == 0:
        return 1 if t <= 0.0 else (2 if t >= 1.0 else 4)
    if k == 1:
        return 2 if t <= 0.0 else (3 if t >= 1.0 else 5)
    return 3 if t <= 0.0 else (1 if t >= 1.0 else 6)


@njit(**NJ_PYTHON_ERROR_MODEL)
def _pt_tri(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle abc to p → (u, v, w, qx, qy, qz, d2, region)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    bcx, bcy, bcz = cx - bx, cy - by, cz - bz
    nx, ny, nz = _cross(abx, aby, abz, acx, acy, acz)
    nn = _dot(nx, ny, nz, nx, ny, nz)
    l2 = _max_edge2(abx, aby, abz, acx, acy, acz, bcx, bcy, bcz)
    if nn > _AREA_TOL * l2 * l2:
        # orthogonal projection p' of p on the plane, then the unnormalised barycentrics of p'
        # (Ericson's va, vb, vc) as triple products; p' rather than p keeps their round-off small
        h = _dot(nx, ny, nz, px - ax, py - ay, pz - az) / nn
        sx, sy, sz = px - h * nx, py - h * ny, pz - h * nz
        kx, ky, kz = _cross(abx, aby, abz, sx - ax, sy - ay, sz - az)
        vc = _dot(nx, ny, nz, kx, ky, kz)
        kx, ky, kz = _cross(sx - ax, sy - ay, sz - az, acx, acy, acz)
        vb = _dot(nx, ny, nz, kx, ky, kz)
        kx, ky, kz = _cross(bcx, bcy, bcz, sx - bx, sy - by, sz - bz)
        va = _dot(nx, ny, nz, kx, ky, kz)
        if va > 0.0 and vb > 0.0 and vc > 0.0:
            sm = va + vb + vc
            u, v, w = va / sm, vb / sm, vc / sm
            # q from the barycentrics (not p' itself): exactly on the triangle even when the
            # normal of a thin triangle is inaccurate, and the error is then along the face
            qx, qy, qz = u * ax + v * bx + w * cx, u * ay + v * by + w * cy, u * az + v * bz + w * cz
            ex, ey, ez = px - qx, py - qy, pz - qz
            return u, v, w, qx, qy, qz, _dot(ex, ey, ez, ex, ey, ez), 0
    # projection outside (or on the boundary of) the triangle, or degenerate triangle:
    # the closest point is on the boundary — closest of the edges ab, bc, ca (first wins ties)
    t, qx, qy, qz, d2 = _pt_seg(px, py, pz, ax, ay, az, bx, by, bz)
    k = 0
    t2, rx, ry, rz, e2 = _pt_seg(px, py, pz, bx, by, bz, cx, cy, cz)
    if e2 < d2:
        t, qx, qy, qz, d2, k = t2, rx, ry, rz, e2, 1
    t2, rx, ry, rz, e2 = _pt_seg(px, py, pz, cx, cy, cz, ax, ay, az)
    if e2 < d2:
        t, qx, qy, qz, d2, k = t2, rx, ry, rz, e2, 2
    u, v, w = _edge_bary(k, t)
    return u, v, w, qx, qy, qz, d2, _edge_region(k, t)


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _clip(lo, hi, f0, f1):
    """Restrict [lo, hi] to where f0 + s(f1 − f0) ≥ 0."""
    if f0 < 0.0:
        if f1 < 0.0:
            return 2.0, -1.0
        return max(lo, f0 / (f0 - f1)), hi
    if f1 < 0.0:
        return lo, min(hi, f0 / (f0 - f1))
    return lo, hi


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _bary_numerators(p, a, b, c, n):
    """The unnormalised barycentrics (va, vb, vc) of point p's projection on the plane of triangle
    abc (normal ``n`` = ab × ac; (x, y, z) tuples): the triple products n·(bc × bp), n·(ap × ac),
    n·(ab × ap)."""
    px, py, pz = p
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    nx, ny, nz = n
    kx, ky, kz = _cross(bx - ax, by - ay, bz - az, px - ax, py - ay, pz - az)
    vc = _dot(nx, ny, nz, kx, ky, kz)
    kx, ky, kz = _cross(px - ax, py - ay, pz - az, cx - ax, cy - ay, cz - az)
    vb = _dot(nx, ny, nz, kx, ky, kz)
    kx, ky, kz = _cross(cx - bx, cy - by, cz - bz, px - bx, py - by, pz - bz)
    va = _dot(nx, ny, nz, kx, ky, kz)
    return va, vb, vc


@njit(**NJ_PYTHON_ERROR_MODEL)
def _seg_plane_cross(a0, a1, a, b, c, n, nn):
    """Proper crossing of segment a0a1 through non-degenerate triangle abc (points as (x, y, z)
    tuples; normal ``n`` = ab × ac, ``nn`` = |n|²).

    Returns (hit, s, u, v, w, x, y, z); segments parallel to the plane (sin ≤ 1e-13, including
    segments lying in it) never hit here.
    """
    a0x, a0y, a0z = a0
    a1x, a1y, a1z = a1
    ax, ay, az = a
    nx, ny, nz = n
    h0 = _dot(nx, ny, nz, a0x - ax, a0y - ay, a0z - az)
    h1 = _dot(nx, ny, nz, a1x - ax, a1y - ay, a1z - az)
    if (h0 > 0.0 and h1 > 0.0) or (h0 < 0.0 and h1 < 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    dx, dy, dz = a1x - a0x, a1y - a0y, a1z - a0z
    dh = h1 - h0
    if dh * dh <= _PAR_SIN2 * nn * _dot(dx, dy, dz, dx, dy, dz):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    s = _clamp01(h0 / (h0 - h1))
    s1 = 1.0 - s
    x, y, z = s1 * a0x + s * a1x, s1 * a0y + s * a1y, s1 * a0z + s * a1z
    va, vb, vc = _bary_numerators((x, y, z), a, b, c, n)
    if va >= 0.0 and vb >= 0.0 and vc >= 0.0:
        sm = va + vb + vc
        if sm > 0.0:
            return True, s, va / sm, vb / sm, vc / sm, x, y, z
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _seg_over_parallel_tri(a0, a1, a, b, c, n):
    """A segment a0a1 parallel to the plane of triangle abc (normal ``n`` = ab × ac; points as
    (x, y, z) tuples): the part of the segment over the triangle, by clipping the (affine in s)
    barycentric numerators of the projected point to ≥ 0. Returns (found, s, u, v, w, p…, q…, d2)
    with the midpoint of that part and its projection."""
    va0, vb0, vc0 = _bary_numerators(a0, a, b, c, n)
    va1, vb1, vc1 = _bary_numerators(a1, a, b, c, n)
    lo, hi = _clip(0.0, 1.0, va0, va1)
    lo, hi = _clip(lo, hi, vb0, vb1)
    lo, hi = _clip(lo, hi, vc0, vc1)
    if lo <= hi:
        s = 0.5 * (lo + hi)
        s1 = 1.0 - s
        fa = max(s1 * va0 + s * va1, 0.0)
        fb = max(s1 * vb0 + s * vb1, 0.0)
        fc = max(s1 * vc0 + s * vc1, 0.0)
        sm = fa + fb + fc
        if sm > 0.0:
            px, py, pz = s1 * a0[0] + s * a1[0], s1 * a0[1] + s * a1[1], s1 * a0[2] + s * a1[2]
            u, v, w = fa / sm, fb / sm, fc / sm
            qx = u * a[0] + v * b[0] + w * c[0]
            qy = u * a[1] + v * b[1] + w * c[1]
            qz = u * a[2] + v * b[2] + w * c[2]
            ex, ey, ez = qx - px, qy - py, qz - pz
            return True, s, u, v, w, px, py, pz, qx, qy, qz, _dot(ex, ey, ez, ex, ey, ez)
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(**NJ_PYTHON_ERROR_MODEL)
def _seg_tri(a0, a1, a, b, c):
    """Closest points of segment a0a1 and triangle abc (points as (x, y, z) tuples) →
    (s, u, v, w, p…, q…, d2)."""
    a0x, a0y, a0z = a0
    a1x, a1y, a1z = a1
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    bcx, bcy, bcz = cx - bx, cy - by, cz - bz
    nx, ny, nz = _cross(abx, aby, abz, acx, acy, acz)
    nn = _dot(nx, ny, nz, nx, ny, nz)
    l2 = _max_edge2(abx, aby, abz, acx, acy, acz, bcx, bcy, bcz)
    dx, dy, dz = a1x - a0x, a1y - a0y, a1z - a0z
    dd = _dot(dx, dy, dz, dx, dy, dz)
    if nn > _AREA_TOL * l2 * l2 and dd > 0.0:
        h0 = _dot(nx, ny, nz, a0x - ax, a0y - ay, a0z - az)
        h1 = _dot(nx, ny, nz, a1x - ax, a1y - ay, a1z - az)
        dh = h1 - h0
        if dh * dh <= _PAR_SIN2 * nn * dd:
            # parallel to the plane: the part of the segment over the triangle
            found, s, u, v, w, px, py, pz, qx, qy, qz, d2 = _seg_over_parallel_tri(a0, a1, a, b, c, (nx, ny, nz))
            if found:
                return s, u, v, w, px, py, pz, qx, qy, qz, d2
        else:
            hit, s, u, v, w, x, y, z = _seg_plane_cross(a0, a1, a, b, c, (nx, ny, nz), nn)
            if hit:
                return s, u, v, w, x, y, z, x, y, z, 0.0
    scale2 = dd + l2 + _dot(a0x, a0y, a0z, a0x, a0y, a0z) + _dot(ax, ay, az, ax, ay, az)
    X = (ax, bx, cx)
    Y = (ay, by, cy)
    Z = (az, bz, cz)
    # segment against the edges ab, bc, ca
    best = math.inf
    best_par = False
    s = u = v = w = px = py = pz = qx = qy = qz = 0.0
    for k in range(3):
        k2 = (k + 1) % 3
        s2, t2, rx, ry, rz, gx, gy, gz, e2, par = _seg_seg(a0x, a0y, a0z, a1x, a1y, a1z,
                                                           X[k], Y[k], Z[k], X[k2], Y[k2], Z[k2])
        if k == 0 or _better(e2, par, best, best_par, scale2):
            best, best_par, s, px, py, pz, qx, qy, qz = e2, par, s2, rx, ry, rz, gx, gy, gz
            u, v, w = _edge_bary(k, t2)
    # the endpoints a0, a1 against the triangle
    u2, v2, w2, gx, gy, gz, e2, _ = _pt_tri(a0x, a0y, a0z, ax, ay, az, bx, by, bz, cx, cy, cz)
    if _better(e2, False, best, best_par, scale2):
        s, u, v, w, px, py, pz, qx, qy, qz, best = 0.0, u2, v2, w2, a0x, a0y, a0z, gx, gy, gz, e2
    u2, v2, w2, gx, gy, gz, e2, _ = _pt_tri(a1x, a1y, a1z, ax, ay, az, bx, by, bz, cx, cy, cz)
    if _better(e2, False, best, best_par, scale2):
        s, u, v, w, px, py, pz, qx, qy, qz, best = 1.0, u2, v2, w2, a1x, a1y, a1z, gx, gy, gz, e2
    return s, u, v, w, px, py, pz, qx, qy, qz, best


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _tri_plane(a, b, c):
    """Normal n = ab × ac of triangle abc ((x, y, z) tuples), |n|², the largest squared edge length
    and whether the triangle is non-degenerate: (n, nn, l2, ok)."""
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    nx, ny, nz = _cross(bx - ax, by - ay, bz - az, cx - ax, cy - ay, cz - az)
    nn = _dot(nx, ny, nz, nx, ny, nz)
    l2 = _max_edge2(bx - ax, by - ay, bz - az, cx - ax, cy - ay, cz - az, cx - bx, cy - by, cz - bz)
    return (nx, ny, nz), nn, l2, nn > _AREA_TOL * l2 * l2


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _strictly_one_side(n, o, p, q, r):
    """All of p, q, r strictly on one side of the plane through o with normal n ((x, y, z) tuples)."""
    nx, ny, nz = n
    h0 = _dot(nx, ny, nz, p[0] - o[0], p[1] - o[1], p[2] - o[2])
    h1 = _dot(nx, ny, nz, q[0] - o[0], q[1] - o[1], q[2] - o[2])
    h2 = _dot(nx, ny, nz, r[0] - o[0], r[1] - o[1], r[2] - o[2])
    return (h0 > 0.0 and h1 > 0.0 and h2 > 0.0) or (h0 < 0.0 and h1 < 0.0 and h2 < 0.0)


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _edge_crossing(t1, t2, n2, nn2):
    """The first edge (ab, bc, ca) of triangle ``t1`` = (a, b, c) crossing triangle ``t2`` (normal
    ``n2``, |n2|² ``nn2``): (hit, the edge's barycentrics on t1 (3), t2's barycentrics (3), the
    crossing point (3))."""
    for k in range(3):
        k2 = (k + 1) % 3
        hit, s, u, v, w, x, y, z = _seg_plane_cross(t1[k], t1[k2], t2[0], t2[1], t2[2], n2, nn2)
        if hit:
            u1, v1, w1 = _edge_bary(k, s)
            return True, u1, v1, w1, u, v, w, x, y, z
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(inline="always", **NJ_PYTHON_ERROR_MODEL)
def _tri_tri_nearest(t1, t2, scale2):
    """Steps 2 and 3 of :func:`_tri_tri` for triangles ``t1`` = (a, b, c), ``t2`` = (d, e, f) of
    squared scale ``scale2``: the nine edge pairs, then the vertices against the other triangle.
    Returns (u1, v1, w1, u2, v2, w2, p…, q…, d2)."""
    best = math.inf
    best_par = False
    u1 = v1 = w1 = u2 = v2 = w2 = 0.0
    px = py = pz = qx = qy = qz = 0.0
    # 2. the nine edge pairs, (ab, bc, ca) × (de, ef, fd), row-major
    for i in range(3):
        i2 = (i + 1) % 3
        for j in range(3):
            j2 = (j + 1) % 3
            s, t, rx, ry, rz, gx, gy, gz, e2, par = _seg_seg(
                t1[i][0], t1[i][1], t1[i][2], t1[i2][0], t1[i2][1], t1[i2][2],
                t2[j][0], t2[j][1], t2[j][2], t2[j2][0], t2[j2][1], t2[j2][2])
            if (i == 0 and j == 0) or _better(e2, par, best, best_par, scale2):
                best, best_par, px, py, pz, qx, qy, qz = e2, par, rx, ry, rz, gx, gy, gz
                u1, v1, w1 = _edge_bary(i, s)
                u2, v2, w2 = _edge_bary(j, t)
    # 3. the vertices a, b, c against def, then d, e, f against abc
    d, e, f = t2
    for k in range(3):
        u, v, w, gx, gy, gz, e2, _ = _pt_tri(t1[k][0], t1[k][1], t1[k][2],
                                             d[0], d[1], d[2], e[0], e[1], e[2], f[0], f[1], f[2])
        if _better(e2, False, best, best_par, scale2):
            best, px, py, pz, qx, qy, qz = e2, t1[k][0], t1[k][1], t1[k][2], gx, gy, gz
            u1, v1, w1 = _edge_bary(k, 0.0)
            u2, v2, w2 = u, v, w
    a, b, c = t1
    for k in range(3):
        u, v, w, gx, gy, gz, e2, _ = _pt_tri(t2[k][0], t2[k][1], t2[k][2],
                                             a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])
        if _better(e2, False, best, best_par, scale2):
            best, px, py, pz, qx, qy, qz = e2, gx, gy, gz, t2[k][0], t2[k][1], t2[k][2]
            u1, v1, w1 = u, v, w
            u2, v2, w2 = _edge_bary(k, 0.0)
    return u1, v1, w1, u2, v2, w2, px, py, pz, qx, qy, qz, best


@njit(**NJ_PYTHON_ERROR_MODEL)
def _tri_tri(a, b, c, d, e, f):
    """Closest points of triangles abc and def (points as (x, y, z) tuples) →
    (u1, v1, w1, u2, v2, w2, p…, q…, d2)."""
    n1, nn1, l21, ok1 = _tri_plane(a, b, c)
    n2, nn2, l22, ok2 = _tri_plane(d, e, f)
    t1 = (a, b, c)
    t2 = (d, e, f)
    # 1. intersection: an edge of one triangle crossing the other (skipped when one triangle lies
    #    strictly on one side of the other's plane)
    sep = False
    if ok1:
        sep = _strictly_one_side(n1, a, d, e, f)
    if ok2 and not sep:
        sep = _strictly_one_side(n2, d, a, b, c)
    if not sep:
        if ok2:
            hit, u1, v1, w1, u, v, w, x, y, z = _edge_crossing(t1, t2, n2, nn2)
            if hit:
                return u1, v1, w1, u, v, w, x, y, z, x, y, z, 0.0
        if ok1:
            hit, u2, v2, w2, u, v, w, x, y, z = _edge_crossing(t2, t1, n1, nn1)
            if hit:
                return u, v, w, u2, v2, w2, x, y, z, x, y, z, 0.0
    scale2 = l21 + l22 + _dot(a[0], a[1], a[2], a[0], a[1], a[2]) + _dot(d[0], d[1], d[2], d[0], d[1], d[2])
    return _tri_tri_nearest(t1, t2, scale2)


# ----------------------------------------------------------------------------- public kernels
@njit(**NJ_PYTHON_ERROR_MODEL)
def closest_point_segment(p, a, b):
    """Closest point of segment ``ab`` to point ``p``.

    Returns ``(t, qx, qy, qz, d2)`` with ``q = (1 − t)·a + t·b``, ``t ∈ [0, 1]`` and
    ``d2 = |p − q|²``. A zero-length segment (``a == b``) gives ``t = 0``, ``q = a``.
    """
    return _pt_seg(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2])


@njit(**NJ_PYTHON_ERROR_MODEL)
def closest_segment_segment(a0, a1, b0, b1):
    """Closest points of segments ``a0a1`` and ``b0b1`` (Ericson §5.1.9).

    Returns ``(s, t, px, py, pz, qx, qy, qz, d2)`` with ``p = (1 − s)·a0 + s·a1`` on the first
    segment, ``q = (1 − t)·b0 + t·b1`` on the second, ``s, t ∈ [0, 1]``, ``d2 = |q − p|²``.

    * Zero-length segments are points (their parameter is 0; both degenerate → ``s = t = 0``).
    * Non-parallel segments: the unique closest pair; the line–line solution uses
      ``s = n·(d2 × r)/|n|²`` with ``n = d1 × d2`` followed by Ericson's clamping sequence.
    * Parallel segments (``sin θ ≤ 1e-13``) whose projections overlap: the pair at the **midpoint of
      the overlap interval** (on the first segment; ``q`` is its projection on the second), which is
      continuous while the segments slide along each other. Disjoint parallel segments: the pair of
      nearest endpoints (``s`` = 0 or 1 and the projection of that endpoint).
    """
    s, t, px, py, pz, qx, qy, qz, d2, _ = _seg_seg(a0[0], a0[1], a0[2], a1[0], a1[1], a1[2],
                                                   b0[0], b0[1], b0[2], b1[0], b1[1], b1[2])
    return s, t, px, py, pz, qx, qy, qz, d2


@njit(**NJ_PYTHON_ERROR_MODEL)
def closest_point_triangle(p, a, b, c):
    """Closest point of triangle ``abc`` to point ``p`` (Ericson §5.1.5 Voronoi regions).

    Returns ``(u, v, w, qx, qy, qz, d2, region)`` with ``q = u·a + v·b + w·c`` (``u, v, w ≥ 0``,
    ``u + v + w = 1``), ``d2 = |p − q|²`` and the Voronoi region of ``p``: 0 face interior,
    1/2/3 vertex a/b/c, 4/5/6 edge ab/bc/ca. Points on a region boundary get the lower-dimensional
    feature (a point on edge ab → 4, on vertex b → 2).

    Face region: the barycentrics of the orthogonal projection ``p'`` come from triple products
    ``n·(ab × ap')`` etc. (``n = ab × ac``) normalised to sum 1, and ``q`` is their combination of
    the vertices (for a thin triangle this stays on the triangle although its normal, hence ``p'``,
    is less accurate). Otherwise the
    closest point lies on the boundary and is the closest of the edges ab, bc, ca (first wins ties).
    A degenerate triangle (height ≤ 1e-12 × longest edge, zero area in particular) is treated as
    its three edges only, so no NaN is produced; its region codes are the vertex/edge codes.
    """
    return _pt_tri(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])


@njit(**NJ_PYTHON_ERROR_MODEL)
def closest_segment_triangle(a0, a1, a, b, c):
    """Closest points of segment ``a0a1`` and triangle ``abc``.

    Returns ``(s, u, v, w, px, py, pz, qx, qy, qz, d2)``: ``p = (1 − s)·a0 + s·a1`` on the
    segment, ``q = u·a + v·b + w·c`` on the triangle, ``d2 = |q − p|²``.

    Candidates, in this order (a later one wins only if smaller beyond round-off, or if it ties and
    is an overlap-midpoint pair of a segment parallel to an edge):

    1. the segment parallel to the (non-degenerate) triangle's plane with its projection meeting the
       triangle: the midpoint of the part of the segment over the triangle and its projection
       (as a barycentric combination; optimal, returned at once; ``d2 = 0`` for a segment lying in
       the plane across the triangle);
       otherwise the segment crossing the plane inside the triangle: ``p = q`` = the intersection
       point, ``d2 = 0`` (returned at once);
    2. the segment against the edges ab, bc, ca (:func:`closest_segment_segment`, so a segment
       parallel to an edge gets the overlap-midpoint pair);
    3. the endpoints a0, a1 against the triangle (:func:`closest_point_triangle`).

    Degenerate triangles use only 2–3 (their edges); a zero-length segment is the point a0 (``s = 0``).
    """
    return _seg_tri((a0[0], a0[1], a0[2]), (a1[0], a1[1], a1[2]), (a[0], a[1], a[2]), (b[0], b[1], b[2]),
                    (c[0], c[1], c[2]))


@njit(**NJ_PYTHON_ERROR_MODEL)
def closest_triangle_triangle(a, b, c, d, e, f):
    """Closest points of triangles ``abc`` and ``def``.

    Returns ``(u1, v1, w1, u2, v2, w2, px, py, pz, qx, qy, qz, d2)``: ``p = u1·a + v1·b + w1·c``,
    ``q = u2·d + v2·e + w2·f``, ``d2 = |q − p|²``.

    Candidates, in this order (a later one wins only if smaller beyond round-off, or if it ties and
    is an overlap-midpoint pair of parallel edges):

    1. intersection: the first of the edges ab, bc, ca crossing def, then of de, ef, fd crossing abc
       (skipped when all vertices of one triangle are strictly on one side of the other's plane):
       ``p = q`` = the crossing point, ``d2 = 0``, returned at once. Edges lying in the other
       triangle's plane do not count as crossings; coplanar overlaps are found by 2–3 (``d2 = 0``);
    2. the nine edge pairs (ab, bc, ca) × (de, ef, fd), row-major (parallel edges get the
       overlap-midpoint pair of :func:`closest_segment_segment`);
    3. the vertices a, b, c against def, then d, e, f against abc.

    The distance is exact for any configuration; for parallel faces over each other (a continuum of
    closest pairs) the pair is chosen by this order, not by a midpoint rule. Degenerate triangles
    take part through their edges and vertices only.
    """
    return _tri_tri((a[0], a[1], a[2]), (b[0], b[1], b[2]), (c[0], c[1], c[2]),
                    (d[0], d[1], d[2]), (e[0], e[1], e[2]), (f[0], f[1], f[2]))


@njit(**NJ_PYTHON_ERROR_MODEL)
def swept_sphere_contact(px, py, pz, qx, qy, qz, r1, r2):
    """Contact geometry of two swept spheres from the closest points of their cores.

    ``p`` is the closest point on primitive 1 (radius ``r1``), ``q`` on primitive 2 (radius ``r2``).
    Returns ``(overlap, nx, ny, nz, cx, cy, cz)``:

    * ``overlap = r1 + r2 − |q − p|`` (positive: the swept spheres interpenetrate; negative: gap);
    * ``n = (q − p)/|q − p|``, the unit normal from 1 to 2 (force on 2 is along +n when pushed apart);
    * ``c = ((p + r1·n) + (q − r2·n))/2``, midway between the two surface points (inside both
      bodies when they overlap, in the gap otherwise).

    If ``|q − p| = 0`` (the cores touch or intersect, so no normal follows from the closest points)
    the kernel returns ``n = (0, 0, 0)``, ``overlap = r1 + r2`` and ``c = (p + q)/2``; the caller must
    then supply a normal (e.g. from the previous step or the centroid line).
    """
    dx, dy, dz = qx - px, qy - py, qz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    mx, my, mz = 0.5 * (px + qx), 0.5 * (py + qy), 0.5 * (pz + qz)
    if not dist > 0.0:
        return r1 + r2, 0.0, 0.0, 0.0, mx, my, mz
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    h = 0.5 * (r1 - r2)
    return r1 + r2 - dist, nx, ny, nz, mx + h * nx, my + h * ny, mz + h * nz
