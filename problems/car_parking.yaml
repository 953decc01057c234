# A kinematic car (rear-axle position x, y, heading theta, steering angle phi,
# wheelbase L) driven by its speed and its steering rate, parallel-parked one
# unit sideways: from (0, 0, 0, 0) to (0, 1, 0, 0).
# The inadmissible covectors are given (not derived): no sideways slip of the
# rear wheels, and the heading turning at tan(phi)/L per unit of forward motion.
# A derived orthogonal complement works too but vanishes where cos(theta) = 0.
# The final-state error falls like 1/k; with second-order differences the grid
# must be fine enough for k (k h of a few units), hence 600 points at k = 3000.
name: car_parking
description: >
  Kinematic car parallel park (non-holonomic, 4 states, 2 controls).
state: [x, y, theta, phi]
parameters: {L: 1}
constraints:
  nonholonomic:
    - [-sin(theta), cos(theta), 0, 0]
    - [cos(theta)*tan(phi)/L, sin(theta)*tan(phi)/L, -1, 0]
vector_fields:
  drive: [cos(theta), sin(theta), tan(phi)/L, 0]
  steer: [0, 0, 0, 1]
metric:
  k: 3000
start: {x: 0, y: 0, theta: 0, phi: 0}
goal: {x: 0, y: 1, theta: 0, phi: 0}
sketch:
  theta: 0.5*sin(pi*t)
  phi: 0.3*sin(2*pi*t)
solver:
  points: 600
  s_max: 30
  snapshots: 31
