"""The contract of the ControlSystem seam (``motionsketch_cli/systems.py``): xdot = f(x, u),
its controls and its Jacobians, which the controls of a plan (eq. 13), the followed path and
the landing all use.

Every implementation is reached the way the pipeline reaches it, by
:func:`systems.control_system` on a shipped problem's model: the driftless fields of a
non-holonomic and of a holonomic problem, the projected system of the basis-free metric
(symbolic and a Pinocchio robot, each with its native code and on the numpy path), the
affine systems with drift (symbolic and a robot's dynamics), and each kind over a horizon
T != 1 (:class:`systems.OverHorizon`).  For each:

* shapes: ``velocity`` (..., n), ``controls`` (..., p), ``linearised`` (f, f_x, f_u) with
  (..., n), (..., n, n), (..., n, p), at a batch of points and at one point alike;
* ``linearised``: f is ``velocity``, f_x and f_u are its central differences in x and u;
* ``controls`` inverts ``velocity``: u -> xdot -> u gives u back on admissible controls
  (every u for fields and drift; u = P u for the projected system), and xdot -> u -> xdot
  gives back the admissible part of any velocity.

A new ControlSystem subclass is covered once :func:`systems.control_system` returns it for
some model: add a shipped problem (and horizon) that reaches it to ``CASES``;
``test_every_system_class_is_exercised`` fails until one does.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from motionsketch_cli import systems
from motionsketch_cli.systems import ControlSystem, control_system

#: (problem, horizon: None for the file's, native code on) and what it exercises.
CASES = {
    "unicycle_parallel_park": ("unicycle_parallel_park", None, True),  # Driftless, F_c from
    # fields (non-holonomic)
    "two_link_vertical": ("two_link_vertical", None, True),  # Driftless, holonomic, derived F_f
    "three_link_rail": ("three_link_rail", None, True),  # Projected, C projector
    "three_link_rail-numpy": ("three_link_rail", None, False),  # Projected, numpy
    "panda_plane": ("panda_plane", None, True),  # Projected, a Pinocchio robot's C code
    "panda_plane-numpy": ("panda_plane", None, False),
    "double_integrator": ("double_integrator", None, True),  # Affine
    "dynamic_unicycle": ("dynamic_unicycle", None, True),  # Affine, non-holonomic
    "double_pendulum_urdf": ("double_pendulum_urdf", None, True),  # Affine, Pinocchio dynamics
    "dynamic_unicycle-T2.5": ("dynamic_unicycle", 2.5, True),  # OverHorizon(Affine)
    "unicycle_parallel_park-T0.5": ("unicycle_parallel_park", 0.5, True),  # ... (Driftless)
    "three_link_rail-T3": ("three_link_rail", 3.0, True),  # ... (Projected)
}
#: Central differences' step; f is smooth and of size ~1 at these points, so their error
#: is rounding (eps / H ~ 2e-10) plus truncation (H^2 ~ 1e-12): far below RTOL.
H = 1e-6
RTOL = 1e-6
#: What is exact up to rounding (solves of well-conditioned systems of size ~1).
EXACT = 1e-10


def _system_classes() -> set[type]:
    return {c for c in vars(systems).values() if inspect.isclass(c)
            and issubclass(c, ControlSystem) and not inspect.isabstract(c)}


def _reached(system: ControlSystem) -> set[type]:
    """The classes of a system and of those it wraps."""
    out = {type(system)}
    inner = getattr(system, "system", None)
    return out | (_reached(inner) if isinstance(inner, ControlSystem) else set())


def case_of(loaded, case: str) -> tuple:
    name, horizon, native = CASES[case]
    problem, model = loaded(name, native)
    horizon = problem.horizon if horizon is None else horizon
    return problem, model, control_system(model, horizon), horizon


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, loaded):
    return case_of(loaded, request.param)


def points(problem, n: int, M: int = 6, seed: int = 0) -> np.ndarray:
    """Points near the sketch, off it (and off the constraints) by a few percent."""
    rng = np.random.default_rng(seed)
    return problem.sketch(rng.uniform(0.1, 0.9, M)) + 0.03 * rng.standard_normal((M, n))


def controls_at(system: ControlSystem, M: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((M, system.p))


def differences(f, z: np.ndarray) -> np.ndarray:
    """Central differences of a pointwise f along each coordinate of z (M, d): shape
    (M, out, d), the derivative axis last (as f_x[..., a, m] = d f_a / d x_m)."""
    columns = []
    for i in range(z.shape[-1]):
        e = np.zeros(z.shape[-1])
        e[i] = H
        columns.append((f(z + e) - f(z - e)) / (2 * H))
    return np.stack(columns, axis=-1)


def close(actual, expected, rtol=RTOL, scale=None):
    assert actual.shape == expected.shape
    scale = max(np.abs(expected).max(initial=0.0), 1e-300) if scale is None else scale
    assert np.abs(actual - expected).max(initial=0.0) <= rtol * scale


def test_every_system_class_is_exercised(loaded):
    """Each concrete ControlSystem in systems.py is reached by at least one case."""
    seen = set()
    for name, horizon, native in CASES.values():
        problem, model = loaded(name, native)
        seen |= _reached(control_system(model, problem.horizon if horizon is None
                                        else horizon))
    assert _system_classes() <= seen, f"not exercised: {_system_classes() - seen}"


def test_names_and_shapes(case):
    problem, model, system, _ = case
    assert system.n == model.n == problem.n and len(system.names) == system.p
    x = points(problem, system.n)
    u = controls_at(system, len(x))
    assert system.velocity(x, u).shape == (len(x), system.n)
    assert system.controls(x, system.velocity(x, u)).shape == (len(x), system.p)
    f, f_x, f_u = system.linearised(x, u)
    assert f.shape == (len(x), system.n)
    assert f_x.shape == (len(x), system.n, system.n)
    assert f_u.shape == (len(x), system.n, system.p)
    assert np.isfinite(f).all() and np.isfinite(f_x).all() and np.isfinite(f_u).all()


def test_one_point_is_a_batch_of_one(case):
    """The followed path's integration calls velocity at one point (a separate code path
    for the projected system): the same numbers as the batch's row."""
    problem, _, system, _ = case
    x = points(problem, system.n, seed=2)
    u = controls_at(system, len(x), seed=3)
    batch = system.velocity(x, u)
    for i in range(len(x)):
        close(np.asarray(system.velocity(x[i], u[i])), batch[i], rtol=EXACT)
        close(np.asarray(system.controls(x[i], batch[i])), system.controls(x, batch)[i],
              rtol=EXACT)


