"""Dynamics core: bonds, integrators, loads, time step, energy, conservation, torque scene."""
import numpy as np
import pytest
from scipy.special import ellipk

from prism.bonds import default_bond_stiffness
from prism.geometry import build_particle, random_rock_points
from prism.geometry.rotation import quat_from_axis_angle, quat_mul, quat_to_matrix
from prism.model import Material
from prism.builder import SceneBuilder
from prism.scenes.torque import build_torque_scene, run_torque, theory_omega
from prism.simulation import Simulation, SimulationUnstable, TimeStepTooLarge

STEEL = Material("steel", young=2e11, poisson=0.3, density=7900.0)


def two_nodes(mass_i=2.0, mass_j=3.0, inertia_j=None, fixed_i=False, L=0.5, r=0.01, **k):
    sb = SceneBuilder()
    mat = sb.add_material(STEEL)
    i = sb.add_node([0, 0, 0], r, mat, mass=mass_i, fixed=fixed_i)
    j = sb.add_node([L, 0, 0], r, mat, mass=mass_j,
                    inertia=None if inertia_j is None else [inertia_j] * 3)
    sb.add_bond(i, j, **k)
    return sb.build()


def measured_frequency(signal, dt):
    """Angular frequency from the mean spacing of upward zero crossings (linear interpolation)."""
    s = signal - signal.mean()
    idx = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    t = (idx + s[idx] / (s[idx] - s[idx + 1])) * dt
    return 2 * np.pi / np.mean(np.diff(t))


def sample(sim, n_samples, every, fn):
    out = []
    for _ in range(n_samples):
        sim.run(n_steps=every, chunk=every)
        out.append(fn(sim))
    return np.array(out)


# ----------------------------------------------------------------------------- single bonds
def test_bond_stiffness_defaults_are_yades_without_shear_scaling():
    E, nu, r, L = 2e11, 0.3, 0.005, 0.1
    kn, ks, kr, ktw = default_bond_stiffness(E, nu, r, L)
    I = np.pi * r ** 4 / 4
    assert kn == pytest.approx(E * np.pi * r ** 2 / L, rel=1e-15)
    assert ks == pytest.approx(12 * E * I / L ** 3, rel=1e-15)
    assert kr == pytest.approx(E * I / L, rel=1e-15)
    assert ktw == pytest.approx(E / (2 * (1 + nu)) * np.pi * r ** 4 / 2 / L, rel=1e-15)


def test_axial_oscillation_frequency():
    model, state = two_nodes(mass_i=2.0, mass_j=3.0)
    state.vel[1, 0] = 1e-3
    state.vel[0, 0] = -1.5e-3            # zero total momentum
    mu = 2.0 * 3.0 / 5.0
    omega = np.sqrt(model.bond_kn[0] / mu)
    dt = 0.01 / omega
    sim = Simulation(model, state, dt=dt)
    x = sample(sim, 4000, 1, lambda s: s.state.pos[1, 0] - s.state.pos[0, 0])
    assert measured_frequency(x, dt) == pytest.approx(omega, rel=5e-3)
    assert measured_frequency(x, dt) == pytest.approx(omega, rel=1e-4)   # leapfrog error (ωdt)²/24


@pytest.mark.parametrize("mode", ["twist", "bend"])
def test_rotational_oscillation_frequencies(mode):
    # node i fixed; j free to rotate; for bending the shear spring is off so that √(kr/I) is exact
    model, state = two_nodes(fixed_i=True, inertia_j=1e-4, ks=0.0 if mode == "bend" else None)
    axis = [1, 0, 0] if mode == "twist" else [0, 0, 1]
    state.angmom[1] = 1e-4 * 1e-2 * np.array(axis)
    k = model.bond_ktw[0] if mode == "twist" else model.bond_kr[0]
    omega = np.sqrt(k / 1e-4)
    dt = 0.01 / omega
    model.node_fixed[1] = 1          # translation of j held too, so only its rotation moves
    sim = Simulation(model, state, dt=dt)
    a = sample(sim, 4000, 1, lambda s: s.state.angmom[1] @ axis)
    assert measured_frequency(a, dt) == pytest.approx(omega, rel=5e-3)
    assert measured_frequency(a, dt) == pytest.approx(omega, rel=1e-4)


def test_bond_forces_equal_opposite_and_moment_free():
    rng = np.random.default_rng(1)
    for _ in range(20):
        model, state = two_nodes(mass_i=1.0, mass_j=1.0, inertia_j=0.01)
        state.pos[1] += rng.normal(scale=0.02, size=3)
        for n in (0, 1):
            q = quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.3))
            state.quat[n] = quat_mul(q, state.quat[n])
        sim = Simulation(model, state, dt=1e-9, force_dt=True)
        F, T = sim.force, sim.torque
        np.testing.assert_allclose(F[0], -F[1], rtol=0, atol=1e-12 * np.abs(F).max())
        moment = np.cross(state.pos, F).sum(axis=0) + T.sum(axis=0)
        scale = np.abs(np.cross(state.pos, F)).max() + np.abs(T).max()
        assert np.abs(moment).max() < 1e-12 * scale
        assert np.all(sim.bond_energy[:4] > 0)


