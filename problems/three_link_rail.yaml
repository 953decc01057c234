# A planar three-link arm (unit links) whose end effector slides along the rail y = 1
# while its first joint swings through th1 = pi/2, where the first link is vertical.
# There every admissible basis that row reduction derives from the constraints
# (pivoting on cos th1) vanishes although the constraint set is perfectly regular:
# `metric: form: seed` with the derived basis loses rank on the way.  Without
# vector_fields and without a form the metric needs no basis at all (the projector
# form G = k Q + P, README "The basis-free metric"), and the controls are the
# admissible velocity u = P(v) v_t.
name: three_link_rail
description: >
  Three-link planar arm, end effector on the line y = 1, the first link swinging
  through the vertical (5 states, 3 holonomic constraints).
state: [x, y, th1, th2, th3]
constraints:
  holonomic:
    - cos(th1) + cos(th2) + cos(th3) - x
    - sin(th1) + sin(th2) + sin(th3) - y
    - y - 1
metric:
  k: 300
start: {x: 3/2 + sqrt(1 - (1 - sqrt(3)/2)**2), y: 1, th1: pi/3, th2: 0, th3: asin(1 - sqrt(3)/2)}
goal:  {x: 1/2 + sqrt(1 - (1 - sqrt(3)/2)**2), y: 1, th1: 2*pi/3, th2: 0, th3: asin(1 - sqrt(3)/2)}
solver:
  points: 250
  s_max: 4
  snapshots: 41
