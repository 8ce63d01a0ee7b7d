"""Contact law: forces from contact geometry (narrowphase) and contact physics (stiffness, friction).

Linear normal spring with optional viscous damping, Cundall–Strack tangential spring with a Coulomb
cap (Numba kernel, called every step for the current candidates):

* ``Fn = kn·δ − cn·v_d`` (clamped at 0: no attraction), ``v_d = n·(Σ_B w_k v_k − Σ_A w_k v_k)`` the
  normal separation velocity of the two core points, where the damper's force acts (it has no
  moments, so it does work against that velocity only: the damper only removes energy; the contact
  point's velocity would add the nodes' spins, which it does no work against). ``cn = 2ζ√(kn·m)``
  with ``m`` the effective mass of the core points along n: ``1/m = Σ w_k²/m_k`` over deformable nodes
  plus, on a rigid side, ``(Σ w_k)²/M + (r × n)·I⁻¹·(r × n)`` (r from the centre of mass: a vertex
  under it gives M, each of a cube's four corners face-on M/4); fixed nodes count as infinitely
  heavy; cn is capped where it would take more than its share of the step's stability budget
  (:data:`DAMPER_STEP_SHARE`). ζ comes from the restitution by the clamped dashpot's relation
  (:func:`damping_ratio`), and the energy the damper removes is booked after each kick
  (:func:`damping_dissipation`; docs/physics.md, "Contact damping");
* at a contact's first step and at its last before the release, between two bodies no bond pulls
  on (``body_unbonded``: rigid bodies, sphere nodes, held bodies), the spring's ``kn·δ`` is
  replaced by the force that keeps the leapfrog's modified energy continuous across the spring's
  kink at δ = 0 (:func:`_touch_release_spring`; docs/physics.md, "Touch and release"): an elastic
  impact rebounds at its speed wherever in a step the touch falls;
* shear: the stored shear force is first turned into the new tangent plane (projected, length
  kept), then ``Fs −= ks·v_t·dt`` with ``v_t`` the tangential relative velocity of the two contact
  points, then capped at ``|Fs| ≤ tan φ · kn·δ``. The slip work counted as dissipated is
  ``(F_trial − F)·(F_prev + F)/(2 ks)``, the leapfrog's work of the shear force over the step minus
  the change of the spring's energy ``½|F|²/ks``, so the energy balance closes exactly even when the
  cap drops in one step (the usual ``(F_trial − F)·F/ks`` is the same only for a steady cap, and
  left 1 % of the quick gabion impact's energy unaccounted). A contact that ends with a stored
  shear force (a point of a face–face manifold that vanishes at non-zero overlap, without a
  neighbour to hand its history to) releases ``½|F|²/ks``: counted as dissipated too.

Both forces reach the nodes through the weights. The normal force acts at the closest points of the
two cores (``Σ w_k x_k``), which lie on the line of the normal, so it needs no moments and is the exact
gradient of ``½ kn δ²`` — except at an edge–edge contact whose closest point is a clip point (a patch
corner of a face–face or edge–face interface, :func:`prism.contact.narrowphase.ee_clip_terms`): the
point slides along its edge as the bodies move, and the gradient has a part ``kn δ·e`` along the
clipping planes' normals; the kernel adds it at the core points with the couples ``kn δ·c_A``,
``kn δ·c_B`` that put each part where it acts (recomputed from the clip slots ``c_geo[:, GEO_CLIP_B]``, ``c_geo[:, GEO_CLIP_A]``).
The couples are exact for the plane's rigid motions (a rigid body's, or a pfacet whose three nodes
are all held); on a deformable body the clipping plane's share is forces on its pfacet's three
nodes instead (:func:`prism.contact.narrowphase.clip_plane_forces`), exact for any motion of them.
Momentum is exact either way, and the force is the exact gradient (energy conserved). The shear
force acts at the contact point ``c`` on both
sides, so every node also gets the moment ``(c − x_k) × w_k Fs`` — including on pfacet faces, where
Yade drops it. Total
linear and angular momentum are therefore conserved to round-off, with or without friction. The
contact-point velocity ``Σ w_k (v_k + ω_k × (c − x_k))`` is work-conjugate to that force distribution.

When a contact passes from one feature pair to a neighbouring one (face → edge → vertex → next face),
the new pair takes over the shear force of the pair that stopped touching in the same step, nearest
contact point first: the friction history is carried over.

A contact's weight (``c_geo[:, GEO_WEIGHT]``, from the narrowphase) is 1, or a turning weight
w > 0 between bodies that move rigidly (a share of a face–face patch's point): that contact is one of
stiffness ``w·kn`` (its damper and friction cap with it), and the couple ``−½kn δ²·∂w/∂θ_A`` on A and
its opposite on B (``c_geo[:, GEO_TURN:GEO_TURN + 3]`` = ∂w/∂θ_A) makes its force the gradient of
``w·½kn δ²``. A wire junction's inclusion–exclusion term (weight ``1 − n`` ≤ −1, see
:mod:`prism.contact.narrowphase`) is a normal spring ``w·kn·δ`` with energy ``w·½kn δ²`` only — no
damper, no shear spring, and it neither takes nor gives friction history (with a negative weight a
damper or a Coulomb slider would be an active element and make energy).

The kernel
----------
:func:`contact_forces` runs every step on the candidates of the ``ContactEngine``: a prologue (the
nodes' and bodies' displacements since the refresh, the rigid masters' angular velocities, each
block's body bound and the surface frames of the bodies the visited blocks read), then the block
passes (:func:`_block_range`: skip, geometry, order, history hand-over, forces), serially or in
chunks of blocks on the threads, and the staleness count of the skip bounds. Its data come by name:
``nodes`` (:class:`prism.node_arrays.NodeArrays`) and ``ca``
(:class:`prism.contact.kernel_arrays.ContactArrays`); the slots of its small records are the
constants of :mod:`prism.contact.slots`.

A candidate whose core gap at the last refresh (``c_gap0``, positions ``ref_pos``) exceeds the
largest displacement since of any node of its two features is skipped without its geometry:
every point of a connection or pfacet core is a convex combination of its nodes, so it has
moved at most as far as the farthest of them, and the gap cannot have closed. ``node_disp`` is
a work array (one entry per node), ``body_disp`` one per body (``node_body``: each node's body,
-1 for none): the largest displacement of a body's nodes bounds that of any of its features,
so a candidate whose gap exceeds its two bodies' displacements is skipped without looking up
its features' nodes (the same decisions as the feature test, which runs when this one fails).
That body test compares each row's skip distance, ``ContactEngine.skip0`` = max(gap, region
slack) (:mod:`prism.contact.region_slack`): while the two bodies' displacements sum to less
than the slack, one of the pair's region tests still fails. It reads the skip distances block by
block in increasing order (``skip_sorted``, rows ``blk_order``, sorted at the refresh), so the
rows it skips are never touched: a row costs only if it is evaluated, and a contact that held at
the last step (``blk_active``) among the skipped rows is looked for only if the rows read hold
fewer contacts than that. ``c_list`` is a work array (one entry per row: each visited block's
rows for passes 2 and 3), ``blk_eval`` (per block: rows evaluated at the last step) the cost
estimate of the parallel chunks.

A second body test bounds the approach by the relative motion instead: ``body_disp[b]`` =
(largest displacement ``DISP_MAX``, common shift T ``DISP_SHIFT`` (3), work ``DISP_SHIFT_HI``
(3), largest deviation r from T ``DISP_SPREAD``, smallest displacement ``DISP_MIN``), and the
nodes of A and B approach by at most |T_A − T_B| + r_A + r_B (gap and slacks are translation
invariant, so the same skip holds); bodies moving together (a settling stack) skip far more
pairs. The feature test after it is run only in blocks where it can skip something: its reach
is at least the sum of the two bodies' smallest node displacements, and where that (with the
test's rounding allowance) reaches the body bound, no gap that failed the body test can exceed
it (a settled pile of rigid cubes: the feature test skipped none of the 13,400 candidates it saw
per step). Both bounds are per body pair, so the candidates are visited by body-pair blocks
(``blk_ptr``, see ContactEngine._block_table; ``blk_bodies``: each block's body pair): a block
whose smallest skip distance ``blk_min`` exceeds the bound (``blk_lim``, a work array: computed
once per block and step, by the loop that estimates the chunks' cost) is skipped whole (two
cubes 0.5 mm apart side by side), and pass 3 visits such a block only if it held contacts at the
last step (``blk_active``), to end them.

The surface frames (``edge_inward``, ``face_normal``) that the region tests and the clip terms
read are computed only for the bodies of the blocks that are visited (``body_frames``: a work
flag per body; ``body_framed_edge``/``body_face`` list each body's edges with a pfacet, flat
diagonals included, and its pfacets): every test of a pair reads frames of its two features' own
bodies only, and a skipped block reads none. Where most bodies are apart, most frames are stale
and never read; the ones read are those computed at this step. A rigid body's frames
(``body_master[b]`` ≥ 0) are its body-frame ones turned by its master's orientation.

``node_omega`` is a work array: the angular velocity of each rigid particle's master node
(``rigid_masters``), computed once per step and read by every contact of that particle's surface
nodes (rather than turning the master's angular momentum once per node a contact touches).

``stale`` = (rows evaluated at the first step after the last refresh, or -1 before it; rows
evaluated beyond that, summed over the steps since; their budget; rows evaluated at this step:
slots ``STALE_*``): the skip bounds grow with every node's displacement since the last refresh,
also where the bodies have long stopped (a pile that settled after falling), and the time loop
refreshes when the excess reaches the budget
(:data:`prism.contact.engine.STALE_BUDGET_PER_CANDIDATE`).

With ``chunk_acc.shape[0]`` = C > 1 (``ContactEngine.chunks``, from
:data:`prism.contact.engine.PARALLEL_MIN_CANDIDATES` candidates on) the block passes run in C
chunks of blocks on Numba's threads (:func:`_chunked_blocks`): every block writes only its own
rows, and chunk ch > 0 adds its forces into its own buffers ``chunk_force[ch − 1]``,
``chunk_torque[ch − 1]`` (zero on entry and on return), which are added to ``force``/``torque``
in chunk order afterwards, as are the chunks' energies and dissipations (``chunk_acc``: per chunk
the slots ``CONTACT_CHUNK_*``). The result depends on C (the sums' order), not on the number of
threads. With C = 1 no buffer is read (they may have no rows). With more than one body range
(``body_split``) the prologue runs in those ranges on the threads (:func:`_displacements_in_chunks`,
the same values); with more than one node range (``node_split``) the chunks' buffers are left for
the caller to add (``compute_forces`` adds them with the rigid reduction, in the node ranges:
:func:`add_chunk_buffers`).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..geometry.rotation import angular_velocity_xyz, rotate_inv_xyz
from ..numba_options import NJ, NJ_NO_NRT
from .slots import (ACC_DISSIPATED, CAND_BODY_A, CAND_BODY_B, CAND_FEATURE_A, CAND_FEATURE_B, CAND_KIND,
                    CONTACT_CHUNK_DISSIPATED, CONTACT_CHUNK_ENERGY, CONTACT_CHUNK_EVALUATED,
                    CONTACT_CHUNK_TOUCHING, DAMP_ON, DAMP_POWER,
                    DAMP_POWER_RATE, DISP_MAX, DISP_MIN, DISP_SHIFT, DISP_SHIFT_HI, DISP_SPREAD, GEO_CLIP_A,
                    GEO_CLIP_B, GEO_NORMAL, GEO_POINT, GEO_TURN, GEO_WEIGHT, NODES_A, NODES_B, PHYS_FRICTION, PHYS_KN,
                    PHYS_KS, PHYS_ZETA, STALE_EXCESS, STALE_FIRST, STALE_NOW)
from .narrowphase import (EE, clip_plane_forces, clip_slide_term, ee_clip_terms, pair_geometry,
                          rigid_surface_frames_of_body, surface_frames_of_body)
from .prefetch import prefetch

__all__ = ["ContactMaterials", "contact_forces", "contact_physics", "damping_dissipation", "damping_pending",
           "damping_ratio", "restitution_of_damping"]

#: the cost of a row that a visited block evaluates (its narrowphase, and the force if it touches),
#: against 1 for a block, in the split of the blocks into the kernel's parallel chunks
#: (:func:`contact_forces`): on the settled 512 rigid cubes, the two chunks of a split by contacts
#: took 309 and 441 µs per step on one thread (the contacts between cubes cost more than those with
#: the floor), 0.200 and 0.224 µs per row evaluated
CHUNK_COST_PER_ROW = 100.0


#: the share of the leapfrog's stability budget one contact's damper may take: the lagged damper
#: (it reads v(n−½)) is stable where M − ½dt·C − ¼dt²·K is positive definite, so the kernel caps cn
#: at (2·share − ½·kn·dt²/m)/(dt/m), m the contact's effective mass: its own damped mode ½dt·cn/m +
#: ¼dt²·kn/m stays ≤ share, as for CONTACTS_PER_NODE = 2 such contacts on one node (the time step
#: estimate's assumption). At the automatic step the cap does not bind at ordinary contacts (it does
#: only where dt·√(kn/m) exceeds ≈ 0.6 at e = 0.2)
DAMPER_STEP_SHARE = 0.5

#: feature type (0 vertex, 1 edge, 2 face) of side A and side B for the pair kinds VV, VE, EV, VF, FV, EE
_SIDE_A = (0, 0, 1, 0, 2, 1)
_SIDE_B = (0, 1, 0, 2, 0, 1)


@njit(inline="always", **NJ)
def _feature_node_radius(ftype, f, vert_node, edge_nodes, edge_radius, face_nodes, node_radius):
    """The node whose material a feature uses (its first node) and the feature's radius."""
    if ftype == 0:
        i = vert_node[f]
        return i, node_radius[i]
    if ftype == 1:
        return edge_nodes[f, 0], edge_radius[f]
    i = face_nodes[f, 0]
    return i, node_radius[i]


