/* hexopt_level.c - set-up, warm start, solve, check and result, around the CasADi-generated
 * functions.
 *
 * Hand-written (never generated); see hexopt_level.h for the interface. The generated file
 * levelling_gen.c provides eight functions (names in hexopt/compiled/abi.py):
 *   levelling_solver      sqpmethod + qrqp: (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0)
 *                         -> (x, f, g, lam_x, lam_g, lam_p)
 *   levelling_warm_start  p -> x0        levelling_cold_start  p -> x0
 *   levelling_bounds      -> (lbx, ubx, lbg, ubg)
 *   levelling_kkt         (x, p, lam_x, lam_g) -> (pr_inf, du_inf, comp_inf)
 *   levelling_tolerances  -> (tol_pr, tol_du, acc_pr, acc_du, acc_comp)
 *   levelling_setup       (knees, hips, up) -> (p, downhill, inputs_ok)
 *   levelling_result      (x, p) -> (knees, achieved_normal, residual_tilt, reachable)
 *   levelling_sag_aim     (knees0, knees1, hips, up, sag) -> aimed_up: one pass of the sag aim
 * Inputs and outputs are looked up by name and every vector is sized from the function's
 * own sparsity pattern (the compact dense form {nrow, ncol, 1} included), so a change of the
 * formulation cannot silently make this file read past an array.
 *
 * The generated sqpmethod returns 0 even when it stops at max_iter or after a failed QP, and
 * exposes neither its iteration count nor a success flag. So the solution is checked here:
 * finite, and a KKT point (primal and dual residuals, complementarity) within tolerance.
 * One case is known exactly: when the solver returns its start unchanged with the
 * multipliers still zero, its own convergence test (pr_inf < tol_pr, du_inf < tol_du, tighter
 * than the acceptance) passed before the first iteration, complementarity is zero, and the
 * KKT check would only repeat it: it is skipped, and the iterations are 0. (Any iteration
 * moves x by the step or the multipliers to the QP's.)
 *
 * The bounds and tolerances are constants of the model: evaluated once, with the layout.
 */
#include <math.h>
#include <string.h>

#include "levelling_gen.h"
#include "hexopt_gen.h"
#include "hexopt_level.h"

enum { G_SOLVER, G_WARM, G_COLD, G_BOUNDS, G_KKT, G_TOL, G_SETUP, G_RESULT, G_SAG, N_GEN };
static const struct gen GENS[N_GEN] = {
  GEN(levelling_solver), GEN(levelling_warm_start), GEN(levelling_cold_start),
  GEN(levelling_bounds), GEN(levelling_kkt), GEN(levelling_tolerances),
  GEN(levelling_setup), GEN(levelling_result), GEN(levelling_sag_aim),
};

/* The real vectors kept in the workspace: the input, p, the set-up's downhill index and
 * input flag, the start, the solver's outputs, the KKT residuals, the result function's
 * outputs, and the sag aim's inputs and output (hexopt_solve_sag; hexopt_solve leaves them). */
enum { V_IN, V_P, V_AUX, V_X0, V_X, V_G, V_LAMX, V_LAMG, V_KKT, V_RES, V_AIM, N_VEC };
/* V_AIM: knees0 (6), knees1 (6), hips (6), up (3), sag (3), aimed_up (3) */
enum { A_KNEES0 = 0, A_KNEES1 = 6, A_HIPS = 12, A_UP = 18, A_SAG = 21, A_AIMED = 24, N_AIM = 27 };
#define N_AUX 2          /* downhill, inputs_ok */
#define N_RES_GEN 11     /* knees (6), achieved_normal (3), residual_tilt, reachable */
/* levelling_tolerances' outputs */
enum { T_TOL_PR, T_TOL_DU, T_ACC_PR, T_ACC_DU, T_ACC_COMP, N_TOL };
#define MAX_CONST 128 /* room for the constant functions' outputs and work */

