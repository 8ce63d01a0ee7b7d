"""Contact damping: a dissipative element by construction, booked as the energy it removes, stable at
the automatic time step, and giving the coefficient of restitution a material asks for
(docs/physics.md, "Contact damping")."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from prism.contact import law
from prism.geometry import build_particle, cube_points, random_rock_points
from prism.geometry.rotation import quat_from_axis_angle
from prism.model import Material
from prism.builder import SceneBuilder
from prism.integrate import timestep
from prism.integrate.timestep import DEFAULT_SAFETY
from prism.simulation import Simulation

from tests.test_stability import leading_quaternion

G = (0.0, 0.0, -9.81)


# ----------------------------------------------------------------------------- the relation
def clamped_dashpot_restitution(zeta):
    """e of x'' + 2ζx' + x = 0 from x = 0, x' = −1 until the force x + 2ζx' (no tension) reaches 0,
    integrated numerically: independent of the closed form."""
    def end(t, y):
        return y[0] + 2 * zeta * y[1] if t > 1e-9 else 1.0
    end.terminal, end.direction = True, 1
    sol = solve_ivp(lambda t, y: (y[1], -y[0] - 2 * zeta * y[1]), (0.0, 100.0), (0.0, -1.0), events=end,
                    rtol=1e-12, atol=1e-14)
    return float(sol.y_events[0][0][1])


@pytest.mark.parametrize("e", [0.05, 0.2, 0.5, 0.8, 0.99])
def test_damping_ratio_gives_the_clamped_dashpots_restitution(e):
    """ζ from the request e: the clamped dashpot, integrated, rebounds at e (1e-7; e = 0.05 is
    overdamped, ζ > 1); the relation without the clamp, ζ = −ln e/√(π² + ln² e), rebounds faster (the
    clamp ends the contact before the overlap closes)."""
    z = law.damping_ratio(e)
    assert clamped_dashpot_restitution(z) == pytest.approx(e, rel=1e-7)
    assert law.restitution_of_damping(z) == pytest.approx(e, rel=1e-12)
    z_unclamped = -np.log(e) / np.sqrt(np.pi ** 2 + np.log(e) ** 2)
    assert clamped_dashpot_restitution(z_unclamped) > e + 1e-6


def test_restitution_a_dashpot_cannot_give_is_refused():
    """e = 0 needs ζ → ∞: the engine names the material."""
    assert law.damping_ratio(1.0) == 0.0
    with pytest.raises(ValueError, match="restitution"):
        law.damping_ratio(1.5)
    sb = SceneBuilder()
    m = sb.add_material(Material("clay", young=1e9, density=2500.0, restitution=0.0))
    sb.add_fixed_box((0, 0, -0.05), (1.0, 1.0, 0.1), m, 0.01)
    sb.add_node((0.0, 0.0, 0.1), 0.01, m)
    with pytest.raises(ValueError, match="'clay'.*restitution"):
        Simulation(*sb.build())


# ----------------------------------------------------------------------------- normal impacts
def impact_scene(lead, e, young=1e9, speed=1.0, gap=5e-4):
    """A sphere node (r = 1 cm), or a rigid 0.2 m cube face- or vertex-on (the corner below the
    centre of mass), at 1 m/s straight down onto a fixed box, ``gap`` [m] above it; no gravity, no
    friction."""
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=young, density=2500.0, restitution=e))
    sb.add_fixed_box((0, 0, -0.05), (1.0, 1.0, 0.1), m, 0.01)
    if lead == "node":
        sb.add_node((0.013, 0.021, 0.02 + gap), 0.01, m, velocity=(0, 0, -speed))
        return sb.build()
    part = build_particle(cube_points(0.2), 2500.0, 0.01)
    if lead == "face":
        q, h = (1.0, 0.0, 0.0, 0.0), 0.1
    else:
        q, h = leading_quaternion("vertex", 2), 0.1 * np.sqrt(3.0)
    sb.add_particle(part, m, position=(0.013, 0.021, h + 0.02 + gap), quaternion=q, velocity=(0, 0, -speed),
                    rigid=True)
    return sb.build()


def run_through_contact(sim, max_steps=200000) -> bool:
    """Step ``sim`` one step at a time until its contacts have started and ended again; whether
    they did within ``max_steps``."""
    touched = False
    for _ in range(max_steps):
        sim.run(n_steps=1)
        n = int(sim.bond_energy[5])
        touched |= n > 0
        if touched and n == 0:
            return True
    return False


def measured_restitution(model, state, dt_factor=None):
    """Run at dt auto (``dt_factor``: at that fraction of the automatic dt at the start, fixed)
    until the contacts have ended: −v_z(after)/v_z(before) of the centre of mass, the dissipation
    booked and the kinetic energy lost."""
    dt = "auto" if dt_factor is None else dt_factor * Simulation(model, state.copy(), dt="auto").dt
    sim = Simulation(model, state, dt=dt)
    mass = model.node_mass.sum()
    v_in = sim.linear_momentum()[2] / mass
    e0 = sim.energies()
    assert run_through_contact(sim)
    e1 = sim.energies()
    lost = (e0["kinetic_translational"] + e0["kinetic_rotational"]
            - e1["kinetic_translational"] - e1["kinetic_rotational"])
    return -sim.linear_momentum()[2] / mass / v_in, e1["dissipated"], lost


#: where in a step the touch falls, as fractions of the step (the gap is 10 + phase steps of approach)
TOUCH_PHASES = (0.0, 0.25, 0.5, 0.75)


@pytest.mark.parametrize("lead", ["node", "face", "vertex"])
@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_normal_impact_rebounds_with_the_requested_restitution(lead, e):
    """A sphere node on a face, a rigid cube face-on (four corner contacts, each of effective mass
    M/4) and vertex-on (one contact under the centre of mass): e within 1 % of the request at dt
    auto wherever in a step the touch falls (TOUCH_PHASES; with the relation without the clamp and
    the effective mass M of each corner, face-on rebounds at about e/3). The node's step is the
    damped-contact bound (:func:`prism.integrate.timestep.damped_contact_dt`): at the critical
    estimate's step, 4 to 6 steps per contact, its rebound ranges from −5.0 % to +39 % of e = 0.2
    over the touch's phase. The dissipation booked is the kinetic energy lost to 0.5 % (measured
    worst over eight phases: 0.36 %, the node at e = 0.8; face 0.05 %, vertex 0.003 %; booking the
    touch and release steps' change of the spring as damper work too gives 3.1 %, 0.57 % and
    0.15 %)."""
    dt = Simulation(*impact_scene(lead, e)).dt
    for phase in TOUCH_PHASES:
        got, dissipated, lost = measured_restitution(*impact_scene(lead, e, gap=(10 + phase) * dt))
        assert got == pytest.approx(e, rel=0.01), phase
        assert dissipated == pytest.approx(lost, rel=5e-3), phase


@pytest.mark.parametrize("lead", ["node", "face", "vertex"])
def test_an_elastic_impact_rebounds_at_its_speed_wherever_the_touch_falls(lead):
    """Restitution 1, at dt auto (the critical estimate's: ω·dt ≈ 0.5 for the node): the rebound
    speed is the impact speed to round-off at eight phases of the touch in a step (measured 9e-14),
    because the spring's touch and release steps keep the leapfrog's energy continuous
    (docs/physics.md, "Touch and release"); the plain spring kδ rebounds −1.2 % to +1.6 % off
    (node), ±0.07 % (face), ±0.03 % (vertex)."""
    dt = Simulation(*impact_scene(lead, 1.0)).dt
    for phase in np.arange(8) / 8:
        got, _, _ = measured_restitution(*impact_scene(lead, 1.0, gap=(10 + phase) * dt))
        assert got == pytest.approx(1.0, abs=1e-11), phase


def test_the_touch_and_release_spring_solves_the_leapfrogs_energy_equation():
    """_touch_release_spring's force F at a touch (u·dt > δ) solves ½u·dt·F − ½kδ² + ½(u − F·dt/m)·dt·
    (F − kδ) = 0, at a release ½v·dt·(F − kδ) + ½(v + F·dt/m)·dt·F − ½kδ² = 0; 0 < F ≤ kδ; F tends to
    kδ where the condition ends; a contact that goes on (resting, or touching since the last step)
    keeps kδ."""
    spring = law._touch_release_spring.py_func
    k, m, dt = 1e7, 0.01, 1e-5
    for u in (0.2, 1.0, 5.0):
        for frac in (1e-3, 0.3, 0.7, 0.999):
            d = frac * u * dt
            f = spring(k, d, -u, 1.0 / m, True, None, None, None, dt)
            assert 0.0 < f <= k * d
            assert 0.5 * u * dt * f - 0.5 * k * d * d + 0.5 * (u - f * dt / m) * dt * (f - k * d) == pytest.approx(
                0.0, abs=1e-12 * k * d * d)
            f = spring(k, d, u, 1.0 / m, False, None, None, None, dt)
            assert 0.0 < f <= k * d
            assert 0.5 * u * dt * (f - k * d) + 0.5 * (u + f * dt / m) * dt * f - 0.5 * k * d * d == pytest.approx(
                0.0, abs=1e-12 * k * d * d)
        d = u * dt * (1 - 1e-9)
        assert spring(k, d, -u, 1.0 / m, True, None, None, None, dt) == pytest.approx(k * d, rel=1e-6)
        d = 1.5 * u * dt                       # touching since before the last step: not a touch
        assert spring(k, d, -u, 1.0 / m, True, None, None, None, dt) == k * d
        d = 0.5 * u * dt                       # approaching, but it touched at the last step
        assert spring(k, d, -u, 1.0 / m, False, None, None, None, dt) == k * d
    # the release ends where the overlap would not fall below 0 by the next step: δ = (v + F·dt/m)·dt
    v = 1.0
    d_end = v * dt / (1.0 - k * dt * dt / m)
    assert spring(k, d_end * (1 - 1e-9), v, 1.0 / m, False, None, None, None, dt) == pytest.approx(k * d_end,
                                                                                                  rel=1e-6)
    assert spring(k, 1e-4, 1e-3, 1.0 / m, False, None, None, None, dt) == k * 1e-4       # resting


def test_the_touch_and_release_steps_are_for_bodies_no_bond_pulls_on():
    """The touch and release steps predict a node's next velocity from the contact's own force, so
    they act only between bodies no bond pulls on: a fixed box, a sphere node and a rigid cube are
    such bodies, a deformable cube is not (with the steps the deformable collision loses 14.5 J of
    50 kJ, with the plain spring 4.4 J)."""
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e9, density=2500.0))
    sb.add_fixed_box((0, 0, -0.05), (1.0, 1.0, 0.1), m, 0.01)
    sb.add_node((0.3, 0.3, 0.1), 0.01, m)
    part = build_particle(cube_points(0.2), 2500.0, 0.01)
    sb.add_particle(part, m, position=(-0.3, 0.0, 0.2), rigid=True)
    sb.add_particle(part, m, position=(0.0, -0.3, 0.2))
    model, state = sb.build()
    sim = Simulation(model, state)
    node_body = sim.contacts.topology.node_body
    flags = [int(sim.contacts.body_unbonded[node_body[i]]) for i in (0, model.n_nodes - 1)]
    assert flags == [1, 0]                                   # the box, the deformable cube
    assert sim.contacts.body_unbonded.tolist().count(1) == 3  # and the node and the rigid cube


def node_pair(e, gap=1e-3):
    """Two equal sphere nodes (r = 1 cm) meeting head-on at 0.5 m/s each, ``gap`` [m] apart."""
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e9, density=2500.0, restitution=e))
    sb.add_node((0.0, 0.0, 0.0), 0.01, m, velocity=(0.5, 0, 0))
    sb.add_node((0.02 + gap, 0.0, 0.0), 0.01, m, velocity=(-0.5, 0, 0))
    return sb.build()


@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_two_free_nodes_rebound_with_the_requested_restitution(e):
    """Two sphere nodes head-on: their relative speed after / before is e within 1 % at dt auto
    wherever in a step the touch falls; the damped-contact step takes the pair's reduced mass
    (with each node's own mass, e = 0.5 rebounds up to 1.54 % off with the plain spring). Measured
    over eight phases: 0.24, 0.69, 0.74 % at e = 0.2, 0.5, 0.8."""
    dt = Simulation(*node_pair(e)).dt
    for phase in TOUCH_PHASES:
        sim = Simulation(*node_pair(e, gap=(10 + phase) * dt))
        assert run_through_contact(sim)
        v = sim.state.vel
        assert (v[1, 0] - v[0, 0]) / 1.0 == pytest.approx(e, rel=0.01), phase


def test_a_free_nodes_damped_contact_sets_the_automatic_step():
    """dt="auto" of a sphere node on a damped face is DAMPED_CONTACT_RESOLUTION·(√(1 + ζ²) − ζ)/ω,
    ω = √(kn/m) (kn = 2·E·r·E·r/(E·r + E·r) = E·r for two equal surfaces), and says so; of two
    such nodes, ω = √(2kn/m) (the reduced mass m/2); with e = 1 or a rigid cube it is the critical
    estimate's."""
    model, state = impact_scene("node", 0.2)
    sim = Simulation(model, state)
    zeta = law.damping_ratio(0.2)
    omega = np.sqrt(1e9 * 0.01 / model.node_mass[-1])
    expected = timestep.DAMPED_CONTACT_RESOLUTION * (np.sqrt(1.0 + zeta ** 2) - zeta) / omega
    assert sim.dt == pytest.approx(expected, rel=1e-12) and sim.dt_limit == "damped contact"
    assert sim.dt < 0.5 * sim.critical.dt_crit
    pair_model, pair_state = node_pair(0.2)              # two free nodes: the reduced mass
    expected = timestep.DAMPED_CONTACT_RESOLUTION * (np.sqrt(1.0 + zeta ** 2) - zeta) / (omega * np.sqrt(2.0))
    assert Simulation(pair_model, pair_state).dt == pytest.approx(expected, rel=1e-12)
    for lead, e in (("node", 1.0), ("face", 0.2)):
        sim = Simulation(*impact_scene(lead, e))
        assert sim.dt_damped_contact == np.inf
        assert sim.dt == pytest.approx(DEFAULT_SAFETY * sim.critical.dt_crit, rel=1e-12)
        assert sim.dt_limit == "critical"


@pytest.mark.parametrize("lead", ["node", "face", "vertex"])
def test_restitution_converges_as_dt_falls(lead):
    """e = 0.2 (ζ = 0.73, the hardest of the three) at 1/2, 1/4 and 1/8 of the automatic dt: the
    damper's first step carries the share of its impulse that falls after the touch, so the
    rebound converges to the request as dt falls instead of swinging with the touch's phase in the
    step (docs/physics.md, "Contact damping"). Measured: node −0.07, −0.01, −0.01 %; face −0.06,
    −0.02, −0.00 %; vertex −0.02, −0.01, −0.00 % (within 0.1 %)."""
    for factor in (0.5, 0.25, 0.125):
        got, _, _ = measured_restitution(*impact_scene(lead, 0.2), dt_factor=factor)
        assert got == pytest.approx(0.2, rel=0.001), factor


# ----------------------------------------------------------------------------- scenes
def rock_stack(e=0.5, young=1e9, rigid=(False, False, False), friction=0.0):
    """Three rocks (seed 0, 0.15 m sieve) stacked 0.3 m apart above a fixed box, under gravity."""
    sb = SceneBuilder(gravity=G)
    m = sb.add_material(Material("rock", young=young, density=2500.0, restitution=e,
                                 friction_angle=np.radians(friction)))
    sb.add_fixed_box((0, 0, -0.05), (2.0, 2.0, 0.1), m, 0.01)
    part = build_particle(random_rock_points(seed=0, sieve=0.15, elongation=0.8, flatness=0.6), 2500.0, 0.01)
    for k, r in enumerate(rigid):
        sb.add_particle(part, m, position=(0.0, 0.0, 0.2 + 0.3 * k), rigid=r)
    return sb.build()


def mechanical(e):
    return (e["kinetic_translational"] + e["kinetic_rotational"] + e["gravity_potential"] + e["contact_elastic"]
            + e["bond_elastic"])


def balance_history(model, state, seconds, every=0.01):
    """The energy balance at every sample, the scene's energy (kinetic, and potential above the box
    top, z = 0), the energy lost and the final energies."""
    sim = Simulation(model, state, dt="auto")
    e0 = sim.energies()
    out = []
    for _ in range(int(round(seconds / every))):
        sim.run(duration=every)
        out.append(sim.energies()["balance"])
    e1 = sim.energies()
    return np.array(out), mechanical(e0), mechanical(e0) - mechanical(e1), e1


def assert_damped_balance(hist, scale, lost, end):
    """|balance| ≤ 0.5 % of the scene's energy at every sample; the dissipation booked is the energy
    lost (to 0.5 % of the scene's energy)."""
    assert np.abs(hist).max() <= 5e-3 * scale, (hist.min() / scale, hist.max() / scale)
    assert end["dissipated"] == pytest.approx(lost, abs=5e-3 * scale)


@pytest.mark.parametrize("friction", [0.0, 30.0], ids=["frictionless", "friction"])
def test_damped_deformable_rock_stack_keeps_its_energy_balance(friction):
    """The three deformable rocks, e = 0.5, E = 1 GPa, dropped 0.3 m apart (57 J): over 1 s the
    balance stays within the bounds of assert_damped_balance. The damper acts on the core points'
    normal velocity, the one its force does work against: a damper on the contact point's velocity,
    node spins included, makes energy here (the balance rises by about 120 J before t = 0.25 s)."""
    hist, scale, lost, end = balance_history(*rock_stack(friction=friction), 1.0)
    assert_damped_balance(hist, scale, lost, end)
    assert end["dissipated"] > 0.02 * scale


MANIFOLD = ("one touching point becomes two: at t = 0.2731 s a vertex of the middle rock crosses an edge of the "
            "bottom rock's face into the face's prism, and its face–vertex contact starts at 0.117 mm of overlap "
            "(+0.069 J) while no contact ends. Before, the vertex's contact with that edge had yielded to the "
            "edge–edge crossing of the edge with one of the vertex's own edges (crossing_weight), whose closest "
            "point lies 1 % along that edge from the vertex; the crossing stays in the edge's wedge and keeps "
            "touching (0.127 mm). The balance peaks at +0.067 J = +0.12 % of the scene (measured)")


@pytest.mark.parametrize("friction", [pytest.param(0.0, marks=pytest.mark.xfail(strict=True, reason=MANIFOLD)),
                                      30.0], ids=["frictionless", "friction"])
def test_damped_deformable_rock_stack_never_gains_energy(friction):
    """The balance never rises above +0.1 % of the scene's energy at any sample (0.6 s)."""
    hist, scale, _, _ = balance_history(*rock_stack(friction=friction), 0.6)
    assert hist.max() <= 1e-3 * scale, hist.max() / scale


def test_damped_rigid_rock_stack_comes_to_rest():
    """Rigid rocks with friction: at rest after 2.5 s (kinetic energy below 0.1 % of the scene's),
    the balance within the bounds, never above +0.1 %."""
    hist, scale, lost, end = balance_history(*rock_stack(rigid=(True,) * 3, friction=30.0), 2.5, every=0.05)
    assert_damped_balance(hist, scale, lost, end)
    assert hist.max() <= 1e-3 * scale
    assert end["kinetic_translational"] + end["kinetic_rotational"] <= 1e-3 * scale


def rocks_in_a_box(n=20, e=0.5, young=1e9, friction=30.0):
    """n deformable rocks (seeds 0…n−1, 0.15 m sieve) dropped in layers of four, 0.25 m apart, into a
    fixed box 0.6 m × 0.6 m (floor and four walls), under gravity."""
    sb = SceneBuilder(gravity=G)
    m = sb.add_material(Material("rock", young=young, density=2500.0, restitution=e,
                                 friction_angle=np.radians(friction)))
    sb.add_fixed_box((0, 0, -0.05), (0.8, 0.8, 0.1), m, 0.01)
    for c, size in (((0.35, 0, 0.5), (0.1, 0.8, 1.0)), ((-0.35, 0, 0.5), (0.1, 0.8, 1.0)),
                    ((0, 0.35, 0.5), (0.6, 0.1, 1.0)), ((0, -0.35, 0.5), (0.6, 0.1, 1.0))):
        sb.add_fixed_box(c, size, m, 0.01)
    rng = np.random.default_rng(7)
    for k in range(n):
        part = build_particle(random_rock_points(seed=k, sieve=0.15, elongation=0.8, flatness=0.6), 2500.0, 0.01)
        x, y = (0.13 if k % 2 else -0.13), (0.13 if (k // 2) % 2 else -0.13)
        axis = rng.normal(size=3)
        sb.add_particle(part, m, position=(x, y, 0.15 + 0.25 * (k // 4)),
                        quaternion=quat_from_axis_angle(axis / np.linalg.norm(axis), rng.uniform(0, np.pi)))
    return sb.build()


@pytest.mark.slow
def test_damped_deformable_rocks_dropped_into_a_box_keep_their_energy_balance():
    """Twenty deformable rocks, e = 0.5, E = 1 GPa, friction 30°, dropped into a box: over 2 s the
    balance stays within the bounds of assert_damped_balance, and the rocks come to near rest (kinetic
    energy below 1 % of the scene's)."""
    hist, scale, lost, end = balance_history(*rocks_in_a_box(), 2.0, every=0.05)
    assert_damped_balance(hist, scale, lost, end)
    assert end["kinetic_translational"] + end["kinetic_rotational"] <= 1e-2 * scale


GRID = [(e, E, kind, fr) for e in (0.2, 0.5, 0.8) for E in (1e8, 1e9, 1e10, 1e11)
        for kind in ("rigid", "deformable", "mixed") for fr in (0.0, 30.0)]


@pytest.mark.slow
@pytest.mark.parametrize("e, young, kind, friction", GRID)
def test_damped_rock_stack_grid(e, young, kind, friction):
    """The stack over 1 s for e, E, rigid / deformable / mixed, with and without friction."""
    rigid = {"rigid": (True,) * 3, "deformable": (False,) * 3, "mixed": (True, False, True)}[kind]
    hist, scale, lost, end = balance_history(*rock_stack(e, young, rigid, friction), 1.0)
    assert_damped_balance(hist, scale, lost, end)
