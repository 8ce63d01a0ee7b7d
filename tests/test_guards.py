"""Physics guards: the speed-aware time step, the core-crossing detector, the start-overlap check and
the blow-up guard's reference (docs/checks.md, "Physics guards")."""
import numpy as np
import pytest

from prism.scenes.settling import settling_scene
from prism.geometry import build_particle, cube_points
from prism.integrate.timestep import SPEED_FRACTION
from prism.model import Material
from prism.builder import SceneBuilder
from prism.simulation import ApproachTooFast, InitialOverlap, Simulation, SimulationUnstable

SIDE = 0.2          # the thrown cube [m]
SPEED = 100.0       # [m/s]


def thrown_cube(speed=SPEED, rigid=True, radius=0.01, young=1e9, gap=1e-3, height=None):
    """A 0.2 m cube (20 kg) thrown straight down at ``speed`` onto a fixed 1 × 1 × 0.5 m box whose top
    is z = 0, its lowest surface ``gap`` above it (or its centre at ``height``), restitution 1."""
    sb = SceneBuilder(gravity=(0, 0, -9.81))
    mat = sb.add_material(Material("rock", young=young, density=2500.0, restitution=1.0))
    sb.add_fixed_box((0, 0, -0.25), (1.0, 1.0, 0.5), mat, radius)
    part = build_particle(cube_points(SIDE), 2500.0, radius)
    z = SIDE / 2 + 2 * radius + gap if height is None else height
    sb.add_particle(part, mat, position=(0, 0, z), velocity=(0, 0, -speed), rigid=rigid)
    return sb.build()


def cube_motion(sim):
    nodes = sim.model.particle_node_indices(0)
    m = sim.model.node_mass[nodes]
    return sim.centre_of_mass(nodes)[2], float((m * sim.state.vel[nodes, 2]).sum() / m.sum())


# ----------------------------------------------------------------------------- 1. fast impacts
def test_fast_impact_runs_at_a_speed_limited_dt_with_a_correct_energy_balance():
    """A rigid cube at 100 m/s with contacts stiff enough to stop it within its rounding (r = 3 cm,
    E = 1e10 Pa, 4 contacts counted per particle): the critical estimate allows 5.4e-5 s, in which
    the cube travels 5.4 mm; dt="auto" limits it to SPEED_FRACTION·r/v. The cube bounces back at
    100 m/s (restitution 1), the balance within 1 % of its kinetic energy."""
    model, state = thrown_cube(rigid=True, radius=0.03, young=1e10)
    sim = Simulation(model, state, dt="auto", rigid_contacts=4)
    assert sim.dt_limit == "speed" and sim.dt < 0.8 * sim.critical.dt_crit
    assert sim.dt == pytest.approx(SPEED_FRACTION * 0.03 / SPEED, rel=1e-9)
    ke0 = sim.energies()["kinetic_translational"]
    sim.run(duration=2e-3)
    z, vz = cube_motion(sim)
    assert vz > 0.99 * SPEED and z > SIDE / 2
    assert abs(sim.energies()["balance"]) <= 0.01 * ke0
    assert sim.dt_limit == "speed"                   # re-estimated at the refreshes: still moving fast


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
def test_fast_impact_of_a_stiff_cube_bounces_back_with_a_correct_balance(rigid):
    """r = 3 cm, E = 1e10 Pa: the approach check's limit is 627 m/s; the rigid cube and the
    deformable one bounce back at above 99 m/s, the balance within 1 % of the kinetic energy."""
    model, state = thrown_cube(rigid=rigid, radius=0.03, young=1e10)
    sim = Simulation(model, state, dt="auto", rigid_contacts=4)
    ke0 = sim.energies()["kinetic_translational"]
    sim.run(duration=2e-3)
    z, vz = cube_motion(sim)
    assert vz > 0.99 * SPEED and z > SIDE / 2
    assert abs(sim.energies()["balance"]) <= 0.01 * ke0


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
@pytest.mark.parametrize("speed", [100.0, 1e4])
def test_fast_impact_that_would_cross_the_cores_is_refused_before_it_starts(rigid, speed):
    """r = 1 cm, E = 1e9 Pa (kn = 1e7 N/m): even with all 8 corners on the ground, each carrying an
    eighth of the 17.8 kg cube, the contacts stop at most 0.018 m·√(kn / 2.22 kg) = 38 m/s within
    0.9 of the rounding; run unchecked at 100 m/s, the cube ends below the ground, or embedded, with
    up to 6 × its energy. Simulation(...) refuses it naming the pair, the speed and the limit;
    allow_core_crossing=True builds it."""
    model, state = thrown_cube(speed=speed, rigid=rigid)
    with pytest.raises(ApproachTooFast, match=r"body 1 \(particle 0\) and body 0 \(nodes 0…7, fixed\) "
                                              r"approach each other at") as exc:
        Simulation(model, state.copy(), dt="auto")
    assert exc.value.bodies == (1, 0) and exc.value.speed == pytest.approx(speed, rel=1e-9)
    kn, share = 1e9 * 0.01, float(model.node_mass[model.particle_node_indices(0)].sum()) / 8
    assert exc.value.limit == pytest.approx(0.9 * 0.02 * np.sqrt(kn / share), rel=1e-9)
    Simulation(model, state.copy(), dt="auto", allow_core_crossing=True)


