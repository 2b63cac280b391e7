"""ClothDrag-v1 and scene variations: reachable targets, train/test splits, cache, vector env.

Small variation sets (``num_variations`` 6–8) keep this cheap; the cache goes to temporary
directories (``CLOTH_ENV_CACHE``), so the tests never touch the user's cache.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401
from cloth_env._versions import V1_KWARGS
from cloth_env.envs import task, variations as V
from cloth_env.envs.task import TaskConfig

from agents.baselines import ScriptedPolicy, run_episode

BASE = TaskConfig(**{k: v for k, v in V1_KWARGS.items() if k not in ("horizon", "observe_time")})
N = 4  # variations 0-3; one batch of 16 candidates yields them (6 took two)


# Tests of the cache itself start from an empty directory of their own.
OWN_CACHE = {"test_cache_is_used_warm_and_rebuilt_when_stale_or_corrupt",
             "test_prune_cache_deletes_only_files_this_code_cannot_use"}


@pytest.fixture(autouse=True)
def _cache(request, tmp_path, monkeypatch, variations_cache):
    """The other tests share the run's directory (conftest's ``variations_cache``)."""
    own = request.node.originalname in OWN_CACHE
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(tmp_path if own else variations_cache))
    V._MEMO.clear()
    yield
    V._MEMO.clear()


def strains(x, model):
    d = np.linalg.norm(x[..., model.springs[:, 1], :] - x[..., model.springs[:, 0], :], axis=-1)
    return d / model.rest_length - 1.0


def test_v1_defaults_are_the_recipe_and_v0_is_unchanged():
    v1 = gym.make("ClothDrag-v1").unwrapped
    assert v1.cfg.max_handle_speed == 0.5 and v1.cfg.reward_mode == "log_progress"
    assert v1.horizon == 150 and v1.observe_time
    v0 = gym.make("ClothDrag-v0").unwrapped
    assert v0.cfg == TaskConfig() and v0.horizon is None and not v0.observe_time


def test_v1_target_is_reachable_and_tearing_separates_careful_from_careless():
    cfg = BASE
    model = task.build_scene(cfg).model
    target = task.reference_drape(cfg)  # warns if the reference tore
    pin, handle = target[model.pinned[0]], target[model.handle]
    assert np.linalg.norm(handle - pin) <= cfg.handle_reach + 1e-9 < cfg.size
    assert strains(target, model).max() < 0.10  # everywhere, pin and handle springs included
    # The v0 plan in the same scene over-reaches (0.64 m from the pin) and tears the cloth.
    env = gym.make("ClothDrag-v1")
    careful = run_episode(env, ScriptedPolicy(env), seed=0)
    reaching = run_episode(env, ScriptedPolicy(env, scripted_plan="swing_front", handle_reach=None), seed=0)
    assert careful["torn"] == 0 and careful["drape_score"] > 0.9
    assert reaching["torn"] > 0


def test_variation_sets_are_valid_disjoint_and_deterministic():
    train = V.load_variations(BASE, "train", N)
    test = V.load_variations(BASE, "test", N)
    sp = train.space
    for v in (train, test):
        assert len(v) == N and v.substeps == V.set_substeps(BASE, sp)
        assert np.all(v.target_strain < V.MAX_TARGET_STRAIN) and np.all(v.target_coverage >= V.MIN_COVERAGE)
        dx = v.sphere_center[:, 0] - BASE.sphere_center[0]
        assert np.all((dx >= sp.sphere_dx[0]) & (dx <= sp.sphere_dx[1]))
        np.testing.assert_array_equal(v.sphere_center[:, 2], v.sphere_radius)  # on the ground
    assert not np.isin(train.sphere_center[:, 0], test.sphere_center[:, 0]).any()  # disjoint streams
    again = V.generate(BASE, sp, "train", N)
    np.testing.assert_array_equal(again.target, train.target)


def test_cache_is_used_warm_and_rebuilt_when_stale_or_corrupt(tmp_path, monkeypatch):
    first = V.load_variations(BASE, "test", N)
    files = list(tmp_path.glob("variations-test-*.npz"))
    assert len(files) == 1 and first.generation_time is not None
    V._MEMO.clear()
    warm = V.load_variations(BASE, "test", N)
    assert warm.load_time is not None and warm.generation_time is None
    np.testing.assert_array_equal(warm.target, first.target)
    # The rebuilds below call generate again; a spy stands in for its simulation (that generating
    # twice gives the same set is test_variation_sets_are_valid_disjoint_and_deterministic's job).
    made = []
    monkeypatch.setattr(V, "generate", lambda base, *a, **k: made.append(base) or first)

    def reload(base=BASE):
        V._MEMO.clear()
        return V.load_variations(base, "test", N)

    # Corrupt: flip bytes of the payload; the checksum (or the zip reader) must catch it.
    raw = bytearray(files[0].read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    files[0].write_bytes(bytes(raw))
    with pytest.warns(UserWarning, match="variation cache"):
        reload()
    assert made == [BASE]
    again = reload()  # the rebuilt file is read back, not generated a third time
    assert made == [BASE] and again.load_time is not None
    np.testing.assert_array_equal(again.target, first.target)
    # Stale: a file under this key whose stored key differs (e.g. written by other code).
    with np.load(files[0]) as f:
        arrays = {k: f[k] for k in f.files if k != "__meta__"}
    V._write(files[0], "some-other-key", arrays)
    with pytest.warns(UserWarning, match="stale variation cache"):
        reload()
    assert made == [BASE, BASE] and reload().load_time is not None
    # A changed base configuration is another key, so another file.
    other = dataclasses.replace(BASE, mass=0.105)
    reload(other)
    assert made[-1] == other and len(list(tmp_path.glob("variations-test-*.npz"))) == 2


def test_prune_cache_deletes_only_files_this_code_cannot_use(tmp_path, monkeypatch, capsys):
    """Kept: files written by this code (any scene), unrelated files, young .tmp files. Deleted:
    files stamped by other code or versions, unstamped (older) files, unreadable or corrupt ones,
    and .tmp files an interrupted write left behind."""
    import json
    import os
    import time

    from cloth_env import cache as cache_cli

    arrays = {"target": np.arange(12.0).reshape(2, 2, 3)}
    current = [tmp_path / f"variations-{s}-2-{s * 3}.npz" for s in ("train", "test")]
    for p in current:
        V._write(p, "any-key", arrays)
    other = {**V._made_by(), "source": "0" * 64}
    stale = {"other-code": json.dumps({"key": "k", "checksum": V._checksum(arrays), "made_by": other}),
             "unstamped": json.dumps({"key": "k", "checksum": V._checksum(arrays)})}
    for name, meta in stale.items():
        np.savez(tmp_path / f"variations-test-2-{name}.npz", __meta__=np.array(meta), **arrays)
    (tmp_path / "variations-test-2-garbage.npz").write_bytes(b"not a zip")
    bad = {"target": arrays["target"] + 1}  # stamped by this code, but the checksum is the old arrays'
    meta = json.dumps({"key": "k", "checksum": V._checksum(arrays), "made_by": V._made_by()})
    np.savez(tmp_path / "variations-test-2-corrupt.npz", __meta__=np.array(meta), **bad)
    old_tmp = tmp_path / "variations-test-2-x.npzab12.tmp"
    young_tmp = tmp_path / "variations-test-2-y.npzcd34.tmp"
    for p in (old_tmp, young_tmp):
        p.write_bytes(b"partial")
    os.utime(old_tmp, (time.time() - 7200,) * 2)
    (tmp_path / "notes.txt").write_text("mine")
    doomed = sorted([tmp_path / f"variations-test-2-{n}.npz" for n in (*stale, "garbage", "corrupt")] + [old_tmp])

    assert sorted(V.prune_cache(dry_run=True)) == doomed
    assert all(p.exists() for p in doomed)  # a dry run deletes nothing
    assert cache_cli.main(["--prune", "--dry-run"]) == 0
    assert "4 of 6 cache file(s) stale, 2 kept; 1 leftover .tmp" in capsys.readouterr().out
    assert sorted(V.prune_cache()) == doomed
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*(p.name for p in current), young_tmp.name, "notes.txt"])
    assert V.prune_cache() == []
    with pytest.raises((TypeError, ValueError), match="dry_run"):
        V.prune_cache(dry_run="yes")
    with pytest.raises(SystemExit):
        cache_cli.main(["--dry-run"])
    # A file this code wrote is one load_variations reads back (the stamp does not break the key).
    assert V._read(current[0], "any-key") is not None


def test_cache_key_covers_the_code_the_targets_come_from(monkeypatch):
    """An edit to the simulator, the task or its compiled metrics (they decide which candidates are
    kept) is another cache key; the env's observation code is not part of it."""
    from pathlib import Path

    base = V._source_hash()
    read = Path.read_bytes
    for name in ("_task_kernels.py", "task.py", "variations.py", "solver.py"):
        monkeypatch.setattr(Path, "read_bytes", lambda p, n=name: read(p) + (b"#" if p.name == n else b""))
        assert V._source_hash() != base, name
    monkeypatch.setattr(Path, "read_bytes", lambda p: read(p) + (b"#" if p.name == "cloth_drag.py" else b""))
    assert V._source_hash() == base


