"""generate-demos -> learn -> evaluate -> rollout, as a user runs them."""
import subprocess
import sys

import numpy as np


def dmp_oa(*args):
    result = subprocess.run([sys.executable, "-m", "dmp_obstacle_avoidance.cli", *map(str, args)],
                            capture_output=True, text=True, timeout=600)
    return result


def test_learning_workflow(tmp_path):
    demos, model, report = tmp_path / "demos", tmp_path / "model.npz", tmp_path / "report"
    r = dmp_oa("generate-demos", "--out", demos, "--subjects", 1, "--shapes", "sphere", "--seed", 4)
    assert r.returncode == 0, r.stderr
    assert "with obstacles: sphere" in r.stdout and (demos / "manifest.yaml").is_file()
    r = dmp_oa("learn", demos, "--out", model)
    assert r.returncode == 0, r.stderr
    assert "corrective iteration 2/2" in r.stdout and "Holding out" in r.stdout
    r = dmp_oa("evaluate", model, demos, "--out", report)
    assert r.returncode == 0, r.stderr
    text = (report / "report.md").read_text()
    assert "| ard | z |" in text and "Held-out trials" in text and "0 diverge" in text
    for png in ("fit_vs_target.png", "unrolled_vs_demos.png", "durations.png"):
        assert (report / png).stat().st_size > 5000
    scene = tmp_path / "scene.yaml"
    scene.write_text("start: [0.45, -0.35, 0.40]\ngoal: [0.55, 0.35, 0.50]\nduration: 1.3\nobstacles:\n"
                     "  - {shape: sphere, center: [0.5, 0.0, 0.42], radius: 0.06, appear: 0.3}\n")
    r = dmp_oa("rollout", model, "--scene", scene, "--out", tmp_path / "traj.csv")
    assert r.returncode == 0, r.stderr
    data = np.loadtxt(tmp_path / "traj.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data)) and np.linalg.norm(data[-1, 1:] - [0.55, 0.35, 0.50]) < 0.01


def test_errors_are_reported_without_traceback(tmp_path):
    r = dmp_oa("learn", tmp_path / "nothing", "--out", tmp_path / "m.npz")
    assert r.returncode == 2 and "manifest not found" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    scene = tmp_path / "s.yaml"
    scene.write_text("start: [0, 0, 0]\ngoal: [1, 1, 1]\n")
    r = dmp_oa("rollout", bad, "--scene", scene, "--out", tmp_path / "t.csv")
    assert r.returncode == 2 and "not a readable" in r.stderr
    r = dmp_oa("generate-demos", "--out", tmp_path / "d", "--shapes", "torus")
    assert r.returncode == 2 and "invalid choice" in r.stderr
