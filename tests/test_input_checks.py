"""Arguments of Simulation.run, TrajectoryWriter, SceneBuilder and the scene command lines: each bad
value is refused up front with one clear message naming it; the frame cadence is one, recorded
truthfully, and the end of a run is saved."""
import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prism.geometry import build_particle, cube_points
from prism.io import TrajectoryWriter, read_trajectory
from prism.model import Material
from prism.builder import SceneBuilder
from prism.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
DT = 1e-3


def falling_node():
    """One free node under gravity (no stiffness: dt given explicitly)."""
    sb = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    m = sb.add_material(Material("ball", young=1e9))
    sb.add_node((0.0, 0.0, 1.0), 0.1, m)
    return sb.build()


def cube():
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e12, density=1000.0))
    sb.add_particle(build_particle(cube_points(1.0), 1000.0, 0.08), m)
    return sb.build()


@contextlib.contextmanager
def time_limit(seconds):
    """Fail instead of hanging (SIGALRM)."""
    def expire(*_):
        raise TimeoutError(f"still running after {seconds} s")
    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def saved_steps(path):
    with h5py.File(path, "r") as f:
        return f["frames/step"][:int(f.attrs["n_frames"])].tolist()


# ----------------------------------------------------------------------------- Simulation.run
@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs SIGALRM")
def test_run_refuses_a_negative_frame_every_instead_of_hanging(tmp_path):
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    with TrajectoryWriter(tmp_path / "r.h5", model, dt=DT, frame_every=5, xdmf=False) as w:
        with time_limit(20), pytest.raises(ValueError, match="frame_every"):
            sim.run(n_steps=10, writer=w, frame_every=-1)
    assert sim.state.step == 0


def test_run_refuses_frame_every_zero(tmp_path):
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    with TrajectoryWriter(tmp_path / "r.h5", model, dt=DT, frame_every=5, xdmf=False) as w:
        with pytest.raises(ValueError, match="frame_every"):
            sim.run(n_steps=10, writer=w, frame_every=0)
    assert sim.state.step == 0


def test_one_frame_cadence_the_writers(tmp_path):
    """The file's frame_every is the cadence of its frames: a different one is refused, none given
    means the writer's."""
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    path = tmp_path / "r.h5"
    with TrajectoryWriter(path, model, dt=DT, frame_every=5, xdmf=False) as w:
        with pytest.raises(ValueError, match="frame_every = 7 differs from the writer's frame_every = 5"):
            sim.run(n_steps=20, writer=w, frame_every=7)
        sim.run(n_steps=20, writer=w)
    with h5py.File(path, "r") as f:
        every = int(f.attrs["frame_every"])
    steps = saved_steps(path)
    assert steps == [0, 5, 10, 15, 20]
    assert all(k % every == 0 for k in steps)


@pytest.mark.parametrize("kwargs, name", [
    ({"n_steps": 1.5}, "n_steps"), ({"n_steps": -1}, "n_steps"), ({"n_steps": True}, "n_steps"),
    ({"n_steps": "10"}, "n_steps"), ({"duration": float("nan")}, "duration"),
    ({"duration": -1e-3}, "duration"), ({"duration": float("inf")}, "duration"),
    ({"n_steps": 10, "chunk": 0}, "chunk"), ({"n_steps": 10, "chunk": 2.5}, "chunk"),
    ({"n_steps": 10, "callback": 3}, "callback"),
    ({"n_steps": 10, "callback": print, "callback_every": 0}, "callback_every"),
    ({"n_steps": 10, "callback": print, "callback_every": 2.5}, "callback_every"),
    ({"n_steps": 10, "callback": print, "callback_every": True}, "callback_every"),
    ({"n_steps": 10, "callback": print, "callback_every": "5"}, "callback_every"),
    ({"n_steps": 10, "callback_every": 5}, "callback_every needs a callback")])
