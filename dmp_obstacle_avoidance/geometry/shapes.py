"""Obstacle shapes with a pose: sphere, ellipsoid, cylinder, box (thesis ch. 4).

Every shape answers, for world points ``p`` of shape ``(3,)`` or ``(..., 3)``:

* ``signed_distance(p)``: exact Euclidean distance to the surface, negative inside;
* ``ray_point(p)``: where the segment from ``p`` to the centre crosses the
  surface (the "nearest point" approximation of thesis fig. 4.2); for ``p``
  inside, the surface point on the ray from the centre through ``p``;
* ``closest_point(p)``: the exact closest surface point;
* ``surface_points(n)``: ``n`` representative surface points, in a fixed order:
  the six local axis ends first (sphere/ellipsoid poles, box face centres,
  cylinder cap centres and mid-height rim), then corners (box corners, cylinder
  rim points, ellipsoid diagonals), then evenly spread (Fibonacci) points.

Orientation is a unit quaternion ``(x, y, z, w)`` as in geometry_msgs; the
cylinder's axis is its local z; box ``size`` is the full edge lengths, as RViz
draws a CUBE marker. ``velocity`` (m/s, world frame) feeds the relative
velocity of the coupling features.
"""
from __future__ import annotations

import copy
import math
from typing import Sequence

import numpy as np

from dmp_obstacle_avoidance.common.vectors import finite_vector

_AXIS_ENDS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
ELLIPSOID_MAX_ITERATIONS = 80  # safeguarded Newton; typically 5-12 are used
_DIAGONALS = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)


def _positive_vector(value, name: str) -> np.ndarray:
    arr = finite_vector(value, name)
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {arr.tolist()}")
    return arr


def _positive(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(number) or number <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return number


def _quaternion(value) -> np.ndarray:
    quat = finite_vector(value, "orientation", 4)
    norm = np.linalg.norm(quat)
    if norm < 1e-9:
        raise ValueError("orientation quaternion has zero length")
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"orientation quaternion must be unit length, |q| = {norm:.6g}")
    return quat / norm


