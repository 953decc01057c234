"""What the flow minimises: the Lagrangian L(x, p) and its Euler-Lagrange residual.

The GHF is the gradient flow of the action of L over t in [0, 1] with fixed
ends; its limit s -> infinity solves the Euler-Lagrange equation.  For every
Lagrangian here that equation, halved, reads in covariant form

    R(x, p, a) = M(x) a + b(x, p) = 0,    p = v_t, a = v_tt,

affine in the acceleration with the mass M = (d^2 L / dp^2) / 2, and affine in
the penalty k.  A :class:`Lagrangian` supplies R and its three Jacobian blocks
R_x, R_p, R_a = M at every grid point; the discretisation (:mod:`discretise.residual`)
assembles them into one banded matrix, and Newton, the pseudo-transient
warm-up, continuation in k and the flow's implicit steps reuse it unchanged.

* :class:`Riemannian`: L = p^T G(x) p, the energy of a curve in the metric G
  (eq. 5); R = G a + b with b_l = sum_jk d_k g_lj p_j p_k - 1/2 sum_jk d_l g_jk
  p_j p_k (eq. 10 before G^-1 is applied, so no inverse of G is needed).
* :class:`Drifted`: L = (p - T f0)^T G (p - T f0), the affine GHF of a system
  xdot = f0 + F_d u with the energy metric G = F^-T D F^-1 (issue 12), in t in [0, 1]
  for the horizon T (see the class).

Model: diffrax's ``AbstractTerm`` (the solvers never ask which term they hold).
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from motionsketch_cli.model.base import Model, active_index
from motionsketch_cli.model.projector import geodesic_terms


class Lagrangian(ABC):
    """R(x, p, a) = M(x) a + b(x, p) and its Jacobians, at penalty k (see the module).

    Implementers give :meth:`split` and :meth:`linearise`; the rest have generic defaults
    (:func:`flow_linearisation`, :func:`k_derivative`).  The fused native calls on a
    Chebyshev grid (:meth:`linearise_lu`, :meth:`residual_nodes`,
    :meth:`k_derivative_at_rest_nodes`) are a capability declared with the default None:
    the grid then assembles from :meth:`linearise`'s blocks.  Its contract test
    (``tests/contract/test_lagrangian.py``) checks R against differences of the action's
    Euler-Lagrange equation, the blocks against differences of R, and R affine in k.
    """

    #: The native code its terms are evaluated by (the model's), or None (numpy).
    native: Any = None

    @abstractmethod
    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        """(M, b) at every point, shapes (M, n, n) and (M, n): R = M a + b."""

    @abstractmethod
    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(R, R_x, R_p, M): shapes (M, n), (M, n, n), (M, n, n), (M, n, n)."""

    def flow_linearisation(self, x: np.ndarray, p: np.ndarray, k: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(M^-1, A, A_x, A_p) of the flow v_s = a + A (:func:`flow_linearisation`, from
        :meth:`split` and :meth:`linearise`)."""
        return flow_linearisation(self, x, p, k)

    def k_derivative(self, x: np.ndarray, p: np.ndarray, a: np.ndarray) -> np.ndarray:
        """dR/dk, shape (M, n): R is affine in k (:func:`k_derivative`, R at k = 1 minus R at
        k = 0)."""
        return k_derivative(self, x, p, a)

    def k_derivative_at_rest(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                             ) -> np.ndarray:
        """dR/dk where R(x, p, a) = 0 at penalty k (a converged curve: the tangent
        predictor's right-hand side), which may save an evaluation; by default
        :meth:`k_derivative`."""
        return self.k_derivative(x, p, a)

    # ---- the fused native calls on a Chebyshev grid (a declared capability) -----------
    def linearise_lu(self, y: np.ndarray, k: float, grid: Any, shift: float) -> tuple | None:
        """(R, (R_x, R_p, G), lu): :meth:`linearise` at the interior nodes of a Chebyshev
        grid's curve with interior values ``y`` (``grid``: :class:`native.chebyshev.
        ChebyshevNodes`) and the Newton matrix of its blocks factorised, in one native call;
        None (the default) where that path does not apply."""
        return None

    def residual_nodes(self, y: np.ndarray, k: float, grid: Any) -> np.ndarray | None:
        """R at those nodes, shape (M, n), in one native call; None (the default)."""
        return None

    def k_derivative_at_rest_nodes(self, y: np.ndarray, k: float, grid: Any
                                   ) -> np.ndarray | None:
        """:meth:`k_derivative_at_rest` at those nodes in one native call; None (the
        default)."""
        return None


def k_derivative(lagrangian: Lagrangian, x: np.ndarray, p: np.ndarray, a: np.ndarray
                 ) -> np.ndarray:
    """dR/dk = R|_{k=1} - R|_{k=0}, exact: every Lagrangian here is affine in k."""
    return residual(lagrangian, x, p, a, 1.0) - residual(lagrangian, x, p, a, 0.0)


def flow_linearisation(lagrangian: Lagrangian, x: np.ndarray, p: np.ndarray, k: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The flow's terms: v_s = a + A(x, p) with A = M^-1 b, and A's Jacobians.

    Returns (M^-1, A, A_x, A_p), with A_x = M^-1 R_x and A_p = M^-1 R_p taken at
    a = -A (where R = M a + b vanishes: d(M^-1 b) = M^-1 (db - dM A)).
    """
    M, b = lagrangian.split(x, p, k)
    Minv = np.linalg.inv(M)
    A = np.einsum("...ij,...j->...i", Minv, b)
    _, Rx, Rp, _ = lagrangian.linearise(x, p, -A, k)
    return Minv, A, Minv @ Rx, Minv @ Rp


class Riemannian(Lagrangian):
    """L = p^T G(x) p for the metric of a :class:`model.base.Model` (eq. 5, 10).

    Where the model's generated metric has a C table, :meth:`split` and :meth:`linearise`
    are one native call each (:mod:`native`, built on first use), with the same numbers
    to rounding; else the metric's jet and the contractions below, in numpy."""

    def __init__(self, model: Model) -> None:
        self.model = model

    @functools.cached_property
    def native(self) -> Any:
        """The model's native terms (:meth:`model.base.Model.native_terms`), or None."""
        return self.model.native_terms()

    def flow_linearisation(self, x: np.ndarray, p: np.ndarray, k: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:func:`flow_linearisation` from one evaluation of the metric's second jet."""
        (G, dG, ddG), active = self.model.metric(x, k, order=2)
        Ginv = np.linalg.inv(G)
        A = np.einsum("...ij,...j->...i", Ginv, geodesic_force(dG, p, active)[0])
        _, Rx, Rp = covariant_jacobians(G, dG, ddG, p, -A, active)
        return Ginv, A, Ginv @ Rx, Ginv @ Rp

    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        if self.native is not None and np.ndim(x) == 2:  # (points, states): the native layout
            terms = self.native.split(x, p, k)
            if self.model.has_barrier:  # G_b = beta G: the factor on G's terms
                return barrier_terms(self.model.barrier(x), terms, p)
            return terms
        (G, dG), active = self.model.metric(x, k, order=1)
        return G, geodesic_force(dG, p, active)[0]

    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self.native is not None and np.ndim(x) == 2:
            R, Rx, Rp, G, dGp = self.native.linearise(x, p, a, k)
            if self.model.has_barrier:
                G, R, Rx, Rp = barrier_terms(self.model.barrier(x), (G, R, Rx, Rp, dGp), p,
                                             self.native.active)
            return R, Rx, Rp, G
        (G, dG, ddG), active = self.model.metric(x, k, order=2)
        R, Rx, Rp = covariant_jacobians(G, dG, ddG, p, a, active)
        return R, Rx, Rp, G

    def k_derivative_at_rest(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                             ) -> np.ndarray:
        """R = k R_A + R_B (G = k A + B): where R vanishes, dR/dk = R_A = -R_B / k, one
        evaluation (at k = 0) instead of two (:meth:`ProjectorRiemannian.
        k_derivative_at_rest`'s argument; at k = 0, :meth:`k_derivative`)."""
        return -residual(self, x, p, a, 0.0) / k if k != 0.0 else self.k_derivative(x, p, a)

    @property
    def _fused(self) -> Any:
        """The native terms the fused Chebyshev calls use: None without them or with an
        obstacle barrier (its factor is applied outside C)."""
        return None if self.model.has_barrier else self.native

    def residual_nodes(self, y: np.ndarray, k: float, grid: Any) -> np.ndarray | None:
        """R at the interior nodes of a Chebyshev grid's curve with interior values ``y``
        (``grid``: :class:`native.chebyshev.ChebyshevNodes`), shape (M, n), in one native call
        (:meth:`native.terms.NativeTerms.residual_nodes`); None where :meth:`linearise_lu` is."""
        fused = self._fused
        return None if fused is None else fused.residual_nodes(y, k, grid)

    def k_derivative_at_rest_nodes(self, y: np.ndarray, k: float, grid: Any
                                   ) -> np.ndarray | None:
        """:meth:`k_derivative_at_rest` at those nodes: -R(k = 0) / k by
        :meth:`residual_nodes` (None where that is, or at k = 0)."""
        if k == 0.0:
            return None
        at_zero = self.residual_nodes(y, 0.0, grid)
        return None if at_zero is None else -at_zero / k

    def linearise_lu(self, y: np.ndarray, k: float, grid: Any, shift: float
                     ) -> tuple | None:
        """(R, (R_x, R_p, G), lu): :meth:`linearise` at the interior nodes of a Chebyshev
        grid's curve with interior values ``y`` (``grid``:
        :class:`native.chebyshev.ChebyshevNodes`) and the Newton matrix of its blocks factorised,
        in one native call (:meth:`native.terms.NativeTerms.linearise_lu`); None where that path
        does not apply (no native terms, an obstacle barrier)."""
        fused = self._fused
        return None if fused is None else fused.linearise_lu(y, k, grid, shift)



class ProjectorRiemannian(Lagrangian):
    """L = p^T G p for the projector form G = k Q + P (:mod:`model.projector`), evaluated straight
    from the covectors' jet (:func:`model.projector.geodesic_terms`): the same numbers as
    :class:`Riemannian` on that metric (tested), without G's second derivatives.

    With an obstacle barrier (the model's ``barrier(x)``: G_b = beta G) the factor is applied
    to those terms (:func:`barrier_terms`) instead of to G's jet, whose r^2 n^2 second
    derivatives the generic path forms (the Panda's linearisation on 48 nodes: 12 ms)."""

    def __init__(self, model: Model) -> None:
        self.model = model
        # the optional capabilities of the Model, where the model has them
        self._along = model.covectors_along
        self._barrier = model.barrier if model.has_barrier else None

    @functools.cached_property
    def native(self) -> Any:
        """The model's native projector terms (:meth:`model.base.Model.native_projector`),
        or None."""
        return self.model.native_projector()

    def _terms(self, x: np.ndarray, p: np.ndarray, a: np.ndarray | None, k: float,
               order: int) -> tuple[np.ndarray, ...]:
        if self.native is not None and np.ndim(x) == 2:  # (points, states): the native layout
            terms = self.native.terms(x, p, a if order == 2 else None, k)
            active = self.native.active
            if order == 2 and self._barrier is None:
                terms = terms[:4]
        else:
            jet, active = (self._along(x) if order == 2 and self._along is not None
                           else self.model.covectors(x, order))
            terms = geodesic_terms(*jet, *((None,) if order == 1 else ()), active, p, a, k,
                                   velocity_derivative=self._barrier is not None)
        if self._barrier is None:
            return terms
        return barrier_terms(self._barrier(x), terms, p, active)

    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        return self._terms(x, p, None, k, 1)

    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        G, R, Rx, Rp = self._terms(x, p, a, k, 2)
        return R, Rx, Rp, G

    def linearise_lu(self, y: np.ndarray, k: float, grid: Any, shift: float
                     ) -> tuple | None:
        """:meth:`Riemannian.linearise_lu` for the projector form's native terms (a table's;
        None for a robot's, a barrier, or no native code)."""
        if self.native is None or not self.native.fused or self._barrier is not None:
            return None
        return self.native.linearise_lu(y, k, grid, shift)

    def _at_one(self, x: np.ndarray, p: np.ndarray, a: np.ndarray) -> np.ndarray:
        """R at k = 1, where G = I: a, or with the barrier's factor beta
        a + (grad beta . p) p - 1/2 |p|^2 grad beta (:func:`barrier_terms`)."""
        if self._barrier is None:
            return a
        b, db, _ = self._barrier(x)
        return (b[:, None] * a + np.einsum("...l,...l->...", db, p)[:, None] * p
                - 0.5 * np.einsum("...l,...l->...", p, p)[:, None] * db)

    def k_derivative(self, x: np.ndarray, p: np.ndarray, a: np.ndarray) -> np.ndarray:
        """R = R_1 + (k - 1) T(x, p, a) (R_1 at k = 1): dR/dk = T = R|_{k=2} - R_1, one
        evaluation of the covectors' jet instead of two."""
        G, b = self.split(x, p, 2.0)
        return np.einsum("...lj,...j->...l", G, a) + b - self._at_one(x, p, a)

    def k_derivative_at_rest(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                             ) -> np.ndarray:
        """Where R = R_1 + (k - 1) T vanishes, dR/dk = T = -R_1 / (k - 1): no evaluation of
        the covectors at all (at k = 1, :meth:`k_derivative`).  At a curve Newton stopped
        on, R is what its last step left (second order in that step), so T is that
        accurate."""
        return -self._at_one(x, p, a) / (k - 1.0) if k != 1.0 else self.k_derivative(x, p, a)

def barrier_terms(beta: tuple[np.ndarray, ...], terms: tuple[np.ndarray, ...], p: np.ndarray,
                  active: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """The geodesic terms of the metric beta(x) G from those of G (a conformal factor: the
    obstacle barrier, :func:`model.connection.conformal`).

    With g = G p, beta_p = grad beta . p and R = G a + b, the residual of beta G is

        R_b   = beta R + beta_p g - 1/2 (p^T g) grad beta,

    and its Jacobians (the mass is beta G)

        R_b,p = beta R_p + g grad beta^T + beta_p G - grad beta g^T,
        R_b,x = beta R_x + R grad beta^T + g (hess beta p)^T - 1/2 (p^T g) hess beta
                + [beta_p (d_m G) p - 1/2 (p^T (d_m G) p) grad beta] in the column of m,

    m over the active states of G (tested against the generic jet).

    Parameters
    ----------
    beta : (b, db, ddb), shapes (M,), (M, n), (M, n, n)
        The factor's jet over all n states.
    terms : (G, b) or (G, R, R_x, R_p, dGp)
        :func:`model.projector.geodesic_terms` of G (``dGp[:, m] = (d_m G) p``, m active; the
        second with ``velocity_derivative``).
    active : ndarray of int, shape (r,)
        The states ``dGp`` is over (with the Jacobians only).

    Returns
    -------
    (G_b, b_b) or (G_b, R_b, R_b,x, R_b,p), as :func:`model.projector.geodesic_terms`.
    """
    b, db, ddb = beta
    G = terms[0]
    g = np.einsum("...lj,...j->...l", G, p)
    bp = np.einsum("...l,...l->...", db, p)
    pg = np.einsum("...l,...l->...", p, g)
    force = bp[:, None] * g - 0.5 * pg[:, None] * db
    Gb = b[:, None, None] * G
    if len(terms) == 2:
        return Gb, b[:, None] * terms[1] + force
    _, R, Rx, Rp, dGp = terms
    Rb = b[:, None] * R + force
    Rpb = (b[:, None, None] * Rp + g[:, :, None] * db[:, None, :] + bp[:, None, None] * G
           - db[:, :, None] * g[:, None, :])
    Rxb = (b[:, None, None] * Rx + R[:, :, None] * db[:, None, :]
           + g[:, :, None] * np.einsum("...mk,...k->...m", ddb, p)[:, None, :]
           - 0.5 * pg[:, None, None] * ddb)
    col, _ = active_index(active)
    Rxb[:, :, col] += (bp[:, None, None] * dGp.transpose(0, 2, 1)
                       - 0.5 * db[:, :, None] * np.einsum("...ml,...l->...m", dGp, p)[:, None, :])
    return Gb, Rb, Rxb, Rpb


class Drifted(Lagrangian):
    """L = w^T G(x) w with w = p - T f0(x): the affine GHF (Liu, Fan & Belabbas 2019).

    For xdot = f0 + F_d u over [0, T] with G = F^-T D F^-1, F = [F_c F_d], the action
    int_0^T (xdot - f0)^T G (xdot - f0) dt is k |a_c|^2 + |u|^2 integrated, and in the
    fraction t/T in [0, 1] (p = dx/d(t/T)) it is 1/T times the action of this L, whose
    Euler-Lagrange residual (halved, f = T f0, ``f_x[m, j] = d_m f_j``) is

        R_l = G_lj a_j + d_k G_lj p_k w_j - G_lj f_j,k p_k - 1/2 w_i d_l G_ij w_j
              + d_l f_i (G w)_i,

    affine in a with the mass G and in k.  f0 = 0 gives the geodesic residual
    (:class:`Riemannian`).  The Jacobians R_x, R_p follow by the product rule (tested
    against finite differences); the model's drift jet (``drift``) supplies f0 and its
    first two derivatives.
    """

    def __init__(self, model: Model, horizon: float = 1.0) -> None:
        self.model, self.horizon = model, float(horizon)

    def _jets(self, x: np.ndarray, k: float, order: int) -> tuple:
        """(G jet, its active states, T f0 jet, its active states), derivative axes over the
        active states only (the structural zeros are never formed)."""
        G, act_G = self.model.metric(x, k, order)
        f, act_f = self.model.drift(x, order)
        return G, act_G, tuple(self.horizon * J for J in f), act_f

    @staticmethod
    def _b(G: np.ndarray, dG: np.ndarray, act_G: np.ndarray, f: np.ndarray, df: np.ndarray,
           act_f: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
        """b = R - G a and the pieces its Jacobians reuse."""
        M, n = p.shape
        w = p - f
        Gw = np.einsum("nij,nj->ni", G, w)
        fp = np.einsum("nkj,nk->nj", df, p[:, act_f])  # (f_x p)_j
        r = len(act_G)
        dGp = np.einsum("nk,nkr->nr", p[:, act_G], dG.reshape(M, r, n * n)).reshape(M, n, n)
        dGw = np.einsum("nlij,nj->nli", dG, w)  # (d_l G w)_i, l active
        b = np.einsum("nlj,nj->nl", dGp, w) - np.einsum("nlj,nj->nl", G, fp)
        b[:, act_G] -= 0.5 * np.einsum("nli,ni->nl", dGw, w)
        b[:, act_f] += np.einsum("nli,ni->nl", df, Gw)
        return b, w, Gw, fp, dGp, dGw

    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        (G, dG), act_G, (f, df), act_f = self._jets(x, k, 1)
        return G, self._b(G, dG, act_G, f, df, act_f, p)[0]

    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        (G, dG, ddG), aG, (f, df, ddf), af = self._jets(x, k, 2)
        b, w, Gw, fp, dGp, dGw = self._b(G, dG, aG, f, df, af, p)
        M, n = p.shape
        rG, rf = len(aG), len(af)
        R = np.einsum("nlj,nj->nl", G, a) + b
        GdfT = np.einsum("nij,nmj->nim", G, df)  # sum_j G_ij d_m f_j
        # R_p[l, m]
        Rp = dGp.copy()
        Rp[:, :, aG] += np.swapaxes(dGw, -1, -2)
        Rp[:, aG, :] -= dGw
        Rp[:, :, af] -= GdfT
        Rp[:, af, :] += np.swapaxes(GdfT, -1, -2)
        # R_x[l, m]: the terms through G's derivatives (m active in G) ...
        Rx = np.zeros((M, n, n))
        E = np.einsum("nk,nkr->nr", p[:, aG], ddG.reshape(M, rG, rG * n * n)
                      ).reshape(M, rG, n, n)  # sum_k p_k d_k d_m G
        Rx[:, :, aG] += np.einsum("nmlj,nj->nlm", dG, a - fp) + np.einsum("nmlj,nj->nlm", E, w)
        ww = (w[:, :, None] * w[:, None, :]).reshape(M, n * n, 1)
        H = (ddG.reshape(M, rG * rG, n * n) @ ww).reshape(M, rG, rG)
        Rx[:, aG[:, None], aG] -= 0.5 * H
        # ... and through the drift's (m active in f0)
        dfp = np.einsum("nk,nkr->nr", p[:, af], ddf.reshape(M, rf, rf * n)).reshape(M, rf, n)
        Rx[:, :, af] -= (np.einsum("nlj,nmj->nlm", dGp, df)
                         + np.einsum("nlj,nmj->nlm", G, dfp))
        Rx[:, aG[:, None], af] += np.einsum("nli,nmi->nlm", dGw, df)
        Rx[:, af[:, None], af] += (np.einsum("nmli,ni->nlm", ddf, Gw)
                                   - np.einsum("nli,nim->nlm", df, GdfT))
        Rx[:, af[:, None], aG] += np.einsum("nli,nmi->nlm", df, dGw)
        return R, Rx, Rp, G



def lagrangian_for(model: Model, horizon: float = 1.0) -> Lagrangian:
    """The energy of the model's metric: :class:`Drifted` for a system with drift (over the
    ``horizon`` T), :class:`ProjectorRiemannian` for the projector form (with a barrier, its
    factor applied to the terms: the model's ``barrier``), :class:`Riemannian` from the
    metric's jet otherwise."""
    if model.has_drift:
        return Drifted(model, horizon)
    if model.form == "projector" and (not model.has_barrier or model.barrier is not None):
        return ProjectorRiemannian(model)
    return Riemannian(model)


def residual(lagrangian: Lagrangian, x: np.ndarray, p: np.ndarray, a: np.ndarray,
             k: float) -> np.ndarray:
    """R = M a + b at every point, shape (M, n)."""
    M, b = lagrangian.split(x, p, k)
    return np.einsum("...lj,...j->...l", M, a) + b


def geodesic_force(dG: np.ndarray, p: np.ndarray,
                   active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """b(p, p) of eq. (10), b_l = sum d_k g_lj p_j p_k - 1/2 sum d_l g_jk p_j p_k, shape (M, n),
    and the contraction dGp[:, m, l] = sum_j d_m g_lj p_j it is made of (m active).

    ``dG[:, i] = dG/dx_active[i]``: the derivatives G has (the rest vanish).
    """
    col, _ = active_index(active)
    dGp = np.einsum("...mlj,...j->...ml", dG, p)
    # p[:, active] by the list (a copy in Fortran order): einsum's rounding follows the
    # operands' layout, and the shipped problems keep their numbers to the last bit
    b = np.einsum("...ml,...m->...l", dGp, p[:, active])
    b[:, col] -= 0.5 * np.einsum("...lj,...j->...l", dGp, p)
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
    col, row = active_index(active)
    pa = p[:, active]  # by the list, as in geodesic_force
    b, dGp = geodesic_force(dG, p, active)
    R = np.einsum("...lj,...j->...l", G, a) + b
    # two-operand einsums: about twice as fast as matmul on stacks of tiny matrices
    Rp = np.einsum("nk,nkr->nr", pa, dG.reshape(M, r, n * n)).reshape(M, n, n)  # sum d_k g p_k
    Rp[:, :, col] += np.swapaxes(dGp, -1, -2)
    Rp[:, col, :] -= dGp
    # E[m, l, j] = sum_k p_k d_k d_m g_lj (second derivatives commute: one contraction over
    # the first axis serves), H[m, l] = sum_ij d_m d_l g_ij p_i p_j
    E = np.einsum("nk,nkr->nr", pa, ddG.reshape(M, r, r * n * n)).reshape(M, r, n, n)
    pp = (p[:, :, None] * p[:, None, :]).reshape(M, n * n, 1)
    H = (ddG.reshape(M, r * r, n * n) @ pp).reshape(M, r, r)
    Rx = np.zeros((M, n, n))
    Rx[:, :, col] = np.einsum("nmlj,nj->nlm", E, p) + np.einsum("nmlj,nj->nlm", dG, a)
    Rx[:, row, col] -= 0.5 * np.swapaxes(H, -1, -2)
    return R, Rx, Rp
