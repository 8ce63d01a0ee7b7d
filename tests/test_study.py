"""Design studies (prism.study): the grid, the results table, resuming, failed cases, and real Dask
runs (a local cluster; a `dask scheduler` with two `dask worker` processes, one of them SIGKILLed
while it holds a case). Every scene result a study reports is checked against the scene's own run."""
from __future__ import annotations

import ast
import dataclasses
import importlib.util
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from prism.scenes.collision import run_collision
from prism.scenes.gabion import run_fill, run_gabion, run_settle
from prism.study import (RESULTS, ResultsTable, Study, StudyProgress, StudyScene, base_params, gabion_setup,
                         plot_study, read_table, run_study)
from prism.study.cases import engine_version
from prism.study.table import parse_value

ROOT = Path(__file__).resolve().parents[1]
dask_installed = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                    reason="dask and distributed are not installed (pip install -e '.[study]')")

#: short gabion cases: a dozen stones, short stages (a few seconds each)
SHORT_GABION = {"n_stones": 12, "fill_settle_time": 0.02, "settle_time": 0.002, "impact_time": 0.002}
#: short collision cases (about a thousand steps each)
SHORT_COLLISION = {"max_time": 0.002}


def collision_study(speeds=(5.0, 10.0), offsets=(0.25,), **base):
    return Study("collision", dict(base_params("collision"), **SHORT_COLLISION, **base),
                 {"speed": list(speeds), "offset": list(offsets)})


def _results(rows, scene):
    return {r["case"]: {k: r[k] for k in RESULTS[scene]} for r in rows}


# ----------------------------------------------------------------------------- the grid
def test_grid_is_the_product_and_cases_with_one_fill_share_its_stage():
    axes = {"boulder_speed": [5.0, 10.0, 15.0], "boulder_mass": [75.0, 300.0], "boulder_height": [0.25, 0.5],
            "seed": [1, 2]}
    study = Study("gabion", base_params("gabion", quick=True), axes)
    assert len(study.cases) == 24 and len({c.id for c in study.cases}) == 24
    # the last axis varies fastest
    assert [c.params["seed"] for c in study.cases[:4]] == [1, 2, 1, 2]
    assert [c.params["boulder_height"] for c in study.cases[:4]] == [0.25, 0.25, 0.5, 0.5]
    # one fill-and-settle stage per seed: the boulder's parameters are not the fill's
    stages = study.stages()
    assert len(stages) == 2
    for c in study.cases:
        same = [d for d in study.cases if d.params["seed"] == c.params["seed"]]
        assert {d.stage for d in same} == {c.stage}
    other_mesh = Study("gabion", base_params("gabion", quick=True), {"mesh": ["square", "hexagonal"]})
    assert len(other_mesh.stages()) == 2
    assert other_mesh.cases[1].params["opening"] is None         # the hexagonal mesh has no square cell
    # the case id is the digest of every parameter: the same case in another grid keeps its id
    again = Study("gabion", base_params("gabion", quick=True), {"seed": [2], "boulder_speed": [15.0],
                                                               "boulder_height": [0.5], "boulder_mass": [300.0]})
    assert again.cases[0].id == study.cases[-1].id


@pytest.mark.parametrize("axes, message", [
    ({"boulder_speed": [5.0, 5.0]}, "boulder_speed lists a value twice"),
    ({"boulder_spead": [5.0]}, "no parameter 'boulder_spead'"),
    ({"boulder_mass": [75.0, -1.0]}, "boulder_mass must be positive"),
    ({"dt": [1.0]}, "gabion --dt"),
])
def test_bad_grids_are_refused_naming_the_parameter(axes, message):
    with pytest.raises(ValueError, match=message):
        Study("gabion", base_params("gabion", quick=True), axes)


