# The seed's vertical-motion case (section III.B, q3 of eq. 18): the two-link arm
# of the benchmark whose end effector must stay on the vertical line x = sqrt2/2.
# With three constraints for four states one admissible field is left; sympy's
# null-space basis divides by sin(th1), so the field is given here, cleared of
# that denominator: w1 is orthogonal to dq1, dq2 and dq3 everywhere.
name: two_link_vertical
description: >
  Two-link planar arm with its end effector on the vertical line x = sqrt(2)/2
  (the seed's q3); Table I conditions, k = 300, 250 points.
state: [x, y, th1, th2]
parameters: {L1: 1, L2: 1}
constraints:
  holonomic:
    - L1*cos(th1) + L2*cos(th2) - x
    - L1*sin(th1) + L2*sin(th2) - y
    - x - sqrt(2)/2
vector_fields:
  w1: [0, L1*L2*sin(th1 - th2), -L2*sin(th2), L1*sin(th1)]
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
