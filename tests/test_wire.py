"""Elastic–plastic wire bonds: force–strain law, unloading, cycles, rupture, energy, momentum, I/O.

The reference for every force is the analytic bilinear law with linear isotropic hardening; on a
monotonic segment its exact solution is the one-step return mapping, which ``ref_segment`` applies.
"""
import dataclasses

import numpy as np
import pytest

from prism.bonds import BREAK_RUPTURE, wire_bond_parameters
from prism.model import GABION_WIRE, Material, WireMaterial
from prism.builder import SceneBuilder
from prism.simulation import Simulation

STEEL = Material("steel", young=2e11, poisson=0.3, density=7850.0)
R = 1.35e-3          # 2.7 mm gabion mesh wire
L = 0.05             # segment length [m]
AREA = np.pi * R ** 2
AXIS = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])   # wire direction (not along x)


def wire(n_nodes=2, v=0.0, free=False, wire_material=GABION_WIRE, **bond_kw):
    """A straight wire along AXIS: node 0 fixed, the last node at imposed velocity ``v`` along AXIS;
    the interior nodes are free (``free=True`` frees the ends too). Bonds get ``wire_material``."""
    sb = SceneBuilder()
    m = sb.add_material(STEEL)
    for k in range(n_nodes):
        end = k in (0, n_nodes - 1) and not free
        sb.add_node(k * L * AXIS, R, m, fixed=end,
                    velocity=(v * AXIS if k == n_nodes - 1 and not free else (0.0, 0.0, 0.0)))
    for k in range(n_nodes - 1):
        sb.add_bond(k, k + 1, wire=wire_material, **bond_kw)
    return sb.build()


def elongation(sim, b=0):
    i, j = sim.model.bond_nodes[b]
    return np.linalg.norm(sim.state.pos[j] - sim.state.pos[i]) - sim.model.bond_length0[b]


def trace(sim, n_steps, b=0):
    """(u, N) of bond b after each of n_steps steps."""
    u, N = np.empty(n_steps), np.empty(n_steps)
    for k in range(n_steps):
        sim.run(n_steps=1, chunk=1)
        u[k], N[k] = elongation(sim, b), sim.state.bond_axial_force[b]
    return u, N


def ref_segment(u_end, up, kappa, kn, ny, hm):
    """Exact state (N, u_p, κ) after a monotonic segment ending at elongation u_end."""
    ntr = kn * (u_end - up)
    y = ny + hm * kappa
    if abs(ntr) <= y:
        return ntr, up, kappa
    dk = (abs(ntr) - y) / (kn + hm)
    up += np.sign(ntr) * dk
    return kn * (u_end - up), up, kappa + dk


def params(model, b=0):
    kn, L0 = model.bond_kn[b], model.bond_length0[b]
    return kn, model.bond_yield_force[b], model.bond_hardening[b] / L0


def kinematic_sim(v, steps_per_yield=200, **kw):
    """Both ends driven (node 0 at rest): the elongation is exactly v·t, no inertia."""
    model, state = wire(2, v=v, **kw)
    kn, ny, hm = params(model)
    dt = GABION_WIRE.yield_stress / STEEL.young * L / v / steps_per_yield
    return Simulation(model, state, dt=dt), kn, ny, hm


# ----------------------------------------------------------------------------- parameters
def test_gabion_defaults_and_wire_parameters():
    assert GABION_WIRE == WireMaterial()
    w = GABION_WIRE
    assert (w.yield_stress, w.rupture_strain) == (280e6, 0.10)
    # the bilinear curve reaches the EN 10223-3 minimum tensile strength at the rupture strain
    E = 200e9
    assert w.yield_stress + w.tangent_modulus * (w.rupture_strain - w.yield_stress / E) == pytest.approx(350e6, rel=1e-14)
    kn = E * AREA / L
    ny, H, er = wire_bond_parameters(w, R, kn, L)
    assert ny == pytest.approx(280e6 * AREA, rel=1e-15) and er == 0.10
    hm = H / L                                         # slope after yield = A·E_t/L
    assert kn * hm / (kn + hm) == pytest.approx(AREA * w.tangent_modulus / L, rel=1e-13)