def test_rigid_motion_of_a_bond_gives_no_force():
    model, state = two_nodes(mass_i=1.0, mass_j=1.0, inertia_j=0.01)
    q = quat_from_axis_angle([1, 2, 3], 1.1)
    R = quat_to_matrix(q)
    state.pos[:] = state.pos @ R.T + [5.0, -2.0, 1.0]
    state.quat[:] = quat_mul(q, state.quat)
    sim = Simulation(model, state, dt=1e-9, force_dt=True)
    assert np.abs(sim.force).max() < 1e-3 and np.abs(sim.torque).max() < 1e-4  # kn·1e-16 m noise
    assert sim.bond_energy.sum() < 1e-20


def test_bond_breaks_at_its_tension_limit():
    model, state = two_nodes(strength=(1e4, np.inf, np.inf))
    state.vel[1, 0] = 1.0                 # peak force kn·v/ω ≈ 1.26e4 N > 1e4 N
    sim = Simulation(model, state, dt="auto")
    sim.run(n_steps=2000)
    assert sim.state.bond_broken[0] == 1
    t_break, mode = sim.break_log[0]
    assert mode == 1
    # it broke within one step of the analytic time: stretch kn·u = 1e4 N in free oscillation
    mu = 2.0 * 3.0 / 5.0
    omega = np.sqrt(model.bond_kn[0] / mu)
    v_rel = 1.0
    t_exact = np.arcsin(1e4 / model.bond_kn[0] * omega / v_rel) / omega
    assert abs(t_break - t_exact) <= 1.01 * sim.dt
    assert np.abs(sim.force).max() == 0.0


def test_a_bond_broken_by_its_strength_releases_the_energy_it_held():
    """A free two-node bond stretched past its tension strength (dt = 1/100 of the critical one, so
    that the leapfrog's energy oscillation is small): the energy it held at the break, ½·N_prev·u
    (the trapezoidal work of the leapfrog, as at a rupture), is counted as dissipated, so the energy
    balance after the break closes to round-off (without it, it would be short by the whole
    dissipated amount: 0.40 J of the 1.5 J kinetic energy here)."""
    model, state = two_nodes(strength=(1e4, np.inf, np.inf))
    state.vel[1, 0] = 1.0
    crit = Simulation(model, state.copy(), dt="auto").critical.dt_crit
    sim = Simulation(model, state, dt=crit / 100)
    sim.run(n_steps=2000)
    assert sim.state.bond_broken[0] == 1 and sim.break_log[0, 1] == 1
    e = sim.energies()
    assert e["bond_elastic"] == 0.0 and 0.2 * 1.5 < e["dissipated"] < 0.5 * 1.5
    assert abs(e["balance"]) < 1e-10 * e["dissipated"]


def rock_cluster(n=8, seed=0, speed=20.0, spacing=0.45, rigid=(), loads=(), **scene):
    """n deformable random rocks (sieve 0.2 m, 8-14 vertices) in a row, apart, thrown together
    (neighbours approach at speed·spacing), spinning; the rocks numbered in ``rigid`` rigid.
    ``loads``: (node, force) pairs, each for the first 10 ms; ``scene``: SceneBuilder arguments."""
    rng = np.random.default_rng(seed)
    sb = SceneBuilder(**scene)
    mat = sb.add_material(Material("rock", young=1e9, density=2500.0, friction_angle=np.radians(30)))
    for k in range(n):
        pts = random_rock_points(int(rng.integers(1 << 30)), n_points=int(rng.integers(8, 15)), sieve=0.2)
        x = np.array([spacing * k, 0.02 * (k % 2), 0.0])
        sb.add_particle(build_particle(pts, 2500.0, 0.02, vertex_mass_fraction=0.1), mat, position=x,
                        velocity=speed * (0.5 * spacing * (n - 1) - x[0]) * np.array([1.0, 0, 0]) + rng.normal(size=3),
                        angular_velocity=rng.normal(scale=5, size=3), rigid=k in rigid)
    for node, force in loads:
        sb.add_load(node, force, 0.0, 0.01)
    return sb.build()


