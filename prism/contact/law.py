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
``kn δ·c_B`` that put each part where it acts (recomputed from the clip slots in ``c_geo[:, 7:9]``).
Momentum is exact either way; for rigid bodies the force is then the exact gradient (energy
conserved); on a deformable side the couples go to the nodes' spins, exact in force and moment but
not in how the face's nodes share them. The shear force acts at the contact point ``c`` on both
sides, so every node also gets the moment ``(c − x_k) × w_k Fs`` — including on pfacet faces, where
Yade drops it. Total
linear and angular momentum are therefore conserved to round-off, with or without friction. The
contact-point velocity ``Σ w_k (v_k + ω_k × (c − x_k))`` is work-conjugate to that force distribution.

When a contact passes from one feature pair to a neighbouring one (face → edge → vertex → next face),
the new pair takes over the shear force of the pair that stopped touching in the same step, nearest
contact point first: the friction history is carried over.

A contact's weight (``c_geo[:, 6]``, from the narrowphase) is 1, except a wire junction's
inclusion–exclusion term (weight ``1 − n`` ≤ −1, see :mod:`prism.contact.narrowphase`): that one is a
normal spring ``w·kn·δ`` with energy ``w·½kn δ²`` only — no damper, no shear spring, and it neither
takes nor gives friction history (with a negative weight a damper or a Coulomb slider would be an
active element and make energy).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..geometry.rotation import angular_velocity_xyz, rotate_inv_xyz
from ..numba_options import NJ, NJ_NO_NRT
from .slots import (ACC_DISSIPATED, CONTACT_CHUNK_DISSIPATED, CONTACT_CHUNK_ENERGY, CONTACT_CHUNK_EVALUATED,
                    CONTACT_CHUNK_TOUCHING, DISP_MAX, DISP_MIN, DISP_SHIFT, DISP_SHIFT_HI, DISP_SPREAD, GEO_CLIP_A,
                    GEO_CLIP_B, GEO_NORMAL, GEO_POINT, GEO_WEIGHT, STALE_EXCESS, STALE_FIRST, STALE_NOW)
from .narrowphase import EE, ee_clip_terms, pair_geometry, rigid_surface_frames_of_body, surface_frames_of_body
from .prefetch import prefetch

__all__ = ["contact_forces", "contact_physics", "damping_dissipation", "damping_pending", "damping_ratio",
           "restitution_of_damping"]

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
def _feature_disp(ftype, f, node_disp, vert_node, edge_nodes, face_nodes):
    """Largest displacement since the last refresh of the nodes of a feature."""
    if ftype == 0:
        return node_disp[vert_node[f]]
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


@njit(**NJ)
def contact_physics(kind, fa, fb, vert_node, edge_nodes, edge_radius, face_nodes, node_radius,
                    node_material, mat_young, mat_shear_ratio, mat_friction, mat_zeta,
                    body_mass, A, B):
    """(kn, ks, tan φ, ζ) of a candidate from its two features' materials and radii.

    kn = 2·E₁R₁·E₂R₂/(E₁R₁ + E₂R₂) (Yade's rule), ks the same with E·R·(shear ratio),
    φ = min(φ₁, φ₂); the damping ratio ζ = max(ζ₁, ζ₂), that of the smaller restitution e =
    min(e₁, e₂) (``mat_zeta``: each material's :func:`damping_ratio`). The law turns ζ into
    cn = 2ζ√(kn·m) with m the effective mass of the two core points.
    """
    na, ra = _feature_node_radius(_SIDE_A[kind], fa, vert_node, edge_nodes, edge_radius, face_nodes,
                                  node_radius)
    nb, rb = _feature_node_radius(_SIDE_B[kind], fb, vert_node, edge_nodes, edge_radius, face_nodes,
                                  node_radius)
    ma = node_material[na]
    mb = node_material[nb]
    ea = mat_young[ma] * ra
    eb = mat_young[mb] * rb
    kn = 2.0 * ea * eb / (ea + eb)
    sa = ea * mat_shear_ratio[ma]
    sb = eb * mat_shear_ratio[mb]
    ks = 2.0 * sa * sb / (sa + sb) if sa + sb > 0.0 else 0.0
    mu = math.tan(min(mat_friction[ma], mat_friction[mb]))
    return kn, ks, mu, max(mat_zeta[ma], mat_zeta[mb])


@njit(inline="always", **NJ)
def _point_velocity(nodes, w, cx, cy, cz, pos, vel, quat, angmom, inertia, aspherical, node_master, node_omega):
    """Velocity Σ w_k (v_k + ω_k × (c − x_k)) of the contact point c carried by ``nodes``; a rigid
    particle's surface node reads its master's ω from ``node_omega`` (computed once per step)."""
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for k in range(3):
        i = nodes[k]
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
def _core_normal_velocity(nodes, w, nx, ny, nz, pos, vel, quat, inertia, inv_mass, node_master):
    """n·Σ w_k v_k, the normal velocity of one side's core point, and that point's inverse effective
    mass along n: Σ w_k²/m_k over deformable nodes; on a rigid side (Σ w_k)²/M + (r × n)·I⁻¹·(r × n),
    r = Σ w_k (x_k − X) from the master X, since the force w_k·f·n on its surface nodes reaches the
    master as the force (Σ w_k)·f·n and the moment r × f·n. A held node or body counts as
    infinitely heavy (``inv_mass`` 0)."""
    v = 0.0
    im = 0.0
    j = node_master[nodes[0]]
    sw = 0.0
    rx = 0.0
    ry = 0.0
    rz = 0.0
    for k in range(3):
        i = nodes[k]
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
    if j >= 0 and inv_mass[nodes[0]] > 0.0:
        q = quat[j]
        bx, by, bz = rotate_inv_xyz(q[0], q[1], q[2], q[3], ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx)
        im += sw * sw * inv_mass[nodes[0]] + bx * bx / inertia[j, 0] + by * by / inertia[j, 1] + bz * bz / inertia[j, 2]
    return v, im