@njit(inline="always", **NJ)
def _feature_disp(ftype, f, ca):
    """Largest displacement since the last refresh (``ca.node_disp``) of the nodes of feature f of
    type ``ftype`` (0 vertex, 1 edge, 2 pfacet)."""
    node_disp, edge_nodes, face_nodes = ca.node_disp, ca.edge_nodes, ca.face_nodes
    if ftype == 0:
        return node_disp[ca.vert_node[f]]
    if ftype == 1:
        return max(node_disp[edge_nodes[f, 0]], node_disp[edge_nodes[f, 1]])
    return max(node_disp[face_nodes[f, 0]], node_disp[face_nodes[f, 1]], node_disp[face_nodes[f, 2]])


def restitution_of_damping(zeta):
    """Coefficient of restitution of a normal impact on the linear spring–dashpot with the
    no-tension clamp (the contact ends when kn·δ − cn·v_n reaches 0, before δ does), damping ratio
    ζ = cn / (2√(kn·m)) (Schwager & Pöschel, Granular Matter 9, 465, 2007; see
    docs/physics.md, "Contact damping"): with β = ζ/√(1 − ζ²), e = exp(−β (π − 2 arctan β)) for
    ζ < 1; e = exp(−2) at ζ = 1; e = exp(−(ζ/s) ln((ζ + s)/(ζ − s))), s = √(ζ² − 1), above."""
    z = float(zeta)
    if not (z >= 0.0 and math.isfinite(z)):
        raise ValueError(f"damping ratio zeta must be finite and >= 0, got {zeta!r}")
    if z < 1.0:
        b = z / math.sqrt(1.0 - z * z)
        return math.exp(-b * (math.pi - 2.0 * math.atan(b)))
    if z == 1.0:
        return math.exp(-2.0)
    r = math.sqrt(z * z - 1.0)
    return math.exp(-(z / r) * math.log((z + r) / (z - r)))


def damping_ratio(restitution):
    """The damping ratio ζ that gives the coefficient of restitution ``restitution`` ∈ (0, 1] on
    the clamped linear spring–dashpot (:func:`restitution_of_damping`, inverted by bisection to
    round-off; 0 for e = 1). A linear dashpot cannot stop an impact dead: e = 0 is rejected."""
    e = float(restitution)
    if not (0.0 < e <= 1.0):
        raise ValueError(f"restitution must lie in (0, 1] for the contact damper, got {restitution!r}")
    if e == 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while restitution_of_damping(hi) > e:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if restitution_of_damping(mid) > e:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


#: the materials' arrays :func:`contact_physics` reads, by name (``ContactEngine`` builds it at a refresh)
ContactMaterials = namedtuple("ContactMaterials", ["node_material", "young", "shear_ratio", "friction", "zeta"])
ContactMaterials.__doc__ = ("The materials of the contact law: ``node_material`` (n,) each node's material, and per "
                            "material ``young`` [Pa], ``shear_ratio`` (ks/kn), ``friction`` (angle φ [rad]) and "
                            "``zeta`` (damping ratio ζ, :func:`damping_ratio`).")


@njit(**NJ)
def contact_physics(kind, fa, fb, vert_node, edge_nodes, edge_radius, face_nodes, node_radius, materials):
    """(kn, ks, tan φ, ζ) of candidate ``(kind, fa, fb)`` (the ``c_phys`` row, slots ``PHYS_*``) from
    its two features' materials and radii: ``vert_node``, ``edge_nodes``, ``edge_radius``,
    ``face_nodes``, ``node_radius`` the contact topology's arrays (:class:`ContactArrays` fields),
    ``materials`` a :class:`ContactMaterials`.

    kn = 2·E₁R₁·E₂R₂/(E₁R₁ + E₂R₂) (Yade's rule), ks the same with E·R·(shear ratio),
    φ = min(φ₁, φ₂); the damping ratio ζ = max(ζ₁, ζ₂), that of the smaller restitution e =
    min(e₁, e₂) (``materials.zeta``: each material's :func:`damping_ratio`). The law turns ζ into
    cn = 2ζ√(kn·m) with m the effective mass of the two core points.
    """
    na, ra = _feature_node_radius(_SIDE_A[kind], fa, vert_node, edge_nodes, edge_radius, face_nodes,
                                  node_radius)
    nb, rb = _feature_node_radius(_SIDE_B[kind], fb, vert_node, edge_nodes, edge_radius, face_nodes,
                                  node_radius)
    mat_young, mat_shear_ratio, mat_friction = materials.young, materials.shear_ratio, materials.friction
    ma = materials.node_material[na]
    mb = materials.node_material[nb]
    ea = mat_young[ma] * ra
    eb = mat_young[mb] * rb
    kn = 2.0 * ea * eb / (ea + eb)
    sa = ea * mat_shear_ratio[ma]
    sb = eb * mat_shear_ratio[mb]
    ks = 2.0 * sa * sb / (sa + sb) if sa + sb > 0.0 else 0.0
    mu = math.tan(min(mat_friction[ma], mat_friction[mb]))
    return kn, ks, mu, max(materials.zeta[ma], materials.zeta[mb])


@njit(inline="always", **NJ)
def _point_velocity(ids, w, cx, cy, cz, nodes, node_omega):
    """Velocity Σ w_k (v_k + ω_k × (c − x_k)) of the contact point c = (cx, cy, cz) carried by the
    nodes ``ids`` (three, -1 none) with the weights ``w``; ``nodes`` the :class:`NodeArrays`. A rigid
    particle's surface node reads its master's ω from ``node_omega`` (computed once per step)."""
    pos, vel, quat, angmom = nodes.pos, nodes.vel, nodes.quat, nodes.angmom
    inertia, aspherical, node_master = nodes.inertia, nodes.aspherical, nodes.node_master
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for k in range(3):
        i = ids[k]
        if i < 0:
            continue
        j = node_master[i]
        if j >= 0:          # surface node of a rigid particle: it turns with its master
            wx, wy, wz = node_omega[j, 0], node_omega[j, 1], node_omega[j, 2]
        elif aspherical[i]:
            q = quat[i]
            wx, wy, wz = angular_velocity_xyz(q[0], q[1], q[2], q[3], angmom[i, 0], angmom[i, 1], angmom[i, 2],
                                              inertia[i, 0], inertia[i, 1], inertia[i, 2])
        elif inertia[i, 0] > 0.0:
            wx = angmom[i, 0] / inertia[i, 0]
            wy = angmom[i, 1] / inertia[i, 0]
            wz = angmom[i, 2] / inertia[i, 0]
        else:                    # massless fixed node
            wx = 0.0
            wy = 0.0
            wz = 0.0
        rx, ry, rz = cx - pos[i, 0], cy - pos[i, 1], cz - pos[i, 2]
        vx += w[k] * (vel[i, 0] + wy * rz - wz * ry)
        vy += w[k] * (vel[i, 1] + wz * rx - wx * rz)
        vz += w[k] * (vel[i, 2] + wx * ry - wy * rx)
    return vx, vy, vz


