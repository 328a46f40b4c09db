"""`cndsc tune`: the gain-parametric loop, the exact gradient, the tuner, the command."""

import json

import numpy as np
import pytest

from cndsc.studies import tune as T
from cndsc.model.closed_loop import build_closed_loop, build_parametric_loop
from cndsc.config import LAWS, ConfigError, load_config
from helpers import random_states, run_cndsc



@pytest.mark.parametrize("kind", sorted(k for k, law in LAWS.items() if law.tunable))
def test_parametric_loop_equals_the_closed_loop_built_with_those_gains(kind):
    """p in, same right-hand side and initial state as a loop built with the gains in
    its configuration: at the configured gains and at random ones."""
    rng = np.random.default_rng(5)
    cfg = load_config("case1", sets=[f'controller.kind="{kind}"'])
    names = LAWS[kind].tunable
    pl = build_parametric_loop(cfg, names)
    p0 = T.gain_vector(cfg, names)
    for p in (p0, p0 * np.exp(rng.uniform(-0.5, 0.5, p0.size))):
        cl = build_closed_loop(T.with_gains(cfg, names, p))
        np.testing.assert_array_equal(np.asarray(pl.x0(p)).ravel(), cl.initial_state())
        for x in random_states(cl.layout, rng, 20):
            t = rng.uniform(0, 10)
            a = np.asarray(pl.rhs(t, x, p)).ravel()
            b = np.asarray(cl.rhs(t, x)).ravel()
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * np.abs(b).max())


def test_gradient_agrees_with_central_differences():
    """The CVODES adjoint gradient against central differences in log p, at a random gain
    vector: to 1e-5 relative in norm and along a random direction. Tight tolerances
    and a wider smoothing than the default make the finite differences trustworthy."""
    cfg = load_config("case1")
    spec = T.parse_tune({"horizon": 0.2, "rtol": 1e-12, "atol": 1e-14, "smoothing": 1e-2}, cfg)
    plants = T.draw_plants("case1", None, [], 7, T.TRAIN_STREAM, 1)
    obj = T.Objective(plants, spec)
    rng = np.random.default_rng(3)
    p0 = T.gain_vector(cfg, spec.params)
    p = p0 * np.exp(rng.uniform(-0.3, 0.3, p0.size))
    p[2] = 300.0  # k3 large enough that this plant's current loop is stable
    J, g = obj.value_and_gradient(p)
    assert J > 0
    glog = g * p  # dJ / d log p
    h = 1e-4
    fd = np.empty_like(p)
    for k in range(p.size):
        up, down = p.copy(), p.copy()
        up[k] *= np.exp(h)
        down[k] *= np.exp(-h)
        fd[k] = (obj.value(up) - obj.value(down)) / (2 * h)
    assert np.linalg.norm(glog - fd) / np.linalg.norm(fd) < 1e-5
    d = rng.normal(size=p.size)
    dd = (obj.value(p * np.exp(h * d)) - obj.value(p * np.exp(-h * d))) / (2 * h)
    assert abs(glog @ d - dd) < 1e-5 * abs(dd)
    # the gradient is not trivially small: the cost depends on the gains
    assert np.linalg.norm(glog) > 1e-3 * J


def _stable_seed():
    """A seed whose two training plants have R above the nominal 0.83 ohm, so that the
    paper's gains keep both stable and the starting cost is finite."""
    for seed in range(100):
        plants = T.draw_plants("case1", None, [], seed, T.TRAIN_STREAM, 2)
        if all(pl.drawn["plant.motor.resistance"][0] > 0.84 for pl in plants):
            return seed
    raise AssertionError("no such seed below 100")


