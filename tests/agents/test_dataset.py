"""agents.dataset: planner episodes → Minari dataset → load, replay, normalised scores; bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import dataset, planner

ID = "cloth-env/ClothDrag-v2/test-v0"
HORIZON = 150


@pytest.fixture
def paths(variations_cache, monkeypatch, tmp_path):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path


@pytest.fixture
def no_simulation(monkeypatch):
    """Any env made from here on fails the test: bad input must be refused before."""
    def refuse(kind):
        raise AssertionError(f"an env ({kind}) was made before the bad argument was refused")

    monkeypatch.setattr(dataset, "_ENVS", {})
    monkeypatch.setattr(dataset, "_make_env", refuse)


def fake_planner_file(path, scenes=(0, 1), horizon=HORIZON, **override):
    """A planner --out file without running the planner (for the argument checks only)."""
    e = len(scenes)
    arrays = {"actions": np.zeros((e, horizon, 3)), "drape_score": np.zeros(e), "plan_score": np.zeros(e),
              "torn": np.zeros(e, np.int64), "wall": np.ones(e), "seeds": 5000 + np.asarray(scenes),
              "variations": np.asarray(scenes), "config": np.array([2, 1, 1, horizon])}
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return str(path)


def test_build_load_replay_and_normalised_scores(paths, monkeypatch):
    """Two tiny planner files (3 training scenes) → dataset built over 2 worker processes; it loads
    with minari, an episode replays from its recorded seed and scene to its recorded return, the
    planner's mean return normalises to 1 and the random policy's to 0; ``check`` agrees; a stale
    planner file and a second build without --overwrite are refused."""
    import minari

    tiny = ["--env", "ClothDrag-v2", "--variations", "train", "--seed0", "5000", "--population", "2",
            "--iterations", "1", "--elites", "1"]
    f1, f2 = str(paths / "a.npz"), str(paths / "b.npz")
    planner.main([*tiny, "--first", "0", "--episodes", "2", "--out", f1])
    planner.main([*tiny, "--first", "2", "--episodes", "1", "--out", f2])
    plan = dataset.load_planner_files([f1, f2])
    assert plan["actions"].shape == (3, HORIZON, 3) and plan["variations"].tolist() == [0, 1, 2]
    assert plan["env_steps"].tolist() == [2 * 1 * HORIZON] * 3 and plan["file_index"].tolist() == [0, 0, 1]

    out = dataset.main(["build", "--planner", f1, f2, "--dataset-id", ID, "--workers", "2",
                        "--random-episodes", "2", "--no-progress-bar"])
    assert out["episodes"] == 3 and out["steps"] == 3 * HORIZON and out["teacher_env_steps"] == 3 * 300
    assert str(paths / "minari") in out["path"]

    ds = minari.load_dataset(ID)
    assert ds.total_episodes == 3 and ds.total_steps == 3 * HORIZON
    env = gym.make("ClothDrag-v2", variations="train")
    assert ds.observation_space == env.observation_space and ds.action_space == env.action_space
    meta = ds.storage.metadata
    episodes = list(ds.iterate_episodes())
    emeta = list(ds.storage.get_episode_metadata(range(3)))
    returns = np.array([ep.rewards.sum() for ep in episodes])
    for i, (ep, em) in enumerate(zip(episodes, emeta)):
        assert (em["seed"], em["options"]) == (5000 + i, {"variation": i})
        np.testing.assert_array_equal(ep.actions, plan["actions"][i].astype(np.float32))
        assert ep.observations.shape == (HORIZON + 1, *env.observation_space.shape)
        assert ep.infos["drape_score"][-1] == pytest.approx(plan["drape_score"][i], abs=1e-6)
        assert em["rewards_sum"] == pytest.approx(returns[i], abs=1e-12)

    # replay episode 1 outside the module, from what the dataset records
    obs, _ = env.reset(seed=emeta[1]["seed"], options=emeta[1]["options"])
    np.testing.assert_array_equal(obs, episodes[1].observations[0])
    total, info = 0.0, {}
    for a in episodes[1].actions:
        obs, r, term, trunc, info = env.step(a)
        total += r
        if term or trunc:
            break
    assert total == pytest.approx(returns[1], abs=1e-9)
    assert info["drape_score"] == pytest.approx(plan["drape_score"][1], abs=1e-6)
    np.testing.assert_array_equal(obs, episodes[1].observations[-1])

    # reference scores: the planner's own mean return is 1, the random policy's 0
    refs = meta["cloth_env"]["references"]
    assert meta["ref_max_score"] == pytest.approx(returns.mean(), abs=1e-12)
    assert float(minari.get_normalized_score(ds, returns.mean())) == pytest.approx(1.0, abs=1e-9)
    assert float(minari.get_normalized_score(ds, np.mean(refs["random"]["returns"]))) == pytest.approx(0.0, abs=1e-9)
    assert refs["random"]["episodes"] == 2 and refs["scripted"]["episodes"] == 3
    assert meta["cloth_env"]["teacher"]["env_steps"] == 900 and meta["cloth_env"]["split"] == "train"
    assert meta["dataset_size"] > 0

    got = dataset.main(["check", "--dataset-id", ID, "--episode", "2"])
    assert got["replayed_return"] == pytest.approx(got["recorded_return"], abs=1e-9)
    assert got["max_observation_error"] == 0.0

    with pytest.raises(ValueError, match=r"--episode must be an int in \[0, 2\]"):
        dataset.main(["check", "--dataset-id", ID, "--episode", "3"])
    # a stale planner file (its recorded score no longer what its actions give): loud, nothing written
    stale = dict(np.load(f2))
    stale["drape_score"] = stale["drape_score"] + 0.01
    np.savez(paths / "stale.npz", **stale)
    with pytest.raises(dataset.StaleError, match="stale"):
        dataset.main(["build", "--planner", str(paths / "stale.npz"), "--dataset-id", "cloth-env/stale-v0",
                      "--no-progress-bar"])
    assert not (paths / "minari" / "cloth-env" / "stale-v0").exists()
    monkeypatch.setattr(dataset, "_ENVS", {})
    monkeypatch.setattr(dataset, "_make_env", lambda kind: pytest.fail("simulated before refusing"))
    with pytest.raises(ValueError, match="--overwrite"):
        dataset.main(["build", "--planner", f1, "--dataset-id", ID])


@pytest.mark.parametrize("extra, match", [
    (["--workers", "0"], r"--workers must be an int in \[1, 256\]"),
    (["--plan-episodes", "-1"], r"--plan-episodes must be an int in \[0, 2\]"),
    (["--random-episodes", "0"], r"--random-episodes must be an int in \[1, 2\]"),
    (["--random-episodes", "3"], r"--random-episodes must be an int in \[1, 2\]"),
    (["--dataset-id", "planner"], r"--dataset-id must be a Minari id"),
    (["--dataset-id", "cloth env/planner-v0"], r"--dataset-id must be a Minari id"),
    (["--ray-address", "auto"], r"--ray-address needs --ray"),
])
def test_bad_build_arguments_are_refused_before_any_simulation(paths, no_simulation, extra, match):
    f = fake_planner_file(paths / "p.npz")
    with pytest.raises(ValueError, match=match):
        dataset.main(["build", "--planner", f, *extra])


@pytest.mark.parametrize("case, match", [
    ("missing", "--planner: no such file .*python -m agents.planner"),
    ("no_seeds", "--planner: .* has no 'seeds'"),
    ("horizons", "inconsistent horizons"),
    ("config_horizon", "inconsistent horizons: config says 150 steps, actions have 100"),
    ("not_train", r"training split has scenes 0\.\.499.*--variations train"),
    ("twice", "seed 5000, scene 0 is in the files twice"),
    ("range", r"actions must be finite and in \[-1, 1\]"),
    ("split", "made with split='test'"),
])
def test_bad_planner_files_are_refused_before_any_simulation(paths, no_simulation, case, match):
    good = fake_planner_file(paths / "good.npz")
    x = paths / "x.npz"
    files = {  # made lazily: each case writes its own x.npz
        "missing": lambda: [str(paths / "nope.npz")],
        "no_seeds": lambda: [fake_planner_file(x, seeds=None)],
        "horizons": lambda: [good, fake_planner_file(x, scenes=(2,), horizon=100)],
        "config_horizon": lambda: [fake_planner_file(x, actions=np.zeros((2, 100, 3)))],
        "not_train": lambda: [fake_planner_file(x, scenes=(499, 500))],
        "twice": lambda: [good, good],
        "range": lambda: [fake_planner_file(x, actions=np.full((2, HORIZON, 3), 1.5))],
        "split": lambda: [fake_planner_file(x, split=np.array("test"))],
    }[case]()
    with pytest.raises(ValueError, match=match) as err:
        dataset.main(["build", "--planner", *files])
    if case == "missing":
        assert isinstance(err.value, FileNotFoundError)


def test_check_refuses_an_absent_dataset_and_a_dataset_folder_in_the_repo(paths, no_simulation, monkeypatch):
    with pytest.raises(dataset.MissingError, match=r"no dataset cloth-env/nothing-v3 .*python -m agents\.dataset build "
                                                   r"--planner .* --dataset-id cloth-env/nothing-v3"):
        dataset.main(["check", "--dataset-id", "cloth-env/nothing-v3"])
    with pytest.raises(ValueError, match="--dataset-id must be a Minari id"):
        dataset.main(["check", "--dataset-id", "nothing"])
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(dataset.REPO_ROOT / "runs" / "minari"))
    with pytest.raises(ValueError, match="MINARI_DATASETS_PATH must be outside the repository"):
        dataset.main(["build", "--planner", fake_planner_file(paths / "p.npz")])
