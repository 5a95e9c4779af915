/*
 * FMI 2.0 model exchange and co-simulation for an isoride topology.
 *
 *   M qdd + C qd + K q = Khat u + Chat r + B F,
 *   y = Cq q + Cv qd + Ca qdd + Du (u, F) + Dud (r, 0)
 *
 * with M, C, K, Khat, Chat, B and the output matrices from the generated kernel
 * (<topology>_matrices, _loads, _outputs), u the road heights under the front and rear tyre
 * (m), r their vertical velocities (m/s) and F the engine's force and moment at the
 * powertrain CoM. The inputs are w = (u_f, u_r, r_f, r_r, F...). States x = (q, qd, z), z the
 * mounts' internal states; the model starts at rest.
 *
 * Maxwell and hydraulic mounts (isoride.analysis.mounts): an axis with one has the elongation
 * e = a^T q (a: its deflection output's row of Cq) and the force f = d0 e + d1 e' + c^T z,
 * z' = A z + b e. The kernel holds the axis as a spring k beside a damper c; the mount adds
 * (d0 - k) a a^T to K, (d1 - c) a a^T to C and the states' force a c^T z, and every output
 * that the axis' force moves takes (d0 - k) e + (d1 - c) e' + c^T z times its entry of the
 * axis' output column d. The outputs are affine in k, so d a^T = (Cq(k) - Cq(k = 0)) / k. The
 * state forms, a and d are recomputed from the parameters whenever one changes.
 *
 * Co-simulation integrates one communication step [t, t + h] exactly for inputs linear over
 * the step (first-order hold, as isoride's time_response):
 *   w(t + s) = w0 + w1 s,  w = (u, r),  x(t + h) = Phi x + G0 w0 + G1 w1,
 *   [Phi G0 G1] = the top rows of expm(h [[A, B, 0], [0, 0, I], [0, 0, 0]]).
 * The heights' slope w1 is the rate input r, or its input derivative where the master set one,
 * which is then the rate too (a master that sets the heights' derivatives need not set r);
 * every other input's slope is its input derivative, or 0 (held). expm is recomputed when h
 * or a parameter changes.
 *
 * Compile-time configuration (isoride_fmu_config.h, written by isoride.export.fmu):
 * ISO_KERNEL_HEADER, ISO_MATRICES, ISO_LOADS, ISO_OUTPUTS, ISO_NDOF, ISO_NPARAM, ISO_NU (the
 * kernel's inputs, the two road heights first), ISO_NKOUT (its output rows), ISO_NPOINTS and
 * iso_points (sprung-body points, m), ISO_GUID, iso_start_values and iso_param_names, the
 * parameter spec's rules (iso_param_min, iso_param_max, iso_param_positive: a value set outside
 * is refused; ISO_NORDERED pairs iso_param_ordered that must be ordered, b < p); the
 * mounts: ISO_NMOUNT, ISO_NZ (their states), and per mount iso_mount_model (MOUNT_MAXWELL or
 * MOUNT_HYDRAULIC), iso_mount_k and iso_mount_c (the axis' stiffness and damping parameters),
 * iso_mount_row (its deflection output), iso_mount_nz (its states), iso_mount_first (where its
 * own parameters start in iso_mount_params: a Maxwell mount's k1, c1, k2, c2 ..., a hydraulic
 * one's c_r, A_p, C1, C2, I_i, R_i) and iso_mount_names.
 * Value references: parameters 0..P-1, then the inputs w, the outputs y, the mounts' states z
 * and their derivatives.
 */
#include "isoride_fmu_config.h"
#include ISO_KERNEL_HEADER
#include "expm.h"
#include "fmi2Functions.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define N ISO_NDOF
#define NP ISO_NPARAM
#define NM ISO_NMOUNT         /* mounts with internal states */
#define NZ ISO_NZ             /* their states */
#define NS (2 * N + NZ)       /* states */
#define NU ISO_NU             /* kernel inputs: road heights, then the engine loads */
#define NW (NU + 2)           /* FMU inputs: the road heights, their rates, the engine loads */
#define NY (ISO_NKOUT + 2 * ISO_NPOINTS)
#define NE (NS + 2 * NW)      /* augmented first-order-hold system */
#define VR_INPUT NP
#define VR_OUT (NP + NW)
#define VR_Z (VR_OUT + NY)
#define VR_DZ (VR_Z + NZ)
#define NVR (VR_DZ + NZ)
#define NR (2 * N + NW + NZ)  /* right-hand sides of the mass matrix' solve */

