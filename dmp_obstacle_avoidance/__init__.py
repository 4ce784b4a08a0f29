"""Reactive obstacle avoidance with Dynamic Movement Primitives and learnt
coupling terms (Rai 2014), as a ROS 2 package. The folders, bottom to top
(imports only go down; docs/architecture.md):

common -> dmp, geometry -> coupling -> compiled -> control, sim -> learning, ros -> tools
"""
