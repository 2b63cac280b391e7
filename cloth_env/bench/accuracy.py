"""Work-precision benchmark: error against run time for every integrator.

Smooth scene: a cloth pinned at its two top corners swings down from 45° under gravity for
T = 1 s (no contact, no tearing). Error = RMS particle-position distance to a converged reference (RK4 with
a much smaller step; its own convergence is shown by halving that step), divided by the cloth
width. Wall time = median over repeats of the whole T = 1 s run, JIT compile excluded (one
warm-up run per integrator first). The observed order is the slope of log error against log h.

Drag scene (contact, tearing): the env's default ClothDrag-v0 scene, driven by its scripted
controller. Contact and tearing are not smooth, so pointwise error stops converging; the
benchmark compares what an agent sees: final drape distance to the env's target, sphere
coverage, max strain and torn springs, against the reference.

    python -m cloth_env.bench.accuracy            # full run, writes docs/accuracy.{csv,md,png}
    python -m cloth_env.bench.accuracy --quick    # small cloth, few points (a minute or two)

Run with ``NUMBA_NUM_THREADS=1`` on a shared machine: the per-substep parallel regions then
cost no thread synchronisation and timings are reproducible.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cloth_env.bench.report import Run
from cloth_env.sim import INTEGRATORS, Control, Scene, Solver, build_grid_cloth, max_strain
from cloth_env.sim._kernels.integrators import run_semi_implicit_generic

# The solver's semi_implicit may run on a specialised grid kernel; this extra entry runs the same
# method on the general-mesh kernels the other integrators use, to separate method from kernel.
GENERIC = "semi_implicit (mesh kernels)"
# The same method in single precision (Solver(dtype="float32"), the grid path): a variant of the
# solver's settings, not an integrator of its own.
FLOAT32 = "semi_implicit (float32)"
VARIANTS = {FLOAT32: dict(integrator="semi_implicit", dtype="float32")}


def solver_kwargs(name: str) -> dict:
    """Solver keywords of a sweep entry: an integrator name or one of :data:`VARIANTS`."""
    return dict(VARIANTS.get(name, {"integrator": name}))


def register_generic() -> None:
    """Add :data:`GENERIC` to the solver's registry (done by :func:`main` only, not on import)."""
    INTEGRATORS.setdefault(GENERIC, dataclasses.replace(INTEGRATORS["semi_implicit"],
                                                        driver=run_semi_implicit_generic))

DT = 0.05  # control step (s): every run is a whole number of control steps
T_END = 1.0

# Substeps per control step swept for each integrator (h = DT / n), all inside the stability
# bound of the default 16×16 cloth (semi-implicit h_max ≈ 8e-4 s, explicit Euler ≈ 1.1e-4 s).
SWEEP = {
    "semi_implicit": (80, 160, 320, 640, 1280, 2560, 5120),
    GENERIC: (80, 320, 1280),
    FLOAT32: (80, 160, 320, 640, 1280, 2560, 5120),
    "explicit_euler": (640, 1280, 2560),
    "verlet": (80, 160, 320, 640, 1280),
    "rk4": (40, 80, 160, 320),
    "implicit_euler": (2, 4, 8, 16, 32, 64, 128, 256, 512),
    "xpbd": (5, 10, 20, 40, 80, 160, 320, 640, 1280),
    "projective": (2, 4, 8, 16, 32, 64, 128, 256, 512),
}
# Drag scene: a coarse and a fine run each (None = the env's default, auto substeps).
DRAG_SWEEP = {
    "semi_implicit": (None, 80),
    GENERIC: (80, 1280),
    FLOAT32: (None, 80),
    "explicit_euler": (640, 2560),
    "verlet": (80, 1280),
    "rk4": (40, 320),
    "implicit_euler": (1, 8, 64),
    "xpbd": (5, 40, 1280),
    "projective": (1, 8, 64),
}

