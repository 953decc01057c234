"""Property-based fuzzing of problem files: mutated shipped problems never crash the loader.

A problem file is untrusted input.  Starting from the shipped problems
(``problems/*.yaml``), hypothesis applies one or more mutations -- delete a key, give a
value another type (numbers incl. nan/inf/huge, bools, None, strings, lists, mappings),
truncate the text, insert characters (YAML specials, unicode, tabs, line breaks), put a
hostile expression (``__import__('os').system('touch MARK')``, an exponent tower, a
generator frame escape, ...) in place of an expression, add an alias bomb, duplicate a
key, rename the states -- and checks the contract of the loading stages:

* :func:`problem_from_text` returns a :class:`Problem` or raises a
  :class:`ProblemError` (nothing else: no TypeError, KeyError, RecursionError, ...),
  whose ``str()`` is one line and starts with the file name;
* :func:`compile_problem` of a problem that loaded either succeeds or raises a
  :class:`ProblemError`;
* nothing the file says is executed: no file ``MARK`` appears in the working directory
  (each test runs in an empty temporary one, checked after every example), the temporary
  folder or the repository.

The runs are deterministic (``derandomize=True``, no example database), so that CI
sees the same examples every time.  The bugs found while writing this file are kept
at the end: the fixed ones as regression tests (characters YAML does not allow, line
breaks in keys and expressions, a 9600-digit constant in the sketch), the open one as
an ``xfail(strict=True)`` test that fails (XPASS) once it is fixed.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from motionsketch_cli import problem_from_text
from motionsketch_cli.errors import ProblemError
from motionsketch_cli.spec.problem import Problem

from .conftest import COSTLY_TO_COMPILE, ROOT, SHIPPED_FILES, SMALL_ARM

SOURCE = "fuzz.yaml"
SHIPPED = {path.stem: path.read_text() for path in SHIPPED_FILES}
assert SHIPPED, "no shipped problems found"

#: Characters PyYAML's reader refuses anywhere in the text (NUL, control characters, DEL,
#: C1 controls, surrogates, U+FFFE): the loader must turn them into a located ProblemError.
UNREADABLE = [chr(c) for c in range(0x20) if chr(c) not in "\t\n\r"]
UNREADABLE += ["\x7f", *map(chr, range(0x80, 0x85)), *map(chr, range(0x86, 0xA0)), "\ud800",
               "\udfff", "\ufffe", "\uffff"]

#: Expressions that must be refused without being evaluated.
HOSTILE = [
    "__import__('os').system('touch MARK')",
    "__import__('os').system('touch ' + __import__('tempfile').gettempdir() + '/MARK')",
    "open('MARK','w')",
    "open('MARK','w').write('x') and x",
    "eval('1')",
    "exec('1')",
    "exec(\"open('MARK','w')\")",
    "compile('1', 'f', 'eval')",
    "getattr(x, '__class__')",
    "globals()",
    "(lambda: 1)()",
    "(lambda: open('MARK','w'))()",
    "x.__class__",
    "x.__class__.__mro__[-1].__subclasses__()",
    "().__class__.__bases__[0].__subclasses__()",
    "(a for a in [1]).gi_frame.f_globals",
    "(a for a in [1]).gi_frame.f_globals['__builtins__']['open']('MARK','w')",
    "[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == 'Popen']",
    "sin('open(\"MARK\",\"w\")')",
    "sin(x, key=open('MARK','w'))",
    "Symbol('x')",
    "sympify('open(\"MARK\",\"w\")')",
    "S('open(\"MARK\",\"w\")')",
    "Function('f')(x)",
    "9**9**9**9",
    "2**2**2**2**2",
    "10**400",
    "exp(exp(100))",
    "x**100000",
    "1/(x-x)",
    "1/(t-t)",
    "1/0",
    "'a'*10**9",
    "[1]*10**9",
    "[" * 500,
    "(" * 500,
    "-" * 5000 + "1",
    "x" + "+x" * 3000,
    "x if x else x",
    "x < 1",
    "x ^ 2",
    "x // 2",
    "1j",
    "True",
    "None",
    "b'x'",
    "f'{x}'",
    "(y := 1)",
    "*x",
    "x; import os",
    "\\N{LATIN SMALL LETTER X}",
    "ｘ + 1",  # fullwidth x: NFKC folds it to x
    "ﬁ",
    "nan",
    "oo",
    "zoo",
    "I",
    "E**1000",
    "",
]  # fmt: skip


# --------------------------------------------------------------------------- helpers


def one_line(text: str) -> bool:
    """No line break nor any other unprintable character (``\\n``, ``\\r``, U+2028, ...)."""
    return text.isprintable()


def note(what: str) -> None:
    """Count an outcome in hypothesis' statistics (``--hypothesis-show-statistics``)."""
    try:
        event(what)
    except InvalidArgument:  # called outside a property
        pass


