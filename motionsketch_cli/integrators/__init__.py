"""The project's own ODE integrators: scipy's methods, step for step, without importing
scipy.integrate -- whose package imports scipy.optimize and scipy.special, 0.2 s of every
``msketch solve`` that integrated anything (issue 34).

* :mod:`dop853`: Dormand and Prince's explicit 8(5,3) method with its dense output, for the
  followed path of the controls (:func:`controls.follow.follow`);
* :mod:`bdf`: the variable-order backward differentiation formulas (the NDFs of Shampine and
  Reichelt) with a sparse Jacobian, for the flow by the method of lines
  (:func:`solvers.flow.solve_flow`);
* :mod:`start`: the starting step both take (Hairer, Norsett and Wanner, II.4).

Each gives scipy's numbers to the bit (the same products in the same order), tested against
it (``tests/test_integrators.py``); the flow factorises the BDF's Newton matrix in banded
storage instead of SuperLU's, which moves its numbers by rounding only (the same steps).
"""
