# The Heisenberg (Brockett) integrator x1' = u1, x2' = u2, x3' = x1 u2 - x2 u1,
# from the origin to (0, 0, 1).  Its sub-Riemannian geodesics are circles in
# (x1, x2), and the least control energy int |u|^2 dt over t in [0, 1] is
# 2 pi |z| = 6.2832 for z = 1.  The energy metric G = F^-T D F^-1 makes the
# flow minimise exactly that energy as k grows.
# The straight line up the x3 axis is an unstable equilibrium of the flow that
# never becomes admissible; the sketch is a small loop that breaks the rotational
# symmetry about the x3 axis.
name: brockett
description: >
  Brockett's non-holonomic integrator (3 states, 2 controls), energy metric;
  minimal energy 2 pi.
state: [x1, x2, x3]
vector_fields:
  u1: [1, 0, -x2]
  u2: [0, 1, x1]
metric:
  k: 1000
  form: energy
start: [0, 0, 0]
goal: [0, 0, 1]
sketch:
  x1: 0.2*sin(2*pi*t)
  x2: 0.2*(1 - cos(2*pi*t))
solver:
  points: 250
  s_max: 20
  snapshots: 41
