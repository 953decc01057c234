# The double integrator x'' = u moved from rest at 0 to rest at 1 in T = 1: the
# minimum-energy transfer has u = 6 - 12 t, a cubic x(t) = 3t^2 - 2t^3 and the energy
# int u^2 dt = 12 (an exact answer for the affine GHF, issue 12).
name: double_integrator
description: >
  Double integrator (2 states, 1 input, drift x' = v): the exactly solvable
  minimum-energy transfer, energy 12.
state: [x, v]
drift: {x: v}
vector_fields:
  u: [0, 1]
horizon: 1
metric:
  k: 1000
start: {x: 0, v: 0}
goal: {x: 1, v: 0}
sketch:
  v: 0.5*sin(pi*t)
solver:
  method: steady
  points: 200
