"""Running a scene: time-step choice, chunked compiled time loop, output, progress, diagnostics.

>>> sim = Simulation(model, state, dt="auto")          # doctest: +SKIP
>>> sim.run(duration=1e-3, writer=writer, frame_every=100, progress=True)   # doctest: +SKIP

Python only sets up, writes frames between chunks and reports; the steps run inside
:func:`prism.integrate.leapfrog.advance`.
"""
from __future__ import annotations

import time as _time

import numpy as np

from ._checks import is_number, whole_number
from .bonds import bond_arrays, bond_work
from .contact.crossing import CORE_CROSSING_FRACTION, deepest_crossing, row_radii
from .contact.kernel_arrays import empty_contact_arrays
from .contact.slots import (ACC_DISSIPATED, ACC_PLASTIC_WORK, ACC_WORK_EXTERNAL, ENERGY_AXIAL, ENERGY_BENDING,
                            ENERGY_CONTACT, ENERGY_SHEAR, ENERGY_TWISTING, N_BOND_ENERGIES)
from .forces import compute_forces
from .geometry.rotation import quat_to_matrix
from .integrate.arrays import RunControl, load_arrays
from .integrate.slots import QUANTITY_CROSSING, STATUS_CODE, STATUS_SLOTS
from .integrate.leapfrog import (QUANTITY_NAMES, STATUS_CROSSING, STATUS_NONFINITE, STATUS_OK, STATUS_REFRESH, advance,
                                 gravity_potential, kinetic_energies, leapfrog_term)
from .integrate.timestep import (DEFAULT_SAFETY, SPEED_FRACTION, critical_time_step, damped_contact_dt,
                                 rigid_contact_compliance, speed_limited_dt)
from .model import FIX_ROTATION, FIX_TRANSLATION, NO_PARTICLE, Model
from .node_arrays import node_arrays
from .parallel import (PARALLEL_BOND_CHUNKS, PARALLEL_MIN_BONDS, PARALLEL_MIN_NODES, PARALLEL_NODE_CHUNKS,
                       ParallelRanges, body_ranges, bond_ranges, node_chunk_split)
from .progress import Progress
from .runtime import ensure_threads_configured
from .state import State

__all__ = ["Simulation", "SimulationUnstable", "TimeStepTooLarge", "InitialOverlap", "ApproachTooFast",
           "CONTACTS_PER_NODE", "RIGID_CONTACTS_PER_VERTEX", "START_OVERLAP_FRACTION", "BALANCE_FRACTION"]

#: number of simultaneous contacts per surface node assumed by the critical time step estimate
CONTACTS_PER_NODE = 2
#: the same for each vertex of a rigid particle (its edges and faces load the same master)
RIGID_CONTACTS_PER_VERTEX = 8

#: a fresh scene may start with at most this fraction of its energy (kinetic, bond elastic and the
#: gravity potential range, see Simulation) stored in contacts; more means overlapping bodies
START_OVERLAP_FRACTION = 0.01
#: the run stops when the energy balance |E - E(0)| exceeds this fraction of the energy reference
BALANCE_FRACTION = 0.25

#: dt="auto" is re-estimated at steps the state sets (saved with it, State.dt_check, so that a resumed
#: run takes the same steps): the next one comes when the fastest surface node, at its speed and
#: acceleration, could have travelled DT_CHECK_TRAVEL of its radius, and DT_CHECK_MAX steps on at the
#: latest. At the speed limit (SPEED_FRACTION of the radius per step) that is every 5 steps
DT_CHECK_TRAVEL = 0.25
DT_CHECK_MAX = 1000
#: at a re-estimate dt="auto" shrinks at once but grows by at most this factor: a body whose speed
#: passes through zero in an impact keeps a time step near its approach's (a rigid cube thrown at
#: 100 m/s loses 2.7 % of its energy in the bounce if dt grows to the critical estimate
#: mid-impact, 0.24 % at a factor 1.05, 0.002 % at this one)
DT_GROWTH = 1.02
#: a resumed state's saved dt is kept while it is at most this factor above the speed limit at the
#: state's own speeds (a state whose speeds were edited gets a new one)
DT_RESUME_SLACK = 2.0

#: the contact kernel's arrays of a scene without contacts (the same Numba types as an engine's)
_EMPTY_CONTACT_ARGS = empty_contact_arrays()


def _whole(v, name: str, least: int) -> int:
    """run()'s argument ``name`` as a whole number of at least ``least``, or a ValueError."""
    return whole_number(v, name, least, "run")


def _rigid_contact_counts(model: Model, rigid_contacts_per_vertex, rigid_contacts):
    """Simulation's ``rigid_contacts_per_vertex`` checked, and its ``rigid_contacts`` as one number
    per particle (NaN: the per-vertex rule), or None."""
    if not (np.isfinite(rigid_contacts_per_vertex) and rigid_contacts_per_vertex > 0):
        raise ValueError(f"rigid_contacts_per_vertex must be positive, got {rigid_contacts_per_vertex!r}")
    if rigid_contacts is None:
        return None
    per_particle = np.broadcast_to(np.asarray(rigid_contacts, dtype=np.float64), (model.n_particles,)).copy()
    given = per_particle[~np.isnan(per_particle)]
    if np.any(~(np.isfinite(given) & (given > 0))):
        raise ValueError("rigid_contacts must be positive numbers (or NaN: per-vertex rule)")
    return per_particle


def _contact_engine(model: Model, state: State, contacts, margin, groups, group_mask):
    """Simulation's contact engine for its ``contacts`` setting ("auto": with two or more bodies
    with surface features; True; False), or None."""
    if not contacts:
        return None
    from .contact.engine import ContactEngine
    engine = ContactEngine(model, state.pos, margin=margin, groups=groups, group_mask=group_mask,
                           vel=state.vel, quat=state.quat)
    return engine if contacts is True or engine.topology.n_bodies >= 2 else None


def _rigid_body_rows(model: Model, k, slaves, masters, per_particle):
    """(which surface nodes ``slaves`` of rigid particles are counted per particle, the masters'
    rows of the critical estimate): ``per_particle`` contacts of the body's stiffest kind (``k``:
    per node, CONTACTS_PER_NODE contacts), each at the worst point and direction of its surface,
    translation and rotation coupled (:func:`rigid_contact_compliance`); NaN particles keep the
    per-vertex rule."""
    c_body = per_particle[model.node_particle[masters]]
    counted = ~np.isnan(c_body)
    k_body = np.zeros(model.n_nodes)
    g_body = np.zeros(model.n_nodes)
    s_c, m_c = slaves[counted], masters[counted]
    g = rigid_contact_compliance(model.node_body_offset[s_c], model.node_radius[s_c],
                                 model.node_inertia[m_c], model.node_mass[m_c])
    np.maximum.at(k_body, m_c, k[s_c] / CONTACTS_PER_NODE)
    np.maximum.at(g_body, m_c, g)
    mm = np.unique(m_c)
    cb = per_particle[model.node_particle[mm]]
    body_rows = np.zeros(model.n_nodes)
    body_rows[mm] = 2.0 * cb * k_body[mm] * g_body[mm]
    held = (model.node_fixed & FIX_TRANSLATION != 0) & (model.node_fixed & FIX_ROTATION != 0)
    body_rows[held] = 0.0           # a held body does not vibrate
    return counted, body_rows


def _says_stop(answer) -> bool:
    """Whether a run's callback returned True (a bool or NumPy bool): stop the run."""
    return isinstance(answer, (bool, np.bool_)) and bool(answer)


def _centre_limits(a, b, kn, centres):
    """The largest approach speeds [m/s] of body ``a`` against each of the bodies ``b`` (pair
    contact stiffness ``kn``) at which a deformable particle's bonds keep its centre node inside
    its faces (inf without one; ``centres``: :meth:`Simulation._centre_holds`)."""
    held_in = np.full(len(b), np.inf)
    for k, body in enumerate(np.append(a, b)):
        if body in centres:
            dist, k_f, m_c = centres[body]
            rows = slice(None) if k == 0 else slice(k - 1, k)
            kn_r = kn[rows][None, :]
            v = (dist[:, None] * np.sqrt(k_f[:, None] * (1.0 + k_f[:, None] / kn_r) / m_c)).min(axis=0)
            held_in[rows] = np.minimum(held_in[rows], v)
    return held_in


class TimeStepTooLarge(ValueError):
    """A requested time step is above the critical estimate."""


