/* A hostile FMI host for one standalone FMU, compiled together with the FMU's sources/ C files
 * (tests/test_standalone_abuse.py builds it with AddressSanitizer and UndefinedBehaviorSanitizer,
 * no recovery: any memory error or undefined behaviour ends the process with an error).
 *
 *   fmu_abuse GUID INPUTS OUTPUTS RANDOM SEED      (INPUTS, OUTPUTS: FMI 2.0 value references "0,1,...")
 *
 * 1. legal calls: a state saved and restored before initialization; initialize, step with
 *    inputs, save a state, go on, restore, the same numbers;
 * 2. illegal calls (wrong mode, NULL pointers, bad steps, a freed instance freed again, a
 *    non-finite input): each returns an error (or a discard for the input) with exactly one log
 *    line naming the call, and the instance goes on after a restored state;
 * 3. the state path, deterministically: every truncation and every single-byte damage of a real
 *    serialized state (all refused), truncations with a repaired header (refused: the reader
 *    must stop at the body's end), damages with a repaired checksum (refused or stepped), and
 *    RANDOM random blobs (pure noise, a valid header over noise, a real state with bytes
 *    changed); then the real state restored gives the original continuation bit for bit.
 *
 * ABUSE_FMI3=1 drives the FMI 3.0 layer (value references shifted by 1, time at 0).
 * Prints "ok <counts>" and exits 0; a failed expectation prints "FAIL ..." and exits 1. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_state_repair.h"
#if ABUSE_FMI3
#include "fmi3Functions.h"
#define VR_SHIFT 1u
#else
#include "fmi2Functions.h"
#define VR_SHIFT 0u
#endif

#define H 1e-3
#define MAXV 64

static int n_logged;
static char last_log[4096];
static unsigned vr_in[MAXV], vr_out[MAXV];
static int n_in, n_out;

static void fail(const char *what, const char *detail) {
    printf("FAIL %s: %s (last log: %s)\n", what, detail, last_log);
    exit(1);
}

static void expect(int ok, const char *what) { if (!ok) fail(what, "unexpected result"); }

static unsigned long long rng_state;
static unsigned long long rng(void) {  /* xorshift64: the same blobs on every run */
    rng_state ^= rng_state << 13; rng_state ^= rng_state >> 7; rng_state ^= rng_state << 17;
    return rng_state;
}

