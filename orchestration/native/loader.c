/*
 * adcosim FMU loader (Linux): the FMU's binaries/linux64/<id>.so.
 *
 * pythonfmu 0.7's runtime library needs a Python interpreter in the process: its Py*
 * symbols are undefined and resolved from the global scope, and it calls
 * PyGILState_Ensure/Release around every FMI call. A Python host (fmpy) has all that; a C
 * host (FMI Library, Simulink, Dymola, libcosim) has none of it. This loader sits in front of
 * the runtime, which the FMU carries as binaries/linux64/<id>.pythonfmu.so:
 *
 * - At the first fmi2Instantiate it looks for a running interpreter (Py_IsInitialized in the
 *   global scope). If there is none it loads libpython RTLD_GLOBAL (so that the runtime and
 *   the extension modules Python loads later see its symbols), sets the interpreter's home
 *   and starts it, then releases the GIL. Paths default to the Python the FMU was built with
 *   (adcosim_loader_config.h, written by orchestration/build.py) and are overridden by
 *   ADCOSIM_LIBPYTHON and ADCOSIM_PYTHONHOME.
 * - Each host thread that calls in and has no Python thread state gets one, kept for the life
 *   of the thread (PyGILState_Ensure once, then the GIL is released): the runtime's own
 *   Ensure/Release pair then only takes and gives back the GIL. Threads of a Python host
 *   already have a state and are left alone.
 * - Every FMI 2.0 function is exported (hosts such as fmpy resolve all of them at load) and
 *   forwarded to the runtime; the Model Exchange ones, which the runtime lacks, return
 *   fmi2Error. finalizePythonInterpreter is forwarded too (orchestration/fmi.py calls it).
 * - When Python cannot be found or started, fmi2Instantiate reports why through the host's
 *   logger callback (whatever loggingOn says), naming the variable to set, and returns NULL.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#include "adcosim_loader_config.h" /* ADCOSIM_LIBPYTHON_DEFAULT, ADCOSIM_PYTHONHOME_DEFAULT, ADCOSIM_PYTHON_VERSION */

#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types (as in fmi2TypesPlatform.h / fmi2FunctionTypes.h) -------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK .. fmi2Pending */
typedef int fmi2Type;
typedef int fmi2StatusKind;
enum { fmi2OK = 0, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending };

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- Python C API, resolved at run time (no libpython at link time) ---------------------- */
static int (*py_IsInitialized)(void);
static void (*py_InitializeEx)(int);
static void *(*py_EvalSaveThread)(void);
static void *(*py_GILStateGetThisThreadState)(void);
static int (*py_GILStateEnsure)(void);
static void (*py_SetPythonHome)(const wchar_t *);
static wchar_t *(*py_DecodeLocale)(const char *, size_t *);

static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;
static void *runtime;          /* dlopen handle of <id>.pythonfmu.so */
static int python_ready;       /* an interpreter runs and the Python symbols are resolved */
static __thread int thread_ready; /* this thread has a Python thread state (ours or the host's) */

/* ---- the runtime's functions ------------------------------------------------------------- */
#define RUNTIME_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetDebugLogging) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) \
    X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) \
    X(fmi2GetStringStatus) X(finalizePythonInterpreter)

#define DECLARE_POINTER(name) static void *rt_##name;
RUNTIME_FUNCTIONS(DECLARE_POINTER)

static void report(const fmi2CallbackFunctions *cb, fmi2String instance, const char *message)
{
    if (cb != NULL && cb->logger != NULL)
        cb->logger(cb->componentEnvironment, instance, fmi2Error, "logStatusError", "%s", message);
    else
        fprintf(stderr, "adcosim FMU %s: %s\n", instance ? instance : "", message);
}

static void *python_symbol(void *lib, const char *name)
{
    return lib != NULL ? dlsym(lib, name) : dlsym(RTLD_DEFAULT, name);
}

