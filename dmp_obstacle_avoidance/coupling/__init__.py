"""Obstacle-avoidance coupling terms ``C_t`` for the DMP of eq. 3.1.

* ``steering``: Pastor et al. 2009 / thesis eq. 4.1f, the baseline.
* ``features``: the feature basis of eq. 5.1 (phi_1..3 over k x beta x points).
* ``models``: ``CouplingModel`` (``C_t = W phi``, eq. 5.4a; learnt or
  hand-tuned eq. 5.1b) and ``ShapeRoutedCoupling``.
* ``safety``: ``CouplingSafety``, clamp and ``ydot``-orthogonal projection.
* ``model_format`` / ``model_files``: the ``.npz`` model file.
"""
from dmp_obstacle_avoidance.coupling.models import CouplingModel, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.coupling.steering import steering_term

__all__ = ["CouplingModel", "CouplingSafety", "ShapeRoutedCoupling", "steering_term"]
