"""THE YAML reader of motionsketch: a problem file's text -> plain data and the line of every
field, bounded; and :class:`Fields`, typed access to that data raising located errors.

Every YAML text the tool reads (a problem file, a sweep's grid file, a sweep's run) goes
through :func:`read_yaml`: PyYAML's safe loader with the nesting depth and the alias
expansion limited (:mod:`limits`), ``1e3`` read as a number (YAML 1.2), duplicate keys
refused, and no constructor beyond plain mappings, lists and scalars.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from motionsketch_cli.errors import ProblemFileError, ProblemValueError, display_path, shorten
from motionsketch_cli.files import FileTooLarge, NotRegularFile, inside, read_regular
from motionsketch_cli.spec import limits


def _node_lines(root: yaml.Node, lines: dict[str, int], source: str) -> None:
    """Record the 1-based line of every node, keyed by its dotted path.

    A mapping entry is located at its key (where a block value starts below it).
    Duplicate keys, which PyYAML accepts silently, are refused here.
    """
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            values = []
            for key_node, value_node in node.value:
                key = str(key_node.value)
                sub = f"{path}.{key}" if path else key
                if key in seen:
                    raise ProblemValueError(
                        f"duplicate key `{key}`; give each key once",
                        source=source, field=sub, line=key_node.start_mark.line + 1,
                    )
                seen.add(key)
                lines[sub] = key_node.start_mark.line + 1
                values.append((value_node, sub))
            stack.extend(reversed(values))  # depth first in document order
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(reversed([(item, f"{path}[{i}]") for i, item in enumerate(node.value)]))


try:  # libyaml's scanner and parser (PyYAML's wheels carry it): 6x faster than Python's
    from yaml._yaml import CParser as _Parser
except ImportError:  # pragma: no cover -- a PyYAML built without libyaml
    _Parser = None


class _Loader(yaml.composer.Composer, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
    """PyYAML's safe loader, bounded: nesting depth and alias expansion are limited
    (:mod:`limits`), and ``1e3`` is a number as in YAML 1.2 (YAML 1.1 wants ``1.0e+3``).

    Its events come from libyaml's parser where PyYAML has it (24 -> 4 ms for an 80-line
    scene), else from PyYAML's own; the nodes are composed here, in Python, either way, so
    that the depth is bounded as they are (libyaml's own composer recurses in C)."""

    yaml_implicit_resolvers = {key: list(value) for key, value in
                               yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def __init__(self, text: str, source: str) -> None:
        self._events = (_Parser(text.encode("utf-8")) if _Parser is not None
                        else yaml.SafeLoader(text))  # its reader refuses control characters
        self.check_event = self._events.check_event
        self.peek_event = self._events.peek_event
        self.get_event = self._events.get_event
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self.source = source
        self.depth = 0
        self.anchors = _Anchors()  # (the composer's own dict, which records an anchor)

    def dispose(self) -> None:
        self._events.dispose()

    def compose_node(self, parent: Any, index: Any) -> yaml.Node:
        self.depth += 1
        if self.depth > limits.MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise ProblemFileError(f"YAML nested more than {limits.MAX_YAML_DEPTH} levels deep",
                                   source=self.source, line=mark.line + 1)
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


class _Anchors(dict):
    """The composer's anchors, remembering whether any was set: without an anchor no alias
    can be (an alias of an unknown anchor is an error), and the document's expanded size is
    its size, with no walk to find it."""

    anchored = False

    def __setitem__(self, key: Any, value: Any) -> None:
        self.anchored = True
        super().__setitem__(key, value)


def _expanded_size(root: yaml.Node, source: str) -> int:
    """The number of nodes of the document with every alias expanded (without expanding).

    Aliases share their anchor's node, so sizes are memoised per node; a node
    reached again while its own size is being computed is a recursive alias.
    """
    size: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    open_nodes: set[int] = set()
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            children = _children(node)
            size[key] = 1 + sum(size[id(c)] for c in children)
            open_nodes.discard(key)
            continue
        if key in size:
            continue
        if key in open_nodes:
            raise ProblemFileError("a YAML alias refers to the node that contains it",
                                   source=source, line=node.start_mark.line + 1)
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)
    return size[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _unique_size(root: yaml.Node) -> int:
    seen: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) not in seen:
            seen.add(id(node))
            stack.extend(_children(node))
    return len(seen)


#: What a problem file must be, said where it is not a mapping.
PROBLEM_MAPPING = "a problem file must be a YAML mapping with keys `state`, `start`, `goal`, ..."


def read_yaml(text: str, source: str, expected: str = PROBLEM_MAPPING
              ) -> tuple[dict, dict[str, int]]:
    """The data of the YAML ``text`` (a mapping; else ``expected`` is the error) and the
    1-based line of every field, by its dotted path (``metric.k``, ``obstacles[0]``).

    Raises
    ------
    ProblemFileError
        Not YAML, nested or aliased beyond the limits (:mod:`limits`), or not a mapping.
    ProblemValueError
        A key given twice.
    """
    loader = None
    try:
        loader = _Loader(text, source)  # its reader refuses NUL and control characters
        anchors = loader.anchors
        node = loader.get_single_node()
        if node is None:
            data = None
        else:
            expanded, unique = ((_expanded_size(node, source), _unique_size(node))
                                if anchors.anchored else (0, 0))
            if expanded > limits.MAX_YAML_EXPANSION * unique + limits.YAML_EXPANSION_SLACK:
                raise ProblemFileError(
                    f"YAML aliases expand this document to {expanded} nodes from {unique}; at "
                    f"most {limits.MAX_YAML_EXPANSION}x (+{limits.YAML_EXPANSION_SLACK}) is "
                    "accepted", source=source, line=1)
            data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        if "maximum nesting depth" in str(exc.problem):  # libyaml's own bound (1000)
            raise ProblemFileError(f"YAML nested more than {limits.MAX_YAML_DEPTH} levels deep",
                                   source=source, line=line) from None
        what = " ".join(str(p) for p in (exc.context, exc.problem) if p)
        raise ProblemFileError(
            f"not valid YAML: {what}", source=source, line=line
        ) from None
    except UnicodeEncodeError as exc:  # a lone surrogate: no UTF-8 for libyaml
        line = text[: exc.start].count("\n") + 1
        raise ProblemFileError(f"not valid YAML: the character {text[exc.start]!r} is not "
                               "allowed in YAML text", source=source, line=line) from None
    except yaml.reader.ReaderError as exc:  # libyaml's position counts UTF-8 bytes
        line = ((text.encode("utf-8")[: exc.position].count(b"\n") if _Parser is not None
                 else text[: exc.position].count("\n")) + 1)
        character = chr(exc.character) if isinstance(exc.character, int) else exc.character
        raise ProblemFileError(f"not valid YAML: the character {character!r} is not allowed "
                               "in YAML text", source=source, line=line) from None
    except yaml.YAMLError as exc:
        raise ProblemFileError(f"not valid YAML: {exc}", source=source) from None
    except (ValueError, TypeError, OverflowError) as exc:  # a constructor: a huge int, a date
        raise ProblemFileError(f"not valid YAML: {exc}", source=source) from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(data, dict):
        raise ProblemFileError(expected, source=source, line=1)
    lines: dict[str, int] = {}
    _node_lines(node, lines, source)
    return data, lines


class Fields:
    """Typed access to the raw YAML data, raising located errors.

    ``allow``: the files and folders outside the problem file's own folder that a field
    naming a file (``robot.urdf``) may reach, as the user allowed them on the command line
    (``--allow-outside PATH``, :meth:`file`); by default none.
    """

    def __init__(self, data: dict, lines: dict[str, int], source: str,
                 allow: tuple[str, ...] = ()) -> None:
        self.data = data
        self.lines = lines
        self.source = source
        self.allow = tuple(allow)

    def file(self, value: Any, path: str, limit: int) -> tuple[Path, str]:
        """The file a field names, relative to the problem file's folder (the working folder
        for a text without a file), and its UTF-8 text: it must lie in that folder, its
        links followed, or in one the user allowed (:attr:`allow`), be a regular file
        (never a pipe, a device, ``/dev/stdin``) and hold at most ``limit`` bytes."""
        where, data = self.file_bytes(value, path, limit)
        try:
            return where, data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise self.error(path, f"`{shorten(value)}` is not UTF-8 text (byte {exc.start})"
                             ) from None

    def file_bytes(self, value: Any, path: str, limit: int) -> tuple[Path, bytes]:
        """The file a field names and its bytes, by :meth:`file`'s rules (a mesh's)."""
        if not isinstance(value, str) or not value:
            raise self.error(path, "expected a file name")
        if "://" in value:
            raise self.error(path, f"`{shorten(value)}`: a URI is not read; give the file's "
                             "path")
        base = Path(self.source).parent if self.source != "<string>" else Path(".")
        where = base / value
        if not inside(where, [base, *self.allow]):
            raise self.error(path, f"`{shorten(value)}` is outside the problem file's folder; "
                             "a problem file reads only files beside it (to allow this one, "
                             "give --allow-outside PATH)")
        try:
            return where, read_regular(where, limit)
        except OSError as exc:
            raise self.error(path, f"cannot read `{shorten(value)}`: "
                             f"{exc.strerror or exc}") from None

    def error(self, field_path: str, message: str) -> ProblemValueError:
        line = self.lines.get(field_path)
        parent = field_path
        while line is None and ("." in parent or "[" in parent):
            parent = parent[: max(parent.rfind("."), parent.rfind("["))]
            line = self.lines.get(parent)
        return ProblemValueError(message, source=self.source, field=field_path, line=line)

    def mapping(self, value: Any, path: str, allowed: tuple[str, ...] | None) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.error(path, f"expected a mapping, got {type(value).__name__} "
                             f"`{shorten(value)}`")
        for key in value:
            if not isinstance(key, str):
                raise self.error(f"{path}.{key}" if path else str(key),
                                 f"a key must be a name, got {type(key).__name__} "
                                 f"`{shorten(key)}`")
            if allowed is not None and key not in allowed:
                raise self.error(
                    f"{path}.{key}" if path else key,
                    f"unknown key `{shorten(key)}`; expected one of: {', '.join(allowed)}",
                )
        return value

    def number(self, value: Any, path: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected a number, got `{shorten(value)}`")
        why = limits.out_of_range(path, value)
        if why is None and positive and not value > 0:
            why = f"expected a positive number, got `{value}`"
        if why:
            raise self.error(path, why)
        return float(value)

    def integer(self, value: Any, path: str, *, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(path, f"expected a whole number >= {minimum}, got "
                             f"`{shorten(value)}`")
        why = limits.out_of_range(path, value)
        if why:
            raise self.error(path, why)
        return int(value)

    def choice(self, value: Any, path: str, choices: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in choices:
            raise self.error(path, f"expected one of {', '.join(choices)}, got "
                             f"`{shorten(value)}`")
        return value


def read_problem_text(path: str | Path) -> str:
    """The text of the problem file at ``path`` (a regular file of at most
    :data:`limits.MAX_FILE_BYTES`, UTF-8); raises :class:`ProblemFileError`."""
    where = display_path(path)
    try:
        data = read_regular(path, limits.MAX_FILE_BYTES)
    except FileNotFoundError:
        raise ProblemFileError("no such file", source=where) from None
    except IsADirectoryError:
        raise ProblemFileError("is a folder; give a YAML problem file", source=where) from None
    except NotRegularFile:
        raise ProblemFileError("not a regular file; give a YAML problem file",
                               source=where) from None
    except FileTooLarge:
        raise ProblemFileError(f"larger than {limits.MAX_FILE_BYTES // 1024} KiB; a problem file "
                               "is a few KiB of YAML", source=where) from None
    except OSError as exc:  # unreadable, a symbolic link loop, a name too long, ...
        raise ProblemFileError(f"cannot read: {exc.strerror or exc}", source=where) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ProblemFileError(f"not UTF-8 text (byte {exc.start})", source=where,
                               line=line) from None
