"""cloth-env: Gymnasium cloth manipulation on a Numba mass-spring simulator.

``import cloth_env`` registers ``ClothDrag-v0``, ``ClothDrag-v1`` and ``ClothDrag-v2``; ``gym.make("cloth_env:ClothDrag-v0")`` imports
this module first, so subprocess workers find the id without an explicit import.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.3.0"

from ._versions import MAX_EPISODE_STEPS, NEWEST_ID, V1_KWARGS, V2_KWARGS  # NEWEST_ID: every script's default id

if "ClothDrag-v0" not in registry:
    register(
        id="ClothDrag-v0",
        entry_point="cloth_env.envs.cloth_drag:ClothDragEnv",
        vector_entry_point="cloth_env.envs.vector:ClothDragVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
if "ClothDrag-v1" not in registry:  # the benchmark: reachable target, recipe defaults
    register(
        id="ClothDrag-v1",
        entry_point="cloth_env.envs.cloth_drag:ClothDragEnv",
        vector_entry_point="cloth_env.envs.vector:ClothDragVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs=dict(V1_KWARGS),
    )
if "ClothDrag-v2" not in registry:  # the geometric drape score on the fast physics
    register(
        id="ClothDrag-v2",
        entry_point="cloth_env.envs.cloth_drag:ClothDragEnv",
        vector_entry_point="cloth_env.envs.vector:ClothDragVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs=dict(V2_KWARGS),
    )
