/* hexopt_serial.c - the 3-DOF level phase around the CasADi-generated functions.
 *
 * Hand-written (never generated); see hexopt_serial.h for the interface, hexopt_gen.h for how
 * the generated functions are called. The generated file serial_gen.c provides six functions
 * (names in hexopt/compiled/serial_abi.py):
 *   serial_solver       sqpmethod + DAQP over x_r = (t, s), the level phase with the joints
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
#include <string.h>

#include "serial_gen.h"
#include "hexopt_gen.h"
#include "hexopt_serial.h"

enum { G_SOLVER, G_CF, G_BOUNDS, G_KKT, G_TOL, G_EXPAND, N_GEN };
static const struct gen GENS[N_GEN] = {
  GEN(serial_solver), GEN(serial_closed_form), GEN(serial_bounds), GEN(serial_kkt),
  GEN(serial_tolerances), GEN(serial_expand),
};

#define N_TOL 4   /* feasible_tol, acc_pr, acc_du, acc_comp */
#define MAX_NG 256

enum { B_BOUNDS, B_TOL, B_CF, B_SOLVER, B_KKT, B_EXPAND, N_BIND };
static const struct binding BINDINGS[N_BIND] = {
  {G_BOUNDS, 0, {0}, 4, {"lbx", "ubx", "lbg", "ubg"}},
  {G_TOL, 0, {0}, N_TOL, {"feasible_tol", "acc_pr", "acc_du", "acc_comp"}},
  {G_CF, 1, {"p"}, 2, {"x0", "violation"}},
  {G_SOLVER, 6, {"x0", "p", "lbx", "ubx", "lbg", "ubg"}, 4, {"x", "g", "lam_x", "lam_g"}},
  {G_KKT, 4, {"x", "p", "lam_x", "lam_g"}, 3, {"pr_inf", "du_inf", "comp_inf"}},
  {G_EXPAND, 2, {"x", "p"}, 1, {"x_full"}},
};

/* The vectors kept in the workspace: full decision vectors (X0: the closed form, X: the
 * answer) and the SQP's reduced ones (XR0, XR, LAMX). */
enum { V_P, V_X0, V_X, V_XR0, V_XR, V_G, V_LAMX, V_LAMG, V_SCALAR, N_VEC };
#define N_SCALAR 4 /* violation, pr_inf, du_inf, comp_inf */

struct layout {
  int ok;
  struct binding_idx idx[N_BIND];
  struct gen_sizes sz;
  casadi_int n_p, n_x, n_r, n_g;
  struct gen_place place;
  casadi_real lbx[HEXOPT_SERIAL_N_XR], ubx[HEXOPT_SERIAL_N_XR], lbg[MAX_NG], ubg[MAX_NG], tol[N_TOL];
};

static casadi_int nnz_in(int g, const char *what) { return gen_nnz_in(&GENS[g], what); }
static casadi_int nnz_out(int g, const char *what) { return gen_nnz_out(&GENS[g], what); }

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

static void carve(const struct layout *L, void *work, struct gen_ws *W) {
  gen_carve(&L->place, N_VEC, work, W);
}

/* Evaluate binding b (gen_call) in workspace W. */
static int call(const struct layout *L, int b, struct gen_ws *W, const casadi_real *const *in,
                casadi_real *const *out) {
  int ret = gen_call(&GENS[BINDINGS[b].g], &BINDINGS[b], &L->idx[b], W->arg, W->res, W->iw, W->w, in, out);
  if (ret == GEN_ERR_MEM) return HEXOPT_SERIAL_ERR_MEM;
  return ret ? HEXOPT_SERIAL_ERR_SOLVER : HEXOPT_SERIAL_OK;
}

static int place(struct layout *L) {
  casadi_int len[N_VEC];
  len[V_P] = L->n_p;
  len[V_X0] = len[V_X] = L->n_x;
  len[V_XR0] = len[V_XR] = len[V_LAMX] = L->n_r;
  len[V_G] = len[V_LAMG] = L->n_g;
  len[V_SCALAR] = N_SCALAR;
  return gen_place_work(&L->sz, len, N_VEC, &L->place);
}

