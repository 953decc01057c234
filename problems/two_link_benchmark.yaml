# The seed's benchmark (section III.A): a two-link planar arm, L1 = L2 = 1, whose
# end effector (x, y) moves from (sqrt2/2, 1 - sqrt2/2) to (sqrt2/2, 1 + sqrt2/2).
# Conditions of the seed's Table I; k = 300 and 250 points as in the seed.
name: two_link_benchmark
description: >
  Two-link planar arm, holonomic kinematic constraints q1, q2 of the seed's eq. (14);
  the sketch of Table I moves y and th2 linearly and keeps x and th1 fixed.
state: [x, y, th1, th2]
parameters: {L1: 1, L2: 1}
constraints:
  holonomic:
    - L1*cos(th1) + L2*cos(th2) - x
    - L1*sin(th1) + L2*sin(th2) - y
metric:
  k: 300
  form: seed
start: {x: sqrt(2)/2, y: 1 - sqrt(2)/2, th1: pi/2, th2: -pi/4}
goal:  {x: sqrt(2)/2, y: 1 + sqrt(2)/2, th1: pi/2, th2: pi/4}
sketch:
  y: 1 - sqrt(2)/2 + sqrt(2)*t
  th2: -pi/4 + pi/2*t
solver:
  points: 250
  s_max: 4
  snapshots: 41
