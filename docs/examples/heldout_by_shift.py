"""Held-out drape score by how far each test scene's sphere moved from the nominal scene's, per
policy of an `agents.evaluate --variations ... --json` file: does a policy fail where the scene
differs most?

    python docs/examples/heldout_by_shift.py docs/ppo_v1_heldout.json [more.json ...]
"""
import json
import sys
import warnings

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

BINS = [(0.0, 0.03), (0.03, 0.05), (0.05, 0.08)]  # sphere centre moved in x, y (m)

print("| file | policy | scenes | drape score, all | " +
      " | ".join(f"moved {lo * 100:.0f}–{hi * 100:.0f} cm" for lo, hi in BINS) + " | corr(score, moved) |")
print("|---|---|---|---|" + "---|" * len(BINS) + "---|")
for path in sys.argv[1:]:
    d = json.loads(open(path).read())
    kw = {**d["env_kwargs"], "variations": "test"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(d["env"], **kw).unwrapped
    nominal = np.asarray(env.variations.base.sphere_center[:2])
    moved = np.linalg.norm(env.variations.sphere_center[:, :2] - nominal, axis=1)
    for name, p in d["policies"].items():
        eps = p.get("episodes")
        if not name.endswith("[test]") or not eps:
            continue
        score = np.array([e["drape_score"] for e in eps])
        m = moved[[e["variation"] for e in eps]]
        cells = []
        for lo, hi in BINS:
            sel = (m >= lo) & (m < hi)
            cells.append(f"{score[sel].mean():.3f} ({sel.sum()})" if sel.any() else "—")
        print(f"| {path.split('/')[-1]} | {name.removesuffix(' [test]')} | {len(score)} | {score.mean():.3f} | "
              + " | ".join(cells) + f" | {np.corrcoef(m, score)[0, 1]:+.2f} |")
print()
print("Cells: mean final drape score of the test scenes whose sphere centre moved that far (in x, y) "
      "from the nominal scene's, with the number of scenes in brackets.")