def test_run_refuses_bad_arguments_before_any_step(kwargs, name):
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    with time_limit(20), pytest.raises(ValueError, match=name):      # chunk=0 would loop for ever
        sim.run(**kwargs)
    assert sim.state.step == 0


def test_run_accepts_a_whole_float_step_count():
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    assert sim.run(n_steps=3.0) == 3 and sim.state.step == 3


def test_a_callback_that_stops_the_run_ends_it_with_its_final_frame(tmp_path):
    """A callback returning True (with callback_every or without) stops the run after that step;
    the trajectory ends with that step's frame as at a run's normal end."""
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    path = tmp_path / "stop.h5"
    with TrajectoryWriter(path, model, dt=DT, frame_every=5, xdmf=False) as w:
        assert sim.run(n_steps=100, writer=w, callback=lambda s: s.state.step >= 21, callback_every=7) == 21
        assert sim.run(n_steps=100, writer=w, chunk=4, callback=lambda s: s.state.step >= 30) == 9
    assert saved_steps(path) == [0, 5, 10, 15, 20, 21, 25, 30]
    assert sim.state.step == 30


def test_a_callback_every_n_steps_counts_the_steps_of_its_run():
    """callback_every counts from the run's start (not from step 0), and a value that is not True
    does not stop the run."""
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    sim.run(n_steps=3)
    seen = []
    assert sim.run(n_steps=12, callback=lambda s: seen.append(s.state.step) or 1, callback_every=4) == 12
    assert seen == [7, 11, 15]


def test_the_last_partial_frame_interval_is_written(tmp_path):
    """A run whose end is not on the frame cadence saves its end state too."""
    model, state = falling_node()
    sim = Simulation(model, state, dt=DT)
    path = tmp_path / "r.h5"
    with TrajectoryWriter(path, model, dt=DT, frame_every=5, xdmf=False) as w:
        sim.run(n_steps=12, writer=w)
        assert saved_steps(path) == [0, 5, 10, 12]
        sim.run(n_steps=6, writer=w)              # the cadence goes on from the absolute step
        assert saved_steps(path) == [0, 5, 10, 12, 15, 18]
        for _ in range(3):                        # many short calls: the end saved once, at the end
            sim.run(n_steps=1, writer=w, final_frame=False)
        sim.run(n_steps=0, writer=w)
    assert saved_steps(path) == [0, 5, 10, 12, 15, 18, 20, 21]
    traj = read_trajectory(path)
    np.testing.assert_array_equal(traj.frames["pos"][-1], sim.state.pos)
    # free fall z(t) = z0 - g t^2 / 2 holds at the saved end frame (leapfrog: exact for constant g)
    t = traj.frames["time"][-1]
    assert t == pytest.approx(21 * DT, rel=1e-12)
    assert traj.frames["pos"][-1, 0, 2] == pytest.approx(1.0 - 0.5 * 9.81 * t * t, rel=1e-12)


# ----------------------------------------------------------------------------- SceneBuilder and co.
@pytest.mark.parametrize("kwargs, name", [
    ({"velocity": (np.inf, 0.0, 0.0)}, "velocity"), ({"velocity": (0.0, 1.0)}, "velocity"),
    ({"angular_velocity": (0.0, np.nan, 0.0)}, "angular_velocity"),
    ({"inertia": (1.0, -1.0, 1.0)}, "inertia"), ({"inertia": (1.0, np.nan, 1.0)}, "inertia"),
    ({"name": 3}, "name")])
def test_add_node_refuses_non_finite_or_malformed_values(kwargs, name):
    sb = SceneBuilder()
    m = sb.add_material(Material("ball", young=1e9))
    with pytest.raises(ValueError, match=name):
        sb.add_node((0.0, 0.0, 0.0), 0.1, m, **kwargs)
    assert not sb._nodes


@pytest.mark.parametrize("kwargs, name", [
    ({"velocity": (np.inf, 0.0, 0.0)}, "velocity"), ({"angular_velocity": (1.0, 2.0)}, "angular_velocity")])