def test_bad_plastic_input_raises():
    sb = SceneBuilder()
    m = sb.add_material(STEEL)
    i, j = sb.add_node([0, 0, 0], R, m), sb.add_node([L, 0, 0], R, m)
    for kw, msg in ((dict(yield_force=-1.0), "yield_force"), (dict(yield_force=0.0), "yield_force"),
                    (dict(yield_force=np.nan), "yield_force"), (dict(hardening=-1.0), "hardening"),
                    (dict(hardening=np.inf), "hardening"), (dict(rupture_strain=0.0), "rupture_strain"),
                    (dict(rupture_strain=-0.1), "rupture_strain"), (dict(wire="steel"), "WireMaterial")):
        with pytest.raises(ValueError, match=msg):
            sb.add_bond(i, j, **kw)
    for kw, msg in ((dict(yield_stress=-1.0), "yield_stress"), (dict(tangent_modulus=-1.0), "tangent_modulus"),
                    (dict(rupture_strain=0.0), "rupture_strain")):
        with pytest.raises(ValueError, match=msg):
            WireMaterial(**{**dataclasses.asdict(GABION_WIRE), "name": "bad", **kw})
    with pytest.raises(ValueError, match="tensile_strength"):
        WireMaterial.bilinear("bad", 300e6, 200e6, 0.1, 2e11)
    sb.add_bond(i, j, wire=WireMaterial("stiff", 280e6, 3e11, 0.1))      # E_t above E
    with pytest.raises(ValueError, match="tangent_modulus"):
        sb.build()
    model, _ = wire(2)
    model.bond_yield_force[0] = -5.0
    with pytest.raises(ValueError, match="bond_yield_force"):
        model.validate()


# ----------------------------------------------------------------------------- (a) monotonic tension, rupture
def test_tension_follows_the_bilinear_curve_and_ruptures_at_the_rupture_strain():
    v = 0.5
    sim, kn, ny, hm = kinematic_sim(v)
    er = sim.model.bond_rupture_strain[0]
    t_rupture = er * L / v
    n = int(np.ceil(t_rupture / sim.dt)) + 5
    u, N = trace(sim, n)
    intact = u < er * L
    uy = ny / kn
    kt = kn * hm / (kn + hm)
    ref = np.where(u <= uy, kn * u, ny + kt * (u - uy))
    assert np.abs(N[intact] - ref[intact]).max() < 1e-9 * ny
    # the three branches are all sampled: elastic slope kn, yield at N_y, hardening slope A·E_t/L
    assert intact[u < uy].sum() > 100 and intact[u > 2 * uy].sum() > 100
    el = u < 0.9 * uy
    assert np.polyfit(u[el], N[el], 1)[0] == pytest.approx(kn, rel=1e-9)
    pl = intact & (u > 1.1 * uy)
    assert np.polyfit(u[pl], N[pl], 1)[0] == pytest.approx(AREA * GABION_WIRE.tangent_modulus / L, rel=1e-9)
    # stress at rupture: the wire's tensile strength (E = 200 GPa here)
    assert N[intact][-1] / AREA == pytest.approx(350e6, rel=1e-3)
    # rupture: mode 4, at the first step whose strain reaches ε_r, then no force at all
    assert sim.state.bond_broken[0] == 1
    t_break, mode = sim.break_log[0]
    assert mode == BREAK_RUPTURE
    assert -1e-9 * sim.dt <= t_break - t_rupture < 1.000001 * sim.dt
    assert np.all(N[~intact] == 0.0) and np.abs(sim.force).max() == 0.0
    assert sim.energies()["bond_axial"] == 0.0
    # the plastic elongation stays as it was at rupture
    k = np.flatnonzero(intact)[-1]
    assert sim.state.bond_plastic_elongation[0] == pytest.approx(u[k] - N[k] / kn, rel=1e-9)
    # energy: the work of the driven end went into elastic energy, plastic work and, at rupture,
    # the released elastic energy; the discrete balance closes to round-off
    e = sim.energies()
    assert e["plastic_work"] > 0.9 * e["work_external"]
    assert e["dissipated"] > e["plastic_work"]
    assert abs(e["balance"]) < 1e-12 * e["work_external"]


