/*
 * isoride_solver.h: the batched frequency-response solver behind every generated C kernel.
 *
 * A generated kernel source (generated/<topology>.c) defines its matrices function and then
 * includes this header with the topology's sizes, which makes every loop bound below a
 * compile-time constant the compiler unrolls:
 *
 *   #define ISORIDE_PREFIX     paper_iso2_            prefix of the exported names
 *   #define ISORIDE_NDOF       8                      DOFs n (rows of M, C, K)
 *   #define ISORIDE_NINPUT     2                      inputs (columns of Khat, Chat); 0 and 1
 *                                                     are the road under the front and rear tyre
 *   #define ISORIDE_NPARAM     35                     length of a parameter vector
 *   #define ISORIDE_WHEELBASE  2                      index of the wheelbase p (m) in it
 *   #define ISORIDE_MATRICES   paper_iso2_matrices    void f(const double *params, double *M,
 *                                                     double *C, double *K, double *Khat, double *Chat)
 *   #include "isoride_solver.h"
 *
 * and gets the exported functions declared in its own header (arguments and layouts there):
 *   <prefix>matrices_batch   the matrices of many parameter vectors
 *   <prefix>psd_batch        road acceleration PSD and rms, LU solve per frequency
 *   <prefix>frf_batch        complex FRF, wheelbase-filtered or per input
 *   <prefix>modal_psd_batch  the PSD by modal superposition from given poles and residues
 *
 * The problem, per parameter set and frequency w = 2 pi f (rad/s):
 *   Z(w) x = r(w),   Z = K - w^2 M + i w C,   r = (Khat + i w Chat) u,
 * with u = [1, exp(-i w p / V), 0, ...] for the road at speed V (the wheelbase filter folded
 * into one right-hand side), or each input alone. LANES frequencies are solved at once, one
 * per SIMD lane (GCC/Clang vector extensions; a plain C99 scalar build with ISORIDE_SCALAR or
 * without them):
 *
 * - Left-looking (column-by-column) factors: column j is formed from M, C, K, brought up to
 *   date with the factor columns before it, and written once; only one column lives in
 *   registers.
 * - Symmetric path: where the topology declares M, C and K symmetric (ISORIDE_SYMMETRIC, see
 *   "The structure of Z" below), a block is first factored as Z = L D L^T in a fixed
 *   elimination order without row exchanges, skipping the entries that are zero for every
 *   parameter set: threshold pivoting (Duff and Reid), accepted when every multiplier has
 *   |L[i][j]| <= ISORIDE_THRESHOLD (10) in every lane, which bounds the growth of the factors.
 *   Half the update work of LU, less again with the zeros; a refused block goes on below.
 * - Pivoting: partial pivoting, exactly. A block of frequencies is first eliminated in the
 *   row order the previous block ended with; at every step every lane checks that partial
 *   pivoting would have picked the same row (no entry below the pivot is larger in modulus).
 *   If any lane disagrees, the block is redone with pivots chosen per lane (blended row
 *   swaps) and its row order is kept for the next block. Neighbouring frequencies nearly
 *   always pivot alike, so the general path is rare.
 * - The wheelbase phase exp(-i w p/V) comes from a vectorised sincos (no libm call per
 *   frequency); PSD values and the trapezoid-rule rms accumulate in vectors in the same pass.
 * - A per-frequency correction dZ (lane vectors, factor_dz_; frequency-dependent mounts in
 *   isoride_transfer.h) is added to each column as it is formed, on every path; the symmetric
 *   path takes it only where it lies within Z's structure (structure_covers_). Without one
 *   (factor_) nothing of it is compiled in.
 *
 * Threads: the batch functions split parameter sets over OpenMP threads when compiled with
 * -fopenmp and called with nthreads > 1, four sets at a time to whichever thread is free (on
 * a shared machine one thread may get less of its core; each set's result is independent of
 * which thread computes it).
 */
#ifndef ISORIDE_SOLVER_H
#define ISORIDE_SOLVER_H

#if !defined(ISORIDE_PREFIX) || !defined(ISORIDE_NDOF) || !defined(ISORIDE_NINPUT) || \
    !defined(ISORIDE_NPARAM) || !defined(ISORIDE_WHEELBASE) || !defined(ISORIDE_MATRICES)
#error "define ISORIDE_PREFIX, ISORIDE_NDOF, ISORIDE_NINPUT, ISORIDE_NPARAM, ISORIDE_WHEELBASE and ISORIDE_MATRICES first"
#endif
#if ISORIDE_NINPUT < 2
#error "the road needs two inputs (front and rear tyre) as inputs 0 and 1"
#endif
#if ISORIDE_NDOF > 64 || ISORIDE_NINPUT > 64
#error "row bit masks are 64 bits wide: at most 64 DOFs and 64 inputs"
#endif

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

/* GCC in ISO C mode does not fuse a * b + c into one instruction; allow it here. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=fast")
#elif defined(__clang__)
#pragma STDC FP_CONTRACT ON
#endif

/* Full unrolling of the fixed-length loops: every index becomes a constant, and the column
 * being eliminated stays in registers. */
#if defined(__GNUC__) || defined(__clang__)
#define UNROLL_ _Pragma("GCC unroll 16")
#else
#define UNROLL_
#endif

#if defined(__GNUC__) || defined(__clang__)
#define INLINE_ __attribute__((always_inline)) inline
#else
#define INLINE_
#endif

/* A compiler barrier between columns: factor entries are read back from memory (as operands
 * of the multiply-adds) instead of being held in registers across columns, which would spill. */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(ISORIDE_NO_BARRIER)
#define BARRIER_() __asm__ __volatile__("" ::: "memory")
#else
#define BARRIER_() ((void)0)
#endif

#define ISORIDE_CAT2(a, b) a##b
#define ISORIDE_CAT(a, b) ISORIDE_CAT2(a, b)
#define ISORIDE_FN(name) ISORIDE_CAT(ISORIDE_PREFIX, name)

#define N_ ISORIDE_NDOF
#define NI_ ISORIDE_NINPUT

