"""Drive the ClothDrag handle with the keyboard, as in the lab report.

    python -m cloth_env.play [--env ClothDrag-v2] [--speed 0.15] [--seed 0]

Arrow keys move the handle in x (left/right) and y (up = away from the cloth, towards the sphere);
``Q`` / ``A`` (or Page Up / Page Down) move it up / down; ``R`` resets; ``Esc`` or closing the
window quits. ``--speed`` is the fraction of ``max_handle_speed`` (2 m/s) a key press commands.
The window title shows drape score, coverage and torn springs.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from cloth_env._versions import NEWEST_ID

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def key_action(pressed, pg, speed: float) -> np.ndarray:
    """Map the pressed-key array of pygame to an action in [-1, 1]³."""
    ax = (pressed[pg.K_RIGHT] - pressed[pg.K_LEFT])
    ay = (pressed[pg.K_UP] - pressed[pg.K_DOWN])
    az = (pressed[pg.K_q] or pressed[pg.K_PAGEUP]) - (pressed[pg.K_a] or pressed[pg.K_PAGEDOWN])
    return (speed * np.array([ax, ay, az], dtype=np.float64)).astype(np.float32)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Keyboard control of a ClothDrag env (arrows, Q/A, R, Esc).")
    p.add_argument("--env", default=NEWEST_ID, help="registered ClothDrag id")
    p.add_argument("--speed", type=float, default=0.15, help="action magnitude per key, in (0, 1]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-frames", type=int, default=0, help="stop after this many steps (0 = never)")
    args = p.parse_args(argv)
    if not 0.0 < args.speed <= 1.0:
        p.error(f"--speed must be in (0, 1], got {args.speed}")

    import gymnasium as gym
    import pygame as pg

    import cloth_env  # noqa: F401

    env = gym.make(args.env, render_mode="human", max_episode_steps=10**9)
    obs, info = env.reset(seed=args.seed)
    frames, ret = 0, 0.0
    try:
        while True:
            quit_ = reset = False
            for event in pg.event.get():
                if event.type == pg.QUIT or (event.type == pg.KEYDOWN and event.key == pg.K_ESCAPE):
                    quit_ = True
                elif event.type == pg.KEYDOWN and event.key == pg.K_r:
                    reset = True
            if quit_:
                break
            action = key_action(pg.key.get_pressed(), pg, args.speed)
            obs, r, terminated, truncated, info = env.step(action)
            ret += r
            frames += 1
            pg.display.set_caption(f"{args.env}  drape {info['drape_score']:.2f}  coverage "
                                   f"{info['coverage']:.2f}  torn {info['torn_total']}  return {ret:.1f}")
            if terminated or truncated or reset:
                why = "destroyed" if info["destroyed"] else "instability" if info["instability"] else "reset"
                print(f"episode end ({why}): return {ret:.2f}, drape score {info['drape_score']:.3f}")
                obs, info = env.reset()
                ret = 0.0
            if args.max_frames and frames >= args.max_frames:
                break
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
