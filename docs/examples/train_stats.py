"""Training rate and where the wall time goes, from the runs' train_stats.json (agents/train_ppo.py).

    python docs/examples/train_stats.py runs/ppo_v1var_s0 runs/ppo_v1var_s1 runs/ppo_v1var_s2
"""
import json
import sys
from pathlib import Path

print("| run | env steps | wall time (s) | env-steps/s (incl. updates) | rollouts (s) | PPO updates (s) | learner share | stopped by the time limit |")
print("|---|---|---|---|---|---|---|---|")
for run in sys.argv[1:]:
    s = json.loads((Path(run) / "train_stats.json").read_text())
    sessions = s.get("sessions") or [s]  # a resumed run: the sums over its sessions
    wall, roll, upd = (sum(x[k] for x in sessions) for k in ("wall_time_s", "rollout_s", "update_s"))
    name = Path(run).name + (f" ({len(sessions)} sessions)" if len(sessions) > 1 else "")
    print(f"| {name} | {s['timesteps']:,} | {wall:.0f} | {s['timesteps'] / wall:.0f} | "
          f"{roll:.0f} | {upd:.0f} | {upd / (roll + upd):.1%} | {s['time_limit_reached']} |")
print()
print("Rollouts include the env steps, the policy's forward passes and the periodic evaluations "
      "(which run inside the rollout); the updates are PPO's gradient epochs.")
