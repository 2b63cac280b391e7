"""float32 against float64 (``Solver(dtype=...)``, issue 14 lever 2): speed and drape difference.

1. ns per spring per substep of ``Solver.step`` on the ClothDrag-v0 scene
   (``build_scene(TaskConfig())``: 16×16 cloth, drag, ground plane + sphere, tearing) and on the
   same cloth without colliders and tearing, at batch 1, 16 and 64. Both precisions are built
   in this process and timed alternately (interleaved repeats), from the same settled start;
   each figure is the median over repeats, the ratio the median of the per-repeat ratios.
2. env-steps/s of the native vector env (``gym.make_vec("ClothDrag-v0", num_envs=16,
   vectorization_mode="vector_entry_point", dtype=...)``), random actions, interleaved.
3. The target drape of ClothDrag-v0 (``reference_drape``) in float32 against float64 (mean and
   max particle distance), next to a float64 run whose start is moved by 1e-9 m (how far the
   scripted episode amplifies any tiny difference).

    python -m cloth_env.bench.precision            # full run
    python -m cloth_env.bench.precision --quick    # fewer repeats
    python -m cloth_env.bench.precision --cpu  # process CPU time: steadier on a loaded machine
    python -m cloth_env.bench.precision --cpu --md docs/results/precision.md
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

BATCHES = (1, 16, 64)
DTYPES = ("float64", "float32")


def _scenes():
    from cloth_env.envs.task import TaskConfig, build_scene
    from cloth_env.sim import Scene

    full = build_scene(TaskConfig())
    return {"colliders + tearing (v0 scene)": full,
            "no colliders, no tearing": Scene(full.model, drag=full.drag)}


def bench_solver(batches, repeats, clock, work_s=0.03):
    import numba

    from cloth_env.envs import task
    from cloth_env.sim import Control, Solver

    cfg = task.TaskConfig()
    settled = task.settled_state(cfg)
    rows = []
    for label, scene in _scenes().items():
        s = scene.model.n_springs
        for b in batches:
            sols = {d: Solver(scene, dt=cfg.dt, batch=b, dtype=d) for d in DTYPES}
            start = sols["float64"].make_state()
            start.x[...] = settled.x
            start.v[...] = settled.v
            ctrl = Control(handle_velocity=np.zeros((b, 3)))
            for sol in sols.values():
                sol.step(start.copy(), control=ctrl)  # compile / load from cache
            sub = sols["float64"].substeps
            steps = max(1, round(work_s / (sub * s * b * 2e-9)))
            t = {d: [] for d in DTYPES}
            for _ in range(repeats):
                for d, sol in sols.items():
                    st = start.copy()
                    t0 = clock()
                    for _ in range(steps):
                        sol.step(st, control=ctrl)
                    t[d].append((clock() - t0) / (steps * sub * s * b))
            ratio = np.median(np.array(t["float64"]) / np.array(t["float32"]))
            rows.append(dict(scene=label, batch=b, substeps=sub, threads=numba.get_num_threads(),
                             ns64=1e9 * float(np.median(t["float64"])), ns32=1e9 * float(np.median(t["float32"])),
                             ratio=float(ratio)))
            print(f"  {label}, batch {b}: done", file=sys.stderr, flush=True)
    return rows


def bench_vector_env(num_envs, repeats, env_steps, clock):
    import gymnasium as gym

    import cloth_env  # noqa: F401

    steps = max(2, env_steps // num_envs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (repeats, steps, num_envs, 3)).astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # "v0 is out of date"
        envs = {d: gym.make_vec("ClothDrag-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                                dtype=d) for d in DTYPES}
    for e in envs.values():
        e.reset(seed=0)
        e.step(actions[0, 0])
    t = {d: [] for d in DTYPES}
    for r in range(repeats):
        for d, e in envs.items():
            t0 = clock()
            for a in actions[r]:
                e.step(a)
            t[d].append((clock() - t0) / (steps * num_envs))
    for e in envs.values():
        e.close()
    return {d: 1.0 / float(np.median(v)) for d, v in t.items()}, float(
        np.median(np.array(t["float64"]) / np.array(t["float32"])))


def drape_difference():
    from cloth_env.envs import objectives, task
    from cloth_env.sim import Control

    cfg64, cfg32 = task.TaskConfig(), task.TaskConfig(dtype="float32")
    r64, r32 = task.reference_drape(cfg64), task.reference_drape(cfg32)
    # float64 from a start moved by 1e-9 m (free particles): the episode's sensitivity.
    solver = task.make_solver(cfg64)
    state = task.settled_state(cfg64)
    state.x += 1e-9 * np.random.default_rng(0).normal(size=state.x.shape) * (solver.model.inv_mass > 0)[:, None]
    wps, index, h = task.scripted_waypoints(cfg64), np.zeros((), np.int64), solver.model.handle
    for _ in range(cfg64.reference_steps):
        a, index = task.scripted_action(state.x[h], index, wps, cfg64.scripted_speed, cfg64)
        solver.step(state, control=Control(handle_velocity=task.action_to_velocity(a, state.x[h], cfg64)))
    out = {}
    for name, x in (("float32 target", r32), ("float64, start moved 1e-9 m", state.x)):
        d = np.linalg.norm(x - r64, axis=-1)
        out[name] = (1e3 * float(d.mean()), 1e3 * float(d.max()),
                     float(objectives.drape_score(task.mean_distance(x, r64), cfg64)))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="3 repeats, fewer env steps")
    p.add_argument("--repeats", type=int, default=None, help="repeats per figure (default 7, quick 3)")
    p.add_argument("--cpu", action="store_true",
                   help="time process CPU time (all threads) instead of wall time: steadier on a loaded machine")
    add_md_argument(p)
    a = p.parse_args(argv)
    clock = time.process_time if a.cpu else time.perf_counter
    repeats = a.repeats or (3 if a.quick else 7)
    if repeats < 1:
        p.error("--repeats must be >= 1")
    import numba

    run = Run("cloth_env.bench.precision", argv).tee()
    print(f"ClothDrag-v0 16×16 cloth (1378 springs), dt 0.05 s; float64 and float32 solvers timed alternately "
          f"in one process, {repeats} repeats, medians; {numba.get_num_threads()} Numba threads, "
          f"{os.cpu_count()} CPUs; {'process CPU time (summed over threads)' if a.cpu else 'wall time'} "
          "(shared machine: compare the ratios, not the absolute figures).\n")
    rows = bench_solver(BATCHES, repeats, clock)
    print("**Solver.step, ns per spring per substep** (float64 / float32 = speed-up)\n")
    print("| scene | batch | substeps | float64 | float32 | float64 / float32 |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['batch']} | {r['substeps']} | {r['ns64']:.2f} | {r['ns32']:.2f} | "
              f"{r['ratio']:.2f}× |")
    sps, ratio = bench_vector_env(16, repeats, 256 if a.quick else 512, clock)
    print("\n**Native vector env, 16 envs** (`gym.make_vec(\"ClothDrag-v0\", num_envs=16, "
          "vectorization_mode=\"vector_entry_point\", dtype=...)`, uniform random actions)\n")
    print("| dtype | env-steps/s |")
    print("|---|---|")
    for d, v in sps.items():
        print(f"| {d} | {v:,.0f} |")
    print(f"| speed-up of float32 | {ratio:.2f}× |")
    print("\n**Target drape of ClothDrag-v0** (`reference_drape`, 150 scripted steps) against float64's\n")
    print("| run | mean distance (mm) | max distance (mm) | drape score vs the float64 target |")
    print("|---|---|---|---|")
    for name, (mean, mx, score) in drape_difference().items():
        print(f"| {name} | {mean:.2f} | {mx:.2f} | {score:.4f} |")
    run.finish(a.md)


if __name__ == "__main__":
    main()
