description: Thesis fig. 7.1 - one obstacle appears, then a second one while the first is being avoided.
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: sphere, center: [0.55, -0.10, 0.44], radius: 0.045, appear: 0.3}
  - {shape: box, center: [0.56, 0.14, 0.44], size: [0.08, 0.08, 0.08], appear: 0.9}
