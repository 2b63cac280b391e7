"""Train RLlib PPO (new API stack) on a named recipe (default: v2's benchmark) or an env id, locally or on a Ray cluster.

Hyperparameters come from ``agents/hyperparams/rllib_ppo.yml``: an entry keyed by an env id (``--env``)
or a named recipe (``--recipe``; with neither flag, :data:`DEFAULT_RECIPE`, the same task and protocol
as ``agents.train_ppo`` with no flags). ``training`` → ``PPOConfig.training``, ``model`` →
``DefaultModelConfig``; ``--params`` overrides ``training`` keys. A recipe also names its env and env
keywords, the final evaluation's env overrides (``eval_env_kwargs``), the scene set of the held-out
table written at the end (``heldout``) and its env-step budget (``total_timesteps``).
Sampling runs on ``--num-env-runners`` Ray actors with ``--envs-per-runner`` envs each; for
ClothDrag the envs of a runner are one native batched vector env (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``: one simulator call steps them all). The learner runs in
the driver. Each run directory holds::

    checkpoint/   the latest Algorithm checkpoint (every --checkpoint-freq iterations and at the end)
    args.json     command line, resolved settings, versions
    progress.csv  one row per iteration: env steps, wall time, episode return, drape score, tear rate
    train_stats.json, eval.json, eval.md   wall time, env-steps/s; the evaluation table
    heldout.json, heldout.md               with a recipe's ``heldout``: every scene of that set

After training, the final policy (deterministic: the mean action) plays ``--eval-episodes`` seeded
episodes next to the random and scripted baselines, the same table as ``agents/evaluate.py`` (on the
recipe's evaluation scenes), then, with ``heldout``, one episode per scene of the held-out set.

Examples::

    python -m agents.train_rllib --run-name rllib_v2                             # v2's benchmark, 2 M env-steps
    python -m agents.train_rllib --time-limit 10 --run-name rllib_local          # the same, 10 min
    python -m agents.train_rllib --restore runs/rllib_local --iterations 20      # continue training
    python -m agents.train_rllib --evaluate runs/rllib_local --eval-episodes 20  # table only
    python -m agents.train_rllib --address auto --num-env-runners 16 --envs-per-runner 8 --ship-code

On a cluster (``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the others),
every node needs the dependencies (``pip install "cloth-env[train,ray]"``). ``agents`` (not an installed
package) always travels with the job; ``--ship-code`` sends this checkout's ``cloth_env`` too, instead
of the version installed on the nodes. Ray starts its workers at nice 15: on a shared machine they
yield to every normal-priority process.
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/train_rllib.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from agents import common, evaluate

DEFAULT_CONF = common.AGENTS_DIR / "hyperparams" / "rllib_ppo.yml"
# What the script trains with no --env and no --recipe: the entry of the same name as train_ppo's default.
DEFAULT_RECIPE = common.TRAIN_RECIPE
# Keys of an entry that configure the run, not PPO (a recipe's; an entry keyed by an env id has none).
RECIPE_KEYS = ("env", "env_kwargs", "eval_env_kwargs", "heldout", "total_timesteps")
HELDOUT_SPLITS = ("train", "validation", "test")
CHECKPOINT_DIR = "checkpoint"
PROGRESS_FILE = "progress.csv"
VECTORIZE = {"auto": None, "native": "vector_entry_point", "sync": "sync", "async": "async"}
# Cloth metrics averaged over the episodes that ended in an iteration (logged by log_cloth_metrics).
EPISODE_METRICS = ("drape_score", "is_success", "torn")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.train_rllib", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env", default=None,
                   help="registered Gymnasium env id, trained with its entry of --conf (default: the recipe's)")
    p.add_argument("--recipe", default=None, metavar="NAME",
                   help=f"named entry of --conf: env, env_kwargs, eval_env_kwargs, heldout, total_timesteps "
                        f"and hyperparameters (default with no --env: {DEFAULT_RECIPE})")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env constructor arguments: a JSON object or key=value pairs, e.g. rows=6 cols=6")
    p.add_argument("--params", nargs="+", default=None, metavar="KW",
                   help="override PPOConfig.training() entries, key=value (e.g. lr=1e-3 num_epochs=5)")
    p.add_argument("--conf", default=str(DEFAULT_CONF), help="hyperparameter yml")
    p.add_argument("--seed", type=int, default=0, help="seed of RLlib (torch, env runners' envs)")
    p.add_argument("--num-env-runners", type=int, default=2, help="sampling actors (0: sample in the driver)")
    p.add_argument("--envs-per-runner", type=int, default=4, help="envs stepped together by each runner")
    p.add_argument("--vectorize", choices=sorted(VECTORIZE), default="auto",
                   help="how a runner steps its envs: native batched env (auto when the env has one), "
                        "Gymnasium sync or async vector env")
    p.add_argument("--iterations", type=int, default=None, help="stop after this many training iterations")
    p.add_argument("--total-timesteps", type=int, default=None,
                   help="stop after this many env steps (default: the recipe's total_timesteps)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MIN",
                   help="stop after the first iteration that ends past this wall time (minutes)")
    p.add_argument("--checkpoint-freq", type=int, default=10, help="save the checkpoint every N iterations")
    p.add_argument("--log-dir", default="runs", help="parent directory of the run directories")
    p.add_argument("--run-name", default=None, help="run directory name (default: env, seed and time)")
    p.add_argument("--restore", default=None, metavar="RUN", help="continue training a run of this script")
    p.add_argument("--evaluate", default=None, metavar="RUN", help="only evaluate a run of this script")
    p.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes per policy (0: none)")
    p.add_argument("--eval-seed", type=int, default=1000, help="seed of the first evaluation episode")
    p.add_argument("--baselines", nargs="*", default=["random", "scripted"], metavar="NAME",
                   help=f"baselines evaluated on the same seeds, of {list(evaluate.BASELINES)} (flag alone: none)")
    p.add_argument("--reuse", default=None, metavar="JSON",
                   help="take the baselines from an earlier agents.evaluate --json output (same env and seeds)")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join ('auto', or HEAD:6379); default: start a local instance")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="logical CPUs of a local instance (default: enough for the driver and the runners)")
    p.add_argument("--ship-code", action="store_true",
                   help="send this checkout's cloth_env to the workers (runtime_env py_modules) instead of "
                        "using the one installed on every node")
    p.add_argument("--no-progress-bar", action="store_true", help="print one line per iteration instead")
    return p


def _check_int(name: str, value: int | None, minimum: int) -> None:
    if value is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")


def _ray_env_id(env_id: str) -> str:
    # "pkg:Env-v0" makes gym.make import pkg in every Ray worker process, so the id is registered there.
    return f"cloth_env:{env_id}" if ":" not in env_id and common.is_cloth_env(env_id) else env_id


# -- configuration -----------------------------------------------------------------------------------
def load_recipe(name: str, path: str | os.PathLike, params: list[str] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(run settings, entry)`` of the yml entry ``name`` (an env id or a recipe): the
    :data:`RECIPE_KEYS` it sets, checked, and its ``{"training": {...}, "model": {...}}`` with
    ``--params`` applied."""
    entry = common.load_hyperparams(name, path)
    where = f"{path}:{name.split(':')[-1]}"
    run = {k: entry.pop(k) for k in RECIPE_KEYS if k in entry}
    unknown = sorted(set(entry) - {"training", "model"})
    if unknown:
        raise ValueError(f"{where}: only 'training', 'model' and the recipe keys {list(RECIPE_KEYS)} are read, "
                         f"got {unknown}")
    if "env" in run and not (isinstance(run["env"], str) and run["env"]):
        raise ValueError(f"{where}: env must be an env id, got {run['env']!r}")
    for key in ("env_kwargs", "eval_env_kwargs"):
        if not isinstance(run.setdefault(key, {}), dict):
            raise ValueError(f"{where}: {key} must be a mapping of env keywords, got {run[key]!r}")
    if run.get("heldout", "none") not in ("none", *HELDOUT_SPLITS):
        raise ValueError(f"{where}: heldout must be one of {['none', *HELDOUT_SPLITS]}, got {run['heldout']!r}")
    budget = run.get("total_timesteps")
    if budget is not None and not (isinstance(budget, (int, float)) and budget >= 1 and budget == int(budget)):
        raise ValueError(f"{where}: total_timesteps must be a whole number >= 1, got {budget!r}")
    run["total_timesteps"] = None if budget is None else int(budget)
    entry = {"training": dict(entry.get("training") or {}), "model": dict(entry.get("model") or {})}
    entry["training"].update(common.parse_kwargs(params, "--params"))
    return run, entry