def run_on_threads(sim, threads, n_steps):
    """Run ``n_steps`` on ``threads`` of Numba's threads, 100 at a time; returns the most touching
    contacts seen at the ends of those runs."""
    import numba
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    touching = 0
    try:
        for _ in range(n_steps // 100):
            sim.run(n_steps=100)
            touching = max(touching, sim.bond_energy[5])
    finally:
        numba.set_num_threads(before)
    return touching


def test_bond_chunk_split_ranges_share_no_node():
    """The bond ranges run concurrently only where no node has bonds in two of them: boundaries
    between particles, the nearest to equal lengths; none where one connected chain is numbered
    across (then one range)."""
    from prism.parallel import bond_chunk_split
    model, _ = rock_cluster(n=7, seed=4)
    bonds = model.bond_nodes
    ends = np.cumsum(np.bincount(model.node_particle[bonds[:, 0]]))      # each particle's last bond + 1
    for c in (1, 2, 3, 5, 7, 20):
        split = bond_chunk_split(bonds, c)
        assert split[0] == 0 and split[-1] == len(bonds) and np.all(np.diff(split) > 0)
        assert len(split) - 1 == min(c, 7)
        assert set(split[1:-1]) <= set(ends)
        owner = np.full(model.n_nodes, -1)
        for k in range(len(split) - 1):
            nodes = np.unique(bonds[split[k]:split[k + 1]])
            assert np.all(owner[nodes] == -1)                                # no node in two ranges
            owner[nodes] = k
        # each boundary is the particle end nearest to its equal share
        for k, s in enumerate(split[1:-1], start=1):
            want = len(bonds) * k / (len(split) - 1) if len(split) - 1 == c else None
            if want is not None:
                assert abs(s - want) == np.abs(ends[:-1] - want).min()
    chain = np.array([[i, i + 1] for i in range(10)] + [[0, 10]])            # a ring: no boundary
    np.testing.assert_array_equal(bond_chunk_split(chain, 4), [0, len(chain)])
    np.testing.assert_array_equal(bond_chunk_split(np.zeros((0, 2), int), 3), [0, 0])
    with pytest.raises(ValueError, match="positive integer"):
        bond_chunk_split(bonds, 0)


def test_bonds_in_parallel_ranges_give_the_serial_forces_to_the_bit():
    """bond_forces_in_chunks (3 ranges between particles, and 4 equal ranges cutting through them,
    whose shared nodes' terms are deferred and added after the ranges in bond order; as many
    threads as Numba has) against the serial kernel on a deformed cluster where bonds yield
    plastically, break by strength and rupture: the same forces, torques, broken flags, break log
    and plastic state to the bit; energies and dissipation (summed per range) to round-off."""
    from prism.bonds import BondArrays, bond_forces, bond_forces_in_chunks, bond_work
    from prism.parallel import bond_chunk_split
    rng = np.random.default_rng(7)
    model, state = rock_cluster(n=9, seed=1)
    nb = model.n_bonds
    pos = state.pos + rng.normal(scale=2e-3, size=state.pos.shape)
    quat = np.array([quat_mul(quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.05)), q)
                     for q in state.quat])
    kn = model.bond_kn
    strength = np.full((nb, 3), np.inf)
    pick = rng.random(nb) < 0.2
    strength[pick, 0] = 0.5 * kn[pick] * 1e-3                                # some break in tension
    yield_force = np.where(rng.random(nb) < 0.5, 0.3 * kn * 1e-3, np.inf)    # half of them yield
    hardening = np.full(nb, 1e5)
    rupture = np.where(rng.random(nb) < 0.1, 1e-3, np.inf)
    results = []
    split = bond_chunk_split(model.bond_nodes, 3)
    assert len(split) == 4
    # and 4 ranges of equal length, cutting through particles: their shared nodes' terms deferred
    cut = (nb * np.arange(5)) // 4
    assert not np.isin(cut[1:-1], split).any()
    for parallel in (False, True, "cut"):
        force, torque = np.zeros((model.n_nodes, 3)), np.zeros((model.n_nodes, 3))
        energy, acc = np.zeros(6), np.zeros(3)
        broken = np.zeros(nb, np.uint8)
        log = np.full((nb, 2), np.nan)
        u_p, kappa, axial = np.zeros(nb), np.zeros(nb), 0.1 * kn * 1e-3
        bonds = BondArrays(model.bond_nodes, kn, model.bond_ks, model.bond_kr, model.bond_ktw, model.bond_length0,
                           model.bond_attach, model.bond_rot0, strength, yield_force, hardening, rupture, broken, log,
                           u_p, kappa, axial)
        if parallel:
            w = bond_work(model.bond_nodes, cut if parallel == "cut" else split)
            assert (len(w.defer_list) > 0) == (parallel == "cut")
            n_broken = bond_forces_in_chunks(cut if parallel == "cut" else split, bonds, w, pos, quat, force, torque,
                                             energy, 0.25, acc)
        else:
            n_broken = bond_forces(bonds, bond_work(model.bond_nodes, [0, nb]), pos, quat, force, torque, energy,
                                   0.25, acc)
        results.append((n_broken, force, torque, broken, log, u_p, kappa, axial, energy, acc))
    s = results[0]
    assert 0 < s[0] < nb // 2
    assert np.count_nonzero(s[5]) > 10 and set(np.unique(s[4][:, 1][s[3] == 1])) == {1.0, 4.0}
    for p in results[1:]:
        assert s[0] == p[0]
        for a, b in zip(s[1:8], p[1:8]):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_allclose(p[8], s[8], rtol=1e-13, atol=0)
        np.testing.assert_allclose(p[9], s[9], rtol=1e-13, atol=0)
    assert s[9][1] > 0 and s[9][2] > 0