enum { MOUNT_MAXWELL = 1, MOUNT_HYDRAULIC = 2 };     /* as isoride.export.fmu writes them */

enum phase { INSTANTIATED, INITIALISING, RUNNING, TERMINATED, FAILED };

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    fmi2Type kind;
    enum phase phase;
    double p[NP];
    double t;
    double x[NS];
    double w[NW];             /* inputs as last set */
    double w_now[NW];         /* inputs at time t (extrapolated over the last step) */
    double dw[NW];            /* first input derivatives for the next step */
    int dw_set[NW];
    int dirty;                /* parameters changed: matrices and step matrices stale */
    double h;                 /* step the step matrices belong to (0: none) */
    char msg[320];            /* why the matrices could not be assembled */
    /* qdd = MinvBw w - MinvK q - MinvC qd - MinvZ z */
    double MinvK[N * N], MinvC[N * N], MinvBw[N * NW], MinvZ[N * NZ + 1];
    double Cq[NY * N], Cv[NY * N], Ca[NY * N], Dw[NY * NW];
    /* each mount: its axis a, output column d, d0 - k and d1 - c; its states' z' = Az z + bz e,
     * force cz^T z (Az block-diagonal over the mounts) */
    double ma[NM * N + 1], md[NM * NY + 1], dk[NM + 1], dc[NM + 1];
    double Az[NZ * NZ + 1], bz[NZ + 1], cz[NZ + 1];
    int zmount[NZ + 1];       /* the mount of each state */
    double Phi[NS * NS], G0[NS * NW], G1[NS * NW];
    double work[NE * NE * 2 + 8 * NE * NE + 2 * NE];
} Instance;

static const char *const SINGULAR = "the mass matrix is singular or a matrix is not finite at these parameters";

static void logf_(Instance *in, fmi2Status status, const char *msg)
{
    if (in && in->cb.logger)
        in->cb.logger(in->cb.componentEnvironment, in->name, status, "logStatusError", "%s", msg);
}

static fmi2Status fail(Instance *in, const char *msg)
{
    logf_(in, fmi2Error, msg);
    return fmi2Error;
}

/* Column j of an (r x NW) input matrix from the kernel's road (heights, rates) and load columns. */
static void input_columns(size_t rows, const double *Kh, const double *Ch, const double *L, size_t nl,
                          double *out)
{
    for (size_t i = 0; i < rows; i++) {
        double *o = out + i * NW;
        o[0] = Kh[i * 2]; o[1] = Kh[i * 2 + 1];
        o[2] = Ch[i * 2]; o[3] = Ch[i * 2 + 1];
        for (size_t k = 0; k < NU - 2; k++) o[4 + k] = L[i * nl + k];
    }
}

/* Parameter j of mount m, checked: positive (or, with may_be_zero, non-negative) and finite;
 * NAN with the reason in in->msg otherwise. */
static double mount_value(Instance *in, int m, int j, const char *what, int may_be_zero)
{
    const double v = in->p[j];
    if (isfinite(v) && (v > 0.0 || (may_be_zero && v == 0.0))) return v;
    snprintf(in->msg, sizeof in->msg, "%s = %g: the %s mount's %s must be %s and finite", iso_param_names[j], v,
             iso_mount_names[m], what, may_be_zero ? "non-negative" : "positive");
    return NAN;
}

/* The state form of mount m (K* = d0 + d1 s + c^T (s I - A)^-1 b) at the parameters, static
 * stiffness k: d0 and d1 in *d0, *d1, A, b, c in its rows `at` of Az, bz, cz. -1 (in->msg says
 * why) for values that leave no mount, as isoride.analysis.mounts refuses them. */
