"""Shared helpers of the training scripts: hyperparameter files, env construction, runs on disk.

The hyperparameter file follows rl-baselines3-zoo's format (one top-level key per env id; ``n_envs``,
``n_timesteps``, ``policy``, ``normalize``, ``frame_stack`` and ``policy_kwargs`` are read by the script,
every other key goes to the PPO constructor; ``lin_<x>`` is a linear schedule from ``x`` to 0), so the same file also
works with ``python -m rl_zoo3.train --algo ppo --env ClothDrag-v0 --gym-packages cloth_env -conf ...``.

Entries not named after an env id are *recipes* (``train_ppo --recipe NAME``): a zoo entry plus the
run keys of :data:`RECIPE_KEYS` (the env id, its keywords, the evaluation envs and defaults of the
script's flags), so that a reported result is one named entry instead of a long command line.
"""

from __future__ import annotations

import ast
import glob
import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import yaml

import cloth_env  # noqa: F401  (registers ClothDrag-v0, also inside spawned vec-env workers)
from cloth_env import NEWEST_ID

AGENTS_DIR = Path(__file__).resolve().parent
HYPERPARAMS_DIR = AGENTS_DIR / "hyperparams"
DEFAULT_HYPERPARAMS = HYPERPARAMS_DIR / "ppo.yml"
# Every script's default --env: the newest benchmark id (named once, in cloth_env/_versions.py).
DEFAULT_ENV_ID = NEWEST_ID
# What `python -m agents.train_ppo` trains with no --env, with its entry of ppo.yml: the same id.
TRAIN_ENV_ID = DEFAULT_ENV_ID
# What it trains with no --env and no --recipe: v2's benchmark recipe (its training scenes, the
# held-out table at the end).
TRAIN_RECIPE = "ClothDrag-v2-benchmark"

# Files of a run directory (written by train_ppo, read by evaluate / enjoy / plot_curves).
MODEL_FILE = "model.zip"
BEST_MODEL_FILE = "best_model.zip"
VECNORM_FILE = "vecnormalize.pkl"
ARGS_FILE = "args.json"
CONFIG_FILE = "config.yml"
EVAL_LOG_FILE = "evaluations.npz"
STATS_FILE = "train_stats.json"

# Info keys of the cloth task that are logged per episode (Monitor, EvalCallback, evaluate.py).
CLOTH_INFO_KEYS = ("drape_score", "is_success", "torn_total")

# Keys of a zoo hyperparameter entry consumed by the script; everything else is a PPO argument.
_SCRIPT_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "normalize_kwargs", "frame_stack", "policy_kwargs")
_UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "callback", "vec_env_wrapper")
_SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
# Keys of an entry that configure the run, not the model (read by agents/experiment.py): a recipe's env id
# (``env``; an entry keyed by an env id needs none), its env keywords, the evaluation envs' overrides,
# and defaults of train_ppo's flags of the same names (a flag given on the command line wins).
RECIPE_FLAG_KEYS = ("eval_train", "eval_freq", "eval_episodes", "save_freq", "time_limit", "update_threads",
                    "schedule_progress", "vec", "heldout", "teacher", "teacher_copies", "teacher_noise", "bc_epochs", "bc_weight", "bc_decay")
RECIPE_KEYS = ("env", "env_kwargs", "eval_env_kwargs", *RECIPE_FLAG_KEYS)


