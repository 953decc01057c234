/* A robot's collision check (backends.pinocchio.checker): its forward kinematics from the
   reduced Pinocchio model's numbers, its frames' (collision spheres') world positions, their
   exact signed distances to the world's shapes and the gaps of the self-collision pairs,
   with bounds that skip a group of them where none can decide the answer.

   The model comes as two arrays, read by checker_open: I (int64) and D (double),

     I = [nq, J, F, S, G, E, H, K | parent[J], idx_q[J], type[J] | joint[F] | kind[S] |
          shape[G], gjoint[G], gstart[G + 1] | frame[E] | ja[H], jb[H], hstart[H + 1] |
          a[K], b[K]]
     D = [axis[3 J], R[9 J], t[3 J], jc[3 J] | local[3 F] | param[16 S], sc[3 S], sr[S] |
          greach[G] | margin[E] | hreach[H] | radii[K]]

   Joints: J of them (0 the universe), each placed by (R, t) in its parent's frame
   (Pinocchio's jointPlacements, R row-major) and moving by M_j(q): type 0 a rotation by q
   about its unit axis (Rodrigues), 1 a translation by q along it;
   oMi[j] = oMi[parent[j]] * (R, t) * M_j(q[idx_q[j]]).
   Frames: F points ``local`` of their joints, p_f = oMi[joint].R local + oMi[joint].t.
   World: S shapes of kind and numbers (param, not inflated); E entries (frame, margin m),
   the distance d_m(p_f) to the shape inflated by m, as spec.obstacles computes it:

     0 sphere     c, r:               |y - c| - (r + m)
     1 box        lower, upper:       box(y; lower - m, upper + m)
     2 turned box c, R (row-major), h: box(R^T (y - c); -(h + m), h + m)
     3 cylinder   c, e, r, H:         with t = e.(y - c), a = sqrt(max(|y - c|^2 - t^2, 0))
                                      - (r + m), b = |t| - (H + m): hypot(max(a, 0),
                                      max(b, 0)) + min(max(a, b), 0)
     4 capsule    c, e, L, r:         |y - c - clip(t, -L, L) e| - (r + m)

   box(z; lo, hi) = |max(lo - z, z - hi, 0)| where some entry is positive (outside), else
   -min_i min(z_i - lo_i, hi_i - z_i).  Self: K pairs of frames (a, b), the gap
   |p_a - p_b| - radii.

   Groups: the entries of one shape on one joint (G of them, entries gstart[g] ..) and the
   pairs of one pair of joints (H, pairs hstart[h] ..), each with a lower bound of its
   values from its joints' centres jc (local coordinates, one per joint) and a reach.  d_m
   is 1-Lipschitz, d_m >= d_0 - kappa m (the shape inflated by m lies within kappa m of it:
   kappa 1, sqrt 2 for a cylinder, sqrt 3 for a box) and d_0(y) >= |y - sc| - sr (sc, sr
   the shape's bounding ball), so with greach = max (|local_f - jc| + kappa m) every entry
   is >= |jc - sc| - sr - greach, the group's bound; a pair's gap is >= |jc_a - jc_b| -
   hreach, hreach = max (|local_a - jc_a| + |local_b - jc_b| + radii).  A group whose bound
   exceeds what could change the answer (the least found so far, or the margin asked) by
   SLACK is skipped, as is a world group whose second bound d_0(jc) - greach does: the
   clearance stays the exact least, validity the same.  (A negative margin makes its
   group's reach +inf: never skipped.)  The clearance of a configuration is the least of
   all (+inf where there is nothing to check, NaN where q is not finite). */

/* What a bound must exceed the answer's threshold by to skip its group: far above the
   rounding of distances in metres. */
#define SLACK 1e-9

typedef struct {
    int64_t nq, J, F, S, G, E, H, K;
    const int64_t *parent, *idx_q, *type, *joint, *kind, *shape, *gjoint, *gstart, *frame;
    const int64_t *ja, *jb, *hstart, *a, *b;
    const double *axis, *R, *t, *jc, *local, *param, *sc, *sr, *greach, *margin, *hreach;
    const double *radii;
    /* scratch: the joints' world placements and centres, the frames' positions, the
       groups' bounds */
    double *oR, *ot, *cw, *p, *bound;
} checker;

/* Doubles of scratch a check needs beside what it is handed: 15 J + 3 F + G + H. */
int64_t ms_checker_scratch(const int64_t *I)
{
    return 15 * I[1] + 3 * I[2] + I[4] + I[6];
}

