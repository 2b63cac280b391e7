"""The step-split and roofline benchmarks measure what they say (not how fast: no timed tests)."""
import numpy as np
import pytest

from cloth_env.bench import roofline, step


def test_physics_only_twin_simulates_the_env_cloths():
    """The physics-only loop steps the same cloths with the same substeps: from the env's state and
    the same handle velocities, its state after a step is the env's, bit for bit."""
    s = step.Split(2, seed=0)
    env = s.env
    from cloth_env.envs import task
    from cloth_env.sim import Control

    a = np.full((2, 3), 0.1)
    vel = task.action_to_velocity(a, env.state.x[:, env.model.handle], env.cfg)
    s.solver.step(s.state, control=Control(handle_velocity=vel))
    env.step(a)
    assert s.solver.substeps == env.solver.substeps
    np.testing.assert_array_equal(s.state.x, env.state.x)
    env.close()


def test_split_parts_add_up_and_count_resets():
    s = step.Split(2, seed=1)
    block = s.env_block(12)
    assert block["total"] >= block["solver"] + block["task metrics"] + block["observation"] > 0
    assert s.physics_block(3) > 0
    assert s.resets > 0  # random actions end episodes by tearing within a dozen steps
    s.env.close()


def test_bytes_per_env_grows_with_the_batch():
    per, small, large = step.bytes_per_env(1, 5)
    assert small > 0 and large > small and per > 10_000  # at least the stencil buffers of a cloth


def test_roofline_ceilings_and_demand_are_positive():
    c = roofline.ceilings(64 * 1024, repeats=1)
    assert all(np.isfinite(v) and v > 0 for v in c.values())
    for d in roofline.DEMAND.values():  # the scene does more than the bare cloth in every column
        assert d["ops"] > 0
    assert all(roofline.DEMAND["v2 scene"][k] > roofline.DEMAND["no colliders, no tearing"][k]
               for k in ("ops", "sqrt", "div"))


@pytest.mark.parametrize("argv, msg", [(["--repeats", "0"], "--repeats"), (["--num-envs", "0"], "--num-envs")])
def test_step_bench_rejects_bad_arguments(argv, msg, capsys):
    with pytest.raises(SystemExit):
        step.main(argv)
    assert msg in capsys.readouterr().err
