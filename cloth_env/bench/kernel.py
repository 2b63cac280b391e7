"""Speed of one semi-implicit control step: ns per spring per substep, compiled vs plain NumPy.

Scene: the default grid cloth material at 16×16, 32×32 and 64×64 (structural + shear + bending
springs, gravity, no drag, no colliders), hanging from its pin and handle, ``Solver(dt=0.05)``
with its automatic substeps. ``Solver.step`` and a NumPy implementation of the same step
(``_numpy_step.py``) are timed alternately in the same process, from the same start state;
each figure is the median over repeats. Each thread count runs in its own subprocess with
``NUMBA_NUM_THREADS`` set. Compile time is the first ``Solver.step`` in a fresh process, with an
empty ``NUMBA_CACHE_DIR`` (cold) and again with the cache that run filled (warm).

    python -m cloth_env.bench.kernel            # full run
    python -m cloth_env.bench.kernel --quick    # fewer repeats, 16×16 and 32×32 only
    python -m cloth_env.bench.kernel --md docs/results/kernel.md   # also write the tables there
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

SIZES = (16, 32, 64)
THREADS = (1, 2)


def _scene(n):
    from cloth_env.sim import Scene, build_grid_cloth
    return Scene(build_grid_cloth(n, n), drag=None)


def _speed(sizes, repeats):
    from cloth_env.bench._numpy_step import NumpyStep
    from cloth_env.sim import Solver

    rows = []
    for n in sizes:
        scene = _scene(n)
        s = scene.model.n_springs
        sol = Solver(scene, dt=0.05)
        start = sol.make_state()
        sol.step(start)  # compile (or load from cache) and leave the rest pose
        ref = NumpyStep(scene)
        steps = max(1, round(0.05 / (sol.substeps * s * 20e-9)))  # ≈50 ms of work per repeat
        np_sub = max(4, round(2e5 / s))  # ≈50-100 ms of NumPy work per repeat
        t_nb, t_np = [], []
        for _ in range(repeats):
            st = start.copy()
            t0 = time.perf_counter()
            for _ in range(steps):
                sol.step(st)
            t_nb.append((time.perf_counter() - t0) / (steps * sol.substeps * s))
            x, v, alive = start.x.copy(), start.v.copy(), start.alive.copy()
            t0 = time.perf_counter()
            ref.step(x, v, alive, sol.h, np_sub)
            t_np.append((time.perf_counter() - t0) / (np_sub * s))
        # Same step? One control step of 10 substeps from the same state, both ways.
        check = Solver(scene, dt=10 * sol.h, substeps=10)
        st = start.copy()
        check.step(st)
        x, v = start.x.copy(), start.v.copy()
        ref.step(x, v, start.alive.copy(), check.h, 10)
        rows.append(dict(n=n, springs=s, substeps=sol.substeps, numba_ns=1e9 * float(np.median(t_nb)),
                         numpy_ns=1e9 * float(np.median(t_np)), max_dx=float(np.abs(st.x - x).max()),
                         ms_per_step=1e3 * float(np.median(t_nb)) * sol.substeps * s))
    return rows


def _compile():
    t0 = time.perf_counter()
    from cloth_env.sim import Solver
    t_import = time.perf_counter() - t0
    sol = Solver(_scene(16), dt=0.05)
    st = sol.make_state()
    t0 = time.perf_counter()
    sol.step(st)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol.step(st)
    second = time.perf_counter() - t0
    return dict(import_s=t_import, first_s=first, second_s=second)


def _run_worker(args, env):
    out = subprocess.run([sys.executable, "-m", "cloth_env.bench.kernel", *args], env={**os.environ, **env},
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 repeats, 16×16 and 32×32 only")
    p.add_argument("--repeats", type=int, default=None, help="repeats per measurement (default 9, quick 3)")
    p.add_argument("--worker", choices=("speed", "compile"), help=argparse.SUPPRESS)
    p.add_argument("--sizes", type=int, nargs="+", default=None, help=argparse.SUPPRESS)
    add_md_argument(p)
    a = p.parse_args(argv)
    repeats = a.repeats or (3 if a.quick else 9)
    if repeats < 1:
        p.error("--repeats must be >= 1")
    sizes = a.sizes or (SIZES[:2] if a.quick else SIZES)
    if a.worker == "speed":
        print(json.dumps(_speed(sizes, repeats)))
        return
    if a.worker == "compile":
        print(json.dumps(_compile()))
        return

    run = Run("cloth_env.bench.kernel", argv).tee()
    print(f"{repeats} repeats, medians; NumPy/Solver is the speed-up.\n")
    print("| cloth | springs | substeps per 0.05 s | threads | Solver.step ns/spring-substep "
          "| NumPy ns/spring-substep | NumPy / Solver | ms per control step | max abs dx vs NumPy (m) |")
    print("|---|---|---|---|---|---|---|---|---|")
    target = None
    for threads in THREADS:
        rows = _run_worker(["--worker", "speed", "--repeats", str(repeats), "--sizes", *map(str, sizes)],
                           {"NUMBA_NUM_THREADS": str(threads)})
        for r in rows:
            if threads == 1 and r["n"] == 32:
                target = r["numba_ns"]
            print(f"| {r['n']}×{r['n']} | {r['springs']} | {r['substeps']} | {threads} | {r['numba_ns']:.2f} "
                  f"| {r['numpy_ns']:.1f} | {r['numpy_ns'] / r['numba_ns']:.0f}× | {r['ms_per_step']:.2f} "
                  f"| {r['max_dx']:.1e} |", flush=True)

    if target is not None:
        print(f"\nTarget of issue 2: ≤ 4 ns/spring-substep at 32×32, float64, one thread (2 ns stretch): "
              f"{target:.2f} ns, {'met' if target <= 4 else 'not met'}"
              f"{' (stretch met too)' if target <= 2 else ''}.")

    with tempfile.TemporaryDirectory(prefix="cloth_numba_cache_") as cache:
        env = {"NUMBA_CACHE_DIR": cache, "NUMBA_NUM_THREADS": "1"}
        cold = _run_worker(["--worker", "compile"], env)
        warm = _run_worker(["--worker", "compile"], env)
    print("\nFirst `Solver.step` of a 16×16 scene in a fresh process (NUMBA_NUM_THREADS=1), "
          "JIT compile included; empty `NUMBA_CACHE_DIR` (cold) vs the cache filled by the cold run (warm).\n")
    print("| cache | import cloth_env.sim (s) | first step (s) | second step (s) |")
    print("|---|---|---|---|")
    for name, r in (("cold", cold), ("warm", warm)):
        print(f"| {name} | {r['import_s']:.2f} | {r['first_s']:.2f} | {r['second_s'] * 1e3:.1f} ms |")
    run.finish(a.md)


if __name__ == "__main__":
    main()
