/*
 * adcosim's step runner: the master loop's body for FMUs, in C.
 *
 * CoSimulation.advance (orchestration/cosim/master.py) is the one master loop. For a schedule of
 * FMUs it hands the steps k .. k_end - 1 to adcosim_steps(), which does per step exactly
 * what the loop's Python body does, in the same order:
 *
 *   stop flag set?  -> return
 *   t = start + k * h
 *   the schedule's operations, in order:
 *     READ   fmi2GetReal(component, vrs, n, frame + offset)
 *     COPY   frame[dst[i]] = frame[src[i]]             (connections without elements)
 *     CHAIN  frame[j] = e_m(t, ... e_1(t, frame[i]))   (a connection's elements)
 *     WRITE  fmi2SetReal(component, vrs, n, frame + offset)
 *   record the frame's recorded columns when k is a recorded point (calling flush() first if
 *   the buffer is full)
 *   fmi2DoStep(component, t, h, fmi2True) for every FMU, in declaration order
 *   k += 1; progress(k) at the report points
 *
 * A connection's elements are evaluated here when their maths has a C form (the element's
 * native_form(): the linear dead-zone, a gain, a saturation, a transport delay on the one delay
 * line of adcosim_line.h), with the same operations in the same order as their Python __call__;
 * any other element (an expression) is called as the Python object it is, in its place in the
 * chain.
 *
 * The FMI functions are the FMUs' own, called through their C interface, as fmpy's ctypes
 * calls do: only the Python between the calls is gone. A status other than fmi2OK goes to
 * that call's Python handler (FmuSlave's choke point), which logs a warning and returns, or
 * raises; an exception (there, in an element or in a callback) stops the run with the
 * exception set: the library is loaded as ctypes.PyDLL, which raises it.
 *
 * The GIL: held on entry and on return (PyDLL). It is released before a call of an FMU that is
 * not a pythonfmu one (`release` set: a C FMU, which needs no Python), as ctypes.CDLL releases
 * it for fmpy's calls, and taken again only before something that needs Python: a pythonfmu
 * FMU's call (its PyGILState_Ensure/Release pairs then nest, at no cost), a status handler, a
 * Python element, flush(), progress(), the return. A loop of C FMUs and C elements thus runs
 * with the GIL released, switching it only at the recording buffer's flush and the progress
 * points; and a C FMU's call that never returns holds no lock that the signal watchdog thread
 * (orchestration/studies/runner.py) needs to end the run. p->k and p->fill are in memory at
 * every FMI call (p escapes to the callees): the watchdog reads them.
 *
 * No Python headers are needed: the few C-API functions used are declared here and resolved
 * from the running interpreter when the library is loaded.
 */
#include <stddef.h>
#include <string.h>
#include <math.h>
#include "../../standalone/c/adcosim_line.h"  /* the one delay line, shared with the standalone FMU */

typedef struct _object PyObject;
extern PyObject *PyObject_Vectorcall(PyObject *, PyObject *const *, size_t, PyObject *);
extern PyObject *PyFloat_FromDouble(double);
extern double PyFloat_AsDouble(PyObject *);
extern PyObject *PyLong_FromLong(long);
extern PyObject *PyErr_Occurred(void);
extern void Py_DecRef(PyObject *);
typedef struct _ts PyThreadState;
extern PyThreadState *PyEval_SaveThread(void);
extern void PyEval_RestoreThread(PyThreadState *);

/* The GIL of one adcosim_steps call: `saved` is this thread's state while it is released. */
typedef struct {
    PyThreadState *saved;
} Gil;

static inline void gil_take(Gil *g)
{
    if (g->saved != NULL) {
        PyEval_RestoreThread(g->saved);
        g->saved = NULL;
    }
}

static inline void gil_give(Gil *g)
{
    if (g->saved == NULL) g->saved = PyEval_SaveThread();
}

/* Before an FMI call: released for a C FMU, held for a pythonfmu one. */
static inline void gil_for(Gil *g, int release)
{
    if (release) gil_give(g);
    else gil_take(g);
}

typedef int (*get_real_f)(void *, const unsigned int *, size_t, double *);
typedef int (*set_real_f)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_f)(void *, double, double, int);

enum { READ = 0, WRITE = 1, COPY = 2, CHAIN = 3 };
enum { PYTHON = 0, DEADZONE = 1, GAIN = 2, SATURATION = 3, DELAY = 4 };
enum { DONE = 0, STOPPED = 1, FAILED = -1 };

