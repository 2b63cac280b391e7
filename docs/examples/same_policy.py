"""Are two trained runs the same policy? Compares the network parameters and the VecNormalize
statistics of two runs (agents.train_ppo run directories or rl-baselines3-zoo run folders).

    python docs/examples/same_policy.py runs/ppo_v1n_s0 runs/zoo/ppo/ClothDrag-v1_1
"""
import io
import pickle
import sys
import zipfile

import numpy as np
import torch

from agents import common


def load(run):
    model, stats = common.model_and_stats(run)
    with zipfile.ZipFile(model) as z:
        params = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu")
    with open(stats, "rb") as f:
        norm = pickle.load(f)
    return model, params, norm


a_run, b_run = sys.argv[1:3]
a_model, a, a_norm = load(a_run)
b_model, b, b_norm = load(b_run)
same_keys = a.keys() == b.keys()
diff = max(float((a[k] - b[k]).abs().max()) for k in a) if same_keys else float("nan")
n = sum(v.numel() for v in a.values())
rows = [
    ("network tensors", f"{len(a)} / {len(b)}", same_keys),
    ("parameters", f"{n:,}", same_keys and all(torch.equal(a[k], b[k]) for k in a)),
    ("largest parameter difference", f"{diff:.3g}", diff == 0.0),
    ("VecNormalize observation count", f"{a_norm.obs_rms.count:.0f} / {b_norm.obs_rms.count:.0f}",
     a_norm.obs_rms.count == b_norm.obs_rms.count),
    ("VecNormalize observation mean and variance", f"{a_norm.obs_rms.mean.size} entries each",
     np.array_equal(a_norm.obs_rms.mean, b_norm.obs_rms.mean) and np.array_equal(a_norm.obs_rms.var, b_norm.obs_rms.var)),
    ("VecNormalize return variance", f"{float(a_norm.ret_rms.var):.6g} / {float(b_norm.ret_rms.var):.6g}",
     np.array_equal(a_norm.ret_rms.var, b_norm.ret_rms.var)),
]
print(f"`{a_model}` against `{b_model}`:\n")
print("| compared | value | bit for bit equal |")
print("|---|---|---|")
for name, value, equal in rows:
    print(f"| {name} | {value} | {'yes' if equal else 'no'} |")