/* ---- the one FMI version's calls, behind one small interface ---- */
#if ABUSE_FMI3
typedef fmi3Instance Fmu;
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category;
    n_logged++;
    snprintf(last_log, sizeof last_log, "%s", message);
}
static Fmu h_new(const char *guid) {
    return fmi3InstantiateCoSimulation("abuse", guid, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                       NULL, logger, NULL);
}
static int h_init(Fmu c) {
    if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK) return 3;
    return fmi3ExitInitializationMode(c);
}
static int h_step(Fmu c, double t, double h) {
    fmi3Boolean a, b, e; fmi3Float64 last;
    return fmi3DoStep(c, t, h, fmi3True, &a, &b, &e, &last);
}
static int h_set(Fmu c, unsigned vr, double v) { vr += VR_SHIFT; return fmi3SetFloat64(c, &vr, 1, &v, 1); }
static int h_get(Fmu c, unsigned vr, double *v) { vr += VR_SHIFT; return fmi3GetFloat64(c, &vr, 1, v, 1); }
static int h_save(Fmu c, unsigned char **blob, size_t *n) {
    fmi3FMUState s = NULL;
    int status = fmi3GetFMUState(c, &s);
    if (status != fmi3OK || fmi3SerializedFMUStateSize(c, s, n) != fmi3OK) return 3;
    *blob = malloc(*n);
    status = fmi3SerializeFMUState(c, s, *blob, *n);
    fmi3FreeFMUState(c, &s);
    return status;
}
static int h_load(Fmu c, const unsigned char *blob, size_t n) {
    fmi3FMUState s = NULL;
    int status = fmi3DeserializeFMUState(c, blob, n, &s);
    if (status != fmi3OK) return status;
    status = fmi3SetFMUState(c, s);
    fmi3FreeFMUState(c, &s);
    return status;
}
static int h_terminate(Fmu c) { return fmi3Terminate(c); }
static void h_free(Fmu c) { fmi3FreeInstance(c); }
#define OK fmi3OK
#define DISCARD fmi3Discard
#define ERR fmi3Error
static void illegal_version(Fmu c) {
    size_t *none = NULL;
    fmi3FMUState s = NULL;
    unsigned vr = 0;
    double v;
    expect(fmi3GetFMUState(c, &s) == fmi3OK, "fmi3GetFMUState");
    n_logged = 0;
    expect(fmi3SerializedFMUStateSize(c, s, none) == fmi3Error && n_logged == 1, "fmi3SerializedFMUStateSize(NULL)");
    n_logged = 0;
    expect(fmi3GetFloat64(c, NULL, 1, &v, 1) == fmi3Error && n_logged == 1, "fmi3GetFloat64(NULL)");
    n_logged = 0;
    expect(fmi3GetFloat64(c, &vr, 1, &v, 2) == fmi3Error && n_logged == 1, "fmi3GetFloat64 nValues");
    expect(fmi3GetFloat64(c, &vr, 1, &v, 1) == fmi3OK && v == 60 * H, "time at value reference 0");
    n_logged = 0;
    expect(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3Error && n_logged == 1
           && strstr(last_log, "fmi3EnterInitializationMode") && strstr(last_log, "step mode"),
           "fmi3EnterInitializationMode in step mode");
    fmi3FreeFMUState(c, &s);
}
#else
typedef fmi2Component Fmu;
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    n_logged++;
    snprintf(last_log, sizeof last_log, "%s", message);
}
static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static Fmu h_new(const char *guid) {
    return fmi2Instantiate("abuse", fmi2CoSimulation, guid, NULL, &callbacks, fmi2False, fmi2False);
}
static int h_init(Fmu c) {
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 3;
    if (fmi2EnterInitializationMode(c) != fmi2OK) return 3;
    return fmi2ExitInitializationMode(c);
}
static int h_step(Fmu c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); }
static int h_set(Fmu c, unsigned vr, double v) { return fmi2SetReal(c, &vr, 1, &v); }
static int h_get(Fmu c, unsigned vr, double *v) { return fmi2GetReal(c, &vr, 1, v); }
static int h_save(Fmu c, unsigned char **blob, size_t *n) {
    fmi2FMUstate s = NULL;
    int status = fmi2GetFMUstate(c, &s);
    if (status != fmi2OK || fmi2SerializedFMUstateSize(c, s, n) != fmi2OK) return 3;
    *blob = malloc(*n);
    status = fmi2SerializeFMUstate(c, s, (fmi2Byte *)*blob, *n);
    fmi2FreeFMUstate(c, &s);
    return status;
}
static int h_load(Fmu c, const unsigned char *blob, size_t n) {
    fmi2FMUstate s = NULL;
    int status = fmi2DeSerializeFMUstate(c, (const fmi2Byte *)blob, n, &s);
    if (status != fmi2OK) return status;
    status = fmi2SetFMUstate(c, s);
    fmi2FreeFMUstate(c, &s);
    return status;
}
static int h_terminate(Fmu c) { return fmi2Terminate(c); }
static void h_free(Fmu c) { fmi2FreeInstance(c); }
#define OK fmi2OK
#define DISCARD fmi2Discard
#define ERR fmi2Error
static void illegal_version(Fmu c) {
    size_t *none = NULL;
    fmi2FMUstate s = NULL;
    double v;
    unsigned char fake[16] = {0};
    expect(fmi2GetFMUstate(c, &s) == fmi2OK, "fmi2GetFMUstate");
    n_logged = 0;
    expect(fmi2SerializedFMUstateSize(c, s, none) == fmi2Error && n_logged == 1, "fmi2SerializedFMUstateSize(NULL)");
    n_logged = 0;
    expect(fmi2GetReal(c, NULL, 1, &v) == fmi2Error && n_logged == 1, "fmi2GetReal(NULL)");
    n_logged = 0;
    expect(fmi2SetFMUstate(c, fake) == fmi2Error && n_logged == 1, "fmi2SetFMUstate(not a state)");
    n_logged = 0;
    expect(fmi2CancelStep(c) == fmi2Error && n_logged == 1 && strstr(last_log, "fmi2CancelStep"), "fmi2CancelStep");
    n_logged = 0;
    expect(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2Error && n_logged == 1
           && strstr(last_log, "fmi2SetupExperiment") && strstr(last_log, "step mode"), "fmi2SetupExperiment in step mode");
    fmi2FreeFMUstate(c, &s);
}
#endif

