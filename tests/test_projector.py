"""The basis-free metric G = k Q + P (issue 9): its jets, its invariance, its fast Lagrangian,
the projected control system, and the arm it exists for.

Expected values: finite differences of Q, the full-jet Riemannian Lagrangian of the same
metric, the definition of a projector, and the shipped three_link_rail, on which the seed
form with its derived basis fails while the projector form solves.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli import load_problem, problem_from_text, solve
from motionsketch_cli.controllability import controllability
from motionsketch_cli.lagrangian import (
    ProjectorRiemannian,
    Riemannian,
    covariant_jacobians,
    geodesic_force,
    lagrangian_for,
    residual,
)
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.projector import (
    POINTS_FIRST_MAX,
    _terms_points_first,
    _terms_points_last,
    geodesic_terms,
    gram_inverse,
    projector_jet,
    projector_metric,
)
from motionsketch_cli.systems import Projected, control_system

from .conftest import PROBLEMS
from .helpers import build, fd_jacobian

RNG = np.random.default_rng(11)


def random_jet(M, n, m, r):
    A = RNG.normal(size=(M, n, m))
    dA = RNG.normal(size=(M, r, n, m))
    ddA = RNG.normal(size=(M, r, r, n, m))
    return A, dA, ddA + np.swapaxes(ddA, 1, 2)


def test_q_is_the_orthogonal_projector_on_the_covectors():
    A, _, _ = random_jet(6, 5, 2, 1)
    (Q,) = projector_jet(A)
    np.testing.assert_allclose(Q @ Q, Q, atol=1e-13)
    np.testing.assert_allclose(Q, np.swapaxes(Q, -1, -2), atol=1e-14)
    np.testing.assert_allclose(Q @ A, A, atol=1e-13)
    np.testing.assert_allclose(np.trace(Q, axis1=-2, axis2=-1), 2.0, atol=1e-13)
    # only the span matters: equations rescaled and combined give the same Q
    T = RNG.normal(size=(6, 2, 2))
    np.testing.assert_allclose(projector_jet(A @ T)[0], Q, atol=1e-12)
    # cond G = k exactly
    G = projector_metric((Q,), 300.0)[0]
    np.testing.assert_allclose(np.linalg.cond(G), 300.0, rtol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_the_closed_form_gram_inverse(m):
    A = RNG.normal(size=(m + 2, m, 7))
    W = np.einsum("iab,icb->acb", A, A)
    expected = np.moveaxis(np.linalg.inv(np.moveaxis(W, -1, 0)), 0, -1)
    np.testing.assert_allclose(gram_inverse(W), expected, rtol=1e-10, atol=1e-12)


def test_projector_jet_against_finite_differences():
    # A(x) = a smooth matrix function of 3 states; its jet by differences of itself
    def A_of(x):
        a, b, c = np.moveaxis(x, -1, 0)
        return np.stack([np.stack([np.cos(a), b, np.ones_like(a)], -1),
                         np.stack([np.sin(a) * c, np.ones_like(a), b * b], -1),
                         np.stack([c, np.cos(b), a], -1),
                         np.stack([np.ones_like(a), a * c, np.sin(c)], -1)], -2)[..., :2]

    def along(f, x, eps=1e-5):
        return np.stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(3)], 1)

    x = RNG.normal(size=(5, 3))
    dA = along(A_of, x)
    ddA = along(lambda y: along(A_of, y), x)
    Q, dQ, ddQ = projector_jet(A_of(x), dA, ddA)
    scale = np.abs(dQ).max()
    assert np.abs(dQ - along(lambda y: projector_jet(A_of(y))[0], x)).max() < 1e-7 * scale
    dQ_of = lambda y: projector_jet(A_of(y), along(A_of, y))[1]  # noqa: E731
    assert np.abs(ddQ - along(dQ_of, x)).max() < 1e-5 * np.abs(ddQ).max()


@pytest.mark.parametrize(("n", "m", "r"), [(4, 3, 2), (5, 3, 3), (4, 1, 4), (6, 2, 3), (7, 4, 3)])
def test_the_contracted_terms_are_those_of_the_full_jet(n, m, r):
    M = 6
    active = np.sort(RNG.choice(n, r, replace=False))
    A, dA, ddA = random_jet(M, n, m, r)
    p, a = RNG.normal(size=(M, n)), RNG.normal(size=(M, n))
    G, dG, ddG = projector_metric(projector_jet(A, dA, ddA), 300.0)
    R, Rx, Rp = covariant_jacobians(G, dG, ddG, p, a, active)
    G1, b1 = projector_metric(projector_jet(A, dA), 300.0)[0], geodesic_force(dG, p, active)[0]
    for layout in (_terms_points_first, _terms_points_last):
        if layout is _terms_points_first:
            got = layout(A, dA, ddA, active, p, a, 300.0)
            split = layout(A, dA, None, active, p, None, 300.0)
        else:  # the points the last axis
            soa = [np.moveaxis(J, 0, -1) for J in (A, dA, ddA)]
            got = [np.moveaxis(v, -1, 0) for v in layout(*soa, active, p.T, a.T, 300.0)]
            split = [np.moveaxis(v, -1, 0)
                     for v in layout(*soa[:2], None, active, p.T, None, 300.0)]
        dGp = np.einsum("nmlj,nj->nml", dG, p)  # (d_m G) p, for the barrier's factor
        for want, value in zip((G, R, Rx, Rp, dGp, G1, b1), [*got, *split], strict=True):
            np.testing.assert_allclose(value, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


@pytest.mark.parametrize("M", [3, POINTS_FIRST_MAX + 1])
def test_both_layouts_serve_the_public_terms(M):
    # below the threshold the points-first matmuls, above it the points-last einsums
    n, m, r = 4, 3, 2
    active = np.array([1, 3])
    A, dA, ddA = random_jet(M, n, m, r)
    p, a = RNG.normal(size=(M, n)), RNG.normal(size=(M, n))
    G, dG, ddG = projector_metric(projector_jet(A, dA, ddA), 50.0)
    want = (G, *covariant_jacobians(G, dG, ddG, p, a, active))
    for value, expected in zip(geodesic_terms(A, dA, ddA, active, p, a, 50.0), want,
                               strict=True):
        np.testing.assert_allclose(value, expected, rtol=1e-10,
                                   atol=1e-10 * np.abs(expected).max())


def test_the_fast_lagrangian_is_the_riemannian_one_on_the_shipped_arm():
    problem = load_problem(PROBLEMS / "three_link_rail.yaml")
    model = build(problem)
    x = problem.sketch(np.linspace(0.05, 0.95, 9))
    p, a = RNG.normal(size=x.shape), RNG.normal(size=x.shape)
    fast, slow = ProjectorRiemannian(model), Riemannian(model)
    for got, want in zip(fast.linearise(x, p, a, 300.0), slow.linearise(x, p, a, 300.0),
                         strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    for got, want in zip(fast.flow_linearisation(x, p, 300.0),
                         slow.flow_linearisation(x, p, 300.0), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())


def _rail_near_an_obstacle():
    text = (PROBLEMS / "three_link_rail.yaml").read_text().replace(
        "\nmetric:\n", "\nobstacles:\n  - {type: circle, coords: [th1, th2], center: [0.6, "
        "0.5], radius: 0.2}\nmetric:\n")
    problem = problem_from_text(text, "rail_near_an_obstacle.yaml")
    return problem, build(problem)


@pytest.mark.parametrize("name", ["rail_near_an_obstacle", "panda_obstacle"])
def test_the_fast_lagrangian_carries_the_obstacle_barrier(name):
    # the barrier's factor on the projector terms (barrier_terms) against the generic path,
    # which applies it to G's whole jet (connection.conformal)
    if name == "panda_obstacle":
        problem = load_problem(PROBLEMS / "panda_obstacle.yaml")
        model = build(problem)
    else:
        problem, model = _rail_near_an_obstacle()
    assert model.has_barrier and isinstance(lagrangian_for(model), ProjectorRiemannian)
    x = problem.sketch(np.linspace(0.05, 0.95, 9))
    assert np.isfinite(model.barrier(x)[0]).all()  # the points are off the obstacle
    p, a = RNG.normal(size=x.shape), RNG.normal(size=x.shape)
    fast, slow = ProjectorRiemannian(model), Riemannian(model)
    k = 300.0
    pairs = [*zip(fast.linearise(x, p, a, k), slow.linearise(x, p, a, k), strict=True),
             *zip(fast.split(x, p, k), slow.split(x, p, k), strict=True),
             (fast.k_derivative(x, p, a), slow.k_derivative(x, p, a)),
             # where R = R_1 + (k - 1) T vanishes, T = -R_1 / (k - 1): R_1 is R at k = 1
             (fast.k_derivative_at_rest(x, p, a, k), -residual(slow, x, p, a, 1.0) / (k - 1))]
    for got, want in pairs:
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_the_projected_system_and_its_jacobian():
    problem = load_problem(PROBLEMS / "three_link_rail.yaml")
    model = build(problem)
    system = control_system(model)
    assert isinstance(system, Projected) and system.names == model.state_names
    x = problem.sketch(np.linspace(0.1, 0.9, 4))
    u = RNG.normal(size=x.shape)
    f, f_x, f_u = system.linearised(x, u)
    # the admissible velocity is tangent to every holonomic constraint
    A = model.frame(x)[0]
    assert np.abs(np.einsum("bim,bi->bm", A, f)).max() < 1e-12
    np.testing.assert_allclose(f, system.velocity(x, u), rtol=0, atol=0)
    for i in range(len(x)):
        J = fd_jacobian(lambda y, i=i: system.velocity(y[None], u[i:i + 1])[0], x[i])
        np.testing.assert_allclose(f_x[i], J, atol=1e-8)
    np.testing.assert_allclose(system.controls(x, f), f, atol=1e-12)  # P P = P
    # one point at a time (the followed path's integration): the same velocity
    for i in range(len(x)):
        np.testing.assert_allclose(system.velocity(x[i], u[i]), f[i], rtol=1e-12, atol=1e-14)


def test_the_projected_velocity_where_the_covectors_lose_rank_is_not_finite():
    # the integration of the controls then fails and says so; it must not raise
    class Lost(Model):  # a model whose three covectors vanish everywhere
        state_names, field_names, n, m, p, n_holonomic, form = (
            tuple("abcde"), (), 5, 3, 0, 3, "projector")

        def covectors(self, x, order=0):
            return (np.zeros(np.shape(x)[:-1] + (5, 3)),), np.arange(5)

        def frame(self, x, order=0):
            return self.covectors(x, order)[0]

        def metric(self, x, k, order=0):
            raise NotImplementedError

        def q(self, x):
            return np.zeros(np.shape(x)[:-1] + (3,))

        def brackets(self, x):
            return np.zeros(np.shape(x)[:-1] + (5, 0))

    system = Projected(Lost())
    with np.errstate(all="ignore"):
        assert not np.isfinite(system.velocity(np.zeros(5), np.ones(5))).any()
        assert not np.isfinite(system.velocity(np.zeros((2, 5)), np.ones((2, 5)))).all()


UNICYCLE_COVECTOR = """
state: [x, y, theta]
constraints:
  nonholonomic:
    - [-sin(theta), cos(theta), 0]