# -- hyperparameters -------------------------------------------------------------------------------
def load_hyperparams(env_id: str, path: str | os.PathLike = DEFAULT_HYPERPARAMS) -> dict[str, Any]:
    """The raw entry for ``env_id`` (``"pkg:Env-v0"`` is looked up as ``Env-v0``)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    key = env_id.split(":")[-1]
    if key not in table:
        raise ValueError(f"env id {key!r} has no entry in {path}; entries: {sorted(table)}")
    entry = dict(table[key])
    bad = [k for k in _UNSUPPORTED_ZOO_KEYS if k in entry]
    if bad:
        raise ValueError(f"{path}:{key}: zoo keys {bad} are not supported by agents/train_ppo.py")
    return entry


def hyperparams_files() -> list[Path]:
    """The SB3 PPO hyperparameter files of ``agents/hyperparams`` (``ppo*.yml``), where ``--recipe`` looks."""
    return sorted(HYPERPARAMS_DIR.glob("ppo*.yml"))


def find_entry(name: str, conf: str | os.PathLike | None = None) -> Path:
    """The hyperparameter file that holds entry ``name``: ``conf`` when given, else the one file of
    :func:`hyperparams_files` with that key."""
    if conf is not None:
        return Path(conf)
    hits = []
    for path in hyperparams_files():
        with open(path) as f:
            if name.split(":")[-1] in (yaml.safe_load(f) or {}):
                hits.append(path)
    if len(hits) != 1:
        where = "none of" if not hits else "several of"
        raise ValueError(f"entry {name!r} is in {where} {[str(p) for p in hits or hyperparams_files()]}; "
                         f"name the file with --conf")
    return hits[0]


def split_recipe(entry: dict[str, Any], where: str = "entry") -> tuple[dict[str, Any], dict[str, Any]]:
    """``(run settings, zoo entry)``: the :data:`RECIPE_KEYS` of an entry, checked, and the rest."""
    entry = dict(entry)
    run = {k: entry.pop(k) for k in RECIPE_KEYS if k in entry}
    for key in ("env_kwargs", "eval_env_kwargs"):
        if key in run:
            if not isinstance(run[key], (dict, type(None))):
                raise ValueError(f"{where}: {key} must be a mapping of env keywords, got {run[key]!r}")
            run[key] = dict(run[key] or {})
    if "env" in run and not (isinstance(run["env"], str) and run["env"]):
        raise ValueError(f"{where}: env must be an env id, got {run['env']!r}")
    return run, entry


def _linear(initial: float) -> Callable[[float], float]:
    return lambda progress_remaining: progress_remaining * initial


def _schedule(key: str, value: Any) -> Any:
    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        if kind != "lin":
            raise ValueError(f"{key}: schedule must be a number or 'lin_<value>', got {value!r}")
        return _linear(float(initial))
    return float(value)


def _policy_kwargs(value: Any) -> dict[str, Any]:
    # The zoo writes policy_kwargs as a Python expression, e.g. "dict(net_arch=[64, 64], activation_fn=nn.Tanh)".
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    import torch.nn as nn

    try:
        out = eval(value, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # repo config, names restricted
    except Exception as e:
        raise ValueError(f"policy_kwargs {value!r} is not a valid expression: {e}") from None
    if not isinstance(out, dict):
        raise ValueError(f"policy_kwargs must evaluate to a dict, got {type(out).__name__}")
    return out


def _normalize_kwargs(value: Any) -> dict[str, Any] | None:
    if value in (None, False):
        return None
    if value is True:
        return {}
    if isinstance(value, str):
        value = ast.literal_eval(value)
    if not isinstance(value, dict):
        raise ValueError(f"normalize must be true/false or a dict, got {value!r}")
    return dict(value)


def frame_stack_of(value: Any) -> int | None:
    """The zoo's ``frame_stack`` key: ``None`` (absent) or the number of frames ``VecFrameStack`` stacks."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"frame_stack must be an integer >= 1 (frames stacked by VecFrameStack), got {value!r}")
    return int(value)


