description: An ellipsoid, long side across the path, appears early.
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: ellipsoid, center: [0.55, 0.0, 0.43], semi_axes: [0.08, 0.05, 0.06], appear: 0.3}