@njit(inline="always", **NJ)
def _core_normal_velocity(ids, w, nx, ny, nz, nodes, inv_mass):
    """n·Σ w_k v_k, the normal velocity of one side's core point (its nodes ``ids``, weights ``w``;
    ``nodes`` the :class:`NodeArrays`), and that point's inverse effective mass along n: Σ w_k²/m_k
    over deformable nodes; on a rigid side (Σ w_k)²/M + (r × n)·I⁻¹·(r × n), r = Σ w_k (x_k − X)
    from the master X, since the force w_k·f·n on its surface nodes reaches the master as the force
    (Σ w_k)·f·n and the moment r × f·n. A held node or body counts as infinitely heavy
    (``inv_mass`` 0)."""
    pos, vel, quat, inertia, node_master = nodes.pos, nodes.vel, nodes.quat, nodes.inertia, nodes.node_master
    v = 0.0
    im = 0.0
    j = node_master[ids[0]]
    sw = 0.0
    rx = 0.0
    ry = 0.0
    rz = 0.0
    for k in range(3):
        i = ids[k]
        if i < 0:
            continue
        v += w[k] * (vel[i, 0] * nx + vel[i, 1] * ny + vel[i, 2] * nz)
        if j < 0:
            im += w[k] * w[k] * inv_mass[i]
        else:
            sw += w[k]
            rx += w[k] * (pos[i, 0] - pos[j, 0])
            ry += w[k] * (pos[i, 1] - pos[j, 1])
            rz += w[k] * (pos[i, 2] - pos[j, 2])
    if j >= 0 and inv_mass[ids[0]] > 0.0:
        q = quat[j]
        bx, by, bz = rotate_inv_xyz(q[0], q[1], q[2], q[3], ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx)
        im += sw * sw * inv_mass[ids[0]] + bx * bx / inertia[j, 0] + by * by / inertia[j, 1] + bz * bz / inertia[j, 2]
    return v, im


@njit(inline="always", **NJ_NO_NRT)
def _core_normal_speed(ids, w, nx, ny, nz, vel):
    """n·Σ w_k v_k, the normal velocity of one side's core point (its nodes ``ids``, weights ``w``),
    as :func:`_core_normal_velocity` without the effective mass."""
    v = 0.0
    for k in range(3):
        i = ids[k]
        if i >= 0:
            v += w[k] * (vel[i, 0] * nx + vel[i, 1] * ny + vel[i, 2] * nz)
    return v


@njit(inline="always", **NJ_NO_NRT)
def _touch_release_spring(kn, ov, vd, im, new, sides, nodes, ca, dt):
    """The normal spring's force of a contact (stiffness ``kn``, overlap ``ov``, the core points'
    normal separation velocity ``vd`` at the half step, their inverse effective mass ``im`` or -1
    if not computed yet; ``new``: the row did not touch at the last step; ``sides`` = (A's nodes,
    weights, B's nodes, weights, normal) for that mass) at the step of its touch and at the last
    step before its release: the force F that keeps the leapfrog's modified energy
    ½ v(n−½)·M v(n+½) + U continuous across the kink of the spring at δ = 0; kn·δ at every other
    step (docs/physics.md, "Touch and release").

    At the touch, the overlap grew from below 0 to δ in the step before (speed u = −vd, δ < u·dt),
    and the leapfrog's trapezoids of the two steps around this one are exact only if
    ½u·dt·F − ½kδ² + ½(u − F·dt/m)·dt·(F − kδ) = 0; at the release (vd > 0, and the overlap
    falls below 0 by the next step: δ < (vd + F·dt/m)·dt) the mirror equation
    ½vd·dt·(F − kδ) + ½(vd + F·dt/m)·dt·F − ½kδ² = 0. F is the root of each near kδ; it equals kδ
    where the condition ends (δ = u·dt, δ = (vd + F·dt/m)·dt), so the force is continuous in the
    phase of the touch. It is ≤ kδ, never a tension. A linear contact then rebounds with its exact
    speed wherever in a step the touch falls (the plain spring: ±2 % at ω·dt = 0.5)."""
    fn = kn * ov
    if dt <= 0.0:
        return fn
    touch = new and vd < 0.0 and ov < -vd * dt
    # a release needs ov < (vd + kn·ov·dt/m)·dt; the first test keeps resting contacts (slow
    # vd, finite ov) out when ω·dt is near 1
    release = vd > 0.0 and ov < 2.0 * vd * dt
    if not (touch or release):
        return fn
    if im < 0.0:
        na, wa, nb, wb, n = sides
        im = (_core_normal_velocity(na, wa, n[0], n[1], n[2], nodes, ca.inv_mass)[1]
              + _core_normal_velocity(nb, wb, n[0], n[1], n[2], nodes, ca.inv_mass)[1])
    a = 0.5 * dt * dt * im
    if touch:
        # a·F² − (u·dt + a·kδ)·F + ½kδ(δ + u·dt) = 0, the smaller root
        u = -vd
        b = u * dt + a * fn
        cc = 0.5 * fn * (ov + u * dt)
        disc = max(b * b - 4.0 * a * cc, 0.0)
        return 2.0 * cc / (b + math.sqrt(disc))
    # a·F² + vd·dt·F − ½kδ(δ + vd·dt) = 0, the positive root
    cc = 0.5 * fn * (ov + vd * dt)
    f = 2.0 * cc / (vd * dt + math.sqrt((vd * dt) ** 2 + 4.0 * a * cc))
    if ov < (vd + f * dt * im) * dt:
        return f
    return fn


@njit(inline="always", **NJ_NO_NRT)
def _junction_term(c, kn, ov, fn_el, wt, energy, ca, acc):
    """A wire junction's correction term (weight ``wt`` ≤ −1, see the module docstring) of candidate
    c, stiffness ``kn``, overlap ``ov``, spring force ``fn_el``: a normal spring only, no damper and
    no friction (a negative-weight damper or slider is an active element that makes energy). A shear
    force it held as a plain contact (the point jumped from the node's region straight into the
    angle between two wires) is released, its energy counted as dissipated in ``acc`` like that of
    a contact that ends. Returns (normal force, ``energy`` plus the term's elastic energy)."""
    c_phys, c_shear = ca.c_phys, ca.c_shear
    fn = wt * fn_el
    energy += wt * 0.5 * kn * ov * ov
    if c_phys[c, PHYS_KS] > 0.0 and (c_shear[c, 0] != 0.0 or c_shear[c, 1] != 0.0 or c_shear[c, 2] != 0.0):
        acc[ACC_DISSIPATED] += (0.5 * (c_shear[c, 0] ** 2 + c_shear[c, 1] ** 2 + c_shear[c, 2] ** 2)
                                / c_phys[c, PHYS_KS])
        c_shear[c, 0] = 0.0
        c_shear[c, 1] = 0.0
        c_shear[c, 2] = 0.0
    return fn, energy


@njit(inline="always", **NJ_NO_NRT)
def _damped_normal_force(c, kn, ov, fn_el, vd, im, ca, dt):
    """The normal force of candidate c with its damper (stiffness ``kn``, overlap ``ov``, spring
    force ``fn_el``, the core points' normal separation velocity ``vd`` and inverse effective mass
    ``im``, time step ``dt``), clamped at 0: cn = 2ζ√(kn·m). The damper's power at the half-step
    velocity goes to ``ca.c_damp[c]`` for the booking after the kick (:func:`damping_dissipation`)."""
    cn = 0.0
    if im > 0.0:
        cn = 2.0 * ca.c_phys[c, PHYS_ZETA] * math.sqrt(kn / im)
        if dt > 0.0:
            # it reads v(n−½), half a step late: −cn·v(t − τ) ≈ −cn(1 + y)·v − y·kn·δ with
            # y = cn·τ/m, τ = ½dt, which raises ζ by √(1 + y); the coefficient that keeps ζ
            # is cn·y/β with y²(1 + y) = β², β = cn·τ/m (two fixed-point steps)
            beta = 0.5 * cn * dt * im
            y = beta / math.sqrt(1.0 + beta / math.sqrt(1.0 + beta))
            cn *= y / beta
            # the contact's own damped mode, ½dt·cn/m + ¼dt²·kn/m, kept within its share of
            # the step's stability budget (DAMPER_STEP_SHARE)
            cap = (2.0 * DAMPER_STEP_SHARE - 0.5 * kn * im * dt * dt) / (im * dt)
            if cn > cap:
                cn = max(cap, 0.0)
            if vd < 0.0 and ov < -vd * dt:
                # the contact's first step: its force acts over [t − ½dt, t + ½dt], and the
                # touch was τ = δ/|v_d| before t, so the dashpot's impulse is cn·v_d·(τ + ½dt)
                # (the part that fell in the step before, which saw no contact, included)
                cn *= ov / (-vd * dt) + 0.5
    fn = fn_el - cn * vd
    if fn < 0.0:
        fn = 0.0
    ca.c_damp[c] = (fn - fn_el) * vd
    return fn


