/* Load cases in time for a batch of parameter sets: the linear model with its contacts
 * (snubbers, bump stops, tyre lift-off), integrated as isoride.analysis.events.integrate does,
 * one set per thread.
 *
 * Between changes of contact state the system x' = A x + Bm f(t) is linear; each step of the
 * sample grid is integrated exactly by the matrix exponential of an augmented system, the
 * generalised force f a cubic over the step, f = sum_j F_j t^j / j! with
 * F_j = Bk U_j + Bc UD_j (+ f0 for j = 0): U, UD are the inputs' cubic coefficients per grid
 * step (fitted by the caller from the load case's signals at four interior Chebyshev points).
 * A uniform step uses Phi = e^{A h} and G_j, formed once per contact state from their Taylor
 * series over h / 2^s and doubled s times, applied as one product of [Phi, G_j Bk, G_j Bc] with
 * [x, U, UD]; a step of any other length (a breakpoint's, or the rest of a step after a change of
 * state) the step's Taylor series below (or one exponential of the (ns + 4) system carrying its
 * forcing, where the series would need too many pieces). The rest of a step after a change is
 * integrated under the step's own cubic, restricted to it.
 *
 * A contact on the deflection d = a q + b u has penetration pen = sign (d - offset) and force
 * spring(pen) + damping pen' in contact (a piecewise-linear spring from (0, 0)). Its state is the
 * spring's segment, or -1 out of contact. Each step's end is checked for an event function
 * turning positive (contact on: min(pen, force) > 0; off: the opposite; the next or previous
 * segment), a contact grazed within a step from the penetration's cubic Hermite; the change is
 * located by Brent's method on the exact solution within the step, and integration restarts there.
 *
 * Blocks of steps (stride and stride / 4 steps, stride a power of two; their step matrices
 * by doubling the uniform step's): where the inputs carry one cubic on over a block (constant, a
 * ramp, a profile's straight stretch) and the set's modal data of its contact state are given (the
 * rest state's, every contact out and a tyre in, and any other the caller adds: a state held at the
 * case's end), the block is one exact step if it cannot hold a change of state or a new peak.
 * With x - x_p = V z (A = V L V^-1, x_p the particular solution of the block's forcing cubic), any
 * row r x over the block varies from its start by at most its forced cubic's travel plus
 * sum_k |r V_k| |z_k| min(|l_k| H, 2) (|e^{l t} - 1| <= min(|l| t, 2) for Re l <= 0), z taken with
 * its rounding bound. A block is taken where that keeps every contact's penetration on its
 * side (and a contact in on its segment, its force positive), every tracked output and pair within
 * 1e-10 of its peak so far and every force below its own; the peaks are then those of the
 * step-by-step integration to that 1e-10 (and rounding), and so are the states. Where the bound
 * keeps every contact in its state but a peak may come, the block's steps are a stretch: taken one
 * by one under the block's cubic with its forcing folded into one increment per step and without
 * their event checks, each sample recorded.
 *
 * Per set it returns the least and largest values of R tracked outputs (rows on x, u, u'), the
 * largest magnitude of P pairs of them, each contact's largest force, over every sample: the
 * grid's and each change of state's (its right limit).
 *
 * Layouts: C order, the set first (the grid first for the sample grids and their inputs, which sets
 * share). Status per set: 0 done, 1 more than max_events changes (the contacts chatter), 2 an
 * exponential failed (values not finite), 3 out of memory, 4 a step count or grid out of range.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "expm.h"          /* csrc/fmu/: the FMU's matrix exponential */
#include "isoride_events.h"

#define CHUNK 8            /* rows or columns a product holds in registers at once */
#define MODE_SLOTS 16       /* contact states kept per set with their step matrices */

enum { OK = 0, CHATTER = 1, NOT_FINITE = 2, NO_MEMORY = 3, BAD_STEPS = 4 };
enum { ON, OFF, UP, DOWN, GAP };    /* GAP: the penetration itself, for a graze's rise */

typedef struct {
    int n, ns, m, nc, smax, R, P;
    /* the set's data */
    const double *A0, *Minv, *Bk, *Bc;
    const double *ca, *cb, *sign, *offset, *damping, *pens, *forces;
    const int *baseline, *segments;
    const double *Tx, *Tu, *Tud;
    const int *pairs;
    const unsigned char *on_inputs;  /* nc: whether the contact's deflection has a term on the inputs (b != 0),
                                        formed by run_set */
    int nu;                          /* the contacts' distinct rows a (a snubber's two sides share one), */
    const int *row_of;               /* nc: each contact's among them, */
    double *urows;                   /* 2 nu scratch: their a q and a qd; formed by run_set */
} Set;

#define MODAL_STATES 4     /* contact states per set with modal data, for blocks */

typedef struct {              /* the modal data of one contact state of the set, for blocks */
    const int *key;              /* nc: the contact state */
    double cond;                 /* the condition number of V */
    const double *lam_abs;       /* ns: |l_k| */
    const double *Vr, *Vi;       /* ns x ns: V^-1 */
    const double *TVa;           /* R x ns: |Tx V| */
    const double *Pr, *Pi, *Dr, *Di;   /* nc x ns: a V on q and on qd */
    const double *Xinf;          /* 4 x ns x n: X_k = -A^-(k+1) Bm, the forced motion's maps */
} Skip;

typedef struct {
    int used;
    int *key;                    /* nc contact states */
    double *A, *Bk, *Bc, *f0;    /* ns x ns, n x m, n x m, n */
    double *W, *g0;              /* ns x (ns + 8 m): [Phi, G_j Bk, G_j Bc], and G_0 f0: the uniform step on [x, U, UD] */
    double *WT;                  /* W transposed, for the step's product */
    double *AT;                  /* A transposed, for the series' products */
    int stepped;
    int modal;                   /* which of the set's modal data are this state's, or -1: none */
    double norm;                 /* ||A^4||^(1/4) (infinity norm): the series' rate */
} Mode;

#define LEVELS 2           /* block sizes: stride, stride / 4 (a block of stride / 16 steps, tried too, cost
                              about what stepping its 4 steps does) */

typedef struct {
    const Set *set;
    const Skip *sks;             /* K states' modal data (NULL: no blocks) */
    int K;
    Mode modes[MODE_SLOTS];
    int next_slot;
    double *Wl[MODAL_STATES][LEVELS];   /* each modal state's blocks: [Phi, W_U, W_UD, g], transposed */
    int ready[MODAL_STATES];
    double *E, *X, *work;        /* exponential scratch, sized for the Van Loan system */
    double *tay;                 /* the step matrices' series: 7 ns^2 + 2 ns (ns + 8 m + 1) + 4 n */
    double *Ma;                  /* nc x n: Minv a of each contact */
} Work;

/* --- the contacts' springs and gaps --------------------------------------------------------- */

static int segment(const Set *s, int c, double pen)
{
    const double *p = s->pens + (size_t)c * (s->smax + 1);
    int k = s->segments[c], j = 0;
    while (j < k && p[j + 1] <= pen) j++;      /* searchsorted(pens, pen, right) - 1, clipped */
    if (j > k - 1) j = k - 1;
    return j;
}

static double spring(const Set *s, int c, double pen)
{
    const double *p = s->pens + (size_t)c * (s->smax + 1), *f = s->forces + (size_t)c * (s->smax + 1);
    int j = segment(s, c, pen);
    return f[j] + (f[j + 1] - f[j]) / (p[j + 1] - p[j]) * (pen - p[j]);
}

/* four partial sums side by side: the additions do not wait on each other */
static double dot(int n, const double *a, const double *b)
{
    double r0 = 0.0, r1 = 0.0, r2 = 0.0, r3 = 0.0;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        r0 += a[i] * b[i];
        r1 += a[i + 1] * b[i + 1];
        r2 += a[i + 2] * b[i + 2];
        r3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; i++) r0 += a[i] * b[i];
    return (r0 + r1) + (r2 + r3);
}

static double norm_inf(int rows, int cols, const double *A)
{
    double best = 0.0;
    for (int i = 0; i < rows; i++) {
        double r = 0.0;
        for (int j = 0; j < cols; j++) r += fabs(A[(size_t)i * cols + j]);
        if (r > best) best = r;
    }
    return best;
}

/* T = A^T for A (rows x cols), row-major */
static void transpose(int rows, int cols, const double *A, double *T)
{
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++) T[(size_t)j * rows + i] = A[(size_t)i * cols + j];
}

/* out = A v + c (c may be NULL) for A given as its transpose AT (cols x rows): the rows are summed
 * side by side (each accumulator independent, so the compiler vectorises them) */
static void matvec_t(int rows, int cols, const double *AT, const double *v, const double *c, double *out)
{
    int a0 = 0;
    for (; a0 + CHUNK <= rows; a0 += CHUNK) {   /* CHUNK rows at a time, held in registers */
        double acc[CHUNK];
        for (int q = 0; q < CHUNK; q++) acc[q] = c ? c[a0 + q] : 0.0;
        for (int j = 0; j < cols; j++) {
            const double vj = v[j], *col = AT + (size_t)j * rows + a0;
            for (int q = 0; q < CHUNK; q++) acc[q] += col[q] * vj;
        }
        memcpy(out + a0, acc, sizeof acc);
    }
    for (int a = a0; a < rows; a++) {
        double r = c ? c[a] : 0.0;
        for (int j = 0; j < cols; j++) r += AT[(size_t)j * rows + a] * v[j];
        out[a] = r;
    }
}

/* out[0 .. N) += sum_{l < K} x[l] R[l ld + 0 .. N), l in order: CHUNK columns at a time held in registers */
static void row_times(int K, int N, const double *x, const double *R, int ld, double *out)
{
    int j0 = 0;
    for (; j0 + CHUNK <= N; j0 += CHUNK) {
        double acc[CHUNK];
        memcpy(acc, out + j0, sizeof acc);
        for (int l = 0; l < K; l++) {
            const double xl = x[l], *r = R + (size_t)l * ld + j0;
            for (int q = 0; q < CHUNK; q++) acc[q] += xl * r[q];
        }
        memcpy(out + j0, acc, sizeof acc);
    }
    for (int j = j0; j < N; j++) {
        double r = out[j];
        for (int l = 0; l < K; l++) r += x[l] * R[(size_t)l * ld + j];
        out[j] = r;
    }
}

/* B = A A (n x n) */
static void square(int n, const double *A, double *B)
{
    memset(B, 0, (size_t)n * n * sizeof(double));
    for (int i = 0; i < n; i++) row_times(n, n, A + (size_t)i * n, A, n, B + (size_t)i * n);
}

/* each contact's a q and a qd at state x (into aq, aqd, nc each); caT: the distinct rows a transposed
 * (n x nu), summed side by side for q and qd at once, then read out per contact */
static void contact_rows(const Set *s, const double *caT, const double *x, double *aq, double *aqd)
{
    const int n = s->n, nu = s->nu;
    double *ra = s->urows, *rd = s->urows + nu;
    memset(ra, 0, 2 * (size_t)nu * sizeof(double));
    for (int j = 0; j < n; j++) {
        const double xj = x[j], vj = x[n + j], *col = caT + (size_t)j * nu;
        for (int a = 0; a < nu; a++) {
            ra[a] += col[a] * xj;
            rd[a] += col[a] * vj;
        }
    }
    for (int c = 0; c < s->nc; c++) {
        aq[c] = ra[s->row_of[c]];
        aqd[c] = rd[s->row_of[c]];
    }
}

