"""Seed × hyperparameter sweep of the SB3 PPO trainer on Ray Tune, collected into one table and plot.

Each Tune trial is one (seed, grid point): it runs ``agents/train_ppo.py`` in the trial's own working
directory, evaluates the final model with ``agents/evaluate.py`` (N seeded episodes, the same seeds for
every trial) and reports drape score, success rate, tear rate, return, env steps, wall time and
env-steps/s. The sweep directory ``<out-dir>/<name>/`` then holds one Tune trial directory per trial
(its PPO run in ``run/``, re-evaluable with ``python -m agents.evaluate <trial>/run``) and
``results.md`` / ``results.csv`` / ``results.json`` / ``results.png``: one row per trial and, per grid
point, mean ± std over the seeds, sorted by mean drape score. A failed trial is marked in the table and
makes the command exit with status 1.

With no ``--env`` and no ``--recipe`` the trials train ``agents.train_ppo``'s default, v2's benchmark
recipe (``common.TRAIN_RECIPE``: its training scenes, budget, evaluation and held-out settings), and
the final evaluation plays the recipe's evaluation scenes (``eval_env_kwargs``' variation set).

Examples::

    python -m agents.sweep --seeds 0 1 2 --grid learning_rate=1e-4,3e-5 --episodes 20 --name v2_lr
    python -m agents.sweep --env ClothDrag-v1 --seeds 0 1 2 --grid learning_rate=3e-4,lin_3e-4 gamma=0.98,0.99 \\
        --total-timesteps 50000 --episodes 20 --name my_sweep
    python -m agents.sweep --seeds 0 1 --grid n_steps=256,512 --vec native --n-envs 4 --cpus-per-trial 1
    python -m agents.sweep --address auto --seeds 0 1 2 3 --grid ent_coef=0,0.01 --out-dir /nfs/sweeps

Without ``--address`` a local Ray instance sized to this machine is started (and stopped at the end).
On a cluster (``--address auto`` or ``ray://head:10001``): ``cloth-env[train,ray]`` must be installed on
every node (or pass ``--ship-code`` to send this checkout's ``cloth_env`` with the job; its
dependencies must still be installed), and ``--out-dir`` must be a filesystem mounted at the same path
on every node (e.g. NFS), since the trials' run directories are written there. ``agents/`` is not part
of the installed package, so it is always shipped with the job (``runtime_env`` ``py_modules``).
Trial workers run with ``NUMBA_NUM_THREADS=1``: concurrent trials share the cores instead of
oversubscribing them; ``--max-concurrent`` and ``--cpus-per-trial`` set how many run at once.
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/sweep.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import csv
import inspect
import itertools
import json
import math
import os
import re
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from agents import common

RUN_DIR = "run"  # the PPO run inside each trial directory
EVAL_FILE = "evaluation.json"  # per-episode results of the final evaluation, inside the run
RESULT_FILES = ("results.md", "results.csv", "results.json", "results.png")
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# Settings that have their own flag (or are fixed per trial): sweeping them through --grid would be
# silently overridden, so they are refused.
_RESERVED = {"seed": "--seeds", "n_timesteps": "--total-timesteps", "env": "--env", "device": None,
             "tensorboard_log": None, "verbose": None, "_init_setup_model": None}
# Zoo-entry keys read by train_ppo (agents/common.py) on top of PPO's constructor arguments.
_SCRIPT_KEYS = ("n_envs", "policy", "normalize", "normalize_kwargs", "frame_stack", "policy_kwargs")
# Reported by every finished trial; the table, CSV and plot read these names.
METRICS = ("drape_score", "success_rate", "tear_rate", "return", "env_steps", "wall_time_s", "env_steps_per_s")


# -- command line ----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0], metavar="SEED", help="training seeds")
    p.add_argument("--grid", nargs="+", default=None, metavar="KEY=V1,V2",
                   help="PPO hyperparameters to sweep, each key=v1,v2,... (values as for train_ppo --params, "
                        "e.g. learning_rate=3e-4,lin_3e-4); all combinations are run. None: one grid point, "
                        "the hyperparameter file's values")
    p.add_argument("--params", nargs="+", default=None, metavar="KW",
                   help="fixed hyperparameter overrides of every trial, key=value (as train_ppo --params)")
    p.add_argument("--env", default=None,
                   help="registered cloth env id, trained with its entry of --conf (default: the recipe's)")
    p.add_argument("--recipe", default=None, metavar="NAME",
                   help=f"named recipe of agents/hyperparams/ppo*.yml that every trial trains (train_ppo --recipe; "
                        f"default with no --env: {common.TRAIN_RECIPE})")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env constructor arguments: a JSON object or key=value pairs (with a recipe: added to its)")
    p.add_argument("--conf", default=None,
                   help="hyperparameter yml (default: agents/hyperparams/ppo.yml; with a recipe, the ppo*.yml file "
                        "that has it)")
    p.add_argument("--total-timesteps", type=int, default=None,
                   help="env steps per trial (default: n_timesteps of the hyperparameter entry)")
    p.add_argument("--n-envs", type=int, default=None, help="envs per trial (default: from the yml)")
    p.add_argument("--vec", choices=sorted(common.VEC_BACKENDS), default="dummy",
                   help="vector-env backend inside each trial (dummy: one process per trial; the sweep "
                        "parallelises over trials)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="wall-time budget of each trial's training (it then saves and is evaluated)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="env steps between train_ppo's evaluations during training (default: its total/20; "
                        "0 disables them, the final evaluation still runs)")
    p.add_argument("--save-freq", type=int, default=None,
                   help="env steps between checkpoints (default: train_ppo's total/10; 0 disables them)")
    p.add_argument("--episodes", type=int, default=20, help="final evaluation episodes per trial")
    p.add_argument("--eval-seed", type=int, default=1000,
                   help="seed of the first evaluation episode (then +1 each), as agents/evaluate.py --seed")
    p.add_argument("--name", default=None, help="sweep name (default: sweep_<time>)")
    p.add_argument("--out-dir", default=os.path.join("runs", "sweeps"),
                   help="parent directory of the sweep directory (shared by all nodes on a cluster)")
    p.add_argument("--address", default=None,
                   help="Ray cluster to connect to (e.g. auto, ray://host:10001); default: a new local instance")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="CPUs of the local Ray instance (default: all of this machine); not with --address")
    p.add_argument("--max-concurrent", type=int, default=None,
                   help="trials running at once (default: as many as the CPUs allow)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs Ray reserves for each trial")
    p.add_argument("--ship-code", action="store_true",
                   help="also send this checkout's cloth_env to the workers (cluster nodes without it installed)")
    p.add_argument("--verbose", type=int, default=1, choices=(0, 1, 2), help="Tune's console verbosity")
    return p


def parse_grid(items: list[str] | None) -> dict[str, list[str]]:
    """``["lr=3e-4,lin_3e-4", "gamma=0.98"]`` → ``{"lr": ["3e-4", "lin_3e-4"], "gamma": ["0.98"]}``.

    Values stay text: each trial hands ``key=value`` to train_ppo's ``--params``, which parses it exactly
    as on its own command line (numbers, JSON, ``lin_<x>`` schedules).
    """
    grid: dict[str, list[str]] = {}
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not _KEY.match(key):
            raise ValueError(f"--grid: expected key=v1,v2,... with a Python-identifier key, got {item!r}")
        if key in grid:
            raise ValueError(f"--grid: key {key!r} is given twice; list all its values once, {key}=v1,v2")
        texts = [v.strip() for v in values.split(",")]
        if any(not v for v in texts):
            raise ValueError(f"--grid: {item!r} has an empty value; expected {key}=v1,v2,... (values without commas)")
        if len(set(texts)) != len(texts):
            raise ValueError(f"--grid: {item!r} repeats a value")
        grid[key] = texts
    return grid


def _ppo_keys() -> set[str]:
    from stable_baselines3 import PPO

    return {k for k in inspect.signature(PPO.__init__).parameters if k not in ("self", "env")} | set(_SCRIPT_KEYS)


def check_hyperparams(grid: dict[str, list[str]], fixed: dict[str, Any], *, n_envs_flag: bool) -> None:
    """Refuse keys train_ppo would reject or silently override, before any trial starts."""
    allowed = _ppo_keys()
    for flag, keys in (("--grid", list(grid)), ("--params", list(fixed))):
        for key in keys:
            if key in _RESERVED:
                use = _RESERVED[key]
                raise ValueError(f"{flag}: {key!r} cannot be swept or set here" + (f"; use {use}" if use else ""))
            if key == "n_envs" and n_envs_flag:
                raise ValueError(f"{flag}: n_envs is also given by --n-envs; use one of them")
            if key not in allowed:
                raise ValueError(f"{flag}: {key!r} is not a PPO hyperparameter; choose from {sorted(allowed)}")
    both = sorted(set(grid) & set(fixed))
    if both:
        raise ValueError(f"--grid and --params both set {both}; sweep a key or fix it, not both")
    for key, texts in grid.items():
        for text in texts:
            value = common.parse_kwargs([f"{key}={text}"], "--grid")[key]
            if key == "n_envs" and not (isinstance(value, int) and value >= 1):
                raise ValueError(f"--grid: n_envs values must be integers >= 1, got {text!r}")
            common.split_hyperparams({key: value})  # schedules, policy_kwargs: the errors train_ppo would raise


def grid_points(grid: dict[str, list[str]]) -> list[dict[str, str]]:
    """All combinations of the grid's values (one empty point without a grid)."""
    return [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]


