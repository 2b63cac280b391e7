"""ClothDragVectorEnv: same trajectories as SyncVectorEnv over the single env, Gymnasium semantics.

6 × 6 cloths and short episodes keep this cheap; wind gusts exercise the per-sub-env generators, a
low ``destroy_fraction`` gives terminations at different steps (staggered autoresets), and NaN
injected into one cloth exercises the instability path.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401
from cloth_env.envs.vector import ClothDragVectorEnv

KW = dict(rows=6, cols=6, wind=(0.0, 0.3, 0.0), gust_std=0.2, destroy_fraction=0.02)
TOL = 1e-5  # absolute, on observations, rewards and float infos (measured: bit-identical, 0.0)


def pair(n, steps, **kw):
    kw = {**KW, **kw}
    native = gym.make_vec("ClothDrag-v0", n, vectorization_mode="vector_entry_point", max_episode_steps=steps, **kw)
    sync = gym.make_vec("ClothDrag-v0", n, vectorization_mode="sync", max_episode_steps=steps, **kw)
    return native, sync


def assert_same_infos(a: dict, b: dict):
    assert set(a) == set(b)
    for k in b:
        assert a[k].dtype == b[k].dtype, (k, a[k].dtype, b[k].dtype)
        if a[k].dtype == np.float64:
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=TOL, err_msg=k)
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_make_vec_vector_entry_point_returns_native_env():
    # max_force=4.5: the 6×6 cloth's longer springs would tear the scripted target at 2.2 N.
    envs = gym.make_vec("ClothDrag-v0", 3, vectorization_mode="vector_entry_point", rows=6, cols=6,
                        max_force=4.5)
    assert isinstance(envs.unwrapped, ClothDragVectorEnv)
    assert envs.num_envs == 3 and envs.unwrapped.max_episode_steps == 150
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    single = gym.make("ClothDrag-v0", rows=6, cols=6, max_force=4.5)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (3, 6 * 6 * 3)
    envs.close()


# KW is deliberately tear-prone (that is what makes terminations happen), target included.
@pytest.mark.filterwarnings("ignore:ClothDrag.*tore in the scripted reference")
@pytest.mark.parametrize("extra", [{}, dict(reward_mode="log_progress", horizon=5, observe_time=True),
                                   dict(integrator="verlet"), dict(strain_limit=0.05, strain_limit_sweeps=3)],
                         ids=["default", "progress_horizon", "verlet", "strain_limit"])  # progress: needs the previous step
# (verlet: no per-cloth steps, so autoresets run the start motion on separate reset solvers)
def test_same_as_sync_vector_env_across_autoresets_terminations_and_instability(extra):
    n, steps = 4, 7
    native, sync = pair(n, steps, **extra)
    o1, i1 = native.reset(seed=11)
    o2, i2 = sync.reset(seed=11)
    np.testing.assert_allclose(o1, o2, rtol=0, atol=TOL)
    assert_same_infos(i1, i2)
    rng = np.random.default_rng(5)
    done_count = np.zeros(n, int)
    terminated_seen = np.zeros(n, bool)
    injected = False
    for t in range(40):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        a[1] = (1.0, 0.0, 0.3)  # sub-env 1 yanks the cloth away from the pin: tears, gets destroyed
        if t >= 23 and not injected and not native.unwrapped._autoreset[2]:
            injected = True  # sub-env 2 becomes non-finite in both (not in a step that resets it)
            native.unwrapped.state.x[2, 4, 0] = np.nan
            sync.envs[2].unwrapped.state.x[4, 0] = np.nan
        r1, r2 = native.step(a), sync.step(a)
        np.testing.assert_allclose(r1[0], r2[0], rtol=0, atol=TOL, err_msg=f"obs at step {t}")
        np.testing.assert_allclose(r1[1], r2[1], rtol=0, atol=TOL, err_msg=f"reward at step {t}")
        assert r1[1].dtype == r2[1].dtype == np.float64
        np.testing.assert_array_equal(r1[2], r2[2], err_msg=f"terminated at step {t}")
        np.testing.assert_array_equal(r1[3], r2[3], err_msg=f"truncated at step {t}")
        assert_same_infos(r1[4], r2[4])
        done_count += r1[2] | r1[3]
        terminated_seen |= r1[2]
        assert np.all(np.isfinite(r1[0])) and np.all(np.isfinite(r1[1]))
    assert done_count.min() >= 3  # several autoresets in every sub-env
    assert terminated_seen[1] and terminated_seen[2], terminated_seen  # destroyed, unstable
    # the start motion ran inside the batch call where the solver can, on reset solvers otherwise
    assert bool(native.unwrapped._reset_solvers) == (not native.unwrapped.solver.per_cloth_steps)
    native.close()
    sync.close()


def test_reset_mask_resets_only_the_masked_sub_envs_like_sync():
    native, sync = pair(3, 50)
    for env in (native, sync):
        env.reset(seed=0)
    a = np.full((3, 3), 0.3, dtype=np.float32)
    for _ in range(3):
        o_native, o_sync = native.step(a)[0], sync.step(a)[0]
    mask = np.array([False, True, False])
    o1, i1 = native.reset(options={"reset_mask": mask})
    o2, i2 = sync.reset(options={"reset_mask": mask.copy()})
    np.testing.assert_allclose(o1[mask], o2[mask], rtol=0, atol=TOL)
    np.testing.assert_array_equal(o1[~mask], o_native[~mask])  # the others are untouched
    assert_same_infos(i1, i2)
    assert i1["_step"].tolist() == [False, True, False]
    r1, r2 = native.step(a), sync.step(a)
    np.testing.assert_allclose(r1[0], r2[0], rtol=0, atol=TOL)
    np.testing.assert_array_equal(r1[4]["step"], [4, 1, 4])


def test_seed_s_gives_sub_env_i_the_single_env_of_seed_s_plus_i():
    envs = ClothDragVectorEnv(3, rows=6, cols=6, max_force=4.5)
    obs, _ = envs.reset(seed=7)
    for i in range(3):
        single = gym.make("ClothDrag-v0", rows=6, cols=6, max_force=4.5)
        o, _ = single.reset(seed=7 + i)
        np.testing.assert_array_equal(obs[i], o)
    assert envs.np_random_seed == (7, 8, 9)
    again, _ = envs.reset(seed=[7, None, 9])  # None keeps sub-env 1's generator: a new episode
    np.testing.assert_array_equal(again[[0, 2]], obs[[0, 2]])
    assert not np.array_equal(again[1], obs[1])


def test_bad_input_raises_value_error():
    with pytest.raises(ValueError, match="num_envs"):
        ClothDragVectorEnv(0, rows=6, cols=6, max_force=4.5)
    with pytest.raises(ValueError, match="max_episode_steps"):
        ClothDragVectorEnv(2, max_episode_steps=0, rows=6, cols=6, max_force=4.5)
    with pytest.raises(ValueError, match="rows"):
        ClothDragVectorEnv(2, rows=1)
    envs = ClothDragVectorEnv(2, rows=6, cols=6, max_force=4.5)
    with pytest.raises(gym.error.ResetNeeded):
        envs.step(np.zeros((2, 3)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.zeros(2, bool)})
    with pytest.raises(ValueError, match="seed"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset option"):
        envs.reset(options={"nope": 1})
    with pytest.raises(ValueError, match="render_mode"):
        ClothDragVectorEnv(2, render_mode="ascii", rows=6, cols=6, max_force=4.5)


def test_render_draws_sub_env_zero_like_the_single_env():
    native, sync = pair(2, 50, render_mode="rgb_array", render_size=(64, 48))
    native.reset(seed=1)
    sync.reset(seed=1)
    a = np.array([[0.5, 0.5, 0.2], [-0.5, 0.0, 0.0]], dtype=np.float32)
    native.step(a)
    sync.step(a)
    frame = native.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame, sync.render()[0])
    assert not np.array_equal(native.unwrapped.render_env(1), frame)