class InitialOverlap(ValueError):
    """The scene starts with bodies pressed into each other (see Simulation's start check)."""

    def __init__(self, message, bodies, energy, overlap):
        super().__init__(message)
        self.bodies, self.energy, self.overlap = bodies, energy, overlap


class ApproachTooFast(ValueError):
    """Two bodies approach faster than their contacts can stop them before the cores cross (see
    Simulation's approach check)."""

    def __init__(self, message, bodies, speed, limit):
        super().__init__(message)
        self.bodies, self.speed, self.limit = bodies, speed, limit


class SimulationUnstable(RuntimeError):
    """The run blew up; the state was rolled back to the last good chunk boundary."""

    def __init__(self, message, step, node, quantity):
        super().__init__(message)
        self.step, self.node, self.quantity = step, node, quantity


class Simulation:
    """A model, its state, the time step and the work arrays of the time loop."""

    def __init__(self, model: Model, state: State, dt="auto", safety: float = DEFAULT_SAFETY,
                 force_dt: bool = False, check_every: int = 100, contacts="auto",
                 contact_margin: float | None = None, collision_groups=None, group_mask=None,
                 rigid_contacts_per_vertex: float = RIGID_CONTACTS_PER_VERTEX, rigid_contacts=None,
                 allow_core_crossing: bool = False, accept_initial_overlap: bool = False):
        """``contacts``: "auto" (a contact engine when the scene has two or more bodies with surface
        features), True or False. ``contact_margin`` is the Verlet distance [m] (default half the
        smallest surface radius); ``collision_groups``/``group_mask`` rule pairs out (see
        :func:`prism.contact.broadphase.sweep_and_prune`). ``rigid_contacts_per_vertex``: how many
        contacts of the stiffest kind each vertex of a rigid particle counts for in the critical time
        step estimate (see RIGID_CONTACTS_PER_VERTEX; a scene that knows its bodies touch through few
        contacts may lower it). ``rigid_contacts`` replaces that rule by a number of contacts per
        rigid particle (one number, or one per particle with NaN for "use the per-vertex rule"), each
        of its stiffest kind, at the worst point and direction of its surface with translation and
        rotation coupled (:func:`prism.integrate.timestep.rigid_contact_compliance`): for a scene
        that measured how many contacts its bodies carry, e.g. with
        :meth:`touching_contacts_per_particle` on a settled packing, plus headroom. (The per-vertex
        rule keeps separate translational and rotational rows, each vertex's contacts at its arm
        ``|offset| + radius`` over the smallest moment.)

        ``dt="auto"`` is ``safety`` × the critical estimate, and with contacts at most
        ``dt_damped_contact`` (the step that resolves the damped contacts of free nodes,
        :func:`~prism.integrate.timestep.damped_contact_dt`; inf without damping or free nodes) and
        :data:`~prism.integrate.timestep.SPEED_FRACTION` × the time any surface node takes to travel
        its radius at its current speed (:func:`~prism.integrate.timestep.speed_limited_dt`),
        re-estimated at every contact refresh and at the start of every :meth:`run`
        (``dt_limit`` says which bound holds). A given ``dt`` is never changed.

        Guards (docs/checks.md): a contact whose overlap reaches CORE_CROSSING_FRACTION of the sum of
        its rounding radii stops the run with :class:`SimulationUnstable` (:mod:`prism.contact.crossing`) unless
        ``allow_core_crossing``; a scene that starts at step 0 with more than
        :data:`START_OVERLAP_FRACTION` of its energy in contacts, or with a contact past the
        core-crossing limit, is refused with :class:`InitialOverlap` unless ``accept_initial_overlap``
        (:meth:`separate_overlaps` pushes overlapping bodies apart). A state resumed from a run
        (step > 0) holds its contact energy as part of the scene's and is not refused for it. Two
        bodies approaching faster than their contacts can stop them before the cores cross, or than
        a deformable particle's bonds keep its centre inside it, are refused with
        :class:`ApproachTooFast` (:meth:`approach_limits`) unless ``allow_core_crossing``.

        ``dt="auto"`` keeps the time step and re-estimate step saved with a state a run advanced
        (``state.dt``, ``state.dt_check``): a run resumed from a trajectory takes the same steps."""
        per_particle = _rigid_contact_counts(model, rigid_contacts_per_vertex, rigid_contacts)
        model.validate()
        ensure_threads_configured()        # the threading layer and thread count, before any kernel runs
        if state.pos.shape != (model.n_nodes, 3) or state.bond_broken.shape != (model.n_bonds,):
            raise ValueError("state does not match the model (node or bond counts differ)")
        self.model, self.state = model, state
        self.contacts = _contact_engine(model, state, contacts, contact_margin, collision_groups, group_mask)
        self.critical = critical_time_step(model, *self._contact_rows(rigid_contacts_per_vertex, per_particle))
        self.dt_damped_contact = self._damped_contact_dt()
        self.allow_core_crossing = bool(allow_core_crossing)
        resumed_dt = self._choose_dt(dt, safety, force_dt)
        self.check_every = int(check_every)
        self._work_arrays()
        self._parallel_settings()
        self.update_forces()
        self._dt_check = None          # the step of the next dt="auto" re-estimate (None: never)
        if self._auto_dt is not None and self.contacts is not None:
            self._dt_check = state.dt_check if resumed_dt else self._next_dt_check()
        # the balance's reference E(0): that of the run a resumed state continues (saved with it, like
        # the work and dissipation integrals), else the energy now
        self._set_energy_reference(state.energy_reference)
        # the fixed closed bodies (ground, walls): at every refresh no node may be inside their cores
        self._fixed_cores = self._fixed_closed_bodies()
        if not accept_initial_overlap:
            self._check_start()
        if not self.allow_core_crossing:
            self._check_approach()
        self.wall_time = 0.0
        self.steps_run = 0
        # time origin: t = t_origin + step·dt (0 for a fresh run and for one resumed from a file)
        self._t_origin = state.time - state.step * self.dt
        self._fixed_core_cache = None
        self._seen = self._state_seen()

    # ------------------------------------------------------------------ set-up
    def _damped_contact_dt(self) -> float:
        """The step that resolves the damped contacts of the free nodes (no bond, no particle, not
        held; e.g. sphere nodes): :func:`~prism.integrate.timestep.damped_contact_dt` of each one's
        stiffest contact and the scene's largest damping ratio, its mass in series with the lightest
        other free node's (two free nodes meet with their reduced mass); inf without them. A node
        held by bonds (a deformable particle's, a wire's) or a rigid body shares its contacts' load
        with the rest of its body, which the critical estimate's rows count, and counts here as an
        immovable partner."""
        c, m = self.contacts, self.model
        if c is None or not np.any(c.mat_zeta > 0):
            return np.inf
        k = c.max_stiffness_per_node(m.n_nodes)
        free = ((m.node_particle == NO_PARTICLE) & (m.node_master < 0) & ((m.node_fixed & FIX_TRANSLATION) == 0)
                & (m.node_mass > 0) & (k > 0))
        if m.n_bonds:
            free[m.bond_nodes.ravel()] = False
        free[m.node_master[m.node_master >= 0]] = False
        nodes = np.flatnonzero(free)
        if not len(nodes):
            return np.inf
        k = k[nodes]
        inv = 1.0 / m.node_mass[nodes]
        # the largest inverse mass among the other free nodes: the first, or the second for the first
        order = np.argsort(inv)[::-1]
        other = np.full(len(nodes), inv[order[0]])
        other[order[0]] = inv[order[1]] if len(nodes) > 1 else 0.0
        dt, _ = damped_contact_dt(k, 1.0 / (inv + other), np.full(len(nodes), c.mat_zeta.max()))
        return dt

    def _contact_rows(self, rigid_contacts_per_vertex: float, per_particle):
        """The contacts' rows of the critical time step estimate (:func:`critical_time_step`'s
        ``extra_t``, ``extra_r``, ``body_rows``; all None without contacts): up to CONTACTS_PER_NODE
        contacts of the stiffest kind on each node, a rigid particle's counted on its master
        (``rigid_contacts_per_vertex`` per vertex, or ``per_particle``: contacts per particle, NaN
        for the per-vertex rule; see __init__)."""
        model = self.model
        extra_t = extra_r = body_rows = None
        if self.contacts is None:
            return extra_t, extra_r, body_rows
        # contact stiffness estimate: up to CONTACTS_PER_NODE contacts of the stiffest kind on a node;
        # friction acts at the node radius, so it also loads the node's rotation
        k = CONTACTS_PER_NODE * self.contacts.max_stiffness_per_node(model.n_nodes)
        extra_t = 2.0 * k
        extra_r = 2.0 * k * model.node_radius ** 2
        # rigid particles: their surface nodes' contacts load the master, at the lever arm; the
        # edges and faces of a rigid body carry contacts too, all on the one master, so each
        # vertex counts for RIGID_CONTACTS_PER_VERTEX contacts (8: the settling benchmark's
        # rigid cubes went unstable at 2)
        slaves = np.flatnonzero(model.node_master >= 0)
        if len(slaves):
            arm = np.linalg.norm(model.node_body_offset[slaves], axis=1) + model.node_radius[slaves]
            masters = model.node_master[slaves]
            counted = np.zeros(len(slaves), bool)
            if per_particle is not None:
                counted, body_rows = _rigid_body_rows(model, k, slaves, masters, per_particle)
            rule = ~counted
            kr = k[slaves[rule]] * (rigid_contacts_per_vertex / CONTACTS_PER_NODE)
            np.add.at(extra_t, masters[rule], 2.0 * kr)
            np.add.at(extra_r, masters[rule], 2.0 * kr * arm[rule] ** 2)
            extra_t[slaves] = 0.0
            extra_r[slaves] = 0.0
        return extra_t, extra_r, body_rows

    def _choose_dt(self, dt, safety, force_dt) -> bool:
        """Set ``self.dt`` (and ``_auto_dt``, ``dt_limit``) from __init__'s ``dt``, ``safety`` and
        ``force_dt``, checked against the critical estimate; True if dt="auto" resumes the time step
        saved with the state (:meth:`_resumes_dt`)."""
        self._auto_dt = None
        self._auto_limit = "critical"
        self.dt_limit = "given"
        resumed_dt = False
        if isinstance(dt, str):
            if dt != "auto":
                raise ValueError(f"dt must be a number of seconds or 'auto', got {dt!r}")
            if not np.isfinite(self.critical.dt_crit):
                raise ValueError("dt='auto' needs something stiff in the scene; give dt explicitly")
            if not is_number(safety) or not (0.0 < safety <= 1.0 or (force_dt and np.isfinite(safety)
                                                                      and safety > 0.0)):
                raise ValueError(f"safety must lie in (0, 1] (the fraction of the critical time step "
                                 f"dt='auto' takes; above 1 only with force_dt=True), got {safety!r}")
            self._auto_dt = min(safety * self.critical.dt_crit, self.dt_damped_contact)
            self._auto_limit = "damped contact" if self.dt_damped_contact < safety * self.critical.dt_crit \
                else "critical"
            dt, self.dt_limit = self._speed_limited(self._auto_dt)
            resumed_dt = self._resumes_dt(self.state, dt)
            if resumed_dt:
                dt = self.state.dt
                self.dt_limit = "speed" if dt < self._auto_dt else self._auto_limit
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        if dt > self.critical.dt_crit and not force_dt:
            raise TimeStepTooLarge(
                f"requested dt = {dt:.4g} s exceeds the critical time step estimate "
                f"{self.critical.dt_crit:.4g} s ({self.critical}); use dt <= {self.critical.dt_crit:.4g} s "
                f"or force it (force_dt=True / --force-dt)")
        self.dt = dt
        return resumed_dt

    def _work_arrays(self) -> None:
        """The time loop's force, torque, half-step orientation, energy, status and ``acc`` arrays,
        after checking the state's bond arrays against the model."""
        model, state = self.model, self.state
        n, nb = model.n_nodes, model.n_bonds
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self._qhalf = np.zeros((n, 4))
        self.bond_energy = np.zeros(6)   # bond axial, shear, bending, twisting, contact, n touching
        self._status = np.zeros(STATUS_SLOTS, dtype=np.int64)
        if any(len(a) != nb for a in (state.bond_plastic_elongation, state.bond_plastic_path,
                                      state.bond_axial_force)):
            raise ValueError("state does not match the model (bond plastic arrays have the wrong length)")
        if np.shape(state.bond_break_log) != (nb, 2):
            raise ValueError(f"state does not match the model (bond_break_log has shape "
                             f"{np.shape(state.bond_break_log)}, the model needs {(nb, 2)})")
        state.bond_break_log = np.ascontiguousarray(state.bond_break_log, dtype=np.float64)
        self._acc = np.array([state.work_external, state.dissipated, state.plastic_work])

    def _parallel_settings(self) -> None:
        """The parallel ranges' settings at their defaults (prism.parallel), and their cache."""
        # the bonds in `bond_chunks` ranges on Numba's threads from `parallel_min_bonds` bonds on
        # (prism.bonds.bond_forces_in_chunks), the node loops of a step in `node_chunks` ranges from
        # `parallel_min_nodes` nodes on (prism.integrate.leapfrog); the ranges are cut by prism.parallel;
        # 1: serially. Splits cached per setting
        self.bond_chunks = PARALLEL_BOND_CHUNKS
        self.parallel_min_bonds = PARALLEL_MIN_BONDS
        self.node_chunks = PARALLEL_NODE_CHUNKS
        self.parallel_min_nodes = PARALLEL_MIN_NODES
        self._splits = {}

    def _fixed_closed_bodies(self) -> list:
        """The contact bodies with a core (four or more faces) whose nodes are all held (FIX_TRANSLATION)."""
        if self.contacts is None:
            return []
        model, t = self.model, self.contacts.topology
        on = t.node_body >= 0
        n_b = len(t.body_face_ptr) - 1
        nodes = np.bincount(t.node_body[on], minlength=n_b)
        held = np.bincount(t.node_body[on], weights=(model.node_fixed[on] & FIX_TRANSLATION) != 0, minlength=n_b)
        return np.flatnonzero((np.diff(t.body_face_ptr) >= 4) & (nodes > 0) & (held == nodes)).tolist()

    # ------------------------------------------------------------------ guards
    def gravity_range(self) -> float:
        """The gravity potential range of the scene [J]: the free nodes' mass × |g| × the scene's
        extent along g (nodes' positions ± radii, fixed ones included) at the current state."""
        m, s = self.model, self.state
        g = float(np.linalg.norm(m.gravity))
        if g == 0.0 or not m.n_nodes:
            return 0.0
        h = s.pos @ (m.gravity / g)
        extent = float((h + m.node_radius).max() - (h - m.node_radius).min())
        free = (m.node_fixed & FIX_TRANSLATION) == 0
        return float(m.node_mass[free].sum()) * g * extent

    def _set_energy_reference(self, resumed: float | None = None) -> None:
        """The balance's E(0) (``resumed``: the one a resumed run continues) and the guards' energy
        scale from the current state: the kinetic and
        elastic energy (the contacts' too: rocks pressed into a net may hold no other) plus the
        gravity potential range (a scene at rest under gravity has no other; the difference of two
        large potentials over a few tiny steps is round-off, not a scale)."""
        e = self.energies()
        self._e0 = e["total"] if resumed is None else float(resumed)
        scale = e["kinetic_translational"] + e["kinetic_rotational"] + e["bond_elastic"] + e["contact_elastic"] \
            + self.gravity_range()
        cross = np.inf if self.allow_core_crossing else CORE_CROSSING_FRACTION
        self._guard = np.array([self._e0, scale, e["gravity_potential"], BALANCE_FRACTION, cross])

    def _describe_bodies(self, row: int) -> tuple[str, tuple[int, int]]:
        """'body A (particle p) and body B (fixed …)' of contact candidate ``row``, and (A, B)."""
        pair = (int(self.contacts.cand[row, 3]), int(self.contacts.cand[row, 4]))
        return self._describe_pair(pair), pair

    def _describe_pair(self, pair) -> str:
        m = self.model
        nb = self.contacts.topology.node_body
        names = []
        for b in pair:
            nodes = np.flatnonzero(nb == b)
            p = int(m.node_particle[nodes[0]]) if len(nodes) else -1
            held = len(nodes) and bool(np.all(m.node_fixed[nodes] & FIX_TRANSLATION))
            what = f"particle {p}" if p >= 0 else f"nodes {int(nodes[0])}…{int(nodes[-1])}"
            names.append(f"body {b} ({what}{', fixed' if held else ''})")
        return " and ".join(names)

    def _node_inside_a_core(self):
        """(node, its body, the body whose core holds it, depth [m]) of the deepest node of a body
        (a deformable particle's centre too) inside another body's core (the convex hull of its
        pfacets), or None. A body placed inside
        another touches it with no feature pair (a cube's edges cross the box's faces, and edges
        meet faces only through vertices), and a vertex pushed through a face's core plane shows a
        shrinking overlap: this test sees both. Candidates: the nodes in each body's bounding
        sphere (a k-d tree over all nodes)."""
        t = self.contacts.topology
        pos, nb = self.state.pos, t.node_body
        count = np.diff(t.body_face_ptr)
        a, n, centre, closed = self._core_planes(np.arange(len(count)))
        if not len(closed):
            return None
        face_body = np.repeat(np.arange(len(count)), count)
        on = np.flatnonzero(nb >= 0)
        from scipy.spatial import cKDTree
        reach = np.zeros(len(count))
        corners = pos[t.face_nodes[t.body_face]]
        np.maximum.at(reach, face_body, np.linalg.norm(corners - centre[face_body][:, None], axis=2).max(axis=1))
        hits = cKDTree(pos[on]).query_ball_point(centre[closed], reach[closed])
        pair_b = np.repeat(closed, [len(h) for h in hits])
        pair_n = on[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])] if len(pair_b) else pair_b
        other = nb[pair_n] != pair_b
        pair_b, pair_n = pair_b[other], pair_n[other]
        if not len(pair_b):
            return None
        depth = self._core_depth(pair_n, pair_b, a, n)
        w = int(np.argmax(depth))
        if depth[w] <= 0:
            return None
        return int(pair_n[w]), int(nb[pair_n[w]]), int(pair_b[w]), float(depth[w])

    def _core_planes(self, bodies):
        """(a, n, centre, closed): per face of the topology a point and the outward unit normal of
        its plane (rows of the faces of ``bodies`` only; the others are zero), per body the centre of
        its faces, and those of ``bodies`` with a core: four or more faces and a volume (the centre
        strictly inside every face's plane, not a flat sheet)."""
        t = self.contacts.topology
        ptr = t.body_face_ptr
        count = np.diff(ptr)
        bodies = np.asarray(bodies, dtype=np.int64)
        rows = np.concatenate([np.arange(ptr[b], ptr[b + 1]) for b in bodies]) if len(bodies) else \
            np.zeros(0, dtype=np.int64)
        fb = np.repeat(bodies, count[bodies])
        corners = self.state.pos[t.face_nodes[t.body_face[rows]]]                  # (F, 3, 3)
        a = np.zeros((len(t.body_face), 3))
        n = np.zeros((len(t.body_face), 3))
        a[rows] = corners[:, 0]
        nr = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        nr /= np.linalg.norm(nr, axis=1)[:, None]
        centre = np.zeros((len(count), 3))
        np.add.at(centre, fb, corners.mean(axis=1))
        centre /= np.maximum(count, 1)[:, None]
        inner = ((centre[fb] - corners[:, 0]) * nr).sum(axis=1)
        nr[inner > 0] *= -1.0                                                      # outward normals
        n[rows] = nr
        solid = np.ones(len(count), bool)
        scale = np.abs(self.state.pos[t.face_nodes[t.body_face]]).max(initial=1.0)     # the scene's
        np.logical_and.at(solid, fb, np.abs(inner) > 1e-9 * scale)
        return a, n, centre, bodies[(count[bodies] >= 4) & solid[bodies]]

    def _core_depth(self, nodes, bodies, a, n) -> np.ndarray:
        """Depth [m] of each node inside the paired body's core (negative outside: −max over the
        body's faces of the node's signed distance to the face's plane, a lower bound of its distance
        to the convex core), pairs in blocks."""
        ptr = self.contacts.topology.body_face_ptr
        pos = self.state.pos
        depth = np.empty(len(nodes))
        if not len(nodes):
            return depth
        f_max = int(np.diff(ptr)[bodies].max())
        step = max(1, 200_000 // f_max)
        k = np.arange(f_max)
        for s0 in range(0, len(nodes), step):
            b, p = bodies[s0:s0 + step], pos[nodes[s0:s0 + step]]
            f = np.minimum(ptr[b][:, None] + k, ptr[b + 1][:, None] - 1)            # padded by repeats
            depth[s0:s0 + step] = -np.einsum("pfk,pfk->pf", p[:, None, :] - a[f], n[f]).max(axis=1)
        return depth

    def _node_inside_a_fixed_core(self):
        """:meth:`_node_inside_a_core` of the fixed closed bodies (``self._fixed_cores``), at the cost
        of the nodes that moved: each node's clearance (its smallest distance bound to those cores,
        :meth:`_core_depth`) and position are kept from the last evaluation, and only a node that
        has since moved as far as its clearance can be inside a core now. The cores are rebuilt
        (every node evaluated) when a fixed body's nodes moved (imposed motion)."""
        t = self.contacts.topology
        pos, nb = self.state.pos, t.node_body
        core_nodes = np.flatnonzero(np.isin(nb, self._fixed_cores))
        cache = self._fixed_core_cache
        if cache is None or not np.array_equal(cache["core_pos"], pos[core_nodes]):
            a, n, _, closed = self._core_planes(self._fixed_cores)
            on = np.flatnonzero(nb >= 0)
            cache = self._fixed_core_cache = {
                "core_pos": pos[core_nodes].copy(), "a": a, "n": n, "closed": closed,
                "pos": pos.copy(), "clear": np.full(len(pos), -np.inf), "on": on}
            todo = on
        else:
            on = cache["on"]
            d = pos[on] - cache["pos"][on]
            todo = on[np.einsum("ij,ij->i", d, d) >= np.maximum(cache["clear"][on], 0.0) ** 2]
        closed = cache["closed"]
        if not len(closed) or not len(todo):
            return None
        pair_n = np.repeat(todo, len(closed))
        pair_b = np.tile(closed, len(todo))
        depth = self._core_depth(pair_n, pair_b, cache["a"], cache["n"])
        depth[nb[pair_n] == pair_b] = -np.inf                                      # a body's own core
        per_node = depth.reshape(len(todo), len(closed))
        cache["clear"][todo] = -per_node.max(axis=1)
        cache["pos"][todo] = pos[todo]
        w = int(np.argmax(depth))
        if depth[w] <= 0:
            return None
        return int(pair_n[w]), int(nb[pair_n[w]]), int(pair_b[w]), float(depth[w])

    def _check_start(self) -> None:
        """Refuse a scene whose contacts cross cores, or (at step 0) hold more than
        START_OVERLAP_FRACTION of the scene's energy (see __init__)."""
        c = self.contacts
        if c is None:
            return
        inside = None if self.allow_core_crossing else self._node_inside_a_core()
        if inside is not None:
            node, b_node, b_core, depth = inside
            raise InitialOverlap(f"the scene starts with overlapping bodies: node {node} of body {b_node} lies "
                                 f"{depth:.4g} m inside the core of body {b_core} (cores cross); the pair is "
                                 f"{self._describe_pair((b_node, b_core))}. Separate them (move the body out) or "
                                 f"accept it (accept_initial_overlap=True)", (b_node, b_core), 0.0, depth)
        n = c.n_cand
        if n == 0:
            return
        cross = np.inf if self.allow_core_crossing else CORE_CROSSING_FRACTION
        row, ratio = deepest_crossing(c.kernel_args(), n, cross)
        e = self.energies()
        uc = e["contact_elastic"]
        scene = e["kinetic_translational"] + e["kinetic_rotational"] + e["bond_elastic"] + self.gravity_range()
        too_much = self.state.step == 0 and uc > START_OVERLAP_FRACTION * scene
        if row < 0 and not too_much:
            return
        if row < 0:
            row = int(np.argmax(c.phys[:n, 0] * c.overlap[:n] ** 2))
        names, pair = self._describe_bodies(row)
        ov = float(c.overlap[row])
        why = (f"its contacts hold {uc:.4g} J, more than {100 * START_OVERLAP_FRACTION:g} % of the scene's "
               f"energy {scene:.4g} J (kinetic, bond elastic and gravity potential range)") if too_much else \
            f"a contact's overlap is {ratio:.3g} of the sum of its rounding radii (cores cross)"
        raise InitialOverlap(f"the scene starts with overlapping bodies: {why}; the worst pair is {names} "
                             f"(overlap {ov:.4g} m). Separate them (Simulation.separate_overlaps) or accept "
                             f"it (accept_initial_overlap=True)", pair, uc, ov)

    def _body_nodes(self):
        """(owner, mass, held): each node's contact body (its surface nodes and the other nodes of its
        particle: a rigid one's master, a deformable one's centre; -1 for none), and per body its
        mass and whether a node of it is held."""
        m, nb = self.model, self.contacts.topology.node_body
        n_bodies = int(nb.max(initial=-1)) + 1
        surface = nb >= 0
        body_of_particle = np.full(m.n_particles + 1, -1, dtype=np.int64)
        body_of_particle[m.node_particle[surface]] = nb[surface]
        owner = np.where(surface, nb, body_of_particle[m.node_particle])
        mass = np.zeros(n_bodies)
        held = np.zeros(n_bodies, bool)
        on = owner >= 0
        np.add.at(mass, owner[on], m.node_mass[on])
        np.logical_or.at(held, owner[on], (m.node_fixed[on] & FIX_TRANSLATION) != 0)
        return owner, mass, held

    def approach_limits(self):
        """Pairs of bodies on a collision course, as arrays (a, b, approach speed [m/s], the largest
        speed their contacts can stop before the cores cross [m/s], the largest at which a deformable
        particle's bonds keep its centre node inside its faces [m/s], inf without one).

        Each body moves on a straight line at its centre of mass velocity; two meet when their
        bounding spheres (radius R about the surface nodes' centre) do, at the normal approach speed
        ``|w|·√(1 − (p / (R_a + R_b))²)`` of the spheres (w the relative velocity, p the miss
        distance). Stopping it within ``CORE_CROSSING_FRACTION·(r_a + r_b)`` of overlap (the bodies'
        largest rounding radii) takes ``½ μ v² ≤ ½ kn (f (r_a + r_b))²``: one contact per surface
        node, kn the stiffest contact of the pair, μ the reduced mass of the two bodies' shares per
        node (a particle's mass over its surface nodes, every node touching at once; a body of
        loose or wire nodes, its lightest free node; a held body does not move). The limit is
        generous: a corner or an edge first carries the body on fewer contacts.

        When a deformable particle's faces are stopped, its centre node (most of its mass, no contact
        geometry) goes on, held by its bonds only: at relative speed v it reaches the plane of face f
        if ``½ m_c v² ≥ ½ k_f h_f² (1 + k_f / kn)`` (:meth:`_centre_holds`; one contact of stiffness kn
        in series softens the stop). A flat rock's centre, bonded to vertices nearly in its plane,
        is held against its wide faces by the bonds' shear stiffness only."""
        owner, mass, held = self._body_nodes()
        surf, bodies = self._bodies_in_motion(owner, mass, held)
        moving = np.flatnonzero(np.isfinite(bodies["share"]) & np.any(bodies["vel"] != 0.0, axis=1))
        centres = self._centre_holds(owner, surf) if len(moving) else {}
        out = [], [], [], [], []
        for a in moving:
            for lst, v in zip(out, self._approaches_of(a, moving, bodies, centres)):
                lst.append(v)
        if not moving.size:
            return tuple(np.zeros(0, dtype=t) for t in (np.int64, np.int64, float, float, float))
        return tuple(np.concatenate(v) for v in out)

    def _bodies_in_motion(self, owner, mass, held):
        """(the surface nodes, per body of :meth:`approach_limits`: ``centre`` of its surface nodes,
        ``vel`` of its centre of mass, ``reach`` (bounding sphere radius), ``r_max`` (largest
        rounding radius), ``er`` (largest Young's modulus × radius), ``share`` (its mass per surface
        node, inf when held)) from :meth:`_body_nodes`' ``owner``, ``mass``, ``held``."""
        c, m, s = self.contacts, self.model, self.state
        t = c.topology
        n_b = len(mass)
        # the surface nodes: those of a vertex, edge or face (a rigid master, a deformable centre: none)
        surf = np.unique(np.concatenate([t.vert_node, t.edge_nodes.ravel(), t.face_nodes.ravel()]))
        b_s = t.node_body[surf]
        n_surf = np.bincount(b_s, minlength=n_b)
        centre = np.zeros((n_b, 3))
        np.add.at(centre, b_s, s.pos[surf])
        centre /= np.maximum(n_surf, 1)[:, None]
        on = owner >= 0
        mom = np.zeros((n_b, 3))
        np.add.at(mom, owner[on], m.node_mass[on, None] * s.vel[on])
        vel = np.where(mass[:, None] > 0, mom / np.where(mass > 0, mass, 1.0)[:, None], 0.0)
        reach = np.zeros(n_b)
        np.maximum.at(reach, b_s, np.linalg.norm(s.pos[surf] - centre[b_s], axis=1) + m.node_radius[surf])
        r_max = np.zeros(n_b)
        np.maximum.at(r_max, b_s, m.node_radius[surf])
        er = np.zeros(n_b)
        np.maximum.at(er, b_s, c.mat_young[c.node_material[surf]] * c.node_radius[surf])
        free = (m.node_fixed[surf] & FIX_TRANSLATION) == 0
        lightest = np.full(n_b, np.inf)
        np.minimum.at(lightest, b_s[free], m.node_mass[surf[free]])
        particle = np.zeros(n_b, bool)
        particle[b_s] = m.node_particle[surf] >= 0
        share = np.where(particle & ~held, mass / np.maximum(n_surf, 1), lightest)
        share[held & particle] = np.inf
        return surf, {"n": n_b, "centre": centre, "vel": vel, "reach": reach, "r_max": r_max, "er": er,
                      "share": share}

    def _approaches_of(self, a, moving, bodies, centres):
        """:meth:`approach_limits`' rows of moving body ``a`` (each pair of ``moving`` bodies once):
        (a, b, approach speed, contact limit, centre limit) of the bodies b on a collision course
        with it (``bodies``: :meth:`_bodies_in_motion`; ``centres``: :meth:`_centre_holds`)."""
        centre, vel, reach, share, er, r_max = (bodies[k] for k in ("centre", "vel", "reach", "share", "er", "r_max"))
        b = np.arange(bodies["n"])
        b = b[(b != a) & ~(np.isin(b, moving) & (b < a))]          # each moving pair once
        d = centre[b] - centre[a]
        w = vel[b] - vel[a]
        w2 = (w * w).sum(axis=1)
        dw = (d * w).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            miss2 = np.maximum((d * d).sum(axis=1) - dw ** 2 / w2, 0.0)
        touch = reach[a] + reach[b]
        on_course = (dw < 0) & (miss2 < touch ** 2)
        b, w2, miss2, touch = b[on_course], w2[on_course], miss2[on_course], touch[on_course]
        speed = np.sqrt(w2 * (1.0 - miss2 / touch ** 2))
        sa, sb = share[a], share[b]
        mu = np.where(np.isinf(sb), sa, sa * sb / np.where(np.isinf(sb), 1.0, sa + sb))
        kn = 2.0 * er[a] * er[b] / (er[a] + er[b])
        with np.errstate(divide="ignore"):
            limit = CORE_CROSSING_FRACTION * (r_max[a] + r_max[b]) * np.sqrt(kn / mu)
        return np.full(len(b), a), b, speed, limit, _centre_limits(a, b, kn, centres)

    def _centre_holds(self, owner, surf) -> dict:
        """Per deformable particle's body: (distance [m] of its centre node to each of its faces'
        planes, the centre's bond stiffness against that face [N/m], the centre's mass [kg]). The
        centre is held by its bonds to the vertices (K = Σ kn e eᵀ + ks (I − e eᵀ)); reaching the
        plane of face f (unit normal n, distance h) takes at least ½ h² / (nᵀ K⁻¹ n) of energy."""
        m, s, t = self.model, self.state, self.contacts.topology
        is_surf = np.zeros(m.n_nodes, bool)
        is_surf[surf] = True
        inner = np.flatnonzero((owner >= 0) & ~is_surf & (m.node_master < 0) & (m.node_mass > 0)
                               & (m.node_particle >= 0))
        bodies = owner[inner]
        deformable = [(int(b), int(c)) for b, c in zip(bodies, inner)
                      if not np.any(m.node_master[surf[t.node_body[surf] == b]] >= 0)]
        if not deformable:
            return {}
        a, n, _, closed = self._core_planes([b for b, _ in deformable])
        ptr = t.body_face_ptr
        out = {}
        for b, c in deformable:
            if b not in closed:
                continue
            at = np.flatnonzero((m.bond_nodes == c).any(axis=1))
            other = np.where(m.bond_nodes[at, 0] == c, m.bond_nodes[at, 1], m.bond_nodes[at, 0])
            e = s.pos[other] - s.pos[c]
            e /= np.linalg.norm(e, axis=1)[:, None]
            ee = np.einsum("bi,bj->bij", e, e)
            K = (m.bond_kn[at, None, None] * ee + m.bond_ks[at, None, None] * (np.eye(3) - ee)).sum(axis=0)
            f = slice(ptr[b], ptr[b + 1])
            dist = -((s.pos[c] - a[f]) * n[f]).sum(axis=1)
            with np.errstate(divide="ignore"):
                k_f = 1.0 / np.einsum("fi,ij,fj->f", n[f], np.linalg.pinv(K), n[f])
            out[b] = (np.maximum(dist, 0.0), k_f, float(m.node_mass[c]))
        return out

    def _check_approach(self) -> None:
        """Refuse a scene in which two bodies approach faster than their contacts can stop them
        before the cores cross (:meth:`approach_limits`)."""
        if self.contacts is None:
            return
        a, b, speed, limit, held_in = self.approach_limits()
        ratio = speed / np.minimum(limit, held_in)
        bad = np.flatnonzero(ratio > 1.0)
        if not len(bad):
            return
        w = bad[np.argmax(ratio[bad])]
        pair = (int(a[w]), int(b[w]))
        if held_in[w] < limit[w]:
            raise ApproachTooFast(
                f"{self._describe_pair(pair)} approach each other at {speed[w]:.4g} m/s; the bonds of a deformable "
                f"particle hold its centre node inside its faces only up to {held_in[w]:.4g} m/s (its weakest "
                f"direction): the centre would pass through its own face. Make it rigid (rigid=True), use a "
                f"lower speed, or allow_core_crossing=True", pair, float(speed[w]), float(held_in[w]))
        raise ApproachTooFast(
            f"{self._describe_pair(pair)} approach each other at {speed[w]:.4g} m/s; their contacts can stop at "
            f"most {limit[w]:.4g} m/s within {CORE_CROSSING_FRACTION:g} of their rounding radii (one contact per "
            f"surface node): the cores would cross. Use stiffer contacts or larger rounding radii, a lower "
            f"speed, or allow_core_crossing=True", pair, float(speed[w]), float(limit[w]))

    def separate_overlaps(self, tolerance: float = 1e-3, max_passes: int = 200) -> int:
        """Push overlapping bodies apart, each moved as a whole (its shape, bonds and rotation kept):
        every touching contact moves its two bodies along its normal by its overlap, shared in
        inverse proportion to their masses (a body with a held node, e.g. a fixed box or a net held
        along its border, does not move), the moves of a pass
        averaged over each body's contacts; passes are repeated until no overlap exceeds
        ``tolerance`` × the sum of the contact's rounding radii. The energy balance starts again from
        the separated state. Returns the number of passes; raises ValueError if ``max_passes`` do
        not separate the bodies (e.g. a body wedged between fixed ones)."""
        c, s = self.contacts, self.state
        if c is None:
            return 0
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be positive and finite, got {tolerance!r}")
        owner, mass, held = self._body_nodes()
        n_bodies, on = len(mass), owner >= 0
        inv = np.where(held | (mass <= 0), 0.0, 1.0 / np.where(mass > 0, mass, 1.0))
        args = c.kernel_args()
        for passes in range(max_passes + 1):
            n = c.n_cand
            rows = np.flatnonzero(c.overlap[:n] > 0)
            radii = np.array([sum(row_radii(args, r)) for r in rows])
            deep = rows[c.overlap[rows] > tolerance * radii]
            if not len(deep):
                break
            if passes == max_passes:
                names, _ = self._describe_bodies(int(deep[np.argmax(c.overlap[deep])]))
                raise ValueError(f"separate_overlaps: {max_passes} passes left overlaps (e.g. {names})")
            a, b = c.cand[deep, 3], c.cand[deep, 4]
            wa, wb = inv[a], inv[b]
            w = wa + wb
            ok = w > 0
            push = (c.overlap[deep] * (1.0 + tolerance))[:, None] * c.geo[deep, 0:3]
            move = np.zeros((n_bodies, 3))
            count = np.zeros(n_bodies)
            np.add.at(move, a[ok], -push[ok] * (wa[ok] / w[ok])[:, None])
            np.add.at(move, b[ok], push[ok] * (wb[ok] / w[ok])[:, None])
            np.add.at(count, a[ok], 1.0)
            np.add.at(count, b[ok], 1.0)
            move /= np.maximum(count, 1.0)[:, None]
            s.pos[on] += move[owner[on]]
            c.refresh(s.pos, s.quat)
            args = c.kernel_args()
            self.update_forces()
        self._set_energy_reference()
        return passes

    def _speed_limited(self, dt_auto: float) -> tuple[float, str]:
        """(dt, which limit holds) of dt="auto" at the current speeds."""
        c = self.contacts
        if c is None:
            return dt_auto, self._auto_limit
        surface = c.topology.node_body >= 0
        dt_v, _ = speed_limited_dt(self.state.vel[surface], self.model.node_radius[surface], SPEED_FRACTION)
        return (dt_v, "speed") if dt_v < dt_auto else (dt_auto, self._auto_limit)

    def _resumes_dt(self, state, dt_now: float) -> bool:
        """Whether dt="auto" keeps the time step and re-estimate step saved with ``state`` (a state a
        run advanced): if that dt is within the critical bound and at most DT_RESUME_SLACK × the speed
        limit at the state's speeds (``dt_now``: dt="auto" at them)."""
        return (state.dt is not None and state.dt_check is not None and state.dt_check > state.step
                and self.contacts is not None and 0.0 < state.dt <= self._auto_dt
                and state.dt <= DT_RESUME_SLACK * dt_now)

    def _next_dt_check(self) -> int:
        """The step of the next dt="auto" re-estimate (see DT_CHECK_TRAVEL): the fastest surface node
        travels ``v·τ + a·τ²/2`` in τ = k·dt; the largest k at which no node's travel exceeds
        DT_CHECK_TRAVEL × its radius (1 to DT_CHECK_MAX). A rigid body's surface nodes take their
        master's acceleration."""
        m, s = self.model, self.state
        nodes = np.flatnonzero(self.contacts.topology.node_body >= 0)
        v = np.sqrt(np.einsum("ij,ij->i", s.vel[nodes], s.vel[nodes]))
        src = np.where(m.node_master[nodes] >= 0, m.node_master[nodes], nodes)
        mass = m.node_mass[src]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(mass > 0, np.linalg.norm(self.force[src], axis=1) / mass, 0.0)
            # the positive root of a τ²/2 + v τ − d = 0 (τ = d / v for a = 0)
            d = DT_CHECK_TRAVEL * m.node_radius[nodes]
            tau = np.where(a > 0, 2.0 * d / (v + np.sqrt(v * v + 2.0 * a * d)), d / v)
        tau = tau[np.isfinite(tau)]
        k = DT_CHECK_MAX if not len(tau) else int(min(DT_CHECK_MAX, max(1.0, np.floor(tau.min() / self.dt))))
        return self.state.step + k

    def _update_auto_dt(self) -> bool:
        """Re-estimate dt="auto" at the current speeds (growing by DT_GROWTH at most) and schedule the
        next re-estimate; True if dt changed. The time stays continuous: the time origin moves so that
        t = t_origin + step·dt holds."""
        if self._auto_dt is None:
            return False
        dt, self.dt_limit = self._speed_limited(self._auto_dt)
        if dt > DT_GROWTH * self.dt:
            dt, self.dt_limit = DT_GROWTH * self.dt, "speed"
        changed = dt != self.dt
        s = self.state
        if changed:
            self.dt = dt
            self._t_origin = s.time - s.step * dt
        if self._dt_check is not None:
            self._dt_check = self._next_dt_check()
        return changed

    def _state_seen(self):
        """What a run leaves: the state object, its step and a copy of its velocities (run() re-estimates
        dt="auto" at its start only if the state was changed since)."""
        return self.state, self.state.step, self.state.vel.copy()

    def _state_changed(self) -> bool:
        st, step, vel = self._seen
        return st is not self.state or step != self.state.step or not np.array_equal(vel, self.state.vel)

    # ------------------------------------------------------------------ diagnostics
    def update_forces(self) -> None:
        """Forces and torques at the current state (e.g. after editing it). The contact history is
        kept as it is (no shear increment, no dissipation counted). Bond plasticity is evaluated as
        in a step (at an unedited state nothing flows); plastic work done here is not counted."""
        m, s = self.model, self.state
        n_cand, cargs, friction, _ = self._contact_args()
        acc = self._acc.copy()     # a re-evaluation must not count dissipation twice
        compute_forces(node_arrays(m, s, self.force, self.torque, self._qhalf), bond_arrays(m, s), self.bond_energy,
                       s.time, n_cand, cargs, 0.0, friction, acc, self._parallel_ranges(), False)

    def touching_contacts_per_particle(self) -> np.ndarray:
        """Number of contacts of each particle (n_particles,) that touched at the last force
        evaluation (a contact between two particles counts for both; read from the candidates'
        body columns and touching flags, which a refresh keeps in step)."""
        m = self.model
        out = np.zeros(m.n_particles, dtype=np.int64)
        c = self.contacts
        if c is None or not m.n_particles:
            return out
        nb = c.topology.node_body
        body_particle = np.full(c.topology.n_bodies, -1, dtype=np.int64)
        on = nb >= 0
        body_particle[nb[on]] = m.node_particle[on]
        t = c.touching()
        for col in (3, 4):
            p = body_particle[c.cand[t, col]]
            np.add.at(out, p[p >= 0], 1)
        return out

    def _chunk_args(self, name, n_items, threshold, split):
        """(split, per-range work array) of the loop run in ``self.<name>`` parallel ranges (one
        range below ``threshold`` items); cached per setting."""
        c = getattr(self, name)
        if isinstance(c, bool) or int(c) != c or c < 1:
            raise ValueError(f"Simulation.{name} must be a positive integer, got {c!r}")
        c = int(c) if n_items >= threshold else 1
        if self._splits.get(name, (None,))[0] != c:
            ranges = split(c)
            self._splits[name] = (c, ranges, np.zeros((len(ranges) - 1, 8)))
        return self._splits[name][1:]

    def _bond_chunk_args(self):
        """(bond ranges, their work arrays: :class:`prism.bonds.BondWork`); see :func:`prism.parallel.bond_ranges`."""
        split, chunk_acc = self._chunk_args("bond_chunks", self.model.n_bonds, self.parallel_min_bonds,
                                            lambda c: bond_ranges(self.model.bond_nodes, c))
        cached = self._splits.get("bond_work")
        if cached is None or cached[0] is not split:
            self._splits["bond_work"] = cached = (split, bond_work(self.model.bond_nodes, split, chunk_acc))
        return split, cached[1]

    def _node_chunk_args(self):
        """(node ranges, their work array, their contact bodies' ranges): see :func:`prism.parallel.body_ranges`."""
        c = self.contacts
        node_body = None if c is None else c.topology.node_body
        split, work = self._chunk_args("node_chunks", self.model.n_nodes, self.parallel_min_nodes,
                                       lambda k: node_chunk_split(self.model.node_master, k, node_body))
        cached = self._splits.get("body_ranges")
        if cached is None or cached[0] is not split:
            bodies = np.array([0, 1], dtype=np.int64) if c is None else \
                body_ranges(split, node_body, c.body_disp.shape[0])
            self._splits["body_ranges"] = cached = (split, bodies)
        return split, work, cached[1]

    def _parallel_ranges(self) -> ParallelRanges:
        """The bond and node loops' ranges and work arrays (:class:`prism.parallel.ParallelRanges`)."""
        bond_split, bond_work_arrays = self._bond_chunk_args()
        node_split, node_work, body_split = self._node_chunk_args()
        return ParallelRanges(bond_split, bond_work_arrays, node_split, node_work, body_split)

    @property
    def break_log(self) -> np.ndarray:
        """(nb, 2): per bond the time [s] and mode (1 tension, 2 shear, 3 bending strength, 4 rupture)
        of its failure, NaN while intact: ``state.bond_break_log`` (saved in trajectories)."""
        return self.state.bond_break_log

    def _contact_args(self):
        """(candidates to evaluate, the contact arrays: :class:`prism.contact.kernel_arrays.ContactArrays`,
        whether any contact has friction, half the Verlet margin; 0 without contacts)."""
        c = self.contacts
        if c is None:
            return 0, _EMPTY_CONTACT_ARGS, False, 0.0
        return c.n_cand, c.kernel_args(), c.friction, c.half_margin

    def energies(self) -> dict:
        """The energies [J] at the current step: kinetic (synchronised velocities), the leapfrog term
        (:func:`prism.integrate.leapfrog.leapfrog_term`: with it the kinetic energy is the half-step
        one, ½v(n−½)·M v(n+½), that the step conserves), bond energies by mode, contact elastic,
        gravity potential, work of loads, dissipated, plastic work, their ``total`` and the
        ``balance`` (total against the run's start; docs/physics.md, "Energy bookkeeping")."""
        m, s = self.model, self.state
        et, er = kinetic_energies(m.node_mass, m.node_inertia, m.node_aspherical, s.vel, s.quat, s.angmom)
        ug = gravity_potential(m.node_mass, s.pos, m.gravity)
        ub = float(self.bond_energy[:N_BOND_ENERGIES].sum())
        uc = float(self.bond_energy[ENERGY_CONTACT])
        ul = leapfrog_term(self.dt, m.node_mass, m.node_inertia, m.node_aspherical, m.node_fixed, s.quat, self.force,
                           self.torque, m.gravity)
        total = et + er + ul + ub + uc + ug - self._acc[ACC_WORK_EXTERNAL] + self._acc[ACC_DISSIPATED]
        out = {"kinetic_translational": et, "kinetic_rotational": er, "leapfrog_term": ul, "bond_elastic": ub,
               "bond_axial": self.bond_energy[ENERGY_AXIAL], "bond_shear": self.bond_energy[ENERGY_SHEAR],
               "bond_bending": self.bond_energy[ENERGY_BENDING], "bond_twisting": self.bond_energy[ENERGY_TWISTING],
               "contact_elastic": uc,
               "gravity_potential": ug, "work_external": self._acc[ACC_WORK_EXTERNAL],
               "dissipated": self._acc[ACC_DISSIPATED], "plastic_work": self._acc[ACC_PLASTIC_WORK], "total": total}
        out["balance"] = total - getattr(self, "_e0", total)
        return {k: float(v) for k, v in out.items()}

    def linear_momentum(self) -> np.ndarray:
        return (self.model.node_mass[:, None] * self.state.vel).sum(axis=0)

    def angular_momentum(self, about=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Total angular momentum about a fixed point: Σ (x − o) × m v + Σ L_node."""
        s = self.state
        r = s.pos - np.asarray(about, float)
        return np.cross(r, self.model.node_mass[:, None] * s.vel).sum(axis=0) + s.angmom.sum(axis=0)

    def centre_of_mass(self, nodes=None) -> np.ndarray:
        m = self.model.node_mass if nodes is None else self.model.node_mass[nodes]
        x = self.state.pos if nodes is None else self.state.pos[nodes]
        return (m[:, None] * x).sum(axis=0) / m.sum()

    def inertia_tensor(self, about=None, nodes=None) -> np.ndarray:
        """Current inertia tensor of (a subset of) the nodes about a point (default: their COM)."""
        idx = np.arange(self.model.n_nodes) if nodes is None else np.asarray(nodes)
        about = self.centre_of_mass(idx) if about is None else np.asarray(about, float)
        m = self.model.node_mass[idx]
        d = self.state.pos[idx] - about
        I = (m * (d * d).sum(axis=1)).sum() * np.eye(3) - np.einsum("n,ni,nj->ij", m, d, d)
        R = quat_to_matrix(self.state.quat[idx])
        return I + np.einsum("nij,nj,nkj->ik", R, self.model.node_inertia[idx], R)

    def body_angular_velocity(self, nodes=None) -> np.ndarray:
        """ω of a node set as a whole: its inertia tensor⁻¹ × its angular momentum about its COM."""
        idx = np.arange(self.model.n_nodes) if nodes is None else np.asarray(nodes)
        c = self.centre_of_mass(idx)
        s = self.state
        L = np.cross(s.pos[idx] - c, self.model.node_mass[idx, None] * s.vel[idx]).sum(axis=0) \
            + s.angmom[idx].sum(axis=0)
        return np.linalg.solve(self.inertia_tensor(c, idx), L)

    # ------------------------------------------------------------------ running
    def _advance(self, n_steps: int) -> int:
        """Up to ``n_steps`` steps in the compiled loop (:func:`prism.integrate.leapfrog.advance`):
        the number done; ``_status`` says why it stopped."""
        m, s = self.model, self.state
        n_cand, cargs, friction, half_margin = self._contact_args()
        control = RunControl(self._acc, self.bond_energy, self._guard, self._status, self.check_every, half_margin)
        nodes = node_arrays(m, s, self.force, self.torque, self._qhalf)
        return advance(n_steps, self.dt, self._t_origin, s.step, nodes, bond_arrays(m, s), load_arrays(m), n_cand,
                       cargs, friction, self._parallel_ranges(), control)

    def _unstable(self, backup, acc_backup, where=None):
        """Restore the last good state and raise SimulationUnstable for the status of the last call
        (``where``: what happened, if not the status's)."""
        code, step, node, qty = (int(v) for v in self._status)
        t = self._t_origin + step * self.dt
        if where is not None:
            pass
        elif code == STATUS_CROSSING:
            names, _ = self._describe_bodies(node)
            ra_rb = np.array(row_radii(self.contacts.kernel_args(), node))
            where = (f"the cores of {names} cross: overlap {self.contacts.overlap[node]:.4g} m reaches "
                     f"{CORE_CROSSING_FRACTION:g} of the sum of their rounding radii {ra_rb.sum():.4g} m "
                     f"(allow_core_crossing=True to go on)")
            node = int(self.contacts.nodes[node, 0])
        elif code == STATUS_NONFINITE:
            where = f"non-finite value in {QUANTITY_NAMES[qty]} at node {node}"
        elif qty == 4:
            where = f"the energy balance broke (energy made, not conserved; fastest node {node})"
        else:
            where = f"runaway energy (fastest node {node})"
        self.state = backup
        self._acc[:] = acc_backup
        self.update_forces()
        raise SimulationUnstable(
            f"simulation unstable at step {step} (t = {t:.6g} s): {where}; dt = {self.dt:.4g} s, critical "
            f"estimate {self.critical.dt_crit:.4g} s. State restored to step {backup.step}; no frame "
            f"was written past it.", step, node, QUANTITY_NAMES[qty])

    def run(self, duration: float | None = None, n_steps: int | None = None, chunk: int = 2000,
            writer=None, frame_every: int | None = None, progress=False, callback=None,
            final_frame: bool = True, callback_every: int | None = None) -> int:
        """Advance by ``duration`` seconds (rounded to whole steps) or ``n_steps`` steps; returns the
        number of steps advanced.

        ``writer`` (a :class:`prism.io.TrajectoryWriter`) gets a frame at every step that is a multiple
        of its ``frame_every`` (the initial frame too if the file is empty) and, with ``final_frame``,
        the state at the end of the run if that step is not one of them (so the last partial frame
        interval is saved; a caller that runs in many short calls passes ``final_frame=False`` and
        saves the end with a last ``run(n_steps=0, writer=w)``). ``frame_every``, if given, must be
        the writer's (the file records one cadence).

        ``callback(sim)`` is called after each piece of the run (a piece ends after ``chunk`` steps,
        at a contact refresh, a frame or a ``dt="auto"`` re-estimate); with ``callback_every=N``
        (steps) it is called after steps N, 2N, … of this run and at no other step (not at the end
        of the run unless the end is one of them): the pieces also end there, which changes no
        result (the trajectory is the one of the same run without a callback, to the bit). A
        callback that returns True stops the run after that step; the run ends as at its last step
        (the final frame with ``final_frame``).

        ``progress``: True for this run's own display on stderr (:class:`prism.progress.Progress`:
        percent, steps/s, ETA, energy balance; in place on a terminal, a line every 10 s in a log), or
        a :class:`~prism.progress.Progress` that a caller running many pieces shares and closes.
        Raises :class:`SimulationUnstable` on a blow-up, after restoring the last good state.
        """
        total, chunk, frame_every, callback_every = self._run_plan(duration, n_steps, chunk, writer, frame_every,
                                                                   callback, callback_every)
        if self._state_changed() and self._update_auto_dt() and duration is not None:
            total = int(round(duration / self.dt))
        t_end = None if duration is None else self.state.time + duration
        s = self.state
        s.energy_reference = self._e0
        s.dt, s.dt_check = self.dt, self._dt_check
        if writer is not None and writer.n_frames == 0:
            writer.write_frame(s, self.energies())
        done = 0
        t_wall0 = _time.perf_counter()
        # progress: the caller's display (a scene's, over many calls), or this run's own
        own = bool(progress) and not isinstance(progress, Progress)
        display = Progress(t_end=s.time + total * self.dt) if own else (progress or None)
        while done < total:
            k = min(chunk, total - done)
            if writer is not None:
                k = min(k, frame_every - self.state.step % frame_every)
            if self._dt_check is not None:
                k = min(k, self._dt_check - self.state.step)
            if callback_every is not None:
                k = min(k, callback_every - done % callback_every)
            ran = self._run_piece(k)
            s = self.state
            if s.step == self._dt_check and self._update_auto_dt() and t_end is not None:
                total = done + ran + max(0, int(round((t_end - s.time) / self.dt)))
            self._book_totals()
            done += ran
            if writer is not None and s.step % frame_every == 0 and writer.last_step != s.step:
                writer.write_frame(s, self.energies())
            stop = False
            if callback is not None and (callback_every is None or done % callback_every == 0):
                stop = _says_stop(callback(self))
            if display is not None:
                display.update(self)
            if stop:
                break
        if writer is not None and final_frame and writer.last_step != self.state.step:
            writer.write_frame(self.state, self.energies())
        if own:
            display.close(self)
        self._seen = self._state_seen()
        self.wall_time += _time.perf_counter() - t_wall0
        self.steps_run += done
        return done

    def _run_piece(self, k: int) -> int:
        """One call of the compiled loop for at most ``k`` steps (it returns early at a step that needs
        Python): a contact refresh is done here, with the fixed cores' check; a blow-up restores the
        state from before the piece and raises :class:`SimulationUnstable`. Moves the state's step
        and time on; returns the number of steps run."""
        backup = self.state.copy()
        acc_backup = self._acc.copy()
        ran = self._advance(k)
        refreshed = self._status[STATUS_CODE] == STATUS_REFRESH
        if refreshed:
            self.contacts.refresh(self.state.pos, self.state.quat)
            inside = None if self.allow_core_crossing or not self._fixed_cores else \
                self._node_inside_a_fixed_core()
            if inside is not None:
                node, b_node, b_core, depth = inside
                self._status[:] = (STATUS_CROSSING, self.state.step + ran, node, QUANTITY_CROSSING)
                self._unstable(backup, acc_backup, f"the cores of {self._describe_pair((b_core, b_node))} "
                               f"cross: node {node} is {depth:.4g} m inside the fixed body's core (it went "
                               f"through; allow_core_crossing=True to go on)")
        elif self._status[STATUS_CODE] != STATUS_OK:
            self._unstable(backup, acc_backup)
        s = self.state
        s.step += ran
        s.time = self._t_origin + s.step * self.dt
        return ran

    def _book_totals(self) -> None:
        """The state's saved time step, next re-estimate step and energy integrals, from the run's."""
        s = self.state
        s.dt, s.dt_check = self.dt, self._dt_check
        s.work_external = float(self._acc[ACC_WORK_EXTERNAL])
        s.dissipated = float(self._acc[ACC_DISSIPATED])
        s.plastic_work = float(self._acc[ACC_PLASTIC_WORK])

    def _run_plan(self, duration, n_steps, chunk, writer, frame_every, callback, callback_every):
        """:meth:`run`'s arguments checked: (number of steps, chunk, frame cadence or None, callback
        interval or None)."""
        if (duration is None) == (n_steps is None):
            raise ValueError("run: give exactly one of duration or n_steps")
        if n_steps is None:
            if not is_number(duration) or not (np.isfinite(duration) and duration >= 0):
                raise ValueError(f"run: duration must be a non-negative finite number of seconds, "
                                 f"got {duration!r}")
            total = int(round(duration / self.dt))
        else:
            total = _whole(n_steps, "n_steps", 0)
        chunk = _whole(chunk, "chunk", 1)
        if callback is not None and not callable(callback):
            raise ValueError(f"run: callback must be callable, got {type(callback).__name__}")
        if callback_every is not None:
            callback_every = _whole(callback_every, "callback_every", 1)
            if callback is None:
                raise ValueError("run: callback_every needs a callback")
        if frame_every is not None:
            frame_every = _whole(frame_every, "frame_every", 1)
        if writer is None:
            return total, chunk, None, callback_every
        every = int(writer.frame_every)
        if frame_every is not None and frame_every != every:
            raise ValueError(f"run: frame_every = {frame_every!r} differs from the writer's frame_every = "
                             f"{every} ({writer.path}); the file records one cadence: give the writer "
                             f"the one you want")
        return total, chunk, every, callback_every
