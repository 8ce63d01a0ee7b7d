"""Contacts: broadphase vs brute force, one contact per touching point, continuity, conservation."""
import itertools

import numpy as np
import pytest

from prism.contact.narrowphase import EE, PAIR_NAMES
from prism.contact.topology import build_contact_topology
from prism.contact.slots import (CAND_BODY_A, CAND_BODY_B, CAND_FEATURE_A, CAND_FEATURE_B, CAND_KIND, GEO_CLIP_A,
                                 GEO_CLIP_B, GEO_TURN, GEO_WEIGHT)
from prism.geometry import build_particle, cube_points, random_rock_points
from prism.geometry.rotation import quat_from_axis_angle, quat_from_matrix, quat_mul, quat_rotate
from prism.model import FIX_ROTATION, FIX_TRANSLATION, Material
from prism.builder import SceneBuilder
from prism.scenes.collision import run_collision
from prism.simulation import Simulation

ROCK = Material("rock", young=1e9, poisson=0.3, density=2500.0)


def touching(sim):
    c = sim.contacts
    return [(PAIR_NAMES[c.cand[k, 0]], int(c.cand[k, 1]), int(c.cand[k, 2])) for k in c.touching()]


# ----------------------------------------------------------------------------- broadphase
def random_rock_scene(n=24, seed=0, friction=0.0, spacing=0.4, speed=4.0):
    """n random rocks (sieve 0.2 m) on a grid, thrown towards the grid's centre."""
    rng = np.random.default_rng(seed)
    sb = SceneBuilder()
    mat = sb.add_material(Material("rock", young=1e9, density=2500.0, friction_angle=friction))
    side = int(np.ceil(n ** (1 / 3)))
    centre = 0.5 * (side - 1) * spacing
    for k in range(n):
        i, j, l = k % side, (k // side) % side, k // side ** 2
        pts = random_rock_points(int(rng.integers(1 << 30)), n_points=12, sieve=0.2)
        part = build_particle(pts, 2500.0, 0.02, vertex_mass_fraction=0.1)
        x = np.array([i, j, l]) * spacing + rng.normal(scale=0.005, size=3)
        sb.add_particle(part, mat, position=x, velocity=speed * (centre - x) + rng.normal(scale=0.2, size=3),
                        angular_velocity=rng.normal(scale=3, size=3))
    return sb.build()


def test_feature_candidates_match_brute_force():
    model, state = random_rock_scene(n=20, seed=3, spacing=0.22)
    # the rocks, 0.22 m apart at a 0.2 m sieve, start interpenetrating: a test of the candidate search
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
    c, t = sim.contacts, sim.contacts.topology
    hm = c.half_margin
    pruned = {tuple(row) for row in c.cand[:c.n_cand, :3]}
    c.region_prune = False                   # the broadphase alone (region slack: its own test)
    c.refresh(state.pos)
    got = {tuple(row) for row in c.cand[:c.n_cand, :3]}
    assert pruned < got
    # brute force: every feature pair of different bodies whose enlarged boxes overlap
    x, r = state.pos, model.node_radius

    def box(kind, f):
        if kind == "v":
            p = x[[t.vert_node[f]]]
            rad = r[t.vert_node[f]]
        elif kind == "e":
            p = x[t.edge_nodes[f]]
            rad = t.edge_radius[f]
        else:
            p = x[t.face_nodes[f]]
            rad = r[t.face_nodes[f, 0]]
        return p.min(axis=0) - rad - hm, p.max(axis=0) + rad + hm

    feats = {"v": [v for v in range(t.n_vertices)],
             "e": [e for e in range(t.n_edges) if not t.edge_flat[e]], "f": list(range(t.n_faces))}
    body = {"v": lambda f: t.node_body[t.vert_node[f]], "e": lambda f: t.node_body[t.edge_nodes[f, 0]],
            "f": lambda f: t.node_body[t.face_nodes[f, 0]]}
    boxes = {k: [box(k, f) for f in v] for k, v in feats.items()}
    expect = set()
    for kind, (ka, kb) in enumerate([("v", "v"), ("v", "e"), ("e", "v"), ("v", "f"), ("f", "v"), ("e", "e")]):
        for ia, fa in enumerate(feats[ka]):
            lo_a, hi_a = boxes[ka][ia]
            for ib, fb in enumerate(feats[kb]):
                A, B = body[ka](fa), body[kb](fb)
                if A >= B:
                    continue
                lo_b, hi_b = boxes[kb][ib]
                if np.all(lo_a <= hi_b) and np.all(lo_b <= hi_a):
                    expect.add((kind, fa, fb))
    assert len(expect) > 50
    # the candidates are box-overlapping pairs ...
    assert got <= expect
    # ... and include every one whose exact gap (independent closest-point kernels) is below the margin
    from prism.contact.distance import closest_point_segment, closest_point_triangle, closest_segment_segment

    def gap(kind, fa, fb):
        ka, kb = [("v", "v"), ("v", "e"), ("e", "v"), ("v", "f"), ("f", "v"), ("e", "e")][kind]
        if kind in (2, 4):                       # swap so that the vertex comes first
            return gap(kind - 1, fb, fa)
        p = x[t.vert_node[fa]] if ka == "v" else None
        ra = r[t.vert_node[fa]] if ka == "v" else t.edge_radius[fa]
        if kb == "v":
            q = x[t.vert_node[fb]]
            return np.linalg.norm(q - p) - ra - r[t.vert_node[fb]]
        if kb == "e" and ka == "v":
            d2 = closest_point_segment(p, x[t.edge_nodes[fb, 0]], x[t.edge_nodes[fb, 1]])[-1]
            return np.sqrt(d2) - ra - t.edge_radius[fb]
        if kb == "f":
            tri = x[t.face_nodes[fb]]
            d2 = closest_point_triangle(p, tri[0], tri[1], tri[2])[6]
            return np.sqrt(d2) - ra - r[t.face_nodes[fb, 0]]
        d2 = closest_segment_segment(x[t.edge_nodes[fa, 0]], x[t.edge_nodes[fa, 1]],
                                     x[t.edge_nodes[fb, 0]], x[t.edge_nodes[fb, 1]])[-1]
        return np.sqrt(d2) - ra - t.edge_radius[fb]

    near = {p for p in expect if gap(*p) < c.margin}
    assert len(near) > 20
    assert near <= got


def rocks_on_a_net(height, rigid_every=1):
    """Six random rocks (sieve 0.12 m) over a welded mesh (0.6 m, 0.05 m pitch, border fixed),
    their lowest points ``height`` above the wires (negative: pressed into them), every
    ``rigid_every``-th rigid."""
    from prism.geometry import welded_square_panel

    sb = SceneBuilder(gravity=(0, 0, -9.81))
    rock = sb.add_material(Material("rock", young=1e9, density=2500.0))
    steel = sb.add_material(Material("steel", young=2e11, density=7900.0))
    net = welded_square_panel(0.6, 0.6, 0.05)
    xy = net.nodes[:, :2]
    border = np.flatnonzero((np.abs(xy) < 1e-9).any(axis=1) | (np.abs(xy - 0.6) < 1e-9).any(axis=1))
    sb.add_wire_net(net, steel, fixed_nodes=border)
    rng = np.random.default_rng(4)
    for k in range(6):
        pts = random_rock_points(int(rng.integers(1 << 30)), n_points=14, sieve=0.12)
        z = 0.01 + net.segment_radius.max() + height - pts[:, 2].min()
        sb.add_particle(build_particle(pts, 2500.0, 0.01, vertex_mass_fraction=0.1), rock,
                        position=(0.12 + 0.18 * (k % 3), 0.18 + 0.24 * (k // 3), z), rigid=(k % rigid_every == 0))
    return sb.build()


def test_grid_search_of_a_wire_net_gives_the_candidates_of_a_full_scan():
    """Rocks dropped onto a sagging welded mesh (one body of several hundred features, searched
    through its grid of feature boxes): the candidate list equals, row for row and in order, the
    one found by scanning every feature of the net, and the grid is really used."""
    from prism.contact.broadphase import SearchWork, feature_candidates, search_arrays

    model, state = rocks_on_a_net(height=2e-3)
    sim = Simulation(model, state, dt="auto")
    sim.run(duration=0.04)
    c, t = sim.contacts, sim.contacts.topology
    assert len(c.grid_bodies) == 1 and c.refreshes > 2
    c.region_prune = False                   # the broadphase's own candidates
    c.refresh(sim.state.pos)
    grids = c._feature_grids()

    def candidates(body_grid):
        cand, gap0 = np.zeros_like(c.cand), np.zeros(len(c.cand))
        search = search_arrays(t, c.node_radius, c.vbox, c.ebox, c.fbox, c.bbox, body_grid, grids)
        n = feature_candidates(c.pairs, c.n_pairs, search, sim.state.pos, c.margin,
                               SearchWork(c.scratch, c.stamp, c.query, c.ubox), cand, gap0)
        return cand[:n], gap0[:n]

    with_grid, gap_grid = candidates(c.body_grid)
    scanned, gap_scan = candidates(np.full_like(c.body_grid, -1))
    assert ((scanned[:, 3:] == c.grid_bodies[0]).any(axis=1)).sum() > 20     # rock–net candidates
    np.testing.assert_array_equal(with_grid, scanned)
    np.testing.assert_array_equal(gap_grid, gap_scan)
    np.testing.assert_array_equal(with_grid, c.cand[:c.n_cand])


# ----------------------------------------------------------------------------- one contact per touching point
def test_refresh_carries_history_of_every_surviving_candidate():
    """After a refresh at moved positions, every candidate that existed before keeps its shear force,
    contact point and active flag (checked against a dictionary keyed by feature pair), new ones
    start empty, and inside each body-pair block the rows are in increasing feature-pair order
    (the invariant the linear merge relies on)."""
    model, state = random_rock_scene(n=24, seed=5, friction=0.5, spacing=0.22, speed=3.0)
    # the rocks, 0.22 m apart at a 0.2 m sieve, start interpenetrating (cores crossed, which
    # makes energy: no energy guards): a test of the refresh's bookkeeping
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True, allow_core_crossing=True,
                     check_every=0)
    sim.run(n_steps=300, chunk=300)      # while the rocks are still together (245 candidates)
    c = sim.contacts
    n0 = c.n_cand
    rng = np.random.default_rng(1)
    # give every candidate a distinct history so that a wrong match shows
    c.shear[:n0] = rng.normal(size=(n0, 3))
    c.point[:n0] = rng.normal(size=(n0, 3))
    c.active[:n0] = rng.integers(0, 2, n0)
    before = {tuple(c.cand[k, :3]): (c.shear[k].copy(), c.point[k].copy(), c.active[k]) for k in range(n0)}
    pos = sim.state.pos + rng.normal(scale=0.3 * c.margin, size=sim.state.pos.shape)
    c.refresh(pos)
    kept = 0
    for k in range(c.n_cand):
        key = tuple(c.cand[k, :3])
        if key in before:
            kept += 1
            np.testing.assert_array_equal(c.shear[k], before[key][0])
            np.testing.assert_array_equal(c.point[k], before[key][1])
            assert c.active[k] == before[key][2]
        else:
            assert not c.shear[k].any() and not c.active[k]
    assert kept > 100 and kept < max(n0, c.n_cand)       # some survive, the list did change
    nf = c.n_features
    cand = c.cand[:c.n_cand]
    same_block = (cand[1:, 3] == cand[:-1, 3]) & (cand[1:, 4] == cand[:-1, 4])
    key = (cand[:, 0] * nf + cand[:, 1]) * nf + cand[:, 2]
    assert np.all(np.diff(key)[same_block] > 0)


def sphere_and_box(sphere_pos, friction=0.0):
    sb = SceneBuilder()
    m = sb.add_material(Material("s", young=1e9, density=2000.0, friction_angle=friction))
    sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, 0.05)
    s = sb.add_node(sphere_pos, 0.05, m)
    model, state = sb.build()
    # the sphere is placed into the box at the overlap the test studies
    return Simulation(model, state, dt="auto", accept_initial_overlap=True), s


def test_sphere_on_face_edge_vertex_and_diagonal_is_one_contact():
    delta = 1e-4
    d = 0.1 - delta                       # core distance at penetration delta
    cases = {
        "face": (0.2, 0.1, 0.5 + d),
        "face diagonal": (0.1, 0.1, 0.5 + d),            # exactly on the top face's diagonal
        "edge": (0.2, 0.5 + d / np.sqrt(2), 0.5 + d / np.sqrt(2)),
        "vertex": tuple(0.5 + d / np.sqrt(3) * np.ones(3)),
        "shared node of a flat region": (0.5, 0.5, 0.5 + d),   # above a corner: vertex wins
    }
    for name, p in cases.items():
        sim, s = sphere_and_box(p)
        t = touching(sim)
        assert len(t) == 1, (name, t)
        assert np.linalg.norm(sim.force[s]) == pytest.approx(sim.contacts.kn[sim.contacts.touching()[0]] * delta,
                                                              rel=1e-6), name


def test_normal_force_constant_across_edge_and_vertex():
    """Sweep a sphere around the rounded edge and over the rounded corner at constant penetration."""
    delta = 1e-4
    R = 0.1 - delta
    forces = []
    # from the top face, around the edge y = z = 0.5, down the side face
    for th in np.linspace(-0.3, np.pi / 2 + 0.3, 241):
        ang = np.clip(th, 0, np.pi / 2)
        base = np.array([0.1, 0.5, 0.5])
        off = np.array([0.0, np.sin(ang), np.cos(ang)]) * R
        shift = np.array([0, 0, 0.0])
        if th < 0:
            shift = np.array([0, th * 0.2, 0])          # on the top face before the edge
        elif th > np.pi / 2:
            shift = np.array([0, 0, -(th - np.pi / 2) * 0.2])  # on the side face after it
        sim, s = sphere_and_box(base + off + shift)
        assert len(touching(sim)) == 1
        forces.append(np.linalg.norm(sim.force[s]))
    # over the corner: directions in the corner's normal cone
    for a, b in itertools.product(np.linspace(0.05, 1.5, 12), np.linspace(0.05, 1.5, 12)):
        n = np.array([np.cos(a) * np.sin(b), np.sin(a) * np.sin(b), np.cos(b)])
        if np.all(n > 0):
            sim, s = sphere_and_box(0.5 + R * n)
            assert len(touching(sim)) == 1
            forces.append(np.linalg.norm(sim.force[s]))
    forces = np.array(forces)
    assert np.ptp(forces) <= 1e-9 * forces.mean()


def test_rock_vertex_sliding_over_edge_keeps_force_constant():
    # a small tetrahedron rock whose lowest vertex is carried around the box's rounded edge
    tet = np.array([[0, 0, 0], [0.1, 0, 0.15], [-0.05, 0.09, 0.15], [-0.05, -0.09, 0.15]])
    forces = []
    for th in np.linspace(0.0, np.pi / 2, 91):
        sb = SceneBuilder()
        m = sb.add_material(ROCK)
        sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, 0.02)
        part = build_particle(tet, 2500.0, 0.02, vertex_mass_fraction=0.1)
        lowest = int(np.argmin(part.node_positions[:-1, 2]))
        R = 0.04 - 1e-5
        target = np.array([0.0, 0.5, 0.5]) + R * np.array([0, np.sin(th), np.cos(th)])
        q = quat_from_axis_angle([1, 0, 0], -th)     # the rock's axis along the normal n(th)
        sb.add_particle(part, m, quaternion=q, position=target)
        model, state = sb.build()
        shift = target - state.pos[8 + lowest]
        state.pos[8:] += shift
        # the rock is placed into the box at the penetration the test holds
        sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
        assert len(touching(sim)) == 1
        forces.append(np.linalg.norm(sim.force[8:].sum(axis=0)))
    forces = np.array(forces)
    assert np.ptp(forces) <= 1e-9 * forces.mean()


def test_rock_edge_crossing_an_edge_up_to_and_over_its_vertex_keeps_force_constant():
    """A cube's edge crossing the box's top edge at right angles, carried along it to the box's
    corner and around the corner's sphere at constant penetration: one contact (edge–edge, then
    vertex–edge), force constant to 1e-9. The vertex–edge pair tests the vertex's region too: without
    it the corner's vertex–edge contact added up to 97 % to the edge–edge force near the corner."""
    r, delta = 0.02, 1e-4
    s2 = np.sqrt(2.0)
    c0, bis = np.array([0, 1, -1]) / s2, np.array([0, 1, 1]) / s2
    # rotation taking the cube's edge y = z = -0.5 (along x, outward bisector -bis) to direction c0
    frame = lambda a, b: np.column_stack([a, b, np.cross(a, b)])
    R = frame(c0, -bis) @ frame(np.array([1.0, 0, 0]), -bis).T
    corner = np.array([0.5, 0.5, 0.5])
    targets = [corner - [x, 0, 0] + (2 * r - delta) * bis for x in np.linspace(0.05, 0.0, 26)]
    targets += [corner + (2 * r - delta) * (np.cos(p) * bis + np.sin(p) * np.array([1.0, 0, 0]))
                for p in np.linspace(0.0, 0.6, 13)[1:]]
    forces, kinds = [], []
    for target in targets:
        sb = SceneBuilder()
        m = sb.add_material(ROCK)
        sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, r)
        sb.add_particle(build_particle(cube_points(1.0), 2500.0, r), m,
                        position=target - R @ np.array([0, -0.5, -0.5]), quaternion=quat_from_matrix(R))
        model, state = sb.build()
        # the cube's edge is placed into the box's edge at the penetration the test holds
        sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
        t = touching(sim)
        assert len(t) == 1, (target, t)
        kinds.append(t[0][0])
        forces.append(np.linalg.norm(sim.force[8:].sum(axis=0)))
    assert kinds[0] == "edge-edge" and kinds[-1] == "vertex-edge"
    forces = np.array(forces)
    assert np.ptp(forces) <= 1e-9 * forces.mean()