# Small cloth (5×5, ω_max ≈ 590 rad/s), T = 0.5 s: here every method reaches its asymptotic
# range. On the 16×16 cloth the first-order non-symplectic methods (forward/backward Euler,
# XPBD) stay pre-asymptotic over the sweep: they change the amplitude of the lightly damped
# stretch modes at a rate ≈ h·ω²/2, which is small only for h ≪ 1e-5 s.
ORDER_SWEEP = {
    "semi_implicit": (20, 40, 80),
    "explicit_euler": (640, 1280, 2560),
    "verlet": (20, 40, 80),
    "rk4": (20, 40, 80),
    "implicit_euler": (160, 320, 640),
    "xpbd": (160, 320, 640),
    "projective": (160, 320, 640),
}
REF_SUBSTEPS = 2000  # reference: RK4, h = 2.5e-5 s; checked against 1000 (h = 5e-5 s)


def smooth_scene(rows: int = 16, cols: int = 16) -> Scene:
    """Cloth pinned along its top corners, released from rest 45° out of the vertical: it swings
    about its top edge like a pendulum, in tension (a cloth released flat would buckle, and
    buckling amplifies differences between runs so that pointwise errors stop converging)."""
    s = math.sqrt(0.5)
    model = build_grid_cloth(rows, cols, origin=(0.0, 0.0, 1.0), u_axis=(1.0, 0.0, 0.0),
                             v_axis=(0.0, s, -s), pinned=("top_left", "top_right"), handle=None)
    return Scene(model)


def simulate(scene: Scene, integrator: str, substeps: int, t_end: float = T_END):
    """Run ``t_end`` seconds from rest; return the final state and the wall time of the run (s)."""
    solver = Solver(scene, DT, substeps=substeps, **solver_kwargs(integrator))
    state = solver.make_state()
    start = time.perf_counter()
    for _ in range(int(round(t_end / DT))):
        solver.step(state)
    return state, time.perf_counter() - start


def rms_error(x: np.ndarray, x_ref: np.ndarray, size: float) -> float:
    return float(np.sqrt(np.mean(np.sum((x - x_ref) ** 2, axis=-1))) / size)


def fit_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(np.asarray(h)), np.log(np.asarray(err)), 1)[0])


@dataclass
class Point:
    integrator: str
    substeps: int
    h: float
    error: float
    seconds: float


