"""Throughput of ClothDrag-v0: every way to run N envs, the batched kernel, first-step latency,
and what each scene feature costs inside the native vector env.

1. env-steps/s (and physics substeps/s = env-steps/s × substeps per control step) of: a Python
   loop over N single envs, Gymnasium ``SyncVectorEnv`` and ``AsyncVectorEnv``, SB3
   ``SubprocVecEnv``, the native ``ClothDragVectorEnv`` and its SB3 adapter. Same seeds and the
   same uniform random actions for all, so every backend simulates the same episodes (autoresets
   included: a random policy tears the cloth often). Backends are timed round-robin within each
   repeat, so machine load drifts over all of them alike; figures are medians over repeats.
   Process backends (one worker per env) are not run above ``--max-procs`` workers.
2. Kernel: ns per spring-substep of one batched ``Solver.step`` on the env's scene and on the same
   cloth without colliders and tearing, where the plain NumPy step of ``_numpy_step.py`` (the
   baseline of ``bench.kernel``) applies.
3. First ``gym.make`` + ``reset`` + ``step`` in a fresh process, with the Numba cache warm and cold
   (empty ``NUMBA_CACHE_DIR``), and where the warm time goes (cProfile, separate process).
4. Per-feature cost in the native vector env (env kwargs): full scene (sphere, tearing, wind
   gusts) against the scene without each of them; slow actions (|v| ≤ 0.2 m/s), so no variant
   tears and all run the same episodes.

    python -m cloth_env.bench.throughput            # num_envs 1, 4, 16, 64
    python -m cloth_env.bench.throughput --quick    # num_envs 1, 4, 16, fewer repeats
    python -m cloth_env.bench.throughput --quick --md docs/results/throughput.md   # also write the tables
    python -m cloth_env.bench.throughput --backends-only --env-kwargs '{"dtype": "float32"}'   # a setting
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

ENV_ID = "cloth_env:ClothDrag-v0"
NUM_ENVS = (1, 4, 16, 64)


# -- 1. backends ------------------------------------------------------------------------------------
class _Loop:
    """N single envs stepped one after another, reset by hand (what a first script does)."""

    def __init__(self, n, kwargs):
        import gymnasium as gym
        self.envs = [gym.make(ENV_ID, **kwargs) for _ in range(n)]

    def reset(self, seed):
        for i, e in enumerate(self.envs):
            e.reset(seed=seed + i)

    def step(self, actions):
        for e, a in zip(self.envs, actions):
            _, _, term, trunc, _ = e.step(a)
            if term or trunc:
                e.reset()

    def close(self):
        for e in self.envs:
            e.close()


class _Gym:
    def __init__(self, venv):
        self.venv = venv

    def reset(self, seed):
        self.venv.reset(seed=seed)

    def step(self, actions):
        self.venv.step(actions)

    def close(self):
        self.venv.close()


class _SB3:
    def __init__(self, venv):
        self.venv = venv

    def reset(self, seed):
        self.venv.seed(seed)
        self.venv.reset()

    def step(self, actions):
        self.venv.step(actions)

    def close(self):
        self.venv.close()


class _OneThread(_Gym):
    """Native env with the kernels on one Numba thread: on a loaded machine a parallel region waits
    for a second core (this row shows what that costs)."""

    def step(self, actions):
        import numba
        old = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            self.venv.step(actions)
        finally:
            numba.set_num_threads(old)


def _backends(n, max_procs, kwargs):
    """name → builder; None where not run (too many worker processes)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from cloth_env.envs.sb3_vec import ClothDragSB3VecEnv
    from cloth_env.envs.vector import ClothDragVectorEnv

    procs_ok = n <= max_procs
    make = functools.partial(gym.make, ENV_ID, **kwargs)
    return {
        "single env, Python loop": lambda: _Loop(n, kwargs),
        "Gymnasium SyncVectorEnv": lambda: _Gym(gym.make_vec(ENV_ID, n, vectorization_mode="sync", **kwargs)),
        "Gymnasium AsyncVectorEnv": (lambda: _Gym(gym.vector.AsyncVectorEnv([make] * n, context="forkserver"))
                                     ) if procs_ok else None,
        "SB3 SubprocVecEnv": (lambda: _SB3(SubprocVecEnv([make] * n, start_method="forkserver"))
                              ) if procs_ok else None,
        "native ClothDragVectorEnv": lambda: _Gym(ClothDragVectorEnv(n, **kwargs)),
        "native, SB3 adapter": lambda: _SB3(ClothDragSB3VecEnv(n, **kwargs)),
        "native, 1 Numba thread": lambda: _OneThread(ClothDragVectorEnv(n, **kwargs)),
    }