def test_variation_env_observes_the_scene_and_resets_to_a_chosen_variation():
    env = gym.make("ClothDrag-v1", variations="test", num_variations=N, observe_material=True)
    u = env.unwrapped
    n_pos = 3 * u.cfg.n_particles
    assert env.observation_space.shape == (n_pos + 4 + 10 + 1,)
    obs, info = env.reset(seed=0, options={"variation": 3})
    assert info["variation"] == 3 and u.variation_name == "test/0003"
    np.testing.assert_allclose(obs[n_pos:n_pos + 3], u.variations.sphere_center[3], atol=1e-6)
    np.testing.assert_allclose(obs[n_pos + 3], u.variations.sphere_radius[3], atol=1e-6)
    assert env.observation_space.contains(obs)
    # The scene-aware scripted plan reaches each variation's own target without tearing.
    # Some drapes are sensitive to the start noise (docs: the benchmark page), so the mean is tested.
    pol = ScriptedPolicy(env)
    runs = [run_episode(env, pol, seed=i, options={"variation": i}) for i in range(N)]
    assert all(r["torn"] == 0 for r in runs)
    assert np.mean([r["drape_score"] for r in runs]) > 0.7, [round(r["drape_score"], 3) for r in runs]
    with pytest.raises(ValueError, match="variation"):
        env.reset(options={"variation": N})
    with pytest.raises(ValueError, match="variations"):
        gym.make("ClothDrag-v1", variations="valid")  # (a typo: "validation" is a split)
    with pytest.raises(ValueError, match="variation"):
        gym.make("ClothDrag-v1").reset(options={"variation": 0})


