"""ctypes loader of the generated closed loop, and the compiled integrators.

``CFunction`` wraps one generated CasADi function: explicit argtypes/restype, the
number and sizes of its inputs and outputs checked against the reference
``casadi.Function``, work arrays sized from the generated ``*_work`` query, and a
non-zero status raised as :class:`CompiledError`. ``CompiledModel`` adds the
hand-written loops of ``codegen/host_driver.c`` (RHS loop, rollouts) and the
Dormand-Prince 5(4) integrator of ``codegen/dopri5.c`` (:class:`Dopri`), so that an
integration makes one ctypes call per chunk of output, not per step.
"""

from __future__ import annotations

import ctypes as C
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from cndsc.codegen.build import BuiltLibrary, build_library
from cndsc.model.closed_loop import ClosedLoop
from cndsc.codegen.generate import (FIXED_STEP_METHODS, HOST_PARTS, PREFIX, GenerationContext, model_functions,
                                    steps_per_interval)

__all__ = ["CompiledError", "CFunction", "CompiledModel", "Dopri", "build_model", "ROLLOUT_METHODS"]

ROLLOUT_METHODS = {"rk4": 0, "euler": 1}
_STATUS = {1: "a generated function returned an error", 2: "the state became non-finite",
           3: "bad argument"}

_dp = C.POINTER(C.c_double)
_ip = C.POINTER(C.c_longlong)


class CompiledError(RuntimeError):
    """A compiled function returned a non-zero status or does not match its Function."""


class CFunction:
    """One generated function ``name`` of ``lib``, checked against ``ref``."""

    def __init__(self, lib: C.CDLL, name: str, ref: ca.Function):
        self.name = name
        self._f = getattr(lib, name)
        self._f.argtypes = [C.POINTER(_dp), C.POINTER(_dp), _ip, _dp, C.c_int]
        self._f.restype = C.c_int
        for suffix, restype in (("_n_in", C.c_longlong), ("_n_out", C.c_longlong)):
            getattr(lib, name + suffix).argtypes = []
            getattr(lib, name + suffix).restype = restype
        n_in, n_out = getattr(lib, name + "_n_in")(), getattr(lib, name + "_n_out")()
        if (n_in, n_out) != (ref.n_in(), ref.n_out()):
            raise CompiledError(f"{name}: {n_in} inputs/{n_out} outputs in C, "
                                f"{ref.n_in()}/{ref.n_out()} in the Function")
        self.sizes_in = self._sizes(lib, "_sparsity_in", n_in)
        self.sizes_out = self._sizes(lib, "_sparsity_out", n_out)
        want_in = [ref.nnz_in(i) for i in range(n_in)]
        want_out = [ref.nnz_out(i) for i in range(n_out)]
        if self.sizes_in != want_in or self.sizes_out != want_out:
            raise CompiledError(f"{name}: sizes in C {self.sizes_in} -> {self.sizes_out}, "
                                f"in the Function {want_in} -> {want_out}")
        work = getattr(lib, name + "_work")
        work.argtypes = [_ip, _ip, _ip, _ip]
        work.restype = C.c_int
        sz = [C.c_longlong() for _ in range(4)]
        if work(*[C.byref(s) for s in sz]):
            raise CompiledError(f"{name}_work failed")
        n_arg, n_res, n_iw, n_w = (s.value for s in sz)
        self._arg = (_dp * max(n_arg, 1))()
        self._res = (_dp * max(n_res, 1))()
        self._iw = (C.c_longlong * max(n_iw, 1))()
        self._w = (C.c_double * max(n_w, 1))()
        # fixed buffers, their pointers set once: a call only copies values in and out
        self._in = [np.zeros(n) for n in self.sizes_in]
        self._out = [np.zeros(n) for n in self.sizes_out]
        for i, buf in enumerate(self._in):
            self._arg[i] = buf.ctypes.data_as(_dp)
        for i, buf in enumerate(self._out):
            self._res[i] = buf.ctypes.data_as(_dp)
        self._call = functools.partial(self._f, self._arg, self._res, self._iw, self._w, 0)

    def _sizes(self, lib, suffix: str, count: int) -> list[int]:
        """Non-zeros of each input/output from the compressed-column sparsity
        [nrow, ncol, colind(ncol+1), row(nnz)] (or [nrow, ncol, 1] when dense)."""
        fn = getattr(lib, self.name + suffix)
        fn.argtypes = [C.c_longlong]
        fn.restype = _ip
        sizes = []
        for i in range(count):
            sp = fn(i)
            nrow, ncol = sp[0], sp[1]
            # colind[0] is always 0, so a 1 at position 2 can only be the dense flag
            sizes.append(nrow * ncol if sp[2] == 1 else sp[2 + ncol])
        return sizes

    def __call__(self, *inputs) -> list[np.ndarray]:
        """Evaluate; inputs are arrays (or scalars) with the Function's number of values."""
        if len(inputs) != len(self._in):
            raise CompiledError(f"{self.name}: expected {len(self._in)} inputs, got {len(inputs)}")
        for i, (buf, v) in enumerate(zip(self._in, inputs)):
            v = np.asarray(v, dtype=np.float64)
            if v.size != buf.size:
                raise CompiledError(f"{self.name}: input {i} has {v.size} values, expected {buf.size}")
            buf[:] = v.reshape(-1)
        status = self._call()
        if status:
            raise CompiledError(f"{self.name} returned status {status}")
        return [o.copy() for o in self._out]


