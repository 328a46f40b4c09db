"""The gradient of the tuning cost three ways, 1 s of case1, all 14 cndsc gains.

- cvodes-adjoint: what `cndsc tune` uses (casadi.gradient of the CVODES quadrature:
  one backward sensitivity solve);
- cvodes-forward: forward sensitivities of the same integrator (14 extra state blocks);
- rk4-rollout: reverse mode through an RK4 rollout at h = 1e-4 (10 000 steps, CasADi VM).

Each records its gradient's relative error (2-norm, in log p) against the adjoint at
rtol 1e-11.
"""

import casadi as ca
import numpy as np
import pytest

from cndsc import tune as T
from cndsc.closed_loop import build_parametric_loop
from cndsc.config import load_config

HORIZON, RK4_STEP = 1.0, 1e-4


@pytest.fixture(scope="module")
def problem():
    cfg = load_config("case1")
    spec = T.parse_tune({"horizon": HORIZON}, cfg)
    nominal = [T.Plant("nominal", (), {})]
    p = T.gain_vector(cfg, spec.params)
    tight = T.parse_tune({"horizon": HORIZON, "rtol": 1e-11, "atol": 1e-13}, cfg)
    ref = T.Objective("case1", None, nominal, tight).value_and_gradient(p)[1] * p
    return cfg, spec, nominal, p, ref


def _rel(g, ref):
    return float(np.linalg.norm(g - ref) / np.linalg.norm(ref))


def test_cvodes_adjoint(benchmark, problem):
    _, spec, plants, p, ref = problem
    obj = T.Objective("case1", None, plants, spec)
    benchmark.group = "tune-gradient"
    _, g = benchmark.pedantic(obj.value_and_gradient, args=(p,), rounds=5, iterations=1)
    benchmark.extra_info["rel_error"] = _rel(g * p, ref)


def test_cvodes_forward(benchmark, problem):
    _, spec, plants, p, ref = problem
    obj = T.Objective("case1", None, plants, spec)
    P = ca.MX.sym("p", p.size)
    jac = ca.Function("fwd", [P], [ca.jacobian(obj._value[0](P)[0], P)])  # forward sensitivities
    benchmark.group = "tune-gradient"
    g = benchmark.pedantic(lambda: np.asarray(jac(p)).ravel(), rounds=3, iterations=1)
    benchmark.extra_info["rel_error"] = _rel(g * p, ref)


def test_rk4_rollout(benchmark, problem):
    _, spec, _, p, ref = problem
    pl = build_parametric_loop(load_config("case1", sets=[f"simulation.smoothing={spec.smoothing!r}"]), spec.params)
    nx, h, steps = pl.layout.size, RK4_STEP, round(HORIZON / RK4_STEP)
    t, x, ps = ca.SX.sym("t"), ca.SX.sym("x", nx + 1), ca.SX.sym("p", p.size)

    def f(t, x):
        e, u = pl.stage(t, x[:nx], ps)
        return ca.vertcat(pl.rhs(t, x[:nx], ps), ca.sumsqr(e) + spec.voltage_weight * ca.sumsqr(u))

    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    step = ca.Function("rk4", [ca.vertcat(t, x), ps], [ca.vertcat(t + h, x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))])
    P = ca.MX.sym("p", p.size)
    J = step.fold(steps)(ca.vertcat(0, pl.x0(P), 0), P)[-1]
    grad = ca.Function("rk4_grad", [P], [ca.gradient(J, P)])
    benchmark.group = "tune-gradient"
    g = benchmark.pedantic(lambda: np.asarray(grad(p)).ravel(), rounds=3, iterations=1)
    benchmark.extra_info["rel_error"] = _rel(g * p, ref)