def test_sphere_frame_observes_positions_from_the_sphere_centre():
    """obs_frame="sphere": particle x, y minus the scene's sphere centre, the rest as in "world";
    within the space for every variation's sphere."""
    kw = dict(variations="test", num_variations=N)
    world, rel = gym.make("ClothDrag-v1", **kw), gym.make("ClothDrag-v1", obs_frame="sphere", **kw)
    n3 = 3 * world.unwrapped.cfg.n_particles
    rng = np.random.default_rng(0)
    for i in range(N):
        a, _ = world.reset(seed=i, options={"variation": i})
        b, _ = rel.reset(seed=i, options={"variation": i})
        for _ in range(3):
            act = rng.uniform(-1, 1, 3).astype(np.float32)
            a, b = world.step(act)[0], rel.step(act)[0]
        c = world.unwrapped.variations.sphere_center[i].astype(np.float32)
        expect = a.copy()
        expect[0:n3:3] -= c[0]
        expect[1:n3:3] -= c[1]
        np.testing.assert_array_equal(b, expect)
        assert rel.observation_space.contains(b)
    # The scripted controller reads the handle from either frame and plays the same episode, up to
    # the float32 rounding of the shifted handle position (its waypoint tolerance is 1 mm), hence approx.
    runs = [run_episode(e, ScriptedPolicy(e), seed=5, options={"variation": 2}) for e in (world, rel)]
    assert runs[0]["torn"] == runs[1]["torn"] == 0
    assert runs[1]["drape_score"] == pytest.approx(runs[0]["drape_score"], abs=0.02)
    assert rel.observation_space.shape == world.observation_space.shape
    lo, hi = rel.observation_space.low, world.observation_space.low
    assert lo[0] < hi[0] and lo[2] == hi[2] and np.array_equal(lo[n3:], hi[n3:])  # x shifted, z and extras not


