"""One truthful progress display per run or scene: percent of the simulated time, steps/s, ETA and
energy balance; a line every LOG_EVERY seconds in a log, one line updated in place on a terminal,
and only the final line at 100 %."""
from __future__ import annotations

import io

from prism.progress import LOG_EVERY, Progress
from prism.scenes.collision import main as collision_main
from prism.scenes.torque import build_torque_scene
from prism.simulation import Simulation


class _Clock:
    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step
        return self.t


def _torque_sim():
    model, state, _ = build_torque_scene()
    return Simulation(model, state, dt=1e-6)


def test_a_log_gets_a_line_every_log_interval_and_one_final_line_at_100_percent():
    sim = _torque_sim()
    out = io.StringIO()
    clock = _Clock(1.0)                       # every clock read advances 1 s
    p = Progress(t_end=sim.state.time + 200e-6, stream=out, clock=clock)
    for _ in range(40):
        sim.run(n_steps=5, progress=p)        # 40 pieces, each read of the clock 1 s later
    p.close(sim)
    p.close(sim)                              # closing twice writes nothing more
    lines = out.getvalue().splitlines()
    assert 1 <= len(lines) - 1 <= clock.t / LOG_EVERY + 1
    assert [x for x in lines if "100.0 %" in x] == [lines[-1]]
    assert "done in" in lines[-1] and "energy balance" in lines[-1] and "steps/s" in lines[-1]
    percents = [float(x.split("%")[0].split()[-1]) for x in lines[:-1]]
    assert percents == sorted(percents) and max(percents) < 100.0


def test_a_terminal_gets_one_line_updated_in_place():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    sim = _torque_sim()
    out = Tty()
    p = Progress(t_end=sim.state.time + 100e-6, stream=out, clock=_Clock(0.3))
    for _ in range(20):
        sim.run(n_steps=5, progress=p)
    p.close(sim)
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") == p.lines > 2


def test_run_with_progress_true_closes_its_own_display(capsys):
    sim = _torque_sim()
    sim.run(n_steps=50, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "100.0 %" in err[0]


def test_the_collision_scene_prints_one_final_progress_line_in_a_log(capsys):
    """Many short runs (one per ~20 µs of contact sampling): one display for the scene, not one per
    run; under LOG_EVERY seconds of wall time that is the final line only."""
    assert collision_main(["--max-time", "0.003"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if " % " in x]
    assert len(err) == 1 and "100.0 %" in err[0] and err[0].lstrip().startswith("collision")
