"""The dynamic state: what the time loop advances (see :mod:`prism.model` for the static part).

All quantities are at a whole step ``step`` (time ``time``): the leapfrog is stored in its
kick-drift-kick form, so positions, velocities, quaternions and angular momenta are synchronised and a
run can stop, be written and be resumed at any step. ``angmom`` is the space-frame angular momentum of
every node (for a spherical node ``ω = L / I``).

``work_external`` and ``dissipated`` are running integrals (work of external loads and energy taken
out by damping, J) that the energy balance needs; ``bond_broken`` records bond failure.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["State"]


@dataclass
class State:
    pos: np.ndarray          #: (n, 3) node positions [m]
    vel: np.ndarray          #: (n, 3) node velocities [m/s]
    quat: np.ndarray         #: (n, 4) node orientations (w, x, y, z), principal frame → space
    angmom: np.ndarray       #: (n, 3) space-frame angular momenta [kg m²/s]
    bond_broken: np.ndarray  #: (nb,) uint8, 1 once a bond has failed
    time: float = 0.0        #: [s]
    step: int = 0
    work_external: float = 0.0  #: work done by external loads and imposed motion [J]
    dissipated: float = 0.0     #: energy removed by damping [J]

    def copy(self) -> "State":
        return State(**{f.name: (getattr(self, f.name).copy() if isinstance(getattr(self, f.name), np.ndarray)
                                 else getattr(self, f.name)) for f in fields(self)})

    def arrays(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)
                if isinstance(getattr(self, f.name), np.ndarray)}

    def angular_velocity(self, model) -> np.ndarray:
        """Space-frame angular velocity of every node, ω = R I⁻¹ Rᵀ L."""
        from .geometry.rotation import quat_to_matrix
        R = quat_to_matrix(self.quat)
        Lb = np.einsum("nji,nj->ni", R, self.angmom)
        with np.errstate(divide="ignore", invalid="ignore"):
            wb = np.where(model.node_inertia > 0, Lb / model.node_inertia, 0.0)
        return np.einsum("nij,nj->ni", R, wb)