static void checker_open(checker *C, const int64_t *I, const double *D, double *work)
{
    C->nq = I[0], C->J = I[1], C->F = I[2], C->S = I[3], C->G = I[4], C->E = I[5];
    C->H = I[6], C->K = I[7];
    const int64_t *i = I + 8;
    C->parent = i, C->idx_q = i + C->J, C->type = i + 2 * C->J, i += 3 * C->J;
    C->joint = i, i += C->F;
    C->kind = i, i += C->S;
    C->shape = i, C->gjoint = i + C->G, C->gstart = i + 2 * C->G, i += 3 * C->G + 1;
    C->frame = i, i += C->E;
    C->ja = i, C->jb = i + C->H, C->hstart = i + 2 * C->H, i += 3 * C->H + 1;
    C->a = i, C->b = i + C->K;
    C->axis = D, C->R = D + 3 * C->J, C->t = D + 12 * C->J, C->jc = D + 15 * C->J;
    D += 18 * C->J;
    C->local = D, D += 3 * C->F;
    C->param = D, C->sc = D + 16 * C->S, C->sr = D + 19 * C->S, D += 20 * C->S;
    C->greach = D, D += C->G;
    C->margin = D, D += C->E;
    C->hreach = D, D += C->H;
    C->radii = D;
    C->oR = work, C->ot = work + 9 * C->J, C->cw = work + 12 * C->J;
    C->p = work + 15 * C->J, C->bound = C->p + 3 * C->F;
}

/* The joints' world placements and the frames' positions at q; 0 where q is not finite. */
static int checker_place(checker *C, const double *q)
{
    if (!place_joints(C->J, C->nq, C->parent, C->type, C->idx_q, C->axis, C->R, C->t, q, C->oR,
                      C->ot))
        return 0;
    for (int64_t j = 0; j < C->J; j++)
        affine3(C->oR + 9 * j, C->jc + 3 * j, C->ot + 3 * j, C->cw + 3 * j);
    for (int64_t f = 0; f < C->F; f++)
        affine3(C->oR + 9 * C->joint[f], C->local + 3 * f, C->ot + 3 * C->joint[f],
                C->p + 3 * f);
    return 1;
}

static double box_distance(const double *z, const double *lo, const double *hi)
{
    double out2 = 0, inside = INFINITY;
    int outside = 0;
    for (int i = 0; i < 3; i++) {
        const double below = lo[i] - z[i], above = z[i] - hi[i];
        const double o = below > above ? below : above;
        if (o > 0)
            outside = 1, out2 += o * o;
        const double m = -below < -above ? -below : -above;
        if (m < inside)
            inside = m;
    }
    return outside ? sqrt(out2) : -inside;
}

/* d_m(y): the signed distance of the point y to the shape of kind k and numbers w (the
   header) grown by m: the shape plus a ball of radius m, d_0(y) - m (rounded edges). */
static double shape_distance(int64_t k, const double *w, double m, const double *y)
{
    const double r[3] = {y[0] - w[0], y[1] - w[1], y[2] - w[2]};
    switch (k) {
    case 0:
        return sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) - (w[3] + m);
    case 1:
        return box_distance(y, w, w + 3) - m;
    case 2: {
        const double *R = w + 3, hi[3] = {w[12], w[13], w[14]};
        const double lo[3] = {-hi[0], -hi[1], -hi[2]};
        double z[3];
        for (int c = 0; c < 3; c++)
            z[c] = r[0] * R[c] + r[1] * R[3 + c] + r[2] * R[6 + c];
        return box_distance(z, lo, hi) - m;
    }
    case 3: {
        const double *e = w + 3, t = r[0] * e[0] + r[1] * e[1] + r[2] * e[2];
        const double s = r[0] * r[0] + r[1] * r[1] + r[2] * r[2] - t * t;
        const double a = sqrt(s > 0 ? s : 0) - w[6], b = fabs(t) - w[7];
        const double ap = a > 0 ? a : 0, bp = b > 0 ? b : 0, ab = a > b ? a : b;
        return hypot(ap, bp) + (ab < 0 ? ab : 0) - m;
    }
    default: {
        const double *e = w + 3, t = r[0] * e[0] + r[1] * e[1] + r[2] * e[2];
        const double c = t < -w[6] ? -w[6] : (t > w[6] ? w[6] : t);
        const double d[3] = {r[0] - c * e[0], r[1] - c * e[1], r[2] - c * e[2]};
        return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) - (w[7] + m);
    }
    }
}

