"""A robot's projector-form terms and projected system in C (:mod:`native`'s drivers fed by
the joints' twists instead of a generated table).

Per configuration Pinocchio gives each task frame's placement and LOCAL_WORLD_ALIGNED
Jacobian (:meth:`robots.kinematics.Kinematics.placements`); the C code forms the tasks'
gradients F_c and their first derivatives from the twists (the formulas of
:func:`robots.twists.projected_jet`), and the second derivatives only contracted along p and
P p (those of :class:`robots.twists.ThirdAlong`), then runs the projector form's per-point
sums shared with the symbolic problems (``native.PROJECTOR_CORE``).  On the Panda's 16
nodes one linearisation took 1.0-1.3 ms in numpy (about 60 array operations for the jets
and as many for the terms); see ``scripts/bench.py`` for what a solve takes now.  The same
numbers as the numpy path to rounding (``tests/test_robots.py``).
"""

from __future__ import annotations

import ctypes
import threading
from typing import Any

import numpy as np

from motionsketch_cli.native import lib as native
from motionsketch_cli.native.lib import (
    INT,
    PROJECTOR_CORE,
    PTR,
    Arena,
    library,
    projected_outputs,
    projector_outputs,
)

_ROBOT = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>
""" + PROJECTOR_CORE + r"""
static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* One configuration's twists and attached vectors (robots.twists): per frame the joints'
   axes w_i and twists' linear parts v_i (n x 3), dw_ji = w_j x w_i and dv_ji = w_j x v_i -
   w_i x v_j for j < i, else 0 (n x n x 3); per equation K its vector x (the origin or R a),
   d1_i = w_i x x + t v_i, u_i = e x w_i, Z_i = w_i x (x x e) + t v_i x e, x x u_i and
   d1_i x e (n x 3 each); and the along contractions' scratch. */
typedef struct {
    int n, m, F;
    const int64_t *frame;
    const double *moves, *e;
    double *w, *v, *dw, *dv, *x, *d1, *u, *Z, *xu, *d1e, *wV, *vV, *d1V, *s, *T;
} robot_point;

/* The scratch a robot_point needs (doubles). */
static int64_t robot_scratch(int n, int m, int F)
{
    return (int64_t)F * (6 * n + 6 * n * n) + (int64_t)m * (3 + 15 * n)
           + F * 6 * n + 3 + 3 * n + n * n * m;
}

static void robot_layout(robot_point *R, int n, int m, int F, const int64_t *frame,
                         const double *moves, const double *e, double *work)
{
    R->n = n, R->m = m, R->F = F, R->frame = frame, R->moves = moves, R->e = e;
    R->w = work, R->v = R->w + F * 3 * n, R->dw = R->v + F * 3 * n;
    R->dv = R->dw + F * 3 * n * n, R->x = R->dv + F * 3 * n * n, R->d1 = R->x + 3 * m;
    R->u = R->d1 + 3 * n * m, R->Z = R->u + 3 * n * m, R->xu = R->Z + 3 * n * m;
    R->d1e = R->xu + 3 * n * m, R->wV = R->d1e + 3 * n * m, R->vV = R->wV + F * 3 * n;
    R->d1V = R->vV + F * 3 * n, R->s = R->d1V + 3, R->T = R->s + 3 * n;
}

/* The jets at configuration b of B: A = F_c (n x m), dA[j][i][K] = d_j d_i c_K (n n m),
   from the placements H (F x B x 4 x 4) and Jacobians J (F x B x 6 x n). */
