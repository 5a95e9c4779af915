/*
 * FMI 2.0 model exchange and co-simulation for an isoride topology.
 *
 *   M qdd + C qd + K q = Khat u + Chat r + B F,
 *   y = Cq q + Cv qd + Ca qdd + Du (u, F) + Dud (r, 0)
 *
 * with M, C, K, Khat, Chat, B and the output matrices from the generated kernel
 * (<topology>_matrices, _loads, _outputs), u the road heights under the front and rear tyre
 * (m), r their vertical velocities (m/s) and F the engine's force and moment at the
 * powertrain CoM. The inputs are w = (u_f, u_r, r_f, r_r, F...). States x = (q, qd); the model
 * starts at rest.
 *
 * Co-simulation integrates one communication step [t, t + h] exactly for inputs linear over
 * the step (first-order hold, as isoride's time_response):
 *   w(t + s) = w0 + w1 s,  w = (u, r),  x(t + h) = Phi x + G0 w0 + G1 w1,
 *   [Phi G0 G1] = the top rows of expm(h [[A, B, 0], [0, 0, I], [0, 0, 0]]).
 * The heights' slope w1 is the rate input r (or its input derivative, if the master set one);
 * every other input's slope is its input derivative, or 0 (held). expm is recomputed when h
 * or a parameter changes.
 *
 * Compile-time configuration (isoride_fmu_config.h, written by isoride.export.fmu):
 * ISO_KERNEL_HEADER, ISO_MATRICES, ISO_LOADS, ISO_OUTPUTS, ISO_NDOF, ISO_NPARAM, ISO_NU (the
 * kernel's inputs, the two road heights first), ISO_NKOUT (its output rows), ISO_NPOINTS and
 * iso_points (sprung-body points, m), ISO_GUID and iso_start_values.
 * Value references: parameters 0..P-1, then the inputs w, then the outputs y.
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
#define NS (2 * N)            /* states */
#define NU ISO_NU             /* kernel inputs: road heights, then the engine loads */
#define NW (NU + 2)           /* FMU inputs: the road heights, their rates, the engine loads */
#define NY (ISO_NKOUT + 2 * ISO_NPOINTS)
#define NE (NS + 2 * NW)      /* augmented first-order-hold system */
#define VR_INPUT NP
#define VR_OUT (NP + NW)
#define NVR (VR_OUT + NY)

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
    double MinvK[N * N], MinvC[N * N], MinvBw[N * NW];   /* qdd = MinvBw w - MinvK q - MinvC qd */
    double Cq[NY * N], Cv[NY * N], Ca[NY * N], Dw[NY * NW];
    double Phi[NS * NS], G0[NS * NW], G1[NS * NW];
    double work[NE * NE * 2 + 8 * NE * NE + 2 * NE];
} Instance;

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

/* M^-1 [K C Bw] and the output matrices from the kernel; -1 if M is singular or a matrix is
 * not finite. */
static int assemble(Instance *in)
{
    double M[N * N], C[N * N], K[N * N], Khat[N * 2], Chat[N * 2], B[N * (NU - 2) + 1];
    double R[N * (2 * N + NW)], Bw[N * NW];
    double Du[NY * NU], Dud[NY * NU], Dr[NY * 2], Ddr[NY * 2], Dl[NY * (NU - 2) + 1];
    size_t piv[N];
    ISO_MATRICES(in->p, M, C, K, Khat, Chat);
    ISO_LOADS(in->p, B);
    ISO_OUTPUTS(in->p, ISO_NPOINTS, iso_points, in->Cq, in->Cv, in->Ca, Du, Dud);
    input_columns(N, Khat, Chat, B, NU - 2, Bw);
    for (int i = 0; i < NY; i++) {               /* split Du, Dud into road and load columns */
        Dr[2 * i] = Du[i * NU]; Dr[2 * i + 1] = Du[i * NU + 1];
        Ddr[2 * i] = Dud[i * NU]; Ddr[2 * i + 1] = Dud[i * NU + 1];
        for (int k = 0; k < NU - 2; k++) Dl[i * (NU - 2) + k] = Du[i * NU + 2 + k];
    }
    input_columns(NY, Dr, Ddr, Dl, NU - 2, in->Dw);
    for (int i = 0; i < N; i++) {
        double *row = R + i * (2 * N + NW);
        memcpy(row, K + i * N, N * sizeof(double));
        memcpy(row + N, C + i * N, N * sizeof(double));
        memcpy(row + 2 * N, Bw + i * NW, NW * sizeof(double));
    }
    if (isoride_lu_solve(N, 2 * N + NW, M, R, piv) != 0) return -1;
    for (int i = 0; i < N * (2 * N + NW); i++)
        if (!isfinite(R[i])) return -1;
    for (int i = 0; i < N; i++) {
        const double *row = R + i * (2 * N + NW);
        memcpy(in->MinvK + i * N, row, N * sizeof(double));
        memcpy(in->MinvC + i * N, row + N, N * sizeof(double));
        memcpy(in->MinvBw + i * NW, row + 2 * N, NW * sizeof(double));
    }
    in->dirty = 0;
    in->h = 0.0;
    return 0;
}

