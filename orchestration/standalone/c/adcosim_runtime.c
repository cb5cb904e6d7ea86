/* adcosim's instance core, written once for every standalone FMU (the shape of the Modelica
 * Reference FMUs' cosimulation.c): an instance's life cycle, get/set with the Python shell's
 * rules (fmu_shell/slave.py: parameters writable until initialization, outputs computed when
 * read, time from an integer step counter), the step with its argument checks, FMU states
 * (serialized with a header and a checksum, every field range-checked before use), and the
 * layer's logger. Two thin layers call it: fmi2_layer.c (FMI 2.0) and fmi3_layer.c (FMI 3.0),
 * mappings of names, types and statuses: the check of each call's mode and arguments and the
 * move to the next mode are here, for both. The model part (model.c) is
 * generated from the Python model; a plant's sub-step loop and delay history are here, the
 * C twins of fmu_src/stepping.py and fmu_src/delay.py DelayHistory (tested bit for bit
 * against them).
 *
 * Every conversion of a double to an integer is preceded by a range check, so no argument,
 * input or restored state reaches undefined behaviour. */
#include <float.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "adcosim_model.h"

#define ADC_MAX_SLOTS 10000000L
#define ADC_MAX_COUNT 9007199254740992.0   /* 2^53: step counters stay below */
/* grid indices and history counters (a long: 32 bits on Windows): below 2^52 and LONG_MAX / 2 */
#define ADC_MAX_INDEX (LONG_MAX / 2 < 4503599627370496LL ? (long long)(LONG_MAX / 2) : 4503599627370496LL)

static void adc_log(Instance *m, int status, const char *category, const char *text) {
    if (m->logger != NULL) m->logger(m->log_env, m->name ? m->name : "", status, category, text);
}

int adc_fail(Instance *m, int status, const char *format, ...) {
    char text[2048];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    adc_log(m, status, status == ADC_DISCARD ? "logStatusDiscard" : "logStatusError", text);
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
    double next;
    if (isnan(x)) return x;
    x = fabs(x);
    if (isinf(x)) return x;
    next = nextafter(x, INFINITY);
    if (isinf(next)) return x - nextafter(x, -INFINITY);
    return next - x;
}

static char *adc_strdup(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = malloc(n);
    if (copy) memcpy(copy, text, n);
    return copy;
}

double adc_time(const Instance *m) {
    return m->has_h ? m->t_base + (double)m->n * m->h : m->t_base;
}

static void adc_free_lines(Instance *m) {
    int i;
    for (i = 0; i < ADC_NLINES; i++) free(m->d.line[i].ring);
    memset(&m->d, 0, sizeof m->d);
}

static void adc_free_values(Instance *m) {
    int vr;
    if (m->s)  /* only String variables hold text (a call for each NULL costs a state restore) */
        for (vr = 0; vr < ADC_NVR; vr++)
            if (ADC_TYPE[vr] == 'S') { free(m->s[vr]); free(m->built_s[vr]); }
    free(m->r);  /* the one allocation of all six arrays (adc_alloc_values) */
    free(m->p.hist);
    m->r = NULL; m->iv = NULL; m->s = NULL; m->built_r = NULL; m->built_iv = NULL; m->built_s = NULL;
    m->p.hist = NULL;
    adc_free_lines(m);
}

/* the value arrays in one allocation (a state restore makes a fresh one: one calloc, not six):
   the doubles, then the pointers, then the ints, each part aligned for its type */
static int adc_alloc_values(Instance *m) {
    size_t n = (size_t)ADC_NVR;
    unsigned char *base = calloc(1, 2 * n * (sizeof(double) + sizeof(char *) + sizeof(int)));
    if (base == NULL) {
        m->r = m->built_r = NULL; m->s = m->built_s = NULL; m->iv = m->built_iv = NULL;
        return 0;
    }
    m->r = (double *)(void *)base;
    m->built_r = m->r + n;
    m->s = (char **)(void *)(m->built_r + n);
    m->built_s = m->s + n;
    m->iv = (int *)(void *)(m->built_s + n);
    m->built_iv = m->iv + n;
    return 1;
}

