"""What :class:`~cloth_env.envs.cloth_drag.ClothDragEnv` and the native vector env
:class:`~cloth_env.envs.vector.ClothDragVectorEnv` build from one ``(TaskConfig, EnvOptions)``.

Both envs call these functions, so one configuration gives the same variations, scene, solver,
target drape, plans, spaces and observation in either: the single env is a batch of one cloth
(its arrays without the leading batch axis), the vector env a batch of ``num_envs``. Nothing here
keeps state between calls except what the task itself memoises (settled cloth, target drape).
"""

from __future__ import annotations

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from ..sim import _validate as check
from ..sim.state import ClothState
from . import objectives, task, variations
from .camera import MODES as IMAGE_MODES, grid_triangles, render_batch, triangle_springs
from .observation import observation, observation_bounds, sphere_frame
from .options import EnvOptions
from .task import TaskConfig
from .variations import Variations, physics_base

# check.Choices: gym.make tests render_mode against these before __init__ runs; a wrong type
# (render_mode=3) gets this package's error there instead of an AttributeError inside gymnasium.
RENDER_MODES = check.Choices("render_mode", ["human", "rgb_array"])


def check_render_mode(render_mode):
    return check.choice("render_mode", render_mode, RENDER_MODES, none=True)


def render_fps(cfg: TaskConfig) -> int:
    """Frames per second of ``render()``: one frame per control step."""
    return int(round(1.0 / cfg.dt))


# -- scene, solver, variations ---------------------------------------------------------------------
def scene_variations(cfg: TaskConfig, options: EnvOptions) -> Variations | None:
    """The scene variations of ``options`` around ``cfg`` (loaded, or generated and cached), or None."""
    if options.variations is None:
        return None
    # (through the module, so a test that replaces variations.load_variations sees every env load)
    return variations.load_variations(cfg, options.variations, options.num_variations, options.variation_space)


def shared_scene(cfg: TaskConfig, var: Variations | None):
    """The compiled scene: ``cfg``'s, or with variations the one every variation shares (each
    reset writes its variation's material and colliders)."""
    return task.build_scene(cfg if var is None else physics_base(cfg, var.space))


def env_solver(cfg: TaskConfig, scene, var: Variations | None, batch: int | None = None):
    """The env's solver: one cloth (``batch=None``) or ``batch`` cloths, with variations each in
    variation 0 until a reset draws its scene."""
    if var is None:
        return task.make_solver(cfg, scene, batch=batch)
    rows = [0] if batch is None else np.zeros(batch, np.int64)
    return task.make_solver(cfg, scene, batch=batch, params=var.cloth_params(rows), substeps=var.substeps)


def scene_config(cfg: TaskConfig, var: Variations | None, i: int) -> TaskConfig:
    """Scene ``i`` of the variations ``var`` as a TaskConfig, or ``cfg`` itself without variations."""
    return cfg if var is None else var.config(i)


def first_target(cfg: TaskConfig, options: EnvOptions, var: Variations | None) -> np.ndarray | None:
    """The target drape (N, 3) before the first reset: variation 0's, the given ``target``, or
    the scripted plan's (simulated once per configuration); None if the objective needs none ("cover")."""
    if not objectives.of(cfg).needs_target:
        return None
    if var is not None:
        return var.target[0]
    if options.target is None:
        return task.reference_drape(cfg)
    return options.target_array()


def first_state(cfg: TaskConfig, var: Variations | None) -> ClothState:
    """The settled cloth of ``cfg`` (or of variation 0), a fresh copy."""
    return task.settled_state(cfg) if var is None else var.settled(0)


def first_wind(cfg: TaskConfig, var: Variations | None) -> np.ndarray | None:
    """(3,) mean wind force density before the first reset (variation 0's with a wind space)."""
    if var is not None and var.space.wind is not None:
        return np.asarray(var.wind[0], dtype=np.float64)
    return None if cfg.wind is None else np.asarray(cfg.wind, dtype=np.float64)


