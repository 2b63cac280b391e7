"""Record a trained policy (or a baseline) as a GIF or MP4 from the env's ``rgb_array`` render.

Examples::

    python -m agents.enjoy runs/quickstart                      # → runs/quickstart/policy.gif
    python -m agents.enjoy runs/quickstart --out docs/ppo.gif --episodes 2 --seed 7
    python -m agents.enjoy runs/quickstart --baseline scripted --out /tmp/scripted.gif

MP4 needs an imageio video plugin (``pip install imageio-ffmpeg`` or ``av``); GIF needs only Pillow.
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/enjoy.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents import common
from agents.evaluate import baseline_policies, check_overrides, ppo_policy, reset_policy, run_frame_stack


def record(env: gym.Env, make_policy, seeds: list[int], every: int = 1,
           variations: list[int] | None = None) -> tuple[list[np.ndarray], list[float]]:
    """Frames (every ``every``-th step, plus each episode's first and last) and episode returns;
    with ``variations``, episode i plays scene variation ``variations[i]``."""
    frames, returns = [], []
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed, options=None if variations is None else {"variation": variations[i]})
        policy = make_policy(env, seed)
        reset_policy(policy)
        frames.append(env.render())
        total, step, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            step += 1
            done = terminated or truncated
            if step % every == 0 or done:
                frames.append(env.render())
        returns.append(total)
    return frames, returns


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        iio.imwrite(path, np.stack(frames), duration=1000.0 / fps, loop=0)
    elif path.suffix.lower() == ".mp4":
        try:
            iio.imwrite(path, np.stack(frames), fps=fps)
        except Exception as e:  # no video plugin installed
            raise ValueError(f"cannot write MP4 ({e}); `pip install imageio-ffmpeg` or use --out *.gif") from None
    else:
        raise ValueError(f"--out must end in .gif or .mp4, got {path.name!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.enjoy", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run", help="run directory of agents/train_ppo.py (or a model .zip inside one)")
    p.add_argument("--out", default=None, help="output .gif or .mp4 (default: <run>/policy.gif)")
    p.add_argument("--episodes", type=int, default=1, help="episodes to record, one after another")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    p.add_argument("--model", choices=("final", "best", "latest"), default="final", help="which model of the run")
    p.add_argument("--baseline", choices=("random", "scripted", "fast"), default=None,
                   help="record this baseline on the run's env instead of the trained policy")
    p.add_argument("--variations", choices=("train", "validation", "test"), default=None,
                   help="play on this scene-variation set (e.g. test: held-out scenes)")
    p.add_argument("--variation-ids", type=int, nargs="+", default=None, metavar="I",
                   help="with --variations: the scenes to record, one episode each")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env arguments that replace the run's own (JSON object or key=value pairs), e.g. the "
                        "default physics for a policy trained at the fast setting")
    p.add_argument("--every", type=int, default=1, help="keep every k-th frame (smaller files)")
    p.add_argument("--fps", type=float, default=None, help="playback rate (default: the env's render_fps / every)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.episodes < 1 or args.every < 1:
            raise ValueError(f"--episodes and --every must be >= 1, got {args.episodes} and {args.every}")
        if args.fps is not None and not args.fps > 0:
            raise ValueError(f"--fps must be > 0, got {args.fps}")
        run = common.resolve_run(args.run)
        cfg = common.read_run_args(run)
        overrides = common.parse_kwargs(args.env_kwargs)
        kwargs = {**cfg["env_kwargs"], **overrides}
        if args.variations:
            kwargs["variations"] = args.variations
        elif args.variation_ids:
            raise ValueError("--variation-ids needs --variations train or test")
        if not args.baseline:
            split = {"variations": kwargs["variations"]} if "variations" in kwargs else {}
            check_overrides(cfg["env"], {**cfg["env_kwargs"], **split}, {**overrides, **split})
        env = gym.make(cfg["env"], render_mode="rgb_array", **kwargs)
        if args.baseline:
            make = next(iter(baseline_policies([args.baseline]).values()))
        else:
            model, stats = common.model_and_stats(args.run, args.model)
            policy = ppo_policy(model, stats, cfg["env"], cfg["env_kwargs"], frame_stack=run_frame_stack(cfg))
            make = lambda e, s: policy  # noqa: E731
        ids = args.variation_ids
        n = len(ids) if ids else args.episodes
        frames, returns = record(env, make, [args.seed + i for i in range(n)], args.every, ids)
        fps = args.fps or env.metadata.get("render_fps", 20) / args.every
        env.close()
        out = Path(args.out) if args.out else run / "policy.gif"
        write_video(out, frames, fps)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({len(frames)} frames at {fps:g} fps); episode returns {np.round(returns, 3).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