# ----------------------------------------------------------------------------- the table
def test_table_round_trips_floats_and_resume_keeps_only_whole_ok_rows(tmp_path):
    cols = ["case", "status", "x", "error", "params"]
    path = tmp_path / "t.csv"
    t = ResultsTable(path, cols)
    values = [0.1 + 0.2, 1e-300, -2.5e17, 1 / 3]
    for i, v in enumerate(values):
        t.append({"case": f"c{i}", "status": "ok", "x": v, "params": {"v": v}})
    t.append({"case": "bad", "status": "failed", "error": "ValueError: one\nline"})
    with open(path, "a") as f:
        f.write("cut,ok,0.12")                # a row cut short: no newline
    rows = read_table(path)
    assert [r["x"] for r in rows[:4]] == values and [r["params"]["v"] for r in rows[:4]] == values
    assert rows[4]["error"] == "ValueError: one line" and len(rows) == 5
    with pytest.raises(ValueError, match="columns"):
        ResultsTable(path, cols + ["y"])
    t2 = ResultsTable(path, cols)
    assert sorted(t2.done) == ["c0", "c1", "c2", "c3"]
    assert [r["case"] for r in read_table(path)] == ["c0", "c1", "c2", "c3"]     # failed and cut rows dropped
    t3 = ResultsTable(path, cols, rerun=["c1", "c9"])                            # --force of c1 (and a new c9)
    assert sorted(t3.done) == ["c0", "c2", "c3"] and [r["case"] for r in read_table(path)] == ["c0", "c2", "c3"]


def test_resumed_table_reruns_the_cases_of_another_engine(tmp_path):
    cols = ["case", "engine", "status", "error", "params"]
    path = tmp_path / "e.csv"
    t = ResultsTable(path, cols, engine="0.1.0+aaa")
    t.append({"case": "c0", "engine": "0.1.0+aaa", "status": "ok"})
    t.append({"case": "c1", "engine": "0.1.0+bbb", "status": "ok"})
    assert sorted(ResultsTable(path, cols, engine="0.1.0+bbb").done) == ["c1"]
    assert [r["case"] for r in read_table(path)] == ["c0", "c1"]               # the other engine's row stays
    assert sorted(ResultsTable(path, cols).done) == ["c0", "c1"]
    assert [parse_value(s) for s in ("3", "3.0", "True", "", "auto")] == [3, 3.0, True, None, "auto"]


def test_json_lines_table_round_trips_and_resumes_like_the_csv(tmp_path):
    cols = ["case", "engine", "status", "x", "error", "params"]
    path = tmp_path / "t.jsonl"
    t = ResultsTable(path, cols, engine="e1")
    values = [0.1 + 0.2, 1e-300, -2.5e17, float("nan")]
    for i, v in enumerate(values):
        t.append({"case": f"{i}", "engine": "e1", "status": "ok", "x": v, "params": {"v": i, "w": [1.5]}})
    t.append({"case": "bad", "engine": "e1", "status": "failed", "error": "ValueError: one\nline"})
    with open(path, "a") as f:
        f.write('{"case": "cut", "engi')      # a row cut short: no newline
    rows = read_table(path)
    assert [r["x"] for r in rows[:3]] == values[:3] and rows[3]["x"] is None and len(rows) == 5
    assert [r["case"] for r in rows] == ["0", "1", "2", "3", "bad"] and rows[2]["params"] == {"v": 2, "w": [1.5]}
    assert rows[4]["error"] == "ValueError: one line" and rows[0]["error"] is None
    assert [json.loads(line)["case"] for line in path.read_text().splitlines()[:5]] == ["0", "1", "2", "3", "bad"]
    with pytest.raises(ValueError, match="columns"):
        ResultsTable(path, cols + ["y"])
    t2 = ResultsTable(path, cols, engine="e1", rerun=["1"])
    assert sorted(t2.done) == ["0", "2", "3"] and [r["case"] for r in read_table(path)] == ["0", "2", "3"]
    assert ResultsTable(path, cols, engine="e2").done == {}


