/* The r x r capacitance solves of isoride.kernels.lowrank, for a block of (set, frequency) points.
 *
 * At each point, with D = dk + i w dc the set's diagonal of rate changes and S, g0 the nominal's
 * (shared by the sets at a frequency),
 *
 *     (diag(1/D) + S) c = -g0,   y = Y0 + H c,
 *
 * by L D L^T without pivoting, the operations of the NumPy elimination (_capacitance_solve) in its
 * order, multiply-adds fused where the target has them. An exact zero D (an axis left alone) stands for 1/D = 1/tiny. A point
 * whose multiplier exceeds ``bound`` in its real or imaginary part, or whose result is not
 * finite, is flagged (ok = 0) and its y left for the caller to solve again with pivoting. A
 * complex reciprocal is conj(x) / |x|^2: a pivot beyond 1e154 in modulus (a D below 1e-154, an
 * axis as good as left alone) gives 0, one below 1e-154 a result that is not finite (flagged).
 * Layouts are C order, the frequency last; the nominal's arrays come as their real and
 * imaginary parts apart, Y as (re, im) pairs:
 *
 *     dk, dc (s, r) real, w (N) real, S (r, r, N), g0 (r, c, N), H (m, r, N), Y0 (m, c, N) in;
 *     Y (m, c, s, N) and ok (s, N) out; or, with weights wt (m, c, N) real, Y unused (NULL) and
 *     ms (s) out: each set's sum of wt |y|^2 over its points that are ok.
 *
 * LANES frequencies are solved at once, one per SIMD lane (GCC/Clang vector extensions; plain
 * C99 scalars with ISORIDE_SCALAR or without them), and SETS sets side by side, so that the
 * elimination's chain of reciprocals and updates of one set overlaps the other's. The nominal's
 * values at a tile of LANES frequencies are gathered once and serve every set in turn. For one
 * right-hand side and r up to SPECIALISED, the solve is compiled once per r, its loops unrolled
 * over local arrays the compiler may keep in registers; other sizes take the same code with r
 * and c at run time, its work on the heap. A set's
 * sum runs per lane over the frequencies in order, then over the lanes. Single-threaded: the
 * Monte Carlo runs chunks of sets in parallel processes or workers. Returns 0, or 1 for sizes
 * out of range, 2 where memory is short.
 */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* GCC in ISO C mode does not fuse a * b + c into one instruction; allow it here. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=fast")
#elif defined(__clang__)
#pragma STDC FP_CONTRACT ON
#endif

#define MAX_RANK 32
#define MAX_COLUMNS 8
#define SPECIALISED 12          /* ranks with their own unrolled copy (one right-hand side) */
#define SETS 2

/* ---- lane vectors ------------------------------------------------------------------------ */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(ISORIDE_SCALAR)
#if defined(__AVX512F__)
#define LANES 8
#elif defined(__AVX__)
#define LANES 4
#else
#define LANES 2
#endif
typedef double vd __attribute__((vector_size(8 * LANES)));
typedef long long vl __attribute__((vector_size(8 * LANES)));
#define INLINE static inline __attribute__((always_inline))
#define LE(a, b) ((a) <= (b))                  /* all ones where a lane's comparison holds */
#define EQ(a, b) ((a) == (b))
#else
#define LANES 1
typedef double vd;
typedef long long vl;
#define INLINE static inline
#define LE(a, b) (-(long long)((a) <= (b)))
#define EQ(a, b) (-(long long)((a) == (b)))
#endif

#define TRI(i, j) ((i) * ((i) + 1) / 2 + (j))  /* packed lower triangle, j <= i */

INLINE vl bits(vd x)
{
    vl b;
    memcpy(&b, &x, sizeof b);
    return b;
}
INLINE vd from_bits(vl b)
{
    vd x;
    memcpy(&x, &b, sizeof x);
    return x;
}
INLINE vd splat(double a)
{
    double v[LANES];
    vd x;
    for (int p = 0; p < LANES; p++)
        v[p] = a;
    memcpy(&x, v, sizeof x);
    return x;
}
INLINE vd sel(vl m, vd a, vd b)                /* m ? a : b per lane */
{
    return from_bits((bits(a) & m) | (bits(b) & ~m));
}
INLINE vd magnitude(vd a)
{
    return from_bits(bits(a) & ~bits(splat(-0.0)));
}
/* t valid points of a row from src into the lanes, the last repeated beyond */
INLINE vd gather(const double *src, int t)
{
    double v[LANES];
    vd x;
    for (int p = 0; p < LANES; p++)
        v[p] = src[p < t ? p : t - 1];
    memcpy(&x, v, sizeof x);
    return x;
}

/* ---- one tile of sets -------------------------------------------------------------------- */