static double norm3(const double *d)
{
    return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

/* The groups' (first) lower bounds (the header) at the placed configuration; the index of
   the lowest (G + H where there is no group). */
static int64_t checker_bounds(const checker *C)
{
    int64_t lowest = C->G + C->H;
    double low = INFINITY;
    for (int64_t g = 0; g < C->G; g++) {
        const double *x = C->cw + 3 * C->gjoint[g], *y = C->sc + 3 * C->shape[g];
        const double d[3] = {x[0] - y[0], x[1] - y[1], x[2] - y[2]};
        C->bound[g] = norm3(d) - (C->sr[C->shape[g]] + C->greach[g]);
    }
    for (int64_t h = 0; h < C->H; h++) {
        const double *x = C->cw + 3 * C->ja[h], *y = C->cw + 3 * C->jb[h];
        const double d[3] = {x[0] - y[0], x[1] - y[1], x[2] - y[2]};
        C->bound[C->G + h] = norm3(d) - C->hreach[h];
    }
    for (int64_t g = 0; g < C->G + C->H; g++)
        if (C->bound[g] < low)
            low = C->bound[g], lowest = g;
    return lowest;
}

/* The least value of group g (world groups first, then the pairs'), or the first <= stop;
   where it is below least, *which is its entry (i < E) or pair (E + k). */
static double checker_group(const checker *C, int64_t g, double least, double stop,
                            int64_t *which)
{
    if (g < C->G) {
        const int64_t s = C->shape[g], k = C->kind[s];
        const double *w = C->param + 16 * s;
        for (int64_t i = C->gstart[g]; i < C->gstart[g + 1]; i++) {
            const double d = shape_distance(k, w, C->margin[i], C->p + 3 * C->frame[i]);
            if (d < least) {
                least = d, *which = i;
                if (least <= stop)
                    return least;
            }
        }
        return least;
    }
    const int64_t h = g - C->G;
    for (int64_t k = C->hstart[h]; k < C->hstart[h + 1]; k++) {
        const double *pa = C->p + 3 * C->a[k], *pb = C->p + 3 * C->b[k];
        const double d[3] = {pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]};
        const double gap = norm3(d) - C->radii[k];
        if (gap < least) {
            least = gap, *which = C->E + k;
            if (least <= stop)
                return least;
        }
    }
    return least;
}

/* The least clearance of the placed configuration: the group of the lowest bound first,
   then every group whose bounds do not exceed the least so far by SLACK. */
static double checker_least(const checker *C, int64_t *which)
{
    const int64_t first = checker_bounds(C);
    *which = -1;
    if (first == C->G + C->H)
        return INFINITY;
    double least = checker_group(C, first, INFINITY, -INFINITY, which);
    for (int64_t g = 0; g < C->G + C->H; g++) {
        if (g == first || C->bound[g] > least + SLACK)
            continue;
        if (g < C->G) { /* the second bound, d_0 at the joint's centre */
            const int64_t s = C->shape[g];
            const double d = shape_distance(C->kind[s], C->param + 16 * s, 0.0,
                                            C->cw + 3 * C->gjoint[g]);
            if (d - C->greach[g] > least + SLACK)
                continue;
        }
        least = checker_group(C, g, least, -INFINITY, which);
    }
    return least;
}

/* Whether the bound of the ball about x of radius reach to the point y exceeds cut by
   SLACK, |x - y| - reach > cut + SLACK, without the square root. */
static int ball_clear(const double *x, const double *y, double reach, double cut)
{
    const double d[3] = {x[0] - y[0], x[1] - y[1], x[2] - y[2]};
    const double T = reach + cut + SLACK;
    return T < 0 || d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > T * T;
}

/* Whether every value of the placed configuration exceeds margin (the groups in their
   order, the first value <= margin ending the check). */
static int checker_clear(const checker *C, double margin)
{
    int64_t unused;
    for (int64_t h = 0; h < C->H; h++)
        if (!ball_clear(C->cw + 3 * C->ja[h], C->cw + 3 * C->jb[h], C->hreach[h], margin)
            && checker_group(C, C->G + h, INFINITY, margin, &unused) <= margin)
            return 0;
    for (int64_t g = 0; g < C->G; g++) {
        const int64_t s = C->shape[g], j = C->gjoint[g];
        if (ball_clear(C->cw + 3 * j, C->sc + 3 * s, C->sr[s] + C->greach[g], margin)
            || shape_distance(C->kind[s], C->param + 16 * s, 0.0, C->cw + 3 * j)
                   - C->greach[g] > margin + SLACK)
            continue;
        if (checker_group(C, g, INFINITY, margin, &unused) <= margin)
            return 0;
    }
    return 1;
}

