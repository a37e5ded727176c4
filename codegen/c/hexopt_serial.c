/* hexopt_serial.c - the 3-DOF level phase around the CasADi-generated functions.
 *
 * Hand-written (never generated); see hexopt_serial.h for the interface. The generated file
 * serial_gen.c provides six functions (names in hexopt/compiled/serial_abi.py):
 *   serial_solver       sqpmethod + qrqp over x_r = (t, s), the level phase with the joints
 *                       eliminated: (x0, p, lbx, ubx, lbg, ubg, ...) -> (x, f, g, lam_x, lam_g, ...)
 *   serial_closed_form  p -> (x0, violation), x0 the full decision vector
 *   serial_bounds       -> (lbx, ubx, lbg, ubg)        serial_tolerances -> (feasible_tol, acc_*)
 *   serial_kkt          (x_r, p, lam_x, lam_g) -> (pr_inf, du_inf, comp_inf), the feet included
 *   serial_expand       (x_r, p) -> x_full: the joints of the six legs' inverse at t
 * Inputs and outputs are looked up by name and every vector is sized from the function's own
 * sparsity pattern, so a change of the formulation cannot make this file read past an array.
 *
 * The generated sqpmethod returns 0 even when it stops at max_iter, and reports neither its
 * iterations nor success: the answer is judged here, finite and a KKT point within the
 * acceptance tolerances (the constraints as tight as solve_serial accepts them).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "serial_gen.h"
#include "hexopt_serial.h"

typedef int (*gen_eval)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*gen_work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef const casadi_int *(*gen_sparsity)(casadi_int);
typedef const char *(*gen_name)(casadi_int);
typedef casadi_int (*gen_count)(void);
typedef int (*gen_checkout)(void);
typedef void (*gen_release)(int);

struct gen {
  gen_eval eval;
  gen_work work;
  gen_count n_in, n_out;
  gen_name name_in, name_out;
  gen_sparsity sp_in, sp_out;
  gen_checkout checkout;
  gen_release release;
};

#define GEN(f) { f, f##_work, f##_n_in, f##_n_out, f##_name_in, f##_name_out, \
                 f##_sparsity_in, f##_sparsity_out, f##_checkout, f##_release }
enum { G_SOLVER, G_CF, G_BOUNDS, G_KKT, G_TOL, G_EXPAND, N_GEN };
static const struct gen GENS[N_GEN] = {
  GEN(serial_solver), GEN(serial_closed_form), GEN(serial_bounds), GEN(serial_kkt),
  GEN(serial_tolerances), GEN(serial_expand),
};

#define MAX_IO 16
#define N_TOL 4   /* feasible_tol, acc_pr, acc_du, acc_comp */
#define MAX_NG 256
#define ALIGN 16

/* One use of a generated function, its inputs and outputs by name. */
struct binding {
  int g, n_in, n_out;
  const char *in[MAX_IO], *out[MAX_IO];
};
enum { B_BOUNDS, B_TOL, B_CF, B_SOLVER, B_KKT, B_EXPAND, N_BIND };
static const struct binding BINDINGS[N_BIND] = {
  {G_BOUNDS, 0, 4, {0}, {"lbx", "ubx", "lbg", "ubg"}},
  {G_TOL, 0, N_TOL, {0}, {"feasible_tol", "acc_pr", "acc_du", "acc_comp"}},
  {G_CF, 1, 2, {"p"}, {"x0", "violation"}},
  {G_SOLVER, 6, 4, {"x0", "p", "lbx", "ubx", "lbg", "ubg"}, {"x", "g", "lam_x", "lam_g"}},
  {G_KKT, 4, 3, {"x", "p", "lam_x", "lam_g"}, {"pr_inf", "du_inf", "comp_inf"}},
  {G_EXPAND, 2, 1, {"x", "p"}, {"x_full"}},
};

/* The vectors kept in the workspace: full decision vectors (X0: the closed form, X: the
 * answer) and the SQP's reduced ones (XR0, XR, LAMX). */