/* ---- Lane vectors --------------------------------------------------------------------- */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(ISORIDE_SCALAR)
#ifndef ISORIDE_LANES          /* one vector register of doubles, from the target's macros */
#if defined(__AVX512F__)
#define ISORIDE_LANES 8
#elif defined(__AVX__)
#define ISORIDE_LANES 4
#else
#define ISORIDE_LANES 2
#endif
#endif
typedef double vd_ __attribute__((vector_size(8 * ISORIDE_LANES)));
typedef long long vl_ __attribute__((vector_size(8 * ISORIDE_LANES)));
#define GT_(a, b) ((a) > (b))        /* vector comparisons give all-ones lanes */
#define GE_(a, b) ((a) >= (b))
#define EQ_(a, b) ((a) == (b))
static int any_(vl_ m)
{
    long long v[ISORIDE_LANES], out = 0;
    int l;
    memcpy(v, &m, sizeof v);
    for (l = 0; l < ISORIDE_LANES; ++l)
        out |= v[l];
    return out != 0;
}
#else
#undef ISORIDE_LANES
#define ISORIDE_LANES 1
typedef double vd_;
typedef long long vl_;
#define GT_(a, b) (-(long long)((a) > (b)))   /* 1/0 -> all ones/0, as a vector comparison gives */
#define GE_(a, b) (-(long long)((a) >= (b)))
#define EQ_(a, b) (-(long long)((a) == (b)))
#define any_(m) ((m) != 0)
#endif
#define L_ ISORIDE_LANES

/* Two-vector lane shuffle with constant indices (0..7 the first vector, 8..15 the second),
 * for the 8-lane 8-DOF output transpose. */
#if L_ == 8 && N_ == 8 && defined(__clang__)
#define TRANSPOSE8_ 1
#define SHUF_(x, y, ...) __builtin_shufflevector((x), (y), __VA_ARGS__)
#elif L_ == 8 && N_ == 8 && defined(__GNUC__)
#define TRANSPOSE8_ 1
#define SHUF_(x, y, ...) __builtin_shuffle((x), (y), (vl_){__VA_ARGS__})
#else
#define TRANSPOSE8_ 0
#endif

/* Bit patterns of a double vector and back (memcpy compiles to nothing). */
static INLINE_ vl_ bits_(vd_ x)
{
    vl_ b;
    memcpy(&b, &x, sizeof b);
    return b;
}
static INLINE_ vd_ from_bits_(vl_ b)
{
    vd_ x;
    memcpy(&x, &b, sizeof x);
    return x;
}
/* Lane-wise m ? a : b, m all ones or zero per lane. */
static INLINE_ vd_ sel_(vl_ m, vd_ a, vd_ b)
{
    return from_bits_((bits_(a) & m) | (bits_(b) & ~m));
}
static INLINE_ vl_ sell_(vl_ m, vl_ a, vl_ b)
{
    return (a & m) | (b & ~m);
}
static INLINE_ vd_ splat_(double x)
{
    vd_ v;
    int l;
    double a[L_];
    for (l = 0; l < L_; ++l)
        a[l] = x;
    memcpy(&v, a, sizeof v);
    return v;
}

/* sin and cos of every lane: x = k pi/2 + r, |r| <= pi/4, with pi/2 in three parts so that
 * r is exact for |x| < 2^23; Taylor series of degree 15 (sin) and 16 (cos) in r, error below
 * 1e-16; the quadrant k mod 4 read from the bits of the rounded k. */
static INLINE_ void sincos_(vd_ x, vd_ *s, vd_ *c)
{
    const double round = 6755399441055744.0;     /* 1.5 * 2^52: x + round rounds to integer */
    const vd_ t = x * 0.63661977236758134 + round;
    const vd_ k = t - round;
    const vl_ q = bits_(t);
    const vd_ r = ((x - k * 1.570796325802803) - k * 9.920935791635221e-10) - k * 5.170182981794105e-19;
    const vd_ z = r * r;
    const vd_ ps = r + r * z * (-1.0 / 6 + z * (1.0 / 120 + z * (-1.0 / 5040 + z * (1.0 / 362880
        + z * (-1.0 / 39916800 + z * (1.0 / 6227020800.0 + z * (-1.0 / 1307674368000.0)))))));
    const vd_ pc = 1.0 + z * (-0.5 + z * (1.0 / 24 + z * (-1.0 / 720 + z * (1.0 / 40320
        + z * (-1.0 / 3628800 + z * (1.0 / 479001600 + z * (-1.0 / 87178291200.0
        + z * (1.0 / 20922789888000.0))))))));
    const vl_ odd = EQ_(q & 1, 1), sign = bits_(splat_(-0.0));   /* the sign bit alone */
    const vl_ neg_s = EQ_(q & 2, 2), neg_c = EQ_((q + 1) & 2, 2);
    const vd_ ss = sel_(odd, pc, ps), cc = sel_(odd, ps, pc);   /* quadrants 1, 3 swap */
    *s = from_bits_(bits_(ss) ^ (neg_s & sign));
    *c = from_bits_(bits_(cc) ^ (neg_c & sign));
}

/* ---- One parameter set: its matrices in the row order of the current pivots ----------- */
typedef struct {
    double M[N_ * N_], C[N_ * N_], K[N_ * N_], Kh[N_ * NI_], Ch[N_ * NI_];   /* as assembled */
    double pM[N_ * N_], pC[N_ * N_], pK[N_ * N_];   /* rows permuted */
    int perm[N_];               /* row r of the permuted copies is row perm[r] of the originals */
    int wait;                   /* blocks to go before the symmetric path is tried again */
    int dense;                  /* nonzero: the symmetric path is never tried (a correction of Z
                                 * outside the structure it assumes, see structure_covers_) */
} set_;

static void set_permute_(set_ *restrict s)
{
    int r, j;
    UNROLL_
    for (r = 0; r < N_; ++r) {
        const int o = s->perm[r];
        UNROLL_
        for (j = 0; j < N_; ++j) {
            s->pM[r * N_ + j] = s->M[o * N_ + j];
            s->pC[r * N_ + j] = s->C[o * N_ + j];
            s->pK[r * N_ + j] = s->K[o * N_ + j];
        }
    }
}

