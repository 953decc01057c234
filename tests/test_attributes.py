"""The lean attribute writer (``io/attributes.py``) against h5py's own ``attrs.update``: the
same values, of the same HDF5 types, read back alike (every kind an obstacle's attributes
take, and every obstacle of the shipped problems)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem
from motionsketch_cli.io.attributes import write_attributes

from .conftest import PROBLEMS

VALUES = {
    "float": 0.14, "int": 3, "bool": True, "vector": np.array([0.5, 0.1, -0.4]),
    "list": [1.0, 2.0, 3.5], "text": "cylinder", "unicode": "Ω – ω", "texts": ["x", "y", "z"],
    "frames": [f"panda_link{i}/sphere{i}" for i in range(8)], "empty": [],
    "matrix": np.eye(3), "float32": np.float32(1.5), "ints": np.arange(4),
}


def _both(tmp_path, mapping):
    with h5py.File(tmp_path / "a.h5", "w") as f:
        f.create_group("theirs").attrs.update(mapping)
        write_attributes(f.create_group("ours"), mapping)
    f = h5py.File(tmp_path / "a.h5", "r")
    return f, f["theirs"].attrs, f["ours"].attrs


def _assert_same(theirs, ours):
    assert sorted(theirs) == sorted(ours)
    for key in theirs:
        a, b = theirs[key], ours[key]
        assert type(a) is type(b), key
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, key
        assert theirs.get_id(key).dtype == ours.get_id(key).dtype, key
        assert theirs.get_id(key).shape == ours.get_id(key).shape, key


def test_every_kind_of_value_is_written_as_h5py_writes_it(tmp_path):
    f, theirs, ours = _both(tmp_path, VALUES)
    with f:
        _assert_same(theirs, ours)


@pytest.mark.parametrize("name", ["unicycle_obstacle", "panda_obstacle", "panda_scene"])
def test_the_shipped_obstacles_read_back_alike(name, tmp_path):
    if name.startswith("panda"):
        pytest.importorskip("pinocchio")
        pytest.importorskip("example_robot_data")
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    assert problem.obstacles
    for o in problem.obstacles:
        f, theirs, ours = _both(tmp_path, o.to_dict())
        with f:
            _assert_same(theirs, ours)
