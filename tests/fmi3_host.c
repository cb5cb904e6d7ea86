/* A bare FMI 3.0 co-simulation host: drives one FMU library with reproducible inputs and prints
 * every output after every step as its IEEE 754 bits, so that two builds of one model (x86_64
 * and aarch64, the latter run under qemu-aarch64) compare bit for bit.
 *
 *   fmi3_host LIBRARY RESOURCES TOKEN STEPS H IN_VRS OUT_VRS
 *
 * IN_VRS and OUT_VRS: comma-separated value references of the Float64 inputs and outputs ("-"
 * for none). Input j at step k is a number in [-3, 3) from a 64-bit linear congruential
 * generator (integer arithmetic, an exact conversion and one IEEE multiplication: no libm, so
 * both hosts give the FMU the same bits). Output: one line per step, "k" then each output's
 * bits in hex. Exit 0, or 1 with a message on stderr when an FMI call fails.
 */
#include <dlfcn.h>
#include <inttypes.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef int fmi3Status; /* fmi3OK = 0, fmi3Warning = 1, ... */
typedef void *fmi3Instance;
typedef void (*fmi3LogMessageCallback)(void *, fmi3Status, const char *, const char *);
typedef fmi3Instance (*instantiate_f)(const char *, const char *, const char *, bool, bool, bool, bool,
                                      const uint32_t *, size_t, void *, fmi3LogMessageCallback, void *);
typedef fmi3Status (*enter_init_f)(fmi3Instance, bool, double, double, bool, double);
typedef fmi3Status (*instance_f)(fmi3Instance);
typedef fmi3Status (*float64_f)(fmi3Instance, const uint32_t *, size_t, double *, size_t);
typedef fmi3Status (*do_step_f)(fmi3Instance, double, double, bool, bool *, bool *, bool *, double *);
typedef void (*free_f)(fmi3Instance);

#define MAX_VRS 64

static void logger(void *env, fmi3Status status, const char *category, const char *message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", status, category ? category : "", message ? message : "");
}

static size_t parse_vrs(const char *text, uint32_t *vrs)
{
    size_t n = 0;
    if (strcmp(text, "-") == 0) return 0;
    for (const char *p = text; *p && n < MAX_VRS; n++) {
        char *end;
        vrs[n] = (uint32_t)strtoul(p, &end, 10);
        p = (*end == ',') ? end + 1 : end;
    }
    return n;
}

static void *symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "no %s in the library\n", name);
        exit(1);
    }
    return f;
}

#define CHECK(call, what) do { if ((call) > 1) { fprintf(stderr, "%s failed\n", what); return 1; } } while (0)

int main(int argc, char **argv)
{
    if (argc != 8) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCES TOKEN STEPS H IN_VRS OUT_VRS\n", argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 1;
    }
    long steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL);
    uint32_t in[MAX_VRS], out[MAX_VRS];
    size_t n_in = parse_vrs(argv[6], in), n_out = parse_vrs(argv[7], out);
    fmi3Instance c = ((instantiate_f)symbol(lib, "fmi3InstantiateCoSimulation"))(
        "m", argv[3], argv[2], false, false, false, false, NULL, 0, NULL, logger, NULL);
    if (c == NULL) {
        fprintf(stderr, "fmi3InstantiateCoSimulation returned NULL\n");
        return 1;
    }
    CHECK(((enter_init_f)symbol(lib, "fmi3EnterInitializationMode"))(c, false, 0.0, 0.0, false, 0.0), "enter init");
    CHECK(((instance_f)symbol(lib, "fmi3ExitInitializationMode"))(c), "exit init");
    float64_f set = (float64_f)symbol(lib, "fmi3SetFloat64"), get = (float64_f)symbol(lib, "fmi3GetFloat64");
    do_step_f do_step = (do_step_f)symbol(lib, "fmi3DoStep");
    uint64_t state = 88172645463325252ULL;
    double u[MAX_VRS], y[MAX_VRS];
    for (long k = 0; k < steps; k++) {
        for (size_t j = 0; j < n_in; j++) {
            state = state * 6364136223846793005ULL + 1442695040888963407ULL;
            u[j] = (double)(int64_t)((state >> 11) - (1ULL << 52)) * 0x1.8p-51; /* [-3, 3) */
        }
        if (n_in) CHECK(set(c, in, n_in, u, n_in), "fmi3SetFloat64");
        bool event = false, terminate = false, early = false;
        double last = 0.0;
        CHECK(do_step(c, (double)k * h, h, true, &event, &terminate, &early, &last), "fmi3DoStep");
        if (n_out) CHECK(get(c, out, n_out, y, n_out), "fmi3GetFloat64");
        printf("%ld", k);
        for (size_t j = 0; j < n_out; j++) {
            uint64_t bits;
            memcpy(&bits, &y[j], sizeof bits);
            printf(" %016" PRIx64, bits);
        }
        printf("\n");
    }
    ((instance_f)symbol(lib, "fmi3Terminate"))(c);
    ((free_f)symbol(lib, "fmi3FreeInstance"))(c);
    return 0;
}
