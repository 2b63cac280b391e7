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