static int adc_start_values(Instance *m) {
    int vr;
    memset(&m->p, 0, sizeof m->p);
    memset(&m->d, 0, sizeof m->d);
    if (!adc_alloc_values(m)) return 0;
    for (vr = 0; vr < ADC_NVR; vr++) {
        m->r[vr] = ADC_REAL_START[vr];
        m->iv[vr] = ADC_INT_START[vr];
        if (ADC_TYPE[vr] == 'S' && !(m->s[vr] = adc_strdup(ADC_STRING_START[vr]))) return 0;
    }
    m->mode = ADC_MODE_INSTANTIATED;
    m->screen = 1;  /* the start values are checked at the first step like any input */
    m->initialized = m->built = 0;
    m->variant = 0;
    m->dirty = 1;
    m->has_h = 0;
    m->t_base = m->h = 0.0;
    m->n = 0;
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

/* the variant (combination of String parameters) built for the current Strings, or -1 (logged) */
static int adc_find_variant(Instance *m) {
    int v, j, vr;
    for (v = 0; v < ADC_NVARIANTS; v++) {
        for (j = 0; j < ADC_NSTRINGS; j++)
            if (strcmp(m->s[ADC_STRING_VRS[j]], ADC_VARIANT_STRINGS[v * ADC_NSTRINGS + j]) != 0) break;
        if (j == ADC_NSTRINGS) return v;
    }
    for (j = 0; j < ADC_NSTRINGS; j++) {
        int k, known = 0;
        vr = ADC_STRING_VRS[j];
        for (k = 0; k < ADC_NVARIANTS; k++)
            if (strcmp(m->s[vr], ADC_VARIANT_STRINGS[k * ADC_NSTRINGS + j]) == 0) known = 1;
        if (!known)
            return adc_fail(m, ADC_ERROR, "%s '%s': parameter '%s' = '%s' is fixed by this standalone build "
                            "(built for '%s'): build the FMU again with the new value",
                            ADC_MODEL_IDENTIFIER, m->name, ADC_NAME[vr], m->s[vr], ADC_VARIANT_STRINGS[j]), -1;
    }
    return adc_fail(m, ADC_ERROR, "%s '%s': this combination of String parameters was not built",
                    ADC_MODEL_IDENTIFIER, m->name), -1;
}

/* _ensure_built: build the core if the parameters changed since the last build */
static int adc_ensure_built(Instance *m) {
    int v, vr, status;
    if (adc_params_unchanged(m)) return ADC_OK;
    if ((v = adc_find_variant(m)) < 0) return ADC_ERROR;
    m->built = 0;
    free(m->p.hist);
    memset(&m->p, 0, sizeof m->p);
    adc_free_lines(m);
    m->p.t0 = adc_time(m);
    if ((status = ADC_BUILD[v](m)) != ADC_OK) return status;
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

static int adc_delay_bounds(Instance *m, double t, double tau, double max_delay) {
    /* DelayLine.check_bounds (1e-12 relative slack) */
    if (!(0.0 <= tau && tau <= max_delay * (1.0 + 1e-12)))
        return adc_fail(m, ADC_ERROR, "tau(t) = %.17g s at t = %.9g s is outside [0, max_delay = %.17g s]",
                        tau, t, max_delay);
    return ADC_OK;
}

/* DelayLine.__call__: deliver value at the communication point t; the delayed value there
   (the checks here, the buffer and the interpolation in adcosim_line.h) */
static int adc_line(Instance *m, int i, double t, double value, double *out) {
    AdcDelay *d = &m->d;
    AdcLine *l = &d->line[i];
    double at = (t - d->start) / d->step + 0.5, tau = d->tau[i];
    long k;
    int status;
    if (!(at >= 0.0 && at < (double)ADC_MAX_INDEX))
        return adc_fail(m, ADC_ERROR, "t = %.17g s is not on the transport delay's grid (start %.17g s, step %.17g s)",
                        t, d->start, d->step);
    k = (long)at;
    if (l->last >= 0 && k != l->last + 1 && k != l->last)
        return adc_fail(m, ADC_ERROR, "called at grid index %ld after %ld; communication points must be consecutive",
                        k, l->last);
    if (!(0.0 <= tau && tau <= d->max_delay[i]) && (status = adc_delay_bounds(m, t, tau, d->max_delay[i])) != ADC_OK)
        return status;
    if (!(tau / d->step <= (double)l->capacity))  /* a restored state's max_delay beyond its buffer */
        return adc_fail(m, ADC_ERROR, "tau(t) = %.17g s at t = %.9g s is longer than the buffer", tau, t);
    *out = adc_line_put(l, k, value, tau, d->step);
    return ADC_OK;
}

/* TransportDelayBank.outputs */
static int adc_delay_outputs(Instance *m, double t) {
    int i, status = ADC_OUTPUTS[m->variant](m, t);  /* the generated part: tau_i(t) into m->d.tau */
    if (status != ADC_OK) return status;
    for (i = 0; i < ADC_NLINES; i++) {
        double u = m->r[ADC_INPUT_VRS[i]], *y = &m->r[ADC_OUTPUT_VRS[i]];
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
            if (!(ratio >= 0.0 && ratio <= 10000000.0))
                return adc_fail(m, ADC_ERROR, "parameter 'max_delay' = %.17g is out of range: allowed max_delay / step "
                                "<= 10000000 (here step = %.17g s)", d->max_delay[i], h);
            AdcLine *l = &d->line[i];
            l->capacity = (long)ceil(ratio - 1e-9) + 2;
            l->ring = calloc((size_t)l->capacity, sizeof(double));
            if (l->ring == NULL) return adc_fail(m, ADC_ERROR, "out of memory");
            l->first = l->last = -1;
            l->has_phi = d->has_initial[i];
            l->phi = d->initial[i];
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
        if ((status = adc_line(m, i, t, m->r[ADC_INPUT_VRS[i]], &ignored)) != ADC_OK) return status;
    return ADC_OK;
}
#endif

int adc_refresh_outputs(Instance *m) {
    int status, vr, i;
    if (!m->initialized && (status = adc_ensure_built(m)) != ADC_OK) return status;
#if ADC_DELAY
    status = adc_delay_outputs(m, adc_time(m));
#else
    status = ADC_OUTPUTS[m->variant](m, adc_time(m));
#endif
    if (status != ADC_OK) return status;
    /* a Real output is never non-finite with status OK: a NaN or an infinity makes the sum (the
       config's, written out: a load and an add per output) non-finite, so a finite sum means
       every output is finite (a sum that overflows from finite values: the loop finds none) */
    if (!isfinite(ADC_OUTPUTS_SUM(m->r)))
        for (i = 0; i < ADC_NOUTPUTS; i++)
            if (!isfinite(m->r[vr = ADC_OUTPUT_VRS[i]]))
                return adc_fail(m, ADC_ERROR, "t=%.17g: output '%s' = %.17g is not finite: the outputs are refused "
                                "(check the inputs and parameters)", adc_time(m), ADC_NAME[vr], m->r[vr]);
    m->dirty = 0;
    return ADC_OK;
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

/* the sub-steps one communication step may take (fmu_src.stepping.MAX_SUBSTEPS) */
#define ADC_MAX_SUBSTEPS 10000000.0

static int adc_substeps(Instance *m, double step, double n) {
    return adc_fail(m, ADC_DISCARD, "communication step %.17g s needs %.17g sub-steps of the plant's internal step "
                    "(at most %.17g): the step is refused (fmi2Discard); take shorter steps", step, n,
                    ADC_MAX_SUBSTEPS);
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
        if (!(q <= ADC_MAX_SUBSTEPS)) return adc_substeps(m, step, q);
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
        if (step == a->h) {
            n = 1;  /* what the rest gives for step / h == 1.0 exactly, without the libm call */
        } else {
            ratio = nearbyint(step / a->h);  /* Python's round: half to even */
            if (!(ratio <= ADC_MAX_SUBSTEPS)) return adc_substeps(m, step, ratio);
            n = (long)ratio;
            if (!(n >= 1 && fabs((double)n * a->h - step) <= ADC_STEP_TOLERANCE * step)) {
                n = (long)adc_pyfloordiv(step, a->h);
                tail = step - (double)n * a->h;
            }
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
            a->newest += 1;  /* the state into its slot: a fixed-size copy the compiler inlines */
            memcpy(a->hist + (a->newest % a->size) * ADC_NSTATE, m->st, sizeof m->st);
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
/* Life cycle: the live instances (a pointer that is not one is never dereferenced) */

#if defined(__GNUC__) || defined(__clang__)
static volatile char adc_live_lock;
#define ADC_LOCK() while (__atomic_test_and_set(&adc_live_lock, __ATOMIC_ACQUIRE)) {}
#define ADC_UNLOCK() __atomic_clear(&adc_live_lock, __ATOMIC_RELEASE)
#elif defined(_MSC_VER)
#include <intrin.h>
static volatile long adc_live_lock;
#define ADC_LOCK() while (_InterlockedExchange(&adc_live_lock, 1)) {}
#define ADC_UNLOCK() _InterlockedExchange(&adc_live_lock, 0)
#else
#define ADC_LOCK()   /* a compiler without atomics: instances created and freed on one thread */
#define ADC_UNLOCK()
#endif
static Instance *adc_live;

static const char *const ADC_MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated",
                                             "error"};

const char *adc_mode_name(int mode) {
    int i;
    for (i = 0; i < 5; i++)
        if (mode == 1 << i) return ADC_MODE_NAMES[i];
    return "unknown";
}

int adc_allowed(Instance *m, int modes, const char *call) {
    if (m->mode & modes) return 1;
    adc_fail(m, ADC_ERROR, "%s is not allowed in state '%s' of instance '%s'", call, adc_mode_name(m->mode), m->name);
    return 0;
}

int adc_null(Instance *m, const void *p, const char *what, const char *call) {
    if (p != NULL) return 0;
    adc_fail(m, ADC_ERROR, "%s: argument %s must not be NULL", call, what);
    return 1;
}

/* a new instance in instantiated mode, or NULL (a wrong token logged); the layer's logger env is
   copied, to live as long as the instance */
Instance *adc_new(const char *name, const char *token, AdcLogger logger, const void *env, size_t env_size,
                  int logging_on) {
    Instance *m = calloc(1, sizeof(Instance));
    if (m == NULL) return NULL;
    m->logger = logger;
    m->log_env = (void *)env;  /* the host's, for the one log line below; the copy after it */
    m->name = adc_strdup(name ? name : "");
    m->logging_on = logging_on;
    if (token == NULL || strcmp(token, ADC_GUID) != 0) {
        adc_fail(m, ADC_ERROR, "%s: GUID %s does not match this binary's %s", ADC_MODEL_IDENTIFIER,
                 token ? token : "(null)", ADC_GUID);
        free(m->name); free(m);
        return NULL;
    }
    if ((m->log_env = malloc(env_size)) != NULL) memcpy(m->log_env, env, env_size);
    if (!m->name || !m->log_env || !adc_start_values(m)) {
        adc_free_values(m); free(m->log_env); free(m->name); free(m);
        return NULL;
    }
    ADC_LOCK();
    m->next_live = adc_live;
    adc_live = m;
    ADC_UNLOCK();
    return m;
}

/* the instance and its logger env, if c is a live instance (a second free is ignored) */
void adc_free(void *c) {
    Instance **at, *m = c;
    int live = 0;
    if (m == NULL) return;
    ADC_LOCK();
    for (at = &adc_live; *at != NULL; at = &(*at)->next_live)
        if (*at == m) { *at = m->next_live; live = 1; break; }
    ADC_UNLOCK();
    if (!live) return;  /* freed already, or never an instance: nothing to free */
    adc_free_values(m);
    free(m->log_env);
    free(m->name);
    free(m);
}

/* the host's debug logging flag, in every mode */
int adc_set_logging(void *c, int on, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    if (m == NULL) return ADC_ERROR;
    m->logging_on = on;
    return ADC_OK;
}

/* back to the start values, in every mode */
int adc_reset(void *c, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    if (m == NULL) return ADC_ERROR;
    adc_free_values(m);
    return adc_start_values(m) ? ADC_OK : adc_fail(m, ADC_ERROR, "out of memory");
}

/* the experiment's start time, when instantiated (FMI 2.0 setup; FMI 3.0 enters initialization
   mode with it: enter) */
int adc_setup(void *c, double start, int enter, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_INSTANTIATED, call);
    if (m == NULL) return ADC_ERROR;
    if (!isfinite(start)) return adc_fail(m, ADC_ERROR, "%s: startTime = %.17g is not finite", call, start);
    m->t_base = start;
    m->has_h = 0;
    m->n = 0;
    m->dirty = 1;
    if (enter) m->mode = ADC_MODE_INITIALIZATION;
    return ADC_OK;
}

/* a call that only moves the mode: legal in modes, then in mode next (0: the mode stays) */
int adc_move(void *c, int modes, int next, const char *call) {
    Instance *m = adc_enter(c, modes, call);
    if (m == NULL) return ADC_ERROR;
    if (next != 0) m->mode = next;
    return ADC_OK;
}

/* the end of initialization: the core built for the parameters, then step mode (error mode if
   the build fails) */
int adc_exit_initialization(void *c, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_INITIALIZATION, call);
    int status;
    if (m == NULL) return ADC_ERROR;
    if ((status = adc_ensure_built(m)) == ADC_OK) {
        m->initialized = 1;
        m->dirty = 1;
    }
    m->mode = status == ADC_OK ? ADC_MODE_STEP : ADC_MODE_ERROR;
    return status;
}

/* ---------------------------------------------------------------------------------------- */
/* Values */

static const char *adc_type_name(char type) {
    return type == 'R' ? "Real" : type == 'I' ? "Integer" : type == 'S' ? "String" : "Boolean";
}

int adc_refuse_vrs(Instance *m, const unsigned int vr[], size_t nvr, const void *values, char type, int set,
                   unsigned int offset) {
    size_t i;
    const char *call = set ? "set" : "get";
    if (adc_null(m, vr, "vr", call) || adc_null(m, values, "value", call)) return ADC_ERROR;
    for (i = 0; i < nvr; i++) {
        unsigned int v = vr[i] - offset;
        int known = vr[i] >= offset && v < (unsigned int)ADC_NVR;
        if (!adc_vrs_ok(m, &vr[i], 1, values, type, set, offset))
            return adc_fail(m, ADC_ERROR, "cannot %s value reference %u (%s) as %s %s", call, vr[i],
                            known ? ADC_NAME[v] : "unknown", adc_type_name(type),
                            m->initialized ? "after initialization" : "now");
    }
    return ADC_ERROR;
}

int adc_get_int(Instance *m, const unsigned int vr[], size_t nvr, int value[], unsigned int offset) {
    size_t i;
    if (!adc_vrs_ok(m, vr, nvr, value, 'I', 0, offset)) return adc_refuse_vrs(m, vr, nvr, value, 'I', 0, offset);
    for (i = 0; i < nvr; i++) value[i] = m->iv[vr[i] - offset];
    return ADC_OK;
}

int adc_set_int(Instance *m, const unsigned int vr[], size_t nvr, const int value[], unsigned int offset) {
    size_t i;
    if (!adc_vrs_ok(m, vr, nvr, value, 'I', 1, offset)) return adc_refuse_vrs(m, vr, nvr, value, 'I', 1, offset);
    for (i = 0; i < nvr; i++) m->iv[vr[i] - offset] = value[i];
    m->dirty = 1;
    return ADC_OK;
}

int adc_get_string(Instance *m, const unsigned int vr[], size_t nvr, const char *value[], unsigned int offset) {
    size_t i;
    if (!adc_vrs_ok(m, vr, nvr, value, 'S', 0, offset)) return adc_refuse_vrs(m, vr, nvr, value, 'S', 0, offset);
    for (i = 0; i < nvr; i++) value[i] = m->s[vr[i] - offset];
    return ADC_OK;
}

int adc_set_string(Instance *m, const unsigned int vr[], size_t nvr, const char *const value[], unsigned int offset) {
    size_t i;
    if (!adc_vrs_ok(m, vr, nvr, value, 'S', 1, offset)) return adc_refuse_vrs(m, vr, nvr, value, 'S', 1, offset);
    for (i = 0; i < nvr; i++) {
        char *copy = adc_strdup(value[i] ? value[i] : "");
        if (copy == NULL) return adc_fail(m, ADC_ERROR, "out of memory");
        free(m->s[vr[i] - offset]);
        m->s[vr[i] - offset] = copy;
    }
    m->dirty = 1;
    return ADC_OK;
}

/* a type the model has no variable of: none is fine, any value reference is refused */
int adc_no_variables(Instance *m, const unsigned int vr[], size_t nvr, const char *call) {
    if (nvr == 0) return ADC_OK;
    return adc_fail(m, ADC_ERROR, "%s: %s has no variable of this type (value reference %u)", call,
                    ADC_MODEL_IDENTIFIER, vr ? vr[0] : 0u);
}

/* one value per value reference (a layer whose calls count both, FMI 3.0) */
int adc_scalars(Instance *m, size_t nvr, size_t nvalues, const char *call) {
    if (nvr == nvalues) return 1;
    adc_fail(m, ADC_ERROR, "%s: %zu values for %zu value references; every variable of %s is a scalar",
             call, nvalues, nvr, ADC_MODEL_IDENTIFIER);
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* The step: the host's arguments and the inputs checked before anything changes */

static int adc_check_step(Instance *m, double point, double step, double t) {
    int i, vr;
    if (!(step > 0.0 && step <= DBL_MAX))  /* isfinite(step), given step > 0 (and not NaN) */
        return adc_fail(m, ADC_ERROR, "communicationStepSize = %.17g is out of range: allowed > 0 and finite", step);
    if (point != t && !(fabs(point - t) <= 1e-9 * (fabs(t) > step ? fabs(t) : step)))  /* no libm fmax */
        return adc_fail(m, ADC_ERROR, "currentCommunicationPoint = %.17g s is not the instance's time %.17g s "
                        "(steps must follow each other)", point, t);
    if (!(m->n < (long long)ADC_MAX_COUNT))  /* (double)m->n < 2^53: the same, without the conversion */
        return adc_fail(m, ADC_ERROR, "the instance has taken %.17g steps: no more can be counted", (double)m->n);
    if (m->screen) {  /* the inputs are screened as they are set (adc_set_real): only then checked here */
        for (i = 0; i < ADC_NINPUTS; i++)
            if (!isfinite(m->r[vr = ADC_INPUT_VRS[i]]))
                return adc_fail(m, ADC_DISCARD, "t=%.17g: input '%s' = %.17g is not finite: the step is discarded", t, ADC_NAME[vr], m->r[vr]);
        m->screen = 0;
    }
    return ADC_OK;
}

/* fmu_shell.slave.SAME_STEP_TOLERANCE: a step size this close (relative) to h is h (a master that
 * passes t(k+1) - t(k) of a summed clock is a few ulps off) */
#define ADC_SAME_STEP 1e-12

/* one communication step from point: the host's arguments checked, the step counter re-based
   when the step size changes */
static int adc_take_step(Instance *m, double point, double step) {
    double t;
    int status;
    if (!m->initialized)
        return adc_fail(m, ADC_ERROR, "do_step at t=%.17g before a successful exit_initialization_mode", point);
    t = adc_time(m);
    if ((status = adc_check_step(m, point, step, t)) != ADC_OK) return status;
    if (!m->has_h || (step != m->h && fabs(step - m->h) > ADC_SAME_STEP * m->h)) {
        m->t_base = point;  /* the step size changed: the step counter is re-based */
        m->h = step;
        m->has_h = 1;
        m->n = 0;
        t = point;
    } else {
        step = m->h;  /* a step within ADC_SAME_STEP of h is h */
    }
    status = adc_step(m, t, step);
    m->dirty = 1;
    if (status != ADC_OK) return status;
    m->n += 1;
    return ADC_OK;
}

/* a layer's step (entered in step mode by the layer): an error leaves the instance in error mode */
int adc_do_step(Instance *m, double point, double step) {
    int status = adc_take_step(m, point, step);
    if (status == ADC_ERROR) m->mode = ADC_MODE_ERROR;
    return status;
}

/* ---------------------------------------------------------------------------------------- */
/* FMU states. A serialized state is a header, then the body:
 *
 *   offset  size  field
 *        0     8  magic "ADCSTATE"
 *        8     4  format version (ADC_STATE_VERSION)
 *       12     4  header size (ADC_HEADER)
 *       16    48  the model's GUID (instantiation token), NUL-padded
 *       64    20  the build's kernel (variant) count, ADC_NVR, ADC_NSTATE, ADC_NCONST, ADC_NLINES
 *       84     4  zero
 *       88     8  body length
 *       96     8  checksum of the body (adc_checksum_copy, summed as it is serialized)
 *      104        body: every field of the instance, each integer as 8 bytes, each double as 8
 *
 * (little-endian, as every platform adcosim builds for). The body is written and read by one
 * description of it (adc_state_fields), whose reader range-checks every field as it reads it
 * and checks the fields against each other at the end (adc_state_consistent); nothing read from
 * a blob is a pointer or a size that is not checked against the bytes left, and the reader
 * fills a fresh instance that replaces the old one only when all of it was read. */

#define ADC_STATE_VERSION 2u
#define ADC_HEADER 104u
#define ADC_GUID_FIELD 48u
#define ADC_MAX_TEXT 1048576LL
static const unsigned char ADC_STATE_MAGIC[8] = {'A', 'D', 'C', 'S', 'T', 'A', 'T', 'E'};

/* the tag of an FMU state object: a value no pointer variable holds (not a canonical address) */
#define ADC_STATE_TAG 0xADC05A7E5A7E0001ULL
typedef struct { unsigned long long tag; size_t size; unsigned char data[1]; } AdcState;

typedef struct {
    unsigned char *out;        /* writing (NULL: only counting) */
    const unsigned char *in;   /* reading */
    size_t at, size;
    int reading, ok;
    int checking;              /* reading only to check: blocks are skipped, not copied */
    const char *bad;           /* the first field refused */
} AdcCodec;

static double adc_present;     /* a skipped block's stand-in (never freed: adc_unskip) */

static inline void adc_io(AdcCodec *io, void *value, size_t size, const char *what) {
    if (!io->ok) return;
    if (io->reading || io->out != NULL) {  /* reading or writing: never beyond the bytes there are */
        if (size > io->size - io->at) { io->ok = 0; io->bad = what; return; }
        if (io->reading) memcpy(value, io->in + io->at, size);
        else memcpy(io->out + io->at, value, size);
    }
    io->at += size;
}

static inline void adc_refuse(AdcCodec *io, int ok, const char *what) {
    if (io->ok && io->reading && !ok) { io->ok = 0; io->bad = what; }
}

static inline void adc_io_ll(AdcCodec *io, long long *x, long long lo, long long hi, const char *what) {
    adc_io(io, x, sizeof *x, what);
    adc_refuse(io, lo <= *x && *x <= hi, what);
}

static inline void adc_io_int(AdcCodec *io, int *x, long long lo, long long hi, const char *what) {
    long long v = *x;
    adc_io_ll(io, &v, lo, hi, what);
    if (io->ok) *x = (int)v;
}

static inline void adc_io_long(AdcCodec *io, long *x, long long lo, long long hi, const char *what) {
    long long v = *x;
    adc_io_ll(io, &v, lo, hi, what);
    if (io->ok) *x = (long)v;
}

static inline void adc_io_doubles(AdcCodec *io, double *x, size_t n, const char *what) {
    adc_io(io, x, n * sizeof(double), what);
}

static inline void adc_io_finite(AdcCodec *io, double *x, const char *what) {
    adc_io(io, x, sizeof *x, what);
    adc_refuse(io, isfinite(*x), what);
}

static void adc_io_text(AdcCodec *io, char **text, const char *what) {
    long long n = *text ? (long long)strlen(*text) : 0;
    adc_io_ll(io, &n, 0, ADC_MAX_TEXT, what);
    if (!io->ok) return;
    if (!io->reading) {  /* a text not there yet (a parameter's built copy before the first build) is NULL */
        if (n > 0) adc_io(io, *text, (size_t)n, what);
        return;
    }
    adc_refuse(io, (size_t)n <= io->size - io->at, what);
    if (!io->ok) return;
    *text = malloc((size_t)n + 1);
    adc_refuse(io, *text != NULL, what);
    if (!io->ok) return;
    adc_io(io, *text, (size_t)n, what);
    (*text)[n] = 0;
    adc_refuse(io, strlen(*text) == (size_t)n, what);
}

/* an array of n doubles that exists or not (a history, a ring buffer): fresh on reading */
static void adc_io_block(AdcCodec *io, double **block, long long n, const char *what) {
    int present = *block != NULL;
    adc_io_int(io, &present, 0, 1, what);
    if (!io->ok || !present) return;
    if (io->reading) {
        adc_refuse(io, n >= 1 && (size_t)n <= (io->size - io->at) / sizeof(double), what);
        if (!io->ok) return;
        if (io->checking) {
            *block = &adc_present;
            io->at += (size_t)n * sizeof(double);
            return;
        }
        *block = malloc((size_t)n * sizeof(double));
        adc_refuse(io, *block != NULL, what);
        if (!io->ok) return;
    }
    adc_io_doubles(io, *block, (size_t)n, what);
}

static void adc_plant_fields(AdcCodec *io, AdcPlant *a) {
    adc_io_finite(io, &a->t0, "plant t0");
    adc_io_finite(io, &a->h, "plant h");
    adc_io_finite(io, &a->steps, "plant steps");
    adc_io_doubles(io, &a->window, 1, "plant window");
    adc_io_doubles(io, &a->max_step, 1, "plant max_step");
    adc_io_finite(io, &a->tail, "plant tail");
    adc_io_finite(io, &a->hs, "plant hs");
    adc_io_int(io, &a->grid, 0, 1, "plant grid");
    adc_io_int(io, &a->internal, 0, 1, "plant internal");
    adc_io_long(io, &a->size, 0, ADC_MAX_SLOTS + 3, "plant history size");
    adc_io_long(io, &a->newest, 0, ADC_MAX_INDEX, "plant history newest");
    adc_io_doubles(io, a->initial, ADC_NSTATE, "plant initial");
    adc_io_block(io, &a->hist, (long long)a->size * ADC_NSTATE, "plant history");
}

static void adc_delay_fields(AdcCodec *io, AdcDelay *d) {
    int i;
    adc_io_int(io, &d->grid, 0, 1, "delay grid");
    adc_io_int(io, &d->ended, 0, 1, "delay ended");
    adc_io_finite(io, &d->start, "delay start");
    adc_io_finite(io, &d->step, "delay step");
    for (i = 0; i < ADC_NLINES; i++) {
        adc_io_doubles(io, &d->tau[i], 1, "delay tau");
        adc_io_doubles(io, &d->max_delay[i], 1, "delay max_delay");
        adc_io_doubles(io, &d->initial[i], 1, "delay initial");
        adc_io_doubles(io, &d->line[i].phi, 1, "delay phi");
        adc_io_int(io, &d->has_initial[i], 0, 1, "delay has_initial");
        adc_io_int(io, &d->line[i].has_phi, 0, 1, "delay has_phi");
        adc_io_long(io, &d->line[i].capacity, 0, ADC_MAX_SLOTS + 2, "delay capacity");
        adc_io_long(io, &d->line[i].first, -1, ADC_MAX_INDEX, "delay first");
        adc_io_long(io, &d->line[i].last, -1, ADC_MAX_INDEX, "delay last");
        adc_io_block(io, &d->line[i].ring, d->line[i].capacity, "delay buffer");
    }
}

/* the body: one description for writing and reading */
static void adc_state_fields(AdcCodec *io, Instance *m) {
    int vr;
    adc_io_int(io, &m->mode, ADC_MODE_INSTANTIATED, ADC_MODE_ERROR, "mode");
    adc_io_int(io, &m->initialized, 0, 1, "initialized");
    adc_io_int(io, &m->built, 0, 1, "built");
    adc_io_int(io, &m->variant, 0, ADC_NKERNELS - 1, "variant");
    adc_io_int(io, &m->has_h, 0, 1, "has_h");
    adc_io_finite(io, &m->t_base, "t_base");
    adc_io_finite(io, &m->h, "h");
    adc_io_ll(io, &m->n, 0, 1LL << 53, "step count");
    adc_io_doubles(io, m->r, (size_t)ADC_NVR, "Real values");
    adc_io_doubles(io, m->built_r, (size_t)ADC_NVR, "built Real values");
    for (vr = 0; vr < ADC_NVR; vr++) {
        if (ADC_TYPE[vr] == 'I') {
            adc_io_int(io, &m->iv[vr], -2147483647LL - 1, 2147483647LL, "Integer value");
            adc_io_int(io, &m->built_iv[vr], -2147483647LL - 1, 2147483647LL, "built Integer value");
        } else if (ADC_TYPE[vr] == 'S') {
            adc_io_text(io, &m->s[vr], "String value");
            adc_io_text(io, &m->built_s[vr], "built String value");
        }
    }
    adc_io_doubles(io, m->c, ADC_NCONST, "constants");
    adc_io_doubles(io, m->st, ADC_NSTATE, "core state");
    adc_plant_fields(io, &m->p);
    adc_delay_fields(io, &m->d);
}

/* the fields against each other: what the core's code relies on */
static const char *adc_state_consistent(const Instance *m) {
    int i, mode = m->mode;
    if (mode != 1 && mode != 2 && mode != 4 && mode != 8 && mode != 16) return "mode";
    if ((mode & (ADC_MODE_STEP | ADC_MODE_TERMINATED)) && !m->initialized) return "initialized";
    if ((mode & (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION)) && m->initialized) return "initialized";
    if (m->initialized && !m->built) return "built";
    if (m->has_h && !(m->h > 0.0)) return "h";
    if (m->p.grid != (m->p.h > 0.0)) return "plant grid";
    if ((m->p.hist != NULL) != (m->p.grid && m->p.internal)) return "plant history";
    if (m->p.hist != NULL && (m->p.size < 1 || !(m->p.tail >= 0.0 && m->p.steps >= 0.0))) return "plant history size";
    if (m->d.grid && !(m->d.step > 0.0)) return "delay step";
    for (i = 0; i < ADC_NLINES; i++) {
        const AdcLine *l = &m->d.line[i];
        if ((l->ring != NULL) != (m->d.grid != 0)) return "delay buffer";
        if (m->d.grid && (l->capacity < 1 || l->first > l->last || (l->last >= 0 && l->first < 0)))
            return "delay buffer";
    }
    return NULL;
}

/* Fletcher-like sums of 64-bit words in two lanes (additions only: fast): a_j sums the words of
   lane j (even, odd), b_j its running sum, and the result is a0 + 3 a1 + K (b0 + b1) with K even:
   one changed word (by d != 0) changes it by d (1 or 3 + K m) for some m, an odd multiple of d,
   never 0 */
static inline unsigned long long adc_checksum_copy(const unsigned char *data, size_t size, unsigned char *copy) {
    unsigned long long a0 = 0x9e3779b97f4a7c15ULL ^ (unsigned long long)size, a1 = 0, b0 = 0, b1 = 0, w0, w1;
    size_t i = 0;
    for (; i + 16 <= size; i += 16) {
        memcpy(&w0, data + i, 8);
        memcpy(&w1, data + i + 8, 8);
        if (copy != NULL) {  /* the words summed are the words copied: one pass over the bytes */
            memcpy(copy + i, &w0, 8);
            memcpy(copy + i + 8, &w1, 8);
        }
        a0 += w0; b0 += a0;
        a1 += w1; b1 += a1;
    }
    if (i < size) {  /* the last 1..15 bytes, zero-padded */
        unsigned char tail[16] = {0};
        memcpy(tail, data + i, size - i);
        if (copy != NULL) memcpy(copy + i, tail, size - i);
        memcpy(&w0, tail, 8);
        memcpy(&w1, tail + 8, 8);
        a0 += w0; b0 += a0;
        a1 += w1; b1 += a1;
    }
    return a0 + 3 * a1 + 0x5851f42d4c957f2eULL * (b0 + b1);
}


static void adc_header(unsigned char *out, size_t body, unsigned long long sum) {
    unsigned int u[7];
    unsigned long long v[2];
    memset(out, 0, ADC_HEADER);
    memcpy(out, ADC_STATE_MAGIC, 8);
    u[0] = ADC_STATE_VERSION; u[1] = ADC_HEADER;
    memcpy(out + 8, u, 8);
    memcpy(out + 16, ADC_GUID, strlen(ADC_GUID) < ADC_GUID_FIELD ? strlen(ADC_GUID) : ADC_GUID_FIELD);
    u[2] = (unsigned)ADC_NKERNELS; u[3] = (unsigned)ADC_NVR; u[4] = ADC_NSTATE; u[5] = ADC_NCONST;
    u[6] = ADC_NLINES;
    memcpy(out + 64, u + 2, 20);
    v[0] = body; v[1] = sum;
    memcpy(out + 88, v, 16);
}

/* the reason a blob is not a state of this build, from its header; NULL if its header fits */
static const char *adc_header_refused(const unsigned char *data, size_t size, const unsigned long long *sum) {
    unsigned char expected[ADC_HEADER];
    unsigned long long v[2];
    if (size < ADC_HEADER) return "shorter than a state's header";
    adc_header(expected, 0, 0);
    if (memcmp(data, expected, 8) != 0) return "no state magic";
    if (memcmp(data + 8, expected + 8, 8) != 0) return "another state format version";
    if (memcmp(data + 16, expected + 16, ADC_GUID_FIELD) != 0) return "a state of another model or build (GUID)";
    if (memcmp(data + 64, expected + 64, 24) != 0) return "another build's variant count or sizes";
    memcpy(v, data + 88, 16);
    if (v[0] != size - ADC_HEADER) return "truncated or extended (body length)";
    if (sum != NULL && v[1] != *sum) return "damaged (checksum)";
    return NULL;
}

/* the bytes of m's body that its texts and blocks make (the rest is the same for every state of
   the build) */
static size_t adc_body_variable(const Instance *m) {
    size_t n = 0;
    int vr, i;
    for (vr = 0; vr < ADC_NVR; vr++)
        if (ADC_TYPE[vr] == 'S')
            n += (m->s[vr] ? strlen(m->s[vr]) : 0) + (m->built_s[vr] ? strlen(m->built_s[vr]) : 0);
    if (m->p.hist != NULL) n += (size_t)m->p.size * ADC_NSTATE * sizeof(double);
    for (i = 0; i < ADC_NLINES; i++)
        if (m->d.line[i].ring != NULL) n += (size_t)m->d.line[i].capacity * sizeof(double);
    return n;
}

/* the body's length: its fixed part counted once by the description (adc_state_fields) */
static size_t adc_body_size(Instance *m) {
    size_t variable = adc_body_variable(m);
    if (m->body_fixed == 0) {
        AdcCodec io;
        memset(&io, 0, sizeof io);
        io.ok = 1;
        adc_state_fields(&io, m);
        m->body_fixed = io.at - variable;
    }
    return m->body_fixed + variable;
}


/* the stand-ins of the blocks a check skipped, before the instance is freed */
static void adc_unskip(Instance *t) {
    int i;
    if (t->p.hist == &adc_present) t->p.hist = NULL;
    for (i = 0; i < ADC_NLINES; i++)
        if (t->d.line[i].ring == &adc_present) t->d.line[i].ring = NULL;
}

/* read a blob into a fresh instance t (a copy of m's identity); 1, or 0 with one log line. sum: a
   host's bytes, checked only (blocks skipped: t then freed with adc_unskip first), sum the checksum
   of their body as summed; NULL: an FMU state object (made by adc_state_get or checked by
   adc_state_deserialize: no checksum is compared, every field is still range-checked) */
static int adc_state_read(Instance *m, const unsigned char *data, size_t size, Instance *t,
                          const unsigned long long *sum) {
    AdcCodec io;
    const char *why = data == NULL ? "no bytes" : adc_header_refused(data, size, sum);
    memset(t, 0, sizeof *t);
    t->logger = m->logger; t->log_env = m->log_env; t->name = m->name; t->logging_on = m->logging_on;
    if (why == NULL) {
        memset(&io, 0, sizeof io);
        io.in = data + ADC_HEADER;
        io.size = size - ADC_HEADER;
        io.reading = io.ok = 1;
        io.checking = sum != NULL;
        if (!adc_alloc_values(t)) return adc_fail(m, ADC_ERROR, "out of memory"), adc_free_values(t), 0;
        adc_state_fields(&io, t);
        if (io.ok && io.at != io.size) { io.ok = 0; io.bad = "length of the body"; }
        if (io.ok && (io.bad = adc_state_consistent(t)) != NULL) io.ok = 0;
        if (io.ok) return 1;
        adc_unskip(t);
        adc_free_values(t);
        adc_fail(m, ADC_ERROR, "not an FMU state of %s '%s': field '%s' out of range or truncated (%zu bytes); "
                 "the state is refused", ADC_MODEL_IDENTIFIER, m->name, io.bad ? io.bad : "?", size);
        return 0;
    }
    adc_fail(m, ADC_ERROR, "not an FMU state of %s '%s': %s (%zu bytes); the state is refused",
             ADC_MODEL_IDENTIFIER, m->name, why, size);
    return 0;
}

/* a tag is read from any pointer a host passes as a state: NULL is none */
static int adc_is_state(const void *p) {
    unsigned long long tag;
    if (p == NULL) return 0;
    memcpy(&tag, p, sizeof tag);
    return tag == ADC_STATE_TAG;
}

static int adc_state_object(Instance *m, const void *state, const char *call) {
    if (adc_is_state(state)) return 1;
    adc_fail(m, ADC_ERROR, "%s: %s is not an FMU state of %s", call, state ? "the argument" : "NULL",
             ADC_MODEL_IDENTIFIER);
    return 0;
}

/* a state object freed (its tag cleared: a second free is refused); NULL frees nothing */
static int adc_state_release(Instance *m, void *state) {
    AdcState *s = state;
    if (state == NULL) return ADC_OK;
    if (!adc_state_object(m, state, "free FMU state")) return ADC_ERROR;
    s->tag = 0;
    free(s);
    return ADC_OK;
}

/* a state object of m (again: a stale counted length may be counted anew, once) */
static void *adc_state_made(Instance *m, void *reuse, int again) {
    size_t body = adc_body_size(m);
    AdcState *s = NULL;
    AdcCodec io;
    if (reuse != NULL && adc_is_state(reuse) && ((AdcState *)reuse)->size == ADC_HEADER + body) s = reuse;
    else if (reuse != NULL && adc_is_state(reuse)) adc_state_release(m, reuse);
    if (s == NULL && (s = malloc(offsetof(AdcState, data) + ADC_HEADER + body)) == NULL)
        return adc_fail(m, ADC_ERROR, "out of memory for an FMU state of %zu bytes", body), NULL;
    s->tag = ADC_STATE_TAG;
    s->size = ADC_HEADER + body;
    memset(&io, 0, sizeof io);
    io.out = s->data + ADC_HEADER;
    io.size = body;
    io.ok = 1;
    adc_state_fields(&io, m);
    if (!io.ok || io.at != body) {  /* the counted length is stale: count every field, write again */
        adc_state_release(m, s);
        if (!again) return adc_fail(m, ADC_ERROR, "FMU state: %zu bytes written, %zu counted", io.at, body), NULL;
        m->body_fixed = 0;
        return adc_state_made(m, NULL, 0);
    }
    adc_header(s->data, body, 0);  /* the checksum: summed as the state is serialized */
    return s;
}

/* the instance's state into *state (an object of the same size there is reused) */
int adc_state_get(void *c, void **state, const char *call, const char *arg) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    void *s = m == NULL || adc_null(m, state, arg, call) ? NULL : adc_state_made(m, *state, 1);
    if (s != NULL) *state = s;
    return s != NULL ? ADC_OK : ADC_ERROR;
}

/* the instance replaced by a state's copy, only once all of it was read */
int adc_state_set(void *c, const void *state, const char *call) {
    Instance t, *m = adc_enter(c, ADC_MODE_ANY, call);
    const AdcState *s = state;
    if (m == NULL) return ADC_ERROR;
    if (!adc_state_object(m, state, "set FMU state") || !adc_state_read(m, s->data, s->size, &t, NULL))
        return ADC_ERROR;
    adc_free_values(m);
    ADC_LOCK();  /* the live list may change m->next_live meanwhile */
    t.next_live = m->next_live;
    t.body_fixed = m->body_fixed;
    *m = t;
    ADC_UNLOCK();
    m->dirty = 1;
    m->screen = 1;  /* the restored inputs are checked at the next step */
    return ADC_OK;
}

/* fmusim 0.0.39 passes the state itself where FMI 3.0 passes a pointer to it
 * (FMISaveFMUStateToFile: fmi3FreeFMUState(instance, FMUState)): lenient, such a state is
 * recognized by its tag and freed, instead of freeing whatever its first bytes are */
int adc_state_free(void *c, void **state, int lenient, const char *call, const char *arg) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    int status;
    if (m == NULL) return ADC_ERROR;
    if (lenient && state == NULL) return ADC_OK;
    if (lenient && adc_is_state(state)) return adc_state_release(m, state);
    if (adc_null(m, state, arg, call)) return ADC_ERROR;
    if ((status = adc_state_release(m, *state)) == ADC_OK) *state = NULL;
    return status;
}

/* the bytes a state serializes to */
int adc_state_size(void *c, const void *state, size_t *size, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    if (m == NULL || !adc_state_object(m, state, "serialized FMU state size")
        || adc_null(m, size, "size", "state size"))
        return ADC_ERROR;
    *size = ((const AdcState *)state)->size;
    return ADC_OK;
}

/* a state into the host's buffer: the body copied and summed in one pass, the sum into the copy's
   header */
int adc_state_serialize(void *c, const void *state, unsigned char *out, size_t size, const char *call) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    const AdcState *s = state;
    unsigned long long sum;
    if (m == NULL || !adc_state_object(m, state, "serialize FMU state")
        || adc_null(m, out, "serializedState", "serialize"))
        return ADC_ERROR;
    if (size < s->size)
        return adc_fail(m, ADC_ERROR, "serialized FMU state needs %zu bytes, got %zu", s->size, size);
    sum = adc_checksum_copy(s->data + ADC_HEADER, s->size - ADC_HEADER, out + ADC_HEADER);
    memcpy(out, s->data, ADC_HEADER);
    memcpy(out + 96, &sum, sizeof sum);
    return ADC_OK;
}

/* a host's bytes as an FMU state object: a header that fits, then the body copied and summed in
   one pass, and the copy's fields checked (the host's bytes are read once); NULL (logged) if not */
static void *adc_state_checked(Instance *m, const unsigned char *data, size_t size) {
    Instance t;
    AdcState *s = NULL;
    unsigned long long sum = 0;
    if (data != NULL && adc_header_refused(data, size, NULL) == NULL) {
        if ((s = malloc(offsetof(AdcState, data) + size)) == NULL)
            return adc_fail(m, ADC_ERROR, "out of memory for an FMU state of %zu bytes", size), NULL;
        memcpy(s->data, data, ADC_HEADER);
        sum = adc_checksum_copy(data + ADC_HEADER, size - ADC_HEADER, s->data + ADC_HEADER);
    }
    if (!adc_state_read(m, s != NULL ? s->data : data, size, &t, &sum)) {  /* every check, on a fresh instance */
        free(s);
        return NULL;
    }
    adc_unskip(&t);
    adc_free_values(&t);
    s->tag = ADC_STATE_TAG;
    s->size = size;
    return s;
}

/* a host's bytes into *state (a state object there is freed) */
int adc_state_deserialize(void *c, const unsigned char *data, size_t size, void **state, const char *call,
                          const char *arg) {
    Instance *m = adc_enter(c, ADC_MODE_ANY, call);
    void *s;
    if (m == NULL || adc_null(m, state, arg, call)) return ADC_ERROR;
    if ((s = adc_state_checked(m, data, size)) == NULL) return ADC_ERROR;
    if (adc_is_state(*state)) adc_state_release(m, *state);
    *state = s;
    return ADC_OK;
}
