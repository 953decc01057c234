# The Panda's tool moves 0.25 m along a line in x with its orientation fixed (a rail).
# Needs the robots extra: pip install '.[robots]'.
name: panda_line
description: Panda, tool on a straight line with its start orientation, moved 0.25 m in x
robot:
  model: panda
  locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}
tasks:
  - {frame: panda_hand_tcp, line: {direction: [1, 0, 0]}}
  - {frame: panda_hand_tcp, orientation: fixed}
start: {panda_joint1: 0, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4,
        panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}
goal:
  move: {frame: panda_hand_tcp, by: [0.25, 0, 0]}
metric: {k: 1.0e4}
solver: {points: 100, method: steady}
# timed under the Panda's limits: velocity from its URDF, acceleration from Franka's datasheet
timing: {acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]}
