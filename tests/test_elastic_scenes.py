"""The elastic contact scenes (:mod:`prism.scenes.elastic`): nothing dissipates, so the energy
balance is the energy the contacts and the integrator make or lose. Checked against the targets of
a contact force that is the gradient of one potential: the balance small and falling as dt².
Cases that miss a target are strict xfails whose reason gives the measured figures."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from prism.geometry.rotation import quat_to_matrix
from prism.io import load_state, read_trajectory
from prism.scenes.elastic import CASES, observed_orders, reference_dt, run_case, run_elastic
from prism.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "prism.scenes.elastic", *argv], capture_output=True, text=True,
                          cwd=REPO, timeout=600, env={**os.environ, "PYTHONPATH": str(REPO)})


def test_the_command_line_gives_json_help_and_one_line_errors(tmp_path):
    p = _cli("--case", "rock-vertex-rigid", "--dt-factors", "1", "0.5", "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    runs = res["cases"]["rock-vertex-rigid"]["runs"]
    assert [r["factor"] for r in runs] == [1.0, 0.5]
    assert runs[1]["dt"] == pytest.approx(0.5 * runs[0]["dt"], rel=1e-12)
    assert "Traceback" not in p.stderr and p.stderr.strip() == ""
    assert _cli("--help").returncode == 0
    for argv in (["--dt-factors", "0"], ["--dt-factors", "1.5"], ["--case", "nothing"], ["--dt", "1e-6"],
                 ["--output", str(tmp_path / "t.h5")]):          # --output: one case, one factor only
        p = _cli(*argv, "--quiet")
        assert p.returncode == 2, (argv, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_output_holds_the_trajectory_of_the_run(tmp_path):
    """``output``: the run's frames every ``frame_every`` steps and its end state, with the case and
    the dt factor among the file's parameters."""
    path = tmp_path / "rock.h5"
    res = run_elastic(["rock-edge-rigid"], [1.0], output=str(path), frame_every=50)
    r = res["cases"]["rock-edge-rigid"]["runs"][0]
    t = read_trajectory(path)
    assert t.parameters == {"case": "rock-edge-rigid", "dt_factor": 1.0}
    steps = t.frames["step"]
    assert steps[0] == 0 and steps[-1] == r["steps"] and np.all(np.diff(steps)[:-1] == 50)
    assert np.array_equal(load_state(path).pos.shape, (t.model["node_mass"].shape[0], 3))
    with pytest.raises(ValueError, match="one case and one dt factor"):
        run_elastic(["slide", "tumble"], [1.0], output=str(tmp_path / "two.h5"))


def test_the_balance_is_that_of_an_independent_energy_sum():
    """The scene's max |balance| is Simulation.energies()'s balance: kinetic + leapfrog term +
    contact elastic + gravity potential against its start value, recomputed here from the state
    (no dissipation, no external work in these scenes; the leapfrog term −dt²/8·(|F + Mg|²/M +
    T·I⁻¹·T) from the cube's master node's force and moment)."""
    build, duration, _ = CASES["tumble"]
    model, state = build()
    sim = Simulation(model, state, dt=reference_dt("tumble"))
    m = model.node_mass
    i = model.particle_centroid_node[0]
    e0 = None
    for _ in range(40):
        sim.run(n_steps=50)
        e = sim.energies()
        ug = -float((m[:, None] * sim.state.pos * np.asarray(model.gravity)).sum())
        f = sim.force[i] + m[i] * np.asarray(model.gravity)
        rot = quat_to_matrix(sim.state.quat[i])
        t_body = rot.T @ sim.torque[i]
        term = -sim.dt ** 2 / 8.0 * (f @ f / m[i] + (t_body ** 2 / model.node_inertia[i]).sum())
        assert e["leapfrog_term"] == pytest.approx(term, rel=1e-9, abs=1e-300)
        total = e["kinetic_translational"] + e["kinetic_rotational"] + term + e["contact_elastic"] + ug
        assert e["dissipated"] == 0.0 and e["work_external"] == 0.0
        e0 = total - e["balance"] if e0 is None else e0
        assert total - e0 == pytest.approx(e["balance"], abs=1e-9 * abs(total))


def test_observed_order_is_log2_of_the_fall_per_halving():
    runs = [{"factor": 1.0, "max_abs_balance": 8.0}, {"factor": 0.5, "max_abs_balance": 2.0},
            {"factor": 0.1, "max_abs_balance": 2.0}]
    assert observed_orders(runs) == pytest.approx([2.0, 0.0])


@pytest.mark.parametrize("case", ["slide", "tumble"])
def test_frictionless_rigid_cube_keeps_its_energy_to_the_integrators_error(case):
    """A frictionless rigid cube sliding over another across its edge and off its corner, and one
    tumbling on a fixed box: |balance| ≤ 1e-6 of the kinetic energy at dt_auto/10 (measured 5.4e-9
    slide, 1.3e-7 tumble), and falling as dt² from dt_auto to dt_auto/10 (at least 50× of the 100×;
    measured 185× slide, 98× tumble). The tumble needs both the spring's touch and release steps
    (docs/physics.md, "Touch and release": without them its final balance is 1.1e-4 J, made in the
    6 steps where a contact starts or ends, against 4e-6 J) and the balance's leapfrog term (without
    it the balance mid-contact is (ω·dt)²/4 of the contact's energy: 9.6e-6 of the kinetic energy)."""
    dt_auto = reference_dt(case)
    coarse = run_case(case, 1.0, sample_steps=10, dt_auto=dt_auto)
    fine = run_case(case, 0.1, sample_steps=100, dt_auto=dt_auto)
    assert coarse["max_abs_balance"] > 50 * fine["max_abs_balance"]
    assert fine["max_abs_balance_relative"] <= 1e-6


@pytest.mark.parametrize("case", ["rock-edge-rigid", "rock-vertex-rigid", "rock-edge-deformable",
                                  "rock-vertex-deformable"])
def test_50ms_rock_on_rock_gains_at_most_a_thousandth_of_its_energy(case):
    """50 m/s rock on rock, nothing dissipating, at dt_auto: the balance never rises above +0.1 % of
    the kinetic energy (measured +0.0034 % edge rigid, +0.00007 % vertex rigid, +0.0098 % edge
    deformable, +0.038 % vertex deformable: the vertex passes the folding diagonal of the dented
    face)."""
    r = run_case(case, 1.0)
    assert r["max_gain_relative"] <= 1e-3
