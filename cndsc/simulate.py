"""Integrators over the output grid, in chunks, with one result object.

The integrator table ``INTEGRATORS`` maps a name to a chunk-stepper factory. Each
factory returns ``step(t0, x0, k) -> (X, stats)`` that advances ``k`` output
intervals from ``t0`` and returns the ``k`` states on the grid (shape (k, size)). The
driver ``simulate`` calls it chunk by chunk so that a progress bar can move and a
failure keeps everything computed before it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from .closed_loop import SIGNAL_NAMES, ClosedLoop, build_closed_loop
from .config import Config
from .layout import StateLayout

__all__ = ["SimulationResult", "IntegrationError", "simulate", "INTEGRATOR_TABLE", "output_grid"]

#: simulated seconds per chunk: CVODES/IDAS restart at every chunk, so chunks are
#: long (a restart costs ~100 steps of order ramp-up); a failed chunk is retried in
#: pieces of a tenth so that little before the failure is lost.
CHUNK_SECONDS = 0.5


class IntegrationError(RuntimeError):
    """An integrator gave up; the message says why."""


@dataclass
class SimulationResult:
    """Trajectory on the output grid.

    t : (nt,) [s]; x : (nt, layout.size) closed-loop state (see StateLayout).
    ``success`` is False when the integrator failed; ``t``/``x`` then hold the
    samples computed before the failure and ``message`` says why.
    """

    t: np.ndarray
    x: np.ndarray
    layout: StateLayout
    integrator: str
    success: bool = True
    message: str = "ok"
    stats: dict = field(default_factory=dict)
    wall_time: float = 0.0
    signals: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """A state (``q``, ``W1``, ``z2``, ...) or a signal (``voltage``, ``s1``, ...)."""
        if name in self.layout.names:
            return self.layout.get(self.x, name)
        if name in self.signals:
            return self.signals[name]
        raise KeyError(
            f"no state or signal named {name!r}; states: {', '.join(self.layout.names)}; "
            f"signals: {', '.join(self.signals)}"
        )


def output_grid(t_final: float, rate: float) -> np.ndarray:
    nt = int(round(t_final * rate)) + 1
    return np.arange(nt) / rate


def _add_stats(total: dict, new: dict) -> None:
    for k, v in new.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            total[k] = total.get(k, 0) + v


def _casadi_stepper(cl: ClosedLoop, cfg: Config, solver: str, dt: float):
    """CVODES or IDAS on the symbolic model; one integrator per chunk length."""
    n = cl.layout.n
    tau = ca.SX.sym("tau")
    t_off = ca.SX.sym("t_offset")
    x = ca.SX.sym("x", cl.layout.size)
    sim = cfg.simulation
    opts = dict(abstol=sim.atol, reltol=sim.rtol, max_num_steps=sim.max_steps,
                linear_solver=sim.linear_solver)
    if solver == "cvodes":
        opts.update(linear_multistep_method=sim.cvodes_method,
                    nonlinear_solver_iteration=sim.nonlinear_iteration)
        dae = {"t": tau, "x": x, "p": t_off, "ode": cl.rhs(tau + t_off, x)}
    else:
        a = ca.SX.sym("a", n)
        ode, alg = cl.dae(tau + t_off, x, a)
        dae = {"t": tau, "x": x, "z": a, "p": t_off, "ode": ode, "alg": alg}
    cache: dict[int, ca.Function] = {}

    def step(t0: float, x0: np.ndarray, k: int):
        if k not in cache:
            grid = dt * np.arange(1, k + 1)
            cache[k] = ca.integrator(f"{solver}_{k}", solver, dae, 0.0, grid, opts)
        F = cache[k]
        args = {"x0": x0, "p": t0}
        if solver == "idas":
            args["z0"] = np.asarray(cl.signals(t0, x0)[SIGNAL_NAMES.index("qddot")]).ravel()
        try:
            out = F(**args)
        except RuntimeError as exc:
            raise IntegrationError(_casadi_reason(str(exc), solver)) from None
        return np.asarray(out["xf"]).T, F.stats()

    return step


def _casadi_reason(text: str, solver: str) -> str:
    """Keep the SUNDIALS flag and its sentence from CasADi's long error text."""
    for flag in ("CV_TOO_MUCH_WORK", "CV_ERR_FAILURE", "CV_CONV_FAILURE", "CV_TOO_MUCH_ACC",
                 "IDA_TOO_MUCH_WORK", "IDA_ERR_FAIL", "IDA_CONV_FAIL", "IDA_TOO_MUCH_ACC",
                 "IDA_NO_RECOVERY", "CV_RHSFUNC_FAIL", "IDA_RES_FAIL", "IDA_LINESEARCH_FAIL"):
        if flag in text:
            lines = [ln.strip() for ln in text.splitlines() if flag in ln or "mxstep" in ln.lower()]
            detail = lines[-1] if lines else flag
            return f"{solver} failed with {flag}: {detail}"
    last = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return f"{solver} failed: {last[-1] if last else text}"


