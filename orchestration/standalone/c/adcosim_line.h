/* fmu_src.delay.DelayLine's ring buffer and interpolation, written once in C: used by the
 * standalone TransportDelay FMU (adcosim_runtime.c) and by the master's step runner
 * (orchestration/cosim/native/steps.c, a delay element); tested bit for bit against the Python.
 * The caller checks what the Python refuses (a grid index k >= 0 consecutive to the last,
 * 0 <= tau <= max_delay) before it delivers a value. */
#ifndef ADCOSIM_LINE_H
#define ADCOSIM_LINE_H

#include <math.h>

/* the samples x(t_k) on the grid t_k = start + k * step, slot k % capacity; before the first
   delivery first = last = -1; phi: the value before the first sample (the initial one, or the
   first sample) */
typedef struct {
    double *ring;
    long capacity, first, last;
    int has_phi;
    double phi;
} AdcLine;

/* deliver value at grid index k and return x(t_k - tau) (linear between samples; phi before
   the first): DelayLine.__call__ once its checks passed */
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("fp-contract=off")))  /* a*b + c rounded twice, as Python does */
#endif
static inline double adc_line_put(AdcLine *l, long k, double value, double tau, double step) {
    double s, fj, x0, frac;
    long j;
    if (l->last < 0) {
        l->first = k;
        if (!l->has_phi) { l->phi = value; l->has_phi = 1; }
    }
    l->ring[k % l->capacity] = value;
    l->last = k;
    s = (double)k - tau / step;
    fj = floor(s);
    j = (long)fj;
    if (j < l->first) return l->phi;
    x0 = l->ring[j % l->capacity];
    frac = s - fj;
    return frac == 0.0 ? x0 : x0 + frac * (l->ring[(j + 1) % l->capacity] - x0);
}

#endif
