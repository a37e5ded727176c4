/* hexopt_gen.h - calling CasADi-generated functions by name, shared by the two wrappers
 * (hexopt_level.c, 2-DOF; hexopt_serial.c, 3-DOF).
 *
 * Hand-written (never generated); header-only (static functions), so each wrapper keeps its
 * own table of generated functions (GEN) and of their uses (struct binding). A binding names
 * the inputs it feeds and the outputs it wants; gen_resolve turns the names into indices once,
 * and every length is read from the function's own sparsity pattern (the compact dense form
 * {nrow, ncol, 1} included), so a change of the formulation cannot make a wrapper read past an
 * array. Include after the generated header (casadi_real, casadi_int).
 */
#ifndef HEXOPT_GEN_H
#define HEXOPT_GEN_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef int (*gen_eval)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*gen_work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef const casadi_int *(*gen_sparsity)(casadi_int);
typedef const char *(*gen_name)(casadi_int);
typedef casadi_int (*gen_count)(void);
typedef int (*gen_checkout)(void);
typedef void (*gen_release)(int);

/* One generated function's entry points. */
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

#define GEN_MAX_IO 16 /* more inputs or outputs than any of the generated functions has */
#define GEN_ALIGN 16

/* One use of a generated function: which inputs and outputs, by name. Unnamed inputs get
 * NULL (CasADi's defaults), unnamed outputs are not computed. */
struct binding {
  int g;
  int n_in;
  const char *in[GEN_MAX_IO];
  int n_out;
  const char *out[GEN_MAX_IO];
};

/* A binding's inputs and outputs as the function's argument indices (gen_resolve). */
struct binding_idx {
  casadi_int in[GEN_MAX_IO], out[GEN_MAX_IO];
};

/* The largest work sizes over n generated functions. */
struct gen_sizes {
  casadi_int arg, res, iw, w;
};

/* Return codes of gen_call. */
enum { GEN_OK = 0, GEN_ERR_EVAL = 1, GEN_ERR_MEM = 2 };

static casadi_int gen_nnz(const casadi_int *sp) {
  if (!sp) return -1;
  if (sp[1] > 0 && sp[2] == 1) return sp[0] * sp[1]; /* compact dense pattern */
  return sp[2 + sp[1]];
}

static casadi_int gen_find(gen_count n, gen_name name, const char *what) {
  casadi_int i, k = n();
  for (i = 0; i < k; ++i) {
    const char *s = name(i);
    if (s && strcmp(s, what) == 0) return i;
  }
  return -1;
}

/* Nonzeros of G's input (output) named what; -1 when it has none of that name. */
static casadi_int gen_nnz_in(const struct gen *G, const char *what) {
  casadi_int i = gen_find(G->n_in, G->name_in, what);
  return i < 0 ? -1 : gen_nnz(G->sp_in(i));
}

static casadi_int gen_nnz_out(const struct gen *G, const char *what) {
  casadi_int i = gen_find(G->n_out, G->name_out, what);
  return i < 0 ? -1 : gen_nnz(G->sp_out(i));
}

static size_t gen_align_up(size_t n) { return (n + GEN_ALIGN - 1) / GEN_ALIGN * GEN_ALIGN; }

/* The work sizes every function of gens[n] fits in; 0 when one's query fails or it has more
 * than GEN_MAX_IO inputs or outputs. */
static int gen_work_sizes(const struct gen *gens, int n, struct gen_sizes *S) {
  casadi_int a, r, iw, w;
  int g;
  memset(S, 0, sizeof *S);
  for (g = 0; g < n; ++g) {
    if (gens[g].work(&a, &r, &iw, &w)) return 0;
    if (gens[g].n_in() > GEN_MAX_IO || gens[g].n_out() > GEN_MAX_IO) return 0;
    if (a < gens[g].n_in()) a = gens[g].n_in();
    if (r < gens[g].n_out()) r = gens[g].n_out();
    if (a > S->arg) S->arg = a;
    if (r > S->res) S->res = r;
    if (iw > S->iw) S->iw = iw;
    if (w > S->w) S->w = w;
  }
  return 1;
}