@njit(inline="always", **NJ_NO_NRT)
def _candidate_geometry(c, cand, pos, node_radius, vert_node, vert_nbr_ptr, vert_nbr, vert_wire,
                        edge_nodes, edge_radius, edge_faces, edge_inward, face_nodes, face_edges, face_flat_sign,
                        face_edge_slot, face_normal, c_nodes, c_w, c_geo, c_overlap, ee_ptr, ee_pos, ee_ok, at,
                        visited_end):
    """The narrowphase of candidate c into its rows of ``c_overlap`` and ``c_geo`` (1 if touching).
    Inlined into the candidate loop: an out-of-line call measured slower there (5.9 against 9.7 ms
    for pass 1 of the 512 rigid settling cubes, alternating rounds)."""
    ok, ov, nx, ny, nz, cx, cy, cz, wt = pair_geometry(
        cand[c, 0], cand[c, 1], cand[c, 2], pos, node_radius, vert_node, vert_nbr_ptr, vert_nbr, vert_wire,
        edge_nodes, edge_radius, edge_faces, edge_inward, face_nodes, face_edges, face_flat_sign,
        face_edge_slot, face_normal, c_nodes, c_w, c_geo, c, ee_ptr, ee_pos, ee_ok, at, visited_end)
    if not ok:
        c_overlap[c] = 0.0
        return 0
    c_overlap[c] = ov
    c_geo[c, GEO_NORMAL] = nx
    c_geo[c, GEO_NORMAL + 1] = ny
    c_geo[c, GEO_NORMAL + 2] = nz
    c_geo[c, GEO_POINT] = cx
    c_geo[c, GEO_POINT + 1] = cy
    c_geo[c, GEO_POINT + 2] = cz
    c_geo[c, GEO_WEIGHT] = wt
    return 1


@njit(inline="always", **NJ_NO_NRT)
def _contact_force(c, ov, energy, pos, vel, quat, angmom, inertia, aspherical, edge_nodes, edge_radius,
                   edge_inward, cand, c_phys, c_shear, c_active, c_point, c_fn, c_damp, c_nodes, c_w,
                   c_geo, inv_mass, node_master, dt, friction, force, torque, acc, node_omega):
    """Force and moments of touching candidate c (overlap ``ov``) onto its nodes; returns ``energy``
    plus its elastic energy. Inlined into the block loop (its one call site): out of line, the call
    passed its 29 arguments as ~200 words on the stack, 10 % of the time of a step of 64 settled
    rigid cubes (perf); inlined, 64 / 512 rigid cubes ran 1.14× / 1.16× and 512 deformable 1.08×
    faster (``benchmarks/ab_trees.py``, medians of the rounds). Keep it at 30 arguments or fewer:
    Python compiles a call with more as ``f(*args)``, which Numba cannot inline."""
    nx, ny, nz = c_geo[c, GEO_NORMAL], c_geo[c, GEO_NORMAL + 1], c_geo[c, GEO_NORMAL + 2]
    cx, cy, cz = c_geo[c, GEO_POINT], c_geo[c, GEO_POINT + 1], c_geo[c, GEO_POINT + 2]
    na = c_nodes[c, 0:3]
    nb = c_nodes[c, 3:6]
    wa = c_w[c, 0:3]
    wb = c_w[c, 3:6]
    kn = c_phys[c, 0]
    fn_el = kn * ov
    fn = fn_el
    fsx = 0.0
    fsy = 0.0
    fsz = 0.0
    wt = c_geo[c, GEO_WEIGHT]
    if wt != 1.0:
        # a wire junction's correction term (negative weight, see the module docstring): normal
        # spring only, no damper and no friction (a negative-weight damper or slider is an
        # active element that makes energy); a shear force it held as a plain contact (the
        # point jumped from the node's region straight into the angle between two wires) is
        # released, its energy counted as dissipated like that of a contact that ends
        fn = wt * fn_el
        energy += wt * 0.5 * kn * ov * ov
        if c_phys[c, 1] > 0.0 and (c_shear[c, 0] != 0.0 or c_shear[c, 1] != 0.0 or c_shear[c, 2] != 0.0):
            acc[ACC_DISSIPATED] += (0.5 * (c_shear[c, 0] ** 2 + c_shear[c, 1] ** 2 + c_shear[c, 2] ** 2)
                                    / c_phys[c, 1])
            c_shear[c, 0] = 0.0
            c_shear[c, 1] = 0.0
            c_shear[c, 2] = 0.0
    elif friction or c_phys[c, 3] > 0.0:
        rvx = rvy = rvz = vn = 0.0
        if friction:
            vax, vay, vaz = _point_velocity(na, wa, cx, cy, cz, pos, vel, quat, angmom, inertia, aspherical,
                                            node_master, node_omega)
            vbx, vby, vbz = _point_velocity(nb, wb, cx, cy, cz, pos, vel, quat, angmom, inertia, aspherical,
                                            node_master, node_omega)
            rvx, rvy, rvz = vbx - vax, vby - vay, vbz - vaz
            vn = rvx * nx + rvy * ny + rvz * nz
        if c_phys[c, 3] > 0.0:
            # the damper's force acts at the core points without moments, so its velocity is theirs
            # (work-conjugate: it only removes energy), cn = 2ζ√(kn·m) with m the effective mass of
            # the two core points along n
            va, ia = _core_normal_velocity(na, wa, nx, ny, nz, pos, vel, quat, inertia, inv_mass, node_master)
            vb, ib = _core_normal_velocity(nb, wb, nx, ny, nz, pos, vel, quat, inertia, inv_mass, node_master)
            vd = vb - va
            im = ia + ib
            cn = 0.0
            if im > 0.0:
                cn = 2.0 * c_phys[c, 3] * math.sqrt(kn / im)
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
            # its power at the half-step velocity, for the booking after the kick (damping_dissipation)
            c_damp[c] = (fn - fn_el) * vd
        if friction and c_phys[c, 2] > 0.0:
            ks = c_phys[c, 1]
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
            cap = c_phys[c, 2] * fn_el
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
            fsx, fsy, fsz = sx, sy, sz
            if ks > 0.0:
                energy += 0.5 * s2 * s2 / ks
    # 1: a plain contact; 2: a wire junction's correction term (no shear history to hand on).
    # The flag, not c_geo, tells pass 2 which ended contacts carry history: the flag moves with
    # its candidate at a refresh, c_geo's rows do not (they are rewritten when a pair touches)
    c_active[c] = 1 if wt == 1.0 else 2
    c_point[c, 0], c_point[c, 1], c_point[c, 2] = cx, cy, cz
    c_fn[c] = fn
    if wt == 1.0:
        energy += 0.5 * kn * ov * ov
    # force on B = fn n + fs; on A the opposite. Normal part at the core points, shear at c.
    fx, fy, fz = fn * nx + fsx, fn * ny + fsy, fn * nz + fsz
    # an edge–edge contact at a clip point: kδ·e more at the core points, and the couples kδ·c_A,
    # kδ·c_B that put each side's force where it acts (exact gradient, see the narrowphase)
    tax = 0.0
    tay = 0.0
    taz = 0.0
    tbx = 0.0
    tby = 0.0
    tbz = 0.0
    if c_geo[c, GEO_CLIP_B] >= 0.0 or c_geo[c, GEO_CLIP_A] >= 0.0:
        fa = cand[c, 1]
        fb = cand[c, 2]
        ex, ey, ez, tax, tay, taz, tbx, tby, tbz = ee_clip_terms(
            pos, edge_nodes, edge_inward, fa, fb, int(c_geo[c, GEO_CLIP_B]), int(c_geo[c, GEO_CLIP_A]), nx, ny, nz,
            edge_radius[fa] + edge_radius[fb] - ov)
        fx += fn_el * ex
        fy += fn_el * ey
        fz += fn_el * ez
        tax, tay, taz = fn_el * tax, fn_el * tay, fn_el * taz
        tbx, tby, tbz = fn_el * tbx, fn_el * tby, fn_el * tbz
    for k in range(3):
        i = nb[k]
        if i >= 0:
            w = wb[k]
            force[i, 0] += w * fx
            force[i, 1] += w * fy
            force[i, 2] += w * fz
            rx, ry, rz = cx - pos[i, 0], cy - pos[i, 1], cz - pos[i, 2]
            torque[i, 0] += w * (ry * fsz - rz * fsy + tbx)
            torque[i, 1] += w * (rz * fsx - rx * fsz + tby)
            torque[i, 2] += w * (rx * fsy - ry * fsx + tbz)
        i = na[k]
        if i >= 0:
            w = wa[k]
            force[i, 0] -= w * fx
            force[i, 1] -= w * fy
            force[i, 2] -= w * fz
            rx, ry, rz = cx - pos[i, 0], cy - pos[i, 1], cz - pos[i, 2]
            torque[i, 0] -= w * (ry * fsz - rz * fsy - tax)
            torque[i, 1] -= w * (rz * fsx - rx * fsz - tay)
            torque[i, 2] -= w * (rx * fsy - ry * fsx - taz)
    return energy