/* The nominal's values at a tile's frequencies: S's lower triangle, g0, H, Y0, the weights, w. */
struct nominal {
    vd *Sr, *Si, *gr, *gi, *Hr, *Hi, *Yr, *Yi, *wt, w;
};

/* Where SETS sets write: each set's dk, dc, first point in Y (or NULL), its lane sums (or NULL),
 * its ok flags. */
struct sets {
    const double *dk[SETS], *dc[SETS];
    double *y[SETS];
    vd *sum[SETS];
    unsigned char *ok[SETS];
};

/* The work of SETS sets: the lower triangle (then L and 1/D) and the right-hand sides (then c). */
struct work {
    vd (*ar)[SETS], (*ai)[SETS], (*br)[SETS], (*bi)[SETS];
};

INLINE void solve(int R, int c, int m, const struct nominal *nom, const struct sets *set, struct work wk, vd bound,
                  double tiny, size_t sN, vl tail, int t)
{
    vd (*const ar)[SETS] = wk.ar, (*const ai)[SETS] = wk.ai, (*const br)[SETS] = wk.br, (*const bi)[SETS] = wk.bi;
    vl good[SETS];
    for (int u = 0; u < SETS; u++)
        good[u] = EQ(splat(0.0), splat(0.0));
    for (int i = 0; i < R; i++) {
        for (int j = 0; j <= i; j++)
            for (int u = 0; u < SETS; u++) {
                ar[TRI(i, j)][u] = nom->Sr[TRI(i, j)];
                ai[TRI(i, j)][u] = nom->Si[TRI(i, j)];
            }
        for (int u = 0; u < SETS; u++) {                        /* + 1/D */
            const vd a = splat(set->dk[u][i]), b = nom->w * splat(set->dc[u][i]);
            const vl zero = EQ(a, splat(0.0)) & EQ(b, splat(0.0));
            const vd inv = splat(1.0) / sel(zero, splat(1.0), a * a + b * b);
            ar[TRI(i, i)][u] += sel(zero, splat(1.0 / tiny), a * inv);
            ai[TRI(i, i)][u] -= sel(zero, splat(0.0), b * inv);
        }
        for (int q = 0; q < c; q++)
            for (int u = 0; u < SETS; u++) {
                br[i * c + q][u] = -nom->gr[i * c + q];
                bi[i * c + q][u] = -nom->gi[i * c + q];
            }
    }
    for (int k = 0; k < R; k++) {
        vd vr[SETS], vi[SETS];
        for (int u = 0; u < SETS; u++) {                        /* the pivot's inverse */
            const vd xr = ar[TRI(k, k)][u], xi = ai[TRI(k, k)][u], inv = splat(1.0) / (xr * xr + xi * xi);
            vr[u] = ar[TRI(k, k)][u] = xr * inv;
            vi[u] = ai[TRI(k, k)][u] = -xi * inv;
        }
        for (int i = k + 1; i < R; i++) {
            vd Lr[SETS], Li[SETS];
            for (int u = 0; u < SETS; u++) {                    /* the multiplier */
                const vd xr = ar[TRI(i, k)][u], xi = ai[TRI(i, k)][u];
                Lr[u] = xr * vr[u] - xi * vi[u];
                Li[u] = xr * vi[u] + xi * vr[u];
                good[u] &= LE(magnitude(Lr[u]), bound) & LE(magnitude(Li[u]), bound);
            }
            for (int j = k + 1; j <= i; j++)                    /* by the column before scaling */
                for (int u = 0; u < SETS; u++) {
                    const vd xr = ar[TRI(j, k)][u], xi = ai[TRI(j, k)][u];
                    ar[TRI(i, j)][u] -= Lr[u] * xr - Li[u] * xi;
                    ai[TRI(i, j)][u] -= Lr[u] * xi + Li[u] * xr;
                }
            for (int q = 0; q < c; q++)
                for (int u = 0; u < SETS; u++) {
                    const vd xr = br[k * c + q][u], xi = bi[k * c + q][u];
                    br[i * c + q][u] -= Lr[u] * xr - Li[u] * xi;
                    bi[i * c + q][u] -= Lr[u] * xi + Li[u] * xr;
                }
        }
        for (int i = k + 1; i < R; i++)                         /* the column scaled: L */
            for (int u = 0; u < SETS; u++) {
                const vd xr = ar[TRI(i, k)][u], xi = ai[TRI(i, k)][u];
                ar[TRI(i, k)][u] = xr * vr[u] - xi * vi[u];
                ai[TRI(i, k)][u] = xr * vi[u] + xi * vr[u];
            }
    }
    for (int k = 0; k < R; k++)                                 /* times 1/D */
        for (int q = 0; q < c; q++)
            for (int u = 0; u < SETS; u++) {
                const vd xr = br[k * c + q][u], xi = bi[k * c + q][u];
                const vd vr = ar[TRI(k, k)][u], vi = ai[TRI(k, k)][u];
                br[k * c + q][u] = xr * vr - xi * vi;
                bi[k * c + q][u] = xr * vi + xi * vr;
            }
    for (int k = R - 2; k >= 0; k--)                            /* L^T back-substitution */
        for (int j = k + 1; j < R; j++)
            for (int q = 0; q < c; q++)
                for (int u = 0; u < SETS; u++) {
                    const vd Lr = ar[TRI(j, k)][u], Li = ai[TRI(j, k)][u];
                    const vd xr = br[j * c + q][u], xi = bi[j * c + q][u];
                    br[k * c + q][u] -= Lr * xr - Li * xi;
                    bi[k * c + q][u] -= Lr * xi + Li * xr;
                }
    for (int e = 0; e < R * c; e++)                             /* finite: x - x is 0 */
        for (int u = 0; u < SETS; u++)
            good[u] &= EQ(br[e][u] - br[e][u], splat(0.0)) & EQ(bi[e][u] - bi[e][u], splat(0.0));
    for (int u = 0; u < SETS; u++) {
        long long g[LANES];
        memcpy(g, &good[u], sizeof g);
        for (int p = 0; p < t; p++)
            set->ok[u][p] = g[p] != 0;
    }
    for (int mm = 0; mm < m; mm++)                              /* y = Y0 + H c */
        for (int q = 0; q < c; q++) {
            const int e = mm * c + q;
            vd yr[SETS], yi[SETS];
            for (int u = 0; u < SETS; u++) {
                yr[u] = nom->Yr[e];
                yi[u] = nom->Yi[e];
            }
            for (int j = 0; j < R; j++)
                for (int u = 0; u < SETS; u++) {
                    const vd hr = nom->Hr[mm * R + j], hi = nom->Hi[mm * R + j];
                    const vd xr = br[j * c + q][u], xi = bi[j * c + q][u];
                    yr[u] += hr * xr - hi * xi;
                    yi[u] += hr * xi + hi * xr;
                }
            for (int u = 0; u < SETS; u++) {
                if (set->sum[u]) {
                    *set->sum[u] += from_bits(bits(nom->wt[e] * (yr[u] * yr[u] + yi[u] * yi[u])) & good[u] & tail);
                } else {
                    double re[LANES], im[LANES], *const y = set->y[u] + 2 * ((size_t)e * sN);
                    memcpy(re, &yr[u], sizeof re);
                    memcpy(im, &yi[u], sizeof im);
                    if (t == LANES) {
                        for (int p = 0; p < LANES; p++) {
                            y[2 * p] = re[p];
                            y[2 * p + 1] = im[p];
                        }
                    } else {
                        for (int p = 0; p < t; p++) {
                            y[2 * p] = re[p];
                            y[2 * p + 1] = im[p];
                        }
                    }
                }
            }
        }
}

