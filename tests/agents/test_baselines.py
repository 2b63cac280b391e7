"""The baseline policies (agents/baselines.py)."""

from __future__ import annotations

import gymnasium as gym
import pytest

from agents import baselines

SMALL = {"rows": 6, "cols": 6}


@pytest.mark.parametrize("env_id, over_reaching", [("ClothDrag-v0", False), ("ClothDrag-v1", True),
                                                    ("ClothDrag-v2", True)])
def test_the_over_reaching_plan_is_listed_where_it_is_not_the_envs_own(env_id, over_reaching):
    """v0's plan without a reach limit is a baseline of its own where the env plans otherwise (v1, v2),
    not in v0, whose plan it is."""
    env = gym.make(env_id, **SMALL)
    names = [p.name for p in baselines.make_policies(env)]
    assert names[:2] == ["random", "scripted"] and names[2].startswith("scripted, too fast")
    assert ("scripted, over-reaching (v0 plan, no reach limit)" in names) == over_reaching
    assert len(names) == 3 + over_reaching
    env.close()
