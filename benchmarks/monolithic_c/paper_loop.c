/*
 * The `paper` closed loop as one C program: reference, adaptive controller, dead-zones and the
 * delayed manipulator (MODEL.md §1-4, §7), with the same floating-point operations in the same
 * order as the pure-Python program benchmarks/monolithic_program.py, so that compiled with the
 * standalone FMUs' IEEE flags (orchestration.packaging.toolchain.IEEE_FLAGS) it reproduces that
 * program's rows bit for bit (tests/test_monolithic_c.py). The physical limit of this machine
 * for the loop: no FMI, no master, rows kept in memory as adcosim records them.
 *
 *   paper_loop [--stop S] [--step H] [--repeat N] [--out FILE.csv]
 *
 * Prints "loop_s=<wall time of one run of the loop, recording included>" per run (CLOCK_MONOTONIC)
 * and "steps=<n>"; --out writes the rows of the last run, the columns of monolithic_program.COLUMNS,
 * %.17g (every double round-trips).
 *
 * The Python expressions are written here as they parse: `-a * w * w * s` is ((-a)*w*w)*s in
 * both languages, `0.5 * m * alpha` is (0.5*m)*alpha. `x ** 2` in CPython calls libm's pow,
 * hence pow(x, 2.0) here (with -fno-builtin-pow GCC does not turn it into x*x).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NCOL 17
static const char *COLUMNS = "time,plant.q1,plant.q2,plant.qd1,plant.qd2,reference.yd1,reference.yd2,"
    "controller.v1,controller.v2,controller.e1,controller.e2,controller.s1,controller.s2,"
    "controller.W_hat1,controller.W_hat2,plant.u1,plant.u2";

/* -- reference (fmu_src.reference): y = A sin(w t + phi) + offset ------------------------------ */
typedef struct { double a, w, phase, offset; } Sine;
static const Sine REF1 = {1.0, 1.0, 0.0, 0.0};
static const Sine REF2 = {1.0, 1.0, M_PI / 2, 0.0};

static void sine(const Sine *r, double t, double *y, double *yd, double *ydd)
{
    double arg = r->w * t + r->phase;
    double s = sin(arg), c = cos(arg);
    *y = r->a * s + r->offset;
    *yd = r->a * r->w * c;
    *ydd = -r->a * r->w * r->w * s;
}

/* -- dead-zone (fmu_src.deadzone.DeadZoneChannel, linear branches) ---------------------------- */
typedef struct { double bl, br, kl, kr; } DeadZone;
static const DeadZone DZ1 = {-0.5, 0.5, 0.5, 1.5}, DZ2 = {-2.5, 2.0, 1.5, 2.5};

static double deadzone(const DeadZone *d, double v)
{
    if (v >= d->br) return d->kr * (v - d->br);
    if (v <= d->bl) return d->kl * (v - d->bl);
    return 0.0;
}

/* -- adaptive controller (fmu_src.general.GeneralAdaptiveLaw, the paper's shape, unrolled) ---- */
typedef struct {
    double lam1, lam2, K1_1, K1_2, beta1, beta2, gamma1, gamma2, Omega1, Omega2, alpha, eps_s, tau_bar,
        eps_Y, c_rho, w1, w2;
    double k1t, k2t, rho_den, scale, eps_Y2;  /* derived as the Python law derives them */
} Law;

