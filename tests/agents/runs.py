"""The tiny ClothDrag run that the tests of several agents modules share."""

from __future__ import annotations

import json
from pathlib import Path

from agents import train_ppo

TINY = {"rows": 6, "cols": 6, "max_force": None}  # small cloth: fast steps (its scripted target tears at 2.2 N)


def train_tiny(log: Path) -> Path:
    """A tiny ClothDrag-v0 run: 2 subprocess envs, 256 steps, with evaluations and checkpoints."""
    return train_ppo.train(["--env", "ClothDrag-v0", "--env-kwargs", json.dumps(TINY), "--n-envs", "2", "--vec", "subproc",
                            "--total-timesteps", "256", "--params", "n_steps=64", "batch_size=64", "n_epochs=2",
                            "--eval-freq", "128", "--eval-episodes", "2", "--save-freq", "128",
                            "--log-dir", str(log), "--run-name", "tiny", "--no-progress-bar"])
