"""Settings resolved once: the file's ``solver:`` block and ``metric.k`` with the command
line's overrides, checked, into the one value every stage reads; and the environment's
switches, read here and nowhere else.

Verification, Chow's check, the solvers, the store and the progress bar all read
the :class:`Settings` that :func:`resolve_settings` returns; the options of a
method live on the method (:class:`FlowOptions`, :class:`SteadyOptions`), native code's on
:class:`NativeOptions` (``MSKETCH_NATIVE``, ``--no-cache``), handed to the backend's build
and to the discretisation.  Model: diffrax's options on the solver value, scipy's
``validate_tol``.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.errors import ProblemValueError, shorten
from motionsketch_cli.spec import limits
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.solver import DISCRETISATIONS, METHODS

#: Environment variable naming the compile cache's folder.
CACHE_ENV = "MSKETCH_CACHE_DIR"
#: Environment variable: ``0`` keeps every model on the numpy path.
NATIVE_ENV = "MSKETCH_NATIVE"
#: Its values: off, and on (unset is on).
NATIVE_OFF, NATIVE_ON = ("0", "false", "no", "off"), ("", "1", "true", "yes", "on")
#: The compiled native libraries' folder inside the cache's.
NATIVE_FOLDER = "native"


def cache_dir() -> Path:
    """``$MSKETCH_CACHE_DIR``, else ``$XDG_CACHE_HOME/motionsketch``, else ``~/.cache/...``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionsketch"


@dataclass(frozen=True)
class NativeOptions:
    """Whether native code (C) may be built and used, and where its libraries live.

    ``enabled`` False (``MSKETCH_NATIVE=0``) keeps every model on the numpy path;
    ``folder`` None (``--no-cache``) builds each library in a temporary folder and removes
    it once loaded.  Resolved once (:func:`native_options`) and handed down: to the
    backend's build (the model's native terms) and to the discretisation (the Chebyshev
    Jacobian's assembler).
    """

    enabled: bool = True
    folder: Path | None = None


def native_options(*, use_cache: bool = True) -> NativeOptions:
    """The native switches of this process: ``MSKETCH_NATIVE`` (``0``: off) and the cache's
    folder (none with ``use_cache`` False, ``--no-cache``)."""
    raw = os.environ.get(NATIVE_ENV, "1").strip().lower()
    if raw not in NATIVE_OFF + NATIVE_ON:  # `off` read as on would be a switch ignored
        raise ProblemValueError(f"expected 0 (numpy only) or 1, got `{shorten(raw)}`",
                                field=f"${NATIVE_ENV}")
    enabled = raw not in NATIVE_OFF
    return NativeOptions(enabled=enabled,
                         folder=cache_dir() / NATIVE_FOLDER if use_cache else None)


#: The native switches of the problem being read, where its command gave them.
_READING: contextvars.ContextVar[NativeOptions | None] = contextvars.ContextVar(
    "msketch_reading_native", default=None)


@contextlib.contextmanager
def reading_with(native: NativeOptions) -> Iterator[None]:
    """Read a problem with the command's native switches (``--no-cache``: no folder), so that
    what its reading builds or fits (a planner's collision check, a mesh's spheres) writes
    nothing where the command writes nothing."""
    token = _READING.set(native)
    try:
        yield
    finally:
        _READING.reset(token)


def reading_native() -> NativeOptions:
    """The native switches of the problem being read (:func:`reading_with`), else this
    process's (:func:`native_options`)."""
    return _READING.get() or native_options()


@dataclass(frozen=True)
class FlowOptions:
    """How the GHF (eq. 9) is integrated in s (:func:`solvers.flow.solve_flow`).

    ``s_max`` the flow time to stop at, ``snapshots`` curves stored at evenly
    spaced s, ``rtol``/``atol`` the tolerances and ``integrator`` (BDF, Radau)
    of the implicit integrator, ``max_steps`` its step budget.
    """

    s_max: float = 4.0
    snapshots: int = 41
    rtol: float = 1e-6
    atol: float = 1e-9
    integrator: str = "BDF"
    max_steps: int = 20000


@dataclass(frozen=True)
class SteadyOptions:
    """The steady solve (:func:`solvers.steady.solve_steady`): the warm-up's backward-Euler steps of
    the flow to s = ``warm_s`` at k = min(k, ``warm_k``), then continuation in k, on
    ``discretisation`` (``chebyshev``: ``nodes`` Chebyshev nodes, None for adaptive;
    ``differences``: the grid's points)."""

    warm_s: float = 0.1
    warm_k: float = 30.0
    discretisation: str = "chebyshev"
    nodes: int | None = None
    warm_ds_max: float | None = None
    natural: bool = False
    warm_ds0: float = 1e-3
    descent: bool = False
    #: Where the steady solve's route does not finish, the others' in turn
    #: (``solver.fallback``: :func:`pipeline._with_fallback`).
    fallback: bool = False


