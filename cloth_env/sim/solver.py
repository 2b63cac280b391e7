"""Solver: advances a :class:`ClothState` by one control step, ``state_in → state_out``.

The host side validates, packs the scene into flat arrays once, and then makes a single
compiled call per control step that runs all substeps (no Python per substep). Integrators are
entries of :data:`INTEGRATORS`; each one is a compiled driver with the same arguments, so new
ones plug in without touching forces, colliders or tearing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import _validate as check
from ._kernels.integrate import run_semi_implicit
from ._kernels.grid import GridLayout
from ._kernels import integrators as _alt
from .scene import Scene
from .state import ClothState


class SimulationDiverged(FloatingPointError):
    """The state became non-finite (NaN/inf). Raised by :meth:`Solver.step` unless
    ``on_nonfinite="flag"``, in which case :attr:`StepInfo.finite` is False instead."""


@dataclass(frozen=True)
class IntegratorSpec:
    driver: Callable
    explicit: bool  # stability-limited: substeps are chosen from the bound
    order: int
    stability: Callable[[float, float], float]  # (omega_max, damping_rate) -> largest stable h


def _symplectic_euler_limit(omega: float, c: float) -> float:
    # Update matrix of x'' = -ω²x - c x' has det 1 - hc and trace 2 - h²ω² - hc: stable iff
    # h²ω² + 2hc ≤ 4, i.e. h ≤ (-c + sqrt(c² + 4ω²)) / ω².
    if omega <= 0.0:
        return 2.0 / c if c > 0 else math.inf
    return (-c + math.sqrt(c * c + 4.0 * omega * omega)) / (omega * omega)


INTEGRATORS: dict[str, IntegratorSpec] = {
    "semi_implicit": IntegratorSpec(run_semi_implicit, True, 1, _symplectic_euler_limit),
    "explicit_euler": IntegratorSpec(_alt.run_explicit_euler, True, 1, _alt.explicit_euler_limit),
    "verlet": IntegratorSpec(_alt.run_verlet, True, 2, _alt.verlet_limit),
    "rk4": IntegratorSpec(_alt.run_rk4, True, 4, _alt.rk4_limit),
    "implicit_euler": IntegratorSpec(_alt.run_implicit_euler, False, 1, _alt.unconditional),
    "xpbd": IntegratorSpec(_alt.run_xpbd, False, 1, _alt.unconditional),
}


@dataclass
class Control:
    """Per control step input: handle velocity (m/s) and, if the scene has wind, the current
    wind force density (N/m²). Shapes ``(3,)`` for one cloth or ``(batch, 3)``."""

    handle_velocity: np.ndarray | tuple = (0.0, 0.0, 0.0)
    wind: np.ndarray | None = None


@dataclass(frozen=True)
class StepInfo:
    torn: np.ndarray  # springs torn during this step, one count per cloth
    finite: np.ndarray  # per cloth: state still finite
    substeps: int


class Solver:
    """Steps a scene with a chosen integrator.

    Args:
        scene: the :class:`Scene` to simulate.
        dt: control-step duration in seconds (> 0).
        substeps: substeps per control step; ``None`` picks the fewest that keep explicit
            integrators within ``safety`` × their stability bound. A forced value beyond the
            bound raises ``ValueError`` (pass ``allow_unstable=True`` to study the blow-up).
        integrator: a key of :data:`INTEGRATORS`.
        batch: number of cloths stepped together (None: a single cloth).
        safety: fraction of the stability bound used when choosing substeps, in (0, 1].
        on_nonfinite: ``"raise"`` (:class:`SimulationDiverged`) or ``"flag"``.
    """

    def __init__(self, scene: Scene, dt: float = 0.05, *, substeps: int | None = None,
                 integrator: str = "semi_implicit", batch: int | None = None, safety: float = 0.5,
                 allow_unstable: bool = False, on_nonfinite: str = "raise") -> None:
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        if on_nonfinite not in ("raise", "flag"):
            raise ValueError(f"on_nonfinite must be 'raise' or 'flag', got {on_nonfinite!r}")
        self.scene = scene
        self.model = model = scene.model
        self.dt = check.positive("dt", dt)
        self.safety = check.in_range("safety", safety, 1e-6, 1.0)
        self.integrator = integrator
        self.spec = INTEGRATORS[integrator]
        self.batch = None if batch is None else check.integer("batch", batch, 1)
        self.on_nonfinite = on_nonfinite

        self.h_max = self.spec.stability(model.omega_max(), self.damping_rate())
        if self.spec.explicit and not self.h_max > 0.0 and not (allow_unstable and substeps is not None):
            raise ValueError(f"{integrator} is unstable at every step size for this scene (no damping: "
                             "its stability bound is 0); add spring damping or drag, or choose "
                             "another integrator")
        if substeps is None:
            substeps = max(1, math.ceil(self.dt / (self.safety * self.h_max))) if self.spec.explicit else 1
        self.substeps = check.integer("substeps", substeps, 1, 10_000_000)
        self.h = self.dt / self.substeps
        if self.spec.explicit and self.h > self.h_max and not allow_unstable:
            raise ValueError(
                f"substeps={self.substeps} gives h={self.h:.3g} s, beyond the {integrator} stability "
                f"bound {self.h_max:.3g} s for this cloth (ω_max={model.omega_max():.3g} rad/s); use "
                f"substeps >= {math.ceil(self.dt / self.h_max)} or substeps=None")
        self._pack()

    def damping_rate(self) -> float:
        return self.model.damping_rate_max() + (self.scene.drag or 0.0)

    def _pack(self) -> None:
        m, sc = self.model, self.scene
        b = self.batch or 1
        n, s = m.n_particles, m.n_springs
        off_p = (np.arange(b) * n)[:, None]
        off_s = (np.arange(b) * s)[:, None]
        self._si = np.ascontiguousarray((m.springs[:, 0][None] + off_p).ravel())
        self._sj = np.ascontiguousarray((m.springs[:, 1][None] + off_p).ravel())
        self._rest = np.tile(m.rest_length, b)
        self._k = np.tile(m.stiffness, b)
        self._nu = np.tile(m.damping, b)
        inc = m.incidence[None] + off_s[:, :, None]
        inc[np.broadcast_to(m.incidence[None] == s, inc.shape)] = b * s  # padding → shared zero row
        self._inc = np.ascontiguousarray(inc.reshape(b * n, -1))
        self._inc_sign = np.ascontiguousarray(np.tile(m.incidence_sign, (b, 1)))
        self._mass = np.tile(m.mass, b)
        self._inv_mass = np.tile(m.inv_mass, b)
        self._fs = np.zeros((b * s + 1, 3))
        self._pinned = (m.pinned[None] + off_p).ravel()
        self._handle = None if m.handle < 0 else (m.handle + off_p[:, 0])
        p = sc.packed
        self._gravity = p["gravity"]
        self._colliders = (p["planes"], p["spheres"], p["capsules"], p["boxes"])
        self._drag = None if sc.drag is None else float(sc.drag)
        t = sc.tearing
        self._max_force = None if t is None or t.max_force is None else float(t.max_force)
        self._max_strain = None if t is None or t.max_strain is None else float(t.max_strain)
        density = m.total_mass / (m.width * m.height)
        self._wind_per_mass = None
        if sc.wind is not None:
            self._wind_per_mass = np.repeat(np.asarray(sc.wind.force_density, float)[None] / density, b, 0)
        self._density = density
        # Grid cloths take the stencil layout of the semi-implicit driver: same physics, vectorised.
        self._grid = GridLayout.build(m, self.batch) if self.spec.driver is run_semi_implicit else None

    # -- public API ----------------------------------------------------------------------------
    def make_state(self) -> ClothState:
        return ClothState.from_model(self.model, self.batch)

    def step(self, state_in: ClothState, state_out: ClothState | None = None,
             control: Control | None = None) -> StepInfo:
        """Advance ``state_in`` by ``dt`` into ``state_out`` (default: in place)."""
        if state_out is None:
            state_out = state_in
        elif state_out is not state_in:
            state_out.assign(state_in)
        st = state_out
        b = self.batch or 1
        shape = (b, self.model.n_particles, 3) if self.batch else (self.model.n_particles, 3)
        for name in ("x", "v"):
            a = getattr(st, name)
            if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError(f"state.{name} must be a C-contiguous float64 array of shape {shape}")
        x = st.x.reshape(-1, 3)
        v = st.v.reshape(-1, 3)
        alive = st.alive.reshape(-1)
        control = control or Control()
        hv = np.asarray(control.handle_velocity, dtype=np.float64)
        if hv.shape not in ((3,), (b, 3)):
            raise ValueError(f"control.handle_velocity must have shape (3,) or ({b}, 3), got {hv.shape}")
        if not np.all(np.isfinite(hv)):
            raise ValueError("control.handle_velocity must be finite (no NaN/inf)")
        wind = self._wind_per_mass
        if control.wind is not None:
            if self.scene.wind is None:
                raise ValueError("control.wind given but the scene has no wind (Scene(wind=Wind(...)))")
            w = check.finite_array("control.wind", control.wind)
            wind = np.ascontiguousarray(np.broadcast_to(w.reshape(-1, 3), (b, 3))) / self._density

        v[self._pinned] = 0.0
        if self._handle is not None:
            v[self._handle] = hv
        torn_before = st.alive.reshape(b, -1).sum(axis=1) if self._tears else None
        planes, spheres, capsules, boxes = self._colliders
        if self._grid is not None:
            self._grid.run(self.substeps, self.h, x, v, alive, self._gravity, self._drag, wind, planes,
                           spheres, capsules, boxes, self._max_force, self._max_strain)
        else:
            self.spec.driver(self.substeps, self.h, x, v, alive, self._si, self._sj, self._rest, self._k,
                             self._nu, self._fs, self._inc, self._inc_sign, self._mass, self._inv_mass,
                             self._gravity, self._drag, wind, self.model.n_particles, planes, spheres,
                             capsules, boxes, self._max_force, self._max_strain)
        st.t += self.dt
        if self._tears:
            torn = np.rint(torn_before - st.alive.reshape(b, -1).sum(axis=1)).astype(np.int64)
        else:
            torn = np.zeros(b, dtype=np.int64)
        finite = np.isfinite(st.x.reshape(b, -1)).all(axis=1) & np.isfinite(st.v.reshape(b, -1)).all(axis=1)
        if self.on_nonfinite == "raise" and not finite.all():
            raise SimulationDiverged(
                f"state became non-finite during a {self.integrator} step (h={self.h:.3g} s); "
                "reduce dt, raise substeps or use a stiffer-stable integrator")
        return StepInfo(torn=torn, finite=finite, substeps=self.substeps)

    @property
    def _tears(self) -> bool:
        return self._max_force is not None or self._max_strain is not None