static int mount_form(Instance *in, int m, double k, size_t at, double *d0, double *d1)
{
    const int *own = iso_mount_params + iso_mount_first[m];
    const size_t nz = (size_t)iso_mount_nz[m];
    double *A = in->Az + at * NZ + at, *b = in->bz + at, *c = in->cz + at;
    if (iso_mount_model[m] == MOUNT_MAXWELL) {
        /* z_i the deflection of branch i's damper: z_i' = (e - z_i) k_i / c_i, f = (k + sum k_i) e - sum k_i z_i */
        *d0 = k;
        *d1 = 0.0;
        for (size_t i = 0; i < nz; i++) {
            const double ki = mount_value(in, m, own[2 * i], "branch stiffness", 0);
            const double ci = mount_value(in, m, own[2 * i + 1], "branch damping", 0);
            if (isnan(ki) || isnan(ci)) return -1;
            *d0 += ki;
            A[i * NZ + i] = -ki / ci;
            b[i] = ki / ci;
            c[i] = -ki;
        }
        return 0;
    }
    /* hydraulic: the fluid column x_f (m) and its velocity; m_f x_f'' + c_f x_f' + (k1 + k2) x_f = k1 e,
     * f = (k_r + k1) e + c_r e' - k1 x_f */
    const double c_r = mount_value(in, m, own[0], "rubber damping c_r", 1);
    const double A_p = mount_value(in, m, own[1], "piston area A_p", 0);
    const double C1 = mount_value(in, m, own[2], "upper chamber compliance C1", 0);
    const double C2 = mount_value(in, m, own[3], "lower chamber compliance C2", 0);
    const double I_i = mount_value(in, m, own[4], "inertia track inertance I_i", 0);
    const double R_i = mount_value(in, m, own[5], "inertia track resistance R_i", 1);
    if (isnan(c_r) || isnan(A_p) || isnan(C1) || isnan(C2) || isnan(I_i) || isnan(R_i)) return -1;
    const double A2 = A_p * A_p, k_r = k - A2 / (C1 + C2);
    if (!(k_r > 0.0)) {
        snprintf(in->msg, sizeof in->msg, "%s = %g N/m leaves the %s hydraulic mount's rubber path k_r = %g N/m, "
                 "not positive (its fluid path alone, A_p^2/(C1 + C2), is %g N/m)",
                 iso_param_names[iso_mount_k[m]], k, iso_mount_names[m], k_r, A2 / (C1 + C2));
        return -1;
    }
    const double m_f = I_i * A2, c_f = R_i * A2, k1 = A2 / C1, k2 = A2 / C2;
    *d0 = k_r + k1;
    *d1 = c_r;
    A[0] = 0.0;               A[1] = 1.0;
    A[NZ] = -(k1 + k2) / m_f; A[NZ + 1] = -c_f / m_f;
    b[0] = 0.0; b[1] = k1 / m_f;
    c[0] = -k1; c[1] = 0.0;
    return 0;
}

/* Each mount's axis a, output column d and state form, with K and C (the kernel's) corrected
 * and the states' force columns a c^T in Z (N x NZ). -1 with in->msg set where they fail. */
