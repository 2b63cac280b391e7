"""action_base="scripted": the action is a residual on the scripted plan (single env; the native
vector env against SyncVectorEnv is in test_variations.py)."""

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401
from cloth_env.envs import task

SMALL = dict(rows=6, cols=6)


def _pair(**kw):
    res = gym.make("ClothDrag-v1", action_base="scripted", residual_scale=0.04, **SMALL, **kw)
    plain = gym.make("ClothDrag-v1", **SMALL, **kw)
    return res, plain


def test_residual_equals_plan_plus_scaled_action():
    """A reference loop over the plain env: the plan drives a reference handle that starts at the
    real one and moves with the plan alone; the action puts the real handle 0.04 m × the clipped
    residual away from it, within the speed limit. The plan finishes whatever the residuals do."""
    res, plain = _pair()
    u = plain.unwrapped
    cfg, h = u.cfg, u.model.handle
    wps = task.scripted_waypoints(u.scene_config)
    rng = np.random.default_rng(0)
    finished = []
    for residuals in (np.zeros((60, 3)), rng.uniform(-1.5, 1.5, (60, 3)).astype(np.float32)):
        res.reset(seed=3)
        plain.reset(seed=3)
        index, ref = np.zeros((), np.int64), u.state.x[h].astype(np.float64)
        for r in residuals:
            base, index = task.scripted_action(ref, index, wps, cfg.scripted_speed, cfg)
            step = cfg.max_handle_speed * cfg.dt
            ref = ref + base * step
            a = np.clip((ref + 0.04 * np.clip(r.astype(np.float64), -1, 1) - u.state.x[h]) / step, -1, 1)
            s1, s2 = res.step(r), plain.step(a)
            for k in range(4):
                np.testing.assert_array_equal(s1[k], s2[k])
        finished.append(int(index) == len(wps))
    assert finished == [True, True]  # the plan reaches its last waypoint within 3 s either way


def test_zero_residual_replays_the_closed_loop_plan():
    """Zero residuals keep the reference handle on the real one: the same trajectory as the
    scripted controller planning from the real handle (the reference drape's), up to rounding."""
    res, plain = _pair()
    u = plain.unwrapped
    cfg, h = u.cfg, u.model.handle
    wps = task.scripted_waypoints(u.scene_config)
    res.reset(seed=4)
    plain.reset(seed=4)
    index = np.zeros((), np.int64)
    for _ in range(80):
        a, index = task.scripted_action(u.state.x[h], index, wps, cfg.scripted_speed, cfg)
        o1, o2 = res.step(np.zeros(3, np.float32))[0], plain.step(a)[0]
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.unwrapped._ep.plan_ref, u.state.x[h], rtol=0, atol=1e-9)


def test_residual_after_plan_ignores_actions_until_the_last_waypoint():
    """residual_after_plan: the plan alone (as zero residuals) until the reference handle has
    reached the last waypoint, then the same residuals as the plain residual env."""
    gated = gym.make("ClothDrag-v1", action_base="scripted", residual_scale=0.04, residual_after_plan=True, **SMALL)
    res, _ = _pair()
    k = len(res.unwrapped._plans[0])
    rng = np.random.default_rng(2)
    gated.reset(seed=5)
    res.reset(seed=5)
    done_at = None
    for t in range(90):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        done = int(res.unwrapped._ep.plan_index) == k
        s1, s2 = gated.step(a), res.step(a if done else np.zeros(3, np.float32))
        for j in range(4):
            np.testing.assert_array_equal(s1[j], s2[j], err_msg=f"item {j} at step {t}")
        if done and done_at is None:
            done_at = t
    assert done_at is not None and 20 < done_at < 80  # both phases were stepped
    with pytest.raises(ValueError, match="residual_after_plan"):
        gym.make("ClothDrag-v1", residual_after_plan=True, **SMALL)


