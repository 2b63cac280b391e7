"""The planner as a teacher: its episodes as the residual policy's targets, and a behaviour-cloning
term that keeps PPO fine-tuning close to them (issue 44).

A planner episode (``agents.planner --variations train --out F.npz``) is a sequence of handle
commands ``v_t`` (the env's action: velocity / max speed) from a known start (seed, scene). A
residual policy (``action_base="scripted"``) instead asks for the handle's *position* after each
step, as an offset from the plan's reference handle: ``goal = ref_{t+1} + residual_scale · a``. So
the residual that makes the handle follow the planner is

    a_t = (handle_t + v_t · max_handle_speed · dt − ref_{t+1}) / residual_scale,

where ``ref`` follows the scripted plan alone from where the handle starts (as
:func:`cloth_env.envs.task.residual_action` moves it). :func:`planner_residuals` replays every
planner episode that way in the native vector env and records the observations, those residuals
and the rewards; a replayed episode ends on the planner's own final score when no residual is
clipped (``|a| ≤ 1``: the planner's path stays within ``residual_scale`` of the plan's, per axis),
and the function reports how often one was.

:class:`BCTerm` is the DAPG-style term (Rajeswaran et al. 2018) for fine-tuning: after each PPO
update it takes a few gradient steps on ``weight · MSE(mean action, teacher residual)`` over
minibatches of the recorded steps, the weight decaying by ``decay`` per update, so the policy
starts as the clone and is free to leave it as PPO finds better.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import cloth_env  # noqa: F401  (registers the ids)
from cloth_env.envs import task
from cloth_env.sim import _validate as check

PLANNER_COMMAND = ("python -m agents.planner --variations train --seed0 5000 --first F --episodes 10 "
                   "--out runs/planner_train/train_FFF.npz (runs/planner_train/loop.sh runs every chunk)")


def expand(patterns) -> list[str]:
    """The planner files of ``patterns`` (paths or globs), sorted; an error naming the command
    that makes them when none exist."""
    import glob

    patterns = [patterns] if isinstance(patterns, (str, Path)) else list(patterns or [])
    files = sorted({f for pat in patterns for f in glob.glob(str(pat))})
    if not files:
        raise ValueError(f"teacher: no planner file matches {[str(p) for p in patterns]}; make them with "
                         f"{PLANNER_COMMAND}")
    return files


def load_planner(paths) -> dict[str, np.ndarray]:
    """The episodes of one or more ``agents.planner --out`` files, joined and checked
    (:func:`agents.dataset.load_planner_files`: one loader for the teacher and the dataset)."""
    from agents import dataset

    return dataset.load_planner_files(paths)


def reset_each(venv, seeds, scenes) -> np.ndarray:
    """Sub-env ``i`` of the native vector env from ``reset(seed=seeds[i])`` in scene ``scenes[i]``;
    the observations."""
    b = len(seeds)
    obs = None
    for i in range(b):
        mask = np.arange(b) == i
        obs, _ = venv.reset(seed=[int(seeds[i]) if m else None for m in mask],
                            options={"reset_mask": mask, "variation": int(scenes[i])})
    return obs


def lowpass_noise(rng: np.random.Generator, shape: tuple[int, ...], std: float, alpha: float = 0.98) -> np.ndarray:
    """Smooth noise (..., T, D): white noise through ``y = α y + (1 − α) w`` along T, started in
    its stationary distribution, with standard deviation ``std`` (noise_probe's ``lowpass``)."""
    w = rng.standard_normal(shape) * std * np.sqrt((1 + alpha) / (1 - alpha))
    y = np.empty(shape)
    prev = w[..., 0, :] * np.sqrt((1 - alpha) / (1 + alpha))
    for t in range(shape[-2]):
        prev = alpha * prev + (1 - alpha) * w[..., t, :]
        y[..., t, :] = prev
    return y


def planner_residuals(env_id: str, env_kwargs: dict, data: dict, n_envs: int = 32, progress: bool = True,
                      copies: int = 0, noise: float = 0.0, seed: int = 0) -> dict:
    """Every planner episode of ``data`` (:func:`load_planner`) replayed as residual actions in
    ``gym.make_vec(env_id, vectorization_mode="vector_entry_point", **env_kwargs)`` (which must have
    ``action_base="scripted"`` and the planner's scenes).

    With ``copies`` > 0, each episode is also replayed ``copies`` times with smooth noise of std
    ``noise`` (m, :func:`lowpass_noise`) added to the executed residual, and labelled with the
    residual that leads back to the planner's own path (DART, Laskey et al. 2017: the teacher's
    answer in the states a clone's errors lead to). Returns the steps in replay order: ``obs``
    (raw), ``action`` (the labels, clipped to [-1, 1]), ``reward``, ``episode``, ``copy``, ``replay``,
    ``variation``, ``done`` (the replay's last step), and per episode ``score`` (the noise-free
    replay's final drape score), ``planner_score`` (the file's) and ``clipped`` (its steps whose
    residual was clipped)."""
    if env_kwargs.get("action_base") != "scripted":
        raise ValueError("the planner teacher needs residual actions: env_kwargs must set action_base='scripted'")
    copies = check.integer("teacher_copies", copies, 0, 64)
    noise = check.non_negative("teacher_noise", noise)
    n_ep = data["actions"].shape[0]
    items = np.array([(e, c) for c in range(copies + 1) for e in range(n_ep)], dtype=np.int64)
    b = min(check.integer("n_envs", n_envs, 1, 4096), len(items))
    venv = gym.make_vec(env_id, num_envs=b, vectorization_mode="vector_entry_point", **env_kwargs)
    u = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    if u.variations is None or data["variations"].max() >= len(u.variations):
        raise ValueError("the planner's scenes are training-scene indices: env_kwargs must set variations='train'")
    cfg, h, scale = u.cfg, u.model.handle, u.options.residual_scale
    lo_ws, hi_ws = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    step = cfg.max_handle_speed * cfg.dt
    horizon = data["actions"].shape[1]
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {k: [] for k in ("obs", "action", "reward", "episode", "copy", "variation", "done")}
    score, clipped = np.zeros(n_ep), np.zeros(n_ep, dtype=np.int64)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(items), unit="episode", desc="teacher: planner episodes", disable=not progress)
    for lo in range(0, len(items), b):
        chunk = items[lo: lo + b]
        k = len(chunk)
        chunk = np.resize(chunk, (b, 2))  # a short last chunk repeats its items (not recorded)
        ep, cp = chunk[:, 0], chunk[:, 1]
        obs = reset_each(venv, data["seeds"][ep], data["variations"][ep])
        wps = np.stack([task.scripted_waypoints(u.variations.config(int(s))) for s in data["variations"][ep]])
        ref, index = u.state.x[:, h].astype(np.float64), np.zeros(b, dtype=np.int64)
        path = ref.copy()  # the planner's own handle path (open loop), for the noisy replays' labels
        z = lowpass_noise(rng, (b, horizon, 3), noise / scale) * (cp > 0)[:, None, None]
        live = np.arange(b) < k
        exact = live & (cp == 0)
        for t in range(horizon):
            base, index = task.scripted_action(ref, index, wps, cfg.scripted_speed, cfg)
            ref = ref + base * step
            v = data["actions"][ep, t]
            # the noise-free replay follows the planner from the handle itself (exactly, bit for
            # bit in the actions); a noisy one is sent back to the planner's path
            start = np.where((cp == 0)[:, None], u.state.x[:, h], path)
            want = (start + v * step - ref) / scale
            path = np.clip(path + v * step, lo_ws, hi_ws)
            label = np.clip(want, -1.0, 1.0)
            np.add.at(clipped, ep[exact], (np.abs(want[exact]) > 1.0 + 1e-9).any(-1))
            nxt, r, term, trunc, info = venv.step(np.clip(label + z[:, t], -1.0, 1.0))
            for name, val in (("obs", obs), ("action", label), ("reward", r), ("episode", ep), ("copy", cp),
                              ("variation", data["variations"][ep]), ("done", term | trunc)):
                rows[name].append(np.asarray(val)[live])
            score[ep[exact]] = info["drape_score"][exact]
            live &= ~(term | trunc)
            exact &= live
            obs = nxt
            if not live.any():
                break
        bar.update(k)
    bar.close()
    venv.close()
    out = {name: np.concatenate(v) for name, v in rows.items()}
    order = np.lexsort((out["episode"], out["copy"]))  # replay after replay (steps stay in time order)
    out = {name: v[order] for name, v in out.items()}
    out["replay"] = out["copy"] * n_ep + out["episode"]
    out.update(score=score, planner_score=data["drape_score"].astype(np.float64), clipped=clipped)
    return out