def test_bonds_in_parallel_ranges_leave_the_trajectory_unchanged():
    """A colliding cluster of deformable rocks run with its bonds in 3 parallel ranges (the
    threshold lowered) and serially: the same trajectory to the bit on 1 thread and on 2, the same
    energy balance to round-off; total momentum conserved."""
    import numba
    runs = []
    for chunks, threads in ((1, 1), (3, 1), (3, min(2, numba.config.NUMBA_NUM_THREADS))):
        model, state = rock_cluster(n=6, seed=2)
        sim = Simulation(model, state, dt="auto")
        sim.parallel_min_bonds = 0
        sim.bond_chunks = chunks
        p0 = sim.linear_momentum()
        touching = run_on_threads(sim, threads, 3000)
        assert len(sim._bond_chunk_args()[0]) == chunks + 1
        assert touching >= 5 and sim.energies()["bond_elastic"] > 100.0          # they collided
        np.testing.assert_allclose(sim.linear_momentum(), p0, rtol=0, atol=1e-10 * np.abs(p0).max())
        runs.append(sim)
    ref = runs[0]
    for sim in runs[1:]:
        for name in ("pos", "vel", "angmom", "quat"):
            np.testing.assert_array_equal(getattr(sim.state, name), getattr(ref.state, name))
        np.testing.assert_allclose(sim.bond_energy[:4], ref.bond_energy[:4], rtol=1e-12)
        assert abs(sim.energies()["balance"] - ref.energies()["balance"]) <= 1e-12 * ref.energies()["total"]
    assert runs[1].bond_energy[4] == runs[2].bond_energy[4]


def test_node_chunk_split_keeps_rigid_bodies_whole():
    from prism.parallel import node_chunk_split
    model, _ = rock_cluster(n=7, seed=4, rigid=(1, 2, 5))
    m = model.node_master
    for c in (1, 2, 3, 4, 9):
        split = node_chunk_split(m, c)
        assert split[0] == 0 and split[-1] == model.n_nodes and np.all(np.diff(split) > 0)
        assert len(split) - 1 == c or (c == 9 and len(split) - 1 >= 6)   # two wanted bounds, one body end
        where = np.searchsorted(split, np.arange(model.n_nodes), side="right")
        slaves = np.flatnonzero(m >= 0)
        assert len(slaves) > 20 and np.all(where[slaves] == where[m[slaves]])
    free = node_chunk_split(np.full(10, -1), 3)
    np.testing.assert_array_equal(free, [0, 3, 7, 10])          # nearest to 10/3 and 20/3 (ties low)


def test_node_chunk_split_keeps_contact_bodies_whole_and_gives_their_ranges():
    from prism.parallel import body_ranges, node_chunk_split
    node_body = np.repeat([0, 1, 2, 3], [3, 5, 2, 2])           # 12 nodes, bodies of 3, 5, 2, 2
    split = node_chunk_split(np.full(12, -1), 2, node_body)
    np.testing.assert_array_equal(split, [0, 8, 12])             # 6 is inside body 1: the nearest end
    np.testing.assert_array_equal(body_ranges(split, node_body, 4), [0, 2, 4])
    # bodies without nodes (4, 5) and nodes without a body (-1) fall into the ranges around them
    nb = np.array([0, 0, -1, 1, 1, 3, 3, -1, 6, 6])
    split = node_chunk_split(np.full(10, -1), 3, nb)
    np.testing.assert_array_equal(split, [0, 3, 7, 10])
    np.testing.assert_array_equal(body_ranges(split, nb, 8), [0, 1, 6, 8])
    # one range, or bodies numbered against their nodes' order: the prologue runs serially
    np.testing.assert_array_equal(body_ranges([0, 10], nb, 8), [0, 8])
    np.testing.assert_array_equal(body_ranges([0, 2, 4], np.array([1, 1, 0, 0]), 2), [0, 2])
    # a body split across ranges (a split made without node_body): serial
    np.testing.assert_array_equal(body_ranges([0, 6, 12], node_body, 4), [0, 4])
    model, state = rock_cluster(n=7, seed=4, rigid=(1, 2, 5))
    sim = Simulation(model, state, dt="auto")
    sim.parallel_min_nodes = 0
    sim.node_chunks = 3
    split, _, bodies = sim._node_chunk_args()
    assert len(split) == 4 and len(bodies) == 4
    nbody = sim.contacts.topology.node_body
    where = np.searchsorted(split, np.arange(model.n_nodes), side="right")
    body_where = np.searchsorted(bodies, nbody, side="right")
    on = nbody >= 0
    np.testing.assert_array_equal(where[on], body_where[on])    # each node's body in its node range