def bench_backends(nums, repeats, env_steps, max_procs, kwargs=None):
    kwargs = kwargs or {}
    rows = []
    for n in nums:
        steps = max(2, env_steps // n)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (repeats, steps, n, 3)).astype(np.float32)
        built = {}
        for name, build in _backends(n, max_procs, kwargs).items():
            if build is None:
                continue
            b = built[name] = build()
            b.reset(seed=0)
            b.step(actions[0, 0])  # JIT (cache load) and worker start-up out of the timing
        times = {name: [] for name in built}
        for r in range(repeats):
            for name, b in built.items():
                t0 = time.perf_counter()
                for a in actions[r]:
                    b.step(a)
                times[name].append((time.perf_counter() - t0) / (steps * n))
        for b in built.values():
            b.close()
        for name in _backends(n, max_procs, kwargs):
            t = times.get(name)
            rows.append(dict(n=n, backend=name, steps_per_s=None if t is None else 1.0 / float(np.median(t))))
        print(f"  num_envs={n}: done", file=sys.stderr, flush=True)
    return rows


# -- 2. kernel --------------------------------------------------------------------------------------
def bench_kernel(batches, repeats):
    from cloth_env.bench._numpy_step import NumpyStep
    from cloth_env.envs import task
    from cloth_env.sim import Scene, Solver

    cfg = task.TaskConfig()
    env_scene = task.build_scene(cfg)
    bare = Scene(env_scene.model, drag=cfg.drag)  # same cloth, gravity, drag; no colliders, no tearing
    s = env_scene.model.n_springs
    runs = {}
    for label, scene in (("env scene (ground + sphere + tearing)", env_scene), ("no colliders, no tearing", bare)):
        for b in batches:
            sol = Solver(scene, dt=cfg.dt, batch=b, on_nonfinite="flag")
            st = sol.make_state()
            st.x[...] = task.settled_state(cfg).x
            sol.step(st)
            runs[label, b] = (sol, st)
    h = runs["no colliders, no tearing", batches[0]][0].h
    numpy_step = NumpyStep(bare)
    np_sub = 20
    times = {k: [] for k in runs}
    times["NumPy"] = []
    for _ in range(repeats):
        for key, (sol, start) in runs.items():
            st = start.copy()
            calls = max(1, round(16 / key[1]))
            t0 = time.perf_counter()
            for _ in range(calls):
                sol.step(st)
            times[key].append((time.perf_counter() - t0) / (calls * key[1] * sol.substeps * s))
        start = runs["no colliders, no tearing", batches[0]][1]
        x, v, alive = start.x[0].copy(), start.v[0].copy(), start.alive[0].copy()
        t0 = time.perf_counter()
        numpy_step.step(x, v, alive, h, np_sub)
        times["NumPy"].append((time.perf_counter() - t0) / (np_sub * s))
    med = {k: 1e9 * float(np.median(v)) for k, v in times.items()}
    return med, s, runs["no colliders, no tearing", batches[0]][0].substeps


# -- 3. first make + reset + step -------------------------------------------------------------------
_FIRST = """
import json, time, sys
t0 = time.perf_counter()
import gymnasium as gym, cloth_env
t1 = time.perf_counter()
env = gym.make("ClothDrag-v0")
t2 = time.perf_counter()
env.reset(seed=0)
t3 = time.perf_counter()
env.step(env.action_space.sample())
t4 = time.perf_counter()
print(json.dumps(dict(import_s=t1 - t0, make_s=t2 - t1, reset_s=t3 - t2, step_s=t4 - t3)))
"""

_PROFILE = """
import cProfile, io, json, pstats
pr = cProfile.Profile()
pr.enable()
import gymnasium as gym, cloth_env
env = gym.make("ClothDrag-v0"); env.reset(seed=0); env.step(env.action_space.sample())
pr.disable()
st = pstats.Stats(pr)
# Nested: gym.make → target drape (150 steps) → settled start (20 steps) → first Numba dispatch.
want = {"_reference": "target", "_settled": "settle", "_compile_for_args": "dispatch",
        "start_state": "reset motion (5 steps)"}
out = {}
for (file, line, fn), (cc, nc, tt, ct, callers) in st.stats.items():
    if fn in want:
        out[want[fn]] = out.get(want[fn], 0.0) + ct
out = {"first Numba dispatch (cache load + Numba's one-time target init)": out.get("dispatch", 0.0),
       "settle physics (20 steps)": out.get("settle", 0.0) - out.get("dispatch", 0.0),
       "target-drape physics (150 scripted steps)": out.get("target", 0.0) - out.get("settle", 0.0),
       "reset motion (5 steps)": out.get("reset motion (5 steps)", 0.0)}
print(json.dumps(out))
"""


def bench_first(cold: bool):
    def run(code, env):
        out = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, check=True,
                             capture_output=True, text=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    warm = run(_FIRST, {})
    profile = run(_PROFILE, {})
    cold_r = None
    if cold:
        with tempfile.TemporaryDirectory(prefix="cloth_numba_cold_") as cache:
            cold_r = run(_FIRST, {"NUMBA_CACHE_DIR": cache})
    return warm, cold_r, profile


# -- 4. features in the vector env -----------------------------------------------------------------
WIND = dict(wind=(0.0, 0.3, 0.0), gust_std=0.2)
FEATURES = {
    "full: sphere + tearing + wind gusts": dict(**WIND),
    "no wind": dict(),
    "no tearing": dict(max_force=None, **WIND),
    "no sphere": dict(sphere=False, **WIND),
    "none of the three": dict(max_force=None, sphere=False),
    "tearing present but inert (max_force=inf), no sphere/wind": dict(max_force=float("inf"), sphere=False),
}


def bench_features(n, repeats, steps):
    from cloth_env.envs.vector import ClothDragVectorEnv

    envs = {name: ClothDragVectorEnv(n, **kw) for name, kw in FEATURES.items()}
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.1, 0.1, (repeats, steps, n, 3)).astype(np.float32)
    for e in envs.values():
        e.reset(seed=0)
        e.step(actions[0, 0])
    times = {k: [] for k in envs}
    torn = {k: 0 for k in envs}
    for r in range(repeats):
        for name, e in envs.items():
            t0 = time.perf_counter()
            for a in actions[r]:
                info = e.step(a)[4]
                torn[name] += int(info["torn"].sum())
            times[name].append((time.perf_counter() - t0) / steps)
    return {k: (1e3 * float(np.median(v)), torn[k], envs[k].solver.substeps) for k, v in times.items()}


