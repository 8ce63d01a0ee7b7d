"""The arrays the compiled contact kernel reads and writes, passed by name: :class:`ContactArrays`.

:meth:`prism.contact.engine.ContactEngine.kernel_args` returns one; the time loop
(:mod:`prism.integrate.leapfrog`) hands it to :func:`prism.contact.law.contact_forces`, which reads
its fields by name. A namedtuple of arrays is a Numba tuple type whose fields are resolved when the
loop is compiled: reading a field costs nothing at run time, and a field is found by its name, not
by its position in a list of sixty.

:func:`empty_contact_arrays` is the instance for a scene without a contact engine: zero rows, but
every field of the same dtype and number of dimensions as an engine's, so the time loop compiles
once for scenes with and without contacts (``tests/test_contact_arrays.py`` checks the Numba types).
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

__all__ = ["ContactArrays", "CONTACT_ARRAY_FIELDS", "empty_contact_arrays"]

_F = np.float64
_I = np.int64
_I32 = np.int32
_U8 = np.uint8

#: (field, dtype, shape of the empty instance, what it holds). Groups: the contact topology (static,
#: :mod:`prism.contact.topology`), the candidates' rows (one per candidate: refreshed with the
#: candidate list; history, physics and the narrowphase's geometry), per-node and per-body work
#: arrays of each step, the body-pair blocks of the candidate list (built at each refresh), and the
#: parallel chunks' work arrays.
CONTACT_ARRAY_FIELDS = (
    # contact topology
    ("node_radius", _F, (0,), "radius of every node [m]"),
    ("vert_node", _I, (0,), "node of each vertex feature"),
    ("vert_nbr_ptr", _I, (0,), "CSR offsets of each vertex's neighbours along connections"),
    ("vert_nbr", _I, (0,), "those neighbour nodes"),
    ("vert_wire", _U8, (0,), "1 for a wire vertex (its connections have no pfacet)"),
    ("vert_turn_ptr", _I, (0,), "CSR offsets of each vertex's corner turning coefficients"),
    ("vert_turn_face", _I, (0,), "the pfacet of each coefficient"),
    ("vert_turn_coef", _F, (0,), "the coefficients (topology.ContactTopology)"),
    ("edge_nodes", _I, (0, 2), "the two nodes of each edge feature (connection)"),
    ("edge_radius", _F, (0,), "radius of each connection [m]"),
    ("edge_faces", _I, (0, 2), "the pfacets on either side of each edge (-1 none)"),
    ("edge_third", _I, (0, 2), "the third node of each of those pfacets (-1 none)"),
    ("face_nodes", _I, (0, 3), "the three nodes of each pfacet"),
    ("face_edges", _I, (0, 3), "the edge feature of each pfacet's edge (k, k + 1)"),
    ("face_flat_sign", _I, (0, 3), "flat edges: +1 where this pfacet owns the boundary, -1 else (±2: a deformable body's, owned by distance); 0 real"),
    ("face_edge_slot", _I, (0, 3), "the slot of the in-plane inward vector each region test reads"),
    ("node_body", _I, (0,), "body of every node (-1: on no surface)"),
    ("body_framed_edge_ptr", _I, (0,), "CSR offsets of each body's edges with a pfacet"),
    ("body_framed_edge", _I, (0,), "those edges (flat diagonals included)"),
    ("body_face_ptr", _I, (0,), "CSR offsets of each body's pfacets"),
    ("body_face", _I, (0,), "those pfacets"),
    ("inv_mass", _F, (0,), "1 / mass of every node, its rigid body's for a surface node; 0 held [1/kg]"),
    ("rigid_masters", _I, (0,), "the master nodes of the rigid particles"),
    ("body_master", _I, (0,), "per body, the master node all its nodes follow (-1: deformable)"),
    ("body_unbonded", _U8, (0,), "per body, 1 if no bond pulls on its moving nodes (rigid, a lone sphere node, held)"),
    ("edge_inward_body", _F, (0, 2, 3), "rigid bodies' edge frames in their master's body frame"),
    ("face_normal_body", _F, (0, 4), "rigid bodies' pfacet normals (and areas) in their master's body frame"),
    # candidates' rows
    ("cand", _I, (0, 5), "(pair kind, feature of A, feature of B, body A, body B)"),
    ("c_phys", _F, (0, 4), "(kn [N/m], ks [N/m], tan φ, damping ratio ζ)"),
    ("c_shear", _F, (0, 3), "stored shear force [N] (history)"),
    ("c_active", _U8, (0,), "1 a touching contact, 2 a wire junction's correction term, 0 none"),
    ("c_point", _F, (0, 3), "contact point at the last step [m] (history)"),
    ("c_overlap", _F, (0,), "overlap δ [m] (> 0: touching)"),
    ("c_fn", _F, (0,), "kn·δ plus the damper's force at the last step [N]"),
    ("c_damp", _F, (0,), "the damper's power f_d·v_d at the last step, at the velocities it read [W]"),
    ("c_nodes", _I, (0, 6), "the nodes the contact force acts on (3 per side, -1 none)"),
    ("c_w", _F, (0, 6), "their weights"),
    ("c_geo", _F, (0, 12), "normal, contact point, weight, clip slots, weight gradient (narrowphase)"),
    ("c_gap0", _F, (0,), "core gap at the last refresh [m]"),
    ("ee_ptr", _I, (0,), "per row, offsets into ee_pos (its vertex's connections: VE/EV rows only)"),
    ("ee_pos", _I32, (0,), "the block position of the edge-edge row each vertex-edge weight reads"),
    ("ee_ok", _U8, (0,), "work: the edge-edge rows' decisions, by block position"),
    ("c_list", _I32, (0,), "work: each visited block's rows for the history and force passes"),
    # per node and body, each step
    ("ref_pos", _F, (0, 3), "node positions at the last refresh [m]"),
    ("node_disp", _F, (0,), "work: each node's displacement since the last refresh [m]"),
    ("body_disp", _F, (0, 9), "work: each body's displacement bounds (see law.contact_forces)"),
    ("body_frames", _U8, (0,), "work: 1 for a body whose surface frames this step reads"),
    ("edge_inward", _F, (0, 2, 3), "work: each edge's in-plane inward vectors of its two pfacets"),
    ("face_normal", _F, (0, 4), "work: each pfacet's unit outward normal, and twice its area [m^2]"),
    ("node_omega", _F, (0, 3), "work: angular velocity of each rigid master node [rad/s]"),
    ("damp_pending", _F, (0,), "the dampers' kick still to book (Σq [W], Σ(q − q_h)/dt [W/s]), 1 if damped"),
    # body-pair blocks of the candidate list
    ("blk_ptr", _I, (1,), "first row of each block, then the number of rows"),
    ("blk_bodies", _I32, (0, 2), "each block's two bodies"),
    ("blk_min", _F, (0,), "each block's smallest skip distance [m]"),
    ("blk_order", _I32, (0,), "each block's rows by increasing skip distance"),
    ("skip_sorted", _F, (0,), "their skip distances [m]"),
    ("blk_live", _U8, (0,), "1 while a block is visited (its rows' overlaps may be non-zero)"),
    ("blk_active", _I, (0,), "contacts each block held at the last step"),
    ("blk_eval", _I, (0,), "rows each block evaluated at the last step"),
    ("blk_lim", _F, (0,), "work: each block's body bound at this step [m]"),
    ("blk_cost", _F, (0,), "work: the blocks' cumulative cost estimate"),
    # the refresh's trigger and the parallel chunks
    ("stale", _F, (4,), "(rows at the first step after the refresh, excess since, budget, rows now)"),
    ("chunk_acc", _F, (1, 4), "per chunk (elastic energy, dissipation, rows evaluated, rows touching)"),
    ("chunk_blocks", _I, (2,), "first block of each chunk, then the number of blocks"),
    ("chunk_force", _F, (0, 0, 3), "force buffers of chunks 1 ... [N]"),
    ("chunk_torque", _F, (0, 0, 3), "moment buffers of chunks 1 ... [N m]"),
)

ContactArrays = namedtuple("ContactArrays", [f[0] for f in CONTACT_ARRAY_FIELDS])
ContactArrays.__doc__ = ("The contact kernel's arrays by name (:data:`CONTACT_ARRAY_FIELDS` says what each "
                         "holds).")


def empty_contact_arrays() -> ContactArrays:
    """The arrays of a scene without contacts: zero rows (``stale`` never triggers a refresh)."""
    out = {name: np.zeros(shape, dtype=dtype) for name, dtype, shape, _ in CONTACT_ARRAY_FIELDS}
    out["stale"][:] = (-1.0, 0.0, np.inf, 0.0)
    return ContactArrays(**out)