def test_friction_history_carried_across_a_flat_diagonal():
    """A sphere dragged at constant depth across the top face's diagonal: one contact throughout,
    the shear force grows smoothly to the Coulomb limit and stays there (no reset at the diagonal)."""
    sb = SceneBuilder()
    m = sb.add_material(Material("s", young=1e9, density=2000.0, friction_angle=np.radians(30)))
    sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, 0.05)
    s = sb.add_node((-0.2, 0.1, 0.5 + 0.1 - 1e-4), 0.05, m, fixed=True, velocity=(0.5, 0, 0))
    model, state = sb.build()
    sim = Simulation(model, state, dt=1e-4, accept_initial_overlap=True)       # both bodies kinematic: dt only sets the resolution
    faces, ft = set(), []
    for _ in range(2600):                          # every step: a reset would show as a dip
        sim.run(n_steps=1)
        t = touching(sim)
        assert len(t) == 1
        faces.add(t[0][1])
        ft.append(abs(sim.force[s, 0]))
    ft = np.array(ft)
    fn = abs(sim.force[s, 2])
    assert len(faces) == 2                        # it crossed from one triangle to the other
    assert ft[-1] == pytest.approx(np.tan(np.radians(30)) * fn, rel=1e-9)
    assert np.all(np.diff(ft) >= -1e-9 * ft.max())  # never drops: history carried over


def test_connection_crossing_a_chain_at_its_shared_node_is_one_contact():
    sb = SceneBuilder()
    m = sb.add_material(Material("steel", young=2e11, density=7900.0))
    r = 0.005
    chain = [sb.add_node((x, 0, 0), r, m, fixed=True) for x in (-0.1, 0.0, 0.1)]
    sb.add_connection(chain[0], chain[1])
    sb.add_connection(chain[1], chain[2])
    delta = 1e-5
    a = sb.add_node((0, -0.1, 2 * r - delta), r, m)
    b = sb.add_node((0, 0.1, 2 * r - delta), r, m)
    sb.add_bond(a, b)
    model, state = sb.build()
    # the connection is placed into the chain at the overlap the test studies
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
    assert len(touching(sim)) == 1
    kn = sim.contacts.kn[sim.contacts.touching()[0]]
    np.testing.assert_allclose(sim.force[[a, b]].sum(axis=0), [0, 0, kn * delta], rtol=1e-9, atol=1e-9)