def _scipy_stepper(cl: ClosedLoop, cfg: Config, dt: float):
    """solve_ivp on the independent NumPy model."""
    from scipy.integrate import solve_ivp

    from .numpy_model import NumpyClosedLoop

    model = NumpyClosedLoop(cfg)
    sim = cfg.simulation

    def step(t0: float, x0: np.ndarray, k: int):
        t_eval = t0 + dt * np.arange(1, k + 1)
        sol = solve_ivp(model.rhs, (t0, t_eval[-1]), x0, method=sim.method, t_eval=t_eval,
                        rtol=sim.rtol, atol=sim.atol)
        if sol.status != 0:
            raise IntegrationError(f"scipy {sim.method} failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        return sol.y.T, {"nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu}

    return step


INTEGRATOR_TABLE: dict[str, Callable] = {
    "cvodes": lambda cl, cfg, dt: _casadi_stepper(cl, cfg, "cvodes", dt),
    "idas": lambda cl, cfg, dt: _casadi_stepper(cl, cfg, "idas", dt),
    "scipy": _scipy_stepper,
}


def evaluate_signals(cl: ClosedLoop, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
    """Every named signal along a trajectory: name -> (nt, ...) array."""
    if len(t) == 0:
        return {}
    F = cl.signals.map(len(t))
    out = F(t[None, :], x.T)
    sig = {}
    for name, val in zip(SIGNAL_NAMES, out):
        a = np.asarray(val)
        rows = cl.signals.size1_out(SIGNAL_NAMES.index(name))
        cols = cl.signals.size2_out(SIGNAL_NAMES.index(name))
        if cols == 1:
            sig[name] = a.T  # (nt, rows)
        else:  # matrices come back side by side: (rows, nt*cols)
            sig[name] = a.reshape(rows, len(t), cols).transpose(1, 0, 2)
    return sig


def simulate(
    cfg: Config,
    closed_loop: ClosedLoop | None = None,
    progress: bool | None = None,
) -> SimulationResult:
    """Integrate the closed loop of ``cfg`` over [0, t_final] on the output grid.

    The integrator is ``cfg.simulation.integrator``. Never raises on an integrator
    failure: the result then has ``success=False`` and the samples before it.
    ``progress``: None shows a bar on a terminal after about a second; False never.
    """
    from tqdm import tqdm

    wall0 = time.perf_counter()
    sim = cfg.simulation
    cl = closed_loop if closed_loop is not None else build_closed_loop(cfg)
    t = output_grid(sim.t_final, sim.output_rate)
    dt = 1.0 / sim.output_rate
    chunk = max(1, int(round(CHUNK_SECONDS / dt)))
    step = INTEGRATOR_TABLE[sim.integrator](cl, cfg, dt)

    X = np.empty((len(t), cl.layout.size))
    X[0] = cl.initial_state()
    done, stats, ok, message = 0, {}, True, "ok"
    bar = tqdm(total=float(t[-1]), unit="s", desc=f"simulate ({sim.integrator})", delay=1.0,
               disable=(None if progress is None else not progress), leave=False,
               bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
    try:
        while done < len(t) - 1:
            k = min(chunk, len(t) - 1 - done)
            try:
                Xk, st = step(t[done], X[done], k)
                if not np.all(np.isfinite(Xk)):
                    raise IntegrationError(f"{sim.integrator}: the state became non-finite")
            except IntegrationError as exc:
                if chunk > 1:  # retry in smaller pieces to keep what precedes the failure
                    chunk = max(1, chunk // 10)
                    continue
                ok, message = False, f"{exc} (between t = {t[done]:.6g} s and {t[done + k]:.6g} s)"
                break
            X[done + 1 : done + 1 + k] = Xk
            _add_stats(stats, st)
            done += k
            bar.update(float(t[done] - bar.n))
    finally:
        bar.close()
    t, X = t[: done + 1], X[: done + 1]
    res = SimulationResult(t, X, cl.layout, sim.integrator, ok, message, stats)
    res.signals = evaluate_signals(cl, t, X)
    res.wall_time = time.perf_counter() - wall0
    return res
