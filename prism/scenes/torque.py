"""Torque test (paper section 2.3.1): a couple spins up one deformable PRISM cube.

A cube of mass M = 1000 kg and side L = 1 m (E = 1e12 Pa, connection radius r = 0.08 m) gets a couple
of F = 1e6 N for T = 1e-4 s on diagonally opposite corners; theory gives ω = √2·F·T·L/I with
I = M·L²/6, i.e. 0.848528 s⁻¹ about z.

The couple: F acts at the corners (+L/2, +L/2, ·) along (−1, 1, 0)/√2 and at (−L/2, −L/2, ·) along
(1, −1, 0)/√2, perpendicular to that diagonal; each force is split equally between the top and the
bottom corner of its vertical edge so that the deformable cube is loaded symmetrically and gets no
tilting moment. By default the couple is **fixed in space**; the body turns by only about ½ωT ≈ 4e-5
rad while it acts, which changes the torque by a relative 1e-9 — far below the 1e-5 target.
``--follow`` makes the forces turn with the centroid node instead.

Reported: the body's ω (total angular momentum about the centre of mass through the current total
inertia tensor), the centroid node's own ω (instantaneous, and averaged over the last period of its
oscillation about the mean), their relative errors, steps, wall time and steps per second.

Run ``python -m prism.scenes.torque --help``.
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
from ..simulation import Simulation
from ._cli import add_plot_option, announce_compile, emit, fail, number, plot_unavailable, run_errors, scene_parser

__all__ = ["build_torque_scene", "run_torque", "theory_omega", "plot", "main", "PAPER"]

#: the paper's figures for this test
PAPER = {"omega_theory": 0.84852, "omega_yade": 0.84848, "relative_error": 5e-5, "dt": 1e-9,
         "steps_per_second_one_cube": 16350}


def theory_omega(mass=1000.0, side=1.0, force=1e6, load_time=1e-4) -> float:
    inertia = mass * side ** 2 / 6.0
    return np.sqrt(2.0) * force * load_time * side / inertia


def build_torque_scene(mass=1000.0, side=1.0, young=1e12, radius=0.08, force=1e6, load_time=1e-4,
                       follow=False, vertex_mass_fraction=DEFAULT_VERTEX_MASS_FRACTION, poisson=0.3,
                       bond_stiffness="material", rigid=False):
    """Model and state of the torque test. Returns ``(model, state, info)``."""
    density = mass / side ** 3
    sb = SceneBuilder()
    mat = sb.add_material(Material("cube", young=young, poisson=poisson, density=density))
    particle = build_particle(cube_points(side), density, radius, vertex_mass_fraction)
    sb.add_particle(particle, mat, bond_stiffness=bond_stiffness, rigid=rigid)
    x = particle.node_positions
    centroid = particle.centroid_node
    corners = []
    for k in range(particle.n_vertices):
        sx, sy = np.sign(x[k, 0]), np.sign(x[k, 1])
        if sx == sy:   # the (+,+) and (−,−) vertical edges
            direction = sx * np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0)
            sb.add_load(k, 0.5 * force * direction, 0.0, load_time, frame_node=centroid if follow else -1)
            corners.append(k)
    model, state = sb.build()
    info = {"centroid_node": centroid, "loaded_nodes": corners, "inertia_z": mass * side ** 2 / 6.0,
            "n_nodes": model.n_nodes, "n_bonds": model.n_bonds}
    return model, state, info


def _omega_of(sim, node):
    """The angular velocity (3,) [1/s] of node ``node`` of ``sim``'s state (its R I⁻¹ Rᵀ L)."""
    from ..geometry.rotation import quat_to_matrix
    R = quat_to_matrix(sim.state.quat[node])
    wb = R.T @ sim.state.angmom[node] / sim.model.node_inertia[node]
    return R @ wb


def _period_average(samples):
    """(period in steps, mean over the last period) of the centroid node's ω_z ``samples`` (one per
    step): the period of its oscillation about its mean is the strongest FFT peak of the samples."""
    n_sample = len(samples)
    dev = samples - samples.mean()
    spec = np.abs(np.fft.rfft(dev))
    spec[0] = 0.0
    k_peak = int(np.argmax(spec)) if spec.size > 1 else 0
    period_steps = int(round(n_sample / k_peak)) if k_peak > 0 else n_sample
    period_steps = max(1, min(period_steps, n_sample))
    return period_steps, float(samples[-period_steps:].mean())


