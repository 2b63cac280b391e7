"""Mutable simulation state: positions, velocities and the alive-spring mask.

A state may hold one cloth (``x`` of shape ``(n, 3)``) or a batch of cloths of the same model
(``x`` of shape ``(batch, n, 3)``). Copies are deep and exact: a restored state continues bit for
bit like the original.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as check
from .model import ClothModel


@dataclass(eq=False)
class ClothState:
    """Positions ``x`` (m), velocities ``v`` (m/s), ``alive`` (1.0 = spring present, 0.0 = torn)
    and simulated time ``t`` (s; one value per cloth)."""

    x: np.ndarray
    v: np.ndarray
    alive: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        # Only checks (no conversion): a state's arrays are buffers the solver writes in place.
        for name in ("x", "v", "alive", "t"):
            a = getattr(self, name)
            if not isinstance(a, np.ndarray) or a.dtype.kind not in "iuf":
                raise check.ArgumentTypeError(f"{name} must be a real NumPy array (float64 for the solver), "
                                              f"got {check.describe(a)}")
        lead = self.x.shape[:-2]
        if self.x.ndim not in (2, 3) or self.x.shape[-1] != 3:
            raise ValueError(f"x must have shape (n, 3) or (batch, n, 3), got {self.x.shape}")
        if self.v.shape != self.x.shape:
            raise ValueError(f"v must have the shape of x {self.x.shape}, got {self.v.shape}")
        if self.alive.ndim != self.x.ndim - 1 or self.alive.shape[:-1] != lead:
            raise ValueError(f"alive must have shape {(*lead, 'n_springs')}, got {self.alive.shape}")
        if self.t.shape != lead:
            raise ValueError(f"t must have shape {lead} (one time per cloth), got {self.t.shape}")

    @classmethod
    def from_model(cls, model: ClothModel, batch: int | None = None) -> "ClothState":
        x = model.x0.copy()
        alive = np.ones(model.n_springs)
        t = np.zeros(())
        if batch is not None:
            x = np.repeat(x[None], batch, axis=0)
            alive = np.repeat(alive[None], batch, axis=0)
            t = np.zeros(batch)
        return cls(x=np.ascontiguousarray(x), v=np.zeros_like(x), alive=alive, t=t)

    @property
    def batched(self) -> bool:
        return self.x.ndim == 3

    def copy(self) -> "ClothState":
        return ClothState(x=self.x.copy(), v=self.v.copy(), alive=self.alive.copy(), t=self.t.copy())

    def assign(self, other: "ClothState") -> None:
        """Copy ``other`` into this state's buffers (shapes must match)."""
        for name in ("x", "v", "alive", "t"):
            dst, src = getattr(self, name), getattr(other, name)
            if dst.shape != src.shape:
                raise ValueError(f"state.{name} must have shape {dst.shape} to be assigned to this state, "
                                 f"got {src.shape}")
            dst[...] = src

    def to_dict(self) -> dict[str, np.ndarray]:
        return {"x": self.x.copy(), "v": self.v.copy(), "alive": self.alive.copy(), "t": self.t.copy()}

    @classmethod
    def from_dict(cls, d: dict[str, np.ndarray]) -> "ClothState":
        d = check.mapping("state dict", d, "a dict with keys x, v, alive, t")
        try:
            arrays = {k: np.array(check.array(f"state dict['{k}']", d[k])) for k in ("x", "v", "alive", "t")}
        except KeyError as e:
            raise ValueError(f"state dict must have the keys x, v, alive, t; missing {e.args[0]!r}") from None
        try:
            return cls(**arrays)
        except ValueError as e:  # the entries' shapes disagree: say where they came from
            raise type(e)(f"state dict: {e}") from None

    def save(self, path) -> None:
        np.savez(path, **self.to_dict())

    @classmethod
    def load(cls, path) -> "ClothState":
        with np.load(path) as f:
            return cls.from_dict(dict(f))

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.x).all() and np.isfinite(self.v).all())

    def __getitem__(self, i: int) -> "ClothState":
        """Cloth ``i`` of a batched state, as a view."""
        if not self.batched:
            raise IndexError("state is not batched")
        return ClothState(x=self.x[i], v=self.v[i], alive=self.alive[i], t=self.t[i:i + 1].reshape(()))
