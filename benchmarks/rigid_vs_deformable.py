"""Rigid against deformable PRISM cubes on the collision scene: usable dt, steps/s, and the wall time
needed to reach a given error in u_b.

    python benchmarks/rigid_vs_deformable.py [--levels 7] [--reference-level 8]
                                             [--tolerances 1e-3 1e-4 1e-5] [--json FILE]

For each model the runs at dt = dt_auto/2^k (k = 0 … levels − 1, dt_auto the model's automatic time
step) are timed (the second of two runs, so compilation is excluded) and compared with its own run at
dt_auto/2^reference-level. For each tolerance the table gives the largest dt of the ladder from which
every finer run stays within it (relative error of u_b; the deformable ladder is not monotone at
coarse dt, so the first run that happens to fall within a tolerance is not a dt one can use), and
that run's wall time: the wall time to that error. Also the relative change of the kinetic energy
over the collision (the rigid model has no internal vibration to absorb it). Results JSON:
``benchmarks/results/rigid_vs_deformable.json`` (or ``--json``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

if __package__ in (None, ""):     # run as a script: this worktree's prism, not an installed one
    sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]
    from _common import table, write  # noqa: E402
else:
    from ._common import table, write  # noqa: E402

from prism.scenes.collision import build_collision_scene, run_collision  # noqa: E402
from prism.simulation import Simulation  # noqa: E402

#: the collision scene's initial kinetic energy [J]: two 1000 kg cubes, one at 10 m/s
KE0 = 5e4


def usable_dt(rows, tol):
    """The run of the ladder (coarse to fine) from which every finer run is within ``tol``, or None."""
    best = None
    for row in reversed(rows):
        if not row["u_b_error"] <= tol:
            break
        best = row
    return best


def compare(levels=7, reference_level=8, tolerances=(1e-3, 1e-4, 1e-5)):
    if not 1 <= levels <= reference_level:
        raise ValueError(f"need 1 <= levels <= reference_level, got {levels}, {reference_level}")
    rows, summary = [], []
    for rigid in (False, True):
        name = "rigid" if rigid else "deformable"
        model, state, _ = build_collision_scene(rigid=rigid)
        dt_auto = Simulation(model, state, dt="auto").dt
        ref = run_collision(dt=dt_auto / 2 ** reference_level, rigid=rigid)
        ladder = []
        for k in range(levels):
            dt = dt_auto / 2 ** k
            run_collision(dt=dt, rigid=rigid)
            r = run_collision(dt=dt, rigid=rigid)
            ladder.append({"model": name, "dt": dt, "dt_over_auto": 2.0 ** -k, "steps": r["steps"],
                           "wall_s": r["wall_time_s"], "steps_per_s": r["steps_per_second"], "u_b": r["u_b"],
                           "u_b_error": abs(r["u_b"] - ref["u_b"]) / ref["u_b"],
                           "kinetic_energy_change": (r["kinetic_energy_after"] - KE0) / KE0})
        rows += ladder
        entry = {"model": name, "dt_auto": dt_auto, "steps_per_s_at_auto": ladder[0]["steps_per_s"],
                 "reference_dt": dt_auto / 2 ** reference_level, "reference_u_b": ref["u_b"],
                 "reference_wall_s": ref["wall_time_s"]}
        for tol in tolerances:
            hit = usable_dt(ladder, tol)
            entry[f"dt_to_{tol:g}"] = hit["dt"] if hit else None
            entry[f"wall_s_to_{tol:g}"] = hit["wall_s"] if hit else None
        summary.append(entry)
    return rows, summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, default=7, help="runs at dt_auto/2^k, k < LEVELS (default 7)")
    ap.add_argument("--reference-level", type=int, default=8,
                    help="the reference run at dt_auto/2^K (default 8)")
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5],
                    help="relative errors of u_b to report the usable dt and wall time for")
    ap.add_argument("--json", default=None, help="output file (default benchmarks/results/rigid_vs_deformable.json)")
    a = ap.parse_args(argv)
    rows, summary = compare(a.levels, a.reference_level, tuple(a.tolerances))
    print(table(rows, [("model", "model", "s"), ("dt", "dt [s]", ".3g"), ("steps", "steps", "d"),
                       ("steps_per_s", "steps/s", ",.0f"), ("wall_s", "wall [s]", ".4f"),
                       ("u_b", "u_b", ".7f"), ("u_b_error", "u_b error", ".2e"),
                       ("kinetic_energy_change", "KE after − before (rel.)", ".2e")]))
    cols = [("model", "model", "s"), ("dt_auto", "dt auto [s]", ".3g"),
            ("steps_per_s_at_auto", "steps/s at dt auto", ",.0f"), ("reference_u_b", "reference u_b", ".7f")]
    for tol in a.tolerances:
        cols += [(f"dt_to_{tol:g}", f"dt within {tol:g} [s]", ".3g"),
                 (f"wall_s_to_{tol:g}", f"wall to {tol:g} [s]", ".4f")]
    print()
    shown = [{k: (float("nan") if v is None else v) for k, v in e.items()} for e in summary]
    print(table(shown, cols))
    print("(a dt 'within' a tolerance: from it on, every finer run of the ladder is within it; "
          "nan: not reached in the ladder)")
    out = {"rows": rows, "summary": summary, "levels": a.levels, "reference_level": a.reference_level,
           "tolerances": list(a.tolerances)}
    print(f"written {write('rigid_vs_deformable', out, a.json)}")


if __name__ == "__main__":
    main()