/* penetration and its rate of contact c from its rows aq = a q, aqd = a qd and the inputs u, ud */
/* the contact's deflection b u and its rate b u' added to *aq, *aqd, where it has input terms */
static void add_inputs(const Set *s, int c, const double *u, const double *ud, double *aq, double *aqd)
{
    if (!s->on_inputs[c]) return;
    const double *b = s->cb + (size_t)c * s->m;
    for (int l = 0; l < s->m; l++) {
        *aq += b[l] * u[l];
        *aqd += b[l] * ud[l];
    }
}

static void gap_of_rows(const Set *s, int c, double aq, double aqd, const double *u, const double *ud, double *pen,
                        double *pend)
{
    add_inputs(s, c, u, ud, &aq, &aqd);
    *pen = s->sign[c] * (aq - s->offset[c]);
    *pend = s->sign[c] * aqd;
}

/* every contact's penetration and rate from its rows, as gap_of_rows forms each (into pen, pend: nc each) */
static void gaps(const Set *s, const double *aq, const double *aqd, const double *u, const double *ud, double *pen,
                 double *pend)
{
    for (int c = 0; c < s->nc; c++) {
        double q = aq[c], qd = aqd[c];
        add_inputs(s, c, u, ud, &q, &qd);
        pen[c] = s->sign[c] * (q - s->offset[c]);
        pend[c] = s->sign[c] * qd;
    }
}

/* the same at state x */
static void gap(const Set *s, int c, const double *x, const double *u, const double *ud, double *pen, double *pend)
{
    const double *a = s->ca + (size_t)c * s->n;
    gap_of_rows(s, c, dot(s->n, a, x), dot(s->n, a, x + s->n), u, ud, pen, pend);
}

static double event_value(const Set *s, int c, int what, int seg, double pen, double pend)
{
    const double *p = s->pens + (size_t)c * (s->smax + 1);
    if (what == ON || what == OFF) {
        double force = spring(s, c, pen) + s->damping[c] * pend;
        double g = pen < force ? pen : force;
        return what == ON ? g : -g;
    }
    if (what == UP) return pen - p[seg];
    if (what == GAP) return pen;
    return p[seg + 1] - pen;
}

/* --- the linear system in one contact state ---------------------------------------------------- */

static Mode *mode_of(Work *w, const int *state)
{
    const Set *s = w->set;
    const int n = s->n, ns = s->ns, m = s->m, nc = s->nc;
    for (int k = 0; k < MODE_SLOTS; k++)
        if (w->modes[k].used && memcmp(w->modes[k].key, state, (size_t)nc * sizeof(int)) == 0) return &w->modes[k];
    Mode *md = &w->modes[w->next_slot];
    w->next_slot = (w->next_slot + 1) % MODE_SLOTS;
    md->used = 1;
    md->stepped = 0;
    md->modal = -1;
    for (int k = 0; k < w->K && md->modal < 0; k++)
        if (w->sks[k].key && memcmp(w->sks[k].key, state, (size_t)nc * sizeof(int)) == 0) md->modal = k;
    memcpy(md->key, state, (size_t)nc * sizeof(int));
    memcpy(md->A, s->A0, (size_t)ns * ns * sizeof(double));
    memcpy(md->Bk, s->Bk, (size_t)n * m * sizeof(double));
    memcpy(md->Bc, s->Bc, (size_t)n * m * sizeof(double));
    memset(md->f0, 0, (size_t)n * sizeof(double));
    for (int c = 0; c < nc; c++) {
        double factor = s->baseline[c] ? (state[c] >= 0 ? 0.0 : -1.0) : (state[c] >= 0 ? 1.0 : 0.0);
        if (factor == 0.0) continue;
        const double *p = s->pens + (size_t)c * (s->smax + 1), *f = s->forces + (size_t)c * (s->smax + 1);
        int j = state[c] > 0 ? state[c] : 0;
        double k = (f[j + 1] - f[j]) / (p[j + 1] - p[j]), cd = s->damping[c];
        double intercept = f[j] - k * p[j];
        const double *a = s->ca + (size_t)c * n, *b = s->cb + (size_t)c * m, *ma = w->Ma + (size_t)c * n;
        for (int i = 0; i < n; i++) {           /* qdd rows: -Minv (dK q + dC qd) */
            double *row = md->A + (size_t)(n + i) * ns;
            for (int l = 0; l < n; l++) {
                row[l] -= factor * k * ma[i] * a[l];
                row[n + l] -= factor * cd * ma[i] * a[l];
            }
            for (int l = 0; l < m; l++) {
                md->Bk[(size_t)i * m + l] -= factor * k * a[i] * b[l];
                md->Bc[(size_t)i * m + l] -= factor * cd * a[i] * b[l];
            }
            md->f0[i] += factor * (k * s->offset[c] - s->sign[c] * intercept) * a[i];
        }
    }
    double *A2 = w->E, *A4 = w->X;                /* scratch: ||A^4||^(1/4), which the states' units do not inflate */
    square(ns, md->A, A2);
    square(ns, A2, A4);
    md->norm = sqrt(sqrt(norm_inf(ns, ns, A4)));
    transpose(ns, ns, md->A, md->AT);
    return md;
}

/* The uniform step h on [x, U, UD]: Phi and G_j are the top rows of
 * X = expm(h [[A, Bm, 0, 0, 0], [0, 0, I, 0, 0], ...]), W = [Phi, G_j Bk, G_j Bc], g0 = G_0 f0. */
static int van_loan(Work *w, const Mode *md, double h, double *W, double *g0);

static void doubled(int ns, int m, double H, double *cur, double *next);

#define TAYLOR_NORM 0.5     /* the step matrices' series is summed over h / 2^s with ||A^4||^(1/4) h / 2^s <= this */
#define TAYLOR_TERMS 40

/* W and g0 of the uniform step h without an exponential of the Van Loan system: over h' = h / 2^s,
 * Phi = sum_k (h' A)^k / k! and G_j = h'^(j+1) sum_k (h' A)^k / (k + j + 1)! Bm (Bm = Minv on the
 * qdd rows), the sums stopped where a term no longer moves them; then doubled s times as the blocks
 * are (the second half's cubic shifted). */
static int step_matrices(Work *w, Mode *md, double h)
{
    const Set *s = w->set;
    const int n = s->n, ns = s->ns, m = s->m, nw = ns + 8 * m, nb = nw + 1;
    const size_t q = (size_t)ns * ns;
    double *P = w->tay, *Pn = P + q, *Phi = Pn + q, *S = Phi + q, *cur = S + 4 * q, *next = cur + (size_t)ns * nb;
    double *gm = next + (size_t)ns * nb;           /* 4 n: row a of G_j = h'^(j+1) S_j Bm */
    int sq = 0;
    double hs = h;
    while (md->norm * hs > TAYLOR_NORM && sq < 1000) {
        hs /= 2;
        sq++;
    }
    memset(P, 0, q * sizeof(double));
    for (int a = 0; a < ns; a++) P[(size_t)a * ns + a] = 1.0;
    memcpy(Phi, P, q * sizeof(double));
    double fact[TAYLOR_TERMS + 5];                 /* 1 / k! */
    fact[0] = 1.0;
    for (int k = 1; k < TAYLOR_TERMS + 5; k++) fact[k] = fact[k - 1] / k;
    for (int j = 0; j < 4; j++)
        for (size_t e = 0; e < q; e++) S[j * q + e] = P[e] * fact[j + 1];
    int second_order = ns == 2 * n;                /* A = [[0, I], [X, Y]]: its top rows need no products */
    for (int a = 0; a < n && second_order; a++)
        for (int b = 0; b < ns; b++)
            if (md->A[(size_t)a * ns + b] != (b == n + a ? 1.0 : 0.0)) second_order = 0;
    int converged = 0, small = 0;                  /* two terms in a row that no longer move the sums */
    for (int k = 1; k <= TAYLOR_TERMS && !converged; k++) {
        memset(Pn, 0, q * sizeof(double));
        for (int a = 0; a < ns; a++) {             /* P <- P (h' A), rows of A summed side by side */
            double *out = Pn + (size_t)a * ns;
            const double *pa = P + (size_t)a * ns;
            int l = 0;
            if (second_order) {                    /* rows l < n of A: the unit vectors e_{n + l} */
                for (; l < n; l++) out[n + l] += pa[l] * hs;
            }
            double ph[ns];                         /* the row times h' */
            for (int k = l; k < ns; k++) ph[k] = pa[k] * hs;
            row_times(ns - l, ns, ph + l, md->A + (size_t)l * ns, ns, out);
        }
        memcpy(P, Pn, q * sizeof(double));
        double term = 0.0, sum = 0.0;
        const double f0 = fact[k], f1 = fact[k + 1], f2 = fact[k + 2], f3 = fact[k + 3], f4 = fact[k + 4];
        for (size_t e = 0; e < q; e++) {
            const double t = P[e] * f0, at = fabs(t);
            Phi[e] += t;
            const double as = fabs(Phi[e]);
            term = at > term ? at : term;
            sum = as > sum ? as : sum;
        }
        for (int a = 0; a < ns; a++)               /* the G_j read S_j's columns n .. 2n - 1 alone */
            for (int l = n; l < 2 * n; l++) {
                const size_t e = (size_t)a * ns + l;
                S[e] += P[e] * f1;
                S[q + e] += P[e] * f2;
                S[2 * q + e] += P[e] * f3;
                S[3 * q + e] += P[e] * f4;
            }
        small = term <= 1e-17 * sum ? small + 1 : 0;
        converged = small >= 2;
    }
    if (!converged) {                              /* (a norm this far off A's size: the exponential) */
        int st = van_loan(w, md, h, md->W, md->g0);
        if (st != OK) return st;
        transpose(ns, nw, md->W, md->WT);
        md->stepped = 1;
        return OK;
    }
    for (int a = 0; a < ns; a++) {                 /* [Phi, G_j Bk, G_j Bc, G_0 f0] over h' */
        double *row = cur + (size_t)a * nb;
        memcpy(row, Phi + (size_t)a * ns, (size_t)ns * sizeof(double));
        double f = hs;
        for (int j = 0; j < 4; j++, f *= hs)
            {
                double *r = gm + (size_t)j * n;           /* row a of S_j's qd columns times Minv, row by row */
                const double *sa = S + j * q + (size_t)a * ns + n;
                memset(r, 0, (size_t)n * sizeof(double));
                for (int l = 0; l < n; l++) {
                    const double sl = sa[l], *ml = s->Minv + (size_t)l * n;
                    for (int i = 0; i < n; i++) r[i] += sl * ml[i];
                }
                for (int i = 0; i < n; i++) r[i] *= f;
            }
        for (int j = 0; j < 4; j++)
            for (int l = 0; l < m; l++) {
                double vk = 0.0, vc = 0.0;
                for (int i = 0; i < n; i++) {
                    vk += gm[(size_t)j * n + i] * md->Bk[(size_t)i * m + l];
                    vc += gm[(size_t)j * n + i] * md->Bc[(size_t)i * m + l];
                }
                row[ns + j * m + l] = vk;
                row[ns + 4 * m + j * m + l] = vc;
            }
        row[nw] = dot(n, gm, md->f0);
    }
    double H = hs;
    for (int k = 0; k < sq; k++, H *= 2) doubled(ns, m, H, cur, next);
    for (int a = 0; a < ns; a++) {
        memcpy(md->W + (size_t)a * nw, cur + (size_t)a * nb, (size_t)nw * sizeof(double));
        md->g0[a] = cur[(size_t)a * nb + nw];
    }
    for (int e = 0; e < ns * nw; e++)
        if (!isfinite(md->W[e])) return NOT_FINITE;
    transpose(ns, nw, md->W, md->WT);
    md->stepped = 1;
    return OK;
}