/* The uses of the generated functions (resolved to indices once, in get_layout). */
enum { B_BOUNDS, B_TOL, B_WARM, B_COLD, B_SOLVER, B_KKT, B_SETUP, B_RESULT, B_SAG, N_BIND };
static const struct binding BINDINGS[N_BIND] = {
  {G_BOUNDS, 0, {0}, 4, {"lbx", "ubx", "lbg", "ubg"}},
  {G_TOL, 0, {0}, N_TOL, {"tol_pr", "tol_du", "acc_pr", "acc_du", "acc_comp"}},
  {G_WARM, 1, {"p"}, 1, {"x0"}},
  {G_COLD, 1, {"p"}, 1, {"x0"}},
  {G_SOLVER, 6, {"x0", "p", "lbx", "ubx", "lbg", "ubg"}, 4, {"x", "g", "lam_x", "lam_g"}},
  {G_KKT, 4, {"x", "p", "lam_x", "lam_g"}, 3, {"pr_inf", "du_inf", "comp_inf"}},
  {G_SETUP, 3, {"knees", "hips", "up"}, 3, {"p", "downhill", "inputs_ok"}},
  {G_RESULT, 2, {"x", "p"}, 4, {"knees", "achieved_normal", "residual_tilt", "reachable"}},
  {G_SAG, 5, {"knees0", "knees1", "hips", "up", "sag"}, 1, {"aimed_up"}},
};

struct layout {
  int ok;
  struct binding_idx idx[N_BIND];
  struct gen_sizes sz;
  casadi_int n_p, n_x, n_g;
  casadi_int vec_len[N_VEC];
  struct gen_place place;
  /* constants: lbx, ubx [n_x], lbg, ubg [n_g], tolerances [N_TOL] */
  casadi_real cst[MAX_CONST];
  const casadi_real *lbx, *ubx, *lbg, *ubg, *tol;
};

static casadi_int nnz_in(int g, const char *what) { return gen_nnz_in(&GENS[g], what); }
static casadi_int nnz_out(int g, const char *what) { return gen_nnz_out(&GENS[g], what); }

/* Every vector passed between the functions agrees with the solver's sizes and with the
 * layout macros of hexopt_level.h. */
static int sizes_agree(const struct layout *L) {
  casadi_int nx = L->n_x, np = L->n_p, ng = L->n_g;
  int k;
  for (k = 0; k < N_TOL; ++k)
    if (nnz_out(G_TOL, BINDINGS[B_TOL].out[k]) != 1) return 0;
  return np == HEXOPT_N_P && nx == HEXOPT_N_X && ng >= 0
    && nnz_in(G_SOLVER, "lbx") == nx && nnz_in(G_SOLVER, "ubx") == nx
    && nnz_in(G_SOLVER, "ubg") == ng
    && nnz_out(G_SOLVER, "x") == nx && nnz_out(G_SOLVER, "g") == ng
    && nnz_out(G_SOLVER, "lam_x") == nx && nnz_out(G_SOLVER, "lam_g") == ng
    && nnz_in(G_WARM, "p") == np && nnz_out(G_WARM, "x0") == nx
    && nnz_in(G_COLD, "p") == np && nnz_out(G_COLD, "x0") == nx
    && nnz_out(G_BOUNDS, "lbx") == nx && nnz_out(G_BOUNDS, "ubx") == nx
    && nnz_out(G_BOUNDS, "lbg") == ng && nnz_out(G_BOUNDS, "ubg") == ng
    && nnz_in(G_KKT, "x") == nx && nnz_in(G_KKT, "p") == np
    && nnz_in(G_KKT, "lam_x") == nx && nnz_in(G_KKT, "lam_g") == ng
    && nnz_out(G_KKT, "pr_inf") == 1 && nnz_out(G_KKT, "du_inf") == 1
    && nnz_out(G_KKT, "comp_inf") == 1
    && nnz_in(G_SETUP, "knees") == HEXOPT_N_LEGS && nnz_in(G_SETUP, "hips") == HEXOPT_N_LEGS
    && nnz_in(G_SETUP, "up") == 3 && nnz_out(G_SETUP, "p") == np
    && nnz_out(G_SETUP, "downhill") == 1 && nnz_out(G_SETUP, "inputs_ok") == 1
    && nnz_in(G_RESULT, "x") == nx && nnz_in(G_RESULT, "p") == np
    && nnz_out(G_RESULT, "knees") == HEXOPT_R_TARGET_NORMAL - HEXOPT_R_KNEES
    && nnz_out(G_RESULT, "achieved_normal") == HEXOPT_R_RESIDUAL_TILT - HEXOPT_R_ACHIEVED_NORMAL
    && nnz_out(G_RESULT, "residual_tilt") == 1 && nnz_out(G_RESULT, "reachable") == 1
    && nnz_in(G_SAG, "knees0") == HEXOPT_N_LEGS && nnz_in(G_SAG, "knees1") == HEXOPT_N_LEGS
    && nnz_in(G_SAG, "hips") == HEXOPT_N_LEGS && nnz_in(G_SAG, "up") == 3
    && nnz_in(G_SAG, "sag") == HEXOPT_N_SAG && nnz_out(G_SAG, "aimed_up") == 3
    && 2 * nx + 2 * ng + N_TOL <= MAX_CONST;
}