def split_hyperparams(entry: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(script settings, PPO keyword arguments)`` from a zoo entry, with schedules resolved."""
    entry = dict(entry)
    run_keys = [k for k in RECIPE_KEYS if k in entry]
    if run_keys:  # e.g. `env`, also PPO's first argument: a clear error rather than a TypeError
        raise ValueError(f"{run_keys} are run settings of a recipe, not PPO hyperparameters "
                         f"(common.split_recipe separates them; train_ppo reads them with --recipe)")
    norm = _normalize_kwargs(entry.pop("normalize", False))
    if norm is not None:
        norm.update(entry.pop("normalize_kwargs", None) or {})
    script = {
        "n_envs": int(entry.pop("n_envs", 1)),
        "n_timesteps": int(float(entry.pop("n_timesteps", 100_000))),
        "policy": entry.pop("policy", "MlpPolicy"),
        "normalize": norm,
        "frame_stack": frame_stack_of(entry.pop("frame_stack", None)),
    }
    entry.pop("normalize_kwargs", None)
    ppo = dict(entry)
    ppo["policy_kwargs"] = _policy_kwargs(ppo.pop("policy_kwargs", None))
    for k in _SCHEDULE_KEYS:
        if k in ppo and ppo[k] is not None:
            ppo[k] = _schedule(k, ppo[k])
    return script, ppo


# -- command-line values ---------------------------------------------------------------------------
def _scalar(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_kwargs(items: list[str] | str | None, name: str = "--env-kwargs") -> dict[str, Any]:
    """A JSON object (``'{"rows": 6}'``) or ``key=value`` pairs (values parsed as JSON when they can be)."""
    if not items:
        return {}
    if isinstance(items, str):
        items = [items]
    text = " ".join(items).strip()
    if text.startswith("{"):
        try:
            out = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{name}: invalid JSON object ({e})") from None
        if not isinstance(out, dict):
            raise ValueError(f"{name}: expected a JSON object")
        return out
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{name}: expected key=value or a JSON object, got {item!r}")
        out[key] = _scalar(value)
    return out


# -- environments ----------------------------------------------------------------------------------
def is_cloth_env(env_id: str) -> bool:
    try:
        entry = gym.spec(env_id).entry_point
    except gym.error.Error:
        return False
    return isinstance(entry, str) and entry.startswith("cloth_env")


def monitor_info_keys(env_id: str) -> tuple[str, ...]:
    return CLOTH_INFO_KEYS if is_cloth_env(env_id) else ()


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, *, monitor_file: str | None = None,
             render_mode: str | None = None) -> gym.Env:
    """One env wrapped in SB3's ``Monitor`` (episode return/length and the task's info keys)."""
    from stable_baselines3.common.monitor import Monitor

    kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    env = gym.make(env_id, **kwargs)
    return Monitor(env, filename=monitor_file, info_keywords=monitor_info_keys(env_id))


class EnvFactory:
    """Picklable thunk for vec-env workers (``spawn``/``forkserver`` re-import this module)."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], monitor_file: str | None = None):
        self.env_id, self.env_kwargs, self.monitor_file = env_id, dict(env_kwargs), monitor_file

    def __call__(self) -> gym.Env:
        return make_env(self.env_id, self.env_kwargs, monitor_file=self.monitor_file)


def _subproc(factories):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return SubprocVecEnv(factories)


def _dummy(factories):
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv(factories)


def env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registered spec of ``env_id`` ("pkg:Env-v0" imports pkg first, as gym.make does)."""
    module, _, name = env_id.rpartition(":")
    try:
        if module:
            import importlib

            importlib.import_module(module)
        return gym.spec(name)
    except (ImportError, gym.error.Error) as e:
        raise ValueError(f"--env {env_id!r} is not a registered Gymnasium env id: {e}") from None


def _native(factories):
    """All cloths in one batched simulation (cloth_env.envs.sb3_vec), episode stats by VecMonitor."""
    from stable_baselines3.common.vec_env import VecMonitor

    from cloth_env.envs.sb3_vec import ClothDragSB3VecEnv

    f = factories[0]
    spec = env_spec(f.env_id)
    if spec.vector_entry_point != NATIVE_ENTRY_POINT:
        raise ValueError(f"vec='native' needs a ClothDrag env id, got {f.env_id!r}")
    kwargs = {"max_episode_steps": spec.max_episode_steps, **spec.kwargs, **f.env_kwargs}
    venv = ClothDragSB3VecEnv(len(factories), **kwargs)
    return VecMonitor(venv, filename=f.monitor_file, info_keywords=monitor_info_keys(f.env_id))


# name → builder(list of EnvFactory) → VecEnv. A new backend (e.g. "native") is one more entry.
VEC_BACKENDS: dict[str, Callable] = {"subproc": _subproc, "dummy": _dummy, "native": _native}
NATIVE_ENTRY_POINT = "cloth_env.envs.vector:ClothDragVectorEnv"


def resolve_vec(env_id: str, vec: str) -> str:
    """``"auto"`` → ``"native"`` for env ids registered with cloth-env's batch env, else ``"subproc"``."""
    if vec != "auto":
        return vec
    try:
        native = env_spec(env_id).vector_entry_point == NATIVE_ENTRY_POINT
    except ValueError:  # not registered: make_env reports it when it builds the envs
        native = False
    return "native" if native else "subproc"


