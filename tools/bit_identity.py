"""Do two versions of the code give the same trajectories to the bit? A probe for refactors that
must not change behaviour.

    python tools/bit_identity.py TREE_A TREE_B [TREE ...] [--scenes NAME ...] [--steps-scale S]
                                 [--workdir DIR] [--json FILE]
    python tools/bit_identity.py TREE --json FILE.json        # one tree's hashes, kept
    python tools/bit_identity.py TREE --against FILE.json     # against the first tree of that run

Each TREE is a checkout of this repository. Its ``prism`` package is copied to
``<workdir>/tree<k>/prism`` (so that nothing is written into the checkout; an unchanged copy keeps
its Numba cache, the first run of a copy compiles for minutes) and the scenes run in a subprocess
with ``PYTHONPATH`` on that copy. Every scene runs a fixed number of steps and gives a SHA-256 of
its final state: positions, velocities, orientations, angular momenta, the bonds' broken flags,
break log and plastic state, the running totals (external work, dissipation, plastic work), the
last force evaluation's energies, the forces and torques, and the contacts' candidates and
history. The scenes cover the kernels:

* ``collision``: the two deformable cubes of :mod:`prism.scenes.collision` (1 mm apart) collide;
* ``collision-rigid``: the same with rigid cubes;
* ``torque``: the couple of :mod:`prism.scenes.torque` spins up a deformable cube (loads);
* ``pile-deformable``, ``pile-rigid``: the settling pile (:func:`prism.scenes.settling.settling_scene`,
  friction 30°, restitution 0.5, local damping 0.2) of 27 deformable and 64 rigid cubes;
* ``pile-deformable-ranges``, ``pile-rigid-ranges``: the same with every threshold of the parallel
  paths at zero (contact chunks, bond ranges, node ranges, the refresh's ranges), 2 and 3 ranges;
* ``rocks-breaking``: eight deformable random rocks thrown together, their bonds elastic–plastic with
  hardening, rupture and strength limits low enough that bonds yield, rupture and break;
* ``wire-net``: a free double-twisted hexagonal panel with gabion wire (plasticity), random
  velocities, falling on a fixed box under gravity with friction, its bonds in 3 ranges (one
  connected net: deferred bond ends).

Prints one line per scene and tree (hash, steps, what the scene exercised) and whether all trees
agree; exits 1 if any hash differs.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENES = ("collision", "collision-rigid", "torque", "pile-deformable", "pile-rigid", "pile-deformable-ranges",
          "pile-rigid-ranges", "rocks-breaking", "wire-net")


# ----------------------------------------------------------------------------- the worker (one tree)
def _digest_state(sim) -> tuple[str, dict]:
    """SHA-256 of the simulation's final state (see the module docstring) and a few counts."""
    import numpy as np
    s, c = sim.state, sim.contacts
    h = hashlib.sha256()

    def add(name, a):
        a = np.ascontiguousarray(a)
        h.update(name.encode() + b"\0" + str(a.dtype).encode() + str(a.shape).encode() + b"\0" + a.tobytes())

    for name in ("pos", "vel", "quat", "angmom", "bond_broken", "bond_break_log", "bond_plastic_elongation",
                 "bond_plastic_path", "bond_axial_force"):
        add(name, getattr(s, name))
    add("totals", np.array([s.time, s.step, s.work_external, s.dissipated, s.plastic_work,
                            np.nan if s.dt is None else s.dt]))
    add("energies", sim.bond_energy)
    add("force", sim.force)
    add("torque", sim.torque)
    info = {"steps": int(s.step), "bonds_broken": int(s.bond_broken.sum()),
            "plastic_bonds": int((s.bond_plastic_path > 0).sum()), "dissipated": float(s.dissipated)}
    if c is not None:
        n = int(c.n_cand)
        for name in ("cand", "shear", "overlap", "fn", "active", "damp"):
            a = getattr(c, name, None)
            if a is not None:
                add("contact_" + name, a[:n])
        info.update(candidates=n, touching=int(len(c.touching())), refreshes=int(c.refreshes))
    return h.hexdigest(), info


def _ranges_everywhere(sim, k):
    """Every parallel path on, with ``k`` ranges or chunks."""
    sim.parallel_min_bonds = 0
    sim.parallel_min_nodes = 0
    sim.bond_chunks = k
    sim.node_chunks = k
    if sim.contacts is not None:
        sim.contacts.parallel_min_candidates = 0
        sim.contacts.refresh_parallel_min_candidates = 0
        sim.contacts.chunks = k


