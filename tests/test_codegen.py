"""Generated C: equivalence with the symbolic and NumPy models, fixed-step accuracy
and order, the build cache, strict and sanitized builds, and a missing compiler."""

import json
import os
import subprocess
import types

import casadi as ca
import numpy as np
import pytest
from conftest import missing_tool
from helpers import random_states, rel_err, run_cndsc, term_scale
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cndsc.codegen.build import STRICT_FLAGS, BuildError, build_library, codegen_dir, compile_c
from cndsc.model.closed_loop import build_closed_loop
from cndsc.codegen.generate import GenerationContext, model_functions, steps_per_interval
from cndsc.codegen.host import CFunction, CompiledError, build_model
from cndsc.config import load_config
from cndsc.check.numpy_model import NumpyClosedLoop
from cndsc.sim.continuous import simulate


@pytest.fixture(scope="module")
def case1(cc):
    cfg = load_config()
    cl = build_closed_loop(cfg)
    return cfg, cl, build_model(cl, 1e-3, 1e-4)


def test_compiled_rhs_matches_casadi_and_numpy_at_10k_states(case1):
    cfg, cl, model = case1
    nm = NumpyClosedLoop(cfg)
    rng = np.random.default_rng(2024)
    count = 10_000
    X = random_states(cl.layout, rng, count)
    T = rng.uniform(0, 10, count)
    C = np.array([model.xdot(T[k], X[k]) for k in range(count)])
    V = np.asarray(cl.rhs.map(count)(T[None, :], X.T)).T
    N = np.array([nm.rhs(T[k], X[k]) for k in range(count)])
    scale = term_scale(cl, T, X)
    assert np.max(np.abs(C - V) / scale) <= 1e-12
    assert np.max(np.abs(C - N) / scale) <= 1e-12
    # the generic ctypes path gives the same numbers as the lean one
    assert np.array_equal(model.rhs(T[0], X[0])[0], C[0])


@settings(max_examples=200, deadline=None)
@given(x=arrays(np.float64, 130, elements=st.floats(-50, 50)), t=st.floats(0, 20))
def test_compiled_rhs_matches_casadi_hypothesis(case1, x, t):
    _, cl, model = case1
    want = np.asarray(cl.rhs(t, x)).ravel()
    scale = term_scale(cl, np.array([t]), x[None, :])[0]
    assert np.max(np.abs(model.xdot(t, x) - want) / scale) <= 1e-12


def test_loader_checks_sizes_and_status(case1):
    _, cl, model = case1
    with pytest.raises(CompiledError, match="expected 2 inputs"):
        model.rhs(0.0)
    with pytest.raises(CompiledError, match="input 1 has 3 values, expected 130"):
        model.rhs(0.0, np.zeros(3))
    with pytest.raises(CompiledError, match="sizes in C"):  # the wrong reference Function
        CFunction(model._lib, "cndsc_rhs", ca.Function("f", [ca.SX.sym("t"), ca.SX.sym("x", 3)],
                                                          [ca.SX.sym("t") * 0 + 1]))
    x0 = cl.initial_state()
    bad = x0.copy()
    bad[3] = np.nan
    X, err = model.rollout("rk4", 0.0, bad, 5)
    assert len(X) == 0 and "non-finite" in err
    X, err = model.rollout("rk4", 0.0, x0, 5)
    assert err is None and X.shape == (5, cl.layout.size)


def test_rk4_c_against_tight_cvodes_is_first_order_on_the_full_model(cc):
    """The full model has kinks (|qdot|, dead zone) and jumps (the inverse's switch),
    so RK4's global error is O(h), not O(h^4). Measured over 1 s: 2.0e-5 rad at
    h = 1e-4 and 8.2e-5 rad at h = 5e-4 (fitted order 0.96)."""
    base = ["simulation.t_final=1"]
    ref = simulate(load_config(sets=base + ["simulation.rtol=1e-11", "simulation.atol=1e-13"]),
                   progress=False, signals=False)
    hs = (1e-4, 2e-4, 5e-4)
    errors = []
    for h in hs:
        r = simulate(load_config(sets=base + ["simulation.integrator='rk4-c'", f"simulation.step={h}"]),
                     progress=False, signals=False)
        assert r.success and r.t[-1] == 1.0
        errors.append(np.abs(r["q"] - ref["q"]).max())
    order = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 0.7 < order < 1.5, (order, errors)
    # the bound the step implies: err <= K h with K = 0.5 rad/s (measured ~0.2)
    assert all(e < 0.5 * h for e, h in zip(errors, hs)), errors


