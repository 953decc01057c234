"""The discretised geodesic equation in covariant form, for the steady solve.

The flow's limit s -> infinity solves v_tt + Gamma(v)(v_t, v_t) = 0 (eq. 9).
Multiplied by G (eq. 10 before G^-1 is applied) it reads

    R(v) = G(v) v_tt + b(v, v_t) = 0,
    b_l  = sum_jk d_k g_lj p_j p_k - 1/2 sum_jk d_l g_jk p_j p_k,   p = v_t,

which has the same solutions (G is positive definite) but needs no inverse of
G at any point: the residual and its Jacobian are contractions of the metric
jet alone.  With a = v_tt and central differences the Jacobian is block-
tridiagonal,

    dR_i/dv_i     = -2/h^2 G + R_x,     R_x[l, m] = d_m b_l + sum_j d_m g_lj a_j,
    dR_i/dv_i+-1  =  1/h^2 G +- R_p / (2h),
                                        R_p[l, m] = sum_k d_k g_lm p_k
                                                    + sum_j (d_m g_lj - d_l g_mj) p_j,

and is assembled straight into LAPACK's banded storage.  The same system with
the mass term, R - G (v - v_old) / ds, is one backward-Euler step of the GHF
written as G v_s = G v_tt + b: the pseudo-transient continuation of
:mod:`steady` follows the flow with it.

R is affine in k (G = k A + B in both metric forms, and the obstacle barrier is
a factor), so dR/dk = R|_{k=1} - R|_{k=0} exactly.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg.lapack import dgbtrf, dgbtrs

from .compiled import CompiledProblem


def geodesic_force(dG: np.ndarray, p: np.ndarray,
                   active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """b(p, p) of eq. (10), b_l = sum d_k g_lj p_j p_k - 1/2 sum d_l g_jk p_j p_k, shape (M, n),
    and the contraction dGp[:, m, l] = sum_j d_m g_lj p_j it is made of (m active).

    ``dG[:, i] = dG/dx_active[i]``: the derivatives G has (the rest vanish).
    """
    dGp = np.einsum("...mlj,...j->...ml", dG, p)
    b = np.einsum("...ml,...m->...l", dGp, p[:, active])
    b[:, active] -= 0.5 * np.einsum("...lj,...j->...l", dGp, p)
    return b, dGp


def covariant_residual(G: np.ndarray, dG: np.ndarray, p: np.ndarray, a: np.ndarray,
                       active: np.ndarray) -> np.ndarray:
    """G a + b(p, p) at every point, shape (M, n) (see :func:`geodesic_force`)."""
    return np.einsum("...lj,...j->...l", G, a) + geodesic_force(dG, p, active)[0]


def covariant_jacobians(
    G: np.ndarray, dG: np.ndarray, ddG: np.ndarray, p: np.ndarray, a: np.ndarray,
    active: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R = G a + b and its Jacobians R_x, R_p (R_a is G itself).

    Parameters
    ----------
    G, dG, ddG : ndarray, shapes (M, n, n), (M, r, n, n), (M, r, r, n, n)
        The metric jet with derivative axes over the r ``active`` states only
        (``dG[:, i] = dG/dx_active[i]``; G does not depend on the others).
    p, a : ndarray, shape (M, n)
        v_t and v_tt.

    Returns
    -------
    R : ndarray, shape (M, n)
    Rx, Rp : ndarray, shape (M, n, n)
        ``Rx[:, l, m] = dR_l/dx_m`` and likewise for p; R_x vanishes in the
        columns of inactive states.
    """
    M, n = p.shape
    r = len(active)
    pa = p[:, active]
    b, dGp = geodesic_force(dG, p, active)
    R = np.einsum("...lj,...j->...l", G, a) + b
    # two-operand einsums: about twice as fast as matmul on stacks of tiny matrices
    Rp = np.einsum("nk,nkr->nr", pa, dG.reshape(M, r, n * n)).reshape(M, n, n)  # sum d_k g p_k
    Rp[:, :, active] += np.swapaxes(dGp, -1, -2)
    Rp[:, active, :] -= dGp
    # E[m, l, j] = sum_k p_k d_k d_m g_lj (second derivatives commute: one contraction over
    # the first axis serves), H[m, l] = sum_ij d_m d_l g_ij p_i p_j
    E = np.einsum("nk,nkr->nr", pa, ddG.reshape(M, r, r * n * n)).reshape(M, r, n, n)
    pp = (p[:, :, None] * p[:, None, :]).reshape(M, n * n, 1)
    H = (ddG.reshape(M, r * r, n * n) @ pp).reshape(M, r, r)
    Rx = np.zeros((M, n, n))
    Rx[:, :, active] = np.einsum("nmlj,nj->nlm", E, p) + np.einsum("nmlj,nj->nlm", dG, a)
    Rx[:, active[:, None], active] -= 0.5 * np.swapaxes(H, -1, -2)
    return R, Rx, Rp


