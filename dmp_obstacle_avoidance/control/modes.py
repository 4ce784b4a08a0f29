"""The controller's mode and the reason it is in it: enums, so nodes and
tools test members, not strings. Both are ``StrEnum``s: a member equals its
text (``Mode.MOVING == "moving"``), which is what status messages carry."""
from __future__ import annotations

import enum


class Mode(enum.StrEnum):
    WAITING = "waiting"     # no end-effector state yet
    HOLDING = "holding"     # at rest at the held position
    MOVING = "moving"       # the DMP runs
    STOPPING = "stopping"   # braking at max_acceleration after stop(); the movement is dropped
    PAUSED = "paused"       # stale end-effector or joint states, or too many obstacles: DMP frozen, braking


class Reason(enum.StrEnum):
    NO_STATE = "no end-effector state yet"
    HOLDING = "holding position"
    MOVING = "moving to goal"
    GOAL_REACHED = "goal reached"
    STOP_REQUESTED = "stop requested"
    RESET = "reset"
    NONFINITE = "non-finite state: holding"
    STALE = "end-effector state is stale"
    OBSTACLE_BUDGET = "more obstacles within reach than obstacle_budget: braking"
    NO_JOINT_STATES = "no joint_states yet (require_joint_states): holding"
    JOINT_STATES_STALE = "joint_states are stale: the links' rows are unknown, braking"

    @property
    def is_warning(self) -> bool:
        """A reason a status message reports as WARN."""
        return self in (Reason.STALE, Reason.NO_STATE, Reason.NONFINITE, Reason.OBSTACLE_BUDGET,
                        Reason.NO_JOINT_STATES, Reason.JOINT_STATES_STALE)
