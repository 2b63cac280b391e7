"""Evaluate trained PPO runs next to the random and scripted baselines.

Loads each run's model and its VecNormalize statistics (frozen), plays N episodes with seeds
``seed, seed+1, ...`` (the same seeds for every policy), and prints a table of mean ± std return,
final drape score, success rate and tear rate (share of episodes in which at least one spring tore).
With several runs (e.g. 3 training seeds) a last row gives mean ± std over the runs' means.

Examples::

    python -m agents.evaluate runs/quickstart
    python -m agents.evaluate runs/ppo_n0 runs/ppo_n1 runs/ppo_n2 --episodes 20 --markdown docs/ppo_results.md
    python -m agents.evaluate --from-json docs/ppo_results.json --md docs/results/ppo_results.md  # stored → table

``--markdown``/``--md`` files start with the command line, date and machine (``cloth_env.bench.report``).
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/evaluate.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from agents import common
from cloth_env.bench.report import Run

Policy = Callable[[np.ndarray], np.ndarray]
METRICS = ("return", "drape_score", "is_success", "torn")


class PPOPolicy:
    """``obs → action`` of a saved PPO model: observations normalised with the run's frozen stats,
    then stacked as the run's ``VecFrameStack`` did (``frame_stack``); ``reset()`` at each episode
    start (``run_episodes`` and ``agents.enjoy.record`` call it) empties the frame stack."""

    def __init__(self, model_path: Path, stats: Path | None, env_id: str, env_kwargs: dict[str, Any],
                 deterministic: bool = True, frame_stack: int | None = None) -> None:
        from stable_baselines3 import PPO

        self.model = PPO.load(str(model_path), device="cpu")
        self.norm = common.load_obs_normalizer(stats, env_id, env_kwargs)
        self.deterministic = deterministic
        self.stacker = None
        if frame_stack is not None:
            if self.norm is not None:
                space = self.norm.observation_space  # the env's: VecNormalize sits below the stack
            else:
                env = gym.make(env_id, **env_kwargs)
                space = env.observation_space
                env.close()
            self.stacker = common.FrameStacker(frame_stack, space)

    def reset(self) -> None:
        if self.stacker is not None:
            self.stacker.new_episode()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.norm is not None:
            obs = self.norm.normalize_obs(obs)
        if self.stacker is not None:
            obs = self.stacker(obs)
        return self.model.predict(obs, deterministic=self.deterministic)[0]


def ppo_policy(model_path: Path, stats: Path | None, env_id: str, env_kwargs: dict[str, Any],
               deterministic: bool = True, frame_stack: int | None = None) -> PPOPolicy:
    """``obs → action`` of a saved PPO model (:class:`PPOPolicy`)."""
    return PPOPolicy(model_path, stats, env_id, env_kwargs, deterministic, frame_stack)


def run_frame_stack(config: dict[str, Any]) -> int | None:
    """The ``frame_stack`` a run trained with (its args.json), ``None`` for none."""
    return common.frame_stack_of(config.get("hyperparams", {}).get("frame_stack"))


def reset_policy(policy) -> None:
    """Call ``policy.reset()`` if it has one (at an episode start, after ``env.reset``)."""
    reset = getattr(policy, "reset", None)
    if reset is not None:
        reset()


def run_episodes(env: gym.Env, make_policy: Callable[[gym.Env, int], Policy], seeds: list[int],
                 variations: list[int] | None = None) -> list[dict]:
    """One dict per episode: return, length and the final step's task info (drape score, success,
    tears); with ``variations``, episode i plays scene variation ``variations[i]``."""
    episodes = []
    for i, seed in enumerate(seeds):
        options = None if variations is None else {"variation": int(variations[i])}
        obs, info = env.reset(seed=seed, options=options)
        policy = make_policy(env, seed)
        reset_policy(policy)
        total, length, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            length += 1
            done = terminated or truncated
        ep = {"seed": seed, "return": total, "length": length}
        if options is not None:
            ep["variation"] = options["variation"]
        if "drape_score" in info:
            ep["drape_score"] = float(info["drape_score"])
        if "is_success" in info:
            ep["is_success"] = float(bool(info["is_success"]))
        if "torn_total" in info:
            ep["torn"] = float(info["torn_total"] > 0)
            ep["torn_total"] = int(info["torn_total"])
        episodes.append(ep)
    return episodes


def summarize_episodes(episodes: list[dict]) -> dict[str, Any]:
    out: dict[str, Any] = {"episodes": len(episodes)}
    for k in METRICS:
        if all(k in ep for ep in episodes):
            out[k] = common.summarize([ep[k] for ep in episodes])
    return out


def summarize_runs(summaries: list[dict]) -> dict[str, Any]:
    """Mean ± std over runs of each run's mean (the spread between training seeds)."""
    out: dict[str, Any] = {"episodes": sum(s["episodes"] for s in summaries), "runs": len(summaries)}
    for k in METRICS:
        if all(k in s for s in summaries):
            out[k] = common.summarize([s[k][0] for s in summaries])
    return out