def test_small_problem_tuning_lowers_the_cost_and_the_preset_loads(tmp_path):
    """2 training plants, 1 s: the tuned gains cost less than the paper's on the training
    plants; tuned.toml loads with --config and simulates. (Three iterations on two plants
    are no guide to a held-out plant, so its cost is only reported.)"""
    seed = _stable_seed()
    out = tmp_path / "tuned"
    p = run_cndsc("tune", "--preset", "case1", "--set", "tune.horizon=1.0", "--set", "tune.max_iterations=3",
                "--set", "simulation.t_final=1.0", "--params", "k,tau,beta", "--train", "2", "--holdout", "1",
                "--seed", str(seed), "--workers", "1", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "iter   1  cost" in p.stderr  # a progress line per iteration
    doc = json.loads((out / "tune.json").read_text())
    assert doc["cost_start"] is not None and doc["cost_tuned"] < 0.9 * doc["cost_start"]
    assert len(doc["start"]) == len(doc["tuned"]) == 7
    lo, hi, tuned = (np.array(doc[k]) for k in ("lower", "upper", "tuned"))
    assert np.all(lo <= tuned) and np.all(tuned <= hi) and np.all(tuned > 0)
    held = [r for r in doc["plants"] if r["group"] == "holdout"]
    assert len(held) == 1 and held[0]["cost_start"] > 0 and held[0]["tuned"]["t_end"] > 0
    report = (out / "report.md").read_text()
    assert "holdout (1)" in report and "train (2)" in report
    # the held-out plant is not a training plant
    train = [r["drawn"] for r in doc["plants"] if r["group"] == "train"]
    assert held[0]["drawn"] not in train

    cfg = load_config(None, out / "tuned.toml")
    base = load_config("case1")
    assert cfg.controller.k == tuple(doc["tuned"][0:3]) and cfg.controller.gamma == base.controller.gamma
    assert cfg.plant == base.plant
    sim = run_cndsc("simulate", "--config", str(out / "tuned.toml"), "--t-final", "0.5", "--no-plot",
                  "--out", str(tmp_path / "sim"), cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert metrics["success"] and metrics["t_end"] == 0.5
    assert np.all(np.isfinite(metrics["rms_error_last_period"]))


def test_a_diverging_start_is_recovered_and_reaches_the_horizon():
    """Train plant 0 of seed 0 has R = 0.796 ohm < R_n - k3 L_n: the paper's gains make it
    diverge within 0.3 s. The tuner must make it fit (the k3 pre-stage, or a shorter
    horizon), end on the full horizon with a finite cost, and the exact model must then
    track over the horizon."""
    cfg = load_config("case1")
    spec = T.parse_tune({"horizon": 0.5, "max_iterations": 6, "params": ["k"]}, cfg)
    plants = T.draw_plants("case1", None, [], 0, T.TRAIN_STREAM, 1)
    assert plants[0].drawn["plant.motor.resistance"][0] < 0.83 - 20 * 0.63e-3
    p0 = T.gain_vector(cfg, spec.params)
    lines = []
    r = T.tune(lambda h: T.RolloutObjective(plants, spec, h), p0, spec, log=lines.append)
    assert r.cost0 is None  # the start cannot be integrated over 0.5 s
    assert r.horizons[-1] == 0.5
    assert any(line.startswith("pre-stage: k[2]") or line.startswith("starting gains fail") for line in lines)
    assert np.isfinite(r.cost)
    m = T.simulate_plant(plants[0], {**T.gain_overrides(T.with_gains(cfg, ("k",), r.p), ("k",)),
                                     "simulation.t_final": 0.5})
    # tracking: RMS error over the last period below half the reference amplitude (0.1 rad)
    assert m["success"] and max(m["rms_error_last_period"]) < 0.05


@pytest.mark.parametrize("args,words", [
    (["--params", "k,frobnicate"], "--params: unknown gain 'frobnicate'"),
    (["--params", ""], "--params: name at least one gain"),
    (["--params", "k,k"], "named twice"),
    (["--set", "tune.bounds.k=[0.0, 100.0]"], "tune.bounds.k: the low bound must be > 0"),
    (["--set", "tune.bounds.k=[50.0, 10.0]"], "tune.bounds.k: expected low < high"),
    (["--set", "tune.bounds.k=[1.0, 100.0, 3.0]"], "tune.bounds.k: expected [low, high] numbers"),
    (["--set", "tune.bounds.k=[[1.0, 100.0], [1.0, 100.0]]"], "tune.bounds.k: expected one [low, high] pair or 3"),
    (["--set", "tune.bounds.tau=[1e-6, 0.01]"], "filter time constants must stay within"),
    (["--set", "tune.bounds.k=[16.0, 100.0]"], "controller.k[0] = 15 lies outside its tune bounds"),
    (["--params", "k", "--set", "tune.bounds.tau=[0.001, 0.01]"], "tune.bounds.tau: not a tuned gain"),
    (["--set", "tune.horizon=-1"], "tune.horizon: must be > 0"),
    (["--set", "tune.steps=3"], "tune.steps: unknown key"),
    (["--set", "tune=5"], "tune: expected a table"),
    (["--set", 'tune.params="k"'], "tune.params: expected a list of gain names"),
    (["--set", "tune.max_iterations=2.5"], "tune.max_iterations: expected an integer"),
    (["--set", 'controller.kind="dsc"', "--params", "k,gamma"], "does not use 'gamma'"),
    (["--set", 'controller.kind="pd-gravity"'], "has no DSC gains to tune"),
    (["--train", "0"], "--train: expected a number >= 1"),
    (["--workers", "0"], "--workers: expected a number >= 1"),
    (["--sample-rate", "0"], "--sample-rate: expected a rate > 0"),
    (["--scheduler", "nowhere"], "--scheduler nowhere: expected a Dask scheduler address"),
    (["--set", "controller.k=[1, 2]"], "controller.k: expected 3 values"),
])
def test_bad_tune_input_exits_2_and_writes_nothing(args, words, tmp_path):
    out = tmp_path / "out"
    p = run_cndsc("tune", "--preset", "case1", *args, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert words in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_a_preset_without_sweep_table_is_refused(tmp_path):
    p = run_cndsc("tune", "--preset", "mass-plus30", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 2 and "no [sweep] table" in p.stderr


def test_train_and_holdout_draws_differ_and_repeat():
    a = T.draw_plants("case1", None, [], 0, T.TRAIN_STREAM, 3)
    b = T.draw_plants("case1", None, [], 0, T.HOLDOUT_STREAM, 3)
    assert [x.drawn for x in a] == [x.drawn for x in T.draw_plants("case1", None, [], 0, T.TRAIN_STREAM, 3)]
    assert not {json.dumps(x.drawn) for x in a} & {json.dumps(x.drawn) for x in b}
    with pytest.raises(ConfigError, match="no \\[sweep\\] table"):
        T.draw_plants("mass-plus30", None, [], 0, T.TRAIN_STREAM, 1)


def test_tuned_toml_carries_the_sweep_and_tune_tables_back():
    """tuned.toml writes [sweep] and [tune] so that the file works for `cndsc sweep` and
    `cndsc tune` too: they must read back as written."""
    import tomllib

    from cndsc.config import load_raw, table_toml

    raw = {**load_raw("case1"), "tune": {"horizon": 0.5, "params": ["k", "tau"], "bounds": {"k": [1.0, 500.0]}}}
    text = table_toml("sweep", raw["sweep"]) + "\n" + table_toml("tune", raw["tune"])
    assert tomllib.loads(text) == {"sweep": raw["sweep"], "tune": raw["tune"]}


def test_a_urdf_arm_is_checked_on_the_compiled_pair_only_where_it_can_be(monkeypatch, cc):
    """The exact-model check of a URDF arm configured for CVODES (minutes a run on the
    virtual machine) runs tsit5-c where a compiler exists; case1, another
    chosen integrator, or no compiler: the run's own."""
    from cndsc.studies.tune.evaluate import check_sets

    arm = load_config("double-pendulum")
    assert check_sets(arm) == ['simulation.integrator="tsit5-c"']
    assert load_config("double-pendulum", sets=check_sets(arm)).simulation.integrator == "tsit5-c"
    assert check_sets(load_config("case1")) == []
    assert check_sets(load_config("double-pendulum", sets=['simulation.integrator="idas"'])) == []
    monkeypatch.setenv("CC", "no-such-cc")
    assert check_sets(arm) == []
