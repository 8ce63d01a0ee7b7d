"""Gabion barrier under boulder impact (PRISM paper, section 3).

A 75 kg PRISM boulder at 10 m/s hits a gravel-filled wire-mesh gabion 1.0 m × 0.5 m × 1.0 m standing
on a pfacet ground. Three stages:

1. **fill** — random convex PRISM stones (rigid bodies, sieve diameters uniform in
   [``stone_d_min``, ``stone_d_max``] of the rounded stone, skin included) are dropped into the open basket, whose wires are held fixed
   (a stiff mould: the wire time step does not limit the deposition); Cundall local damping
   ``fill_damping`` brings them to rest. Stones whose top sticks out above the rim are removed; the
   porosity is ``1 − V_stones / (L·W·H)`` with the stones' rounded volumes (hull swept by the node
   radius: the space their contact surfaces enclose; ``porosity_hull`` counts the hulls alone, the
   mass model's volume). The packed state can be saved (``--save-fill``) and
   reloaded (``--fill``): the stones are regenerated from the seed, their poses read from the file.
2. **settle** — the wires are released (elastic–plastic steel, :data:`prism.model.GABION_WIRE`), the
   lid is closed, and the filled basket settles on the ground under gravity for ``settle_time``
   (local damping ``settle_damping``). The settled state can be saved (``--save-settled``) and
   impact runs restarted from it (``--fill F --settled S``, :func:`load_settled`).
3. **impact** — the boulder (a rigid PRISM rock of ``boulder_mass``; ``boulder_rigid=False`` for a
   deformable one) starts ``boulder_gap`` in front of the front face's foremost wire at mid-height
   (``boulder_height``), or ``boulder_gap`` clear of a stone that stands proud of the wires in its
   path (the result's ``boulder_setback`` says how much further back), moving along +x at
   ``boulder_speed``; no damping other than friction and wire plasticity. The run lasts until
   ``impact_time`` after the first boulder contact.

Conventions (SI units): x along the basket length, y across, z up; the basket occupies
``[0, L] × [0, W] × [0, H]`` (bottom wires resting on the ground, whose surface is z = −wire radius).
The **front** face is x = 0 (see :func:`prism.geometry.wire_mesh.gabion_basket`); the boulder comes
from −x.

Reported quantities
-------------------
* **front-face deformation** ``δ(t)``: the largest displacement along +x (into the basket, the face's
  inward normal) of any front-face mesh node (``node_panel == front``, basket-edge nodes excluded),
  measured from the pre-impact state (the start of the impact stage); reported over time, its maximum,
  and its value ``impact_time`` after the first contact (the paper: ≈ 0.154 m at 0.05 s);
* boulder **penetration**: the largest advance of the boulder's centroid along +x after its first
  contact; **rebound velocity**: its centroid x-velocity at the end (negative = rebounding);
* **peak contact force** on the boulder (the magnitude of the total contact force, sampled every
  ``sample_time``);
* **broken wires** (ruptured or broken wire bonds), and the wires that yielded;
* the **energy balance** of the impact stage: boulder kinetic energy into wire elastic energy, wire
  plastic work, other dissipation (friction slip), kinetic energy of the gravel and of the wires,
  gravity, and the balance error ``E(t) − E(0)`` relative to the boulder's initial kinetic energy.

Run ``python -m prism.scenes.gabion --help``.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..checkpoint import load_point_clouds, read_stage, save_point_clouds, save_stage
from ..deposition import add_hopper, add_stones, deposit, stone_extents, stone_poses
from ..geometry import build_particle, rounded_volume
from ..geometry.rocks import boulder_points, gravel_points
from ..geometry.sweep import sweep_interval
from ..geometry.wire_mesh import gabion_basket
from ..integrate.leapfrog import kinetic_energies
from ..measure import Series, face_displacement, group_kinetic_energy
from ..model import GABION_WIRE, Material, WireMaterial
from ..progress import StagedProgress
from ..builder import SceneBuilder
from ..simulation import Simulation, TimeStepTooLarge
from ._cli import (add_plot_option, announce_compile, emit, fail, input_file, number, output_file,
                   plot_unavailable, run_errors, scene_parser, whole)

__all__ = ["GabionSetup", "QUICK", "PAPER", "run_gabion", "run_fill", "load_fill", "run_settle",
           "load_settled", "impact_simulation", "deformation_after", "setup_from_args", "check_impact_dt",
           "plot", "draw_deformed_basket", "main"]

PAPER = {"max_horizontal_deformation_m": 0.154, "time_after_impact_s": 0.05, "dt": 1e-7}

#: contacts each vertex of a rigid stone counts for in the deposition stage's time step estimate: a
#: stone of 10–14 vertices settling in the pile touches a few neighbours through a few feature
#: contacts each, so its vertex count over-states its contacts (a blow-up would still be caught and
#: reported). Not for the settle and impact stages: at 0.5 the quick impact's energy balance was off
#: by 23 % (dt 3.3e-6 s); they count the contacts the stones carry instead (below)
STONE_CONTACTS_PER_VERTEX = 0.5
#: the settle and impact stages' time step estimate instead counts, for every stone, this many times
#: the number of contacts it carries in the packed fill (measured at the start of the settle stage),
#: each of the stiffest kind at the worst point of the stone's surface
#: (:func:`prism.integrate.timestep.rigid_contact_compliance`): the packing does not change its
#: neighbours under the impact, and the headroom covers contacts added by it. The impact stage
#: reports the most contacts a stone carried against the number counted for it
#: (``stone_contact_use_max``: above 1 the count was exceeded somewhere)
STONE_CONTACT_HEADROOM = 2.0
#: ... but never fewer contacts per stone than this
MIN_STONE_CONTACTS = 8
MAX_FILL_BATCHES = 12
#: the released scene (basket, fill, ground) may start with at most this fraction of the boulder's
#: kinetic energy stored in contacts; more means overlapping parts, and the run is refused
START_ENERGY_LIMIT = 0.01


@dataclass(frozen=True)
class GabionSetup:
    """Parameters of the gabion scene (SI units; defaults: the paper's set-up)."""
    length: float = 1.0              #: basket length along x (the impact direction) [m]
    depth: float = 0.5               #: basket depth along y [m]
    height: float = 1.0              #: basket height [m]
    mesh: str = "hexagonal"          #: "hexagonal" (double-twisted 8x10, EN 10223-3) or "square"
    opening: float | None = None     #: square mesh cell [m] (default 0.1)
    wire_radius: float = 0.005       #: paper: grid connection diameter 0.01 m
    wire_young: float = 2e11
    wire_density: float = 7900.0
    wire: WireMaterial | None = GABION_WIRE   #: None: elastic wires
    stone_d_min: float = 0.10        #: sieve diameters of the rounded gravel [m] (typical gabion stone)
    stone_d_max: float = 0.20
    stone_points: int = 14           #: points per stone cloud
    n_stones: int | None = None      #: default: enough for ``fill_porosity`` if all stayed in
    fill_porosity: float = 0.35      #: rounded stone volume generated = (1 − this) · L·W·H
    rock_young: float = 1e11
    rock_density: float = 2500.0
    rock_radius: float = 0.02        #: radius of the rocks' grid nodes and connections [m]
    ground_young: float = 5e11
    ground_radius: float = 0.05
    friction_deg: float = 30.0       #: on all contacts
    boulder_mass: float = 75.0
    boulder_speed: float = 10.0
    boulder_points: int = 30
    boulder_rigid: bool = True
    boulder_height: float | None = None   #: centroid z [m] (default: mid-height of the basket)
    boulder_gap: float = 0.01        #: initial gap to the front face, or to a stone proud of it [m]
    seed: int = 0
    fill_batch_height: float = 0.8   #: each deposition batch is shelf-packed this high above the fill [m]
    fill_settle_time: float = 0.15   #: extra time each batch gets after its fall [s]
    fill_young: float = 1e9          #: Young's modulus of rock and ground during deposition only [Pa]
    fill_restitution: float = 0.3    #: contact restitution during deposition only
    fill_damping: float = 0.2        #: Cundall local damping during deposition
    fill_friction_deg: float = 0.0   #: friction angle during deposition (0: a dense packing, as placed)
    settle_time: float = 0.03
    settle_damping: float = 0.2
    impact_time: float = 0.05        #: duration after the first boulder contact [s]
    dt: object = "auto"              #: impact stage time step (the paper: 1e-7 s)
    sample_time: float = 2e-5        #: sampling interval of the time series [s]

    def __post_init__(self):
        for k in ("length", "depth", "height", "wire_radius", "wire_young", "wire_density",
                  "stone_d_min", "stone_d_max", "rock_young", "rock_density", "rock_radius",
                  "ground_young", "ground_radius", "boulder_mass", "boulder_speed", "fill_batch_height",
                  "fill_young", "impact_time", "sample_time"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"gabion: {k} must be positive and finite, got {v!r}")
        if self.stone_d_min > self.stone_d_max:
            raise ValueError("gabion: stone_d_min exceeds stone_d_max")
        if self.stone_d_min <= 2.0 * self.rock_radius:
            raise ValueError(f"gabion: stone_d_min ({self.stone_d_min}) must exceed the stones' rounded "
                             f"skin, twice rock_radius ({2.0 * self.rock_radius})")
        if not 0.0 < self.fill_porosity < 1.0:
            raise ValueError(f"gabion: fill_porosity must lie in (0, 1), got {self.fill_porosity!r}")
        if self.settle_time < 0 or self.boulder_gap < 0:
            raise ValueError("gabion: settle_time and boulder_gap must be non-negative")
        if not (0 <= self.friction_deg < 90):
            raise ValueError(f"gabion: friction_deg must lie in [0, 90), got {self.friction_deg!r}")
        if self.mesh not in ("hexagonal", "square"):
            raise ValueError(f"gabion: mesh must be 'hexagonal' or 'square', got {self.mesh!r}")

    def fill_key(self) -> dict:
        """The parameters a saved fill depends on (a loaded fill must match them)."""
        keys = ("length", "depth", "height", "mesh", "opening", "wire_radius", "stone_d_min",
                "stone_d_max", "stone_points", "n_stones", "fill_porosity", "rock_density",
                "rock_radius", "seed", "fill_batch_height", "fill_settle_time", "fill_young",
                "fill_restitution", "fill_damping", "fill_friction_deg")
        return {k: getattr(self, k) for k in keys}

    def settle_key(self) -> dict:
        """The parameters a saved settled state depends on: the fill's, the materials' and the settle
        stage's (a loaded settled state must match them)."""
        keys = ("wire_young", "wire_density", "rock_young", "ground_young", "ground_radius", "friction_deg",
                "settle_time", "settle_damping")
        out = dict(self.fill_key(), **{k: getattr(self, k) for k in keys})
        out["wire"] = dataclasses.asdict(self.wire) if self.wire is not None else None
        return out


#: coarse version for tests and CI: welded square mesh with 0.1 m cells, fewer and larger stones,
#: shorter stages
QUICK = GabionSetup(mesh="square", opening=0.1, stone_d_min=0.12, stone_d_max=0.18, stone_points=10,
                    settle_time=0.01, impact_time=0.02)
#: between QUICK and the paper's set-up: the paper's hexagonal mesh, QUICK's stones and stages
MIDDLE = dataclasses.replace(QUICK, mesh="hexagonal", opening=None)


# ----------------------------------------------------------------------------- parts
def _materials(sb: SceneBuilder, s: GabionSetup, fill: bool = False) -> dict:
    """Rock, wire and ground materials; ``fill``: the soft, damped ones of the deposition stage."""
    phi = np.radians(s.fill_friction_deg if fill else s.friction_deg)
    e = (lambda young: s.fill_young) if fill else (lambda young: young)
    rest = s.fill_restitution if fill else 1.0
    return {
        "rock": sb.add_material(Material("rock", young=e(s.rock_young), density=s.rock_density,
                                         friction_angle=phi, restitution=rest)),
        "wire": sb.add_material(Material("steel wire", young=s.wire_young, density=s.wire_density,
                                         friction_angle=phi, restitution=rest)),
        "ground": sb.add_material(Material("ground", young=e(s.ground_young), density=2500.0,
                                           friction_angle=phi, restitution=rest)),
    }


def make_stones(s: GabionSetup) -> list:
    """The gravel stones (rigid PRISM particles, reproducible from ``s.seed``), largest first.

    The sieve diameter is that of the rounded stone (what a sieve or the mesh sees): the hull is
    generated with ``d − 2·rock_radius``. Stones are generated until their rounded volume reaches
    ``(1 − fill_porosity)·L·W·H`` (or ``n_stones``)."""
    return [p for p, _ in _make_stones_and_points(s)]


def _stone(s: GabionSetup, points):
    """A gravel stone's rigid PRISM particle from its point cloud (the one rule for every stage)."""
    return build_particle(points, s.rock_density, s.rock_radius, vertex_mass_fraction=0.1)


def _make_stones_and_points(s: GabionSetup) -> list:
    """:func:`make_stones` with each stone's point cloud: [(particle, points)], largest first."""
    target = (1.0 - s.fill_porosity) * s.length * s.depth * s.height
    stones, rounded, volume = [], [], 0.0
    k = 0
    while (s.n_stones is None and volume < target) or (s.n_stones is not None and k < s.n_stones):
        skin = 2.0 * s.rock_radius
        pts = gravel_points(1, seed=(s.seed, k), d_min=s.stone_d_min - skin, d_max=s.stone_d_max - skin,
                            n_points=s.stone_points)[0]
        p = _stone(s, pts)
        stones.append((p, pts))
        rounded.append(rounded_volume(p.mass_properties.vertices, s.rock_radius))
        volume += rounded[-1]
        k += 1
        if k > 100_000:
            raise ValueError("gabion: too many stones for this basket")
    order = np.argsort(-np.array(rounded), kind="stable")
    return [stones[i] for i in order]


def _basket(s: GabionSetup, lid: bool):
    """The closed basket, or (``lid=False``) the same basket without the lid's own nodes and wires:
    the walls are then exactly those of the closed basket (a basket generated without a lid merges
    its top edges differently, and stones packed against those walls would start overlapping the
    closed basket's wires)."""
    net = gabion_basket(s.length, s.depth, s.height, mesh=s.mesh, opening=s.opening, lid=True,
                        wire_radius=s.wire_radius)
    if lid:
        return net
    keep = net.node_panel != net.panel_index("top")
    new = -np.ones(net.n_nodes, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    seg_keep = keep[net.segments].all(axis=1)
    return dataclasses.replace(net, nodes=net.nodes[keep], segments=new[net.segments[seg_keep]],
                               segment_kind=net.segment_kind[seg_keep],
                               segment_radius=net.segment_radius[seg_keep], node_panel=net.node_panel[keep])


def _add_ground(sb: SceneBuilder, s: GabionSetup, mats: dict, net) -> list:
    """Fixed pfacet ground just below the basket: its surface 0.1 mm under the contact surface of the
    bottom panel (the net's one contact radius, ``net.contact_radius``)."""
    t = 0.2
    top = -net.contact_radius - 1e-4
    size = (s.length + 4.0, s.depth + 2.0, t)
    centre = (0.5 * s.length - 1.0, 0.5 * s.depth, top - s.ground_radius - 0.5 * t)
    return sb.add_fixed_box(centre, size, mats["ground"], s.ground_radius)


def _message(progress, text: str) -> None:
    """A line of the scene's progress display (if any): what a stage is about to do."""
    if progress:
        progress.note(text)


def _display(progress, label: str = "gabion"):
    """The scene's display: ``progress`` if it is one (a caller's, shared with its other stages),
    a new :class:`~prism.progress.StagedProgress` for True, None for False."""
    if isinstance(progress, StagedProgress):
        return progress
    return StagedProgress(label=label) if progress else None


def _later_stage_steps(s: GabionSetup, dt: float, stages=("settle", "impact")) -> float:
    """Estimated steps of the settle and/or impact stages at time step ``dt``: the settle time, and
    the boulder's flight over its gap plus ``impact_time``."""
    t = (s.settle_time if "settle" in stages else 0.0) + \
        (s.boulder_gap / s.boulder_speed + s.impact_time if "impact" in stages else 0.0)
    return t / dt


def _after_fill(s: GabionSetup):
    """The steps of the settle and impact stages as a function of a deposition batch's simulation
    (a display's ``reserve`` during the fill)."""
    return lambda sim: _later_stage_steps(s, _stiff_dt(s, sim.dt))


def _stiff_dt(s: GabionSetup, fill_dt: float) -> float:
    """The settle and impact stages' time step estimated from the deposition's: the given impact dt,
    or ``fill_dt`` scaled by sqrt(fill_young / rock_young) (dt ∝ sqrt(m / k), k ∝ E)."""
    if not isinstance(s.dt, str):
        return float(s.dt)
    return fill_dt * np.sqrt(s.fill_young / max(s.rock_young, s.fill_young))


# ----------------------------------------------------------------------------- stage 1: fill
def run_fill(s: GabionSetup, progress=False, save: str | None = None) -> dict:
    """Deposit the gravel into the held open basket, in batches; returns the fill result (stones,
    poses, porosity). ``save``: write the packed state to this HDF5 file (see :func:`load_fill`).
    ``progress``: True for a display on stderr, or a :class:`~prism.progress.StagedProgress` the
    caller shares over its stages.

    Each batch is shelf-packed (:func:`prism.deposition.drop_positions`) from just above the current
    fill up to ``fill_batch_height`` higher, falls and settles for its fall time plus
    ``fill_settle_time``; then the next batch follows, until the highest stone top reaches the rim,
    the stones run out or MAX_FILL_BATCHES batches are in (:func:`prism.deposition.deposit`); stones
    whose top ends above the rim are then left out. Deposition uses softer rock and ground
    (``fill_young``; the held wires keep their stiffness, so that stones do not sink into the mesh),
    damped (``fill_restitution``, ``fill_damping``), frictionless (``fill_friction_deg``) materials:
    at rest the overlaps are micrometres either way, the settle stage takes up the stiffening, and
    without friction the stones do not jam into arches across the basket (a dense packing, as
    hand-placed gabion fill is).
    """
    t_wall = time.perf_counter()
    own = progress is True
    display = _display(progress)
    generated = _make_stones_and_points(s)
    stones = [p for p, _ in generated]
    rng = np.random.default_rng((s.seed, 1))
    net = _basket(s, lid=False)

    def container(sb, top):
        mats = _materials(sb, s, fill=True)
        _add_ground(sb, s, mats, net)
        # the basket is held during deposition: its wires are a contact surface only, no bonds
        sb.add_wire_net(net, mats["wire"], fixed_nodes=np.ones(net.n_nodes, bool), bonds=False)
        # hopper walls above the rim, their surfaces just outside the wires
        add_hopper(sb, (s.length, s.depth), s.height, max(top - s.height, 0.0) + 0.5,
                   s.wire_radius + s.ground_radius + 2e-3, mats["ground"], s.ground_radius)
        return mats["rock"]

    dep = deposit(stones, rng, container, footprint=(s.length, s.depth), inset=net.contact_radius + 5e-3,
                  rim=s.height - s.wire_radius, batch_height=s.fill_batch_height, top_margin=s.stone_d_max,
                  damping=s.fill_damping, settle_time=s.fill_settle_time, max_batches=MAX_FILL_BATCHES,
                  rigid_contacts_per_vertex=STONE_CONTACTS_PER_VERTEX, progress=display, label="fill")
    placed, sim = dep["placed"], dep["simulation"]
    model, state = sim.model, sim.state
    stones = stones[:placed]
    if save:
        save_stage(save, model, state, sim.energies(), sim.dt, "gabion-fill",
                   {"gabion_fill": s.fill_key(), "n_placed": placed})
        save_point_clouds(save, "gabion_stones", [pts for _, pts in generated[:placed]])
    res = _fill_result(s, stones, model, state)
    res.update(dt=sim.dt, steps=dep["steps"], batches=dep["batches"], wall_time_s=time.perf_counter() - t_wall,
               saved=save)
    _message(display, f"gabion fill done: {res['n_stones']} stones kept ({res['n_removed_above_rim']} above "
             f"the rim removed), porosity {res['porosity']:.3f}, {res['wall_time_s']:.1f} s")
    if own:
        display.close(dep["simulation"])
    return res


def load_fill(path: str, s: GabionSetup) -> dict:
    """The fill result of a file written by ``run_fill(save=...)`` for the same fill parameters."""
    from ..io import load_model, load_state
    traj = read_stage(path, "gabion_fill", s.fill_key(), "a gabion fill file", "the saved fill")
    model, state = load_model(path), load_state(path)
    n_placed = int(traj.parameters["n_placed"])
    clouds = load_point_clouds(path, "gabion_stones")
    stones = ([_stone(s, pts) for pts in clouds[:n_placed]] if clouds is not None and len(clouds) >= n_placed
              else make_stones(s)[:n_placed])     # a file without the clouds: regenerate from the seed
    res = _fill_result(s, stones, model, state)
    res.update(dt=float(traj.attrs["dt"]), steps=int(state.step), wall_time_s=0.0, saved=path, loaded=True)
    return res


def _fill_result(s: GabionSetup, stones, model, state) -> dict:
    """Kept stones (top below the rim), their poses, porosity and containment, from the fill state."""
    pids = list(range(len(stones)))          # the stones are the fill scene's only particles, in order
    ext = stone_extents(model, state, pids, stones)
    keep = ext[:, 1, 2] <= s.height - s.wire_radius
    c, q, v, w = stone_poses(model, state, pids, stones)
    kept = [p for p, k in zip(stones, keep) if k]
    vol = sum(rounded_volume(p.mass_properties.vertices, p.radius) for p in kept)
    vol_hull = sum(p.mass_properties.volume for p in kept)
    box = np.array([s.length, s.depth, s.height])
    inside = np.all(c[keep] > 0.0, axis=1) & np.all(c[keep] < box, axis=1)
    protrusion = max(0.0, float(np.max(-ext[keep, 0], initial=0.0)), float(np.max(ext[keep, 1] - box, initial=0.0)))
    ke = kinetic_energies(model.node_mass, model.node_inertia, model.node_aspherical, state.vel,
                          state.quat, state.angmom)
    return {
        "stones": kept, "centres": c[keep], "quaternions": q[keep], "velocities": v[keep],
        "angular_velocities": w[keep], "kept_mask": keep, "n_generated": len(stones),
        "n_stones": len(kept), "n_removed_above_rim": int((~keep).sum()), "n_outside": int((~inside).sum()),
        "max_protrusion": protrusion,
        "stone_volume": vol, "porosity": 1.0 - vol / (s.length * s.depth * s.height),
        "porosity_hull": 1.0 - vol_hull / (s.length * s.depth * s.height),
        "fill_level": float(ext[keep, 1, 2].max()) if keep.any() else 0.0,
        "stone_mass": sum(p.mass_properties.mass for p in kept),
        "kinetic_energy_end": float(ke[0] + ke[1]),
    }


# ----------------------------------------------------------------------------- stages 2 and 3
def boulder_setback(vertices, radius: float, obstacles, gap: float) -> float:
    """How far [m] to move a boulder (its hull ``vertices`` rounded by ``radius``) back along -x so
    that moving along +x it travels at least ``gap`` before it touches any of ``obstacles`` (pairs
    of vertex positions and rounding radius: the settled stones) that lie in its path or overlap it
    now; 0 where none is closer. A stone pushed through an opening of the front mesh can stand
    proud of the wires the boulder is placed against."""
    lo, hi = np.asarray(vertices, dtype=float).min(axis=0), np.asarray(vertices, dtype=float).max(axis=0)
    back = 0.0
    for pts, r in obstacles:
        pts = np.asarray(pts, dtype=float)
        reach = radius + r
        if (np.any(pts[:, 1:].min(axis=0) > hi[1:] + reach) or np.any(pts[:, 1:].max(axis=0) < lo[1:] - reach)
                or pts[:, 0].max() < lo[0] - reach):
            continue                            # beside the path, or wholly behind the boulder
        s_in, s_out = sweep_interval(vertices, radius, pts, r, (1.0, 0.0, 0.0))
        if np.isfinite(s_in) and s_out > 0.0:
            back = max(back, gap - s_in)
    return back


def _impact_parts(s: GabionSetup, fill: dict, with_boulder: bool, front_x: float = 0.0, obstacles=()):
    """Scene of the settle (no boulder) or impact stage: ground, closed free basket, stones, boulder
    last (so that the settle state is a prefix of the impact state), ``boulder_gap`` in front of the
    front face's foremost wire at ``front_x`` (the settled basket bulges), and further back if one of
    ``obstacles`` (:func:`boulder_setback`) stands proud of the wires in its path."""
    sb = SceneBuilder(gravity=(0.0, 0.0, -9.81), local_damping=0.0 if with_boulder else s.settle_damping)
    mats = _materials(sb, s)
    net = _basket(s, lid=True)
    _add_ground(sb, s, mats, net)
    bond0 = len(sb._bonds)
    net_index = sb.add_wire_net(net, mats["wire"], bond_kwargs={"wire": s.wire} if s.wire else None)
    basket_bonds = np.arange(bond0, len(sb._bonds))
    add_stones(sb, fill["stones"], mats["rock"], fill["centres"], fill["quaternions"], fill["velocities"],
               fill["angular_velocities"])
    info = {"net": net, "net_index": net_index, "basket_bonds": basket_bonds,
            "front_nodes": net_index[net.node_panel == net.panel_index("front")],
            "n_stones": len(fill["stones"])}
    if with_boulder:
        pts = boulder_points(seed=s.seed, mass=s.boulder_mass, density=s.rock_density,
                             n_points=s.boulder_points)
        part = build_particle(pts, s.rock_density, s.rock_radius)
        x = part.node_positions[:-1] - part.node_positions[-1]
        c = np.array([front_x - s.boulder_gap - net.contact_radius - x[:, 0].max() - part.radius, 0.5 * s.depth,
                      0.5 * s.height if s.boulder_height is None else s.boulder_height])
        setback = boulder_setback(x + c, part.radius, obstacles, s.boulder_gap) if len(obstacles) else 0.0
        c[0] -= setback
        pid = sb.add_particle(part, mats["rock"], position=c, velocity=(s.boulder_speed, 0.0, 0.0),
                              rigid=s.boulder_rigid)
        info.update(boulder=pid, boulder_mass=part.mass_properties.mass, boulder_setback=setback,
                    boulder_sieve=float(np.ptp(x, axis=0).max()))
    model, state = sb.build()
    return model, state, info


def deformation_after(result: dict, t_after: float) -> float:
    """Front-face deformation [m] ``t_after`` seconds after the first contact, linearly interpolated
    in the sampled series of a :func:`run_gabion` result (the run ends within half a step of
    ``impact_time`` after contact: up to one step past the last sample counts as the last sample)."""
    t = np.asarray(result["series"]["time"]) - result["contact_time"]
    if not t[0] <= t_after <= t[-1] + result["dt"]:
        raise ValueError(f"{t_after} s after contact is outside the sampled series ({t[0]:.4g} to {t[-1]:.4g} s)")
    return float(np.interp(t_after, t, result["series"]["deformation"]))


def _counted_stone_contacts(carried) -> np.ndarray:
    """Contacts each stone's time step row counts, from the contacts it carried at the release."""
    return np.maximum(STONE_CONTACT_HEADROOM * np.asarray(carried), MIN_STONE_CONTACTS).astype(np.float64)


def _settle_simulation(s: GabionSetup, fill: dict):
    """The released basket and fill at the start of the settle stage: ``(model, simulation, info,
    carried, stone_contacts)``, the stones' time step rows counting the contacts they carry in the
    packing; ValueError if the parts start overlapping."""
    m_s, st_s, info_s = _impact_parts(s, fill, with_boulder=False)
    sim = Simulation(m_s, st_s.copy(), dt="auto")
    n_st = info_s["n_stones"]
    carried = sim.touching_contacts_per_particle()[:n_st]
    stone_contacts = _counted_stone_contacts(carried)
    rigid_contacts = np.full(m_s.n_particles, np.nan)
    rigid_contacts[:n_st] = stone_contacts
    sim = Simulation(m_s, st_s, dt="auto", rigid_contacts=rigid_contacts)
    u_start = sim.energies()["contact_elastic"]
    if u_start > START_ENERGY_LIMIT * 0.5 * s.boulder_mass * s.boulder_speed ** 2:
        deepest = float(sim.contacts.overlap[:sim.contacts.n_cand].max())
        raise ValueError(f"gabion: the released basket and fill start with {u_start:.3g} J of contact "
                         f"energy (deepest overlap {deepest:.3g} m), more than {100 * START_ENERGY_LIMIT:g} % "
                         f"of the boulder's kinetic energy: the parts overlap; refill with these parameters")
    return m_s, sim, info_s, carried, stone_contacts


def run_settle(s: GabionSetup, fill: dict, progress=False, save: str | None = None) -> dict:
    """Stage 2: release the basket (free elastic–plastic wires), close the lid and let the filled
    basket settle on the ground for ``settle_time``; returns the settled scene (``model``, ``state``,
    ``info``), the contacts each stone carried at the release (``carried``) and the number its time
    step row counts (``stone_contacts``). ``save``: write the settled state to this HDF5 file, from
    which :func:`load_settled` restarts impact runs (a paper-dt run need not settle again).
    ``progress``: True, or a :class:`~prism.progress.StagedProgress` shared over the scene."""
    t_wall = time.perf_counter()
    own = progress is True
    display = _display(progress)
    m_s, sim, info_s, carried, stone_contacts = _settle_simulation(s, fill)
    _message(display, f"gabion settle: basket {info_s['net'].n_nodes} nodes / {len(info_s['basket_bonds'])} "
             f"wires, {fill['n_stones']} stones (at most {int(carried.max(initial=0))} contacts on a stone; the "
             f"time step counts {STONE_CONTACT_HEADROOM:g} x each stone's, at least {MIN_STONE_CONTACTS}), "
             f"dt = {sim.dt:.3g} s, {s.settle_time} s")
    if display is not None:      # the impact follows at the given dt, or at about this one
        later = 0.0 if own else _later_stage_steps(s, sim.dt if isinstance(s.dt, str) else float(s.dt), ("impact",))
        display.stage(sim, "settle", steps=s.settle_time / sim.dt, later=later)
    if s.settle_time > 0:
        sim.run(duration=s.settle_time, chunk=2000, progress=display or False)
    if save:
        save_stage(save, m_s, sim.state, sim.energies(), sim.dt, "gabion-settled",
                   {"gabion_settle": s.settle_key(), "carried": carried.tolist()})
    if own:
        display.close(sim)
    return {"model": m_s, "state": sim.state, "info": info_s, "carried": carried,
            "stone_contacts": stone_contacts, "dt": sim.dt, "wall_time_s": time.perf_counter() - t_wall,
            "saved": save, "loaded": False}


def load_settled(path: str, s: GabionSetup, fill: dict) -> dict:
    """The settled scene of a file written by ``run_settle(save=...)`` for the same parameters
    (:meth:`GabionSetup.settle_key`) and ``fill``; the same keys as :func:`run_settle`."""
    from ..io import load_state
    traj = read_stage(path, "gabion_settle", s.settle_key(), "a settled gabion file", "the settled state")
    m_s, _, info_s = _impact_parts(s, fill, with_boulder=False)
    state = load_state(path)
    if state.pos.shape != (m_s.n_nodes, 3) or state.bond_broken.shape != (m_s.n_bonds,):
        raise ValueError(f"{path}: the settled state does not match this fill ({len(state.pos)} nodes saved, "
                         f"{m_s.n_nodes} built)")
    carried = np.asarray(traj.parameters["carried"], dtype=np.int64)
    if len(carried) != info_s["n_stones"]:
        raise ValueError(f"{path}: {len(carried)} stones saved, the fill has {info_s['n_stones']}")
    stone_contacts = _counted_stone_contacts(carried)
    return {"model": m_s, "state": state, "info": info_s, "carried": carried, "stone_contacts": stone_contacts,
            "dt": float(traj.attrs["dt"]), "wall_time_s": 0.0, "saved": path, "loaded": True}


def impact_simulation(s: GabionSetup, fill: dict, settled: dict, force_dt: bool = False):
    """The impact stage's scene at its start: the settled basket and fill (``settled``, from
    :func:`run_settle` or :func:`load_settled`) with the boulder ``boulder_gap`` in front of the
    settled front face; returns ``(model, simulation, info)`` (the stones' time step rows count the
    contacts they carried at the release; the boulder keeps the per-vertex rule)."""
    m_s, info_s, settled_state = settled["model"], settled["info"], settled["state"]
    front_x = float(settled_state.pos[info_s["front_nodes"], 0].min())
    stones = []
    for p in range(info_s["n_stones"]):
        idx = m_s.particle_node_indices(p)[:-1]          # vertex nodes (the centroid node is last)
        stones.append((settled_state.pos[idx], float(m_s.node_radius[idx].max())))
    model, state, info = _impact_parts(s, fill, with_boulder=True, front_x=front_x, obstacles=stones)
    n0 = m_s.n_nodes
    for name in ("pos", "vel", "quat", "angmom"):
        getattr(state, name)[:n0] = getattr(settled_state, name)
    nb0 = m_s.n_bonds
    for name in ("bond_broken", "bond_plastic_elongation", "bond_plastic_path", "bond_axial_force"):
        getattr(state, name)[:nb0] = getattr(settled_state, name)
    rigid_contacts = np.full(model.n_particles, np.nan)
    rigid_contacts[:info_s["n_stones"]] = settled["stone_contacts"]
    return model, Simulation(model, state, dt=s.dt, force_dt=force_dt, rigid_contacts=rigid_contacts), info


def _setup_dict(s: GabionSetup) -> dict:
    """The set-up as JSON-ready values (the wire material as a dict)."""
    return {k: (dataclasses.asdict(v) if isinstance(v, WireMaterial) else v) for k, v in dataclasses.asdict(s).items()}


class _ImpactProbe:
    """The impact stage's measurements, sampled by :meth:`sample` every ``sample_time``: front-face
    deformation, boulder position, velocity, contact force and kinetic energy, wire energies, the
    energy balance, the first contact, and the most contacts a stone carried."""

    def __init__(self, s: GabionSetup, model, sim, info):
        state = sim.state
        self.s, self.model, self.info = s, model, info
        self.boulder_nodes = model.particle_node_indices(info["boulder"])
        self.bm = int(model.particle_centroid_node[info["boulder"]])
        self.stone_nodes = np.concatenate([model.particle_node_indices(k) for k in range(info["n_stones"])]) \
            if info["n_stones"] else np.zeros(0, np.int64)
        self.wire_nodes = info["net_index"]
        self.front = info["front_nodes"]
        self.x_front0 = state.pos[self.front, 0].copy()
        self.e0 = sim.energies()
        self.ke0 = {k: group_kinetic_energy(model, state, getattr(self, f"{k}_nodes"))
                    for k in ("boulder", "stone", "wire")}
        self.series = Series(("time", "deformation", "boulder_x", "boulder_vx", "contact_force",
                              "boulder_kinetic", "wire_elastic", "plastic_work", "balance"))
        self.t_contact = self.t_end = None
        self.finished = False           # impact_time has passed since the first contact
        self.peak_carried = np.zeros(info["n_stones"], dtype=np.int64)   # most contacts each stone carried
        self.peak_candidates = 0

    def sample(self, sim) -> bool:
        """Record the current state; True once ``impact_time`` has passed since the first contact.
        RuntimeError if the boulder has not touched the basket ten flight times after the start."""
        s, st = self.s, sim.state
        f = np.linalg.norm(sim.force[self.boulder_nodes].sum(axis=0))
        # first contact: a force on the boulder above 1e-3 of its weight (a bonded boulder's
        # internal bond forces sum to round-off, ~1e-22 N, not to zero)
        if self.t_contact is None and f > 1e-3 * self.info["boulder_mass"] * 9.81:
            self.t_contact = st.time
            self.t_end = self.t_contact + s.impact_time
        e = sim.energies()
        self.peak_carried = np.maximum(self.peak_carried, sim.touching_contacts_per_particle()[:self.info["n_stones"]])
        self.peak_candidates = max(self.peak_candidates, sim.contacts.n_cand)
        self.series.add(time=st.time, deformation=face_displacement(st.pos, self.front, self.x_front0),
                        boulder_x=float(st.pos[self.bm, 0]), boulder_vx=float(st.vel[self.bm, 0]),
                        contact_force=float(f),
                        boulder_kinetic=group_kinetic_energy(self.model, st, self.boulder_nodes),
                        wire_elastic=e["bond_elastic"], plastic_work=e["plastic_work"], balance=e["balance"])
        if self.t_end is not None and st.time >= self.t_end - 0.5 * sim.dt:
            self.finished = True
            return True
        if self.t_contact is None and st.time > 10 * (s.boulder_gap + 0.1) / s.boulder_speed:
            raise RuntimeError("gabion: the boulder never touched the basket")
        return False

    def energy(self, sim) -> dict:
        """The impact stage's energy terms from its start to ``sim``'s state [J]."""
        st, e, e0 = sim.state, sim.energies(), self.e0
        ke = {k: group_kinetic_energy(self.model, st, getattr(self, f"{k}_nodes")) for k in ("boulder", "stone", "wire")}
        return {
            "boulder_kinetic_initial": self.ke0["boulder"], "boulder_kinetic_final": ke["boulder"],
            "gravel_kinetic_change": ke["stone"] - self.ke0["stone"],
            "wire_kinetic_change": ke["wire"] - self.ke0["wire"],
            "wire_elastic_change": e["bond_elastic"] - e0["bond_elastic"],
            "wire_plastic_work": e["plastic_work"] - e0["plastic_work"],
            "other_dissipation": (e["dissipated"] - e0["dissipated"]) - (e["plastic_work"] - e0["plastic_work"]),
            "contact_elastic_change": e["contact_elastic"] - e0["contact_elastic"],
            "gravity_potential_change": e["gravity_potential"] - e0["gravity_potential"],
            "balance_error": e["balance"], "balance_error_relative": abs(e["balance"]) / self.ke0["boulder"],
        }


def _impact_time_bound(s: GabionSetup) -> float:
    """A duration [s] the impact stage never reaches: the probe stops it ``impact_time`` after the
    first contact, which comes within ten flight times (else it raises), each end a sample late at
    most; twice that."""
    return 2.0 * (10 * (s.boulder_gap + 0.1) / s.boulder_speed + s.impact_time + 2 * s.sample_time)


def run_gabion(s: GabionSetup = GabionSetup(), fill: dict | None = None, output: str | None = None,
               frame_every: int = 500, progress=False, force_dt: bool = False,
               settled: dict | None = None, save_settled: str | None = None, snapshot: bool = False) -> dict:
    """All three stages, or settle and impact from a given ``fill``, or the impact alone from a
    ``settled`` scene (:func:`run_settle`, :func:`load_settled`; its fill must be the given one);
    ``save_settled``: save the settled state (see :func:`run_settle`). ``progress``: True for one
    display on stderr over the stages run, or a :class:`~prism.progress.StagedProgress` the caller
    shares with stages run before (closed at the end of the impact, the scene's last stage).
    ``snapshot``: the result also holds ``snapshot`` (the impact scene's ``model`` and its node
    positions ``pos_start`` and ``pos_end``; not JSON), which :func:`plot` draws. Returns the results
    (SI units)."""
    display = _display(progress)
    if fill is None:
        if display is not None:
            display.reserve = _after_fill(s)
        fill = run_fill(s, progress=display)
    t_wall = time.perf_counter()
    if settled is None:
        if display is not None:
            display.reserve = 0.0
        settled = run_settle(s, fill, progress=display, save=save_settled)
    model, sim, info = impact_simulation(s, fill, settled, force_dt=force_dt)
    probe = _ImpactProbe(s, model, sim, info)
    pos_start = sim.state.pos.copy() if snapshot else None
    writer = None
    if output:
        from ..io import TrajectoryWriter
        writer = TrajectoryWriter(output, model, dt=sim.dt, frame_every=frame_every, scene="gabion",
                                  parameters=_setup_dict(s))
    _message(display, f"gabion impact: {model.n_nodes} nodes, {model.n_bonds} bonds, dt = {sim.dt:.3g} s "
             f"(critical estimate {sim.critical.dt_crit:.3g} s), {s.impact_time} s after contact")
    if display is not None:
        display.reserve = 0.0
        display.stage(sim, "impact", steps=_later_stage_steps(s, sim.dt, ("impact",)))
    t_imp = time.perf_counter()
    every = max(1, int(round(s.sample_time / sim.dt)))         # steps between samples
    try:
        # the probe samples every `every` steps and stops the run impact_time after the first contact
        sim.run(duration=_impact_time_bound(s), writer=writer, frame_every=frame_every,
                progress=display or False, callback=probe.sample, callback_every=every)
        if not probe.finished:
            raise RuntimeError(f"gabion: the impact stage did not end within {_impact_time_bound(s):.3g} s")
    finally:
        if writer is not None:
            writer.close()
    impact_wall = time.perf_counter() - t_imp
    if display is not None:
        display.close(sim)
    walls = {"wall_time_s": time.perf_counter() - t_wall + fill["wall_time_s"], "impact_wall_time_s": impact_wall}
    res = _impact_result(s, fill, settled, sim, probe, output, walls)
    if snapshot:
        res["snapshot"] = {"model": model, "pos_start": pos_start, "pos_end": sim.state.pos.copy()}
    return res


def _impact_result(s: GabionSetup, fill: dict, settled: dict, sim, probe: _ImpactProbe, output, walls: dict) -> dict:
    """The results of a :func:`run_gabion` run (see the module's docstring) from its end state."""
    st, info = sim.state, probe.info
    tt, d, bx = probe.series.array("time"), probe.series.array("deformation"), probe.series.array("boulder_x")
    after = tt >= probe.t_contact
    x_at_contact = bx[np.argmax(after)]
    carried, stone_contacts = settled["carried"], settled["stone_contacts"]
    n_st = info["n_stones"]
    bonds = info["basket_bonds"]
    broken = st.bond_broken[bonds].astype(bool)
    return {
        "scene": "gabion", "setup": _setup_dict(s),
        "dt": sim.dt, "dt_critical_estimate": sim.critical.dt_crit, "steps": st.step,
        "dt_limit": str(sim.critical), "max_stone_contacts_in_fill": int(carried.max(initial=0)),
        "stone_contacts_in_dt_estimate_max": float(stone_contacts.max(initial=0.0)),
        "stone_contacts_in_dt_estimate_min": float(stone_contacts.min()) if n_st else 0.0,
        "max_stone_contacts_in_impact": int(probe.peak_carried.max(initial=0)),
        "contact_candidates_max": int(probe.peak_candidates), "contact_candidate_capacity": len(sim.contacts.cand),
        "contact_refreshes": int(sim.contacts.refreshes),
        "stone_contact_use_max": float((probe.peak_carried / stone_contacts).max(initial=0.0)),
        "n_nodes": probe.model.n_nodes, "n_bonds": probe.model.n_bonds, "basket_nodes": int(len(probe.wire_nodes)),
        "basket_wires": int(len(bonds)), "front_nodes": int(len(probe.front)),
        "n_stones": n_st, "stone_mass": fill["stone_mass"], "porosity": fill["porosity"],
        "porosity_hull": fill["porosity_hull"],
        "fill": {k: v for k, v in fill.items() if k not in ("stones", "centres", "quaternions", "velocities",
                                                           "angular_velocities", "kept_mask")},
        "boulder_mass": info["boulder_mass"], "boulder_size": info["boulder_sieve"],
        "boulder_setback": info["boulder_setback"],
        "contact_time": probe.t_contact, "deformation_at_end": float(d[-1]),
        "max_deformation": float(d.max()),
        "time_of_max_deformation_after_contact": float(tt[d.argmax()] - probe.t_contact),
        "penetration": float((bx[after] - x_at_contact).max()),
        "rebound_velocity": float(st.vel[probe.bm, 0]),
        "peak_contact_force": float(max(probe.series["contact_force"])),
        "broken_wires": int(broken.sum()), "yielded_wires": int((st.bond_plastic_path[bonds] > 0).sum()),
        "energy": probe.energy(sim), "series": dict(probe.series),
        "wall_time_s": walls["wall_time_s"], "fill_wall_time_s": fill["wall_time_s"],
        "settle_wall_time_s": settled["wall_time_s"], "settle_loaded": bool(settled["loaded"]),
        "settle_dt": settled["dt"], "impact_wall_time_s": walls["impact_wall_time_s"],
        "impact_steps_per_second": st.step / walls["impact_wall_time_s"], "paper": PAPER, "output": output,
    }
def draw_deformed_basket(fig, ax, model, pos_start, pos_end, res: dict, title: str = "") -> None:
    """The impact scene at its end on the 3-D axes ``ax`` of ``fig`` (:func:`prism.plot.draw_scene`):
    stones and boulder shaded, the ground left out, the wires coloured by their displacement along x
    (the impact direction) since the impact's start [mm], so that the front face's deformation
    shows, with a colour bar and a title (``title`` first) from the :func:`run_gabion` result ``res``."""
    from ..plot import draw_scene, set_limits
    ux = (np.asarray(pos_end)[:, 0] - np.asarray(pos_start)[:, 0]) * 1e3
    sm = draw_scene(ax, model, pos_end, node_values=ux, cmap="plasma", vmin=0.0,
                    vmax=float(np.ceil(res["max_deformation"] * 1e3)), skip_fixed_facets=True)
    set_limits(ax, (-0.6, -0.1, 0.0), (1.1, 0.6, 1.1))
    ax.view_init(elev=20, azim=-140)
    fig.colorbar(sm, ax=ax, shrink=0.6, label="wire displacement along x [mm]")
    ax.set_title(f"{title}{res['setup']['impact_time']:.3g} s after contact: front face "
                 f"{res['deformation_at_end'] * 1e3:.1f} mm", fontsize=9)


def plot(res: dict, path: str) -> None:
    """Deformation, boulder velocity and contact force, and the energy terms against time (PNG);
    with a ``snapshot`` in ``res`` (``run_gabion(snapshot=True)``), beside them the basket at the end
    of the impact, the wires coloured by their displacement (:func:`draw_deformed_basket`)."""
    from ..plot import pyplot
    plt = pyplot()
    snap = res.get("snapshot")
    fig = plt.figure(figsize=(14, 9) if snap else (7, 9))
    grid = fig.add_gridspec(3, 2 if snap else 1)
    ax = [fig.add_subplot(grid[0, 0])]
    ax += [fig.add_subplot(grid[k, 0], sharex=ax[0]) for k in (1, 2)]
    _plot_series(ax, res)
    if snap:
        draw_deformed_basket(fig, fig.add_subplot(grid[:, 1], projection="3d"), snap["model"], snap["pos_start"],
                             snap["pos_end"], res)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_series(ax, res: dict) -> None:
    """The three time-series panels of :func:`plot`."""
    sr = res["series"]
    t = (np.array(sr["time"]) - res["contact_time"]) * 1e3
    ax[0].plot(t, np.array(sr["deformation"]) * 1e3, label="front-face deformation")
    ax[0].axhline(PAPER["max_horizontal_deformation_m"] * 1e3, ls="--", c="k", label="paper (max)")
    ax[0].set_ylabel("mm")
    ax[0].legend()
    ax[1].plot(t, np.array(sr["contact_force"]) / 1e3, label="contact force on boulder")
    ax[1].set_ylabel("kN")
    ax2 = ax[1].twinx()
    ax2.plot(t, sr["boulder_vx"], c="C1", label="boulder v_x")
    ax2.set_ylabel("m/s")
    ax[1].legend(loc="upper left")
    ax2.legend(loc="upper right")
    for key, lab in (("boulder_kinetic", "boulder kinetic"), ("wire_elastic", "wire elastic"),
                     ("plastic_work", "wire plastic work"), ("balance", "balance error")):
        ax[2].plot(t, sr[key], label=lab)
    ax[2].set_ylabel("J")
    ax[2].set_xlabel("time after first contact [ms]")
    ax[2].legend()


def check_impact_dt(s: GabionSetup, force_dt: bool = False) -> None:
    """Refuse, before the fill, a given impact ``dt`` above the critical time step estimate of the
    impact scene without its gravel (basket, ground, boulder): the full scene's estimate is at most
    that (stones only add stiff rows), so such a dt would be refused after the fill and settle
    stages anyway. A dt that passes may still be refused at the impact stage."""
    if isinstance(s.dt, str) or force_dt:
        return
    empty = {"stones": [], "centres": np.zeros((0, 3)), "quaternions": np.zeros((0, 4)),
             "velocities": np.zeros((0, 3)), "angular_velocities": np.zeros((0, 3))}
    model, state, _ = _impact_parts(s, empty, with_boulder=True)
    try:
        Simulation(model, state, dt=s.dt)
    except TimeStepTooLarge as exc:
        raise TimeStepTooLarge(f"gabion --dt, checked before the fill: {exc}") from None


def setup_from_args(a) -> GabionSetup:
    """The scene's set-up from the parsed command line (raises ValueError on bad values)."""
    s = QUICK if a.quick else GabionSetup()
    changes = {k: v for k, v in (("mesh", a.mesh), ("seed", a.seed), ("fill_settle_time", a.fill_settle_time),
                                 ("impact_time", a.impact_time), ("boulder_speed", a.speed)) if v is not None}
    changes["dt"] = a.dt
    if a.deformable_boulder:
        changes["boulder_rigid"] = False
    if a.elastic_wire:
        changes["wire"] = None
    if changes.get("mesh") == "hexagonal":
        changes["opening"] = None
    return dataclasses.replace(s, **changes)


def parser():
    """The command line of ``python -m prism.scenes.gabion``."""
    ap = scene_parser("python -m prism.scenes.gabion",
                      "Gabion barrier under a 75 kg boulder impact (PRISM paper section 3).")
    ap.add_argument("--quick", action="store_true", help="coarse version (square mesh, fewer stones)")
    ap.add_argument("--mesh", choices=("hexagonal", "square"), default=None)
    ap.add_argument("--seed", type=whole(0), default=None)
    ap.add_argument("--fill", metavar="FILE.h5", type=input_file, default=None,
                    help="load the packed fill from this file")
    ap.add_argument("--save-fill", metavar="FILE.h5", type=output_file, default=None, help="save the packed fill here")
    ap.add_argument("--settled", metavar="FILE.h5", type=input_file, default=None,
                    help="start the impact from this settled state (needs the --fill it was settled from)")
    ap.add_argument("--save-settled", metavar="FILE.h5", type=output_file, default=None,
                    help="save the settled state (after the basket's release) here")
    ap.add_argument("--fill-settle-time", type=number(0.0, what="a time [s]"), default=None,
                    help="extra settling time of each deposition batch after its fall [s]")
    positive = number(0.0, low_open=True, what="a positive number")
    ap.add_argument("--impact-time", type=positive, default=None, help="duration after first contact [s]")
    ap.add_argument("--speed", type=positive, default=None, help="boulder speed [m/s]")
    ap.add_argument("--deformable-boulder", action="store_true", help="bonded PRISM boulder")
    ap.add_argument("--elastic-wire", action="store_true", help="no wire plasticity or rupture")
    add_plot_option(ap, "plot the time series and the basket at the end of the impact (matplotlib)")
    return ap


def _run_stages(a, s: GabionSetup, display) -> dict:
    """The stages the command line asks for (fill or its file, settle or its file, impact), under
    one progress display (None: quiet)."""
    if a.fill:
        fill = load_fill(a.fill, s)
    else:
        if display is not None:
            display.reserve = _after_fill(s)
        fill = run_fill(s, progress=display or False, save=a.save_fill)
    settled = load_settled(a.settled, s, fill) if a.settled else None
    return run_gabion(s, fill=fill, output=a.output, frame_every=a.frame_every, progress=display or False,
                      force_dt=a.force_dt, settled=settled, save_settled=a.save_settled, snapshot=bool(a.plot))


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    notice = announce_compile(a.quiet)
    # on stderr: stdout stays one JSON object with --json
    display = None if a.quiet else StagedProgress(label="gabion", on_start=notice.done)
    if plot_unavailable(a.plot):
        return 2
    try:
        s = setup_from_args(a)
        if a.settled and not a.fill:
            raise ValueError("--settled needs the --fill file the state was settled from")
        if a.settled and a.save_settled:
            raise ValueError("--settled and --save-settled: give one of them")
        check_impact_dt(s, a.force_dt)
        r = _run_stages(a, s, display)
    except run_errors as exc:
        return fail(exc)
    en = r["energy"]
    lines = [
        "PRISM gabion barrier under boulder impact (paper section 3)" + (" [quick]" if a.quick else ""),
        f"  basket {r['setup']['mesh']} mesh: {r['basket_nodes']} wire nodes, {r['basket_wires']} wires; "
        f"{r['n_stones']} stones ({r['stone_mass']:.0f} kg, porosity {r['porosity']:.3f} rounded, {r['porosity_hull']:.3f} hulls); "
        f"boulder {r['boulder_mass']:.1f} kg",
        f"  dt = {r['dt']:.3g} s (critical estimate {r['dt_critical_estimate']:.3g} s), {r['steps']} impact steps; "
        f"a stone carried at most {r['max_stone_contacts_in_impact']} contacts, "
        f"{100 * r['stone_contact_use_max']:.0f} % of the number its time step row counts",
        f"  front-face deformation {r['setup']['impact_time']:.3g} s after contact: "
        f"{r['deformation_at_end']:.4f} m, maximum {r['max_deformation']:.4f} m "
        f"(paper: {PAPER['max_horizontal_deformation_m']} m at 0.05 s)",
        f"  boulder penetration {r['penetration']:.4f} m, rebound velocity {r['rebound_velocity']:.3f} m/s, "
        f"peak contact force {r['peak_contact_force'] / 1e3:.1f} kN",
        f"  wires: {r['broken_wires']} broken, {r['yielded_wires']} yielded",
        f"  energy: boulder {en['boulder_kinetic_initial']:.1f} -> {en['boulder_kinetic_final']:.1f} J; "
        f"wire elastic {en['wire_elastic_change']:+.1f} J, plastic {en['wire_plastic_work']:.1f} J, "
        f"friction/other {en['other_dissipation']:.1f} J, gravel KE {en['gravel_kinetic_change']:+.1f} J, "
        f"wire KE {en['wire_kinetic_change']:+.1f} J, gravity {en['gravity_potential_change']:+.1f} J, "
        f"contact elastic {en['contact_elastic_change']:+.1f} J; balance error "
        f"{en['balance_error']:.3g} J ({100 * en['balance_error_relative']:.3f} % of the boulder's)",
        f"  wall time {r['wall_time_s']:.1f} s (fill {r['fill_wall_time_s']:.1f}"
        f"{' loaded' if r['fill'].get('loaded') else ''}, settle {r['settle_wall_time_s']:.1f}"
        f"{' loaded' if r['settle_loaded'] else ''}, impact {r['impact_wall_time_s']:.1f} s at "
        f"{r['impact_steps_per_second']:,.0f} steps/s)",
    ]
    snap = r.pop("snapshot", None)           # not JSON
    emit(r, a.json, lines)
    if a.plot:
        plot(dict(r, snapshot=snap), a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
