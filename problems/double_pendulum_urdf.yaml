# example-robot-data's double pendulum (its URDF: links of 0.1-0.33 kg, joint1 at the
# base, q = 0 upright, q = pi hanging) with its dynamics from Pinocchio (issue 12):
# M from crba, the forward dynamics from aba, their derivatives from Pinocchio's
# analytical derivatives.  Both joints are actuated; the first link is lifted from
# hanging to horizontal, at rest at both ends, in one second.
name: double_pendulum_urdf
description: >
  Pinocchio's double pendulum (4 states: joints and velocities, 2 torques), lifted from
  hanging to horizontal in 1 s.
robot:
  model: double_pendulum
  dynamics: true
horizon: 1
metric:
  k: 1000
start: {joint1: pi, joint2: 0, joint1_dot: 0, joint2_dot: 0}
goal: {joint1: pi/2, joint2: 0, joint1_dot: 0, joint2_dot: 0}
solver:
  method: steady
  points: 200
  # the warm-up route, whose numbers are recorded (a robot's default is the descent first:
  # here it finds an effort of 0.0106, landed to 3.7e-8)
  descent: false
