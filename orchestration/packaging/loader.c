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
 *   fmi2Error. finalizePythonInterpreter is forwarded too (orchestration/cosim/fmi.py calls it).
 * - When the last instance of the process is freed, the loader calls the runtime's
 *   finalizePythonInterpreter itself. pythonfmu 0.7 otherwise resets its interpreter state
 *   only from a library destructor at exit, after the C++ static destructors freed it: a use
 *   after free that aborts the host now and then ("corrupted double-linked list"), in any
 *   host, a plain fmpy process included (orchestration/cosim/pythonfmu_runtime.py). The reset
 *   is safe at any time: a later fmi2Instantiate makes a new state.
 * - When Python cannot be found or started, fmi2Instantiate reports why through the host's
 *   logger callback (whatever loggingOn says), naming the variable to set, and returns NULL.
 * - The hot calls (fmi2GetReal, fmi2SetReal, fmi2DoStep) of an adcosim slave skip the
 *   runtime: the loader calls the slave's _get_real/_set_real/_do_step itself (one vectorcall,
 *   value-reference tuples cached per instance, no format strings, the log queue looked at
 *   by its length). Everything else goes to the runtime. See "The fast path" below.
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

typedef struct _object PyObject;
typedef long py_ssize;
static void (*py_GILStateRelease)(int);
static PyObject *(*py_CallOneArg)(PyObject *, PyObject *);
static PyObject *(*py_Vectorcall)(PyObject *, PyObject *const *, size_t, PyObject *);
static void (*py_DecRef)(PyObject *);
static void (*py_IncRef)(PyObject *);
static PyObject *(*py_TupleNew)(py_ssize);
static int (*py_TupleSetItem)(PyObject *, py_ssize, PyObject *);
static PyObject *(*py_ListNew)(py_ssize);
static int (*py_ListSetItem)(PyObject *, py_ssize, PyObject *);
static PyObject *(*py_ListGetItem)(PyObject *, py_ssize);
static py_ssize (*py_ListSize)(PyObject *);
static int (*py_ListSetSlice)(PyObject *, py_ssize, py_ssize, PyObject *);
static PyObject *(*py_FloatFromDouble)(double);
static double (*py_FloatAsDouble)(PyObject *);
static PyObject *(*py_LongFromUnsignedLong)(unsigned long);
static long (*py_LongAsLong)(PyObject *);
static int (*py_IsTrue)(PyObject *);
static PyObject *(*py_GetAttrString)(PyObject *, const char *);
static int (*py_SetAttrString)(PyObject *, const char *, PyObject *);
static PyObject *(*py_ImportAddModule)(const char *);
static PyObject *(*py_DictNew)(void);
static PyObject *(*py_DictGetItemWithError)(PyObject *, PyObject *);
static int (*py_DictDelItem)(PyObject *, PyObject *);
static unsigned long (*py_ThreadIdent)(void);
static PyObject *(*py_ErrOccurred)(void);
static void (*py_ErrFetch)(PyObject **, PyObject **, PyObject **);
static void (*py_ErrClear)(void);
static PyObject *(*py_ObjectRepr)(PyObject *);
static const char *(*py_UnicodeAsUTF8)(PyObject *);
static PyObject *py_None;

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

/* The Python functions the fast path calls; fast_ready stays 0 if one is missing (then every
 * call goes to the runtime, as without this loader). */
static int fast_ready;

