/*
 * isoride_transfer.h: frequency response between named inputs and named outputs, batched.
 *
 * Included by a generated kernel source after isoride_solver.h, whose factorisation and
 * substitution it reuses, with the topology's signal functions:
 *
 *   #define ISORIDE_NSIGNAL   5                  named inputs: the NINPUT road inputs, then the loads
 *   #define ISORIDE_NLOAD     3                  loads (columns of B): NSIGNAL - NINPUT
 *   #define ISORIDE_NOUTPUT   40                 named outputs before the sprung-body point rows
 *   #define ISORIDE_LOADS     paper_iso2_loads   void f(const double *params, double *B), B (NDOF x loads)
 *   #define ISORIDE_OUTPUTS   paper_iso2_outputs void f(params, npoints, points, Cq, Cv, Ca, Du, Dud)
 *   #include "isoride_transfer.h"
 *
 * Per parameter set and frequency w = 2 pi f (rad/s), for each chosen input u and output y:
 *   Z(w) x = r(w),  Z = K - w^2 M + i w C,
 *   r = Khat[:, u] + i w Chat[:, u] for a road input, B[:, u - NINPUT] for a load,
 *   H[y][u] = (Cq + i w Cv - w^2 Ca)[y, :] x + (Du + i w Dud)[y, u],
 * with the block factorisation of isoride_solver.h (one SIMD block of frequencies per pass: 8
 * with AVX-512): one factorisation per block, one substitution per chosen input.
 *
 * Frequency-dependent mounts (transfer_mounts_batch): r isolator axes, each with its elongation
 * row a_m (NDOF), its output column d_m (one entry per output row) and a complex Delta_m(w) per
 * set and frequency (the mount's dynamic stiffness less the Kelvin-Voigt k + i w c that M, C, K
 * hold for that axis), enter as
 *   Z <- Z + sum_m a_m Delta_m a_m^T (in the assembly of each factor column),
 *   H[y][u] <- H[y][u] + sum_m d_m[y] Delta_m a_m^T x (in each output row's coefficients),
 * so that nothing leaves C per frequency; r = 0 is transfer_batch, unchanged.
 *
 * transfer_mounts_factored_batch takes each Delta_m in factored form instead, formed per set inside
 * the threads, per block of frequencies: within a group of sets sharing a mount's own parameters,
 *   Delta_m(w) = s_m G_g(w)[m] + t_m - i w c_m,
 * G (ngroup, nfreq, naxis, 2) shared by the sets whose group[b][m] is g, and s_m, t_m, c_m
 * (coef[b][m][0..2]) the set's own (fractional K* = k K1(w): s = k, G = K1, t = -k; Maxwell and
 * hydraulic K* = k + K_ref(w) - k_ref: s = 1, G = K_ref - k_ref, t = 0; a table: s = 1, G = K_tab,
 * t = -k; c the axis' Kelvin-Voigt damping). transfer_mounts_batch is its case G = delta, one
 * group per set, s = 1, t = c = 0 (Delta = G exactly).
 */
#ifndef ISORIDE_TRANSFER_H
#define ISORIDE_TRANSFER_H

#ifndef ISORIDE_SOLVER_H
#error "include isoride_solver.h first"
#endif
#if !defined(ISORIDE_NSIGNAL) || !defined(ISORIDE_NLOAD) || !defined(ISORIDE_NOUTPUT) || !defined(ISORIDE_LOADS) || \
    !defined(ISORIDE_OUTPUTS)
#error "define ISORIDE_NSIGNAL, ISORIDE_NLOAD, ISORIDE_NOUTPUT, ISORIDE_LOADS and ISORIDE_OUTPUTS first"
#endif
#if ISORIDE_NSIGNAL != ISORIDE_NINPUT + ISORIDE_NLOAD
#error "the named inputs must be the road inputs and then the loads: NSIGNAL = NINPUT + NLOAD"
#endif

#include <stdlib.h>

/* The solver header's short names (it undefines its own at its end). */
#define N_ ISORIDE_NDOF
#define NI_ ISORIDE_NINPUT
#define L_ ISORIDE_LANES
#if defined(__GNUC__) || defined(__clang__)
#define UNROLL_ _Pragma("GCC unroll 16")
#define INLINE_ __attribute__((always_inline)) inline
#else
#define UNROLL_
#define INLINE_
#endif
#define NS_ ISORIDE_NSIGNAL
#define NLOAD_ ISORIDE_NLOAD
#define MAXAXIS_ 64     /* frequency-dependent axes per call */