static void set_init_(set_ *restrict s, const double *restrict params)
{
    int r;
    ISORIDE_MATRICES(params, s->M, s->C, s->K, s->Kh, s->Ch);
    for (r = 0; r < N_; ++r)
        s->perm[r] = r;
    s->wait = 0;
    s->dense = 0;
    set_permute_(s);
}

/* ---- The structure of Z, from the generator ------------------------------------------
 * A topology whose M, C and K are symmetric (every Lagrangian one) defines ISORIDE_SYMMETRIC
 * and may describe Z's structure, so that the symmetric path below skips what is zero:
 *   ISORIDE_ORDER        {q0, q1, ...}  the order its rows and columns are eliminated in
 *   ISORIDE_M_PATTERN,   one bit mask per column j, bit i set when entry (i, j) of M (of C,
 *   ISORIDE_C_PATTERN,   of K, of Khat, of Chat) can be nonzero, in the DOF order
 *   ISORIDE_K_PATTERN,
 *   ISORIDE_KH_PATTERN,
 *   ISORIDE_CH_PATTERN
 *   ISORIDE_L_PATTERN    the same for the factor L (fill-in included), in the elimination
 *                        order: column k of L may be nonzero in the rows of bit mask k
 * Each is optional (dense, natural order without it). The masks are compile-time constants:
 * after unrolling, every test of a bit folds away and a structural zero costs nothing. */
#ifdef ISORIDE_ORDER
static const int order_[N_] = ISORIDE_ORDER;
#define ORD_(r) order_[r]
#else
#define ORD_(r) (r)
#endif
#ifdef ISORIDE_M_PATTERN
static const unsigned long long pat_m_[N_] = ISORIDE_M_PATTERN, pat_c_[N_] = ISORIDE_C_PATTERN,
    pat_k_[N_] = ISORIDE_K_PATTERN, pat_kh_[NI_] = ISORIDE_KH_PATTERN, pat_ch_[NI_] = ISORIDE_CH_PATTERN;
#define NZ_(p, i, j) ((int)((pat_##p##_[j] >> (i)) & 1u))
#else
#define NZ_(p, i, j) 1
#endif
#ifdef ISORIDE_L_PATTERN
static const unsigned long long pat_l_[N_] = ISORIDE_L_PATTERN;
#define NZL_(i, k) ((int)((pat_l_[k] >> (i)) & 1u))
#else
#define NZL_(i, k) 1
#endif
/* The rows of the road's right-hand side (inputs 0 and 1) that can be nonzero, DOF order. */
#ifdef ISORIDE_M_PATTERN
#define ROAD_ROWS_ (pat_kh_[0] | pat_kh_[1] | pat_ch_[0] | pat_ch_[1])
#else
#define ROAD_ROWS_ (~0ull)
#endif

#ifndef ISORIDE_THRESHOLD
#define ISORIDE_THRESHOLD 10.0    /* the largest multiplier |L[i][j]| the symmetric path accepts */
#endif
#define RETRY_ 3                  /* blocks skipped by the symmetric path after it is refused */
enum { PATH_ORDER_, PATH_PIVOTED_, PATH_SYMMETRIC_ };   /* how a block was factored */

/* The LU factors of one block, column-major: col[j].re[i] is row i of column j. Below the
 * diagonal L (unit diagonal implied), above it U, on it 1 / U[j][j]. */
typedef struct {
    vd_ re[N_][N_], im[N_][N_];
} lu_;

/* A correction of Z for one block, dZ (lane vectors, DOF order, row-major): the factorisations
 * below factor Z + dZ where one is given (NULL: none, and no work for it). */
typedef struct {
    vd_ re[N_ * N_], im[N_ * N_];
} dz_;

/* Whether a correction of Z that is nonzero only in the rows and columns of bit mask `rows` (DOF
 * order) lies within the union of the patterns of M, C and K, from which the symmetric path's
 * factor pattern (fill-in included) was derived: only then may that path factor Z + dZ. */
static INLINE_ int structure_covers_(unsigned long long rows)
{
    int i, j;
    for (j = 0; j < N_; ++j)
        for (i = 0; i < N_; ++i)
            if (((rows >> i) & (rows >> j) & 1u) && !(NZ_(m, i, j) || NZ_(c, i, j) || NZ_(k, i, j)))
                return 0;
    return 1;
}

/* Left-looking LU of Z in the set's current row order. Returns nonzero when, in some lane,
 * partial pivoting would have chosen another row at some step (the factors are then void). */
static INLINE_ int factor_fixed_(const set_ *restrict s, vd_ w, vd_ w2, const dz_ *restrict dz, lu_ *restrict lu)
{
    vl_ bad = GT_(w, w + 1.0);     /* all false */
    int i, j, k;
    UNROLL_
    for (j = 0; j < N_; ++j) {
        vd_ ar[N_], ai[N_], mj, d, inv_r, inv_i;
        UNROLL_
        for (i = 0; i < N_; ++i) {
            ar[i] = s->pK[i * N_ + j] - w2 * s->pM[i * N_ + j];
            ai[i] = w * s->pC[i * N_ + j];
            if (dz) {                     /* row i of the permuted copies is row perm[i] */
                ar[i] = ar[i] + dz->re[s->perm[i] * N_ + j];
                ai[i] = ai[i] + dz->im[s->perm[i] * N_ + j];
            }
        }
        UNROLL_
        for (k = 0; k < j; ++k) {         /* apply the factor columns before j */
            UNROLL_
            for (i = k + 1; i < N_; ++i) {
                const vd_ lr = lu->re[k][i], li = lu->im[k][i];
                ar[i] = ar[i] - lr * ar[k] + li * ai[k];
                ai[i] = ai[i] - lr * ai[k] - li * ar[k];
            }
        }
        mj = ar[j] * ar[j] + ai[j] * ai[j];
        UNROLL_
        for (i = j + 1; i < N_; ++i)
            bad |= GT_(ar[i] * ar[i] + ai[i] * ai[i], mj);
        d = 1.0 / mj;
        inv_r = ar[j] * d;
        inv_i = -ai[j] * d;
        UNROLL_
        for (i = 0; i < j; ++i) {
            lu->re[j][i] = ar[i];
            lu->im[j][i] = ai[i];
        }
        lu->re[j][j] = inv_r;
        lu->im[j][j] = inv_i;
        UNROLL_
        for (i = j + 1; i < N_; ++i) {
            lu->re[j][i] = ar[i] * inv_r - ai[i] * inv_i;
            lu->im[j][i] = ar[i] * inv_i + ai[i] * inv_r;
        }
        BARRIER_();
    }
    return any_(bad);
}

