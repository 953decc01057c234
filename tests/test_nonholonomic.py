"""Non-holonomic systems, obstacles, stationary sketches and Chow's condition (issue 3)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import sympy as sp
from typer.testing import CliRunner

from motionsketch_cli import compile_problem, problem_from_text, solve
from motionsketch_cli.backends.symbolic.geometry import build_geometry, lie_bracket
from motionsketch_cli.cli.app import app
from motionsketch_cli.errors import ControllabilityError, GeometryError, ProblemValueError
from motionsketch_cli.status import exit_code

UNICYCLE = """\
name: unicycle
state: [x, y, theta]
vector_fields:
  v: [cos(theta), sin(theta), 0]
  w: [0, 0, 1]
metric: {k: 300}
start: {x: 0, y: 0, theta: 0}
goal: {x: 0, y: 1, theta: 0}
solver: {points: 120, s_max: 10, snapshots: 11}
"""
#: The unicycle's final-state error falls like 1/k, about 5/k (5e-3 at k = 1000): at the k of
#: UNICYCLE that is 1.7e-2.
UNICYCLE_ERROR = 2.5e-2


def test_unicycle_bracket_is_the_sideways_direction():
    x, y, th = sp.symbols("x y theta")
    v = sp.Matrix([sp.cos(th), sp.sin(th), 0])
    w = sp.Matrix([0, 0, 1])
    assert lie_bracket(v, w, (x, y, th)) == sp.Matrix([sp.sin(th), -sp.cos(th), 0])


def test_fields_only_give_the_no_slip_covector():
    unicycle = problem_from_text(UNICYCLE)
    geo = build_geometry(unicycle.system, unicycle)
    x, y, th = geo.x
    assert geo.Fc.shape == (3, 1)
    # F_c spans the orthogonal complement of the fields: a multiple of (-sin, cos, 0)
    assert sp.simplify(geo.Fc[:, 0].cross(sp.Matrix([-sp.sin(th), sp.cos(th), 0]))) == \
        sp.zeros(3, 1)


@pytest.mark.slow
def test_covectors_only_give_the_fields_and_the_same_plan():
    text = UNICYCLE.replace(
        "vector_fields:\n  v: [cos(theta), sin(theta), 0]\n  w: [0, 0, 1]\n",
        "constraints:\n  nonholonomic:\n    - [-sin(theta), cos(theta), 0]\n",
    ) + "sketch: {theta: 0.5*sin(pi*t)}\n"
    # the seed form derives the fields from the covector ...
    problem = problem_from_text(text.replace("{k: 300}", "{k: 300, form: seed}"))
    geo = build_geometry(problem.system, problem)
    assert geo.Ff.shape == (3, 2)
    assert sp.simplify(geo.Ff.T * geo.Fc) == sp.zeros(2, 1)
    solution = solve(problem)
    assert solution.status == "finished"
    assert solution.controls.errors.final_state_error < UNICYCLE_ERROR
    # ... the default, the projector form, needs none: its controls are P(v) v_t
    projected = solve(problem_from_text(text))
    assert projected.problem.form == "projector" and projected.status == "finished"
    assert projected.system.names == ("x", "y", "theta")
    assert projected.controls.errors.final_state_error < UNICYCLE_ERROR


def test_energy_metric_measures_control_energy():
    """v = F_c a + F_f u  =>  v^T G v = k |a|^2 + |u|^2 for G = F^-T D F^-1."""
    problem = problem_from_text(UNICYCLE.replace("{k: 300}", "{k: 7, form: energy}"))
    compiled = compile_problem(problem)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, 3))
    coef = rng.normal(size=(20, 3))
    v = np.einsum("...ij,...j->...i", compiled.F(x), coef)
    G = compiled.G(x, 7.0)
    expected = 7 * coef[:, 0] ** 2 + coef[:, 1] ** 2 + coef[:, 2] ** 2
    np.testing.assert_allclose(np.einsum("...i,...ij,...j->...", v, G, v), expected, rtol=1e-10)


@pytest.mark.parametrize("method", ["flow", "steady"])
def test_a_straight_line_parallel_park_is_stationary_for_both_methods(method):
    stuck = solve(problem_from_text(UNICYCLE), method=method)
    assert stuck.status == "stationary"
    assert "perturb" in stuck.message
    assert np.abs(stuck.controls.u).max() < 1e-12  # what a silent solver would have returned


@pytest.mark.slow
def test_straight_line_parallel_park_is_reported_stationary_then_perturbed():
    problem = problem_from_text(UNICYCLE)
    stuck = solve(problem)
    assert stuck.status == "stationary"
    moved = solve(problem_from_text(UNICYCLE + "sketch: {perturb: 0.1}\n"))
    assert moved.status == "finished"
    assert moved.controls.errors.final_state_error < UNICYCLE_ERROR
    v0 = moved.flow.v[0]
    t = moved.flow.t
    np.testing.assert_allclose(v0[:, 2], 0.1 * np.sin(3 * np.pi * t), atol=1e-12)


def test_stationary_solve_exits_1_and_still_writes(tmp_path):
    path = tmp_path / "line.yaml"
    path.write_text(UNICYCLE)
    out = tmp_path / "line.h5"
    result = CliRunner().invoke(app, ["solve", str(path), "-o", str(out), "-q"])
    assert result.exit_code == 1
    assert "stationary point" in result.stderr and "perturb" in result.stderr
    assert out.exists()


PLANAR = """\
name: planar
state: [x, y, z]
vector_fields:
  a: [1, 0, 0]
  b: [0, 1, 0]
