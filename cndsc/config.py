"""Configuration: frozen, validated dataclasses loaded from TOML.

The schema is the public contract of SPEC.md ("Configuration"). Every table is a
frozen dataclass; every field carries its own check in ``metadata``. Loading walks a
plain dict against the dataclasses, so unknown keys, wrong types, wrong lengths and
non-physical values are refused with a :class:`ConfigError` that names the dotted key.

Per-joint fields have length ``n`` = len(plant.links.mass); every other length is
fixed by the schema.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "ConfigError",
    "Config",
    "Simulation",
    "Reference",
    "Links",
    "Motor",
    "Friction",
    "DeadZone",
    "Disturbance",
    "Plant",
    "Nominal",
    "Rbf",
    "Controller",
    "Pd",
    "CONTROLLER_KINDS",
    "Sampled",
    "INTEGRATORS",
    "SCIPY_METHODS",
    "preset_names",
    "preset_description",
    "load_config",
    "load_raw",
    "parse_set",
    "to_toml",
    "table_toml",
    "from_dict",
    "to_dict",
]

#: results hold every state and signal at every output sample (~2 kB a sample)
MAX_OUTPUT_SAMPLES = 1_000_000
INTEGRATORS = ("cvodes", "idas", "scipy", "cvodes-c", "rk4-c", "euler-c")
SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


class ConfigError(ValueError):
    """A configuration value was refused. The message names the key."""


# --- field helpers -----------------------------------------------------------------
# metadata keys: kind ("float" | "int" | "bool" | "str"), len (None | int | "n"),
# check ("pos" | "nonneg" | None), choices (tuple | None).


def _f(default, check=None, length=None, choices=None, kind="float", doc=""):
    meta = dict(kind=kind, len=length, check=check, choices=choices, doc=doc)
    return field(default=default, metadata=meta)


def _vec(default, check=None, length="n", doc=""):
    return _f(tuple(default), check=check, length=length, doc=doc)


@dataclass(frozen=True)
class Simulation:
    t_final: float = _f(10.0, "pos", doc="simulated time [s]")
    output_rate: float = _f(1000.0, "pos", doc="output samples per second [Hz]")
    integrator: str = _f("cvodes", kind="str", choices=INTEGRATORS)
    rtol: float = _f(1e-6, "pos")
    atol: float = _f(1e-8, "pos")
    method: str = _f("LSODA", kind="str", choices=SCIPY_METHODS, doc="solve_ivp method")
    max_steps: int = _f(20000, "pos", kind="int", doc="CVODES/IDAS steps per output interval")
    cvodes_method: str = _f("bdf", kind="str", choices=("bdf", "adams"), doc="CVODES multistep method")
    nonlinear_iteration: str = _f("newton", kind="str", choices=("newton", "functional"),
                                  doc="CVODES corrector: Newton (stiff) or fixed point (non-stiff)")
    linear_solver: str = _f("lapacklu", kind="str", choices=("lapacklu", "qr", "csparse"),
                            doc="CVODES/IDAS Newton linear solver")
    step: float = _f(1e-4, "pos", doc="fixed step of rk4-c and euler-c [s]")
    controller: str = _f("continuous", kind="str", choices=("continuous", "sampled"),
                         doc="continuous closed loop, or the generated discrete step at [sampled]")
    smoothing: float = _f(0.0, "nonneg", doc="width of sgn/|.|/dead-zone smoothing; 0 = exact")
    divergence_limit: float = _f(100.0, "nonneg",
                                 doc="stop when |q - q_d| exceeds this [rad] (the loop has diverged); 0 = never")


@dataclass(frozen=True)
class Reference:
    amplitude: tuple[float, ...] = _vec((0.1, 0.1), doc="q_d amplitude [rad]")
    frequency: tuple[float, ...] = _vec((1.0, 1.0), "pos", doc="q_d frequency [Hz]")


@dataclass(frozen=True)
class Links:
    mass: tuple[float, ...] = _vec((12.1, 3.59), "pos", doc="[kg]")
    length: tuple[float, ...] = _vec((0.3, 0.41), "pos", doc="[m]")
    gravity: float = _f(9.81, "nonneg", doc="[m/s^2]")


@dataclass(frozen=True)
class Motor:
    gear_ratio: float = _f(65.5, "pos")
    inductance: float = _f(0.63e-3, "pos", doc="[H]")
    resistance: float = _f(0.83, "pos", doc="[ohm]")
    torque_constant: float = _f(0.018, "pos", doc="[N m/A]")
    back_emf_constant: float = _f(0.018, "nonneg", doc="[V s/rad]")
    voltage_limit: float = _f(0.0, "nonneg", doc="drive saturation |u| <= limit [V]; 0 = none")


@dataclass(frozen=True)
class Friction:
    coulomb: tuple[float, ...] = _vec((0.061, 0.061), "nonneg", doc="F_c [N m]")
    static: tuple[float, ...] = _vec((0.063, 0.063), "nonneg", doc="F_s [N m]")
    stribeck_velocity: tuple[float, ...] = _vec((0.00075, 0.00075), "pos", doc="v_s [rad/s]")
    sigma0: tuple[float, ...] = _vec((0.1, 0.1), "pos", doc="bristle stiffness")
    sigma1: tuple[float, ...] = _vec((0.01, 0.01), "nonneg", doc="bristle damping")
    sigma2: tuple[float, ...] = _vec((0.4, 0.4), "nonneg", doc="viscous [N m s/rad]")


@dataclass(frozen=True)
class DeadZone:
    slope_right: tuple[float, ...] = _vec((1.0, 2.0), "pos", doc="m_r")
    slope_left: tuple[float, ...] = _vec((2.0, 1.0), "pos", doc="m_l")
    break_right: tuple[float, ...] = _vec((2.0, 3.0), doc="b_r [N m]")
    break_left: tuple[float, ...] = _vec((-3.0, -2.0), doc="b_l [N m]")


@dataclass(frozen=True)
class Disturbance:
    amplitude: tuple[float, ...] = _vec((0.0, 0.0), doc="T_L amplitude [N m]")
    frequency: tuple[float, ...] = _vec((1.0, 1.0), "nonneg", doc="[Hz]")


@dataclass(frozen=True)
class Plant:
    links: Links = field(default_factory=Links)
    motor: Motor = field(default_factory=Motor)
    friction: Friction = field(default_factory=Friction)
    dead_zone: DeadZone = field(default_factory=DeadZone)
    disturbance: Disturbance = field(default_factory=Disturbance)


@dataclass(frozen=True)
class Nominal:
    """The controller's copy of the model; unset keys copy the plant's value."""

    links: Links = field(default_factory=Links)
    motor: Motor = field(default_factory=Motor)
    friction: Friction = field(default_factory=Friction)
    dead_zone: DeadZone = field(default_factory=DeadZone)


@dataclass(frozen=True)
class Rbf:
    nodes: int = _f(25, "pos", kind="int")
    center_range: tuple[float, ...] = _vec((-10.0, 10.0), length=2)
    width: float = _f(20.0, "pos", doc="sigma")


#: control laws, docs/baselines.md
CONTROLLER_KINDS = ("cndsc", "nn-dsc", "dsc", "backstepping", "pd-gravity")


@dataclass(frozen=True)
class Pd:
    """Gains of the pd-gravity baseline (docs/baselines.md)."""

    kp: tuple[float, ...] = _vec((2609.0, 543.0), "nonneg", doc="position gain [N m/rad]")
    kd: tuple[float, ...] = _vec((174.0, 36.2), "nonneg", doc="velocity gain [N m s/rad]")
    current_kp: float = _f(1.98, "nonneg", doc="current loop P [V/A]")
    current_ki: float = _f(2607.5, "nonneg", doc="current loop I [V/(A s)]")


@dataclass(frozen=True)
class Controller:
    kind: str = _f("cndsc", kind="str", choices=CONTROLLER_KINDS)
    k: tuple[float, ...] = _vec((15.0, 25.0, 20.0), "pos", length=3)
    tau: tuple[float, ...] = _vec((0.005, 0.025), "pos", length=2, doc="filters (18), (26) [s]")
    gamma: tuple[float, ...] = _vec((1.0, 1.0), "nonneg", length=2)
    delta: tuple[float, ...] = _vec((0.2, 0.2), "nonneg", length=2)
    gamma_z: tuple[float, ...] = _vec((1.0, 1.0), "nonneg", length=2)
    nu_mu: float = _f(0.1, "nonneg")
    beta: tuple[float, ...] = _vec((10.0, 10.0), "nonneg", length=2)
    electrical_feedforward: bool = _f(True, kind="bool")
    friction_compensation: str = _f("observer", kind="str", choices=("observer", "none"))
    dead_zone_inverse: bool = _f(True, kind="bool")
    rbf: Rbf = field(default_factory=Rbf)
    pd: Pd = field(default_factory=Pd)
    nominal: Nominal = field(default_factory=Nominal)


@dataclass(frozen=True)
class Sampled:
    """The sampled-data controller (simulation.controller = "sampled")."""

    sample_rate: float = _f(10000.0, "pos", doc="controller rate [Hz]")
    precision: str = _f("float32", kind="str", choices=("float32", "float64"))
    discretization: str = _f("euler", kind="str", choices=("euler", "heun"),
                             doc="controller state update over one sample")
    current_noise: float = _f(0.0, "nonneg", doc="current-sensor noise, standard deviation [A]")
    encoder_counts: int = _f(0, "nonneg", kind="int", doc="joint encoder counts per revolution; 0 = exact")
    seed: int = _f(0, "nonneg", kind="int", doc="noise seed")


@dataclass(frozen=True)
class Config:
    description: str = _f("", kind="str")
    simulation: Simulation = field(default_factory=Simulation)
    reference: Reference = field(default_factory=Reference)
    plant: Plant = field(default_factory=Plant)
    controller: Controller = field(default_factory=Controller)
    sampled: Sampled = field(default_factory=Sampled)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.plant.links.mass)


# --- dict <-> dataclass ------------------------------------------------------------


def _check_value(key: str, meta: dict, value: Any, n: int) -> Any:
    length = meta["len"]
    if length is not None:
        want = n if length == "n" else length
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list of {want} numbers, got {value!r}")
        if len(value) != want:
            what = f"one per joint, n = {n}" if length == "n" else "fixed by the schema"
            raise ConfigError(
                f"{key}: expected {want} values ({what}), got {len(value)}: {list(value)!r}"
            )
        items = [_scalar(f"{key}[{j}]", meta, v) for j, v in enumerate(value)]
        return tuple(items)
    return _scalar(key, meta, value)


def _scalar(key: str, meta: dict, v: Any) -> Any:
    kind, check, choices = meta["kind"], meta["check"], meta["choices"]
    if kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{key}: expected true or false, got {v!r}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{key}: expected a string, got {v!r}")
        if choices and v not in choices:
            raise ConfigError(f"{key}: unknown value {v!r}; expected one of {', '.join(choices)}")
        return v
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{key}: expected a number, got {v!r}")
    if kind == "int":
        if isinstance(v, float):
            if not v.is_integer():
                raise ConfigError(f"{key}: expected an integer, got {v!r}")
            v = int(v)
    else:
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{key}: expected a finite number, got {v!r}")
    if check == "pos" and not v > 0:
        raise ConfigError(f"{key}: must be > 0, got {v!r}")
    if check == "nonneg" and not v >= 0:
        raise ConfigError(f"{key}: must be >= 0, got {v!r}")
    return v


def _build(cls, data: Any, prefix: str, n: int):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'config'}: expected a table, got {data!r}")
    known = {f.name: f for f in fields(cls)}
    for key in data:
        if key not in known:
            where = f"{prefix}.{key}" if prefix else key
            raise ConfigError(
                f"{where}: unknown key; expected one of {', '.join(sorted(known))}"
            )
    kwargs = {}
    for name, f in known.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            continue
        sub = _TABLES.get((cls, name))
        if sub is not None:
            kwargs[name] = _build(sub, data[name], key, n)
        else:
            kwargs[name] = _check_value(key, f.metadata, data[name], n)
    return cls(**kwargs)


# Sub-table types by (parent class, field name): annotations are strings under
# `from __future__ import annotations`, so resolve them once here.
_TABLES = {
    (Config, "simulation"): Simulation,
    (Config, "reference"): Reference,
    (Config, "plant"): Plant,
    (Config, "controller"): Controller,
    (Config, "sampled"): Sampled,
    (Plant, "links"): Links,
    (Plant, "motor"): Motor,
    (Plant, "friction"): Friction,
    (Plant, "dead_zone"): DeadZone,
    (Plant, "disturbance"): Disturbance,
    (Nominal, "links"): Links,
    (Nominal, "motor"): Motor,
    (Nominal, "friction"): Friction,
    (Nominal, "dead_zone"): DeadZone,
    (Controller, "rbf"): Rbf,
    (Controller, "pd"): Pd,
    (Controller, "nominal"): Nominal,
}


def to_dict(obj) -> dict:
    """Dataclass tree -> plain dict of TOML-able values (tuples become lists)."""
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def from_dict(data: dict) -> Config:
    """Validate a raw dict (as read from TOML) and return the resolved Config.

    Missing keys take the SPEC.md defaults; ``controller.nominal`` starts as a copy
    of the plant's links, motor, friction and dead zone and is then overridden.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"config: expected a table, got {data!r}")
    data = copy.deepcopy(data)
    # [sweep] declares distributions for `cndsc sweep`, [tune] the settings of
    # `cndsc tune` (cndsc.sweep and cndsc.tune validate them); neither is part of one
    # run's configuration
    data.pop("sweep", None)
    data.pop("tune", None)
    # n comes from the plant's masses; check that key first so lengths make sense.
    plant = data.get("plant", {})
    links = plant.get("links", {}) if isinstance(plant, dict) else {}
    mass = links.get("mass", list(Links().mass)) if isinstance(links, dict) else None
    if not isinstance(mass, list | tuple) or len(mass) < 1:
        raise ConfigError(f"plant.links.mass: expected a non-empty list of numbers, got {mass!r}")
    n = len(mass)
    if n != 2:
        raise ConfigError(
            f"plant.links.mass: the arm model (two-link, eqs. (55)-(57)) has 2 joints, "
            f"got {n} masses"
        )
    # Build the plant alone (with defaults) so the nominal copy starts from it.
    plant_cfg = _build(Plant, plant, "plant", n)
    ctrl = data.get("controller", {})
    if isinstance(ctrl, dict):
        nominal = ctrl.get("nominal", {})
        if not isinstance(nominal, dict):
            raise ConfigError(f"controller.nominal: expected a table, got {nominal!r}")
        for key in nominal:
            if key not in ("links", "motor", "friction", "dead_zone"):
                raise ConfigError(
                    f"controller.nominal.{key}: unknown key; expected one of "
                    "dead_zone, friction, links, motor"
                )
        base = {k: v for k, v in to_dict(plant_cfg).items() if k != "disturbance"}
        ctrl["nominal"] = _merge(base, nominal)
    cfg = _build(Config, data, "", n)
    _check_relations(cfg)
    return cfg