metric: {k: 1000}
start: {x: 0, y: 0, theta: 0}
goal: {x: 0, y: 1, theta: 0}
sketch: {theta: 0.5*sin(pi*t)}
solver: {points: 120}
"""


def test_chow_on_the_projector_columns():
    # no fields: the generators are the columns of P; the no-slip covector leaves rank 2,
    # their brackets (from P's exact jet) reach 3 at depth 1
    problem = problem_from_text(UNICYCLE_COVECTOR)
    model = build(problem)
    assert problem.form == "projector" and model.p == 0
    t = np.linspace(0, 1, 50)
    chow = controllability(model, control_system(model), problem.sketch(t), t)
    assert chow.controllable and chow.depth_reached == 1
    assert (chow.rank_by_depth[0] == 2).all()


@pytest.mark.slow
def test_a_projector_solve_of_a_nonholonomic_system_lands():
    solution = solve(problem_from_text(UNICYCLE_COVECTOR), method="steady")
    assert solution.status == "finished"
    assert solution.controls.errors.final_state_error < 2e-2
    assert solution.corrected.errors.final_state_error < 1e-6


@pytest.mark.slow
def test_the_warm_up_is_shorter_only_for_the_projector_form_on_holonomic_constraints():
    # one backward-Euler step fewer where no non-holonomic stationary curve is to be left
    # (HOLONOMIC_PROJECTOR_SOLVER, measured): the rail and the arms in the projector form; the
    # seed form, covectors without holonomic constraints and a file's own value keep theirs
    from motionsketch_cli.spec.solver import HOLONOMIC_PROJECTOR_SOLVER, SolverSettings

    short, usual = HOLONOMIC_PROJECTOR_SOLVER["warm_s"], SolverSettings().warm_s
    assert short < usual
    rail = (PROBLEMS / "three_link_rail.yaml").read_text()
    assert problem_from_text(rail).solver.warm_s == short
    vertical = (PROBLEMS / "two_link_vertical.yaml").read_text()
    assert problem_from_text(vertical).solver.warm_s == usual  # form: seed
    assert problem_from_text(vertical.replace("form: seed", "form: projector")
                             ).solver.warm_s == short
    assert problem_from_text(UNICYCLE_COVECTOR).solver.warm_s == usual
    own = UNICYCLE_COVECTOR.replace("{points: 120}", "{points: 120, warm_s: 0.3}")
    assert problem_from_text(own).solver.warm_s == 0.3
    assert problem_from_text(rail.replace("solver:\n", "solver:\n  warm_s: 0.3\n")
                             ).solver.warm_s == 0.3
    solution = solve(problem_from_text(rail), method="steady")
    assert solution.status == "finished" and solution.steady.warm_steps == 3


def test_the_warm_up_starts_longer_on_holonomic_constraints_away_from_obstacles(monkeypatch):
    # HOLONOMIC_PROJECTOR_SOLVER's first step 4e-3 (measured): three steps to s = 0.084
    # instead of four to 0.085, the same plan, one linearisation fewer
    from motionsketch_cli.discretise import residual as geodesic
    from motionsketch_cli.solvers.steady import DS0
    from motionsketch_cli.spec.solver import HOLONOMIC_PROJECTOR_SOLVER, SolverSettings

    assert SolverSettings().warm_ds0 == DS0 == 1e-3
    longer = HOLONOMIC_PROJECTOR_SOLVER["warm_ds0"]
    rail = (PROBLEMS / "three_link_rail.yaml").read_text()
    assert problem_from_text(rail).solver.warm_ds0 == longer
    near = rail.replace("solver:\n", "obstacles:\n  - {type: circle, coords: [x, y], "
                        "center: [0, 3], radius: 0.1}\nsolver:\n")
    assert problem_from_text(near).solver.warm_ds0 == DS0  # a barrier: the usual steps
    vertical = (PROBLEMS / "two_link_vertical.yaml").read_text()
    assert problem_from_text(vertical).solver.warm_ds0 == DS0  # form: seed
    assert problem_from_text(UNICYCLE_COVECTOR).solver.warm_ds0 == DS0
    usual = problem_from_text(rail.replace("solver:\n", "solver:\n  warm_ds0: 1.0e-3\n"))
    assert usual.solver.warm_ds0 == DS0  # a file's own value

    counted = []
    linearise = geodesic.CovariantSystem.linearise_blocks  # every evaluation of the terms

    def counting(self, *args, **kwargs):
        counted.append(1)
        return linearise(self, *args, **kwargs)

    monkeypatch.setattr(geodesic.CovariantSystem, "linearise_blocks", counting)
    runs = {}
    for name, problem in (("longer", problem_from_text(rail)), ("usual", usual)):
        counted.clear()
        runs[name] = solve(problem, method="steady"), len(counted)
    (a, lin_a), (b, lin_b) = runs["longer"], runs["usual"]
    assert a.status == b.status == "finished"
    assert (a.steady.warm_steps, b.steady.warm_steps) == (3, 4)
    assert lin_a == lin_b - 1, (lin_a, lin_b)  # measured 6 against 7
    assert a.steady.iterations == b.steady.iterations
    assert np.abs(a.path - b.path).max() < 1e-9


def test_a_rejected_warm_up_step_refactorises_without_evaluating_again(monkeypatch):
    # a step cut for moving the curve too far is retried at the same curve: the Jacobian's
    # blocks there are kept, only the shifted matrix is factorised again (the same steps)
    from motionsketch_cli.discretise import residual as geodesic
    from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
    from motionsketch_cli.lagrangian import lagrangian_for
    from motionsketch_cli.solvers import steady
    from motionsketch_cli.spec.settings import native_options

    problem = load_problem(PROBLEMS / "brockett.yaml")
    model = build(problem)
    grid = ChebyshevGrid(16, problem.start, problem.goal, native_options())
    system = geodesic.CovariantSystem(grid, lagrangian_for(model))
    y0 = problem.sketch(grid.t)[1:-1].ravel()
    calls = []
    fused = grid.linearise(system.lagrangian, y0, 30.0, 1.0) is not None  # one native call
    for name in ("linearise_blocks", "factorise"):
        method = getattr(geodesic.CovariantSystem, name)
        monkeypatch.setattr(geodesic.CovariantSystem, name,
                            lambda self, *a, _m=method, _n=name, **kw:
                            calls.append(_n) or _m(self, *a, **kw))
    y, times, curves, tried, ok = steady.pseudo_transient(system, y0.copy(), 30.0, s_end=0.1)
    accepted = len(times) - 1
    assert ok and tried > accepted  # measured: 7 tried, 6 accepted (one step cut)
    # an evaluation (with its factorisation) per accepted step, a factorisation alone per cut
    refactorised = calls.count("factorise") - (0 if fused else accepted)
    assert calls.count("linearise_blocks") == accepted and refactorised == tried - accepted
    # the same flow as evaluating again at every try
    monkeypatch.undo()
    again = y0.copy()
    for s_from, s_to in zip(times[:-1], times[1:], strict=True):
        R, lu = system.linearise(again, 30.0, shift=1.0 / (s_to - s_from))
        again = again + lu.solve(-R)
    assert np.abs(again - y).max() < 1e-12


# ------------------------------------------------------------- the arm it is for


@pytest.mark.slow
def test_three_link_rail_solves_with_the_defaults_and_not_with_the_seed_basis(model):
    path = PROBLEMS / "three_link_rail.yaml"
    problem, built = model("three_link_rail")
    assert problem.form == "projector"  # no fields, no form: the default
    solution = solve(problem, model=built)  # the shipped settings: the flow
    errors, landed = solution.controls.errors, solution.corrected.errors
    assert solution.status == "finished"
    assert errors.final_state_error <= 2e-2 and landed.final_state_error <= 1e-6
    assert landed.max_constraint_followed <= 1e-8
    # the first joint swings through pi/2, where the derived basis degenerates
    th1 = solution.path[:, 2]
    assert th1.min() < np.pi / 2 < th1.max()
    seed = problem_from_text(path.read_text().replace("  k: 300\n", "  k: 300\n  form: seed\n"),
                             str(path))
    for method in ("flow", "steady"):
        failed = solve(seed, method=method)
        assert failed.status != "finished"
        assert failed.controls.errors.final_state_error > 0.1


ARM = """
state: [x, y, {angles}]
constraints:
  holonomic:
    - {cosines} - x
    - {sines} - y
    - y - {rail}
