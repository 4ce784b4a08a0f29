"""Demonstration sets: the loader's error reports and the human-like generator."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.learning.generator import generate_trials, minimum_jerk_via
from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, load_demo_set, write_demo_set
from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance


def write(folder, manifest, files):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "manifest.yaml").write_text(manifest)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


def good_csv(n=50, irregular=False):
    t = np.linspace(0, 1, n)
    if irregular:
        t = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(0, 1, n - 2), 1.0])
    return "t,x,y,z\n" + "".join(f"{ti},{0.1 * ti},{ti},0.5\n" for ti in t)


BASE = "trials:\n  - {file: a.csv, kind: baseline}\n"
OBST = "trials:\n  - file: a.csv\n    kind: obstacle\n    obstacles: [{shape: %s, center: [0, 0, 0], radius: 0.1}]\n"


@pytest.mark.parametrize("manifest, csv, message", [
    (BASE, None, "a.csv: file not found"),
    (BASE, "t,x,y,z\n0,0,0,0\n0.1,0,0,0\n0.05,0,0,0\n", "a.csv:4: time 0.05 does not increase"),
    (BASE, good_csv(30).replace("\n0.", "\n0.", 1) + "2.0,nan,0,0\n", "a.csv:32: NaN or inf"),
    (BASE, "t,x,y,z\n0,0,0,0\n1,0,0,0\n", "2 samples, at least 20"),
    (BASE, "time,x,y\n0,0,0\n", "a.csv:1: header must be 't,x,y,z'"),
    (BASE, "t,x,y,z\n0,0,0\n", "a.csv:2: expected 4 values"),
    (OBST % "torus", good_csv(), "unknown obstacle shape 'torus'"),
    (OBST % "sphere", good_csv(), None),
    ("trials:\n  - {file: a.csv, kind: teleop}\n", good_csv(), "kind must be baseline or obstacle"),
    ("trials:\n  - {file: a.csv, kind: obstacle}\n", good_csv(), "needs obstacles"),
    ("trials: [", good_csv(), "not valid YAML"),
])
def test_loader_explains_every_problem(tmp_path, manifest, csv, message):
    folder = write(tmp_path / "set", manifest, {} if csv is None else {"a.csv": csv})
    if message is None:
        demo_set = load_demo_set(folder)
        assert demo_set.trials[0].obstacles[0].radius == 0.1
        return
    with pytest.raises(DemonstrationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_demo_set(folder)


def test_missing_manifest_and_irregular_rates(tmp_path):
    with pytest.raises(DemonstrationError, match="manifest not found"):
        load_demo_set(tmp_path)
    folder = write(tmp_path / "ok", BASE, {"a.csv": good_csv(80, irregular=True)})
    trial = load_demo_set(folder).trials[0]
    assert len(trial.t) == 80 and trial.duration == pytest.approx(1.0)


def test_via_point_path_is_minimum_jerk_and_smooth():
    t = np.linspace(0, 1, 2001)
    start, via, goal = np.zeros(3), np.array([0.5, 0.2, 0.1]), np.array([1.0, 0.0, 0.0])
    y = minimum_jerk_via(t, start, via, goal, 0.4, 1.0)
    assert np.allclose(y[0], start) and np.allclose(y[-1], goal) and np.allclose(y[800], via)
    v = np.gradient(y, t, axis=0)
    a = np.gradient(v, t, axis=0)
    assert np.abs(v[0]).max() < 1e-2 and np.abs(v[-1]).max() < 1e-2
    jumps = np.abs(np.diff(a, axis=0))
    # no kink at the via point (t = 0.4, sample 800): the change there is like its neighbours'
    assert jumps[795:805].max() < 1.2 * max(jumps[770:790].max(), jumps[810:830].max())


def test_generator_is_deterministic_human_like_and_collision_free(tmp_path):
    a = generate_trials(seed=3, n_subjects=2, shapes=("sphere", "cylinder"), repetitions=1)
    b = generate_trials(seed=3, n_subjects=2, shapes=("sphere", "cylinder"), repetitions=1)
    assert len(a) == len(b) == 2 * 4 * (1 + 2 * 3)
    assert all(np.array_equal(x.y, y.y) and np.array_equal(x.t, y.t) for x, y in zip(a, b))
    obstacle_trials = [tr for tr in a if tr.kind == "obstacle"]
    for tr in obstacle_trials:
        assert min_signed_distance(tr.obstacles, tr.y).min() > 0.01
        rate = (len(tr.t) - 1) / tr.duration
        assert 95 <= rate <= 305
    modes = {(tr.obstacles[0].kind, tr.mode) for tr in obstacle_trials}
    assert modes == {("sphere", "over"), ("cylinder", "around")}
    over = [tr for tr in obstacle_trials if tr.mode == "over"]
    assert all(tr.y[:, 2].max() > tr.obstacles[0].center[2] + tr.obstacles[0].radius for tr in over)
    folder = write_demo_set(tmp_path / "gen", a)
    again = load_demo_set(folder)
    assert len(again.trials) == len(a) and len(again.baseline()) == 8
    assert np.allclose(again.trials[-1].y, a[-1].y, atol=1e-6)
