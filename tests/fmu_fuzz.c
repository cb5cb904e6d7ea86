/* libFuzzer target of one standalone FMU's state path (FMI 2.0), compiled with the FMU's own
 * sources and -fsanitize=fuzzer,address,undefined by tests/test_standalone_abuse.py where clang
 * has libFuzzer (FMU_GUID defined on the command line; the seed corpus is a real state).
 * Each input is given to fmi2DeSerializeFMUstate as it is and with its header repaired (so the
 * mutations reach the body's field checks); a state accepted is set, stepped and read. */
#include <stdint.h>
#include <stdlib.h>
#include "fmi2Functions.h"
#include "fmu_state_repair.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static fmi2Component instance;

static void try_state(const unsigned char *data, size_t size) {
    fmi2FMUstate s = NULL;
    fmi2Real t, v;
    fmi2ValueReference vr;
    if (fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)data, size, &s) != fmi2OK) return;
    if (fmi2SetFMUstate(instance, s) == fmi2OK && fmi2GetRealStatus(instance, fmi2LastSuccessfulTime, &t) == fmi2OK) {
        fmi2DoStep(instance, t, 1e-3, fmi2True);
        for (vr = 0; vr < 64; vr++) fmi2GetReal(instance, &vr, 1, &v);
    }
    fmi2FreeFMUstate(instance, &s);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    unsigned char *copy;
    if (instance == NULL) {
        instance = fmi2Instantiate("fuzz", fmi2CoSimulation, FMU_GUID, NULL, &callbacks, fmi2False, fmi2False);
        if (instance == NULL || fmi2SetupExperiment(instance, fmi2False, 0, 0, fmi2False, 0)
            || fmi2EnterInitializationMode(instance) || fmi2ExitInitializationMode(instance))
            abort();
    }
    copy = malloc(size ? size : 1);
    memcpy(copy, data, size);
    try_state(copy, size);
    repair(copy, size);
    try_state(copy, size);
    free(copy);
    return 0;
}