@pytest.mark.parametrize("frame", ["world", "sphere"])
def test_observe_target_observes_each_scenes_target_drape(frame):
    """observe_target=True: the scene's target drape after the positions and velocities, in the
    positions' frame; the extras (sphere, time) follow it; the space holds it in every scene."""
    kw = dict(variations="test", num_variations=N, observe_velocities=True, obs_frame=frame)
    env = gym.make("ClothDrag-v1", observe_target=True, **kw)
    plain = gym.make("ClothDrag-v1", **kw)
    u = env.unwrapped
    n3 = 3 * u.cfg.n_particles
    assert env.observation_space.shape == (plain.observation_space.shape[0] + n3,)
    for i in (1, 3):
        obs, _ = env.reset(seed=i, options={"variation": i})
        ref, _ = plain.reset(seed=i, options={"variation": i})
        goal = u.variations.target[i].astype(np.float32)
        if frame == "sphere":
            goal[:, :2] -= u.variations.sphere_center[i, :2].astype(np.float32)
        np.testing.assert_array_equal(obs[2 * n3:3 * n3], goal.ravel())
        np.testing.assert_array_equal(np.delete(obs, np.s_[2 * n3:3 * n3]), ref)
        assert env.observation_space.contains(obs)
        assert not np.array_equal(u.variations.target[i], u.variations.target[0])
    assert u._extras == 3 * n3  # image_state="extras" starts after the target block
    with pytest.raises(TypeError, match="observe_target"):
        gym.make("ClothDrag-v1", observe_target="yes")


FAST = dict(substep_bound="spectral", substep_safety=0.9, dtype="float32")


@pytest.mark.parametrize("space, extra", [(None, {}), (V.VariationSpace(wind=0.3), {}), (None, FAST),
                                          (None, {"obs_frame": "sphere"}),
                                          (None, {"obs_frame": "sphere", "observe_target": True,
                                                  "observe_velocities": True}),
                                          (None, {"action_base": "scripted", "residual_scale": 0.04})],
                         ids=["default", "wind", "fast", "sphere-frame", "target-sphere-frame", "residual"])  # fast: the set's substeps from the spectral bound
def test_native_vector_env_with_variations_equals_sync_vector_env(space, extra):
    n, steps = 4, 6
    kw = dict(variations="train", num_variations=N, variation_space=space, observe_material=True,
              max_episode_steps=steps, **extra)
    native = gym.make_vec("ClothDrag-v1", n, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("ClothDrag-v1", n, vectorization_mode="sync", **kw)
    o1, i1 = native.reset(seed=7)
    o2, i2 = sync.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["variation"], i2["variation"])
    rng = np.random.default_rng(1)
    seen = set()
    for t in range(3 * steps + 2):  # crosses two autoresets: each sub-env draws new scenes
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        for k in range(4):
            np.testing.assert_array_equal(r1[k], r2[k], err_msg=f"item {k} at step {t}")
        for key in ("variation", "drape_score", "coverage", "torn_total"):
            np.testing.assert_array_equal(r1[4][key], r2[4][key], err_msg=key)
        seen |= set(r1[4]["variation"].tolist())
    assert len(seen) > 1
    assert native.unwrapped.solver.substeps == native.unwrapped.variations.substeps
    if extra.get("substep_bound"):  # fewer substeps than the Gershgorin bound's set
        assert native.unwrapped.variations.substeps < V.set_substeps(BASE, V.VariationSpace())
    native.close()
    sync.close()


