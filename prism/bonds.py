"""Elastic 6-DOF bonds along grid connections: stiffness defaults and the Numba force kernel.

Stiffnesses (defaults, from the node material E, ν and connection radius r, rest length L; as Yade
sets them but without its hidden 2r/L scaling of shear):

    kn  = E·π·r²/L        axial
    ks  = 12·E·I/L³       shear        I = π r⁴/4
    kr  = E·I/L           bending
    ktw = G·J/L           twisting     J = π r⁴/2,  G = E / (2(1+ν))

These are decoupled springs, as in Yade, not a consistent beam stiffness matrix.

Deformation measures (total, objective: zero for any rigid motion of the pair)
-------------------------------------------------------------------------------
* axial: ``u_n = |x_j − x_i| − L``, force ``kn·u_n`` along the current axis ``e`` (central);
* shear: both nodes carry a material point at the bond's rest midpoint (``bond_attach`` in each
  node's body frame); the transverse part of their gap ``g = p_j − p_i`` is ``u_s = g − (g·e)e`` and
  the shear force ``−ks·u_s`` acts on j (and ``+ks·u_s`` on i) at their common midpoint
  ``c = (p_i + p_j)/2``, so the moment of the shear force is taken about the bond midpoint;
* rotation: the relative rotation ``δ = conj(q_i) ⊗ q_j ⊗ conj(rot0)`` as a rotation vector θ
  (space frame), split into twist ``(θ·e)e`` and bending ``θ − (θ·e)e``; the couple
  ``M = kr·θ_bend + ktw·θ_twist`` acts as ``−M`` on j and ``+M`` on i.

Forces are exactly equal and opposite and the couples cancel, and the shear force acts at one point
for both nodes, so total linear and angular momentum are conserved to round-off.

Strength limits (optional): a bond breaks, for good, when its axial tension exceeds
``bond_strength[b, 0]`` [N], its shear force ``bond_strength[b, 1]`` [N] or its bending moment
``bond_strength[b, 2]`` [N·m].

Axial plasticity and rupture (optional; wires)
----------------------------------------------
With a finite yield force N_y (``Model.bond_yield_force``; ``inf`` = elastic, the default) the axial
force is ``N = kn·(u_n − u_p)``, u_p the plastic elongation (``State.bond_plastic_elongation``).
Linear isotropic hardening: the yield surface is ``|N| = N_y + H·κ/L``, κ the accumulated plastic
elongation ``Σ|Δu_p|`` (``State.bond_plastic_path``) and H (``Model.bond_hardening``) the force
gained per unit of plastic *strain* κ/L [N] (for a wire of section A: H = A·E·E_t/(E − E_t) with
E_t the tangent modulus of the σ–ε curve; the force–elongation slope after yield is then
kn·(H/L)/(kn + H/L) = A·E_t/L). Yield is symmetric in tension and compression (a thin wire would
buckle in compression first; there is no compression cap). Each evaluation does the exact return
mapping of the elastic trial force ``N_tr = kn·(u_n − u_p)``: if ``|N_tr| > N_y + H·κ/L``,
``Δκ = (|N_tr| − N_y − H·κ/L) / (kn + H/L)``, ``u_p += sign(N_tr)·Δκ``, ``κ += Δκ`` (flow starts
only 1e-12 relative above the surface, :data:`YIELD_TOLERANCE`, so that re-evaluating a state is
idempotent).
The plastic work of the step is ``½(N_prev + N)·Δu_p`` (``N_prev`` = ``State.bond_axial_force``,
the previous evaluation's force): with the leapfrog's trapezoidal work of the bond forces this
makes ``ΔU_axial + ΔW_plastic`` equal the work done on the bond, so the energy balance closes to
round-off. It is added to the dissipated energy (``acc[1]``) and to ``acc[2]`` (plastic work). The
elastic energy is ``½kn(u_n − u_p)²``. Bending, shear and twisting stay elastic.

Rupture (break mode 4): a bond whose total axial strain ``u_n / L`` reaches its rupture strain ε_r
(``Model.bond_rupture_strain``, ``inf`` = none) breaks for good, before the return mapping. The
energy it held, ``½·N_prev·(u_n − u_p)`` for the axial part (consistent with the leapfrog's
trapezoidal work, like the plastic work) plus the shear, bending and twisting energies at the
breaking configuration, is counted as dissipated. A break by the strength limits (modes 1–3, tested
after the return mapping) releases the same energy, with the plastic elongation from before that
evaluation: a bond that breaks carries no force at that evaluation, so its flow then did not happen.

Break modes in ``break_log``: 1 = tension strength, 2 = shear strength, 3 = bending strength,
4 = rupture strain.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .geometry.rotation import rotate_xyz
from .parallel import split_ranges

__all__ = ["default_bond_stiffness", "wire_bond_parameters", "bond_forces", "bond_forces_in_chunks",
           "bond_chunk_split", "bond_ranges", "bond_deferral", "BondWork", "bond_work", "PARALLEL_BOND_CHUNKS",
           "PARALLEL_MIN_BONDS", "BOND_ENERGY_TERMS", "BREAK_TENSION", "BREAK_SHEAR", "BREAK_BENDING",
           "BREAK_RUPTURE"]

BREAK_TENSION = 1   #: break_log modes
BREAK_SHEAR = 2
BREAK_BENDING = 3
BREAK_RUPTURE = 4
#: plastic flow starts only when |N_tr| > YIELD_TOLERANCE·(N_y + H·κ/L); the return mapping puts N on
#: the surface to a few ulps, so re-evaluating the same state (Simulation.update_forces, a resumed
#: run) does not flow again and a resume is bit-identical
YIELD_TOLERANCE = 1.0 + 1e-12

#: order of the energy terms returned in ``bond_forces``' energy array
BOND_ENERGY_TERMS = ("axial", "shear", "bending", "twisting")


def default_bond_stiffness(young, poisson, radius, length):
    """(kn, ks, kr, ktw) of a connection; arguments broadcast (SI units)."""
    young, poisson = np.asarray(young, float), np.asarray(poisson, float)
    r, L = np.asarray(radius, float), np.asarray(length, float)
    if np.any(~(L > 0)):
        raise ValueError("bond rest length must be positive (two nodes at the same place?)")
    if np.any(~(r > 0)):
        raise ValueError("bond radius must be positive")
    area = np.pi * r ** 2
    second_moment = np.pi * r ** 4 / 4.0
    polar = np.pi * r ** 4 / 2.0
    shear_mod = young / (2.0 * (1.0 + poisson))
    return (young * area / L, 12.0 * young * second_moment / L ** 3, young * second_moment / L,
            shear_mod * polar / L)


def wire_bond_parameters(wire, radius, kn, length):
    """(N_y [N], H [N per unit plastic strain], ε_r) of a wire bond of ``radius`` [m], axial
    stiffness ``kn`` [N/m] and rest ``length`` [m] made of ``wire`` (a
    :class:`prism.model.WireMaterial`).

    N_y = σ_y·π r²; the bond's Young's modulus is E = kn·L/(π r²), and H = A·E·E_t/(E − E_t), so
    that the force–elongation slope after yield is A·E_t/L. Raises ValueError if E_t ≥ E.
    """
    r, kn, L = float(radius), float(kn), float(length)
    if not (r > 0 and L > 0 and kn > 0):
        raise ValueError("a wire bond needs a positive radius, rest length and axial stiffness")
    area = np.pi * r * r
    young = kn * L / area
    et = wire.tangent_modulus
    if not et < young:
        raise ValueError(f"wire {wire.name!r}: tangent_modulus {et:.4g} Pa must be below the bond's "
                         f"Young's modulus {young:.4g} Pa")
    return wire.yield_stress * area, area * young * et / (young - et), wire.rupture_strain


#: the bonds are evaluated in ``Simulation.bond_chunks`` ranges on Numba's threads, by default this
#: many, from ``PARALLEL_MIN_BONDS`` intact-or-not bonds on (below it serially: a parallel region's
#: start and join cost about as much as a few hundred bonds). Fixed numbers, not the machine's thread
#: count, so that results do not depend on the machine (see :func:`bond_forces_in_chunks`).
PARALLEL_BOND_CHUNKS = 2
PARALLEL_MIN_BONDS = 1024


def bond_chunk_split(bond_nodes, n_chunks):
    """Boundaries ``split`` (C + 1,) of C <= ``n_chunks`` consecutive bond ranges
    ``split[c]:split[c+1]`` of about equal length such that no node has bonds in two ranges (so
    they can run concurrently and add each node's terms in the same order as one serial pass;
    :func:`prism.parallel.split_ranges` with each node's first and last bond as a group).

    Boundaries fall between particles, as the scene builder adds each particle's bonds together;
    where there is none (one connected wire mesh numbered across), fewer ranges, down to one:
    ``[0, n]``."""
    bond_nodes = np.asarray(bond_nodes, dtype=np.int64)
    nb = len(bond_nodes)
    if not nb:
        return split_ranges(0, [], [], n_chunks)
    nodes = bond_nodes.ravel()
    idx = np.repeat(np.arange(nb), 2)
    n_nodes = int(nodes.max()) + 1
    first = np.full(n_nodes, nb, dtype=np.int64)
    last = np.full(n_nodes, -1, dtype=np.int64)
    np.minimum.at(first, nodes, idx)
    np.maximum.at(last, nodes, idx)
    used = last >= 0
    return split_ranges(nb, first[used], last[used], n_chunks)


def bond_ranges(bond_nodes, n_chunks):
    """Bond ranges for :func:`bond_forces_in_chunks`: those of :func:`bond_chunk_split` (no node in
    two ranges) if it finds ``n_chunks``; else (one connected wire mesh numbered across, where it
    finds fewer) ``n_chunks`` ranges of equal length, whose shared nodes :func:`bond_deferral`
    handles."""
    split = bond_chunk_split(bond_nodes, n_chunks)
    nb = len(bond_nodes)
    if len(split) - 1 < n_chunks and nb >= 2 * n_chunks:
        split = (nb * np.arange(n_chunks + 1, dtype=np.int64)) // n_chunks
    return split


def bond_deferral(bond_nodes, split):
    """Which bond ends of the ranges ``split`` add their terms after the ranges: (``defer`` (nb, 2)
    uint8, 1 where the end's node (side 0: node i, 1: node j) has bonds in a lower range than the
    bond's; ``defer_list`` (m,) int64, those ends as 2·b + side in bond order). Empty where no two
    ranges share a node."""
    bond_nodes = np.asarray(bond_nodes, dtype=np.int64)
    nb = len(bond_nodes)
    if len(split) <= 2 or not nb:
        return np.zeros((nb, 2), dtype=np.uint8), np.zeros(0, dtype=np.int64)
    rng = np.searchsorted(split, np.arange(nb), side="right") - 1
    owner = np.full(int(bond_nodes.max()) + 1, len(split), dtype=np.int64)
    np.minimum.at(owner, bond_nodes[:, 0], rng)
    np.minimum.at(owner, bond_nodes[:, 1], rng)
    defer = (owner[bond_nodes] < rng[:, None]).astype(np.uint8)
    return defer, np.flatnonzero(defer.ravel()).astype(np.int64)


#: the work arrays of the bond ranges (:func:`bond_forces_in_chunks`): per range (C, 8) sums, and
#: the deferred bond ends (:func:`bond_deferral`) with their (nb, 2, 6) force and moment records
BondWork = namedtuple("BondWork", ["chunk_acc", "defer", "rec", "defer_list"])


def bond_work(bond_nodes, split, chunk_acc=None) -> BondWork:
    """The work arrays for the bond ranges ``split`` (one range: the serial kernel's, all empty but
    ``chunk_acc``, which is a new (C, 8) array unless given)."""
    defer, defer_list = bond_deferral(bond_nodes, split)
    if chunk_acc is None:
        chunk_acc = np.zeros((max(len(split) - 1, 1), 8))
    if not len(defer_list):
        defer = np.zeros((0, 2), np.uint8)
    return BondWork(chunk_acc, defer, np.zeros((len(defer), 2, 6)), defer_list)


#: floating-point licence of the bond kernel: fused multiply–adds and reciprocals (no assumption
#: that values are finite, no reassociation): 1.3–1.5× faster (benchmarks/bond_kernel.py)
BOND_FASTMATH = {"contract", "arcp"}


_BOND_NJ = dict(cache=True, error_model="numpy", _nrt=False, fastmath=BOND_FASTMATH)   # no NRT: see contact.law


@njit(**_BOND_NJ)
def bond_forces(pos, quat, bond_nodes, kn, ks, kr, ktw, length0, attach, rot0, strength, broken,
                force, torque, energy, time, break_log, yield_force, hardening, rupture_strain,
                u_p, kappa, axial, acc, defer, rec):
    """Add every intact bond's forces and torques to ``force``/``torque`` (n, 3).

    ``energy`` is zeroed, then ``energy[0:4]`` receives the elastic energy (axial, shear, bending,
    twisting) [J].
    Bonds that exceed a strength limit or their rupture strain are marked in ``broken`` and logged in
    ``break_log`` (a (nb, 2) float array: time of failure, mode 1 = tension, 2 = shear, 3 = bending,
    4 = rupture); they carry no force from that evaluation on. Returns the number of bonds that
    broke in this call.

    Axial plasticity (see the module docstring): ``yield_force``, ``hardening``, ``rupture_strain``
    (nb,) are model parameters; ``u_p``, ``kappa`` (plastic elongation, accumulated plastic
    elongation) and ``axial`` (the axial force of the previous evaluation, then of this one) are
    updated in place. ``acc[1]`` (dissipated) receives the plastic work and the energy released by
    ruptures, ``acc[2]`` the plastic work. ``defer``, ``rec``: the work arrays of
    :func:`bond_forces_in_chunks` (not read here; any (0, 2) uint8 and (0, 2, 6) float64 arrays).
    """
    energy[:] = 0.0
    deferring = False
    return _bond_range(np.int64(0), bond_nodes.shape[0], pos, quat, bond_nodes, kn, ks, kr, ktw, length0, attach, rot0,
                       strength, broken, force, torque, energy, time, break_log, yield_force, hardening,
                       rupture_strain, u_p, kappa, axial, acc, deferring, defer, rec)


@njit(parallel=True, **_BOND_NJ)
def bond_forces_in_chunks(split, chunk_acc, defer, rec, defer_list, pos, quat, bond_nodes, kn, ks, kr, ktw,
                          length0, attach, rot0, strength, broken, force, torque, energy, time, break_log,
                          yield_force, hardening, rupture_strain, u_p, kappa, axial, acc):
    """:func:`bond_forces` with the bonds in the C = ``len(split) − 1`` ranges ``split[c]:split[c+1]``
    run on Numba's threads, each node's terms added in bond order as by :func:`bond_forces`: the
    same forces to the bit. A range writes the rows of ``force``/``torque`` of the nodes it owns
    (no lower range has bonds on them) and leaves its terms on the other nodes in ``rec``
    (``defer``, ``defer_list``: :func:`bond_deferral`; none where the ranges share no node, as
    :func:`bond_chunk_split` makes them), which are added after the ranges, in bond order: after the
    lower ranges' terms, as in the serial loop. ``chunk_acc`` (C, 8) is a work array: per range
    (energies (4), −, dissipated, plastic work, bonds broken), summed in range order into
    ``energy``, ``acc[1]``, ``acc[2]`` and the returned count (so energies and dissipation may
    differ from the serial sums in the last bits; the result does not depend on the thread count)."""
    n_chunks = split.shape[0] - 1
    deferring = defer_list.shape[0] > 0
    for ch in prange(n_chunks):
        row = chunk_acc[ch]
        for k in range(8):
            row[k] = 0.0
        row[7] = _bond_range(split[ch], split[ch + 1], pos, quat, bond_nodes, kn, ks, kr, ktw, length0, attach,
                             rot0, strength, broken, force, torque, row[0:4], time, break_log, yield_force,
                             hardening, rupture_strain, u_p, kappa, axial, row[4:7], deferring, defer, rec)
    for e in range(defer_list.shape[0]):
        b = defer_list[e] >> 1
        if broken[b]:                   # broken before or at this evaluation: no terms
            continue
        side = defer_list[e] & 1
        n = bond_nodes[b, side]
        for k in range(3):
            force[n, k] += rec[b, side, k]
            torque[n, k] += rec[b, side, 3 + k]
    n_broken = 0
    energy[:] = 0.0
    for ch in range(n_chunks):
        for k in range(4):
            energy[k] += chunk_acc[ch, k]
        acc[1] += chunk_acc[ch, 5]
        acc[2] += chunk_acc[ch, 6]
        n_broken += int(chunk_acc[ch, 7])
    return n_broken


@njit(inline="always", **_BOND_NJ)
def _add_or_record(deferred, dst, n, rec, b, side, col, x, y, z):
    """Add (x, y, z) to row n of ``dst``, or with ``deferred`` leave it in ``rec[b, side, col:col + 3]``
    for :func:`bond_forces_in_chunks` to add later (``a + (−x)`` is ``a − x`` to the bit)."""
    if deferred:
        rec[b, side, col] = x
        rec[b, side, col + 1] = y
        rec[b, side, col + 2] = z
    else:
        dst[n, 0] += x
        dst[n, 1] += y
        dst[n, 2] += z


@njit(**_BOND_NJ)
def _bond_range(b0, b1, pos, quat, bond_nodes, kn, ks, kr, ktw, length0, attach, rot0, strength, broken,
                force, torque, energy, time, break_log, yield_force, hardening, rupture_strain, u_p, kappa,
                axial, acc, deferring, defer, rec):
    """The bonds b0 <= b < b1 of :func:`bond_forces`: forces added, ``energy[0:4]``, ``acc[1]``,
    ``acc[2]`` accumulated (not zeroed); returns the number that broke. With ``deferring``, the
    force and moment of bond b on its end ``side`` (0: node i, 1: node j) go to ``rec[b, side]``
    instead where ``defer[b, side]`` (:func:`bond_deferral`)."""
    n_broken = 0
    for b in range(b0, b1):
        if broken[b]:
            continue
        i = bond_nodes[b, 0]
        j = bond_nodes[b, 1]
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        dz = pos[j, 2] - pos[i, 2]
        l = math.sqrt(dx * dx + dy * dy + dz * dz)
        ex, ey, ez = dx / l, dy / l, dz / l
        un = l - length0[b]
        up = u_p[b]
        fn = kn[b] * (un - up)               # > 0: tension; elastic trial force
        # material points at the rest midpoint, carried by each node
        qiw, qix, qiy, qiz = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
        qjw, qjx, qjy, qjz = quat[j, 0], quat[j, 1], quat[j, 2], quat[j, 3]
        aix, aiy, aiz = rotate_xyz(qiw, qix, qiy, qiz, attach[b, 0, 0], attach[b, 0, 1], attach[b, 0, 2])
        ajx, ajy, ajz = rotate_xyz(qjw, qjx, qjy, qjz, attach[b, 1, 0], attach[b, 1, 1], attach[b, 1, 2])
        gx = dx + ajx - aix
        gy = dy + ajy - aiy
        gz = dz + ajz - aiz
        ge = gx * ex + gy * ey + gz * ez
        usx, usy, usz = gx - ge * ex, gy - ge * ey, gz - ge * ez
        fsx, fsy, fsz = -ks[b] * usx, -ks[b] * usy, -ks[b] * usz      # shear force on j
        # relative rotation δ = conj(q_i) ⊗ q_j ⊗ conj(rot0), in i's body frame
        # r = conj(q_i) ⊗ q_j
        rw = qiw * qjw + qix * qjx + qiy * qjy + qiz * qjz
        rx = qiw * qjx - qix * qjw - qiy * qjz + qiz * qjy
        ry = qiw * qjy + qix * qjz - qiy * qjw - qiz * qjx
        rz = qiw * qjz - qix * qjy + qiy * qjx - qiz * qjw
        sw, sx, sy, sz = rot0[b, 0], -rot0[b, 1], -rot0[b, 2], -rot0[b, 3]
        dw = rw * sw - rx * sx - ry * sy - rz * sz
        dxq = rw * sx + rx * sw + ry * sz - rz * sy
        dyq = rw * sy - rx * sz + ry * sw + rz * sx
        dzq = rw * sz + rx * sy - ry * sx + rz * sw
        if dw < 0.0:
            dw, dxq, dyq, dzq = -dw, -dxq, -dyq, -dzq
        vn = math.sqrt(dxq * dxq + dyq * dyq + dzq * dzq)
        # rotation vector = (2 atan2(|v|, w) / |v|) v; small angles (the elastic case) by the series
        # of atan(x)/x, x = |v|/w < 0.01, exact to round-off (next term x^10/11 < 1e-20)
        if vn < 0.01 * dw:
            x2 = (vn / dw) ** 2
            scale = 2.0 / dw * (1.0 - x2 * (1.0 / 3.0 - x2 * (0.2 - x2 * (1.0 / 7.0 - x2 / 9.0))))
        else:
            scale = 2.0 * math.atan2(vn, dw) / vn
        tbx, tby, tbz = rotate_xyz(qiw, qix, qiy, qiz, scale * dxq, scale * dyq, scale * dzq)
        tt = tbx * ex + tby * ey + tbz * ez
        ttx, tty, ttz = tt * ex, tt * ey, tt * ez                  # twist part
        tbx, tby, tbz = tbx - ttx, tby - tty, tbz - ttz            # bending part
        mbx, mby, mbz = kr[b] * tbx, kr[b] * tby, kr[b] * tbz
        mtx, mty, mtz = ktw[b] * ttx, ktw[b] * tty, ktw[b] * ttz
        if un >= rupture_strain[b] * length0[b]:
            # rupture: the energy the bond held is released (axial part consistent with the
            # trapezoidal work of the leapfrog, see the module docstring)
            broken[b] = 1
            break_log[b, 0] = time
            break_log[b, 1] = 4
            n_broken += 1
            acc[1] += (0.5 * axial[b] * (un - up)
                       + 0.5 * ks[b] * (usx * usx + usy * usy + usz * usz)
                       + 0.5 * kr[b] * (tbx * tbx + tby * tby + tbz * tbz)
                       + 0.5 * ktw[b] * tt * tt)
            axial[b] = 0.0
            continue
        # axial return mapping (linear isotropic hardening); never taken for N_y = inf. Kept in
        # locals until the strength limits have been tested: a bond that breaks at this evaluation
        # carries no force in it, so its flow did not happen
        up_prev = up
        flowed = False
        dk = 0.0
        dup = 0.0
        y = yield_force[b] + hardening[b] / length0[b] * kappa[b]
        if abs(fn) > YIELD_TOLERANCE * y:
            flowed = True
            hl = hardening[b] / length0[b]
            dk = (abs(fn) - y) / (kn[b] + hl)
            dup = dk if fn > 0.0 else -dk
            up = up + dup
            fn = kn[b] * (un - up)
        # strength limits (squared comparisons: no square roots for unbreakable bonds)
        mode = 0
        if fn > strength[b, 0]:
            mode = 1
        elif fsx * fsx + fsy * fsy + fsz * fsz > strength[b, 1] * strength[b, 1]:
            mode = 2
        elif mbx * mbx + mby * mby + mbz * mbz > strength[b, 2] * strength[b, 2]:
            mode = 3
        if mode:
            # the energy the bond held is released, as at a rupture (with the plastic elongation
            # from before this evaluation's flow)
            broken[b] = 1
            break_log[b, 0] = time
            break_log[b, 1] = mode
            n_broken += 1
            acc[1] += (0.5 * axial[b] * (un - up_prev)
                       + 0.5 * ks[b] * (usx * usx + usy * usy + usz * usz)
                       + 0.5 * kr[b] * (tbx * tbx + tby * tby + tbz * tbz)
                       + 0.5 * ktw[b] * tt * tt)
            axial[b] = 0.0
            continue
        if flowed:
            u_p[b] = up
            kappa[b] += dk
            wp = 0.5 * (axial[b] + fn) * dup
            acc[1] += wp
            acc[2] += wp
        axial[b] = fn
        # forces: on j = −fn e + fs ; on i = opposite
        fjx = -fn * ex + fsx
        fjy = -fn * ey + fsy
        fjz = -fn * ez + fsz
        dj = deferring and defer[b, 1] != 0
        di = deferring and defer[b, 0] != 0
        _add_or_record(dj, force, j, rec, b, 1, 0, fjx, fjy, fjz)
        _add_or_record(di, force, i, rec, b, 0, 0, -fjx, -fjy, -fjz)
        # shear force acts at the common midpoint c = (p_i + p_j)/2
        cjx = 0.5 * (-dx + aix + ajx)       # c − x_j
        cjy = 0.5 * (-dy + aiy + ajy)
        cjz = 0.5 * (-dz + aiz + ajz)
        cix = cjx + dx                       # c − x_i
        ciy = cjy + dy
        ciz = cjz + dz
        mx = mbx + mtx
        my = mby + mty
        mz = mbz + mtz
        _add_or_record(dj, torque, j, rec, b, 1, 3, cjy * fsz - cjz * fsy - mx, cjz * fsx - cjx * fsz - my,
                       cjx * fsy - cjy * fsx - mz)
        _add_or_record(di, torque, i, rec, b, 0, 3, -(ciy * fsz - ciz * fsy - mx), -(ciz * fsx - cix * fsz - my),
                       -(cix * fsy - ciy * fsx - mz))
        energy[0] += 0.5 * kn[b] * (un - up) * (un - up)
        energy[1] += 0.5 * ks[b] * (usx * usx + usy * usy + usz * usz)
        energy[2] += 0.5 * kr[b] * (tbx * tbx + tby * tby + tbz * tbz)
        energy[3] += 0.5 * ktw[b] * tt * tt
    return n_broken
