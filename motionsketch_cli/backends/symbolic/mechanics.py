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

and the affine GHF's frame (:mod:`geometry`) is chosen so that its Lagrangian is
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
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.errors import shorten

if TYPE_CHECKING:
    import sympy as sp

    from motionsketch_cli.spec.problem import _Fields

MECHANICS_KEYS = ("kinetic", "mass_matrix", "potential", "actuated", "input_matrix")
#: Most coordinates of a mechanical system written as expressions (its M^-1 is derived
#: symbolically); a larger robot enters as a URDF with ``dynamics: true``.
MAX_COORDINATES = 6
#: Random points at which the mass matrix's symmetry and the kinetic energy's form are
#: checked (numerically: a symbolic simplify of hostile expressions could take forever).
CHECK_POINTS = 3
#: Suffix that names a coordinate's velocity in ``state``.
VELOCITY_SUFFIX = "_dot"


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
        import sympy as sp

        from motionsketch_cli.backends.symbolic.geometry import derivative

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
    import sympy as sp

    return sp.nsimplify(value, tolerance=1e-12, rational=True) if abs(value) > 1e-14 else 0


def _orthonormal_complement(B: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the directions orthogonal to B's columns (unit vectors where
    B selects coordinates), shape (n_q, n_q - p)."""
    nq, p = B.shape
    if p == nq:
        return np.zeros((nq, 0))
    selected = (np.abs(B) > 0).sum(axis=1)
    if ((np.abs(B) > 0).sum(axis=0) == 1).all() and (selected <= 1).all():
        return np.eye(nq)[:, selected == 0]  # a selection: the other unit vectors
    U, _, _ = np.linalg.svd(B)
    return U[:, p:]


def input_weights(B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B_perp, S, W_k, W_1) for the input matrix B (n_q, p): S = [B_perp B] and the weights
    W = S^-T diag(k.., 1..) S^-1 = k W_k + W_1 of tau^T W tau (the module docstring)."""
    perp = _orthonormal_complement(B)
    S = np.column_stack([perp, B])
    Sinv = np.linalg.inv(S)
    m_perp = perp.shape[1]
    return perp, S, Sinv[:m_perp].T @ Sinv[:m_perp], Sinv[m_perp:].T @ Sinv[m_perp:]


def velocity_names(coordinates: list[str]) -> list[str]:
    return [c + VELOCITY_SUFFIX for c in coordinates]


