"""Scene variations of ClothDrag: a seeded family of scenes with disjoint train and test sets.

In the spirit of SoftGym's cached variations: each set is drawn once from its own seed stream,
simulated in one batch (every candidate scene's settling and scripted drape through the batched
solver with per-cloth :class:`~cloth_env.sim.ClothParams`), filtered for physical validity and
cached on disk. A variation is a set of :class:`~cloth_env.envs.task.TaskConfig` overrides
(sphere, material, friction, pin height, wind) plus its cached settled start and target drape.

    from cloth_env.envs.variations import load_variations
    train = load_variations(cfg, "train")   # 500 scenes; cold: generated and cached, warm: loaded

A scene is *valid* (kept) when, with the scene-aware scripted plan, no spring tears while the cloth
settles or during the plan, the state stays finite, the target drape's largest spring strain is
below ``MAX_TARGET_STRAIN`` (10 %), the cloth covers at least ``MIN_COVERAGE`` of the sphere's
cap, and the plan reaches the target from perturbed starts too (each of ``ROBUST_RUNS`` runs
with the env's start noise scores ≥ ``MIN_ROBUST_SCORE`` against it). Candidates are drawn in order from the split's seed stream and the first ``n`` valid ones
kept, so a set is a deterministic function of the space, the base configuration and the code.

The cache lives in ``$CLOTH_ENV_CACHE`` or else ``$XDG_CACHE_HOME/cloth-env`` (``~/.cache``). Its
key hashes everything the arrays depend on: the base configuration, the space, the split, its
size and seed, the substeps, the source of the simulator and task code, and the NumPy/Numba
versions. A file with another key, a failed checksum or an unreadable file is rebuilt (with a
warning), never used. :func:`prune_cache` (``python -m cloth_env.cache --prune``) deletes the
files this code can never use again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from ..sim import Control, ClothParams, Plane, Sphere, stable_substeps
from ..sim import _validate as check
from ..sim.state import ClothState
from . import objectives, task
from .task import TaskConfig

SPLITS = {"train": 0, "test": 1, "validation": 2}  # split → spawn key of its seed stream (disjoint streams)
DEFAULT_SIZES = {"train": 500, "test": 100, "validation": 100}
SEED = 20261214
MAX_TARGET_STRAIN = 0.10
MIN_COVERAGE = 0.25
ROBUST_RUNS = 2  # perturbed starts per candidate (the env's start noise, a fixed seed)
MIN_ROBUST_SCORE = 0.9  # drape score of each perturbed run against the target
CACHE_FORMAT = 1
_MATERIAL = ("mass", "stiffness_scale", "damping_scale", "sphere_friction", "ground_friction",
             "pin_height")


def _pair(name, v, low=-math.inf, high=math.inf):
    a = check.vector(name, v, size=2)
    lo, hi = float(a[0]), float(a[1])
    if not (low <= lo <= hi <= high):
        raise ValueError(f"{name} must be a range (low, high) with {low} <= low <= high <= {high}, got {v!r}")
    return (lo, hi)


@dataclass(frozen=True)
class VariationSpace:
    """Ranges of the scene parameters (uniform unless noted; offsets are relative to the base
    configuration's value, so the space follows a user's base scene).

    | field             | range (default)      | unit | meaning                                         |
    |-------------------|----------------------|------|-------------------------------------------------|
    | ``sphere_dx``     | (-0.05, 0.05)        | m    | sphere centre x offset                          |
    | ``sphere_dy``     | (-0.05, 0.05)        | m    | sphere centre y offset                          |
    | ``sphere_radius`` | (0.09, 0.13)         | m    | radius; the sphere rests on the ground (z = r)  |
    | ``mass_scale``    | (0.85, 1.2)          | —    | × base cloth mass                               |
    | ``stiffness_scale`` | (0.75, 1.333), log-uniform per family | — | × base k of each spring family |
    | ``damping_scale`` | (0.75, 1.333), log-uniform per family | — | × base ν of each spring family    |
    | ``sphere_friction`` | (0.4, 1.0)         | —    | Coulomb μ of the sphere                         |
    | ``ground_friction`` | (0.4, 1.0)         | —    | Coulomb μ of the ground                         |
    | ``pin_dz``        | (-0.01, 0.02)        | m    | pin (and handle) height offset                  |
    | ``wind``          | None                 | N/m² | None: no wind; a value w: mean force density    |
    |                   |                      |      | uniform in [-w, w] along x and y                |

    The pin range stays within 1–2 cm of the cloth height: a lower pin starts the flat cloth
    inside the ground, a higher one drops it, and both tear it while it settles. Substeps come
    from the stiffest corner of the space (241 per 0.05 s step for the v1 base, against 185 for
    its nominal scene), so the material ranges set the cost of the whole set.
    """

    sphere_dx: tuple = (-0.05, 0.05)
    sphere_dy: tuple = (-0.05, 0.05)
    sphere_radius: tuple = (0.09, 0.13)
    mass_scale: tuple = (0.85, 1.2)
    stiffness_scale: tuple = (0.75, 1.333)
    damping_scale: tuple = (0.75, 1.333)
    sphere_friction: tuple = (0.4, 1.0)
    ground_friction: tuple = (0.4, 1.0)
    pin_dz: tuple = (-0.01, 0.02)
    wind: float | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        for name in ("sphere_dx", "sphere_dy", "pin_dz"):
            set_(name, _pair(name, getattr(self, name), -1.0, 1.0))
        set_("sphere_radius", _pair("sphere_radius", self.sphere_radius, 1e-3, 1.0))
        for name in ("mass_scale", "stiffness_scale", "damping_scale"):
            set_(name, _pair(name, getattr(self, name), 1e-3, 1e3))
        for name in ("sphere_friction", "ground_friction"):
            set_(name, _pair(name, getattr(self, name), 0.0, 100.0))
        set_("wind", check.non_negative("wind", self.wind, none=True))

    def corner(self, base: TaskConfig) -> ClothParams:
        """The stiffest cloth of the space (largest k, smallest mass, largest ν): substeps come
        from it, so every variation of a set runs at one step size, in the single and the
        vector env alike."""
        return ClothParams(stiffness_scale=np.full(3, self.stiffness_scale[1]),
                           damping_scale=np.full(3, self.damping_scale[1]),
                           mass_scale=self.mass_scale[0])

    def sample(self, rng: np.random.Generator, base: TaskConfig, n: int) -> dict[str, np.ndarray]:
        """``n`` candidate scenes as arrays (one row each), drawn in a fixed order from ``rng``."""
        u = lambda r, shape=(n,): rng.uniform(r[0], r[1], shape)  # noqa: E731
        logu = lambda r: np.exp(rng.uniform(math.log(r[0]), math.log(r[1]), (n, 3)))  # noqa: E731
        radius = u(self.sphere_radius)
        c = np.asarray(base.sphere_center)
        out = {
            "sphere_center": np.stack([c[0] + u(self.sphere_dx), c[1] + u(self.sphere_dy), radius], 1),
            "sphere_radius": radius,
            "mass_scale": u(self.mass_scale),
            "stiffness_scale": logu(self.stiffness_scale),
            "damping_scale": logu(self.damping_scale),
            "sphere_friction": u(self.sphere_friction),
            "ground_friction": u(self.ground_friction),
            "pin_height": base.pin_height + u(self.pin_dz),
            "wind": np.zeros((n, 3)),
        }
        if self.wind is not None:
            out["wind"][:, :2] = rng.uniform(-self.wind, self.wind, (n, 2))
        return out


class Variations:
    """One split's scenes: parameters, settled starts and target drapes (read-only arrays).

    Attributes (``n`` scenes, ``N`` particles): ``sphere_center`` (n, 3), ``sphere_radius``
    (n,), ``mass_scale`` (n,), ``stiffness_scale`` / ``damping_scale`` (n, 3),
    ``sphere_friction`` / ``ground_friction`` / ``pin_height`` (n,), ``wind`` (n, 3),
    ``settled_x`` / ``settled_v`` (n, N, 3), ``settled_alive`` (n, S), ``target`` (n, N, 3),
    ``target_strain`` / ``target_coverage`` / ``target_robustness`` (n,), ``candidate`` (n,) index in the seed stream;
    ``substeps`` (one step size for the whole set), ``split``, ``space``, ``base``.
    """

    def __init__(self, base: TaskConfig, space: VariationSpace, split: str, arrays: dict,
                 substeps: int, generation_time: float | None = None,
                 load_time: float | None = None) -> None:
        self.base, self.space, self.split, self.substeps = base, space, split, int(substeps)
        self.arrays = arrays
        for k, v in arrays.items():
            v = np.asarray(v)
            v.setflags(write=False)
            setattr(self, k, v)
        self.generation_time, self.load_time = generation_time, load_time

    def __len__(self) -> int:
        return int(self.sphere_radius.shape[0])

    def index(self, i) -> int:
        return check.integer("variation", i, 0, len(self) - 1)

    def name(self, i: int) -> str:
        return f"{self.split}/{self.index(i):04d}"

    def config(self, i: int) -> TaskConfig:
        """The variation's scene as a full TaskConfig (for the scripted plan and for reference)."""
        i = self.index(i)
        b = self.base
        wind = None if self.space.wind is None else tuple(float(a) for a in self.wind[i])
        return dataclasses.replace(
            b, sphere_center=tuple(float(a) for a in self.sphere_center[i]),
            sphere_radius=float(self.sphere_radius[i]), mass=b.mass * float(self.mass_scale[i]),
            stiffness=tuple(float(k) for k in np.asarray(b.stiffness) * self.stiffness_scale[i]),
            damping=tuple(float(k) for k in np.asarray(b.damping) * self.damping_scale[i]),
            friction=float(self.sphere_friction[i]), ground_friction=float(self.ground_friction[i]),
            pin_height=float(self.pin_height[i]), wind=wind, substeps=self.substeps)

    def cloth_params(self, idx) -> ClothParams:
        """Per-cloth solver parameters of variations ``idx`` (sequence of indices)."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        return ClothParams(stiffness_scale=self.stiffness_scale[idx], damping_scale=self.damping_scale[idx],
                           mass_scale=self.mass_scale[idx],
                           colliders=[_colliders(self.base, self.sphere_center[i], self.sphere_radius[i],
                                                 self.sphere_friction[i], self.ground_friction[i])
                                      for i in idx])

    def settled(self, idx) -> ClothState:
        """Settled start cloths of variations ``idx`` (copies): a batch for a sequence of indices,
        one cloth (no batch axis) for an int."""
        idx = np.asarray(idx, dtype=np.int64)
        return ClothState(x=self.settled_x[idx].copy(), v=self.settled_v[idx].copy(),
                          alive=self.settled_alive[idx].copy(), t=np.zeros(idx.shape))

    def material(self, idx) -> np.ndarray:
        """Material observation rows (len(idx), 10): mass (kg), stiffness scales (3), damping
        scales (3), sphere μ, ground μ, pin height (m)."""
        idx = np.asarray(idx, dtype=np.int64)
        return np.concatenate([(self.base.mass * self.mass_scale[idx])[..., None],
                               self.stiffness_scale[idx], self.damping_scale[idx],
                               self.sphere_friction[idx][..., None], self.ground_friction[idx][..., None],
                               self.pin_height[idx][..., None]], axis=-1)

    def material_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        s, b = self.space, self.base
        lo = [b.mass * s.mass_scale[0], *[s.stiffness_scale[0]] * 3, *[s.damping_scale[0]] * 3,
              s.sphere_friction[0], s.ground_friction[0], b.pin_height + s.pin_dz[0]]
        hi = [b.mass * s.mass_scale[1], *[s.stiffness_scale[1]] * 3, *[s.damping_scale[1]] * 3,
              s.sphere_friction[1], s.ground_friction[1], b.pin_height + s.pin_dz[1]]
        return np.array(lo), np.array(hi)

    def sphere_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the sphere observation (centre x, y, z, radius)."""
        s, c = self.space, np.asarray(self.base.sphere_center)
        r0, r1 = s.sphere_radius
        return (np.array([c[0] + s.sphere_dx[0], c[1] + s.sphere_dy[0], r0, r0]),
                np.array([c[0] + s.sphere_dx[1], c[1] + s.sphere_dy[1], r1, r1]))


