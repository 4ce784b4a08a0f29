"""The set of obstacles a node currently believes in, keyed by marker ns + id.

ADD/MODIFY replace an entry; DELETE removes one; DELETEALL clears a namespace
or everything. An entry with a ``lifetime`` is dropped when not refreshed in
time; with ``timeout > 0`` every entry is (for streaming sensors). Velocities
can be estimated from successive poses when the source gives none.

A moving obstacle is where it has moved to since it was last heard of:
``predict`` carries each moving entry at its velocity from its arrival to now
(constant velocity, at most ``horizon`` ahead), so a sensor's frame period
does not come off the clearance; ``obstacles()`` gives the carried ones, the
velocity estimate compares the received ones.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Hashable, List, Optional

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import Obstacle


@dataclass
class _Entry:
    obstacle: Obstacle                 # as received at ``arrived``
    seen: float                        # last received or refreshed (its lifetime counts from here)
    lifetime: float
    signature: Optional[tuple] = None  # the raw message fields it was built from, when known
    current: Obstacle = field(init=False)       # carried at its velocity by ``predict`` (else as received)
    arrived: float = field(init=False)          # when ``obstacle`` was received
    predicted_at: float = field(init=False, default=-math.inf)

    def __post_init__(self):
        self.current, self.arrived = self.obstacle, self.seen


class ObstacleRegistry:
    def __init__(self, timeout: float = 0.0, estimate_velocity: bool = False,
                 velocity_smoothing: float = 0.5, max_speed: float = 5.0):
        self.timeout = float(timeout)
        self.estimate_velocity = bool(estimate_velocity)
        self.velocity_smoothing = float(velocity_smoothing)
        self.max_speed = float(max_speed)
        self._entries: Dict[Hashable, _Entry] = {}
        self._moving: Dict[Hashable, _Entry] = {}  # the entries with a velocity (``predict``'s; may be stale)
        self.version = 0  # bumped on every change, so users can cache derived data
        self._pruned_timeout = self.timeout
        self._next_expiry = math.inf  # no entry can expire before this: prune is O(1) per tick until then

    def __len__(self):
        return len(self._entries)

    def refresh(self, key: Hashable, signature: tuple, now: float, lifetime: float = 0.0) -> bool:
        """A re-sent message with exactly the fields of the entry's last one: refresh
        its lifetime and return True (nothing to rebuild). False: build the obstacle
        and ``upsert`` it (with ``signature``)."""
        entry = self._entries.get(key)
        if entry is None or entry.signature != signature or (self.estimate_velocity
                                                             and entry.obstacle.velocity.any()):
            return False  # new, changed, or still moving (its estimated velocity decays)
        entry.seen, entry.lifetime = now, float(lifetime)
        return True

    def upsert(self, key: Hashable, obstacle: Obstacle, now: float, lifetime: float = 0.0,
               signature: Optional[tuple] = None):
        previous = self._entries.get(key)
        if (self.estimate_velocity and previous is not None and not np.any(obstacle.velocity)
                and now > previous.seen):
            raw = (obstacle.center - previous.obstacle.center) / (now - previous.seen)
            speed = np.linalg.norm(raw)
            if speed > self.max_speed:  # a jump, not a motion: do not believe it
                raw = np.zeros(3)
            a = self.velocity_smoothing
            obstacle = obstacle.moved(velocity=a * previous.obstacle.velocity + (1 - a) * raw)
        if previous is not None and previous.obstacle.same_as(obstacle):
            # a re-sent, unchanged marker (a heartbeat): refresh its lifetime only, so
            # nothing derived from the obstacle set is rebuilt
            previous.seen, previous.lifetime, previous.signature = now, float(lifetime), signature
            return
        entry = self._entries[key] = _Entry(obstacle, now, float(lifetime), signature)
        if obstacle.velocity.any():
            self._moving[key] = entry
        else:
            self._moving.pop(key, None)
        self._next_expiry = min(self._next_expiry, self._expiry(entry))
        self.version += 1

    def delete(self, key: Hashable) -> bool:
        if self._entries.pop(key, None) is not None:
            self.version += 1
            return True
        return False

    def clear(self, namespace: Optional[str] = None):
        """DELETEALL: everything, or the keys ``(namespace, id)`` of one namespace."""
        keys = [k for k in self._entries if namespace is None or (isinstance(k, tuple) and k[0] == namespace)]
        for key in keys:
            del self._entries[key]
        if keys:
            self.version += 1

    # the verbs an obstacle sink offers (``ReactiveController`` has the same)
    def upsert_obstacle(self, key, obstacle, now, lifetime=0.0, signature=None):
        self.upsert(key, obstacle, now, lifetime, signature)

    def refresh_obstacle(self, key, signature, now, lifetime=0.0) -> bool:
        return self.refresh(key, signature, now, lifetime)

    def delete_obstacle(self, key) -> bool:
        return self.delete(key)

    def clear_obstacles(self, namespace=None):
        self.clear(namespace)

    def _expiry(self, entry: _Entry) -> float:
        limits = [entry.lifetime] if entry.lifetime > 0 else []
        if self.timeout > 0:
            limits.append(self.timeout)
        return entry.seen + min(limits) if limits else math.inf

    def prune(self, now: float) -> bool:
        """Drop expired entries; True if any went. Cheap when nothing can have
        expired yet (the control loop calls it every tick)."""
        if now <= self._next_expiry and not self._timeout_changed():
            return False
        expired = [k for k, e in self._entries.items() if now > self._expiry(e)]
        for key in expired:
            del self._entries[key]
        if expired:
            self.version += 1
        self._next_expiry = min((self._expiry(e) for e in self._entries.values()), default=math.inf)
        return bool(expired)

    def predict(self, now: float, period: float, horizon: float) -> bool:
        """Carry each moving entry at its velocity from its arrival to ``now`` (at most ``horizon``
        s ahead), once it is ``period`` old and then every ``period``; True if any moved (the
        version changes). ``period`` or ``horizon`` 0: off."""
        if period <= 0.0 or horizon <= 0.0:
            return False
        moved = False
        for key, entry in list(self._moving.items()):
            if self._entries.get(key) is not entry:  # deleted, expired or cleared since
                del self._moving[key]
                continue
            ob = entry.obstacle
            if now - entry.arrived < period or now - entry.predicted_at < period:
                continue
            ahead = min(now - entry.arrived, horizon)
            entry.current, entry.predicted_at = ob.moved(center=ob.center + ob.velocity * ahead), now
            moved = True
        if moved:
            self.version += 1
        return moved

    def _timeout_changed(self) -> bool:
        changed = self.timeout != self._pruned_timeout
        self._pruned_timeout = self.timeout
        return changed

    def as_dict(self) -> Dict[Hashable, Obstacle]:
        return {k: e.current for k, e in self._entries.items()}

    def obstacles(self) -> List[Obstacle]:
        return [e.current for e in self._entries.values()]