def test_fast_impact_below_the_approach_limit_that_crosses_the_cores_stops_the_run():
    """30 m/s, under the approach limit of 38 m/s (8 corners), but a cube lands on 4: its
    overlap would reach 30 m/s·√(17.8 kg / 4 kn) = 20 mm > 18 mm. The detector stops the run naming
    the box and the cube, the state rolled back to before the crossing."""
    model, state = thrown_cube(speed=30.0, rigid=True)
    sim = Simulation(model, state, dt="auto")
    with pytest.raises(SimulationUnstable, match=r"cores of body 0 \(nodes 0…7, fixed\) and body 1 "
                                                 r"\(particle 0\) cross") as exc:
        sim.run(duration=5e-3)
    assert exc.value.quantity == "core crossing"
    z, vz = cube_motion(sim)
    assert vz < 0 and z > 0.0                        # rolled back to before the crossing


def test_core_crossing_is_reported_at_a_given_dt_and_can_be_allowed():
    """At a given dt (the critical-limited one, 2.7 mm per step at 30 m/s) the speed limit does not
    apply, the crossing detector still reports; allow_core_crossing=True lets the run go on."""
    model, state = thrown_cube(speed=30.0)
    dt = Simulation(model, state.copy(), dt="auto").critical.dt_crit * 0.8
    sim = Simulation(model, state.copy(), dt=dt)
    assert sim.dt == dt and sim.dt_limit == "given"
    with pytest.raises(SimulationUnstable, match="cross"):
        sim.run(duration=5e-3)
    sim = Simulation(model, state.copy(), dt=dt, allow_core_crossing=True)
    sim.run(duration=5e-3)
    assert sim.state.step == int(round(5e-3 / dt))


# ----------------------------------------------------------------------------- 2. starting overlaps
def cube_on_ground(depth, rigid=True, height=None):
    """A cube at rest ``depth`` into the top of a fixed box (or with its centre at ``height``)."""
    return thrown_cube(speed=0.0, rigid=rigid, radius=0.01, young=1e9, gap=-depth, height=height)


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "deformable"])
def test_a_scene_starting_with_an_overlap_is_refused_and_can_be_separated(rigid):
    """5 mm into the ground (0.5·kn·δ² per corner, 4 corners: 5e4 J, against a 0.2 m cube's
    gravity potential range of ~20 J) is refused naming the pair; accepted on purpose it launches
    the cube; separate_overlaps lifts it to within the tolerance and the scene then starts."""
    model, state = cube_on_ground(5e-3, rigid=rigid)
    with pytest.raises(InitialOverlap, match=r"worst pair is body 0 \(nodes 0…7, fixed\) and body 1 "
                                             r"\(particle 0\)") as exc:
        Simulation(model, state.copy(), dt="auto")
    assert exc.value.bodies == (0, 1) and exc.value.overlap == pytest.approx(5e-3, rel=1e-6)
    sim = Simulation(model, state.copy(), dt="auto", accept_initial_overlap=True)
    assert sim.energies()["contact_elastic"] == pytest.approx(exc.value.energy)
    passes = sim.separate_overlaps(tolerance=1e-3)
    assert 1 <= passes < 50
    z, _ = cube_motion(sim)
    assert SIDE / 2 + 2 * 0.01 * (1 - 1e-3) <= z <= SIDE / 2 + 2 * 0.01 + 1.01e-3 * 5e-3     # pushed (1 + tol)·δ
    Simulation(sim.model, sim.state.copy(), dt="auto")          # starts


