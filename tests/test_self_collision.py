"""Self-collision between the robot's link spheres (issue 31, deliverable 3): the pairs
checked and those excluded (the SRDF's, the adjacent, the always overlapping), the pairs'
barrier against finite differences, the ends and the sketch refused in self-collision, a
plan kept clear by the barrier (checked by a forward kinematics of our own, on
example-robot-data's Panda with the shipped spheres file's centres), numpy and native the
same numbers.

Expected values: the Panda's SRDF as example-robot-data ships it (36 pairs of its 9
sphere-carrying links; 24 of them disabled, the 9 adjacent among them), so 12 link pairs
and 378 sphere pairs are checked; the colliding configurations were found by sampling.
"""

from __future__ import annotations

import functools
import textwrap
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
erd = pytest.importorskip("example_robot_data")

from motionsketch_cli import problem_from_text, solve  # noqa: E402
from motionsketch_cli.backends.pinocchio.kinematic import barrier  # noqa: E402
from motionsketch_cli.backends.pinocchio.selfcollision import (  # noqa: E402
    SrdfError,
    srdf_disabled,
)
from motionsketch_cli.backends.pinocchio.spheres import shipped  # noqa: E402
from motionsketch_cli.errors import ProblemError  # noqa: E402

from .helpers import build, differences  # noqa: E402

LOCKED = "{panda_finger_joint1: 0, panda_finger_joint2: 0}"
#: Clear of self-collision, the straight line between them is not (link1 meets link5 at
#: about -0.06 m); the sketch bends joint 2 around it.
A = [0.944, 1.211, -1.127, -2.505, -1.999, 0.9, -2.484]
B = [-0.382, 1.235, 1.103, -2.788, -2.332, 0.177, -0.606]
#: Folded: link5's spheres inside link0's (-0.11 m).
FOLDED = [0.055, -1.543, -2.868, -2.886, 2.669, 0.924, -1.316]
HOME = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
BENT = "sketch: {panda_joint2: 1.211 + 0.024*t - sin(pi*t)}\n"


def panda(start=HOME, goal=None, extra: str = "", robot: str = "self_collision: true",
          source: str = "p.yaml"):
    goal = goal or [g + 0.3 * (i == 0) for i, g in enumerate(start)]
    robot = f", {robot}" if robot else ""
    text = textwrap.dedent(f"""\
        robot: {{model: panda, locked: {LOCKED}{robot}}}
        start: {list(start)}
        goal: {list(goal)}
        solver: {{points: 40, method: steady}}
        """) + extra
    return problem_from_text(text, source)


@functools.cache
def own_panda():
    return erd.load("panda").model


def own_clearance(x: np.ndarray) -> np.ndarray:
    """The least clearance over the checked link pairs at joint values x (N, 7), by our own
    forward kinematics: example-robot-data's full Panda, fingers at 0, the spheres' world
    centres as the body frames' placements applied to the spheres file's centres."""
    model = own_panda()
    data = model.createData()
    spheres = shipped("panda")
    checked = {frozenset(p) for p in panda().system.self_pairs.checked}
    pairs = [(i, j) for i in range(len(spheres)) for j in range(i + 1, len(spheres))
             if frozenset((spheres[i].link, spheres[j].link)) in checked]
    ids = [model.getFrameId(s.link, pin.BODY) for s in spheres]
    out = []
    for q in x:
        pin.framesForwardKinematics(model, data, np.concatenate([q, [0, 0]]))
        c = np.array([data.oMf[f].act(np.array(s.center)) for f, s in zip(ids, spheres,
                                                                            strict=True)])
        out.append(min(np.linalg.norm(c[i] - c[j]) - spheres[i].radius - spheres[j].radius
                       for i, j in pairs))
    return np.array(out)


def test_the_pandas_pairs_srdf_adjacent_and_counts():
    pairs = panda().system.self_pairs
    assert pairs.srdf == "panda.srdf"
    assert len(pairs.checked) == 12 and len(pairs) == 378
    checked = {frozenset(p) for p in pairs.checked}
    base = [f"panda_link{i}" for i in (0, 1, 2)]
    arm = ["panda_link5", "panda_link6", "panda_link7", "panda_hand"]
    assert checked == {frozenset((a, b)) for a in base for b in arm}
    why = {frozenset((a, b)): set(r) for a, b, r in pairs.excluded}
    assert len(why) == 24 and all("srdf" in r for r in why.values())
    adjacent = {p for p, r in why.items() if "adjacent" in r}
    chain = [f"panda_link{i}" for i in range(8)] + ["panda_hand"]
    expected = {frozenset(chain[i:i + 2]) for i in range(8)} | {
        frozenset(("panda_link6", "panda_hand"))}  # the hand rides joint 7, link 6's child
    assert adjacent == expected
    lines = pairs.describe()
    assert "378 sphere pairs on 12 link pairs" in lines[0]
    assert "24 srdf, 9 adjacent, 0 always" in lines[0] and len(lines) == 25