def test_case_ids_that_look_like_numbers_read_back_as_ids(tmp_path):
    cols = ["case", "engine", "status", "x", "worker", "error", "params"]
    path = tmp_path / "n.csv"
    t = ResultsTable(path, cols)
    ids = ["820373987381", "12e456789012", "0000000000ab", "inf", "nan"]
    for i, c in enumerate(ids):
        t.append({"case": c, "engine": "1234", "status": "ok", "x": float(i), "worker": "7", "error": "",
                  "params": {}})
    rows = read_table(path)
    assert [r["case"] for r in rows] == ids and {r["engine"] for r in rows} == {"1234"}
    assert [r["worker"] for r in rows] == ["7"] * 5 and [r["x"] for r in rows] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert {r["error"] for r in rows} == {None}
    assert sorted(ResultsTable(path, cols).done) == sorted(ids)


def test_progress_lines_every_interval_and_a_final_one():
    now = [0.0]
    out = io.StringIO()
    p = StudyProgress(4, stream=out, every=10.0, clock=lambda: now[0])
    p.update(ended=1, left=2)             # before the interval: nothing
    now[0] = 11.0
    p.update(ended=1, failed=1, left=1)
    now[0] = 12.0
    p.update(ended=1)                     # within the interval again: nothing
    p.update(ended=1, final=True)
    lines = out.getvalue().splitlines()
    assert lines == ["  study: 2/4 cases ended (1 failed), 1 left, 11 s, ETA 11 s",
                     "  study: 4/4 cases ended (1 failed), 12 s in total"]
    # resumed: 6 of 10 cases already in the table; 2 more in 10 s leave 2 for 10 s more
    now[0] = 0.0
    out = io.StringIO()
    p = StudyProgress(10, stream=out, every=10.0, clock=lambda: now[0])
    p.skipped = 6
    p.update(ended=6)
    now[0] = 10.0
    p.update(ended=2, left=2)
    assert out.getvalue().splitlines() == ["  study: 8/10 cases ended (0 failed), 2 left, 10 s, ETA 10 s"]


def test_plot_averages_the_seeds_of_the_ok_rows(tmp_path):
    pytest.importorskip("matplotlib")
    from prism.study import plot_study
    rows = [{"status": "ok", "speed": 5.0, "offset": 0.1, "seed": 1, "u_b": 1.0},
            {"status": "ok", "speed": 5.0, "offset": 0.1, "seed": 2, "u_b": 3.0},
            {"status": "ok", "speed": 10.0, "offset": 0.1, "seed": 1, "u_b": 4.0},
            {"status": "failed", "speed": 10.0, "offset": 0.1, "seed": 2, "u_b": None},
            {"status": "ok", "speed": 5.0, "offset": 0.2, "seed": 1, "u_b": 7.0}]
    lines = plot_study(rows, tmp_path / "p.png", ["speed", "offset", "seed"], "collision")
    assert lines == {"u_b": {"offset = 0.1": [[5.0, 10.0], [2.0, 4.0]], "offset = 0.2": [[5.0], [7.0]]}}
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="--plot-x"):
        plot_study(rows, tmp_path / "q.png", ["speed", "offset", "seed"], "collision", x="young")


def test_gabion_plot_runs_each_result_against_the_impact_energy(tmp_path):
    """A curve per mass along the speeds; each point at the seeds' mean impact energy (their built
    boulders differ) and mean result; the rows of an older engine left out."""
    pytest.importorskip("matplotlib")
    from prism.study import plot_study
    rows = []
    for m in (75.0, 300.0):
        for v in (5.0, 10.0):
            for seed, dm in ((1, 0.9), (2, 1.1)):
                rows.append({"status": "ok", "engine": "new", "boulder_mass": m, "boulder_speed": v, "seed": seed,
                             "impact_energy": 0.5 * m * dm * v * v, "max_deformation": 1e-4 * m * v * dm,
                             "penetration": 0.0})
    rows.insert(0, dict(rows[0], engine="old", max_deformation=99.0))
    lines = plot_study(rows, tmp_path / "g.png", ["boulder_speed", "boulder_mass", "seed"], "gabion",
                       y=["max_deformation", "penetration"])
    assert sorted(lines) == ["max_deformation", "penetration"]
    xs, ys = lines["max_deformation"]["boulder_mass = 75.0"]
    assert xs == pytest.approx([0.5 * 75 * 25, 0.5 * 75 * 100]) and ys == pytest.approx([1e-4 * 75 * 5,
                                                                                         1e-4 * 75 * 10])
    assert sorted(lines["penetration"]) == ["boulder_mass = 300.0", "boulder_mass = 75.0"]
    with pytest.raises(ValueError, match="--plot-y"):
        plot_study(rows, tmp_path / "h.png", ["boulder_speed", "seed"], "gabion", y="colour")


