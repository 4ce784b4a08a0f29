"""The arm's clearance, judged in a second process while the loop runs.

The exact clearance of the link meshes to the obstacles (PyBullet closest
points) costs about as much per millisecond as the controller's tick; on a
2-core machine a second process with its own PyBullet world measures it from
the joint positions the loop streams, so the loop runs on one core and the
judging on the other. Same world, same query: ``PyBulletArm.closest_link``
on the joint positions and the scene's obstacles at each millisecond.

The judge is ``python -m dmp_obstacle_avoidance.closed_loop.judge`` on a
pipe of length-prefixed frames (raw float64 bytes and a JSON scene: nothing
is pickled, and no script that uses ``ClosedLoop`` needs a ``__main__`` guard).
"""
from __future__ import annotations

import json
import select
import struct
import subprocess
import sys
from typing import Optional, Tuple

import numpy as np

from dmp_obstacle_avoidance.geometry.scenes import Scene, scene_from_dict, scene_to_dict

#: rows per message: a message per 0.1 s of simulated time
CHUNK = 100


def scene_to_json(scene: Scene) -> bytes:
    """The scene in the YAML scene format's fields (``geometry.scenes.scene_from_dict`` reads it back)."""
    return json.dumps(scene_to_dict(scene)).encode()


def _frame(kind: bytes, payload: bytes = b"") -> bytes:
    return kind + struct.pack("<I", len(payload)) + payload


def _read_exactly(stream, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            raise EOFError("the other side of the judge's pipe closed")
        data += chunk
    return data


def _read_frame(stream) -> Tuple[bytes, bytes]:
    head = _read_exactly(stream, 5)
    return head[:1], _read_exactly(stream, struct.unpack("<I", head[1:])[0])


def serve(read, write):
    """The judge's side: frames ``i`` (init: q_init and time step), ``s`` (a scene and the
    search distance), ``r`` (rows of t, q1..q7: answered with clearance and link index), ``x`` (exit)."""
    from dmp_obstacle_avoidance.sim.physics import PyBulletArm
    world, links, scene, max_distance = None, {}, None, 0.2
    while True:
        try:
            kind, payload = _read_frame(read)
        except EOFError:  # the loop's process is gone
            break
        if kind == b"x":
            break
        if kind == b"i":
            values = np.frombuffer(payload, np.float64)
            world = PyBulletArm(values[:-1], float(values[-1]))
            links = {name: i for i, name in enumerate(world.link_names)}
        elif kind == b"s":
            raw = json.loads(payload.decode())
            scene, max_distance = scene_from_dict(json.loads(raw["scene"])), float(raw["max_distance"])
            world.set_obstacles({})
        elif kind == b"r":
            rows = np.frombuffer(payload, np.float64).reshape(-1, 8)  # t, q1..q7
            out = np.empty((len(rows), 2))
            for i, row in enumerate(rows):
                present = {k: ob for k, ob in ((k, timed.at(row[0])) for k, timed in enumerate(scene.obstacles))
                           if ob is not None}
                world.set_obstacles(present)
                if not present:
                    out[i] = (np.inf, -1)
                    continue
                world.reset(row[1:])
                distance, _, link = world.closest_link(max_distance)
                out[i] = (distance, links.get(link, -1))
            write.write(_frame(b"c", out.tobytes()))
            write.flush()
    if world is not None:
        world.close()


class ClearanceJudge:
    """A second process (``python -m dmp_obstacle_avoidance.closed_loop.judge``)
    measuring the arm's clearance per streamed row."""

    def __init__(self, q_init, time_step: float):
        self._process = subprocess.Popen([sys.executable, "-m", "dmp_obstacle_avoidance.closed_loop.judge"],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self._send(b"i", np.array([*map(float, q_init), float(time_step)], np.float64).tobytes())
        self._pending, self._buffer, self._parts = 0, [], []

    def _send(self, kind: bytes, payload: bytes = b""):
        self._process.stdin.write(_frame(kind, payload))

    def begin(self, scene: Scene, max_distance: float):
        self._send(b"s", json.dumps({"scene": scene_to_json(scene).decode(),
                                     "max_distance": float(max_distance)}).encode())
        self._pending, self._buffer, self._parts = 0, [], []

    def add(self, t: float, q: np.ndarray):
        self._buffer.append((t, *q))
        if len(self._buffer) >= CHUNK:
            self._flush()

    def _flush(self):
        if self._buffer:
            self._send(b"r", np.asarray(self._buffer, np.float64).tobytes())
            self._pending += 1
            self._buffer = []
        # take what is ready: a judge blocked on a full pipe would stop reading ours
        while self._pending and select.select([self._process.stdout], [], [], 0)[0]:
            self._receive()

    def _receive(self):
        kind, payload = _read_frame(self._process.stdout)
        self._parts.append(np.frombuffer(payload, np.float64).reshape(-1, 2))
        self._pending -= 1

    def results(self) -> Tuple[np.ndarray, np.ndarray]:
        """``(clearance, link index)`` of every row added since ``begin`` (waits for the judge)."""
        self._flush()
        while self._pending:
            self._receive()
        out = np.vstack(self._parts) if self._parts else np.zeros((0, 2))
        self._parts = []
        return out[:, 0].copy(), out[:, 1].astype(int)

    def close(self, timeout: Optional[float] = 5.0):
        if self._process.poll() is None:
            try:
                self._send(b"x")
                self._process.stdin.close()
                self._process.wait(timeout)
            except (BrokenPipeError, OSError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait()
        if self._process.stdout is not None:
            self._process.stdout.close()


if __name__ == "__main__":
    serve(sys.stdin.buffer, sys.stdout.buffer)