def _scene(name, scale):
    """(simulation, steps) of scene ``name``."""
    import numpy as np
    from prism.builder import SceneBuilder
    from prism.geometry import build_particle, random_rock_points
    from prism.model import GABION_WIRE, Material
    from prism.simulation import Simulation

    def steps(n):
        return max(1, int(round(n * scale)))

    if name.startswith("collision"):
        from prism.scenes.collision import build_collision_scene
        model, state, _ = build_collision_scene(gap=1e-5, rigid=name.endswith("rigid"))
        return Simulation(model, state, dt="auto"), steps(3000)
    if name == "torque":
        from prism.scenes.torque import build_torque_scene
        model, state, _ = build_torque_scene()
        return Simulation(model, state, dt="auto"), steps(3000)
    if name.startswith("pile"):
        from prism.scenes.settling import settling_scene
        rigid = "rigid" in name
        model, state = settling_scene(64 if rigid else 27, rigid=rigid)
        sim = Simulation(model, state, dt="auto")
        if name.endswith("ranges"):
            _ranges_everywhere(sim, 3 if rigid else 2)
        return sim, steps(1500)
    if name == "rocks-breaking":
        rng = np.random.default_rng(5)
        sb = SceneBuilder(gravity=(0.0, 0.0, -9.81), local_damping=0.05)
        mat = sb.add_material(Material("rock", young=1e9, density=2500.0, friction_angle=np.radians(30),
                                       restitution=0.5))
        n, spacing, speed = 8, 0.45, 20.0
        for k in range(n):
            pts = random_rock_points(int(rng.integers(1 << 30)), n_points=int(rng.integers(8, 15)), sieve=0.2)
            x = np.array([spacing * k, 0.02 * (k % 2), 0.0])
            sb.add_particle(build_particle(pts, 2500.0, 0.02, vertex_mass_fraction=0.1), mat, position=x,
                            velocity=speed * (0.5 * spacing * (n - 1) - x[0]) * np.array([1.0, 0, 0])
                            + rng.normal(size=3), angular_velocity=rng.normal(scale=5, size=3))
        model, state = sb.build()
        nb = model.n_bonds
        force_scale = model.bond_kn * model.bond_length0
        model.bond_yield_force[:] = 2e-4 * force_scale
        model.bond_hardening[:] = 0.05 * force_scale
        model.bond_rupture_strain[:] = np.where(np.arange(nb) % 3 == 0, 2e-3, np.inf)
        model.bond_strength[:, 0] = np.where(np.arange(nb) % 3 == 1, 3e-4 * force_scale, np.inf)
        model.bond_strength[:, 1] = np.where(np.arange(nb) % 3 == 2, 2e-4 * force_scale, np.inf)
        model.bond_strength[:, 2] = np.inf
        sim = Simulation(model, state, dt="auto")
        _ranges_everywhere(sim, 2)
        return sim, steps(3000)
    if name == "wire-net":
        from prism.geometry.wire_mesh import double_twisted_hexagonal_panel
        net = double_twisted_hexagonal_panel(0.6, 0.5)
        sb = SceneBuilder(gravity=(0.0, 0.0, -9.81), local_damping=0.02)
        steel = sb.add_material(Material("steel", young=2e11, density=7900.0, friction_angle=np.radians(30)))
        sb.add_wire_net(net, steel, bond_kwargs=dict(wire=GABION_WIRE))
        box_mat = sb.add_material(Material("ground", young=2e11, density=2500.0, friction_angle=np.radians(30)))
        sb.add_fixed_box((0.3, 0.25, -0.0315), (0.3, 0.3, 0.04), box_mat, 0.005)   # 1.5 mm below the net
        model, state = sb.build()
        r = np.random.default_rng(3)
        state.vel[:] = r.normal(scale=2.0, size=state.vel.shape) + np.array([0.0, 0.0, -3.0])
        state.angmom[:] = r.normal(scale=1e-9, size=state.angmom.shape)
        sim = Simulation(model, state, dt="auto")
        sim.parallel_min_bonds = 0
        sim.bond_chunks = 3
        return sim, steps(1500)
    raise SystemExit(f"unknown scene {name!r}")


