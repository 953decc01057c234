"""The lean attribute writer (``io/attributes.py``) against h5py's own ``attrs.update``: the
same values, of the same HDF5 types, read back alike (every kind an obstacle's attributes
take, and every obstacle of the shipped problems); the lean dataset writer against
``create_dataset(key, data=value)`` alike (every kind a result's scalars take, and the
scalars of a shipped problem's result file)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem
from motionsketch_cli.io.attributes import new_group, write_attributes, write_datasets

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


def _datasets_same(a: h5py.Dataset, b: h5py.Dataset, values: bool = True) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape, a.name
    x, y = a[()], b[()]
    assert type(x) is type(y), a.name
    assert not values or (np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
                          if isinstance(x, np.ndarray) else (x == y or (x != x and y != y))), \
        a.name
    assert a.id.get_type() == b.id.get_type(), a.name
    ca, cb = a.id.get_create_plist(), b.id.get_create_plist()
    assert ca.get_layout() == cb.get_layout(), a.name
    assert ca.get_obj_track_times() == cb.get_obj_track_times(), a.name
    assert a.id.get_space().get_simple_extent_type() == \
        b.id.get_space().get_simple_extent_type(), a.name


def test_datasets_on_paths_and_under_names_that_are_not_ascii(tmp_path):
    # a key's groups made as create_group makes them (one made once for two keys), and a
    # frame's name in UTF-8 (a robot's link may have one) written by h5py's own way
    values = {"frames/tool/planned": np.ones((4, 3)), "frames/tool/followed": np.zeros((4, 3)),
              "frames/grüß/planned": np.arange(6.0).reshape(2, 3)}
    names = {"frames/grüß/planned": {"names": ["a", "b"]}}
    with h5py.File(tmp_path / "p.h5", "w") as f:
        write_datasets(f.create_group("ours"), values, names)
        theirs = f.create_group("theirs")
        for key, value in values.items():
            theirs.create_dataset(key, data=value).attrs.update(names.get(key, {}))
        for key in values:
            _datasets_same(f["theirs"][key], f["ours"][key])
            assert dict(f["theirs"][key].attrs).keys() == dict(f["ours"][key].attrs).keys()
        assert sorted(f["ours/frames"]) == ["grüß", "tool"]
        assert f["ours/frames/tool"].id.get_create_plist().get_obj_track_times() == \
            f["theirs/frames/tool"].id.get_create_plist().get_obj_track_times()


def test_every_kind_of_scalar_is_written_as_create_dataset_writes_it(tmp_path):
    values = {**{k: v for k, v in VALUES.items() if k not in ("empty",)}, "nan": float("nan"),
              "false": False, "blank": "", "strided": np.arange(6.0).reshape(2, 3)[:, ::2]}
    with h5py.File(tmp_path / "d.h5", "w") as f:
        theirs, ours = f.create_group("theirs"), f.create_group("ours")
        for key, value in values.items():
            theirs.create_dataset(key, data=value)
        write_datasets(ours, values)
        for key in values:
            _datasets_same(theirs[key], ours[key])


@pytest.mark.parametrize("name", ["two_link_vertical", "panda_obstacle"])
def test_a_result_files_datasets_read_back_as_h5pys(tmp_path, monkeypatch, name):
    # every dataset the lean writer wrote (the scalars, the curves, the controls and their
    # knots; a robot's frames, joints and spheres) as create_dataset writes it, with the
    # same attributes, the groups on their paths as create_group makes them
    from motionsketch_cli.cli.app import run
    from motionsketch_cli.io import store

    files = {}
    for which, writer in (("ours", write_datasets), ("theirs", None)):
        if writer is None:
            def theirs(group, values, attributes=None):
                for key, value in values.items():
                    group.create_dataset(key, data=value).attrs.update(
                        (attributes or {}).get(key, {}))

            monkeypatch.setattr(store, "write_datasets", theirs)
        out = tmp_path / f"{which}.h5"
        assert run(["solve", str(PROBLEMS / f"{name}.yaml"), "-o", str(out), "-q"]) == 0
        files[which] = h5py.File(out, "r")
    objects = {}
    for which, f in files.items():
        found = objects[which] = {}
        f.visititems(lambda key, node, found=found: found.__setitem__(key, node))
    assert sorted(objects["theirs"]) == sorted(objects["ours"])
    for key, theirs in objects["theirs"].items():
        ours = objects["ours"][key]
        assert type(theirs) is type(ours), key
        if isinstance(theirs, h5py.Group):
            assert theirs.id.get_create_plist().get_obj_track_times() == \
                ours.id.get_create_plist().get_obj_track_times(), key
            continue
        # times (and the messages that quote them) differ run to run
        timed = key.endswith("time_s") or key.endswith("message")
        _datasets_same(theirs, ours, values=not timed)
        assert sorted(theirs.attrs) == sorted(ours.attrs), key
        for attribute in theirs.attrs:  # (compile_time_s's `cached`: the first run's)
            assert timed or np.array_equal(theirs.attrs[attribute], ours.attrs[attribute]), key


def test_a_new_group_is_the_one_create_group_makes(tmp_path):
    with h5py.File(tmp_path / "g.h5", "w") as f:
        theirs = f.create_group("theirs").create_group("7")
        ours = new_group(f.create_group("ours"), "7")
        write_attributes(ours, {"radius": 0.03})
        theirs.attrs["radius"] = 0.03
    with h5py.File(tmp_path / "g.h5", "r") as f:
        for which in ("theirs", "ours"):
            group = f[which]  # (held: the link proxy needs the group open)
            info = group.id.links.get_info(b"7")
            assert info.cset == h5py.h5t.CSET_ASCII and info.type == h5py.h5l.TYPE_HARD
        theirs, ours = f["theirs/7"], f["ours/7"]
        a, b = theirs.id.get_create_plist(), ours.id.get_create_plist()
        assert a.get_obj_track_times() == b.get_obj_track_times()
        assert a.get_link_creation_order() == b.get_link_creation_order()
        assert f["theirs/7"].attrs["radius"] == f["ours/7"].attrs["radius"]
