"""``dmp-oa demo`` (what ``make demo`` runs) end to end, as CI runs it: one
scenario, the three nodes as processes, within a time bound, nothing left behind."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ros_helpers import cpu_hog, unique_domain

DEMO = Path(sys.executable).parent / "dmp-oa"


def _processes_on_domain(domain: int):
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in env:
            found.append(int(proc.name))
    return found


def test_demo_runs_one_scenario_and_writes_report_plots_and_bag_while_a_cpu_hog_keeps_both_cores_busy(tmp_path):
    """The behaviour holds on a busy machine because the loop degrades gracefully
    (compiled tick, catch-up physics, pause and resume), not because it is idle."""
    domain = unique_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    start = time.monotonic()
    with cpu_hog(2) as hogs:
        result = subprocess.run([str(DEMO), "demo", "--scenario", "sphere_mid_motion", "--out", str(tmp_path)],
                                capture_output=True, text=True, timeout=400, env=env)
        assert all(hog.poll() is None for hog in hogs), "the hog stopped early: the test measured an idle machine"
    elapsed = time.monotonic() - start
    assert result.returncode == 0, result.stdout + result.stderr
    assert "sphere_mid_motion: reached the goal" in result.stdout
    assert elapsed < 300  # generous: about 20 s here
    out = tmp_path / "sphere_mid_motion"
    report = (out / "report.md").read_text()
    assert "**Success**" in report and "contacts 0" in report
    assert "| movement_rate_hz |" in report and "| missed_ticks |" in report  # the movement's loop figures
    rows = dict(line.strip("|").split("|")[:2] for line in report.splitlines()
                if line.startswith("| ") and line.count("|") == 3)
    rows = {k.strip(): v.strip() for k, v in rows.items()}
    assert rows["success"] == "True" and rows["contacts"] == "0"
    import matplotlib.image
    assert matplotlib.image.imread(out / "path.png").shape[:2] == (660, 770)
    assert matplotlib.image.imread(out / "clearance.png").shape[:2] == (704, 770)   # two panels
    # the report's numbers are the plotted data's: minimum clearance and the end point's goal error
    clearance = np.load(out / "clearance_data.npz", allow_pickle=False)["0:arm-obstacle clearance"]
    assert float(rows["min_clearance_mm"]) == pytest.approx(clearance[:, 1].min(), abs=0.06)
    assert clearance[:, 1].min() > 0
    paths = np.load(out / "path_data.npz", allow_pickle=False)
    executed = next(v for k, v in paths.items() if k.startswith("0:executed end effector"))
    goal_error_mm = 1000 * np.linalg.norm(executed[-1] - [0.55, 0.30, 0.45])   # the scenario's goal
    assert float(rows["goal_error_mm"]) == pytest.approx(goal_error_mm, abs=0.01)
    assert float(rows["goal_error_mm"]) < 10.0
    from rosbags.rosbag2 import Reader
    with Reader(out / "bag") as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
    # the bag holds the streams (sanity bounds, half a second's worth at 250 Hz / 1 kHz / 100 Hz: the hog slows
    # the recorder, and how much it keeps up is what bench_loop.py measures)
    assert counts["/ee_state"] > 125 and counts["/setpoint"] > 500
    assert counts["/obstacles"] >= 1 and counts["/goal"] >= 1 and counts["/clearance"] > 50
    assert _processes_on_domain(domain) == []  # no orphaned node


def test_demo_refuses_an_unknown_scenario_before_starting_anything(tmp_path):
    result = subprocess.run([str(DEMO), "demo", "--scenario", "no_such_scenario", "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "no scenario 'no_such_scenario'" in result.stderr and "sphere_mid_motion" in result.stderr
    assert not any(tmp_path.iterdir())


def test_ctrl_c_stops_the_demo_and_its_nodes(tmp_path):
    import signal
    domain = unique_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    log = open(tmp_path / "demo.log", "w")
    proc = subprocess.Popen([str(DEMO), "demo", "--out", str(tmp_path / "out")], stdout=log,
                            stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(_processes_on_domain(domain)) < 3:
            time.sleep(0.2)  # dmp-oa itself, iiwa_sim, dmp_controller
        assert len(_processes_on_domain(domain)) >= 3, (tmp_path / "demo.log").read_text()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _processes_on_domain(domain):
        time.sleep(0.2)
    assert _processes_on_domain(domain) == []
