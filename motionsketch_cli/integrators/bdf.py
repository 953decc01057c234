"""The backward differentiation formulas of variable order and step, for the flow by lines
(:func:`solvers.flow.solve_flow`): the numerical differentiation formulas (NDFs) of Shampine
and Reichelt (*The MATLAB ODE Suite*, SIAM J. Sci. Comput. 18, 1997), orders 1 to 5, as
scipy's ``BDF`` takes them, without importing scipy.integrate (the package's docstring): with
SuperLU's factors its numbers to the bit; with the flow's banded ones (``factor``) its steps
to rounding.

The solution is kept as the backward differences D^j y_n of the interpolating polynomial
on equal steps (j = 0 .. order).  A step of h predicts y_p = sum_j D^j y_n and solves

    y - c f(t_new, y) = y_p - c psi,   c = h / alpha_k,   psi = sum_j gamma_j D^j y_n / alpha_k

(alpha_k = (1 - kappa_k) gamma_k, gamma_k = sum_(i <= k) 1 / i, kappa the NDF's constants
-0.1850, -1/9, -0.0823, -0.0415, 0) by simplified Newton with the matrix I - c J, J the
Jacobian kept from an earlier step while Newton converges (at most 4 iterations, a rate
below 1); where it does not, J is evaluated afresh, and after that the step halved.  The
error of the step, (kappa_k gamma_k + 1 / (k + 1)) times Newton's total correction, in units of
atol + rtol |y|, decides: above 1 the step shrinks by max(0.2, s err^(-1/(k+1))) (s the
safety, 0.9 scaled by the iterations taken); after k + 1 equal steps the order moves by one
where that allows the longest next step, by at most 10x.  A change of step rescales the
differences (``change_D``).  The dense output between two steps is the interpolating
polynomial of the last k + 1 solutions.

It is a solver stepped from outside, as the flow drives it (``step()``, ``status``, ``t``,
``y``, ``dense_output()``, counts ``nfev``, ``njev``, ``nlu``), with a sparse Jacobian (the
method of lines' block-tridiagonal one) factorised by SuperLU.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.integrators.start import RTOL_FLOOR, first_step, rms
from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla
else:  # imported at the first flow (a steady solve needs neither)
    sps = library("scipy.sparse")
    spla = library("scipy.sparse.linalg")

MAX_ORDER = 5
NEWTON_MAXITER = 4
MIN_FACTOR, MAX_FACTOR = 0.2, 10.0
#: The NDFs' constants kappa_k (k = 0 .. 5; 0 at order 5: the BDF itself).
KAPPA = np.array([0, -0.1850, -1 / 9, -0.0823, -0.0415, 0])
GAMMA = np.hstack((0, np.cumsum(1 / np.arange(1, MAX_ORDER + 1))))
ALPHA = (1 - KAPPA) * GAMMA
ERROR_CONST = KAPPA * GAMMA + 1 / np.arange(1, MAX_ORDER + 2)
TOO_SMALL_STEP = "Required step size is less than spacing between numbers."


def compute_R(order: int, factor: float) -> np.ndarray:
    """The matrix that takes the differences of a polynomial on steps h to those on steps
    ``factor`` h (order + 1 square)."""
    I = np.arange(1, order + 1)[:, None]
    J = np.arange(1, order + 1)
    M = np.zeros((order + 1, order + 1))
    M[1:, 1:] = (I - 1 - factor * J) / I
    M[0] = 1
    return np.cumprod(M, axis=0)


def change_D(D: np.ndarray, order: int, factor: float) -> None:
    """The differences D (in place) rescaled to a step ``factor`` times as long."""
    R = compute_R(order, factor)
    U = compute_R(order, 1)
    RU = R.dot(U)
    D[: order + 1] = np.dot(RU.T, D[: order + 1])


def _newton(fun: Callable[[float, np.ndarray], np.ndarray], t_new: float,
            y_predict: np.ndarray, c: float, psi: np.ndarray, LU: Any, scale: np.ndarray,
            tol: float) -> tuple[bool, int, np.ndarray, np.ndarray | int]:
    """Simplified Newton on the step's equation (the module docstring) from y_predict with
    the factors LU of I - c J: (converged, iterations, y, the total correction d)."""
    d: np.ndarray | int = 0
    y = y_predict.copy()
    dy_norm_old = None
    converged = False
    for k in range(NEWTON_MAXITER):
        f = fun(t_new, y)
        if not np.all(np.isfinite(f)):
            break
        dy = LU.solve(c * f - psi - d)
        dy_norm = rms(dy / scale)
        rate = None if dy_norm_old is None else dy_norm / dy_norm_old
        if rate is not None and (rate >= 1 or
                                 rate ** (NEWTON_MAXITER - k) / (1 - rate) * dy_norm > tol):
            break
        y += dy
        d += dy
        if dy_norm == 0 or rate is not None and rate / (1 - rate) * dy_norm < tol:
            converged = True
            break
        dy_norm_old = dy_norm
    return converged, k + 1, y, d


class BDF:
    """The variable-order BDF (NDF) solver of the module docstring, stepped by the caller.

    ``fun(t, y)`` the right-hand side, ``jac(t, y)`` its Jacobian (a sparse matrix), from
    (t0, y0) towards ``t_bound`` (> t0) at the tolerances ``rtol`` (at least
    :data:`start.RTOL_FLOOR`) and ``atol``.  With ``factor(c, J)``, the factors of I - c J
    (an object with ``solve(b)``) for a Jacobian in the form ``jac`` gives it (the method of
    lines' banded one), instead of SuperLU's of a sparse matrix.
    """

    def __init__(self, fun: Callable[[float, np.ndarray], np.ndarray], t0: float,
                 y0: np.ndarray, t_bound: float, *, rtol: float, atol: float,
                 jac: Callable[[float, np.ndarray], Any],
                 factor: Callable[[float, Any], Any] | None = None) -> None:
        y0 = np.asarray(y0).astype(float, copy=False)
        if y0.ndim != 1 or not np.isfinite(y0).all():
            raise ValueError("the initial state must be one finite vector")
        self._fun, self._jac = fun, jac
        self.t, self.t_old, self.t_bound, self.y = t0, None, t_bound, y0
        self.n = y0.size
        self.status = "running"
        self.nfev = self.njev = self.nlu = 0
        self.rtol, self.atol = max(rtol, RTOL_FLOOR), np.asarray(atol)
        f = self.fun(self.t, self.y)
        self.h_abs = first_step(self.fun, self.t, self.y, f, t_bound, 1, self.rtol, self.atol)
        self.newton_tol = max(10 * np.finfo(float).eps / self.rtol, min(0.03, self.rtol**0.5))
        self._factor = factor
        self.J = jac(t0, y0) if factor is not None else sps.csc_matrix(jac(t0, y0), dtype=float)
        self.njev += 1
        self.I = None if factor is not None else sps.eye(self.n, format="csc", dtype=float)
        D = np.empty((MAX_ORDER + 3, self.n))
        D[0] = self.y
        D[1] = f * self.h_abs
        self.D = D
        self.order = 1
        self.n_equal_steps = 0
        self.LU: Any = None

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        """The right-hand side at (t, y), counted."""
        self.nfev += 1
        return np.asarray(self._fun(t, y), dtype=float)

    def jac(self, t: float, y: np.ndarray) -> Any:
        """The Jacobian at (t, y) (compressed columns, or as ``factor`` takes it), counted."""
        self.njev += 1
        J = self._jac(t, y)
        return J if self._factor is not None else sps.csc_matrix(J, dtype=float)

    def lu(self, c: float, J: Any) -> Any:
        """The factors of I - c J (SuperLU's of the sparse matrix, or ``factor``'s), counted."""
        self.nlu += 1
        return spla.splu(self.I - c * J) if self._factor is None else self._factor(c, J)

    def step(self) -> str | None:
        """One step: ``status`` becomes ``finished`` at t_bound, ``failed`` where the step
        fell below rounding (the message says so); else None."""
        if self.status != "running":
            raise RuntimeError("Attempt to step on a failed or finished solver.")
        if self.n == 0 or self.t == self.t_bound:
            self.t_old, self.t, self.status = self.t, self.t_bound, "finished"
            return None
        t = self.t
        success, message = self._step_impl()
        if not success:
            self.status = "failed"
        else:
            self.t_old = t
            if self.t - self.t_bound >= 0:
                self.status = "finished"
        return message

    def _step_impl(self) -> tuple[bool, str | None]:
        t, D = self.t, self.D
        min_step = 10 * np.abs(np.nextafter(t, np.inf) - t)
        if self.h_abs < min_step:
            h_abs = min_step
            change_D(D, self.order, min_step / self.h_abs)
            self.n_equal_steps = 0
        else:
            h_abs = self.h_abs
        atol, rtol, order = self.atol, self.rtol, self.order
        J, LU = self.J, self.LU
        current_jac = False
        while True:
            if h_abs < min_step:
                return False, TOO_SMALL_STEP
            t_new = t + h_abs
            if t_new - self.t_bound > 0:
                t_new = self.t_bound
                change_D(D, order, np.abs(t_new - t) / h_abs)
                self.n_equal_steps = 0
                LU = None
            h = t_new - t
            h_abs = np.abs(h)
            y_predict = np.sum(D[: order + 1], axis=0)
            scale = atol + rtol * np.abs(y_predict)
            psi = np.dot(D[1: order + 1].T, GAMMA[1: order + 1]) / ALPHA[order]
            converged = False
            c = h / ALPHA[order]
            while not converged:
                if LU is None:
                    LU = self.lu(c, J)
                converged, n_iter, y_new, d = _newton(self.fun, t_new, y_predict, c, psi, LU,
                                                      scale, self.newton_tol)
                if not converged:
                    if current_jac:
                        break
                    J = self.jac(t_new, y_predict)
                    LU = None
                    current_jac = True
            if not converged:
                h_abs *= 0.5
                change_D(D, order, 0.5)
                self.n_equal_steps = 0
                LU = None
                continue
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            scale = atol + rtol * np.abs(y_new)
            error_norm = rms(ERROR_CONST[order] * d / scale)
            if error_norm <= 1:
                break
            factor = max(MIN_FACTOR, safety * error_norm ** (-1 / (order + 1)))
            h_abs *= factor
            change_D(D, order, factor)
            self.n_equal_steps = 0  # (Newton converged: the factors are kept)
        self.n_equal_steps += 1
        self.t, self.y, self.h_abs, self.J, self.LU = t_new, y_new, h_abs, J, LU
        # the differences of the new polynomial: D^(j+1) y_n = D^j y_n - D^j y_(n-1), with d
        # = D^(k+1) y_n
        D[order + 2] = d - D[order + 1]
        D[order + 1] = d
        for i in reversed(range(order + 1)):
            D[i] += D[i + 1]
        if self.n_equal_steps < order + 1:
            return True, None
        error_m_norm = (rms(ERROR_CONST[order - 1] * D[order] / scale) if order > 1
                        else np.inf)
        error_p_norm = (rms(ERROR_CONST[order + 1] * D[order + 2] / scale)
                        if order < MAX_ORDER else np.inf)
        error_norms = np.array([error_m_norm, error_norm, error_p_norm])
        with np.errstate(divide="ignore"):
            factors = error_norms ** (-1 / np.arange(order, order + 3))
        order += int(np.argmax(factors)) - 1
        self.order = order
        factor = min(MAX_FACTOR, safety * np.max(factors))
        self.h_abs *= factor
        change_D(D, order, factor)
        self.n_equal_steps = 0
        self.LU = None
        return True, None

    def dense_output(self) -> Callable[[float], np.ndarray]:
        """The interpolating polynomial of the last step's k + 1 solutions, a function of t
        in it (one state vector)."""
        order, h = self.order, self.h_abs
        t_shift = self.t - h * np.arange(order)
        denom = h * (1 + np.arange(order))
        D = self.D[: order + 1].copy()

        def at(t: float) -> np.ndarray:
            p = np.cumprod((np.asarray(t) - t_shift) / denom)
            return np.dot(D[1:].T, p) + D[0]

        return at
