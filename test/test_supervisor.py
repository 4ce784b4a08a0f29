"""The process supervisor leaves no process behind: children, their children,
on stop, on a crash of the supervisor's caller, on SIGTERM to the supervisor."""
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from dmp_obstacle_avoidance.tools.supervisor import ProcessSupervisor, wait_for

# a child that starts a grandchild, prints the grandchild's pid, and ignores SIGINT
PARENT = textwrap.dedent("""
    import signal, subprocess, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    print(grandchild.pid, flush=True)
    time.sleep(600)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _grandchild_pid(log_path) -> int:
    assert wait_for(lambda: log_path.exists() and log_path.read_text().strip(), 20.0)
    return int(log_path.read_text().split()[0])


def test_stop_all_escalates_and_reaches_grandchildren(tmp_path):
    with ProcessSupervisor(log_dir=tmp_path, grace=0.5) as supervisor:
        child = supervisor.start("parent", [sys.executable, "-c", PARENT])
        grandchild = _grandchild_pid(child.log_path)
        assert child.alive and _alive(grandchild)
        supervisor.stop_all()  # SIGINT is ignored: SIGTERM ends it; the group signal ends the grandchild
        assert not child.alive
        assert wait_for(lambda: not _alive(grandchild), 5.0)


def test_kill_is_immediate_and_restart_runs_the_same_command(tmp_path):
    with ProcessSupervisor(log_dir=tmp_path) as supervisor:
        child = supervisor.start("sleeper", [sys.executable, "-c", "import time; time.sleep(600)"])
        supervisor.kill("sleeper")
        assert child.process.returncode == -signal.SIGKILL
        again = supervisor.restart("sleeper")
        assert again.alive and again.argv == child.argv and again.process.pid != child.process.pid
    assert not again.alive  # leaving the context stopped it


def test_sigterm_to_the_supervising_process_stops_its_children(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        from dmp_obstacle_avoidance.tools.supervisor import ProcessSupervisor
        supervisor = ProcessSupervisor(log_dir={str(tmp_path)!r}, grace=0.5)
        supervisor.start("parent", [sys.executable, "-c", {PARENT!r}])
        print("started", flush=True)
        time.sleep(600)
    """)
    outer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert outer.stdout.readline().strip() == "started"
        grandchild = _grandchild_pid(tmp_path / "parent.log")
        assert _alive(grandchild)
        outer.send_signal(signal.SIGTERM)
        assert outer.wait(timeout=20) == 128 + signal.SIGTERM
        assert wait_for(lambda: not _alive(grandchild), 5.0)
    finally:
        if outer.poll() is None:
            outer.kill()


def test_an_unknown_executable_is_a_clear_error():
    from dmp_obstacle_avoidance.tools.supervisor import executable
    with pytest.raises(FileNotFoundError, match="no_such_node_here"):
        executable("no_such_node_here")
    assert executable("iiwa_sim").endswith("iiwa_sim")


def test_a_ctrl_c_while_a_child_starts_still_stops_that_child(tmp_path, monkeypatch):
    """Ctrl-C landing inside Popen (the child forked, its exec awaited) would otherwise leave the
    child running and unregistered; the signal is raised once the child is on the list."""
    real_popen = subprocess.Popen

    def popen_interrupted_inside(*args, **kwargs):
        process = real_popen(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)   # what a Ctrl-C during the exec wait delivers
        return process

    monkeypatch.setattr(subprocess, "Popen", popen_interrupted_inside)
    # Ctrl-C's default meaning in a Python program (a pytest-xdist worker ignores SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with ProcessSupervisor(log_dir=tmp_path, grace=0.5) as supervisor:
            with pytest.raises(KeyboardInterrupt):
                supervisor.start("sleeper", [sys.executable, "-c", "import time; time.sleep(600)"])
            child = supervisor.children["sleeper"]
            assert child.alive
        assert not child.alive
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
