"""The benchmark report's pure functions on synthetic data with known answers (no timing, no runs).
They test benchmarks/ itself, so they live beside it; tests/ imports nothing from benchmarks/."""
import math

import numpy as np
import pytest

from benchmarks.run import (fmt, growth_exponent, load_contamination, markdown_report, md_table,
                            paper_comparison, richardson)


def ladder(n=6, h0=1e-3):
    return [h0 / 2 ** k for k in range(n)]


@pytest.mark.parametrize("p", [1.0, 2.0, 3.0])
def test_richardson_recovers_order_and_limit(p):
    dts = ladder()
    q = [3.0 + 0.7 * h ** p / 1e-3 ** p + 0.0 * h for h in dts]
    r = richardson(dts, q)
    assert r["asymptotic"] is True
    assert r["observed_order"] == pytest.approx(p, rel=1e-6)
    assert r["reference"] == pytest.approx(3.0, abs=1e-12)
    assert r["method"].startswith("Richardson")
    assert all(o == pytest.approx(p, rel=1e-6) for o in r["orders"])


def test_richardson_order_with_higher_term_and_shuffled_input():
    dts = ladder(7)
    q = [1.0 + 2.0 * h ** 2 / 1e-6 + 0.1 * h ** 3 / 1e-9 for h in dts]
    o = np.random.default_rng(1).permutation(len(dts))
    r = richardson(np.array(dts)[o], np.array(q)[o])
    assert r["observed_order"] == pytest.approx(2.0, abs=0.02)
    assert r["reference"] == pytest.approx(1.0, abs=1e-4)


def test_richardson_not_asymptotic_falls_back_to_finest():
    dts = ladder(5)
    q = [5.0, 5.1, 4.95, 5.02, 5.0]          # finest first after sorting: 5.0 (dt smallest)
    q = q[::-1]                              # values listed coarse to fine
    r = richardson(dts, q)
    assert r["asymptotic"] is False
    assert r["reference"] == q[-1]
    assert r["method"].startswith("finest run")
    assert None in r["orders"]
    assert r["uncertainty"] == pytest.approx(np.ptp(sorted(zip(dts, q))[0:3], axis=0)[1])


def test_richardson_few_points_and_roundoff():
    assert richardson([1e-3], [2.0])["method"] == "single run"
    two = richardson([1e-3, 5e-4], [2.0, 2.1])
    assert two["reference"] == 2.1 and two["uncertainty"] == pytest.approx(0.1)
    three = richardson(ladder(3), [1.0 + h for h in ladder(3)])
    assert three["asymptotic"] is None and three["reference"] == pytest.approx(1.0 + ladder(3)[-1])
    assert three["observed_order"] == pytest.approx(1.0)
    flat = richardson(ladder(4), [7.0, 7.0, 7.0, 7.0 * (1 + 1e-15)])
    assert "round-off" in flat["method"] and flat["reference"] == pytest.approx(7.0)
    with pytest.raises(ValueError):
        richardson([], [])


def test_growth_exponent():
    n = np.array([1, 8, 64, 512, 4096])
    assert growth_exponent(n, 3e-6 * n ** 1.1) == pytest.approx(1.1)
    noisy = 2e-6 * n * np.array([1.02, 0.97, 1.01, 0.99, 1.0])
    assert growth_exponent(n, noisy) == pytest.approx(1.0, abs=0.01)
    assert growth_exponent([8], [1.0]) is None
    assert growth_exponent([8, 64], [1.0, float("nan")]) is None


def test_fmt_and_md_table():
    assert fmt(None) == "—" and fmt(float("nan")) == "—" and fmt(math.inf) == "—"
    assert fmt(12345.6, ",.0f") == "12,346" and fmt("x") == "x" and fmt(True) == "yes"
    t = md_table([{"a": 1.5, "b": "s"}, {"a": None}], [("a", "A", ".2f"), ("b", "B", "s")])
    assert t.splitlines() == ["| A | B |", "|---:|:---|", "| 1.50 | s |", "| — | — |"]


