"""Limits of states and controls (a robot's joint, velocity and torque limits): how far values
are beyond them, and the limits drawn inside, by a share of their half-width, where a margin
is kept (the descent's penalty, the landing's knots)."""

from __future__ import annotations

import numpy as np


def excess(x: np.ndarray, limits: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """max(lower - x, x - upper, 0) at every entry of x (..., d) for ``limits`` (lower,
    upper), each (d,): 0 within them (NaN where x is)."""
    lower, upper = limits
    return np.maximum(np.maximum(lower - x, x - upper), 0.0)


def drawn_inside(limits: tuple[np.ndarray, np.ndarray], share: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``limits`` (lower, upper) drawn ``share`` of their half-width inside; a side whose
    other is unbounded stays where it is, an unbounded one unbounded."""
    lower, upper = (np.asarray(b, dtype=float) for b in limits)
    with np.errstate(invalid="ignore"):  # inf - inf
        half = np.where(np.isfinite(upper - lower), (upper - lower) / 2, 0.0)
    return lower + share * half, upper - share * half