@njit(inline="always", **NJ_NO_NRT)
def _release(c, c_active, c_fn, c_shear, c_phys, friction, acc):
    """End candidate c's contact if it held one: adds the released shear energy to the dissipated
    ``acc[1]`` and clears the row. Rows that were not touching hold zeros already (the invariant
    that spares the stores: inactive ⇒ no shear, no force), and add nothing: adding their 0 to
    ``acc[1]`` row by row chained the force pass through memory."""
    if not c_active[c]:
        return
    e = 0.0
    if friction and c_phys[c, 1] > 0.0:
        e = 0.5 * (c_shear[c, 0] ** 2 + c_shear[c, 1] ** 2 + c_shear[c, 2] ** 2) / c_phys[c, 1]
    acc[ACC_DISSIPATED] += e
    c_active[c] = 0
    c_fn[c] = 0.0
    c_shear[c, 0] = 0.0
    c_shear[c, 1] = 0.0
    c_shear[c, 2] = 0.0


@njit(inline="always", **NJ_NO_NRT)
def _block_bound(body_disp, A, B):
    """The skip limit of body pair (A, B): the smaller of d_A + d_B and |T_A − T_B| + r_A + r_B (the
    bodies' approach bound, see :func:`contact_forces`) with a rounding allowance."""
    reach_ab = min(body_disp[A, DISP_MAX] + body_disp[B, DISP_MAX],
                   math.sqrt((body_disp[A, DISP_SHIFT] - body_disp[B, DISP_SHIFT]) ** 2
                             + (body_disp[A, DISP_SHIFT + 1] - body_disp[B, DISP_SHIFT + 1]) ** 2
                             + (body_disp[A, DISP_SHIFT + 2] - body_disp[B, DISP_SHIFT + 2]) ** 2)
                   + body_disp[A, DISP_SPREAD] + body_disp[B, DISP_SPREAD])
    return reach_ab * (1.0 + 1e-9) + 1e-15


