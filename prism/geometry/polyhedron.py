"""Convex polyhedra from point clouds: cleaning, hull topology and exact mass properties.

This implements section 2.2 of the seed paper (Eqs. 2–11):

* the hull of the point cloud (qhull through SciPy) gives the vertices and the outward triangles;
* a Delaunay tetrahedralisation of the hull vertices gives tetrahedra with volume ``V_i`` (Eq. 4) and
  centroid ``x_i`` (Eq. 3); the solid's centroid is their volume-weighted mean (Eq. 2);
* Tonon's closed-form second moments of each tetrahedron about its own centroid (Eqs. 7–9) plus the
  parallel-axis terms give the inertia tensor about the solid's centroid (Eqs. 5–6);
* a symmetric eigensolver gives the principal moments and axes (Eqs. 10–11).

Tonon's Eqs. 7–8 are pair sums; with ``p'`` the vertex offsets from the tetrahedron's centroid they are
``m/20 · (Σ_a p'_aj p'_ak + (Σ_a p'_aj)(Σ_a p'_ak))`` for the second moment ``∫ j k dm``; the code uses
that identity (the second term is round-off small and kept so the formula is the paper's exactly).

Co-spherical point sets (all 8 corners of a box lie on one sphere) make the Delaunay triangulation
non-unique and let qhull emit flat "sliver" tetrahedra. Those carry zero volume and are dropped; the
tetrahedra kept are checked to fill the hull to 1e-12 of its volume (computed independently from the
hull triangles), and if they do not, the hull is split instead into a fan of tetrahedra from its vertex
mean, which is exact for any convex polyhedron.

Units are SI throughout: metres, kilograms, kg/m³, kg·m².
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from .rotation import quat_from_matrix

__all__ = ["PointCloudReport", "MassProperties", "clean_point_cloud", "hull_topology", "facet_edges",
           "mass_properties", "principal_frame", "rounded_volume", "MERGE_RTOL"]

#: Points closer than ``MERGE_RTOL`` × (bounding-box diagonal) are merged (the first one is kept).
MERGE_RTOL = 1e-9
#: A point set whose extent across its thinnest direction is below ``FLAT_RTOL`` × its largest extent
#: is rejected as coplanar (or collinear).
FLAT_RTOL = 1e-9
#: Eigenvalues within ``DEGENERATE_RTOL`` × (largest) of each other are treated as repeated.
DEGENERATE_RTOL = 1e-9


@dataclass(frozen=True)
class PointCloudReport:
    """What cleaning did to the input cloud (nothing else is changed silently)."""
    n_input: int
    n_merged: int            #: points dropped as duplicates of an earlier point
    n_not_hull_vertex: int   #: points dropped because they are inside the hull or on a hull face
    merge_tolerance: float   #: absolute distance below which points were merged [m]
    kept_indices: np.ndarray  #: indices into the input of the hull vertices, in vertex order

    def summary(self) -> str:
        return (f"{self.n_input} input points: {self.n_merged} duplicates merged "
                f"(tolerance {self.merge_tolerance:.3g} m), {self.n_not_hull_vertex} interior or "
                f"on-face points dropped, {len(self.kept_indices)} hull vertices kept")


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of a homogeneous convex polyhedron (SI units)."""
    density: float
    mass: float
    volume: float
    centroid: np.ndarray          #: (3,)
    inertia: np.ndarray           #: (3, 3) about the centroid, space frame
    principal_moments: np.ndarray  #: (3,) ascending
    principal_axes: np.ndarray    #: (3, 3) columns = principal axes, right-handed (det = +1)
    quaternion: np.ndarray        #: (4,) (w, x, y, z), rotation principal (body) frame → space
    vertices: np.ndarray          #: (nv, 3) hull vertices
    facets: np.ndarray            #: (nf, 3) outward-wound hull triangles (indices into vertices)
    tetrahedra: np.ndarray        #: (nt, 4) tetrahedra filling the hull (indices into vertices)
    tet_volumes: np.ndarray       #: (nt,) their volumes
    report: PointCloudReport = field(repr=False)


