# The Panda moves between two joint configurations with no task on its frames: a motion in
# joint space (no `tasks`). The metric is G = I, so the optimum is known exactly: the straight
# line in joint space, of energy |goal - start|^2 = 4.6997. The sketch is bent on purpose
# (two joints off the line and back) for the GHF to straighten.
# Needs the robots extra: pip install '.[robots]'.
# The ends may also be frame poses, solved by inverse kinematics (docs/guide/robots.md):
#   goal: {frame: panda_hand_tcp, position: [0.4, 0.3, 0.5], orientation: [1, 0, 0, 0]}
name: panda_joints
description: Panda, joint space without tasks, from the ready pose to another configuration
robot:
  model: panda
  locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}
start: {panda_joint1: 0, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4,
        panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}
goal: {panda_joint1: 1.2, panda_joint2: 0.3, panda_joint3: -0.5, panda_joint4: -1.8,
       panda_joint5: 0.4, panda_joint6: 2.0, panda_joint7: -0.3}
sketch: {panda_joint1: 1.2*t + 0.5*sin(pi*t), panda_joint3: -0.5*t + 0.3*sin(2*pi*t)}
solver: {points: 100, method: steady}
# timed under the Panda's limits: velocity from its URDF, acceleration from Franka's datasheet
timing: {acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]}