@pytest.mark.parametrize("contact_chunks", [1, 3])
def test_node_loops_in_parallel_ranges_leave_the_trajectory_unchanged(contact_chunks):
    """Rigid and deformable rocks colliding under gravity with local damping and loads on a rigid
    surface node and a deformable node, the step's node loops in 3 parallel ranges (threshold
    lowered) against serially: the same trajectory to the bit on 1 thread and on 2; the work and
    dissipation, summed per range, to round-off; the same without loads (the kick and the surface
    nodes' update fused per range). In the node ranges also run the contact kernel's prologue and
    the rigid reduction, and with the contact kernel in 3 chunks (threshold lowered; in every run,
    so the sums' order is the same) the chunks' buffers are added there."""
    import numba
    probe, _ = rock_cluster(n=5, seed=3, rigid=(0, 3))
    rigid_surface = int(np.flatnonzero(probe.node_master >= 0)[-1])
    deformable = int(np.flatnonzero((probe.node_particle == 2))[0])
    for loads in ([(rigid_surface, (0.0, 300.0, 50.0)), (deformable, (-200.0, 0.0, 100.0))], []):
        runs = []
        for chunks, threads in ((1, 1), (3, 1), (3, min(2, numba.config.NUMBA_NUM_THREADS))):
            model, state = rock_cluster(n=5, seed=3, rigid=(0, 3), loads=loads, gravity=(0, 0, -9.81),
                                        local_damping=0.1)
            sim = Simulation(model, state, dt="auto")
            sim.parallel_min_nodes = 0
            sim.node_chunks = chunks
            sim.contacts.parallel_min_candidates = 0
            sim.contacts.chunks = contact_chunks
            touching = run_on_threads(sim, threads, 2500)
            split, _, bodies = sim._node_chunk_args()
            assert len(split) == len(bodies) == chunks + 1
            assert len(sim.contacts.chunk_acc) == contact_chunks
            assert touching >= 3
            runs.append(sim)
        ref = runs[0]
        e_ref = ref.energies()
        assert e_ref["dissipated"] > 1.0 and (abs(e_ref["work_external"]) > 1.0) == bool(loads)
        for sim in runs[1:]:
            for name in ("pos", "vel", "angmom", "quat"):
                np.testing.assert_array_equal(getattr(sim.state, name), getattr(ref.state, name))
            assert sim.contacts.refreshes == ref.contacts.refreshes > 1     # the margin test per range
            e = sim.energies()
            for k in ("work_external", "dissipated", "balance"):
                assert abs(e[k] - e_ref[k]) <= 1e-12 * e_ref["total"] + 1e-12 * abs(e_ref[k])


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
@pytest.mark.parametrize("setting", ["bond_chunks", "node_chunks"])
def test_bond_and_node_chunks_must_be_positive_integers(setting, bad):
    model, state = rock_cluster(n=2)
    sim = Simulation(model, state, dt="auto")
    setattr(sim, setting, bad)
    with pytest.raises(ValueError, match=f"{setting} must be a positive integer"):
        sim.run(n_steps=1)


# ----------------------------------------------------------------------------- free rigid rotation
def single_aspherical(I, omega_body, q=(1.0, 0, 0, 0)):
    sb = SceneBuilder()
    mat = sb.add_material(STEEL)
    sb.add_node([0, 0, 0], 0.1, mat, mass=1.0, inertia=I, quaternion=q,
                angular_velocity=quat_to_matrix(np.asarray(q) / np.linalg.norm(q)) @ omega_body)
    return sb.build()


def test_free_asymmetric_body_conserves_angular_momentum_and_energy():
    """1e5+ steps of torque-free rotation: L to 1e-12, |q| = 1, energy error bounded (no drift)."""
    I = np.array([1.0, 2.0, 3.0])
    model, state = single_aspherical(I, [0.3, 1.0, 0.2], q=quat_from_axis_angle([1, 1, 0], 0.4))
    sim = Simulation(model, state, dt=1e-3)
    L0 = state.angmom[0].copy()
    E0 = sim.energies()["kinetic_rotational"]
    E = sample(sim, 2000, 100, lambda s: s.energies()["kinetic_rotational"])
    np.testing.assert_allclose(sim.state.angmom[0], L0, rtol=1e-12, atol=0)
    err = (E - E0) / E0
    assert np.abs(err).max() < 1e-7                 # second-order error at ω·dt = 1e-3
    # no secular drift: the error band in the last quarter is that of the first quarter
    q = len(err) // 4
    assert np.abs(err[-q:]).max() < 1.2 * np.abs(err[:q]).max()
    assert abs(err[-q:].mean()) < 1.2 * abs(err[:q]).max()
    assert abs(np.linalg.norm(sim.state.quat[0]) - 1) < 1e-14


def test_dzhanibekov_flip_period():
    I = np.array([1.0, 2.0, 3.0])
    w0 = np.array([1e-3, 1.0, 1e-3])          # near the intermediate axis
    model, state = single_aspherical(I, w0)
    L2 = np.sum((I * w0) ** 2)
    E2 = np.sum(I * w0 ** 2)                  # 2E
    I1, I2, I3 = I if L2 > E2 * I[1] else I[::-1]
    lam = np.sqrt(abs((I3 - I2) * (L2 - E2 * I1) / (I1 * I2 * I3)))
    m = (I2 - I1) * (E2 * I3 - L2) / ((I3 - I2) * (L2 - E2 * I1))
    period = 4 * ellipk(m) / lam
    dt = 2e-3
    sim = Simulation(model, state, dt=dt)

    def omega2(s):
        R = quat_to_matrix(s.state.quat[0])
        return (R.T @ s.state.angmom[0])[1] / I[1]
    every = 5
    w2 = sample(sim, int(2.5 * period / (every * dt)), every, omega2)
    s = np.sign(w2)
    down = np.flatnonzero((s[:-1] > 0) & (s[1:] <= 0))
    assert len(down) >= 2
    measured = np.mean(np.diff(down)) * every * dt
    assert measured == pytest.approx(period, rel=0.01)