static int van_loan(Work *w, const Mode *md, double h, double *Wout, double *g0)
{
    const Set *s = w->set;
    const int n = s->n, ns = s->ns, ne = ns + 4 * n;
    double *E = w->E;
    memset(E, 0, (size_t)ne * ne * sizeof(double));
    for (int i = 0; i < ns; i++)
        for (int j = 0; j < ns; j++) E[(size_t)i * ne + j] = h * md->A[(size_t)i * ns + j];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) E[(size_t)(n + i) * ne + ns + j] = h * s->Minv[(size_t)i * n + j];
    for (int b = 0; b < 3; b++)
        for (int i = 0; i < n; i++) E[(size_t)(ns + b * n + i) * ne + ns + (b + 1) * n + i] = h;
    if (isoride_expm((size_t)ne, E, w->X, w->work) != 0) return NOT_FINITE;
    const int m = s->m, nw = ns + 8 * m;
    for (int a = 0; a < ns; a++) {
        const double *top = w->X + (size_t)a * ne;          /* row a: [Phi, G_0, ..., G_3, ...] */
        double *row = Wout + (size_t)a * nw;
        memcpy(row, top, (size_t)ns * sizeof(double));
        for (int b = 0; b < 4; b++) {
            const double *g = top + ns + b * n;
            for (int l = 0; l < m; l++) {
                double vk = 0.0, vc = 0.0;
                for (int i = 0; i < n; i++) {
                    vk += g[i] * md->Bk[(size_t)i * m + l];
                    vc += g[i] * md->Bc[(size_t)i * m + l];
                }
                row[ns + b * m + l] = vk;
                row[ns + 4 * m + b * m + l] = vc;
            }
        }
        g0[a] = dot(n, top + ns, md->f0);
    }
    return OK;
}

/* the forcing coefficients F (4 x n) of input coefficients U, UD (4 x m), none past U's and UD's degree deg */
static void forcing(const Set *s, const Mode *md, const double *U, const double *UD, int deg, double *F)
{
    const int n = s->n, m = s->m;
    memset(F, 0, 4 * (size_t)n * sizeof(double));
    for (int i = 0; i < n; i++) {
        const double *bk = md->Bk + (size_t)i * m, *bc = md->Bc + (size_t)i * m;
        F[i] = md->f0[i];
        for (int j = 0; j <= deg; j++)
            for (int l = 0; l < m; l++) F[j * n + i] += bk[l] * U[j * m + l] + bc[l] * UD[j * m + l];
    }
}

/* x(tau) from x0 under the forcing F: one exponential of the (ns + 4) system */
static int dense(Work *w, const Mode *md, const double *x0, const double *F, double tau, double *x)
{
    const Set *s = w->set;
    const int n = s->n, ns = s->ns, nd = ns + 4;
    double *E = w->E;
    if (tau == 0.0) {
        memcpy(x, x0, (size_t)ns * sizeof(double));
        return OK;
    }
    memset(E, 0, (size_t)nd * nd * sizeof(double));
    for (int i = 0; i < ns; i++)
        for (int j = 0; j < ns; j++) E[(size_t)i * nd + j] = tau * md->A[(size_t)i * ns + j];
    for (int b = 0; b < 4; b++)
        for (int i = 0; i < n; i++) E[(size_t)(n + i) * nd + ns + b] = tau * dot(n, s->Minv + (size_t)i * n, F + b * n);
    for (int b = 1; b < 4; b++) E[(size_t)(ns + b) * nd + ns + b - 1] = tau;
    if (isoride_expm((size_t)nd, E, w->X, w->work) != 0) return NOT_FINITE;
    for (int i = 0; i < ns; i++) x[i] = dot(ns, w->X + (size_t)i * nd, x0) + w->X[(size_t)i * nd + ns];
    return OK;
}

/* The solution within one step as a Taylor series in tau: x(tau) = sum_j tau^j / j! v_j with
 * v_j the state rows of E^j z0 (E, z0 the augmented system of dense()), built once per step and
 * evaluated anywhere in it by Horner's rule (the event searches evaluate it many times). Terms are
 * taken (past the fourth) until two in a row fall below 1e-17 of the largest at the piece's end. A
 * step is split in pieces of ||A^4||^(1/4) hp <= SERIES_NORM (infinity norm: near the spectral
 * radius, where ||A|| carries the states' units), each a series from the last one's end; where
 * that needs more than SERIES_PIECES, or a series has not converged by SERIES_TERMS, dense()'s
 * exponential serves. Rounding: about e^{SERIES_NORM} eps of the largest term per piece. */
#define SERIES_TERMS 48
#define SERIES_NORM 4.0
#define SERIES_PIECES 16        /* a longer step is split in up to this many pieces, a series each */

typedef struct {
    int k;                      /* pieces of the step, or 0: not built (use dense()) */
    double h, hp;               /* the step, each piece's length */
    int J[SERIES_PIECES];       /* each piece's terms 0..J */
    double *v;                  /* SERIES_PIECES x (SERIES_TERMS + 1) x (ns + 4) */
    double *mf;                 /* 4 x n: Minv F_b of the piece being built */
    double *Fp;                 /* 4 x n: the forcing's coefficients from the piece's start */
} Series;

static void shift(int m, const double *C, double tau, double *out);
static void poly(int m, const double *C, double tau, double *out);

/* one piece: the series of E z0 from x0 under the forcing F (4 x n) over hp; its J, or -1 */
static int piece_build(const Set *s, const Mode *md, const double *x0, const double *F, double hp, double *mf,
                       double *v)
{
    const int n = s->n, ns = s->ns, nz = ns + 4;
    for (int b = 0; b < 4; b++)
        for (int i = 0; i < n; i++) mf[b * n + i] = dot(n, s->Minv + (size_t)i * n, F + b * n);
    if (v != x0) memcpy(v, x0, (size_t)ns * sizeof(double));      /* (a later piece starts in place) */
    v[ns] = 1.0;
    v[ns + 1] = v[ns + 2] = v[ns + 3] = 0.0;
    double largest = 0.0, scale = 1.0;          /* scale: hp^j / j! */
    int small = 0;
    for (int j = 0; j <= SERIES_TERMS; j++) {
        const double *z = v + (size_t)j * nz;
        double size = 0.0;
        for (int a = 0; a < ns; a++) size = fmax(size, fabs(z[a]));
        size *= scale;
        largest = fmax(largest, size);
        if (j > 4 && size <= 1e-17 * largest) {        /* past the terms the cubic forcing enters */
            if (++small == 2) return j;
        } else {
            small = 0;
        }
        if (j == SERIES_TERMS) return -1;
        double *next = v + (size_t)(j + 1) * nz;           /* E z */
        matvec_t(ns, ns, md->AT, z, NULL, next);
        for (int i = 0; i < n; i++)
            for (int b = 0; b < 4; b++) next[n + i] += mf[b * n + i] * z[ns + b];
        next[ns] = 0.0;
        next[ns + 1] = z[ns];
        next[ns + 2] = z[ns + 1];
        next[ns + 3] = z[ns + 2];
        scale *= hp / (j + 1);
    }
    return -1;
}

static void piece_at(const Set *s, const double *v, int J, double tau, double *x)
{
    const int ns = s->ns, nz = ns + 4;
    memcpy(x, v + (size_t)J * nz, (size_t)ns * sizeof(double));
    for (int j = J - 1; j >= 0; j--) {
        const double f = tau / (j + 1), *z = v + (size_t)j * nz;
        for (int a = 0; a < ns; a++) x[a] = z[a] + f * x[a];
    }
}

/* The step's series: k = ceil(rate h / SERIES_NORM) pieces, each from the last one's end state under
 * the forcing's cubic shifted to its start; not built where that needs more than SERIES_PIECES. */
static void series_build(const Set *s, const Mode *md, double rate, const double *x0, const double *F, double h,
                         Series *se)
{
    const int ns = s->ns, nz = ns + 4;
    const size_t stride = (size_t)(SERIES_TERMS + 1) * nz;
    se->k = 0;
    se->h = h;
    double pieces = ceil(rate * h / SERIES_NORM);
    if (!(pieces <= SERIES_PIECES)) return;
    const int k = pieces < 1 ? 1 : (int)pieces;
    se->hp = h / k;
    for (int p = 0; p < k; p++) {
        double *v = se->v + (size_t)p * stride;
        const double *start = x0;
        if (p > 0) {                                  /* the last piece's end, as the next one's start */
            piece_at(s, se->v + (size_t)(p - 1) * stride, se->J[p - 1], se->hp, v);
            start = v;
        }
        shift(s->n, F, p * se->hp, se->Fp);
        se->J[p] = piece_build(s, md, start, se->Fp, se->hp, se->mf, v);
        if (se->J[p] < 0) return;
    }
    se->k = k;
}

static void series_at(const Set *s, const Series *se, double tau, double *x)
{
    const int nz = s->ns + 4;
    int p = (int)(tau / se->hp);
    if (p > se->k - 1) p = se->k - 1;
    if (p < 0) p = 0;
    piece_at(s, se->v + (size_t)p * (SERIES_TERMS + 1) * nz, se->J[p], tau - p * se->hp, x);
}

/* sum_j C_j tau^j / j! of cubic coefficients C (4 x m) */
static void poly(int m, const double *C, double tau, double *out)
{
    for (int l = 0; l < m; l++)
        out[l] = C[l] + tau * (C[m + l] + tau / 2 * (C[2 * m + l] + tau / 3 * C[3 * m + l]));
}

/* the coefficients of the same cubic from tau on */
static void shift(int m, const double *C, double tau, double *out)
{
    for (int l = 0; l < m; l++) {
        double c0 = C[l], c1 = C[m + l], c2 = C[2 * m + l], c3 = C[3 * m + l];
        out[l] = c0 + tau * (c1 + tau / 2 * (c2 + tau / 3 * c3));
        out[m + l] = c1 + tau * (c2 + tau / 2 * c3);
        out[2 * m + l] = c2 + tau * c3;
        out[3 * m + l] = c3;
    }
}

/* --- one step's event location ------------------------------------------------------------------ */

typedef struct {
    Work *w;
    const Mode *md;
    const Series *se;            /* the step's series where built, else the exponential */
    const double *x0, *F, *U, *UD;
    int c, what, seg;
    int status;
    double *x, *u, *ud;
} Probe;

