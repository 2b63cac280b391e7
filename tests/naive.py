"""Plain-NumPy reference of the simulator's formulas, written from the model's definition.

Nothing here imports the compiled kernels: the tests compare the kernels and ``Solver.step``
against these functions. Everything works on one cloth (``x`` of shape ``(n, 3)``); batched
references loop over cloths. Clarity over speed: vectorised over springs and particles, one
collider at a time, scatter with ``np.add.at``.
"""

from __future__ import annotations

import math

import numpy as np

from cloth_env.sim import Box, Capsule, Plane, Sphere


# -- forces ----------------------------------------------------------------------------------------
def spring_forces(x, v, alive, springs, rest, k, nu, max_force=None, max_strain=None):
    """The report's spring force on the first end of each spring, and the new alive mask.

    ``F = k(|d| − L0) u + (ν (v_b − v_a)·u) u`` with ``d = x_b − x_a``, ``u = d/|d|`` (``u = 0``
    for coincident ends), scaled by ``alive``. A live spring with ``|F| > max_force`` or strain
    ``(|d| − L0)/L0 > max_strain`` is torn and exerts no force.
    Returns ``(fs (S, 3), alive (S,))``; ``alive`` is a new array.
    """
    a, b = springs[:, 0], springs[:, 1]
    d = x[b] - x[a]
    length = np.linalg.norm(d, axis=1)
    safe = length > 1e-12
    u = np.zeros_like(d)
    u[safe] = d[safe] / length[safe, None]
    dvu = np.sum((v[b] - v[a]) * u, axis=1)
    f = (k * (length - rest) + nu * dvu) * alive
    alive = np.array(alive, dtype=np.float64)
    if max_force is not None:
        tear = np.abs(f) > max_force
        alive[tear] = 0.0
        f = np.where(tear, 0.0, f)
    if max_strain is not None:
        tear = (alive > 0.0) & (length - rest > max_strain * rest)
        alive[tear] = 0.0
        f = np.where(tear, 0.0, f)
    return f[:, None] * u, alive


def particle_forces(x, v, fs, springs, mass, gravity, drag=None, wind_per_mass=None):
    """Total force on each particle: springs (+F on the first end, −F on the second), gravity
    ``m g``, drag ``−drag·m·v`` and wind ``m · wind_per_mass``."""
    f = np.zeros_like(x)
    np.add.at(f, springs[:, 0], fs)
    np.add.at(f, springs[:, 1], -fs)
    f += mass[:, None] * np.asarray(gravity, float)
    if drag is not None:
        f -= drag * mass[:, None] * v
    if wind_per_mass is not None:
        f += mass[:, None] * np.asarray(wind_per_mass, float)
    return f


# -- contacts --------------------------------------------------------------------------------------
def _respond(x, v, hit, n, phi, mu):
    """Project the particles ``hit`` onto the surface (outward normals ``n``, signed distance
    ``phi < 0``), remove inward normal velocity and apply Coulomb friction (``mu = inf``: stop)."""
    if not np.any(hit):
        return
    n, phi = n[hit], phi[hit]
    x[hit] -= phi[:, None] * n
    vh = v[hit]
    vn = np.sum(vh * n, axis=1)
    inward = vn < 0.0
    vh[inward] -= vn[inward, None] * n[inward]
    if math.isinf(mu):
        vh[inward] = 0.0
    else:
        vt = np.linalg.norm(vh, axis=1)
        slide = inward & (vt > 0.0)
        scale = np.maximum(0.0, 1.0 - mu * (-vn[slide]) / vt[slide])
        vh[slide] *= scale[:, None]
    v[hit] = vh


def _sphere_contact(x, v, free, centre, radius, mu):
    d_vec = x - centre
    d = np.linalg.norm(d_vec, axis=1)
    hit = free & (d < radius)
    n = np.tile([0.0, 0.0, 1.0], (x.shape[0], 1))
    ok = d > 1e-12
    n[ok] = d_vec[ok] / d[ok, None]
    _respond(x, v, hit, n, d - radius, mu)


