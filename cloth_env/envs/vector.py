"""``ClothDragVectorEnv``: ``num_envs`` ClothDrag cloths stepped together in one compiled call.

The batch is one batched :class:`~cloth_env.sim.Solver` (``batch=num_envs``): per control step one
call runs every substep of every cloth (the kernels' ``prange`` loops run over all cloths' springs
and particles at once), and the task (reward, termination, info) is evaluated on the whole batch
by the same array functions of :mod:`cloth_env.envs.task` that the single env uses, under the same
step rules (:mod:`cloth_env.envs._step`: episode counters, scenes, control, termination,
instability). Each sub-env
has its own ``np.random.Generator`` (seed ``s + i``), so for the same seeds and actions a batch
reproduces ``gymnasium.vector.SyncVectorEnv`` over :class:`~cloth_env.envs.cloth_drag.ClothDragEnv`
(tests/envs/test_vector.py).

    envs = gym.make_vec("ClothDrag-v0", num_envs=16, vectorization_mode="vector_entry_point")

Gymnasium semantics: next-step autoreset (``metadata["autoreset_mode"] = NEXT_STEP``, as
``SyncVectorEnv``), truncation at ``max_episode_steps`` (the registration's 150 by default), info
as a dict of arrays with ``_key`` masks, ``reset(options={"reset_mask": mask})`` resets a subset,
``render()`` draws sub-env 0.

An autoresetting sub-env runs its whole start motion (``task.OFFSET_STEPS`` control steps) inside
the same batched call as the other sub-envs' step (``Solver.step(steps=...)``), so a reset costs
physics but no extra call; only solvers without per-cloth steps (other integrators) fall back to
separate reset solvers.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._versions import MAX_EPISODE_STEPS
from ..sim import Control
from ..sim import _validate as check
from ..sim.state import ClothState
from . import _build as build
from . import _step, task
from ._build import copy_obs
from .options import EnvOptions, checked_pair, split_kwargs
from .task import TaskConfig
from .variations import draw

def assign_rows(dst, src, rows) -> None:
    """``dst[rows] = src[rows]`` for an array or a dict of arrays (``image_state``)."""
    if isinstance(dst, dict):
        for k in dst:
            dst[k][rows] = src[k][rows]
    else:
        dst[rows] = src[rows]


class ClothDragVectorEnv(VectorEnv):
    """``num_envs`` independent ClothDrag sub-envs, simulated as one batch.

    Args:
        num_envs: number of sub-envs (cloths), >= 1.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (of sub-env 0).
        max_episode_steps: truncation length; ``None`` takes every id's registered 150 steps.
        **kwargs: as :class:`~cloth_env.envs.cloth_drag.ClothDragEnv`: every field of
            :class:`~cloth_env.envs.task.TaskConfig` and of :class:`~cloth_env.envs.options.EnvOptions`
            (split by :func:`~cloth_env.envs.options.split_kwargs`), the same for every sub-env;
            with variations each sub-env draws its own scenes.

    Built from the same ``(TaskConfig, EnvOptions)`` by the same functions as the single env
    (:mod:`cloth_env.envs._build`); :meth:`from_config` takes the two objects.
    """

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, *,
                 max_episode_steps: int | None = None, **kwargs) -> None:
        num_envs, max_episode_steps = self._check_batch(num_envs, max_episode_steps)
        build.check_render_mode(render_mode)
        # Every keyword is checked here, before any variation is loaded or cloth simulated.
        cfg, options = split_kwargs(kwargs)
        self._setup(num_envs, cfg, options, render_mode, max_episode_steps)

    @classmethod
    def from_config(cls, num_envs: int = 1, cfg: TaskConfig | None = None, options: EnvOptions | None = None,
                    render_mode: str | None = None, max_episode_steps: int | None = None) -> "ClothDragVectorEnv":
        """The vector env of a :class:`~cloth_env.envs.task.TaskConfig` and an
        :class:`~cloth_env.envs.options.EnvOptions` (None: their defaults)."""
        num_envs, max_episode_steps = cls._check_batch(num_envs, max_episode_steps)
        build.check_render_mode(render_mode)
        cfg, options = checked_pair(cfg, options)
        envs = cls.__new__(cls)
        envs._setup(num_envs, cfg, options, render_mode, max_episode_steps)
        return envs

    @staticmethod
    def _check_batch(num_envs, max_episode_steps) -> tuple[int, int | None]:
        num_envs = check.integer("num_envs", num_envs, 1, 65_536)
        if max_episode_steps is None:
            max_episode_steps = MAX_EPISODE_STEPS  # every id's registered truncation
        return num_envs, (None if max_episode_steps is None
                          else check.integer("max_episode_steps", max_episode_steps, 1))

    def _setup(self, num_envs: int, cfg: TaskConfig, options: EnvOptions, render_mode: str | None,
               max_episode_steps: int | None) -> None:
        self.num_envs = b = num_envs
        self.max_episode_steps = max_episode_steps
        self.cfg, self.options = cfg, options
        o = options
        self.render_mode = render_mode
        self.metadata = {"render_modes": build.RENDER_MODES, "render_fps": build.render_fps(cfg),
                         "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.horizon = o.horizon

        self.variations = var = build.scene_variations(cfg, o)
        self.scene = build.shared_scene(cfg, var)
        self.model = m = self.scene.model
        # each sub-env its own scene (material, colliders) in the same compiled call
        self.solver = build.env_solver(cfg, self.scene, var, batch=b)
        self._scenes = _step.Scenes.new(cfg, build.first_target(cfg, o, var), build.first_wind(cfg, var), b)
        self._observer = build.Observer(cfg, o, m, var)
        self.single_observation_space = self._observer.space
        self.single_action_space = build.action_space()
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)

        self._handle_mask, self._free, self._directions = build.task_arrays(cfg, m)
        self._centers, self._radii = np.zeros((b, 3)), np.zeros(b)  # contiguous copies of the spheres
        self._metric_fn = task.BatchMetrics(cfg, m.springs, m.rest_length, self._handle_mask, self._directions)
        # batch size → solver of the reset motion (only without per-cloth steps: non-grid paths)
        self._reset_solvers: dict[int, Any] = {}
        self._ones = np.ones(b, dtype=np.int64)
        self._plans = build.plans(cfg, o, var)

        self.state = self.solver.make_state()
        settled = build.first_state(cfg, var)
        self._nominal_settled = settled if var is None else None
        for name in ("x", "v", "alive"):  # broadcast the one settled cloth to every sub-env
            getattr(self.state, name)[...] = getattr(settled, name)
        self._rngs: list[np.random.Generator | None] = [None] * b
        self._rng_seeds: list[int | None] = [None] * b
        self._ep = _step.Episodes.new(np.zeros((b, 3)))
        self._autoreset = np.zeros(b, dtype=bool)
        self._needs_reset = True
        self._renderer = build.Renderer(m, render_mode, o.render_size, self.metadata["render_fps"])
        self._obs = self.observe()
        self._metrics = self.evaluate(np.zeros(b, dtype=np.int64))

    # -- Gymnasium vector API -----------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-env, or those of ``options["reset_mask"]`` (bool array (num_envs,)).

        ``seed``: None (keep each sub-env's generator; a fresh random one the first time), an int
        ``s`` (sub-env ``i`` gets ``s + i``) or a list of ``num_envs`` ints/None. Other options
        (``handle_offset``, ``velocity_noise``) apply to every reset sub-env."""
        b = self.num_envs
        seeds = self._seed_list(seed)
        options = check.mapping("options", options, "a dict with keys among "
                                f"{['reset_mask', 'variation', *task.RESET_OPTIONS]}", none=True) or {}
        mask = options.pop("reset_mask", None)
        if options:  # check them (on a scratch generator) before any sub-env is reseeded
            scratch = np.random.default_rng(0)
            task.start_noise(scratch, self.cfg, draw(self.variations, scratch, options)[1])
        if mask is None:
            rows = np.arange(b)
        else:
            expect = f"a bool array of shape ({b},) with at least one True"
            mask = check.bool_array("options['reset_mask']", mask, (b,), expect)
            if not mask.any():
                raise ValueError(f"options['reset_mask'] must be {expect}, got {mask!r}")
            rows = np.flatnonzero(mask)
        for i in rows:
            if seeds[i] is not None:
                self._rngs[i], self._rng_seeds[i] = seeding.np_random(seeds[i])
        self._restart(rows, self._start(rows, options))
        metrics, obs = self.evaluate(np.zeros(b, dtype=np.int64)), self.observe()
        for k, v in metrics.items():
            self._metrics[k][rows] = v[rows]
        assign_rows(self._obs, obs, rows)
        self._needs_reset = False
        if mask is None:
            self._autoreset[:] = False
        else:
            self._autoreset[rows] = False
        info = self._info(self._metrics, np.zeros(b, dtype=np.int64), np.zeros(b, dtype=bool), rows)
        if self.render_mode == "human":
            self.render()
        return copy_obs(self._obs), info

    def step(self, actions):
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        b, cfg, ep = self.num_envs, self.cfg, self._ep
        a = check.array("actions", actions, (b, 3), finite=True,
                        expect=f"a finite real array of shape ({b}, 3) (clipped to [-1, 1])")
        resetting = self._autoreset.copy()
        stepping = ~resetting
        rows = np.flatnonzero(resetting)
        idx = offset = steps = None
        if rows.size:  # autoreset: the start motion runs in this batch step (all of it if it can)
            idx, offset, steps = self._begin_autoreset(rows)
        if self._scenes.wind is not None and cfg.gust_std > 0:
            for i in np.flatnonzero(stepping):  # each sub-env draws from its own generator
                ep.gust[i] = task.gust_step(ep.gust[i], self._rngs[i].standard_normal(3), cfg)
        # (reset rows too: their action and wind are replaced by the start motion's below)
        control = _step.control(self.options, cfg, a, self.state.x[:, self.model.handle], ep,
                                None if self._plans is None else self._plans[self._scenes.variation],
                                self._scenes.wind)
        if rows.size:
            control.handle_velocity[rows] = task.offset_velocity(offset, cfg)
            if control.wind is not None:  # the start motion's wind: the scene's mean
                control.wind[rows] = self.scene.wind.force_density
        info = self.solver.step(self.state, control=control, steps=steps)
        finite = info.finite | resetting
        torn = np.where(stepping & finite, info.torn, 0)
        ep.steps[stepping] += 1
        ep.torn_total += torn
        if rows.size:  # (the rest of the start motion, without per-cloth steps), then the new episodes
            start = None
            if steps is None:
                mid = ClothState(x=self.state.x[rows], v=self.state.v[rows], alive=self.state.alive[rows],
                                 t=np.zeros(rows.size))
                start = self._motion(idx, mid, offset, task.OFFSET_STEPS - 1)
            self._restart(rows, start)
        return self._outcome(stepping, finite, torn)

    def _begin_autoreset(self, rows: np.ndarray):
        """Sub-envs ``rows`` draw their new scene and start noise and take the noisy settled cloth;
        (scenes or None, handle offsets, per-cloth step counts or None without per-cloth steps)."""
        idx, offset, noise = self._draws(rows, {})
        if idx is not None:  # the new scenes' material before the batch step
            self._scenes.apply(self.variations, rows, idx, self.solver)
        self._write(rows, task.start_noisy(self.cfg, self.model, noise, self._settled(idx), rows.size))
        steps = None
        if self.solver.per_cloth_steps:
            steps = self._ones.copy()
            steps[rows] = task.OFFSET_STEPS
        return idx, offset, steps

    def _outcome(self, stepping: np.ndarray, finite: np.ndarray, torn: np.ndarray):
        """The step's return after the physics: metrics, observation, termination, truncation."""
        b, ep = self.num_envs, self._ep
        unstable = ~finite
        live = stepping & finite
        # NaN: the rows that reset start afresh (no progress reward)
        prev = np.where(stepping, _step.prev_potential(self.cfg, self._metrics), np.nan)
        metrics = self.evaluate(torn, prev)
        obs = self.observe()
        if unstable.any():  # unstable rows keep their last finite metrics and obs
            for k, v in metrics.items():
                v[unstable] = self._metrics[k][unstable]
            for k, v in _step.UNSTABLE.items():
                metrics[k][unstable] = v
            assign_rows(obs, self._obs, unstable)
        self._metrics, self._obs = metrics, obs
        terminated = (live & _step.ends(metrics, ep.steps, self.options)) | unstable
        truncated = np.zeros(b, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = stepping & (ep.steps >= self.max_episode_steps)
        rewards = np.where(stepping, metrics["reward"], 0.0)
        self._autoreset = terminated | truncated
        info = self._info(metrics, torn, unstable, np.arange(b))
        if self.render_mode == "human":
            self.render()
        return copy_obs(obs), rewards, terminated, truncated, info

    def render(self):
        """The frame of sub-env 0 (``rgb_array``: an (H, W, 3) uint8 array)."""
        return self.render_env(0)

    def render_env(self, index: int):
        """The frame of sub-env ``index``, in its own scene (as the single env draws it)."""
        i = check.integer("index", index, 0, self.num_envs - 1)
        return self._renderer.draw(self.state.x[i], self.state.alive[i], self.scene_config(i),
                                   getattr(self, "spec", None))

    @property
    def variation(self) -> np.ndarray | None:
        """Each sub-env's scene index in the variation set, (num_envs,) (None without variations),
        as the single env's ``variation``; a copy."""
        return None if self.variations is None else self._scenes.variation.copy()

    def scene_config(self, index: int) -> TaskConfig:
        """Sub-env ``index``'s current scene as a TaskConfig (``cfg`` without variations), as the
        single env's ``scene_config``."""
        i = check.integer("index", index, 0, self.num_envs - 1)
        return build.scene_config(self.cfg, self.variations, int(self._scenes.variation[i]))

    def close_extras(self, **kwargs: Any) -> None:
        if hasattr(self, "_renderer"):  # absent when __init__ rejected its arguments
            self._renderer.close()

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The sub-envs' generators (created with a random seed where none was given yet)."""
        for i, rng in enumerate(self._rngs):
            if rng is None:
                self._rngs[i], self._rng_seeds[i] = seeding.np_random()
        return tuple(self._rngs)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        self.np_random  # noqa: B018 (creates missing generators)
        return tuple(self._rng_seeds)

    # -- helpers ----------------------------------------------------------------------------------
    def _seed_list(self, seed) -> list[int | None]:
        b = self.num_envs
        if seed is None:
            return [None] * b
        expect = f"None, an int >= 0 or a list of {b} ints >= 0/None"
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            return [check.integer("seed", seed, 0) + i for i in range(b)]
        if not isinstance(seed, (list, tuple, np.ndarray)):
            raise check.ArgumentTypeError(f"seed must be {expect}, got {check.describe(seed)}")
        seeds = list(seed)
        if len(seeds) != b:
            raise ValueError(f"seed must be {expect}, got {check.describe(seed)}")
        return [check.integer(f"seed[{i}]", s, 0, none=True) for i, s in enumerate(seeds)]

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], self._rng_seeds[i] = seeding.np_random()
        return self._rngs[i]

    def _draws(self, rows: np.ndarray, options: dict):
        """(variations or None, handle offsets (k, 3), velocity noise (k, N, 3)) of sub-envs
        ``rows``: each draws its scene and noise from its own generator, like the single env."""
        k = rows.size
        var = self.variations
        idx = np.zeros(k, dtype=np.int64)
        offset = np.zeros((k, 3))
        noise = np.zeros((k, self.model.n_particles, 3))
        for j, i in enumerate(rows):
            rng = self._rng(i)
            vi, opts = draw(var, rng, options)
            idx[j] = vi or 0
            offset[j], noise[j] = task.start_noise(rng, self.cfg, opts)
        return (None if var is None else idx), offset, noise

    def _settled(self, idx: np.ndarray | None) -> ClothState:
        """The settled cloths of scenes ``idx``, or the nominal scene's one (kept: no per-reset lookup)."""
        return self._nominal_settled if idx is None else self.variations.settled(idx)

    def _motion(self, idx: np.ndarray | None, state: ClothState, offset: np.ndarray,
                steps: int) -> ClothState:
        """``steps`` control steps of the start motion of ``state`` (k cloths, scenes ``idx``)
        on a batch solver (sizes rounded up to a power of two, so at most ~log2(num_envs) solvers
        exist; the padding rows copy cloth 0 and are discarded); time reset to 0."""
        k = offset.shape[0]
        var = self.variations
        size = min(1 << (k - 1).bit_length(), self.num_envs)
        pad = np.zeros(size, dtype=np.int64)
        pad[:k] = np.arange(k)
        solver = self._reset_solvers.get(size)
        padded = None if idx is None else idx[pad]
        if solver is None:
            solver = self._reset_solvers[size] = task.make_solver(
                self.cfg, self.scene, batch=size,
                params=None if var is None else var.cloth_params(padded),
                substeps=None if var is None else var.substeps)
        elif var is not None:
            solver.set_params(np.arange(size), var.cloth_params(padded))
        st = ClothState(x=state.x[pad], v=state.v[pad], alive=state.alive[pad], t=np.zeros(size))
        vel = np.zeros((size, 3))
        vel[:k] = task.offset_velocity(offset, self.cfg)
        for _ in range(steps):
            solver.step(st, control=Control(handle_velocity=vel))
        return ClothState(x=st.x[:k], v=st.v[:k], alive=st.alive[:k], t=np.zeros(k))

    def _start(self, rows: np.ndarray, options: dict) -> ClothState | None:
        """Start states of sub-envs ``rows``, in the scenes they draw (applied). The whole start
        motion runs on the main solver, the other sub-envs standing still (per-cloth steps; then
        the start state is already in place: None), else on a batch solver (:meth:`_motion`)."""
        idx, offset, noise = self._draws(rows, options)
        if idx is not None:
            self._scenes.apply(self.variations, rows, idx, self.solver)
        noisy = task.start_noisy(self.cfg, self.model, noise, self._settled(idx), rows.size)
        if not self.solver.per_cloth_steps:
            return self._motion(idx, noisy, offset, task.OFFSET_STEPS)
        self._write(rows, noisy)
        steps = np.zeros(self.num_envs, dtype=np.int64)
        steps[rows] = task.OFFSET_STEPS
        velocity = np.zeros((self.num_envs, 3))
        velocity[rows] = task.offset_velocity(offset, self.cfg)
        wind = None
        if self._scenes.wind is not None:  # the start motion's wind: the scene's mean
            wind = np.repeat(np.asarray(self.scene.wind.force_density, dtype=np.float64)[None], self.num_envs, 0)
        self.solver.step(self.state, control=Control(handle_velocity=velocity, wind=wind), steps=steps)
        return None

    def _write(self, rows: np.ndarray, start: ClothState) -> None:
        for name in ("x", "v", "alive", "t"):
            getattr(self.state, name)[rows] = getattr(start, name)

    def _restart(self, rows: np.ndarray, start: ClothState | None) -> None:
        """Sub-envs ``rows`` begin a new episode from ``start`` (None: from their current state)."""
        if start is None:
            self.state.t[rows] = 0.0
        else:
            self._write(rows, start)
        self._ep.restart(rows, self.state.x[rows, self.model.handle])

    def observe(self):
        """The observation of every sub-env's current state (one call; what ``step`` returns)."""
        st = self.state  # every sub-env in one call (one render call for images), each with its own sphere
        sc = self._scenes
        return self._observer.observe(st.x, st.v, st.alive, sc.sphere, self._ep.steps, sc.variation, sc.target)

    def evaluate(self, torn: np.ndarray, prev_distance: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The task's metrics and reward terms of every sub-env's current state (``torn``: springs
        torn by the step, ``prev_distance``: the objective's potential before it; ``step`` calls it)."""
        sc = self._scenes
        self._centers[...] = sc.sphere[:, :3]
        self._radii[...] = sc.sphere[:, 3]
        out = self._metric_fn(self.state.x, self.state.alive, torn, self._ep.torn_total, sc.target,
                              prev_distance, self._centers, self._radii, self.state.v, self._free)
        return {k: np.array(v) for k, v in out.items()}

    def _info(self, metrics: dict, torn: np.ndarray, instability: np.ndarray, rows: np.ndarray) -> dict:
        """SyncVectorEnv's layout: one array per key (zeros outside ``rows``) and a ``_key`` mask."""
        b = self.num_envs
        values = _step.infos(metrics, torn, instability, np.full(b, self.solver.substeps), self._ep, self._scenes,
                             self.variations is not None)
        info = {}
        if rows.size == b:  # every sub-env (each step): plain copies
            mask = np.ones(b, dtype=bool)
            for k, v in values.items():
                info[k], info[f"_{k}"] = np.array(v, dtype=_step.EXTRA_INFO.get(k, np.asarray(v).dtype)), mask.copy()
            return info
        mask = np.zeros(b, dtype=bool)
        mask[rows] = True
        for k, v in values.items():
            arr = np.zeros(b, dtype=_step.EXTRA_INFO.get(k, np.asarray(v).dtype))
            arr[rows] = np.asarray(v)[rows]
            info[k], info[f"_{k}"] = arr, mask.copy()
        return info