def test_without_an_srdf_more_pairs_and_the_always_overlapping_found(tmp_path):
    """An empty SRDF: 27 link pairs (36 less the 9 adjacent); spheres of 0.2 m at the
    origins of link1 and link3 (0.316 m apart whatever the joints) overlap in every sample,
    and the pair is excluded as ``always``."""
    (tmp_path / "none.srdf").write_text('<robot name="panda"/>')
    pairs = panda(robot="srdf: none.srdf", extra="obstacles: [{type: sphere, center: [2, 2, "
                  "2], radius: 0.1}]\n", source=str(tmp_path / "p.yaml")).system.self_pairs
    assert len(pairs.checked) == 27 and pairs.srdf == "none.srdf"
    (tmp_path / "s.yml").write_text(textwrap.dedent("""\
        collision_spheres:
          panda_link1: [{center: [0, 0, 0], radius: 0.2}]
          panda_link3: [{center: [0, 0, 0], radius: 0.2}]
          panda_link6: [{center: [0, 0, 0], radius: 0.05}]
        """))
    pairs = panda(robot="srdf: none.srdf, collision: s.yml",
                  source=str(tmp_path / "p.yaml")).system.self_pairs
    why = {frozenset((a, b)): r for a, b, r in pairs.excluded}
    assert why[frozenset(("panda_link1", "panda_link3"))] == ("always",)
    assert {frozenset(p) for p in pairs.checked} == {
        frozenset(("panda_link1", "panda_link6")), frozenset(("panda_link3", "panda_link6"))}


def test_an_srdf_is_read_without_dtd_or_entities():
    assert srdf_disabled('<robot><disable_collisions link1="a" link2="b" reason="Never"/>'
                         '</robot>') == {frozenset("ab")}
    for bad in ('<!DOCTYPE r [<!ENTITY e "x">]><robot/>', "<robot>", "<robot><disable_"
                'collisions link1="a"/></robot>'):
        with pytest.raises(SrdfError):
            srdf_disabled(bad)