# ----------------------------------------------------------------------------- running
def test_in_process_study_rows_are_the_scene_runs(tmp_path):
    import numba
    study = collision_study()
    with pytest.raises(ValueError, match="workers is the local cluster's"):
        run_study(study, tmp_path / "s.csv", scheduler="sync", workers=2, progress=False)
    before = numba.get_num_threads()
    summary = run_study(study, tmp_path / "s.csv", scheduler="sync", progress=False)
    assert numba.get_num_threads() == before             # the cases ran on one thread, this process keeps its own
    assert summary["ok"] == 2 and summary["failed"] == 0
    rows = read_table(tmp_path / "s.csv")
    for case in study.cases:
        row = next(r for r in rows if r["case"] == case.id)
        direct = run_collision(**case.params)
        assert row == {**row, **{k: direct[k] for k in RESULTS["collision"]}}
        # equal masses: the centre-of-mass speeds sum to the initial speed (momentum)
        assert abs(row["u_a"] + row["u_b"] - case.params["speed"]) < 1e-12 * case.params["speed"]
        assert row["threads"] == 1 and row["status"] == "ok" and row["params"] == case.params
    # the same study as JSON lines: the same values, typed by JSON
    assert run_study(study, tmp_path / "s.jsonl", scheduler="sync", progress=False)["ok"] == 2
    by_case = {r["case"]: r for r in rows}
    for r in read_table(tmp_path / "s.jsonl"):
        assert {k: v for k, v in r.items() if k != "wall_s"} == {k: v for k, v in by_case[r["case"]].items()
                                                                   if k != "wall_s"}


def test_failed_cases_get_a_row_with_the_error_and_the_study_goes_on(tmp_path):
    study = Study("collision", dict(base_params("collision"), **SHORT_COLLISION), {"young": [1e12, -1.0]})
    summary = run_study(study, tmp_path / "f.csv", scheduler="sync", progress=False)
    assert (summary["ok"], summary["failed"]) == (1, 1)
    rows = {r["young"]: r for r in read_table(tmp_path / "f.csv")}
    assert rows[-1.0]["status"] == "failed" and rows[-1.0]["u_a"] is None
    assert rows[-1.0]["error"].startswith("ValueError:") and "young must be positive" in rows[-1.0]["error"]
    assert rows[1e12]["status"] == "ok" and rows[1e12]["error"] is None


def test_resume_runs_only_the_cases_not_ok_in_the_table(tmp_path):
    out = tmp_path / "r.csv"
    run_study(collision_study(speeds=(5.0, 10.0)), out, scheduler="sync", progress=False)
    first = read_table(out)
    bigger = collision_study(speeds=(5.0, 10.0, 15.0))
    new = bigger.cases[2]
    with open(out, "a") as f:             # the new case failed once, and a row was cut short
        f.write(f"{new.id},failed" + "," * (len(bigger.columns) - 2) + "\nabc,ok,1")
    summary = run_study(bigger, out, scheduler="sync", progress=False)
    assert (summary["skipped"], summary["ok"], summary["failed"]) == (2, 1, 0)
    rows = read_table(out)
    assert rows[:2] == first and [r["case"] for r in rows] == [c.id for c in bigger.cases]
    assert rows[2]["status"] == "ok" and rows[2]["speed"] == 15.0
    assert {r["engine"] for r in rows} == {engine_version()}
    forced = run_study(bigger, out, scheduler="sync", progress=False, force=True)
    assert (forced["skipped"], forced["ok"]) == (0, 3)
    again = read_table(out)
    assert [r["case"] for r in again] == [c.id for c in bigger.cases]
    assert [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in again] == \
        [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in rows]


