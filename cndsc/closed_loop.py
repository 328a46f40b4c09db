"""Closed loop: plant + reference + controller, as named CasADi Functions.

``build_closed_loop(cfg)`` is pure: parameters in, a frozen bundle of Functions out.
The state layout is :class:`cndsc.layout.StateLayout` (plant first, then controller).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .config import Config
from .controller import SIGNALS, build_controller, build_controller_init
from .layout import StateLayout
from .plant import build_plant
from .reference import build_reference

__all__ = ["ClosedLoop", "build_closed_loop", "SIGNAL_NAMES"]

#: outputs of ClosedLoop.signals, in order
SIGNAL_NAMES = (
    "q_ref", "qdot_ref", "voltage", "torque_command", "torque", "friction", "qddot", "T_d",
) + SIGNALS


@dataclass(frozen=True)
class ClosedLoop:
    """Named Functions of one configured closed loop.

    rhs      (t, x) -> xdot                      the ODE, size layout.size
    dae      (t, x, a) -> (ode, alg)             semi-explicit DAE: a = qddot algebraic,
                                                 alg = M(q) a - tau_net
    signals  (t, x) -> SIGNAL_NAMES              every named internal signal
    x0       () -> x0                            initial state (SPEC.md)
    plant, controller, reference                 the parts
    """

    layout: StateLayout
    rhs: ca.Function
    dae: ca.Function
    signals: ca.Function
    x0: ca.Function
    plant: ca.Function
    controller: ca.Function
    reference: ca.Function

    def initial_state(self) -> np.ndarray:
        return np.asarray(self.x0()["x0"]).ravel()


def build_closed_loop(cfg: Config) -> ClosedLoop:
    n, N = cfg.n, cfg.controller.rbf.nodes
    layout = StateLayout(n, N)
    plant = build_plant(cfg.plant, cfg.simulation.smoothing)
    ctrl = build_controller(cfg)
    ref = build_reference(cfg.reference)

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", layout.size)
    a = ca.SX.sym("a", n)
    xp, xc = x[: layout.plant_size], x[layout.plant_size :]
    q, qd, i = xp[0:n], xp[n : 2 * n], xp[2 * n : 3 * n]
    qr, qdr, qddr, qdddr = ref(t)
    c = ctrl(q=q, qdot=qd, current=i, q_ref=qr, qdot_ref=qdr, xc=xc, qddot_ref=qddr, qdddot_ref=qdddr)
    u = c["voltage"]
    p = plant(t=t, x=xp, u=u)
    # plant and nominal model share cos q2, sin q2, ...: merge common subexpressions
    xdot = ca.cse(ca.vertcat(p["xdot"], c["xc_dot"]))
    rhs = ca.Function("closed_loop", [t, x], [xdot], ["t", "x"], ["xdot"])

    # IDAS: qdot' = a, with 0 = M(q) a - tau_net as the algebraic equation.
    ode = ca.vertcat(qd, a, xdot[2 * n :])
    alg = ca.mtimes(p["M"], a) - p["tau_net"]
    ode, alg = ca.cse([ode, alg])
    dae = ca.Function("closed_loop_dae", [t, x, a], [ode, alg], ["t", "x", "a"], ["ode", "alg"])

    nk = cfg.plant.motor.gear_ratio * cfg.plant.motor.torque_constant
    nk_n = cfg.controller.nominal.motor.gear_ratio * cfg.controller.nominal.motor.torque_constant
    b2 = c["b2"]  # = n k_t g_n, so g_n = b2 / (n k_t)_nominal
    # T_d: what qddot holds beyond b2 i - f2 - g_n T_f_hat (SPEC.md identities)
    T_d = p["qddot"] - (ca.mtimes(b2, i) - c["f2"] - ca.mtimes(b2, c["friction_hat"]) / nk_n)
    values = dict(
        q_ref=qr, qdot_ref=qdr, voltage=u, torque_command=nk * i, torque=p["torque"],
        friction=p["friction"], qddot=p["qddot"], T_d=T_d,
    )
    values.update({s: c[s] for s in SIGNALS})
    signals = ca.Function(
        "closed_loop_signals", [t, x], [values[s] for s in SIGNAL_NAMES], ["t", "x"], list(SIGNAL_NAMES)
    )

    t0 = 0.0
    x0p = np.zeros(layout.plant_size)  # SPEC.md: plant starts at rest
    qr0, qdr0 = ref(t0)[:2]
    xc0 = build_controller_init(cfg, ctrl)(x0p[0:n], x0p[n : 2 * n], x0p[2 * n : 3 * n], qr0, qdr0)
    x0 = ca.Function("initial_state", [], [ca.vertcat(x0p, xc0)], [], ["x0"])

    for f in (rhs, dae, signals, x0):
        assert not f.has_free(), f.name()
    return ClosedLoop(layout, rhs, dae, signals, x0, plant, ctrl, ref)
