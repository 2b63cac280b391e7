"""The ClothDrag task as array functions: scene, target drape, metrics, reward, termination.

Everything here works on arrays with any leading batch shape, ``x`` of shape ``(..., N, 3)``,
``alive`` of shape ``(..., S)``, so the single env (:mod:`cloth_env.envs.cloth_drag`) and a native
vector env step the same task code. :class:`TaskConfig` holds every scene and task parameter; it
is frozen and hashable, so the target drape is computed once per configuration and memoised.

Geometry of the default task (metres, z up, ground at z = 0)::

    pin (0, 0, 0.5) ●━━━━━━━━━━● handle (0.5, 0, 0.5)      cloth 0.5 × 0.5, 16 × 16, 0.1 kg,
                    ┃  cloth   ┃                            hanging in the x–z plane (y = 0),
                    ┃ (x–z)    ┃        ◯ sphere             bottom edge resting on the ground
    ground ─────────┸──────────┸─────── c = (0.25, 0.22, 0.12), r = 0.12, on the ground in front

The target drape is what the scripted controller (:func:`scripted_waypoints`, lift → swing over
the sphere → lower in front of it, at 0.25 m/s) produces in the same scene from the nominal start;
the simulator itself made it, so it is physically reachable without tearing. It leaves the pin
edge at ≈ 60 % strain (≈ 2.0 N); the default tearing force 2.2 N leaves a 10 % margin, which a
slow drape respects and a fast one (dynamic overshoot when the cloth lands) exceeds.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import asdict, dataclass, fields
from functools import lru_cache

import numpy as np

from ..sim import (INTEGRATORS, Control, Plane, Scene, Solver, Sphere, SpringFamily, Tearing,
                   Wind, build_grid_cloth)
from ..sim import _validate as check
from ..sim.bounds import BOUNDS
from ..sim.solver import DTYPES
from ..sim.state import ClothState
from . import _task_kernels as _kernels
from . import objectives
from .objectives import REWARD_MODES

SETTLE_STEPS = 20  # control steps from the flat rest shape to the sagged start shape (1 s)
OFFSET_STEPS = 5  # control steps that move the handle to its randomised start offset
# Waypoints of each scripted plan (m): the first from the handle's start, the others from the sphere
# centre, scaled by radius / 0.12 m (see scripted_waypoints).
PLAN_OFFSETS = {
    "swing_front": ((0.0, 0.1, 0.15), ((0.05, 0.23, 0.48), (0.05, 0.18, -0.02))),
    "lay_over": ((0.0, 0.03, 0.01), ((0.07, 0.03, 0.31), (-0.075, 0.22, 0.11))),
    # v2: lay_over tuned for the cover objective on training scenes 0-15, with a fourth waypoint
    # and v2's scripted_speed 0.268 m/s (`python -m agents.planner --tune-plan`): 0.465 -> 0.493 there.
    "drape": ((-0.019, 0.02, -0.006), ((0.08, -0.012, 0.299), (-0.084, 0.245, 0.121), (-0.06, 0.185, 0.101))),
}
SCRIPTED_PLANS = tuple(PLAN_OFFSETS)
OBJECTIVES = tuple(objectives.OBJECTIVES)  # target: distance to the plan's drape (v0, v1); cover: v2's cap cover at rest


@dataclass(frozen=True)
class TaskConfig:
    """Scene and task parameters of ClothDrag (units: m, kg, s, N). See the env's docstring."""

    rows: int = 16
    cols: int = 16
    size: float = 0.5
    mass: float = 0.1
    pin_height: float = 0.5
    stiffness: tuple = (100.0, 50.0, 10.0)  # structural, shear, bending (N/m)
    damping: tuple = (0.01, 0.005, 0.002)  # N·s/m
    sphere_center: tuple = (0.25, 0.22, 0.12)
    sphere_radius: float = 0.12
    sphere: bool = True  # False: no sphere in the physics (cost benchmarks); metrics keep its place
    friction: float = 0.8  # sphere (and ground, unless ground_friction is given)
    ground_friction: float | None = None  # None = friction
    max_force: float | None = 2.2  # tearing force per spring (N; scale with the spacing); None = no force test
    max_strain: float | None = None  # tearing strain (|d| - L0)/L0; None = the core's 1.0 if max_force is set
    drag: float | None = 0.1
    wind: tuple | None = None  # mean force density (N/m²), None = no wind
    gust_std: float = 0.0
    gust_tau: float = 0.5
    dt: float = 0.05
    substeps: int | None = None
    integrator: str = "semi_implicit"
    substep_bound: str = "gershgorin"  # ω_max estimate for substeps=None: "gershgorin" | "spectral"
    substep_safety: float = 0.5  # fraction of the integrator's stability bound used, in (0, 1]
    dtype: str = "float64"  # kernel precision, "float64" | "float32" (semi_implicit only); states stay float64
    strain_limit: float | None = None  # largest spring strain the solver lets stand (Solver.strain_limit); None = off
    strain_limit_sweeps: int | None = None  # the strain limiter's Jacobi sweeps per substep; None = the solver's 4
    max_handle_speed: float = 2.0
    workspace_low: tuple = (-0.25, -0.25, 0.02)
    workspace_high: tuple = (0.75, 0.75, 0.9)
    start_offset: float = 0.02  # handle start offset ~ U(-a, a)³ (m)
    start_velocity_noise: float = 0.02  # free-particle velocity noise σ (m/s)
    drape_scale: float = 0.05  # m, drape score = exp(-mean distance / drape_scale)
    reward_scale: float | None = None  # m, drape reward = exp(-mean distance / reward_scale); None = drape_scale
    reward_mode: str = "score"  # "score" | "log" | "progress" | "log_progress", see reward_terms
    progress_epsilon: float = 1e-3  # m, distance floor of the log rewards
    success_distance: float = 0.03  # m, success when mean distance ≤ this and not destroyed
    tear_penalty: float = 1.0  # reward per torn spring
    destroy_fraction: float = 0.05  # destroyed when more than this fraction of springs is torn
    reference_steps: int = 150
    scripted_speed: float = 0.25  # m/s of the reference controller
    scripted_plan: str = "swing_front"  # waypoints of the reference controller, see SCRIPTED_PLANS
    handle_reach: float | None = None  # m, the plan keeps the handle this close to the pin; None = no limit
    plan_ground_margin: bool = False  # the plan keeps the handle >= 3 cm above the ground (v1, v2; v0's plan: no)
    objective: str = "target"  # "target": exp(-distance to the plan's drape); "cover": the cap cover at rest (v2)
    cover_height: float = 0.005  # m, "cover": cloth this close to the sphere's surface lies on it
    cover_scale: float = 0.01  # m, "cover": a cap point's credit falls by e per cover_scale of cloth height above that
    rest_speed: float = 0.1  # m/s, "cover": the cloth rests below this mean speed; the score falls by e per rest_speed above
    success_score: float = 0.8  # "cover": success when the drape score is at least this and not destroyed
    cover_cap_deg: float = 60.0  # "cover": the cap the cloth should cover, this many degrees around +z

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        set_("rows", check.integer("rows", self.rows, 3, 256))
        set_("cols", check.integer("cols", self.cols, 3, 256))
        for name in ("size", "mass", "sphere_radius", "dt", "max_handle_speed", "drape_scale",
                     "success_distance", "gust_tau", "scripted_speed"):
            set_(name, check.positive(name, getattr(self, name)))
        for name in ("pin_height", "friction", "gust_std", "start_offset", "start_velocity_noise",
                     "tear_penalty"):
            set_(name, check.non_negative(name, getattr(self, name), allow_inf=name == "friction"))
        set_("destroy_fraction", check.in_range("destroy_fraction", self.destroy_fraction, 0.0, 1.0))
        set_("reference_steps", check.integer("reference_steps", self.reference_steps, 1, 100_000))
        for name in ("stiffness", "damping"):
            v = tuple(float(a) for a in check.vector(name, getattr(self, name)))
            if min(v) < 0:
                raise ValueError(f"{name} must be 3 finite real numbers >= 0 (structural, shear, bending), "
                                 f"got {getattr(self, name)!r}")
            set_(name, v)
        if self.stiffness[0] <= 0:
            raise ValueError(f"stiffness[0] (structural) must be > 0, got {self.stiffness[0]}")
        set_("sphere", check.boolean("sphere", self.sphere))
        set_("sphere_center", tuple(float(a) for a in check.vector("sphere_center", self.sphere_center)))
        lo = check.vector("workspace_low", self.workspace_low)
        hi = check.vector("workspace_high", self.workspace_high)
        if np.any(lo >= hi) or lo[2] < 0.0:
            raise ValueError(f"workspace_low must be < workspace_high with z >= 0 (ground), got {lo}, {hi}")
        set_("workspace_low", tuple(float(a) for a in lo))
        set_("workspace_high", tuple(float(a) for a in hi))
        start = np.array([self.size, 0.0, self.pin_height])
        if np.any(start - self.start_offset < lo) or np.any(start + self.start_offset > hi):
            raise ValueError(f"the handle start (size, 0, pin_height) = {start} ± start_offset must lie "
                             f"inside the workspace [workspace_low, workspace_high] = [{lo}, {hi}]")
        set_("reward_scale", check.positive("reward_scale", self.reward_scale, none=True))
        check.choice("reward_mode", self.reward_mode, REWARD_MODES)
        set_("progress_epsilon", check.positive("progress_epsilon", self.progress_epsilon))
        set_("max_force", check.positive("max_force", self.max_force, allow_inf=True, none=True))
        set_("max_strain", check.positive("max_strain", self.max_strain, allow_inf=True, none=True))
        set_("drag", check.non_negative("drag", self.drag, none=True))
        wind = check.vector("wind", self.wind, none=True)
        set_("wind", None if wind is None else tuple(float(a) for a in wind))
        set_("substeps", check.integer("substeps", self.substeps, 1, 1_000_000, none=True))
        check.choice("integrator", self.integrator, sorted(INTEGRATORS))
        check.choice("substep_bound", self.substep_bound, BOUNDS)
        set_("substep_safety", check.in_range("substep_safety", self.substep_safety, 1e-6, 1.0))
        check.choice("dtype", self.dtype, DTYPES)
        if self.dtype != "float64" and self.integrator != "semi_implicit":
            raise ValueError(f"dtype={self.dtype!r} needs integrator='semi_implicit', got "
                             f"integrator={self.integrator!r}; use dtype='float64'")
        set_("strain_limit", check.in_range("strain_limit", self.strain_limit, 1e-6, 10.0, none=True))
        set_("strain_limit_sweeps", check.integer("strain_limit_sweeps", self.strain_limit_sweeps, 1, 100,
                                                  none=True))
        if self.strain_limit_sweeps is not None and self.strain_limit is None:
            raise ValueError(f"strain_limit_sweeps must be None without strain_limit, got {self.strain_limit_sweeps!r}")
        if self.strain_limit is not None and self.integrator != "semi_implicit":
            raise ValueError(f"strain_limit needs integrator='semi_implicit', got integrator={self.integrator!r}; "
                             "use strain_limit=None")
        set_("ground_friction", check.non_negative("ground_friction", self.ground_friction,
                                                   allow_inf=True, none=True))
        check.choice("scripted_plan", self.scripted_plan, SCRIPTED_PLANS)
        set_("handle_reach", check.positive("handle_reach", self.handle_reach, none=True))
        set_("plan_ground_margin", check.boolean("plan_ground_margin", self.plan_ground_margin))
        objective = objectives.OBJECTIVES[check.choice("objective", self.objective, OBJECTIVES)]
        set_("cover_height", check.non_negative("cover_height", self.cover_height))
        set_("cover_scale", check.positive("cover_scale", self.cover_scale))
        set_("rest_speed", check.positive("rest_speed", self.rest_speed))
        set_("success_score", check.in_range("success_score", self.success_score, 0.0, 1.0))
        set_("cover_cap_deg", check.in_range("cover_cap_deg", self.cover_cap_deg, 1.0, 90.0))
        objective.check_reward_mode(self.reward_mode)

    @classmethod
    def from_kwargs(cls, **kwargs) -> "TaskConfig":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise ValueError(f"unknown ClothDrag argument(s) {unknown}; allowed: {sorted(names)}")
        return cls(**kwargs)

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def n_particles(self) -> int:
        return self.rows * self.cols

    @property
    def handle_start(self) -> np.ndarray:
        return np.array([self.size, 0.0, self.pin_height])


