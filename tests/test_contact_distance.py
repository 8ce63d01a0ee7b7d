"""Closest points of swept-sphere cores: brute force, optimality (KKT), Voronoi regions, edge cases.

Every kernel is checked three ways:

* against dense sampling: the kernel distance is never larger than a sampled distance (+1e-12) and
  never smaller than the sampled minimum minus the sampling resolution;
* the returned points lie on the primitives (parameters in [0, 1], barycentrics ≥ 0 summing to 1),
  reproduce the returned squared distance, and satisfy the first-order optimality (KKT / variational
  inequality) conditions, which for these convex problems prove they are a closest pair;
* on hand-built degenerate, parallel, touching and intersecting configurations with known answers.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from prism.contact.distance import (closest_point_segment, closest_point_triangle,
                                    closest_segment_segment, closest_segment_triangle,
                                    closest_triangle_triangle, swept_sphere_contact)

SLACK = 1e-12        # distance slack against sampled distances (coordinates are O(1))
N_CASES = 200
N_SEG = 2001         # samples along a segment
N_TRI = 150          # barycentric subdivisions of a triangle


def F(x):
    return np.asarray(x, dtype=np.float64)


# ----------------------------------------------------------------------------- references (NumPy)
def seg_samples(a, b, n=N_SEG):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1.0 - t) * a + t * b


def tri_samples(a, b, c, n=N_TRI):
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    m = i + j <= n
    v, w = (i[m] / n)[:, None], (j[m] / n)[:, None]
    return (1.0 - v - w) * a + v * b + w * c


def ref_point_segment_d2(P, a, b):
    """Exact squared distances of points P (N, 3) to segment ab (projection and clamp)."""
    d = b - a
    dd = d @ d
    t = np.zeros(len(P)) if dd == 0.0 else np.clip((P - a) @ d / dd, 0.0, 1.0)
    Q = a + t[:, None] * d
    return ((P - Q) ** 2).sum(axis=1)


def ref_point_triangle_d2(P, a, b, c):
    """Squared distances of points P to triangle abc: min(edges, in-plane foot via a Gram solve).

    Every value is the distance to an actual point of the triangle (an upper bound), exact where the
    foot of the perpendicular is inside; the Gram system is used only for well-shaped triangles.
    """
    d2 = np.minimum(np.minimum(ref_point_segment_d2(P, a, b), ref_point_segment_d2(P, b, c)),
                    ref_point_segment_d2(P, c, a))
    e0, e1 = b - a, c - a
    n = np.cross(e0, e1)
    l2 = max(e0 @ e0, e1 @ e1, (c - b) @ (c - b))
    if n @ n > 1e-12 * l2 * l2:
        G = np.array([[e0 @ e0, e0 @ e1], [e0 @ e1, e1 @ e1]])
        vw = np.linalg.solve(G, np.stack([(P - a) @ e0, (P - a) @ e1]))
        v, w = vw
        inside = (v >= 0) & (w >= 0) & (v + w <= 1)
        Q = a + v[:, None] * e0 + w[:, None] * e1
        d2 = np.where(inside, np.minimum(d2, ((P - Q) ** 2).sum(axis=1)), d2)
    return d2


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def unit(v):
    return v / np.linalg.norm(v)


def max_edge(a, b, c):
    return max(np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c))


# ----------------------------------------------------------------------------- result checks
def check_on_segment(s, p, a0, a1, tol=1e-12):
    assert 0.0 <= s <= 1.0
    np.testing.assert_allclose(p, (1.0 - s) * a0 + s * a1, rtol=0, atol=tol)


def bary_tol(q, a, b, c):
    """Round-off bound for ``q = u·a + v·b + w·c``: barycentrics of a thin triangle are
    ill-conditioned (error ~ eps·R·L/h for height h), while q itself is the accurate projection."""
    n = np.cross(b - a, c - a)
    L = max_edge(a, b, c)
    if n @ n <= 1e-24 * L ** 4:           # degenerate: the point comes from an edge, exactly
        return 1e-12
    R = max(np.abs(q).max(), np.abs(a).max(), L)
    return 1e-12 + 4e-16 * R * L ** 2 / math.sqrt(n @ n)


def check_on_triangle(u, v, w, q, a, b, c, tol=None):
    assert min(u, v, w) >= -1e-12
    assert abs(u + v + w - 1.0) <= 1e-12
    tol = bary_tol(q, a, b, c) if tol is None else tol
    np.testing.assert_allclose(q, u * a + v * b + w * c, rtol=0, atol=tol)


def check_reproduces(p, q, d2):
    assert d2 >= 0.0
    assert abs(((q - p) ** 2).sum() - d2) <= 1e-14 * max(1.0, d2)


def check_kkt(p, q, verts1, verts2, tol=1e-9):
    """First-order optimality of (p, q) for min |q − p|² over conv(verts1) × conv(verts2).

    With r = q − p: r·(x − p) ≤ 0 for every vertex x of primitive 1 and r·(y − q) ≥ 0 for every
    vertex y of primitive 2. For these convex problems this proves (p, q) is a closest pair.
    ``tol=None``: the looser bound that a near-tie allows. The kernels keep an earlier candidate
    whose d2 is within their documented round-off margin δ = 1e-14·d·S + 1e-28·S² of the best (S²
    ≤ the primitives' largest squared edges plus their largest squared vertex norms, twice), so the
    returned d2 may exceed the minimum by δ. Moving p towards a vertex x lowers d² at the rate
    2 r·(x − p) with curvature |x − p|², by (r·(x − p))²/|x − p|² at best: the residual can reach
    |x − p|·√δ (a point 5e-5 from a 2.2 m edge it nearly lies on: 2.5e-9), and, for a nearly
    degenerate primitive, ~ 1e-6·d·√(d·S) (e.g. 6e-8 for a point against a 6e-8-thin triangle).
    """
    r = q - p
    d = np.linalg.norm(r)
    if tol is None:
        S = 1.0 + max(np.abs(x).max() for x in list(verts1) + list(verts2))

        def edge2(vs):
            return max((np.sum((a - b) ** 2) for a in vs for b in vs), default=0.0)

        scale2 = edge2(verts1) + edge2(verts2) + 2.0 * max(np.sum(x ** 2) for x in list(verts1) + list(verts2))
        delta = 1e-14 * math.sqrt(d * d * scale2) + 1e-28 * scale2

        def bound(x, at):
            return 1e-9 + max(1e-6 * d * math.sqrt(d * S), np.linalg.norm(x - at) * math.sqrt(delta))
    else:
        def bound(x, at):
            return tol
    for x in verts1:
        assert r @ (x - p) <= bound(x, p), ("primitive 1", r @ (x - p))
    for y in verts2:
        assert r @ (y - q) >= -bound(y, q), ("primitive 2", r @ (y - q))


def check_bounds(d, upper_bounds, lower_bounds):
    """d ≤ every sampled distance (+slack); d ≥ every (sampled minimum − resolution) (−slack)."""
    for ub in upper_bounds:
        assert d <= ub + SLACK, (d, ub)
    for lb in lower_bounds:
        assert d >= lb - SLACK, (d, lb)


# ----------------------------------------------------------------------------- case generators
def segment_pair(rng, kind):
    a0, a1 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    b0, b1 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    d = a1 - a0
    if kind == "near_parallel":
        b0 = a0 + rng.uniform(-0.5, 0.5, 3)
        b1 = b0 + rng.choice([-1, 1]) * rng.uniform(0.3, 1.5) * d \
            + 10.0 ** rng.uniform(-9, -3) * rng.normal(size=3)
    elif kind == "parallel":
        b0 = a0 + rng.uniform(-0.7, 0.7, 3)
        b1 = b0 + rng.choice([-1, 1]) * rng.uniform(0.2, 2.0) * d
    elif kind == "collinear":
        b0, b1 = a0 + rng.uniform(-1.5, 2.5) * d, a0 + rng.uniform(-1.5, 2.5) * d
    elif kind == "touching":
        b0 = a0 + rng.uniform(0, 1) * d
    elif kind == "crossing":
        x = a0 + rng.uniform(0, 1) * d
        m = rng.normal(size=3)
        b0, b1 = x - rng.uniform(0.1, 1) * m, x + rng.uniform(0.1, 1) * m
    elif kind == "degenerate_a":
        a1 = a0.copy()
    elif kind == "degenerate_b":
        b1 = b0.copy()
    elif kind == "degenerate_both":
        a1, b1 = a0.copy(), b0.copy()
        if rng.uniform() < 0.3:
            b0 = b1 = a0.copy()
    return a0, a1, b0, b1


SEG_KINDS = ["random", "near_parallel", "parallel", "collinear", "touching", "crossing",
             "degenerate_a", "degenerate_b", "degenerate_both"]


def triangle(rng, kind):
    a, b, c = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    if kind == "collinear":
        c = a + rng.uniform(-1.5, 2.5) * (b - a)
    elif kind == "coincident":
        b = a.copy()
    elif kind == "point":
        b, c = a.copy(), a.copy()
    elif kind == "sliver":
        c = a + rng.uniform(0.1, 0.9) * (b - a) + 1e-7 * unit(rng.normal(size=3))
    elif kind == "obtuse":
        c = 0.5 * (a + b) + 0.05 * unit(np.cross(b - a, rng.normal(size=3)))
    return a, b, c


TRI_KINDS = ["random", "random", "random", "obtuse", "sliver", "collinear", "coincident", "point"]


def tri_normal(a, b, c):
    return unit(np.cross(b - a, c - a))


def inside_point(rng, a, b, c):
    u, v, w = rng.dirichlet([1, 1, 1])
    return u * a + v * b + w * c


# ----------------------------------------------------------------------------- point–segment
def test_point_segment_against_sampling():
    rng = np.random.default_rng(1)
    for i in range(N_CASES):
        a, b = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        p = rng.uniform(-1.5, 1.5, 3)
        kind = i % 5
        if kind == 1:
            b = a.copy()                                  # zero-length segment
        elif kind == 2:
            p = a + rng.uniform(-1, 2) * (b - a)          # on the line (inside or beyond)
        elif kind == 3:
            p = a + rng.uniform(0, 1) * (b - a)           # on the segment
        t, qx, qy, qz, d2 = closest_point_segment(p, a, b)
        q = F([qx, qy, qz])
        check_on_segment(t, q, a, b)
        check_reproduces(p, q, d2)
        if kind == 1:
            assert t == 0.0 and np.array_equal(q, a)
        sampled = math.sqrt(((seg_samples(a, b) - p) ** 2).sum(axis=1).min())
        res = np.linalg.norm(b - a) / (2 * (N_SEG - 1))
        check_bounds(math.sqrt(d2), [sampled], [sampled - res])
        check_kkt(q, p, [a, b], [p])


def test_point_segment_endpoints_exact():
    a, b = F([0.1, 0.2, 0.3]), F([0.7, -0.3, 0.9])
    t, *q, d2 = closest_point_segment(b + (b - a), a, b)
    assert t == 1.0 and np.array_equal(q, b)
    t, *q, d2 = closest_point_segment(a - (b - a), a, b)
    assert t == 0.0 and np.array_equal(q, a)


# ----------------------------------------------------------------------------- segment–segment
def test_segment_segment_against_sampling():
    rng = np.random.default_rng(2)
    for i in range(N_CASES):
        kind = SEG_KINDS[i % len(SEG_KINDS)]
        a0, a1, b0, b1 = segment_pair(rng, kind)
        s, t, px, py, pz, qx, qy, qz, d2 = closest_segment_segment(a0, a1, b0, b1)
        p, q = F([px, py, pz]), F([qx, qy, qz])
        check_on_segment(s, p, a0, a1)
        check_on_segment(t, q, b0, b1)
        check_reproduces(p, q, d2)
        check_kkt(p, q, [a0, a1], [b0, b1])
        if kind == "degenerate_a":
            assert s == 0.0
        if kind == "degenerate_b":
            assert t == 0.0
        if kind == "degenerate_both":
            assert s == 0.0 and t == 0.0
        if kind in ("touching", "crossing") or (kind == "collinear" and
                                                 _intervals_overlap(a0, a1, b0, b1)):
            assert d2 <= 1e-28
        m1 = math.sqrt(ref_point_segment_d2(seg_samples(a0, a1), b0, b1).min())
        m2 = math.sqrt(ref_point_segment_d2(seg_samples(b0, b1), a0, a1).min())
        r1 = np.linalg.norm(a1 - a0) / (2 * (N_SEG - 1))
        r2 = np.linalg.norm(b1 - b0) / (2 * (N_SEG - 1))
        check_bounds(math.sqrt(d2), [m1, m2], [m1 - r1, m2 - r2])
        # swapping the segments gives the same distance and the same pair (reversed)
        s2, t2, *rest = closest_segment_segment(b0, b1, a0, a1)
        assert abs(rest[-1] - d2) <= 1e-13
        if kind not in ("parallel", "collinear"):   # unique closest pair
            np.testing.assert_allclose(rest[:3], q, atol=1e-6)
            np.testing.assert_allclose(rest[3:6], p, atol=1e-6)


def _intervals_overlap(a0, a1, b0, b1):
    d = a1 - a0
    sb = sorted([(b0 - a0) @ d / (d @ d), (b1 - a0) @ d / (d @ d)])
    return sb[1] >= 0.0 and sb[0] <= 1.0


def _expected_parallel(x, length):
    """s on [0, 1] of the midpoint rule for B = [x, x + length] (in A's parameter) against A = [0, 1]."""
    lo, hi = max(0.0, x), min(1.0, x + length)
    if lo <= hi:
        return 0.5 * (lo + hi)
    return 0.0 if x + length < 0.0 else 1.0


@pytest.mark.parametrize("length,reverse,offset", [(0.4, False, (0.3, 0.1)), (1.7, True, (0.3, 0.1)),
                                                   (0.6, True, (0.0, 0.0))])
def test_parallel_segments_slide_continuously(length, reverse, offset):
    rng = np.random.default_rng(3)
    R, o = rotation(rng), rng.uniform(-1, 1, 3)
    frame = lambda x, y, z: o + R @ F([x, y, z])
    a0, a1 = frame(0, 0, 0), frame(1, 0, 0)
    step = 0.005
    prev = None
    h2 = offset[0] ** 2 + offset[1] ** 2
    for x in np.arange(-1.0 - length, 2.0, step):
        b0, b1 = frame(x, *offset), frame(x + length, *offset)
        if reverse:
            b0, b1 = b1, b0
        s, t, px, py, pz, qx, qy, qz, d2 = closest_segment_segment(a0, a1, b0, b1)
        p, q = F([px, py, pz]), F([qx, qy, qz])
        s_exp = _expected_parallel(x, length)
        assert abs(s - s_exp) <= 1e-9, (x, s, s_exp)
        gap = max(0.0, -(x + length), x - 1.0)
        assert abs(d2 - (h2 + gap ** 2)) <= 1e-12
        check_kkt(p, q, [a0, a1], [b0, b1])
        if prev is not None:                       # no jumps: points move at most one step
            assert np.linalg.norm(p - prev[0]) <= step * (1 + 1e-6)
            assert np.linalg.norm(q - prev[1]) <= step * (1 + 1e-6)
        prev = (p, q)


def test_parallel_segments_midpoint_examples():
    a0, a1 = F([0, 0, 0]), F([1, 0, 0])
    s, t, *pq, d2 = closest_segment_segment(a0, a1, F([0.5, 1, 0]), F([2, 1, 0]))
    assert s == pytest.approx(0.75) and t == pytest.approx(0.25 / 1.5) and d2 == pytest.approx(1.0)
    # B inside A's range: midpoint of B; collinear identical segments: midpoints, d2 = 0
    s, t, *pq, d2 = closest_segment_segment(a0, a1, F([0.2, 0, 2]), F([0.4, 0, 2]))
    assert s == pytest.approx(0.3) and t == pytest.approx(0.5) and d2 == pytest.approx(4.0)
    s, t, *pq, d2 = closest_segment_segment(a0, a1, a1, a0)
    assert s == 0.5 and t == 0.5 and d2 == 0.0
    # disjoint collinear: the facing endpoints
    s, t, *pq, d2 = closest_segment_segment(a0, a1, F([3, 0, 0]), F([1.5, 0, 0]))
    assert s == 1.0 and t == 1.0 and d2 == pytest.approx(0.25)


# ----------------------------------------------------------------------------- point–triangle
def test_point_triangle_against_sampling():
    rng = np.random.default_rng(4)
    for i in range(N_CASES):
        kind = TRI_KINDS[i % len(TRI_KINDS)]
        a, b, c = triangle(rng, kind)
        p = rng.uniform(-1.5, 1.5, 3)
        if i % 3 == 1 and kind not in ("collinear", "coincident", "point"):
            p = inside_point(rng, a, b, c) + rng.uniform(-1, 1) * tri_normal(a, b, c)
        elif i % 3 == 2 and kind not in ("collinear", "coincident", "point"):
            n = tri_normal(a, b, c)
            p = p - ((p - a) @ n) * n                       # in the triangle's plane
        u, v, w, qx, qy, qz, d2, region = closest_point_triangle(p, a, b, c)
        q = F([qx, qy, qz])
        check_on_triangle(u, v, w, q, a, b, c)
        check_reproduces(p, q, d2)
        check_kkt(q, p, [a, b, c], [p], tol=None if kind == "sliver" else 1e-9)
        assert np.isfinite([u, v, w, d2]).all() and 0 <= region <= 6
        if kind in ("collinear", "coincident", "point"):
            assert region != 0
        sampled = math.sqrt(((tri_samples(a, b, c) - p) ** 2).sum(axis=1).min())
        check_bounds(math.sqrt(d2), [sampled], [sampled - max_edge(a, b, c) / N_TRI])
        # the NumPy reference used below for segments and triangles agrees with the kernel
        ref = math.sqrt(ref_point_triangle_d2(p[None], a, b, c)[0])
        tol = 2e-7 if kind == "sliver" else 1e-12
        assert ref == pytest.approx(math.sqrt(d2), abs=tol)


def _ericson_region(p, a, b, c, margin=1e-9):
    """Ericson's Voronoi-region classification (§5.1.5); None when p is within margin of a boundary."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    if min(abs(x) for x in (d1, d2, d3, d4, d5, d6, va, vb, vc, d4 - d3, d5 - d6, d3 - d4,
                            d6 - d5)) < margin:
        return None
    if d1 <= 0 and d2 <= 0:
        return 1
    if d3 >= 0 and d4 <= d3:
        return 2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return 4
    if d6 >= 0 and d5 <= d6:
        return 3
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return 6
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        return 5
    return 0


def _region_features(region, u, v, w):
    """The barycentric pattern each region code implies."""
    if region == 0:
        return u > 0 and v > 0 and w > 0
    if region in (1, 2, 3):
        return (u, v, w)[region - 1] == 1.0 and sorted((u, v, w))[:2] == [0.0, 0.0]
    zero = {4: w, 5: u, 6: v}[region]
    others = {4: (u, v), 5: (v, w), 6: (w, u)}[region]
    return zero == 0.0 and min(others) > 0


def test_point_triangle_regions_hand_placed():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    cases = {0: [0.2, 0.2, 0.5], 1: [-0.5, -0.5, 0.3], 2: [2.0, -0.5, 0.1], 3: [-0.3, 2.0, -1.0],
             4: [0.5, -1.0, 0.2], 5: [1.0, 1.0, 0.3], 6: [-1.0, 0.5, 0.0]}
    for region, p in cases.items():
        *_, r = closest_point_triangle(F(p), a, b, c)
        assert r == region, (p, r, region)


def test_point_triangle_regions_every_region_random_triangles():
    rng = np.random.default_rng(5)
    for _ in range(50):
        a, b, c = triangle(rng, "obtuse" if rng.uniform() < 0.3 else "random")
        n = tri_normal(a, b, c)
        h = rng.uniform(-1, 1)
        k = rng.uniform(0.05, 1.0)
        pts = {0: inside_point(rng, a, b, c)}
        for reg, (x, y, z) in zip((1, 2, 3), ((a, b, c), (b, c, a), (c, a, b))):
            pts[reg] = x - k * (unit(y - x) + unit(z - x))   # inside the vertex's normal cone
        for reg, (x, y, z) in zip((4, 5, 6), ((a, b, c), (b, c, a), (c, a, b))):
            e = unit(y - x)
            out = unit(np.cross(e, n))
            if out @ (z - x) > 0:
                out = -out
            pts[reg] = x + rng.uniform(0.2, 0.8) * (y - x) + k * out
        for reg, p in pts.items():
            u, v, w, qx, qy, qz, d2, r = closest_point_triangle(p + h * n, a, b, c)
            assert r == reg
            assert _region_features(r, u, v, w)
            assert d2 == pytest.approx(h * h + ((F([qx, qy, qz]) - p) ** 2).sum(), abs=1e-12)


def test_point_triangle_regions_match_ericson():
    rng = np.random.default_rng(6)
    seen = set()
    for i in range(2000):
        a, b, c = triangle(rng, "obtuse" if i % 4 == 0 else "random")
        p = rng.uniform(-2, 2, 3)
        u, v, w, *_, r = closest_point_triangle(p, a, b, c)
        ref = _ericson_region(p, a, b, c)
        if ref is None:
            continue
        assert r == ref
        assert _region_features(r, u, v, w)
        seen.add(r)
    assert seen == set(range(7))


def test_point_triangle_on_edge_and_vertex():
    a, b, c = F([0, 0, 0]), F([2, 0, 0]), F([0, 2, 0])
    for p, region, bary in [((1, 0, 0), 4, (0.5, 0.5, 0)), ((1, 1, 0), 5, (0, 0.5, 0.5)),
                            ((0, 1, 0), 6, (0.5, 0, 0.5)), ((0, 0, 0), 1, (1, 0, 0)),
                            ((2, 0, 0), 2, (0, 1, 0)), ((0, 2, 0), 3, (0, 0, 1)),
                            ((1, 0, 0.5), 4, (0.5, 0.5, 0)), ((0.5, 0.5, 0), 0, (0.5, 0.25, 0.25))]:
        u, v, w, qx, qy, qz, d2, r = closest_point_triangle(F(p), a, b, c)
        assert r == region
        np.testing.assert_allclose((u, v, w), bary, atol=1e-15)
        assert d2 == pytest.approx(p[2] ** 2, abs=1e-30)


def test_point_triangle_degenerate_never_nan():
    p = F([0.3, 0.4, 0.5])
    for a, b, c in [(F([0, 0, 0]),) * 3, (F([0, 0, 0]), F([0, 0, 0]), F([1, 0, 0])),
                    (F([0, 0, 0]), F([1, 0, 0]), F([2, 0, 0])),
                    (F([0, 0, 0]), F([1, 1, 1]), F([1, 1, 1]) * (1 + 1e-15))]:
        res = closest_point_triangle(p, a, b, c)
        assert np.isfinite(res[:7]).all()
        u, v, w, qx, qy, qz, d2, r = res
        check_on_triangle(u, v, w, F([qx, qy, qz]), a, b, c)
        sampled = ((tri_samples(a, b, c) - p) ** 2).sum(axis=1).min()
        assert d2 <= sampled + 1e-12


# ----------------------------------------------------------------------------- segment–triangle
SEG_TRI_KINDS = ["random", "parallel_above", "near_parallel", "in_plane", "crossing", "touching",
                 "edge_parallel", "degenerate_segment", "collinear_triangle", "coincident_triangle"]


def segment_triangle(rng, kind):
    tri_kind = {"collinear_triangle": "collinear", "coincident_triangle": "coincident"}.get(kind,
                                                                                           "random")
    a, b, c = triangle(rng, tri_kind)
    a0, a1 = rng.uniform(-1.2, 1.2, 3), rng.uniform(-1.2, 1.2, 3)
    if tri_kind == "random":
        n = tri_normal(a, b, c)
        inplane = unit(np.cross(n, rng.normal(size=3)))
        x = inside_point(rng, a, b, c)
        if kind in ("parallel_above", "in_plane", "near_parallel"):
            h = 0.0 if kind == "in_plane" else rng.uniform(-0.5, 0.5)
            a0 = x + h * n - rng.uniform(0, 1) * inplane        # passes over the point x
            a1 = x + h * n + rng.uniform(0, 1) * inplane
            if kind == "near_parallel":
                a1 = a1 + 10.0 ** rng.uniform(-9, -4) * n
        elif kind == "crossing":
            m = rng.normal(size=3)
            m = m if abs(unit(m) @ n) > 0.1 else m + n
            a0, a1 = x + rng.uniform(0.05, 1) * m, x - rng.uniform(0.05, 1) * m
        elif kind == "touching":
            a0 = x
        elif kind == "edge_parallel":
            e = b - a
            a0 = a + rng.uniform(-0.5, 1.0) * e + rng.uniform(-0.5, 0.5, 3)
            a1 = a0 + rng.choice([-1, 1]) * rng.uniform(0.2, 1.5) * e
        elif kind == "degenerate_segment":
            a1 = a0.copy()
    return a0, a1, a, b, c


def test_segment_triangle_against_sampling():
    rng = np.random.default_rng(7)
    for i in range(N_CASES):
        kind = SEG_TRI_KINDS[i % len(SEG_TRI_KINDS)]
        a0, a1, a, b, c = segment_triangle(rng, kind)
        s, u, v, w, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(a0, a1, a, b, c)
        p, q = F([px, py, pz]), F([qx, qy, qz])
        check_on_segment(s, p, a0, a1)
        check_on_triangle(u, v, w, q, a, b, c)
        check_reproduces(p, q, d2)
        check_kkt(p, q, [a0, a1], [a, b, c])
        if kind in ("in_plane", "crossing", "touching"):
            assert d2 <= 1e-28
        if kind == "degenerate_segment":
            assert s == 0.0
        m1 = math.sqrt(ref_point_triangle_d2(seg_samples(a0, a1), a, b, c).min())
        m2 = math.sqrt(ref_point_segment_d2(tri_samples(a, b, c), a0, a1).min())
        r1 = np.linalg.norm(a1 - a0) / (2 * (N_SEG - 1))
        r2 = max_edge(a, b, c) / N_TRI
        check_bounds(math.sqrt(d2), [m1, m2], [m1 - r1, m2 - r2])


def test_segment_triangle_crossing_point():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    s, u, v, w, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(F([0.2, 0.3, 1.0]),
                                                                     F([0.2, 0.3, -3.0]), a, b, c)
    assert d2 == 0.0 and s == pytest.approx(0.25)
    np.testing.assert_allclose([px, py, pz], [0.2, 0.3, 0.0], atol=1e-15)
    np.testing.assert_allclose([qx, qy, qz], [px, py, pz], atol=0)
    np.testing.assert_allclose([u, v, w], [0.5, 0.2, 0.3], atol=1e-15)


def test_segment_in_triangle_plane():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    # inside: the whole segment is over the triangle → its midpoint
    s, u, v, w, *pq, d2 = closest_segment_triangle(F([0.1, 0.1, 0]), F([0.3, 0.2, 0]), a, b, c)
    assert d2 == 0.0 and s == pytest.approx(0.5)
    np.testing.assert_allclose(pq[:3], [0.2, 0.15, 0], atol=1e-15)
    # across edge ca: the part inside is s ∈ [0.5, 1] → s = 0.75
    s, u, v, w, *pq, d2 = closest_segment_triangle(F([-0.5, 0.2, 0]), F([0.5, 0.2, 0]), a, b, c)
    assert d2 == 0.0 and s == pytest.approx(0.75)
    np.testing.assert_allclose(pq[:3], [0.25, 0.2, 0], atol=1e-15)
    # in the plane, outside, parallel to edge ca: midpoint of the overlap with the edge
    s, u, v, w, *pq, d2 = closest_segment_triangle(F([-0.5, -0.5, 0]), F([-0.5, 0.5, 0]), a, b, c)
    assert d2 == pytest.approx(0.25) and s == pytest.approx(0.75)
    np.testing.assert_allclose(pq, [-0.5, 0.25, 0, 0, 0.25, 0], atol=1e-15)
    # lying on edge ab
    s, u, v, w, *pq, d2 = closest_segment_triangle(F([0.2, 0, 0]), F([0.6, 0, 0]), a, b, c)
    assert d2 == 0.0 and s == pytest.approx(0.5) and w == pytest.approx(0.0, abs=1e-15)


def test_segment_parallel_above_triangle_midpoint():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    # over the triangle for x ∈ [0, 0.7] of the segment x ∈ [-0.5, 1.5] at y = 0.3, z = 0.2
    s, u, v, w, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(
        F([-0.5, 0.3, 0.2]), F([1.5, 0.3, 0.2]), a, b, c)
    assert d2 == pytest.approx(0.04, abs=1e-15)
    assert px == pytest.approx(0.35) and s == pytest.approx(0.85 / 2)
    np.testing.assert_allclose([qx, qy, qz], [0.35, 0.3, 0.0], atol=1e-15)
    # sliding the segment: the contact point moves continuously
    prev = None
    for x in np.arange(-2.5, 1.0, 0.01):
        *_, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(
            F([x, 0.3, 0.2]), F([x + 2, 0.3, 0.2]), a, b, c)
        if prev is not None:
            assert abs(px - prev) <= 0.01 * (1 + 1e-9)
        prev = px


# ----------------------------------------------------------------------------- triangle–triangle
TRI_TRI_KINDS = ["random", "intersecting", "shared_edge", "shared_vertex", "parallel_planes",
                 "coplanar", "touching", "degenerate_1", "degenerate_2", "near_parallel_edges"]


def triangle_pair(rng, kind):
    a, b, c = triangle(rng, "collinear" if kind == "degenerate_1" else "random")
    d, e, f = triangle(rng, "coincident" if kind == "degenerate_2" else "random")
    n = tri_normal(a, b, c) if kind != "degenerate_1" else None
    if kind == "intersecting":
        x = inside_point(rng, a, b, c)
        m = rng.normal(size=3)
        m = m if abs(unit(m) @ n) > 0.1 else m + n
        d, e = x + rng.uniform(0.05, 1) * m, x - rng.uniform(0.05, 1) * m
    elif kind == "shared_edge":
        d, e = b.copy(), a.copy()
    elif kind == "shared_vertex":
        d = c.copy()
    elif kind in ("parallel_planes", "coplanar"):
        h = 0.0 if kind == "coplanar" else rng.uniform(-0.5, 0.5)
        x = inside_point(rng, a, b, c)
        t1 = unit(np.cross(n, rng.normal(size=3)))
        t2 = np.cross(n, t1)
        d, e, f = (x + h * n + rng.uniform(-0.8, 0.8) * t1 + rng.uniform(-0.8, 0.8) * t2
                   for _ in range(3))
    elif kind == "touching":
        d = inside_point(rng, a, b, c)
        side = np.sign(rng.uniform(-1, 1))
        e = e + (side * abs((e - d) @ n) - (e - d) @ n + side * 0.1) * n
        f = f + (side * abs((f - d) @ n) - (f - d) @ n + side * 0.1) * n
    elif kind == "near_parallel_edges":
        d = a + rng.uniform(-0.3, 0.3, 3)
        e = d + rng.uniform(0.5, 1.5) * (b - a) + 10.0 ** rng.uniform(-9, -4) * rng.normal(size=3)
    return a, b, c, d, e, f


def test_triangle_triangle_against_sampling():
    rng = np.random.default_rng(8)
    for i in range(N_CASES):
        kind = TRI_TRI_KINDS[i % len(TRI_TRI_KINDS)]
        a, b, c, d, e, f = triangle_pair(rng, kind)
        u1, v1, w1, u2, v2, w2, px, py, pz, qx, qy, qz, d2 = closest_triangle_triangle(a, b, c,
                                                                                      d, e, f)
        p, q = F([px, py, pz]), F([qx, qy, qz])
        check_on_triangle(u1, v1, w1, p, a, b, c)
        check_on_triangle(u2, v2, w2, q, d, e, f)
        check_reproduces(p, q, d2)
        check_kkt(p, q, [a, b, c], [d, e, f])
        if kind in ("intersecting", "shared_edge", "shared_vertex", "touching"):
            assert d2 <= 1e-28
        m1 = math.sqrt(ref_point_triangle_d2(tri_samples(a, b, c), d, e, f).min())
        m2 = math.sqrt(ref_point_triangle_d2(tri_samples(d, e, f), a, b, c).min())
        r1, r2 = max_edge(a, b, c) / N_TRI, max_edge(d, e, f) / N_TRI
        check_bounds(math.sqrt(d2), [m1, m2], [m1 - r1, m2 - r2])
        # swapping the triangles gives the same distance
        assert abs(closest_triangle_triangle(d, e, f, a, b, c)[-1] - d2) <= 1e-13


def test_triangles_sharing_an_edge_and_piercing():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    # hinge: shares edge ab, folded up
    res = closest_triangle_triangle(a, b, c, b, a, F([0.3, -0.5, 0.8]))
    assert res[-1] == 0.0
    # piercing: def passes through abc's interior, no vertex of either lies on the other
    d, e, f = F([0.2, 0.2, -1.0]), F([0.3, 0.25, 1.0]), F([0.9, 0.9, 0.5])
    u1, v1, w1, u2, v2, w2, px, py, pz, qx, qy, qz, d2 = closest_triangle_triangle(a, b, c, d, e, f)
    assert d2 == 0.0
    check_on_triangle(u1, v1, w1, F([px, py, pz]), a, b, c, tol=1e-15)
    check_on_triangle(u2, v2, w2, F([qx, qy, qz]), d, e, f, tol=1e-15)
    assert pz == pytest.approx(0.0, abs=1e-15)
    # abc pierces def the other way round (an edge of abc through def's interior)
    D, E, G = F([0.3, -1, -1]), F([0.3, 2, -1]), F([0.3, 0.3, 2])
    res = closest_triangle_triangle(a, b, c, D, E, G)
    assert res[-1] == 0.0 and res[6] == pytest.approx(0.3)
    # coplanar overlapping and coplanar disjoint
    assert closest_triangle_triangle(a, b, c, F([0.2, 0.2, 0]), F([2, 0.2, 0]),
                                     F([0.2, 2, 0]))[-1] <= 1e-30
    assert closest_triangle_triangle(a, b, c, F([1, 1, 0]), F([2, 1, 0]),
                                     F([1, 2, 0]))[-1] == pytest.approx(0.5)


def test_triangle_triangle_parallel_faces_distance():
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    d2 = closest_triangle_triangle(a, b, c, F([0.1, 0.1, 0.3]), F([0.5, 0.1, 0.3]),
                                   F([0.1, 0.5, 0.3]))[-1]
    assert d2 == pytest.approx(0.09, abs=1e-15)


# ----------------------------------------------------------------------------- swept spheres
def test_swept_sphere_contact_geometry():
    ov, nx, ny, nz, cx, cy, cz = swept_sphere_contact(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.6, 0.5)
    assert ov == pytest.approx(0.1) and (nx, ny, nz) == (1.0, 0.0, 0.0)
    assert (cx, cy, cz) == pytest.approx((0.55, 0.0, 0.0))           # between 0.5 and 0.6
    ov, nx, ny, nz, cx, cy, cz = swept_sphere_contact(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.2, 0.2)
    assert ov == pytest.approx(-0.6) and cx == pytest.approx(0.5)    # gap: negative overlap
    # core primitives touching: no normal, the caller decides
    ov, nx, ny, nz, cx, cy, cz = swept_sphere_contact(0.3, 0.2, 0.1, 0.3, 0.2, 0.1, 0.2, 0.1)
    assert ov == pytest.approx(0.3) and (nx, ny, nz) == (0.0, 0.0, 0.0)
    assert (cx, cy, cz) == (0.3, 0.2, 0.1)
    rng = np.random.default_rng(9)
    for _ in range(100):
        p, q = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        r1, r2 = rng.uniform(0, 1, 2)
        ov, *n, cx, cy, cz = swept_sphere_contact(*p, *q, r1, r2)
        n, cp = F(n), F([cx, cy, cz])
        dist = np.linalg.norm(q - p)
        assert ov == pytest.approx(r1 + r2 - dist, abs=1e-15)
        np.testing.assert_allclose(n, (q - p) / dist, atol=1e-15)
        s1, s2 = p + r1 * n, q - r2 * n                          # the two surface points
        np.testing.assert_allclose(cp, 0.5 * (s1 + s2), atol=1e-15)
        assert np.linalg.norm(s1 - s2) == pytest.approx(abs(ov), abs=1e-14)
        ov2, *n2, cx2, cy2, cz2 = swept_sphere_contact(*q, *p, r2, r1)   # roles swapped
        assert ov2 == pytest.approx(ov, abs=1e-15)
        np.testing.assert_allclose(n2, -n, atol=1e-15)
        np.testing.assert_allclose([cx2, cy2, cz2], cp, atol=1e-15)


def test_swept_sphere_contact_from_kernels():
    """Capsule over a rounded triangle: overlap and normal from the closest points."""
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    *_, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(F([0.2, 0.2, 0.15]),
                                                              F([0.4, 0.3, 0.15]), a, b, c)
    ov, nx, ny, nz, cx, cy, cz = swept_sphere_contact(qx, qy, qz, px, py, pz, 0.1, 0.1)
    assert ov == pytest.approx(0.05) and (nx, ny, nz) == pytest.approx((0, 0, 1))
    assert cz == pytest.approx(0.075)


# ----------------------------------------------------------------------------- properties
coord = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
grid = st.integers(-2, 2).map(float)          # small integer lattice: exact ties, touching, coplanar
points = lambda n, elem: st.lists(st.tuples(elem, elem, elem), min_size=n, max_size=n)
PROP = settings(max_examples=300, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])


@PROP
@given(st.one_of(points(4, coord), points(4, grid)))
def test_property_segment_segment_optimal(pts):
    a0, a1, b0, b1 = (F(x) for x in pts)
    s, t, px, py, pz, qx, qy, qz, d2 = closest_segment_segment(a0, a1, b0, b1)
    p, q = F([px, py, pz]), F([qx, qy, qz])
    check_on_segment(s, p, a0, a1)
    check_on_segment(t, q, b0, b1)
    check_reproduces(p, q, d2)
    check_kkt(p, q, [a0, a1], [b0, b1], tol=None)
    for args in ((b0, b1, a0, a1), (a1, a0, b1, b0)):         # swapped / reversed: same distance
        assert abs(closest_segment_segment(*args)[-1] - d2) <= 1e-12


@PROP
@given(st.one_of(points(5, coord), points(5, grid)))
def test_property_segment_triangle_optimal(pts):
    a0, a1, a, b, c = (F(x) for x in pts)
    s, u, v, w, px, py, pz, qx, qy, qz, d2 = closest_segment_triangle(a0, a1, a, b, c)
    p, q = F([px, py, pz]), F([qx, qy, qz])
    check_on_segment(s, p, a0, a1)
    check_on_triangle(u, v, w, q, a, b, c)
    check_reproduces(p, q, d2)
    check_kkt(p, q, [a0, a1], [a, b, c], tol=None)
    assert abs(closest_segment_triangle(a1, a0, b, c, a)[-1] - d2) <= 1e-12


@PROP
@given(st.one_of(points(6, coord), points(6, grid)))
@example([(0.0, 1.0, 0.0)] * 3 + [(0.0, 2.0 ** -24, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)])
@example([(0.0, 0.0, 1.0), (0.0, 0.0, 5e-05), (1.0, 2.0, 0.0)] + [(0.0, 0.0, 0.0)] * 3)  # a near tie once missed
@example([(0.0, 0.0, 0.0)] * 3 + [(0.0, 0.0, 1.0), (0.0, 0.0, 5e-05), (1.0, 2.0, 0.0)])
def test_property_triangle_triangle_optimal(pts):
    a, b, c, d, e, f = (F(x) for x in pts)
    u1, v1, w1, u2, v2, w2, px, py, pz, qx, qy, qz, d2 = closest_triangle_triangle(a, b, c, d, e, f)
    p, q = F([px, py, pz]), F([qx, qy, qz])
    check_on_triangle(u1, v1, w1, p, a, b, c)
    check_on_triangle(u2, v2, w2, q, d, e, f)
    check_reproduces(p, q, d2)
    check_kkt(p, q, [a, b, c], [d, e, f], tol=None)
    assert abs(closest_triangle_triangle(e, f, d, b, a, c)[-1] - d2) <= 1e-12


def test_parallel_edge_ties_prefer_midpoint_under_rigid_motion():
    """Exact ties blurred by rounding: a segment (or triangle edge) parallel to a triangle edge.

    The segment lies beside edge ca, parallel to it, so its endpoint a1, the vertex a and the whole
    overlap are all closest; the kernels must return the overlap-midpoint pair however the
    configuration is rotated and translated.
    """
    rng = np.random.default_rng(10)
    a, b, c = F([0, 0, 0]), F([1, 0, 0]), F([0, 1, 0])
    a0, a1 = F([-0.5, -0.5, 0.2]), F([-0.5, 0.5, 0.2])             # overlap with ca: y ∈ [0, 0.5]
    d, e, f = a0, a1, F([-1.0, 0.2, 0.5])
    for _ in range(200):
        R, o = rotation(rng), rng.uniform(-3, 3, 3)
        T = lambda x: o + R @ x
        s, u, v, w, *pq, d2 = closest_segment_triangle(T(a0), T(a1), T(a), T(b), T(c))
        assert s == pytest.approx(0.75, abs=1e-9) and d2 == pytest.approx(0.29, abs=1e-12)
        np.testing.assert_allclose((u, v, w), (0.75, 0.0, 0.25), atol=1e-9)
        u1, v1, w1, u2, v2, w2, *pq, d2 = closest_triangle_triangle(T(a), T(b), T(c),
                                                                    T(d), T(e), T(f))
        assert d2 == pytest.approx(0.29, abs=1e-12)
        np.testing.assert_allclose(R.T @ (F(pq[:3]) - o), [0, 0.25, 0], atol=1e-9)
        np.testing.assert_allclose(R.T @ (F(pq[3:]) - o), [-0.5, 0.25, 0.2], atol=1e-9)