static double probe_gap(Probe *pr, double tau, double *pend)
{
    const Set *s = pr->w->set;
    if (pr->se->k > 0) {
        series_at(s, pr->se, tau, pr->x);
    } else {
        int st = dense(pr->w, pr->md, pr->x0, pr->F, tau, pr->x);
        if (st != OK) pr->status = st;
    }
    poly(s->m, pr->U, tau, pr->u);
    poly(s->m, pr->UD, tau, pr->ud);
    double pen;
    gap(s, pr->c, pr->x, pr->u, pr->ud, &pen, pend);
    return pen;
}

static double probe_value(Probe *pr, double tau)
{
    double pend, pen = probe_gap(pr, tau, &pend);
    return event_value(pr->w->set, pr->c, pr->what, pr->seg, pen, pend);
}

/* Brent's method for a root of f in [a, b] with f(a) f(b) < 0, to xtol + rtol |x| */
static double brent_root(Probe *pr, double a, double b, double fa, double fb, double xtol, double rtol)
{
    double xpre = a, xcur = b, fpre = fa, fcur = fb, xblk = 0.0, fblk = 0.0, spre = 0.0, scur = 0.0;
    if (fpre == 0.0) return xpre;
    if (fcur == 0.0) return xcur;
    for (int it = 0; it < 200; it++) {
        if (fpre != 0.0 && fcur != 0.0 && (signbit(fpre) != signbit(fcur))) {
            xblk = xpre;
            fblk = fpre;
            spre = scur = xcur - xpre;
        }
        if (fabs(fblk) < fabs(fcur)) {
            xpre = xcur; xcur = xblk; xblk = xpre;
            fpre = fcur; fcur = fblk; fblk = fpre;
        }
        double delta = (xtol + rtol * fabs(xcur)) / 2, sbis = (xblk - xcur) / 2;
        if (fcur == 0.0 || fabs(sbis) < delta) return xcur;
        if (fabs(spre) > delta && fabs(fcur) < fabs(fpre)) {
            double stry;
            if (xpre == xblk) {
                stry = -fcur * (xcur - xpre) / (fcur - fpre);                    /* secant */
            } else {                                                             /* inverse quadratic */
                double dpre = (fpre - fcur) / (xpre - xcur), dblk = (fblk - fcur) / (xblk - xcur);
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
            }
            double lim = fabs(spre) < 3 * fabs(sbis) - delta ? fabs(spre) : 3 * fabs(sbis) - delta;
            if (2 * fabs(stry) < lim) {
                spre = scur;
                scur = stry;
            } else {
                spre = sbis;
                scur = sbis;
            }
        } else {
            spre = sbis;
            scur = sbis;
        }
        xpre = xcur;
        fpre = fcur;
        xcur += fabs(scur) > delta ? scur : (sbis > 0 ? delta : -delta);
        fcur = probe_value(pr, xcur);
    }
    return xcur;
}

/* (lo, hi) bracketing the first turn of the event function positive, about tol wide. Where Brent's
 * root is not past the turn (a value of exactly 0, the rounding of a penetration at the instant a
 * contact began), or f_lo is exactly 0, the first point past it, by steps doubling from it, and the
 * bracket halved down to tol (as the Python integrator's _locate) */
static void locate(Probe *pr, double lo, double hi, double f_lo, double f_hi, double tol, double *out_lo, double *out_hi)
{
    if (f_hi <= 0.0) {
        *out_lo = *out_hi = lo;
        return;
    }
    double r = lo;                                 /* f_lo exactly 0: a root at lo itself, the turn past it */
    if (f_lo != 0.0) {
        r = brent_root(pr, lo, hi, f_lo, f_hi, tol, 4 * 2.220446049250313e-16);
        if (probe_value(pr, r) > 0.0) {
            *out_lo = r - tol > lo ? r - tol : lo;
            *out_hi = r;
            return;
        }
    }
    double a = r, b = hi;
    for (double step = tol; r + step < hi; step *= 2) {
        if (probe_value(pr, r + step) > 0.0) {
            b = r + step;
            break;
        }
        a = r + step;
    }
    for (int it = 0; it < 200 && b - a > tol; it++) {     /* (a bound: a midpoint may round to an end) */
        const double mid = a + (b - a) / 2;
        if (probe_value(pr, mid) > 0.0) b = mid;
        else a = mid;
    }
    *out_lo = a;
    *out_hi = b;
}

/* where the penetration is largest within [0, h]: golden-section search */
static double largest_gap_at(Probe *pr, double h)
{
    const double g = 0.6180339887498949;
    double a = 0.0, b = h, x1 = b - g * (b - a), x2 = a + g * (b - a), pend;
    double f1 = probe_gap(pr, x1, &pend), f2 = probe_gap(pr, x2, &pend);
    while (b - a > 1e-9 * h) {
        if (f1 > f2) {
            b = x2; x2 = x1; f2 = f1;
            x1 = b - g * (b - a);
            f1 = probe_gap(pr, x1, &pend);
        } else {
            a = x1; x1 = x2; f1 = f2;
            x2 = a + g * (b - a);
            f2 = probe_gap(pr, x2, &pend);
        }
    }
    return f1 > f2 ? x1 : x2;
}

/* The step's penetration's cubic Hermite (ends p0, p1 <= 0, end slopes m0, m1 per step) rises
 * near 0 inside? */
static int grazed(double p0, double p1, double m0, double m1)
{
    if (!(m0 > 0 && m1 < 0 && p0 <= 0 && p1 <= 0)) return 0;
    double a = 2 * p0 - 2 * p1 + m0 + m1, b = -3 * p0 + 3 * p1 - 2 * m0 - m1;
    double roots[2];
    int nr = 0;
    double qa = 3 * a, qb = 2 * b, qc = m0;          /* qa s^2 + qb s + qc = 0 */
    if (qa != 0.0) {
        double disc = qb * qb - 4 * qa * qc;
        if (disc >= 0) {
            double sq = sqrt(disc);
            roots[nr++] = (-qb + sq) / (2 * qa);
            roots[nr++] = (-qb - sq) / (2 * qa);
        }
    } else if (qb != 0.0) {
        roots[nr++] = -qc / qb;
    }
    double peak = -INFINITY;
    for (int k = 0; k < nr; k++) {
        double r = roots[k];
        if (r > 0 && r < 1) {
            double v = ((a * r + b) * r + m0) * r + p0;
            if (v > peak) peak = v;
        }
    }
    double scale = fabs(p0) > fabs(p1) ? fabs(p0) : fabs(p1);
    return peak > -0.05 * scale;
}

/* --- one parameter set ------------------------------------------------------------------------- */

typedef struct {
    double *ymin, *ymax, *pmax, *fmax;
} Peaks;

static void record(const Set *s, const int *reads, const double *x, const double *aq,
                   const double *aqd, const int *state, const double *u, const double *ud, Peaks *pk, double *y)
{
    for (int r = 0; r < s->R; r++) {
        y[r] = dot(s->ns, s->Tx + (size_t)r * s->ns, x);   /* a few rows: one dot each */
        if (reads[r])                                   /* the row has a term on u or u' */
            y[r] += dot(s->m, s->Tu + (size_t)r * s->m, u) + dot(s->m, s->Tud + (size_t)r * s->m, ud);
        if (y[r] < pk->ymin[r]) pk->ymin[r] = y[r];
        if (y[r] > pk->ymax[r]) pk->ymax[r] = y[r];
    }
    for (int p = 0; p < s->P; p++) {
        const double ya = y[s->pairs[2 * p]], yb = y[s->pairs[2 * p + 1]];
        double v = sqrt(ya * ya + yb * yb);        /* deflections: no overflow to guard against */
        if (v > pk->pmax[p]) pk->pmax[p] = v;
    }
    for (int c = 0; c < s->nc; c++) {
        double force = 0.0;
        if (state[c] >= 0) {
            double pen, pend;
            gap_of_rows(s, c, aq[c], aqd[c], u, ud, &pen, &pend);
            force = spring(s, c, pen) + s->damping[c] * pend;
            if (force < 0) force = 0.0;
        }
        if (force > pk->fmax[c]) pk->fmax[c] = force;
    }
}

/* --- blocks and stretches of steps where no contact can change state --------------------------- */

/* The forced motion under the forcing F (4 x n, coefficients of t^j / j!, none past t^deg): the
 * particular solution x_p(t) = sum_j xp_j t^j / j! of x' = A x + Bm f, xp_j = sum_k X_k F_{j+k}
 * with X_k = -A^-(k+1) Bm (4 x ns x n given); xp_j = 0 past deg */
static void particular(const Set *s, const Skip *sk, const double *F, int deg, double *xp)
{
    const int n = s->n, ns = s->ns;
    memset(xp + (size_t)(deg + 1) * ns, 0, (size_t)(3 - deg) * ns * sizeof(double));
    for (int j = 0; j <= deg; j++)
        for (int a = 0; a < ns; a++) {
            double r = 0.0;
            for (int k = 0; j + k <= deg; k++)
                r += dot(n, sk->Xinf + ((size_t)k * ns + a) * n, F + (size_t)(j + k) * n);
            xp[(size_t)j * ns + a] = r;
        }
}

/* The modal coordinates' bounds of the free motion d = x - xp0 (x less the particular solution at
 * the block's start): v_k (ns) with |z_k| <= v_k (z = V^-1 d, plus its rounding: cond(V) ns eps
 * sum_j |V^-1_kj| |d_j|) */
static void modal_bounds(const Set *s, const Skip *sk, const double *x, const double *xp0, double *d, double *v)
{
    const int ns = s->ns;
    for (int a = 0; a < ns; a++) d[a] = x[a] - xp0[a];
    const double err = sk->cond * ns * 2.220446049250313e-16;
    for (int k = 0; k < ns; k++) {
        const double *vr = sk->Vr + (size_t)k * ns, *vi = sk->Vi + (size_t)k * ns;
        double zr = 0.0, zi = 0.0, size = 0.0;
        for (int j = 0; j < ns; j++) {
            zr += vr[j] * d[j];
            zi += vi[j] * d[j];
            size += (fabs(vr[j]) + fabs(vi[j])) * fabs(d[j]);
        }
        v[k] = sqrt(zr * zr + zi * zi) + err * size;      /* (modal coordinates of a deflection: no overflow) */
    }
}

/* sum_{j >= 1} |c_j| H^j / j! of a cubic's coefficients c_j = c[j * stride] (of t^j / j!): how far
 * it moves over [0, H] at most */
static double cubic_travel(const double *c, int stride, double H)
{
    return fabs(c[stride]) * H + fabs(c[2 * stride]) * H * H / 2 + fabs(c[3 * stride]) * H * H * H / 6;
}

/* cur (ns x (ns + 8 m + 1), [Phi, W_U, W_UD, g] of a step H) over 2 H: Phi^2, and for input
 * coefficient l (of t^l / l!, U or UD) Phi W_l + sum_{j <= l} W_j H^(l - j) / (l - j)! (the second
 * half sees the cubic shifted by H), g -> Phi g + g; next is scratch */