# ----------------------------------------------------------------------------- loads, gravity, constraints
@pytest.mark.parametrize("dt", [1e-5, 3.3e-5, 7.77e-5])
def test_load_impulse_is_exact_for_any_dt(dt):
    sb = SceneBuilder()
    mat = sb.add_material(STEEL)
    n = sb.add_node([0, 0, 0], 0.1, mat, mass=2.0)
    sb.add_load(n, [3.0, -1.0, 0.5], 1.234e-4, 1.234e-4 + 1e-3)
    model, state = sb.build()
    sim = Simulation(model, state, dt=dt)
    sim.run(duration=3e-3)
    np.testing.assert_allclose(sim.state.vel[0], np.array([3.0, -1.0, 0.5]) * 1e-3 / 2.0, rtol=1e-12)
    e = sim.energies()
    assert e["work_external"] == pytest.approx(e["kinetic_translational"], rel=1e-12)


def test_free_fall_is_exact_and_fixed_and_imposed_nodes_obey():
    sb = SceneBuilder(gravity=(0, 0, -9.81))
    mat = sb.add_material(STEEL)
    sb.add_node([0, 0, 10], 0.1, mat, mass=1.0)
    sb.add_node([1, 0, 0], 0.1, mat, mass=1.0, fixed=True)
    sb.add_node([2, 0, 0], 0.1, mat, mass=1.0, fixed=True, velocity=(0.5, 0, 0))
    model, state = sb.build()
    sim = Simulation(model, state, dt=1e-3, contacts=False)    # far apart: a scene without contacts
    assert sim.contacts is None
    sim.run(duration=1.0)
    t = sim.state.time
    assert t == pytest.approx(1.0)
    assert sim.state.pos[0, 2] == pytest.approx(10 - 0.5 * 9.81 * t ** 2, rel=1e-12)
    assert sim.state.vel[0, 2] == pytest.approx(-9.81 * t, rel=1e-12)
    np.testing.assert_array_equal(sim.state.pos[1], [1, 0, 0])
    assert sim.state.pos[2, 0] == pytest.approx(2 + 0.5 * t, rel=1e-12)
    assert abs(sim.energies()["balance"]) < 1e-9


def test_local_damping_dissipation_is_accounted():
    model, state = two_nodes(mass_i=2.0, mass_j=3.0)
    model.local_damping = 0.2
    state.vel[1, 0], state.vel[0, 0] = 1e-2, -1.5e-2
    omega = np.sqrt(model.bond_kn[0] / 1.2)
    sim = Simulation(model, state, dt=0.02 / omega)
    e0 = sim.energies()
    sim.run(n_steps=20000)
    e = sim.energies()
    mech = e["kinetic_translational"] + e["bond_elastic"]
    assert mech < 1e-3 * e0["kinetic_translational"]
    assert e["dissipated"] == pytest.approx(e0["kinetic_translational"], rel=1e-2)
    assert abs(e["balance"]) < 1e-2 * e0["kinetic_translational"]


# ----------------------------------------------------------------------------- PRISM particle dynamics
def spinning_rock(seed=3):
    sb = SceneBuilder()
    mat = sb.add_material(Material("rock", young=1e10, density=2500.0))
    part = build_particle(random_rock_points(seed, sieve=0.3, elongation=0.7, flatness=0.6), 2500.0, 0.02)
    sb.add_particle(part, mat, velocity=(1, 2, 3), angular_velocity=(5.0, -20.0, 12.0))
    model, state = sb.build()
    state.vel += np.random.default_rng(seed).normal(size=state.vel.shape) * 0.05   # vibration
    return model, state


def test_spinning_vibrating_particle_conserves_momentum():
    model, state = spinning_rock()
    sim = Simulation(model, state, dt="auto")
    P0, L0 = sim.linear_momentum(), sim.angular_momentum()
    sim.run(n_steps=10000)
    assert np.abs(sim.linear_momentum() - P0).max() <= 1e-12 * np.abs(P0).max()
    assert np.abs(sim.angular_momentum() - L0).max() <= 1e-12 * np.abs(L0).max()


def test_energy_error_is_second_order_and_bounded():
    errors = []
    for f in (1.0, 0.5):
        model, state = spinning_rock()
        sim = Simulation(model, state, dt="auto")
        sim = Simulation(model, state, dt=sim.dt * f)
        ke = sim.energies()["kinetic_translational"]
        err = sample(sim, 20, int(500 / f), lambda s: abs(s.energies()["balance"]))
        errors.append(err.max() / ke)
        assert err[-5:].max() < 3 * err[:5].max()            # no secular growth
    assert errors[0] < 1e-6
    assert np.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.3)


