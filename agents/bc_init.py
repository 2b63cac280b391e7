"""Behaviour cloning into a PPO run directory that ``train_ppo --init-from`` starts from.

The teacher holds one constant action per scene variation (``--teacher FILE.npz`` with an array
``action`` of shape (variations, action dim), row i for variation i), e.g. a fixed end offset per
scene with ``residual_after_plan=True`` (``docs/examples/end_offset_learnable.py --write-teacher``).
The script plays the teacher in the native batch env with VecNormalize gathering its statistics,
then fits a fresh PPO policy of the env's ``ppo.yml`` entry (and ``--params``): the mean action
to the teacher's action, and the value head to the discounted returns (normalised by the final
reward statistics). The log-std stays at ``log_std_init``. The run directory gets ``model.zip``,
``vecnormalize.pkl``, ``args.json`` and ``bc_stats.json`` (timings, losses)::

    NUMBA_NUM_THREADS=2 python -m agents.bc_init --teacher runs/end_offset_teacher.npz \\
        --env-kwargs variations=train action_base=scripted residual_after_plan=true --run-name bc
    python -m agents.train_ppo --init-from runs/bc --env-kwargs ...   # the same kwargs
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/bc_init.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize
from tqdm.auto import tqdm

from agents import common
from agents.teacher import fit_policy

# The id whose teacher file exists (docs/examples/end_offset_learnable.py builds v1 envs only), not a
# version rule: the default of --env.
ORACLE_ENV_ID = "ClothDrag-v1"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", required=True, help=".npz with `action` (variations, action dim)")
    p.add_argument("--env", default=ORACLE_ENV_ID,
                   help=f"registered ClothDrag env id (default {ORACLE_ENV_ID}: the end-offset oracle it clones, "
                        f"docs/examples/end_offset_learnable.py --write-teacher, exists for v1 only; v2 has no "
                        f"target drape to offset the plan's end towards)")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW", help="env keyword arguments key=value")
    p.add_argument("--params", nargs="+", default=None, metavar="KW",
                   help="ppo.yml overrides key=value (policy_kwargs, gamma, normalize: as train_ppo)")
    p.add_argument("--conf", default=str(common.DEFAULT_HYPERPARAMS), help="hyperparameter yml")
    p.add_argument("--n-envs", type=int, default=32, help="cloths in the batch env while collecting")
    p.add_argument("--episodes", type=int, default=1024, help="teacher episodes to record")
    p.add_argument("--epochs", type=int, default=20, help="passes over the recorded steps")
    p.add_argument("--batch-size", type=int, default=1024)
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate of the fit")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-dir", default="runs")
    p.add_argument("--run-name", required=True)
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bars (collection, fit)")
    return p


def _positive(name: str, value, kind=int) -> None:
    if not isinstance(value, kind) or value <= 0:
        raise ValueError(f"{name} must be a positive {kind.__name__}, got {value!r}")


def load_teacher(path: str, n_variations: int, action_dim: int) -> np.ndarray:
    if not Path(path).is_file():
        raise ValueError(f"--teacher {path!r}: no such file")
    with np.load(path) as z:
        if "action" not in z:
            raise ValueError(f"--teacher {path!r} has no array 'action'")
        a = np.asarray(z["action"], dtype=np.float64)
    if a.shape != (n_variations, action_dim):
        raise ValueError(f"--teacher {path!r}: action must have shape ({n_variations}, {action_dim}) "
                         f"(variations, action dim), got {a.shape}")
    if not np.isfinite(a).all() or np.abs(a).max() > 1:
        raise ValueError(f"--teacher {path!r}: actions must be finite and in [-1, 1]")
    return a


def collect(venv: VecNormalize, teacher: np.ndarray, episodes: int, progress: bool = True):
    """Raw observations, teacher actions, raw rewards, episode ids and scene variations of the
    steps of ``episodes`` episodes (each sub-env draws its scenes as in training)."""
    n = venv.num_envs
    obs_l, act_l, rew_l, ep_l, var_l = [], [], [], [], []
    ep = np.arange(n)
    next_ep, done_eps = n, 0
    venv.reset()
    raw = venv.get_original_obs()
    bar = tqdm(total=episodes, unit="episode", desc="bc: teacher episodes", disable=not progress)
    while done_eps < episodes:
        var = np.asarray(venv.get_attr("variation"))
        a = teacher[var]
        var_l.append(var)
        obs_l.append(raw)
        act_l.append(a)
        ep_l.append(ep.copy())
        _, _, dones, _ = venv.step(a.astype(np.float32))  # updates VecNormalize's statistics
        rew_l.append(venv.get_original_reward())
        raw = venv.get_original_obs()
        for i in np.flatnonzero(dones):
            ep[i], next_ep = next_ep, next_ep + 1
            done_eps += 1
            bar.update(int(done_eps <= episodes))
    bar.close()
    obs, act, rew, eps, var = (np.concatenate(v) for v in (obs_l, act_l, rew_l, ep_l, var_l))
    keep = eps < episodes  # drop the unfinished episodes
    return obs[keep], act[keep], rew[keep], eps[keep], var[keep]


def discounted_returns(rew: np.ndarray, eps: np.ndarray, gamma: float) -> np.ndarray:
    """Return-to-go within each episode; ``rew`` and ``eps`` in step order per episode."""
    out = np.zeros_like(rew)
    for e in np.unique(eps):
        idx = np.flatnonzero(eps == e)
        g = 0.0
        for k in idx[::-1]:
            g = rew[k] + gamma * g
            out[k] = g
    return out


def main(argv: list[str] | None = None) -> Path:
    args = build_parser().parse_args(argv)
    for name in ("n_envs", "episodes", "epochs", "batch_size"):
        _positive(f"--{name.replace('_', '-')}", getattr(args, name))
    _positive("--lr", args.lr, float)
    env_id = args.env
    env_kwargs = common.parse_kwargs(args.env_kwargs)
    entry = {**common.load_hyperparams(env_id, args.conf), **common.parse_kwargs(args.params, "--params")}
    script, ppo_kwargs = common.split_hyperparams(entry)
    norm = script["normalize"]
    if norm is None:
        raise ValueError("bc_init needs a normalize entry (its statistics are saved with the model)")
    gamma = float(ppo_kwargs.get("gamma", 0.99))
    run = Path(args.log_dir) / args.run_name
    run.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(args.seed)

    t0 = time.perf_counter()
    venv = VecNormalize(common.make_vec_env(env_id, args.n_envs, env_kwargs, vec="native"), gamma=gamma, **norm)
    venv.seed(args.seed)
    n_var = len(venv.get_attr("variations")[0] or [])
    if n_var == 0:
        raise ValueError("bc_init needs an env with variations (the teacher acts per variation)")
    teacher = load_teacher(args.teacher, n_var, venv.action_space.shape[0])
    obs, act, rew, eps, var = collect(venv, teacher, args.episodes, not args.no_progress_bar)
    t_collect = time.perf_counter() - t0

    venv.training = False
    x = torch.as_tensor(venv.normalize_obs(obs), dtype=torch.float32)
    ret = discounted_returns(venv.normalize_reward(rew), eps, gamma)
    y_a, y_v = torch.as_tensor(act, dtype=torch.float32), torch.as_tensor(ret, dtype=torch.float32)
    model = PPO(script["policy"], venv, seed=args.seed, device="cpu", **ppo_kwargs)
    t1 = time.perf_counter()
    losses = fit_policy(model.policy, x, y_a, y_v, args.epochs, args.batch_size, args.lr,
                        progress=not args.no_progress_bar)
    t_fit = time.perf_counter() - t1
    model.save(run / common.MODEL_FILE)
    venv.save(str(run / common.VECNORM_FILE))
    venv.close()
    stats = {"argv": ["agents.bc_init", *(sys.argv[1:] if argv is None else argv)], "env": env_id,
             "env_kwargs": env_kwargs, "episodes": args.episodes, "steps": int(len(x)),
             "episodes_per_variation": np.bincount(var[np.unique(eps, return_index=True)[1]],
                                                   minlength=n_var).tolist(),
             "collect_s": round(t_collect, 1), "fit_s": round(t_fit, 1),
             "action_mse": [round(a, 6) for a, _ in losses], "value_mse": [round(v, 6) for _, v in losses]}
    (run / "bc_stats.json").write_text(json.dumps(stats, indent=2))
    # a run directory like train_ppo's, so that --init-from and agents.evaluate read its settings
    with open(run / common.ARGS_FILE, "w") as f:
        json.dump({"env": env_id, "env_kwargs": env_kwargs, "hyperparams": entry, "seed": args.seed,
                   "vec": "native", "n_envs": args.n_envs, "argv": stats["argv"], "flags": vars(args),
                   "behaviour_cloning": True}, f, indent=2)
    print(f"bc: {len(x)} steps of {args.episodes} episodes in {t_collect:.0f} s, fit in {t_fit:.0f} s; "
          f"action MSE {losses[0][0]:.4g} → {losses[-1][0]:.4g}, value MSE {losses[0][1]:.4g} → {losses[-1][1]:.4g} → {run}")
    return run


if __name__ == "__main__":
    sys.exit(common.cli_main(main))
