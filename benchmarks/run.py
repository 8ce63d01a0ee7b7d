"""Speed-against-error report: time-step sweeps of the torque, collision and quick gabion
scenes (deformable and rigid), and the cost of n cubes from 1 to 4096.

    python -m benchmarks [--quick] [--only torque,collision,gabion,elastic,scaling] [--sizes 1,8,64]
                         [--no-paper-dt] [--out DIR] [--render]
    python benchmarks/run.py ...                      (the same)

Output (``DIR`` = benchmarks/results; ``_quick`` is appended to the names with ``--quick``, so a
quick run never overwrites the full results):

* ``report.json`` — every figure, the machine, the code's commit, the load average at the start and
  end of each section;
* ``report.md`` — the tables, with the paper's figures beside ours (for docs/performance.md and
  the README);
* ``error_vs_wall.png`` (error against wall time, log–log, one curve per scene and model) and
  ``cost_vs_n.png`` — only when matplotlib is importable (``pip install -e ".[plot]"``); the report
  says when they were skipped.

``--only`` reruns the named sections and keeps the others from the existing JSON of the same mode;
``--render`` only rewrites the Markdown and plots from the existing JSON.

Sections
--------
torque
    One 1 m, 1000 kg cube, couple 1e6 N for 1e-4 s, run for 2e-3 s. Quantity: the body's ω about z
    (total L / total I); reference: the analytic ω = √2·F·T·L/I. The deformable cube's sweep starts
    at its critical time step estimate; a lone rigid body has none, so its sweep starts at the
    scene's dt (load time / 100). Each sweep halves dt; the full run adds the paper's dt = 1e-9 s.
collision
    Two unit cubes at 10 m/s, offset L/4. Quantity: u_b; reference: a dt → 0 (Richardson)
    extrapolation of the same model's finest runs, with the observed order of every consecutive
    triple; when the finest triples do not show one consistent order the sequence is not in its
    asymptotic range, and the finest run is the reference (the spread of the finest three is the
    uncertainty). The full run adds the deformable model at the paper's dt = 1e-10 s (about a minute;
    ``--no-paper-dt`` leaves it out), compared with the ladder's reference.
gabion
    The quick gabion (``prism.scenes.gabion.QUICK``), one fill shared by every run; the basket is
    always a deformable wire mesh and the stones rigid: "rigid" / "deformable" is the boulder. The
    sweep starts at the impact stage's critical estimate (2 time steps with ``--quick``, 3 in full).
    Quantity: the front-face deformation at the earliest end time t* of the sweep's runs (about
    0.02 s after contact), interpolated in the scene's 20 µs series, so that all runs of a model are
    compared at the same time (the scene's own end time moves with its 20 µs contact sampling);
    reference: the finest run. Wall time: the impact stage only (the fill is shared; the settle stage
    runs at its own dt).
scaling
    n cubes settling into a pfacet box (``contact_speed.bench_settling``; deformable and rigid) and n
    free cubes that never touch (``torque_speed.bench_free_cubes``), n = 1 … 4096 (1 … 512 with
    ``--quick``); body-steps/s, touching contacts and contact-steps/s, bytes per node and per contact,
    the peak resident memory of each case, and the growth exponent of the cost per step in n.
elastic
    The elastic contact scenes of :mod:`prism.scenes.elastic` (a ten-cube rigid stack, 50 m/s rock on
    rock edge- and vertex-on, rigid and deformable, a cube sliding off another's edge and corner, a
    tumbling cube), nothing dissipating: the largest |energy balance| of each run at dt/dt_auto = 1,
    0.5, 0.25, 0.1 (1, 0.5 with ``--quick``) and its observed order.

Wall times exclude Numba compilation: every scene and model gets a warm-up run first (the settling
runs time their steps after an equal warm-up), and short runs are repeated (best of up to 3).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):     # run as a script: import this worktree's benchmarks and prism
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._common import RESULTS, PeakRSS, loadavg, machine  # noqa: E402
from prism.scenes._cli import _clean  # noqa: E402  (NumPy scalars and arrays to JSON, non-finite to null)

SECTIONS = ("torque", "collision", "gabion", "elastic", "scaling")

#: the paper's figures (Knowles, Ma & Evans; Yade)
PAPER = {"steps_per_s_one_cube": 16350, "steps_per_s_one_cube_cpu": "3.77 GHz Xeon (Yade)",
         "torque_relative_error": 5e-5, "torque_dt": 1e-9,
         "angular_momentum_residual": 0.00086, "angular_momentum_residual_dt": 1e-10}

WALL_NOTE = ("wall time of the time loop only (model building excluded), Numba compilation excluded: "
             "each scene and model ran a warm-up first; runs shorter than MIN_WALL s are repeated and "
             "the best of up to 3 is kept (the physics results of the repeats are compared)")
MEMORY_NOTE = ("bytes per node: the model and state arrays' nbytes / nodes; contact bytes: the contact "
               "engine's arrays' nbytes (kernel arguments and pair list) per touching contact and per "
               "candidate pair; peak RSS rise: the process's resident-set high-water mark during the case "
               "(scene building included) minus its resident size before it (Linux: VmHWM reset before the "
               "case, see peak_rss_method in the JSON) — a lower bound, since memory freed by earlier cases "
               "and kept by the allocator is reused without raising the resident size")
MIN_WALL = 0.5


# ============================================================================ pure functions
def richardson(dts, values, roundoff: float = 1e-12, order_tol: float = 0.2,
               order_range=(0.5, 8.0)) -> dict:
    """dt → 0 extrapolation of ``values`` computed at time steps ``dts``.

    The points are sorted finest first; every consecutive triple (h, r·h, r²·h) with a constant
    ratio r gives the observed order p = ln((q₃ − q₂)/(q₂ − q₁)) / ln r (None where the differences
    change sign, or are both at round-off, |Δq| ≤ ``roundoff``·|q|). The sequence counts as in its
    asymptotic range when the finest two triples give orders within ``order_range`` that agree to
    ``order_tol`` (relative); then the reference is the Richardson value q₁ + (q₁ − q₂)/(r^p − 1)
    and the uncertainty the size of that correction. Otherwise (or with fewer than four points) the
    reference is the finest value and the uncertainty the spread of the finest three; when the finest
    two agree to round-off the sequence has converged and that is said instead.

    Returns a dict: reference, method, asymptotic (True/False, or None: too few points to tell),
    observed_order, orders (finest triple first), ratio, uncertainty, extrapolated (the Richardson
    value of the finest triple even when it is not used), n_points.
    """
    h = np.asarray(dts, float)
    q = np.asarray(values, float)
    if h.shape != q.shape or h.ndim != 1 or len(h) == 0:
        raise ValueError("richardson: dts and values must be 1-D sequences of the same, non-zero length")
    keep = np.isfinite(h) & np.isfinite(q) & (h > 0)
    h, q = h[keep], q[keep]
    if len(h) == 0:
        raise ValueError("richardson: no finite points")
    o = np.argsort(h)
    h, q = h[o], q[o]
    out = {"n_points": int(len(h)), "orders": [], "ratio": None, "observed_order": None,
           "extrapolated": None, "asymptotic": None}
    scale = max(float(np.max(np.abs(q))), 1e-300)
    if len(h) == 1:
        return {**out, "reference": float(q[0]), "method": "single run", "uncertainty": None}
    if abs(q[1] - q[0]) <= roundoff * scale:
        return {**out, "reference": float(q[0]), "method": "finest run (converged to round-off)",
                "asymptotic": True, "uncertainty": float(abs(q[1] - q[0]))}
    orders, ratios = [], []
    for i in range(len(h) - 2):
        r1, r2 = h[i + 1] / h[i], h[i + 2] / h[i + 1]
        if not math.isclose(r1, r2, rel_tol=1e-6):
            break                                  # the ladder must be geometric
        d1, d2 = q[i + 1] - q[i], q[i + 2] - q[i + 1]
        if abs(d1) <= roundoff * scale and abs(d2) <= roundoff * scale:
            orders.append(None)
        elif d1 == 0.0 or d2 / d1 <= 0.0:
            orders.append(None)                    # not monotone
        else:
            orders.append(float(np.log(d2 / d1) / np.log(r1)))
        ratios.append(float(r1))
    out["orders"] = orders
    spread = float(np.ptp(q[:3]))
    if not orders:
        return {**out, "reference": float(q[0]), "method": "finest run (too few points to extrapolate)",
                "uncertainty": spread}
    r = ratios[0]
    out["ratio"] = r
    p0 = orders[0]
    if p0 is not None:
        out["observed_order"] = p0
        out["extrapolated"] = float(q[0] + (q[0] - q[1]) / (r ** p0 - 1.0))

    def usable(p):
        return p is not None and order_range[0] <= p <= order_range[1]

    if len(orders) >= 2:
        p1 = orders[1]
        out["asymptotic"] = bool(usable(p0) and usable(p1) and abs(p0 - p1) <= order_tol * max(p0, p1))
    if out["asymptotic"]:
        return {**out, "reference": out["extrapolated"], "method": f"Richardson, observed order {p0:.2f}",
                "uncertainty": float(abs(out["extrapolated"] - q[0]))}
    why = ("the finest triples do not show one order" if out["asymptotic"] is False
           else "one triple only: asymptotic range not established")
    return {**out, "reference": float(q[0]), "method": f"finest run ({why})", "uncertainty": spread}


def growth_exponent(n, cost) -> float | None:
    """Least-squares slope of log(cost) against log(n) (cost ∝ n^slope); None with < 2 sizes."""
    n = np.asarray(n, float)
    c = np.asarray(cost, float)
    ok = np.isfinite(n) & np.isfinite(c) & (n > 0) & (c > 0)
    if len(np.unique(n[ok])) < 2:
        return None
    return float(np.polyfit(np.log(n[ok]), np.log(c[ok]), 1)[0])


def fmt(v, spec: str = ".3g") -> str:
    """One table cell: "—" for missing, None or non-finite numbers; strings as they are."""
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        if not math.isfinite(v):
            return "—"
    except TypeError:
        return str(v)
    return format(v, spec)


def md_table(rows, columns) -> str:
    """Markdown table; ``columns`` = (key, header, format spec); missing keys give "—"."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "|" + "|".join(":---" if f == "s" else "---:" for _, _, f in columns) + "|"
    body = ["| " + " | ".join(fmt(r.get(k), f) for k, _, f in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def _sci(v) -> str:
    return fmt(v, ".2e")


def _ok_rows(rows):
    return [r for r in rows if r.get("status", "ok") == "ok"]


def paper_comparison(report: dict) -> list[dict]:
    """The issue's three paper figures beside ours (rows of quantity / paper / PRISM / note)."""
    sec = report.get("sections", {})
    rows = []
    one = sec.get("scaling", {}).get("one_cube")
    rows.append({"quantity": "steps/s, one deformable cube (torque scene, dt 1e-6 s, output off)",
                 "paper": f"{PAPER['steps_per_s_one_cube']:,} ({PAPER['steps_per_s_one_cube_cpu']})",
                 "prism": fmt(one["steps_per_s"], ",.0f") if one else "not run",
                 "note": "best of 3 after warm-up; load-dependent" if one else ""})
    tq = sec.get("torque", {}).get("models", {})
    for model in ("deformable", "rigid"):
        m = tq.get(model)
        if not m:
            continue
        ok = _ok_rows(m["rows"])
        at = [r for r in ok if math.isclose(r["dt"], PAPER["torque_dt"], rel_tol=1e-9)]
        errs = [r["error"] for r in ok]
        span = (_sci(min(errs)) if _sci(min(errs)) == _sci(max(errs)) else f"{_sci(min(errs))}–{_sci(max(errs))}") \
            if errs else "—"
        if at:
            val, note = _sci(at[0]["error"]), f"at dt = 1e-9 s; {span} over the sweep"
        else:
            val = span
            note = (f"over the sweep dt = {fmt(min(r['dt'] for r in ok))}–{fmt(max(r['dt'] for r in ok))} s"
                    if ok else "")
        rows.append({"quantity": f"torque test, relative error of ω ({model} cube)",
                     "paper": f"{PAPER['torque_relative_error']:g} at dt = 1e-9 s (deformable)", "prism": val,
                     "note": note})
    co = sec.get("collision", {}).get("models", {})
    for model in ("deformable", "rigid"):
        m = co.get(model)
        if not m:
            continue
        ok = _ok_rows(m["rows"])
        if not ok:
            continue
        at = [r for r in ok if math.isclose(r["dt"], PAPER["angular_momentum_residual_dt"], rel_tol=1e-9)]
        worst = max(r["angular_momentum_residual"] for r in ok)
        if at:
            val = _sci(at[0]["angular_momentum_residual"])
            note = f"at dt = 1e-10 s; at most {_sci(worst)} over the sweep"
        else:
            val = f"≤ {_sci(worst)}"
            note = f"largest over dt = {fmt(min(r['dt'] for r in ok))}–{fmt(max(r['dt'] for r in ok))} s"
        rows.append({"quantity": f"collision test, angular momentum residual about O [kg·m²/s] ({model})",
                     "paper": f"{PAPER['angular_momentum_residual']:g} at dt = 1e-10 s (deformable)",
                     "prism": val, "note": note})
    return rows


def _load_line(sec: dict) -> str:
    a, b = sec.get("loadavg_start"), sec.get("loadavg_end")
    f = (lambda v: "/".join(fmt(x, ".2f") for x in v) if v else "—")
    return (f"run {sec.get('date', '?')}, {fmt(sec.get('section_wall_s'), '.0f')} s; load average "
            f"(1/5/15 min) {f(a)} at the start, {f(b)} at the end")


def load_contamination(report: dict) -> dict:
    """Whether other work shared the machine: a 1-minute load average above 1 + cores/4 at the start or
    end of any section (the benchmark itself accounts for about 1)."""
    cores = report.get("machine", {}).get("cores") or 1
    loads = [v[0] for s in report.get("sections", {}).values()
             for v in (s.get("loadavg_start"), s.get("loadavg_end")) if v]
    peak = max(loads) if loads else None
    return {"load_contaminated": bool(peak is not None and peak > 1.0 + cores / 4), "max_loadavg_1min": peak,
            "threshold": 1.0 + cores / 4}


def _monotone(values) -> bool:
    d = np.diff(np.asarray(values, float))
    return bool(np.all(d >= 0) or np.all(d <= 0))


def section_findings(name: str, sec: dict) -> list[str]:
    """Plain-language findings of one section, computed from its measured rows (so that re-rendering
    an old JSON gives them too)."""
    out = []
    models = sec.get("models", {})
    if name == "torque":
        d = _ok_rows(models.get("deformable", {}).get("rows", []))
        if d:
            errs = [r["error"] for r in d]
            bal = [abs(r.get("energy_balance_J", np.nan)) for r in d]
            out.append(f"Deformable cube: the ω error does not decrease with dt ({min(errs):.3e}–{max(errs):.3e} "
                       f"from dt = {d[0]['dt']:.3g} to {d[-1]['dt']:.3g} s): the couple's impulse is exact for "
                       "any dt and the offset is the cube's lever arms changing under the couple, a model error."
                       + (f" The energy balance error falls with dt ({bal[0]:.3g} → {bal[-1]:.3g} J, first order: "
                          "the couple is switched on and off abruptly)." if bal[-1] < 0.5 * bal[0] else ""))
        rg = _ok_rows(models.get("rigid", {}).get("rows", []))
        if rg and all(r.get("energy_balance_J") == 0.0 for r in rg):
            out.append("Rigid cube: the energy balance is exactly 0.0 J in every run, so it does not test the "
                       f"rigid integration here (the ω error, {rg[0]['error']:.2g}, does).")
    elif name == "collision":
        for model, m in models.items():
            ok = _ok_rows(m["rows"])
            ref = m["reference"]
            ladder = [r for r in ok if not r.get("paper_dt")]
            if ref.get("asymptotic") is False and ladder:
                fine = ladder[len(ladder) // 2:]
                v = [r["value"] for r in fine]
                out.append(f"{model}: u_b is not in its asymptotic range (observed orders "
                           f"{', '.join(fmt(p, '.2f') for p in ref['orders'])}, finest triple first; — = the "
                           f"differences change sign): over dt = {fine[0]['dt']:.3g}–{fine[-1]['dt']:.3g} s it "
                           f"varies within {np.ptp(v) / abs(np.mean(v)):.1e} (relative) "
                           f"{'monotonically' if _monotone(v) else 'without a trend'}; the reference is the finest "
                           f"run, uncertain by {ref['uncertainty']:.1e} m/s "
                           f"({ref['uncertainty'] / abs(ref['reference']):.1e} relative), and smaller errors in "
                           "the table are not meaningful.")
            for r in ok:
                if r.get("paper_dt"):
                    inside = abs(r["value"] - ref["reference"]) <= (ref.get("uncertainty") or 0.0)
                    out.append(f"{model} at the paper's dt = {r['dt']:.3g} s ({r['steps']:,} steps, "
                               f"{r['wall_s']:.0f} s): u_b = {r['value']:.7f}, {r['error']:.1e} from the "
                               f"ladder's reference ({'within' if inside else 'outside'} its uncertainty); "
                               f"angular momentum residual {r['angular_momentum_residual']:.1e} kg·m²/s.")
            res = [r["angular_momentum_residual"] for r in ok]
            if res:
                out.append(f"{model}: the angular momentum residual about O stays at round-off "
                           f"({min(res):.1e}–{max(res):.1e} kg·m²/s, growing with the number of steps).")
    elif name == "gabion":
        for model, m in models.items():
            ok = _ok_rows(m["rows"])
            if len(ok) < 2:
                continue
            v = [r["value"] for r in ok]
            b = [r["energy_balance_relative"] for r in ok]
            steps = " → ".join(f"{x:.5f}" for x in v)
            trend = "" if len(ok) < 3 else ", monotone" if _monotone(v) else ", not monotone in dt"
            out.append(f"{model} boulder: δ(t*) = {steps} m from dt = {ok[0]['dt']:.3g} to {ok[-1]['dt']:.3g} s"
                       f"{trend}; changes of up to {np.max(np.abs(np.diff(v))) / abs(v[-1]):.1%} between "
                       "neighbouring dts" + (" — not converged at the finest dt." if trend == ", not monotone in dt"
                                            else "."))
            seq = " → ".join(f"{100 * x:.2f} %" for x in b)
            out.append(f"{model} boulder: the energy balance error is {seq} of the boulder's kinetic energy over the "
                       "same dts" + (" — it depends on the time step" if b[-1] < 0.8 * b[0] else "") + ".")
        d, r = models.get("deformable", {}).get("rows", []), models.get("rigid", {}).get("rows", [])
        if d and r and d[0].get("contact_time_s") and r[0].get("contact_time_s") \
                and d[0]["contact_time_s"] < 0.25 * r[0]["contact_time_s"]:
            out.append(f"Deformable boulder: the scene's first-contact time is {d[0]['contact_time_s']:.3g} s, the "
                       f"first 20 µs sample (rigid boulder: {r[0]['contact_time_s']:.3g} s): the scene's contact test "
                       "`|Σ F| > 0` on the boulder's nodes fires on the round-off of its internal bond forces "
                       "(~1e-22 N), so the scene's 'δ 0.02 s after contact' is measured 0.02 s after the start. "
                       "The sweep compares at the fixed time t*, which this does not affect.")
    elif name == "elastic":
        for case, c in sec.get("cases", {}).items():
            runs = c.get("runs", [])
            if len(runs) < 2 or not runs[-1]["max_abs_balance"] > 0:
                continue
            first, last = runs[0], runs[-1]
            overall = math.log(first["max_abs_balance"] / last["max_abs_balance"]) / math.log(
                first["factor"] / last["factor"])
            orders = ", ".join(format(o, ".2f") for o in c.get("orders", []) if o is not None)
            at = (f"{last['max_abs_balance_relative']:.2e} of its scale at dt/dt_auto = {last['factor']:g}, "
                  f"largest gain {last['max_gain_relative']:+.2e}")
            if overall >= 1.5:
                out.append(f"{case}: the balance falls with dt (order {overall:.2f} from dt/dt_auto = "
                           f"{first['factor']:g} to {last['factor']:g}; per halving {orders}), to {at}: the "
                           "integrator's error.")
            elif overall < 0.5:
                out.append(f"{case}: the balance does not fall with dt (order {overall:.2f} from dt/dt_auto = "
                           f"{first['factor']:g} to {last['factor']:g}; {at}): energy made or lost where contacts "
                           "hand a touching point over at non-zero overlap, not the integrator's error.")
            else:
                out.append(f"{case}: the balance falls with dt, more slowly than dt² (order {overall:.2f} from "
                           f"dt/dt_auto = {first['factor']:g} to {last['factor']:g}; {at}).")
    elif name == "scaling":
        for k, ser in sec.get("series", {}).items():
            rows = sorted(ser["rows"], key=lambda r: r["n_cubes"])
            if len(rows) >= 2:
                a, b = rows[0], rows[-1]
                out.append(f"{k}: {a['body_steps_per_s']:,.0f} body-steps/s at n = {a['n_cubes']}, "
                           f"{b['body_steps_per_s']:,.0f} at n = {b['n_cubes']} (cost per step ∝ n^"
                           f"{fmt(ser['growth'].get('all'), '.2f')}).")
            if rows and "touching_contacts" in rows[0]:
                cpc = [r["touching_contacts"] / r["n_cubes"] for r in rows]
                big_n = [c for r, c in zip(rows, cpc) if r["n_cubes"] >= 8]
                uneven = len(big_n) >= 2 and min(big_n) < 0.75 * max(big_n)
                out.append(f"{k}: touching contacts per cube {', '.join(f'{c:.1f}' for c in cpc)} at n = "
                           f"{', '.join(str(r['n_cubes']) for r in rows)}"
                           + (": the piles are not equally compacted in the timed window (a large pile is still "
                              "falling), so the cost per body is not like for like across n; contact-steps/s is "
                              "the fairer rate." if uneven else "."))
                big = rows[-1]
                if big.get("bytes_contact_engine"):
                    out.append(f"{k}, n = {big['n_cubes']}: the contact engine's arrays take "
                               f"{big['bytes_contact_engine'] / 2 ** 20:.0f} MB "
                               f"({big['bytes_contact_engine'] / big['bytes_model_state']:.0f}× the model and "
                               f"state), {big['contact_bytes_per_candidate']:.0f} bytes per candidate pair and "
                               f"{big['candidates_per_contact']:.0f} candidates per touching contact (the arrays "
                               "are sized to a capacity of up to twice the candidates; their zero-filled pages that "
                               f"are never written are not resident, so the peak RSS rise is "
                               f"{big['peak_rss_increase_MB']:.0f} MB).")
    return out


def markdown_report(report: dict) -> str:
    """The Markdown report (paper comparison, sweep tables, scaling, plots) from a report dict."""
    mc = report.get("machine", {})
    sec = report.get("sections", {})
    quick = report.get("mode") == "quick"
    cores = mc.get("cores") or 1
    lc = load_contamination(report)
    lines = [f"# PRISM speed against error{' (quick)' if quick else ''}", "",
             f"Generated by `{report.get('command', 'python -m benchmarks')}` — {mc.get('date', '?')} on "
             f"{mc.get('cpu', '?')}, {cores} cores, {mc.get('platform', '')}; Python {mc.get('python', '?')}, "
             f"NumPy {mc.get('numpy', '?')}, Numba {mc.get('numba', '?')}; prism at `{mc.get('prism_path', '?')}`, "
             f"commit {str(mc.get('git_commit'))[:10]}{' (uncommitted changes)' if mc.get('git_dirty') else ''}.",
             "", f"Wall times: {report.get('notes', {}).get('wall_time', WALL_NOTE)}."]
    if lc["load_contaminated"]:
        lines += ["", f"**Load-contaminated:** the 1-minute load average reached {lc['max_loadavg_1min']:.2f} "
                      f"on {cores} cores (the benchmark itself accounts for about 1): other work shared the "
                      "machine, so the wall times and rates below are pessimistic and not for publication."]
    lines += ["", "## The paper's figures beside ours", "",
              md_table(paper_comparison(report), [("quantity", "quantity", "s"), ("paper", "paper (Yade)", "s"),
                                                  ("prism", "PRISM (this run)", "s"), ("note", "note", "s")])]
    titles = {"torque": "Torque test: analytic reference",
              "collision": "Collision test: dt → 0 extrapolation of the same model",
              "gabion": "Quick gabion: finest time step as the reference"}
    sweep_cols = [("model", "model", "s"), ("dt", "dt [s]", ".3g"), ("dt_over_crit", "dt/dt₀", ".3g"),
                  ("steps", "steps", ",d"), ("wall_s", "wall [s]", ".3g"), ("steps_per_s", "steps/s", ",.0f"),
                  ("value", "quantity", ".8g"), ("error", "error", ".2e")]
    extra = {"torque": [("momentum_error", "|P|/(F·T)", ".1e"), ("angular_momentum_error", "L_z error", ".1e"),
                        ("energy_balance_J", "energy bal. [J]", ".3g"),
                        ("energy_balance_relative", "bal./work", ".1e")],
             "collision": [("momentum_error", "|ΔP|/|P₀|", ".1e"),
                           ("angular_momentum_residual", "L res. [kg·m²/s]", ".1e"),
                           ("energy_balance_J", "energy bal. [J]", ".3g"),
                           ("energy_balance_relative", "bal./KE₀", ".1e")],
             "gabion": [("deformation_at_end", "δ scene end [m]", ".5f"),
                        ("energy_balance_J", "energy bal. [J]", ".3g"),
                        ("energy_balance_relative", "bal./KE₀", ".2e")]}
    for name in ("torque", "collision", "gabion"):
        s = sec.get(name)
        if not s:
            continue
        lines += ["", f"## {titles[name]}", "", _load_line(s) + ".", "", s.get("description", ""), ""]
        rows, summary = [], []
        for model, m in s["models"].items():
            ref = m["reference"]
            summary.append({"model": model, "dt0": m.get("dt_start"), "dt0_rule": m.get("dt_start_rule"),
                            "reference": ref.get("reference"), "method": ref.get("method"),
                            "uncertainty": ref.get("uncertainty"),
                            "orders": ", ".join(fmt(p, ".2f") for p in ref.get("orders", [])) or "—",
                            "asymptotic": ref.get("asymptotic")})
            for r in m["rows"]:
                rows.append({"model": model, **r} if r.get("status", "ok") == "ok"
                            else {"model": model, "dt": r.get("dt"), "value": r.get("status")})
        lines += [md_table(summary, [("model", "model", "s"), ("dt0", "dt₀ [s]", ".3g"),
                                     ("dt0_rule", "dt₀ is", "s"),
                                     ("reference", "reference", ".8g"), ("method", "reference from", "s"),
                                     ("uncertainty", "uncertainty", ".1e"),
                                     ("orders", "observed orders (finest triple first)", "s"),
                                     ("asymptotic", "asymptotic", "s")]), "",
                  md_table(rows, sweep_cols + extra[name])]
        for note in section_findings(name, s):
            lines += ["", f"- {note}"]
    el = sec.get("elastic")
    if el:
        lines += ["", "## Elastic contacts: the energy balance against dt", "", _load_line(el) + ".", "",
                  el.get("description", ""), ""]
        rows = []
        for name, c in el["cases"].items():
            for k, r in enumerate(c["runs"]):
                rows.append({**r, "case": name if k == 0 else "", "order": c["orders"][k - 1] if k else None})
        lines += [md_table(rows, [("case", "case", "s"), ("factor", "dt/dt_auto", ".3g"), ("dt", "dt [s]", ".3g"),
                                  ("steps", "steps", ",d"), ("energy_scale", "scale [J]", ".4g"),
                                  ("max_abs_balance", "max abs(balance) [J]", ".3g"),
                                  ("max_abs_balance_relative", "/ scale", ".2e"),
                                  ("max_gain_relative", "max gain / scale", ".2e"), ("order", "order", ".2f"),
                                  ("wall_time_s", "wall [s]", ".3g")])]
        for note in section_findings("elastic", el):
            lines += ["", f"- {note}"]
    sc = sec.get("scaling")
    if sc:
        lines += ["", "## Cost against the number of cubes", "", _load_line(sc) + ".", "",
                  sc.get("description", ""), ""]
        rows = [{"series": name, **r, "contact_MB": r["bytes_contact_engine"] / 2 ** 20 if r.get("bytes_contact_engine")
                 else None} for name, ser in sc["series"].items() for r in ser["rows"]]
        lines += [md_table(rows, [("series", "series", "s"), ("n_cubes", "cubes", "d"), ("n_nodes", "nodes", ",d"),
                                  ("steps", "steps", ",d"), ("body_steps_per_s", "body-steps/s", ",.0f"),
                                  ("ns_per_body_step", "ns/body-step", ",.0f"),
                                  ("touching_contacts", "contacts", ",d"),
                                  ("contact_steps_per_s", "contact-steps/s", ",.0f"),
                                  ("bytes_per_node", "bytes/node", ",.0f"),
                                  ("candidates_per_contact", "candidates/contact", ".1f"),
                                  ("contact_bytes_per_contact", "contact bytes/contact", ",.0f"),
                                  ("contact_MB", "contact arrays [MB]", ".1f"),
                                  ("peak_rss_increase_MB", "peak RSS rise [MB]", ".1f")]), "",
                  md_table([{"series": k, **v["growth"]} for k, v in sc["series"].items()],
                           [("series", "series", "s"), ("all", "cost/step ∝ n^p, all n", ".3f"),
                            ("n_ge_64", "n ≥ 64", ".3f")]),
                  "", f"Memory: {sc.get('memory_note', MEMORY_NOTE)}."]
        for note in section_findings("scaling", sc):
            lines += ["", f"- {note}"]
    pl = report.get("plots", {})
    lines += ["", "## Plots", ""]
    if pl.get("written"):
        lines += [f"![{Path(p).stem}]({Path(p).name})" for p in pl["written"]]
    else:
        lines += [f"Plots skipped: {pl.get('skipped', 'not requested')}."]
    return "\n".join(lines) + "\n"


def plot_report(report: dict, outdir: Path, suffix: str = "") -> dict:
    """Error against wall time and cost against n (PNG) when matplotlib is importable."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return {"written": [], "skipped": "matplotlib is not installed (pip install -e \".[plot]\")"}
    sec = report.get("sections", {})
    written = []
    fig, ax = plt.subplots(figsize=(7, 5))
    curves = 0
    for name in ("torque", "collision", "gabion"):
        for model, m in sec.get(name, {}).get("models", {}).items():
            pts = sorted((r["wall_s"], r["error"]) for r in _ok_rows(m["rows"])
                         if r.get("error") and r["error"] > 0 and r.get("wall_s"))
            if pts:
                x, y = zip(*pts)
                line, = ax.loglog(x, y, "o-", label=f"{name}, {model}")
                ref = m["reference"]
                if ref.get("uncertainty") and ref.get("reference"):    # the reference's own uncertainty
                    ax.axhline(ref["uncertainty"] / abs(ref["reference"]), ls=":", lw=1, color=line.get_color())
                curves += 1
    def finish(fig, ax, xlabel, ylabel, title, name):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title + (" (quick)" if report.get("mode") == "quick" else ""))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = outdir / f"{name}{suffix}.png"
        fig.savefig(path, dpi=120)
        written.append(str(path))

    if curves:
        finish(fig, ax, "wall time [s]", "relative error against the reference (dotted: its uncertainty)",
               "error against wall time", "error_vs_wall")
    plt.close(fig)
    sc = sec.get("scaling")
    if sc:
        fig, ax = plt.subplots(figsize=(7, 5))
        for name, ser in sc["series"].items():
            pts = sorted((r["n_cubes"], r["ns_per_body_step"] * r["n_cubes"] * 1e-9) for r in ser["rows"])
            if pts:
                x, y = zip(*pts)
                p = ser["growth"].get("all")
                ax.loglog(x, y, "o-", label=f"{name}" + (f" (∝ n^{p:.2f})" if p is not None else ""))
        finish(fig, ax, "cubes n", "wall time per step [s]", "cost against n", "cost_vs_n")
        plt.close(fig)
    return {"written": written, "skipped": None if written else "nothing to plot"}


# ============================================================================ measurements
def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _timed(run, wall_of, same=None):
    """``run()`` → result; repeat (up to 3 in all) while the best wall time is below MIN_WALL s.
    Returns (first result, best wall, repeats, repeats identical)."""
    first = run()
    best = wall_of(first)
    reps, identical = 1, True
    while best < MIN_WALL and reps < 3:
        r = run()
        reps += 1
        best = min(best, wall_of(r))
        if same is not None and same(r) != same(first):
            identical = False
    return first, best, reps, identical


def _section(fn, quick, **kw) -> dict:
    la0, t0 = loadavg(), time.perf_counter()
    date = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    out = fn(quick, **kw)
    return {"date": date, "loadavg_start": la0, "loadavg_end": loadavg(),
            "section_wall_s": time.perf_counter() - t0, **out}


def sweep_torque(quick: bool, paper_dt: bool = True) -> dict:
    from prism.scenes.torque import build_torque_scene, run_torque, theory_omega
    from prism.simulation import Simulation, SimulationUnstable, TimeStepTooLarge
    duration, load_time, force = 2e-3, 1e-4, 1e6
    ks = range(6) if quick else range(11)
    models = {}
    for model in ("deformable", "rigid"):
        rigid = model == "rigid"
        m, s, _ = build_torque_scene(rigid=rigid)
        crit = Simulation(m, s, dt=load_time / 100).critical.dt_crit
        if np.isfinite(crit):
            dt0, rule = crit, "critical estimate"
        else:
            dt0, rule = load_time / 100, "load time / 100 (no critical estimate for a lone rigid body)"
        t = time.perf_counter()
        run_torque(dt=dt0, duration=duration, sample_steps=1, rigid=rigid)
        warm = time.perf_counter() - t
        dts = [dt0 / 2 ** k for k in ks]
        if paper_dt and not quick:
            dts.append(PAPER["torque_dt"])
        rows = []
        for dt in dts:
            _progress(f"torque {model}: dt = {dt:.3g} s")
            try:
                r, wall, reps, same = _timed(
                    lambda: run_torque(dt=dt, duration=duration, sample_steps=1, rigid=rigid),
                    lambda r: r["wall_time_s"], lambda r: r["omega_body"])
            except (SimulationUnstable, TimeStepTooLarge) as exc:
                rows.append({"dt": dt, "status": f"failed: {type(exc).__name__}"})
                continue
            L, Lth = r["angular_momentum_kgm2s"], r["angular_momentum_theory"]
            e = r["energy"]
            rows.append({
                "dt": dt, "dt_over_crit": dt / dt0, "steps": r["steps"], "wall_s": wall,
                "steps_per_s": r["steps"] / wall, "repeats": reps, "repeats_identical": same,
                "value": r["omega_body"], "error": r["omega_body_relative_error"],
                "omega_centroid_node_period_average_error": r["omega_centroid_node_period_average_relative_error"],
                "momentum_error": float(np.linalg.norm(r["linear_momentum_kgms"]) / (force * load_time)),
                "angular_momentum_error": abs(L[2] - Lth) / Lth,
                "angular_momentum_off_axis": float(np.hypot(L[0], L[1])),
                "energy_balance_J": e["balance"], "work_external_J": e["work_external"],
                "energy_balance_relative": abs(e["balance"]) / max(abs(e["work_external"]), 1e-300),
                "paper_dt": dt == PAPER["torque_dt"], "status": "ok"})
        models[model] = {"dt_critical_estimate": crit if np.isfinite(crit) else None, "dt_start": dt0,
                         "dt_start_rule": rule, "warmup_wall_s": warm, "rows": rows,
                         "reference": {"reference": theory_omega(), "method": "analytic √2·F·T·L/I",
                                       "uncertainty": 0.0, "orders": [], "asymptotic": None}}
    return {"description": "One cube, couple 1e6 N × 1e-4 s, run for 2e-3 s. Quantity: ω_z of the body (total L / "
                           "total I) against ω = √2·F·T·L/I = 0.848528 1/s; error relative. dt₀: the start of "
                           "the sweep; dt halves down the table. Conserved quantities: |P| against the impulse "
                           "F·T of one force, L_z against I·ω, the energy balance against the couple's work.",
            "duration_s": duration, "models": models}


def sweep_collision(quick: bool, paper_dt: bool = True) -> dict:
    from prism.scenes.collision import build_collision_scene, run_collision
    from prism.simulation import Simulation, SimulationUnstable, TimeStepTooLarge
    ks = range(6) if quick else range(10)
    models = {}
    for model in ("deformable", "rigid"):
        rigid = model == "rigid"
        m, s, _ = build_collision_scene(rigid=rigid)
        crit = Simulation(m, s, dt="auto").critical.dt_crit
        t = time.perf_counter()
        run_collision(dt=crit, rigid=rigid)
        warm = time.perf_counter() - t
        dts = [crit / 2 ** k for k in ks]
        if paper_dt and not quick and not rigid:
            dts.append(PAPER["angular_momentum_residual_dt"])
        rows = []
        for dt in dts:
            _progress(f"collision {model}: dt = {dt:.3g} s")
            try:
                r, wall, reps, same = _timed(lambda: run_collision(dt=dt, rigid=rigid),
                                             lambda r: r["wall_time_s"], lambda r: r["u_b"])
            except (SimulationUnstable, TimeStepTooLarge) as exc:
                rows.append({"dt": dt, "status": f"failed: {type(exc).__name__}"})
                continue
            rows.append({
                "dt": dt, "dt_over_crit": dt / crit, "steps": r["steps"], "wall_s": wall,
                "steps_per_s": r["steps"] / wall, "repeats": reps, "repeats_identical": same,
                "value": r["u_b"], "u_a": r["u_a"], "omega_a": r["omega_a"], "omega_b": r["omega_b"],
                "separated": r["separated"], "max_contacts": r["max_contacts"],
                "momentum_error": r["linear_momentum_error_relative"],
                "angular_momentum_residual": r["angular_momentum_residual"],
                "angular_momentum_residual_relative": r["angular_momentum_residual_over_I_omega_b"],
                "energy_balance_J": r["energy_balance_error"],
                "energy_balance_relative": abs(r["energy_balance_error"]) / r["kinetic_energy_before"],
                "internal_vibration_J": r["internal_vibration_kinetic_energy"],
                "paper_dt": dt == PAPER["angular_momentum_residual_dt"], "status": "ok"})
        ladder = [r for r in _ok_rows(rows) if not r["paper_dt"]]
        ref = richardson([r["dt"] for r in ladder], [r["value"] for r in ladder])
        for r in _ok_rows(rows):
            r["error"] = abs(r["value"] - ref["reference"]) / abs(ref["reference"])
            if ref["method"].startswith("finest") and r is ladder[-1]:
                r["error"] = None        # the reference itself
        models[model] = {"dt_critical_estimate": crit, "dt_start": crit, "dt_start_rule": "critical estimate",
                         "warmup_wall_s": warm, "rows": rows, "reference": ref}
    return {"description": "Two unit cubes, 10 m/s, offset L/4. Quantity: u_b [m/s]; error relative to each "
                           "model's own dt → 0 reference. Conserved quantities: linear momentum, angular "
                           "momentum about O (absolute, the paper's measure), the energy balance against the "
                           "initial kinetic energy (50 kJ). Wall time: the scene's loop, which samples the "
                           "contacts every 20 µs of simulated time (at the rigid model's largest dt that is "
                           "every 2–3 steps, so Python overhead lowers its steps/s).",
            "models": models}


def sweep_gabion(quick: bool, **_) -> dict:
    from prism.scenes.gabion import QUICK, run_fill, run_gabion
    from prism.simulation import SimulationUnstable, TimeStepTooLarge
    t = time.perf_counter()
    _progress("gabion: fill (shared by all runs)")
    fill = run_fill(QUICK)
    fill_wall = time.perf_counter() - t
    factors = [1, 2] if quick else [1, 2, 4]
    models = {}
    for model in ("rigid", "deformable"):
        s = dataclasses.replace(QUICK, boulder_rigid=model == "rigid")
        t = time.perf_counter()
        w = run_gabion(dataclasses.replace(s, impact_time=1e-3), fill=fill)
        warm = time.perf_counter() - t
        crit = w["dt_critical_estimate"]
        runs = []
        for f in factors:
            dt = crit / f
            _progress(f"gabion {model} boulder: dt = {dt:.3g} s")
            try:
                r = run_gabion(dataclasses.replace(s, dt=dt), fill=fill)
            except (SimulationUnstable, TimeStepTooLarge, RuntimeError) as exc:
                runs.append(({"dt": dt, "status": f"failed: {type(exc).__name__}"}, None))
                continue
            runs.append(({
                "dt": dt, "dt_over_crit": dt / crit, "steps": r["steps"], "wall_s": r["impact_wall_time_s"],
                "steps_per_s": r["impact_steps_per_second"], "settle_wall_s": r["settle_wall_time_s"],
                "repeats": 1, "contact_time_s": r["contact_time"], "end_time_s": r["series"]["time"][-1],
                "deformation_at_end": r["deformation_at_end"], "max_deformation": r["max_deformation"],
                "penetration": r["penetration"], "peak_contact_force": r["peak_contact_force"],
                "yielded_wires": r["yielded_wires"], "broken_wires": r["broken_wires"],
                "energy_balance_J": r["energy"]["balance_error"],
                "energy_balance_relative": r["energy"]["balance_error_relative"],
                "momentum_error": None, "status": "ok"}, r["series"]))
        ok = [(row, ser) for row, ser in runs if ser is not None]
        t_star = min(row["end_time_s"] for row, _ in ok) if ok else None
        for row, ser in ok:
            row["value"] = float(np.interp(t_star, ser["time"], ser["deformation"]))
        ref = richardson([row["dt"] for row, _ in ok], [row["value"] for row, _ in ok]) if ok else \
            {"reference": None, "method": "no run", "orders": [], "asymptotic": None, "uncertainty": None}
        for row, _ in ok:
            row["error"] = None if row is ok[-1][0] else abs(row["value"] - ref["reference"]) / abs(ref["reference"])
        if ok and not ref["method"].startswith("finest"):
            # the issue asks for the finest dt as the gabion's reference; keep the extrapolation as information
            ref = {**ref, "reference": ok[-1][0]["value"], "method": "finest run",
                   "uncertainty": float(np.ptp([row["value"] for row, _ in ok]))}
        models[model] = {"dt_critical_estimate": crit, "dt_start": crit, "dt_start_rule": "critical estimate",
                         "warmup_wall_s": warm, "t_star_s": t_star, "rows": [row for row, _ in runs],
                         "reference": ref}
    return {"description": "Quick gabion (square mesh, 38-stone fill shared by all runs, 0.02 s impact). Quantity: "
                           "front-face deformation δ [m] at t* (the earliest end time of the model's runs, "
                           "about 0.02 s after contact), interpolated in the 20 µs series; error relative to the "
                           "finest run. Wall time and steps: the impact stage. Momentum is not conserved "
                           "(ground, gravity); the energy balance is against the boulder's 3,750 J.",
            "fill_wall_s": fill_wall, "fill_stones": fill["n_stones"], "models": models}


def scaling(quick: bool, sizes=None, **_) -> dict:
    from benchmarks.contact_speed import bench_settling
    from benchmarks.torque_speed import bench_free_cubes, bench_one_cube
    from prism.scenes.settling import settling_steps
    sizes = list(sizes or ([1, 8, 64, 512] if quick else [1, 8, 64, 512, 4096]))
    _progress("scaling: one cube, torque scene")
    one = bench_one_cube(50_000 if quick else 300_000)
    series = {}
    for kind in ("settling", "free"):
        for model in ("deformable", "rigid"):
            rows = []
            for n in sizes:
                _progress(f"scaling: {n} {model} cubes, {kind}")
                with PeakRSS() as mem:
                    if kind == "settling":
                        steps = settling_steps(n, quick)
                        r = bench_settling(n, steps, warm=max(200, steps), rigid=model == "rigid")
                    else:
                        steps = max(200, int((20_000 if quick else 100_000) / n))
                        r = bench_free_cubes(n, steps, rigid=model == "rigid")
                r.update(peak_rss_MB=mem.peak_bytes / 2 ** 20, peak_rss_increase_MB=mem.increase_bytes / 2 ** 20,
                         peak_rss_increase_per_node=mem.increase_bytes / r["n_nodes"], peak_rss_method=mem.method)
                rows.append(r)
            n = np.array([r["n_cubes"] for r in rows], float)
            cost = np.array([r["ns_per_body_step"] for r in rows]) * n * 1e-9      # s per step
            big = n >= 64
            series[f"{kind}, {model}"] = {"rows": rows, "growth": {
                "all": growth_exponent(n, cost), "n_ge_64": growth_exponent(n[big], cost[big])}}
    return {"description": "Settling: n cubes (0.1 m, E = 1e9 Pa) falling into a pfacet box under gravity, timed "
                           "after a warm-up of as many steps (best of 2; `benchmarks/contact_speed.py`). Free: n "
                           "torque-test cubes 2 m apart that never touch, dt = 1e-6 s (best of 3; "
                           "`benchmarks/torque_speed.py`). Contacts: touching contacts at the end of the timed "
                           "run; contact-steps/s = contacts × steps / wall. Growth exponent p: least-squares fit "
                           "of log(wall time per step) against log(n).",
            "sizes": sizes, "one_cube": one, "series": series, "memory_note": MEMORY_NOTE}


def elastic(quick: bool, **_) -> dict:
    from prism.scenes.elastic import CASES, run_elastic
    factors = (1.0, 0.5) if quick else (1.0, 0.5, 0.25, 0.1)
    res = run_elastic(list(CASES), factors, progress=True)
    return {"description": "The elastic contact scenes of `prism.scenes.elastic` (no damping, no friction, "
                           "restitution 1): the largest |energy balance| over each run, sampled at the same "
                           "times at every dt, over the case's energy scale (the stack: its gravity potential "
                           "above the ground; else the kinetic energy, the tumbling cube's at its first touch). "
                           "dt: fixed, the factor × the smallest step of a dt=\"auto\" run of the case. Observed order: log2 of the fall per halving of dt "
                           "(2: the leapfrog's error; about 0: a force that jumps as contacts hand over).",
            **res}


RUNNERS = {"torque": sweep_torque, "collision": sweep_collision, "gabion": sweep_gabion, "elastic": elastic,
           "scaling": scaling}


# ============================================================================ command line
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a subset in a few minutes (report_quick.*)")
    ap.add_argument("--only", default=None, help=f"comma-separated sections to run: {','.join(SECTIONS)}")
    ap.add_argument("--sizes", default=None, help="scaling sizes, comma-separated (default 1,8,64,512[,4096])")
    ap.add_argument("--no-paper-dt", action="store_true",
                    help="leave out the runs at the paper's time steps (full mode)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument("--render", action="store_true", help="only rewrite the Markdown and plots from the JSON")
    a = ap.parse_args(argv)
    outdir = Path(a.out) if a.out else RESULTS
    outdir.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if a.quick else ""
    jpath, mpath = outdir / f"report{suffix}.json", outdir / f"report{suffix}.md"
    only = SECTIONS if a.only is None else tuple(x.strip() for x in a.only.split(",") if x.strip())
    bad = [x for x in only if x not in SECTIONS]
    if bad:
        ap.error(f"unknown section(s) {', '.join(bad)}; choose from {', '.join(SECTIONS)}")
    old = json.loads(jpath.read_text()) if jpath.exists() and (a.only or a.render) else None
    if a.render:
        if old is None:
            ap.error(f"--render: no {jpath}")
        report = old
    else:
        t0 = time.perf_counter()
        report = {"benchmark": "report", "mode": "quick" if a.quick else "full",
                  "command": "python -m benchmarks" + (" " + " ".join(argv if argv is not None else sys.argv[1:])
                                                       if (argv if argv is not None else sys.argv[1:]) else ""),
                  "machine": machine(), "paper": PAPER,
                  "notes": {"wall_time": WALL_NOTE.replace("MIN_WALL", str(MIN_WALL)), "memory": MEMORY_NOTE,
                            "load": "os.getloadavg() at the start and end of each section; the benchmark itself "
                                    "adds about 1"},
                  "sections": dict(old["sections"]) if old else {}}
        kw = {"paper_dt": not a.no_paper_dt,
              "sizes": [int(v) for v in a.sizes.split(",")] if a.sizes else None}
        for name in only:
            _progress(f"== {name}")
            args = {"paper_dt": kw["paper_dt"]} if name in ("torque", "collision") else \
                {"sizes": kw["sizes"]} if name == "scaling" else {}
            report["sections"][name] = _clean(_section(RUNNERS[name], a.quick, **args))
            jpath.write_text(json.dumps(_clean(report), indent=1) + "\n")   # keep what is done
        report["total_wall_s"] = time.perf_counter() - t0
    report["plots"] = plot_report(report, outdir, suffix)
    report.update(load_contamination(report))
    report["findings"] = {k: section_findings(k, v) for k, v in report.get("sections", {}).items()}
    report = _clean(report)
    jpath.write_text(json.dumps(report, indent=1) + "\n")
    mpath.write_text(markdown_report(report))
    print(markdown_report(report))
    print(f"written {jpath}, {mpath}" + "".join(f", {p}" for p in report["plots"]["written"]))
    if report["plots"].get("skipped"):
        print(f"plots skipped: {report['plots']['skipped']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
