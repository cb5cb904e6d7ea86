/* The instance core of a standalone FMU (adcosim_runtime.c, written once) and its two users:
 *
 * - the model part (model.c, generated from the Python model by
 *   orchestration/standalone/generate.py): the kernels and tables declared at the end;
 * - the two FMI layers (fmi2_layer.c, fmi3_layer.c, written once): thin mappings of the
 *   FMI 2.0 and FMI 3.0 calls onto the core functions declared here (adc_new ... adc_state_*),
 *   which check each call's mode (ADC_MODE_*) and arguments: what both layers do is here.
 *
 * The shape of the Modelica Reference FMUs (src/cosimulation.c under src/fmi2Functions.c and
 * src/fmi3Functions.c). Nothing here depends on an FMI header: the core knows no FMI version.
 * adcosim_config.h (generated) gives the sizes. */
#ifndef ADCOSIM_MODEL_H
#define ADCOSIM_MODEL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include "adcosim_config.h"
#include "adcosim_line.h"

enum { ADC_OK = 0, ADC_DISCARD = 1, ADC_ERROR = 2 };

/* The modes of an instance (the call-state machine of both layers, one bit each). */
enum {
    ADC_MODE_INSTANTIATED = 1,
    ADC_MODE_INITIALIZATION = 2,
    ADC_MODE_STEP = 4,
    ADC_MODE_TERMINATED = 8,
    ADC_MODE_ERROR = 16,
    ADC_MODE_ANY = 31
};

/* A layer's logger: status is ADC_OK, ADC_DISCARD or ADC_ERROR; message is plain text. */
typedef void (*AdcLogger)(void *env, const char *instance, int status, const char *category, const char *message);

/* A plant's stepping: the grid fixed at the first step and the delay history on it
 * (fmu_src/stepping.py SteppedPlant, fmu_src/delay.py DelayHistory). */
typedef struct {
    double t0, h, steps, window, max_step;
    double tail;                   /* a final step that ended off the grid (s), else 0 */
    double hs;                     /* the step of the sub-step being taken (h, or the tail) */
    int grid, internal;
    long size, newest;
    double *hist;                  /* size * ADC_NSTATE values, slot k % size */
    double initial[ADC_NSTATE];
} AdcPlant;

/* A transport delay's channels (fmu_src/delay.py DelayLine, fmu_src/transport_delay.py
 * TransportDelayBank): the grid fixed at the first step, one ring buffer per channel. */
#ifndef ADC_NLINES
#define ADC_NLINES 1
#endif
typedef struct {
    int grid, ended;                /* ended: a final step shorter than the grid's has run */
    double start, step;
    double tau[ADC_NLINES], max_delay[ADC_NLINES], initial[ADC_NLINES];
    int has_initial[ADC_NLINES];
    AdcLine line[ADC_NLINES];       /* adcosim_line.h: the one delay line of adcosim's C */
} AdcDelay;

/* a libm result of the outputs kept for the step at the same point (generated code: a law's
   outputs and its adaptation often call the same function on the same values, e.g. sin(q2)),
   keyed by its arguments bit for bit, so it is right whatever the host did in between */
typedef struct {
    double a, b, r;
    int ok;
} AdcMemo;

typedef struct Instance {
    AdcLogger logger;
    void *log_env;
    struct Instance *next_live;            /* the core's list of live instances */
    char *name;
    int logging_on, mode, initialized, built, dirty, variant;
    int has_h;
    int screen;                            /* a Real input may be non-finite: the next step checks each */
    size_t body_fixed;                     /* a state body's bytes but texts and blocks (0: not yet known) */
    double t_base, h;
    long long n;
    double *r; int *iv; char **s;          /* every variable by value reference */
    double *built_r; int *built_iv; char **built_s;  /* the parameters of the last build */
    double c[ADC_NCONST];                  /* constants derived from the parameters */
    double st[ADC_NSTATE];                 /* the core state */
    AdcMemo memo[ADC_NMEMO];               /* libm results of the outputs for the step (not state) */
    AdcPlant p;
    AdcDelay d;
} Instance;

