"""The report's evaluation of start and tuned gains, one task per (plant, gains,
controller), in this process or on dask workers: the exact model (no smoothing,
the drive's voltage limit applied by the plant) over simulation.t_final, continuous
and sampled (float32 at the drive's rate), and the tuning cost over tune.horizon."""

from __future__ import annotations

import numpy as np

from cndsc.config import override

__all__ = ["run_task", "simulate_plant", "METRICS", "check_sets", "sampled_overrides"]

METRICS = ("success", "t_end", "rms_error_last_period", "max_abs_voltage", "max_abs_applied_voltage",
           "max_abs_current")


def check_sets(cfg) -> list[str]:
    """--set lines for the exact-model check: on a URDF arm configured for CVODES on
    CasADi's virtual machine (minutes per 10 s run there) and with a C compiler, the
    compiled Tsitouras 5(4) at the same tolerances (seconds, one RHS-only build per
    plant and gain set). Not at rtol / 10, where it is as accurate as CVODES on case1
    (docs/integrators.md): there the tuned so100 gains (k3 = 2000) chatter on a
    switching surface of the continuous loop and the explicit pair ran into
    max_steps (h < 5e-7 s) on 2 of 4 plants. Otherwise none: the run's own integrator."""
    from cndsc.codegen.build import CompilerNotFound, find_compiler

    if cfg.plant.robot.model != "urdf" or cfg.simulation.integrator != "cvodes":
        return []
    try:
        find_compiler()
    except CompilerNotFound:
        return []
    return ['simulation.integrator="tsit5-c"']


def sampled_overrides(rate: float) -> dict:
    return {"simulation.controller": "sampled", "sampled.sample_rate": float(rate), "sampled.precision": "float32"}


def simulate_plant(plant, gains: dict, horizon: float | None = None, weight: float = 0.0) -> dict:
    """The exact model over simulation.t_final with ``gains`` (typed overrides): the
    report's metrics, the solver's message if it fails, and with ``horizon`` the cost
    J = int_0^horizon |q - q_d|^2 + weight |u|^2 dt on the output grid (trapezoids;
    None if the run stops before)."""
    from cndsc.analysis.metrics import compute_metrics
    from cndsc.sim.run import run as run_config

    cfg = override(plant.cfg, gains)
    res = run_config(cfg, progress=False, raise_on_failure=False)
    m = compute_metrics(res, cfg)
    out = {k: m[k] for k in METRICS}
    if not res.success:
        out["message"] = str(getattr(res, "message", ""))
    if horizon is not None:
        t = np.asarray(res.t)
        keep = t <= horizon * (1 + 1e-9)
        e = np.asarray(res["q"])[keep] - np.asarray(res["q_ref"])[keep]
        u = np.asarray(res["voltage"])[keep]
        f = np.sum(e ** 2, axis=1) + weight * np.sum(u ** 2, axis=1)
        done = t[keep][-1] >= horizon * (1 - 1e-9) and np.all(np.isfinite(f))
        out["cost"] = float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(t[keep]))) if done else None
    return out


def run_task(tasks: list, spec, k: int) -> tuple[int, dict]:
    """Task k = (plant, gain overrides, controller overrides): the exact model's metrics
    and its cost over tune.horizon."""
    plant, gains, extra = tasks[k]
    return k, simulate_plant(plant, {**gains, **extra}, spec.horizon, spec.voltage_weight)
