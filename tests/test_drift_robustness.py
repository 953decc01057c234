"""Systems with drift that reach their goal where the first attempt does not, on PHLAME's
pendulum swing-ups (chains of unit links with unit masses at their middles, written here:
:func:`helpers.chain_urdf`; hanging to upright in T = 2 s at the default k = 300):

* the landing by continuation in the plan's defects (:func:`controls.landing._by_continuation`):
  the two-link chain's least-change landing from the plan leaves its linearisation's region
  (its residual 2.4e-3 -> 1.8 -> 4.4; the command ended `missed`, 11 from the goal); stages
  that keep a shrinking part of the defects land;
* the warm-up flow that goes on (:func:`solvers.steady.solve_steady_flowing_on`): the
  three-link chain's Newton fails from the flow at s = 10 and 20 and converges from 40;
* and the other way, no warm-up where Newton straight from the sketch converges and its
  first step landed there (an affine R: the double integrator).

The delivered torques are replayed by Pinocchio's ``aba`` in RK4 steps of the tests' own
(:func:`helpers.aba_replayed_end`), independently of the tool's numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from motionsketch_cli import load_problem, solve
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.controls import landing
from motionsketch_cli.lagrangian import lagrangian_for
from motionsketch_cli.solvers import steady

from .helpers import chain_urdf, replayed_miss, swing_up

needs_pinocchio = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")


def swing(tmp_path, links: int):
    """The swing-up by the warm-up route (``descent: false``; a robot's default is the descent
    first, whose fallbacks land these chains otherwise: tests/test_residual_action.py)."""
    (tmp_path / "chain.urdf").write_text(chain_urdf(links))
    (tmp_path / "swing.yaml").write_text(
        swing_up(links).replace("points: 200}", "points: 200, descent: false}"))
    return load_problem(tmp_path / "swing.yaml")


@pytest.mark.slow
@needs_pinocchio
def test_the_two_link_swing_up_lands_by_continuation_in_its_defects(tmp_path):
    problem = swing(tmp_path, 2)
    solution = solve(problem)
    assert solution.steady.converged, solution.message
    # the landing from the plan alone does not land: the continuation is what did
    first = landing._correct(solution.system, solution.flow.t, solution.controls.u,
                             start=problem.start, goal=problem.goal, v=solution.path,
                             objective="change", rcond=landing.FREE_RCOND, extrapolate=True)
    assert not first.converged and first.misses[-1] > 10 * first.misses[0]
    assert solution.status == "finished", solution.message
    assert "by continuation in the plan's defects" in solution.correction.message
    assert solution.corrected.errors.final_state_error < 1e-6
    # the pure GHF controls, open loop, end far away: an unstable system
    assert solution.controls.errors.final_state_error > 1.0
    assert replayed_miss(tmp_path, problem, solution) < 1e-6


@pytest.mark.slow
@needs_pinocchio
def test_the_three_link_swing_up_converges_once_the_flow_goes_on(tmp_path):
    problem = swing(tmp_path, 3)
    solution = solve(problem)
    assert solution.status == "finished", solution.message
    assert "the flow went on to s = " in solution.message
    # the history is one flow: its times increase through the tries, to s = 40
    s = solution.flow.s
    assert np.all(np.diff(s) > 0) and s[-1] > 39.0
    assert solution.flow.v.shape[0] == len(s)
    assert replayed_miss(tmp_path, problem, solution) < 1e-6


def test_flowing_on_joins_the_tries_into_one_history(monkeypatch):
    """The mechanics, on stand-ins of two failed tries and a converged one: each try starts
    from the last one's warm-up curve, flows as long as all before it, and the history is
    one flow, its times continued."""
    calls, shown = [], []

    def fake(model, v0, *, k, **options):
        calls.append((np.asarray(v0).copy(), options["warm_s"]))
        if options.get("progress") is not None:  # a try's warm-up, at its end
            options["progress"](options["warm_s"])
        index = len(calls)
        s = np.linspace(0.0, options["warm_s"], 3)
        v = np.stack([np.full((4, 2), 10.0 * index + j) for j in range(3)])
        return steady.SteadyResult(
            v=v[-1], converged=index == 3, iterations=5, k_reached=k if index == 3 else 0.0,
            stages=1, residual=0.0, message=f"try {index}", wall_time_s=1.0, warm_steps=2,
            warm_s=s, warm_v=v, warm_k=k, warm_wall_time_s=0.5)

    monkeypatch.setattr(steady, "solve_steady", fake)
    monkeypatch.setattr(steady, "_affine_zero", lambda *args: None)  # a nonlinear R
    v0 = np.zeros((4, 2))
    result = steady.solve_steady_flowing_on(None, v0, k=300.0, warm_s=10.0,
                                            progress=shown.append)
    assert [w for _, w in calls] == [10.0, 10.0, 20.0]  # as long again as it has flowed
    assert shown == [10.0, 20.0, 40.0]  # the bar counts the whole flow's time
    np.testing.assert_array_equal(calls[1][0], np.full((4, 2), 12.0))  # try 1's last curve
    np.testing.assert_array_equal(calls[2][0], np.full((4, 2), 22.0))
    assert result.converged and result.message.endswith("try 3")
    np.testing.assert_array_equal(result.warm_s, [0, 5, 10, 15, 20, 30, 40])
    assert result.warm_v.shape[0] == 7
    assert (result.iterations, result.warm_steps, result.stages) == (15, 6, 3)
    assert result.wall_time_s == 3.0 and result.warm_wall_time_s == 1.5
    # a try that stalled is not flowed on from, nor an interrupted one
    calls.clear()
    monkeypatch.setattr(steady, "solve_steady", lambda *a, **o: dataclasses.replace(
        fake(*a, **o), converged=False, warm_ok=False))
    assert not steady.solve_steady_flowing_on(None, v0, k=300.0, warm_s=10.0).converged
    assert len(calls) == 1


def test_an_affine_system_is_solved_by_newton_from_its_sketch():
    """The double integrator's R is affine (a linear system, a constant metric): Newton
    straight from the sketch converges in AT_ONCE iterations, and the warm-up is not run --
    the same plan as the warm-up's path to it gives (its recorded energy to 1e-10)."""
    import json

    from .conftest import PROBLEMS

    problem = load_problem(PROBLEMS / "double_integrator.yaml")
    solution = solve(problem)
    assert solution.status == "finished"
    assert solution.steady.message.startswith("Newton straight from the sketch")
    assert solution.steady.warm_steps == 0 and solution.steady.iterations <= steady.AT_ONCE
    recorded = json.loads((PROBLEMS.parent / "tests" / "data" / "reference_numbers.json")
                          .read_text())["double_integrator/steady"]["energy"]
    assert solution.controls.errors.energy == pytest.approx(recorded, rel=1e-10)
    # a nonlinear one is not: the quadrotor flows first, as before (Newton's second step from
    # its sketch is no rounding: a sketch near a saddle of the flow is not taken for an affine
    # system's)
    quadrotor = solve(load_problem(PROBLEMS / "planar_quadrotor.yaml"))
    assert quadrotor.steady.warm_steps > 0
    assert steady._affine_zero(quadrotor.model, quadrotor.flow.v[0], quadrotor.settings.k,
                               lagrangian_for(quadrotor.model, 2.0), None) is None
    zero = steady._affine_zero(solution.model, solution.flow.v[0], solution.settings.k,
                               lagrangian_for(solution.model, 1.0), None)
    np.testing.assert_allclose(zero, solution.path, rtol=0, atol=1e-9)
    # the history is the sketch alone: no flow ran
    np.testing.assert_array_equal(solution.flow.s, [0.0])
    sketch = problem.sketch(solution.flow.t)
    sketch[0], sketch[-1] = problem.start, problem.goal
    np.testing.assert_array_equal(solution.flow.v[0], sketch)