/* the same double, bit for bit (0.0 is not -0.0; a NaN is never the same): the bits compared as
   one integer (x == y but for zeros' signs and NaNs), and x not a NaN */
static inline int adc_same(double x, double y) {
    unsigned long long a, b;
    memcpy(&a, &x, sizeof a);
    memcpy(&b, &y, sizeof b);
    return a == b && x == x;
}

/* r = f(a[, b]), kept in k for the step (generated outputs) */
static inline double adc_memo_put(AdcMemo *k, double a, double b, double r) {
    k->a = a;
    k->b = b;
    k->r = r;
    k->ok = 1;
    return r;
}

/* k holds f(a[, b]) (generated step) */
static inline int adc_memo_has(const AdcMemo *k, double a, double b) {
    return k->ok && adc_same(k->a, a) && adc_same(k->b, b);
}

/* ---- the model part (generated) ---- */
typedef int (*AdcBuild)(Instance *m);
typedef int (*AdcOutputs)(Instance *m, double t);
typedef int (*AdcStep)(Instance *m, double t, double h_or_k);

extern const char *const ADC_MODEL_IDENTIFIER;
extern const char *const ADC_GUID;
extern const int ADC_NVR;
extern const char ADC_TYPE[];
extern const signed char ADC_CAUSALITY[];   /* 0 parameter, 1 input, 2 output */
extern const unsigned short ADC_ACCESS[];   /* ADC_ACCESS_BIT(type, causality) of each variable */
extern const double ADC_REAL_START[];
extern const int ADC_INT_START[];
extern const char *const ADC_STRING_START[];
extern const char *const ADC_NAME[];
extern const int ADC_NSTRINGS;
extern const int ADC_STRING_VRS[];
extern const int ADC_NVARIANTS;
extern const int ADC_NKERNELS;              /* entries of ADC_OUTPUTS and ADC_STEP */
extern const int ADC_NINPUTS;               /* the Real inputs' value references, in order */
extern const int ADC_INPUT_VRS[];
extern const int ADC_NOUTPUTS;              /* the outputs' value references, in order */
extern const int ADC_OUTPUT_VRS[];
extern const char *const ADC_VARIANT_STRINGS[];
extern const AdcBuild ADC_BUILD[];
extern const AdcOutputs ADC_OUTPUTS[];
extern const AdcStep ADC_STEP[];

