"""Contact engine: owns the contact topology, the candidate list and the contact history.

Set up once per simulation from the model; :meth:`ContactEngine.refresh` (broadphase in Numba) runs
whenever the time loop reports that some node has moved more than half the Verlet margin since the
last refresh, or that the kernel's skip bounds have grown stale (:data:`STALE_BUDGET_PER_CANDIDATE`);
the narrowphase and the contact law run inside the compiled time loop every step.

A scene without surface features pays nothing (no engine is created); a scene whose materials all
have a zero friction angle skips the shear history.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from ..model import FIX_TRANSLATION, Model
from ..numba_options import NJ, NJ_NO_NRT
from .broadphase import (GRID_MIN_FEATURES, SearchWork, body_boxes, build_feature_grid, feature_boxes,
                         feature_candidates, feature_candidates_in_chunks, search_arrays, sweep_and_prune)
from .kernel_arrays import ContactArrays
from .law import ContactMaterials, contact_physics, damping_ratio
from .narrowphase import EE, EV, VE, rigid_surface_frames, surface_frames
from .region_slack import prune_by_region, slack_arrays
from .slots import GEO_SLOTS, STALE_BUDGET, STALE_EXCESS
from .topology import build_contact_topology

__all__ = ["ContactEngine", "STALE_BUDGET_PER_CANDIDATE", "PARALLEL_CHUNKS", "PARALLEL_MIN_CANDIDATES",
           "REFRESH_PARALLEL_MIN_CANDIDATES"]

#: a refresh also runs when the skip bounds have grown stale: the contact kernel skips a candidate by
#: bounds on its nodes' displacements since the last refresh, and these keep growing after the bodies
#: have stopped (the settling benchmark's 512 rigid cubes, at rest after their fall, evaluated the
#: geometry of 13,400 of their 100,000 candidates per step, against 3,500 just after a refresh). The
#: kernel sums, over the steps since the last refresh, the rows it evaluated beyond the count of the
#: first step after it; when that reaches this many times the number of candidates, the time loop
#: refreshes (rent or buy: a refresh is bought once the excess has cost about as much as one). A
#: refresh costs the time of 8–34 evaluated rows per candidate in settled piles of 16 to 512 cubes
#: (``python benchmarks/refresh_cost.py``). The decision depends on the state only, not on timings:
#: a run is reproducible.
STALE_BUDGET_PER_CANDIDATE = 16.0

#: the contact kernel runs its block loop (geometry, history, forces) in ``ContactEngine.chunks``
#: chunks of candidate blocks on Numba's threads, by default this many, from
#: ``PARALLEL_MIN_CANDIDATES`` candidates on (below it, serially: the parallel region's start and
#: the buffers' sums cost more than they save on small scenes). The result depends on the number of
#: chunks (the order of the chunks' sums), not on the number of threads: a fixed default, not one
#: chunk per thread, so a scene gives the same result on every machine. Two chunks against one:
#: ``benchmarks/ab_trees.py . . --chunks 1 2`` (settled 512 cubes). ``chunks = 1`` turns it off, also
#: for the refresh (``REFRESH_PARALLEL_MIN_CANDIDATES``).
PARALLEL_CHUNKS = 2
PARALLEL_MIN_CANDIDATES = 20_000
#: a refresh runs its candidate search and region slacks in ``ContactEngine.chunks`` ranges on the
#: threads from this many candidates (at the last refresh) on: the same candidates in the same
#: order, gaps and skip distances as serially, so unlike the kernel's chunks it changes no result
#: and pays from far fewer candidates: from about 1,000 candidates (a settled pile of 8 cubes) the
#: ranges take 0.7–0.86× the serial time on two threads, the gabion impact's refresh 0.69×.
REFRESH_PARALLEL_MIN_CANDIDATES = 1_000


def _material_damping_ratio(material) -> float:
    """The contact damper's ratio ζ for a material's restitution (:func:`prism.contact.law.damping_ratio`)."""
    try:
        return damping_ratio(material.restitution)
    except ValueError as err:
        raise ValueError(f"material {material.name!r}: {err}") from None


@njit(**NJ_NO_NRT)
def _physics_all(n, cand, vert_node, edge_nodes, edge_radius, face_nodes, node_radius, materials, phys):
    """The ``phys`` rows (kn, ks, tan φ, ζ) of the first n candidates ``cand``
    (:func:`prism.contact.law.contact_physics`; ``materials`` a :class:`ContactMaterials`)."""
    for c in range(n):
        phys[c, 0], phys[c, 1], phys[c, 2], phys[c, 3] = contact_physics(
            cand[c, 0], cand[c, 1], cand[c, 2], vert_node, edge_nodes, edge_radius, face_nodes,
            node_radius, materials)


@njit(**NJ)
def _blocks(cand, n, nb):
    """Start/end and body-pair key of each block of consecutive candidates of one body pair, and
    the blocks' order by key."""
    count = 0
    for c in range(n):
        if c == 0 or cand[c, 3] != cand[c - 1, 3] or cand[c, 4] != cand[c - 1, 4]:
            count += 1
    start = np.empty(count + 1, dtype=np.int64)
    key = np.empty(count, dtype=np.int64)
    k = 0
    for c in range(n):
        if c == 0 or cand[c, 3] != cand[c - 1, 3] or cand[c, 4] != cand[c - 1, 4]:
            start[k] = c
            key[k] = cand[c, 3] * nb + cand[c, 4]
            k += 1
    start[count] = n
    return start, key, np.argsort(key)