static void robot_jets(robot_point *R, int B, int b, const double *H, const double *J,
                       const double *axis, double *A, double *dA)
{
    const int n = R->n, m = R->m;
    for (int f = 0; f < R->F; f++) {
        const double *h = H + ((int64_t)f * B + b) * 16, *jac = J + ((int64_t)f * B + b) * 6 * n;
        const double p[3] = {h[3], h[7], h[11]};
        double *w = R->w + f * 3 * n, *v = R->v + f * 3 * n;
        double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        for (int i = 0; i < n; i++) {
            double wp[3];
            for (int c = 0; c < 3; c++) w[3 * i + c] = jac[(3 + c) * n + i];
            cross3(w + 3 * i, p, wp);
            for (int c = 0; c < 3; c++) v[3 * i + c] = jac[c * n + i] - wp[c];
        }
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double *dwji = dw + 3 * (j * n + i), *dvji = dv + 3 * (j * n + i);
                if (j < i) {
                    double a[3], c2[3];
                    cross3(w + 3 * j, w + 3 * i, dwji);
                    cross3(w + 3 * j, v + 3 * i, a);
                    cross3(w + 3 * i, v + 3 * j, c2);
                    for (int c = 0; c < 3; c++) dvji[c] = a[c] - c2[c];
                } else {
                    dwji[0] = dwji[1] = dwji[2] = 0.0;
                    dvji[0] = dvji[1] = dvji[2] = 0.0;
                }
            }
    }
    for (int K = 0; K < m; K++) {
        const int f = (int)R->frame[K];
        const double *h = H + ((int64_t)f * B + b) * 16, *e = R->e + 3 * K, t = R->moves[K];
        const double *w = R->w + f * 3 * n, *v = R->v + f * 3 * n;
        const double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        double *x = R->x + 3 * K, *d1 = R->d1 + 3 * n * K, *u = R->u + 3 * n * K;
        double *Z = R->Z + 3 * n * K, *xu = R->xu + 3 * n * K, *d1e = R->d1e + 3 * n * K;
        double y[3];
        for (int c = 0; c < 3; c++)
            x[c] = t * h[4 * c + 3] + h[4 * c] * axis[3 * K] + h[4 * c + 1] * axis[3 * K + 1]
                   + h[4 * c + 2] * axis[3 * K + 2];
        cross3(x, e, y);
        for (int i = 0; i < n; i++) {
            double a[3];
            cross3(w + 3 * i, x, d1 + 3 * i);
            for (int c = 0; c < 3; c++) d1[3 * i + c] += t * v[3 * i + c];
            cross3(e, w + 3 * i, u + 3 * i);
            cross3(w + 3 * i, y, Z + 3 * i);
            cross3(v + 3 * i, e, a);
            for (int c = 0; c < 3; c++) Z[3 * i + c] += t * a[c];
            cross3(x, u + 3 * i, xu + 3 * i);
            cross3(d1 + 3 * i, e, d1e + 3 * i);
            A[i * m + K] = dot3(e, d1 + 3 * i);
        }
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                dA[(j * n + i) * m + K] = dot3(dw + 3 * (j * n + i), y)
                                          + t * dot3(dv + 3 * (j * n + i), e)
                                          + dot3(d1 + 3 * j, u + 3 * i);
    }
}

/* T[j][i][K] = sum_k V_k d_k d_j d_i c_K (n x n x m; robots.twists.ThirdAlong):
   [dwV_j . Z_i - t dvV_j . u_i - (dwV_i . Z_j - t dvV_i . u_j)] (j < i) + dw_ji . (d1V x e)
   + dwV_i . (d1_j x e) + dwV_j . (x x u_i) + t dvV_j . u_i + w_j . (d1V x u_i),
   with dwV_i = sum_k V_k dw_ki, dvV_i = sum_k V_k dv_ki, d1V = sum_k V_k d1_k. */
