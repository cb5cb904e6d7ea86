/* The interface between adcosim's FMI 2.0 layer (adcosim_runtime.c, written once) and the
 * model part of one standalone FMU (model.c, generated from the Python model by
 * orchestration/standalone/generate.py). adcosim_config.h (generated) gives the sizes. */
#ifndef ADCOSIM_MODEL_H
#define ADCOSIM_MODEL_H

#include <math.h>
#include <stddef.h>
#include "fmi2Functions.h"
#include "adcosim_config.h"

enum { ADC_OK = 0, ADC_DISCARD = 1, ADC_ERROR = 2 };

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
    int has_initial[ADC_NLINES], has_phi[ADC_NLINES];
    double phi[ADC_NLINES];
    long capacity[ADC_NLINES], first[ADC_NLINES], last[ADC_NLINES];
    double *buf[ADC_NLINES];
} AdcDelay;

typedef struct Instance {
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on, initialized, built, dirty, variant;
    int has_h;
    double t_base, h;
    long long n;
    double *r; int *iv; char **s;          /* every variable by value reference */
    double *built_r; int *built_iv; char **built_s;  /* the parameters of the last build */
    double c[ADC_NCONST];                  /* constants derived from the parameters */
    double st[ADC_NSTATE];                 /* the core state */
    AdcPlant p;
    AdcDelay d;
} Instance;

typedef int (*AdcBuild)(Instance *m);
typedef int (*AdcOutputs)(Instance *m, double t);
typedef int (*AdcStep)(Instance *m, double t, double h_or_k);

extern const char *const ADC_MODEL_IDENTIFIER;
extern const char *const ADC_GUID;
extern const int ADC_NVR;
extern const char ADC_TYPE[];
extern const signed char ADC_CAUSALITY[];   /* 0 parameter, 1 input, 2 output */
extern const double ADC_REAL_START[];
extern const int ADC_INT_START[];
extern const char *const ADC_STRING_START[];
extern const char *const ADC_NAME[];
extern const int ADC_NSTRINGS;
extern const int ADC_STRING_VRS[];
extern const int ADC_NVARIANTS;
extern const char *const ADC_VARIANT_STRINGS[];
extern const AdcBuild ADC_BUILD[];
extern const AdcOutputs ADC_OUTPUTS[];
extern const AdcStep ADC_STEP[];

int adc_fail(Instance *m, int status, const char *format, ...);
void adc_locate(Instance *m, double t, double *p, double *q, double *f);
double adc_pymod(double a, double b);
double adc_ulp(double x);

#endif
