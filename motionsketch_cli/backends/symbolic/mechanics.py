"""Mechanical systems: M(q) qdd + C(q, qd) qd + grad V(q) = B tau, as a system with drift.

The ``mechanics:`` block of a problem file gives a Lagrangian system on the
coordinates q (the first half of ``state``; the second half are their
velocities, in the same order)::

    state: [x, th, x_dot, th_dot]
    mechanics:
      kinetic: 0.5*(m1 + m2)*x_dot**2 + m2*l*cos(th)*x_dot*th_dot + 0.5*m2*l**2*th_dot**2
      potential: -m2*g*l*cos(th)
      actuated: [x]                 # or input_matrix: [[1], [0]] (constant, n x p)

(or ``mass_matrix: [[...], ...]`` in q instead of ``kinetic``).  With the state
X = (q, v), v = qd, it is the control-affine system

    Xdot = f0(X) + F_d(X) u,   f0 = (v, -M^-1 (C v + grad V)),   F_d = (0, M^-1 B),

and the affine GHF's frame (:mod:`backends.symbolic.geometry`) is chosen so that its Lagrangian is
PHLAME's: with F_c = [(I, 0), (0, M^-1 B_perp)] (B_perp an orthonormal basis of the
unactuated directions) and F = [F_c F_d],

    L = (Xdot - f0)^T F^-T D F^-1 (Xdot - f0) = k |qd - v|^2 + tau^T W tau,
    tau = M vdot + C v + grad V,   W = [B_perp B]^-T diag(k.., 1..) [B_perp B]^-1,

i.e. G = blockdiag(k I, M W M): no inverse of M in the metric, W = k on the
unactuated rows and 1 on the actuated ones for ``actuated``.  The controls are the
actuated generalised forces, u = B^+ tau (the torques or forces applied).

(C v)_i = sum_jk (d_k M_ij - 1/2 d_i M_jk) v_j v_k (the Christoffel form).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.backends.symbolic.geometry import derivative
from motionsketch_cli.lazy import library
from motionsketch_cli.model.mechanical import input_weights

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")


@dataclass(frozen=True)
class Mechanics:
    """A Lagrangian mechanical system on the first half of the state.

    Attributes
    ----------
    n_q : int
        Number of coordinates q (the state is (q, v), 2 n_q entries).
    mass : tuple of tuple of sympy.Expr, shape (n_q, n_q)
        M(q), symmetric positive definite.
    potential : sympy.Expr
        V(q).
    input_matrix : ndarray, shape (n_q, p)
        B (constant): the generalised forces are B u.
    input_names : tuple of str, length p
        The controls' names (``tau_<coordinate>`` for ``actuated``, else u1 .. up).
    """

    n_q: int
    mass: tuple[tuple[sp.Expr, ...], ...]
    potential: sp.Expr
    input_matrix: np.ndarray
    input_names: tuple[str, ...]

    def symbolic(self, x: tuple[sp.Symbol, ...]) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix,
                                                         sp.Matrix, sp.Matrix]:
        """(f0, F_d, F_c, A, B) of the module docstring in the state symbols ``x``, with the
        metric G = k A + B."""
        nq = self.n_q
        q, v = x[:nq], x[nq:]
        M = sp.Matrix(self.mass)
        Minv = M.inv(method="LU").applyfunc(sp.cancel)
        Cv = sp.Matrix([sum((derivative(M[i, j], q[kk]) - derivative(M[j, kk], q[i]) / 2)
                            * v[j] * v[kk] for j in range(nq) for kk in range(nq))
                        for i in range(nq)])
        grad = sp.Matrix([derivative(self.potential, qi) for qi in q])
        acc = (-Minv * (Cv + grad)).applyfunc(lambda e: sp.cancel(sp.expand(e)))
        f0 = sp.Matrix([*v, *acc])
        B = sp.Matrix(self.input_matrix.tolist()).applyfunc(sp.nsimplify)
        perp, S, Wk, W1 = input_weights(self.input_matrix)
        Bp = sp.Matrix(perp.tolist()).applyfunc(sp.nsimplify) if perp.size else sp.zeros(nq, 0)
        zeros = sp.zeros(nq, B.shape[1])
        Fd = sp.Matrix.vstack(zeros, (Minv * B).applyfunc(sp.cancel))
        Fc = sp.Matrix.vstack(sp.eye(nq), sp.zeros(nq, nq)).row_join(
            sp.Matrix.vstack(sp.zeros(nq, Bp.shape[1]), (Minv * Bp).applyfunc(sp.cancel)))
        Wk, W1 = (sp.Matrix(W.tolist()).applyfunc(_clean) for W in (Wk, W1))
        A = sp.diag(sp.eye(nq), (M * Wk * M).applyfunc(sp.expand))
        Bm = sp.diag(sp.zeros(nq, nq), (M * W1 * M).applyfunc(sp.expand))
        return f0, Fd, Fc, A, Bm


def _clean(value: float) -> sp.Expr:
    """A float of a constant matrix as an exact number where it is one to rounding."""
    return sp.nsimplify(value, tolerance=1e-12, rational=True) if abs(value) > 1e-14 else 0


