"""One row per stored ``agents.evaluate --json`` file: the PPO runs' drape score on the held-out
test scenes against the scripted plan of the same file (same scenes, seeds and physics), the
tears, and the paired difference over scenes (the runs' mean per scene minus the plan's) with a
95 % bootstrap interval (10 000 resamples of the scenes, seed 0).

    python docs/examples/heldout_summary.py "LABEL=docs/ppo_v1_fskmv32_heldout.json" [...]
"""
import json
import sys

import numpy as np


def row(label: str, path: str) -> str:
    res = json.load(open(path))
    test = {k: v for k, v in res["policies"].items() if k.endswith("[test]") and "episodes" in v}
    plan = test.get("scripted [test]")
    runs = {k: v for k, v in test.items() if k.startswith("PPO ")}
    if plan is None or not runs:
        raise ValueError(f"{path}: needs PPO runs and the scripted baseline on the test split")
    key = [(e["variation"], e["seed"]) for e in plan["episodes"]]
    scores = np.array([[{(e["variation"], e["seed"]): e["drape_score"] for e in r["episodes"]}[k] for k in key]
                       for r in runs.values()])  # (runs, scenes), aligned with the plan's scenes
    torn = sum(int(e["torn_total"] > 0) for r in runs.values() for e in r["episodes"])
    plan_s = np.array([e["drape_score"] for e in plan["episodes"]])
    diff = scores.mean(0) - plan_s
    rng = np.random.default_rng(0)
    boot = diff[rng.integers(0, len(diff), (10_000, len(diff)))].mean(1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    means = scores.mean(1)
    phys = res["env_kwargs"].get("substep_bound", "gershgorin"), res["env_kwargs"].get("dtype", "float64")
    if phys != ("gershgorin", "float64"):
        raise ValueError(f"{path}: evaluated at {phys}, not the default physics (gershgorin, float64)")
    return (f"| {label} | {len(runs)} | {' / '.join(f'{m:.3f}' for m in means)} | **{means.mean():.3f} ± "
            f"{means.std():.3f}** | {torn} in {scores.size} | {plan_s.mean():.3f} | {diff.mean():+.3f} "
            f"[{lo:+.3f}, {hi:+.3f}] |")


def main(argv: list[str]) -> None:
    if not argv:
        raise ValueError("give LABEL=PATH pairs of agents.evaluate --json files")
    print("| recipe | runs | per run | mean ± std over runs | torn | plan | runs − plan, paired [95 % CI] |")
    print("|---|---|---|---|---|---|---|")
    for item in argv:
        label, sep, path = item.rpartition("=")
        if not sep or not label:
            raise ValueError(f"expected LABEL=PATH, got {item!r}")
        print(row(label, path))


if __name__ == "__main__":
    main(sys.argv[1:])
