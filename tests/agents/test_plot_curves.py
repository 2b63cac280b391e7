"""Learning curves of runs (agents/plot_curves.py)."""

from __future__ import annotations

import numpy as np

from agents import plot_curves


def test_plot_curves(cloth_run, tmp_path):
    out = tmp_path / "curve.png"
    assert plot_curves.main([str(cloth_run), str(cloth_run), "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
    t, mean, std = plot_curves.aggregate([plot_curves.load_curve(cloth_run, "drape_score")] * 2)
    assert t.tolist() == [128, 256] and np.all(std == 0)


def test_runs_of_two_recipes_are_two_curves(cloth_run, tmp_path):
    import json
    import shutil

    other = tmp_path / "other"
    shutil.copytree(cloth_run, other)
    args = json.loads((other / "args.json").read_text())
    args["recipe"] = {"name": "another-recipe"}
    (other / "args.json").write_text(json.dumps(args))
    groups = plot_curves.group_runs([cloth_run, other, cloth_run])
    assert list(groups) == ["ClothDrag-v0", "another-recipe"] and len(groups["ClothDrag-v0"]) == 2
    out = tmp_path / "two.png"
    assert plot_curves.main([str(cloth_run), str(other), "--out", str(out)]) == 0 and out.stat().st_size > 1000
