"""The "Tuned gains" tables of docs/results.md: the paper's gains against the gains in
docs/tune-case1/tuned.toml (and, where docs/tune-<preset>/ exists, the gains tuned on
that preset), on held-out plants of case1 and of each robustness preset, with the drive's
voltage limit applied to every plant.

    python docs/make_tune_results.py                 # 8 plants per preset
    python docs/make_tune_results.py --plants 2      # quicker
    python docs/make_tune_results.py --tune-presets  # first: tune each preset into docs/tune-<preset>/
    python docs/make_tune_results.py --tradeoff 80,120,200,0   # tracking against the voltage limit
    python docs/make_tune_results.py --independent 999   # one more plant (held-out stream,
                                                         # seed 999), 2 s, NumPy model and CVODES
    python docs/make_tune_results.py --arms --tune-arms  # the URDF arms: tune each into
                                                         # docs/tune-<arm>/, then the table

The case1 gains come from

    cndsc tune --preset case1 --set "plant.motor.voltage_limit=[120.0, 120.0]" --train 4 --holdout 16 \
               --seed 0 --out docs/tune-case1

Each preset's plants vary as case1's [sweep] table says (masses, motor resistance,
Coulomb friction, dead-zone breaks) around the preset's plant, with the controller's
nominal model kept at the preset's; they draw from default_rng([seed, 2, j]), the
held-out stream, which the tuner never sees (it trains on [seed, 1, j]).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PRESETS = ("case1", "mass-plus30", "mass-minus30", "friction-unknown", "motor-rl-plus20", "motor-rl-minus20",
           "disturbance", "sensor-noise")


def sweep_table_file(tmp: Path) -> Path:
    """case1's [sweep] table alone, to lay over any preset."""
    from cndsc.config import load_raw, table_toml

    path = tmp / "sweep-case1.toml"
    path.write_text(table_toml("sweep", load_raw("case1")["sweep"]))
    return path


def job(args):
    plant, gains = args
    from cndsc.studies.tune import simulate_plant

    return simulate_plant(plant, gains)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tuned", type=Path, default=HERE / "tune-case1" / "tune.json")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=float, default=LIMIT, help="plant.motor.voltage_limit of every plant [V]")
    ap.add_argument("--tune-presets", action="store_true", help="tune each preset into docs/tune-<preset>/")
    ap.add_argument("--tradeoff", metavar="U,U,...", help="tune case1 at these voltage limits (0: none)")
    ap.add_argument("--arms", action="store_true", help="instead: the URDF arms' table (each its own drive limit)")
    ap.add_argument("--tune-arms", action="store_true", help="with --arms: first tune each arm into docs/tune-<arm>/")
    ap.add_argument("--independent", type=int, metavar="SEED",
                    help="instead: one held-out plant of this seed through the NumPy model (SciPy) and CVODES")
    ap.add_argument("--arm", choices=sorted(ARMS), help="with --independent: that URDF arm (Pinocchio in the "
                    "NumPy model), its docs/tune-<arm>/ gains and its drive limit")
    args = ap.parse_args()
    if args.independent is not None:
        if args.arm:
            independent(args.independent, HERE / f"tune-{args.arm}" / "tune.json", ARMS[args.arm], args.arm)
        else:
            independent(args.independent, args.tuned, args.limit)
        return
    if args.arms:
        arms(args.plants, args.seed, args.tuned, args.workers, args.tune_arms)
        return
    if args.tune_presets:
        tune_presets(args.limit, args.workers)
    if args.tradeoff:
        tradeoff([float(u) for u in args.tradeoff.split(",")], args.workers)
        return

    from cndsc.config import load_config
    from cndsc.studies.tune import HOLDOUT_STREAM, draw_plants, gain_overrides, with_gains

    doc = json.loads(args.tuned.read_text())
    params = tuple(doc["params"])
    with tempfile.TemporaryDirectory() as d:
        sweep_file = sweep_table_file(Path(d))
        jobs, keys = [], []
        for preset in PRESETS:
            sets = [f"plant.motor.voltage_limit=[{args.limit!r}, {args.limit!r}]"]
            cfg = load_config(preset, sweep_file, sets)
            gains = {"paper": gain_overrides(cfg, params),
                     "tuned on case1": gain_overrides(with_gains(cfg, params, np.array(doc["tuned"])), params)}
            own = HERE / f"tune-{preset}" / "tune.json"
            if preset != "case1" and own.is_file():
                mine = json.loads(own.read_text())
                gains[f"tuned on {preset}"] = gain_overrides(with_gains(cfg, params, np.array(mine["tuned"])), params)
            for plant in draw_plants(preset, sweep_file, sets, args.seed, HOLDOUT_STREAM, args.plants):
                for name, values in gains.items():
                    jobs.append((plant, values))
                    keys.append((preset, name))
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(job, jobs))

    lines = [f"Held-out plants per preset: {args.plants} (seed {args.seed}); voltage limit {args.limit:g} V on "
             f"every plant.", "",
             "| preset | gains | completed 10 s | RMS e, median [mrad] (joint 1, 2) | RMS e, worst [mrad] "
             "| max abs u, worst [V] | within the limit |", "|---|---|---|---|---|---|---|"]
    for preset in PRESETS:
        for name in dict.fromkeys(k[1] for k in keys if k[0] == preset):
            ms = [m for k, m in zip(keys, results) if k == (preset, name)]
            lines.append(f"| {preset} | {name} | " + " | ".join(_cells(ms, args.limit)) + " |")
    sys.stdout.write("\n".join(lines) + "\n")