def load_entry(env_id: str, path: str | os.PathLike, params: list[str] | None) -> dict[str, Any]:
    """The yml entry for ``env_id`` (``{"training": {...}, "model": {...}}``) with ``--params`` applied."""
    return load_recipe(env_id, path, params)[1]


def vectorize_mode(env_id: str, choice: str) -> str:
    if choice != "auto":
        return VECTORIZE[choice]
    spec = common.env_spec(env_id)
    return "vector_entry_point" if spec.vector_entry_point is not None else "sync"


def build_config(settings: dict[str, Any]):
    """PPOConfig (new API stack) from the run settings written to args.json."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    entry, r = settings["hyperparams"], settings["runners"]
    model = dict(entry["model"])
    log_std_init = model.pop("log_std_init", None)
    if log_std_init is not None and not model.get("free_log_std"):
        raise ValueError("model section: log_std_init needs free_log_std: true (a state-independent log std)")
    try:
        model_config = DefaultModelConfig(**model)
    except TypeError as e:
        raise ValueError(f"model section: {e}") from None
    config = (
        PPOConfig()
        .environment(settings["env"], env_config=settings["env_kwargs"])
        .env_runners(num_env_runners=r["num_env_runners"], num_envs_per_env_runner=r["envs_per_runner"],
                     gym_env_vectorize_mode=gym.VectorizeMode(r["vectorize"]))
        .rl_module(model_config=model_config)
        .callbacks(on_episode_end=log_cloth_metrics,
                   on_algorithm_init=None if log_std_init is None else set_log_std(float(log_std_init)))
        .debugging(seed=settings["seed"])
    )
    try:
        config = config.training(**entry["training"])
    except TypeError as e:
        raise ValueError(f"training section / --params: {e}") from None
    return config


def log_cloth_metrics(*, episode, metrics_logger=None, **kwargs) -> None:
    """``on_episode_end`` callback: the cloth task's last-step info (averaged over an iteration)."""
    info = episode.get_infos(-1)
    if metrics_logger is None or not isinstance(info, dict) or "drape_score" not in info:
        return
    values = {"drape_score": float(info["drape_score"]), "is_success": float(bool(info["is_success"])),
              "torn": float(info["torn_total"] > 0)}
    for k, v in values.items():
        metrics_logger.log_value(k, v, reduce="mean")