def test_tension_strength_break_during_flow_releases_the_energy_and_keeps_the_last_plastic_state():
    """A driven wire bond with a tension strength between its yield force and its rupture force
    breaks by strength (mode 1) while it flows. At that evaluation it carries no force, so that
    evaluation's flow did not happen: the plastic elongation and path stay those of the last intact
    step, and the energy it held (½·N_prev·(u − u_p), as at a rupture) is dissipated: the discrete
    balance closes to round-off."""
    v = 0.5
    probe, _ = wire(2, v=v)
    ny = probe.bond_yield_force[0]
    sim, kn, ny, hm = kinematic_sim(v, strength=(1.02 * ny, np.inf, np.inf))
    u, N = trace(sim, 2000)
    assert sim.state.bond_broken[0] == 1 and sim.break_log[0, 1] == 1
    intact = N != 0.0
    k = np.flatnonzero(intact)[-1]
    assert ny < N[k] <= 1.02 * ny and np.all(N[k + 1:] == 0.0)         # broke while flowing
    up_last = u[k] - N[k] / kn
    assert sim.state.bond_plastic_elongation[0] == pytest.approx(up_last, rel=1e-9)
    assert sim.state.bond_plastic_path[0] == pytest.approx(up_last, rel=1e-9)
    e = sim.energies()
    assert e["bond_axial"] == 0.0 and e["plastic_work"] > 0.0
    assert e["dissipated"] > e["plastic_work"] + 0.5 * N[k] * (u[k] - up_last) * 0.9
    assert abs(e["balance"]) < 1e-12 * e["work_external"]


def test_elastic_bond_with_rupture_strain_only():
    v = 0.5
    sim, kn, ny, hm = kinematic_sim(v, wire_material=None, rupture_strain=1e-3)
    assert sim.model.bond_yield_force[0] == np.inf
    u, N = trace(sim, int(1e-3 * L / v / sim.dt) + 3)
    intact = u < 1e-3 * L
    np.testing.assert_allclose(N[intact], sim.model.bond_kn[0] * u[intact], rtol=1e-10)  # u from Python
    assert sim.break_log[0, 1] == BREAK_RUPTURE and np.all(sim.state.bond_plastic_path == 0.0)
    assert abs(sim.energies()["balance"]) < 1e-12 * sim.energies()["work_external"]


# ----------------------------------------------------------------------------- (b) unloading, reloading
def test_unloading_is_elastic_and_leaves_the_predicted_permanent_elongation():
    v = 0.5
    sim, kn, ny, hm = kinematic_sim(v)
    uy = ny / kn
    n1 = 1000                                   # to 5 u_y
    u, N = trace(sim, n1)
    n_end, up_ref, kap_ref = ref_segment(u[-1], 0.0, 0.0, kn, ny, hm)
    assert N[-1] == pytest.approx(n_end, rel=1e-10)
    up_pred = u[-1] - N[-1] / kn                 # permanent elongation after unloading to N = 0
    assert sim.state.bond_plastic_elongation[0] == pytest.approx(up_pred, rel=1e-10)
    assert up_pred == pytest.approx(up_ref, rel=1e-10)
    u1, N1 = u[-1], N[-1]
    sim.state.vel[1] = -v * AXIS                 # unload, through zero force into compression
    ub, Nb = trace(sim, 300)                     # back by 1.5 u_y: no reverse yield (needs 2 N1/kn)
    np.testing.assert_allclose(Nb, N1 - kn * (u1 - ub), rtol=0, atol=1e-9 * ny)
    assert Nb[-1] < 0 < Nb[0]
    assert sim.state.bond_plastic_elongation[0] == pytest.approx(up_pred, rel=1e-12)
    zero = np.flatnonzero(np.diff(np.sign(Nb)))[0]       # the force passes zero at u = u_p
    u0 = ub[zero] - Nb[zero] / kn
    assert u0 == pytest.approx(up_pred, rel=1e-9)
    # reload: elastic up to the hardened yield force N1, then the virgin monotonic curve again
    sim.state.vel[1] = v * AXIS
    ur, Nr = trace(sim, 600)
    kt = kn * hm / (kn + hm)
    ref = np.where(ur <= u1, N1 - kn * (u1 - ur), ny + kt * (ur - uy))
    np.testing.assert_allclose(Nr, ref, rtol=0, atol=1e-9 * ny)
    assert (ur > u1).sum() > 100


# ----------------------------------------------------------------------------- (c) cycles, energy
def cycle(sim, v, segments, steps):
    """Drive the end back and forth: ``segments`` monotonic segments of ``steps`` steps each."""
    us, Ns, ends = [np.array([elongation(sim)])], [np.array([sim.state.bond_axial_force[0]])], []
    j = sim.model.n_nodes - 1
    for s in range(segments):
        sim.state.vel[j] = (v if s % 2 == 0 else -v) * AXIS
        u, N = trace(sim, steps)
        us.append(u)
        Ns.append(N)
        ends.append((u[-1], sim.state.bond_plastic_elongation[0], sim.state.bond_plastic_path[0]))
    return np.concatenate(us), np.concatenate(Ns), ends


