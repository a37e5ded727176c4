/* levelling_cli - levelling problems through the compiled solver, from C.
 *
 * Hand-written (never generated); built per target by `python -m hexopt.codegen` next to
 * liblevelling.so. Used by `hexopt bench` (the C-in-a-loop timings, callgrind, qemu-arm) and by
 * the tests (cross-target, one-call against the Python path).
 *
 *   levelling_cli [--cold] [--bench REPS] [FILE]               NLP: p vectors -> hexopt_level
 *   levelling_cli --solve [--cold] [--bench REPS] [FILE]       one call: knees hips up -> hexopt_solve
 *   levelling_cli --closed-form [--bench REPS] [FILE]          the warm start alone: p -> hexopt_warm_start
 *   levelling_cli --info                                       sizes and build facts, as JSON
 *
 * Input (FILE, default stdin): whitespace-separated numbers, per problem n_p (the NLP parameter
 * vector p, see hexopt_level.h) or, with --solve, HEXOPT_N_IN (knees 6, hips 6, up 3).
 * Output, one line per problem (%.17g):
 *   NLP           status x[0] ... x[n_x-1] info[0] ... info[n_info-1]
 *   --solve       status result[0] ... result[n_result-1] info[0] ... info[n_info-1]
 *   --closed-form status x[0] ... x[n_x-1]
 * With --bench REPS nothing is printed per problem: after one untimed pass over all problems,
 * the list is cycled REPS times, so consecutive calls solve different problems; every call is
 * timed (one clock read per call) and one JSON line gives the per-call time over problems
 * (each problem's mean over its REPS calls), in microseconds:
 * {"mode", "cases", "reps", "median_us", "p10_us", "p25_us", "p75_us", "p90_us", "min_us",
 *  "mean_us", "clock_us", "failures", "real_size"}; clock_us is the cost of one clock read
 * (included in every figure).
 * Exit code: 0, 1 if any call failed (status < 0), 2 on bad usage or input.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hexopt_level.h"
#include "cli_bench.h"

enum mode { M_NLP, M_SOLVE, M_CLOSED_FORM };
static const char *MODE_NAMES[] = {"nlp", "solve", "closed_form"};

static int usage(void) {
  fprintf(stderr, "usage: levelling_cli [--solve | --closed-form] [--cold] [--bench REPS] [FILE]\n"
                  "       levelling_cli --info\n");
  return 2;
}

struct run {
  enum mode mode;
  int warm, per, n_out, n_info;
  void *work;
  size_t work_bytes;
  double *out, info[HEXOPT_N_INFO];
};

/* One call on problem q; the output lands in r->out and r->info. */
static int run_one(void *ctx, const double *q) {
  struct run *r = ctx;
  switch (r->mode) {
    case M_SOLVE:
      return hexopt_solve(q + HEXOPT_IN_KNEES, q + HEXOPT_IN_HIPS, q + HEXOPT_IN_UP, r->warm,
                          r->out, r->info, r->work, r->work_bytes);
    case M_CLOSED_FORM:
      return hexopt_warm_start(q, r->out, r->work, r->work_bytes);
    default:
      return hexopt_level(q, r->out, r->warm, r->info, r->work, r->work_bytes);
  }
}

static int print_all(struct run *r, const double *problems, size_t n_cases) {
  size_t c;
  int k, failures = 0;
  for (c = 0; c < n_cases; ++c) {
    int status = run_one(r, problems + c * (size_t)r->per);
    failures += status < 0;
    printf("%d", status);
    for (k = 0; k < r->n_out; ++k) printf(" %.17g", r->out[k]);
    if (r->mode != M_CLOSED_FORM)
      for (k = 0; k < r->n_info; ++k) printf(" %.17g", r->info[k]);
    printf("\n");
  }
  return failures;
}

static int failed(int status) { return status < 0; }

static int bench(struct run *r, const double *problems, size_t n_cases, long reps) {
  struct timing T = {0};
  double sum = 0, t_prev, clock_us;
  long k;
  if (time_calls(run_one, r, failed, problems, n_cases, r->per, reps, &T)) return -1;
  t_prev = now_s();
  for (k = 0; k < 1000; ++k) { double t_now = now_s(); sum += t_now - t_prev; t_prev = t_now; }
  clock_us = sum / 1000 * 1e6;
  if (n_cases)
    printf("{\"mode\": \"%s\", \"cases\": %zu, \"reps\": %ld, \"median_us\": %.4f, \"p10_us\": %.4f, "
           "\"p25_us\": %.4f, \"p75_us\": %.4f, \"p90_us\": %.4f, \"min_us\": %.4f, "
           "\"mean_us\": %.4f, \"clock_us\": %.4f, \"failures\": %d, \"real_size\": %d}\n",
           MODE_NAMES[r->mode], n_cases, reps, T.median, T.p10, T.p25, T.p75, T.p90, T.min, T.mean,
           clock_us, T.failures, hexopt_real_size());
  return T.failures;
}

int main(int argc, char **argv) {
  int n_p, n_x, n_info, n_result, info_only = 0, a, failures;
  long reps = 0;
  const char *path = 0;
  size_t n_cases = 0;
  double *problems;
  FILE *in = stdin;
  struct run r;

  memset(&r, 0, sizeof r);
  r.mode = M_NLP;
  r.warm = 1;
  for (a = 1; a < argc; ++a) {
    if (strcmp(argv[a], "--cold") == 0) r.warm = 0;
    else if (strcmp(argv[a], "--info") == 0) info_only = 1;
    else if (strcmp(argv[a], "--solve") == 0) r.mode = M_SOLVE;
    else if (strcmp(argv[a], "--closed-form") == 0) r.mode = M_CLOSED_FORM;
    else if (strcmp(argv[a], "--bench") == 0 && a + 1 < argc) {
      reps = strtol(argv[++a], 0, 10);
      if (reps < 1) return usage();
    } else if (argv[a][0] == '-' && argv[a][1]) return usage();
    else if (!path) path = argv[a];
    else return usage();
  }
  if (hexopt_sizes(&n_p, &n_x, &n_info, &n_result)) {
    fprintf(stderr, "levelling_cli: the generated functions do not have the expected inputs and outputs\n");
    return 2;
  }
  r.work_bytes = hexopt_work_bytes();
  if (info_only) {
    printf("{\"n_p\": %d, \"n_x\": %d, \"n_info\": %d, \"n_result\": %d, \"n_in\": %d, "
           "\"work_bytes\": %zu, \"real_size\": %d}\n",
           n_p, n_x, n_info, n_result, HEXOPT_N_IN, r.work_bytes, hexopt_real_size());
    return 0;
  }
  r.per = r.mode == M_SOLVE ? HEXOPT_N_IN : n_p;
  r.n_out = r.mode == M_SOLVE ? n_result : n_x;
  r.n_info = n_info;
  if (path && strcmp(path, "-") != 0 && !(in = fopen(path, "r"))) {
    fprintf(stderr, "levelling_cli: cannot open %s\n", path);
    return 2;
  }
  problems = read_problems(in, r.per, "levelling_cli", &n_cases);
  if (in != stdin) fclose(in);
  if (!problems) return 2;
  r.work = malloc(r.work_bytes);
  r.out = malloc((size_t)r.n_out * sizeof *r.out);
  if (!r.work || !r.out) return 2;
  failures = reps ? bench(&r, problems, n_cases, reps) : print_all(&r, problems, n_cases);
  free(r.work);
  free(r.out);
  free(problems);
  if (failures < 0) return 2;
  return failures ? 1 : 0;
}
