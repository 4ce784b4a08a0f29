"""``dmp-oa rollout``: scenes through the controller's own tick, as the node runs it."""
import subprocess
import sys

import numpy as np
import pytest

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.geometry.scenes import load_scene

SCENES = {
    "static_box": "start: [0.45, -0.3, 0.45]\ngoal: [0.55, 0.3, 0.5]\nduration: 1.5\nobstacles:\n"
                  "  - {shape: box, center: [0.5, 0.0, 0.47], size: [0.08, 0.06, 0.1], appear: 0.3}\n",
    "moving_sphere": "start: [0.5, -0.3, 0.5]\ngoal: [0.5, 0.3, 0.5]\nduration: 2.0\nobstacles:\n"
                     "  - {shape: sphere, center: [0.5, 0.1, 0.56], radius: 0.05, appear: 0.2,"
                     " velocity: [0.0, -0.05, 0.0]}\n",
}


def dmp_oa(*args):
    return subprocess.run([sys.executable, "-m", "dmp_obstacle_avoidance.tools.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def scene_files(folder):
    """``SCENES`` written to ``folder``, one YAML each."""
    for name, text in SCENES.items():
        (folder / f"{name}.yaml").write_text(text)
    return [folder / f"{name}.yaml" for name in SCENES]


def tick_by_tick(scene):
    """The node's loop written out: the default coupling and config, obstacles as the scenario sends them
    (once when they appear, moving ones again at 50 Hz), a perfect tracker at 1 kHz whose arm is the IK
    layer on its own (``arm.tracker.KinematicArm``, as a robot bridge would run it), its joint
    positions the joint states at 250 Hz."""
    from dmp_obstacle_avoidance.arm.tracker import KinematicArm
    choice = build_coupling()
    c = ReactiveController(dmp=choice.dmp, coupling=choice.coupling,
                           config=ControllerConfig(movement_duration=scene.duration))
    arm = KinematicArm(c.measured_arm.arm)
    arm.place_at(scene.start)
    names = c.measured_arm.joint_names
    c.update_measurement(scene.start, np.zeros(3), 0.0)
    c.update_joint_state(names, arm.q, 0.0)
    c.set_goal(scene.goal, force=True)
    positions, sent = [scene.start], {}
    cap = int(round((scene.duration + 1.0 + 0.5 * scene.duration) * 1000))  # rollout_scene's settle default
    for i in range(1, cap + 1):
        now = i * 0.001
        for k, timed in enumerate(scene.obstacles):
            ob = timed.at(now)
            if ob is not None and (k not in sent or (np.any(ob.velocity) and i % 20 == 0)):
                c.upsert_obstacle(("scene", k), ob, now)
                sent[k] = ob
                arm.set_obstacles(dict(sent))
        sp = c.tick(now, 0.001)
        c.update_measurement(sp.position, sp.velocity, now)
        arm.step(sp.position, sp.velocity, 0.001)
        if i % 4 == 0:  # joint states at 250 Hz
            c.update_joint_state(names, arm.q, now)
        positions.append(sp.position)
        if c.mode == "holding" and c.reason == "goal reached":
            break
    return np.array(positions)


def test_rollout_equals_the_controller_tick_for_tick(one_process):
    files, csvs, stdout = one_process
    for f in files:
        data = np.loadtxt(csvs[f"{f.stem}.csv"].decode().splitlines(), delimiter=",", skiprows=1)
        expected = tick_by_tick(load_scene(f))
        assert data.shape == (len(expected), 4)
        assert np.allclose(data[:, 0], np.arange(len(expected)) * 0.001, atol=6e-6)
        assert np.abs(data[:, 1:] - expected).max() <= 5e-7  # the CSV's 6 decimals
        assert np.linalg.norm(expected[-1] - load_scene(f).goal) < 0.01
        assert f"{f.stem}: " in stdout
    static_line = next(line for line in stdout.splitlines() if line.startswith("static_box: "))
    assert "settled at" in static_line


def test_rollout_takes_the_controller_yaml_and_refuses_bad_values(tmp_path, one_process, capsys):
    from dmp_obstacle_avoidance.tools.cli import main as cli_main
    _, csvs, _ = one_process
    (tmp_path / "s.yaml").write_text(SCENES["static_box"])
    params = tmp_path / "controller.yaml"
    params.write_text("dmp_controller:\n  ros__parameters:\n    barrier: false\n    use_learnt_model: false\n")
    r = dmp_oa("rollout", "--scene", tmp_path / "s.yaml", "--params", params, "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    assert "barrier off" in r.stdout and "hand-tuned" in r.stdout
    a = np.loadtxt(tmp_path / "a" / "s.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(csvs["static_box.csv"].decode().splitlines(), delimiter=",", skiprows=1)  # the defaults
    assert a.shape != b.shape or np.abs(a - b).max() > 1e-3  # the file's parameters were used
    params.write_text("dmp_controller:\n  ros__parameters:\n    max_velocity: -1.0\n")
    assert cli_main(["rollout", "--scene", str(tmp_path / "s.yaml"), "--params", str(params),
                     "--out", str(tmp_path / "c")]) == 2
    assert "max_velocity must be in" in capsys.readouterr().err
    params.write_text("dmp_controller:\n  ros__parameters:\n    no_such_thing: 1\n")
    assert cli_main(["rollout", "--scene", str(tmp_path / "s.yaml"), "--params", str(params),
                     "--out", str(tmp_path / "c")]) == 2
    assert "no parameter 'no_such_thing'" in capsys.readouterr().err
    assert cli_main(["rollout", "--scene", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "c"), "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err


def _csvs(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    """``dmp-oa rollout`` of the two scenes in one process: ``(scene files, CSVs, its output)``."""
    tmp_path = tmp_path_factory.mktemp("one_process")
    files = scene_files(tmp_path)
    r = dmp_oa("rollout", "--scene", *files, "--out", tmp_path / "rollout_1", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    assert [line.split(":")[0] for line in r.stdout.splitlines()[1:]] == [f.stem for f in files]
    return files, _csvs(tmp_path / "rollout_1"), r.stdout


def test_two_jobs_write_the_csvs_of_one(tmp_path, one_process):
    files, csvs, _ = one_process
    r = dmp_oa("rollout", "--scene", *files, "--out", tmp_path / "rollout_2", "--jobs", "2")
    assert r.returncode == 0, r.stderr
    # the lines come in the scenes' order whatever finishes first
    assert [line.split(":")[0] for line in r.stdout.splitlines()[1:]] == [f.stem for f in files]
    assert _csvs(tmp_path / "rollout_2") == csvs and len(csvs) == 2
    # through the physics too (its worker holds a simulator and a judge process)
    for jobs in ("1", "2"):
        r = dmp_oa("simulate", "--scene", "box", "two_obstacles", "--out", tmp_path / f"simulate_{jobs}", "--jobs", jobs)
        assert r.returncode == 0, r.stderr
    assert _csvs(tmp_path / "simulate_1") == _csvs(tmp_path / "simulate_2")


def test_a_local_ray_instance_writes_the_csvs_of_one_process(tmp_path, one_process):
    pytest.importorskip("ray", reason="the optional extra .[ray] is not installed")
    files, csvs, _ = one_process
    r = dmp_oa("rollout", "--scene", *files, "--out", tmp_path / "ray", "--ray", "--jobs", "2")
    assert r.returncode == 0, r.stderr
    assert _csvs(tmp_path / "ray") == csvs
