"""``ClothDrag-v0``: drag a hanging cloth by one corner until it drapes over a sphere."""

from __future__ import annotations

import numpy as np
import gymnasium as gym

from ..sim import _validate as check
from ..sim.state import ClothState
from . import _build as build
from . import _step, task
from ._build import copy_obs
from .options import EnvOptions, checked_pair, split_kwargs
from .task import TaskConfig
from .variations import draw


class ClothDragEnv(gym.Env):
    """
    ## Description
    A 16 × 16 mass-spring cloth (0.5 m × 0.5 m, 0.1 kg) hangs in the x–z plane from its two top
    corners, as in the lab report: the top-left corner is pinned at (0, 0, 0.5) m, the top-right
    corner is the *handle* that the agent moves. Its bottom edge rests on the ground (z = 0). A
    sphere (centre (0.25, 0.22, 0.12) m, radius 0.12 m) sits on the ground in front of the cloth.
    The goal is to drape the cloth over the sphere without tearing it. Springs tear when their
    force exceeds ``max_force`` (2.2 N): pulling the handle too far from the pin or landing the
    cloth too fast on the sphere tears it. Physics: :mod:`cloth_env.sim` (semi-implicit Euler,
    substeps chosen from the stability bound), one control step = ``dt`` = 0.05 s (20 Hz).

    ## Action Space
    ``Box(-1, 1, (3,), float32)``: the handle's velocity for the whole control step, as a fraction
    of ``max_handle_speed`` (2 m/s) along x, y, z. Out-of-range actions are clipped to [-1, 1]; a
    NaN/inf action raises ``ValueError``. The velocity is then clipped per axis so that the handle
    stays inside the workspace box ``workspace_low``–``workspace_high`` (default
    [-0.25, 0.75] × [-0.25, 0.75] × [0.02, 0.9] m; the handle cannot go below the ground). The
    handle is kinematic: it follows the command exactly, even through the sphere.

    | index | action            | unit                     |
    |-------|-------------------|--------------------------|
    | 0     | handle velocity x | × max_handle_speed (m/s) |
    | 1     | handle velocity y | × max_handle_speed (m/s) |
    | 2     | handle velocity z | × max_handle_speed (m/s) |

    With ``action_base="scripted"`` the action is a *residual* on the scene's scripted plan (the
    controller that defines the target drape): the plan steers a reference handle that starts at
    the real one and moves with the plan alone, and the action is the real handle's offset from
    it after the step, ``residual_scale · clip(action, -1, 1)`` (m, default 0.05), reached as fast
    as ``max_handle_speed`` allows. With ``residual_deadzone`` = τ > 0 each component inside ±τ
    counts as 0 and the rest is rescaled to the full range, ``(|a| − τ) / (1 − τ)`` with its sign,
    so a policy whose mean is only near zero replays the plan exactly. The plan runs to its end whatever the residuals do, and zero
    actions replay it (residual policy learning, Silver et al. 2018; Johannink et al. 2019).
    With ``residual_after_plan=True`` the action is ignored until the reference handle has
    reached the plan's last waypoint (the plan alone carries the cloth over the sphere); after
    that it is the handle's offset from that waypoint, a closed-loop correction of the drape.

    ## Observation Space
    ``Box(float32, (rows·cols·3,))``: particle positions (m), particle ``p = r·cols + c`` (row 0 =
    top edge, column 0 = pinned side) at indices ``3p, 3p+1, 3p+2`` (x, y, z). Bounds: workspace ±
    1 m in x, y (more than the cloth diagonal), [-0.01, 1.9] m in z; values are clipped to the
    bounds, which only a fragment torn off the cloth could reach. Options append:

    | option                  | extra entries | content                    | bounds (clipped) |
    |-------------------------|---------------|----------------------------|------------------|
    | ``observe_velocities``  | rows·cols·3   | particle velocities (m/s)  | ±50 m/s          |
    | ``observe_target``      | rows·cols·3   | target drape positions (m) | as the positions |
    | ``observe_sphere``      | 4             | sphere centre, radius (m)  | ± 2 mm; variations: their range ± 1 mm |
    | ``observe_material``    | 10            | mass (kg), stiffness and damping scales (3 + 3), sphere and ground μ, pin height (m) | the variations' range ± 1e-3 |
    | ``observe_time``        | 1             | elapsed fraction t / ``horizon`` | [0, 1]     |

    With ``obs_mode`` = ``"depth"``, ``"rgb"`` or ``"rgbd"`` the observation is instead a camera
    image ``Box(0, 255, (H, W, C), uint8)`` (C = 1, 3, 4; ``image_size`` = (W, H), default
    64 × 64; ``camera``: a :class:`~cloth_env.envs.camera.Camera` or a dict of its fields). Depth
    is camera-space z over [near, far] = [0.4, 2.0] m → 0..255, background 255.
    ``image_state="extras"`` / ``"positions"`` gives ``Dict(image, state)``, ``state`` being the
    entries after the particles (sphere, material, time) or the whole vector above.
    ``obs_frame="sphere"`` measures the particles' x, y from the sphere centre's x, y instead of
    the pin's world frame (z, velocities and the appended entries unchanged; bounds shifted by
    the sphere's range), so a moved sphere does not move the drape it asks for in the
    observation.

    ## Rewards
    The *target drape* ``x*`` is the cloth configuration that the scripted controller
    (:func:`cloth_env.envs.task.scripted_waypoints`: lift the handle, swing it over the sphere,
    lower it in front, at 0.25 m/s) produces in this same scene from the nominal start after
    ``reference_steps`` = 150 steps. It is computed by the simulator once per configuration
    (memoised), so it is reachable without tearing. With ``D = mean_p |x_p - x*_p|`` (m):

    | term (``info`` key) | value                                                      | range |
    |---------------------|------------------------------------------------------------|-------|
    | ``reward_drape``    | ``reward_mode="score"`` (default): ``exp(-D / s)``          | (0, 1] |
    |                     | ``"log"``: ``log(s / (D + ε))``                              | real  |
    |                     | ``"progress"``: ``exp(-D / s) - exp(-D_prev / s)``           | (-1, 1) |
    |                     | ``"log_progress"``: ``log((D_prev + ε) / (D + ε))``          | real  |
    | ``reward_tear``     | ``-tear_penalty × springs torn this step`` (1 per spring)   | ≤ 0   |

    ``reward = reward_drape + reward_tear`` exactly; ``s = reward_scale`` (default ``drape_scale``
    = 0.05 m), ``ε = progress_epsilon`` (1 mm), ``D_prev`` is D before the step (the progress
    terms are 0 at reset). With the defaults the drape term equals ``info["drape_score"]``, and
    the return sums it over the episode, which also pays for a sloppy drape reached early. The
    ``log`` mode pays each halving of D the same, so the last millimetres weigh as much as the
    first decimetres. The two progress modes are potential-based shaping: an episode's drape
    terms add up to the change of the potential from the start to the final state.
    ``reward_scale`` and ``reward_mode`` are shaping only: the drape score (the metric) is
    unchanged. The hanging start scores ≈ 0.01, the scripted drape ≈ 0.94. ``info`` also holds: ``drape_distance`` D (m), ``drape_score``,
    ``coverage`` (fraction of the sphere's upper 60° cap with cloth within 0.75 grid spacings of
    its surface), ``max_strain`` (largest spring strain), ``torn`` (springs torn this step),
    ``torn_total``, ``destroyed``, ``is_success`` (D ≤ ``success_distance`` = 0.03 m and not
    destroyed), ``instability``, ``substeps``.

    ## Starting State
    The flat cloth settles for 1 s under gravity (computed once per configuration). Each reset
    then adds Gaussian velocity noise (σ = ``start_velocity_noise`` = 0.02 m/s) to the free
    particles and moves the handle, over 5 control steps, by an offset ~ U(-0.02, 0.02)³ m. Both
    are drawn from ``self.np_random`` only; ``reset(options={"handle_offset": (3,),
    "velocity_noise": (rows·cols, 3)})`` sets them exactly (either may be given alone).
    ``get_state()`` / ``set_state()`` on the unwrapped env save and restore everything the
    dynamics depend on (cloth state, step counter, totals, gust, RNG state).

    ## Episode End
    * Termination: the cloth is *destroyed* (more than ``destroy_fraction`` = 5 % of its springs
      torn, or every spring at the handle torn so the agent no longer holds it); the simulation
      became non-finite (``info["instability"] = True``; the last finite observation and a finite
      reward are returned); success, only if ``terminate_on_success=True`` (default False: the
      agent is paid for holding the drape until truncation); the step count reaching
      ``horizon``, if given (default None). With it the episode has a fixed length and its end
      is a termination rather than a time-limit truncation, so a learner does not bootstrap past
      it: with a progress reward the (undiscounted) return is then the final state's potential
      minus the start's. ``observe_time=True`` lets the agent see the time left, which makes
      the fixed horizon Markov (Pardo et al., "Time Limits in Reinforcement Learning", 2018);
      without it the end is only approximately Markov, which suits a policy that should reach
      the drape and hold it whatever the time.
    * Truncation: ``max_episode_steps`` = 150 (7.5 s) through the registration's ``TimeLimit``.

    ## Arguments
    ``gym.make("ClothDrag-v0", render_mode=None, **kwargs)``. The flat keywords split into two
    frozen, checked dataclasses (:func:`~cloth_env.envs.options.split_kwargs`; an unknown keyword
    is a ``ValueError`` that lists the allowed ones), and every value is checked before any
    variation set is loaded or any cloth simulated:

    * the task, :class:`~cloth_env.envs.task.TaskConfig` (``env.cfg``, the configured task; with
      variations the current scene's is ``env.scene_config``): grid ``rows``/``cols``,
      ``size``, ``mass``, ``pin_height``, spring ``stiffness``/``damping`` per family,
      ``sphere_center``, ``sphere_radius``, ``friction``, tearing ``max_force``, ``drag``,
      ``wind``/``gust_std``/``gust_tau``, ``dt``, ``substeps``, ``integrator``,
      ``substep_bound``, ``substep_safety``, ``dtype``, ``strain_limit``/``strain_limit_sweeps``,
      ``max_handle_speed``, workspace, start noise, the scripted plan, the objective and the
      reward weights;
    * the env, :class:`~cloth_env.envs.options.EnvOptions` (``env.options``): the observation
      (``observe_velocities``, ``observe_target`` (the goal, as in goal-conditioned tasks: each
      scene's own target drape), ``observe_sphere``, ``observe_material``, ``observe_time``,
      ``obs_frame`` (``"world"`` or ``"sphere"``), ``obs_mode``, ``image_size``, ``camera``,
      ``image_state``), the episode end (``terminate_on_success``, ``horizon``), ``target`` (an
      (N, 3) array that replaces the scripted target drape), the scene variations
      (``variations``, ``num_variations``, ``variation_space``), residual actions
      (``action_base``: None or ``"scripted"``, see Action Space; ``residual_scale``: m, in
      (0, 0.5], default 0.05; ``residual_after_plan``: bool, default False, needs
      ``action_base``; ``residual_deadzone``: in [0, 0.9], default 0: none, > 0 needs
      ``action_base``) and ``render_size`` (W, H pixels).

    ``ClothDragEnv.from_config(cfg, options, render_mode)`` takes the two objects, and the
    native vector env builds from the same pair (``ClothDragVectorEnv.from_config``). Each
    registered id is a set of these keywords (``cloth_env/_versions.py``). ``max_force`` is per
    spring: a coarser grid has longer
    springs that carry more force at the same cloth tension, so scale it with the grid spacing
    (e.g. 4.5 N for 6 × 6); the env warns when its start or target drape is already torn.
    Subprocess workers started with ``spawn`` need the id ``"cloth_env:ClothDrag-v0"``.

    ## Speed settings
    The defaults are the physics every reported result was measured with. Three keywords trade
    a change of the trajectories (not of the task) for speed, each measured in the docs'
    performance page: ``substep_bound="spectral"`` with ``substep_safety=0.9`` (54 instead of 125
    substeps per control step for v0, 79 instead of 185 for v1; 0.9 passed the extreme cases and
    the soak, 1.0 fails an extreme case), ``dtype="float32"`` (single-precision kernels) and
    ``integrator=`` (e.g. ``"xpbd"`` for a near-inextensible cloth). Together the first two make the
    native vector env ≈ 4× faster. The target drape is always computed with the env's own
    settings, so scores stay comparable within one setting, not across settings.
    ``strain_limit`` (e.g. 0.02: no spring stretches more than about 2 %) makes a soft cloth
    behave like a near-inextensible one at its soft substeps (:class:`~cloth_env.sim.Solver`;
    the docs' stiff-cloth section measures it against 100× the stiffness).

    ## Variations
    ``variations="train"`` / ``"test"`` draws a scene per reset from a fixed set of scene
    variations (500 / 100 by default, ``num_variations``), drawn from disjoint seed streams of a
    :class:`~cloth_env.envs.variations.VariationSpace` (sphere centre ±5 cm and radius 0.09–0.13
    m, cloth mass, per-family stiffness and damping scales, sphere and ground friction, pin
    height, optional wind) around the configured scene. Each variation's target drape is the
    scene-aware scripted plan's in that scene, generated in one batch and cached on disk
    (:func:`~cloth_env.envs.variations.load_variations`). ``reset(options={"variation": i})``
    picks one; ``info["variation"]`` is its index. The variation env observes the sphere
    (centre, radius) by default and, with ``observe_material=True``, the material (mass,
    stiffness and damping scales, frictions, pin height). Every variation of a set runs at the
    substeps of the set's stiffest corner.

    ## ClothDrag-v2's objective
    ``objective="cover"`` (v2) scores the drape from the scene's geometry, with no target drape.
    ``P`` = 64 points ``c + r·u_k`` spread evenly over the sphere's upper hemisphere
    (``cover_cap_deg`` = 90° around +z), ``d_k`` = distance from point k to the nearest particle,
    ``m`` = 0.75 grid spacings (the gap a cloth lying on the sphere leaves between its particles),
    ``v̄`` = the free particles' mean speed:

    | quantity (``info`` key) | value | range |
    |---|---|---|
    | ``cap_cover``   | ``mean_k exp(-max(d_k - m, 0) / cover_scale)``, ``cover_scale`` = 1 cm | (0, 1] |
    | ``mean_speed``  | ``v̄`` (m/s) | ≥ 0 |
    | ``drape_score`` | ``cap_cover · exp(-max(v̄ - rest_speed, 0) / rest_speed)``, ``rest_speed`` = 2 cm/s | [0, 1] |
    | ``reward_drape``| ``reward_mode="progress"``: ``drape_score - drape_score_prev`` (``"score"``: the score) | (-1, 1) |

    A cloth lying on the sphere and hanging down its sides scores near 1; a cloth standing over
    it like a tent loses a factor e per centimetre of height; a cloth still being swept across
    it loses a factor e per 2 cm/s of mean speed above 2 cm/s. With the fixed horizon the
    drape terms of an episode add up to the final score minus the start score (≈ 0), so the
    return and the final score rank policies alike (tears aside). ``is_success``: final score
    ≥ ``success_score`` = 0.8, not destroyed. ``coverage`` is the binary cap coverage of v0/v1 on
    the same hemisphere.

    ## Version History
    * v2 (0.3.0): the sphere is observed with or without variations (``observe_sphere=True``
      in the registration: 773 numbers), so a policy trained on the training scenes runs on any
      v2 scene; before, a scene without variations observed 769.
    * v2: a drape score computed from the scene's geometry (``objective="cover"``, above), so
      there is no target drape and no reference rollout; the scripted plan ``"drape"``
      (``lay_over`` tuned for the cover score on training scenes) stays a baseline, not the
      definition of success. The fast physics is the default (``substep_bound="spectral"``,
      ``substep_safety=0.9``, ``dtype="float32"``: the score does not pin the solver), and the
      reward is the score's progress. v1's scene, cloth, tearing, action scale and horizon.
      Variations are only settled (no rollout), so a set is made in seconds.
    * v1: the benchmark. The scripted plan keeps the handle within ``handle_reach`` = 0.47 m of
      the pin, so the target drape has ≈ 5 % strain (v0's: 60 % next to the pin), with a 2×
      stiffer cloth, tearing at 15 % strain, medium drag 0.5/s and the sphere at (0.11, 0.20,
      0.12) m. The PPO recipe's task settings are its registered defaults (``max_handle_speed``
      0.5 m/s, ``reward_mode="log_progress"``, ``horizon=150``, ``observe_time=True``), so
      ``gym.make("ClothDrag-v1")`` is the task as it is trained and reported. A new id rather
      than new v0 defaults: every v0 result (baselines, PPO) stays reproducible bit for bit,
      and Gymnasium's convention is a version bump for any change that alters results.
      ``variations=`` (scene variations) is new and works with both ids.
    * v0: initial version. Later additions keep the defaults bit for bit: ``reward_scale``,
      ``reward_mode``/``progress_epsilon`` (reward shaping), ``horizon``/``observe_time``,
      ``ground_friction``, ``max_strain``, ``scripted_plan``/``handle_reach``. With
      ``observe_sphere`` the sphere is now observed as centre and radius (4 values, was 3).
      ``obs_frame`` (default ``"world"``, unchanged), ``observe_target`` and ``action_base``
      / ``residual_after_plan`` (default off) work with both ids, and so do
      ``residual_deadzone`` (default 0) and ``strain_limit`` (default None: off), added later
      without changing either id's defaults.
    """

    # check.Choices: gym.make tests render_mode against these before __init__ runs; a wrong type
    # (render_mode=3) gets this package's error there instead of an AttributeError inside gymnasium.
    metadata = {"render_modes": build.RENDER_MODES, "render_fps": 20}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        build.check_render_mode(render_mode)
        # Every keyword is checked here, before any variation is loaded or cloth simulated.
        cfg, options = split_kwargs(kwargs)
        self._setup(cfg, options, render_mode)

    @classmethod
    def from_config(cls, cfg: TaskConfig | None = None, options: EnvOptions | None = None,
                    render_mode: str | None = None) -> "ClothDragEnv":
        """The env of a :class:`~cloth_env.envs.task.TaskConfig` and an
        :class:`~cloth_env.envs.options.EnvOptions` (None: their defaults, i.e. ClothDrag-v0's);
        ``ClothDragEnv(**kwargs)`` is ``from_config(*split_kwargs(kwargs))``."""
        build.check_render_mode(render_mode)
        cfg, options = checked_pair(cfg, options)
        env = cls.__new__(cls)
        env._setup(cfg, options, render_mode)
        return env

    def _setup(self, cfg: TaskConfig, options: EnvOptions, render_mode: str | None) -> None:
        """Build the env of checked ``(cfg, options)`` (the vector env builds from the same
        functions, :mod:`cloth_env.envs._build`)."""
        o = self.options = options
        self.cfg = cfg
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": build.render_fps(cfg)}
        # The options as attributes, as they always were.
        self.action_base, self.residual_scale = o.action_base, o.residual_scale
        self.residual_after_plan, self.residual_deadzone = o.residual_after_plan, o.residual_deadzone
        self.obs_frame, self.obs_mode, self.image_state = o.obs_frame, o.obs_mode, o.image_state
        self.observe_velocities, self.observe_target = o.observe_velocities, o.observe_target
        self.observe_sphere, self.observe_material = o.sees_sphere, o.observe_material
        self.terminate_on_success, self.horizon, self.observe_time = o.terminate_on_success, o.horizon, o.observe_time
        self._size = o.render_size

        self.variations = var = build.scene_variations(cfg, o)
        self.scene = build.shared_scene(cfg, var)
        self.solver = build.env_solver(cfg, self.scene, var)
        self.model = m = self.scene.model
        target = build.first_target(cfg, o, var)
        # One cloth's scene and episode (arrays without a batch axis; the vector env's have one).
        self._scenes = _step.Scenes.new(cfg, target, build.first_wind(cfg, var))
        if var is None and target is not None:
            self._scenes.target = target  # the memoised drape itself, read-only (no copy)
        self._handle_mask, self._free, self._directions = build.task_arrays(cfg, m)
        self.action_space = build.action_space()
        self._observer = build.Observer(cfg, o, m, var)
        self.observation_space = self._observer.space
        self.camera, self._extras = self._observer.camera, self._observer.extras
        self.state: ClothState = build.first_state(cfg, var)
        self._ep = _step.Episodes.new(self.state.x[m.handle])
        self._dead = False
        # The scripted plan's waypoints per scene, for action_base="scripted" (residual actions).
        self._plans = build.plans(cfg, o, var)
        self._last_obs = self._observe()
        self._last_metrics = self._metrics(0)
        self._renderer = build.Renderer(m, render_mode, self._size, self.metadata["render_fps"])

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=check.integer("seed", seed, 0, none=True))
        cfg = self.cfg
        options = check.mapping("options", options, none=True) or {}
        # Draw order (variation, then offset, then noise) is shared with the vector env.
        options = self._set_variation(self.np_random, options)
        offset, noise = task.start_noise(self.np_random, cfg, options)
        settled = None if self.variations is None else self.variations.settled(int(self._scenes.variation))
        self.state = task.start_state(cfg, self.solver, offset, noise, settled)
        self._ep.restart(..., self.state.x[self.model.handle])
        self._dead = False
        obs = self._last_obs = self._observe()
        metrics = self._last_metrics = self._metrics(0)
        info = self._info(metrics, 0, instability=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = check.array("action", action, (3,), finite=True,
                        expect="an array of 3 finite real numbers (shape (3,); clipped to [-1, 1])")
        cfg, ep, scenes = self.cfg, self._ep, self._scenes
        if self._dead:  # stepping past an instability: nothing left to simulate
            return self._unstable()
        if scenes.wind is not None and cfg.gust_std > 0:
            ep.gust = task.gust_step(ep.gust, self.np_random.standard_normal(3), cfg)
        control = _step.control(self.options, cfg, a, self.state.x[self.model.handle], ep,
                                None if self._plans is None else self._plans[scenes.variation], scenes.wind)
        info = self.solver.step(self.state, control=control)
        ep.steps += 1
        if not info.finite[0]:
            self._dead = True
            return self._unstable()
        torn = int(info.torn[0])
        ep.torn_total += torn
        metrics = self._last_metrics = self._metrics(torn, _step.prev_potential(cfg, self._last_metrics))
        obs = self._last_obs = self._observe()
        terminated = bool(_step.ends(metrics, int(ep.steps), self.options))
        if self.render_mode == "human":
            self.render()
        return obs, float(metrics["reward"]), terminated, False, self._info(metrics, torn, False)

    def render(self):
        return self._renderer.draw(self.state.x, self.state.alive, self.scene_config, self.spec)

    def close(self):
        if hasattr(self, "_renderer"):  # absent when __init__ rejected its arguments
            self._renderer.close()

    # -- state ----------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything the dynamics depend on, as a picklable dict of copies."""
        ep = self._ep
        return {"cloth": self.state.to_dict(), "steps": int(ep.steps), "torn_total": int(ep.torn_total),
                "gust": ep.gust.copy(), "dead": self._dead, "last_obs": copy_obs(self._last_obs),
                "last_metrics": dict(self._last_metrics),
                "rng": self.np_random.bit_generator.state, "variation": int(self._scenes.variation),
                "plan_index": int(ep.plan_index), "plan_ref": ep.plan_ref.copy()}

    def set_state(self, s: dict) -> None:
        s = check.mapping("state", s, "a dict from get_state()")
        keys = ("cloth", "steps", "torn_total", "gust", "dead", "last_obs", "last_metrics", "rng")
        missing = [k for k in keys if k not in s]
        if missing:
            raise ValueError(f"state must come from get_state(), with keys {list(keys)}; missing {missing}")
        cloth = ClothState.from_dict(s["cloth"])
        steps, torn, gust, dead, last, rng = (s[k] for k in ("steps", "torn_total", "gust", "dead", "last_obs", "rng"))
        last_metrics = check.mapping("state['last_metrics']", s["last_metrics"])
        for name in ("x", "v", "alive", "t"):
            if getattr(cloth, name).shape != getattr(self.state, name).shape:
                raise ValueError(f"state['cloth']['{name}'] must have this env's shape {getattr(self.state, name).shape}, "
                                 f"got {getattr(cloth, name).shape} (a state of a different cloth)")
        steps = check.integer("state['steps']", steps, 0)
        torn = check.integer("state['torn_total']", torn, 0)
        dead = check.boolean("state['dead']", dead)
        gust = check.vector("state['gust']", gust)
        if self.obs_mode == "positions":
            last = check.array("state['last_obs']", last, self.observation_space.shape).astype(np.float32)
        elif not self.observation_space.contains(last):
            raise ValueError(f"state['last_obs'] must be an observation of this env's space "
                             f"{self.observation_space}, got {check.describe(last)}")
        else:
            last = copy_obs(last)
        plan_index = plan_ref = None
        if self._plans is not None:
            plan_index = check.integer("state['plan_index']", s.get("plan_index", 0), 0, self._plans.shape[1])
            plan_ref = check.vector("state['plan_ref']", s.get("plan_ref", cloth.x[self.model.handle]))
        try:  # on a scratch generator first, so a bad state leaves this env untouched
            type(self.np_random.bit_generator)().state = rng
        except (TypeError, ValueError, KeyError) as e:
            raise ValueError(f"state['rng'] must be a bit-generator state from get_state(); problem: {e!r}") from None
        self.state = cloth
        ep = self._ep
        ep.steps[...], ep.torn_total[...], self._dead = steps, torn, dead
        ep.gust = np.array(gust, dtype=np.float64)
        self._last_obs = last
        self._last_metrics = last_metrics
        self.np_random.bit_generator.state = rng
        if self.variations is not None:
            self._apply_variation(check.integer("state['variation']", s.get("variation", 0), 0,
                                                len(self.variations) - 1))
        if self._plans is not None:
            ep.plan_index, ep.plan_ref = np.array(plan_index, dtype=np.int64), plan_ref

    # -- scene variations -------------------------------------------------------------------------
    @property
    def variation(self) -> int | None:
        """Index of the current scene in the variation set (None without variations)."""
        return None if self.variations is None else int(self._scenes.variation)

    @property
    def variation_name(self) -> str | None:
        return None if self.variations is None else self.variations.name(int(self._scenes.variation))

    @property
    def target(self) -> np.ndarray | None:
        """The current scene's target drape (N, 3); None if the objective needs none ("cover")."""
        return self._scenes.target

    @property
    def scene_config(self) -> TaskConfig:
        """The current scene as a TaskConfig: the variation's (sphere, material, pin height) or
        ``cfg`` (the configured task, which the variations vary around). The scripted controller
        plans from it."""
        return build.scene_config(self.cfg, self.variations, int(self._scenes.variation))

    def _set_variation(self, rng: np.random.Generator, options: dict) -> dict:
        """Pick this reset's scene (``options["variation"]`` or a draw from ``rng``); returns the
        remaining options."""
        i, options = draw(self.variations, rng, options)
        if i is not None:
            self._apply_variation(i)
        return options

    def _apply_variation(self, i: int) -> None:
        self._scenes.apply(self.variations, ..., i, self.solver)

    # -- read-only views of the current state (agents, benchmarks) -------------------------------
    def observe(self):
        """The observation of the current state, as ``reset`` and ``step`` return it (computed again)."""
        return self._observe()

    def observe_vector(self) -> np.ndarray:
        """The state vector the env would observe with ``obs_mode="positions"`` (a scripted
        controller of an image-observation env reads the handle from it)."""
        return self._observe_vector()

    def metrics(self) -> dict:
        """The task's metrics of the current state (the infos' drape score, coverage, strain, ...),
        computed again; no step's tears and no progress potential (their reward terms are 0)."""
        return self._metrics(0)

    # -- helpers ----------------------------------------------------------------------------------
    def _observe(self):
        sc = self._scenes
        return self._observer.observe(self.state.x, self.state.v, self.state.alive, sc.sphere, int(self._ep.steps),
                                      sc.variation, sc.target)

    def _observe_vector(self) -> np.ndarray:
        """The state vector the env would observe with ``obs_mode="positions"``."""
        sc = self._scenes
        return self._observer.vector(self.state.x, self.state.v, sc.sphere, int(self._ep.steps), sc.variation,
                                     sc.target)

    def _unstable(self):
        """Non-finite state: end with the last finite observation and metrics, reward 0."""
        metrics = {**self._last_metrics, **_step.UNSTABLE}
        return self._last_obs, metrics["reward"], True, False, self._info(metrics, 0, True)

    def _metrics(self, torn: int, prev_distance: float | None = None) -> dict:
        m = self.model
        sc = self._scenes
        out = task.evaluate(self.state.x, self.state.alive, torn, int(self._ep.torn_total), self.cfg,
                            sc.target, m.springs, m.rest_length, self._handle_mask, self._directions,
                            prev_distance, sc.sphere[:3], sc.sphere[3], self.state.v, self._free)
        return {k: np.asarray(v).item() for k, v in out.items()}

    def _info(self, metrics: dict, torn: int, instability: bool) -> dict:
        info = _step.infos(metrics, torn, instability, self.solver.substeps, self._ep, self._scenes,
                           self.variations is not None)
        for k in ("torn_total", "step", "variation"):  # Python ints, as the metrics are Python scalars
            if k in info:
                info[k] = int(info[k])
        return info
