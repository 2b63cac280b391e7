"""Training rate and where the wall time goes, from the runs' train_stats.json (agents/train_ppo.py).

    python docs/examples/train_stats.py runs/ppo_v1var_s0 runs/ppo_v1var_s1 runs/ppo_v1var_s2
    python docs/examples/train_stats.py runs/v2_1m --md docs/results/train_1m.md
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from cloth_env.bench.report import Run, add_md_argument  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run directories of agents.train_ppo")
    add_md_argument(p)
    args = p.parse_args()
    run = Run("docs/examples/train_stats.py").tee()
    print("| run | env steps | wall time (s) | env-steps/s (incl. updates) | rollouts (s) | PPO updates (s) | "
          "learner share | stopped by the time limit |")
    print("|---|---|---|---|---|---|---|---|")
    for path in args.runs:
        s = json.loads((Path(path) / "train_stats.json").read_text())
        sessions = s.get("sessions") or [s]  # a resumed run: the sums over its sessions
        wall, roll, upd = (sum(x[k] for x in sessions) for k in ("wall_time_s", "rollout_s", "update_s"))
        name = Path(path).name + (f" ({len(sessions)} sessions)" if len(sessions) > 1 else "")
        last = sessions[-1]
        print(f"| {name} | {last['timesteps']:,} | {wall:.0f} | {last['timesteps'] / wall:.0f} | "
              f"{roll:.0f} | {upd:.0f} | {upd / (roll + upd):.1%} | {last['time_limit_reached']} |")
    print()
    print("Rollouts include the env steps, the policy's forward passes and the periodic evaluations "
          "(which run inside the rollout); the updates are PPO's gradient epochs.")
    run.finish(args.md)


if __name__ == "__main__":
    main()
