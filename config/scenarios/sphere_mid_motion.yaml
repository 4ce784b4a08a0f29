description: A sphere appears on the path half a second into the movement.
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: sphere, center: [0.55, 0.02, 0.44], radius: 0.06, appear: 0.5}
