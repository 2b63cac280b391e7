"""The objectives of ClothDrag: what a drape scores, one object per objective.

``TaskConfig.objective`` names one of :data:`OBJECTIVES`; :func:`of` looks it up. Each object says
everything that differs between objectives, so the env, the vector env, the options and the
scene variations ask it instead of testing the name:

| attribute | ``"target"`` (v0, v1) | ``"cover"`` (v2) |
|---|---|---|
| metrics kernel (:meth:`Objective.metrics`) | distance to the target drape | soft cap cover and mean speed |
| ``potential_key``: the metric the progress rewards difference | ``drape_distance`` | ``drape_score`` |
| :meth:`Objective.reward_terms`, ``reward_modes`` | :func:`reward_terms`, all of :data:`REWARD_MODES` | :func:`cover_reward_terms`, ``score``, ``progress`` |
| ``needs_target``: a target drape per scene (the plan's rollout) | yes | no |
| :meth:`Objective.against`: what the metrics compare the cloth with | the target drape | the particle velocities |
| ``info_keys``: the metrics it adds to every step's info | ``drape_distance``, ``drape_score`` | ``drape_score``, ``cap_cover``, ``mean_speed`` |
| how variations check a scene (``needs_target``, ``candidate_surplus``, ``keys_dtype``) | the plan's rollout from the settled start and from noisy starts; a quarter more candidates than needed; float64 rollouts, so the dtype is not in the cache key | settling only; every candidate is kept; at the env's precision, so the dtype is in the key |

Both objectives add the same common metrics after their own: ``coverage`` (the binary cap
coverage), ``max_strain``, ``destroyed``, ``is_success`` and the reward terms. Everything here
takes checked, per-cloth arrays; :func:`cloth_env.envs.task.evaluate` checks and shapes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _task_kernels as _kernels

REWARD_MODES = ("score", "log", "progress", "log_progress")
COVER_REWARD_MODES = ("score", "progress")  # the log modes are of a distance
CAP_DIRECTIONS = 64  # sample directions on the sphere's upper cap for coverage
PARALLEL_METRICS = 8  # cloths from which the task metrics run on all threads
CELL_DEG = 12.0  # angular cell of a cap direction in the binary coverage


def cap_directions(n: int = CAP_DIRECTIONS, cap_deg: float = 60.0) -> np.ndarray:
    """``n`` near-uniform unit vectors (Fibonacci spiral) on the cap within ``cap_deg`` of +z."""
    i = np.arange(n) + 0.5
    cz = 1.0 - (1.0 - math.cos(math.radians(cap_deg))) * i / n
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    s = np.sqrt(1.0 - cz * cz)
    return np.stack([s * np.cos(phi), s * np.sin(phi), cz], axis=1)


# -- the target objective's score and reward (v0, v1) -----------------------------------------------
def drape_score(distance: np.ndarray, cfg) -> np.ndarray:
    """exp(-distance / drape_scale) in (0, 1]: 1 on the target, ≈ 0.01 for the hanging start."""
    return np.exp(-np.asarray(distance) / cfg.drape_scale)


def reward_terms(distance: np.ndarray, torn_step: np.ndarray, cfg,
                 prev_distance: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-step reward terms; the reward is their sum (exactly, in float64).

    ``reward_mode`` sets the drape term, from the mean distance D before (``prev_distance``) and
    after the step, with ``s = reward_scale`` (default ``drape_scale``):

    * ``score``: ``exp(-D/s)``, the drape score itself when ``s = drape_scale``. The return sums
      the score over the episode, so it also pays for reaching a sloppy drape early.
    * ``log``: ``log(s / (D + eps))``, ``eps = progress_epsilon``: dense like ``score``, but each
      halving of D pays the same, so the last millimetres weigh as much as the first decimetres.
    * ``progress``: ``exp(-D/s) - exp(-D_prev/s)``, potential-based (Ng et al. 1999): an episode's
      drape terms add up to the final score minus the start score. A learner that bootstraps
      the value at truncation (SB3, RLlib) sees an endless task, in which this is the ``score``
      reward scaled by ``(1 - gamma)``.
    * ``log_progress``: ``log((D_prev + eps) / (D + eps))``: the same telescoping sum in log
      distance.

    Without ``prev_distance`` (at reset), or where it is NaN, the progress terms are 0. The drape score stays the
    task's metric whatever the reward."""
    d = np.asarray(distance, dtype=np.float64)
    d0 = d if prev_distance is None else np.asarray(prev_distance, dtype=np.float64)
    d0 = np.where(np.isnan(d0), d, d0)
    scale = cfg.drape_scale if cfg.reward_scale is None else cfg.reward_scale
    if cfg.reward_mode == "score":
        drape = np.exp(-d / scale)
    elif cfg.reward_mode == "log":
        drape = np.log(scale / (d + cfg.progress_epsilon))
    elif cfg.reward_mode == "progress":
        drape = np.exp(-d / scale) - np.exp(-d0 / scale)
    else:
        drape = np.log((d0 + cfg.progress_epsilon) / (d + cfg.progress_epsilon))
    return {"reward_drape": drape, "reward_tear": -cfg.tear_penalty * np.asarray(torn_step, dtype=np.float64)}