typedef void (*solver)(int r, int c, int m, const struct nominal *nom, const struct sets *set, struct work heap,
                       vd bound, double tiny, size_t sN, vl tail, int t);

/* r and c at run time, the work on the heap */
static void solve_any(int r, int c, int m, const struct nominal *nom, const struct sets *set, struct work heap,
                      vd bound, double tiny, size_t sN, vl tail, int t)
{
    solve(r, c, m, nom, set, heap, bound, tiny, sN, tail, t);
}

/* one right-hand side and rank R: the work in local arrays */
#define SOLVER(R)                                                                                               \
    static void solve_##R(int r, int c, int m, const struct nominal *nom, const struct sets *set,               \
                          struct work heap, vd bound, double tiny, size_t sN, vl tail, int t)                   \
    {                                                                                                           \
        vd ar[TRI(R, 0)][SETS], ai[TRI(R, 0)][SETS], br[R][SETS], bi[R][SETS];                                  \
        struct work local = {ar, ai, br, bi};                                                                   \
        (void)r, (void)c, (void)heap;                                                                           \
        solve(R, 1, m, nom, set, local, bound, tiny, sN, tail, t);                                              \
    }
SOLVER(1)
SOLVER(2)
SOLVER(3)
SOLVER(4)
SOLVER(5)
SOLVER(6)
SOLVER(7)
SOLVER(8)
SOLVER(9)
SOLVER(10)
SOLVER(11)
SOLVER(12)
static const solver ONE_COLUMN[] = {solve_any, solve_1, solve_2, solve_3, solve_4, solve_5, solve_6,
                                    solve_7, solve_8, solve_9, solve_10, solve_11, solve_12};
typedef char one_copy_per_specialised_rank[sizeof ONE_COLUMN / sizeof ONE_COLUMN[0] == SPECIALISED + 1 ? 1 : -1];