def make_vec_env(env_id: str, n_envs: int, env_kwargs: dict[str, Any] | None = None, *,
                 vec: str = "subproc", monitor_dir: str | os.PathLike | None = None):
    """``n_envs`` copies of ``env_id`` in the ``vec`` backend (one env always uses ``dummy``)."""
    if vec not in VEC_BACKENDS:
        raise ValueError(f"vec must be one of {sorted(VEC_BACKENDS)}, got {vec!r}")
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
    files = [None] * n_envs
    if monitor_dir is not None:
        os.makedirs(monitor_dir, exist_ok=True)
        files = [os.path.join(str(monitor_dir), str(i)) for i in range(n_envs)]
    factories = [EnvFactory(env_id, env_kwargs or {}, f) for f in files]
    builder = VEC_BACKENDS["dummy"] if n_envs == 1 and vec == "subproc" else VEC_BACKENDS[vec]
    return builder(factories)


# -- runs on disk ----------------------------------------------------------------------------------
def resolve_run(path: str | os.PathLike) -> Path:
    """The run directory of ``path``: a run directory of train_ppo, an rl-baselines3-zoo run folder
    (``<log folder>/ppo/<env id>_<n>``), or a model ``.zip`` inside either."""
    p = Path(path)
    if p.is_file() and p.suffix == ".zip":
        p = p.parent.parent if p.parent.name == "checkpoints" else p.parent
    if not (p / ARGS_FILE).is_file() and _zoo_env_dir(p) is None:
        raise ValueError(f"{str(path)!r} is not a run directory of agents/train_ppo.py (no {ARGS_FILE}) "
                         f"nor an rl-baselines3-zoo run folder (no <env id>/{ZOO_ARGS_FILE})")
    return p


# rl-baselines3-zoo's run folder: <env id>.zip, best_model.zip, rl_model_<n>_steps.zip and
# <env id>/{args.yml, config.yml, vecnormalize.pkl}; its yml files are dumped OrderedDicts.
ZOO_ARGS_FILE = "args.yml"


class _ZooLoader(yaml.SafeLoader):
    """Reads the zoo's ``!!python/object/apply:collections.OrderedDict`` dumps as plain dicts
    without yaml's unsafe loader."""


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                           lambda loader, node: dict(loader.construct_sequence(node, deep=True)[0]))


def _zoo_env_dir(run: Path) -> Path | None:
    hits = list(run.glob(f"*/{ZOO_ARGS_FILE}")) if run.is_dir() else []
    return hits[0].parent if len(hits) == 1 else None