@njit(inline="always", **NJ_NO_NRT)
def _shear_force(c, fn_el, n, rv, energy, ca, dt, acc):
    """Candidate c's shear force (spring force ``fn_el`` for the Coulomb cap, normal ``n``, relative
    velocity and its normal part ``rv`` = (vx, vy, vz, v·n), time step ``dt``): the stored force
    turned into the new tangent plane, the spring's increment, the cap (slip work into ``acc``),
    stored in ``ca.c_shear[c]``. Returns (fx, fy, fz, ``energy`` plus the spring's energy)."""
    c_shear = ca.c_shear
    nx, ny, nz = n
    rvx, rvy, rvz, vn = rv
    ks = ca.c_phys[c, PHYS_KS]
    sx, sy, sz = c_shear[c, 0], c_shear[c, 1], c_shear[c, 2]
    s0 = math.sqrt(sx * sx + sy * sy + sz * sz)
    sn = sx * nx + sy * ny + sz * nz
    sx, sy, sz = sx - sn * nx, sy - sn * ny, sz - sn * nz
    s1 = math.sqrt(sx * sx + sy * sy + sz * sz)
    if s1 > 0.0:
        sx, sy, sz = sx * (s0 / s1), sy * (s0 / s1), sz * (s0 / s1)
    vtx, vty, vtz = rvx - vn * nx, rvy - vn * ny, rvz - vn * nz
    px, py, pz = sx, sy, sz
    sx -= ks * vtx * dt
    sy -= ks * vty * dt
    sz -= ks * vtz * dt
    cap = ca.c_phys[c, PHYS_FRICTION] * fn_el
    s2 = math.sqrt(sx * sx + sy * sy + sz * sz)
    if s2 > cap:
        f = cap / s2
        if ks > 0.0:
            # slip work consistent with the leapfrog's work of the shear force:
            # (F_trial − F)·(F_prev + F)/(2 ks)
            g = 1.0 - f
            acc[ACC_DISSIPATED] += (g * (sx * (px + f * sx) + sy * (py + f * sy) + sz * (pz + f * sz))
                                    / (2.0 * ks))
        sx, sy, sz = sx * f, sy * f, sz * f
        s2 = cap
    c_shear[c, 0], c_shear[c, 1], c_shear[c, 2] = sx, sy, sz
    if ks > 0.0:
        energy += 0.5 * s2 * s2 / ks
    return sx, sy, sz, energy


@njit(inline="always", **NJ_NO_NRT)
def _weighted_point(c_nodes, c_w, c, side, pos):
    """Σ w·x over the nodes of row c's side ``side`` (NODES_A or NODES_B): its core point."""
    px = 0.0
    py = 0.0
    pz = 0.0
    for k in range(3):
        i = c_nodes[c, side + k]
        if i >= 0:
            w = c_w[c, side + k]
            px += w * pos[i, 0]
            py += w * pos[i, 1]
            pz += w * pos[i, 2]
    return px, py, pz


@njit(inline="always", **NJ_NO_NRT)
def _plane_moves_rigidly(ca, body, edge, slot):
    """Whether the clipping plane of ``edge`` (of ``body``; its pfacet's slot ``slot``, -1 where the
    plane clips nothing) moves only rigidly: a rigid body's, or a pfacet whose three nodes are all
    held (without a plane: the edge's first node held), so that :func:`_clip_point_terms` may take
    the couple."""
    if ca.body_master[body] >= 0:
        return True
    if ca.inv_mass[ca.edge_nodes[edge, 0]] != 0.0:
        return False
    return slot < 0 or (ca.inv_mass[ca.edge_nodes[edge, 1]] == 0.0
                        and ca.inv_mass[ca.edge_third[edge, slot]] == 0.0)


@njit(inline="always", **NJ_NO_NRT)
def _clip_point_terms(c, ov, fn_el, n, pos, ca, force):
    """The clip terms of candidate c, an edge–edge contact at a clip point (spring force ``fn_el`` =
    kδ, overlap ``ov``, normal ``n``), times kδ, as (x, y, z) tuples (e, c_A, c_B, e_B, e_A): e at the
    core points of both sides and the couples c_A on A's nodes, c_B on B's (:func:`ee_clip_terms`)
    for a plane that moves rigidly (:func:`_plane_moves_rigidly`), exact for its rigid motions (a
    held node's forces and moments move nothing). A deformable body's plane moves with its pfacet's
    nodes: the forces on those
    three nodes go into ``force`` (:func:`clip_plane_forces`, exact for any motion of them), and
    the other side's slide term goes on that side's weights only (e_B on B's, e_A on A's)."""
    nx, ny, nz = n
    fa = ca.cand[c, CAND_FEATURE_A]
    fb = ca.cand[c, CAND_FEATURE_B]
    slot_b = int(ca.c_geo[c, GEO_CLIP_B])
    slot_a = int(ca.c_geo[c, GEO_CLIP_A])
    d = ca.edge_radius[fa] + ca.edge_radius[fb] - ov
    rigid_a = _plane_moves_rigidly(ca, ca.cand[c, CAND_BODY_A], fa, slot_b)
    rigid_b = _plane_moves_rigidly(ca, ca.cand[c, CAND_BODY_B], fb, slot_a)
    zero = (0.0, 0.0, 0.0)
    if rigid_a and rigid_b:
        ex, ey, ez, tax, tay, taz, tbx, tby, tbz = ee_clip_terms(
            pos, ca.edge_nodes, ca.edge_inward, fa, fb, slot_b, slot_a, nx, ny, nz, d)
        return ((fn_el * ex, fn_el * ey, fn_el * ez), (fn_el * tax, fn_el * tay, fn_el * taz),
                (fn_el * tbx, fn_el * tby, fn_el * tbz), zero, zero)
    # e1: B's point slides (A's plane), e2: A's point slides (B's plane)
    e1x, e1y, e1z = clip_slide_term(pos, ca.edge_nodes, ca.edge_inward, fa, slot_b, fb, nx, ny, nz)
    e2x, e2y, e2z = clip_slide_term(pos, ca.edge_nodes, ca.edge_inward, fb, slot_a, fa, nx, ny, nz)
    ex, ey, ez = 0.0, 0.0, 0.0
    ta, tb = zero, zero
    on_b = (fn_el * e1x, fn_el * e1y, fn_el * e1z)
    on_a = (fn_el * e2x, fn_el * e2y, fn_el * e2z)
    if rigid_a:
        on_b = zero
        ex, ey, ez = fn_el * e1x, fn_el * e1y, fn_el * e1z
        ta = (-d * fn_el * (ny * e1z - nz * e1y), -d * fn_el * (nz * e1x - nx * e1z),
              -d * fn_el * (nx * e1y - ny * e1x))
    elif slot_b >= 0:
        clip_plane_forces(pos, ca.edge_nodes, ca.edge_third, ca.edge_inward, fa, slot_b, fb,
                          _weighted_point(ca.c_nodes, ca.c_w, c, NODES_B, pos), n, fn_el, force)
    if rigid_b:
        on_a = zero
        ex, ey, ez = ex + fn_el * e2x, ey + fn_el * e2y, ez + fn_el * e2z
        tb = (-d * fn_el * (ny * e2z - nz * e2y), -d * fn_el * (nz * e2x - nx * e2z),
              -d * fn_el * (nx * e2y - ny * e2x))
    elif slot_a >= 0:
        clip_plane_forces(pos, ca.edge_nodes, ca.edge_third, ca.edge_inward, fb, slot_a, fa,
                          _weighted_point(ca.c_nodes, ca.c_w, c, NODES_A, pos), n, -fn_el, force)
    return (ex, ey, ez), ta, tb, on_b, on_a


@njit(inline="always", **NJ_NO_NRT)
def _apply_contact_force(c, ov, fn, fn_el, fs, n, cp, pos, ca, force, torque):
    """Add candidate c's force (normal force ``fn``, spring force ``fn_el``, shear force ``fs``,
    normal ``n``, contact point ``cp``: (x, y, z) tuples; overlap ``ov``) to ``force``/``torque``
    through its nodes' weights: on B fn·n + fs, on A the opposite; the normal part at the core
    points, the shear part at the contact point (its moments about each node); at a clip point
    also the clip terms (:func:`_clip_point_terms`, exact gradient, see the narrowphase)."""
    nx, ny, nz = n
    cx, cy, cz = cp
    fsx, fsy, fsz = fs
    fx, fy, fz = fn * nx + fsx, fn * ny + fsy, fn * nz + fsz
    tax, tay, taz = 0.0, 0.0, 0.0      # couples on A's and B's nodes
    tbx, tby, tbz = 0.0, 0.0, 0.0
    bx, by, bz = 0.0, 0.0, 0.0         # on B's weights only
    ax_, ay_, az_ = 0.0, 0.0, 0.0      # on A's weights only (with A's sign)
    if ca.c_geo[c, GEO_CLIP_B] >= 0.0 or ca.c_geo[c, GEO_CLIP_A] >= 0.0:
        e, ta, tb, on_b, on_a = _clip_point_terms(c, ov, fn_el, n, pos, ca, force)
        fx += e[0]
        fy += e[1]
        fz += e[2]
        tax, tay, taz = ta
        tbx, tby, tbz = tb
        bx, by, bz = on_b
        ax_, ay_, az_ = on_a
    for k in range(3):
        i = ca.c_nodes[c, NODES_B + k]
        if i >= 0:
            w = ca.c_w[c, NODES_B + k]
            force[i, 0] += w * (fx + bx)
            force[i, 1] += w * (fy + by)
            force[i, 2] += w * (fz + bz)
            rx, ry, rz = cx - pos[i, 0], cy - pos[i, 1], cz - pos[i, 2]
            torque[i, 0] += w * (ry * fsz - rz * fsy + tbx)
            torque[i, 1] += w * (rz * fsx - rx * fsz + tby)
            torque[i, 2] += w * (rx * fsy - ry * fsx + tbz)
        i = ca.c_nodes[c, NODES_A + k]
        if i >= 0:
            w = ca.c_w[c, NODES_A + k]
            force[i, 0] -= w * (fx + ax_)
            force[i, 1] -= w * (fy + ay_)
            force[i, 2] -= w * (fz + az_)
            rx, ry, rz = cx - pos[i, 0], cy - pos[i, 1], cz - pos[i, 2]
            torque[i, 0] -= w * (ry * fsz - rz * fsy - tax)
            torque[i, 1] -= w * (rz * fsx - rx * fsz - tay)
            torque[i, 2] -= w * (rx * fsy - ry * fsx - taz)


