/* The nearest point of a triangle mesh to a point (backends.pinocchio.meshdistance, whose
   module docstring has the mathematics), for the exact-distance barrier
   (distance_native.c's kind 5).

   A mesh is P leaves' hierarchy and T triangles, as one array of doubles M:

     M = [box[6 (2 P - 1)] | triangle[30 T]]

   box i the lower and upper corners of node i (heap order: children 2 i + 1, 2 i + 2; the
   leaves from P - 1, leaf j holding triangles LEAF j .. LEAF j + LEAF - 1 that exist; an
   empty leaf's box is inverted, +inf below -inf); triangle t its corners a, b, c, then the
   pseudonormals of its face, its edges ab, bc, ca and its corners a, b, c. */

#define MESH_LEAF 8
#define MESH_STACK 128

static inline double mesh_dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* The squared distance from y to the box lo, hi (inf for an inverted one). */
static inline double box_gap2(const double *box, const double *y)
{
    double out = 0;
    for (int i = 0; i < 3; i++) {
        const double below = box[i] - y[i], above = y[i] - box[3 + i];
        const double gap = below > above ? below : above;
        if (gap > 0)
            out += gap * gap;
    }
    return out;
}

/* The nearest point c of triangle a, b, c to p and its region (0 the face, 1 2 3 the corners
   a b c, 4 5 6 the edges ab bc ca): Ericson's tests, in meshdistance.nearest_points' order. */
static int triangle_nearest(const double *tri, const double *p, double *out)
{
    const double *a = tri, *b = tri + 3, *c = tri + 6;
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int i = 0; i < 3; i++)
        ab[i] = b[i] - a[i], ac[i] = c[i] - a[i], ap[i] = p[i] - a[i], bp[i] = p[i] - b[i],
        cp[i] = p[i] - c[i];
    const double d1 = mesh_dot(ab, ap), d2 = mesh_dot(ac, ap);
    if (d1 <= 0 && d2 <= 0) {
        out[0] = a[0], out[1] = a[1], out[2] = a[2];
        return 1;
    }
    const double d3 = mesh_dot(ab, bp), d4 = mesh_dot(ac, bp);
    if (d3 >= 0 && d4 <= d3) {
        out[0] = b[0], out[1] = b[1], out[2] = b[2];
        return 2;
    }
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        const double v = d1 / (d1 - d3);
        out[0] = a[0] + v * ab[0], out[1] = a[1] + v * ab[1], out[2] = a[2] + v * ab[2];
        return 4;
    }
    const double d5 = mesh_dot(ab, cp), d6 = mesh_dot(ac, cp);
    if (d6 >= 0 && d5 <= d6) {
        out[0] = c[0], out[1] = c[1], out[2] = c[2];
        return 3;
    }
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        const double w = d2 / (d2 - d6);
        out[0] = a[0] + w * ac[0], out[1] = a[1] + w * ac[1], out[2] = a[2] + w * ac[2];
        return 6;
    }
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
        const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int i = 0; i < 3; i++)
            out[i] = b[i] + w * (c[i] - b[i]);
        return 5;
    }
    const double inv = 1.0 / (va + vb + vc), v = vb * inv, w = vc * inv;
    for (int i = 0; i < 3; i++)
        out[i] = a[i] + ab[i] * v + ac[i] * w;
    return 0;
}

/* The nearest point near (3) of the mesh M (P leaves, T triangles) to y within a squared
   distance limit2: its squared distance (limit2 where none is nearer, then *tri = -1), its
   triangle and region. */
static double mesh_nearest(const double *M, int64_t P, int64_t T, const double *y,
                           double limit2, double *near, int64_t *tri, int *region)
{
    const double *tris = M + 6 * (2 * P - 1);
    int64_t stack[MESH_STACK];
    int top = 0;
    double best = limit2;
    *tri = -1, *region = 0;
    stack[top++] = 0;
    while (top) {
        const int64_t node = stack[--top];
        if (box_gap2(M + 6 * node, y) >= best)
            continue;
        if (node >= P - 1) {
            const int64_t lo = MESH_LEAF * (node - (P - 1));
            const int64_t hi = lo + MESH_LEAF < T ? lo + MESH_LEAF : T;
            for (int64_t t = lo; t < hi; t++) {
                double c[3];
                const int r = triangle_nearest(tris + 30 * t, y, c);
                const double g[3] = {y[0] - c[0], y[1] - c[1], y[2] - c[2]};
                const double d2 = mesh_dot(g, g);
                if (d2 < best)
                    best = d2, *tri = t, *region = r, near[0] = c[0], near[1] = c[1],
                    near[2] = c[2];
            }
            continue;
        }
        const int64_t left = 2 * node + 1, right = left + 1;
        const double gl = box_gap2(M + 6 * left, y), gr = box_gap2(M + 6 * right, y);
        /* the farther child below the nearer: the nearer is searched first */
        if (gl <= gr) {
            if (gr < best)
                stack[top++] = right;
            if (gl < best)
                stack[top++] = left;
        } else {
            if (gl < best)
                stack[top++] = left;
            if (gr < best)
                stack[top++] = right;
        }
    }
    return best;
}

/* The mesh's hold on y for the barrier: 0 where y is inside a closed mesh or on it, 1 where
   no point is within ``limit`` (the term adds nothing), else 2 with dist = |y - c|, u =
   (y - c) / dist and the region's Hessian part: *kind 0 (none: the face), 1 (an edge e:
   (I - e e^T) / dist) or 2 (a corner: I / dist), each less u u^T / dist (meshdistance.py).
   A closed mesh's point inside its box is searched without a limit (its side needs the
   nearest triangle). */
static int mesh_hold(const double *M, int64_t P, int64_t T, int closed, const double *y,
                     double limit, double *dist, double *u, double *e, int *kind)
{
    const double *root = M;
    const int boxed = closed && y[0] >= root[0] && y[0] <= root[3] && y[1] >= root[1]
                      && y[1] <= root[4] && y[2] >= root[2] && y[2] <= root[5];
    const double limit2 = boxed ? INFINITY : limit * limit;
    double c[3];
    int64_t t;
    int region;
    const double d2 = mesh_nearest(M, P, T, y, limit2, c, &t, &region);
    if (t < 0)
        return boxed ? 0 : 1;
    const double *tri = M + 6 * (2 * P - 1) + 30 * t;
    const double g[3] = {y[0] - c[0], y[1] - c[1], y[2] - c[2]};
    if (closed) {
        static const int at[7] = {9, 21, 24, 27, 12, 15, 18};
        if (!(mesh_dot(g, tri + at[region]) > 0))
            return 0;
    }
    if (d2 >= limit * limit)
        return 1;
    *dist = sqrt(d2);
    u[0] = g[0] / *dist, u[1] = g[1] / *dist, u[2] = g[2] / *dist;
    *kind = region == 0 ? 0 : (region >= 4 ? 1 : 2);
    if (*kind == 1) {
        static const int from[3] = {0, 3, 6}, to[3] = {3, 6, 0};
        const double *p0 = tri + from[region - 4], *p1 = tri + to[region - 4];
        const double v[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
        const double size = sqrt(mesh_dot(v, v));
        e[0] = v[0] / size, e[1] = v[1] / size, e[2] = v[2] / size;
    }
    return 2;
}
