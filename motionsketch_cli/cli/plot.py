"""Figures of a stored result (matplotlib only), like the seed's Figs. 2-7.

Each panel shows two state coordinates: the sketch, a few intermediate curves
of the flow, the planned path (the last curve) and the followed path (the
controls integrated from the start).
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from motionsketch_cli.errors import OutputError, display_path, printable, shorten
from motionsketch_cli.io.atomic import check_target, write_atomically
from motionsketch_cli.io.store import StoredResult
from motionsketch_cli.spec.obstacles import Obstacle

#: The format of a figure named without a suffix (or written into a folder).
DEFAULT_FORMAT = "png"


def _matplotlib():
    """matplotlib on its Agg backend, whatever ``$MPLBACKEND`` says: figures go to files, and
    a backend name matplotlib does not know made its import raise."""
    os.environ["MPLBACKEND"] = "Agg"
    import matplotlib

    matplotlib.use("Agg")
    return matplotlib


def _drawn(draw, *args, **kwargs) -> Path:
    """``draw(*args, **kwargs)``, matplotlib's failures on the numbers of a file turned into
    one line: values near the largest float (1e308) overflow its ticks' arithmetic."""
    try:
        return draw(*args, **kwargs)
    except (OverflowError, ValueError) as exc:
        raise OutputError(f"cannot draw its numbers (matplotlib: {shorten(exc, 80)}); they "
                          "are too large for a figure") from None


def figure_formats() -> list[str]:
    """The file formats matplotlib writes here (png, pdf, svg, ...; jpg with Pillow)."""
    _matplotlib()
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def figure_path(output: Path, stem: str, *, avoid: Iterable[tuple[Path, str]] = ()) -> Path:
    """The file a figure asked for as ``-o OUTPUT`` is written to, checked before any work:
    into a folder as ``STEM.png``, a name without a suffix gets ``.png``, a suffix must be
    a format matplotlib writes; and the file must be no input of ``avoid``, no symbolic
    link, no pipe or device (:func:`io.atomic.check_target`).

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    if output.is_dir() and not output.is_symlink():
        output = output / f"{stem}.{DEFAULT_FORMAT}"
    elif not output.suffix:
        output = output.with_name(f"{output.name}.{DEFAULT_FORMAT}")
    check_target(output, avoid=avoid, hint="give another figure name with `-o`")
    figure_format(output)
    return output


def _save(fig, output: Path) -> Path:
    """Render ``fig`` in memory in the format of ``output``'s suffix and write it atomically
    (never through a symbolic link, never half a file)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format=output.suffix[1:].lower() or DEFAULT_FORMAT, dpi=120)
    finally:
        plt.close(fig)
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the folder `{display_path(output.parent)}`: "
                          f"{exc.strerror or exc}", source=display_path(output)) from None
    write_atomically(output, buffer.getbuffer())
    return output


def literal(text: object) -> str:
    """A string from a file as a figure's text, literally: printable (:func:`errors.printable`)
    and its ``$`` escaped, so that mathtext (``$\\frac{a}{$``) is neither drawn nor parsed
    (a name that is not valid mathtext made matplotlib raise while it saved)."""
    return printable(text).replace("$", r"\$")


#: The figures' settings whatever the user's matplotlibrc says: no LaTeX for labels that come
#: from a file (``text.usetex`` would hand a state name to latex).
RC = {"text.usetex": False}


def figure_format(output: str | Path) -> None:
    """Refuse, before anything is drawn, a figure file whose extension names no format
    matplotlib writes (a file without an extension is written as PNG)."""
    suffix = Path(output).suffix[1:].lower()
    formats = figure_formats()
    if suffix and suffix not in formats:
        raise OutputError(f"`.{printable(suffix)}` is not a figure format; give a file name "
                          f"ending in one of .{', .'.join(formats)}",
                          source=display_path(output), field="--output")


def default_pairs(state: Sequence[str]) -> list[tuple[int, int]]:
    """The first two coordinates, then the last two (th1-th2 of the arm) if different."""
    n = len(state)
    if n < 2:
        return [(0, 0)]
    pairs = [(0, 1)]
    if n >= 4:
        pairs.append((n - 2, n - 1))
    elif n == 3:
        pairs.append((0, 2))
    return pairs


