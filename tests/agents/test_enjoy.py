"""A run's policy as a GIF (agents/enjoy.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_enjoy_writes_a_gif(cloth_run, tmp_path):
    gif = tmp_path / "p.gif"
    proc = _run("-m", "agents.enjoy", str(cloth_run), "--out", str(gif), "--every", "10")
    assert proc.returncode == 0, proc.stderr
    import imageio.v3 as iio

    frames = iio.imread(gif)
    assert frames.ndim == 4 and frames.shape[0] >= 2 and frames.std() > 0
