"""Spring strain and force under gravity, gentle drags, yanks and over-stretching; default tearing.

The default cloth (``build_grid_cloth(n, n)``: 0.5 m, 0.1 kg, pinned top-left, handle top-right,
default scene drag) hangs for 1 s, then the handle moves at a constant velocity for a while and
is held for 1 s. Without tearing, the peak strain and the peak |spring force| over all springs
are sampled every 0.01 s. With the default ``Tearing()`` (same motion, ``dt = 0.05``), the
number of torn springs is counted. This is the measurement behind the default threshold.

    python -m cloth_env.bench.tearing            # 16×16 and 32×32
    python -m cloth_env.bench.tearing --quick    # 16×16 only
    python -m cloth_env.bench.tearing --md docs/results/tearing.md   # also write the table there
"""

from __future__ import annotations

import argparse

import numpy as np

from cloth_env.bench.report import Run, add_md_argument
from cloth_env.sim import Control, Scene, Solver, Tearing, build_grid_cloth

# name → (handle velocity m/s, duration s)
CASES = {
    "rest": ((0.0, 0.0, 0.0), 0.0),
    "gentle: 0.2 m/s toward the pin, 1 s": ((-0.2, 0.0, 0.0), 1.0),
    "gentle: 0.2 m/s up, 1 s": ((0.0, 0.0, 0.2), 1.0),
    "gentle: 0.2 m/s down, 1 s": ((0.0, 0.0, -0.2), 1.0),
    "gentle: 0.2 m/s out of plane, 1 s": ((0.0, 0.2, 0.0), 1.0),
    "gentle: 0.2 m/s away, 0.5 s (0.1 m beyond the width)": ((0.2, 0.0, 0.0), 0.5),
    "yank: 3 m/s up, 0.1 s": ((0.0, 0.0, 3.0), 0.1),
    "yank: 3 m/s down, 0.1 s": ((0.0, 0.0, -3.0), 0.1),
    "yank: 3 m/s out of plane, 0.1 s": ((0.0, 3.0, 0.0), 0.1),
    "yank: 5 m/s out of plane, 0.1 s": ((0.0, 5.0, 0.0), 0.1),
    "over-stretch: 0.1 m/s away, 3 s (0.3 m beyond)": ((0.1, 0.0, 0.0), 3.0),
}


def _spring_state(model, st):
    d = st.x[model.springs[:, 1]] - st.x[model.springs[:, 0]]
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    dvu = np.sum((st.v[model.springs[:, 1]] - st.v[model.springs[:, 0]]) * u, axis=1)
    force = np.abs(model.stiffness * (length - model.rest_length) + model.damping * dvu)
    return float(force.max()), float((length / model.rest_length - 1.0).max())


def _run(model, velocity, duration, dt, tearing):
    sol = Solver(Scene(model, tearing=tearing), dt=dt)
    st = sol.make_state()
    peak_f = peak_s = 0.0
    torn = 0
    phases = ((0.0, 1.0), (velocity, duration), (0.0, 1.0))
    for vel, t in phases:
        for _ in range(round(t / dt)):
            torn += int(sol.step(st, control=Control(handle_velocity=np.broadcast_to(vel, 3))).torn[0])
            if tearing is None:
                f, s = _spring_state(model, st)
                peak_f, peak_s = max(peak_f, f), max(peak_s, s)
    return peak_f, peak_s, torn


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="16×16 only")
    add_md_argument(p)
    a = p.parse_args(argv)
    run = Run("cloth_env.bench.tearing", argv).tee()
    sizes = (16,) if a.quick else (16, 32)
    default = Tearing()
    print(f"Default cloth n×n, hanging 1 s, handle moved as stated, then held 1 s; peaks without tearing (sampled every 0.01 s); torn springs with "
          f"the default Tearing(max_force={default.max_force}, max_strain={default.max_strain}).\n")
    head = " | ".join(f"{n}×{n}: peak strain | peak force N | torn" for n in sizes)
    print(f"| case | {head} |")
    print("|---|" + "---|---|---|" * len(sizes))
    models = {n: build_grid_cloth(n, n) for n in sizes}
    for name, (vel, t) in CASES.items():
        cells = []
        for n in sizes:
            f, s, _ = _run(models[n], vel, t, 0.01, None)
            _, _, torn = _run(models[n], vel, t, 0.05, default)
            cells.append(f"{s:.2f} | {f:.2f} | {torn}")
        print(f"| {name} | {' | '.join(cells)} |", flush=True)
    run.finish(a.md)


if __name__ == "__main__":
    main()