def test_connection_rotating_about_one_node_finds_the_sphere():
    """Yade checks an element's motion at its first node only and misses this contact."""
    sb = SceneBuilder()
    m = sb.add_material(Material("steel", young=2e11, density=7900.0))
    r = 0.01
    pivot = sb.add_node((0, 0, 0), r, m, fixed=True)
    tip = sb.add_node((1.0, 0, 0), r, m, fixed=True, velocity=(0, 2.0, 0))   # sweeps about the pivot
    sb.add_connection(pivot, tip)
    ball = sb.add_node((0.95, 0.4, 0), 0.02, m, mass=1.0)
    model, state = sb.build()
    sim = Simulation(model, state, dt=2e-6, force_dt=True)
    found = False
    for _ in range(2000):
        sim.run(n_steps=50)
        x0, x1, p = sim.state.pos[pivot], sim.state.pos[tip], sim.state.pos[ball]
        t = np.clip((p - x0) @ (x1 - x0) / ((x1 - x0) @ (x1 - x0)), 0, 1)
        overlap = r + 0.02 - np.linalg.norm(p - (x0 + t * (x1 - x0)))
        if overlap > 1e-6:
            assert sim.bond_energy[5] >= 1
            found = True
            break
    assert found and sim.contacts.refreshes > 1


# ----------------------------------------------------------------------------- conservation
@pytest.mark.parametrize("friction", [0.0, np.radians(30)])
def test_random_rocks_conserve_momentum(friction):
    model, state = random_rock_scene(n=24, seed=1, friction=friction)
    sim = Simulation(model, state, dt="auto")
    P0, L0 = sim.linear_momentum(), sim.angular_momentum()
    touches = 0
    for _ in range(50):
        sim.run(n_steps=200)
        touches += int(sim.bond_energy[5])
    assert sim.contacts.refreshes > 1 and touches >= 10
    scale_p = (model.node_mass[:, None] * np.abs(state.vel)).sum()
    assert np.abs(sim.linear_momentum() - P0).max() <= 1e-10 * scale_p
    scale_l = np.abs(np.cross(state.pos, model.node_mass[:, None] * state.vel)).sum() + np.abs(state.angmom).sum()
    assert np.abs(sim.angular_momentum() - L0).max() <= 1e-10 * scale_l
    if friction:
        assert sim.energies()["dissipated"] > 0


def test_callback_every_samples_at_a_fixed_interval_across_refreshes():
    """``callback_every=N`` calls the callback after steps N, 2N, … of the run and at no other step
    (not at the run's end, 2000, which is none of them), although contact refreshes and dt="auto"
    re-estimates end the compiled loop's pieces in between; the trajectory is the one of the run
    split into n_steps=N calls, to the bit. A callback returning True stops the run after that step."""
    N, total = 70, 2000
    split = Simulation(*random_rock_scene(n=24, seed=1), dt="auto")
    for _ in range(total // N):
        split.run(n_steps=N)
    split.run(n_steps=total % N)
    pieces = Simulation(*random_rock_scene(n=24, seed=1), dt="auto")
    ends = []
    pieces.run(n_steps=total, callback=lambda sim: ends.append(sim.state.step))       # after every piece
    sampled = Simulation(*random_rock_scene(n=24, seed=1), dt="auto")
    seen = []
    assert sampled.run(n_steps=total, callback=lambda sim: seen.append(sim.state.step), callback_every=N) == total
    assert seen == list(range(N, total + 1, N))
    assert sampled.contacts.refreshes > 3 and any(k % N for k in ends)       # pieces end between samples
    for sim in (pieces, sampled):
        for name in ("pos", "vel", "quat", "angmom", "bond_broken"):
            assert np.array_equal(getattr(sim.state, name), getattr(split.state, name)), name
        assert sim.dt == split.dt and sim.energies() == split.energies()
        assert sim.contacts.refreshes == split.contacts.refreshes
    stopped = Simulation(*random_rock_scene(n=24, seed=1), dt="auto")
    calls = []

    def third_sample_stops(sim):
        calls.append(sim.state.step)
        return len(calls) == 3
    assert stopped.run(n_steps=total, callback=third_sample_stops, callback_every=N) == 3 * N
    assert stopped.state.step == 3 * N and calls == [N, 2 * N, 3 * N]


def test_friction_slip_work_closes_the_energy_balance():
    """24 colliding rocks with friction 30°, no damping, gravity or loads: the energy the bodies lose
    is the slip work counted as dissipated, to 1e-3 of it over 1e4 steps (measured 8.6e-5; the usual
    slip work (F_trial − F)·F/ks, exact only for a steady Coulomb cap, left 2.1 % unaccounted)."""
    model, state = random_rock_scene(n=24, seed=1, friction=np.radians(30))
    sim = Simulation(model, state, dt="auto")
    sim.run(n_steps=10_000)
    e = sim.energies()
    assert e["dissipated"] > 1.0
    assert abs(e["balance"]) < 1e-3 * e["dissipated"]


def test_cube_resting_on_ground_does_not_drift_or_jitter():
    """A deformable cube dropped 2 mm onto a pfacet ground box, friction 30°, restitution 0.3 and
    Cundall local damping 0.2 (the bonds themselves are undamped): after 1 s it rests in place."""
    sb = SceneBuilder(gravity=(0, 0, -9.81), local_damping=0.2)
    m = sb.add_material(Material("rock", young=1e8, density=2500.0, friction_angle=np.radians(30),
                                 restitution=0.3))
    sb.add_fixed_box((0, 0, -0.05), (2.0, 2.0, 0.1), m, 0.01)
    part = build_particle(cube_points(0.2), 2500.0, 0.01, vertex_mass_fraction=0.1)
    sb.add_particle(part, m, position=(0.1, -0.05, 0.1 + 0.02 + 0.002))
    model, state = sb.build()
    sim = Simulation(model, state, dt="auto")
    nodes = model.particle_node_indices(0)
    ke = []
    for _ in range(100):
        sim.run(duration=0.01)
        e = sim.energies()
        ke.append(e["kinetic_translational"] + e["kinetic_rotational"])
    com = sim.centre_of_mass(nodes)
    assert abs(com[0] - 0.1) < 1e-5 and abs(com[1] + 0.05) < 1e-5
    assert np.abs(sim.state.vel[nodes]).max() < 1e-3
    assert max(ke[-20:]) <= max(ke[60:80]) + 1e-12          # no jitter growth
    assert max(ke[-20:]) < 1e-6 * (2500 * 0.008 * 9.81 * 0.2)
    assert abs(sim.energies()["balance"]) < 1e-2 * sim.energies()["dissipated"]


# ----------------------------------------------------------------------------- collision scene
@pytest.mark.parametrize("dt", ["auto", 4e-7])
def test_collision_conserves_momentum_and_is_symmetric(dt):
    """The paper's two-cube collision, at the automatic dt (1.5e-6 s) and at 4e-7 s: momentum to
    round-off, the symmetric spin, energy balance within 1e-3 of the kinetic energy (measured
    −4.4 J and −2.6 J of 50 kJ). At 4e-7 s, clipping nearly parallel rim edges (the cubes' coinciding
    top and bottom rims) once gained 22 kJ in two steps: the clip terms grow like 1/sine of the
    crossing angle, hence :data:`prism.contact.narrowphase.CLIP_MIN_SINE`."""
    r = run_collision(dt=dt)
    assert r["separated"]
    assert r["sum_u_error_relative"] < 1e-12
    assert r["angular_momentum_residual_over_I_omega_b"] < 1e-9
    assert r["omega_a"] == pytest.approx(r["omega_b"], rel=0.01)     # the symmetric outcome
    assert 0 < r["u_a"] < r["u_b"] < 10
    assert abs(r["energy_balance_error"]) < 1e-3 * r["kinetic_energy_before"]


def test_collision_converges_with_dt():
    """The deformable collision's u_b converges once dt resolves the vibration of the light vertex
    nodes over the whole collision: at dt = 25, 12.5, 6.25, 3.125 ns each halving of dt changes u_b
    by less than the one before (measured 3.6e-6, 1.4e-6, 5.2e-7 m/s: observed order 1.4), all
    within 1e-6 relative of the finest (measured 2.2e-7), and momentum is exact at every dt. The
    automatic dt (1.5 µs) gives u_b within 2e-4 relative of the converged value (measured 9.6e-5).

    Above ~0.1 µs the result is not yet in the asymptotic range and moves by up to 3.7e-4 relative
    from one dt to the next without shrinking (8.92502, 8.92281, 8.92397, 8.92399, 8.92526 m/s at
    1.6, 0.8, 0.4, 0.2, 0.1 µs; 8.92581 at 50 ns). That is the onset one expects from the vertex
    nodes' vibration: it reaches ω ≈ 1e6 rad/s (the Gershgorin bound behind the automatic dt is
    1.06e6) over the 1.7 ms to separation, ~1,700 rad, and the leapfrog's phase error of (ω dt)²/24 per
    radian adds up over the collision to 11, 0.7 and 0.2 rad at 0.4, 0.1 and 0.05 µs: until it is a
    small fraction of a radian, the phase in which the vibrating vertices meet the other cube, and
    so the contacts they make, changes with every dt: the ladder of dts starts below that.)"""
    res = [run_collision(dt=dt) for dt in (25e-9, 12.5e-9, 6.25e-9, 3.125e-9)]
    assert all(r["separated"] for r in res)
    assert all(r["sum_u_error_relative"] < 1e-12 for r in res)
    u = np.array([r["u_b"] for r in res])
    diffs = np.abs(np.diff(u))
    assert np.all(diffs[1:] < diffs[:-1])
    assert np.abs(u - u[-1]).max() < 1e-6 * u[-1]
    assert abs(run_collision(dt="auto")["u_b"] - u[-1]) < 2e-4 * u[-1]


def test_friction_force_continuous_from_face_over_the_edge():
    """A sphere carried at constant penetration along the top face, around the rounded edge and
    down the side face (kinematically, its velocity along the path): one contact all the way, the
    normal force constant, the friction force at the Coulomb limit on both faces and free of jumps
    at the face → edge → face hand-overs (the shear history is carried over)."""
    sb = SceneBuilder()
    mu = np.tan(np.radians(20))
    m = sb.add_material(Material("s", young=1e9, density=2000.0, friction_angle=np.radians(20)))
    sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, 0.05)
    R = 0.1 - 1e-4
    speed = 0.2
    s = sb.add_node((0.0, 0.3, 0.5 + R), 0.05, m, fixed=True, velocity=(0, speed, 0))
    model, state = sb.build()
    dt = 2e-5
    sim = Simulation(model, state, dt=dt, accept_initial_overlap=True)

    def path(u):              # arc length u from the start → position and unit tangent
        if u < 0.2:
            return np.array([0, 0.3 + u, 0.5 + R]), np.array([0, 1.0, 0])
        th = (u - 0.2) / R
        if th < np.pi / 2:
            return (np.array([0, 0.5 + R * np.sin(th), 0.5 + R * np.cos(th)]),
                    np.array([0, np.cos(th), -np.sin(th)]))
        d = u - 0.2 - R * np.pi / 2
        return np.array([0, 0.5 + R, 0.5 - d]), np.array([0, 0, -1.0])

    fn, ft = [], []
    n_steps = int((0.2 + R * np.pi / 2 + 0.15) / (speed * dt))
    for k in range(1, n_steps):
        x, tan = path(k * speed * dt)
        sim.state.pos[s] = x
        sim.state.vel[s] = speed * tan
        sim.run(n_steps=1)
        assert len(touching(sim)) == 1
        f = sim.force[s]
        normal = f - (f @ tan) * tan
        fn.append(np.linalg.norm(normal))
        ft.append(-(f @ tan))
    fn, ft = np.array(fn), np.array(ft)
    assert np.ptp(fn) < 1e-3 * fn.mean()
    sliding = ft > 0.999 * mu * fn
    assert sliding[len(ft) // 10:].all()          # at the Coulomb limit after the first build-up
    # continuity once sliding: no step-to-step jump (a lost history would drop the force to 0 and
    # rebuild it by ks·v·dt = 50 N per step)
    steady = ft[len(ft) // 10:]
    assert np.abs(np.diff(steady)).max() < 1e-3 * mu * fn.mean()


def test_contact_surface_with_a_step_at_a_junction_is_refused():
    """A connection thinner than its nodes' spheres, or a pfacet of mixed node radii, is a step in the
    contact surface (a contact crossing it would start at a finite overlap): build refuses it."""
    sb = SceneBuilder()
    m = sb.add_material(ROCK)
    a = sb.add_node((0, 0, 0), 0.007, m)
    b = sb.add_node((0.1, 0, 0), 0.007, m)
    sb.add_connection(a, b, 0.005)
    with pytest.raises(ValueError, match="one radius"):
        sb.build()
    sb = SceneBuilder()
    m = sb.add_material(ROCK)
    n = [sb.add_node(p, r, m, fixed=True) for p, r in (((0, 0, 0), 0.01), ((1, 0, 0), 0.01), ((0, 1, 0), 0.02))]
    sb.add_facet(*n)
    with pytest.raises(ValueError, match="one radius"):
        sb.build()


#: feature type (0 vertex, 1 edge, 2 face) of each side of the pair kinds VV, VE, EV, VF, FV, EE
_SIDE_A = np.array([0, 0, 1, 0, 2, 1])
_SIDE_B = np.array([0, 1, 0, 2, 0, 1])


def _feature_reach(t, d, ftype, f):
    """Largest displacement ``d`` of the nodes of each feature (type ``ftype``, index ``f``)."""
    out = np.zeros(len(f))
    for k, nodes in enumerate((t.vert_node[:, None], t.edge_nodes, t.face_nodes)):
        m = ftype == k
        out[m] = d[nodes[f[m]]].max(axis=1)
    return out


def test_skipping_far_candidates_changes_nothing():
    """The narrowphase skips a candidate while its gap at the last refresh exceeds its nodes'
    displacement since (it cannot touch): the trajectory is bit for bit the one without the skip,
    and the skip does apply to a good share of the candidates."""
    runs = []
    for skip in (True, False):
        model, state = random_rock_scene(n=24, seed=3, friction=np.radians(30))
        sim = Simulation(model, state, dt="auto")
        eng = sim.contacts
        eng.stale_budget = np.inf       # the same refreshes in both runs (the skip changes the count)
        if not skip:
            plain = eng.refresh

            def refresh(pos, quat=None, plain=plain, eng=eng):
                plain(pos, quat)
                eng.gap0[:] = -np.inf        # every candidate "could touch": full geometry
                eng.skip0[:] = -np.inf
                eng.blk_min[:] = -np.inf
            eng.refresh = refresh
            eng.gap0[:] = -np.inf
            eng.skip0[:] = -np.inf
            eng.blk_min[:] = -np.inf
        skipped = []
        for _ in range(50):
            sim.run(n_steps=200)
            if skip and eng.n_cand:
                d = np.linalg.norm(sim.state.pos - eng.ref_pos, axis=1)
                kind, fa, fb = eng.cand[:eng.n_cand, :3].T
                reach = (_feature_reach(eng.topology, d, _SIDE_A[kind], fa)
                         + _feature_reach(eng.topology, d, _SIDE_B[kind], fb))
                skipped.append(np.mean(eng.gap0[:eng.n_cand] > reach))
        assert eng.refreshes > 3
        runs.append((sim.state.pos.copy(), sim.state.angmom.copy(), sim.energies()["dissipated"]))
        if skip:
            assert np.mean(skipped) > 0.2
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2] > 0


def cube_pile(rigid_every=2, n=12, seed=1):
    """n 0.1 m cubes (every ``rigid_every``-th rigid, the others deformable) in columns of three,
    0.5 mm apart and slightly shifted and turned, falling into a box of fixed pfacets."""
    rng = np.random.default_rng(seed)
    sb = SceneBuilder(gravity=(0, 0, -9.81), local_damping=0.1)
    mat = sb.add_material(Material("rock", young=1e9, density=2500.0, friction_angle=np.radians(30),
                                   restitution=0.5))
    r = 0.005
    pitch = 0.1 + 2 * r + 5e-4
    sb.add_fixed_box((pitch, pitch, -0.025), (2 * pitch + 0.2, 2 * pitch + 0.2, 0.05), mat, r)
    part = build_particle(cube_points(0.1), 2500.0, r, vertex_mass_fraction=0.1)
    for k in range(n):
        i, j, l = k % 2, (k // 2) % 2, k // 4
        q = quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.02))
        sb.add_particle(part, mat, position=np.array([i, j, l]) * pitch + [0.5 * pitch, 0.5 * pitch, 0.056]
                        + rng.uniform(-2e-4, 2e-4, 3), quaternion=q, rigid=(k % rigid_every == 0))
    return sb.build()


