"""Extreme cases with stated pass criteria (see cloth_env.bench.stability.CASES), every
integrator at the solver's default substeps, and the stability-map classifier."""

import pytest

from cloth_env.bench.stability import CASES, case_yank, classify, map_scene
from cloth_env.sim import INTEGRATORS


# Forward Euler needs hundreds of substeps per control step here: its results are in the
# stability benchmark's table (python -m cloth_env.bench.stability), not in the suite.
@pytest.mark.parametrize("name", sorted(set(INTEGRATORS) - {"explicit_euler"}))
@pytest.mark.parametrize("case", sorted(set(CASES) - {"yank tears the cloth"}))
def test_extreme_case(case, name):
    ok, detail = CASES[case](name)
    assert ok, detail


@pytest.mark.parametrize("name", sorted(set(INTEGRATORS) - {"implicit_euler", "projective", "explicit_euler"}))
def test_yank_tears_half_the_cloth(name):
    ok, detail = case_yank(name)
    assert ok, detail


@pytest.mark.parametrize("name", ["implicit_euler", "projective"])
def test_implicit_euler_absorbs_the_yank_without_blowing_up(name):
    # One implicit step per 0.05 s spreads the impulse over the whole cloth before any spring
    # exceeds the tearing force: a known limitation (use substeps for tearing studies).
    ok, detail = case_yank(name)
    assert not ok and "0.00 of particles cut off" in detail


# Forward Euler's growth just beyond its bound is too slow to show in 200 steps (its limit is
# checked on a single spring in test_integrators.py).
@pytest.mark.parametrize("name", [n for n, s in INTEGRATORS.items() if s.explicit and n != "explicit_euler"])
def test_map_classifier_sees_explicit_blow_up_beyond_the_bound(name):
    scene = map_scene(1e4)
    h_max = INTEGRATORS[name].stability(scene.model.omega_max(),
                                        scene.model.damping_rate_max() + scene.drag)
    assert classify(scene, name, 0.5 * h_max) == "stable"
    assert classify(scene, name, 3.0 * h_max) in ("unstable", "nan")


@pytest.mark.parametrize("name", ["implicit_euler", "xpbd"])
def test_unconditionally_stable_at_the_stiff_corner_of_the_map(name):
    assert classify(map_scene(1e7), name, 1 / 30) == "stable"


def test_soak_runs_at_least_the_steps_asked_and_counts_nothing_bad():
    from cloth_env.bench.soak import POLICIES, soak

    small = {"rows": 6, "cols": 6, "max_force": 4.5, "max_episode_steps": 8}
    r = soak(25, {"small": small}, seed0=7, log=lambda *a: None)
    t = r["totals"]
    assert t["steps"] == 7 * len(POLICIES) >= 25  # 25 / 4 policies rounds up to 7 each
    assert t["episodes"] >= len(POLICIES) and t["bad_obs"] == t["out_of_space"] == t["bad_reward"] == 0


def test_soak_with_the_strain_limit_counts_nothing_bad():
    """The adversarial policies (yanks, bang-bang, corner holds) on v1's scene with a 2 % strain
    limit at the fast setting: the limiter's projection must never make the state non-finite."""
    from cloth_env._versions import V1_SCENE
    from cloth_env.bench.soak import soak

    scene = {**V1_SCENE, "rows": 8, "cols": 8, "max_handle_speed": 0.5, "strain_limit": 0.02,
             "substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32", "max_episode_steps": 40}
    t = soak(480, {"strain limit": scene}, seed0=11, log=lambda *a: None)["totals"]
    assert t["steps"] >= 480 and t["episodes"] >= 12
    assert t["bad_obs"] == t["out_of_space"] == t["bad_reward"] == t["diverged"] == 0, t


def test_vector_soak_counts_every_step_and_episode_of_v2():
    """The native vector env's soak (``--num-envs``) on ClothDrag-v2: one policy kind per sub-env,
    next-step autoresets not counted as steps, nothing non-finite."""
    from cloth_env.bench.soak import soak_vector

    scene = {"rows": 8, "cols": 8, "max_episode_steps": 12}
    r = soak_vector(200, {"v2 small": scene}, "ClothDrag-v2", 4, seed0=3, log=lambda *a: None)
    t = r["totals"]
    assert 200 <= t["steps"] < 200 + 4 and t["episodes"] >= 4 * 200 // (4 * 12)
    assert t["bad_obs"] == t["out_of_space"] == t["bad_reward"] == t["diverged"] == 0, t