def read_run_args(run: Path) -> dict[str, Any]:
    """A run's settings (its args.json); for a zoo run folder, the same keys read from the zoo's
    ``args.yml`` and ``config.yml`` (``env``, ``env_kwargs``, ``hyperparams``, ``zoo: True``)."""
    if (run / ARGS_FILE).is_file():
        with open(run / ARGS_FILE) as f:
            return json.load(f)
    zoo = _zoo_env_dir(run)
    if zoo is None:
        raise ValueError(f"{str(run)!r} is not a run directory (no {ARGS_FILE} or <env id>/{ZOO_ARGS_FILE})")
    with open(zoo / ZOO_ARGS_FILE) as f:
        args = yaml.load(f, Loader=_ZooLoader)
    config = {}
    if (zoo / CONFIG_FILE).is_file():
        with open(zoo / CONFIG_FILE) as f:
            config = yaml.load(f, Loader=_ZooLoader) or {}
    return {"env": args["env"], "env_kwargs": dict(args.get("env_kwargs") or {}), "hyperparams": config,
            "seed": args.get("seed"), "zoo": True}


def _steps_of(path: str) -> int:
    m = re.search(r"_(\d+)_steps", os.path.basename(path))
    return int(m.group(1)) if m else -1


def latest_checkpoint(run: Path) -> Path | None:
    """The newest ``rl_model_<n>_steps.zip`` (in ``checkpoints/``, or in a zoo run folder itself)."""
    zips = glob.glob(str(run / "checkpoints" / "rl_model_*_steps.zip")) or glob.glob(str(run / "rl_model_*_steps.zip"))
    return Path(max(zips, key=_steps_of)) if zips else None


def model_and_stats(path: str | os.PathLike, which: str = "final") -> tuple[Path, Path | None]:
    """``(model.zip, VecNormalize pickle or None)`` of a run.

    ``path`` is a run directory (``which`` = ``"final"``, ``"best"`` or ``"latest"`` checkpoint; a run
    without a final model falls back to its latest checkpoint), a zoo run folder, or a model ``.zip``.
    """
    if which not in ("final", "best", "latest"):
        raise ValueError(f"which must be 'final', 'best' or 'latest', got {which!r}")
    p = Path(path)
    zoo = _zoo_env_dir(p.parent if p.suffix == ".zip" else p)
    if p.is_file() and p.suffix == ".zip":
        model = p
    else:
        run = resolve_run(p)
        final = run / (f"{zoo.name}.zip" if zoo is not None else MODEL_FILE)
        model = {"final": final, "best": run / BEST_MODEL_FILE}.get(which)
        if model is None or not model.is_file():
            model = latest_checkpoint(run)
        if model is None or not model.is_file():
            raise ValueError(f"run {str(run)!r} has no {which} model and no checkpoint")
    if model.name.startswith("rl_model_"):
        stats = model.parent / model.name.replace("rl_model_", "rl_model_vecnormalize_").replace(".zip", ".pkl")
    elif zoo is not None:
        stats = zoo / VECNORM_FILE
    else:
        stats = model.parent / VECNORM_FILE
    return model, (stats if stats.is_file() else None)


def load_obs_normalizer(stats: Path | None, env_id: str, env_kwargs: dict[str, Any]):
    """Frozen ``VecNormalize`` (observation statistics only used, no updates) or ``None``."""
    if stats is None:
        return None
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([EnvFactory(env_id, env_kwargs)])
    norm = VecNormalize.load(str(stats), venv)
    norm.training = False
    norm.norm_reward = False
    return norm


# -- observation wrappers (image observations, frame stacking) --------------------------------------
def _image_keys(space) -> list[str | None]:
    """The image parts of an observation space: ``[None]`` for an image Box, the keys of a Dict's images."""
    from gymnasium import spaces
    from stable_baselines3.common.preprocessing import is_image_space

    if isinstance(space, spaces.Dict):
        return [k for k, s in space.spaces.items() if is_image_space(s)]
    return [None] if is_image_space(space) else []


