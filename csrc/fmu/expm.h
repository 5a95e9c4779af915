/*
 * Dense linear algebra for the FMU: the matrix exponential by scaling and squaring with the
 * [13/13] Pade approximant, and an LU solve with partial pivoting. Row-major doubles.
 */
#ifndef ISORIDE_FMU_EXPM_H
#define ISORIDE_FMU_EXPM_H

#include <stddef.h>

/* E = expm(A) for an n x n matrix A. work holds at least 8 n^2 + 2 n doubles (see expm_work).
 * Returns 0, or -1 if the Pade denominator is singular (A not finite). */
int isoride_expm(size_t n, const double *A, double *E, double *work);
size_t isoride_expm_work(size_t n);

/* Solve A X = B in place (B becomes X, n x m); A is overwritten by its LU factors.
 * Returns 0, or -1 for a singular A. piv holds n entries. */
int isoride_lu_solve(size_t n, size_t m, double *A, double *B, size_t *piv);

#endif