typedef struct {
    int kind;              /* PYTHON: object(t, value); else the parameters p[] (see element()) */
    double p[4];
    PyObject *object;      /* PYTHON: the element; DELAY: called where the C form would refuse */
    /* DELAY: fmu_src.delay.DelayLine's state (loaded from and stored into the element around
     * each run by native_steps.py: the fields ring, capacity, first, last, has_phi, phi in
     * this order) and tau at the steps tau_k0 .. tau_k0 + tau_n - 1 */
    AdcLine line;
    const double *tau;
    long tau_k0, tau_n;
} Element;

typedef struct {
    int kind;
    void *function;        /* READ: fmi2GetReal, WRITE: fmi2SetReal */
    void *component;
    const unsigned int *vrs;
    size_t n;              /* READ/WRITE: values; COPY: pairs */
    long offset;           /* READ/WRITE: frame index of the block; CHAIN: target index */
    const long *src, *dst; /* COPY: frame indices */
    long source;           /* CHAIN: source index */
    Element *elements;     /* CHAIN: the elements, in order */
    long n_elements;
    PyObject *on_status;   /* READ/WRITE: handler(t, status) */
    int release;           /* READ/WRITE: the GIL released during the call (not a pythonfmu FMU) */
} Op;

typedef struct {
    void *do_step;
    void *component;
    PyObject *on_status;
    int release;           /* the GIL released during fmi2DoStep (not a pythonfmu FMU) */
} Stepper;

typedef struct {
    Op *ops;
    long n_ops;
    Stepper *steppers;
    long n_steppers;
    double *frame;
    long width;            /* recorded columns */
    double *rows;          /* recording buffer, capacity x width */
    long capacity;
    double start, h;
    long k, k_end;         /* in: first step, end; out: the next step */
    long fill, record_k, every_row;
    long report_every, next_report;
    volatile int *stop;
    PyObject *flush;       /* flush(fill): empties the buffer (fill is then 0) */
    PyObject *progress;    /* progress(k) */
    const long *record;    /* the frame index of each recorded column */
} Plan;

/* handler(t, status): 0 if it returned, -1 if it raised. */
static int status_of(Gil *g, PyObject *handler, double t, int status)
{
    gil_take(g);
    PyObject *args[2] = {PyFloat_FromDouble(t), PyLong_FromLong(status)};
    PyObject *result = args[0] && args[1] ? PyObject_Vectorcall(handler, args, 2, NULL) : NULL;
    if (args[0]) Py_DecRef(args[0]);
    if (args[1]) Py_DecRef(args[1]);
    if (result == NULL) return -1;
    Py_DecRef(result);
    return 0;
}

static int call_long(Gil *g, PyObject *callable, long value)
{
    gil_take(g);
    PyObject *arg = PyLong_FromLong(value);
    PyObject *result = arg ? PyObject_Vectorcall(callable, &arg, 1, NULL) : NULL;
    if (arg) Py_DecRef(arg);
    if (result == NULL) return -1;
    Py_DecRef(result);
    return 0;
}

static int call_python(Gil *g, PyObject *object, double t, double *value)
{
    gil_take(g);
    PyObject *args[2] = {PyFloat_FromDouble(t), PyFloat_FromDouble(*value)};
    PyObject *result = args[0] && args[1] ? PyObject_Vectorcall(object, args, 2, NULL) : NULL;
    if (args[0]) Py_DecRef(args[0]);
    if (args[1]) Py_DecRef(args[1]);
    if (result == NULL) return -1;
    double out = PyFloat_AsDouble(result);
    Py_DecRef(result);
    if (out == -1.0 && PyErr_Occurred()) return -1;
    *value = out;
    return 0;
}

/* fmu_src.delay.DelayLine.__call__, p = step, start, max_delay, constant tau (NaN: e->tau).
 * Where that would refuse (points not consecutive, tau outside [0, max_delay] or not
 * tabulated), e->object does the call in Python with the state handed over, and raises.
 * The buffer and the interpolation: adc_line_put (adcosim_line.h). */
static int delay(Gil *g, Element *e, double t, double *value)
{
    const double step = e->p[0];
    const long k = (long)((t - e->p[1]) / step + 0.5);
    double tau = e->p[3];
    if (tau != tau) {
        if (k < e->tau_k0 || k >= e->tau_k0 + e->tau_n) return call_python(g, e->object, t, value);
        tau = e->tau[k - e->tau_k0];
    }
    if (k < 0 || (e->line.last >= 0 && k != e->line.last + 1 && k != e->line.last) || !(0.0 <= tau && tau <= e->p[2]))
        return call_python(g, e->object, t, value);
    *value = adc_line_put(&e->line, k, *value, tau, step);
    return 0;
}