def marks() -> dict[Path, bool]:
    return {path: path.exists() for path in (Path(tempfile.gettempdir()) / "MARK",
                                             ROOT / "MARK", Path.home() / "MARK")}


def check_load(text: str, workdir: Path) -> Problem | None:
    """Load ``text`` in the empty ``workdir``: a Problem or a one-line ProblemError."""
    before = marks()
    try:
        problem = problem_from_text(text, SOURCE)
    except ProblemError as exc:
        note(f"refused: {type(exc).__name__}")
        message = str(exc)
        assert one_line(message), repr(message)
        assert message.startswith(SOURCE), message
        problem = None
    else:
        note("loaded")
        assert isinstance(problem, Problem)
    finally:
        assert list(workdir.iterdir()) == [], "loading created files in the working directory"
        assert marks() == before, "loading created a MARK file"
    return problem


def paths_of(data, most: int = 2000) -> list[tuple]:
    """The (key or index) paths of a parsed YAML document, parents before children.

    A node shared by aliases is entered once (an alias bomb expands to billions of
    paths), and at most ``most`` paths are listed.
    """
    out: list[tuple] = []
    seen: set[int] = set()
    stack: list[tuple[object, tuple]] = [(data, ())]
    while stack and len(out) < most:
        node, prefix = stack.pop(0)
        if not isinstance(node, (dict, list)) or id(node) in seen:
            continue
        seen.add(id(node))
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for key, value in items:
            out.append(prefix + (key,))
            stack.append((value, prefix + (key,)))
    return out[:most]


def parent_of(data, path):
    for key in path[:-1]:
        data = data[key]
    return data


def string_paths(data) -> list[tuple]:
    return [p for p in paths_of(data) if isinstance(parent_of(data, p)[p[-1]], str)]


def dump(data, draw) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=draw(st.booleans()),
                          default_flow_style=draw(st.sampled_from([False, None])))


def load(text):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return None


# --------------------------------------------------------------------------- strategies

#: Any character at all (surrogates included: problem_from_text takes any str).
chars = st.characters(exclude_categories=())
any_text = st.text(chars, max_size=30)
names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True)
scalars = st.one_of(
    st.integers(-10, 10**6),
    st.integers(),
    st.sampled_from([0, -1, 2**63, 10**300, 10**400, 10**4299]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1.7e308, float("nan"), float("inf"),
                     -float("inf"), 5e-324]),
    st.booleans(),
    st.none(),
    any_text,
    names,
    st.sampled_from(HOSTILE),
)
values = st.one_of(scalars, st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(st.one_of(names, any_text, st.integers(), st.booleans(), st.none()),
                        inner, max_size=4),
    ),
    max_leaves=12,
))
#: Characters inserted into the raw text: YAML's specials, whitespace, unicode.
inserted = st.text(
    st.one_of(
        st.sampled_from(list("&*!|>{}[]:,#%@`'\"?-<=~^\\ \t\n\r") + ["\x85", "\u2028",
                                                                     "\ufeff", "\xa0"]),
        st.sampled_from(UNREADABLE),
        chars,
    ),
    min_size=1, max_size=8,
)


@st.composite
def delete_key(draw, text):
    data = load(text)
    paths = paths_of(data)
    if not paths:
        return text
    path = draw(st.sampled_from(paths))
    del parent_of(data, path)[path[-1]]
    return dump(data, draw)


@st.composite
def retype(draw, text):
    data = load(text)
    paths = paths_of(data)
    if not paths:
        return dump(draw(values), draw)
    path = draw(st.sampled_from(paths))
    parent_of(data, path)[path[-1]] = draw(values)
    return dump(data, draw)


@st.composite
def hostile_expression(draw, text):
    data = load(text)
    paths = string_paths(data)
    if not paths:
        return text
    path = draw(st.sampled_from(paths))
    parent_of(data, path)[path[-1]] = draw(st.sampled_from(HOSTILE))
    return dump(data, draw)


def small_expressions(names: list[str]):
    """Small expressions of the language over ``names`` (cheap to compile)."""
    leaf = st.one_of(st.sampled_from(names), st.integers(-3, 3).map(str),
                     st.sampled_from(["pi", "0.5", "1e-3", "2.5"]))
    return st.recursive(leaf, lambda inner: st.one_of(
        st.tuples(st.sampled_from(["sin", "cos", "exp", "atan", "tanh", "sqrt", "log", "abs"]),
                  inner).map(lambda p: f"{p[0]}({p[1]})"),
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/"]), inner).map(
            lambda p: f"({p[0]} {p[1]} {p[2]})"),
        st.tuples(inner, st.integers(-3, 3)).map(lambda p: f"({p[0]})**{p[1]}"),
    ), max_leaves=4)


