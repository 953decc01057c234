# panda_plane among a MoveIt scene (panda_scene.scene.yaml): the tool keeps clear of a tilted
# box outside the arc of panda_plane's optimal tool path (3 mm from it) and of a post (a
# cylinder) inside it, by the barrier of the shapes' superellipses; the clearance is measured
# to their exact shapes.
name: panda_scene
description: Panda, tool on a horizontal plane, orientation fixed, between a tilted box and a cylinder of a MoveIt scene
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
scene: panda_scene.scene.yaml
# timed under the Panda's limits: velocity from its URDF, acceleration from Franka's datasheet
timing: {acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]}
