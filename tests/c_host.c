/*
 * A minimal FMI 2.0 co-simulation host, as Simulink, Dymola or FMI Library do it: dlopen each
 * FMU's binary RTLD_LOCAL (no preload), instantiate, and run a fixed-step Gauss-Seidel loop.
 * Used by tests/test_c_host.py and benchmarks/bench_fmi_call.py.
 *
 *   c_host loop STEP STOP OUT.csv WIRING  NAME=ID:DIR:GUID ...
 *     FMUs are stepped in the order given. WIRING is a file of lines
 *     "dst_index dst_vr src_index src_vr" (inputs set from the source's current output right
 *     before the destination steps: Gauss-Seidel); "record index vr name" lines choose the
 *     CSV columns (time first, then one per record, %.17g).
 *   c_host bench ID:DIR:GUID VR N
 *     N calls each of fmi2GetReal(VR) and fmi2DoStep(h = 1e-3), prints
 *     "getreal_ns=<per call> dostep_ns=<per call>".
 *   c_host instantiate ID:DIR:GUID
 *     fmi2Instantiate only (loggingOn = 0): prints the logger's messages, exits 1 on NULL.
 *
 * DIR is the extracted FMU directory; the binary is DIR/binaries/linux64/ID.so.
 *
 * Cross-compiled with MinGW-w64 (_WIN32) it is the Windows host of tests/test_standalone_hosts.py:
 * LoadLibraryA of DIR/binaries/win64/ID.dll, run under Wine. A DIR starting with '/' is taken
 * on Wine's drive Z: (the Unix root).
 */
#define _GNU_SOURCE
#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef void (*fmi2CallbackLogger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*SetupExperiment)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*Simple)(fmi2Component);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, int);
typedef void (*FreeInstance)(fmi2Component);

#ifdef _WIN32
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static const char *library_error(void)
{
    static char message[64];
    snprintf(message, sizeof message, "LoadLibraryA failed, error %lu", (unsigned long)GetLastError());
    return message;
}
#define PLATFORM_DIR "win64"
#define LIBRARY_SUFFIX ".dll"
#define DRIVE "Z:"
#else
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static const char *library_error(void) { return dlerror(); }
#define PLATFORM_DIR "linux64"
#define LIBRARY_SUFFIX ".so"
#define DRIVE ""
#endif

typedef struct {
    char name[64];
    Library lib;
    fmi2Component c;
    Instantiate instantiate;
    SetupExperiment setup;
    Simple enter_init, exit_init, terminate;
    GetReal get_real;
    SetReal set_real;
    DoStep do_step;
    FreeInstance free_instance;
} Fmu;

