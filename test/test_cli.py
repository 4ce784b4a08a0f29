"""The dmp-oa command as a user runs it."""
import subprocess
import sys

import numpy as np
import pytest

from dmp_obstacle_avoidance.tools.cli import load_trajectory_csv, CliError


def image_shape(png):
    import matplotlib.image
    return matplotlib.image.imread(png).shape[:2]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dmp_obstacle_avoidance.tools.cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_demo_prints_outcome_and_writes_plots(tmp_path):
    result = run("demo", "--offline", "--out", str(tmp_path / "demo"))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "reproduction RMSE" in out
    lines = {line.split()[0]: line for line in out.splitlines() if line.strip().startswith(("no", "hand", "Pastor"))}
    assert "collides" in lines["no"]          # the obstacle really blocks the path
    assert "avoids" in lines["hand-tuned"]
    printed = {key: float(lines[key].split("mm")[0].split()[-1]) for key in lines}  # min clearance, mm
    assert printed["no"] < 0 < printed["hand-tuned"]
    out_dir = tmp_path / "demo"
    # the figures have the size they were drawn at (7 x 6 in and 7 x 3.2 in at 110 dpi) ...
    assert image_shape(out_dir / "path.png") == (660, 770)
    assert image_shape(out_dir / "clearance.png") == (352, 770)
    # ... and plot what was printed: the clearance curves' minima are the printed clearances
    clearance = np.load(out_dir / "clearance_data.npz", allow_pickle=False)
    assert min(clearance["0:no coupling"][:, 1]) == pytest.approx(printed["no"], abs=0.06)
    assert min(clearance["0:hand-tuned eq. 5.1b"][:, 1]) == pytest.approx(printed["hand-tuned"], abs=0.06)
    paths = np.load(out_dir / "path_data.npz", allow_pickle=False)
    demo, unrolled = paths["0:demonstration"], paths["0:no coupling"]
    assert demo.shape[1] == 3 and np.linalg.norm(unrolled[0] - demo[0]) < 1e-6  # the DMP starts where the demo does
    assert np.linalg.norm(unrolled[-1] - demo[-1]) < 0.01                      # and ends at its goal


def test_demo_refuses_a_bad_file_cleanly(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,a,b\n0,1,2\n")
    result = run("demo", "--offline", "--demo", str(bad), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert "header must be 't,x,y,z'" in result.stderr
    assert "Traceback" not in result.stderr


def test_csv_loader_errors(tmp_path):
    with pytest.raises(CliError, match="no such file"):
        load_trajectory_csv(tmp_path / "missing.csv")