def test_residual_after_plan_native_vector_env_equals_sync_vector_env():
    kw = dict(action_base="scripted", residual_scale=0.04, residual_after_plan=True, max_episode_steps=80, **SMALL)
    native = gym.make_vec("ClothDrag-v1", 2, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("ClothDrag-v1", 2, vectorization_mode="sync", **kw)
    np.testing.assert_array_equal(native.reset(seed=3)[0], sync.reset(seed=3)[0])
    rng = np.random.default_rng(4)
    moved = False
    for t in range(80):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        for j in range(4):
            np.testing.assert_array_equal(r1[j], r2[j], err_msg=f"item {j} at step {t}")
        moved |= bool((native.unwrapped._ep.plan_index == 3).any())
    assert moved


def test_zero_residual_reaches_the_target():
    res = gym.make("ClothDrag-v1", action_base="scripted")  # the benchmark's nominal scene
    res.reset(seed=1)
    for _ in range(150):
        *_, term, trunc, info = res.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert info["drape_score"] > 0.9 and info["torn_total"] == 0


def test_variation_scenes_use_their_own_plan(variations_cache, monkeypatch):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    env = gym.make("ClothDrag-v1", variations="test", num_variations=4, action_base="scripted")
    u = env.unwrapped
    for i in (0, 2):
        env.reset(seed=i, options={"variation": i})
        np.testing.assert_array_equal(u._plans[u.variation], task.scripted_waypoints(u.scene_config))
    assert not np.array_equal(u._plans[0], u._plans[2])


def test_state_round_trip_keeps_the_plan_index():
    res, _ = _pair()
    u = res.unwrapped
    res.reset(seed=1)
    for _ in range(12):
        res.step(np.zeros(3, np.float32))
    saved = u.get_state()
    assert saved["plan_index"] >= 1 and saved["plan_ref"].shape == (3,)
    after = [res.step(np.full(3, 0.2, np.float32))[0] for _ in range(5)]
    u.set_state(saved)
    again = [res.step(np.full(3, 0.2, np.float32))[0] for _ in range(5)]
    np.testing.assert_array_equal(after, again)
    with pytest.raises(ValueError, match="plan_index"):
        u.set_state({**saved, "plan_index": 99})


def test_scripted_baseline_refuses_a_residual_env():
    from agents import baselines

    res, _ = _pair()
    with pytest.raises(ValueError, match="action_base"):
        baselines.ScriptedPolicy(res)


def test_evaluate_plays_baselines_without_the_residual(tmp_path):
    """A residual run's table: PPO in its own env, the baselines in the same scene without
    action_base (their figures equal a baselines-only evaluation of the plain env)."""
    import json

    from agents import evaluate, train_ppo

    kw = {**SMALL, "action_base": "scripted", "residual_scale": 0.04, "residual_after_plan": True,
          "residual_deadzone": 0.2}
    run = train_ppo.train(["--env", "ClothDrag-v1", "--env-kwargs", json.dumps(kw), "--n-envs", "2",
                           "--total-timesteps", "128", "--params", "n_steps=64", "batch_size=64", "n_epochs=1",
                           "--eval-freq", "1000", "--log-dir", str(tmp_path), "--run-name", "res",
                           "--no-progress-bar"])
    argv = ["--episodes", "2", "--seed", "5", "--baselines", "random", "scripted"]
    out = evaluate.evaluate([str(run), *argv])
    plain = evaluate.evaluate(["--env", "ClothDrag-v1", "--env-kwargs", json.dumps(SMALL), *argv])
    assert out["env_kwargs"] == kw
    for name in ("random", "scripted"):
        assert out["policies"][name]["episodes"] == plain["policies"][name]["episodes"]
    assert "PPO res" in out["policies"]


def test_evaluate_drops_every_residual_argument_for_the_baselines():
    from agents.evaluate import RESIDUAL_KEYS
    from cloth_env.envs.options import OPTION_NAMES

    params = OPTION_NAMES  # the env's own keywords (the others are TaskConfig's)
    assert {k for k in params if k.startswith("residual_") or k == "action_base"} == set(RESIDUAL_KEYS)


def test_residual_offset_against_a_reference():
    """The dead zone per component: |a| <= τ gives 0, the rest keeps its sign and reaches ±1 at ±1."""
    a = np.array([-2.0, -1.0, -0.5, -0.25, -0.1, 0.0, 0.2, 0.25, 0.4, 1.0, 3.0])
    want = np.array([-1.0, -1.0, -1 / 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 1.0, 1.0])
    np.testing.assert_allclose(task.residual_offset(a, 0.25), want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(task.residual_offset(a), np.clip(a, -1, 1))  # no dead zone: the clip


def test_residual_deadzone_maps_actions_onto_the_plain_residual_env():
    """With a dead zone, an action plays as the plain residual env's action residual_offset(a, τ):
    actions inside ±τ replay the plan bit for bit, the rest is rescaled."""
    tau = 0.3
    dz = gym.make("ClothDrag-v1", action_base="scripted", residual_scale=0.04, residual_deadzone=tau, **SMALL)
    res, _ = _pair()
    rng = np.random.default_rng(6)
    for actions in (rng.uniform(-tau, tau, (40, 3)), rng.uniform(-1.2, 1.2, (40, 3))):
        dz.reset(seed=7)
        res.reset(seed=7)
        for t, a in enumerate(actions.astype(np.float32)):
            s1, s2 = dz.step(a), res.step(task.residual_offset(a.astype(np.float64), tau))
            for j in range(4):
                np.testing.assert_array_equal(s1[j], s2[j], err_msg=f"item {j} at step {t}")
    with pytest.raises(ValueError, match="residual_deadzone"):
        gym.make("ClothDrag-v1", residual_deadzone=0.1, **SMALL)


def test_residual_deadzone_native_vector_env_equals_sync_vector_env():
    kw = dict(action_base="scripted", residual_scale=0.04, residual_after_plan=True, residual_deadzone=0.2,
              max_episode_steps=80, **SMALL)
    native = gym.make_vec("ClothDrag-v1", 2, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("ClothDrag-v1", 2, vectorization_mode="sync", **kw)
    np.testing.assert_array_equal(native.reset(seed=8)[0], sync.reset(seed=8)[0])
    rng = np.random.default_rng(9)
    for t in range(80):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        for j in range(4):
            np.testing.assert_array_equal(r1[j], r2[j], err_msg=f"item {j} at step {t}")
