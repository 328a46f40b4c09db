"""Integrators over the output grid, in chunks, with one result object.

The integrator table ``INTEGRATORS`` maps a name to a chunk-stepper factory. Each
factory returns ``step(t0, x0, k) -> (X, stats)`` that advances ``k`` output
intervals from ``t0`` and returns the ``k`` states on the grid (shape (k, size)). The
driver ``simulate`` calls it chunk by chunk so that a progress bar can move and a
failure keeps everything computed before it.
"""

from __future__ import annotations

import ctypes
import functools
import sys
import time
from pathlib import Path
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from cndsc.model.closed_loop import SIGNAL_NAMES, ClosedLoop, build_closed_loop
from cndsc.config import Config, ConfigError
from cndsc.sim.budget import check_budget
from cndsc.util import interrupt
from cndsc.sim.result import IntegrationError, SimulationResult, check_result, evaluate_signals, output_grid, q_ref

__all__ = ["Prepared", "prepare", "simulate", "INTEGRATOR_TABLE", "single_threaded_lapack", "check_finite_start"]

#: Simulated seconds per chunk, by integrator. CVODES and IDAS restart at every
#: chunk (order 1, tiny first step) and each chunk length needs its own integrator
#: object (~20 ms to build), so their chunks are long and all of one length; SciPy
#: is slow per simulated second, so its chunks are short to keep the bar moving.
#: A failed chunk is retried in pieces of a tenth so that little before the failure
#: is lost.
#: wall time one integrator call may take before the chunk shrinks; compiled code sees
#: Ctrl-C only between calls
MAX_CALL_SECONDS = 0.3
#: the integrators whose chunk may shrink at no cost (the CasADi ones build an integrator
#: per chunk length, and see Ctrl-C inside their callbacks anyway)
SHRINKABLE = ("rk4-c", "euler-c", "dopri-c", "tsit5-c")
CHUNK_SECONDS = {"cvodes": 1.0, "idas": 1.0, "cvodes-c": 1.0, "scipy": 0.1, "rk4-c": 1.0, "euler-c": 1.0,
                 "dopri-c": 1.0, "tsit5-c": 1.0}


def _add_stats(total: dict, new: dict) -> None:
    for k, v in new.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            total[k] = total.get(k, 0) + v


def _casadi_stepper(cl: ClosedLoop, cfg: Config, solver: str, dt: float, chunk: int,
                    rhs: ca.Function | None = None):
    """CVODES or IDAS on the symbolic model, or CVODES on ``rhs`` (a compiled
    ``casadi.external``); one integrator per chunk length, the usual one built now."""
    n = cl.layout.n
    sym = ca.SX if rhs is None else ca.MX  # an external Function takes MX only
    tau = sym.sym("tau")
    t_off = sym.sym("t_offset")
    x = sym.sym("x", cl.layout.size)
    sim = cfg.simulation
    opts = dict(abstol=sim.atol, reltol=sim.rtol, max_num_steps=sim.max_steps,
                linear_solver=sim.linear_solver, disable_internal_warnings=True, show_eval_warnings=False)
    if solver == "cvodes":
        opts.update(linear_multistep_method=sim.cvodes_method,
                    nonlinear_solver_iteration=sim.nonlinear_iteration)
        dae = {"t": tau, "x": x, "p": t_off, "ode": (rhs or cl.rhs)(tau + t_off, x)}
    else:
        a = ca.SX.sym("a", n)
        ode, alg = cl.dae(tau + t_off, x, a)
        dae = {"t": tau, "x": x, "z": a, "p": t_off, "ode": ode, "alg": alg}
    cache: dict[int, tuple] = {}
    i_x0, i_p, i_z0 = (ca.integrator_in().index(s) for s in ("x0", "p", "z0"))
    i_xf = ca.integrator_out().index("xf")

    def integrator(k: int):
        """The integrator for k samples and a zero-copy buffer bound to its own arrays
        (DM -> NumPy conversion of a whole chunk costs ~40 ns a value)."""
        if k not in cache:
            grid = dt * np.arange(1, k + 1)
            F = ca.integrator(f"{solver}_{k}", solver, dae, 0.0, grid, opts)
            buf, evaluate = F.buffer()
            arrays = {"x0": np.zeros(cl.layout.size), "p": np.zeros(1), "z0": np.zeros(n),
                      "xf": np.zeros((k, cl.layout.size))}  # xf is nx x k column-major
            buf.set_arg(i_x0, memoryview(arrays["x0"]))
            buf.set_arg(i_p, memoryview(arrays["p"]))
            if solver == "idas":
                buf.set_arg(i_z0, memoryview(arrays["z0"]))
            buf.set_res(i_xf, memoryview(arrays["xf"]))
            cache[k] = (F, buf, evaluate, arrays)
        return cache[k]

    integrator(chunk)
    qddot = SIGNAL_NAMES.index("qddot")

    def step(t0: float, x0: np.ndarray, k: int):
        F, buf, evaluate, arrays = integrator(k)
        arrays["x0"][:] = x0
        arrays["p"][0] = t0
        if solver == "idas":  # a consistent guess of the accelerations
            arrays["z0"][:] = np.asarray(cl.signals(t0, x0)[qddot]).ravel()
        try:
            evaluate()
        except RuntimeError as exc:
            raise IntegrationError(_casadi_reason(str(exc), solver, sim.max_steps)) from None
        if buf.ret():
            raise IntegrationError(f"{solver} failed with status {buf.ret()}")
        counters = {k: v for k, v in buf.stats().items() if k.startswith("n") and not k.endswith("B")}
        return arrays["xf"].copy(), counters

    return step