def check_normalize(space, norm: dict[str, Any] | None) -> None:
    """Images must not go through ``VecNormalize``'s observation normalisation: it turns the uint8 image
    space into a float Box that ``CnnPolicy`` rejects (SB3 asserts in ``NatureCNN``), and ``CnnPolicy``
    scales the pixels by 1/255 itself. Raise a clear error naming the key instead."""
    if norm is None or not norm.get("norm_obs", True):
        return
    images = _image_keys(space)
    keys = norm.get("norm_obs_keys")
    hit = [k for k in images if k is None or keys is None or k in keys]
    if hit:
        what = "the image observation" if hit == [None] else f"the image observation keys {hit}"
        raise ValueError(f"normalize: norm_obs=True would normalise {what}; set "
                         f"\"normalize={{'norm_obs': False, 'norm_reward': True}}\" (CnnPolicy scales pixels "
                         f"itself) or, for a Dict observation, norm_obs_keys without the images")


def wrap_observations(venv, frame_stack: int | None):
    """rl-baselines3-zoo's wrappers after ``VecNormalize``: ``VecFrameStack(frame_stack)``, then
    ``VecTransposeImage`` for channel-last images (the one SB3 would add to the training env itself;
    added here to the evaluation envs too, so that both wrapper chains match layer by layer, which
    ``EvalCallback``'s statistics synchronisation needs)."""
    from gymnasium import spaces
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecFrameStack, VecTransposeImage, is_vecenv_wrapped

    if frame_stack is not None:
        venv = VecFrameStack(venv, frame_stack)
    space = venv.observation_space
    subspaces = list(space.spaces.values()) if isinstance(space, spaces.Dict) else [space]
    if not is_vecenv_wrapped(venv, VecTransposeImage) and any(
            is_image_space(s) and not is_image_space_channels_first(s) for s in subspaces):
        venv = VecTransposeImage(venv)
    return venv


class FrameStacker:
    """``VecFrameStack``'s stacking for one unvectorised env (evaluate / enjoy play ``gym.make`` envs):
    ``reset(obs)`` at an episode start (zeros, then the first frame), ``__call__(obs)`` each step."""

    def __init__(self, n_stack: int, observation_space) -> None:
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        self.stack = StackedObservations(1, n_stack, observation_space)
        self._started = False

    def new_episode(self) -> None:
        """The next observation is an episode's first (for callers that do not call ``reset``)."""
        self._started = False

    def reset(self, obs):
        self._started = True
        return self._one(self.stack.reset(self._batch(obs)))

    def __call__(self, obs):
        if not self._started:
            return self.reset(obs)
        stacked, _ = self.stack.update(self._batch(obs), np.zeros(1, dtype=bool), [{}])
        return self._one(stacked)

    @staticmethod
    def _batch(obs):
        return {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[None]

    @staticmethod
    def _one(obs):
        return {k: v[0] for k, v in obs.items()} if isinstance(obs, dict) else obs[0]


def cli_main(run: Callable[[list[str] | None], Any], argv: list[str] | None = None,
             failed: Callable[[Any], bool] = lambda result: False) -> int:
    """Exit code of a script's ``main``: a ``ValueError`` (bad input) is printed as ``error: ...``
    and gives 2, as argparse does; ``failed(result)`` True gives 1, otherwise 0."""
    try:
        result = run(argv)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 1 if failed(result) else 0


def summarize(values) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        raise ValueError("summarize needs at least one value")
    return float(a.mean()), float(a.std())


# -- Ray (agents/train_rllib.py, agents/sweep.py) ----------------------------------------------------
def ray_runtime_env(ship_code: bool, **env_vars: str) -> dict[str, Any]:
    """``runtime_env`` of the Ray jobs: ``agents`` always shipped (it is not an installed package),
    ``cloth_env`` too with ``ship_code``; workers run with ``NUMBA_NUM_THREADS=1`` so concurrent
    actors share the cores instead of oversubscribing them."""
    modules = [str(AGENTS_DIR)]
    if ship_code:
        modules.append(str(Path(cloth_env.__file__).parent))
    # Numba's cache (__pycache__/*.nbi, *.nbc: ~80 MB) is built for this CPU: each node compiles its own.
    return {"py_modules": modules, "excludes": ["__pycache__"],
            "env_vars": {"NUMBA_NUM_THREADS": "1", **env_vars}}