start: [0, 0, 0]
goal: [1, 1, 1]
solver: {points: 30, s_max: 0.1, snapshots: 2}
"""


def test_not_controllable_is_refused_unless_forced(tmp_path):
    problem = problem_from_text(PLANAR, "planar.yaml")
    with pytest.raises(ControllabilityError) as info:
        solve(problem)
    text = str(info.value)
    assert "rank 2 < 3" in text and "depth 3" in text and "t = 0" in text and "--force" in text
    assert solve(problem, force=True).flow.status in ("finished", "stationary")

    path = tmp_path / "planar.yaml"
    path.write_text(PLANAR)
    runner = CliRunner()
    refused = runner.invoke(app, ["solve", str(path), "-o", str(tmp_path / "o.h5")])
    assert refused.exit_code == 2 and not (tmp_path / "o.h5").exists()
    assert refused.stderr.startswith(f"{path}:3: `vector_fields`: Chow's condition fails")
    check = runner.invoke(app, ["check", str(path), "--depth", "2"])
    assert check.exit_code == 1 and "up to depth 2 reach rank 2 < 3" in check.stdout
    forced = runner.invoke(app, ["solve", str(path), "-o", str(tmp_path / "o.h5"), "--force",
                                 "-q"])
    assert forced.exit_code in (0, 1) and (tmp_path / "o.h5").exists()


def test_parallel_fields_are_refused():
    with pytest.raises(GeometryError, match="linearly dependent"):
        compile_problem(problem_from_text(PLANAR.replace("b: [0, 1, 0]", "b: [2, 0, 0]")))


@pytest.mark.slow
def test_chow_depths(problems_dir):
    runner = CliRunner()
    for name, depth in (("unicycle_parallel_park", 1), ("brockett", 1), ("car_parking", 2),
                        ("two_link_benchmark", 0)):
        result = runner.invoke(app, ["check", str(problems_dir / f"{name}.yaml")])
        assert result.exit_code == 0, result.output
        assert f"at depth {depth} at all" in result.stdout.replace("\n", " "), name


# --------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("old", "new", "error", "field", "words"),
    [
        ("  w: [0, 0, 1]\n", "  w: [0, 0, 1]\nconstraints: {nonholonomic: [[1, 0]]}\n",
         ProblemValueError, "constraints.nonholonomic[0]", "expected 3 entries"),
        ("  w: [0, 0, 1]\n", "  w: [0, 0, 1]\nobstacles:\n  - {type: circle, coords: [x, q], "
         "center: [0, 0], radius: 1}\n", ProblemValueError, "obstacles[0].coords[1]",
         "`q` is not a state"),
        ("  w: [0, 0, 1]\n", "  w: [0, 0, 1]\nobstacles:\n  - {type: circle, coords: [x, y], "
         "center: [0, 1.1], radius: 0.2}\n", ProblemValueError, "obstacles[0]",
         "`goal` lies inside"),
        ("  w: [0, 0, 1]\n", "  w: [0, 0, 1]\nobstacles:\n  - {type: box, coords: [x, y], "
         "lower: [-0.1, 0.4], upper: [0.1, 0.6]}\n", ProblemValueError, "sketch",
         "enters `obstacles[0]`"),
        ("  w: [0, 0, 1]\n", "  w: [0, 0, 1]\nobstacles:\n  - {type: blob, coords: [x, y]}\n",
         ProblemValueError, "obstacles[0].type", "circle, sphere, box"),
        ("  v: [cos(theta), sin(theta), 0]", "  v: [cos(theta), sin(theta), tan(theta)]",
         GeometryError, "vector_fields.v", "tan(theta) is undefined on the sketch at t=0.5"),
    ],
)
def test_bad_nonholonomic_input(old, new, error, field, words):
    text = UNICYCLE.replace(old, new)
    if "tan(theta)" in new:
        text += "sketch: {theta: pi/2*sin(pi*t)}\n"  # theta = pi/2 at t = 1/2
    assert text != UNICYCLE
    with pytest.raises(error) as info:
        compile_problem(problem_from_text(text, "u.yaml"))
    assert info.value.field == field, str(info.value)
    assert words in info.value.message, info.value.message
    assert "\n" not in str(info.value)


# --------------------------------------------------------------- shipped problems


@pytest.mark.slow
@pytest.mark.parametrize("name", ["unicycle_parallel_park", "brockett", "unicycle_obstacle",
                                  pytest.param("car_parking", marks=pytest.mark.slow)])
def test_shipped_nonholonomic_problems_land_within_1e_2(shipped, name):
    solution = shipped(name)
    assert solution.status == "finished", solution.message
    assert solution.controls.errors.final_state_error < 1e-2


@pytest.mark.parametrize("name", ["unicycle_parallel_park", "brockett", "unicycle_obstacle"])
def test_steady_lands_the_shipped_nonholonomic_problems_and_keeps_clear(shipped, name):
    solution = shipped(name, method="steady")
    assert solution.status == "finished" and solution.steady.converged, solution.message
    assert solution.controls.errors.final_state_error < 1e-2
    assert solution.corrected.errors.final_state_error < 1e-6
    # the obstacle: the plan and both followed paths stay outside the disc
    assert solution.controls.errors.min_clearance_planned > 0
    assert solution.controls.errors.min_clearance > 0
    assert solution.corrected.errors.min_clearance > 0


def test_brockett_energy_is_the_sub_riemannian_optimum(shipped):
    # minimal energy from 0 to (0, 0, z) over t in [0, 1] is 2 pi |z| (circles in x1-x2)
    energy = shipped("brockett").controls.errors.energy
    assert abs(energy - 2 * np.pi) < 0.02 * 2 * np.pi


@pytest.mark.slow
def test_obstacle_is_avoided_only_with_the_barrier(shipped, problems_dir):
    solution = shipped("unicycle_obstacle")
    assert solution.controls.errors.min_clearance > 0
    assert solution.controls.errors.min_clearance_planned > 0
    text = (problems_dir / "unicycle_obstacle.yaml").read_text()
    bare = solve(problem_from_text(text.replace("c: 1, p: 2", "c: 0, p: 2")))
    assert bare.controls.errors.min_clearance < 0  # straight through the disc
    # finished, but no safe plan: the solve says so (status and message, exit code 1)
    assert bare.status == "collides" and "into an obstacle" in bare.message
    assert exit_code(bare.status) == 1


def test_a_colliding_solve_exits_1_with_one_line_and_keeps_its_result(problems_dir, tmp_path):
    text = (problems_dir / "unicycle_obstacle.yaml").read_text().replace("c: 1, p: 2",
                                                                         "c: 0, p: 2")
    (tmp_path / "bare.yaml").write_text(text)
    out = tmp_path / "bare.h5"
    result = CliRunner().invoke(app, ["solve", str(tmp_path / "bare.yaml"), "-o", str(out),
                                      "-q"])
    assert result.exit_code == 1
    assert "the path enters an obstacle (collides)" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    with h5py.File(out) as f:
        assert f["solver/status"][()].decode() == "collides"


def test_plot_draws_obstacles(shipped, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from motionsketch_cli import read_result, write_result
    from motionsketch_cli.cli.plot import _draw_obstacle, plot_result

    out = write_result(tmp_path / "o.h5", shipped("unicycle_obstacle"))
    stored = read_result(out)
    assert len(stored.obstacles) == 1 and stored.obstacles[0].radius == 0.3
    fig, ax = plt.subplots()
    _draw_obstacle(ax, stored.obstacles[0], 0, 1)
    assert len(ax.patches) == 2  # the disc and its margin
    _draw_obstacle(ax, stored.obstacles[0], 0, 2)  # x-theta panel: not drawn
    assert len(ax.patches) == 2
    plt.close(fig)
    assert plot_result(stored, tmp_path / "o.png").stat().st_size > 10_000
