"""Benchmark: the collision checker's microseconds per configuration, C against numpy.

    python scripts/bench_checker.py [--configurations 2000] [--runs 20]

The Panda of example-robot-data with its shipped 59 spheres (VAMP's), self-collision on (378
sphere pairs) and a scene of 20 shapes about it (:func:`scene`: a table, a shelf of boards
and turned sides, bottles, balls and capsules), each kept from the whole body (one frame
obstacle per sphere radius).  Configurations uniform within the joint limits (seed 0).
Columns: ``clearance`` (the exact least distance), ``valid`` (each stopped at its first
distance at most 0), ``motion`` (free segments of 0.5 rad from the valid configurations,
cut at 0.05 rad: 11 samples each, every one checked, one call per segment), each the median
over ``--runs`` of the whole batch, per configuration; numpy's over one run (it takes
seconds; its motions over 20 segments).
"""

from __future__ import annotations

import argparse
import textwrap
import time

import numpy as np

from motionsketch_cli import problem_from_text
from motionsketch_cli.backends.pinocchio.checker import Checker, motion_samples
from motionsketch_cli.backends.pinocchio.collision import body_obstacles
from motionsketch_cli.spec.obstacles import Box, Capsule, Cylinder, Sphere

XYZ = {"coords": (0, 1, 2), "coord_names": ("x", "y", "z")}
PANDA = textwrap.dedent("""\
    robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0},
            self_collision: true}
    start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
    goal: [0.3, -0.785, 0, -2.356, 0, 1.571, 0.785]
    solver: {points: 40, method: steady}
    """)


def quaternion(axis: list[float], angle: float) -> np.ndarray:
    e = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array([*(np.sin(angle / 2) * e), np.cos(angle / 2)])


def scene() -> list:
    """20 shapes about the Panda (clear of it at its home configuration)."""
    shapes: list = [Box(lower=np.array([0.3, -0.8, -0.1]), upper=np.array([1.1, 0.8, 0.0]),
                        **XYZ)]  # the table
    for z in (0.25, 0.55, 0.85):  # a shelf's boards and sides, turned 20 degrees about z
        shapes.append(Box(lower=np.array([0.65, -0.35, z - 0.01]),
                          upper=np.array([0.95, 0.35, z + 0.01]),
                          orientation=quaternion([0, 0, 1], 0.35), **XYZ))
    for y in (-0.35, 0.35):
        shapes.append(Box(lower=np.array([0.65, y - 0.01, 0.0]),
                          upper=np.array([0.95, y + 0.01, 0.9]),
                          orientation=quaternion([0, 0, 1], 0.35), **XYZ))
    for x, y in ((0.5, -0.5), (0.55, 0.5), (-0.4, 0.45), (-0.45, -0.4), (0.2, 0.6)):
        shapes.append(Cylinder(center=np.array([x, y, 0.12]), radius=0.04, length=0.24,
                               orientation=quaternion([1, 1, 0], 0.2), **XYZ))
    for c in ((0.45, 0.2, 0.05), (0.0, 0.7, 0.9), (-0.6, 0.0, 0.6), (0.0, -0.7, 0.3)):
        shapes.append(Sphere(center=np.array(c), radius=0.06, **XYZ))
    for a, b in (((-0.5, -0.6, 0.1), (-0.5, -0.6, 0.9)), ((0.6, 0.7, 0.1), (0.7, 0.6, 0.8)),
                 ((-0.7, 0.5, 0.2), (-0.3, 0.8, 0.2)), ((0.3, -0.7, 0.8), (0.6, -0.5, 1.0)),
                 ((-0.3, 0.0, 1.3), (0.3, 0.0, 1.3))):
        shapes.append(Capsule(a=np.array(a), b=np.array(b), radius=0.03, **XYZ))
    return shapes


def checkers() -> tuple[Checker, Checker, np.ndarray, int]:
    """(the C checker, the numpy one, the home configuration, the world shapes' count)."""
    problem = problem_from_text(PANDA, "bench.yaml")
    spec = problem.system
    kin = spec.kinematics
    shapes = scene()
    obstacles = tuple(o for shape in shapes
                      for o in body_obstacles(shape, spec.body, kin.positions))
    home = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    return (Checker(kin, obstacles, spec.self_pairs), Checker(kin, obstacles, spec.self_pairs,
                                                              native=False), home, len(shapes))


def per_configuration(call, count: int, runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times)) / count * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--configurations", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    fast, slow, home, shapes = checkers()
    kin = fast.kinematics
    rng = np.random.default_rng(0)
    X = kin.lower + (kin.upper - kin.lower) * rng.random((args.configurations, len(kin.lower)))
    assert fast.valid(home[None])[0], "the home configuration collides with the scene"
    # free edges: from the valid configurations 0.5 rad (2-norm) in a random direction
    step = 0.05
    starts = X[fast.valid(X)]
    turn = rng.normal(size=starts.shape)
    ends = starts + 0.5 * turn / np.linalg.norm(turn, axis=1, keepdims=True)
    edges = [(a, b) for a, b in zip(starts, ends, strict=True) if fast.motion(a, b, step)]
    samples = sum(motion_samples(a, b, step) + 1 for a, b in edges)
    rows = []
    for name, checker, runs, few in (("C", fast, args.runs, len(edges)),
                                     ("numpy", slow, 1, min(len(edges), 20))):
        some = edges[:few]
        counted = sum(motion_samples(a, b, step) + 1 for a, b in some)
        rows.append((name, per_configuration(lambda c=checker: c.clearance(X), len(X), runs),
                     per_configuration(lambda c=checker: c.valid(X), len(X), runs),
                     per_configuration(lambda c=checker, e=some: [c.motion(a, b, step)
                                                                  for a, b in e],
                                       counted, max(1, runs // 4))))
    agree = np.abs(fast.clearance(X) - slow.clearance(X)).max()
    print(f"Panda: 59 spheres, {len(fast.pairs)} self pairs, {shapes} world shapes kept from "
          f"the body ({len(fast.obstacles)} frame obstacles); {len(X)} configurations "
          f"uniform in the joint limits ({fast.valid(X).mean():.0%} valid); C and numpy "
          f"agree to {agree:.1e}")
    print(f"motion: {len(edges)} free edges of 0.5 rad at step {step} ({samples} samples, "
          "all checked); us per sample, the call's overhead included")
    print("| us per configuration | clearance | valid | motion |")
    print("|---|---:|---:|---:|")
    for name, clearance, valid, motion in rows:
        print(f"| {name} | {clearance:.2f} | {valid:.2f} | {motion:.2f} |")
    print(f"| numpy / C | {rows[1][1] / rows[0][1]:.0f} | {rows[1][2] / rows[0][2]:.0f} | "
          f"{rows[1][3] / rows[0][3]:.0f} |")


if __name__ == "__main__":
    main()