def set_log_std(value: float):
    """``on_algorithm_init`` callback: start the policy's free log std at ``value`` (SB3's
    ``log_std_init``; RLlib starts it at 0, an action std of 1), then send the weights to the runners."""
    def on_algorithm_init(*, algorithm, **kwargs) -> None:
        import torch

        def start(learner) -> None:
            for module in learner.module.values():
                names = [n for n, _ in module.named_parameters() if n.split(".")[-1] == "log_std"]
                if not names:
                    raise ValueError("log_std_init: the RLModule has no free log std parameter")
                with torch.no_grad():
                    for n in names:
                        module.get_parameter(n).fill_(value)

        algorithm.learner_group.foreach_learner(start)
        algorithm.env_runner_group.sync_weights(from_worker_or_learner_group=algorithm.learner_group,
                                                inference_only=True, timeout_seconds=60.0)

    return on_algorithm_init


# -- Ray ------------------------------------------------------------------------------------------------
def init_ray(args, num_env_runners: int) -> None:
    import ray

    runtime_env = common.ray_runtime_env(args.ship_code, OMP_NUM_THREADS="1")
    if args.address:
        ray.init(address=args.address, runtime_env=runtime_env, log_to_driver=False)
    else:
        # A fresh instance even if another user's cluster runs here. Logical CPUs: the driver (learner)
        # and every runner ask for one; oversubscribing the cores is fine.
        num_cpus = args.num_cpus or max(os.cpu_count() or 1, num_env_runners + 1)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, runtime_env=runtime_env,
                 log_to_driver=False)