def collide(x, v, inv_mass, colliders):
    """Resolve contacts in place for free particles (``inv_mass > 0``).

    Colliders are applied one after another grouped by kind (all planes, then spheres, capsules,
    boxes), each in the order given — the kernel's documented order.
    """
    free = inv_mass > 0.0
    by_kind = [c for kind in (Plane, Sphere, Capsule, Box) for c in colliders if type(c) is kind]
    for c in by_kind:
        if isinstance(c, Plane):
            n = np.asarray(c.normal, float)
            n = n / np.linalg.norm(n)
            phi = x @ n - c.offset
            _respond(x, v, free & (phi < 0.0), np.broadcast_to(n, x.shape), phi, c.mu)
        elif isinstance(c, Sphere):
            _sphere_contact(x, v, free, np.asarray(c.center, float), c.radius, c.mu)
        elif isinstance(c, Capsule):
            a, b = np.asarray(c.a, float), np.asarray(c.b, float)
            ab = b - a
            ab2 = ab @ ab
            t = np.clip(((x - a) @ ab) / ab2, 0.0, 1.0) if ab2 > 1e-24 else np.zeros(x.shape[0])
            # The closest point on the segment differs per particle: treat each as its own sphere.
            for p in np.flatnonzero(free):
                row = slice(p, p + 1)
                _sphere_contact(x[row], v[row], np.array([True]), a + t[p] * ab, c.radius, c.mu)
        elif isinstance(c, Box):
            centre, half = np.asarray(c.center, float), np.asarray(c.half_extents, float)
            q = x - centre
            e = half - np.abs(q)
            hit = free & np.all(e > 0.0, axis=1)
            # Nearest face; ties go to x, then y (as documented in the kernel).
            axis = np.where((e[:, 0] <= e[:, 1]) & (e[:, 0] <= e[:, 2]), 0,
                            np.where(e[:, 1] <= e[:, 2], 1, 2))
            rows = np.arange(x.shape[0])
            n = np.zeros_like(x)
            n[rows, axis] = np.where(q[rows, axis] >= 0.0, 1.0, -1.0)
            _respond(x, v, hit, n, -e[rows, axis], c.mu)
        else:
            raise TypeError(f"unknown collider {c!r}")


# -- strain limiting -------------------------------------------------------------------------------
def limit_strain(x, v, alive, springs, rest, inv_mass, limit, h):
    """One Jacobi sweep of the strain limiter (Provot 1995).

    Every live spring longer than ``(1 + limit) L0`` would move each end toward the other by its
    inverse-mass share of the excess: end a by ``w_a e u`` with ``e = excess / (w_a + w_b)``,
    ``u`` the unit vector to b. Each particle moves by the mean of its springs' moves weighted by
    their ``e``, and its velocity changes by that move over ``h``. Returns new ``(x, v)``."""
    a, b = springs[:, 0], springs[:, 1]
    d = x[b] - x[a]
    length = np.linalg.norm(d, axis=1)
    excess = length - (1.0 + limit) * rest
    w = inv_mass[a] + inv_mass[b]
    over = (excess > 0.0) & (alive > 0.0) & (w > 0.0)
    e = np.zeros(len(springs))
    e[over] = excess[over] / w[over]
    u = np.zeros_like(d)
    u[over] = d[over] / length[over, None]
    weighted = np.zeros_like(x)  # Σ e · (move of the end) / w_end
    np.add.at(weighted, a, (e * e)[:, None] * u)
    np.add.at(weighted, b, -(e * e)[:, None] * u)
    total = np.zeros(len(x))
    np.add.at(total, a, e)
    np.add.at(total, b, e)
    safe = np.where(total > 0.0, total, 1.0)
    dx = np.where((total > 0.0)[:, None], inv_mass[:, None] * weighted / safe[:, None], 0.0)
    return x + dx, v + dx / h


