"""Force assembly: every internal force and torque at one configuration, between the time loop
and the force models.

:func:`compute_forces` is the step's force stage (:func:`prism.integrate.leapfrog.advance` calls it
once per step, :meth:`prism.simulation.Simulation.update_forces` at an edited state): the bonds
(:mod:`prism.bonds`), then the contacts (:mod:`prism.contact.law`), then the rigid particles' forces
reduced to their master nodes. Gravity, the loads and local damping act in the integrator's kicks
(:mod:`prism.integrate.leapfrog`).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .bonds import bond_forces, bond_forces_in_chunks
from .contact.law import add_chunk_buffers, contact_forces, damping_pending
from .contact.slots import ENERGY_CONTACT, TOUCHING_CONTACTS
from .numba_options import NJ_NO_NRT

__all__ = ["compute_forces"]


@njit(**NJ_NO_NRT)
def compute_forces(nodes, bonds, energy, time, n_cand, cargs, dt, friction, acc, ranges, zeroed):
    """Zero (unless ``zeroed``: the caller did) and accumulate all internal forces/torques at the
    current configuration into ``nodes.force`` and ``nodes.torque`` (``nodes``: the nodes' arrays
    by name, :class:`prism.node_arrays.NodeArrays`) at ``time`` [s].

    ``energy`` (6,) receives the bonds' axial, shear, bending and twisting energies, the contacts'
    elastic energy and the number of touching contacts (slots ENERGY_AXIAL … TOUCHING_CONTACTS of
    :mod:`prism.contact.slots`). ``n_cand`` (the candidates to evaluate) = 0 skips contacts
    entirely; ``cargs`` is ContactEngine.kernel_args() (the contact arrays by name,
    :class:`prism.contact.kernel_arrays.ContactArrays`); ``dt`` the step (0: an evaluation outside
    the time loop), ``friction`` whether any contact has friction.
    ``bonds``: the bonds' arrays by name (:class:`prism.bonds.BondArrays`,
    :func:`prism.bonds.bond_arrays`; see :func:`prism.bonds.kernel.bond_forces`);
    ``acc[ACC_PLASTIC_WORK]`` receives their plastic work, ``acc[ACC_DISSIPATED]`` the contacts'
    dissipation. ``ranges`` (:class:`prism.parallel.ParallelRanges`): with a ``bond_split``
    (:func:`prism.parallel.bond_ranges`) of more than one range the bonds run in those ranges on
    Numba's threads (:func:`prism.bonds.kernel.bond_forces_in_chunks`, work arrays ``bond_work``:
    :class:`prism.bonds.BondWork`).
    With a ``node_split`` (:func:`prism.parallel.node_chunk_split`) of more than one range, the
    contact kernel's prologue runs in those ranges (``body_split``: :func:`prism.parallel.body_ranges`),
    and its parallel chunks' force buffers are added, and the rigid particles' forces reduced to
    their masters, in those ranges on the threads (:func:`_reduce_in_chunks`): the same forces to
    the bit.
    """
    pos, quat, node_master, force, torque = nodes.pos, nodes.quat, nodes.node_master, nodes.force, nodes.torque
    bond_split, node_split = ranges.bond_split, ranges.node_split
    if not zeroed:
        force[:, :] = 0.0
        torque[:, :] = 0.0
    if bond_split.shape[0] > 2:
        nb = bond_forces_in_chunks(bond_split, bonds, ranges.bond_work, pos, quat, force, torque, energy, time, acc)
    else:
        nb = bond_forces(bonds, ranges.bond_work, pos, quat, force, torque, energy, time, acc)
    energy[ENERGY_CONTACT] = 0.0
    energy[TOUCHING_CONTACTS] = 0.0
    if n_cand > 0:
        e, nt = contact_forces(nodes, cargs, dt, friction, acc, node_split, ranges.body_split)
        energy[ENERGY_CONTACT] = e
        energy[TOUCHING_CONTACTS] = nt
        if dt == 0.0:
            # an evaluation outside the time loop (Simulation.update_forces): at whole-step
            # velocities, the dampers' next kick is booked from them
            damping_pending(cargs)
    if node_split.shape[0] > 2:
        # the contact chunks' buffers (chunks 1 …), if the kernel ran in chunks, then the reduction
        n_buffers = cargs.chunk_acc.shape[0] - 1 if n_cand > 0 else 0
        _reduce_in_chunks(node_split, cargs.chunk_force, cargs.chunk_torque, n_buffers, pos, node_master, force, torque)
    else:
        _reduce_range(np.int64(0), node_master.shape[0], pos, node_master, force, torque)
    return nb


@njit(**NJ_NO_NRT)
def _reduce_range(i0, i1, pos, node_master, force, torque):
    """Rigid particles: the forces and moments on the surface nodes among i0 … i1 − 1 reduce
    exactly to their master node (in the same range), in node order; the surface nodes' rows are
    zeroed."""
    for i in range(i0, i1):
        m = node_master[i]
        if m < 0:
            continue
        rx, ry, rz = pos[i, 0] - pos[m, 0], pos[i, 1] - pos[m, 1], pos[i, 2] - pos[m, 2]
        fx, fy, fz = force[i, 0], force[i, 1], force[i, 2]
        force[m, 0] += fx
        force[m, 1] += fy
        force[m, 2] += fz
        torque[m, 0] += ry * fz - rz * fy + torque[i, 0]
        torque[m, 1] += rz * fx - rx * fz + torque[i, 1]
        torque[m, 2] += rx * fy - ry * fx + torque[i, 2]
        force[i, 0] = force[i, 1] = force[i, 2] = 0.0
        torque[i, 0] = torque[i, 1] = torque[i, 2] = 0.0


@njit(parallel=True, **NJ_NO_NRT)
def _reduce_in_chunks(split, chunk_force, chunk_torque, n_buffers, pos, node_master, force, torque):
    """Per node range of ``split`` on the threads: the contact chunks' buffers added
    (:func:`prism.contact.law.add_chunk_buffers`), then the rigid reduction (:func:`_reduce_range`);
    each node's and each master's sums in the serial order."""
    for ch in prange(split.shape[0] - 1):
        add_chunk_buffers(split[ch], split[ch + 1], chunk_force, chunk_torque, n_buffers, force, torque)
        _reduce_range(split[ch], split[ch + 1], pos, node_master, force, torque)
