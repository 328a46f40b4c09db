"""C export of the discrete controller: ``cndsc_ctrl.c``/``cndsc_ctrl.h``.

Two variants of the same generated code:

- ``mcu``: ``casadi_int = int``, for the Cortex-M4F archive (with a Makefile and an
  ABI README). In float32 every math call is the single-precision one and every
  literal is a float, so the image needs no double-precision helper.
- ``host``: CasADi's default ``casadi_int`` (``long long``), built as a shared
  library for the sampled-data simulation (:mod:`cndsc.sampled`); code generated with
  ``casadi_int = int`` is known to crash when the host loads it through
  ``casadi.external``, so the host never uses the MCU variant.

The hand-written parts are templates in ``codegen/mcu/`` (``ctrl_api.c.in``,
``ctrl_api.h.in``, ``ctrl.mk.in``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from . import __version__
from .build import codegen_dir
from .codegen import mark_parameters_used
from .config import Config, ConfigError, to_toml
from .discrete import build_discrete_init, build_discrete_step
from .layout import CONTROLLER_STATES, StateLayout

__all__ = ["PRECISIONS", "ControllerSources", "controller_sources", "to_single_precision", "write_controller",
           "size_report"]

PRECISIONS = {"float32": "float", "float64": "double"}
_MATH = ("exp", "expm1", "log", "log1p", "sqrt", "pow", "fabs", "fmax", "fmin", "floor", "ceil", "sin", "cos",
         "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "erf", "fmod", "copysign")
_MATH_CALL = re.compile(r"\b(" + "|".join(_MATH) + r")\(")
# a decimal literal with a point or an exponent, not part of a name or another literal
_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")


def to_single_precision(code: str) -> str:
    """Math calls -> their float versions (exp -> expf, ...), literals -> float literals.

    CasADi writes ``exp``/``fabs``/... and double literals even with
    ``casadi_real = float``; left alone they promote the arithmetic to double."""
    code = _MATH_CALL.sub(lambda m: m.group(1) + "f(", code)
    return _LITERAL.sub(lambda m: m.group(1) + "f", code)


@dataclass(frozen=True)
class ControllerSources:
    c: str
    h: str
    step: ca.Function
    init: ca.Function


def _fill(template: str, values: dict[str, str]) -> str:
    text = (codegen_dir() / "mcu" / template).read_text()
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    left = re.findall(r"@[A-Z_]+@", text)
    if left:
        raise RuntimeError(f"{template}: unfilled placeholders {left}")
    return text


def _sizes(prefix: str, f: ca.Function) -> dict[str, str]:
    return {f"{prefix}_SZ_ARG": str(f.sz_arg()), f"{prefix}_SZ_RES": str(f.sz_res()),
            f"{prefix}_SZ_IW": str(f.sz_iw()), f"{prefix}_SZ_W": str(f.sz_w())}


def controller_sources(cfg: Config, precision: str, sample_rate: float, target: str,
                       method: str | None = None) -> ControllerSources:
    """The text of ``cndsc_ctrl.c`` and ``cndsc_ctrl.h`` for ``target`` 'mcu' or 'host'."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if cfg.controller.kind == "backstepping":
        raise ConfigError("controller.kind: 'backstepping' needs the reference's second and third "
                          "derivatives, which the drive step (q_ref, qdot_ref) does not take; "
                          "simulate it with a continuous integrator")
    method = method or cfg.sampled.discretization
    ts = 1.0 / sample_rate
    step = build_discrete_step(cfg, ts, method)
    init = build_discrete_init(cfg)
    opts = {"casadi_real": PRECISIONS[precision], "prefix": "cndsc_", "with_header": False}
    if target == "mcu":
        opts["casadi_int"] = "int"
    elif target != "host":
        raise ValueError(f"target must be 'mcu' or 'host', got {target!r}")
    cg = ca.CodeGenerator("cndsc_ctrl", opts)
    cg.add(step)
    cg.add(init)
    generated = mark_parameters_used(cg.dump())
    api = _fill("ctrl_api.c.in", {**_sizes("STEP", step), **_sizes("INIT", init)})
    if precision == "float32":
        generated, api = to_single_precision(generated), to_single_precision(api)
    lay = StateLayout(cfg.n, cfg.controller.rbf.nodes)
    offsets = "\n".join(
        f"#define CNDSC_CTRL_XC_{name.upper()} {lay.slice(name).start - lay.plant_size}"
        f"  /* {' x '.join(map(str, lay.shape(name)))} */"
        for name in CONTROLLER_STATES
    )
    params = "\n".join(" * " + line if line else " *" for line in to_toml(cfg).splitlines())
    h = _fill("ctrl_api.h.in", {
        "VERSION": __version__, "PRECISION": precision, "RATE": repr(float(sample_rate)), "TS": repr(ts),
        "METHOD": method, "REAL": PRECISIONS[precision], "N": str(cfg.n), "NX": str(step.nnz_in(5)),
        "OFFSETS": offsets, "PARAMS": params,
    })
    head = (f"/* cndsc_ctrl.c: generated by cndsc {__version__} (CasADi {ca.__version__}); "
            f"{target} variant, {precision}. Do not edit: regenerate. */\n")
    return ControllerSources(head + generated + "\n" + api, h, step, init)