def point_label(point: dict[str, str]) -> str:
    return " ".join(f"{k}={v}" for k, v in point.items()) or "(hyperparameter file)"


def _check_args(args) -> None:
    if not args.seeds:
        raise ValueError("--seeds needs at least one integer seed")
    if len(set(args.seeds)) != len(args.seeds):
        raise ValueError(f"--seeds must be distinct, got {args.seeds}")
    for flag, value, minimum in (("--total-timesteps", args.total_timesteps, 1), ("--n-envs", args.n_envs, 1),
                                 ("--episodes", args.episodes, 1), ("--max-concurrent", args.max_concurrent, 1),
                                 ("--num-cpus", args.num_cpus, 1), ("--eval-freq", args.eval_freq, 0),
                                 ("--save-freq", args.save_freq, 0)):
        if value is not None and value < minimum:
            raise ValueError(f"{flag} must be an integer >= {minimum}, got {value}")
    if not args.cpus_per_trial > 0:
        raise ValueError(f"--cpus-per-trial must be > 0, got {args.cpus_per_trial}")
    if args.time_limit is not None and not args.time_limit > 0:
        raise ValueError(f"--time-limit must be > 0 minutes, got {args.time_limit}")
    if args.address is not None and args.num_cpus is not None:
        raise ValueError("--num-cpus sizes a local Ray instance; it cannot be combined with --address")
    local_cpus = args.num_cpus or os.cpu_count() or 1
    if args.address is None and args.cpus_per_trial > local_cpus:  # Tune would wait forever for the CPUs
        raise ValueError(f"--cpus-per-trial must be <= the local instance's {local_cpus} CPUs, got {args.cpus_per_trial}")
    if args.name is not None and (not args.name or Path(args.name).name != args.name or args.name in (".", "..")):
        raise ValueError(f"--name must be a plain directory name (no '/'), got {args.name!r}")


