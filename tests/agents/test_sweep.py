"""Ray Tune sweep of the PPO trainer (agents/sweep.py): flag validation without Ray, and one real
local sweep (2 seeds × 2 grid points, one of which fails) with its table, CSV, plot and JSON."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from agents import common, evaluate, sweep

ROOT = Path(__file__).resolve().parents[2]
TINY = ["rows=6", "cols=6", "max_force=4.5"]


def test_help():
    proc = subprocess.run([sys.executable, "-m", "agents.sweep", "--help"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: python -m agents.sweep") and "--grid" in proc.stdout


def test_parse_grid_and_points():
    grid = sweep.parse_grid(["learning_rate=3e-4,lin_3e-4", "gamma= 0.98 ,0.99"])
    assert grid == {"learning_rate": ["3e-4", "lin_3e-4"], "gamma": ["0.98", "0.99"]}
    points = sweep.grid_points(grid)
    assert len(points) == 4 and {"learning_rate": "lin_3e-4", "gamma": "0.98"} in points
    assert sweep.grid_points({}) == [{}]
    assert sweep.point_label(points[0]) == "learning_rate=3e-4 gamma=0.98"


@pytest.mark.parametrize("items, match", [
    (["learning_rate"], "expected key=v1,v2"),
    (["=1,2"], "expected key=v1,v2"),
    (["1lr=1"], "Python-identifier"),
    (["gamma=0.9,,0.99"], "empty value"),
    (["gamma=0.9,"], "empty value"),
    (["gamma=0.9", "gamma=0.99"], "given twice"),
    (["gamma=0.9,0.9"], "repeats a value"),
])
def test_bad_grid_syntax(items, match):
    with pytest.raises(ValueError, match=match):
        sweep.parse_grid(items)


@pytest.mark.parametrize("argv, match", [
    (["--seeds", "0", "0"], "--seeds must be distinct"),
    (["--max-concurrent", "0"], "--max-concurrent must be an integer >= 1"),
    (["--cpus-per-trial", "0"], "--cpus-per-trial must be > 0"),
    (["--num-cpus", "2", "--cpus-per-trial", "3"], "--cpus-per-trial must be <= "),
    (["--episodes", "0"], "--episodes"),
    (["--time-limit", "-1"], "--time-limit"),
    (["--address", "auto", "--num-cpus", "2"], "--num-cpus"),
    (["--env", "Pendulum-v1"], "cloth_env id"),
    (["--name", "a/b"], "--name"),
    (["--grid", "seed=1,2"], "use --seeds"),
    (["--grid", "n_timesteps=100,200"], "use --total-timesteps"),
    (["--grid", "no_such_param=1,2"], "not a PPO hyperparameter"),
    (["--grid", "learning_rate=exp_1e-3,3e-4"], "schedule"),
    (["--grid", "n_envs=1,2", "--n-envs", "2"], "--n-envs"),
    (["--grid", "n_envs=1,0.5"], "n_envs values"),
    (["--grid", "gamma=0.9,0.99", "--params", "gamma=0.95"], "both set"),
    (["--env-kwargs", "rows=1"], "rows must be"),
    (["--env-kwargs", "no_such_kwarg=1"], "--env-kwargs"),
])
def test_bad_flags_fail_before_ray_starts(argv, match, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # a check that let this through would fail on `import ray`
    with pytest.raises(ValueError, match=match):
        sweep.sweep([*argv, "--out-dir", str(tmp_path)])
    assert sweep.main(["--out-dir", str(tmp_path), *argv]) == 2


def test_default_trains_v2_benchmark_recipe_and_evaluates_on_its_scenes(tmp_path, monkeypatch):
    # No --env: every trial runs train_ppo's default recipe and is evaluated on its validation scenes.
    args = sweep.build_parser().parse_args(["--out-dir", str(tmp_path)])
    target = sweep.resolve_target(args)
    entry = common.load_hyperparams(common.TRAIN_RECIPE, target["conf"])
    assert target["recipe"] == common.TRAIN_RECIPE and target["env"] == entry["env"] == common.DEFAULT_ENV_ID
    assert target["env_kwargs"] == entry["env_kwargs"] and target["eval_split"] == "validation"
    assert sweep.resolve_target(sweep.build_parser().parse_args(["--env-kwargs", "rows=8"]))["env_kwargs"] == \
        {**entry["env_kwargs"], "rows": 8}
    plain = sweep.resolve_target(sweep.build_parser().parse_args(["--env", "ClothDrag-v1"]))
    assert plain["recipe"] is None and plain["env_kwargs"] == {} and plain["eval_split"] is None
    assert Path(plain["conf"]) == common.DEFAULT_HYPERPARAMS.resolve()

    # What a trial hands to train_ppo and evaluate (tune.report stubbed: no Ray instance).
    from agents import train_ppo

    calls, run = {}, tmp_path / sweep.RUN_DIR
    run.mkdir()
    (run / common.STATS_FILE).write_text(json.dumps({"timesteps": 1, "wall_time_s": 1.0, "env_steps_per_s": 1.0,
                                                     "time_limit_reached": False}))
    summary = {"drape_score": (0.5, 0.1), "is_success": (0.0, 0.0), "torn": (0.0, 0.0), "return": (1.0, 0.0),
               "episodes": 2}
    monkeypatch.setattr(train_ppo, "train", lambda argv: calls.setdefault("train", argv) and run)
    monkeypatch.setattr(evaluate, "evaluate", lambda argv: calls.setdefault("evaluate", argv) and
                        {"policies": {"PPO run [validation]": {"summary": summary}}})
    tune = pytest.importorskip("ray.tune")
    monkeypatch.setattr(tune, "report", lambda metrics: calls.setdefault("report", metrics))
    monkeypatch.chdir(tmp_path)
    settings = {**target, "env_kwargs_flag": {}, "vec": "dummy", "params": [], "total_timesteps": None,
                "n_envs": None, "time_limit": None, "eval_freq": None, "save_freq": None, "episodes": 2, "eval_seed": 1000}
    sweep._trial({"seed": 3}, settings)
    argv = calls["train"]
    assert argv[argv.index("--recipe") + 1] == common.TRAIN_RECIPE and "--env-kwargs" not in argv
    assert argv[argv.index("--seed") + 1] == "3" and "--total-timesteps" not in argv
    assert calls["evaluate"][calls["evaluate"].index("--variations") + 1] == "validation"
    assert calls["report"]["drape_score"] == 0.5


def test_argparse_rejects_empty_seeds_and_unknown_backend(capsys):
    for argv in (["--seeds"], ["--vec", "nope"], ["--seeds", "x"]):
        with pytest.raises(SystemExit) as e:
            sweep.build_parser().parse_args(argv)
        assert e.value.code == 2
    assert "--seeds" in capsys.readouterr().err


def test_existing_sweep_directory_is_not_overwritten(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "results.md").write_text("earlier sweep")
    with pytest.raises(ValueError, match="already exists"):
        sweep.sweep(["--out-dir", str(tmp_path), "--name", "old"])


def test_aggregate_ranks_grid_points_and_skips_failures():
    ok = {"status": "ok", "success_rate": 0.0, "tear_rate": 0.0, "return": 1.0, "env_steps": 10,
          "wall_time_s": 1.0, "env_steps_per_s": 10.0, "drape_score_std": 0.0}
    rows = [{**ok, "grid_point": "a", "seed": 0, "drape_score": 0.2},
            {**ok, "grid_point": "a", "seed": 1, "drape_score": 0.4},
            {**ok, "grid_point": "b", "seed": 0, "drape_score": 0.9},
            {"grid_point": "b", "seed": 1, "status": "FAILED: RuntimeError: x"},
            {"grid_point": "c", "seed": 0, "status": "FAILED: RuntimeError: y"}]
    aggs = sweep.aggregate(rows)
    assert [a["grid_point"] for a in aggs] == ["b", "a", "c"]
    assert aggs[1]["drape_score"] == pytest.approx((0.3, 0.1))
    assert aggs[0]["seeds"] == [0] and aggs[0]["failed"] == 1 and aggs[2]["drape_score"] is None
    table = sweep.format_table(rows, aggs)
    assert "1 of 2 FAILED" in table and "| c | 0 | – |" in table and "**0.300 ± 0.100**" in table


@pytest.mark.slow
def test_local_sweep_reports_trials_marks_failures_and_evaluates_reproducibly(tmp_path):
    # batch_size=1 makes SB3's PPO constructor fail inside the trial (a failure the driver cannot
    # foresee): the sweep must still collect the good trials, mark the others and exit 1.
    argv = ["--seeds", "0", "1", "--grid", "batch_size=64,1", "--env", "ClothDrag-v0", "--env-kwargs", *TINY, "--total-timesteps", "128", "--n-envs", "2",
            "--params", "n_steps=64", "n_epochs=2", "--eval-freq", "0", "--save-freq", "0", "--episodes", "2",
            "--name", "tiny", "--out-dir", str(tmp_path), "--max-concurrent", "2", "--verbose", "0"]
    proc = subprocess.run([sys.executable, "-m", "agents.sweep", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "2 of 4 trials failed" in proc.stderr

    out_dir = tmp_path / "tiny"
    for name in sweep.RESULT_FILES:
        assert (out_dir / name).is_file() and str(out_dir / name) in proc.stdout
    assert (out_dir / "results.png").stat().st_size > 5000
    result = json.loads((out_dir / "results.json").read_text())
    rows = result["rows"]
    assert len(rows) == 4 and result["failed"] == 2
    done = [r for r in rows if r["status"] == "ok"]
    assert sorted((r["seed"], r["batch_size"]) for r in done) == [(0, "64"), (1, "64")]
    assert all(r["status"].startswith("FAILED: AssertionError") and "batch_size" in r["status"]
               for r in rows if r not in done)
    for r in done:
        assert math.isfinite(r["drape_score"]) and 0.0 <= r["drape_score"] <= 1.0
        assert r["env_steps"] == 128 and r["env_steps_per_s"] > 0 and r["episodes"] == 2
    assert result["grid_points"][0]["grid_point"] == "batch_size=64"  # ranked first: the only one that ran
    assert result["grid_points"][0]["drape_score"][0] == pytest.approx(sum(r["drape_score"] for r in done) / 2)
    md = (out_dir / "results.md").read_text()
    assert "**mean ± std, 2 seeds**" in md and md.count("FAILED") == 3 and "python -m agents.sweep" in md
    with open(out_dir / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == 4

    # Each trial trained its own seed into its own run directory, which agents.evaluate replays exactly.
    runs = [Path(r["run_dir"]) for r in done]
    assert len(set(runs)) == 2 and all((run / common.MODEL_FILE).is_file() for run in runs)
    for r, run in zip(done, runs):
        args = common.read_run_args(run)
        assert args["seed"] == r["seed"] and args["hyperparams"]["batch_size"] == 64
    again = evaluate.evaluate([str(runs[0]), "--episodes", "2", "--seed", "1000", "--baselines"])
    assert next(iter(again["policies"].values()))["summary"]["drape_score"][0] == done[0]["drape_score"]
