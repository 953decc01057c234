"""Problem files for a planar L-link arm whose end effector stays on a vertical line.

    python scripts/arm_chain.py 2 4 8 [--out DIR] [--k 300] [--points 250] [--length 1]
                                      [--fields] [--urdf]

With ``--urdf`` the same arm and motion as a URDF and a robot problem (Pinocchio, issue 11):
``arm_chain_L.urdf`` and ``arm_chain_urdf_L.yaml``, the joints' relative angles as the state
and the tip held on the plane x = x0.

The L-link generalisation of ``problems/two_link_vertical.yaml``.  States: the end
effector (x, y) and the absolute joint angles th1..thL; links of lengths l1..lL
(1 each unless given, as in the two-link file; ``--length 1/L`` for reach 1).
Three holonomic constraints,

    sum_i l_i cos(th_i) - x,   sum_i l_i sin(th_i) - y,   x - x0,

leave L - 1 admissible fields, which motionsketch derives as the null space of
F_c^T (no ``vector_fields``).  sympy's basis of that null space pivots on th1:
cleared of its denominator it is, for j = 2..L,

    f_j = (0, l1 lj sin(th1 - thj), -lj sin(thj) e_th1 + l1 sin(th1) e_thj),

(the field of the two-link file for L = 2), singular only where sin(th1) = 0.
The start and goal keep th1 near pi/2, so the derived basis is regular along the
sketch; ``--fields`` writes these fields explicitly instead (the same F_f for unit
links; for other lengths sympy's differs by the factor 1/(l1 lj), see below).

Start and goal are "zig-zag" configurations: the odd links at one angle, the even
links at another, th_i = phi + (-1)^(i+1) alpha, with the end effector on x = x0
at two heights -- the two-link vertical problem scaled to the arm's reach R:
x0 = R sqrt(2)/4 and y = R (1/2 -+ sqrt(2)/4).  For even L with equal links these
are that problem's angles (odd links at pi/2, even ones at -+pi/4).  The angles
come from the two-link inverse kinematics (odd links as one link of length A,
even ones as one of length B), polished with scipy and printed with 17
significant digits, so that both ends satisfy the constraints to rounding error.

The sketch is the straight line in every coordinate from start to goal (x stays
x0); it is not admissible, which the flow repairs.

Why unit links by default: the seed metric G = k F_c F_c^T + F_f F_f^T depends on the
scale of the fields.  With links of length l the constraint gradients carry l in their
angle entries, while the derived fields come out as f_j / (l1 lj) -- clearing the
denominators also clears the rational lengths: (0, sin(th1 - thj), -sin(thj)/l,
sin(th1)/l) -- so the penalty acts like k l^4.  At k = 300 the final-state error of
the pure flow is 2.5e-3 for L = 2 with unit links (exactly two_link_vertical) but 4e-2
with l = 1/2; with l = 1/L it reaches ~1 by L = 6, and at L = 7 the plan is useless.
With unit links it stays about 1e-3 for every L.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

import numpy as np
from scipy.optimize import root

#: Largest |q| accepted at the generated start and goal (the package accepts 1e-9).
TOLERANCE = 1e-12


def _lengths(L: int, length: float | Sequence[float]) -> list[float]:
    if L < 2:
        raise ValueError(f"an arm needs at least 2 links, got L = {L}")
    lengths = [length] * L if np.ndim(length) == 0 else list(length)
    if len(lengths) != L or not min(lengths) > 0:
        raise ValueError(f"expected {L} positive link lengths, got {lengths}")
    return [float(v) for v in lengths]


def _length_text(value: float) -> str:
    """A length as the YAML gives it: exact p/q where it is one (1/8), else 17 digits."""
    exact = Fraction(value).limit_denominator(1000)
    if float(exact) == value:
        return str(exact)
    return _num(value)


def zigzag_angles(lengths: Sequence[float], x: float, y: float) -> np.ndarray:
    """Absolute angles th_i = phi + (-1)^(i+1) alpha putting the end effector at (x, y).

    The odd links act as one link of length A = sum of odd l_i at angle a = phi + alpha,
    the even ones as one of length B at b = phi - alpha; the two-link inverse
    kinematics (elbow with a > b) gives the first guess, scipy's ``root`` polishes it.

    Raises
    ------
    ValueError
        If (x, y) is out of reach of the zig-zag (|A - B| <= r <= A + B fails) or
        the polished angles miss (x, y) by more than :data:`TOLERANCE`.
    """
    lengths = np.asarray(lengths, dtype=float)
    sign = np.where(np.arange(len(lengths)) % 2 == 0, 1.0, -1.0)
    A, B = lengths[sign > 0].sum(), lengths[sign < 0].sum()
    r = math.hypot(x, y)
    cos_ab = (r * r - A * A - B * B) / (2 * A * B)
    if not -1 < cos_ab < 1:
        raise ValueError(f"({x:g}, {y:g}) is out of the zig-zag's reach [{abs(A - B):g}, "
                         f"{A + B:g}]")
    ab = math.acos(cos_ab)  # a - b = 2 alpha > 0
    a = math.atan2(y, x) + math.atan2(B * math.sin(ab), A + B * math.cos(ab))
    guess = np.array([a - ab / 2, ab / 2])

    def residual(z: np.ndarray) -> np.ndarray:
        th = z[0] + sign * z[1]
        return np.array([lengths @ np.cos(th) - x, lengths @ np.sin(th) - y])

    found = root(residual, guess, method="hybr", tol=1e-15)
    phi, alpha = found.x if found.success else guess
    angles = phi + sign * alpha
    miss = np.abs(residual(np.array([phi, alpha]))).max()
    if not miss <= TOLERANCE:
        raise ValueError(f"the zig-zag misses ({x:g}, {y:g}) by {miss:.2g}")
    return angles


def _num(value: float) -> str:
    """17 significant digits: the float round-trips exactly through the YAML."""
    return f"{value:.17g}"


def arm_chain_yaml(
    L: int, *, k: float = 300, points: int = 250, length: float | Sequence[float] = 1.0,
    s_max: float = 4, fields: bool = False, form: str = "seed",
) -> str:
    """The YAML text of the L-link vertical-line problem (see the module docstring).

    Parameters
    ----------
    L : int
        Number of links (n = L + 2 states), at least 2.
    k, points, s_max : float, int, float
        ``metric.k``, ``solver.points``, ``solver.s_max``.
    length : float or sequence of float
        The link lengths l1..lL: one for all links (default 1, as in the two-link
        file; reach L) or one each.  ``1 / L`` gives the arm of reach 1, but see the
        module docstring: the seed metric then penalises the constraints less and
        less as L grows.
    fields : bool
        Give the L - 1 admissible fields as ``vector_fields`` (the cleared
        null-space basis f_j of the module docstring) instead of letting
        motionsketch derive them.
    form : str
        ``metric.form``: ``seed`` (the derived basis; the scale benchmark's) or
        ``projector`` (no basis, README "The basis-free metric").

    Raises
    ------
    ValueError
        If L < 2, the lengths do not fit, or the zig-zag cannot reach the line.
    """
    ls = _lengths(L, length)
    reach = sum(ls)
    x0 = reach * math.sqrt(2) / 4
    ends = [zigzag_angles(ls, x0, reach * (0.5 + side * math.sqrt(2) / 4)) for side in (-1, 1)]
    # x and y from the forward kinematics of the printed angles, so that q1 and q2 vanish to
    # rounding error whatever the length expressions round to
    points_yaml = []
    for th in ends:
        th = [float(_num(v)) for v in th]
        y = sum(li * math.sin(v) for li, v in zip(ls, th, strict=True))
        coords = ["x: x0", f"y: {_num(y)}"] + [f"th{i + 1}: {_num(v)}" for i, v in
                                                  enumerate(th)]
        points_yaml.append("".join(f"\n  {c}" for c in coords))
    th = [f"th{i}" for i in range(1, L + 1)]
    length_names = [f"l{i}" for i in range(1, L + 1)]
    length_values = [_length_text(v) for v in ls]
    params = ", ".join(f"{a}: {b}" for a, b in zip(length_names, length_values, strict=True))
    q1 = " + ".join(f"{li}*cos({t})" for li, t in zip(length_names, th, strict=True))
    q2 = " + ".join(f"{li}*sin({t})" for li, t in zip(length_names, th, strict=True))
    lines = [
        f"# Planar {L}-link arm (links l1..l{L}) whose end effector stays on the vertical line",
        "# x = x0: the L-link generalisation of two_link_vertical.yaml, written by",
        f"# scripts/arm_chain.py.  {L + 2} states, 3 holonomic constraints, {L - 1} admissible",
        f"# field{'s' if L > 2 else ''}; start and goal are zig-zag configurations (odd links",
        "# at one angle, even ones at another), the end effector at two heights on the line.",
        f"name: arm_chain_{L}",
        "description: >",
        f"  Planar {L}-link arm with its end effector on the vertical line x = x0 (generated by",
        "  scripts/arm_chain.py).",
        f"state: [x, y, {', '.join(th)}]",
        f"parameters: {{{params}, x0: {_num(x0)}}}",
        "constraints:",
        "  holonomic:",
        f"    - {q1} - x",
        f"    - {q2} - y",
        "    - x - x0",
    ]
    if fields:
        lines.append("vector_fields:")
        for j in range(2, L + 1):
            entries = ["0", f"l1*l{j}*sin(th1 - th{j})", f"-l{j}*sin(th{j})"]
            entries += ["l1*sin(th1)" if i == j else "0" for i in range(2, L + 1)]
            lines.append(f"  w{j}: [{', '.join(entries)}]")
    lines += [
        "metric:",
        f"  k: {k:g}",
        f"  form: {form}",
        f"start:{points_yaml[0]}",
        f"goal:{points_yaml[1]}",
        "sketch:",
        "  x: x0",
        "solver:",
        f"  points: {points}",
        f"  s_max: {s_max:g}",
        "  snapshots: 41",
    ]
    return "\n".join(lines) + "\n"


def arm_chain_urdf(L: int, length: float = 1.0) -> str:
    """The URDF of the planar L-link arm: revolute joints j1..jL about z, each link of
    ``length`` along its x axis, a fixed frame ``tip`` at the end of the last link."""
    parts = ['<?xml version="1.0"?>', f'<robot name="arm_chain_{L}">', '  <link name="base"/>']
    parent = "base"
    for i in range(1, L + 1):
        origin = "0 0 0" if i == 1 else f"{_num(length)} 0 0"
        parts += [f'  <link name="link{i}"/>',
                  f'  <joint name="j{i}" type="revolute">',
                  f'    <parent link="{parent}"/><child link="link{i}"/>',
                  f'    <origin xyz="{origin}" rpy="0 0 0"/><axis xyz="0 0 1"/>',
                  '    <limit lower="-6.3" upper="6.3" effort="1" velocity="1"/>',
                  '  </joint>']
        parent = f"link{i}"
    parts += ['  <link name="tip"/>', '  <joint name="tip_joint" type="fixed">',
              f'    <parent link="{parent}"/><child link="tip"/>',
              f'    <origin xyz="{_num(length)} 0 0" rpy="0 0 0"/>', '  </joint>', '</robot>']
    return "\n".join(parts) + "\n"


def arm_chain_robot_yaml(L: int, urdf_name: str, *, k: float = 300, points: int = 250,
                         length: float = 1.0) -> str:
    """The robot problem of the same arm and motion (issue 11): the URDF beside it, the
    joints' relative angles as the state, one task (the tip on the plane x = x0, the
    vertical line of the symbolic file: the arm is planar), steady on Chebyshev nodes."""
    ls = _lengths(L, length)
    reach = sum(ls)
    x0 = reach * math.sqrt(2) / 4
    ends = []
    for side in (-1, 1):
        th = zigzag_angles(ls, x0, reach * (0.5 + side * math.sqrt(2) / 4))
        relative = np.diff(np.concatenate([[0.0], th]))
        ends.append(", ".join(_num(v) for v in relative))
    return "\n".join([
        f"# Planar {L}-link arm from its URDF ({urdf_name}, written beside this file by",
        "# scripts/arm_chain.py --urdf): the end effector `tip` stays on the vertical line",
        "# x = x0 (a plane x = x0: the arm moves in z = 0) while it moves up, as in",
        f"# arm_chain_{L}.yaml.  Joint values are the relative angles.",
        f"name: arm_chain_urdf_{L}",
        "robot:",
        f"  urdf: {urdf_name}",
        "tasks:",
        "  - {frame: tip, plane: {normal: [1, 0, 0]}}",
        f"start: [{ends[0]}]",
        f"goal: [{ends[1]}]",
        "metric:",
        f"  k: {k:g}",
        "solver:",
        f"  points: {points}",
        "  method: steady",
    ]) + "\n"


def main(argv: Sequence[str] | None = None) -> None:
    """Write ``DIR/arm_chain_L.yaml`` for every L given on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("L", type=int, nargs="+", help="numbers of links")
    parser.add_argument("--out", type=Path, default=Path("."), help="directory (default .)")
    parser.add_argument("--k", type=float, default=300)
    parser.add_argument("--points", type=int, default=250)
    parser.add_argument("--length", default="1",
                        help="length of every link: a number, or 1/L for reach 1 (default 1)")
    parser.add_argument("--fields", action="store_true",
                        help="give the admissible fields as vector_fields")
    parser.add_argument("--form", choices=["seed", "projector"], default="seed",
                        help="metric.form (default seed)")
    parser.add_argument("--urdf", action="store_true",
                        help="write the arm as a URDF and a robot problem file (Pinocchio)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for L in args.L:
        path = args.out / f"arm_chain_{L}.yaml"
        length = 1.0 / L if args.length.replace(" ", "") == "1/L" else float(args.length)
        if args.urdf:
            urdf = args.out / f"arm_chain_{L}.urdf"
            urdf.write_text(arm_chain_urdf(L, length))
            path = args.out / f"arm_chain_urdf_{L}.yaml"
            path.write_text(arm_chain_robot_yaml(L, urdf.name, k=args.k, points=args.points,
                                                 length=length))
            print(path)
            continue
        path.write_text(arm_chain_yaml(L, k=args.k, points=args.points, length=length,
                                       fields=args.fields, form=args.form))
        print(path)


if __name__ == "__main__":
    main()
