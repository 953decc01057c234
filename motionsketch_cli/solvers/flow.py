"""The geometric heat flow (eq. 9) by the method of lines, integrated implicitly in s.

    dv/ds = v_tt + Gamma(v)(v_t, v_t),   v(0, s) = start,  v(1, s) = goal,

on N grid points t_i = i h, h = 1/(N-1), with second-order central differences

    v_tt ~ (v_{i+1} - 2 v_i + v_{i-1}) / h^2,   v_t ~ (v_{i+1} - v_{i-1}) / (2h).

The unknowns are the interior points, ordered point by point, so the Jacobian
is block-tridiagonal with n x n blocks

    d f_i / d v_i     = -2/h^2 I + dA/dx(v_i, v_t,i)
    d f_i / d v_{i+1} =  1/h^2 I + dA/dp(v_i, v_t,i) / (2h)
    d f_i / d v_{i-1} =  1/h^2 I - dA/dp(v_i, v_t,i) / (2h)

assembled exactly from the Lagrangian's blocks (:mod:`lagrangian`, no finite
differences); the BDF (:mod:`integrators.bdf`, scipy's method step for step) factorises
its Newton matrix I - c J in LAPACK's banded storage, scipy's Radau (``integrator: Radau``)
takes J as a sparse matrix.  The flow is stiff -- an explicit step needs ds < h^2/2 -- hence
the implicit integrator.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli import interrupts
from motionsketch_cli.controls.table import admissibility
from motionsketch_cli.discretise.differences import Grid, band_positions
from motionsketch_cli.factors import BandedLU
from motionsketch_cli.integrators.bdf import BDF
from motionsketch_cli.lagrangian import Lagrangian, Riemannian
from motionsketch_cli.lazy import library
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import check_along
from motionsketch_cli.status import Status

if TYPE_CHECKING:
    import scipy.integrate as integrate
    import scipy.sparse as sps

    from motionsketch_cli.spec.settings import FlowOptions
else:  # imported at the first flow (a steady solve needs neither); scipy.integrate only for
    # Radau (0.2 s: the BDF is the project's own, :mod:`integrators.bdf`)
    integrate = library("scipy.integrate")
    sps = library("scipy.sparse")

#: Curves larger than this (in any coordinate) count as diverged.
BLOWUP = 1e8
#: A flow that moves the curve by less than this (relative) is stationary.
STATIONARY = 1e-9
#: An admissibility residual above this is "not admissible" for the stationarity message.
INADMISSIBLE = 1e-3


@dataclass(frozen=True)
class FlowResult:
    """The GHF history of one solve (scipy's ``OdeResult`` in spirit).

    Attributes
    ----------
    t : ndarray, shape (N,)
    s : ndarray, shape (S,)
        Flow times of the stored snapshots; the last is where the flow stopped.
    v : ndarray, shape (S, N, n)
        The curve at each snapshot; ``v[-1]`` is the last good curve.
    status : Status
        ``finished`` (reached s_max), ``stationary`` (the flow does not move an
        inadmissible sketch), ``diverged``, ``rank_lost``, ``integrator_failed``,
        ``stalled`` (``max_steps`` reached) or ``interrupted``.
    message : str
    k : float
    s_max : float
        The flow time it was asked to reach.
    nfev, njev, nlu, steps : int
        Right-hand-side and Jacobian evaluations, LU factorisations, steps.
    wall_time_s : float
        Time of the flow alone.
    """

    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    status: Status
    message: str
    k: float
    s_max: float
    nfev: int
    njev: int
    nlu: int
    steps: int
    wall_time_s: float

    @property
    def success(self) -> bool:
        return self.status is Status.FINISHED

    @property
    def path(self) -> np.ndarray:
        """The final curve v(t, s_end), shape (N, n)."""
        return self.v[-1]

    @property
    def stats(self) -> dict[str, int | float]:
        """Counts and wall time, under the names the result file stores them by."""
        return {"steps": self.steps, "nfev": self.nfev, "njev": self.njev, "nlu": self.nlu,
                "flow_wall_time_s": self.wall_time_s}


class MethodOfLines:
    """Right-hand side and block-tridiagonal Jacobian of the method of lines, at any k.

    The flow is M v_s = R(v) (:mod:`lagrangian`): v_s = M^-1 R = v_tt + A(v, v_t)
    with A = M^-1 b = M^-1 R(x, p, 0).
    """

    def __init__(self, grid: Grid, lagrangian: Lagrangian) -> None:
        self.grid, self.lagrangian = grid, lagrangian
        M, n = grid.M, grid.n
        # BSR layout: block row i holds blocks (i, i-1), (i, i), (i, i+1) where they exist;
        # `order` picks them from the stacked [lower; diag; upper] blocks of all rows.
        rows = np.repeat(np.arange(M), 3)
        cols = rows + np.tile([-1, 0, 1], M)
        stacked = rows + np.tile([0, M, 2 * M], M)  # row i's lower, diag, upper in the stack
        inside = (cols >= 0) & (cols < M)
        self.indices = cols[inside].astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[inside], minlength=M))]
                                     ).astype(np.int32)
        self.order = stacked[inside].astype(np.intp)
        self.I = np.eye(n)

    def curve(self, y: np.ndarray) -> np.ndarray:
        return self.grid.curve(y)

    def rhs(self, y: np.ndarray, k: float) -> np.ndarray:
        """dv/ds at the interior points, flattened (eq. 9): v_tt + G^-1 b, b as in eq. (10)."""
        x, v_t, v_tt = self.grid.points(y)
        G, b = self.lagrangian.split(x, v_t, k)
        return (v_tt + np.linalg.solve(G, b[..., None])[..., 0]).ravel()

    def jacobian(self, y: np.ndarray, k: float) -> sps.csc_matrix:
        """The exact block-tridiagonal Jacobian of :meth:`rhs`."""
        M, n = self.grid.M, self.grid.n
        return sps.bsr_matrix((self.jacobian_blocks(y, k), self.indices, self.indptr),
                              shape=(M * n, M * n)).tocsc()

    def tridiagonal(self, y: np.ndarray, k: float) -> tuple[np.ndarray, ...]:
        """The Jacobian of :meth:`rhs` as its block rows' (lower, diagonal, upper) blocks,
        each (M, n, n) (the first lower and the last upper block outside the matrix)."""
        x, v_t, _ = self.grid.points(y)
        _, _, Ax, Ap = self.lagrangian.flow_linearisation(x, v_t, k)
        h = self.grid.h
        h2 = h**2
        return self.I / h2 - Ap / (2 * h), -2 * self.I / h2 + Ax, self.I / h2 + Ap / (2 * h)

    def factor(self, c: float, blocks: tuple[np.ndarray, ...]) -> BandedLU:
        """LAPACK's banded LU of I - c J, J given by :meth:`tridiagonal`'s blocks (bandwidth
        2n - 1; on the car's 2392 unknowns 0.28 ms where SuperLU took 1.97, its solves 0.07
        against 0.13 ms)."""
        M, n = self.grid.M, self.grid.n
        lower, diag, upper = band_positions(M, n)
        bandwidth = 2 * n - 1
        ab = np.zeros((3 * bandwidth + 1, M * n))
        flat = ab.reshape(-1)
        flat[lower] = (-c * blocks[0][1:]).ravel()
        flat[diag] = (self.I - c * blocks[1]).ravel()
        flat[upper] = (-c * blocks[2][:-1]).ravel()
        return BandedLU(ab, bandwidth)

    def jacobian_blocks(self, y: np.ndarray, k: float) -> np.ndarray:
        """The n x n blocks of the Jacobian, in the BSR order of ``indices``/``indptr``.

        With A = M^-1 b: dA/dx = M^-1 (db/dx - dM[.] A) and dA/dp = M^-1 db/dp, which are
        the Jacobians R_x, R_p of R = M a + b at a = -A, multiplied by M^-1.
        """
        return np.concatenate(self.tridiagonal(y, k))[self.order]


class _Snapshots:
    """The curves stored along s: kept in memory, or handed to ``sink`` as they come.

    With a sink only the first and the latest curve are kept, so that memory
    stays proportional to N n however many snapshots a long flow stores.
    """

    def __init__(self, sink: Callable[[float, np.ndarray], None] | None) -> None:
        self.sink = sink
        self.s: list[float] = []
        self.v: list[np.ndarray] = []

    def add(self, s: float, v: np.ndarray) -> None:
        if self.sink is not None:
            self.sink(s, v)
            if len(self.v) == 2:
                self.s.pop()
                self.v.pop()
        self.s.append(s)
        self.v.append(v)

    @property
    def last_s(self) -> float:
        return self.s[-1]

    @property
    def last(self) -> np.ndarray:
        return self.v[-1]


def stationary(model: Model, v0: np.ndarray, v: np.ndarray, t: np.ndarray,
               horizon: float = 1.0) -> str | None:
    """Why the sketch ``v0`` is stuck, if solving moved it only to ``v`` (by at most
    1e3 STATIONARY relative) and it is not admissible (over the ``horizon``); None if it is
    not stuck."""
    moved = float(np.abs(v - v0).max())
    if moved > 1e3 * STATIONARY * max(1.0, float(np.abs(v0).max())):
        return None
    residual = admissibility(model, v, t, horizon)
    return stationary_message(residual, moved) if residual > INADMISSIBLE else None


def stationary_message(residual: float, moved: float = 0.0) -> str:
    return (f"the flow does not move the sketch (largest change {moved:.2g}), which is not "
            f"admissible (residual {residual:.2g}): it sits on a stationary point of the flow "
            "(a straight line often does) and its controls would be meaningless; bend it, "
            "e.g. `sketch: perturb: 0.1`")


def solve_flow(
    model: Model,
    v0: np.ndarray,
    *,
    k: float,
    options: FlowOptions,
    lagrangian: Lagrangian | None = None,
    progress: Callable[[float], None] | None = None,
    on_snapshot: Callable[[float, np.ndarray], None] | None = None,
    horizon: float = 1.0,
) -> FlowResult:
    """Integrate the GHF (eq. 9) from the curve ``v0`` to ``options.s_max``.

    Parameters
    ----------
    model : Model
    v0 : ndarray, shape (N, n)
        The initial curve (the sketch on the grid); its ends are held fixed.
    k : float
        The penalty (eq. 8).
    options : FlowOptions
        s_max, number of snapshots, tolerances, integrator, step budget
        (:class:`spec.settings.FlowOptions`).
    lagrangian : Lagrangian, optional
        What the flow minimises; default the energy of the model's metric.
    progress : callable, optional
        Called with the current s after every step.
    on_snapshot : callable, optional
        Called with (s, v) for every stored curve as it is produced (streaming to
        a file); the result then holds only the first and the last curve.
    horizon : float
        The final time T of a system with drift (t is its fraction): for the stationarity
        test's admissibility.

    Returns
    -------
    FlowResult
        Never raises for a failing flow: divergence, a rank loss of F, an
        integrator failure or Ctrl-C end the flow early with ``status`` and
        ``message`` set and the snapshots computed so far.
    """
    lagrangian = lagrangian or Riemannian(model)
    v0 = np.asarray(v0, dtype=float)
    N = v0.shape[0]
    grid = Grid(N, v0[0], v0[-1])
    t = grid.t
    lines = MethodOfLines(grid, lagrangian)
    s_out = np.linspace(0.0, options.s_max, options.snapshots)
    begin = time.perf_counter()
    snaps = _Snapshots(on_snapshot)
    snaps.add(0.0, v0.copy())
    scale = max(1.0, float(np.abs(v0).max()))

    def result(status: Status, message: str, **counts: int) -> FlowResult:
        return FlowResult(t=t, s=np.array(snaps.s), v=np.stack(snaps.v), status=status,
                          message=message, k=float(k), s_max=options.s_max,
                          wall_time_s=time.perf_counter() - begin, **counts)

    if np.abs(lines.rhs(v0[1:-1].ravel(), k)).max() <= STATIONARY * scale:
        residual = admissibility(model, v0, t, horizon)
        if residual > INADMISSIBLE:
            return result(Status.STATIONARY, stationary_message(residual), nfev=1, njev=0,
                          nlu=0, steps=0)
    if options.integrator == "BDF":
        solver = BDF(lambda s, y: lines.rhs(y, k), 0.0, v0[1:-1].ravel(), options.s_max,
                     rtol=options.rtol, atol=options.atol,
                     jac=lambda s, y: lines.tridiagonal(y, k), factor=lines.factor)
    else:
        solver = integrate.Radau(lambda s, y: lines.rhs(y, k), 0.0, v0[1:-1].ravel(),
                                 options.s_max, rtol=options.rtol, atol=options.atol,
                                 jac=lambda s, y: lines.jacobian(y, k))
    status, message, steps = Status.FINISHED, f"reached s_max = {options.s_max:g}", 0
    next_out = 1
    try:
        while solver.status == "running":
            try:
                step_message = solver.step()
            except (np.linalg.LinAlgError, RuntimeError) as exc:
                # numpy's solve (G singular) or scipy's splu ("Factor is exactly singular")
                status = Status.RANK_LOST
                message = (f"the metric became singular near s = {solver.t:.4g} ({exc}); "
                           "F lost rank or G under- or overflowed: try another sketch, a "
                           "smaller k or more points")
                break
            steps += 1
            if steps >= options.max_steps and solver.status == "running":
                status = Status.STALLED
                message = (f"the maximum number of steps was reached at s = {solver.t:.4g} of "
                           f"{options.s_max:g}; try increasing `solver.max_steps` "
                           f"({options.max_steps}), fewer `points` or a smaller `k`")
                break
            if solver.status == "failed":
                status = Status.INTEGRATOR_FAILED
                message = (f"the integrator failed at s = {solver.t:.4g}: {step_message}; "
                           "at large k this is often a grid too coarse for k (try more "
                           "`points` or a smaller `k`)")
                break
            y = solver.y
            if not np.isfinite(y).all() or np.abs(y).max() > BLOWUP:
                status = Status.DIVERGED
                message = (f"the curve diverged at s = {solver.t:.4g} (non-finite or above "
                           f"{BLOWUP:g}); try a smaller k, more points or another sketch")
                break
            if next_out < len(s_out) and s_out[next_out] <= solver.t:
                dense = solver.dense_output()
                while next_out < len(s_out) and s_out[next_out] <= solver.t:
                    v = lines.curve(dense(s_out[next_out]))
                    why = check_along(model, v, t)
                    if why:
                        status = Status.RANK_LOST
                        message = f"at s = {s_out[next_out]:.4g}: {why}"
                        break
                    snaps.add(float(s_out[next_out]), v)
                    next_out += 1
                if status is not Status.FINISHED:
                    break
            if progress is not None:
                progress(float(solver.t))
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM (interrupts.install)
        status = Status.INTERRUPTED
        message = (f"interrupted ({interrupts.name(exc)}) at s = {solver.t:.4g}; the curves up "
                   "to then are kept")
    if status in (Status.INTERRUPTED, Status.INTEGRATOR_FAILED, Status.STALLED) \
            and solver.t > snaps.last_s and np.isfinite(solver.y).all():
        snaps.add(float(solver.t), lines.curve(solver.y))  # the last accepted state is good
    if status is Status.FINISHED:
        why = stationary(model, v0, snaps.last, t, horizon)
        if why:
            status, message = Status.STATIONARY, why
    return result(status, message, nfev=int(solver.nfev), njev=int(solver.njev),
                  nlu=int(solver.nlu), steps=steps)
