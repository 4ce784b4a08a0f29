"""Dynamic Movement Primitives (thesis ch. 3, eq. 3.1-3.4): ``primitive``
(``DMP``, ``DMPState``, ``Trajectory``, ``derivatives``), ``minimum_jerk`` and
``temporal_coupling`` (slowing a movement down online)."""
from dmp_obstacle_avoidance.dmp.primitive import (DMP, DMP_DICT_VERSION, CouplingFn, DMPState, Trajectory,
                                                  derivatives)

__all__ = ["DMP", "DMPState", "Trajectory", "derivatives", "CouplingFn", "DMP_DICT_VERSION"]