static int mounts(Instance *in, double *K, double *C, double *Z)
{
    double p0[NP], Cq0[NY * N], Cv0[NY * N], Ca0[NY * N], Du0[NY * NU], Dud0[NY * NU];
    size_t at = 0;
    memset(in->Az, 0, sizeof in->Az);
    for (int m = 0; m < NM; m++) {
        const int jk = iso_mount_k[m], jc = iso_mount_c[m];
        const double k = in->p[jk];
        double *a = in->ma + m * N, *d = in->md + m * NY, aa = 0.0, d0, d1;
        if (!(isfinite(k) && k > 0.0)) {
            snprintf(in->msg, sizeof in->msg, "%s = %g: the static stiffness of the %s mount must be positive "
                     "and finite", iso_param_names[jk], k, iso_mount_names[m]);
            return -1;
        }
        memcpy(a, in->Cq + iso_mount_row[m] * N, N * sizeof(double));
        for (int j = 0; j < N; j++) aa += a[j] * a[j];
        memcpy(p0, in->p, sizeof p0);              /* the outputs without the axis' spring */
        p0[jk] = 0.0;
        ISO_OUTPUTS(p0, ISO_NPOINTS, iso_points, Cq0, Cv0, Ca0, Du0, Dud0);
        for (int r = 0; r < NY; r++) {
            double v = 0.0;
            for (int j = 0; j < N; j++) v += (in->Cq[r * N + j] - Cq0[r * N + j]) * a[j];
            d[r] = v / (k * aa);
        }
        if (mount_form(in, m, k, at, &d0, &d1) != 0) return -1;
        in->dk[m] = d0 - k;
        in->dc[m] = d1 - in->p[jc];
        for (int i = 0; i < N; i++) {
            for (int j = 0; j < N; j++) {
                K[i * N + j] += in->dk[m] * a[i] * a[j];
                C[i * N + j] += in->dc[m] * a[i] * a[j];
            }
            for (int s = 0; s < iso_mount_nz[m]; s++) Z[i * NZ + at + s] = a[i] * in->cz[at + s];
        }
        for (int s = 0; s < iso_mount_nz[m]; s++) in->zmount[at + s] = m;
        at += (size_t)iso_mount_nz[m];
    }
    return 0;
}

/* M^-1 [K C Bw Z] and the output matrices from the kernel, with the mounts; -1 (in->msg says
 * why) if M is singular, a matrix is not finite or a mount's values leave no mount. */
static int assemble(Instance *in)
{
    double M[N * N], C[N * N], K[N * N], Khat[N * 2], Chat[N * 2], B[N * (NU - 2) + 1];
    double R[N * NR], Bw[N * NW], Z[N * NZ + 1];
    double Du[NY * NU], Dud[NY * NU], Dr[NY * 2], Ddr[NY * 2], Dl[NY * (NU - 2) + 1];
    size_t piv[N];
    snprintf(in->msg, sizeof in->msg, "%s", SINGULAR);
    ISO_MATRICES(in->p, M, C, K, Khat, Chat);
    ISO_LOADS(in->p, B);
    ISO_OUTPUTS(in->p, ISO_NPOINTS, iso_points, in->Cq, in->Cv, in->Ca, Du, Dud);
    if (mounts(in, K, C, Z) != 0) return -1;
    input_columns(N, Khat, Chat, B, NU - 2, Bw);
    for (int i = 0; i < NY; i++) {               /* split Du, Dud into road and load columns */
        Dr[2 * i] = Du[i * NU]; Dr[2 * i + 1] = Du[i * NU + 1];
        Ddr[2 * i] = Dud[i * NU]; Ddr[2 * i + 1] = Dud[i * NU + 1];
        for (int k = 0; k < NU - 2; k++) Dl[i * (NU - 2) + k] = Du[i * NU + 2 + k];
    }
    input_columns(NY, Dr, Ddr, Dl, NU - 2, in->Dw);
    for (int i = 0; i < N; i++) {
        double *row = R + i * NR;
        memcpy(row, K + i * N, N * sizeof(double));
        memcpy(row + N, C + i * N, N * sizeof(double));
        memcpy(row + 2 * N, Bw + i * NW, NW * sizeof(double));
        memcpy(row + 2 * N + NW, Z + i * NZ, NZ * sizeof(double));
    }
    if (isoride_lu_solve(N, NR, M, R, piv) != 0) return -1;
    for (int i = 0; i < N * NR; i++)
        if (!isfinite(R[i])) return -1;
    for (int i = 0; i < NM * NY; i++)
        if (!isfinite(in->md[i])) return -1;
    for (int i = 0; i < N; i++) {
        const double *row = R + i * NR;
        memcpy(in->MinvK + i * N, row, N * sizeof(double));
        memcpy(in->MinvC + i * N, row + N, N * sizeof(double));
        memcpy(in->MinvBw + i * NW, row + 2 * N, NW * sizeof(double));
        memcpy(in->MinvZ + i * NZ, row + 2 * N + NW, NZ * sizeof(double));
    }
    in->dirty = 0;
    in->h = 0.0;
    return 0;
}

