"""The env-level options of ClothDrag (:class:`EnvOptions`) and how ``gym.make``'s flat keywords
split into them and the task's :class:`~cloth_env.envs.task.TaskConfig`.

``gym.make("ClothDrag-v1", horizon=150, obs_mode="depth", max_handle_speed=0.5)`` passes one flat
set of keywords. :func:`split_kwargs` sorts them: every field of ``TaskConfig`` (the scene, the
physics, the task's reward and success) goes to the task, every field of ``EnvOptions`` (what the
agent observes and how its action is read, the scene variations, images, camera, the episode's
fixed horizon) to the env. Both are frozen dataclasses that check every value in their
``__post_init__``; :meth:`EnvOptions.for_task` then checks the options that depend on the task (a
target drape with the objective "cover", a target's shape). All of it runs before any variation
is loaded or any cloth simulated, so a typo fails at once::

    cfg, options = split_kwargs({"rows": 8, "obs_mode": "depth"})
    env = ClothDragEnv.from_config(cfg, options)        # = ClothDragEnv(rows=8, obs_mode="depth")

Kept free of the simulator: nothing here builds a scene or a solver.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

import numpy as np

from ..sim import _validate as check
from . import objectives
from .camera import MODES as IMAGE_MODES, Camera
from .task import TaskConfig
from .variations import SPLITS, VariationSpace

OBS_MODES = ("positions", *IMAGE_MODES)  # positions, depth, rgb, rgbd
IMAGE_STATES = ("extras", "positions")
OBS_FRAMES = ("world", "sphere")  # the frame of the observed particle positions
ACTION_BASES = ("scripted",)  # action_base: the action is a residual on this controller's


def make_camera(camera, width: int, height: int) -> Camera:
    """``None`` → ``Camera()`` (the default framing); a ``Camera`` or a dict of its fields; the
    size is always ``image_size``'s."""
    if camera is None:
        return Camera(width=width, height=height)
    if isinstance(camera, Camera):
        return camera.resized(width, height)
    if isinstance(camera, dict):
        names = {f.name for f in dataclasses.fields(Camera)} - {"width", "height"}
        bad = sorted(set(camera) - names)
        if bad:
            raise ValueError(f"camera must be a dict with keys among {sorted(names)} (the size is "
                             f"image_size), got keys {bad}")
        return Camera(**camera, width=width, height=height)
    raise check.ArgumentTypeError(f"camera must be None, a Camera or a dict of Camera fields, got "
                                  f"{check.describe(camera)}")