/* ---- one run of the model: inputs from a fixed signal, outputs recorded ---- */
static void drive(Fmu c, int k0, int steps, double *out) {
    int k, i;
    for (k = k0; k < k0 + steps; k++) {
        for (i = 0; i < n_in; i++) expect(h_set(c, vr_in[i], 0.3 * sin(0.7 * k * H + i)) == OK, "set input");
        for (i = 0; i < n_out; i++) expect(h_get(c, vr_out[i], &out[(k - k0) * n_out + i]) == OK, "get output");
        expect(h_step(c, k * H, H) == OK, "step");
    }
}

static int parse_list(const char *text, unsigned *vr) {
    int n = 0;
    while (*text && n < MAXV) {
        vr[n++] = (unsigned)strtoul(text, (char **)&text, 10);
        if (*text == ',') text++;
    }
    return n;
}

static int accepted, refused;

/* a blob: refused (error) or a state that steps without harm; the good state is restored after */
static void try_blob(Fmu c, const unsigned char *bytes, size_t n, int must_refuse, const char *what) {
    unsigned char *blob = malloc(n ? n : 1);  /* exactly n bytes: a read past them is an ASan error */
    int status, k, i;
    double v;
    memcpy(blob, bytes, n);
    status = h_load(c, blob, n);
    free(blob);
    if (status != OK) {
        expect(status == ERR, what);
        refused++;
        return;
    }
    if (must_refuse) fail(what, "a damaged state was accepted");
    accepted++;
    for (k = 0; k < 3; k++) {
        for (i = 0; i < n_out; i++) h_get(c, vr_out[i], &v);
        status = h_step(c, 0.06 + k * H, H);
        if (status != OK) break;
    }
}

static void fuzz_states(Fmu c, unsigned char *good, size_t n, long random) {
    unsigned char *b = malloc(2 * n + HEADER + 64);
    size_t i, len;
    long r;
    for (i = 0; i < n; i++) try_blob(c, good, i, 1, "truncated state");
    for (i = 0; i < n; i++) {
        memcpy(b, good, n);
        b[i] ^= (unsigned char)(1u << (i % 8));
        try_blob(c, b, n, 1, "damaged state");
    }
    for (i = HEADER; i < n; i += (i < HEADER + 2048 ? 1 : 61)) {  /* cut, the header repaired: the body ends early */
        memcpy(b, good, i);
        repair(b, i);
        try_blob(c, b, i, 1, "truncated state, header repaired");
    }
    for (i = HEADER; i < n; i += (i < HEADER + 2048 ? 1 : 97)) {  /* past the checksum */
        memcpy(b, good, n);
        b[i] ^= 0xA5;
        repair(b, n);
        try_blob(c, b, n, 0, "damaged state, checksum repaired");
    }
    for (r = 0; r < random; r++) {
        int kind = (int)(r % 3);
        len = kind == 2 ? n : (size_t)(rng() % (2 * n + 1));
        if (kind == 1 && len < HEADER) len = HEADER + len;
        for (i = 0; i < len; i++) b[i] = (unsigned char)rng();
        if (kind == 1) memcpy(b, good, HEADER);
        if (kind == 2) {
            int j, changes = 1 + (int)(rng() % 8);
            memcpy(b, good, n);
            for (j = 0; j < changes; j++) b[HEADER + rng() % (n - HEADER)] = (unsigned char)rng();
        }
        if (kind) repair(b, len);
        try_blob(c, b, len, 0, "random blob");
    }
    free(b);
}