@njit(inline="always", **NJ_NO_NRT)
def _contact_force(c, ov, energy, nodes, ca, dt, friction, force, torque, acc):
    """Force and moments of touching candidate c (overlap ``ov``) onto its nodes, added into
    ``force``/``torque`` (the caller's buffers: ``nodes.force`` or a chunk's); ``nodes`` the
    :class:`NodeArrays` (positions, velocities, spins), ``ca`` the :class:`ContactArrays`
    (the row's geometry, physics and history, updated), ``dt`` the time step, ``friction`` whether
    shear forces are on, ``acc`` the running totals (dissipation into ``acc[ACC_DISSIPATED]``).
    Returns ``energy`` plus the contact's elastic energy.

    Inlined into the block loop (its one call site), and its passes into it: out of line, the call
    passed its 29 arguments as ~200 words on the stack, 10 % of the time of a step of 64 settled
    rigid cubes (perf); inlined, 64 / 512 rigid cubes ran 1.14× / 1.16× and 512 deformable 1.08×
    faster (``benchmarks/ab_trees.py``, medians of the rounds)."""
    c_geo, c_phys = ca.c_geo, ca.c_phys
    n = (c_geo[c, GEO_NORMAL], c_geo[c, GEO_NORMAL + 1], c_geo[c, GEO_NORMAL + 2])
    cp = (c_geo[c, GEO_POINT], c_geo[c, GEO_POINT + 1], c_geo[c, GEO_POINT + 2])
    kn = c_phys[c, PHYS_KN]
    wt = c_geo[c, GEO_WEIGHT]
    if wt > 0.0:
        kn *= wt                       # a weighted point of a patch (narrowphase.turning_weight)
    fn_el = kn * ov
    fn = fn_el
    fn_sp = fn_el                      # the spring's force as applied (see _touch_release_spring)
    fsx = 0.0
    fsy = 0.0
    fsz = 0.0
    if wt < 0.0:
        fn, energy = _junction_term(c, kn, ov, fn_el, wt, energy, ca, acc)
    else:
        na, wa = ca.c_nodes[c, NODES_A:NODES_A + 3], ca.c_w[c, NODES_A:NODES_A + 3]
        nb, wb = ca.c_nodes[c, NODES_B:NODES_B + 3], ca.c_w[c, NODES_B:NODES_B + 3]
        rv = (0.0, 0.0, 0.0, 0.0)
        if friction:
            # the relative velocity (B minus A) of the two contact points, and its normal part
            vax, vay, vaz = _point_velocity(na, wa, cp[0], cp[1], cp[2], nodes, ca.node_omega)
            vbx, vby, vbz = _point_velocity(nb, wb, cp[0], cp[1], cp[2], nodes, ca.node_omega)
            rvx, rvy, rvz = vbx - vax, vby - vay, vbz - vaz
            rv = (rvx, rvy, rvz, rvx * n[0] + rvy * n[1] + rvz * n[2])
        # the normal separation velocity of the core points, which the damper and the touch and
        # release steps read (the damper's force acts there without moments, so this is the
        # velocity it does work against: it only removes energy), and their inverse effective
        # mass along n (-1: not computed; the damper always needs it)
        damped = c_phys[c, PHYS_ZETA] > 0.0
        unbonded = ca.body_unbonded[ca.cand[c, CAND_BODY_A]] and ca.body_unbonded[ca.cand[c, CAND_BODY_B]]
        vd = 0.0
        im = -1.0
        if damped:
            va, ia = _core_normal_velocity(na, wa, n[0], n[1], n[2], nodes, ca.inv_mass)
            vb, ib = _core_normal_velocity(nb, wb, n[0], n[1], n[2], nodes, ca.inv_mass)
            vd = vb - va
            im = ia + ib
        elif unbonded:
            vd = (_core_normal_speed(nb, wb, n[0], n[1], n[2], nodes.vel)
                  - _core_normal_speed(na, wa, n[0], n[1], n[2], nodes.vel))
        if unbonded:
            fn_sp = _touch_release_spring(kn, ov, vd, im, ca.c_active[c] == 0, (na, wa, nb, wb, n), nodes, ca, dt)
        fn = fn_sp
        if damped:
            fn = _damped_normal_force(c, kn, ov, fn_sp, vd, im, ca, dt)
        if friction and c_phys[c, PHYS_FRICTION] > 0.0:
            fsx, fsy, fsz, energy = _shear_force(c, fn_el, n, rv, energy, ca, dt, acc)
    # 1: a plain contact; 2: a wire junction's correction term (no shear history to hand on).
    # The flag, not c_geo, tells pass 2 which ended contacts carry history: the flag moves with
    # its candidate at a refresh, c_geo's rows do not (they are rewritten when a pair touches)
    ca.c_active[c] = 1 if wt > 0.0 else 2
    ca.c_point[c, 0], ca.c_point[c, 1], ca.c_point[c, 2] = cp
    # kn·δ plus the damper's force, which damping_dissipation books: the touch and release steps'
    # change of the spring (fn_sp − kn·δ) is no damper work
    ca.c_fn[c] = fn_el + (fn - fn_sp)
    if wt > 0.0:
        energy += 0.5 * kn * ov * ov
    _apply_contact_force(c, ov, fn, fn_sp, (fsx, fsy, fsz), n, cp, nodes.pos, ca, force, torque)
    gx, gy, gz = c_geo[c, GEO_TURN], c_geo[c, GEO_TURN + 1], c_geo[c, GEO_TURN + 2]
    if wt > 0.0 and (gx != 0.0 or gy != 0.0 or gz != 0.0):
        # the weight's gradient: the couple −½k₀δ²·∂w/∂θ_A on A, its opposite on B (k₀ = kn/w)
        e0 = 0.5 * c_phys[c, PHYS_KN] * ov * ov
        ia = ca.c_nodes[c, NODES_A]
        ib = ca.c_nodes[c, NODES_B]
        torque[ia, 0] -= e0 * gx
        torque[ia, 1] -= e0 * gy
        torque[ia, 2] -= e0 * gz
        torque[ib, 0] += e0 * gx
        torque[ib, 1] += e0 * gy
        torque[ib, 2] += e0 * gz
    return energy


#: the fields of :class:`ContactArrays` that the block passes (:func:`_block_range` and the kernels it
#: inlines) read, by the same names: the parallel chunks' parfor (:func:`_chunked_blocks`) passes each
#: array of a namedtuple separately and rebuilds the tuple, and carrying all of ContactArrays there
#: made its lowering 2.4× longer (cold: 20.7 s against 8.5 s with these fields)
_BlockArrays = namedtuple("_BlockArrays", [
    "cand", "c_phys", "c_shear", "c_active", "c_point", "c_overlap", "c_fn", "c_damp", "c_nodes",
    "c_w", "c_geo", "c_gap0", "c_list", "ee_ptr", "ee_pos", "ee_ok", "node_radius", "vert_node",
    "vert_nbr_ptr", "vert_nbr", "vert_wire", "vert_turn_ptr", "vert_turn_face", "vert_turn_coef", "edge_nodes",
    "edge_radius", "edge_faces",
    "edge_inward", "edge_third", "body_master", "face_nodes", "face_edges", "face_flat_sign", "face_edge_slot",
    "face_normal",
    "inv_mass", "node_disp", "node_omega", "body_disp", "blk_ptr", "blk_bodies", "blk_min",
    "blk_order", "skip_sorted", "blk_live", "blk_active", "blk_eval", "blk_lim", "body_unbonded"])


@njit(inline="always", **NJ_NO_NRT)
def _release(c, ca, friction, acc):
    """End candidate c's contact if it held one: adds the released shear energy to the dissipated
    ``acc[ACC_DISSIPATED]`` and clears the row. Rows that were not touching hold zeros already (the
    invariant that spares the stores: inactive ⇒ no shear, no force), and add nothing: adding their
    0 to ``acc`` row by row chained the force pass through memory."""
    c_shear, c_phys = ca.c_shear, ca.c_phys
    if not ca.c_active[c]:
        return
    e = 0.0
    if friction and c_phys[c, PHYS_KS] > 0.0:
        e = 0.5 * (c_shear[c, 0] ** 2 + c_shear[c, 1] ** 2 + c_shear[c, 2] ** 2) / c_phys[c, PHYS_KS]
    acc[ACC_DISSIPATED] += e
    ca.c_active[c] = 0
    ca.c_fn[c] = 0.0
    c_shear[c, 0] = 0.0
    c_shear[c, 1] = 0.0
    c_shear[c, 2] = 0.0


@njit(inline="always", **NJ_NO_NRT)
def _block_bound(body_disp, A, B):
    """The skip limit of body pair (A, B): the smaller of d_A + d_B and |T_A − T_B| + r_A + r_B (the
    bodies' approach bound, see the module docstring) with a rounding allowance."""
    reach_ab = min(body_disp[A, DISP_MAX] + body_disp[B, DISP_MAX],
                   math.sqrt((body_disp[A, DISP_SHIFT] - body_disp[B, DISP_SHIFT]) ** 2
                             + (body_disp[A, DISP_SHIFT + 1] - body_disp[B, DISP_SHIFT + 1]) ** 2
                             + (body_disp[A, DISP_SHIFT + 2] - body_disp[B, DISP_SHIFT + 2]) ** 2)
                   + body_disp[A, DISP_SPREAD] + body_disp[B, DISP_SPREAD])
    return reach_ab * (1.0 + 1e-9) + 1e-15


@njit(inline="always", **NJ_NO_NRT)
def _prefetch_next_block(k, k1, ca):
    """Prefetch: the rows of block k + 1 (if below ``k1``) that held a contact at the last step most
    likely hold one now: their physics and history lines are fetched while block k is worked on."""
    if k + 1 < k1 and ca.blk_active[k + 1]:
        for c in range(ca.blk_ptr[k + 1], ca.blk_ptr[k + 2]):
            if ca.c_active[c]:
                prefetch(ca.c_phys, c, False)
                prefetch(ca.c_shear, c, True)
                prefetch(ca.c_point, c, True)
                prefetch(ca.c_fn, c, True)