@dask_installed
def test_local_dask_cluster_gives_the_in_process_results(tmp_path):
    study = collision_study(offsets=(0.1, 0.25))
    summary = run_study(study, tmp_path / "d.csv", scheduler="local", workers=2, progress=False)
    assert (summary["ok"], summary["failed"], summary["workers"]) == (4, 0, 2)
    assert summary["load_s"] is not None and ("compile_s" in summary or "load_s_first" in summary)
    run_study(study, tmp_path / "s.csv", scheduler="sync", progress=False)
    dask_rows, sync_rows = read_table(tmp_path / "d.csv"), read_table(tmp_path / "s.csv")
    # PRISM's results do not depend on the process or thread count: bit-identical
    assert _results(dask_rows, "collision") == _results(sync_rows, "collision")
    assert {r["threads"] for r in dask_rows} == {1}


def node_drop_scene():
    """A scene of one's own: a sphere node (r = 1 cm) at ``speed`` straight down onto a fixed box,
    no gravity or friction; its results: the rebound over the approach speed, and the steps."""
    from prism.builder import SceneBuilder
    from prism.model import Material
    from prism.simulation import Simulation

    def drop(p):
        sb = SceneBuilder()
        m = sb.add_material(Material("rock", young=p["young"], density=2500.0, restitution=p["restitution"]))
        sb.add_fixed_box((0, 0, -0.05), (1.0, 1.0, 0.1), m, 0.01)
        sb.add_node((0.013, 0.021, 0.0205), 0.01, m, velocity=(0.0, 0.0, -p["speed"]))
        sim = Simulation(*sb.build(), dt="auto")
        sim.run(duration=p["time"])
        return {"rebound": float(sim.state.vel[-1, 2] / p["speed"]), "steps": sim.state.step,
                "label": f"e = {p['restitution']}"}

    return StudyScene("node_drop", drop, {"young": 1e9, "restitution": 0.5, "speed": 1.0, "time": 2e-3},
                      ("rebound", "steps", "label"), warm_up={"time": 1e-4})


@pytest.mark.parametrize("scheduler", ["sync", pytest.param("local", marks=dask_installed)])
def test_a_scene_of_ones_own_is_one_function_of_the_parameters(tmp_path, scheduler):
    scene = node_drop_scene()
    study = Study(scene, {"young": 1e10}, {"restitution": [0.5, 0.8], "speed": [1.0, 2.0]})
    assert study.scene == "node_drop" and study.columns[3:8] == ["restitution", "speed", "rebound", "steps", "label"]
    kw = {"workers": 2} if scheduler == "local" else {}
    summary = run_study(study, tmp_path / "own.csv", scheduler=scheduler, progress=False, **kw)
    assert (summary["ok"], summary["failed"]) == (4, 0)
    rows = read_table(tmp_path / "own.csv")
    for r in rows:                    # the scene's own run, bit for bit (tests/test_damping.py checks e itself)
        assert r["rebound"] == scene.run(r["params"])["rebound"] and r["params"]["young"] == 1e10
        assert 0.0 < r["rebound"] < 1.0 and r["label"] == f"e = {r['restitution']}" and r["steps"] > 0
    by = {(r["restitution"], r["speed"]): r["rebound"] for r in rows}
    assert by[0.8, 1.0] > by[0.5, 1.0] and by[0.8, 2.0] > by[0.5, 2.0]
    assert {r["engine"] for r in rows} == {f"{engine_version()}/{scene.version}"}
    again = run_study(study, tmp_path / "own.csv", scheduler="sync", progress=False)
    assert (again["skipped"], again["ok"]) == (4, 0)
    lines = plot_study(tmp_path / "own.csv", tmp_path / "own.png", list(study.axes), "node_drop", y="rebound")
    assert sorted(lines["rebound"]) == ["speed = 1.0", "speed = 2.0"]      # against the first axis, restitution


