"""Immutable cloth model: particles, springs, masses and pins.

A model is topology plus material; it never changes during a simulation. Mutable quantities
(positions, velocities, which springs are still alive) live in :class:`~cloth_env.sim.state.ClothState`.

Material parameters are chosen so that they keep their meaning across resolutions:

* ``stiffness`` of a spring family is the per-spring constant k in N/m. For a square grid a
  strip of width W and length L holds W/h parallel chains of L/h springs in series, so its
  stiffness is k·W/L whatever the spacing h: k is the membrane's 2-D modulus (N/m), and a 16×16
  and a 32×32 cloth of the same k sag the same amount.
* ``damping`` ν (N·s/m) follows the same series/parallel argument.
* masses come from an areal density (kg/m²) lumped onto particles by the area each one
  represents (interior h², edge h²/2, corner h²/4), so the total mass is exact at every size.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _validate as check

FAMILIES = ("structural", "shear", "bending")


@dataclass(frozen=True)
class SpringFamily:
    """Stiffness k (N/m) and damping ν (N·s/m) shared by all springs of one family."""

    stiffness: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        check.non_negative("stiffness", self.stiffness)
        check.non_negative("damping", self.damping)


@dataclass(frozen=True, eq=False)
class ClothModel:
    """Topology and material of one cloth. Arrays are read-only.

    Attributes:
        rows, cols: grid size (particle ``p = r * cols + c``; row 0 is the top edge).
        x0: rest positions, shape ``(n_particles, 3)`` in metres.
        mass: particle masses in kg (pinned and handle particles keep their mass for energies).
        inv_mass: 1/mass, 0 for pinned and handle particles (they are kinematic).
        springs: ``(n_springs, 2)`` particle indices ``(a, b)``.
        rest_length, stiffness, damping: per spring.
        family: per-spring family code (index into :data:`FAMILIES`).
        pinned: indices of particles that never move.
        handle: index of the movable corner (the report's "point 0"), or -1.
        incidence, incidence_sign: ELL layout of the springs at each particle, padded with a
            zero-force slot ``n_springs`` and sign 0.
    """

    rows: int
    cols: int
    width: float
    height: float
    x0: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    springs: np.ndarray
    rest_length: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    family: np.ndarray
    pinned: np.ndarray
    handle: int
    incidence: np.ndarray = field(repr=False)
    incidence_sign: np.ndarray = field(repr=False)
    families: tuple[str, ...] = FAMILIES

    def __post_init__(self) -> None:
        for name in ("x0", "mass", "inv_mass", "springs", "rest_length", "stiffness", "damping",
                     "family", "pinned", "incidence", "incidence_sign"):
            check.instance(name, getattr(self, name), np.ndarray, "a NumPy array (use build_grid_cloth)")
            getattr(self, name).setflags(write=False)
        check.integer("rows", self.rows, 1)  # 1: a line of particles (tests/sim/test_integrators.py)
        check.integer("cols", self.cols, 1)
        check.positive("width", self.width)
        check.positive("height", self.height)
        check.integer("handle", self.handle, -1, self.x0.shape[0] - 1)
        if not isinstance(self.families, tuple) or not all(isinstance(f, str) for f in self.families):
            raise check.ArgumentTypeError(f"families must be a tuple of family names, got "
                                          f"{check.describe(self.families)}")

    @property
    def n_particles(self) -> int:
        return self.x0.shape[0]

    @property
    def n_springs(self) -> int:
        return self.springs.shape[0]

    @property
    def total_mass(self) -> float:
        return float(self.mass.sum())

    @property
    def spacing(self) -> float:
        """Mean grid spacing h (m)."""
        return 0.5 * (self.width / (self.cols - 1) + self.height / (self.rows - 1))

    def family_mask(self, name: str) -> np.ndarray:
        check.choice("family", name, self.families)
        return self.family == self.families.index(name)

    def omega_max(self) -> float:
        """Gershgorin bound on the largest angular frequency (rad/s) of the free particles.

        ω_max² ≤ max_i 2 Σ_{springs at i} k / m_i: the row-sum bound of M⁻¹K at rest.
        """
        return float(np.sqrt(_max_row_sum(self, self.stiffness)))

    def damping_rate_max(self) -> float:
        """Gershgorin bound (1/s) on the largest eigenvalue of M⁻¹C for the spring dashpots."""
        return _max_row_sum(self, self.damping)

    def corners(self) -> dict[str, int]:
        r, c = self.rows, self.cols
        return {"top_left": 0, "top_right": c - 1, "bottom_left": (r - 1) * c, "bottom_right": r * c - 1}


def _max_row_sum(model: ClothModel, per_spring: np.ndarray) -> float:
    row = np.zeros(model.n_particles)
    np.add.at(row, model.springs[:, 0], per_spring)
    np.add.at(row, model.springs[:, 1], per_spring)
    free = model.inv_mass > 0
    if not np.any(free):
        return 0.0
    return float(np.max(2.0 * row[free] * model.inv_mass[free]))


def build_grid_cloth(
    rows: int = 16,
    cols: int = 16,
    width: float = 0.5,
    height: float = 0.5,
    *,
    density: float | None = None,
    mass: float | None = 0.1,
    origin=(0.0, 0.0, 1.0),
    u_axis=(1.0, 0.0, 0.0),
    v_axis=(0.0, 0.0, -1.0),
    structural: SpringFamily | None = SpringFamily(100.0, 0.01),
    shear: SpringFamily | None = SpringFamily(50.0, 0.005),
    bending: SpringFamily | None = SpringFamily(10.0, 0.002),
    pinned=("top_left",),
    handle: int | str | None = "top_right",
) -> ClothModel:
    """Build a rectangular grid cloth.

    Particle ``(r, c)`` sits at ``origin + c·(width/(cols-1))·u_axis + r·(height/(rows-1))·v_axis``;
    the defaults hang the cloth vertically in the x–z plane with its top edge at ``origin``.

    Args:
        rows, cols: particles along ``v_axis`` and ``u_axis``, each ≥ 2.
        width, height: physical size in metres (> 0).
        density: areal density in kg/m² (> 0); give this or ``mass`` (total kg, > 0).
        origin: position of particle 0 (top-left corner), metres.
        u_axis, v_axis: directions of columns and rows (normalised; must not be parallel).
        structural, shear, bending: spring families, or None to leave the family out. Bending
            springs join distance-2 neighbours along rows and columns (the report's suggestion).
        pinned: particle indices or corner names ("top_left", ...) that never move.
        handle: the kinematic, velocity-controlled corner, or None.
    """
    rows, cols, width, height, density, origin, u, v = _checked_grid(
        rows, cols, width, height, density, mass, origin, u_axis, v_axis)
    _check_families(structural, shear, bending)
    hx, hy = width / (cols - 1), height / (rows - 1)
    r_idx, c_idx = np.divmod(np.arange(rows * cols), cols)
    x0 = origin + np.outer(c_idx * hx, u) + np.outer(r_idx * hy, v)

    # Lumped (Voronoi-area) masses: an edge particle represents half a cell, a corner a quarter.
    wc = np.where((c_idx == 0) | (c_idx == cols - 1), 0.5, 1.0)
    wr = np.where((r_idx == 0) | (r_idx == rows - 1), 0.5, 1.0)
    m = density * hx * hy * wc * wr

    springs, family = _grid_springs(rows, cols, shear is not None, bending is not None)
    fams = [structural, shear, bending]
    k = np.array([fams[f].stiffness if fams[f] is not None else 0.0 for f in range(3)])[family]
    nu = np.array([fams[f].damping if fams[f] is not None else 0.0 for f in range(3)])[family]
    rest = np.linalg.norm(x0[springs[:, 1]] - x0[springs[:, 0]], axis=1)

    n = rows * cols
    pin_idx, h_idx = _fixed_particles(rows, cols, pinned, handle)
    inv_m = 1.0 / m
    inv_m[pin_idx] = 0.0
    if h_idx >= 0:
        inv_m[h_idx] = 0.0

    incidence, sign = _ell(n, springs)
    return ClothModel(rows=rows, cols=cols, width=width, height=height, x0=x0, mass=m,
                      inv_mass=inv_m, springs=springs, rest_length=rest, stiffness=k, damping=nu,
                      family=family, pinned=pin_idx, handle=h_idx, incidence=incidence,
                      incidence_sign=sign)


def _checked_grid(rows, cols, width, height, density, mass, origin, u_axis, v_axis) -> tuple:
    """The grid arguments of :func:`build_grid_cloth`, checked: ``(rows, cols, width, height,
    density, origin, u, v)`` with the density from ``mass`` if that was given."""
    rows = check.integer("rows", rows, 2, 4096)
    cols = check.integer("cols", cols, 2, 4096)
    width = check.positive("width", width)
    height = check.positive("height", height)
    if (density is None) == (mass is None):
        if density is not None:
            raise ValueError("exactly one of density (kg/m²) or mass (kg) must be given, got both")
        raise ValueError("exactly one of density (kg/m²) or mass (kg) must be given, got neither")
    if density is None:
        density = check.positive("mass", mass) / (width * height)
    density = check.positive("density", density)
    origin = check.vector("origin", origin)
    u = check.unit_vector("u_axis", u_axis)
    v = check.unit_vector("v_axis", v_axis)
    if abs(float(u @ v)) > 1.0 - 1e-9:
        raise ValueError("u_axis and v_axis must not be parallel")
    return rows, cols, width, height, density, origin, u, v


def _check_families(structural, shear, bending) -> None:
    for name, fam in (("structural", structural), ("shear", shear), ("bending", bending)):
        if fam is not None and not isinstance(fam, SpringFamily):
            raise check.ArgumentTypeError(f"{name} must be a SpringFamily or None, got {check.describe(fam)}")
    if structural is None:
        raise check.ArgumentTypeError("structural must be a SpringFamily (not None): a cloth without "
                                      "structural springs falls apart")


def _grid_springs(rows: int, cols: int, shear: bool, bending: bool) -> tuple[np.ndarray, np.ndarray]:
    """Particle pairs (S, 2) of the grid's springs and their family codes (S,): 0 structural
    (along rows, then columns), 1 shear (both diagonals), 2 bending (distance 2 along rows, then
    columns); particle ``(r, c)`` is ``r·cols + c``."""
    pairs, fam_code = [], []

    def add(family_idx, dr, dc):  # every particle (r, c) joined to (r + dr, c + dc) inside the grid
        rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        ok = (rr + dr < rows) & (cc + dc < cols) & (cc + dc >= 0)
        a = rr[ok] * cols + cc[ok]
        b = (rr[ok] + dr) * cols + cc[ok] + dc
        pairs.append(np.stack([a, b], axis=1))
        fam_code.append(np.full(a.size, family_idx, dtype=np.int8))

    add(0, 0, 1)   # structural, along rows
    add(0, 1, 0)   # structural, along columns
    if shear:
        add(1, 1, 1)
        add(1, 1, -1)
    if bending:
        add(2, 0, 2)
        add(2, 2, 0)
    return np.concatenate(pairs).astype(np.int64), np.concatenate(fam_code)


def _fixed_particles(rows: int, cols: int, pinned, handle) -> tuple[np.ndarray, int]:
    """Indices of the pinned particles (sorted, unique) and of the handle (-1 for none), from
    indices or corner names."""
    corners = {"top_left": 0, "top_right": cols - 1, "bottom_left": (rows - 1) * cols,
               "bottom_right": rows * cols - 1}
    n = rows * cols

    def resolve(name, p):
        if isinstance(p, str):
            if p not in corners:
                raise ValueError(f"{name} corner must be one of {sorted(corners)}, got {p!r}")
            return corners[p]
        try:
            return check.integer(name, p, 0, n - 1)
        except ValueError as e:  # also ArgumentTypeError
            raise type(e)(f"{e}; or a corner name, one of {sorted(corners)}") from None

    if isinstance(pinned, (str, bytes, dict)) or not hasattr(pinned, "__iter__"):
        raise check.ArgumentTypeError(f"pinned must be a sequence of particle indices or corner names "
                                      f"({sorted(corners)}), got {check.describe(pinned)}")
    pin_idx = np.unique(np.array([resolve("pinned", p) for p in pinned], dtype=np.int64))
    h_idx = -1 if handle is None else resolve("handle", handle)
    if h_idx in pin_idx:
        raise ValueError(f"handle {handle!r} must not also be pinned")
    return pin_idx, h_idx


def _ell(n: int, springs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-width incidence lists: slot w of particle p names a spring and the sign of its force.

    A fixed width lets the gather loop unroll; empty slots point at a zero-force spring
    (index n_springs) so no branch is needed.
    """
    s = springs.shape[0]
    deg = np.bincount(springs.ravel(), minlength=n)
    width = int(deg.max())
    idx = np.full((n, width), s, dtype=np.int64)
    sgn = np.zeros((n, width), dtype=np.float64)
    fill = np.zeros(n, dtype=np.int64)
    for e, (a, b) in enumerate(springs):
        idx[a, fill[a]], sgn[a, fill[a]] = e, 1.0
        fill[a] += 1
        idx[b, fill[b]], sgn[b, fill[b]] = e, -1.0
        fill[b] += 1
    return idx, sgn
