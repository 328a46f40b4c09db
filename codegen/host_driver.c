/* Host driver for the generated closed loop (cndsc_model.c).
 *
 * Loops that must not cross the Python/C boundary once per step:
 *   cndsc_rhs_loop   - the right-hand side evaluated `iters` times (benchmarks);
 *   cndsc_rollout    - `m` output intervals of the fixed-step rollout, each a
 *                      generated cndsc_<method>_interval call, written row by row.
 * Work arrays live on the stack, sized by the generated *_SZ_* macros. Hand-written;
 * CNDSC_NX comes from the generated cndsc_dims.h.
 */
#include <math.h>

#include "cndsc_dims.h"
#include "cndsc_model.h"

/* status codes shared with cndsc/compiled.py */
#define CNDSC_OK 0
#define CNDSC_EVAL_FAILED 1
#define CNDSC_NONFINITE 2
#define CNDSC_BAD_ARGUMENT 3

int cndsc_rhs_loop(long iters, double t, const double *x, double *xdot) {
  const casadi_real *arg[cndsc_rhs_SZ_ARG];
  casadi_real *res[cndsc_rhs_SZ_RES];
  casadi_int iw[cndsc_rhs_SZ_IW + 1];
  casadi_real w[cndsc_rhs_SZ_W + 1];
  long k;
  arg[0] = &t;
  arg[1] = x;
  res[0] = xdot;
  for (k = 0; k < iters; ++k) {
    if (cndsc_rhs(arg, res, iw, w, 0)) return CNDSC_EVAL_FAILED;
  }
  return CNDSC_OK;
}

#define ROLLOUT_BODY(FN)                                                 \
  const casadi_real *arg[FN##_SZ_ARG];                                   \
  casadi_real *res[FN##_SZ_RES];                                         \
  casadi_int iw[FN##_SZ_IW + 1];                                         \
  casadi_real w[FN##_SZ_W + 1];                                          \
  double t;                                                              \
  long j;                                                                \
  int i;                                                                 \
  *done = 0;                                                             \
  arg[0] = &t;                                                           \
  for (j = 0; j < m; ++j) {                                              \
    t = t0 + (double)j * dt;                                             \
    arg[1] = j == 0 ? x0 : out + (j - 1) * CNDSC_NX;                     \
    res[0] = out + j * CNDSC_NX;                                         \
    if (FN(arg, res, iw, w, 0)) return CNDSC_EVAL_FAILED;                \
    for (i = 0; i < CNDSC_NX; ++i)                                       \
      if (!isfinite(res[0][i])) return CNDSC_NONFINITE;                  \
    *done = j + 1;                                                       \
  }                                                                      \
  return CNDSC_OK;

/* a library holds the fixed steps its cndsc_dims.h names (CNDSC_HAS_RK4, CNDSC_HAS_EULER) */
#ifdef CNDSC_HAS_RK4
static int rollout_rk4(double t0, double dt, const double *x0, long m, double *out, long *done) {
  ROLLOUT_BODY(cndsc_rk4_interval)
}
#endif

#ifdef CNDSC_HAS_EULER
static int rollout_euler(double t0, double dt, const double *x0, long m, double *out, long *done) {
  ROLLOUT_BODY(cndsc_euler_interval)
}
#endif

/* method: 0 = RK4, 1 = explicit Euler. out: m rows of CNDSC_NX. done: rows written.
   A method the library was built without is a bad argument. */
int cndsc_rollout(int method, double t0, double dt, const double *x0, long m, double *out, long *done) {
  if (m < 0 || !x0 || !out || !done) return CNDSC_BAD_ARGUMENT;
#ifdef CNDSC_HAS_RK4
  if (method == 0) return rollout_rk4(t0, dt, x0, m, out, done);
#endif
#ifdef CNDSC_HAS_EULER
  if (method == 1) return rollout_euler(t0, dt, x0, m, out, done);
#endif
  (void)method;
  (void)t0;
  (void)dt;
  *done = 0;
  return CNDSC_BAD_ARGUMENT;
}
