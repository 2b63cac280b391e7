"""What an after-plan residual policy does in the hold, scene by scene: on the first N scenes of a
split (`--split`, default test) at the run's own setting, the plan (zero actions) and the deterministic policy play the same scene
from the same start. Split by how well the plan drapes the scene (plan score >= 0.9 or not), the
table gives the policy's mean |action| and mean signed action over the hold (in units of
`residual_scale`, after the env's own dead zone if it has one) and its score change against the
plan. `--deadzone` adds rows with a dead zone applied to the policy's actions on top
(`task.residual_offset`), which shows how much of the change the small actions make.

    NUMBA_NUM_THREADS=2 python docs/examples/residual_offsets.py runs/ppo_v1_ressc_s0 --scenes 40 --deadzone 0.1 0.2
"""
import argparse
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import cloth_env  # noqa: F401,E402
from agents.common import model_and_stats, read_run_args, resolve_run  # noqa: E402
from agents.evaluate import PPOPolicy  # noqa: E402
from cloth_env.envs import task  # noqa: E402

GOOD = 0.9  # a scene the plan drapes well


def play(env, act, scene: int):
    """Final drape score and the executed residuals (after the env's dead zone) of the hold."""
    u = env.unwrapped
    obs, _ = env.reset(seed=1000 + scene, options={"variation": scene})
    hold, done = [], False
    while not done:
        a = act(obs)
        if u._plan_index >= u._plans.shape[-2]:  # the plan has ended: the action counts
            hold.append(task.residual_offset(np.asarray(a, np.float64), u.residual_deadzone))
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    return float(info["drape_score"]), np.array(hold).reshape(-1, 3)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run directories of agents/train_ppo.py with residual_after_plan=True")
    p.add_argument("--scenes", type=int, default=40, help="the first N scenes of the split (default 40)")
    p.add_argument("--split", choices=("train", "test"), default="test", help="the scene split (default test)")
    p.add_argument("--deadzone", type=float, nargs="*", default=[],
                   help="extra dead zones in [0, 0.9] applied to the policy's actions (rows each)")
    args = p.parse_args(argv)
    if not 1 <= args.scenes <= 100:
        raise SystemExit(f"--scenes must be in [1, 100] (the test split's size), got {args.scenes}")
    for tau in args.deadzone:
        if not 0.0 <= tau <= 0.9:
            raise SystemExit(f"--deadzone values must be in [0, 0.9], got {tau}")
    print("| run | extra dead zone | scenes (plan >= 0.9 / below) | plan | policy | change, plan >= 0.9 "
          "| change, below | mean \\|action\\| x, y, z, plan >= 0.9 | mean action x, y, z, plan >= 0.9 "
          "| mean \\|action\\| x, y, z, below |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    fmt = lambda v: ", ".join(f"{c:+.3f}" for c in v)  # noqa: E731
    for run in args.runs:
        ra = read_run_args(resolve_run(run))
        kwargs = {**ra["env_kwargs"], "variations": args.split}
        if not kwargs.get("residual_after_plan"):
            raise SystemExit(f"{run} did not train with residual_after_plan=True")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(ra["env"], **kwargs)
        policy = PPOPolicy(*model_and_stats(run), ra["env"], kwargs)
        plan = np.array([play(env, lambda obs: np.zeros(3, np.float32), i)[0] for i in range(args.scenes)])
        good = plan >= GOOD
        for tau in [None, *args.deadzone]:
            act = policy if tau is None else (lambda obs, t=tau: task.residual_offset(policy(obs), t))
            runs = [play(env, act, i) for i in range(args.scenes)]
            score = np.array([r[0] for r in runs])
            absmean = np.array([np.abs(r[1]).mean(0) for r in runs])
            signed = np.array([r[1].mean(0) for r in runs])
            d = score - plan
            print(f"| {Path(run).name} | {'—' if tau is None else tau} | {good.sum()} / {(~good).sum()} "
                  f"| {plan.mean():.3f} | {score.mean():.3f} | {d[good].mean():+.4f} | "
                  f"{f'{d[~good].mean():+.4f}' if (~good).any() else '—'} | {fmt(absmean[good].mean(0))} | "
                  f"{fmt(signed[good].mean(0))} | {fmt(absmean[~good].mean(0)) if (~good).any() else '—'} |")
        env.close()


if __name__ == "__main__":
    main()
