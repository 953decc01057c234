"""``msketch view RESULT.h5 [-o FILE.html]``: one self-contained HTML page of a result
(issue 32, deliverable 3), drawn with Plotly (the ``viewer`` extra; plotly.js inlined, so the
page needs no network).

What it shows:

* a robot (a result with ``skeleton/``, ``body/`` or ``frames/``): its joints and links (and
  its collision spheres, where it has them in use) in 3-D moving along the delivered path (a
  time slider, play and pause; the times the trajectory's where the result is timed), the
  world's shapes as wire frames, the task frames' planned, followed and landed paths, and a
  plane or a line task as a translucent patch through the frame's start;
* every result: the flow's curves on an s slider over a pair of states (chosen from a list),
  the sketch deforming into the plan (the seed's Figs. 2-7), with the planned, followed and
  landed paths and the obstacles of those states;
* the controls and |followed - planned| over t.

Safe with a file from someone else: the page carries a Content-Security-Policy that allows
no network request of any kind (``default-src 'none'``: scripts and styles inline only,
images from data: and blob: URLs), the data sits in a ``<script type="application/json">``
with every ``<``, ``>`` and ``&`` written as a JSON escape (no text of the file can close the
element), and every name or message from the file is HTML-escaped where it is shown (the
page's title and heading, Plotly's labels, which read a few HTML tags).  The page script is
``viewer.js`` beside this module.  Numbers are rounded to 6 significant digits, the curves
to at most :data:`MAX_POINTS` points, the flow to at most :data:`MAX_SNAPSHOTS` curves (and
:data:`MAX_FLOW_NUMBERS` numbers) and the robot to :data:`MAX_FRAMES` poses: a page's size is
bounded whatever the result's.
"""

from __future__ import annotations

import dataclasses
import html
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import kinematics, visuals
from motionsketch_cli.errors import OutputError
from motionsketch_cli.io.atomic import write_atomically
from motionsketch_cli.io.store import StoredResult
from motionsketch_cli.spec.settings import cache_dir
from motionsketch_cli.spec.yaml import read_yaml

SCRIPT = Path(__file__).resolve().parent / "viewer.js"
#: The most flow curves and robot poses a page holds, and the state pairs listed; the most
#: points of a curve, and of numbers of the flow's curves together (fewer curves for many
#: states).
MAX_SNAPSHOTS, MAX_FRAMES, MAX_PAIRS = 60, 120, 45
MAX_POINTS, MAX_FLOW_NUMBERS = 500, 600_000
#: The most world shapes drawn (a mesh's cover of spheres counts each).
MAX_SHAPES = 2000
#: The page's policy: nothing from the network, scripts and styles of the page alone.
POLICY = ("default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; "
          "style-src 'unsafe-inline'; img-src data: blob:; font-src data:; worker-src blob:; "
          "connect-src 'none'; form-action 'none'; base-uri 'none'")
STYLE = ("body{font-family:system-ui,sans-serif;margin:1.5em;max-width:1100px}"
         "h1{font-size:1.3em}.bar{display:flex;gap:1em;align-items:center;margin:.5em 0}"
         "input[type=range]{flex:1}.status{font-weight:normal;color:#555}")


def available() -> bool:
    import importlib.util

    return importlib.util.find_spec("plotly") is not None


def write_view(result: StoredResult, output: Path) -> int:
    """Write the page of ``result`` to ``output`` (atomically); its size in bytes."""
    if not available():
        raise OutputError("the viewer needs plotly: pip install 'motionsketch[viewer]'")
    from plotly.offline import get_plotlyjs

    data = _escaped_json(page_data(result))
    name = html.escape(result.name)
    page = "\n".join([
        "<!doctype html>", '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{POLICY}">',
        f"<title>{name} · motionsketch</title><style>{STYLE}</style></head><body>",
        f'<h1>{name} <span class="status">[{html.escape(result.status)}]</span></h1>',
        f"<p>{html.escape(result.message)}</p>",
        *(['<div id="robot"></div>', '<div class="bar"><button id="play">play</button>',
           '<input id="time" type="range" min="0" value="0"><span id="time-label"></span>'
           "</div>"] if _has_robot(result) else []),
        '<div class="bar"><label>states <select id="pair"></select></label>',
        '<input id="s" type="range" min="0" value="0"><span id="s-label"></span></div>',
        '<div id="flow"></div>', '<div id="series"></div>', '<pre id="selftest"></pre>',
        f"<script>{get_plotlyjs()}</script>",
        f'<script id="data" type="application/json">{data}</script>',
        f"<script>{SCRIPT.read_text(encoding='utf-8')}</script>", "</body></html>", ""])
    encoded = page.encode("utf-8")
    write_atomically(output, encoded)
    return len(encoded)


