"""The step rules of ClothDrag, written once for both envs over any leading batch shape.

:class:`~cloth_env.envs.cloth_drag.ClothDragEnv` keeps one cloth (arrays without a batch axis,
``rows=...``), :class:`~cloth_env.envs.vector.ClothDragVectorEnv` ``num_envs`` cloths (a leading
axis (B,), ``rows`` an index array), and both call these functions for the per-episode counters,
the scene a variation sets, the control a step applies, its termination, what an unstable step
reports and the infos, in the manner of Brax's pure step over a batched state. Each env keeps what differs: the
single env's solver is unbatched (its arithmetic is v0's and v1's, bit for bit), its random
numbers come from ``env.np_random``, its infos are Python scalars; the vector env draws from one
generator per sub-env, autoresets and lays its infos out like ``SyncVectorEnv``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim import Control
from . import objectives, task
from .options import EnvOptions
from .task import TaskConfig

# What an unstable step reports next to the last finite metrics: no reward, no success.
UNSTABLE = {"reward_drape": 0.0, "reward_tear": 0.0, "is_success": False, "reward": 0.0}
# Info keys the envs add to the task metrics (:func:`infos`), with the vector env's dtypes (Python
# int/bool in the single env).
EXTRA_INFO = {"torn": np.int64, "torn_total": np.int64, "instability": np.bool_, "substeps": np.int64,
              "step": np.int64, "variation": np.int64}


@dataclass
class Episodes:
    """The per-episode counters of one cloth (0-d arrays) or a batch (leading axis (B,)): control
    steps, springs torn, the wind gust's deviation (N/m², (..., 3)), and the residual plan's
    waypoint index and reference handle (m, (..., 3); ``action_base="scripted"``)."""

    steps: np.ndarray
    torn_total: np.ndarray
    gust: np.ndarray
    plan_index: np.ndarray
    plan_ref: np.ndarray

    @classmethod
    def new(cls, handle_x: np.ndarray) -> "Episodes":
        """Fresh counters shaped like the handle positions ``handle_x`` (..., 3)."""
        lead = np.shape(handle_x)[:-1]
        return cls(steps=np.zeros(lead, dtype=np.int64), torn_total=np.zeros(lead, dtype=np.int64),
                   gust=np.zeros((*lead, 3)), plan_index=np.zeros(lead, dtype=np.int64),
                   plan_ref=np.array(handle_x, dtype=np.float64))

    def restart(self, rows, handle_x: np.ndarray) -> None:
        """Episodes ``rows`` (``...``: all) begin: counters to 0, the plan's reference handle at
        the handle ``handle_x`` (the rows' positions)."""
        self.steps[rows] = 0
        self.torn_total[rows] = 0
        self.gust[rows] = 0.0
        self.plan_index[rows] = 0
        self.plan_ref[rows] = handle_x


@dataclass
class Scenes:
    """The scene of each cloth: its variation index, target drape (None if the objective needs
    none), sphere (centre, radius: (..., 4)) and mean wind (None without wind), shaped like
    :class:`Episodes`. A variation's scene is written in place (:meth:`apply`)."""

    variation: np.ndarray
    target: np.ndarray | None
    sphere: np.ndarray
    wind: np.ndarray | None

    @classmethod
    def new(cls, cfg: TaskConfig, target, wind, batch: int | None = None) -> "Scenes":
        """The first scene (``target``, ``wind``: :func:`~cloth_env.envs._build.first_target`,
        ``first_wind``) of one cloth (``batch=None``) or ``batch`` cloths."""
        lead = () if batch is None else (batch,)

        def rows(a):
            return None if a is None else np.array(np.broadcast_to(a, (*lead, *np.shape(a))), dtype=np.float64)

        sphere = np.array([*cfg.sphere_center, cfg.sphere_radius])
        return cls(variation=np.zeros(lead, dtype=np.int64), target=rows(target), sphere=rows(sphere),
                   wind=rows(wind))

    def apply(self, var, rows, idx, solver=None) -> None:
        """Cloths ``rows`` take the scenes ``idx`` of the variations ``var`` (sphere, target, wind;
        with ``solver`` its material and colliders too)."""
        self.variation[rows] = idx
        if solver is not None:
            solver.set_params(0 if np.ndim(idx) == 0 else rows, var.cloth_params(np.reshape(idx, -1)))
        if self.target is not None:
            self.target[rows] = var.target[idx]
        self.sphere[rows, :3] = var.sphere_center[idx]
        self.sphere[rows, 3] = var.sphere_radius[idx]
        if var.space.wind is not None:
            self.wind[rows] = var.wind[idx]


def control(options: EnvOptions, cfg: TaskConfig, action: np.ndarray, handle: np.ndarray, ep: Episodes,
            waypoints: np.ndarray | None, wind: np.ndarray | None) -> Control:
    """The control of a step: the action (a residual on the plan ``waypoints`` with
    ``action_base``, which advances ``ep``'s plan), as a handle velocity inside the workspace,
    and the mean ``wind`` plus ``ep``'s gust (None: no wind)."""
    if waypoints is not None:
        if options.residual_after_plan:  # the plan alone until its last waypoint
            action = np.where(np.asarray(ep.plan_index < waypoints.shape[-2])[..., None], 0.0, action)
        action, ref, index = task.residual_action(action, handle, ep.plan_ref, ep.plan_index, waypoints,
                                                  options.residual_scale, cfg, options.residual_deadzone)
        ep.plan_ref, ep.plan_index = np.asarray(ref), np.asarray(index)  # (one cloth's: 0-d arrays)
    velocity = task.action_to_velocity(action, handle, cfg)
    return Control(handle_velocity=velocity, wind=None if wind is None else wind + ep.gust)


def ends(metrics: dict, steps, options: EnvOptions):
    """Whether the task ends the episode after a finite step: the cloth destroyed, success (with
    ``terminate_on_success``) or the fixed ``horizon`` reached."""
    end = metrics["destroyed"]
    if options.terminate_on_success:
        end = end | metrics["is_success"]
    if options.horizon is not None:
        end = end | (steps >= options.horizon)
    return end


def prev_potential(cfg: TaskConfig, metrics: dict):
    """The objective's potential in ``metrics`` (a step's progress reward needs it before the step)."""
    return metrics[objectives.of(cfg).potential_key]


def infos(metrics: dict, torn, instability, substeps, ep: Episodes, scenes: Scenes, variations: bool) -> dict:
    """A step's info values: the task's metrics (not the reward) and :data:`EXTRA_INFO`'s keys
    (``variation`` only with ``variations``), shaped like ``ep``'s counters."""
    info = {k: v for k, v in metrics.items() if k != "reward"}
    info.update(torn=torn, torn_total=ep.torn_total, instability=instability, substeps=substeps, step=ep.steps)
    if variations:
        info["variation"] = scenes.variation
    return info