/* The output matrices of one parameter set (rows = NOUTPUT + 2 npoints), in one allocation. */
typedef struct {
    double *Cq, *Cv, *Ca, *Du, *Dud;
} signals_;

static double *signals_alloc_(size_t rows, signals_ *o)
{
    double *work = (double *)malloc(sizeof(double) * rows * (3 * N_ + 2 * NS_));
    o->Cq = o->Cv = o->Ca = o->Du = o->Dud = NULL;     /* (unused where the allocation failed) */
    if (work) {
        o->Cq = work;
        o->Cv = o->Cq + rows * N_;
        o->Ca = o->Cv + rows * N_;
        o->Du = o->Ca + rows * N_;
        o->Dud = o->Du + rows * NS_;
    }
    return work;
}

/* Right-hand side of named input u in the DOF order: a road input is the solver's own
 * (rhs_), a load a column of B. */
static INLINE_ void signal_rhs_(const set_ *restrict s, const double *restrict B, int u, vd_ w, vd_ br[N_],
    vd_ bi[N_])
{
    int i;
    if (u < NI_) {
        rhs_(s, u, w, w, w, br, bi);            /* (the wheelbase phase is unused for one input) */
        return;
    }
    UNROLL_
    for (i = 0; i < N_; ++i) {                  /* real (w * 0 + x broadcasts in registers) */
        br[i] = w * 0.0 + B[i * NLOAD_ + (u - NI_)];
        bi[i] = w * 0.0;
    }
}

/* The frequency-dependent axes of one parameter set (see the top of this file). */
typedef struct {
    size_t naxis;
    const double *a;            /* (naxis, N_): elongation rows a_m */
    const double *d;            /* (rows, naxis): output columns d_m */
    const double *g[MAXAXIS_];  /* per axis: G_m(w_k) of its group at g[m][k * naxis * 2], re and im */
    double s[MAXAXIS_], t[MAXAXIS_], c[MAXAXIS_];   /* Delta_m = s_m G_m + t_m - i w c_m */
    unsigned long long rows;    /* the DOFs some a_m moves, as a bit mask ... */
    int sup[N_], nsup;          /* ... and as a list */
    double *aa;                 /* (naxis, N_, N_) workspace: a_m[i] a_m[j] */
    unsigned char *active;      /* (nout) workspace: output y has a nonzero d_m[y] */
} mounts_;

/* One set's axes: a, d as above; G_m at stiffness + (group[m] nfreq naxis + m) 2 with the
 * coefficients coef[m] = (s_m, t_m, c_m), or (group and coef NULL) at stiffness + 2 m, the set's
 * own Delta_m, with s = 1 and t = c = 0. */
static void mounts_set_(mounts_ *restrict mt, size_t naxis, const double *a, const double *d, size_t nfreq,
    const double *stiffness, const int *group, const double *coef, size_t nout, const int *restrict out_index)
{
    size_t m, y;
    int i, j;
    mt->naxis = naxis;
    mt->a = a;
    mt->d = d;
    for (m = 0; m < naxis; ++m) {
        const size_t g = group ? (size_t)group[m] : 0;
        mt->g[m] = stiffness + (g * nfreq * naxis + m) * 2;
        mt->s[m] = coef ? coef[m * 3] : 1.0;
        mt->t[m] = coef ? coef[m * 3 + 1] : 0.0;
        mt->c[m] = coef ? coef[m * 3 + 2] : 0.0;
    }
    mt->rows = 0;
    mt->nsup = 0;
    for (m = 0; m < naxis; ++m)
        for (i = 0; i < N_; ++i) {
            if (a[m * N_ + (size_t)i] != 0.0)
                mt->rows |= 1ull << i;
            for (j = 0; j < N_; ++j)
                mt->aa[(m * N_ + (size_t)i) * N_ + (size_t)j] = a[m * N_ + (size_t)i] * a[m * N_ + (size_t)j];
        }
    for (i = 0; i < N_; ++i)
        if ((mt->rows >> i) & 1u)
            mt->sup[mt->nsup++] = i;
    for (y = 0; y < nout; ++y) {
        const double *row = d + (size_t)out_index[y] * naxis;
        mt->active[y] = 0;
        for (m = 0; m < naxis; ++m)
            mt->active[y] |= row[m] != 0.0;
    }
}

/* Delta_m = s_m G_m + t_m - i w c_m of block k0 in lanes (lanes past the grid's end repeat its
 * last point, as block_load_ does: w is the block's), and dZ = sum_m a_m Delta_m a_m^T on the rows
 * and columns the axes move (the rest of dz stays as the set's start left it: zero). */