static void resolve_fast_path(void *lib)
{
#define PY(var, name) var = (__typeof__(var))python_symbol(lib, name); ok = ok && var != NULL;
    int ok = 1;
    PY(py_GILStateRelease, "PyGILState_Release") PY(py_CallOneArg, "PyObject_CallOneArg")
    PY(py_Vectorcall, "PyObject_Vectorcall") PY(py_DecRef, "Py_DecRef") PY(py_IncRef, "Py_IncRef")
    PY(py_TupleNew, "PyTuple_New") PY(py_TupleSetItem, "PyTuple_SetItem") PY(py_ListNew, "PyList_New")
    PY(py_ListSetItem, "PyList_SetItem") PY(py_ListGetItem, "PyList_GetItem") PY(py_ListSize, "PyList_Size")
    PY(py_ListSetSlice, "PyList_SetSlice") PY(py_FloatFromDouble, "PyFloat_FromDouble")
    PY(py_FloatAsDouble, "PyFloat_AsDouble") PY(py_LongFromUnsignedLong, "PyLong_FromUnsignedLong")
    PY(py_LongAsLong, "PyLong_AsLong") PY(py_IsTrue, "PyObject_IsTrue")
    PY(py_GetAttrString, "PyObject_GetAttrString") PY(py_SetAttrString, "PyObject_SetAttrString")
    PY(py_ImportAddModule, "PyImport_AddModule") PY(py_DictNew, "PyDict_New")
    PY(py_DictGetItemWithError, "PyDict_GetItemWithError") PY(py_DictDelItem, "PyDict_DelItem")
    PY(py_ThreadIdent, "PyThread_get_thread_ident") PY(py_ErrOccurred, "PyErr_Occurred")
    PY(py_ErrFetch, "PyErr_Fetch") PY(py_ErrClear, "PyErr_Clear") PY(py_ObjectRepr, "PyObject_Repr")
    PY(py_UnicodeAsUTF8, "PyUnicode_AsUTF8") PY(py_None, "_Py_NoneStruct")
#undef PY
    fast_ready = ok && getenv("ADCOSIM_NO_FAST_PATH") == NULL;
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
    resolve_fast_path(lib);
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

/* ---- the fast path ------------------------------------------------------------------------
 *
 * The component handed to the host is an Instance wrapping the runtime's. For an adcosim
 * slave (fmu_shell.slave.AdcosimSlave) it also holds the Python slave itself: its __init__
 * leaves itself in the dict `constructed` of the module `_adcosim_loader` (which the loader
 * creates), under the id of the thread constructing it, and the loader takes it from there
 * right after the runtime's fmi2Instantiate (and fmi2Reset, which constructs a new one) in
 * the same thread. fmi2GetReal/SetReal/DoStep then call the slave's _get_real, _set_real and
 * _do_step directly, with what pythonfmu's runtime does around them: a Python exception
 * becomes fmi2Fatal with the runtime's message, a false do_step fmi2Discard (and the
 * fmi2LastSuccessfulTime / fmi2Terminated status answers), and the slave's log queue goes to
 * the host's logger under the same loggingOn / categories rule, after each call. A slave that
 * is not an adcosim slave (nothing left in `constructed`) is served by the runtime alone. */

#define VR_SLOTS 4 /* value-reference groups cached per instance: a master reads/writes a few */

typedef struct {
    size_t n;
    fmi2ValueReference *vr;
    PyObject *tuple;
} VrSlot;

typedef struct {
    fmi2Component inner; /* the runtime's instance */
    PyObject *slave, *get_real, *set_real, *do_step, *queue; /* NULL: no fast path */
    fmi2CallbackFunctions callbacks;
    char *name;
    int logging;
    size_t n_categories;
    char **categories;
    double last_successful_time;
    int terminated;
    VrSlot slots[VR_SLOTS];
    int next_slot;
} Instance;

static PyObject *constructed; /* _adcosim_loader.constructed: thread id -> slave being built */

#define INNER(c) (((Instance *)(c))->inner)

static void clear_python(Instance *in)
{
    PyObject **refs[] = {&in->slave, &in->get_real, &in->set_real, &in->do_step, &in->queue};
    for (size_t i = 0; i < sizeof refs / sizeof *refs; i++)
        if (*refs[i] != NULL) { py_DecRef(*refs[i]); *refs[i] = NULL; }
    for (int i = 0; i < VR_SLOTS; i++) {
        if (in->slots[i].tuple != NULL) py_DecRef(in->slots[i].tuple);
        free(in->slots[i].vr);
        in->slots[i] = (VrSlot){0, NULL, NULL};
    }
}

/* The key of this thread in `constructed` (a new reference), creating the dict once. GIL held. */
static PyObject *construction_key(void)
{
    if (constructed == NULL) {
        PyObject *module = py_ImportAddModule("_adcosim_loader"); /* borrowed; shared by all loaders */
        if (module == NULL) return NULL;
        constructed = py_GetAttrString(module, "constructed");
        if (constructed == NULL) {
            py_ErrClear();
            constructed = py_DictNew();
            if (constructed == NULL || py_SetAttrString(module, "constructed", constructed) != 0) {
                py_ErrClear();
                return NULL;
            }
        }
    }
    return py_LongFromUnsignedLong(py_ThreadIdent());
}

/* Forget what a slave of this thread left (before the runtime constructs one). GIL held. */
static void forget_constructed(void)
{
    PyObject *key = construction_key();
    if (key == NULL) { py_ErrClear(); return; }
    if (py_DictGetItemWithError(constructed, key) != NULL) py_DictDelItem(constructed, key);
    py_ErrClear();
    py_DecRef(key);
}

/* Take the slave this thread's runtime call just constructed, and its methods. GIL held. */
static void adopt_constructed(Instance *in)
{
    clear_python(in);
    PyObject *key = construction_key();
    if (key == NULL) { py_ErrClear(); return; }
    PyObject *slave = py_DictGetItemWithError(constructed, key); /* borrowed */
    if (slave != NULL) {
        py_IncRef(slave);
        in->slave = slave;
        in->get_real = py_GetAttrString(slave, "_get_real");
        in->set_real = py_GetAttrString(slave, "_set_real");
        in->do_step = py_GetAttrString(slave, "_do_step");
        in->queue = py_GetAttrString(slave, "log_queue");
        py_DictDelItem(constructed, key);
    }
    py_ErrClear();
    py_DecRef(key);
    if (!in->get_real || !in->set_real || !in->do_step || !in->queue) clear_python(in);
}

/* With loggingOn, the host's categories (all when it set none); without, a message of status
 * Discard or worse still goes: it is the reason of the status the host gets (the Reference
 * FMUs log errors whatever loggingOn says), and a host that only reads its logger sees it. */
static int category_enabled(const Instance *in, fmi2Status status, const char *category)
{
    if (!in->logging) return status >= fmi2Discard;
    if (in->n_categories == 0) return 1;
    for (size_t i = 0; i < in->n_categories; i++)
        if (strcmp(in->categories[i], category ? category : "") == 0) return 1;
    return 0;
}

/* The message goes as the format string with every % doubled, not as "%s" and an argument:
 * loggers written with ctypes (Python hosts) get the format only and print it as is. */
static void host_log(const Instance *in, fmi2Status status, const char *category, const char *message)
{
    if (in->callbacks.logger == NULL || !category_enabled(in, status, category)) return;
    if (strchr(message, '%') == NULL) {
        in->callbacks.logger(in->callbacks.componentEnvironment, in->name, status, category, message);
        return;
    }
    size_t n = strlen(message);
    char *escaped = malloc(2 * n + 1);
    if (escaped == NULL) return;
    char *out = escaped;
    for (const char *p = message; *p; p++) {
        if (*p == '%') *out++ = '%';
        *out++ = *p;
    }
    *out = '\0';
    in->callbacks.logger(in->callbacks.componentEnvironment, in->name, status, category, escaped);
    free(escaped);
}

/* Send the slave's queued messages to the host and empty the queue. GIL held. */
static void drain_log(Instance *in)
{
    py_ssize n = py_ListSize(in->queue);
    if (n <= 0) {
        if (n < 0) py_ErrClear();
        return;
    }
    for (py_ssize i = 0; i < n; i++) {
        PyObject *message = py_ListGetItem(in->queue, i); /* borrowed */
        PyObject *text = message ? py_GetAttrString(message, "msg") : NULL;
        PyObject *category = message ? py_GetAttrString(message, "category") : NULL;
        PyObject *status = message ? py_GetAttrString(message, "status") : NULL;
        const char *ctext = text ? py_UnicodeAsUTF8(text) : NULL;
        const char *ccategory = category && category != py_None ? py_UnicodeAsUTF8(category) : NULL;
        long cstatus = status ? py_LongAsLong(status) : fmi2Error;
        py_ErrClear();
        host_log(in, (fmi2Status)cstatus, ccategory, ctext ? ctext : "");
        if (text) py_DecRef(text);
        if (category) py_DecRef(category);
        if (status) py_DecRef(status);
    }
    py_ListSetSlice(in->queue, 0, n, NULL);
    py_ErrClear();
}

/* The Python exception in flight as pythonfmu's runtime reports it: fmi2Fatal. GIL held. */
static fmi2Status raised(Instance *in, const char *where)
{
    PyObject *type = NULL, *value = NULL, *traceback = NULL;
    py_ErrFetch(&type, &value, &traceback);
    PyObject *repr = value ? py_ObjectRepr(value) : NULL;
    const char *text = repr ? py_UnicodeAsUTF8(repr) : NULL;
    py_ErrClear();
    char message[4096];
    snprintf(message, sizeof message, "Fatal py exception encountered: %s\n%s", where,
             text ? text : "unknown error");
    drain_log(in); /* what the slave logged before raising comes first */
    host_log(in, fmi2Fatal, NULL, message);
    if (repr) py_DecRef(repr);
    if (type) py_DecRef(type);
    if (value) py_DecRef(value);
    if (traceback) py_DecRef(traceback);
    return fmi2Fatal;
}

/* The tuple of the value references vr[0..n-1] (borrowed; cached per instance). GIL held. */
static PyObject *vr_tuple(Instance *in, const fmi2ValueReference *vr, size_t n)
{
    for (int i = 0; i < VR_SLOTS; i++) {
        VrSlot *slot = &in->slots[i];
        if (slot->tuple != NULL && slot->n == n && memcmp(slot->vr, vr, n * sizeof *vr) == 0)
            return slot->tuple;
    }
    PyObject *tuple = py_TupleNew((py_ssize)n);
    fmi2ValueReference *copy = malloc(n ? n * sizeof *vr : 1);
    if (tuple == NULL || copy == NULL) {
        if (tuple) py_DecRef(tuple);
        free(copy);
        return NULL;
    }
    for (size_t i = 0; i < n; i++) {
        PyObject *item = py_LongFromUnsignedLong(vr[i]);
        if (item == NULL || py_TupleSetItem(tuple, (py_ssize)i, item) != 0) {
            py_DecRef(tuple);
            free(copy);
            return NULL;
        }
    }
    memcpy(copy, vr, n * sizeof *vr);
    VrSlot *slot = &in->slots[in->next_slot];
    in->next_slot = (in->next_slot + 1) % VR_SLOTS;
    if (slot->tuple != NULL) py_DecRef(slot->tuple);
    free(slot->vr);
    *slot = (VrSlot){n, copy, tuple};
    return tuple;
}

static char *copy_string(const char *text)
{
    return text ? strdup(text) : NULL;
}

static void set_categories(Instance *in, size_t n, const fmi2String categories[])
{
    for (size_t i = 0; i < in->n_categories; i++) free(in->categories[i]);
    free(in->categories);
    in->categories = NULL;
    in->n_categories = 0;
    if (n == 0 || categories == NULL) return;
    in->categories = calloc(n, sizeof *in->categories);
    if (in->categories == NULL) return;
    for (size_t i = 0; i < n; i++) in->categories[i] = copy_string(categories[i] ? categories[i] : "");
    in->n_categories = n;
}

/* ---- exported FMI 2.0 functions --------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

typedef fmi2Component (*instantiate_f)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);

/* Instances alive in the process (of this FMU's runtime). */
static long live_instances;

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
    Instance *in = calloc(1, sizeof *in);
    if (in == NULL) {
        report(cb, instanceName, "out of memory");
        return NULL;
    }
    if (cb != NULL) in->callbacks = *cb;
    in->name = copy_string(instanceName ? instanceName : "");
    in->logging = loggingOn != 0;
    in->last_successful_time = __builtin_nan("");
    enter();
    if (fast_ready) {
        int gil = py_GILStateEnsure();
        forget_constructed();
        py_GILStateRelease(gil);
    }
    in->inner = ((instantiate_f)rt_fmi2Instantiate)(instanceName, fmuType, guid, resources, cb, visible,
                                                     loggingOn);
    if (in->inner == NULL) {
        free(in->name);
        free(in);
        return NULL;
    }
    if (fast_ready) {
        int gil = py_GILStateEnsure();
        adopt_constructed(in);
        py_GILStateRelease(gil);
    }
    __atomic_add_fetch(&live_instances, 1, __ATOMIC_ACQ_REL);
    return in;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (c == NULL) return;
    Instance *in = c;
    enter();
    if (rt_fmi2FreeInstance != NULL) ((void (*)(fmi2Component))rt_fmi2FreeInstance)(in->inner);
    if (fast_ready) {
        int gil = py_GILStateEnsure();
        clear_python(in);
        py_GILStateRelease(gil);
    }
    set_categories(in, 0, NULL);
    free(in->name);
    free(in);
    if (__atomic_sub_fetch(&live_instances, 1, __ATOMIC_ACQ_REL) == 0 && rt_finalizePythonInterpreter != NULL)
        ((void (*)(void))rt_finalizePythonInterpreter)(); /* the last instance: see the top of the file */
}