def host_share(n, steps=10, kwargs=None):
    """Where a native step's time goes (ms per vector step): ``solver``, every ``Solver.step`` of
    the batch (on the grid path it also runs autoresetting sub-envs' whole start motion);
    ``reset_in_batch``, the part of it that the steps with an autoreset take beyond the steps
    without (their mean difference × how often they occur, so measured, not modelled);
    ``resets``, the separate reset solvers' (paths without per-cloth steps); ``total``. The
    rest is outside physics (task evaluation, observations, infos, reset draws, bookkeeping)."""
    from cloth_env.envs.vector import ClothDragVectorEnv
    from cloth_env.sim import Solver

    env = ClothDragVectorEnv(n, **(kwargs or {}))
    env.reset(seed=0)
    spent = {"solver": 0.0, "resets": 0.0}
    calls = []  # (duration, any autoreset in this batch call)
    step = Solver.step

    def timed(self, *a, **k):
        t0 = time.perf_counter()
        out = step(self, *a, **k)
        dt = time.perf_counter() - t0
        if self is env.solver:
            spent["solver"] += dt
            calls.append((dt, k.get("steps") is not None))
        else:
            spent["resets"] += dt
        return out

    acts = np.random.default_rng(2).uniform(-1, 1, (steps + 1, n, 3))
    Solver.step = timed
    try:
        env.step(acts[0])
        spent.update(solver=0.0, resets=0.0)
        calls.clear()
        t0 = time.perf_counter()
        for a in acts[1:]:
            env.step(a)
        total = time.perf_counter() - t0
    finally:
        Solver.step = step
    d = np.array([c[0] for c in calls])
    with_reset = np.array([c[1] for c in calls], dtype=bool)
    extra = 0.0
    if with_reset.any() and (~with_reset).any():
        extra = (float(np.mean(d[with_reset])) - float(np.mean(d[~with_reset]))) * int(with_reset.sum())
    out = {k: 1e3 * v / steps for k, v in (("total", total), *spent.items())}
    out["reset_in_batch"] = 1e3 * extra / steps
    out["reset_steps"] = int(with_reset.sum())
    return out


