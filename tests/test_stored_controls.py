"""What a result file stores replays to what it claims (issue 30): its controls, rebuilt from
the file alone (``knots_t``, ``knots_u`` and their interpolation, :func:`io.store.
stored_control`), integrated from the start by this file's own fixed-step RK4, end where
``errors_corrected/final_state_error`` says and follow ``corrected/x``; and the clearance
of the delivered path is measured between its grid points, not only at them.

Expected values: the integration here (classical RK4, 8 steps per knot interval of a
spline, where it is a cubic, or 4000 steps for a polynomial) against the file's numbers;
a disc placed by construction between two grid points of a path, whose true clearance is
minus its radius.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.controls.knots import dense_times
from motionsketch_cli.io.store import stored_control
from motionsketch_cli.status import Status
from motionsketch_cli.systems import control_system

from .conftest import PROBLEMS, SHIPPED_FILES

#: The inner loop replays one problem of each kind (driftless, holonomic, robot, drift,
#: Chebyshev and differences); the slow run every shipped one.
QUICK = ("double_integrator", "panda_plane", "unicycle_obstacle")
NAMES = [name if name in QUICK else pytest.param(name, marks=pytest.mark.slow)
         for name in sorted(p.stem for p in SHIPPED_FILES)]
#: RK4 steps per knot interval of a spline control, and in all for a polynomial one.
SUBSTEPS, POLYNOMIAL_STEPS = 8, 4000


def rk4(velocity, times: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Classical RK4 through ``times`` (ascending), the states there, shape (len, n)."""
    out = np.empty((len(times), len(x0)))
    out[0] = x = np.asarray(x0, dtype=float)
    for j, (a, b) in enumerate(zip(times[:-1], times[1:], strict=True), start=1):
        h = b - a
        k1 = velocity(a, x)
        k2 = velocity(a + h / 2, x + h / 2 * k1)
        k3 = velocity(a + h / 2, x + h / 2 * k2)
        k4 = velocity(b, x + h * k3)
        out[j] = x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def replayed(f: h5py.File, model, group: str) -> tuple[np.ndarray, np.ndarray]:
    """(the states at the file's t, the end state): the file's controls of ``group``
    integrated from the file's start in the physical time t in [0, T]."""
    control = stored_control(f, group)
    assert control is not None, f"{group}: no knots stored"
    knots = f[f"{group}/knots_t"][()]
    t = f["t"][()]
    if f[f"{group}/knots_u"].attrs["interpolation"] == "cubic_spline":
        fine = (knots[:-1, None] + np.diff(knots)[:, None]
                * np.arange(SUBSTEPS)[None, :] / SUBSTEPS).ravel()
    else:
        fine = np.linspace(0.0, t[-1], POLYNOMIAL_STEPS + 1)[:-1]
    times = np.union1d(np.append(fine, t[-1]), t)  # every stored t is a step's end
    system = control_system(model)  # in the physical time: no horizon factor

    def velocity(s: float, x: np.ndarray) -> np.ndarray:
        return system.velocity(x, np.asarray(control(s), dtype=float))

    x = rk4(velocity, times, f["path"][0])
    return x[np.searchsorted(times, t)], x[-1]


@pytest.fixture(scope="module")
def results(tmp_path_factory, model):
    """Each shipped problem solved as its file says and written, once a module."""
    folder = tmp_path_factory.mktemp("replay")
    written = {}

    def get(name: str):
        if name not in written:
            problem, built = model(name)
            solution = solve(problem, model=built)
            written[name] = (write_result(folder / f"{name}.h5", solution), built)
        return written[name]

    return get


@pytest.mark.parametrize("name", NAMES)
def test_the_stored_landed_controls_replay_to_the_stored_error(results, name):
    path, built = results(name)
    with h5py.File(path) as f:
        goal = f["path"][-1]
        claimed = f["errors_corrected/final_state_error"][()]
        x, end = replayed(f, built, "corrected")
        scale = max(1.0, float(np.abs(f["corrected/x"][()]).max()))
        np.testing.assert_allclose(x, f["corrected/x"][()], rtol=0, atol=1e-6 * scale)
        error = float(np.linalg.norm(end - goal))
        assert abs(error - claimed) <= 1e-7 * scale, (error, claimed)
        assert f["solver/final_state_error"][()] == claimed
        assert error <= f["solver/tolerance"][()]