@pytest.mark.parametrize("scene", ["cube pile", "thrown rocks"])
def test_region_slack_drops_and_skips_only_pairs_that_cannot_touch(scene):
    """Candidates whose region slack reaches the margin are dropped at a refresh, the others skipped
    while their bodies' motion stays below max(gap, slack) (prism.contact.region_slack): the
    trajectory is bit for bit the one with every candidate evaluated, and the pruning really
    applies (far fewer candidates in the face-to-face contacts of the pile)."""
    runs = []
    for prune in (True, False):
        model, state = cube_pile() if scene == "cube pile" else random_rock_scene(
            n=24, seed=7, friction=np.radians(30), spacing=0.22)
        # the pile's bottom cubes start 4 mm into the floor; the rocks, 0.22 m apart at a 0.2 m
        # sieve, start interpenetrating (cores crossed), which makes energy: no energy guards
        sim = Simulation(model, state, dt="auto", accept_initial_overlap=True, allow_core_crossing=True,
                         check_every=0)
        eng = sim.contacts
        eng.region_prune = prune
        eng.stale_budget = np.inf       # the pruning changes the rows evaluated, and so stale refreshes
        eng.refresh(sim.state.pos, sim.state.quat)      # (in both runs: the same sequence of refreshes)
        counts, slack_skips, touch = [], [], 0
        for _ in range(30):
            sim.run(n_steps=100)
            counts.append(eng.n_cand)
            n = eng.n_cand
            slack_skips.append(np.mean(eng.skip0[:n] > eng.gap0[:n]) if n else 0.0)
            touch = max(touch, sim.bond_energy[5])
        assert eng.refreshes > 2 and touch > 10
        runs.append((sim.state.pos.copy(), sim.state.angmom.copy(), sim.energies(), np.mean(counts),
                     np.mean(slack_skips)))
    (pos_p, L_p, e_p, n_p, s_p), (pos_f, L_f, e_f, n_f, s_f) = runs
    assert np.array_equal(pos_p, pos_f) and np.array_equal(L_p, L_f)
    assert e_p["dissipated"] == e_f["dissipated"] > 0 and e_p["contact_elastic"] == e_f["contact_elastic"]
    assert s_f == 0.0 and s_p > 0.1
    if scene == "cube pile":
        assert n_p < 0.8 * n_f, (n_p, n_f)


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
def test_stale_skip_bounds_set_off_refreshes_that_change_only_the_cost(rigid):
    """16 cubes falling 0.5 mm into a box of pfacet walls and coming to rest (the settling
    benchmark's pile): the kernel's skip bounds grow with the nodes' displacements since the last
    refresh, so after the fall it evaluates ~5 times the rows it would just after a refresh. With
    the stale-bound budget (ContactEngine.stale_budget) the time loop refreshes when the excess
    rows reach it: the rows evaluated per step at the end fall to under half of those of the run
    that refreshes only for the margin (measured: 113 against 532 rigid after 2 stale
    refreshes, 119 against 538 deformable after 19), the excess never stays above the budget, and
    the trajectory is that run's (measured: equal to the bit; required to 1e-12 m and 1e-12 m/s,
    since a refresh may reorder the body pairs and so the force sums)."""
    from prism.scenes.settling import settling_scene
    from prism.contact.engine import STALE_BUDGET_PER_CANDIDATE
    runs = {}
    for budget in (np.inf, STALE_BUDGET_PER_CANDIDATE):
        model, state = settling_scene(16, rigid=rigid)
        sim = Simulation(model, state, dt="auto")
        eng = sim.contacts
        eng.stale_budget = budget
        for _ in range(60):
            sim.run(n_steps=100)
            assert eng.stale[1] <= eng.stale[2]
        assert sim.bond_energy[5] >= 60 and np.abs(sim.state.vel).max() < 1e-3      # at rest, touching
        runs[budget] = (sim, eng.stale[3], eng.stale_refreshes)
    (plain, rows_plain, n_plain), (fresh, rows_fresh, n_fresh) = runs[np.inf], runs[STALE_BUDGET_PER_CANDIDATE]
    assert n_plain == 0 and n_fresh >= 1
    assert rows_fresh < 0.5 * rows_plain, (rows_fresh, rows_plain)
    assert np.abs(plain.state.pos - fresh.state.pos).max() <= 1e-12
    assert np.abs(plain.state.vel - fresh.state.vel).max() <= 1e-12


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
def test_parallel_chunks_give_one_result_on_any_number_of_threads(rigid):
    """The kernel's block loop runs in ContactEngine.chunks chunks on Numba's threads (from
    parallel_min_candidates candidates on); chunk ch > 0 adds into its own force buffers, summed in
    chunk order afterwards. Forced on with 3 chunks (uneven on 2 threads), the 16 falling cubes of
    the settling benchmark end in the same state to the bit on 1 thread and on 2, with the same
    touching contacts and rows evaluated; the chunks' counts add up to the step's, and the buffers
    are left at zero. From that state, one step with 1 chunk (serial) gives the 3 chunks' step to
    round-off (the sums' order differs; over many steps the landing pile would amplify it)."""
    import numba
    from prism.scenes.settling import settling_scene
    sims = []
    for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        model, state = settling_scene(16, rigid=rigid)
        sim = Simulation(model, state, dt="auto")
        eng = sim.contacts
        eng.parallel_min_candidates = 0
        eng.chunks = 3
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            for _ in range(30):
                sim.run(n_steps=100)
        finally:
            numba.set_num_threads(before)
        assert len(eng.chunk_acc) == 3
        assert eng.chunk_acc[:, 2].sum() == eng.stale[3]        # the rows the step evaluated
        assert eng.chunk_acc[:, 3].sum() == sim.bond_energy[5]  # and its touching contacts
        assert np.all(eng.chunk_force == 0.0) and np.all(eng.chunk_torque == 0.0)
        sims.append(sim)
    (s1, s2) = sims
    assert s1.bond_energy[5] >= 40 and np.count_nonzero(s1.contacts.chunk_acc[:, 3]) >= 2
    assert (s1.contacts.stale[3], s1.contacts.refreshes) == (s2.contacts.stale[3], s2.contacts.refreshes)
    for name in ("pos", "vel", "angmom", "quat"):
        np.testing.assert_array_equal(getattr(s1.state, name), getattr(s2.state, name))
    assert s1.energies()["dissipated"] == s2.energies()["dissipated"]
    s1.contacts.chunks = 1
    s1.run(n_steps=1)
    s2.run(n_steps=1)
    assert len(s1.contacts.chunk_acc) == 1
    assert s1.bond_energy[5] == s2.bond_energy[5]
    for name in ("vel", "angmom"):
        a, b = getattr(s1.state, name), getattr(s2.state, name)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    assert not all(np.array_equal(getattr(s1.state, n), getattr(s2.state, n)) for n in ("vel", "angmom")) \
        or rigid    # a deformable pile's nodes get forces from more than one chunk: the sums differ


