# PHLAME's double-pendulum swing-up: two 1 m, 1 kg links with their mass at mid-link
# (no rotational inertia), both joints actuated, from hanging (q1 = -pi/2 from the
# horizontal) to upright (q1 = pi/2) at rest in T = 2 s.  Mechanical form with the
# mass matrix written out (issue 12).
name: double_pendulum
description: >
  Double pendulum swing-up (4 states, 2 joint torques), PHLAME's; CasADi finds
  energies 48.9-50 from a straight-line start.
state: [q1, q2, q1_dot, q2_dot]
parameters: {g: 9.81}
mechanics:
  mass_matrix:
    - [1.5 + cos(q2), 0.25 + 0.5*cos(q2)]
    - [0.25 + 0.5*cos(q2), 0.25]
  potential: g*(1.5*sin(q1) + 0.5*sin(q1 + q2))
  actuated: [q1, q2]
horizon: 2
metric:
  k: 1000
start: {q1: -pi/2, q2: 0, q1_dot: 0, q2_dot: 0}
goal: {q1: pi/2, q2: 0, q1_dot: 0, q2_dot: 0}
sketch:                         # an elbow bump (q2 up to pi/2 and back): from the default
  q2: pi/4*(1 - cos(pi*t))      # consistent sketch alone the landed energy is 66.05, with
  q2_dot: pi**2/4*sin(pi*t)     # the bump 58.55 (q1 stays on its cosine blend)
solver:
  method: steady
  points: 600                 # solved on 200 first, prolonged and re-solved (the default)
  landing_points: 3200        # land on a finer grid: its RK4 steps limit the landed error
