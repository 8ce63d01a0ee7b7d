"""Contact topology: bodies and their surface features, derived once from a Model (set-up code).

A *body* is a connected set of nodes (linked by bonds, connections or pfacets): a PRISM particle, a
wire mesh, a fixed box. Pairs of features of one body never touch each other. Every body's surface is
a union of swept spheres and is described by its features:

* **vertices**: surface nodes (spheres of the node radius): nodes of connections and pfacets, and
  free nodes that belong to nothing else;
* **edges**: contact connections (cylinders of the connection radius), with their adjacent pfacets;
* **faces**: pfacets (rounded triangles; radius = that of their first node).

A feature owns the part of space where its closest points lie (its Voronoi region on the body): a
vertex the directions ``d`` with ``d·(x_nbr − x_v) ≤ 0`` for all its neighbours along connections; an
edge the points beyond its interior that lie behind both adjacent faces' in-plane inward directions;
a face the points in front of it whose projection falls strictly inside it. Bodies with pfacets
must be convex (PRISM particles and fixed boxes are). The regions of a convex body partition the
space around it, so every touching point belongs to exactly one feature pair.

Edges between coplanar pfacets (a cube face's diagonal) and vertices whose incident edges are all
such *flat* edges have a degenerate region and are not contact features; across a flat edge the two
faces share the boundary by a fixed rule (the face with the lower index owns it), computed from one
shared in-plane vector so that the two tests are exact complements.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.polyhedron import union_find_roots
from ..model import FIX_TRANSLATION, Model

__all__ = ["ContactTopology", "build_contact_topology", "FLAT_COS"]

#: two pfacets sharing an edge are coplanar ("flat" edge) when their normals' cosine exceeds this
FLAT_COS = 1.0 - 1e-10


@dataclass
class ContactTopology:
    n_bodies: int
    node_body: np.ndarray        #: (n,) body of every node (-1: not on any surface)
    body_fixed: np.ndarray       #: (nbodies,) uint8, 1 if every node of the body is held at rest
    body_mass: np.ndarray        #: (nbodies,) total mass [kg] (inf for fixed bodies)
    # vertices
    vert_node: np.ndarray        #: (nv,) node of each vertex feature
    vert_nbr_ptr: np.ndarray     #: (nv + 1,) CSR offsets into vert_nbr
    vert_nbr: np.ndarray         #: neighbour nodes along connections
    vert_nbr_edge: np.ndarray    #: the edge feature to each neighbour (-1: a flat edge, no feature)
    vert_wire: np.ndarray        #: (nv,) uint8, 1 for a wire vertex: its connections have no pfacet
    #: the corners' turning coefficients (CSR over vertices, only the non-zero ones): for pfacet
    #: ``vert_turn_face[k]`` at the vertex, ``vert_turn_coef[k]`` = α(1/A − 2/π), α the pfacet's
    #: angle at the vertex, A the angle of its face there (the coplanar pfacets joined by flat edges
    #: at the vertex): the corner's turning in a face–face patch, in right angles, is
    #: 1 + Σ coefficients (narrowphase.corner_turning); a right-angled corner has none
    vert_turn_ptr: np.ndarray
    vert_turn_face: np.ndarray
    vert_turn_coef: np.ndarray
    # edges (= connections)
    edge_nodes: np.ndarray       #: (ne, 2), lower node index first
    edge_radius: np.ndarray      #: (ne,)
    edge_faces: np.ndarray       #: (ne, 2) adjacent pfacets (-1 none)
    edge_third: np.ndarray       #: (ne, 2) third node of each adjacent pfacet (-1 none)
    edge_flat: np.ndarray        #: (ne,) uint8
    # faces (= pfacets)
    face_nodes: np.ndarray       #: (nf, 3)
    face_edges: np.ndarray       #: (nf, 3) edge feature of edge (k, k+1) of the face
    face_flat_sign: np.ndarray   #: (nf, 3) for flat edges: +1 if this face owns the boundary, -1 else;
                                 #: 0 for real edges (the contact engine doubles it on deformable
                                 #: bodies, whose diagonals fold: narrowphase.face_region)
    face_edge_slot: np.ndarray   #: (nf, 3) slot of edge k's in-plane inward vector the face's region
                                 #: test reads: this face's slot for a real edge, the lower-index
                                 #: face's slot for a flat edge (one shared vector, exact complements)
    # per body feature lists (CSR)
    body_vert_ptr: np.ndarray
    body_vert: np.ndarray
    body_edge_ptr: np.ndarray
    body_edge: np.ndarray
    body_face_ptr: np.ndarray
    body_face: np.ndarray
    #: each body's edges with an adjacent pfacet, flat ones included: the edges whose in-plane
    #: inward frames the region tests read (a flat diagonal is no feature, but its faces' tests
    #: read its frame)
    body_framed_edge_ptr: np.ndarray
    body_framed_edge: np.ndarray

    @property
    def n_vertices(self) -> int:
        return len(self.vert_node)

    @property
    def n_edges(self) -> int:
        return len(self.edge_nodes)

    @property
    def n_faces(self) -> int:
        return len(self.face_nodes)


def _csr(keys, values, n):
    """(ptr (n + 1,), values grouped by key): ``values`` listed per key 0 … n − 1 (stable order)."""
    order = np.argsort(keys, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(ptr, keys + 1, 1)
    return np.cumsum(ptr), values[order].astype(np.int64)


def build_contact_topology(model: Model, pos: np.ndarray, vel: np.ndarray | None = None) -> ContactTopology:
    """Bodies and surface features of ``model`` at the rest positions ``pos`` (flatness is decided
    there, once). A body is *fixed* (never paired with another fixed body) when all its nodes are
    held (FIX_TRANSLATION) at zero velocity (``vel``; imposed-velocity bodies move)."""
    conn = np.sort(model.connection_nodes, axis=1).astype(np.int64) if len(model.connection_nodes) \
        else np.zeros((0, 2), dtype=np.int64)
    faces = model.facet_nodes.astype(np.int64)
    surface, node_body, nbodies = _bodies(model, conn, faces)
    body_fixed, body_mass = _body_fixity_and_mass(model, vel, node_body, nbodies)
    edge_faces, edge_third, face_edges = _edge_faces(conn, faces)
    edge_flat, face_flat_sign, face_edge_slot = _flatness(pos, faces, edge_faces, face_edges)
    vert_node, vert_nbr_ptr, vert_nbr, vert_nbr_edge, vert_wire = _vertices(model.n_nodes, surface, conn,
                                                                            edge_faces, edge_flat)
    lists = _body_feature_lists(node_body, nbodies, vert_node, conn, faces, edge_faces, edge_flat)
    vert_turn_ptr, vert_turn_face, vert_turn_coef = _corner_turning(pos, faces, edge_faces, edge_flat, conn,
                                                                    vert_node, model.n_nodes)
    return ContactTopology(
        n_bodies=nbodies, node_body=node_body, body_fixed=body_fixed, body_mass=body_mass,
        vert_node=vert_node, vert_nbr_ptr=vert_nbr_ptr, vert_nbr=vert_nbr, vert_nbr_edge=vert_nbr_edge,
        vert_wire=vert_wire, vert_turn_ptr=vert_turn_ptr, vert_turn_face=vert_turn_face,
        vert_turn_coef=vert_turn_coef,
        edge_nodes=conn, edge_radius=np.ascontiguousarray(model.connection_radius, dtype=np.float64),
        edge_faces=edge_faces, edge_third=edge_third, edge_flat=edge_flat,
        face_nodes=np.ascontiguousarray(faces), face_edges=face_edges, face_flat_sign=face_flat_sign,
        face_edge_slot=face_edge_slot, **lists)


def _bodies(model: Model, conn, faces):
    """(surface, node_body, number of bodies): which nodes are on a surface (in a connection
    ``conn`` or a pfacet ``faces``, or isolated: free spheres), and each node's body (a connected
    set of nodes, by bonds, connections, pfacets and rigid links, that holds surface nodes; -1 for
    the nodes of no body), numbered from 0."""
    n = model.n_nodes
    slaves = np.flatnonzero(model.node_master >= 0)
    rigid_links = np.column_stack([slaves, model.node_master[slaves]])
    links = [model.bond_nodes, conn, faces[:, [0, 1]], faces[:, [1, 2]], rigid_links]
    links = np.concatenate([np.asarray(l, dtype=np.int64).reshape(-1, 2) for l in links])
    comp = union_find_roots(n, links)
    # surface nodes: in a connection or a pfacet, or isolated (free spheres)
    in_bond = np.zeros(n, bool)
    in_bond[model.bond_nodes.ravel()] = True
    in_bond[model.node_master[slaves]] = True      # a rigid particle's master node is interior
    surface = np.zeros(n, bool)
    surface[conn.ravel()] = True
    surface[faces.ravel()] = True
    surface |= ~in_bond & ~surface
    # bodies: components that hold surface nodes, renumbered 0..nb-1
    roots = np.unique(comp[surface])
    body_of_root = {r: k for k, r in enumerate(roots)}
    node_body = np.array([body_of_root.get(c, -1) for c in comp], dtype=np.int64)
    return surface, node_body, len(roots)


def _body_fixity_and_mass(model: Model, vel, node_body, nbodies):
    """(body_fixed, body_mass) of the bodies ``node_body`` (see :func:`build_contact_topology`)."""
    fixed = (model.node_fixed & FIX_TRANSLATION) != 0
    if vel is not None:
        fixed &= np.all(vel == 0.0, axis=1)
    body_fixed = np.ones(nbodies, dtype=np.uint8)
    body_mass = np.zeros(nbodies)
    member = node_body >= 0
    np.add.at(body_mass, node_body[member], model.node_mass[member])
    free_body = np.zeros(nbodies, bool)
    np.logical_or.at(free_body, node_body[member & ~fixed], True)
    body_fixed[free_body] = 0
    body_mass[body_fixed == 1] = np.inf
    return body_fixed, body_mass


def _edge_faces(conn, faces):
    """(edge_faces, edge_third, face_edges): each edge's (connection's, ``conn``) adjacent pfacets
    and their third nodes (-1: none), and each pfacet's edge (k, k+1); a ValueError for a pfacet
    edge without a connection or an edge of more than two pfacets."""
    ne = len(conn)
    edge_index = {(int(a), int(b)): k for k, (a, b) in enumerate(conn)}
    edge_faces = -np.ones((ne, 2), dtype=np.int64)
    edge_third = -np.ones((ne, 2), dtype=np.int64)
    nf = len(faces)
    face_edges = np.zeros((nf, 3), dtype=np.int64)
    for f, tri in enumerate(faces):
        for k in range(3):
            a, b, c = int(tri[k]), int(tri[(k + 1) % 3]), int(tri[(k + 2) % 3])
            key = (min(a, b), max(a, b))
            if key not in edge_index:
                raise ValueError(f"pfacet {f} edge {key} has no contact connection: add one "
                                 f"(SceneBuilder.add_connection) so that its rounded edge can touch")
            e = edge_index[key]
            slot = 0 if edge_faces[e, 0] < 0 else 1
            if edge_faces[e, slot] >= 0:
                raise ValueError(f"edge {key} is shared by more than two pfacets")
            edge_faces[e, slot] = f
            edge_third[e, slot] = c
            face_edges[f, k] = e
    return edge_faces, edge_third, face_edges


def _flatness(pos, faces, edge_faces, face_edges):
    """(edge_flat, face_flat_sign, face_edge_slot) at the rest positions ``pos``: the edges between
    coplanar pfacets (FLAT_COS), which face owns a flat edge's boundary, and the slot of the
    in-plane inward vector each face's region test reads (see :class:`ContactTopology`)."""
    ne, nf = len(edge_faces), len(faces)
    normals = np.zeros((nf, 3))
    if nf:
        a, b, c = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
        nrm = np.cross(b - a, c - a)
        normals = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    two = edge_faces[:, 1] >= 0
    edge_flat = np.zeros(ne, dtype=np.uint8)
    if np.any(two):
        cosang = np.einsum("ij,ij->i", normals[edge_faces[two, 0]], normals[edge_faces[two, 1]])
        edge_flat[np.flatnonzero(two)[cosang > FLAT_COS]] = 1
    face_flat_sign = np.zeros((nf, 3), dtype=np.int64)
    face_edge_slot = np.zeros((nf, 3), dtype=np.int64)
    for f in range(nf):
        for k in range(3):
            e = face_edges[f, k]
            if edge_flat[e]:
                face_flat_sign[f, k] = 1 if f == edge_faces[e].min() else -1
                face_edge_slot[f, k] = 0 if edge_faces[e, 0] < edge_faces[e, 1] else 1
            else:
                face_edge_slot[f, k] = 0 if edge_faces[e, 0] == f else 1
    return edge_flat, face_flat_sign, face_edge_slot