def _colliders(base: TaskConfig, center, radius, sphere_mu, ground_mu) -> tuple:
    cols = (Plane((0.0, 0.0, 1.0), 0.0, float(ground_mu)),
            Sphere(tuple(float(a) for a in center), float(radius), float(sphere_mu)))
    return cols[:2 if base.sphere else 1]


def physics_base(base: TaskConfig, space: VariationSpace) -> TaskConfig:
    """The configuration whose compiled scene every variation shares: with wind in the space, the
    scene needs the wind feature (each cloth's mean wind then comes in the control)."""
    if space.wind is not None and base.wind is None:
        return dataclasses.replace(base, wind=(0.0, 0.0, 0.0))
    return base


class _Progress:
    """A tqdm bar on stderr when tqdm is installed, else a line every 10 %: a cold set takes minutes."""

    def __init__(self, total: int, desc: str, enabled: bool) -> None:
        self.total, self.desc, self.done, self.bar = total, desc, 0, None
        self.enabled = enabled
        if enabled:
            try:
                from tqdm.auto import tqdm
                self.bar = tqdm(total=total, desc=desc, unit="step", leave=False)
            except ImportError:
                print(f"{desc}: 0/{total} control steps", file=sys.stderr, flush=True)

    def update(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update()
        elif self.enabled and self.done % max(1, self.total // 10) == 0:
            print(f"{self.desc}: {self.done}/{self.total} control steps", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def simulate(base: TaskConfig, space: VariationSpace, cand: dict, substeps: int,
             progress: str | None = None) -> dict:
    """Settle every candidate and run its scripted plan from the nominal start and from
    ``ROBUST_RUNS`` starts with the env's start noise, all in one batch. Returns the arrays of
    :class:`Variations` for every candidate, plus ``valid`` (bool) and ``torn`` (int).

    The target is the nominal run's final cloth. The noisy runs make *reachable* mean reachable
    from the episodes' start distribution: a drape that the plan only hits from one exact start
    (the cloth tips to either side of the sphere) is rejected."""
    if not objectives.of(base).needs_target:  # a geometric score: no rollout but the settling
        return settle(base, space, cand, substeps, progress)
    b = cand["sphere_radius"].shape[0]
    r = 1 + ROBUST_RUNS
    phys = physics_base(base, space)
    scene = task.build_scene(phys)
    model = scene.model
    proto = Variations(base, space, "candidates", {k: v for k, v in cand.items()}, substeps)
    rows = np.tile(np.arange(b), r)  # run j of candidate i is batch row j·b + i
    # The set's substeps come from base.substep_bound, so the stability check uses it too; the
    # plan's rollouts run in float64 whatever the env's kernel precision (the cache key has no dtype).
    solver = task.make_solver(base, scene, batch=b * r, params=proto.cloth_params(rows), substeps=substeps,
                              dtype="float64")
    state = solver.make_state()
    state.x[:, :, 2] += (cand["pin_height"] - base.pin_height)[rows, None]  # pin height moves the cloth
    wind = cand["wind"][rows] if scene.wind is not None else None
    torn = np.zeros(b * r, dtype=np.int64)
    finite = np.ones(b * r, dtype=bool)
    bar = _Progress(task.SETTLE_STEPS + task.OFFSET_STEPS + base.reference_steps,
                    progress or "", progress is not None)
    for _ in range(task.SETTLE_STEPS):
        bar.update()
        info = solver.step(state, control=Control(handle_velocity=np.zeros((b * r, 3)), wind=wind))
        torn += info.torn
        finite &= info.finite
    settled = ClothState(x=state.x[:b].copy(), v=state.v[:b].copy(), alive=state.alive[:b].copy(),
                         t=np.zeros(b))
    noise_rng = np.random.default_rng(SEED)
    n = model.n_particles
    offset = noise_rng.uniform(-base.start_offset, base.start_offset, (b * r, 3))
    noise = noise_rng.normal(0.0, base.start_velocity_noise, (b * r, n, 3))
    offset[:b] = 0.0
    noise[:b] = 0.0
    state = task.start_state(base, solver, offset, noise, state)
    for _ in range(task.OFFSET_STEPS):
        bar.update()
    h = model.handle
    wps = np.stack([task.scripted_waypoints(proto.config(i)) for i in range(b)])[rows]
    index = np.zeros(b * r, dtype=np.int64)
    for _ in range(base.reference_steps):
        a, index = task.scripted_action(state.x[:, h], index, wps, base.scripted_speed, base)
        vel = task.action_to_velocity(a, state.x[:, h], base)
        info = solver.step(state, control=Control(handle_velocity=vel, wind=wind))
        torn += info.torn
        finite &= info.finite
        bar.update()
    bar.close()
    finite = finite.reshape(r, b).all(axis=0)
    torn = torn.reshape(r, b).sum(axis=0)
    xs = np.where(finite[None, :, None, None], state.x.reshape(r, b, n, 3), 0.0)
    x = xs[0]
    alive = state.alive[:b]
    strain = task.max_strain(x, alive, model.springs, model.rest_length)
    coverage = task.sphere_coverage(x, cand["sphere_center"], cand["sphere_radius"],
                                    0.75 * base.size / (base.cols - 1), objectives.cap_directions())
    robust = objectives.drape_score(task.mean_distance(xs[1:], x[None]), base).min(axis=0)
    valid = (finite & (torn == 0) & (strain < MAX_TARGET_STRAIN) & (coverage >= MIN_COVERAGE)
             & (robust >= MIN_ROBUST_SCORE))
    return {**cand, "settled_x": settled.x, "settled_v": settled.v, "settled_alive": settled.alive,
            "target": x, "target_strain": strain, "target_coverage": coverage,
            "target_robustness": robust, "valid": valid,
            "torn": torn}


def settle(base: TaskConfig, space: VariationSpace, cand: dict, substeps: int,
           progress: str | None = None) -> dict:
    """Settle every candidate (``task.SETTLE_STEPS`` control steps, one batch): the variations of
    an objective that needs no target drape (``objective="cover"``). Valid by construction: the
    space keeps every scene physically sound (the pin within 1–2 cm of the cloth height), and a
    scene is kept only if its cloth settled finite and untorn."""
    b = cand["sphere_radius"].shape[0]
    scene = task.build_scene(physics_base(base, space))
    proto = Variations(base, space, "candidates", dict(cand), substeps)
    # The set's substeps come from the stiffest corner of the space, whose stability bound is below
    # every scene's (the largest eigenvalue grows with each family's stiffness and with 1/mass), so
    # no cloth needs its own bound checked here: Gershgorin bookkeeping with allow_unstable skips
    # 500 dense eigenproblems (≈ 20 s) and changes nothing simulated (the substeps are given).
    solver = task.make_solver(base, scene, batch=b, params=proto.cloth_params(np.arange(b)), substeps=substeps,
                              bound="gershgorin", allow_unstable=True)
    state = solver.make_state()
    state.x[:, :, 2] += (cand["pin_height"] - base.pin_height)[:, None]  # pin height moves the cloth
    wind = cand["wind"] if scene.wind is not None else None
    torn = np.zeros(b, dtype=np.int64)
    finite = np.ones(b, dtype=bool)
    bar = _Progress(task.SETTLE_STEPS, progress or "", progress is not None)
    for _ in range(task.SETTLE_STEPS):
        info = solver.step(state, control=Control(handle_velocity=np.zeros((b, 3)), wind=wind))
        torn += info.torn
        finite &= info.finite
        bar.update()
    bar.close()
    return {**cand, "settled_x": state.x.copy(), "settled_v": state.v.copy(),
            "settled_alive": state.alive.copy(), "valid": finite & (torn == 0), "torn": torn}


def generate(base: TaskConfig, space: VariationSpace, split: str, n: int, seed: int = SEED,
             substeps: int | None = None, progress: bool = True) -> Variations:
    """Draw candidates from the split's seed stream in chunks, simulate them in batch, keep the
    first ``n`` valid ones (in stream order). ``progress``: report on stderr (minutes when cold)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(SPLITS[split],)))
    if substeps is None:
        substeps = set_substeps(base, space)
    kept: dict[str, list] = {}
    count, drawn = 0, 0
    # Valid by construction (objective "cover"): draw just enough; else a quarter more than needed.
    chunk = objectives.of(base).first_chunk(n)
    while count < n:
        cand = space.sample(rng, base, chunk)
        desc = f"cloth-env: {split} variations, {count}/{n} kept, simulating {chunk} candidates"
        if progress:
            print(f"{desc} (first use; cached in {cache_dir()} afterwards)", file=sys.stderr, flush=True)
        out = simulate(base, space, cand, substeps, desc if progress else None)
        ok = np.flatnonzero(out.pop("valid"))[: n - count]
        out.pop("torn")
        out["candidate"] = drawn + np.arange(chunk)
        for k, v in out.items():
            kept.setdefault(k, []).append(np.asarray(v)[ok])
        count += ok.size
        drawn += chunk
        if drawn > 20 * n + 64:
            raise ValueError(f"the variation space yields too few valid scenes ({count} of {drawn} "
                             f"candidates): narrow its ranges")
        chunk = max(16, int((n - count) * 1.5))
    arrays = {k: np.concatenate(v) for k, v in kept.items()}
    arrays["acceptance"] = np.array(count / drawn if drawn else 1.0)
    return Variations(base, space, split, arrays, substeps, generation_time=time.perf_counter() - t0)


def set_substeps(base: TaskConfig, space: VariationSpace) -> int:
    """Substeps of a variation set: the base's forced value, else the stiffest cloth's bound."""
    if base.substeps is not None:
        return base.substeps
    scene = task.build_scene(physics_base(base, space))
    return stable_substeps(scene, base.dt, space.corner(base), base.integrator, base.substep_safety,
                           base.substep_bound)


# -- disk cache ------------------------------------------------------------------------------------
def cache_dir() -> Path:
    d = os.environ.get("CLOTH_ENV_CACHE")
    if d:
        return Path(d)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cloth-env"


def _source_hash() -> str:
    """Hash of the code the cached arrays come from: the simulator and the task, with the task's
    compiled metrics (coverage and strain decide which candidates are kept)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    task = [root / "envs" / f for f in ("task.py", "objectives.py", "_task_kernels.py")]
    for p in sorted([*(root / "sim").rglob("*.py"), *task, Path(__file__).resolve()]):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def cache_key(base: TaskConfig, space: VariationSpace, split: str, n: int, seed: int,
              substeps: int) -> str:
    # The plan's rollouts run in float64 whatever the env's kernel precision (``dtype``); the
    # cover objective's settling runs at the env's own precision, so its key has the dtype.
    base_dict = {k: v for k, v in base.to_dict().items() if k != "dtype" or objectives.of(base).keys_dtype}
    spec = {"base": base_dict, "space": dataclasses.asdict(space),
            "split": split, "n": n, "seed": seed, "substeps": substeps,
            "max_target_strain": MAX_TARGET_STRAIN, "min_coverage": MIN_COVERAGE,
            "robust_runs": ROBUST_RUNS, "min_robust_score": MIN_ROBUST_SCORE, **_made_by()}
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=list).encode()).hexdigest()


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def cache_path(base: TaskConfig, space: VariationSpace, split: str, n: int, seed: int = SEED) -> Path:
    key = cache_key(base, space, split, n, seed, set_substeps(base, space))
    return cache_dir() / f"variations-{split}-{n}-{key[:20]}.npz"


def _read(path: Path, key: str) -> dict | None:
    """The arrays of a cache file, or None (with a warning) if it is stale or corrupt."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["__meta__"]))
            arrays = {k: f[k] for k in f.files if k != "__meta__"}
    except Exception as e:  # noqa: BLE001 (any unreadable file is rebuilt)
        warnings.warn(f"cloth-env: unreadable variation cache {path} ({type(e).__name__}: {e}); rebuilding",
                      stacklevel=3)
        return None
    if meta.get("key") != key:
        warnings.warn(f"cloth-env: stale variation cache {path} (its key does not match); rebuilding",
                      stacklevel=3)
        return None
    if meta.get("checksum") != _checksum(arrays):
        warnings.warn(f"cloth-env: corrupt variation cache {path} (checksum mismatch); rebuilding",
                      stacklevel=3)
        return None
    return arrays


def _write(path: Path, key: str, arrays: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = json.dumps({"key": key, "checksum": _checksum(arrays), "made_by": _made_by()})
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, __meta__=np.array(meta), **arrays)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the whole new one
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _made_by() -> dict:
    """What a cache file's arrays were made by, apart from the scene: the part of the key that
    no later configuration can bring back once it changes (see :func:`prune_cache`)."""
    return {"format": CACHE_FORMAT, "source": _source_hash(), "numpy": np.__version__,
            "numba": numba.__version__}


def prune_cache(dry_run: bool = False) -> list[Path]:
    """Delete the cache files this code can never use again; return their paths.

    A file is kept only if it is readable, passes its checksum, and was written by this code
    with these NumPy/Numba versions (its ``made_by`` stamp). A different stamp means its key
    can no longer match: the key hashes the same stamp. Files of other scenes or settings made
    by this code are kept, as are unrelated files; leftover ``*.tmp`` files of an interrupted
    write go too once they are an hour old. ``dry_run=True`` only lists them.

        python -m cloth_env.cache --prune [--dry-run]
    """
    dry_run = check.boolean("dry_run", dry_run)
    d = cache_dir()
    if not d.is_dir():
        return []
    now, stale = _made_by(), []
    for path in sorted(d.glob("variations-*.npz*")):
        if path.suffix == ".tmp":
            if time.time() - path.stat().st_mtime > 3600:  # a younger one may be a write under way
                stale.append(path)
            continue
        if path.suffix != ".npz":
            continue
        try:
            with np.load(path, allow_pickle=False) as f:
                meta = json.loads(str(f["__meta__"]))
                ok = (meta.get("made_by") == now
                      and meta.get("checksum") == _checksum({k: f[k] for k in f.files if k != "__meta__"}))
        except Exception:  # noqa: BLE001 (unreadable: never usable)
            ok = False
        if not ok:
            stale.append(path)
    if not dry_run:
        for path in stale:
            path.unlink(missing_ok=True)
    return stale


def draw(variations: Variations | None, rng: np.random.Generator, options: dict) -> tuple[int | None, dict]:
    """This reset's scene: ``options["variation"]`` (checked) or a draw from ``rng`` (before any
    other draw of the reset, in the single and the vector env alike). Returns (index or None
    without variations, the remaining options)."""
    options = dict(options)
    if variations is None:
        if "variation" in options:
            raise ValueError("options['variation'] needs variations='train' or 'test' (got variations=None)")
        return None, options
    n = len(variations)
    if "variation" in options:
        return check.integer("options['variation']", options.pop("variation"), 0, n - 1), options
    return int(rng.integers(n)), options


_MEMO: dict[tuple, Variations] = {}


def load_variations(base: TaskConfig, split: str, n: int | None = None,
                    space: VariationSpace | None = None, seed: int = SEED,
                    cache: bool = True) -> Variations:
    """The ``split`` ("train" or "test") scenes of ``space`` around ``base``: from memory, else
    from the disk cache, else generated (and cached)."""
    check.choice("variations", split, tuple(SPLITS))
    if not isinstance(base, TaskConfig):
        raise TypeError(f"base must be a TaskConfig, got {type(base).__name__}")
    space = VariationSpace() if space is None else space
    if not isinstance(space, VariationSpace):
        raise TypeError(f"variation_space must be a VariationSpace or None, got {type(space).__name__}")
    n = DEFAULT_SIZES[split] if n is None else check.integer("num_variations", n, 1, 100_000)
    seed = check.integer("seed", seed, 0, 2**63 - 1)
    substeps = set_substeps(base, space)
    key = cache_key(base, space, split, n, seed, substeps)
    memo_key = (key, cache)
    if memo_key in _MEMO:
        return _MEMO[memo_key]
    path = cache_dir() / f"variations-{split}-{n}-{key[:20]}.npz"
    arrays = None
    if cache and path.exists():
        t0 = time.perf_counter()
        arrays = _read(path, key)
        if arrays is not None:
            v = Variations(base, space, split, arrays, substeps, load_time=time.perf_counter() - t0)
    if arrays is None:
        v = generate(base, space, split, n, seed, substeps)
        if cache:
            _write(path, key, v.arrays)
    _MEMO[memo_key] = v
    return v

