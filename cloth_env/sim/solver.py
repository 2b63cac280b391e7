"""Solver: advances a :class:`ClothState` by one control step, ``state_in → state_out``.

The host side validates, packs the scene into flat arrays once, and then makes a single
compiled call per control step that runs all substeps (no Python per substep). Integrators are
entries of :data:`INTEGRATORS`; each one is a compiled driver with the same arguments, so new
ones plug in without touching forces, colliders or tearing.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import _validate as check
from . import bounds as _bounds
from . import params as _params
from .params import ClothParams
from ._kernels.integrate import run_semi_implicit
from ._kernels.grid import GridLayout
from ._kernels import integrators as _alt
from ._kernels.projective import DEFAULT_ITERATIONS, ProjectiveStepper, run_projective_fresh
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
    # Integrators with state across steps (a factor cache): ``prepare(solver)`` returns the
    # callable the solver steps with (the driver's signature) instead of ``driver``; it may have
    # ``invalidate(rows)``, called when ``set_params`` changes those cloths. None: call ``driver``.
    prepare: Callable | None = None
    # Iterative integrators: the default of ``Solver(iterations=None)``; None: no iteration count.
    iterations: int | None = None


def _projective(solver: "Solver") -> ProjectiveStepper:
    return ProjectiveStepper(solver, solver.iterations, solver.chebyshev_rho)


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
    # Projective dynamics (Liu et al. 2013): backward Euler by local/global iterations on a
    # prefactored matrix; converges to nonlinear backward Euler as iterations grow, and every
    # iterate is stable (cloth_env/sim/_kernels/projective.py).
    "projective": IntegratorSpec(run_projective_fresh, False, 1, _alt.unconditional,
                                 prepare=_projective, iterations=DEFAULT_ITERATIONS),
}


#: Allowed ``Solver(dtype=...)``: the precision of the buffers and arithmetic of the kernels.
DTYPES = ("float64", "float32")

#: Default Jacobi sweeps of the strain limiter per substep (``Solver(strain_limit_sweeps=None)``):
#: on ClothDrag-v1 at a 2 % limit, 4 sweeps hold the target drape at 2.1 % (docs: stiff cloth).
STRAIN_LIMIT_SWEEPS = 4



@functools.lru_cache(maxsize=4096)
def _limit(stability: Callable[[float, float], float], omega: float, c: float) -> float:
    # The Verlet/RK4 bounds scan eigenvalues (ms each): cloths drawn from a few settings repeat.
    return stability(omega, c)


def _cloth_limits(model, drag, params: ClothParams, spec: IntegratorSpec,
                  bound: str = "gershgorin") -> tuple[np.ndarray, np.ndarray]:
    """Per cloth of (expanded) ``params``: ω_max (from ``bound``) and the largest stable substep h."""
    if bound == "spectral":
        omega, c = _bounds.spectral_bounds(model, drag, params.stiffness_scale, params.damping_scale,
                                           params.mass_scale)
    else:
        omega, c = _params.cloth_bounds(model, drag, params)
    h = np.array([_limit(spec.stability, float(w), float(r)) for w, r in zip(omega, c)])
    return omega, h


MAX_SUBSTEPS = 10_000_000  # the largest substep count a solver takes (per control step)


def _auto_substeps(dt: float, safety: float, h_max: float, integrator: str, which: str) -> int:
    """Fewest substeps of ``dt`` within ``safety`` × ``h_max``; a ``ValueError`` naming ``dt`` and
    its allowed range if that is more than :data:`MAX_SUBSTEPS` (a control step too long to
    simulate, not a substep count the caller chose)."""
    ratio = dt / (safety * h_max)
    if not ratio <= MAX_SUBSTEPS:
        dt_max = MAX_SUBSTEPS * safety * h_max
        raise ValueError(f"dt must be a real number in (0, {dt_max:.3g}] s for {which} with {integrator}: at "
                         f"safety={safety:g} × its stability bound {h_max:.3g} s, dt={dt!r} needs more than "
                         f"{MAX_SUBSTEPS:,} substeps per control step")
    return max(1, math.ceil(ratio))


def stable_substeps(scene: Scene, dt: float, params: ClothParams | None = None,
                    integrator: str = "semi_implicit", safety: float = 0.5,
                    bound: str = "gershgorin") -> int:
    """Fewest substeps per control step ``dt`` that keep every cloth of ``params`` (or the scene's
    cloth, ``params=None``) within ``safety`` × the integrator's stability bound at the ``bound``
    estimate of ω_max (:mod:`.bounds`); 1 for the unconditionally stable integrators. The value
    ``Solver(..., substeps=None)`` picks."""
    check.instance("scene", scene, Scene, "a Scene")
    check.choice("integrator", integrator, sorted(INTEGRATORS))
    check.choice("bound", bound, _bounds.BOUNDS)
    dt = check.positive("dt", dt)
    safety = check.in_range("safety", safety, 1e-6, 1.0)
    spec = INTEGRATORS[integrator]
    if params is None:
        h_max = spec.stability(*_bounds.model_bounds(scene.model, scene.drag, bound))
    else:
        if not isinstance(params, ClothParams):
            raise TypeError(f"params must be a ClothParams or None, got {type(params).__name__}")
        h_max = float(np.min(_cloth_limits(scene.model, scene.drag, params.expand(params.batch or 1), spec,
                                           bound)[1]))
    if not spec.explicit:
        return 1
    if not h_max > 0.0:
        raise ValueError(f"{integrator} is unstable at every step size for this scene (no damping: its "
                         "stability bound is 0); add spring damping or drag, or choose another integrator")
    which = "this scene" if params is None else "the stiffest cloth of params"
    return _auto_substeps(dt, safety, h_max, integrator, which)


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
        bound: how ω_max is estimated (:mod:`.bounds`): ``"gershgorin"`` (row sums, the default)
            or ``"spectral"`` (largest eigenvalue of the spring-weighted Laplacian: a bound valid in
            every configuration, 1.26× tighter on the default cloth).
        on_nonfinite: ``"raise"`` (:class:`SimulationDiverged`) or ``"flag"``.
        params: per-cloth material and colliders (:class:`ClothParams`, ``batch`` cloths, or
            fields broadcast to all), or ``None``: every cloth is the scene's. Substeps (when
            ``None``) are chosen from the stiffest cloth; :meth:`set_params` changes cloths later.
        iterations: local/global iterations per substep of an iterative integrator
            (``"projective"``), an int in [1, 10000]; ``None``: its default (``INTEGRATORS[name]
            .iterations``, 10 for projective). Giving it to a non-iterative integrator raises.
        chebyshev_rho: Chebyshev acceleration of ``"projective"`` (Wang 2015) with this estimate of
            the plain iteration's spectral radius, in [0, 1); ``None`` or 0: off. Too large a value
            makes the iteration diverge.
        dtype: precision of the kernels, ``"float64"`` (default) or ``"float32"``. With
            ``"float32"`` the stencil buffers, material, colliders, gravity, drag, wind, tearing
            thresholds and every operation of the substeps are float32 (≈ 7 significant digits,
            faster: twice the SIMD lanes). The :class:`ClothState` stays float64 either way: it is
            converted into the float32 buffers once per control step and back (exactly, as
            every float32 is a float64), so states, observations and diagnostics keep their
            types. float32 needs ``integrator="semi_implicit"`` on a grid cloth (the stencil
            path); other combinations raise ``ValueError``.
        strain_limit: largest strain ``(|d| - L0)/L0`` a spring is let keep, a float in
            [1e-6, 10], or ``None`` (off, the default). After each substep's integration, every
            live spring longer than ``(1 + strain_limit) L0`` is pulled back toward it (Provot
            1995, "Deformation constraints in a mass-spring model"): its ends move by their
            inverse-mass shares of the excess, each particle by the mean over its over-stretched
            springs, velocities corrected alike; contacts follow. It caps the stretch of a soft
            cloth, so a cloth that stretches a few percent needs the substeps of its soft
            springs instead of stiff ones. A stretch the sweeps cannot remove (the handle
            dragged beyond the cloth's reach) stays; tearing still applies. Needs
            ``integrator="semi_implicit"`` on a grid cloth (the stencil path).
        strain_limit_sweeps: Jacobi sweeps of the strain limiter per substep, an int in
            [1, 100], or ``None``: :data:`STRAIN_LIMIT_SWEEPS` (4). Each sweep costs about a
            quarter of a substep; more sweeps hold a small limit more closely. Only with
            ``strain_limit``.
    """

    def __init__(self, scene: Scene, dt: float = 0.05, *, substeps: int | None = None,
                 integrator: str = "semi_implicit", batch: int | None = None, safety: float = 0.5,
                 allow_unstable: bool = False, on_nonfinite: str = "raise",
                 params: ClothParams | None = None, bound: str = "gershgorin",
                 iterations: int | None = None, chebyshev_rho: float | None = None,
                 dtype: str = "float64", strain_limit: float | None = None,
                 strain_limit_sweeps: int | None = None) -> None:
        check.instance("scene", scene, Scene, "a Scene")
        check.choice("integrator", integrator, sorted(INTEGRATORS))
        self.dtype = check.choice("dtype", dtype, DTYPES)
        self._ftype = np.float32 if dtype == "float32" else np.float64
        if dtype != "float64" and integrator != "semi_implicit":
            raise ValueError(f"dtype={dtype!r} needs integrator='semi_implicit' (the grid stencil path), "
                             f"got integrator={integrator!r}; use dtype='float64' for {integrator}")
        check.choice("bound", bound, _bounds.BOUNDS)
        self.bound = bound
        self.strain_limit = check.in_range("strain_limit", strain_limit, 1e-6, 10.0, none=True)
        sweeps = check.integer("strain_limit_sweeps", strain_limit_sweeps, 1, 100, none=True)
        if sweeps is not None and self.strain_limit is None:
            raise ValueError(f"strain_limit_sweeps must be None without strain_limit (it sets the strain "
                             f"limiter's sweeps), got {strain_limit_sweeps!r}")
        self.strain_limit_sweeps = STRAIN_LIMIT_SWEEPS if sweeps is None else sweeps
        if self.strain_limit is not None:
            if integrator != "semi_implicit":
                raise ValueError(f"strain_limit needs integrator='semi_implicit' (the grid stencil path), "
                                 f"got integrator={integrator!r}; use strain_limit=None for {integrator}")
        iterations = check.integer("iterations", iterations, 1, 10_000, none=True)
        if chebyshev_rho is not None:
            chebyshev_rho = check.in_range("chebyshev_rho", chebyshev_rho, 0.0, 1.0)
            if chebyshev_rho >= 1.0:
                raise ValueError(f"chebyshev_rho must be in [0, 1) (a spectral radius estimate), got {chebyshev_rho!r}")
        default_iterations = INTEGRATORS[integrator].iterations
        if default_iterations is None:
            for name, value in (("iterations", iterations), ("chebyshev_rho", chebyshev_rho)):
                if value is not None:
                    iterative = sorted(n for n, sp in INTEGRATORS.items() if sp.iterations is not None)
                    raise ValueError(f"{name} must be None for integrator={integrator!r}: it applies to the "
                                     f"iterative integrators {iterative} only")
        self.iterations = default_iterations if iterations is None else iterations
        self.chebyshev_rho = 0.0 if chebyshev_rho is None else chebyshev_rho
        check.choice("on_nonfinite", on_nonfinite, ("raise", "flag"))
        allow_unstable = check.boolean("allow_unstable", allow_unstable)
        substeps = check.integer("substeps", substeps, 1, MAX_SUBSTEPS, none=True)
        self.scene = scene
        self.model = model = scene.model
        self.dt = check.positive("dt", dt)
        self.safety = check.in_range("safety", safety, 1e-6, 1.0)
        self.integrator = integrator
        self.spec = INTEGRATORS[integrator]
        self.batch = None if batch is None else check.integer("batch", batch, 1)
        self.on_nonfinite = on_nonfinite

        params = self._expand_params(params, self.batch or 1, "params")
        if params is not None:
            _params.check_colliders(scene, params)
        # Per cloth (params given): bounds of each scaled cloth, h_max the smallest of them.
        self._cloth_omega = self._cloth_h_max = None
        self._limit_memo: dict[bytes, tuple[float, float]] = {}  # see _limits
        if params is None:
            omega, rate = _bounds.model_bounds(model, scene.drag, bound)
            self.h_max = self.spec.stability(omega, rate)
            which = "this cloth"
        else:
            self._cloth_omega, self._cloth_h_max = _cloth_limits(model, scene.drag, params, self.spec,
                                                                 bound)
            worst = int(np.argmin(self._cloth_h_max))
            omega, self.h_max = float(self._cloth_omega[worst]), float(self._cloth_h_max[worst])
            which = f"cloth {worst} of params" if (self.batch or 1) > 1 else "this cloth (with params)"
        if self.spec.explicit and not self.h_max > 0.0 and not (allow_unstable and substeps is not None):
            raise ValueError(f"{integrator} is unstable at every step size for this scene (no damping: "
                             "its stability bound is 0); add spring damping or drag, or choose "
                             "another integrator")
        if substeps is None:
            substeps = (_auto_substeps(self.dt, self.safety, self.h_max, integrator, which)
                        if self.spec.explicit else 1)
        self.substeps = check.integer("substeps", substeps, 1, MAX_SUBSTEPS)
        self.h = self.dt / self.substeps
        if self.spec.explicit and self.h > self.h_max and not allow_unstable:
            raise ValueError(
                f"substeps={self.substeps} gives h={self.h:.3g} s, beyond the {integrator} stability "
                f"bound {self.h_max:.3g} s for {which} (ω_max={omega:.3g} rad/s); use "
                f"substeps >= {math.ceil(self.dt / self.h_max)} or substeps=None")
        self._pack()
        self._cloth_colliders = None  # per-cloth collider arrays once params are in use
        if params is not None:
            self._enable_params()
            self._write_params(np.arange(self.batch or 1), params)
        # What step() calls: the driver, or the stateful stepper of an integrator with `prepare`.
        self._driver = self.spec.driver if self.spec.prepare is None else self.spec.prepare(self)

    def damping_rate(self) -> float:
        return _bounds.model_bounds(self.model, self.scene.drag, self.bound)[1]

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
        self._grid = (GridLayout.build(m, self.batch, self._ftype) if self.spec.driver is run_semi_implicit
                      else None)
        if self._grid is None and self.dtype != "float64":
            raise ValueError(f"dtype={self.dtype!r} needs a grid cloth (build_grid_cloth springs: structural, "
                             "shear, bending) for the stencil path; this model is not one: use "
                             "dtype='float64'")
        if self._grid is None and self.strain_limit is not None:
            raise ValueError("strain_limit needs a grid cloth (build_grid_cloth springs: structural, shear, "
                             "bending) for the stencil path; this model is not one: use strain_limit=None")
        # The kernels' scalars in their precision (the same objects for float64).
        f = self._ftype
        cast = (lambda a: a) if f is np.float64 else (lambda a: None if a is None else f(a))
        self._k_h = cast(self.h)
        self._k_gravity = self._gravity if f is np.float64 else self._gravity.astype(f)
        self._k_drag, self._k_max_force, self._k_max_strain = map(
            cast, (self._drag, self._max_force, self._max_strain))
        self._k_stretch = None if self.strain_limit is None else cast(1.0 + self.strain_limit)
        self._sync_colliders()

    def _sync_colliders(self) -> None:
        """The colliders as the kernels take them: the packed arrays, or float32 copies."""
        if self._ftype is np.float64:
            self._k_colliders = self._colliders
        else:
            self._k_colliders = tuple(None if c is None else c.astype(self._ftype) for c in self._colliders)

    # -- per-cloth parameters ----------------------------------------------------------------------
    @staticmethod
    def _expand_params(params, batch: int, name: str) -> ClothParams | None:
        if params is None:
            return None
        if not isinstance(params, ClothParams):
            raise TypeError(f"{name} must be a ClothParams or None, got {type(params).__name__}")
        return params.expand(batch, name)

    def _enable_params(self) -> None:
        """Switch to per-cloth buffers: wind density per cloth, colliders as ``(n, batch, width)``
        arrays (a new compiled specialisation, built once). Material already has per-cloth buffers."""
        b = self.batch or 1
        m = self.model
        self._scales = (np.ones((b, 3)), np.ones((b, 3)), np.ones(b))
        self._collider_sets = [self.scene.colliders] * b
        self._density = np.full((b, 1), m.total_mass / (m.width * m.height))
        if self._cloth_h_max is None:
            self._cloth_omega = np.full(b, _bounds.model_bounds(m, self.scene.drag, self.bound)[0])
            self._cloth_h_max = np.full(b, self.h_max)
        cc = _params.pack_cloth_colliders(self.scene, None, b)
        self._cloth_colliders = cc
        self._colliders = tuple(cc[k] for k in _params.KINDS)
        self._sync_colliders()

    def _write_params(self, rows: np.ndarray, p: ClothParams) -> None:
        """Fill the buffers of cloths ``rows`` from ``p`` (expanded to ``len(rows)``, validated)."""
        m = self.model
        b = self.batch or 1
        n, s = m.n_particles, m.n_springs
        k = m.stiffness[None] * p.stiffness_scale[:, m.family]
        nu = m.damping[None] * p.damping_scale[:, m.family]
        mass = m.mass[None] * p.mass_scale[:, None]
        inv_mass = np.where(m.inv_mass[None] > 0.0, 1.0 / mass, 0.0)  # pins and handle stay kinematic
        self._k.reshape(b, s)[rows] = k
        self._nu.reshape(b, s)[rows] = nu
        self._mass.reshape(b, n)[rows] = mass
        self._inv_mass.reshape(b, n)[rows] = inv_mass
        if self._grid is not None:
            self._grid.set_material(rows, k, nu, mass, inv_mass)
        self._density[rows, 0] = m.total_mass / (m.width * m.height) * p.mass_scale
        if self._wind_per_mass is not None:
            self._wind_per_mass[rows] = (np.asarray(self.scene.wind.force_density, float)[None]
                                         / self._density[rows])
        sets = p.colliders if p.colliders is not None else [self.scene.colliders] * len(rows)
        _params.write_cloth_colliders(self._cloth_colliders, rows, sets)
        for r, cols in zip(rows, sets):
            self._collider_sets[r] = tuple(cols)
        self._sync_colliders()
        for full, new in zip(self._scales, (p.stiffness_scale, p.damping_scale, p.mass_scale)):
            full[rows] = new

    def _rows(self, rows) -> np.ndarray:
        b = self.batch or 1
        if isinstance(rows, slice):
            return np.arange(b)[rows]
        if isinstance(rows, (bool, np.bool_)):
            raise TypeError(f"rows must be a cloth index, a sequence of them or a boolean mask, got {rows!r}")
        a = np.asarray(rows)
        if a.dtype == bool:
            if a.shape != (b,):
                raise ValueError(f"rows as a boolean mask must have shape ({b},), got {a.shape}")
            return np.flatnonzero(a)
        if a.size == 0:
            return np.zeros(0, dtype=np.int64)
        if not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"rows must be integer cloth indices in [0, {b - 1}], got {rows!r}")
        a = a.reshape(-1).astype(np.int64)
        if np.any((a < 0) | (a >= b)):
            raise ValueError(f"rows must be cloth indices in [0, {b - 1}], got {rows!r}")
        if np.unique(a).size != a.size:
            raise ValueError(f"rows must not repeat a cloth, got {rows!r}")
        return a

    def set_params(self, rows, params: ClothParams, *, allow_unstable: bool = False) -> None:
        """Give cloths ``rows`` (index, sequence, slice or boolean mask) new parameters in place,
        e.g. when a sub-env resets to a newly drawn scene. Other cloths are not touched and nothing
        is recompiled (a solver built with ``params=None`` compiles its per-cloth variant once, on
        the first call). ``params`` describes ``len(rows)`` cloths (or broadcasts to them); a cloth
        with no colliders given gets ``scene.colliders``.

        Raises ``ValueError`` if a new cloth would exceed the integrator's stability bound at the
        solver's step ``h`` (``allow_unstable=True`` skips that check); substeps never change.
        """
        rows = self._rows(rows)
        allow_unstable = check.boolean("allow_unstable", allow_unstable)
        if not isinstance(params, ClothParams):
            raise TypeError(f"params must be a ClothParams, got {type(params).__name__}")
        p = params.expand(rows.size, "params")
        _params.check_colliders(self.scene, p)
        if rows.size == 0:
            return
        omega, h_max = self._limits(p)
        if self.spec.explicit and not allow_unstable and np.any(self.h > h_max):
            i = int(np.argmin(h_max))
            need = math.ceil(self.dt / h_max[i]) if h_max[i] > 0 else "none (the bound is 0)"
            raise ValueError(
                f"params: cloth {int(rows[i])} (stiffness_scale={p.stiffness_scale[i].tolist()}, "
                f"mass_scale={float(p.mass_scale[i])}) needs h <= {h_max[i]:.3g} s for {self.integrator} "
                f"(ω_max={omega[i]:.3g} rad/s) but the solver steps h={self.h:.3g} s "
                f"({self.substeps} substeps; {need} needed): build the solver with params of the "
                "stiffest cloth (see stable_substeps), or pass allow_unstable=True")
        if self._cloth_colliders is None:
            self._enable_params()
        self._write_params(rows, p)
        if hasattr(self._driver, "invalidate"):
            self._driver.invalidate(rows)
        self._cloth_omega[rows] = omega
        self._cloth_h_max[rows] = h_max
        self.h_max = float(self._cloth_h_max.min())

    def _limits(self, p: ClothParams) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_cloth_limits` of ``p``'s cloths, remembered per cloth by its scales (the bounds
        depend on nothing else of this solver's): a vector env's resets draw the same few hundred
        scenes again and again, and the spectral bound is an eigenvalue solve per cloth (≈ 7 ms;
        5 % of a PPO training step's wall time when it ran at every reset)."""
        keys = [np.concatenate([p.stiffness_scale[i], p.damping_scale[i], p.mass_scale[i:i + 1]]).tobytes()
                for i in range(p.batch)]
        row_of: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            row_of.setdefault(key, i)
        rows = [i for key, i in row_of.items() if key not in self._limit_memo]
        if len(self._limit_memo) + len(rows) > 4096:  # scales drawn afresh every reset: no reuse
            self._limit_memo.clear()
        if rows:
            omega, h = _cloth_limits(self.model, self.scene.drag, p.select(rows), self.spec, self.bound)
            for r, w, hh in zip(rows, omega, h):
                self._limit_memo[keys[r]] = (w, hh)
        omega = np.array([self._limit_memo[key][0] for key in keys])
        h_max = np.array([self._limit_memo[key][1] for key in keys])
        return omega, h_max

    @property
    def params(self) -> ClothParams | None:
        """The current per-cloth parameters (copies), or ``None`` if the solver never had any."""
        if self._cloth_colliders is None:
            return None
        same = all(c is self.scene.colliders for c in self._collider_sets)
        return ClothParams(*(a.copy() for a in self._scales),
                           colliders=None if same else list(self._collider_sets))

    @property
    def cloth_h_max(self) -> np.ndarray:
        """Largest stable substep (s) of each cloth; all equal to :attr:`h_max` without params."""
        if self._cloth_h_max is None:
            return np.full(self.batch or 1, self.h_max)
        return self._cloth_h_max.copy()

    # -- public API ----------------------------------------------------------------------------
    def make_state(self) -> ClothState:
        return ClothState.from_model(self.model, self.batch)

    @property
    def buffer_bytes(self) -> int | None:
        """Bytes of the grid kernel's buffers for the whole batch (None off the grid path)."""
        return None if self._grid is None else self._grid.nbytes

    @property
    def per_cloth_steps(self) -> bool:
        """Whether :meth:`step` takes per-cloth ``steps`` (batched, on the grid semi-implicit path)."""
        return self._grid is not None and self.batch is not None

    def step(self, state_in: ClothState, state_out: ClothState | None = None,
             control: Control | None = None, *, steps=None) -> StepInfo:
        """Advance ``state_in`` by ``dt`` into ``state_out`` (default: in place).

        ``steps`` (batched grid solvers, see :attr:`per_cloth_steps`): ints (batch,) >= 0; cloth
        ``b`` advances ``steps[b]`` control steps under the same control in this one call (0: not
        touched), bit for bit as many calls would. A vector env runs a resetting sub-env's whole
        start motion this way, next to the others' single step."""
        check.instance("state_in", state_in, ClothState, "a ClothState")
        check.instance("state_out", state_out, ClothState, "a ClothState", none=True)
        check.instance("control", control, Control, "a Control", none=True)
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
        s_shape = (b, self.model.n_springs) if self.batch else (self.model.n_springs,)
        if st.alive.shape != s_shape or st.alive.dtype != np.float64 or not st.alive.flags.c_contiguous:
            raise ValueError(f"state.alive must be a C-contiguous float64 array of shape {s_shape}")
        x = st.x.reshape(-1, 3)
        v = st.v.reshape(-1, 3)
        alive = st.alive.reshape(-1)
        control = control or Control()
        hv = check.array("control.handle_velocity", control.handle_velocity, finite=True,
                         expect=f"a finite real array of shape (3,) or ({b}, 3) (m/s)")
        if hv.shape not in ((3,), (b, 3)):
            raise ValueError(f"control.handle_velocity must have shape (3,) or ({b}, 3), got {hv.shape}")
        wind = self._wind_per_mass
        if control.wind is not None:
            if self.scene.wind is None:
                raise ValueError("control.wind must be None: the scene has no wind (give Scene(wind=Wind(...)))")
            w = check.finite_array("control.wind", control.wind)
            if w.size not in (3, 3 * b):
                raise ValueError(f"control.wind must have shape (3,) or ({b}, 3) (N/m²), got {w.shape}")
            wind = np.ascontiguousarray(np.broadcast_to(w.reshape(-1, 3), (b, 3))) / self._density

        moving = None
        if steps is not None:
            steps = self._step_counts(steps)
            if not steps.all():
                moving = np.repeat(steps > 0, self.model.n_particles)  # rows of x, v that step
        if moving is None:
            v[self._pinned] = 0.0
            if self._handle is not None:
                v[self._handle] = hv
        else:  # a cloth that does not step keeps its state, velocities included
            b_idx = np.flatnonzero(steps > 0)
            v[self._pinned[moving[self._pinned]]] = 0.0
            if self._handle is not None:
                v[self._handle[b_idx]] = hv if hv.ndim == 1 else hv[b_idx]
        if self._grid is not None:  # its kernel counts the tears and checks finiteness itself
            if wind is not None and self._ftype is not np.float64:
                wind = wind.astype(self._ftype)
            torn, finite = self._grid.run(self.substeps, self._k_h, x, v, alive, self._k_gravity,
                                          self._k_drag, wind, *self._k_colliders, self._k_max_force,
                                          self._k_max_strain, steps, self._k_stretch,
                                          self.strain_limit_sweeps)
        else:
            torn_before = st.alive.reshape(b, -1).sum(axis=1) if self._tears else None
            planes, spheres, capsules, boxes = self._colliders
            self._driver(self.substeps, self.h, x, v, alive, self._si, self._sj, self._rest, self._k,
                             self._nu, self._fs, self._inc, self._inc_sign, self._mass, self._inv_mass,
                             self._gravity, self._drag, wind, self.model.n_particles, planes, spheres,
                             capsules, boxes, self._max_force, self._max_strain)
            if self._tears:
                torn = np.rint(torn_before - st.alive.reshape(b, -1).sum(axis=1)).astype(np.int64)
            else:
                torn = np.zeros(b, dtype=np.int64)
            finite = (np.isfinite(st.x.reshape(b, -1)).all(axis=1)
                      & np.isfinite(st.v.reshape(b, -1)).all(axis=1))
        st.t += self.dt if steps is None else steps * self.dt
        if self.on_nonfinite == "raise" and not finite.all():
            raise SimulationDiverged(
                f"state became non-finite during a {self.integrator} step (h={self.h:.3g} s); "
                "reduce dt, raise substeps or use a stiffer-stable integrator")
        return StepInfo(torn=torn, finite=finite, substeps=self.substeps)

    def _step_counts(self, steps) -> np.ndarray:
        b = self.batch
        expect = f"None or an int array of shape ({b},) with values in [0, 1000000]"
        a = check._numeric("steps", steps, expect)
        if a.dtype.kind not in "iu":
            raise check.ArgumentTypeError(f"steps must be {expect}, got {check.describe(steps)}")
        if not self.per_cloth_steps:
            raise ValueError(f"steps must be None for this solver: per-cloth step counts need a batched "
                             f"grid cloth on the semi-implicit path (integrator={self.integrator!r}, "
                             f"batch={b}); see Solver.per_cloth_steps")
        if a.shape != (b,) or np.any(a < 0) or np.any(a > 1_000_000):
            raise ValueError(f"steps must be {expect}, got {check.describe(steps)}")
        return a.astype(np.int64)

    @property
    def _tears(self) -> bool:
        return self._max_force is not None or self._max_strain is not None
