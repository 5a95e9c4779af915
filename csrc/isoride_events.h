/* The load cases' batch integrator (isoride_events.c, with the FMU's exponential csrc/fmu/expm.c and
 * csrc/fmu on the include path; -fopenmp splits the sets over threads). Per set b of B, the status
 * (see isoride_events.c) is in status[b]; the call returns 0, or 1 for sizes out of range.
 *
 * B sets of n DOFs, ns states, m inputs, nc contacts (springs of at most smax segments), R tracked
 * outputs and P pairs of them; G sample grids of up to N steps (steps[g] of grid g, nominal[g] its
 * uniform step), set b on grid[b]; C order, the set (or the grid) first:
 *
 *   A0 (B, ns, ns), Minv (B, n, n), Bk, Bc (B, n, m);
 *   ca (B, nc, n), cb (B, nc, m), sign, offset, damping (B, nc), pens, forces (B, nc, smax + 1),
 *   baseline (nc) and segments (B, nc) ints;
 *   grid (B) ints; times (G, N + 1), U, UD (G, N, 4, m), us, uds (G, N + 1, m) the inputs at the
 *   grid's samples;
 *   x0 (B, ns), state0 (B, nc) ints;
 *   Tx (B, R, ns), Tu, Tud (B, R, m), pairs (P, 2) ints;
 *   blocks of up to stride steps (a power of two; 1: none) in up to K (at most 4) contact states per
 *   set, state k of set b where modal[b, k] (ints, (B, K)) is 1: mkeys (B, K, nc) ints the contact
 *   state, cond (B, K) the condition number of its eigenvectors V, lam_abs (B, K, ns) |eigenvalue|,
 *   Vr, Vi (B, K, ns, ns) V^-1, TVa (B, K, R, ns) |Tx V|, Pr, Pi, Dr, Di (B, K, nc, ns) each contact's
 *   a V on q and on qd, Xinf (B, K, 4, ns, n) X_k = -A^-(k+1) Bm (all read only where modal is 1);
 *   out: ymin, ymax (B, R), pmax (B, P), fmax (B, nc), events (B) ints, the last change's contact
 *   (B) ints and time (B), status (B) ints, the grid steps covered by blocks (B) ints and by
 *   stretches (B) ints.
 */
#ifndef ISORIDE_EVENTS_H
#define ISORIDE_EVENTS_H

int isoride_events_batch(int B, int n, int ns, int m, int nc, int smax, int R, int P, int N, int threads,
                         int max_events, const double *A0, const double *Minv, const double *Bk, const double *Bc,
                         const double *ca, const double *cb, const double *sign, const double *offset,
                         const double *damping, const double *pens, const double *forces, const int *baseline,
                         const int *segments, int G, const int *grid, const int *steps, const double *nominal,
                         const double *times,
                         const double *U, const double *UD, const double *us, const double *uds,
                         const double *x0, const int *state0, const double *Tx, const double *Tu,
                         const double *Tud, const int *pairs, int stride, int K, const int *modal,
                         const int *mkeys, const double *cond, const double *lam_abs, const double *Vr,
                         const double *Vi, const double *TVa, const double *Pr, const double *Pi, const double *Dr,
                         const double *Di, const double *Xinf, double *ymin, double *ymax, double *pmax, double *fmax,
                         int *events, int *last_contact, double *last_time, int *status, int *blocks, int *stretched);

#endif