@pytest.mark.parametrize("scene", ["thrown rocks", "cube pile", "rocks on a net"])
def test_vertex_edge_rows_find_their_edge_edge_rows(scene):
    """The vertex weight of a vertex–edge row reads the decision of the edge–edge rows of the
    vertex's connections with the row's edge (narrowphase.crossing_weight) through the table built
    at each refresh (ContactEngine.ee_ptr, ee_pos): checked against a search of every row of the
    block, connection by connection, side A's edge first, and -1 exactly where the block has no
    such row or the connection is flat. (That the decisions are those of evaluating the pair
    again: the handover tests above and the pruned/unpruned comparison exercise them.)"""
    from prism.contact.narrowphase import EE, EV, VE

    if scene == "thrown rocks":
        model, state = random_rock_scene(n=20, seed=3, spacing=0.22)
    elif scene == "cube pile":
        model, state = cube_pile()
    else:
        model, state = rocks_on_a_net(height=-5e-4, rigid_every=2)       # 0.5 mm into the wires
    # the rocks, 0.22 m apart at a 0.2 m sieve, start interpenetrating (cores crossed), the pile's
    # bottom cubes 4 mm into the floor, the rocks on the net 0.5 mm into the wires; the crossed
    # cores make energy: no energy guards
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True, allow_core_crossing=True,
                     check_every=0)
    sim.run(n_steps=300)
    c, t = sim.contacts, sim.contacts.topology
    n = c.n_cand
    cand = c.cand[:n]
    position = np.empty(n, dtype=np.int64)
    position[c.blk_order[:n]] = np.arange(n)
    assert len(c.ee_ptr) == n + 1 and c.ee_ptr[-1] == len(c.ee_pos)
    found = checked = 0
    for k in range(len(c.blk_ptr) - 1):
        rows = range(c.blk_ptr[k], c.blk_ptr[k + 1])
        ee = {(int(cand[r, 1]), int(cand[r, 2])): r for r in rows if cand[r, 0] == EE}
        for r in rows:
            kind = cand[r, 0]
            slots = c.ee_pos[c.ee_ptr[r]:c.ee_ptr[r + 1]]
            if kind not in (VE, EV):
                assert len(slots) == 0
                continue
            v, e = (cand[r, 1], cand[r, 2]) if kind == VE else (cand[r, 2], cand[r, 1])
            nbr_edges = t.vert_nbr_edge[t.vert_nbr_ptr[v]:t.vert_nbr_ptr[v + 1]]
            assert len(slots) == len(nbr_edges)
            for ed, p in zip(nbr_edges, slots):
                key = (int(ed), int(e)) if kind == VE else (int(e), int(ed))
                want = position[ee[key]] if ed >= 0 and key in ee else -1
                assert p == want, (r, ed, p, want)
                checked += 1
                found += want >= 0
    assert found > 10 and checked > found


@pytest.mark.parametrize("chunks", [2, 3, 7])
def test_refresh_in_parallel_ranges_gives_the_serial_candidates(chunks):
    """From ``refresh_parallel_min_candidates`` candidates on (forced here), a refresh finds the
    feature candidates in ``chunks`` ranges of body pairs on the threads (each range into its own arrays, then concatenated) and
    computes the region slacks in ranges of candidates: the same candidates, in the same order,
    with the same gaps and skip distances and the same carried-over history as the serial refresh
    (a pile of rigid and deformable rocks after some steps of colliding; body grids included)."""
    import numba
    engines = []
    for n_chunks, threads in ((1, 1), (chunks, 1), (chunks, min(2, numba.config.NUMBA_NUM_THREADS))):
        model, state = random_rock_scene(n=20, seed=3, spacing=0.22, friction=0.5)
        # the rocks, 0.22 m apart at a 0.2 m sieve, start interpenetrating (cores crossed, which
        # makes energy: no energy guards): a test of the refresh's candidates
        sim = Simulation(model, state, dt="auto", accept_initial_overlap=True, allow_core_crossing=True,
                         check_every=0)
        eng = sim.contacts
        sim.run(n_steps=300)                   # the same state for the three refreshes
        eng.refresh_parallel_min_candidates = 0
        eng.chunks = n_chunks
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            eng.refresh(sim.state.pos, sim.state.quat)
        finally:
            numba.set_num_threads(before)
        engines.append(eng)
    ref = engines[0]
    assert ref.n_pairs >= 2 * chunks and ref.n_cand > 100 and np.count_nonzero(ref.active[:ref.n_cand]) > 10
    for eng in engines[1:]:
        n = ref.n_cand
        assert eng.n_cand == n
        for name in ("cand", "gap0", "skip0", "shear", "active", "fn", "blk_ptr", "blk_order"):
            a, b = getattr(ref, name), getattr(eng, name)
            np.testing.assert_array_equal(a[:n] if len(a) >= n else a, b[:n] if len(b) >= n else b, err_msg=name)
    # the chunked refresh ran: its work arrays exist (one row per range)
    assert engines[1]._chunk_work is not None and len(engines[1]._chunk_work[0]) == chunks


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
def test_refresh_in_ranges_by_default_leaves_the_trajectory_unchanged(rigid):
    """The refresh runs in parallel ranges from REFRESH_PARALLEL_MIN_CANDIDATES candidates on (far
    below the kernel's PARALLEL_MIN_CANDIDATES: it changes no result). The 16 cubes of the settling
    benchmark (about 2,000 candidates: the kernel serial, the refreshes in ranges) falling into
    their box end in the same state to the bit as with every refresh serial, after the same
    refreshes."""
    from prism.scenes.settling import settling_scene
    from prism.contact.engine import PARALLEL_MIN_CANDIDATES, REFRESH_PARALLEL_MIN_CANDIDATES
    runs = []
    for threshold in (np.inf, REFRESH_PARALLEL_MIN_CANDIDATES):
        model, state = settling_scene(16, rigid=rigid)
        sim = Simulation(model, state, dt="auto")
        eng = sim.contacts
        eng.refresh_parallel_min_candidates = threshold
        sim.run(n_steps=1500)
        assert REFRESH_PARALLEL_MIN_CANDIDATES <= eng.n_cand < PARALLEL_MIN_CANDIDATES
        assert len(eng.chunk_acc) == 1 and eng.refreshes >= 3
        assert (eng._chunk_work is not None) == (threshold < np.inf)     # which refresh ran
        runs.append(sim)
    serial, ranges = runs
    assert ranges.contacts.refreshes == serial.contacts.refreshes
    assert ranges.bond_energy[5] >= 30                                     # the cubes touch
    for name in ("pos", "vel", "quat", "angmom"):
        np.testing.assert_array_equal(getattr(ranges.state, name), getattr(serial.state, name))


@pytest.mark.parametrize("bad", [0, -2, 1.5])
def test_parallel_chunks_must_be_a_positive_integer(bad):
    model, state = random_rock_scene(n=4, seed=2)
    sim = Simulation(model, state, dt="auto")
    sim.contacts.chunks = bad
    with pytest.raises(ValueError, match="chunks must be a positive integer"):
        sim.run(n_steps=1)


@pytest.mark.parametrize("friction", [0.0, np.radians(30)])
def test_random_rocks_conserve_momentum_in_parallel_chunks(friction):
    """24 rocks thrown together, as in test_random_rocks_conserve_momentum but closer (they collide
    from the start), with the kernel's block loop in 3 parallel chunks: the buffers' sums keep every
    force pair equal and opposite."""
    model, state = random_rock_scene(n=24, seed=5, friction=friction, spacing=0.22, speed=3.0)
    # the rocks, 0.22 m apart at a 0.2 m sieve, start interpenetrating (cores crossed, which makes
    # energy: no energy guards): a test of momentum conservation, not of the rocks' motion
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True, allow_core_crossing=True,
                     check_every=0)
    sim.contacts.parallel_min_candidates = 0
    sim.contacts.chunks = 3
    P0, L0 = sim.linear_momentum(), sim.angular_momentum()
    touches = 0
    split = False               # contacts in more than one chunk at once
    for _ in range(100):
        sim.run(n_steps=20)
        touches += int(sim.bond_energy[5])
        split |= np.count_nonzero(sim.contacts.chunk_acc[:, 3]) >= 2
    assert len(sim.contacts.chunk_acc) == 3 and touches >= 10 and split
    scale_p = (model.node_mass[:, None] * np.abs(state.vel)).sum()
    assert np.abs(sim.linear_momentum() - P0).max() <= 1e-10 * scale_p
    scale_l = np.abs(np.cross(state.pos, model.node_mass[:, None] * state.vel)).sum() + np.abs(state.angmom).sum()
    assert np.abs(sim.angular_momentum() - L0).max() <= 1e-10 * scale_l