def _corner_turning(pos, faces, edge_faces, edge_flat, conn, vert_node, n):
    """(vert_turn_ptr, vert_turn_face, vert_turn_coef) at the rest positions ``pos`` (see
    :class:`ContactTopology`): each pfacet corner's angle α, the angle A of its face at that corner
    (the corners of the pfacets joined across the flat edges at the node, by union–find), and the
    coefficient α/A − 2α/π, kept where it is not 0 (to 1e-9: a right angle has none)."""
    nf = len(faces)
    if nf == 0:
        return np.zeros(len(vert_node) + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    alpha = np.zeros((nf, 3))
    for k in range(3):
        p = pos[faces[:, k]]
        u = pos[faces[:, (k + 1) % 3]] - p
        w = pos[faces[:, (k + 2) % 3]] - p
        alpha[:, k] = np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))
    parent = np.arange(3 * nf)

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    joined = []
    for e in np.flatnonzero(edge_flat):
        g1, g2 = edge_faces[e]
        for node in conn[e]:
            i1 = 3 * g1 + int(np.flatnonzero(faces[g1] == node)[0])
            i2 = 3 * g2 + int(np.flatnonzero(faces[g2] == node)[0])
            a, b = root(i1), root(i2)
            parent[max(a, b)] = min(a, b)
            joined += [i1, i2]
    roots = np.arange(3 * nf)          # a corner on no flat edge is its own face's
    for i in joined:
        roots[i] = root(i)
    total = np.zeros(3 * nf)
    np.add.at(total, roots, alpha.ravel())
    a = alpha.ravel()
    coef = a / total[roots] - 2.0 * a / np.pi
    keep = np.abs(coef) > 1e-9
    vid = np.full(n, -1, dtype=np.int64)
    vid[vert_node] = np.arange(len(vert_node))
    corner_vert = vid[faces.ravel()]
    keep &= corner_vert >= 0
    order = np.argsort(corner_vert[keep], kind="stable")
    ptr = np.zeros(len(vert_node) + 1, dtype=np.int64)
    np.add.at(ptr, corner_vert[keep] + 1, 1)
    return (np.cumsum(ptr), (np.flatnonzero(keep) // 3)[order].astype(np.int64),
            np.ascontiguousarray(coef[keep][order]))


def _vertices(n, surface, conn, edge_faces, edge_flat):
    """(vert_node, vert_nbr_ptr, vert_nbr, vert_nbr_edge, vert_wire) of the ``n`` nodes: the vertex
    features (the ``surface`` nodes minus flat vertices, whose every incident edge is flat), their
    neighbours along the connections ``conn`` with the edge feature to each (-1: flat), and which
    are wire vertices (every incident connection without an adjacent pfacet: a net's junctions)."""
    ne = len(conn)
    incident = np.zeros(n, dtype=np.int64)
    flat_incident = np.zeros(n, dtype=np.int64)
    np.add.at(incident, conn.ravel(), 1)
    np.add.at(flat_incident, conn[edge_flat == 1].ravel(), 1)
    is_vert = surface & ~((incident > 0) & (flat_incident == incident))
    vert_node = np.flatnonzero(is_vert).astype(np.int64)
    vid = -np.ones(n, dtype=np.int64)
    vid[vert_node] = np.arange(len(vert_node))
    if ne:
        src = np.concatenate([conn[:, 0], conn[:, 1]])
        dst = np.concatenate([conn[:, 1], conn[:, 0]])
        keep = vid[src] >= 0
        vert_nbr_ptr, vert_nbr = _csr(vid[src[keep]], dst[keep], len(vert_node))
        eid = np.concatenate([np.arange(ne), np.arange(ne)])
        eid = np.where(edge_flat[eid] == 1, -1, eid)     # flat edges are not features
        _, vert_nbr_edge = _csr(vid[src[keep]], eid[keep], len(vert_node))
    else:
        vert_nbr_ptr, vert_nbr = np.zeros(len(vert_node) + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        vert_nbr_edge = np.zeros(0, dtype=np.int64)
    # wire vertices: every incident connection without an adjacent pfacet (a net's junctions)
    faced = np.zeros(n, dtype=bool)
    if ne:
        has_face = edge_faces[:, 0] >= 0
        faced[conn[has_face].ravel()] = True
    vert_wire = ((incident[vert_node] > 0) & ~faced[vert_node]).astype(np.uint8)
    return vert_node, vert_nbr_ptr, vert_nbr, vert_nbr_edge, vert_wire


def _body_feature_lists(node_body, nbodies, vert_node, conn, faces, edge_faces, edge_flat) -> dict:
    """The per-body feature lists (CSR) of :class:`ContactTopology` (``body_vert_ptr``, ``body_vert``,
    …, ``body_framed_edge``): each body's vertices, real (not flat) edges, faces, and edges with an
    adjacent pfacet."""
    ne, nf = len(conn), len(faces)
    real_edges = np.flatnonzero(edge_flat == 0)
    bvp, bv = _csr(node_body[vert_node], np.arange(len(vert_node)), nbodies)
    bep, be = _csr(node_body[conn[real_edges, 0]] if len(real_edges) else np.zeros(0, np.int64),
                   real_edges, nbodies)
    bfp, bf = _csr(node_body[faces[:, 0]] if nf else np.zeros(0, np.int64), np.arange(nf), nbodies)
    framed = np.flatnonzero(edge_faces[:, 0] >= 0) if ne else np.zeros(0, np.int64)
    bxp, bx = _csr(node_body[conn[framed, 0]] if len(framed) else np.zeros(0, np.int64), framed, nbodies)
    return dict(body_vert_ptr=bvp, body_vert=bv, body_edge_ptr=bep, body_edge=be, body_face_ptr=bfp,
                body_face=bf, body_framed_edge_ptr=bxp, body_framed_edge=bx)
