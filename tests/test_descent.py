"""The descent on the discrete action (``solver.descent``, :mod:`solvers.descent`): the GHF's
implicit steps in s kept where the action falls, then Newton on R = 0.

Checked against independent facts: the action's gradient and Hessian are its differences;
every kept step lowers the action and keeps the points out of the obstacles; the descent's
minimum is a consistent discretisation of the geodesic (its distance to the solution of
R = 0 on the same points falls like h^2); after the polish it is the plan the steady solve
finds without it, to Newton's tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli import load_problem, solve
from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.lagrangian import lagrangian_for
from motionsketch_cli.solvers.descent import action, action_jet, assemble, convexified, descend
from motionsketch_cli.solvers.steady import solve_steady
from motionsketch_cli.spec.obstacles import min_clearance

from .helpers import (
    CLEAR_POST,
    build,
    cli,
    fd_jacobian,
    perturbed,
    sketch_on,
)


def _hessian(diagonal: np.ndarray, coupling: np.ndarray) -> np.ndarray:
    """The whole symmetric block-tridiagonal matrix from its blocks."""
    N, n, _ = diagonal.shape
    H = np.zeros((N * n, N * n))
    for i in range(N):
        H[i * n:(i + 1) * n, i * n:(i + 1) * n] = diagonal[i]
    for i in range(N - 1):
        H[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n] = coupling[i]
        H[(i + 1) * n:(i + 2) * n, i * n:(i + 1) * n] = coupling[i].T
    return H


@pytest.mark.parametrize("name", ["two_link_vertical", "unicycle_obstacle", "panda_obstacle"])
def test_the_actions_gradient_and_hessian_are_its_differences(problems_dir, name):
    problem = load_problem(problems_dir / f"{name}.yaml")
    model = build(problem)
    N = 9
    v0 = sketch_on(problem, N)
    rng = np.random.default_rng(3)
    v = perturbed(problem, v0, 0.02 * rng.standard_normal(v0.shape))
    v[0], v[-1] = v0[0], v0[-1]
    k = problem.k
    E, grad, segments, mass = action_jet(model, v, k)
    diagonal, coupling = assemble(segments)
    assert E == pytest.approx(action(model, v, k), rel=1e-13)
    shape = v.shape

    def energy(y):
        return np.array([action(model, y.reshape(shape), k)])

    def gradient(y):
        return action_jet(model, y.reshape(shape), k)[1]

    y = v.ravel()
    fd_grad = fd_jacobian(energy, y, 1e-6).reshape(shape)
    assert np.abs(grad - fd_grad).max() <= 1e-6 * (1 + np.abs(grad).max())
    fd_hess = fd_jacobian(gradient, y, 1e-6)
    H = _hessian(diagonal, coupling)
    assert np.abs(H - H.T).max() <= 1e-9 * np.abs(H).max()
    assert np.abs(H - fd_hess).max() <= 1e-5 * (1 + np.abs(H).max())
    # the convexified segments: positive semi-definite, equal where a segment already is
    plus = convexified(segments)
    assert np.linalg.eigvalsh(plus).min() >= -1e-10 * np.abs(segments).max()
    w, V = np.linalg.eigh(segments)  # their negative eigenvalues set to 0
    assert np.abs(plus - (V * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)).max() \
        <= 1e-12 * np.abs(segments).max()
    definite = np.linalg.eigvalsh(segments).min(axis=1) >= 0
    assert np.allclose(plus[definite], segments[definite], rtol=1e-10,
                       atol=1e-10 * np.abs(segments).max())
    # the mass is the metric's, h (G(m_(i-1)) + G(m_i)) / 2 at the interior points
    G = model.full_metric(0.5 * (v[1:] + v[:-1]), k)[0]
    h = 1.0 / (N - 1)
    assert mass[1:-1] == pytest.approx(0.5 * h * (G[:-1] + G[1:]), rel=1e-14)


def test_every_kept_step_lowers_the_action_and_keeps_the_points_clear(problems_dir):
    problem = load_problem(problems_dir / "unicycle_obstacle.yaml")
    model = build(problem)
    down = descend(model, sketch_on(problem, 100), problem.k)
    assert down.converged, down.message
    assert down.kept == len(down.s) - 1 == len(down.curves) - 1 == len(down.energies) - 1
    fall = np.diff(down.energies)
    # the last step, below the tolerance, is kept where the action holds to rounding
    assert np.all(fall[:-1] < 0) and fall[-1] <= 1e-12 * down.energy
    assert np.all(np.diff(down.s) > 0)
    for curve in down.curves:
        assert min_clearance(problem.obstacles, curve).min() > 0
    assert down.energy == pytest.approx(action(model, down.v, problem.k), rel=1e-14)


def test_the_descents_minimum_is_the_geodesic_to_second_order(problems_dir):
    # grad E_h = 0 and R = 0 are two second-order discretisations of the same geodesic: on the
    # same points their solutions differ by O(h^2) (measured: 6.2e-5, 1.5e-5, 3.8e-6)
    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    model = build(problem)
    lagrangian = lagrangian_for(model, problem.horizon)
    gaps = []
    for N in (50, 100, 200):
        down = descend(model, sketch_on(problem, N), problem.k, xtol=1e-12)
        newton = solve_steady(model, down.v, k=problem.k, lagrangian=lagrangian,
                              grid=Grid(N, problem.start, problem.goal))
        assert newton.iterations <= 4  # from the descent's minimum: in Newton's basin
        assert down.converged and newton.converged
        gaps.append(np.abs(down.v - newton.v).max())
    ratios = np.array(gaps[:-1]) / np.array(gaps[1:])
    assert ((ratios > 3.2) & (ratios < 4.8)).all(), gaps


def test_with_the_descent_the_steady_solve_finds_the_same_plan(problems_dir, tmp_path,
                                                               capsys):
    from motionsketch_cli import read_result, write_result

    problem = load_problem(problems_dir / "unicycle_obstacle.yaml")
    model = build(problem)
    plain = solve(problem, model=model, method="steady", discretisation="differences")
    problem_descent = load_problem(problems_dir / "unicycle_obstacle.yaml")
    text = problem_descent.text.replace("  points: 250\n",
                                        "  points: 250\n  descent: true\n  method: steady\n"
                                        "  discretisation: differences\n")
    (tmp_path / "descent.yaml").write_text(text)
    down = solve(load_problem(tmp_path / "descent.yaml"), model=model)
    assert plain.status == down.status == "finished", (plain.message, down.message)
    assert down.steady.descent and not plain.steady.descent
    assert np.abs(down.path - plain.path).max() < 1e-8
    # the descent's kept curves are the flow's history, from the sketch, the action falling
    assert down.flow.v[0] == pytest.approx(sketch_on(problem, 250), abs=1e-12)
    assert down.flow.s[-1] > 1.0 and "descent" in down.flow.message
    out = write_result(tmp_path / "descent.h5", down)
    stored = read_result(out)
    assert stored.solver["descent"] and stored.solver["steps"] == down.steady.warm_steps
    code, report, _ = cli(capsys, "report", out)
    assert code == 0 and "descent to s = " in report and "implicit steps" in report


@pytest.mark.parametrize("name", ["planar_quadrotor", "cart_pole", "double_integrator"])
def test_a_system_with_drift_descends_to_the_warm_ups_plan(problems_dir, tmp_path, name):
    """The descent on the affine GHF's action as a sum of squares (:mod:`model.residuals`)
    and the shipped warm-up with Newton: two routes to the same zero of R on the points."""
    text = (problems_dir / f"{name}.yaml").read_text()
    assert "solver:" in text and "chebyshev" not in text
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace("solver:", "solver:\n  descent: true", 1))
    descended, warmed = solve(load_problem(path)), solve(load_problem(problems_dir /
                                                                      f"{name}.yaml"))
    assert descended.status == warmed.status == "finished", descended.message
    assert descended.steady.descent and "Newton converged" in descended.message
    assert np.abs(descended.path - warmed.path).max() < 1e-6
    assert descended.corrected.errors.energy == pytest.approx(
        warmed.corrected.errors.energy, rel=1e-6)
    assert descended.corrected.errors.final_state_error < 1e-8


def test_where_newton_fails_from_it_the_plan_is_the_descents_minimum(problems_dir,
                                                                      monkeypatch):
    import dataclasses

    from motionsketch_cli.solvers import descended as descended_module

    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    model = build(problem)
    sketch = sketch_on(problem, 100)
    real = descended_module.solve_steady

    def failing(*args, **kwargs):  # Newton's polish as it ends near an obstacle
        return dataclasses.replace(real(*args, **kwargs), converged=False,
                                   message="Newton did not converge (forced)")

    monkeypatch.setattr(descended_module, "solve_steady", failing)
    result = descended_module.solve_descended(model, sketch, k=problem.k, k_start=30.0)
    assert result.converged and result.k_reached == problem.k and result.descent
    assert "the plan is the descent's minimum" in result.message
    # it is the minimum at k: the descent from the sketch at k itself ends on it
    direct = descend(model, sketch, problem.k, xtol=1e-12)
    assert np.abs(result.v - direct.v).max() < 1e-6
    # and it is the geodesic of R = 0 to the discretisations' O(h^2) (1.5e-5 at 100 points)
    newton = real(model, result.v, k=problem.k, grid=Grid(100, problem.start, problem.goal))
    assert newton.converged and np.abs(newton.v - result.v).max() < 1e-4
    assert result.residual < 1.0  # the flow's speed there: O(h^2), not zero


def test_with_bounds_the_descent_ends_on_the_least_action_within_them(problems_dir):
    # the vertical arm's geodesic bounded below its own range in one state: the descent ends
    # on the bounded minimum (projected Newton's KKT conditions), not beyond
    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    model = build(problem)
    k = problem.k
    free = descend(model, sketch_on(problem, 60), k, xtol=1e-12)
    ends, inside = free.v[[0, -1]], free.v[1:-1]
    beyond = np.maximum(inside.max(axis=0) - ends.max(axis=0), ends.min(axis=0)
                        - inside.min(axis=0))
    j = int(np.argmax(beyond))  # the state whose path leaves its ends' range the most
    assert beyond[j] > 1e-2
    lower = np.full(problem.n, -np.inf)
    upper = np.full(problem.n, np.inf)
    ends, inside = ends[:, j], inside[:, j]
    # the bound cuts the free minimum's excursion beyond its ends in half
    if inside.max() > ends.max():
        upper[j] = ends.max() + 0.5 * (inside.max() - ends.max())
    else:
        lower[j] = ends.min() - 0.5 * (ends.min() - inside.min())
    assert not ((free.v[1:-1] >= lower) & (free.v[1:-1] <= upper)).all()
    bounded = descend(model, sketch_on(problem, 60), k, xtol=1e-12, bounds=(lower, upper))
    assert bounded.converged and bounded.held > 0, bounded.message
    w = bounded.v[1:-1]
    assert ((w >= lower) & (w <= upper)).all()
    assert np.all(np.diff(bounded.energies)[:-1] < 0)
    assert bounded.energy > free.energy  # a bound costs action
    grad = action_jet(model, bounded.v, k)[1][1:-1]
    on = (w <= lower) | (w >= upper)
    # KKT: where free the gradient vanishes, where held it pushes out of the box
    assert np.abs(grad[~on]).max() <= 1e-7 * np.abs(grad).max() + 1e-9
    assert (np.where(w[on] >= upper[np.nonzero(on)[1]], -1, 1) * grad[on] > 0).all()


def test_coarse_first_the_descent_ends_on_the_same_minimum(problems_dir):
    from motionsketch_cli.solvers.descent import COARSE_POINTS, descend_coarse, descend_finer

    def descend_coarse_first(model, v0, k):  # the coarse descent, then the fine from it
        return descend_finer(model, descend_coarse(model, v0, k), v0, k)

    problem = load_problem(problems_dir / "unicycle_obstacle.yaml")
    model = build(problem)
    sketch = sketch_on(problem, 250)
    direct = descend(model, sketch, problem.k, xtol=1e-12)
    staged = descend_coarse_first(model, sketch, problem.k)
    assert direct.converged and staged.converged, staged.message
    assert f"on {COARSE_POINTS} points, then 250" in staged.message
    assert np.abs(staged.v - direct.v).max() < 1e-6  # both stop at a step of 1e-7
    assert staged.energy == pytest.approx(direct.energy, rel=1e-10)
    # its history: the sketch, the coarse curves prolonged, then the fine ones, s increasing
    assert len(staged.s) == len(staged.curves) == staged.kept + 1
    assert (staged.curves[0] == sketch).all() and np.all(np.diff(staged.s) > 0)
    assert staged.curves.shape[1:] == sketch.shape
    small = sketch_on(problem, 2 * COARSE_POINTS - 1)  # too few points to go coarse first
    assert "then" not in descend_coarse_first(model, small, problem.k).message


def test_newton_from_the_coarse_minimums_spline_ends_on_the_fine_routes_zero(problems_dir,
                                                                            monkeypatch):
    # on 250 points Newton on R = 0 starts from the coarse minimum prolonged, without the
    # descent on the 250 points; where that is not kept (here forced: its plan "outside the
    # bounds") the fine descent runs first, as before: both routes end on the same zero of R
    from motionsketch_cli.solvers import descended as descended_module
    from motionsketch_cli.solvers import descent as descent_module

    problem = load_problem(problems_dir / "unicycle_obstacle.yaml")
    model = build(problem)
    sketch = sketch_on(problem, 250)
    fine_steps = []
    real_descend = descent_module.descend

    def counted(model, v0, k, **options):
        result = real_descend(model, v0, k, **options)
        fine_steps.append(len(v0))
        return result

    monkeypatch.setattr(descent_module, "descend", counted)
    quick = descended_module.solve_descended(model, sketch, k=problem.k)
    assert quick.converged and "on 250 points from its spline" in quick.message, quick.message
    assert fine_steps == [descent_module.COARSE_POINTS]  # no descent on the 250 points
    assert len(quick.warm_s) == len(quick.warm_v) and quick.warm_v.shape[1:] == sketch.shape
    assert (quick.warm_v[0] == sketch).all() and np.all(np.diff(quick.warm_s) > 0)
    fine_steps.clear()
    monkeypatch.setattr(descended_module, "_within", lambda v, bounds: False)
    fine = descended_module.solve_descended(model, sketch, k=problem.k)
    assert fine.converged and "points, then 250" in fine.message, fine.message
    assert "spline, not kept: it left the joint limits" in fine.message  # and said so
    assert fine_steps == [descent_module.COARSE_POINTS, 250]
    assert np.abs(quick.v - fine.v).max() < 1e-9 * (1 + np.abs(fine.v).max())


def test_a_conformal_metrics_action_is_taken_from_its_factor_alone(monkeypatch):
    # a robot in joint space among shapes: G = beta I, so the action's jets come from beta's
    # jet; the same numbers as through the metric's (n, n, n, n) jet
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.solvers import descent as descent_module

    problem = problem_from_text(CLEAR_POST, "post.yaml")
    model = build(problem)
    v = sketch_on(problem, 40)
    assert descent_module._conformal(model) and model.has_barrier
    fast = action_jet(model, v, problem.k), action(model, v, problem.k)
    monkeypatch.setattr(descent_module, "_conformal", lambda model: False)
    slow = action_jet(model, v, problem.k), action(model, v, problem.k)
    for a, b in zip((*fast[0], fast[1]), (*slow[0], slow[1]), strict=True):
        assert np.allclose(a, b, rtol=1e-13, atol=1e-13 * np.abs(b).max())
    # its segments' structure (K22 a multiple of I, K12 of rank one) gives the convexified
    # segments from eigenproblems of n + 1: the 2n x 2n projection's numbers
    segments = fast[0][2]
    assert descent_module._rank_one_parts(segments) is not None
    w, V = np.linalg.eigh(segments)
    full = (V * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)
    assert (w.min(axis=1) < 0).any()  # something to project
    assert np.abs(convexified(segments) - full).max() <= 1e-12 * np.abs(segments).max()


def test_a_step_refused_again_at_nearly_its_length_shrinks_ds_sixteen_fold(problems_dir,
                                                                          monkeypatch):
    """ds shrinks 4x after a refusal, 16x where the refused step is nearly as long as the
    one refused before it (UNDAMPED: the damping 2 M / ds does not act yet), and grows 4x
    after a kept step."""
    from motionsketch_cli.solvers import descent as module

    problem = load_problem(problems_dir / "unicycle_obstacle.yaml")
    model = build(problem)
    real, tried = module._damped_step, []

    def recording(segments, mass, grad, ds, held):
        tried.append(ds)
        step = real(segments, mass, grad, ds, held)
        # the first three far too long, and as long whatever ds: refused, undamped
        return np.full_like(step, 1e3) if len(tried) <= 3 else step

    monkeypatch.setattr(module, "_damped_step", recording)
    down = descend(model, sketch_on(problem, 60), problem.k, max_steps=6)
    ds0, g = module.DS0, module.GROWTH
    assert tried[:4] == pytest.approx([ds0, ds0 / g, ds0 / g**3, ds0 / g**5])  # 4, 16, 16
    assert tried[4] == pytest.approx(tried[3] * g) and down.kept >= 1
