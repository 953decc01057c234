# Kelly's cart-pole swing-up (SIAM Review 2017): a 1 kg cart on a rail with a 0.3 kg
# point-mass pole at 0.5 m, pushed by a horizontal force on the cart, from rest
# hanging down (th = 0) to rest upright (th = pi) one metre along, in T = 2 s.  The
# mechanical form (issue 12): the drift and the input field follow from the kinetic
# and potential energies, and the affine GHF minimises k |q_dot - v|^2 + tau^T W tau
# (W = k on the unactuated pole, 1 on the cart).  Its default sketch is consistent:
# the coordinates on a cosine blend, the velocities their time derivatives.
name: cart_pole
description: >
  Cart-pole swing-up (4 states, 1 input: the cart force), Kelly 2017; CasADi's
  optimum at N = 200 has energy 57.97.
state: [x, th, x_dot, th_dot]
parameters: {m1: 1.0, m2: 0.3, l: 0.5, g: 9.81}
mechanics:
  kinetic: 0.5*(m1 + m2)*x_dot**2 + m2*l*cos(th)*x_dot*th_dot + 0.5*m2*l**2*th_dot**2
  potential: -m2*g*l*cos(th)
  actuated: [x]
horizon: 2
metric:
  k: 1000
start: {x: 0, th: 0, x_dot: 0, th_dot: 0}
goal: {x: 1, th: pi, x_dot: 0, th_dot: 0}
solver:
  method: steady
  points: 800
