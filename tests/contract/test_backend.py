"""The contract of the Backend seam (``motionsketch_cli/backends/base.py`` and the registry,
``backends/__init__.py``): how a family of models reads its sections of a problem file and
builds a :class:`model.base.Model`, and (where its models are worth caching) keys, saves
and restores their code for the compile cache.

Parametrised over :data:`backends.BACKENDS`, so a registered backend is tested as soon as
it is listed.  For each:

* it declares itself consistently (its name, its sections, none shared with another
  backend) and has what it requires installed (the test extra installs every backend's);
* the loader hands it exactly the shipped problems it owns (by their sections; the default
  backend the rest), and it parses every one of them;
* it builds a Model (an instance of the base class, with the problem's states, form and
  drift) from each of its problems in ``BUILT`` -- small ones, to keep this fast; every
  shipped problem's model is held to the Model contract in ``tests/contract/test_model.py``
  -- and describes it (``msketch check``);
* where it caches (:meth:`~Backend.code_key` not None): the key is plain data, the same for
  the same problem read twice and for changes of what the code does not depend on (k, the
  grid), different for changed constraints (``CONSTRAINT_EDITS``) and between the shipped
  problems; :meth:`~Backend.save`'s body is plain data and :meth:`~Backend.restore` gives a
  model whose frame, metric, drift, constraints and brackets are the built one's, bit for
  bit; a damaged body raises.  Where it does not, save and restore say so.

A new backend must ship at least one problem in ``problems/``, list one of them in ``BUILT``
and, if it caches, give an edit of its constraints in ``CONSTRAINT_EDITS``.
"""

from __future__ import annotations

import copy
import functools
import json

import numpy as np
import pytest
import yaml

from motionsketch_cli import load_problem, problem_from_text
from motionsketch_cli.backends import BACKENDS, DEFAULT, backend_for
from motionsketch_cli.model.base import Model
from motionsketch_cli.spec.settings import native_options
from motionsketch_cli.spec.yaml import Fields, read_problem_text, read_yaml

from ..conftest import PROBLEMS, SHIPPED_FILES

#: Small shipped problems each backend builds here (every kind it has: holonomic tasks, an
#: obstacle, drift).
BUILT = {
    "symbolic": ("three_link_rail", "double_integrator", "dynamic_unicycle"),
    "pinocchio": ("panda_obstacle", "double_pendulum_urdf"),
}


def _double_first_constraint(data: dict) -> dict:
    """The same solution set, other expressions: q_0 -> 2 q_0."""
    data["constraints"]["holonomic"][0] = f"2*({data['constraints']['holonomic'][0]})"
    return data


#: For each caching backend: (shipped problem, an edit of its file's data that changes its
#: constraints).
CONSTRAINT_EDITS = {"symbolic": ("two_link_vertical", _double_first_constraint)}
#: Edits of what no model's code depends on (the penalty, the grid).
NEUTRAL_EDITS = (
    lambda data: {**data, "metric": {**data.get("metric", {}), "k": 123.0}},
    lambda data: {**data, "solver": {**data.get("solver", {}), "points": 33}},
)

NAMES = sorted(BACKENDS)


def data_of(path) -> dict:
    return yaml.safe_load(read_problem_text(path))


@functools.cache
def loaded(path):
    """The shipped problem at ``path``, read once for the module (a second read is fresh)."""
    return load_problem(path)


def owned(name: str) -> list:
    """The shipped problems the registry hands to the backend ``name``."""
    return [p for p in SHIPPED_FILES if backend_for(data_of(p)) is
            BACKENDS[name]]


def edited(path, edit) -> object:
    """The problem of the file at ``path`` with its data edited."""
    data = edit(copy.deepcopy(data_of(path)))
    return problem_from_text(yaml.safe_dump(data, sort_keys=False), str(path))


