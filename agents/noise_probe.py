"""Tears against exploration noise: the scripted plan plus residual noise of each kind, on training
scenes (issue 44, section 1).

A residual policy (``action_base="scripted"``) puts the handle at ``plan + residual_scale · a``. The
probe replaces the policy by pure exploration noise ``a`` of one kind, at a matched per-step
standard deviation ``sigma`` (m, of the handle's offset from the plan's path), and plays one
episode in each of the first ``--scenes`` training scenes (seeds ``seed0 + scene``: the same start
states for every row, so rows are paired). Kinds:

=============  ===================================================================================
``white``      Gaussian, new at every 50 ms step (PPO's default exploration)
``gsde``       SB3's generalised state-dependent exploration (``use_sde=True``) from a fresh PPO
               policy with a zero mean: the noise matrix is drawn every ``sde_sample_freq`` steps
               (``gsde4``, ``gsde16``; ``gsde0``: once per episode), the noise is
               ``features(obs) · matrix``; its log-std is calibrated so the per-step std is ``sigma``
``pink``       1/f noise over the episode (``colorednoise``, β = 1; the noise of ``pink-noise-rl``)
``red``        1/f² (Brownian-like) noise over the episode (β = 2)
``lowpass``    white noise through a first-order filter ``y = α y + (1 − α) w`` (``lowpass0.9``,
               ``lowpass0.98``), its gain set so the filtered std is ``sigma``
=============  ===================================================================================

Per row: torn episodes, the largest strain of any spring over the episode (median and max over
episodes), where the first torn spring sits (within 2 grid cells of the handle, of the pinned
corner, or elsewhere), and how far the handle strays from the plan's own path (cm; the plan's
episode from the same start, played alongside)::

    python -m agents.noise_probe --scenes 32 --sigmas 0.015 0.045 0.09 --md docs/results/noise_probe_v2.md
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401  (registers the ids)
from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim import _validate as check

from agents.teacher import reset_each

KINDS = ("white", "gsde0", "gsde4", "gsde16", "pink", "red", "lowpass0.9", "lowpass0.98")


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"--kinds: unknown noise kind {kind!r}; allowed: {', '.join(KINDS)}")
    return kind


def episode_noise(kind: str, sigma_a: float, shape: tuple[int, int, int], rng: np.random.Generator) -> np.ndarray:
    """Open-loop noise (B, T, 3) of a kind that does not depend on the observation, with per-step
    standard deviation ``sigma_a`` (action units)."""
    b, t, d = shape
    if kind == "white":
        return sigma_a * rng.standard_normal(shape)
    if kind in ("pink", "red"):
        import colorednoise

        beta = 1.0 if kind == "pink" else 2.0
        seed = int(rng.integers(2**31))
        z = colorednoise.powerlaw_psd_gaussian(beta, (b, d, t), random_state=seed)  # unit std per series
        return sigma_a * np.moveaxis(z, -1, 1)
    if kind.startswith("lowpass"):
        alpha = float(kind[len("lowpass"):])
        w = rng.standard_normal(shape) * sigma_a * np.sqrt((1 + alpha) / (1 - alpha))
        y = np.zeros(shape)
        prev = w[:, 0] * np.sqrt((1 - alpha) / (1 + alpha))  # start in the stationary distribution
        for i in range(t):
            prev = alpha * prev + (1 - alpha) * w[:, i]
            y[:, i] = prev
        return y
    raise ValueError(kind)


class GSDENoise:
    """gSDE exploration of a fresh SB3 actor-critic policy (``use_sde=True``, PPO's default MLP)
    whose mean action is zero (its ``action_net`` zeroed), on observations normalised as training
    normalises them (running mean and variance, as ``VecNormalize``)."""

    def __init__(self, observation_space, action_space, sample_freq: int, seed: int) -> None:
        import torch
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        torch.manual_seed(seed)
        self.sample_freq = sample_freq
        self.rms = RunningMeanStd(shape=observation_space.shape)
        self.policy = ActorCriticPolicy(observation_space, action_space, lambda _: 0.0, use_sde=True,
                                        log_std_init=0.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))
        with torch.no_grad():
            self.policy.action_net.weight.zero_()
            self.policy.action_net.bias.zero_()
        self.torch = torch

    def set_std(self, log_std: float) -> None:
        with self.torch.no_grad():
            self.policy.log_std.fill_(log_std)

    def reset(self, num_envs: int) -> None:
        self.policy.reset_noise(num_envs)

    def __call__(self, t: int, obs: np.ndarray) -> np.ndarray:
        if self.sample_freq > 0 and t > 0 and t % self.sample_freq == 0:
            self.policy.reset_noise(obs.shape[0])
        self.rms.update(obs)
        o = np.clip((obs - self.rms.mean) / np.sqrt(self.rms.var + 1e-8), -10.0, 10.0)
        with self.torch.no_grad():
            a = self.policy.get_distribution(self.torch.as_tensor(o, dtype=self.torch.float32)).get_actions()
        return a.numpy().astype(np.float64)


def _grid_place(model, spring: int, rows: int, cols: int) -> str:
    """Where a spring sits: within 2 grid cells of the handle, of a pinned corner, or elsewhere."""
    a, b = model.springs[spring]
    rc = np.array([[a // cols, a % cols], [b // cols, b % cols]], dtype=float).mean(0)
    h = model.handle
    if np.abs(rc - [h // cols, h % cols]).max() <= 2:
        return "handle"
    for p in np.atleast_1d(model.pinned):
        if p != h and np.abs(rc - [p // cols, p % cols]).max() <= 2:
            return "pin"
    return "elsewhere"


def play(venv, seeds, scenes, horizon: int, noise) -> dict:
    """One episode per sub-env, residual actions from ``noise(t, obs)`` (B, 3). Returns per-episode
    torn springs, largest strain, first torn spring (or -1), handle path (B, T, 3), final score."""
    u = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    m = u.model
    b = u.num_envs
    obs = reset_each(venv, seeds, scenes)
    sa, sb = m.springs[:, 0], m.springs[:, 1]
    live = np.ones(b, dtype=bool)
    torn = np.zeros(b, dtype=np.int64)
    first_torn = np.full(b, -1, dtype=np.int64)
    strain = np.zeros(b)
    score = np.zeros(b)
    path = np.zeros((b, horizon, 3))
    length = np.full(b, horizon, dtype=np.int64)
    for t in range(horizon):
        a = noise(t, obs)
        a[~live] = 0.0
        obs, _, term, trunc, info = venv.step(a)
        x, alive = u.state.x, u.state.alive
        path[:, t] = x[:, m.handle]
        s = (np.linalg.norm(x[:, sa] - x[:, sb], axis=-1) / m.rest_length - 1.0) * alive
        strain = np.where(live, np.maximum(strain, s.max(-1)), strain)
        dead = (alive < 0.5) & live[:, None]
        new = dead.any(-1) & (first_torn < 0)
        first_torn[new] = np.argmax(dead[new], axis=-1)
        torn = np.where(live, info["torn_total"], torn)
        score = np.where(live, info["drape_score"], score)
        length[live & (term | trunc)] = t + 1
        live &= ~(term | trunc)
        if not live.any():
            break
    return {"torn": torn, "strain": strain, "first_torn": first_torn, "path": path, "score": score,
            "length": length}


def stray_cm(out: dict, plan: dict) -> np.ndarray:
    """Distance (cm) of the handle from the plan's handle at the same step, over the steps both
    episodes ran (a torn episode ends early)."""
    d = 100 * np.linalg.norm(out["path"] - plan["path"], axis=-1)
    steps = np.arange(d.shape[1])[None] < np.minimum(out["length"], plan["length"])[:, None]
    return d[steps]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ClothDrag-v2")
    p.add_argument("--scenes", type=int, default=32, help="training scenes 0..n-1, one episode each")
    p.add_argument("--seed0", type=int, default=5000, help="episode i starts from reset(seed=seed0 + i)")
    p.add_argument("--sigmas", type=float, nargs="+", default=[0.015, 0.045, 0.09],
                   help="per-step std of the handle's offset from the plan's path (m)")
    p.add_argument("--kinds", nargs="+", default=list(KINDS), help=f"noise kinds among {', '.join(KINDS)}")
    p.add_argument("--residual-scale", type=float, default=0.2,
                   help="residual_scale of the env (m): the largest offset per axis; sigma / scale is the action std")
    p.add_argument("--seed", type=int, default=0, help="the noise's own stream")
    add_md_argument(p)
    args = p.parse_args(argv)
    kinds = [check_kind(k) for k in args.kinds]
    check.integer("--scenes", args.scenes, 1, 500)
    check.in_range("--residual-scale", args.residual_scale, 1e-3, 0.5)
    for s in args.sigmas:
        check.in_range("--sigmas", s, 1e-4, args.residual_scale)
    run = Run("agents.noise_probe", argv).tee()
    kw = dict(variations="train", obs_frame="sphere", action_base="scripted", residual_scale=args.residual_scale)
    venv = gym.make_vec(args.env, num_envs=args.scenes, vectorization_mode="vector_entry_point", **kw)
    u = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    horizon = u.horizon or u.max_episode_steps
    cfg = u.cfg
    seeds, scenes = args.seed0 + np.arange(args.scenes), np.arange(args.scenes)
    rng = np.random.default_rng(args.seed)
    zero = lambda t, obs: np.zeros((args.scenes, 3))  # noqa: E731
    plan = play(venv, seeds, scenes, horizon, zero)
    rows = [("the plan", "–", plan, None)]
    for kind in kinds:
        gsde = None
        if kind.startswith("gsde"):
            gsde = GSDENoise(venv.single_observation_space, venv.single_action_space, int(kind[4:]), args.seed)
            gsde.reset(args.scenes)  # calibrate: the std of the noise at log_std 0, then shift
            pilot = np.concatenate([gsde(t, obs) for t, obs in
                                    enumerate(_obs_stream(venv, seeds, scenes, min(horizon, 40)))])
            base = float(pilot.std())
        for sigma in args.sigmas:
            sa = sigma / args.residual_scale
            if gsde is not None:
                gsde.set_std(float(np.log(sa / base)))
                gsde.reset(args.scenes)
                noise = gsde
            else:
                z = episode_noise(kind, sa, (args.scenes, horizon, 3), rng)
                noise = lambda t, obs, z=z: z[:, t].copy()  # noqa: E731
            out = play(venv, seeds, scenes, horizon, noise)
            rows.append((kind, f"{100 * sigma:.1f}", out, sa))
    rc = cfg.rows, cfg.cols
    print(f"{args.env} + action_base='scripted', residual_scale={args.residual_scale} m; training scenes "
          f"0–{args.scenes - 1}, seeds {seeds[0]}–{seeds[-1]}; one episode per scene and row, the same start "
          f"states in every row\n")
    print("| noise | offset std (cm) | torn of n | mean score | best episode | largest strain: median / max | "
          "first torn spring: handle / pin / elsewhere | handle's stray from the plan's path: mean / max (cm) |\n"
          "|---|---|---|---|---|---|---|---|")
    for kind, sig, out, _ in rows:
        n_torn = int((out["torn"] > 0).sum())
        places = [_grid_place(u.model, int(s), *rc) for s in out["first_torn"] if s >= 0]
        stray = stray_cm(out, plan)
        print(f"| {kind} | {sig} | {n_torn}/{args.scenes} | {out['score'].mean():.3f} | {out['score'].max():.3f} | "
              f"{100 * np.median(out['strain']):.1f} % / {100 * out['strain'].max():.1f} % | "
              f"{places.count('handle')} / {places.count('pin')} / {places.count('elsewhere')} | "
              f"{stray.mean():.1f} / {stray.max():.1f} |")
    venv.close()
    run.finish(args.md)


def _obs_stream(venv, seeds, scenes, steps: int):
    """Observations of the plan's first ``steps`` steps (for calibrating gSDE's std)."""
    obs = reset_each(venv, seeds, scenes)
    b = obs.shape[0]
    for _ in range(steps):
        yield obs
        obs, *_ = venv.step(np.zeros((b, 3)))


if __name__ == "__main__":
    main()
