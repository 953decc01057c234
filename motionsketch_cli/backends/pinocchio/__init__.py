"""Robots from URDF through Pinocchio (issue 11; the ``robots`` extra).

* :mod:`robots.kinematics`: loading (example-robot-data or a URDF), locked joints, the
  frames' placements, Jacobians and kinematic Hessians (the only module importing pin);
* :mod:`robots.tasks`: task constraints on frames as equations c(q) = 0 with closed-form
  first and second derivatives (numpy only);
* :mod:`robots.model`: :class:`robots.model.RobotModel`, the Model protocol for them;
* :mod:`robots.obstacles`: workspace spheres and boxes kept from frames, and their barrier;
* :mod:`robots.problem`: the ``robot``, ``tasks`` and ``goal: move`` sections of a
  problem file, with the inverse kinematics of ``goal: move``.
"""