static void law_init(Law *L)
{
    L->lam1 = 10.0; L->lam2 = 5.0; L->gamma1 = 7.2; L->gamma2 = 0.2; L->Omega1 = 0.02; L->Omega2 = 0.1;
    L->K1_1 = 10.0; L->K1_2 = 5.0; L->beta1 = 0.3; L->beta2 = 1.1; L->alpha = 14.0; L->eps_s = 0.2;
    L->tau_bar = 0.6; L->w1 = -0.1; L->w2 = 1.0; L->c_rho = 1.92; L->eps_Y = 0.05;
    double m = 2.0, inv1 = 1.0 / L->beta1, inv2 = 1.0 / L->beta2;
    L->k1t = L->K1_1 + 0.5 * m * L->alpha;
    L->k2t = L->K1_2 + 0.5 * m * L->alpha;
    L->rho_den = 1.0 - L->gamma2 * (inv2 > inv1 ? inv2 : inv1);  /* Python max: the first of equals */
    L->scale = 2.0 * (1.0 - L->tau_bar) * L->alpha;
    L->eps_Y2 = L->eps_Y * L->eps_Y;
}

typedef struct { double e, s, psi, ups; } Channel;

/* x: q1 q2 qd1 qd2 yd1 yd2 yd1_dot yd2_dot yd1_ddot yd2_ddot */
static void signals(const Law *L, const double *x, Channel *c1, Channel *c2)
{
    double bound = L->c_rho * (x[2] * x[2] + x[3] * x[3]);  /* rho_i2 = c_rho*|qd|^2, shared */
    double r = 0.0 + pow(bound, 2.0);
    double phi1 = cos(x[1]) + 2.0, phid1 = -sin(x[1]) * x[3];
    double phi2 = 1.0 + 0.5 * sin(x[0]), phid2 = 0.5 * (cos(x[0]) * x[2]);
    double e0, e1, s, nu;
    e0 = x[0] - x[4]; e1 = x[2] - x[6]; s = e1 + L->lam1 * e0; nu = -x[8] + L->lam1 * e1;
    c1->e = e0; c1->s = s; c1->psi = phi1 * nu + 0.5 * phid1 * s; c1->ups = r / L->scale * s / (s * s + L->eps_Y2);
    e0 = x[1] - x[5]; e1 = x[3] - x[7]; s = e1 + L->lam2 * e0; nu = -x[9] + L->lam2 * e1;
    c2->e = e0; c2->s = s; c2->psi = phi2 * nu + 0.5 * phid2 * s; c2->ups = r / L->scale * s / (s * s + L->eps_Y2);
}

static double sign(double s) { return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0); }

/* out: v1 v2 e1 e2 s1 s2 W_hat1 W_hat2 */
static void law_output(const Law *L, const Channel *c1, const Channel *c2, double *out)
{
    double u1 = -(L->k1t * fabs(c1->s) + fabs(L->w1 * c1->psi) + fabs(c1->ups)) / L->beta1;
    double u2 = -(L->k2t * fabs(c2->s) + fabs(L->w2 * c2->psi) + fabs(c2->ups)) / L->beta2;
    double rho = (L->gamma1 + L->gamma2 * sqrt(u1 * u1 + u2 * u2)) / L->rho_den;
    double ns = sqrt(c1->s * c1->s + c2->s * c2->s);
    double den = ns <= L->eps_s ? L->eps_s : ns;
    out[0] = sign(c1->s) * u1 - c1->s / den * rho / L->beta1;
    out[1] = sign(c2->s) * u2 - c2->s / den * rho / L->beta2;
    out[2] = c1->e; out[3] = c2->e; out[4] = c1->s; out[5] = c2->s; out[6] = L->w1; out[7] = L->w2;
}

static void law_update(Law *L, const Channel *c1, const Channel *c2, double step)
{
    double w1 = L->w1, w2 = L->w2;
    L->w1 = w1 + step * (L->Omega1 * c1->psi * L->alpha * c1->s);
    L->w2 = w2 + step * (L->Omega2 * c2->psi * L->alpha * c2->s);
}

/* -- delayed manipulator (fmu_src.plant, "paper" form, internal delays, RK4) ------------------- */
typedef struct { double a, b, omega, phi; } Delay;

typedef struct {
    double c, b22, b11_0, two_c, d1_0, d2_g, d2_0;
    Delay tau1, tau2;
    double t0, h, x[4], initial[4];
    long steps, newest, size;
    double (*ring)[4];
} Plant;

