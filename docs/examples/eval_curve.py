"""The evaluation drape score of runs during training (EvalCallback's evaluations.npz), side by
side at the evaluations they share: mean over the evaluation episodes.

    python docs/examples/eval_curve.py runs/diag_def0 runs/ppo_nf0 --every 3
"""
import argparse
from pathlib import Path

import numpy as np

p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("runs", nargs="+")
p.add_argument("--every", type=int, default=1, help="print every k-th shared evaluation (and the last)")
args = p.parse_args()
if args.every < 1:
    raise SystemExit(f"--every must be >= 1, got {args.every}")
curves = {}
for r in args.runs:
    d = np.load(Path(r) / "evaluations.npz")
    curves[Path(r).name] = dict(zip(d["timesteps"].tolist(), d["drape_score"].mean(axis=1).tolist()))
shared = sorted(set.intersection(*(set(c) for c in curves.values())))
rows = shared[args.every - 1::args.every]
if shared and shared[-1] not in rows:
    rows.append(shared[-1])
print("| env steps | " + " | ".join(curves) + " |")
print("|---|" + "---|" * len(curves))
for t in rows:
    print(f"| {t:,} | " + " | ".join(f"{c[t]:.2f}" for c in curves.values()) + " |")
