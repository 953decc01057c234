# The unicycle driven from (0, 0, 0) to (2, 0, 0) past a disc of radius 0.3 at
# (1, 0) that lies on the straight line between them (plus a 0.05 margin).
# The disc enters the metric as a barrier, G_b = (1 + c / g^p) G with
# g = |(x, y) - (1, 0)|^2 / 0.35^2 - 1 > 0 outside; the sketch bends around it.
# With `barrier: {c: 0}` the same flow drives straight through the disc.
name: unicycle_obstacle
description: >
  Unicycle past a disc on the straight line from start to goal (barrier metric).
state: [x, y, theta]
vector_fields:
  v: [cos(theta), sin(theta), 0]
  w: [0, 0, 1]
metric:
  k: 1000
  barrier: {c: 1, p: 2}
obstacles:
  - {type: circle, coords: [x, y], center: [1, 0], radius: 0.3, margin: 0.05}
start: {x: 0, y: 0, theta: 0}
goal: {x: 2, y: 0, theta: 0}
sketch:
  y: 0.7*sin(pi*t)
  theta: sin(2*pi*t)
solver:
  points: 250
  s_max: 50
  snapshots: 51
