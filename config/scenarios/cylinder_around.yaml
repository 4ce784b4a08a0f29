description: A tall cylinder stands in the path (people go around it, thesis 7.3.1).
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: 2.0
obstacles:
  - {shape: cylinder, center: [0.57, 0.0, 0.45], radius: 0.04, height: 0.35, appear: 0.0}