def worker(names, scale) -> int:
    import numba
    import prism
    out = {"prism": prism.__file__, "threads": numba.get_num_threads(), "scenes": {}}
    for name in names:
        t = time.perf_counter()
        sim, n = _scene(name, scale)
        sim.run(n_steps=n)
        digest, info = _digest_state(sim)
        info["seconds"] = round(time.perf_counter() - t, 1)
        out["scenes"][name] = {"sha256": digest, **info}
        print(json.dumps({"progress": name, **out["scenes"][name]}), file=sys.stderr, flush=True)
    print(json.dumps(out))
    return 0


# ----------------------------------------------------------------------------- the driver
def _copy_tree(tree: str, dst: Path) -> Path:
    """Copy ``tree``'s prism package to ``dst/prism`` unless the copy there has the same sources."""
    src = Path(tree).resolve() / "prism"
    if not (src / "__init__.py").is_file():
        raise SystemExit(f"{tree}: no prism package there")
    digest = hashlib.sha1(b"".join(f.relative_to(src).as_posix().encode() + b"\0" + f.read_bytes()
                                   for f in sorted(src.rglob("*.py")))).hexdigest()
    pkg = dst / "prism"
    stamp = dst / ".source_sha1"
    if not (stamp.is_file() and stamp.read_text() == digest and pkg.is_dir()):
        if pkg.exists():
            shutil.rmtree(pkg)
        dst.mkdir(parents=True, exist_ok=True)
        shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("*.nbi", "*.nbc", "*.pyc", "__pycache__"))
        stamp.write_text(digest)
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="*", help="two or more checkouts of this repository")
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    ap.add_argument("--steps-scale", type=float, default=1.0, help="multiply every scene's steps by this")
    ap.add_argument("--workdir", default=str(Path(tempfile.gettempdir()) / "prism_bit_identity"),
                    help="where the trees' copies (and their Numba caches) are kept")
    ap.add_argument("--json", default=None, help="write the results here as JSON")
    ap.add_argument("--against", default=None, metavar="FILE.json",
                    help="compare with the first tree of an earlier run's --json (its scenes and steps)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        return worker(a.scenes, a.steps_scale)
    reference = None
    if a.against:
        reference = json.loads(Path(a.against).read_text())["results"][0]
        missing = [n for n in a.scenes if n not in reference["scenes"]]
        if missing:
            ap.error(f"--against {a.against} has no hash of {', '.join(missing)}")
        if reference.get("steps_scale", 1.0) != a.steps_scale:
            ap.error(f"--against {a.against} was run at --steps-scale {reference.get('steps_scale', 1.0)}")
    if not a.trees:
        ap.error("give one or more trees (one alone gives its hashes, to compare later with --against)")
    if not a.steps_scale > 0:
        ap.error("--steps-scale must be positive")
    results = [] if reference is None else [dict(reference, tree=f"{reference['tree']} ({a.against})")]
    for k, tree in enumerate(a.trees):
        where = _copy_tree(tree, Path(a.workdir) / f"tree{k}")
        env = dict(os.environ, PYTHONPATH=str(where))
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--steps-scale", str(a.steps_scale),
               "--scenes", *a.scenes]
        t = time.perf_counter()
        print(f"{tree}: running {len(a.scenes)} scenes (copy in {where}) ...", flush=True)
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True, cwd=str(where))
        if proc.returncode != 0:
            print(f"{tree}: the worker failed (exit {proc.returncode})")
            return 2
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        if not res["prism"].startswith(str(where)):
            print(f"{tree}: the worker imported {res['prism']}, not the copy")
            return 2
        res["tree"] = tree
        res["steps_scale"] = a.steps_scale
        results.append(res)
        print(f"{tree}: done in {time.perf_counter() - t:.0f} s on {res['threads']} threads", flush=True)
    all_same = True
    print()
    for name in a.scenes:
        hashes = [r["scenes"][name]["sha256"] for r in results]
        same = len(set(hashes)) == 1
        all_same &= same
        ref = results[0]["scenes"][name]
        what = ", ".join(f"{k} {ref[k]}" for k in ("steps", "touching", "refreshes", "bonds_broken", "plastic_bonds")
                         if k in ref)
        print(f"{name:24s} {'same' if same else 'DIFFERENT':9s} {hashes[0][:16]}  ({what})")
        if not same:
            for r, hsh in zip(results, hashes):
                print(f"    {hsh}  {r['tree']}")
    print(f"\nall scenes identical to the bit: {'yes' if all_same else 'NO'}")
    if a.json:
        Path(a.json).write_text(json.dumps({"trees": a.trees, "results": results, "identical": all_same}, indent=1))
    return 0 if all_same else 1


if __name__ == "__main__":
    sys.exit(main())