def _row(dt, value, error, **kw):
    return {"dt": dt, "dt_over_crit": 1.0, "steps": 10, "wall_s": 0.1, "steps_per_s": 100.0, "value": value,
            "error": error, "status": "ok", **kw}


def test_markdown_report_synthetic():
    ref = {"reference": 1.0, "method": "analytic", "uncertainty": 0.0, "orders": [], "asymptotic": None}
    rep = {"mode": "quick", "command": "python -m benchmarks --quick",
           "machine": {"cpu": "TestCPU", "cores": 2, "date": "today", "git_commit": "abc"},
           "sections": {
               "torque": {"date": "d", "loadavg_start": [3.0, 1, 1], "loadavg_end": [1.0, 1, 1],
                          "section_wall_s": 1.0, "description": "torque desc",
                          "models": {"deformable": {"dt_start": 1e-6, "dt_start_rule": "critical estimate",
                                                    "reference": ref,
                                                    "rows": [_row(1e-9, 1.0, 2e-7), _row(1e-6, 1.0, 3e-7),
                                                             {"dt": 2e-6, "status": "failed: X"}]}}},
               "collision": {"models": {"deformable": {"reference": ref, "rows": [
                   _row(1e-10, 8.9, 1e-5, angular_momentum_residual=4e-12),
                   _row(1e-9, 8.9, 1e-5, angular_momentum_residual=9e-12)]}}},
               "scaling": {"one_cube": {"steps_per_s": 600000.0}, "description": "s",
                           "series": {"free, rigid": {"rows": [{"n_cubes": 8, "n_nodes": 72, "steps": 5,
                                                                "body_steps_per_s": 1e6, "ns_per_body_step": 1e3}],
                                                      "growth": {"all": 1.01, "n_ge_64": None}}}}},
           "plots": {"written": [], "skipped": "matplotlib is not installed"}}
    md = markdown_report(rep)
    assert md.startswith("# PRISM speed against error (quick)")
    assert "**Load-contaminated:**" in md                     # 1-minute load 3.0 > 1.5
    assert "| steps/s, one deformable cube" in md and "16,350" in md and "600,000" in md
    assert "2.00e-07" in md and "at dt = 1e-9 s" in md        # the torque row at the paper's dt
    assert "4.00e-12" in md and "at dt = 1e-10 s" in md       # the collision row at the paper's dt
    assert "failed: X" in md and "- Deformable cube: the ω error does not decrease with dt" in md
    assert "| free, rigid | 8 | 72 |" in md and "1.010" in md
    assert "Plots skipped: matplotlib is not installed." in md
    assert load_contamination(rep)["load_contaminated"] is True
    rep["sections"]["torque"]["loadavg_start"] = [1.2, 1, 1]
    assert load_contamination(rep) == {"load_contaminated": False, "max_loadavg_1min": 1.2, "threshold": 1.5}
    rows = paper_comparison(rep)
    assert [r["prism"] for r in rows] == ["600,000", "2.00e-07", "4.00e-12"]


def test_section_findings_synthetic():
    from benchmarks.run import section_findings
    rows = [_row(4e-7, 0.061, None, energy_balance_relative=0.02, contact_time_s=7e-4),
            _row(2e-7, 0.058, None, energy_balance_relative=0.012),
            _row(1e-7, 0.060, None, energy_balance_relative=0.007)]
    drows = [dict(r, contact_time_s=2e-5) for r in rows]
    sec = {"models": {"rigid": {"rows": rows}, "deformable": {"rows": drows}}}
    notes = section_findings("gabion", sec)
    assert any("not monotone in dt" in n and "not converged" in n for n in notes)
    assert any("2.00 % → 1.20 % → 0.70 %" in n and "depends on the time step" in n for n in notes)
    assert any("first-contact time is 2e-05 s" in n for n in notes)
    dts, vals = ladder(6), [1.0, 1.2, 0.9, 1.1, 0.95, 1.05]
    col = {"models": {"deformable": {"reference": richardson(dts, vals), "rows": [
        _row(h, v, 0.0, angular_momentum_residual=1e-12) for h, v in zip(dts, vals)]}}}
    notes = section_findings("collision", col)
    assert any("not in its asymptotic range" in n and "without a trend" in n for n in notes)
    assert any("round-off (1.0e-12–1.0e-12" in n for n in notes)


