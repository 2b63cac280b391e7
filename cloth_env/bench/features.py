"""Cost of each optional scene feature, and evidence that an absent feature costs ≈ 0.

Baseline: a 32×32 cloth of the default material with structural springs only, gravity, and
nothing else (drag, wind, tearing, colliders all absent, i.e. ``None`` and compiled out). Each
row adds one feature to the baseline, in two forms:

* present but inert: the parameter set so that it does nothing (zero wind, drag 0, infinite
  tearing thresholds, a collider far away). This is what the step would cost if features were
  switched at run time instead of compiled out.
* present and active: the feature doing its job (wind blowing, drag 0.1/s, tearing thresholds
  checked, a collider the cloth rests against).

All variants run the same number of substeps of the same h from the same start state and are
timed round-robin, so the machine's load drifts equally over all of them; figures are medians
over repeats. The baseline is timed twice (rows "baseline" and "baseline again"): their gap is
the noise floor. "Absent" is the baseline itself: Numba prunes an ``is None`` branch when it
specialises the kernels, so the baseline's compiled step contains no statement of any absent
feature — the same code as a kernel written without the feature.

    python -m cloth_env.bench.features            # full run (a few minutes, mostly JIT compile)
    python -m cloth_env.bench.features --quick    # 16×16, fewer repeats
    python -m cloth_env.bench.features --md docs/results/features.md   # also write the table there

One Numba thread by default (``--threads 2`` for both cores).
"""

from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim import (Box, Capsule, Plane, Scene, Solver, Sphere, SpringFamily, Tearing, Wind,
                           build_grid_cloth)

FAR = 100.0


def variants(n):
    """name → (scene kwargs, model kwargs) for the inert and the active form of each feature."""
    base = dict(drag=None)
    no_families = dict(shear=None, bending=None)
    # The cloth hangs in the x–z plane over x, z ∈ [0.5, 1] × [0, 0.5] (x0 = 0..0.5, top at z = 1).
    rows = {
        "baseline": (base, no_families, None),
        "baseline again": (base, no_families, None),
        "shear": (base, dict(bending=None, shear=SpringFamily(0.0, 0.0)),
                  (base, dict(bending=None))),
        "bending": (base, dict(shear=None, bending=SpringFamily(0.0, 0.0)),
                    (base, dict(shear=None))),
        "drag": (dict(drag=0.0), no_families, (dict(drag=0.1), no_families)),
        "wind": (dict(drag=None, wind=Wind(force_density=(0.0, 0.0, 0.0))), no_families,
                 (dict(drag=None, wind=Wind(force_density=(0.0, 0.5, 0.0))), no_families)),
        "tearing": (dict(drag=None, tearing=Tearing(max_force=math.inf, max_strain=math.inf)), no_families,
                    (dict(drag=None, tearing=Tearing()), no_families)),
        "plane": (dict(drag=None, colliders=(Plane(offset=-FAR),)), no_families,
                  (dict(drag=None, colliders=(Plane(normal=(0.0, 1.0, 0.0), offset=0.0),)), no_families)),
        "sphere": (dict(drag=None, colliders=(Sphere(center=(FAR, FAR, FAR), radius=0.1),)), no_families,
                   (dict(drag=None, colliders=(Sphere(center=(0.25, 0.12, 0.75), radius=0.15),)), no_families)),
        "capsule": (dict(drag=None, colliders=(Capsule(a=(FAR, 0, 0), b=(FAR, 1, 0), radius=0.1),)), no_families,
                    (dict(drag=None, colliders=(Capsule(a=(0.0, 0.08, 0.75), b=(0.5, 0.08, 0.75), radius=0.1),)),
                     no_families)),
        "box": (dict(drag=None, colliders=(Box(center=(FAR, 0, 0), half_extents=(0.1, 0.1, 0.1)),)), no_families,
                (dict(drag=None, colliders=(Box(center=(0.25, 0.1, 0.75), half_extents=(0.3, 0.1, 0.1)),)),
                 no_families)),
    }
    inert = [v[0] for k, v in rows.items() if v[2] is not None]
    active = [v[2][0] for k, v in rows.items() if v[2] is not None]
    rows["everything"] = (_merge(inert), dict(shear=SpringFamily(0.0, 0.0), bending=SpringFamily(0.0, 0.0)),
                          (_merge(active), {}))
    return rows