def quaternion_matrix(quat) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)`` (as scipy's
    ``Rotation.from_quat(q).as_matrix()``, without its per-call overhead: an
    obstacle is built for every marker update)."""
    x, y, z, w = (float(v) for v in quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


class Obstacle:
    """Base class: a rigid shape at ``center`` with ``orientation`` and ``velocity``."""

    kind = "obstacle"

    def __init__(self, center, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)):
        self.center = finite_vector(center, "center")
        self.orientation = _quaternion(orientation)
        self.velocity = finite_vector(velocity, "velocity")
        self.rotation = quaternion_matrix(self.orientation)
        self._surface_cache = {}
        self._distance_memo = (None, 0.0)
        #: m: the body is the shape swept by a ball of this radius (``rounded``); 0 for a plain shape
        self.rounding = 0.0

    # -------------------------------------------------------------- frames
    def to_local(self, p) -> np.ndarray:
        return (np.asarray(p, float) - self.center) @ self.rotation

    def to_world(self, q) -> np.ndarray:
        return np.asarray(q, float) @ self.rotation.T + self.center

    # ------------------------------------------------------ shape-specific
    def _local_signed_distance(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _local_closest(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _ray_length(self, w: np.ndarray) -> np.ndarray:
        """Distance from the centre to the surface along local unit directions ``w``."""
        raise NotImplementedError

    def _corner_directions(self) -> np.ndarray:
        return _DIAGONALS / np.sqrt(3.0)

    def _local_support(self, m: np.ndarray) -> np.ndarray:
        """``max_q q . m`` over the shape, for local unit directions ``m`` (...,3)."""
        raise NotImplementedError

    @property
    def _core_bounding_radius(self) -> float:
        raise NotImplementedError

    @property
    def bounding_radius(self) -> float:
        return self._core_bounding_radius + self.rounding

    def _params(self) -> dict:
        raise NotImplementedError

    # ------------------------------------------------------------- queries
    def signed_distance(self, p):
        return self._local_signed_distance(self.to_local(p)) - self.rounding

    def distance_to(self, point) -> float:
        """``signed_distance`` of one fixed point (e.g. the goal), memoised for
        the last point asked: the control loop asks the same one every tick."""
        key = np.asarray(point, float).tobytes()
        if self._distance_memo[0] != key:
            self._distance_memo = (key, float(self.signed_distance(np.frombuffer(key))))
        return self._distance_memo[1]

    def ray_point(self, p):
        q = self.to_local(p)
        norm = np.sqrt((q * q).sum(axis=-1))[..., None]
        # p on the centre: the ray is undefined, take the local +x axis
        w = np.where(norm > 1e-12, q / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
        return self.to_world(w * self._ray_length(w)[..., None])

    def support(self, n):
        """The body's half-extent along world unit directions ``n`` (...,3): its support
        function ``max_q (q - center) . n``, rounding included."""
        return self._local_support(np.asarray(n, float) @ self.rotation) + self.rounding

    def closest_point(self, p):
        """The nearest point of the shape (of its core when ``rounded``: the direction from it
        to an outside ``p`` is the rounded body's normal there too)."""
        return self.to_world(self._local_closest(self.to_local(p)))

    def surface_points(self, n: int) -> np.ndarray:
        if n <= 0:
            return np.zeros((0, 3))
        directions = np.vstack([_AXIS_ENDS, self._corner_directions()])
        if n > len(directions):
            directions = np.vstack([directions, fibonacci_directions(n - len(directions))])
        w = directions[:n] / np.linalg.norm(directions[:n], axis=1, keepdims=True)
        return self.to_world(w * self._ray_length(w)[:, None])

    def cached_surface_points(self, n: int) -> np.ndarray:
        """``surface_points(n)``, computed once: a shape never changes its pose
        (``moved`` makes a new one), so the control loop need not redo it."""
        points = self._surface_cache.get(n)
        if points is None:
            points = self._surface_cache[n] = self.surface_points(n)
            points.setflags(write=False)
        return points

    # ---------------------------------------------------------- life cycle
    def moved(self, center=None, orientation=None, velocity=None) -> "Obstacle":
        """A copy at a new pose (or velocity), same size."""
        moved = type(self)(center=self.center if center is None else center,
                           orientation=self.orientation if orientation is None else orientation,
                           velocity=self.velocity if velocity is None else velocity,
                           **self._params())
        moved.rounding = self.rounding
        return moved

    def inflated(self, margin: float, center=None) -> "Obstacle":
        """The same shape grown by ``margin`` metres on every side (for an end
        effector of that radius: the coupling avoids a point), at ``center``
        when given (one object for a grown and shifted copy)."""
        if margin == 0.0 and center is None:
            return self
        params = {}
        for key, value in self._params().items():
            grow = 2.0 * margin if key in ("size", "height") else margin
            params[key] = np.asarray(value) + grow if isinstance(value, np.ndarray) else value + grow
        return type(self)(center=self.center if center is None else center, orientation=self.orientation,
                          velocity=self.velocity, **params)

    def rounded(self, radius: float, center=None) -> "Obstacle":
        """The shape swept by a ball of ``radius``: its Minkowski sum with the ball, whose signed
        distance is exactly the shape's less ``radius`` (``inflated`` grows a box into a larger box,
        which over-reaches at its edges and corners by up to ``(sqrt(3) - 1) radius``). At ``center``
        when given. For the collision barrier's distances (``signed_distance``, ``closest_point``,
        ``bounding_radius``); the surface and ray points stay the core's."""
        if radius < 0.0 or not math.isfinite(radius):
            raise ValueError(f"a rounding radius must be finite and >= 0, got {radius}")
        body = self._translated(self.center if center is None else np.asarray(center, float))
        body.rounding = self.rounding + float(radius)
        return body

    def _translated(self, center: np.ndarray) -> "Obstacle":
        """A copy of this validated shape at ``center``, without re-validating its orientation or
        size: the controller makes one per arm point and obstacle whenever a point moves."""
        moved = copy.copy(self)
        moved.center = np.array(center, float)
        if moved.center.shape != (3,) or not np.all(np.isfinite(moved.center)):
            raise ValueError(f"center must be a finite 3-vector, got {center}")
        moved._surface_cache = {}
        moved._distance_memo = (None, 0.0)
        moved.__dict__.pop("_packed_rows", None)
        return moved

    def same_as(self, other: "Obstacle") -> bool:
        """The same shape, size, pose and velocity (a re-sent marker)."""
        if type(other) is not type(self) or other.rounding != self.rounding:
            return False
        if not (np.array_equal(self.center, other.center) and np.array_equal(self.orientation, other.orientation)
                and np.array_equal(self.velocity, other.velocity)):
            return False
        mine, theirs = self._params(), other._params()
        return all(np.array_equal(np.asarray(v), np.asarray(theirs[k])) for k, v in mine.items())

    def at_time(self, dt: float) -> "Obstacle":
        """Where this obstacle is after ``dt`` seconds at constant velocity.

        A translated copy of an already validated shape: the orientation, the
        rotation and the size carry over (no re-validation: a moving obstacle
        is re-posed every millisecond), the pose-dependent caches start empty."""
        return self._translated(self.center + float(dt) * self.velocity)

    def to_dict(self) -> dict:
        return {"shape": self.kind, "center": self.center.tolist(),
                "orientation": self.orientation.tolist(), "velocity": self.velocity.tolist(),
                **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self._params().items()}}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={np.round(v, 4).tolist() if isinstance(v, np.ndarray) else v}"
                           for k, v in self._params().items())
        return f"{type(self).__name__}(center={np.round(self.center, 4).tolist()}, {params})"


