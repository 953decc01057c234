# The seed's circular-motion case (section III.B, q4 of eq. 18, with the seed's
# typo mended: (x - xc)^2 + (y - yc)^2 - r^2, (xc, yc, r) = (0, 1, 1)).
# F_f is derived: the null space of F_c^T, cleared of its denominator
# x sin(th1) - (y - 1) cos(th1) so that the field is smooth.
name: two_link_circular
description: >
  Two-link planar arm with its end effector on the circle of radius 1 about (0, 1)
  (the seed's q4); Table I conditions, k = 300, 250 points.
state: [x, y, th1, th2]
parameters: {L1: 1, L2: 1, xc: 0, yc: 1, r: 1}
constraints:
  holonomic:
    - L1*cos(th1) + L2*cos(th2) - x
    - L1*sin(th1) + L2*sin(th2) - y
    - (x - xc)**2 + (y - yc)**2 - r**2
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
