"""agents.robustness: bad input refused before any env is made."""

from __future__ import annotations

import pytest

from agents import robustness


@pytest.mark.parametrize("argv, match", [
    (["--scenes", "0"], "--scenes"),
    (["--scenes", "501"], "--scenes"),
    (["--starts", "0"], "--starts"),
    (["--planner", "/nonexistent/planner_v2_test.npz"], r"no such file; make it with python -m agents.planner --variations test"),
])
def test_bad_input_is_refused_before_any_simulation(monkeypatch, argv, match):
    monkeypatch.setattr(robustness, "make", lambda *a, **k: pytest.fail("an env was made before refusing"))
    with pytest.raises(ValueError, match=match):
        robustness.main(argv)
