"""Attributes of a new HDF5 object, and small datasets of a group, written through h5py's
low-level calls, the types and dataspaces made once per dtype and shape: the same attributes,
of the same HDF5 types, as ``obj.attrs.update(mapping)`` writes, in half its time, and the
same datasets as ``group.create_dataset(key, data=value)`` (:func:`write_datasets`: a result
file's 70-80 scalars, 0.2 ms each through h5py's checks).

A robot's result file holds one group of 8 attributes per body obstacle (a scene shape and a
sphere radius: 132-166 on a MotionBenchMaker bookshelf), and h5py's own path costs about
130 us an attribute here (HDF5 2.0's create and write 58 us of it, the rest the checks and
the conversions h5py makes each time): 0.2 s of a request's 0.8 s.  Only for an object that
has none of these attributes yet (nothing is replaced).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

#: Text, as h5py stores a Python str: variable-length UTF-8.
TEXT = h5py.string_dtype()

_types: dict[np.dtype, tuple[Any, Any]] = {}
_spaces: dict[tuple[int, ...], Any] = {}


def attribute_array(value: Any) -> np.ndarray:
    """The array h5py makes of an attribute's value: text (a str, or a sequence of them) as
    variable-length UTF-8, numbers as numpy makes them."""
    if isinstance(value, str):
        return np.array(value, dtype=TEXT)
    array = np.asarray(value)
    if array.dtype.kind in "UO":
        return np.array(value, dtype=TEXT)
    return array


def _prepared(value: Any) -> tuple[np.ndarray, tuple[Any, Any], Any]:
    """(the C-ordered array of ``value`` (:func:`attribute_array`), its (file type, memory
    type) as h5py makes them, its dataspace), the types and spaces made once."""
    array = np.asarray(attribute_array(value), order="C")
    types = _types.get(array.dtype)
    if types is None:
        types = _types[array.dtype] = (h5py.h5t.py_create(array.dtype, logical=True),
                                       h5py.h5t.py_create(array.dtype))
    space = _spaces.get(array.shape)
    if space is None:
        space = _spaces[array.shape] = h5py.h5s.create_simple(array.shape)
    return array, types, space


def write_attributes(obj: h5py.Group | h5py.Dataset, mapping: Mapping[str, Any]) -> None:
    """``mapping``'s values as new attributes of ``obj`` (h5py's ``attrs.update`` for an
    object without them)."""
    for key, value in mapping.items():
        array, types, space = _prepared(value)
        attribute = h5py.h5a.create(obj.id, key.encode("utf-8"), types[0], space)
        try:
            if array.size:
                attribute.write(array, mtype=types[1])
        finally:
            attribute.close()


_dataset_plist: list[Any] = []
_group_plists: list[Any] = []


def _link_and_group_plists() -> tuple[Any, Any]:
    """The link creation property list (intermediate groups created, ASCII names) and the
    group creation one (no times tracked) that ``create_group`` and ``create_dataset`` use,
    made once."""
    if not _group_plists:
        lcpl = h5py.h5p.create(h5py.h5p.LINK_CREATE)
        lcpl.set_create_intermediate_group(True)
        lcpl.set_char_encoding(h5py.h5t.CSET_ASCII)
        gcpl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
        gcpl.set_obj_track_times(False)
        _group_plists.extend((lcpl, gcpl))
    return _group_plists[0], _group_plists[1]


def new_group(parent: h5py.Group, name: str) -> h5py.Group:
    """A new empty group ``name`` (ASCII) of ``parent``, as ``parent.create_group(name)``
    makes it (the same link and group properties: no times tracked, no creation order), its
    property lists made once: 0.05 ms a group where h5py's checks take 0.1 (a robot's result
    holds one per body obstacle, up to 166)."""
    lcpl, gcpl = _link_and_group_plists()
    return h5py.Group(h5py.h5g.create(parent.id, name.encode("ascii"), lcpl=lcpl, gcpl=gcpl))


def write_datasets(group: h5py.Group, mapping: Mapping[str, Any],
                   attributes: Mapping[str, Mapping[str, Any]] | None = None) -> None:
    """``mapping``'s values as new datasets of ``group``, as ``group.create_dataset(key,
    data=value)`` makes them (contiguous, no times tracked; text as variable-length UTF-8; a
    key of path parts creates its groups: ``frames/tool/planned``), with the ``attributes``
    given per key: 0.1 ms a dataset where h5py's checks and its group lookups take 0.5 (a
    robot's result holds about 20 curves); a key that is not ASCII by h5py itself.  For new
    keys only."""
    if not _dataset_plist:
        plist = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        plist.set_obj_track_times(False)  # h5py's default
        _dataset_plist.append(plist)
    lcpl, _ = _link_and_group_plists()
    parents: dict[str, h5py.Group] = {"": group}
    for key, value in mapping.items():
        if not key.isascii():  # (a robot's frame named in UTF-8): h5py's own way
            group.create_dataset(key, data=value).attrs.update((attributes or {}).get(key, {}))
            continue
        array, types, space = _prepared(value)
        path, _, name = key.rpartition("/")
        dataset = h5py.h5d.create(_parent(parents, path).id, name.encode("ascii"), types[0],
                                  space, dcpl=_dataset_plist[0], lcpl=lcpl)
        try:
            if array.size:
                dataset.write(h5py.h5s.ALL, h5py.h5s.ALL, array, mtype=types[1])
            if attributes and key in attributes:
                write_attributes(h5py.Dataset(dataset), attributes[key])
        finally:
            dataset.close()


def _parent(parents: dict[str, h5py.Group], path: str) -> h5py.Group:
    """The group at ``path`` below ``parents[""]``, made as :func:`new_group` makes groups
    where it is not there yet (as ``create_dataset`` requires a key's groups), remembered in
    ``parents``."""
    found = parents.get(path)
    if found is None:
        above, _, name = path.rpartition("/")
        parent = _parent(parents, above)
        found = parents[path] = (h5py.Group(h5py.h5g.open(parent.id, name.encode("ascii")))
                                 if name in parent else new_group(parent, name))
    return found