class Ellipsoid(Obstacle):
    """Ellipsoid with semi-axes along its local x, y, z."""

    kind = "ellipsoid"

    def __init__(self, center, semi_axes, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)):
        self.semi_axes = _positive_vector(semi_axes, "semi_axes")
        super().__init__(center, orientation, velocity)

    def _params(self):
        return {"semi_axes": self.semi_axes.copy()}

    @property
    def _core_bounding_radius(self):
        return float(self.semi_axes.max())

    def _ray_length(self, w):
        return 1.0 / np.sqrt(np.sum((w / self.semi_axes) ** 2, axis=-1))

    def _local_support(self, m):
        return np.sqrt(np.sum((m * self.semi_axes) ** 2, axis=-1))

    def _local_closest(self, q):
        """Closest point on the ellipsoid (Eberly 2013, "Distance from a point to
        an ellipse, an ellipsoid, or a hyperellipsoid").

        With ``s = t + a_min^2`` the root of the secular equation
        ``S(s) = sum_i (a_i q_i / (s + a_i^2 - a_min^2))^2 = 1`` gives the
        closest point ``x_i = a_i^2 q_i / (s + a_i^2 - a_min^2)``. ``S`` is convex
        and decreasing in ``s > 0``, so from a lower bound safeguarded Newton
        steps climb monotonically to the root; far from it, ``s sqrt(S(s))`` is a
        larger lower bound (each term falls at most as ``1/s^2``). The bracket
        ``[max_i(a_i |q_i| - a_i^2 + a_min^2), |a q|]`` holds the root. The same
        iteration runs in the compiled kernel (``compiled.geometry``).
        """
        a = self.semi_axes
        q = np.asarray(q, float)
        tiny = 1e-30 * a.max()
        # Off-axis nudge keeps S unbounded at s -> 0 for points on the plane of
        # the smallest axis; the closest point moves by O(tiny).
        qs = np.where(np.abs(q) < tiny, np.where(q < 0, -tiny, tiny), q)
        a2 = a * a
        offset = a2 - a2.min()
        aq2 = (a * qs) ** 2
        lo = np.maximum(np.max(a * np.abs(qs) - offset, axis=-1), 1e-300)
        hi = np.sqrt(aq2.sum(axis=-1))
        s = lo.copy()
        for _ in range(ELLIPSOID_MAX_ITERATIONS):
            denom = s[..., None] + offset
            terms = aq2 / (denom * denom)
            total = terms.sum(axis=-1)
            slope = -2.0 * (terms / denom).sum(axis=-1)
            above = total > 1.0
            lo = np.where(above, s, lo)
            hi = np.where(above, hi, s)
            newton = s - (total - 1.0) / slope
            candidate = np.where(above, np.maximum(newton, s * np.sqrt(total)), newton)
            inside = (candidate > lo) & (candidate < hi)
            step = np.where(inside, candidate, np.sqrt(lo) * np.sqrt(hi))
            done = np.abs(step - s) <= 1e-15 * s
            s = step
            if np.all(done):
                break
        return a2 * qs / (s[..., None] + offset)  # t + a^2 without cancellation

    def _local_signed_distance(self, q):
        q = np.asarray(q, float)
        dist = np.linalg.norm(q - self._local_closest(q), axis=-1)
        inside = np.sum((q / self.semi_axes) ** 2, axis=-1) < 1.0
        return np.where(inside, -dist, dist)