def resolve_target(args) -> dict[str, Any]:
    """What every trial trains: ``{"recipe", "conf", "env", "env_kwargs", "eval_split"}``, from
    ``--recipe`` (default with no ``--env``: ``common.TRAIN_RECIPE``) or ``--env`` with its entry;
    ``eval_split`` is the recipe's evaluation variation set (None: the training env, seeded episodes)."""
    recipe = args.recipe or (None if args.env else common.TRAIN_RECIPE)
    extra = common.parse_kwargs(args.env_kwargs)
    if recipe is None:
        conf, run = Path(args.conf or common.DEFAULT_HYPERPARAMS).resolve(), {}
    else:
        conf = common.find_entry(recipe, args.conf).resolve()
        run, _ = common.split_recipe(common.load_hyperparams(recipe, conf), f"{conf}:{recipe}")
        if not (args.env or run.get("env")):
            raise ValueError(f"--recipe {recipe}: the entry names no env; give --env")
    if not conf.is_file():
        raise ValueError(f"--conf: hyperparameter file {str(conf)!r} does not exist")
    env_id = args.env or run["env"]
    if not common.is_cloth_env(env_id):
        raise ValueError(f"--env must be a registered cloth_env id (the sweep ranks by drape score), got {env_id!r}")
    return {"recipe": recipe, "conf": str(conf), "env": env_id, "env_kwargs": {**run.get("env_kwargs", {}), **extra},
            "eval_split": run.get("eval_env_kwargs", {}).get("variations")}