static int is_directory(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

/* Start Python if the process has none; 0 on success, else a message in err. */
static int start_python(char *err, size_t n)
{
    void *lib = NULL;
    const char *libpython = getenv("ADCOSIM_LIBPYTHON");
    const char *home = getenv("ADCOSIM_PYTHONHOME");
    if (libpython == NULL || *libpython == '\0') libpython = ADCOSIM_LIBPYTHON_DEFAULT;
    if (home == NULL || *home == '\0') home = ADCOSIM_PYTHONHOME_DEFAULT;

    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") == NULL) {
        lib = dlopen(libpython, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) {
            snprintf(err, n, "cannot load Python %s (%s): set ADCOSIM_LIBPYTHON to the path of a "
                     "libpython%s shared library and ADCOSIM_PYTHONHOME to that Python's prefix "
                     "(sys.base_prefix); `adcosim host-env FMU` checks a host", ADCOSIM_PYTHON_VERSION,
                     dlerror(), ADCOSIM_PYTHON_VERSION);
            return -1;
        }
    }
    py_IsInitialized = (int (*)(void))python_symbol(lib, "Py_IsInitialized");
    py_InitializeEx = (void (*)(int))python_symbol(lib, "Py_InitializeEx");
    py_EvalSaveThread = (void *(*)(void))python_symbol(lib, "PyEval_SaveThread");
    py_GILStateGetThisThreadState = (void *(*)(void))python_symbol(lib, "PyGILState_GetThisThreadState");
    py_GILStateEnsure = (int (*)(void))python_symbol(lib, "PyGILState_Ensure");
    py_SetPythonHome = (void (*)(const wchar_t *))python_symbol(lib, "Py_SetPythonHome");
    py_DecodeLocale = (wchar_t * (*)(const char *, size_t *)) python_symbol(lib, "Py_DecodeLocale");
    if (!py_IsInitialized || !py_InitializeEx || !py_EvalSaveThread || !py_GILStateGetThisThreadState ||
        !py_GILStateEnsure) {
        snprintf(err, n, "%s is not a Python %s library (missing Py_InitializeEx or PyGILState_*): "
                 "set ADCOSIM_LIBPYTHON", libpython, ADCOSIM_PYTHON_VERSION);
        return -1;
    }
    if (!py_IsInitialized()) {
        char stdlib[PATH_MAX];
        snprintf(stdlib, sizeof stdlib, "%s/lib/python%s/lib-dynload", home, ADCOSIM_PYTHON_VERSION);
        if (!is_directory(stdlib)) {
            snprintf(err, n, "no Python %s standard library under %s (looked for %s): set "
                     "ADCOSIM_PYTHONHOME to the prefix (sys.base_prefix) of the Python whose "
                     "library ADCOSIM_LIBPYTHON names (%s)", ADCOSIM_PYTHON_VERSION, home, stdlib,
                     libpython);
            return -1;
        }
        if (py_SetPythonHome != NULL && py_DecodeLocale != NULL) {
            wchar_t *whome = py_DecodeLocale(home, NULL); /* kept: Python keeps the pointer */
            if (whome == NULL) {
                snprintf(err, n, "cannot decode the Python home %s: set ADCOSIM_PYTHONHOME", home);
                return -1;
            }
            py_SetPythonHome(whome);
        } else {
            setenv("PYTHONHOME", home, 1);
        }
        py_InitializeEx(0); /* 0: leave the host's signal handlers alone */
        if (!py_IsInitialized()) {
            snprintf(err, n, "Python %s (home %s) did not start: check ADCOSIM_PYTHONHOME",
                     libpython, home);
            return -1;
        }
        py_EvalSaveThread(); /* keep this thread's state, release the GIL */
        thread_ready = 1;
    }
    python_ready = 1;
    return 0;
}

/* Give this host thread a Python thread state of its own, kept until the thread ends. */
static void attach_thread(void)
{
    if (python_ready && py_GILStateGetThisThreadState() == NULL) {
        py_GILStateEnsure(); /* never released: the state outlives the runtime's Ensure/Release */
        py_EvalSaveThread();
    }
    thread_ready = 1;
}

static inline void enter(void)
{
    if (__builtin_expect(!thread_ready, 0)) attach_thread();
}