def test_cyclic_hysteresis_area_is_the_plastic_work_and_the_balance_closes():
    v = 0.5
    sim, kn, ny, hm = kinematic_sim(v)
    # start at -3 u_y is not possible from rest; go +3 u_y, then 6 segments of ±6 u_y
    u0, N0, _ = cycle(sim, v, 1, 600)
    u, N, ends = cycle(sim, v, 6, 1200)
    u = np.concatenate([u0, u[1:]])
    N = np.concatenate([N0, N[1:]])
    # state at each reversal = exact return mapping of the monotonic segment
    up = kap = 0.0
    _, up, kap = ref_segment(u0[-1], up, kap, kn, ny, hm)
    for u_end, up_sim, kap_sim in ends:
        _, up, kap = ref_segment(u_end, up, kap, kn, ny, hm)
        assert up_sim == pytest.approx(up, rel=1e-9, abs=1e-12 * L)
        assert kap_sim == pytest.approx(kap, rel=1e-9)
    assert N.min() < -ny and N.max() > ny                   # yielded both ways
    kap = sim.state.bond_plastic_path[0]
    assert abs(N[-1]) == pytest.approx(ny + hm * kap, rel=1e-12)   # on the hardened yield surface
    assert hm * kap > 0.05 * ny                             # hardened by more than 5 % (9.7 %)
    e = sim.energies()
    area = np.sum(0.5 * (N[1:] + N[:-1]) * np.diff(u))    # ∫ N du along the loading path
    ue = 0.5 * N[-1] ** 2 / kn
    wp = e["plastic_work"]
    assert area == pytest.approx(e["work_external"], rel=1e-12)
    assert area == pytest.approx(wp + ue, rel=1e-12)       # hysteresis area = plastic work (+ U_e left)
    # on the yield surface dW_p = (N_y + H κ/L) dκ: W_p = N_y κ + ½ (H/L) κ²; the trapezoid differs
    # only in the first plastic step after each elastic stretch (7 of them)
    kap = sim.state.bond_plastic_path[0]
    assert wp == pytest.approx(ny * kap + 0.5 * hm * kap ** 2, rel=1e-5)
    assert e["plastic_work"] == sim.state.plastic_work and e["dissipated"] == pytest.approx(wp, rel=1e-15)
    assert abs(e["balance"]) < 1e-12 * wp