def test_a_scene_of_ones_own_is_checked_before_anything_runs(tmp_path):
    run = node_drop_scene().run
    with pytest.raises(ValueError, match="name must be an identifier other than"):
        StudyScene("gabion", run, {}, ("x",))
    with pytest.raises(ValueError, match="results must name"):
        StudyScene("drop", run, {"a": 1.0}, "rebound")
    with pytest.raises(ValueError, match="'params' is a column"):
        StudyScene("drop", run, {"params": 1.0}, ("x",))
    with pytest.raises(ValueError, match="warm_up sets 'tme'"):
        StudyScene("drop", run, {"time": 1.0}, ("x",), warm_up={"tme": 0.1})
    with pytest.raises(ValueError, match="no parameter 'yung'"):
        Study(node_drop_scene(), {"yung": 1e9}, {"speed": [1.0]})
    with pytest.raises(ValueError, match="no parameter 'colour'"):
        Study(node_drop_scene(), {}, {"colour": [1.0]})
    # a run that returns too little fails its case with the reason, and the study goes on
    bad = StudyScene("half", lambda p: {"a": p["x"]} if p["x"] > 0 else {}, {"x": 1.0}, ("a",))
    summary = run_study(Study(bad, {}, {"x": [1.0, -1.0]}), tmp_path / "h.csv", scheduler="sync", progress=False)
    assert (summary["ok"], summary["failed"]) == (1, 1)
    failed = [r for r in read_table(tmp_path / "h.csv") if r["status"] == "failed"]
    assert failed[0]["error"] == "KeyError: \"scene half: run returned no 'a' (its results are ['a'])\""


@dask_installed
def test_gabion_cases_share_one_fill_and_settle_stage_passed_as_bytes(tmp_path):
    # a basket 0.15 m deep holds none of the stones: its stage fails, and with it both its cases
    study = Study("gabion", dict(base_params("gabion", quick=True), **SHORT_GABION),
                  {"depth": [0.5, 0.15], "boulder_speed": [5.0, 10.0]})
    summary = run_study(study, tmp_path / "g.csv", scheduler="local", workers=2, progress=False)
    assert (summary["ok"], summary["failed"], summary["stages"]) == (2, 2, 2)
    table = read_table(tmp_path / "g.csv")
    for r in table:
        if r["depth"] == 0.15:
            assert r["status"] == "failed" and r["max_deformation"] is None
            assert r["error"].startswith("fill/settle stage: ValueError: deposition: a stone of"), r["error"]
    rows = {r["boulder_speed"]: r for r in table if r["depth"] == 0.5}
    # the scene's own in-memory path, for the faster case: the same numbers
    s = gabion_setup(study.cases[1].params)
    assert (s.depth, s.boulder_speed) == (0.5, 10.0)
    fill = run_fill(s)
    direct = run_gabion(s, fill=fill, settled=run_settle(s, fill))
    for k in ("max_deformation", "penetration", "rebound_velocity", "peak_contact_force", "porosity", "steps"):
        assert rows[10.0][k] == direct[k], k
    assert rows[10.0]["n_stones"] == direct["n_stones"] == rows[5.0]["n_stones"]
    # a faster boulder of the same mass pushes the face further in the same time after contact
    assert rows[10.0]["max_deformation"] > rows[5.0]["max_deformation"] > 0


def _start(args, env, log):
    return subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=ROOT, env=env, stdout=log,
                            stderr=subprocess.STDOUT)


@dask_installed
def test_real_scheduler_and_workers_survive_a_sigkilled_worker(tmp_path):
    from distributed import Client
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1", PRISM_PROCESSES="2")
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs = [_start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], env, log)]
    try:
        deadline = time.time() + 60
        while not sched_file.is_file() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("A", "B"):
            procs.append(_start(["worker", address, "--name", name, "--nthreads", "1", "--no-nanny",
                                 "--no-dashboard", "--host", "127.0.0.1"], env, log))
        # cases of a few seconds each (a small time step), so that a case is running at the kill
        study = collision_study(speeds=(4.0, 6.0, 8.0), offsets=(0.1, 0.25), dt=2e-8)
        with Client(address) as client:
            client.wait_for_workers(2, timeout=60)
            names = {w["name"]: a for a, w in client.scheduler_info()["workers"].items()}
            result = {}
            runner = threading.Thread(target=lambda: result.update(
                run_study(study, tmp_path / "k.csv", scheduler=address, progress=False, poll=0.2)))
            runner.start()
            held = []
            while runner.is_alive() and not held:
                held = [k for k in client.processing().get(names["A"], ()) if str(k).startswith("collision-")]
                time.sleep(0.05)
            assert held, "worker A never held a case"
            procs[1].send_signal(signal.SIGKILL)
            runner.join(timeout=300)
            assert not runner.is_alive()
        assert (result["ok"], result["failed"]) == (6, 0)
        rows = {r["case"]: r for r in read_table(tmp_path / "k.csv")}
        assert len(rows) == 6
        pid_b = procs[2].pid
        for key in held:           # what A held when it died ran again on B
            assert rows[key.split("-", 1)[1]]["worker"].endswith(f":{pid_b}")
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        log.close()


