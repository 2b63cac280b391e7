"""The CEM planner's episodes as a Minari dataset (offline RL, behaviour cloning).

``build`` replays every episode of the planner's ``.npz`` files (:mod:`agents.planner`, run with
``--variations train``) in ``gym.make("ClothDrag-v2", variations="train")`` from its recorded
seed and scene, checks that the replay ends at the file's final drape score (the physics is
deterministic, so a difference means the file is stale: made by other code or on another
split), and writes the episodes to Minari's datasets folder (``$MINARI_DATASETS_PATH``, else
``~/.minari/datasets``; never inside this repository). On the same scenes and seeds it also
plays the scripted plan (the env with ``action_base="scripted"`` and zero actions) and a random
policy (uniform actions from a generator seeded per episode); the dataset's ``ref_min_score``
is the random policy's mean return and ``ref_max_score`` the planner's, so
``minari.get_normalized_score`` gives 0 for random and 1 for the planner. ``check`` replays one
stored episode from its recorded seed and scene and compares the return::

    python -m agents.dataset build --planner runs/planner_train/train_000.npz runs/planner_train/train_010.npz
    python -m agents.dataset check --dataset-id cloth-env/ClothDrag-v2/planner-v0

Each episode's seed and scene are in its Minari episode metadata (``seed``, ``options``:
``{"variation": i}``, read with ``dataset.storage.get_episode_metadata([i])``), and its infos
hold ``drape_score``, ``torn_total`` and ``is_success`` per step (the reset's first). The
dataset metadata's ``cloth_env`` entry records the build command, the planner's settings,
env-steps and wall time, and every reference policy's returns.
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/dataset.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import json
import os
import re
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim import _validate as check

__all__ = ["ENV_ID", "SPLIT", "DEFAULT_DATASET_ID", "MissingError", "StaleError", "load_planner_files",
           "run_episode", "build", "check_dataset", "main"]

ENV_ID = "ClothDrag-v2"
SPLIT = "train"  # the only split a dataset is made of (the others are for evaluation)
DEFAULT_DATASET_ID = "cloth-env/ClothDrag-v2/planner-v0"
REQUIRED_KEYS = ("actions", "drape_score", "seeds", "variations", "config")
OPTIONAL_KEYS = ("plan_score", "torn", "waypoints", "speed", "wall")  # per episode, kept if in every file
INFO_KEYS = ("drape_score", "torn_total", "is_success")  # recorded per step (the reset's first)
SCORE_TOL = 1e-6  # replayed vs recorded final drape score / return
RANDOM_STREAM = 44  # first word of the random policy's per-episode seed (issue 44)
MAX_WORKERS = 256
REPO_ROOT = Path(__file__).resolve().parents[1]
_DATASET_ID_RE = re.compile(r"^(?:(?P<namespace>[-_\w][-_\w/]*[-_\w]+)/)?(?P<name>[-_\w]+?)-v(?P<version>\d+)$")


class MissingError(FileNotFoundError, ValueError):
    """A file or dataset that an argument names does not exist (also a ``ValueError``: bad input)."""


class StaleError(RuntimeError):
    """A replay does not reproduce what was recorded: the file or dataset was made by other code."""


def build_command(dataset_id: str = DEFAULT_DATASET_ID) -> str:
    """The command that makes ``dataset_id`` (for error messages)."""
    extra = "" if dataset_id == DEFAULT_DATASET_ID else f" --dataset-id {dataset_id}"
    return f"python -m agents.dataset build --planner runs/planner_train/train_*.npz{extra}"


# -- planner files ------------------------------------------------------------------------------------
def load_planner_files(paths: str | os.PathLike | Iterable[str | os.PathLike]) -> dict[str, np.ndarray]:
    """The episodes of one or more :mod:`agents.planner` ``--out`` files, concatenated in order.

    Per episode (leading axis E): ``actions`` (E, T, 3) float64 in [-1, 1], ``drape_score``,
    ``seeds``, ``variations``, the optional ``plan_score``, ``torn``, ``waypoints``, ``speed``,
    ``wall`` (those present in every file), ``env_steps`` (the planner's env-steps for the
    episode: population × iterations × horizon of its file) and ``file_index``. Per file (F):
    ``config`` (F, 4) = [population, iterations, elites, horizon] and ``files`` (F,) the paths.
    Raises :class:`MissingError` for a missing file and ``ValueError`` for an unreadable one,
    missing keys, inconsistent shapes or horizons, out-of-range actions and repeated episodes
    (the same seed and scene twice). A file that records its env or split (``env``, ``split``
    scalars) must be ClothDrag-v2 / train; the planner does not write them yet, so
    :func:`build` also checks the scene indices and, by replaying, the scores.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("--planner needs at least one planner .npz file (python -m agents.planner --out ...)")
    parts, horizon0 = [], None
    for path in paths:
        if not path.is_file():
            raise MissingError(f"--planner: no such file {str(path)!r}; make it with python -m agents.planner "
                               f"--variations train --first F --episodes N --seed0 5000 --out {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        except Exception as e:  # not a zip, truncated, pickled objects...
            raise ValueError(f"--planner: {path} is not a readable planner .npz ({type(e).__name__}: {e})") from None
        missing = [k for k in REQUIRED_KEYS if k not in raw]
        if missing:
            raise ValueError(f"--planner: {path} has no {', '.join(map(repr, missing))} (a planner --out file has "
                             f"{', '.join(REQUIRED_KEYS)}, ...)")
        for key, want in (("env", ENV_ID), ("split", SPLIT)):
            if key in raw and str(raw[key]) != want:
                raise ValueError(f"--planner: {path} was made with {key}={str(raw[key])!r}; a dataset is made of "
                                 f"{ENV_ID} {SPLIT}ing-scene episodes only ({key}={want!r})")
        a, cfg = raw["actions"], raw["config"]
        if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.dtype.kind != "f":
            raise ValueError(f"--planner: {path}: actions must be a float array (episodes, horizon, 3), got "
                             f"{a.dtype} {a.shape}")
        if cfg.shape != (4,) or cfg.dtype.kind not in "iu" or (cfg < 1).any():
            raise ValueError(f"--planner: {path}: config must be 4 positive ints [population, iterations, elites, "
                             f"horizon], got {cfg!r}")
        e, horizon = a.shape[0], a.shape[1]
        if int(cfg[3]) != horizon:
            raise ValueError(f"--planner: {path}: inconsistent horizons: config says {int(cfg[3])} steps, actions "
                             f"have {horizon}")
        if horizon0 is None:
            horizon0 = (horizon, path)
        elif horizon != horizon0[0]:
            raise ValueError(f"--planner: inconsistent horizons: {horizon0[1]} has {horizon0[0]} steps per episode, "
                             f"{path} has {horizon}")
        for k in (*REQUIRED_KEYS[1:4], *(k for k in OPTIONAL_KEYS if k in raw)):
            if raw[k].shape[:1] != (e,):
                raise ValueError(f"--planner: {path}: {k} must have one entry per episode ({e}), got shape "
                                 f"{raw[k].shape}")
        if not np.isfinite(a).all() or np.abs(a).max() > 1.0 + 1e-6:
            raise ValueError(f"--planner: {path}: actions must be finite and in [-1, 1] (the env's action space)")
        for k in ("seeds", "variations"):
            if raw[k].dtype.kind not in "iu" or (raw[k] < 0).any():
                raise ValueError(f"--planner: {path}: {k} must be ints >= 0, got {raw[k].dtype} {raw[k][:5]!r}")
        if not np.isfinite(raw["drape_score"]).all():
            raise ValueError(f"--planner: {path}: drape_score must be finite")
        parts.append(raw)
    optional = [k for k in OPTIONAL_KEYS if all(k in p for p in parts)]
    out = {k: np.concatenate([p[k] for p in parts]) for k in (*REQUIRED_KEYS[:4], *optional)}
    out["actions"] = out["actions"].astype(np.float64)
    for k in ("seeds", "variations"):
        out[k] = out[k].astype(np.int64)
    configs = np.stack([p["config"].astype(np.int64) for p in parts])
    sizes = [p["actions"].shape[0] for p in parts]
    out["file_index"] = np.repeat(np.arange(len(parts)), sizes)
    out["env_steps"] = np.repeat(configs[:, 0] * configs[:, 1] * configs[:, 3], sizes)
    out["config"] = configs
    out["files"] = np.array([str(p) for p in paths])
    seen: dict[tuple[int, int], int] = {}
    for i, key in enumerate(zip(out["seeds"].tolist(), out["variations"].tolist())):
        if key in seen:
            a, b = out["files"][out["file_index"][seen[key]]], out["files"][out["file_index"][i]]
            raise ValueError(f"--planner: the episode seed {key[0]}, scene {key[1]} is in the files twice ({a}, {b}); "
                             f"give each planner chunk once")
        seen[key] = i
    return out


# -- episodes (run in the main process, in worker processes or in Ray tasks) -----------------------------
_ENVS: dict[str, Any] = {}


def _make_env(kind: str):
    """The dataset's env (``kind="replay"``) or the scripted plan's (``"scripted"``)."""
    import gymnasium as gym

    import cloth_env  # noqa: F401  (registers the ids, also in workers)

    kwargs = {"variations": SPLIT, **({"action_base": "scripted"} if kind == "scripted" else {})}
    return gym.make(ENV_ID, **kwargs)


def _env(kind: str):
    if kind not in _ENVS:
        _ENVS[kind] = _make_env(kind)
    return _ENVS[kind]


def random_actions(seed: int, variation: int, horizon: int) -> np.ndarray:
    """The random policy's actions of the episode (seed, scene): uniform in [-1, 1]³ from its own
    generator, so they do not depend on which worker plays the episode."""
    rng = np.random.default_rng([RANDOM_STREAM, int(seed), int(variation)])
    return rng.uniform(-1.0, 1.0, (horizon, 3)).astype(np.float32)


def run_episode(kind: str, seed: int, variation: int, actions: np.ndarray | None = None,
                record: bool = False) -> dict:
    """One episode from ``reset(seed, options={"variation": variation})``: ``kind`` "planner"
    (``actions`` (T, 3), replayed as float32, the dataset's dtype), "scripted" (zero residuals in
    the ``action_base="scripted"`` env) or "random" (:func:`random_actions`). Returns its return
    (sum of rewards), final drape score, springs torn, steps and, with ``record``, the arrays a
    Minari episode holds (observations (T+1, ...), actions, rewards, terminations, truncations,
    infos of :data:`INFO_KEYS`)."""
    env = _env("scripted" if kind == "scripted" else "replay")
    obs, info = env.reset(seed=int(seed), options={"variation": int(variation)})
    horizon = env.unwrapped.horizon or env.spec.max_episode_steps
    if kind == "planner":
        acts = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
    elif kind == "scripted":
        acts = np.zeros((horizon, 3), dtype=np.float32)
    elif kind == "random":
        acts = random_actions(seed, variation, horizon)
    else:
        raise ValueError(f"kind must be one of ['planner', 'scripted', 'random'], got {kind!r}")
    observations, rewards, terms, truncs = [obs], [], [], []
    infos = {k: [info[k]] for k in INFO_KEYS}
    done = False
    for a in acts:
        obs, r, term, trunc, info = env.step(a)
        observations.append(obs)
        rewards.append(float(r))
        terms.append(bool(term))
        truncs.append(bool(trunc))
        for k in INFO_KEYS:
            infos[k].append(info[k])
        if term or trunc:
            done = True
            break
    if not done:
        raise StaleError(f"{kind} episode seed {seed}, scene {variation}: still running after its {len(acts)} "
                         f"actions; the env's episodes are longer than the recorded ones")
    steps = len(rewards)
    out = {"return": float(np.sum(np.asarray(rewards, dtype=np.float64))),
           "final_drape_score": float(info["drape_score"]), "torn_total": int(info["torn_total"]), "steps": steps}
    if record:
        out.update(observations=np.stack(observations), actions=acts[:steps].copy(),
                   rewards=np.asarray(rewards, dtype=np.float64), terminations=np.asarray(terms),
                   truncations=np.asarray(truncs),
                   infos={"drape_score": [float(v) for v in infos["drape_score"]],
                          "torn_total": [int(v) for v in infos["torn_total"]],
                          "is_success": [bool(v) for v in infos["is_success"]]})
    return out


def _run_jobs(jobs: list[tuple]) -> list[dict]:
    """Worker entry point: ``run_episode(*job)`` for each job (kind, seed, variation, actions, record)."""
    return [run_episode(*job) for job in jobs]


def _chunks(jobs: list, workers: int) -> list[list]:
    size = max(1, min(16, -(-len(jobs) // (4 * workers))))
    return [jobs[i:i + size] for i in range(0, len(jobs), size)]


def _run_all(jobs: list[tuple], workers: int, ray_mode: bool, ray_address: str | None, progress: bool) -> list[dict]:
    """Every job's result, in the order of ``jobs``: in this process (1 worker), a process pool
    or Ray tasks."""
    from tqdm.auto import tqdm

    bar = tqdm(total=len(jobs), desc="dataset episodes", unit="ep", disable=not progress)
    try:
        if not ray_mode and workers == 1:
            out = []
            for job in jobs:
                out.append(run_episode(*job))
                bar.update()
            return out
        chunks = _chunks(jobs, workers)
        results: list[list[dict] | None] = [None] * len(chunks)
        # By reference to the importable module, also when this file runs as __main__: cloudpickle
        # would ship a __main__ function by value, with copies of its globals (this process's envs).
        import importlib

        run_jobs = importlib.import_module("agents.dataset")._run_jobs
        if ray_mode:
            import ray

            from agents import common

            started = not ray.is_initialized()
            if started:
                init = {"address": ray_address} if ray_address else {
                    "address": "local", "num_cpus": workers, "include_dashboard": False}
                ray.init(**init, runtime_env=common.ray_runtime_env(False), log_to_driver=False)
            try:
                task = ray.remote(num_cpus=1)(run_jobs)
                refs = {task.remote(c): i for i, c in enumerate(chunks)}
                pending = list(refs)
                while pending:
                    ready, pending = ray.wait(pending, num_returns=1)
                    for ref in ready:
                        results[refs[ref]] = ray.get(ref)
                        bar.update(len(chunks[refs[ref]]))
            finally:
                if started:
                    ray.shutdown()
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            # spawn: a fresh interpreter per worker (forking a process with Numba's threads is unsafe)
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(run_jobs, c): i for i, c in enumerate(chunks)}
                for f in as_completed(futures):
                    results[futures[f]] = f.result()
                    bar.update(len(chunks[futures[f]]))
        return [r for chunk in results for r in chunk]
    finally:
        bar.close()


# -- arguments --------------------------------------------------------------------------------------------
def _check_dataset_id(dataset_id: str) -> str:
    if not isinstance(dataset_id, str) or not _DATASET_ID_RE.fullmatch(dataset_id):
        raise ValueError(f"--dataset-id must be a Minari id (namespace/)name-v<version>, e.g. {DEFAULT_DATASET_ID}, "
                         f"got {dataset_id!r}")
    return dataset_id


def datasets_root() -> Path:
    """Minari's datasets folder (``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``); refused
    inside this repository (datasets are data, not code)."""
    root = Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets").expanduser().resolve()
    if root == REPO_ROOT or REPO_ROOT in root.parents:
        raise ValueError(f"MINARI_DATASETS_PATH must be outside the repository {REPO_ROOT}, got {root}")
    return root


def _dataset_dir(dataset_id: str) -> Path:
    return datasets_root() / dataset_id


def _n_train_scenes() -> int:
    """Scenes of the training split, from the registration (without loading or simulating them)."""
    import gymnasium as gym

    import cloth_env  # noqa: F401
    from cloth_env.envs.variations import DEFAULT_SIZES

    n = gym.spec(ENV_ID).kwargs.get("num_variations")
    return int(n) if n is not None else DEFAULT_SIZES[SPLIT]


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _stats(rows: list[dict], eps: Sequence[tuple[int, int]]) -> dict:
    ret = [r["return"] for r in rows]
    return {"episodes": len(rows), "mean_return": float(np.mean(ret)) if rows else None,
            "mean_final_drape_score": float(np.mean([r["final_drape_score"] for r in rows])) if rows else None,
            "torn_episodes": int(sum(r["torn_total"] > 0 for r in rows)),
            "returns": ret, "seeds": [int(s) for s, _ in eps], "variations": [int(v) for _, v in eps]}


# -- build --------------------------------------------------------------------------------------------------
def _build_inputs(args: argparse.Namespace) -> dict:
    """The checked arguments of ``build`` and the loaded, checked planner files (nothing simulated)."""
    workers = check.integer("--workers", args.workers, 1, MAX_WORKERS)
    if args.ray_address is not None and not args.ray:
        raise ValueError("--ray-address needs --ray (it names the Ray cluster the replays run on)")
    dataset_id = _check_dataset_id(args.dataset_id)
    target = _dataset_dir(dataset_id)
    if target.exists() and not args.overwrite:
        raise ValueError(f"--dataset-id: a dataset {dataset_id} already exists at {target}; pass --overwrite to "
                         f"replace it (or choose another -v<version>)")
    plan = load_planner_files(args.planner)
    n = plan["actions"].shape[0]
    n_plan = check.integer("--plan-episodes", n if args.plan_episodes is None else args.plan_episodes, 0, n)
    n_random = check.integer("--random-episodes", n if args.random_episodes is None else args.random_episodes, 1, n)
    import gymnasium as gym

    import cloth_env  # noqa: F401

    horizon = gym.spec(ENV_ID).kwargs.get("horizon") or gym.spec(ENV_ID).max_episode_steps
    if plan["actions"].shape[1] != horizon:
        raise ValueError(f"--planner: the files' episodes have {plan['actions'].shape[1]} steps, {ENV_ID}'s have "
                         f"{horizon} (inconsistent horizons)")
    n_train = _n_train_scenes()
    bad = plan["variations"] >= n_train
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"--planner: {plan['files'][plan['file_index'][i]]} has scene {int(plan['variations'][i])}, "
                         f"but the training split has scenes 0..{n_train - 1}: planner files for the dataset must "
                         f"come from python -m agents.planner --variations train")
    return {"workers": workers, "dataset_id": dataset_id, "target": target, "plan": plan, "n": n, "n_plan": n_plan,
            "n_random": n_random, "n_train": n_train}


def _references(plan: dict, eps: list[tuple[int, int]], planner_rows: list[dict],
                random_rows: list[dict]) -> tuple[float, float]:
    """``(ref_min, ref_max)``: the random policy's and the planner's mean return, after checking that
    every planner episode replayed to its recorded score and tears (:class:`StaleError` if not)."""
    n = len(planner_rows)
    stale = [i for i, r in enumerate(planner_rows)
             if not abs(r["final_drape_score"] - plan["drape_score"][i]) <= SCORE_TOL
             or ("torn" in plan and r["torn_total"] != int(plan["torn"][i]))]
    if stale:
        lines = [f"  {plan['files'][plan['file_index'][i]]}: scene {eps[i][1]}, seed {eps[i][0]}: recorded score "
                 f"{plan['drape_score'][i]:.9f}" + (f", torn {int(plan['torn'][i])}" if "torn" in plan else "")
                 + f"; replayed {planner_rows[i]['final_drape_score']:.9f}, torn {planner_rows[i]['torn_total']}"
                 for i in stale[:5]]
        raise StaleError(f"{len(stale)} of {n} planner episodes do not replay to their recorded final drape score "
                         f"(tolerance {SCORE_TOL:g}) and springs torn:\n" + "\n".join(lines)
                         + "\nThe files are stale (made by other code, or on another split than --variations "
                           "train): re-run python -m agents.planner --variations train ... for them. No dataset "
                           "was written.")
    ref_min = float(np.mean([r["return"] for r in random_rows]))
    ref_max = float(np.mean([r["return"] for r in planner_rows]))
    if not ref_max > ref_min:
        raise StaleError(f"the planner's mean return {ref_max:.4f} is not above the random policy's {ref_min:.4f}: "
                         f"normalised scores would be meaningless")
    return ref_min, ref_max


def _teacher(plan: dict, n: int, n_random: int) -> tuple[dict, str]:
    """``(teacher metadata, dataset description)`` of the planner files."""
    configs = plan["config"]
    teacher = {
        "algorithm": "CEM over the handle's waypoints and speed, the simulator as its model (agents.planner)",
        "configs": [dict(zip(("population", "iterations", "elites", "horizon"), map(int, c))) for c in configs],
        "env_steps": int(plan["env_steps"].sum()),
        "env_steps_per_episode": [int(s) for s in plan["env_steps"]],
        "wall_s": float(plan["wall"].sum()) if "wall" in plan else None,
        "wall_s_per_episode": [float(w) for w in plan["wall"]] if "wall" in plan else None,
        "files": [str(Path(f).resolve()) for f in plan["files"]],
    }
    description = (f"{n} episodes of the CEM planner (agents.planner; {int(configs[0, 0])} candidates x "
                   f"{int(configs[0, 1])} iterations per episode{' in the first file' if len(configs) > 1 else ''}) "
                   f"in {ENV_ID} training scenes, replayed from their recorded seed and scene. The planner spent "
                   f"{teacher['env_steps']} env-steps"
                   + (f" and {teacher['wall_s']:.0f} s" if teacher["wall_s"] else "")
                   + f" on them. ref_min_score: mean return of uniform random actions ({n_random} episodes, same "
                   f"scenes and seeds); ref_max_score: the planner's mean return. Per-episode seed and scene: episode "
                   f"metadata 'seed' and 'options'. Details: metadata 'cloth_env'.")
    return teacher, description


def _write_dataset(inputs: dict, env, eps: list[tuple[int, int]], rows: tuple[list, list, list], refs: tuple[float, float],
                   run: Run, t0: float) -> tuple[dict, int]:
    """Write the Minari dataset of the planner episodes (``rows``: planner, scripted and random
    replays) with its metadata; ``(metadata, size in bytes)``. Nothing stays on disk if it fails."""
    import gymnasium as gym
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    dataset_id, target, plan, n = inputs["dataset_id"], inputs["target"], inputs["plan"], inputs["n"]
    n_plan, n_random = inputs["n_plan"], inputs["n_random"]
    planner_rows, scripted_rows, random_rows = rows
    ref_min, ref_max = refs
    buffers = [EpisodeBuffer(id=i, seed=int(s), options={"variation": int(v)}, observations=r["observations"],
                             actions=r["actions"], rewards=r["rewards"].tolist(),
                             terminations=r["terminations"].tolist(), truncations=r["truncations"].tolist(),
                             infos=r["infos"])
               for i, ((s, v), r) in enumerate(zip(eps, planner_rows))]
    if target.exists():  # --overwrite, checked above; only now that the new episodes are good
        import shutil

        shutil.rmtree(target)
    teacher, description = _teacher(plan, n, n_random)
    try:
        from importlib.metadata import version

        requirements = [f"cloth-env=={version('cloth-env')}", f"gymnasium=={gym.__version__}"]
    except Exception:  # not installed as a distribution
        requirements = [f"gymnasium=={gym.__version__}"]
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r".*(author_email|code_permalink).* is set to None")
            ds = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env, eval_env=env.spec, algorithm_name="CEM planner (agents.planner)",
                author="cloth-env", ref_min_score=ref_min, ref_max_score=ref_max,
                num_episodes_average_score=n_random, description=description, data_format="arrow",
                requirements=requirements)
        ds.storage.update_episode_metadata(
            [{"variation": int(v), "rewards_sum": r["return"], "final_drape_score": r["final_drape_score"],
              "planner_drape_score": float(plan["drape_score"][i]), "torn_total": r["torn_total"],
              "teacher_env_steps": int(plan["env_steps"][i]),
              "teacher_wall_s": float(plan["wall"][i]) if "wall" in plan else None,
              "planner_file": Path(plan["files"][plan["file_index"][i]]).name}
             for i, ((_, v), r) in enumerate(zip(eps, planner_rows))], range(n))
        build_wall = time.perf_counter() - t0
        meta = {"builder": "agents.dataset", "build_command": run.command, "provenance": run.header(),
                "env_id": ENV_ID, "env_kwargs": {"variations": SPLIT}, "split": SPLIT, "teacher": teacher,
                "references": {"planner": _stats(planner_rows, eps), "scripted": _stats(scripted_rows, eps[:n_plan]),
                               "random": _stats(random_rows, eps[:n_random])},
                "random_policy": f"uniform in [-1, 1]^3 from numpy default_rng([{RANDOM_STREAM}, seed, scene])",
                "scripted_policy": f"{ENV_ID} with action_base='scripted' and zero actions",
                "build_wall_s": build_wall}
        ds.storage.update_metadata({"cloth_env": meta})
        size = _du(target)
        meta["size_bytes"] = size
        ds.storage.update_metadata({"cloth_env": meta, "dataset_size": round(size / 1e6, 1)})
    except BaseException:
        import shutil

        shutil.rmtree(target, ignore_errors=True)  # no half-written dataset
        raise
    return meta, size