def _draw_obstacle(ax, obstacle: Obstacle, i: int, j: int) -> None:
    """Draw ``obstacle`` on the (i, j) panel if it lives in (a superset of) those coordinates:
    its outline filled, its margin's dotted (:meth:`spec.obstacles.Obstacle.outline`)."""
    from matplotlib.patches import Polygon

    if i not in obstacle.coords or j not in obstacle.coords:
        return
    a, b = obstacle.coords.index(i), obstacle.coords.index(j)
    ax.add_patch(Polygon(obstacle.outline(a, b), closed=True, facecolor="0.35", alpha=0.45,
                         edgecolor="k", zorder=0))
    if obstacle.margin:
        ax.add_patch(Polygon(obstacle.outline(a, b, inflated=True), closed=True, fill=False,
                             ls=":", ec="k"))


def _draw_frame(ax, name: str, paths: dict[str, np.ndarray],
                obstacles: tuple[Obstacle, ...]) -> None:
    """A robot's task frame in the world: its planned and followed paths, and the workspace
    obstacles kept from it (spheres as wireframes, boxes as their edges)."""
    styles = {"planned": dict(color="C0", lw=2.2), "followed": dict(color="C3", lw=1.2, ls="-."),
              "corrected": dict(color="C2", lw=1.0, ls=":")}
    for which, xyz in paths.items():
        ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], label=literal(which), **styles.get(which, {}))
    first = paths.get("planned", next(iter(paths.values())))
    ax.scatter(*first[0], color="k", s=12)
    ax.scatter(*first[-1], color="k", marker="*", s=40)
    _world(ax, obstacles, f"{name} in the world")


def _world(ax, obstacles: Iterable[Obstacle], title: str) -> None:
    """A 3-D panel's workspace obstacles (a box's edges, a sphere's meridians and
    parallels), its axes, title and legend."""
    for o in obstacles:
        for line in o.edges():
            ax.plot(*line.T, color="0.35", lw=0.5)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(literal(title))
    ax.legend(fontsize=7, loc="upper left")


#: The poses of the body drawn along the delivered path (the start and the goal among them).
BODY_POSES = 5


def _draw_body(ax, body: dict[str, np.ndarray], obstacles: tuple[Obstacle, ...]) -> None:
    """A robot's collision spheres at :data:`BODY_POSES` poses along the delivered path
    (their centres, each marker's area after its radius), and the workspace obstacles."""
    centres, radius = body["delivered"], body["radius"]
    poses = np.unique(np.linspace(0, len(centres) - 1, BODY_POSES).round().astype(int))
    cmap = _matplotlib().colormaps["viridis"]
    size = 4e4 * radius**2  # points^2: about the radius at a metre's scale
    for k, i in enumerate(poses):
        xyz = centres[i]
        ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], s=size, alpha=0.35,
                   color=cmap(k / max(len(poses) - 1, 1)),
                   label=literal("start" if i == 0 else "goal" if i == poses[-1]
                                 else f"t = {i / (len(centres) - 1):.2g}"))
    # each shape once (a body's obstacles are one per sphere radius, grown by it)
    _world(ax, {o.describe(): o for o in reversed(obstacles)}.values(),
           f"{len(radius)} collision spheres along the delivered path")


def plot_result(
    result: StoredResult,
    output: str | Path,
    *,
    pairs: Sequence[tuple[int, int]] | None = None,
    curves: int = 5,
) -> Path:
    """Draw ``result`` to ``output`` (any format matplotlib writes: png, pdf, svg; see
    :func:`figure_path`), written atomically, its names drawn as plain text
    (:func:`literal`); returns the path written."""
    matplotlib = _matplotlib()
    figure_format(output)
    with matplotlib.rc_context(RC):
        return _drawn(_plot_result, result, output, pairs=pairs, curves=curves)


