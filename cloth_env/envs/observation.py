"""The observation vector of ClothDrag as array functions: its layout, clip bounds and frame.

Shared by the single and the vector env (:class:`cloth_env.envs._build.Observer` assembles them
for one ``(TaskConfig, EnvOptions)``); every function takes any leading batch shape.
"""

from __future__ import annotations

import numpy as np

from . import _task_kernels as _kernels

OBS_MARGIN = 1.0  # m beyond the workspace in the observation bounds (> cloth diagonal)
MAX_OBS_SPEED = 50.0  # m/s, bound (and clip) of the optional velocity observation


def observation(x: np.ndarray, v: np.ndarray | None, sphere: np.ndarray | None,
                low: np.ndarray, high: np.ndarray, time: np.ndarray | None = None,
                material: np.ndarray | None = None, target: np.ndarray | None = None) -> np.ndarray:
    """Flattened float32 observation: positions (row-major particles, xyz), then optionally
    velocities, the target drape (``target``: (N, 3) shared or (..., N, 3) per cloth), the
    sphere (centre xyz, radius: (4,) or (..., 4)), the material parameters (a scene
    variation's, (..., 10)) and the elapsed fraction of the episode ``time`` (shape
    ``x.shape[:-2]``); clipped to the space bounds (one compiled pass; the same values as
    ``np.clip`` of the concatenation in float64, cast to float32)."""
    x = np.asarray(x, dtype=np.float64)
    lead = x.shape[:-2]
    xs = np.ascontiguousarray(x).reshape(-1, *x.shape[-2:])
    k = xs.shape[0]

    def rows(a, width):  # (1 or k, width) float64
        a = np.asarray(a, dtype=np.float64)
        return np.ascontiguousarray(a.reshape(-1, width) if a.size == width or a.shape[:-1] == lead
                                    else np.broadcast_to(a, (*lead, width)).reshape(-1, width))

    vs = None if v is None else np.ascontiguousarray(np.asarray(v, dtype=np.float64)).reshape(k, -1)
    goal = None if target is None else rows(np.reshape(target, (*np.shape(target)[:-2], -1)), xs.shape[-2] * 3)
    sp = None if sphere is None else rows(sphere, 4)
    mat = None if material is None else rows(material, np.shape(material)[-1])
    tm = None if time is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(time, dtype=np.float64), lead)).reshape(k, 1)
    xs = xs.reshape(k, -1)
    width = xs.shape[1] * (1 + (vs is not None) + (goal is not None)) + (0 if sp is None else 4) \
        + (0 if mat is None else mat.shape[1]) + (0 if tm is None else 1)
    low, high = np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)
    if low.shape != (width,) or high.shape != (width,):
        raise ValueError(f"low and high must have shape ({width},), got {low.shape} and {high.shape}")
    out = np.empty((k, width), dtype=np.float32)
    _kernels.observation(xs, vs, goal, sp, mat, tm, low, high, out)
    return out.reshape(*lead, width)


def observation_bounds(cfg, with_velocity: bool, with_sphere: bool, with_time: bool = False,
                       sphere_bounds=None, material_bounds=None, with_target: bool = False):
    """(low, high) float32: workspace ± OBS_MARGIN for positions and the target drape (z ≥ -0.01:
    the ground), ±MAX_OBS_SPEED for velocities; the sphere (centre, radius) within ``sphere_bounds`` (low,
    high) of a variation space, else constant; ``material_bounds`` (low, high) if given; time in
    [0, 1]."""
    n = cfg.n_particles
    lo = np.asarray(cfg.workspace_low) - OBS_MARGIN
    hi = np.asarray(cfg.workspace_high) + OBS_MARGIN
    lo[2] = -0.01
    low, high = [np.tile(lo, n)], [np.tile(hi, n)]
    if with_velocity:
        low.append(np.full(3 * n, -MAX_OBS_SPEED))
        high.append(np.full(3 * n, MAX_OBS_SPEED))
    if with_target:
        low.append(np.tile(lo, n))
        high.append(np.tile(hi, n))
    if with_sphere:
        if sphere_bounds is None:
            c = np.array([*cfg.sphere_center, cfg.sphere_radius])
            sphere_bounds = (c - 1e-3, c + 1e-3)
        low.append(np.asarray(sphere_bounds[0]) - 1e-3)
        high.append(np.asarray(sphere_bounds[1]) + 1e-3)
    if material_bounds is not None:
        low.append(np.asarray(material_bounds[0]) - 1e-3)
        high.append(np.asarray(material_bounds[1]) + 1e-3)
    if with_time:
        low.append(np.zeros(1))
        high.append(np.ones(1))
    return (np.concatenate(low).astype(np.float32), np.concatenate(high).astype(np.float32))


def sphere_frame(obs: np.ndarray, spheres: np.ndarray, n: int, starts=(0,)) -> np.ndarray:
    """``obs_frame="sphere"``: particle x, y (the ``3n`` entries from each of ``starts``: the
    positions, and the target drape if observed) measured from the sphere centre's x, y, in
    place. A sphere moved on the ground then moves the drape it asks for by the same offset in
    world coordinates but not in these, which is what a policy should generalise over.
    ``spheres`` (..., 4) matches ``obs`` (..., W) float32."""
    c = np.asarray(spheres, dtype=np.float32)
    for s in starts:
        obs[..., s:s + 3 * n:3] -= c[..., 0:1]
        obs[..., s + 1:s + 3 * n:3] -= c[..., 1:2]
    return obs