_STIFF = 'stiff? try simulation.nonlinear_iteration = "newton"'
_SWITCH = "a non-smooth switch? see simulation.smoothing"
#: SUNDIALS flag -> what it means here
_REASONS = {
    "CV_TOO_MUCH_WORK": "more than simulation.max_steps = {max_steps} solver steps in one output interval",
    "IDA_TOO_MUCH_WORK": "more than simulation.max_steps = {max_steps} solver steps in one output interval",
    "CV_ERR_FAILURE": f"the error test failed repeatedly at the minimum step ({_SWITCH})",
    "IDA_ERR_FAIL": f"the error test failed repeatedly at the minimum step ({_SWITCH})",
    "CV_CONV_FAILURE": f"the corrector failed to converge repeatedly ({_STIFF})",
    "IDA_CONV_FAIL": "the corrector failed to converge repeatedly",
    "CV_TOO_MUCH_ACC": "the tolerances are too tight for double precision",
    "IDA_TOO_MUCH_ACC": "the tolerances are too tight for double precision",
    "CV_RHSFUNC_FAIL": "the right-hand side could not be evaluated",
    "IDA_RES_FAIL": "the residual could not be evaluated",
    "IDA_NO_RECOVERY": "the residual failed and could not recover",
    "IDA_LINESEARCH_FAIL": "the consistent-initial-condition line search failed",
}


def _casadi_reason(text: str, solver: str, max_steps: int) -> str:
    """SUNDIALS' flag from CasADi's long error text, and what it means here."""
    for flag, why in _REASONS.items():
        if flag in text:
            return f"{solver} failed with {flag}: {why.format(max_steps=max_steps)}"
    last = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return f"{solver} failed: {last[-1] if last else text}"


def _scipy_stepper(cl: ClosedLoop, cfg: Config, dt: float, chunk: int):
    """solve_ivp on the independent NumPy model."""
    from scipy.integrate import solve_ivp

    from cndsc.check.numpy_model import NumpyClosedLoop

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


def _fixed_step_stepper(cl: ClosedLoop, cfg: Config, dt: float, chunk: int, method: str):
    """rk4-c / euler-c: the generated rollout, one ctypes call per chunk."""
    from cndsc.codegen.host import build_model

    model = build_model(cl, dt, cfg.simulation.step, parts=(method,))
    evals = {"rk4": 4, "euler": 1}[method]

    def step(t0: float, x0: np.ndarray, k: int):
        X, err = model.rollout(method, t0, x0, k)
        if err:
            raise IntegrationError(f"{method}-c (h = {model.h:.3g} s): {err}", partial=X)
        return X, {"nsteps": k * model.steps, "nfevals": evals * k * model.steps}

    return step


def _compiled_cvodes_stepper(cl: ClosedLoop, cfg: Config, dt: float, chunk: int):
    """CVODES on the compiled RHS and its compiled Jacobian (casadi.external)."""
    from cndsc.codegen.host import build_model

    model = build_model(cl, dt, cfg.simulation.step, parts=("jac",))
    ext = ca.external("cndsc_rhs", str(model.library.path))
    return _casadi_stepper(cl, cfg, "cvodes", dt, chunk, rhs=ext)


