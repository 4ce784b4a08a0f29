"""The PyBullet world: the iiwa under torque control and obstacle bodies."""
from __future__ import annotations

from typing import Dict, Hashable

import numpy as np
import pybullet as pb
import pybullet_data

from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Obstacle, Sphere
from dmp_obstacle_avoidance.arm.kinematics import END_EFFECTOR, iiwa_urdf_path


class PyBulletArm:
    """PyBullet in DIRECT mode with the fixed-base ``kuka_iiwa/model.urdf``.

    Velocity motors are disabled (VELOCITY_CONTROL, force 0) and joint and link
    damping zeroed (checked), so the commanded torque is the only actuation;
    TORQUE_CONTROL lasts one ``stepSimulation``, so ``step`` re-sends it.
    """

    def __init__(self, q_init, time_step: float = 0.001, gravity: float = -9.81):
        self.client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        pb.setGravity(0, 0, gravity, physicsClientId=self.client)
        pb.setTimeStep(time_step, physicsClientId=self.client)
        self.time_step = time_step
        self.robot = pb.loadURDF(iiwa_urdf_path(), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                 physicsClientId=self.client)
        self.n_joints = pb.getNumJoints(self.robot, physicsClientId=self.client)
        self.joint_names = [pb.getJointInfo(self.robot, j, physicsClientId=self.client)[1].decode()
                            for j in range(self.n_joints)]
        self.link_names = [pb.getJointInfo(self.robot, j, physicsClientId=self.client)[12].decode()
                           for j in range(self.n_joints)]
        self.ee_link = self.link_names.index(END_EFFECTOR)
        self.joints = list(range(self.n_joints))
        for j in [-1] + self.joints:
            pb.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              physicsClientId=self.client)
        # Neither getDynamicsInfo (fields 8-9 are contact damping / stiffness)
        # nor getJointInfo (the URDF value) reports the damping changeDynamics
        # set; ArmSimulator.verify_dynamics checks its effect instead.
        pb.setJointMotorControlArray(self.robot, self.joints, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * self.n_joints, physicsClientId=self.client)
        self._joint_state = None
        self.reset(q_init)
        self.bodies: Dict[Hashable, tuple] = {}  # key -> (body id, obstacle)

    def close(self):
        if pb.isConnected(self.client):
            pb.disconnect(self.client)

    # ---------------------------------------------------------------- arm
    def reset(self, q, qd=None):
        qd = np.zeros(self.n_joints) if qd is None else qd
        for j in self.joints:
            pb.resetJointState(self.robot, j, float(q[j]), float(qd[j]), physicsClientId=self.client)
        self._joint_state = None

    def joint_state(self):
        """``(q, qd)``, read from PyBullet once per step (the controller and the
        publisher share the read); treat the arrays as read-only."""
        if self._joint_state is None:
            states = pb.getJointStates(self.robot, self.joints, physicsClientId=self.client)
            self._joint_state = (np.array([s[0] for s in states]), np.array([s[1] for s in states]))
        return self._joint_state

    def step(self, torque):
        pb.setJointMotorControlArray(self.robot, self.joints, pb.TORQUE_CONTROL,
                                     forces=np.asarray(torque, float).tolist(), physicsClientId=self.client)
        pb.stepSimulation(physicsClientId=self.client)
        self._joint_state = None

    def ee_pose(self):
        """World position and (x, y, z, w) orientation of the end-effector link frame."""
        state = pb.getLinkState(self.robot, self.ee_link, computeForwardKinematics=True,
                                physicsClientId=self.client)
        return np.array(state[4]), np.array(state[5])  # URDF link frame, not the COM frame

    # ---------------------------------------------------------- obstacles
    def _collision_shape(self, ob: Obstacle) -> int:
        c = self.client
        if isinstance(ob, Sphere):
            return pb.createCollisionShape(pb.GEOM_SPHERE, radius=ob.radius, physicsClientId=c)
        if isinstance(ob, Ellipsoid):
            # convex hull of the scaled unit sphere (PyBullet has no ellipsoid primitive)
            from dmp_obstacle_avoidance.geometry.shapes import fibonacci_directions
            vertices = fibonacci_directions(200) * ob.semi_axes
            return pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices.tolist(), physicsClientId=c)
        if isinstance(ob, Cylinder):
            return pb.createCollisionShape(pb.GEOM_CYLINDER, radius=ob.radius, height=ob.height,
                                           physicsClientId=c)
        if isinstance(ob, Box):
            return pb.createCollisionShape(pb.GEOM_BOX, halfExtents=ob.half.tolist(), physicsClientId=c)
        raise ValueError(f"unsupported obstacle {ob!r}")

    def _visual_shape(self, ob: Obstacle) -> int:
        """What the depth camera renders (the tiny renderer draws visual shapes; a mesh
        collision shape made from vertices alone has none)."""
        c, colour = self.client, [0.8, 0.8, 0.8, 1.0]
        if isinstance(ob, Sphere):
            return pb.createVisualShape(pb.GEOM_SPHERE, radius=ob.radius, rgbaColor=colour, physicsClientId=c)
        if isinstance(ob, Ellipsoid):
            from scipy.spatial import ConvexHull
            from dmp_obstacle_avoidance.geometry.shapes import fibonacci_directions
            vertices = fibonacci_directions(400) * ob.semi_axes
            hull = ConvexHull(vertices)
            # outward-facing triangles: flip those whose normal points inwards
            faces = [f if np.dot(np.cross(vertices[f[1]] - vertices[f[0]], vertices[f[2]] - vertices[f[0]]),
                                 vertices[f].mean(axis=0)) > 0 else f[::-1] for f in hull.simplices]
            return pb.createVisualShape(pb.GEOM_MESH, vertices=vertices.tolist(),
                                        indices=np.asarray(faces, int).reshape(-1).tolist(), rgbaColor=colour,
                                        physicsClientId=c)
        if isinstance(ob, Cylinder):
            return pb.createVisualShape(pb.GEOM_CYLINDER, radius=ob.radius, length=ob.height, rgbaColor=colour,
                                        physicsClientId=c)
        return pb.createVisualShape(pb.GEOM_BOX, halfExtents=ob.half.tolist(), rgbaColor=colour, physicsClientId=c)

    def set_obstacles(self, obstacles: Dict[Hashable, Obstacle]):
        """Make the world hold exactly these obstacles: new ones are created,
        moved ones re-posed, resized ones rebuilt, missing ones removed."""
        c = self.client
        for key in list(self.bodies):
            if key not in obstacles:
                pb.removeBody(self.bodies.pop(key)[0], physicsClientId=c)
        for key, ob in obstacles.items():
            current = self.bodies.get(key)
            if current is not None and current[1] is ob:
                continue
            if current is not None and type(current[1]) is type(ob) and current[1]._params().keys() == ob._params().keys() \
                    and all(np.array_equal(np.asarray(v), np.asarray(ob._params()[k]))
                            for k, v in current[1]._params().items()):
                pb.resetBasePositionAndOrientation(current[0], ob.center.tolist(), ob.orientation.tolist(),
                                                   physicsClientId=c)
                self.bodies[key] = (current[0], ob)
                continue
            if current is not None:
                pb.removeBody(current[0], physicsClientId=c)
            body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=self._collision_shape(ob),
                                      baseVisualShapeIndex=self._visual_shape(ob), basePosition=ob.center.tolist(), baseOrientation=ob.orientation.tolist(),
                                      physicsClientId=c)
            self.bodies[key] = (body, ob)

    def clearance(self, max_distance: float = 2.0):
        """Minimum distance between any arm link and any obstacle (negative =
        penetration; ``inf`` without obstacles; ``max_distance`` when every
        obstacle is at least that far: the search is bounded) and the number
        of contact points. Only obstacles whose bounding boxes come within
        ``max_distance`` of a link's are asked for closest points (one broad-phase
        query per link), so a crowd of far obstacles costs little."""
        if not self.bodies:
            return np.inf, 0
        c = self.client
        ids = {body for body, _ in self.bodies.values()}
        near = set()
        for link in [-1] + self.joints:
            lo, hi = pb.getAABB(self.robot, link, physicsClientId=c)
            lo = [v - max_distance for v in lo]
            hi = [v + max_distance for v in hi]
            for body, _ in pb.getOverlappingObjects(lo, hi, physicsClientId=c) or ():
                if body in ids:
                    near.add(body)
        best = max_distance  # nothing nearer than the search bound
        for body in near:
            for point in pb.getClosestPoints(self.robot, body, max_distance, physicsClientId=c):
                best = min(best, point[8])
        return best, self.contacts()

    def closest_link(self, max_distance: float = 0.2):
        """``(distance, contacts, link name)``, exact: one broad-phase query
        and, when a link's box is within ``max_distance`` of the obstacle's, one
        closest-points query per obstacle body (cheaper than ``clearance``'s
        query per link for a few obstacles); ``(inf, 0, "")``
        without obstacles, the distance reads ``max_distance`` when all are
        farther."""
        if not self.bodies:
            return np.inf, 0, ""
        c = self.client
        best, link = max_distance, ""
        for body, _ in self.bodies.values():
            lo, hi = pb.getAABB(body, physicsClientId=c)
            near = pb.getOverlappingObjects([v - max_distance for v in lo], [v + max_distance for v in hi],
                                            physicsClientId=c) or ()
            if not any(other == self.robot for other, _ in near):
                continue  # no link's box within max_distance of the obstacle's: farther than the search bound
            for point in pb.getClosestPoints(self.robot, body, max_distance, physicsClientId=c):
                if point[8] < best:
                    best = point[8]
                    link = self.link_names[point[3]] if point[3] >= 0 else "base"
        return best, self.contacts(), link

    def contacts(self) -> int:
        """Touching contact points between the arm and the obstacles after the last step
        (PyBullet also keeps manifold points a little apart, within its contact margin:
        only touching ones count)."""
        if not self.bodies:
            return 0
        ids = {body for body, _ in self.bodies.values()}
        return sum(1 for point in pb.getContactPoints(self.robot, physicsClientId=self.client)
                   if point[2] in ids and point[8] <= 0.0)