BASELINES = ("random", "scripted", "fast")


def baseline_policies(names: list[str]) -> dict[str, Callable[[gym.Env, int], Policy]]:
    """``label → make_policy(env, seed)`` for baselines of ``agents/baselines.py``: ``random``,
    ``scripted`` (the controller that defines the target drape) and ``fast`` (the same plan at the
    maximum handle speed, which tears)."""
    bad = sorted(set(names) - set(BASELINES))
    if bad:
        raise ValueError(f"unknown baseline(s) {bad}; choose from {list(BASELINES)}")
    out = {}
    if names:
        from agents import baselines
    for name in names:
        if name == "random":
            out["random"] = lambda env, seed: baselines.RandomPolicy(env, seed=seed)
        elif name == "scripted":
            out["scripted"] = lambda env, seed: baselines.ScriptedPolicy(env)  # plans for env's scene
        else:
            out["scripted, too fast"] = lambda env, seed: baselines.ScriptedPolicy(
                env, speed=env.unwrapped.cfg.max_handle_speed, name="scripted, too fast")
    return out


RESIDUAL_KEYS = ("action_base", "residual_scale", "residual_after_plan", "residual_deadzone")


def baseline_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The env the baselines play: the runs', without residual actions (``action_base``), since a
    baseline's action is the whole handle command; the scene, physics and seeds stay the same."""
    return {k: v for k, v in env_kwargs.items() if k not in RESIDUAL_KEYS}


def _cell(summary: dict, key: str, percent: bool = False) -> str:
    if key not in summary:
        return "–"
    m, s = summary[key]
    return f"{100 * m:.0f} ± {100 * s:.0f} %" if percent else f"{m:.3f} ± {s:.3f}"


def format_table(rows: list[tuple[str, dict]]) -> str:
    header = "| policy | episodes | return | drape score | success rate | tear rate |"
    lines = [header, "|---|---|---|---|---|---|"]
    for name, s in rows:
        lines.append(f"| {name} | {s['episodes']} | {_cell(s, 'return')} | {_cell(s, 'drape_score')} | "
                     f"{_cell(s, 'is_success', True)} | {_cell(s, 'torn', True)} |")
    return "\n".join(lines)


def table_from_json(path: str | Path) -> tuple[str, dict[str, Any]]:
    """The table of a stored ``--json`` output (nothing is re-run), and the stored results."""
    results = json.loads(Path(path).read_text())
    rows = []
    for name, entry in results["policies"].items():
        s = entry["summary"]
        rows.append((f"PPO, mean ± std over {s['runs']} runs" if name == "PPO over runs" else name, s))
    return format_table(rows) + _gap_line(results.get("gap")), results


def check_overrides(env_id: str, run_kwargs: dict[str, Any], overrides: dict[str, Any]) -> None:
    """``--env-kwargs`` with a run may change the scene or the physics, not what the policy sees:
    ``ValueError`` if the run's env and the overridden one observe different spaces."""
    if not overrides:
        return
    seen = []
    for kwargs in (run_kwargs, {**run_kwargs, **overrides}):
        env = gym.make(env_id, **kwargs)
        seen.append(env.observation_space)
        env.close()
    if seen[0] != seen[1]:
        raise ValueError(f"--env-kwargs {overrides} changes the observation the run was trained on "
                         f"({seen[0]} → {seen[1]}); give only arguments that keep it")


