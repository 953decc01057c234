"""The ``timing:`` section (issue 32, deliverable 1): the limits a plan is timed under.

::

    timing:
      velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]   # per state (default: a
                                                                # robot's URDF limits)
      acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]              # per state, required
      jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]         # optional, per state
      samples: 4                                                 # per grid interval

Each limit is a list with one positive number per state, a mapping from state names to
them, or one number for every state.  A robot's velocity limits default to its URDF's
(``<limit velocity=...>``); a URDF has no acceleration limits, so those are the file's, and
so are the optional jerk limits.
A system with drift has a physical horizon already: ``timing`` is refused there.  The plan
is timed by :mod:`controls.timing`.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.spec.sections import state_entries
from motionsketch_cli.spec.yaml import Fields

#: The keys of the section.
KEYS = ("velocity", "acceleration", "jerk", "samples")
#: Samples of the timed trajectory per interval of the plan's grid (default, most).
SAMPLES, MAX_SAMPLES = 4, 64
#: The largest limit accepted (per second, per second squared).
MAX_LIMIT = 1e6


@dataclass(frozen=True, eq=False)
class Timing:
    """The limits a plan is timed under: ``velocity`` and ``acceleration`` (n,) per state,
    positive, and the trajectory's ``samples`` per interval of the grid."""

    velocity: np.ndarray
    acceleration: np.ndarray
    samples: int = SAMPLES
    #: The jerk limits (n,), or None: none.
    jerk: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"velocity": self.velocity.tolist(), "acceleration": self.acceleration.tolist(),
                "samples": self.samples,
                "jerk": None if self.jerk is None else self.jerk.tolist()}

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> Timing | None:
        if values is None:
            return None
        jerk = values.get("jerk")
        return cls(np.array(values["velocity"], dtype=float),
                   np.array(values["acceleration"], dtype=float), int(values["samples"]),
                   None if jerk is None else np.array(jerk, dtype=float))


def parse_timing(fields: Fields, names: Sequence[str], velocity: np.ndarray | None = None,
                 drifting: bool = False) -> Timing | None:
    """The file's ``timing`` (None without one), ``velocity`` the default velocity limits (a
    robot's URDF's; None: none, the file must give them); located errors otherwise."""
    raw = fields.data.get("timing")
    if raw is None:
        return None
    if drifting:
        raise fields.error("timing", "a system with drift runs on its physical horizon "
                           "already (`horizon`); timing retimes kinematic plans only")
    raw = fields.mapping(raw, "timing", KEYS)
    if importlib.util.find_spec("toppra") is None:
        raise fields.error("timing", "timing a path needs toppra: pip install "
                           "'motionsketch[timing]'")
    limits = {}
    for key, default in (("velocity", velocity), ("acceleration", None)):
        if key not in raw:
            if default is None:
                raise fields.error("timing", f"give `timing.{key}`: one limit per state "
                                   f"({', '.join(names)}), or one for all"
                                   + (" (a URDF has no acceleration limits)"
                                      if key == "acceleration" else ""))
            limits[key] = np.asarray(default, dtype=float)
            continue
        limits[key] = per_state(fields, f"timing.{key}", raw[key], names)
    samples = fields.integer(raw.get("samples", SAMPLES), "timing.samples", minimum=1)
    if samples > MAX_SAMPLES:
        raise fields.error("timing.samples", f"{samples}; at most {MAX_SAMPLES}")
    bad = ~(np.isfinite(limits["velocity"]) & (limits["velocity"] > 0))
    if bad.any():  # a URDF without a joint's velocity limit (0)
        raise fields.error("timing", f"`{names[int(np.argmax(bad))]}` has no velocity limit "
                           "in the URDF: give `timing.velocity`")
    jerk = per_state(fields, "timing.jerk", raw["jerk"], names) if "jerk" in raw else None
    return Timing(limits["velocity"], limits["acceleration"], samples, jerk)


def per_state(fields: Fields, path: str, raw: Any, names: Sequence[str]) -> np.ndarray:
    """One positive limit per state from ``raw`` at ``path``: a list in the states' order, a
    mapping from their names, or one number for all."""
    items = state_entries(fields, path, raw, names, "limits") or [(path, raw)] * len(names)
    out = np.array([fields.number(v, at, positive=True) for at, v in items])
    if (out > MAX_LIMIT).any():
        raise fields.error(path, f"expected limits of at most {MAX_LIMIT:g}")
    return out
