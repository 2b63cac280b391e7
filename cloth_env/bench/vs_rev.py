"""Side-by-side benchmark of the stencil path against the original kernels .

The original package is taken from git (revision ``OLD_REV``, default 64377b3, the kernels before
the stencil path) into a temporary directory and imported as ``cloth_env_old``; both are stepped
through ``Solver.step`` in one process, interleaved, and the median over repeats is reported in ns
per spring-substep. ``--cpu`` uses process CPU time instead of wall time (steadier on a shared
machine; meaningless with 2 threads, where spinning workers count). ``--compile`` instead times
the first ``Solver.step`` in fresh subprocesses: cold (empty ``NUMBA_CACHE_DIR``) and warm.

    NUMBA_NUM_THREADS=1 python -m cloth_env.bench.vs_rev 7 [--cpu]
    NUMBA_NUM_THREADS=2 python -m cloth_env.bench.vs_rev 7
    python -m cloth_env.bench.vs_rev --compile
    NUMBA_NUM_THREADS=1 python -m cloth_env.bench.vs_rev 7 --cpu --md docs/results/vs_rev.md
"""

import os
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
OLD_REV = os.environ.get("OLD_REV", "64377b3")


def old_package_dir() -> str:
    d = tempfile.mkdtemp(prefix="cloth_env_old_")
    subprocess.run(f"git -C {REPO} archive {OLD_REV} cloth_env | tar -x -C {d}", shell=True, check=True)
    os.rename(os.path.join(d, "cloth_env"), os.path.join(d, "cloth_env_old"))
    return d


def make(pkg, kind, n, batch):
    m = pkg.build_grid_cloth(rows=n, cols=n)
    if kind == "plain":  # structural + shear + bending, nothing else
        sc = pkg.Scene(m, drag=None)
    else:  # ClothDrag-v0 defaults: drag, tearing by force, ground + sphere
        sc = pkg.Scene(m, drag=0.1, tearing=pkg.Tearing(max_force=2.2),
                       colliders=[pkg.Plane(mu=0.8),
                                  pkg.Sphere(center=(0.25, 0.22, 0.12), radius=0.12, mu=0.8)])
    s = pkg.Solver(sc, dt=0.05, batch=batch)
    return s, s.make_state()


def speed(reps: int, clock) -> None:
    import numba
    import numpy as np

    sys.path.insert(0, old_package_dir())
    import cloth_env.sim as new
    import cloth_env_old.sim as old

    def run(s, st, steps):
        t0 = clock()
        for _ in range(steps):
            s.step(st)
        return clock() - t0

    configs = [("plain", 16, None), ("plain", 32, None), ("plain", 64, None), ("plain", 16, 16),
               ("plain", 16, 64), ("env", 16, None), ("env", 16, 16)]
    print(f"clock: {clock.__name__}, NUMBA_NUM_THREADS={numba.get_num_threads()}, {reps} interleaved "
          f"repeats, median; load average {os.getloadavg()[0]:.1f}")
    print(f"{'scene':>6} {'cloth':>10} {'springs':>7} {'subst':>5} {'old ns':>8} {'new ns':>8} {'speedup':>7}")
    for kind, n, batch in configs:
        so, sto = make(old, kind, n, batch)
        sn, stn = make(new, kind, n, batch)
        run(so, sto, 1)
        run(sn, stn, 1)
        work = so.substeps * so.model.n_springs * (batch or 1)
        steps = max(2, int(1e6 / work))
        to, tn = [], []
        for _ in range(reps):
            to.append(run(so, sto, steps))
            tn.append(run(sn, stn, steps))
        mo = np.median(to) / steps / work * 1e9
        mn = np.median(tn) / steps / work * 1e9
        name = f"{n}x{n}" + (f"x{batch}" if batch else "")
        print(f"{kind:>6} {name:>10} {work // so.substeps:>7} {so.substeps:>5} {mo:8.2f} {mn:8.2f} "
              f"{mo / mn:7.2f}", flush=True)


SNIPPET = """
import sys, time; sys.path.insert(0, {old!r})
import {pkg}.sim as S
sc = S.Scene(S.build_grid_cloth(rows=16, cols=16){extra})
sol = S.Solver(sc, dt=0.05{batch})
st = sol.make_state()
t0 = time.perf_counter(); c0 = time.process_time(); sol.step(st)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def compile_times() -> None:
    old = old_package_dir()
    cases = {"default scene": ("", "", "1"),
             "env (ClothDrag)": (", colliders=[S.Plane(), S.Sphere()], tearing=S.Tearing(max_force=2.2)",
                                 "", "1"),
             "batch=4, 2 threads": ("", ", batch=4", "2")}
    print(f"first Solver.step (import excluded); load average {os.getloadavg()[0]:.1f}")
    for name, (extra, batch, threads) in cases.items():
        for pkg in ("cloth_env_old", "cloth_env"):
            env = dict(os.environ, NUMBA_CACHE_DIR=tempfile.mkdtemp(), NUMBA_NUM_THREADS=threads)
            code = SNIPPET.format(old=old, pkg=pkg, extra=extra, batch=batch)
            out = [list(map(float, subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                                  capture_output=True, text=True).stdout.split()))
                   for _ in range(2)]
            label = "old" if pkg.endswith("old") else "new"
            print(f"{name:20} {label}: cold {out[0][0]:6.2f} s wall ({out[0][1]:5.2f} s cpu)   "
                  f"warm {out[1][0]:.3f} s wall ({out[1][1]:.3f} s cpu)", flush=True)


if __name__ == "__main__":
    from cloth_env.bench.report import Run

    run = Run("cloth_env.bench.vs_rev", sys.argv[1:]).tee()  # --md PATH: also write the output there
    md = sys.argv[sys.argv.index("--md") + 1] if "--md" in sys.argv[:-1] else None
    if "--compile" in sys.argv:
        compile_times()
    else:
        reps = next((int(a) for a in sys.argv[1:] if a.isdigit()), 7)
        speed(reps, time.process_time if "--cpu" in sys.argv else time.perf_counter)
    run.finish(md, code=True)