def run_torque(dt="auto", duration=1e-2, force_dt=False, output=None, frame_every=100, progress=False,
               sample_steps=3000, snapshot=False, **scene):
    """Run the torque test and return a dict of results (SI units). ``progress``: True, or a
    :class:`prism.progress.Progress` (one display for the whole run, to ``duration``).
    ``snapshot``: the result also holds ``snapshot`` (``model``, ``frames``: [(caption, node
    positions)] at the start and the end, and the sampled centroid node's ω_z against time; not
    JSON), which :func:`plot` draws."""
    model, state, info = build_torque_scene(**scene)
    if scene.get("rigid") and dt == "auto":
        dt = scene.get("load_time", 1e-4) / 100   # nothing stiff in a lone rigid body: 100 steps per couple
    sim = Simulation(model, state, dt=dt, force_dt=force_dt)
    writer = None
    if output:
        from ..io import TrajectoryWriter
        writer = TrajectoryWriter(output, model, dt=sim.dt, frame_every=frame_every, scene="torque",
                                  parameters={"dt": sim.dt, "duration": duration, **scene})
    c = info["centroid_node"]
    n_total = int(round(duration / sim.dt))
    if n_total < 1:
        raise ValueError(f"torque: duration = {duration:g} s is less than one time step (dt = {sim.dt:g} s)")
    n_sample = min(sample_steps, max(n_total // 2, 1))
    if progress is True:
        progress = Progress(t_end=duration, label="torque")
    frames = [("start", sim.state.pos.copy())] if snapshot else None
    t0 = time.perf_counter()
    try:
        sim.run(n_steps=n_total - n_sample, writer=writer, frame_every=frame_every, progress=progress,
                final_frame=False)
        bulk_steps, bulk_wall = sim.steps_run, sim.wall_time
        # the last n_sample steps one at a time, sampling the centroid node's ω_z
        samples = np.empty(n_sample)
        for k in range(n_sample):
            sim.run(n_steps=1, writer=writer, frame_every=frame_every, progress=progress, final_frame=False)
            samples[k] = _omega_of(sim, c)[2]
        if writer is not None:
            sim.run(n_steps=0, writer=writer)          # the end state, if not on the frame cadence
        if progress:
            progress.close(sim)
    finally:
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - t0
    omega_th = theory_omega(scene.get("mass", 1000.0), scene.get("side", 1.0), scene.get("force", 1e6),
                            scene.get("load_time", 1e-4))
    omega_body = sim.body_angular_velocity()
    period_steps, omega_c_avg = _period_average(samples)
    omega_c = float(samples[-1])
    P = sim.linear_momentum()
    L = sim.angular_momentum(sim.centre_of_mass())
    res = {
        "scene": "torque", "dt": sim.dt, "dt_critical_estimate": sim.critical.dt_crit,
        "steps": sim.state.step, "time": sim.state.time, "wall_time_s": wall,
        "steps_per_second": bulk_steps / bulk_wall if bulk_wall > 0 else None,
        "steps_per_second_note": "compiled loop, first phase (before the step-by-step sampling), "
                                 + ("with" if output else "without") + " trajectory output",
        "omega_theory": omega_th, "omega_body": float(omega_body[2]),
        "omega_body_relative_error": abs(omega_body[2] - omega_th) / omega_th,
        "omega_centroid_node": omega_c,
        "omega_centroid_node_relative_error": abs(omega_c - omega_th) / omega_th,
        "omega_centroid_node_period_average": omega_c_avg,
        "omega_centroid_node_period_average_relative_error": abs(omega_c_avg - omega_th) / omega_th,
        "centroid_oscillation_period_s": period_steps * sim.dt,
        "off_axis_omega_body": [float(omega_body[0]), float(omega_body[1])],
        "linear_momentum_kgms": P.tolist(),
        "angular_momentum_kgm2s": L.tolist(), "angular_momentum_theory": omega_th * info["inertia_z"],
        "couple": "follows the centroid node" if scene.get("follow") else "fixed in space",
        "rigid": bool(scene.get("rigid")),
        "energy": sim.energies(), "n_nodes": info["n_nodes"], "n_bonds": info["n_bonds"],
        "paper": PAPER, "output": output,
    }
    if snapshot:
        frames.append((f"end, t = {1e3 * sim.state.time:.3g} ms", sim.state.pos.copy()))
        res["snapshot"] = {"model": model, "frames": frames, "omega_samples": samples,
                           "sample_times": sim.state.time - sim.dt * np.arange(n_sample)[::-1]}
    return res


def plot(res: dict, path: str) -> None:
    """The cube at the start and the end in 3-D and the centroid node's sampled ω_z against the
    theory (PNG; the result of ``run_torque(snapshot=True)``)."""
    from ..plot import snapshot_figure
    snap = res["snapshot"]

    def omega(ax):
        ax.plot(snap["sample_times"] * 1e3, snap["omega_samples"], label="centroid node")
        ax.axhline(res["omega_theory"], ls="--", c="k", label="theory")
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("omega_z [1/s]")
        ax.legend()
    snapshot_figure(path, snap["model"], snap["frames"], panel=omega,
                    title=f"torque: omega body {res['omega_body']:.6f} 1/s (theory {res['omega_theory']:.6f})")


def main(argv=None) -> int:
    ap = scene_parser("python -m prism.scenes.torque", "Torque test of one deformable PRISM cube "
                      "(paper section 2.3.1).")
    positive = number(0.0, low_open=True, what="a positive number")
    ap.add_argument("--duration", type=positive, default=1e-2, help="simulated time [s]")
    ap.add_argument("--mass", type=positive, default=1000.0, help="cube mass [kg]")
    ap.add_argument("--side", type=positive, default=1.0, help="cube side [m]")
    ap.add_argument("--young", type=positive, default=1e12, help="Young's modulus [Pa]")
    ap.add_argument("--radius", type=positive, default=0.08, help="node/connection radius [m]")
    ap.add_argument("--force", type=number(what="a force [N]"), default=1e6, help="couple force F [N]")
    ap.add_argument("--load-time", type=positive, default=1e-4, help="duration T of the couple [s]")
    ap.add_argument("--follow", action="store_true", help="the couple turns with the body")
    ap.add_argument("--vertex-mass-fraction", type=number(0.0, 1.0, True, True, what="a fraction"),
                    default=DEFAULT_VERTEX_MASS_FRACTION)
    ap.add_argument("--mass-scaled-bonds", action="store_true",
                    help="scale bond stiffness with the nodes' reduced mass (larger stable dt)")
    ap.add_argument("--rigid", action="store_true",
                    help="one rigid PRISM cube (dt auto: load time / 100)")
    add_plot_option(ap, "draw the cube at the start and the end in 3-D and the sampled omega_z (matplotlib)")
    a = ap.parse_args(argv)
    if plot_unavailable(a.plot):
        return 2
    notice = announce_compile(a.quiet)
    try:
        r = run_torque(dt=a.dt, duration=a.duration, force_dt=a.force_dt, output=a.output,
                       frame_every=a.frame_every,
                       progress=Progress(t_end=a.duration, label="torque", on_start=notice.done)
                       if not a.quiet and not a.json else False,
                       mass=a.mass, side=a.side, young=a.young, radius=a.radius, force=a.force,
                       load_time=a.load_time, follow=a.follow, vertex_mass_fraction=a.vertex_mass_fraction,
                       bond_stiffness="mass_scaled" if a.mass_scaled_bonds else "material", rigid=a.rigid,
                       snapshot=bool(a.plot))
    except run_errors as exc:
        return fail(exc)
    lines = [
        "PRISM torque test (paper 2.3.1)",
        f"  dt = {r['dt']:.4g} s (critical estimate {r['dt_critical_estimate']:.4g} s), {r['steps']} steps, "
        f"t = {r['time']:.4g} s, couple {r['couple']}",
        f"  omega theory sqrt(2) F T L / I      = {r['omega_theory']:.8f} 1/s   (paper: {PAPER['omega_theory']})",
        f"  omega body (L_total / I_total)      = {r['omega_body']:.8f} 1/s   rel. error "
        f"{r['omega_body_relative_error']:.2e}   (paper, Yade at dt=1e-9 s: {PAPER['omega_yade']}, 5e-5)",
        f"  omega centroid node, instantaneous  = {r['omega_centroid_node']:.8f} 1/s   rel. error "
        f"{r['omega_centroid_node_relative_error']:.2e}",
        f"  omega centroid node, period average = {r['omega_centroid_node_period_average']:.8f} 1/s   "
        f"rel. error {r['omega_centroid_node_period_average_relative_error']:.2e} "
        f"(period {r['centroid_oscillation_period_s']:.3g} s)",
        f"  wall time {r['wall_time_s']:.3f} s; time loop {r['steps_per_second'] or 0:,.0f} steps/s "
        f"(paper's Yade: {PAPER['steps_per_second_one_cube']:,} steps/s)",
    ]
    snap = r.pop("snapshot", None)           # not JSON
    emit(r, a.json, lines)
    if a.plot:
        plot(dict(r, snapshot=snap), a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
