"""Elastic contact scenes: nothing dissipates, so the energy balance must stay at zero; each case
runs at a ladder of time steps and reports how far the balance strays and how that falls with dt.

    python -m prism.scenes.elastic [--case NAME ...] [--dt-factors 1 0.5 0.25] [--json] [--quiet]
                                   [--output FILE.h5 --case NAME --dt-factors F]

No local damping, no friction, restitution 1, every contact elastic: the balance
``E − E(0)`` (kinetic + elastic + gravity potential, ``Simulation.energies()["balance"]``) is the
energy the contacts and the integrator make or lose. With a contact force that is the gradient of
one potential the balance is the leapfrog's bounded O(dt²) error, falling to a quarter when dt
halves; where a contact's force jumps (features handing a touching point over at non-zero
overlap) the balance steps by a finite amount at each such event and does not fall with dt.

Cases (SI units; cubes of side 0.2 m, node and connection radius 10 mm, 2500 kg/m³):

``stack``
    Ten rigid cubes (E = 1e8 Pa) dropped 0.5 mm onto each other and a fixed pfacet ground, each
    1 mm further along x and 0.5 mm along −y than the one below, under gravity, for 1 s.
    Scale: the stack's gravity potential above the ground (about 2.2 kJ); the issue's bound: 0.05 J.
``rock-edge-rigid``, ``rock-vertex-rigid``, ``rock-edge-deformable``, ``rock-vertex-deformable``
    A cube (E = 1e10 Pa, 20 kg) at 50 m/s edge- or vertex-on onto the face of an equal cube at rest,
    off-centre by (0.03, 0.02) m, no gravity, for 4 ms. Scale: the kinetic energy (25 kJ).
``slide``
    A rigid cube sliding under gravity at 1 m/s along (1, 0.6)/|…| over a fixed cube, face on face,
    across the lower cube's edge and off its corner, for 0.4 s. Scale: its kinetic energy.
``tumble``
    A rigid cube spinning at 20 rad/s about a tilted axis, dropped from 5 cm onto a fixed box, for
    0.3 s (it lands on an edge and a corner and rocks). Scale: its kinetic energy at the first touch.

Each run's dt is fixed: the factor × the smallest step a ``dt="auto"`` run of the case takes
(:func:`reference_dt`; fixed, so that the ladder halves the step and nothing else); the balance is sampled every ``sample_steps`` steps (10 at the coarsest dt, the same
times at the finer ones).
``--output FILE.h5`` writes the trajectory of one case at one factor.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..builder import SceneBuilder
from ..geometry import build_particle, cube_points
from ..geometry.rotation import quat_from_axis_angle, quat_to_matrix
from ..model import Material
from ..progress import Progress
from ..simulation import Simulation
from ._cli import announce_compile, emit, fail, number, run_errors, scene_parser

__all__ = ["CASES", "DEFAULT_DT_FACTORS", "cube_stack", "rock_on_rock", "sliding_cube", "tumbling_cube",
           "leading_quaternion", "lead_extent", "reference_dt", "run_case", "run_elastic", "main"]

SIDE, SKIN = 0.2, 0.01          # cube side and node/connection radius [m]
DENSITY = 2500.0
GRAVITY = (0.0, 0.0, -9.81)
DEFAULT_DT_FACTORS = (1.0, 0.5, 0.25)


def _elastic(young: float) -> Material:
    return Material("rock", young=young, density=DENSITY, friction_angle=0.0, restitution=1.0)


def _cube(vertex_mass_fraction=0.1):
    return build_particle(cube_points(SIDE), DENSITY, SKIN, vertex_mass_fraction=vertex_mass_fraction)


def cube_stack(rigid: bool, n: int = 10, local_damping: float = 0.2, friction: float = 30.0,
               restitution: float = 0.3, young: float = 1e8):
    """(model, state): n cubes (side 0.2 m, E = ``young``) stacked 0.5 mm apart on a pfacet ground,
    each shifted by (1, −0.5) mm from the one below, under gravity (``friction`` in degrees)."""
    sb = SceneBuilder(gravity=GRAVITY, local_damping=local_damping)
    m = sb.add_material(Material("rock", young=young, density=DENSITY, friction_angle=np.radians(friction),
                                 restitution=restitution))
    sb.add_fixed_box((0, 0, -0.05), (2.0, 2.0, 0.1), m, SKIN)
    part = _cube()
    for k in range(n):
        z = 2 * SKIN + SIDE / 2 + 5e-4 + k * (SIDE + 2 * SKIN + 5e-4)
        sb.add_particle(part, m, position=(1e-3 * k, -5e-4 * k, z), rigid=rigid)
    return sb.build()


def leading_quaternion(lead: str, axis: int) -> np.ndarray:
    """Orientation of an axis-aligned cube that points an edge (``"edge"``) or a corner
    (``"vertex"``) along the coordinate axis ``axis``."""
    a = np.zeros(3)
    a[axis] = 1.0
    if lead == "edge":
        other = np.zeros(3)
        other[(axis + 2) % 3] = 1.0              # a 45° turn about an axis normal to the approach
        return quat_from_axis_angle(other, np.pi / 4)
    d = np.ones(3) / np.sqrt(3.0)                # body diagonal onto the approach axis
    return quat_from_axis_angle(np.cross(d, a), np.arccos(d @ a))


def lead_extent(lead: str) -> float:
    """Half-extent of the leading cube's core along the approach axis [m]."""
    return 0.5 * SIDE * (np.sqrt(2.0) if lead == "edge" else np.sqrt(3.0))


