/* The r x r capacitance solves of isoride.kernels.lowrank, for a block of (set, frequency) points.
 *
 * At each point, with D = dk + i w dc the set's diagonal of rate changes (an exact zero taken as
 * ``tiny``, so that 1/D stays finite and the axis is left alone) and S, g0 the nominal's (shared
 * by the sets at a frequency),
 *
 *     (diag(1/D) + S) c = -g0,   y = Y0 + H c,
 *
 * by L D L^T without pivoting, in the same order of operations as the NumPy elimination
 * (_capacitance_solve): a point whose multiplier exceeds ``bound`` in its real or imaginary part,
 * or whose result is not finite, is flagged (ok = 0) and its y left for the caller to solve again
 * with pivoting. Layouts are C order, the frequency last; the nominal's arrays come as their real
 * and imaginary parts apart, Y as (re, im) pairs:
 *
 *     dk, dc (s, r) real, w (N) real, S (r, r, N), g0 (r, c, N), H (m, r, N), Y0 (m, c, N) in;
 *     Y (m, c, s, N) and ok (s, N) out; or, with weights wt (m, c, N) real, Y unused (NULL) and
 *     ms (s) out: each set's sum of wt |y|^2 over its points that are ok.
 *
 * The points of one set are taken TILE frequencies at a time, their real and imaginary parts in
 * separate arrays, so that every step of the elimination is a loop over the tile's points that
 * the compiler vectorises. Single-threaded: the Monte Carlo runs chunks of sets in parallel
 * processes or workers. Returns 0, or 1 for sizes out of range, 2 where memory is short.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#define TILE 64
#define MAX_RANK 32
#define MAX_COLUMNS 8

/* x[e][p] of a tile: element e of point p */
#define AT(x, e, p) ((x)[(size_t)(e) * TILE + (p)])