static void doubled(int ns, int m, double H, double *cur, double *next)
{
    const int nb = ns + 8 * m + 1;
    const double shifts[4] = {1.0, H, H * H / 2, H * H * H / 6};
    for (int a = 0; a < ns; a++) {
        const double *ra = cur + (size_t)a * nb;
        double *out = next + (size_t)a * nb;
        memset(out, 0, (size_t)ns * sizeof(double));           /* Phi times the first half's */
        memcpy(out + ns, ra + ns, (size_t)(nb - ns) * sizeof(double));
        row_times(ns, nb, ra, cur, nb, out);
        for (int half = 0; half < 2; half++)       /* the second half's own, under the shifted cubic */
            for (int l = 1; l < 4; l++)
                for (int j = 0; j < l; j++) {
                    const double f = shifts[l - j];
                    double *o = out + ns + half * 4 * m + l * m;
                    const double *r = ra + ns + half * 4 * m + j * m;
                    for (int q = 0; q < m; q++) o[q] += r[q] * f;
                }
    }
    memcpy(cur, next, (size_t)ns * nb * sizeof(double));
}

/* The blocks' steps under cubic inputs, from the uniform step's W = [Phi, G_j Bk, G_j Bc] and G_0 f0 by
 * doubling: over 2H, Phi^2, and for input coefficient l (of t^l / l!, U or UD) Phi W_l + sum_{j <= l}
 * W_j H^(l - j) / (l - j)! (the second half sees the cubic shifted by H), G_0 f0 -> Phi g + g.
 * Wl[l] holds stride >> 2 l steps (stride a power of two) as [Phi, W_U, W_UD, g] (ns x (ns + 8 m + 1)),
 * transposed. */
static void block_matrices(const Set *s, const Mode *md, int stride, double h, double **Wl, double *cur,
                           double *next)
{
    const int ns = s->ns, m = s->m, nb = ns + 8 * m + 1, nw = ns + 8 * m;
    for (int a = 0; a < ns; a++) {
        memcpy(cur + (size_t)a * nb, md->W + (size_t)a * nw, (size_t)nw * sizeof(double));
        cur[(size_t)a * nb + nw] = md->g0[a];
    }
    double H = h;
    for (int F = 1; F < stride; F *= 2, H *= 2) {
        doubled(ns, m, H, cur, next);
        for (int l = 0; l < LEVELS; l++)
            if ((stride >> (2 * l)) == 2 * F) transpose(ns, nb, cur, Wl[l]);
    }
}

typedef struct {             /* the moduli the blocks' bounds sum, per set */
    double *pair;            /* P x ns: |(Tx V)_a, (Tx V)_b| of each pair */
    double *pen;             /* nc x ns: |a V| on q */
    double *force;           /* nc x smax x ns: |slope_j a V on q + damping a V on qd| */
} Moduli;

static void moduli_of(const Set *s, const Skip *sk, Moduli *mo)
{
    const int ns = s->ns;
    for (int p = 0; p < s->P; p++) {
        const double *ta = sk->TVa + (size_t)s->pairs[2 * p] * ns, *tb = sk->TVa + (size_t)s->pairs[2 * p + 1] * ns;
        for (int k = 0; k < ns; k++) mo->pair[(size_t)p * ns + k] = hypot(ta[k], tb[k]);
    }
    for (int c = 0; c < s->nc; c++) {
        const double *pr = sk->Pr + (size_t)c * ns, *pi = sk->Pi + (size_t)c * ns;
        const double *dr = sk->Dr + (size_t)c * ns, *di = sk->Di + (size_t)c * ns;
        const double *pp = s->pens + (size_t)c * (s->smax + 1), *ff = s->forces + (size_t)c * (s->smax + 1);
        for (int k = 0; k < ns; k++) mo->pen[(size_t)c * ns + k] = hypot(pr[k], pi[k]);
        for (int j = 0; j < s->segments[c]; j++) {
            double slope = (ff[j + 1] - ff[j]) / (pp[j + 1] - pp[j]), cd = s->damping[c];
            double *out = mo->force + ((size_t)c * s->smax + j) * ns;
            for (int k = 0; k < ns; k++) out[k] = hypot(slope * pr[k] + cd * dr[k], slope * pi[k] + cd * di[k]);
        }
    }
}

/* C (4 x m) with its highest terms dropped, from the cubic one down, while each moves it by no
 * more than 1e-12 of its size over a step h: the fit's rounding in the terms a constant or a ramp
 * does not have, harmless over a step, would grow over a block as its length to that power */
static void drop_rounding(int m, double *C, double h)
{
    const double scale[4] = {1.0, h, h * h / 2, h * h * h / 6};
    for (int q = 0; q < m; q++) {
        const double size = fabs(C[q]) + cubic_travel(C + q, m, h);
        for (int j = 3; j >= 1 && fabs(C[j * m + q]) * scale[j] <= 1e-12 * size; j--) C[j * m + q] = 0.0;
    }
}

/* whether the cubics C (4 x m) of a block's first step, carried over its F steps of h, meet the
 * inputs at every sample of the block (the grid's values at F + 1 samples from the block's start,
 * (F + 1) x m) to 1e-12 of each input's own size over the whole grid, size (m): a fitted cubic's
 * rounding in its higher terms, harmless over one step, grows as the block's length cubed. Each
 * input by its own size: inputs differ in unit and scale, and a size shared by all would let a
 * small input drift by 1e-12 of a large one. tmp: m scratch */
static int carries_over(int m, const double *C, const double *samples, int F, double h, const double *size,
                        double *tmp)
{
    for (int k = 1; k <= F; k++) {
        poly(m, C, k * h, tmp);
        for (int q = 0; q < m; q++)
            if (!(fabs(tmp[q] - samples[(size_t)k * m + q]) <= 1e-12 * size[q])) return 0;
    }
    return 1;
}

/* Whether a block of length H from state x under the inputs' cubics U, UD (4 x m each) can hold no
 * change of state (see the header), and in *quiet whether it can hold no new peak either; y (R) the
 * tracked outputs at x, v the free motion's modal bounds, xp (4 x ns) the particular solution's
 * coefficients. Each row moves by at most its free motion's bound plus its forced cubic's travel. */
#define FORCED 11          /* per contact in a block's start: pen, pen', force, the forced cubics of pen and pen' */

/* What a block's bound needs from its start, whatever its length: each tracked row's forced cubic
 * rc (R x 4: Tx xp_j + Tu U_j + Tud UD_j for 1 <= j <= deg, the rest zero: a cubic's travel reads
 * no constant term) and per contact cc (nc x FORCED): its penetration and rate at x, its force (in
 * contact), and their forced cubics. */
static void block_start(const Set *s, const int *state, const double *caT, const double *aq, const double *aqd,
                        const double *U, const double *UD, const double *xp, int deg, double *rc, double *cc,
                        double *rows)
{
    const int ns = s->ns, m = s->m, nc = s->nc;
    for (int r = 0; r < s->R; r++)
        for (int j = 0; j < 4; j++)
            rc[4 * r + j] = j == 0 || j > deg ? 0.0
                            : dot(ns, s->Tx + (size_t)r * ns, xp + (size_t)j * ns)
                              + dot(m, s->Tu + (size_t)r * m, U + j * m) + dot(m, s->Tud + (size_t)r * m, UD + j * m);
    for (int ci = 0; ci < nc; ci++) {
        double *c = cc + (size_t)ci * FORCED;
        for (int j = 0; j < 4; j++) c[3 + j] = c[7 + j] = 0.0;
        gap_of_rows(s, ci, aq[ci], aqd[ci], U, UD, &c[0], &c[1]);       /* at the start: the cubics' values */
        c[2] = state[ci] >= 0 ? spring(s, ci, c[0]) + s->damping[ci] * c[1] : 0.0;
    }
    for (int j = 1; j <= deg; j++) {                      /* the penetrations' and their rates' forced cubics */
        contact_rows(s, caT, xp + (size_t)j * ns, rows, rows + nc);
        for (int ci = 0; ci < nc; ci++) {
            double *c = cc + (size_t)ci * FORCED, p = rows[ci], pd = rows[nc + ci];
            add_inputs(s, ci, U + j * m, UD + j * m, &p, &pd);
            c[3 + j] = p;
            c[7 + j] = pd;
        }
    }
}

static int block_clear(const Set *s, const Skip *sk, const Moduli *mo, const int *state, const double *rc,
                       const double *cc, const double *y, const double *v, double H, const Peaks *pk, double *g,
                       int *quiet)
{
    *quiet = 1;
    const int ns = s->ns;
    for (int k = 0; k < ns; k++) {
        double grow = sk->lam_abs[k] * H;
        g[k] = v[k] * (grow < 2.0 ? grow : 2.0) * (1 + 1e-6);
    }
    for (int r = 0; r < s->R; r++) {
        g[ns + r] = cubic_travel(rc + 4 * r, 1, H) * (1 + 1e-6);   /* the forced travel, kept for the pairs */
        double amp = dot(ns, sk->TVa + (size_t)r * ns, g) + g[ns + r];
        double tol = 1e-10 * fmax(fabs(pk->ymax[r]), fabs(pk->ymin[r]));
        if (!(y[r] + amp <= pk->ymax[r] + tol && y[r] - amp >= pk->ymin[r] - tol)) *quiet = 0;
    }
    for (int p = 0; p < s->P; p++) {
        const double ta = g[ns + s->pairs[2 * p]], tb = g[ns + s->pairs[2 * p + 1]];
        double amp = dot(ns, mo->pair + (size_t)p * ns, g) + sqrt(ta * ta + tb * tb);
        const double ya = y[s->pairs[2 * p]], yb = y[s->pairs[2 * p + 1]];
        if (!(sqrt(ya * ya + yb * yb) + amp <= pk->pmax[p] * (1 + 1e-10))) *quiet = 0;
    }
    for (int ci = 0; ci < s->nc; ci++) {
        const double *c = cc + (size_t)ci * FORCED, pen = c[0], force = c[2];
        const double tq = cubic_travel(c + 3, 1, H) * (1 + 1e-6), td = cubic_travel(c + 7, 1, H) * (1 + 1e-6);
        const double amp = dot(ns, mo->pen + (size_t)ci * ns, g) + tq;
        if (state[ci] < 0) {
            if (!(pen + amp < 0.0)) return 0;              /* stays out: no contact, no graze */
            continue;
        }
        const double *pp = s->pens + (size_t)ci * (s->smax + 1), *ff = s->forces + (size_t)ci * (s->smax + 1);
        int j = state[ci];
        double slope = (ff[j + 1] - ff[j]) / (pp[j + 1] - pp[j]);
        double famp = dot(ns, mo->force + ((size_t)ci * s->smax + j) * ns, g)    /* sign (slope a_q + damping a_qd) */
                      + fabs(slope) * tq + fabs(s->damping[ci]) * td;
        if (!(pen - amp > 0.0 && force - famp > 0.0)) return 0;                     /* stays in */
        if (j > 0 && !(pen - amp > pp[j])) return 0;                                /* on its segment */
        if (j < s->segments[ci] - 1 && !(pen + amp < pp[j + 1])) return 0;
        if (!(force + famp <= pk->fmax[ci] * (1 + 1e-10))) *quiet = 0;              /* no new largest force */
    }
    return 1;
}

/* A stretch: F uniform steps of h in which no contact can change state (block_clear said so) but a
 * peak may come, taken without the steps' event checks, each sample recorded as stepping records it.
 * Under the cubics C = [U, UD] (8 m) carried on, step j's forcing is the cubic shifted by j h, so
 * its forced increment is sum_q j^q g_q with g_q = h^q / q! [W_U, W_UD] C^(q) (+ G_0 f0 for q = 0),
 * C^(q) the cubics' coefficients moved down q terms: x_{j+1} = Phi x_j + sum_q j^q g_q.
 * gq: 4 ns scratch, cq: 8 m, gs: ns; x, x1 (ns) the state in and scratch; aq, aqd the contact rows
 * at the stretch's end on return. */