HOST_REPEATS = 5  # runs of the step split (the machine is shared: medians)


# -- main -------------------------------------------------------------------------------------------
def _parse(argv):
    """The checked flags, with the derived settings: ``(args, repeats, env_steps, nums, cold, kwargs)``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="num_envs 1, 4, 16; 3 repeats; no cold-cache run")
    p.add_argument("--repeats", type=int, default=None, help="default 5, quick 3")
    p.add_argument("--env-steps", type=int, default=None, help="env-steps per backend and repeat (default 128, quick 64)")
    p.add_argument("--max-procs", type=int, default=16, help="largest worker count of the process backends")
    p.add_argument("--num-envs", type=int, nargs="+", default=None, help="default 1 4 16 64 (quick 1 4 16)")
    p.add_argument("--cloth", type=int, default=16, help="rows = cols of the backends table's cloth (default 16)")
    p.add_argument("--backends-only", action="store_true", help="print the backends table and the step split only")
    p.add_argument("--env-kwargs", type=str, default=None,
                   help="JSON {env kwargs} for every backend and the step split (e.g. a substep setting)")
    p.add_argument("--cold", action=argparse.BooleanOptionalAction, default=None,
                   help="time the first step with an empty Numba cache (default on, off with --quick)")
    add_md_argument(p)
    a = p.parse_args(argv)
    repeats = a.repeats or (3 if a.quick else 5)
    env_steps = a.env_steps or (64 if a.quick else 128)
    nums = tuple(a.num_envs or (NUM_ENVS[:3] if a.quick else NUM_ENVS))
    cold = (not a.quick) if a.cold is None else a.cold
    if repeats < 1 or env_steps < 1 or a.max_procs < 0 or min(nums) < 1 or not 3 <= a.cloth <= 256:
        p.error("--repeats, --env-steps, --num-envs must be >= 1, --max-procs >= 0, --cloth in [3, 256]")
    kwargs = {} if a.cloth == 16 else dict(rows=a.cloth, cols=a.cloth)
    if a.env_kwargs:
        extra = json.loads(a.env_kwargs)
        if not isinstance(extra, dict):
            p.error(f"--env-kwargs must be a JSON object of env keywords, got {a.env_kwargs!r}")
        kwargs.update(extra)
    return a, repeats, env_steps, nums, cold, kwargs


def _backends_tables(by: dict, names: list[str], nums, substeps: int) -> None:
    """Env-steps/s of every backend and the native env's ratio to the others."""
    print("| backend | " + " | ".join(f"{n} env{'s' if n > 1 else ''}" for n in nums) + " |")
    print("|---|" + "---|" * len(nums))
    for name in names:
        cells = []
        for n in nums:
            v = by[n, name]
            cells.append("not run (> --max-procs workers)" if v is None else
                         f"{v:,.0f} env-steps/s · {v * substeps / 1e3:,.1f} k substeps/s")
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\n| ratio | " + " | ".join(str(n) for n in nums) + " |")
    print("|---|" + "---|" * len(nums))
    for other in ("SB3 SubprocVecEnv", "Gymnasium SyncVectorEnv", "single env, Python loop"):
        cells = []
        for n in nums:
            nat, ref = by[n, "native ClothDragVectorEnv"], by[n, other]
            cells.append("—" if ref is None else f"{nat / ref:.1f}×")
        print(f"| native / {other} | " + " | ".join(cells) + " |")