def build(args: argparse.Namespace, run: Run) -> dict:
    """``python -m agents.dataset build``: see the module docstring. Every argument is checked
    (and the planner files loaded and checked) before any env is made or episode simulated."""
    inputs = _build_inputs(args)
    plan, n, n_plan, n_random, n_train = (inputs[k] for k in ("plan", "n", "n_plan", "n_random", "n_train"))
    dataset_id, target = inputs["dataset_id"], inputs["target"]
    import minari  # noqa: F401  (a missing minari fails here, before any episode is simulated)

    t0 = time.perf_counter()
    env = _env("replay")  # the dataset's spaces and spec (loads, or on first use makes, the scenes)
    if len(env.unwrapped.variations) != n_train:
        raise RuntimeError(f"{ENV_ID} has {len(env.unwrapped.variations)} training scenes, expected {n_train}")
    eps = list(zip(plan["seeds"].tolist(), plan["variations"].tolist()))
    jobs = ([("planner", s, v, plan["actions"][i], True) for i, (s, v) in enumerate(eps)]
            + [("scripted", s, v, None, False) for s, v in eps[:n_plan]]
            + [("random", s, v, None, False) for s, v in eps[:n_random]])
    results = _run_all(jobs, inputs["workers"], args.ray, args.ray_address, not args.no_progress_bar)
    rows = results[:n], results[n:n + n_plan], results[n + n_plan:]
    ref_min, ref_max = _references(plan, eps, rows[0], rows[2])
    meta, size = _write_dataset(inputs, env, eps, rows, (ref_min, ref_max), run, t0)
    teacher = meta["teacher"]
    steps = int(sum(r["steps"] for r in rows[0]))
    summary = {"dataset_id": dataset_id, "path": str(target), "episodes": n, "steps": steps, "size_mb": size / 1e6,
               "build_wall_s": time.perf_counter() - t0, "teacher_env_steps": teacher["env_steps"],
               "teacher_wall_s": teacher["wall_s"], "ref_min_score": ref_min, "ref_max_score": ref_max,
               "scripted_mean_return": meta["references"]["scripted"]["mean_return"], "n_random": n_random,
               "n_plan": n_plan}
    scripted = "—" if summary["scripted_mean_return"] is None else f"{summary['scripted_mean_return']:.4f} ({n_plan})"
    teacher_wall = "—" if teacher["wall_s"] is None else f"{teacher['wall_s']:.0f}"
    print(f"{dataset_id}: {ENV_ID} training scenes, {len(plan['files'])} planner file(s), written to {target}\n")
    print("| episodes | steps | size on disk (MB) | build wall time (s) | teacher env-steps | teacher wall time (s) "
          "| ref_min_score (random, episodes) | ref_max_score (planner) | scripted plan mean return (episodes) |\n"
          "|---|---|---|---|---|---|---|---|---|\n"
          f"| {n} | {steps} | {summary['size_mb']:.1f} | {summary['build_wall_s']:.1f} | {teacher['env_steps']} | "
          f"{teacher_wall} | {ref_min:.4f} ({n_random}) | {ref_max:.4f} | {scripted} |")
    return summary


