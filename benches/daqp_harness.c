/*
 * DAQP through its C API, as an embedded MPC user runs it: set up once (the Cholesky
 * factor of H and the rows of A R^-1), then per step write the new linear term and
 * bounds into the problem, `daqp_update_ldp(DAQP_UPDATE_v + DAQP_UPDATE_d)` and
 * `daqp_solve` (warm-started from the previous working set, refinement included).
 * Each step's update + solve is timed here, in C, so no interpreter is in the figure.
 *
 * Built and run by benches/qp_solvers.py against DAQP's own sources (its PyPI sdist),
 * with the compiler flags of DAQP's own Python build.
 *
 * Input (argv[1], little-endian): int32 n, m (general rows), steps; then H (n*n,
 * row-major) and A (m*n, row-major) as doubles; then per step f, lb, ub (n each) and
 * bl, bu (m each) as doubles. H and A are the same in every step.
 * argv[2] (default 1): passes over the whole sequence, each from a fresh setup.
 * Output (stdout), one line per step and pass: nanoseconds, exitflag, iterations,
 * x[0], x[1].
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api.h"
#include "utils.h"

static void read_all(FILE *in, void *dst, size_t size, size_t count) {
    if (fread(dst, size, count, in) != count) {
        fprintf(stderr, "daqp_harness: input ends early\n");
        exit(2);
    }
}

static double *doubles(FILE *in, size_t count) {
    double *p = malloc(count * sizeof(double));
    if (p == NULL) {
        fprintf(stderr, "daqp_harness: out of memory\n");
        exit(2);
    }
    read_all(in, p, sizeof(double), count);
    return p;
}

static long long now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

/* Writes one step's f, lb, ub, bl, bu (the file's order) into DAQP's layout: the
 * simple bounds first, then the general rows. */
static void write_step(int n, int m, const double *s, double *f, double *bupper,
                       double *blower) {
    memcpy(f, s, n * sizeof(double));
    memcpy(blower, s + n, n * sizeof(double));
    memcpy(bupper, s + 2 * n, n * sizeof(double));
    memcpy(blower + n, s + 3 * n, m * sizeof(double));
    memcpy(bupper + n, s + 3 * n + m, m * sizeof(double));
}

/* One pass: set up on the first step's data, then every step's update + solve. */
static void run(int n, int m, int steps, double *h, double *a, const double *data,
                double *f, double *bupper, double *blower, int *sense) {
    DAQPProblem qp = {0};
    qp.n = n;
    qp.m = n + m;
    qp.ms = n;
    qp.H = h;
    qp.f = f;
    qp.A = a;
    qp.bupper = bupper;
    qp.blower = blower;
    qp.sense = sense;

    DAQPWorkspace work = {0};
    work.settings = NULL; /* DAQP's default settings */
    double setup_time = 0.0;
    if (setup_daqp(&qp, &work, &setup_time) < 0) {
        fprintf(stderr, "daqp_harness: setup_daqp failed\n");
        exit(1);
    }
    double *x = malloc(n * sizeof(double));
    double *lam = malloc((n + m) * sizeof(double));
    DAQPResult res = {0};
    res.x = x;
    res.lam = lam;

    for (int k = 0; k < steps; k++) {
        /* The application writes the step's data where the problem points ... */
        write_step(n, m, data + (size_t)k * (3 * n + 2 * m), f, bupper, blower);
        /* ... and DAQP's per-step work is timed: the LDP's v and d, then the solve. */
        long long t0 = now_ns();
        int flag = daqp_update_ldp(DAQP_UPDATE_v + DAQP_UPDATE_d, &work, &qp);
        if (flag >= 0) {
            daqp_solve(&res, &work);
            flag = res.exitflag;
        }
        long long t1 = now_ns();
        printf("%lld %d %d %.17g %.17g\n", t1 - t0, flag, res.iter, x[0], x[1]);
    }
    free(x);
    free(lam);
    free_daqp_workspace(&work);
    free_daqp_ldp(&work);
}

int main(int argc, char **argv) {
    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: daqp_harness QPS.bin [PASSES]\n");
        return 2;
    }
    const int passes = argc == 3 ? atoi(argv[2]) : 1;
    FILE *in = fopen(argv[1], "rb");
    if (in == NULL) {
        perror(argv[1]);
        return 2;
    }
    int dims[3];
    read_all(in, dims, sizeof(int), 3);
    const int n = dims[0], m = dims[1], steps = dims[2];
    double *h = doubles(in, (size_t)n * n);
    double *a = doubles(in, (size_t)m * n);
    double *data = doubles(in, (size_t)steps * (3 * n + 2 * m));
    fclose(in);

    /* DAQP's layout: bounds of the simple bounds first, then of the general rows. */
    double *f = malloc(n * sizeof(double));
    double *bupper = malloc((n + m) * sizeof(double));
    double *blower = malloc((n + m) * sizeof(double));
    int *sense = calloc(n + m, sizeof(int));
    for (int pass = 0; pass < passes; pass++) {
        write_step(n, m, data, f, bupper, blower); /* the setup's data: the first step */
        run(n, m, steps, h, a, data, f, bupper, blower, sense);
    }
    return 0;
}
