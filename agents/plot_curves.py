"""Learning curves (PNG): mean ± std over training seeds of the periodic evaluations of each run.

Reads ``evaluations.npz`` written by ``agents/train_ppo.py``'s EvalCallback. Runs are aligned on
the evaluation timesteps they share. Runs of different recipes (as their ``args.json`` records)
are drawn as one curve per recipe, e.g. every learner of the leaderboard in one figure. Horizontal lines for baselines can be read from the JSON that
``agents/evaluate.py --json`` writes.

Examples::

    python -m agents.plot_curves runs/ppo_n0 runs/ppo_n1 runs/ppo_n2 --out docs/learning_curve.png
    python -m agents.plot_curves runs/ppo_n* --metric return --baselines-json docs/ppo_results.json
    python -m agents.plot_curves runs/ppo_v2b_s0 runs/ppo_v2t_s0 --out docs/learning_curve_v2.png
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/plot_curves.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from agents import common

# metric → (key in evaluations.npz, axis label)
METRICS = {"drape_score": ("drape_score", "final drape score"), "return": ("results", "episode return"),
           "success": ("successes", "success rate")}


def load_curve(run: Path, metric: str, sub: str = "") -> tuple[np.ndarray, np.ndarray]:
    """``(timesteps, per-evaluation mean over its episodes)`` of one run (``sub="train_eval"``: the
    evaluations on the training env's settings, ``train_ppo --eval-train``)."""
    key = METRICS[metric][0]
    path = run / sub / common.EVAL_LOG_FILE
    if not path.is_file():
        raise ValueError(f"run {str(run)!r} has no {common.EVAL_LOG_FILE} (trained with --eval-freq 0?)")
    with np.load(path) as d:
        if key not in d:
            raise ValueError(f"{path} has no {key!r} (metric {metric!r}); it has {sorted(d.keys())}")
        return d["timesteps"].astype(np.int64), np.asarray(d[key], dtype=float).mean(axis=1)


def aggregate(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std over runs at the timesteps all runs evaluated."""
    common_t = curves[0][0]
    for t, _ in curves[1:]:
        common_t = np.intersect1d(common_t, t)
    if common_t.size == 0:
        raise ValueError("the runs share no evaluation timestep (use the same --eval-freq and --n-envs)")
    ys = np.stack([y[np.searchsorted(t, common_t)] for t, y in curves])
    return common_t, ys.mean(axis=0), ys.std(axis=0)


def recipe_of(run: Path) -> str:
    """The recipe a run trained (its ``args.json``), else its env id."""
    args = common.read_run_args(run)
    return (args.get("recipe") or {}).get("name") or args["env"]


def group_runs(runs: list[Path]) -> dict[str, list[Path]]:
    """The runs by :func:`recipe_of`, in the order first seen (one curve each)."""
    groups: dict[str, list[Path]] = {}
    for r in runs:
        groups.setdefault(recipe_of(r), []).append(r)
    return groups


def plot(runs: list[Path], metric: str, out: Path, baselines: dict[str, float] | None = None,
         title: str | None = None, with_train: bool = False, label: str = "") -> Path:
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    groups = group_runs(runs)
    sets = []  # (runs, evaluation folder, legend)
    for recipe, members in groups.items():
        seeds = f"mean ± std over {len(members)} seeds" if len(members) > 1 else "1 seed"
        name = f"PPO{label}, {seeds}" if len(groups) == 1 else f"{recipe}{label}, {seeds}"
        sets.append((members, "", name))
        if with_train:
            sets.append((members, "train_eval", f"{name} on the training scenes"))
    for c, (members, sub, name) in enumerate(sets):
        curves = [load_curve(r, metric, sub) for r in members]
        t, mean, std = aggregate(curves)
        if len(curves) > 1:
            for tr, yr in curves:
                ax.plot(tr, yr, lw=0.8, alpha=0.4, color=f"C{c}", label=None)  # single seeds
        ax.plot(t, mean, lw=2, color=f"C{c}", label=name)
        ax.fill_between(t, mean - std, mean + std, color=f"C{c}", alpha=0.25)
    for i, (name, value) in enumerate((baselines or {}).items()):
        ax.axhline(value, ls="--", lw=1.2, color=f"C{i + len(sets)}", label=f"{name} baseline")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(METRICS[metric][1])
    ax.set_title(title or f"{common.read_run_args(runs[0])['env']}: evaluation {METRICS[metric][1]}")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def baselines_from_json(path: str, metric: str) -> dict[str, float]:
    key = {"drape_score": "drape_score", "return": "return", "success": "is_success"}[metric]
    with open(path) as f:
        policies = json.load(f)["policies"]
    return {name: p["summary"][key][0] for name, p in policies.items()
            if not name.startswith("PPO") and key in p["summary"]}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.plot_curves", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("runs", nargs="+", help="run directories (one per training seed)")
    p.add_argument("--metric", choices=sorted(METRICS), default="drape_score", help="what to plot")
    p.add_argument("--out", default="learning_curve.png", help="output PNG")
    p.add_argument("--baselines-json", default=None, help="evaluate.py --json output: draw its baselines")
    p.add_argument("--title", default=None)
    p.add_argument("--with-train", action="store_true",
                   help="also draw the evaluations on the training scenes (runs of train_ppo --eval-train)")
    p.add_argument("--label", default="", help="suffix of the main curve's legend, e.g. ' on held-out scenes'")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        runs = [common.resolve_run(r) for r in args.runs]
        base = baselines_from_json(args.baselines_json, args.metric) if args.baselines_json else None
        out = plot(runs, args.metric, Path(args.out), base, args.title, args.with_train, args.label)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
