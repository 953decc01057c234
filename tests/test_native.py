"""The native code (:mod:`motionsketch_cli.native`): the same numbers as the numpy path, a
library that is rebuilt where it is torn, the numpy path wherever no library can be had, and
C sources that compile cleanly under ``-Wall -Werror``."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import sympy as sp

from motionsketch_cli import load_problem, problem_from_text, solve
from motionsketch_cli.backends.symbolic.codegen import _native_table
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
from motionsketch_cli.lagrangian import ProjectorRiemannian, Riemannian
from motionsketch_cli.native import lib as native
from motionsketch_cli.spec.settings import NATIVE_ENV, NativeOptions, native_options

from .conftest import PROBLEMS
from .helpers import build

#: The shipped problems whose generated metric has a C table (the others: a projector form,
#: a robot, a drift); on the obstacle the Lagrangian applies the barrier's factor.
NATIVE = ["brockett", "car_parking", "two_link_benchmark", "two_link_circular",
          "two_link_vertical", "unicycle_obstacle", "unicycle_parallel_park"]

needs_compiler = pytest.mark.skipif(native._compiler() is None, reason="no C compiler")


def _models(name: str):
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    fast, plain = Riemannian(model), Riemannian(model)
    plain.__dict__["native"] = None  # the numpy path
    return problem, model, fast, plain


@needs_compiler
@pytest.mark.parametrize("name", NATIVE)
def test_the_native_terms_are_the_numpy_terms(name):
    problem, model, fast, plain = _models(name)
    assert fast.native is not None
    rng = np.random.default_rng(1)
    M = 13
    x = problem.sketch(np.linspace(0.05, 0.95, M)) + 0.05 * rng.standard_normal((M, model.n))
    p, a = rng.standard_normal((M, model.n)), rng.standard_normal((M, model.n))
    for k in (1.0, 300.0):
        for got, want in zip(fast.linearise(x, p, a, k) + fast.split(x, p, k),
                             plain.linearise(x, p, a, k) + plain.split(x, p, k), strict=True):
            assert got.shape == want.shape
            assert np.abs(got - want).max() <= 1e-13 * (1 + np.abs(want).max())


def _projector_model(name: str):
    text = (PROBLEMS / f"{name.removesuffix('_obstacle')}.yaml").read_text().replace(
        "form: seed", "form: projector")
    if name.endswith("_obstacle"):  # a barrier's factor on top of the native terms
        text = text.replace("\nmetric:\n", "\nobstacles:\n  - {type: circle, coords: [th1, "
                            "th2], center: [0.6, 0.5], radius: 0.2}\nmetric:\n")
    problem = problem_from_text(text, f"{name}.yaml")
    return problem, build(problem)


@pytest.mark.slow
@needs_compiler
@pytest.mark.parametrize("name", ["three_link_rail", "two_link_vertical", "two_link_circular",
                                  "three_link_rail_obstacle"])
def test_the_native_projector_terms_are_the_numpy_terms(name):
    problem, model = _projector_model(name)
    fast, plain = ProjectorRiemannian(model), ProjectorRiemannian(model)
    plain.__dict__["native"] = None
    assert model.form == "projector" and fast.native is not None
    rng = np.random.default_rng(2)
    x = problem.sketch(np.linspace(0.05, 0.95, 11))
    p, a = rng.standard_normal(x.shape), rng.standard_normal(x.shape)
    for k in (1.0, 300.0):
        pairs = [*zip(fast.linearise(x, p, a, k), plain.linearise(x, p, a, k), strict=True),
                 *zip(fast.split(x, p, k), plain.split(x, p, k), strict=True),
                 (fast.k_derivative(x, p, a), plain.k_derivative(x, p, a))]
        for got, want in pairs:
            assert got.shape == want.shape
            assert np.abs(got - want).max() <= 1e-13 * (1 + np.abs(want).max())


@needs_compiler
@pytest.mark.parametrize("name", ["two_link_vertical", "unicycle_parallel_park",
                                  "three_link_rail"])
def test_a_solve_without_native_code_plans_the_same(name, monkeypatch):
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    fast = solve(problem, method="steady", points=100)
    monkeypatch.setenv(NATIVE_ENV, "0")  # read when the solve's settings are resolved
    plain = solve(problem, method="steady", points=100)
    assert fast.stats["geodesic_terms"] == "native" and plain.stats["geodesic_terms"] == "numpy"
    assert str(fast.status) == str(plain.status) == "finished"
    assert fast.path == pytest.approx(plain.path, abs=1e-10)
    for got, want in ((fast.controls.errors, plain.controls.errors),
                      (fast.corrected.errors, plain.corrected.errors)):
        assert got.energy == pytest.approx(want.energy, rel=1e-10)
    assert fast.controls.errors.final_state_error == pytest.approx(
        plain.controls.errors.final_state_error, rel=1e-8)


@pytest.mark.slow
@needs_compiler
def test_a_torn_library_is_rebuilt_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path))
    problem, model, _, plain = _models("two_link_vertical")
    native._built.cache_clear()
    first = model.native_terms()
    assert first is not None
    (lib,) = (tmp_path / "native").glob("*.so")
    # torn (loading it could crash the process); put in place as a new file, the way any
    # writer of this folder does: writing into the mapped file would pull the pages from
    # under the library this process has loaded
    torn = tmp_path / "torn"
    torn.write_bytes(lib.read_bytes()[:1000])
    os.replace(torn, lib)
    native._built.cache_clear()
    again = model.native_terms()
    assert again is not None and lib.stat().st_size > 1000
    x = problem.sketch(np.linspace(0.1, 0.9, 5))
    p = np.ones_like(x)
    assert np.allclose(again.split(x, p, 30.0)[1], plain.split(x, p, 30.0)[1], rtol=1e-13)
    native._built.cache_clear()


def test_no_compiler_or_a_failed_build_leaves_the_numpy_path(tmp_path, monkeypatch):
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path))
    native._built.cache_clear()
    assert native.library("this is not C", tmp_path) is None  # the build fails: no library
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("PATH", str(tmp_path))
    native._built.cache_clear()
    _, model, fast, _ = _models("two_link_vertical")
    assert native._compiler() is None and fast.native is None
    native._built.cache_clear()


def test_native_code_can_be_switched_off(monkeypatch):
    monkeypatch.setenv(NATIVE_ENV, "0")  # read once, into the options the build is handed
    assert native_options() == NativeOptions(enabled=False, folder=native_options().folder)
    _, model, fast, _ = _models("two_link_vertical")
    assert model.native == native_options() and fast.native is None


@needs_compiler
def test_the_c_table_keeps_numpys_domain(tmp_path, monkeypatch):
    # x**(1/3) is nan for x < 0 in numpy (and sympy's principal root is not real there):
    # C's cbrt would be real, so the table prints pow, which is nan as well
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path))
    x = sp.Symbol("x0", real=True)
    expressions = [x ** sp.Rational(1, 3), sp.sqrt(x), sp.log(x), sp.acos(x), sp.sign(x),
                   sp.Abs(x), sp.cot(x), sp.atan2(x, x - 2), x ** sp.Rational(2, 3)]
    text = _native_table([x], ([], expressions))
    assert "cbrt" not in text
    count = len(expressions)
    source = native.source("header.h") + text + (  # the table at each point, entries 1..count
        "int at_points(int M, const double *x, double *out)\n{\n"
        f"    double u[{count + 1}];\n"
        "    for (int i = 0; i < M; i++) {\n        table(x + i, u);\n"
        f"        for (int e = 0; e < {count}; e++) out[i * {count} + e] = u[e + 1];\n"
        "    }\n    return 0;\n}\n")
    lib = native.library(source, tmp_path)
    assert lib is not None
    import ctypes

    call = lib.at_points
    call.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    points = np.array([-8.0, -0.5, 0.0, 0.3, 2.0, 27.0])
    out = np.empty((len(points), count))
    with np.errstate(all="ignore"):
        call(len(points), points.ctypes.data, out.ctypes.data)
        want = np.stack([np.power(points, 1 / 3), np.sqrt(points), np.log(points),
                         np.arccos(points), np.sign(points), np.abs(points),
                         1 / np.tan(points), np.arctan2(points, points - 2),
                         np.power(points, 2 / 3)], axis=1)
    assert np.array_equal(np.isnan(out), np.isnan(want))
    finite = np.isfinite(want)
    assert np.allclose(out[finite], want[finite], rtol=1e-14, atol=0)


def test_a_table_without_a_c_form_is_left_to_numpy():
    x = sp.Symbol("x0", real=True)
    assert _native_table([x], ([], [sp.besselj(0, x)])) is None
    text = _native_table([x], ([(sp.Symbol("_c0"), sp.sin(x))], [sp.Symbol("_c0") ** 2]))
    assert "sin(x0)" in text and "u[1] = pow(_c0, 2);" in text


@needs_compiler
@pytest.mark.parametrize("name", ["three_link_rail", "two_link_vertical"])
def test_the_native_projected_system_is_the_numpy_one(name):
    from motionsketch_cli.systems import Projected

    problem, model = _projector_model(name)
    fast, plain = Projected(model), Projected(model)
    plain.__dict__["native"] = None
    assert fast.native is not None
    rng = np.random.default_rng(3)
    x = problem.sketch(np.linspace(0.05, 0.95, 12))
    u = rng.standard_normal(x.shape)
    pairs = [*zip(fast.linearised(x, u), plain.linearised(x, u), strict=True),
             (fast.velocity(x, u), plain.velocity(x, u)),
             (fast.controls(x, u), plain.controls(x, u)),
             # one point at a time, as the followed path's integration asks
             (np.array([fast.velocity(x[i], u[i]) for i in range(len(x))]),
              np.array([plain.velocity(x[i], u[i]) for i in range(len(x))]))]
    for got, want in pairs:
        assert got.shape == want.shape
        assert np.abs(got - want).max() <= 1e-13 * (1 + np.abs(want).max())


@needs_compiler
@pytest.mark.parametrize(("M", "n"), [(5, 7), (16, 4), (24, 3), (64, 4)])
def test_the_native_chebyshev_jacobian_is_the_numpy_one(M, n):
    grid = ChebyshevGrid(M, np.zeros(n), np.ones(n), native_options())
    assert grid._native is not None
    rng = np.random.default_rng(M)
    Rx, Rp, G = (rng.standard_normal((M - 2, n, n)) for _ in range(3))
    # J = D (x) R_p + D2 (x) G + diag(R_x - shift G), by definition
    want = (np.einsum("ij,iab->iajb", grid.Di, Rp) + np.einsum("ij,iab->iajb", grid.D2i, G))
    for i in range(M - 2):
        want[i, :, i, :] += Rx[i] - 0.37 * G[i]
    want = want.reshape((M - 2) * n, (M - 2) * n)
    got = grid._native(Rx, Rp, G, 0.37)
    assert got.flags.f_contiguous  # LAPACK factorises it in place
    assert np.abs(got - want).max() <= 4e-16 * np.abs(want).max()
    # and the grid factorises that matrix
    y = rng.standard_normal((M - 2) * n)
    b = got @ y
    x = grid.factorise(Rx, Rp, G, 0.37).solve(b)
    assert np.abs(got @ x - b).max() <= 1e-12 * np.abs(b).max()


@pytest.mark.slow
@needs_compiler
def test_the_cache_commands_count_and_remove_the_libraries_and_no_cache_keeps_none(
        small_arm, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from motionsketch_cli.cli.app import app
    from motionsketch_cli.io.cache import native_libraries
    from motionsketch_cli.spec.settings import cache_dir

    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path / "cache"))
    native._built.cache_clear()  # as in a new process: nothing loaded yet
    native._transient.cache_clear()
    runner = CliRunner()
    out = tmp_path / "o.h5"
    solved = runner.invoke(app, ["solve", str(small_arm), "-o", str(out), "-q", "--no-cache",
                                 "--method", "steady"])
    assert solved.exit_code == 0, solved.output
    assert not native_libraries() and not any(cache_dir().rglob("*.json"))  # nothing kept
    # each library is built once a process (not at every grid or Lagrangian), also where
    # none is kept (--no-cache: no folder)
    code = native.source("chebyshev.c")
    assert native.library(code, None) is native.library(code, None)
    assert not native_libraries()
    import h5py

    with h5py.File(out) as f:
        assert f["solver/geodesic_terms"][()] == b"native"  # though it ran natively
    native._built.cache_clear()
    assert runner.invoke(app, ["solve", str(small_arm), "-o", str(out), "-q", "--method",
                               "steady"]).exit_code == 0
    kept = native_libraries()
    assert kept and all(lib.with_suffix(".sha256").is_file() for lib in kept)
    info = runner.invoke(app, ["cache", "info"])
    assert f"{len(kept)} native libraries" in info.stdout
    cleared = runner.invoke(app, ["cache", "clear"])
    assert cleared.exit_code == 0 and f"removed {2 + len(kept)} entries" in cleared.stdout
    assert not native_libraries() and not any((cache_dir() / "native").glob("*.sha256"))
    native._built.cache_clear()


@pytest.mark.parametrize(("name", "form"), [("brockett", Riemannian),
                                            ("three_link_rail", ProjectorRiemannian)])
def test_the_fused_newton_matrix_is_the_separate_one(name, form):
    """One native call for the terms, the Chebyshev Jacobian, its LU (getrf through
    scipy's pointer) and Newton's step (getrs) gives the numbers of the separate steps, bit
    for bit; a matrix that is not finite raises as DenseLU does."""
    from motionsketch_cli.discretise.residual import CovariantSystem

    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    lagrangian = form(model)
    grid = ChebyshevGrid(16, problem.start, problem.goal, native_options())
    system = CovariantSystem(grid, lagrangian)
    y = problem.sketch(grid.t)[1:-1].ravel()
    fused = grid.linearise(lagrangian, y, 300.0, 7.0)
    assert fused is not None
    R, blocks = system.linearisation(y, 300.0)
    lu = system.factorise(blocks, 7.0)
    np.testing.assert_array_equal(fused[0], R)
    for got, want in zip(fused[1], blocks, strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(fused[2].lu, lu.lu)
    np.testing.assert_array_equal(fused[2].piv, lu.piv)
    rhs = np.random.default_rng(2).normal(size=R.shape)
    np.testing.assert_array_equal(fused[2].solve(rhs), lu.solve(rhs))
    # Newton's step, solved in the same call with the same factors (getrs), is solve(-R)'s
    np.testing.assert_array_equal(fused[2].newton_step, lu.solve(-R))
    # ... and the sizes Newton asks of it are numpy's numbers
    assert fused[2].residual_norm == math.sqrt(float(R @ R))
    assert fused[2].step_size == float(np.abs(lu.solve(-R)).max())
    assert lu.newton_step is None  # factors from a matrix: no residual known to step for
    np.testing.assert_array_equal(system.linearise_blocks(y, 300.0, 7.0)[0], R)  # Newton's
    bad = y.copy()
    bad[0] = np.inf
    with pytest.raises(np.linalg.LinAlgError):
        grid.linearise(lagrangian, bad, 300.0, 7.0)


def test_an_arena_works_a_layout_out_once_per_block_and_again_after_eviction():
    """A fused call's addresses into its arena block are cached with the block: computed
    once while it lives, and again for the new block after an eviction (a stale address
    would point into freed memory)."""
    arena = native.Arena(lambda M: 4 * M)
    calls = []

    def layout(M, at):
        calls.append(M)
        return (at, at + 8 * M)

    block, found = arena.addresses(3, layout)
    assert found == (block.ctypes.data, block.ctypes.data + 24)
    assert arena.addresses(3, layout)[1] == found and calls == [3]
    for M in range(4, 12):  # eight more point counts evict the block of 3
        arena.addresses(M, layout)
    again, moved = arena.addresses(3, layout)
    assert calls.count(3) == 2 and moved == (again.ctypes.data, again.ctypes.data + 24)
    assert arena.block(3)[1] == again.ctypes.data


@pytest.mark.parametrize("name", ["brockett", "two_link_vertical", "car_parking"])
def test_the_fused_residual_is_the_fused_steps_and_numpys_to_rounding(name):
    """R alone in one native call at a Chebyshev grid's nodes (chord steps, line searches)
    is the fused linearisation's R bit for bit, numpy's einsum of the split to rounding; the
    tangent predictor's dR/dk at rest (R at k = 0 over -k) likewise."""
    from motionsketch_cli.discretise.residual import CovariantSystem
    from motionsketch_cli.lagrangian import residual

    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    lagrangian = Riemannian(model)
    grid = ChebyshevGrid(24, problem.start, problem.goal, native_options())
    system = CovariantSystem(grid, lagrangian)
    rng = np.random.default_rng(4)
    for k in (30.0, 1000.0):
        y = problem.sketch(grid.t)[1:-1].ravel() + 0.05 * rng.normal(size=22 * model.n)
        R = system.residual(y, k)
        assert grid.residual(lagrangian, y, k) is not None
        np.testing.assert_array_equal(R, system.linearise_blocks(y, k)[0])
        points = grid.points(y)
        numpy_R = residual(lagrangian, *points, k).ravel()
        np.testing.assert_allclose(R, numpy_R, rtol=1e-13, atol=1e-13 * np.abs(numpy_R).max())
        at_rest = system.k_derivative(y, k, at_rest=True)
        np.testing.assert_array_equal(at_rest, -grid.residual(lagrangian, y, 0.0) / k)
        numpy_at_rest = -residual(lagrangian, *points, 0.0).ravel() / k  # the same formula
        np.testing.assert_allclose(at_rest, numpy_at_rest, rtol=1e-13,
                                   atol=1e-13 * np.abs(numpy_at_rest).max())


@needs_compiler
@pytest.mark.parametrize("library", ["chebyshev", "metric", "projector", "replay", "robot",
                                     "checker", "distance"])
def test_the_c_sources_compile_cleanly_under_wall_werror(library, tmp_path):
    """Every library the package builds -- its C files with a generated table where it takes
    one (the shipped arm's metric, the rail's covectors) -- compiles with every warning an
    error: no unused variable, no implicit declaration, no sign mix-up slips through."""
    import subprocess

    from motionsketch_cli.backends.pinocchio.checker import checker_source
    from motionsketch_cli.backends.pinocchio.distance_native import distance_source
    from motionsketch_cli.backends.pinocchio.native import robot_source
    from motionsketch_cli.native.terms import METRIC, PROJECTOR

    def table(name: str, function: str) -> str:
        model = build(load_problem(PROBLEMS / f"{name}.yaml"))
        return model.functions[function]()[0]

    code = {
        "chebyshev": lambda: native.source("chebyshev.c"),
        "metric": lambda: native.source("header.h") + table("two_link_vertical",
                                                            "native_metric") + "\n"
        + native.source(*METRIC),
        "projector": lambda: native.source("header.h") + table("three_link_rail",
                                                               "native_covectors") + "\n"
        + native.source(*PROJECTOR),
        "replay": lambda: native.source("header.h") + table("cart_pole", "native_velocity")
        + "\n" + native.source("replay.c"),
        "robot": robot_source,
        "checker": checker_source,
        "distance": distance_source,
    }[library]()
    c_file = tmp_path / f"{library}.c"
    c_file.write_text(code)
    done = subprocess.run([native._compiler(), *native.FLAGS, "-Wall", "-Werror", "-o",
                           str(tmp_path / f"{library}.so"), str(c_file), "-lm"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


@needs_compiler
def test_a_model_builds_its_libraries_in_the_background_once(tmp_path, monkeypatch):
    # prepare_native starts the compiler on the metric terms' and the replay's libraries
    # (two builds); the calls that need them wait and build nothing more; a second prepare
    # starts nothing
    from motionsketch_cli.spec.settings import reading_native

    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path))
    native._built.cache_clear()
    monkeypatch.setattr(native, "_started", set())
    builds = []
    real = native._build_in

    def counted(code, folder):
        builds.append(code)
        return real(code, folder)

    monkeypatch.setattr(native, "_build_in", counted)
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    model = build(problem)
    assert model.native is not None and model.native.folder == reading_native().folder
    model.prepare_native()
    model.prepare_native()
    terms, replay = model.native_terms(), model.native_replay()
    assert terms is not None and replay is not None
    assert len(builds) == 2 == len(set(builds))
    assert len(list((tmp_path / "native").glob("*.so"))) == 2
    native._built.cache_clear()


@needs_compiler
def test_a_background_build_is_waited_for(tmp_path, monkeypatch):
    # library() of a code whose build runs on another thread waits for it and returns what it
    # built: the compiler runs once
    import threading

    native._built.cache_clear()
    monkeypatch.setattr(native, "_started", set())
    entered, release, builds = threading.Event(), threading.Event(), []
    real = native._build_in

    def slow(code, folder):
        builds.append(threading.current_thread().name)
        entered.set()
        release.wait(30)
        return real(code, folder)

    monkeypatch.setattr(native, "_build_in", slow)
    code = native.source("chebyshev.c")
    native.build_in_background(code, tmp_path)
    assert entered.wait(30)
    waiting = threading.Timer(0.2, release.set)
    waiting.start()
    lib = native.library(code, tmp_path)
    assert lib is not None and builds == ["msketch-cc"]
    assert native.library(code, tmp_path) is lib
    native._built.cache_clear()


@needs_compiler
def test_a_command_that_ends_before_its_background_build_leaves_it_whole(tmp_path):
    # the interpreter's exit waits for the build it started (at most EXIT_WAIT): the library
    # and its digest in the folder, no temporary folder, no compiler left running
    import subprocess
    import sys

    code = ("from pathlib import Path\nfrom motionsketch_cli.native import lib\n"
            f"lib.build_in_background(lib.source('chebyshev.c'), Path({str(tmp_path)!r}))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and not done.stderr, done.stderr
    left = sorted(p.suffix for p in tmp_path.iterdir())
    assert left == [".sha256", ".so"], (left, done.stderr)
    assert native._intact(*sorted(tmp_path.iterdir(), key=lambda p: p.suffix != ".so"))
