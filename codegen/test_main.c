/* Standalone check of the generated closed loop, for -Wall -Wextra -Werror and
 * -fsanitize=address,undefined builds (tests/test_codegen.py).
 *
 * Reads t and CNDSC_NX state values from stdin, then prints, one value per line
 * with 17 significant digits:
 *   the RHS at (t, x); M RK4 output intervals from (t, x); M Euler intervals.
 * Also checks the error path: a NaN state must make cndsc_rollout stop with
 * status 2 after writing nothing. Exit code 0 on success.
 */
#include <math.h>
#include <stdio.h>

#include "cndsc_dims.h"
#include "cndsc_model.h"

int cndsc_rhs_loop(long iters, double t, const double *x, double *xdot);
int cndsc_rollout(int method, double t0, double dt, const double *x0, long m, double *out, long *done);

#define M 3

int main(void) {
  static double x[CNDSC_NX], xdot[CNDSC_NX], out[M * CNDSC_NX];
  double t, dt;
  long done = -1;
  int i, method, status;
  if (scanf("%lf %lf", &t, &dt) != 2) return 10;
  for (i = 0; i < CNDSC_NX; ++i)
    if (scanf("%lf", &x[i]) != 1) return 11;
  if (cndsc_rhs_loop(3, t, x, xdot)) return 12;
  for (i = 0; i < CNDSC_NX; ++i) printf("%.17g\n", xdot[i]);
  for (method = 0; method < 2; ++method) {
    status = cndsc_rollout(method, t, dt, x, M, out, &done);
    if (status || done != M) return 13 + method;
    for (i = 0; i < M * CNDSC_NX; ++i) printf("%.17g\n", out[i]);
  }
  x[0] = NAN;
  status = cndsc_rollout(0, t, dt, x, M, out, &done);
  if (status != 2 || done != 0) return 16;
  if (cndsc_rollout(7, t, dt, x, M, out, &done) != 3) return 17;
  return 0;
}
