/* serial_cli - 3-DOF levelling problems through the compiled level phase, from C.
 *
 * Hand-written (never generated); built per target by `python -m hexopt.codegen` next to
 * libserial_levelling.so. Used by `hexopt bench` (the C-in-a-loop timings) and the tests.
 *
 *   serial_cli [--closed-form] [--bench REPS] [FILE]
 *
 * Input (FILE, default stdin): whitespace-separated numbers, HEXOPT_SERIAL_N_P per problem
 * (the NLP's parameter vector p, see hexopt_serial.h). Output, one line per problem (%.17g):
 *   level          status x[0] ... x[n_x-1] info[0] ... info[n_info-1]   (hexopt_serial_level)
 *   --closed-form  status x[0] ... x[n_x-1] violation                    (hexopt_serial_closed_form)
 * With --bench REPS nothing is printed per problem: after one untimed pass, the list is cycled
 * REPS times (consecutive calls solve different problems), every call timed, and one JSON line
 * gives the per-call time over problems (each problem's mean over its REPS calls), µs:
 * {"mode", "cases", "reps", "median_us", "p10_us", "p25_us", "p75_us", "p90_us", "min_us",
 *  "mean_us", "failures"}.
 * Exit code: 0, 1 if any call returned a status other than HEXOPT_SERIAL_OK, 2 on bad usage.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hexopt_serial.h"
#include "cli_bench.h"

struct run {
  int closed_form;
  void *work;
  size_t work_bytes;
  double x[HEXOPT_SERIAL_N_X], info[HEXOPT_SERIAL_N_INFO];
};

static int run_one(void *ctx, const double *p) {
  struct run *r = ctx;
  if (r->closed_form)
    return hexopt_serial_closed_form(p, r->x, r->info, r->work, r->work_bytes);
  return hexopt_serial_level(p, r->x, r->info, r->work, r->work_bytes);
}

static int print_all(struct run *r, const double *problems, size_t n_cases) {
  size_t c;
  int k, failures = 0, n_info = r->closed_form ? 1 : HEXOPT_SERIAL_N_INFO;
  for (c = 0; c < n_cases; ++c) {
    int status = run_one(r, problems + c * HEXOPT_SERIAL_N_P);
    failures += status != HEXOPT_SERIAL_OK;
    printf("%d", status);
    for (k = 0; k < HEXOPT_SERIAL_N_X; ++k) printf(" %.17g", r->x[k]);
    for (k = 0; k < n_info; ++k) printf(" %.17g", r->info[k]);
    printf("\n");
  }
  return failures;
}

static int failed(int status) { return status != HEXOPT_SERIAL_OK; }

static int bench(struct run *r, const double *problems, size_t n_cases, long reps) {
  struct timing T = {0};
  if (time_calls(run_one, r, failed, problems, n_cases, HEXOPT_SERIAL_N_P, reps, &T)) return -1;
  if (n_cases)
    printf("{\"mode\": \"%s\", \"cases\": %zu, \"reps\": %ld, \"median_us\": %.4f, \"p10_us\": %.4f, "
           "\"p25_us\": %.4f, \"p75_us\": %.4f, \"p90_us\": %.4f, \"min_us\": %.4f, "
           "\"mean_us\": %.4f, \"failures\": %d}\n",
           r->closed_form ? "closed_form" : "level", n_cases, reps, T.median, T.p10, T.p25, T.p75,
           T.p90, T.min, T.mean, T.failures);
  return T.failures;
}

int main(int argc, char **argv) {
  int a, failures;
  long reps = 0;
  const char *path = 0;
  size_t n_cases = 0;
  double *problems;
  FILE *in = stdin;
  struct run r;

  memset(&r, 0, sizeof r);
  for (a = 1; a < argc; ++a) {
    if (strcmp(argv[a], "--closed-form") == 0) r.closed_form = 1;
    else if (strcmp(argv[a], "--bench") == 0 && a + 1 < argc && (reps = strtol(argv[++a], 0, 10)) >= 1) continue;
    else if (argv[a][0] == '-' && argv[a][1]) {
      fprintf(stderr, "usage: serial_cli [--closed-form] [--bench REPS] [FILE]\n");
      return 2;
    } else path = argv[a];
  }
  if (hexopt_serial_sizes(0, 0, 0, 0)) {
    fprintf(stderr, "serial_cli: the generated functions do not have the expected inputs and outputs\n");
    return 2;
  }
  r.work_bytes = hexopt_serial_work_bytes();
  if (path && strcmp(path, "-") != 0 && !(in = fopen(path, "r"))) {
    fprintf(stderr, "serial_cli: cannot open %s\n", path);
    return 2;
  }
  problems = read_problems(in, HEXOPT_SERIAL_N_P, "serial_cli", &n_cases);
  if (in != stdin) fclose(in);
  if (!problems || !(r.work = malloc(r.work_bytes))) return 2;
  failures = reps ? bench(&r, problems, n_cases, reps) : print_all(&r, problems, n_cases);
  free(r.work);
  free(problems);
  if (failures < 0) return 2;
  return failures ? 1 : 0;
}