# -- integration -----------------------------------------------------------------------------------
def substep(x, v, alive, model, h, gravity, drag=None, wind_per_mass=None, colliders=(),
            max_force=None, max_strain=None, strain_limit=None, sweeps=4):
    """One semi-implicit Euler substep, the report's loop: springs (and tearing) at the current
    state, ``v += h F/m``, ``x += h v``, contacts. Kinematic particles (inverse mass 0) keep their
    velocity. With ``strain_limit``, ``sweeps`` sweeps of :func:`limit_strain` come between the
    integration and the contacts. Returns new ``(x, v, alive)``."""
    fs, alive = spring_forces(x, v, alive, model.springs, model.rest_length, model.stiffness,
                              model.damping, max_force, max_strain)
    f = particle_forces(x, v, fs, model.springs, model.mass, gravity, drag, wind_per_mass)
    v = v + h * model.inv_mass[:, None] * f
    x = x + h * v
    if strain_limit is not None:
        for _ in range(sweeps):
            x, v = limit_strain(x, v, alive, model.springs, model.rest_length, model.inv_mass,
                                strain_limit, h)
    collide(x, v, model.inv_mass, colliders)
    return x, v, alive


def wind_per_mass(scene, force_density):
    """Wind force density (N/m²) as a force per unit mass: the cloth's areal density is uniform."""
    m = scene.model
    return np.asarray(force_density, float) * (m.width * m.height) / m.total_mass


def control_step(scene, x, v, alive, dt, substeps, handle_velocity=(0.0, 0.0, 0.0), wind=None,
                 strain_limit=None, sweeps=4):
    """One control step of one cloth: pins get v = 0, the handle the commanded velocity, then
    ``substeps`` substeps of ``dt / substeps``. ``wind`` overrides the scene's mean force density;
    ``strain_limit``, ``sweeps``: the strain limiter (:func:`substep`).
    Returns ``(x, v, alive, torn)``."""
    m = scene.model
    x, v = np.array(x, float), np.array(v, float)
    v[m.pinned] = 0.0
    if m.handle >= 0:
        v[m.handle] = handle_velocity
    w = None
    if scene.wind is not None:
        w = wind_per_mass(scene, scene.wind.force_density if wind is None else wind)
    t = scene.tearing
    max_force = None if t is None else t.max_force
    max_strain = None if t is None else t.max_strain
    alive = np.array(alive, float)
    n_alive = alive.sum()
    h = dt / substeps
    for _ in range(substeps):
        x, v, alive = substep(x, v, alive, m, h, scene.gravity, scene.drag, w, scene.colliders,
                              max_force, max_strain, strain_limit, sweeps)
    return x, v, alive, int(round(n_alive - alive.sum()))


# -- task metrics (cloth_env.envs.task before its compiled kernels, kept verbatim) ----------------
def task_sphere_coverage(x, center, radius, margin, directions, cell_deg=12.0):
    d = x - np.asarray(center)[..., None, :]
    dist = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(dist, 1e-12)[..., None]
    near = dist < np.asarray(radius)[..., None] + margin
    hit = ((u @ directions.T) > math.cos(math.radians(cell_deg))) & near[..., None]
    return hit.any(axis=-2).mean(axis=-1)


def task_mean_distance(x, reference):
    return np.linalg.norm(x - reference, axis=-1).mean(axis=-1)


def task_max_strain(x, alive, springs, rest):
    d = x[..., springs[:, 1], :] - x[..., springs[:, 0], :]
    return np.max((np.linalg.norm(d, axis=-1) / rest - 1.0) * alive, axis=-1)


def task_is_destroyed(torn_total, alive, handle_mask, cfg):
    n = handle_mask.size
    detached = ~np.any((alive[..., handle_mask] > 0.5), axis=-1)
    return (np.asarray(torn_total) > cfg.destroy_fraction * n) | detached


def task_evaluate(x, alive, torn_step, torn_total, cfg, reference, springs, rest, handle_mask,
                  directions, prev_distance=None, sphere_center=None, sphere_radius=None):
    """``task.evaluate`` as it was in NumPy (its scalar reward terms are still task's)."""
    from cloth_env.envs import objectives, task

    dist = task_mean_distance(x, reference)
    score = objectives.drape_score(dist, cfg)
    terms = objectives.reward_terms(dist, torn_step, cfg, prev_distance)
    destroyed = task_is_destroyed(torn_total, alive, handle_mask, cfg)
    out = {
        "drape_distance": dist,
        "drape_score": score,
        "coverage": task_sphere_coverage(x, cfg.sphere_center if sphere_center is None else sphere_center,
                                         cfg.sphere_radius if sphere_radius is None else sphere_radius,
                                         0.75 * cfg.size / (cfg.cols - 1), directions),
        "max_strain": task_max_strain(x, alive, springs, rest),
        "destroyed": destroyed,
        "is_success": (dist <= cfg.success_distance) & ~destroyed,
        **terms,
    }
    out["reward"] = terms["reward_drape"] + terms["reward_tear"]
    return out


