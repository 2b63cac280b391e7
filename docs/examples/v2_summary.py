"""ClothDrag-v2's held-out leaderboard and the rank agreement of return and final score.

Inputs: ``agents.evaluate --json`` files of the PPO runs on the 100 test scenes, each with the
random and scripted baselines on the same episodes (one file for all runs, or one per run such as
the ``<run>/heldout.json`` that ``train_ppo --heldout test`` writes; the baselines are taken from
the first and must agree with the others), and the planner's ``agents.planner --out`` file (the
same scenes and seeds), last, or instead ``--planner-mean X``: the planner's mean from
``docs/results/planner_v2.md`` when its per-episode file is not at hand (the planner's paired row
is then left out). PPO runs are grouped by the recipe their run directory records (``args.json``
next to the file); a ``clone/heldout.json`` (a teacher run's behaviour clone) is its own group,
"BC alone". Prints

1. the leaderboard: each method's mean final drape score (PPO: mean ± std over the seeds' means,
   or with one seed, like the others, mean ± 95 % CI over scenes), the paired difference from the plan (per scene, PPO's
   mean over seeds minus the plan's; 95 % bootstrap interval, 10 000 resamples of the scenes,
   seed 0), the torn episodes, and for PPO the share of the plan→planner gap it closes;
2. the Spearman rank correlation of the mean return and the mean final score over the methods
   (random, plan, planner, each PPO seed), and pooled over every episode.

    python docs/examples/v2_summary.py runs/ppo_v2_s0/heldout.json runs/ppo_v2_s1/heldout.json runs/ppo_v2_s2/heldout.json runs/planner_v2_test.npz --md docs/results/v2_summary.md
"""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from cloth_env.bench.report import Run  # noqa: E402


def spearman(a, b) -> float:
    ra, rb = (np.argsort(np.argsort(x, kind="stable"), kind="stable").astype(float) for x in (a, b))
    return float(np.corrcoef(ra, rb)[0, 1])


def _group(path: str) -> str:
    """The leaderboard row of a PPO result file: its run's recipe (``args.json`` beside it)."""
    folder = Path(path).resolve().parent
    args = folder / "args.json"
    if not args.is_file():
        return "PPO"
    a = json.loads(args.read_text())
    name = (a.get("recipe") or {}).get("name") or a.get("env", "PPO")
    return f"{name}: BC alone (the clone PPO starts from)" if folder.name == "clone" else name


