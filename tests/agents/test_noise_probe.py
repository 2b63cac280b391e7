"""agents.noise_probe: noise kinds at a matched spread, the table, bad input refused first."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import noise_probe


@pytest.mark.parametrize("kind", ["white", "pink", "red", "lowpass0.9"])
def test_episode_noise_has_the_asked_spread(kind):
    z = noise_probe.episode_noise(kind, 0.1, (64, 150, 3), np.random.default_rng(0))
    assert z.shape == (64, 150, 3) and z.std() == pytest.approx(0.1, rel=0.15)
    steps = np.diff(z, axis=1).std()
    if kind == "white":
        assert steps > 1.2 * z.std()  # independent every step: steps of √2 of the spread
    else:
        assert steps < 0.8 * z.std()  # smooth: the same spread in smaller steps


def test_the_plan_row_and_a_noise_row(variations_cache, monkeypatch, capsys):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    noise_probe.main(["--scenes", "2", "--kinds", "lowpass0.98", "--sigmas", "0.001"])
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| the plan") or line.startswith("| lowpass0.98")]
    assert len(rows) == 2 and "| 0.1 |" in rows[1]
    assert rows[0].split("|")[3].strip().endswith("/2")


@pytest.mark.parametrize("argv, match", [
    (["--kinds", "brown"], r"--kinds: unknown noise kind 'brown'; allowed: white"),
    (["--scenes", "0"], "--scenes"),
    (["--residual-scale", "2"], "--residual-scale"),
    (["--sigmas", "0.5"], "--sigmas"),
])
def test_bad_input_is_refused_before_any_simulation(monkeypatch, argv, match):
    monkeypatch.setattr(gym, "make_vec", lambda *a, **k: pytest.fail("an env was made before refusing"))
    with pytest.raises(ValueError, match=match):
        noise_probe.main(argv)
