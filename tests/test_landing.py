"""Exact landing by Gauss-Newton on the end-point map (issue 4)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from motionsketch_cli.cli.app import app


def test_unicycle_lands_with_quadratic_convergence(shipped):
    # the RK4 landing on the points (differences); the landing on Chebyshev nodes has its own
    s = shipped("unicycle_parallel_park", method="steady", discretisation="differences")
    misses = s.correction.misses
    assert s.correction.converged and misses[-1] < 1e-12
    assert misses[1] < 0.05 * misses[0] and misses[2] < 1e-3 * misses[1]  # Newton-like
    # the landed controls, integrated independently (DOP853 through the cubic spline), land
    assert s.corrected.errors.final_state_error < 1e-8
    assert np.abs(s.corrected.followed - s.correction.x).max() < 1e-7  # grid path = real path
    assert s.correction.x[-1] == pytest.approx(s.problem.goal, abs=1e-12)


@pytest.mark.parametrize("name", ["unicycle_parallel_park", "two_link_vertical",
                                  "three_link_rail"])
def test_rk4_step_jacobian_against_finite_differences(model, name):
    from motionsketch_cli.controls.landing import rk4_steps
    from motionsketch_cli.systems import control_system

    _, compiled = model(name)
    system = control_system(compiled)  # fields, or the projector (three_link_rail)
    n, p = system.n, system.p
    rng = np.random.default_rng(1)
    z = rng.standard_normal((5, n + 3 * p))

    def step(z):
        return rk4_steps(system, 0.1, z[:, :n], z[:, n:n + p], z[:, n + p:n + 2 * p],
                         z[:, n + 2 * p:])

    _, D = step(z)
    eps = 1e-6
    for i in range(z.shape[1]):
        e = np.zeros_like(z)
        e[:, i] = eps
        fd = (step(z + e)[0] - step(z - e)[0]) / (2 * eps)
        assert np.abs(D[:, :, i] - fd).max() < 1e-8, i


def test_a_state_free_systems_rk4_step_is_the_general_ones_to_the_bit(model):
    # xdot = u (a robot in joint space): the step and its Jacobian in closed form, the same
    # sums in the same order as the stages' chain rule with f_x = 0 and B = I
    from motionsketch_cli.controls.landing import rk4_steps
    from motionsketch_cli.systems import control_system

    _, compiled = model("panda_joints")
    system = control_system(compiled)
    assert system.state_free
    rng = np.random.default_rng(2)
    x, u0, um, u1 = (rng.standard_normal((6, system.n)) for _ in range(4))
    fast = rk4_steps(system, 0.07, x, u0, um, u1)
    system.state_free = False  # (the instance's: the general stages)
    general = rk4_steps(system, 0.07, x, u0, um, u1)
    assert np.array_equal(fast[0], general[0]) and np.array_equal(fast[1], general[1])


def test_landing_error_falls_with_the_grid(shipped):
    # the landing is exact on the grid (RK4), so what remains in the independent integration
    # is RK4's error: O(h^4) in principle; the slope measured from N = 125 to 1000 is -3.35
    sizes = (125, 250, 500, 1000)
    errors = [shipped("unicycle_parallel_park", method="steady", points=N,
                      discretisation="differences").corrected.errors.final_state_error
              for N in sizes]
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert slope < -3.0, (errors, slope)
    assert errors[1] < 1e-8


@pytest.mark.slow
def test_brockett_corrected_energy_sits_just_above_the_optimum(shipped):
    s = shipped("brockett")
    # no control reaching (0, 0, 1) uses less than 2 pi (sub-Riemannian circles); the landed
    # controls reach it, so their energy is at least 2 pi, and the GHF puts it close
    energy = s.corrected.errors.energy
    assert s.corrected.errors.final_state_error < 1e-8
    assert 2 * np.pi * (1 - 1e-3) <= energy < 2 * np.pi * 1.005


def test_vertical_arm_keeps_its_path_constraint_when_corrected(shipped):
    s = shipped("two_link_vertical", method="steady")
    assert s.corrected.errors.final_state_error < 1e-6
    x = s.corrected.followed
    assert np.abs(x[:, 0] - np.sqrt(2) / 2).max() < 1e-12  # the x-row of F_f is zero
    assert s.corrected.errors.max_constraint_followed < 1e-8


def test_both_results_are_stored_and_reported(shipped, tmp_path):
    from motionsketch_cli import write_result

    out = write_result(tmp_path / "r.h5", shipped("two_link_vertical", method="steady"))
    with h5py.File(out) as f:
        for key in ("followed/x", "corrected/x", "corrected/u", "errors/final_state_error",
                    "errors_corrected/final_state_error", "solver/correction_steps",
                    "solver/newton_iterations", "solver/newton_stages", "solver/warm_steps",
                    "solver/newton_residual", "solver/warm_k"):
            assert key in f, key
        assert f["errors_corrected/final_state_error"][()] < f["errors/final_state_error"][()]
        assert f["solver/newton_residual"][()] < 1e-8 and f["solver/warm_k"][()] == 30
    runner = CliRunner()
    data = json.loads(runner.invoke(app, ["report", str(out), "--json"]).stdout)
    assert data["errors_corrected"]["final_state_error"] < 1e-6
    table = runner.invoke(app, ["report", str(out)]).stdout
    assert "corrected" in table and "GHF controls" in table


def test_correction_can_be_switched_off(shipped):
    s = shipped("two_link_benchmark", correct=False)
    assert s.correction is None and s.corrected is None


def test_report_warns_when_the_correction_breaks_a_holonomic_constraint(shipped, tmp_path):
    from motionsketch_cli import write_result

    out = write_result(tmp_path / "r.h5", shipped("two_link_vertical", method="steady"))
    runner = CliRunner()
    assert "violates the holonomic" not in runner.invoke(app, ["report", str(out)]).stdout
    with h5py.File(out, "r+") as f:  # as if the landing had pulled the arm off its constraints
        f["errors_corrected/max_constraint_followed"][()] = 1e-3
    text = runner.invoke(app, ["report", str(out)]).stdout
    assert "the corrected path violates the holonomic constraints more" in text


def test_report_warns_when_the_landed_controls_miss_in_the_independent_check(shipped,
                                                                             tmp_path):
    from motionsketch_cli import write_result

    out = write_result(tmp_path / "r.h5", shipped("two_link_vertical", method="steady"))
    runner = CliRunner()
    assert "integrated independently" not in runner.invoke(app, ["report", str(out)]).stdout
    with h5py.File(out, "r+") as f:  # as if grid defects had grown along an unstable path
        f["errors_corrected/final_state_error"][()] = 1.1e-4
    text = " ".join(runner.invoke(app, ["report", str(out)]).stdout.split())  # unwrapped
    assert "integrated independently (DOP853), miss the goal by 1.10e-04" in text


def test_wild_controls_stop_the_integration_with_a_message(shipped, monkeypatch):
    import motionsketch_cli.controls.follow as controls
    from motionsketch_cli.controls.landing import correct_controls

    s = shipped("unicycle_parallel_park", method="steady")
    t = s.flow.t
    wild = 1e6 * np.sin(400 * t)[:, None] * np.ones((1, 2))
    monkeypatch.setattr(controls, "MAX_EVALUATIONS", 2000)
    x, message = controls.follow(s.system, t, wild, s.problem.start)
    assert np.isnan(x).all() and "too rough" in message
    fix = correct_controls(s.system, t, np.full_like(wild, 1e300), start=s.problem.start,
                           goal=s.problem.goal)
    assert not fix.converged and "not finite" in fix.message


@pytest.mark.parametrize("N", [3, 4, 5, 9, 250])
def test_midpoints_are_those_of_the_followed_spline(N):
    from scipy.interpolate import CubicSpline

    from motionsketch_cli.controls.landing import midpoints

    t = np.linspace(0, 1, N)
    u = np.stack([np.sin(7 * t) + t**5, np.exp(t) * np.cos(3 * t)], axis=1)
    expected = CubicSpline(t, u, axis=0)(0.5 * (t[1:] + t[:-1]))  # what controls.follow uses
    assert np.abs(midpoints(t, u) - expected).max() < 1e-13


def test_controls_a_landing_only_wandered_away_from_have_not_landed():
    # an energy landing on an unstable system: every step worse than the controls it was
    # given, whose grid defects (8e-7) the system amplifies into a 1e-4 miss; only controls
    # that met the tolerance at once (no step taken) count as landed
    from motionsketch_cli.controls.landing import _correction

    u, x = np.zeros((3, 1)), np.zeros((3, 1))
    wandered = _correction(u, x, 0, [8.2e-7, 1.9, 12.3, 7.2], "", 0.0)
    assert not wandered.converged and "without landing" in wandered.message
    assert _correction(u, x, 0, [3e-13], "", 0.0).converged
    assert _correction(u, x, 2, [8.2e-7, 9.7e-10, 2.2e-15], "", 0.0).converged


@pytest.mark.slow
def test_the_urdf_double_pendulum_lands_on_250_points(model):
    # there the energy landing wandered off and its untouched input, whose grid defects were
    # 8.2e-7, was taken as landed: the followed path missed the goal by 1.1e-4
    pytest.importorskip("pinocchio")
    from motionsketch_cli import solve

    problem, built = model("double_pendulum_urdf")
    s = solve(problem, model=built, points=250)
    assert s.correction.converged and s.correction.iterations > 0
    assert s.corrected.errors.final_state_error < 1e-8