@lru_cache(maxsize=16)
def _band_positions(M: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat positions of the lower, diagonal and upper blocks of a block-tridiagonal matrix
    (M block rows of n x n blocks) in LAPACK's banded LU storage: bandwidth bw = 2n - 1 on
    each side, entry (r, c) in row 2 bw + r - c, the top bw rows left for the fill-in."""
    bw = 2 * n - 1
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")

    def where(rows: np.ndarray, offset: int) -> np.ndarray:
        r = rows[:, None, None] * n + a
        c = (rows + offset)[:, None, None] * n + b
        return ((2 * bw + r - c) * (M * n) + c).ravel()

    return where(np.arange(1, M), -1), where(np.arange(M), 0), where(np.arange(M - 1), 1)


class Grid:
    """N points t_i = i h on [0, 1] with the problem's start and goal at the ends; the
    unknowns ``y`` are the N - 2 interior points, flattened point by point."""

    def __init__(self, compiled: CompiledProblem, N: int) -> None:
        self.c = compiled
        self.N, self.n, self.M = N, compiled.n, N - 2
        self.h = 1.0 / (N - 1)
        self.start = np.asarray(compiled.start, dtype=float)
        self.goal = np.asarray(compiled.goal, dtype=float)

    def curve(self, y: np.ndarray) -> np.ndarray:
        """The whole curve, shape (N, n), from the interior unknowns."""
        v = np.empty((self.N, self.n))
        v[0], v[-1] = self.start, self.goal
        v[1:-1] = y.reshape(self.M, self.n)
        return v

    def _points(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interior points, v_t and v_tt there (second-order central differences)."""
        v = self.curve(y)
        h = self.h
        return v[1:-1], (v[2:] - v[:-2]) / (2 * h), (v[2:] - 2 * v[1:-1] + v[:-2]) / h**2


class CovariantSystem(Grid):
    """R(v) = G v_tt + b on the interior grid points and its banded Jacobian."""

    def __init__(self, compiled: CompiledProblem, N: int) -> None:
        super().__init__(compiled, N)
        self.bandwidth = 2 * self.n - 1

    def at_k(self, k: float) -> CovariantSystem:
        """The same grid at penalty ``k``."""
        other = CovariantSystem.__new__(CovariantSystem)
        other.__dict__.update(self.__dict__)
        other.c = self.c.with_k(k)
        return other

    @property
    def k(self) -> float:
        return self.c.k

    def residual(self, y: np.ndarray) -> np.ndarray:
        """R at the interior points, flattened."""
        x, p, a = self._points(y)
        (G, dG), active = self.c.metric_active(x, order=1)
        return covariant_residual(G, dG, p, a, active).ravel()

    def flow_speed(self, y: np.ndarray) -> float:
        """max |v_tt + Gamma(v)(v_t, v_t)| = max |G^-1 R|: how fast the flow still moves v."""
        x, p, a = self._points(y)
        (G, dG), active = self.c.metric_active(x, order=1)
        R = covariant_residual(G, dG, p, a, active)
        with np.errstate(all="ignore"):
            try:
                speed = np.abs(np.linalg.solve(G, R[..., None])).max()
            except np.linalg.LinAlgError:
                return float("inf")
        return float(speed) if np.isfinite(speed) else float("inf")

    def k_derivative(self, y: np.ndarray) -> np.ndarray:
        """dR/dk at y (exact: R is affine in k)."""
        return self.at_k(1.0).residual(y) - self.at_k(0.0).residual(y)

    def linearise(self, y: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """R(y) and the factorised dR/dy - shift * diag(G).

        ``shift = 1/ds`` gives the matrix of a backward-Euler step of length ds of
        G v_s = R; ``shift = 0`` the Newton matrix.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        x, p, a = self._points(y)
        (G, dG, ddG), active = self.c.metric_active(x, order=2)
        R, Rx, Rp = covariant_jacobians(G, dG, ddG, p, a, active)
        h = self.h
        lower, diag, upper = _band_positions(self.M, self.n)
        ab = np.zeros((3 * self.bandwidth + 1, self.M * self.n))
        flat = ab.reshape(-1)
        Gh, Ph = G / h**2, Rp / (2 * h)
        flat[lower] = (Gh - Ph)[1:].ravel()
        flat[diag] = (Rx - (2 / h**2 + shift) * G).ravel()
        flat[upper] = (Gh + Ph)[:-1].ravel()
        return R.ravel(), BandedLU(ab, self.bandwidth)


class BandedLU:
    """LAPACK's LU factors (gbtrf) of a banded matrix given in its storage, reusable."""

    def __init__(self, ab: np.ndarray, bw: int) -> None:
        if not np.isfinite(ab).all():
            raise np.linalg.LinAlgError("the matrix is not finite")
        self.bw = bw
        self.lu, self.piv, info = dgbtrf(ab, bw, bw, overwrite_ab=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"the matrix is singular (gbtrf info {info})")

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """The solution x of A x = rhs."""
        x, info = dgbtrs(self.lu, self.bw, self.bw, rhs, self.piv)
        if info != 0:
            raise np.linalg.LinAlgError(f"gbtrs info {info}")
        return x