start: {start}
goal: {goal}
solver: {{points: 200}}
"""


def arm_on_rail(start: list[float], swing: int, to: float) -> str:
    """An arm of unit links (angles ``start``) whose end effector stays on the line y = const
    through its start while joint ``swing`` goes to ``to``; the last joint takes what keeps
    the end effector on the line at the goal."""
    L = len(start)
    names = [f"th{i + 1}" for i in range(L)]
    goal = list(start)
    goal[swing] = to
    height = float(np.sum(np.sin(start)))
    last = height - float(np.sum(np.sin(goal[:-1])))
    assert abs(last) < 1, "choose a goal the last link can reach"
    goal[-1] = float(np.arcsin(last))

    def point(th: list[float]) -> str:
        values = [np.sum(np.cos(th)), np.sum(np.sin(th)), *th]
        return "[" + ", ".join(repr(float(v)) for v in values) + "]"

    return ARM.format(angles=", ".join(names),
                      cosines=" + ".join(f"cos({a})" for a in names),
                      sines=" + ".join(f"sin({a})" for a in names), rail=repr(height),
                      start=point(start), goal=point(goal))


@pytest.mark.parametrize(("start", "swing", "to"), [
    ([0.4, 0.9, -0.2], 1, 2.3),         # three links, the second through the vertical
    ([1.1, 0.2, -0.5, 0.4], 0, 2.0),    # four links, the first through the vertical
    ([0.9, 0.5, -0.6, 0.3], 2, 0.6),    # four links, the third through the horizontal
])
def test_other_arms_whose_joints_pass_such_angles_solve_with_the_defaults(start, swing, to):
    solution = solve(problem_from_text(arm_on_rail(start, swing, to)), method="steady")
    assert solution.status == "finished", solution.message
    assert solution.controls.errors.final_state_error <= 2e-2
    assert solution.corrected.errors.final_state_error <= 1e-6
    assert solution.corrected.errors.max_constraint_followed <= 1e-8