def _check_relations(cfg: Config) -> None:
    """Checks that involve more than one key."""
    for prefix, dz in (
        ("plant.dead_zone", cfg.plant.dead_zone),
        ("controller.nominal.dead_zone", cfg.controller.nominal.dead_zone),
    ):
        for j, (bl, br) in enumerate(zip(dz.break_left, dz.break_right)):
            if not bl < br:
                raise ConfigError(
                    f"{prefix}.break_left[{j}]: must be < break_right[{j}] "
                    f"(got break_left = {bl!r}, break_right = {br!r})"
                )
    samples = cfg.simulation.t_final * cfg.simulation.output_rate
    if samples > MAX_OUTPUT_SAMPLES:
        raise ConfigError(
            f"simulation.t_final: {cfg.simulation.t_final:g} s at simulation.output_rate = "
            f"{cfg.simulation.output_rate:g} Hz is {samples:.3g} output samples; at most "
            f"{MAX_OUTPUT_SAMPLES:.0e} fit in memory (lower the output rate)"
        )
    lo, hi = cfg.controller.rbf.center_range
    if not lo <= hi:
        raise ConfigError(f"controller.rbf.center_range: expected [low, high] with low <= high, got {[lo, hi]!r}")


# --- presets, files, --set ---------------------------------------------------------


