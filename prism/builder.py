"""Scene builder: assembles PRISM particles, free nodes, bonds, pfacets and loads into a Model + State.

>>> from prism.builder import SceneBuilder
>>> from prism.model import Material
>>> from prism.geometry import build_particle, cube_points
>>> sb = SceneBuilder()
>>> rock = sb.add_material(Material("rock", young=1e12, density=1000.0))
>>> p = sb.add_particle(build_particle(cube_points(1.0), 1000.0, 0.08), rock)
>>> model, state = sb.build()

Set-up code only (Python loops over particles are fine here); the result is structure-of-arrays.
"""
from __future__ import annotations

import numpy as np

from ._checks import is_number
from .bonds import default_bond_stiffness, wire_bond_parameters
from .geometry.particle import PrismParticle
from .geometry.rotation import quat_conj, quat_mul, quat_normalize, quat_to_matrix
from .model import FIX_ROTATION, FIX_TRANSLATION, NO_PARTICLE, RIGID_SLAVE, Material, Model, WireMaterial
from .state import State

__all__ = ["SceneBuilder"]


BOND_STIFFNESS_MODES = ("material", "mass_scaled")


def _vector(value, size: int, what: str) -> np.ndarray:
    """``value`` as a finite float64 vector of ``size`` components, or a ValueError naming ``what``."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be a finite {size}-vector, got {value!r}")
    return v


def _quaternion(value, what: str) -> np.ndarray:
    q = _vector(value, 4, what)
    if not np.linalg.norm(q) > 0:
        raise ValueError(f"{what} must be a non-zero quaternion (w, x, y, z), got {value!r}")
    return quat_normalize(q)


def _placement(particle, position, quaternion, velocity, angular_velocity):
    """(built centroid, target centroid, quaternion, its matrix, velocity, angular velocity)."""
    c0 = particle.node_positions[-1]
    c = c0 if position is None else _vector(position, 3, "particle position")
    q = np.array([1.0, 0, 0, 0]) if quaternion is None else _quaternion(quaternion, "particle quaternion")
    return (c0, c, q, quat_to_matrix(q), _vector(velocity, 3, "particle velocity"),
            _vector(angular_velocity, 3, "particle angular_velocity"))


class SceneBuilder:
    """Collects scene parts; :meth:`build` returns ``(Model, State)``."""

    def __init__(self, gravity=(0.0, 0.0, 0.0), local_damping: float = 0.0):
        g = np.asarray(gravity, dtype=np.float64)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be a finite 3-vector, got {gravity!r}")
        if not (0.0 <= local_damping < 1.0):
            raise ValueError(f"local_damping must lie in [0, 1), got {local_damping!r}")
        self.gravity = g
        self.local_damping = float(local_damping)
        self.materials: list[Material] = []
        self._nodes: list[dict] = []
        self._bonds: list[dict] = []
        self._facets: list[tuple] = []
        self._connections: list[tuple] = []
        self._particles: list[dict] = []
        self._loads: list[dict] = []
        self._names: dict[str, int] = {}

    # ------------------------------------------------------------------ parts
    def add_material(self, material: Material) -> int:
        if not isinstance(material, Material):
            raise ValueError(f"add_material needs a prism Material, got {type(material).__name__}")
        self.materials.append(material)
        return len(self.materials) - 1

    def _check_material(self, material: int) -> Material:
        if isinstance(material, (bool, np.bool_)) or not isinstance(material, (int, np.integer)) \
                or not 0 <= material < len(self.materials):
            raise ValueError(f"unknown material index {material} ({len(self.materials)} defined)")
        return self.materials[material]

    def add_node(self, position, radius: float, material: int, mass: float | None = None,
                 velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), fixed: bool = False,
                 fix_rotation: bool | None = None, inertia=None, quaternion=(1.0, 0.0, 0.0, 0.0),
                 particle: int = NO_PARTICLE, name: str | None = None) -> int:
        """A spherical (or, with a 3-vector ``inertia``, aspherical) node. Returns its index.

        Default mass is a solid sphere of ``radius`` in the material's density. ``fixed`` holds the node
        at its initial ``velocity`` (zero by default: a fixed node; non-zero: imposed velocity);
        ``fix_rotation`` (default: same as ``fixed``) holds its angular velocity.
        """
        mat = self._check_material(material)
        if not is_number(radius) or not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"node radius must be positive, got {radius!r}")
        pos = _vector(position, 3, "node position")
        vel = _vector(velocity, 3, "node velocity")
        omega = _vector(angular_velocity, 3, "node angular_velocity")
        quat = _quaternion(quaternion, "node quaternion")
        if mass is None:
            mass = mat.density * 4.0 / 3.0 * np.pi * radius ** 3
        if not is_number(mass) or not (np.isfinite(mass) and mass >= 0):
            raise ValueError(f"node mass must be non-negative, got {mass!r}")
        if inertia is None:
            moments, aspherical = np.full(3, 0.4 * mass * radius ** 2), 0
        else:
            moments, aspherical = _vector(inertia, 3, "node inertia (three principal moments)"), 1
            if np.any(moments < 0):
                raise ValueError(f"node inertia must be non-negative principal moments, got {inertia!r}")
        if name is not None and not isinstance(name, str):
            raise ValueError(f"node name must be a string, got {name!r}")
        fix = (FIX_TRANSLATION if fixed else 0) | (FIX_ROTATION if (fixed if fix_rotation is None else fix_rotation) else 0)
        self._nodes.append(dict(pos=pos, vel=vel, omega=omega, quat=quat, mass=float(mass), inertia=moments,
                                aspherical=aspherical, radius=float(radius), material=material,
                                particle=particle, fixed=fix, master=-1))
        idx = len(self._nodes) - 1
        if name is not None:
            self._names[name] = idx
        return idx

    def add_bond(self, i: int, j: int, radius: float | None = None, kn=None, ks=None, kr=None, ktw=None,
                 strength=(np.inf, np.inf, np.inf), surface: bool = True, wire: WireMaterial | None = None,
                 yield_force: float | None = None, hardening: float | None = None,
                 rupture_strain: float | None = None) -> int:
        """A bond between nodes i and j, stiffness from node i's material unless given.

        ``surface=True`` also makes it a contact connection (a cylinder other bodies can touch).
        The rest state is the nodes' positions and orientations at :meth:`build` time.

        Axial plasticity (see :mod:`prism.bonds`; default: elastic, no rupture): ``wire`` (a
        :class:`~prism.model.WireMaterial`, e.g. :data:`~prism.model.GABION_WIRE`) sets
        N_y = σ_y·π r², H = A·E·E_t/(E − E_t) with E = kn·L/A of the built bond, and ε_r;
        ``yield_force`` N_y [N] (inf: elastic), ``hardening`` H [N per unit plastic strain, ≥ 0] and
        ``rupture_strain`` ε_r (total axial strain u/L at rupture, inf: none) set or override them.
        """
        n = len(self._nodes)
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"a bond needs two different existing nodes, got ({i}, {j}) of {n}")
        r = self._nodes[i]["radius"] if radius is None else float(radius)
        if wire is not None and not isinstance(wire, WireMaterial):
            raise ValueError(f"wire must be a WireMaterial, got {type(wire).__name__}")
        if yield_force is not None and not (float(yield_force) > 0):
            raise ValueError(f"yield_force must be positive (inf: elastic), got {yield_force!r}")
        if hardening is not None and not (np.isfinite(hardening) and hardening >= 0):
            raise ValueError(f"hardening must be non-negative and finite, got {hardening!r}")
        if rupture_strain is not None and not (float(rupture_strain) > 0):
            raise ValueError(f"rupture_strain must be positive (inf: no rupture), got {rupture_strain!r}")
        self._bonds.append(dict(nodes=(i, j), radius=r, k=(kn, ks, kr, ktw),
                                strength=np.asarray(strength, float), wire=wire,
                                plastic=(yield_force, hardening, rupture_strain)))
        if surface:
            self.add_connection(i, j, r)
        return len(self._bonds) - 1

    def add_connection(self, i: int, j: int, radius: float | None = None) -> int:
        """A contact connection (cylinder of the given radius between nodes i and j), no bond."""
        n = len(self._nodes)
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"a connection needs two different existing nodes, got ({i}, {j}) of {n}")
        r = self._nodes[i]["radius"] if radius is None else float(radius)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"connection radius must be positive, got {radius!r}")
        self._connections.append((min(i, j), max(i, j), r))
        return len(self._connections) - 1

    def add_facet(self, i: int, j: int, k: int, particle: int = NO_PARTICLE) -> int:
        n = len(self._nodes)
        if not all(0 <= v < n for v in (i, j, k)) or len({i, j, k}) < 3:
            raise ValueError(f"a pfacet needs three different existing nodes, got ({i}, {j}, {k})")
        self._facets.append((i, j, k, particle))
        return len(self._facets) - 1

    def add_particle(self, particle: PrismParticle, material: int, position=None, quaternion=None,
                     velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0),
                     bond_stiffness: str = "material", rigid: bool = False) -> int:
        """Add a PRISM particle: its nodes, a bond on every connection, its pfacets.

        ``position`` puts the centroid there (default: where the particle was built); ``quaternion``
        rotates the particle about its centroid. ``velocity`` and ``angular_velocity`` (space frame,
        rad/s) set a rigid-body motion. ``bond_stiffness``: ``"material"`` uses
        :func:`prism.bonds.default_bond_stiffness`; ``"mass_scaled"`` multiplies each bond's
        stiffnesses by μ_b / max μ, where μ_b is the reduced mass of its two nodes, so that every bond's
        frequency √(k/μ) is that of the heaviest one at most — the paper's lever for a larger stable dt.
        ``rigid=True`` makes the particle one rigid body: its centroid node carries the solid's mass
        and principal inertia (integrated with the rotational leapfrog), its vertex nodes, hull edges
        and pfacets keep their shape and follow it, and no bonds are built.
        Returns the particle index.
        """
        self._check_material(material)
        if rigid:
            return self._add_rigid_particle(particle, material, position, quaternion, velocity,
                                            angular_velocity)
        if bond_stiffness not in BOND_STIFFNESS_MODES:
            raise ValueError(f"bond_stiffness must be one of {BOND_STIFFNESS_MODES}, got {bond_stiffness!r}")
        pid = len(self._particles)
        c0, c, q, R, v0, w0 = _placement(particle, position, quaternion, velocity, angular_velocity)
        first = len(self._nodes)
        for k, x in enumerate(particle.node_positions):
            xk = c + R @ (x - c0)
            qk = quat_mul(q, particle.node_quaternion[k])
            aspherical = k == particle.centroid_node
            self.add_node(xk, particle.radius, material, mass=particle.node_mass[k],
                          velocity=v0 + np.cross(w0, xk - c), angular_velocity=w0,
                          inertia=particle.node_inertia[k] if aspherical else None, quaternion=qk,
                          particle=pid)
            if not aspherical:   # keep the particle's exact sphere inertia for vertex nodes
                self._nodes[-1]["inertia"] = particle.node_inertia[k].copy()
        conns = particle.connections + first
        n_edges = len(particle.edges)
        bonds = []
        for b, (i, j) in enumerate(conns):
            bonds.append(self.add_bond(int(i), int(j), particle.radius, surface=b < n_edges))
        if bond_stiffness == "mass_scaled":
            m = np.array([self._nodes[int(i)]["mass"] for i in conns.ravel()]).reshape(-1, 2)
            mu = m[:, 0] * m[:, 1] / (m[:, 0] + m[:, 1])
            for b, s in zip(bonds, mu / mu.max()):
                self._bonds[b]["scale"] = float(s)
        for f in particle.facets:
            self.add_facet(*(int(v) + first for v in f), particle=pid)
        self._particles.append(dict(nodes=np.arange(first, len(self._nodes)),
                                    centroid=first + particle.centroid_node))
        return pid

    def add_fixed_box(self, center, size, material: int, radius: float, quaternion=None) -> list[int]:
        """A fixed closed box of pfacets (ground, walls): 8 fixed nodes, 12 outward pfacets, its hull
        edges (including face diagonals) as contact connections, no bonds. ``size`` = (a, b, c) [m].
        Returns its node indices."""
        from .geometry import box_points
        from .geometry.polyhedron import hull_topology
        from scipy.spatial import ConvexHull
        self._check_material(material)
        sz = _vector(size, 3, "fixed box size")
        if np.any(sz <= 0):
            raise ValueError(f"fixed box size must be three positive lengths, got {size!r}")
        pts = box_points(*sz)
        hull = ConvexHull(pts)
        facets, edges = hull_topology(pts, hull)
        q = np.array([1.0, 0, 0, 0]) if quaternion is None else _quaternion(quaternion, "fixed box quaternion")
        R = quat_to_matrix(q)
        c = _vector(center, 3, "fixed box center")
        first = len(self._nodes)
        for x in pts:
            self.add_node(c + R @ x, radius, material, mass=0.0, fixed=True)
        for i, j in edges:
            self.add_connection(first + int(i), first + int(j), radius)
        for f in facets:
            self.add_facet(*(first + int(v) for v in f))
        return list(range(first, first + 8))

    def _add_rigid_particle(self, particle, material, position, quaternion, velocity, angular_velocity):
        pid = len(self._particles)
        mp = particle.mass_properties
        c0, c, q, R, v0, w0 = _placement(particle, position, quaternion, velocity, angular_velocity)
        first = len(self._nodes)
        nv = particle.n_vertices
        q_master = quat_mul(q, mp.quaternion)
        for k in range(nv):
            xk = c + R @ (particle.node_positions[k] - c0)
            self.add_node(xk, particle.radius, material, mass=0.0, velocity=v0 + np.cross(w0, xk - c),
                          particle=pid)
            d = self._nodes[-1]
            d["inertia"] = np.zeros(3)
            d["fixed"] = RIGID_SLAVE
            d["master"] = first + nv
        self.add_node(c, particle.radius, material, mass=mp.mass, velocity=v0, angular_velocity=w0,
                      inertia=mp.principal_moments, quaternion=q_master, particle=pid)
        for i, j in particle.edges:
            self.add_connection(first + int(i), first + int(j), particle.radius)
        for f in particle.facets:
            self.add_facet(*(int(v) + first for v in f), particle=pid)
        self._particles.append(dict(nodes=np.arange(first, len(self._nodes)), centroid=first + nv))
        return pid

    def add_load(self, node: int, force, t_start: float, t_end: float, frame_node: int = -1) -> int:
        """A force [N] on ``node`` during ``[t_start, t_end)`` s.

        ``frame_node = -1``: the force is fixed in space. Otherwise ``force`` is given in the space
        frame at t = 0 and follows the rotation of ``frame_node`` (e.g. a particle's centroid node).
        The impulse delivered is exactly ``force · (t_end − t_start)`` for any time step.
        """
        if not 0 <= node < len(self._nodes):
            raise ValueError(f"load on unknown node {node}")
        if not -1 <= frame_node < len(self._nodes):
            raise ValueError(f"load frame_node {frame_node} does not exist")
        if not (is_number(t_start) and is_number(t_end) and np.isfinite(t_start) and t_end > t_start):
            raise ValueError(f"load window must have a finite t_start and t_end > t_start, got "
                             f"[{t_start!r}, {t_end!r})")
        f = np.asarray(force, dtype=np.float64)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError("load force must be a finite 3-vector")
        self._loads.append(dict(node=node, force=f, window=(float(t_start), float(t_end)),
                                frame=int(frame_node)))
        return len(self._loads) - 1

    def add_wire_net(self, net, material: int, radius: float | None = None, mass="lumped",
                     fixed_nodes=(), bond_kwargs: dict | None = None,
                     contact_radius: float | None = None, bonds: bool = True) -> np.ndarray:
        """Add a :class:`prism.geometry.wire_mesh.WireNet`: one node per net node, one bond per segment.

        Each segment becomes a bond of the segment's radius (``net.segment_radius``, or ``radius``
        for every segment if given: stiffness, strength, mass) with a contact connection
        (``surface=True``). The contact surface has one radius for the whole net,
        ``contact_radius`` (default: ``net.contact_radius``, the plain wire's), for every
        connection and node sphere: where a node's sphere is thicker than a connection meeting it
        the surface has a step, and a contact crossing it would start at a finite overlap (the
        hexagonal mesh's twisted pairs, √2 r, threw stones' energy around by hundreds of joules).
        ``mass="lumped"``: each segment's mass, density × π r² × L (r its radius, L its length), goes
        half to each of its two nodes, so the nodes' total mass is exactly the wire volume × the
        material density (the node spheres add nothing). A number or an array of one mass per node
        sets the masses instead. ``fixed_nodes``: net node indices (or a boolean mask) to fix.
        ``bond_kwargs`` are passed on to every :meth:`add_bond` call (e.g. stiffness or strength).
        ``bonds=False`` builds the contact surface only, for a net whose nodes are all fixed (its
        bonds would do nothing but cost every step their evaluation); refused with a free node.
        Returns the scene node index of every net node, shape (n,).
        """
        mat = self._check_material(material)
        nodes = np.asarray(net.nodes, dtype=np.float64)
        segs = np.asarray(net.segments, dtype=np.int64)
        n = len(nodes)
        if radius is None:
            r_seg = np.asarray(net.segment_radius, dtype=np.float64)
        else:
            if not (np.isfinite(radius) and radius > 0):
                raise ValueError(f"wire radius must be positive, got {radius!r}")
            r_seg = np.full(len(segs), float(radius))
        used = np.zeros(n, dtype=bool)
        used[segs.ravel()] = True
        if not used.all():
            raise ValueError("every net node needs at least one segment")
        rc = float(r_seg.min()) if contact_radius is None else float(contact_radius)   # net.contact_radius
        if not (np.isfinite(rc) and rc > 0):
            raise ValueError(f"contact_radius must be positive, got {contact_radius!r}")
        r_node = np.full(n, rc)
        if isinstance(mass, str):
            if mass != "lumped":
                raise ValueError(f"mass must be 'lumped', a number or one mass per node, got {mass!r}")
            L = np.linalg.norm(nodes[segs[:, 1]] - nodes[segs[:, 0]], axis=1)
            half = 0.5 * mat.density * np.pi * r_seg ** 2 * L
            m_node = np.zeros(n)
            np.add.at(m_node, segs[:, 0], half)
            np.add.at(m_node, segs[:, 1], half)
        else:
            m_node = np.broadcast_to(np.asarray(mass, dtype=np.float64), (n,))
        fixed = np.zeros(n, dtype=bool)
        fx = np.asarray(fixed_nodes)
        if fx.dtype == bool:
            if fx.shape != (n,):
                raise ValueError(f"a fixed_nodes mask needs one entry per net node ({n})")
            fixed = fx.copy()
        elif fx.size:
            fx = fx.astype(np.int64).ravel()
            if fx.min() < 0 or fx.max() >= n:
                raise ValueError(f"fixed_nodes index out of range (net has {n} nodes)")
            fixed[fx] = True
        if not bonds and not fixed.all():
            raise ValueError("add_wire_net(bonds=False) needs every net node fixed: a free node "
                             "without bonds would come loose")
        index = np.array([self.add_node(nodes[k], r_node[k], material, mass=float(m_node[k]),
                                        fixed=bool(fixed[k])) for k in range(n)], dtype=np.int64)
        kw = dict(bond_kwargs or {})
        for (i, j), r in zip(segs, r_seg):
            if bonds:
                self.add_bond(int(index[i]), int(index[j]), radius=float(r), surface=False, **kw)
            self.add_connection(int(index[i]), int(index[j]), rc)
        return index

    # ------------------------------------------------------------------ build
    def build(self) -> tuple[Model, State]:
        """The scene's ``(Model, State)``: the parts added so far as structure-of-arrays, the bonds'
        rest lengths, stiffnesses, plasticity and attachment frames at the current positions."""
        if not self._nodes:
            raise ValueError("the scene has no nodes")
        N = self._nodes
        pos = np.array([d["pos"] for d in N])
        quat = np.array([d["quat"] for d in N])
        inertia = np.array([d["inertia"] for d in N])
        mass = np.array([d["mass"] for d in N])
        bonds = self._bond_arrays(pos, quat)
        nf = len(self._facets)
        facets = np.array([f[:3] for f in self._facets], dtype=np.int64).reshape(nf, 3)
        offsets = np.zeros(len(self._particles) + 1, dtype=np.int64)
        for p, d in enumerate(self._particles):
            offsets[p + 1] = offsets[p] + len(d["nodes"])
        master = np.array([d["master"] for d in N], dtype=np.int64)
        offset, qrel = _rigid_frames(pos, quat, master)
        model = Model(
            node_mass=mass, node_inertia=inertia,
            node_aspherical=np.array([d["aspherical"] for d in N], dtype=np.uint8),
            node_radius=np.array([d["radius"] for d in N]),
            node_material=np.array([d["material"] for d in N], dtype=np.int64),
            node_particle=np.array([d["particle"] for d in N], dtype=np.int64),
            node_fixed=np.array([d["fixed"] for d in N], dtype=np.uint8),
            node_master=master, node_body_offset=offset, node_body_qrel=qrel,
            **bonds,
            connection_nodes=np.array([c[:2] for c in self._connections], dtype=np.int64).reshape(-1, 2),
            connection_radius=np.array([c[2] for c in self._connections], dtype=np.float64),
            facet_nodes=facets, facet_particle=np.array([f[3] for f in self._facets], dtype=np.int64),
            particle_nodes=offsets,
            particle_node_index=(np.concatenate([d["nodes"] for d in self._particles]).astype(np.int64)
                                 if self._particles else np.zeros(0, dtype=np.int64)),
            particle_centroid_node=np.array([d["centroid"] for d in self._particles], dtype=np.int64),
            **self._load_arrays(quat),
            gravity=self.gravity.copy(), local_damping=self.local_damping,
            materials=tuple(self.materials), node_names=dict(self._names),
        )
        model.validate()
        # angular momentum of each node from its angular velocity: L = R I Rᵀ ω
        R = quat_to_matrix(quat)
        omega = np.array([d["omega"] for d in N])
        wb = np.einsum("nji,nj->ni", R, omega)
        angmom = np.einsum("nij,nj->ni", R, inertia * wb)
        state = State(pos=pos, vel=np.array([d["vel"] for d in N]), quat=np.ascontiguousarray(quat),
                      angmom=np.ascontiguousarray(angmom), bond_broken=np.zeros(len(self._bonds), dtype=np.uint8))
        return model, state

    def _bond_arrays(self, pos, quat) -> dict:
        """The Model's bond fields (``bond_*``) of the bonds added, from the nodes' positions ``pos``
        and orientations ``quat`` at build time: nodes, rest length, stiffness, strength,
        plasticity, the attachment points in each node's frame and the rest relative rotation."""
        nb = len(self._bonds)
        bond_nodes = np.array([b["nodes"] for b in self._bonds], dtype=np.int64).reshape(nb, 2)
        radius = np.array([b["radius"] for b in self._bonds], dtype=np.float64)
        L0 = np.linalg.norm(pos[bond_nodes[:, 1]] - pos[bond_nodes[:, 0]], axis=1) if nb else np.zeros(0)
        if np.any(L0 <= 0):
            bad = int(np.flatnonzero(L0 <= 0)[0])
            raise ValueError(f"bond {bad} joins two nodes at the same position")
        k, plastic = self._bond_laws(L0)
        mid = 0.5 * (pos[bond_nodes[:, 0]] + pos[bond_nodes[:, 1]]) if nb else np.zeros((0, 3))
        Ri = quat_to_matrix(quat[bond_nodes[:, 0]]) if nb else np.zeros((0, 3, 3))
        Rj = quat_to_matrix(quat[bond_nodes[:, 1]]) if nb else np.zeros((0, 3, 3))
        attach = np.zeros((nb, 2, 3))
        if nb:
            attach[:, 0] = np.einsum("bji,bj->bi", Ri, mid - pos[bond_nodes[:, 0]])
            attach[:, 1] = np.einsum("bji,bj->bi", Rj, mid - pos[bond_nodes[:, 1]])
        rot0 = quat_mul(quat_conj(quat[bond_nodes[:, 0]]), quat[bond_nodes[:, 1]]) if nb else np.zeros((0, 4))
        return dict(
            bond_nodes=bond_nodes, bond_kn=np.ascontiguousarray(k[:, 0]),
            bond_ks=np.ascontiguousarray(k[:, 1]), bond_kr=np.ascontiguousarray(k[:, 2]),
            bond_ktw=np.ascontiguousarray(k[:, 3]), bond_length0=L0, bond_radius=radius,
            bond_attach=attach, bond_rot0=np.ascontiguousarray(rot0),
            bond_strength=np.array([b["strength"] for b in self._bonds], dtype=np.float64).reshape(nb, 3),
            bond_yield_force=np.ascontiguousarray(plastic[:, 0]),
            bond_hardening=np.ascontiguousarray(plastic[:, 1]),
            bond_rupture_strain=np.ascontiguousarray(plastic[:, 2]))

    def _bond_laws(self, L0):
        """(stiffness (nb, 4): kn, ks, kr, ktw; plasticity (nb, 3): yield force, hardening, rupture
        strain) of the bonds added, with rest lengths ``L0``: the given values, else the defaults of
        the first node's material (and of a bond's wire material)."""
        N = self._nodes
        nb = len(self._bonds)
        k = np.zeros((nb, 4))
        for b, d in enumerate(self._bonds):
            mat = self.materials[N[d["nodes"][0]]["material"]]
            defaults = default_bond_stiffness(mat.young, mat.poisson, d["radius"], L0[b])
            k[b] = [float(dflt if given is None else given) for given, dflt in zip(d["k"], defaults)]
            k[b] *= d.get("scale", 1.0)
        plastic = np.empty((nb, 3))
        plastic[:] = (np.inf, 0.0, np.inf)          # elastic, no hardening, no rupture
        for b, d in enumerate(self._bonds):
            if d["wire"] is not None:
                plastic[b] = wire_bond_parameters(d["wire"], d["radius"], k[b, 0], L0[b])
            for c, given in enumerate(d["plastic"]):
                if given is not None:
                    plastic[b, c] = float(given)
        return k, plastic

    def _load_arrays(self, quat) -> dict:
        """The Model's load fields (``load_*``) of the loads added; a following load's force is
        stored in its frame node's body frame (``quat``: the nodes' orientations)."""
        nl = len(self._loads)
        load_force = np.array([d["force"] for d in self._loads], dtype=np.float64).reshape(nl, 3)
        for l, d in enumerate(self._loads):   # following loads are stored in their node's body frame
            if d["frame"] >= 0:
                load_force[l] = quat_to_matrix(quat[d["frame"]]).T @ load_force[l]
        return dict(
            load_node=np.array([d["node"] for d in self._loads], dtype=np.int64),
            load_force=load_force,
            load_window=np.array([d["window"] for d in self._loads], dtype=np.float64).reshape(nl, 2),
            load_frame_node=np.array([d["frame"] for d in self._loads], dtype=np.int64))


def _rigid_frames(pos, quat, master):
    """(offset, qrel): each rigid particle's surface node's position and orientation in its master's
    body frame (zeros and the identity for the other nodes), from the nodes' positions ``pos``,
    orientations ``quat`` and masters ``master`` (-1: none)."""
    offset = np.zeros((len(master), 3))
    qrel = np.zeros((len(master), 4))
    qrel[:, 0] = 1.0
    slaves = np.flatnonzero(master >= 0)
    if len(slaves):
        Rm = quat_to_matrix(quat[master[slaves]])
        offset[slaves] = np.einsum("sji,sj->si", Rm, pos[slaves] - pos[master[slaves]])
        qrel[slaves] = quat_mul(quat_conj(quat[master[slaves]]), quat[slaves])
    return offset, qrel