/* Every binding's names as indices into idx[n]; 0 when a name is missing. */
static int gen_resolve(const struct gen *gens, const struct binding *bindings, int n,
                       struct binding_idx *idx) {
  int b, k;
  for (b = 0; b < n; ++b) {
    const struct binding *B = &bindings[b];
    const struct gen *G = &gens[B->g];
    for (k = 0; k < B->n_in; ++k)
      if ((idx[b].in[k] = gen_find(G->n_in, G->name_in, B->in[k])) < 0) return 0;
    for (k = 0; k < B->n_out; ++k)
      if ((idx[b].out[k] = gen_find(G->n_out, G->name_out, B->out[k])) < 0) return 0;
  }
  return 1;
}

/* Evaluate one binding: in[k] feeds its k-th named input, out[k] receives its k-th named
 * output, with the caller's argument and result pointer arrays and work arrays. */
static int gen_call(const struct gen *G, const struct binding *B, const struct binding_idx *I,
                    const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
                    const casadi_real *const *in, casadi_real *const *out) {
  casadi_int i, n_in = G->n_in(), n_out = G->n_out();
  int k, mem, ret;
  for (i = 0; i < n_in; ++i) arg[i] = 0;
  for (i = 0; i < n_out; ++i) res[i] = 0;
  for (k = 0; k < B->n_in; ++k) arg[I->in[k]] = in[k];
  for (k = 0; k < B->n_out; ++k) res[I->out[k]] = out[k];
  mem = G->checkout();
  if (mem < 0) return GEN_ERR_MEM;
  ret = G->eval(arg, res, iw, w, mem);
  G->release(mem);
  return ret ? GEN_ERR_EVAL : GEN_OK;
}

#define GEN_MAX_VEC 16 /* more real vectors than a wrapper keeps */

/* Byte offsets, in a caller's workspace, of the generated functions' work arrays and of the
 * wrapper's own real vectors; total includes GEN_ALIGN spare bytes to align the pointer. */
struct gen_place {
  size_t arg, res, iw, w, vec[GEN_MAX_VEC], total;
};

/* A caller's workspace carved by a gen_place. */
struct gen_ws {
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  casadi_real *v[GEN_MAX_VEC];
};

/* The offsets of the work arrays of sizes S and of n_vec vectors of len[k] reals (at least
 * one each); 0 when n_vec exceeds GEN_MAX_VEC. */
static int gen_place_work(const struct gen_sizes *S, const casadi_int *len, int n_vec, struct gen_place *P) {
  size_t off = 0;
  int k;
  if (n_vec > GEN_MAX_VEC) return 0;
  P->arg = off; off = gen_align_up(off + (size_t)S->arg * sizeof(const casadi_real *));
  P->res = off; off = gen_align_up(off + (size_t)S->res * sizeof(casadi_real *));
  P->iw = off; off = gen_align_up(off + (size_t)S->iw * sizeof(casadi_int));
  P->w = off; off = gen_align_up(off + (size_t)S->w * sizeof(casadi_real));
  for (k = 0; k < n_vec; ++k) {
    P->vec[k] = off;
    off = gen_align_up(off + (size_t)(len[k] > 0 ? len[k] : 1) * sizeof(casadi_real));
  }
  P->total = off + GEN_ALIGN;
  return 1;
}

static void gen_carve(const struct gen_place *P, int n_vec, void *work, struct gen_ws *W) {
  char *base = (char *)(((uintptr_t)work + GEN_ALIGN - 1) / GEN_ALIGN * GEN_ALIGN);
  int k;
  W->arg = (const casadi_real **)(void *)(base + P->arg);
  W->res = (casadi_real **)(void *)(base + P->res);
  W->iw = (casadi_int *)(void *)(base + P->iw);
  W->w = (casadi_real *)(void *)(base + P->w);
  for (k = 0; k < n_vec; ++k) W->v[k] = (casadi_real *)(void *)(base + P->vec[k]);
}

#endif /* HEXOPT_GEN_H */