@njit(inline="always", **NJ_NO_NRT)
def _skip_block(k, ca, friction, acc):
    """Skip: block k, no pair of whose body pair can touch, skipped whole. Its rows' overlaps are
    cleared once, when it stops being live; only contacts that held until the last step end
    (:func:`_release`, into ``acc``)."""
    c0 = ca.blk_ptr[k]
    c1 = ca.blk_ptr[k + 1]
    if ca.blk_live[k]:
        for c in range(c0, c1):
            ca.c_overlap[c] = 0.0
        ca.blk_live[k] = 0
    if ca.blk_active[k]:
        for c in range(c0, c1):
            _release(c, ca, friction, acc)
        ca.blk_active[k] = 0
    ca.blk_eval[k] = 0


@njit(inline="always", **NJ_NO_NRT)
def _geometry_pass(k, lim, pos, ca):
    """Geometry (pass 1) of block k at the body bound ``lim`` (positions ``pos``): the narrowphase of
    every row that cannot be skipped into its ``c_overlap`` and ``c_geo`` rows. Lists the rows the next passes must see in ``ca.c_list[c0:c0 +
    m]`` (c0 the block's first row) and returns (m, rows evaluated, rows touching).

    The rows are read by increasing skip distance (blk_order, skip_sorted: the rows the body bound
    skips, from position j_end on, are never read), the edge–edge rows first: each leaves its
    decision in ee_ok at its position, where the vertex weights of the vertex–edge rows look it up
    (ee_ptr, ee_pos, see narrowphase.crossing_weight; a row skipped here cannot touch: not ok). The
    rows that passes 2 and 3 must see, those evaluated and those skipped that held a contact at the
    last step (which end now), are listed; the other rows neither touch nor held a contact (their
    overlap is 0 already: only a touching row, which is then active, has a non-zero one), and those
    passes would do nothing with them."""
    cand, c_active, c_overlap, c_list, blk_order, c_geo = (ca.cand, ca.c_active, ca.c_overlap, ca.c_list,
                                                           ca.blk_order, ca.c_geo)
    c0 = ca.blk_ptr[k]
    c1 = ca.blk_ptr[k + 1]
    A = ca.blk_bodies[k, 0]
    B = ca.blk_bodies[k, 1]
    # the feature test can skip a row only if its reach, at least the two bodies' smallest
    # displacements, stays under the body bound that the row's gap (≤ skip0) did not exceed
    feature_test = (ca.body_disp[A, DISP_MIN] + ca.body_disp[B, DISP_MIN]) * (1.0 + 1e-9) + 1e-15 < lim
    m = 0
    n_held = 0
    n_eval = 0
    n_touch = 0
    j_end = c0
    while j_end < c1 and not ca.skip_sorted[j_end] > lim:
        j_end += 1
    for edges_first in (True, False):
        for j in range(c0, j_end):
            c = blk_order[j]
            kind = cand[c, CAND_KIND]
            if (kind == EE) != edges_first:
                continue
            if c_active[c]:
                n_held += 1
            if feature_test:
                reach = (_feature_disp(_SIDE_A[kind], cand[c, CAND_FEATURE_A], ca)
                         + _feature_disp(_SIDE_B[kind], cand[c, CAND_FEATURE_B], ca))
                if ca.c_gap0[c] > reach * (1.0 + 1e-9) + 1e-15:
                    ca.ee_ok[j] = 0
                    if c_active[c]:
                        c_overlap[c] = 0.0
                        c_list[c0 + m] = c
                        m += 1
                    continue
            n_eval += 1
            # the narrowphase into the row's c_overlap and c_geo (inlined here: an out-of-line call
            # measured slower, 5.9 against 9.7 ms for pass 1 of the 512 rigid settling cubes)
            ok, ov, nx, ny, nz, cx, cy, cz, wt = pair_geometry(
                kind, cand[c, CAND_FEATURE_A], cand[c, CAND_FEATURE_B], pos, ca, c, j, j_end)
            c_overlap[c] = ov if ok else 0.0
            if ok:
                n_touch += 1
                c_geo[c, GEO_NORMAL], c_geo[c, GEO_NORMAL + 1], c_geo[c, GEO_NORMAL + 2] = nx, ny, nz
                c_geo[c, GEO_POINT], c_geo[c, GEO_POINT + 1], c_geo[c, GEO_POINT + 2] = cx, cy, cz
                c_geo[c, GEO_WEIGHT] = wt
            c_list[c0 + m] = c
            m += 1
    ca.blk_eval[k] = n_eval
    if n_held < ca.blk_active[k]:
        # a contact of the last step among the rows skipped by the body bound: it ends
        for jj in range(j_end, c1):
            c = blk_order[jj]
            if c_active[c]:
                c_overlap[c] = 0.0
                c_list[c0 + m] = c
                m += 1
    return m, n_eval, n_touch


@njit(inline="always", **NJ_NO_NRT)
def _into_row_order(c_list, c0, m):
    """Order: the listed rows ``c_list[c0:c0 + m]`` into row order (insertion sort: a block lists a
    few rows), so that the order of evaluation changes no sum."""
    for a in range(c0 + 1, c0 + m):
        c = c_list[a]
        b = a - 1
        while b >= c0 and c_list[b] > c:
            c_list[b + 1] = c_list[b]
            b -= 1
        c_list[b + 1] = c


@njit(inline="always", **NJ_NO_NRT)
def _hand_over(c0, m, ca):
    """History hand-over (pass 2) among the listed rows ``ca.c_list[c0:c0 + m]``: each new contact
    (touching, not active, a plain contact) takes the shear force of the nearest listed contact that
    stopped touching, within twice its node radius; that one's row is cleared."""
    c_list, c_active, c_overlap, c_point, c_geo, c_shear = (ca.c_list, ca.c_active, ca.c_overlap, ca.c_point,
                                                             ca.c_geo, ca.c_shear)
    for j in range(c0, c0 + m):
        c = c_list[j]
        if not (c_overlap[c] > 0.0 and not c_active[c] and c_geo[c, GEO_WEIGHT] > 0.0):
            continue
        best = -1
        best_d = (2.0 * ca.node_radius[ca.c_nodes[c, NODES_A]]) ** 2
        for jd in range(c0, c0 + m):
            d = c_list[jd]
            if c_active[d] == 1 and c_overlap[d] <= 0.0:
                dd = ((c_point[d, 0] - c_geo[c, GEO_POINT]) ** 2
                      + (c_point[d, 1] - c_geo[c, GEO_POINT + 1]) ** 2
                      + (c_point[d, 2] - c_geo[c, GEO_POINT + 2]) ** 2)
                if dd < best_d:
                    best_d = dd
                    best = d
        if best >= 0:
            c_shear[c, 0] = c_shear[best, 0]
            c_shear[c, 1] = c_shear[best, 1]
            c_shear[c, 2] = c_shear[best, 2]
            c_active[best] = 0          # its history is taken (and its row cleared)
            ca.c_fn[best] = 0.0
            c_shear[best, 0] = 0.0
            c_shear[best, 1] = 0.0
            c_shear[best, 2] = 0.0


@njit(**NJ_NO_NRT)
def _block_range(k0, k1, nodes, ca, dt, friction, force, torque, acc):
    """The passes of :func:`contact_forces`, block by block, for the blocks k0 … k1 − 1 (one body
    pair's rows stay in cache from their geometry to their forces): skip (a block its body bound
    rules out), geometry (pass 1: every candidate that cannot be skipped), order (the listed rows
    into row order), history hand-over (pass 2: the friction history of contacts that moved to a
    neighbouring feature pair) and forces (pass 3: added into ``force``/``torque``, the dissipation
    into ``acc[ACC_DISSIPATED]``).

    ``nodes``: the :class:`NodeArrays` (positions, velocities, spins; its own ``force``/``torque``
    are not read here: the caller passes the buffers to add into), ``ca``: the contact arrays the
    passes read (a ``_BlockArrays``: those fields of :class:`ContactArrays`), ``dt`` the time step, ``friction`` whether shear forces are on. Each
    block's passes read and write only that block's rows (and pass 3 the nodes' forces, which
    passes 1 and 2 do not read). Returns (elastic energy, rows evaluated, rows touching)."""
    n_eval = 0
    n_touch = 0
    energy = 0.0
    for k in range(k0, k1):
        _prefetch_next_block(k, k1, ca)
        lim = ca.blk_lim[k]            # the block's body bound at this step (contact_forces' cost loop)
        if ca.blk_min[k] > lim:
            _skip_block(k, ca, friction, acc)
            continue
        ca.blk_live[k] = 1
        m, ne, nt = _geometry_pass(k, lim, nodes.pos, ca)
        n_eval += ne
        n_touch += nt
        c0 = ca.blk_ptr[k]
        _into_row_order(ca.c_list, c0, m)
        if friction:
            _hand_over(c0, m, ca)
        # forces (pass 3) of the touching listed rows, and the end of the contacts that stopped touching
        held = 0
        for j in range(c0, c0 + m):
            c = ca.c_list[j]
            ov = ca.c_overlap[c]
            if ov <= 0.0:
                _release(c, ca, friction, acc)
                continue
            energy = _contact_force(c, ov, energy, nodes, ca, dt, friction, force, torque, acc)
            held += 1
        ca.blk_active[k] = held
    return energy, n_eval, n_touch


@njit(parallel=True, **NJ_NO_NRT)
def _chunked_blocks(nodes, blk, dt, friction, chunk_acc, chunk_blocks, chunk_force, chunk_torque):
    """:func:`_block_range` in ``chunk_acc.shape[0]`` chunks of blocks on Numba's threads (chunk ch:
    the blocks ``chunk_blocks[ch]`` … ``chunk_blocks[ch + 1]`` − 1; ``nodes``, ``blk``, ``dt``,
    ``friction`` as there; the other arguments the :class:`ContactArrays` fields of those names).
    Chunk 0 adds into ``nodes.force``/``nodes.torque``, chunk ch > 0 into its own zeroed
    ``chunk_force[ch − 1]``/``chunk_torque[ch − 1]``; chunk ch leaves (elastic energy, dissipation,
    rows evaluated, rows touching) in ``chunk_acc[ch]``. The caller adds them up in chunk order, so
    the result depends on the number of chunks, never on the number of threads or on which thread
    ran which chunk."""
    force, torque = nodes.force, nodes.torque
    n_chunks = chunk_acc.shape[0]
    for ch in prange(n_chunks):
        k0 = chunk_blocks[ch]
        k1 = chunk_blocks[ch + 1]
        chunk_acc[ch, CONTACT_CHUNK_DISSIPATED] = 0.0
        f = force if ch == 0 else chunk_force[ch - 1]
        t = torque if ch == 0 else chunk_torque[ch - 1]
        e, ne, nt = _block_range(k0, k1, nodes, blk, dt, friction, f, t, chunk_acc[ch])
        chunk_acc[ch, CONTACT_CHUNK_ENERGY] = e
        chunk_acc[ch, CONTACT_CHUNK_EVALUATED] = ne
        chunk_acc[ch, CONTACT_CHUNK_TOUCHING] = nt


