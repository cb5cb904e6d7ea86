/*
 * A tiny standalone FMI 2.0 co-simulation FMU ("TinyOscillator"): the hosts' harnesses of
 * tests/test_standalone_hosts.py proven on an FMU that needs nothing of adcosim. A damped
 * oscillator driven by its input, integrated with fixed Euler substeps, whose output goes
 * through sin, exp and tanh (the libm functions whose MinGW and glibc results differ in the
 * last bit for some inputs):
 *
 *   x' = v,  v' = -k x - 0.3 v + u,   y = sin(x) exp(-0.1 t) + tanh(v)
 *
 * Value references: 0 u (input), 1 x, 2 v, 3 y (outputs), 4 k (parameter, start 2).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    double u, x, v, y, k, t;
    fmi2CallbackFunctions cb;
    char *name;
} Tiny;

#define SUBSTEPS 10

static void outputs(Tiny *m) { m->y = sin(m->x) * exp(-0.1 * m->t) + tanh(m->v); }

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }
FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)c, (void)on, (void)n, (void)cats;
    return fmi2OK;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                          const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)resources, (void)visible, (void)logging;
    if (cb == NULL || cb->allocateMemory == NULL || type != fmi2CoSimulation ||
        guid == NULL || strcmp(guid, "{6c0e3d2a-16b0-4e6f-9a1b-7d1e2f3a4b5c}") != 0) {
        if (cb != NULL && cb->logger != NULL)
            cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "wrong GUID or FMU type");
        return NULL;
    }
    Tiny *m = cb->allocateMemory(1, sizeof(Tiny));
    if (m == NULL) return NULL;
    m->cb = *cb;
    m->name = cb->allocateMemory(strlen(name) + 1, 1);
    strcpy(m->name, name);
    m->k = 2.0, m->x = 1.0;
    outputs(m);
    return m;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    Tiny *m = c;
    if (m == NULL) return;
    m->cb.freeMemory(m->name);
    m->cb.freeMemory(m);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real start,
                                           fmi2Boolean stop_on, fmi2Real stop)
{
    (void)tol_on, (void)tol, (void)stop_on, (void)stop;
    ((Tiny *)c)->t = start;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) { outputs(c); return fmi2OK; }
FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    Tiny *m = c;
    m->u = 0.0, m->x = 1.0, m->v = 0.0, m->k = 2.0, m->t = 0.0;
    outputs(m);
    return fmi2OK;
}

static double *slot(Tiny *m, fmi2ValueReference vr)
{
    switch (vr) {
    case 0: return &m->u;
    case 1: return &m->x;
    case 2: return &m->v;
    case 3: return &m->y;
    case 4: return &m->k;
    default: return NULL;
    }
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    for (size_t i = 0; i < n; i++) {
        double *p = slot(c, vr[i]);
        if (p == NULL) return fmi2Error;
        value[i] = *p;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0 && vr[i] != 4) return fmi2Error;
        *slot(c, vr[i]) = value[i];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    Tiny *m = c;
    (void)no_prior;
    double dt = h / SUBSTEPS;
    for (int i = 0; i < SUBSTEPS; i++) {
        double a = -m->k * m->x - 0.3 * m->v + m->u;
        m->x = m->x + dt * m->v;
        m->v = m->v + dt * a;
    }
    m->t = t + h;
    outputs(m);
    return fmi2OK;
}

/* -- the rest of the FMI 2.0 interface: not supported by this model --------------------------- */
#define UNSUPPORTED(...) { (void)c; return fmi2Error; }
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK; }
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED(s)
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) UNSUPPORTED(s)
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED(s)
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) UNSUPPORTED(s, n)
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) UNSUPPORTED(s, b, n)
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) UNSUPPORTED(b, n, s)
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) UNSUPPORTED(u, nu, z, nz, du, dz)
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer order[], const fmi2Real v[]) UNSUPPORTED(vr, n, order, v)
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer order[], fmi2Real v[]) UNSUPPORTED(vr, n, order, v)
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED()
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) UNSUPPORTED(k, v)
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) UNSUPPORTED(k, v)
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) UNSUPPORTED(k, v)
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) UNSUPPORTED(k, v)
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) UNSUPPORTED(k, v)