EXPORT void finalizePythonInterpreter(void)
{
    if (rt_finalizePythonInterpreter == NULL) return;
    enter();
    ((void (*)(void))rt_finalizePythonInterpreter)();
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    if (__builtin_expect(c == NULL || rt_fmi2GetReal == NULL, 0)) return fmi2Error;
    Instance *in = c;
    enter();
    if (in->get_real == NULL)
        return ((fmi2Status(*)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *))rt_fmi2GetReal)(
            in->inner, vr, n, v);
    int gil = py_GILStateEnsure();
    fmi2Status status = fmi2OK;
    PyObject *vrs = vr_tuple(in, vr, n);
    PyObject *values = vrs ? py_CallOneArg(in->get_real, vrs) : NULL;
    if (values == NULL) {
        status = raised(in, "[getReal]");
    } else {
        for (size_t i = 0; i < n; i++) {
            PyObject *item = py_ListGetItem(values, (py_ssize)i);
            double x = item ? py_FloatAsDouble(item) : -1.0;
            if (x == -1.0 && py_ErrOccurred()) {
                status = raised(in, "[getReal] value");
                break;
            }
            v[i] = x;
        }
        py_DecRef(values);
        if (status == fmi2OK) drain_log(in);
    }
    py_GILStateRelease(gil);
    return status;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (__builtin_expect(c == NULL || rt_fmi2SetReal == NULL, 0)) return fmi2Error;
    Instance *in = c;
    enter();
    if (in->set_real == NULL)
        return ((fmi2Status(*)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *))rt_fmi2SetReal)(
            in->inner, vr, n, v);
    int gil = py_GILStateEnsure();
    fmi2Status status = fmi2OK;
    PyObject *vrs = vr_tuple(in, vr, n);
    PyObject *values = vrs ? py_ListNew((py_ssize)n) : NULL;
    for (size_t i = 0; values != NULL && i < n; i++) {
        PyObject *x = py_FloatFromDouble(v[i]);
        if (x == NULL || py_ListSetItem(values, (py_ssize)i, x) != 0) {
            py_DecRef(values);
            values = NULL;
        }
    }
    PyObject *args[2] = {vrs, values};
    PyObject *result = values ? py_Vectorcall(in->set_real, args, 2, NULL) : NULL;
    if (values) py_DecRef(values);
    if (result == NULL) {
        status = raised(in, "[setReal]");
    } else {
        py_DecRef(result);
        drain_log(in);
    }
    py_GILStateRelease(gil);
    return status;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{
    if (__builtin_expect(c == NULL || rt_fmi2DoStep == NULL, 0)) return fmi2Error;
    Instance *in = c;
    enter();
    if (in->do_step == NULL)
        return ((fmi2Status(*)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))rt_fmi2DoStep)(in->inner, t, h, noPrior);
    int gil = py_GILStateEnsure();
    fmi2Status status;
    PyObject *args[2] = {py_FloatFromDouble(t), py_FloatFromDouble(h)};
    PyObject *result = args[0] && args[1] ? py_Vectorcall(in->do_step, args, 2, NULL) : NULL;
    if (args[0]) py_DecRef(args[0]);
    if (args[1]) py_DecRef(args[1]);
    int ok = result ? py_IsTrue(result) : -1;
    if (result) py_DecRef(result);
    if (ok < 0) {
        status = raised(in, "[doStep]");
    } else {
        drain_log(in);
        if (ok) {
            in->last_successful_time = t + h;
            status = fmi2OK;
        } else {
            in->last_successful_time = t;
            in->terminated = 1;
            status = fmi2Discard;
        }
    }
    py_GILStateRelease(gil);
    return status;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL || rt_fmi2Reset == NULL) return fmi2Error;
    Instance *in = c;
    enter();
    int fast = fast_ready && in->get_real != NULL;
    if (fast) {
        int gil = py_GILStateEnsure();
        forget_constructed();
        py_GILStateRelease(gil);
    }
    fmi2Status status = ((fmi2Status(*)(fmi2Component))rt_fmi2Reset)(in->inner);
    if (fast) {
        int gil = py_GILStateEnsure();
        adopt_constructed(in); /* the runtime's reset constructs a new slave */
        py_GILStateRelease(gil);
        in->last_successful_time = __builtin_nan("");
        in->terminated = 0;
    }
    return status;
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    if (c == NULL || rt_fmi2SetDebugLogging == NULL) return fmi2Error;
    Instance *in = c;
    enter();
    in->logging = on != 0;
    set_categories(in, n, cat);
    return ((fmi2Status(*)(fmi2Component, fmi2Boolean, size_t, const fmi2String *))rt_fmi2SetDebugLogging)(
        in->inner, on, n, cat);
}