#: the fields of :class:`ContactArrays` that the prologue's range kernels read, by the same names:
#: a parfor that carries the whole ContactArrays and NodeArrays into its body compiles far longer
#: (``_frames_in_chunks`` alone, cold: 2.9 s with these arrays, 31.9 s with the two namedtuples)
_FrameArrays = namedtuple("_FrameArrays", ["body_frames", "body_master", "edge_nodes", "edge_faces", "edge_third",
                                           "face_nodes", "body_framed_edge_ptr", "body_framed_edge", "body_face_ptr",
                                           "body_face", "edge_inward_body", "face_normal_body", "edge_inward",
                                           "face_normal"])
_DisplacementArrays = namedtuple("_DisplacementArrays", ["ref_pos", "node_disp", "node_body", "body_disp",
                                                         "body_frames", "rigid_masters", "node_omega"])


@njit(**NJ_NO_NRT)
def _frames_of_bodies(b0, b1, pos, quat, fr):
    """This step's surface frames (``fr.edge_inward``, ``fr.face_normal``) of the bodies b0 … b1 − 1
    flagged in ``fr.body_frames``, from the positions ``pos`` and orientations ``quat`` (a rigid
    body's turned from its body-frame ones, see the module docstring); ``fr`` a ``_FrameArrays``
    (those fields of :class:`ContactArrays`). Each body writes only the rows of its own edges and
    pfacets."""
    for b in range(b0, b1):
        if not fr.body_frames[b]:
            continue
        if fr.body_master[b] >= 0:
            rigid_surface_frames_of_body(b, quat[fr.body_master[b]], fr.body_framed_edge_ptr, fr.body_framed_edge,
                                         fr.body_face_ptr, fr.body_face, fr.edge_inward_body, fr.face_normal_body,
                                         fr.edge_inward, fr.face_normal)
        else:
            surface_frames_of_body(b, pos, fr.edge_nodes, fr.edge_faces, fr.edge_third, fr.face_nodes,
                                   fr.body_framed_edge_ptr, fr.body_framed_edge, fr.body_face_ptr, fr.body_face,
                                   fr.edge_inward, fr.face_normal)


