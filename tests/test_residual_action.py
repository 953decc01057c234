"""The affine GHF's action of a robot with its dynamics as a sum of squares (issue 33):
L = |r|^2 with r = (sqrt(k) (q_t - T v), T L_W^T rnea(q, v, v_t / T))
(:meth:`backends.pinocchio.dynamic.DynamicsModel.action_residuals`), and the descent on it
(:mod:`solvers.residual_action`, ``solver.descent: true``).

Checked against independent facts: |r|^2 is the Lagrangian of :class:`lagrangian.Drifted`
(the metric and the drift from ``crba`` and ``aba``, another route through Pinocchio); r's
Jacobians and the curvature are differences of r; the descent's gradient and Hessian are
differences of its action; a swing-up descended lands, its stored torques replayed by
``aba`` in the tests' own RK4 steps (:func:`helpers.aba_replayed_end`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from motionsketch_cli import load_problem, solve
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.load import compile_problem
from motionsketch_cli.solvers.descent import assemble
from motionsketch_cli.solvers.residual_action import residual_action, residual_action_jet

from .helpers import assert_residual_jets, chain_urdf, replayed_miss, swing_up

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

K, T = 50.0, 2.0


def chain(tmp_path, links: int, descent: bool = False):
    (tmp_path / "chain.urdf").write_text(chain_urdf(links))
    text = swing_up(links)
    if descent:
        text = text.replace("points: 200}", "points: 200, descent: true}")
    (tmp_path / "swing.yaml").write_text(text)
    problem = load_problem(tmp_path / "swing.yaml")
    return problem, compile_problem(problem)


def lagrangian(model, x, p):
    return (model.action_residuals(x, p, K, T, 0)[0] ** 2).sum(-1)


def test_the_residuals_square_to_the_drifted_lagrangian(tmp_path):
    _, model = chain(tmp_path, 3)
    rng = np.random.default_rng(1)
    x, p = rng.normal(size=(5, model.n)), rng.normal(size=(5, model.n))
    G = model.full_metric(x, K, 0)[0]
    w = p - T * model.drift(x, 0)[0][0]
    drifted = np.einsum("za,zab,zb->z", w, G, w)
    assert np.allclose(lagrangian(model, x, p), drifted, rtol=1e-12, atol=0)


def test_the_residuals_jets_are_their_differences(tmp_path):
    _, model = chain(tmp_path, 3)
    n = model.n
    rng = np.random.default_rng(2)
    x, p = rng.normal(size=(4, n)), rng.normal(size=(4, n))
    # the curvature by one-sided differences of exact first derivatives (step 1e-7)
    C_xx = assert_residual_jets(model, x, p, K, T, first=1e-6, second=1e-5)[3]
    assert np.abs(C_xx - np.swapaxes(C_xx, 1, 2)).max() == 0.0


@pytest.mark.parametrize("rule", ["midpoint", "hermite"])
def test_the_descents_jet_is_its_actions_differences(tmp_path, rule):
    _, model = chain(tmp_path, 2)
    rng = np.random.default_rng(3)
    v = rng.normal(size=(6, model.n))
    E, grad, segments, mass = residual_action_jet(model, v, K, T, rule)
    assert E == pytest.approx(residual_action(model, v, K, T, rule), rel=1e-14)
    eps = 1e-6
    flat = v.ravel()

    def action_at(y):
        return residual_action(model, y.reshape(v.shape), K, T, rule)

    def grad_at(y):
        return residual_action_jet(model, y.reshape(v.shape), K, T, rule)[1].ravel()

    fd = np.array([(action_at(flat + eps * e) - action_at(flat - eps * e)) / (2 * eps)
                   for e in np.eye(flat.size)])
    assert np.abs(fd - grad.ravel()).max() <= 1e-6 * np.abs(grad).max()
    H = np.array([(grad_at(flat + eps * e) - grad_at(flat - eps * e)) / (2 * eps)
                  for e in np.eye(flat.size)]).T
    diagonal, coupling = assemble(segments)
    n = model.n
    for i in range(len(v)):
        block = H[i * n:(i + 1) * n, i * n:(i + 1) * n]
        assert np.abs(block - diagonal[i]).max() <= 1e-5 * np.abs(H).max()
        if i + 1 < len(v):
            block = H[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n]
            assert np.abs(block - coupling[i]).max() <= 1e-5 * np.abs(H).max()
    # the flow's mass: h (G(m_(i-1)) + G(m_i)) / 2 with G = r_p^T r_p, symmetric definite
    assert np.all(np.linalg.eigvalsh(mass) > 0)


def gauss_times(nodes: int, points: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre's points and weights on each of the nodes - 1 equal segments of
    [0, 1], flat: a rule that sees the jumps of a Hermite path's q_tt at its nodes."""
    s, w = np.polynomial.legendre.leggauss(points)
    h = 1.0 / (nodes - 1)
    starts = np.arange(nodes - 1)[:, None] * h
    return (starts + 0.5 * h * (s + 1.0)).ravel(), np.tile(0.5 * h * w, nodes - 1)


