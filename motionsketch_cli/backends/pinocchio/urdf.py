"""A URDF's text checked before Pinocchio (and urdfdom under it) sees it (issue 30).

urdfdom trusts its input: a 30,000-link chain overflows its recursion's stack (a segfault),
a 2,000-joint arm is built whole before the state's limit is asked, inverted joint limits
(``lower="1" upper="-1"``) read as a continuous joint, and what it refuses it explains on
the C++ library's stderr before the one line of motionsketch.  :func:`check` reads the text
with expat, the standard library's non-validating parser, without a DTD: a ``<!DOCTYPE>``
or an entity (XXE, billion laughs) is refused, so nothing is fetched or expanded.  It
counts the links and joints, checks that the joints name links that exist, once each, that
every number it knows of is finite, the masses not negative and the limits in order, and
returns what the problem's other checks need (the movable joints, the links' masses) --
every error names the element and the URDF's line.

:func:`zero_inertia` says which movable joint moves nothing (a subtree with no mass and no
inertia): its row of M is zero, and ``dynamics: true`` is refused there, naming the link.
"""

from __future__ import annotations

import functools
import math
import xml.parsers.expat
from dataclasses import dataclass, field

#: Most links and joints of a URDF: urdfdom builds the tree by recursion, and a chain of a
#: few thousand links overflows its stack (5,000 segfaults; the Panda has 12 links).
MAX_LINKS = 500
MAX_JOINTS = 500
#: Largest URDF text read (bytes); a robot's URDF is tens of kilobytes.
MAX_BYTES = 1024 * 1024
#: Deepest element nesting (a URDF nests four or five levels).
MAX_DEPTH = 32
#: The joint types of the URDF format, and those that move.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
MOVABLE = ("revolute", "continuous", "prismatic", "floating", "planar")
#: The numeric attributes known, by element: (attribute, how many numbers).
NUMBERS: dict[str, tuple[tuple[str, int], ...]] = {
    "origin": (("xyz", 3), ("rpy", 3)),
    "axis": (("xyz", 3),),
    "mass": (("value", 1),),
    "inertia": tuple((a, 1) for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")),
    "limit": (("lower", 1), ("upper", 1), ("effort", 1), ("velocity", 1)),
    "dynamics": (("damping", 1), ("friction", 1)),
}


#: A link's inertia tensor may have an eigenvalue down to minus this share of its largest entry
#: (rounding in a URDF's printed numbers); below, it is no body's.
INERTIA_RTOL = 1e-9


def _smallest_eigenvalue(entries: dict[str, float]) -> float:
    """The smallest eigenvalue of the symmetric inertia tensor of an <inertia>'s entries
    (the missing ones 0)."""
    import numpy as np

    get = entries.get
    tensor = np.array([[get("ixx", 0.0), get("ixy", 0.0), get("ixz", 0.0)],
                       [get("ixy", 0.0), get("iyy", 0.0), get("iyz", 0.0)],
                       [get("ixz", 0.0), get("iyz", 0.0), get("izz", 0.0)]])
    with np.errstate(all="ignore"):
        values = np.linalg.eigvalsh(tensor) if np.isfinite(tensor).all() else [np.nan]
    return float(values[0])


class InvalidUrdf(ValueError):
    """A URDF refused before it is built; its text is one line naming the element and line."""


@dataclass
class Link:
    name: str
    line: int
    mass: float = 0.0
    inertia: float = 0.0  # the largest |entry| of its inertia tensor


@dataclass
class Joint:
    name: str
    kind: str
    line: int
    parent: str | None = None
    child: str | None = None
    limits: dict[str, float] = field(default_factory=dict)
    mimic: str | None = None  # the joint a <mimic> makes it follow


@dataclass
class Summary:
    """What :func:`check` found: the links and joints by name, in the file's order."""

    name: str
    links: dict[str, Link]
    joints: dict[str, Joint]

    @property
    def movable(self) -> tuple[str, ...]:
        return tuple(name for name, j in self.joints.items() if j.kind in MOVABLE)


class _Reader:
    """expat's callbacks: the stack of open elements, the links and joints as they close."""

    def __init__(self, parser: xml.parsers.expat.XMLParserType) -> None:
        self.parser = parser
        self.stack: list[str] = []
        self.robot = ""
        self.links: dict[str, Link] = {}
        self.joints: dict[str, Joint] = {}
        self.link: Link | None = None
        self.joint: Joint | None = None

    def fail(self, message: str) -> InvalidUrdf:
        return InvalidUrdf(f"line {self.parser.CurrentLineNumber}: {message}")

    def doctype(self, *_: object) -> None:
        raise self.fail("a <!DOCTYPE> is not read (no DTD, no entities): remove it")

    def entity(self, *_: object) -> None:
        raise self.fail("entities are not read: write the text out")

    def start(self, tag: str, attrs: dict[str, str]) -> None:
        self.stack.append(tag)
        depth = len(self.stack)
        if depth > MAX_DEPTH:
            raise self.fail(f"elements nested more than {MAX_DEPTH} deep")
        if depth == 1:
            if tag != "robot":
                raise self.fail(f"the root element is <{tag}>, expected <robot>")
            self.robot = attrs.get("name", "")
            return
        parent = self.stack[-2]
        if depth == 2 and tag in ("link", "joint"):
            self._element(tag, attrs)
        elif self.link is not None or self.joint is not None:
            self._inside(tag, parent, attrs)

    def _element(self, tag: str, attrs: dict[str, str]) -> None:
        name = attrs.get("name")
        if not name:
            raise self.fail(f"a <{tag}> without a name")
        known = self.links if tag == "link" else self.joints
        if name in known:
            raise self.fail(f"{tag} `{name}` is defined twice (line {known[name].line})")
        line = self.parser.CurrentLineNumber
        if tag == "link":
            if len(self.links) >= MAX_LINKS:
                raise self.fail(f"more than {MAX_LINKS} links; at most {MAX_LINKS} are read")
            self.link = self.links[name] = Link(name, line)
            return
        if len(self.joints) >= MAX_JOINTS:
            raise self.fail(f"more than {MAX_JOINTS} joints; at most {MAX_JOINTS} are read")
        kind = attrs.get("type")
        if kind not in JOINT_TYPES:
            raise self.fail(f"joint `{name}` has type `{kind}`; expected one of "
                            f"{', '.join(JOINT_TYPES)}")
        self.joint = self.joints[name] = Joint(name, kind, line)

    def _inside(self, tag: str, parent: str, attrs: dict[str, str]) -> None:
        owner = self.link if self.link is not None else self.joint
        what = f"{'link' if self.link is not None else 'joint'} `{owner.name}`"
        values = {}
        for attr, count in NUMBERS.get(tag, ()):
            if attr in attrs:
                values[attr] = self._numbers(attrs[attr], count, f"{what}: <{tag} {attr}>")
        if self.link is not None and parent == "inertial":
            if tag == "mass":
                mass = values.get("value", [math.nan])[0]
                if not mass >= 0:
                    raise self.fail(f"{what}: the mass is {mass:g}; expected a number >= 0")
                self.link.mass = mass
            elif tag == "inertia":
                self.link.inertia = max((abs(v[0]) for v in values.values()), default=0.0)
                smallest = _smallest_eigenvalue({key: v[0] for key, v in values.items()})
                if smallest < -INERTIA_RTOL * self.link.inertia:
                    raise self.fail(f"{what}: its inertia tensor is not positive semidefinite "
                                    f"(an eigenvalue {smallest:.3g}): no body has it")
        elif self.joint is not None and len(self.stack) == 3:
            if tag in ("parent", "child"):
                link = attrs.get("link")
                if not link:
                    raise self.fail(f"{what}: <{tag}> names no link")
                setattr(self.joint, tag, link)
            elif tag == "limit":
                self.joint.limits = {key: v[0] for key, v in values.items()}
            elif tag == "mimic":
                self.joint.mimic = attrs.get("joint") or "?"

    def _numbers(self, text: str, count: int, what: str) -> list[float]:
        words = text.split()
        try:
            numbers = [float(w) for w in words]
        except ValueError:
            numbers = []
        if len(numbers) != count or not all(math.isfinite(v) for v in numbers):
            raise self.fail(f"{what} is `{text[:40]}`; expected {count} finite number"
                            + ("s" if count > 1 else ""))
        return numbers

    def end(self, tag: str) -> None:
        self.stack.pop()
        if len(self.stack) == 1:
            self.link = self.joint = None


@functools.lru_cache(maxsize=16)
def check(text: str) -> Summary:
    """The links and joints of the URDF ``text``, checked (see the module docstring); a text
    checked before in this process is not parsed again (a sweep's or a benchmark's requests
    on one robot: 2-3 ms each), and its callers only read the summary.

    Raises
    ------
    InvalidUrdf
        Not well-formed XML, a DTD or an entity, too many links or joints, a joint whose
        links are missing or whose limits are inverted, a number that is not finite.
    """
    if len(text) > MAX_BYTES:
        raise InvalidUrdf(f"is over {MAX_BYTES // 1024} KiB; a robot's URDF is tens of KiB")
    parser = xml.parsers.expat.ParserCreate()
    reader = _Reader(parser)
    parser.StartDoctypeDeclHandler = reader.doctype
    parser.EntityDeclHandler = reader.entity
    parser.ExternalEntityRefHandler = reader.entity
    parser.StartElementHandler = reader.start
    parser.EndElementHandler = reader.end
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as exc:
        raise InvalidUrdf(f"is not well-formed XML ({xml.parsers.expat.errors.messages[exc.code]}"
                          f" at line {exc.lineno})") from None
    except RecursionError:  # expat's own nesting, beyond MAX_DEPTH's check
        raise InvalidUrdf(f"elements nested more than {MAX_DEPTH} deep") from None
    if not reader.links:
        raise InvalidUrdf("has no <link>: expected <robot> with links and joints")
    children: dict[str, str] = {}
    for joint in reader.joints.values():
        where = f"line {joint.line}: joint `{joint.name}`"
        for end in ("parent", "child"):
            link = getattr(joint, end)
            if link is None:
                raise InvalidUrdf(f"{where} has no <{end} link=...>")
            if link not in reader.links:
                raise InvalidUrdf(f"{where}: its {end} `{link}` is not a link of the file")
        if joint.child in children:
            raise InvalidUrdf(f"{where}: link `{joint.child}` is already the child of joint "
                              f"`{children[joint.child]}`")
        if joint.parent == joint.child:
            raise InvalidUrdf(f"{where}: the link `{joint.child}` is its own parent")
        children[joint.child] = joint.name
        if joint.kind in ("revolute", "prismatic"):
            low, high = joint.limits.get("lower", 0.0), joint.limits.get("upper", 0.0)
            if low > high:
                raise InvalidUrdf(f"{where}: its limits are inverted (lower {low:g} > upper "
                                  f"{high:g}); give lower <= upper, or type continuous")
    roots = [name for name in reader.links if name not in children]
    if len(roots) != 1:
        raise InvalidUrdf(f"has {len(roots)} root links ({', '.join(roots[:4]) or 'a cycle'})"
                          "; a robot is a tree with one root")
    _tree(reader.links, reader.joints, roots[0])
    return Summary(reader.robot, reader.links, reader.joints)


def _tree(links: dict[str, Link], joints: dict[str, Joint], root: str) -> None:
    """Every link reached from the root (no cycle among the others)."""
    below: dict[str, list[str]] = {}
    for joint in joints.values():
        below.setdefault(joint.parent, []).append(joint.child)
    seen, stack = {root}, [root]
    while stack:
        for child in below.get(stack.pop(), ()):
            if child not in seen:
                seen.add(child)
                stack.append(child)
    lost = [name for name in links if name not in seen]
    if lost:
        raise InvalidUrdf(f"line {links[lost[0]].line}: link `{lost[0]}` is not reached from "
                          f"the root `{root}` (a cycle of joints)")


def zero_inertia(summary: Summary, movable: tuple[str, ...]) -> Joint | None:
    """The first of the ``movable`` joints whose child's subtree has no mass and no inertia
    (the joint then moves nothing: M has a zero row), or None."""
    below: dict[str, list[Joint]] = {}
    for joint in summary.joints.values():
        below.setdefault(joint.parent, []).append(joint)
    for name in movable:
        joint = summary.joints[name]
        stack, total = [joint.child], 0.0
        while stack and total == 0:  # a prismatic joint moves mass, a revolute one inertia
            link = summary.links[stack.pop()]
            total += link.mass + (link.inertia if joint.kind != "prismatic" else 0.0)
            stack.extend(j.child for j in below.get(link.name, ()))
        if total == 0:
            return joint
    return None