int isoride_lowrank_block(int r, int s, int N, int m, int c, const double *dk, const double *dc, const double *w,
                          const double *Sr, const double *Si, const double *g0r, const double *g0i,
                          const double *Hr, const double *Hi, const double *Y0r, const double *Y0i, double bound,
                          double tiny, const double *wt, double *Y, double *ms, unsigned char *ok)
{
    if (r < 1 || r > MAX_RANK || c < 1 || c > MAX_COLUMNS || s < 0 || N < 0 || m < 0)
        return 1;
    const size_t rr = (size_t)r * r, rc = (size_t)r * c;
    double *work = malloc(sizeof(double) * TILE * (2 * rr + 2 * rc + 4 * (size_t)r + 3));
    if (work == NULL)
        return 2;
    double *ar = work, *ai = ar + rr * TILE;                 /* the lower triangle, then L and 1/D */
    double *br = ai + rr * TILE, *bi = br + rc * TILE;       /* the right-hand sides, then c */
    double *lr = bi + rc * TILE, *li = lr + (size_t)r * TILE;    /* a column's multipliers */
    double *cr = li + (size_t)r * TILE, *ci = cr + (size_t)r * TILE;  /* the column before scaling */
    double *good = ci + (size_t)r * TILE;
    double *yr_ = good + TILE, *yi_ = yr_ + TILE;             /* one output's tile */
    const size_t sN = (size_t)s * (size_t)N;
    if (wt)
        for (int si = 0; si < s; si++)
            ms[si] = 0.0;
    for (int si = 0; si < s; si++) {
        for (int n0 = 0; n0 < N; n0 += TILE) {
            const int t = N - n0 < TILE ? N - n0 : TILE;
            const size_t base = (size_t)si * N + n0;         /* this tile's first point in (s, N) */
            for (int i = 0; i < r; i++) {
                for (int j = 0; j <= i; j++) {
                    const size_t at = ((size_t)i * r + j) * N + n0;
                    for (int p = 0; p < t; p++) {
                        AT(ar, i * r + j, p) = Sr[at + p];
                        AT(ai, i * r + j, p) = Si[at + p];
                    }
                }
                const double k_i = dk[(size_t)si * r + i], c_i = dc[(size_t)si * r + i];
                for (int p = 0; p < t; p++) {                 /* + 1/D */
                    double xr = k_i, xi = w[n0 + p] * c_i;
                    if (xr == 0.0 && xi == 0.0)
                        xr = tiny;
                    const double d = xr * xr + xi * xi;
                    AT(ar, i * r + i, p) += xr / d;
                    AT(ai, i * r + i, p) -= xi / d;
                }
                for (int q = 0; q < c; q++) {
                    const size_t at = ((size_t)i * c + q) * N + n0;
                    for (int p = 0; p < t; p++) {
                        AT(br, i * c + q, p) = -g0r[at + p];
                        AT(bi, i * c + q, p) = -g0i[at + p];
                    }
                }
            }
            for (int p = 0; p < t; p++)
                good[p] = 1.0;
            for (int k = 0; k < r; k++) {
                const int kk = k * r + k;
                for (int p = 0; p < t; p++) {                 /* the pivot's inverse */
                    const double xr = AT(ar, kk, p), xi = AT(ai, kk, p), d = xr * xr + xi * xi;
                    AT(ar, kk, p) = xr / d;
                    AT(ai, kk, p) = -xi / d;
                }
                if (k + 1 == r)
                    break;
                for (int i = k + 1; i < r; i++) {
                    const int ik = i * r + k;
                    for (int p = 0; p < t; p++) {
                        const double xr = AT(ar, ik, p), xi = AT(ai, ik, p);
                        const double vr = AT(ar, kk, p), vi = AT(ai, kk, p);
                        const double Lr = xr * vr - xi * vi, Li = xr * vi + xi * vr;
                        AT(cr, i, p) = xr;
                        AT(ci, i, p) = xi;
                        AT(lr, i, p) = Lr;
                        AT(li, i, p) = Li;
                        good[p] = (fabs(Lr) <= bound && fabs(Li) <= bound) ? good[p] : 0.0;
                    }
                }
                for (int i = k + 1; i < r; i++) {
                    for (int j = k + 1; j <= i; j++) {
                        const int ij = i * r + j;
                        for (int p = 0; p < t; p++) {
                            const double Lr = AT(lr, i, p), Li = AT(li, i, p);
                            const double xr = AT(cr, j, p), xi = AT(ci, j, p);
                            AT(ar, ij, p) -= Lr * xr - Li * xi;
                            AT(ai, ij, p) -= Lr * xi + Li * xr;
                        }
                    }
                    for (int p = 0; p < t; p++) {
                        AT(ar, i * r + k, p) = AT(lr, i, p);
                        AT(ai, i * r + k, p) = AT(li, i, p);
                    }
                    for (int q = 0; q < c; q++) {
                        for (int p = 0; p < t; p++) {
                            const double Lr = AT(lr, i, p), Li = AT(li, i, p);
                            const double xr = AT(br, k * c + q, p), xi = AT(bi, k * c + q, p);
                            AT(br, i * c + q, p) -= Lr * xr - Li * xi;
                            AT(bi, i * c + q, p) -= Lr * xi + Li * xr;
                        }
                    }
                }
            }
            for (int k = 0; k < r; k++)                       /* times 1/D */
                for (int q = 0; q < c; q++)
                    for (int p = 0; p < t; p++) {
                        const double xr = AT(br, k * c + q, p), xi = AT(bi, k * c + q, p);
                        const double vr = AT(ar, k * r + k, p), vi = AT(ai, k * r + k, p);
                        AT(br, k * c + q, p) = xr * vr - xi * vi;
                        AT(bi, k * c + q, p) = xr * vi + xi * vr;
                    }
            for (int k = r - 2; k >= 0; k--)                  /* L^T back-substitution */
                for (int j = k + 1; j < r; j++)
                    for (int q = 0; q < c; q++)
                        for (int p = 0; p < t; p++) {
                            const double Lr = AT(ar, j * r + k, p), Li = AT(ai, j * r + k, p);
                            const double xr = AT(br, j * c + q, p), xi = AT(bi, j * c + q, p);
                            AT(br, k * c + q, p) -= Lr * xr - Li * xi;
                            AT(bi, k * c + q, p) -= Lr * xi + Li * xr;
                        }
            for (int k = 0; k < r; k++)
                for (int q = 0; q < c; q++)
                    for (int p = 0; p < t; p++)
                        good[p] = (isfinite(AT(br, k * c + q, p)) && isfinite(AT(bi, k * c + q, p))) ? good[p] : 0.0;
            for (int p = 0; p < t; p++)
                ok[base + p] = good[p] != 0.0;
            double sum = 0.0;
            for (int mm = 0; mm < m; mm++)
                for (int q = 0; q < c; q++) {
                    const size_t at = ((size_t)mm * c + q) * N + n0;
                    for (int p = 0; p < t; p++) {
                        yr_[p] = Y0r[at + p];
                        yi_[p] = Y0i[at + p];
                    }
                    for (int j = 0; j < r; j++) {
                        const size_t hj = ((size_t)mm * r + j) * N + n0;
                        for (int p = 0; p < t; p++) {
                            const double hr = Hr[hj + p], hi = Hi[hj + p];
                            const double xr = AT(br, j * c + q, p), xi = AT(bi, j * c + q, p);
                            yr_[p] += hr * xr - hi * xi;
                            yi_[p] += hr * xi + hi * xr;
                        }
                    }
                    if (wt) {
                        const double *wq = wt + at;
                        for (int p = 0; p < t; p++)
                            sum += good[p] != 0.0 ? wq[p] * (yr_[p] * yr_[p] + yi_[p] * yi_[p]) : 0.0;
                    } else {
                        double *y = Y + 2 * (((size_t)mm * c + q) * sN + base);
                        for (int p = 0; p < t; p++) {
                            y[2 * p] = yr_[p];
                            y[2 * p + 1] = yi_[p];
                        }
                    }
                }
            if (wt)
                ms[si] += sum;
        }
    }
    free(work);
    return 0;
}
