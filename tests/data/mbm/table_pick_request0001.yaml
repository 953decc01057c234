allowed_planning_time: 60
num_planning_attempts: 2
max_acceleration_scaling_factor: 0
goal_constraints:
  - joint_constraints:
      - joint_name: panda_joint1
        position: -1.451140183264752
      - position: -0.9510103288438848
        joint_name: panda_joint2
      - joint_name: panda_joint3
        position: 2.419034489081648
      - position: -1.139058262758865
        joint_name: panda_joint4
      - joint_name: panda_joint5
        position: -2.647403722074262
      - position: 2.824576369312635
        joint_name: panda_joint6
      - joint_name: panda_joint7
        position: 0.8869533207576928
planner_id: BKPIECEGood
max_velocity_scaling_factor: 0
start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.065, 0.065]
  multi_dof_joint_state:
    joint_names: [virtual_joint]
    twist: []
    transforms: [{translation: [0, 0, 0], rotation: [0, 0, 0, 1]}]
    wrench: []
group_name: panda_arm
workspace_parameters:
  header:
    frame_id: ""
  min_corner: [-1, -1, -1]
  max_corner: [1, 1, 1]