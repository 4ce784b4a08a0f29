description: A box turned 30 degrees about z appears early.
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: box, center: [0.55, 0.02, 0.43], size: [0.10, 0.10, 0.10], orientation: [0.0, 0.0, 0.258819, 0.965926], appear: 0.3}