def _dopri_stepper(cl: ClosedLoop, cfg: Config, dt: float, chunk: int, method: str = "dopri5"):
    """dopri-c / tsit5-c: Dormand-Prince or Tsitouras 5(4) in C (codegen/dopri5.c,
    SciPy's RK45 algorithm) on the generated RHS, one ctypes call per chunk, writing
    into the caller's rows (``step.fills``). A chunk that starts where the last one
    ended continues its integration (step size, FSAL derivative), so the steps do not
    depend on the chunk length; the integrator never steps past t_final."""
    from cndsc.codegen.host import build_model

    sim = cfg.simulation
    model = build_model(cl, dt, sim.step, parts=())  # the RHS alone
    rate = float(sim.output_rate)
    t_end = max(float(sim.t_final), round(sim.t_final * rate) / rate)  # the grid's last time
    solver = model.dopri(sim.rtol, sim.atol, t_end, sim.max_steps, method)

    def step(t0: float, x0: np.ndarray, k: int, out: np.ndarray | None = None):
        j0 = round(t0 * rate)
        t_out = np.arange(j0 + 1, j0 + k + 1) / rate  # the output grid's own values
        X, counts, err = solver.solve(t0, x0, t_out, out=out)
        if err:
            raise IntegrationError(f"{sim.integrator} failed: {err}", partial=X)
        return X, counts

    step.fills = True
    return step


#: name -> factory(closed_loop, cfg, output interval, chunk samples) -> step
INTEGRATOR_TABLE: dict[str, Callable] = {
    "cvodes": lambda cl, cfg, dt, chunk: _casadi_stepper(cl, cfg, "cvodes", dt, chunk),
    "idas": lambda cl, cfg, dt, chunk: _casadi_stepper(cl, cfg, "idas", dt, chunk),
    "scipy": _scipy_stepper,
    "cvodes-c": _compiled_cvodes_stepper,
    "rk4-c": lambda cl, cfg, dt, chunk: _fixed_step_stepper(cl, cfg, dt, chunk, "rk4"),
    "euler-c": lambda cl, cfg, dt, chunk: _fixed_step_stepper(cl, cfg, dt, chunk, "euler"),
    "dopri-c": _dopri_stepper,
    "tsit5-c": lambda cl, cfg, dt, chunk: _dopri_stepper(cl, cfg, dt, chunk, "tsit5"),
}


@dataclass(frozen=True)
class Prepared:
    """Everything a run needs that does not depend on the run: the closed loop, the
    integrator objects (and, for the compiled integrators, the loaded library)."""

    cfg: Config
    closed_loop: ClosedLoop
    step: Callable
    chunk: int
    setup_s: float


@functools.cache
def single_threaded_lapack() -> bool:
    """Run CasADi's bundled OpenBLAS (behind the lapacklu/lapackqr solvers) on one
    thread. A 130 x 130 LU gains nothing from threads, and the thread count changes
    the last digits of the factorisation: without this, the same run gives different
    results in a process with 2 threads and in a Dask worker limited to 1 (~1e-8)."""
    lib = Path(ca.__file__).resolve().parent / "libcasadi-tp-openblas.so.0"
    if not lib.exists():
        return False
    blas = ctypes.CDLL(str(lib))
    blas.openblas_set_num_threads.argtypes = [ctypes.c_int]
    blas.openblas_set_num_threads(1)
    return True


def check_finite_start(cl: ClosedLoop) -> None:
    """The right-hand side at the initial state is finite, or ConfigError: a parameter
    so large or small that the model overflows (e.g. plant.links.mass = 1e300) would
    otherwise surface as a solver's first-evaluation error."""
    with np.errstate(all="ignore"):
        xdot = np.asarray(cl.rhs(0.0, cl.initial_state())).ravel()
    if not np.all(np.isfinite(xdot)):
        bad = [name for name in cl.layout.names if not np.all(np.isfinite(xdot[cl.layout.slice(name)]))]
        raise ConfigError(f"the closed loop is not finite at the initial state (the derivative of "
                          f"{', '.join(bad[:4])}): a parameter is out of range for this model")


class _NoBar:
    n = 0.0

    def update(self, _dt: float) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: float, desc: str, progress: bool | None):
    """A tqdm bar in simulated seconds (None: on a terminal, after about a second); off
    a terminal tqdm is not even imported."""
    if progress is False or (progress is None and not sys.stderr.isatty()):
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="s", desc=desc, delay=1.0, disable=None if progress is None else False,
                leave=False, bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")


def prepare(cfg: Config, closed_loop: ClosedLoop | None = None) -> Prepared:
    """Build the closed loop (unless given) and the integrator of ``cfg``.

    Raises BuildError for the compiled integrators when no library can be built."""
    tic = time.perf_counter()
    check_budget(cfg)
    single_threaded_lapack()
    sim = cfg.simulation
    cl = closed_loop if closed_loop is not None else build_closed_loop(cfg)
    check_finite_start(cl)
    dt = 1.0 / sim.output_rate
    chunk = max(1, int(round(CHUNK_SECONDS[sim.integrator] / dt)))
    step = INTEGRATOR_TABLE[sim.integrator](cl, cfg, dt, chunk)
    return Prepared(cfg, cl, step, chunk, time.perf_counter() - tic)


