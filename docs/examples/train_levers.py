"""PPO training speed on ClothDrag-v2 (environment plus learner), lever by lever, side by side.

Each configuration is ``python -m agents.train_ppo`` on the default recipe (``ClothDrag-v2-benchmark``)
with one change, for ``--steps`` env-steps, no evaluation, no checkpoints and no held-out table (the
training loop alone). Configurations run one after another within a round, rounds repeat (load drifts
over all of them alike), and each figure is the median over the rounds, from the run's
``train_stats.json``: env-steps/s including the updates, and the learner's share of the wall time.
"1 M steps at this rate" divides 10⁶ by the measured rate (a projection, not a 1 M-step run).

    python docs/examples/train_levers.py --md docs/results/train_levers.md
    python docs/examples/train_levers.py --steps 32768 --rounds 1 --only recipe "update threads 2"
"""
import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from cloth_env.bench.report import Run, add_md_argument  # noqa: E402

RECIPE = "ClothDrag-v2-benchmark"
# label → extra train_ppo flags (the recipe: 16 envs × n_steps 256, batch 1024, 4 epochs, 1 torch thread)
LEVERS = {
    "recipe": [],
    "update threads 2": ["--update-threads", "2"],
    "torch threads 2 (rollout and update)": ["--torch-threads", "2"],
    "epochs 2": ["--params", "n_epochs=2"],
    "batch 4096": ["--params", "batch_size=4096"],
    "32 envs × n_steps 128": ["--n-envs", "32", "--params", "n_steps=128"],
    "64 envs × n_steps 64": ["--n-envs", "64", "--params", "n_steps=64"],
    "64 envs × 64, batch 4096, epochs 2, update threads 2": [
        "--n-envs", "64", "--update-threads", "2", "--params", "n_steps=64", "batch_size=4096", "n_epochs=2"],
}


def train(label: str, flags: list[str], steps: int, log_dir: str, i: int) -> dict:
    name = f"lever{i}"
    cmd = [sys.executable, "-m", "agents.train_ppo", "--recipe", RECIPE, "--total-timesteps", str(steps),
           "--eval-freq", str(10**9), "--save-freq", str(10**9), "--heldout", "none", "--no-progress-bar",
           "--log-dir", log_dir, "--run-name", name, *flags]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    stats = json.loads((Path(log_dir) / name / "train_stats.json").read_text())["sessions"][-1]
    shutil.rmtree(Path(log_dir) / name, ignore_errors=True)
    return stats


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=65536, help="env-steps per run")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--only", nargs="+", default=None, help="labels of LEVERS to run")
    add_md_argument(p)
    args = p.parse_args()
    if args.steps < 4096 or args.rounds < 1:
        p.error(f"--steps must be >= 4096 and --rounds >= 1, got {args.steps}, {args.rounds}")
    levers = {k: v for k, v in LEVERS.items() if args.only is None or k in args.only}
    if not levers:
        p.error(f"--only must name some of {list(LEVERS)}")
    run = Run("docs/examples/train_levers.py").tee()
    log_dir = tempfile.mkdtemp(prefix="train_levers_")
    results = {k: [] for k in levers}
    i = 0
    for _ in range(args.rounds):
        for label, flags in levers.items():
            results[label].append(train(label, flags, args.steps, log_dir, i))
            i += 1
            s = results[label][-1]
            print(f"  {label}: {s['env_steps_per_s']} env-steps/s, learner {s['learner_share']}", flush=True)
    print(f"\n`python -m agents.train_ppo --recipe {RECIPE}` for {args.steps:,} env-steps, without evaluation, "
          f"one change per row; medians of {args.rounds} round(s)\n")
    print("| configuration | flags | env-steps/s (incl. updates) | learner share | 1 M steps at this rate (min) |")
    print("|---|---|---|---|---|")
    for label, runs in results.items():
        rate = float(np.median([r["env_steps_per_s"] for r in runs]))
        share = float(np.median([r["learner_share"] for r in runs]))
        flags = " ".join(levers[label]) or "—"
        print(f"| {label} | `{flags}` | {rate:,.0f} | {100 * share:.0f} % | {1e6 / rate / 60:.1f} |")
    shutil.rmtree(log_dir, ignore_errors=True)
    run.finish(args.md)


if __name__ == "__main__":
    main()
