/* Row-major 3 x 3 products: the placements' (placements.c) and the articulated-body
   algorithm's (aba.c). */

/* C = A B for row-major 3 x 3 matrices. */
static void matmul3(const double *A, const double *B, double *C)
{
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
}

/* y = A x + t for a row-major 3 x 3 A. */
static void affine3(const double *A, const double *x, const double *t, double *y)
{
    for (int r = 0; r < 3; r++)
        y[r] = A[3 * r] * x[0] + A[3 * r + 1] * x[1] + A[3 * r + 2] * x[2] + t[r];
}