def test_fixed_step_orders_on_a_smooth_special_case(cc):
    """With smoothing 2.0 and a wide Stribeck curve the closed loop is smooth:
    self-convergence of the generated steps gives order 4 (RK4) and 1 (Euler)."""
    cfg = load_config(sets=["simulation.smoothing=2.0", "plant.friction.stribeck_velocity=[0.1, 0.1]"])
    cl = build_closed_loop(cfg)
    model = build_model(cl, 1e-3, 1e-4)
    T, hs = 0.1, [1e-3 / 2**k for k in range(5)]
    for method, want in (("rk4", 4.0), ("euler", 1.0)):
        step = CFunction(model._lib, f"cndsc_{method}_step", model.functions[f"{method}_step"])

        def run(h):
            x = cl.initial_state()
            for k in range(int(round(T / h))):
                x = step(k * h, x, h)[0]
            return x[: cl.layout.plant_size]

        xs = [run(h) for h in hs]
        errors = [np.abs(xs[i] - xs[i + 1]).max() for i in range(len(hs) - 1)]
        slope = np.polyfit(np.log(hs[:-1]), np.log(errors), 1)[0]
        assert abs(slope - want) < 0.3, (method, slope, errors)


def test_steps_per_interval_fits_the_grid():
    assert steps_per_interval(1e-3, 1e-4) == (10, pytest.approx(1e-4))
    k, h = steps_per_interval(1e-3, 3e-4)
    assert k == 4 and h == pytest.approx(2.5e-4) and h <= 3e-4


# --- build cache ----------------------------------------------------------------------