def rock_on_rock(lead: str, rigid: bool, speed: float = 50.0):
    """(model, state): a 0.2 m cube (E = 1e10 Pa, 20 kg) at ``speed`` along +x onto the face of an
    equal cube at rest, ``lead`` = "edge" or "vertex" on, off-centre by (0.03, 0.02) m; no
    friction, damping or gravity."""
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e10, density=DENSITY))
    part = _cube()
    x = -(lead_extent(lead) + SIDE / 2 + 2 * SKIN + 1e-3)
    sb.add_particle(part, m, position=(x, 0.03, 0.02), quaternion=leading_quaternion(lead, 0),
                    velocity=(speed, 0, 0), rigid=rigid)
    sb.add_particle(part, m, position=(0, 0, 0), rigid=rigid)
    return sb.build()


def sliding_cube(speed: float = 1.0, young: float = 1e9):
    """(model, state): a rigid cube resting face on face on a fixed cube of the same size (a fixed
    pfacet box), 0.1 mm above its equilibrium overlap, sliding at ``speed`` along (1, 0.6)/|…|
    from 2 cm off the lower cube's centre, under gravity: it slides across the lower cube's edge
    near its corner and tips off. Frictionless and elastic."""
    sb = SceneBuilder(gravity=GRAVITY)
    m = sb.add_material(_elastic(young))
    sb.add_fixed_box((0, 0, 0), (SIDE, SIDE, SIDE), m, SKIN)
    d = np.array([1.0, 0.6]) / np.hypot(1.0, 0.6)
    z = SIDE + 2 * SKIN + 1e-4
    sb.add_particle(_cube(), m, position=(0.02, 0.0, z), velocity=(speed * d[0], speed * d[1], 0.0), rigid=True)
    return sb.build()


def tumbling_cube(spin: float = 20.0, drop: float = 0.05, young: float = 1e9):
    """(model, state): a rigid cube, tilted by 0.4 rad about (1, 2, 0) and spinning at ``spin``
    rad/s about (0.3, −0.5, 1)/|…|, its lowest corner ``drop`` above a fixed box, under gravity:
    it lands on a corner, rocks over its edges and bounces. Frictionless and elastic."""
    sb = SceneBuilder(gravity=GRAVITY)
    m = sb.add_material(_elastic(young))
    sb.add_fixed_box((0, 0, -0.05), (1.5, 1.5, 0.1), m, SKIN)
    q = quat_from_axis_angle(np.array([1.0, 2.0, 0.0]) / math.sqrt(5.0), 0.4)
    corners = cube_points(SIDE)
    low = (corners - corners.mean(axis=0)) @ quat_to_matrix(q).T
    z = -low[:, 2].min() + 2 * SKIN + drop
    axis = np.array([0.3, -0.5, 1.0]) / np.linalg.norm([0.3, -0.5, 1.0])
    sb.add_particle(_cube(), m, position=(0.0, 0.0, z), quaternion=q, angular_velocity=spin * axis, rigid=True)
    return sb.build()