enum { fmi2LastSuccessfulTime = 2, fmi2Terminated = 3 };

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    if (c == NULL || rt_fmi2GetRealStatus == NULL) return fmi2Error;
    Instance *in = c;
    if (in->do_step != NULL && s == fmi2LastSuccessfulTime) { /* the runtime never saw the steps */
        *v = in->last_successful_time;
        return fmi2OK;
    }
    enter();
    return ((fmi2Status(*)(fmi2Component, fmi2StatusKind, fmi2Real *))rt_fmi2GetRealStatus)(in->inner, s, v);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{
    if (c == NULL || rt_fmi2GetBooleanStatus == NULL) return fmi2Error;
    Instance *in = c;
    if (in->do_step != NULL && s == fmi2Terminated) {
        *v = in->terminated;
        return fmi2OK;
    }
    enter();
    return ((fmi2Status(*)(fmi2Component, fmi2StatusKind, fmi2Boolean *))rt_fmi2GetBooleanStatus)(in->inner, s, v);
}

/* A forwarder: enter, then call the runtime with its own instance (fmi2Error if it lacks the function). */
#define FORWARD(name, params, args)                                              \
    EXPORT fmi2Status name params                                                \
    {                                                                            \
        if (__builtin_expect(c == NULL || rt_##name == NULL, 0)) return fmi2Error; \
        enter();                                                                 \
        return ((fmi2Status(*) params)rt_##name)args;                            \
    }

FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop),
        (INNER(c), tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (INNER(c)))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (INNER(c)))
FORWARD(fmi2Terminate, (fmi2Component c), (INNER(c)))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (INNER(c), vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (INNER(c), vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (INNER(c), vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (INNER(c), vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (INNER(c), vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (INNER(c), vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (INNER(c), s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (INNER(c), s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (INNER(c), s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (INNER(c), s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size), (INNER(c), s, bytes, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s), (INNER(c), bytes, size, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                       size_t nz, const fmi2Real dv[], fmi2Real dz[]), (INNER(c), u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                      const fmi2Real v[]), (INNER(c), vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       fmi2Real v[]), (INNER(c), vr, n, order, v))
FORWARD(fmi2CancelStep, (fmi2Component c), (INNER(c)))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (INNER(c), s, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v), (INNER(c), s, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v), (INNER(c), s, v))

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
