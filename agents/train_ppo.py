"""Train Stable-Baselines3 PPO on ClothDrag-v1 (default), ClothDrag-v0 or any registered env id.

Hyperparameters come from ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo format, keyed by env id);
command-line flags override them. Each run directory holds::

    model.zip  vecnormalize.pkl  best_model.zip  evaluations.npz  checkpoints/  tb/  monitor/
    args.json (command line, resolved settings, versions)  config.yml (the zoo entry used)
    train_stats.json (wall time, env-steps/s)

Examples::

    python -m agents.train_ppo                      # ClothDrag-v1, its ppo.yml entry: 1 M steps
    python -m agents.train_ppo --env ClothDrag-v0 --total-timesteps 200000 --run-name quickstart
    python -m agents.train_ppo --env-kwargs rows=6 cols=6 --total-timesteps 2000 --n-envs 2
    python -m agents.train_ppo --resume runs/quickstart --total-timesteps 400000
    # pixels: depth images, CnnPolicy, 2 stacked frames (agents/hyperparams/ppo_pixels.yml, docs/training.md)
    python -m agents.train_ppo --env ClothDrag-v1 --conf agents/hyperparams/ppo_pixels.yml \
        --env-kwargs obs_mode=depth 'image_size=[64,64]' --time-limit 30
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/train_ppo.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import json
import os
import pickle
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecNormalize

from agents import common


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.train_ppo", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env", default=common.TRAIN_ENV_ID, help="registered Gymnasium env id")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO and of the env workers")
    p.add_argument("--total-timesteps", type=int, default=None,
                   help="env steps to train (default: n_timesteps of the hyperparameter entry); "
                        "with --resume, the total including the steps already done")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: from the yml)")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help='env constructor arguments: a JSON object or key=value pairs, e.g. rows=6 cols=6')
    p.add_argument("--params", nargs="+", default=None, metavar="KW",
                   help="override hyperparameter entries, key=value (e.g. n_steps=256 learning_rate=lin_1e-3)")
    p.add_argument("--conf", default=str(common.DEFAULT_HYPERPARAMS), help="hyperparameter yml")
    p.add_argument("--vec", choices=["auto", *sorted(common.VEC_BACKENDS)], default="auto",
                   help="vector-env backend of the training envs (auto: native for ClothDrag ids, else subproc)")
    p.add_argument("--log-dir", default="runs", help="parent directory of the run directories")
    p.add_argument("--run-name", default=None, help="run directory name (default: <env>_s<seed>_<time>)")
    p.add_argument("--resume", default=None, metavar="PATH",
                   help="continue a run: its directory (final model, else latest checkpoint) or a model .zip")
    p.add_argument("--init-from", default=None, metavar="PATH",
                   help="start a new run from a trained run's policy and observation statistics (its final "
                        "model; like rl-zoo's --trained-agent): fine-tune it with other env kwargs, e.g. "
                        "another reward, and other hyperparameters; the observations must match")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="env steps between evaluations (default: total/20); 0 disables evaluation")
    p.add_argument("--eval-env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env keyword overrides of the evaluation env, e.g. variations=test (held-out scenes)")
    p.add_argument("--eval-train", action="store_true",
                   help="also evaluate on the training env's settings (train_eval/evaluations.npz): the train "
                        "curve next to the held-out one")
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="episodes per evaluation (default 10; when resuming, the run's value)")
    p.add_argument("--save-freq", type=int, default=None,
                   help="env steps between checkpoints (default: total/10); 0 disables checkpoints")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="stop training (and save) after this many minutes of wall time")
    p.add_argument("--schedule-progress", choices=("steps", "budget"), default="steps",
                   help="what the hyperparameter schedules (lin_<x>) count: steps (SB3's progress, "
                        "num_timesteps / total) or budget (whichever of --total-timesteps and --time-limit "
                        "runs out first, so lin_<x> reaches 0 at the time limit on a machine of any speed)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (1 leaves the cores to the env workers)")
    p.add_argument("--update-threads", type=int, default=None,
                   help="torch CPU threads during PPO's updates, when the envs are idle (default: "
                        "--torch-threads); the rollouts keep --torch-threads")
    p.add_argument("--device", default="cpu", help="torch device")
    p.add_argument("--no-progress-bar", action="store_true", help="disable SB3's progress bar")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    return p


def _positive(name: str, value: int | None, minimum: int = 1) -> None:
    if value is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")


class PhaseTimer(BaseCallback):
    """Wall time spent collecting rollouts; the rest of ``learn`` is the PPO update."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout, self._t = 0.0, 0.0

    def _on_rollout_start(self) -> None:
        self._t = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout += time.perf_counter() - self._t

    def _on_step(self) -> bool:
        return True