#: case name -> (scene builder, duration [s], energy scale: "potential" or "kinetic" or
#: "kinetic_at_touch", what the scale is)
CASES = {
    "stack": (lambda: cube_stack(True, local_damping=0.0, friction=0.0, restitution=1.0), 1.0, "potential"),
    "rock-edge-rigid": (lambda: rock_on_rock("edge", True), 4e-3, "kinetic"),
    "rock-vertex-rigid": (lambda: rock_on_rock("vertex", True), 4e-3, "kinetic"),
    "rock-edge-deformable": (lambda: rock_on_rock("edge", False), 4e-3, "kinetic"),
    "rock-vertex-deformable": (lambda: rock_on_rock("vertex", False), 4e-3, "kinetic"),
    "slide": (sliding_cube, 0.4, "kinetic"),
    "tumble": (tumbling_cube, 0.3, "kinetic_at_touch"),
}


def _scale(sim, kind: str) -> float:
    e = sim.energies()
    if kind == "potential":
        return e["gravity_potential"] - _ground_potential(sim)
    return e["kinetic_translational"] + e["kinetic_rotational"]


def _ground_potential(sim) -> float:
    """Gravity potential of the free nodes if every one stood as low as the lowest of them."""
    m = sim.model
    free = m.node_fixed == 0
    g = np.asarray(m.gravity, float)
    g_norm = float(np.linalg.norm(g))
    if g_norm == 0.0:
        return 0.0
    height = sim.state.pos[free] @ (-g / g_norm)
    return float(m.node_mass[free].sum() * g_norm * height.min())


def reference_dt(name: str) -> float:
    """The smallest time step a ``dt="auto"`` run of the case takes [s] (speed-limited while the
    bodies approach fast, and re-estimated as contacts touch)."""
    build, duration, _ = CASES[name]
    sim = Simulation(*build(), dt="auto")
    smallest = sim.dt
    while sim.state.time < duration:
        sim.run(n_steps=10)
        smallest = min(smallest, sim.dt)
    return smallest


def run_case(name: str, factor: float = 1.0, sample_steps: int = 10, progress=None, output=None,
             frame_every=None, dt_auto=None) -> dict:
    """One elastic case at a fixed dt, ``factor`` × ``dt_auto`` (default :func:`reference_dt`,
    the smallest step of an automatic-dt run of the case): the balance sampled every
    ``sample_steps`` steps (``progress``: a :class:`prism.progress.Progress` to show it;
    ``output``: an HDF5 trajectory file, every ``frame_every`` steps). Returns dt, steps, the
    largest |balance| and the largest gain [J], both also over the case's energy scale, the final
    balance and the wall time."""
    if name not in CASES:
        raise ValueError(f"unknown elastic case {name!r}; the cases are {', '.join(CASES)}")
    if not (isinstance(factor, (int, float)) and 0.0 < factor <= 1.0):
        raise ValueError(f"dt factor must lie in (0, 1], got {factor!r}")
    build, duration, kind = CASES[name]
    dt_auto = reference_dt(name) if dt_auto is None else dt_auto
    model, state = build()
    sim = Simulation(model, state, dt=factor * dt_auto)
    writer = None
    if output:
        from ..io import TrajectoryWriter
        writer = TrajectoryWriter(output, model, dt=sim.dt, frame_every=frame_every or sample_steps,
                                  scene="elastic", parameters={"case": name, "dt_factor": factor})
    scale = None if kind == "kinetic_at_touch" else _scale(sim, kind)
    worst, gain, t_wall = 0.0, 0.0, time.perf_counter()
    try:
        while sim.state.time < duration:
            sim.run(n_steps=sample_steps, writer=writer, progress=progress or False, final_frame=False)
            e = sim.energies()
            worst, gain = max(worst, abs(e["balance"])), max(gain, e["balance"])
            if scale is None and e["contact_elastic"] > 0.0:
                scale = _scale(sim, "kinetic")
        if writer is not None:
            sim.run(n_steps=0, writer=writer)
    finally:
        if writer is not None:
            writer.close()
    if progress:
        progress.close(sim)
    if scale is None:
        raise RuntimeError(f"elastic case {name}: no contact within {duration} s")
    return {"case": name, "factor": factor, "dt": sim.dt, "steps": int(sim.state.step), "time": sim.state.time,
            "dt_auto": dt_auto, "energy_scale": scale, "energy_scale_kind": kind, "max_abs_balance": worst, "max_gain": gain,
            "max_abs_balance_relative": worst / scale, "max_gain_relative": gain / scale,
            "final_balance": sim.energies()["balance"], "wall_time_s": time.perf_counter() - t_wall}