def test_mass_scaled_bonds_allow_a_larger_step():
    part = build_particle(random_rock_points(1, sieve=0.2), 2500.0, 0.02)
    dts = {}
    kn_material = None
    for mode in ("material", "mass_scaled"):     # "material" first: its stiffnesses are the reference
        sb = SceneBuilder()
        mat = sb.add_material(Material("rock", young=1e11, density=2500.0))
        sb.add_particle(part, mat, bond_stiffness=mode)
        model, _ = sb.build()
        dts[mode] = Simulation(model, _, dt="auto").critical.dt_crit
        mu = model.node_mass[model.bond_nodes].prod(axis=1) / model.node_mass[model.bond_nodes].sum(axis=1)
        if mode == "mass_scaled":
            ratio = model.bond_kn / kn_material / (mu / mu.max())
            np.testing.assert_allclose(ratio, 1.0, rtol=1e-12)
        else:
            kn_material = model.bond_kn.copy()
    assert dts["mass_scaled"] > dts["material"]


# ----------------------------------------------------------------------------- the leapfrog's energy
def node_between_boxes():
    """A sphere node (r = 1 cm, 10.5 g) pressed 50 µm into each of two fixed boxes, moving at 1 m/s
    across them and 0.32 m/s along them, frictionless: both contacts touch throughout (amplitude
    23 µm), so its forces are linear in its position."""
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e9, density=2500.0))
    sb.add_fixed_box((0, 0, -0.05), (1.0, 1.0, 0.1), m, 0.01)
    sb.add_fixed_box((0, 0, 0.0399 + 0.05), (1.0, 1.0, 0.1), m, 0.01)
    sb.add_node((0.013, 0.021, 0.01995), 0.01, m, velocity=(0.3, 0.1, 1.0))
    return sb.build()


def test_the_balance_is_exact_for_forces_linear_in_the_positions():
    """The leapfrog conserves ½v(n−½)·M v(n+½) + U exactly where the forces are linear in the
    positions: with its leapfrog term the balance of the node between two boxes stays at round-off
    over 900 steps (measured 1.3e-14 J of 0.03 J of contact energy); the balance without the term
    swings by (ω·dt)²/4 of the contact energy (measured 7.7e-4 J)."""
    sim = Simulation(*node_between_boxes(), dt="auto", accept_initial_overlap=True)
    balance, plain, contact = [], [], []
    for _ in range(300):
        sim.run(n_steps=3)
        e = sim.energies()
        assert sim.bond_energy[5] == 2
        balance.append(e["balance"])
        plain.append(e["balance"] - e["leapfrog_term"])
        contact.append(e["contact_elastic"])
    scale = max(contact)
    assert np.abs(balance).max() <= 1e-11 * scale
    assert np.ptp(plain) > 0.01 * scale


def test_the_leapfrog_term_is_the_half_step_kinetic_energy():
    """kinetic + leapfrog term at step n is ½m·v(n−½)·v(n+½), with the half-step velocities measured
    from the positions: (x(n) − x(n−1))/dt and (x(n+1) − x(n))/dt."""
    sim = Simulation(*node_between_boxes(), dt="auto", accept_initial_overlap=True)
    mass = sim.model.node_mass[-1]
    x = [sim.state.pos[-1].copy()]
    e, term = [], []
    for _ in range(40):
        sim.run(n_steps=1)
        x.append(sim.state.pos[-1].copy())
        en = sim.energies()
        e.append(en["kinetic_translational"] + en["kinetic_rotational"] + en["leapfrog_term"])
        term.append(en["leapfrog_term"])
    x = np.array(x)
    v_half = np.diff(x, axis=0) / sim.dt
    measured = 0.5 * mass * np.einsum("ij,ij->i", v_half[:-1], v_half[1:])
    np.testing.assert_allclose(np.array(e[:-1]), measured, rtol=1e-8)
    assert np.abs(term).max() > 1e-5 * max(e)        # the comparison sees the term


# ----------------------------------------------------------------------------- time step and blow-ups
def test_dt_above_critical_is_refused_with_both_numbers():
    model, state, _ = build_torque_scene()
    crit = Simulation(model, state).critical.dt_crit
    with pytest.raises(TimeStepTooLarge, match=f"{2 * crit:.4g}.*{crit:.4g}"):
        Simulation(model, state, dt=2 * crit)


def test_critical_estimate_is_stable_and_forced_large_dt_is_caught():
    model, state = spinning_rock()
    sim = Simulation(model, state.copy(), dt="auto")
    crit = sim.critical.dt_crit
    stable = Simulation(model, state.copy(), dt=0.999 * crit)
    stable.run(n_steps=20000)
    assert abs(stable.energies()["balance"]) < 1e-2 * stable.energies()["kinetic_translational"]
    bad = Simulation(model, state.copy(), dt=5 * crit, force_dt=True)
    with pytest.raises(SimulationUnstable, match=r"unstable at step \d+ .* at node \d+") as exc:
        bad.run(n_steps=20000, chunk=500)
    assert exc.value.step > 0 and exc.value.node >= 0
    # the state was rolled back to a finite chunk boundary
    assert np.all(np.isfinite(bad.state.pos)) and bad.state.step % 500 == 0
    assert bad.state.step < exc.value.step


