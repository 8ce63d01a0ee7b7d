"""Where a step of the full gabion impact goes: contact kernel, bonds, integrator, candidate refresh.

    python tools/gabion_step_cost.py --fill FILL.h5 --settled SETTLED.h5 [--after 0.004] [--steps 3000]

The files come from ``python -m prism.scenes.gabion --save-fill FILL.h5 --save-settled SETTLED.h5``
(or ``benchmarks/gabion_full.py --save-fill ... --save-settled ...``). The impact is run at the
automatic dt to ``--after`` seconds past its start (the boulder is then in the basket), and the next
``--steps`` steps are timed: the whole step (``Simulation.run``), the refreshes in it (counted and
timed), and, at that state, one force evaluation with and without the contacts and the bond kernel
alone (best of 7 rounds of 100 calls each). The integrator's share is the step minus the force
evaluation and the refresh share. The machine's speed drifts: compare the shares, not runs.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):     # run as a script: this worktree's prism, not an installed one
    sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]
    from _common import table, write  # noqa: E402
else:
    from ._common import table, write  # noqa: E402

from prism.bonds import BondArrays, bond_forces, bond_forces_in_chunks  # noqa: E402
from prism.forces import compute_forces  # noqa: E402
from prism.node_arrays import node_arrays  # noqa: E402
from prism.scenes.gabion import GabionSetup, impact_simulation, load_fill, load_settled  # noqa: E402


def best_of(f, rounds=7, calls=100) -> float:
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            f()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fill", required=True)
    ap.add_argument("--settled", required=True)
    ap.add_argument("--after", type=float, default=0.004, help="impact time before the timed steps [s]")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--json", default=None, help="output JSON (default tools/results/gabion_step_cost.json)")
    a = ap.parse_args(argv)
    s = GabionSetup()
    fill = load_fill(a.fill, s)
    model, sim, _ = impact_simulation(s, fill, load_settled(a.settled, s, fill))
    sim.run(duration=a.after)
    eng = sim.contacts
    refresh, spent = eng.refresh, [0.0, 0]

    def timed_refresh(pos, quat=None):
        t0 = time.perf_counter()
        refresh(pos, quat)
        spent[0] += time.perf_counter() - t0
        spent[1] += 1

    eng.refresh = timed_refresh
    t0 = time.perf_counter()
    sim.run(n_steps=a.steps)
    step = (time.perf_counter() - t0) / a.steps
    eng.refresh = refresh
    m, st = model, sim.state
    force, torque = np.zeros_like(sim.force), np.zeros_like(sim.torque)
    energy, acc = np.zeros(6), np.zeros(3)
    log = np.full_like(sim.break_log, np.nan)
    broken = st.bond_broken.copy()
    plastic = tuple(x.copy() for x in (st.bond_plastic_elongation, st.bond_plastic_path, st.bond_axial_force))
    cargs = eng.kernel_args()
    split, work = sim._bond_chunk_args()
    ranges = sim._parallel_ranges()

    # the bonds' arrays on copies of their state (the timed evaluations must not change the run's)
    bond_arrays = BondArrays(m.bond_nodes, m.bond_kn, m.bond_ks, m.bond_kr, m.bond_ktw, m.bond_length0, m.bond_attach,
                             m.bond_rot0, m.bond_strength, m.bond_yield_force, m.bond_hardening,
                             m.bond_rupture_strain, broken, log, *plastic)

    def forces(n_cand):
        nodes = node_arrays(m, st, force, torque, np.zeros((m.n_nodes, 4)))
        return lambda: compute_forces(nodes, bond_arrays, energy, st.time, n_cand, cargs, 0.0, eng.friction, acc,
                                      ranges, False)

    def bonds():                      # as compute_forces runs them (in parallel ranges if split)
        if len(split) > 2:
            bond_forces_in_chunks(split, bond_arrays, work, st.pos, st.quat, force, torque, energy, st.time, acc)
        else:
            bond_forces(bond_arrays, work, st.pos, st.quat, force, torque, energy, st.time, acc)

    with_contacts = best_of(forces(eng.n_cand))
    without = best_of(forces(0))
    t_bonds = best_of(bonds)
    refresh_share = spent[0] / a.steps
    parts = {"step": step, "contact kernel": with_contacts - without, "bonds": t_bonds,
             "other force work (zeroing, rigid reduction)": without - t_bonds, "refresh (per step)": refresh_share,
             "integrator and checks": step - with_contacts - refresh_share}
    rows = [{"part": k, "us": 1e6 * v, "share": v / step} for k, v in parts.items()]
    print(f"full gabion impact from {a.settled}: {model.n_nodes} nodes, {model.n_bonds} bonds, dt {sim.dt:.3g} s, "
          f"t = {st.time:.4f} s; {eng.n_cand} candidates, {len(eng.touching())} touching; "
          f"{spent[1]} refreshes in {a.steps} steps ({1e3 * spent[0] / max(spent[1], 1):.1f} ms each)")
    print(table(rows, [("part", "part", "s"), ("us", "µs per step", ".1f"), ("share", "share of the step", ".2f")]))
    out = {"rows": rows, "n_nodes": model.n_nodes, "n_bonds": model.n_bonds, "dt": sim.dt, "time": st.time,
           "candidates": int(eng.n_cand), "touching": int(len(eng.touching())), "refreshes": spent[1],
           "steps": a.steps, "refresh_ms_each": 1e3 * spent[0] / max(spent[1], 1)}
    print(f"written {write('gabion_step_cost', out, a.json)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