@njit(**NJ)
def _order_by_skip(start, skip0, order, skip_sorted):
    """Each block's rows (``start``: first row of each block, then n) by increasing skip distance
    into ``order`` and their distances into ``skip_sorted``; a NaN distance (never skipped by the
    kernel's ``skip0 > bound`` test) sorts first, ties keep the row order."""
    for k in range(start.shape[0] - 1):
        c0 = start[k]
        c1 = start[k + 1]
        key = skip0[c0:c1].copy()
        for j in range(c1 - c0):
            if np.isnan(key[j]):
                key[j] = -np.inf
        idx = np.argsort(key, kind="mergesort")
        for j in range(c1 - c0):
            order[c0 + j] = c0 + idx[j]
            skip_sorted[c0 + j] = skip0[c0 + idx[j]]


@njit(**NJ)
def _vertex_edge_ee_rows(cand, n, blk_ptr, blk_order, vert_nbr_ptr, vert_nbr_edge):
    """Where the vertex weights of the vertex–edge rows find their edge–edge decisions
    (:func:`prism.contact.narrowphase.crossing_weight`): for each VE/EV row c and each connection i
    of its vertex v (``vert_nbr_ptr[v]`` + i), ``ee_pos[ee_ptr[c] + i]`` is the position in the
    block's visiting order (``blk_order``) of the block's edge–edge row of that connection's edge
    and c's edge (side A's edge first), -1 where there is none (a flat connection, or a pair that
    is not a candidate). Other rows have no entries. A block's edge–edge rows are its last (kinds
    in increasing order), sorted by (feature of A, feature of B) (:func:`feature_candidates`), so
    each is found by bisection. Returns (ee_ptr (n + 1,) int64, ee_pos int32)."""
    ee_ptr = np.zeros(n + 1, dtype=np.int64)
    for c in range(n):
        kind = cand[c, 0]
        d = 0
        if kind == VE:
            d = vert_nbr_ptr[cand[c, 1] + 1] - vert_nbr_ptr[cand[c, 1]]
        elif kind == EV:
            d = vert_nbr_ptr[cand[c, 2] + 1] - vert_nbr_ptr[cand[c, 2]]
        ee_ptr[c + 1] = ee_ptr[c] + d
    ee_pos = np.full(ee_ptr[n], -1, dtype=np.int32)
    at = np.empty(n, dtype=np.int64)
    for j in range(n):
        at[blk_order[j]] = j
    for k in range(blk_ptr.shape[0] - 1):
        c0 = blk_ptr[k]
        c1 = blk_ptr[k + 1]
        r0 = c1
        while r0 > c0 and cand[r0 - 1, 0] == EE:
            r0 -= 1
        if r0 == c1:
            continue
        for c in range(c0, r0):
            kind = cand[c, 0]
            if kind != VE and kind != EV:
                continue
            v = cand[c, 1] if kind == VE else cand[c, 2]
            e = cand[c, 2] if kind == VE else cand[c, 1]
            for i in range(vert_nbr_ptr[v], vert_nbr_ptr[v + 1]):
                ed = vert_nbr_edge[i]
                if ed < 0:
                    continue
                fa, fb = (ed, e) if kind == VE else (e, ed)
                lo = r0
                hi = c1
                while lo < hi:
                    mid = (lo + hi) // 2
                    if cand[mid, 1] < fa or (cand[mid, 1] == fa and cand[mid, 2] < fb):
                        lo = mid + 1
                    else:
                        hi = mid
                if lo < c1 and cand[lo, 1] == fa and cand[lo, 2] == fb:
                    ee_pos[ee_ptr[c] + i - vert_nbr_ptr[v]] = at[lo]
    return ee_ptr, ee_pos


@njit(inline="always", **NJ)
def _feature_key(cand, c, nf):
    return (cand[c, 0] * nf + cand[c, 1]) * nf + cand[c, 2]