@njit(**NJ_NO_NRT)
def _block_range(k0, k1, pos, vel, quat, angmom, inertia, aspherical, node_radius, vert_node, vert_nbr_ptr, vert_nbr,
                 ee_ptr, vert_wire, edge_nodes, edge_radius, edge_faces, face_nodes, face_edges, face_flat_sign,
                 face_edge_slot, edge_inward, face_normal, cand, c_phys, c_shear, c_active, c_point, c_overlap, c_fn, c_damp,
                 c_nodes, c_w, c_geo, c_gap0, node_disp, body_disp, blk_ptr, blk_min, blk_live, blk_active,
                 inv_mass, node_master, dt, friction, force, torque, acc, node_omega, c_list, blk_order,
                 skip_sorted, blk_eval, ee_pos, ee_ok, blk_bodies, blk_lim):
    """The three passes of :func:`contact_forces`, block by block, for the blocks k0 … k1 − 1 (one
    body pair's rows stay in cache from their geometry to their forces): 1, the geometry of every
    candidate that cannot be skipped; 2, the friction history of contacts
    that moved to a neighbouring feature pair; 3, the forces, added into ``force``/``torque``, and
    the dissipation into ``acc[1]``. Each block's passes read and write only that block's rows (and
    pass 3 the nodes' forces, which passes 1 and 2 do not read). Returns (elastic energy, rows
    evaluated, rows touching)."""
    n_eval = 0
    n_touch = 0
    energy = 0.0
    for k in range(k0, k1):
        # the rows of the next block that held a contact at the last step most likely hold one now:
        # their physics and history lines are fetched while this block is worked on
        if k + 1 < k1 and blk_active[k + 1]:
            for c in range(blk_ptr[k + 1], blk_ptr[k + 2]):
                if c_active[c]:
                    prefetch(c_phys, c, False)
                    prefetch(c_shear, c, True)
                    prefetch(c_point, c, True)
                    prefetch(c_fn, c, True)
        c0 = blk_ptr[k]
        c1 = blk_ptr[k + 1]
        lim = blk_lim[k]            # the block's body bound at this step (contact_forces' cost loop)
        if blk_min[k] > lim:
            # no pair of this body pair can touch: the block is skipped whole (its rows' overlaps
            # are cleared once, when it stops being live); only contacts that held until the last
            # step end
            if blk_live[k]:
                for c in range(c0, c1):
                    c_overlap[c] = 0.0
                blk_live[k] = 0
            if blk_active[k]:
                for c in range(c0, c1):
                    _release(c, c_active, c_fn, c_shear, c_phys, friction, acc)
                blk_active[k] = 0
            blk_eval[k] = 0
            continue
        blk_live[k] = 1
        A = blk_bodies[k, 0]
        B = blk_bodies[k, 1]
        # the feature test can skip a row only if its reach, at least the two bodies' smallest
        # displacements, stays under the body bound that the row's gap (≤ skip0) did not exceed
        feature_test = (body_disp[A, DISP_MIN] + body_disp[B, DISP_MIN]) * (1.0 + 1e-9) + 1e-15 < lim
        # pass 1: the geometry of every row that cannot be skipped. The rows are read by increasing
        # skip distance (blk_order, skip_sorted: the rows the body bound skips, from position j_end
        # on, are never read), the edge–edge rows first: each leaves its decision in ee_ok at its
        # position, where the vertex weights of the vertex–edge rows look it up (ee_ptr, ee_pos,
        # see narrowphase.crossing_weight; a row skipped here cannot touch: not ok). The rows that
        # passes 2 and 3 must see, those evaluated and those skipped that held a contact at the
        # last step (which end now), are listed in c_list[c0:c0 + m], then sorted into row order
        # (so the order of evaluation changes no sum); the other rows neither touch nor held a
        # contact (their overlap is 0 already: only a touching row, which is then active, has a
        # non-zero one), and those passes would do nothing with them
        m = 0
        n_held = 0
        e0 = n_eval
        j_end = c0
        while j_end < c1 and not skip_sorted[j_end] > lim:
            j_end += 1
        for edges_first in (True, False):
            for j in range(c0, j_end):
                c = blk_order[j]
                kind = cand[c, 0]
                if (kind == EE) != edges_first:
                    continue
                if c_active[c]:
                    n_held += 1
                if feature_test:
                    reach = (_feature_disp(_SIDE_A[kind], cand[c, 1], node_disp, vert_node, edge_nodes, face_nodes)
                             + _feature_disp(_SIDE_B[kind], cand[c, 2], node_disp, vert_node, edge_nodes,
                                             face_nodes))
                    if c_gap0[c] > reach * (1.0 + 1e-9) + 1e-15:
                        ee_ok[j] = 0
                        if c_active[c]:
                            c_overlap[c] = 0.0
                            c_list[c0 + m] = c
                            m += 1
                        continue
                n_eval += 1
                n_touch += _candidate_geometry(c, cand, pos, node_radius, vert_node, vert_nbr_ptr, vert_nbr,
                                               vert_wire, edge_nodes, edge_radius, edge_faces, edge_inward,
                                               face_nodes, face_edges, face_flat_sign, face_edge_slot, face_normal,
                                               c_nodes, c_w, c_geo, c_overlap, ee_ptr, ee_pos, ee_ok, j, j_end)
                c_list[c0 + m] = c
                m += 1
        blk_eval[k] = n_eval - e0
        if n_held < blk_active[k]:
            # a contact of the last step among the rows skipped by the body bound: it ends
            for jj in range(j_end, c1):
                c = blk_order[jj]
                if c_active[c]:
                    c_overlap[c] = 0.0
                    c_list[c0 + m] = c
                    m += 1
        # into row order (insertion sort: a block lists a few rows), the order of the sums
        for a in range(c0 + 1, c0 + m):
            c = c_list[a]
            b = a - 1
            while b >= c0 and c_list[b] > c:
                c_list[b + 1] = c_list[b]
                b -= 1
            c_list[b + 1] = c
        # pass 2: each new contact of the block (touching, not active, a plain contact) takes the
        # shear force of the nearest contact of the block that stopped touching, within twice its
        # node radius (both are listed rows)
        if friction:
            for j in range(c0, c0 + m):
                c = c_list[j]
                if not (c_overlap[c] > 0.0 and not c_active[c] and c_geo[c, GEO_WEIGHT] > 0.0):
                    continue
                best = -1
                best_d = (2.0 * node_radius[c_nodes[c, 0]]) ** 2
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
                    c_fn[best] = 0.0
                    c_shear[best, 0] = 0.0
                    c_shear[best, 1] = 0.0
                    c_shear[best, 2] = 0.0
        # pass 3: forces of the touching rows, and the end of the contacts that stopped touching
        held = 0
        for j in range(c0, c0 + m):
            c = c_list[j]
            ov = c_overlap[c]
            if ov <= 0.0:
                _release(c, c_active, c_fn, c_shear, c_phys, friction, acc)
                continue
            energy = _contact_force(c, ov, energy, pos, vel, quat, angmom, inertia, aspherical, edge_nodes,
                                    edge_radius, edge_inward, cand, c_phys, c_shear, c_active,
                                    c_point, c_fn, c_damp, c_nodes, c_w, c_geo, inv_mass, node_master, dt,
                                    friction, force, torque, acc, node_omega)
            held += 1
        blk_active[k] = held
    return energy, n_eval, n_touch


