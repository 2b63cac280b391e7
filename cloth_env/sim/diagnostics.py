"""Energies and strain of a state (NumPy; called once per control step, not per substep).

For a batched state every function returns one value per cloth.
"""

from __future__ import annotations

import numpy as np

from .model import ClothModel
from .state import ClothState


def _lengths(model: ClothModel, x: np.ndarray) -> np.ndarray:
    d = x[..., model.springs[:, 1], :] - x[..., model.springs[:, 0], :]
    return np.linalg.norm(d, axis=-1)


def kinetic_energy(model: ClothModel, state: ClothState) -> np.ndarray | float:
    """½ Σ m v² over all particles (J), kinematic handle included."""
    return 0.5 * np.einsum("...i,...ij->...", model.mass, state.v * state.v)


def gravitational_energy(model: ClothModel, state: ClothState, gravity=(0.0, 0.0, -9.81)):
    """-Σ m g·x (J), zero at the origin."""
    return -np.einsum("...i,...ij,j->...", model.mass, state.x, np.asarray(gravity, float))


def spring_energy(model: ClothModel, state: ClothState):
    """½ Σ k (|d| - L0)² over alive springs (J)."""
    ext = _lengths(model, state.x) - model.rest_length
    return 0.5 * np.sum(state.alive * model.stiffness * ext * ext, axis=-1)


def strain(model: ClothModel, state: ClothState) -> np.ndarray:
    """Per-spring strain (|d| - L0)/L0; torn springs report 0."""
    return (_lengths(model, state.x) / model.rest_length - 1.0) * state.alive


def max_strain(model: ClothModel, state: ClothState):
    return np.max(strain(model, state), axis=-1)


def alive_springs(state: ClothState):
    return np.rint(np.sum(state.alive, axis=-1)).astype(np.int64)


def total_energy(model: ClothModel, state: ClothState, gravity=(0.0, 0.0, -9.81)):
    return kinetic_energy(model, state) + gravitational_energy(model, state, gravity) + spring_energy(model, state)