#: a candidate list and the history its rows carry, by name: what :func:`_transfer` copies from
#: the list before a refresh to the list after it
History = namedtuple("History", ["cand", "n", "shear", "active", "point", "fn"])
History.__doc__ = ("Candidates (``cand``, the first ``n`` rows) and their history: stored shear force, touching "
                   "flag, contact point and last normal force.")


@njit(**NJ)
def _transfer(old, new, nb, nf):
    """Copy the history (and the last normal force) of candidates present before (``old``) and
    after (``new``) a refresh (same feature pair; both :class:`History`); ``new``'s history arrays
    hold zeros for the others. ``nb``: bodies, ``nf``: features per kind.

    Both lists come from :func:`feature_candidates`: one block per body pair, and inside a block
    the rows in increasing (kind, feature of A, feature of B) order, so the blocks are matched by
    body pair and their rows by one linear merge: O(n + blocks · log blocks).
    """
    so, ko, oo = _blocks(old.cand, old.n, nb)
    sn, kn, on = _blocks(new.cand, new.n, nb)
    i = 0
    j = 0
    while i < len(ko) and j < len(kn):
        bo = oo[i]
        bn = on[j]
        if ko[bo] < kn[bn]:
            i += 1
        elif ko[bo] > kn[bn]:
            j += 1
        else:
            a = so[bo]
            b = sn[bn]
            while a < so[bo + 1] and b < sn[bn + 1]:
                ka = _feature_key(old.cand, a, nf)
                kb = _feature_key(new.cand, b, nf)
                if ka < kb:
                    a += 1
                elif ka > kb:
                    b += 1
                else:
                    for k in range(3):
                        new.shear[b, k] = old.shear[a, k]
                        new.point[b, k] = old.point[a, k]
                    new.active[b] = old.active[a]
                    new.fn[b] = old.fn[a]
                    a += 1
                    b += 1
            i += 1
            j += 1


def _unbonded_bodies(node_body, bond_nodes, inv_mass, body_master, n_bodies):
    """Per body, 1 if no bond pulls on its moving nodes (a rigid body, a sphere node without bonds,
    a held body), else 0: the contact law's touch and release steps (law._touch_release_spring)
    predict a node's next velocity from the contact's own force, which bonds would change."""
    on = node_body >= 0
    bonded = np.zeros(len(node_body), bool)
    bonded[np.asarray(bond_nodes, dtype=np.int64).ravel()] = True
    pulled = np.bincount(node_body[on], weights=(bonded & (inv_mass > 0.0))[on], minlength=n_bodies)
    return ((body_master >= 0) | (pulled == 0)).astype(np.uint8)