def _check_env(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Build the env once here, so a bad --env-kwargs is one clear error rather than N failed trials."""
    import gymnasium as gym

    try:
        gym.make(env_id, **env_kwargs).close()
    except (TypeError, ValueError) as e:
        raise ValueError(f"--env-kwargs {env_kwargs}: {e}") from None


# -- one trial (runs in a Ray worker) --------------------------------------------------------------
def _trial(config: dict[str, Any], settings: dict[str, Any]) -> None:
    """Tune function trainable: train one seed (``config["seed"]``) at one grid point (the other keys of
    ``config``), evaluate the final model, report the metrics. ``settings`` are shared by all trials."""
    from ray import tune

    from agents import evaluate, train_ppo

    s = settings
    # Tune runs the trainable in its trial working directory (RAY_CHDIR_TO_TRIAL_DIR=1, set in the job's
    # runtime_env); files written there are synced into the trial directory under --out-dir at the end.
    argv = ["--env", s["env"], "--conf", s["conf"], "--seed", str(config["seed"]), "--vec", s["vec"],
            "--log-dir", os.getcwd(), "--run-name", RUN_DIR, "--no-progress-bar"]
    if s["recipe"]:
        argv += ["--recipe", s["recipe"]]
    if s["env_kwargs_flag"]:
        argv += ["--env-kwargs", json.dumps(s["env_kwargs_flag"])]
    params = [*s["params"], *(f"{k}={v}" for k, v in _point(config).items())]
    if params:
        argv += ["--params", *params]
    for flag, key in (("--total-timesteps", "total_timesteps"), ("--n-envs", "n_envs"),
                      ("--time-limit", "time_limit"), ("--eval-freq", "eval_freq"), ("--save-freq", "save_freq")):
        if s[key] is not None:
            argv += [flag, str(s[key])]
    run = train_ppo.train(argv)

    t0 = time.perf_counter()
    scenes = ["--variations", s["eval_split"]] if s["eval_split"] else []
    result = evaluate.evaluate([str(run), "--episodes", str(s["episodes"]), "--seed", str(s["eval_seed"]), *scenes,
                                "--baselines", "--json", str(run / EVAL_FILE)])
    eval_s = time.perf_counter() - t0
    summary = next(iter(result["policies"].values()))["summary"]
    missing = [k for k in ("drape_score", "is_success", "torn") if k not in summary]
    if missing:  # an env without the cloth task's info keys cannot be ranked; fail the trial loudly
        raise RuntimeError(f"evaluation of {run} has no {missing} (is {s['env']} a ClothDrag env?)")
    stats = json.loads((run / common.STATS_FILE).read_text())
    tune.report({
        "drape_score": summary["drape_score"][0], "drape_score_std": summary["drape_score"][1],
        "success_rate": summary["is_success"][0], "tear_rate": summary["torn"][0],
        "return": summary["return"][0], "return_std": summary["return"][1], "episodes": summary["episodes"],
        "env_steps": stats["timesteps"], "wall_time_s": stats["wall_time_s"],
        "env_steps_per_s": stats["env_steps_per_s"], "eval_time_s": round(eval_s, 2),
        "time_limit_reached": stats["time_limit_reached"],
    })


def _point(config: dict[str, Any]) -> dict[str, str]:
    """The grid point of a trial's config (every key but the seed)."""
    return {k: v for k, v in config.items() if k != "seed"}


def _trial_dirname(trial) -> str:
    """Readable, unique trial directory names: ``<id>_s<seed>_<key>=<value>...``."""
    cfg = trial.config
    name = "_".join([trial.trial_id, f"s{cfg['seed']}", *(f"{k}={v}" for k, v in _point(cfg).items())])
    return re.sub(r"[^A-Za-z0-9_.=+-]", "-", name)[:120]


# -- collecting results ----------------------------------------------------------------------------
def _rows(result_grid, keys: list[str]) -> list[dict[str, Any]]:
    rows = []
    for r in result_grid:
        cfg = r.config or {}
        point = {k: cfg[k] for k in keys if k in cfg}  # in --grid order, whatever Tune's config order
        row = {"trial": Path(r.path).name if r.path else "?", "seed": cfg.get("seed"),
               "grid_point": point_label(point), **point,
               "status": "ok", "run_dir": str(Path(r.path) / RUN_DIR) if r.path else ""}
        metrics = r.metrics or {}
        if r.error is not None or not all(k in metrics for k in METRICS):
            err = r.error if r.error is not None else RuntimeError("trial reported no result")
            cause = getattr(err, "cause", None) or err  # Tune wraps the trainable's exception
            row["status"] = f"FAILED: {type(cause).__name__}: {str(cause).strip().splitlines()[-1][:200]}"
        else:
            row.update({k: metrics[k] for k in (*METRICS, "drape_score_std", "return_std", "episodes",
                                                "eval_time_s", "time_limit_reached")})
        rows.append(row)
    return rows


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per grid point: mean ± std over the seeds of each finished trial's metric, best drape score first."""
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["grid_point"], []).append(row)
    out = []
    for label, members in groups.items():
        done = [m for m in members if m["status"] == "ok"]
        agg = {"grid_point": label, "seeds": sorted(m["seed"] for m in done), "trials": len(members),
               "failed": len(members) - len(done)}
        for k in METRICS:
            agg[k] = common.summarize([m[k] for m in done]) if done else None
        out.append(agg)
    out.sort(key=lambda a: -a["drape_score"][0] if a["drape_score"] else math.inf)
    return out