@st.composite
def other_expression(draw, text):
    """Replace an expression (a string in the document) by another one of the language."""
    data = load(text)
    paths = string_paths(data)
    if not paths:
        return text
    state = data.get("state") if isinstance(data, dict) else None
    names = [s for s in state if isinstance(s, str)] if isinstance(state, list) else []
    free = [p for p in paths if p[0] in ("vector_fields", "constraints") and
            p[:2] != ("constraints", "holonomic")]  # changing these keeps the file valid
    path = draw(st.sampled_from(free if free and draw(st.booleans()) else paths))
    parent_of(data, path)[path[-1]] = draw(small_expressions(names + ["t"]))
    return dump(data, draw)


@st.composite
def alias_bomb(draw, text):
    """A value that aliases one list ``depth`` times over (width ** depth leaves)."""
    width, depth = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    node: object = [draw(st.sampled_from(["x", "1", "lol"]))] * width
    for _ in range(depth):
        node = [node] * width
    data = load(text)
    paths = paths_of(data)
    if not paths:
        return dump({"description": node}, draw)
    path = draw(st.sampled_from(paths))
    parent_of(data, path)[path[-1]] = node
    return dump(data, draw)


@st.composite
def truncate(draw, text):
    return text[: draw(st.integers(0, len(text)))]


@st.composite
def insert(draw, text):
    at = draw(st.integers(0, len(text)))
    return text[:at] + draw(inserted) + text[at:]


@st.composite
def duplicate_key(draw, text):
    lines = text.splitlines(keepends=True)
    keyed = [i for i, line in enumerate(lines) if re.match(r"\s*[\w.-]+\s*:", line)]
    if not keyed:
        return text
    i = draw(st.sampled_from(keyed))
    return "".join(lines[: i + 1] + [lines[i] if lines[i].endswith("\n") else "\n" + lines[i]]
                   + lines[i + 1:])


@st.composite
def rename_states(draw, text):
    """Rename the states to x0, x1, ... in a random order, all at once (as words)."""
    data = load(text)
    state = data.get("state") if isinstance(data, dict) else None
    if not isinstance(state, list) or not all(isinstance(s, str) for s in state):
        return text
    order = draw(st.permutations(range(len(state))))
    new = {old: f"x{i}" for old, i in zip(state, order, strict=True)}
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, new)) + r")\b")
    return pattern.sub(lambda m: new[m.group(1)], text)


MUTATIONS = [delete_key, retype, hostile_expression, other_expression, alias_bomb, truncate,
             insert, duplicate_key, rename_states]


@st.composite
def mutated_problems(draw, mutations=MUTATIONS, most=3, names=None):
    text = SHIPPED[draw(st.sampled_from(names or sorted(SHIPPED)))]
    for mutation in draw(st.lists(st.sampled_from(mutations), min_size=1, max_size=most)):
        text = draw(mutation(text))
    return text


# --------------------------------------------------------------------------- examples

BROCKETT_RENAMED = re.sub(r"\bx([123])\b", lambda m: f"x{int(m.group(1)) - 1}",
                          SHIPPED["brockett"])
ARM_RENAMED = re.sub(r"\b(x|y|th1|th2)\b",
                     lambda m: {"x": "x2", "y": "x0", "th1": "x3", "th2": "x1"}[m.group(1)],
                     SHIPPED["two_link_benchmark"])
CODE_IN_STRING = SHIPPED["two_link_benchmark"].replace(
    "L1*sin(th1) + L2*sin(th2) - y", "sin('open(\"MARK\",\"w\")')")
ALIAS_BOMB = SHIPPED["unicycle_parallel_park"] + "".join(
    f"x{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9) if i else ', '.join(['lol'] * 9)}]\n"
    for i in range(9))
ALIAS_BOMB_IN_A_VALUE = SHIPPED["unicycle_parallel_park"] + "parameters:\n" + "".join(
    f"  b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9) if i else ', '.join(['1'] * 9)}]\n"
    for i in range(9))
