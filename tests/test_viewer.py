"""The viewer (issue 32, deliverables 3 and 5; :mod:`io.viewer`): one self-contained HTML
page per result, safe with a result from someone else, checked in a real browser.

Without a browser: the page holds its Content-Security-Policy (no network of any kind), no
element that loads anything, a hostile name from a result file only as escaped text, and
stays under 10 MB for the shipped problems.  In headless Chromium (Debian's ``chromium``,
which ``.ci/run`` installs; skipped where it is absent): the page loads with no script error
and no policy violation, its time slider moves the robot's drawn joints, its s slider
changes the flow's curve, and a screenshot is not blank.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess

import h5py
import numpy as np
import pytest

pytest.importorskip("plotly")

from motionsketch_cli import problem_from_text, solve  # noqa: E402
from motionsketch_cli.io.store import read_result, write_result  # noqa: E402
from motionsketch_cli.io.viewer import POLICY, write_view  # noqa: E402

from .conftest import PROBLEMS, SHIPPED_FILES  # noqa: E402
from .helpers import cli  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
HOSTILE = '</script><script>alert("x")</script><img src=x onerror=alert(1)>'


def _solved(tmp_path, name: str):
    path = PROBLEMS / f"{name}.yaml"
    out = tmp_path / f"{name}.h5"
    write_result(out, solve(problem_from_text(path.read_text(), str(path))))
    return out


@pytest.fixture(scope="module")
def panda_page(tmp_path_factory):
    pytest.importorskip("pinocchio")
    folder = tmp_path_factory.mktemp("view")
    out = _solved(folder, "panda_obstacle")
    page = folder / "panda_obstacle.html"
    write_view(read_result(out), page)
    return out, page


def _browser(page, *flags: str) -> str:
    done = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-dev-shm-usage",
                           "--virtual-time-budget=20000", *flags, page],
                          capture_output=True, text=True, timeout=120)
    return done.stdout


def test_the_page_loads_nothing_and_its_policy_forbids_the_network(panda_page):
    _, page = panda_page
    text = page.read_text()
    assert f'content="{POLICY}"' in text and "default-src 'none'" in POLICY
    assert "connect-src 'none'" in POLICY
    # no element that fetches: every script inline, no link, no iframe, no src= at all
    assert len(re.findall(r"<script\b", text)) == 3
    assert not re.search(r"<(link|iframe|img|object|embed|base)\b", text)
    assert not re.search(r"<script[^>]*\bsrc=", text)
    assert page.stat().st_size < 10 * 2**20


@pytest.fixture(scope="module")
def hostile_page(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("hostile")
    out = _solved(tmp_path, "two_link_vertical")
    with h5py.File(out, "r+") as f:
        f.attrs["name"] = HOSTILE
        f.attrs["message"] = HOSTILE
        f.attrs["state"] = [HOSTILE, *list(f.attrs["state"])[1:]]
    page = tmp_path / "hostile.html"
    write_view(read_result(out), page)
    return page


def test_a_hostile_name_is_shown_as_text(hostile_page):
    page = hostile_page
    text = page.read_text()
    assert len(re.findall(r"<script\b", text)) == 3  # none of the file's
    assert "<img" not in text
    head = text.split("<script")[0]  # the title, heading and message: escaped
    assert "&lt;/script&gt;&lt;script&gt;alert(&quot;x&quot;)" in head
    data = text.split('<script id="data" type="application/json">')[1].split("</script>")[0]
    assert "<" not in data and ">" not in data  # written as JSON escapes
    assert json.loads(data)["name"] == "&lt;/script&gt;&lt;script&gt;alert(&quot;x&quot;)" \
        "&lt;/script&gt;&lt;img src=x onerror=alert(1)&gt;"


@pytest.mark.slow  # a browser run (the fast runs drive the sliders in one)
@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (apt-get install chromium)")
def test_in_a_browser_a_hostile_name_runs_nothing(hostile_page):
    dom = _browser(hostile_page.as_uri() + "#selftest", "--dump-dom")
    report = json.loads(re.search(r'<pre id="selftest">([^<]*)</pre>', dom).group(1))
    assert report["errors"] == [] and report["violations"] == []
    body = dom.split("<body>")[1]
    assert not re.search(r"<img\b", body)  # the file's tag made no element
    # the name is shown as the text it is: in the heading, the list of state pairs
    shown = html.escape(HOSTILE, quote=False)
    assert f"<h1>{shown} " in body and f'<option value="0">{shown} – ' in body


@pytest.mark.slow  # a solve of each (the panda_obstacle page is checked in the fast runs)
@pytest.mark.parametrize("name", [p.stem for p in SHIPPED_FILES])
def test_every_shipped_problem_has_a_page_under_10_mb(name, tmp_path, capsys):
    if name.startswith("panda") or name.endswith("_urdf"):
        pytest.importorskip("pinocchio")
    out = _solved(tmp_path, name)
    code, text, _ = cli(capsys, "view", out, "-o", tmp_path / "page.html")
    assert code == 0 and "MiB" in text
    assert (tmp_path / "page.html").stat().st_size < 10 * 2**20


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (apt-get install chromium)")
def test_in_a_browser_the_sliders_move_the_robot_and_the_flow(panda_page, tmp_path):
    out, page = panda_page
    dom = _browser(page.as_uri() + "#selftest", "--dump-dom")
    report = json.loads(re.search(r'<pre id="selftest">([^<]*)</pre>', dom).group(1))
    assert report["errors"] == [] and report["violations"] == []
    assert report["plots"] == 3
    assert report["flow"]["changed"] and report["flow"]["snapshots"] >= 2
    # the time slider at its end draws the last joint where the delivered path's last
    # configuration puts it (the stored skeleton's, rounded to 6 digits)
    stored = read_result(out).skeleton["joints"][-1, -1]
    assert report["robot"]["moved"] > 0.05
    assert np.allclose(report["robot"]["last"], stored, rtol=1e-5, atol=1e-6)


@pytest.mark.slow  # a second browser run (the fast runs drive the sliders in one)
@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (apt-get install chromium)")
def test_in_a_browser_the_page_is_drawn(panda_page, tmp_path):
    import matplotlib.image

    _, page = panda_page
    shot = tmp_path / "shot.png"
    _browser(page.as_uri(), f"--screenshot={shot}", "--window-size=1200,1600",
             "--hide-scrollbars")
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.std() > 0.05  # not blank: plots, text and the robot on white
    dark = (pixels.mean(axis=-1) < 0.5).mean()
    assert 0.005 < dark < 0.5


@pytest.mark.slow  # example-robot-data's meshes loaded again (5 s)
def test_the_robots_meshes_are_placed_as_pinocchio_places_them(panda_page, tmp_path):
    pytest.importorskip("pinocchio")
    import example_robot_data as erd
    import pinocchio as pin

    from motionsketch_cli.backends.pinocchio import visuals

    out, page = panda_page
    result = read_result(out)
    meshes = visuals.robot_meshes("panda", tmp_path / "visuals")
    robot = erd.load("panda")
    named = [g for g in robot.visual_model.geometryObjects if g.name in
             {m["name"] for m in meshes}]
    assert len(named) == len(meshes) >= 8
    x = (result.corrected_x if result.corrected_x is not None else result.followed)[[0, -1]]
    locked = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}  # the file's
    placed = visuals.placements("panda", result.state, x, meshes, locked)
    model, data = robot.model, robot.model.createData()
    geometry = pin.GeometryData(robot.visual_model)
    for k, q in enumerate(x):
        full = pin.neutral(model)
        for j, name in enumerate(result.state):
            full[model.joints[model.getJointId(name)].idx_q] = q[j]
        pin.forwardKinematics(model, data, full)
        pin.updateGeometryPlacements(model, data, robot.visual_model, geometry)
        for g, m in enumerate(meshes):
            M = geometry.oMg[robot.visual_model.getGeometryId(m["name"])]
            assert np.allclose(placed[k, g], np.c_[M.rotation, M.translation], atol=1e-12)
    # thinned, every vertex of a mesh is within a cell's diagonal of one kept
    g = named[1]
    raw = np.asarray(g.geometry.vertices()) * np.asarray(g.meshScale)
    kept = meshes[[m["name"] for m in meshes].index(g.name)]["vertices"]
    from scipy.spatial import cKDTree

    gap = cKDTree(kept).query(raw)[0].max()
    assert gap <= np.sqrt(3) * visuals.CELL * 2 ** 4  # the cell, doubled at most 4 times
    data_json = page.read_text().split('<script id="data" type="application/json">')[1]
    shapes = json.loads(data_json.split("</script>")[0])["robot"]["meshes"]["shapes"]
    assert len(shapes) == len(meshes)


def test_mesh_thinning_keeps_valid_triangles():
    from motionsketch_cli.backends.pinocchio.visuals import thinned

    trimesh = pytest.importorskip("trimesh")
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    v, f = thinned(np.asarray(ball.vertices), np.asarray(ball.faces), 0.02)
    assert 0 < len(f) < len(ball.faces) and f.max() < len(v)
    assert (f[:, 0] != f[:, 1]).all() and (f[:, 1] != f[:, 2]).all()
    assert np.abs(np.linalg.norm(v, axis=1) - 0.1).max() < 0.02 * np.sqrt(3)


def test_a_page_stays_bounded_whatever_the_result(tmp_path):
    """Many points, curves and states: the page keeps at most MAX_POINTS points a curve and
    MAX_FLOW_NUMBERS numbers of the flow (its size bounded, not the result's)."""
    import dataclasses

    from motionsketch_cli.io import viewer

    small = read_result(_solved(tmp_path, "two_link_vertical"))
    N, S, n = 3000, 400, 12
    rng = np.random.default_rng(0)
    curve = rng.normal(size=(N, n))
    big = dataclasses.replace(
        small, state=tuple(f"q{i}" for i in range(n)), t=np.linspace(0, 1, N),
        s=np.linspace(0, 1, S), v=rng.normal(size=(S, N, n)), planned=curve,
        followed=curve, corrected_x=curve, u=rng.normal(size=(N, 2)),
        corrected_u=rng.normal(size=(N, 2)), obstacles=())
    page = tmp_path / "big.html"
    write_view(big, page)
    assert page.stat().st_size < 10 * 2**20
    data = viewer.page_data(big)
    assert len(data["t"]) <= viewer.MAX_POINTS
    flow = np.array(data["flow"]["v"], dtype=float)
    assert flow.size <= viewer.MAX_FLOW_NUMBERS and flow.shape[0] >= 2