static void robot_third(const robot_point *R, const double *V, double *T)
{
    const int n = R->n, m = R->m;
    for (int f = 0; f < R->F; f++) {
        const double *dw = R->dw + f * 3 * n * n, *dv = R->dv + f * 3 * n * n;
        double *wV = R->wV + f * 3 * n, *vV = R->vV + f * 3 * n;
        for (int i = 0; i < n; i++)
            for (int c = 0; c < 3; c++) {
                double a = 0.0, b = 0.0;
                for (int k = 0; k < n; k++) {
                    a += V[k] * dw[3 * (k * n + i) + c];
                    b += V[k] * dv[3 * (k * n + i) + c];
                }
                wV[3 * i + c] = a, vV[3 * i + c] = b;
            }
    }
    for (int K = 0; K < m; K++) {
        const int f = (int)R->frame[K];
        const double *e = R->e + 3 * K, t = R->moves[K];
        const double *w = R->w + f * 3 * n, *dw = R->dw + f * 3 * n * n;
        const double *wV = R->wV + f * 3 * n, *vV = R->vV + f * 3 * n;
        const double *d1 = R->d1 + 3 * n * K, *u = R->u + 3 * n * K, *Z = R->Z + 3 * n * K;
        const double *xu = R->xu + 3 * n * K, *d1e = R->d1e + 3 * n * K;
        double *d1V = R->d1V, *s = R->s, c1[3];
        for (int c = 0; c < 3; c++) {
            double a = 0.0;
            for (int k = 0; k < n; k++) a += V[k] * d1[3 * k + c];
            d1V[c] = a;
        }
        cross3(d1V, e, c1);
        for (int i = 0; i < n; i++) cross3(d1V, u + 3 * i, s + 3 * i);
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double r = dot3(dw + 3 * (j * n + i), c1) + dot3(wV + 3 * i, d1e + 3 * j)
                           + dot3(wV + 3 * j, xu + 3 * i) + t * dot3(vV + 3 * j, u + 3 * i)
                           + dot3(w + 3 * j, s + 3 * i);
                if (j < i)
                    r += dot3(wV + 3 * j, Z + 3 * i) - t * dot3(vV + 3 * j, u + 3 * i)
                         - dot3(wV + 3 * i, Z + 3 * j) + t * dot3(vV + 3 * i, u + 3 * j);
                T[(j * n + i) * m + K] = r;
            }
    }
}

/* DD_s = T_p[s] and Hzz[v][s] = sum_K T_z[v][s][K] w_K (every joint active: r = n). */
static void along_robot(const void *ctx, int n, int m, int r, const int64_t *act,
                        const double *pp, const double *z, const double *w, double *DD,
                        double *Hzz)
{
    const robot_point *R = ctx;
    (void)r, (void)act;
    robot_third(R, pp, DD);
    robot_third(R, z, R->T);
    for (int v = 0; v < n; v++)
        for (int s = 0; s < n; s++) {
            double t = 0.0;
            for (int K = 0; K < m; K++) t += R->T[(v * n + s) * m + K] * w[K];
            Hzz[v * n + s] = t;
        }
}

int ms_robot_terms(int M, int n, int m, int F, const int64_t *act, const int64_t *frame,
                   const double *moves, const double *e, const double *axis, double k,
                   int second, const double *H, const double *J, const double *p,
                   const double *a, double *Gout, double *bR, double *Rx, double *Rp,
                   double *cUout, double *work)
{
    robot_point R;
    const int nm = n * m;
    double *A = work, *dA = A + nm, *along = dA + n * nm;
    double *scratch = along + robot_scratch(n, m, F);
    robot_layout(&R, n, m, F, frame, moves, e, along);
    for (int pt = 0; pt < M; pt++) {
        robot_jets(&R, M, pt, H, J, axis, A, dA);
        projector_point(n, m, n, act, A, dA, k, second, p + pt * n, second ? a + pt * n : 0,
                        Gout + pt * n * n, bR + pt * n, Rx + pt * n * n, Rp + pt * n * n,
                        cUout + pt * n * n, scratch, along_robot, &R);
    }
    return 0;
}

int ms_robot_projected(int M, int n, int m, int F, const int64_t *act, const int64_t *frame,
                       const double *moves, const double *e, const double *axis, int first,
                       const double *H, const double *J, const double *uin, double *Pout,
                       double *fout, double *fxout, double *work)
{
    robot_point R;
    const int nm = n * m;
    double *A = work, *dA = A + nm, *along = dA + n * nm;
    double *scratch = along + robot_scratch(n, m, F);
    robot_layout(&R, n, m, F, frame, moves, e, along);
    for (int pt = 0; pt < M; pt++) {
        robot_jets(&R, M, pt, H, J, axis, A, dA);
        projected_point(n, m, n, act, A, dA, first, uin + pt * n, Pout + pt * n * n,
                        fout + pt * n, fxout + pt * n * n, scratch);
    }
    return 0;
}