static void stretch(const Set *s, const Mode *md, const double *caT, const int *reads,
                    const int *state, const double *C, int deg, int F, double h, const double *us,
                    const double *uds, Peaks *pk, double *x, double *x1, double *gq, double *cq, double *gs,
                    double *aq, double *aqd, double *y)
{
    const int ns = s->ns, m = s->m, terms = deg + 1;
    for (int q = 0; q < terms; q++) {
        for (int half = 0; half < 2; half++)
            for (int l = 0; l < 4; l++)
                for (int i = 0; i < m; i++)
                    cq[half * 4 * m + l * m + i] = l + q <= 3 ? C[half * 4 * m + (l + q) * m + i] : 0.0;
        matvec_t(ns, 8 * m, md->WT + (size_t)ns * ns, cq, q == 0 ? md->g0 : NULL, gq + (size_t)q * ns);
        const double f = q == 0 ? 1.0 : q == 1 ? h : q == 2 ? h * h / 2 : h * h * h / 6;
        if (q > 0)
            for (int a = 0; a < ns; a++) gq[(size_t)q * ns + a] *= f;
    }
    memset(gq + (size_t)terms * ns, 0, (size_t)(4 - terms) * ns * sizeof(double));   /* none past the degree */
    for (int j = 0; j < F; j++) {
        const double *g = gq;
        if (terms > 1) {                                          /* sum_q j^q g_q by Horner's rule */
            const double jj = (double)j;
            for (int a = 0; a < ns; a++)
                gs[a] = ((gq[3 * (size_t)ns + a] * jj + gq[2 * (size_t)ns + a]) * jj + gq[(size_t)ns + a]) * jj + gq[a];
            g = gs;
        }
        matvec_t(ns, ns, md->WT, x, g, x1);
        memcpy(x, x1, (size_t)ns * sizeof(double));
        for (int c = 0; c < s->nc; c++)                           /* the rows of the contacts in, alone */
            if (state[c] >= 0) {
                aq[c] = dot(s->n, s->ca + (size_t)c * s->n, x);
                aqd[c] = dot(s->n, s->ca + (size_t)c * s->n, x + s->n);
            }
        record(s, reads, x, aq, aqd, state, us + (size_t)(j + 1) * m, uds + (size_t)(j + 1) * m, pk, y);
    }
    contact_rows(s, caT, x, aq, aqd);
}

static void *alloc(size_t count, int *failed)
{
    void *p = calloc(count ? count : 1, sizeof(double));
    if (!p) *failed = 1;
    return p;
}

