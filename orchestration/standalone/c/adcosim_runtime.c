/* adcosim's FMI 2.0 co-simulation layer, written once for every standalone FMU (the shape of
 * Modelica Reference-FMUs' fmi2Functions.c/cosimulation.c): life cycle, get/set with the
 * Python shell's rules (fmu_shell/slave.py: parameters writable until initialization,
 * outputs computed when read, time from an integer step counter), FMU state get/set/
 * serialize with everything in it, and the host's logger. The model part (model.c) is
 * generated from the Python model; a plant's sub-step loop and delay history are here, the
 * C twins of fmu_src/stepping.py and fmu_src/delay.py DelayHistory (tested bit for bit
 * against them). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "adcosim_model.h"

#define ADC_MAX_SLOTS 10000000L

static void adc_log(Instance *m, fmi2Status status, const char *category, const char *text) {
    /* the message is the format (as Reference-FMUs do: hosts such as fmpy print it as it is),
       with '%' doubled so that a host that formats it prints the text */
    char escaped[4096];
    size_t i = 0;
    if (m->cb.logger == NULL) return;
    for (; *text && i + 2 < sizeof escaped; text++) {
        if (*text == '%') escaped[i++] = '%';
        escaped[i++] = *text;
    }
    escaped[i] = 0;
    m->cb.logger(m->cb.componentEnvironment, m->name, status, category, escaped);
}

int adc_fail(Instance *m, int status, const char *format, ...) {
    char text[2048];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    adc_log(m, status == ADC_DISCARD ? fmi2Discard : fmi2Error,
            status == ADC_DISCARD ? "logStatusDiscard" : "logStatusError", text);
    return status;
}

