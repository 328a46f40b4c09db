"""What a first (uncached) run of a compiled integrator waits for: the host library
built into an empty build cache, holding only what the integrator calls (the RHS for
tsit5-c and dopri-c, plus its Jacobian for cvodes-c, plus the RK4 step for rk4-c) or
everything (the default of build_model). One build per round, each into its own
empty folder; generation and gcc -O3 both timed.

    python -m pytest bench/test_build_parts.py --benchmark-group-by=param:preset
"""

import os
import time

import pytest

from cndsc.codegen.host import HOST_PARTS, build_model
from cndsc.config import load_config
from cndsc.model.closed_loop import build_closed_loop

PARTS = {"rhs (tsit5-c, dopri-c)": (), "rhs + jac (cvodes-c)": ("jac",), "rhs + rk4 (rk4-c)": ("rk4",),
         "all": HOST_PARTS}


@pytest.mark.parametrize("parts", list(PARTS))
@pytest.mark.parametrize("preset", ["case1", "so100"])
def test_first_build(benchmark, tmp_path_factory, monkeypatch, preset, parts):
    cl = build_closed_loop(load_config(preset))
    benchmark.group = f"first-build-{preset}"

    def setup():
        monkeypatch.setenv("CNDSC_BUILD_DIR", str(tmp_path_factory.mktemp("empty")))
        return (), {}

    def build():
        build_model(cl, 1e-3, 1e-4, PARTS[parts])

    benchmark.pedantic(build, setup=setup, rounds=2 if preset == "so100" else 3, iterations=1)
    benchmark.extra_info.update(load=os.getloadavg()[0], at=time.strftime("%H:%M:%S"))
