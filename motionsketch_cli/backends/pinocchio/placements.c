/* The joints' world placements of a reduced model (checker.c's and distance_native.c's
   forward kinematics, prepended to both, after motion3.c's products): each joint j of J,
   after its parent, at the local placement (R_j, t_j) composed with its motion -- a
   revolute joint's rotation about its axis e_j by q[idx_q[j]] (Rodrigues), a prismatic
   joint's translation R_j e_j q -- in row-major 3 x 3 rotations oR (9 J) and translations
   ot (3 J), joint 0 the world. */

/* oR, ot of the J joints at q (nq values); 0 where q is not finite. */
static int place_joints(int64_t J, int64_t nq, const int64_t *parent, const int64_t *type,
                        const int64_t *idx_q, const double *axis, const double *R,
                        const double *t, const double *q, double *oR, double *ot)
{
    for (int64_t i = 0; i < nq; i++)
        if (!isfinite(q[i]))
            return 0;
    static const double eye[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(oR, eye, sizeof eye);
    memset(ot, 0, 3 * sizeof(double));
    for (int64_t j = 1; j < J; j++) {
        const double *e = axis + 3 * j, *Rp = R + 9 * j, *tp = t + 3 * j;
        const double v = q[idx_q[j]];
        double M[9], l[3], lR[9];
        const double *pR = oR + 9 * parent[j], *pt = ot + 3 * parent[j];
        if (type[j] == 0) { /* Rodrigues: cos I + sin [e]x + (1 - cos) e e^T */
            const double c = cos(v), s = sin(v), u = 1 - c;
            M[0] = c + u * e[0] * e[0], M[1] = u * e[0] * e[1] - s * e[2];
            M[2] = u * e[0] * e[2] + s * e[1], M[3] = u * e[1] * e[0] + s * e[2];
            M[4] = c + u * e[1] * e[1], M[5] = u * e[1] * e[2] - s * e[0];
            M[6] = u * e[2] * e[0] - s * e[1], M[7] = u * e[2] * e[1] + s * e[0];
            M[8] = c + u * e[2] * e[2];
            matmul3(Rp, M, lR);
            l[0] = tp[0], l[1] = tp[1], l[2] = tp[2];
        } else { /* the local placement (Rp, tp + Rp e v) */
            const double d[3] = {e[0] * v, e[1] * v, e[2] * v};
            memcpy(lR, Rp, sizeof lR);
            affine3(Rp, d, tp, l);
        }
        matmul3(pR, lR, oR + 9 * j);
        affine3(pR, l, pt, ot + 3 * j);
    }
    return 1;
}

