"""The depth camera rendered in a process of its own, beside the simulator's loop.

PyBullet holds Python's GIL through ``getCameraImage`` (8-13 ms for the default
160 x 120 frame here, longer on a slower host), so a render inside the
simulator's loop delays its next physics steps and ``ee_state`` by as much: a
controller that pauses on a state older than ``ee_timeout`` (50 ms) paused at
camera frames on a busy machine. A real cell's camera driver is a process of
its own too. The child (``python -m dmp_obstacle_avoidance.sim.camera_process``)
holds a render-only copy of the world (the same URDF, obstacle bodies from
``Obstacle.to_dict``) and draws it in the posture and with the obstacles each
request carries; the simulator asks for a frame when the last one is back and
takes the points up without waiting.

Its stdin carries length-prefixed JSON requests, its stdout the stamp, the
point count and the raw float32 points: no pickles.
"""
from __future__ import annotations

import json
import os
import select
import struct
import subprocess
import sys
import time
from typing import Dict, Hashable, Optional, Tuple

import numpy as np

from dmp_obstacle_avoidance.sim.depth_camera import DepthCameraConfig

_LENGTH = struct.Struct("<I")
_REPLY = struct.Struct("<dI")   # stamp, number of points
READY = b"ready\n"              # the child's first word: its world is loaded
#: How long the simulator waits for the child's world (s); a starved host takes seconds.
START_TIMEOUT = 120.0


class CameraStartError(RuntimeError):
    """The renderer's process did not come up."""


def _read_exactly(stream, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            raise EOFError
        data += chunk
    return data


def serve(config: dict, q_init: list, requests=None, replies=None):
    """The child: render each request's world, send back its stamp and the finite points."""
    from dmp_obstacle_avoidance.geometry.shapes import obstacle_from_dict
    from dmp_obstacle_avoidance.sim.depth_camera import DepthCamera
    from dmp_obstacle_avoidance.sim.physics import PyBulletArm
    requests = requests or sys.stdin.buffer
    replies = replies or sys.stdout.buffer
    world = PyBulletArm(q_init)
    camera = DepthCamera(world.client, DepthCameraConfig(**config))
    replies.write(READY)
    replies.flush()
    try:
        while True:
            try:
                (length,) = _LENGTH.unpack(_read_exactly(requests, _LENGTH.size))
                request = json.loads(_read_exactly(requests, length))
            except EOFError:  # the simulator is gone
                return
            world.reset(np.asarray(request["q"], float))
            world.set_obstacles({key: obstacle_from_dict(d) for key, d in request["obstacles"].items()})
            points = camera.points().reshape(-1, 3)
            points = np.ascontiguousarray(points[np.isfinite(points).all(axis=1)], np.float32)
            replies.write(_REPLY.pack(float(request["stamp"]), len(points)) + points.tobytes())
            replies.flush()
    finally:
        world.close()


class CameraProcess:
    """``DepthCamera`` frames from a child process: ``request`` one (non-blocking; refused while
    one is rendering), ``poll`` for it."""

    def __init__(self, config: DepthCameraConfig, q_init):
        arguments = json.dumps({"config": vars(config), "q_init": [float(q) for q in q_init]})
        self._process = subprocess.Popen([sys.executable, "-m", __name__, arguments], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE)
        self.pending = False
        self.dropped = 0   # frames asked for while the previous one was still rendering
        self.latency = float("nan")  # s from the last frame's request to its points (wall clock)
        self._asked = 0.0
        self._buffer = b""
        self._wait_ready(START_TIMEOUT)

    def _wait_ready(self, timeout: float):
        """Block until the child has its world (the simulator's start waits for its camera)."""
        deadline = time.monotonic() + timeout
        stdout = self._process.stdout
        while len(self._buffer) < len(READY):
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([stdout], [], [], left)[0]:
                self.close()
                raise CameraStartError(f"the depth camera's renderer did not start within {timeout:.0f} s")
            chunk = os.read(stdout.fileno(), len(READY) - len(self._buffer))
            if not chunk:
                self.close()
                raise CameraStartError("the depth camera's renderer exited at start (its error is on stderr)")
            self._buffer += chunk
        if self._buffer != READY:
            self.close()
            raise CameraStartError(f"the depth camera's renderer said {self._buffer!r} at start")
        self._buffer = b""

    @property
    def pid(self) -> int:
        return self._process.pid

    @property
    def alive(self) -> bool:
        return self._process.poll() is None

    def request(self, q, obstacles: Dict[Hashable, "object"], stamp: float) -> bool:
        """Ask for a frame of the arm at ``q`` among ``obstacles`` (key -> ``Obstacle``), to be
        stamped ``stamp``; False (counted in ``dropped``) while the last one is not back."""
        if self.pending:
            self.dropped += 1
            return False
        message = json.dumps({"q": [float(x) for x in q], "stamp": float(stamp),
                              "obstacles": {str(key): ob.to_dict() for key, ob in obstacles.items()}}).encode()
        try:
            self._process.stdin.write(_LENGTH.pack(len(message)) + message)
            self._process.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            return False
        self.pending, self._asked = True, time.monotonic()
        return True

    def poll(self) -> Optional[Tuple[float, np.ndarray]]:
        """``(stamp, (N, 3) float32 points)`` of the frame asked for, once rendered; else ``None``."""
        if not self.pending:
            return None
        stdout = self._process.stdout
        while select.select([stdout], [], [], 0.0)[0]:
            chunk = os.read(stdout.fileno(), 1 << 16)
            if not chunk:  # the child exited
                self.pending = False
                return None
            self._buffer += chunk
            if len(self._buffer) >= _REPLY.size:
                stamp, count = _REPLY.unpack_from(self._buffer)
                end = _REPLY.size + 12 * count
                if len(self._buffer) >= end:
                    points = np.frombuffer(self._buffer[_REPLY.size:end], np.float32).reshape(-1, 3).copy()
                    self._buffer, self.pending = self._buffer[end:], False
                    self.latency = time.monotonic() - self._asked
                    return stamp, points
        return None

    def close(self):
        if self._process.poll() is None:
            try:
                self._process.stdin.close()  # the child's end of file: it exits
                self._process.wait(timeout=2.0)
            except (OSError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait(timeout=1.0)
        for stream in (self._process.stdin, self._process.stdout):
            try:
                stream.close()
            except OSError:
                pass


if __name__ == "__main__":
    # the replies keep the real stdout; whatever a library prints (PyBullet's banner) goes to stderr
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    settings = json.loads(sys.argv[1])
    try:
        serve(settings["config"], settings["q_init"], replies=replies)
    except KeyboardInterrupt:  # the simulator's process group was interrupted: leave quietly
        pass