@njit(parallel=True, **NJ_NO_NRT)
def _chunked_blocks(pos, vel, quat, angmom, inertia, aspherical, node_radius, vert_node, vert_nbr_ptr, vert_nbr,
                    ee_ptr, vert_wire, edge_nodes, edge_radius, edge_faces, face_nodes, face_edges,
                    face_flat_sign, face_edge_slot, edge_inward, face_normal, cand, c_phys, c_shear, c_active, c_point,
                    c_overlap, c_fn, c_damp, c_nodes, c_w, c_geo, c_gap0, node_disp, body_disp, blk_ptr, blk_min,
                    blk_live, blk_active, inv_mass, node_master, dt, friction, force, torque, node_omega, chunk_acc,
                    chunk_force, chunk_torque, chunk_blocks, c_list, blk_order, skip_sorted,
                    blk_eval, ee_pos, ee_ok, blk_bodies, blk_lim):
    """:func:`_block_range` in ``chunk_acc.shape[0]`` chunks of blocks on Numba's threads (chunk ch:
    the blocks ``chunk_blocks[ch]`` … ``chunk_blocks[ch + 1]`` − 1). Chunk 0 adds into ``force``/``torque``,
    chunk ch > 0 into its own zeroed ``chunk_force[ch − 1]``/``chunk_torque[ch − 1]``; chunk ch
    leaves (elastic energy, dissipation, rows evaluated, rows touching) in ``chunk_acc[ch]``. The
    caller adds them up in chunk order, so the result depends on the number of chunks, never on the
    number of threads or on which thread ran which chunk."""
    n_chunks = chunk_acc.shape[0]
    for ch in prange(n_chunks):
        k0 = chunk_blocks[ch]
        k1 = chunk_blocks[ch + 1]
        chunk_acc[ch, CONTACT_CHUNK_DISSIPATED] = 0.0
        f = force if ch == 0 else chunk_force[ch - 1]
        t = torque if ch == 0 else chunk_torque[ch - 1]
        e, ne, nt = _block_range(k0, k1, pos, vel, quat, angmom, inertia, aspherical, node_radius, vert_node,
                                 vert_nbr_ptr, vert_nbr, ee_ptr, vert_wire, edge_nodes, edge_radius, edge_faces,
                                 face_nodes, face_edges, face_flat_sign, face_edge_slot, edge_inward, face_normal, cand,
                                 c_phys, c_shear, c_active, c_point, c_overlap, c_fn, c_damp, c_nodes, c_w, c_geo, c_gap0,
                                 node_disp, body_disp, blk_ptr, blk_min, blk_live, blk_active, inv_mass, node_master,
                                 dt, friction, f, t, chunk_acc[ch], node_omega, c_list, blk_order, skip_sorted,
                                 blk_eval, ee_pos, ee_ok, blk_bodies, blk_lim)
        chunk_acc[ch, CONTACT_CHUNK_ENERGY] = e
        chunk_acc[ch, CONTACT_CHUNK_EVALUATED] = ne
        chunk_acc[ch, CONTACT_CHUNK_TOUCHING] = nt


@njit(**NJ_NO_NRT)
def _frames_of_bodies(b0, b1, pos, quat, body_frames, body_master, edge_nodes, edge_faces, edge_third, face_nodes,
                      body_framed_edge_ptr, body_framed_edge, body_face_ptr, body_face, edge_inward_body,
                      face_normal_body, edge_inward, face_normal):
    """This step's surface frames of the bodies b0 … b1 − 1 flagged in ``body_frames`` (a rigid
    body's turned from its body-frame ones, see :func:`contact_forces`); each body writes only the
    rows of its own edges and pfacets."""
    for b in range(b0, b1):
        if not body_frames[b]:
            continue
        if body_master[b] >= 0:
            rigid_surface_frames_of_body(b, quat[body_master[b]], body_framed_edge_ptr, body_framed_edge,
                                         body_face_ptr, body_face, edge_inward_body, face_normal_body, edge_inward,
                                         face_normal)
        else:
            surface_frames_of_body(b, pos, edge_nodes, edge_faces, edge_third, face_nodes, body_framed_edge_ptr,
                                   body_framed_edge, body_face_ptr, body_face, edge_inward, face_normal)


