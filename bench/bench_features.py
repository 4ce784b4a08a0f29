"""Coupling-feature cost: basis.evaluate (205 features / 615 regressors) for
1, 3, 10 obstacles, the full CouplingModel call, and the Pastor steering term."""
import numpy as np
from _common import emit, stats, time_call

from dmp_obstacle_avoidance.coupling import CouplingModel, steering_term
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere


def scene(n):
    kinds = [lambda c: Sphere(c, 0.08), lambda c: Box(c, [0.1, 0.2, 0.1]),
             lambda c: Cylinder(c, 0.05, 0.3), lambda c: Ellipsoid(c, [0.1, 0.05, 0.08])]
    return [kinds[i % 4](np.array([0.5, -0.2 + 0.05 * i, 0.5])) for i in range(n)]


def main():
    basis = FeatureBasis.default()
    model = CouplingModel(basis, np.random.default_rng(0).normal(size=(3, basis.n_regressors)))
    y, yd, goal = np.array([0.3, 0.01, 0.5]), np.array([0.8, 0.0, 0.1]), np.array([0.8, 0.2, 0.5])
    for n in (1, 3, 10):
        obstacles = scene(n)
        emit("features_evaluate", obstacles=n, n_regressors=basis.n_regressors,
             **stats(time_call(lambda: basis.evaluate(y, yd, obstacles, goal=goal))))
        emit("coupling_model_call", obstacles=n, n_regressors=basis.n_regressors,
             **stats(time_call(lambda: model(0.0, y, yd, obstacles, goal=goal))))
    centre = np.array([0.5, 0.0, 0.5])
    emit("steering_term", **stats(time_call(lambda: steering_term(y, yd, centre))))


if __name__ == "__main__":
    main()