def _escaped_json(value: Any) -> str:
    """JSON that no HTML parser reads as markup: ``<``, ``>`` and ``&`` as escapes (arrays
    written by :func:`_json`)."""
    text = _json(value)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _json(value: Any) -> str:
    """``value`` as JSON: numpy arrays (:func:`_numbers`) as nested lists of their numbers
    to 6 significant digits (null where not finite), the rest by :func:`json.dumps`."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "iub" or value.ndim == 0:
            return json.dumps(value.tolist())
        if value.ndim == 1:
            return "[" + ",".join(f"{v:.6g}" if math.isfinite(v) else "null"
                                  for v in value.tolist()) + "]"
        return "[" + ",".join(_json(row) for row in value) + "]"
    if isinstance(value, dict):
        return "{" + ",".join(f"{json.dumps(str(k))}:{_json(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        if not any(isinstance(v, (np.ndarray, dict, list, tuple)) for v in value):
            return json.dumps(list(value), allow_nan=False)
        return "[" + ",".join(_json(v) for v in value) + "]"
    return json.dumps(value, allow_nan=False)


def _label(text: str) -> str:
    """A text from the file as Plotly shows it: its HTML-like tags escaped."""
    return html.escape(str(text))


def _numbers(array: np.ndarray) -> np.ndarray:
    """``array`` as floats, written to the page to 6 significant digits (:func:`_json`)."""
    return np.asarray(array, dtype=float)


def _has_robot(result: StoredResult) -> bool:
    return result.body is not None or result.skeleton is not None or bool(result.frames)


def _every(count: int, most: int) -> np.ndarray:
    """At most ``most`` indices out of ``count``, evenly, the first and the last among them."""
    return np.unique(np.linspace(0, count - 1, min(count, most)).round().astype(int))


def page_data(result: StoredResult) -> dict[str, Any]:
    """What the page script draws (``viewer.js``)."""
    n = len(result.state)
    grid = _every(len(result.t), MAX_POINTS)  # the curves at most at MAX_POINTS points
    most = max(2, min(MAX_SNAPSHOTS, MAX_FLOW_NUMBERS // (len(grid) * n)))
    snapshots = _every(len(result.s), most)
    delivered = result.corrected_x if result.corrected_x is not None else result.followed
    errors = [{"label": "GHF controls", "values": _numbers(
        np.linalg.norm(result.followed - result.planned, axis=1)[grid])}]
    if result.corrected_x is not None:
        errors.append({"label": "landed controls", "values": _numbers(
            np.linalg.norm(result.corrected_x - result.planned, axis=1)[grid])})
    pairs = list(itertools.combinations(range(n), 2))[:MAX_PAIRS] or [(0, 0)]
    u = result.corrected_u if result.corrected_u is not None else result.u
    return {
        "name": _label(result.name), "state": list(result.state),
        "state_text": [_label(s) for s in result.state],
        "t": _numbers(result.t[grid]), "planned": _numbers(result.planned[grid]),
        "followed": _numbers(result.followed[grid]),
        "corrected": None if result.corrected_x is None else _numbers(
            result.corrected_x[grid]),
        "flow": {"s": _numbers(result.s[snapshots]),
                 "v": _numbers(result.v[snapshots][:, grid])},
        "pairs": pairs, "outlines": _outlines(result, pairs),
        "controls": {"names": [_label(c) for c in result.control_names],
                     "u": _numbers(u[grid])},
        "errors": errors,
        "robot": _robot(result, delivered) if _has_robot(result) else None,
        "world": _world(result),
    }


def _outlines(result: StoredResult, pairs: list[tuple[int, int]]) -> dict[str, list]:
    """The state-space obstacles' outlines on each pair of their coordinates."""
    out: dict[str, list] = {}
    for o in result.obstacles:
        coords = list(o.coords)
        for a, b in pairs:
            if a in coords and b in coords:
                points = o.outline(coords.index(a), coords.index(b))
                out.setdefault(f"{a},{b}", []).append(
                    {"label": _label(o.describe()), "points": _numbers(points)})
    return out


def _world(result: StoredResult) -> list[dict[str, Any]]:
    """A robot's world shapes as wire frames, each shape once (a body's are one per sphere
    radius, their margins grown by it: drawn without the margin)."""
    seen, out = set(), []
    for o in result.workspace_obstacles[:MAX_SHAPES]:
        bare = dataclasses.replace(o, margin=0.0)
        if bare in seen:  # obstacles equal but for their margin
            continue
        seen.add(bare)
        lines = [np.vstack([edge, np.full((1, 3), np.nan)]) for edge in bare.edges()]
        out.append({"label": _label(o.describe()), "points": _numbers(np.vstack(lines))})
    return out