/* Evaluate a constant function (no inputs) with small local buffers. */
static int eval_constant(int b, const struct binding_idx *I, casadi_real *const *out) {
  const struct gen *G = &GENS[BINDINGS[b].g];
  const casadi_real *arg[GEN_MAX_IO];
  casadi_real *res[GEN_MAX_IO], w[MAX_CONST];
  casadi_int iw[MAX_CONST], a, r, niw, nw, i;
  int k, mem, ret;
  if (G->work(&a, &r, &niw, &nw) || a > GEN_MAX_IO || r > GEN_MAX_IO || niw > MAX_CONST || nw > MAX_CONST)
    return 1;
  for (i = 0; i < GEN_MAX_IO; ++i) { arg[i] = 0; res[i] = 0; }
  for (k = 0; k < BINDINGS[b].n_out; ++k) res[I->out[k]] = out[k];
  mem = G->checkout();
  if (mem < 0) return 1;
  ret = G->eval(arg, res, iw, w, mem);
  G->release(mem);
  return ret;
}

static int load_constants(struct layout *L) {
  casadi_real *c = L->cst;
  casadi_real *bounds[4], *tol[N_TOL];
  int k;
  L->lbx = c; L->ubx = c + L->n_x; L->lbg = c + 2 * L->n_x; L->ubg = L->lbg + L->n_g;
  L->tol = L->ubg + L->n_g;
  bounds[0] = c; bounds[1] = c + L->n_x; bounds[2] = c + 2 * L->n_x; bounds[3] = bounds[2] + L->n_g;
  for (k = 0; k < N_TOL; ++k) tol[k] = c + 2 * L->n_x + 2 * L->n_g + k;
  if (eval_constant(B_BOUNDS, &L->idx[B_BOUNDS], bounds)) return 0;
  if (eval_constant(B_TOL, &L->idx[B_TOL], tol)) return 0;
  return 1;
}

/* Sizes from the generated code, checked for consistency, and the constants; computed once. */
static const struct layout *get_layout(void) {
  static struct layout L;
  if (L.ok) return &L;
  memset(&L, 0, sizeof L);
  if (!gen_work_sizes(GENS, N_GEN, &L.sz)) return 0;
  L.n_p = nnz_in(G_SOLVER, "p");
  L.n_x = nnz_in(G_SOLVER, "x0");
  L.n_g = nnz_in(G_SOLVER, "lbg");
  if (!sizes_agree(&L)) return 0;
  if (!gen_resolve(GENS, BINDINGS, N_BIND, L.idx)) return 0;
  if (!load_constants(&L)) return 0;
  L.vec_len[V_IN] = HEXOPT_N_IN;
  L.vec_len[V_P] = L.n_p;
  L.vec_len[V_AUX] = N_AUX;
  L.vec_len[V_X0] = L.vec_len[V_X] = L.vec_len[V_LAMX] = L.n_x;
  L.vec_len[V_G] = L.vec_len[V_LAMG] = L.n_g;
  L.vec_len[V_KKT] = 3;
  L.vec_len[V_RES] = N_RES_GEN;
  L.vec_len[V_AIM] = N_AIM;
  if (!gen_place_work(&L.sz, L.vec_len, N_VEC, &L.place)) return 0;
  L.ok = 1;
  return &L;
}

static void carve(const struct layout *L, void *work, struct gen_ws *W) {
  gen_carve(&L->place, N_VEC, work, W);
}

/* Evaluate binding b: in[k] feeds the binding's k-th named input, out[k] receives its k-th
 * named output. */
