"""Rigid against deformable PRISM cubes on the collision scene: usable dt, steps/s, and the wall time
needed to reach a given error in u_b.

    python benchmarks/rigid_vs_deformable.py

For each model the reference u_b is its own run at dt_auto/32; the runs at dt_auto/2^k (k = 0..4) are
timed (second of two runs, compilation excluded) and the first one within 1e-3 relative of the
reference gives the "wall time to 1e-3".
"""
from __future__ import annotations

import sys
from pathlib import Path

if __package__ in (None, ""):     # run as a script: this worktree's prism, not an installed one
    sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]
    from _common import table, write  # noqa: E402
else:
    from ._common import table, write  # noqa: E402

from prism.scenes.collision import build_collision_scene, run_collision  # noqa: E402
from prism.simulation import Simulation  # noqa: E402


def main():
    rows = []
    for rigid in (False, True):
        model, state, _ = build_collision_scene(rigid=rigid)
        dt_auto = Simulation(model, state, dt="auto").dt
        ref = run_collision(dt=dt_auto / 32, rigid=rigid)["u_b"]
        reached = None
        for k in range(5):
            dt = dt_auto / 2 ** k
            run_collision(dt=dt, rigid=rigid)
            r = run_collision(dt=dt, rigid=rigid)
            err = abs(r["u_b"] - ref) / ref
            row = {"model": "rigid" if rigid else "deformable", "dt": dt, "steps": r["steps"],
                   "wall_s": r["wall_time_s"], "steps_per_s": r["steps_per_second"], "u_b": r["u_b"],
                   "u_b_error_vs_dt_over_32": err,
                   "kinetic_energy_error_relative": (r["kinetic_energy_after"] - 5e4) / 5e4}
            rows.append(row)
            if reached is None and err < 1e-3:
                reached = row
        rows[-1]["wall_s_to_1e-3"] = reached["wall_s"] if reached else None
        print(f"{'rigid' if rigid else 'deformable'}: dt_auto = {dt_auto:.3g} s, reference u_b = {ref:.6f}, "
              f"wall time to 1e-3: {reached['wall_s'] if reached else float('nan'):.4f} s at dt = "
              f"{reached['dt'] if reached else float('nan'):.3g} s")
    print(table(rows, [("model", "model", "s"), ("dt", "dt [s]", ".3g"), ("steps", "steps", "d"),
                       ("steps_per_s", "steps/s", ",.0f"), ("wall_s", "wall [s]", ".4f"),
                       ("u_b", "u_b", ".6f"), ("u_b_error_vs_dt_over_32", "u_b error", ".2e"),
                       ("kinetic_energy_error_relative", "KE after − before (rel.)", ".2e")]))
    print(f"written {write('rigid_vs_deformable', {'rows': rows})}")


if __name__ == "__main__":
    main()
