robot_state:
  multi_dof_joint_state:
    transforms: [{translation: [0, 0, 0], rotation: [0, 0, 0, 1]}]
    wrench: []
    twist: []
    joint_names: [virtual_joint]
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]
    position: [0, 0, 0, 0, 0, 0, 0, 0, 0]
fixed_frame_transforms:
  - transform:
      translation: [0, 0, 0]
      rotation: [0, 0, 0, 1]
    child_frame_id: world
allowed_collision_matrix:
  entry_names: [panda_hand, panda_leftfinger, panda_link0, panda_link1, panda_link2, panda_link3, panda_link4, panda_link5, panda_link6, panda_link7, panda_rightfinger]
  entry_values:
    - [false, true, false, false, false, true, true, false, true, true, true]
    - [true, false, false, false, false, true, true, false, true, true, true]
    - [false, false, false, true, true, true, true, false, false, false, false]
    - [false, false, true, false, true, true, true, false, false, false, false]
    - [false, false, true, true, false, true, true, false, true, false, false]
    - [true, true, true, true, true, false, true, true, true, true, true]
    - [true, true, true, true, true, true, false, true, true, true, true]
    - [false, false, false, false, false, true, true, false, true, false, false]
    - [true, true, false, false, true, true, true, true, false, true, true]
    - [true, true, false, false, false, true, true, false, true, false, true]
    - [true, true, false, false, false, true, true, false, true, true, false]
name: ""
robot_model_name: panda
world:
  collision_objects:
    - primitive_poses:
        - position: [0.308907161037877, 0.8398608492910964, 0.2984669621486253]
          orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
      primitives:
        - dimensions: [0.12, 0.03]
          type: cylinder
      id: Can1
    - primitives:
        - dimensions: [0.25, 0.25, 0.25]
          type: box
      id: Cube
      primitive_poses:
        - orientation: [0, 0, 0.2514099244310241, 0.9678807002402656]
          position: [-0.04815510236526688, 0.9893543728427527, 0.3484669621486253]
    - id: Object1
      primitives:
        - dimensions: [0.35, 0.05]
          type: cylinder
      primitive_poses:
        - orientation: [0, 0, 0.168318681341508, 0.985732631858891]
          position: [0.616307260337846, 1.254309625355799, 0.3484669621486253]
    - primitive_poses:
        - position: [0.6435179474935337, 0.8962887843757334, 0.3984669621486253]
          orientation: [0, 0, -0.1166228298102158, 0.9931762761801439]
      primitives:
        - type: box
          dimensions: [0.2, 0.02, 0.4]
      id: Object2
    - primitives:
        - dimensions: [0.02, 0.2, 0.4]
          type: box
      primitive_poses:
        - orientation: [0, 0, 0.1783025534953338, 0.9839757107861167]
          position: [0.04297645749579548, 0.8035588973640335, 0.3984669621486253]
      id: Object3
    - primitive_poses:
        - orientation: [0, 0, 0.7212215305342637, 0.6927044852560248]
          position: [0.4868833803316017, 0.5599353312327671, 0.3984669621486253]
      id: Object4
      primitives:
        - dimensions: [0.2, 0.05, 0.35]
          type: box
    - id: Object5
      primitive_poses:
        - position: [0.2779992982109255, 1.156661196255501, 0.3984669621486253]
          orientation: [0, 0, 0.6512549303125986, 0.7588590223114781]
      primitives:
        - dimensions: [0.2, 0.05, 0.35]
          type: box
    - id: table_leg_left_back
      primitive_poses:
        - orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
          position: [-0.06394490383158022, 1.844971828731937, -0.1515330378513747]
      primitives:
        - type: box
          dimensions: [0.05, 0.05, 0.7]
    - id: table_leg_left_front
      primitive_poses:
        - orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
          position: [-0.5199028116949825, 1.069019261717155, -0.1515330378513747]
      primitives:
        - type: box
          dimensions: [0.05, 0.05, 0.7]
    - primitive_poses:
        - orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
          position: [1.401743278307452, 0.9837180027677326, -0.1515330378513747]
      primitives:
        - dimensions: [0.05, 0.05, 0.7]
          type: box
      id: table_leg_right_back
    - id: table_leg_right_front
      primitives:
        - type: box
          dimensions: [0.05, 0.05, 0.7]
      primitive_poses:
        - orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
          position: [0.9457853704440493, 0.2077654357529507, -0.1515330378513747]
    - id: table_top
      primitive_poses:
        - orientation: [0, 0, 0.4966790222940755, 0.8679342998251661]
          position: [0.4409202333062346, 1.026368632242444, 0.1984669621486253]
      primitives:
        - dimensions: [1.2, 2, 0.04]
          type: box