double adc_pymod(double a, double b) {  /* Python's float %: the sign of the divisor */
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

double adc_ulp(double x) {  /* Python's math.ulp (CPython's algorithm) */
    if (isnan(x)) return x;
    x = fabs(x);
    if (isinf(x)) return x;
    double next = nextafter(x, INFINITY);
    if (isinf(next)) return x - nextafter(x, -INFINITY);
    return next - x;
}

void adc_locate(Instance *m, double t, double *p, double *q, double *f) {
    /* DelayHistory.locate: the stored points around t and the fraction between them */
    AdcPlant *a = &m->p;
    double x = (t - a->t0) / a->h;
    int j;
    if (x <= 0.0) {
        for (j = 0; j < ADC_NSTATE; j++) p[j] = q[j] = a->initial[j];
        *f = 0.0;
        return;
    }
    long k = (long)x;
    if (k >= a->newest) {
        const double *last = a->hist + (a->newest % a->size) * ADC_NSTATE;
        for (j = 0; j < ADC_NSTATE; j++) p[j] = q[j] = last[j];
        *f = 0.0;
        return;
    }
    const double *pk = a->hist + (k % a->size) * ADC_NSTATE;
    const double *qk = a->hist + ((k + 1) % a->size) * ADC_NSTATE;
    for (j = 0; j < ADC_NSTATE; j++) { p[j] = pk[j]; q[j] = qk[j]; }
    *f = x - (double)k;
}

static char *adc_strdup(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = malloc(n);
    if (copy) memcpy(copy, text, n);
    return copy;
}

static double adc_time(const Instance *m) {
    return m->has_h ? m->t_base + (double)m->n * m->h : m->t_base;
}

static void adc_free_lines(Instance *m) {
    int i;
    for (i = 0; i < ADC_NLINES; i++) free(m->d.buf[i]);
    memset(&m->d, 0, sizeof m->d);
}

static void adc_free_values(Instance *m) {
    int vr;
    if (m->s) for (vr = 0; vr < ADC_NVR; vr++) free(m->s[vr]);
    if (m->built_s) for (vr = 0; vr < ADC_NVR; vr++) free(m->built_s[vr]);
    free(m->r); free(m->iv); free(m->s); free(m->built_r); free(m->built_iv); free(m->built_s);
    free(m->p.hist);
    m->r = NULL; m->iv = NULL; m->s = NULL; m->built_r = NULL; m->built_iv = NULL; m->built_s = NULL;
    m->p.hist = NULL;
    adc_free_lines(m);
}

static int adc_start_values(Instance *m) {
    int vr;
    m->r = calloc(ADC_NVR, sizeof(double));
    m->iv = calloc(ADC_NVR, sizeof(int));
    m->s = calloc(ADC_NVR, sizeof(char *));
    m->built_r = calloc(ADC_NVR, sizeof(double));
    m->built_iv = calloc(ADC_NVR, sizeof(int));
    m->built_s = calloc(ADC_NVR, sizeof(char *));
    if (!m->r || !m->iv || !m->s || !m->built_r || !m->built_iv || !m->built_s) return 0;
    for (vr = 0; vr < ADC_NVR; vr++) {
        m->r[vr] = ADC_REAL_START[vr];
        m->iv[vr] = ADC_INT_START[vr];
        if (ADC_TYPE[vr] == 'S' && !(m->s[vr] = adc_strdup(ADC_STRING_START[vr]))) return 0;
    }
    m->initialized = m->built = 0;
    m->dirty = 1;
    m->has_h = 0;
    m->t_base = 0.0;
    m->n = 0;
    memset(&m->p, 0, sizeof m->p);
    memset(&m->d, 0, sizeof m->d);
    return 1;
}

static int adc_params_unchanged(const Instance *m) {
    int vr;
    if (!m->built) return 0;
    for (vr = 0; vr < ADC_NVR; vr++) {
        if (ADC_CAUSALITY[vr] != 0) continue;
        if (ADC_TYPE[vr] == 'R' && !(m->r[vr] == m->built_r[vr])) return 0;
        if (ADC_TYPE[vr] == 'I' && m->iv[vr] != m->built_iv[vr]) return 0;
        if (ADC_TYPE[vr] == 'S' && strcmp(m->s[vr], m->built_s[vr]) != 0) return 0;
    }
    return 1;
}

/* _ensure_built: build the core if the parameters changed since the last build */
static int adc_ensure_built(Instance *m) {
    int v, j, vr;
    if (adc_params_unchanged(m)) return ADC_OK;
    for (v = 0; v < ADC_NVARIANTS; v++) {
        for (j = 0; j < ADC_NSTRINGS; j++)
            if (strcmp(m->s[ADC_STRING_VRS[j]], ADC_VARIANT_STRINGS[v * ADC_NSTRINGS + j]) != 0) break;
        if (j == ADC_NSTRINGS) break;
    }
    if (v == ADC_NVARIANTS) {
        for (j = 0; j < ADC_NSTRINGS; j++) {
            int k, known = 0;
            vr = ADC_STRING_VRS[j];
            for (k = 0; k < ADC_NVARIANTS; k++)
                if (strcmp(m->s[vr], ADC_VARIANT_STRINGS[k * ADC_NSTRINGS + j]) == 0) known = 1;
            if (!known)
                return adc_fail(m, ADC_ERROR, "%s '%s': parameter '%s' = '%s' is fixed by this standalone build "
                                "(built for '%s'): build the FMU again with the new value",
                                ADC_MODEL_IDENTIFIER, m->name, ADC_NAME[vr], m->s[vr], ADC_VARIANT_STRINGS[j]);
        }
        return adc_fail(m, ADC_ERROR, "%s '%s': this combination of String parameters was not built",
                        ADC_MODEL_IDENTIFIER, m->name);
    }
    m->built = 0;
    free(m->p.hist);
    memset(&m->p, 0, sizeof m->p);
    adc_free_lines(m);
    m->p.t0 = adc_time(m);
    {
        int status = ADC_BUILD[v](m);
        if (status != ADC_OK) return status;
    }
    for (vr = 0; vr < ADC_NVR; vr++) {
        if (ADC_CAUSALITY[vr] != 0) continue;
        m->built_r[vr] = m->r[vr];
        m->built_iv[vr] = m->iv[vr];
        if (ADC_TYPE[vr] == 'S') {
            free(m->built_s[vr]);
            if (!(m->built_s[vr] = adc_strdup(m->s[vr]))) return adc_fail(m, ADC_ERROR, "out of memory");
        }
    }
    m->built = 1;
    m->dirty = 1;
    return ADC_OK;
}

#if ADC_DELAY
static long adc_pyrem(long a, long b) { long r = a % b; return (r != 0 && ((r < 0) != (b < 0))) ? r + b : r; }

/* the i-th input and output value references (the channels' u_i and y_i, in order) */
static int adc_channel_vr(int causality, int i) {
    int vr, k = 0;
    for (vr = 0; vr < ADC_NVR; vr++)
        if (ADC_CAUSALITY[vr] == causality && ADC_TYPE[vr] == 'R' && k++ == i) return vr;
    return -1;
}

static int adc_delay_bounds(Instance *m, double t, double tau, double max_delay) {
    /* DelayLine.check_bounds (1e-12 relative slack) */
    if (!(0.0 <= tau && tau <= max_delay * (1.0 + 1e-12)))
        return adc_fail(m, ADC_ERROR, "tau(t) = %.17g s at t = %.9g s is outside [0, max_delay = %.17g s]",
                        tau, t, max_delay);
    return ADC_OK;
}

/* DelayLine.__call__: deliver value at the communication point t; the delayed value there */
static int adc_line(Instance *m, int i, double t, double value, double *out) {
    AdcDelay *d = &m->d;
    long k = (long)((t - d->start) / d->step + 0.5), cap = d->capacity[i], j;
    double tau, s, frac, x0;
    int status;
    if (d->last[i] < 0) {
        d->first[i] = k;
        if (!d->has_phi[i]) { d->phi[i] = value; d->has_phi[i] = 1; }
    } else if (k != d->last[i] + 1 && k != d->last[i]) {
        return adc_fail(m, ADC_ERROR, "called at grid index %ld after %ld; communication points must be consecutive",
                        k, d->last[i]);
    }
    d->buf[i][adc_pyrem(k, cap)] = value;
    d->last[i] = k;
    tau = d->tau[i];
    if (!(0.0 <= tau && tau <= d->max_delay[i]) && (status = adc_delay_bounds(m, t, tau, d->max_delay[i])) != ADC_OK)
        return status;
    s = (double)k - tau / d->step;
    j = (long)floor(s);
    if (j < d->first[i]) { *out = d->phi[i]; return ADC_OK; }
    x0 = d->buf[i][adc_pyrem(j, cap)];
    frac = s - (double)j;
    if (frac == 0.0) { *out = x0; return ADC_OK; }
    *out = x0 + frac * (d->buf[i][adc_pyrem(j + 1, cap)] - x0);
    return ADC_OK;
}

/* TransportDelayBank.outputs */
static int adc_delay_outputs(Instance *m, double t) {
    int i, status = ADC_OUTPUTS[m->variant](m, t);  /* the generated part: tau_i(t) into m->d.tau */
    if (status != ADC_OK) return status;
    for (i = 0; i < ADC_NLINES; i++) {
        double u = m->r[adc_channel_vr(1, i)], *y = &m->r[adc_channel_vr(2, i)];
        if (!m->d.grid) {
            if ((status = adc_delay_bounds(m, t, m->d.tau[i], m->d.max_delay[i])) != ADC_OK) return status;
            *y = (m->d.tau[i] == 0.0 || !m->d.has_initial[i]) ? u : m->d.initial[i];
        } else if ((status = adc_line(m, i, t, u, y)) != ADC_OK) {
            return status;
        }
    }
    return ADC_OK;
}

/* TransportDelayBank.step: the grid fixed at the first step (ring_slots: ceil(max/h - 1e-9) + 2) */
static int adc_delay_step(Instance *m, double t, double h) {
    AdcDelay *d = &m->d;
    int i, status;
    double ignored;
    if (!d->grid) {
        if (!(h > 0.0)) return adc_fail(m, ADC_ERROR, "parameter 'step' = %.17g is out of range: allowed step > 0", h);
        for (i = 0; i < ADC_NLINES; i++) {
            double ratio = d->max_delay[i] / h;
            if (!(ratio <= 10000000.0))
                return adc_fail(m, ADC_ERROR, "parameter 'max_delay' = %.17g is out of range: allowed max_delay / step "
                                "<= 10000000 (here step = %.17g s)", d->max_delay[i], h);
            d->capacity[i] = (long)ceil(ratio - 1e-9) + 2;
            d->buf[i] = calloc((size_t)d->capacity[i], sizeof(double));
            if (d->buf[i] == NULL) return adc_fail(m, ADC_ERROR, "out of memory");
            d->first[i] = d->last[i] = -1;
            d->has_phi[i] = d->has_initial[i];
            d->phi[i] = d->initial[i];
        }
        d->grid = 1;
        d->start = t;
        d->step = h;
    } else if (d->ended || (fabs(h - d->step) > 1e-9 * d->step && !(h < d->step))) {
        return adc_fail(m, ADC_ERROR, "communication step %.17g s differs from the first step %.17g s; "
                        "the transport delay's grid is fixed at the first step%s", h, d->step,
                        d->ended ? " and a shorter final step has run" : "");
    } else if (fabs(h - d->step) > 1e-9 * d->step) {
        d->ended = 1;  /* the final step a stop time demands (a master summing t += H) */
    }
    if ((status = ADC_OUTPUTS[m->variant](m, t)) != ADC_OK) return status;
    for (i = 0; i < ADC_NLINES; i++)
        if ((status = adc_line(m, i, t, m->r[adc_channel_vr(1, i)], &ignored)) != ADC_OK) return status;
    return ADC_OK;
}
#endif

static int adc_refresh_outputs(Instance *m) {
    int status;
    if (!m->initialized && (status = adc_ensure_built(m)) != ADC_OK) return status;
#if ADC_DELAY
    status = adc_delay_outputs(m, adc_time(m));
#else
    status = ADC_OUTPUTS[m->variant](m, adc_time(m));
#endif
    if (status == ADC_OK) m->dirty = 0;
    return status;
}

#if ADC_PLANT
/* DelayHistory(state, t0, h, window): ceil(window / h) + 3 slots, all the current state */
static int adc_plant_history(Instance *m) {
    AdcPlant *a = &m->p;
    double slots = ceil(a->window / a->h) + 3.0;
    long k;
    int j;
    if (!(slots >= 1.0 && slots <= (double)(ADC_MAX_SLOTS + 3)))
        return adc_fail(m, ADC_ERROR, "ring buffer size must be in [1, %ld], got %.17g", ADC_MAX_SLOTS + 3, slots);
    a->size = (long)slots;
    a->hist = malloc((size_t)a->size * ADC_NSTATE * sizeof(double));
    if (a->hist == NULL) return adc_fail(m, ADC_ERROR, "out of memory for a history of %ld points", a->size);
    for (j = 0; j < ADC_NSTATE; j++) a->initial[j] = m->st[j];
    for (k = 0; k < a->size; k++)
        for (j = 0; j < ADC_NSTATE; j++) a->hist[k * ADC_NSTATE + j] = m->st[j];
    a->newest = 0;
    return ADC_OK;
}

/* CPython's float floor division (float_floor_div / _float_div_mod) */
static double adc_pyfloordiv(double vx, double wx) {
    double mod = fmod(vx, wx), div = (vx - mod) / wx, floordiv;
    if (mod != 0.0) {
        if ((wx < 0) != (mod < 0)) div -= 1.0;
    }
    if (div != 0.0) {
        floordiv = floor(div);
        if (div - floordiv > 0.5) floordiv += 1.0;
    } else {
        floordiv = copysign(0.0, vx / wx);
    }
    return floordiv;
}

#define ADC_STEP_TOLERANCE 1e-9  /* fmu_src.stepping.STEP_TOLERANCE = fmu_src.grid.GRID_TOLERANCE */

/* SteppedPlant._substeps_for and the loop of do_step: RK4 sub-steps on the grid t0 + k*h, and
   a final piece off the grid when the step is not a multiple of h (kept out of the history) */
static int adc_step(Instance *m, double t, double step) {
    AdcPlant *a = &m->p;
    double saved[ADC_NSTATE], tail = 0.0;
    long n, i;
    int j, status;
    if (!(step > 0)) return adc_fail(m, ADC_ERROR, "communication step must be > 0, got %.17g", step);
    if (!a->grid) {
        double q = ceil(step / a->max_step * (1.0 - 1e-12));  /* fmu_src.integrate.substeps */
        n = q < 1.0 ? 1 : (long)q;
        a->h = step / (double)n;
        a->grid = 1;
        if (a->internal && (status = adc_plant_history(m)) != ADC_OK) return status;
    } else {
        double ratio;
        if (a->tail != 0.0)
            return adc_fail(m, ADC_ERROR, "communication step %.17g s after a step that ended off the internal grid "
                            "(h = %.17g s, fixed at the first step): a step that is not a multiple of h must be the "
                            "last one", step, a->h);
        ratio = nearbyint(step / a->h);  /* Python's round: half to even */
        n = (long)ratio;
        if (!(n >= 1 && fabs((double)n * a->h - step) <= ADC_STEP_TOLERANCE * step)) {
            n = (long)adc_pyfloordiv(step, a->h);
            tail = step - (double)n * a->h;
        }
    }
    for (j = 0; j < ADC_NSTATE; j++) saved[j] = m->st[j];
    for (i = 0; i < n + (tail != 0.0 ? 1 : 0); i++) {
        a->hs = i < n ? a->h : tail;
        status = ADC_STEP[m->variant](m, t, a->steps + (double)i);
        if (status != ADC_OK) {  /* the state stays that of the step's start, as in Python */
            for (j = 0; j < ADC_NSTATE; j++) m->st[j] = saved[j];
            return status;
        }
        if (a->hist != NULL && i < n) {
            a->newest += 1;
            for (j = 0; j < ADC_NSTATE; j++) a->hist[(a->newest % a->size) * ADC_NSTATE + j] = m->st[j];
        }
    }
    a->steps += (double)n;
    a->tail = tail;
    return ADC_OK;
}
#elif ADC_DELAY
static int adc_step(Instance *m, double t, double h) {
    return adc_delay_step(m, t, h);
}
#else
static int adc_step(Instance *m, double t, double h) {
    return ADC_STEP[m->variant](m, t, h);
}
#endif

/* ---------------------------------------------------------------------------------------- */
/* FMI 2.0 */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *m;
    (void)fmuResourceLocation; (void)visible;
    m = calloc(1, sizeof(Instance));
    if (m == NULL) return NULL;
    if (functions != NULL) m->cb = *functions;
    m->name = adc_strdup(instanceName ? instanceName : "");
    m->logging_on = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        adc_fail(m, ADC_ERROR, "%s is a co-simulation FMU only", ADC_MODEL_IDENTIFIER);
        free(m->name); free(m);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, ADC_GUID) != 0) {
        adc_fail(m, ADC_ERROR, "%s: GUID %s does not match this binary's %s", ADC_MODEL_IDENTIFIER,
                 fmuGUID ? fmuGUID : "(null)", ADC_GUID);
        free(m->name); free(m);
        return NULL;
    }
    if (!m->name || !adc_start_values(m)) {
        adc_free_values(m); free(m->name); free(m);
        return NULL;
    }
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *m = c;
    if (m == NULL) return;
    adc_free_values(m);
    free(m->name);
    free(m);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)n; (void)categories;
    ((Instance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *m = c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    m->t_base = startTime;
    m->has_h = 0;
    m->n = 0;
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = c;
    if (adc_ensure_built(m) != ADC_OK) return fmi2Error;
    m->initialized = 1;
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = c;
    adc_free_values(m);
    return adc_start_values(m) ? fmi2OK : fmi2Error;
}

static int adc_check(Instance *m, const fmi2ValueReference vr[], size_t nvr, char type, int set) {
    size_t i;
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference v = vr[i];
        int ok = v < (fmi2ValueReference)ADC_NVR && ADC_TYPE[v] == type;
        if (ok && set) ok = ADC_CAUSALITY[v] == 1 || (ADC_CAUSALITY[v] == 0 && !m->initialized);
        if (!ok) {
            adc_fail(m, ADC_ERROR, "cannot %s value reference %u (%s) as %s %s", set ? "set" : "get", (unsigned)v,
                     v < (fmi2ValueReference)ADC_NVR ? ADC_NAME[v] : "unknown",
                     type == 'R' ? "Real" : (type == 'I' ? "Integer" : "String"),
                     m->initialized ? "after initialization" : "now");
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'R', 0)) return fmi2Error;
    if (m->dirty) {
        for (i = 0; i < nvr; i++)
            if (ADC_CAUSALITY[vr[i]] == 2) {
                if (adc_refresh_outputs(m) != ADC_OK) return fmi2Error;
                break;
            }
    }
    for (i = 0; i < nvr; i++) value[i] = m->r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'R', 1)) return fmi2Error;
    for (i = 0; i < nvr; i++) m->r[vr[i]] = value[i];
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'I', 0)) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = m->iv[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'I', 1)) return fmi2Error;
    for (i = 0; i < nvr; i++) m->iv[vr[i]] = value[i];
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    return nvr == 0 ? fmi2OK : (adc_check(c, vr, nvr, 'B', 0), fmi2Error);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    return nvr == 0 ? fmi2OK : (adc_check(c, vr, nvr, 'B', 1), fmi2Error);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'S', 0)) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = m->s[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *m = c;
    size_t i;
    if (!adc_check(m, vr, nvr, 'S', 1)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        char *copy = adc_strdup(value[i] ? value[i] : "");
        if (copy == NULL) return fmi2Error;
        free(m->s[vr[i]]);
        m->s[vr[i]] = copy;
    }
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *m = c;
    double t;
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!m->initialized) {
        adc_fail(m, ADC_ERROR, "do_step at t=%.17g before a successful exit_initialization_mode",
                 currentCommunicationPoint);
        return fmi2Error;
    }
    t = adc_time(m);
    if (!m->has_h || communicationStepSize != m->h || fabs(currentCommunicationPoint - t) > 0.5 * communicationStepSize) {
        m->t_base = currentCommunicationPoint;
        m->h = communicationStepSize;
        m->has_h = 1;
        m->n = 0;
        t = currentCommunicationPoint;
    }
    status = adc_step(m, t, communicationStepSize);
    m->dirty = 1;
    if (status == ADC_DISCARD) return fmi2Discard;
    if (status != ADC_OK) return fmi2Error;
    m->n += 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK; return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *m = c;
    if (s == fmi2LastSuccessfulTime) { *value = adc_time(m); return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    adc_fail(c, ADC_ERROR, "input derivatives are not supported (canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    adc_fail(c, ADC_ERROR, "output derivatives are not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    adc_fail(c, ADC_ERROR, "directional derivatives are not supported");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------- */
/* FMU state: one serialized form, used by get/set and by serialize/deserialize */

#define ADC_STATE_MAGIC "adcosim-c-state/1"

typedef struct { unsigned char *data; size_t size, cap; } AdcBuffer;

static int adc_put(AdcBuffer *b, const void *data, size_t size) {
    if (b->size + size > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        unsigned char *grown;
        while (cap < b->size + size) cap *= 2;
        grown = realloc(b->data, cap);
        if (grown == NULL) return 0;
        b->data = grown;
        b->cap = cap;
    }
    memcpy(b->data + b->size, data, size);
    b->size += size;
    return 1;
}

static int adc_put_string(AdcBuffer *b, const char *text) {
    size_t n = strlen(text);
    return adc_put(b, &n, sizeof n) && adc_put(b, text, n);
}

static int adc_serialize(Instance *m, AdcBuffer *b) {
    int vr, ok = 1;
    size_t hist = m->p.hist ? (size_t)m->p.size * ADC_NSTATE : 0;
    int nvr = ADC_NVR;
    ok = ok && adc_put(b, ADC_STATE_MAGIC, sizeof ADC_STATE_MAGIC);
    ok = ok && adc_put_string(b, ADC_GUID);
    ok = ok && adc_put(b, &nvr, sizeof nvr);
    ok = ok && adc_put(b, &m->initialized, sizeof m->initialized) && adc_put(b, &m->built, sizeof m->built);
    ok = ok && adc_put(b, &m->variant, sizeof m->variant) && adc_put(b, &m->has_h, sizeof m->has_h);
    ok = ok && adc_put(b, &m->t_base, sizeof m->t_base) && adc_put(b, &m->h, sizeof m->h);
    ok = ok && adc_put(b, &m->n, sizeof m->n);
    ok = ok && adc_put(b, m->r, ADC_NVR * sizeof(double)) && adc_put(b, m->iv, ADC_NVR * sizeof(int));
    ok = ok && adc_put(b, m->built_r, ADC_NVR * sizeof(double)) && adc_put(b, m->built_iv, ADC_NVR * sizeof(int));
    for (vr = 0; vr < ADC_NVR && ok; vr++)
        if (ADC_TYPE[vr] == 'S')
            ok = adc_put_string(b, m->s[vr]) && adc_put_string(b, m->built_s[vr] ? m->built_s[vr] : "");
    ok = ok && adc_put(b, m->c, sizeof m->c) && adc_put(b, m->st, sizeof m->st);
    ok = ok && adc_put(b, &m->p, sizeof m->p) && adc_put(b, &hist, sizeof hist);
    if (hist) ok = ok && adc_put(b, m->p.hist, hist * sizeof(double));
    ok = ok && adc_put(b, &m->d, sizeof m->d);
    for (vr = 0; vr < ADC_NLINES && ok; vr++)
        if (m->d.buf[vr]) ok = adc_put(b, m->d.buf[vr], (size_t)m->d.capacity[vr] * sizeof(double));
    return ok;
}

typedef struct { const unsigned char *data; size_t size, at; } AdcReader;

static int adc_get(AdcReader *r, void *out, size_t size) {
    if (r->at + size > r->size) return 0;
    memcpy(out, r->data + r->at, size);
    r->at += size;
    return 1;
}

static char *adc_get_string(AdcReader *r) {
    size_t n;
    char *text;
    if (!adc_get(r, &n, sizeof n) || n > r->size - r->at) return NULL;
    text = malloc(n + 1);
    if (text == NULL) return NULL;
    memcpy(text, r->data + r->at, n);
    text[n] = 0;
    r->at += n;
    return text;
}

static int adc_deserialize(Instance *m, const unsigned char *data, size_t size) {
    AdcReader r = {data, size, 0};
    char magic[sizeof ADC_STATE_MAGIC];
    char *guid;
    int vr, nvr, ok;
    Instance t = *m;  /* read into a copy: a bad state changes nothing */
    size_t hist;
    if (!adc_get(&r, magic, sizeof magic) || memcmp(magic, ADC_STATE_MAGIC, sizeof magic) != 0)
        return adc_fail(m, ADC_ERROR, "not an FMU state of %s (%s)", ADC_MODEL_IDENTIFIER, "unknown format"), 0;
    guid = adc_get_string(&r);
    ok = guid != NULL && strcmp(guid, ADC_GUID) == 0;
    free(guid);
    if (!ok || !adc_get(&r, &nvr, sizeof nvr) || nvr != ADC_NVR)
        return adc_fail(m, ADC_ERROR, "not an FMU state of %s (another model or build)", ADC_MODEL_IDENTIFIER), 0;
    t.r = malloc(ADC_NVR * sizeof(double)); t.iv = malloc(ADC_NVR * sizeof(int));
    t.built_r = malloc(ADC_NVR * sizeof(double)); t.built_iv = malloc(ADC_NVR * sizeof(int));
    t.s = calloc(ADC_NVR, sizeof(char *)); t.built_s = calloc(ADC_NVR, sizeof(char *));
    t.p.hist = NULL;
    memset(&t.d, 0, sizeof t.d);
    ok = t.r && t.iv && t.built_r && t.built_iv && t.s && t.built_s;
    ok = ok && adc_get(&r, &t.initialized, sizeof t.initialized) && adc_get(&r, &t.built, sizeof t.built);
    ok = ok && adc_get(&r, &t.variant, sizeof t.variant) && adc_get(&r, &t.has_h, sizeof t.has_h);
    ok = ok && adc_get(&r, &t.t_base, sizeof t.t_base) && adc_get(&r, &t.h, sizeof t.h);
    ok = ok && adc_get(&r, &t.n, sizeof t.n);
    ok = ok && adc_get(&r, t.r, ADC_NVR * sizeof(double)) && adc_get(&r, t.iv, ADC_NVR * sizeof(int));
    ok = ok && adc_get(&r, t.built_r, ADC_NVR * sizeof(double)) && adc_get(&r, t.built_iv, ADC_NVR * sizeof(int));
    for (vr = 0; vr < ADC_NVR && ok; vr++)
        if (ADC_TYPE[vr] == 'S') ok = (t.s[vr] = adc_get_string(&r)) != NULL && (t.built_s[vr] = adc_get_string(&r)) != NULL;
    ok = ok && adc_get(&r, t.c, sizeof t.c) && adc_get(&r, t.st, sizeof t.st);
    ok = ok && adc_get(&r, &t.p, sizeof t.p) && adc_get(&r, &hist, sizeof hist);
    if (ok) {
        t.p.hist = NULL;
        if (hist) {
            ok = hist == (size_t)t.p.size * ADC_NSTATE && hist <= (r.size - r.at) / sizeof(double)
                 && (t.p.hist = malloc(hist * sizeof(double))) != NULL && adc_get(&r, t.p.hist, hist * sizeof(double));
        }
    }
    if (ok) {
        int i, lines = adc_get(&r, &t.d, sizeof t.d);
        ok = lines;
        for (i = 0; i < ADC_NLINES; i++) {
            int present = ok && t.d.buf[i] != NULL;
            t.d.buf[i] = NULL;
            if (present) {
                size_t n = (size_t)t.d.capacity[i];
                ok = t.d.capacity[i] > 0 && n <= (r.size - r.at) / sizeof(double)
                     && (t.d.buf[i] = malloc(n * sizeof(double))) != NULL && adc_get(&r, t.d.buf[i], n * sizeof(double));
            }
        }
        if (!lines) memset(&t.d, 0, sizeof t.d);
    } else {
        memset(&t.d, 0, sizeof t.d);
    }
    ok = ok && t.variant >= 0 && r.at == r.size;
    if (!ok) {
        adc_free_values(&t);
        return adc_fail(m, ADC_ERROR, "not an FMU state of %s (truncated or damaged)", ADC_MODEL_IDENTIFIER), 0;
    }
    adc_free_values(m);
    *m = t;
    m->dirty = 1;
    return 1;
}

typedef struct { size_t size; unsigned char data[]; } AdcState;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *m = c;
    AdcBuffer b = {NULL, 0, 0};
    AdcState *s;
    if (!adc_serialize(m, &b)) { free(b.data); return fmi2Error; }
    s = (AdcState *)*state;
    free(s);
    s = malloc(sizeof(AdcState) + b.size);
    if (s == NULL) { free(b.data); *state = NULL; return fmi2Error; }
    s->size = b.size;
    memcpy(s->data, b.data, b.size);
    free(b.data);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    AdcState *s = state;
    if (s == NULL) return fmi2Error;
    return adc_deserialize(c, s->data, s->size) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state != NULL) { free(*state); *state = NULL; }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c;
    *size = ((AdcState *)state)->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size) {
    AdcState *s = state;
    if (size < s->size) { adc_fail(c, ADC_ERROR, "serialized FMU state needs %zu bytes, got %zu", s->size, size); return fmi2Error; }
    memcpy(serializedState, s->data, s->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *state) {
    Instance *m = c;
    AdcState *s;
    Instance probe = *m;
    /* check it reads as a state of this model before handing it out */
    probe.r = NULL; probe.iv = NULL; probe.s = NULL; probe.built_r = NULL; probe.built_iv = NULL; probe.built_s = NULL;
    probe.p.hist = NULL;
    memset(&probe.d, 0, sizeof probe.d);
    if (!adc_deserialize(&probe, (const unsigned char *)serializedState, size)) return fmi2Error;
    adc_free_values(&probe);
    s = malloc(sizeof(AdcState) + size);
    if (s == NULL) return fmi2Error;
    s->size = size;
    memcpy(s->data, serializedState, size);
    free(*state);
    *state = s;
    return fmi2OK;
}