def test_a_body_inside_a_fixed_box_is_refused_as_crossing_cores():
    """A cube placed with its centre inside the ground box: the cores cross."""
    model, state = cube_on_ground(0.0, height=-0.05)
    with pytest.raises(InitialOverlap, match="cores cross"):
        Simulation(model, state, dt="auto")


def test_a_resting_contact_and_a_resumed_state_start():
    """A cube resting on the ground with its weight's overlap (20 kg·g / 4 corners / kn) starts; a
    state resumed from a run (step > 0) keeps its contact energy as the scene's."""
    sb_model, state = cube_on_ground(0.0)
    sim = Simulation(sb_model, state, dt="auto")
    sim.run(duration=0.05)
    assert sim.energies()["contact_elastic"] > 0
    resumed = sim.state.copy()
    Simulation(sb_model, resumed, dt="auto")
    assert resumed.step > 0


# ----------------------------------------------------------------------------- 3. missed blow-ups
@pytest.mark.parametrize("rigid, dt", [(False, 1.2e-4), (True, 4e-4), (True, 8e-4)])
def test_settling_pile_at_a_forced_unstable_dt_is_reported(rigid, dt):
    """The 64-cube settling pile at a forced dt far above its critical estimate: the kinetic energy
    grows to 2.5e10 J (deformable), cubes fall through the floor or the pile makes energy that its
    friction books as dissipated (rigid; at 4e-4 s about 150 J/s of a 945 J scene, while the pile
    seems at rest), and without the guards each run returns normally. The energy balance (energy
    made) or the core-crossing guard stops it (the rigid pile at 4e-4 s: the balance at 2.2 s)."""
    model, state = settling_scene(64, rigid=rigid)
    sim = Simulation(model, state, dt=dt, force_dt=True)
    with pytest.raises(SimulationUnstable) as exc:
        sim.run(duration=3.0)
    assert exc.value.quantity in ("energy balance", "core crossing", "energy")
    floor = -0.05 - 0.005
    free = model.node_fixed == 0
    assert sim.state.pos[free, 2].min() > floor          # nothing below the floor in the state kept


def test_the_balance_guard_runs_however_the_run_is_cut():
    """The guards run every ``check_every`` steps of the state, before the refresh test, not every
    ``check_every`` steps of one call of the time loop: the deformable pile at a forced dt, its cores
    allowed to cross (only the energy guards are left to stop it), refreshes its contacts at nearly
    every step once it blows up: checks counted in the steps of one call let it run to the end with
    a balance of 7e8 J, as they would a run in chunks of 37 steps. Both runs stop at the first
    check."""
    for chunk in (2000, 37):
        model, state = settling_scene(64, rigid=False)
        sim = Simulation(model, state, dt=1.2e-4, force_dt=True, allow_core_crossing=True)
        with pytest.raises(SimulationUnstable) as exc:
            sim.run(duration=0.5, chunk=chunk)
        assert exc.value.quantity in ("energy balance", "energy")
        assert exc.value.step == 100


# ----------------------------------------------------------------------------- 4. false alarms
def test_free_fall_at_a_tiny_dt_is_no_runaway():
    """A rigid cube falling from z = 0.5 m at dt = 1e-10 s: over 100 steps it falls 5e-16 m, its
    gravity potential changes below the round-off of m·g·z, and the guard, measuring against that
    difference, stopped it at step 100. v = g·t to round-off."""
    sb = SceneBuilder(gravity=(0, 0, -9.81))
    mat = sb.add_material(Material("rock", young=1e9, density=2500.0))
    sb.add_particle(build_particle(cube_points(SIDE), 2500.0, 0.01), mat, position=(0, 0, 0.5), rigid=True)
    model, state = sb.build()
    sim = Simulation(model, state, dt=1e-10)
    sim.run(n_steps=1000)
    _, vz = cube_motion(sim)
    assert vz == pytest.approx(-9.81 * 1e-7, rel=1e-9)


def test_tiny_rock_beside_a_boulder_is_no_runaway():
    """A 1 µm rock beside a 10 m boulder, both falling: dt="auto" is set by the rock (~1e-9 s), the
    boulder's potential changes by round-off only over the first checks, which stopped the run."""
    sb = SceneBuilder(gravity=(0, 0, -9.81))
    mat = sb.add_material(Material("rock", young=1e9, density=2500.0))
    sb.add_particle(build_particle(cube_points(10.0), 2500.0, 0.1), mat, position=(0, 0, 5.0), rigid=True)
    sb.add_particle(build_particle(cube_points(1e-6), 2500.0, 1e-7), mat, position=(5.2, 0, 5.0), rigid=True)
    model, state = sb.build()
    sim = Simulation(model, state, dt="auto")
    assert sim.dt < 1e-7
    sim.run(n_steps=500)
    assert sim.state.step == 500


