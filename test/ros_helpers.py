"""Start real nodes as separate processes and talk to them over DDS, on a
domain of the test's own, localhost only."""
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def unique_domain() -> int:
    return 20 + (os.getpid() * 7 + int(time.time())) % 150


def ros_env(domain: int) -> dict:
    """The environment ``dmp-oa demo`` runs the nodes in (UDP, asynchronous publication, the Fast DDS
    profile), on the test's own domain."""
    from dmp_obstacle_avoidance.tools.system_run import ros_environment
    return ros_environment(domain)


@contextmanager
def node_process(args, domain: int, log_path: Path):
    """Run ``args`` (an executable of this venv and its arguments); stop it on exit."""
    exe = str(BIN / args[0])
    with open(log_path, "w") as log:
        proc = subprocess.Popen([exe, *args[1:]], env=ros_env(domain), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            yield proc
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


def spin_until(executor, predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
        if predicate():
            return True
    return predicate()


@contextmanager
def cpu_hog(processes: int = 2):
    """Busy loops, one per core, at the same priority as the test: a small,
    busy machine. Started and stopped here; nothing outlives the block."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            for _ in range(processes)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
        for hog in hogs:
            hog.wait()
