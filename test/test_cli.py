"""The dmp-oa command as a user runs it."""
import subprocess
import sys

import pytest

from dmp_obstacle_avoidance.cli import load_trajectory_csv, CliError


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dmp_obstacle_avoidance.cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_demo_prints_outcome_and_writes_plots(tmp_path):
    result = run("demo", "--offline", "--out", str(tmp_path / "demo"))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "reproduction RMSE" in out
    lines = {line.split()[0]: line for line in out.splitlines() if line.strip().startswith(("no", "hand", "Pastor"))}
    assert "collides" in lines["no"]          # the obstacle really blocks the path
    assert "avoids" in lines["hand-tuned"]
    for name in ("path.png", "clearance.png"):
        assert (tmp_path / "demo" / name).stat().st_size > 10_000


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