class PhaseThreads(BaseCallback):
    """torch threads per phase: ``rollout`` while the envs step (they need the cores), ``update``
    during PPO's gradient epochs (the envs are idle then)."""

    def __init__(self, rollout: int, update: int) -> None:
        super().__init__()
        self.threads = {"rollout": rollout, "update": update}

    def _on_rollout_start(self) -> None:
        import torch

        torch.set_num_threads(self.threads["rollout"])

    def _on_rollout_end(self) -> None:  # SB3 calls PPO.train() right after this
        import torch

        torch.set_num_threads(self.threads["update"])

    def _on_step(self) -> bool:
        return True


class InfoEvalCallback(EvalCallback):
    """``EvalCallback`` that also records final-step info values (drape score, springs torn) of each
    evaluation episode into ``evaluations.npz`` and TensorBoard; a resumed run keeps its old curve."""

    def __init__(self, *args, info_keys: tuple[str, ...] = (), previous: Path | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.info_keys = tuple(k for k in info_keys if k != "is_success")  # the parent logs success
        self.info_buffer: dict[str, list[float]] = {k: [] for k in self.info_keys}
        self.evaluations_info: dict[str, list[list[float]]] = {k: [] for k in self.info_keys}
        if previous is not None and previous.is_file():
            with np.load(previous) as old:
                self.evaluations_timesteps = old["timesteps"].tolist()
                self.evaluations_results = old["results"].tolist()
                self.evaluations_length = old["ep_lengths"].tolist()
                if "successes" in old:
                    self.evaluations_successes = old["successes"].tolist()
                for k in self.info_keys:
                    if k in old:
                        self.evaluations_info[k] = old[k].tolist()

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            for k in self.info_keys:
                if k in locals_["info"]:
                    self.info_buffer[k].append(float(locals_["info"][k]))

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self.info_buffer = {k: [] for k in self.info_keys}
        keep_going = super()._on_step()
        if evaluating:
            for k, vals in self.info_buffer.items():
                if vals:
                    self.evaluations_info[k].append(vals)
                    self.logger.record(f"eval/mean_{k}", float(np.mean(vals)))
            if self.log_path is not None:
                extra = {k: v for k, v in self.evaluations_info.items() if v}
                if self.evaluations_successes:
                    extra["successes"] = self.evaluations_successes
                np.savez(self.log_path, timesteps=self.evaluations_timesteps, results=self.evaluations_results,
                         ep_lengths=self.evaluations_length, **extra)
        return keep_going


class WallTimeLimit(BaseCallback):
    """Stops training after ``minutes`` of wall time (a budget per seed on a shared machine)."""

    def __init__(self, minutes: float):
        super().__init__()
        self.seconds, self.start = 60.0 * minutes, time.perf_counter()
        self.reached = False

    def _on_step(self) -> bool:
        self.reached = time.perf_counter() - self.start > self.seconds
        return not self.reached


class BudgetPPO(PPO):
    """PPO whose schedules progress with the wall-time budget too (``--schedule-progress budget``).

    SB3 advances ``_current_progress_remaining`` by steps only; a time-limited run on a shared
    machine then stops with its ``lin_`` learning rate still high. Here the progress is the larger
    of the step fraction and the elapsed fraction of ``budget_s``. A plain ``PPO`` loads the saved
    model (the budget is not saved)."""

    budget_s: float | None = None
    budget_start: float = 0.0

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "budget_s", "budget_start"]

    def start_budget(self, seconds: float) -> None:
        self.budget_s, self.budget_start = seconds, time.perf_counter()

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        super()._update_current_progress_remaining(num_timesteps, total_timesteps)
        if self.budget_s is not None:
            left = 1.0 - (time.perf_counter() - self.budget_start) / self.budget_s
            self._current_progress_remaining = max(0.0, min(self._current_progress_remaining, left))


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import cloth_env

    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__,
            "cloth_env": getattr(cloth_env, "__version__", "unknown"), "numpy": np.__version__}


