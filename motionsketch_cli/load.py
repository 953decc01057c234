"""Load a problem: read its YAML (:mod:`spec.yaml`), let the backend that owns its sections
parse it (:mod:`backends`), and build its model.

:func:`load_problem` / :func:`problem_from_text` give the validated :class:`Problem`;
:func:`compile_problem` its :class:`model.base.Model` (the symbolic backend's generated code,
or a robot's), and :func:`model_of` the same, built once while the problem lives.  The
compile cache wraps both from outside (:mod:`io.cache`).
"""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Any

from motionsketch_cli.backends import backend, backend_for
from motionsketch_cli.checks import verify
from motionsketch_cli.errors import ProblemFileError, display_path
from motionsketch_cli.model.base import Model
from motionsketch_cli.spec import limits
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.settings import NativeOptions, native_options
from motionsketch_cli.spec.yaml import Fields, read_problem_text, read_yaml


def problem_from_text(text: str, source: str = "<string>", *, allow: tuple[str, ...] = ()
                      ) -> Problem:
    """Validate the YAML ``text`` of a problem file.

    Raises
    ------
    ProblemFileError
        The text is not YAML or not a mapping.
    ProblemValueError
        A field is missing, unknown, malformed or inconsistent; the message
        names the field and its line.  A file a field names (``robot.urdf``) must lie
        in the problem file's folder or in one of ``allow`` (:meth:`spec.yaml.Fields.file`).
    """
    if len(text.encode("utf-8", "surrogatepass")) > limits.MAX_FILE_BYTES:
        raise ProblemFileError(f"larger than {limits.MAX_FILE_BYTES // 1024} KiB; a problem file "
                               "is a few KiB of YAML", source=source)
    data, lines = read_yaml(text, source)
    return problem_from_data(data, lines, text, source, allow=allow)


def problem_from_data(data: dict, lines: dict[str, int], text: str, source: str = "<string>",
                      *, allow: tuple[str, ...] = ()) -> Problem:
    """:func:`problem_from_text` from the text's YAML already read (``data`` and the line of
    each field, :func:`spec.yaml.read_yaml`): a sweep validates its runs from the file's
    data with their overrides applied, without writing and reading the YAML of each
    (``text`` is kept as the problem's text; it must be the YAML of ``data``)."""
    return backend_for(data).parse(Fields(data, lines, source, allow), text, source)


def load_problem(path: str | Path, *, allow: tuple[str, ...] = ()) -> Problem:
    """Read and validate the problem file at ``path``.

    Raises
    ------
    ProblemFileError
        The file cannot be read or is not YAML.
    ProblemValueError
        See :func:`problem_from_text`.
    """
    return problem_from_text(read_problem_text(path), display_path(path), allow=allow)


def compile_problem(problem: Problem, *, check: bool = True, native: NativeOptions | None = None,
                    lie_depth: int | None = None, points: int | None = None) -> Model:
    """The model of ``problem`` by its backend (:meth:`backends.base.Backend.build`), with
    ``check`` verified on the sketch at ``points`` grid points (default: the file's;
    :func:`checks.verify`: a solve checks again on the grid it solves on).  ``native``:
    whether and where its C code may be built (default: this process's switches,
    :func:`spec.settings.native_options`); ``lie_depth``: the deepest Lie bracket of the
    controllability check (default: the backend's).

    Raises
    ------
    GeometryError
        The geometry is not usable (a singular frame, fields not admissible, an expression
        outside its domain on the sketch).
    """
    options = native_options() if native is None else native
    model = backend(problem.backend).build(problem, native=options, lie_depth=lie_depth)
    if check:
        verify(model, problem, points)
    return model


#: The models :func:`model_of` built: by the problem's identity, with the problem (weakly) and
#: the native options they were built with.
_built: dict[int, tuple[Any, NativeOptions, Model]] = {}


def model_of(problem: Problem, native: NativeOptions) -> Model:
    """:func:`compile_problem` of ``problem`` (unchecked), built once while the problem lives
    and the native options stay: a problem solved again through the Python API (a parameter
    study) is not compiled again (the vertical arm's code generation in sympy: 0.1 s of its
    0.28 s solve).  A :class:`Problem` cannot change (a frozen dataclass); another problem,
    even an equal one, is built for itself."""
    key = id(problem)
    found = _built.get(key)
    if found is not None and found[0]() is problem and found[1] == native:
        return found[2]
    model = compile_problem(problem, check=False, native=native)
    _built[key] = (weakref.ref(problem), native, model)
    weakref.finalize(problem, _built.pop, key, None)
    return model