@njit(parallel=True, **NJ_NO_NRT)
def _frames_in_chunks(n_chunks, pos, quat, body_frames, body_master, edge_nodes, edge_faces, edge_third, face_nodes,
                      body_framed_edge_ptr, body_framed_edge, body_face_ptr, body_face, edge_inward_body,
                      face_normal_body, edge_inward, face_normal):
    """:func:`_frames_of_bodies` in ``n_chunks`` equal ranges of bodies on Numba's threads (the
    same frames to the bit: each body's are computed alone)."""
    nb = body_frames.shape[0]
    for ch in prange(n_chunks):
        _frames_of_bodies(nb * ch // n_chunks, nb * (ch + 1) // n_chunks, pos, quat, body_frames, body_master,
                          edge_nodes, edge_faces, edge_third, face_nodes, body_framed_edge_ptr, body_framed_edge,
                          body_face_ptr, body_face, edge_inward_body, face_normal_body, edge_inward, face_normal)


@njit(**NJ_NO_NRT)
def _displacements_range(i0, i1, b0, b1, pos, ref_pos, node_disp, node_body, body_disp, body_frames, rigid_masters,
                         quat, angmom, inertia, node_omega):
    """The prologue of :func:`contact_forces` for the nodes i0 … i1 − 1 and the bodies b0 … b1 − 1
    (every node of those bodies among those nodes, and no other body's): each node's displacement
    since the refresh (``node_disp``), each body's ``body_disp`` row, its ``body_frames`` flag
    cleared, and the angular velocity of each rigid master among the nodes (``node_omega``)."""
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
        body_frames[b] = 0
    # angular velocity of each rigid body, for the contact-point velocities of its surface nodes
    for k in range(np.searchsorted(rigid_masters, i0), np.searchsorted(rigid_masters, i1)):
        j = rigid_masters[k]
        q = quat[j]
        node_omega[j, 0], node_omega[j, 1], node_omega[j, 2] = angular_velocity_xyz(
            q[0], q[1], q[2], q[3], angmom[j, 0], angmom[j, 1], angmom[j, 2], inertia[j, 0], inertia[j, 1],
            inertia[j, 2])


@njit(parallel=True, **NJ_NO_NRT)
def _displacements_in_chunks(node_split, body_split, pos, ref_pos, node_disp, node_body, body_disp, body_frames,
                             rigid_masters, quat, angmom, inertia, node_omega):
    """:func:`_displacements_range` in the node ranges ``node_split`` and their bodies'
    ranges ``body_split`` (:func:`prism.parallel.body_ranges`) on Numba's threads: each
    body's values from its nodes in node order, the serial ones to the bit."""
    for ch in prange(node_split.shape[0] - 1):
        _displacements_range(node_split[ch], node_split[ch + 1], body_split[ch], body_split[ch + 1], pos, ref_pos,
                             node_disp, node_body, body_disp, body_frames, rigid_masters, quat, angmom, inertia,
                             node_omega)


@njit(**NJ_NO_NRT)
def damping_dissipation(ca, vel, dt, acc):
    """Add to ``acc[1]`` the energy the contact dampers removed in the step just ended; called after
    its second kick, with the whole-step velocities v(n).

    The damper force f_d = fn − kn·δ of the force evaluation at step n (``c_fn`` minus the spring)
    acts on the core points in two half kicks: v(n−½) → v(n) and, in the next step, v(n) → v(n+½).
    A force takes in a kick its impulse times the mean of the velocities before and after, so with
    the powers q = f_d·v_d(n) (v_d: the core points' normal separation velocity) and q_h =
    f_d·v_d(n−½) (the kernel's ``c_damp``), the first kick takes ¼dt·(q_h + q), booked now; the
    next kick, whose velocity change is that of this one (the same forces; loads and local damping
    aside), takes ¼dt'·(2q + (dt'/dt)(q − q_h)) at the next step's dt', booked after it from
    ``damp_pending`` = (Σq, Σ(q − q_h)/dt): every sample of the balance holds exactly the work done
    by then. ``damp_pending[2]`` = 0 (no damped material) skips the loop."""
    p = ca.damp_pending
    if p[2] == 0.0:
        return
    q = 0.0
    qh = 0.0
    for k in range(ca.blk_ptr.shape[0] - 1):
        if not ca.blk_active[k]:
            continue
        for c in range(ca.blk_ptr[k], ca.blk_ptr[k + 1]):
            if ca.c_active[c] != 1 or not ca.c_phys[c, 3] > 0.0:
                continue
            fd = ca.c_fn[c] - ca.c_phys[c, 0] * ca.c_overlap[c]
            if fd == 0.0:
                continue
            nx, ny, nz = ca.c_geo[c, GEO_NORMAL], ca.c_geo[c, GEO_NORMAL + 1], ca.c_geo[c, GEO_NORMAL + 2]
            vd = 0.0
            for m in range(6):
                i = ca.c_nodes[c, m]
                if i >= 0:
                    w = ca.c_w[c, m] if m >= 3 else -ca.c_w[c, m]
                    vd += w * (vel[i, 0] * nx + vel[i, 1] * ny + vel[i, 2] * nz)
            q += fd * vd
            qh += ca.c_damp[c]
    acc[ACC_DISSIPATED] -= 0.25 * dt * (2.0 * p[0] + dt * p[1]) + 0.25 * dt * (qh + q)
    p[0] = q
    p[1] = (q - qh) / dt


@njit(**NJ_NO_NRT)
def damping_pending(ca):
    """Set ``damp_pending`` for the forces of an evaluation outside the time loop, at whole-step
    velocities (``c_damp`` then holds f_d·v_d(n)): the next kick takes ½dt·Σ c_damp."""
    p = ca.damp_pending
    if p[2] == 0.0:
        return
    q = 0.0
    for k in range(ca.blk_ptr.shape[0] - 1):
        if not ca.blk_active[k]:
            continue
        for c in range(ca.blk_ptr[k], ca.blk_ptr[k + 1]):
            if ca.c_active[c] == 1 and ca.c_phys[c, 3] > 0.0:
                q += ca.c_damp[c]
    p[0] = q
    p[1] = 0.0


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


