"""One training run of ``python -m agents.train_ppo``, in rl-baselines3-zoo's ``ExperimentManager`` shape.

:class:`Experiment` resolves what to train, from a hyperparameter entry (keyed by an env id, or a named
recipe of ``agents/hyperparams/ppo*.yml``), or from a run being resumed, and the command line's
overrides. It checks all of it before it builds anything. Then it builds the training env, the
evaluation env and the train-evaluation env through one path, :meth:`Experiment.create_envs`: vector
env, then ``VecNormalize`` (:meth:`Experiment._maybe_normalize`), then frame stack and image transpose
(``common.wrap_observations``). It builds the model and the callbacks, learns, and saves the run
directory::

    model.zip  vecnormalize.pkl  best_model.zip  evaluations.npz  train_eval/  checkpoints/  tb/  monitor/
    args.json (command line, resolved settings, versions)  config.yml (the zoo entry used)
    train_stats.json (wall time, env-steps/s)

A recipe entry is a zoo entry plus the run keys of ``common.RECIPE_KEYS``, e.g.::

    ClothDrag-v1-residual-deadzone:
      <<: *cloth                       # the hyperparameters it shares (YAML merge key)
      env: ClothDrag-v1                # the env id
      env_kwargs: {variations: train, ...}
      eval_env_kwargs: {variations: test}
      eval_train: true                 # defaults of the flags of the same names
      time_limit: 30
      n_envs: 32                       # hyperparameters, as in any zoo entry
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import shutil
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
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from agents import common

# The values of the flags a recipe may set when neither the command line nor the recipe sets them.
# The others stay None: eval_freq and save_freq then follow the step budget (1/20 and 1/10 of it),
# time_limit and update_threads are off.
FLAG_DEFAULTS = {"eval_train": False, "eval_episodes": 10, "schedule_progress": "steps", "vec": "auto",
                 "heldout": "none", "teacher_copies": 0, "teacher_noise": 0.0, "bc_epochs": 60, "bc_weight": 0.0,
                 "bc_decay": 0.98}
SCHEDULE_PROGRESS = ("steps", "budget")
# What a resumed recipe run takes from its recipe again: its evaluation envs and cadences (the curves
# it continues) and its threads. The budget (time_limit, schedule_progress) is the resuming command's.
CLONE_DIR = "clone"  # a teacher run's behaviour clone (before PPO), a run directory of its own
RESUMED_RECIPE_KEYS = ("eval_env_kwargs", "eval_train", "eval_freq", "save_freq", "update_threads", "vec",
                       "teacher", "teacher_copies", "teacher_noise", "bc_weight", "bc_decay")


# -- callbacks and the PPO subclass ------------------------------------------------------------------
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


# -- checks ------------------------------------------------------------------------------------------
def _check_int(name: str, value: Any, minimum: int) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")


def _check_flag(name: str, key: str, value: Any) -> None:
    """A value of one of ``common.RECIPE_FLAG_KEYS`` (``name`` says where it comes from)."""
    if key in ("eval_freq", "save_freq"):
        _check_int(name, value, 0)
    elif key in ("eval_episodes", "update_threads"):
        _check_int(name, value, 1)
    elif key in ("bc_epochs", "teacher_copies"):
        _check_int(name, value, 0)
    elif key in ("bc_weight", "bc_decay", "teacher_noise"):
        hi = {"bc_decay": 1.0, "teacher_noise": 0.5}.get(key, 1e6)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= hi:
            raise ValueError(f"{name} must be a real number in [0, {hi:g}], got {value!r}")
    elif key == "teacher":
        if not (isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value))):
            raise ValueError(f"{name} must be a planner .npz path or glob, or a list of them, got {value!r}")
    elif key == "time_limit":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"{name} must be > 0 minutes, got {value!r}")
    elif key == "eval_train":
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
    elif key == "schedule_progress":
        if value not in SCHEDULE_PROGRESS:
            raise ValueError(f"{name} must be one of {list(SCHEDULE_PROGRESS)}, got {value!r}")
    elif key == "heldout":
        if value not in ("none", "train", "validation", "test"):
            raise ValueError(f"{name} must be one of ['none', 'train', 'validation', 'test'], got {value!r}")
    elif key == "vec":
        if value not in ("auto", *common.VEC_BACKENDS):
            raise ValueError(f"{name} must be one of {['auto', *sorted(common.VEC_BACKENDS)]}, got {value!r}")


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import cloth_env

    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__,
            "cloth_env": getattr(cloth_env, "__version__", "unknown"), "numpy": np.__version__}


def _warn_single_thread() -> None:
    # agents/__init__ defaults Numba to 1 thread, right for one env per process; the native batch env
    # is one process and spreads its cloths over Numba's threads.
    import numba

    cores = os.cpu_count() or 1
    if numba.get_num_threads() < cores:
        warnings.warn(f"--vec native runs on {numba.get_num_threads()} Numba thread(s) of {cores} cores; "
                      f"set NUMBA_NUM_THREADS={cores} (before Python starts) to use them all", stacklevel=3)


# -- the experiment ----------------------------------------------------------------------------------
class Experiment:
    """A training run from parsed ``train_ppo`` flags (``args``; ``argv`` is recorded in args.json).

    The constructor resolves and checks the settings and writes nothing; :meth:`run` builds the envs
    and the model, learns, saves and returns the run directory. The resolved settings are attributes:
    ``env_id``, ``env_kwargs``, ``eval_env_kwargs`` (the evaluation env's full keywords),
    ``hyperparams`` (the zoo entry after the overrides), ``script``/``ppo_kwargs``
    (``common.split_hyperparams`` of it), ``recipe`` (``None``, or the named entry's name, file and
    run settings), ``run_dir``; ``args`` is a resolved copy of the parsed flags (the namespace given
    is not changed): every flag the command line left None holds its value from the resumed run, the
    recipe or :data:`FLAG_DEFAULTS`."""

    def __init__(self, args: argparse.Namespace, argv: list[str] | None = None) -> None:
        self.argv = argv
        for flag in ("n_envs", "total_timesteps", "eval_episodes", "torch_threads", "update_threads"):
            _check_int(f"--{flag.replace('_', '-')}", getattr(args, flag), 1)
        for flag in ("eval_freq", "save_freq"):
            _check_int(f"--{flag.replace('_', '-')}", getattr(args, flag), 0)
        for key in ("time_limit", "teacher_copies", "teacher_noise", "bc_epochs", "bc_weight", "bc_decay"):
            if getattr(args, key) is not None:  # given on the command line (else a recipe's, checked below)
                _check_flag(f"--{key.replace('_', '-')}", key, getattr(args, key))
        if args.resume and args.init_from:
            raise ValueError("--resume and --init-from exclude each other (continue a run, or start one from it)")
        self.env = self.eval_env = self.train_eval_env = self.model = None
        self.args = self._resolve(args)

    # -- settings ------------------------------------------------------------------------------------
    def _resolve(self, args: argparse.Namespace) -> argparse.Namespace:
        """The resolved flags: a copy of ``args`` (which stays as parsed) with every flag the command
        line left None taken from the resumed run, the recipe or :data:`FLAG_DEFAULTS`; sets the
        resolved settings (see the class docstring) on the experiment."""
        a = argparse.Namespace(**vars(args))
        self.resume_model = self.resume_stats = self.previous_args = None
        entry, env_kwargs, run_settings, where = self._from_run(a) if a.resume else self._from_entry(a)
        if a.n_envs is not None:
            entry["n_envs"] = a.n_envs
        if a.total_timesteps is not None:
            entry["n_timesteps"] = a.total_timesteps
        self._resolve_flags(a, run_settings, where)
        # The evaluation env: the training env's keywords with the recipe's and --eval-env-kwargs' overrides.
        self.eval_overrides = {**run_settings.get("eval_env_kwargs", {}),
                               **common.parse_kwargs(a.eval_env_kwargs, "--eval-env-kwargs")}
        if "eval_env_kwargs" in run_settings:  # args.json's flags record what the evaluation env got
            a.eval_env_kwargs = [json.dumps(self.eval_overrides)]  # (agents.evaluate reads them)
        self.env_kwargs, self.eval_env_kwargs = env_kwargs, {**env_kwargs, **self.eval_overrides}
        self._resolve_model(a, entry)
        self._resolve_teacher(a)
        self.eval_freq = a.eval_freq if a.eval_freq is not None else max(self.total // 20, 1)
        self.save_freq = a.save_freq if a.save_freq is not None else max(self.total // 10, 1)
        return a

    def _from_run(self, a: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any], str]:
        """``(entry, env keywords, run settings, where)`` of the run ``--resume`` continues: its env id,
        keywords and hyperparameters (``--params`` on top), and the settings its recipe gives again
        (:data:`RESUMED_RECIPE_KEYS`: evaluation envs, cadences, threads, teacher)."""
        if a.recipe:
            raise ValueError("--recipe cannot be given with --resume: the run keeps its env and hyperparameters")
        self.resume_model, self.resume_stats = common.model_and_stats(a.resume, "final")
        self.run_dir = common.resolve_run(a.resume)
        old = self.previous_args = common.read_run_args(self.run_dir)
        if a.env_kwargs:
            raise ValueError("--env-kwargs cannot change when resuming (the policy was trained on the old env)")
        if a.env is not None and a.env != old["env"]:
            raise ValueError(f"--env {a.env!r}: run {str(self.run_dir)!r} trains {old['env']!r}, and "
                             f"--resume keeps its env")
        self.env_id, entry, env_kwargs = old["env"], dict(old["hyperparams"]), dict(old["env_kwargs"])
        self.recipe = old.get("recipe")
        from_run = {}
        if self.recipe:
            from_run = {k: v for k, v in self.recipe.get("settings", {}).items() if k in RESUMED_RECIPE_KEYS}
        self.conf = Path(a.conf or common.DEFAULT_HYPERPARAMS)
        where = f"run {str(self.run_dir)!r}"
        entry.update(common.parse_kwargs(a.params, "--params"))
        run_settings, entry = common.split_recipe(entry, where)
        if {"env", "env_kwargs"} & set(run_settings):
            raise ValueError("--params cannot change env or env_kwargs when resuming")
        return entry, env_kwargs, {**from_run, **run_settings}, where

    def _from_entry(self, a: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any], str]:
        """``(entry, env keywords, run settings, where)`` of a new run: the recipe's (no flags:
        ``common.TRAIN_RECIPE``) or the env id's entry, ``--params`` on top; names the run directory."""
        if a.recipe is None and a.env is None:  # no flags: the benchmark recipe
            a.recipe = common.TRAIN_RECIPE
        name = a.recipe or a.env
        self.conf = common.find_entry(name, a.conf) if a.recipe else Path(a.conf or common.DEFAULT_HYPERPARAMS)
        entry = common.load_hyperparams(name, self.conf)
        where = f"{self.conf}:{name.split(':')[-1]}"
        entry.update(common.parse_kwargs(a.params, "--params"))
        run_settings, entry = common.split_recipe(entry, where)
        recipe_env = run_settings.pop("env", None)
        if a.recipe:
            self.env_id = recipe_env or a.recipe
            if a.env is not None and a.env != self.env_id:
                raise ValueError(f"--recipe {a.recipe!r} trains {self.env_id!r}, not --env {a.env!r}; drop --env")
        else:
            self.env_id = a.env or common.TRAIN_ENV_ID
            if recipe_env is not None and recipe_env != self.env_id:
                raise ValueError(f"{where} is a recipe for {recipe_env!r}: train it with --recipe {name}")
        env_kwargs = {**run_settings.pop("env_kwargs", {}), **common.parse_kwargs(a.env_kwargs)}
        self.recipe = ({"name": name, "conf": str(self.conf), "settings": dict(run_settings)}
                       if a.recipe or run_settings else None)
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        self.run_dir = Path(a.log_dir) / (a.run_name or f"{name.split(':')[-1]}_s{a.seed}_{stamp}")
        if (self.run_dir / common.ARGS_FILE).exists():
            raise ValueError(f"run directory {str(self.run_dir)!r} already exists; pick another --run-name "
                             f"or --resume it")
        return entry, env_kwargs, run_settings, where

    def _resolve_flags(self, a: argparse.Namespace, run_settings: dict[str, Any], where: str) -> None:
        """The recipe flags of ``a`` (:data:`common.RECIPE_FLAG_KEYS`): the command line's, else the
        resumed run's (eval_episodes, the teacher's), else the recipe's, else :data:`FLAG_DEFAULTS`."""
        if a.resume:
            before = self.previous_args["flags"].get("eval_episodes") or 10
            if a.eval_episodes not in (None, before):
                raise ValueError(f"--eval-episodes must stay {before} when resuming (one table of evaluations)")
            a.eval_episodes = before
        for key in common.RECIPE_FLAG_KEYS:
            if key in run_settings:
                _check_flag(f"{where}: {key}", key, run_settings[key])
                if getattr(a, key) is None:
                    setattr(a, key, run_settings[key])
        if a.resume:  # a teacher given on the command line stays the resumed run's
            for key in ("teacher", "teacher_copies", "teacher_noise", "bc_weight", "bc_decay"):
                if getattr(a, key) is None:
                    setattr(a, key, self.previous_args.get("flags", {}).get(key))
        for key, value in FLAG_DEFAULTS.items():
            if getattr(a, key) is None:
                setattr(a, key, value)
        if a.schedule_progress == "budget" and (a.time_limit is None or a.resume):
            raise ValueError("--schedule-progress budget needs --time-limit (the budget) and a new run, not --resume "
                             f"(got --time-limit {a.time_limit}, --resume {a.resume})")

    def _resolve_model(self, a: argparse.Namespace, entry: dict[str, Any]) -> None:
        """The zoo entry's script settings and PPO arguments, the run started from (``--init-from``),
        the budget and the vector-env backend."""
        self.hyperparams = entry
        self.script, self.ppo_kwargs = common.split_hyperparams(entry)
        self.init_model = self.init_stats = None
        if a.init_from:
            self.init_model, self.init_stats = common.model_and_stats(a.init_from, "final")
            if self.init_stats is not None and self.script["normalize"] is None:
                raise ValueError(f"--init-from {a.init_from!r} normalised its observations; set normalize here too")
        self.n_envs, self.total = self.script["n_envs"], self.script["n_timesteps"]
        _check_int("n_envs", self.n_envs, 1)
        if self.resume_model is not None and a.vec == "auto":  # continue on the backend the run trained on
            a.vec = self.previous_args.get("vec", "auto")
        a.vec = common.resolve_vec(self.env_id, a.vec)
        a.env, a.conf = self.env_id, str(self.conf)

    def _resolve_teacher(self, a: argparse.Namespace) -> None:
        """The planner's files of ``--teacher`` (checked now, before any simulation), or None."""
        self.teacher_files = None
        if a.teacher:
            if a.init_from:
                raise ValueError("--teacher and --init-from exclude each other (the teacher makes the start policy)")
            if self.env_kwargs.get("action_base") != "scripted" or self.env_kwargs.get("variations") != "train":
                raise ValueError("--teacher needs residual actions on the training scenes: env kwargs "
                                 f"action_base='scripted' and variations='train' (got {self.env_kwargs})")
            from agents import teacher

            self.teacher_files = teacher.expand(a.teacher)
            teacher.load_planner(self.teacher_files)
        elif a.bc_weight:
            raise ValueError(f"--bc-weight {a.bc_weight} needs --teacher (the planner's episodes)")

    # -- envs ----------------------------------------------------------------------------------------
    def create_envs(self, n_envs: int, eval_env: bool = False, env_kwargs: dict[str, Any] | None = None) -> VecEnv:
        """``n_envs`` envs wrapped for training or, with ``eval_env``, for an ``EvalCallback``; the
        keywords are the training or evaluation env's unless ``env_kwargs`` is given. An evaluation env
        has the training env's wrapper stack (native: ``VecMonitor`` outside the batch env, else
        ``DummyVecEnv``), so ``EvalCallback`` can copy the ``VecNormalize`` statistics layer by layer."""
        a = self.args
        if env_kwargs is None:
            env_kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
        if eval_env:
            vec, monitor_dir = ("native" if a.vec == "native" else "dummy"), None
        else:
            vec, monitor_dir = a.vec, self.run_dir / "monitor"
        env = common.make_vec_env(self.env_id, n_envs, env_kwargs, vec=vec, monitor_dir=monitor_dir)
        try:
            # The zoo's order: VecNormalize, then VecFrameStack (frame_stack), then VecTransposeImage (images).
            return common.wrap_observations(self._maybe_normalize(env, eval_env), self.script["frame_stack"])
        except BaseException:
            env.close()
            raise

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        """``VecNormalize`` when the entry normalises: fresh statistics, the resumed run's, or (with
        ``--init-from``) the observation statistics of the run started from. An evaluation env neither
        updates its statistics (``EvalCallback`` copies the training env's) nor normalises rewards."""
        norm = self.script["normalize"]
        common.check_normalize(env.observation_space, norm)
        if norm is None:
            return env
        kwargs = {**norm, "gamma": float(self.ppo_kwargs.get("gamma", 0.99))}
        if eval_env:
            return VecNormalize(env, **{**kwargs, "training": False, "norm_reward": False})
        if self.resume_model is not None:
            if self.resume_stats is None:
                raise ValueError(f"run {str(self.run_dir)!r} was trained with normalize but has no VecNormalize stats")
            env = VecNormalize.load(str(self.resume_stats), env)
            env.training = True
            return env
        env = VecNormalize(env, **kwargs)
        if self.init_stats is not None:  # the observations mean the same; the reward may not: fresh stats
            with open(self.init_stats, "rb") as f:
                old = pickle.load(f)  # what VecNormalize.load unpickles
            if getattr(old, "norm_obs", False) != env.norm_obs:
                raise ValueError(f"--init-from {self.args.init_from!r}: its norm_obs={old.norm_obs} differs "
                                 f"from this run's normalize norm_obs={env.norm_obs}")
            if env.norm_obs:  # no observation statistics without norm_obs (e.g. images)
                env.obs_rms = old.obs_rms
        return env

    # -- model, callbacks ----------------------------------------------------------------------------
    def create_model(self) -> tuple[PPO, int]:
        """The model (new, resumed, or new with the weights of ``--init-from``) and the steps to train."""
        a = self.args
        tb = str(self.run_dir / "tb")
        if self.resume_model is not None:
            model = PPO.load(str(self.resume_model), env=self.env, device=a.device, tensorboard_log=tb,
                             verbose=a.verbose)
            return model, max(0, self.total - model.num_timesteps)
        model = BudgetPPO(self.script["policy"], self.env, seed=a.seed, device=a.device, verbose=a.verbose,
                          tensorboard_log=tb, **self.ppo_kwargs)
        if self.init_model is not None:
            old = PPO.load(str(self.init_model), device=a.device)
            if old.observation_space != model.observation_space or old.action_space != model.action_space:
                raise ValueError(f"--init-from {a.init_from!r}: its observation/action spaces "
                                 f"{old.observation_space.shape}/{old.action_space.shape} differ from this env's "
                                 f"{model.observation_space.shape}/{model.action_space.shape}")
            model.set_parameters(str(self.init_model), exact_match=True, device=a.device)
        return model, self.total

    def create_callbacks(self) -> list[BaseCallback]:
        """Evaluations (held-out and train curves), timing, threads per phase, checkpoints, time limit."""
        a, run = self.args, self.run_dir
        callbacks: list[BaseCallback] = []
        if self.eval_freq > 0:
            every = max(self.eval_freq // self.n_envs, 1)
            evaluations = [(self.eval_env, run, str(run))]  # env, evaluations.npz's directory, best model's
            if self.train_eval_env is not None:
                (run / "train_eval").mkdir(exist_ok=True)
                evaluations.append((self.train_eval_env, run / "train_eval", None))
            for env, log_dir, best_dir in evaluations:
                callbacks.append(InfoEvalCallback(
                    info_keys=common.monitor_info_keys(self.env_id),
                    previous=log_dir / common.EVAL_LOG_FILE if self.resume_model else None,
                    eval_env=env, n_eval_episodes=a.eval_episodes, eval_freq=every, log_path=str(log_dir),
                    best_model_save_path=best_dir, deterministic=True, verbose=a.verbose))
        self.timer = PhaseTimer()
        callbacks.append(self.timer)
        if a.update_threads is not None and a.update_threads != a.torch_threads:
            callbacks.append(PhaseThreads(a.torch_threads, a.update_threads))
        if self.save_freq > 0:
            callbacks.append(CheckpointCallback(save_freq=max(self.save_freq // self.n_envs, 1),
                                                save_path=str(run / "checkpoints"), save_vecnormalize=True,
                                                verbose=a.verbose))
        if self.teacher_files and a.bc_weight > 0:
            from agents import teacher

            callbacks.append(teacher.BCTerm(self.teacher_data["obs"], self.teacher_data["action"], a.bc_weight,
                                            a.bc_decay, seed=a.seed))
        self.limit = None
        if a.time_limit is not None:
            self.limit = WallTimeLimit(a.time_limit)
            callbacks.append(self.limit)
        return callbacks

    # -- the run -------------------------------------------------------------------------------------
    def setup(self) -> None:
        """Build the envs and the model, write args.json and config.yml, make the callbacks."""
        a = self.args
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.env = self.create_envs(self.n_envs)
        if a.vec == "native":
            _warn_single_thread()
        if self.eval_freq > 0:
            self.eval_env = self.create_envs(1, eval_env=True)
            self.eval_env.seed(a.seed + 10_000)  # evaluation episodes differ from training episodes
            if a.eval_train:
                self.train_eval_env = self.create_envs(1, eval_env=True, env_kwargs=self.env_kwargs)
                self.train_eval_env.seed(a.seed + 20_000)
        self.model, self.remaining = self.create_model()
        self.teacher_stats = self._clone_teacher() if self.teacher_files else None
        self._save_config()
        if (self.run_dir / CLONE_DIR / common.MODEL_FILE).is_file() and self.resume_model is None:
            shutil.copy(self.run_dir / common.ARGS_FILE, self.run_dir / CLONE_DIR / common.ARGS_FILE)
        self.callbacks = self.create_callbacks()

    def _clone_teacher(self) -> dict[str, Any]:
        """The planner's episodes as residual targets (:mod:`agents.teacher`); a new run starts from
        their clone (mean action and value fitted, VecNormalize's statistics set from the teacher's
        steps); a resumed one only rebuilds the BC term's data. Returns what it cost."""
        from agents import bc_init, teacher

        a, model = self.args, self.model
        data = teacher.load_planner(self.teacher_files)
        t0 = time.perf_counter()
        rec = teacher.planner_residuals(self.env_id, self.env_kwargs, data, n_envs=64, progress=not a.no_progress_bar,
                                        copies=a.teacher_copies, noise=a.teacher_noise, seed=a.seed)
        stats = {"files": self.teacher_files, "episodes": int(data["seeds"].size), "steps": int(rec["obs"].shape[0]),
                 "copies": a.teacher_copies, "noise_m": a.teacher_noise,
                 "scenes": np.unique(data["variations"]).tolist(),
                 "planner_score": round(float(data["drape_score"].mean()), 4),
                 "replayed_score": round(float(rec["score"].mean()), 4),
                 "clipped_steps": int(rec["clipped"].sum()),
                 "planner_env_steps": int(data["env_steps"].sum()),
                 "planner_wall_s": round(float(np.nansum(data["wall"])), 1) if "wall" in data else None,
                 "collect_s": round(time.perf_counter() - t0, 1)}
        vn = model.get_vec_normalize_env()
        self.teacher_data = rec
        if self.resume_model is not None:
            return stats
        gamma = float(self.ppo_kwargs.get("gamma", 0.99))
        if vn is not None:
            vn.obs_rms, vn.ret_rms = teacher.running_stats(rec["obs"], rec["reward"], rec["done"], gamma)
            x, r = vn.normalize_obs(rec["obs"]), vn.normalize_reward(rec["reward"])
        else:
            x, r = rec["obs"], rec["reward"]
        t1 = time.perf_counter()
        losses = teacher.fit_policy(model.policy, x, rec["action"], bc_init.discounted_returns(r, rec["replay"], gamma),
                                    epochs=a.bc_epochs, batch_size=256, lr=1e-3, progress=not a.no_progress_bar)
        stats.update(fit_s=round(time.perf_counter() - t1, 1), epochs=a.bc_epochs,
                     action_mse=[round(lo[0], 6) for lo in losses[-1:]], value_mse=[round(lo[1], 6) for lo in losses[-1:]])
        clone = self.run_dir / CLONE_DIR  # BC alone, a run directory of its own (agents.evaluate RUN/clone)
        clone.mkdir(exist_ok=True)
        model.save(clone / common.MODEL_FILE)
        if vn is not None:
            vn.save(str(clone / common.VECNORM_FILE))
        print(f"teacher: {stats['episodes']} planner episodes ({stats['steps']} steps, planner score "
              f"{stats['planner_score']}, replayed {stats['replayed_score']}) cloned in {stats.get('fit_s')} s")
        return stats

    def _save_config(self) -> None:
        a, run = self.args, self.run_dir
        with open(run / common.ARGS_FILE, "w") as f:
            json.dump({"env": self.env_id, "env_kwargs": self.env_kwargs, "hyperparams": self.hyperparams,
                       "seed": a.seed, "vec": a.vec, "n_envs": self.n_envs, "total_timesteps": self.total,
                       "frame_stack": self.script["frame_stack"], "eval_env_kwargs": self.eval_overrides,
                       "recipe": self.recipe, "conf": a.conf,
                       "argv": sys.argv if self.argv is None else ["agents.train_ppo", *self.argv],
                       "resumed_from": None if self.resume_model is None else str(self.resume_model),
                       "initialised_from": None if self.init_model is None else str(self.init_model),
                       "teacher": self.teacher_stats,
                       "versions": _versions(), "flags": vars(a), "previous": self.previous_args}, f, indent=2)
        with open(run / common.CONFIG_FILE, "w") as f:
            yaml.safe_dump({self.env_id.split(":")[-1]: self.hyperparams}, f, sort_keys=True)

    def learn(self) -> None:
        import torch

        a, model = self.args, self.model
        if a.schedule_progress == "budget":
            model.start_budget(60.0 * a.time_limit)
        print(f"training PPO on {self.env_id} {self.env_kwargs or ''} for {self.remaining} steps, {self.n_envs} envs "
              f"({a.vec}) → {self.run_dir}")
        self.start_steps, t0 = model.num_timesteps, time.perf_counter()
        self.interrupted = False
        try:
            model.learn(total_timesteps=self.remaining, callback=CallbackList(self.callbacks), tb_log_name="PPO",
                        reset_num_timesteps=self.resume_model is None, progress_bar=not a.no_progress_bar)
        except KeyboardInterrupt:  # keep what was learned; --resume continues from here
            self.interrupted = True
        self.wall = time.perf_counter() - t0
        torch.set_num_threads(a.torch_threads)  # PhaseThreads may have left the update's count

    def save(self) -> None:
        """model.zip, vecnormalize.pkl and train_stats.json (one entry per session)."""
        a, run, model, wall = self.args, self.run_dir, self.model, self.wall
        model.save(run / common.MODEL_FILE)
        if model.get_vec_normalize_env() is not None:  # under VecFrameStack / VecTransposeImage, if any
            model.get_vec_normalize_env().save(str(run / common.VECNORM_FILE))
        steps = model.num_timesteps - self.start_steps
        stats = {"timesteps": int(model.num_timesteps), "session_timesteps": int(steps), "wall_time_s": round(wall, 2),
                 "env_steps_per_s": round(steps / wall, 1) if wall > 0 else None, "n_envs": self.n_envs,
                 "vec": a.vec, "interrupted": self.interrupted,
                 "time_limit_reached": bool(self.limit and self.limit.reached),
                 # Where the wall time goes: collecting rollouts (env steps, policy inference and the
                 # evaluations, which run inside the rollout) against the PPO updates (the learner).
                 "rollout_s": round(self.timer.rollout, 2), "update_s": round(wall - self.timer.rollout, 2),
                 "learner_share": round((wall - self.timer.rollout) / wall, 3) if wall > 0 else None,
                 "cpu_count": os.cpu_count(),
                 "finished_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        history = []
        if (run / common.STATS_FILE).is_file():
            with open(run / common.STATS_FILE) as f:
                history = json.load(f).get("sessions", [])
        with open(run / common.STATS_FILE, "w") as f:
            json.dump({**stats, "sessions": [*history, stats]}, f, indent=2)
        self.stats = stats

    def close(self) -> None:
        for env in (self.env, self.eval_env, self.train_eval_env):
            if env is not None:
                env.close()
        self.env = self.eval_env = self.train_eval_env = None

    def run(self) -> Path:
        """Train and save; returns the run directory."""
        import torch

        torch.set_num_threads(self.args.torch_threads)
        try:
            self.setup()
            self.learn()
            self.save()
        finally:
            self.close()
        print(f"done: {self.model.num_timesteps} steps in {self.wall:.1f} s ({self.stats['env_steps_per_s']} "
              f"env-steps/s); run saved in {self.run_dir}")
        if self.args.heldout != "none":  # the held-out table of the final model, next to the baselines
            from agents import evaluate

            print(f"evaluating the final model on every {self.args.heldout} scene ...", flush=True)
            evaluate.evaluate([str(self.run_dir), "--variations", self.args.heldout,
                               "--md", str(self.run_dir / "heldout.md"), "--json", str(self.run_dir / "heldout.json")])
        return self.run_dir
