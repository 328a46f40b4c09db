"""Shared helpers of the test suite: random closed-loop states and error scales."""

import os
import subprocess
import sys

import casadi as ca
import numpy as np


def run_cndsc(*args, cwd=None, env=None, timeout=900):
    """`python -m cndsc ARGS` as a subprocess (warnings silenced), output captured."""
    env = dict(os.environ if env is None else env, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "cndsc", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=timeout, check=False)

def random_states(layout, rng, count):
    """States spread over every regime: Stribeck-scale and large velocities, currents on
    both sides of the dead zone, weights of either sign."""
    X = np.empty((count, layout.size))
    for k in range(count):
        vel_scale = 10.0 ** rng.uniform(-4, 0.5)
        sig = dict(
            q=rng.normal(0, 1.0, 2), qdot=rng.normal(0, vel_scale, 2), current=rng.normal(0, 60, 2),
            zeta=rng.normal(0, 0.6, 2), x2c=rng.normal(0, 1, 2), x3c=rng.normal(0, 60, 2),
            z1=rng.normal(0, 0.1, 2), z2=rng.normal(0, 1, 2), z3=rng.normal(0, 5, 2),
            x2hat=rng.normal(0, 1, 2), x3hat=rng.normal(0, 60, 2), mu1=rng.normal(0, 1, 2),
            mu2=rng.normal(0, 10, 2), zhat=rng.normal(0, 0.6, 2),
            W1=rng.normal(0, 1, (layout.N, 2)), W2=rng.normal(0, 10, (layout.N, 2)),
        )
        X[k] = layout.pack(**sig)
    return X


def rel_err(a, b):
    """Component-wise relative error, floored at 1e-8 of the vector's largest entry."""
    floor = max(1e-8 * np.max(np.abs(b)), 1e-300)
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), floor))


def term_scale(cl, T, X):
    """Size of the terms that make up each component of the derivative:
    |f_i| + sum_j |df_i/dx_j| |x_j| + |df_i/dt| |t|, at every state (count, size).

    A component that is a difference of large terms (a weight update, a compensator
    near balance) is compared at the size of those terms, not of its small result."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", cl.layout.size)
    f = cl.rhs(t, x)
    scale = ca.fabs(f) + ca.mtimes(ca.fabs(ca.jacobian(f, x)), ca.fabs(x)) + ca.fabs(ca.jacobian(f, t)) * ca.fabs(t)
    F = ca.Function("scale", [t, x], [scale]).map(len(T))
    return np.maximum(np.asarray(F(T[None, :], X.T)).T, 1e-300)
