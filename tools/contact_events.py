"""Where an elastic scene's energy balance jumps: the contact rows that start or end touching at
finite elastic energy, step by step.

    python tools/contact_events.py [--case stack] [--duration S] [--dt-factor F] [--jump J]
                                   [--min-energy E] [--json FILE]

Runs one case of :mod:`prism.scenes.elastic` (nothing dissipates) one step per call at
``F`` × the case's reference dt and, at every step where the balance ``E − E(0)`` changes by more
than ``J`` joules, lists the candidate rows whose contact energy ``w·½kn·δ²`` appeared from zero
or vanished from at least ``E`` joules: the feature pair (kind, features, bodies), its energy,
overlap, weight and contact point. A force that is the gradient of one continuous potential
changes the energy continuously: a row that ends and one that starts at the same place (within
``--reach``) are one touching point handed over (listed with ``--all``, with their energy
difference); the rows left unpaired are points the manifold adds or drops at finite energy. For an
edge–edge row the sine of the angle between the edges is given. The summary counts the events by
pair kind and the jumps' total against the final balance. Prints the steps and the summary, writes
JSON.
"""
from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

if __package__ in (None, ""):     # run as a script: this worktree's prism, not an installed one
    sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]
    from _common import table, write  # noqa: E402
else:
    from ._common import table, write  # noqa: E402

from prism.contact.narrowphase import EE, PAIR_NAMES  # noqa: E402
from prism.contact.slots import (CAND_BODY_A, CAND_BODY_B, CAND_FEATURE_A, CAND_FEATURE_B,  # noqa: E402
                                 CAND_KIND, GEO_POINT, GEO_WEIGHT, PHYS_KN)
from prism.scenes.elastic import CASES, reference_dt  # noqa: E402
from prism.simulation import Simulation  # noqa: E402


def _edge_sine(pos, edge_nodes, fa, fb) -> float:
    """Sine of the angle between edges fa and fb."""
    u = pos[edge_nodes[fa, 1]] - pos[edge_nodes[fa, 0]]
    v = pos[edge_nodes[fb, 1]] - pos[edge_nodes[fb, 0]]
    return float(np.linalg.norm(np.cross(u, v)) / (np.linalg.norm(u) * np.linalg.norm(v)))


def touching_rows(contacts, pos) -> dict:
    """{(kind, feature A, feature B, body A, body B): (energy [J], overlap [m], weight, point, sine)}
    of the rows touching at the last force evaluation (positions ``pos``); sine: of the angle between
    the two edges of an edge–edge row (None for the other kinds)."""
    n = contacts.n_cand
    edge_nodes = contacts.topology.edge_nodes
    out = {}
    for c in np.flatnonzero(contacts.overlap[:n] > 0.0):
        cand = contacts.cand[c]
        key = (int(cand[CAND_KIND]), int(cand[CAND_FEATURE_A]), int(cand[CAND_FEATURE_B]),
               int(cand[CAND_BODY_A]), int(cand[CAND_BODY_B]))
        w = float(contacts.geo[c, GEO_WEIGHT])
        ov = float(contacts.overlap[c])
        sine = _edge_sine(pos, edge_nodes, key[1], key[2]) if key[0] == EE else None
        out[key] = (w * 0.5 * float(contacts.phys[c, PHYS_KN]) * ov * ov, ov, w,
                    [float(x) for x in contacts.geo[c, GEO_POINT:GEO_POINT + 3]], sine)
    return out


def _event(sign: str, key, value) -> dict:
    kind, fa, fb, ba, bb = key
    return {"change": sign, "kind": PAIR_NAMES[kind], "features": [fa, fb], "bodies": [ba, bb],
            "energy": value[0], "overlap": value[1], "weight": value[2], "point": value[3],
            "edge_sine": value[4]}


def pair_handovers(events: list, reach: float) -> None:
    """Mark the handovers among one step's events: a row that ends and a row that starts within
    ``reach`` [m] of it (nearest first) are one touching point passed on (``"handover"``: the other
    event's index and the energy change ``"handover_change"`` [J]); the rest are points that the
    manifold adds or drops at finite energy."""
    ends = [i for i, e in enumerate(events) if e["change"] == "end"]
    starts = [i for i, e in enumerate(events) if e["change"] == "start"]
    pairs = sorted((float(np.linalg.norm(np.subtract(events[i]["point"], events[j]["point"]))), i, j)
                   for i in ends for j in starts)
    for d, i, j in pairs:
        if d > reach or "handover" in events[i] or "handover" in events[j]:
            continue
        for a, b in ((i, j), (j, i)):
            events[a]["handover"] = b
            events[a]["handover_change"] = events[j]["energy"] - events[i]["energy"]