static int run_set(const Set *given, int steps, double nominal, const double *times, const double *U,
                   const double *UD, const double *us, const double *uds, const double *x0, const int *state0,
                   int max_events, const Skip *sks, int K, int stride, const int *runs, const int *flat,
                   const double *sizes, Peaks *pk, int *n_events, int *last_contact, double *last_time, int *blocks,
                   int *stretched)
{
    Set own = *given;                             /* the set, with its contacts' on_inputs formed below */
    const Set *s = &own;
    const int n = s->n, ns = s->ns, m = s->m, nc = s->nc, ne = ns + 4 * n;
    Work w;
    int failed = 0, status = OK;
    memset(&w, 0, sizeof w);
    w.set = s;
    w.sks = sks;
    w.K = sks ? K : 0;
    for (int k = 0; k < MODE_SLOTS; k++) {
        Mode *md = &w.modes[k];
        md->key = calloc((size_t)(nc ? nc : 1), sizeof(int));
        if (!md->key) failed = 1;
        md->A = alloc((size_t)ns * ns, &failed);
        md->AT = alloc((size_t)ns * ns, &failed);
        md->Bk = alloc((size_t)n * m, &failed);
        md->Bc = alloc((size_t)n * m, &failed);
        md->f0 = alloc((size_t)n, &failed);
        md->W = alloc((size_t)ns * (ns + 8 * m), &failed);
        md->WT = alloc((size_t)ns * (ns + 8 * m), &failed);
        md->g0 = alloc((size_t)ns, &failed);
    }
    w.E = alloc((size_t)ne * ne, &failed);
    w.tay = alloc(7 * (size_t)ns * ns + 2 * (size_t)ns * (ns + 8 * m + 1) + 4 * (size_t)n, &failed);
    w.X = alloc((size_t)ne * ne, &failed);
    w.work = alloc(isoride_expm_work((size_t)ne), &failed);
    w.Ma = alloc((size_t)nc * n, &failed);
    double *F = alloc(4 * (size_t)n, &failed), *x = alloc((size_t)ns, &failed), *x1 = alloc((size_t)ns, &failed);
    double *y = alloc((size_t)s->R, &failed), *xv = alloc((size_t)ns + 8 * (size_t)m + 1, &failed);  /* [x, U, UD] or a
                                                                                         block's [x, u, u', 1] */
    double *Cu = xv + ns;                         /* the step's input cubics (U, then UD) after a copy of x */
    double *u = alloc(2 * (size_t)m, &failed), *px = alloc((size_t)ns, &failed), *pu = alloc(2 * (size_t)m, &failed);
    double *aq0 = alloc((size_t)nc, &failed), *aqd0 = alloc((size_t)nc, &failed);
    double *caT = alloc((size_t)nc * n, &failed), *urows = alloc(2 * (size_t)nc, &failed);
    double *ends = alloc(4 * (size_t)nc, &failed);   /* each contact's pen and pen' at a step's two ends */
    int *row_of = calloc((size_t)(nc ? nc : 1), sizeof(int));
    failed |= row_of == NULL;
    int *reads = calloc((size_t)(s->R ? s->R : 1), sizeof(int));
    unsigned char *on_inputs = calloc((size_t)nc + 1, 1);
    if (!reads || !on_inputs) failed = 1;
    double *aq1 = alloc((size_t)nc, &failed), *aqd1 = alloc((size_t)nc, &failed);
    int *state = calloc((size_t)(nc ? nc : 1), sizeof(int)), *cand = calloc((size_t)(12 * nc + 1), sizeof(int));   /* 3 items per contact, 3 ints each, and the earliest */
    int *changed_from = calloc((size_t)(nc ? nc : 1), sizeof(int));   /* each contact's last change: its old state, */
    double *changed_at = alloc((size_t)(nc ? nc : 1), &failed);        /* and when */
    int *before = calloc((size_t)(nc ? nc : 1), sizeof(int)), *stamp = calloc((size_t)(nc ? nc : 1), sizeof(int));
    int serial = 0;                               /* the changes' instants, counted: stamp[c] = the last one c changed at */
    if (!state || !cand || !changed_from || !before || !stamp) failed = 1;
    Series se = {0, 0.0, 0.0, {0}, alloc((size_t)SERIES_PIECES * (SERIES_TERMS + 1) * (ns + 4), &failed),
                 alloc(4 * (size_t)n, &failed), alloc(4 * (size_t)n, &failed)};
    const int *run = w.K && stride >= 2 ? runs : NULL;  /* run[i]: uniform steps from step i on under its cubic */
    Moduli mo[MODAL_STATES];
    memset(mo, 0, sizeof mo);
    double *fz = NULL, *xp = NULL, *Ub = NULL, *dz = NULL, *vz = NULL, *gz = NULL, *bcur = NULL, *bnext = NULL;
    double *gq = NULL, *cq = NULL, *gs = NULL, *rc = NULL, *cc = NULL, *crows = NULL;
    if (run) {
        for (int k = 0; k < w.K; k++) {
            if (!sks[k].key) continue;                /* no modal data for this one */
            for (int l = 0; l < LEVELS; l++) w.Wl[k][l] = alloc((size_t)ns * (ns + 8 * m + 1), &failed);
            mo[k].pair = alloc((size_t)(s->P ? s->P : 1) * ns, &failed);
            mo[k].pen = alloc((size_t)(nc ? nc : 1) * ns, &failed);
            mo[k].force = alloc((size_t)(nc ? nc : 1) * s->smax * ns, &failed);
        }
        bcur = alloc((size_t)ns * (ns + 8 * m + 1), &failed);
        bnext = alloc((size_t)ns * (ns + 8 * m + 1), &failed);
        gq = alloc(4 * (size_t)ns, &failed);
        cq = alloc(8 * (size_t)m, &failed);
        gs = alloc((size_t)ns, &failed);
        rc = alloc(4 * (size_t)s->R, &failed);
        cc = alloc((size_t)FORCED * nc, &failed);
        crows = alloc(2 * (size_t)nc, &failed);
        fz = alloc(4 * (size_t)n, &failed);
        xp = alloc(4 * (size_t)ns, &failed);
        Ub = alloc(8 * (size_t)m, &failed);
        dz = alloc((size_t)ns, &failed);
        vz = alloc((size_t)ns, &failed);
        gz = alloc((size_t)ns + (size_t)s->R, &failed);
    }
    if (failed) {
        status = NO_MEMORY;
        goto done;
    }
    for (int c = 0; c < nc; c++)
        for (int i = 0; i < n; i++) w.Ma[(size_t)c * n + i] = dot(n, s->Minv + (size_t)i * n, s->ca + (size_t)c * n);
    int nu = 0;                                   /* the distinct contact rows, transposed */
    for (int c = 0; c < nc; c++) {
        int e = 0;                                /* the first contact of the same row */
        while (e < c && memcmp(s->ca + (size_t)e * n, s->ca + (size_t)c * n, (size_t)n * sizeof(double)) != 0) e++;
        if (e == c) {
            for (int i = 0; i < n; i++) caT[(size_t)i * nc + nu] = s->ca[(size_t)c * n + i];
            row_of[c] = nu++;
        } else {
            row_of[c] = row_of[e];
        }
    }
    for (int i = 1; i < n; i++)                   /* packed: column i of nu entries */
        memmove(caT + (size_t)i * nu, caT + (size_t)i * nc, (size_t)nu * sizeof(double));
    own.nu = nu;
    own.row_of = row_of;
    own.urows = urows;
    for (int r = 0; r < s->R; r++)
        for (int l = 0; l < m; l++)
            if (s->Tu[(size_t)r * m + l] != 0.0 || s->Tud[(size_t)r * m + l] != 0.0) reads[r] = 1;
    for (int c = 0; c < nc; c++)
        for (int l = 0; l < m; l++) on_inputs[c] |= s->cb[(size_t)c * m + l] != 0.0;
    own.on_inputs = on_inputs;

    if (run)
        for (int k = 0; k < w.K; k++)
            if (sks[k].key) moduli_of(s, &sks[k], &mo[k]);
    int next_try = 1, backoff = 1;                /* a block is tried again after backoff steps */
    const double tol = 8 * 2.220446049250313e-16 * (fabs(times[steps]) > 1.0 ? fabs(times[steps]) : 1.0);
    double *ud = u + m, *Cud = Cu + 4 * m;
    memcpy(x, x0, (size_t)ns * sizeof(double));
    memcpy(state, state0, (size_t)nc * sizeof(int));
    double t = times[0];
    for (int c = 0; c < nc; c++) changed_at[c] = -INFINITY;
    contact_rows(s, caT, x, aq0, aqd0);
    record(s, reads, x, aq0, aqd0, state, us, uds, pk, y);
    int i = 1;
    Mode *md = NULL;                              /* the current state's, looked up again after a change */
    while (i <= steps) {
        if (!md) md = mode_of(&w, state);
        if (run && md->modal >= 0 && i >= next_try && run[i] >= 2 && t == times[i - 1]) {
            const int ms = md->modal;
            const Skip *sk = &sks[ms];
            double *Ug = Ub, *UDg = Ub + 4 * m;          /* the first step's cubics, its rounding dropped */
            memcpy(Ug, U + (size_t)(i - 1) * 4 * m, 4 * (size_t)m * sizeof(double));
            memcpy(UDg, UD + (size_t)(i - 1) * 4 * m, 4 * (size_t)m * sizeof(double));
            drop_rounding(m, Ug, nominal);
            drop_rounding(m, UDg, nominal);
            int deg = 0;                                  /* the cubics' degree (0: constant, no forced travel) */
            for (int q = m; q < 4 * m; q++)
                if (Ug[q] != 0.0 || UDg[q] != 0.0) deg = q / m;
            const int steady = deg == 0;
            forcing(s, md, Ug, UDg, deg, fz);                  /* the block's forcing cubic, its forced motion */
            particular(s, sk, fz, deg, xp);
            modal_bounds(s, sk, x, xp, dz, vz);
            block_start(s, state, caT, aq0, aqd0, Ug, UDg, xp, deg, rc, cc, crows);
            for (int r = 0; r < s->R; r++)
                y[r] = dot(ns, s->Tx + (size_t)r * ns, x) + dot(m, s->Tu + (size_t)r * m, Ug)
                       + dot(m, s->Tud + (size_t)r * m, UDg);
            int taken = 0, longest = 0;               /* longest: the longest stretch found clear */
            const int rest = steps - i + 1;           /* the grid steps left */
            int done_here = 0;                        /* nothing can happen in them */
            for (int l = 0, F = stride; l < LEVELS && F >= 2; l++, F >>= 2) {
                int quiet;
                if (run[i] < F || (!steady && !(carries_over(m, Ug, us + (size_t)(i - 1) * m, F, nominal, sizes, u)
                                                 && carries_over(m, UDg, uds + (size_t)(i - 1) * m, F, nominal,
                                                                 sizes + m, u)))
                    || !block_clear(s, sk, &mo[ms], state, rc, cc, y, vz, F * nominal, pk, gz, &quiet))
                    continue;
                if (!quiet) {                             /* a peak may come: a stretch, if no block is quiet */
                    if (!longest) longest = F;
                    continue;
                }
                if (l == 0 && steady && rest > stride && run[i] >= rest && flat[i]   /* constant to the end, */
                    && block_clear(s, sk, &mo[ms], state, rc, cc, y, vz, times[steps] - t, pk, gz, &quiet)
                    && quiet) {                           /* nothing can happen there (|e^{l t} - 1| <= 2 for */
                    *blocks += rest;                      /* any t): the peaks are final, the state past them */
                    done_here = 1;                        /* is not wanted */
                    break;
                }
                if (!w.ready[ms]) {
                    if (!md->stepped && (status = step_matrices(&w, md, nominal)) != OK) goto done;
                    block_matrices(s, md, stride, nominal, w.Wl[ms], bcur, bnext);
                    w.ready[ms] = 1;
                }
                const int nb = ns + 8 * m + 1;            /* [x, U, UD, 1]: the first step's cubics */
                memcpy(xv, x, (size_t)ns * sizeof(double));
                memcpy(xv + ns, Ug, 4 * (size_t)m * sizeof(double));
                memcpy(xv + ns + 4 * m, UDg, 4 * (size_t)m * sizeof(double));
                xv[ns + 8 * m] = 1.0;
                matvec_t(ns, nb, w.Wl[ms][l], xv, NULL, x1);
                memcpy(x, x1, (size_t)ns * sizeof(double));
                i += F;
                t = times[i - 1];
                contact_rows(s, caT, x, aq0, aqd0);
                record(s, reads, x, aq0, aqd0, state, us + (size_t)(i - 1) * m, uds + (size_t)(i - 1) * m, pk, y);
                *blocks += F;                     /* the grid steps a block covers */
                taken = 1;
                break;
            }
            if (done_here) break;
            if (!taken && longest) {                      /* the steps one by one, without their event checks */
                if (!md->stepped && (status = step_matrices(&w, md, nominal)) != OK) goto done;
                stretch(s, md, caT, reads, state, Ub, deg, longest, nominal, us + (size_t)(i - 1) * m,   /* [Ug, UDg] */
                        uds + (size_t)(i - 1) * m, pk, x, x1, gq, cq, gs, aq0, aqd0, y);
                i += longest;
                t = times[i - 1];
                *stretched += longest;
                taken = 1;
            }
            if (taken) {
                backoff = 1;
                continue;
            }
            next_try = i + backoff;
            backoff = backoff < 16 ? 2 * backoff : 16;
        }
        const double t_end = times[i], t_grid = times[i - 1];
        double h = t_end - t;
        const int uniform = t == t_grid && fabs(h - nominal) <= 1e-9 * nominal;
        if (uniform) h = nominal;
        const double *Ug = U + (size_t)(i - 1) * 4 * m, *UDg = UD + (size_t)(i - 1) * 4 * m;
        if (t == t_grid) {
            memcpy(Cu, Ug, 4 * (size_t)m * sizeof(double));
            memcpy(Cud, UDg, 4 * (size_t)m * sizeof(double));
        } else {                                  /* the rest of the step after a change of state */
            shift(m, Ug, t - t_grid, Cu);
            shift(m, UDg, t - t_grid, Cud);
        }
        int forced = 0, built = 0;                /* F (and the series) formed where a dense solution needs it */
        if (uniform) {
            if (!md->stepped && (status = step_matrices(&w, md, h)) != OK) goto done;
            const int nw = ns + 8 * m;
            memcpy(xv, x, (size_t)ns * sizeof(double));          /* [x, U, UD]: Cud follows Cu */
            matvec_t(ns, nw, md->WT, xv, md->g0, x1);
        } else {
            forcing(s, md, Cu, Cud, 3, F);
            forced = 1;
            series_build(s, md, md->norm, x, F, h, &se);
            built = 1;
            if (se.k > 0) series_at(s, &se, h, x1);
            else if ((status = dense(&w, md, x, F, h, x1)) != OK) goto done;
        }
        /* the event functions of the contacts in their states, at the step's ends */
        contact_rows(s, caT, x1, aq1, aqd1);
        poly(m, Cu, h, u);
        poly(m, Cud, h, ud);
        int nflag = 0;
        gaps(s, aq0, aqd0, Cu, Cud, ends, ends + nc);
        gaps(s, aq1, aqd1, u, ud, ends + 2 * nc, ends + 3 * nc);
        for (int c = 0; c < nc; c++) {
            const double p0 = ends[c], d0 = ends[nc + c], p1 = ends[2 * nc + c], d1 = ends[3 * nc + c];
            if (state[c] < 0 && p0 <= 0.0 && p1 <= 0.0 && !(d0 > 0 && d1 < 0)) continue;   /* out, not reaching in:
                                                                                     no item below can fire */
            int items[3][2], ni = 0;
            if (state[c] < 0) {
                items[ni][0] = ON; items[ni++][1] = 0;
            } else {
                items[ni][0] = OFF; items[ni++][1] = 0;
                if (state[c] > 0) { items[ni][0] = DOWN; items[ni++][1] = state[c] - 1; }
                if (state[c] < s->segments[c] - 1) { items[ni][0] = UP; items[ni++][1] = state[c] + 1; }
            }
            for (int k = 0; k < ni; k++) {
                int what = items[k][0], seg = items[k][1];
                int hit = what == ON && p0 <= 0.0 && p1 <= 0.0     /* min(pen, force) > 0 needs pen > 0 */
                          ? 0 : event_value(s, c, what, seg, p1, d1) > 0 || event_value(s, c, what, seg, p0, d0) > 0;
                if (!hit && what == ON) hit = grazed(p0, p1, d0 * h, d1 * h);
                if (hit) {
                    cand[3 * nflag] = c;
                    cand[3 * nflag + 1] = what;
                    cand[3 * nflag + 2] = seg;
                    nflag++;
                }
            }
        }
        double best = -1.0;
        int nbest = 0, *best_items = cand + 3 * nflag;   /* indices into cand */
        if (nflag) {
            if (!forced) forcing(s, md, Cu, Cud, 3, F);
            forced = 1;
            if (!built) series_build(s, md, md->norm, x, F, h, &se);
            built = 1;
            Probe pr = {&w, md, &se, x, F, Cu, Cud, 0, 0, 0, OK, px, pu, pu + m};
            for (int k = 0; k < nflag; k++) {
                pr.c = cand[3 * k];
                pr.what = cand[3 * k + 1];
                pr.seg = cand[3 * k + 2];
                double f0 = probe_value(&pr, 0.0), f1 = probe_value(&pr, h), lo, hi;
                if (f0 > 0) {
                    lo = hi = 0.0;
                } else if (f1 > 0) {
                    locate(&pr, 0.0, h, f0, f1, tol, &lo, &hi);
                } else if (pr.what == ON) {           /* both ends clear: a graze reaching in? */
                    double r = largest_gap_at(&pr, h), fr = probe_value(&pr, r), pend;
                    if (!(fr > 0) && probe_gap(&pr, r, &pend) > 0) {   /* in, but past the deepest point a
                                                                         damper pulls: take the rise */
                        Probe pg = pr;
                        pg.what = GAP;
                        double g0 = probe_value(&pg, 0.0), g1 = probe_value(&pg, r), glo, ghi;
                        if (g0 <= 0.0) {
                            locate(&pg, 0.0, r, g0, g1, tol, &glo, &ghi);
                            if (pg.status != OK) pr.status = pg.status;
                            r = ghi;
                            fr = probe_value(&pr, r);
                        }
                    }
                    if (!(fr > 0)) continue;
                    locate(&pr, 0.0, r, f0, fr, tol, &lo, &hi);
                } else {
                    continue;
                }
                if (pr.status != OK) {
                    status = pr.status;
                    goto done;
                }
                (void)lo;
                if (best < 0 || hi < best - tol) {
                    best = hi;
                    nbest = 0;
                    best_items[nbest++] = k;
                } else if (fabs(hi - best) <= tol) {
                    best_items[nbest++] = k;
                }
            }
        }
        if (best < 0) {                            /* no change of state in the step */
            double *swap;
            memcpy(x, x1, (size_t)ns * sizeof(double));
            swap = aq0; aq0 = aq1; aq1 = swap;
            swap = aqd0; aqd0 = aqd1; aqd1 = swap;
            t = t_end;
            record(s, reads, x, aq0, aqd0, state, us + (size_t)i * m, uds + (size_t)i * m, pk, y);
            i++;
            continue;
        }
        const double tau = best;                  /* F and the series are formed: a change needs a flagged item */
        if (se.k > 0) series_at(s, &se, tau, x1);
        else if ((status = dense(&w, md, x, F, tau, x1)) != OK) goto done;
        poly(m, Cu, tau, u);
        poly(m, Cud, tau, ud);
        serial++;
        for (int k = 0; k < nbest; k++) {         /* the items in order: a contact's last one sets its state */
            int j = best_items[k], c = cand[3 * j], what = cand[3 * j + 1], seg = cand[3 * j + 2];
            double pen, pend;
            gap(s, c, x1, u, ud, &pen, &pend);
            if (stamp[c] != serial) {
                stamp[c] = serial;
                before[c] = state[c];
            }
            state[c] = what == ON ? segment(s, c, pen > 0 ? pen : 0.0) : what == OFF ? -1 : seg;
        }
        for (int k = 0; k < nbest; k++) {         /* each contact changed once, as the Python integrator lists it */
            const int c = cand[3 * best_items[k]];
            if (stamp[c] != serial) continue;     /* counted */
            stamp[c] = 0;
            if (t + tau - changed_at[c] <= tol && changed_from[c] == state[c]) {
                --*n_events;                      /* its last change undone at once (rounding at a root): none */
                changed_at[c] = -INFINITY;
            } else {
                ++*n_events;
                changed_at[c] = t + tau;
                changed_from[c] = before[c];
            }
        }
        md = NULL;
        *last_contact = cand[3 * best_items[0]];
        *last_time = t + tau;
        if (*n_events > max_events) {
            status = CHATTER;
            goto done;
        }
        memcpy(x, x1, (size_t)ns * sizeof(double));
        t = t + tau;
        if (t_end - t <= tol) {                    /* the change is on the sample: that sample is it */
            t = t_end;
            i++;
        }
        contact_rows(s, caT, x, aq0, aqd0);
        record(s, reads, x, aq0, aqd0, state, u, ud, pk, y);
    }
done:
    for (int k = 0; k < MODE_SLOTS; k++) {
        Mode *md = &w.modes[k];
        free(md->key); free(md->A); free(md->Bk); free(md->Bc); free(md->f0);
        free(md->W); free(md->WT); free(md->AT); free(md->g0);
    }
    for (int k = 0; k < MODAL_STATES; k++) {
        for (int l = 0; l < LEVELS; l++) free(w.Wl[k][l]);
        free(mo[k].pair); free(mo[k].pen); free(mo[k].force);
    }
    free(gq); free(cq); free(gs); free(rc); free(cc); free(crows);
    free(se.v); free(se.mf); free(se.Fp);
    free(fz); free(xp); free(Ub); free(dz); free(vz); free(gz); free(bcur); free(bnext);
    free(w.E); free(w.X); free(w.work); free(w.Ma); free(w.tay);
    free(F); free(x); free(x1); free(y); free(xv); free(u); free(px); free(pu); free(state); free(cand);
    free(aq0); free(aqd0); free(aq1); free(aqd1); free(caT); free(urows); free(ends); free(row_of); free(reads); free(on_inputs);
    free(changed_from); free(changed_at); free(before); free(stamp);
    return status;
}

