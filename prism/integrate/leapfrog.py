"""The compiled time loop: leapfrog translation, Allen–Tildesley rotation, loads, damping, energy.

The leapfrog is run in its kick–drift–kick form, which is the same trajectory as Yade's
``v(n+½) = v(n−½) + dt·a(n)`` but with the correct half-step start: the stored state is always at a
whole step, with synchronised velocities, so kinetic energies at whole steps are consistent and a run
can be written and resumed anywhere. One step from ``t`` to ``t + dt``:

1. kick ½dt with the forces at ``t`` (and the exact load impulse over ``[t, t + ½dt]``);
2. drift: ``x += dt·v``; spherical nodes ``q ← exp(½dt·ω) ⊗ q`` with ``ω = L / I``; aspherical nodes
   follow Fincham's rotational leapfrog (Allen & Tildesley): with ``A(q)`` the body → space rotation,
   ``ω_b(n) = A(q(n))ᵀ L(n) / I``, ``q(n+½) = q(n) + ½dt·q̇(q(n), ω_b(n))``,
   ``ω_b(n+½) = A(q(n+½))ᵀ L(n+½) / I`` (Yade reuses ``A(q(n))`` here), ``q(n+1) = q(n) +
   dt·q̇(q(n+½), ω_b(n+½))``; ``q̇(q, ω_b) = ½ q ⊗ (0, ω_b)``. The plain scheme drifts in energy
   (measured: +2.4e-8 relative per 1e6 steps at ω·dt = 1e-3, growing as dt³), so the predictor is
   then iterated to the implicit midpoint ``q(n+½) = (q(n) + q(n+1))/2`` (fixed point, to 1e-15):
   the step becomes time-reversible and norm-preserving and the energy error stays bounded;
3. forces at ``t + dt`` (:func:`prism.forces.compute_forces`: bonds, contacts);
4. kick ½dt with them (and the load impulse over ``[t + ½dt, t + dt]``).

Because each half kick applies a load's exact impulse over its half interval, a force acting during
``[t0, t1)`` delivers exactly ``F·(t1 − t0)`` whatever the time step.

Energy bookkeeping: the work of a load in a half kick is ``J·(v_before + v_after)/2``, which is exactly
the kinetic energy it adds; damping's removed energy is counted the same way (the contact dampers'
after the second kick: :func:`prism.contact.law.damping_dissipation`); imposed-velocity nodes
count the work of the constraint reaction. ``balance = KE + U_bond + U_gravity − W_ext + D − E(0)``.

Local damping (Cundall, off by default): each force and torque component is reduced by
``λ·|F_k|·sign(v_k)`` (``ω_k`` for torques), as in Yade's NewtonIntegrator.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..contact.crossing import crossing_energy, deepest_crossing
from ..contact.law import damping_dissipation
from ..contact.slots import (ACC_DISSIPATED, ACC_WORK_EXTERNAL, ENERGY_AXIAL, ENERGY_BENDING, ENERGY_CONTACT,
                             ENERGY_SHEAR, ENERGY_TWISTING, NODE_CHUNK_DISSIPATED, NODE_CHUNK_WORK, STALE_BUDGET,
                             STALE_EXCESS)
from ..forces import compute_forces
from ..geometry.rotation import angular_velocity_xyz, rotate_inv_xyz, rotate_xyz
from ..model import FIX_ROTATION, FIX_TRANSLATION, RIGID_SLAVE
from ..numba_options import NJ, NJ_NO_NRT
from .slots import (GUARD_BALANCE, GUARD_CROSSING, GUARD_E0, GUARD_GRAVITY0, GUARD_SCALE, QUANTITY_ANGULAR_MOMENTUM,
                    QUANTITY_BALANCE, QUANTITY_CROSSING, QUANTITY_ENERGY, QUANTITY_POSITION, QUANTITY_VELOCITY,
                    STATUS_CODE, STATUS_NODE, STATUS_QUANTITY, STATUS_STEP)

__all__ = ["advance", "kinetic_energies", "leapfrog_term", "gravity_potential", "STATUS_OK", "STATUS_NONFINITE",
           "STATUS_RUNAWAY", "STATUS_REFRESH", "STATUS_CROSSING", "QUANTITY_NAMES", "RUNAWAY_FACTOR"]

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_RUNAWAY = 2
STATUS_REFRESH = 3      #: not an error: the contact candidates must be refreshed before going on
STATUS_CROSSING = 4     #: a contact's cores cross (status[STATUS_NODE]: its candidate row)
#: the quantity a stop names, by its index (QUANTITY_* of :mod:`prism.integrate.slots`)
QUANTITY_NAMES = ("position", "velocity", "angular momentum", "energy", "energy balance", "core crossing")
#: the runaway guard: kinetic plus elastic energy above this many times the energy reference
RUNAWAY_FACTOR = 10.0

MAX_MIDPOINT_ITERATIONS = 50


@njit(**NJ_NO_NRT)
def _update_slaves(nodes, positions):
    """Surface nodes of rigid particles follow their master (``nodes``: :class:`NodeArrays`):
    position and orientation (only if ``positions``: after a kick they have not changed) and velocity.

    The master's angular velocity is computed once for a run of consecutive slaves of one master
    (the scene builder adds a particle's nodes together), not once per slave."""
    _update_slaves_range(np.int64(0), nodes.node_master.shape[0], nodes, positions)


@njit(**NJ_NO_NRT)
def _update_slaves_range(i0, i1, nodes, positions):
    """:func:`_update_slaves` for the nodes i0 <= i < i1."""
    pos, vel, quat, angmom, inertia = nodes.pos, nodes.vel, nodes.quat, nodes.angmom, nodes.inertia
    node_master, offset, qrel = nodes.node_master, nodes.body_offset, nodes.body_qrel
    last = -1
    wx = wy = wz = 0.0
    for i in range(i0, i1):
        m = node_master[i]
        if m < 0:
            continue
        q = quat[m]
        if m != last:
            wx, wy, wz = angular_velocity_xyz(q[0], q[1], q[2], q[3], angmom[m, 0], angmom[m, 1], angmom[m, 2],
                                              inertia[m, 0], inertia[m, 1], inertia[m, 2])
            last = m
        ox, oy, oz = rotate_xyz(q[0], q[1], q[2], q[3], offset[i, 0], offset[i, 1], offset[i, 2])
        if positions:
            pos[i, 0] = pos[m, 0] + ox
            pos[i, 1] = pos[m, 1] + oy
            pos[i, 2] = pos[m, 2] + oz
            r = qrel[i]
            quat[i, 0] = q[0] * r[0] - q[1] * r[1] - q[2] * r[2] - q[3] * r[3]
            quat[i, 1] = q[0] * r[1] + q[1] * r[0] + q[2] * r[3] - q[3] * r[2]
            quat[i, 2] = q[0] * r[2] - q[1] * r[3] + q[2] * r[0] + q[3] * r[1]
            quat[i, 3] = q[0] * r[3] + q[1] * r[2] - q[2] * r[1] + q[3] * r[0]
        vel[i, 0] = vel[m, 0] + wy * oz - wz * oy
        vel[i, 1] = vel[m, 1] + wz * ox - wx * oz
        vel[i, 2] = vel[m, 2] + wx * oy - wy * ox


@njit(inline="always", **NJ)
def _moved_beyond(pos, vel, ref, dt, limit):
    """True if some node, after one more drift, could be further than ``limit`` from ``ref``.

    The test is ``|x − ref| + |v|·dt > limit``; a node with both terms below 0.49·limit cannot pass
    it (whatever the rounding), so its square roots are skipped."""
    safe = (0.49 * limit) ** 2
    dt2 = dt * dt
    for i in range(pos.shape[0]):
        d2 = (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2 + (pos[i, 2] - ref[i, 2]) ** 2
        v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
        if d2 <= safe and v2 * dt2 <= safe:
            continue
        if math.sqrt(d2) + math.sqrt(v2) * dt > limit:
            return True
    return False


@njit(inline="always", **NJ)
def _sign(x):
    # branch-free (the signs of a settling pile's velocities are random: a branch mispredicts)
    return 1.0 * (x > 0.0) - 1.0 * (x < 0.0)


@njit(**NJ_NO_NRT)
def _kick(hdt, t_a, t_b, nodes, loads, acc):
    """Half kick over [t_a, t_b] (= hdt long) of the nodes (:class:`NodeArrays`) with their forces,
    gravity, local damping and the loads (``loads``: :class:`prism.integrate.arrays.Loads`).
    acc[ACC_WORK_EXTERNAL] += load/constraint work, acc[ACC_DISSIPATED] += dissipation."""
    work, diss = _kick_nodes(np.int64(0), nodes.mass.shape[0], hdt, nodes, loads)
    acc[ACC_WORK_EXTERNAL] += work
    acc[ACC_DISSIPATED] += diss
    _kick_loads(t_a, t_b, nodes, loads, acc)


@njit(**NJ_NO_NRT)
def _kick_nodes(i0, i1, hdt, nodes, loads):
    """The node loop of :func:`_kick` over nodes i0 <= i < i1 (forces, gravity and local damping of
    ``loads``): returns (constraint work, dissipation)."""
    mass, inertia, aspherical, fixed = nodes.mass, nodes.inertia, nodes.aspherical, nodes.fixed
    vel, angmom, quat, force, torque = nodes.vel, nodes.angmom, nodes.quat, nodes.force, nodes.torque
    gravity, damping = loads.gravity, loads.local_damping
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    # the work and dissipation of the node loop are summed in locals, added to acc once: ``acc[k] -=``
    # in the loop is a load–add–store chain the compiler cannot keep in a register (acc might alias
    # the state arrays), 6 per damped node
    work = 0.0
    diss = 0.0
    for i in range(i0, i1):
        if fixed[i] & RIGID_SLAVE:
            continue
        if fixed[i] & FIX_TRANSLATION:
            # imposed velocity: the reaction −(F + m g) does work on the moving node
            fx = force[i, 0] + mass[i] * gx
            fy = force[i, 1] + mass[i] * gy
            fz = force[i, 2] + mass[i] * gz
            work -= hdt * (fx * vel[i, 0] + fy * vel[i, 1] + fz * vel[i, 2])
        else:
            im = hdt / mass[i]
            for k in range(3):
                f = force[i, k] + mass[i] * gravity[k]
                if damping > 0.0:
                    fd = -damping * abs(f) * _sign(vel[i, k])
                    v_new = vel[i, k] + im * (f + fd)
                    diss -= hdt * fd * 0.5 * (vel[i, k] + v_new)
                    vel[i, k] = v_new
                else:
                    vel[i, k] += im * f
        if fixed[i] & FIX_ROTATION:
            continue
        if damping > 0.0:
            # damping follows the sign of the space-frame angular velocity component
            if aspherical[i]:
                wx, wy, wz = angular_velocity_xyz(quat[i][0], quat[i][1], quat[i][2], quat[i][3], angmom[i, 0],
                                                  angmom[i, 1], angmom[i, 2], inertia[i, 0], inertia[i, 1],
                                                  inertia[i, 2])
            else:
                wx, wy, wz = (angmom[i, 0] / inertia[i, 0], angmom[i, 1] / inertia[i, 0],
                              angmom[i, 2] / inertia[i, 0])
            for k in range(3):
                w_k = wx if k == 0 else (wy if k == 1 else wz)
                td = -damping * abs(torque[i, k]) * _sign(w_k)
                angmom[i, k] += hdt * (torque[i, k] + td)
                diss -= hdt * td * w_k
        else:
            angmom[i, 0] += hdt * torque[i, 0]
            angmom[i, 1] += hdt * torque[i, 1]
            angmom[i, 2] += hdt * torque[i, 2]
    return work, diss


@njit(**NJ_NO_NRT)
def _kick_loads(t_a, t_b, nodes, loads, acc):
    """The external loads of :func:`_kick` (``loads``: :class:`prism.integrate.arrays.Loads`): exact
    impulse over the overlap of [t_a, t_b] with each load's window; acc[ACC_WORK_EXTERNAL] += their
    work."""
    mass, inertia, fixed, node_master = nodes.mass, nodes.inertia, nodes.fixed, nodes.node_master
    pos, vel, angmom, quat = nodes.pos, nodes.vel, nodes.angmom, nodes.quat
    load_node, load_force, load_window, load_frame_node = loads.node, loads.force, loads.window, loads.frame_node
    for l in range(load_node.shape[0]):
        overlap = min(t_b, load_window[l, 1]) - max(t_a, load_window[l, 0])
        if overlap <= 0.0:
            continue
        i = load_node[l]
        fx, fy, fz = load_force[l, 0], load_force[l, 1], load_force[l, 2]
        fr = load_frame_node[l]
        if fr >= 0:
            fx, fy, fz = rotate_xyz(quat[fr][0], quat[fr][1], quat[fr][2], quat[fr][3], fx, fy, fz)
        if fixed[i] & FIX_TRANSLATION:
            continue
        m = node_master[i]
        if m >= 0:
            # on a rigid particle's surface node: the impulse and its moment go to the master; the
            # work is the master's exact kinetic energy change
            e0 = _rigid_kinetic(mass[m], inertia[m], vel[m], quat[m], angmom[m])
            jx, jy, jz = overlap * fx, overlap * fy, overlap * fz
            rx, ry, rz = pos[i, 0] - pos[m, 0], pos[i, 1] - pos[m, 1], pos[i, 2] - pos[m, 2]
            vel[m, 0] += jx / mass[m]
            vel[m, 1] += jy / mass[m]
            vel[m, 2] += jz / mass[m]
            angmom[m, 0] += ry * jz - rz * jy
            angmom[m, 1] += rz * jx - rx * jz
            angmom[m, 2] += rx * jy - ry * jx
            acc[ACC_WORK_EXTERNAL] += _rigid_kinetic(mass[m], inertia[m], vel[m], quat[m], angmom[m]) - e0
            continue
        im = overlap / mass[i]
        vx0, vy0, vz0 = vel[i, 0], vel[i, 1], vel[i, 2]
        vel[i, 0] += im * fx
        vel[i, 1] += im * fy
        vel[i, 2] += im * fz
        acc[ACC_WORK_EXTERNAL] += overlap * (fx * 0.5 * (vx0 + vel[i, 0]) + fy * 0.5 * (vy0 + vel[i, 1])
                                             + fz * 0.5 * (vz0 + vel[i, 2]))


@njit(inline="always", **NJ)
def _rigid_kinetic(m, I, v, q, L):
    bx, by, bz = rotate_inv_xyz(q[0], q[1], q[2], q[3], L[0], L[1], L[2])
    return 0.5 * m * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2) + 0.5 * (bx * bx / I[0] + by * by / I[1]
                                                                 + bz * bz / I[2])


@njit(inline="always", **NJ)
def _qdot_step(qw, qx, qy, qz, h, wx, wy, wz):
    """q + h · ½ q ⊗ (0, ω_b)."""
    hh = 0.5 * h
    return (qw + hh * (-qx * wx - qy * wy - qz * wz),
            qx + hh * (qw * wx + qy * wz - qz * wy),
            qy + hh * (qw * wy - qx * wz + qz * wx),
            qz + hh * (qw * wz + qx * wy - qy * wx))


@njit(**NJ_NO_NRT)
def _half_step_predictor(dt, nodes):
    """q(n+½) for aspherical nodes from q(n) and L(n) (before the first kick), into ``nodes.qhalf``."""
    _predict_range(np.int64(0), nodes.quat.shape[0], dt, nodes)


@njit(**NJ_NO_NRT)
def _predict_range(i0, i1, dt, nodes):
    """:func:`_half_step_predictor` for the nodes i0 <= i < i1."""
    inertia, aspherical, quat, angmom, qhalf = nodes.inertia, nodes.aspherical, nodes.quat, nodes.angmom, nodes.qhalf
    for i in range(i0, i1):
        if not aspherical[i]:
            continue
        q = quat[i]
        bx, by, bz = rotate_inv_xyz(q[0], q[1], q[2], q[3], angmom[i, 0], angmom[i, 1], angmom[i, 2])
        w, x, y, z = _qdot_step(q[0], q[1], q[2], q[3], 0.5 * dt,
                                bx / inertia[i, 0], by / inertia[i, 1], bz / inertia[i, 2])
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        qhalf[i, 0] = w / nrm
        qhalf[i, 1] = x / nrm
        qhalf[i, 2] = y / nrm
        qhalf[i, 3] = z / nrm


@njit(**NJ_NO_NRT)
def _drift(dt, nodes):
    """Drift by dt: positions, and orientations from the angular momenta (``nodes.qhalf``: the
    aspherical nodes' half-step predictor); the rigid particles' surface nodes are left."""
    _drift_range(np.int64(0), nodes.pos.shape[0], dt, nodes)


@njit(**NJ_NO_NRT)
def _drift_range(i0, i1, dt, nodes):
    """:func:`_drift` for the nodes i0 <= i < i1."""
    inertia, aspherical, fixed, qhalf = nodes.inertia, nodes.aspherical, nodes.fixed, nodes.qhalf
    pos, vel, quat, angmom = nodes.pos, nodes.vel, nodes.quat, nodes.angmom
    for i in range(i0, i1):
        if fixed[i] & RIGID_SLAVE:
            continue
        pos[i, 0] += dt * vel[i, 0]
        pos[i, 1] += dt * vel[i, 1]
        pos[i, 2] += dt * vel[i, 2]
        q = quat[i]
        if aspherical[i]:
            # Fincham / Allen–Tildesley step from the half-step predictor q(n+½) ...
            hh = 0.5 * dt
            hw, hx, hy, hz = qhalf[i, 0], qhalf[i, 1], qhalf[i, 2], qhalf[i, 3]
            Lx, Ly, Lz = angmom[i, 0], angmom[i, 1], angmom[i, 2]
            jx, jy, jz = 1.0 / inertia[i, 0], 1.0 / inertia[i, 1], 1.0 / inertia[i, 2]
            bx, by, bz = rotate_inv_xyz(hw, hx, hy, hz, Lx, Ly, Lz)
            wx, wy, wz = bx * jx, by * jy, bz * jz
            w = q[0] + hh * (-hx * wx - hy * wy - hz * wz)
            x = q[1] + hh * (hw * wx + hy * wz - hz * wy)
            y = q[2] + hh * (hw * wy - hx * wz + hz * wx)
            z = q[3] + hh * (hw * wz + hx * wy - hy * wx)
            # ... iterated to the implicit midpoint q(n+½) = (q(n) + q(n+1))/2, which makes the step
            # time-reversible and keeps |q| = 1 (no secular energy drift, no normalisation drift)
            for it in range(MAX_MIDPOINT_ITERATIONS):
                hw, hx, hy, hz = 0.5 * (q[0] + w), 0.5 * (q[1] + x), 0.5 * (q[2] + y), 0.5 * (q[3] + z)
                inv = 1.0 / math.sqrt(hw * hw + hx * hx + hy * hy + hz * hz)
                bx, by, bz = rotate_inv_xyz(hw * inv, hx * inv, hy * inv, hz * inv, Lx, Ly, Lz)
                wx, wy, wz = bx * jx, by * jy, bz * jz
                w1 = q[0] + hh * (-hx * wx - hy * wy - hz * wz)
                x1 = q[1] + hh * (hw * wx + hy * wz - hz * wy)
                y1 = q[2] + hh * (hw * wy - hx * wz + hz * wx)
                z1 = q[3] + hh * (hw * wz + hx * wy - hy * wx)
                change = abs(w1 - w) + abs(x1 - x) + abs(y1 - y) + abs(z1 - z)
                w, x, y, z = w1, x1, y1, z1
                if change < 1e-15:
                    break
        else:
            # exact rotation by the space-frame angle dt·ω: q ← exp(½dt ω) ⊗ q
            Ii = inertia[i, 0]
            if Ii <= 0.0:        # a massless fixed node (ground): it does not turn
                continue
            ji = 1.0 / Ii
            wx, wy, wz = angmom[i, 0] * ji, angmom[i, 1] * ji, angmom[i, 2] * ji
            a2 = dt * dt * (wx * wx + wy * wy + wz * wz)        # (rotation angle)²
            if a2 == 0.0:
                continue
            if a2 < 1e-6:    # angle < 1e-3: Taylor series, exact to round-off here (next term < 1e-22)
                c = 1.0 - a2 * 0.125 + a2 * a2 * (1.0 / 384.0)
                s = (0.5 - a2 * (1.0 / 48.0) + a2 * a2 * (1.0 / 3840.0)) * dt
            else:
                ang = math.sqrt(a2)
                c = math.cos(0.5 * ang)
                s = math.sin(0.5 * ang) * dt / ang
            rw, rx, ry, rz = c, s * wx, s * wy, s * wz
            w = rw * q[0] - rx * q[1] - ry * q[2] - rz * q[3]
            x = rw * q[1] + rx * q[0] + ry * q[3] - rz * q[2]
            y = rw * q[2] - rx * q[3] + ry * q[0] + rz * q[1]
            z = rw * q[3] + rx * q[2] - ry * q[1] + rz * q[0]
        inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        q[0] = w * inv
        q[1] = x * inv
        q[2] = y * inv
        q[3] = z * inv


# ----------------------------------------------------------------------------- node loops on threads
# With ``node_split`` (prism.parallel.node_chunk_split: a rigid body's master and surface nodes in one
# range) of more than one range, advance runs the node loops of a step in those ranges on Numba's
# threads, each range in node order: the same state to the bit as the serial loops. Three parallel
# regions per step: (half-step predictor + first half kick), (drift + surface nodes placed + the
# range's forces zeroed for compute_forces, so their cache lines stay with the thread),
# (second half kick + surface nodes' velocities); the kicks' constraint work and dissipation are
# summed per range (``ranges.node_work`` of prism.parallel.ParallelRanges) and added in range order.
@njit(parallel=True, **NJ_NO_NRT)
def _predict_and_kick_in_chunks(split, chunk_acc, dt, hdt, nodes, loads):
    """Per node range of ``split`` on the threads: the half-step predictor and the first half kick
    of the node loop (no loads); each range's work and dissipation into its row of ``chunk_acc``."""
    for ch in prange(split.shape[0] - 1):
        i0 = split[ch]
        i1 = split[ch + 1]
        _predict_range(i0, i1, dt, nodes)
        w, d = _kick_nodes(i0, i1, hdt, nodes, loads)
        chunk_acc[ch, NODE_CHUNK_WORK] = w
        chunk_acc[ch, NODE_CHUNK_DISSIPATED] = d


@njit(parallel=True, **NJ_NO_NRT)
def _drift_and_place_in_chunks(split, dt, nodes):
    """Per node range of ``split`` on the threads: the drift, the surface nodes placed on their
    masters and the range's forces zeroed."""
    force, torque = nodes.force, nodes.torque
    for ch in prange(split.shape[0] - 1):
        i0 = split[ch]
        i1 = split[ch + 1]
        _drift_range(i0, i1, dt, nodes)
        _update_slaves_range(i0, i1, nodes, True)
        # the step's forces start from zero, each range's rows zeroed by the thread that kicks them
        for i in range(i0, i1):
            for k in range(3):
                force[i, k] = 0.0
                torque[i, k] = 0.0


@njit(parallel=True, **NJ_NO_NRT)
def _kick_and_follow_in_chunks(split, chunk_acc, hdt, nodes, loads, follow):
    """Per node range of ``split`` on the threads: the second half kick of the node loop (no loads)
    and, if ``follow``, the surface nodes' velocities from their masters'."""
    for ch in prange(split.shape[0] - 1):
        i0 = split[ch]
        i1 = split[ch + 1]
        w, d = _kick_nodes(i0, i1, hdt, nodes, loads)
        chunk_acc[ch, NODE_CHUNK_WORK] = w
        chunk_acc[ch, NODE_CHUNK_DISSIPATED] = d
        if follow:
            _update_slaves_range(i0, i1, nodes, False)


@njit(**NJ_NO_NRT)
def _add_chunk_work(chunk_acc, acc):
    for ch in range(chunk_acc.shape[0]):
        acc[ACC_WORK_EXTERNAL] += chunk_acc[ch, NODE_CHUNK_WORK]
        acc[ACC_DISSIPATED] += chunk_acc[ch, NODE_CHUNK_DISSIPATED]


@njit(**NJ_NO_NRT)
def kinetic_energies(mass, inertia, aspherical, vel, quat, angmom):
    """(translational, rotational) kinetic energy [J] at the (synchronised) state."""
    et = 0.0
    er = 0.0
    for i in range(mass.shape[0]):
        et += 0.5 * mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
        if aspherical[i]:
            bx, by, bz = rotate_inv_xyz(quat[i][0], quat[i][1], quat[i][2], quat[i][3], angmom[i, 0], angmom[i, 1], angmom[i, 2])
            er += 0.5 * (bx * bx / inertia[i, 0] + by * by / inertia[i, 1] + bz * bz / inertia[i, 2])
        elif inertia[i, 0] > 0.0:
            er += 0.5 * (angmom[i, 0] ** 2 + angmom[i, 1] ** 2 + angmom[i, 2] ** 2) / inertia[i, 0]
    return et, er


@njit(**NJ_NO_NRT)
def leapfrog_term(dt, mass, inertia, aspherical, fixed, quat, force, torque, gravity):
    """−dt²/8·Σ (|F + m·g|²/m + T·I⁻¹·T) [J] over the nodes the kicks move (not rigid slaves, whose
    forces are their masters'; no translation term for an imposed velocity, no rotation term for a
    fixed rotation), F, T the forces and moments at the state's step. Added to the synchronised
    kinetic energy it is ½ v(n−½)·M v(n+½), the kinetic part of the kick–drift–kick leapfrog's
    modified energy, which the step conserves exactly for forces linear in the positions (the
    trapezoid rule of their work is exact): the balance holds it, so that it measures the
    integrator's error and not the difference of the two kinetic energies (for a contact,
    (ω·dt)²/4 of its elastic energy)."""
    s = 0.0
    for i in range(mass.shape[0]):
        if fixed[i] & RIGID_SLAVE:
            continue
        if not fixed[i] & FIX_TRANSLATION and mass[i] > 0.0:
            fx = force[i, 0] + mass[i] * gravity[0]
            fy = force[i, 1] + mass[i] * gravity[1]
            fz = force[i, 2] + mass[i] * gravity[2]
            s += (fx * fx + fy * fy + fz * fz) / mass[i]
        if fixed[i] & FIX_ROTATION:
            continue
        if aspherical[i]:
            bx, by, bz = rotate_inv_xyz(quat[i][0], quat[i][1], quat[i][2], quat[i][3], torque[i, 0], torque[i, 1],
                                        torque[i, 2])
            s += bx * bx / inertia[i, 0] + by * by / inertia[i, 1] + bz * bz / inertia[i, 2]
        elif inertia[i, 0] > 0.0:
            s += (torque[i, 0] ** 2 + torque[i, 1] ** 2 + torque[i, 2] ** 2) / inertia[i, 0]
    return -0.125 * dt * dt * s


@njit(**NJ_NO_NRT)
def gravity_potential(mass, pos, gravity):
    u = 0.0
    for i in range(mass.shape[0]):
        u -= mass[i] * (gravity[0] * pos[i, 0] + gravity[1] * pos[i, 1] + gravity[2] * pos[i, 2])
    return u


@njit(**NJ_NO_NRT)
def _find_bad(pos, vel, angmom):
    """First node with a non-finite quantity, and which quantity (index into QUANTITY_NAMES)."""
    for i in range(pos.shape[0]):
        for k in range(3):
            if not math.isfinite(pos[i, k]):
                return i, QUANTITY_POSITION
            if not math.isfinite(vel[i, k]):
                return i, QUANTITY_VELOCITY
            if not math.isfinite(angmom[i, k]):
                return i, QUANTITY_ANGULAR_MOMENTUM
    return -1, QUANTITY_ENERGY


@njit(**NJ_NO_NRT)
def _fastest_node(vel):
    best, arg = -1.0, 0
    for i in range(vel.shape[0]):
        s = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
        if s > best:
            best, arg = s, i
    return arg


# ----------------------------------------------------------------------------- the time loop
@njit(inline="always", **NJ)
def _first_half(dt, hdt, t, nodes, loads, acc, ranges, chunked):
    """Steps 1–2 of a step from ``t``: the half-step predictor, the first half kick (with the loads'
    impulse over [t, t + ½dt]), the drift and the surface nodes placed on their masters; in the node
    ranges of ``ranges`` on the threads if ``chunked`` (which also zero the forces there)."""
    if chunked:
        _predict_and_kick_in_chunks(ranges.node_split, ranges.node_work, dt, hdt, nodes, loads)
        _add_chunk_work(ranges.node_work, acc)
        _kick_loads(t, t + hdt, nodes, loads, acc)
        _drift_and_place_in_chunks(ranges.node_split, dt, nodes)
    else:
        _half_step_predictor(dt, nodes)
        _kick(hdt, t, t + hdt, nodes, loads, acc)
        _drift(dt, nodes)
        _update_slaves(nodes, True)


@njit(inline="always", **NJ)
def _second_half(hdt, t, nodes, loads, acc, ranges, chunked):
    """Step 4 of a step to ``t``: the second half kick with the new forces (and the loads' impulse
    over [t − ½dt, t]) and the surface nodes' velocities from their masters'."""
    if chunked:
        # with loads, their impulses (on a rigid master too) come before the surface nodes follow
        with_loads = loads.node.shape[0] > 0
        _kick_and_follow_in_chunks(ranges.node_split, ranges.node_work, hdt, nodes, loads, not with_loads)
        _add_chunk_work(ranges.node_work, acc)
        if with_loads:
            _kick_loads(t - hdt, t, nodes, loads, acc)
            _update_slaves(nodes, False)
    else:
        _kick(hdt, t - hdt, t, nodes, loads, acc)
        _update_slaves(nodes, False)


@njit(inline="always", **NJ)
def _stop(status, code, step, node, quantity):
    """Fill ``status`` (slots STATUS_* of :mod:`prism.integrate.slots`); True."""
    status[STATUS_CODE] = code
    status[STATUS_STEP] = step
    status[STATUS_NODE] = node
    status[STATUS_QUANTITY] = quantity
    return True


@njit(inline="always", **NJ)
def _energy_guard(nodes, gravity, control, dt):
    """The runaway and balance guards (see :func:`advance`) at the current state (time step ``dt``):
    the quantity that fails (QUANTITY_ENERGY, QUANTITY_BALANCE) or -1."""
    energy, acc, guard = control.energy, control.acc, control.guard
    et, er = kinetic_energies(nodes.mass, nodes.inertia, nodes.aspherical, nodes.vel, nodes.quat, nodes.angmom)
    ub = (energy[ENERGY_AXIAL] + energy[ENERGY_SHEAR] + energy[ENERGY_BENDING] + energy[ENERGY_TWISTING]
          + energy[ENERGY_CONTACT])
    ug = gravity_potential(nodes.mass, nodes.pos, gravity)
    ul = leapfrog_term(dt, nodes.mass, nodes.inertia, nodes.aspherical, nodes.fixed, nodes.quat, nodes.force,
                       nodes.torque, gravity)
    ref = guard[GUARD_SCALE] + abs(acc[ACC_WORK_EXTERNAL]) + abs(acc[ACC_DISSIPATED]) + abs(ug - guard[GUARD_GRAVITY0])
    made = abs(et + er + ul + ub + ug - acc[ACC_WORK_EXTERNAL] + acc[ACC_DISSIPATED] - guard[GUARD_E0])
    if et + er + ub > RUNAWAY_FACTOR * ref + 1e-300:
        return QUANTITY_ENERGY
    return QUANTITY_BALANCE if made > guard[GUARD_BALANCE] * ref + 1e-300 else -1


@njit(inline="always", **NJ)
def _stops(s, step0, dt, nodes, gravity, n_cand, cargs, control, e_cross):
    """The guards and the refresh test after step ``s`` of the call (``step0`` the step on entry):
    True, with ``control.status`` filled, if the loop must stop there. ``e_cross``: the contact
    energy from which some contact could be crossing."""
    pos, vel, angmom = nodes.pos, nodes.vel, nodes.angmom
    energy, status = control.energy, control.status
    step = step0 + s + 1
    # cheap per-step finiteness check on one accumulated scalar
    chk = 0.0
    for i in range(pos.shape[0]):
        chk += vel[i, 0] + vel[i, 1] + vel[i, 2] + angmom[i, 0] + angmom[i, 1] + angmom[i, 2]
    if not math.isfinite(chk) or not math.isfinite(energy[ENERGY_AXIAL] + energy[ENERGY_SHEAR]
                                                   + energy[ENERGY_CONTACT]):
        node, qty = _find_bad(pos, vel, angmom)
        return _stop(status, STATUS_NONFINITE, step, node, qty)
    if energy[ENERGY_CONTACT] >= e_cross:
        row, _ = deepest_crossing(cargs, n_cand, control.guard[GUARD_CROSSING])
        if row >= 0:
            return _stop(status, STATUS_CROSSING, step, row, QUANTITY_CROSSING)
    check_every = control.check_every
    # by the state's step, not the call's, and before the refresh test: a loop that returns often
    # (for a refresh at every step of a pile that blows up, every few dozen steps in a jittering
    # one) would otherwise never reach a check
    if check_every > 0 and step % check_every == 0:
        qty = _energy_guard(nodes, gravity, control, dt)
        if qty >= 0:
            return _stop(status, STATUS_RUNAWAY, step, _fastest_node(vel), qty)
    # a refresh when some node may have used up the margin, or when the skip bounds have grown
    # stale: the rows evaluated beyond the count after the last refresh reached their budget
    half_margin = control.half_margin
    if half_margin > 0.0 and (_moved_beyond(pos, vel, cargs.ref_pos, dt, half_margin)
                              or cargs.stale[STALE_EXCESS] > cargs.stale[STALE_BUDGET]):
        status[STATUS_CODE] = STATUS_REFRESH
        status[STATUS_STEP] = step
        return True
    return False


@njit(**NJ_NO_NRT)
def advance(n_steps, dt, t0, step0, nodes, bonds, loads, n_cand, cargs, friction, ranges, control):
    """Advance ``n_steps`` steps of ``dt`` in compiled code; the state arrays are updated in place.

    The time at step k is ``t0 + k·dt`` (``t0`` = the time origin of the run, ``step0`` = the step
    on entry), so the trajectory does not depend on how a run is split into calls.

    ``nodes`` (:class:`prism.node_arrays.NodeArrays`): the nodes' model and state arrays; its
    ``force``/``torque`` must hold the forces at the current state on entry (see
    :func:`prism.forces.compute_forces`) and hold those of the final state on return. ``bonds``:
    the bonds' arrays by name (:class:`prism.bonds.BondArrays`: the model's parameters and the
    bonds' state, updated in place); ``loads`` (:class:`prism.integrate.arrays.Loads`): gravity,
    local damping and the external loads; ``n_cand``, ``cargs``, ``friction``: the candidates to
    evaluate, the contact arrays (:class:`prism.contact.kernel_arrays.ContactArrays`) and whether
    any has friction; ``ranges`` (:class:`prism.parallel.ParallelRanges`): the bond and node loops'
    ranges on the threads (see "node loops on threads" above; one range: serial) and their work
    arrays; ``control`` (:class:`prism.integrate.arrays.RunControl`): the running totals ``acc``
    (slots ACC_* of :mod:`prism.contact.slots`; the plastic work is part of the dissipated
    energy), the last force evaluation's ``energy``, the guards' references ``guard``, the stop
    report ``status`` (slots GUARD_*, STATUS_* of :mod:`prism.integrate.slots`), ``check_every``
    and ``half_margin``.

    Every ``check_every`` steps, with the reference ``R = scale + |W_ext| + D + |ΔU_g|``,
    the run stops with STATUS_RUNAWAY if the kinetic plus elastic energy exceeds RUNAWAY_FACTOR × R
    (quantity "energy") or if the energy balance ``|E − E(0)|`` exceeds the balance fraction × R
    (quantity "energy balance": energy made, e.g. by a contact law at too large a dt, shows as
    kinetic energy and dissipation growing together, which the first test admits). At every step a
    contact whose overlap reaches the core-crossing fraction of its smaller rounding radius stops
    it with STATUS_CROSSING (:mod:`prism.contact.crossing`; inf: off). Non-finite values stop it
    with STATUS_NONFINITE. A node that may have moved ``half_margin`` since the last refresh, or
    stale skip bounds, stop it with STATUS_REFRESH. ``status`` receives [code, step, node (the
    candidate row for STATUS_CROSSING), quantity]; the function returns the number of steps
    completed (the state is that of the last good step only for STATUS_OK; callers must discard it
    otherwise).
    """
    acc = control.acc
    hdt = 0.5 * dt
    t = t0 + step0 * dt          # time from the integer step: independent of how a run is chunked
    control.status[STATUS_CODE] = STATUS_OK
    # the contact energy at which some contact could be crossing (O(candidates) once per call: the
    # candidates change only at a refresh, which ends a call)
    e_cross = crossing_energy(cargs, n_cand, control.guard[GUARD_CROSSING]) if n_cand > 0 else math.inf
    chunked = ranges.node_split.shape[0] > 2
    for s in range(n_steps):
        _first_half(dt, hdt, t, nodes, loads, acc, ranges, chunked)
        t = t0 + (step0 + s + 1) * dt
        compute_forces(nodes, bonds, control.energy, t, n_cand, cargs, dt, friction, acc, ranges, chunked)
        _second_half(hdt, t, nodes, loads, acc, ranges, chunked)
        if cargs.damp_pending.shape[0] > 0:
            damping_dissipation(cargs, nodes.vel, dt, acc)
        if _stops(s, step0, dt, nodes, loads.gravity, n_cand, cargs, control, e_cross):
            return s + 1
    return n_steps