def _plot_result(result: StoredResult, output: str | Path, *,
                 pairs: Sequence[tuple[int, int]] | None, curves: int) -> Path:
    import matplotlib.pyplot as plt

    pairs = list(pairs) if pairs else default_pairs(result.state)
    # a robot: one 3-D panel per task frame, in the world, and one of its collision spheres
    extra = len(result.frames) + (result.body is not None)
    fig, axes = plt.subplots(1, len(pairs) + extra, figsize=(5.2 * (len(pairs) + extra), 4.8),
                             squeeze=False)
    for k, (name, paths) in enumerate(result.frames.items()):
        index = len(pairs) + k
        axes[0][index].remove()
        _draw_frame(fig.add_subplot(1, len(pairs) + extra, index + 1, projection="3d"), name,
                    paths, result.workspace_obstacles)
    if result.body is not None:
        axes[0][-1].remove()
        _draw_body(fig.add_subplot(1, len(pairs) + extra, len(pairs) + extra,
                                   projection="3d"), result.body, result.workspace_obstacles)
    axes = [list(axes[0][: len(pairs)])]
    S = len(result.s)
    # the flow moves fastest at small s: space the drawn curves geometrically in s
    middle = np.unique(np.geomspace(1, max(S - 2, 1), curves).round().astype(int)) \
        if curves and S > 2 else np.array([], dtype=int)
    cmap = plt.get_cmap("viridis")
    if result.solver.get("newton_converged"):  # steady or auto: the plan is the limit s -> oo
        planned = literal(f"planned ({result.solver.get('method')}, s → ∞)")
    else:
        planned = f"planned (s = {result.s[-1]:.3g})"
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        v = result.v
        ax.plot(v[0, :, i], v[0, :, j], color="0.6", ls="--", lw=1.2, label="sketch (s = 0)")
        for idx in middle:
            ax.plot(v[idx, :, i], v[idx, :, j], color=cmap(idx / max(S - 1, 1)), lw=0.8,
                    alpha=0.8, label=f"s = {result.s[idx]:.3g}")
        ax.plot(result.planned[:, i], result.planned[:, j], color="C0", lw=2.2,
                label=planned)
        ax.plot(result.followed[:, i], result.followed[:, j], color="C3", lw=1.4, ls="-.",
                label="followed, GHF controls" if result.corrected_x is not None
                else "followed (controls integrated)")
        if result.corrected_x is not None:  # what is delivered: the landed controls' path
            ax.plot(result.corrected_x[:, i], result.corrected_x[:, j], color="C2", lw=1.6,
                    ls=":", label="followed, landed controls (delivered)")
        for o in result.obstacles:
            _draw_obstacle(ax, o, i, j)
        ax.plot(*result.planned[0, [i, j]], "ko", ms=5)
        ax.plot(*result.planned[-1, [i, j]], "k*", ms=9)
        ax.set_xlabel(literal(result.state[i]))
        ax.set_ylabel(literal(result.state[j]))
        ax.set_title(literal(f"{result.name}: {result.state[i]}-{result.state[j]} plane"))
        ax.grid(alpha=0.3)
        ax.set_aspect("equal", adjustable="datalim")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return _save(fig, Path(output))


def plot_sweep(rows: list[dict], keys: list[str], output: Path, *, x: str | None = None,
               y: str = "final_state_error") -> Path:
    """A sweep's ``y`` (default the pure GHF's final-state error) against the override ``x``
    (default ``metric.k`` where swept, else the first key), one line per combination of
    the other overrides and per problem, log-log where the values allow."""
    matplotlib = _matplotlib()
    figure_format(output)
    with matplotlib.rc_context(RC):
        return _drawn(_plot_sweep, rows, keys, output, x=x, y=y)


def _plot_sweep(rows: list[dict], keys: list[str], output: Path, *, x: str | None,
                y: str) -> Path:
    import matplotlib.pyplot as plt

    x = x or ("metric.k" if "metric.k" in keys else keys[0])
    # the other swept keys name the lines; one the sweep held fixed (--method) does not
    others = [k for k in keys if k != x and len({str(row.get(k)) for row in rows}) > 1]
    series: dict[tuple, list[tuple[float, float]]] = {}
    for row in rows:
        try:
            xv, yv = float(row[x]), float(row[y])
        except (KeyError, TypeError, ValueError):
            continue
        label = (row.get("problem", ""),) + tuple(row.get(k) for k in others)
        series.setdefault(label, []).append((xv, yv))
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    def order(item: tuple) -> tuple:  # numbers by value (100 before 1000), then text
        return tuple((0, float(v), "") if isinstance(v, (int, float)) else (1, 0.0, str(v))
                     for v in item[0])

    for label, points in sorted(series.items(), key=order):
        points.sort()
        xs, ys = zip(*points, strict=True)
        text = ", ".join([str(label[0])] * (len({lab[0] for lab in series}) > 1)
                         + [f"{k.split('.')[-1]} = {v:g}" if isinstance(v, float) else
                            f"{k.split('.')[-1]} = {v}" for k, v in zip(others, label[1:],
                                                                      strict=True)])
        ax.plot(xs, ys, marker="o", label=literal(text) if text else None)
    values = [v for pts in series.values() for _, v in pts]
    xs_all = [u for pts in series.values() for u, _ in pts]
    if values and min(values) > 0:
        ax.set_yscale("log")
    if xs_all and min(xs_all) > 0 and max(xs_all) / min(xs_all) > 10:
        ax.set_xscale("log")
    ax.set_xlabel(literal(x))
    ax.set_ylabel(literal(y.replace("_", " ")))
    ax.grid(True, which="both", alpha=0.3)
    if any(label for label in series) and (others or len(series) > 1):
        ax.legend(fontsize=8)
    ax.set_title(literal("sweep: " + y.replace("_", " ") + f" against {x}"))
    fig.tight_layout()
    return _save(fig, Path(output))