def tiny_model(gain: float):
    """A 2-state closed loop stand-in: enough for the driver, compiles in a second."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    rhs = ca.Function("rhs", [t, x], [ca.vertcat(x[1], -gain * x[0] + ca.sin(t))])
    fake = types.SimpleNamespace(rhs=rhs, layout=types.SimpleNamespace(size=2))
    ctx = GenerationContext()
    for f in model_functions(fake, 1e-2, 1e-3).values():
        ctx.add(f)
    return ctx


def test_build_cache(tmp_path, cc):
    a = build_library(tiny_model(4.0), dims={"CNDSC_NX": 2}, root=tmp_path)
    assert not a.cached and a.path.is_file() and a.path.parent == a.folder
    manifest = json.loads((a.folder / "manifest.json").read_text())
    assert manifest["hash"] in a.path.name and manifest["casadi_version"] == ca.__version__
    assert {"cndsc_rhs", "jac_cndsc_rhs", "cndsc_rk4_interval"} <= set(manifest["functions"])
    # the same model hits the cache
    again = build_library(tiny_model(4.0), dims={"CNDSC_NX": 2}, root=tmp_path)
    assert again.cached and again.path == a.path
    # a changed parameter rebuilds under a new path
    other = build_library(tiny_model(5.0), dims={"CNDSC_NX": 2}, root=tmp_path)
    assert not other.cached and other.path != a.path and other.folder != a.folder
    # other flags are another build too
    flagged = build_library(tiny_model(4.0), dims={"CNDSC_NX": 2}, root=tmp_path,
                            flags=("-O1", "-fPIC", "-shared"))
    assert flagged.folder != a.folder
    # a corrupted library is rebuilt, not loaded
    a.path.write_bytes(b"not a library")
    fixed = build_library(tiny_model(4.0), dims={"CNDSC_NX": 2}, root=tmp_path)
    assert not fixed.cached and fixed.path == a.path
    assert fixed.path.read_bytes() != b"not a library"
    # so is a missing one
    a.path.unlink()
    rebuilt = build_library(tiny_model(4.0), dims={"CNDSC_NX": 2}, root=tmp_path)
    assert not rebuilt.cached and rebuilt.path.is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]  # no temporaries left
    assert manifest["target_cpu"] == "portable"  # tests/test_build_cache.py: CNDSC_NATIVE=1


def test_compiler_errors_are_reported(tmp_path, cc):
    bad = tmp_path / "bad.c"
    bad.write_text("int main(void) { return undeclared; }\n")
    with pytest.raises(BuildError, match="compilation failed") as err:
        compile_c(cc, [bad], tmp_path / "bad", (), [])
    assert "undeclared" in str(err.value)


# --- strict and sanitized builds ------------------------------------------------------------


def test_generated_c_builds_strict_and_runs_clean_under_sanitizers(case1, cc, sanitizers, tmp_path):
    _, cl, model = case1
    src = model.library.folder
    exe = tmp_path / "check"
    compile_c(cc, [codegen_dir() / "test_main.c", src / "host_driver.c", src / "cndsc_model.c"], exe,
              (*STRICT_FLAGS, "-O1", *sanitizers), [src])
    rng = np.random.default_rng(5)
    x = random_states(cl.layout, rng, 1)[0]
    t, dt = 0.37, model.interval
    stdin = f"{t!r} {dt!r}\n" + "\n".join(repr(float(v)) for v in x) + "\n"
    p = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True,
                       env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0"))
    assert p.returncode == 0, p.stderr
    assert "runtime error" not in p.stderr and "AddressSanitizer" not in p.stderr
    out = np.array(p.stdout.split(), dtype=float)
    nx = cl.layout.size
    xdot, rk4, euler = out[:nx], out[nx : 4 * nx].reshape(3, nx), out[4 * nx :].reshape(3, nx)
    scale = term_scale(cl, np.array([t]), x[None, :])[0]
    assert np.max(np.abs(xdot - np.asarray(cl.rhs(t, x)).ravel()) / scale) <= 1e-12
    for method, got in (("rk4", rk4), ("euler", euler)):
        want, err = model.rollout(method, t, x, 3)
        assert err is None
        assert rel_err(got, want) <= 1e-11, method


def test_a_library_holds_only_the_parts_asked_for(case1, cc, tmp_path):
    """The embedded pairs build the RHS alone (on a URDF arm the Jacobian and the RK4
    step are most of the compile): the same RHS bits, strict C, and a clear refusal of
    a rollout it was built without."""
    _, cl, full = case1
    lean = build_model(cl, 1e-3, 1e-4, parts=())
    assert set(lean.functions) == {"rhs"} and lean.library.folder != full.library.folder
    x = random_states(cl.layout, np.random.default_rng(11), 1)[0]
    assert np.array_equal(lean.xdot(0.3, x), full.xdot(0.3, x))
    with pytest.raises(CompiledError, match="built without the 'rk4' step"):
        lean.rollout("rk4", 0.0, x, 1)
    src = lean.library.folder
    compile_c(cc, [src / "host_driver.c", src / "dopri5.c", src / "cndsc_model.c"], tmp_path / "lean.so",
              (*STRICT_FLAGS, "-O1", "-shared", "-fPIC"), [src])
    with pytest.raises(ValueError, match="unknown host parts"):
        build_model(cl, 1e-3, 1e-4, parts=("rk5",))


# --- no compiler -----------------------------------------------------------------------------



@pytest.mark.parametrize("env_change,words", [({"CC": "no-such-cc"}, "CC='no-such-cc': no such compiler"),
                                              ({"PATH": ""}, "no C compiler found")])
def test_without_a_compiler_there_is_a_clear_message_and_other_integrators_work(env_change, words, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env.update(env_change)
    env["CNDSC_BUILD_DIR"] = str(tmp_path / "build")  # nothing cached to fall back on
    p = run_cndsc("simulate", "--integrator", "rk4-c", "--t-final", "0.01", "--no-plot",
                "--out", str(tmp_path / "c"), env=env)
    assert p.returncode == 3 and words in p.stderr and "Traceback" not in p.stderr  # environment, not input
    assert not (tmp_path / "c").exists()  # a refused run leaves no folder
    p = run_cndsc("simulate", "--integrator", "cvodes", "--t-final", "0.01", "--no-plot",
                "--out", str(tmp_path / "v"), env=env)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "v" / "results.npz").is_file()


@pytest.mark.parametrize("integrator", ["rk4-c", "euler-c", "cvodes-c"])
def test_compiled_integrators_write_the_same_result_files(integrator, tmp_path, cc):
    out = tmp_path / integrator
    p = run_cndsc("simulate", "--integrator", integrator, "--t-final", "0.2", "--no-plot", "--out", str(out),
                env=dict(os.environ))
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    r = np.load(out / "results.npz")
    assert m["integrator"]["name"] == integrator and r["q"].shape == (201, 2)
    ref = simulate(load_config(sets=["simulation.t_final=0.2"]), progress=False, signals=False)
    # tolerance-limited (cvodes-c), or step-limited at h = 1e-4: O(h) with kinks
    tol = {"cvodes-c": 1e-6, "rk4-c": 5e-5, "euler-c": 5e-4}[integrator]  # measured: 9e-8, 1.9e-5, 2.1e-4
    assert np.abs(r["q"] - ref["q"]).max() < tol


# --- the drive controller's C interface ----------------------------------------------------

TWO = """#include <stdio.h>
#include <string.h>
#include "A.h"
#include "B.h"
/* two controllers in one image: per line 5 N inputs; prints both statuses and outputs */
int main(void) {
  static A_state a; /* zeroed, never initialised */
  static B_state b;
  A_real ia[5 * UA_N], ua[UA_N];
  B_real ib[5 * UB_N], ub[UB_N], zero = 0;
  double v[5 * UA_N];
  int k, first = 1, bad = 0;
  memset(ia, 0, sizeof ia);
  memset(ib, 0, sizeof ib);
  bad |= A_step(&a, ia, ia, ia, ia, ia, ua) != UA_NOT_INITIALISED || ua[0] != 0;
  bad |= B_step(&b, ib, ib, ib, ib, ib, ub) != UB_NOT_INITIALISED;
  bad |= A_step(NULL, ia, ia, ia, ia, ia, ua) != UA_BAD_ARGUMENT || B_init(&b, ib, ib, NULL, ib, ib) != UB_BAD_ARGUMENT;
  bad |= A_state_size() != sizeof(A_state) || B_real_size() != sizeof(B_real) || A_abi_version() != UA_ABI_VERSION;
  for (;;) {
    for (k = 0; k < 5 * UA_N; ++k)
      if (scanf("%lf", &v[k]) != 1) goto done;
    for (k = 0; k < 5 * UA_N; ++k) ia[k] = (A_real)v[k], ib[k] = (B_real)v[k];
    if (first) {
      bad |= A_init(&a, ia, ia + UA_N, ia + 2 * UA_N, ia + 3 * UA_N, ia + 4 * UA_N) != UA_OK;
      bad |= B_init(&b, ib, ib + UB_N, ib + 2 * UB_N, ib + 3 * UB_N, ib + 4 * UB_N) != UB_OK;
      first = 0;
    }
    printf("%d ", A_step(&a, ia, ia + UA_N, ia + 2 * UA_N, ia + 3 * UA_N, ia + 4 * UA_N, ua));
    printf("%d", B_step(&b, ib, ib + UB_N, ib + 2 * UB_N, ib + 3 * UB_N, ib + 4 * UB_N, ub));
    for (k = 0; k < UA_N; ++k) printf(" %.17g %.17g", (double)ua[k], (double)ub[k]);
    printf("\\n");
  }
done:
  ib[UB_N] = zero / zero; /* NaN */
  bad |= B_step(&b, ib, ib + UB_N, ib + 2 * UB_N, ib + 3 * UB_N, ib + 4 * UB_N, ub) != UB_BAD_INPUT;
  ia[0] = 1 / (A_real)zero; /* Inf */
  bad |= A_step(&a, ia, ia + UA_N, ia + 2 * UA_N, ia + 3 * UA_N, ia + 4 * UA_N, ua) != UA_BAD_INPUT;
  return bad;
}
"""


def drive_inputs(steps: int, ts: float) -> np.ndarray:
    """(steps, 5, 2) smooth measurements and references near case1's start."""
    t = ts * np.arange(steps)[:, None]
    w = np.array([[3.0, 5.0]])
    q, q_ref = 0.05 * np.sin(w * t), 0.1 * np.sin(t + 0 * w)
    return np.stack([q, 0.05 * w * np.cos(w * t), 0.5 * np.sin(2 * w * t), q_ref, 0.1 * np.cos(t + 0 * w)], axis=1)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_two_prefixed_controllers_link_into_one_strict_sanitized_image(precision, tmp_path, cc, sanitizers):
    """Two controllers (other gains, other prefixes; one MCU and one host variant) in
    one executable built with -Wall -Wextra -Werror -Wdouble-promotion and ASan/UBSan:
    no duplicate symbols, every global symbol prefixed, and each gives what its own
    host library gives."""
    from cndsc.codegen.controller import controller_sources
    from cndsc.codegen.drive_host import build_host_controller
    import shutil

    if shutil.which("nm") is None:
        missing_tool("nm (binutils)")
    cfgs = {"left_ctrl": load_config(), "right_ctrl": load_config(sets=["controller.k=[10.0, 20.0, 30.0]"])}
    targets = dict(zip(cfgs, ("mcu", "host") if precision == "float64" else ("host", "mcu")))
    flags = (*STRICT_FLAGS, "-Wdouble-promotion", "-O1", *sanitizers)
    objects = []
    for prefix, cfg in cfgs.items():
        src = controller_sources(cfg, precision, 10000.0, targets[prefix], prefix=prefix)
        (tmp_path / f"{prefix}.c").write_text(src.c)
        (tmp_path / f"{prefix}.h").write_text(src.h)
        obj = tmp_path / f"{prefix}.o"
        compile_c(cc, [tmp_path / f"{prefix}.c"], obj, ("-c", *flags), [tmp_path], libs=())
        nm = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True,
                            check=True).stdout.split("\n")
        names = [line.split()[-1] for line in nm if line.strip()]
        assert names and all(n.startswith(prefix + "_") for n in names), names
        objects.append(obj)
    main = TWO.replace("UA_", "LEFT_CTRL_").replace("UB_", "RIGHT_CTRL_").replace("A_", "left_ctrl_")
    main = main.replace("B_", "right_ctrl_").replace('"A.h"', '"left_ctrl.h"').replace('"B.h"', '"right_ctrl.h"')
    (tmp_path / "main.c").write_text(main)
    exe = tmp_path / "two"
    compile_c(cc, [tmp_path / "main.c", *objects], exe, flags, [tmp_path])  # a duplicate would not link
    steps = 300
    inputs = drive_inputs(steps, 1e-4)
    stdin = "\n".join(" ".join(repr(float(v)) for v in row.ravel()) for row in inputs) + "\n"
    p = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "runtime error" not in p.stderr and "AddressSanitizer" not in p.stderr
    out = np.array([line.split() for line in p.stdout.splitlines()], dtype=float)
    assert out.shape == (steps, 2 + 2 * 2) and not out[:, :2].any()
    got = {"left_ctrl": out[:, 2::2], "right_ctrl": out[:, 3::2]}
    for prefix, cfg in cfgs.items():
        host = build_host_controller(cfg, precision, 10000.0, prefix=prefix)
        assert host.init(*inputs[0]) == 0
        want = np.array([host.step(*inputs[k])[0] for k in range(steps)])
        assert np.abs(got[prefix] - want).max() <= 1e-6 * np.abs(want).max(), prefix
    assert np.abs(got["left_ctrl"] - got["right_ctrl"]).max() > 1e-3 * np.abs(got["left_ctrl"]).max()


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_header_macros_promote_nothing_to_double(precision, tmp_path, cc):
    """User code using every macro of the header builds with -Wdouble-promotion -Werror."""
    import re

    from cndsc.codegen.controller import controller_sources

    src = controller_sources(load_config(), precision, 10000.0, "mcu")
    (tmp_path / "cndsc_ctrl.h").write_text(src.h)
    macros = [m for m in re.findall(r"^#define (\w+)", src.h, re.M) if m != "CNDSC_CTRL_H"]
    real, two = ("float", "2.0f") if precision == "float32" else ("double", "2.0")
    body = "".join(f"  acc += {two} * {m};\n" for m in macros)
    (tmp_path / "user.c").write_text(
        f'#include "cndsc_ctrl.h"\n{real} user(void);\n{real} user(void) {{\n'
        f"  {real} x = {two} * CNDSC_CTRL_SAMPLE_TIME, acc = 0;\n{body}  return x + acc;\n}}\n")
    compile_c(cc, [tmp_path / "user.c"], tmp_path / "user.o",
              ("-c", *STRICT_FLAGS, "-Wdouble-promotion", "-Wfloat-conversion"), [tmp_path], libs=())
    assert {"CNDSC_CTRL_SAMPLE_TIME", "CNDSC_CTRL_ABI_VERSION", "CNDSC_CTRL_NOT_INITIALISED"} <= set(macros)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("flag", ["-ffast-math", "-ffinite-math-only"])
