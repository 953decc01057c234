# A unicycle (x, y, heading theta) driven by its speed v and turning rate w,
# moved sideways by one unit: from (0, 0, 0) to (0, 1, 0) -- a parallel park.
# The straight-line sketch is an exact stationary point of the flow here (the
# right-hand side of eq. 9 vanishes on it: it never moves and its controls come
# out zero), so the sketch leaves the line with a small bend in theta.
# The final-state error falls like 1/k (about 5e-2 at k = 100, 5e-3 at k = 1000);
# at k = 1000 the flow needs s of order 10 to settle.
name: unicycle_parallel_park
description: >
  Unicycle parallel park (non-holonomic, 3 states, 2 controls); F_c is the
  orthogonal complement of the fields, the no-slip covector (-sin theta, cos theta, 0).
state: [x, y, theta]
vector_fields:
  v: [cos(theta), sin(theta), 0]
  w: [0, 0, 1]
metric:
  k: 1000
start: {x: 0, y: 0, theta: 0}
goal: {x: 0, y: 1, theta: 0}
sketch:
  theta: 0.5*sin(pi*t)
solver:
  points: 250
  s_max: 20
  snapshots: 41
