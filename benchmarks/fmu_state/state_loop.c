/* One FMU state round trip, timed: fmi2GetFMUstate, fmi2SerializedFMUstateSize,
 * fmi2SerializeFMUstate, fmi2DeSerializeFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate x2, on a
 * standalone FMU's library after 200 steps of 1 ms (its history and buffers filled).
 *
 *   state_loop LIBRARY GUID ROUNDS    prints: <bytes> <seconds per round trip> */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name)

int main(int argc, char **argv) {
    void *lib = argc == 4 ? dlopen(argv[1], RTLD_NOW | RTLD_LOCAL) : NULL;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2FMUstate s = NULL, t = NULL;
    struct timespec a, b;
    size_t n = 0;
    char *blob;
    long rounds, k;
    if (lib == NULL) { fprintf(stderr, "usage: state_loop LIBRARY GUID ROUNDS\n"); return 2; }
    rounds = atol(argv[3]);
    {
        LOAD(fmi2Instantiate); LOAD(fmi2SetupExperiment); LOAD(fmi2EnterInitializationMode);
        LOAD(fmi2ExitInitializationMode); LOAD(fmi2DoStep); LOAD(fmi2GetFMUstate); LOAD(fmi2SetFMUstate);
        LOAD(fmi2FreeFMUstate); LOAD(fmi2SerializedFMUstateSize); LOAD(fmi2SerializeFMUstate);
        LOAD(fmi2DeSerializeFMUstate);
        c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (c == NULL || fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) || fmi2EnterInitializationMode(c)
            || fmi2ExitInitializationMode(c)) return 1;
        for (k = 0; k < 200; k++) if (fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True)) return 1;
        if (fmi2GetFMUstate(c, &s) || fmi2SerializedFMUstateSize(c, s, &n)) return 1;
        blob = malloc(n);
        fmi2FreeFMUstate(c, &s);
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (k = 0; k < rounds; k++) {
            s = NULL; t = NULL;
            if (fmi2GetFMUstate(c, &s) || fmi2SerializedFMUstateSize(c, s, &n) || fmi2SerializeFMUstate(c, s, blob, n)
                || fmi2DeSerializeFMUstate(c, blob, n, &t) || fmi2SetFMUstate(c, t)) return 1;
            fmi2FreeFMUstate(c, &s);
            fmi2FreeFMUstate(c, &t);
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
    }
    printf("%zu %.9g\n", n, ((b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec)) / (double)rounds);
    return 0;
}
