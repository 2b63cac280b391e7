"""agents.planner: the CEM planner improves on the plan, and its episodes replay exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


def test_planner_improves_on_the_plan_and_replays_exactly():
    from agents.planner import CEMConfig, CEMPlanner, replay

    planner = CEMPlanner("ClothDrag-v2", CEMConfig(population=6, iterations=2, elites=2))
    out = planner.plan(seed=5)
    assert out["drape_score"] >= out["plan_score"]  # the plan is candidate 0, the best is kept
    assert out["actions"].shape == (150, 3) and np.abs(out["actions"]).max() <= 1.0
    info = replay(gym.make("ClothDrag-v2"), out["actions"], seed=5)
    assert info["drape_score"] == out["drape_score"]  # deterministic physics: the same episode
    # the robustness script's open-loop replay in the vector env gives the same episode too
    from agents.planner import run_batch, sequence_controller

    seq = np.repeat(out["actions"][None], planner.config.population, 0)
    score, torn, _ = run_batch(planner.venv, 5, None, sequence_controller(seq), planner.horizon)
    np.testing.assert_array_equal(score, out["drape_score"])
    with pytest.raises(ValueError, match="population"):
        CEMConfig(population=1)