enum { V_P, V_X0, V_X, V_XR0, V_XR, V_G, V_LAMX, V_LAMG, V_SCALAR, N_VEC };
#define N_SCALAR 4 /* violation, pr_inf, du_inf, comp_inf */

struct layout {
  int ok;
  casadi_int in_idx[N_BIND][MAX_IO], out_idx[N_BIND][MAX_IO];
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_p, n_x, n_r, n_g;
  size_t off_arg, off_res, off_iw, off_w, off_vec[N_VEC], total;
  casadi_real lbx[HEXOPT_SERIAL_N_XR], ubx[HEXOPT_SERIAL_N_XR], lbg[MAX_NG], ubg[MAX_NG], tol[N_TOL];
};

struct ws {
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w, *v[N_VEC];
};

static casadi_int nnz(const casadi_int *sp) {
  if (!sp) return -1;
  if (sp[1] > 0 && sp[2] == 1) return sp[0] * sp[1]; /* compact dense pattern */
  return sp[2 + sp[1]];
}

static casadi_int find(gen_count n, gen_name name, const char *what) {
  casadi_int i, k = n();
  for (i = 0; i < k; ++i) {
    const char *s = name(i);
    if (s && strcmp(s, what) == 0) return i;
  }
  return -1;
}

static casadi_int nnz_in(int g, const char *what) {
  casadi_int i = find(GENS[g].n_in, GENS[g].name_in, what);
  return i < 0 ? -1 : nnz(GENS[g].sp_in(i));
}

static casadi_int nnz_out(int g, const char *what) {
  casadi_int i = find(GENS[g].n_out, GENS[g].name_out, what);
  return i < 0 ? -1 : nnz(GENS[g].sp_out(i));
}

static size_t align_up(size_t n) { return (n + ALIGN - 1) / ALIGN * ALIGN; }

static int sizes_agree(const struct layout *L) {
  casadi_int nx = L->n_x, nr = L->n_r, np = L->n_p, ng = L->n_g;
  int k;
  for (k = 0; k < N_TOL; ++k)
    if (nnz_out(G_TOL, BINDINGS[B_TOL].out[k]) != 1) return 0;
  return np == HEXOPT_SERIAL_N_P && nx == HEXOPT_SERIAL_N_X && nr == HEXOPT_SERIAL_N_XR
    && ng > 0 && ng <= MAX_NG
    && nnz_in(G_SOLVER, "lbx") == nr && nnz_in(G_SOLVER, "ubx") == nr
    && nnz_in(G_SOLVER, "ubg") == ng && nnz_in(G_SOLVER, "p") == np
    && nnz_out(G_SOLVER, "x") == nr && nnz_out(G_SOLVER, "g") == ng
    && nnz_out(G_SOLVER, "lam_x") == nr && nnz_out(G_SOLVER, "lam_g") == ng
    && nnz_in(G_CF, "p") == np && nnz_out(G_CF, "violation") == 1
    && nnz_out(G_BOUNDS, "lbx") == nr && nnz_out(G_BOUNDS, "ubx") == nr
    && nnz_out(G_BOUNDS, "lbg") == ng && nnz_out(G_BOUNDS, "ubg") == ng
    && nnz_in(G_KKT, "x") == nr && nnz_in(G_KKT, "p") == np
    && nnz_in(G_KKT, "lam_x") == nr && nnz_in(G_KKT, "lam_g") == ng
    && nnz_out(G_KKT, "pr_inf") == 1 && nnz_out(G_KKT, "du_inf") == 1
    && nnz_out(G_KKT, "comp_inf") == 1
    && nnz_in(G_EXPAND, "x") == nr && nnz_in(G_EXPAND, "p") == np
    && nnz_out(G_EXPAND, "x_full") == nx;
}

static void carve(const struct layout *L, void *work, struct ws *W) {
  char *base = (char *)(((uintptr_t)work + ALIGN - 1) / ALIGN * ALIGN);
  int k;
  W->arg = (const casadi_real **)(void *)(base + L->off_arg);
  W->res = (casadi_real **)(void *)(base + L->off_res);
  W->iw = (casadi_int *)(void *)(base + L->off_iw);
  W->w = (casadi_real *)(void *)(base + L->off_w);
  for (k = 0; k < N_VEC; ++k) W->v[k] = (casadi_real *)(void *)(base + L->off_vec[k]);
}