# -- scene ------------------------------------------------------------------------------------------
def build_scene(cfg: TaskConfig) -> Scene:
    """Cloth pinned at its top-left corner, handle at the top-right, sphere on the ground."""
    fam = [SpringFamily(k, nu) if k > 0 else None for k, nu in zip(cfg.stiffness, cfg.damping)]
    model = build_grid_cloth(cfg.rows, cfg.cols, cfg.size, cfg.size, mass=cfg.mass,
                             origin=(0.0, 0.0, cfg.pin_height), structural=fam[0], shear=fam[1],
                             bending=fam[2], pinned=("top_left",), handle="top_right")
    ground_mu = cfg.friction if cfg.ground_friction is None else cfg.ground_friction
    colliders = (Plane((0.0, 0.0, 1.0), 0.0, ground_mu),
                 Sphere(cfg.sphere_center, cfg.sphere_radius, cfg.friction))[:2 if cfg.sphere else 1]
    wind = None if cfg.wind is None else Wind(cfg.wind, cfg.gust_std, cfg.gust_tau)
    # max_strain=None (the field's documented default): the core's default strain test (Tearing's
    # 1.0) next to the force test, or no tearing without max_force either.
    if cfg.max_strain is None:
        tearing = None if cfg.max_force is None else Tearing(max_force=cfg.max_force)
    else:
        tearing = Tearing(max_force=cfg.max_force, max_strain=cfg.max_strain)
    return Scene(model, drag=cfg.drag, wind=wind, colliders=colliders, tearing=tearing)


