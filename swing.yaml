name: swing_up_3
robot: {urdf: chain.urdf, dynamics: true}
horizon: 2.0
start: {joint_1: -pi/2, joint_2: 0, joint_3: 0, joint_1_dot: 0, joint_2_dot: 0, joint_3_dot: 0}
goal: {joint_1: pi/2, joint_2: 0, joint_3: 0, joint_1_dot: 0, joint_2_dot: 0, joint_3_dot: 0}
solver: {method: steady, points: 200}
