"""The speed levers of issue 14, each alone and together, side by side in one run.

Every configuration is a worker process (its own Numba threads, warmed up once) that steps the
native vector env with uniform random actions; the parent asks the workers in turn for one timed
block of steps per repeat, so machine load drifts over all configurations alike, and reports
medians. A configuration is env kwargs plus, optionally, another version of the code (``--tree
NAME=REV``: a git revision, checked out into a temporary ``git worktree`` and imported in place of
this one; or a path to a checkout), which is how a code change with no switch (compiled task
evaluation) is measured against the code before it.

Each row also gives the configuration's target drape (the scripted episode): its largest spring
strain, whether that episode tore a spring, and its error against a fine reference (the same
episode with semi-implicit Euler in float64 at ``--fine-substeps`` substeps, or more if its
stability needs them), mean and max over particles, and the median and 99th percentile of the
largest spring strain over every env step of one untimed pass of the random actions. The same
command with ``--configs`` makes the stiff-cloth table (integrators, stiffness and the strain
limiter as env kwargs).

    python -m cloth_env.bench.levers --quick
    python -m cloth_env.bench.levers --tree "before lever 3=33c0922" --md docs/results/levers.md
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

FAST = {"substep_bound": "spectral", "substep_safety": 0.9}  # lever 1 (margin: see the stability page)

# label, tree (None = this checkout), env kwargs
CONFIGS = [
    ("default", None, {}),
    ("1: spectral bound, safety 0.9", None, FAST),
    ("2: float32", None, {"dtype": "float32"}),
    ("1 + 2", None, {**FAST, "dtype": "float32"}),
]


# -- worker --------------------------------------------------------------------------------------
def _worker(env_id: str, kwargs: dict, num_envs: int, steps: int, fine_substeps: int) -> None:
    """Line protocol on stdin/stdout: a ``run`` line → one timed block, ``quit`` → exit."""
    import warnings

    warnings.filterwarnings("ignore", category=DeprecationWarning)
    import gymnasium as gym

    import cloth_env  # noqa: F401
    from cloth_env.envs import task

    # The env computes (and caches) its target drape when it is made: record the tear warning there.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    torn = any("springs tore" in str(w.message) and "reference run" in str(w.message) for w in caught)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = venv.single_action_space.low, venv.single_action_space.high
    actions = [rng.uniform(low, high, (num_envs,) + low.shape).astype(np.float32) for _ in range(steps)]
    strain = []  # the largest live spring strain of every env step: how far random actions stretch it
    for a in actions:  # one untimed pass: warm-up (JIT cache load, first autoresets) and strain
        strain.append(venv.step(a)[4]["max_strain"])
    strain = np.concatenate(strain)
    u = venv.unwrapped
    cfg = u.cfg
    drape = task.reference_drape(cfg)
    fine = {**cfg.to_dict(), "integrator": "semi_implicit", "substeps": None,
            **({"dtype": "float64"} if "dtype" in cfg.to_dict() else {})}
    need = task.make_solver(task.TaskConfig(**fine)).substeps
    fine_cfg = task.TaskConfig(**{**fine, "substeps": max(fine_substeps, 2 * need)})
    ref = task.reference_drape(fine_cfg)
    err = np.linalg.norm(drape - ref, axis=-1)
    m = u.model
    length = np.linalg.norm(drape[m.springs[:, 1]] - drape[m.springs[:, 0]], axis=-1)
    info = dict(substeps=int(u.solver.substeps), drape_err_mean_mm=1e3 * float(err.mean()),
                drape_err_max_mm=1e3 * float(err.max()), fine_substeps=int(fine_cfg.substeps),
                strain=float(np.max(length / m.rest_length - 1.0)), torn=torn,
                random_strain=[float(q) for q in np.percentile(strain, [50, 99])])
    print(json.dumps(info), flush=True)
    for line in sys.stdin:
        if line.strip() == "quit":
            break
        t = time.perf_counter()
        for a in actions:
            venv.step(a)
        print(json.dumps(dict(seconds=time.perf_counter() - t)), flush=True)
    venv.close()


# -- parent --------------------------------------------------------------------------------------
class _Proc:
    def __init__(self, label, tree, kwargs, args):
        env = dict(os.environ)
        if tree is not None:
            env["PYTHONPATH"] = tree + os.pathsep + env.get("PYTHONPATH", "")
        # This file runs as a script, so the worker is the same whichever tree it imports.
        cmd = [sys.executable, os.path.abspath(__file__), "--worker", json.dumps(
            dict(env_id=args.env_id, kwargs=kwargs, num_envs=args.num_envs, steps=args.steps,
                 fine_substeps=args.fine_substeps))]
        self.label = label
        self.p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                                  cwd=tree or os.getcwd())
        self.info = json.loads(self._read())
        self.times: list[float] = []

    def _read(self) -> str:
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.label!r} exited (code {self.p.wait()})")
        return line

    def run(self) -> None:
        self.p.stdin.write("run\n")
        self.p.stdin.flush()
        self.times.append(json.loads(self._read())["seconds"])

    def close(self) -> None:
        self.p.stdin.write("quit\n")
        self.p.stdin.flush()
        self.p.wait()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env-id", default="ClothDrag-v0")
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=200, help="vector steps per timed block")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--fine-substeps", type=int, default=1000, help="substeps of the reference drape")
    ap.add_argument("--quick", action="store_true", help="3 repeats of 100 steps")
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=REV",
                    help="another version (git revision or checkout path); adds its rows of the built-in "
                         "configurations, labelled NAME")
    ap.add_argument("--configs", type=str, default=None,
                    help='JSON [[label, tree or null, {env kwargs}], ...] replacing the built-in rows')
    ap.add_argument("--worker", type=str, default=None, help=argparse.SUPPRESS)
    add_md_argument(ap)
    args = ap.parse_args(argv)
    if args.worker:
        _worker(**json.loads(args.worker))
        return
    for name in ("num_envs", "steps", "repeats", "fine_substeps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.quick:
        args.repeats, args.steps = 3, 100
    configs = json.loads(args.configs) if args.configs else list(CONFIGS)
    temp = []
    for spec in reversed(args.tree):
        if "=" not in spec:
            ap.error(f"--tree must be NAME=REV (a git revision or a checkout path), got {spec!r}")
        name, where = spec.split("=", 1)
        if not os.path.isdir(where):
            path = tempfile.mkdtemp(prefix="levers-")
            subprocess.run(["git", "worktree", "add", "--detach", "-q", path, where], check=True)
            temp.append(path)
            where = path
        configs = [(f"{name}: {label}", where, kw) for label, _, kw in CONFIGS] + configs
    run = Run("cloth_env.bench.levers", argv)
    try:
        procs = [_Proc(label, tree, kw, args) for label, tree, kw in configs]
        for _ in range(args.repeats):
            for p in procs:
                p.run()
        for p in procs:
            p.close()
    finally:
        for path in temp:
            subprocess.run(["git", "worktree", "remove", "--force", path], check=False)
            shutil.rmtree(path, ignore_errors=True)
    run.tee()
    base = args.num_envs * args.steps / float(np.median(procs[0].times))
    print(f"{args.env_id}, native vector env, {args.num_envs} envs, uniform random actions; "
          f"{args.repeats} interleaved repeats of {args.steps} steps per configuration, medians; "
          "target drape: the scripted episode; its error against the same episode with semi-implicit "
          f"Euler (float64) at ≥ {args.fine_substeps} substeps.\n")
    print(f"| configuration | env kwargs | substeps | env-steps/s | vs {procs[0].label} | "
          "target: max strain | target: tore? | drape error mean / max (mm) | random actions: strain "
          "median / p99 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for p, (label, tree, kw) in zip(procs, configs):
        rate = args.num_envs * args.steps / float(np.median(p.times))
        kws = ", ".join(f"{k}={v!r}" for k, v in kw.items()) or "—"
        print(f"| {label} | {kws} | {p.info['substeps']} | {rate:,.0f} | {rate / base:.2f}× | "
              f"{100 * p.info['strain']:.1f} % | {'yes' if p.info['torn'] else 'no'} | "
              f"{p.info['drape_err_mean_mm']:.2f} / {p.info['drape_err_max_mm']:.2f} | "
              + (" / ".join(f"{100 * q:.1f} %" for q in p.info["random_strain"])
                 if "random_strain" in p.info else "—") + " |")
    run.finish(args.md)


if __name__ == "__main__":
    main()