@dataclass
class CompiledModel:
    """The host library of one closed loop: ``rhs`` per call, ``rhs_loop`` and
    ``rollout`` inside C. ``interval`` is the output interval the rollouts advance,
    in ``steps`` fixed steps of ``h``."""

    library: BuiltLibrary
    functions: dict
    interval: float
    steps: int
    h: float

    def __post_init__(self):
        lib = C.CDLL(str(self.library.path))
        self._lib = lib
        for fn, want in (("_casadi_int_size", C.sizeof(C.c_longlong)), ("_casadi_real_size", 8)):
            f = getattr(lib, PREFIX + fn)
            f.argtypes, f.restype = [], C.c_int
            if f() != want:
                raise CompiledError(f"{self.library.path}: {fn[1:]} is {f()}, expected {want}")
        self.rhs = CFunction(lib, f"{PREFIX}rhs", self.functions["rhs"])
        self.nx = self.rhs.sizes_in[1]
        self._loop = lib.cndsc_rhs_loop
        self._loop.argtypes = [C.c_long, C.c_double, _dp, _dp]
        self._loop.restype = C.c_int
        self._roll = lib.cndsc_rollout
        self._roll.argtypes = [C.c_int, C.c_double, C.c_double, _dp, C.c_long, _dp, C.POINTER(C.c_long)]
        self._roll.restype = C.c_int

    def xdot(self, t: float, x: np.ndarray) -> np.ndarray:
        """One RHS evaluation through ctypes (the lean path: x must have nx values)."""
        tb, xb = self.rhs._in
        tb[0] = t
        xb[:] = x
        if self.rhs._call():
            raise CompiledError("cndsc_rhs returned a non-zero status")
        return self.rhs._out[0].copy()

    def rhs_loop(self, t: float, x: np.ndarray, iters: int) -> np.ndarray:
        """Evaluate the RHS ``iters`` times inside C; returns the last xdot."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.nx,):
            raise CompiledError(f"rhs_loop: x has shape {x.shape}, expected ({self.nx},)")
        out = np.empty(self.nx)
        status = self._loop(iters, t, x.ctypes.data_as(_dp), out.ctypes.data_as(_dp))
        if status:
            raise CompiledError(f"cndsc_rhs_loop: {_STATUS.get(status, status)}")
        return out

    def dopri(self, rtol: float, atol: float, t_bound: float, max_steps: int, method: str = "dopri5") -> Dopri:
        """An embedded 5(4) integrator on this library, ``method`` one of
        :data:`ERK_METHODS` (see :class:`Dopri`)."""
        return Dopri(self, rtol, atol, t_bound, max_steps, method)

    def rollout(self, method: str, t0: float, x0: np.ndarray, m: int) -> tuple[np.ndarray, str | None]:
        """``m`` output intervals from (t0, x0): states (m_done, nx) and None, or the
        states before a failure and the reason."""
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        if x0.shape != (self.nx,):
            raise CompiledError(f"rollout: x0 has shape {x0.shape}, expected ({self.nx},)")
        if f"{method}_step" not in self.functions:
            raise CompiledError(f"rollout: this library was built without the {method!r} step")
        out = np.empty((m, self.nx))
        done = C.c_long(0)
        status = self._roll(ROLLOUT_METHODS[method], t0, self.interval, x0.ctypes.data_as(_dp), m,
                            out.ctypes.data_as(_dp), C.byref(done))
        if status == 3:
            raise CompiledError("cndsc_rollout: bad argument")
        return out[: done.value], (_STATUS.get(status, str(status)) if status else None)


#: the tableaux of cndsc_erk_solve (codegen/dopri5.h): Dormand-Prince (SciPy's RK45)
#: and Tsitouras's Tsit5
ERK_METHODS = {"dopri5": 0, "tsit5": 1}

#: cndsc_dopri_solve's statuses (codegen/dopri5.h)
DOPRI_STATUS = {
    1: "the right-hand side could not be evaluated (the generated function returned an error)",
    2: "the state became non-finite",
    3: "bad argument",
    4: "the step size fell below 10 ulp(t) (step size underflow)",
    5: "more than simulation.max_steps = {max_steps} steps in one output interval",
}


class Dopri:
    """Dormand-Prince 5(4) with dense output (``cndsc_erk_solve`` of codegen/dopri5.c):
    SciPy's RK45 algorithm, step for step, in C on the generated RHS; with
    ``method="tsit5"`` the same controller and dense output on Tsitouras's pair.

    The workspace lives here, so a call that starts where the previous one ended (the
    same time and, bit for bit, the same state) continues that integration with its
    step size and FSAL derivative: the steps do not depend on how the grid is split
    into calls. Any other start, or a call after a failure, restarts with SciPy's
    initial step. The integrator never steps past ``t_bound``.
    """

    def __init__(self, model: CompiledModel, rtol: float, atol: float, t_bound: float, max_steps: int,
                 method: str = "dopri5"):
        if method not in ERK_METHODS:
            raise CompiledError(f"dopri: method {method!r}: expected one of {', '.join(ERK_METHODS)}")
        self.method, self._method = method, ERK_METHODS[method]
        lib = model._lib
        self._size = lib.cndsc_dopri_work_size
        self._size.argtypes, self._size.restype = [], C.c_long
        self._solve = lib.cndsc_erk_solve
        self._solve.argtypes = [_dp, C.c_int, C.c_int, C.c_double, _dp, C.c_double, C.c_double, C.c_double, C.c_long,
                                C.c_long, _dp, _dp, C.POINTER(C.c_long), C.POINTER(C.c_long)]
        self._solve.restype = C.c_int
        self.nx, self.rtol, self.atol, self.t_bound, self.max_steps = model.nx, rtol, atol, t_bound, max_steps
        self.work = np.zeros(self._size())
        self._counts = (C.c_long * 3)()
        self._done = C.c_long(0)
        self._end: tuple[float, np.ndarray] | None = None  # (t, x) where a continuation starts

    def solve(self, t0: float, x0: np.ndarray, t_out: np.ndarray,
              out: np.ndarray | None = None) -> tuple[np.ndarray, dict, str | None]:
        """States at ``t_out`` (increasing, in (t0, t_bound]) from (t0, x0): (rows, counts,
        None), or the rows before a failure, the counts and the reason. Counts:
        ``nsteps`` (accepted), ``nrejected``, ``nfevals``. The rows are written into
        ``out`` (C-contiguous float64, ``(len(t_out), nx)``) if given: no copy."""
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        t_out = np.ascontiguousarray(t_out, dtype=np.float64)
        if x0.shape != (self.nx,) or t_out.ndim != 1:
            raise CompiledError(f"dopri: x0 has shape {x0.shape}, expected ({self.nx},); "
                                f"t_out has {t_out.ndim} dimensions, expected 1")
        restart = not (self._end is not None and self._end[0] == t0 and np.array_equal(self._end[1], x0))
        if out is None:
            out = np.empty((len(t_out), self.nx))
        elif out.shape != (len(t_out), self.nx) or out.dtype != np.float64 or not out.flags.c_contiguous \
                or not out.flags.writeable:
            raise CompiledError(f"dopri: out must be a writeable C-contiguous float64 array of shape "
                                f"{(len(t_out), self.nx)}, got {out.dtype} {out.shape}")
        status = self._solve(self.work.ctypes.data_as(_dp), self._method, int(restart), t0, x0.ctypes.data_as(_dp),
                             self.t_bound, self.rtol, self.atol, self.max_steps, len(t_out),
                             t_out.ctypes.data_as(_dp), out.ctypes.data_as(_dp), C.byref(self._done),
                             self._counts)
        n = self._done.value
        counts = {"nsteps": self._counts[0], "nrejected": self._counts[1], "nfevals": self._counts[2]}
        if status == 3:
            self._end = None
            raise CompiledError(f"cndsc_erk_solve: bad argument (output times outside [t0, t_bound = "
                                f"{self.t_bound:g}] or decreasing, or a tolerance not positive)")
        if status:
            self._end = None
            at = float(self.work[1])  # CNDSC_DOPRI_W_T: where the failing step started
            why = DOPRI_STATUS.get(status, f"status {status}").format(max_steps=self.max_steps)
            return out[:n], counts, f"{why} (at t = {at:.6g} s)"
        if n:
            self._end = (float(t_out[-1]), out[-1].copy())
        elif restart:
            self._end = (t0, x0.copy())
        return out, counts, None


def build_model(cl: ClosedLoop, interval: float, step: float, parts: tuple[str, ...] = HOST_PARTS) -> CompiledModel:
    """Generate, compile (or take from the cache) and load the host library: the RHS
    and the ``parts`` of :data:`HOST_PARTS` (all by default)."""
    fns = model_functions(cl, interval, step, parts)
    ctx = GenerationContext()
    for f in fns.values():
        ctx.add(f)
    dims = {"CNDSC_NX": cl.layout.size}
    dims.update({f"CNDSC_HAS_{m.upper()}": 1 for m in FIXED_STEP_METHODS if f"{m}_step" in fns})
    lib = build_library(ctx, dims=dims)
    k, h = steps_per_interval(interval, step)
    return CompiledModel(lib, fns, interval, k, h)