/* whether the cubics B (4 x m) continue A (4 x m) a step h later, to 1e-12 of how far each moves over
 * the step (tmp: 4 m scratch) */
static int continues(int m, const double *A, const double *B, double h, double *tmp)
{
    shift(m, A, h, tmp);
    for (int q = 0; q < m; q++) {
        const double size = fabs(A[q]) + cubic_travel(A + q, m, h);
        const double scale[4] = {1.0, h, h * h / 2, h * h * h / 6};
        for (int j = 0; j < 4; j++)
            if (!(fabs(B[j * m + q] - tmp[j * m + q]) * scale[j] <= 1e-12 * size)) return 0;
    }
    return 1;
}

/* run[j] (j = 1 .. steps) of one grid: how many uniform steps from step j on carry step j's input
 * cubics on (the same polynomial: constant, a ramp, a profile's straight stretch); 0 where step j is
 * not uniform */
static void continuing_runs(int m, int steps, double nominal, const double *times, const double *U, const double *UD,
                            int *run)
{
    double tmp[4 * 64];                          /* m <= 64 inputs (the caller checks) */
    run[0] = run[steps + 1] = 0;
    for (int j = steps; j >= 1; j--) {
        const double *Uj = U + (size_t)(j - 1) * 4 * m, *UDj = UD + (size_t)(j - 1) * 4 * m;
        int ok = fabs(times[j] - times[j - 1] - nominal) <= 1e-9 * nominal;
        run[j] = !ok ? 0 : (j < steps && run[j + 1] && continues(m, Uj, Uj + 4 * m, nominal, tmp)
                            && continues(m, UDj, UDj + 4 * m, nominal, tmp)) ? run[j + 1] + 1 : 1;
    }
}

/* size (2 m) of one grid: each input's and then each rate's largest magnitude over its samples */
static void input_sizes(int m, int steps, const double *us, const double *uds, double *size)
{
    for (int q = 0; q < 2 * m; q++) size[q] = 0.0;
    for (int j = 0; j <= steps; j++)
        for (int q = 0; q < m; q++) {
            const double v = fabs(us[(size_t)j * m + q]), vd = fabs(uds[(size_t)j * m + q]);
            size[q] = v > size[q] ? v : size[q];
            size[m + q] = vd > size[m + q] ? vd : size[m + q];
        }
}

/* flat[j] (j = 1 .. steps) of one grid: whether the inputs at its samples j - 1 .. steps all lie within
 * 1e-12 of their size of each other (constant to the end: a step's cubic carried on by run[] may
 * drift by that much a step, and over a long rest much more) */
static void flat_to_end(int m, int steps, const double *us, const double *uds, int *flat)
{
    double lo[128], hi[128];                     /* u then u' (m <= 64 inputs, as the caller checks) */
    for (int q = 0; q < 2 * m; q++) lo[q] = hi[q] = q < m ? us[(size_t)steps * m + q] : uds[(size_t)steps * m + q - m];
    flat[0] = flat[steps + 1] = 0;
    for (int j = steps; j >= 1; j--) {
        int ok = 1;
        for (int q = 0; q < 2 * m; q++) {
            const double v = q < m ? us[(size_t)(j - 1) * m + q] : uds[(size_t)(j - 1) * m + q - m];
            lo[q] = v < lo[q] ? v : lo[q];
            hi[q] = v > hi[q] ? v : hi[q];
            const double size = fabs(lo[q]) > fabs(hi[q]) ? fabs(lo[q]) : fabs(hi[q]);
            ok = ok && hi[q] - lo[q] <= 1e-12 * size;
        }
        flat[j] = ok;
    }
}

/* The batch: see isoride_events.h. */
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
                         int *events, int *last_contact, double *last_time, int *status, int *blocks, int *stretched)
{
    if (B < 0 || n < 1 || ns < 2 * n || m < 0 || nc < 0 || smax < 1 || R < 0 || P < 0 || N < 1 || G < 1 || threads < 1
        || stride < 1 || (stride & (stride - 1)) != 0 || K < 0 || K > MODAL_STATES)
        return 1;
    for (int p = 0; p < P; p++)
        if (pairs[2 * p] < 0 || pairs[2 * p] >= R || pairs[2 * p + 1] < 0 || pairs[2 * p + 1] >= R) return 1;
    (void)threads;
    int *runs = NULL;                           /* per grid, for the blocks */
    double *sizes = NULL;                       /* per grid, its inputs' sizes (2 m) */
    if (stride >= 2 && m <= 64) {                /* blocks (at most 64 inputs, as any model has) */
        runs = calloc(2 * (size_t)G * (N + 2), sizeof(int));     /* each grid's run[], then its flat[] */
        sizes = calloc(2 * (size_t)G * m + 1, sizeof(double));
        if (!runs || !sizes) {
            free(runs);
            free(sizes);
            for (int b = 0; b < B; b++) status[b] = NO_MEMORY;
            return 0;
        }
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
#endif
        for (int g = 0; g < G; g++)
            if (steps[g] >= 1 && steps[g] <= N)
            {
                continuing_runs(m, steps[g], nominal[g], times + (size_t)g * (N + 1), U + (size_t)g * N * 4 * m,
                                UD + (size_t)g * N * 4 * m, runs + (size_t)g * (N + 2));
                flat_to_end(m, steps[g], us + (size_t)g * (N + 1) * m, uds + (size_t)g * (N + 1) * m,
                            runs + (size_t)(G + g) * (N + 2));
                input_sizes(m, steps[g], us + (size_t)g * (N + 1) * m, uds + (size_t)g * (N + 1) * m,
                            sizes + (size_t)g * 2 * m);
            }
    }
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
#endif
    for (int b = 0; b < B; b++) {
        const size_t sb = (size_t)b;
        Set s = {n, ns, m, nc, smax, R, P,
                 A0 + sb * ns * ns, Minv + sb * n * n, Bk + sb * n * m, Bc + sb * n * m,
                 ca + sb * nc * n, cb + sb * nc * m, sign + sb * nc, offset + sb * nc, damping + sb * nc,
                 pens + sb * nc * (smax + 1), forces + sb * nc * (smax + 1), baseline, segments + sb * nc,
                 Tx + sb * R * ns, Tu + sb * R * m, Tud + sb * R * m, pairs, NULL, 0, NULL, NULL};
        Peaks pk = {ymin + sb * R, ymax + sb * R, pmax + sb * P, fmax + sb * nc};
        for (int r = 0; r < R; r++) {
            pk.ymin[r] = INFINITY;
            pk.ymax[r] = -INFINITY;
        }
        for (int p = 0; p < P; p++) pk.pmax[p] = 0.0;
        for (int c = 0; c < nc; c++) pk.fmax[c] = 0.0;
        events[b] = 0;
        blocks[b] = 0;
        stretched[b] = 0;
        last_contact[b] = -1;
        last_time[b] = 0.0;
        const int gb = grid[b];
        if (gb < 0 || gb >= G) {
            status[b] = BAD_STEPS;
            continue;
        }
        const size_t sg = (size_t)gb;
        int st = steps[gb];
        if (st < 1 || st > N) {
            status[b] = BAD_STEPS;
            continue;
        }
        Skip sks[MODAL_STATES];                   /* the modal data are read only where given */
        int any = 0;
        memset(sks, 0, sizeof sks);
        for (int k = 0; k < K; k++) {
            const size_t e = sb * K + k;
            if (!modal[e]) continue;
            sks[k] = (Skip){mkeys + e * nc, cond[e], lam_abs + e * ns, Vr + e * ns * ns, Vi + e * ns * ns,
                            TVa + e * R * ns, Pr + e * nc * ns, Pi + e * nc * ns, Dr + e * nc * ns,
                            Di + e * nc * ns, Xinf + e * 4 * ns * n};
            any = 1;
        }
        status[b] = run_set(&s, st, nominal[gb], times + sg * (N + 1), U + sg * N * 4 * m, UD + sg * N * 4 * m,
                            us + sg * (N + 1) * m, uds + sg * (N + 1) * m, x0 + sb * ns, state0 + sb * nc,
                            max_events, any ? sks : NULL, K, stride, runs ? runs + sg * (N + 2) : NULL,
                            runs ? runs + ((size_t)G + sg) * (N + 2) : NULL, sizes ? sizes + sg * 2 * m : NULL, &pk,
                            &events[b], &last_contact[b], &last_time[b], &blocks[b], &stretched[b]);
    }
    free(runs);
    free(sizes);
    return 0;
}