@dataclass(frozen=True)
class Settings:
    """Everything a solve was asked for, resolved and checked.

    Attributes
    ----------
    k : float
        The penalty (eq. 8), from ``metric.k`` or ``--k``.
    form : str
        The metric's form (seed, energy, projector).
    points : int
        Grid points in t in [0, 1], ends included.
    method : str
        ``flow``, ``steady`` or ``auto``.
    correct : bool
        Land the controls exactly on the goal (:mod:`landing`).
    flow, steady : FlowOptions, SteadyOptions
    tolerance : float
        The delivered path's largest final-state error that reaches the goal
        (``solver.tolerance``); above it the solve is ``missed``.
    max_memory : int
        The memory ceiling the solve was checked against (bytes: ``--max-memory``, else
        :func:`limits.max_memory`), which also bounds its landing's finer grids.
    """

    k: float
    form: str
    points: int
    method: str
    correct: bool
    flow: FlowOptions
    steady: SteadyOptions
    landing: str = "change"
    landing_points: int = 0
    tolerance: float = 1e-6
    native: NativeOptions = field(default_factory=native_options)
    max_memory: int = limits.DEFAULT_MAX_MEMORY

    @property
    def t(self) -> np.ndarray:
        """The grid in t, shape (points,)."""
        return np.linspace(0.0, 1.0, self.points)


def resolve_settings(
    problem: Problem, n: int | None = None, *, points: int | None = None,
    s_max: float | None = None, snapshots: int | None = None, method: str | None = None,
    correct: bool | None = None, k: float | None = None, max_memory: int | None = None,
    discretisation: str | None = None, nodes: int | None = None,
    native: NativeOptions | None = None, tolerance: float | None = None,
) -> Settings:
    """The problem's settings with the overrides applied (``None``: the file's value).

    Every override is checked against the file's own rules (:data:`limits.RANGES`),
    and the solve's estimated memory (:func:`limits.solve_memory`, n states; default
    the problem's) against ``max_memory`` (bytes; default :func:`limits.max_memory`),
    before anything is allocated.  ``native``: the native switches (default: this
    process's, :func:`native_options`).

    Raises
    ------
    ProblemValueError
        Naming the option (``--points``) or the field (``solver.points``).
    """
    if method is not None and method not in METHODS:
        raise ProblemValueError(f"expected one of {', '.join(METHODS)}, got `{method}`",
                                field="--method")
    if discretisation is not None and discretisation not in DISCRETISATIONS:
        raise ProblemValueError(f"expected one of {', '.join(DISCRETISATIONS)}, got "
                                f"`{discretisation}`", field="--discretisation")
    for key, value, integer in (("solver.points", points, True), ("solver.s_max", s_max, False),
                                ("solver.snapshots", snapshots, True), ("metric.k", k, False),
                                ("solver.nodes", nodes or None, True),
                                ("solver.tolerance", tolerance, False)):
        check_option(key, value, integer=integer)
    raw = problem.solver.replace(points=points, s_max=s_max, snapshots=snapshots,
                                 method=method, correct=correct, discretisation=discretisation,
                                 nodes=nodes, tolerance=tolerance)
    settings = Settings(
        k=float(problem.k if k is None else k), form=problem.form, points=raw.points,
        method=raw.method, correct=raw.correct, landing=raw.landing,
        landing_points=raw.landing_points, tolerance=raw.tolerance,
        flow=FlowOptions(s_max=raw.s_max, snapshots=raw.snapshots, rtol=raw.rtol,
                         atol=raw.atol, integrator=raw.integrator, max_steps=raw.max_steps),
        steady=SteadyOptions(warm_s=raw.warm_s, warm_k=raw.warm_k,
                             discretisation=raw.discretisation, nodes=raw.nodes or None,
                             warm_ds_max=raw.warm_ds_max or None, warm_ds0=raw.warm_ds0,
                             natural=raw.newton_test == "natural", descent=raw.descent,
                             fallback=raw.fallback and raw.method == "steady"),
        native=native_options() if native is None else native,
    )
    n = problem.n if n is None else n
    need = limits.solve_memory(n, settings.points, settings.flow.snapshots)
    limit = limits.max_memory() if max_memory is None else max_memory
    settings = replace(settings, max_memory=limit)
    if need > limit:
        overridden = points is not None
        field = "--points" if overridden else "solver.points"
        raise ProblemValueError(
            f"the solve would need about {need / 2**30:.3g} GiB (N = {settings.points} points, "
            f"n = {n} states, {settings.flow.snapshots} snapshots), more than the limit of "
            f"{limit / 2**30:.3g} GiB; use fewer points or snapshots, or raise the limit with "
            f"--max-memory or ${limits.MEMORY_ENV} (GiB)",
            source=None if overridden else problem.source, field=field,
            line=None if overridden else problem.line_of(field))
    return settings


def check_option(key: str, value: Any, *, integer: bool = False) -> None:
    """Check a command-line or keyword override of the field ``key`` (``solver.points``)
    against the file's own rules; the error names the option (``--points``)."""
    if value is None:
        return
    option = "--" + key.split(".")[-1].replace("_", "-")
    why = limits.out_of_range(key, value)
    if why is None and integer and not (isinstance(value, int) and not isinstance(value, bool)):
        why = f"expected a whole number, got {value}"
    if why:
        raise ProblemValueError(why, field=option)
