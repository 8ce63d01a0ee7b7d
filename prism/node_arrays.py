"""The nodes' arrays every compiled stage of a time step reads, by name: :class:`NodeArrays`.

The time loop (:mod:`prism.integrate.leapfrog`), the force assembly (:mod:`prism.forces`) and the
contact law (:mod:`prism.contact.law`) take one ``nodes`` argument instead of a dozen arrays. A
namedtuple of arrays is a Numba tuple type whose fields are resolved when a kernel is compiled:
reading ``nodes.pos`` costs nothing at run time. The arrays are the model's and the state's own
(no copies): a kernel that writes ``nodes.vel`` writes the state.
"""
from __future__ import annotations

from collections import namedtuple

__all__ = ["NodeArrays", "NODE_ARRAY_FIELDS", "node_arrays"]

#: (field, what it holds) of :class:`NodeArrays`: the model's per-node parameters (read only), the
#: state (advanced in place) and the force buffers of one force evaluation.
NODE_ARRAY_FIELDS = (
    ("mass", "(n,) mass of every node; a rigid particle's master: the particle's [kg]"),
    ("inertia", "(n, 3) principal moments of inertia [kg m^2]"),
    ("aspherical", "(n,) uint8: 1 = rotation by the Allen-Tildesley scheme (unequal moments)"),
    ("fixed", "(n,) uint8 bit mask FIX_TRANSLATION | FIX_ROTATION | RIGID_SLAVE (prism.model)"),
    ("node_master", "(n,) int64: master node of a rigid particle's surface node, else -1"),
    ("body_offset", "(n, 3) a surface node's position in its master's body frame [m]"),
    ("body_qrel", "(n, 4) a surface node's orientation relative to its master"),
    ("pos", "(n, 3) positions [m]"),
    ("vel", "(n, 3) velocities [m/s]"),
    ("quat", "(n, 4) orientations (w, x, y, z), principal frame -> space"),
    ("angmom", "(n, 3) space-frame angular momenta [kg m^2/s]"),
    ("qhalf", "(n, 4) work: the aspherical nodes' half-step orientations"),
    ("force", "(n, 3) internal force on every node at the current configuration [N]"),
    ("torque", "(n, 3) internal moment on every node [N m]"),
)

NodeArrays = namedtuple("NodeArrays", [f[0] for f in NODE_ARRAY_FIELDS])
NodeArrays.__doc__ = "The nodes' arrays by name (:data:`NODE_ARRAY_FIELDS` says what each holds)."


def node_arrays(model, state, force, torque, qhalf) -> NodeArrays:
    """The :class:`NodeArrays` of a model and its state, with the force buffers ``force``,
    ``torque`` and the work array ``qhalf`` (each (n, 3) / (n, 4) float64)."""
    return NodeArrays(model.node_mass, model.node_inertia, model.node_aspherical, model.node_fixed,
                      model.node_master, model.node_body_offset, model.node_body_qrel,
                      state.pos, state.vel, state.quat, state.angmom, qhalf, force, torque)
