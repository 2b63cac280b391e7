"""Physics of the simulator: each test checks a law or an analytic solution with a tolerance
derived from the integrator's known error (semi-implicit Euler, order 1, symplectic)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cloth_env.sim import (Box, Capsule, ClothModel, Control, Plane, Scene, Solver, Sphere, SpringFamily,
                           Tearing, build_grid_cloth, kinetic_energy, spring_energy, strain,
                           total_energy)
from cloth_env.sim.model import _ell

G = 9.81
FAR = 100.0
FAR_AWAY = (Plane(offset=-FAR), Sphere(center=(FAR, FAR, FAR), radius=1.0),
            Capsule(a=(FAR, 0, 0), b=(FAR, 1, 0), radius=1.0), Box(center=(FAR, 0, 0), half_extents=(1, 1, 1)))


def world(*colliders):
    """``colliders`` plus an unreachable one of every other kind. All contact tests then share one
    compiled specialisation (each costs seconds of JIT); an unreachable collider never acts (see
    test_sim_api.test_absent_feature_equals_zeroed_feature[colliders])."""
    kinds = {type(c) for c in colliders}
    return tuple(colliders) + tuple(c for c in FAR_AWAY if type(c) not in kinds)


def line_model(x0, mass, k, nu=0.0, pinned=(0,)):
    """Particles joined in sequence by springs (rest lengths from ``x0``), built directly: the grid
    builder needs at least two columns."""
    x0 = np.asarray(x0, float)
    n = len(x0)
    springs = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).astype(np.int64)
    mass = np.broadcast_to(np.asarray(mass, float), (n,)).copy()
    inv = 1.0 / mass
    pinned = np.asarray(pinned, dtype=np.int64)
    inv[pinned] = 0.0
    inc, sign = _ell(n, springs)
    s = n - 1
    return ClothModel(rows=n, cols=1, width=1.0, height=1.0, x0=x0, mass=mass, inv_mass=inv,
                      springs=springs, rest_length=np.linalg.norm(np.diff(x0, axis=0), axis=1),
                      stiffness=np.full(s, float(k)), damping=np.full(s, float(nu)),
                      family=np.zeros(s, np.int8), pinned=pinned, handle=-1, incidence=inc,
                      incidence_sign=sign)


def oscillator(amplitude=0.02, k=100.0, m=0.01, nu=0.0, h_omega=0.05):
    """A mass on a spring hanging from a pin, no gravity, displaced along the spring."""
    model = line_model([[0, 0, 0], [0, 0, -0.1]], m, k, nu)
    omega = math.sqrt(k / m)
    sol = Solver(Scene(model, gravity=(0, 0, 0), drag=None), dt=h_omega / omega, substeps=1)
    st = sol.make_state()
    st.x[1, 2] -= amplitude
    return model, sol, st, omega


def zero_crossings(t, y):
    """Times where y crosses 0 downward, by linear interpolation between samples."""
    i = np.flatnonzero((y[:-1] > 0) & (y[1:] <= 0))
    return t[i] + (t[i + 1] - t[i]) * y[i] / (y[i] - y[i + 1])


def test_oscillator_period():
    model, sol, st, omega = oscillator()
    h = sol.h
    n_steps = int(20 * 2 * math.pi / (omega * h))
    z = np.empty(n_steps)
    for i in range(n_steps):
        sol.step(st)
        z[i] = -st.x[1, 2] - 0.1  # extension
    period = np.mean(np.diff(zero_crossings(h * np.arange(1, n_steps + 1), z)))
    exact = 2 * math.pi * math.sqrt(0.01 / 100.0)
    # Symplectic Euler's positions follow x_n ∝ cos(nθ) with cos θ = 1 − (hω)²/2 exactly, so the
    # period is 2πh/θ: relative error (hω)²/24 ≈ 1.0e-4 at hω = 0.05. Zero-crossing interpolation adds
    # O(θ³) of a step; 1e-6 relative to the discrete period covers it.
    discrete = 2 * math.pi * h / math.acos(1 - 0.5 * (omega * h) ** 2)
    assert abs(period - discrete) < 1e-6 * discrete
    assert abs(period / exact - 1) < 2e-4
    assert abs(period / exact - 1) > 5e-5  # the O(h²) error is really there: we measure, not assume


def test_oscillator_energy_bounded_without_damping():
    model, sol, st, omega = oscillator(h_omega=0.1)
    e0 = float(spring_energy(model, st))
    n_period = int(round(2 * math.pi / (omega * sol.h)))
    e = []
    for _ in range(200 * n_period):  # 200 periods
        sol.step(st)
        e.append(kinetic_energy(model, st) + spring_energy(model, st))
    e = np.array(e)
    # Symplectic Euler conserves a modified energy; the true energy oscillates with relative
    # amplitude ≈ hω/2 (= 0.05 here) but does not drift.
    assert np.max(np.abs(e / e0 - 1)) < 0.6 * 0.1
    first, last = e[:n_period].mean(), e[-n_period:].mean()
    assert abs(last / first - 1) < 1e-3


def small_cloth(**kw):
    kw.setdefault("structural", SpringFamily(100.0, 0.0))
    kw.setdefault("shear", SpringFamily(50.0, 0.0))
    kw.setdefault("bending", SpringFamily(10.0, 0.0))
    kw.setdefault("pinned", ("top_left", "top_right"))
    kw.setdefault("handle", None)
    return build_grid_cloth(6, 6, 0.3, 0.3, mass=0.03, **kw)


def swinging(model, dt=0.01, **scene):
    """The cloth released from horizontal (pinned along its top edge), so it swings under gravity."""
    sol = Solver(Scene(model, **scene), dt=dt)
    st = sol.make_state()
    st.x[..., 1] = st.x[..., 2] - 1.0  # rotate the hanging cloth into the horizontal plane
    st.x[..., 2] = 1.0
    return sol, st


def test_cloth_energy_bounded_without_damping():
    model = small_cloth()
    sol, st = swinging(model, drag=None)
    e0 = float(total_energy(model, st))
    e = []
    for _ in range(400):  # 4 s: about 5 swings
        sol.step(st)
        e.append(float(total_energy(model, st)))
    e = np.array(e) - e0
    swing = G * model.total_mass * 0.15  # potential energy released by the fall of the centre of mass
    # Bounded: the symplectic energy error is O(h ω_max) of the oscillating energy, no secular growth
    # (measured: 1.3 % of the swing energy at most, 0.13 % between the first and last second).
    assert np.max(np.abs(e)) < 0.03 * swing
    assert abs(e[-100:].mean() - e[:100].mean()) < 0.005 * swing


def test_cloth_energy_decreases_monotonically_with_damping():
    model = small_cloth(structural=SpringFamily(100.0, 0.05), shear=SpringFamily(50.0, 0.02),
                        bending=SpringFamily(10.0, 0.01))
    sol, st = swinging(model, drag=0.5)
    e = [float(total_energy(model, st))]
    for _ in range(300):
        sol.step(st)
        e.append(float(total_energy(model, st)))
    de = np.diff(e)
    # Dissipation per control step (drag 0.5/s on kinetic energy) exceeds the integrator's
    # energy oscillation; checked at every sampled step. (With spring dashpots alone the sampled
    # energy rose at 3 of 300 steps by < 1e-5 J: the O(h) oscillation of symplectic Euler.)
    assert np.all(de < 0), f"energy rose at steps {np.flatnonzero(de >= 0)}"
    assert e[-1] < e[0] - 0.5 * G * model.total_mass * 0.15


def test_momentum_conserved_without_external_forces():
    model = small_cloth(pinned=(), structural=SpringFamily(100.0, 0.05))
    sol = Solver(Scene(model, gravity=(0, 0, 0), drag=None), dt=0.01)
    st = sol.make_state()
    rng = np.random.default_rng(0)
    st.x += rng.uniform(-0.01, 0.01, st.x.shape)
    st.v[...] = rng.normal(0, 0.3, st.v.shape)
    p0 = model.mass @ st.v
    for _ in range(50):
        sol.step(st)
    scale = model.mass @ np.abs(st.v).max(axis=1)
    # Every spring force is applied with opposite signs to its two ends: only round-off remains.
    np.testing.assert_allclose(model.mass @ st.v, p0, rtol=0, atol=1e-13 * max(scale, 1e-3))
    assert np.abs(st.v).max() > 0.05  # the cloth really moved internally


@pytest.mark.parametrize("refine", [1, 2, 4])
def test_free_fall(refine):
    model = small_cloth(pinned=())
    auto = Solver(Scene(model, drag=None), dt=0.1).substeps
    sol = Solver(Scene(model, drag=None), dt=0.1, substeps=refine * auto)
    st = sol.make_state()
    v0 = np.array([0.3, -0.2, 1.0])
    st.v[...] = v0
    for _ in range(5):
        sol.step(st)
    t = 0.5
    exact = model.x0 + v0 * t + 0.5 * np.array([0, 0, -G]) * t * t
    err = st.x - exact
    # Semi-implicit Euler: x_n = x0 + v0 t + ½ g t² + ½ g h t exactly — an O(h) error of −½|g| h t
    # in z only (the rigid translation leaves the springs at rest length).
    np.testing.assert_allclose(err[:, 2], -0.5 * G * sol.h * t, rtol=1e-6)
    np.testing.assert_allclose(err[:, :2], 0.0, atol=1e-12)


def test_hanging_chain_static_stretch():
    # A 2-column strip with structural springs only and both top corners pinned: each column is a
    # hanging chain (the rungs stay horizontal at rest length by symmetry).
    k = 50.0
    model = build_grid_cloth(10, 2, 0.1, 0.45, mass=0.05, structural=SpringFamily(k, 0.02), shear=None,
                             bending=None, pinned=("top_left", "top_right"), handle=None)
    sol = Solver(Scene(model, drag=5.0), dt=0.05)
    st = sol.make_state()
    for _ in range(200):
        sol.step(st)
    assert np.abs(st.v).max() < 1e-9, "the chain did not settle"
    col = np.arange(model.rows) * 2  # left column particles, top to bottom
    ext = -np.diff(st.x[col, 2]) - model.height / (model.rows - 1)
    weight_below = G * np.cumsum(model.mass[col][::-1])[::-1][1:]  # spring i carries particles i+1..
    # The discrete equilibrium of the scheme is the exact static solution: k·e_i = weight below.
    np.testing.assert_allclose(k * ext, weight_below, rtol=1e-7)
    np.testing.assert_allclose(st.x[:, :2], model.x0[:, :2], atol=1e-12)  # columns stay vertical


def test_pins_fixed_and_handle_follows_command():
    model = build_grid_cloth(8, 8, 0.3, 0.3, pinned=("top_left", "bottom_left"))
    sc = Scene(model, colliders=world(Plane(offset=0.8)))
    sol = Solver(sc, dt=0.02)
    st = sol.make_state()
    rng = np.random.default_rng(1)
    expected = model.x0[model.handle].copy()
    for _ in range(30):
        vel = rng.uniform(-1, 1, 3)  # also drives the handle below the plane: it is kinematic
        sol.step(st, control=Control(handle_velocity=vel))
        expected += vel * sol.dt
        np.testing.assert_array_equal(st.x[model.pinned], model.x0[model.pinned])
        np.testing.assert_array_equal(st.v[model.pinned], 0.0)
        np.testing.assert_array_equal(st.v[model.handle], vel)
        # The handle moves by h·v each substep: equal to dt·v up to round-off of the sum.
        np.testing.assert_allclose(st.x[model.handle], expected, rtol=0, atol=1e-12)


def flat_cloth(z, n=8, size=0.3, **kw):
    """A horizontal, unpinned cloth at height z (x, y ∈ [0, size])."""
    return build_grid_cloth(n, n, size, size, mass=0.03, origin=(0, 0, z), u_axis=(1, 0, 0),
                            v_axis=(0, 1, 0), pinned=(), handle=None, **kw)


INSIDE_TOL = 1e-9  # m: contacts project onto the surface, so only round-off may remain inside


@pytest.mark.parametrize("mu", [0.0, 0.5, math.inf])
def test_cloth_on_ground_never_inside(mu):
    sol = Solver(Scene(flat_cloth(0.2), colliders=world(Plane(mu=mu))), dt=0.02)
    st = sol.make_state()
    st.v[..., 0] = 0.5
    for _ in range(40):
        sol.step(st)
        assert st.x[:, 2].min() >= -INSIDE_TOL
    assert st.x[:, 2].max() < 0.01  # it has landed


def test_cloth_on_sphere_never_inside():
    centre, r = np.array([0.15, 0.15, 0.0]), 0.1
    sol = Solver(Scene(flat_cloth(0.2), colliders=world(Sphere(center=centre, radius=r, mu=0.3))), dt=0.02)
    st = sol.make_state()
    for _ in range(40):
        sol.step(st)
        assert np.linalg.norm(st.x - centre, axis=1).min() >= r - INSIDE_TOL
    mid = 4 * 8 + 4
    assert abs(np.linalg.norm(st.x[mid] - centre) - r) < 2e-3  # the centre of the cloth rests on top


@pytest.mark.parametrize("collider", [
    Capsule(a=(0.0, 0.15, 0.0), b=(0.3, 0.15, 0.0), radius=0.08, mu=0.3),
    Box(center=(0.15, 0.15, 0.0), half_extents=(0.08, 0.08, 0.08), mu=0.3),
], ids=["capsule", "box"])
def test_cloth_on_capsule_and_box_never_inside(collider):
    sol = Solver(Scene(flat_cloth(0.2), colliders=world(collider)), dt=0.02)
    st = sol.make_state()
    for _ in range(40):
        sol.step(st)
        if isinstance(collider, Capsule):
            a, b = np.array(collider.a), np.array(collider.b)
            t = np.clip((st.x - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            depth = collider.radius - np.linalg.norm(st.x - (a + t[:, None] * (b - a)), axis=1)
        else:
            depth = np.min(np.array(collider.half_extents) - np.abs(st.x - np.array(collider.center)), axis=1)
        assert depth.max() <= INSIDE_TOL


def slide_distance(mu):
    sol = Solver(Scene(flat_cloth(0.05), drag=0.0, colliders=world(Plane(mu=mu))), dt=0.02)
    st = sol.make_state()
    st.v[..., 0] = 1.0
    x0 = st.x[:, 0].mean()
    for _ in range(25):
        sol.step(st)
    return st.x[:, 0].mean() - x0, sol


def test_friction_slides_less():
    free, sol = slide_distance(0.0)
    # Frictionless contact only removes normal velocity: x-momentum is conserved exactly.
    assert free == pytest.approx(1.0 * 25 * sol.dt, rel=1e-9)
    mu = 0.3
    some, _ = slide_distance(mu)
    stick, _ = slide_distance(math.inf)
    t_fall = math.sqrt(2 * 0.05 / G)
    # Coulomb: the impact removes μ·v_n of the 1 m/s, then friction decelerates at μg until rest.
    # 5 %: the landing is spread over a few substeps and the contact is not exactly resting.
    v_after = 1.0 - mu * G * t_fall
    assert some == pytest.approx(t_fall + v_after**2 / (2 * mu * G), rel=0.05)
    assert stick == pytest.approx(t_fall, rel=0.05)  # mu=inf: stops where it lands
    assert stick < some < free


def test_friction_on_sphere_holds_cloth():
    def drift(mu):
        # Cloth dropped off-centre onto a sphere: without friction it slides off.
        sol = Solver(Scene(flat_cloth(0.25, n=6, size=0.2), colliders=world(Sphere((0.05, 0.1, 0.0), 0.15, mu))),
                     dt=0.02)
        st = sol.make_state()
        x0 = st.x[:, 0].mean()
        for _ in range(40):
            sol.step(st)
        return st.x[:, 0].mean() - x0
    assert drift(math.inf) < drift(0.5) < drift(0.0)


def test_tearing_removes_exactly_springs_over_threshold():
    model = build_grid_cloth(8, 8, 0.3, 0.3)
    rng = np.random.default_rng(2)
    for tear in (Tearing(max_force=math.inf, max_strain=0.2), Tearing(max_force=1.0, max_strain=math.inf)):
        sol = Solver(Scene(model, tearing=tear, gravity=(0, 0, 0)), dt=1e-4, substeps=1)
        st = sol.make_state()
        st.x += rng.normal(0, 0.15 * model.spacing, st.x.shape)
        s = strain(model, st)
        force = model.stiffness * s * model.rest_length  # v = 0: no dashpot force
        over = (s > tear.max_strain) | (np.abs(force) > tear.max_force)
        assert 0 < over.sum() < model.n_springs
        info = sol.step(st)
        np.testing.assert_array_equal(st.alive == 0.0, over)
        assert info.torn[0] == over.sum()


def test_tearing_keeps_mass_and_momentum():
    model = build_grid_cloth(8, 8, 0.3, 0.3, pinned=(), handle=None)
    sol = Solver(Scene(model, gravity=(0, 0, 0), drag=0.0, tearing=Tearing(max_strain=0.1, max_force=math.inf)),
                 dt=0.01)
    st = sol.make_state()
    rng = np.random.default_rng(3)
    st.v[...] = rng.normal(0, 2.0, st.v.shape)
    p0 = model.mass @ st.v
    torn = sum(sol.step(st).torn[0] for _ in range(20))
    assert torn > 10
    # A torn spring disappears from both ends at once: no particle, mass or momentum is lost.
    assert st.x.shape == (model.n_particles, 3) and model.total_mass == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_allclose(model.mass @ st.v, p0, atol=1e-13)
    assert st.alive.sum() == model.n_springs - torn


def hang(n, steps):
    """The default cloth material at n×n, settled under gravity (a strong drag speeds settling and
    does not change the equilibrium). Returns the model, the state and the largest spring strain
    seen at any control step."""
    model = build_grid_cloth(n, n)
    sol = Solver(Scene(model, drag=3.0), dt=0.05)
    st = sol.make_state()
    peak = 0.0
    for _ in range(steps):
        sol.step(st)
        peak = max(peak, float(strain(model, st).max()))
    return model, st, peak


def test_resolution_independent_sag():
    m16, s16, peak16 = hang(16, 40)
    m32, s32, peak32 = hang(32, 40)
    # The default strain threshold is far from the strains at rest at both resolutions (the corner
    # supports concentrate strain, more so on the finer grid: measured 0.16 and 0.31).
    assert max(peak16, peak32) < 0.5 * Tearing().max_strain
    # After 2 s the residual motion (< 2 cm/s) changes the sag by < 0.05 % (measured against 4 s).
    assert np.abs(s16.v).max() < 0.02 and np.abs(s32.v).max() < 0.02
    # Per-spring k is a 2-D modulus (N/m) and mass is lumped by area, so both grids discretise the
    # same membrane; they differ by the O(h) discretisation error (measured 0.8 % and 2 mm). A model
    # whose k or mass scaled with resolution would sag twice as much at 32×32.
    drop16 = 1.0 - m16.mass @ s16.x[:, 2] / m16.total_mass
    drop32 = 1.0 - m32.mass @ s32.x[:, 2] / m32.total_mass
    assert drop16 == pytest.approx(drop32, rel=0.02)
    assert abs(s16.x[-16:, 2].mean() - s32.x[-32:, 2].mean()) < 0.02 * m16.height


# Default Tearing (max_strain = 1.0) on the default 16×16 cloth hanging from its pin and handle.
# Measured peaks without tearing (python -m cloth_env.bench.tearing): rest 0.17, gentle drags
# ≤ 0.64, yank up at 3 m/s 1.20, 0.3 m over-stretch 1.27.
DEFAULT_TEARING_CASES = [
    ("rest", (0.0, 0.0, 0.0), 1.0, False),
    ("drag toward the pin", (-0.2, 0.0, 0.0), 1.0, False),
    ("drag up", (0.0, 0.0, 0.2), 1.0, False),
    ("drag out of plane", (0.0, 0.2, 0.0), 1.0, False),
    ("yank up at 3 m/s", (0.0, 0.0, 3.0), 0.1, True),
    ("pull 0.3 m beyond the width", (0.1, 0.0, 0.0), 3.0, True),
]


@pytest.mark.parametrize("case,velocity,duration,tears", DEFAULT_TEARING_CASES,
                         ids=[c[0] for c in DEFAULT_TEARING_CASES])
def test_default_tearing_threshold(case, velocity, duration, tears):
    model = build_grid_cloth()
    sol = Solver(Scene(model, tearing=Tearing()), dt=0.05)
    st = sol.make_state()
    torn = sum(sol.step(st).torn[0] for _ in range(10))  # hang under gravity
    assert torn == 0
    for _ in range(round(duration / sol.dt)):
        torn += sol.step(st, control=Control(handle_velocity=velocity)).torn[0]
    torn += sum(sol.step(st).torn[0] for _ in range(10))  # and hold
    assert (torn > 0) == tears, f"{case}: {torn} springs torn"
