/* Throughput of the scalar operations the generated RHS is made of, on this
 * machine, in ns per operation (bench/report.py turns the RHS operation count into
 * an estimate of the arithmetic limit with these). Eight independent chains per
 * loop, so that latency hides behind throughput as it can in the generated code.
 * Build: cc -O2 opcost.c -o opcost -lm   Usage: ./opcost  (prints "name ns")
 */
#include <math.h>
#include <stdio.h>
#include <time.h>

#define N 2000000L
#define CHAINS 8

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static volatile double sink;

/* X is the chain variable inside EXPR */
#define BENCH(NAME, INIT, EXPR)                                                    \
  do {                                                                             \
    double x0 = (INIT), x1 = x0 + 1e-3, x2 = x0 + 2e-3, x3 = x0 + 3e-3;            \
    double x4 = x0 + 4e-3, x5 = x0 + 5e-3, x6 = x0 + 6e-3, x7 = x0 + 7e-3, t0, dt; \
    long k;                                                                        \
    t0 = now();                                                                    \
    for (k = 0; k < N; ++k) {                                                      \
      OP(x0, EXPR); OP(x1, EXPR); OP(x2, EXPR); OP(x3, EXPR);                      \
      OP(x4, EXPR); OP(x5, EXPR); OP(x6, EXPR); OP(x7, EXPR);                      \
    }                                                                              \
    dt = now() - t0;                                                               \
    sink += x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7;                                 \
    printf("%s %.4f\n", NAME, 1e9 * dt / ((double)N * CHAINS));                    \
  } while (0)
#define OP(X, EXPR) { double a = X; X = (EXPR); }

int main(void) {
  volatile double c1 = 1.0000001, c2 = 0.9999999, c3 = 1e-7;
  double m = c1, d = c2, s = c3;
  BENCH("add", 1.0, a + s);
  BENCH("mul", 1.0, a * m);
  BENCH("div", 1.0, a / d);
  BENCH("exp", 0.5, exp(-a) + 0.5);
  BENCH("cos", 0.5, cos(a) * 0.5 + 0.25);
  BENCH("tanh", 0.5, tanh(a) + 0.25);
  return 0;
}