/* Evaluate binding b: in[k] feeds its k-th named input, out[k] receives its k-th named output;
 * the other inputs are NULL (CasADi's defaults), the other outputs are not computed. */
static int call(const struct layout *L, int b, struct ws *W, const casadi_real *const *in,
                casadi_real *const *out) {
  const struct binding *B = &BINDINGS[b];
  const struct gen *G = &GENS[B->g];
  casadi_int i, n_in = G->n_in(), n_out = G->n_out();
  int k, mem, ret;
  for (i = 0; i < n_in; ++i) W->arg[i] = 0;
  for (i = 0; i < n_out; ++i) W->res[i] = 0;
  for (k = 0; k < B->n_in; ++k) W->arg[L->in_idx[b][k]] = in[k];
  for (k = 0; k < B->n_out; ++k) W->res[L->out_idx[b][k]] = out[k];
  mem = G->checkout();
  if (mem < 0) return HEXOPT_SERIAL_ERR_MEM;
  ret = G->eval(W->arg, W->res, W->iw, W->w, mem);
  G->release(mem);
  return ret ? HEXOPT_SERIAL_ERR_SOLVER : HEXOPT_SERIAL_OK;
}

static int resolve(struct layout *L) {
  int b, k;
  for (b = 0; b < N_BIND; ++b) {
    const struct binding *B = &BINDINGS[b];
    const struct gen *G = &GENS[B->g];
    for (k = 0; k < B->n_in; ++k)
      if ((L->in_idx[b][k] = find(G->n_in, G->name_in, B->in[k])) < 0) return 0;
    for (k = 0; k < B->n_out; ++k)
      if ((L->out_idx[b][k] = find(G->n_out, G->name_out, B->out[k])) < 0) return 0;
  }
  return 1;
}

static void place(struct layout *L) {
  casadi_int len[N_VEC];
  size_t off = 0;
  int k;
  len[V_P] = L->n_p;
  len[V_X0] = len[V_X] = L->n_x;
  len[V_XR0] = len[V_XR] = len[V_LAMX] = L->n_r;
  len[V_G] = len[V_LAMG] = L->n_g;
  len[V_SCALAR] = N_SCALAR;
  L->off_arg = off; off = align_up(off + (size_t)L->sz_arg * sizeof(const casadi_real *));
  L->off_res = off; off = align_up(off + (size_t)L->sz_res * sizeof(casadi_real *));
  L->off_iw = off; off = align_up(off + (size_t)L->sz_iw * sizeof(casadi_int));
  L->off_w = off; off = align_up(off + (size_t)L->sz_w * sizeof(casadi_real));
  for (k = 0; k < N_VEC; ++k) {
    L->off_vec[k] = off;
    off = align_up(off + (size_t)len[k] * sizeof(casadi_real));
  }
  L->total = off + ALIGN; /* room to align the caller's pointer */
}

/* The constant functions' outputs (bounds, tolerances), evaluated once in a stack workspace
 * (they need no work arrays beyond the argument and result pointers). */
static int load_constants(struct layout *L) {
  const casadi_real *arg[MAX_IO];
  casadi_real *res[MAX_IO];
  casadi_real *bounds[] = {L->lbx, L->ubx, L->lbg, L->ubg};
  casadi_real *tol[] = {L->tol, L->tol + 1, L->tol + 2, L->tol + 3};
  struct ws W;
  memset(&W, 0, sizeof W);
  W.arg = arg;
  W.res = res;
  return call(L, B_BOUNDS, &W, 0, bounds) == HEXOPT_SERIAL_OK
    && call(L, B_TOL, &W, 0, tol) == HEXOPT_SERIAL_OK;
}

