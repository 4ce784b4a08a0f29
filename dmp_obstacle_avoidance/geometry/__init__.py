"""Obstacle geometry: ``shapes`` (sphere, ellipsoid, cylinder, box with a pose),
``registry`` (the current obstacle set, with lifetimes and velocity
estimates) and ``scenes`` (start, goal and a timeline of obstacles)."""