@pytest.mark.parametrize("chunks", [1, 3], ids=["serial", "3 chunks"])
def test_each_step_reads_surface_frames_computed_at_that_step(chunks):
    """The law computes the surface frames only for the bodies of the blocks it visits
    (prism.contact.law.contact_forces): after every step of a falling pile of deformable and rigid
    cubes (flat quad faces: their diagonals are no features, but their faces' region tests read
    the diagonals' frames), every edge with a pfacet and every pfacet of those bodies — found here
    from the nodes, not from the engine's lists — holds the frame of the current positions, and
    both bodies of every visited block are among them. Some bodies are left out (the saving is
    real) and their frames are stale (so the check can fail). A deformable body's frames are the
    positions' to the bit; a rigid body's are its body-frame ones turned by its master
    (narrowphase.rigid_surface_frames_of_body): equal to the positions' up to round-off. With the
    kernel's parallel chunks (forced on, 3), the frames are computed in as many ranges of bodies
    on Numba's threads: the same frames."""
    from prism.contact.narrowphase import surface_frames
    model, state = cube_pile()
    # the pile's bottom cubes start 4 mm into the floor
    sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
    eng = sim.contacts
    eng.parallel_min_candidates = 0 if chunks > 1 else np.inf
    eng.chunks = chunks
    t = eng.topology
    edge_body = t.node_body[t.edge_nodes[:, 0]]
    face_body = t.node_body[t.face_nodes[:, 0]]
    framed = t.edge_faces[:, 0] >= 0
    assert np.any(framed & (t.edge_flat == 1))            # the cubes' diagonals
    rigid_body = eng.body_master[:t.n_bodies] >= 0
    assert rigid_body.any() and not rigid_body.all()
    inward = np.zeros_like(eng.edge_inward)
    normal = np.zeros_like(eng.face_normal)
    skipped_bodies = stale = 0
    for _ in range(400):
        sim.run(n_steps=5)
        pos = sim.state.pos
        surface_frames(pos, t.edge_nodes, t.edge_faces, t.edge_third, t.face_nodes, inward, normal)
        flagged = eng.body_frames.astype(bool)
        for rigid in (False, True):
            e = framed & flagged[edge_body] & (rigid_body[edge_body] == rigid)
            f = flagged[face_body] & (rigid_body[face_body] == rigid)
            if rigid:
                np.testing.assert_allclose(eng.edge_inward[e], inward[e], rtol=0, atol=1e-14)
                np.testing.assert_allclose(eng.face_normal[f], normal[f], rtol=1e-13, atol=1e-15)
            else:
                np.testing.assert_array_equal(eng.edge_inward[e], inward[e])
                np.testing.assert_array_equal(eng.face_normal[f], normal[f])
        f = flagged[face_body]
        first = eng.blk_ptr[:-1]
        visited = eng.blk_live.astype(bool)
        assert flagged[eng.cand[first[visited], 3]].all() and flagged[eng.cand[first[visited], 4]].all()
        skipped_bodies += int((~flagged[:t.n_bodies]).sum())
        stale += int(np.any(eng.face_normal[~f] != normal[~f]))
    assert skipped_bodies > 0 and stale > 0
    assert len(eng.chunk_acc) == chunks


def test_edge_lying_on_a_face_across_its_boundary_keeps_the_contact_energy_continuous():
    """A roof-shaped rock lies on its ridge across the box's top edge (one end over the top face, the
    other overhanging), tilted through parallel about the crossing point at constant penetration
    there. The touching patch (the ridge over the top face) is represented by its two ends — the
    vertex–face contact of the end over the face and the edge–edge contact at the box edge — and its
    contact energy must change smoothly with the tilt: no step larger than 3 × the median step.
    (Before the edges were clipped to each other's wedges, the edge–edge contact ended where the
    tilt changed sign — its closest point passed over the face — and the energy dropped by ½kδ²,
    seen in the full gabion impact as a 5.4 J loss.)"""
    r, delta = 0.02, 1e-4
    zr = 0.5 + 2 * r - delta
    base = np.array([[-0.3, 0, 0], [0.1, 0, 0], [-0.3, -0.1, 0.15], [-0.3, 0.1, 0.15],
                     [0.1, -0.1, 0.15], [0.1, 0.1, 0.15]])
    energies, kinds = [], set()
    for th in np.linspace(-2e-4, 2e-4, 41):
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])      # tilt in the x–z plane
        pts = base @ rot.T + [0.5, 0.0, zr]
        sb = SceneBuilder()
        m = sb.add_material(ROCK)
        sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, r)
        sb.add_particle(build_particle(pts, 2500.0, r), m, rigid=True)
        model, state = sb.build()
        # the rock is placed into the box at the penetration the test holds
        sim = Simulation(model, state, dt="auto", accept_initial_overlap=True)
        kinds |= {k for k, _, _ in touching(sim)}
        energies.append(sim.energies()["contact_elastic"])
    assert "edge-edge" in kinds and ("vertex-face" in kinds or "face-vertex" in kinds)
    steps = np.abs(np.diff(energies))
    assert steps.max() <= 3 * np.median(steps), (steps.max(), np.median(steps))


ROOF = np.array([[-0.3, 0, 0], [0.1, 0, 0], [-0.3, -0.1, 0.15], [-0.3, 0.1, 0.15], [0.1, -0.1, 0.15],
                 [0.1, 0.1, 0.15]])


def _rock_on_box(points, position, quat, r=0.02, rigid=True):
    """A rock (points, placed with its centroid at ``position`` and turned by ``quat``; rigid or
    deformable) on a fixed 1 m box centred at the origin; the simulation at that state (forces
    evaluated)."""
    sb = SceneBuilder()
    m = sb.add_material(ROCK)
    sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), m, r)
    sb.add_particle(build_particle(points, 2500.0, r), m, position=position, quaternion=quat, rigid=rigid)
    model, state = sb.build()
    # the rock is placed into the box at the penetration the test studies
    return Simulation(model, state, dt="auto", accept_initial_overlap=True)


def _clip_configs():
    """(name, points, centroid position, quaternion, clipped) of rigid rocks whose contacts with the box
    include edge–edge contacts at clip points: the roof's ridge across the box's top edge, tilted
    both ways (its end over the top face the deeper or the shallower one), and a cube lying on the
    box's top corner, turned 30° about z so that its bottom rim crosses both top rim edges, tilted
    about four horizontal axes (each crossing is then the patch's deeper or shallower corner; the
    four give both edges clipped, only B's, only A's, and none)."""
    r, delta = 0.02, 1e-4
    roof_c = build_particle(ROOF, 2500.0, r).node_positions[-1]
    out = []
    for th in (-1e-4, 1e-4):
        q = quat_from_axis_angle((0.0, 1.0, 0.0), -th)
        pos = np.array([0.5, 0.0, 0.5 + 2 * r - delta]) + quat_rotate(q, roof_c)
        out.append((f"roof tilt {th:+.0e}", ROOF, pos, q, th > 0))      # th < 0: a plain crossing
    cube = cube_points(0.2)
    qz = quat_from_axis_angle((0.0, 0.0, 1.0), np.radians(30))
    for ax in ((1, 0, 0), (0, 1, 0), (-1, 0, 0), (1, 1, 0)):
        q = quat_mul(quat_from_axis_angle(np.array(ax, float) / np.linalg.norm(ax), 2e-4), qz)
        out.append((f"cube tilt {ax}", cube, np.array([0.47, 0.47, 0.5 + 0.1 + 2 * r - delta]), q, True))
    return out


@pytest.mark.parametrize("name, points, pos, quat, clip", _clip_configs(), ids=[c[0] for c in _clip_configs()])
def test_clipped_edge_edge_contact_force_is_the_exact_gradient_of_its_energy(name, points, pos, quat, clip):
    """The force and moment on the rigid rock equal minus the derivatives of the contact energy
    with respect to its translation and rotation (central differences, step 1e-8 m / 1e-8 rad,
    against overlaps of ~1e-4 m), with edge–edge contacts at clip points among its contacts; and
    the forces on all nodes (rock and box) sum to zero with zero total moment about the origin.
    Measured: 4e-9–3.3e-8 relative with the clip terms; without them (force kδ along n only) the
    force misses its part kδ·σ along the boundary plane's normal, 4e-5–1e-4 of |F| here (σ is of
    the order of the tilt, 1e-4–2e-4 rad), so the bound 1e-7 fails."""
    sim = _rock_on_box(points, pos, quat)
    c = sim.contacts
    t = c.touching()
    kinds = [PAIR_NAMES[k] for k in c.cand[t, 0]]
    clipped = t[(c.geo[t, GEO_CLIP_B] >= 0) | (c.geo[t, GEO_CLIP_A] >= 0)]
    assert "edge-edge" in kinds and (len(clipped) > 0) == clip, kinds
    _assert_rigid_rock_gradient(sim, points, pos, quat)


