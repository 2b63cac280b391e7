"""Stable-Baselines3 ``VecEnv`` over the native :class:`~cloth_env.envs.vector.ClothDragVectorEnv`.

SB3 does not take Gymnasium vector envs: it wants ``step_async``/``step_wait``, same-step
autoreset with the last observation in ``info["terminal_observation"]``, ``TimeLimit.truncated``
in every info, a list of per-env info dicts and float32 rewards — exactly what
``DummyVecEnv``/``SubprocVecEnv`` over the single env return (tests/envs/test_vector_sb3.py)::

    from cloth_env.envs.sb3_vec import ClothDragSB3VecEnv
    venv = VecMonitor(ClothDragSB3VecEnv(16))          # then PPO("MlpPolicy", venv)
    python -m agents.train_ppo --vec native ...         # the same from the training script

A sub-env that finishes is reset right away (``reset(options={"reset_mask": done})`` of the native
env: one batched reset of all finished cloths).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .vector import ClothDragVectorEnv, assign_rows


class ClothDragSB3VecEnv(VecEnv):
    """``num_envs`` ClothDrag sub-envs as one SB3 ``VecEnv`` (keywords as ``ClothDragVectorEnv``).

    The sub-envs share one native env object, so ``get_attr``/``set_attr``/``env_method`` act on
    it: a per-sub-env value (a sequence of ``num_envs`` items, e.g. ``np_random``) is indexed, any
    other value is the same for every index; ``set_attr`` sets it for all sub-envs at once.
    """

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, *,
                 venv: ClothDragVectorEnv | None = None, **kwargs) -> None:
        if venv is None:
            venv = ClothDragVectorEnv(num_envs, render_mode, **kwargs)
        elif not isinstance(venv, ClothDragVectorEnv):
            raise ValueError(f"venv must be a ClothDragVectorEnv, got {type(venv).__name__}")
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # -- SB3 VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        n = self.num_envs
        options = self._options
        if all(o == options[0] for o in options):
            obs, info = self.venv.reset(seed=list(self._seeds), options=dict(options[0]) or None)
            self.reset_infos = _split(info, range(n))
        else:  # different options per sub-env: one masked reset each
            for i in range(n):
                seeds = [None] * n
                seeds[i] = self._seeds[i]
                obs, info = self.venv.reset(seed=seeds, options={**options[i], "reset_mask": np.arange(n) == i})
                self.reset_infos[i] = _split(info, [i])[0]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise ValueError("step_wait() needs a step_async(actions) first")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        dones = terminated | truncated
        infos = _split(info, range(self.num_envs))
        for i, d in enumerate(infos):
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            rows = np.flatnonzero(dones)
            for i in rows:
                infos[i]["terminal_observation"] = ({k: v[i].copy() for k, v in obs.items()}
                                                    if isinstance(obs, dict) else obs[i].copy())
            reset_obs, reset_info = self.venv.reset(options={"reset_mask": dones})
            assign_rows(obs, reset_obs, rows)
            for i, d in zip(rows, _split(reset_info, rows)):
                self.reset_infos[i] = d
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [self.venv.render_env(i) for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._spread(getattr(self.venv, attr_name), indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError("set_attr: the sub-envs share one native env; indices must be None (all sub-envs)")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Calls the native env's method once and spreads the result like :meth:`get_attr`."""
        return self._spread(getattr(self.venv, method_name)(*method_args, **method_kwargs), indices)

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # no Gymnasium wrappers around sub-envs

    def _spread(self, value: Any, indices: VecEnvIndices) -> list[Any]:
        idx = list(self._get_indices(indices))
        per_env = isinstance(value, (tuple, list, np.ndarray)) and len(value) == self.num_envs
        return [value[i] if per_env else value for i in idx]


def _split(info: dict[str, np.ndarray], rows) -> list[dict[str, Any]]:
    """Gymnasium's dict of arrays (with ``_key`` masks) → one dict of Python scalars per row."""
    keys = [k for k in info if not k.startswith("_")]
    cols = {k: info[k].tolist() for k in keys}
    masks = {k: info[f"_{k}"] for k in keys}
    return [{k: cols[k][i] for k in keys if masks[k][i]} for i in rows]
