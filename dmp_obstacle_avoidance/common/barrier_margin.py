"""The margin the collision barrier keeps for the arm's links, read by both of its
implementations (``control.barrier`` and, compiled with numba, ``compiled.tick``).

Away from the goal a link keeps ``barrier_margin`` beyond its capsule: room for the
tracking error of an arm in motion and for the joint states' age. Close to the goal
the setpoint is slow, the arm nearly at rest, and the same margin can hold the end
effector short of a goal the arm could hold clear (docs/avoidance.md: the goal misses
that stop 1-2 cm short with a link a few millimetres from the obstacle). So within
``barrier_goal_radius`` of the goal the links' margin falls linearly, to
``barrier_goal_margin`` at half that radius and nearer.
"""


def link_margin(margin: float, goal_margin: float, goal_radius: float, goal_distance: float) -> float:
    """The links' margin (m) with the setpoint ``goal_distance`` (m) from the goal; a negative
    ``goal_distance`` (no goal) keeps ``margin``."""
    if goal_distance < 0.0 or goal_radius <= 0.0 or goal_margin >= margin:
        return margin
    share = (goal_distance - 0.5 * goal_radius) / (0.5 * goal_radius)
    share = min(max(share, 0.0), 1.0)
    return goal_margin + share * (margin - goal_margin)
