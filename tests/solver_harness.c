/*
 * The hand-written solver (csrc/isoride_solver.h) on its own, with matrices read from the
 * parameter vector: params = [M (n*n), C (n*n), K (n*n), Khat (n*m), Chat (n*m), p], all
 * row-major. Compile with -DTEST_NDOF=n -DTEST_NINPUT=m. Reads from stdin
 *   mode count nfreq  (mode 0: frf_batch per input, 1: frf_batch at a speed, 2: psd_batch,
 *                      3: modal_psd_batch)
 *   then per mode: params (count * NPARAM) [speed] f (nfreq) [road (nfreq)]
 *   (mode 3: lam (count * 2n), res (count * 4n^2), delay (count), f, road)
 * and prints every output number. Built with -DISORIDE_STATS it also writes to stderr how many
 * blocks of frequencies the symmetric path and per-lane pivoting took.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NPARAM_ (3 * TEST_NDOF * TEST_NDOF + 2 * TEST_NDOF * TEST_NINPUT + 1)

static void test_matrices(const double *params, double *M, double *C, double *K, double *Khat, double *Chat)
{
    const size_t nn = TEST_NDOF * TEST_NDOF, nm = TEST_NDOF * TEST_NINPUT;
    memcpy(M, params, sizeof(double) * nn);
    memcpy(C, params + nn, sizeof(double) * nn);
    memcpy(K, params + 2 * nn, sizeof(double) * nn);
    memcpy(Khat, params + 3 * nn, sizeof(double) * nm);
    memcpy(Chat, params + 3 * nn + nm, sizeof(double) * nm);
}

#define ISORIDE_PREFIX test_
#define ISORIDE_NDOF TEST_NDOF
#define ISORIDE_NINPUT TEST_NINPUT
#define ISORIDE_NPARAM NPARAM_
#define ISORIDE_WHEELBASE (NPARAM_ - 1)
#define ISORIDE_MATRICES test_matrices
#include "isoride_solver.h"

static double *read_doubles(size_t n)
{
    double *a = malloc(sizeof(double) * (n ? n : 1));
    size_t i;
    if (!a)
        exit(4);
    for (i = 0; i < n; ++i)
        if (scanf("%lf", &a[i]) != 1)
            exit(2);
    return a;
}

static void print(const double *a, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i)
        printf("%.17g\n", a[i]);
}

int main(void)
{
    int mode;
    size_t count, nfreq, n = TEST_NDOF;
    if (scanf("%d %zu %zu", &mode, &count, &nfreq) != 3)
        return 2;
    if (mode == 3) {
        double *lam = read_doubles(count * 2 * n), *res = read_doubles(count * 4 * n * n);
        double *delay = read_doubles(count), *f = read_doubles(nfreq), *road = read_doubles(nfreq);
        double *S = malloc(sizeof(double) * count * nfreq * n), *rms = malloc(sizeof(double) * count * n);
        if (test_modal_psd_batch(count, lam, res, delay, nfreq, f, road, S, rms, 1) != 0)
            return 3;
        print(S, count * nfreq * n);
        print(rms, count * n);
        free(lam), free(res), free(delay), free(f), free(road), free(S), free(rms);
        return 0;
    }
    {
        double *params = read_doubles(count * NPARAM_), speed = 0.0, *f, *road = NULL;
        if (mode != 0 && scanf("%lf", &speed) != 1)
            return 2;
        f = read_doubles(nfreq);
        if (mode == 2) {
            double *S = malloc(sizeof(double) * count * nfreq * n), *rms = malloc(sizeof(double) * count * n);
            road = read_doubles(nfreq);
            if (test_psd_batch(count, params, nfreq, f, road, speed, S, rms, 1) != 0)
                return 3;
            print(S, count * nfreq * n);
            print(rms, count * n);
            free(S), free(rms);
        } else {
            const size_t nrhs = mode == 1 ? 1 : TEST_NINPUT, size = count * nfreq * n * nrhs * 2;
            double *out = malloc(sizeof(double) * size);
            if (test_frf_batch(count, params, nfreq, f, 0, speed, out, 1) != 0)
                return 3;
            print(out, size);
            free(out);
        }
        free(params), free(f), free(road);
    }
#ifdef ISORIDE_STATS
    fprintf(stderr, "blocks symmetric %ld pivoted %ld lanes %d\n", isoride_symmetric_blocks, isoride_pivoted_blocks,
        ISORIDE_LANES);
#endif
    return 0;
}