# ------------------------------------------------------------------------------ helpers
def union_find_roots(n: int, pairs) -> np.ndarray:
    """Root (the lowest index) of every element's connected component under the given links."""
    parent = np.arange(n)

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in pairs:
        ra, rb = root(int(a)), root(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([root(i) for i in range(n)], dtype=np.int64)


# ------------------------------------------------------------------------------ input checks
def _check_positive(name: str, value) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def clean_point_cloud(points, merge_rtol: float = MERGE_RTOL):
    """Validate a point cloud and reduce it to its hull vertices.

    Returns ``(vertices, hull, report)`` where ``hull`` is the :class:`scipy.spatial.ConvexHull` of the
    vertices. Raises :class:`ValueError` naming the problem for non-finite coordinates, fewer than four
    points, and coincident, collinear or coplanar sets.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array of coordinates, got shape {pts.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        raise ValueError(f"non-finite (NaN or infinite) coordinates at point indices "
                         f"{bad[:10].tolist()}{' ...' if bad.size > 10 else ''}: {pts[bad[:3]].tolist()}")
    n_input = len(pts)
    if n_input < 4:
        raise ValueError(f"a polyhedron needs at least 4 points, got {n_input}")

    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    if diag == 0.0:
        raise ValueError(f"all {n_input} points coincide at {pts[0].tolist()}")
    tol = merge_rtol * diag
    # merge duplicates: keep the lowest index of each cluster of points closer than tol
    keep = np.ones(n_input, dtype=bool)
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    if len(pairs):
        keep = union_find_roots(n_input, pairs) == np.arange(n_input)
    uniq_idx = np.flatnonzero(keep)
    n_merged = n_input - len(uniq_idx)
    uniq = pts[uniq_idx]
    if len(uniq) < 4:
        raise ValueError(f"only {len(uniq)} distinct points remain after merging duplicates "
                         f"(tolerance {tol:.3g} m); a polyhedron needs at least 4")

    centred = uniq - uniq.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= FLAT_RTOL * sv[0]:
        raise ValueError(f"the points are collinear (singular values {sv.tolist()}); "
                         f"a polyhedron needs a 3-D point set")
    if sv[2] <= FLAT_RTOL * sv[0]:
        raise ValueError(f"the points are coplanar (singular values {sv.tolist()}, thickness ratio "
                         f"{sv[2] / sv[0]:.3g} below {FLAT_RTOL:g}); a polyhedron needs a 3-D point set")
    try:
        hull = ConvexHull(uniq)
    except QhullError as exc:  # pragma: no cover - rank checks above catch the usual causes
        raise ValueError(f"qhull could not build the convex hull: {exc}") from None
    hv = np.sort(hull.vertices)
    vertices = uniq[hv]
    hull = ConvexHull(vertices)
    if len(hull.vertices) != len(vertices):  # pragma: no cover - qhull merged nearly coplanar vertices
        hv2 = np.sort(hull.vertices)
        hv, vertices = hv[hv2], vertices[hv2]
        hull = ConvexHull(vertices)
    report = PointCloudReport(n_input=n_input, n_merged=n_merged,
                              n_not_hull_vertex=len(uniq) - len(vertices), merge_tolerance=tol,
                              kept_indices=uniq_idx[hv])
    return vertices, hull, report


def hull_topology(vertices: np.ndarray, hull: ConvexHull):
    """Outward-wound triangles and unique edges of a hull whose points are all vertices.

    Returns ``(facets (nf, 3), edges (ne, 2))`` as int64 arrays; every edge is ``(i, j)`` with ``i < j``
    and edges are sorted lexicographically.
    """
    tri = np.array(hull.simplices, dtype=np.int64)
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    normals = np.cross(b - a, c - a)
    outward = hull.equations[:, :3]
    flip = np.einsum("ij,ij->i", normals, outward) < 0.0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return tri, facet_edges(tri)


def facet_edges(facets: np.ndarray) -> np.ndarray:
    """Unique edges ``(i, j)``, ``i < j``, of a triangle set, sorted lexicographically."""
    f = np.asarray(facets, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def _hull_volume(vertices, facets):
    a, b, c = vertices[facets[:, 0]], vertices[facets[:, 1]], vertices[facets[:, 2]]
    return float(np.einsum("ij,ij->i", a - vertices[0], np.cross(b - vertices[0], c - vertices[0])).sum() / 6.0)


def _tetrahedra(vertices, facets):
    """Tetrahedra of the hull vertices that fill the hull, with their (positive) volumes."""
    v_hull = _hull_volume(vertices, facets)
    try:
        tets = np.array(Delaunay(vertices, qhull_options="Qbb Qc Qz Q12 Qt").simplices, dtype=np.int64)
    except QhullError:  # pragma: no cover
        tets = np.zeros((0, 4), dtype=np.int64)
    vol = _tet_volumes(vertices, tets)
    ok = vol > 1e-14 * v_hull
    tets, vol = tets[ok], vol[ok]
    if abs(vol.sum() - v_hull) > 1e-12 * v_hull:
        # Delaunay failed to tile (a degenerate configuration): fan from an interior point. The mean
        # of the vertices is interior for a convex hull; add it as an extra point so the fan is exact.
        raise _FanNeeded(v_hull)
    return tets, vol


class _FanNeeded(Exception):
    pass


def _tet_volumes(vertices, tets):
    a, b, c, d = (vertices[tets[:, k]] for k in range(4))
    return np.abs(np.einsum("ij,ij->i", a - d, np.cross(b - d, c - d))) / 6.0


def _second_moments(P, m):
    """Tonon's second moments ∫ (r_j r_k) dm about each tetrahedron's own centroid.

    P: (nt, 4, 3) vertex coordinates, m: (nt,) masses. Returns (centroids (nt, 3), C (nt, 3, 3)).
    """
    xc = P.mean(axis=1)                         # Eq. 3
    Pp = P - xc[:, None, :]                     # Eq. 9
    s = Pp.sum(axis=1)
    C = (np.einsum("tai,taj->tij", Pp, Pp) + np.einsum("ti,tj->tij", s, s)) * (m / 20.0)[:, None, None]
    return xc, C


def _canonical_sign(v):
    """Flip v so that its largest-magnitude component (first one on ties) is positive."""
    a = np.abs(v)
    k = int(np.flatnonzero(a >= a.max() - 1e-12)[0])
    return -v if v[k] < 0 else v


def _perpendicular_world_axis(n):
    """A unit vector ⊥ n: the world axis least aligned with n (lowest index on ties), projected."""
    a = np.abs(n)
    k = int(np.flatnonzero(a <= a.min() + 1e-12)[0])
    e = np.zeros(3)
    e[k] = 1.0
    u = e - np.dot(e, n) * n
    return u / np.linalg.norm(u)


def principal_frame(inertia):
    """Principal moments (ascending) and a deterministic right-handed frame of a symmetric tensor.

    The columns of the returned matrix are the principal axes. Signs are fixed by making the largest
    component of each distinct axis positive. For a repeated pair the unique axis is fixed that way and
    the pair's plane gets the projection of the world axis least aligned with the unique axis; for a
    triple (cube, regular polyhedra) the frame is the world frame.
    """
    I = np.asarray(inertia, dtype=np.float64)
    I = 0.5 * (I + I.T)
    lam, V = np.linalg.eigh(I)
    tol = DEGENERATE_RTOL * max(np.abs(lam).max(), np.finfo(float).tiny)
    eq01, eq12 = lam[1] - lam[0] <= tol, lam[2] - lam[1] <= tol
    if eq01 and eq12:
        A = np.eye(3)
        lam = np.full(3, lam.mean())
    elif eq01:
        a2 = _canonical_sign(V[:, 2])
        a0 = _perpendicular_world_axis(a2)
        A = np.column_stack([a0, np.cross(a2, a0), a2])
    elif eq12:
        a0 = _canonical_sign(V[:, 0])
        a1 = _perpendicular_world_axis(a0)
        A = np.column_stack([a0, a1, np.cross(a0, a1)])
    else:
        a0, a1 = _canonical_sign(V[:, 0]), _canonical_sign(V[:, 1])
        A = np.column_stack([a0, a1, np.cross(a0, a1)])
    return lam, A


def mass_properties(points, density: float, merge_rtol: float = MERGE_RTOL) -> MassProperties:
    """Mass, volume, centroid, inertia and principal frame of the convex hull of ``points``.

    ``density`` in kg/m³. Duplicates (closer than ``merge_rtol`` × bounding-box diagonal) are merged and
    points that are not hull vertices are dropped; ``result.report`` says how many.
    """
    density = _check_positive("density", density)
    vertices, hull, report = clean_point_cloud(points, merge_rtol)
    facets, _ = hull_topology(vertices, hull)
    try:
        tets, vol = _tetrahedra(vertices, facets)
        P = vertices[tets]
    except _FanNeeded:
        apex = vertices.mean(axis=0)
        P = np.concatenate([vertices[facets], np.broadcast_to(apex, (len(facets), 1, 3))], axis=1)
        vol = np.abs(np.einsum("ij,ij->i", P[:, 0] - apex, np.cross(P[:, 1] - apex, P[:, 2] - apex))) / 6
        tets = np.column_stack([facets, np.full(len(facets), -1)])  # -1 marks the interior apex
    volume = float(vol.sum())
    m = density * vol
    mass = density * volume
    xc, C = _second_moments(P, m)
    centroid = (vol[:, None] * xc).sum(axis=0) / volume              # Eq. 2
    d = xc - centroid
    Ctot = C.sum(axis=0) + np.einsum("t,ti,tj->ij", m, d, d)         # parallel-axis terms, Eq. 6
    inertia = np.trace(Ctot) * np.eye(3) - Ctot                      # Eq. 5
    inertia = 0.5 * (inertia + inertia.T)
    lam, A = principal_frame(inertia)                                # Eqs. 10–11
    return MassProperties(density=density, mass=mass, volume=volume, centroid=centroid,
                          inertia=inertia, principal_moments=lam, principal_axes=A,
                          quaternion=quat_from_matrix(A), vertices=vertices, facets=facets,
                          tetrahedra=tets, tet_volumes=vol, report=report)


def rounded_volume(points, radius: float) -> float:
    """Volume [m³] of the convex hull of ``points`` swept by a sphere of ``radius`` (the space a
    PRISM particle's contact surface encloses), by Steiner's formula
    ``V + A·r + M·r² + (4/3)π r³`` with the hull's volume V, area A and
    ``M = ½ Σ_edges L·θ`` (θ the angle between the outward normals of the edge's two faces; edges
    between coplanar triangles add nothing). The mass model uses the hull alone (paper Eqs. 2–11)."""
    r = float(radius)
    if not (np.isfinite(r) and r >= 0.0):
        raise ValueError(f"radius must be non-negative and finite, got {radius!r}")
    hull = ConvexHull(np.asarray(points, float))
    x, tri, nrm = hull.points, hull.simplices, hull.equations[:, :3]
    m = 0.0
    for i, nb in enumerate(hull.neighbors):
        for k in range(3):
            j = nb[k]
            if j < i:                                 # each edge once
                continue
            a, b = np.delete(tri[i], k)               # the edge opposite vertex k
            cos = np.clip(nrm[i] @ nrm[j], -1.0, 1.0)
            m += np.linalg.norm(x[a] - x[b]) * np.arccos(cos)
    return float(hull.volume + hull.area * r + 0.5 * m * r * r + 4.0 / 3.0 * np.pi * r ** 3)