def _merge(scene_kwargs):
    out = dict(drag=None, colliders=())
    for kw in scene_kwargs:
        for key, val in kw.items():
            if key == "colliders":
                out["colliders"] += val
            elif val is not None:
                out[key] = val
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="16×16 cloth, 3 repeats")
    p.add_argument("--size", type=int, default=None, help="cloth rows = cols (default 32, quick 16)")
    p.add_argument("--repeats", type=int, default=None, help="default 11, quick 5")
    p.add_argument("--threads", type=int, default=1, help="Numba threads (default 1: steadier on a shared machine)")
    add_md_argument(p)
    a = p.parse_args(argv)
    run = Run("cloth_env.bench.features", argv)
    n = a.size or (16 if a.quick else 32)
    repeats = a.repeats or (5 if a.quick else 11)
    if n < 2 or repeats < 1 or not 1 <= a.threads <= numba.config.NUMBA_NUM_THREADS:
        p.error(f"--size must be >= 2, --repeats >= 1, --threads in [1, {numba.config.NUMBA_NUM_THREADS}]")
    numba.set_num_threads(a.threads)

    # Common step: the stiffest variant's automatic substep h (all three families), for everyone.
    h = Solver(Scene(build_grid_cloth(n, n), drag=0.1), dt=0.05).h
    substeps = 50
    calls = max(2, round(4e4 / n**2))  # ≈ 20 ms of baseline work per variant and repeat
    runs = []  # (row, form, solver, start state)
    for name, (inert_sc, inert_m, active) in variants(n).items():
        forms = [("inert", inert_sc, inert_m)] + ([("active", *active)] if active else [])
        for form, sc, mk in forms:
            scene = Scene(build_grid_cloth(n, n, **mk), **sc)
            sol = Solver(scene, dt=substeps * h, substeps=substeps)
            st = sol.make_state()
            sol.step(st)  # compile this specialisation; start from a moving state
            runs.append((name, form, sol, st))
    times = {(r[0], r[1]): [] for r in runs}
    for _ in range(repeats):
        for name, form, sol, start in runs:
            st = start.copy()
            t0 = time.perf_counter()
            for _ in range(calls):
                sol.step(st)
            times[name, form].append((time.perf_counter() - t0) / (calls * substeps))
    med = {k: 1e6 * float(np.median(v)) for k, v in times.items()}
    base = med["baseline", "inert"]
    springs = build_grid_cloth(n, n, shear=None, bending=None).n_springs

    run.tee()
    print(f"{n}×{n} cloth, baseline = structural springs + gravity only ({springs} springs), "
          f"{substeps} substeps of h = {h:.2e} s per call, {a.threads} thread(s), median of {repeats} repeats. "
          "µs per substep; Δ = cost over the baseline (absent feature).\n")
    print("| feature | inert (present, does nothing) µs | Δ inert | active µs | Δ active |")
    print("|---|---|---|---|---|")
    for name in variants(n):
        inert = med[name, "inert"]
        act = med.get((name, "active"))
        act_s = "—" if act is None else f"{act:.1f}"
        dact = "—" if act is None else f"{100 * (act / base - 1):+.0f} %"
        label = {"baseline": "baseline (every feature absent)", "everything": "all of the above"}.get(name, name)
        print(f"| {label} | {inert:.1f} | {100 * (inert / base - 1):+.0f} % | {act_s} | {dact} |")
    print("\nshear/bending: 'inert' adds the family's springs with k = ν = 0 (same work as active: "
          "a spring's cost does not depend on k).")
    run.finish(a.md)


if __name__ == "__main__":
    main()
