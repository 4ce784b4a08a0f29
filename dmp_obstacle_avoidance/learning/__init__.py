"""Offline learning of coupling terms (thesis ch. 5, 7): ``regression`` (ridge,
ARD, the bounded fit), ``coupling_fit`` (targets, features, fit, unroll
checks), ``demonstrations`` (the data set format), ``generator`` (the
synthetic demonstrator) and ``default_model`` (the shipped model's recipe)."""
from dmp_obstacle_avoidance.learning.regression import ARDResult, GramStats, fit_ard, fit_bounded, fit_ridge

__all__ = ["ARDResult", "GramStats", "fit_ard", "fit_bounded", "fit_ridge"]
