/*
 * Using a generated C kernel on its own, without Python (`make example`):
 *
 *   python examples/c/params_header.py kaul2019 --out build/example/model_params.h
 *   cc -std=c99 -O2 -Icsrc -Igenerated -Ibuild/example -o build/example/demo \
 *       examples/c/demo.c generated/paper_iso2.c -lm
 *
 * The parameter values come from the shipped config at build time (model_params.h). The
 * program assembles the matrices of the paper's model (kaul2019, SI units), prints the
 * diagonals of M and K and the road-input matrix Khat, and the rms seat-frame acceleration
 * on an ISO 8608 class-A road at 20 m/s from the batched PSD solver.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_params.h"
#include "paper_iso2.h"

#define NF 2000

int main(void)
{
    const double params[PAPER_ISO2_NPARAM] = MODEL_PARAMS;
    double M[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF], C[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF];
    double K[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF];
    double Khat[PAPER_ISO2_NDOF * PAPER_ISO2_NINPUT], Chat[PAPER_ISO2_NDOF * PAPER_ISO2_NINPUT];
    static double f[NF], road[NF];
    double rms[PAPER_ISO2_NDOF];
    const double speed = 20.0, G0 = 16e-6;     /* class A: 16e-6 m^3 at 0.1 cycle/m */
    int i;

    if (MODEL_NPARAM != PAPER_ISO2_NPARAM || strcmp(MODEL_TOPOLOGY, "paper_iso2") != 0) {
        fprintf(stderr, "model_params.h is for topology %s, not paper_iso2\n", MODEL_TOPOLOGY);
        return 1;
    }
    paper_iso2_matrices(params, M, C, K, Khat, Chat);
    for (i = 0; i < PAPER_ISO2_NDOF; ++i) {
        printf("%-6s M[%d][%d] = %-8g K[%d][%d] = %-12.6g Khat = [%g, %g]\n", paper_iso2_dof_names[i],
               i, i, M[i * PAPER_ISO2_NDOF + i], i, i, K[i * PAPER_ISO2_NDOF + i],
               Khat[i * PAPER_ISO2_NINPUT], Khat[i * PAPER_ISO2_NINPUT + 1]);
    }
    /* ISO 8608: G_d(n) = G0 (n / 0.1)^-2 m^3 in spatial frequency n = f / V; in time, / V. */
    for (i = 0; i < NF; ++i) {
        const double n = (f[i] = 0.5 * pow(160.0, i / (NF - 1.0))) / speed;
        road[i] = G0 * pow(n / 0.1, -2.0) / speed;
    }
    if (paper_iso2_psd_batch(1, params, NF, f, road, speed, NULL, rms, 1) != 0)
        return 1;
    printf("rms acceleration of y on class A at %g m/s, 0.5-80 Hz: %.4g m/s²\n", speed, rms[0]);
    return 0;
}
