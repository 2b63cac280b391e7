"""Speed of the headless camera (``cloth_env.envs.camera.render_batch``), alone and next to a
native vector-env step.

1. Frames/s of one ``render_batch`` call for 1 and 16 cloths, 64×64 and 128×128, depth / rgb /
   rgbd: 16×16 cloths with a fixed, smooth "draped-ish" deformation (a different one per cloth,
   plus 5 mm seeded noise) and a sphere per cloth, in the default ClothDrag camera. Each repeat
   times a run of consecutive calls; the table gives medians over repeats.
2. The cost of image observations against the native ``ClothDrag-v1`` vector env
   (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, random actions), measured side
   by side: each repeat times one vector step, then what the env would add to it on that step's
   state: the triangles' visibility from the alive springs (torn cloth shows holes) and one
   ``render_batch`` of every sub-env. The overhead is median(render) / median(step).

    python -m cloth_env.bench.camera            # 16 envs for the side-by-side, more repeats
    python -m cloth_env.bench.camera --quick    # fewer repeats (≈ 5 s with a warm Numba cache)
    python -m cloth_env.bench.camera --quick --md docs/results/camera.md   # also write the tables

On a shared machine only the ratios are meaningful (see the load average in the header).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

SIZES = (64, 128)
BATCHES = (1, 16)
MODES = ("depth", "rgb", "rgbd")


def draped_cloths(batch: int, rows: int = 16, cols: int = 16, seed: int = 0) -> np.ndarray:
    """(batch, rows·cols, 3) fixed cloth shapes near ClothDrag's: the 0.5 m cloth pinned at
    (0, 0, 0.5), bulging towards +y and sagging, each cloth with its own phase, plus noise."""
    rng = np.random.default_rng(seed)
    r, c = np.divmod(np.arange(rows * cols), cols)
    u, v = c / (cols - 1), r / (rows - 1)
    out = np.empty((batch, rows * cols, 3))
    for b in range(batch):
        ph = 2 * np.pi * b / max(batch, 1)
        out[b, :, 0] = 0.5 * u - 0.08 * v * np.sin(np.pi * u + ph)
        out[b, :, 1] = 0.25 * np.sin(np.pi * v) * (0.6 + 0.4 * np.sin(np.pi * u + ph))
        out[b, :, 2] = 0.5 * (1 - v) * (0.8 + 0.2 * np.cos(np.pi * u + ph))
    out += 0.005 * rng.standard_normal(out.shape)
    return out


def _time(fn, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def bench_frames(repeats: int, budget_s: float = 0.02) -> dict:
    """Seconds per ``render_batch`` call, median over repeats, per (batch, size, mode)."""
    from cloth_env.envs.camera import Camera, grid_triangles, render_batch

    tri = grid_triangles(16, 16)
    cases = {}
    for b in BATCHES:
        x = draped_cloths(b)
        centers = np.array([0.11, 0.20, 0.12]) + 0.03 * np.sin(np.arange(b)[:, None] + np.arange(3))
        radii = 0.12 + 0.01 * np.cos(np.arange(b))
        for s in SIZES:
            cam = Camera(width=s, height=s)
            for m in MODES:
                fn = (lambda cam=cam, x=x, c=centers, r=radii, m=m: render_batch(cam, x, tri, c, r, m))
                fn()  # compile / load from the cache
                calls = max(1, int(budget_s / max(_time(fn, 1), 1e-6)))
                cases[b, s, m] = (fn, calls)
    times = {k: [] for k in cases}
    for _ in range(repeats):  # round-robin: load drift hits every case alike
        for k, (fn, calls) in cases.items():
            times[k].append(_time(fn, calls))
    return {k: float(np.median(v)) for k, v in times.items()}


def bench_vector(num_envs: int, steps: int) -> dict:
    """Median seconds of a native vector step and, on its state, of visibility + render_batch
    per (size, mode)."""
    import gymnasium as gym

    import cloth_env  # noqa: F401 (registers the ids)
    from cloth_env.envs.camera import Camera, grid_triangles, render_batch, triangle_springs

    env = gym.make_vec("ClothDrag-v1", num_envs, vectorization_mode="vector_entry_point")
    venv = env.unwrapped
    m = venv.model
    tri = grid_triangles(m.rows, m.cols)
    tri_springs = triangle_springs(m.springs, tri)
    cams = {s: Camera(width=s, height=s) for s in SIZES}
    rng = np.random.default_rng(0)
    env.reset(seed=0)

    def render(size, mode):
        st = venv.state
        visible = st.alive[:, tri_springs].min(-1) > 0.5
        sph = venv._scenes.sphere  # (num_envs, 4): centre, radius of each sub-env's sphere
        return render_batch(cams[size], st.x, tri, sph[:, :3], sph[:, 3], mode, visible=visible)

    keys = [(s, m) for s in SIZES for m in MODES]
    for k in keys:
        render(*k)
    t = {"step": [], **{k: [] for k in keys}}
    for _ in range(steps):
        a = rng.uniform(-1, 1, (num_envs, 3))
        t0 = time.perf_counter()
        env.step(a)
        t["step"].append(time.perf_counter() - t0)
        for k in keys:
            t0 = time.perf_counter()
            render(*k)
            t[k].append(time.perf_counter() - t0)
    env.close()
    return {k: float(np.median(v)) for k, v in t.items()}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and vector steps")
    p.add_argument("--num-envs", type=int, default=16, help="sub-envs of the side-by-side (default 16)")
    add_md_argument(p)
    a = p.parse_args(argv)
    run = Run("cloth_env.bench.camera", argv).tee()
    import numba

    repeats, steps = (9, 30) if a.quick else (21, 100)
    med = bench_frames(repeats)
    print(f"Frames/s of one `render_batch` call ({numba.get_num_threads()} Numba thread(s)); 16×16 cloth (450 "
          f"triangles), sphere and ground, default ClothDrag camera; median of {repeats} repeats.\n")
    print("| cloths | image | " + " | ".join(f"{m} frames/s | {m} µs/frame" for m in MODES) + " |")
    print("|---|---|" + "---|---|" * len(MODES))
    for b in BATCHES:
        for s in SIZES:
            cells = [f"{b / med[b, s, m]:,.0f} | {1e6 * med[b, s, m] / b:.0f}" for m in MODES]
            print(f"| {b} | {s}×{s} | " + " | ".join(cells) + " |")

    print(f"\nNext to a native `ClothDrag-v1` vector step ({a.num_envs} envs, random actions), side by side; "
          f"median of {steps} steps; render = triangle visibility from the alive springs + `render_batch`.\n")
    print("| image | vector step ms | mode | render ms | overhead vs positions | frames/s |")
    print("|---|---|---|---|---|---|")
    v = bench_vector(a.num_envs, steps)
    for s in SIZES:
        for mode in MODES:
            r = v[s, mode]
            print(f"| {s}×{s} | {1e3 * v['step']:.2f} | {mode} | {1e3 * r:.3f} | "
                  f"+{100 * r / v['step']:.1f} % | {a.num_envs / r:,.0f} |")
    run.finish(a.md)


if __name__ == "__main__":
    main()