def test_energy_balance_of_a_cycled_chain_with_inertia():
    """Six nodes, interior ones free: W_ext = U_e + W_p + KE up to the leapfrog's bounded
    Σ dt²|F|²/(8m) term; the balance holds that term (energies()["leapfrog_term"]) and closes to
    round-off, and without it strays by up to 1e-6 of the plastic work."""
    v = 0.2
    model, state = wire(6, v=v)
    sim = Simulation(model, state, dt="auto")
    kn, ny, hm = params(model)
    uy = ny / kn
    steps = int(round(3 * 5 * uy / (v * sim.dt)))           # ±3 u_y per bond per segment
    free = model.node_fixed == 0

    def plain_balance(s):
        f2 = (s.force[free] ** 2).sum(axis=1)
        e = s.energies()
        assert e["leapfrog_term"] == pytest.approx(-(s.dt ** 2 / 8 * f2 / model.node_mass[free]).sum(), rel=1e-12,
                                                   abs=1e-300)
        return e["balance"] - e["leapfrog_term"]

    j = model.n_nodes - 1
    worst_plain = worst_mod = 0.0
    n_max = 0.0
    for seg in range(7):
        sim.state.vel[j] = (v if seg % 2 == 0 else -v) * AXIS
        for _ in range(steps // 50):
            sim.run(n_steps=50, chunk=50)
            worst_plain = max(worst_plain, abs(plain_balance(sim)))
            worst_mod = max(worst_mod, abs(sim.energies()["balance"]))
            n_max = max(n_max, np.abs(sim.state.bond_axial_force).max())
    e = sim.energies()
    assert np.all(sim.state.bond_plastic_path > 2 * uy)
    assert e["plastic_work"] > 0.5 * e["work_external"]
    # round-off: every drift rounds the positions by ~ulp(|x|), each costing up to |N|·ulp of work
    roundoff = sim.state.step * n_max * np.spacing(np.abs(sim.state.pos).max())
    assert worst_mod < roundoff                      # measured 2.7e-10 J (6e-11 of W_p), bound 4e-9 J
    assert worst_plain < 1e-6 * e["plastic_work"]


# ----------------------------------------------------------------------------- (d) elastic bonds unchanged
def test_default_bonds_are_elastic_and_a_never_reached_yield_changes_nothing():
    def run(**kw):
        model, state = wire(5, v=0.0, free=True, wire_material=None, **kw)
        state.vel[:] = np.random.default_rng(4).normal(size=state.vel.shape)
        sim = Simulation(model, state, dt="auto")
        sim.run(n_steps=3000)
        return sim

    a = run()
    assert np.all(a.model.bond_yield_force == np.inf) and np.all(a.model.bond_hardening == 0)
    assert np.all(a.model.bond_rupture_strain == np.inf)
    b = run(yield_force=1e30, hardening=1e3, rupture_strain=1e3)
    for name in ("pos", "vel", "quat", "angmom", "bond_axial_force"):
        np.testing.assert_array_equal(getattr(a.state, name), getattr(b.state, name))
    for s in (a.state, b.state):
        assert np.all(s.bond_plastic_elongation == 0) and np.all(s.bond_plastic_path == 0)
        assert s.plastic_work == 0.0 and s.dissipated == 0.0
    u = np.array([elongation(a, k) for k in range(a.model.n_bonds)])
    # N = kn·u, to the round-off of u: the elongation is a difference of two nearly equal lengths,
    # which the bond kernel (fused multiply–adds, BOND_FASTMATH) and NumPy round differently by up
    # to a few units in the last place of the length
    ulp = np.spacing(a.model.bond_length0)
    assert np.all(np.abs(a.state.bond_axial_force - a.model.bond_kn * u) <= 4 * a.model.bond_kn * ulp)
    assert np.all(np.abs(a.state.bond_axial_force) > 1e3 * a.model.bond_kn * ulp)      # not vacuous


# ----------------------------------------------------------------------------- (e) momentum
def test_free_plastic_chain_conserves_momentum_and_ruptures():
    rng = np.random.default_rng(7)
    sb = SceneBuilder()
    m = sb.add_material(STEEL)
    x = np.cumsum(rng.normal(size=(8, 3)), axis=0)
    x *= L / np.linalg.norm(np.diff(x, axis=0), axis=1).mean()          # a zigzag chain in 3D
    for k in range(8):
        sb.add_node(x[k], R, m, velocity=rng.normal(scale=80.0, size=3),
                    angular_velocity=rng.normal(scale=100.0, size=3))
    brittle = WireMaterial("brittle", 280e6, 7.1e8, 0.0015)         # ruptures just after yield
    for k in range(7):
        sb.add_bond(k, k + 1, wire=GABION_WIRE if k % 2 else brittle)
    model, state = sb.build()
    sim = Simulation(model, state, dt="auto")
    P0, L0 = sim.linear_momentum(), sim.angular_momentum()
    sim.run(n_steps=20000)
    assert (sim.state.bond_plastic_path[1::2] > 0).sum() >= 2          # some gabion-wire bonds yielded
    assert sim.state.bond_broken.sum() >= 1 and np.all(sim.break_log[sim.state.bond_broken == 1, 1] == 4)
    assert np.abs(sim.linear_momentum() - P0).max() <= 1e-12 * np.abs(P0).max()
    assert np.abs(sim.angular_momentum() - L0).max() <= 1e-12 * np.abs(L0).max()


# ----------------------------------------------------------------------------- (f) I/O and resume
def test_round_trip_and_bit_identical_resume(tmp_path):
    from prism.io import TrajectoryWriter, load_model, load_state, read_trajectory

    def scene():
        model, state = wire(6, v=0.0)
        model.node_fixed[-1] = 1 | 2
        state.vel[-1] = 0.3 * AXIS
        return model, state

    model, state = scene()
    dt = Simulation(model, state.copy()).dt
    n = 4 * int(round(2 * 5 * GABION_WIRE.yield_stress / 2e11 * L / (0.3 * dt) / 4))   # ~2 u_y per bond
    ref = Simulation(model, state.copy(), dt=dt)
    ref.run(n_steps=2 * n)
    path = tmp_path / "wire.h5"
    first = Simulation(model, state.copy(), dt=dt)
    with TrajectoryWriter(path, model, dt=dt, frame_every=n // 4) as w:
        first.run(n_steps=n, writer=w, frame_every=n // 4)
    assert np.all(first.state.bond_plastic_path > 0)                   # yielding when saved
    loaded_model, loaded = load_model(path), load_state(path)
    for f in dataclasses.fields(type(model)):
        a, b = getattr(loaded_model, f.name), getattr(model, f.name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b, err_msg=f.name)
    for f in dataclasses.fields(type(loaded)):
        a, b = getattr(loaded, f.name), getattr(first.state, f.name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b and type(a) is type(b), f.name
    traj = read_trajectory(path)
    assert traj.frames["bond_plastic_path"].shape == (5, model.n_bonds)
    assert "plastic_work" in traj.energy
    resumed = Simulation(loaded_model, loaded, dt=dt)
    with TrajectoryWriter(path, loaded_model, dt=dt, frame_every=n // 4, mode="a") as w:
        resumed.run(n_steps=n, writer=w, frame_every=n // 4)
    for f in dataclasses.fields(type(loaded)):
        a, b = getattr(resumed.state, f.name), getattr(ref.state, f.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name
    assert ref.state.bond_plastic_path.min() > first.state.bond_plastic_path.max()


def test_a_resumed_run_keeps_the_break_log(tmp_path):
    """The time and mode of every bond failure are part of the state (``State.bond_break_log``,
    ``Simulation.break_log``) and of every trajectory frame: a run resumed from its last frame knows
    when and how its bonds broke, and goes on to the same log as the run it continues (bonds
    rupturing one after the other in a driven wire); a frame from before a break has it as NaN."""
    from prism.io import TrajectoryWriter, load_state, read_trajectory
    brittle = WireMaterial("brittle", 280e6, 7.1e8, 0.0015)

    def scene():
        model, state = wire(5, v=5.0, wire_material=brittle)
        return model, state

    model, state = scene()
    whole = Simulation(model, state, dt="auto")
    dt = whole.dt
    whole.run(n_steps=200)
    model, state = scene()
    first = Simulation(model, state, dt=dt)
    path = tmp_path / "run.h5"
    with TrajectoryWriter(path, model, dt=dt, frame_every=10, xdmf=False) as w:
        first.run(n_steps=70, writer=w, frame_every=10)
    # some bonds broke before the split, some after (the test would not see the log otherwise)
    assert 1 <= first.state.bond_broken.sum() < whole.state.bond_broken.sum()
    saved = load_state(path)
    np.testing.assert_array_equal(saved.bond_break_log, first.break_log)
    rest = Simulation(model, saved, dt=dt)
    rest.run(n_steps=130)
    np.testing.assert_array_equal(rest.break_log, whole.break_log)
    np.testing.assert_array_equal(rest.state.pos, whole.state.pos)
    frames = read_trajectory(path).frames
    assert frames["bond_break_log"].shape == (8, 4, 2)
    broke = np.isfinite(whole.break_log[:, 0])
    for k, t in enumerate(frames["time"]):
        gone = broke & (whole.break_log[:, 0] <= t)
        np.testing.assert_array_equal(frames["bond_break_log"][k][gone], whole.break_log[gone])
        assert np.all(np.isnan(frames["bond_break_log"][k][~gone]))


def test_files_without_plasticity_load_as_elastic(tmp_path):
    import h5py
    from prism.io import TrajectoryWriter, load_model, load_state
    model, state = wire(3, v=0.1)
    path = tmp_path / "old.h5"
    with TrajectoryWriter(path, model, dt=1e-6, xdmf=False) as w:
        w.write_frame(state)
    with h5py.File(path, "r+") as f:                      # what a file from before plasticity holds
        for name in ("bond_yield_force", "bond_hardening", "bond_rupture_strain"):
            del f["model"][name]
        for name in ("plastic_work", "bond_plastic_elongation", "bond_plastic_path", "bond_axial_force",
                     "bond_break_log"):
            del f["frames"][name]
    m, s = load_model(path), load_state(path)
    assert np.all(m.bond_yield_force == np.inf) and np.all(m.bond_rupture_strain == np.inf)
    assert s.plastic_work == 0.0 and s.bond_plastic_path.shape == (2,)
    assert s.bond_break_log.shape == (2, 2) and np.all(np.isnan(s.bond_break_log))    # not logged
    s.bond_break_log[1] = (2e-6, 4.0)
    with TrajectoryWriter(path, m, dt=1e-6, xdmf=False, mode="a") as w:   # appending creates them
        w.write_frame(s)
    assert load_state(path).bond_axial_force.shape == (2,)
    np.testing.assert_array_equal(load_state(path).bond_break_log, s.bond_break_log)
    assert np.all(np.isnan(load_state(path, frame=0).bond_break_log))      # the older frame: NaN
