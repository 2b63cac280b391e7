"""Where the drape scores of stored `agents.evaluate --json` files fall, per policy: the median, the
worst, how many scenes score under 0.5, how many tear, and on how many scenes each PPO run beats
the scripted plan of the same file and split (same variation, same seed).

    python docs/examples/scene_profile.py docs/ppo_v1_res_heldout.json [more.json ...]
"""
import json
import sys

import numpy as np

print("| file | policy | episodes | mean | median | worst | under 0.5 | torn | scenes above the plan |")
print("|---|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    res = json.load(open(path))
    pol = {k: v for k, v in res["policies"].items() if "episodes" in v}
    plans = {k.split("[")[-1]: {(e["variation"], e["seed"]): e["drape_score"] for e in v["episodes"]}
             for k, v in pol.items() if k.startswith("scripted")}
    for name, p in pol.items():
        if name.startswith("random"):
            continue
        s = np.array([e["drape_score"] for e in p["episodes"]])
        torn = sum(e["torn_total"] > 0 for e in p["episodes"])
        plan = plans.get(name.split("[")[-1])
        above = "—" if name.startswith("scripted") or plan is None else \
            f"{sum(e['drape_score'] > plan[(e['variation'], e['seed'])] for e in p['episodes'])}"
        print(f"| {path.rsplit('/', 1)[-1]} | {name} | {len(s)} | {s.mean():.3f} | {np.median(s):.3f} | "
              f"{s.min():.3f} | {(s < 0.5).sum()} | {torn} | {above} |")