LIMIT = 120.0  # [V], both joints: the drive of docs/tune-case1


def _cells(ms: list, limit: float) -> list[str]:
    ok = [m for m in ms if m["success"]]
    within = sum(limit <= 0 or max(m["max_abs_voltage"]) <= limit for m in ok)
    if not ok:
        return [f"0 of {len(ms)}", "-", "-", "-", "-"]
    e = np.array([m["rms_error_last_period"] for m in ok]) * 1e3
    u = max(max(m["max_abs_voltage"]) for m in ok)
    return [f"{len(ok)} of {len(ms)}", ", ".join(f"{x:.3g}" for x in np.median(e, axis=0)),
            ", ".join(f"{x:.3g}" for x in e.max(axis=0)), f"{u:.4g}", f"{within} of {len(ms)}"]


def tune_presets(limit: float, workers: int) -> None:
    """`cndsc tune` on each robustness preset (case1's [sweep] laid over it), 4 training
    and 4 held-out plants, into docs/tune-<preset>/."""
    from cndsc.studies.tune import run

    import os

    here = os.getcwd()
    with tempfile.TemporaryDirectory() as d:
        sweep_table_file(Path(d))
        os.chdir(d)  # the reports then name the file as sweep-case1.toml, not a temporary path
        try:
            for preset in PRESETS[1:]:
                sets = [f"plant.motor.voltage_limit=[{limit!r}, {limit!r}]"]
                run(preset, Path("sweep-case1.toml"), sets, None, 4, 4, 0, HERE / f"tune-{preset}", workers=workers)
        finally:
            os.chdir(here)