NESTED_BRACKETS = "[" * 10_000
EXAMPLES = [
    CODE_IN_STRING, BROCKETT_RENAMED, ARM_RENAMED, ALIAS_BOMB, ALIAS_BOMB_IN_A_VALUE,
    NESTED_BRACKETS, SHIPPED["brockett"].replace("state: [x1, x2, x3]", "state: " + "[" * 10_000),
    "{" * 10_000, "- " * 5_000, "a:\n" + "".join(" " * i + "b:\n" for i in range(1, 60)),
    "&a [*a]", "&a {b: *a}", "<<: *a", "!!python/object/apply:os.system ['touch MARK']",
    "state: !!python/name:os.system\n", "state: [x]\nstart: !!binary aGVsbG8=\n",
    "", "---\n---\n", "state: [x]\nstart: 2001-02-30\n", SMALL_ARM + "name: dup\n",
    SMALL_ARM.replace("k: 300", "k: " + "9" * 5000), SMALL_ARM + "x" * 130_000,
    "\ufeff" + SMALL_ARM,
]


def test_the_examples_are_what_they_claim():
    assert "x0" in BROCKETT_RENAMED and "x3" not in BROCKETT_RENAMED
    assert problem_from_text(BROCKETT_RENAMED, SOURCE).state_names == ("x0", "x1", "x2")
    assert problem_from_text(ARM_RENAMED, SOURCE).state_names == ("x2", "x0", "x3", "x1")
    assert "sin('open" in CODE_IN_STRING
    for text in (ALIAS_BOMB, ALIAS_BOMB_IN_A_VALUE):
        with pytest.raises(ProblemError, match="alias|expected an expression"):
            problem_from_text(text, SOURCE)
    with pytest.raises(ProblemError, match="nested"):
        problem_from_text(NESTED_BRACKETS, SOURCE)


# --------------------------------------------------------------------------- properties

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.filter_too_much,
                                       HealthCheck.data_too_large])


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty working directory for the test (checked empty after every example)."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def with_examples(texts):
    """``@example(text=...)`` for each of ``texts`` (tried before the random ones)."""
    def decorate(test):
        for text in reversed(texts):
            test = example(text=text)(test)
        return test
    return decorate


@pytest.mark.slow
@with_examples(EXAMPLES)
@FUZZ
@given(text=mutated_problems())
def test_loading_a_mutated_problem_is_a_problem_or_a_problem_error(text, workdir):
    check_load(text, workdir)


@pytest.mark.slow
@settings(FUZZ, max_examples=200)
@given(text=mutated_problems(mutations=[hostile_expression], most=2))
def test_hostile_expressions_are_refused_without_running(text, workdir):
    check_load(text, workdir)


@pytest.mark.slow
@settings(FUZZ, max_examples=300)
@given(text=mutated_problems(mutations=[insert, truncate], most=4))
def test_damaged_text_is_a_problem_or_a_problem_error(text, workdir):
    check_load(text, workdir)


#: Every (shipped problem, key or index path) pair: the fields a mutation can hit.
FIELDS = [(name, path) for name, text in SHIPPED.items() for path in paths_of(load(text))]


@pytest.mark.slow
def test_deleting_any_field_of_any_shipped_problem(workdir):
    """Exhaustively: each key or list entry of each shipped problem deleted in turn."""
    outcomes = set()
    for name, path in FIELDS:
        data = load(SHIPPED[name])
        del parent_of(data, path)[path[-1]]
        outcomes.add(check_load(yaml.safe_dump(data, sort_keys=False), workdir) is None)
    assert outcomes == {True, False}, "some deletions load (optional keys), others do not"


@pytest.mark.slow
@settings(FUZZ, max_examples=300)
@given(field=st.sampled_from(FIELDS), value=values, flow=st.sampled_from([False, None]))
def test_retyping_any_field_is_a_problem_or_a_problem_error(field, value, flow, workdir):
    name, path = field
    data = load(SHIPPED[name])
    parent_of(data, path)[path[-1]] = value
    check_load(yaml.safe_dump(data, sort_keys=False, default_flow_style=flow), workdir)


#: Mutations that often keep a problem loadable, so that the compiler sees it.
GENTLE = [rename_states, delete_key, retype, hostile_expression, other_expression]
#: The shipped problems the compiler fuzz mutates: all but those whose sympy compile takes
#: seconds, so that its examples are spent on mutations.
TO_COMPILE = tuple(sorted(set(SHIPPED) - set(COSTLY_TO_COMPILE)))


@pytest.mark.slow
@settings(FUZZ, max_examples=40)
@given(text=mutated_problems(mutations=GENTLE, most=2, names=TO_COMPILE))
@example(text=BROCKETT_RENAMED)
@example(text=ARM_RENAMED)
@example(text=SHIPPED["unicycle_obstacle"].replace("barrier: {c: 1, p: 2}",
                                                   "barrier: {c: 0, p: 2}"))
