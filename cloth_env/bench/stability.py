"""Stability map and extreme cases for every integrator.

Map: an 8×8 cloth hanging from its pin and (still) handle, slightly perturbed, with stiffness
k ∈ [1e1, 1e7] N/m (structural k, shear k/2, bending k/10, default dashpots) and step
h ∈ [1e-5, 1/30] s, run for 200 steps (10 control steps of 20 substeps) with the bound check
disabled. Each cell is *stable*, *unstable* (finite, but the kinetic energy grew above 10× the
initial energy plus the largest gravity work: nothing physical in this scene gets there) or
*NaN* (non-finite). The plot overlays the theoretical
explicit bound h = 2/ω_max (Gershgorin ω_max, undamped symplectic Euler / Verlet) and each
explicit integrator's own bound from ``solver.INTEGRATORS[name].stability``, and 2/ω_max for the
spectral estimate of :mod:`cloth_env.sim.bounds` (the tighter bound ``bound="spectral"`` uses).

Extreme cases (each with its pass criterion, see :data:`CASES`) run with the solver's default
substeps — what a user gets.

    python -m cloth_env.bench.stability            # writes docs/stability.{png,md,csv}
    python -m cloth_env.bench.stability --quick
    python -m cloth_env.bench.stability --cases-only --bound spectral --safety 0.9   # a faster margin
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim.bounds import BOUNDS, model_bounds
from cloth_env.sim import (INTEGRATORS, Control, Plane, Scene, Solver, Sphere, SpringFamily,
                           Tearing, build_grid_cloth, kinetic_energy, max_strain, spring_energy)

STEPS_PER_CELL = 200
YANK = 20.0  # m/s given to the right half in the yank case
SUBSTEPS = 20  # per control step, so velocity Verlet's reuse of forces is exercised
# Solver keywords of the extreme cases (main() sets them from --bound/--safety).
CASE_SOLVER_KW: dict = {}


def map_scene(k: float, rows: int = 8) -> Scene:
    model = build_grid_cloth(rows, rows, structural=SpringFamily(k, 0.01),
                             shear=SpringFamily(k / 2, 0.005), bending=SpringFamily(k / 10, 0.002))
    return Scene(model)


def _energy(model, st) -> float:
    return float(kinetic_energy(model, st) + spring_energy(model, st))


def classify(scene: Scene, integrator: str, h: float, steps: int = STEPS_PER_CELL, seed: int = 0) -> str:
    """'stable', 'unstable' (kinetic energy above 10× the initial kinetic + spring energy plus the
    largest possible gravity work, M·g·2 m: no physical motion of this scene gets there) or
    'nan'. Kinetic, not spring, energy is tested: XPBD leaves stiff constraints stretched."""
    n_sub = SUBSTEPS
    solver = Solver(scene, h * n_sub, substeps=n_sub, integrator=integrator, allow_unstable=True,
                    on_nonfinite="flag")
    model = scene.model
    st = solver.make_state()
    rng = np.random.default_rng(seed)
    st.x += 1e-3 * model.spacing * rng.standard_normal(st.x.shape)
    st.x[model.pinned] = model.x0[model.pinned]
    st.x[model.handle] = model.x0[model.handle]
    limit = 10.0 * (_energy(model, st) + model.total_mass * 9.81 * 2.0)
    for _ in range(max(1, steps // n_sub)):
        if not solver.step(st).finite.all():
            return "nan"
        if float(kinetic_energy(model, st)) > limit:
            return "unstable"
    return "stable"


def stability_map(ks, hs, integrators, log=print):
    rows = []
    for name in integrators:
        for k in ks:
            scene = map_scene(k)
            omega = scene.model.omega_max()
            c = scene.model.damping_rate_max() + scene.drag
            omega_s = model_bounds(scene.model, scene.drag, "spectral")[0]
            for h in hs:
                t0 = time.perf_counter()
                r = classify(scene, name, h)
                rows.append(dict(integrator=name, k=k, h=h, result=r, omega_max=omega,
                                 bound_2_over_omega=2.0 / omega, omega_spectral=omega_s,
                                 bound_2_over_omega_spectral=2.0 / omega_s,
                                 own_bound=INTEGRATORS[name].stability(omega, c)))
                log(f"  {name:15s} k={k:8.0e} h={h:8.1e} {r:9s} ({time.perf_counter() - t0:.2f} s)")
    return rows


def plot_map(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["integrator"] for r in rows))
    ncol = 3
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.6 * nrow), sharex=True, sharey=True,
                             squeeze=False)
    style = {"stable": ("o", "tab:green"), "unstable": ("^", "tab:orange"), "nan": ("x", "tab:red")}
    for ax, name in zip(axes.flat, names):
        rs = [r for r in rows if r["integrator"] == name]
        for res, (mk, col) in style.items():
            pts = [(r["k"], r["h"]) for r in rs if r["result"] == res]
            if pts:
                ax.scatter(*zip(*pts), marker=mk, color=col, label=res, s=30)
        ks = sorted({r["k"] for r in rs})
        bound = {r["k"]: r["bound_2_over_omega"] for r in rs}
        own = {r["k"]: r["own_bound"] for r in rs}
        spec = {r["k"]: r["bound_2_over_omega_spectral"] for r in rs}
        ax.plot(ks, [bound[k] for k in ks], "k-", lw=1, label="2/ω_max (Gershgorin)")
        ax.plot(ks, [spec[k] for k in ks], "k:", lw=1, label="2/ω_max (spectral)")
        if INTEGRATORS[name].explicit:
            ax.plot(ks, [own[k] for k in ks], "b--", lw=1, label="own bound")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(3e-6, 0.06)  # forward Euler's own bound falls far below the swept steps
        ax.set_title(name)
        ax.grid(True, which="major", alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("structural stiffness k (N/m)")
    for ax in axes[:, 0]:
        ax.set_ylabel("step h (s)")
    for ax in axes.flat[len(names):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Stability map, 8×8 cloth, 200 steps (green stable, orange unstable, red NaN)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- extreme cases ------------------------------------------------------------------------
def _run(scene, integrator, controls, dt=0.05, state_fn=None):
    kw = dict(substeps=40) if integrator == "xpbd" else dict(CASE_SOLVER_KW)
    solver = Solver(scene, dt, integrator=integrator, on_nonfinite="flag", **kw)
    st = solver.make_state()
    if state_fn is not None:
        state_fn(st)
    alive = [float(st.alive.sum())]
    finite = True
    for hv in controls:
        info = solver.step(st, control=Control(hv))
        finite &= bool(info.finite.all())
        alive.append(float(st.alive.sum()))
        if not finite:
            break
    return solver, st, finite, np.array(alive)


def _free(scene):
    return scene.model.inv_mass > 0


def case_sphere_ram(integrator, max_speed=2.0):
    """Handle at max speed straight into the sphere (0.15 s, until it reaches the centre), then
    held there 0.5 s. Pass: finite; no free particle inside the sphere or under the ground;
    free-particle speed < 10× the handle speed."""
    sphere = Sphere(center=(0.5, 0.25, 0.8), radius=0.12)
    scene = Scene(build_grid_cloth(8, 8), colliders=(Plane(), sphere))
    d = np.asarray(sphere.center) - scene.model.x0[scene.model.handle]
    hv = max_speed * d / np.linalg.norm(d)
    _, st, finite, _ = _run(scene, integrator, [hv] * 3 + [(0, 0, 0)] * 10)
    free = _free(scene)
    dist = np.linalg.norm(st.x[free] - sphere.center, axis=1).min() if finite else math.nan
    vmax = float(np.abs(st.v[free]).max()) if finite else math.nan
    # Inside by more than the kernels' rounding: 1 nm in float64; 1 µm in float32, whose contact
    # projection onto r = 0.12 m rounds to ~1e-8 m (float32 spacing near 0.1 is 7.5e-9 m).
    tol = 1e-6 if CASE_SOLVER_KW.get("dtype", "float64") == "float32" else 1e-9
    depth = sphere.radius - dist if finite else math.nan
    ok = finite and depth <= tol and st.x[free, 2].min() >= -tol and vmax < 10 * max_speed
    return ok, (f"min distance to sphere {dist:.4f} m (r={sphere.radius}; deepest {max(depth, 0.0):.1e} m inside), "
                f"max speed {vmax:.2f} m/s")


def _connected_to_pins(model, alive):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    live = model.springs[alive > 0]
    n = model.n_particles
    g = coo_matrix((np.ones(len(live)), (live[:, 0], live[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    return np.isin(label, label[model.pinned])


def case_yank(integrator):
    """Cloth pinned along its left edge; its right half is yanked at 20 m/s (initial velocity)
    with default tearing. Pass: finite, at least half the particles end up cut off from the
    pins, every free particle above the ground."""
    model = build_grid_cloth(8, 8, pinned=tuple(range(0, 64, 8)), handle=None)
    scene = Scene(model, colliders=(Plane(),), tearing=Tearing(max_force=2.0))
    right = np.arange(64) % 8 >= 4

    def yank(st):
        st.v[right] = (YANK, 0.0, 0.0)

    _, st, finite, alive = _run(scene, integrator, [(0, 0, 0)] * 10, state_fn=yank)
    cut = 1.0 - _connected_to_pins(model, st.alive).mean() if finite else math.nan
    low = float(st.x[_free(scene), 2].min()) if finite else math.nan
    ok = finite and cut >= 0.5 and low >= -1e-9
    return ok, (f"{cut:.2f} of particles cut off, {1 - alive[-1] / alive[0]:.2f} of springs torn, "
                f"lowest free particle {low:.3f} m")


def case_cascade(integrator):
    """Soft cloth (k = 20 N/m) with strain tearing at 10 %: it tears under its own weight and
    falls. Pass: finite, alive count never increases, at least 10 % torn, all above ground."""
    model = build_grid_cloth(8, 8, structural=SpringFamily(20.0, 0.002), shear=SpringFamily(10.0, 0.001),
                             bending=SpringFamily(2.0, 0.0002))
    scene = Scene(model, colliders=(Plane(),), tearing=Tearing(max_force=None, max_strain=0.1))
    _, st, finite, alive = _run(scene, integrator, [(0, 0, 0)] * 40)
    frac = 1.0 - alive[-1] / alive[0]
    low = float(st.x[_free(scene), 2].min()) if finite else math.nan
    strain = float(max_strain(model, st)) if finite else math.nan
    ok = finite and np.all(np.diff(alive) <= 0) and frac >= 0.1 and low >= -1e-9
    return ok, f"torn fraction {frac:.2f} over 2 s, largest strain {strain:.3f}, lowest free particle {low:.3f} m"


def case_degenerate(integrator):
    """Coincident particles and near-zero-length springs: the lower half of the cloth starts
    collapsed onto one point (spring lengths ≤ 1e-13 m). Pass: finite after 1 s, nothing
    faster than free fall would make it (|v| < 20 m/s)."""
    scene = Scene(build_grid_cloth(8, 8), colliders=(Plane(),))

    def collapse(st):
        lower = np.arange(32, 64)
        st.x[lower] = st.x[36] + 1e-14 * np.arange(32)[:, None]

    _, st, finite, _ = _run(scene, integrator, [(0, 0, 0)] * 20, state_fn=collapse)
    vmax = float(np.abs(st.v).max()) if finite else math.nan
    return finite and vmax < 20.0, f"max speed {vmax:.2f} m/s"


def case_mass_ratio(integrator):
    """Masses differ by 1e6: the bottom row weighs 1e6× the rest. Pass: finite, |v| < 20 m/s,
    strain < 10 (the heavy row stretches the cloth but nothing explodes)."""
    model = build_grid_cloth(8, 8)
    mass = model.mass.copy()
    mass[56:] *= 1e6
    inv = np.where(model.inv_mass > 0, 1.0 / mass, 0.0)
    model = dataclasses.replace(model, mass=mass, inv_mass=inv)
    scene = Scene(model, colliders=(Plane(),))
    _, st, finite, _ = _run(scene, integrator, [(0, 0, 0)] * 20)
    vmax = float(np.abs(st.v).max()) if finite else math.nan
    ms = float(max_strain(model, st)) if finite else math.nan
    return finite and vmax < 20.0 and ms < 10.0, f"max speed {vmax:.2f} m/s, max strain {ms:.2f}"


def case_huge_gravity(integrator):
    """Gravity 100 g onto the ground. Pass: finite, nothing below the ground, |v| < 200 m/s."""
    scene = Scene(build_grid_cloth(8, 8), gravity=(0.0, 0.0, -981.0), colliders=(Plane(offset=0.3),))
    _, st, finite, _ = _run(scene, integrator, [(0, 0, 0)] * 20)
    vmax = float(np.abs(st.v).max()) if finite else math.nan
    zmin = float(st.x[_free(scene), 2].min()) if finite else math.nan
    return finite and zmin >= 0.3 - 1e-9 and vmax < 200.0, f"min z {zmin:.4f} m (ground 0.3), max speed {vmax:.1f} m/s"


def case_stiff_bending(integrator):
    """Bending 1e4 N/m (100× structural) while the handle swings the cloth for 1 s. Pass:
    finite, |v| < 10 m/s, and the cloth stays flatter than the default one: its bending
    springs keep ≥ 90 % of their rest length."""
    model = build_grid_cloth(8, 8, bending=SpringFamily(1e4, 0.2))
    scene = Scene(model, colliders=(Plane(),))
    _, st, finite, _ = _run(scene, integrator, [(-0.2, 0.3, 0.0)] * 20)
    bend = model.family_mask("bending")
    if not finite:
        return False, "non-finite"
    vmax = float(np.abs(st.v).max())
    ratio = np.linalg.norm(st.x[model.springs[bend, 1]] - st.x[model.springs[bend, 0]], axis=1)
    ratio = float((ratio / model.rest_length[bend]).min())
    return vmax < 10.0 and ratio >= 0.9, f"max speed {vmax:.2f} m/s, min bending-spring length ratio {ratio:.3f}"


CASES = {
    "handle at max speed into sphere": case_sphere_ram,
    "yank tears the cloth": case_yank,
    "tearing cascade": case_cascade,
    "coincident / zero-length springs": case_degenerate,
    "mass ratio 1e6": case_mass_ratio,
    "gravity 100 g": case_huge_gravity,
    "very stiff bending": case_stiff_bending,
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 stiffnesses × 4 steps")
    ap.add_argument("--out", default="docs")
    ap.add_argument("--cases-only", action="store_true", help="skip the map, run the extreme cases")
    ap.add_argument("--bound", choices=BOUNDS, default="gershgorin",
                    help="ω_max estimate the extreme cases' default substeps come from")
    ap.add_argument("--safety", type=float, default=0.5,
                    help="fraction of the stability bound used by the extreme cases, in (0, 1]")
    ap.add_argument("--integrators", nargs="+", choices=list(INTEGRATORS), default=list(INTEGRATORS))
    ap.add_argument("--strain-limit", type=float, default=None,
                    help="the extreme cases with Solver(strain_limit=...); needs --integrators semi_implicit "
                         "and --cases-only")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                    help="kernel precision of the extreme cases (float32 needs --integrators semi_implicit "
                         "--cases-only: ClothDrag-v2's default is float32 at the spectral bound, 0.9)")
    add_md_argument(ap)
    args = ap.parse_args(argv)
    if not 0.0 < args.safety <= 1.0:
        ap.error(f"--safety must be in (0, 1], got {args.safety}")
    CASE_SOLVER_KW.update(bound=args.bound, safety=args.safety)
    if args.dtype != "float64":
        if args.integrators != ["semi_implicit"] or not args.cases_only:
            ap.error("--dtype float32 needs --integrators semi_implicit --cases-only (float32 runs on the "
                     "semi-implicit stencil path only)")
        CASE_SOLVER_KW.update(dtype=args.dtype)
    if args.strain_limit is not None:
        if args.integrators != ["semi_implicit"] or not args.cases_only:
            ap.error("--strain-limit needs --integrators semi_implicit --cases-only (the limiter is on the "
                     "semi-implicit stencil path; the stability map sweeps other settings)")
        if not 0.0 < args.strain_limit <= 10.0:
            ap.error(f"--strain-limit must be in (0, 10], got {args.strain_limit}")
        CASE_SOLVER_KW.update(strain_limit=args.strain_limit)
    run = Run("cloth_env.bench.stability", argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.quick:
        ks, hs = [1e1, 1e4, 1e7], [1e-5, 1e-3, 1e-2, 1 / 30]
    else:
        ks = [1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7]
        hs = [1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 1 / 30]
    names = list(args.integrators)
    threads = os.environ.get("NUMBA_NUM_THREADS", "default")
    lines = _map_section(ks, hs, names, out, threads) if not args.cases_only else []
    lines += _cases_section(names, args.bound, args.safety)
    print("\n".join(lines))
    run.write(Path(args.md) if args.md else out / "stability.md", "\n".join(lines))


def _map_section(ks, hs, names, out: Path, threads: str) -> list[str]:
    rows = stability_map(ks, hs, names)
    with open(out / "stability.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_map(rows, out / "stability.png")

    sym = {"stable": "✓", "unstable": "↑", "nan": "✗"}
    lines = [f"NUMBA_NUM_THREADS={threads}. ✓ stable, ↑ unstable (finite but "
             "kinetic energy > 10× (initial energy + max gravity work)), ✗ NaN; 8×8 cloth, 200 steps. Bold: h above the "
             "integrator's own bound (explicit methods only).", ""]
    for name in names:
        lines += [f"**{name}**", "", "| k (N/m) \\ h (s) | " + " | ".join(f"{h:.0e}" for h in hs) + " |",
                  "|---" * (len(hs) + 1) + "|"]
        for k in ks:
            cells = []
            for h in hs:
                r = next(r for r in rows if r["integrator"] == name and r["k"] == k and r["h"] == h)
                s = sym[r["result"]]
                cells.append(f"**{s}**" if INTEGRATORS[name].explicit and h > r["own_bound"] else s)
            lines.append(f"| {k:.0e} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _cases_section(names, bound: str, safety: float) -> list[str]:
    setting = ("default substeps" if (bound, safety) == ("gershgorin", 0.5)
               else f"substeps from the {bound} bound at safety {safety}")
    if CASE_SOLVER_KW.get("strain_limit") is not None:
        setting += f", strain limit {CASE_SOLVER_KW['strain_limit']:g}"
    if CASE_SOLVER_KW.get("dtype", "float64") != "float64":
        setting += f", {CASE_SOLVER_KW['dtype']} kernels"
    lines = [f"Extreme cases ({setting}; xpbd 40 substeps per 0.05 s):", "",
             "| case | criterion | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]
    for case, fn in CASES.items():
        cells = []
        for name in names:
            t0 = time.perf_counter()
            ok, detail = fn(name)
            print(f"  {case:35s} {name:15s} {'PASS' if ok else 'FAIL'}  {detail} ({time.perf_counter() - t0:.1f} s)")
            cells.append(("pass" if ok else "**FAIL**") + f" ({detail})")
        crit = fn.__doc__.split("Pass:")[1].strip().replace("\n", " ")
        crit = " ".join(crit.split())
        lines.append(f"| {case} | {crit} | " + " | ".join(cells) + " |")
    return lines


if __name__ == "__main__":
    main()
