"""A good and a bad ClothDrag-v2 drape of the same test scene, side by side with their scores.

The good one is the planner's episode (its recorded actions, replayed), the other the scripted
plan's, on test scene ``--scene`` with the evaluation's seed (1000 + scene). Each panel is the
final frame from the front camera, with the cap cover, mean speed and drape score.

    python docs/examples/v2_drapes.py runs/planner_v2_test.npz --scene 0 --out docs/v2_drapes.png
"""
import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # agents/ from a checkout

import gymnasium as gym  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import cloth_env  # noqa: E402,F401
from agents.baselines import ScriptedPolicy  # noqa: E402


def final_frame(env, seed, scene, act):
    obs, info = env.reset(seed=seed, options={"variation": scene})
    for t in range(150):
        obs, _, term, trunc, info = env.step(act(t, obs))
        if term or trunc:
            break
    return env.render(), info


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("planner", help="agents.planner --out file")
    p.add_argument("--scene", type=int, default=0)
    p.add_argument("--out", default="docs/v2_drapes.png")
    args = p.parse_args()
    with np.load(args.planner) as f:
        i = int(np.flatnonzero(f["variations"] == args.scene)[0])
        actions, seed = f["actions"][i], int(f["seeds"][i])
    env = gym.make("ClothDrag-v2", variations="test", render_mode="rgb_array", render_size=(360, 270))
    good = final_frame(env, seed, args.scene, lambda t, obs: actions[t])
    plan = ScriptedPolicy(env)
    env.reset(seed=seed, options={"variation": args.scene})
    plan.reset()
    bad = final_frame(env, seed, args.scene, lambda t, obs: plan(obs))
    fig, axes = plt.subplots(1, 2, figsize=(7.2, 2.9), dpi=100)
    for ax, (img, info), name in zip(axes, (good, bad), ("CEM planner", "scripted plan")):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"{name}: score {info['drape_score']:.2f}\ncap cover {info['cap_cover']:.2f}, "
                     f"mean speed {info['mean_speed'] * 100:.1f} cm/s", fontsize=9)
    fig.suptitle(f"ClothDrag-v2, test scene {args.scene}, seed {seed}: final frames", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