static INLINE_ void mounts_block_(const mounts_ *restrict mt, size_t k0, size_t nfreq, vd_ w, vd_ dr[MAXAXIS_],
    vd_ di[MAXAXIS_], dz_ *restrict dz)
{
    const size_t naxis = mt->naxis;
    size_t m;
    int p, q, l;
    for (m = 0; m < naxis; ++m) {
        const double *gm = mt->g[m];
        double tr[L_], ti[L_];
        vd_ gr, gi;
        for (l = 0; l < L_; ++l) {
            const size_t k = k0 + (size_t)l < nfreq ? k0 + (size_t)l : nfreq - 1;
            tr[l] = gm[k * naxis * 2];
            ti[l] = gm[k * naxis * 2 + 1];
        }
        memcpy(&gr, tr, sizeof tr);
        memcpy(&gi, ti, sizeof ti);
        dr[m] = mt->s[m] * gr + mt->t[m];
        di[m] = mt->s[m] * gi - mt->c[m] * w;
    }
    for (p = 0; p < mt->nsup; ++p)
        for (q = 0; q <= p; ++q) {
            const size_t i = (size_t)mt->sup[p], j = (size_t)mt->sup[q];
            vd_ zr = splat_(0.0), zi = zr;
            for (m = 0; m < naxis; ++m) {
                const double c = mt->aa[(m * N_ + i) * N_ + j];
                zr = zr + c * dr[m];
                zi = zi + c * di[m];
            }
            dz->re[i * N_ + j] = zr;
            dz->im[i * N_ + j] = zi;
            dz->re[j * N_ + i] = zr;
            dz->im[j * N_ + i] = zi;
        }
}

/* One parameter set: out (nfreq, nout, nin, 2), interleaved re, im. Per block: factor once,
 * solve up to NS_ inputs, then per output row form (Cq - w^2 Ca) and w Cv once and project
 * every solved input onto it. With mounts (mt not NULL) Z and the output rows take their
 * corrections first; without (a constant NULL) the compiler drops that code. */
