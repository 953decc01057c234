"""Helpers the tests share: the finite-difference Jacobian (written once), and the stages
set up the way the pipeline sets them up, for tests that drive one stage alone."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.io.cache import model_cached
from motionsketch_cli.lagrangian import Riemannian
from motionsketch_cli.solvers.flow import FlowResult, MethodOfLines, solve_flow
from motionsketch_cli.spec.obstacles import min_clearance
from motionsketch_cli.spec.settings import resolve_settings

#: A Panda in joint space past a post (a box), by exact distances, from the straight sketch:
#: the conformal metric G = beta I of a MotionBenchMaker request's kind.
CLEAR_POST = """name: clear_post
robot: {model: panda, locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}
start: [-1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
goal: [1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
obstacles:
  - {type: box, center: [0.0, 0.9, 0.4], size: [0.06, 0.06, 0.8]}
metric: {barrier: {form: distance}}
sketch: {planner: none}
"""


def cli(capsys, *argv: object) -> tuple[int, str, str]:
    """Run ``msketch ARGV`` in-process: (exit code, stdout, stderr)."""
    from motionsketch_cli.cli.app import run

    capsys.readouterr()  # drop anything printed before
    code = run([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line(out: str, err: str, *needles: str) -> str:
    """stderr is exactly one line containing every needle, and there is no traceback."""
    assert "Traceback" not in out and "Traceback" not in err, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    return err.rstrip("\n")


def build(problem, **options):
    """The problem's model through the compile cache (:func:`io.cache.model_cached`): each
    geometry is compiled once a test session (the tests' cache is their own folder), and
    checked on the sketch as :func:`load.compile_problem` checks it."""
    return model_cached(problem, **options)


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray,
                eps: float = 1e-6) -> np.ndarray:
    """d f / d y by central differences, shape (f.size, y.size), for flat ``y``."""
    columns = []
    for i in range(y.size):
        e = np.zeros_like(y)
        e[i] = eps
        columns.append(((f(y + e) - f(y - e)) / (2 * eps)).ravel())
    return np.stack(columns, axis=1)


def differences(f: Callable, x: np.ndarray, h: float = 1e-6):
    """Central differences over the last axis of x (rows of points): d f / d x_i stacked last,
    shape f(x).shape + (n,); for an f that returns a tuple (a jet), the tuple of them, f
    evaluated once a step."""
    steps = [(f(x + h * e), f(x - h * e)) for e in np.eye(x.shape[-1])]

    def stack(pick: Callable) -> np.ndarray:
        return np.stack([(pick(p) - pick(m)) / (2 * h) for p, m in steps], axis=-1)

    if isinstance(steps[0][0], tuple):
        return tuple(stack(lambda v, k=k: v[k]) for k in range(len(steps[0][0])))
    return stack(lambda v: v)


def perturbed(problem, v: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """``v + noise``, the noise halved until the points are at least half as clear of the
    obstacles as ``v``: next to one the barrier is so steep (the robot's 1 cm sphere: cond
    7e8 at 0.7 mm) that differences of the residual lose the digits a Jacobian test needs."""
    clear = min_clearance(problem.obstacles, v).min()
    while min_clearance(problem.obstacles, v + noise).min() < 0.5 * clear:
        noise = noise / 2
    return v + noise


def sketch_on(problem, N: int) -> np.ndarray:
    """The sketch on N points with its ends exactly the start and the goal (as solved)."""
    v = problem.sketch(np.linspace(0.0, 1.0, N))
    v[0], v[-1] = problem.start, problem.goal
    return v


def covariant_system(compiled, problem, N: int) -> CovariantSystem:
    return CovariantSystem(Grid(N, problem.start, problem.goal), Riemannian(compiled))


def method_of_lines(compiled, problem, N: int) -> MethodOfLines:
    return MethodOfLines(Grid(N, problem.start, problem.goal), Riemannian(compiled))


def flow_of(compiled, problem, **overrides) -> FlowResult:
    """The flow from the sketch with the problem's settings and ``overrides`` (points, s_max,
    snapshots, k) as the pipeline runs it; ``rtol``, ``atol``, ``max_steps`` and
    ``integrator`` replace the flow's options."""
    from dataclasses import replace

    options = {key: overrides.pop(key) for key in ("rtol", "atol", "max_steps", "integrator")
               if key in overrides}
    settings = resolve_settings(problem, **overrides)
    return solve_flow(compiled, sketch_on(problem, settings.points), k=settings.k,
                      options=replace(settings.flow, **options), horizon=problem.horizon)


def chain_urdf(links: int) -> str:
    """A pendulum chain of ``links`` unit links in a vertical plane (revolute about y), each
    with a unit mass at its middle and no rotational inertia (PHLAME's pendulum scenarios'
    physics, written here)."""
    body = ['<link name="base"/>']
    parent = "base"
    for i in range(1, links + 1):
        body.append(f'<link name="link_{i}"><inertial><origin xyz="-0.5 0 0"/>'
                    '<mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" '
                    'izz="0"/></inertial></link>')
        body.append(f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/>'
                    f'<child link="link_{i}"/><origin xyz="{0 if i == 1 else -1} 0 0"/>'
                    '<axis xyz="0 1 0"/><limit lower="-100" upper="100" effort="1000" '
                    'velocity="1000"/></joint>')
        parent = f"link_{i}"
    return f'<?xml version="1.0"?><robot name="chain_{links}">{"".join(body)}</robot>'


def swing_up(links: int) -> str:
    """The problem file of PHLAME's swing-up of :func:`chain_urdf` (``chain.urdf`` beside it):
    hanging (the first joint at -pi/2) to upright, at rest, in T = 2 s, the default k (300),
    200 points."""
    joints = [f"joint_{i}" for i in range(1, links + 1)]

    def state(first: str) -> str:
        values = [f"{joints[0]}: {first}"] + [f"{j}: 0" for j in joints[1:]]
        return "{" + ", ".join(values + [f"{j}_dot: 0" for j in joints]) + "}"

    return (f"name: swing_up_{links}\nrobot: {{urdf: chain.urdf, dynamics: true}}\n"
            f"horizon: 2.0\nstart: {state('-pi/2')}\ngoal: {state('pi/2')}\n"
            "solver: {method: steady, points: 200}\n")


def aba_replayed_end(urdf: str, x0: np.ndarray, t: np.ndarray, control,
                     substeps: int = 16) -> np.ndarray:
    """The state at t[-1] of the torques ``control(s)`` from ``x0``, by Pinocchio's ``aba`` in
    the RK4 steps of ``scripts/peers_dynamics.py`` (the benchmarks' replay, not the tool's),
    ``substeps`` an interval of the knots ``t``: a check of a dynamics solve independent of
    the tool's integration."""
    import pinocchio as pin

    scripts = str(Path(__file__).resolve().parent.parent / "scripts")
    if scripts not in sys.path:
        sys.path.insert(0, scripts)
    from peers_dynamics import replay

    return replay(pin.buildModelFromUrdf(urdf), x0, t, control, substeps)


def replays_blow_up_alike(system, stand_in, t: np.ndarray, start: np.ndarray, size: float):
    """:func:`controls.follow.replay` of ``system`` and of its ``stand_in`` under constant
    controls of ``size`` (a cubic spline on ``t``) that drive the state out of the finite
    numbers: both say so, at the same knots, after a finite start; returns both replays."""
    from scipy.interpolate import CubicSpline

    from motionsketch_cli.controls.follow import replay

    spline = CubicSpline(t, np.full((len(t), system.p), size), axis=0)
    with np.errstate(all="ignore"):
        fast = replay(system, t, spline, start)
        slow = replay(stand_in, t, spline, start)
    assert not fast.finite and not slow.finite
    np.testing.assert_array_equal(np.isfinite(fast.x), np.isfinite(slow.x))
    assert np.isfinite(slow.x[:, 0]).all() and not np.isfinite(slow.x[:, -1]).any()
    return fast, slow


def replayed_miss(tmp_path, problem, solution) -> float:
    """|x(T) - goal| of a swing-up's stored landed torques (written to ``swing.h5``, the
    chain's URDF ``chain.urdf`` beside it) replayed by :func:`aba_replayed_end`."""
    import h5py

    from motionsketch_cli import write_result
    from motionsketch_cli.io.store import stored_control

    out = write_result(tmp_path / "swing.h5", solution)
    with h5py.File(out) as f:
        control = stored_control(f, "corrected")
        knots = f["corrected/knots_t"][()]
    end = aba_replayed_end(str(tmp_path / "chain.urdf"), problem.start, knots, control)
    return float(np.linalg.norm(end - problem.goal))


def assert_residual_jets(model, x: np.ndarray, p: np.ndarray, k: float, horizon: float,
                         first: float, second: float) -> tuple[np.ndarray, ...]:
    """``model.action_residuals``'s jets at the points x, p against central differences (step
    1e-6): r_x and r_p those of r to ``first`` relative, and the Hessians of L = |r|^2,
    2 (r_x^T r_x + C_xx) and 2 (r_x^T r_p + C_xp), those of its exact gradient 2 r_x^T r to
    ``second``.  Returns the jets (r, r_x, r_p, C_xx, C_xp)."""
    jets = model.action_residuals(x, p, k, horizon, 2)
    r, r_x, r_p, C_xx, C_xp = jets
    eps, eye = 1e-6, np.eye(x.shape[-1])

    def along(f, at_x: bool) -> np.ndarray:
        """The central differences of f(x, p) along each coordinate of x (or of p)."""
        steps = [(x + eps * e, p, x - eps * e, p) if at_x else (x, p + eps * e, x, p - eps * e)
                 for e in eye]
        return np.stack([(f(a, b) - f(c, d)) / (2 * eps) for a, b, c, d in steps], axis=-1)

    def residual(y, q):
        return model.action_residuals(y, q, k, horizon, 0)[0]

    def gradient(y, q):
        out = model.action_residuals(y, q, k, horizon, 1)
        return 2 * np.einsum("zra,zr->za", out[1], out[0])

    for fd, mine, tol in ((along(residual, True), r_x, first), (along(residual, False), r_p, first),
                          (along(gradient, True),
                           2 * (np.einsum("zra,zrb->zab", r_x, r_x) + C_xx), second),
                          (along(gradient, False),
                           2 * (np.einsum("zra,zrb->zab", r_x, r_p) + C_xp), second)):
        assert np.abs(fd - mine).max() <= tol * np.abs(fd).max()
    return jets


def compile_errors(tmp_path: Path, code: str) -> str | None:
    """The C compiler's complaints about ``code`` under -Wall -Werror -Wextra (with the
    native libraries' own flags), '' where it compiles cleanly; None where no compiler is
    found."""
    import subprocess

    from motionsketch_cli.native import lib

    cc = lib._compiler()
    if cc is None:
        return None
    c_file = tmp_path / "clean.c"
    c_file.write_text(code)
    done = subprocess.run([cc, *lib.FLAGS, "-Wall", "-Werror", "-Wextra", "-o",
                           str(tmp_path / "clean.so"), str(c_file), "-lm"],
                          capture_output=True, text=True, timeout=120)
    return "" if done.returncode == 0 else done.stderr
