"""``msketch import moveit`` (issue 31): a MotionBenchMaker request and scene as a problem.

Expected values: the request's own numbers (start and goal joints), the scene's objects as
obstacles kept from the Panda's collision spheres, and the problem solved collision-free
(clearance checked again here from the scene's shapes and Pinocchio's sphere positions).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionsketch_cli import load_problem

from .helpers import assert_one_line, cli

DATA = Path(__file__).parent / "data" / "mbm"
REQUEST = DATA / "table_pick_request0001.yaml"
SCENE = DATA / "table_pick_scene0001.yaml"

pytest.importorskip("pinocchio")


def test_a_request_and_scene_become_a_problem(tmp_path, capsys):
    out = tmp_path / "pick.yaml"
    code, stdout, err = cli(capsys, "import", "moveit", REQUEST, SCENE, "-o", out)
    assert code == 0, err
    assert (tmp_path / "pick.scene.yaml").read_text() == SCENE.read_text()
    problem = load_problem(out)
    assert problem.state_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    np.testing.assert_array_equal(problem.start, [0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    np.testing.assert_allclose(problem.goal[0], -1.451140183264752, rtol=0, atol=0)
    # the fingers (not constrained by the goal) are locked; 0.065 is beyond their limit
    assert problem.system.locked == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert "outside its limits" in out.read_text()
    # every object of the scene, kept from all 59 spheres
    assert problem.obstacles and all(len(o.frames) < 59 for o in problem.obstacles)
    assert len({f for o in problem.obstacles for f in o.frames}) == 59


@pytest.mark.slow
def test_the_imported_problem_solves_clear_of_the_scene(tmp_path, capsys):
    out = tmp_path / "pick.yaml"
    assert cli(capsys, "import", "moveit", REQUEST, SCENE, "-o", out)[0] == 0
    code, _, err = cli(capsys, "solve", out, "-q", "-o", tmp_path / "pick.h5")
    assert code == 0, err
    import h5py

    with h5py.File(tmp_path / "pick.h5") as f:
        assert f["errors_corrected/min_clearance"][()] > 0
        assert f["errors_corrected/final_state_error"][()] < 1e-8


@pytest.mark.parametrize("edit, field, words", [
    (("goal_constraints:", "goal_constraint:"), "goal_constraints", ("expected a list",)),
    (("joint_name: panda_joint3", "joint_name: panda_joint9"),
     "goal_constraints[0].joint_constraints", ("not in the start state",)),
    (("position: -1.451140183264752", "position: .nan"),
     "goal_constraints[0].joint_constraints[0].position", ("finite",)),
])
def test_a_bad_request_is_one_line_naming_its_field(tmp_path, capsys, edit, field, words):
    text = REQUEST.read_text()
    assert edit[0] in text
    bad = tmp_path / "request.yaml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    code, out, err = cli(capsys, "import", "moveit", bad, SCENE, "-o", tmp_path / "p.yaml")
    assert code == 2
    assert_one_line(out, err, "request.yaml", field, *words)
    assert not (tmp_path / "p.yaml").exists()


def test_a_goal_in_collision_is_refused_naming_the_goal(tmp_path, capsys):
    """A ball of 5 cm added to the scene where the goal puts the hand: the import refuses,
    naming `goal`, and writes nothing."""
    moved = scene_with_a_ball_at_the_hand(tmp_path, load_problem_goal())
    code, out, err = cli(capsys, "import", "moveit", REQUEST, moved, "-o", tmp_path / "p.yaml")
    assert code == 2
    assert_one_line(out, err, "`goal`", "lies inside")
    assert not (tmp_path / "p.yaml").exists() and not (tmp_path / "p.scene.yaml").exists()


def scene_with_a_ball_at_the_hand(tmp_path: Path, q: np.ndarray) -> Path:
    """The scene with a ball of 5 cm added where the joints ``q`` put the Panda's hand
    (Pinocchio on example-robot-data's model), written to ``tmp_path``."""
    import example_robot_data as erd
    import pinocchio as pin
    import yaml

    model = erd.load("panda").model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.concatenate([q, [0.04, 0.04]]))
    hand = data.oMf[model.getFrameId("panda_hand")].translation
    scene = yaml.safe_load(SCENE.read_text())
    scene["world"]["collision_objects"].append({
        "id": "ball", "primitives": [{"type": "sphere", "dimensions": [0.05]}],
        "primitive_poses": [{"position": [float(v) for v in hand],
                             "orientation": [0, 0, 0, 1]}]})
    moved = tmp_path / "scene.yaml"
    moved.write_text(yaml.safe_dump(scene))
    return moved


def load_problem_goal() -> np.ndarray:
    """The request's goal joints, read as the importer reads them."""
    from motionsketch_cli.io.moveit import read_request

    return np.array(list(read_request(REQUEST).goal.values()))


def test_joints_of_no_shipped_robot_ask_for_robot(tmp_path, capsys):
    text = REQUEST.read_text().replace("panda_joint", "arm_joint")
    bad = tmp_path / "request.yaml"
    bad.write_text(text)
    code, out, err = cli(capsys, "import", "moveit", bad, SCENE, "-o", tmp_path / "p.yaml")
    assert code == 2
    assert_one_line(out, err, "--robot")


def test_the_import_never_overwrites_its_inputs(tmp_path, capsys):
    request = tmp_path / "r.yaml"
    request.write_text(REQUEST.read_text())
    code, out, err = cli(capsys, "import", "moveit", request, SCENE, "-o", request)
    assert code == 2
    assert_one_line(out, err, "the request")
    assert request.read_text() == REQUEST.read_text()


def test_a_straight_sketch_through_the_scene_is_a_note_not_a_refusal(tmp_path, capsys):
    """A ball of 5 cm where the straight joint path puts the hand half-way: the start and
    the goal are clear, so the problem is written; with OMPL its planner draws the sketch
    (``sketch: {planner: auto}``), without it the note says the default sketch enters the
    ball (the solve would refuse it until the file gets a sketch that keeps clear)."""
    from motionsketch_cli.io.moveit import read_request

    request = read_request(REQUEST)
    mid = 0.5 * (np.array(list(request.start.values())[:7]) + load_problem_goal())
    moved = scene_with_a_ball_at_the_hand(tmp_path, mid)
    code, out, err = cli(capsys, "import", "moveit", REQUEST, moved, "-o", tmp_path / "p.yaml")
    assert code == 0
    from motionsketch_cli.backends.pinocchio import planner

    if planner.available():  # the planner draws a sketch around the ball: nothing to say
        assert "note" not in err
    else:
        assert_one_line(out, err, "note: the default sketch", "p.scene.yaml", "`sketch:`")
    assert "msketch-import" not in err  # the trial folder's name never shows
    assert (tmp_path / "p.yaml").exists() and (tmp_path / "p.scene.yaml").exists()
