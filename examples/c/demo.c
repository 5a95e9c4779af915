/*
 * Using a generated C kernel on its own, without Python:
 *
 *   cc -std=c99 -O2 -Igenerated -o demo examples/c/demo.c generated/paper_iso2.c -lm
 *
 * Assembles the matrices of the paper's model (kaul2019, SI units) and prints the
 * diagonals of M and K and the road-input matrix Khat.
 */
#include <stdio.h>

#include "paper_iso2.h"

int main(void)
{
    /* In the order of paper_iso2_parameter_names (see paper_iso2.h for units). */
    const double params[PAPER_ISO2_NPARAM] = {
        200.0, 38.0, 1.4, 0.7,           /* m, I, p, b */
        15.0, 18.0,                      /* m_f, m_r */
        15e3, 600.0, 24e3, 600.0,        /* k_f, c_f, k_r, c_r */
        180e3, 1200.0, 180e3, 1600.0,    /* k_tf, c_tf, k_tr, c_tr */
        125.0, 8.0,                      /* m_p, I_p */
        -0.270, -0.030, 2.4e8, 500.0, 0.0872664626,   /* swing arm: pivot, k, c, angle */
        0.325, 0.020, 358.5e3, 258.7e3, 300.0, 300.0, 0.0,   /* front isolator */
        -0.320, -0.055, 410.9e3, 357.6e3, 300.0, 300.0, 0.0, /* rear isolator */
    };
    double M[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF], C[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF];
    double K[PAPER_ISO2_NDOF * PAPER_ISO2_NDOF];
    double Khat[PAPER_ISO2_NDOF * PAPER_ISO2_NINPUT], Chat[PAPER_ISO2_NDOF * PAPER_ISO2_NINPUT];
    int i;

    paper_iso2_matrices(params, M, C, K, Khat, Chat);
    for (i = 0; i < PAPER_ISO2_NDOF; ++i) {
        printf("%-6s M[%d][%d] = %-8g K[%d][%d] = %-12g Khat = [%g, %g]\n", paper_iso2_dof_names[i],
               i, i, M[i * PAPER_ISO2_NDOF + i], i, i, K[i * PAPER_ISO2_NDOF + i],
               Khat[i * PAPER_ISO2_NINPUT], Khat[i * PAPER_ISO2_NINPUT + 1]);
    }
    return 0;
}