/* out[b] = the clearance of configuration X[b] (B x nq). */
int ms_checker_clearance(const int64_t *I, const double *D, int64_t B, const double *X,
                         double *out, double *work)
{
    checker C;
    checker_open(&C, I, D, work);
    int64_t which;
    for (int64_t b = 0; b < B; b++)
        out[b] = checker_place(&C, X + b * C.nq) ? checker_least(&C, &which) : NAN;
    return 0;
}

/* out[b] = the clearance of X[b] and which[b] its entry (i < E) or pair (E + k); -1 where
   there is nothing to check or X[b] is not finite. */
int ms_checker_worst(const int64_t *I, const double *D, int64_t B, const double *X,
                     double *out, int64_t *which, double *work)
{
    checker C;
    checker_open(&C, I, D, work);
    for (int64_t b = 0; b < B; b++) {
        which[b] = -1;
        out[b] = checker_place(&C, X + b * C.nq) ? checker_least(&C, which + b) : NAN;
    }
    return 0;
}

/* out[b] = whether the clearance of X[b] exceeds margin (each stopped at its first
   distance <= margin). */
int ms_checker_valid(const int64_t *I, const double *D, int64_t B, const double *X,
                     double margin, unsigned char *out, double *work)
{
    checker C;
    checker_open(&C, I, D, work);
    for (int64_t b = 0; b < B; b++)
        out[b] = checker_place(&C, X + b * C.nq) && checker_clear(&C, margin);
    return 0;
}

/* The sample of index j of P (P a power of two >= M): round(j M / P), half up. */
static int64_t spread(int64_t j, int64_t M, int64_t P)
{
    return (2 * j * M + P) / (2 * P);
}

/* The samples of the segment from qa to qb: x_i = qa + (i / M) (qb - qa), i = 0 .. M (x_M =
   qb itself), M = max(1, ceil(|qb - qa|_2 / step)), so that consecutive samples are at most
   step apart in the 2-norm.  Checked the ends first, then in bisection order: with P the
   least power of two >= M, j = P/2, then P/4, 3P/4, then P/8, 3P/8, .. (van der Corput's
   order of 1 .. P - 1), each sample i = round(j M / P) once, at its least j (where
   round((j - 1) M / P) < i): the middle first, then the quarters, ..; stopped at the first
   invalid.  Returns -1 where every sample is valid, else the index i of the invalid one
   found (0 where an end is not finite, M + 1 where M would exceed MOTION_SAMPLES: nothing
   checked); ``x`` is nq doubles
   of scratch.  Beside the placed configurations the checks are checker_clear's. */
#define MOTION_SAMPLES 1073741824.0
int64_t ms_checker_motion(const int64_t *I, const double *D, const double *qa,
                          const double *qb, double step, double margin, double *x,
                          double *work)
{
    checker C;
    checker_open(&C, I, D, work);
    const int64_t nq = C.nq;
    double d2 = 0;
    for (int64_t i = 0; i < nq; i++)
        d2 += (qb[i] - qa[i]) * (qb[i] - qa[i]);
    const double count = ceil(sqrt(d2) / step);
    if (!isfinite(count)) /* an end is not finite */
        return 0;
    if (!(count <= MOTION_SAMPLES))
        return (int64_t)MOTION_SAMPLES + 1;
    const int64_t M = count > 1 ? (int64_t)count : 1;
    if (!(checker_place(&C, qa) && checker_clear(&C, margin)))
        return 0;
    if (!(checker_place(&C, qb) && checker_clear(&C, margin)))
        return M;
    int64_t P = 1;
    while (P < M)
        P *= 2;
    for (int64_t h = P / 2; h >= 1; h /= 2)
        for (int64_t j = h; j < P; j += 2 * h) {
            const int64_t i = spread(j, M, P);
            if (spread(j - 1, M, P) == i)
                continue; /* checked at j - 1's turn, or will be */
            const double s = (double)i / (double)M;
            for (int64_t c = 0; c < nq; c++)
                x[c] = qa[c] + s * (qb[c] - qa[c]);
            if (!(checker_place(&C, x) && checker_clear(&C, margin)))
                return i;
        }
    return -1;
}