def _setup_run(args) -> tuple[Path, dict[str, Any], Path | None, Path | None]:
    """Run directory, settings (from yml / resumed run / flags), model and stats to resume from."""
    resume_model = resume_stats = None
    if args.resume:
        resume_model, resume_stats = common.model_and_stats(args.resume, "final")
        run = common.resolve_run(args.resume)
        old = common.read_run_args(run)
        env_id, entry = old["env"], dict(old["hyperparams"])
        env_kwargs = dict(old["env_kwargs"])
        if args.env_kwargs:
            raise ValueError("--env-kwargs cannot change when resuming (the policy was trained on the old env)")
    else:
        env_id = args.env
        entry = common.load_hyperparams(env_id, args.conf)
        env_kwargs = common.parse_kwargs(args.env_kwargs)
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        run = Path(args.log_dir) / (args.run_name or f"{env_id.split(':')[-1]}_s{args.seed}_{stamp}")
        if (run / common.ARGS_FILE).exists():
            raise ValueError(f"run directory {str(run)!r} already exists; pick another --run-name or --resume it")
    entry.update(common.parse_kwargs(args.params, "--params"))
    if args.n_envs is not None:
        entry["n_envs"] = args.n_envs
    if args.total_timesteps is not None:
        entry["n_timesteps"] = args.total_timesteps
    if args.resume and args.init_from:
        raise ValueError("--resume and --init-from exclude each other (continue a run, or start one from it)")
    if args.resume:
        before = old["flags"].get("eval_episodes") or 10
        if args.eval_episodes not in (None, before):
            raise ValueError(f"--eval-episodes must stay {before} when resuming (one table of evaluations)")
        args.eval_episodes = before
    args.eval_episodes = args.eval_episodes or 10
    settings = {"env": env_id, "env_kwargs": env_kwargs, "hyperparams": entry}
    return run, settings, resume_model, resume_stats


def _warn_single_thread() -> None:
    # agents/__init__ defaults Numba to 1 thread, right for one env per process; the native batch env
    # is one process and spreads its cloths over Numba's threads.
    import numba

    cores = os.cpu_count() or 1
    if numba.get_num_threads() < cores:
        warnings.warn(f"--vec native runs on {numba.get_num_threads()} Numba thread(s) of {cores} cores; "
                      f"set NUMBA_NUM_THREADS={cores} (before Python starts) to use them all", stacklevel=3)


