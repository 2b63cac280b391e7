"""How large PPO's updates were during training: SB3's approx_kl, clip_fraction and the policy's
action std, read from each run's TensorBoard log at a few points of the run.

    python docs/examples/ppo_update_size.py runs/ppo_v1var_s0 runs/ppo_v1sfkl_s0 ...

approx_kl is the mean KL divergence between the policy before and after one update (SB3 logs the
last epoch's mean); healthy PPO keeps it near 0.01–0.03 and clip_fraction near 0.1–0.3.
"""
import glob
import sys
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

POINTS = (0.1, 0.5, 0.9, 1.0)  # fractions of the run's logged updates
KEYS = (("train/approx_kl", "approx_kl", "{:.3f}"), ("train/clip_fraction", "clip fraction", "{:.2f}"),
        ("train/std", "action std", "{:.3f}"))

head = " | ".join(f"{label} at {int(p * 100)} %" for _, label, _ in KEYS for p in POINTS)
print(f"| run | updates | {head} |")
print("|---|---|" + "---|" * (len(KEYS) * len(POINTS)))
for run in sys.argv[1:]:
    events = sorted(glob.glob(str(Path(run) / "tb" / "**" / "events.*"), recursive=True))
    if not events:
        raise SystemExit(f"{run}: no TensorBoard log under {run}/tb")
    series = {key: {} for key, _, _ in KEYS}  # step → value over every session's log (a resumed run has several)
    for path in events:
        ea = EventAccumulator(path, size_guidance={"scalars": 0})
        ea.Reload()
        for key in series:
            series[key].update((e.step, e.value) for e in ea.Scalars(key))
    cells = []
    for key, _, fmt in KEYS:
        s = sorted(series[key].items())
        for p in POINTS:
            step, value = s[min(len(s) - 1, int(p * len(s)))]
            cells.append(f"{fmt.format(value)} ({step // 1000}k)")
    print(f"| {Path(run).name} | {len(series[KEYS[0][0]])} | " + " | ".join(cells) + " |")
print()
print("Cells: the logged value at that fraction of the run's updates, with its env step in brackets.")
