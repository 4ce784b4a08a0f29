"""The collision barrier's fixed numbers, read by both of its implementations
(``control.barrier``, the numpy reference, and ``compiled.barrier``, the kernel).

They live below both layers so that the kernel takes them from here, not from a
copy: numba freezes a module global at compile time, so a kernel that imports
these compiles them in as constants.
"""

#: Finite-difference step of the distance gradient (m): exact enough for the normal, and the
#: same recipe in the numpy and compiled filters for every shape.
GRADIENT_STEP = 1e-6
#: Hildreth sweeps over the active conditions (converges in 1 for one, a few for several).
SWEEPS = 30
#: Obstacles whose barrier is above this (m) get no condition: far away, it cannot bind.
ACTIVATION = 0.3
#: Step (m) of the second difference that gives the distance's curvature along the velocity.
CURVATURE_STEP = 1e-3
#: Below this size of the escape direction (dimensionless), the fallback axes are used.
ESCAPE_MIN = 0.02
#: World up: the slide's way over the top of an obstacle (``barrier_over_the_top``, ``control.barrier.escape_tangent``).
UP = (0.0, 0.0, 1.0)
#: The escape direction's fallbacks, in order: world z (over the obstacle), then world x.
FALLBACK_AXES = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0))
#: A condition whose normal is shorter than this squared (a link the end-effector command barely moves:
#: ``M^T n`` ~ 0) is not projected on: only the brake can meet it.
NORMAL_MIN = 1e-10
#: The links' witness points are found for capsules within this clearance of an obstacle (m): the
#: barrier's activation plus what the arm may move between two joint-state measurements.
LINK_REACH = ACTIVATION + 0.05
#: A link row (``compiled.links``): the obstacle's index, the capsule's, the witness point (3), the map
#: ``M`` (9, row-major), the end effector's position when measured (3), the capsule's radius, the
#: setpoint last commanded when the joint states came in (3).
LR_OBSTACLE, LR_CAPSULE, LR_POINT, LR_MAP, LR_EE, LR_RADIUS, LR_SETPOINT = 0, 1, 2, 5, 14, 17, 18
LR_WIDTH = 21
#: ``LR_OBSTACLE`` of a *joint-limit row*: no obstacle, one joint kept off one of its limits, so that the
#: setpoint goes nowhere the arm cannot follow. Its ``LR_POINT`` holds the joint's room to that limit
#: when measured (rad, positive inside), ``LR_MAP``'s first three the room's rate per commanded
#: end-effector velocity (rad/m), ``LR_CAPSULE`` the row's name index (``MeasuredArm.row_names``).
LR_JOINT_LIMIT = -1
#: Joint-limit rows are made for the joints within this room (rad) of a limit.
JOINT_REACH = 0.5
#: A joint-limit row gets a condition when its room less the margin is within this (rad).
JOINT_ACTIVATION = 0.3
