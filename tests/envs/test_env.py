"""ClothDrag-v0: Gymnasium/SB3 conformance, determinism, state restore, safety of obs and reward.

Most tests use a 6 × 6 cloth (same task, ~30× cheaper per step); the default 16 × 16 scene is
exercised by the checkers and the baseline comparison.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401
from cloth_env.envs import ClothDragEnv, objectives, task
from cloth_env.sim import StepInfo

# max_force is per spring: 6 × 6 springs are 3× longer than 16 × 16 ones, so the same tension
# loads each with more force; 4.5 N keeps the small task's reference drape tear-free.
SMALL = dict(rows=6, cols=6, max_force=4.5)


def small(**kw):
    return gym.make("ClothDrag-v0", **SMALL, **kw)


def rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_registration_and_spec():
    """What the registered id gives (not what gym.spec stores): an episode that is truncated at
    step 150 and not before, render_fps = 1/dt, positions in, a unit box out. (make_vec's
    vector entry point: tests/envs/test_vector.py.)"""
    env = small()
    assert env.unwrapped.metadata["render_fps"] == 20
    assert env.observation_space.shape == (6 * 6 * 3,)
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    env.reset(seed=0)
    for t in range(1, 151):  # holding still: nothing terminates the episode before the limit
        _, _, terminated, truncated, _ = env.step(np.zeros(3, np.float32))
        assert not terminated and truncated == (t == 150), t
    env.close()


@pytest.mark.parametrize("env_id,kw", [
    ("ClothDrag-v0", {}),
    ("ClothDrag-v0", {**SMALL, "observe_velocities": True, "observe_sphere": True, "render_mode": "rgb_array"}),
    ("ClothDrag-v1", {}),
    ("ClothDrag-v1", {"variations": "test", "num_variations": 4, "observe_material": True}),
], ids=["v0", "v0-options", "v1", "v1-variations"])
def test_gymnasium_and_sb3_checkers_no_warnings(env_id, kw, variations_cache, monkeypatch):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    with warnings.catch_warnings():  # gymnasium's hint that v1 exists is the one expected warning
        warnings.filterwarnings("ignore", message=".*out of date", category=DeprecationWarning)
        envs = gym.make(env_id, **kw), gym.make(env_id, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(envs[0].unwrapped)
        sb3_check(envs[1], warn=True)


def test_same_seed_same_trajectory_and_in_fresh_process():
    actions = np.random.default_rng(0).uniform(-1, 1, (15, 3)).astype(np.float32)
    a, ra = rollout(small(), actions, seed=3)
    b, rb = rollout(small(), actions, seed=3)
    c, _ = rollout(small(), actions, seed=4)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert not np.array_equal(a[0], c[0])  # the seed changes the start state
    code = ("import numpy as np, gymnasium as gym, sys\n"
            "env = gym.make('cloth_env:ClothDrag-v0', rows=6, cols=6, max_force=4.5)\n"  # no prior import
            "acts = np.random.default_rng(0).uniform(-1, 1, (15, 3)).astype(np.float32)\n"
            "obs, _ = env.reset(seed=3); out = [obs]\n"
            "for x in acts: out.append(env.step(x)[0])\n"
            "sys.stdout.write(np.array(out).tobytes().hex())\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert bytes.fromhex(res.stdout) == a.tobytes()


def test_reset_options_set_the_start_exactly():
    env = small()
    n = 36
    opts = {"handle_offset": (0.01, -0.01, 0.0), "velocity_noise": np.zeros((n, 3))}
    o1, _ = env.reset(seed=1, options=opts)
    o2, _ = env.reset(seed=2, options=opts)
    assert np.array_equal(o1, o2)
    h = env.unwrapped.model.handle
    start = env.unwrapped.cfg.handle_start + (0.01, -0.01, 0.0)
    np.testing.assert_allclose(o1[3 * h:3 * h + 3], start, atol=1e-6)
    with pytest.raises(ValueError, match="handle_offset"):
        env.reset(options={"handle_offset": (1.0, 0, 0)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"offset": 0})


def test_pickle_round_trip_continues_identically():
    env = small()
    env.reset(seed=5)
    for _ in range(3):
        env.step(np.array([0.1, 0.2, 0.0], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        a = np.array([0.0, 0.3, -0.2], np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


def test_get_state_set_state_replay_is_bit_for_bit_with_gusts():
    env = ClothDragEnv(**SMALL, wind=(0.0, 0.3, 0.0), gust_std=0.2)
    env.reset(seed=7)
    rng = np.random.default_rng(1)
    for _ in range(4):
        env.step(rng.uniform(-0.3, 0.3, 3).astype(np.float32))
    saved = env.get_state()
    actions = rng.uniform(-1, 1, (10, 3)).astype(np.float32)
    first = [env.step(a) for a in actions]
    env.reset(seed=99)  # scramble everything, then restore
    env.set_state(saved)
    second = [env.step(a) for a in actions]
    for (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) in zip(first, second):
        assert np.array_equal(o1, o2) and r1 == r2 and t1 == t2 and i1 == i2
    with pytest.raises(ValueError, match="get_state"):
        env.set_state({"cloth": saved["cloth"]})


def test_make_vec_sync_equals_async():
    actions = np.random.default_rng(2).uniform(-1, 1, (12, 2, 3)).astype(np.float32)
    results = []
    for mode in ("sync", "async"):
        venv = gym.make_vec("ClothDrag-v0", num_envs=2, vectorization_mode=mode, **SMALL)
        obs, _ = venv.reset(seed=11)
        traj = [obs]
        for a in actions:
            obs, r, term, trunc, _ = venv.step(a)
            traj += [obs, r, term, trunc]
        venv.close()
        results.append(traj)
    for x, y in zip(*results):
        assert np.array_equal(x, y)


def test_sb3_subproc_vec_env_spawn():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # Spawned workers start from scratch: the "module:" prefix makes gym.make import cloth_env there.
    venv = make_vec_env("cloth_env:ClothDrag-v0", n_envs=1, seed=0, env_kwargs=SMALL, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"})
    try:
        obs = venv.reset()
        assert obs.shape == (1, 108)
        for _ in range(3):
            obs, rew, done, infos = venv.step(np.zeros((1, 3), np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        assert "drape_score" in infos[0]
    finally:
        venv.close()


def _policies(rng):
    yield "random", lambda t: rng.uniform(-1, 1, 3)
    for s in (-1.0, 1.0):
        yield f"const{s}", lambda t, s=s: np.full(3, s)
    yield "alternating", lambda t: np.full(3, 1.0 if t % 2 else -1.0)
    yield "yank", lambda t: np.array([-1.0, 1.0, -1.0])  # full speed away from the pin


def test_obs_finite_in_space_and_reward_is_sum_of_terms_under_extreme_actions():
    env = small(max_episode_steps=40)
    rng = np.random.default_rng(3)
    ended_destroyed = 0
    for ep, (name, pol) in enumerate([*_policies(rng), *_policies(rng)]):  # two episodes each
        obs, info = env.reset(seed=ep)
        assert env.observation_space.contains(obs)
        for t in range(40):
            obs, r, term, trunc, info = env.step(pol(t).astype(np.float32))
            assert np.all(np.isfinite(obs)) and np.isfinite(r), name
            assert env.observation_space.contains(obs), name
            assert r == info["reward_drape"] + info["reward_tear"], name
            assert info["reward_tear"] == -env.unwrapped.cfg.tear_penalty * info["torn"]
            h = env.unwrapped.state.x[env.unwrapped.model.handle]
            cfg = env.unwrapped.cfg
            assert np.all(h >= np.array(cfg.workspace_low) - 1e-9) and np.all(h <= np.array(cfg.workspace_high) + 1e-9)
            if term or trunc:
                ended_destroyed += bool(info["destroyed"])
                break
    assert ended_destroyed >= 1  # yanking tears the cloth apart


def test_reward_scale_shapes_the_reward_not_the_drape_score():
    acts = [np.array([0.3, 0.5, 0.4], np.float32)] * 6
    plain, sharp = small(), small(reward_scale=0.01)
    for env in (plain, sharp):
        env.reset(seed=4)
    for a in acts:
        _, r0, *_, i0 = plain.step(a)
        _, r1, *_, i1 = sharp.step(a)
        assert i0["drape_score"] == i1["drape_score"]  # same physics, same metric
        assert r0 == i0["drape_score"] + i0["reward_tear"]  # default: the reward is the score
        assert i1["reward_drape"] == pytest.approx(np.exp(-i1["drape_distance"] / 0.01), rel=1e-12)
        assert i1["reward_drape"] < i1["drape_score"]
    with pytest.raises(ValueError, match="reward_scale"):
        ClothDragEnv(reward_scale=0.0)


def test_log_reward_pays_each_halving_of_the_distance_the_same():
    env = small(reward_mode="log", progress_epsilon=1e-3)
    _, info = env.reset(seed=4)
    for a in [np.array([0.3, 0.5, 0.4], np.float32)] * 4:
        _, r, *_, info = env.step(a)
        d = info["drape_distance"]
        assert r == info["reward_drape"] + info["reward_tear"]
        assert info["reward_drape"] == pytest.approx(np.log(0.05 / (d + 1e-3)), rel=1e-12)
        assert info["drape_score"] == pytest.approx(np.exp(-d / 0.05), rel=1e-12)
    terms = objectives.reward_terms(np.array([0.039, 0.019, 0.009]), np.zeros(3), env.unwrapped.cfg)
    np.testing.assert_allclose(np.diff(terms["reward_drape"]), np.log(2.0), rtol=1e-12)


@pytest.mark.parametrize("mode", ["progress", "log_progress"])
def test_progress_rewards_add_up_to_the_change_of_the_final_state(mode):
    """Potential-based: the drape terms of an episode telescope, so only where it ends counts."""
    env = small(reward_mode=mode, reward_scale=0.02, progress_epsilon=2e-3, max_episode_steps=12)
    _, info = env.reset(seed=5)
    d = [info["drape_distance"]]
    assert info["reward_drape"] == 0.0  # nothing has changed at reset
    total = 0.0
    for t in range(12):
        _, r, term, trunc, info = env.step(np.array([0.4, 0.6, 0.2 - 0.05 * t], np.float32))
        assert r == info["reward_drape"] + info["reward_tear"]
        total += info["reward_drape"]
        d.append(info["drape_distance"])
        if mode == "progress":  # per step too: potential after minus potential before
            assert info["reward_drape"] == pytest.approx(np.exp(-d[-1] / 0.02) - np.exp(-d[-2] / 0.02), abs=1e-12)
        assert info["drape_score"] == pytest.approx(np.exp(-d[-1] / 0.05), rel=1e-12)  # metric unchanged
    assert trunc and abs(d[-1] - d[0]) > 1e-3
    expect = (np.exp(-d[-1] / 0.02) - np.exp(-d[0] / 0.02) if mode == "progress"
              else np.log((d[0] + 2e-3) / (d[-1] + 2e-3)))
    assert total == pytest.approx(expect, rel=1e-9, abs=1e-12)
    with pytest.raises(ValueError, match="reward_mode"):
        ClothDragEnv(reward_mode="final")
    with pytest.raises(ValueError, match="progress_epsilon"):
        ClothDragEnv(reward_mode="log_progress", progress_epsilon=0.0)


def test_horizon_terminates_and_observe_time_appends_the_elapsed_fraction():
    env = small(horizon=4, observe_time=True, reward_mode="progress")
    plain = small()
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 1
    obs, _ = env.reset(seed=1)
    obs0, _ = plain.reset(seed=1)
    assert obs[-1] == 0.0 and np.array_equal(obs[:-1], obs0)  # same cloth, time appended
    a = np.array([0.1, 0.2, 0.0], np.float32)
    for t in range(1, 5):
        obs, r, term, trunc, info = env.step(a)
        obs0, r0, *_ = plain.step(a)
        assert obs[-1] == pytest.approx(t / 4) and env.observation_space.contains(obs)
        assert np.array_equal(obs[:-1], obs0)
        assert term == (t == 4) and not trunc  # a termination: nothing to bootstrap past the end
    blind = small(horizon=3)  # the same termination, without the time entry
    obs, _ = blind.reset(seed=1)
    assert blind.observation_space == plain.observation_space
    assert [blind.step(a)[2] for _ in range(3)] == [False, False, True]
    with pytest.raises(ValueError, match="horizon"):
        ClothDragEnv(horizon=0)
    with pytest.raises(ValueError, match="observe_time=True needs a horizon"):
        ClothDragEnv(observe_time=True)


def test_progress_reward_survives_get_and_set_state():
    env = small(reward_mode="log_progress")
    env.reset(seed=2)
    a = np.array([0.2, 0.5, 0.1], np.float32)
    for _ in range(3):
        env.step(a)
    saved = env.unwrapped.get_state()
    first = [env.step(a)[1] for _ in range(3)]
    env.unwrapped.set_state(saved)
    assert [env.step(a)[1] for _ in range(3)] == first


def test_bad_actions_and_arguments_raise():
    env = small()
    env.reset(seed=0)
    for bad in ([np.nan, 0, 0], [0, np.inf, 0]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))
    # Out-of-range actions are clipped, not rejected: 5 behaves like 1.
    env.reset(seed=0)
    o5 = env.step(np.full(3, 5.0, np.float32))[0]
    env.reset(seed=0)
    o1 = env.step(np.ones(3, np.float32))[0]
    assert np.array_equal(o5, o1)
    own = ClothDragEnv(**SMALL, target=np.zeros((36, 3)))  # a user-given target drape
    obs, info = own.reset(seed=0)
    assert info["drape_distance"] == pytest.approx(np.linalg.norm(obs.reshape(-1, 3), axis=1).mean(), rel=1e-6)
    with pytest.raises(ValueError, match="target"):
        ClothDragEnv(**SMALL, target=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="unknown ClothDrag argument"):
        ClothDragEnv(bogus=1)
    with pytest.raises(ValueError, match="max_handle_speed"):
        ClothDragEnv(max_handle_speed=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        ClothDragEnv(render_mode="ascii")
    with pytest.raises(ValueError, match="workspace"):
        ClothDragEnv(workspace_low=(0, 0, -1.0))


def test_instability_terminates_with_finite_obs_and_reward():
    env = ClothDragEnv(**SMALL)
    env.reset(seed=0)
    good, *_ = env.step(np.zeros(3, np.float32))
    real_step = env.solver.step

    def exploding(state, state_out=None, control=None):
        real_step(state, state_out, control)
        state.x[3] = np.nan
        return StepInfo(torn=np.zeros(1, np.int64), finite=np.array([False]), substeps=1)

    env.solver.step = exploding
    obs, r, term, trunc, info = env.step(np.zeros(3, np.float32))
    assert term and info["instability"] and r == 0.0
    assert np.array_equal(obs, good) and all(np.isfinite(v) for v in info.values() if isinstance(v, float))
    obs, r, term, *_ = env.step(np.zeros(3, np.float32))  # stepping on stays safe
    assert term and np.array_equal(obs, good) and r == 0.0


def test_scripted_beats_random_zero_and_too_fast_on_the_default_task():
    from agents.baselines import ConstantPolicy, RandomPolicy, ScriptedPolicy, run_episode

    env = gym.make("ClothDrag-v0")
    scripted = run_episode(env, ScriptedPolicy(env), seed=0)
    rand = run_episode(env, RandomPolicy(env, seed=0), seed=0)
    zero = run_episode(env, ConstantPolicy(np.zeros(3)), seed=0)
    fast = run_episode(env, ScriptedPolicy(env, speed=env.unwrapped.cfg.max_handle_speed), seed=0)
    assert scripted["torn"] == 0 and scripted["success"] == 1.0 and scripted["coverage"] > 0.6
    assert scripted["return"] > 5 * max(rand["return"], zero["return"], fast["return"], 1.0)
    assert rand["success"] == zero["success"] == fast["success"] == 0.0
    assert fast["torn"] > scripted["torn"]  # yanking the drape tears the stretched pin edge


def test_batched_task_functions_match_single():
    cfg = task.TaskConfig(**SMALL)
    env = ClothDragEnv(**SMALL)
    m = env.model
    xs = np.stack([env.reset(seed=s)[0].reshape(-1, 3).astype(np.float64) for s in range(3)])
    alive = np.ones((3, m.n_springs))
    alive[1, task.handle_springs(m.springs, m.handle)] = 0.0
    batch = task.evaluate(xs, alive, np.array([0, 2, 0]), np.array([0, 5, 0]), cfg, env.target,
                          m.springs, m.rest_length, env._handle_mask, env._directions)
    for i in range(3):
        one = task.evaluate(xs[i], alive[i], [0, 2, 0][i], [0, 5, 0][i], cfg, env.target, m.springs,
                            m.rest_length, env._handle_mask, env._directions)
        for k in one:
            np.testing.assert_allclose(batch[k][i], one[k], rtol=0, atol=0, err_msg=k)
    assert batch["destroyed"].tolist() == [False, True, False]  # handle torn off in cloth 1
    h = np.array([cfg.handle_start, cfg.handle_start])
    h[0, 0] = cfg.workspace_high[0] - 0.03
    v = task.action_to_velocity(np.array([[1.0, 0, 0], [0, 0, -1.0]]), h, cfg)
    assert v[0, 0] == pytest.approx(0.03 / cfg.dt)  # stops at the wall
    assert v[1, 2] == -cfg.max_handle_speed


def test_rgb_array_render_and_keyboard_play_headless(monkeypatch):
    env = gym.make("ClothDrag-v0", **SMALL, render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    assert pickle.loads(pickle.dumps(env.unwrapped)).render().shape == frame.shape  # renderer not pickled
    env.close()
    from cloth_env import play

    monkeypatch.setattr(sys, "argv", ["play"])
    assert play.main(["--max-frames", "3"]) == 0