/* ---- the block ---------------------------------------------------------------------------- */

int isoride_lowrank_block(int r, int s, int N, int m, int c, const double *dk, const double *dc, const double *w,
                          const double *Sr, const double *Si, const double *g0r, const double *g0i,
                          const double *Hr, const double *Hi, const double *Y0r, const double *Y0i, double bound,
                          double tiny, const double *wt, double *Y, double *ms, unsigned char *ok)
{
    if (r < 1 || r > MAX_RANK || c < 1 || c > MAX_COLUMNS || s < 0 || N < 0 || m < 0)
        return 1;
    const size_t tri = (size_t)r * (r + 1) / 2, rc = (size_t)r * c, mr = (size_t)m * r, mc = (size_t)m * c;
    const size_t count = 2 * tri + 2 * rc + 2 * mr + 3 * mc          /* the nominal's tile */
                         + SETS * (2 * tri + 2 * rc)                  /* the heap's work */
                         + (wt ? (size_t)s + 1 : 0);                  /* each set's lane sums, a spare */
    void *const block = malloc(sizeof(vd) * (count + 1));
    if (block == NULL)
        return 2;
    vd *const start = (vd *)(((size_t)block + sizeof(vd) - 1) / sizeof(vd) * sizeof(vd));   /* aligned */
    struct nominal nom;
    nom.Sr = start, nom.Si = nom.Sr + tri, nom.gr = nom.Si + tri, nom.gi = nom.gr + rc;
    nom.Hr = nom.gi + rc, nom.Hi = nom.Hr + mr, nom.Yr = nom.Hi + mr, nom.Yi = nom.Yr + mc, nom.wt = nom.Yi + mc;
    vd(*const heap)[SETS] = (vd(*)[SETS])(nom.wt + mc);
    const struct work work = {heap, heap + tri, heap + 2 * tri, heap + 2 * tri + rc};
    vd *const sums = wt ? (vd *)(heap + 2 * tri + 2 * rc) : NULL;
    for (size_t e = 0; wt && e < (size_t)s + 1; e++)
        sums[e] = splat(0.0);
    const solver fn = c == 1 && r <= SPECIALISED ? ONE_COLUMN[r] : solve_any;
    const size_t sN = (size_t)s * (size_t)N;
    const vd bound_ = splat(bound);
    for (int n0 = 0; n0 < N; n0 += LANES) {
        const int t = N - n0 < LANES ? N - n0 : LANES;
        long long lanes[LANES];
        vl tail;                                                /* all ones on the valid lanes */
        for (int p = 0; p < LANES; p++)
            lanes[p] = p < t ? -1 : 0;
        memcpy(&tail, lanes, sizeof tail);
        for (int i = 0; i < r; i++)
            for (int j = 0; j <= i; j++) {
                nom.Sr[TRI(i, j)] = gather(Sr + ((size_t)i * r + j) * N + n0, t);
                nom.Si[TRI(i, j)] = gather(Si + ((size_t)i * r + j) * N + n0, t);
            }
        for (size_t e = 0; e < rc; e++) {
            nom.gr[e] = gather(g0r + e * N + n0, t);
            nom.gi[e] = gather(g0i + e * N + n0, t);
        }
        for (size_t e = 0; e < mr; e++) {
            nom.Hr[e] = gather(Hr + e * N + n0, t);
            nom.Hi[e] = gather(Hi + e * N + n0, t);
        }
        for (size_t e = 0; e < mc; e++) {
            nom.Yr[e] = gather(Y0r + e * N + n0, t);
            nom.Yi[e] = gather(Y0i + e * N + n0, t);
            if (wt)
                nom.wt[e] = gather(wt + e * N + n0, t);
        }
        nom.w = gather(w + n0, t);
        for (int s0 = 0; s0 < s; s0 += SETS) {
            struct sets set;
            for (int u = 0; u < SETS; u++) {
                const int kept = s0 + u < s, si = kept ? s0 + u : s - 1;     /* past the last: its twin */
                set.dk[u] = dk + (size_t)si * r;
                set.dc[u] = dc + (size_t)si * r;
                set.y[u] = Y ? Y + 2 * ((size_t)si * N + n0) : NULL;
                set.sum[u] = wt ? sums + (kept ? si : s) : NULL;
                set.ok[u] = ok + (size_t)si * N + n0;
            }
            fn(r, c, m, &nom, &set, work, bound_, tiny, sN, tail, t);
        }
    }
    for (int si = 0; wt && si < s; si++) {
        double v[LANES], total = 0.0;
        memcpy(v, &sums[si], sizeof v);
        for (int p = 0; p < LANES; p++)
            total += v[p];
        ms[si] = total;
    }
    free(block);
    return 0;
}
