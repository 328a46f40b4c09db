"""dopri-c (Dormand-Prince 5(4) in C, codegen/dopri5.c) on Case 1: 10 s simulated at
1 kHz output, set up outside the timed region, against the cost of its right-hand-side
evaluations measured in the same process.

extra_info: the counts (``nfev``, ``nsteps``, ``nrejected``), ``rhs_ns`` (one RHS
evaluation in a C loop, as test_rhs.py's ``test_rhs_c_loop_in_c``: the state of a
case1 run at t = 0.5 s), ``rhs_work_ms`` = nfev x rhs_ns, and ``ratio`` = the median
wall time / rhs_work_ms (the issue's goal: at most 3; ``ratio_min`` of the fastest
round); ``cpu_ms_min``, ``rhs_cpu_ns`` and ``ratio_cpu`` the same in the thread's CPU
time (the fastest round), which a shared machine disturbs less. rtol 1e-7 is the tolerance at
which dopri-c is as accurate against the golden run as CVODES at 1e-6
(tests/test_dopri.py).
"""

import time

import pytest
from test_rhs import LOOP, x_mid

from cndsc.config import load_config
from cndsc.sim.continuous import prepare, simulate

RUNS = {
    "rtol1e-6": ["simulation.rtol=1e-6", "simulation.atol=1e-8"],
    "rtol1e-7": ["simulation.rtol=1e-7", "simulation.atol=1e-8"],
    "rtol1e-8": ["simulation.rtol=1e-8", "simulation.atol=1e-10"],
}


def rhs_cost_ns(model, cl, clock=time.perf_counter, repeats: int = 200) -> float:
    """The fastest of ``repeats`` timed calls of LOOP evaluations in C, per evaluation."""
    t, x = x_mid(cl)
    model.rhs_loop(t, x, LOOP)
    best = float("inf")
    for _ in range(repeats):
        tic = clock()
        model.rhs_loop(t, x, LOOP)
        best = min(best, clock() - tic)
    return best / LOOP * 1e9


@pytest.mark.parametrize("name", list(RUNS))
def test_dopri_case1_10s(benchmark, name):
    from cndsc.codegen.host import build_model

    cfg = load_config("case1", sets=["simulation.integrator='dopri-c'", *RUNS[name]])
    prepared = prepare(cfg)
    model = build_model(prepared.closed_loop, 1.0 / cfg.simulation.output_rate, cfg.simulation.step)  # cached
    benchmark.group = "dopri-case1-10s"
    benchmark.extra_info["setup_s"] = prepared.setup_s

    cpu = []

    def run():
        tic = time.thread_time()
        res = simulate(cfg, prepared=prepared, progress=False, signals=False)
        cpu.append(time.thread_time() - tic)
        assert res.success and res.t[-1] == 10.0
        return res

    res = benchmark.pedantic(run, rounds=30, iterations=1, warmup_rounds=2)
    rhs_ns = rhs_cost_ns(model, prepared.closed_loop)
    # the thread's CPU time as well: on a shared machine it is what the run costs while
    # other processes take turns on the cores
    rhs_cpu_ns = rhs_cost_ns(model, prepared.closed_loop, time.thread_time)
    nfev = int(res.stats["nfevals"])
    work_ms = nfev * rhs_ns * 1e-6
    stats = benchmark.stats.stats
    benchmark.extra_info.update(nfev=nfev, nsteps=int(res.stats["nsteps"]), nrejected=int(res.stats["nrejected"]),
                                rhs_ns=rhs_ns, rhs_work_ms=work_ms, ratio=stats.median * 1e3 / work_ms,
                                ratio_min=stats.min * 1e3 / work_ms, cpu_ms_min=min(cpu) * 1e3,
                                rhs_cpu_ns=rhs_cpu_ns, ratio_cpu=min(cpu) / (nfev * rhs_cpu_ns * 1e-9))


@pytest.mark.parametrize("grid", ["1kHz", "end-only"])
@pytest.mark.parametrize("method", ["tsit5", "dopri5"])
def test_erk_one_call_where_the_time_goes(benchmark, method, grid):
    """One cndsc_erk_solve call over Case 1's 10 s (no chunks, no Python between them),
    on the 1 kHz output grid and with the final time alone: the difference is what the
    dense output and writing its 10 000 rows cost; ``simulate`` on top adds its chunks
    (test_dopri_case1_10s). rtol 1e-6, atol 1e-8."""
    import numpy as np

    from cndsc.codegen.host import build_model

    cfg = load_config("case1")
    prepared = prepare(cfg)
    cl = prepared.closed_loop
    model = build_model(cl, 1.0 / cfg.simulation.output_rate, cfg.simulation.step, parts=())
    x0 = np.asarray(cl.initial_state(), float).ravel()
    t_out = np.arange(1, 10001) * 1e-3 if grid == "1kHz" else np.array([10.0])
    out = np.zeros((len(t_out), model.nx))
    benchmark.group = "erk-one-call-case1-10s"

    def run():
        solver = model.dopri(1e-6, 1e-8, 10.0, 10 ** 6, method)
        _, counts, err = solver.solve(0.0, x0, t_out, out)
        assert err is None
        return counts

    counts = benchmark.pedantic(run, rounds=30, iterations=1, warmup_rounds=2)
    benchmark.extra_info.update(nfev=int(counts["nfevals"]), rows=len(t_out))
