"""The metric and its Levi-Civita connection, numerically, at all grid points at once.

Input is the jet of F = [F_c F_f] from :mod:`backends.symbolic.generated` (F, dF, ddF with the
derivative index first: ``dF[..., m, i, j] = dF_ij/dx_m``).  From it:

* G = F D F^T (eq. 8) or G = H^T D H with H = F^-1 (energy form), and its
  first and second derivatives by the product rule;
* the geodesic term of the GHF (eq. 9), Gamma(x)(p, p) = G^-1 b with

      b_l = sum_jk d_k g_lj p_j p_k - 1/2 sum_jk d_l g_jk p_j p_k   (eq. 10, contracted),

* the full Christoffel symbols (eq. 10) by polarisation, for the checks.

The Jacobians the solvers need come from :mod:`discretise.residual` (the covariant form
G a + b, whose Jacobians at a = -A are G times those of A).

Every array carries the grid as leading axes; no Python loop runs over points.
"""

from __future__ import annotations

import numpy as np


def _sym(X: np.ndarray) -> np.ndarray:
    return X + np.swapaxes(X, -1, -2)


def _weights(k: float, m: int, n: int) -> np.ndarray:
    """The diagonal of D = diag(k, ..., k, 1, ..., 1) (eq. 8)."""
    d = np.ones(n)
    d[:m] = k
    return d


def metric_jet(
    F: np.ndarray,
    dF: np.ndarray | None = None,
    ddF: np.ndarray | None = None,
    *,
    k: float,
    m: int,
    form: str = "seed",
) -> tuple[np.ndarray, ...]:
    """G and, if the jet of F is given, dG and ddG.

    Parameters
    ----------
    F : ndarray, shape (..., n, n)
    dF : ndarray, shape (..., n, n, n), optional
    ddF : ndarray, shape (..., n, n, n, n), optional
    k : float
        Penalty on the first ``m`` columns of F.
    form : {"seed", "energy"}
        G = F D F^T (eq. 8) or G = F^-T D F^-1.

    Returns
    -------
    (G,), (G, dG) or (G, dG, ddG), with dG[..., m, i, j] = dG_ij/dx_m.
    """
    n = F.shape[-1]
    d = _weights(k, m, n)
    if form == "seed":
        FD = F * d  # F D
        G = FD @ np.swapaxes(F, -1, -2)
        if dF is None:
            return (G,)
        dFD = dF * d
        dG = _sym(dFD @ np.swapaxes(F, -1, -2)[..., None, :, :])
        if ddF is None:
            return G, dG
        FT = np.swapaxes(F, -1, -2)[..., None, None, :, :]
        Y = (ddF * d) @ FT + dFD[..., :, None, :, :] @ np.swapaxes(dF, -1, -2)[..., None, :, :, :]
        return G, dG, _sym(Y)
    if form != "energy":
        raise ValueError(f"unknown metric form {form!r}")
    H = np.linalg.inv(F)
    HT = np.swapaxes(H, -1, -2)
    HTD = HT * d  # H^T D
    G = HTD @ H
    if dF is None:
        return (G,)
    Hb = H[..., None, :, :]
    dH = -Hb @ dF @ Hb  # dH_m = -H dF_m H
    dG = _sym(HTD[..., None, :, :] @ dH)
    if ddF is None:
        return G, dG
    Hbb = H[..., None, None, :, :]
    ddH = -(dH[..., None, :, :, :] @ dF[..., :, None, :, :] @ Hbb
            + Hbb @ ddF @ Hbb
            + Hbb @ dF[..., :, None, :, :] @ dH[..., None, :, :, :])
    dHT = np.swapaxes(dH, -1, -2)
    W = (dHT * d)[..., None, :, :, :] @ dH[..., :, None, :, :] + HTD[..., None, None, :, :] @ ddH
    return G, dG, _sym(W)


def conformal(
    jet: tuple[np.ndarray, ...], beta: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, ...]:
    """The jet of beta(x) G(x) from those of G and of the scalar beta (the obstacle barrier).

    ``beta`` is (b, db, ddb) with shapes (...), (..., n), (..., n, n) (db and ddb may be None
    for ``jet`` (G,) alone); ``jet`` is (G,), (G, dG) or (G, dG, ddG).  Product rule:
    d_m(bG) = db_m G + b d_m G, d_ml(bG) = ddb_ml G + db_m d_l G + db_l d_m G + b d_ml G.
    """
    b, db, ddb = beta
    G = jet[0]
    out = [b[..., None, None] * G]
    if len(jet) > 1:
        dG = jet[1]
        out.append(db[..., :, None, None] * G[..., None, :, :] + b[..., None, None, None] * dG)
    if len(jet) > 2:
        cross = db[..., :, None, None, None] * dG[..., None, :, :, :]
        out.append(ddb[..., :, :, None, None] * G[..., None, None, :, :] + cross
                   + np.swapaxes(cross, -3, -4) + b[..., None, None, None, None] * jet[2])
    return tuple(out)


def _b(dG: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = np.einsum("...kij,...k->...ij", dG, p)
    c = np.einsum("...lij,...i,...j->...l", dG, p, p)
    return T, np.einsum("...ij,...j->...i", T, p) - 0.5 * c


def acceleration(G: np.ndarray, dG: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Gamma^i_jk(x) p^j p^k (eq. 9, 10), shape (..., n)."""
    _, b = _b(dG, p)
    return np.linalg.solve(G, b[..., None])[..., 0]


def christoffel(G: np.ndarray, dG: np.ndarray) -> np.ndarray:
    """Gamma^i_jk (eq. 10), shape (..., n, n, n), by polarisation of Gamma(p, p).

    Gamma(e_j, e_k) = (A(e_j + e_k) - A(e_j) - A(e_k)) / 2 with A(p) = Gamma(p, p).
    """
    n = G.shape[-1]
    E = np.eye(n)
    batch = G.shape[:-2]
    out = np.empty(batch + (n, n, n))
    diag = [acceleration(G, dG, np.broadcast_to(E[j], batch + (n,))) for j in range(n)]
    for j in range(n):
        out[..., :, j, j] = diag[j]
        for k in range(j + 1, n):
            both = acceleration(G, dG, np.broadcast_to(E[j] + E[k], batch + (n,)))
            out[..., :, j, k] = out[..., :, k, j] = 0.5 * (both - diag[j] - diag[k])
    return out


def rank_measure(F: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
    """|det F| / prod_i |F_:,i|, in [0, 1]: 0 when F is singular (Hadamard's bound);
    ``norms``: the column norms |F_:,i| where known."""
    norms = np.linalg.norm(F, axis=-2) if norms is None else norms
    return np.abs(np.linalg.det(F)) / np.maximum(np.prod(norms, axis=-1), 1e-300)
