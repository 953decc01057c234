# A MoveIt PlanningScene (moveit_msgs/PlanningScene as YAML, the form of MotionBenchMaker's
# scenes) for problems/panda_scene.yaml: a box turned 30 degrees about z and tilted 20 degrees
# about its x, just outside the arc of panda_plane's optimal tool path, and a vertical post
# (a cylinder) just inside it. Only `world.collision_objects` is read; `frames` (not MoveIt's)
# says which robot frames keep clear of them.
name: panda_scene
frames: [panda_hand_tcp]
world:
  collision_objects:
    - id: tilted_box
      header: {frame_id: panda_link0}
      primitives:
        - {type: box, dimensions: [0.06, 0.08, 0.1]}
      primitive_poses:
        - position: {x: 0.385, y: 0.12, z: 0.487}
          orientation: {x: 0.1677313, y: 0.0449435, z: 0.254887, w: 0.9512512}
    - id: post
      header: {frame_id: panda_link0}
      primitives:
        - {type: cylinder, dimensions: [0.3, 0.015]}   # [height, radius], axis along z
      primitive_poses:
        - position: {x: 0.296, y: 0.25, z: 0.45}
          orientation: {x: 0, y: 0, z: 0, w: 1}