def check_best_model(which: str, runs: list[Path], configs: list[dict], splits: list[str | None]) -> None:
    """``--model best`` is the checkpoint ``EvalCallback`` scored highest on the run's evaluation env.
    When that env drew the test scenes (``--eval-env-kwargs variations=test``, as the held-out runs do
    for their curves), scoring it on the test scenes reports a model picked on them: ``ValueError``."""
    if which != "best" or "test" not in splits:
        return
    for run, config in zip(runs, configs):
        flags = config.get("flags") or {}
        picked_on = {**config["env_kwargs"], **common.parse_kwargs(flags.get("eval_env_kwargs"))}.get("variations")
        if picked_on == "test":
            raise ValueError(f"--model best: {str(run)!r} chose its best_model.zip on the test scenes "
                             f"(--eval-env-kwargs variations=test), so its test score would be selected on the "
                             f"test set; evaluate --model final (or latest), or score the best model on 'train'")


def _describe(env_id: str, env_kwargs: dict, seeds: list[int]) -> str:
    return (f"Env `{env_id}` {json.dumps(env_kwargs) if env_kwargs else '(default scene)'}, "
            f"{len(seeds)} episodes per policy on seeds {seeds[0]}…{seeds[-1]}")


def _describe_splits(env_id: str, env_kwargs: dict, splits: dict[str, Any]) -> str:
    first = next(iter(splits.values()))["seeds"][0]
    return (f"{env_id} {env_kwargs}, scene variations {', '.join(splits)} "
            f"(episode i: variation i, seed {first} + i)")


def _gap_line(gap: dict[str, float] | None) -> str:
    if not gap:
        return ""
    return "\n\nGeneralisation gap (mean final drape score, train − test): " + "; ".join(
        f"{k} {v:+.3f}" for k, v in gap.items())


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("runs", nargs="*", help="run directories of agents/train_ppo.py (or model .zip files inside "
                                           "them); none: baselines only, on --env / --env-kwargs")
    p.add_argument("--env", default=common.DEFAULT_ENV_ID, help="env id when no run is given")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env arguments when no run is given (JSON object or key=value pairs); with runs, "
                        "arguments that replace the runs' own, e.g. to evaluate a policy trained at the fast "
                        "physics setting on the default physics (they must not change the observation)")
    p.add_argument("--episodes", type=int, default=None,
                   help="evaluation episodes per policy (default 20; with --variations, one per scene of the set)")
    p.add_argument("--variations", nargs="+", choices=("train", "validation", "test"), default=None, metavar="SPLIT",
                   help="evaluate on these scene-variation sets (episode i plays variation i); with train and "
                        "test the table adds each policy's generalisation gap (train − test)")
    p.add_argument("--seed", type=int, default=1000,
                   help="seed of the first episode (then +1 each); 1000 is agents/baselines.py's")
    p.add_argument("--model", choices=("final", "best", "latest"), default="final",
                   help="which model of each run (final, best by EvalCallback, latest checkpoint); 'best' is "
                        "refused on the test scenes when the run's EvalCallback picked it there")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the policy mean")
    p.add_argument("--baselines", nargs="*", default=["random", "scripted"], metavar="NAME",
                   help=f"baselines from agents/baselines.py to evaluate on the same seeds, of {list(BASELINES)} "
                        "(give the flag alone for none)")
    p.add_argument("--reuse", default=None, metavar="JSON",
                   help="take baseline results from this earlier --json output (same env, kwargs and seeds)")
    p.add_argument("--markdown", "--md", default=None, metavar="FILE",
                   help="also write the table here, headed by the command line, date and machine")
    p.add_argument("--from-json", default=None, metavar="JSON",
                   help="evaluate nothing: print (and --md write) the table of this earlier --json output")
    p.add_argument("--json", default=None, metavar="FILE", help="write per-episode results and summaries here")
    return p


