"""The starting step of an integrator with step-size control (Hairer, Norsett and Wanner,
*Solving Ordinary Differential Equations I*, II.4), and the RMS norm its error tests use."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: The smallest relative tolerance honoured (smaller ones are raised to it), as scipy's.
RTOL_FLOOR = 100 * np.finfo(float).eps


def rms(x: np.ndarray) -> float:
    """The root mean square of the entries of x."""
    return float(np.linalg.norm(x) / x.size ** 0.5)


def first_step(fun: Callable[[float, np.ndarray], np.ndarray], t0: float, y0: np.ndarray,
               f0: np.ndarray, t_bound: float, order: int, rtol: float,
               atol: float | np.ndarray) -> float:
    """The first step from (t0, y0) with y0' = f0 towards t_bound, of a method whose error
    estimate is of ``order``: h0 from the sizes of y0 and f0 (in units of atol + rtol |y0|),
    one explicit Euler step of h0 to measure the second derivative, and the step whose local
    error, (h max(|f0|, |f'|))^(order + 1), is 0.01 -- at most 100 h0 and the interval."""
    interval = abs(t_bound - t0)
    if y0.size == 0:
        return np.inf
    if interval == 0.0:
        return 0.0
    scale = atol + np.abs(y0) * rtol
    d0, d1 = rms(y0 / scale), rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = fun(t0 + h0, y0 + h0 * f0)
    d2 = rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / (order + 1))
    return min(100 * h0, h1, interval)