def _host_split(n_host: int, kwargs: dict) -> tuple[dict, float]:
    """Print where a native step's time goes; returns the medians and the time outside physics (ms)."""
    host_steps = 1200  # long enough to include many autoresets (random actions tear within ~20 steps)
    host_share(n_host, steps=20, kwargs=kwargs)  # warm-up: reset solvers of every batch size
    samples = [host_share(n_host, steps=host_steps, kwargs=kwargs) for _ in range(HOST_REPEATS)]
    hs = {k: float(np.median([h[k] for h in samples])) for k in samples[0]}
    rest = hs["total"] - hs["solver"] - hs["resets"]
    pct = lambda v: 100 * v / hs["total"]  # noqa: E731
    print(f"\nWhere a native step goes at {n_host} envs (random actions; medians of {HOST_REPEATS} runs of "
          f"{host_steps} steps, {hs['reset_steps']:.0f} of them with an autoreset): {hs['total']:.2f} ms = batched Solver.step "
          f"{hs['solver']:.2f} ms ({pct(hs['solver']):.0f} %; of it, the start motion of autoresetting "
          f"sub-envs ≈ {hs['reset_in_batch']:.2f} ms, {pct(hs['reset_in_batch']):.0f} %: steps with an autoreset "
          f"take that much longer on average) + separate reset solvers {hs['resets']:.2f} ms "
          f"({pct(hs['resets']):.0f} %) + everything outside physics (task evaluation, observations, infos, "
          f"reset draws) {rest:.2f} ms ({pct(rest):.0f} %).\n")
    return hs, rest


def _issue14_line(by: dict, hs: dict, rest: float) -> None:
    """The step split against issue 14's targets at 16 envs (when both backends ran there)."""
    nat16, sub16 = by.get((16, "native ClothDragVectorEnv")), by.get((16, "SB3 SubprocVecEnv"))
    if nat16 and sub16:
        pct = lambda v: 100 * v / hs["total"]  # noqa: E731
        reset = hs["resets"] + hs["reset_in_batch"]
        print(f"Issue 14's targets at 16 envs: ≥ 5 000 env-steps/s → {nat16:,.0f}; ≥ 3× SB3 SubprocVecEnv → "
              f"{nat16 / sub16:.1f}×; task evaluation, observations and reset motion ≤ 15 % of a step → "
              f"{pct(rest):.0f} % outside the batched physics call; {pct(rest + reset):.0f} % counting the "
              f"reset motion's physics too ({pct(reset):.0f} %).")


def _kernel_table(med: dict, springs: int, sub: int, batches) -> None:
    print(f"Kernel: ns per spring-substep ({springs} springs per cloth, {sub} substeps), Solver.step on a "
          "batch vs the plain NumPy step (one cloth; scene without colliders and tearing, which it cannot do).\n")
    print("| scene | " + " | ".join(f"batch {b}" for b in batches) + " | NumPy | NumPy / batch 64 |")
    print("|---|" + "---|" * (len(batches) + 2))
    for label in ("env scene (ground + sphere + tearing)", "no colliders, no tearing"):
        cells = [f"{med[label, b]:.2f}" for b in batches]
        same = label.startswith("no colliders")
        tail = f"{med['NumPy']:.1f} | {med['NumPy'] / med[label, batches[-1]]:.0f}×" if same else "— | —"
        print(f"| {label} | " + " | ".join(cells) + f" | {tail} |")


def _first_table(warm: dict, cold_r: dict | None, profile: dict) -> None:
    print("\nFirst `gym.make(\"ClothDrag-v0\")` + `reset` + `step` in a fresh process (seconds).\n")
    print("| Numba cache | import gymnasium + cloth_env | make | reset | step | make + reset + step |")
    print("|---|---|---|---|---|---|")
    for name, r in (("warm", warm), ("cold (empty NUMBA_CACHE_DIR)", cold_r)):
        if r is None:
            continue
        print(f"| {name} | {r['import_s']:.2f} | {r['make_s']:.2f} | {r['reset_s']:.2f} | {r['step_s']:.3f} "
              f"| {r['make_s'] + r['reset_s'] + r['step_s']:.2f} |")
    print("\nWarm make + reset + step, where the time goes (cProfile, s, separate process): "
          + ", ".join(f"{k} {v:.2f}" for k, v in profile.items()))