static void plant_init(Plant *P, double step)
{
    double m1 = 6.0, m2 = 3.0, l1 = 0.8, l2 = 0.4, g = 9.81, max_step = 1e-3;
    const double x0[4] = {0.3, 0.5, 0.0, 0.0};
    P->c = m2 * l1 * l2;
    P->b22 = m2 * l2 * l2;
    P->b11_0 = (m1 + m2) * l1 * l1 + P->b22;
    P->two_c = 2.0 * P->c;
    P->d1_0 = (m1 + m2) * l1 * g;
    P->d2_g = m2 * l2 * g;
    P->d2_0 = m2 * l2;
    P->tau1 = (Delay){0.22, 0.2, 1.0, 0.0};
    P->tau2 = (Delay){1.0, 0.5, 1.0, -M_PI / 2};
    double window = fmax(P->tau1.a + fabs(P->tau1.b), P->tau2.a + fabs(P->tau2.b));
    long n = (long)ceil(step / max_step * (1.0 - 1e-12));   /* fmu_src.integrate.substeps */
    if (n < 1) n = 1;
    P->h = step / (double)n;
    P->t0 = 0.0;
    P->steps = 0;
    P->newest = 0;
    P->size = (long)ceil(window / P->h) + 3;
    P->ring = malloc(sizeof(double[4]) * (size_t)P->size);
    for (int i = 0; i < 4; i++) P->x[i] = P->initial[i] = x0[i];
    for (long k = 0; k < P->size; k++) memcpy(P->ring[k], x0, sizeof x0);
}

/* DelayHistory.locate */
static void locate(const Plant *P, double t, const double **p, const double **n, double *f)
{
    double x = (t - P->t0) / P->h;
    if (x <= 0.0) { *p = *n = P->initial; *f = 0.0; return; }
    long k = (long)x;
    if (k >= P->newest) { *p = *n = P->ring[P->newest % P->size]; *f = 0.0; return; }
    *p = P->ring[k % P->size];
    *n = P->ring[(k + 1) % P->size];
    *f = x - (double)k;
}

static void rhs(const Plant *P, double t, const double *x, const double *u, double *dx)
{
    const double *p, *n;
    double f;
    locate(P, t - (P->tau1.a + P->tau1.b * sin(P->tau1.omega * t + P->tau1.phi)), &p, &n, &f);
    double q2_del = p[1] + f * (n[1] - p[1]);
    locate(P, t - (P->tau2.a + P->tau2.b * sin(P->tau2.omega * t + P->tau2.phi)), &p, &n, &f);
    double w1 = p[2] + f * (n[2] - p[2]);
    double w2 = p[3] + f * (n[3] - p[3]);
    double c = P->c, q1 = x[0], q2 = x[1];
    double s_del = sin(q2_del);
    double f1 = -c * w1 * w2 * s_del - c * w2 * (w1 + w2) * s_del;
    double f2 = c * w1 * w1 * s_del;
    double cq2 = cos(q2);
    double c12 = cos(q1 + q2);
    double d1 = P->d1_0 * cq2 + P->d2_g * c12;
    double d2 = P->d2_0 * c12;
    double b11 = P->b11_0 + P->two_c * cq2;
    double b12 = P->b22 + c * cq2;
    double b22 = P->b22;
    double det = b11 * b22 - b12 * b12;
    double a1 = (b22 * f1 - b12 * f2) / det;
    double a2 = (b11 * f2 - b12 * f1) / det;
    double bd1 = P->two_c * (cq2 + 2.0);
    double bd2 = b22 * (1.0 + 0.5 * sin(q1));
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = a1 + (d1 + u[0]) / bd1;
    dx[3] = a2 + (d2 + u[1]) / bd2;
}

