"""Projective dynamics: error and cost against iteration count and stiffness, next to implicit
Euler (CG), XPBD and semi-implicit Euler.

Scene: the accuracy benchmark's smooth scene (16×16 cloth pinned at its two top corners, released
45° out of the vertical, no contact or tearing) with every spring family's stiffness scaled by
1×, 10× or 100× (k = 1e2/5e1/1e1 … 1e4/5e3/1e3 N/m; dashpots and drag unchanged), run for T
seconds in control steps of 0.05 s. Columns:

* error vs reference: RMS particle distance / cloth width at T against RK4 with a step small
  enough for each stiffness (h = 0.05 / (2000·√scale) s; its change when that step is doubled is
  printed) — the error a user sees;
* error vs BE(h) (one substep per control step only): against projective dynamics at the same
  step with :data:`CONVERGED` plain iterations, taken as converged backward Euler (its change
  against half as many iterations is printed: where that is not small, PD has not converged and
  the column only says how far the run is from the long one) — the part of the error that more
  iterations remove;
* ms per control step: 16 identical cloths batched in one solver, median over repeats of the
  whole run (JIT excluded); NUMBA_NUM_THREADS as in the header.

    python -m cloth_env.bench.projective --quick --md docs/results/projective.md
    python -m cloth_env.bench.projective                    # more points, T = 1 s, 3 repeats
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim import Scene, Solver, SpringFamily, build_grid_cloth, stable_substeps

DT = 0.05
BATCH = 16
CONVERGED = 3000
SCALES = (1.0, 10.0, 100.0)


def scene(scale: float, n: int = 16) -> Scene:
    s = math.sqrt(0.5)
    model = build_grid_cloth(n, n, origin=(0.0, 0.0, 1.0), u_axis=(1.0, 0.0, 0.0), v_axis=(0.0, s, -s),
                             pinned=("top_left", "top_right"), handle=None,
                             structural=SpringFamily(100.0 * scale, 0.01),
                             shear=SpringFamily(50.0 * scale, 0.005), bending=SpringFamily(10.0 * scale, 0.002))
    return Scene(model)


def run(sc: Scene, integrator: str, substeps: int, steps: int, batch: int | None = None, **kw):
    """Final positions of cloth 0 and the wall time per control step (s)."""
    sol = Solver(sc, DT, substeps=substeps, integrator=integrator, batch=batch, **kw)
    st = sol.make_state()
    t0 = time.perf_counter()
    for _ in range(steps):
        sol.step(st)
    sec = (time.perf_counter() - t0) / steps
    return (st.x[0] if batch else st.x).copy(), sec


def rms(x, ref, width) -> float:
    return float(np.sqrt(np.mean(np.sum((x - ref) ** 2, axis=-1))) / width)


def configs(quick: bool, scale: float, semi_substeps: int):
    """(label, integrator, substeps, kwargs) rows for one stiffness."""
    its = (1, 3, 10, 30) if quick else (1, 2, 5, 10, 20, 50, 100)
    subs = (1, 4) if quick else (1, 2, 4, 8)
    rows = [(f"projective, {it} it", "projective", n, dict(iterations=it)) for n in subs for it in its]
    rows += [(f"projective, {it} it, Chebyshev ρ={rho}", "projective", n, dict(iterations=it, chebyshev_rho=rho))
             for n in subs[:1] for it in its[-2:] for rho in (0.9,)]
    rows += [("implicit_euler (CG)", "implicit_euler", n, {}) for n in ((1, 4, 16) if quick else (1, 2, 4, 8, 16, 32))]
    rows += [("xpbd", "xpbd", n, {}) for n in ((5, 20, 80) if quick else (5, 10, 20, 40, 80, 160, 320))]
    rows += [("semi_implicit (auto)", "semi_implicit", semi_substeps, {})]
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="T = 0.5 s, fewer points, 1 repeat")
    ap.add_argument("--repeats", type=int, default=None)
    add_md_argument(ap)
    args = ap.parse_args(argv)
    rep = Run("cloth_env.bench.projective", argv)
    t_end = 0.5 if args.quick else 1.0
    repeats = args.repeats or (1 if args.quick else 3)
    steps = int(round(t_end / DT))
    threads = os.environ.get("NUMBA_NUM_THREADS", "default")
    # Warm-up: compile (or load) every driver once, batched and single.
    warm = scene(1.0, 4)
    for name, kw in (("projective", dict(iterations=2)), ("projective", dict(iterations=2, chebyshev_rho=0.5)),
                     ("implicit_euler", {}), ("xpbd", {}), ("semi_implicit", {}), ("rk4", {})):
        for b in (None, BATCH):
            Solver(warm, DT, substeps=2 if name in ("projective", "implicit_euler", "xpbd") else None,
                   integrator=name, batch=b,
                   **kw).step(Solver(warm, DT, batch=b).make_state())

    lines = [f"16×16 cloth swinging from its two top corners, T = {t_end:g} s in {steps} control steps of "
             f"{DT} s; {BATCH} identical cloths batched for the cost; median of {repeats} run(s); "
             f"NUMBA_NUM_THREADS={threads}. Error = RMS position distance / cloth width at T.", ""]
    for scale in SCALES:
        sc = scene(scale)
        width = sc.model.width
        n_ref = int(round(2000 * math.sqrt(scale)))
        if args.quick:
            n_ref //= 2
        x_ref, _ = run(sc, "rk4", n_ref, steps)
        x_half, _ = run(sc, "rk4", n_ref // 2, steps)
        ref_check = rms(x_half, x_ref, width)
        semi = stable_substeps(sc, DT)
        rows = configs(args.quick, scale, semi)
        be = {}
        for n in (1,):  # converged BE(h) at one substep per control step (many iterations: costly)
            xb, _ = run(sc, "projective", n, steps, iterations=CONVERGED)
            xb2, _ = run(sc, "projective", n, steps, iterations=CONVERGED // 2)
            be[n] = (xb, rms(xb2, xb, width))
        print(f"stiffness ×{scale:g}: reference rk4 h={DT / n_ref:.3g} s (vs 2h: {ref_check:.1e}); "
              f"converged BE check: " + ", ".join(f"{n} substeps {c:.1e}" for n, (_, c) in be.items()), flush=True)
        lines += [f"**Stiffness ×{scale:g}** (k = {100 * scale:g}/{50 * scale:g}/{10 * scale:g} N/m). Reference: "
                  f"RK4, h = {DT / n_ref:.3g} s (change against 2h: {ref_check:.1e}). BE(h): projective with "
                  f"{CONVERGED} iterations (change against {CONVERGED // 2}: "
                  + ", ".join(f"{c:.1e} at {n} substep{'s' * (n > 1)}" for n, (_, c) in be.items()) + ").", "",
                  "| method | substeps / 0.05 s | error vs reference | error vs BE(h) | ms per control step, 16 cloths |",
                  "|---|---|---|---|---|"]
        for label, name, n, kw in rows:
            secs = []
            for _ in range(repeats):
                x, sec = run(sc, name, n, steps, batch=BATCH, **kw)
                secs.append(sec)
            err = rms(x, x_ref, width)
            if not np.isfinite(x).all():
                err = math.inf
            vs_be = f"{rms(x, be[n][0], width):.2e}" if name == "projective" and n in be else "—"
            ms = float(np.median(secs)) * 1e3
            lines.append(f"| {label} | {n} | {err:.2e} | {vs_be} | {ms:.2f} |")
            print(f"  x{scale:<4g} {label:40s} n={n:5d} err={err:.2e} vs_BE={vs_be:>9s} {ms:8.2f} ms", flush=True)
        lines.append("")
    body = "\n".join(lines)
    print(body)
    rep.write(args.md, body)


if __name__ == "__main__":
    main()
