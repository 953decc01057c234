# panda_plane with a sphere (1 cm with its margin) centred on that problem's optimal tool path: the
# plan must go around it in the plane. The straight joint-space sketch passes 1 cm above it.
name: panda_obstacle
description: Panda, tool on a horizontal plane, orientation fixed, around a sphere on its optimal path
robot:
  model: panda
  locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}
tasks:
  - {frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}}
  - {frame: panda_hand_tcp, orientation: fixed}
start: {panda_joint1: 0, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4,
        panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}
goal:
  move: {frame: panda_hand_tcp, by: [0, 0.3, 0]}
metric: {k: 1.0e4}
solver: {points: 100, method: steady}
# timed under the Panda's limits: velocity from its URDF, acceleration from Franka's datasheet
timing: {acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]}
obstacles:
  - {type: sphere, center: [0.3347, 0.1517, 0.48688], radius: 0.008, margin: 0.002,
     frames: [panda_hand_tcp]}
