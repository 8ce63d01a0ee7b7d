"""Critical time step of the leapfrog from every node's masses and stiffnesses.

For the linearised system ``M ẍ = −K x`` the leapfrog is stable for ``dt < 2/ω_max``, with ``ω_max²``
the largest eigenvalue of ``M^{-1/2} K M^{-1/2}``. Gershgorin's theorem on that matrix, by blocks of
each node's three translational and three rotational degrees of freedom, bounds ``ω_max²`` by the
largest row sum, so the returned ``dt_crit = 2/√(max row)`` never exceeds the true critical step.

Per bond (nodes i, j; translational mass m, smallest principal moment I; L its rest length) the blocks
are bounded by ``kt = max(kn, ks)`` (translation–translation), ``kθ = max(kr, ktw) + ks·L²/4``
(rotation–rotation, the shear force acting at the midpoint adds ``ks·L²/4``) and ``ks·L/2``
(translation–rotation coupling). A node row gets its own block over its own mass plus each coupled
block over ``√(mass_i · mass_j)``; fixed degrees of freedom are eliminated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import FIX_ROTATION, FIX_TRANSLATION, Model

__all__ = ["CriticalStep", "critical_time_step", "DEFAULT_SAFETY"]

#: ``dt="auto"`` uses DEFAULT_SAFETY × the critical estimate
DEFAULT_SAFETY = 0.8


@dataclass(frozen=True)
class CriticalStep:
    dt_crit: float        #: critical time step estimate [s] (a lower bound of the true one)
    node: int             #: the node whose row limits it (-1: nothing limits it)
    dof: str              #: "translation" or "rotation"
    omega_max: float      #: bound on the highest angular frequency [rad/s]

    def __str__(self):
        return (f"critical dt {self.dt_crit:.4g} s (node {self.node}, {self.dof}; "
                f"omega_max <= {self.omega_max:.4g} rad/s)")


def _rows(model: Model, extra_translational=None, extra_rotational=None):
    n = model.n_nodes
    m = model.node_mass
    I = model.node_inertia.min(axis=1)
    free_t = (model.node_fixed & FIX_TRANSLATION) == 0
    free_r = (model.node_fixed & FIX_ROTATION) == 0
    row_t = np.zeros(n)
    row_r = np.zeros(n)
    if model.n_bonds:
        i, j = model.bond_nodes[:, 0], model.bond_nodes[:, 1]
        L = model.bond_length0
        kt = np.maximum(model.bond_kn, model.bond_ks)
        kth = np.maximum(model.bond_kr, model.bond_ktw) + model.bond_ks * L ** 2 / 4.0
        c = model.bond_ks * L / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            for a, b in ((i, j), (j, i)):
                ma, mb, Ia, Ib = m[a], m[b], I[a], I[b]
                ft_b, fr_b = free_t[b], free_r[b]
                rt = kt / ma + np.where(ft_b, kt / np.sqrt(ma * mb), 0.0) \
                    + c / np.sqrt(ma * Ia) + np.where(fr_b, c / np.sqrt(ma * Ib), 0.0)
                rr = kth / Ia + np.where(fr_b, kth / np.sqrt(Ia * Ib), 0.0) \
                    + c / np.sqrt(Ia * ma) + np.where(ft_b, c / np.sqrt(Ia * mb), 0.0)
                np.add.at(row_t, a, np.where(free_t[a], rt, 0.0))
                np.add.at(row_r, a, np.where(free_r[a], rr, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        if extra_translational is not None:
            row_t += np.where(free_t & (m > 0), extra_translational / m, 0.0)
        if extra_rotational is not None:
            row_r += np.where(free_r & (I > 0), extra_rotational / I, 0.0)
    return row_t, row_r


def critical_time_step(model: Model, extra_translational_stiffness=None,
                       extra_rotational_stiffness=None) -> CriticalStep:
    """Critical time step estimate of the model (bonds; plus optional per-node Gershgorin row sums
    from contacts: translational [N/m] and rotational [N m/rad])."""
    row_t, row_r = _rows(model, extra_translational_stiffness, extra_rotational_stiffness)
    rows = np.maximum(row_t, row_r)
    if not np.any(rows > 0):
        return CriticalStep(np.inf, -1, "none", 0.0)
    k = int(np.argmax(rows))
    omega = float(np.sqrt(rows[k]))
    return CriticalStep(2.0 / omega, k, "translation" if row_t[k] >= row_r[k] else "rotation", omega)