# -- check --------------------------------------------------------------------------------------------------
def check_dataset(dataset_id: str = DEFAULT_DATASET_ID, episode: int = 0) -> dict:
    """Load ``dataset_id`` with ``minari.load_dataset``, replay its episode ``episode`` from the
    recorded seed and scene with the stored actions, and compare the return, final drape score
    and observations with the stored ones. :class:`MissingError` (a ``ValueError``) if the
    dataset is absent, :class:`StaleError` if it does not replay; both name the build command."""
    dataset_id = _check_dataset_id(dataset_id)
    path = _dataset_dir(dataset_id)
    if not (path / "data").is_dir():
        raise MissingError(f"--dataset-id: no dataset {dataset_id} in {datasets_root()} (MINARI_DATASETS_PATH); "
                           f"make it with: {build_command(dataset_id)}")
    import minari

    ds = minari.load_dataset(dataset_id)
    meta = ds.storage.metadata.get("cloth_env")
    if not isinstance(meta, dict) or meta.get("builder") != "agents.dataset":
        raise ValueError(f"--dataset-id: {dataset_id} was not made by agents.dataset (no 'cloth_env' metadata); "
                         f"make it with: {build_command(dataset_id)} --overwrite")
    rebuild = f"{meta.get('build_command') or build_command(dataset_id)} --overwrite"
    episode = check.integer("--episode", episode, 0, ds.total_episodes - 1)
    import gymnasium as gym

    import cloth_env  # noqa: F401

    def plain(kwargs):  # as JSON stores them (tuples become lists)
        return json.loads(json.dumps(dict(kwargs), sort_keys=True, default=str))

    want = {**gym.spec(ENV_ID).kwargs, "variations": SPLIT}
    if ds.env_spec is None or ds.env_spec.id != ENV_ID or plain(ds.env_spec.kwargs) != plain(want):
        raise StaleError(f"{dataset_id} is stale: it was recorded in another {ENV_ID} than the registered one "
                         f"(its settings changed since); rebuild it with: {rebuild}")
    ep = ds[episode]
    emeta = next(iter(ds.storage.get_episode_metadata([int(ds.episode_indices[episode])])))
    seed, variation = int(emeta["seed"]), int(emeta["options"]["variation"])
    stored = float(np.sum(np.asarray(ep.rewards, dtype=np.float64)))
    got = run_episode("planner", seed, variation, ep.actions, record=True)
    obs_err = (float(np.abs(got["observations"] - ep.observations).max())
               if got["observations"].shape == ep.observations.shape else float("inf"))
    out = {"dataset_id": dataset_id, "episode": episode, "seed": seed, "variation": variation,
           "recorded_return": stored, "replayed_return": got["return"],
           "recorded_final_drape_score": float(ep.infos["drape_score"][-1]),
           "replayed_final_drape_score": got["final_drape_score"], "max_observation_error": obs_err,
           "episodes": ds.total_episodes, "steps": ds.total_steps,
           "ref_min_score": ds.storage.metadata.get("ref_min_score"),
           "ref_max_score": ds.storage.metadata.get("ref_max_score")}
    norm = float(minari.get_normalized_score(ds, np.array(stored)))
    print(f"{dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps; episode {episode} (scene {variation}, "
          f"seed {seed}): recorded return {stored:.6f}, replayed {got['return']:.6f}, normalised score {norm:.3f}, "
          f"largest observation difference {obs_err:.2g}")
    if not (abs(got["return"] - stored) <= SCORE_TOL and abs(got["final_drape_score"]
                                                              - out["recorded_final_drape_score"]) <= SCORE_TOL):
        raise StaleError(f"{dataset_id} is stale: episode {episode} replays to return {got['return']:.9f}, recorded "
                         f"{stored:.9f} (the simulator or the scenes changed since the build); rebuild it with: "
                         f"{rebuild}")
    return out


