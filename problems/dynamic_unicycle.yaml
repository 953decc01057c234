# A unicycle with inertia: the speed v and the turning rate w are states, driven by
# their rates (the inputs), so it cannot stop or turn at once.  From rest at the
# origin to rest one unit to its right, (0, -1, 0), in T = 1 (issue 12).  The straight
# line is an exact stationary curve of the flow (as for the driftless parallel park):
# the sketch leaves it with a bend in theta.
name: dynamic_unicycle
description: >
  Dynamic unicycle (5 states, 2 inputs, drift): x' = v cos(theta), y' = v sin(theta),
  theta' = w, v' = a, w' = alpha; moved sideways by one unit, from rest to rest.
state: [x, y, theta, v, w]
drift:
  x: v*cos(theta)
  y: v*sin(theta)
  theta: w
vector_fields:
  a: [0, 0, 0, 1, 0]
  alpha: [0, 0, 0, 0, 1]
horizon: 1
metric:
  k: 1000
start: {x: 0, y: 0, theta: 0, v: 0, w: 0}
goal: {x: 0, y: -1, theta: 0, v: 0, w: 0}
sketch:
  theta: 0.5*sin(pi*t)
solver:
  method: steady
  points: 200
  discretisation: chebyshev   # 10x faster than differences
  nodes: 40                   # the adaptive choice, 24, lands the followed path to 9.6e-8,
                              # 32 to 1.2e-8, 40 to 2.6e-9 (the controls' polynomial on the
                              # nodes: the followed path integrates it between them)
  warm_s: 5                   # a shorter, coarser warm-up flow than the drift default
  warm_ds_max: 0.5            # (10, 0.2) leaves the straight line as well, at twice the cost