/* The same with partial pivoting chosen per lane (first largest modulus, as LAPACK), rows
 * swapped by blending. rid[r] (per lane) is the row of the set's current order that ended
 * up in row r. */
static void factor_pivoting_(const set_ *restrict s, vd_ w, vd_ w2, const dz_ *restrict dz, lu_ *restrict lu,
    vl_ rid[N_])
{
    vd_ ar[N_][N_], ai[N_][N_];     /* [row][column] */
    int i, j, k;
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < N_; ++j) {
            ar[i][j] = s->pK[i * N_ + j] - w2 * s->pM[i * N_ + j];
            ai[i][j] = w * s->pC[i * N_ + j];
            if (dz) {
                ar[i][j] = ar[i][j] + dz->re[s->perm[i] * N_ + j];
                ai[i][j] = ai[i][j] + dz->im[s->perm[i] * N_ + j];
            }
        }
        rid[i] = bits_(w) * 0 + i;
    }
    for (k = 0; k < N_; ++k) {
        vd_ best = ar[k][k] * ar[k][k] + ai[k][k] * ai[k][k], d, inv_r, inv_i;
        vl_ piv = rid[0] * 0 + k;
        for (i = k + 1; i < N_; ++i) {
            const vd_ m = ar[i][k] * ar[i][k] + ai[i][k] * ai[i][k];
            const vl_ gt = GT_(m, best);
            piv = sell_(gt, piv * 0 + i, piv);
            best = sel_(gt, m, best);
        }
        for (i = k + 1; i < N_; ++i) {
            const vl_ sw = EQ_(piv, i);
            vl_ t;
            if (!any_(sw))
                continue;
            for (j = 0; j < N_; ++j) {     /* whole rows: the L part moves with them */
                vd_ x = ar[k][j];
                ar[k][j] = sel_(sw, ar[i][j], x);
                ar[i][j] = sel_(sw, x, ar[i][j]);
                x = ai[k][j];
                ai[k][j] = sel_(sw, ai[i][j], x);
                ai[i][j] = sel_(sw, x, ai[i][j]);
            }
            t = rid[k];
            rid[k] = sell_(sw, rid[i], t);
            rid[i] = sell_(sw, t, rid[i]);
        }
        d = 1.0 / best;
        inv_r = ar[k][k] * d;
        inv_i = -ai[k][k] * d;
        ar[k][k] = inv_r;
        ai[k][k] = inv_i;
        for (i = k + 1; i < N_; ++i) {
            const vd_ lr = ar[i][k] * inv_r - ai[i][k] * inv_i;
            const vd_ li = ar[i][k] * inv_i + ai[i][k] * inv_r;
            ar[i][k] = lr;
            ai[i][k] = li;
            for (j = k + 1; j < N_; ++j) {
                ar[i][j] = ar[i][j] - lr * ar[k][j] + li * ai[k][j];
                ai[i][j] = ai[i][j] - lr * ai[k][j] - li * ar[k][j];
            }
        }
    }
    for (j = 0; j < N_; ++j)
        for (i = 0; i < N_; ++i) {
            lu->re[j][i] = ar[i][j];
            lu->im[j][i] = ai[i][j];
        }
}

/* After a per-lane pivoted block: keep the last lane's row order for the next blocks. */
static void adopt_order_(set_ *restrict s, const vl_ rid[N_])
{
    int perm[N_], r;
    for (r = 0; r < N_; ++r) {
        long long v[L_];
        memcpy(v, &rid[r], sizeof v);
        perm[r] = s->perm[v[L_ - 1]];
    }
    memcpy(s->perm, perm, sizeof perm);
    set_permute_(s);
}

#ifdef ISORIDE_SYMMETRIC
/* Left-looking LDL^T of the symmetric Z, rows and columns in the elimination order ORD_,
 * structural zeros skipped: threshold pivoting without exchanges. Column j is formed from the
 * lower triangle and updated with the columns k < j whose L[j][k] can be nonzero, using
 * U[k][j] = d_k L[j][k], stored (with L and 1 / d_j) in the LU layout. Returns nonzero when
 * some lane has a multiplier |L[i][j]| above ISORIDE_THRESHOLD or a pivot whose squared
 * modulus is not a normal double (zero, subnormal, infinite or NaN, so that 1 / |d|^2 would
 * not be finite): the factors are then void and the block goes to partial pivoting. */