def test_linearised_against_differences(case):
    problem, _, system, _ = case
    x = points(problem, system.n, seed=4)
    u = controls_at(system, len(x), seed=5)
    f, f_x, f_u = system.linearised(x, u)
    close(f, system.velocity(x, u), rtol=EXACT)
    close(f_x, differences(lambda y: system.velocity(y, u), x))
    close(f_u, differences(lambda w: system.velocity(x, w), u))


def test_controls_invert_velocity(case):
    problem, _, system, _ = case
    x = points(problem, system.n, seed=6)
    u = controls_at(system, len(x), seed=7)
    xdot = system.velocity(x, u)
    back = system.controls(x, xdot)
    # the admissible part of u moves the robot as u does ...
    close(system.velocity(x, back), xdot, rtol=EXACT)
    # ... and its controls are itself
    close(system.controls(x, system.velocity(x, back)), back, rtol=EXACT)
    if not system.projected:  # fields of full rank (and drift): every u is admissible
        close(back, u, rtol=EXACT)
    else:  # u = P u: the projector is idempotent and removes the inadmissible part
        assert np.abs(back - u).max() > 1e-3


@pytest.mark.parametrize("name", [name for name in sorted(CASES) if CASES[name][1]])
def test_over_a_horizon_time_is_scaled(loaded, name):
    """dx/ds = T f(x, u) in s = t/T: the controls of a velocity in s are those of v_s / T."""
    problem, model, system, horizon = case_of(loaded, name)
    assert horizon != 1.0
    base = control_system(model, 1.0)
    x = points(problem, system.n, seed=8)
    u = controls_at(system, len(x), seed=9)
    close(system.velocity(x, u), horizon * base.velocity(x, u), rtol=EXACT)
    v_s = system.velocity(x, u)
    close(system.controls(x, v_s), base.controls(x, v_s / horizon), rtol=EXACT)


def test_the_contract_catches_a_wrong_jacobian(loaded):
    """A system whose f_x misses the drift's part fails the differences' check."""
    problem, model = loaded("double_integrator", True)
    good = control_system(model)

    class DriftForgotten(type(good)):
        def linearised(self, x, u):
            f, f_x, f_u = super().linearised(x, u)
            (_, df0), moving = self.model.drift(x, order=1)
            f_x[..., moving] -= np.swapaxes(df0, -1, -2)
            return f, f_x, f_u

    with pytest.raises(AssertionError):
        test_linearised_against_differences((problem, model, DriftForgotten(model), 1.0))