def test_compiling_a_loaded_problem_is_a_compiled_problem_or_a_problem_error(text, workdir):
    from motionsketch_cli.load import compile_problem
    from motionsketch_cli.model.base import Model

    problem = check_load(text, workdir)
    assume(problem is not None)
    before = marks()
    try:
        compiled = compile_problem(problem)
    except ProblemError as exc:
        note(f"not compiled: {type(exc).__name__}")
        assert one_line(str(exc)), repr(str(exc))
        assert str(exc).startswith(SOURCE), str(exc)
    else:
        note("compiled")
        assert isinstance(compiled, Model)
        assert compiled.state_names == problem.state_names
    finally:
        assert list(workdir.iterdir()) == []
        assert marks() == before


@pytest.mark.slow
def test_renamed_states_compile_to_the_same_geometry():
    """x0, x1, x2 as user names must not chain into the generated code's own x0, x1, ..."""
    import numpy as np

    from motionsketch_cli.load import compile_problem

    original = compile_problem(problem_from_text(SHIPPED["brockett"], SOURCE))
    renamed = compile_problem(problem_from_text(BROCKETT_RENAMED, SOURCE))
    x = np.random.default_rng(1).normal(size=(7, 3))
    np.testing.assert_array_equal(original.F(x), renamed.F(x))
    np.testing.assert_array_equal(original.G(x, 300.0), renamed.G(x, 300.0))
    # a permutation of x0.. over the arm's states: F's rows follow the state order
    arm_problem = problem_from_text(SHIPPED["two_link_benchmark"], SOURCE)
    arm = compile_problem(arm_problem)
    permuted = compile_problem(problem_from_text(ARM_RENAMED, SOURCE))
    v = arm_problem.sketch(np.linspace(0, 1, 9))
    np.testing.assert_allclose(arm.q(v), permuted.q(v), atol=1e-12)
    np.testing.assert_allclose(np.abs(np.linalg.det(arm.G(v, 300.0))),
                               np.abs(np.linalg.det(permuted.G(v, 300.0))), rtol=1e-9)


# --------------------------------------------------------------------------- regressions
# Bugs found while writing this file: the fixed ones must stay fixed, the open ones are
# marked xfail(strict=True).


@pytest.mark.parametrize("char", UNREADABLE, ids=repr)
def test_a_character_yaml_does_not_allow_is_a_located_problem_error(char, workdir):
    text = SMALL_ARM.replace("name: small_arm", f"name: small{char}arm")
    with pytest.raises(ProblemError) as info:
        problem_from_text(text, SOURCE)
    assert info.value.line == 1
    check_load(text, workdir)


@pytest.mark.parametrize(
    "text",
    [SMALL_ARM + '"a\\nb": 1\n',
     SMALL_ARM + '"a\\nb": 1\n"a\\nb": 2\n',
     SMALL_ARM.replace("start: {x:", 'start: {"a\\nb": 1, x:'),
     SMALL_ARM.replace("metric: {k: 300}", 'metric: {k: 300, "a\\r\\nb": 1}'),
     SMALL_ARM + 'parameters: {"a\\nb": 1}\n',
     SMALL_ARM + 'vector_fields: {"a\\nb": [0, 0, 0, 0]}\n',
     SMALL_ARM.replace("    - sin(th1) + sin(th2) - y\n",
                       "    - |\n      (sin(th1).\n      real)\n"),
     SMALL_ARM.replace("    - sin(th1) + sin(th2) - y\n", "    - |\n      x +\n      foo(y)\n")],
    ids=["top", "duplicate", "start", "metric", "parameters", "vector_fields",
         "expression over lines", "unknown function over lines"],
)
def test_a_line_break_in_a_key_or_an_expression_gives_a_one_line_error(text, workdir):
    assert check_load(text, workdir) is None


def test_a_huge_folded_constant_in_the_sketch_is_a_problem_error(workdir):
    """Once accepted by the language, then str() of its 9600 digits raised ValueError."""
    text = SMALL_ARM.replace("th2: -pi/4 + pi/2*t",
                             "th2: -pi/4 + pi/2*t + (((t - t + 10)**32)**32)**32")
    check_load(text, workdir)


def test_a_far_obstacle_is_refused_without_a_numpy_warning(workdir):
    """Once it loaded and numpy's norm overflowed with a two-line RuntimeWarning; obstacles
    now live in the states' range |x| <= 1e6 (limits.MAX_STATE_VALUE)."""
    import warnings

    text = SHIPPED["unicycle_obstacle"].replace("center: [1, 0]", "center: [1e200, 0]")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_load(text, workdir) is None