static int ensure_matrices(Instance *in)
{
    if (!in->dirty) return 0;
    for (int k = 0; k < ISO_NORDERED; k++) {             /* b < p: the rear contact inside the wheelbase */
        const int a = iso_param_ordered[2 * k], b = iso_param_ordered[2 * k + 1];
        if (!(in->p[a] < in->p[b])) {
            snprintf(in->msg, sizeof in->msg, "parameter %s = %g must be less than %s = %g", iso_param_names[a],
                     in->p[a], iso_param_names[b], in->p[b]);
            return -1;
        }
    }
    return assemble(in);
}

/* qdd at state x and inputs w. */
static void acceleration(const Instance *in, const double *x, const double *w, double *qdd)
{
    for (int i = 0; i < N; i++) {
        double a = 0.0;
        for (int k = 0; k < NW; k++) a += in->MinvBw[i * NW + k] * w[k];
        for (int j = 0; j < N; j++) a -= in->MinvK[i * N + j] * x[j] + in->MinvC[i * N + j] * x[N + j];
        for (int s = 0; s < NZ; s++) a -= in->MinvZ[i * NZ + s] * x[2 * N + s];
        qdd[i] = a;
    }
}

/* The elongation e = a^T q of mount m's axis at x (its rate with the velocities: offset N). */
static double elongation(const Instance *in, int m, const double *q)
{
    double e = 0.0;
    for (int j = 0; j < N; j++) e += in->ma[m * N + j] * q[j];
    return e;
}

/* z' of the mounts' states at state x. */
static void mount_rates(const Instance *in, const double *x, double *dz)
{
    for (int s = 0; s < NZ; s++) {
        double v = in->bz[s] * elongation(in, in->zmount[s], x);
        for (int r = 0; r < NZ; r++) v += in->Az[s * NZ + r] * x[2 * N + r];
        dz[s] = v;
    }
}

/* Every output at state x and inputs w. */
static void outputs(const Instance *in, const double *x, const double *w, double *y)
{
    double qdd[N], f[NM + 1];
    acceleration(in, x, w, qdd);
    for (int m = 0, s = 0; m < NM; m++) {          /* each mount's force beyond the axis' k e + c e' */
        double v = in->dk[m] * elongation(in, m, x) + in->dc[m] * elongation(in, m, x + N);
        for (int end = s + iso_mount_nz[m]; s < end; s++) v += in->cz[s] * x[2 * N + s];
        f[m] = v;
    }
    for (int r = 0; r < NY; r++) {
        double v = 0.0;
        for (int j = 0; j < N; j++)
            v += in->Cq[r * N + j] * x[j] + in->Cv[r * N + j] * x[N + j] + in->Ca[r * N + j] * qdd[j];
        for (int k = 0; k < NW; k++) v += in->Dw[r * NW + k] * w[k];
        for (int m = 0; m < NM; m++) v += in->md[m * NY + r] * f[m];
        y[r] = v;
    }
}

/* Phi, G0, G1 for the step h. */
static int step_matrices(Instance *in, double h)
{
    double *E = in->work, *F = E + NE * NE, *work = F + NE * NE;
    memset(E, 0, NE * NE * sizeof(double));
    for (int i = 0; i < N; i++) E[i * NE + N + i] = h;                      /* q' = qd */
    for (int i = 0; i < N; i++) {
        double *row = E + (N + i) * NE;
        for (int j = 0; j < N; j++) {
            row[j] = -h * in->MinvK[i * N + j];
            row[N + j] = -h * in->MinvC[i * N + j];
        }
        for (int s = 0; s < NZ; s++) row[2 * N + s] = -h * in->MinvZ[i * NZ + s];
        for (int k = 0; k < NW; k++) row[NS + k] = h * in->MinvBw[i * NW + k];
    }
    for (int s = 0; s < NZ; s++) {                                           /* z' = Az z + bz a^T q */
        double *row = E + (2 * N + s) * NE;
        for (int j = 0; j < N; j++) row[j] = h * in->bz[s] * in->ma[in->zmount[s] * N + j];
        for (int r = 0; r < NZ; r++) row[2 * N + r] = h * in->Az[s * NZ + r];
    }
    for (int k = 0; k < NW; k++) E[(NS + k) * NE + NS + NW + k] = h;         /* w' = w1 */
    if (isoride_expm(NE, E, F, work) != 0) return -1;
    for (int i = 0; i < NS; i++) {
        memcpy(in->Phi + i * NS, F + i * NE, NS * sizeof(double));
        memcpy(in->G0 + i * NW, F + i * NE + NS, NW * sizeof(double));
        memcpy(in->G1 + i * NW, F + i * NE + NS + NW, NW * sizeof(double));
    }
    in->h = h;
    return 0;
}