class BCTerm(BaseCallback):
    """After every PPO rollout's update, ``steps`` minibatch gradient steps on
    ``weight · MSE(policy mean, teacher action)`` over the recorded teacher steps (observations
    normalised by the run's current ``VecNormalize`` statistics); ``weight`` decays by ``decay``
    per update. Logs ``teacher/bc_mse`` and ``teacher/bc_weight``."""

    def __init__(self, obs: np.ndarray, actions: np.ndarray, weight: float = 1.0, decay: float = 0.98,
                 steps: int = 8, batch_size: int = 1024, seed: int = 0) -> None:
        super().__init__()
        check.positive("bc_weight", weight)
        check.in_range("bc decay", decay, 0.0, 1.0)
        check.integer("bc steps", steps, 1, 10_000)
        check.integer("bc batch size", batch_size, 1, 1 << 20)
        if obs.shape[0] != actions.shape[0] or obs.shape[0] == 0:
            raise ValueError(f"the teacher's observations and actions must be as many and non-empty, got "
                             f"{obs.shape[0]} and {actions.shape[0]}")
        self.obs, self.actions = np.asarray(obs, dtype=np.float64), np.asarray(actions, dtype=np.float32)
        self.weight0, self.decay, self.steps, self.batch_size = float(weight), float(decay), steps, batch_size
        self.weight = self.weight0
        self.rng = np.random.default_rng(seed)
        self.last_mse = float("nan")

    def _on_step(self) -> bool:
        return True

    def _normalise(self, obs: np.ndarray) -> np.ndarray:
        venv = self.model.get_env()
        while venv is not None and not hasattr(venv, "normalize_obs"):
            venv = getattr(venv, "venv", None)
        return obs if venv is None else venv.normalize_obs(obs)

    def bc_update(self) -> float:
        """One round of the term's gradient steps; the mean MSE before each step."""
        import torch

        pol = self.model.policy
        pol.set_training_mode(True)
        tot = 0.0
        for _ in range(self.steps):
            i = self.rng.integers(self.obs.shape[0], size=min(self.batch_size, self.obs.shape[0]))
            x = torch.as_tensor(self._normalise(self.obs[i]), dtype=torch.float32)
            y = torch.as_tensor(self.actions[i])
            mean = pol.get_distribution(x).distribution.mean
            loss = ((mean - y) ** 2).mean()
            pol.optimizer.zero_grad()
            (self.weight * loss).backward()
            torch.nn.utils.clip_grad_norm_(pol.parameters(), self.model.max_grad_norm)
            pol.optimizer.step()
            tot += loss.item()
        pol.set_training_mode(False)
        return tot / self.steps

    def _on_rollout_end(self) -> None:
        # called before PPO's update of this rollout; the term's steps come first, then PPO's.
        # The weight follows the updates done so far (a resumed run continues the decay).
        updates = self.model.num_timesteps // (self.model.n_steps * self.model.n_envs) - 1
        self.weight = self.weight0 * self.decay ** max(updates, 0)
        self.last_mse = self.bc_update()
        self.logger.record("teacher/bc_mse", self.last_mse)
        self.logger.record("teacher/bc_weight", self.weight)


