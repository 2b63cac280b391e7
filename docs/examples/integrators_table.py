"""The integrators of cloth_env.sim: order (from INTEGRATORS) and the substeps the solver picks."""
from cloth_env.sim import INTEGRATORS, Scene, Solver, build_grid_cloth

NOTES = {  # name → (force evaluations per substep, stability bound the solver uses)
    "semi_implicit": ("1 (grid-specialised kernel)", "h²ω² + 2hc ≤ 4 (≈ 2/ω)"),
    "explicit_euler": ("1", "h ≤ c/ω² (0 without damping → `ValueError`)"),
    "verlet": ("1 (end-of-step force reused, evaluated at the predicted velocity so damping keeps order 2)",
               "spectral radius of its 3×3 amplification matrix ≤ 1 (2/ω undamped)"),
    "rk4": ("4", "spectral radius of the RK4 matrix ≤ 1 (2√2/ω undamped)"),
    "implicit_euler": ("1 + CG", "unconditional"),
    "xpbd": ("constraint sweep", "unconditional (1 by default; pass `substeps`, 40 gives a usable cloth)"),
    "projective": ("`iterations` local steps + band solves (10 by default)", "unconditional"),
}
scene = Scene(build_grid_cloth(16, 16))  # the default cloth and scene
print("| name | order | force evaluations / substep | stability bound used by the solver "
      "(ω = Gershgorin ω_max, c = damping-rate bound) | default substeps, default 16×16 cloth, dt = 0.05 s |")
print("|---|---|---|---|---|")
for name, spec in INTEGRATORS.items():
    evals, bound = NOTES.get(name, ("?", "?"))
    print(f"| `{name}` | {spec.order} | {evals} | {bound} | {Solver(scene, dt=0.05, integrator=name).substeps} |")