def make_solver(cfg: TaskConfig, scene: Scene | None = None, batch: int | None = None,
                params=None, substeps: int | None = None, *, dtype: str | None = None,
                bound: str | None = None, allow_unstable: bool = False) -> Solver:
    """The solver of ``cfg`` (the one place a :class:`~cloth_env.sim.Solver` is built from a
    TaskConfig): it flags (never raises on) a non-finite state, so the env ends the episode instead.
    ``params``/``substeps``: per-cloth parameters and the step count of a variation set.
    ``dtype``, ``bound`` (None: ``cfg.dtype``, ``cfg.substep_bound``) and ``allow_unstable`` are
    the variations' overrides: the plan's rollouts run in float64, and a set settles at its
    known substeps without a per-cloth spectral bound."""
    return Solver(scene or build_scene(cfg), dt=cfg.dt, substeps=substeps or cfg.substeps,
                  integrator=cfg.integrator, batch=batch, on_nonfinite="flag", params=params,
                  bound=bound or cfg.substep_bound, safety=cfg.substep_safety, dtype=dtype or cfg.dtype,
                  allow_unstable=allow_unstable, strain_limit=cfg.strain_limit,
                  strain_limit_sweeps=cfg.strain_limit_sweeps)


def clip_handle_velocity(handle: np.ndarray, velocity: np.ndarray, cfg: TaskConfig) -> np.ndarray:
    """Largest part of ``velocity`` (..., 3) that keeps the handle inside the workspace box after
    one control step (per axis: the handle stops at the wall)."""
    lo, hi = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    target = handle + velocity * cfg.dt
    inside = (target >= lo) & (target <= hi)  # leave these axes exact (no round-trip round-off)
    return np.where(inside, velocity, (np.clip(target, lo, hi) - handle) / cfg.dt)