def test_add_particle_refuses_non_finite_motion_or_placement(kwargs, name):
    sb = SceneBuilder()
    m = sb.add_material(Material("rock", young=1e12, density=1000.0))
    part = build_particle(cube_points(1.0), 1000.0, 0.08)
    for rigid in (False, True):
        with pytest.raises(ValueError, match=name):
            sb.add_particle(part, m, rigid=rigid, **kwargs)
    assert not sb._nodes


def test_scene_builder_refuses_bad_boxes_materials_and_loads():
    sb = SceneBuilder()
    with pytest.raises(ValueError, match="Material"):
        sb.add_material("rock")
    m = sb.add_material(Material("rock", young=1e12, density=1000.0))
    with pytest.raises(ValueError, match="size"):
        sb.add_fixed_box((0, 0, 0), (1.0, -1.0, 1.0), m, 0.05)
    with pytest.raises(ValueError, match="material index"):
        sb.add_fixed_box((0, 0, 0), (1.0, 1.0, 1.0), 0.0, 0.05)
    n = sb.add_node((0.0, 0.0, 0.0), 0.1, m)
    with pytest.raises(ValueError, match="t_start"):
        sb.add_load(n, (1.0, 0.0, 0.0), np.nan, 1.0)


def test_a_node_radius_too_large_for_the_rock_is_blamed_on_the_radius():
    """A 0.2 m cube with 2 m nodes: the radius is at fault, not the 1 % vertex mass fraction."""
    with pytest.raises(ValueError) as e:
        build_particle(cube_points(0.2), 1000.0, 2.0)
    msg = str(e.value)
    assert msg.startswith("radius=2 m is too large for this rock"), msg
    # the fraction is still blamed when it is the cause (any radius would fail at 0.9)
    with pytest.raises(ValueError, match="^vertex_mass_fraction=0.9 leaves"):
        build_particle(cube_points(0.2), 1000.0, 0.01, vertex_mass_fraction=0.9)


@pytest.mark.parametrize("safety", [-1.0, 0.0, np.nan, 2.0, "half"])
def test_a_bad_safety_is_named(safety):
    model, state = cube()
    with pytest.raises(ValueError) as e:
        Simulation(model, state, dt="auto", safety=safety)
    assert "safety" in str(e.value) and "requested dt" not in str(e.value), str(e.value)


def test_safety_above_one_with_force_dt_is_the_users_choice():
    model, state = cube()
    sim = Simulation(model, state, dt="auto", safety=1.5, force_dt=True)
    assert sim.dt == 1.5 * sim.critical.dt_crit


@pytest.mark.parametrize("kwargs, name", [
    ({"dt": "1e-3"}, "dt"), ({"scene": 3}, "scene")])
def test_trajectory_writer_refuses_bad_arguments(tmp_path, kwargs, name):
    model, _ = falling_node()
    kw = {"dt": DT, "frame_every": 5, **kwargs}
    with pytest.raises((ValueError, TypeError), match=name):
        TrajectoryWriter(tmp_path / "r.h5", model, **kw)
    assert not (tmp_path / "r.h5").exists()


def test_trajectory_writer_names_a_bad_output_path(tmp_path):
    model, _ = falling_node()
    missing = tmp_path / "no such dir" / "r.h5"
    with pytest.raises(FileNotFoundError, match="the directory .*no such dir.* does not exist"):
        TrajectoryWriter(missing, model, dt=DT)
    a_file = tmp_path / "plain"
    a_file.write_text("x")
    with pytest.raises(NotADirectoryError, match="is not a directory"):
        TrajectoryWriter(a_file / "r.h5", model, dt=DT)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        TrajectoryWriter(tmp_path, model, dt=DT)


