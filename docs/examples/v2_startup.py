"""The first ``gym.make("ClothDrag-v2", variations=SPLIT)`` + ``reset()`` in a fresh process, timed
three ways: an empty variation cache directory with a warm Numba cache (the set is made: its
scenes settled), the same with an empty Numba cache too (every kernel compiled), and both caches
warm (the set loaded from disk). Median of ``--repeats`` fresh processes each.

    python docs/examples/v2_startup.py --md docs/results/v2_startup.md
"""
import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from cloth_env.bench.report import Run, add_md_argument  # noqa: E402

CHILD = """
import time
t = time.perf_counter()
import gymnasium as gym, cloth_env
env = gym.make("ClothDrag-v2", variations={split!r})
env.reset(seed=0)
v = env.unwrapped.variations
print(time.perf_counter() - t, v.generation_time or 0.0, len(v))
"""


def child(split: str, env: dict) -> tuple[float, float, int]:
    out = subprocess.run([sys.executable, "-c", CHILD.format(split=split)], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    return float(out[0]), float(out[1]), int(out[2])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--splits", nargs="+", default=["train", "test"])
    p.add_argument("--repeats", type=int, default=3)
    add_md_argument(p)
    args = p.parse_args()
    run = Run("docs/examples/v2_startup.py").tee()
    base = dict(os.environ)
    print("| split | scenes | Numba cache | variation cache | first make + reset (s, median) | of which making the set (s) |")
    print("|---|---|---|---|---|---|")
    for split in args.splits:
        for numba_cache, var_cache in (("warm", "empty"), ("cold", "empty"), ("warm", "warm")):
            rows = []
            warm_dir = tempfile.mkdtemp()
            child(split, {**base, "CLOTH_ENV_CACHE": warm_dir})  # fills the variation cache
            for _ in range(args.repeats):
                env = {**base, "CLOTH_ENV_CACHE": warm_dir if var_cache == "warm" else tempfile.mkdtemp()}
                if numba_cache == "cold":
                    env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()
                rows.append(child(split, env))
            t = np.median([r[0] for r in rows])
            g = np.median([r[1] for r in rows])
            print(f"| {split} | {rows[0][2]} | {numba_cache} | {var_cache} | {t:.1f} | {g:.1f} |", flush=True)
    run.finish(args.md)


if __name__ == "__main__":
    main()