static int call(const struct layout *L, int b, struct gen_ws *W, const casadi_real *const *in,
                casadi_real *const *out) {
  int ret = gen_call(&GENS[BINDINGS[b].g], &BINDINGS[b], &L->idx[b], W->arg, W->res, W->iw, W->w, in, out);
  if (ret == GEN_ERR_MEM) return HEXOPT_ERR_MEM;
  return ret ? HEXOPT_ERR_SOLVER : HEXOPT_OK;
}

int hexopt_sizes(int *n_p, int *n_x, int *n_info, int *n_result) {
  const struct layout *L = get_layout();
  if (!L) return HEXOPT_ERR_ARG;
  if (n_p) *n_p = (int)L->n_p;
  if (n_x) *n_x = (int)L->n_x;
  if (n_info) *n_info = HEXOPT_N_INFO;
  if (n_result) *n_result = HEXOPT_N_RESULT;
  return HEXOPT_OK;
}

size_t hexopt_work_bytes(void) {
  const struct layout *L = get_layout();
  return L ? L->place.total : 0;
}

int hexopt_real_size(void) { return (int)sizeof(casadi_real); }

const char *hexopt_status_name(int status) {
  switch (status) {
    case HEXOPT_OK: return "Solve_Succeeded";
    case HEXOPT_ACCEPTABLE: return "Solved_To_Acceptable_Level";
    case HEXOPT_ERR_ARG: return "Invalid_Argument";
    case HEXOPT_ERR_SOLVER: return "Solver_Returned_Error";
    case HEXOPT_ERR_NONFINITE: return "Non_Finite_Solution";
    case HEXOPT_ERR_KKT: return "KKT_Check_Failed";
    case HEXOPT_ERR_MEM: return "No_Solver_Memory";
    case HEXOPT_ERR_INPUT: return "Invalid_Input";
    default: return "Unknown_Status";
  }
}