def _assert_rigid_rock_gradient(sim, points, pos, quat):
    """The force and moment on the rigid rock of ``sim`` (:func:`_rock_on_box` of ``points``, ``pos``,
    ``quat``) equal minus the derivatives of the contact energy with respect to its translation and
    rotation (central differences, step 1e-8 m / 1e-8 rad) to 1e-7, and the forces on all nodes (rock
    and box) sum to zero with zero total moment about the origin."""
    masters = np.unique(sim.model.node_master[sim.model.node_master >= 0])
    assert len(masters) == 1
    master = masters[0]
    F = sim.force[master].copy()
    tau = sim.torque[master].copy()
    eps = 1e-8

    def energy(dpos=np.zeros(3), axis=None):
        q = quat if axis is None else quat_mul(quat_from_axis_angle(axis, eps), quat)
        q2 = quat if axis is None else quat_mul(quat_from_axis_angle(axis, -eps), quat)
        ep = _rock_on_box(points, pos + dpos, q).energies()["contact_elastic"]
        em = _rock_on_box(points, pos - dpos, q2).energies()["contact_elastic"]
        return (ep - em) / (2 * eps)

    grad_x = np.array([energy(dpos=eps * np.eye(3)[k]) for k in range(3)])
    grad_r = np.array([energy(axis=np.eye(3)[k]) for k in range(3)])
    scale = np.abs(F).max()
    lever = np.abs(tau).max() + 0.1 * scale
    assert np.abs(F + grad_x).max() < 1e-7 * scale, (F, -grad_x)
    assert np.abs(tau + grad_r).max() < 1e-7 * lever, (tau, -grad_r)
    # momentum: the box's (fixed) nodes get the reaction; total force and moment vanish
    pos_all = sim.state.pos
    assert np.abs(sim.force.sum(axis=0)).max() < 1e-9 * scale
    moment = np.cross(pos_all, sim.force).sum(axis=0) + sim.torque.sum(axis=0)
    assert np.abs(moment).max() < 1e-9 * scale


def _cube_face_on_box(x, y, turn, r=0.02, delta=1e-4):
    """A rigid 0.2 m cube lying face-on on the fixed box (:func:`_rock_on_box`), its bottom face
    exactly parallel to the box's top at penetration ``delta``, turned by ``turn`` [rad] about z, its
    centre at (x, y); the simulation and the energy unit ½kδ² of one point."""
    q = quat_from_axis_angle((0.0, 0.0, 1.0), turn)
    sim = _rock_on_box(cube_points(0.2), np.array([x, y, 0.5 + 0.1 + 2 * r - delta]), q)
    kn = sim.contacts.phys[sim.contacts.touching(), 0]
    return sim, 0.5 * kn.max() * delta ** 2


def test_a_corner_passing_over_a_rim_keeps_the_patch_energy_constant():
    """A cube lying face-on on the box, turned 30°, slid so that a corner of its bottom face passes
    over the box's top rim. The touching patch stays a convex polygon at one overlap δ, and its
    outline turns by 2π whatever its shape: the vertex–face contacts at the cube's corners, the
    box's rim crossing the cube's two rims at the clipped corner (turning weights
    narrowphase.turning_weight: 2/3 and 1/3 here) and the vertex–edge row between them hold 4·½kδ²
    throughout, to 1e-9. (A crossing counted as a whole point makes the energy step from 4 to 5
    units as the corner passes over: measured.)"""
    h = 0.1 * (np.cos(np.radians(30)) + np.sin(np.radians(30)))      # the cube's half extent in x
    energies, kinds = [], set()
    for dx in np.linspace(-2e-3, 2e-3, 41):
        sim, unit = _cube_face_on_box(0.5 - h + dx, 0.0, np.radians(30))
        kinds |= {k for k, _, _ in touching(sim)}
        energies.append(sim.energies()["contact_elastic"] / unit)
    assert {"edge-edge", "face-vertex"} <= kinds and ("edge-vertex" in kinds or "vertex-edge" in kinds), kinds
    np.testing.assert_allclose(energies, 4.0, rtol=0, atol=1e-9)


def test_rims_lying_along_each_other_in_a_patch_keep_its_energy():
    """A cube lying face-on on the box, one bottom rim along the box's top rim at 0.002 rad, slid
    across so that the two rims' crossing runs from one end of the cube's rim to the other. The
    crossing is a corner of the patch's outline where it turns by only 0.002 rad, so it carries
    2·0.002/π of a point (narrowphase.turning_weight), and the energy stays 4·½kδ² to within two
    such weights (measured: 4.0000 to 4.0012 units; a vertex row next to a crossing of its own edge can
    still hold the point with it). A crossing counted as a whole point makes the energy step
    between 4 and 5 units as the crossing comes and goes (measured)."""
    turn = 2e-3
    energies, kinds = [], set()
    for dx in np.linspace(-2.5e-4, 2.5e-4, 51):
        sim, unit = _cube_face_on_box(0.4 + dx, 0.0, turn)
        kinds |= {k for k, _, _ in touching(sim)}
        energies.append(sim.energies()["contact_elastic"] / unit)
    assert "edge-edge" in kinds, kinds
    np.testing.assert_allclose(energies, 4.0, rtol=0, atol=2 * 2 * turn / np.pi)


def _triangular_prism(side=0.3, height=0.2, turn=np.radians(10.0)):
    """Points of a prism on an equilateral triangle (side ``side``, corner 0 at angle ``turn`` from
    +x), axis along z, centred at the origin: its two end faces are single pfacets with 60° corners."""
    ang = turn + np.array([0.0, 2.0, 4.0]) * np.pi / 3
    tri = side / np.sqrt(3) * np.c_[np.cos(ang), np.sin(ang)]
    return np.vstack([np.c_[tri, np.full(3, -height / 2)], np.c_[tri, np.full(3, height / 2)]])


def test_corner_turning_coefficients():
    """A cube's corners are right angles, also where a face's two pfacets split one (45° + 45°):
    no coefficient. A triangular prism's end pfacets have 60° corners: each turns the outline by
    120° = 4/3 right angles, coefficient 1/3 (topology._corner_turning); its side rectangles' corners none."""
    for pts, n, coef in ((cube_points(0.2), 0, None), (_triangular_prism(), 6, 1.0 / 3.0)):
        sb = SceneBuilder()
        m = sb.add_material(ROCK)
        sb.add_particle(build_particle(pts, 2500.0, 0.02), m, rigid=True)
        model, state = sb.build()
        t = build_contact_topology(model, state.pos)
        assert len(t.vert_turn_coef) == n
        if n:
            np.testing.assert_allclose(t.vert_turn_coef, coef, rtol=0, atol=1e-12)
            assert np.all(np.diff(t.vert_turn_ptr) == 1)       # one end pfacet at each vertex


def test_a_60_degree_corner_passing_over_a_rim_keeps_the_patch_energy_constant():
    """A triangular prism standing on an end face on the box, slid so that one of the face's 60°
    corners passes over the box's top rim (the corner's bisector 10° from the rim's normal). Each
    corner turns the patch's outline by 4/3 right angles, so the vertex–face contacts carry 4/3 of a
    point (narrowphase.corner_turning) and the patch 4·½kδ² before, while and after the corner
    splits into two rim crossings (their turnings add up to the corner's), to 1e-9. With weight 1
    at the corners the energy steps from 3 to 10/3 units (measured)."""
    r, delta, side = 0.02, 1e-4, 0.3
    pts = _triangular_prism(side)
    x_corner = side / np.sqrt(3) * np.cos(np.radians(10.0))
    energies, kinds = [], set()
    for dx in np.linspace(-3e-3, 3e-3, 31):
        sim = _rock_on_box(pts, np.array([0.5 - x_corner + dx, 0.0, 0.5 + 0.1 + 2 * r - delta]),
                           np.array([1.0, 0.0, 0.0, 0.0]))
        kn = sim.contacts.phys[sim.contacts.touching(), 0].max()
        kinds |= {k for k, _, _ in touching(sim)}
        energies.append(sim.energies()["contact_elastic"] / (0.5 * kn * delta ** 2))
    assert {"edge-edge", "face-vertex"} <= kinds, kinds
    np.testing.assert_allclose(energies, 4.0, rtol=0, atol=1e-9)


def _corner_turning_configs():
    """(name, points, centroid position, quaternion) of the triangular prism on the box tilted 12°
    about the rim between corners 1 and 2 of its lower end face, which lies on the box's top (the
    end face 12° from the box's top: the corners' blend λ between 0 and 1): inside the top face
    (two vertex–face contacts of weight 1 + λ/3), and with corner 2 over the box's top rim by 1 mm
    (its vertex–edge row takes the corner's turning less the crossing's)."""
    r, delta = 0.02, 1e-4
    pts = _triangular_prism()
    p1, p2 = pts[1], pts[2]
    d = (p2 - p1) / np.linalg.norm(p2 - p1)
    q = quat_from_axis_angle(d, np.radians(12.0))
    if quat_rotate(q, pts[0])[2] < p1[2]:
        q = quat_from_axis_angle(d, np.radians(-12.0))          # corner 0 lifts off
    out = []
    for name, x2 in (("on the face", 0.3), ("corner over the rim", 0.501)):
        # corner 2 at (x2, 0.1), the rim's nodes at the height of a contact of overlap δ
        target = np.array([x2, 0.1, 0.5 + 2 * r - delta])
        out.append((name, pts, target - quat_rotate(q, p2), q))
    return out


@pytest.mark.parametrize("name, points, pos, quat", _corner_turning_configs(),
                         ids=[c[0] for c in _corner_turning_configs()])
def test_corner_turning_is_in_the_exact_gradient(name, points, pos, quat):
    """With the corner turning of a 60° corner on partly aligned faces (narrowphase.corner_turning,
    at vertex–face contacts and in the rest of a vertex–edge row) the force and moment on the rigid
    prism are minus the gradient of Σ w·½kδ², the weights' couples included, and momentum is exact
    (:func:`_assert_rigid_rock_gradient`)."""
    sim = _rock_on_box(points, pos, quat)
    c = sim.contacts
    t = c.touching()
    w = c.geo[t, GEO_WEIGHT]
    turned = (w > 1.01) | ((w > 0.0) & (w < 0.99))
    assert turned.any() and np.abs(c.geo[t[turned], GEO_TURN:GEO_TURN + 3]).max() > 0.01, w
    _assert_rigid_rock_gradient(sim, points, pos, quat)


def _turning_weight_configs():
    """(name, points, centroid position, quaternion) of a rigid cube on the box whose contacts include
    a crossing with a fractional turning weight whose blend λ is not 1: the cube turned 30° about z
    and tilted 12° about one of its bottom rims, which lies across the box's top rim (the cube's
    bottom face 12° from the box's top: λ between 0 and 1). Tilted one way the crossing alone holds
    the point (weight 0.71); the other way, and moved along the rim, a vertex–edge row holds the
    rest of it (weights 0.40 and 0.60)."""
    r, delta = 0.02, 1e-4
    qz = quat_from_axis_angle((0.0, 0.0, 1.0), np.radians(30))
    d = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
    out = []
    for tilt, off in ((12.0, 0.0), (-12.0, -0.03)):
        q = quat_mul(quat_from_axis_angle(d, np.radians(tilt)), qz)
        pos = np.array([0.5, 0.3, 0.5 + 2 * r - delta]) + off * d - quat_rotate(q, np.array([0.0, -0.1, -0.1]))
        out.append((f"tilt {tilt:+.0f} deg", cube_points(0.2), pos, q))
    return out


