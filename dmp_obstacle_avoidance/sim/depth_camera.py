"""A fixed depth camera rendered by PyBullet's tiny renderer (CPU, no GPU; depth used alone).

Noise model (documented in docs/architecture.md, "Obstacles from a depth camera"): each pixel's
depth ``z`` gets Gaussian noise along the view of standard deviation ``noise * z``, proportional
to the depth (``noise`` = 0.003: 3 mm at 1 m, about a RealSense D435's there; a stereo camera's
error grows with the square of the depth, which over this camera's 0.8-1.4 m differs from the
proportional model by less than a factor 1.4). A share ``dropout`` of the pixels, drawn anew
each frame, returns nothing (NaN), as do pixels beyond ``far`` (no surface) or nearer than
``near``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from dmp_obstacle_avoidance.geometry.camera import (DEFAULT_CAMERA_ORIENTATION, DEFAULT_CAMERA_POSITION,
                                                    PinholeCamera, camera_pose)


@dataclass
class DepthCameraConfig:
    position: list = field(default_factory=lambda: list(DEFAULT_CAMERA_POSITION))
    orientation: list = field(default_factory=lambda: list(DEFAULT_CAMERA_ORIENTATION))  # optical frame, x y z w
    width: int = 160
    height: int = 120
    fov_deg: float = 50.0   # vertical
    near: float = 0.2       # m: the closest return
    far: float = 3.0        # m: the range
    noise: float = 0.003    # depth noise sigma = noise * z
    dropout: float = 0.02   # share of pixels without a return
    seed: int = 0


class DepthCamera:
    """Renders the PyBullet world ``client`` into optical-frame points."""

    def __init__(self, client: int, config: DepthCameraConfig = None):
        self.client = client
        self.config = c = config or DepthCameraConfig()
        self.pinhole = PinholeCamera(c.width, c.height, c.fov_deg)
        rotation, eye = camera_pose(c.position, c.orientation)
        forward, down = rotation[:, 2], rotation[:, 1]
        self._view = pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist())
        self._projection = pb.computeProjectionMatrixFOV(c.fov_deg, c.width / c.height, c.near, c.far)
        self._rays = self.pinhole.rays()
        self._rng = np.random.default_rng(c.seed)
        self.rotation, self.translation = rotation, eye

    def depth(self) -> np.ndarray:
        """``(height, width)`` depth along the view (m), noisy, NaN without a return."""
        c = self.config
        _, _, _, buffer, _ = pb.getCameraImage(c.width, c.height, self._view, self._projection,
                                               renderer=pb.ER_TINY_RENDERER, flags=pb.ER_NO_SEGMENTATION_MASK,
                                               physicsClientId=self.client)
        d = np.asarray(buffer, float).reshape(c.height, c.width)
        # OpenGL's depth buffer to metric depth
        z = c.far * c.near / (c.far - (c.far - c.near) * d)
        z = z + self._rng.normal(size=z.shape) * (c.noise * z)
        z[(d >= 1.0 - 1e-6) | (z < c.near) | (z > c.far) | (self._rng.random(z.shape) < c.dropout)] = np.nan
        return z

    def points(self) -> np.ndarray:
        """``(height, width, 3)`` float32 optical-frame points (NaN rows without a return): an
        organised cloud, as depth cameras' drivers publish it."""
        return (self._rays * self.depth()[..., None]).astype(np.float32)