def _preset_files() -> dict[str, Any]:
    root = resources.files("cndsc") / "presets"
    return {p.name[:-5]: p for p in root.iterdir() if p.name.endswith(".toml")}


def preset_names() -> list[str]:
    return sorted(_preset_files())


def _read_toml_text(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None


def _preset_dict(name: str) -> dict:
    files = _preset_files()
    if name not in files:
        raise ConfigError(
            f"--preset: unknown preset {name!r}; expected one of {', '.join(sorted(files))}"
        )
    return _read_toml_text(files[name].read_text(encoding="utf-8"), f"preset {name}")


def preset_description(name: str) -> str:
    return str(_preset_dict(name).get("description", ""))


def parse_set(item: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=VALUE``; VALUE is TOML, or a bare string if it is not TOML."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
    key, text = item.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"--set {item!r}: bad key {key!r}")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    return parts, value


def _apply_set(data: dict, parts: list[str], value: Any, item: str) -> None:
    node = data
    for j, p in enumerate(parts[:-1]):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {item!r}: {'.'.join(parts[: j + 1])} is not a table")
        node = nxt
    node[parts[-1]] = value


def load_raw(
    preset: str | None = None,
    config_file: str | Path | None = None,
    sets: list[str] | tuple[str, ...] = (),
) -> dict:
    """The raw dict of preset (default ``case1``), then a file, then --set, with the
    tables that are not part of one run (``[sweep]``, ``[tune]``) still in it."""
    if preset is None and config_file is None:
        preset = "case1"
    data: dict = {}
    if preset is not None:
        data = _preset_dict(preset)
    if config_file is not None:
        path = Path(config_file)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"--config {path}: cannot read: {exc.strerror}") from None
        data = _merge(data, _read_toml_text(text, str(path)))
    for item in sets:
        parts, value = parse_set(item)
        _apply_set(data, parts, value, item)
    return data