def train(argv: list[str] | None = None) -> Path:
    """Run the script; returns the run directory."""
    args = build_parser().parse_args(argv)
    _positive("--n-envs", args.n_envs)
    _positive("--total-timesteps", args.total_timesteps)
    _positive("--eval-freq", args.eval_freq, 0)
    _positive("--save-freq", args.save_freq, 0)
    _positive("--eval-episodes", args.eval_episodes)  # None: default, resolved in _setup_run
    _positive("--torch-threads", args.torch_threads)
    _positive("--update-threads", args.update_threads)
    if args.schedule_progress == "budget" and (args.time_limit is None or args.resume):
        raise ValueError("--schedule-progress budget needs --time-limit (the budget) and a new run, not --resume "
                         f"(got --time-limit {args.time_limit}, --resume {args.resume})")

    import torch

    torch.set_num_threads(args.torch_threads)
    run, settings, resume_model, resume_stats = _setup_run(args)
    init_model = init_stats = None
    if args.init_from:
        init_model, init_stats = common.model_and_stats(args.init_from, "final")
        if init_stats is not None and common.split_hyperparams(settings["hyperparams"])[0]["normalize"] is None:
            raise ValueError(f"--init-from {args.init_from!r} normalised its observations; set normalize here too")
    env_id, env_kwargs, entry = settings["env"], settings["env_kwargs"], settings["hyperparams"]
    script, ppo_kwargs = common.split_hyperparams(entry)
    n_envs, total = script["n_envs"], script["n_timesteps"]
    _positive("n_envs", n_envs)
    if resume_model is not None and args.vec == "auto":  # continue on the backend the run trained on
        args.vec = common.read_run_args(run).get("vec", "auto")
    args.vec = common.resolve_vec(env_id, args.vec)
    run.mkdir(parents=True, exist_ok=True)

    venv = common.make_vec_env(env_id, n_envs, env_kwargs, vec=args.vec, monitor_dir=run / "monitor")
    if args.vec == "native":
        _warn_single_thread()
    # Same wrapper stack as the training env (native: VecMonitor outside the batch env), so
    # EvalCallback can copy the VecNormalize statistics layer by layer.
    eval_kwargs = {**env_kwargs, **common.parse_kwargs(args.eval_env_kwargs, "--eval-env-kwargs")}
    eval_vec = "native" if args.vec == "native" else "dummy"
    eval_env = common.make_vec_env(env_id, 1, eval_kwargs, vec=eval_vec)
    train_eval_env = common.make_vec_env(env_id, 1, env_kwargs, vec=eval_vec) if args.eval_train else None
    norm = script["normalize"]
    gamma = float(ppo_kwargs.get("gamma", 0.99))
    common.check_normalize(venv.observation_space, norm)
    if norm is not None:
        if resume_model is not None:
            if resume_stats is None:
                raise ValueError(f"run {str(run)!r} was trained with normalize but has no VecNormalize stats")
            venv = VecNormalize.load(str(resume_stats), venv)
            venv.training = True
        else:
            venv = VecNormalize(venv, gamma=gamma, **norm)
            if init_stats is not None:  # the observations mean the same; the reward may not: fresh stats
                with open(init_stats, "rb") as f:
                    old_norm = pickle.load(f)  # what VecNormalize.load unpickles
                if getattr(old_norm, "norm_obs", False) != venv.norm_obs:
                    raise ValueError(f"--init-from {args.init_from!r}: its norm_obs={old_norm.norm_obs} differs "
                                     f"from this run's normalize norm_obs={venv.norm_obs}")
                if venv.norm_obs:  # no observation statistics without norm_obs (e.g. images)
                    venv.obs_rms = old_norm.obs_rms
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False, gamma=gamma,
                                **{k: v for k, v in norm.items() if k != "norm_reward"})
        if train_eval_env is not None:
            train_eval_env = VecNormalize(train_eval_env, training=False, norm_reward=False, gamma=gamma,
                                          **{k: v for k, v in norm.items() if k != "norm_reward"})
    # The zoo's order: VecNormalize, then VecFrameStack (frame_stack), then VecTransposeImage (images).
    venv = common.wrap_observations(venv, script["frame_stack"])
    eval_env = common.wrap_observations(eval_env, script["frame_stack"])
    if train_eval_env is not None:
        train_eval_env = common.wrap_observations(train_eval_env, script["frame_stack"])
    eval_env.seed(args.seed + 10_000)  # evaluation episodes differ from training episodes
    if train_eval_env is not None:
        train_eval_env.seed(args.seed + 20_000)

    if resume_model is not None:
        model = PPO.load(str(resume_model), env=venv, device=args.device,
                         tensorboard_log=str(run / "tb"), verbose=args.verbose)
        remaining = max(0, total - model.num_timesteps)
    else:
        model = BudgetPPO(script["policy"], venv, seed=args.seed, device=args.device, verbose=args.verbose,
                          tensorboard_log=str(run / "tb"), **ppo_kwargs)
        if init_model is not None:
            old = PPO.load(str(init_model), device=args.device)
            if old.observation_space != model.observation_space or old.action_space != model.action_space:
                raise ValueError(f"--init-from {args.init_from!r}: its observation/action spaces "
                                 f"{old.observation_space.shape}/{old.action_space.shape} differ from this env's "
                                 f"{model.observation_space.shape}/{model.action_space.shape}")
            model.set_parameters(str(init_model), exact_match=True, device=args.device)
        remaining = total

    previous_args = common.read_run_args(run) if resume_model is not None else None
    with open(run / common.ARGS_FILE, "w") as f:
        json.dump({**settings, "seed": args.seed, "vec": args.vec, "n_envs": n_envs, "total_timesteps": total,
                   "frame_stack": script["frame_stack"],
                   "conf": args.conf, "argv": sys.argv if argv is None else ["agents.train_ppo", *argv],
                   "resumed_from": None if resume_model is None else str(resume_model),
                   "initialised_from": None if init_model is None else str(init_model),
                   "versions": _versions(), "flags": vars(args), "previous": previous_args}, f, indent=2)
    with open(run / common.CONFIG_FILE, "w") as f:
        yaml.safe_dump({env_id.split(":")[-1]: entry}, f, sort_keys=True)

    eval_freq = args.eval_freq if args.eval_freq is not None else max(total // 20, 1)
    save_freq = args.save_freq if args.save_freq is not None else max(total // 10, 1)
    callbacks = []
    if eval_freq > 0:
        callbacks.append(InfoEvalCallback(
            info_keys=common.monitor_info_keys(env_id), previous=run / common.EVAL_LOG_FILE if resume_model else None,
            eval_env=eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(eval_freq // n_envs, 1),
            log_path=str(run), best_model_save_path=str(run), deterministic=True,
            verbose=args.verbose))
        if train_eval_env is not None:
            (run / "train_eval").mkdir(exist_ok=True)
            callbacks.append(InfoEvalCallback(
                info_keys=common.monitor_info_keys(env_id),
                previous=run / "train_eval" / common.EVAL_LOG_FILE if resume_model else None,
                eval_env=train_eval_env, n_eval_episodes=args.eval_episodes,
                eval_freq=max(eval_freq // n_envs, 1), log_path=str(run / "train_eval"),
                best_model_save_path=None, deterministic=True, verbose=args.verbose))
    timer = PhaseTimer()
    callbacks.append(timer)
    if args.update_threads is not None and args.update_threads != args.torch_threads:
        callbacks.append(PhaseThreads(args.torch_threads, args.update_threads))
    if save_freq > 0:
        callbacks.append(CheckpointCallback(save_freq=max(save_freq // n_envs, 1), save_path=str(run / "checkpoints"),
                                            save_vecnormalize=True, verbose=args.verbose))

    limit = None
    if args.time_limit is not None:
        if not args.time_limit > 0:
            raise ValueError(f"--time-limit must be > 0 minutes, got {args.time_limit}")
        limit = WallTimeLimit(args.time_limit)
        callbacks.append(limit)

    if args.schedule_progress == "budget":
        model.start_budget(60.0 * args.time_limit)
    print(f"training PPO on {env_id} {env_kwargs or ''} for {remaining} steps, {n_envs} envs ({args.vec}) → {run}")
    start_steps, t0 = model.num_timesteps, time.perf_counter()
    interrupted = False
    try:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), tb_log_name="PPO",
                    reset_num_timesteps=resume_model is None, progress_bar=not args.no_progress_bar)
    except KeyboardInterrupt:  # keep what was learned; --resume continues from here
        interrupted = True
    wall = time.perf_counter() - t0
    torch.set_num_threads(args.torch_threads)  # PhaseThreads may have left the update's count
    model.save(run / common.MODEL_FILE)
    if model.get_vec_normalize_env() is not None:  # under VecFrameStack / VecTransposeImage, if any
        model.get_vec_normalize_env().save(str(run / common.VECNORM_FILE))
    steps = model.num_timesteps - start_steps
    stats = {"timesteps": int(model.num_timesteps), "session_timesteps": int(steps), "wall_time_s": round(wall, 2),
             "env_steps_per_s": round(steps / wall, 1) if wall > 0 else None, "n_envs": n_envs, "vec": args.vec,
             "interrupted": interrupted, "time_limit_reached": bool(limit and limit.reached),
             # Where the wall time goes: collecting rollouts (env steps, policy inference and the
             # evaluations, which run inside the rollout) against the PPO updates (the learner).
             "rollout_s": round(timer.rollout, 2), "update_s": round(wall - timer.rollout, 2),
             "learner_share": round((wall - timer.rollout) / wall, 3) if wall > 0 else None,
             "cpu_count": os.cpu_count(),
             "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    history = []
    if (run / common.STATS_FILE).is_file():
        with open(run / common.STATS_FILE) as f:
            history = json.load(f).get("sessions", [])
    with open(run / common.STATS_FILE, "w") as f:
        json.dump({**stats, "sessions": [*history, stats]}, f, indent=2)
    venv.close()
    eval_env.close()
    if train_eval_env is not None:
        train_eval_env.close()
    print(f"done: {model.num_timesteps} steps in {wall:.1f} s ({stats['env_steps_per_s']} env-steps/s); "
          f"run saved in {run}")
    return run


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(train, argv)


if __name__ == "__main__":
    sys.exit(main())