def observed_orders(runs: list[dict]) -> list:
    """log2 of the ratio of consecutive runs' largest |balance| per halving of dt (2 = second
    order; about 0: not falling with dt)."""
    out = []
    for a, b in zip(runs, runs[1:]):
        r = a["max_abs_balance"] / b["max_abs_balance"] if b["max_abs_balance"] > 0 else math.inf
        out.append(math.log(r) / math.log(a["factor"] / b["factor"]) if r > 0 and math.isfinite(r) else None)
    return out


def run_elastic(cases=None, factors=DEFAULT_DT_FACTORS, progress=False, on_start=None, output=None,
                frame_every=None) -> dict:
    """Every case (``cases``: names, default all) at every dt factor (each sampled at the same
    times as the coarsest): {"cases": {name: {"runs": [...], "orders": [...]}}, "factors": [...]}.
    ``progress``: a display on stderr per run; ``output``: one case at one factor only, its
    trajectory to this HDF5 file."""
    cases = list(CASES) if cases is None else list(cases)
    factors = sorted((float(f) for f in factors), reverse=True)
    if output and (len(cases) != 1 or len(factors) != 1):
        raise ValueError("output: a trajectory file holds one run; give one case and one dt factor")
    out = {}
    for name in cases:
        runs, dt_auto = [], reference_dt(name)
        for f in factors:
            steps = max(1, int(round(10 * factors[0] / f)))
            disp = Progress(t_end=CASES[name][1], label=f"elastic {name}, dt x {f:g}", on_start=on_start) \
                if progress else None
            on_start = None
            runs.append(run_case(name, f, sample_steps=steps, progress=disp, output=output, frame_every=frame_every,
                                 dt_auto=dt_auto))
        out[name] = {"runs": runs, "orders": observed_orders(runs)}
    return {"cases": out, "factors": factors}


def _lines(res: dict) -> list[str]:
    lines = ["Elastic contact scenes: the energy balance (nothing dissipates) against dt",
             f"  {'case':24s} {'dt [s]':>10s} {'steps':>8s} {'max|balance| [J]':>17s} {'/ scale':>9s} "
             f"{'max gain':>9s} {'order':>6s}"]
    for name, c in res["cases"].items():
        for k, r in enumerate(c["runs"]):
            order = c["orders"][k - 1] if k else None
            lines.append(f"  {name if k == 0 else '':24s} {r['dt']:10.3g} {r['steps']:8d} {r['max_abs_balance']:17.3g} "
                         f"{r['max_abs_balance_relative']:9.2e} {r['max_gain_relative']:9.2e} "
                         f"{'' if order is None else format(order, '.2f'):>6s}")
    lines.append("  scale: the stack's gravity potential above the ground, else the kinetic energy "
                 "(tumble: at the first touch); order: log2 of the fall of max|balance| per halving of dt")
    return lines


def main(argv=None) -> int:
    ap = scene_parser("python -m prism.scenes.elastic",
                      "Elastic contact scenes: the energy balance against dt (nothing dissipates).")
    ap.add_argument("--case", nargs="+", choices=list(CASES), default=None, help="cases to run (default: all)")
    ap.add_argument("--dt-factors", nargs="+", type=number(0.0, 1.0, low_open=True, what="a dt factor"),
                    default=list(DEFAULT_DT_FACTORS), help="fractions of the automatic dt (default 1 0.5 0.25)")
    a = ap.parse_args(argv)
    if a.dt != "auto" or a.force_dt:
        return fail(ValueError("the elastic scenes run at fractions of the automatic dt: give --dt-factors, "
                               "not --dt or --force-dt"))
    notice = announce_compile(a.quiet)
    show = not a.quiet and not a.json
    try:
        res = run_elastic(a.case, a.dt_factors, progress=show, on_start=notice.done, output=a.output,
                          frame_every=a.frame_every)
    except run_errors as exc:
        return fail(exc)
    emit(res, a.json, _lines(res))
    return 0

if __name__ == "__main__":
    sys.exit(main())