def evaluate(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    report = Run("agents.evaluate", argv)  # command, start time and load for --md
    if args.from_json:
        if args.runs:
            raise ValueError("--from-json renders a stored result; give no runs with it")
        table, results = table_from_json(args.from_json)
        print(table)
        stored = results.get("command")
        source = f"`{stored}`" if stored else f"`{args.from_json}` (it stores no command)"
        moved = re.search(r"--json (\S+)", stored or "")
        if moved and Path(moved.group(1)) != Path(args.from_json):
            source += f", whose `--json` file is now `{args.from_json}`"
        where = (_describe_splits(results["env"], results["env_kwargs"], results["splits"]) if "splits" in results
                 else _describe(results["env"], results["env_kwargs"], results["seeds"]))
        report.write(args.markdown, f"{where}, deterministic actions.\n\n{table}",
                     source=source)
        return results
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.variations:
        return _evaluate_splits(args, argv, report)
    seeds = [args.seed + i for i in range(args.episodes or 20)]
    runs = [common.resolve_run(r) for r in args.runs]
    configs = [common.read_run_args(r) for r in runs]
    overrides = common.parse_kwargs(args.env_kwargs)
    if configs:
        env_id, env_kwargs = configs[0]["env"], {**configs[0]["env_kwargs"], **overrides}
        check_overrides(env_id, configs[0]["env_kwargs"], overrides)
    else:
        env_id, env_kwargs = args.env, common.parse_kwargs(args.env_kwargs)
    reused = {}
    if args.reuse:
        old = json.loads(Path(args.reuse).read_text())
        if (old["env"], old["env_kwargs"], old["seeds"]) != (env_id, env_kwargs, seeds):
            raise ValueError(f"--reuse {args.reuse}: it was measured on {old['env']} {old['env_kwargs']} with "
                             f"other seeds or env arguments; evaluate the baselines again")
        reused = {k: v for k, v in old["policies"].items() if not k.startswith("PPO")}
    check_best_model(args.model, runs, configs, [env_kwargs.get("variations")])
    for r, c in zip(runs, configs):
        if (c["env"], {**c["env_kwargs"], **overrides}) != (env_id, env_kwargs):
            raise ValueError(f"run {str(r)!r} was trained on {c['env']} {c['env_kwargs']}, "
                             f"not {env_id} {env_kwargs}: evaluate runs of one env together")

    env = gym.make(env_id, **env_kwargs)
    rows, results = [], {"env": env_id, "env_kwargs": env_kwargs, "seeds": seeds, "policies": {}}
    summaries = []
    for path, run in zip(args.runs, runs):
        model, stats = common.model_and_stats(path, args.model)
        policy = ppo_policy(model, stats, env_id, env_kwargs, deterministic=not args.stochastic,
                            frame_stack=run_frame_stack(common.read_run_args(run)))
        eps = run_episodes(env, lambda e, s: policy, seeds)
        summary = summarize_episodes(eps)
        summaries.append(summary)
        name = f"PPO {run.name}"
        rows.append((name, summary))
        results["policies"][name] = {"model": str(model), "summary": summary, "episodes": eps}
    if len(summaries) > 1:
        rows.append((f"PPO, mean ± std over {len(summaries)} runs", summarize_runs(summaries)))
        results["policies"]["PPO over runs"] = {"summary": rows[-1][1]}
    plain = baseline_kwargs(env_kwargs)
    benv = env if plain == env_kwargs else gym.make(env_id, **plain)
    for name, make in baseline_policies(args.baselines).items():
        if name in reused:
            results["policies"][name] = reused[name]
        else:
            eps = run_episodes(benv, make, seeds)
            results["policies"][name] = {"summary": summarize_episodes(eps), "episodes": eps}
        rows.append((name, results["policies"][name]["summary"]))
    env.close()
    benv.close()

    table = format_table(rows)
    return _finish(args, argv, report, _describe(env_id, env_kwargs, seeds), table, results)


def _finish(args, argv, report, where: str, table: str, results: dict[str, Any]) -> dict[str, Any]:
    """Print the table, write it (``--md``) and the results (``--json``)."""
    print(table)
    command = "python -m agents.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    report.write(args.markdown, f"{where}, {'stochastic' if args.stochastic else 'deterministic'} PPO "
                                f"actions ({args.model} model).\n\n{table}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({**results, "command": command}, indent=2))
    return results


def _evaluate_splits(args, argv, report) -> dict[str, Any]:
    """Every policy on each variation set of ``--variations`` (variation i in episode i, seed
    ``seed + i``), one table, plus the train − test gap when both splits are asked for."""
    runs = [common.resolve_run(r) for r in args.runs]
    configs = [common.read_run_args(r) for r in runs]
    overrides = common.parse_kwargs(args.env_kwargs)
    if configs:
        env_id, base_kwargs = configs[0]["env"], {**configs[0]["env_kwargs"], **overrides}
        first = {"variations": args.variations[0]}  # a set the evaluation loads anyway
        check_overrides(env_id, {**configs[0]["env_kwargs"], **first}, {**overrides, **first})
        for r, c in zip(runs, configs):
            if c["env"] != env_id or {k: v for k, v in {**c["env_kwargs"], **overrides}.items() if k != "variations"} != \
                    {k: v for k, v in base_kwargs.items() if k != "variations"}:
                raise ValueError(f"run {str(r)!r} was trained on {c['env']} {c['env_kwargs']}: evaluate runs of one env together")
    else:
        env_id, base_kwargs = args.env, overrides
    check_best_model(args.model, runs, configs, args.variations)
    policies: dict[str, Callable[[gym.Env, int], Policy]] = {}
    for path, run, config in zip(args.runs, runs, configs):
        model, stats = common.model_and_stats(path, args.model)
        policies[f"PPO {run.name}"] = (lambda m, st, fs: lambda e, s: ppo_policy(
            m, st, env_id, {**base_kwargs, **first}, deterministic=not args.stochastic,
            frame_stack=fs))(model, stats, run_frame_stack(config))
    policies.update(baseline_policies(args.baselines))
    results: dict[str, Any] = {"env": env_id, "env_kwargs": base_kwargs, "splits": {}, "policies": {}}
    rows = []
    means: dict[str, dict[str, float]] = {}
    for split in args.variations:
        env = gym.make(env_id, **{**base_kwargs, "variations": split})
        plain = baseline_kwargs(base_kwargs)
        benv = env if plain == base_kwargs else gym.make(env_id, **{**plain, "variations": split})
        n = len(env.unwrapped.variations)
        count = args.episodes or n
        seeds = [args.seed + i for i in range(count)]
        idx = [i % n for i in range(count)]
        results["splits"][split] = {"seeds": seeds, "variations": idx}
        ppo = []
        for name, make in policies.items():
            cached = {}

            def once(e, s, make=make, cached=cached):  # one policy object per table row (PPO loads once)
                if "p" not in cached or not name.startswith("PPO"):
                    cached["p"] = make(e, s)
                return cached["p"]

            eps = run_episodes(env if name.startswith("PPO") else benv, once, seeds, idx)
            summary = summarize_episodes(eps)
            label = f"{name} [{split}]"
            rows.append((label, summary))
            results["policies"][label] = {"summary": summary, "episodes": eps}
            means.setdefault(name, {})[split] = summary["drape_score"][0]
            if name.startswith("PPO"):
                ppo.append(summary)
        if len(ppo) > 1:
            label = f"PPO, mean ± std over {len(ppo)} runs [{split}]"
            rows.append((label, summarize_runs(ppo)))
            results["policies"][label] = {"summary": rows[-1][1]}
        env.close()
        benv.close()
    if {"train", "test"} <= set(args.variations):
        results["gap"] = {k: v["train"] - v["test"] for k, v in means.items()}
    table = format_table(rows) + _gap_line(results.get("gap"))
    return _finish(args, argv, report, _describe_splits(env_id, base_kwargs, results["splits"]), table, results)


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(evaluate, argv)


if __name__ == "__main__":
    sys.exit(main())
