"""Collision test (paper section 2.3.2): two deformable PRISM cubes, offset by L/4, collide.

Cube a (1000 kg, 1 m, E = 1e12 Pa, r = 0.08 m) moves at 10 m/s along x; cube b is at rest with its
centre offset by L/4 in y and its surface ``gap`` ahead of a's. No friction, gravity or damping.
The run stops once the cubes have separated (no contact for a while after the collision).

Reported: u_a, u_b (centre-of-mass velocities along x), ω_a, ω_b (each cube's L about its centre of
mass through its inertia tensor), the linear momentum error, the angular momentum about the fixed
point O (a's initial centre; paper Eq. 12; zero initially), the kinetic energy before and after and
where the difference went (internal vibration of the deformable cubes, elastic energy still stored),
the paper's figures beside them, and the wall time.

Symmetry: in the centre-of-mass frame the set-up is symmetric under a half turn about the z-axis
through the contact centre, and PRISM treats both cubes alike (the contact manifold does not depend
on how the square faces are split into triangles: face diagonals are not contact features), so both
cubes leave with the same spin. The paper's split (nearly all spin in cube b) is an asymmetry of its
Yade contact handling, not physics.

Run ``python -m prism.scenes.collision --help``.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from ..geometry import build_particle, cube_points
from ..geometry.particle import DEFAULT_VERTEX_MASS_FRACTION
from ..model import Material
from ..progress import Progress
from ..builder import SceneBuilder
from ..contact.slots import TOUCHING_CONTACTS
from ..simulation import Simulation
from ._cli import add_plot_option, announce_compile, emit, fail, number, plot_unavailable, run_errors, scene_parser

__all__ = ["build_collision_scene", "run_collision", "plot", "main", "PAPER"]

PAPER = {"u_a": 1.5426, "u_b": 8.4573, "angular_momentum_residual": 0.00086, "I_omega_b": 2084.972,
         "kinetic_energy_after": 49995.0, "dt": 1e-10}


def build_collision_scene(mass=1000.0, side=1.0, young=1e12, radius=0.08, speed=10.0, offset=0.25,
                          gap=1e-3, vertex_mass_fraction=DEFAULT_VERTEX_MASS_FRACTION, poisson=0.3,
                          rigid=False):
    """Model and state of the collision test; returns ``(model, state, info)``."""
    density = mass / side ** 3
    sb = SceneBuilder()
    mat = sb.add_material(Material("cube", young=young, poisson=poisson, density=density))
    part = build_particle(cube_points(side), density, radius, vertex_mass_fraction)
    sb.add_particle(part, mat, position=(0.0, 0.0, 0.0), velocity=(speed, 0.0, 0.0), rigid=rigid)
    sb.add_particle(part, mat, position=(side + 2 * radius + gap, offset * side, 0.0), rigid=rigid)
    model, state = sb.build()
    info = {"origin": np.zeros(3), "inertia": mass * side ** 2 / 6.0, "mass": mass, "speed": speed}
    return model, state, info


def _rigid_kinetic(sim, nodes):
    """(rigid-body kinetic energy [J], centre-of-mass velocity, angular velocity) of the node set ``nodes``."""
    m = sim.model.node_mass[nodes]
    M = m.sum()
    u = (m[:, None] * sim.state.vel[nodes]).sum(axis=0) / M
    w = sim.body_angular_velocity(nodes)
    I = sim.inertia_tensor(nodes=nodes)
    return 0.5 * M * u @ u + 0.5 * w @ I @ w, u, w


def run_collision(dt="auto", force_dt=False, output=None, frame_every=100, progress=False,
                  max_time=0.05, sample_time=2e-5, snapshot=False, **scene):
    """Run the collision test; returns a dict of results (SI units). ``progress``: True, or a
    :class:`prism.progress.Progress` (one display for the whole scene, to ``max_time``).
    ``snapshot``: the result also holds ``snapshot`` (``model`` and ``frames``: [(caption, node
    positions)] at the start, at the first contact and at the end; not JSON), which :func:`plot`
    draws."""
    model, state, info = build_collision_scene(**scene)
    sim = Simulation(model, state, dt=dt, force_dt=force_dt)
    if progress is True:
        progress = Progress(t_end=max_time, label="collision")
    start = {"P": sim.linear_momentum(), "L": sim.angular_momentum(info["origin"]),
             "ke": sim.energies()["kinetic_translational"] + sim.energies()["kinetic_rotational"]}
    writer = None
    if output:
        from ..io import TrajectoryWriter
        writer = TrajectoryWriter(output, model, dt=sim.dt, frame_every=frame_every, scene="collision",
                                  parameters={"dt": sim.dt, **scene})
    chunk = max(1, int(round(sample_time / sim.dt)))    # contacts sampled every ~20 µs
    frames = [("start", sim.state.pos.copy())] if snapshot else None
    t0 = time.perf_counter()
    try:
        contact = _run_until_separated(sim, chunk, max_time, writer, frame_every, progress, frames)
        if writer is not None:
            sim.run(n_steps=0, writer=writer)          # the end state, if not on the frame cadence
        if progress:
            progress.close(sim)
    finally:
        if writer is not None:
            writer.close()
    res = _collision_result(sim, info, start, contact, time.perf_counter() - t0, scene, output)
    if snapshot:
        frames.append((f"end, t = {1e3 * sim.state.time:.3g} ms", sim.state.pos.copy()))
        res["snapshot"] = {"model": model, "frames": frames}
    return res


def _run_until_separated(sim, chunk, max_time, writer, frame_every, progress, frames) -> dict:
    """Run ``sim`` in runs of ``chunk`` steps, each followed by a look at the touching contacts,
    until the cubes have separated (no contact for 1 ms and for as long as the contact lasted) or
    ``max_time`` [s]; ``writer``, ``frame_every``, ``progress`` as :meth:`Simulation.run`'s;
    ``frames`` (a list, or None) gets the first contact's node positions. Returns ``start``, ``end``
    (the first and last sampled times with a contact [s], None without one), ``max_contacts``
    and ``separated``."""
    started = separated = False
    t_contact = [None, None]
    max_contacts = 0
    while sim.state.time < max_time:
        sim.run(n_steps=chunk, writer=writer, frame_every=frame_every, progress=progress, final_frame=False)
        touching = int(sim.bond_energy[TOUCHING_CONTACTS])
        max_contacts = max(max_contacts, touching)
        if touching:
            if not started:
                t_contact[0] = sim.state.time
                if frames is not None:
                    frames.append((f"first contact, t = {1e3 * sim.state.time:.3g} ms", sim.state.pos.copy()))
            started = True
            t_contact[1] = sim.state.time
        elif started:
            # separated: no contact for 1 ms and for as long as the contact lasted
            quiet = sim.state.time - t_contact[1]
            if quiet >= max(1e-3, t_contact[1] - t_contact[0]):
                separated = True
                break
    return {"start": t_contact[0], "end": t_contact[1], "max_contacts": max_contacts, "separated": separated}


def _collision_result(sim, info, start, contact, wall, scene, output) -> dict:
    """The results of :func:`run_collision` from ``sim``'s end state: ``info`` of the scene,
    ``start`` (its momenta ``P``, ``L`` about the origin and kinetic energy ``ke`` at the start),
    ``contact`` (:func:`_run_until_separated`), the wall time [s], the ``scene`` parameters and the
    ``output`` path."""
    model = sim.model
    a = model.particle_node_indices(0)
    b = model.particle_node_indices(1)
    e = sim.energies()
    ke_a, ua, wa = _rigid_kinetic(sim, a)
    ke_b, ub, wb = _rigid_kinetic(sim, b)
    ke_total = e["kinetic_translational"] + e["kinetic_rotational"]
    P = sim.linear_momentum()
    L = sim.angular_momentum(info["origin"])
    P0, L0 = start["P"], start["L"]
    I = info["inertia"]
    return {
        "scene": "collision", "dt": sim.dt, "dt_critical_estimate": sim.critical.dt_crit,
        "steps": sim.state.step, "time": sim.state.time, "wall_time_s": wall,
        "steps_per_second": sim.state.step / wall, "separated": contact["separated"],
        "contact_start_s": contact["start"], "contact_end_s": contact["end"],
        "max_contacts": contact["max_contacts"],
        "u_a": float(ua[0]), "u_b": float(ub[0]), "omega_a": float(wa[2]), "omega_b": float(wb[2]),
        "I_omega_b": float(I * wb[2]),
        "linear_momentum_error_relative": float(np.linalg.norm(P - P0) / np.linalg.norm(P0)),
        "sum_u_error_relative": float(abs(ua[0] + ub[0] - info["speed"]) / info["speed"]),
        "angular_momentum_about_O": float(L[2]),
        "angular_momentum_residual": float(abs(L[2] - L0[2])),
        "angular_momentum_residual_over_I_omega_b": float(abs(L[2] - L0[2]) / max(abs(I * wb[2]), 1e-300)),
        "kinetic_energy_before": start["ke"], "kinetic_energy_after": ke_total,
        "rigid_body_kinetic_energy_after": ke_a + ke_b,
        "internal_vibration_kinetic_energy": ke_total - ke_a - ke_b,
        "elastic_energy_stored": e["bond_elastic"] + e["contact_elastic"],
        "energy_balance_error": e["balance"],
        "refreshes": sim.contacts.refreshes if sim.contacts else 0, "rigid": bool(scene.get("rigid")),
        "paper": PAPER, "output": output,
    }


def plot(res: dict, path: str) -> None:
    """The two cubes at the start, at the first contact and at the end in 3-D (PNG; the result of
    ``run_collision(snapshot=True)``)."""
    from ..plot import snapshot_figure
    snap = res["snapshot"]
    snapshot_figure(path, snap["model"], snap["frames"],
                    title=f"collision: u_a = {res['u_a']:.4f} m/s, u_b = {res['u_b']:.4f} m/s "
                          f"(paper {PAPER['u_a']}, {PAPER['u_b']})")


def main(argv=None) -> int:
    ap = scene_parser("python -m prism.scenes.collision",
                      "Collision of two deformable PRISM cubes (paper section 2.3.2).")
    ap.add_argument("--speed", type=number(what="a speed [m/s]"), default=10.0, help="initial speed of cube a [m/s]")
    ap.add_argument("--offset", type=number(what="an offset [side lengths]"), default=0.25,
                    help="y offset of cube b [side lengths]")
    ap.add_argument("--gap", type=number(0.0, what="a gap [m]"), default=1e-3, help="initial surface gap [m]")
    ap.add_argument("--young", type=number(0.0, low_open=True, what="a modulus [Pa]"), default=1e12,
                    help="Young's modulus [Pa]")
    ap.add_argument("--radius", type=number(0.0, low_open=True, what="a radius [m]"), default=0.08,
                    help="node/connection radius [m]")
    ap.add_argument("--vertex-mass-fraction", type=number(0.0, 1.0, True, True, what="a fraction"),
                    default=DEFAULT_VERTEX_MASS_FRACTION)
    ap.add_argument("--max-time", type=number(0.0, low_open=True, what="a time [s]"), default=0.05,
                    help="stop after this time at the latest [s]")
    ap.add_argument("--rigid", action="store_true", help="rigid PRISM cubes")
    add_plot_option(ap, "draw the cubes at the start, the first contact and the end in 3-D (matplotlib)")
    a = ap.parse_args(argv)
    if plot_unavailable(a.plot):
        return 2
    notice = announce_compile(a.quiet)
    show = not a.quiet and not a.json
    try:
        r = run_collision(dt=a.dt, force_dt=a.force_dt, output=a.output, frame_every=a.frame_every,
                          progress=Progress(t_end=a.max_time, label="collision", on_start=notice.done) if show
                          else False, max_time=a.max_time, speed=a.speed,
                          offset=a.offset, gap=a.gap, young=a.young, radius=a.radius,
                          vertex_mass_fraction=a.vertex_mass_fraction, rigid=a.rigid, snapshot=bool(a.plot))
    except run_errors as exc:
        return fail(exc)
    p = PAPER
    lines = [
        "PRISM collision test (paper 2.3.2)",
        f"  dt = {r['dt']:.4g} s (critical estimate {r['dt_critical_estimate']:.4g} s), {r['steps']} steps, "
        f"t = {r['time']:.4g} s, " + (f"contact {r['contact_start_s']:.4g}-{r['contact_end_s']:.4g} s, "
                                      if r['contact_start_s'] is not None else "no contact, ")
        + f"up to {r['max_contacts']} contacts",
        f"  u_a = {r['u_a']:.5f} m/s   u_b = {r['u_b']:.5f} m/s   (paper: {p['u_a']}, {p['u_b']})",
        f"  u_a + u_b relative error {r['sum_u_error_relative']:.2e}; |P - P0|/|P0| = "
        f"{r['linear_momentum_error_relative']:.2e}",
        f"  omega_a = {r['omega_a']:.5f} 1/s   omega_b = {r['omega_b']:.5f} 1/s   I omega_b = "
        f"{r['I_omega_b']:.3f} kg m^2/s (paper: {p['I_omega_b']})",
        f"  angular momentum about O: residual {r['angular_momentum_residual']:.3e} kg m^2/s = "
        f"{r['angular_momentum_residual_over_I_omega_b']:.2e} of |I omega_b| (paper: {p['angular_momentum_residual']})",
        f"  kinetic energy {r['kinetic_energy_before']:.1f} J before, {r['kinetic_energy_after']:.1f} J after "
        f"(paper: {p['kinetic_energy_after']}): rigid-body {r['rigid_body_kinetic_energy_after']:.1f} J, "
        f"internal vibration {r['internal_vibration_kinetic_energy']:.1f} J, elastic still stored "
        f"{r['elastic_energy_stored']:.2f} J, energy balance error {r['energy_balance_error']:.3g} J",
        f"  wall time {r['wall_time_s']:.2f} s, {r['steps_per_second']:,.0f} steps/s",
    ]
    snap = r.pop("snapshot", None)           # not JSON
    emit(r, a.json, lines)
    if a.plot:
        plot(dict(r, snapshot=snap), a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
