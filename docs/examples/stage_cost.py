"""ns per spring-substep of one batched ``Solver.step`` (16 cloths, 125 substeps) on v0's cloth
with each stage alone: no colliders and no tearing, the ground plane, plane + sphere, tearing,
and the full env scene. Which stage a slow kernel loses its time in.

    python docs/examples/stage_cost.py
    PYTHONPATH=<checkout of another revision> python docs/examples/stage_cost.py   # the same there
"""
import time
import warnings

import numpy as np

from cloth_env.envs import task
from cloth_env.sim import Control, Scene, Solver

warnings.filterwarnings("ignore")
cfg = task.TaskConfig(substep_bound="gershgorin", substep_safety=0.5, dtype="float64")
full = task.build_scene(cfg)
m = full.model
scenes = {"no colliders, no tearing": Scene(m, drag=full.drag),
          "ground plane": Scene(m, drag=full.drag, colliders=full.colliders[:1]),
          "plane + sphere": Scene(m, drag=full.drag, colliders=full.colliders),
          "tearing": Scene(m, drag=full.drag, tearing=full.tearing),
          "env scene (plane + sphere + tearing)": full}
settled = task.settled_state(cfg)
B, SUB, REPEATS = 16, 125, 7
print(f"v0 cloth ({m.n_springs} springs), batch {B}, {SUB} substeps, median of {REPEATS}; ns per spring-substep\n")
print("| stage | float32 | float64 |\n|---|---|---|")
for name, scene in scenes.items():
    cells = []
    for dtype in ("float32", "float64"):
        sol = Solver(scene, dt=cfg.dt, batch=B, dtype=dtype, substeps=SUB)
        st = sol.make_state()
        st.x[...] = settled.x
        st.v[...] = settled.v
        ctrl = Control(handle_velocity=np.zeros((B, 3)))
        sol.step(st.copy(), control=ctrl)  # compile / load
        ts = []
        for _ in range(REPEATS):
            s = st.copy()
            t = time.perf_counter()
            sol.step(s, control=ctrl)
            ts.append(time.perf_counter() - t)
        cells.append(f"{1e9 * np.median(ts) / (B * SUB * m.n_springs):.2f}")
    print(f"| {name} | {cells[0]} | {cells[1]} |")