# -- command line -------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.dataset", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="replay planner .npz files into a Minari dataset")
    b.add_argument("--planner", nargs="+", required=True, metavar="NPZ",
                   help="agents.planner --out files made with --variations train (in order; each episode once)")
    b.add_argument("--plan-episodes", type=int, default=None, metavar="N",
                   help="episodes of the scripted plan, on the first N planner scenes and seeds (default: all; 0: "
                        "none); recorded in the metadata as a reference")
    b.add_argument("--random-episodes", type=int, default=None, metavar="N",
                   help="episodes of the random policy on the first N planner scenes and seeds (default: all); their "
                        "mean return is ref_min_score")
    b.add_argument("--dataset-id", default=DEFAULT_DATASET_ID, help=f"Minari id (default {DEFAULT_DATASET_ID})")
    b.add_argument("--workers", type=int, default=1, help="processes that replay episodes (1: this one; with --ray: "
                                                         "CPUs of the local Ray instance)")
    b.add_argument("--ray", action="store_true", help="replay in Ray tasks (a local instance unless --ray-address)")
    b.add_argument("--ray-address", default=None, help="with --ray: the cluster to join (e.g. auto, ray://head:10001)")
    b.add_argument("--overwrite", action="store_true", help="replace an existing dataset of this id (after the "
                                                           "replays succeeded)")
    b.add_argument("--no-progress-bar", action="store_true")
    add_md_argument(b)
    c = sub.add_parser("check", help="replay one stored episode and compare its return")
    c.add_argument("--dataset-id", default=DEFAULT_DATASET_ID)
    c.add_argument("--episode", type=int, default=0, help="index of the episode to replay")
    return p


def main(argv: list[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    if args.command == "check":
        return check_dataset(args.dataset_id, args.episode)
    run = Run("agents.dataset", argv)
    with run.capture() as printed:
        out = build(args, run)
    run.write(args.md, printed.getvalue())
    return out


if __name__ == "__main__":
    try:
        main()
    except (ValueError, StaleError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2 if isinstance(e, ValueError) else 1)