static int all_finite(const casadi_real *v, casadi_int n) {
  casadi_int i;
  for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

static int same(const casadi_real *a, const casadi_real *b, casadi_int n) {
  casadi_int i;
  for (i = 0; i < n; ++i) if (a[i] != b[i]) return 0;
  return 1;
}

static int all_zero(const casadi_real *a, casadi_int n) {
  casadi_int i;
  for (i = 0; i < n; ++i) if (a[i] != 0) return 0;
  return 1;
}

/* The outcome of one start of the SQP. */
struct nlp_out {
  const casadi_real *x;  /* the answer (in the workspace) */
  double kkt[3];         /* its KKT residuals, NaN when not evaluated */
  int iterations;        /* 0, or -1: iterated, how often is not known */
};

/* The SQP from one start on the parameters in W->v[V_P]. */
static int solve_nlp(const struct layout *L, struct gen_ws *W, int warm, struct nlp_out *o) {
  casadi_real *x0 = W->v[V_X0], *x = W->v[V_X], *g = W->v[V_G], *lx = W->v[V_LAMX];
  casadi_real *lg = W->v[V_LAMG], *kkt = W->v[V_KKT];
  const casadi_real *t = L->tol;
  int ret, k;

  o->x = x;
  o->iterations = -1;
  for (k = 0; k < 3; ++k) o->kkt[k] = NAN;
  {
    const casadi_real *in[] = {W->v[V_P]};
    casadi_real *out[] = {x0};
    if ((ret = call(L, warm ? B_WARM : B_COLD, W, in, out))) { o->x = x0; return ret; }
  }
  {
    const casadi_real *in[] = {x0, W->v[V_P], L->lbx, L->ubx, L->lbg, L->ubg};
    casadi_real *out[] = {x, g, lx, lg};
    if ((ret = call(L, B_SOLVER, W, in, out))) return ret;
  }
  if (!all_finite(x, L->n_x) || !all_finite(g, L->n_g) || !all_finite(lx, L->n_x)
      || !all_finite(lg, L->n_g))
    return HEXOPT_ERR_NONFINITE;
  if (same(x, x0, L->n_x) && all_zero(lx, L->n_x) && all_zero(lg, L->n_g)) {
    o->iterations = 0; /* sqpmethod's own test accepted the start */
    return HEXOPT_OK;
  }
  {
    const casadi_real *in[] = {x, W->v[V_P], lx, lg};
    casadi_real *out[] = {kkt, kkt + 1, kkt + 2};
    if ((ret = call(L, B_KKT, W, in, out))) return ret;
  }
  for (k = 0; k < 3; ++k) o->kkt[k] = (double)kkt[k];
  if (!all_finite(kkt, 3)) return HEXOPT_ERR_NONFINITE;
  if (kkt[0] <= t[T_TOL_PR] && kkt[1] <= t[T_TOL_DU] && kkt[2] <= t[T_ACC_COMP]) return HEXOPT_OK;
  if (kkt[0] <= t[T_ACC_PR] && kkt[1] <= t[T_ACC_DU] && kkt[2] <= t[T_ACC_COMP])
    return HEXOPT_ACCEPTABLE;
  return HEXOPT_ERR_KKT;
}

static void write_info(double *info, const struct nlp_out *o) {
  int k;
  if (!info) return;
  for (k = 0; k < 3; ++k) info[HEXOPT_INFO_PR_INF + k] = o->kkt[k];
  info[HEXOPT_INFO_ITERATIONS] = (double)o->iterations;
}

int hexopt_level(const double *p, double *x_out, int warm, double *info, void *work,
                 size_t work_bytes) {
  const struct layout *L = get_layout();
  struct gen_ws W;
  struct nlp_out o;
  casadi_int i;
  int ret;

  if (!L || !p || !x_out || !work || work_bytes < L->place.total) return HEXOPT_ERR_ARG;
  carve(L, work, &W);
  for (i = 0; i < L->n_p; ++i) W.v[V_P][i] = (casadi_real)p[i];
  ret = solve_nlp(L, &W, warm, &o);
  for (i = 0; i < L->n_x; ++i) x_out[i] = (double)o.x[i];
  write_info(info, &o);
  return ret;
}

int hexopt_warm_start(const double *p, double *x_out, void *work, size_t work_bytes) {
  const struct layout *L = get_layout();
  struct gen_ws W;
  casadi_int i;
  int ret;

  if (!L || !p || !x_out || !work || work_bytes < L->place.total) return HEXOPT_ERR_ARG;
  carve(L, work, &W);
  for (i = 0; i < L->n_p; ++i) W.v[V_P][i] = (casadi_real)p[i];
  {
    const casadi_real *in[] = {W.v[V_P]};
    casadi_real *out[] = {W.v[V_X0]};
    ret = call(L, B_WARM, &W, in, out);
  }
  for (i = 0; i < L->n_x; ++i) x_out[i] = (double)W.v[V_X0][i];
  return ret;
}

int hexopt_solve(const double *knees, const double *hips, const double *up, int warm,
                 double *result, double *info, void *work, size_t work_bytes) {
  const struct layout *L = get_layout();
  struct gen_ws W;
  struct nlp_out o;
  casadi_real *in, *aux, *res, *p;
  int ret, k;

  if (!L || !knees || !hips || !up || !result || !work || work_bytes < L->place.total)
    return HEXOPT_ERR_ARG;
  carve(L, work, &W);
  for (k = 0; k < HEXOPT_N_RESULT; ++k) result[k] = NAN; /* until there is a result */
  in = W.v[V_IN];
  aux = W.v[V_AUX];
  res = W.v[V_RES];
  p = W.v[V_P];
  for (k = 0; k < HEXOPT_N_LEGS; ++k) {
    in[HEXOPT_IN_KNEES + k] = (casadi_real)knees[k];
    in[HEXOPT_IN_HIPS + k] = (casadi_real)hips[k];
  }
  for (k = 0; k < 3; ++k) in[HEXOPT_IN_UP + k] = (casadi_real)up[k];
  {
    const casadi_real *args[] = {in + HEXOPT_IN_KNEES, in + HEXOPT_IN_HIPS, in + HEXOPT_IN_UP};
    casadi_real *outs[] = {p, aux, aux + 1};
    if ((ret = call(L, B_SETUP, &W, args, outs))) return ret;
  }
  if (!(aux[1] > 0.5)) { /* NaN fails too */
    o.iterations = 0; /* nothing was solved */
    for (k = 0; k < 3; ++k) o.kkt[k] = NAN;
    write_info(info, &o);
    return HEXOPT_ERR_INPUT;
  }
  ret = solve_nlp(L, &W, warm, &o);
  if (ret < 0) ret = solve_nlp(L, &W, !warm, &o); /* the other start (a stall beyond the envelope) */
  write_info(info, &o);
  if (ret < 0) return ret;
  {
    const casadi_real *args[] = {o.x, p};
    casadi_real *outs[] = {res, res + 6, res + 9, res + 10};
    int r = call(L, B_RESULT, &W, args, outs);
    if (r) return r;
  }
  for (k = 0; k < HEXOPT_N_LEGS; ++k) result[HEXOPT_R_KNEES + k] = (double)res[k];
  for (k = 0; k < 3; ++k) {
    result[HEXOPT_R_TARGET_NORMAL + k] = (double)p[HEXOPT_P_TARGET_NORMAL + k];
    result[HEXOPT_R_ACHIEVED_NORMAL + k] = (double)res[6 + k];
  }
  result[HEXOPT_R_RESIDUAL_TILT] = (double)res[9];
  result[HEXOPT_R_REACHABLE] = (double)res[10];
  result[HEXOPT_R_DOWNHILL] = (double)aux[0];
  return ret;
}

/* One pass of the sag aim: the aimed up for solution knees1 (written into V_AIM), from the
 * pose, up and sag already there. Returns a HEXOPT_* code. */
static int aim_pass(const struct layout *L, void *work, const double *knees1, double aimed[3]) {
  struct gen_ws W;
  casadi_real *a;
  int k, ret;
  carve(L, work, &W);
  a = W.v[V_AIM];
  for (k = 0; k < HEXOPT_N_LEGS; ++k) a[A_KNEES1 + k] = (casadi_real)knees1[k];
  {
    const casadi_real *in[] = {a + A_KNEES0, a + A_KNEES1, a + A_HIPS, a + A_UP, a + A_SAG};
    casadi_real *out[] = {a + A_AIMED};
    if ((ret = call(L, B_SAG, &W, in, out))) return ret;
  }
  for (k = 0; k < 3; ++k) aimed[k] = (double)a[A_AIMED + k];
  return all_finite(a + A_AIMED, 3) ? HEXOPT_OK : HEXOPT_ERR_NONFINITE;
}

/* The sag aim's fixed inputs (pose, unit up, sag) into V_AIM; unit up also into up_unit. */
static void aim_inputs(const struct layout *L, void *work, const double *knees, const double *hips,
                       const double *up, const double *sag, double up_unit[3]) {
  struct gen_ws W;
  casadi_real *a;
  double n = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
  int k;
  carve(L, work, &W);
  a = W.v[V_AIM];
  for (k = 0; k < HEXOPT_N_LEGS; ++k) {
    a[A_KNEES0 + k] = (casadi_real)knees[k];
    a[A_HIPS + k] = (casadi_real)hips[k];
  }
  for (k = 0; k < 3; ++k) {
    up_unit[k] = up[k] / n;
    a[A_UP + k] = (casadi_real)up_unit[k];
    a[A_SAG + k] = (casadi_real)sag[k];
  }
}

int hexopt_solve_sag(const double *knees, const double *hips, const double *up, const double *sag,
                     int passes, int warm, double *result, double *aimed_up, double *info,
                     void *work, size_t work_bytes) {
  const struct layout *L = get_layout();
  double last[HEXOPT_N_RESULT], last_info[HEXOPT_N_INFO], aimed[3];
  int ret, r = HEXOPT_OK, pass, k;

  if (!L || !sag || !aimed_up || passes < 0) return HEXOPT_ERR_ARG;
  ret = hexopt_solve(knees, hips, up, warm, result, info, work, work_bytes); /* the rigid solve */
  if (ret < 0) return ret; /* bad input or a failure: nothing to aim (NULL arguments included) */
  aim_inputs(L, work, knees, hips, up, sag, aimed_up);
  if (!(result[HEXOPT_R_REACHABLE] > 0.5)) return ret; /* beyond reach: the rigid solve */
  memcpy(last, result, sizeof last);
  for (pass = 0; pass < passes; ++pass) {
    if (aim_pass(L, work, last + HEXOPT_R_KNEES, aimed)) return ret;
    r = hexopt_solve(knees, hips, aimed, warm, last, last_info, work, work_bytes);
    if (r < 0 || !(last[HEXOPT_R_REACHABLE] > 0.5)) return ret; /* the rigid solve */
  }
  if (passes == 0) return ret;
  memcpy(result, last, sizeof last);
  if (info) memcpy(info, last_info, sizeof last_info);
  for (k = 0; k < 3; ++k) aimed_up[k] = aimed[k];
  return r;
}