static INLINE_ int factor_symmetric_(const set_ *restrict s, vd_ w, vd_ w2, const dz_ *restrict dz,
    lu_ *restrict lu)
{
    const vd_ zero = w * 0.0;
    vl_ bad = GT_(w, w + 1.0);     /* all false */
    int i, j, k;
    UNROLL_
    for (j = 0; j < N_; ++j) {
        const int qj = ORD_(j);
        vd_ ar[N_], ai[N_], mj, lim, d, inv_r, inv_i;
        UNROLL_
        for (i = j; i < N_; ++i) {
            const int qi = ORD_(i), e = qi * N_ + qj;
            if (NZ_(k, qi, qj) && NZ_(m, qi, qj))
                ar[i] = s->K[e] - w2 * s->M[e];
            else if (NZ_(k, qi, qj))
                ar[i] = zero + s->K[e];
            else if (NZ_(m, qi, qj))
                ar[i] = -(w2 * s->M[e]);
            else
                ar[i] = zero;
            ai[i] = NZ_(c, qi, qj) ? w * s->C[e] : zero;
            if (dz && (NZ_(k, qi, qj) || NZ_(m, qi, qj) || NZ_(c, qi, qj))) {   /* (zero elsewhere: */
                ar[i] = ar[i] + dz->re[e];                                   /* structure_covers_) */
                ai[i] = ai[i] + dz->im[e];
            }
        }
        UNROLL_
        for (k = 0; k < j; ++k) {
            if (NZL_(j, k)) {
                const vd_ ur = lu->re[j][k], ui = lu->im[j][k];
                UNROLL_
                for (i = j; i < N_; ++i)
                    if (NZL_(i, k)) {
                        const vd_ lr = lu->re[k][i], li = lu->im[k][i];
                        ar[i] = ar[i] - lr * ur + li * ui;
                        ai[i] = ai[i] - lr * ui - li * ur;
                    }
            }
        }
        mj = ar[j] * ar[j] + ai[j] * ai[j];
        lim = (ISORIDE_THRESHOLD * ISORIDE_THRESHOLD) * mj;
        bad |= ~(GE_(mj, zero + DBL_MIN) & GE_(zero + DBL_MAX, mj));   /* 1 / mj finite; NaN refused too */
        UNROLL_
        for (i = j + 1; i < N_; ++i)
            if (NZL_(i, j))
                bad |= ~GE_(lim, ar[i] * ar[i] + ai[i] * ai[i]);
        d = 1.0 / mj;
        inv_r = ar[j] * d;
        inv_i = -ai[j] * d;
        lu->re[j][j] = inv_r;
        lu->im[j][j] = inv_i;
        UNROLL_
        for (i = j + 1; i < N_; ++i)
            if (NZL_(i, j)) {
                lu->re[i][j] = ar[i];             /* U[j][i] = d_j L[i][j] */
                lu->im[i][j] = ai[i];
                lu->re[j][i] = ar[i] * inv_r - ai[i] * inv_i;
                lu->im[j][i] = ar[i] * inv_i + ai[i] * inv_r;
            }
        BARRIER_();
    }
    return any_(bad);
}

#endif

/* Right-hand side in the DOF order: input `in` alone (in >= 0), or the road through the
 * wheelbase filter (in < 0): input 0 + input 1 * (cr + i ci). Rows that are structurally
 * zero for the road are set to zero without arithmetic. */
static INLINE_ void rhs_(const set_ *restrict s, int in, vd_ w, vd_ cr, vd_ ci, vd_ br[N_], vd_ bi[N_])
{
    int i;
    UNROLL_
    for (i = 0; i < N_; ++i) {
        if (in < 0 && !((ROAD_ROWS_ >> i) & 1u)) {
            br[i] = w * 0.0;
            bi[i] = w * 0.0;
        } else if (in < 0) {
            const double k0 = s->Kh[i * NI_], k1 = s->Kh[i * NI_ + 1];
            const double c0 = s->Ch[i * NI_], c1 = s->Ch[i * NI_ + 1];
            br[i] = k0 + k1 * cr - w * (c1 * ci);
            bi[i] = w * c0 + k1 * ci + w * (c1 * cr);
        } else {
            br[i] = s->Kh[i * NI_ + in] + w * 0.0;
            bi[i] = w * s->Ch[i * NI_ + in];
        }
    }
}

/* Rows of b in the order a pivoted block left them: b'[r] = b[rid[r]] per lane. */
static INLINE_ void rhs_reorder_(const vl_ rid[N_], vd_ br[N_], vd_ bi[N_])
{
    vd_ tr[N_], ti[N_];
    int r, i;
    UNROLL_
    for (r = 0; r < N_; ++r) {
        tr[r] = br[0];
        ti[r] = bi[0];
        UNROLL_
        for (i = 1; i < N_; ++i) {
            const vl_ m = EQ_(rid[r], i);
            tr[r] = sel_(m, br[i], tr[r]);
            ti[r] = sel_(m, bi[i], ti[r]);
        }
    }
    memcpy(br, tr, sizeof tr);
    memcpy(bi, ti, sizeof ti);
}

/* Solve with the factors: forward with L, back with U; b is overwritten by x. With `sparse`
 * (a constant: the symmetric path's factors) the structural zeros of L and U are skipped and
 * forward substitution starts where b does: rows is the bit mask of b's rows that can be
 * nonzero. */
static INLINE_ void substitute_(const lu_ *restrict lu, int sparse, unsigned long long rows, vd_ br[N_],
    vd_ bi[N_])
{
    int i, j, k;
    UNROLL_
    for (k = 0; k < N_; ++k)
        UNROLL_
        for (i = k + 1; i < N_; ++i)
            if (!sparse || (((rows >> k) & 1u) && NZL_(i, k))) {
                const vd_ lr = lu->re[k][i], li = lu->im[k][i];
                rows |= 1ull << i;
                br[i] = br[i] - lr * br[k] + li * bi[k];
                bi[i] = bi[i] - lr * bi[k] - li * br[k];
            }
    BARRIER_();
    UNROLL_
    for (i = N_ - 1; i >= 0; --i) {
        vd_ tr = br[i], ti = bi[i];
        UNROLL_
        for (j = N_ - 1; j > i; --j)      /* x[i + 1], the latest, last: a short dependency chain */
            if (!sparse || NZL_(j, i)) {
                const vd_ ur = lu->re[j][i], ui = lu->im[j][i];
                tr = tr - ur * br[j] + ui * bi[j];
                ti = ti - ur * bi[j] - ui * br[j];
            }
        br[i] = tr * lu->re[i][i] - ti * lu->im[i][i];
        bi[i] = tr * lu->im[i][i] + ti * lu->re[i][i];
    }
}

/* Factor one block of Z + dZ (dZ NULL: Z): by the symmetric path where the topology has one,
 * the set allows it (not dense) and its threshold holds in every lane (after a refusal it rests
 * RETRY_ blocks); else in the set's row order where partial pivoting agrees in every lane; else
 * with pivots per lane. Returns the PATH_ taken; for PATH_PIVOTED_ rid holds the rows, and
 * adopt_order_ follows once the block is solved. */