# -- evaluation ---------------------------------------------------------------------------------------
def module_policy(checkpoint: Path) -> evaluate.Policy:
    """``obs → action`` of the trained RLModule: the mean of the action distribution (deterministic)."""
    import torch
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE, DEFAULT_MODULE_ID
    from ray.rllib.core.rl_module.rl_module import RLModule

    path = checkpoint / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / DEFAULT_MODULE_ID
    if not path.is_dir():
        raise ValueError(f"{str(checkpoint)!r} is not an RLlib PPO checkpoint (no {path.relative_to(checkpoint)})")
    module = RLModule.from_checkpoint(str(path.resolve()))  # Ray reads a relative path as a URI
    dist_cls = module.get_inference_action_dist_cls()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs[None], dtype=torch.float32)})
        dist = dist_cls.from_logits(out["action_dist_inputs"]).to_deterministic()
        return dist.sample()[0].numpy()

    return act


def _play(run: Path, env_kwargs: dict[str, Any], seeds: list[int], variations: list[int] | None,
          baselines: list[str], reused: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """``(results, table)``: the run's checkpoint and the baselines on the same episodes (the baselines
    play without the run's residual actions, as in ``agents/evaluate.py``)."""
    env_id = common.read_run_args(run)["env"]
    policy = module_policy(run / CHECKPOINT_DIR)
    results = {"env": env_id, "env_kwargs": env_kwargs, "seeds": seeds, "policies": {}}
    if variations is not None:
        results["variations"] = variations
    env = gym.make(env_id, **env_kwargs)
    eps = evaluate.run_episodes(env, lambda e, s: policy, seeds, variations)
    results["policies"][f"RLlib PPO {run.name}"] = {"summary": evaluate.summarize_episodes(eps), "episodes": eps}
    env.close()
    benv = gym.make(env_id, **evaluate.baseline_kwargs(env_kwargs))
    for label, make in evaluate.baseline_policies(baselines).items():
        if label in reused:
            results["policies"][label] = reused[label]
        else:
            b = evaluate.run_episodes(benv, make, seeds, variations)
            results["policies"][label] = {"summary": evaluate.summarize_episodes(b), "episodes": b}
    benv.close()
    return results, evaluate.format_table([(k, v["summary"]) for k, v in results["policies"].items()])


def evaluate_run(run: Path, episodes: int, seed: int, baselines: list[str], reuse: str | None = None) -> dict:
    """The evaluation table of a run's checkpoint next to the baselines, on the run's env with its
    ``eval_env_kwargs``; written to eval.json / eval.md."""
    settings = common.read_run_args(run)
    env_id = settings["env"]
    env_kwargs = {**settings["env_kwargs"], **settings.get("eval_env_kwargs", {})}
    seeds = [seed + i for i in range(episodes)]
    reused = {}
    if reuse:
        old = json.loads(Path(reuse).read_text())
        if (old["env"].split(":")[-1], old["env_kwargs"], old["seeds"]) != (env_id.split(":")[-1], env_kwargs, seeds):
            raise ValueError(f"--reuse {reuse}: measured on {old['env']} {old['env_kwargs']} with other seeds")
        reused = {k: v for k, v in old["policies"].items() if not k.startswith("PPO")}
    results, table = _play(run, env_kwargs, seeds, None, baselines, reused)
    (run / "eval.json").write_text(json.dumps(results, indent=2))
    (run / "eval.md").write_text(f"Env `{env_id}` {json.dumps(env_kwargs) if env_kwargs else '(default scene)'}, "
                                 f"{episodes} episodes per policy on seeds {seeds[0]}…{seeds[-1]}, "
                                 f"deterministic actions.\n\n{table}\n")
    print(table)
    return results


def heldout_run(run: Path, split: str, seed: int, baselines: list[str]) -> dict:
    """Every scene of the variation set ``split`` once (episode i: scene i, seed ``seed + i``, as
    ``agents.evaluate --variations``), the checkpoint next to the baselines; written to heldout.json / .md."""
    settings = common.read_run_args(run)
    env_kwargs = {**settings["env_kwargs"], "variations": split}
    env = gym.make(settings["env"], **env_kwargs)
    n = len(env.unwrapped.variations)
    env.close()
    seeds = [seed + i for i in range(n)]
    results, table = _play(run, env_kwargs, seeds, list(range(n)), baselines, {})
    (run / "heldout.json").write_text(json.dumps(results, indent=2))
    (run / "heldout.md").write_text(f"Env `{settings['env']}` {json.dumps(env_kwargs)}: the {n} {split} scenes, "
                                    f"one episode each on seeds {seeds[0]}…{seeds[-1]}, deterministic actions."
                                    f"\n\n{table}\n")
    print(f"held-out ({split} scenes):\n{table}")
    return results


# -- training -----------------------------------------------------------------------------------------
def _versions() -> dict[str, str]:
    import ray
    import torch

    return {"python": platform.python_version(), "ray": ray.__version__, "torch": torch.__version__,
            "gymnasium": gym.__version__, "numpy": np.__version__}


def _setup_run(args) -> tuple[Path, dict[str, Any]]:
    if args.restore:
        run = common.resolve_run(args.restore)
        settings = common.read_run_args(run)
        if args.env_kwargs or args.params:
            raise ValueError("--env-kwargs/--params cannot change when restoring (the policy was trained on them)")
        if not (run / CHECKPOINT_DIR).is_dir():
            raise ValueError(f"run {str(run)!r} has no {CHECKPOINT_DIR}/ to restore")
        settings["runners"].update(num_env_runners=args.num_env_runners, envs_per_runner=args.envs_per_runner)
        settings["total_timesteps"] = args.total_timesteps or settings.get("total_timesteps")
        return run, settings
    name = args.recipe or (None if args.env else DEFAULT_RECIPE)
    if args.env:
        common.env_spec(_ray_env_id(args.env))  # unknown ids fail here, not inside a Ray actor
    recipe, entry = load_recipe(name or _ray_env_id(args.env), args.conf, args.params)
    if not (args.env or recipe.get("env")):
        raise ValueError(f"--recipe {name}: the entry names no env; give --env")
    env_id = _ray_env_id(args.env or recipe["env"])
    common.env_spec(env_id)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    run = Path(args.log_dir) / (args.run_name or f"rllib_{name or env_id.split(':')[-1]}_s{args.seed}_{stamp}")
    if (run / common.ARGS_FILE).exists():
        raise ValueError(f"run directory {str(run)!r} already exists; pick another --run-name or --restore it")
    runners = {"num_env_runners": args.num_env_runners, "envs_per_runner": args.envs_per_runner,
               "vectorize": vectorize_mode(env_id, args.vectorize)}
    settings = {"env": env_id, "env_kwargs": {**recipe["env_kwargs"], **common.parse_kwargs(args.env_kwargs)},
                "eval_env_kwargs": recipe["eval_env_kwargs"], "heldout": recipe.get("heldout", "none"),
                "total_timesteps": args.total_timesteps or recipe["total_timesteps"], "recipe": name,
                "hyperparams": entry, "seed": args.seed, "runners": runners, "algorithm": "rllib_ppo"}
    return run, settings


def _row(result: dict, wall: float) -> dict[str, Any]:
    runners = result.get("env_runners", {})
    row = {"iteration": result["training_iteration"],
           "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
           "wall_time_s": round(wall, 2),
           "episode_return_mean": runners.get("episode_return_mean", math.nan)}
    for k in EPISODE_METRICS:
        row[k] = runners.get(k, math.nan)
    return row


def _save_checkpoint(algo, run: Path) -> None:
    # Write next to the old one, then swap: an interrupted save never leaves a broken checkpoint.
    import shutil

    tmp, final, old = run / (CHECKPOINT_DIR + ".tmp"), run / CHECKPOINT_DIR, run / (CHECKPOINT_DIR + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save_to_path(str(tmp.resolve()))
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def train(args) -> Path:
    run, settings = _setup_run(args)
    if not (args.iterations or settings["total_timesteps"] or args.time_limit):
        raise ValueError("give a stopping rule: --iterations, --total-timesteps or --time-limit (an entry "
                         "keyed by an env id has no total_timesteps)")
    r = settings["runners"]
    init_ray(args, r["num_env_runners"])
    import ray

    try:
        algo = build_config(settings).build_algo()
        previous = []
        if args.restore:
            algo.restore_from_path(str((run / CHECKPOINT_DIR).resolve()))
            with open(run / PROGRESS_FILE) as f:
                previous = list(csv.DictReader(f))
        run.mkdir(parents=True, exist_ok=True)
        with open(run / common.ARGS_FILE, "w") as f:
            json.dump({**settings, "argv": sys.argv, "versions": _versions(), "flags": vars(args),
                       "address": args.address}, f, indent=2)
        with open(run / "config.yml", "w") as f:
            yaml.safe_dump({settings["env"].split(":")[-1]: settings["hyperparams"]}, f, sort_keys=True)
        print(f"training RLlib PPO on {settings['env']} {settings['env_kwargs'] or ''}: "
              f"{r['num_env_runners']} env runners × {r['envs_per_runner']} envs ({r['vectorize']}) → {run}")
        rows = _train_loop(algo, run, args, previous, settings["total_timesteps"])
        _save_checkpoint(algo, run)
        algo.stop()
    finally:
        ray.shutdown()
    done = rows[-1] if rows else None
    if done is not None:
        prev_steps = int(previous[-1]["env_steps"]) if previous else 0
        prev_wall = float(previous[-1]["wall_time_s"]) if previous else 0.0
        session_steps, session_wall = done["env_steps"] - prev_steps, done["wall_time_s"] - prev_wall
        stats = {"iterations": done["iteration"], "timesteps": done["env_steps"], "session_timesteps": session_steps,
                 "session_wall_time_s": round(session_wall, 1),
                 "env_steps_per_s": round(session_steps / session_wall, 1) if session_wall > 0 else None,
                 **r, "address": args.address, "cpu_count": os.cpu_count(),
                 "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        (run / common.STATS_FILE).write_text(json.dumps(stats, indent=2))
        print(f"done: {done['env_steps']} env steps, {done['iteration']} iterations; this session "
              f"{session_steps} steps in {session_wall:.0f} s ({stats['env_steps_per_s']} env-steps/s); run in {run}")
    return run


def _train_loop(algo, run: Path, args, previous: list[dict], budget: int | None) -> list[dict]:
    from tqdm.auto import tqdm

    start_iter = len(previous)
    wall0 = float(previous[-1]["wall_time_s"]) if previous else 0.0
    t0 = time.perf_counter()
    fields = ["iteration", "env_steps", "wall_time_s", "episode_return_mean", *EPISODE_METRICS]
    new_file = not previous
    rows: list[dict] = []
    bar = None if args.no_progress_bar else tqdm(total=budget, unit="step", desc="RLlib PPO")
    with open(run / PROGRESS_FILE, "w" if new_file else "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        if new_file:
            writer.writeheader()
        while True:
            row = _row(algo.train(), wall0 + time.perf_counter() - t0)
            rows.append(row)
            writer.writerow(row)
            f.flush()
            msg = (f"iter {row['iteration']:4d}  {row['env_steps']:8d} steps  return {row['episode_return_mean']:7.2f}  "
                   f"drape {row['drape_score']:.3f}  torn {row['torn']:.2f}")
            if bar is None:
                print(msg, flush=True)
            else:
                bar.update(row["env_steps"] - (bar.n or 0))
                bar.set_postfix_str(msg.split("steps  ")[1])
            if args.checkpoint_freq and (row["iteration"] - start_iter) % args.checkpoint_freq == 0:
                _save_checkpoint(algo, run)
            if ((args.iterations and row["iteration"] - start_iter >= args.iterations)
                    or (budget and row["env_steps"] >= budget)
                    or (args.time_limit and time.perf_counter() - t0 >= 60.0 * args.time_limit)):
                break
    if bar is not None:
        bar.close()
    return rows


def run_script(argv: list[str] | None = None) -> Path:
    args = build_parser().parse_args(argv)
    _check_int("--num-env-runners", args.num_env_runners, 0)
    _check_int("--envs-per-runner", args.envs_per_runner, 1)
    _check_int("--iterations", args.iterations, 1)
    _check_int("--total-timesteps", args.total_timesteps, 1)
    _check_int("--checkpoint-freq", args.checkpoint_freq, 0)
    _check_int("--eval-episodes", args.eval_episodes, 0)
    _check_int("--num-cpus", args.num_cpus, 1)
    if args.time_limit is not None and not args.time_limit > 0:
        raise ValueError(f"--time-limit must be > 0 minutes, got {args.time_limit}")
    if args.restore and args.evaluate:
        raise ValueError("give --restore or --evaluate, not both")
    if args.evaluate:
        run = common.resolve_run(args.evaluate)
    else:
        run = train(args)
    if args.eval_episodes:
        evaluate_run(run, args.eval_episodes, args.eval_seed, args.baselines, args.reuse)
    heldout = common.read_run_args(run).get("heldout", "none")
    if heldout != "none" and not args.evaluate:  # the held-out table of the final policy, once
        heldout_run(run, heldout, args.eval_seed, args.baselines)
    return run


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(run_script, argv)


if __name__ == "__main__":
    sys.exit(main())
