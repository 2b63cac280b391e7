"""Where a native vector step of ClothDrag-v2 goes, against a physics-only loop, at 1 to 256 envs;
the bytes each sub-env costs; and the first ``gym.make`` + ``reset`` + ``step`` with a cold and a
warm Numba cache.

1. **Split.** For each ``num_envs``, the native vector env at v2's defaults takes uniform random
   actions (so episodes end often, by tearing, and autoresets matter) and a *physics-only loop*
   steps a second solver built the same way (same cloths, same substeps, same batch) with one
   control step per cloth per call and no task at all. The two are timed in turn within each
   repeat (medians over repeats). A step's wall time is split, per vector step, into

   - ``physics``: the physics-only loop's time per call;
   - ``reset motion``: the env's ``Solver.step`` calls beyond that (the autoresetting sub-envs'
     start motion runs inside the same call, ``task.OFFSET_STEPS`` control steps each);
   - ``task metrics``: ``evaluate`` (reward terms, score, termination inputs; compiled);
   - ``observation``: ``observe``;
   - ``Python``: the rest of ``step`` (checks, actions, draws of resetting sub-envs, infos).

   "env / physics" is the step's time over the physics-only loop's.
2. **Memory.** Bytes allocated (``tracemalloc``, which sees NumPy's buffers) by building and
   resetting a vector env of ``n`` sub-envs, for two sizes: the difference per extra sub-env.
3. **Start-up.** A fresh process runs ``gym.make("ClothDrag-v2")`` + ``reset`` + ``step`` and then
   ``gym.make_vec(..., num_envs=16)`` + ``reset`` + ``step``, with an empty ``NUMBA_CACHE_DIR``
   (cold: every kernel compiled) and with the cache that run filled (warm).

    python -m cloth_env.bench.step --md docs/results/step_split.md
    python -m cloth_env.bench.step --num-envs 16 --repeats 3 --no-startup   # a quick look
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

ENV_ID = "ClothDrag-v2"
NUM_ENVS = (1, 4, 16, 64, 256)
PARTS = ("physics", "reset motion", "task metrics", "observation", "Python")


def _vector(n: int, kwargs: dict | None = None):
    import gymnasium as gym

    import cloth_env  # noqa: F401

    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **(kwargs or {})).unwrapped


class _Timed:
    """Wraps a bound method, adding its wall time to ``spent[key]``."""

    def __init__(self, fn, spent: dict, key: str) -> None:
        self.fn, self.spent, self.key = fn, spent, key

    def __call__(self, *a, **k):
        t = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.spent[self.key] += time.perf_counter() - t


class Split:
    """One vector env of ``n`` sub-envs with timers on its solver, metrics and observation, and
    the physics-only loop over a twin solver (same cloths, substeps and batch)."""

    def __init__(self, n: int, seed: int = 0) -> None:
        from cloth_env.envs import _build as build
        from cloth_env.envs import task

        self.n = n
        self.env = env = _vector(n)
        env.reset(seed=seed)
        self.spent = dict.fromkeys(("solver", "task metrics", "observation"), 0.0)
        env.solver.step = _Timed(env.solver.step, self.spent, "solver")
        env.evaluate = _Timed(env.evaluate, self.spent, "task metrics")
        env.observe = _Timed(env.observe, self.spent, "observation")
        # the twin: the same solver, its cloths in the env's scenes, from the env's current state
        self.solver = build.env_solver(env.cfg, env.scene, env.variations, batch=n)
        self.state = self.solver.make_state()
        self.state.assign(env.state)
        self.speed = env.cfg.max_handle_speed
        self.task = task
        self.rng = np.random.default_rng(seed)
        self.resets = 0
        self.done = np.zeros(n, dtype=bool)  # the last step's ends: the sub-envs the next step resets

    def env_block(self, steps: int) -> dict:
        env = self.env
        actions = self.rng.uniform(-1, 1, (steps, self.n, 3))
        for k in self.spent:
            self.spent[k] = 0.0
        t = time.perf_counter()
        for a in actions:
            self.resets += int(self.done.sum())
            _, _, terminated, truncated, _ = env.step(a)
            self.done = np.asarray(terminated) | np.asarray(truncated)
        total = time.perf_counter() - t
        return {"total": total / steps, **{k: v / steps for k, v in self.spent.items()}}

    def physics_block(self, steps: int) -> float:
        from cloth_env.sim import Control

        actions = self.rng.uniform(-1, 1, (steps, self.n, 3)) * self.speed
        t = time.perf_counter()
        for a in actions:
            self.solver.step(self.state, control=Control(handle_velocity=a))
        return (time.perf_counter() - t) / steps


def split_table(nums, repeats: int, env_steps: int) -> list[str]:
    """Table 1 (ms per vector step, medians over ``repeats``; each block ``env_steps`` env-steps)."""
    rows = ["| envs | substeps | env-steps/s | physics-only env-steps/s | env / physics | "
            + " | ".join(f"{p} (ms)" for p in PARTS) + " | outside physics | resets per 100 env-steps |",
            "|" + "---|" * (7 + len(PARTS))]
    print("\n".join(rows), flush=True)
    for n in nums:
        s = Split(n)
        steps = max(8, env_steps // n)
        s.env_block(2), s.physics_block(2)  # warm-up
        s.resets = 0
        env_t, phys_t = [], []
        for _ in range(repeats):
            env_t.append(s.env_block(steps))
            phys_t.append(s.physics_block(steps))
        med = {k: float(np.median([e[k] for e in env_t])) for k in env_t[0]}
        phys = float(np.median(phys_t))
        part = {"physics": phys, "reset motion": max(med["solver"] - phys, 0.0),
                "task metrics": med["task metrics"], "observation": med["observation"],
                "Python": med["total"] - med["solver"] - med["task metrics"] - med["observation"]}
        outside = (med["total"] - med["solver"]) / med["total"]
        resets = 100 * s.resets / (repeats * steps * n)
        rows.append(f"| {n} | {s.env.solver.substeps} | {n / med['total']:,.0f} | {n / phys:,.0f} | "
                    f"{med['total'] / phys:.2f}× | " + " | ".join(f"{1e3 * part[p]:.3f}" for p in PARTS)
                    + f" | {100 * outside:.1f} % | {resets:.1f} |")
        print(rows[-1], flush=True)
        s.env.close()
    return rows


def bytes_per_env(small: int = 1, large: int = 65) -> tuple[float, int, int]:
    """Bytes per extra sub-env between vector envs of ``small`` and ``large`` sub-envs (built and
    reset while ``tracemalloc`` traces), and the two totals."""
    _vector(1).reset(seed=0)  # imports, registrations, compiled code: not per sub-env
    totals = []
    for n in (small, large):
        tracemalloc.start()
        env = _vector(n)
        env.reset(seed=0)
        env.step(np.zeros((n, 3)))
        totals.append(tracemalloc.get_traced_memory()[0])
        tracemalloc.stop()
        env.close()
        del env
    return (totals[1] - totals[0]) / (large - small), totals[0], totals[1]


STARTUP = """
import time
t0 = time.perf_counter()
import gymnasium as gym, numpy as np, cloth_env
t1 = time.perf_counter()
env = gym.make({env_id!r}); env.reset(seed=0); env.step(env.action_space.sample())
t2 = time.perf_counter()
envs = gym.make_vec({env_id!r}, num_envs=16, vectorization_mode="vector_entry_point")
envs.reset(seed=0); envs.step(np.zeros((16, 3)))
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def startup(repeats: int) -> list[tuple[str, list[float]]]:
    """(cache, [import, first single make+reset+step, first vector make+reset+step]) medians."""
    out = []
    cache = tempfile.mkdtemp()
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    code = STARTUP.format(env_id=ENV_ID)
    for label in ("cold", "warm"):
        times = []
        for r in range(repeats):
            run_env = env if label == "warm" else {**env, "NUMBA_CACHE_DIR": tempfile.mkdtemp()}
            res = subprocess.run([sys.executable, "-c", code], env=run_env, capture_output=True, text=True,
                                 check=True)
            times.append([float(v) for v in res.stdout.split()])
            if label == "cold" and r == 0:  # fill the warm cache
                subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, check=True)
        out.append((label, list(np.median(np.array(times), axis=0))))
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, nargs="+", default=list(NUM_ENVS))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--env-steps", type=int, default=3200, help="env-steps per block (vector steps: this / num_envs, >= 8)")
    p.add_argument("--startup-repeats", type=int, default=3)
    p.add_argument("--no-startup", action="store_true", help="skip the start-up table")
    p.add_argument("--no-memory", action="store_true", help="skip the memory table")
    add_md_argument(p)
    args = p.parse_args(argv)
    for name in ("repeats", "env_steps", "startup_repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if any(n < 1 or n > 4096 for n in args.num_envs):
        p.error(f"--num-envs must be in [1, 4096], got {args.num_envs}")
    run = Run("cloth_env.bench.step", argv).tee()
    print(f"{ENV_ID} at its defaults, native vector env, uniform random actions; {args.repeats} repeats "
          f"of {args.env_steps} env-steps (env and physics-only loop in turn), medians; ms per vector step\n")
    split_table(args.num_envs, args.repeats, args.env_steps)
    if not args.no_memory:
        per, a, b = bytes_per_env()
        print(f"\nMemory (tracemalloc, build + reset + step): 1 sub-env {a / 1e6:.2f} MB, 65 sub-envs "
              f"{b / 1e6:.2f} MB: **{per / 1e3:.0f} kB per sub-env**")
    if not args.no_startup:
        print(f"\nFirst use in a fresh process, medians of {args.startup_repeats} (s)\n")
        print("| Numba cache | import cloth_env | gym.make + reset + step | then make_vec(16) + reset + step |")
        print("|---|---|---|---|")
        for label, t in startup(args.startup_repeats):
            print(f"| {label} | {t[0]:.2f} | {t[1]:.2f} | {t[2]:.2f} |", flush=True)
    run.finish(args.md)


if __name__ == "__main__":
    main()
