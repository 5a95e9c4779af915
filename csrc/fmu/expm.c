/*
 * Matrix exponential by scaling and squaring (Higham 2005): choose s with
 * ||A / 2^s||_1 <= theta_13, form the [13/13] Pade approximant r(X) = q(X)^-1 p(X) of e^X
 * for X = A / 2^s, then square s times. The approximant's coefficients come from their
 * closed form, b_k = (26 - k)! 13! / (26! k! (13 - k)!), by the ratio of consecutive terms.
 * A is first balanced by a diagonal similarity of powers of two (exact in floating point),
 * which lowers its norm, and so the number of squarings, where rows and columns differ much
 * in scale: expm(A) = D expm(D^-1 A D) D^-1. theta_13 is from Higham (2005), Table 2.3.
 */
#include "expm.h"

#include <math.h>
#include <string.h>

#define PADE_M 13
/* ||X||_1 bound for which the [13/13] approximant's backward error is below 2^-53. */
#define THETA_13 5.371920351148152

size_t isoride_expm_work(size_t n) { return 8 * n * n + 2 * n; }

/* Scale X (n x n, in place) to D^-1 X D, D = diag(d) of powers of two, until the off-diagonal
 * row and column sums of each index are within a factor of two (Parlett and Reinsch). */
static void balance(size_t n, double *X, double *d)
{
    for (size_t i = 0; i < n; i++) d[i] = 1.0;
    for (int converged = 0, sweep = 0; !converged && sweep < 100; sweep++) {
        converged = 1;
        for (size_t i = 0; i < n; i++) {
            double c = 0.0, r = 0.0;
            for (size_t j = 0; j < n; j++) {
                if (j == i) continue;
                c += fabs(X[j * n + i]);
                r += fabs(X[i * n + j]);
            }
            if (c == 0.0 || r == 0.0) continue;
            const double sum = c + r;
            double f = 1.0;
            while (c < 0.5 * r) { c *= 2.0; r *= 0.5; f *= 2.0; }
            while (c >= 2.0 * r) { c *= 0.5; r *= 2.0; f *= 0.5; }
            if (c + r < 0.95 * sum) {
                converged = 0;
                d[i] *= f;
                for (size_t j = 0; j < n; j++) { X[i * n + j] /= f; X[j * n + i] *= f; }
            }
        }
    }
}

static void matmul(size_t n, const double *A, const double *B, double *C)
{
    for (size_t i = 0; i < n; i++) {
        double *c = C + i * n;
        for (size_t j = 0; j < n; j++) c[j] = 0.0;
        for (size_t k = 0; k < n; k++) {
            const double a = A[i * n + k];
            if (a == 0.0) continue;
            const double *b = B + k * n;
            for (size_t j = 0; j < n; j++) c[j] += a * b[j];
        }
    }
}

int isoride_lu_solve(size_t n, size_t m, double *A, double *B, size_t *piv)
{
    for (size_t k = 0; k < n; k++) {
        size_t p = k;
        double big = fabs(A[k * n + k]);
        for (size_t i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > big) { big = fabs(A[i * n + k]); p = i; }
        if (!(big > 0.0)) return -1;          /* also catches NaN */
        piv[k] = p;
        if (p != k) {
            for (size_t j = 0; j < n; j++) { double t = A[k * n + j]; A[k * n + j] = A[p * n + j]; A[p * n + j] = t; }
            for (size_t j = 0; j < m; j++) { double t = B[k * m + j]; B[k * m + j] = B[p * m + j]; B[p * m + j] = t; }
        }
        const double inv = 1.0 / A[k * n + k];
        for (size_t i = k + 1; i < n; i++) {
            const double l = A[i * n + k] * inv;
            if (l == 0.0) continue;
            A[i * n + k] = l;
            for (size_t j = k + 1; j < n; j++) A[i * n + j] -= l * A[k * n + j];
            for (size_t j = 0; j < m; j++) B[i * m + j] -= l * B[k * m + j];
        }
    }
    for (size_t kk = n; kk-- > 0;) {          /* back substitution, row by row */
        for (size_t j = 0; j < m; j++) {
            double v = B[kk * m + j];
            for (size_t i = kk + 1; i < n; i++) v -= A[kk * n + i] * B[i * m + j];
            B[kk * m + j] = v / A[kk * n + kk];
        }
    }
    return 0;
}

int isoride_expm(size_t n, const double *A, double *E, double *work)
{
    const size_t nn = n * n;
    double *X = work, *X2 = X + nn, *X4 = X2 + nn, *X6 = X4 + nn;
    double *U = X6 + nn, *V = U + nn, *T = V + nn, *Q = T + nn;
    double *d = Q + nn;                        /* n balancing factors */
    size_t *piv = (size_t *)(d + n);           /* n entries: fits in the n doubles reserved */
    double b[PADE_M + 1];

    b[0] = 1.0;
    for (int k = 0; k < PADE_M; k++)           /* b_{k+1} / b_k = (m - k) / ((2m - k)(k + 1)) */
        b[k + 1] = b[k] * (double)(PADE_M - k) / ((double)(2 * PADE_M - k) * (double)(k + 1));

    for (size_t i = 0; i < nn; i++) {
        if (!isfinite(A[i])) return -1;
        X[i] = A[i];
    }
    balance(n, X, d);
    double norm = 0.0;                         /* 1-norm: largest column sum */
    for (size_t j = 0; j < n; j++) {
        double s = 0.0;
        for (size_t i = 0; i < n; i++) s += fabs(X[i * n + j]);
        if (s > norm) norm = s;
    }
    int s = 0;
    if (norm > THETA_13) s = (int)ceil(log2(norm / THETA_13));
    const double scale = ldexp(1.0, -s);
    for (size_t i = 0; i < nn; i++) X[i] *= scale;

    matmul(n, X, X, X2);
    matmul(n, X2, X2, X4);
    matmul(n, X4, X2, X6);
    /* U = X [X6 (b13 X6 + b11 X4 + b9 X2) + b7 X6 + b5 X4 + b3 X2 + b1 I]
     * V =    X6 (b12 X6 + b10 X4 + b8 X2) + b6 X6 + b4 X4 + b2 X2 + b0 I */
    for (size_t i = 0; i < nn; i++) T[i] = b[13] * X6[i] + b[11] * X4[i] + b[9] * X2[i];
    matmul(n, X6, T, Q);
    for (size_t i = 0; i < nn; i++) Q[i] += b[7] * X6[i] + b[5] * X4[i] + b[3] * X2[i];
    for (size_t i = 0; i < n; i++) Q[i * n + i] += b[1];
    matmul(n, X, Q, U);
    for (size_t i = 0; i < nn; i++) T[i] = b[12] * X6[i] + b[10] * X4[i] + b[8] * X2[i];
    matmul(n, X6, T, V);
    for (size_t i = 0; i < nn; i++) V[i] += b[6] * X6[i] + b[4] * X4[i] + b[2] * X2[i];
    for (size_t i = 0; i < n; i++) V[i * n + i] += b[0];

    /* (V - U) R = (V + U) */
    for (size_t i = 0; i < nn; i++) { Q[i] = V[i] - U[i]; E[i] = V[i] + U[i]; }
    if (isoride_lu_solve(n, n, Q, E, piv) != 0) return -1;
    for (int k = 0; k < s; k++) {
        matmul(n, E, E, T);
        memcpy(E, T, nn * sizeof(double));
    }
    for (size_t i = 0; i < n; i++)             /* undo the balancing */
        for (size_t j = 0; j < n; j++) E[i * n + j] *= d[i] / d[j];
    return 0;
}
