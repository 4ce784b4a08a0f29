"""Reactive obstacle avoidance with Dynamic Movement Primitives and learnt
coupling terms (Rai 2014), as a ROS 2 package. The folders, bottom to top
(imports only go down; README "Layout"):

common -> dmp, geometry -> coupling -> compiled -> control, sim -> learning, ros -> tools

The flat module names of the first releases (``dmp_obstacle_avoidance.controller``
and so on) still import: ``_aliases`` maps each to its new home.
"""
from dmp_obstacle_avoidance import _aliases

_aliases.install()