def parse_mechanics(fields: _Fields, state: tuple[sp.Symbol, ...],
                    names: dict[str, Any]) -> Mechanics:
    """The ``mechanics:`` block (see the module docstring), checked."""
    import sympy as sp

    from motionsketch_cli.spec.problem import _constant, parse_expression

    raw = fields.mapping(fields.data.get("mechanics"), "mechanics", MECHANICS_KEYS)
    n = len(state)
    state_names = [s.name for s in state]
    if n % 2:
        raise fields.error("state", f"a mechanical system's state is (q, q_dot): an even "
                           f"number of entries, got {n}")
    nq = n // 2
    if nq > MAX_COORDINATES:
        raise fields.error("state", f"{nq} coordinates; a mechanical system written as "
                           f"expressions has at most {MAX_COORDINATES} (a larger robot: its "
                           "URDF with `robot: {dynamics: true}`)")
    v = state[nq:]
    expected = velocity_names(state_names[:nq])
    if state_names[nq:] != expected:
        raise fields.error("state", f"with `mechanics` the state lists the coordinates, then "
                           f"their velocities named `<coordinate>{VELOCITY_SUFFIX}`: expected "
                           f"{state_names[:nq] + expected}")
    if ("kinetic" in raw) == ("mass_matrix" in raw):
        raise fields.error("mechanics", "give exactly one of `kinetic` (an expression in q and "
                           "q_dot) and `mass_matrix` (a list of rows in q)")
    if "kinetic" in raw:
        K = parse_expression(raw["kinetic"], names, fields, "mechanics.kinetic")
        mass = [[sp.diff(K, v[i], v[j]) for j in range(nq)] for i in range(nq)]
        rest = K - sum(mass[i][j] * v[i] * v[j] for i in range(nq) for j in range(nq)) / 2
        if any(e.has(*v) for row in mass for e in row) or not _vanishes(rest, state):
            raise fields.error("mechanics.kinetic", "the kinetic energy must be a quadratic "
                               "form 1/2 q_dot^T M(q) q_dot in the velocities")
    else:
        rows = raw["mass_matrix"]
        if not isinstance(rows, list) or len(rows) != nq:
            raise fields.error("mechanics.mass_matrix", f"expected {nq} rows of {nq} "
                               "expressions in the coordinates")
        mass = []
        for i, row in enumerate(rows):
            path = f"mechanics.mass_matrix[{i}]"
            if not isinstance(row, list) or len(row) != nq:
                raise fields.error(path, f"expected a row of {nq} expressions")
            mass.append([parse_expression(e, names, fields, f"{path}[{j}]")
                         for j, e in enumerate(row)])
        if not all(_vanishes(mass[i][j] - mass[j][i], state) for i in range(nq)
                   for j in range(i)):
            raise fields.error("mechanics.mass_matrix", "the mass matrix must be symmetric")
        if any(e.has(*v) for row in mass for e in row):
            raise fields.error("mechanics.mass_matrix", "the mass matrix depends on the "
                               "coordinates only, not on their velocities")
    V = parse_expression(raw.get("potential", 0), names, fields, "mechanics.potential")
    if V.has(*v):
        raise fields.error("mechanics.potential", "the potential depends on the coordinates "
                           "only, not on their velocities")
    coords = state_names[:nq]
    if ("actuated" in raw) == ("input_matrix" in raw):
        raise fields.error("mechanics", "give exactly one of `actuated` (the coordinates with "
                           "an input) and `input_matrix` (n_q rows of p numbers)")
    if "actuated" in raw:
        act = raw["actuated"]
        if not isinstance(act, list) or not act:
            raise fields.error("mechanics.actuated", f"expected a list of coordinates out of "
                               f"{coords}")
        for i, c in enumerate(act):
            if c not in coords or c in act[:i]:
                raise fields.error(f"mechanics.actuated[{i}]", f"`{shorten(c)}` is not a "
                                   f"coordinate (once); coordinates are {coords}")
        B = np.eye(nq)[:, [coords.index(c) for c in act]]
        input_names = tuple(f"tau_{c}" for c in act)
    else:
        rows = raw["input_matrix"]
        if not isinstance(rows, list) or len(rows) != nq or not all(
                isinstance(r, list) and r and len(r) == len(rows[0]) for r in rows):
            raise fields.error("mechanics.input_matrix", f"expected {nq} rows of p numbers")
        B = np.array([[_constant(parse_expression(e, names, fields,
                                                  f"mechanics.input_matrix[{i}][{j}]"),
                                 fields, f"mechanics.input_matrix[{i}][{j}]")
                       for j, e in enumerate(r)] for i, r in enumerate(rows)])
        if B.shape[1] > nq or np.linalg.matrix_rank(B) < B.shape[1]:
            raise fields.error("mechanics.input_matrix", "the input matrix needs independent "
                               f"columns, at most {nq}")
        input_names = tuple(f"u{j + 1}" for j in range(B.shape[1]))
    # M must be positive definite: checked along the sketch with F's rank (M^-1 in F_d)
    return Mechanics(n_q=nq, mass=tuple(tuple(r) for r in mass), potential=V,
                     input_matrix=B, input_names=input_names)


def _vanishes(expr: sp.Expr, state: tuple[sp.Symbol, ...]) -> bool:
    """Whether ``expr`` is zero, judged at CHECK_POINTS random states (bounded time, unlike
    a symbolic simplify; an identity that fails at random points is no identity)."""
    import sympy as sp

    if expr == 0:
        return True
    rng = np.random.default_rng(0)
    for _ in range(CHECK_POINTS):
        point = {s: sp.Float(float(value)) for s, value in zip(state, rng.uniform(-1.3, 1.3,
                                                                             len(state)),
                                                           strict=True)}
        try:
            value = complex(expr.xreplace(point).evalf(15))
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            return False
        if not abs(value) <= 1e-9:
            return False
    return True


def consistent_sketch(start: np.ndarray, goal: np.ndarray, n_q: int, horizon: float
                      ) -> tuple[sp.Expr, ...]:
    """The default sketch of a mechanical problem, in t in [0, 1] (the horizon's fraction):
    the coordinates on the cosine blend q0 + (q1 - q0)(1 - cos pi t)/2 (plus Hermite terms
    for non-zero end velocities) and the velocities its time derivative.  A straight line
    in the whole state has qd != v everywhere (measured: Newton then finds poor stationary
    curves)."""
    import sympy as sp

    t = sp.Symbol("t", real=True)
    T = sp.Float(horizon)
    blend = (1 - sp.cos(sp.pi * t)) / 2
    h10, h11 = t**3 - 2 * t**2 + t, t**3 - t**2  # slope 1 at t = 0, resp. t = 1
    q = [sp.Float(a) + sp.Float(b - a) * blend + T * (sp.Float(c) * h10 + sp.Float(d) * h11)
         for a, b, c, d in zip(start[:n_q], goal[:n_q], start[n_q:], goal[n_q:], strict=True)]
    return tuple(q + [sp.diff(e, t) / T for e in q])