/* The obstacle barrier beta = 1 + sum c / g^power over obstacle-frame pairs, and its first
   and second derivatives (robots.obstacles.barrier): per pair its frame, its kind (0 a sphere:
   params centre, 1 / (radius + margin)^2; 1 a box: params middle, 1 / (half + margin)) and
   g, grad g, hess g of the frame's origin p; dg = grad . J_v, ddg = J_v^T hess J_v +
   grad . H_v with grad . d_a d_b p = dw_ab . (p x grad) + dv_ab . grad + d_a p . (grad x w_b)
   from the twists.  NaN where a frame is inside (g <= 0). */
int ms_robot_barrier(int M, int n, int pairs, const int64_t *pframe, const int64_t *kind,
                     const double *params, double c, double power, double box_power,
                     int F, const double *H, const double *J, double *bout, double *dbout,
                     double *ddbout, double *work)
{
    double *w = work, *v = w + 3 * n, *dg = v + 3 * n, *ddg = dg + n;
    for (int pt = 0; pt < M; pt++) {
        double *db = dbout + pt * n, *ddb = ddbout + pt * n * n;
        double b = 1.0;
        memset(db, 0, sizeof(double) * n);
        memset(ddb, 0, sizeof(double) * n * n);
        for (int o = 0; o < pairs; o++) {
            const int f = (int)pframe[o];
            const double *h = H + ((int64_t)f * M + pt) * 16;
            const double *jac = J + ((int64_t)f * M + pt) * 6 * n, *q = params + 6 * o;
            const double p[3] = {h[3], h[7], h[11]};
            double g, grad[3], hess[3], pg[3];  /* hess is diagonal for both kinds */
            if (kind[o] == 0) {
                g = -1.0;
                for (int a = 0; a < 3; a++) {
                    const double r = p[a] - q[a];
                    g += r * r * q[3];
                    grad[a] = 2.0 * r * q[3];
                    hess[a] = 2.0 * q[3];
                }
            } else {
                g = -1.0;
                for (int a = 0; a < 3; a++) {
                    const double z = (p[a] - q[a]) * q[3 + a];
                    g += pow(z, box_power) / 3.0;
                    grad[a] = box_power * pow(z, box_power - 1.0) * q[3 + a] / 3.0;
                    hess[a] = box_power * (box_power - 1.0) * pow(z, box_power - 2.0)
                              * q[3 + a] * q[3 + a] / 3.0;
                }
            }
            for (int i = 0; i < n; i++) {
                double wp[3];
                for (int a = 0; a < 3; a++) w[3 * i + a] = jac[(3 + a) * n + i];
                cross3(w + 3 * i, p, wp);
                for (int a = 0; a < 3; a++) v[3 * i + a] = jac[a * n + i] - wp[a];
                dg[i] = 0.0;
                for (int a = 0; a < 3; a++) dg[i] += grad[a] * jac[a * n + i];
            }
            cross3(p, grad, pg);
            for (int i = 0; i < n; i++)
                for (int j = 0; j < n; j++) {
                    double t = 0.0, gw[3];
                    for (int a = 0; a < 3; a++) t += jac[a * n + i] * hess[a] * jac[a * n + j];
                    cross3(grad, w + 3 * j, gw);
                    for (int a = 0; a < 3; a++) t += jac[a * n + i] * gw[a];
                    if (i < j) {
                        double dw[3], x1[3], x2[3];
                        cross3(w + 3 * i, w + 3 * j, dw);
                        cross3(w + 3 * i, v + 3 * j, x1);
                        cross3(w + 3 * j, v + 3 * i, x2);
                        t += dot3(dw, pg);
                        for (int a = 0; a < 3; a++) t += (x1[a] - x2[a]) * grad[a];
                    }
                    ddg[i * n + j] = t;
                }
            const double gp = g > 0 ? g : NAN;
            const double c1 = power * c / pow(gp, power + 1.0);
            const double c2 = power * (power + 1.0) * c / pow(gp, power + 2.0);
            b += c / pow(gp, power);
            for (int i = 0; i < n; i++) {
                db[i] -= c1 * dg[i];
                for (int j = 0; j < n; j++)
                    ddb[i * n + j] += c2 * dg[i] * dg[j] - c1 * ddg[i * n + j];
            }
        }
        bout[pt] = b;
    }
    return 0;
}

