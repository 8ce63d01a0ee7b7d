"""Demo: ``python -m prism.geometry`` prints a rock's mass properties and topology counts."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from . import box_points, boulder_points, build_particle, cube_points, random_rock_points


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m prism.geometry", description=__doc__)
    ap.add_argument("--shape", choices=["cube", "box", "rock", "boulder"], default="rock")
    ap.add_argument("--size", type=float, default=0.15,
                    help="cube side, box x-size, or rock sieve diameter [m] (default 0.15)")
    ap.add_argument("--mass", type=float, default=75.0, help="boulder mass [kg] (default 75)")
    ap.add_argument("--seed", type=int, default=0, help="random seed for rocks (default 0)")
    ap.add_argument("--points", type=int, default=24, help="points in a random rock's cloud (default 24)")
    ap.add_argument("--density", type=float, default=2500.0, help="kg/m^3 (default 2500)")
    ap.add_argument("--radius", type=float, default=0.02, help="node/connection radius [m] (default 0.02)")
    ap.add_argument("--vertex-mass-fraction", type=float, default=0.01)
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a = ap.parse_args(argv)
    if a.shape == "cube":
        pts = cube_points(a.size)
    elif a.shape == "box":
        pts = box_points(a.size, 0.5 * a.size, 0.25 * a.size)
    elif a.shape == "rock":
        pts = random_rock_points(a.seed, n_points=a.points, sieve=a.size, density=a.density)
    else:
        pts = boulder_points(a.seed, mass=a.mass, density=a.density, n_points=a.points)
    try:
        particle = build_particle(pts, a.density, a.radius, a.vertex_mass_fraction)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    info = {"shape": a.shape, **particle.summary()}
    if a.json:
        print(json.dumps(info))
        return 0
    np.set_printoptions(precision=6, suppress=True)
    mp = particle.mass_properties
    print(f"PRISM particle ({a.shape}): {mp.report.summary()}")
    print(f"  mass      {mp.mass:.6g} kg    volume {mp.volume:.6g} m^3    density {mp.density:g} kg/m^3")
    print(f"  centroid  {mp.centroid} m")
    print(f"  inertia about centroid [kg m^2]\n{mp.inertia}")
    print(f"  principal moments {mp.principal_moments} kg m^2")
    print(f"  principal axes (columns)\n{mp.principal_axes}")
    print(f"  quaternion (w, x, y, z) {mp.quaternion}")
    print(f"  topology: {particle.n_vertices} vertex nodes + 1 centroid node, {len(particle.edges)} edge "
          f"connections, {len(particle.spokes)} spokes, {len(particle.facets)} pfacets")
    print(f"  centroid node: {particle.node_mass[-1]:.6g} kg, principal inertia {particle.node_inertia[-1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