def test_the_pairs_barrier_jet_against_finite_differences():
    problem = panda(A, B, extra=BENT)
    spec = problem.system
    beta = barrier((), 1.0, 2.0, spec.kinematics, spec.self_pairs)
    rng = np.random.default_rng(0)
    x = np.array(A) + 0.05 * rng.standard_normal((3, 7))
    b, db, ddb = beta(x)
    assert np.isfinite(b).all() and (b > 1).all()
    bd, dbd, _ = differences(beta, x)
    np.testing.assert_allclose(bd, db, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(dbd, ddb, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(ddb, np.swapaxes(ddb, 1, 2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("end", ["start", "goal"])
def test_an_end_in_self_collision_is_refused_with_the_pair(end):
    own = own_clearance(np.array([FOLDED]))[0]
    assert own < -0.1  # independently in collision
    ends = {"start": FOLDED, "goal": HOME} if end == "start" else {"start": HOME,
                                                                   "goal": FOLDED}
    with pytest.raises(ProblemError) as caught:
        panda(**ends)
    text = str(caught.value)
    assert f"`{end}` is in self-collision" in text and "\n" not in text
    assert "panda_link0/sphere0 – panda_link5/sphere1" in text
    # off, the same ends load
    assert panda(**ends, robot="self_collision: false").system.self_pairs is None


def test_a_sketch_through_self_collision_is_refused():
    with pytest.raises(ProblemError) as caught:
        panda(A, B, extra="sketch: {planner: none}\n")  # the straight line, as it is
    text = str(caught.value)
    assert "`sketch` is in self-collision at t = " in text
    assert "panda_link0/sphere0 – panda_link5/sphere1 overlap" in text  # first met


def test_with_a_planner_the_sketch_goes_around_the_self_collision():
    from motionsketch_cli.backends.pinocchio import planner

    if not planner.available():
        pytest.skip("OMPL is not installed (the planners extra)")
    problem = panda(A, B)  # `planner: auto`, the default where pairs are checked
    assert problem.system.plan is not None
    pairs = problem.system.self_pairs
    gap, _ = pairs.clearance(problem.system.kinematics, problem.sketch(np.linspace(0, 1, 2001)))
    assert gap.min() > 0


def test_self_collision_is_off_where_the_body_is_not_in_use():
    # frame obstacles only: the body is not in use, no pair is checked (shipped problems
    # with frame obstacles keep their numbers)
    problem = panda(robot="", extra="obstacles: [{type: sphere, center: [2, 2, 2], radius: "
                    "0.1, frames: [panda_hand_tcp]}]\n")
    assert problem.system.self_pairs is None
    assert build(problem).self_clearance is None
    # an obstacle kept from the spheres: on
    problem = panda(robot="", extra="obstacles: [{type: sphere, center: [2, 2, 2], radius: "
                    "0.1}]\n")
    assert len(problem.system.self_pairs) == 378


@pytest.mark.slow
def test_a_plan_bent_around_self_collision_is_kept_clear():
    """The sketch bends joint 2 around the self-collision the straight line between A and B
    meets; the barrier keeps the plan out of it (the followed path's clearance > 0, densely
    by the error table and by our own kinematics); without the pairs the plan straightens
    into it (own kinematics), and the error table measures nothing."""
    sketch = BENT
    problem = panda(A, B, extra=sketch)
    solution = solve(problem)
    assert solution.status.value == "finished"
    errors = solution.corrected.errors
    assert 0 < errors.min_clearance < 0.1 and errors.min_clearance_planned > 0
    assert errors.worst_pair.count("/sphere") == 2
    own = own_clearance(solution.corrected.followed)
    assert own.min() > 0
    np.testing.assert_allclose(own.min(), errors.min_clearance, atol=2e-3)  # grid vs dense
    off = solve(panda(A, B, extra=sketch, robot="self_collision: false"))
    assert off.corrected.errors.min_clearance == np.inf
    assert own_clearance(off.corrected.followed).min() < -0.03


@pytest.mark.slow
def test_a_plan_in_self_collision_collides_exit_status(tmp_path):
    """The error table's clearance includes self-collision: with the barrier off (c = 0)
    the plan straightens into it, and the delivered path ``collides``."""
    sketch = BENT + "metric: {barrier: {c: 0}}\n"
    solution = solve(panda(A, B, extra=sketch))
    assert solution.corrected.errors.min_clearance < -0.03
    assert "sphere" in solution.corrected.errors.worst_pair
    assert solution.status.value == "collides"


@pytest.mark.slow
def test_numpy_and_native_barriers_agree_with_pairs(monkeypatch):
    """With tasks (the robot's C code built) and pairs, the tasks' C barrier steps aside
    (it knows no pairs) for the distance form's, which has them (the pairs' barrier is the
    same in both forms): the numbers are numpy's, to rounding, whether the native code is on
    or off."""
    extra = "tasks: [{frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}}]\n"
    problem = panda(extra=extra, goal=HOME)  # goal = start: only the jets matter here
    on = build(problem)
    monkeypatch.setenv("MSKETCH_NATIVE", "0")
    off = build(panda(extra=extra, goal=HOME))
    assert on.native_code is not None and not on.native_code.has_barrier
    assert on._distance_code is not None
    assert off.native_code is None and off._distance_code is None
    x = np.array(HOME) + 0.02 * np.random.default_rng(1).standard_normal((5, 7))
    for a, b in zip(on.barrier(x), off.barrier(x), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    assert on.barrier(x)[0].min() > 1
    # the pairs' share is what the numpy barrier adds to the world's (none here)
    beta = barrier((), *problem.barrier, problem.system.kinematics, None)
    np.testing.assert_array_equal(beta(x)[0], np.ones(5))


def test_msketch_check_lists_the_pairs(tmp_path, capsys):
    from .helpers import cli

    path = tmp_path / "p.yaml"
    path.write_text(textwrap.dedent(f"""\
        robot: {{model: panda, locked: {LOCKED}, self_collision: true}}
        start: {HOME}
        goal: {[h + 0.2 for h in HOME[:1]] + HOME[1:]}
        """))
    code, out, _ = cli(capsys, "check", str(path))
    assert code == 0
    assert "self-collision: 378 sphere pairs on 12 link pairs checked" in out
    assert "not checked: panda_link6 – panda_hand (srdf, adjacent)" in out


def test_a_urdf_beside_its_srdf(tmp_path):
    """A user's URDF: the ``.srdf`` of its stem beside it is read."""
    import example_robot_data.robots_loader as loaders

    loader = loaders.ROBOTS["panda"]
    rel = Path(loader.path) / loader.urdf_subpath / loader.urdf_filename
    text = (Path(loaders.getModelPath(str(rel))) / rel).read_text()
    (tmp_path / "arm.urdf").write_text(text)
    (tmp_path / "arm.srdf").write_text('<robot name="panda"><disable_collisions '
                                       'link1="panda_link0" link2="panda_link5"/></robot>')
    (tmp_path / "s.yml").write_text(textwrap.dedent("""\
        collision_spheres:
          panda_link0: [{center: [0, 0, 0.05], radius: 0.08}]
          panda_link5: [{center: [0, 0, 0], radius: 0.05}]
          panda_link6: [{center: [0, 0, 0], radius: 0.05}]
        """))
    (tmp_path / "p.yaml").write_text(textwrap.dedent(f"""\
        robot: {{urdf: arm.urdf, locked: {LOCKED}, collision: s.yml}}
        start: {HOME}
        goal: {HOME}
        """))
    from motionsketch_cli import load_problem

    pairs = load_problem(tmp_path / "p.yaml").system.self_pairs
    assert pairs.srdf == "arm.srdf"
    assert {frozenset(p) for p in pairs.checked} == {frozenset(("panda_link0",
                                                                "panda_link6"))}
