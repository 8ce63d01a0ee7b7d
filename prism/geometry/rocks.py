"""Rock generators: boxes, cubes and seeded random convex rocks, sized by mass or sieve diameter.

All generators return point clouds, (N, 3) float64 arrays in metres, centred on the origin (the hull
centroid for random rocks, the box centre for boxes); :func:`prism.geometry.build_particle` turns a
cloud into a PRISM particle.

Shape descriptors follow Zingg: with principal extents a ≥ b ≥ c, ``elongation = b/a`` and
``flatness = c/b``, both in (0, 1]; 1 and 1 is an equant (sphere-like) rock.

Sieve diameter: the side of the smallest square aperture a rock passes through when pushed along its
longest principal axis (the usual way a stone presents itself to a square-mesh sieve). It is computed
on the hull: the vertices are projected on the plane normal to the longest principal axis and the
smallest enclosing square of the projection is found over all in-plane rotations.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from .polyhedron import _check_positive, mass_properties
from .rotation import quat_from_axis_angle, quat_to_matrix

__all__ = ["box_points", "cube_points", "random_rock_points", "sieve_diameter", "scale_to_mass",
           "scale_to_sieve_diameter", "gravel_points", "boulder_points", "rotate_points"]


def box_points(a: float, b: float, c: float) -> np.ndarray:
    """The 8 corners of an a × b × c box centred on the origin, edges along x, y, z."""
    a, b, c = (_check_positive(n, v) for n, v in (("box size a", a), ("box size b", b), ("box size c", c)))
    s = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)])
    return s * np.array([a, b, c])


def cube_points(side: float) -> np.ndarray:
    """The 8 corners of a cube of the given side, centred on the origin."""
    return box_points(side, side, side)


def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return quat_to_matrix(q)


def random_rock_points(seed, n_points: int = 24, sieve: float | None = 0.15, mass: float | None = None,
                       density: float = 2500.0, elongation: float = 0.8, flatness: float = 0.8,
                       roughness: float = 0.15, orientation: str = "random") -> np.ndarray:
    """A seeded random convex rock: perturbed points on an ellipsoid.

    ``n_points`` points are drawn uniformly in direction on an ellipsoid with semi-axes
    ``(1, elongation, elongation·flatness)``, each pushed radially by a factor uniform in
    ``[1 - roughness, 1 + roughness]`` (angularity). The cloud is then scaled so that its sieve diameter is
    ``sieve`` [m] or, if ``mass`` [kg] is given instead, so that its mass at ``density`` is ``mass``.
    ``orientation="random"`` applies a seeded random rotation; ``"principal"`` keeps the longest extent on
    x. The result is centred on its hull centroid. The same seed gives the same rock.
    """
    if (sieve is None) == (mass is None):
        if mass is not None:
            raise ValueError("give either sieve or mass, not both")
        raise ValueError("give a sieve diameter or a mass to size the rock")
    n_points = int(n_points)
    if n_points < 4:
        raise ValueError(f"a rock needs at least 4 points, got n_points={n_points}")
    for name, v in (("elongation", elongation), ("flatness", flatness)):
        if not (np.isfinite(v) and 0.0 < v <= 1.0):
            raise ValueError(f"{name} must lie in (0, 1], got {v!r}")
    if not (np.isfinite(roughness) and 0.0 <= roughness < 1.0):
        raise ValueError(f"roughness must lie in [0, 1), got {roughness!r}")
    if orientation not in ("random", "principal"):
        raise ValueError(f"orientation must be 'random' or 'principal', got {orientation!r}")
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n_points, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs *= rng.uniform(1.0 - roughness, 1.0 + roughness, size=(n_points, 1))
    pts = dirs * np.array([1.0, elongation, elongation * flatness])
    if orientation == "random":
        pts = pts @ _random_rotation(rng).T
    pts = pts - mass_properties(pts, 1.0).centroid
    if mass is not None:
        return scale_to_mass(pts, density, mass)
    return scale_to_sieve_diameter(pts, sieve)


def sieve_diameter(points, mp=None) -> float:
    """Side [m] of the smallest square aperture the hull passes along its longest principal axis
    (``mp``: the cloud's :func:`mass_properties`, if already computed)."""
    mp = mass_properties(points, 1.0) if mp is None else mp
    v = mp.vertices - mp.centroid
    # longest extent: smallest principal moment's axis
    axis = mp.principal_axes[:, 0]
    u = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(axis, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    xy = np.column_stack([v @ u, v @ w])

    def side(theta):
        c, s = np.cos(theta), np.sin(theta)
        x = xy[:, 0] * c + xy[:, 1] * s
        y = -xy[:, 0] * s + xy[:, 1] * c
        return max(np.ptp(x), np.ptp(y))

    thetas = np.linspace(0.0, 0.5 * np.pi, 361)
    c, s = np.cos(thetas), np.sin(thetas)           # the grid at once, the same arithmetic as side()
    x = xy[:, 0, None] * c + xy[:, 1, None] * s
    y = -xy[:, 0, None] * s + xy[:, 1, None] * c
    vals = np.maximum(np.ptp(x, axis=0), np.ptp(y, axis=0))
    k = int(np.argmin(vals))
    lo, hi = thetas[max(k - 1, 0)], thetas[min(k + 1, len(thetas) - 1)]
    res = minimize_scalar(side, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    return float(min(res.fun, vals[k]))


def scale_to_mass(points, density: float, mass: float) -> np.ndarray:
    """Scale a cloud about its hull centroid so that the solid has ``mass`` kg at ``density`` kg/m³."""
    mass = _check_positive("mass", mass)
    mp = mass_properties(points, density)
    s = (mass / mp.mass) ** (1.0 / 3.0)
    return (np.asarray(points, float) - mp.centroid) * s + mp.centroid


def scale_to_sieve_diameter(points, sieve: float) -> np.ndarray:
    """Scale a cloud about its hull centroid to the given sieve diameter [m]."""
    sieve = _check_positive("sieve diameter", sieve)
    mp = mass_properties(points, 1.0)
    s = sieve / sieve_diameter(points, mp)
    return (np.asarray(points, float) - mp.centroid) * s + mp.centroid


def gravel_points(n: int, seed, d_min: float = 0.10, d_max: float = 0.20, **shape) -> list[np.ndarray]:
    """``n`` reproducible gabion stones with sieve diameters uniform in [d_min, d_max] m.

    Shape keywords (``n_points``, ``elongation``, ``flatness``, ``roughness``) are passed on to
    :func:`random_rock_points`; by default each stone draws elongation and flatness in [0.6, 1].
    """
    d_min, d_max = _check_positive("d_min", d_min), _check_positive("d_max", d_max)
    if d_min > d_max:
        raise ValueError(f"d_min ({d_min}) exceeds d_max ({d_max})")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(n)):
        kw = dict(shape)
        kw.setdefault("elongation", rng.uniform(0.6, 1.0))
        kw.setdefault("flatness", rng.uniform(0.6, 1.0))
        out.append(random_rock_points(rng.integers(2**63), sieve=rng.uniform(d_min, d_max), **kw))
    return out


def boulder_points(seed=0, mass: float = 75.0, density: float = 2500.0, n_points: int = 30,
                   **shape) -> np.ndarray:
    """A reproducible boulder of the given mass (default: the paper's 75 kg at 2500 kg/m³)."""
    return random_rock_points(seed, n_points=n_points, sieve=None, mass=mass, density=density, **shape)


def rotate_points(points, axis, angle, about=None) -> np.ndarray:
    """Rotate a cloud by ``angle`` rad about ``axis`` through ``about`` (default the origin)."""
    R = quat_to_matrix(quat_from_axis_angle(axis, angle))
    p = np.asarray(points, float)
    c = np.zeros(3) if about is None else np.asarray(about, float)
    return (p - c) @ R.T + c
