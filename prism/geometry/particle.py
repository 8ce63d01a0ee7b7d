"""PRISM particles: the node/connection/pfacet network of one rock, with its masses and inertias.

Node numbering of a particle: vertex nodes ``0 … nv-1`` (the hull vertices, in
``MassProperties.vertices`` order), then the centroid node ``nv``. Connections are the hull edges
followed by the spokes ``(v, nv)`` from each vertex to the centroid node. Pfacets are the hull triangles,
wound counter-clockwise seen from outside (right-hand normal points outward).

Mass distribution
-----------------
Each vertex node is a sphere of the connection radius ``r``. Together the vertex nodes carry the
fraction ``vertex_mass_fraction`` (default :data:`DEFAULT_VERTEX_MASS_FRACTION` = 1 %) of the rock's
mass, split as evenly as possible under the constraint that the vertices' centre of mass is exactly
the rock's centroid (:func:`vertex_mass_weights`), so the centroid node stays at the centroid. The centroid node carries the rest
of the mass and the *rest of the inertia tensor*: the solid's tensor minus the vertex nodes'
point-mass and sphere inertias. Total mass, centre of mass and inertia tensor of the assembly are then
the solid polyhedron's (to round-off), unlike the authors' script, which counts the vertex masses twice.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .polyhedron import MassProperties, _check_positive, facet_edges, mass_properties, principal_frame
from .rotation import quat_from_matrix, quat_to_matrix

__all__ = ["PrismParticle", "build_particle", "vertex_mass_weights", "DEFAULT_VERTEX_MASS_FRACTION"]

DEFAULT_VERTEX_MASS_FRACTION = 0.01


@dataclass(frozen=True)
class PrismParticle:
    """One PRISM rock as structure-of-arrays topology plus node masses (SI units).

    Positions are in the space frame of the construction; the scene builder may move and rotate the
    particle as a whole.
    """
    mass_properties: MassProperties
    radius: float                  #: radius of the vertex nodes and all connections [m]
    node_positions: np.ndarray     #: (nv + 1, 3) vertex nodes then the centroid node
    node_mass: np.ndarray          #: (nv + 1,)
    node_inertia: np.ndarray       #: (nv + 1, 3) principal moments (vertex nodes: isotropic sphere)
    node_quaternion: np.ndarray    #: (nv + 1, 4) principal frame → space (vertex nodes: identity)
    edges: np.ndarray              #: (ne, 2) hull-edge connections, node indices, i < j
    spokes: np.ndarray             #: (nv, 2) spoke connections (vertex, centroid node)
    facets: np.ndarray             #: (nf, 3) pfacets, node indices, outward winding
    vertex_mass_fraction: float

    @property
    def n_vertices(self) -> int:
        return len(self.node_positions) - 1

    @property
    def centroid_node(self) -> int:
        return self.n_vertices

    @property
    def connections(self) -> np.ndarray:
        """All connections: hull edges then spokes, (ne + nv, 2)."""
        return np.concatenate([self.edges, self.spokes])

    def assembly_mass(self) -> float:
        return float(self.node_mass.sum())

    def assembly_centre_of_mass(self) -> np.ndarray:
        return (self.node_mass[:, None] * self.node_positions).sum(axis=0) / self.node_mass.sum()

    def assembly_inertia(self, about=None) -> np.ndarray:
        """Inertia tensor of the node assembly (point masses + node inertias), space frame."""
        about = self.assembly_centre_of_mass() if about is None else np.asarray(about, float)
        d = self.node_positions - about
        I = (self.node_mass * (d * d).sum(axis=1)).sum() * np.eye(3) - np.einsum("n,ni,nj->ij", self.node_mass, d, d)
        for q, moments in zip(self.node_quaternion, self.node_inertia):
            R = quat_to_matrix(q)
            I += R @ np.diag(moments) @ R.T
        return I

    def summary(self) -> dict:
        mp = self.mass_properties
        return {
            "mass_kg": mp.mass, "volume_m3": mp.volume, "centroid_m": mp.centroid.tolist(),
            "principal_moments_kgm2": mp.principal_moments.tolist(),
            "principal_axes_columns": mp.principal_axes.tolist(),
            "quaternion_wxyz": mp.quaternion.tolist(),
            "vertex_nodes": self.n_vertices, "edge_connections": len(self.edges),
            "spoke_connections": len(self.spokes), "pfacets": len(self.facets),
            "radius_m": self.radius, "vertex_mass_fraction": self.vertex_mass_fraction,
            "centroid_node_mass_kg": float(self.node_mass[-1]),
            "centroid_node_principal_inertia_kgm2": self.node_inertia[-1].tolist(),
            "cleaning": mp.report.summary(),
        }


def _tet_share_weights(mp: MassProperties) -> np.ndarray:
    """A quarter of every tetrahedron's mass to each of its corners (fan apex: split equally)."""
    nv = len(mp.vertices)
    w = np.zeros(nv)
    share = mp.tet_volumes / mp.volume / 4.0
    apex_share = 0.0
    for k in range(4):
        idx = mp.tetrahedra[:, k]
        inner = idx >= 0
        np.add.at(w, idx[inner], share[inner])
        apex_share += share[~inner].sum()
    return w + apex_share / nv  # the fan apex is the vertex mean, so an equal split keeps the centroid