def test_non_finite_inputs_are_caught_under_fast_math(precision, flag, cc):
    from cndsc.codegen.drive_host import HOST_CTRL_FLAGS, build_host_controller

    host = build_host_controller(load_config(), precision, 10000.0, flags=(*HOST_CTRL_FLAGS, flag))
    y = drive_inputs(1, 1e-4)[0]
    assert host.step(*y)[1] == 5  # before init
    assert host.init(*y) == 0 and host.step(*y)[1] == 0
    u0, xc0 = host.step(*y)[0], host.xc
    for k, j in ((0, 1), (1, 0), (2, 1), (3, 0), (4, 1)):
        for bad in (np.nan, np.inf, -np.inf):
            z = y.copy()
            z[k, j] = bad
            u, status = host.step(*z)
            assert status == 1, (k, j, bad)
            assert np.array_equal(u, u0) and np.array_equal(host.xc, xc0)


def test_host_loader_checks_precision_prefix_and_alignment(cc):
    import ctypes as C

    from cndsc.codegen.drive_host import ControllerLibraryError, HostController, build_host_controller

    h64 = build_host_controller(load_config(), "float64", 10000.0)
    assert C.addressof(h64._state) % h64.state_align == 0 and h64.state_align >= 8
    assert h64.state_size >= 8 * (122 + 2) + 8
    with pytest.raises(ControllerLibraryError, match="64-bit reals, the view asked for float32"):
        HostController(h64.library, 2, 122, "float32")
    with pytest.raises(ControllerLibraryError, match="no other_abi_version"):
        HostController(h64.library, 2, 122, "float64", prefix="other")
    h32 = build_host_controller(load_config(), "float32", 10000.0)
    with pytest.raises(ControllerLibraryError, match="32-bit reals, the view asked for float64"):
        HostController(h32.library, 2, 122, "float64")


def test_codegen_prefix_option(tmp_path):
    p = run_cndsc("codegen", "--target", "mcu", "--prefix", "joint_ctrl", "--replay-seconds", "0",
                  "--out", str(tmp_path / "j"))
    assert p.returncode == 0, p.stderr
    names = {f.name for f in (tmp_path / "j").iterdir()}
    assert {"joint_ctrl.c", "joint_ctrl.h", "Makefile", "README.md"} <= names
    h = (tmp_path / "j" / "joint_ctrl.h").read_text()
    assert "typedef float joint_ctrl_real;" in h and "#define JOINT_CTRL_N 2" in h and "cndsc_ctrl" not in h
    assert "libjoint_ctrl.a" in (tmp_path / "j" / "Makefile").read_text()
    for bad, words in ((["--target", "mcu", "--prefix", "9lives"], "not a C identifier"),
                       (["--target", "mcu", "--prefix", "x_"], "not ending"),
                       (["--target", "host", "--prefix", "x"], "--prefix: not for --target host")):
        p = run_cndsc("codegen", "--out", str(tmp_path / "bad"), *bad)
        assert p.returncode == 2 and words in p.stderr and "Traceback" not in p.stderr, p.stderr