def action_to_velocity(action: np.ndarray, handle: np.ndarray, cfg: TaskConfig) -> np.ndarray:
    """Action in [-1, 1]³ (clipped) → commanded handle velocity (m/s) inside the workspace
    (compiled: the NumPy formula ``clip_handle_velocity(handle, clip(action, -1, 1) * speed)``)."""
    a = np.asarray(action, dtype=np.float64)
    h = np.asarray(handle, dtype=np.float64)
    if a.shape != h.shape:
        a, h = np.broadcast_arrays(a, h)
    if a.shape[-1:] != (3,):
        raise ValueError(f"action and handle must have trailing shape (3,), got {a.shape} and {h.shape}")
    shape = a.shape
    a2 = np.ascontiguousarray(a).reshape(-1, 3)
    out = np.empty_like(a2)
    _kernels.handle_velocity(a2, np.ascontiguousarray(h).reshape(-1, 3), float(cfg.max_handle_speed),
                             float(cfg.dt), _bound(cfg.workspace_low), _bound(cfg.workspace_high), out)
    return out.reshape(shape)


@functools.lru_cache(maxsize=64)
def _bound(corner: tuple) -> np.ndarray:
    """A workspace corner as a float64 (3,) array (cached: read-only, shared)."""
    a = np.asarray(corner, dtype=np.float64).reshape(3)
    a.setflags(write=False)
    return a


def gust_step(gust: np.ndarray, noise: np.ndarray, cfg: TaskConfig) -> np.ndarray:
    """One exact Ornstein–Uhlenbeck step of the gust deviation (N/m²); ``noise`` ~ N(0, 1)."""
    a = math.exp(-cfg.dt / cfg.gust_tau)
    return a * gust + cfg.gust_std * math.sqrt(1.0 - a * a) * noise


# -- scripted controller (defines the target drape; agents/baselines.py uses it too) ----------------
def scripted_waypoints(cfg: TaskConfig) -> np.ndarray:
    """Handle waypoints (K, 3) of the reference controller, placed relative to the handle start,
    the pin and the sphere, so a moved sphere moves the plan.

    * ``"swing_front"`` (v0): lift and pull forward, swing over the sphere, lower in front of it.
      Its last waypoint is 0.64 m from the pin, so the 0.5 m cloth ends stretched by 30 %.
    * ``"lay_over"`` (v1): carry the corner high over the sphere, then lower it beyond the
      sphere's far side. Tuned (random search) for a final drape that is tear-free, under 6 %
      strain and robust to the start noise, on sphere radii 0.09–0.13 m and centres ±5 cm
      around (0.11, 0.20) m; the handle stays within ``handle_reach`` of the pin, so the cloth
      is never pulled taut.

    Every waypoint is then pulled back to ``handle_reach`` of the pin (if set), kept ≥ 3 cm
    above the ground (if ``plan_ground_margin``: v1 and v2 set it) and clipped to the workspace."""
    first, rest = PLAN_OFFSETS[cfg.scripted_plan]
    return plan_waypoints(cfg, first, rest, ground_margin=cfg.plan_ground_margin)


def plan_waypoints(cfg: TaskConfig, first, rest, ground_margin: bool = True) -> np.ndarray:
    """Waypoints (K, 3) of a plan in the scene ``cfg``: ``handle_start + first``, then
    ``sphere_center + (radius / 0.12 m) · o`` for each offset ``o`` of ``rest`` (the offsets are
    written for a 0.12 m sphere), constrained by :func:`constrain_waypoints`."""
    c = np.asarray(cfg.sphere_center)
    s = cfg.sphere_radius / 0.12
    w = np.array([cfg.handle_start + first, *(c + s * np.array(o) for o in rest)])
    return constrain_waypoints(w, cfg, ground_margin=ground_margin)


def constrain_waypoints(w: np.ndarray, cfg: TaskConfig, ground_margin: bool = True) -> np.ndarray:
    """Handle waypoints ``w`` (..., K, 3) pulled back to ``handle_reach`` of the pin (if set),
    kept ≥ 3 cm above the ground (``ground_margin``; :func:`scripted_waypoints` passes the
    configuration's ``plan_ground_margin``, which v0 leaves off, bit for bit) and
    clipped to the workspace: every path the plan or a planner asks for is one the cloth can
    follow without being pulled taut."""
    w = np.array(w, dtype=np.float64)
    if cfg.handle_reach is not None:
        pin = np.array([0.0, 0.0, cfg.pin_height])
        d = w - pin
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        w = pin + d * np.minimum(1.0, cfg.handle_reach / np.maximum(n, 1e-12))
    if ground_margin:
        w[..., 2] = np.maximum(w[..., 2], 0.03)
    lo, hi = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    return np.clip(w, lo, hi)