def vertex_mass_weights(mp: MassProperties) -> np.ndarray:
    """Weights (sum 1) of the vertex nodes whose weighted mean is exactly the solid's centroid.

    The weights closest to equal (least squares) under the two constraints Σw = 1 and Σw·x = centroid;
    a box, a cube or any shape whose vertex mean is its centroid gets equal weights. If that would give
    a vertex less than a tenth of the mean weight, each vertex's share of the lumped tetrahedral mass is
    used instead (always positive).
    """
    nv = len(mp.vertices)
    A = np.vstack([(mp.vertices - mp.centroid).T, np.ones((1, nv))])   # (4, nv)
    u = np.full(nv, 1.0 / nv)
    b = np.array([0.0, 0.0, 0.0, 1.0])
    w = u + A.T @ np.linalg.solve(A @ A.T, b - A @ u)
    if w.min() < 0.1 / nv:
        w = _tet_share_weights(mp)
    return w


def _point_and_sphere_inertia(d, m, radius):
    """Inertia about the centroid of point masses m at offsets d, each a solid sphere of radius r."""
    return ((m * (d * d).sum(axis=1)).sum() + 0.4 * m.sum() * radius ** 2) * np.eye(3) \
        - np.einsum("n,ni,nj->ij", m, d, d)


def build_particle(points, density: float, radius: float,
                   vertex_mass_fraction: float = DEFAULT_VERTEX_MASS_FRACTION) -> PrismParticle:
    """Build a PRISM particle from a point cloud.

    ``density`` [kg/m³] of the solid rock, ``radius`` [m] of the grid nodes and connections,
    ``vertex_mass_fraction`` in (0, 1): the share of the rock's mass carried by the vertex nodes.
    Raises :class:`ValueError` if the centroid node's remaining inertia would not be positive definite,
    with the largest fraction that works.
    """
    radius = _check_positive("radius", radius)
    f = float(vertex_mass_fraction)
    if not np.isfinite(f) or not 0.0 < f < 1.0:
        raise ValueError(f"vertex_mass_fraction must lie in (0, 1), got {vertex_mass_fraction!r}")
    mp = mass_properties(points, density)
    nv = len(mp.vertices)
    w = vertex_mass_weights(mp)
    d = mp.vertices - mp.centroid
    # inertia of the vertex nodes per unit fraction: I_rem(f) = I_solid - f J
    J = _point_and_sphere_inertia(d, mp.mass * w, radius)
    lam = scipy.linalg.eigh(mp.inertia, J, eigvals_only=True)
    f_max = float(min(lam.min(), 1.0))
    if f >= f_max * (1.0 - 1e-9):
        vm = mp.mass * w
        # point masses alone (radius -> 0) would leave the fraction room: the radius is the cause
        J0 = _point_and_sphere_inertia(d, mp.mass * w, 0.0)
        f_point = float(min(scipy.linalg.eigh(mp.inertia, J0, eigvals_only=True).min(), 1.0))
        if f < f_point * (1.0 - 1e-9):
            reach = float(np.linalg.norm(d, axis=1).max())
            raise ValueError(
                f"radius={radius:g} m is too large for this rock (its vertices lie at most {reach:.6g} m "
                f"from the centroid): the vertex nodes' spheres would carry more inertia than the rock "
                f"has at vertex_mass_fraction={f:g} (the largest fraction at this radius is "
                f"{max(f_max, 0.0):.6g}); use a smaller radius")
        raise ValueError(
            f"vertex_mass_fraction={f:g} leaves the centroid node a non-positive-definite inertia "
            f"(or no mass); the largest fraction that works is {f_max:.6g} (vertex masses up to "
            f"{f_max * vm.max():.6g} kg, {f_max * vm.sum():.6g} kg in total of {mp.mass:.6g} kg)")
    m_vertex = f * mp.mass * w
    I_rem = mp.inertia - f * J
    I_rem = 0.5 * (I_rem + I_rem.T)
    moments, axes = principal_frame(I_rem)

    node_positions = np.vstack([mp.vertices, mp.centroid[None, :]])
    node_mass = np.append(m_vertex, mp.mass - m_vertex.sum())
    node_inertia = np.vstack([np.repeat((0.4 * m_vertex * radius ** 2)[:, None], 3, axis=1),
                              moments[None, :]])
    node_quaternion = np.zeros((nv + 1, 4))
    node_quaternion[:, 0] = 1.0
    node_quaternion[nv] = quat_from_matrix(axes)
    edges = facet_edges(mp.facets)
    spokes = np.column_stack([np.arange(nv), np.full(nv, nv)]).astype(np.int64)
    return PrismParticle(mass_properties=mp, radius=radius, node_positions=node_positions,
                         node_mass=node_mass, node_inertia=node_inertia,
                         node_quaternion=node_quaternion, edges=edges, spokes=spokes,
                         facets=mp.facets.copy(), vertex_mass_fraction=f)

