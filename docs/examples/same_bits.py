"""Are trajectories bit for bit those of another version of the code? For each scene and policy of
the soak (ClothDrag-v0), the native vector env with autoresets, v1's scene variations and v2 at its
own defaults (single env, vector env, training variations), a digest of every observation, reward and info
value over a few hundred steps, here and at git revision REV, side by side.

    python docs/examples/same_bits.py --against cadf2a6 --md docs/results/same_bits.md

Used when a change should not move any result (e.g. the speed work of issue 14): equal digests
mean the soak, baselines and PPO figures measured on REV hold unchanged.
"""
import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings

import numpy as np

STEPS = 400
SCENES = {"default": {}, "stiff": {"stiffness": (1e4, 5e3, 1e3), "max_force": 220.0},
          "heavy tearing": {"max_force": 1.2}}
SETTINGS = {"defaults": {}, "fast": {"substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32"}}


def _update(h, *arrays):
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())


def _single(env, policy: str, first=()) -> str:
    """Digest of a single env's episodes (reset seed 7, policy seeded 3; ``first``: arrays hashed first)."""
    from cloth_env.bench.soak import make_policy

    h = hashlib.sha256()
    obs, _ = env.reset(seed=7)
    act = make_policy(policy, env.action_space, np.random.default_rng(3))
    _update(h, *first, obs)
    for i in range(STEPS):
        obs, r, term, trunc, info = env.step(act(i))
        _update(h, obs, np.float64(r), *(np.asarray(info[k]) for k in sorted(info)))
        if term or trunc:
            obs, _ = env.reset()
            _update(h, obs)
    return h.hexdigest()[:16]


def _vector(envs, n: int, seed: int, action_seed: int, first=()) -> str:
    """Digest of a native vector env under uniform random actions (autoresets included)."""
    h = hashlib.sha256()
    _update(h, *first)
    obs, _ = envs.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    for _ in range(STEPS):
        obs, r, term, trunc, info = envs.step(rng.uniform(-1, 1, (n, 3)))
        _update(h, obs, r, term, trunc, *(np.asarray(info[k]) for k in sorted(info)))
    return h.hexdigest()[:16]


def digests() -> dict:
    import gymnasium as gym

    import cloth_env  # noqa: F401

    warnings.filterwarnings("ignore")
    out = {}
    for setting, fast in SETTINGS.items():
        for scene, kw in SCENES.items():
            for policy in ("random", "bang-bang", "yank"):
                env = gym.make("ClothDrag-v0", **kw, **fast)
                out[f"{setting} | {scene} | single env, {policy}"] = _single(env, policy, (env.unwrapped.target,))
        envs = gym.make_vec("ClothDrag-v0", 16, vectorization_mode="vector_entry_point", **fast)
        out[f"{setting} | default | native vector env, 16 envs, random (autoresets)"] = _vector(envs, 16, 1, 0)
    # ClothDrag-v1 scene variations: per-cloth material and spheres in one batch, targets generated
    # by the batched solver (in a fresh cache directory, so each version makes its own).
    envs = gym.make_vec("ClothDrag-v1", 8, vectorization_mode="vector_entry_point", variations="train",
                        num_variations=8)
    out["defaults | ClothDrag-v1, 8 training variations | native vector env, 8 envs, random"] = _vector(
        envs, 8, 2, 1, (envs.unwrapped.variations.target,))
    # ClothDrag-v2 at its own defaults (fast physics, cover objective): the single env, the native
    # vector env with autoresets, and its training variations (only settled, no rollout).
    out["v2 defaults | ClothDrag-v2 | single env, random"] = _single(gym.make("ClothDrag-v2"), "random")
    for label, kw, n in (("nominal scene", {}, 16), ("8 training variations", dict(variations="train", num_variations=8), 8)):
        envs = gym.make_vec("ClothDrag-v2", n, vectorization_mode="vector_entry_point", **kw)
        out[f"v2 defaults | ClothDrag-v2, {label} | native vector env, {n} envs, random"] = _vector(envs, n, 3, 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", metavar="REV", help="git revision to compare with")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # worker mode
    ap.add_argument("--md", metavar="PATH")
    a = ap.parse_args()
    if a.json:
        print(json.dumps(digests()))
        return
    from cloth_env.bench.report import Run

    run = Run("docs/examples/same_bits.py", sys.argv[1:], command="python docs/examples/same_bits.py "
              + " ".join(sys.argv[1:]))
    variations = tempfile.mkdtemp(prefix="same_bits_variations_")
    os.environ["CLOTH_ENV_CACHE"] = variations
    try:
        here = digests()
    finally:
        shutil.rmtree(variations, ignore_errors=True)
    there = None
    if a.against:
        tree = tempfile.mkdtemp(prefix="same_bits_")
        cache = tempfile.mkdtemp(prefix="same_bits_numba_")
        variations = tempfile.mkdtemp(prefix="same_bits_variations_")
        try:
            subprocess.run(["git", "worktree", "add", "--detach", "-q", tree, a.against], check=True)
            env = dict(os.environ, PYTHONPATH=tree, NUMBA_CACHE_DIR=cache, CLOTH_ENV_CACHE=variations)
            r = subprocess.run([sys.executable, os.path.abspath(__file__), "--json"], cwd=tree, env=env,
                               capture_output=True, text=True, check=True)
            there = json.loads(r.stdout.strip().splitlines()[-1])
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", tree], check=False)
            shutil.rmtree(tree, ignore_errors=True)
            shutil.rmtree(cache, ignore_errors=True)
            shutil.rmtree(variations, ignore_errors=True)
    lines = [f"{STEPS} steps per run (autoresets included), SHA-256 of every observation, "
             "reward and info value (first 16 hex digits).", "",
             "| setting | scene | run | this checkout | " + (f"{a.against} | same? |" if there else ""),
             "|---|---|---|---|" + ("---|---|" if there else "")]
    for key, d in here.items():
        row = f"| {key} | `{d}` |"
        if there:
            row += f" `{there.get(key, '—')}` | {'yes' if there.get(key) == d else '**no**'} |"
        lines.append(row)
    if there:
        same = sum(there.get(k) == d for k, d in here.items())
        lines += ["", f"{same} of {len(here)} runs are bit for bit the same."]
    body = "\n".join(lines)
    print(body)
    run.write(a.md, body)


if __name__ == "__main__":
    main()
