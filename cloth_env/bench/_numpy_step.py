"""A plain NumPy implementation of the solver's semi-implicit step: what a user writes first.

Same formulas and order of operations as the compiled step (springs, gravity, drag; v += h F/m,
x += h v), scattering spring forces to particles with ``np.bincount``. It is the baseline of
``cloth_env.bench.kernel``; scenes with wind, tearing or colliders are not covered.
"""

from __future__ import annotations

import numpy as np

from cloth_env.sim import Scene


class NumpyStep:
    def __init__(self, scene: Scene):
        if scene.wind is not None or scene.tearing is not None or scene.colliders:
            raise ValueError("scene must have no wind, tearing or colliders for the NumPy baseline")
        m = scene.model
        self.n = m.n_particles
        self.a, self.b = m.springs[:, 0], m.springs[:, 1]
        self.rest, self.k, self.nu = m.rest_length, m.stiffness, m.damping
        self.mass, self.inv_mass = m.mass, m.inv_mass
        self.gravity = np.asarray(scene.gravity, float)
        self.drag = scene.drag
        self.pinned, self.handle = m.pinned, m.handle

    def forces(self, x, v, alive):
        d = x[self.b] - x[self.a]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        u = d / length[:, None]
        dvu = np.einsum("ij,ij->i", v[self.b] - v[self.a], u)
        fs = ((self.k * (length - self.rest) + self.nu * dvu) * alive)[:, None] * u
        f = np.empty_like(x)
        for c in range(3):
            f[:, c] = (np.bincount(self.a, fs[:, c], self.n) - np.bincount(self.b, fs[:, c], self.n)
                       + self.mass * self.gravity[c])
        if self.drag is not None:
            f -= self.drag * self.mass[:, None] * v
        return f

    def step(self, x, v, alive, h, substeps, handle_velocity=(0.0, 0.0, 0.0)):
        """Advance ``x, v`` (one cloth, ``(n, 3)``) in place by ``substeps`` substeps of ``h``."""
        v[self.pinned] = 0.0
        if self.handle >= 0:
            v[self.handle] = handle_velocity
        im = self.inv_mass[:, None]
        for _ in range(substeps):
            v += h * im * self.forces(x, v, alive)
            x += h * v