def work_precision(scene: Scene, sweep: dict, ref_substeps: int, repeats: int = 3,
                   t_end: float = T_END, log=print):
    """Errors and median wall times for every (integrator, substeps) of ``sweep``."""
    size = scene.model.width
    x_ref = simulate(scene, "rk4", ref_substeps, t_end)[0].x
    x_half = simulate(scene, "rk4", ref_substeps // 2, t_end)[0].x
    ref_check = rms_error(x_half, x_ref, size)
    log(f"reference rk4 h={DT / ref_substeps:.3g} s; vs h={2 * DT / ref_substeps:.3g} s: "
        f"normalised RMS difference {ref_check:.2e}")
    for name, subs in sweep.items():
        simulate(scene, name, subs[0], DT)  # warm-up: JIT compile or cache load
    # Repeats are interleaved (round-robin over every point) so that load from other processes
    # during the run affects all integrators alike; the median per point is reported.
    runs = [(name, n) for name, subs in sweep.items() for n in subs]
    times = {r: [] for r in runs}
    errors = {}
    for rep in range(repeats):
        for name, n in runs:
            st, sec = simulate(scene, name, n, t_end)
            times[(name, n)].append(sec)
            if rep == 0:
                errors[(name, n)] = rms_error(st.x, x_ref, size)
        log(f"  round {rep + 1}/{repeats} done")
    points = []
    for name, n in runs:
        sec = float(np.median(times[(name, n)]))
        points.append(Point(name, n, DT / n, errors[(name, n)], sec))
        log(f"  {name:15s} n={n:5d} h={DT / n:.3g} s  error={errors[(name, n)]:.3e}  time={sec * 1e3:9.2f} ms")
    return points, ref_check


def orders(points, ref_check: float, n_fit: int = 3) -> dict[str, float]:
    """Fitted order per integrator over its ``n_fit`` smallest steps whose error is well above
    the reference's own error (the asymptotic range)."""
    out = {}
    for name in dict.fromkeys(p.integrator for p in points):
        pts = [p for p in points if p.integrator == name and p.error > 20 * ref_check]
        pts = sorted(pts, key=lambda p: p.h)[:n_fit]
        out[name] = fit_order([p.h for p in pts], [p.error for p in pts]) if len(pts) >= 2 else math.nan
    return out


def time_for_error(points, name: str, target: float) -> float:
    """Wall time the integrator needs for an error ≤ ``target``: log-log interpolation between
    the runs that bracket it; the cheapest run if every run is already below it (a method
    that cannot take larger stable steps gets no credit for it); nan if none reaches it."""
    pts = sorted((p for p in points if p.integrator == name), key=lambda p: p.error)
    if target < pts[0].error:
        return math.nan
    if target >= pts[-1].error:
        return min(p.seconds for p in pts)
    errs = np.log([p.error for p in pts])
    secs = np.log([p.seconds for p in pts])
    return float(np.exp(np.interp(math.log(target), errs, secs)))


def small_cloth_orders(t_end: float = 0.5) -> dict[str, tuple[float, list[float]]]:
    """Fitted order per integrator on the 5×5 smooth scene (reference RK4, h = 6.25e-5 s)."""
    scene = smooth_scene(5, 5)
    x_ref = simulate(scene, "rk4", 800, t_end)[0].x
    out = {}
    for name, subs in ORDER_SWEEP.items():
        errs = [rms_error(simulate(scene, name, n, t_end)[0].x, x_ref, scene.model.width) for n in subs]
        out[name] = (fit_order([DT / n for n in subs], errs), errs)
    return out


def drag_comparison(sweep: dict, ref_substeps: int, log=print):
    """The env's default ClothDrag-v0 scene (cloth_env.envs.task) from its settled start, driven
    by its scripted controller for ``reference_steps`` control steps, with each integrator; the
    final drape distance to the env's target, sphere coverage, max strain and torn springs."""
    from cloth_env.envs import objectives, task

    cfg = task.TaskConfig()
    scene = task.build_scene(cfg)
    start = task.settled_state(cfg)
    target = task.reference_drape(cfg)
    wps = task.scripted_waypoints(cfg)
    dirs = objectives.cap_directions()
    m = scene.model

    def run(name, n, steps):
        solver = Solver(scene, cfg.dt, substeps=n, on_nonfinite="flag", **solver_kwargs(name))
        st = start.copy()
        index = np.zeros((), dtype=np.int64)
        t0 = time.perf_counter()
        for _ in range(steps):
            a, index = task.scripted_action(st.x[m.handle], index, wps, cfg.scripted_speed, cfg)
            solver.step(st, control=Control(task.action_to_velocity(a, st.x[m.handle], cfg)))
        sec = time.perf_counter() - t0
        return dict(integrator=name, substeps=n, h=solver.h, seconds=sec,
                    drape_distance=float(task.mean_distance(st.x, target)),
                    coverage=float(task.sphere_coverage(st.x, cfg.sphere_center, cfg.sphere_radius,
                                                        0.02, dirs)),
                    max_strain=float(max_strain(m, st)),
                    torn=int(round(m.n_springs - st.alive.sum())), finite=st.is_finite())

    steps = cfg.reference_steps
    ref = run("rk4", ref_substeps, steps)
    ref["integrator"], ref["seconds"] = "rk4 (reference)", math.nan
    rows = [ref]
    log(f"drag scene reference: {ref}")
    for name, subs in sweep.items():
        run(name, subs[0], 1)  # warm-up for this scene's signature
        for n in subs:
            rows.append(run(name, n, steps))
            log("  " + " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                for k, v in rows[-1].items()))
    return rows, steps * cfg.dt


def plot(points, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for name in dict.fromkeys(p.integrator for p in points):
        pts = sorted((p for p in points if p.integrator == name), key=lambda p: p.seconds)
        ax.loglog([p.seconds for p in pts], [p.error for p in pts], "o-", label=name)
    ax.set_xlabel("wall time for T = 1 s of simulation (s, median)")
    ax.set_ylabel("RMS position error / cloth width")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="8×8 cloth, 3 points per integrator, 1 repeat")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="docs", help="directory for accuracy.{csv,md,png}")
    args = ap.parse_args(argv)
    run = Run("cloth_env.bench.accuracy", argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    register_generic()
    if args.quick:
        rows = cols = 8
        sweep = {k: v[:3] if k not in ("implicit_euler", "xpbd", "projective") else v[-4:-1] for k, v in SWEEP.items()}
        ref_sub, repeats = 1000, 1
    else:
        rows = cols = 16
        sweep, ref_sub, repeats = SWEEP, REF_SUBSTEPS, 5
    repeats = args.repeats or repeats
    threads = os.environ.get("NUMBA_NUM_THREADS", "default")

    scene = smooth_scene(rows, cols)
    print(f"smooth scene {rows}x{cols}, T={T_END} s, {repeats} repeats, NUMBA_NUM_THREADS={threads}")
    points, ref_check = work_precision(scene, sweep, ref_sub, repeats)
    fitted = orders(points, ref_check)

    with open(out / "accuracy.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene", "integrator", "substeps", "h_s", "error", "seconds"])
        for p in points:
            w.writerow(["smooth", p.integrator, p.substeps, f"{p.h:.6g}", f"{p.error:.6e}", f"{p.seconds:.6g}"])
    plot(points, out / "accuracy.png", f"Work-precision, {rows}x{cols} cloth swinging 1 s")

    drag_sweep = {k: v for k, v in DRAG_SWEEP.items() if k in sweep}
    if args.quick:
        drag_sweep = {k: v[:1] for k, v in drag_sweep.items()}
    drag, t_drag = drag_comparison(drag_sweep, 400 if args.quick else REF_SUBSTEPS)
    with open(out / "accuracy_drag.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(drag[0]))
        w.writeheader()
        w.writerows(drag)

    base = "semi_implicit"
    lines = [f"{rows}×{cols} cloth, median of {repeats} runs, JIT excluded, NUMBA_NUM_THREADS={threads}. Reference: RK4 with h = {DT / ref_sub:.3g} s; halving "
             f"its step changes it by {ref_check:.1e} (normalised RMS).", "",
             "| integrator | h (s) | substeps / 0.05 s | error (RMS / width) | time for 1 s (ms) |",
             "|---|---|---|---|---|"]
    for p in points:
        lines.append(f"| {p.integrator} | {p.h:.3g} | {p.substeps} | {p.error:.2e} | {p.seconds * 1e3:.1f} |")
    small = small_cloth_orders()
    lines += ["", f"| integrator | fitted order, {rows}×{cols} (3 smallest h) | fitted order, 5×5, "
              "T = 0.5 s (h range) | expected |", "|---|---|---|---|"]
    for name, o in fitted.items():
        subs = ORDER_SWEEP.get(name)
        cell = f"{small[name][0]:.2f} ({DT / subs[0]:.2g}–{DT / subs[-1]:.2g} s)" if subs else "—"
        lines.append(f"| {name} | {o:.2f} | {cell} | {INTEGRATORS[solver_kwargs(name)['integrator']].order} |")
    lines += ["", "Time to reach a given error, relative to semi-implicit Euler (< 1 = faster; "
              "nan = no run that accurate; a method whose coarsest stable run is already more "
              "accurate is charged that run's time):", "",
              "| target error | " + " | ".join(sweep) + " |", "|---" * (len(sweep) + 1) + "|"]
    base_errs = sorted(p.error for p in points if p.integrator == base)
    for target in np.geomspace(base_errs[0], base_errs[-1], 6):
        t0 = time_for_error(points, base, target)
        cells = [f"{time_for_error(points, n, target) / t0:.2f}" for n in sweep]
        lines.append(f"| {target:.1e} (semi-implicit: {t0 * 1e3:.1f} ms) | " + " | ".join(cells) + " |")
    lines += ["", f"Default ClothDrag-v0 scene (16×16, contact + tearing), {t_drag:g} s of the env's "
              "scripted drape from its settled start: final quantities against the RK4 reference. "
              "Contact and tearing are not smooth, so these do not converge pointwise; "
              "substeps '—' = the env's default (auto from the stability bound).", "",
              "| integrator | substeps / 0.05 s | drape distance to env target (m) | coverage | "
              "max strain | torn | time (ms) |", "|---|---|---|---|---|---|---|"]
    for r in drag:
        n = "—" if r["substeps"] is None else r["substeps"]
        lines.append(f"| {r['integrator']} | {n} | {r['drape_distance']:.4f} | {r['coverage']:.3f} | "
                     f"{r['max_strain']:.3f} | {r['torn']} | {r['seconds'] * 1e3:.0f} |")
    print("\n".join(lines))
    run.write(out / "accuracy.md", "\n".join(lines))


if __name__ == "__main__":
    main()