def test_machine_probe_chase_ring_is_one_cycle_through_every_line():
    # the 4 MiB pointer chase must visit every cache line once per lap (a shorter cycle would time a
    # smaller, cache-resident loop and report a latency that is not the 4 MiB one)
    from benchmarks.machine_probe import _LINES, _RING
    i, seen = 0, np.zeros(_LINES, bool)
    for _ in range(_LINES):
        assert i % 8 == 0 and not seen[i // 8]
        seen[i // 8] = True
        i = int(_RING[i])
    assert i == 0 and seen.all()
    assert _RING.nbytes == 4 * 2 ** 20 and _LINES * 64 == _RING.nbytes


def test_rigid_vs_deformable_usable_dt_is_where_every_finer_run_stays_within():
    """benchmarks/rigid_vs_deformable.usable_dt: on a ladder (coarse to fine) whose error dips under
    the tolerance at a coarse dt and rises again (the deformable collision's ladder does), the usable
    dt is the coarsest from which every finer run is within it, not the first run that is."""
    from benchmarks.rigid_vs_deformable import usable_dt
    errors = [2e-3, 5e-5, 3e-4, 8e-5, 2e-6, 1e-6]
    rows = [{"dt": 1e-6 / 2 ** k, "u_b_error": e} for k, e in enumerate(errors)]
    assert usable_dt(rows, 1e-4)["dt"] == 1e-6 / 8          # not 1e-6 / 2, where it first dips
    assert usable_dt(rows, 1e-3)["dt"] == 1e-6 / 2
    assert usable_dt(rows, 1e-2)["dt"] == 1e-6
    assert usable_dt(rows, 1e-7) is None
    rows[-1]["u_b_error"] = float("nan")                    # a failed finest run: nothing usable
    assert usable_dt(rows, 1e-2) is None


def _elastic_runs(balances, factors=(1.0, 0.5, 0.25, 0.1)):
    return [{"factor": f, "dt": 1e-5 * f, "steps": int(100 / f), "energy_scale": 10.0, "max_abs_balance": b,
             "max_abs_balance_relative": b / 10.0, "max_gain_relative": b / 10.0, "wall_time_s": 0.1}
            for f, b in zip(factors, balances)]


@pytest.mark.parametrize("balances, says", [
    ([1.0, 0.25, 1 / 16, 0.01], "the integrator's error"),          # order 2
    ([1.0, 1.0, 1.0, 1.0], "does not fall with dt"),                # a contact's jumps
    ([1.0, 0.7, 0.5, 0.1], "more slowly than dt²")])                 # order 1
def test_elastic_findings_tell_the_integrators_error_from_energy_made_by_contacts(balances, says):
    from benchmarks.run import section_findings
    from prism.scenes.elastic import observed_orders
    runs = _elastic_runs(balances)
    sec = {"cases": {"case": {"runs": runs, "orders": observed_orders(runs)}}}
    (note,) = section_findings("elastic", sec)
    assert says in note
    report = {"machine": {}, "sections": {"elastic": {**sec, "description": "d", "loadavg_start": [0, 0, 0],
                                                      "loadavg_end": [0, 0, 0], "date": "-", "section_wall_s": 1}}}
    md = markdown_report(report)
    assert "## Elastic contacts" in md and says in md