# -- the cover objective's score and reward (v2) ----------------------------------------------------
def drape_score_cover(cap_cover: np.ndarray, speed: np.ndarray, cfg) -> np.ndarray:
    """ClothDrag-v2's drape score in [0, 1]: the cap cover times
    ``exp(-max(mean speed - rest_speed, 0) / rest_speed)``, so a cloth swept across the sphere
    scores less than one lying on it, and a resting cloth's creep (mm/s) costs nothing."""
    excess = np.maximum(np.asarray(speed) - cfg.rest_speed, 0.0)
    return np.asarray(cap_cover) * np.exp(-excess / cfg.rest_speed)


def cover_reward_terms(score: np.ndarray, torn_step: np.ndarray, cfg,
                       prev_score: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-step reward terms of the cover objective; the reward is their sum. ``reward_mode``:

    * ``progress`` (v2): ``score - score_prev``, potential-based (Ng et al. 1999): over an
      episode the drape terms add up to the final score minus the start score, so the return and
      the final score rank policies alike (the tear term apart);
    * ``score``: the drape score itself every step.

    Without ``prev_score`` (at reset), or where it is NaN, the progress term is 0."""
    sc = np.asarray(score, dtype=np.float64)
    s0 = sc if prev_score is None else np.asarray(prev_score, dtype=np.float64)
    s0 = np.where(np.isnan(s0), sc, s0)
    drape = sc if cfg.reward_mode == "score" else sc - s0
    return {"reward_drape": drape, "reward_tear": -cfg.tear_penalty * np.asarray(torn_step, dtype=np.float64)}


# -- the objects ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Objective:
    """What one objective scores and how (see the module's table). Subclasses fill the fields
    and the methods :meth:`against`, :meth:`reward_terms`, :meth:`judge` and :meth:`_measure`; :meth:`metrics`
    is the step's evaluation, written once for both."""

    name: str
    potential_key: str  # the metric whose value before a step the progress rewards need
    needs_target: bool  # a target drape per scene: the scripted plan's rollout
    reward_modes: tuple
    info_keys: tuple  # the objective's own metrics, in the order the infos list them
    measured: tuple  # what its kernel writes, per cloth
    candidate_surplus: float  # variations: candidates drawn per scene needed (some fail the check)
    keys_dtype: bool  # variations: the check runs at the env's kernel precision (dtype in the cache key)

    def first_chunk(self, n: int) -> int:
        """Variations: how many candidates to draw first for ``n`` scenes (``candidate_surplus``
        more than needed, at least 16, when the check can reject some; else just ``n``)."""
        return max(16, int(n * self.candidate_surplus)) if self.needs_target else n

    def check_reward_mode(self, reward_mode: str) -> None:
        if reward_mode not in self.reward_modes:
            raise ValueError(f"reward_mode must be one of {list(self.reward_modes)} with objective={self.name!r} "
                             f"(the log modes are of a distance; its potential is the {self.potential_key}), "
                             f"got reward_mode={reward_mode!r}")

    def against(self, target, v) -> tuple[str, object]:
        """(name, array) the metrics compare the cloth with, of ``target`` (the target drape(s))
        and ``v`` (the particle velocities); a ``ValueError`` if the objective's one is missing."""
        raise NotImplementedError

    def directions(self, cfg) -> np.ndarray:
        """The cap directions of the metrics: v0/v1's 60° cap (the binary coverage's)."""
        return cap_directions()

    def reward_terms(self, potential, torn_step, cfg, prev_potential=None) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def judge(self, measured: dict, cfg) -> tuple[np.ndarray, np.ndarray]:
        """(drape score (the metric), success before the destroyed test) from the kernel's
        measured values."""
        raise NotImplementedError

    def _measure(self, parallel: bool, xs, against, alive, springs, rest, handle_springs, free, centers, radii,
                 margin, directions, cfg, measured, coverage, strain, detached, ambiguous) -> None:
        raise NotImplementedError

    def metrics(self, xs, against, alive, springs, rest, handle_springs, free, centers, radii, margin, directions,
                torn_step, torn_total, cfg, prev_potential, lead) -> dict[str, np.ndarray]:
        """Every per-step task quantity on checked, per-cloth arrays: ``xs`` and ``against`` (L, N, 3)
        (the target drapes or the velocities: :meth:`against`), ``alive``/``centers``/
        ``radii`` with 1 or L rows, ``free`` the free particles' indices (None: all),
        ``prev_potential`` the :attr:`potential_key` metric before the step (None at reset).
        Results have the shape ``lead``."""
        k = xs.shape[0]
        measured = {key: np.empty(k) for key in self.measured}
        coverage, strain = np.empty(k), np.empty(k)
        detached, ambiguous = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_)
        # One compiled pass over every cloth (the NumPy formulas, bit for bit; see _task_kernels);
        # a large batch spreads its cloths over the threads.
        self._measure(k >= PARALLEL_METRICS, xs, against, alive, springs, rest, handle_springs, free, centers,
                      radii, margin, directions, cfg, measured, coverage, strain, detached, ambiguous)
        if ambiguous.any():
            _kernels.fix_ambiguous(coverage, ambiguous, xs, centers, radii, margin, directions, CELL_DEG)
        values = {key: a.reshape(lead) for key, a in measured.items()}
        values["drape_score"], success = self.judge(values, cfg)
        coverage, strain, detached = (a.reshape(lead) for a in (coverage, strain, detached))
        terms = self.reward_terms(values[self.potential_key], torn_step, cfg, prev_potential)
        destroyed = (np.asarray(torn_total) > cfg.destroy_fraction * rest.shape[0]) | detached
        out = {key: values[key] for key in self.info_keys}
        out.update(coverage=coverage, max_strain=strain, destroyed=destroyed,
                   is_success=success & ~destroyed, **terms)
        out["reward"] = terms["reward_drape"] + terms["reward_tear"]
        return out


class Target(Objective):
    """v0/v1: ``exp(-D / drape_scale)`` of the mean distance D to the scene's target drape (the
    scripted plan's cloth); success at ``D <= success_distance``."""

    def __init__(self) -> None:
        super().__init__("target", "drape_distance", needs_target=True, reward_modes=REWARD_MODES,
                         info_keys=("drape_distance", "drape_score"), measured=("drape_distance",),
                         candidate_surplus=1.25, keys_dtype=False)

    def reward_terms(self, potential, torn_step, cfg, prev_potential=None):
        return reward_terms(potential, torn_step, cfg, prev_potential)

    def judge(self, measured, cfg):
        return drape_score(measured["drape_distance"], cfg), measured["drape_distance"] <= cfg.success_distance

    def against(self, target, v):
        if target is None:
            raise ValueError("reference (the target drape, (N, 3) or per cloth) is needed with objective='target'")
        return "reference", target

    def _measure(self, parallel, xs, against, alive, springs, rest, handle_springs, free, centers, radii, margin,
                 directions, cfg, measured, coverage, strain, detached, ambiguous):
        k, dist = xs.shape[0], measured["drape_distance"]
        args = (xs, against, alive, springs, rest, handle_springs, centers, radii + margin, directions,
                math.cos(math.radians(CELL_DEG)))
        if parallel:
            _kernels.evaluate_parallel(*args, np.empty((k, xs.shape[1])), np.empty((k, 64, 3), dtype=np.int64),
                                       np.empty((k, directions.shape[0]), dtype=np.bool_), dist, coverage,
                                       strain, detached, ambiguous)
        else:
            _kernels.evaluate(*args, dist, coverage, strain, detached, ambiguous)


class Cover(Objective):
    """v2: the soft cover of the sphere's cap (``cover_cap_deg``) times a factor for lying still,
    from the scene's geometry alone (no target drape); success at ``score >= success_score``."""

    def __init__(self) -> None:  # every candidate scene is kept; the check runs at the env's precision
        super().__init__("cover", "drape_score", needs_target=False, reward_modes=COVER_REWARD_MODES,
                         info_keys=("drape_score", "cap_cover", "mean_speed"), measured=("cap_cover", "mean_speed"),
                         candidate_surplus=1.0, keys_dtype=True)

    def directions(self, cfg):
        """The cover cap's directions (``cover_cap_deg`` around +z, as many as v0/v1's)."""
        return cap_directions(cap_deg=cfg.cover_cap_deg)

    def against(self, target, v):
        if target is not None:
            raise ValueError("target must be None with objective='cover' (the score needs no target drape)")
        if v is None:
            raise ValueError("v (particle velocities, shaped like x) is needed with objective='cover'")
        return "v", v

    def judge(self, measured, cfg):
        score = drape_score_cover(measured["cap_cover"], measured["mean_speed"], cfg)
        return score, score >= cfg.success_score

    def reward_terms(self, potential, torn_step, cfg, prev_potential=None):
        return cover_reward_terms(potential, torn_step, cfg, prev_potential)

    def _measure(self, parallel, xs, against, alive, springs, rest, handle_springs, free, centers, radii, margin,
                 directions, cfg, measured, coverage, strain, detached, ambiguous):
        k, m = xs.shape[0], directions.shape[0]
        free = np.arange(xs.shape[1]) if free is None else np.ascontiguousarray(free, dtype=np.int64)
        cap, speed = measured["cap_cover"], measured["mean_speed"]
        args = (xs, against, alive, springs, rest, handle_springs, free, centers, radii, radii + margin, directions,
                math.cos(math.radians(CELL_DEG)), margin, cfg.cover_height, cfg.cover_scale)
        if parallel:
            _kernels.evaluate_cover_parallel(*args, np.empty((k, m)), np.empty((k, m), dtype=np.bool_), cap,
                                             coverage, speed, strain, detached, ambiguous)
        else:
            _kernels.evaluate_cover(*args, cap, coverage, speed, strain, detached, ambiguous)


OBJECTIVES = {o.name: o for o in (Target(), Cover())}


def of(cfg) -> Objective:
    """The objective of a :class:`~cloth_env.envs.task.TaskConfig` (its ``objective`` field)."""
    return OBJECTIVES[cfg.objective]