static const struct layout *get_layout(void) {
  static struct layout L;
  casadi_int a, r, iw, w;
  int g;
  if (L.ok) return &L;
  memset(&L, 0, sizeof L);
  for (g = 0; g < N_GEN; ++g) {
    if (GENS[g].work(&a, &r, &iw, &w)) return 0;
    if (GENS[g].n_in() > MAX_IO || GENS[g].n_out() > MAX_IO) return 0;
    if (a < GENS[g].n_in()) a = GENS[g].n_in();
    if (r < GENS[g].n_out()) r = GENS[g].n_out();
    if ((g == G_BOUNDS || g == G_TOL) && (iw > 0 || w > 0)) return 0;
    if (a > L.sz_arg) L.sz_arg = a;
    if (r > L.sz_res) L.sz_res = r;
    if (iw > L.sz_iw) L.sz_iw = iw;
    if (w > L.sz_w) L.sz_w = w;
  }
  L.n_p = nnz_in(G_SOLVER, "p");
  L.n_x = nnz_out(G_CF, "x0");
  L.n_r = nnz_in(G_SOLVER, "x0");
  L.n_g = nnz_in(G_SOLVER, "lbg");
  if (!sizes_agree(&L) || !resolve(&L) || !load_constants(&L)) return 0;
  place(&L);
  L.ok = 1;
  return &L;
}

int hexopt_serial_sizes(int *n_p, int *n_x, int *n_g, int *n_info) {
  const struct layout *L = get_layout();
  if (!L) return HEXOPT_SERIAL_ERR_ARG;
  if (n_p) *n_p = (int)L->n_p;
  if (n_x) *n_x = (int)L->n_x;
  if (n_g) *n_g = (int)L->n_g;
  if (n_info) *n_info = HEXOPT_SERIAL_N_INFO;
  return HEXOPT_SERIAL_OK;
}

size_t hexopt_serial_work_bytes(void) {
  const struct layout *L = get_layout();
  return L ? L->total : 0;
}

const char *hexopt_serial_status_name(int status) {
  switch (status) {
    case HEXOPT_SERIAL_OK: return "Levelled";
    case HEXOPT_SERIAL_ERR_ARG: return "Invalid_Argument";
    case HEXOPT_SERIAL_ERR_SOLVER: return "Solver_Returned_Error";
    case HEXOPT_SERIAL_ERR_NONFINITE: return "Non_Finite_Solution";
    case HEXOPT_SERIAL_ERR_KKT: return "KKT_Check_Failed";
    case HEXOPT_SERIAL_ERR_MEM: return "No_Solver_Memory";
    case HEXOPT_SERIAL_NOT_STARTED: return "Closed_Form_Outside_Limits";
    default: return "Unknown_Status";
  }
}

