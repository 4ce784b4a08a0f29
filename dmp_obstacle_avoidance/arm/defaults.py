"""Arm defaults shared by the simulator core and the parameter table (no pinocchio here)."""

#: A comfortable, non-singular start: elbow bent, flange pointing down.
DEFAULT_Q = [0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]
DOWN = [0.0, 1.0, 0.0, 0.0]  # (x, y, z, w): flange z axis pointing down
#: The flange face in the lbr_iiwa_link_7 frame (link 7 ends 4.8 cm past its frame).
FLANGE_TOOL_OFFSET = [0.0, 0.0, 0.05]