#ifdef ISORIDE_STATS
long isoride_pivoted_blocks, isoride_symmetric_blocks;
#endif
static INLINE_ int factor_dz_(set_ *restrict s, vd_ w, const dz_ *restrict dz, lu_ *restrict lu, vl_ rid[N_])
{
    const vd_ w2 = w * w;
#ifdef ISORIDE_SYMMETRIC
    if (s->wait == 0 && !s->dense) {
        if (!factor_symmetric_(s, w, w2, dz, lu)) {
#ifdef ISORIDE_STATS
            ++isoride_symmetric_blocks;
#endif
            return PATH_SYMMETRIC_;
        }
        s->wait = RETRY_;
    } else if (s->wait > 0) {
        --s->wait;
    }
#endif
    if (!factor_fixed_(s, w, w2, dz, lu))
        return PATH_ORDER_;
#ifdef ISORIDE_STATS
    ++isoride_pivoted_blocks;
#endif
    factor_pivoting_(s, w, w2, dz, lu, rid);
    return PATH_PIVOTED_;
}

static INLINE_ int factor_(set_ *restrict s, vd_ w, lu_ *restrict lu, vl_ rid[N_])
{
    return factor_dz_(s, w, NULL, lu, rid);
}

/* x = Z^-1 b with the block's factors: b (DOF order) is brought into the factors' row order,
 * solved and overwritten by x. rows: the bit mask of b's rows that can be nonzero. */
static INLINE_ void solve_(const set_ *restrict s, int path, const lu_ *restrict lu, const vl_ rid[N_],
    unsigned long long rows, vd_ br[N_], vd_ bi[N_])
{
    vd_ tr[N_], ti[N_];
    int r;
#ifdef ISORIDE_SYMMETRIC
    if (path == PATH_SYMMETRIC_) {          /* P Z P^T (P x) = P b, P the constant order */
        unsigned long long ordered = 0;
        UNROLL_
        for (r = 0; r < N_; ++r) {
            tr[r] = br[ORD_(r)];
            ti[r] = bi[ORD_(r)];
            ordered |= ((rows >> ORD_(r)) & 1ull) << r;
        }
        substitute_(lu, 1, ordered, tr, ti);
        UNROLL_
        for (r = 0; r < N_; ++r) {
            br[ORD_(r)] = tr[r];
            bi[ORD_(r)] = ti[r];
        }
        return;
    }
#endif
    (void)rows;
    UNROLL_
    for (r = 0; r < N_; ++r) {              /* P Z x = P b, P the set's row order */
        tr[r] = br[s->perm[r]];
        ti[r] = bi[s->perm[r]];
    }
    if (path == PATH_PIVOTED_)
        rhs_reorder_(rid, tr, ti);
    substitute_(lu, 0, ~0ull, tr, ti);
    memcpy(br, tr, sizeof tr);
    memcpy(bi, ti, sizeof ti);
}

/* ---- Frequency blocks ------------------------------------------------------------------ */
/* Lane data of block k0: w (rad/s), road PSD, trapezoid weight (0 past the grid's end). */
typedef struct {
    vd_ w, g, dt;
    int count;    /* lanes in the grid */
} block_;

static INLINE_ void block_load_(block_ *restrict blk, size_t k0, size_t nfreq, const double *restrict f_hz,
    const double *restrict road_psd)
{
    double w[L_], g[L_], dt[L_];
    int l;
    if (k0 > 0 && k0 + L_ < nfreq) {      /* inside the grid: whole vectors, no edge cases */
        vd_ f, lo, hi;
        memcpy(&f, f_hz + k0, sizeof f);
        memcpy(&lo, f_hz + k0 - 1, sizeof lo);
        memcpy(&hi, f_hz + k0 + 1, sizeof hi);
        blk->w = 6.283185307179586 * f;
        blk->dt = 0.5 * (hi - lo);
        if (road_psd)
            memcpy(&blk->g, road_psd + k0, sizeof blk->g);
        else
            blk->g = 0.0 * f;
        blk->count = L_;
        return;
    }
    blk->count = 0;
    UNROLL_
    for (l = 0; l < L_; ++l) {
        const size_t k = k0 + (size_t)l < nfreq ? k0 + (size_t)l : nfreq - 1;
        const size_t lo = k > 0 ? k - 1 : 0, hi = k + 1 < nfreq ? k + 1 : nfreq - 1;
        w[l] = 6.283185307179586 * f_hz[k];
        g[l] = road_psd ? road_psd[k] : 0.0;
        /* trapezoid rule as a weighted sum: weight (f[k+1] - f[k-1]) / 2, halved at the ends */
        dt[l] = k0 + (size_t)l < nfreq ? 0.5 * (f_hz[hi] - f_hz[lo]) : 0.0;
        blk->count += k0 + (size_t)l < nfreq;
    }
    memcpy(&blk->w, w, sizeof w);
    memcpy(&blk->g, g, sizeof g);
    memcpy(&blk->dt, dt, sizeof dt);
}

/* PSD of one block |w^2 x|^2 G (one vector per DOF) into S (rows of n; may be NULL) and
 * the rms sums acc. */
