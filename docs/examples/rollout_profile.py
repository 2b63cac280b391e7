"""Where PPO's wall time goes on ClothDrag-v2's recipe: the env, its physics, the policy, the updates.

Builds the default recipe's training env (``ClothDrag-v2-benchmark``: 16 training-scene envs,
residual on the plan, ``VecNormalize``) and its PPO, warms up one rollout, then runs
``model.learn`` for ``--rollouts`` rollouts under cProfile and splits the wall time by function
(cumulative time of SB3's ``VecEnv.step``, the env's batched physics kernel, the policy's forward
pass in the rollout, ``PPO.train``, and ``Solver.set_params``). In the same process it times a
physics-only loop over the same 16 cloths and substeps (one control step per call, no task), which
bounds what any env on this physics can reach.

    python docs/examples/rollout_profile.py --md docs/results/rollout_profile.md
"""
import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from cloth_env.bench.report import Run, add_md_argument  # noqa: E402

PARTS = {  # label → (file suffix, function name) whose cumulative time is the part
    "env step (SB3 VecEnv.step)": ("vec_env/base_vec_env.py", "step"),
    "of which batched physics": ("_kernels/grid.py", "run_semi_implicit_grid_batch"),
    "of which Solver.set_params (new scenes' material)": ("sim/solver.py", "set_params"),
    "policy forward in the rollout": ("common/policies.py", "forward"),
    "PPO updates (PPO.train)": ("ppo/ppo.py", "train"),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rollouts", type=int, default=3)
    p.add_argument("--torch-threads", type=int, default=1)
    add_md_argument(p)
    args = p.parse_args()
    if args.rollouts < 1 or args.torch_threads < 1:
        p.error(f"--rollouts and --torch-threads must be >= 1, got {args.rollouts}, {args.torch_threads}")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents import common
    from cloth_env.envs import _build as build
    from cloth_env.sim import Control

    run = Run("docs/examples/rollout_profile.py").tee()
    torch.set_num_threads(args.torch_threads)
    kw = dict(variations="train", obs_frame="sphere", action_base="scripted", residual_scale=0.05)
    n, n_steps = 16, 256
    venv = VecNormalize(common.make_vec_env("ClothDrag-v2", n, kw, vec="native"), norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=1024, n_epochs=4, learning_rate=1e-4, target_kl=0.03,
                gamma=0.999, gae_lambda=0.95, max_grad_norm=0.5, device="cpu", seed=0,
                policy_kwargs=dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256], vf=[256, 256])))
    model.learn(n * n_steps)  # warm-up: compile, first resets
    native = venv.venv.venv.venv  # VecNormalize → VecMonitor → ClothDragSB3VecEnv → ClothDragVectorEnv
    # the physics-only loop: a twin of the env's solver, in the env's current scenes and state
    twin = build.env_solver(native.cfg, native.scene, native.variations, batch=n)
    twin.set_params(np.arange(n), native.variations.cloth_params(native._scenes.variation))
    state = twin.make_state()
    state.assign(native.state)
    vel = np.zeros((n, 3))
    twin.step(state, control=Control(handle_velocity=vel))
    t = time.perf_counter()
    for _ in range(64):
        twin.step(state, control=Control(handle_velocity=vel))
    physics = (time.perf_counter() - t) / 64
    prof = cProfile.Profile()
    steps = args.rollouts * n * n_steps
    t = time.perf_counter()
    prof.enable()
    model.learn(steps, reset_num_timesteps=False)
    prof.disable()
    wall = time.perf_counter() - t
    stats = pstats.Stats(prof).stats
    print(f"`ClothDrag-v2-benchmark`'s env and PPO, {args.rollouts} rollouts of {n} × {n_steps} steps, "
          f"{args.torch_threads} torch thread(s), {twin.substeps} substeps per control step\n")
    print("| part | s | share of the wall time | ms per vector step |")
    print("|---|---|---|---|")
    for label, (suffix, name) in PARTS.items():
        cum = sum(v[3] for (f, _, fn), v in stats.items() if f.endswith(suffix) and fn == name)
        print(f"| {label} | {cum:.2f} | {100 * cum / wall:.0f} % | {1e3 * cum / (steps / n):.1f} |")
    print(f"| wall time of `learn` | {wall:.2f} | 100 % | {1e3 * wall / (steps / n):.1f} |")
    print(f"\nTraining: {steps / wall:,.0f} env-steps/s (under cProfile), 1 M steps in {1e6 / (steps / wall) / 60:.1f} min. "
          f"Physics-only loop over the same cloths: {1e3 * physics:.1f} ms per vector step, {n / physics:,.0f} env-steps/s; "
          f"1 M env-steps of physics alone: **{1e6 / n * physics / 60:.1f} min**.")
    run.finish(args.md)


if __name__ == "__main__":
    main()