def _features_table(feats: dict, n_feat: int) -> None:
    full = feats["full: sphere + tearing + wind gusts"][0]
    print(f"\nScene features in the native vector env ({n_feat} envs, actions |v| ≤ 0.2 m/s), ms per vector step.\n")
    print("| scene (env kwargs) | substeps | ms per step | vs full | springs torn |")
    print("|---|---|---|---|---|")
    for name, (ms, torn, sub) in feats.items():
        print(f"| {name} | {sub} | {ms:.1f} | {100 * (ms / full - 1):+.0f} % | {torn} |")


def _issue6_table(by: dict, med: dict, batches, warm: dict) -> None:
    """The targets of issue 6, from the figures above."""
    nat16, sub16 = by.get((16, "native ClothDragVectorEnv")), by.get((16, "SB3 SubprocVecEnv"))
    free, env_k = med["no colliders, no tearing", batches[-1]], med["env scene (ground + sphere + tearing)", batches[-1]]
    first = warm["make_s"] + warm["reset_s"] + warm["step_s"]
    yes = lambda ok: "yes" if ok else "no"  # noqa: E731
    print("\nAgainst the targets of issue 6 (figures of the tables above):\n")
    print("| target | measured | met? |")
    print("|---|---|---|")
    if nat16 and sub16:
        print(f"| native ≥ 3× SB3 `SubprocVecEnv` at 16 envs | {nat16 / sub16:.1f}× ({nat16:,.0f} vs {sub16:,.0f} "
              f"env-steps/s) | {yes(nat16 >= 3 * sub16)} |")
    if nat16:
        print(f"| native ≥ 5 000 env-steps/s at 16 envs | {nat16:,.0f} | {yes(nat16 >= 5000)} |")
    print(f"| kernel ≤ 2 ns/spring-substep batched (batch {batches[-1]}) | {free:.2f} (no colliders or tearing), "
          f"{env_k:.2f} (env scene) | {yes(free <= 2)} |")
    print(f"| kernel ≥ 50× the NumPy step | {med['NumPy'] / free:.0f}× | {yes(med['NumPy'] / free >= 50)} |")
    print(f"| warm first `gym.make` + `reset` + `step` ≤ 1 s | {first:.2f} s | {yes(first <= 1)} |")


def main(argv=None) -> None:
    a, repeats, env_steps, nums, cold, kwargs = _parse(argv)
    from cloth_env.envs import task
    fields = {f.name for f in dataclasses.fields(task.TaskConfig)}  # env kwargs that are scene settings
    substeps = task.make_solver(task.TaskConfig(**{k: v for k, v in kwargs.items() if k in fields})).substeps
    run = Run("cloth_env.bench.throughput", argv).tee()
    setting = ", ".join(f"{k}={v!r}" for k, v in kwargs.items() if k not in ("rows", "cols"))
    print(f"ClothDrag-v0 scene ({a.cloth}×{a.cloth} cloth, {substeps} substeps per 0.05 s control step"
          f"{'; ' + setting if setting else ''}), uniform random actions, {repeats} repeats, medians; "
          f"machine: {os.cpu_count()} cores.\n")

    rows = bench_backends(nums, repeats, env_steps, a.max_procs, kwargs)
    by = {(r["n"], r["backend"]): r["steps_per_s"] for r in rows}
    _backends_tables(by, list(dict.fromkeys(r["backend"] for r in rows)), nums, substeps)
    hs, rest = _host_split(16 if 16 in nums else max(nums), kwargs)
    if a.backends_only:
        _issue14_line(by, hs, rest)
        run.finish(a.md)
        return

    batches = (1, 16, 64)
    med, springs, sub = bench_kernel(batches, repeats)
    _kernel_table(med, springs, sub, batches)
    warm, cold_r, profile = bench_first(cold)
    _first_table(warm, cold_r, profile)
    n_feat = 16
    _features_table(bench_features(n_feat, repeats, max(2, env_steps // n_feat)), n_feat)
    _issue6_table(by, med, batches, warm)
    run.finish(a.md)


if __name__ == "__main__":
    main()
