"""agents.teacher: the planner's episodes replayed as residual targets, DART copies, the clone a
teacher run starts from, the BC term; bad teacher input refused before any simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agents import planner, teacher, train_ppo

RESIDUAL = {"variations": "train", "obs_frame": "sphere", "action_base": "scripted", "residual_scale": 0.3}
TINY_PLANNER = ["--env", "ClothDrag-v2", "--variations", "train", "--seed0", "5000", "--population", "2",
                "--iterations", "1", "--elites", "1"]


@pytest.fixture(scope="module")
def planner_file(tmp_path_factory, variations_cache):
    """Two planner episodes (training scenes 0 and 1) from a tiny CEM (2 candidates, 1 iteration)."""
    import os

    os.environ["CLOTH_ENV_CACHE"] = str(variations_cache)
    path = tmp_path_factory.mktemp("planner") / "train_000.npz"
    planner.main([*TINY_PLANNER, "--first", "0", "--episodes", "2", "--out", str(path)])
    return path


def test_replay_reaches_the_planners_scores_and_dart_labels_lead_back(planner_file):
    """The noise-free replay of each planner episode as residuals on the plan ends on the score
    the planner recorded (the residual arithmetic is the env's own); noisy copies are as long,
    labelled within the action space, and differ from the executed-path labels."""
    data = teacher.load_planner([planner_file])
    rec = teacher.planner_residuals("ClothDrag-v2", RESIDUAL, data, n_envs=3, progress=False, copies=2,
                                    noise=0.02, seed=0)
    np.testing.assert_allclose(rec["score"], data["drape_score"], atol=1e-9)
    assert rec["clipped"].tolist() == [0, 0]
    horizon = data["actions"].shape[1]
    assert rec["obs"].shape[0] == rec["action"].shape[0] <= 2 * 3 * horizon  # 2 episodes × (1 + 2 copies)
    assert (rec["copy"] == 0).sum() == 2 * horizon  # the exact replays run to the end (a noisy copy may tear)
    assert np.isfinite(rec["obs"]).all() and np.abs(rec["action"]).max() <= 1.0
    assert sorted(set(rec["replay"].tolist())) == list(range(6)) and rec["done"].sum() == 6
    first = rec["episode"] == 0
    exact, noisy = rec["action"][(rec["copy"] == 0) & first], rec["action"][(rec["copy"] == 1) & first]
    n = min(len(exact), len(noisy))
    assert n > 10 and not np.allclose(exact[:n], noisy[:n])


def test_lowpass_noise_has_the_asked_spread_and_is_smooth():
    z = teacher.lowpass_noise(np.random.default_rng(0), (400, 150, 3), 0.02)
    assert z.std() == pytest.approx(0.02, rel=0.05)
    step = np.diff(z, axis=1).std()
    assert step < 0.25 * z.std()  # white noise of the same spread would step by √2 of it


def test_bc_term_moves_the_policy_towards_the_teacher():
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, seed=0)
    obs = np.random.default_rng(0).normal(size=(256, 3))
    target = np.full((256, 1), 0.5, dtype=np.float32)
    term = teacher.BCTerm(obs, target, weight=1.0, decay=0.5, steps=20, batch_size=64)
    term.init_callback(model)
    first = term.bc_update()
    for _ in range(5):
        last = term.bc_update()
    assert last < 0.5 * first
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(obs[:8], dtype=torch.float32)).distribution.mean
    assert np.abs(mean.numpy() - 0.5).max() < np.abs(0.0 - 0.5)


def test_teacher_run_starts_from_the_clone_and_saves_it(planner_file, tmp_path):
    """A tiny teacher run: the clone is saved as a run directory of its own (BC alone), the run's
    args record the teacher (episodes, planner env-steps), and training goes on from the clone."""
    from agents import evaluate

    run = train_ppo.train(["--recipe", "ClothDrag-v2-teacher", "--teacher", str(planner_file), "--n-envs", "2",
                           "--total-timesteps", "256", "--params", "n_steps=128", "batch_size=128", "n_epochs=1",
                           "--bc-epochs", "2", "--teacher-copies", "1", "--eval-freq", "256", "--eval-episodes", "1",
                           "--save-freq", "256", "--heldout", "none", "--log-dir", str(tmp_path), "--run-name", "t",
                           "--no-progress-bar"])
    args = json.loads((run / "args.json").read_text())
    stats = args["teacher"]
    assert stats["episodes"] == 2 and stats["copies"] == 1 and stats["planner_env_steps"] == 2 * 2 * 1 * 150
    assert (run / "clone" / "model.zip").is_file() and (run / "clone" / "vecnormalize.pkl").is_file()
    results = evaluate.evaluate([str(run / "clone"), "--episodes", "1"])  # BC alone, as agents.evaluate plays it
    (row,) = [v for k, v in results["policies"].items() if k.startswith("PPO")]
    assert all(np.isfinite(ep["drape_score"]) for ep in row["episodes"])


@pytest.mark.parametrize("extra, match", [
    (["--teacher", "/nonexistent/train_*.npz"], r"no planner file matches .*agents\.planner --variations train"),
    (["--teacher-copies", "-1"], r"--teacher-copies must be >= 0"),
    (["--teacher-noise", "0.8"], r"--teacher-noise must be a real number in \[0, 0.5\]"),
    (["--bc-decay", "1.5"], r"--bc-decay must be a real number in \[0, 1\]"),
    (["--bc-weight", "-1"], r"--bc-weight must be"),
])
def test_bad_teacher_input_is_refused_before_any_simulation(planner_file, tmp_path, monkeypatch, extra, match):
    monkeypatch.setattr(teacher, "planner_residuals", lambda *a, **k: pytest.fail("simulated before refusing"))
    argv = ["--recipe", "ClothDrag-v2-teacher", "--teacher", str(planner_file), "--log-dir", str(tmp_path), *extra]
    with pytest.raises(ValueError, match=match):
        train_ppo.make_experiment(argv)


def test_teacher_needs_residual_training_scenes_and_excludes_init_from(planner_file, cloth_run, tmp_path):
    with pytest.raises(ValueError, match="action_base='scripted' and variations='train'"):
        train_ppo.make_experiment(["--env", "ClothDrag-v2", "--teacher", str(planner_file), "--log-dir", str(tmp_path)])
    with pytest.raises(ValueError, match="--bc-weight 0.5 needs --teacher"):
        train_ppo.make_experiment(["--env", "ClothDrag-v2", "--bc-weight", "0.5", "--log-dir", str(tmp_path)])
    with pytest.raises(ValueError, match="exclude each other"):
        train_ppo.make_experiment(["--recipe", "ClothDrag-v2-teacher", "--teacher", str(planner_file),
                                   "--init-from", str(cloth_run), "--log-dir", str(tmp_path)])
    bad = tmp_path / "bad.npz"
    np.savez(bad, actions=np.zeros((1, 150, 3)))
    with pytest.raises(ValueError, match="has no 'drape_score'"):
        train_ppo.make_experiment(["--recipe", "ClothDrag-v2-teacher", "--teacher", str(bad), "--log-dir", str(tmp_path)])


def test_tolerance_counts_torn_replays_and_refuses_bad_input(planner_file, monkeypatch):
    """Noise-free copies replay the planner's path, so none tears; bad counts and noise levels are
    refused before any replay."""
    rows = teacher.tolerance([str(planner_file)], episodes=2, copies=1, noises=[0.0])
    assert rows == [{"noise_m": 0.0, "torn": 0, "replays": 2, "exact_torn": 0, "exact": 2}]
    monkeypatch.setattr(teacher, "planner_residuals", lambda *a, **k: pytest.fail("replayed before refusing"))
    for kwargs, match in (({"episodes": 3}, "--episodes"), ({"copies": 0}, "--copies"), ({"noises": [0.8]}, "--noise")):
        args = {"episodes": 2, "copies": 1, "noises": [0.01], **kwargs}
        with pytest.raises(ValueError, match=match):
            teacher.tolerance([str(planner_file)], **args)