def points(problem, n: int, M: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return problem.sketch(rng.uniform(0.1, 0.9, M)) + 0.02 * rng.standard_normal((M, n))


@pytest.fixture(scope="module")
def models():
    """(problem, model built by the backend itself) of each problem in BUILT, once for the
    module."""
    out = {}
    for name, problems in BUILT.items():
        for stem in problems:
            problem = load_problem(PROBLEMS / f"{stem}.yaml")
            out[stem] = problem, BACKENDS[name].build(problem, native=native_options())
    return out


@pytest.fixture(params=NAMES)
def name(request):
    return request.param


def test_the_registry(name):
    backend = BACKENDS[name]
    assert backend.name == name
    assert isinstance(backend.sections, tuple) and all(isinstance(s, str)
                                                       for s in backend.sections)
    assert backend.sections or name == DEFAULT, "a backend is picked by its own sections"
    for other in NAMES:
        if other != name:
            assert not set(backend.sections) & set(BACKENDS[other].sections)
    assert backend.missing() == [], "the test extra installs every backend's requirements"
    assert isinstance(backend.install, str)


def test_it_parses_the_shipped_problems_it_owns(name):
    backend = BACKENDS[name]
    mine = owned(name)
    assert mine, f"ship a problem of the {name} backend in problems/"
    for path in mine:
        data = data_of(path)
        assert backend.owns(data) or name == DEFAULT
        problem = loaded(path)
        assert problem.backend == name
        assert len(problem.start) == len(problem.goal) == problem.n
        # the backend's own parse is what the loader ran
        text = read_problem_text(path)
        fields = Fields(*read_yaml(text, str(path)), str(path))
        again = backend.parse(fields, text, str(path))
        assert (again.name, again.state_names, again.form) == (problem.name,
                                                              problem.state_names, problem.form)
        np.testing.assert_array_equal(again.start, problem.start)
        np.testing.assert_array_equal(again.goal, problem.goal)


def test_every_backend_builds_some_problems(name):
    assert set(BUILT.get(name, ())) & {p.stem for p in owned(name)}, \
        f"list a small shipped problem of the {name} backend in BUILT"
    assert set(BUILT[name]) <= {p.stem for p in owned(name)}


def built_cases():
    return [(name, stem) for name in NAMES for stem in BUILT.get(name, ())]


@pytest.mark.parametrize(("name", "stem"), built_cases())
def test_it_builds_a_model(models, name, stem):
    problem, model = models[stem]
    backend = BACKENDS[name]
    assert isinstance(model, Model)
    assert (model.n, tuple(model.state_names)) == (problem.n, tuple(problem.state_names))
    assert model.form == problem.form and model.has_drift == problem.drifting
    assert model.has_barrier == (bool(problem.obstacles) and problem.barrier[0] > 0)
    F = model.F(problem.start)
    assert F.shape == (model.n, model.m + model.p) and np.isfinite(F).all()
    lines = backend.describe(problem, model)
    assert isinstance(lines, list) and all(isinstance(line, str) for line in lines)


@pytest.mark.parametrize("name", NAMES)
def test_code_keys(name):
    backend = BACKENDS[name]
    keys = {}
    for path in owned(name):
        key = backend.code_key(loaded(path))
        assert key == backend.code_key(load_problem(path)), "the same problem, another key"
        keys[path.stem] = key
    if all(key is None for key in keys.values()):  # not cached: nothing to restore
        assert name not in CONSTRAINT_EDITS
        return
    assert None not in keys.values(), "a backend keys all of its problems or none"
    plain = {stem: json.dumps(key) for stem, key in keys.items()}  # plain data
    assert len(set(plain.values())) == len(plain), "two shipped geometries share a key"
    assert name in CONSTRAINT_EDITS, f"give an edit of a {name} problem's constraints"
    stem, edit = CONSTRAINT_EDITS[name]
    path = PROBLEMS / f"{stem}.yaml"
    assert json.dumps(backend.code_key(edited(path, edit))) != plain[stem]
    for neutral in NEUTRAL_EDITS:
        assert json.dumps(backend.code_key(edited(path, neutral))) == plain[stem]


@pytest.mark.parametrize(("name", "stem"), built_cases())
def test_save_and_restore(models, name, stem):
    problem, model = models[stem]
    backend = BACKENDS[name]
    if backend.code_key(problem) is None:
        with pytest.raises(NotImplementedError):
            backend.save(model)
        with pytest.raises(NotImplementedError):
            backend.restore({})
        return
    body = json.loads(json.dumps(backend.save(model)))  # plain data, as the cache writes it
    restored = backend.restore(body, native_options())
    assert isinstance(restored, Model)
    for attribute in ("state_names", "field_names", "n", "m", "p", "n_holonomic", "form",
                      "has_barrier", "has_drift", "bracket_depths", "lie_depth", "guards",
                      "fields_given", "max_order"):
        assert getattr(restored, attribute) == getattr(model, attribute), attribute
    x = points(problem, model.n)
    for mine, theirs in ((restored.frame(x, 2), model.frame(x, 2)),
                         (restored.metric(x, 300.0, 2)[0], model.metric(x, 300.0, 2)[0]),
                         (restored.covectors(x, 2)[0], model.covectors(x, 2)[0]),
                         (restored.drift(x, 2)[0], model.drift(x, 2)[0]),
                         ((restored.q(x), restored.brackets(x), restored.guard_values(x)),
                          (model.q(x), model.brackets(x), model.guard_values(x)))):
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(Exception):  # noqa: B017 -- anything wrong with a body: it raises
        backend.restore({key: None for key in body}, native_options())