static int all_finite(const casadi_real *v, casadi_int n) {
  casadi_int i;
  for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

/* The closed form on W->v[V_P] into W->v[V_X0], its violation into W->v[V_SCALAR][0]. */
static int closed_form(const struct layout *L, struct ws *W) {
  const casadi_real *in[] = {W->v[V_P]};
  casadi_real *out[] = {W->v[V_X0], W->v[V_SCALAR]};
  int ret = call(L, B_CF, W, in, out);
  if (ret) return ret;
  /* NaN fails the test too: a foot the closed form cannot place is no start */
  if (!all_finite(W->v[V_X0], L->n_x) || !(W->v[V_SCALAR][0] <= L->tol[0]))
    return HEXOPT_SERIAL_NOT_STARTED;
  return HEXOPT_SERIAL_OK;
}

/* The reduced warm start (the closed form's t and s, clipped into the bounds). */
static void reduce_start(const struct layout *L, struct ws *W) {
  const casadi_real *x0 = W->v[V_X0];
  casadi_real *xr0 = W->v[V_XR0];
  casadi_int i;
  for (i = 0; i < 3; ++i) xr0[HEXOPT_SERIAL_XR_T + i] = x0[HEXOPT_SERIAL_X_T + i];
  xr0[HEXOPT_SERIAL_XR_S] = x0[HEXOPT_SERIAL_X_S];
  for (i = 0; i < L->n_r; ++i) xr0[i] = fmin(fmax(xr0[i], L->lbx[i]), L->ubx[i]);
}

/* The SQP from the closed form, the KKT check of its answer, its full decision vector. */
static int level(const struct layout *L, struct ws *W) {
  casadi_real *xr = W->v[V_XR], *kkt = W->v[V_SCALAR] + 1;
  int ret;
  reduce_start(L, W);
  {
    const casadi_real *in[] = {W->v[V_XR0], W->v[V_P], L->lbx, L->ubx, L->lbg, L->ubg};
    casadi_real *out[] = {xr, W->v[V_G], W->v[V_LAMX], W->v[V_LAMG]};
    if ((ret = call(L, B_SOLVER, W, in, out))) return ret;
  }
  if (!all_finite(xr, L->n_r) || !all_finite(W->v[V_LAMX], L->n_r) || !all_finite(W->v[V_LAMG], L->n_g))
    return HEXOPT_SERIAL_ERR_NONFINITE;
  {
    const casadi_real *in[] = {xr, W->v[V_P]};
    casadi_real *out[] = {W->v[V_X]};
    if ((ret = call(L, B_EXPAND, W, in, out))) return ret;
  }
  if (!all_finite(W->v[V_X], L->n_x)) return HEXOPT_SERIAL_ERR_NONFINITE;
  {
    const casadi_real *in[] = {xr, W->v[V_P], W->v[V_LAMX], W->v[V_LAMG]};
    casadi_real *out[] = {kkt, kkt + 1, kkt + 2};
    if ((ret = call(L, B_KKT, W, in, out))) return ret;
  }
  if (!all_finite(kkt, 3)) return HEXOPT_SERIAL_ERR_NONFINITE;
  if (kkt[0] <= L->tol[1] && kkt[1] <= L->tol[2] && kkt[2] <= L->tol[3]) return HEXOPT_SERIAL_OK;
  return HEXOPT_SERIAL_ERR_KKT;
}

static void load_p(const struct layout *L, struct ws *W, const double *p) {
  casadi_int i;
  for (i = 0; i < L->n_p; ++i) W->v[V_P][i] = (casadi_real)p[i];
}

int hexopt_serial_level(const double *p, double *x_out, double *info, void *work, size_t work_bytes) {
  const struct layout *L = get_layout();
  struct ws W;
  const casadi_real *x;
  casadi_int i;
  int ret, k;

  if (!L || !p || !x_out || !work || work_bytes < L->total) return HEXOPT_SERIAL_ERR_ARG;
  carve(L, work, &W);
  load_p(L, &W, p);
  W.v[V_P][HEXOPT_SERIAL_P_TILT_WEIGHT] = 0;   /* the level phase: w fixed, */
  W.v[V_P][HEXOPT_SERIAL_P_MARGIN_WEIGHT] = 1; /* the smallest margin maximised */
  for (k = 0; k < N_SCALAR; ++k) W.v[V_SCALAR][k] = NAN;
  ret = closed_form(L, &W);
  x = W.v[V_X0];
  if (ret == HEXOPT_SERIAL_OK) {
    memcpy(W.v[V_X], W.v[V_X0], (size_t)L->n_x * sizeof(casadi_real)); /* the answer until expanded */
    ret = level(L, &W);
    x = W.v[V_X];
  }
  for (i = 0; i < L->n_x; ++i) x_out[i] = (double)x[i];
  if (info) {
    for (k = 0; k < 3; ++k) info[HEXOPT_SERIAL_INFO_PR_INF + k] = (double)W.v[V_SCALAR][1 + k];
    info[HEXOPT_SERIAL_INFO_CF_VIOLATION] = (double)W.v[V_SCALAR][0];
  }
  return ret;
}

int hexopt_serial_closed_form(const double *p, double *x_out, double *violation, void *work,
                              size_t work_bytes) {
  const struct layout *L = get_layout();
  struct ws W;
  casadi_int i;
  int ret;

  if (!L || !p || !x_out || !work || work_bytes < L->total) return HEXOPT_SERIAL_ERR_ARG;
  carve(L, work, &W);
  load_p(L, &W, p);
  ret = closed_form(L, &W);
  for (i = 0; i < L->n_x; ++i) x_out[i] = (double)W.v[V_X0][i];
  if (violation) *violation = (double)W.v[V_SCALAR][0];
  return ret;
}
