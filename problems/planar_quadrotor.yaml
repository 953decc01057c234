# A planar quadrotor written as a user would, in control-affine form: position (x, y),
# pitch th and their rates; two rotor thrusts u1, u2 at arm l push along the body axis,
# gravity is drift.  From rest at the origin to rest at (2, 1) in T = 2 s (issue 12).
name: planar_quadrotor
description: >
  Planar quadrotor (6 states, 2 thrusts, gravity as drift), m = 1 kg, l = 0.25 m,
  J = 0.05 kg m^2.
state: [x, y, th, x_dot, y_dot, th_dot]
parameters: {m: 1.0, l: 0.25, J: 0.05, g: 9.81}
drift:
  x: x_dot
  y: y_dot
  th: th_dot
  y_dot: -g
vector_fields:
  u1: [0, 0, 0, -sin(th)/m, cos(th)/m, l/J]
  u2: [0, 0, 0, -sin(th)/m, cos(th)/m, -l/J]
horizon: 2
metric:
  k: 1000
start: {x: 0, y: 0, th: 0, x_dot: 0, y_dot: 0, th_dot: 0}
goal: {x: 2, y: 1, th: 0, x_dot: 0, y_dot: 0, th_dot: 0}
sketch:
  x: 2*(1 - cos(pi*t/2))/2
  y: (1 - cos(pi*t/2))/2
  x_dot: pi/2*sin(pi*t/2)
  y_dot: pi/4*sin(pi*t/2)
solver:
  method: steady
  points: 200