def _body_masters(node_body, node_master, masters, n_bodies):
    """Per body, the master node all its nodes follow (a rigid particle: the master itself, one of
    ``masters``, is in its body too), else -1."""
    nb = max(n_bodies, 1)
    node_master = node_master.copy()
    node_master[masters] = masters
    on = node_body >= 0
    lo = np.full(nb, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(nb, -1, dtype=np.int64)
    np.minimum.at(lo, node_body[on], node_master[on])
    np.maximum.at(hi, node_body[on], node_master[on])
    return np.where((lo == hi) & (lo >= 0), lo, -1).astype(np.int64)


class ContactEngine:
    """Candidates and history of all contacts of a model (see the module docstring)."""

    def __init__(self, model: Model, pos: np.ndarray, margin: float | None = None, groups=None,
                 group_mask=None, vel: np.ndarray | None = None, region_prune: bool = True,
                 quat: np.ndarray | None = None):
        """``region_prune``: drop and skip candidates by their region slack
        (:mod:`prism.contact.region_slack`); the results are the same without it, bit for bit, only
        slower (there for tests and measurements). ``quat``: the nodes' orientations, for the first
        :meth:`refresh`."""
        self.region_prune = bool(region_prune)
        self.topology = t = build_contact_topology(model, pos, vel)
        radii = np.concatenate([model.node_radius[t.vert_node], t.edge_radius])
        r_min = float(radii.min()) if radii.size else 0.0
        self.margin = 0.5 * r_min if margin is None else float(margin)
        if not self.margin > 0:
            raise ValueError(f"contact margin must be positive, got {self.margin!r}")
        self._material_arrays(model)
        nb = t.n_bodies
        self._search_arrays(groups, group_mask)
        self._chunk_work = None             # the work arrays of a refresh in parallel ranges
        self._alloc(256)
        self.n_cand = 0
        self.n_pairs = 0
        self.ref_pos = pos.copy()
        self.node_disp = np.zeros(len(pos))     # per-step work arrays: |x − x(last refresh)| per node,
        self.body_disp = np.zeros((max(nb, 1), 9))   # and per body (see contact.law.contact_forces)
        self.body_frames = np.zeros(max(nb, 1), dtype=np.uint8)    # bodies whose frames a step needs
        # rigid particles' master nodes, and a work array of their angular velocities (per step)
        self.rigid_masters = np.unique(model.node_master[model.node_master >= 0]).astype(np.int64)
        self.node_omega = np.zeros((len(pos), 3))
        # the dampers' kick still to book, and whether any material is damped (law.damping_dissipation)
        self.damp_pending = np.array([0.0, 0.0, float(np.any(self.mat_zeta > 0.0))])
        # a body whose nodes all follow one master turns its surface frames with it: they are
        # computed once here in the master's body frame (narrowphase.rigid_surface_frames)
        self.body_master = _body_masters(t.node_body, model.node_master, self.rigid_masters, nb)
        self.body_unbonded = _unbonded_bodies(t.node_body, model.bond_nodes, self.inv_mass, self.body_master, nb)
        # the flat diagonals of a deformable body fold as it deforms: the pfacets on either side own
        # a touching vertex by distance there (flat sign ±2, narrowphase.face_region)
        if t.n_faces:
            folding = ((self.body_master[t.node_body[t.face_nodes[:, 0]]] < 0)
                       & np.any(self.inv_mass[t.face_nodes] > 0.0, axis=1))
            t.face_flat_sign[folding] *= 2
        self.edge_inward_body = np.zeros((t.n_edges, 2, 3))
        self.face_normal_body = np.zeros((t.n_faces, 4))
        if np.any(self.body_master >= 0):
            local = np.where((model.node_master >= 0)[:, None], model.node_body_offset, 0.0)
            surface_frames(local, t.edge_nodes, t.edge_faces, t.edge_third, t.face_nodes, self.edge_inward_body,
                           self.face_normal_body)
            # the other bodies' rows came from collapsed nodes (NaN): never read, kept at zero
            self.edge_inward_body[self.body_master[t.node_body[t.edge_nodes[:, 0]]] < 0] = 0.0
            self.face_normal_body[self.body_master[t.node_body[t.face_nodes[:, 0]]] < 0] = 0.0
        self.refreshes = 0
        self.stale_refreshes = 0            # of which set off by stale skip bounds (see the kernel)
        self._stale_budget = STALE_BUDGET_PER_CANDIDATE
        self.stale = np.array([-1.0, 0.0, np.inf, 0.0])
        self._parallel_settings(len(pos))
        self.refresh(pos, quat)

    def _material_arrays(self, model: Model) -> None:
        """The contact law's per-material arrays (Young's modulus, shear ratio, friction angle,
        restitution, damping ratio ζ), whether any friction acts, and the nodes' radius, material
        and inverse mass (0: held or massless; a rigid particle's surface node has its master's)."""
        mats = model.materials
        self.mat_young = np.array([m.young for m in mats], dtype=np.float64)
        self.mat_shear_ratio = np.array([m.shear_ratio for m in mats], dtype=np.float64)
        self.mat_friction = np.array([m.friction_angle for m in mats], dtype=np.float64)
        self.mat_restitution = np.array([m.restitution for m in mats], dtype=np.float64)
        self.mat_zeta = np.array([_material_damping_ratio(m) for m in mats], dtype=np.float64)
        self.friction = bool(np.any(self.mat_friction > 0))
        self.node_radius = model.node_radius
        self.node_material = model.node_material
        held = (model.node_fixed & FIX_TRANSLATION) != 0
        mass = np.where(model.node_master >= 0, model.node_mass[np.maximum(model.node_master, 0)],
                        model.node_mass)     # a rigid particle's surface node moves with its body
        self.inv_mass = np.where(held | ~(mass > 0), 0.0, 1.0 / np.where(held | ~(mass > 0), 1.0, mass))

    def _search_arrays(self, groups, group_mask) -> None:
        """The candidate search's arrays: the bodies' collision groups and mask (see
        :func:`prism.contact.broadphase.sweep_and_prune`), sweep order and pair list, the
        features' and bodies' boxes, the per-step surface frames, and the feature grids of the
        bodies with many features."""
        t = self.topology
        nb = t.n_bodies
        self.group = np.zeros(nb, dtype=np.int64) if groups is None else np.asarray(groups, np.int64)
        self.group_mask = (np.full(int(self.group.max()) + 1 if nb else 1, -1, dtype=np.int64)
                           if group_mask is None else np.asarray(group_mask, np.int64))
        self.order = np.arange(nb, dtype=np.int64)
        self.vbox = np.zeros((t.n_vertices, 6))
        self.ebox = np.zeros((t.n_edges, 6))
        self.fbox = np.zeros((t.n_faces, 6))
        self.edge_inward = np.zeros((t.n_edges, 2, 3))      # per-step surface frames (narrowphase)
        self.face_normal = np.zeros((t.n_faces, 4))
        self.bbox = np.zeros((nb, 6))
        self.pairs = np.zeros((max(16, 4 * nb), 2), dtype=np.int64)
        per_body = max(np.diff(t.body_vert_ptr).max(initial=0), np.diff(t.body_edge_ptr).max(initial=0),
                       np.diff(t.body_face_ptr).max(initial=0), 1)
        self.scratch = np.zeros(6 * per_body, dtype=np.int64)
        self.n_features = max(t.n_vertices, t.n_edges, t.n_faces) + 1
        # bodies with many features (a wire net, a large ground) are searched through a grid of their
        # feature boxes rebuilt at every refresh (broadphase.build_feature_grid)
        n_feat = np.diff(t.body_vert_ptr) + np.diff(t.body_edge_ptr) + np.diff(t.body_face_ptr)
        self.grid_bodies = np.flatnonzero(n_feat >= GRID_MIN_FEATURES).astype(np.int64)
        self.body_grid = np.full(nb, -1, dtype=np.int64)
        self.body_grid[self.grid_bodies] = np.arange(len(self.grid_bodies))
        self.stamp = np.zeros((3, self.n_features if len(self.grid_bodies) else 1), dtype=np.int64)
        self.query = np.zeros(1, dtype=np.int64)
        self.ubox = np.zeros((2, 6))

    def _parallel_settings(self, n_nodes: int) -> None:
        """The contact kernel's and the refresh's parallel chunks at their defaults, and the chunks'
        work arrays of one chunk for ``n_nodes`` nodes (:meth:`kernel_args` resizes them)."""
        # the kernel's block loop in `chunks` parallel chunks from parallel_min_candidates candidates
        # on, else one (serial); chunk_acc holds each chunk's (elastic energy, dissipation, rows
        # evaluated, rows touching), chunk_force/chunk_torque the force buffers of chunks 1 …
        self.parallel_min_candidates = PARALLEL_MIN_CANDIDATES
        # (and the refresh's search in `chunks` ranges from refresh_parallel_min_candidates on)
        self.refresh_parallel_min_candidates = REFRESH_PARALLEL_MIN_CANDIDATES
        self.chunks = PARALLEL_CHUNKS
        self.chunk_acc = np.zeros((1, 4))
        self.chunk_blocks = np.zeros(2, dtype=np.int64)
        self.chunk_force = np.zeros((0, n_nodes, 3))
        self.chunk_torque = np.zeros((0, n_nodes, 3))

    def _alloc(self, cap):
        self.cand = np.zeros((cap, 5), dtype=np.int64)
        # contact physics of each candidate, one row each (kn, ks, tan φ, damping ratio ζ): the
        # kernel reads the four together, from one cache line instead of four
        self.phys = np.zeros((cap, 4))
        self.shear = np.zeros((cap, 3))
        self.active = np.zeros(cap, dtype=np.uint8)
        self.point = np.zeros((cap, 3))
        self.overlap = np.zeros(cap)
        self.fn = np.zeros(cap)
        self.damp = np.zeros(cap)          # kernel work array: each damper's power (law.damping_dissipation)
        self.nodes = np.zeros((cap, 6), dtype=np.int64)
        self.weights = np.zeros((cap, 6))
        self.geo = np.zeros((cap, GEO_SLOTS))      # normal, contact point, weight, clip slots (narrowphase)
        self.gap0 = np.zeros(cap)          # core gap at the last refresh (see broadphase)
        self.skip0 = np.zeros(cap)         # max(gap0, region slack): the bodies' skip distance
        self.c_list = np.zeros(cap, dtype=np.int32)   # kernel work array: each block's rows to see
        self.ee_ok = np.zeros(cap, dtype=np.uint8)    # kernel work array: edge–edge decisions by position

    @property
    def kn(self) -> np.ndarray:
        """Normal stiffness of each candidate [N/m] (a view of ``phys``)."""
        return self.phys[:, 0]

    @property
    def ks(self) -> np.ndarray:
        """Tangential stiffness of each candidate [N/m] (a view of ``phys``)."""
        return self.phys[:, 1]

    @property
    def mu(self) -> np.ndarray:
        """Friction coefficient tan φ of each candidate (a view of ``phys``)."""
        return self.phys[:, 2]

    @property
    def cn(self) -> np.ndarray:
        """Damping ratio ζ of each candidate (a view of ``phys``)."""
        return self.phys[:, 3]

    @property
    def stale_budget(self) -> float:
        """Rows evaluated beyond the first step's count that set off a refresh, per candidate
        (:data:`STALE_BUDGET_PER_CANDIDATE`; ``inf``: refresh only when the margin requires it, for
        comparisons that need the same sequence of refreshes)."""
        return self._stale_budget

    @stale_budget.setter
    def stale_budget(self, value: float) -> None:
        if not value >= 0:
            raise ValueError(f"stale_budget must be non-negative, got {value!r}")
        self._stale_budget = float(value)
        self.stale[STALE_BUDGET] = self._stale_limit()

    def _stale_limit(self) -> float:
        return self._stale_budget * self.n_cand if np.isfinite(self._stale_budget) else np.inf

    @property
    def half_margin(self) -> float:
        return 0.5 * self.margin

    def refresh(self, pos: np.ndarray, quat: np.ndarray | None = None) -> None:
        """Rebuild the candidate list at ``pos`` (keeps the history of surviving candidates).

        ``quat`` (the nodes' orientations) turns the rigid particles' surface frames with their
        masters, as every step does (:func:`prism.contact.narrowphase.rigid_surface_frames`);
        without it the refresh computes them from the positions — the same up to round-off."""
        t = self.topology
        hm = self.half_margin
        feature_boxes(pos, self.node_radius, t.vert_node, t.edge_nodes, t.edge_radius, t.face_nodes, hm,
                      self.vbox, self.ebox, self.fbox)
        body_boxes(t.n_bodies, t.body_vert_ptr, t.body_vert, t.body_edge_ptr, t.body_edge,
                   t.body_face_ptr, t.body_face, self.vbox, self.ebox, self.fbox, self.bbox)
        while True:
            m = sweep_and_prune(self.bbox, self.order, t.body_fixed, self.group, self.group_mask, self.pairs)
            if m >= 0:
                break
            self.pairs = np.zeros((2 * -m, 2), dtype=np.int64)
        self.n_pairs = m
        search = search_arrays(t, self.node_radius, self.vbox, self.ebox, self.fbox, self.bbox, self.body_grid,
                               self._feature_grids())
        old = History(self.cand, self.n_cand, self.shear, self.active, self.point, self.fn)
        cap = len(self.cand)
        # from refresh_parallel_min_candidates candidates on, the refresh's two big loops run in
        # `chunks` ranges on the threads (the same candidates in the same order)
        n_chunks = int(self.chunks) if self.n_cand >= self.refresh_parallel_min_candidates and m >= 2 else 1
        if n_chunks > 1:
            n, cap, new_cand, new_gap0 = self._candidates_in_chunks(m, n_chunks, pos, cap, search)
        else:
            new_cand = np.zeros((cap, 5), dtype=np.int64)
            new_gap0 = np.zeros(cap)
            work = SearchWork(self.scratch, self.stamp, self.query, self.ubox)
            while True:
                n = feature_candidates(self.pairs, m, search, pos, self.margin, work, new_cand, new_gap0)
                if n >= 0:
                    break
                cap = 2 * -n
                new_cand = np.zeros((cap, 5), dtype=np.int64)
                new_gap0 = np.zeros(cap)
        skip0 = new_gap0.copy()
        if self.region_prune and n:
            surface_frames(pos, t.edge_nodes, t.edge_faces, t.edge_third, t.face_nodes, self.edge_inward,
                           self.face_normal)
            if quat is not None:
                rigid_surface_frames(quat, self.body_master, t.body_framed_edge_ptr, t.body_framed_edge,
                                     t.body_face_ptr, t.body_face, self.edge_inward_body, self.face_normal_body,
                                     self.edge_inward, self.face_normal)
            n = prune_by_region(n, new_cand, new_gap0, skip0, pos, slack_arrays(t, self.edge_inward, self.face_normal, self.node_radius),
                                self.margin, np.empty(n), n_chunks)
        if cap != len(self.cand):
            self._alloc(cap)
        shear = np.zeros((cap, 3))
        active = np.zeros(cap, dtype=np.uint8)
        point = np.zeros((cap, 3))
        fn = np.zeros(cap)
        _transfer(old, History(new_cand, n, shear, active, point, fn), max(t.n_bodies, 1), self.n_features)
        self.cand, self.shear, self.active, self.point, self.gap0 = new_cand, shear, active, point, new_gap0
        self.fn = fn
        self.overlap = np.zeros(cap)
        self.skip0 = skip0
        self._block_table(n, max(t.n_bodies, 1))
        self.n_cand = n
        _physics_all(n, new_cand, t.vert_node, t.edge_nodes, t.edge_radius, t.face_nodes, self.node_radius,
                     ContactMaterials(self.node_material, self.mat_young, self.mat_shear_ratio, self.mat_friction,
                                      self.mat_zeta), self.phys)
        self.ref_pos[:] = pos
        self.refreshes += 1
        if self.stale[STALE_EXCESS] > self.stale[STALE_BUDGET]:
            self.stale_refreshes += 1
        self.stale[:] = (-1.0, 0.0, self._stale_limit(), 0.0)

    def _candidates_in_chunks(self, m, n_chunks, pos, cap, search):
        """The refresh's feature candidates of the ``m`` body pairs in ``n_chunks`` equal ranges of
        pairs on the threads (:func:`feature_candidates_in_chunks`; ``search``: the search's arrays,
        :class:`prism.contact.broadphase.SearchArrays`), each into its own arrays (not zeroed: only
        the rows written are touched), concatenated in range order: (n, cap, cand, gap0) as the
        serial loop gives them."""
        if self._chunk_work is None or len(self._chunk_work.scratch) != n_chunks:
            self._chunk_work = SearchWork(np.zeros((n_chunks,) + self.scratch.shape, dtype=np.int64),
                                          np.zeros((n_chunks,) + self.stamp.shape, dtype=np.int64),
                                          np.zeros((n_chunks, 1), dtype=np.int64), np.zeros((n_chunks, 2, 6)))
        split = (m * np.arange(n_chunks + 1, dtype=np.int64)) // n_chunks
        counts = np.zeros(n_chunks, dtype=np.int64)
        per = cap
        while True:
            cand = np.empty((n_chunks, per, 5), dtype=np.int64)
            gap0 = np.empty((n_chunks, per))
            feature_candidates_in_chunks(split, self.pairs, search, pos, self.margin, self._chunk_work, cand, gap0,
                                         counts)
            if counts.min() >= 0:
                break
            per = 2 * int(np.abs(counts).max())
        n = int(counts.sum())
        if n > cap:
            cap = 2 * n
        new_cand = np.zeros((cap, 5), dtype=np.int64)
        new_gap0 = np.zeros(cap)
        at = 0
        for c in range(n_chunks):
            k = int(counts[c])
            new_cand[at:at + k] = cand[c, :k]
            new_gap0[at:at + k] = gap0[c, :k]
            at += k
        return n, cap, new_cand, new_gap0

    def _block_table(self, n, nb):
        """The candidates' body-pair blocks for the time loop: ``blk_ptr`` (first row of each block,
        then n), ``blk_min`` (the smallest skip distance of a block: the whole block is skipped
        while its bodies' approach bound stays below it), ``blk_live`` (work flags, 0: skipped at the
        last step, its rows' overlaps cleared), ``blk_active`` (rows holding a contact),
        ``blk_cost`` (a work array: the kernel's running estimate of the blocks' cost, by which it
        splits them into its parallel chunks), and each block's rows by increasing skip distance:
        ``blk_order`` (row indices, block by block) and ``skip_sorted`` (their ``skip0``), so that
        the kernel reads only the rows that its body bound cannot skip."""
        start = _blocks(self.cand, n, nb)[0]
        self.blk_ptr = start
        if n:
            first = start[:-1]
            self.blk_min = np.minimum.reduceat(self.skip0[:n], first)
            self.blk_active = np.add.reduceat((self.active[:n] != 0).astype(np.int64), first)
        else:
            self.blk_min = np.zeros(0)
            self.blk_active = np.zeros(0, dtype=np.int64)
        self.blk_live = np.zeros(len(start) - 1, dtype=np.uint8)
        self.blk_cost = np.zeros(len(start) - 1)
        self.blk_eval = np.zeros(len(start) - 1, dtype=np.int64)
        # each block's body pair, packed (the kernel's per-block loops read it, not a row of cand per
        # block), and a work array: the body bound of each block at this step, computed once in the
        # cost loop of contact_forces and read by the block loop
        self.blk_bodies = np.ascontiguousarray(self.cand[start[:-1], 3:5], dtype=np.int32)
        self.blk_lim = np.zeros(len(start) - 1)
        self.blk_order = np.zeros(n, dtype=np.int32)
        self.skip_sorted = np.zeros(n)
        _order_by_skip(start, self.skip0, self.blk_order, self.skip_sorted)
        t = self.topology
        self.ee_ptr, self.ee_pos = _vertex_edge_ee_rows(self.cand, n, start, self.blk_order, t.vert_nbr_ptr,
                                                        t.vert_nbr_edge)

    def _feature_grids(self):
        """The grids of the bodies in ``grid_bodies`` at the current boxes, concatenated:
        (geom (G, 7), dims (G, 4): nx, ny, nz and the offset of the grid's cells in ``cell_ptr``,
        cell_ptr, items)."""
        t = self.topology
        G = len(self.grid_bodies)
        geom = np.zeros((max(G, 1), 7))
        dims = np.zeros((max(G, 1), 4), dtype=np.int64)
        ptrs, lists, n_cells, n_items = [], [], 0, 0
        for g, b in enumerate(self.grid_bodies):
            geom[g], dims[g, :3], ptr, items = build_feature_grid(
                b, t.body_vert_ptr, t.body_vert, t.body_edge_ptr, t.body_edge, t.body_face_ptr, t.body_face,
                self.vbox, self.ebox, self.fbox, self.bbox)
            dims[g, 3] = n_cells
            ptrs.append(ptr[:-1] + n_items)
            lists.append(items)
            n_cells += len(ptr) - 1
            n_items += len(items)
        ptrs.append(np.array([n_items], dtype=np.int64))
        return (geom, dims, np.concatenate(ptrs),
                np.concatenate(lists) if lists else np.zeros(0, dtype=np.int64))

    # ------------------------------------------------------------------ for the time loop
    def kernel_args(self):
        """The arrays the compiled loop needs, by name (:class:`prism.contact.kernel_arrays.ContactArrays`)."""
        t = self.topology
        if int(self.chunks) != self.chunks or self.chunks < 1:
            raise ValueError(f"ContactEngine.chunks must be a positive integer, got {self.chunks!r}")
        chunks = int(self.chunks) if self.n_cand >= self.parallel_min_candidates else 1
        if len(self.chunk_acc) != chunks:
            self.chunk_acc = np.zeros((chunks, 4))
            self.chunk_blocks = np.zeros(chunks + 1, dtype=np.int64)
            n_nodes = self.chunk_force.shape[1]
            self.chunk_force = np.zeros((chunks - 1, n_nodes, 3))
            self.chunk_torque = np.zeros((chunks - 1, n_nodes, 3))
        return ContactArrays(
            node_radius=self.node_radius, vert_node=t.vert_node, vert_nbr_ptr=t.vert_nbr_ptr, vert_nbr=t.vert_nbr,
            vert_wire=t.vert_wire, vert_turn_ptr=t.vert_turn_ptr, vert_turn_face=t.vert_turn_face,
            vert_turn_coef=t.vert_turn_coef, edge_nodes=t.edge_nodes, edge_radius=t.edge_radius, edge_faces=t.edge_faces,
            edge_third=t.edge_third, face_nodes=t.face_nodes, face_edges=t.face_edges,
            face_flat_sign=t.face_flat_sign, face_edge_slot=t.face_edge_slot, node_body=t.node_body,
            body_framed_edge_ptr=t.body_framed_edge_ptr, body_framed_edge=t.body_framed_edge,
            body_face_ptr=t.body_face_ptr, body_face=t.body_face, inv_mass=self.inv_mass,
            rigid_masters=self.rigid_masters, body_master=self.body_master, body_unbonded=self.body_unbonded,
            edge_inward_body=self.edge_inward_body,
            face_normal_body=self.face_normal_body,
            cand=self.cand, c_phys=self.phys, c_shear=self.shear, c_active=self.active, c_point=self.point,
            c_overlap=self.overlap, c_fn=self.fn, c_damp=self.damp, c_nodes=self.nodes, c_w=self.weights, c_geo=self.geo,
            c_gap0=self.gap0, ee_ptr=self.ee_ptr, ee_pos=self.ee_pos, ee_ok=self.ee_ok, c_list=self.c_list,
            ref_pos=self.ref_pos, node_disp=self.node_disp, body_disp=self.body_disp, body_frames=self.body_frames,
            edge_inward=self.edge_inward, face_normal=self.face_normal, node_omega=self.node_omega, damp_pending=self.damp_pending,
            blk_ptr=self.blk_ptr, blk_bodies=self.blk_bodies, blk_min=self.blk_min, blk_order=self.blk_order,
            skip_sorted=self.skip_sorted, blk_live=self.blk_live, blk_active=self.blk_active,
            blk_eval=self.blk_eval, blk_lim=self.blk_lim, blk_cost=self.blk_cost,
            stale=self.stale, chunk_acc=self.chunk_acc, chunk_blocks=self.chunk_blocks,
            chunk_force=self.chunk_force, chunk_torque=self.chunk_torque)

    def max_stiffness_per_node(self, n_nodes: int) -> np.ndarray:
        """Largest contact kn any surface node could get (against any material in the scene) [N/m]."""
        t = self.topology
        out = np.zeros(n_nodes)
        if not len(self.mat_young):
            return out
        er_max = np.concatenate([self.node_radius[t.vert_node], t.edge_radius]).max(initial=0.0) \
            * self.mat_young.max()
        nodes = np.concatenate([t.vert_node, t.edge_nodes.ravel(), t.face_nodes.ravel()])
        er = self.mat_young[self.node_material[nodes]] * self.node_radius[nodes]
        kn = 2 * er * er_max / (er + er_max)
        kmax = np.maximum(kn, kn * self.mat_shear_ratio.max())
        np.maximum.at(out, nodes, kmax)
        return out

    def touching(self) -> np.ndarray:
        """Indices of the candidates that touched at the last force evaluation (kept across a
        refresh: the flag is part of the history)."""
        return np.flatnonzero(self.active[:self.n_cand])