def tradeoff(limits: list[float], workers: int) -> None:
    """case1 tuned at each voltage limit (4 training, 8 held-out plants): what a bigger
    drive buys, against the paper's gains at the same limit."""
    from cndsc.studies.tune import run

    lines = ["| voltage limit [V] | gains | completed 10 s | RMS e, median [mrad] (joint 1, 2) | "
             "RMS e, worst [mrad] | max abs u, worst [V] | within the limit | tuning [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for u in limits:
        sets = [f"plant.motor.voltage_limit=[{u!r}, {u!r}]"] if u > 0 else []
        with tempfile.TemporaryDirectory() as d:
            doc = run("case1", None, sets, None, 4, 8, 0, Path(d) / "t", workers=workers)
        held = [r for r in doc["plants"] if r["group"] == "holdout"]
        for name, label, seconds in (("start", "paper", ""), ("tuned", "tuned", f"{doc['seconds']:.0f}")):
            cells = _cells([r[name] for r in held], u)
            lines.append(f"| {u:g} | {label} | " + " | ".join(cells) + f" | {seconds} |")
        sys.stdout.write(lines[-2] + "\n" + lines[-1] + "\n")
        sys.stdout.flush()
    sys.stdout.write("\n".join(lines) + "\n")


#: the URDF arms and their drives [V]: so100's preset limit (its 7.4 V supply), the 48 V
#: and 24 V buses that ur5.toml and xarm7.toml name
ARMS = {"so100": 7.4, "ur5": 48.0, "xarm7": 24.0}


def arms(plants: int, seed: int, tuned: Path, workers: int, tune_first: bool) -> None:
    """Each URDF arm on held-out plants of its own [sweep] table, its drive's limit on
    every plant: the paper's gains, the case1-tuned gains and (docs/tune-<arm>/) the
    gains tuned on that arm (2 training and 2 held-out plants, 10 kHz float32 check)."""
    from cndsc.config import load_config
    from cndsc.studies.tune import HOLDOUT_STREAM, draw_plants, gain_overrides, run, with_gains
    from cndsc.studies.tune.evaluate import check_sets

    case1 = json.loads(tuned.read_text())
    params = tuple(case1["params"])
    jobs, keys = [], []
    for arm, limit in ARMS.items():
        sets = [f"plant.motor.voltage_limit={limit!r}"]
        if tune_first:
            run(arm, None, sets, None, 2, 2, seed, HERE / f"tune-{arm}", workers=workers)
        sets += check_sets(load_config(arm, sets=sets))  # as the tuner's check: tsit5-c
        cfg = load_config(arm, sets=sets)
        gains = {"paper": gain_overrides(cfg, params),
                 "tuned on case1": gain_overrides(with_gains(cfg, params, np.array(case1["tuned"])), params)}
        own = HERE / f"tune-{arm}" / "tune.json"
        if own.is_file():
            mine = json.loads(own.read_text())
            gains[f"tuned on {arm}"] = gain_overrides(with_gains(cfg, params, np.array(mine["tuned"])), params)
        for plant in draw_plants(arm, None, sets, seed, HOLDOUT_STREAM, plants):
            for name, values in gains.items():
                jobs.append((plant, values))
                keys.append((arm, name))
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(job, jobs))
    lines = [f"Held-out plants per arm: {plants} (seed {seed}); each arm's drive limit on every plant.", "",
             "| arm | gains | completed 10 s | RMS e, median [mrad] (per joint) | RMS e, worst [mrad] "
             "| max abs u, worst [V] | within the limit |", "|---|---|---|---|---|---|---|"]
    for arm, limit in ARMS.items():
        for name in dict.fromkeys(k[1] for k in keys if k[0] == arm):
            ms = [m for k, m in zip(keys, results) if k == (arm, name)]
            lines.append(f"| {arm} ({limit:g} V) | {name} | " + " | ".join(_cells(ms, limit)) + " |")
    sys.stdout.write("\n".join(lines) + "\n")


def independent(seed: int, tuned: Path, limit: float, preset: str = "case1") -> None:
    """The paper's and the tuned gains on a plant nobody drew, 2 s, with the independent
    NumPy model (simulation.integrator = scipy; Pinocchio for a URDF arm) and with the
    CasADi model (CVODES), the voltage limit applied."""
    from cndsc.analysis.metrics import compute_metrics
    from cndsc.config import load_config, override
    from cndsc.sim.continuous import simulate
    from cndsc.studies.tune import HOLDOUT_STREAM, draw_plants, gain_overrides, with_gains

    doc = json.loads(tuned.read_text())
    params = tuple(doc["params"])
    sets = [f"plant.motor.voltage_limit={limit!r}"]
    plant = draw_plants(preset, None, sets, seed, HOLDOUT_STREAM, 1)[0]
    base = load_config(preset, sets=sets)
    print(f"plant: seed {seed}, {json.dumps(plant.drawn)}")
    print("| gains | model | completed | RMS e, last period [mrad] (per joint) | max abs u [V] |\n|---|---|---|---|---|")
    for name, gains in (("paper", gain_overrides(base, params)),
                        ("tuned", gain_overrides(with_gains(base, params, np.array(doc["tuned"])), params))):
        for label, integ in (("NumPy (SciPy LSODA)", "scipy"), ("CasADi (CVODES)", "cvodes")):
            cfg = override(plant.cfg, {**gains, "simulation.t_final": 2.0, "simulation.integrator": integ})
            m = compute_metrics(simulate(cfg, progress=False), cfg)
            e = ", ".join(f"{x * 1e3:.4g}" for x in m["rms_error_last_period"])
            u = ", ".join(f"{x:.4g}" for x in m["max_abs_voltage"])
            print(f"| {name} | {label} | {m['success']} | {e} | {u} |")


if __name__ == "__main__":
    main()