class Sphere(Ellipsoid):
    """Sphere: an ellipsoid with equal semi-axes, with closed-form queries."""

    kind = "sphere"

    def __init__(self, center, radius, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)):
        self.radius = _positive(radius, "radius")
        super().__init__(center, [self.radius] * 3, orientation, velocity)

    def _params(self):
        return {"radius": self.radius}

    def ray_point(self, p):
        q = np.asarray(p, float) - self.center
        norm = np.sqrt((q * q).sum(axis=-1))[..., None]
        w = np.where(norm > 1e-12, q / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
        return self.center + self.radius * w

    def _local_signed_distance(self, q):
        return np.linalg.norm(q, axis=-1) - self.radius

    def _local_closest(self, q):
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
        w = np.where(norm > 1e-12, q / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
        return self.radius * w


class Box(Obstacle):
    """Box with full edge lengths ``size`` along its local axes."""

    kind = "box"

    def __init__(self, center, size, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)):
        self.size = _positive_vector(size, "size")
        self.half = self.size / 2.0
        super().__init__(center, orientation, velocity)

    def _params(self):
        return {"size": self.size.copy()}

    @property
    def _core_bounding_radius(self):
        return float(np.linalg.norm(self.half))

    def _corner_directions(self):
        return _DIAGONALS * self.half

    def _local_support(self, m):
        return np.sum(np.abs(m) * self.half, axis=-1)

    def _ray_length(self, w):
        with np.errstate(divide="ignore"):
            lengths = np.where(np.abs(w) > 1e-15, self.half / np.abs(w), np.inf)
        return lengths.min(axis=-1)

    def _local_signed_distance(self, q):
        d = np.abs(q) - self.half
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
        inside = np.minimum(d.max(axis=-1), 0.0)
        return outside + inside

    def _local_closest(self, q):
        q = np.asarray(q, float)
        clamped = np.clip(q, -self.half, self.half)
        # Inside: push out through the nearest face.
        depth = self.half - np.abs(q)
        axis = np.argmin(depth, axis=-1)
        face = np.take_along_axis(np.where(q < 0, -self.half, self.half), axis[..., None], -1)
        pushed = q.copy()
        np.put_along_axis(pushed, axis[..., None], face, -1)
        inside = np.all(depth > 0, axis=-1)
        return np.where(inside[..., None], pushed, clamped)


class Cylinder(Obstacle):
    """Solid cylinder of ``radius`` and full ``height`` along its local z."""

    kind = "cylinder"

    def __init__(self, center, radius, height, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)):
        self.radius = _positive(radius, "radius")
        self.height = _positive(height, "height")
        super().__init__(center, orientation, velocity)

    def _params(self):
        return {"radius": self.radius, "height": self.height}

    @property
    def _core_bounding_radius(self):
        return float(np.hypot(self.radius, self.height / 2.0))

    def _corner_directions(self):
        c = np.sqrt(0.5)
        rim = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], float) * self.radius
        top = np.column_stack([rim, np.full(4, self.height / 2)])
        bottom = np.column_stack([rim * c + rim[[1, 2, 3, 0]] * c, np.full(4, -self.height / 2)])
        return np.vstack([top, bottom])

    def _local_support(self, m):
        return self.radius * np.hypot(m[..., 0], m[..., 1]) + (self.height / 2.0) * np.abs(m[..., 2])

    def _ray_length(self, w):
        radial = np.hypot(w[..., 0], w[..., 1])
        with np.errstate(divide="ignore"):
            side = np.where(radial > 1e-15, self.radius / radial, np.inf)
            cap = np.where(np.abs(w[..., 2]) > 1e-15, (self.height / 2) / np.abs(w[..., 2]), np.inf)
        return np.minimum(side, cap)

    def _local_signed_distance(self, q):
        d = np.stack([np.hypot(q[..., 0], q[..., 1]) - self.radius,
                      np.abs(q[..., 2]) - self.height / 2], axis=-1)
        return np.minimum(d.max(axis=-1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=-1)

    def _local_closest(self, q):
        q = np.asarray(q, float)
        rho = np.hypot(q[..., 0], q[..., 1])
        unit_xy = np.where(rho[..., None] > 1e-12, q[..., :2] / np.maximum(rho, 1e-300)[..., None],
                           np.array([1.0, 0.0]))
        half = self.height / 2
        outside_xy = np.where((rho > self.radius)[..., None], unit_xy * self.radius, q[..., :2])
        outside = np.concatenate([outside_xy, np.clip(q[..., 2:], -half, half)], axis=-1)
        side = np.concatenate([unit_xy * self.radius, q[..., 2:]], axis=-1)
        cap = np.concatenate([q[..., :2], np.where(q[..., 2:] < 0, -half, half)], axis=-1)
        inside_side = (self.radius - rho) < (half - np.abs(q[..., 2]))
        inside_point = np.where(inside_side[..., None], side, cap)
        inside = (rho < self.radius) & (np.abs(q[..., 2]) < half)
        return np.where(inside[..., None], inside_point, outside)


SHAPES = {cls.kind: cls for cls in (Sphere, Ellipsoid, Cylinder, Box)}


def obstacle_from_dict(data: dict) -> Obstacle:
    """Build a shape from a plain mapping (scene / manifest YAML): ``shape`` plus
    its constructor arguments; ``position`` is accepted for ``center``."""
    if not isinstance(data, dict):
        raise ValueError(f"an obstacle must be a mapping, got {data!r}")
    data = dict(data)
    kind = str(data.pop("shape", data.pop("type", ""))).lower()
    if kind not in SHAPES:
        raise ValueError(f"unknown obstacle shape {kind!r}; known: {', '.join(sorted(SHAPES))}")
    if "position" in data and "center" not in data:
        data["center"] = data.pop("position")
    allowed = {"center", "orientation", "velocity"} | set(
        {"sphere": ["radius"], "ellipsoid": ["semi_axes"], "cylinder": ["radius", "height"],
         "box": ["size"]}[kind])
    unknown = set(data) - allowed
    if unknown:
        raise ValueError(f"{kind}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    try:
        return SHAPES[kind](**data)
    except TypeError as exc:
        raise ValueError(f"{kind}: {exc}") from None


def min_signed_distance(obstacles: Sequence[Obstacle], p) -> np.ndarray:
    """Smallest signed distance from points ``p`` to any obstacle (inf if none)."""
    p = np.asarray(p, float)
    if len(obstacles) == 0:
        return np.full(p.shape[:-1], np.inf)
    return np.min([ob.signed_distance(p) for ob in obstacles], axis=0)