# ----------------------------------------------------------------------------- torque test
def test_torque_scene_matches_theory():
    omega = theory_omega()
    assert omega == pytest.approx(0.848528137, rel=1e-9)
    r = run_torque(dt=1e-6, duration=1e-3, sample_steps=200)
    assert r["omega_body_relative_error"] < 1e-5
    assert abs(r["off_axis_omega_body"][0]) < 1e-9 and abs(r["off_axis_omega_body"][1]) < 1e-9
    assert np.abs(r["linear_momentum_kgms"]).max() < 1e-9
    r_auto = run_torque(dt="auto", duration=1e-3, sample_steps=200)
    assert r_auto["dt"] > 1e-6 and r_auto["omega_body_relative_error"] < 1e-5


def test_torque_trajectory_converges_second_order():
    angles, omegas = [], []
    for dt in (1e-6, 5e-7, 2.5e-7):
        model, state, info = build_torque_scene()
        sim = Simulation(model, state, dt=dt)
        sim.run(duration=5e-4)
        q = sim.state.quat[info["centroid_node"]]
        angles.append(2 * np.arctan2(q[3], q[0]))
        omegas.append(sim.body_angular_velocity()[2])
    d = np.abs(np.diff(angles))
    assert np.log2(d[0] / d[1]) == pytest.approx(2.0, abs=0.2)
    # the body's ω does not depend on dt (impulse exact): differences at round-off level
    assert np.ptp(omegas) < 1e-9 * omegas[0]


def test_torque_scene_cli_json(capsys):
    import json
    from prism.scenes.torque import main
    assert main(["--json", "--duration", "2e-4", "--dt", "1e-6"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["steps"] == 200 and r["omega_theory"] == pytest.approx(0.848528137, rel=1e-9)
    assert main(["--dt", "1", "--quiet"]) == 2
    assert "exceeds the critical time step" in capsys.readouterr().err


def test_first_run_notice_only_while_the_kernels_are_not_cached(tmp_path, capsys):
    """The scenes announce on stderr that a first run compiles for minutes: only when the time loop
    and the contact kernel are missing from Numba's cache (an empty NUMBA_CACHE_DIR in a child
    process), not once they have run here, and never with --quiet."""
    import os
    import subprocess
    import sys
    from prism.scenes._cli import announce_compile, kernels_cached
    model, state, _ = build_torque_scene()
    Simulation(model, state, dt=1e-6).run(n_steps=2)       # compiles (and caches) both kernels
    assert kernels_cached() is True
    announce_compile(False)
    assert "compiling" not in capsys.readouterr().err
    child = ("from prism.scenes._cli import announce_compile, kernels_cached; print(kernels_cached()); "
             "announce_compile(True); announce_compile(False)")
    cold = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    assert cold.returncode == 0, cold.stderr
    assert cold.stdout.split() == ["False"]
    assert cold.stderr.count("compiling the Numba kernels") == 1


# ----------------------------------------------------------------------------- HDF5 output and resume
def test_resume_from_file_gives_the_uninterrupted_trajectory(tmp_path):
    from prism.io import TrajectoryWriter, load_model, load_state, read_trajectory
    model, state, _ = build_torque_scene()
    ref = Simulation(model, state.copy(), dt=1e-6)
    ref.run(n_steps=400)
    path = tmp_path / "run.h5"
    first = Simulation(model, state.copy(), dt=1e-6)
    with TrajectoryWriter(path, model, dt=1e-6, frame_every=50, scene="torque") as w:
        first.run(n_steps=200, writer=w, frame_every=50)
    traj = read_trajectory(path)
    assert traj.n_frames == 5 and traj.frames["step"].tolist() == [0, 50, 100, 150, 200]
    np.testing.assert_array_equal(traj.frames["pos"][-1], first.state.pos)
    resumed = Simulation(load_model(path), load_state(path), dt=1e-6)
    with TrajectoryWriter(path, resumed.model, dt=1e-6, frame_every=50, mode="a") as w:
        resumed.run(n_steps=200, writer=w, frame_every=50)
    for name in ("pos", "vel", "quat", "angmom"):
        np.testing.assert_array_equal(getattr(resumed.state, name), getattr(ref.state, name))
    assert resumed.state.step == 400 and resumed.state.time == pytest.approx(4e-4)
    assert resumed.state.work_external == pytest.approx(ref.state.work_external, rel=1e-14)
    assert read_trajectory(path).n_frames == 9


def test_blow_up_writes_no_garbage_frames(tmp_path):
    from prism.io import TrajectoryWriter, read_trajectory
    model, state = spinning_rock()
    crit = Simulation(model, state.copy()).critical.dt_crit
    sim = Simulation(model, state.copy(), dt=5 * crit, force_dt=True)
    path = tmp_path / "bad.h5"
    with TrajectoryWriter(path, model, dt=sim.dt, frame_every=20) as w:
        with pytest.raises(SimulationUnstable):
            sim.run(n_steps=100000, writer=w, frame_every=20)
    traj = read_trajectory(path)
    assert traj.n_frames >= 1
    assert np.all(np.isfinite(traj.frames["pos"])) and np.all(np.isfinite(traj.frames["vel"]))
    assert traj.frames["step"][-1] <= sim.state.step