@pytest.mark.parametrize("name", NAMES)
def test_the_stored_ghf_controls_replay_to_the_followed_path(results, name):
    """The GHF controls of an unstable system end far from the goal (the cart-pole's 7.7):
    their replay must end where followed/x does, relative to the path's size."""
    path, built = results(name)
    with h5py.File(path) as f:
        x, _ = replayed(f, built, "controls")
        followed = f["followed/x"][()]
        scale = max(1.0, float(np.abs(followed).max()))
        np.testing.assert_allclose(x, followed, rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize("name", QUICK)
def test_the_landed_tables_plan_numbers_are_the_plans_measured_again(results, name):
    """The landed controls' table takes its plan's numbers (length, admissibility, the
    plan's constraint, clearance and limits) from the GHF controls' table of the same plan:
    they are those measured on the stored plan afresh, every other number its own."""
    from motionsketch_cli.controls.table import PLAN_FIELDS, error_table

    path, built = results(name)
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    with h5py.File(path) as f:
        t = f["t"][()] / problem.horizon
        fresh = error_table(built, t, f["path"][()], f["corrected/x"][()],
                            f["corrected/u"][()], k=f["solver/k"][()], goal=f["path"][-1],
                            obstacles=problem.obstacles, horizon=problem.horizon)
        stored = f["errors_corrected"]
        for key in PLAN_FIELDS:
            value = getattr(fresh, key)
            if value is None:
                assert key not in stored
            else:
                assert stored[key][()] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        assert stored["energy"][()] == pytest.approx(fresh.energy, rel=1e-12)


@pytest.mark.slow
def test_the_double_pendulums_landed_controls_are_stored_on_the_landing_grid(results):
    """It lands on 3200 points (solver.landing_points) and reports on 600: the knots are
    the 3200 the spline was integrated through, not the 600 values on t."""
    path, _ = results("double_pendulum")
    with h5py.File(path) as f:
        assert f["corrected/u"].shape[0] == 600
        assert f["corrected/knots_u"].shape[0] == 3200
        assert f["corrected/knots_u"].attrs["interpolation"] == "cubic_spline"


# ------------------------------------------------------------------ clearance between points


UNICYCLE = """\
name: unicycle_between
state: [x, y, theta]
vector_fields:
  v: [cos(theta), sin(theta), 0]
  w: [0, 0, 1]
metric:
  k: 1000
  barrier: {{c: 0, p: 2}}
{obstacles}
start: {{x: 0, y: 0, theta: 0}}
goal: {{x: 2, y: 0, theta: 0}}
sketch:
  y: 0.7*sin(pi*t)
  theta: sin(2*pi*t)
solver: {{method: steady, points: 30}}
"""


def test_a_disc_between_two_grid_points_is_seen(tmp_path):
    """A disc centred on the delivered path half-way between two of its 30 grid points,
    its radius 0.9 of the distance to the nearer point: no grid point is inside it, the
    path passes through its centre (clearance = -radius).  The barrier is off (c = 0) so
    the plan is the same with and without the disc."""
    free = tmp_path / "free.yaml"
    free.write_text(UNICYCLE.format(obstacles=""))
    s = solve(load_problem(free))
    assert s.status is Status.FINISHED
    x, t = s.corrected.followed, s.corrected.t
    j = 12
    # the true midpoint: the landed controls integrated to it
    mid = 0.5 * (t[j] + t[j + 1])
    from motionsketch_cli.controls.follow import follow

    control = s.corrected.knots.control()
    times = np.array([0.0, mid])
    centre = follow(control_system(s.model), times, control, x[0])[0][-1, :2]
    radius = 0.9 * np.linalg.norm(x[:, :2] - centre, axis=1).min()
    assert radius > 0.01
    disc = (f"obstacles:\n  - {{type: circle, coords: [x, y], center: [{float(centre[0])!r}, "
            f"{float(centre[1])!r}], radius: {float(radius)!r}}}")
    hit = tmp_path / "hit.yaml"
    hit.write_text(UNICYCLE.format(obstacles=disc))
    s2 = solve(load_problem(hit))
    np.testing.assert_allclose(s2.corrected.followed, x, atol=1e-9)  # the same plan
    grid = np.linalg.norm(x[:, :2] - centre, axis=1).min() - radius
    assert grid > 0  # at the grid points alone the path keeps clear
    assert s2.corrected.errors.min_clearance == pytest.approx(-radius, abs=1e-3 * radius)
    assert s2.status is Status.COLLIDES
    assert "into an obstacle" in s2.message


def test_the_dense_times_hold_the_grid_and_enough_points_between():
    t = np.linspace(0, 1, 30)
    dense = dense_times(t)
    assert np.isin(t, dense).all() and np.all(np.diff(dense) > 0)
    assert len(dense) >= 4096 and len(dense) >= 16 * 29
    t = np.linspace(0, 1, 1001)
    assert len(dense_times(t)) == 16 * 1000 + 1


def test_a_sphere_between_two_grid_points_of_a_robots_tool_path_is_seen(tmp_path):
    """The frame obstacles alike: panda_obstacle on 30 points with its barrier off, the
    sphere moved onto the tool's path half-way between two grid points (radius 0.9 of the
    distance to the nearer one): the tool's positions at the grid points keep clear, the
    tool passes through the sphere's centre (clearance -radius), and the solve collides."""
    pytest.importorskip("pinocchio")
    text = (PROBLEMS / "panda_obstacle.yaml").read_text()
    text = text.replace("metric: {k: 1.0e4}", "metric: {k: 1.0e4, barrier: {c: 0, p: 2}}")
    text = text.replace("solver: {points: 100, method: steady}",
                        "solver: {points: 30, method: steady}")
    path = tmp_path / "panda.yaml"
    path.write_text(text)
    problem = load_problem(path)
    s = solve(problem)
    c = s.corrected
    tip = problem.system.kinematics.frames
    j = 14
    mid = 0.5 * (c.t[j] + c.t[j + 1])
    from motionsketch_cli.controls.follow import follow

    x_mid = follow(control_system(s.model), np.array([0.0, mid]), c.knots.control(),
                   c.followed[0])[0][-1]
    centre = tip(x_mid[None], ("panda_hand_tcp",))["panda_hand_tcp"][0][0]
    grid = tip(c.followed, ("panda_hand_tcp",))["panda_hand_tcp"][0]
    radius = 0.9 * np.linalg.norm(grid - centre, axis=1).min()
    assert radius > 1e-3
    moved = text.replace("center: [0.3347, 0.1517, 0.48688], radius: 0.008, margin: 0.002",
                         f"center: [{', '.join(repr(float(v)) for v in centre)}], "
                         f"radius: {float(radius)!r}, margin: 0")
    assert moved != text
    path.write_text(moved)
    s2 = solve(load_problem(path))
    np.testing.assert_allclose(s2.corrected.followed, c.followed, atol=1e-9)
    assert s2.corrected.errors.min_clearance == pytest.approx(-radius, abs=2e-3 * radius)
    assert s2.status is Status.COLLIDES