@dataclass(frozen=True)
class EnvOptions:
    """Env-level options of ClothDrag: observation, action, scene variations, images, camera,
    episode end (see the env's docstring). Every value is checked here; the checks that need the
    task are :meth:`for_task`'s. Hashable, like :class:`~cloth_env.envs.task.TaskConfig`."""

    # observation
    observe_velocities: bool = False
    observe_sphere: bool | None = None  # None: True with variations, else False (see sees_sphere)
    observe_material: bool = False  # needs variations
    observe_target: bool = False  # not with objective="cover"
    observe_time: bool = False  # needs horizon
    obs_frame: str = "world"  # "world" | "sphere"
    obs_mode: str = "positions"  # "positions" | "depth" | "rgb" | "rgbd"
    image_size: tuple = (64, 64)  # (width, height) pixels of an image observation
    camera: Camera | None = None  # None, a Camera or a dict of its fields; stored as a Camera of image_size
    image_state: str | None = None  # None | "extras" | "positions" (needs an image obs_mode)
    # episode end
    terminate_on_success: bool = False
    horizon: int | None = None
    # the target drape: None (the scripted plan's) or an (N, 3) array, stored as a tuple of rows
    target: tuple | None = field(default=None, repr=False)
    # scene variations
    variations: str | None = None  # None | "train" | "test" | "validation"
    num_variations: int | None = None  # None: the split's default size
    variation_space: VariationSpace | None = None  # None: VariationSpace()
    # residual actions on the scripted plan
    action_base: str | None = None  # None | "scripted"
    residual_scale: float = 0.05  # m, in (0, 0.5]
    residual_after_plan: bool = False  # needs action_base
    residual_deadzone: float = 0.0  # in [0, 0.9]; > 0 needs action_base
    # rendering (render_mode itself is Gymnasium's argument)
    render_size: tuple = (480, 360)  # (width, height) pixels of render()

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        # residual actions
        set_("action_base", check.choice("action_base", self.action_base, ACTION_BASES, none=True))
        set_("residual_after_plan", check.boolean("residual_after_plan", self.residual_after_plan))
        if self.residual_after_plan and self.action_base is None:
            raise ValueError("residual_after_plan=True needs residual actions: pass action_base='scripted' "
                             "(allowed: action_base in ['scripted'] with residual_after_plan True or False, "
                             "or action_base=None with residual_after_plan=False)")
        scale = check.positive("residual_scale", self.residual_scale)
        if scale > 0.5:
            raise ValueError(f"residual_scale must be a real number in (0, 0.5] (m, the largest offset of the "
                             f"handle from the plan's path per axis), got {self.residual_scale!r}")
        set_("residual_scale", scale)
        deadzone = check.in_range("residual_deadzone", self.residual_deadzone, 0.0, 0.9)
        if deadzone > 0.0 and self.action_base is None:
            raise ValueError(f"residual_deadzone={self.residual_deadzone!r} needs residual actions: pass "
                             "action_base='scripted' (allowed: residual_deadzone in [0.0, 0.9] with "
                             "action_base='scripted', or 0.0 with action_base=None)")
        set_("residual_deadzone", deadzone)
        # observation
        set_("obs_frame", check.choice("obs_frame", self.obs_frame, OBS_FRAMES))
        for name in ("observe_velocities", "observe_target", "observe_material", "terminate_on_success",
                     "observe_time"):
            set_(name, check.boolean(name, getattr(self, name)))
        set_("observe_sphere", check.boolean("observe_sphere", self.observe_sphere, none=True))
        # scene variations (checked here, not when they are loaded or generated)
        set_("variations", check.choice("variations", self.variations, tuple(SPLITS), none=True))
        set_("num_variations", check.integer("num_variations", self.num_variations, 1, 100_000, none=True))
        check.instance("variation_space", self.variation_space, VariationSpace, "a VariationSpace", none=True)
        if self.variations is None and (self.num_variations is not None or self.variation_space is not None):
            raise ValueError(f"num_variations and variation_space need variations (one of {list(SPLITS)}), got None")
        if self.observe_material and self.variations is None:
            raise ValueError(f"observe_material=True needs variations (one of {list(SPLITS)}), got None")
        # episode end
        set_("horizon", check.integer("horizon", self.horizon, 1, 1_000_000, none=True))
        if self.observe_time and self.horizon is None:
            raise ValueError("observe_time=True needs a horizon: horizon must be an int >= 1 (episode length "
                             "in steps, e.g. horizon=150), got None")
        set_("render_size", check.int_vector("render_size", self.render_size, 2, 16, 4096,
                                             "(width, height): 2 ints in [16, 4096] pixels"))
        # the target drape
        if self.target is not None:
            expect = "None or a finite real array of shape (rows·cols, 3)"
            t = check.array("target", self.target, finite=True, expect=expect)
            if t.ndim != 2 or t.shape[1] != 3:
                raise ValueError(f"target must be {expect}, got shape {t.shape}")
            if self.variations is not None:
                raise ValueError("target must be None with variations: each variation has its own target drape")
            set_("target", tuple(tuple(float(a) for a in row) for row in t))
        # images
        set_("obs_mode", check.choice("obs_mode", self.obs_mode, OBS_MODES))
        set_("image_state", check.choice("image_state", self.image_state, IMAGE_STATES, none=True))
        w, h = check.int_vector("image_size", self.image_size, 2, 8, 1024,
                                "(width, height): 2 ints in [8, 1024] pixels")
        set_("image_size", (w, h))
        set_("camera", make_camera(self.camera, w, h))
        if self.image_state is not None:
            if self.obs_mode == "positions":
                raise ValueError(f"image_state needs an image obs_mode (one of {list(IMAGE_MODES)}), "
                                 f"got image_state={self.image_state!r} with obs_mode='positions'")
            if self.image_state == "extras" and not (self.observe_time or self.sees_sphere or self.observe_material):
                raise ValueError("image_state='extras' needs something besides the particles: "
                                 "observe_time, observe_sphere or observe_material (got none)")

    @property
    def sees_sphere(self) -> bool:
        """Whether the sphere is observed: ``observe_sphere``; None (v0's and v1's default) observes
        it only with variations (a variation env observes what varies). ClothDrag-v2 sets
        ``observe_sphere=True``, so its layout does not depend on ``variations``."""
        return self.variations is not None if self.observe_sphere is None else self.observe_sphere

    def for_task(self, cfg: TaskConfig) -> "EnvOptions":
        """The checks of these options against the task ``cfg`` (what its objective needs);
        returns ``self``."""
        if not isinstance(cfg, TaskConfig):
            raise check.ArgumentTypeError(f"cfg must be a TaskConfig, got {check.describe(cfg)}")
        needs_target = objectives.of(cfg).needs_target
        if self.observe_target and not needs_target:
            raise ValueError(f"observe_target=True needs a target drape: objective={cfg.objective!r} has none "
                             "(allowed: observe_target=False)")
        if self.target is not None:
            if not needs_target:
                raise ValueError(f"target must be None with objective={cfg.objective!r} (its score needs no "
                                 "target drape)")
            n = cfg.n_particles
            if len(self.target) != n:
                raise ValueError(f"target must be None or a finite real array of shape ({n}, 3), got shape "
                                 f"({len(self.target)}, 3)")
        return self

    def to_dict(self) -> dict:
        """The options as keywords (``EnvOptions(**o.to_dict()) == o``; the target as an array)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if d["target"] is not None:
            d["target"] = np.array(d["target"], dtype=np.float64)
        return d

    def target_array(self) -> np.ndarray | None:
        """The given target drape as a new float64 (N, 3) array (None if none was given)."""
        return None if self.target is None else np.array(self.target, dtype=np.float64)


TASK_NAMES = tuple(f.name for f in fields(TaskConfig))
OPTION_NAMES = tuple(f.name for f in fields(EnvOptions))
assert not set(TASK_NAMES) & set(OPTION_NAMES), "a keyword must belong to one of TaskConfig, EnvOptions"


def split_kwargs(kwargs: dict) -> tuple[TaskConfig, EnvOptions]:
    """``gym.make``'s flat keywords as ``(TaskConfig, EnvOptions)``, each checked, then checked
    together (:meth:`EnvOptions.for_task`). An unknown keyword is a ``ValueError`` that names it and
    lists the allowed ones of both."""
    kwargs = check.mapping("kwargs", kwargs)
    unknown = sorted(set(kwargs) - set(TASK_NAMES) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown ClothDrag argument(s) {unknown}; allowed: the TaskConfig fields "
                         f"{sorted(TASK_NAMES)} and the EnvOptions fields {sorted(OPTION_NAMES)}")
    options = EnvOptions(**{k: v for k, v in kwargs.items() if k in OPTION_NAMES})
    cfg = TaskConfig(**{k: v for k, v in kwargs.items() if k in TASK_NAMES})
    return cfg, options.for_task(cfg)


def checked_pair(cfg: TaskConfig | None, options: EnvOptions | None) -> tuple[TaskConfig, EnvOptions]:
    """``(cfg, options)`` given as objects (None: the defaults, i.e. ClothDrag-v0), type-checked
    and checked together."""
    cfg = TaskConfig() if cfg is None else check.instance("cfg", cfg, TaskConfig, "a TaskConfig or None")
    options = (EnvOptions() if options is None
               else check.instance("options", options, EnvOptions, "an EnvOptions or None"))
    return cfg, options.for_task(cfg)