def simulate(
    cfg: Config,
    closed_loop: ClosedLoop | None = None,
    progress: bool | None = None,
    signals: bool = True,
    prepared: Prepared | None = None,
    raise_on_failure: bool = True,
) -> SimulationResult:
    """Integrate the continuous closed loop of ``cfg`` over [0, t_final] on the output grid.

    Parameters
    ----------
    cfg : Config
        With ``simulation.controller = "continuous"`` (use :func:`cndsc.run` for a
        sampled configuration); the integrator is ``cfg.simulation.integrator``.
    closed_loop : ClosedLoop, optional
        A loop already built from ``cfg``.
    progress : bool, optional
        None shows a bar on a terminal after about a second; False never.
    signals : bool
        Also evaluate every named signal along the result (``res.signals``).
    prepared : Prepared, optional
        From :func:`prepare`, to reuse integrators across runs.
    raise_on_failure : bool
        If True (default), an integrator failure or a divergence raises
        :class:`IntegrationError` (its ``result`` holds the samples before it); if
        False the result comes back with ``success=False`` and ``message``.

    Returns
    -------
    SimulationResult
    """
    if cfg.simulation.controller != "continuous":
        raise ValueError("simulate: simulation.controller is 'sampled'; cndsc.run(cfg) runs the sampled loop")

    wall0 = time.perf_counter()
    sim = cfg.simulation
    if prepared is None:
        prepared = prepare(cfg, closed_loop)
    elif prepared.cfg != cfg:
        raise ValueError("simulate: `prepared` was made for another configuration")
    cl, step, chunk = prepared.closed_loop, prepared.step, prepared.chunk
    fills = getattr(step, "fills", False)  # writes into the rows it is given
    t = output_grid(sim.t_final, sim.output_rate)
    wall_integrate = 0.0

    X = np.empty((len(t), cl.layout.size))
    X[0] = cl.initial_state()
    done, stats, ok, message = 0, {}, True, "ok"
    bar = progress_bar(float(t[-1]), f"simulate ({sim.integrator})", progress)
    with interrupt.watch():  # Ctrl-C/SIGTERM survive CasADi's callbacks
        try:
            while done < len(t) - 1:
                k = min(chunk, len(t) - 1 - done)
                tic = time.perf_counter()
                rows = X[done + 1 : done + 1 + k]
                try:
                    Xk, st = step(t[done], X[done], k, out=rows) if fills else step(t[done], X[done], k)
                    if not np.all(np.isfinite(Xk)):
                        raise IntegrationError(f"{sim.integrator}: the state became non-finite")
                except IntegrationError as exc:
                    interrupt.check()  # a Ctrl-C that CasADi reported as a failed evaluation
                    if exc.partial is not None and len(exc.partial):  # keep what it computed
                        m = len(exc.partial)
                        X[done + 1 : done + 1 + m] = exc.partial
                        done += m
                    elif chunk > 1:  # retry in smaller pieces to keep what precedes the failure
                        chunk = max(1, chunk // 10)
                        continue
                    ok, message = False, f"{exc} (after t = {t[done]:.6g} s)"
                    break
                if Xk is not rows:
                    rows[:] = Xk
                _add_stats(stats, st)
                done += k
                wall = time.perf_counter() - tic
                wall_integrate += wall
                interrupt.check()
                if wall > MAX_CALL_SECONDS and chunk > 1 and sim.integrator in SHRINKABLE:
                    chunk = max(1, int(chunk * MAX_CALL_SECONDS / wall))  # compiled loops: Ctrl-C within 1 s
                if sim.divergence_limit > 0:
                    err = np.abs(Xk[:, : cl.layout.n] - q_ref(cfg, t[done - k + 1 : done + 1]))
                    if err.max() > sim.divergence_limit:
                        ok, message = False, (f"diverged: |q - q_d| exceeded simulation.divergence_limit = "
                                              f"{sim.divergence_limit:g} rad by t = {t[done]:.6g} s")
                        break
                bar.update(float(t[done] - bar.n))
        finally:
            bar.close()
    t, X = t[: done + 1], X[: done + 1]
    stats["integration_wall_s"] = wall_integrate
    stats["setup_wall_s"] = prepared.setup_s
    res = SimulationResult(t, X, cl.layout, sim.integrator, ok, message, stats)
    if signals:
        res.signals = evaluate_signals(cl, t, X)
    res.wall_time = time.perf_counter() - wall0
    return check_result(res, raise_on_failure)