def effort_along(model, q, qd, qdd, weights):
    """int |tau|^2 dt of the motion (q, qd, qdd) at a rule's points with ``weights``
    (seconds), tau from Pinocchio's rnea point by point."""
    import pinocchio as pin

    robot, data = model.kinematics.model, model.kinematics.data
    tau = np.array([pin.rnea(robot, data, a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    return float(weights @ (tau**2).sum(axis=1))


def test_the_hermite_paths_action_is_the_effort_of_its_torques(tmp_path):
    """On the Hermite path of a curve's points the first rows of the residual vanish (the
    velocities are the coordinates' derivative: the action is the same at every k), and the
    action is T times the effort int |tau|^2 dt of the path's own torques (rnea along it at
    20 Gauss points a segment); its rate is the path's derivative."""
    from motionsketch_cli.solvers.hermite_action import hermite_action, hermite_path

    _, model = chain(tmp_path, 2)
    rng = np.random.default_rng(4)
    v = np.cumsum(rng.normal(scale=0.1, size=(9, model.n)), axis=0)
    E = hermite_action(model, v, K, T)
    assert hermite_action(model, v, 1e6, T) == pytest.approx(E, rel=1e-12)
    t, weights = gauss_times(9)
    x, x_t = hermite_path(v, t, T, rate=True)
    assert E / T == pytest.approx(
        effort_along(model, x[:, :2], x[:, 2:], x_t[:, 2:] / T, T * weights), rel=1e-6)
    assert np.array_equal(hermite_path(v, np.linspace(0.0, 1.0, 9), T), v)
    t = np.linspace(0.0, 1.0, 20001)
    x, x_t = hermite_path(v, t, T, rate=True)
    inside = np.abs(t * 8 - np.round(t * 8)) > 1e-2  # q_tt jumps at the nodes
    fd = np.gradient(x, t, axis=0)
    assert np.abs(fd - x_t)[inside].max() < 1e-5 * np.abs(x_t).max()


def test_the_midpoint_rules_whip_is_no_motion_the_hermite_paths_minimum_is(tmp_path):
    """PHLAME's three-link swing-up (issue 33) descended: the midpoint rule's minimum on 100
    points has an action (over T) of 25.7, where the motion its points describe (their cubic
    spline) needs an effort of 5835 -- a one-interval whip, C v v cancelling M a at the
    midpoint; the Hermite path's minimum on 41 nodes is the effort of its own torques."""
    from scipy.interpolate import CubicSpline

    from motionsketch_cli.solvers.descent import descend
    from motionsketch_cli.solvers.hermite_action import hermite_path

    problem, model = chain(tmp_path, 3)
    ratios = {}
    for N, rule in ((100, "midpoint"), (41, "hermite")):
        v0 = problem.sketch(np.linspace(0.0, 1.0, N))
        v0[0], v0[-1] = problem.start, problem.goal
        down = descend(model, v0, 300.0, horizon=T, rule=rule)
        assert down.converged, down.message
        t, weights = gauss_times(N)
        if rule == "hermite":
            x, x_t = hermite_path(down.v, t, T, rate=True)
            motion = (x[:, :3], x[:, 3:], x_t[:, 3:] / T)
        else:
            spline = CubicSpline(np.linspace(0.0, T, N), down.v[:, :3],
                                 bc_type=((1, down.v[0, 3:]), (1, down.v[-1, 3:])))
            motion = tuple(spline(t * T, order) for order in range(3))
        ratios[rule] = effort_along(model, *motion, T * weights) / (down.energy / T)
    assert ratios["midpoint"] > 10.0 and ratios["hermite"] == pytest.approx(1.0, rel=1e-2)


def test_a_swing_up_descended_lands_and_its_torques_replay_to_the_goal(tmp_path):
    problem, _ = chain(tmp_path, 1, descent=True)
    solution = solve(problem)
    assert solution.status == "finished", solution.message
    assert solution.steady.descent and solution.steady.converged
    # the descent's minimum is where Newton on R = 0 (the Drifted residual, on the grid's
    # points) converges: a zero of the steady GHF's equation on the grid
    assert "Newton converged" in solution.message, solution.message
    assert replayed_miss(tmp_path, problem, solution) < 1e-7


def test_the_descent_and_the_warm_up_reach_the_same_plan(tmp_path):
    """Two routes to the steady GHF of the single swing-up: the descent on the action's
    squares, and the warm-up flow with Newton on R = 0: the same plan and effort."""
    problem, _ = chain(tmp_path, 1, descent=True)
    descended = solve(problem)
    plain, _ = chain(tmp_path, 1, descent=False)
    warmed = solve(plain)
    assert descended.status == warmed.status == "finished"
    assert np.abs(descended.path - warmed.path).max() < 1e-6
    assert descended.corrected.errors.energy == pytest.approx(
        warmed.corrected.errors.energy, rel=1e-6)


@pytest.mark.slow
def test_the_two_link_swing_up_descended_at_a_large_k_lands(tmp_path):
    """At k = 1e4 the double pendulum's descended plan lands where the followed path is
    fine enough (the automatic landing on up to 12800 points): the stored torques replayed
    by ``aba`` end at the goal."""
    (tmp_path / "chain.urdf").write_text(chain_urdf(2))
    text = swing_up(2).replace("points: 200}", "points: 200, descent: true, warm_k: 10000}")
    (tmp_path / "swing.yaml").write_text(text + "metric: {k: 10000}\n")
    problem = load_problem(tmp_path / "swing.yaml")
    solution = solve(problem)
    assert solution.status == "finished", solution.message
    assert solution.steady.descent
    assert replayed_miss(tmp_path, problem, solution) < 1e-6


@pytest.mark.parametrize("name", ["planar_quadrotor", "cart_pole", "double_pendulum"])
def test_a_symbolic_drift_models_residuals_are_its_lagrangians_squares(problems_dir, name):
    """:func:`model.residuals.energy_residuals` (the default of every energy-form model with
    drift): |r|^2 is :class:`lagrangian.Drifted`'s L, its gradient and Hessian L's
    differences."""
    model = compile_problem(load_problem(problems_dir / f"{name}.yaml"))
    n = model.n
    rng = np.random.default_rng(4)
    x, p = 0.5 * rng.normal(size=(3, n)), rng.normal(size=(3, n))
    G = model.full_metric(x, K, 0)[0]
    (f,), _ = model.drift(x, 0)
    w = p - T * f
    assert np.allclose(lagrangian(model, x, p), np.einsum("za,zab,zb->z", w, G, w),
                       rtol=1e-12, atol=0)
    assert_residual_jets(model, x, p, K, T, first=1e-7, second=1e-7)


def limited_swing(tmp_path, speed: float, descent: bool):
    """The single swing-up with its URDF's velocity limit at ``speed`` (rad/s): the free
    optimum's followed path peaks at 6.47 rad/s."""
    (tmp_path / "chain.urdf").write_text(
        chain_urdf(1).replace('velocity="1000"', f'velocity="{speed:g}"'))
    text = swing_up(1)
    if descent:
        text = text.replace("points: 200}", "points: 200, descent: true}")
    (tmp_path / "swing.yaml").write_text(text)
    return solve(load_problem(tmp_path / "swing.yaml"))


@pytest.mark.parametrize("descent", [False, True])
def test_the_landing_keeps_a_dynamics_path_within_its_velocity_limits(tmp_path, descent):
    """Both routes' landings hold the grid path's states within the URDF's 5 rad/s (the
    least-change steps within limits, :mod:`controls.bounded`), where the free optimum's
    followed path peaks at 6.47 rad/s: finished, the stored torques replayed by ``aba``
    within 5 rad/s to the solve's tolerance and landed, at an effort above the free one's."""
    solution = limited_swing(tmp_path, 5.0, descent=descent)
    assert solution.status == "finished", solution.message
    speed = np.abs(solution.corrected.followed[:, 1]).max()
    assert 5.0 - 1e-3 < speed <= 5.0 + 1e-6
    assert solution.limit_excess <= 1e-6
    problem = load_problem(tmp_path / "swing.yaml")
    assert replayed_miss(tmp_path, problem, solution) < 1e-6
    assert solution.corrected.errors.energy > 6.647
    if descent:  # the descent's points in the box of positions and velocities
        assert np.abs(solution.path[:, 1]).max() <= 5.0 - 1e-3 + 1e-12
        assert "on a bound" in solution.message


def test_a_dynamics_paths_velocity_beyond_the_urdfs_limit_is_not_a_success(tmp_path):
    """Without the landing, the warm-up route's GHF controls are delivered: their path
    leaves the limit, out_of_limits (the route alone, without its fallback)."""
    (tmp_path / "chain.urdf").write_text(
        chain_urdf(1).replace('velocity="1000"', 'velocity="5"'))
    (tmp_path / "swing.yaml").write_text(swing_up(1).replace(
        "points: 200}", "points: 200, correct: false, descent: false, fallback: false}"))
    solution = solve(load_problem(tmp_path / "swing.yaml"))
    speed = np.abs(solution.controls.followed[:, 1]).max()
    assert speed > 5.5
    assert solution.limit_excess == pytest.approx(speed - 5.0, rel=1e-9)
    assert solution.status == "out_of_limits", solution.message
    assert "beyond a joint's limits" in solution.message


def test_a_robots_default_is_the_descent_with_the_warm_up_route_as_its_fallback(
        tmp_path, monkeypatch):
    """In free space a robot with its dynamics is solved by the descent first (the single
    swing-up: finished by it); where the descent's solve does not finish, by the warm-up
    route, whose curves alone reach the result file (``solver.fallback``)."""
    from motionsketch_cli import pipeline

    problem, _ = chain(tmp_path, 1)
    assert problem.solver.descent and problem.solver.fallback
    direct = solve(problem)
    assert direct.status == "finished" and direct.steady.descent and not direct.fallback

    real = pipeline._solved

    def descent_misses(problem, settings, *args):  # the descent's path counted as a miss
        out = real(problem, settings, *args)
        if settings.steady.descent:
            out = dataclasses.replace(out, settings=dataclasses.replace(
                out.settings, tolerance=1e-300))
        return out

    monkeypatch.setattr(pipeline, "_solved", descent_misses)
    curves = []
    fallen = solve(problem, on_snapshot=lambda s, v: curves.append(s))
    assert fallen.status == "finished" and not fallen.steady.descent
    assert fallen.message.startswith("by the warm-up route: the descent ended missed")
    assert "the descent on the Hermite path ended missed" in fallen.message
    assert fallen.wall_time_s > fallen.fallback_time_s > 0  # both routes' time
    warm = []
    solve(dataclasses.replace(problem, solver=problem.solver.replace(descent=False)),
          on_snapshot=lambda s, v: warm.append(s))
    assert curves == warm  # the warm-up route's curves only
    assert replayed_miss(tmp_path, problem, fallen) < 1e-6


def test_where_the_midpoint_rules_descent_misses_the_hermite_paths_is_delivered(
        tmp_path, monkeypatch):
    """The first fallback of a mechanical system's descent is the descent on the Hermite
    path (:data:`pipeline.FALLBACKS`): delivered where it finishes, before the warm-up
    route, both descents' time counted."""
    from motionsketch_cli import pipeline

    problem, _ = chain(tmp_path, 1)
    real, rules = pipeline._solved, []

    def midpoint_misses(problem, settings, *args):
        rule = args[4] if len(args) > 4 else "midpoint"
        rules.append((settings.steady.descent, rule))
        out = real(problem, settings, *args)
        if rule == "midpoint":
            out = dataclasses.replace(out, settings=dataclasses.replace(
                out.settings, tolerance=1e-300))
        return out

    monkeypatch.setattr(pipeline, "_solved", midpoint_misses)
    two = solve(problem)
    assert rules == [(True, "midpoint"), (True, "hermite")]
    assert two.status == "finished" and two.steady.descent
    assert two.steady.nodes is not None and len(two.steady.nodes) == 41
    # its descent is timed once, as the warm-up's (no Newton follows on the Hermite path)
    assert two.steady.wall_time_s == 0.0 < two.flow.wall_time_s == two.steady.warm_wall_time_s
    import h5py

    from motionsketch_cli import write_result
    from motionsketch_cli.solvers.hermite_action import hermite_path

    with h5py.File(write_result(tmp_path / "hermite.h5", two)) as f:  # the nodes are the plan
        t, nodes, path = f["hermite/t"][()], f["hermite/v"][()], f["path"][()]
        assert t[0] == 0.0 and t[-1] == pytest.approx(problem.horizon)
        grid = f["t"][()] / problem.horizon
    assert np.abs(hermite_path(nodes, grid, problem.horizon) - path).max() < 1e-12
    assert two.message.startswith("by the descent on the Hermite path: the descent ended "
                                  "missed")
    assert two.wall_time_s > two.fallback_time_s > 0
    assert replayed_miss(tmp_path, problem, two) < 1e-6


def test_where_no_route_finishes_the_closest_to_the_goal_is_delivered(tmp_path, monkeypatch):
    """Every route of the fallback counted as a miss (a tolerance of 1e-300): the one whose
    delivered path ends closest to the goal is delivered, its status and its curves, every
    route's time counted."""
    from motionsketch_cli import pipeline

    problem, _ = chain(tmp_path, 1)
    real, runs = pipeline._solved, []

    def all_miss(problem, settings, *args):
        out = real(problem, settings, *args)
        out = dataclasses.replace(out, settings=dataclasses.replace(out.settings,
                                                                    tolerance=1e-300))
        runs.append(out)
        return out

    monkeypatch.setattr(pipeline, "_solved", all_miss)
    closest = solve(problem)
    assert len(runs) == 3 and all(run.status == "missed" for run in runs)
    misses = [run.delivered.errors.final_state_error for run in runs]
    assert closest.status == "missed"
    assert closest.delivered.errors.final_state_error == min(misses)
    assert "delivered, the closest to the goal" in closest.message
    assert closest.wall_time_s == pytest.approx(sum(run.wall_time_s for run in runs))


@pytest.mark.slow
def test_a_three_link_swing_up_lands_by_the_hermite_path_and_multiple_shooting(tmp_path):
    """PHLAME's three-link swing-up by the defaults: the midpoint rule's plan misses, the
    Hermite path's lands -- the landing's Gramian steps stall on the chaotic chain, its steps
    by multiple shooting land (:mod:`controls.shooting`) -- and its stored torques replayed
    by ``aba`` end at the goal."""
    problem, _ = chain(tmp_path, 3)
    solution = solve(problem)
    assert solution.status == "finished", solution.message
    assert solution.message.startswith("by the descent on the Hermite path")
    assert "by multiple shooting" in solution.correction.message
    assert replayed_miss(tmp_path, problem, solution) < 1e-5


def test_a_fallback_interrupted_delivers_the_descents_plan_as_interrupted(tmp_path,
                                                                          monkeypatch):
    from motionsketch_cli import pipeline

    problem, _ = chain(tmp_path, 1)
    real = pipeline._solved

    def routes(problem, settings, *args):  # the descent misses; the warm-up is stopped
        out = real(problem, settings, *args)
        if settings.steady.descent:
            return dataclasses.replace(out, settings=dataclasses.replace(
                out.settings, tolerance=1e-300))
        return dataclasses.replace(out, interrupted="interrupted (SIGTERM)")

    monkeypatch.setattr(pipeline, "_solved", routes)
    cut = solve(problem)
    assert cut.status == "interrupted" and cut.steady.descent
    assert "warm-up route ran as the descent's fallback" in cut.message