static INLINE_ void block_store_(const block_ *restrict blk, const vd_ v[N_], size_t k0, double *restrict S,
    vd_ acc[N_])
{
    int i, l;
    UNROLL_
    for (i = 0; i < N_; ++i)
        acc[i] += blk->dt * v[i];
    if (!S)
        return;
#if TRANSPOSE8_
    if (blk->count == L_) {           /* 8 x 8 register transpose: one whole row per frequency */
        vd_ a[8], b[8], c;
        int r;
        UNROLL_
        for (r = 0; r < 4; ++r) {     /* pairs of DOFs interleaved */
            a[2 * r] = SHUF_(v[2 * r], v[2 * r + 1], 0, 8, 2, 10, 4, 12, 6, 14);
            a[2 * r + 1] = SHUF_(v[2 * r], v[2 * r + 1], 1, 9, 3, 11, 5, 13, 7, 15);
        }
        UNROLL_
        for (r = 0; r < 2; ++r) {     /* then pairs of pairs: b[4 r + m] holds lanes m, m + 4 */
            b[4 * r] = SHUF_(a[4 * r], a[4 * r + 2], 0, 1, 8, 9, 4, 5, 12, 13);
            b[4 * r + 2] = SHUF_(a[4 * r], a[4 * r + 2], 2, 3, 10, 11, 6, 7, 14, 15);
            b[4 * r + 1] = SHUF_(a[4 * r + 1], a[4 * r + 3], 0, 1, 8, 9, 4, 5, 12, 13);
            b[4 * r + 3] = SHUF_(a[4 * r + 1], a[4 * r + 3], 2, 3, 10, 11, 6, 7, 14, 15);
        }
        UNROLL_
        for (r = 0; r < 4; ++r) {     /* halves: frequency r and r + 4 */
            c = SHUF_(b[r], b[r + 4], 0, 1, 2, 3, 8, 9, 10, 11);
            memcpy(S + (k0 + (size_t)r) * N_, &c, sizeof c);
            c = SHUF_(b[r], b[r + 4], 4, 5, 6, 7, 12, 13, 14, 15);
            memcpy(S + (k0 + (size_t)r + 4) * N_, &c, sizeof c);
        }
        return;
    }
#endif
    {
        double t[N_][L_];
        memcpy(t, v, sizeof t);
        UNROLL_
        for (l = 0; l < blk->count; ++l)
            UNROLL_
            for (i = 0; i < N_; ++i)
                S[(k0 + (size_t)l) * N_ + (size_t)i] = t[i][l];
    }
}

static void rms_out_(const vd_ acc[N_], double *restrict rms)
{
    double t[N_][L_];
    int i, l;
    memcpy(t, acc, sizeof t);
    UNROLL_
    for (i = 0; i < N_; ++i) {
        double sum = 0.0;
        UNROLL_
        for (l = 0; l < L_; ++l)
            sum += t[i][l];
        rms[i] = sqrt(sum);
    }
}

/* One parameter set over the grid: PSD rows (may be NULL) and rms. */
static void psd_one_(const double *restrict params, size_t nfreq, const double *restrict f_hz,
    const double *restrict road_psd, double speed, double *restrict S, double *restrict rms)
{
    set_ s;
    lu_ lu;
    block_ blk;
    vd_ acc[N_], br[N_], bi[N_];
    vl_ rid[N_];
    const double delay = params[ISORIDE_WHEELBASE] / speed;
    size_t k0;
    int i;
    set_init_(&s, params);
    UNROLL_
    for (i = 0; i < N_; ++i)
        acc[i] = splat_(0.0);
    for (k0 = 0; k0 < nfreq; k0 += L_) {
        vd_ sn, cs, w2;
        int path;
        block_load_(&blk, k0, nfreq, f_hz, road_psd);
#if defined(__GNUC__) || defined(__clang__)
        if (S && k0 + 4 * L_ < nfreq) {    /* the output lines four blocks on, for writing */
            UNROLL_
            for (i = 0; i < L_ * N_; i += 8)
                __builtin_prefetch(S + (k0 + 4 * L_) * N_ + i, 1, 3);
        }
#endif
        sincos_(blk.w * delay, &sn, &cs);
        path = factor_(&s, blk.w, &lu, rid);
        rhs_(&s, -1, blk.w, cs, -sn, br, bi);      /* e^{-i w p/V} = cos - i sin */
        solve_(&s, path, &lu, rid, ROAD_ROWS_, br, bi);
        if (path == PATH_PIVOTED_)
            adopt_order_(&s, rid);
        w2 = blk.w * blk.w;
        UNROLL_
        for (i = 0; i < N_; ++i)
            br[i] = (w2 * w2 * blk.g) * (br[i] * br[i] + bi[i] * bi[i]);
        block_store_(&blk, br, k0, S, acc);
    }
    rms_out_(acc, rms);
}

/* ---- Exported functions (declared in the topology's header) ----------------------------- */
void ISORIDE_FN(matrices_batch)(size_t count, const double *params,
    double *M, double *C, double *K, double *Khat, double *Chat)
{
    size_t b;
    for (b = 0; b < count; ++b)
        ISORIDE_MATRICES(params + b * ISORIDE_NPARAM, M + b * N_ * N_, C + b * N_ * N_, K + b * N_ * N_,
            Khat + b * N_ * NI_, Chat + b * N_ * NI_);
}

int ISORIDE_FN(psd_batch)(size_t count, const double *params, size_t nfreq, const double *f_hz,
    const double *road_psd, double speed, double *S, double *rms, int nthreads)
{
    long b;
    if (nfreq == 0 || !(speed > 0.0))
        return -1;
    (void)nthreads;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 4) num_threads(nthreads > 0 ? nthreads : 1)
#endif
    for (b = 0; b < (long)count; ++b)
        psd_one_(params + (size_t)b * ISORIDE_NPARAM, nfreq, f_hz, road_psd, speed,
            S ? S + (size_t)b * nfreq * N_ : NULL, rms + (size_t)b * N_);
    return 0;
}