def quadrotor_hop(tmp_path, x: float, solver: str = "") -> object:
    """The shipped planar quadrotor sent ``x`` m sideways at the same height in its 2 s (the
    sketch a cosine blend), with the ``solver`` block's extra keys."""
    from .conftest import PROBLEMS

    text = (PROBLEMS / "planar_quadrotor.yaml").read_text()
    for old, new in (("goal: {x: 2, y: 1,", f"goal: {{x: {x}, y: 0,"),
                     ("x: 2*(1 - cos(pi*t/2))/2", f"x: {x}*(1 - cos(pi*t/2))/2"),
                     ("  y: (1 - cos(pi*t/2))/2", "  y: 0"),
                     ("x_dot: pi/2*sin(pi*t/2)", f"x_dot: {x}*pi/4*sin(pi*t/2)"),
                     ("y_dot: pi/4*sin(pi*t/2)", "y_dot: 0"),
                     ("points: 200", f"points: 200\n  {solver}" if solver else "points: 200")):
        assert old in text
        text = text.replace(old, new)
    (tmp_path / "hop.yaml").write_text(text)
    return load_problem(tmp_path / "hop.yaml")


def quadrotor_replayed_end(path, start: np.ndarray) -> np.ndarray:
    """x(T) of the quadrotor's stored landed thrusts (the result file ``path``) integrated
    by scipy's DOP853 from ``start``, its equations written out here (m = 1, l = 0.25,
    J = 0.05, g = 9.81: the shipped file's), on each knot interval."""
    import h5py
    from scipy.integrate import solve_ivp

    from motionsketch_cli.io.store import stored_control

    with h5py.File(path) as f:
        control = stored_control(f, "corrected")
        knots = f["corrected/knots_t"][()]

    def rhs(t, s):
        u1, u2 = control(t)
        thrust = u1 + u2
        return [s[3], s[4], s[5], -np.sin(s[2]) * thrust, np.cos(s[2]) * thrust - 9.81,
                0.25 / 0.05 * (u1 - u2)]

    state = np.array(start, dtype=float)
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        state = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return state


def test_where_the_warm_up_routes_newton_fails_the_descent_is_delivered(tmp_path):
    """The planar quadrotor sent 4 m sideways in 2 s: the warm-up route's Newton fails
    (alone, ``fallback: false``: newton_failed, its landed path's energy 156.8), and by
    default its fallback, the descent, finishes at 0.77 of that (CasADi + IPOPT on the same
    200 points: 119.02, scripts/bench_drift.py); its stored thrusts replayed end at the goal."""
    from motionsketch_cli import write_result

    alone = solve(quadrotor_hop(tmp_path, 4.0, "fallback: false"))
    assert alone.status == "newton_failed" and not alone.fallback
    problem = quadrotor_hop(tmp_path, 4.0)
    assert problem.solver.fallback and not problem.solver.descent  # the drift's defaults
    hop = solve(problem, model=alone.model)
    assert hop.status == "finished", hop.message
    assert hop.message.startswith("by the descent: the warm-up route ended newton_failed")
    assert hop.steady.descent and hop.wall_time_s > hop.fallback_time_s > 0
    assert hop.corrected.errors.energy < 0.8 * alone.corrected.errors.energy
    end = quadrotor_replayed_end(write_result(tmp_path / "hop.h5", hop), problem.start)
    assert np.linalg.norm(end - problem.goal) < 1e-6