def task_arrays(cfg: TaskConfig, model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(handle springs mask (S,), free particles' indices, the objective's cap directions (M, 3))."""
    return task.handle_springs(model.springs, model.handle), np.flatnonzero(model.inv_mass > 0), \
        task.objective_directions(cfg)


def plans(cfg: TaskConfig, options: EnvOptions, var: Variations | None) -> np.ndarray | None:
    """The scripted plan's waypoints (S, K, 3) per scene (S = 1 without variations) for residual
    actions (``action_base="scripted"``), else None."""
    if options.action_base is None:
        return None
    return task.scripted_waypoints_of([cfg] if var is None else [var.config(i) for i in range(len(var))])


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (3,), np.float32)


# -- observation -----------------------------------------------------------------------------------
def sphere_inset(radius, spacing: float):
    """How far the *drawn* sphere shrinks so that flat cloth triangles resting on it (their
    vertices on the surface, their middle inside) do not let it show through: the sagitta of half
    a cell diagonal, ≈ 2.3 mm for 16 × 16 on r = 0.12 m, under one depth step. Drawing only."""
    c = spacing / np.sqrt(2.0)
    r = np.asarray(radius, dtype=np.float64)
    return r - np.sqrt(np.maximum(r * r - c * c, 0.0))


def copy_obs(obs):
    """A copy of an observation: an array, or a dict of arrays (``image_state``)."""
    return {k: v.copy() for k, v in obs.items()} if isinstance(obs, dict) else obs.copy()


class Observer:
    """The observation of ``(cfg, options)`` for one cloth or a batch: its space, the clip
    bounds, the layout (where the positions blocks and the extras start), and the camera.

    ``observe(x, v, alive, spheres, steps, variation, target)`` takes the arrays of one cloth
    (``x`` (N, 3), ``spheres`` (4,), ``steps`` an int) or of a batch (``x`` (B, N, 3), ``spheres``
    (B, 4), ``steps`` (B,)); ``variation`` indexes the variations (material), ``target`` is the
    target drape(s) (observed with ``observe_target``)."""

    def __init__(self, cfg: TaskConfig, options: EnvOptions, model, var: Variations | None) -> None:
        o = self.options = options
        self.variations = var
        self.model = model
        self.sphere = options.sees_sphere
        n = self.n = model.n_particles
        n3 = 3 * n  # where the blocks of positions start: the particles', the target's
        self.position_starts = (0, n3 * (1 + o.observe_velocities)) if o.observe_target else (0,)
        low, high = observation_bounds(
            cfg, o.observe_velocities, self.sphere, o.observe_time,
            sphere_bounds=None if var is None else var.sphere_bounds(),
            material_bounds=var.material_bounds() if o.observe_material else None,
            with_target=o.observe_target)
        self.low, self.high = low.astype(np.float64), high.astype(np.float64)  # clipped to (world)
        if o.obs_frame == "sphere":  # the space of x, y − sphere centre (1 mm more for float32 rounding)
            c_lo, c_hi = (var.sphere_bounds() if var is not None else (np.asarray(cfg.sphere_center),) * 2)
            low, high = low.copy(), high.copy()
            for s in self.position_starts:
                for j in (0, 1):
                    low[s + j:s + n3:3] -= c_hi[j] + 1e-3
                    high[s + j:s + n3:3] -= c_lo[j] - 1e-3
        self.camera = o.camera
        self.tri = grid_triangles(model.rows, model.cols)
        self.tri_springs = triangle_springs(model.springs, self.tri)
        self.extras = n3 * (1 + o.observe_velocities + o.observe_target)  # first non-particle entry
        vector_space = spaces.Box(low, high, dtype=np.float32)
        if o.obs_mode == "positions":
            self.space = vector_space  # unchanged, bit for bit
        else:
            w, h = o.image_size
            image = spaces.Box(0, 255, (h, w, IMAGE_MODES[o.obs_mode]), np.uint8)
            if o.image_state is None:
                self.space = image
            else:  # (EnvOptions checked that "extras" has entries)
                lo, hi = (low, high) if o.image_state == "positions" else (low[self.extras:], high[self.extras:])
                self.space = spaces.Dict({"image": image, "state": spaces.Box(lo, hi, dtype=np.float32)})

    def vector(self, x, v, spheres, steps, variation, target) -> np.ndarray:
        """The float32 state vector (positions, then the observed extras), clipped, in ``obs_frame``."""
        o = self.options
        obs = observation(x, v if o.observe_velocities else None, spheres if self.sphere else None,
                               self.low, self.high, steps / o.horizon if o.observe_time else None,
                               self.variations.material(variation) if o.observe_material else None,
                               target if o.observe_target else None)
        return obs if o.obs_frame == "world" else sphere_frame(obs, spheres, self.n, self.position_starts)

    def images(self, x: np.ndarray, alive: np.ndarray, spheres: np.ndarray) -> np.ndarray:
        """(B, H, W, C) uint8 images of B cloths in one compiled call; torn triangles are holes.
        ``spheres`` (B, 4)."""
        visible = alive[:, self.tri_springs].min(-1) > 0.5
        r = spheres[:, 3]
        return render_batch(self.camera, x, self.tri, spheres[:, :3],
                            r - sphere_inset(r, self.model.spacing), self.options.obs_mode, visible=visible)

    def pack(self, vec: np.ndarray, img: np.ndarray):
        if self.options.image_state is None:
            return img
        return {"image": img, "state": vec if self.options.image_state == "positions" else vec[..., self.extras:]}

    def observe(self, x, v, alive, spheres, steps, variation, target):
        vec = self.vector(x, v, spheres, steps, variation, target)
        if self.options.obs_mode == "positions":
            return vec
        if np.ndim(x) == 2:  # one cloth: a batch of one
            return self.pack(vec, self.images(x[None], alive[None], spheres[None])[0])
        return self.pack(vec, self.images(x, alive, spheres))


# -- rendering -------------------------------------------------------------------------------------
class Renderer:
    """``render()`` of either env: a :class:`~cloth_env.envs.render.ClothRenderer` made on the
    first frame (pygame is optional), drawing one cloth in its scene. Not pickled (pygame
    surfaces and windows do not pickle): a copy makes its own."""

    def __init__(self, model, render_mode: str | None, size: tuple[int, int], fps: int) -> None:
        self.model, self.render_mode, self.size, self.fps = model, render_mode, size, fps
        self._renderer = None

    def draw(self, x: np.ndarray, alive: np.ndarray, scene_cfg: TaskConfig, spec=None):
        """The frame of cloth ``x`` (N, 3) in the scene ``scene_cfg`` (its sphere); ``spec``: the
        env's ``EnvSpec`` (None outside ``gym.make``), whose id titles the ``human`` window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from .render import ClothRenderer
            self._renderer = ClothRenderer(self.model, scene_cfg, mode=self.render_mode, size=self.size,
                                           fps=self.fps, title="ClothDrag" if spec is None else spec.id)
        else:
            self._renderer.cfg = scene_cfg
        return self._renderer.draw(x, alive)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_renderer": None}
