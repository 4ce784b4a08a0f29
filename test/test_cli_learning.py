"""generate-demos -> learn -> evaluate -> rollout, as a user runs them."""
import subprocess
import sys

import numpy as np
import pytest


def dmp_oa(*args):
    result = subprocess.run([sys.executable, "-m", "dmp_obstacle_avoidance.tools.cli", *map(str, args)],
                            capture_output=True, text=True, timeout=600)
    return result


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """A small sphere set, as ``generate-demos`` writes it: 12 scenes of one subject."""
    demos = tmp_path_factory.mktemp("set") / "demos"
    r = dmp_oa("generate-demos", "--out", demos, "--subjects", 1, "--shapes", "sphere", "--seed", 4, "--scenes", 12)
    assert r.returncode == 0, r.stderr
    assert "24 trials (12 baseline, 12 with obstacles: sphere; workspace layout)" in r.stdout
    assert (demos / "manifest.yaml").is_file()
    return demos


def test_learning_workflow(tmp_path, demos):
    model, report = tmp_path / "model.npz", tmp_path / "report"
    r = dmp_oa("learn", demos, "--out", model)
    assert r.returncode == 0, r.stderr
    assert "corrective iteration 3/3" in r.stdout and "shared" in r.stdout and "Holding out 2 obstacle trials" in r.stdout
    # the model is written only after its held-out trials went through the controller without a collision
    assert "Held-out trials through the controller (barrier on, the executed path): 0 of 2 collide" in r.stdout
    assert model.is_file() and not list(tmp_path.glob("*.candidate.npz"))
    r = dmp_oa("evaluate", model, demos, "--out", report)
    assert r.returncode == 0, r.stderr
    text = (report / "report.md").read_text()
    assert "0 diverge" in text
    # the controller section: learnt and hand-tuned, barrier off and on, recomputed here for one row
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in text.splitlines()
            if line.startswith("| learnt |") or line.startswith("| hand-tuned eq. 5.1b |")}
    assert set(rows) == {(c, b) for c in ("learnt", "hand-tuned eq. 5.1b") for b in ("off", "on")}
    table = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("| ")]
    fits = {(row[0], row[1]): row for row in table if row[0] in ("ridge", "ard", "bounded")}
    assert set(fits) == {(m, a) for m in ("ridge", "ard", "bounded") for a in "xyz"}
    assert all(int(fits["ridge", a][6]) == 615 for a in "xyz")        # ridge keeps every regressor
    assert all(0 < int(fits["ard", a][6]) <= 200 for a in "xyz")      # ARD prunes (thesis Table 7.1)
    assert all(float(fits[m, a][5]) > 0 for m in ("ridge", "ard", "bounded") for a in "xyz")  # held-out MSE
    held = [row for row in table if row[0].endswith(".csv")]
    assert held
    # the report's numbers are the unrolled trials': recompute the first held-out one here
    from dmp_obstacle_avoidance.coupling.model_files import load_model_file
    from dmp_obstacle_avoidance.learning.coupling_fit import coupling_targets, evaluate_trial
    from dmp_obstacle_avoidance.learning.demonstrations import load_demo_set
    dmp, learnt = load_model_file(model)
    trial = next(t for t in load_demo_set(demos).trials if t.file == held[0][0])
    result = evaluate_trial(dmp, learnt, trial)
    assert [float(v) for v in held[0][2:5]] == pytest.approx(np.round(result.nmse, 3), abs=1.5e-3)
    assert float(held[0][5]) == pytest.approx(1000 * result.min_clearance, abs=0.06)
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
    from dmp_obstacle_avoidance.learning.held_out import summarise, unroll_trials
    _, held_trials = load_demo_set(demos).split(5)
    choice = build_coupling(CouplingParameters(model_file=str(model)))
    figures = summarise(unroll_trials(held_trials.trials, choice.coupling, choice.dmp, ControllerConfig()))
    cells = [c.strip() for c in rows["learnt", "on"].strip("|").split("|")]
    assert [float(v) for v in cells[2].split(" / ")] == pytest.approx(figures["nmse_median"], abs=1.5e-3)
    assert cells[4] == f"{figures['collisions']} of 2" == "0 of 2"
    import matplotlib.image
    assert matplotlib.image.imread(report / "fit_vs_target.png").shape[:2] == (320, 1200)
    assert matplotlib.image.imread(report / "durations.png").shape[:2] == (500, 600)
    # fig. 7.5's target curve is that trial's C_t target
    target = np.load(report / "fit_vs_target_data.npz", allow_pickle=False)["0:target"]
    assert np.allclose(target[:, 1], coupling_targets(dmp, trial).target[:, 0])
    scene = tmp_path / "scene.yaml"
    scene.write_text("start: [0.45, -0.35, 0.40]\ngoal: [0.55, 0.35, 0.50]\nduration: 1.3\nobstacles:\n"
                     "  - {shape: sphere, center: [0.5, 0.0, 0.42], radius: 0.06, appear: 0.3}\n")
    r = dmp_oa("rollout", model, "--scene", scene, "--out", tmp_path / "traj")
    assert r.returncode == 0, r.stderr
    data = np.loadtxt(next((tmp_path / "traj").glob("*.csv")), delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data)) and np.linalg.norm(data[-1, 1:] - [0.55, 0.35, 0.50]) < 0.01


