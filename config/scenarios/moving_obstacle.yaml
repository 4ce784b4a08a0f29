description: "A sphere moving at 0.15 m/s crosses the path, then is taken away before it reaches the arm's body (only the end effector avoids, as in the thesis)."
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: sphere, center: [0.75, 0.05, 0.45], radius: 0.05, velocity: [-0.15, 0.0, 0.0], appear: 0.0, vanish: 2.2}