@njit(**NJ_NO_NRT)
def contact_forces(nodes, ca, dt, friction, acc, node_split, body_split):
    """Add all contact forces and moments of the candidates (the rows of the blocks ``ca.blk_ptr``)
    to ``nodes.force`` and ``nodes.torque`` (``nodes``: :class:`prism.node_arrays.NodeArrays`).

    ``ca`` holds the contact arrays (:class:`prism.contact.kernel_arrays.ContactArrays`, from
    ``ContactEngine.kernel_args()``); the names below are its fields. Returns (elastic energy [J],
    number of touching contacts). Dissipation (viscous and friction
    slip) is added to ``acc[1]``. ``c_phys`` holds each candidate's (kn, ks, tan φ, ζ)
    (:func:`contact_physics`). ``c_active`` (1 a touching contact, 2 a wire junction's
    correction term, 0 none), ``c_shear`` and ``c_point`` carry the history.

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
    than the slack, one of the pair's region tests
    still fails. It reads the skip distances block by block in increasing order (``skip_sorted``,
    rows ``blk_order``, sorted at the refresh), so the rows it
    skips are never touched: a row costs only if it is evaluated, and a contact that held at the
    last step (``blk_active``) among the skipped rows is looked for only if the rows read hold
    fewer contacts than that. ``c_list`` is a work array (one entry per row: each visited block's
    rows for passes 2 and 3), ``blk_eval`` (per block: rows evaluated at the last step) the cost
    estimate of the parallel chunks.
    A second body test bounds the approach by the relative motion instead: ``body_disp[b]`` =
    (largest displacement, common shift T (3), -, -, -, largest deviation r from T, smallest
    displacement), and the nodes of A and B approach by at most |T_A − T_B| + r_A + r_B (gap and
    slacks are translation invariant, so the same skip holds); bodies moving together (a settling
    stack) skip far more pairs. The feature test after it is run only in blocks where it can skip
    something: its reach is at least the sum of the two bodies' smallest node displacements, and
    where that (with the test's rounding allowance) reaches the body bound, no gap that failed the
    body test can exceed it (a settled pile of rigid cubes: the feature test skipped none of the
    13,400 candidates it saw per step).
    Both bounds are per body pair, so the candidates are visited by body-pair blocks (``blk_ptr``,
    see ContactEngine._block_table; ``blk_bodies``: each block's body pair): a block whose
    smallest skip distance ``blk_min`` exceeds the bound (``blk_lim``, a work array: computed once
    per block and step, by the loop that estimates the chunks' cost) is skipped whole (two cubes
    0.5 mm apart side by side), and pass 3 visits such a block only if it held contacts at the
    last step (``blk_active``), to end them.

    The surface frames (``edge_inward``, ``face_normal``) that the region tests and the clip terms
    read are computed only for the bodies of the blocks that are visited (``body_frames``: a work
    flag per body; ``body_framed_edge``/``body_face`` list each body's edges with a pfacet, flat
    diagonals included, and its pfacets): every test of a pair reads frames of its two features'
    own bodies only, and a skipped block reads none. Where most bodies are apart, most frames are
    stale and never read; the ones read are those computed at this step, as before. A rigid body's
    frames (``body_master[b]`` ≥ 0) are its body-frame ones turned by its master's orientation.

    ``node_omega`` is a work array: the angular velocity of each rigid particle's master node
    (``rigid_masters``), computed once here and read by every contact of that particle's surface
    nodes (before, each contact rotated the master's angular momentum once per node it touched).

    ``stale`` = (rows evaluated at the first step after the last refresh, or -1 before it; rows
    evaluated beyond that, summed over the steps since; their budget; rows evaluated at this step):
    the skip bounds grow with every node's displacement since the last refresh, also where the
    bodies have long stopped (a pile that settled after falling), and the time loop refreshes when
    the excess reaches the budget (:data:`prism.contact.engine.STALE_BUDGET_PER_CANDIDATE`).

    The three passes (geometry, history hand-over, forces) run block by block
    (:func:`_block_range`). With ``chunk_acc.shape[0]`` = C > 1 (``ContactEngine.chunks``, from
    :data:`prism.contact.engine.PARALLEL_MIN_CANDIDATES` candidates on) they run in C chunks of
    blocks on Numba's threads (:func:`_chunked_blocks`): every block writes only its own rows, and
    chunk ch > 0 adds its forces into its own buffers ``chunk_force[ch − 1]``, ``chunk_torque[ch −
    1]`` (zero on entry and on return), which are added to ``force``/``torque`` in chunk order
    afterwards, as are the chunks' energies and dissipations (``chunk_acc``: per chunk (elastic
    energy, dissipation, rows evaluated, rows touching)). The result depends on C (the sums' order),
    not on the number of threads. With C = 1 no buffer is read (they may have no rows).

    ``node_split`` (C' + 1,) and ``body_split``: the node ranges of the time loop's node loops
    (:func:`prism.parallel.node_chunk_split`) and their bodies' ranges
    (:func:`prism.parallel.body_ranges`). With more than one body range the prologue (the
    nodes' and bodies' displacements, the rigid masters' angular velocities) runs in those ranges on
    the threads (:func:`_displacements_in_chunks`, the same values); with more than one node range
    the chunks' buffers are left for the caller to add (``compute_forces`` adds them with the rigid
    reduction, in the node ranges: :func:`add_chunk_buffers`).
    """
    pos, vel, quat, angmom = nodes.pos, nodes.vel, nodes.quat, nodes.angmom
    inertia, aspherical, node_master = nodes.inertia, nodes.aspherical, nodes.node_master
    force, torque = nodes.force, nodes.torque
    if body_split.shape[0] > 2:
        _displacements_in_chunks(node_split, body_split, pos, ca.ref_pos, ca.node_disp, ca.node_body, ca.body_disp,
                                 ca.body_frames, ca.rigid_masters, quat, angmom, inertia, ca.node_omega)
    else:
        _displacements_range(np.int64(0), pos.shape[0], np.int64(0), ca.body_disp.shape[0], pos, ca.ref_pos,
                             ca.node_disp, ca.node_body, ca.body_disp, ca.body_frames, ca.rigid_masters, quat, angmom,
                             inertia, ca.node_omega)
    # (and the running cost of the blocks, by which the parallel chunks split them: a visited
    # block costs about in proportion to the rows it evaluated at the last step)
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
    n_chunks = ca.chunk_acc.shape[0]
    if n_chunks > 1:
        _frames_in_chunks(n_chunks, pos, quat, ca.body_frames, ca.body_master, ca.edge_nodes, ca.edge_faces,
                          ca.edge_third, ca.face_nodes, ca.body_framed_edge_ptr, ca.body_framed_edge, ca.body_face_ptr,
                          ca.body_face, ca.edge_inward_body, ca.face_normal_body, ca.edge_inward, ca.face_normal)
    else:
        _frames_of_bodies(np.int64(0), ca.body_frames.shape[0], pos, quat, ca.body_frames, ca.body_master,
                          ca.edge_nodes, ca.edge_faces, ca.edge_third, ca.face_nodes, ca.body_framed_edge_ptr,
                          ca.body_framed_edge, ca.body_face_ptr, ca.body_face, ca.edge_inward_body,
                          ca.face_normal_body, ca.edge_inward, ca.face_normal)
    if n_chunks <= 1:
        # np.int64(0), not 0: a literal 0 makes Numba compile a second copy of a range function for
        # its serial call (Literal[int](0) against the parallel callers' int64): _block_range took
        # ~55 s of a cold compile twice. The same at the other serial calls of range functions
        energy, n_eval, n_touch = _block_range(
            np.int64(0), ca.blk_ptr.shape[0] - 1, pos, vel, quat, angmom, inertia, aspherical, ca.node_radius,
            ca.vert_node, ca.vert_nbr_ptr, ca.vert_nbr, ca.ee_ptr, ca.vert_wire, ca.edge_nodes, ca.edge_radius,
            ca.edge_faces, ca.face_nodes, ca.face_edges, ca.face_flat_sign, ca.face_edge_slot, ca.edge_inward,
            ca.face_normal, ca.cand, ca.c_phys, ca.c_shear, ca.c_active, ca.c_point, ca.c_overlap, ca.c_fn, ca.c_damp,
            ca.c_nodes, ca.c_w, ca.c_geo, ca.c_gap0, ca.node_disp, ca.body_disp, ca.blk_ptr, ca.blk_min,
            ca.blk_live, ca.blk_active, ca.inv_mass, node_master, dt, friction, force, torque, acc, ca.node_omega,
            ca.c_list, ca.blk_order, ca.skip_sorted, ca.blk_eval, ca.ee_pos, ca.ee_ok, ca.blk_bodies, ca.blk_lim)
    else:
        # chunks of about equal estimated cost (blk_cost is cumulative)
        nb = ca.blk_ptr.shape[0] - 1
        ca.chunk_blocks[0] = 0
        for ch in range(1, n_chunks):
            ca.chunk_blocks[ch] = np.searchsorted(ca.blk_cost, cost * ch / n_chunks, side="right")
        ca.chunk_blocks[n_chunks] = nb
        _chunked_blocks(pos, vel, quat, angmom, inertia, aspherical, ca.node_radius, ca.vert_node, ca.vert_nbr_ptr,
                        ca.vert_nbr, ca.ee_ptr, ca.vert_wire, ca.edge_nodes, ca.edge_radius, ca.edge_faces,
                        ca.face_nodes, ca.face_edges, ca.face_flat_sign, ca.face_edge_slot, ca.edge_inward,
                        ca.face_normal, ca.cand, ca.c_phys, ca.c_shear, ca.c_active, ca.c_point, ca.c_overlap,
                        ca.c_fn, ca.c_damp, ca.c_nodes, ca.c_w, ca.c_geo, ca.c_gap0, ca.node_disp, ca.body_disp, ca.blk_ptr,
                        ca.blk_min, ca.blk_live, ca.blk_active, ca.inv_mass, node_master, dt, friction, force,
                        torque, ca.node_omega, ca.chunk_acc, ca.chunk_force, ca.chunk_torque, ca.chunk_blocks,
                        ca.c_list, ca.blk_order, ca.skip_sorted, ca.blk_eval, ca.ee_pos, ca.ee_ok, ca.blk_bodies,
                        ca.blk_lim)
        # the chunks' sums, in chunk order (the same result on any number of threads)
        energy = 0.0
        n_eval = 0
        n_touch = 0
        for ch in range(n_chunks):
            energy += ca.chunk_acc[ch, CONTACT_CHUNK_ENERGY]
            acc[ACC_DISSIPATED] += ca.chunk_acc[ch, CONTACT_CHUNK_DISSIPATED]
            n_eval += int(ca.chunk_acc[ch, CONTACT_CHUNK_EVALUATED])
            n_touch += int(ca.chunk_acc[ch, CONTACT_CHUNK_TOUCHING])
        if node_split.shape[0] <= 2:
            add_chunk_buffers(np.int64(0), force.shape[0], ca.chunk_force, ca.chunk_torque, n_chunks - 1, force, torque)
    # staleness of the skip bounds: rows evaluated beyond the count just after the refresh
    if ca.stale[STALE_FIRST] < 0.0:
        ca.stale[STALE_FIRST] = n_eval
    elif n_eval > ca.stale[STALE_FIRST]:
        ca.stale[STALE_EXCESS] += n_eval - ca.stale[STALE_FIRST]
    ca.stale[STALE_NOW] = n_eval
    return energy, n_touch
