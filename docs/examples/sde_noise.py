"""What exploration noise costs the residual policy when it is state-dependent (gSDE) instead of
drawn afresh each step: the *untrained* SB3 PPO policy of a residual run, sampled as PPO samples it
during its rollouts, on 32 training scenes at the residual runs' training setting (one episode each,
150 steps, the same scenes for every row). Rows: the plan (zero residual), the per-step Gaussian of
the runs so far (``log_std_init`` -2.5 there), and gSDE (``use_sde=True``) at several ``log_std_init``.

gSDE's noise is ``latent(s) @ W`` with one ``W`` per env drawn at the rollout's start
(``sde_sample_freq=-1``), so the handle's offset changes only as the cloth's state does. Its size
is ``|latent| · exp(log_std)``, hence the column "action std": the policy's own per-step std,
averaged over steps, envs and the 3 axes.

    NUMBA_NUM_THREADS=1 python docs/examples/sde_noise.py

The gSDE rows change with the Numba thread count (each count is repeatable; the plan and Gaussian
rows do not change), so the thread count is part of the command.
"""
import sys
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from agents import common  # noqa: E402

SETTING = dict(variations="train", obs_frame="sphere", observe_material=True, observe_velocities=True,
               substep_bound="spectral", substep_safety=0.9, dtype="float32", action_base="scripted",
               residual_scale=0.05)
N, STEPS, SEED = 32, 150, 0
ARCH = dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))


def play(venv, model=None, gauss_std=0.0):
    """One episode per env; returns (drape scores, torn flags, mean per-step action std)."""
    torch.manual_seed(SEED)
    rng = np.random.default_rng(SEED)
    venv.seed(1000)
    obs = venv.reset()
    if model is not None:
        model.policy.reset_noise(N)
    score, torn, stds = np.full(N, np.nan), np.zeros(N, bool), []
    for _ in range(STEPS):
        if model is None:
            action = gauss_std * rng.standard_normal((N, 3))
        else:
            with torch.no_grad():
                dist = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
                stds.append(dist.distribution.stddev.mean().item())
                action = dist.get_actions(deterministic=False).numpy()
        obs, _, done, infos = venv.step(np.clip(action, -1, 1))
        for i in np.flatnonzero(done & np.isnan(score)):  # first episode of each env only
            score[i], torn[i] = infos[i]["drape_score"], infos[i]["torn_total"] > 0
    assert not np.isnan(score).any(), "an env did not end its episode within the horizon"
    return score, torn, (np.mean(stds) if stds else gauss_std)


def main():
    base = common.make_vec_env("ClothDrag-v1", N, SETTING, vec="native")
    print(f"ClothDrag-v1, residual_scale 0.05, {N} training scenes (reset seed 1000), {STEPS} steps, "
          f"untrained policy (seed {SEED}), VecNormalize updating as in a rollout\n")
    print("| exploration | log_std_init | action std | drape score, mean | median | episodes with a tear |")
    print("|---|---|---|---|---|---|")
    rows = [("plan (no noise)", None, False)] + [("per-step Gaussian", v, False) for v in (-3.5, -3.0, -2.5)]
    rows += [("gSDE", v, True) for v in (-6.0, -5.5, -5.0, -4.5, -3.5)]
    for name, log_std, sde in rows:
        venv = VecNormalize(base, gamma=0.999, norm_obs=True, norm_reward=True)
        if sde:
            model = PPO("MlpPolicy", venv, seed=SEED, use_sde=True, sde_sample_freq=-1, device="cpu",
                        policy_kwargs=dict(log_std_init=log_std, **ARCH))
            score, torn, std = play(venv, model)
        else:
            score, torn, std = play(venv, gauss_std=0.0 if log_std is None else float(np.exp(log_std)))
        print(f"| {name} | {'–' if log_std is None else log_std} | {std:.3f} | {score.mean():.3f} | "
              f"{np.median(score):.3f} | {torn.mean():.0%} |")
    base.close()


if __name__ == "__main__":
    main()