def test_errors_are_reported_without_traceback(tmp_path):
    r = dmp_oa("learn", tmp_path / "nothing", "--out", tmp_path / "m.npz")
    assert r.returncode == 2 and "manifest not found" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    scene = tmp_path / "s.yaml"
    scene.write_text("start: [0, 0, 0]\ngoal: [1, 1, 1]\n")
    r = dmp_oa("rollout", bad, "--scene", scene, "--out", tmp_path / "t")
    assert r.returncode == 2 and "not a readable" in r.stderr and "Traceback" not in r.stderr
    r = dmp_oa("rollout", "--scene", scene, "--out", tmp_path / "t.csv")
    assert r.returncode == 2 and "--out is a directory" in r.stderr
    r = dmp_oa("generate-demos", "--out", tmp_path / "d", "--shapes", "torus")
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_learn_refuses_a_model_whose_held_out_trials_collide_through_the_controller(tmp_path, capsys):
    """The check runs the controller as configured: with an acceleration limit of 0.1 m/s^2 (the
    emergency's too) the barrier cannot brake in time, a held-out trial collides, and nothing is
    written."""
    from dmp_obstacle_avoidance.tools.cli import main as cli_main
    demos, model = tmp_path / "demos", tmp_path / "model.npz"
    assert dmp_oa("generate-demos", "--out", demos, "--subjects", 1, "--shapes", "sphere", "--seed", 4,
                  "--scenes", 20).returncode == 0
    slow = tmp_path / "slow.yaml"
    slow.write_text("dmp_controller:\n  ros__parameters:\n    max_acceleration: 0.1\n"
                    "    barrier_emergency_acceleration: 0.1\n")
    r = dmp_oa("learn", demos, "--out", model, "--params", slow, "--corrective", 0, "--structure", "per_axis")
    assert r.returncode == 1 and "held-out trials collide" in r.stderr and "collides: s01_" in r.stderr
    assert not model.exists() and not list(tmp_path.glob("*.npz"))
    r = dmp_oa("learn", demos, "--out", model, "--params", slow, "--corrective", 0, "--structure", "per_axis",
               "--allow-collisions")
    assert r.returncode == 0 and model.is_file() and "collides: s01_" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("dmp_controller:\n  ros__parameters:\n    max_acceleration: -1.0\n")
    assert cli_main(["learn", str(demos), "--out", str(tmp_path / "other.npz"), "--params", str(bad)]) == 2
    assert "max_acceleration" in capsys.readouterr().err


def test_learning_the_neural_term_and_evaluating_it(tmp_path, demos):
    """``learn --model neural`` writes a neural model file after the held-out check, which
    prints the learnt term alone beside the executed path; ``evaluate`` reports on it; the
    linear model's options are refused with the neural one and the other way round."""
    model, report = tmp_path / "neural.npz", tmp_path / "report"
    r = dmp_oa("learn", demos, "--out", model, "--model", "neural", "--hidden", 16, 16, "--corrective", 1)
    assert r.returncode == 0, r.stderr
    assert "Learning (neural, hidden layers [16, 16], 1 corrective iterations through the dmp)" in r.stdout
    assert "corrective iteration 1/1" in r.stdout
    assert "Held-out trials, the learnt term alone (barrier off):" in r.stdout
    assert "Held-out trials through the controller (barrier on, the executed path): 0 of 2 collide" in r.stdout
    from dmp_obstacle_avoidance.coupling.model_files import load_model_file
    from dmp_obstacle_avoidance.coupling.neural import NeuralCouplingModel
    _, learnt = load_model_file(model)
    assert isinstance(learnt, NeuralCouplingModel) and learnt.network.hidden == [16, 16]
    r = dmp_oa("evaluate", model, demos, "--out", report)
    assert r.returncode == 0, r.stderr
    assert "Linear fits on the default's feature basis" in (report / "report.md").read_text()
    r = dmp_oa("learn", demos, "--out", model, "--model", "neural", "--basis", "b.yaml")
    assert r.returncode == 2 and "the neural model has none" in r.stderr
    r = dmp_oa("learn", demos, "--out", model, "--corrective-through", "controller")
    assert r.returncode == 2 and "neural model's" in r.stderr