/* fmu_src.integrate.rk4_step */
static void rk4(const Plant *P, double t, double *x, double h, const double *u)
{
    double k1[4], k2[4], k3[4], k4[4], y[4], h2 = 0.5 * h, h6;
    int i;
    rhs(P, t, x, u, k1);
    for (i = 0; i < 4; i++) y[i] = x[i] + h2 * k1[i];
    rhs(P, t + h2, y, u, k2);
    for (i = 0; i < 4; i++) y[i] = x[i] + h2 * k2[i];
    rhs(P, t + h2, y, u, k3);
    for (i = 0; i < 4; i++) y[i] = x[i] + h * k3[i];
    rhs(P, t + h, y, u, k4);
    h6 = h / 6.0;
    for (i = 0; i < 4; i++) x[i] = x[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static int plant_step(Plant *P, double step, const double *u)
{
    long n = lround(step / P->h);
    for (long i = 0; i < n; i++) {
        double t = P->t0 + (double)(P->steps + i) * P->h;
        rk4(P, t, P->x, P->h, u);
        double total = P->x[0] + P->x[1] + P->x[2] + P->x[3];
        if (total - total != 0.0) return -1;
        P->newest += 1;
        memcpy(P->ring[P->newest % P->size], P->x, sizeof P->x);
    }
    P->steps += n;
    return 0;
}

/* -- the loop (benchmarks/monolithic_program.simulate) ----------------------------------------- */
static long simulate(double stop, double step, double *rows)
{
    Law L;
    Plant P;
    law_init(&L);
    plant_init(&P, step);
    long n = lround(stop / step);
    for (long k = 0; k <= n; k++) {
        double t = (double)k * step, x[10], out[8], u[2];
        Channel c1, c2;
        sine(&REF1, t, &x[4], &x[6], &x[8]);
        sine(&REF2, t, &x[5], &x[7], &x[9]);
        memcpy(x, P.x, sizeof P.x);
        signals(&L, x, &c1, &c2);
        law_output(&L, &c1, &c2, out);
        u[0] = deadzone(&DZ1, out[0]);
        u[1] = deadzone(&DZ2, out[1]);
        double *row = rows + k * NCOL;
        row[0] = t;
        memcpy(row + 1, x, 4 * sizeof(double));
        row[5] = x[4];
        row[6] = x[5];
        memcpy(row + 7, out, 8 * sizeof(double));
        row[15] = u[0];
        row[16] = u[1];
        if (k == n) break;
        law_update(&L, &c1, &c2, step);
        if (plant_step(&P, step, u) != 0) {
            fprintf(stderr, "the plant diverged at t = %.17g s\n", t);
            exit(1);
        }
    }
    free(P.ring);
    return n + 1;
}

int main(int argc, char **argv)
{
    double stop = 20.0, step = 1e-3;
    int repeat = 1;
    const char *out = NULL;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--stop")) stop = atof(argv[i + 1]);
        else if (!strcmp(argv[i], "--step")) step = atof(argv[i + 1]);
        else if (!strcmp(argv[i], "--repeat")) repeat = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--out")) out = argv[i + 1];
        else { fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
    }
    long capacity = lround(stop / step) + 1;
    double *rows = malloc(sizeof(double) * NCOL * (size_t)capacity);
    long count = 0;
    for (int r = 0; r < repeat; r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        count = simulate(stop, step, rows);
        clock_gettime(CLOCK_MONOTONIC, &b);
        printf("loop_s=%.9f\n", (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec));
    }
    printf("steps=%ld\n", count - 1);
    if (out != NULL) {
        FILE *f = fopen(out, "w");
        if (f == NULL) { perror(out); return 1; }
        fprintf(f, "%s\n", COLUMNS);
        for (long k = 0; k < count; k++) {
            for (int j = 0; j < NCOL; j++) fprintf(f, j ? ",%.17g" : "%.17g", rows[k * NCOL + j]);
            fputc('\n', f);
        }
        fclose(f);
    }
    free(rows);
    return 0;
}