static void reset(Instance *in)
{
    memcpy(in->p, iso_start_values, sizeof in->p);
    memset(in->x, 0, sizeof in->x);
    memset(in->w, 0, sizeof in->w);
    memset(in->w_now, 0, sizeof in->w_now);
    memset(in->dw, 0, sizeof in->dw);
    memset(in->dw_set, 0, sizeof in->dw_set);
    in->t = 0.0;
    in->dirty = 1;
    in->h = 0.0;
    in->phase = INSTANTIATED;
}

/* --- common functions ------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type kind, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)resources; (void)visible; (void)logging;
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    if (!guid || strcmp(guid, ISO_GUID) != 0) {
        if (cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                                   "GUID %s does not match this FMU's %s", guid ? guid : "(null)", ISO_GUID);
        return NULL;
    }
    Instance *in = (Instance *)cb->allocateMemory(1, sizeof(Instance));
    if (!in) return NULL;
    in->cb = *cb;
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->kind = kind;
    reset(in);
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (in) in->cb.freeMemory(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{
    Instance *in = (Instance *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!in) return fmi2Error;
    in->t = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    in->phase = INITIALISING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (ensure_matrices(in) != 0) {
        in->phase = FAILED;
        return fail(in, in->msg);
    }
    in->phase = RUNNING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    in->phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    reset(in);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *in = (Instance *)c;
    double y[NY], dz[NZ + 1];
    int have_y = 0, have_dz = 0;
    if (!in) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        const fmi2ValueReference r = vr[k];
        if (r < NP) value[k] = in->p[r];
        else if (r < VR_OUT) value[k] = in->w[r - VR_INPUT];
        else if (r < VR_Z) {
            if (!have_y) {
                if (ensure_matrices(in) != 0) return fail(in, in->msg);
                outputs(in, in->x, in->w_now, y);
                have_y = 1;
            }
            value[k] = y[r - VR_OUT];
        } else if (r < VR_DZ) value[k] = in->x[2 * N + (r - VR_Z)];
        else if (r < NVR) {
            if (!have_dz) {
                if (ensure_matrices(in) != 0) return fail(in, in->msg);
                mount_rates(in, in->x, dz);
                have_dz = 1;
            }
            value[k] = dz[r - VR_DZ];
        } else return fail(in, "unknown value reference");
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        const fmi2ValueReference r = vr[k];
        if (r < NP) {
            const double v = value[k];
            if (!(v >= iso_param_min[r] && v <= iso_param_max[r]) || (iso_param_positive[r] && !(v > 0.0))) {
                snprintf(in->msg, sizeof in->msg, "parameter %s = %g is outside what it may be: %s%g to %g "
                         "(SI units; the parameter spec's plausible range)", iso_param_names[r], v,
                         iso_param_positive[r] && iso_param_min[r] <= 0.0 ? "above 0, " : "", iso_param_min[r],
                         iso_param_max[r]);
                return fail(in, in->msg);
            }
            if (in->p[r] != v) { in->p[r] = v; in->dirty = 1; }
        } else if (r < VR_OUT) {
            in->w[r - VR_INPUT] = in->w_now[r - VR_INPUT] = value[k];
        } else return fail(in, "only parameters and inputs can be set");
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no Integer variables") : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no Boolean variables") : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no String variables") : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no Integer variables") : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no Boolean variables") : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ (void)vr; (void)v; return n ? fail((Instance *)c, "no String variables") : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return fail((Instance *)c, "canGetAndSetFMUstate is false"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ (void)s; return fail((Instance *)c, "canGetAndSetFMUstate is false"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return fail((Instance *)c, "canGetAndSetFMUstate is false"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; return fail((Instance *)c, "canSerializeFMUstate is false"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return fail((Instance *)c, "canSerializeFMUstate is false"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; return fail((Instance *)c, "canSerializeFMUstate is false"); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[])
{ (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
  return fail((Instance *)c, "providesDirectionalDerivative is false"); }

/* --- model exchange --------------------------------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    if (!c) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEvent,
                                       fmi2Boolean *terminate)
{
    (void)noSetPrior;
    if (!c) return fmi2Error;
    *enterEvent = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    in->t = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (nx != NS) return fail(in, "wrong number of continuous states");
    memcpy(in->x, x, sizeof in->x);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (nx != NS) return fail(in, "wrong number of continuous states");
    memcpy(x, in->x, sizeof in->x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (nx != NS) return fail(in, "wrong number of continuous states");
    if (ensure_matrices(in) != 0) return fail(in, in->msg);
    memcpy(dx, in->x + N, N * sizeof(double));
    acceleration(in, in->x, in->w_now, dx + N);
    mount_rates(in, in->x, dx + 2 * N);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{ (void)z; return (c && nz == 0) ? fmi2OK : fmi2Error; }

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    if (!c || nx != NS) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}

/* --- co-simulation ---------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] < VR_INPUT || vr[k] >= VR_OUT) return fail(in, "input derivatives are for inputs only");
        if (order[k] != 1) return fail(in, "maxInputDerivativeOrder is 1");
        in->dw[vr[k] - VR_INPUT] = value[k];
        in->dw_set[vr[k] - VR_INPUT] = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{ (void)vr; (void)order; (void)value; return nvr ? fail((Instance *)c, "maxOutputDerivativeOrder is 0") : fmi2OK; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *in = (Instance *)c;
    double w0[NW], w1[NW], xn[NS];
    (void)noSetPrior;
    if (!in) return fmi2Error;
    if (in->phase != RUNNING) return fail(in, "fmi2DoStep outside step mode");
    if (!(h > 0.0) || !isfinite(h)) return fail(in, "the communication step must be positive");
    if (ensure_matrices(in) != 0) return fail(in, in->msg);
    if (in->h != h && step_matrices(in, h) != 0)
        return fail(in, "the step's matrix exponential is not finite");
    memcpy(w0, in->w, sizeof w0);
    for (int k = 0; k < NW; k++)                              /* held, or as the master says */
        w1[k] = in->dw_set[k] ? in->dw[k] : 0.0;
    for (int k = 0; k < 2; k++) {                             /* a height moves with its rate, */
        if (in->dw_set[k]) w0[2 + k] = in->dw[k];             /* which its derivative gives where set */
        else w1[k] = in->w[2 + k];
    }
    for (int i = 0; i < NS; i++) {
        double v = 0.0;
        for (int j = 0; j < NS; j++) v += in->Phi[i * NS + j] * in->x[j];
        for (int k = 0; k < NW; k++) v += in->G0[i * NW + k] * w0[k] + in->G1[i * NW + k] * w1[k];
        xn[i] = v;
    }
    memcpy(in->x, xn, sizeof xn);
    for (int k = 0; k < NW; k++) {
        in->w_now[k] = w0[k] + w1[k] * h;
        in->dw_set[k] = 0;
    }
    in->t = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fail((Instance *)c, "fmi2DoStep never runs asynchronously"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{ (void)s; (void)v; return fail((Instance *)c, "no asynchronous status"); }

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *v = in->t; return fmi2OK; }
    return fail(in, "no such status");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{ (void)s; (void)v; return fail((Instance *)c, "no such status"); }

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (s == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fail(in, "no such status");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{ (void)s; (void)v; return fail((Instance *)c, "no such status"); }