int main(int argc, char **argv) {
    Fmu c;
    double *ref, *again;
    unsigned char *good;
    size_t n;
    int steps = 20, status;
    long random;
    if (argc != 6) { fprintf(stderr, "usage: %s GUID INPUTS OUTPUTS RANDOM SEED\n", argv[0]); return 2; }
    n_in = parse_list(argv[2], vr_in);
    n_out = parse_list(argv[3], vr_out);
    random = atol(argv[4]);
    rng_state = (unsigned long long)atoll(argv[5]) | 1u;
    ref = calloc((size_t)(60 * (n_out + 1)), sizeof(double));
    again = calloc((size_t)(60 * (n_out + 1)), sizeof(double));

    /* illegal before initialization */
    expect(h_new("{not this build}") == NULL, "instantiate with another GUID");
    c = h_new(argv[1]);
    expect(c != NULL, "instantiate");
    n_logged = 0;
    expect(h_step(c, 0.0, H) == ERR && n_logged == 1 && strstr(last_log, "DoStep") && strstr(last_log, "instantiated"),
           "step before initialization");
    n_logged = 0;
    expect(h_terminate(c) == ERR && n_logged == 1 && strstr(last_log, "Terminate"), "terminate before initialization");
    {   /* a state before the first build (a String parameter's built copy not there yet) */
        unsigned char *early;
        size_t n_early;
        expect(h_save(c, &early, &n_early) == OK, "save a state before initialization");
        expect(h_load(c, early, n_early) == OK, "restore a state before initialization");
        free(early);
    }
    expect(h_init(c) == OK, "initialize");

    /* legal: save, go on, restore, the same numbers */
    drive(c, 0, 60, ref);
    expect(h_save(c, &good, &n) == OK, "save the state");
    drive(c, 60, steps, ref);
    expect(h_load(c, good, n) == OK, "restore the state");
    drive(c, 60, steps, again);
    expect(memcmp(ref, again, sizeof(double) * (size_t)(steps * n_out)) == 0, "the restored state steps as before");

    /* bad steps: an error each (the instance then in error mode), recovered by a state */
    {
        double bad[] = {0.0, -H, NAN, INFINITY};
        int i;
        for (i = 0; i < 4; i++) {
            expect(h_load(c, good, n) == OK, "restore");
            n_logged = 0;
            expect(h_step(c, 0.06, bad[i]) == ERR && n_logged == 1, "a step not > 0 and finite");
            n_logged = 0;
            expect(h_step(c, 0.06, H) == ERR && n_logged == 1 && strstr(last_log, "error"), "a step in error mode");
        }
        expect(h_load(c, good, n) == OK, "restore");
        n_logged = 0;
        expect(h_step(c, 5.0, H) == ERR && n_logged == 1, "a point that is not the instance's time");
        if (n_in > 0) {
            expect(h_load(c, good, n) == OK, "restore");
            expect(h_set(c, vr_in[n_in - 1], NAN) == OK, "set NaN");
            n_logged = 0;
            expect(h_step(c, 0.06, H) == DISCARD && n_logged == 1 && strstr(last_log, "not finite"), "a NaN input");
            expect(h_set(c, vr_in[n_in - 1], 0.0) == OK && h_step(c, 0.06, H) == OK, "a finite input again");
        }
        expect(h_load(c, good, n) == OK, "restore");
        status = h_step(c, 0.06, 1e300);  /* a plant cannot: discarded; the others may take it */
        expect(status == OK || status == DISCARD || status == ERR, "a huge step");
        expect(h_load(c, good, n) == OK, "restore");
        illegal_version(c);
    }

    /* the state path */
    fuzz_states(c, good, n, random);
    expect(h_load(c, good, n) == OK, "restore after the fuzz");
    drive(c, 60, steps, again);
    expect(memcmp(ref, again, sizeof(double) * (size_t)(steps * n_out)) == 0, "the fuzz harmed the instance");

    /* after terminate, and freed twice */
    expect(h_terminate(c) == OK, "terminate");
    n_logged = 0;
    expect(h_step(c, 0.08, H) == ERR && n_logged == 1 && strstr(last_log, "terminated"), "step after terminate");
    n_logged = 0;
    expect(h_terminate(c) == ERR && n_logged == 1, "terminate twice");
    h_free(c);
    h_free(c);  /* the second is ignored: the pointer is not a live instance */
    free(good); free(ref); free(again);
    printf("ok state %zu bytes, %d refused, %d accepted\n", n, refused, accepted);
    return 0;
}