def test_train_on_train_scenes_evaluate_on_held_out_ones(tmp_path, monkeypatch):
    """train_ppo on the training scenes with held-out and train evaluation curves, then
    evaluate --variations train test (table with the generalisation gap), plot and GIF."""
    import json

    from agents import enjoy, evaluate, plot_curves, train_ppo

    small = [f"num_variations={N}"]
    run = train_ppo.train(["--env", "ClothDrag-v1", "--env-kwargs", "variations=train", *small,
                           "--eval-env-kwargs", "variations=test", "--eval-train", "--n-envs", "2",
                           "--params", "n_steps=64", "batch_size=64", "--total-timesteps", "256",
                           "--eval-freq", "128", "--eval-episodes", "1", "--log-dir", str(tmp_path),
                           "--run-name", "var", "--no-progress-bar"])
    stats = json.loads((run / "train_stats.json").read_text())
    assert 0 < stats["learner_share"] < 1 and stats["rollout_s"] + stats["update_s"] == pytest.approx(
        stats["wall_time_s"], abs=0.05)
    assert (run / "train_eval" / "evaluations.npz").is_file() and (run / "evaluations.npz").is_file()
    out = evaluate.evaluate([str(run), "--variations", "train", "test", "--episodes", "2",
                             "--baselines", "scripted", "--json", str(tmp_path / "e.json")])
    assert set(out["gap"]) == {"PPO var", "scripted"}
    assert out["splits"]["test"]["variations"] == [0, 1]
    again = evaluate.evaluate(["--from-json", str(tmp_path / "e.json"), "--md", str(tmp_path / "e.md")])
    assert again["gap"] == out["gap"] and "Generalisation gap" in (tmp_path / "e.md").read_text()
    # --env-kwargs with a run replaces the run's own arguments (a policy trained at one physics
    # setting, evaluated at another); the rest of the run's arguments stay
    loaded, load = [], V.load_variations  # (both envs load through the module's function)
    monkeypatch.setattr(V, "load_variations", lambda cfg, split, *a: loaded.append(split) or load(cfg, split, *a))
    other = evaluate.evaluate([str(run), "--variations", "test", "--episodes", "1", "--baselines",
                               "--env-kwargs", "substep_safety=0.4"])
    assert set(loaded) == {"test"}  # a new setting's train set is not generated to score the test set
    assert other["env_kwargs"] == {"variations": "train", "num_variations": N, "substep_safety": 0.4}
    same_scene = [r["policies"]["PPO var [test]"]["episodes"][0] for r in (out, other)]  # seed 1000, variation 0
    assert same_scene[0]["seed"] == same_scene[1]["seed"] and same_scene[0]["variation"] == same_scene[1]["variation"]
    assert same_scene[0]["drape_score"] != same_scene[1]["drape_score"]  # the override reached the physics
    with pytest.raises(ValueError, match="--env-kwargs .*observation"):  # not what the policy sees
        evaluate.evaluate([str(run), "--variations", "test", "--episodes", "1", "--baselines",
                           "--env-kwargs", "observe_velocities=true"])
    # Its best_model.zip was picked on the test scenes (--eval-env-kwargs variations=test): scoring it
    # there is refused, on the train scenes it is fine.
    with pytest.raises(ValueError, match="--model best: .*test scenes"):
        evaluate.evaluate([str(run), "--variations", "train", "test", "--model", "best", "--episodes", "1",
                           "--baselines"])
    with pytest.raises(ValueError, match="--model best: .*test scenes"):
        evaluate.evaluate([str(run), "--model", "best", "--env-kwargs", "variations=test", "--episodes", "1",
                           "--baselines"])
    best = evaluate.evaluate([str(run), "--variations", "train", "--model", "best", "--episodes", "1", "--baselines"])
    assert best["policies"]["PPO var [train]"]["summary"]["episodes"] == 1
    assert plot_curves.main([str(run), "--with-train", "--out", str(tmp_path / "c.png")]) == 0
    assert enjoy.main([str(run), "--variations", "test", "--variation-ids", "0", "1", "--every", "50",
                       "--env-kwargs", "substep_safety=0.4", "--out", str(tmp_path / "p.gif")]) == 0
    assert enjoy.main([str(run), "--variations", "test", "--env-kwargs", "observe_velocities=true",
                       "--out", str(tmp_path / "q.gif")]) == 2