# ----------------------------------------------------------------------------- command line, packaging
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "prism.study", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_command_line_study_table_plot_and_refusals(tmp_path):
    out, png = tmp_path / "c.csv", tmp_path / "c.png"
    p = _cli("collision", "--speed", "5", "10", "--max-time", "0.002", "--scheduler", "sync", "--out", str(out),
             "--plot", str(png), "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert (summary["cases"], summary["ok"]) == (2, 2)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [r["speed"] for r in read_table(out)] == [5.0, 10.0]
    again = _cli("collision", "--speed", "5", "10", "--max-time", "0.002", "--scheduler", "sync", "--out",
                 str(out), "--json", "--quiet")                        # the same command: nothing to run
    assert again.returncode == 0 and (json.loads(again.stdout)["skipped"], json.loads(again.stdout)["ok"]) == (2, 0)
    bad = _cli("gabion", "--vary", "boulder_colour=red", "--scheduler", "sync", "--out", str(tmp_path / "b.csv"))
    assert bad.returncode == 2 and "no parameter 'boulder_colour'" in bad.stderr
    refused = _cli("collision", "--young", "-1", "--scheduler", "sync", "--out", str(tmp_path / "y.csv"))
    assert refused.returncode == 2 and "--young" in refused.stderr
    failed = _cli("collision", "--vary", "young=1e12,-1", "--max-time", "0.002", "--scheduler", "sync", "--out",
                  str(tmp_path / "f.csv"), "--quiet")
    assert failed.returncode == 1 and "1 failed" in failed.stdout


@pytest.mark.parametrize("scheduler", ["sync", pytest.param("local", marks=dask_installed)])
def test_ctrl_c_leaves_whole_rows_and_the_same_command_resumes(tmp_path, scheduler):
    out = tmp_path / "i.csv"
    args = ["collision", "--speed", "4", "6", "8", "--dt", "2e-8", "--max-time", "0.002", "--scheduler", scheduler,
            "--out", str(out), "--quiet"] + (["--workers", "1"] if scheduler == "local" else [])
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # the study as a user's terminal starts it: SIGINT at its default, even when this suite runs from a
    # background job (a shell without job control starts those with SIGINT ignored, and Python keeps
    # an ignored SIGINT ignored: Ctrl-C would never reach the study)
    p = subprocess.Popen([sys.executable, "-m", "prism.study", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 240
    while time.time() < deadline and p.poll() is None and not (out.is_file() and read_table(out)):
        time.sleep(0.1)                 # until the first case's row is in the table
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    rows = read_table(out)
    assert p.returncode == 130, (stdout, stderr)
    assert stderr.strip().splitlines()[-1] == (f"python -m prism.study: interrupted; {out} keeps {len(rows)} ok "
                                               f"cases, and the same command resumes the study")
    assert "Traceback" not in stderr and 1 <= len(rows) < 3 and all(r["status"] == "ok" for r in rows)
    assert out.read_text().endswith("\n")
    again = _cli(*args, "--json")
    assert again.returncode == 0, again.stderr
    summary = json.loads(again.stdout)
    assert (summary["skipped"], summary["ok"]) == (len(rows), 3 - len(rows))
    assert sorted(r["speed"] for r in read_table(out)) == [4.0, 6.0, 8.0]


@dask_installed
def test_a_failed_case_on_a_local_cluster_is_a_row_not_a_traceback(tmp_path):
    p = _cli("collision", "--vary", "young=1e12,-1", "--max-time", "0.002", "--workers", "1", "--out",
             str(tmp_path / "f.csv"))
    assert p.returncode == 1 and "1 failed" in p.stdout, p.stderr
    assert "Traceback" not in p.stderr and "Compute Failed" not in p.stderr, p.stderr
    failed = [r for r in read_table(tmp_path / "f.csv") if r["status"] == "failed"]
    assert len(failed) == 1 and "young must be positive" in failed[0]["error"]


@dask_installed
def test_dask_is_imported_by_prism_study_only(monkeypatch):
    for path in (ROOT / "prism").rglob("*.py"):
        if "study" in path.relative_to(ROOT / "prism").parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] in ("dask", "distributed") for n in names), path
    monkeypatch.setitem(sys.modules, "distributed", None)       # as if the extra were not installed
    with pytest.raises(ImportError, match=r"pip install -e '\.\[study\]'"):
        run_study(collision_study(), "unused.csv", scheduler="local", progress=False)


def test_the_study_sources_are_not_kernel_sources():
    # editing prism/study must not discard the compiled kernels (prism.kernel_cache)
    from prism.kernel_cache import _kernel_sources
    sources = [p.relative_to(ROOT / "prism").parts[0] for p in _kernel_sources()]
    assert "study" not in sources and "contact" in sources


def test_task_functions_take_and_return_plain_data():
    # what a worker anywhere receives and returns: no file paths, no live objects
    from prism.study import tasks
    params = {**base_params("gabion", quick=True), **SHORT_GABION, "n_stones": 2}
    stage = tasks.gabion_stage(params)
    assert isinstance(stage["fill_h5"], bytes) and isinstance(stage["settled_h5"], bytes)
    assert stage["fill_h5"][:8] == b"\x89HDF\r\n\x1a\n"
    row = tasks.run_case("gabion", params, stage)
    assert json.loads(json.dumps(row)) == row
    with pytest.raises(ValueError, match="needs its fill-and-settle stage"):
        tasks.run_case("gabion", params)
    assert dataclasses.asdict(gabion_setup(params))["n_stones"] == 2


@dask_installed
@pytest.mark.slow
def test_a_cold_kernel_cache_is_compiled_once_before_the_cases_fan_out(tmp_path, monkeypatch):
    # an empty cache directory for the workers (the local cluster's workers inherit the environment)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))
    study = collision_study(offsets=(0.1, 0.25))
    summary = run_study(study, tmp_path / "c.csv", scheduler="local", workers=2, progress=False)
    assert summary["ok"] == 4 and summary["cache_was_warm"] is False
    # the first worker compiled; the second only loaded what the first had cached
    assert summary["compile_s"] > 5 * summary["load_s"]
    assert any((tmp_path / "numba-cache").rglob("*.nbc"))


def test_warm_up_rounds_never_put_two_workers_of_one_host_in_a_round_before_its_cache_is_warm():
    """First worker alone; then one worker of each other host; then the rest."""
    from prism.study.runner import warm_up_rounds
    workers = ["tcp://10.0.0.2:4001", "tcp://10.0.0.1:4002", "tcp://10.0.0.1:4001", "tcp://10.0.0.3:4001",
               "tcp://10.0.0.2:4002"]
    assert warm_up_rounds(workers) == [["tcp://10.0.0.1:4001"], ["tcp://10.0.0.2:4001", "tcp://10.0.0.3:4001"],
                                       ["tcp://10.0.0.1:4002", "tcp://10.0.0.2:4002"]]
    assert warm_up_rounds(["tcp://127.0.0.1:1", "tcp://127.0.0.1:2"]) == [["tcp://127.0.0.1:1"], ["tcp://127.0.0.1:2"]]
    assert warm_up_rounds(["tcp://127.0.0.1:1"]) == [["tcp://127.0.0.1:1"]]