/* ---- the core, for the model part ---- */
int adc_fail(Instance *m, int status, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
double adc_pymod(double a, double b);
double adc_ulp(double x);

/* ---- the core, for the layers ----
 * What both FMI layers do is here, once: a layer's function is one call of these with the host's
 * instance handle c and the layer's name of the call (for the log line of a refused call). Each
 * enters c (adc_enter: legal in its modes, else ADC_ERROR and one log line), checks the arguments,
 * does the work and moves the mode on; it returns ADC_OK, ADC_DISCARD or ADC_ERROR. */
Instance *adc_new(const char *name, const char *token, AdcLogger logger, const void *env, size_t env_size,
                  int logging_on);     /* env: env_size bytes copied, the logger's env while the instance lives */
void adc_free(void *c);                /* not a live instance (freed already): ignored */
int adc_allowed(Instance *m, int modes, const char *call);  /* 0 (and one log line) if not */
const char *adc_mode_name(int mode);
int adc_set_logging(void *c, int on, const char *call);
int adc_setup(void *c, double start, int enter, const char *call);  /* enter: and into initialization mode */
int adc_move(void *c, int modes, int next, const char *call);      /* legal in modes: into mode next (0: stays) */
int adc_exit_initialization(void *c, const char *call);
int adc_reset(void *c, const char *call);
int adc_do_step(Instance *m, double t, double h);  /* entered by the layer (FMI 3.0 checks its out-arguments) */
double adc_time(const Instance *m);
/* value references vr[i] - offset (a layer whose value reference 0 is not a model variable) */
int adc_get_int(Instance *m, const unsigned int vr[], size_t n, int value[], unsigned int offset);
int adc_set_int(Instance *m, const unsigned int vr[], size_t n, const int value[], unsigned int offset);
int adc_get_string(Instance *m, const unsigned int vr[], size_t n, const char *value[], unsigned int offset);
int adc_set_string(Instance *m, const unsigned int vr[], size_t n, const char *const value[], unsigned int offset);
int adc_no_variables(Instance *m, const unsigned int vr[], size_t n, const char *call);
int adc_scalars(Instance *m, size_t n, size_t nvalues, const char *call);  /* 1 if n == nvalues, else 0 (logged) */
int adc_null(Instance *m, const void *p, const char *what, const char *call);  /* 1 if NULL (logged) */

/* FMU states, in every mode: an opaque object holding one serialized state (header, checksum,
 * body); arg: the layer's name of the state argument. lenient (FMI 3.0 free): a NULL pointer frees
 * nothing, and a state passed itself instead of a pointer to it is recognized by its tag */
int adc_state_get(void *c, void **state, const char *call, const char *arg);
int adc_state_set(void *c, const void *state, const char *call);
int adc_state_free(void *c, void **state, int lenient, const char *call, const char *arg);
int adc_state_size(void *c, const void *state, size_t *size, const char *call);
int adc_state_serialize(void *c, const void *state, unsigned char *out, size_t size, const char *call);
int adc_state_deserialize(void *c, const unsigned char *data, size_t size, void **state, const char *call,
                          const char *arg);

/* A layer's six FMU-state functions, alike in FMI 2.0 and 3.0 but for their names and types: each
 * layer expands this once (it has no FMI header here, only the layer's names). STATUS and MAP: the
 * layer's status type and its mapping of the core's; INST, STATE, BYTE: its instance, state and byte
 * types; ARG: its name of the state argument; LENIENT: its free's (adc_state_free); then its names
 * of get, set, free, serialized size, serialize and deserialize. */
#define ADC_STATE_FUNCTIONS(STATUS, MAP, INST, STATE, BYTE, ARG, LENIENT, GET, SET, FREE, SIZE, SERIALIZE, \
                            DESERIALIZE)                                                                 \
    STATUS GET(INST c, STATE *state) { return MAP(adc_state_get(c, state, #GET, ARG)); }                  \
    STATUS SET(INST c, STATE state) { return MAP(adc_state_set(c, state, #SET)); }                        \
    STATUS FREE(INST c, STATE *state) { return MAP(adc_state_free(c, state, LENIENT, #FREE, ARG)); }      \
    STATUS SIZE(INST c, STATE state, size_t *size) { return MAP(adc_state_size(c, state, size, #SIZE)); } \
    STATUS SERIALIZE(INST c, STATE state, BYTE out[], size_t size) {                                      \
        return MAP(adc_state_serialize(c, state, (unsigned char *)out, size, #SERIALIZE));                \
    }                                                                                                     \
    STATUS DESERIALIZE(INST c, const BYTE data[], size_t size, STATE *state) {                            \
        return MAP(adc_state_deserialize(c, (const unsigned char *)data, size, state, #DESERIALIZE, ARG)); \
    }

/* ---- the Real values, inline in the layers (the hot calls of a host's loop) ---- */
int adc_refresh_outputs(Instance *m);
int adc_refuse_vrs(Instance *m, const unsigned int vr[], size_t n, const void *values, char type, int set,
                   unsigned int offset);  /* one log line for the first bad argument; ADC_ERROR */

/* ADC_ACCESS[vr]: one bit, 1 << (3 * type + causality), type 0 Real, 1 Integer, 2 String, causality
 * 0 parameter, 1 input, 2 output: a call's whole rule for a value reference is one AND */
#define ADC_ACCESS_BIT(type, causality) (1u << (3 * (type) + (causality)))
static inline unsigned int adc_access_mask(const Instance *m, char type, int set) {
    unsigned int shift = type == 'R' ? 0u : (type == 'I' ? 3u : 6u);
    unsigned int causalities = set ? (m->initialized ? 2u : 3u) : 7u;  /* set: inputs (parameters before init) */
    return causalities << shift;
}

/* the OR of the access bits of every vr[i] - offset if the values are given and each is a variable
 * of the type (writable: set), else 0; 1 << 9 for none (n == 0). Every ADC_ACCESS entry is one
 * bit (generate.py), so each vr[i]'s bit is in the mask exactly when the OR of them all is: the
 * loop only checks the range and ORs (the hot loop of every get and set), one test after it */
static inline unsigned int adc_vrs_access(const Instance *m, const unsigned int vr[], size_t n, const void *values,
                                          char type, int set, unsigned int offset) {
    const unsigned int mask = adc_access_mask(m, type, set), nvr = (unsigned int)ADC_NVR;
    const unsigned short *access = ADC_ACCESS;
    const unsigned int *p = vr, *end;
    unsigned int seen = 1u << 9;
    if (n - 1 >= PTRDIFF_MAX / sizeof *vr)  /* none; or more than any array has (refused, and */
        return n == 0 ? seen : 0;           /* adc_refuse_vrs names the first bad one): one test */
    if (vr == NULL || values == NULL) return 0;
    end = vr + n;
#if defined(__GNUC__)
    __asm__("" : "+r"(access));  /* the table's address in a register: GCC would remake it in the loop */
#endif
    do {
        unsigned int v = *p - offset;  /* *p < offset wraps to above any ADC_NVR */
        if (!(v < nvr && *p >= offset)) return 0;
        seen |= access[v];
    } while (++p != end);
    return (seen & ~mask & 0x1ffu) ? 0 : seen;
}

static inline int adc_vrs_ok(const Instance *m, const unsigned int vr[], size_t n, const void *values, char type,
                             int set, unsigned int offset) {
    return adc_vrs_access(m, vr, n, values, type, set, offset) != 0;
}

/* outputs computed when read after a change (the Python shell's rule) */
static inline int adc_get_real(Instance *m, const unsigned int vr[], size_t n, double value[], unsigned int offset) {
    size_t i;
    unsigned int seen = adc_vrs_access(m, vr, n, value, 'R', 0, offset);
    if (!seen) return adc_refuse_vrs(m, vr, n, value, 'R', 0, offset);
    if (m->dirty && (seen & ADC_ACCESS_BIT(0, 2)) && adc_refresh_outputs(m) != ADC_OK) return ADC_ERROR;
    for (i = 0; i < n; i++) value[i] = m->r[vr[i] - offset];
    return ADC_OK;
}

static inline int adc_set_real(Instance *m, const unsigned int vr[], size_t n, const double value[],
                               unsigned int offset) {
    size_t i;
    double sum = 0.0;  /* finite: every value is (a NaN or an infinity makes it non-finite) */
    if (!adc_vrs_ok(m, vr, n, value, 'R', 1, offset)) return adc_refuse_vrs(m, vr, n, value, 'R', 1, offset);
    for (i = 0; i < n; i++) sum += (m->r[vr[i] - offset] = value[i]);
    if (!isfinite(sum)) m->screen = 1;  /* overflowing finite values too: the step then finds them fine */
    m->dirty = 1;
    return ADC_OK;
}

/* ---- a layer's get and set, inline (the hot calls of a host's loop) ---- */

/* which get and set is legal in which mode, in both layers (values may be read before
   initialization, as in the Python build) */
#define ADC_MODES_GET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP | ADC_MODE_TERMINATED | ADC_MODE_ERROR)
#define ADC_MODES_SET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP)

/* the instance c if the call is legal in its mode, else NULL (logged unless c is NULL) */
static inline Instance *adc_enter(void *c, int modes, const char *call) {
    Instance *m = c;
    if (m != NULL && (m->mode & modes)) return m;  /* the legal call, without a call */
    if (m != NULL) adc_allowed(m, modes, call);
    return NULL;
}

/* adc_get_real where value reference 0 is the instance's time (a layer with an offset: FMI 3.0's
   independent variable): one call of the core per value when vr 0 is asked for */
static inline int adc_get_real_time(Instance *m, const unsigned int vr[], size_t n, double value[],
                                    unsigned int offset, const char *call) {
    size_t i;
    if (n == 0) return ADC_OK;
    if (adc_null(m, vr, "valueReferences", call) || adc_null(m, value, "values", call)) return ADC_ERROR;
    for (i = 0; i < n; i++)
        if (vr[i] == 0) break;
    if (i == n) return adc_get_real(m, vr, n, value, offset);
    for (i = 0; i < n; i++) {
        if (vr[i] == 0) value[i] = adc_time(m);
        else if (adc_get_real(m, &vr[i], 1, &value[i], offset) != ADC_OK) return ADC_ERROR;
    }
    return ADC_OK;
}

/* every get and set of both layers: of type 'R' (Real, Float64), 'I' (Integer, Int32), 'S' (String)
   or 0 (a type the model has no variable of); nvalues values for n value references (each variable
   is a scalar), the model's value reference vr[i] - offset; values are only read when set. Written
   for a type and direction known where it is called, so the compiler keeps one branch of it. */
static inline int adc_values(void *c, char type, int set, const unsigned int vr[], size_t n, void *values,
                             size_t nvalues, unsigned int offset, const char *call) {
    Instance *m = adc_enter(c, set ? ADC_MODES_SET : ADC_MODES_GET, call);
    if (m == NULL || (n != nvalues && !adc_scalars(m, n, nvalues, call))) return ADC_ERROR;
    switch (type) {
    case 'R':
        if (set) return adc_set_real(m, vr, n, values, offset);
        return offset ? adc_get_real_time(m, vr, n, values, offset, call) : adc_get_real(m, vr, n, values, offset);
    case 'I':
        return set ? adc_set_int(m, vr, n, values, offset) : adc_get_int(m, vr, n, values, offset);
    case 'S':
        return set ? adc_set_string(m, vr, n, values, offset) : adc_get_string(m, vr, n, values, offset);
    default:
        return adc_no_variables(m, vr, n, call);
    }
}

#if ADC_PLANT
/* DelayHistory.locate, inline in model.c: a delayed state is read at every stage of every step
   (called there, it cost a call and the copy of every component; only the ones used are read) */
static inline void adc_locate(Instance *m, double t, double *p, double *q, double *f) {
    /* DelayHistory.locate: the stored points around t and the fraction between them */
    AdcPlant *a = &m->p;
    double x = (t - a->t0) / a->h;
    const double *pk, *qk;
    long k, slot;
    int j;
    if (x <= 0.0) {
        for (j = 0; j < ADC_NSTATE; j++) p[j] = q[j] = a->initial[j];
        *f = 0.0;
        return;
    }
    if (!(x < (double)a->newest)) {  /* also NaN: the newest point */
        const double *last = a->hist + (a->newest % a->size) * ADC_NSTATE;
        for (j = 0; j < ADC_NSTATE; j++) p[j] = q[j] = last[j];
        *f = 0.0;
        return;
    }
    k = (long)x;
    slot = k % a->size;  /* k >= 0: the next point's slot without a second division */
    pk = a->hist + slot * ADC_NSTATE;
    qk = a->hist + (slot + 1 == a->size ? 0 : slot + 1) * ADC_NSTATE;
    for (j = 0; j < ADC_NSTATE; j++) { p[j] = pk[j]; q[j] = qk[j]; }
    *f = x - (double)k;
}
#endif

#endif