# ----------------------------------------------------------------------------- resumed speed-limited runs
def test_a_resumed_speed_limited_run_is_bit_identical(tmp_path):
    """The stiff cube thrown at 100 m/s from 4 cm: dt="auto" is speed-limited and changes through the
    impact. Run in one call, in many short calls, and resumed from a frame of its trajectory in
    flight (its dt and the step of its next re-estimate are saved per frame), the trajectory is the
    same to the bit, and so is the time."""
    from prism.io import TrajectoryWriter, load_model, load_state, read_trajectory
    model, state = thrown_cube(rigid=True, radius=0.03, young=1e10, gap=0.04)
    ref = Simulation(model, state.copy(), dt="auto", rigid_contacts=4)
    assert ref.dt_limit == "speed"
    ref_dt0 = ref.dt
    n = 150
    ref.run(n_steps=n)
    dts = {ref.dt}
    pieces = Simulation(model, state.copy(), dt="auto", rigid_contacts=4)
    while pieces.state.step < n:
        pieces.run(n_steps=min(7, n - pieces.state.step))
        dts.add(pieces.dt)
    assert len(dts) > 3                                  # dt changed on the way
    path = tmp_path / "cube.h5"
    first = Simulation(model, state.copy(), dt="auto", rigid_contacts=4)
    with TrajectoryWriter(path, model, dt=first.dt, frame_every=13) as w:
        first.run(n_steps=26, writer=w)
    frames = read_trajectory(path).frames
    assert frames["dt"][0] == ref_dt0 and np.all(frames["dt_check"] > frames["step"])
    resumed = Simulation(load_model(path), load_state(path), dt="auto", rigid_contacts=4)
    resumed.run(n_steps=n - 26)
    for sim in (pieces, resumed):
        for name in ("pos", "vel", "quat", "angmom"):
            np.testing.assert_array_equal(getattr(sim.state, name), getattr(ref.state, name), err_msg=name)
        assert sim.state.time == ref.state.time and sim.dt == ref.dt
    _, vz = cube_motion(ref)
    assert vz > 0.99 * SPEED                             # bounced within the run


def test_the_refresh_time_test_of_fixed_cores_finds_every_node_inside_the_ground():
    """The test against fixed bodies' cores at a refresh re-tests only the nodes that moved as far
    as their distance to those cores: moved down into the ground box in steps of 0.7 mm to 2 cm
    inside its core and back, in jumps, and with the ground itself moved, a deformable cube's deepest node
    inside the box core (an axis-aligned box: depth = min over the axes of half-size − |x − c|) is
    the one a test of every node finds, at the same depth, and none is found while none is inside."""
    model, state = thrown_cube(speed=0.0, rigid=False, gap=2e-3)
    sim = Simulation(model, state, dt=1e-6)
    ground = np.arange(8)
    cube = model.particle_node_indices(0)
    box_c, half = np.array([0.0, 0.0, -0.25]), np.array([0.5, 0.5, 0.25])

    def expected():
        depth = (half - np.abs(sim.state.pos[cube] - box_c)).min(axis=1)
        k = int(np.argmax(depth))
        return None if depth[k] <= 0 else (int(cube[k]), float(depth[k]))

    # the cube's nodes start 22 mm above the box core (the 2 mm gap and the two 10 mm roundings)
    shifts = [-7e-4] * 60 + [7e-4] * 60 + [-0.02, 0.015, -0.03, 0.035]
    found = 0
    for dz in shifts:
        sim.state.pos[cube, 2] += dz
        got = sim._node_inside_a_fixed_core()
        want = expected()
        assert (got is None) == (want is None)
        if got is not None:
            found += 1
            assert (got[0], got[2]) == (want[0], 0) and got[3] == pytest.approx(want[1], rel=1e-12, abs=1e-15)
    assert found > 20
    sim.state.pos[ground, 2] += 0.01            # a fixed body moved: every node tested again
    sim.state.pos[cube, 2] += 0.02
    got, want = sim._node_inside_a_fixed_core(), expected()
    box_c[2] += 0.01
    want = expected()
    assert (got is None) == (want is None) and (got is None or got[0] == want[0])
