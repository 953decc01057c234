# The Panda's collision spheres: VAMP's spherized Panda (KavrakiLab/vamp,
# resources/panda/panda_spherized.urdf, commit f6de6a7; Apache License 2.0: LICENSE-vamp.txt),
# the model of the MotionBenchMaker community: 59 spheres, written in cuRobo's robot-YAML
# form (collision_spheres: {link: [{center, radius}]}, centres in the link's frame, metres).
# VAMP's fingers are fixed open at +-0.065 m (its joints panda_finger_joint1/2 are fixed at
# xyz 0 +-0.065 0.0584 in panda_hand): their spheres are given here in panda_hand's frame
# at that opening, so that they do not follow example-robot-data's finger joints.
collision_spheres:
  panda_link0:
    - {center: [0.0, 0.0, 0.05], radius: 0.08}
  panda_link1:
    - {center: [0.0, -0.08, 0.0], radius: 0.06}
    - {center: [0.0, -0.03, 0.0], radius: 0.06}
    - {center: [0.0, 0.0, -0.12], radius: 0.06}
    - {center: [0.0, 0.0, -0.17], radius: 0.06}
  panda_link2:
    - {center: [0.0, 0.0, 0.03], radius: 0.06}
    - {center: [0.0, 0.0, 0.08], radius: 0.06}
    - {center: [0.0, -0.12, 0.0], radius: 0.06}
    - {center: [0.0, -0.17, 0.0], radius: 0.06}
  panda_link3:
    - {center: [0.0, 0.0, -0.1], radius: 0.06}
    - {center: [0.0, 0.0, -0.06], radius: 0.05}
    - {center: [0.08, 0.06, 0.0], radius: 0.055}
    - {center: [0.08, 0.02, 0.0], radius: 0.055}
  panda_link4:
    - {center: [-0.08, 0.095, 0.0], radius: 0.06}
    - {center: [0.0, 0.0, 0.02], radius: 0.055}
    - {center: [0.0, 0.0, 0.06], radius: 0.055}
    - {center: [-0.08, 0.06, 0.0], radius: 0.055}
  panda_link5:
    - {center: [0.0, 0.055, 0.0], radius: 0.06}
    - {center: [0.0, 0.075, 0.0], radius: 0.06}
    - {center: [0.0, 0.0, -0.22], radius: 0.06}
    - {center: [0.0, 0.05, -0.18], radius: 0.05}
    - {center: [0.01, 0.08, -0.14], radius: 0.025}
    - {center: [0.01, 0.085, -0.11], radius: 0.025}
    - {center: [0.01, 0.09, -0.08], radius: 0.025}
    - {center: [0.01, 0.095, -0.05], radius: 0.025}
    - {center: [-0.01, 0.08, -0.14], radius: 0.025}
    - {center: [-0.01, 0.085, -0.11], radius: 0.025}
    - {center: [-0.01, 0.09, -0.08], radius: 0.025}
    - {center: [-0.01, 0.095, -0.05], radius: 0.025}
  panda_link6:
    - {center: [0.0, 0.0, 0.0], radius: 0.05}
    - {center: [0.08, -0.01, 0.0], radius: 0.05}
    - {center: [0.08, 0.035, 0.0], radius: 0.052}
  panda_link7:
    - {center: [0.0, 0.0, 0.07], radius: 0.05}
    - {center: [0.02, 0.04, 0.08], radius: 0.025}
    - {center: [0.04, 0.02, 0.08], radius: 0.025}
    - {center: [0.04, 0.06, 0.085], radius: 0.02}
    - {center: [0.06, 0.04, 0.085], radius: 0.02}
  panda_hand:
    - {center: [0.0, -0.075, 0.01], radius: 0.028}
    - {center: [0.0, -0.045, 0.01], radius: 0.028}
    - {center: [0.0, -0.015, 0.01], radius: 0.028}
    - {center: [0.0, 0.015, 0.01], radius: 0.028}
    - {center: [0.0, 0.045, 0.01], radius: 0.028}
    - {center: [0.0, 0.075, 0.01], radius: 0.028}
    - {center: [0.0, -0.075, 0.03], radius: 0.026}
    - {center: [0.0, -0.045, 0.03], radius: 0.026}
    - {center: [0.0, -0.015, 0.03], radius: 0.026}
    - {center: [0.0, 0.015, 0.03], radius: 0.026}
    - {center: [0.0, 0.045, 0.03], radius: 0.026}
    - {center: [0.0, 0.075, 0.03], radius: 0.026}
    - {center: [0.0, -0.075, 0.05], radius: 0.024}
    - {center: [0.0, -0.045, 0.05], radius: 0.024}
    - {center: [0.0, -0.015, 0.05], radius: 0.024}
    - {center: [0.0, 0.015, 0.05], radius: 0.024}
    - {center: [0.0, 0.045, 0.05], radius: 0.024}
    - {center: [0.0, 0.075, 0.05], radius: 0.024}
    - {center: [0.0, 0.08, 0.0804], radius: 0.012}  # panda_leftfinger
    - {center: [0.0, 0.073, 0.1024], radius: 0.012}  # panda_leftfinger
    - {center: [0.0, -0.08, 0.0804], radius: 0.012}  # panda_rightfinger
    - {center: [0.0, -0.073, 0.1024], radius: 0.012}  # panda_rightfinger