def running_stats(obs: np.ndarray, reward: np.ndarray, done: np.ndarray, gamma: float):
    """``VecNormalize``'s observation and return statistics as they would be after the recorded
    steps (``obs``, ``reward`` and ``done`` in episode order, one episode after another)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    obs_rms, ret_rms = RunningMeanStd(shape=obs.shape[1:]), RunningMeanStd(shape=())
    obs_rms.update(obs)
    ret, g = np.zeros_like(reward, dtype=np.float64), 0.0
    for i, (r, d) in enumerate(zip(reward, done)):
        g = g * gamma + r
        ret[i] = g
        if d:
            g = 0.0
    ret_rms.update(ret)
    return obs_rms, ret_rms


def fit_policy(policy, x: np.ndarray, y_action: np.ndarray, y_value: np.ndarray, epochs: int, batch_size: int,
               lr: float, progress: bool = False) -> list[tuple[float, float]]:
    """Behaviour cloning of an SB3 actor-critic ``policy``: its mean action to ``y_action`` and its
    value to ``y_value`` (MSE, Adam) on the normalised observations ``x``; the log-std stays.
    Returns the (action, value) MSE of each epoch."""
    import torch
    from tqdm.auto import tqdm

    x, y_a, y_v = (torch.as_tensor(np.asarray(v), dtype=torch.float32) for v in (x, y_action, y_value))
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=lr)
    losses = []
    for _ in tqdm(range(epochs), unit="epoch", desc="bc: fit", disable=not progress):
        perm = torch.randperm(len(x))
        tot_a = tot_v = 0.0
        for b in perm.split(batch_size):
            latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(x[b]))
            loss_a = ((policy.action_net(latent_pi) - y_a[b]) ** 2).mean()
            loss_v = ((policy.value_net(latent_vf).squeeze(-1) - y_v[b]) ** 2).mean()
            opt.zero_grad()
            (loss_a + loss_v).backward()
            opt.step()
            tot_a += loss_a.item() * len(b)
            tot_v += loss_v.item() * len(b)
        losses.append((tot_a / len(x), tot_v / len(x)))
    return losses


def tolerance(files, episodes: int, copies: int, noises, n_envs: int = 64, seed: int = 0) -> list[dict]:
    """How far can a policy stray from the planner's paths before the cloth tears? The first
    ``episodes`` planner episodes of ``files``, each replayed ``copies`` times per std in ``noises``
    (m) with smooth noise on the handle, sent back towards the planner's path (the DART replays of
    :func:`planner_residuals`); a replay that ends before the horizon tore (or went unstable)."""
    data = load_planner(expand(files))
    n = check.integer("--episodes", episodes, 1, int(data["seeds"].size))
    check.integer("--copies", copies, 1, 64)
    noises = [check.in_range("--noise", float(s), 0.0, 0.5) for s in noises]
    per_file = ("config", "files")
    data = {k: v if k in per_file else v[:n] for k, v in data.items()}
    kwargs = {"variations": "train", "obs_frame": "sphere", "action_base": "scripted", "residual_scale": 0.3}
    horizon, rows = data["actions"].shape[1], []
    for s in noises:
        rec = planner_residuals("ClothDrag-v2", kwargs, data, n_envs=n_envs, progress=False, copies=copies,
                                noise=s, seed=seed)
        length = np.bincount(rec["replay"], minlength=n * (copies + 1))
        rows.append({"noise_m": s, "torn": int((length[n:] < horizon).sum()), "replays": n * copies,
                     "exact_torn": int((length[:n] < horizon).sum()), "exact": n})
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.teacher tolerance``: :func:`tolerance` as a table."""
    import argparse

    from cloth_env.bench.report import Run, add_md_argument

    p = argparse.ArgumentParser(prog="python -m agents.teacher", description=tolerance.__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("tolerance", help="tears of the planner's paths under smooth deviations")
    t.add_argument("--planner", nargs="+", default=["runs/planner_train/train_*.npz"], help="planner files or globs")
    t.add_argument("--episodes", type=int, default=40, help="the first N planner episodes")
    t.add_argument("--copies", type=int, default=4, help="noisy replays per episode and noise level")
    t.add_argument("--noise", type=float, nargs="+", default=[0.005, 0.01, 0.02], help="smooth noise std (m)")
    add_md_argument(t)
    args = p.parse_args(argv)
    report = Run("agents.teacher", argv).tee()
    rows = tolerance(args.planner, args.episodes, args.copies, args.noise)
    print(f"ClothDrag-v2 + action_base='scripted', residual_scale=0.3; the first {args.episodes} planner episodes "
          f"(training scenes), {args.copies} replays each with low-pass noise (α = 0.98) on the handle, labelled "
          f"back to the planner's path\n")
    print("| smooth noise std (cm) | noisy replays torn | noise-free replays torn |\n|---|---|---|")
    for r in rows:
        print(f"| {r['noise_m'] * 100:.1f} | {r['torn']}/{r['replays']} ({r['torn'] / r['replays']:.0%}) | "
              f"{r['exact_torn']}/{r['exact']} |")
    report.finish(args.md)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