static INLINE_ void transfer_core_(const double *restrict params, size_t nfreq, const double *restrict f_hz,
    size_t npoints, const double *restrict points, size_t nin, const int *restrict in_index, size_t nout,
    const int *restrict out_index, const signals_ *restrict o, const mounts_ *restrict mt, double *restrict out)
{
    set_ s;
    lu_ lu;
    block_ blk;
    dz_ dz;
    vl_ rid[N_];
    vd_ xr[NS_][N_], xi[NS_][N_], dr[MAXAXIS_], di[MAXAXIS_];
    double B[N_ * (NLOAD_ > 0 ? NLOAD_ : 1)];
    size_t k0, c0, c, y, m;
    int i, l;
    set_init_(&s, params);
    ISORIDE_LOADS(params, B);
    ISORIDE_OUTPUTS(params, npoints, points, o->Cq, o->Cv, o->Ca, o->Du, o->Dud);
    if (mt) {
        memset(&dz, 0, sizeof dz);
        s.dense = !structure_covers_(mt->rows);
    }
    for (k0 = 0; k0 < nfreq; k0 += L_) {
        const vd_ zero = splat_(0.0);
        vd_ w2;
        int path;
        block_load_(&blk, k0, nfreq, f_hz, NULL);
        w2 = blk.w * blk.w;
        if (mt) {
            mounts_block_(mt, k0, nfreq, blk.w, dr, di, &dz);
            path = factor_dz_(&s, blk.w, &dz, &lu, rid);
        } else {
            path = factor_(&s, blk.w, &lu, rid);
        }
        for (c0 = 0; c0 < nin; c0 += NS_) {     /* inputs in groups of at most NS_ */
            const size_t nc = nin - c0 < NS_ ? nin - c0 : NS_;
            for (c = 0; c < nc; ++c) {
                const int u = in_index[c0 + c];
                signal_rhs_(&s, B, u, blk.w, xr[c], xi[c]);
                solve_(&s, path, &lu, rid, ~0ull, xr[c], xi[c]);   /* (u varies at run time: no row skipping) */
            }
            for (y = 0; y < nout; ++y) {        /* project the solved inputs onto output row y */
                const size_t row = (size_t)out_index[y];
                const double *cq = o->Cq + row * N_, *cv = o->Cv + row * N_, *ca = o->Ca + row * N_;
                vd_ a[N_], b[N_];
                UNROLL_
                for (i = 0; i < N_; ++i) {
                    a[i] = cq[i] - w2 * ca[i];
                    b[i] = blk.w * cv[i];
                }
                if (mt && mt->active[y]) {      /* + sum_m d_m[y] Delta_m a_m^T */
                    const double *dm = mt->d + row * mt->naxis;
                    for (m = 0; m < mt->naxis; ++m) {
                        const vd_ cr = dm[m] * dr[m], ci = dm[m] * di[m];
                        const double *am = mt->a + m * N_;
                        UNROLL_
                        for (i = 0; i < N_; ++i) {      /* (every DOF: a and b stay in registers) */
                            a[i] = a[i] + cr * am[i];
                            b[i] = b[i] + ci * am[i];
                        }
                    }
                }
                for (c = 0; c < nc; ++c) {
                    const size_t u = (size_t)in_index[c0 + c];
                    /* two partial sums each, for shorter dependency chains */
                    vd_ yr = zero + o->Du[row * NS_ + u], yi = blk.w * o->Dud[row * NS_ + u], zr = zero, zi = zero;
                    double tr[L_], ti[L_];
                    UNROLL_
                    for (i = 0; i + 1 < N_; i += 2) {
                        yr = yr + a[i] * xr[c][i] - b[i] * xi[c][i];
                        yi = yi + a[i] * xi[c][i] + b[i] * xr[c][i];
                        zr = zr + a[i + 1] * xr[c][i + 1] - b[i + 1] * xi[c][i + 1];
                        zi = zi + a[i + 1] * xi[c][i + 1] + b[i + 1] * xr[c][i + 1];
                    }
                    if (N_ % 2) {
                        yr = yr + a[N_ - 1] * xr[c][N_ - 1] - b[N_ - 1] * xi[c][N_ - 1];
                        yi = yi + a[N_ - 1] * xi[c][N_ - 1] + b[N_ - 1] * xr[c][N_ - 1];
                    }
                    yr = yr + zr;
                    yi = yi + zi;
                    memcpy(tr, &yr, sizeof tr);
                    memcpy(ti, &yi, sizeof ti);
                    for (l = 0; l < blk.count; ++l) {
                        double *z = out + (((k0 + (size_t)l) * nout + y) * nin + c0 + c) * 2;
                        z[0] = tr[l];
                        z[1] = ti[l];
                    }
                }
            }
        }
        if (path == PATH_PIVOTED_)
            adopt_order_(&s, rid);
    }
}

static void transfer_one_(const double *restrict params, size_t nfreq, const double *restrict f_hz,
    size_t npoints, const double *restrict points, size_t nin, const int *restrict in_index, size_t nout,
    const int *restrict out_index, const signals_ *restrict o, double *restrict out)
{
    transfer_core_(params, nfreq, f_hz, npoints, points, nin, in_index, nout, out_index, o, NULL, out);
}

static void transfer_mounted_one_(const double *restrict params, size_t nfreq, const double *restrict f_hz,
    size_t npoints, const double *restrict points, size_t nin, const int *restrict in_index, size_t nout,
    const int *restrict out_index, const signals_ *restrict o, const mounts_ *restrict mt, double *restrict out)
{
    transfer_core_(params, nfreq, f_hz, npoints, points, nin, in_index, nout, out_index, o, mt, out);
}

/* The exported functions: the checks, then the sets over the threads, each thread with its own
 * workspace (naxis = 0: no mounts, and axes, dout, stiffness, group, coef unused). With group and
 * coef NULL, stiffness is each set's own Delta (count, nfreq, naxis, 2); else G (ngroup, nfreq,
 * naxis, 2), group (count, naxis) and coef (count, naxis, 3). */