def scripted_action(handle: np.ndarray, index: np.ndarray, waypoints: np.ndarray, speed: float,
                    cfg: TaskConfig, tol: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Go to waypoint ``index`` at ``speed`` m/s without overshoot; advance ``index`` on arrival.

    ``handle`` (..., 3), ``index`` (...,) ints (K = done: hold still), ``waypoints`` (K, 3) shared
    or (..., K, 3) per cloth, ``speed`` a number or (...,) per cloth. Returns (action in [-1, 1]³,
    new index)."""
    handle = np.asarray(handle, dtype=np.float64)
    index = np.array(index, dtype=np.int64, copy=True)
    k = waypoints.shape[-2]

    def target(i):
        if waypoints.ndim == 2:
            return waypoints[np.minimum(i, k - 1)]
        j = np.broadcast_to(np.minimum(i, k - 1), waypoints.shape[:-2])[..., None, None]
        return np.take_along_axis(waypoints, j, axis=-2)[..., 0, :]

    for _ in range(k):  # skip every waypoint already reached
        tgt = target(index)
        arrived = (np.linalg.norm(tgt - handle, axis=-1) < tol) & (index < k)
        if not np.any(arrived):
            break
        index = index + arrived
    tgt = target(index)
    d = tgt - handle
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    step = np.minimum(speed if np.ndim(speed) == 0 else np.asarray(speed)[..., None], n / cfg.dt)
    v = np.where(n > 0, d / np.maximum(n, 1e-300) * step, 0.0)
    v = np.where((index < k)[..., None], v, 0.0)
    return np.clip(v / cfg.max_handle_speed, -1.0, 1.0), index


def scripted_waypoints_of(cfgs) -> np.ndarray:
    """Waypoints (S, K, 3) of the scripted plan in each of the scenes ``cfgs`` (TaskConfigs)."""
    return np.stack([scripted_waypoints(c) for c in cfgs])


def residual_offset(action: np.ndarray, deadzone: float = 0.0) -> np.ndarray:
    """The residual in [-1, 1] per axis that an action asks for: ``clip(action, -1, 1)``, with
    each component inside ``±deadzone`` mapped to exactly 0 and the rest rescaled to keep the
    full range (``sign(a) · (|a| − deadzone) / (1 − deadzone)``). A dead zone lets a policy
    whose mean is merely near zero replay the plan exactly."""
    a = np.clip(action, -1.0, 1.0)
    if deadzone > 0.0:
        a = np.sign(a) * np.maximum(np.abs(a) - deadzone, 0.0) / (1.0 - deadzone)
    return a


def residual_action(action: np.ndarray, handle: np.ndarray, ref: np.ndarray, index: np.ndarray,
                    waypoints: np.ndarray, scale: float, cfg: TaskConfig,
                    deadzone: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Executed action of a residual policy (``action_base="scripted"``): the plan
    (:func:`scripted_action` at ``cfg.scripted_speed``) moves a *reference* handle ``ref`` that
    starts where the handle starts and follows the plan alone; the action places the real
    ``handle`` at ``ref + scale · residual_offset(action, deadzone)`` (m) after the step, as fast
    as ``max_handle_speed`` allows. Zero actions replay the plan. Shapes as :func:`scripted_action`;
    returns (action in [-1, 1]³, new reference handle, new index)."""
    base, index = scripted_action(ref, index, waypoints, cfg.scripted_speed, cfg)
    step = cfg.max_handle_speed * cfg.dt
    ref = ref + base * step
    goal = ref + scale * residual_offset(action, deadzone)
    return np.clip((goal - handle) / step, -1.0, 1.0), ref, index


# -- start state and target drape (memoised per configuration) --------------------------------------
@lru_cache(maxsize=16)
def _settled(cfg: TaskConfig) -> dict:
    solver = make_solver(cfg)
    state = solver.make_state()
    for _ in range(SETTLE_STEPS):
        solver.step(state)
    if not state.is_finite():
        raise ValueError("the scene diverges while settling: lower dt or stiffness, or set substeps")
    _warn_torn(state, "while hanging still (settling)", cfg)
    return state.to_dict()


def _warn_torn(state: ClothState, when: str, cfg: TaskConfig) -> None:
    # A start or target that is already torn makes the task meaningless; say so loudly.
    torn = int(np.rint(state.alive.size - state.alive.sum()))
    if torn:
        warnings.warn(f"ClothDrag: {torn} springs tore {when} with integrator={cfg.integrator!r}, "
                      f"dt={cfg.dt}, substeps={cfg.substeps}; raise substeps or max_force", stacklevel=3)


def settled_state(cfg: TaskConfig) -> ClothState:
    """The cloth after hanging still for SETTLE_STEPS control steps (a fresh copy)."""
    return ClothState.from_dict(_settled(cfg))


def start_state(cfg: TaskConfig, solver: Solver, handle_offset, velocity_noise,
                settled: ClothState | None = None) -> ClothState:
    """Settled cloth + free-particle velocity noise (N, 3), then the handle moved by
    ``handle_offset`` (3,) over OFFSET_STEPS control steps (slowly, so nothing tears).

    With a batched ``solver`` (batch B): ``handle_offset`` (B, 3), ``velocity_noise`` (B, N, 3).
    ``settled``: the settled cloth(s) to start from (a scene variation's, batched like the
    solver); default :func:`settled_state` of ``cfg``."""
    state = start_noisy(cfg, solver.model, velocity_noise, settled, solver.batch)
    vel = offset_velocity(handle_offset, cfg)
    for _ in range(OFFSET_STEPS):
        solver.step(state, control=Control(handle_velocity=vel))
    state.t[...] = 0.0
    return state


def start_noisy(cfg: TaskConfig, model, velocity_noise, settled: ClothState | None = None,
                batch: int | None = None) -> ClothState:
    """The first part of :func:`start_state`: the settled cloth(s) with the velocity noise, before
    the handle moves (the native vector env runs the motion's first step in its batch step)."""
    state = settled.copy() if settled is not None else settled_state(cfg)
    if batch is not None and state.x.ndim == 2:  # one settled cloth per batch entry
        state = ClothState(x=np.repeat(state.x[None], batch, 0), v=np.repeat(state.v[None], batch, 0),
                           alive=np.repeat(state.alive[None], batch, 0), t=np.zeros(batch))
    state.v += np.asarray(velocity_noise, dtype=np.float64) * (model.inv_mass > 0)[:, None]
    return state


def offset_velocity(handle_offset, cfg: TaskConfig) -> np.ndarray:
    """Handle velocity of the start motion: ``handle_offset`` over OFFSET_STEPS control steps."""
    return np.asarray(handle_offset, dtype=np.float64) / (OFFSET_STEPS * cfg.dt)


RESET_OPTIONS = ("handle_offset", "velocity_noise")


def start_noise(rng: np.random.Generator, cfg: TaskConfig, options: dict | None = None):
    """(handle_offset (3,), velocity_noise (N, 3)) of one reset: from ``options`` when given
    (checked), else drawn from ``rng`` — offset first, then noise, so a vector env with one
    generator per sub-env reproduces the single env exactly."""
    options = check.mapping("options", options, f"a dict with keys among {list(RESET_OPTIONS)}", none=True) or {}
    unknown = [k for k in options if k not in RESET_OPTIONS]
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; allowed: {', '.join(RESET_OPTIONS)}")
    n, a = cfg.n_particles, cfg.start_offset
    if "handle_offset" in options:
        expect = "3 finite real numbers in [-0.1, 0.1] (m)"
        offset = check.array("options['handle_offset']", options["handle_offset"], (3,), finite=True,
                             expect=expect)
        if np.any(np.abs(offset) > 0.1):
            raise ValueError(f"options['handle_offset'] must be {expect}, got {offset}")
    else:
        offset = rng.uniform(-a, a, 3)
    if "velocity_noise" in options:
        noise = check.array("options['velocity_noise']", options["velocity_noise"], (n, 3), finite=True,
                            expect=f"a finite real ({n}, 3) array (m/s)")
    else:
        noise = rng.normal(0.0, cfg.start_velocity_noise, (n, 3))
    return offset, noise


@lru_cache(maxsize=16)
def _reference(cfg: TaskConfig) -> np.ndarray:
    solver = make_solver(cfg)
    state = settled_state(cfg)
    wps = scripted_waypoints(cfg)
    index = np.zeros((), dtype=np.int64)
    h = solver.model.handle
    for _ in range(cfg.reference_steps):
        a, index = scripted_action(state.x[h], index, wps, cfg.scripted_speed, cfg)
        solver.step(state, control=Control(handle_velocity=action_to_velocity(a, state.x[h], cfg)))
    if not state.is_finite():
        raise ValueError("the scripted reference run diverged: lower dt or stiffness, or set substeps")
    _warn_torn(state, "in the scripted reference run (the target drape)", cfg)
    x = state.x.copy()
    x.setflags(write=False)
    return x


def reference_drape(cfg: TaskConfig) -> np.ndarray:
    """Target particle positions (N, 3): the scripted controller's cloth after reference_steps."""
    return _reference(cfg)


# -- metrics ----------------------------------------------------------------------------------------
def objective_directions(cfg: TaskConfig) -> np.ndarray:
    """The cap directions the task metrics use: v0/v1's 60° cap, or the cover objective's
    ``cover_cap_deg`` cap (with as many points)."""
    return objectives.of(cfg).directions(cfg)


def _float_array(name: str, a, tail: tuple) -> np.ndarray:
    """``a`` as float64 with trailing shape ``tail`` (None: any size there), else ValueError: the
    kernels index without bounds checks, so shapes are checked here."""
    a = np.asarray(a, dtype=np.float64)
    end = a.shape[a.ndim - len(tail):] if a.ndim >= len(tail) else None
    if end is None or any(t is not None and e != t for e, t in zip(end, tail)):
        want = ", ".join("n" if t is None else str(t) for t in tail)
        raise ValueError(f"{name} must have trailing shape ({want}), got {a.shape}")
    return a


def _per_cloth(name: str, a: np.ndarray, lead: tuple, tail: tuple) -> np.ndarray:
    """``a`` (tail or lead + tail, or broadcastable) as a C-contiguous (1 or L, *tail) array: one
    row shared by every cloth or one per cloth, without a copy in the common cases."""
    if a.shape == tail:
        return np.ascontiguousarray(a).reshape(1, *tail)
    if a.shape == lead + tail and a.flags.c_contiguous:  # the vector env's arrays
        return a.reshape(-1, *tail)
    try:
        b = np.broadcast_to(a, lead + tail)
    except ValueError:
        raise ValueError(f"{name} of shape {a.shape} does not broadcast to {lead + tail}") from None
    return np.ascontiguousarray(b).reshape(-1, *tail)


def _springs(springs, rest, n: int) -> tuple[np.ndarray, np.ndarray]:
    springs = np.ascontiguousarray(springs, dtype=np.int64)
    if springs.ndim != 2 or springs.shape[1] != 2:
        raise ValueError(f"springs must have shape (S, 2), got {springs.shape}")
    if springs.size and (springs.min() < 0 or springs.max() >= n):
        raise ValueError(f"springs must index particles in [0, {n - 1}]")
    rest = np.ascontiguousarray(rest, dtype=np.float64)
    if rest.shape != springs.shape[:1]:
        raise ValueError(f"rest must have shape ({springs.shape[0]},), got {rest.shape}")
    return springs, rest


def _coverage_args(x, center, radius, margin, directions, cell_deg):
    """(x (L, N, 3), centers (1|L, 3), radii (1|L,), reach = radii + margin, directions, cos of
    the cell, lead shape) for the kernels."""
    x = _float_array("x", x, (None, 3))
    directions = np.ascontiguousarray(_float_array("directions", directions, (None, 3)))
    if directions.ndim != 2:
        raise ValueError(f"directions must have shape (M, 3), got {directions.shape}")
    center = _float_array("center", center, (3,))
    radius = np.asarray(radius, dtype=np.float64)
    lead = np.broadcast_shapes(x.shape[:-2], center.shape[:-1], radius.shape)
    xs = np.ascontiguousarray(np.broadcast_to(x, lead + x.shape[-2:])).reshape(-1, *x.shape[-2:])
    radii = _per_cloth("radius", radius, lead, ())
    return (xs, _per_cloth("center", center, lead, (3,)), radii, radii + margin, directions,
            math.cos(math.radians(cell_deg)), lead)


def sphere_coverage(x: np.ndarray, center, radius, margin: float, directions: np.ndarray,
                    cell_deg: float = 12.0) -> np.ndarray:
    """Fraction of the upper cap (60° around +z) covered by cloth, in [0, 1], shape (...).

    A cap direction counts as covered when some particle lies within ``margin`` of the sphere
    surface and within ``cell_deg`` of that direction seen from the centre. ``center`` (3,) or
    (..., 3) and ``radius`` scalar or (...,) may differ per cloth (scene variations)."""
    xs, centers, radii, reach, dirs, cos_cell, lead = _coverage_args(x, center, radius, margin,
                                                                     directions, cell_deg)
    out = np.empty(xs.shape[0])
    ambiguous = np.zeros(xs.shape[0], dtype=np.bool_)
    _kernels.sphere_coverage(xs, centers, reach, dirs, cos_cell, out, ambiguous)
    _kernels.fix_ambiguous(out, ambiguous, xs, centers, radii, margin, dirs, cell_deg)
    return out.reshape(lead)


def mean_distance(x: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Mean over particles of |x_p - x_ref_p| (m), shape (...)."""
    x = _float_array("x", x, (None, 3))
    reference = _float_array("reference", reference, x.shape[-2:])
    lead = np.broadcast_shapes(x.shape[:-2], reference.shape[:-2])
    xs = np.ascontiguousarray(np.broadcast_to(x, lead + x.shape[-2:])).reshape(-1, *x.shape[-2:])
    out = np.empty(xs.shape[0])
    _kernels.mean_distance(xs, _per_cloth("reference", reference, lead, x.shape[-2:]), out)
    return out.reshape(lead)


def max_strain(x: np.ndarray, alive: np.ndarray, springs: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Largest (|d| - L0)/L0 over alive springs, shape (...)."""
    x = _float_array("x", x, (None, 3))
    springs, rest = _springs(springs, rest, x.shape[-2])
    alive = _float_array("alive", alive, rest.shape)
    lead = np.broadcast_shapes(x.shape[:-2], alive.shape[:-1])
    xs = np.ascontiguousarray(np.broadcast_to(x, lead + x.shape[-2:])).reshape(-1, *x.shape[-2:])
    al = np.ascontiguousarray(np.broadcast_to(alive, lead + rest.shape)).reshape(-1, rest.size)
    out = np.empty(xs.shape[0])
    _kernels.max_strain(xs, al, springs, rest, out)
    return out.reshape(lead)


def handle_springs(springs: np.ndarray, handle: int) -> np.ndarray:
    """Boolean mask (S,) of the springs attached to the handle particle."""
    return (springs[:, 0] == handle) | (springs[:, 1] == handle)


def is_destroyed(torn_total: np.ndarray, alive: np.ndarray, handle_mask: np.ndarray,
                 cfg: TaskConfig) -> np.ndarray:
    """Destroyed: more than destroy_fraction of the springs torn, or the handle torn off."""
    n = handle_mask.size
    detached = ~np.any((alive[..., handle_mask] > 0.5), axis=-1)
    return (np.asarray(torn_total) > cfg.destroy_fraction * n) | detached




def potential_key(cfg: TaskConfig) -> str:
    """The metric whose value before a step the progress rewards need (``prev_distance`` of
    :func:`evaluate`): the objective's (:attr:`~cloth_env.envs.objectives.Objective.potential_key`)."""
    return objectives.of(cfg).potential_key


def evaluate(x: np.ndarray, alive: np.ndarray, torn_step: np.ndarray, torn_total: np.ndarray,
             cfg: TaskConfig, reference: np.ndarray | None, springs: np.ndarray, rest: np.ndarray,
             handle_mask: np.ndarray, directions: np.ndarray,
             prev_distance: np.ndarray | None = None, sphere_center=None,
             sphere_radius=None, v: np.ndarray | None = None,
             free: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """All per-step task quantities: metrics, reward terms, reward, success, destroyed.
    ``prev_distance``: the objective's potential before the step (:func:`potential_key`; the
    progress rewards), None at reset. ``sphere_center`` (..., 3) / ``sphere_radius`` (...):
    per-cloth spheres (scene variations); default the configuration's. The objective decides what
    the cloth is compared with (:meth:`~cloth_env.envs.objectives.Objective.against`): the target
    drape ``reference`` ("target"), or the velocities ``v`` (like ``x``) and the free particles'
    indices ``free`` (default all) ("cover")."""
    objective = objectives.of(cfg)
    x = _float_array("x", x, (None, 3))
    springs, rest = _springs(springs, rest, x.shape[-2])
    alive = _float_array("alive", alive, rest.shape)
    name, against = objective.against(reference, v)
    against = _float_array(name, against, x.shape[-2:])
    handle_mask = np.asarray(handle_mask, dtype=bool)
    if handle_mask.shape != rest.shape:
        raise ValueError(f"handle_mask must have shape {rest.shape}, got {handle_mask.shape}")
    center = _float_array("sphere_center", cfg.sphere_center if sphere_center is None else sphere_center, (3,))
    radius = np.asarray(cfg.sphere_radius if sphere_radius is None else sphere_radius, dtype=np.float64)
    directions = np.ascontiguousarray(_float_array("directions", directions, (None, 3)))
    if directions.ndim != 2:
        raise ValueError(f"directions must have shape (M, 3), got {directions.shape}")
    lead = np.broadcast_shapes(x.shape[:-2], against.shape[:-2], alive.shape[:-1], center.shape[:-1],
                               radius.shape)
    xs = _per_cloth("x", x, lead, x.shape[-2:])
    if xs.shape[0] != math.prod(lead):  # one x, several references or spheres: a copy per cloth
        xs = np.ascontiguousarray(np.broadcast_to(xs, (math.prod(lead), *x.shape[-2:])))
    against = _per_cloth(name, against, lead, x.shape[-2:])
    if name == "v" and against.shape[0] != xs.shape[0]:  # velocities belong to each cloth: no sharing
        against = np.ascontiguousarray(np.broadcast_to(against, xs.shape))
    free = None if free is None else np.ascontiguousarray(free, dtype=np.int64)
    return objective.metrics(xs, against, _per_cloth("alive", alive, lead, rest.shape), springs, rest,
                             np.flatnonzero(handle_mask), free,
                             _per_cloth("sphere_center", center, lead, (3,)),
                             _per_cloth("sphere_radius", radius, lead, ()), _margin(cfg), directions,
                             torn_step, torn_total, cfg, prev_distance, lead)


def _margin(cfg: TaskConfig) -> float:
    """How close to the sphere's surface cloth counts for the coverage: 0.75 grid spacings."""
    return 0.75 * cfg.size / (cfg.cols - 1)


class BatchMetrics:
    """:func:`evaluate` for a batch of cloths of one model, with the model's arrays checked once
    (the native vector env calls it every step). ``x``, ``alive``, ``reference``, ``centers``,
    ``radii`` must be C-contiguous float64 of shapes (B, N, 3), (B, S), (B, N, 3), (B, 3), (B,)."""

    def __init__(self, cfg: TaskConfig, springs, rest, handle_mask, directions) -> None:
        self.cfg = cfg
        self._objective = objectives.of(cfg)
        self._springs, self._rest = _springs(springs, rest, cfg.n_particles)
        mask = np.asarray(handle_mask, dtype=bool)
        if mask.shape != self._rest.shape:
            raise ValueError(f"handle_mask must have shape {self._rest.shape}, got {mask.shape}")
        self._handle = np.flatnonzero(mask)
        self._directions = np.ascontiguousarray(_float_array("directions", directions, (None, 3)))
        self._margin = _margin(cfg)

    def __call__(self, x, alive, torn_step, torn_total, reference, prev_distance, centers, radii, v=None,
                 free=None):
        """``reference`` None and ``v`` (B, N, 3), ``free`` (indices) with the objective "cover"."""
        _, against = self._objective.against(reference, v)
        return self._objective.metrics(x, against, alive, self._springs, self._rest, self._handle, free, centers,
                                       radii, self._margin, self._directions, torn_step, torn_total, self.cfg,
                                       prev_distance, x.shape[:1])