def main(argv: list[str]) -> None:
    md = planner_mean = None
    if "--md" in argv:
        i = argv.index("--md")
        md, argv = argv[i + 1], argv[:i] + argv[i + 2:]
    if "--planner-mean" in argv:
        i = argv.index("--planner-mean")
        planner_mean, argv = float(argv[i + 1]), argv[:i] + argv[i + 2:]
        if not 0.0 < planner_mean <= 1.0:
            raise SystemExit(f"--planner-mean must be a drape score in (0, 1], got {planner_mean}")
    run = Run("docs/examples/v2_summary.py").tee()
    jsons = argv if planner_mean is not None else argv[:-1]
    if not jsons or (planner_mean is None and not argv[-1].endswith(".npz")):
        raise SystemExit(__doc__)
    files = [json.load(open(a)) for a in jsons]
    res = files[0]
    planner = None
    if planner_mean is None:
        with np.load(argv[-1]) as f:
            planner = {k: f[k] for k in f.files}
    pol, group_of = {}, {}
    for path, r in zip(jsons, files):
        for k, v in r["policies"].items():
            if not (k.endswith("[test]") and "episodes" in v):
                continue
            if k in pol and not k.startswith("PPO ") and pol[k]["episodes"] != v["episodes"]:
                raise ValueError(f"{k}: the files' baselines differ (not the same episodes)")
            if k.startswith("PPO "):
                k = f"{k} ({_group(path)})" if k in pol else k
                group_of[k] = _group(path)
            pol.setdefault(k, v)
    plan = pol["scripted [test]"]
    key = [(e["variation"], e["seed"]) for e in plan["episodes"]]
    n = len(key)

    def aligned(p, field):
        by = {(e["variation"], e["seed"]): e[field] for e in p["episodes"]}
        return np.array([by[k] for k in key], dtype=float)

    plan_s = aligned(plan, "drape_score")
    plan_ret = aligned(plan, "return")
    start = plan_s - plan_ret - aligned(plan, "torn_total")  # the progress return telescopes: final - start - tears
    if planner is not None:
        if not np.array_equal(planner["seeds"][:n], [s for _, s in key]):
            raise ValueError("the planner's episodes are not the evaluation's (scene i, seed 1000 + i)")
        cem_s = planner["drape_score"][:n]
        cem_ret = cem_s - start - planner["torn"][:n]  # the same telescoping sum for the planner's episodes
        cem_mean = cem_s.mean()
    else:
        cem_mean = planner_mean
    runs = {k: v for k, v in pol.items() if k.startswith("PPO ")}
    groups: dict[str, list[str]] = {}
    for k in runs:
        groups.setdefault(group_of[k], []).append(k)
    rng = np.random.default_rng(0)
    idx = rng.integers(0, n, (10_000, n))

    def paired(x):
        d = x - plan_s
        lo, hi = np.percentile(d[idx].mean(1), [2.5, 97.5])
        return f"{d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"

    ci = lambda x: 1.96 * x.std(ddof=1) / np.sqrt(x.size)  # noqa: E731
    gap = cem_mean - plan_s.mean()
    print(f"{res['env']}, {n} test scenes, seeds {key[0][1]}–{key[-1][1]} (episode i: scene i, seed 1000 + i)\n")
    print("| method | final drape score | paired with the plan [95 % CI] | torn episodes | share of the plan→planner gap |")
    print("|---|---|---|---|---|")
    if planner is not None:
        print(f"| CEM planner (true simulator) | **{cem_s.mean():.3f}** ± {ci(cem_s):.3f} | {paired(cem_s)} | "
              f"{int((planner['torn'][:n] > 0).sum())} in {n} | 100 % |")
    else:
        print(f"| CEM planner (true simulator; its recorded mean, docs/results/planner_v2.md) | **{cem_mean:.3f}** | "
              f"— | — | 100 % |")
    for name, keys in groups.items():
        ppo = np.array([aligned(runs[k], "drape_score") for k in keys])  # (seeds, scenes)
        torn = sum(int(aligned(runs[k], "torn_total").astype(bool).sum()) for k in keys)
        means = ppo.mean(1)
        spread = f" ± {means.std():.3f}" if len(keys) > 1 else f" ± {ci(ppo[0]):.3f}"  # seeds' std, or 95 % CI
        what = f"{len(keys)} seeds ({' / '.join(f'{m:.3f}' for m in means)})" if len(keys) > 1 else "1 seed"
        print(f"| {name}, {what} | **{means.mean():.3f}**{spread} | {paired(ppo.mean(0))} | {torn} in {ppo.size} | "
              f"{(means.mean() - plan_s.mean()) / gap:.0%} |")
    print(f"| scripted plan (`drape`) | **{plan_s.mean():.3f}** ± {ci(plan_s):.3f} | — | "
          f"{int(aligned(plan, 'torn_total').astype(bool).sum())} in {n} | 0 % |")
    if "random [test]" in pol:
        rs = aligned(pol["random [test]"], "drape_score")
        print(f"| random actions | **{rs.mean():.3f}** ± {ci(rs):.3f} | {paired(rs)} | "
              f"{int(aligned(pol['random [test]'], 'torn_total').astype(bool).sum())} in {n} | — |")
    print(f"\nThe plan's mean is {plan_s.mean() / cem_mean:.2f} of the planner's.\n")
    # Rank agreement of the dense reward's return and the final score.
    methods = {"planner": (cem_ret, cem_s)} if planner is not None else {}
    methods["plan"] = (plan_ret, plan_s)
    if "random [test]" in pol:
        r = pol["random [test]"]
        methods["random"] = (aligned(r, "return"), aligned(r, "drape_score"))
    for name, r in runs.items():
        methods[name] = (aligned(r, "return"), aligned(r, "drape_score"))
    rets = np.array([m[0].mean() for m in methods.values()])
    scores = np.array([m[1].mean() for m in methods.values()])
    pooled = spearman(np.concatenate([m[0] for m in methods.values()]), np.concatenate([m[1] for m in methods.values()]))
    print("| method | mean return | mean final score |\n|---|---|---|")
    for (name, (ret, sc)) in methods.items():
        print(f"| {name} | {ret.mean():.3f} | {sc.mean():.3f} |")
    print(f"\nSpearman rank correlation of mean return and mean final score over the {len(methods)} methods: "
          f"**{spearman(rets, scores):.3f}**; pooled over all {sum(m[0].size for m in methods.values())} episodes: "
          f"**{pooled:.3f}**.")
    run.finish(md)


if __name__ == "__main__":
    main(sys.argv[1:])