/* Load <dir>/<stem>.pythonfmu.so next to this library; 0 on success. */
static int load_runtime(char *err, size_t n)
{
    Dl_info info;
    char self[PATH_MAX], path[PATH_MAX + 32];
    if (dladdr((void *)&load_runtime, &info) == 0 || info.dli_fname == NULL ||
        realpath(info.dli_fname, self) == NULL) {
        snprintf(err, n, "cannot find the path of the FMU's own library");
        return -1;
    }
    size_t len = strlen(self);
    if (len > 3 && strcmp(self + len - 3, ".so") == 0) self[len - 3] = '\0';
    snprintf(path, sizeof path, "%s.pythonfmu.so", self);
    runtime = dlopen(path, RTLD_LAZY | RTLD_LOCAL);
    if (runtime == NULL) {
        snprintf(err, n, "cannot load pythonfmu's runtime %s: %s", path, dlerror());
        return -1;
    }
#define RESOLVE(name) rt_##name = dlsym(runtime, #name);
    RUNTIME_FUNCTIONS(RESOLVE)
    if (rt_fmi2Instantiate == NULL) {
        snprintf(err, n, "%s has no fmi2Instantiate", path);
        return -1;
    }
    return 0;
}

/* ---- exported FMI 2.0 functions --------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *cb,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[2 * PATH_MAX + 512];
    int failed = 0;
    pthread_mutex_lock(&start_lock);
    if (!python_ready) failed = start_python(err, sizeof err);
    if (!failed && runtime == NULL) failed = load_runtime(err, sizeof err);
    pthread_mutex_unlock(&start_lock);
    if (failed) {
        report(cb, instanceName, err);
        return NULL;
    }
    enter();
    return ((fmi2Component(*)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                              fmi2Boolean, fmi2Boolean))rt_fmi2Instantiate)(
        instanceName, fmuType, guid, resources, cb, visible, loggingOn);
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (rt_fmi2FreeInstance == NULL || c == NULL) return;
    enter();
    ((void (*)(fmi2Component))rt_fmi2FreeInstance)(c);
}

EXPORT void finalizePythonInterpreter(void)
{
    if (rt_finalizePythonInterpreter == NULL) return;
    enter();
    ((void (*)(void))rt_finalizePythonInterpreter)();
}

/* A forwarder: enter, then call the runtime (fmi2Error if it lacks the function). */
#define FORWARD(name, params, args)                                              \
    EXPORT fmi2Status name params                                                \
    {                                                                            \
        if (__builtin_expect(rt_##name == NULL, 0)) return fmi2Error;            \
        enter();                                                                 \
        return ((fmi2Status(*) params)rt_##name)args;                            \
    }

FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop),
        (c, tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size), (c, s, bytes, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s), (c, bytes, size, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                       size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                      const fmi2Real v[]), (c, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       fmi2Real v[]), (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior), (c, t, h, noPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (c, s, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v), (c, s, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v), (c, s, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v), (c, s, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v), (c, s, v))

/* Model Exchange: not provided by pythonfmu (the FMUs are co-simulation only). */
#define NOT_PROVIDED(name, params) \
    EXPORT fmi2Status name params { return fmi2Error; }
NOT_PROVIDED(fmi2EnterEventMode, (fmi2Component c))
NOT_PROVIDED(fmi2NewDiscreteStates, (fmi2Component c, void *eventInfo))
NOT_PROVIDED(fmi2EnterContinuousTimeMode, (fmi2Component c))
NOT_PROVIDED(fmi2CompletedIntegratorStep, (fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term))
NOT_PROVIDED(fmi2SetTime, (fmi2Component c, fmi2Real t))
NOT_PROVIDED(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t n))
NOT_PROVIDED(fmi2GetDerivatives, (fmi2Component c, fmi2Real dx[], size_t n))
NOT_PROVIDED(fmi2GetEventIndicators, (fmi2Component c, fmi2Real z[], size_t n))
NOT_PROVIDED(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t n))
NOT_PROVIDED(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real x[], size_t n))