static void logger(void *env, const char *instance, fmi2Status status, const char *category, const char *message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", instance ? instance : "", status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *symbol(Library lib, const char *name)
{
    void *f = library_symbol(lib, name);
    if (f == NULL) {
        fprintf(stderr, "missing %s\n", name);
        exit(3);
    }
    return f;
}

static void check(fmi2Status s, const char *what, const Fmu *f)
{
    if (s > 1) {
        fprintf(stderr, "%s of %s returned %d\n", what, f->name, s);
        exit(4);
    }
}

/* spec "NAME=ID:DIR:GUID" (NAME= optional) */
static void open_fmu(Fmu *f, const char *spec, int logging)
{
    char buf[4096], path[4200], uri[4200];
    strncpy(buf, spec, sizeof buf - 1);
    buf[sizeof buf - 1] = '\0';
    char *s = buf, *eq = strchr(buf, '=');
    if (eq != NULL) {
        *eq = '\0';
        strncpy(f->name, buf, sizeof f->name - 1);
        s = eq + 1;
    }
    char *id = strtok(s, ":"), *dir = strtok(NULL, ":"), *guid = strtok(NULL, ":");
    if (id == NULL || dir == NULL || guid == NULL) {
        fprintf(stderr, "bad FMU spec %s\n", spec);
        exit(2);
    }
    if (eq == NULL) strncpy(f->name, id, sizeof f->name - 1);
    const char *drive = dir[0] == '/' ? DRIVE : "";
    snprintf(path, sizeof path, "%s%s/binaries/" PLATFORM_DIR "/%s" LIBRARY_SUFFIX, drive, dir, id);
    f->lib = open_library(path);
    if (f->lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", library_error());
        exit(5);
    }
    f->instantiate = (Instantiate)symbol(f->lib, "fmi2Instantiate");
    f->setup = (SetupExperiment)symbol(f->lib, "fmi2SetupExperiment");
    f->enter_init = (Simple)symbol(f->lib, "fmi2EnterInitializationMode");
    f->exit_init = (Simple)symbol(f->lib, "fmi2ExitInitializationMode");
    f->terminate = (Simple)symbol(f->lib, "fmi2Terminate");
    f->get_real = (GetReal)symbol(f->lib, "fmi2GetReal");
    f->set_real = (SetReal)symbol(f->lib, "fmi2SetReal");
    f->do_step = (DoStep)symbol(f->lib, "fmi2DoStep");
    f->free_instance = (FreeInstance)symbol(f->lib, "fmi2FreeInstance");
    snprintf(uri, sizeof uri, "file://%s%s%s/resources", drive[0] ? "/" : "", drive, dir);
    f->c = f->instantiate(f->name, 1, guid, uri, &callbacks, 0, logging);
    if (f->c == NULL) {
        fprintf(stderr, "fmi2Instantiate of %s returned NULL\n", f->name);
        exit(1);
    }
}

static double now(void)
{
#ifdef _WIN32
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
#endif
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define MAX_FMUS 16
#define MAX_LINKS 256

int main(int argc, char **argv)
{
    if (argc >= 3 && strcmp(argv[1], "instantiate") == 0) {
        Fmu f = {0};
        open_fmu(&f, argv[2], 0);
        printf("instantiated\n");
        return 0;
    }
    if (argc == 5 && strcmp(argv[1], "bench") == 0) {
        Fmu f = {0};
        open_fmu(&f, argv[2], 0);
        fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[3]);
        long n = atol(argv[4]);
        double v, t0, t1, t2;
        check(f.setup(f.c, 0, 0.0, 0.0, 0, 0.0), "setup", &f);
        check(f.enter_init(f.c), "enter", &f);
        check(f.exit_init(f.c), "exit", &f);
        t0 = now();
        for (long i = 0; i < n; i++) check(f.get_real(f.c, &vr, 1, &v), "get", &f);
        t1 = now();
        for (long i = 0; i < n; i++) check(f.do_step(f.c, i * 1e-3, 1e-3, 1), "step", &f);
        t2 = now();
        printf("getreal_ns=%.1f dostep_ns=%.1f\n", (t1 - t0) / n * 1e9, (t2 - t1) / n * 1e9);
        return 0;
    }
    if (argc < 7 || strcmp(argv[1], "loop") != 0) {
        fprintf(stderr, "usage: c_host loop STEP STOP OUT.csv WIRING FMU... | bench FMU VR N | instantiate FMU\n");
        return 2;
    }
    double h = atof(argv[2]), stop = atof(argv[3]);
    int n = argc - 6;
    if (n > MAX_FMUS) return 2;
    Fmu fmus[MAX_FMUS] = {{{0}}};
    for (int i = 0; i < n; i++) open_fmu(&fmus[i], argv[6 + i], 0);

    int links[MAX_LINKS][4], nlinks = 0, recs[MAX_LINKS][2], nrecs = 0;
    char names[MAX_LINKS][64];
    FILE *w = fopen(argv[5], "r");
    char line[512];
    if (w == NULL) return 2;
    while (fgets(line, sizeof line, w)) {
        int a, b, c, d;
        char nm[64];
        if (sscanf(line, "record %d %d %63s", &a, &b, nm) == 3 && nrecs < MAX_LINKS) {
            recs[nrecs][0] = a, recs[nrecs][1] = b;
            strcpy(names[nrecs++], nm);
        } else if (sscanf(line, "%d %d %d %d", &a, &b, &c, &d) == 4 && nlinks < MAX_LINKS) {
            links[nlinks][0] = a, links[nlinks][1] = b, links[nlinks][2] = c, links[nlinks][3] = d;
            nlinks++;
        }
    }
    fclose(w);

    FILE *out = fopen(argv[4], "w");
    if (out == NULL) return 2;
    fprintf(out, "time");
    for (int r = 0; r < nrecs; r++) fprintf(out, ",%s", names[r]);
    fputc('\n', out);

    for (int i = 0; i < n; i++) {
        check(fmus[i].setup(fmus[i].c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment", &fmus[i]);
        check(fmus[i].enter_init(fmus[i].c), "fmi2EnterInitializationMode", &fmus[i]);
    }
    /* no values are exchanged in initialization mode: the first point's pass does it */
    for (int i = 0; i < n; i++) check(fmus[i].exit_init(fmus[i].c), "fmi2ExitInitializationMode", &fmus[i]);

    long steps = (long)(stop / h + 0.5);
    for (long s = 0;; s++) {
        double t = s * h;
        /* Gauss-Seidel: each FMU's inputs from the current outputs, then its step */
        for (int i = 0; i < n; i++) {
            for (int k = 0; k < nlinks; k++) {
                if (links[k][0] != i) continue;
                double v;
                fmi2ValueReference src = (fmi2ValueReference)links[k][3], dst = (fmi2ValueReference)links[k][1];
                check(fmus[links[k][2]].get_real(fmus[links[k][2]].c, &src, 1, &v), "fmi2GetReal", &fmus[links[k][2]]);
                check(fmus[i].set_real(fmus[i].c, &dst, 1, &v), "fmi2SetReal", &fmus[i]);
            }
        }
        /* record at t, after the inputs are consistent */
        fprintf(out, "%.17g", t);
        for (int r = 0; r < nrecs; r++) {
            double v;
            fmi2ValueReference vr = (fmi2ValueReference)recs[r][1];
            check(fmus[recs[r][0]].get_real(fmus[recs[r][0]].c, &vr, 1, &v), "fmi2GetReal", &fmus[recs[r][0]]);
            fprintf(out, ",%.17g", v);
        }
        fputc('\n', out);
        if (s == steps) break;
        for (int i = 0; i < n; i++) check(fmus[i].do_step(fmus[i].c, t, h, 1), "fmi2DoStep", &fmus[i]);
    }
    fclose(out);
    for (int i = 0; i < n; i++) {
        check(fmus[i].terminate(fmus[i].c), "fmi2Terminate", &fmus[i]);
        fmus[i].free_instance(fmus[i].c);
    }
    return 0;
}
