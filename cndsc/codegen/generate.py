"""C export of the closed loop: fixed-step maps, rollouts and the generation context.

Pure builders (``fixed_step``, ``interval_rollout``, ``model_functions``) return named
``casadi.Function``s; ``GenerationContext`` collects Functions and writes them into
one C file and its header, every exported symbol named with the ``cndsc_`` prefix.
(CasADi names a Jacobian ``jac_<name>``; ``casadi.external`` looks it up under that
name, so the Jacobian of ``cndsc_rhs`` is ``jac_cndsc_rhs``.)
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from cndsc.model.closed_loop import ClosedLoop

__all__ = [
    "PREFIX",
    "FIXED_STEP_METHODS",
    "fixed_step",
    "interval_rollout",
    "steps_per_interval",
    "model_functions",
    "GenerationContext",
]

PREFIX = "cndsc_"
FIXED_STEP_METHODS = ("rk4", "euler")


def fixed_step(rhs: ca.Function, method: str) -> ca.Function:
    """(t, x, h) -> x_next: one explicit step of ``rhs`` in SX ('rk4' or 'euler')."""
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x = ca.SX.sym("x", rhs.size1_in(1))
    if method == "euler":
        xn = x + h * rhs(t, x)
    elif method == "rk4":
        k1 = rhs(t, x)
        k2 = rhs(t + h / 2, x + h / 2 * k1)
        k3 = rhs(t + h / 2, x + h / 2 * k2)
        k4 = rhs(t + h, x + h * k3)
        xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    else:
        raise ValueError(f"unknown fixed-step method {method!r}; expected one of {FIXED_STEP_METHODS}")
    return ca.Function(f"{PREFIX}{method}_step", [t, x, h], [ca.cse(xn)], ["t", "x", "h"], ["x_next"])


def steps_per_interval(interval: float, step: float) -> tuple[int, float]:
    """Whole steps per output interval, and the step that fits exactly (<= ``step``)."""
    k = max(1, int(np.ceil(interval / step - 1e-9)))
    return k, interval / k


def interval_rollout(step: ca.Function, k: int, h: float) -> ca.Function:
    """(t0, x0) -> x(t0 + k h): ``k`` steps of size ``h``.

    Built in MX around the SX step, so the generated C is a loop of ``k`` calls to
    the step function rather than ``k`` inlined copies of it.
    """
    nx = step.size1_in(1)
    tx = ca.MX.sym("tx", nx + 1)
    adv = ca.Function(step.name() + "_advance", [tx], [ca.vertcat(tx[0] + h, step(tx[0], tx[1:], h))])
    loop = adv.fold(k)
    t0, x0 = ca.MX.sym("t0"), ca.MX.sym("x0", nx)
    name = step.name().replace("_step", "_interval")
    return ca.Function(name, [t0, x0], [loop(ca.vertcat(t0, x0))[1:]], ["t0", "x0"], ["xf"])


#: what a host library can hold beside the RHS: its Jacobian (cvodes-c) and the fixed steps
HOST_PARTS = ("jac", *FIXED_STEP_METHODS)


def model_functions(cl: ClosedLoop, interval: float, step: float,
                    parts: tuple[str, ...] = HOST_PARTS) -> dict[str, ca.Function]:
    """The Functions exported for the host: the RHS and, as ``parts`` asks, its
    Jacobian and the fixed steps with their one-output-interval rollouts. (An embedded
    pair needs the RHS alone; on a URDF arm the Jacobian and the inlined RK4 step are
    most of the compile time.)"""
    unknown = sorted(set(parts) - set(HOST_PARTS))
    if unknown:
        raise ValueError(f"unknown host parts {unknown}; expected some of {HOST_PARTS}")
    rhs = ca.Function(f"{PREFIX}rhs", [cl.rhs.sx_in(0), cl.rhs.sx_in(1)],
                      cl.rhs.call([cl.rhs.sx_in(0), cl.rhs.sx_in(1)]), ["t", "x"], ["xdot"])
    k, h = steps_per_interval(interval, step)
    fns = {"rhs": rhs}
    if "jac" in parts:
        fns["jac_rhs"] = rhs.jacobian()
    for method in (m for m in FIXED_STEP_METHODS if m in parts):
        st = fixed_step(rhs, method)
        fns[f"{method}_step"] = st
        fns[f"{method}_interval"] = interval_rollout(st, k, h)
    return fns


@dataclass
class GenerationContext:
    """Collects Functions, then writes them together into ``<name>.c`` and ``<name>.h``."""

    name: str = "cndsc_model"
    functions: list[ca.Function] = field(default_factory=list)
    casadi_real: str = "double"

    def add(self, f: ca.Function) -> None:
        if f.has_free():
            raise ValueError(f"{f.name()} has free symbols")
        if not (f.name().startswith(PREFIX) or f.name().startswith("jac_" + PREFIX)):
            raise ValueError(f"{f.name()}: exported names carry the {PREFIX!r} prefix")
        self.functions.append(f)

    def serialized(self) -> bytes:
        """Bytes that identify the content (for the build hash)."""
        return b"\0".join(f.serialize().encode() for f in self.functions)

    def generate(self, out_dir: str | Path) -> tuple[Path, Path]:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        cg = ca.CodeGenerator(f"{self.name}.c", {"with_header": True, "prefix": PREFIX,
                                                  "casadi_real": self.casadi_real})
        for f in self.functions:
            cg.add(f)
        cg.generate(str(out) + "/")
        c_file = out / f"{self.name}.c"
        c_file.write_text(mark_parameters_used(c_file.read_text()))
        return c_file, out / f"{self.name}.h"


_DEFINITION = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[\w \*]+?\b\w+\(([^();]*)\) \{$")


def mark_parameters_used(code: str) -> str:
    """Add ``(void)p;`` for every parameter of every function definition.

    CasADi's generated functions all share one signature and many leave ``iw``,
    ``w`` or ``mem`` unused, which ``-Wextra -Werror`` rejects; the casts change no
    behaviour."""
    out = []
    for line in code.splitlines():
        out.append(line)
        m = _DEFINITION.match(line)
        if m and m.group(1).strip() not in ("", "void"):
            names = [re.split(r"[ \*]", p.strip())[-1] for p in m.group(1).split(",")]
            out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"
