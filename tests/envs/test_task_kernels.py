"""The compiled task metrics (cloth_env/envs/_task_kernels.py) against the NumPy formulas they
replaced (tests/naive.py), bit for bit: drape distance, coverage, strain, the whole evaluate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests import naive
from cloth_env._versions import V1_SCENE
from cloth_env.envs import _task_kernels as kernels
from cloth_env.envs import objectives, observation, task

SMALL = dict(rows=6, cols=6, max_force=4.5, reference_steps=40)


def _exact(new, old, name=""):
    new, old = np.asarray(new), np.asarray(old)
    assert new.shape == old.shape and new.dtype == old.dtype, (name, new.shape, old.shape, new.dtype, old.dtype)
    assert np.array_equal(new, old, equal_nan=new.dtype.kind == "f"), (name, new, old)


def _states(cfg, count, rng):
    """Cloths around the target drape (on the sphere) and the hanging start, at noise scales from
    1e-6 to 0.1 m, so coverage cells are hit and missed near every threshold."""
    target = task.reference_drape(cfg)
    start = task.settled_state(cfg).x
    scales = np.geomspace(1e-6, 0.1, count)
    base = np.where((np.arange(count) % 3 == 0)[:, None, None], start[None], target[None])
    return base + rng.normal(size=(count, *target.shape)) * scales[:, None, None]


@pytest.mark.parametrize("scene", [{}, V1_SCENE, SMALL], ids=["v0", "v1", "6x6"])
def test_metrics_equal_numpy_bit_for_bit(scene):
    cfg = task.TaskConfig(**scene)
    m = task.build_scene(cfg).model
    rng = np.random.default_rng(0)
    x = _states(cfg, 48, rng)
    alive = (rng.uniform(size=(48, m.n_springs)) > 0.05).astype(np.float64)
    ref = task.reference_drape(cfg)
    dirs = objectives.cap_directions()
    margin = 0.75 * cfg.size / (cfg.cols - 1)
    centers = np.asarray(cfg.sphere_center) + rng.uniform(-0.02, 0.02, (48, 3))
    radii = cfg.sphere_radius + rng.uniform(-0.01, 0.01, 48)
    _exact(task.mean_distance(x, ref), naive.task_mean_distance(x, ref), "distance")
    _exact(task.mean_distance(x, x[::-1]), naive.task_mean_distance(x, x[::-1]), "distance per cloth")
    _exact(task.max_strain(x, alive, m.springs, m.rest_length),
           naive.task_max_strain(x, alive, m.springs, m.rest_length), "strain")
    for c, r in ((cfg.sphere_center, cfg.sphere_radius), (centers, radii)):
        cov = task.sphere_coverage(x, c, r, margin, dirs)
        _exact(cov, naive.task_sphere_coverage(x, c, r, margin, dirs), "coverage")
    assert cov.max() > 0.05 and cov.min() == 0.0  # both draped and hanging cloths are in the sample
    for i in range(3):  # one cloth, no batch axis
        _exact(task.mean_distance(x[i], ref), naive.task_mean_distance(x[i], ref))
        _exact(task.max_strain(x[i], alive[i], m.springs, m.rest_length),
               naive.task_max_strain(x[i], alive[i], m.springs, m.rest_length))
        _exact(task.sphere_coverage(x[i], centers[i], radii[i], margin, dirs),
               naive.task_sphere_coverage(x[i], centers[i], radii[i], margin, dirs))


def test_mean_distance_follows_numpy_pairwise_summation_at_any_size():
    # Sizes around NumPy's blocks (8 accumulators, 128-value leaves, halves rounded to 8) and a
    # deep split; heavy-tailed magnitudes make any other summation order show in the last bit.
    rng = np.random.default_rng(1)
    for n in (1, 3, 7, 8, 9, 15, 16, 17, 127, 128, 129, 135, 136, 255, 256, 257, 1000, 4099):
        x = rng.standard_cauchy((20, n, 3))
        ref = rng.normal(size=(n, 3))
        _exact(task.mean_distance(x, ref), naive.task_mean_distance(x, ref), f"n={n}")
    a = np.abs(rng.standard_cauchy(4099))
    assert kernels._pairwise_sum(a, a.size, np.empty((64, 3), np.int64)) == np.add.reduce(a)


def test_broadcast_shapes_as_numpy():
    cfg = task.TaskConfig(**SMALL)
    m = task.build_scene(cfg).model
    rng = np.random.default_rng(2)
    x = _states(cfg, 12, rng).reshape(3, 4, m.n_particles, 3)
    _exact(task.mean_distance(x[1:], x[:1]), naive.task_mean_distance(x[1:], x[:1]))  # variations.py's use
    alive = np.ones(m.n_springs)
    _exact(task.max_strain(x, alive, m.springs, m.rest_length),
           naive.task_max_strain(x, alive, m.springs, m.rest_length))
    dirs = objectives.cap_directions()
    c = np.asarray(cfg.sphere_center) + rng.uniform(-0.02, 0.02, (4, 3))
    _exact(task.sphere_coverage(x, c, 0.1, 0.05, dirs), naive.task_sphere_coverage(x, c, 0.1, 0.05, dirs))
    _exact(task.sphere_coverage(x[0, 0], c, np.full(4, 0.1), 0.05, dirs),
           naive.task_sphere_coverage(x[0, 0], c, np.full(4, 0.1), 0.05, dirs))


def test_nan_states_propagate_as_numpy():
    cfg = task.TaskConfig(**SMALL)
    m = task.build_scene(cfg).model
    x = _states(cfg, 4, np.random.default_rng(3))
    x[1, 5, 2] = np.nan
    x[2, :, :] = np.inf
    alive = np.ones((4, m.n_springs))
    ref = task.reference_drape(cfg)
    dirs = objectives.cap_directions()
    _exact(task.mean_distance(x, ref), naive.task_mean_distance(x, ref))
    with np.errstate(invalid="ignore"):
        _exact(task.max_strain(x, alive, m.springs, m.rest_length),
               naive.task_max_strain(x, alive, m.springs, m.rest_length))
        _exact(task.sphere_coverage(x, cfg.sphere_center, cfg.sphere_radius, 0.05, dirs),
               naive.task_sphere_coverage(x, cfg.sphere_center, cfg.sphere_radius, 0.05, dirs))


def test_coverage_on_the_cell_boundary_is_flagged_and_decided_by_numpy():
    # A particle exactly cell_deg away from a cap direction: the dot product equals the threshold
    # up to rounding, which BLAS (FMA) and the kernel may round differently.
    dirs = objectives.cap_directions()
    cos_cell = math.cos(math.radians(12.0))
    k = 7
    axis = np.cross(dirs[k], [0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    a = math.radians(12.0)
    u = dirs[k] * math.cos(a) + np.cross(axis, dirs[k]) * math.sin(a)  # Rodrigues, axis ⟂ dirs[k]
    c = np.array([0.25, 0.22, 0.12])
    x = np.repeat((c + 0.12 * u)[None, None], 2, 0) + np.zeros((2, 5, 3))
    x[1] += 1.0  # far away: no ambiguity
    out, amb = np.empty(2), np.zeros(2, dtype=bool)
    kernels.sphere_coverage(x, c[None], np.array([0.13]), dirs, cos_cell, out, amb)
    assert amb.tolist() == [True, False]
    _exact(task.sphere_coverage(x, c, 0.12, 0.01, dirs), naive.task_sphere_coverage(x, c, 0.12, 0.01, dirs))


@pytest.mark.parametrize("scene", [{}, V1_SCENE], ids=["v0", "v1"])
def test_evaluate_equals_numpy_and_single_equals_batch(scene):
    cfg = task.TaskConfig(**scene)
    m = task.build_scene(cfg).model
    rng = np.random.default_rng(4)
    b = 24
    x = _states(cfg, b, rng)
    alive = np.ones((b, m.n_springs))
    handle = task.handle_springs(m.springs, m.handle)
    alive[3, handle] = 0.0  # handle torn off
    alive[4, :: 7] = 0.0  # many springs torn
    torn_step, torn_total = rng.integers(0, 3, b), rng.integers(0, 200, b)
    prev = np.where(rng.uniform(size=b) < 0.2, np.nan, rng.uniform(0, 0.2, b))
    args = (x, alive, torn_step, torn_total, cfg, task.reference_drape(cfg), m.springs, m.rest_length,
            handle, objectives.cap_directions(), prev)
    spheres = (np.asarray(cfg.sphere_center) + rng.uniform(-0.02, 0.02, (b, 3)),
               cfg.sphere_radius + rng.uniform(-0.01, 0.01, b))
    for extra in ((), spheres):
        new, old = task.evaluate(*args, *extra), naive.task_evaluate(*args, *extra)
        assert new.keys() == old.keys()
        for key in old:
            _exact(new[key], old[key], key)
        assert new["destroyed"][3] and new["coverage"].max() > 0.3
    fast = task.BatchMetrics(cfg, m.springs, m.rest_length, handle, objectives.cap_directions())
    new = fast(x, alive, torn_step, torn_total, np.repeat(task.reference_drape(cfg)[None], b, 0), prev,
               *spheres)
    old = task.evaluate(*args, *spheres)
    for key in old:  # the vector env's checked-once path
        _exact(new[key], old[key], key)
    for i in (0, 3, 17):  # the single env's call: no batch axis
        one = task.evaluate(x[i], alive[i], torn_step[i], torn_total[i], cfg, task.reference_drape(cfg),
                            m.springs, m.rest_length, handle, objectives.cap_directions(), prev[i],
                            spheres[0][i], spheres[1][i])
        ref = naive.task_evaluate(x[i], alive[i], torn_step[i], torn_total[i], cfg, task.reference_drape(cfg),
                                  m.springs, m.rest_length, handle, objectives.cap_directions(), prev[i],
                                  spheres[0][i], spheres[1][i])
        for key in ref:
            assert np.asarray(one[key]).item() == np.asarray(ref[key]).item(), key


def test_bad_shapes_raise_instead_of_reading_out_of_bounds():
    cfg = task.TaskConfig(**SMALL)
    m = task.build_scene(cfg).model
    x = np.zeros((2, m.n_particles, 3))
    with pytest.raises(ValueError, match="reference"):
        task.mean_distance(x, np.zeros((m.n_particles + 1, 3)))
    with pytest.raises(ValueError, match="springs"):
        task.max_strain(x, np.ones(m.n_springs), m.springs + m.n_particles, m.rest_length)
    with pytest.raises(ValueError, match="alive"):
        task.max_strain(x, np.ones(m.n_springs - 1), m.springs, m.rest_length)
    with pytest.raises(ValueError, match="directions"):
        task.sphere_coverage(x, cfg.sphere_center, 0.1, 0.01, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="handle_mask"):
        task.evaluate(x, np.ones((2, m.n_springs)), 0, 0, cfg, x[0], m.springs, m.rest_length,
                      np.ones(3, bool), objectives.cap_directions())


@pytest.mark.parametrize("lead", [(), (5,)], ids=["single", "batch"])
def test_observation_equals_numpy_concatenate_and_clip(lead):
    rng = np.random.default_rng(1)
    x = rng.normal(0, 2, (*lead, 9, 3))
    v = rng.normal(0, 80, (*lead, 9, 3))
    x.flat[3] = np.nan  # NaN stays NaN, as np.clip
    for parts in range(128):  # every combination of the optional parts, shared or per-cloth rows
        vel = v if parts & 1 else None
        sphere = (rng.normal(0, 1, (*lead, 4)) if parts & 8 else rng.normal(0, 1, 4)) if parts & 2 else None
        material = rng.normal(0, 1, 10) if parts & 4 else None
        time = rng.uniform(-0.5, 1.5, lead) if parts & 16 else None
        target = (rng.normal(0, 2, (*lead, 9, 3)) if parts & 64 else rng.normal(0, 2, (9, 3))) \
            if parts & 32 else None
        width = 27 * (1 + (vel is not None) + (target is not None)) + 4 * (sphere is not None) \
            + 10 * (material is not None) + (time is not None)
        low = rng.uniform(-2, -0.5, width).astype(np.float32)
        high = rng.uniform(0.5, 2, width).astype(np.float32)
        _exact(observation.observation(x, vel, sphere, low, high, time, material, target),
               naive.task_observation(x, vel, sphere, low, high, time, material, target), f"parts {parts}")
    with pytest.raises(ValueError, match="low and high"):
        observation.observation(x, None, None, low[:3], high[:3])


def test_action_to_velocity_equals_the_numpy_formula():
    cfg = task.TaskConfig()
    rng = np.random.default_rng(2)
    lo, hi = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    handle = rng.uniform(lo - 0.05, hi + 0.05, (400, 3))  # near and beyond every wall
    handle[:50] = rng.uniform(lo, lo + 0.02, (50, 3))
    action = rng.uniform(-1.6, 1.6, (400, 3))
    ref = task.clip_handle_velocity(handle, np.clip(action, -1.0, 1.0) * cfg.max_handle_speed, cfg)
    _exact(task.action_to_velocity(action, handle, cfg), ref)
    _exact(task.action_to_velocity(action[0], handle[0], cfg), ref[0])  # one env: (3,)
    assert (ref != np.clip(action, -1, 1) * cfg.max_handle_speed).any()  # walls were hit
