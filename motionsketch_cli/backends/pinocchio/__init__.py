"""The Pinocchio backend: robots from URDF (issue 11; the ``robots`` extra).

* ``kinematics``: loading (example-robot-data or a URDF), locked joints, the frames'
  placements, Jacobians and kinematic Hessians, and the dynamics' calls (the only module that
  imports pinocchio);
* ``tasks`` and ``twists``: task constraints on frames as equations c(q) = 0 with closed-form
  first and second derivatives through the joints' twists (numpy only);
* ``spec``: the ``robot``, ``tasks`` and ``goal: move`` sections of a problem file, with the
  inverse kinematics of ``goal: move``;
* ``kinematic``: :class:`RobotModel`, tasks as holonomic constraints, and the barrier of the
  obstacles kept from frames; ``dynamic``: :class:`DynamicsModel`, the drift from the
  articulated-body dynamics;
* ``native`` (with ``robot.c``): the projector form's terms, the projected system and the
  barrier in C;
* ``backend``: :class:`PinocchioBackend`, the registry's entry.
"""