def find_events(case: str, duration: float | None, factor: float, jump: float, min_energy: float,
                reach: float) -> dict:
    """Run the case and collect the steps whose balance changes by more than ``jump`` [J] with the
    rows that start or end there at ``min_energy`` [J] or more (handovers within ``reach`` [m]
    paired, :func:`pair_handovers`)."""
    build, case_duration, _ = CASES[case]
    duration = case_duration if duration is None else duration
    dt = factor * reference_dt(case)
    sim = Simulation(*build(), dt=dt)
    prev, b_prev = touching_rows(sim.contacts, sim.state.pos), sim.energies()["balance"]
    steps = []
    for s in range(int(round(duration / dt))):
        refreshes = sim.contacts.refreshes
        sim.run(n_steps=1, progress=False)
        if sim.contacts.refreshes != refreshes:
            # a refresh after the step rebuilt the rows: their overlaps are known again after the
            # next evaluation, so this step's change is seen together with the next one's
            continue
        cur, b = touching_rows(sim.contacts, sim.state.pos), sim.energies()["balance"]
        if abs(b - b_prev) > jump:
            ev = [_event("start", k, v) for k, v in cur.items() if k not in prev and v[0] >= min_energy]
            ev += [_event("end", k, v) for k, v in prev.items() if k not in cur and v[0] >= min_energy]
            pair_handovers(ev, reach)
            steps.append({"step": s + 1, "time": sim.state.time, "change": b - b_prev, "balance": b,
                          "events": ev})
        prev, b_prev = cur, b
    return {"case": case, "dt": dt, "dt_factor": factor, "duration": duration, "jump_J": jump,
            "min_energy_J": min_energy, "reach_m": reach, "final_balance": sim.energies()["balance"],
            "sum_of_jumps": sum(st["change"] for st in steps), "steps": steps}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="stack", choices=list(CASES), help="elastic case (default stack)")
    ap.add_argument("--duration", type=float, help="simulated time [s] (default the case's)")
    ap.add_argument("--dt-factor", type=float, default=1.0, help="dt as a fraction of the reference dt")
    ap.add_argument("--jump", type=float, default=0.02, help="balance change that lists a step [J]")
    ap.add_argument("--min-energy", type=float, default=1e-3, help="smallest row energy listed [J]")
    ap.add_argument("--reach", type=float, default=2e-3,
                    help="distance within which an ending and a starting row are one point handed over [m]")
    ap.add_argument("--all", action="store_true", help="list the handovers too, not only the unpaired rows")
    ap.add_argument("--json", help="write the results here (default tools/results/contact_events.json)")
    a = ap.parse_args(argv)
    r = find_events(a.case, a.duration, a.dt_factor, a.jump, a.min_energy, a.reach)
    for st in r["steps"]:
        print(f"step {st['step']}  t = {st['time']:.5f} s  balance {st['change']:+.4f} J -> {st['balance']:+.4f} J")
        for e in st["events"]:
            if "handover" in e and not a.all:
                continue
            x, y, z = e["point"]
            print(f"   {'+' if e['change'] == 'start' else '-'} {e['kind']:13s} features {e['features'][0]:4d} "
                  f"{e['features'][1]:4d}  bodies {e['bodies'][0]}-{e['bodies'][1]}  {e['energy']:.4f} J  "
                  f"overlap {e['overlap']:.2e} m  weight {e['weight']:.2f}  at ({x:.4f}, {y:.4f}, {z:.4f})"
                  + (f"  edge sine {e['edge_sine']:.4f}" if e["edge_sine"] is not None else "")
                  + (f"  handover {e['handover_change']:+.4f} J" if "handover" in e else ""))
    counts, energy = Counter(), Counter()
    for st in r["steps"]:
        for e in st["events"]:
            if "handover" not in e:
                key = (e["change"], e["kind"])
            elif e["change"] == "end":          # one row per handover: ending kind → starting kind
                key = ("handover", f"{e['kind']} → {st['events'][e['handover']]['kind']}")
            else:
                continue
            counts[key] += 1
            energy[key] += e.get("handover_change", e["energy"])
    print(table([{"change": c, "kind": k, "n": counts[(c, k)], "energy": energy[(c, k)]}
                 for (c, k) in sorted(counts)],
                [("change", "row", "s"), ("kind", "pair kind", "s"), ("n", "events", "d"),
                 ("energy", "energy (handover: change) [J]", ".4f")]))
    print(f"{len(r['steps'])} steps change the balance by more than {a.jump} J, summing to "
          f"{r['sum_of_jumps']:+.4f} J; final balance {r['final_balance']:+.4f} J")
    print(f"wrote {write('contact_events', r, a.json)}")


if __name__ == "__main__":
    main()