def _robot(result: StoredResult, delivered: np.ndarray) -> dict[str, Any]:
    N = len(result.t)
    poses = _every(N, MAX_FRAMES)
    times = result.t
    if result.trajectory is not None:  # the timed path's times at the grid's points
        tr = result.trajectory
        times = np.interp(np.linspace(0, 1, N), tr["s"], tr["t"])
    body = None
    if result.body is not None:
        body = {"radii": _numbers(result.body["radius"]),
                "centres": _numbers(result.body["delivered"][poses])}
    problem = _problem(result)
    meshes = _meshes(result, delivered, poses, problem)
    skeleton = None
    if result.skeleton is not None:
        skeleton = {"parents": np.asarray(result.skeleton["parents"]),
                    "joints": _numbers(result.skeleton["joints"][poses])}
    grid = _every(N, MAX_POINTS)
    frames = {_label(name): {which: _numbers(xyz[grid]) for which, xyz in paths.items()}
              for name, paths in result.frames.items()}
    return {"times": _numbers(times[poses]), "body": body, "skeleton": skeleton,
            "frames": frames, "tasks": _tasks(result, problem), "meshes": meshes}


def _problem(result: StoredResult) -> dict[str, Any]:
    """The result's problem file, read again (its tasks and locked joints), or {} where its
    stored text no longer reads."""
    try:
        return read_yaml(result.problem_yaml, result.path)[0]
    except Exception:  # noqa: BLE001 -- a stored text that no longer reads: nothing drawn
        return {}


def _meshes(result: StoredResult, delivered: np.ndarray, poses: np.ndarray,
            problem: dict[str, Any]
            ) -> dict[str, Any] | None:
    """An example-robot-data robot's visual meshes (:mod:`backends.pinocchio.visuals`) and
    their world placements (K, G, 12) at the poses, or None (a robot from a URDF file, or
    without the robots extra)."""
    if result.robot_from_urdf or not result.robot_model or result.skeleton is None \
            or not kinematics.available():
        return None
    from example_robot_data.robots_loader import ROBOTS

    if result.robot_model not in ROBOTS:
        return None
    try:
        meshes = visuals.robot_meshes(result.robot_model, cache_dir() / "visuals")
    except Exception:  # noqa: BLE001 -- a model whose meshes do not load: drawn without
        return None
    joints = tuple(result.skeleton["names"])
    x = delivered[poses][:, :len(joints)]
    placed = visuals.placements(result.robot_model, joints, x, meshes, _locked(problem))
    return {"shapes": [{"vertices": _numbers(m["vertices"]), "faces": np.asarray(m["faces"])}
                       for m in meshes],
            "placements": _numbers(placed.reshape(len(x), len(meshes), 12))}


def _locked(problem: dict[str, Any]) -> dict[str, float]:
    """The problem file's ``robot.locked`` joints given as numbers (others: neutral)."""
    robot = problem.get("robot")
    locked = robot.get("locked") if isinstance(robot, dict) else None
    return {str(k): float(v) for k, v in (locked or {}).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)}


def _tasks(result: StoredResult, problem: dict[str, Any]) -> list[dict[str, Any]]:
    """A plane or a line task of the problem file as a patch through its frame's start
    (its normal or direction as the file gives it in numbers; others are not drawn)."""
    out = []
    for task in problem.get("tasks") or []:
        if not isinstance(task, dict) or task.get("frame") not in result.frames:
            continue
        start = result.frames[task["frame"]].get("planned")
        for kind, key in (("plane", "normal"), ("line", "direction")):
            spec = task.get(kind)
            vector = spec.get(key) if isinstance(spec, dict) else None
            if start is None or not (isinstance(vector, list) and len(vector) == 3 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in vector)):
                continue
            mesh = _patch(np.asarray(start[0], dtype=float), np.asarray(vector, dtype=float),
                          kind, float(np.ptp(start, axis=0).max()) + 0.1)
            if mesh is not None:
                out.append({"label": _label(f"{task['frame']}: {kind} task"), "mesh": mesh})
    return out


def _patch(point: np.ndarray, vector: np.ndarray, kind: str, size: float
           ) -> dict[str, Any] | None:
    """A square of side ``size`` about ``point`` normal to ``vector`` (a plane), or a thin
    strip along it (a line), as a Plotly mesh."""
    norm = np.linalg.norm(vector)
    if not np.isfinite(norm) or norm == 0:
        return None
    u = vector / norm
    other = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, other)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    if kind == "plane":
        a, b = e1 * size / 2, e2 * size / 2
    else:
        a, b = u * size / 2, e1 * 0.005
    corners = np.array([point - a - b, point + a - b, point + a + b, point - a + b])
    return {"x": _numbers(corners[:, 0]), "y": _numbers(corners[:, 1]),
            "z": _numbers(corners[:, 2]), "i": [0, 0], "j": [1, 2], "k": [2, 3]}