@pytest.mark.parametrize("name, points, pos, quat", _turning_weight_configs(),
                         ids=[c[0] for c in _turning_weight_configs()])
def test_turning_weights_are_in_the_exact_gradient(name, points, pos, quat):
    """With fractional turning weights (an edge–edge crossing's, narrowphase.turning_weight, and the
    rest of a vertex–edge row, narrowphase.crossing_weight) the force and moment on the rigid cube are
    still minus the gradient of the contact energy Σ w·½kδ², the weights' couples included (their
    derivatives in the bodies' rotations), and momentum is exact (:func:`_assert_rigid_rock_gradient`).
    Without the couples the moment misses ½kδ²·∂w/∂θ, of the order of the moment itself here."""
    sim = _rock_on_box(points, pos, quat)
    c = sim.contacts
    t = c.touching()
    w = c.geo[t, GEO_WEIGHT]
    fractional = (w > 0.0) & (w < 0.99)
    assert fractional.any() and np.abs(c.geo[t[fractional], GEO_TURN:GEO_TURN + 3]).max() > 0.1, w
    _assert_rigid_rock_gradient(sim, points, pos, quat)


@pytest.mark.parametrize("name, points, pos, quat, clip", _clip_configs(), ids=[c[0] for c in _clip_configs()])
def test_clipped_edge_edge_contact_on_a_deformable_rock_is_the_exact_gradient_of_its_energy(name, points, pos,
                                                                                           quat, clip):
    """The same contacts as the rigid test above, the rock deformable (its nodes at their rest
    positions: no bond forces): each node's contact force equals minus the derivative of the
    contact energy with respect to that node's position (central differences, step 1e-8 m), and no
    node gets a contact torque (the energy does not depend on the nodes' orientations; frictionless).
    Measured: force error 4e-9–9e-9 of |F|, torques ~1e-15, in all six (the rock's own pfacet plane
    clips the box's edge in the last three: there the forces on that pfacet's three nodes, from
    narrowphase.clip_plane_forces, carry the plane's turn; the rigid couple of ee_clip_terms would
    leave force errors of 5e-6–2.4e-5 of |F| and torques of that order)."""
    sim = _rock_on_box(points, pos, quat, rigid=False)
    model = sim.model
    t = sim.contacts.touching()
    clipped = t[(sim.contacts.geo[t, GEO_CLIP_B] >= 0) | (sim.contacts.geo[t, GEO_CLIP_A] >= 0)]
    assert (len(clipped) > 0) == clip
    n_rock = len(build_particle(points, 2500.0, 0.02).node_positions)
    force_error, torque = _contact_force_error(sim, np.arange(model.n_nodes - n_rock, model.n_nodes))
    assert force_error < 1e-7 and torque < 1e-12, (force_error, torque)


def _contact_force_error(sim, nodes, eps=1e-8):
    """max |F + ∂E/∂x| / max |F| over ``nodes`` (central differences of the contact energy, step
    ``eps`` [m]) and max |torque| / (0.1 m · max |F|) of their contact forces."""
    model, state = sim.model, sim.state
    F = sim.force[nodes].copy()
    scale = np.abs(F).max()

    def contact_energy(i, k, h):
        s = state.copy()
        s.pos[i, k] += h
        return Simulation(model, s, dt="auto", accept_initial_overlap=True).energies()["contact_elastic"]

    grad = np.array([[(contact_energy(i, k, eps) - contact_energy(i, k, -eps)) / (2 * eps) for k in range(3)]
                     for i in nodes])
    return np.abs(F + grad).max() / scale, np.abs(sim.torque[nodes]).max() / (0.1 * scale)


@pytest.mark.parametrize("name, points, pos, quat, clip", _clip_configs()[3:], ids=[c[0] for c in _clip_configs()[3:]])
def test_clipped_edge_edge_contact_on_a_partly_held_pfacet_is_the_exact_gradient(name, points, pos, quat, clip):
    """The three configurations above where the deformable rock's own pfacet plane clips the box's
    edge, with the node that the plane is laid through (the plane edge's first node) held: the
    other rock nodes' contact forces are still −∂E/∂x and carry no torque. A pfacet with a held
    node but free others does not move rigidly, so the plane's share is the forces on its nodes,
    not the rigid couple (which leaves force errors up to 4.8e-5 of |F| here)."""
    sim = _rock_on_box(points, pos, quat, rigid=False)
    c = sim.contacts
    t = c.touching()
    n_rock = len(build_particle(points, 2500.0, 0.02).node_positions)
    first_rock = sim.model.n_nodes - n_rock
    edge_nodes = c.topology.edge_nodes
    rock_body = c.topology.node_body[first_rock:].max()
    held = set()           # the first node of each rock edge whose pfacet's plane clips the box's edge
    for row in t[c.cand[t, CAND_KIND] == EE]:
        if c.cand[row, CAND_BODY_A] == rock_body and c.geo[row, GEO_CLIP_B] >= 0:
            held.add(int(edge_nodes[c.cand[row, CAND_FEATURE_A], 0]))
        if c.cand[row, CAND_BODY_B] == rock_body and c.geo[row, GEO_CLIP_A] >= 0:
            held.add(int(edge_nodes[c.cand[row, CAND_FEATURE_B], 0]))
    assert held and all(i >= first_rock for i in held)
    model = sim.model
    model.node_fixed[list(held)] = FIX_TRANSLATION | FIX_ROTATION
    sim = Simulation(model, sim.state, dt="auto", accept_initial_overlap=True)
    free = np.array([i for i in range(first_rock, model.n_nodes) if i not in held])
    force_error, torque = _contact_force_error(sim, free)
    assert force_error < 1e-7 and torque < 1e-12, (force_error, torque)


def test_prefetch_hint_compiles_to_a_prefetch_and_changes_nothing():
    """prism.contact.prefetch: the kernel's cache hint compiles for 1-D and 2-D rows, read and write,
    leaves the values alone, and is a prefetch instruction on x86."""
    import platform

    from numba import njit

    from prism.contact.prefetch import prefetch

    @njit
    def row_sums(a, b):
        s = 0.0
        for i in range(a.shape[0]):
            prefetch(a, i, False)
            prefetch(b, i, True)
            s += a[i, 0] + b[i]
            b[i] = s
        return s

    a = np.arange(12.0).reshape(6, 2)
    b = np.ones(6)
    assert row_sums(a, b) == pytest.approx(sum(a[:, 0]) + 6)
    np.testing.assert_array_equal(b, np.cumsum(a[:, 0] + 1))
    if platform.machine() in ("x86_64", "AMD64"):
        asm = row_sums.inspect_asm(row_sums.signatures[0])
        # (a write hint is prefetchw where the CPU has it, else a plain prefetch)
        assert sum("prefetch" in line for line in asm.splitlines()) >= 2


def _point_triangle_distance(p, a, b, c):
    """Distance of point p from triangle abc (nearest point on the plane if its projection is
    inside, else on the nearest edge)."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    q = p - np.dot(p - a, n) * n
    inside = all(np.dot(np.cross(y - x, q - x), n) >= 0.0 for x, y in ((a, b), (b, c), (c, a)))
    if inside:
        return abs(np.dot(p - a, n))
    best = np.inf
    for x, y in ((a, b), (b, c), (c, a)):
        t = np.clip(np.dot(p - x, y - x) / np.dot(y - x, y - x), 0.0, 1.0)
        best = min(best, np.linalg.norm(p - (x + t * (y - x))))
    return best


@pytest.mark.parametrize("fold", [2e-3, -2e-3], ids=["ridge", "valley"])
def test_sphere_across_the_folded_diagonal_of_a_deformed_face(fold):
    """A deformable cube's top face with one corner raised (ridge) or lowered (valley) by 2 mm: its
    two pfacets fold along the diagonal. A sphere node swept across the diagonal at a fixed height
    touches the face with the energy ½kn(R − d)², d its distance from the nearer pfacet (computed
    here independently), and that energy is continuous across the fold (one contact throughout)."""
    sb = SceneBuilder()
    m = sb.add_material(Material("s", young=1e9, density=2000.0))
    part = build_particle(cube_points(0.2), 2000.0, 0.01)
    sb.add_particle(part, m, position=(0.0, 0.0, 0.0))
    s = sb.add_node((0.0, 0.0, 0.16 - 5e-4), 0.05, m)
    model, state = sb.build()
    sim = Simulation(model, state, dt=1e-6, accept_initial_overlap=True)
    t = sim.contacts.topology
    top = np.flatnonzero(np.isclose(state.pos[:, 2], 0.1) & (t.node_body >= 0) & (np.arange(model.n_nodes) != s))
    diag = [e for e in np.flatnonzero(t.edge_flat) if set(t.edge_nodes[e]) <= set(top)]
    assert len(diag) == 1 and len(top) == 4
    ends = t.edge_nodes[diag[0]]
    corner = [i for i in top if i not in ends][0]
    base = state.pos.copy()
    base[corner, 2] += fold
    tris = [f for f in range(t.n_faces) if set(t.face_nodes[f]) <= set(top)]
    assert len(tris) == 2
    mid = 0.5 * (base[ends[0]] + base[ends[1]])
    across = base[corner] - mid
    across[2] = 0.0
    across /= np.linalg.norm(across)
    R = 0.05 + 0.01
    energies, expected = [], []
    for x in np.linspace(-0.01, 0.01, 81):
        p = mid + x * across
        p[2] = 0.1 + R - 5e-4
        sim.state.pos[:] = base
        sim.state.pos[s] = p
        sim.contacts.refresh(sim.state.pos, sim.state.quat)
        sim.update_forces()
        rows = [c for c in sim.contacts.touching() if s in sim.contacts.nodes[c]]
        assert len(rows) == 1, x
        energies.append(sim.energies()["contact_elastic"])
        d = min(_point_triangle_distance(p, *base[t.face_nodes[f]]) for f in tris)
        expected.append(0.5 * sim.contacts.kn[rows[0]] * (R - d) ** 2)
    energies, expected = np.array(energies), np.array(expected)
    assert np.allclose(energies, expected, rtol=1e-9, atol=0.0)
    # continuous: neighbouring samples differ by no more than the slope allows
    assert np.abs(np.diff(energies)).max() < 3.0 * np.abs(np.diff(expected)).max() + 1e-15