def write_controller(cfg: Config, out: Path, precision: str, sample_rate: float, target: str = "mcu",
                     method: str | None = None) -> list[Path]:
    """Write the controller sources (and, for the MCU, a Makefile and README) into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    src = controller_sources(cfg, precision, sample_rate, target, method)
    paths = [out / "cndsc_ctrl.c", out / "cndsc_ctrl.h"]
    paths[0].write_text(src.c)
    paths[1].write_text(src.h)
    if target == "mcu":
        if precision == "float32":
            check = ("\t@! $(NM) libcndsc_ctrl.a | grep -E ' U (__aeabi_d|exp$$|sin$$|cos$$|fabs$$|tanh$$|log1p$$"
                     "|fmax$$|fmin$$|sqrt$$)' || (echo 'double-precision symbols found'; false)\n"
                     "\t@echo 'no double-precision helpers or math calls'")
            extra = "-Wdouble-promotion"
        else:
            check = "\t@echo 'float64 build: double precision is expected'"
            extra = ""
        (out / "Makefile").write_text(_fill("ctrl.mk.in", {"VERSION": __version__, "CHECK_RECIPE": check,
                                                           "EXTRA_CFLAGS": extra}))
        (out / "README.md").write_text(_fill("README.md.in", {
            "VERSION": __version__, "PRECISION": precision, "RATE": f"{sample_rate:g}", "TS": f"{1 / sample_rate:g}",
            "N": str(cfg.n), "NX": str(src.step.nnz_in(5)), "METHOD": method or cfg.sampled.discretization,
        }))
        paths += [out / "Makefile", out / "README.md"]
    return paths


def size_report(ctrl_dir: Path, harness_dir: Path | None = None) -> dict:
    """Flash and RAM of the controller on the Cortex-M4F, from the probe images of
    ``codegen/mcu`` (needs arm-none-eabi-gcc): flash and static RAM are the probe
    image minus an empty one (libm code included); the stack is the deepest frame of
    the generated code plus the step's own, from ``-fstack-usage``."""
    import subprocess

    harness_dir = harness_dir or codegen_dir() / "mcu"
    ctrl_dir = Path(ctrl_dir).resolve()
    subprocess.run(["make", "-s", "-C", str(harness_dir), f"CTRL_DIR={ctrl_dir}", "size"], check=True,
                   capture_output=True, text=True)
    sizes = {}
    for name in ("probe", "baseline"):
        out = subprocess.run(["arm-none-eabi-size", str(ctrl_dir / "harness" / f"{name}.elf")], check=True,
                             capture_output=True, text=True).stdout.splitlines()[1].split()
        sizes[name] = dict(text=int(out[0]), data=int(out[1]), bss=int(out[2]))
    frames = {}
    for line in (ctrl_dir / "cndsc_ctrl.su").read_text().splitlines():
        where, size, _ = line.split("\t")
        frames[where.rsplit(":", 1)[-1]] = int(size)
    step = frames.get("cndsc_ctrl_step", 0)
    deepest = max((v for k, v in frames.items() if k.startswith("cndsc__f")), default=0)
    p, b = sizes["probe"], sizes["baseline"]
    flash = (p["text"] + p["data"]) - (b["text"] + b["data"])
    static_ram = (p["data"] + p["bss"]) - (b["data"] + b["bss"])
    return {"flash_bytes": flash, "static_ram_bytes": static_ram, "stack_bytes": step + deepest,
            "ram_bytes": static_ram + step + deepest}
