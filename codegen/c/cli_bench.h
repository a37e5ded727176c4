/* cli_bench.h - reading problems and timing calls, shared by the two command-line programs
 * (levelling_cli.c, serial_cli.c).
 *
 * Hand-written; header-only (static functions). Timing: one untimed pass over the problems
 * (caches, branch predictors), then `reps` passes with a different problem on every call, each
 * call's time taken between consecutive clock readings (so the clock's own cost is inside every
 * figure: levelling_cli reports it as clock_us).
 */
#ifndef HEXOPT_CLI_BENCH_H
#define HEXOPT_CLI_BENCH_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* Quantile q in [0, 1] of sorted v[n], linear interpolation. */
static double quantile(const double *v, size_t n, double q) {
  double pos = q * (double)(n - 1);
  size_t i = (size_t)pos;
  double f = pos - (double)i;
  return i + 1 < n ? v[i] * (1 - f) + v[i + 1] * f : v[n - 1];
}

/* Whitespace-separated numbers from `in`, `per` to a problem; NULL (and one line on stderr,
 * naming `prog`) on a non-number, a count not a multiple of `per`, or no memory. */
static double *read_problems(FILE *in, int per, const char *prog, size_t *n_cases) {
  size_t cap = 1024, n = 0;
  double *v = malloc(cap * sizeof *v), x;
  if (!v) return 0;
  while (fscanf(in, "%lf", &x) == 1) {
    if (n == cap) {
      double *w = realloc(v, 2 * cap * sizeof *v);
      if (!w) { free(v); return 0; }
      v = w;
      cap *= 2;
    }
    v[n++] = x;
  }
  if (!feof(in) || n % (size_t)per) {
    fprintf(stderr, "%s: expected numbers only, %d per problem; read %zu numbers%s\n",
            prog, per, n, feof(in) ? "" : " before a non-number");
    free(v);
    return 0;
  }
  *n_cases = n / (size_t)per;
  return v;
}

/* Per-problem mean call times, µs, sorted, and their summary. */
struct timing {
  double median, p10, p25, p75, p90, min, mean;
  int failures; /* calls of the untimed pass that `failed` judged failed */
};

/* Time run(ctx, problem) over n_cases problems of `per` numbers, `reps` passes (file comment);
 * returns 0, or -1 without memory. `failed(status)` says whether a call's status is a failure. */
static int time_calls(int (*run)(void *, const double *), void *ctx, int (*failed)(int),
                      const double *problems, size_t n_cases, int per, long reps, struct timing *T) {
  double *t = calloc(n_cases ? n_cases : 1, sizeof *t), sum = 0, t_prev;
  size_t c;
  long k;
  struct timing zero = {0};
  *T = zero;
  if (!t) return -1;
  for (c = 0; c < n_cases; ++c)
    T->failures += failed(run(ctx, problems + c * (size_t)per));
  t_prev = now_s();
  for (k = 0; k < reps; ++k)
    for (c = 0; c < n_cases; ++c) {
      double t_now;
      run(ctx, problems + c * (size_t)per);
      t_now = now_s();
      t[c] += t_now - t_prev;
      t_prev = t_now;
    }
  for (c = 0; c < n_cases; ++c) {
    t[c] = t[c] / (double)reps * 1e6;
    sum += t[c];
  }
  qsort(t, n_cases, sizeof *t, cmp_double);
  if (n_cases) {
    T->median = quantile(t, n_cases, 0.5);
    T->p10 = quantile(t, n_cases, 0.1);
    T->p25 = quantile(t, n_cases, 0.25);
    T->p75 = quantile(t, n_cases, 0.75);
    T->p90 = quantile(t, n_cases, 0.9);
    T->min = t[0];
    T->mean = sum / (double)n_cases;
  }
  free(t);
  return 0;
}

#endif /* HEXOPT_CLI_BENCH_H */
