"""The time loop's own arguments by name: :class:`Loads` (what the kicks add to the internal forces)
and :class:`RunControl` (the running totals, the guards and the stop report of a run).

With :class:`prism.node_arrays.NodeArrays`, :class:`prism.bonds.BondArrays`,
:class:`prism.contact.kernel_arrays.ContactArrays` and :class:`prism.parallel.ParallelRanges` they
are the few arguments of :func:`prism.integrate.leapfrog.advance`. A namedtuple is a Numba tuple
type whose fields are resolved when the loop is compiled: reading one costs nothing at run time.
"""
from __future__ import annotations

from collections import namedtuple

__all__ = ["Loads", "LOAD_FIELDS", "load_arrays", "RunControl", "RUN_CONTROL_FIELDS"]

#: (field, what it holds) of :class:`Loads`: the model's gravity, local damping and external loads
LOAD_FIELDS = (
    ("gravity", "(3,) gravitational acceleration [m/s^2]"),
    ("local_damping", "Cundall local damping coefficient λ (0: off)"),
    ("node", "(nl,) int64: the node each load acts on"),
    ("force", "(nl, 3) the load [N], in space or in the body frame of frame_node"),
    ("window", "(nl, 2) the time window [t0, t1) in which it acts [s]"),
    ("frame_node", "(nl,) int64: the node whose rotation the load follows, -1: fixed in space"),
)

Loads = namedtuple("Loads", [f[0] for f in LOAD_FIELDS])
Loads.__doc__ = "What the kicks add to the internal forces, by name (:data:`LOAD_FIELDS`)."


def load_arrays(model) -> Loads:
    """The :class:`Loads` of ``model`` (its own arrays, no copies)."""
    return Loads(model.gravity, model.local_damping, model.load_node, model.load_force, model.load_window,
                 model.load_frame_node)


#: (field, what it holds) of :class:`RunControl`: updated in place by the loop (acc, energy,
#: status) or read (guard and the two thresholds)
RUN_CONTROL_FIELDS = (
    ("acc", "(3,) running totals: external work, dissipation, plastic work (slots ACC_* of prism.contact.slots)"),
    ("energy", "(6,) the last force evaluation's energies and touching contacts (slots ENERGY_*)"),
    ("guard", "(5,) the guards' references (slots GUARD_* of prism.integrate.slots)"),
    ("status", "(4,) int64: why and where the loop stopped (slots STATUS_* of prism.integrate.slots)"),
    ("check_every", "the energy guards run every this many steps (0: never)"),
    ("half_margin", "a refresh when a node may have moved this far since the last one [m] (0: no contacts)"),
)

RunControl = namedtuple("RunControl", [f[0] for f in RUN_CONTROL_FIELDS])
RunControl.__doc__ = "A run's totals, guards and stop report, by name (:data:`RUN_CONTROL_FIELDS`)."
