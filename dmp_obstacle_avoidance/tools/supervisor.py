"""Start nodes as child processes and never leave one behind.

Each child runs in its own session (process group), so a stop signal reaches
whatever it spawned too. ``stop_all`` sends SIGINT (rclpy's clean shutdown),
then SIGTERM, then SIGKILL, each after a grace period. The supervisor also
stops its children when its own process exits (``atexit``) or receives
SIGTERM / SIGHUP, so Ctrl-C, a CI timeout or a closed terminal cleans up.
"""
from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional


def executable(name: str) -> str:
    """A console script of this environment (beside the interpreter), else from PATH."""
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return str(beside)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"no executable {name!r} beside {sys.executable} or on PATH")
    return found


@dataclass
class Child:
    name: str
    argv: List[str]
    log_path: Path
    process: subprocess.Popen

    @property
    def alive(self) -> bool:
        return self.process.poll() is None

    def log_tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


class ProcessSupervisor:
    def __init__(self, env: Optional[dict] = None, log_dir: Path = Path("."), grace: float = 5.0):
        self.env = dict(os.environ if env is None else env)
        self.log_dir = Path(log_dir)
        self.grace = grace
        self.children: Dict[str, Child] = {}
        self._previous_handlers = {}
        atexit.register(self.stop_all)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            try:
                self._previous_handlers[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread: atexit still cleans up
                pass

    def _on_signal(self, signum, frame):
        self.stop_all()
        raise SystemExit(128 + signum)

    def start(self, name: str, argv: List[str]) -> Child:
        if name in self.children and self.children[name].alive:
            raise RuntimeError(f"{name} is already running")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        # A Ctrl-C while Popen waits for the exec would raise out of Popen with the child already
        # running and never registered, so never stopped: the interrupt waits until it is registered.
        with _interrupts_deferred(), open(log_path, "a") as log:
            process = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
            child = Child(name, list(argv), log_path, process)
            self.children[name] = child
        return child

    def restart(self, name: str) -> Child:
        child = self.children[name]
        self.stop(name)
        return self.start(name, child.argv)

    def kill(self, name: str) -> None:
        """SIGKILL, as a crash would: no clean shutdown."""
        self._signal(self.children[name], signal.SIGKILL)
        self.children[name].process.wait()

    def stop(self, name: str) -> Optional[int]:
        child = self.children.get(name)
        if child is None:
            return None
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not child.alive:
                break
            self._signal(child, sig)
            try:
                child.process.wait(timeout=self.grace)
            except subprocess.TimeoutExpired:
                continue
        self._signal(child, signal.SIGKILL)  # anything the child left in its group
        return child.process.wait()

    def stop_all(self) -> None:
        for name in reversed(list(self.children)):
            self.stop(name)

    @staticmethod
    def _signal(child: Child, sig) -> None:
        try:
            os.killpg(child.process.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def close(self) -> None:
        self.stop_all()
        atexit.unregister(self.stop_all)
        for sig, handler in self._previous_handlers.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, TypeError):
                pass
        self._previous_handlers = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


@contextlib.contextmanager
def _interrupts_deferred():
    """SIGINT received inside the block is re-raised as KeyboardInterrupt when it ends.

    A Python-level handler, not a blocked signal mask: a mask would be inherited
    by the children and keep them from their own clean shutdown on SIGINT.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous == signal.SIG_DFL:
                raise KeyboardInterrupt


def wait_for(predicate, timeout: float, poll=None, interval: float = 0.01) -> bool:
    """``predicate()`` true within ``timeout`` s; ``poll()`` runs between checks (e.g. spin_once)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if poll is not None:
            poll()
        else:
            time.sleep(interval)
    return bool(predicate())
