"""Registered versions of ClothDrag: what each id sets on top of :class:`TaskConfig`'s defaults.

Kept free of imports so that ``import cloth_env`` (which registers the ids) stays light.
``TaskConfig()`` itself is v0, bit for bit; v1 is the benchmark (see the env's version history).
"""

# The newest benchmark id: every script's default ``--env`` (``agents.common.DEFAULT_ENV_ID``).
NEWEST_ID = "ClothDrag-v2"
# Every id's truncation (7.5 s at 20 Hz): the registrations' ``max_episode_steps`` and the native
# vector env's default.
MAX_EPISODE_STEPS = 150

# The v1 scene: the handle's plan stays within 0.47 m of the pin (the cloth is 0.5 m wide), so the
# target drape is reachable by a near-inextensible cloth (largest strain ≈ 5 %); a 2× stiffer
# cloth than v0's, tearing by strain (15 %), which keeps its meaning across stiffness, and a
# medium drag of 0.5/s so the slack drape comes to rest (docs/results/v1_design.md measures
# both: a 1e-4 m/s start perturbation moves the final drape 0.5 mm at 0.1/s, 0.1 mm at 0.5/s).
# Its plan keeps the handle 3 cm above the ground (v0's has no such margin).
V1_SCENE = dict(sphere_center=(0.11, 0.20, 0.12), stiffness=(200.0, 100.0, 20.0),
                damping=(0.02, 0.01, 0.004), drag=0.5, scripted_plan="lay_over", handle_reach=0.47,
                plan_ground_margin=True, max_force=None, max_strain=0.15)
# The training recipe's task settings (earlier passed as --env-kwargs): 0.5 m/s action scale,
# the final-drape objective and a fixed, observed horizon.
V1_TASK = dict(max_handle_speed=0.5, reward_mode="log_progress")
V1_ENV = dict(horizon=150, observe_time=True)
V1_KWARGS = {**V1_SCENE, **V1_TASK, **V1_ENV}

# v2: v1's scene and cloth, scored from the scene's geometry (objective "cover": the share of the
# sphere's upper cap that the cloth covers, times a factor for lying still), with no target drape;
# the potential-based progress reward, so an episode's return is its final score minus its start
# score; and the fast physics of issue 14 as its default (the spectral substep bound at 0.9 of
# the stability limit, float32 kernels), which a geometric score does not pin.
V2_SCENE = {**V1_SCENE, "objective": "cover", "cover_cap_deg": 90.0, "scripted_plan": "drape"}
V2_PHYSICS = dict(substep_bound="spectral", substep_safety=0.9, dtype="float32")
V2_TASK = dict(max_handle_speed=0.5, reward_mode="progress", scripted_speed=0.268)
# v2 observes the sphere (centre, radius) in every scene, with or without variations, so its
# observation layout is the id's (773 numbers): a policy trained on the training scenes runs on
# any v2 scene (v0 and v1 observe it only with variations, as they always did).
V2_ENV = {**V1_ENV, "observe_sphere": True}
V2_KWARGS = {**V2_SCENE, **V2_PHYSICS, **V2_TASK, **V2_ENV}
