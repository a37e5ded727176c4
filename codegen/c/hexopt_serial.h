/* hexopt_serial.h - the 3-DOF levelling NLP's level phase through the CasADi-generated
 * functions.
 *
 * Hand-written (never generated). Compiled together with the generated serial_gen.c of one
 * serial-3dof model (build/<model>/, written by `python -m hexopt.codegen`) into
 * libserial_levelling.so and the serial_cli program. Double precision.
 *
 * Two entry points:
 *   hexopt_serial_level        the level phase from the NLP's parameter vector p: the six
 *                              legs' closed form (the warm start), the SQP over the body
 *                              position and the margin, the KKT check, the full answer.
 *   hexopt_serial_closed_form  the six legs' closed-form IK alone, p -> x.
 * Anything but HEXOPT_SERIAL_OK means "not levelled here": the caller runs the most-level
 * phase (hexopt.levelling.serial_nlp, IPOPT) or reports the failure.
 *
 * The array layouts are hexopt.compiled.serial_abi's (p and x: hexopt/levelling/serial_problem.py);
 * a test parses this header and compares. The generated functions' own lengths come from their
 * sparsity patterns and work sizes (hexopt_serial_sizes, hexopt_serial_work_bytes).
 */
#ifndef HEXOPT_SERIAL_H
#define HEXOPT_SERIAL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Return codes (hexopt.compiled.serial_abi.STATUS). */
#define HEXOPT_SERIAL_OK 0              /* levelled: a KKT point within the acceptance tolerances */
#define HEXOPT_SERIAL_ERR_ARG (-1)      /* NULL pointer, or the workspace is too small */
#define HEXOPT_SERIAL_ERR_SOLVER (-2)   /* a generated function returned non-zero */
#define HEXOPT_SERIAL_ERR_NONFINITE (-3) /* NaN or Inf in the answer */
#define HEXOPT_SERIAL_ERR_KKT (-4)      /* the SQP's answer fails the KKT check */
#define HEXOPT_SERIAL_ERR_MEM (-5)      /* no free solver memory slot */
#define HEXOPT_SERIAL_NOT_STARTED (-7)  /* the closed form leaves the limits or a foot's reach */

/* The NLP's parameter vector p [HEXOPT_SERIAL_N_P]. */
#define HEXOPT_SERIAL_P_FEET 0          /* [18] the feet where they stand, frame W, m */
#define HEXOPT_SERIAL_P_UP 18           /* [3] unit gravity-up in W */
#define HEXOPT_SERIAL_P_TARGET 21       /* [3] unit target gravity-up, body frame */
#define HEXOPT_SERIAL_P_TILT_WEIGHT 29  /* the objective's weights: set to (0, 1) here */
#define HEXOPT_SERIAL_P_MARGIN_WEIGHT 30
#define HEXOPT_SERIAL_N_P 31

/* The decision vector x [HEXOPT_SERIAL_N_X]. */
#define HEXOPT_SERIAL_X_Q 0             /* [18] joints, leg by leg (coxa, femur, tibia), rad */
#define HEXOPT_SERIAL_X_T 18            /* [3] body origin in W, m */
#define HEXOPT_SERIAL_X_W 21            /* [2] attitude, gnomonic (0: the target) */
#define HEXOPT_SERIAL_X_S 23            /* [1] smallest normalised joint-limit margin */
#define HEXOPT_SERIAL_N_X 24

/* The generated SQP's decision vector x_r [HEXOPT_SERIAL_N_XR]: the level phase with the
 * joints eliminated (each leg's closed-form inverse at the body position t), internal to
 * hexopt_serial_level, which takes and gives the full x above. */
#define HEXOPT_SERIAL_XR_T 0            /* [3] body origin in W, m */
#define HEXOPT_SERIAL_XR_S 3            /* [1] smallest normalised joint-limit margin */
#define HEXOPT_SERIAL_N_XR 4

/* info [HEXOPT_SERIAL_N_INFO]: the answer's max violation, max |gradient of the Lagrangian|,
 * max complementarity (NaN when the SQP did not run), and the closed form's violation (m or
 * rad: its angles' miss of a foot or excess over a limit). */
#define HEXOPT_SERIAL_INFO_PR_INF 0
#define HEXOPT_SERIAL_INFO_DU_INF 1
#define HEXOPT_SERIAL_INFO_COMP_INF 2
#define HEXOPT_SERIAL_INFO_CF_VIOLATION 3
#define HEXOPT_SERIAL_N_INFO 4

/* Lengths from the generated functions; 0, or HEXOPT_SERIAL_ERR_ARG when they disagree with
 * the macros above. Any pointer may be NULL. */
int hexopt_serial_sizes(int *n_p, int *n_x, int *n_g, int *n_info);

/* Bytes of workspace the entry points need (aligned inside). */
size_t hexopt_serial_work_bytes(void);

/* The level phase.
 *   p      [n_p] parameters (its two weights are ignored: the level phase's are used)
 *   x_out  [n_x] the answer (the closed form when the SQP did not run); written unless
 *          HEXOPT_SERIAL_ERR_ARG
 *   info   [HEXOPT_SERIAL_N_INFO] or NULL
 *   work   caller-owned workspace of work_bytes >= hexopt_serial_work_bytes() bytes
 * Returns a HEXOPT_SERIAL_* code. */
int hexopt_serial_level(const double *p, double *x_out, double *info, void *work, size_t work_bytes);

/* The six legs' closed-form IK alone: p [n_p] -> x_out [n_x] and its violation (or NULL).
 * Returns HEXOPT_SERIAL_OK when feasible, HEXOPT_SERIAL_NOT_STARTED when not, or an error. */
int hexopt_serial_closed_form(const double *p, double *x_out, double *violation, void *work,
                              size_t work_bytes);

/* The name of a status code; never NULL. */
const char *hexopt_serial_status_name(int status);

/* Not re-entrant for a single workspace. */

#ifdef __cplusplus
}
#endif

#endif /* HEXOPT_SERIAL_H */
