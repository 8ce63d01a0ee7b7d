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

A rigid body's contacts can also be given as one row per body (``extra_body_rows``, rad²/s², added to
the body's node row): a spring of stiffness k acting at a point p of the body (relative to its centre
of mass) along a unit direction d loads the body's six degrees of freedom by
``k · (1/M + (p×d)ᵀ I⁻¹ (p×d))`` (translation and rotation coupled; I⁻¹ in the body frame).
:func:`rigid_contact_compliance` bounds the bracket over every point of a rounded surface node and
every direction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import FIX_ROTATION, FIX_TRANSLATION, Model

__all__ = ["CriticalStep", "critical_time_step", "damped_contact_dt", "rigid_contact_compliance", "speed_limited_dt",
           "DEFAULT_SAFETY", "SPEED_FRACTION", "DAMPED_CONTACT_RESOLUTION"]

#: ``dt="auto"`` uses DEFAULT_SAFETY × the critical estimate
DEFAULT_SAFETY = 0.8
#: ... and lets no surface node travel more than this fraction of its radius in one step
SPEED_FRACTION = 0.05
#: ... and steps a damped contact of a free node at most this fraction of 1/ω times the damper's
#: factor (see :func:`damped_contact_dt`)
DAMPED_CONTACT_RESOLUTION = 0.25


@dataclass(frozen=True)
class CriticalStep:
    dt_crit: float        #: critical time step estimate [s] (a lower bound of the true one)
    node: int             #: the node whose row limits it (-1: nothing limits it)
    dof: str              #: "translation", "rotation" or "rigid body" (a rigid body's contact row)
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


def rigid_contact_compliance(offset, radius, inertia, mass) -> np.ndarray:
    """Bound on ``1/M + (p×d)ᵀ I⁻¹ (p×d)`` [1/kg] over the points p of a rigid body's surface node
    (a sphere of ``radius`` centred at ``offset`` in the body's principal frame, relative to its
    centre of mass) and all unit directions d; ``inertia`` the body's principal moments, ``mass`` its
    mass (arrays over nodes: (n, 3), (n,), (n, 3), (n,)).

    With A = I⁻¹ and p = v + r·e (|e| ≤ 1): ``max_d (p×d)ᵀA(p×d) = ‖A^½ [p]×‖²`` and, the norm being
    subadditive, ``‖A^½ [p]×‖ ≤ ‖A^½ [v]×‖ + r·√(max A)``. The bound is convex in p, so over a body
    (the convex hull of its rounded nodes) its maximum is at one of the nodes: the largest value over
    a body's surface nodes bounds every contact on its vertices, edges and faces. Rotation about a
    long axis is not charged the lever arm of the far vertices, as ``arm²/I_min`` would be.
    """
    v = np.asarray(offset, dtype=np.float64)
    a = 1.0 / np.asarray(inertia, dtype=np.float64)
    x = np.zeros(v.shape[:-1] + (3, 3))
    x[..., 0, 1], x[..., 0, 2], x[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    x[..., 1, 0], x[..., 2, 0], x[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    s = np.einsum("...ki,...k,...kj->...ij", x, a, x)
    lam = np.linalg.eigvalsh(s)[..., -1]
    h = (np.sqrt(np.maximum(lam, 0.0)) + np.asarray(radius) * np.sqrt(a.max(axis=-1))) ** 2
    return 1.0 / np.asarray(mass, dtype=np.float64) + h


def speed_limited_dt(vel, radius, fraction: float = SPEED_FRACTION) -> tuple[float, int]:
    """(dt, node): the largest step in which no node travels more than ``fraction`` × its radius at
    its velocity (``vel`` (n, 3) [m/s], ``radius`` (n,) [m]), and the index of the node that limits
    it (inf and -1 if nothing moves). Two approaching surfaces then close by at most
    ``fraction`` × the sum of their radii per step: a contact cannot be stepped over, and it takes
    at least 1/``fraction`` steps to press one core to the other's rounded surface."""
    speed = np.sqrt(np.einsum("ij,ij->i", vel, vel))
    if not len(speed) or not np.any(speed > 0):
        return np.inf, -1
    with np.errstate(divide="ignore"):
        t = np.where(speed > 0, radius / speed, np.inf)
    k = int(np.argmin(t))
    return float(fraction * t[k]), k


def damped_contact_dt(stiffness, mass, zeta, resolution: float = DAMPED_CONTACT_RESOLUTION) -> tuple[float, int]:
    """(dt, node): the largest step that resolves a damped normal contact of each node, stiffness
    ``stiffness`` [N/m], effective ``mass`` [kg] (the node's; with a movable partner, the two in
    series), damping ratio ``zeta`` (arrays over the nodes; inf and -1 if no node has a damped
    contact):
    ``resolution · (√(1 + ζ²) − ζ) / ω`` with ω = √(k/m), i.e. ``resolution``/2 of the contact's own
    stability limit (2/ω)(√(1 + ζ²) − ζ).

    The restitution of one damped contact, stepped at a fixed dt, depends on where in a step the
    touch falls: the spring's touch and release steps are exact (the undamped contact rebounds at
    its speed to round-off, :func:`prism.contact.law._touch_release_spring`), but the dashpot's
    onset and its end at the clamp are not (a sphere node at e = 0.2 rebounds −1.6 % to +39 % off
    at 0.8 × the critical estimate). At ``resolution`` = 0.25 the rebound of a sphere node on a
    fixed face is within 0.91 % of the requested e for e from 0.05 to 0.95 over sixteen phases of
    the touch, at 13 to 28 steps per contact for e from 0.8 to 0.2 (85 at e = 0.05; docs/physics.md,
    "Contact damping")."""
    k = np.asarray(stiffness, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    z = np.asarray(zeta, dtype=np.float64)
    ok = (k > 0) & (m > 0) & (z > 0)
    if not np.any(ok):
        return np.inf, -1
    dt = np.full(len(k), np.inf)
    dt[ok] = resolution * (np.sqrt(1.0 + z[ok] ** 2) - z[ok]) / np.sqrt(k[ok] / m[ok])
    i = int(np.argmin(dt))
    return float(dt[i]), i


def critical_time_step(model: Model, extra_translational_stiffness=None,
                       extra_rotational_stiffness=None, extra_body_rows=None) -> CriticalStep:
    """Critical time step estimate of the model (bonds; plus optional per-node Gershgorin row sums
    from contacts: translational [N/m] and rotational [N m/rad]; and per-node rows of rigid bodies'
    contacts [rad²/s²], added to the node's larger row)."""
    row_t, row_r = _rows(model, extra_translational_stiffness, extra_rotational_stiffness)
    rows = np.maximum(row_t, row_r)
    body = np.zeros(model.n_nodes) if extra_body_rows is None else np.asarray(extra_body_rows, np.float64)
    rows = rows + body
    if not np.any(rows > 0):
        return CriticalStep(np.inf, -1, "none", 0.0)
    k = int(np.argmax(rows))
    omega = float(np.sqrt(rows[k]))
    dof = "rigid body" if body[k] > 0 else ("translation" if row_t[k] >= row_r[k] else "rotation")
    return CriticalStep(2.0 / omega, k, dof, omega)