@njit(parallel=True, **NJ_NO_NRT)
def _frames_in_chunks(n_chunks, pos, quat, fr):
    """:func:`_frames_of_bodies` in ``n_chunks`` equal ranges of bodies on Numba's threads (the
    same frames to the bit: each body's are computed alone)."""
    nb = fr.body_frames.shape[0]
    for ch in prange(n_chunks):
        _frames_of_bodies(nb * ch // n_chunks, nb * (ch + 1) // n_chunks, pos, quat, fr)


@njit(**NJ_NO_NRT)
def _displacements_range(i0, i1, b0, b1, pos, quat, angmom, inertia, da):
    """The prologue of :func:`contact_forces` for the nodes i0 … i1 − 1 and the bodies b0 … b1 − 1
    (every node of those bodies among those nodes, and no other body's), from the nodes' positions,
    orientations, angular momenta and inertias into ``da`` (a ``_DisplacementArrays``: those fields
    of :class:`ContactArrays`): each node's displacement since the refresh (``node_disp``), each
    body's ``body_disp`` row, its ``body_frames`` flag cleared, and the angular velocity of each
    rigid master among the nodes (``node_omega``)."""
    ref_pos, node_disp, node_body, body_disp = da.ref_pos, da.node_disp, da.node_body, da.body_disp
    rigid_masters, node_omega = da.rigid_masters, da.node_omega
    for b in range(b0, b1):
        body_disp[b, DISP_MAX] = 0.0
        for k in range(3):
            body_disp[b, DISP_SHIFT + k] = math.inf
            body_disp[b, DISP_SHIFT_HI + k] = -math.inf
        body_disp[b, DISP_SPREAD] = 0.0
        body_disp[b, DISP_MIN] = math.inf
    for i in range(i0, i1):
        ux = pos[i, 0] - ref_pos[i, 0]
        uy = pos[i, 1] - ref_pos[i, 1]
        uz = pos[i, 2] - ref_pos[i, 2]
        d = math.sqrt(ux * ux + uy * uy + uz * uz)
        node_disp[i] = d
        b = node_body[i]
        if b >= 0:
            if d > body_disp[b, DISP_MAX]:
                body_disp[b, DISP_MAX] = d
            if d < body_disp[b, DISP_MIN]:
                body_disp[b, DISP_MIN] = d
            body_disp[b, DISP_SHIFT] = min(body_disp[b, DISP_SHIFT], ux)
            body_disp[b, DISP_SHIFT + 1] = min(body_disp[b, DISP_SHIFT + 1], uy)
            body_disp[b, DISP_SHIFT + 2] = min(body_disp[b, DISP_SHIFT + 2], uz)
            body_disp[b, DISP_SHIFT_HI] = max(body_disp[b, DISP_SHIFT_HI], ux)
            body_disp[b, DISP_SHIFT_HI + 1] = max(body_disp[b, DISP_SHIFT_HI + 1], uy)
            body_disp[b, DISP_SHIFT_HI + 2] = max(body_disp[b, DISP_SHIFT_HI + 2], uz)
    # each body's common shift T (middle of its displacements' box) and the largest deviation r of
    # a node's displacement from it: nodes of A and B approach each other by at most
    # |T_A − T_B| + r_A + r_B (a stack creeping down together: far less than d_A + d_B)
    for b in range(b0, b1):
        if body_disp[b, DISP_SHIFT] > body_disp[b, DISP_SHIFT_HI]:       # no nodes
            for k in range(DISP_SHIFT, DISP_SPREAD):
                body_disp[b, k] = 0.0
            body_disp[b, DISP_MIN] = 0.0
            continue
        for k in range(3):
            body_disp[b, DISP_SHIFT + k] = 0.5 * (body_disp[b, DISP_SHIFT + k] + body_disp[b, DISP_SHIFT_HI + k])
    for i in range(i0, i1):
        b = node_body[i]
        if b >= 0:
            r = math.sqrt((pos[i, 0] - ref_pos[i, 0] - body_disp[b, DISP_SHIFT]) ** 2
                          + (pos[i, 1] - ref_pos[i, 1] - body_disp[b, DISP_SHIFT + 1]) ** 2
                          + (pos[i, 2] - ref_pos[i, 2] - body_disp[b, DISP_SHIFT + 2]) ** 2)
            if r > body_disp[b, DISP_SPREAD]:
                body_disp[b, DISP_SPREAD] = r
    # which blocks are visited this step, and so which bodies need this step's surface frames (set
    # by the block loop)
    for b in range(b0, b1):
        da.body_frames[b] = 0
    # angular velocity of each rigid body, for the contact-point velocities of its surface nodes
    for k in range(np.searchsorted(rigid_masters, i0), np.searchsorted(rigid_masters, i1)):
        j = rigid_masters[k]
        q = quat[j]
        node_omega[j, 0], node_omega[j, 1], node_omega[j, 2] = angular_velocity_xyz(
            q[0], q[1], q[2], q[3], angmom[j, 0], angmom[j, 1], angmom[j, 2], inertia[j, 0], inertia[j, 1],
            inertia[j, 2])


@njit(parallel=True, **NJ_NO_NRT)
def _displacements_in_chunks(node_split, body_split, pos, quat, angmom, inertia, da):
    """:func:`_displacements_range` in the node ranges ``node_split`` and their bodies'
    ranges ``body_split`` (:func:`prism.parallel.body_ranges`) on Numba's threads: each
    body's values from its nodes in node order, the serial ones to the bit."""
    for ch in prange(node_split.shape[0] - 1):
        _displacements_range(node_split[ch], node_split[ch + 1], body_split[ch], body_split[ch + 1], pos, quat,
                             angmom, inertia, da)


@njit(**NJ_NO_NRT)
def damping_dissipation(ca, vel, dt, acc):
    """Add to ``acc[ACC_DISSIPATED]`` the energy the contact dampers removed in the step just ended
    (``ca`` the :class:`ContactArrays`, ``vel`` the nodes' velocities, ``dt`` the step); called after
    its second kick, with the whole-step velocities v(n).

    The damper force f_d = fn − kn·δ of the force evaluation at step n (``c_fn`` minus the spring)
    acts on the core points in two half kicks: v(n−½) → v(n) and, in the next step, v(n) → v(n+½).
    A force takes in a kick its impulse times the mean of the velocities before and after, so with
    the powers q = f_d·v_d(n) (v_d: the core points' normal separation velocity) and q_h =
    f_d·v_d(n−½) (the kernel's ``c_damp``), the first kick takes ¼dt·(q_h + q), booked now; the
    next kick, whose velocity change is that of this one (the same forces; loads and local damping
    aside), takes ¼dt'·(2q + (dt'/dt)(q − q_h)) at the next step's dt', booked after it from
    ``damp_pending`` = (Σq, Σ(q − q_h)/dt): every sample of the balance holds exactly the work done
    by then (slots ``DAMP_*``). ``damp_pending[DAMP_ON]`` = 0 (no damped material) skips the loop."""
    p = ca.damp_pending
    if p[DAMP_ON] == 0.0:
        return
    q = 0.0
    qh = 0.0
    for k in range(ca.blk_ptr.shape[0] - 1):
        if not ca.blk_active[k]:
            continue
        for c in range(ca.blk_ptr[k], ca.blk_ptr[k + 1]):
            if ca.c_active[c] != 1 or not ca.c_phys[c, PHYS_ZETA] > 0.0:
                continue
            fd = ca.c_fn[c] - ca.c_phys[c, PHYS_KN] * ca.c_overlap[c]
            if fd == 0.0:
                continue
            nx, ny, nz = ca.c_geo[c, GEO_NORMAL], ca.c_geo[c, GEO_NORMAL + 1], ca.c_geo[c, GEO_NORMAL + 2]
            vd = 0.0
            for m in range(6):
                i = ca.c_nodes[c, m]
                if i >= 0:
                    w = ca.c_w[c, m] if m >= NODES_B else -ca.c_w[c, m]
                    vd += w * (vel[i, 0] * nx + vel[i, 1] * ny + vel[i, 2] * nz)
            q += fd * vd
            qh += ca.c_damp[c]
    acc[ACC_DISSIPATED] -= 0.25 * dt * (2.0 * p[DAMP_POWER] + dt * p[DAMP_POWER_RATE]) + 0.25 * dt * (qh + q)
    p[DAMP_POWER] = q
    p[DAMP_POWER_RATE] = (q - qh) / dt


@njit(**NJ_NO_NRT)
def damping_pending(ca):
    """Set ``ca.damp_pending`` (``ca`` the :class:`ContactArrays`) for the forces of an evaluation
    outside the time loop, at whole-step velocities (``c_damp`` then holds f_d·v_d(n)): the next kick
    takes ½dt·Σ c_damp."""
    p = ca.damp_pending
    if p[DAMP_ON] == 0.0:
        return
    q = 0.0
    for k in range(ca.blk_ptr.shape[0] - 1):
        if not ca.blk_active[k]:
            continue
        for c in range(ca.blk_ptr[k], ca.blk_ptr[k + 1]):
            if ca.c_active[c] == 1 and ca.c_phys[c, PHYS_ZETA] > 0.0:
                q += ca.c_damp[c]
    p[DAMP_POWER] = q
    p[DAMP_POWER_RATE] = 0.0


@njit(**NJ_NO_NRT)
def add_chunk_buffers(i0, i1, chunk_force, chunk_torque, n_buffers, force, torque):
    """Add the first ``n_buffers`` parallel chunks' force/torque buffers (chunks 1 …, see
    :func:`contact_forces`) into ``force``/``torque`` for the nodes i0 … i1 − 1, in chunk order, and
    zero them."""
    for i in range(i0, i1):
        for ch in range(n_buffers):
            for k in range(3):
                force[i, k] += chunk_force[ch, i, k]
                torque[i, k] += chunk_torque[ch, i, k]
                chunk_force[ch, i, k] = 0.0
                chunk_torque[ch, i, k] = 0.0


@njit(inline="always", **NJ_NO_NRT)
def _block_bounds(ca):
    """Each block's body bound at this step (``ca.blk_lim``), the bodies whose frames the visited
    blocks read flagged (``ca.body_frames``), and the running cost of the blocks (``ca.blk_cost``,
    by which the parallel chunks split them: a visited block costs about in proportion to the rows
    it evaluated at the last step). Returns the total cost."""
    cost = 0.0
    for k in range(ca.blk_ptr.shape[0] - 1):
        A = ca.blk_bodies[k, 0]
        B = ca.blk_bodies[k, 1]
        lim = _block_bound(ca.body_disp, A, B)
        ca.blk_lim[k] = lim
        cost += 1.0
        if not ca.blk_min[k] > lim:
            ca.body_frames[A] = 1
            ca.body_frames[B] = 1
            cost += CHUNK_COST_PER_ROW * ca.blk_eval[k]
        ca.blk_cost[k] = cost
    return cost


@njit(inline="always", **NJ_NO_NRT)
def _chunked_sums(nodes, ca, blk, dt, friction, acc, node_split, cost):
    """The block passes (on ``blk``, the ``_BlockArrays`` of ``ca``) in ``ca.chunk_acc.shape[0]``
    chunks of about equal estimated cost (``cost`` the blocks' total, ``ca.blk_cost`` cumulative) on the threads (:func:`_chunked_blocks`), and the
    chunks' sums in chunk order (the same result on any number of threads): dissipation into
    ``acc``, the buffers into ``nodes.force``/``nodes.torque`` unless the node ranges
    ``node_split`` add them. Returns (elastic energy, rows evaluated, rows touching)."""
    n_chunks = ca.chunk_acc.shape[0]
    nb = ca.blk_ptr.shape[0] - 1
    ca.chunk_blocks[0] = 0
    for ch in range(1, n_chunks):
        ca.chunk_blocks[ch] = np.searchsorted(ca.blk_cost, cost * ch / n_chunks, side="right")
    ca.chunk_blocks[n_chunks] = nb
    _chunked_blocks(nodes, blk, dt, friction, ca.chunk_acc, ca.chunk_blocks, ca.chunk_force, ca.chunk_torque)
    energy = 0.0
    n_eval = 0
    n_touch = 0
    for ch in range(n_chunks):
        energy += ca.chunk_acc[ch, CONTACT_CHUNK_ENERGY]
        acc[ACC_DISSIPATED] += ca.chunk_acc[ch, CONTACT_CHUNK_DISSIPATED]
        n_eval += int(ca.chunk_acc[ch, CONTACT_CHUNK_EVALUATED])
        n_touch += int(ca.chunk_acc[ch, CONTACT_CHUNK_TOUCHING])
    if node_split.shape[0] <= 2:
        add_chunk_buffers(np.int64(0), nodes.force.shape[0], ca.chunk_force, ca.chunk_torque, n_chunks - 1,
                          nodes.force, nodes.torque)
    return energy, n_eval, n_touch


@njit(**NJ_NO_NRT)
def contact_forces(nodes, ca, dt, friction, acc, node_split, body_split):
    """Add all contact forces and moments of the candidates (the rows of the blocks ``ca.blk_ptr``)
    to ``nodes.force`` and ``nodes.torque``; the module docstring ("The kernel") describes the skip
    bounds, the frames and the chunks.

    ``nodes``: the :class:`prism.node_arrays.NodeArrays` (positions, velocities, spins, masters;
    the force buffers); ``ca``: the contact arrays (:class:`prism.contact.kernel_arrays.ContactArrays`,
    from ``ContactEngine.kernel_args()``: candidates, their physics ``c_phys`` (:func:`contact_physics`)
    and history ``c_active``, ``c_shear``, ``c_point``, the blocks, the work arrays); ``dt`` the time
    step; ``friction`` whether shear forces are on; ``acc`` the running totals (dissipation, viscous
    and friction slip, into ``acc[ACC_DISSIPATED]``); ``node_split`` (C' + 1,) and ``body_split``:
    the node ranges of the time loop's node loops (:func:`prism.parallel.node_chunk_split`) and
    their bodies' ranges (:func:`prism.parallel.body_ranges`). Returns (elastic energy [J], number
    of touching contacts); ``ca.stale`` gets this step's count of rows evaluated."""
    pos, quat = nodes.pos, nodes.quat
    da = _DisplacementArrays(ca.ref_pos, ca.node_disp, ca.node_body, ca.body_disp, ca.body_frames, ca.rigid_masters,
                             ca.node_omega)
    if body_split.shape[0] > 2:
        _displacements_in_chunks(node_split, body_split, pos, quat, nodes.angmom, nodes.inertia, da)
    else:
        _displacements_range(np.int64(0), pos.shape[0], np.int64(0), ca.body_disp.shape[0], pos, quat, nodes.angmom,
                             nodes.inertia, da)
    cost = _block_bounds(ca)
    n_chunks = ca.chunk_acc.shape[0]
    fr = _FrameArrays(ca.body_frames, ca.body_master, ca.edge_nodes, ca.edge_faces, ca.edge_third, ca.face_nodes,
                      ca.body_framed_edge_ptr, ca.body_framed_edge, ca.body_face_ptr, ca.body_face,
                      ca.edge_inward_body, ca.face_normal_body, ca.edge_inward, ca.face_normal)
    if n_chunks > 1:
        _frames_in_chunks(n_chunks, pos, quat, fr)
    else:
        _frames_of_bodies(np.int64(0), ca.body_frames.shape[0], pos, quat, fr)
    blk = _BlockArrays(ca.cand, ca.c_phys, ca.c_shear, ca.c_active, ca.c_point, ca.c_overlap, ca.c_fn, ca.c_damp,
                       ca.c_nodes, ca.c_w, ca.c_geo, ca.c_gap0, ca.c_list, ca.ee_ptr, ca.ee_pos,
                       ca.ee_ok, ca.node_radius, ca.vert_node, ca.vert_nbr_ptr, ca.vert_nbr,
                       ca.vert_wire, ca.vert_turn_ptr, ca.vert_turn_face, ca.vert_turn_coef, ca.edge_nodes,
                       ca.edge_radius, ca.edge_faces, ca.edge_inward,
                       ca.edge_third, ca.body_master, ca.face_nodes, ca.face_edges, ca.face_flat_sign,
                       ca.face_edge_slot, ca.face_normal, ca.inv_mass, ca.node_disp, ca.node_omega, ca.body_disp,
                       ca.blk_ptr, ca.blk_bodies, ca.blk_min, ca.blk_order, ca.skip_sorted,
                       ca.blk_live, ca.blk_active, ca.blk_eval, ca.blk_lim, ca.body_unbonded)
    if n_chunks <= 1:
        # np.int64(0), not 0: a literal 0 makes Numba compile a second copy of a range function for
        # its serial call (Literal[int](0) against the parallel callers' int64): _block_range took
        # ~55 s of a cold compile twice. The same at the other serial calls of range functions
        energy, n_eval, n_touch = _block_range(np.int64(0), ca.blk_ptr.shape[0] - 1, nodes, blk, dt, friction,
                                               nodes.force, nodes.torque, acc)
    else:
        energy, n_eval, n_touch = _chunked_sums(nodes, ca, blk, dt, friction, acc, node_split, cost)
    # staleness of the skip bounds: rows evaluated beyond the count just after the refresh
    if ca.stale[STALE_FIRST] < 0.0:
        ca.stale[STALE_FIRST] = n_eval
    elif n_eval > ca.stale[STALE_FIRST]:
        ca.stale[STALE_EXCESS] += n_eval - ca.stale[STALE_FIRST]
    ca.stale[STALE_NOW] = n_eval
    return energy, n_touch