def load_config(
    preset: str | None = None,
    config_file: str | Path | None = None,
    sets: list[str] | tuple[str, ...] = (),
) -> Config:
    """Resolve a configuration: preset (default ``case1``), then a file, then --set."""
    return from_dict(load_raw(preset, config_file, sets))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def to_toml(cfg: Config) -> str:
    """The fully resolved configuration as TOML; ``load`` of it gives ``cfg`` back."""
    lines: list[str] = []

    def table(name: str, d: dict) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if scalars or not name:
            if name:
                lines.append(f"\n[{name}]")
            for k, v in scalars.items():
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in d.items():
            if isinstance(v, dict):
                table(f"{name}.{k}" if name else k, v)

    table("", to_dict(cfg))
    return "\n".join(lines).lstrip("\n") + "\n"


def table_toml(name: str, d: dict) -> str:
    """A raw table such as [sweep] or [tune] as TOML: its scalars, then each sub-table,
    whose values may be inline tables (the [sweep.params] distributions)."""
    lines = [f"[{name}]"]
    subs = []
    for k, v in d.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in subs:
        lines.append(f"\n[{name}.{k}]")
        for kk, vv in v.items():
            if isinstance(vv, dict):
                inner = ", ".join(f"{a} = {_toml_value(b)}" for a, b in vv.items())
                lines.append(f'"{kk}" = {{ {inner} }}')
            else:
                lines.append(f'"{kk}" = {_toml_value(vv)}')
    return "\n".join(lines) + "\n"