/* One element at time t on *value, as its Python __call__ does (elements.py); -1 with the
 * exception set if a Python element failed. */
static int element(Gil *g, Element *e, double t, double *value)
{
    const double v = *value;
    switch (e->kind) {
    case DEADZONE: /* p = b_l, b_r, k_l, k_r: fmu_src.deadzone.DeadZoneChannel.__call__ */
        *value = v >= e->p[1] ? e->p[3] * (v - e->p[1]) : v <= e->p[0] ? e->p[2] * (v - e->p[0]) : 0.0;
        return 0;
    case GAIN:     /* p = k: Gain.__call__ */
        *value = e->p[0] * v;
        return 0;
    case SATURATION: /* p = lower, upper: Saturation.__call__ */
        *value = v < e->p[0] ? e->p[0] : v > e->p[1] ? e->p[1] : v;
        return 0;
    case DELAY:
        return delay(g, e, t, value);
    default:
        return call_python(g, e->object, t, value);
    }
}

/* One connection's element chain at time t; -1 with the exception set on failure. */
static int chain(Gil *g, const Op *op, double t, double *frame)
{
    double value = frame[op->source];
    for (long i = 0; i < op->n_elements; i++)
        if (element(g, &op->elements[i], t, &value)) return -1;
    frame[op->offset] = value;
    return 0;
}

static int run_op(Gil *g, const Op *op, double t, double *frame)
{
    int status;
    switch (op->kind) {
    case READ:
        gil_for(g, op->release);
        status = ((get_real_f)op->function)(op->component, op->vrs, op->n, frame + op->offset);
        return status && status_of(g, op->on_status, t, status) ? -1 : 0;
    case WRITE:
        gil_for(g, op->release);
        status = ((set_real_f)op->function)(op->component, op->vrs, op->n, frame + op->offset);
        return status && status_of(g, op->on_status, t, status) ? -1 : 0;
    case COPY:
        for (size_t i = 0; i < op->n; i++) frame[op->dst[i]] = frame[op->src[i]];
        return 0;
    default:
        return chain(g, op, t, frame);
    }
}

/* Steps p->k .. p->k_end - 1 (see the top of the file); DONE, STOPPED or FAILED. */
static int steps(Gil *g, Plan *p)
{
    double *frame = p->frame;
    while (p->k < p->k_end) {
        if (*p->stop) return STOPPED;
        const double t = p->start + (double)p->k * p->h;
        for (long i = 0; i < p->n_ops; i++)
            if (run_op(g, &p->ops[i], t, frame)) return FAILED;
        if (p->k == p->record_k) {
            if (p->fill == p->capacity) {
                /* as the Python body: empty after flush(), even if it raises; p->fill stays
                 * current during the call, for an emergency stop that flushes in its place */
                int failed = call_long(g, p->flush, p->fill);
                p->fill = 0;
                if (failed) return FAILED;
            }
            double *row = p->rows + (size_t)p->fill * (size_t)p->width;
            for (long i = 0; i < p->width; i++) row[i] = frame[p->record[i]];
            p->fill += 1;
            p->record_k += p->every_row;
        }
        for (long i = 0; i < p->n_steppers; i++) {
            const Stepper *s = &p->steppers[i];
            gil_for(g, s->release);
            int status = ((do_step_f)s->do_step)(s->component, t, p->h, 1);
            if (status && status_of(g, s->on_status, t, status)) return FAILED;
        }
        p->k += 1;
        if (p->k >= p->next_report) {
            if (p->progress != NULL && call_long(g, p->progress, p->k)) return FAILED;
            p->next_report += p->report_every;
        }
    }
    return DONE;
}

/* Steps p->k .. p->k_end - 1; DONE, STOPPED (stop flag seen) or FAILED (exception set).
 * p->k, p->fill and p->record_k are kept current, also on failure. Called and returning with
 * the GIL held; released in between where no Python runs (see the top of the file). */
__attribute__((visibility("default"))) int adcosim_steps(Plan *p)
{
    Gil g = {NULL};
    int outcome = steps(&g, p);
    gil_take(&g);
    return outcome;
}
