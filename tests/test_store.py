"""The HDF5 contract: layout, atomic writes, and interrupted solves kept."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import (
    controls_for,
    load_problem,
    read_result,
    solve,
    solve_flow,
    write_result,
)
from motionsketch_cli.solution import Solution

#: The keys the issue names as a contract (never renamed or dropped).
CONTRACT = ["t", "flow/s", "flow/v", "path", "controls/u", "followed/x", "errors/mean_abs",
            "errors/final_state_error", "errors/max_admissibility", "errors/max_constraint",
            "errors/length", "solver/wall_time_s"]


@pytest.fixture(scope="module")
def solution(tmp_path_factory):
    path = tmp_path_factory.mktemp("p") / "small.yaml"
    from .conftest import SMALL_ARM

    path.write_text(SMALL_ARM)
    return solve(load_problem(path))


def test_layout(solution, tmp_path):
    out = write_result(tmp_path / "r.h5", solution)
    N, n = 60, 4
    with h5py.File(out) as f:
        for key in CONTRACT:
            assert key in f, key
        for attr in ("name", "state", "problem_yaml", "version"):
            assert attr in f.attrs
        assert f["flow/v"].shape == (6, N, n)
        assert f["path"].shape == f["followed/x"].shape == (N, n)
        # the projector form (no fields): the control is the admissible velocity P(v) v_t
        assert f["controls/u"].shape == (N, n)
        assert list(f["controls/u"].attrs["names"]) == ["x", "y", "th1", "th2"]
        assert f["errors/mean_abs"].shape == (n,)
        np.testing.assert_array_equal(f["path"][()], f["flow/v"][-1])
        for key in ("points", "s_max", "snapshots", "integrator", "k"):
            assert key in f["solver"]
        # the warm-up's settings, as resolved (SMALL_ARM: holonomic, projector form)
        assert f["solver/warm_s"][()] == solution.settings.steady.warm_s == 0.05
        assert f["solver/warm_ds0"][()] == solution.settings.steady.warm_ds0 == 4e-3
    back = read_result(out)
    np.testing.assert_array_equal(back.v, solution.flow.v)
    np.testing.assert_array_equal(back.u, solution.controls.u)
    assert back.errors["final_state_error"] == solution.controls.errors.final_state_error


def test_a_failed_write_leaves_no_file(solution, tmp_path, monkeypatch):
    target = tmp_path / "r.h5"

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(h5py.Group, "create_group", broken)
    with pytest.raises(RuntimeError):
        write_result(target, solution)
    assert list(tmp_path.iterdir()) == []


def test_an_existing_result_survives_a_failed_overwrite(solution, tmp_path, monkeypatch):
    target = write_result(tmp_path / "r.h5", solution)
    before = target.read_bytes()
    monkeypatch.setattr(h5py.Group, "create_group", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        write_result(target, solution)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.h5"]


def test_an_interrupted_flow_keeps_what_it_computed(solution, tmp_path):
    from motionsketch_cli.spec.settings import resolve_settings
    from motionsketch_cli.systems import control_system

    problem, compiled = solution.problem, solution.model
    settings = resolve_settings(problem, s_max=10.0, snapshots=101)
    calls = []

    def ctrl_c(s: float) -> None:
        calls.append(s)
        if s > 0.5:
            raise KeyboardInterrupt

    sketch = problem.sketch(settings.t)
    flow = solve_flow(compiled, sketch, k=settings.k, options=settings.flow, progress=ctrl_c)
    assert flow.status == "interrupted" and "interrupted" in flow.message
    assert 0.5 < flow.s[-1] < 10.0
    assert len(flow.s) >= 6 and np.isfinite(flow.v).all()
    assert np.all(np.diff(flow.s) > 0)
    system = control_system(compiled)
    controls = controls_for(system, compiled, flow.path, flow.t, k=settings.k)
    out = write_result(tmp_path / "partial.h5",
                       Solution(problem, compiled, settings, flow, controls, system))
    back = read_result(out)
    assert back.status == "interrupted"
    np.testing.assert_array_equal(back.s, flow.s)


@pytest.mark.slow
def test_streamed_snapshots_match_and_are_not_kept(solution, tmp_path):
    import tracemalloc

    from motionsketch_cli.io.store import ResultWriter

    problem = solution.problem
    with ResultWriter(tmp_path / "streamed.h5") as writer:
        streamed = solve(problem, model=solution.model, snapshots=6, on_snapshot=writer.append)
        writer.finish(streamed)
    assert len(streamed.flow.s) == 2  # only the sketch and the last curve in memory
    with h5py.File(tmp_path / "streamed.h5") as f:
        np.testing.assert_array_equal(f["flow/v"][()], solution.flow.v)
        np.testing.assert_array_equal(f["flow/s"][()], solution.flow.s)
        streamed_layout = [(f[k].dtype, f[k].chunks, f[k].maxshape) for k in ("flow/s",
                                                                                "flow/v")]
    # written at once by finish (nothing streamed): the same datasets, chunked alike
    write_result(tmp_path / "whole.h5", solution)
    with h5py.File(tmp_path / "whole.h5") as f:
        np.testing.assert_array_equal(f["flow/v"][()], solution.flow.v)
        np.testing.assert_array_equal(f["flow/s"][()], solution.flow.s)
        assert [(f[k].dtype, f[k].chunks, f[k].maxshape) for k in ("flow/s", "flow/v")] \
            == streamed_layout

    def peak(snapshots: int, writer: bool) -> int:
        with ResultWriter(tmp_path / f"p{snapshots}.h5") as w:
            tracemalloc.start()
            s = solve(problem, model=solution.model, snapshots=snapshots, correct=False,
                      on_snapshot=w.append if writer else lambda s, v: None)
            size = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            w.finish(s)
        return size

    curve = 60 * 4 * 8  # bytes of one curve (N = 60, n = 4)
    # the solve keeps no curve beyond two on the Python heap: 996 more would show (about
    # 4 MB with the interpolants' copies, measured; the peaks' noise was 0.08-0.15 MB)
    assert peak(1001, writer=False) - peak(5, writer=False) < 0.2 * 996 * curve
    # the writer holds each once until finish writes them at once (as the file's in-memory
    # image held them when they were appended to it one by one)
    assert peak(1001, writer=True) - peak(5, writer=True) < 1.3 * 996 * curve


@pytest.fixture(scope="module")
def lift():
    """The double integrator: a system with drift whose plan is landed (its controls are
    integrated, then corrected onto the goal)."""
    from .conftest import PROBLEMS

    problem = load_problem(PROBLEMS / "double_integrator.yaml")
    return problem, solve(problem)


def test_an_interruption_while_landing_keeps_the_plan_and_its_controls(lift, tmp_path,
                                                                       monkeypatch):
    from motionsketch_cli import pipeline

    problem, whole = lift
    assert whole.status == "finished" and whole.corrected is not None

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt  # what the SIGINT handler raises while the landing runs

    monkeypatch.setattr(pipeline, "_landed", ctrl_c)
    cut = solve(problem, model=whole.model)
    assert cut.status == "interrupted" and cut.corrected is None and cut.correction is None
    assert "interrupted (SIGINT) while the controls were landed" in cut.message
    # the plan and the GHF controls are the whole solve's
    np.testing.assert_array_equal(cut.path, whole.path)
    np.testing.assert_array_equal(cut.controls.u, whole.controls.u)
    assert cut.controls.errors.energy == whole.controls.errors.energy
    out = write_result(tmp_path / "cut.h5", cut)
    back = read_result(out)
    assert back.status == "interrupted"
    with h5py.File(out) as f:
        for key in CONTRACT:
            assert key in f, key
        assert "corrected/u" not in f
        np.testing.assert_array_equal(f["controls/u"][()], whole.controls.u)


def test_an_interrupted_plan_is_delivered_unlanded(lift, monkeypatch):
    """A steady solve cut short (Ctrl-C, SIGTERM) delivers its plan with the GHF controls at
    once: the landing of an unconverged plan could take as long again."""
    import dataclasses

    from motionsketch_cli import pipeline

    problem, whole = lift
    plan = (whole.flow, dataclasses.replace(whole.steady, interrupted=True))
    monkeypatch.setattr(pipeline, "_plan", lambda *args, **kwargs: plan)

    def landed(*args, **kwargs):
        raise AssertionError("an interrupted plan was landed")

    monkeypatch.setattr(pipeline, "_landed", landed)
    cut = solve(problem, model=whole.model)
    assert cut.status == "interrupted" and cut.corrected is None and cut.correction is None
    np.testing.assert_array_equal(cut.controls.u, whole.controls.u)


def test_an_interruption_while_following_keeps_the_plan(lift, tmp_path, monkeypatch):
    from motionsketch_cli import pipeline

    problem, whole = lift

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "controls_for", ctrl_c)
    cut = solve(problem, model=whole.model)
    assert cut.status == "interrupted" and cut.corrected is None
    assert "while the controls were followed" in cut.message
    np.testing.assert_array_equal(cut.path, whole.path)
    # the controls are extracted from the plan, not followed: no path, no final-state error
    np.testing.assert_allclose(cut.controls.u, whole.controls.u, rtol=1e-12, atol=1e-12)
    assert not np.isfinite(cut.controls.followed).any()
    assert "not followed" in cut.controls.integration_message
    back = read_result(write_result(tmp_path / "cut.h5", cut))
    assert back.status == "interrupted"


def test_msketch_solve_interrupted_while_landing_writes_what_it_has(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from motionsketch_cli import pipeline
    from motionsketch_cli.cli.app import app

    from .conftest import PROBLEMS

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "_landed", ctrl_c)
    out = tmp_path / "di.h5"
    result = CliRunner().invoke(app, ["solve", str(PROBLEMS / "double_integrator.yaml"),
                                      "-o", str(out), "-q"], catch_exceptions=False)
    assert result.exit_code == 130, result.output
    with h5py.File(out) as f:
        assert f.attrs["status"] == "interrupted"
        assert "while the controls were landed" in f.attrs["message"]
        assert "controls/u" in f and "corrected/u" not in f


def test_a_steady_solve_shows_its_warm_up_as_it_goes():
    """The terminal's bar is told the warm-up's flow time after every step, not once at the
    end: a robot's dynamics solve takes tens of seconds there.  (The planar quadrotor: a
    nonlinear system with drift, whose warm-up runs.)"""
    from .conftest import PROBLEMS

    problem = load_problem(PROBLEMS / "planar_quadrotor.yaml")
    shown = []
    solution = solve(problem, progress=shown.append)
    assert len(shown) > 10 and np.all(np.diff(shown) >= 0)
    assert shown[-1] == pytest.approx(float(solution.flow.s[-1]))
    np.testing.assert_array_equal(solution.path, solve(problem).path)