def task_cap_cover(x, center, radius, margin, height, scale, directions):
    """ClothDrag-v2's cap cover: mean over cap points c + r·u of exp(-g/scale), g the smallest
    gap max(h - height, 0) + max(l - margin, 0) over particles (h: height above the sphere, l =
    r·|x̂ - u|: lateral chord distance); particles more than 8·scale away in either count for
    nothing (the kernel's cut-off, worth < e^-8)."""
    d = x - np.asarray(center)[..., None, :]
    dist = np.linalg.norm(d, axis=-1)
    r = np.asarray(radius)[..., None]
    h = np.maximum(dist - r - height, 0.0)  # (..., N)
    u = d / np.maximum(dist, 1e-12)[..., None]
    dot = u @ directions.T  # (..., N, M)
    lateral = r[..., None] * np.sqrt(np.maximum(2.0 - 2.0 * dot, 0.0))
    gap = h[..., None] + np.maximum(lateral - margin, 0.0)
    reach = margin + 8.0 * scale
    far = (h[..., None] > 8.0 * scale) | (dot < 1.0 - 0.5 * (reach / r[..., None]) ** 2)
    g = np.where(far, np.inf, gap).min(axis=-2)
    return np.exp(-g / scale).mean(axis=-1)


def task_evaluate_cover(x, v, alive, torn_step, torn_total, cfg, springs, rest, handle_mask, directions,
                        free, prev_score=None, sphere_center=None, sphere_radius=None):
    """``task.evaluate`` under objective="cover", in NumPy."""
    center = cfg.sphere_center if sphere_center is None else sphere_center
    radius = cfg.sphere_radius if sphere_radius is None else sphere_radius
    margin = 0.75 * cfg.size / (cfg.cols - 1)
    cap = task_cap_cover(x, center, radius, margin, cfg.cover_height, cfg.cover_scale, directions)
    speed = np.linalg.norm(v[..., free, :], axis=-1).mean(axis=-1)
    score = cap * np.exp(-np.maximum(speed - cfg.rest_speed, 0.0) / cfg.rest_speed)
    prev = score if prev_score is None else np.where(np.isnan(prev_score), score, prev_score)
    drape = score if cfg.reward_mode == "score" else score - prev
    destroyed = task_is_destroyed(torn_total, alive, handle_mask, cfg)
    tear = -cfg.tear_penalty * np.asarray(torn_step, dtype=np.float64)
    return {"drape_score": score, "cap_cover": cap, "mean_speed": speed,
            "coverage": task_sphere_coverage(x, center, radius, margin, directions),
            "max_strain": task_max_strain(x, alive, springs, rest), "destroyed": destroyed,
            "is_success": (score >= cfg.success_score) & ~destroyed, "reward_drape": drape,
            "reward_tear": tear, "reward": drape + tear}


def task_observation(x, v, sphere, low, high, time=None, material=None, target=None):
    """The observation as NumPy concatenates and clips it (observation.observation is one compiled pass)."""
    lead = x.shape[:-2]
    parts = [x.reshape(*lead, -1)]
    if v is not None:
        parts.append(v.reshape(*lead, -1))
    if target is not None:
        parts.append(np.broadcast_to(target, x.shape).reshape(*lead, -1))
    if sphere is not None:
        parts.append(np.broadcast_to(sphere, (*lead, 4)))
    if material is not None:
        parts.append(np.broadcast_to(material, (*lead, material.shape[-1])))
    if time is not None:
        parts.append(np.asarray(time, dtype=np.float64).reshape(*lead, 1))
    o = np.concatenate(parts, axis=-1) if len(parts) > 1 else parts[0]
    return np.clip(o, low, high).astype(np.float32)
