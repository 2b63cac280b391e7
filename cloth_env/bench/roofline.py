"""The float32 grid kernel against a roofline measured on this machine.

Three ceilings, each measured here with a small Numba kernel compiled with the same flags as the
cloth kernels (``cloth_env.sim._jit``), on 1 thread and on all threads:

- **copy** (STREAM-like ``b[i] = a[i]``, float32) at the size of one thread's share of the
  v2 batch's buffers (cache-resident) and at 256 MB (memory): bytes per second, counted as
  STREAM does (one read and one write per element);
- **FMA**: eight independent chains of ``a = a·c + d`` per element (one fused multiply-add per
  link, vectorised over elements): vector-lane operations per second;
- **sqrt + div**: ``y = 1 / sqrt(x)`` written as the kernel writes it (a square root, then a
  division): pairs per second.

The kernel's demand per spring-substep is counted from ``_kernels/grid.py`` (comments below:
operations per slot and per particle, buffers each pass reads and writes) and divided by each
ceiling; the largest quotient is the roofline bound. The measured kernel is ``Solver.step`` on
ClothDrag-v2's scene at batch 16 (the physics-only loop of ``bench.step``), and on the same cloth
without colliders and tearing.

    python -m cloth_env.bench.roofline --md docs/results/roofline.md
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim._jit import _FAST, prange

import numba

_par = numba.njit(parallel=True, **_FAST)

# -- the kernel's demand, counted from _kernels/grid.py and collide.py ------------------------------
# Per particle and substep, for the v2 scene (ground plane + sphere + tearing by strain) and for the
# bare cloth (no colliders, no tearing). "ops": arithmetic (an FMA counts 1) plus compares and
# selects, which issue on the same vector pipes; "sqrt", "div": square roots and divisions.
#  pass 1, per slot (6 per particle): difference 3, |d|² 3, relative velocity along d 7, force 4,
#    g = f·inv 1 (19 ops; the strain test adds 3) + 1 sqrt + 1 div; selects: |d| > 0 (2),
#    tearing (6);
#  pass 2: gather 72 (12 slots × 3 × (difference + FMA)), gravity 3, drag 6, integration 9 (90 ops);
#    the plane contact 24 ops + 1 sqrt + 1 div and ≈ 22 compares/selects, the sphere 28 ops
#    + 2 sqrt + 4 div and ≈ 26 compares/selects, the kinematic-particle selects 7.
DEMAND = {
    "v2 scene": {"ops": 6 * (19 + 3 + 2 + 6) + 90 + (24 + 22) + (28 + 26) + 7, "sqrt": 6 + 3, "div": 6 + 5},
    "no colliders, no tearing": {"ops": 6 * (19 + 2) + 90, "sqrt": 6, "div": 6},
}
# Floats each pass touches per particle (float32, 4 bytes): pass 1 reads x, v (6 arrays) and rest,
# k, nu, alive of 6 slots (24) and writes g and alive of 6 slots (12); pass 2 reads x, v (6), g of
# 6 slots (6; the neighbours' slots are in the same arrays, in cache), mass and inverse mass (2),
# and writes x, v (6).
FLOATS_PER_PARTICLE = 6 + 24 + 12 + 6 + 6 + 2 + 6


@_par
def _copy(a, b):
    for i in prange(a.shape[0]):
        b[i] = a[i]


LINKS = 16  # links per chain, written out: a loop inside the prange body would keep it scalar


def _make_fma():
    """Eight independent chains of ``LINKS`` fused multiply-adds per element, written out in full
    (generated source), so LLVM vectorises the element loop: 8·LINKS FMAs per element."""
    body = ["def _fma(x, out, c, d):", "    for i in prange(x.shape[0]):"]
    body += [f"        a{j} = x[i] + np.float32({j})" for j in range(8)]
    for _ in range(LINKS):
        body += [f"        a{j} = a{j} * c + d" for j in range(8)]
    body.append("        out[i] = ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))")
    scope = {"np": np, "prange": prange}
    exec(compile("\n".join(body), "<cloth_env.bench.roofline._fma>", "exec"), scope)
    # (generated source: not cached, compiled once per process)
    return numba.njit(parallel=True, **dict(_FAST, cache=False))(scope["_fma"])


_fma = _make_fma()


@_par
def _sqrt_div(x, out):
    for i in prange(x.shape[0]):
        out[i] = np.float32(1.0) / np.sqrt(x[i])


def _best(fn, *args, repeats: int, min_time: float = 0.05) -> float:
    """Seconds per call: the fastest of ``repeats`` timed blocks (the ceiling: least disturbed)."""
    fn(*args)
    calls = 1
    while True:
        t = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        if time.perf_counter() - t >= min_time:
            break
        calls *= 2
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def ceilings(cache_bytes: int, repeats: int) -> dict[str, float]:
    n = max(cache_bytes // 8, 1024)  # two arrays of float32: cache_bytes in all
    a = np.ones(n, np.float32)
    b = np.empty_like(a)
    big = 32 * 1024 * 1024  # 2 × 128 MB
    A = np.ones(big, np.float32)
    B = np.empty_like(A)
    m = 1 << 17  # 2 × 512 kB: in each core's L2
    x = np.random.default_rng(0).uniform(1.0, 2.0, m).astype(np.float32)
    out = np.empty_like(x)
    c, d = np.float32(0.999), np.float32(0.001)
    return {
        "copy, cache (B/s)": 8 * n / _best(_copy, a, b, repeats=repeats),
        "copy, memory (B/s)": 8 * big / _best(_copy, A, B, repeats=repeats),
        "FMA (op/s)": 8 * LINKS * m / _best(_fma, x, out, c, d, repeats=repeats),
        "sqrt + div (pairs/s)": m / _best(_sqrt_div, x, out, repeats=repeats),
    }


def kernel(repeats: int, batch: int = 16) -> dict:
    """ns per spring-substep of Solver.step on v2's scene and on the bare cloth; buffer bytes."""
    import gymnasium as gym

    import cloth_env  # noqa: F401
    from cloth_env.sim import Control, Scene, Solver

    env = gym.make_vec("ClothDrag-v2", num_envs=batch, vectorization_mode="vector_entry_point").unwrapped
    env.reset(seed=0)
    cfg, scene = env.cfg, env.scene
    m = scene.model
    out = {"springs": m.n_springs, "particles": m.n_particles, "substeps": env.solver.substeps}
    bare = Solver(Scene(m, drag=scene.drag), dt=cfg.dt, batch=batch, dtype=cfg.dtype,
                  bound=cfg.substep_bound, safety=cfg.substep_safety)
    assert bare.substeps == env.solver.substeps, (bare.substeps, env.solver.substeps)
    for label, solver in (("v2 scene", env.solver), ("no colliders, no tearing", bare)):
        st = solver.make_state()
        st.assign(env.state)
        ctrl = Control(handle_velocity=np.zeros((batch, 3)))
        per = _best(lambda: solver.step(st, control=ctrl), repeats=repeats, min_time=0.2)
        out[label] = per / (batch * env.solver.substeps * m.n_springs)
    out["buffer bytes per cloth"] = env.solver.buffer_bytes / batch
    env.close()
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=7)
    add_md_argument(p)
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    run = Run("cloth_env.bench.roofline", argv).tee()
    threads = numba.get_num_threads()
    k = kernel(args.repeats)
    share = int(k["buffer bytes per cloth"] * 16 / threads)
    per_thread = {}
    for t in sorted({1, threads}):
        numba.set_num_threads(t)
        per_thread[t] = ceilings(share, args.repeats)
    numba.set_num_threads(threads)
    pps = k["particles"] / k["springs"]  # particles per spring
    c = per_thread[threads]
    print(f"Ceilings (fastest of {args.repeats} blocks; copy at {share / 1e3:.0f} kB, one thread's share of "
          "the 16-cloth batch's buffers, and at 256 MB)\n")
    print("| ceiling | " + " | ".join(f"{t} thread{'s' * (t > 1)}" for t in per_thread) + " |")
    print("|---|" + "---|" * len(per_thread))
    units = {"copy, cache (B/s)": "GB/s", "copy, memory (B/s)": "GB/s", "FMA (op/s)": "G op/s",
             "sqrt + div (pairs/s)": "G pairs/s"}
    for key, unit in units.items():
        print(f"| {key.split(' (')[0]} ({unit}) | " + " | ".join(f"{v[key] / 1e9:.1f}" for v in per_thread.values())
              + " |")
    print(f"\nDemand per spring-substep, counted from the kernel's code ({k['particles']} particles, "
          f"{k['springs']} springs, {4 * FLOATS_PER_PARTICLE * pps:.0f} bytes), each bound on {threads} threads, "
          f"and `Solver.step` at batch 16, {k['substeps']} substeps, float32 (fastest of {args.repeats})\n")
    print("| scene | ops | sqrt + div pairs | memory bound (ns) | ops bound (ns) | sqrt + div bound (ns) | "
          "roofline: the largest (ns) | ops + sqrt/div, not overlapped (ns) | measured (ns) | measured / roofline |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, d in DEMAND.items():
        ops, pairs = d["ops"] * pps, max(d["sqrt"], d["div"]) * pps
        mem = 4 * FLOATS_PER_PARTICLE * pps / c["copy, cache (B/s)"]
        t_ops, t_sd = ops / c["FMA (op/s)"], pairs / c["sqrt + div (pairs/s)"]
        roof = max(mem, t_ops, t_sd)
        print(f"| {label} | {ops:.1f} | {pairs:.2f} | {1e9 * mem:.2f} | {1e9 * t_ops:.2f} | {1e9 * t_sd:.2f} | "
              f"**{1e9 * roof:.2f}** | {1e9 * (t_ops + t_sd):.2f} | {1e9 * k[label]:.2f} | {k[label] / roof:.2f}× |")
    run.finish(args.md)


if __name__ == "__main__":
    main()
