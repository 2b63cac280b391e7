"""notebooks/training.ipynb runs top to bottom with a tiny budget."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.agents.runs import TINY

ROOT = Path(__file__).resolve().parents[1]


def test_notebook_runs_with_a_tiny_budget(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(ROOT / "notebooks" / "training.ipynb", as_version=4)
    env = {"CLOTH_NB_ENV_KWARGS": json.dumps(TINY), "CLOTH_NB_TIMESTEPS": "128", "CLOTH_NB_N_ENVS": "1",
           "CLOTH_NB_EPISODES": "1", "CLOTH_NB_LOG_DIR": str(tmp_path)}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits the environment
    try:
        nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    finally:
        for k, v in old.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    assert (tmp_path / "notebook" / "model.zip").is_file()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)