/* One parameter set's FRF: out (nfreq, n, nrhs, 2), nrhs = 1 (road at `speed`) or NINPUT. */
static void frf_one_(const double *restrict params, size_t nfreq, const double *restrict f_hz,
    int acceleration, double speed, double *restrict out)
{
    set_ s;
    lu_ lu;
    block_ blk;
    vl_ rid[N_];
    const int nrhs = speed > 0.0 ? 1 : NI_;
    const double delay = speed > 0.0 ? params[ISORIDE_WHEELBASE] / speed : 0.0;
    size_t k0;
    int i, l, r;
    set_init_(&s, params);
    for (k0 = 0; k0 < nfreq; k0 += L_) {
        vd_ br[N_], bi[N_], sn, cs, scale;
        int path;
        block_load_(&blk, k0, nfreq, f_hz, NULL);
        sincos_(blk.w * delay, &sn, &cs);
        scale = acceleration ? -(blk.w * blk.w) : blk.w * 0.0 + 1.0;
        path = factor_(&s, blk.w, &lu, rid);
        for (r = 0; r < nrhs; ++r) {
            double tr[N_][L_], ti[N_][L_];
            rhs_(&s, nrhs == 1 ? -1 : r, blk.w, cs, -sn, br, bi);
            if (nrhs == 1)      /* (two calls, so that each row mask is a constant) */
                solve_(&s, path, &lu, rid, ROAD_ROWS_, br, bi);
            else
                solve_(&s, path, &lu, rid, ~0ull, br, bi);
            for (i = 0; i < N_; ++i) {
                br[i] = scale * br[i];
                bi[i] = scale * bi[i];
            }
            memcpy(tr, br, sizeof tr);
            memcpy(ti, bi, sizeof ti);
            for (l = 0; l < blk.count; ++l)
                for (i = 0; i < N_; ++i) {
                    double *z = out + (((k0 + (size_t)l) * N_ + (size_t)i) * (size_t)nrhs + (size_t)r) * 2;
                    z[0] = tr[i][l];
                    z[1] = ti[i][l];
                }
        }
        if (path == PATH_PIVOTED_)
            adopt_order_(&s, rid);
    }
}

int ISORIDE_FN(frf_batch)(size_t count, const double *params, size_t nfreq, const double *f_hz,
    int acceleration, double speed, double *out, int nthreads)
{
    long b;
    const size_t nrhs = speed > 0.0 ? 1 : NI_;
    if (nfreq == 0)
        return -1;
    (void)nthreads;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 4) num_threads(nthreads > 0 ? nthreads : 1)
#endif
    for (b = 0; b < (long)count; ++b)
        frf_one_(params + (size_t)b * ISORIDE_NPARAM, nfreq, f_hz, acceleration, speed,
            out + (size_t)b * nfreq * N_ * nrhs * 2);
    return 0;
}

/* ---- Modal superposition, for long frequency grids -------------------------------------
 * With the state matrix's poles lam_m (one of each conjugate pair, Im > 0) and residues
 * P0[i][m] (front input) and P1[i][m] (rear), all n pairs:
 *   T_i(w) = sum_m P0 q_m + conj(P0) qb_m + e^{-i w p/V} (P1 q_m + conj(P1) qb_m),
 *   q_m = 1 / (i w - lam_m),  qb_m = 1 / (i w - conj(lam_m)),
 * so each pair costs two reciprocals per frequency and 4 multiply-adds per output and input.
 */
static void modal_one_(const double *restrict lam, const double *restrict res, double delay, size_t nfreq,
    const double *restrict f_hz, const double *restrict road_psd, double *restrict S, double *restrict rms)
{
    block_ blk;
    vd_ acc[N_], v[N_], sp[N_], dm[N_], sy[N_], dx[N_];
    size_t k0;
    int i, m;
    UNROLL_
    for (i = 0; i < N_; ++i)
        acc[i] = splat_(0.0);
    for (k0 = 0; k0 < nfreq; k0 += L_) {
        vd_ sn, cs, w2;
        block_load_(&blk, k0, nfreq, f_hz, road_psd);
        sincos_(blk.w * delay, &sn, &cs);
        sn = -sn;                                  /* e^{-i w p/V} = cs + i sn */
        UNROLL_
        for (m = 0; m < N_; ++m) {
            const double lr = lam[2 * m], li = lam[2 * m + 1];
            const vd_ a = blk.w - li, b = blk.w + li;
            const vd_ d1 = 1.0 / (lr * lr + a * a), d2 = 1.0 / (lr * lr + b * b);
            const vd_ x = -lr * d1, y = -a * d1, u = -lr * d2, vv = -b * d2;
            sp[m] = x + u;      /* q + qb, and the combinations conj(P) needs */
            dm[m] = vv - y;
            sy[m] = y + vv;
            dx[m] = x - u;
        }
        w2 = blk.w * blk.w;
        UNROLL_
        for (i = 0; i < N_; ++i) {
            vd_ t0r = splat_(0.0), t0i = t0r, t1r = t0r, t1i = t0r, tr, ti;
            const double *a0 = res + i * N_, *b0 = res + N_ * N_ + i * N_;
            const double *a1 = res + 2 * N_ * N_ + i * N_, *b1 = res + 3 * N_ * N_ + i * N_;
            UNROLL_
            for (m = 0; m < N_; ++m) {
                t0r += a0[m] * sp[m] + b0[m] * dm[m];
                t0i += a0[m] * sy[m] + b0[m] * dx[m];
                t1r += a1[m] * sp[m] + b1[m] * dm[m];
                t1i += a1[m] * sy[m] + b1[m] * dx[m];
            }
            tr = t0r + t1r * cs - t1i * sn;     /* front + rear * e^{-i w p/V} */
            ti = t0i + t1r * sn + t1i * cs;
            v[i] = (w2 * w2 * blk.g) * (tr * tr + ti * ti);
        }
        block_store_(&blk, v, k0, S, acc);
    }
    rms_out_(acc, rms);
}

int ISORIDE_FN(modal_psd_batch)(size_t count, const double *lam, const double *res, const double *delay,
    size_t nfreq, const double *f_hz, const double *road_psd, double *S, double *rms, int nthreads)
{
    long b;
    if (nfreq == 0)
        return -1;
    (void)nthreads;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 4) num_threads(nthreads > 0 ? nthreads : 1)
#endif
    for (b = 0; b < (long)count; ++b)
        modal_one_(lam + (size_t)b * 2 * N_, res + (size_t)b * 4 * N_ * N_, delay[b], nfreq, f_hz, road_psd,
            S ? S + (size_t)b * nfreq * N_ : NULL, rms + (size_t)b * N_);
    return 0;
}

#undef ORD_
#undef NZ_
#undef NZL_
#undef ROAD_ROWS_
#undef RETRY_
#undef UNROLL_
#undef TRANSPOSE8_
#undef SHUF_
#undef BARRIER_
#undef INLINE_
#undef N_
#undef NI_
#undef L_

#endif /* ISORIDE_SOLVER_H */