/* The constant functions' outputs (bounds, tolerances), evaluated once in a stack workspace
 * (they need no work arrays beyond the argument and result pointers). */
static int load_constants(struct layout *L) {
  const casadi_real *arg[GEN_MAX_IO];
  casadi_real *res[GEN_MAX_IO];
  casadi_real *bounds[] = {L->lbx, L->ubx, L->lbg, L->ubg};
  casadi_real *tol[] = {L->tol, L->tol + 1, L->tol + 2, L->tol + 3};
  struct gen_ws W;
  memset(&W, 0, sizeof W);
  W.arg = arg;
  W.res = res;
  return call(L, B_BOUNDS, &W, 0, bounds) == HEXOPT_SERIAL_OK
    && call(L, B_TOL, &W, 0, tol) == HEXOPT_SERIAL_OK;
}

static const struct layout *get_layout(void) {
  static struct layout L;
  static const int constants[] = {G_BOUNDS, G_TOL}; /* evaluated on the stack: no work arrays */
  casadi_int a, r, iw, w;
  int k;
  if (L.ok) return &L;
  memset(&L, 0, sizeof L);
  if (!gen_work_sizes(GENS, N_GEN, &L.sz)) return 0;
  for (k = 0; k < 2; ++k)
    if (GENS[constants[k]].work(&a, &r, &iw, &w) || iw > 0 || w > 0) return 0;
  L.n_p = nnz_in(G_SOLVER, "p");
  L.n_x = nnz_out(G_CF, "x0");
  L.n_r = nnz_in(G_SOLVER, "x0");
  L.n_g = nnz_in(G_SOLVER, "lbg");
  if (!sizes_agree(&L) || !gen_resolve(GENS, BINDINGS, N_BIND, L.idx) || !load_constants(&L)) return 0;
  if (!place(&L)) return 0;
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
  return L ? L->place.total : 0;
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
static int closed_form(const struct layout *L, struct gen_ws *W) {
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
static void reduce_start(const struct layout *L, struct gen_ws *W) {
  const casadi_real *x0 = W->v[V_X0];
  casadi_real *xr0 = W->v[V_XR0];
  casadi_int i;
  for (i = 0; i < 3; ++i) xr0[HEXOPT_SERIAL_XR_T + i] = x0[HEXOPT_SERIAL_X_T + i];
  xr0[HEXOPT_SERIAL_XR_S] = x0[HEXOPT_SERIAL_X_S];
  for (i = 0; i < L->n_r; ++i) xr0[i] = fmin(fmax(xr0[i], L->lbx[i]), L->ubx[i]);
}

/* The SQP from the closed form, the KKT check of its answer, its full decision vector. */
static int level(const struct layout *L, struct gen_ws *W) {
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

static void load_p(const struct layout *L, struct gen_ws *W, const double *p) {
  casadi_int i;
  for (i = 0; i < L->n_p; ++i) W->v[V_P][i] = (casadi_real)p[i];
}

int hexopt_serial_level(const double *p, double *x_out, double *info, void *work, size_t work_bytes) {
  const struct layout *L = get_layout();
  struct gen_ws W;
  const casadi_real *x;
  casadi_int i;
  int ret, k;

  if (!L || !p || !x_out || !work || work_bytes < L->place.total) return HEXOPT_SERIAL_ERR_ARG;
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
  struct gen_ws W;
  casadi_int i;
  int ret;

  if (!L || !p || !x_out || !work || work_bytes < L->place.total) return HEXOPT_SERIAL_ERR_ARG;
  carve(L, work, &W);
  load_p(L, &W, p);
  ret = closed_form(L, &W);
  for (i = 0; i < L->n_x; ++i) x_out[i] = (double)W.v[V_X0][i];
  if (violation) *violation = (double)W.v[V_SCALAR][0];
  return ret;
}