# ----------------------------------------------------------------------------- command lines
class Ran(BaseException):
    """Raised by a stubbed scene runner: the arguments passed every check."""


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def cli_exit(main, argv):
    """main(argv)'s exit status (SystemExit of argparse, or its return value)."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.fixture
def stubbed_scenes(monkeypatch):
    """The scene runners replaced by a stub that raises Ran (nothing is built or run)."""
    from prism.scenes import collision, gabion, torque

    def ran(*a, **k):
        raise Ran()
    monkeypatch.setattr(collision, "run_collision", ran)
    monkeypatch.setattr(torque, "run_torque", ran)
    for name in ("run_fill", "load_fill", "run_gabion", "check_impact_dt"):
        monkeypatch.setattr(gabion, name, ran, raising=False)
    return {"collision": collision.main, "torque": torque.main, "gabion": gabion.main}


@pytest.mark.parametrize("scene", ["collision", "torque", "gabion"])
@pytest.mark.parametrize("argv, says", [
    (["--dt", "-1e-6"], "dt must be positive"), (["--dt", "-1"], "dt must be positive"),
    (["--dt", "nan"], "dt must be positive"), (["--dt=-inf"], "dt must be positive"),
    (["--frame-every", "0"], "--frame-every"), (["--frame-every", "-3"], "--frame-every"),
    (["--frame-every", "2.5"], "--frame-every"),
    (["--output", "{tmp}/missing/run.h5"], "missing/run.h5 does not exist"),
    (["--output", "{tmp}/plain/run.h5"], "is not a directory"), (["--output", "{tmp}"], "is a directory")])
def test_scene_arguments_refused_up_front_in_one_line(stubbed_scenes, tmp_path, capsys, scene, argv, says):
    (tmp_path / "plain").write_text("x")
    argv = [a.format(tmp=tmp_path) for a in argv] + ["--quiet"]
    assert cli_exit(stubbed_scenes[scene], argv) == 2
    line = one_error_line(capsys.readouterr().err)
    assert says in line, line


@pytest.mark.parametrize("scene, argv, says", [
    ("collision", ["--young", "-1"], "--young"), ("collision", ["--gap", "-1e-3"], "--gap"),
    ("collision", ["--max-time", "inf"], "--max-time"), ("collision", ["--vertex-mass-fraction", "1"], "fraction"),
    ("torque", ["--duration", "0"], "--duration"), ("torque", ["--load-time", "-1e-4"], "--load-time"),
    ("gabion", ["--seed", "-1"], "--seed"), ("gabion", ["--impact-time", "0"], "--impact-time"),
    ("gabion", ["--fill", "{tmp}/none.h5"], "no file"), ("gabion", ["--plot", "{tmp}/missing/p.png"], "--plot")])
def test_scene_specific_arguments_refused_in_one_line(stubbed_scenes, tmp_path, capsys, scene, argv, says):
    argv = [a.format(tmp=tmp_path) for a in argv] + ["--quiet"]
    assert cli_exit(stubbed_scenes[scene], argv) == 2
    assert says in one_error_line(capsys.readouterr().err)


def test_collision_with_a_forced_huge_dt_reports_in_one_line_or_runs(capsys):
    """``--dt 1.0 --force-dt``: the cubes never touch, and the report says so."""
    from prism.scenes.collision import main
    code = main(["--dt", "1.0", "--force-dt", "--quiet"])
    out = capsys.readouterr()
    if code == 0:
        assert "no contact" in out.out
    else:
        assert code == 2
        one_error_line(out.err)


def test_torque_shorter_than_one_step_is_named(capsys):
    """``torque --dt 1.0 --force-dt``: 0.01 s is no whole step, and the message says that."""
    from prism.scenes.torque import main
    assert main(["--dt", "1.0", "--force-dt", "--quiet"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "duration = 0.01 s is less than one time step (dt = 1 s)" in line, line


def test_gabion_checks_output_frame_every_and_dt_before_the_fill(monkeypatch, tmp_path, capsys):
    from prism.scenes import gabion

    def no_fill(*a, **k):
        raise AssertionError("the fill started")
    monkeypatch.setattr(gabion, "run_fill", no_fill)
    for argv, says in ((["--output", str(tmp_path / "missing" / "g.h5")], "does not exist"),
                       (["--frame-every", "0"], "--frame-every"),
                       (["--dt", "1e-3"], "checked before the fill: requested dt = 0.001 s exceeds")):
        assert cli_exit(gabion.main, ["--quick", "--quiet", *argv]) == 2
        assert says in one_error_line(capsys.readouterr().err)


def test_a_full_disk_during_a_scene_run_is_one_line(tmpfs, capsys):
    from prism.scenes.collision import main
    out = tmpfs / "col.h5"
    assert main(["--output", str(out), "--frame-every", "1", "--max-time", "0.003", "--quiet"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert str(out) in line and "No space left on device" in line, line
    assert not list(tmpfs.glob("*.tmp"))


# ----------------------------------------------------------------------------- fuzzing the CLIs
_VALUES = st.sampled_from(["1", "0", "-1", "-1e-6", "1e-6", "2.5", "nan", "-inf", "inf", "auto", "x", "",
                           "1e400", "3", "100", "{tmp}/ok.h5", "{tmp}/missing/a.h5", "{tmp}"])
_OPTIONS = {
    "collision": ["--dt", "--output", "--frame-every", "--speed", "--offset", "--gap", "--young", "--radius",
                  "--vertex-mass-fraction", "--max-time"],
    "torque": ["--dt", "--output", "--frame-every", "--duration", "--mass", "--side", "--young", "--radius",
               "--force", "--load-time", "--vertex-mass-fraction"],
    "gabion": ["--dt", "--output", "--frame-every", "--mesh", "--seed", "--fill", "--save-fill", "--settled",
               "--save-settled", "--fill-settle-time", "--impact-time", "--speed", "--plot"],
}
_FLAGS = {"collision": ["--force-dt", "--json", "--rigid", "--bogus"],
          "torque": ["--force-dt", "--json", "--follow", "--mass-scaled-bonds", "--rigid", "--bogus"],
          "gabion": ["--force-dt", "--json", "--quick", "--deformable-boulder", "--elastic-wire", "--bogus"]}


@st.composite
def scene_argv(draw):
    scene = draw(st.sampled_from(sorted(_OPTIONS)))
    argv = []
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.booleans()):
            opt, value = draw(st.sampled_from(_OPTIONS[scene])), draw(_VALUES)
            argv += [f"{opt}={value}"] if draw(st.booleans()) else [opt, value]
        else:
            argv.append(draw(st.sampled_from(_FLAGS[scene])))
    if draw(st.integers(0, 9)) == 0:
        argv.append(draw(st.sampled_from(_OPTIONS[scene])))          # an option missing its value
    return scene, argv


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=scene_argv())
def test_fuzzed_scene_arguments_run_or_exit_with_one_line(stubbed_scenes, tmp_path, capsys, case):
    """Every combination either passes every check (and the scene would run) or exits non-zero with
    one line on stderr, never a traceback."""
    scene, argv = case
    argv = [a.format(tmp=tmp_path) for a in argv] + ["--quiet"]
    capsys.readouterr()
    try:
        code = cli_exit(stubbed_scenes[scene], argv)
    except Ran:
        return
    assert code not in (0, None), argv
    one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("argv, code", [
    (["prism.scenes.collision", "--dt", "-1e-6"], 2),
    (["prism.scenes.torque", "--frame-every", "0"], 2),
    (["prism.scenes.gabion", "--quick", "--output", "/nonexistent-dir/g.h5"], 2),
    (["prism.scenes.torque", "--duration", "2e-4", "--dt", "1e-6", "--json", "--quiet"], 0)])
def test_scene_command_lines_for_real(argv, code):
    p = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, cwd=REPO, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(REPO)})
    assert p.returncode == code, p.stderr
    if code:
        one_error_line(p.stderr)
    else:
        assert "Traceback" not in p.stderr