int64_t ms_robot_scratch(int n, int m, int F)
{
    const int r = n;
    return (int64_t)n * m * (1 + n) + robot_scratch(n, m, F) + 2 * m * m + 3 * n * m
           + 2 * n * n + 5 * m + 7 * n + 5 * r * n + 4 * r * m + r * n * m + r * r;
}
"""


class NativeRobot:
    """The projector form's terms (:meth:`terms`, as :class:`native.NativeProjector`'s), the
    projected system (:meth:`projected`) and the obstacle barrier (:meth:`barrier`) of a
    robot's tasks, in C.  The frames' placements of the last configurations asked for are
    kept: the barrier at the points just linearised costs no Pinocchio call."""

    def __init__(self, lib: ctypes.CDLL, kinematics: Any, frame_names: tuple[str, ...],
                 groups: list, obstacles: tuple = (), barrier: tuple[float, float] = (0, 0)
                 ) -> None:
        from motionsketch_cli.spec.obstacles import BOX_POWER

        # the tasks' frames first, then the obstacles' others
        self.kinematics = kinematics
        self.frame_names = tuple(dict.fromkeys((*frame_names, *(
            f for o in obstacles for f in o.frames))))
        n = self.n = len(kinematics.joint_names)
        self.active = np.arange(n)
        m = self.m = sum(len(g.which) for g in groups)
        frame, moves = np.zeros(m, dtype=np.int64), np.zeros(m)
        e, axis = np.zeros((m, 3)), np.zeros((m, 3))
        for group in groups:
            frame[group.which] = self.frame_names.index(group.frame)
            moves[group.which], e[group.which], axis[group.which] = (group.moves, group.e,
                                                                     group.axis)
        self._keep = (self.active.astype(np.int64), frame, moves, np.ascontiguousarray(e),
                      np.ascontiguousarray(axis))
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        F = len(self.frame_names)
        size = lib.ms_robot_scratch
        size.argtypes, size.restype = [INT] * 3, ctypes.c_int64
        work = int(size(n, m, F))
        # layout: p, a | G, R (or b), Rx, Rp, (d_r G) p (the outputs, contiguous) | scratch
        self._arena = Arena(lambda M: 2 * M * n + 3 * M * n * n + M * n * n + M * n + work)
        self._call = lib.ms_robot_terms
        self._call.argtypes = [INT] * 4 + [PTR] * 5 + [ctypes.c_double, INT] + [PTR] * 10
        self._call.restype = INT
        # the projected system: u | P, f, f_x (the outputs, contiguous) | scratch
        self._system = Arena(lambda M: M * n + 2 * M * n * n + M * n + work)
        self._projected = lib.ms_robot_projected
        self._projected.argtypes = [INT] * 4 + [PTR] * 5 + [INT] + [PTR] * 7
        self._projected.restype = INT
        # the barrier: per obstacle and frame its kind and parameters
        pairs = [(o, f) for o in obstacles for f in o.frames]
        params = np.zeros((len(pairs), 6))
        for row, (o, _) in zip(params, pairs, strict=True):
            if o.type == "box":
                row[:3] = (o.lower + o.upper) / 2
                row[3:] = 1.0 / ((o.upper - o.lower) / 2 + o.margin)
            else:
                row[:3], row[3] = o.center, 1.0 / (o.radius + o.margin) ** 2
        self.has_barrier = bool(pairs) and barrier[0] > 0
        self._pairs = (np.array([self.frame_names.index(f) for _, f in pairs], dtype=np.int64),
                       np.array([o.type == "box" for o, _ in pairs], dtype=np.int64), params)
        self._pair_addresses = tuple(a.ctypes.data for a in self._pairs)
        self._barrier_args = (float(barrier[0]), float(barrier[1]), float(BOX_POWER))
        self._beta = Arena(lambda M: M + 2 * M * n + M * n * n + 6 * n + n * n)
        self._barrier = lib.ms_robot_barrier
        self._barrier.argtypes = ([INT] * 3 + [PTR] * 3 + [ctypes.c_double] * 3 + [INT]
                                  + [PTR] * 6)
        self._barrier.restype = INT
        self._last: tuple = (None, None)
        self._last_lock = threading.Lock()

    def _placements(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frames' placements and Jacobians at x (M, n), kept for the next call."""
        x = np.ascontiguousarray(x, dtype=float)
        key = (x.shape, x.tobytes())
        with self._last_lock:
            if self._last[0] == key:
                return self._last[1]
        H, J = self.kinematics.placements(x, self.frame_names)
        found = np.ascontiguousarray(H), np.ascontiguousarray(J)
        with self._last_lock:
            self._last = (key, found)
        return found

    def barrier(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta, dbeta, ddbeta) at x (M, n), as :func:`robots.obstacles.barrier`'s."""
        H, J = self._placements(x)
        M, n = np.shape(x)
        with self._beta.lock:
            block, at = self._beta.block(M)
            db, ddb = at + 8 * M, at + 8 * (M + M * n)
            self._barrier(M, n, len(self._pairs[0]), *self._pair_addresses,
                          *self._barrier_args, len(self.frame_names), H.ctypes.data,
                          J.ctypes.data, at, db, ddb, at + 8 * (M + M * n + M * n * n))
            out = block[:M + M * n + M * n * n].copy()
        return out[:M], out[M:M + M * n].reshape(M, n), out[M + M * n:].reshape(M, n, n)

    def terms(self, x: np.ndarray, p: np.ndarray, a: np.ndarray | None, k: float
              ) -> tuple[np.ndarray, ...]:
        """(G, b) without ``a``; (G, R, R_x, R_p, (d_r G) p) with it."""
        H, J = self._placements(x)
        second = a is not None
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._arena.lock:
            block, at = self._arena.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (p, a if second else p)
            G, bR = at + 16 * mn, at + 8 * (2 * mn + mnn)
            Rx, Rp, cU = (at + 8 * (3 * mn + mnn), at + 8 * (3 * mn + 2 * mnn),
                          at + 8 * (3 * mn + 3 * mnn))
            self._call(M, n, self.m, len(self.frame_names), *self._addresses, float(k),
                       int(second), H.ctypes.data, J.ctypes.data, at, at + 8 * mn, G, bR, Rx,
                       Rp, cU, at + 8 * (3 * mn + 4 * mnn))
            out = block[2 * mn:(3 * mn + 4 * mnn) if second else 3 * mn + mnn].copy()
        return projector_outputs(out, M, n, n, second)

    def projected(self, x: np.ndarray, u: np.ndarray, first: bool) -> tuple[np.ndarray, ...]:
        """(P, P u) and with ``first`` also d(P u)/dx (:meth:`native.NativeProjector.
        projected`)."""
        H, J = self._placements(x)
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._system.lock:
            block, at = self._system.block(M)
            block[:mn].reshape(M, n)[...] = u
            self._projected(M, n, self.m, len(self.frame_names), *self._addresses,
                            int(first), H.ctypes.data, J.ctypes.data, at, at + 8 * mn,
                            at + 8 * (mn + mnn), at + 8 * (2 * mn + mnn),
                            at + 8 * (2 * mn + 2 * mnn))
            out = block[mn:2 * mn + (2 * mnn if first else mnn)].copy()
        return projected_outputs(out, M, n, first)


def native_robot(model: Any) -> NativeRobot | None:
    """The robot model's native code, or None (native code off, no library, no tasks)."""
    if not native.enabled() or not model.equations:
        return None
    lib = library(_ROBOT)
    return None if lib is None else NativeRobot(
        lib, model.kinematics, model.frame_names, model.task_groups, model.obstacles,
        model.barrier_parameters)