static int transfer_run_(size_t count, const double *params, size_t nfreq, const double *f_hz, size_t npoints,
    const double *points, size_t nin, const int *in_index, size_t nout, const int *out_index, size_t naxis,
    const double *axes, const double *dout, size_t ngroup, const double *stiffness, const int *group,
    const double *coef, double *out, int nthreads)
{
    const size_t rows = ISORIDE_NOUTPUT + 2 * npoints;
    long b;
    int failed = 0;
    size_t k;
    if (nfreq == 0 || nin == 0 || nout == 0 || naxis > MAXAXIS_)
        return -1;
    if (naxis > 0 && (!axes || !dout || !stiffness || !group != !coef))
        return -1;
    if (naxis > 0 && group)
        for (k = 0; k < count * naxis; ++k)
            if (group[k] < 0 || (size_t)group[k] >= ngroup)
                return -1;
    for (k = 0; k < nin; ++k)
        if (in_index[k] < 0 || in_index[k] >= NS_)
            return -1;
    for (k = 0; k < nout; ++k)
        if (out_index[k] < 0 || (size_t)out_index[k] >= rows)
            return -1;
    (void)nthreads;
#ifdef _OPENMP
#pragma omp parallel num_threads(nthreads > 0 ? nthreads : 1) reduction(| : failed)
#endif
    {
        signals_ o;
        mounts_ mt;
        double *work = signals_alloc_(rows, &o);
        double *aa = naxis ? (double *)malloc(sizeof(double) * naxis * N_ * N_) : NULL;
        unsigned char *active = naxis ? (unsigned char *)malloc(nout) : NULL;
        const int ok = work && (!naxis || (aa && active));
        if (!ok)
            failed = 1;
        mt.aa = aa;
        mt.active = active;
#ifdef _OPENMP
#pragma omp for schedule(dynamic, 4)
#endif
        for (b = 0; b < (long)count; ++b) {
            double *ob = out + (size_t)b * nfreq * nout * nin * 2;
            if (!ok)
                continue;
            if (naxis) {
                if (group)
                    mounts_set_(&mt, naxis, axes + (size_t)b * naxis * N_, dout + (size_t)b * rows * naxis, nfreq,
                        stiffness, group + (size_t)b * naxis, coef + (size_t)b * naxis * 3, nout, out_index);
                else
                    mounts_set_(&mt, naxis, axes + (size_t)b * naxis * N_, dout + (size_t)b * rows * naxis, nfreq,
                        stiffness + (size_t)b * nfreq * naxis * 2, NULL, NULL, nout, out_index);
                transfer_mounted_one_(params + (size_t)b * ISORIDE_NPARAM, nfreq, f_hz, npoints, points, nin,
                    in_index, nout, out_index, &o, &mt, ob);
            } else {
                transfer_one_(params + (size_t)b * ISORIDE_NPARAM, nfreq, f_hz, npoints, points, nin, in_index,
                    nout, out_index, &o, ob);
            }
        }
        free(active);
        free(aa);
        free(work);
    }
    return failed ? -2 : 0;
}

int ISORIDE_FN(transfer_batch)(size_t count, const double *params, size_t nfreq, const double *f_hz,
    size_t npoints, const double *points, size_t nin, const int *in_index, size_t nout, const int *out_index,
    double *out, int nthreads)
{
    return transfer_run_(count, params, nfreq, f_hz, npoints, points, nin, in_index, nout, out_index, 0, NULL,
        NULL, 0, NULL, NULL, NULL, out, nthreads);
}

int ISORIDE_FN(transfer_mounts_batch)(size_t count, const double *params, size_t nfreq, const double *f_hz,
    size_t npoints, const double *points, size_t nin, const int *in_index, size_t nout, const int *out_index,
    size_t naxis, const double *axes, const double *dout, const double *delta, double *out, int nthreads)
{
    return transfer_run_(count, params, nfreq, f_hz, npoints, points, nin, in_index, nout, out_index, naxis,
        axes, dout, count, delta, NULL, NULL, out, nthreads);
}

/* transfer_mounts_batch with each Delta_m in factored form (see the top of this file): stiffness
 * G (ngroup, nfreq, naxis, 2), group (count, naxis) indices into G's first axis, coef (count,
 * naxis, 3) the (s, t, c) of each set and axis. -1 also for a group index outside 0 .. ngroup - 1. */
int ISORIDE_FN(transfer_mounts_factored_batch)(size_t count, const double *params, size_t nfreq,
    const double *f_hz, size_t npoints, const double *points, size_t nin, const int *in_index, size_t nout,
    const int *out_index, size_t naxis, const double *axes, const double *dout, size_t ngroup,
    const double *stiffness, const int *group, const double *coef, double *out, int nthreads)
{
    if (naxis > 0 && (!group || !coef))
        return -1;
    return transfer_run_(count, params, nfreq, f_hz, npoints, points, nin, in_index, nout, out_index, naxis,
        axes, dout, ngroup, stiffness, group, coef, out, nthreads);
}

#undef UNROLL_
#undef INLINE_
#undef N_
#undef NI_
#undef L_
#undef NS_
#undef NLOAD_
#undef MAXAXIS_
#endif /* ISORIDE_TRANSFER_H */