static int ensure_matrices(Instance *in)
{
    return in->dirty ? assemble(in) : 0;
}

/* qdd at state x and inputs w. */
static void acceleration(const Instance *in, const double *x, const double *w, double *qdd)
{
    for (int i = 0; i < N; i++) {
        double a = 0.0;
        for (int k = 0; k < NW; k++) a += in->MinvBw[i * NW + k] * w[k];
        for (int j = 0; j < N; j++) a -= in->MinvK[i * N + j] * x[j] + in->MinvC[i * N + j] * x[N + j];
        qdd[i] = a;
    }
}

/* Every output at state x and inputs w. */
static void outputs(const Instance *in, const double *x, const double *w, double *y)
{
    double qdd[N];
    acceleration(in, x, w, qdd);
    for (int r = 0; r < NY; r++) {
        double v = 0.0;
        for (int j = 0; j < N; j++)
            v += in->Cq[r * N + j] * x[j] + in->Cv[r * N + j] * x[N + j] + in->Ca[r * N + j] * qdd[j];
        for (int k = 0; k < NW; k++) v += in->Dw[r * NW + k] * w[k];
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
        for (int k = 0; k < NW; k++) row[NS + k] = h * in->MinvBw[i * NW + k];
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
        return fail(in, "the mass matrix is singular or a matrix is not finite at these parameters");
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
    double y[NY];
    int have_y = 0;
    if (!in) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        const fmi2ValueReference r = vr[k];
        if (r < NP) value[k] = in->p[r];
        else if (r < VR_OUT) value[k] = in->w[r - VR_INPUT];
        else if (r < NVR) {
            if (!have_y) {
                if (ensure_matrices(in) != 0)
                    return fail(in, "the mass matrix is singular or a matrix is not finite at these parameters");
                outputs(in, in->x, in->w_now, y);
                have_y = 1;
            }
            value[k] = y[r - VR_OUT];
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
            if (in->p[r] != value[k]) { in->p[r] = value[k]; in->dirty = 1; }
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
    if (ensure_matrices(in) != 0)
        return fail(in, "the mass matrix is singular or a matrix is not finite at these parameters");
    memcpy(dx, in->x + N, N * sizeof(double));
    acceleration(in, in->x, in->w_now, dx + N);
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
    double w1[NW], xn[NS];
    (void)noSetPrior;
    if (!in) return fmi2Error;
    if (in->phase != RUNNING) return fail(in, "fmi2DoStep outside step mode");
    if (!(h > 0.0) || !isfinite(h)) return fail(in, "the communication step must be positive");
    if (ensure_matrices(in) != 0)
        return fail(in, "the mass matrix is singular or a matrix is not finite at these parameters");
    if (in->h != h && step_matrices(in, h) != 0)
        return fail(in, "the step's matrix exponential is not finite");
    for (int k = 0; k < NW; k++)                              /* held, or as the master says */
        w1[k] = in->dw_set[k] ? in->dw[k] : 0.0;
    for (int k = 0; k < 2; k++)                               /* a height moves with its rate */
        if (!in->dw_set[k]) w1[k] = in->w[2 + k];
    for (int i = 0; i < NS; i++) {
        double v = 0.0;
        for (int j = 0; j < NS; j++) v += in->Phi[i * NS + j] * in->x[j];
        for (int k = 0; k < NW; k++) v += in->G0[i * NW + k] * in->w[k] + in->G1[i * NW + k] * w1[k];
        xn[i] = v;
    }
    memcpy(in->x, xn, sizeof xn);
    for (int k = 0; k < NW; k++) {
        in->w_now[k] = in->w[k] + w1[k] * h;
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