def _pm(v: tuple[float, float] | None, fmt: str, scale: float = 1.0, unit: str = "") -> str:
    return "–" if v is None else f"{format(scale * v[0], fmt)} ± {format(scale * v[1], fmt)}{unit}"


def format_table(rows: list[dict[str, Any]], aggs: list[dict[str, Any]]) -> str:
    """Markdown: per grid point (best first) its trials, then a bold mean ± std row over the seeds."""
    lines = ["| grid point | seed | drape score | success rate | tear rate | return | env steps | "
             "train wall s | env-steps/s | status |", "|---|---|---|---|---|---|---|---|---|---|"]
    for a in aggs:
        for r in sorted((r for r in rows if r["grid_point"] == a["grid_point"]), key=lambda r: r["seed"]):
            if r["status"] == "ok":
                cells = [f"{r['drape_score']:.3f} ± {r['drape_score_std']:.3f}", f"{100 * r['success_rate']:.0f} %",
                         f"{100 * r['tear_rate']:.0f} %", f"{r['return']:.2f}", str(r["env_steps"]),
                         f"{r['wall_time_s']:.1f}", f"{r['env_steps_per_s']:.0f}"]
            else:
                cells = ["–"] * 7
            lines.append(f"| {a['grid_point']} | {r['seed']} | " + " | ".join(cells) + f" | {r['status']} |")
        n = len(a["seeds"])
        status = "ok" if not a["failed"] else f"{a['failed']} of {a['trials']} FAILED"
        lines.append(
            f"| **{a['grid_point']}** | **mean ± std, {n} seed{'s' * (n != 1)}** | **{_pm(a['drape_score'], '.3f')}** | "
            f"{_pm(a['success_rate'], '.0f', 100, ' %')} | {_pm(a['tear_rate'], '.0f', 100, ' %')} | "
            f"{_pm(a['return'], '.2f')} | {_pm(a['env_steps'], '.0f')} | {_pm(a['wall_time_s'], '.1f')} | "
            f"{_pm(a['env_steps_per_s'], '.0f')} | {status} |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], aggs: list[dict[str, Any]], path: Path, title: str) -> None:
    """Drape score per grid point: one marker per seed, mean ± std bar (no pyplot: no display needed)."""
    from matplotlib.figure import Figure

    seeds = sorted({r["seed"] for r in rows})
    markers = "osD^v<>ph*"
    fig = Figure(figsize=(max(5.0, 1.3 * len(aggs) + 2.5), 4.0), layout="constrained")
    ax = fig.add_subplot()
    for i, a in enumerate(aggs):
        if a["drape_score"] is not None:
            ax.errorbar([i], [a["drape_score"][0]], yerr=[a["drape_score"][1]], fmt="_", color="k",
                        markersize=22, capsize=8, zorder=3, label="mean ± std over seeds" if i == 0 else None)
    offsets = np.linspace(-0.15, 0.15, len(seeds)) if len(seeds) > 1 else [0.0]
    for j, seed in enumerate(seeds):
        xs, ys = [], []
        for i, a in enumerate(aggs):
            for r in rows:
                if r["grid_point"] == a["grid_point"] and r["seed"] == seed and r["status"] == "ok":
                    xs.append(i + offsets[j])
                    ys.append(r["drape_score"])
        ax.plot(xs, ys, linestyle="none", marker=markers[j % len(markers)], alpha=0.8, label=f"seed {seed}")
    ax.set_xticks(range(len(aggs)), [a["grid_point"].replace(" ", "\n") for a in aggs], fontsize=8)
    ax.set_xlim(-0.6, len(aggs) - 0.4)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("final drape score (evaluation mean)")
    ax.set_title(title, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.savefig(path, dpi=120)


def _write_csv(rows: list[dict[str, Any]], keys: list[str], path: Path) -> None:
    cols = ["trial", "seed", "grid_point", *keys, *METRICS, "drape_score_std", "return_std", "episodes",
            "eval_time_s", "time_limit_reached", "status", "run_dir"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})


# -- driver ----------------------------------------------------------------------------------------
def _settings(args) -> tuple[dict[str, Any], dict[str, list[str]], Path]:
    """``(settings shared by the trials, grid, sweep directory)``, every flag checked before Ray starts."""
    _check_args(args)
    grid = parse_grid(args.grid)
    fixed = common.parse_kwargs(args.params, "--params")
    check_hyperparams(grid, fixed, n_envs_flag=args.n_envs is not None)
    target = resolve_target(args)
    _check_env(target["env"], target["env_kwargs"])
    name = args.name or f"sweep_{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    sweep_dir = Path(args.out_dir).resolve() / name
    if sweep_dir.exists() and any(sweep_dir.iterdir()):
        raise ValueError(f"sweep directory {str(sweep_dir)!r} already exists and is not empty; pick another --name")
    settings = {**target, "env_kwargs_flag": common.parse_kwargs(args.env_kwargs), "vec": args.vec,
                "params": [f"{k}={json.dumps(v)}" for k, v in fixed.items()],  # train_ppo parses JSON back
                "total_timesteps": args.total_timesteps, "n_envs": args.n_envs, "time_limit": args.time_limit,
                "eval_freq": args.eval_freq, "save_freq": args.save_freq, "episodes": args.episodes,
                "eval_seed": args.eval_seed}
    return settings, grid, sweep_dir


def _fit(args, settings: dict[str, Any], grid: dict[str, list[str]], sweep_dir: Path):
    """``(Tune's result grid, wall time in s)``: one trial per seed × grid point, on a local instance
    started (and stopped) here or on ``--address``."""
    import ray
    from ray import tune

    started = not ray.is_initialized()
    if started:
        init = {"address": args.address} if args.address else {
            # address="local": a fresh instance even if another user's cluster runs on this machine.
            "address": "local", "num_cpus": args.num_cpus or os.cpu_count() or 1, "include_dashboard": False}
        ray.init(**init, runtime_env=common.ray_runtime_env(args.ship_code, RAY_CHDIR_TO_TRIAL_DIR="1"), log_to_driver=args.verbose > 0)
    else:
        print("note: reusing the Ray instance of this process; its runtime_env must make `agents` importable "
              "and set NUMBA_NUM_THREADS=1", file=sys.stderr)
    n_trials = len(grid_points(grid)) * len(args.seeds)
    print(f"sweep {sweep_dir.name}: {len(args.seeds)} seed(s) × {len(grid_points(grid))} grid point(s) = {n_trials} "
          f"trials on {ray.cluster_resources().get('CPU', 0):g} CPUs → {sweep_dir}")
    try:
        tuner = tune.Tuner(
            tune.with_resources(tune.with_parameters(_trial, settings=settings), {"cpu": args.cpus_per_trial}),
            # Tune runs the cross product of the grid searches: seeds × every hyperparameter's values.
            param_space={"seed": tune.grid_search(args.seeds), **{k: tune.grid_search(v) for k, v in grid.items()}},
            # reuse_actors: a finished trial's worker takes the next one, without re-importing torch/SB3
            # and reloading the Numba kernels (seconds per trial); every trial seeds its own PPO and envs.
            tune_config=tune.TuneConfig(metric="drape_score", mode="max", max_concurrent_trials=args.max_concurrent,
                                        trial_dirname_creator=_trial_dirname, reuse_actors=True),
            run_config=tune.RunConfig(name=sweep_dir.name, storage_path=str(sweep_dir.parent), verbose=args.verbose,
                                      failure_config=tune.FailureConfig(max_failures=0),
                                      sync_config=tune.SyncConfig(sync_artifacts=True)),
        )
        t0 = time.perf_counter()
        result_grid = tuner.fit()
        return result_grid, time.perf_counter() - t0
    finally:
        if started:
            ray.shutdown()


def sweep(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the sweep; returns ``{"rows", "grid_points", "files", "failed", ...}`` (also written as JSON)."""
    args = build_parser().parse_args(argv)
    settings, grid, sweep_dir = _settings(args)
    name, env_id, env_kwargs = sweep_dir.name, settings["env"], settings["env_kwargs"]
    result_grid, wall = _fit(args, settings, grid, sweep_dir)

    rows = _rows(result_grid, list(grid))
    aggs = aggregate(rows)
    rank = {a["grid_point"]: i for i, a in enumerate(aggs)}
    rows.sort(key=lambda r: (rank[r["grid_point"]], r["seed"]))  # the table's order: best grid point first
    failed = sum(r["status"] != "ok" for r in rows)
    n_trials = len(rows)
    table = format_table(rows, aggs)
    command = "python -m agents.sweep " + " ".join(sys.argv[1:] if argv is None else argv)
    scene = json.dumps(env_kwargs) if env_kwargs else "(default scene)"
    what = f"recipe `{settings['recipe']}` (`{env_id}` {scene})" if settings["recipe"] else f"`{env_id}` {scene}"
    evaluated = (f"{args.episodes} deterministic episodes on the {settings['eval_split']} scenes" if settings["eval_split"]
                 else f"{args.episodes} deterministic episodes")
    header = (f"Sweep `{name}`: PPO on {what}, {n_trials} trials ({len(args.seeds)} seeds × {len(grid_points(grid))} "
              f"grid points), final model evaluated on {evaluated} (seeds {args.eval_seed}…"
              f"{args.eval_seed + args.episodes - 1}); drape score per trial: mean ± std over episodes; bold rows: "
              f"mean ± std over seeds of the trial means. Sweep wall time {wall:.0f} s.")
    files = {k.split(".")[1]: sweep_dir / k for k in RESULT_FILES}
    sweep_dir.mkdir(parents=True, exist_ok=True)
    files["md"].write_text(f"{header}\n\n{table}\n\nCommand: `{command}`\n")
    _write_csv(rows, list(grid), files["csv"])
    plot(rows, aggs, files["png"], f"{name}: {settings['recipe'] or env_id} {json.dumps(env_kwargs) if env_kwargs else ''}")
    out = {"name": name, "command": command, "settings": settings, "seeds": args.seeds, "grid": grid,
           "wall_time_s": round(wall, 1), "failed": failed, "rows": rows, "grid_points": aggs,
           "files": {k: str(v) for k, v in files.items()}}
    files["json"].write_text(json.dumps(out, indent=2))

    print(f"\n{table}\n")
    for k, path in files.items():
        print(f"{k:>4}: {path}")
    if failed:
        print(f"error: {failed} of {n_trials} trials failed (marked FAILED above; logs in their trial "
              f"directories under {sweep_dir})", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(sweep, argv, failed=lambda out: bool(out["failed"]))


if __name__ == "__main__":
    sys.exit(main())
