"""Headless pinhole camera: depth and colour images of cloths, sphere and ground, a batch per call.

One compiled call (:func:`render_batch`) renders every cloth of a batch (a ``prange`` over the
cloths): no display, no OpenGL context, no GPU. Per cloth it

1. starts from the ground plane ``z = 0``, hit analytically by each pixel's ray (ray–plane; the
   hits depend on the camera only and are computed once per camera), or the sky;
2. ray-casts the sphere analytically per pixel (ray–sphere), inside the sphere's screen bound;
3. rasterises the cloth triangles into the same z-buffer: screen-space edge functions, an
   inside test that is consistent across shared edges (each edge function is evaluated once per
   pixel in a canonical vertex order and negated for the neighbour, so two triangles sharing an
   edge never both miss a pixel centre: no cracks), and perspective-correct depth (``1/z`` is
   affine in screen space, so a planar triangle gets its plane's exact depth at a pixel centre);
4. shades the winner of each pixel (deferred: only visible surfaces are shaded).

Conventions
-----------
* World: metres, z up, the ground is the plane z = 0 (as :mod:`cloth_env.sim`).
* Camera: right-handed basis (right, up, forward) from ``eye``, ``target`` and ``up``; pinhole
  with square pixels, vertical field of view ``fov_y``; pixel ``(i, j)`` is row ``i`` (0 = top)
  and column ``j`` (0 = left), sampled at its centre ``(j + 0.5, i + 0.5)``; no anti-aliasing.
* Depth is the camera-space z (distance along the optical axis, not along the ray), as
  pyrender/Open3D's view-space depth. The uint8 channel is ``round(255 (z - near) / (far - near))``
  clipped to [0, 255]: linear over [near, far], one step = ``(far - near) / 255`` m; anything at
  or beyond ``far`` and the background (sky) are 255. Surfaces closer than ``near`` are clipped
  (not drawn: what lies behind them shows). :func:`decode_depth` maps the bytes back to metres.
* Images are ``uint8`` channel-last ``(B, H, W, C)``: ``"depth"`` C = 1, ``"rgb"`` C = 3,
  ``"rgbd"`` C = 4 (RGB then depth), as Gymnasium image spaces and SB3's ``VecTransposeImage``
  expect.
* Cloth faces: the *front* is the side the triangle normal ``(p1 - p0) × (p2 - p0)`` points to
  (:func:`grid_triangles` winds every triangle so that this is the grid's ``u × v`` side; for
  ClothDrag's hanging cloth that is +y, towards the sphere). Front is blue, back orange, as the
  pygame renderer (:mod:`cloth_env.envs.render`). Shading is flat per triangle (Lambert, with
  the normal turned towards the camera) plus ambient; the sphere is shaded per pixel; the ground
  and the sky are flat colours. ``shading=False`` gives flat colours everywhere.
* Non-finite particle positions do not raise: triangles touching them are skipped.

    cam = Camera(width=64, height=64)
    tri = grid_triangles(16, 16)
    img = render_batch(cam, state.x, tri, centers, radii, "rgbd")   # (B, 64, 64, 4) uint8
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..sim import _validate as check
from ..sim._jit import njit_inline, njit_parallel, prange

MODES = {"depth": 1, "rgb": 3, "rgbd": 4}
"""Image modes and their channel counts."""

# Colours (RGB, 0–255) and the light, shared with the pygame renderer where it has them.
SKY = (235.0, 238.0, 242.0)
GROUND = (190.0, 196.0, 186.0)
SPHERE = (200.0, 70.0, 60.0)
FRONT = (60.0, 110.0, 220.0)
BACK = (230.0, 140.0, 60.0)
LIGHT = (0.4, 0.6, 1.0)  # direction towards the (directional) light, normalised below
AMBIENT = 0.35

_PALETTE = np.array([SKY, GROUND, SPHERE, FRONT, BACK], dtype=np.float64)
_LIGHT = np.array(LIGHT) / np.linalg.norm(LIGHT)

# Pixel labels of the deferred shading pass; cloth pixels hold their triangle index (>= 0).
_SKY_ID, _GROUND_ID, _SPHERE_ID = -1, -2, -3


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera and the range over which depth is quantised.

    The defaults frame ClothDrag-v1 (pin at (0, 0, 0.5), the 0.5 m cloth hanging in the x–z
    plane, sphere near (0.11, 0.20, 0.12) m, r ≈ 0.12 m): a three-quarter view from the sphere's
    side (+y), the pinned side (−x) and above, 1.3 m from the scene, in which the hanging start,
    the target drape (both of its faces) and the sphere project into columns 16–48 and rows
    14–56 of a 64 × 64 image; their depths are 0.96–1.59 m, inside [near, far] = [0.4, 2.0] m
    (6.3 mm per depth step). Image x runs towards world −x (the handle side is on the left).

    Args:
        eye: camera position (m), 3 finite numbers.
        target: the point looked at (m); must differ from ``eye``.
        up: world direction that appears upwards in the image; not parallel to the view.
        fov_y: vertical field of view in degrees, in [1, 170].
        width, height: image size in pixels, ints in [1, 4096].
        near, far: depth range (m) of the uint8 depth channel, 0 < near < far <= 1000; surfaces
            closer than ``near`` are clipped.
    """

    eye: tuple = (-0.4, 1.0, 0.9)
    target: tuple = (0.2, 0.02, 0.28)
    up: tuple = (0.0, 0.0, 1.0)
    fov_y: float = 40.0
    width: int = 64
    height: int = 64
    near: float = 0.4
    far: float = 2.0

    def __post_init__(self) -> None:
        set_ = functools.partial(object.__setattr__, self)
        eye = check.vector("eye", self.eye)
        target = check.vector("target", self.target)
        up = check.unit_vector("up", self.up)
        if np.linalg.norm(target - eye) < 1e-9:
            raise ValueError(f"target must differ from eye (the view direction is target - eye), "
                             f"got eye = target = {tuple(eye)}")
        forward = (target - eye) / np.linalg.norm(target - eye)
        if np.linalg.norm(np.cross(forward, up)) < 1e-6:
            raise ValueError(f"up must not be parallel to the view direction target - eye = "
                             f"{tuple(forward)}, got {tuple(up)}")
        set_("eye", tuple(float(a) for a in eye))
        set_("target", tuple(float(a) for a in target))
        set_("up", tuple(float(a) for a in up))
        set_("fov_y", check.in_range("fov_y", self.fov_y, 1.0, 170.0))
        set_("width", check.integer("width", self.width, 1, 4096))
        set_("height", check.integer("height", self.height, 1, 4096))
        near = check.in_range("near", self.near, 0.0, 1000.0)
        if not near > 0.0:
            raise ValueError(f"near must be a real number in (0, 1000], got {self.near!r}")
        far = check.in_range("far", self.far, 0.0, 1000.0)
        if not far > near:
            raise ValueError(f"far must be a real number in (near, 1000] = ({near}, 1000], got {self.far!r}")
        set_("near", near)
        set_("far", far)

    # -- geometry ---------------------------------------------------------------------------------
    @property
    def basis(self) -> np.ndarray:
        """Rows right, up, forward (world unit vectors); camera coords = basis @ (p - eye)."""
        return _arrays(self)[3].copy()

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels): ``height / 2 / tan(fov_y / 2)``."""
        return 0.5 * self.height / math.tan(math.radians(self.fov_y) / 2)

    @property
    def depth_step(self) -> float:
        """Depth of one uint8 quantisation step (m)."""
        return (self.far - self.near) / 255.0

    def resized(self, width: int, height: int) -> "Camera":
        """The same camera with another image size (same vertical field of view)."""
        return dataclasses.replace(self, width=width, height=height)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) → pixel coordinates (..., 2) as (column, row), continuous (pixel
        ``(i, j)`` covers [j, j+1) × [i, i+1)), and camera-space depth (...)."""
        q = (np.asarray(points, dtype=np.float64) - np.array(self.eye)) @ self.basis.T
        f = self.focal
        with np.errstate(divide="ignore", invalid="ignore"):
            u = 0.5 * self.width + f * q[..., 0] / q[..., 2]
            v = 0.5 * self.height - f * q[..., 1] / q[..., 2]
        return np.stack([u, v], -1), q[..., 2]

    def rays(self) -> np.ndarray:
        """World ray direction of every pixel centre, (H, W, 3), scaled so that the forward
        component is 1 (``eye + z · ray`` is the point at camera depth z)."""
        return _arrays(self)[0].copy()

    def quantise(self, depth) -> np.ndarray:
        """Camera depth (m; inf = background) → uint8, as the renderer does."""
        d = np.asarray(depth, dtype=np.float64)
        q = np.where(np.isfinite(d), (d - self.near) * (255.0 / (self.far - self.near)), 255.0)
        return np.floor(np.clip(q, 0.0, 255.0) + 0.5).astype(np.uint8)


def decode_depth(camera: Camera, depth) -> np.ndarray:
    """uint8 depth → metres (float64); 255 (far or background) → inf."""
    d = np.asarray(depth)
    m = camera.near + d.astype(np.float64) * camera.depth_step
    return np.where(d >= 255, np.inf, m)


@functools.lru_cache(maxsize=32)
def _arrays(camera: Camera) -> tuple[np.ndarray, ...]:
    """What depends on the camera only, computed once per camera (read-only arrays): per-pixel
    ray directions (H, W, 3), inverse ground depth (H, W; 0 = no hit), eye (3,), basis (3, 3)."""
    eye, target = np.array(camera.eye), np.array(camera.target)
    fwd = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(fwd, camera.up)
    r /= np.linalg.norm(r)
    u = np.cross(r, fwd)
    basis = np.stack([r, u, fwd])
    h, w, f = camera.height, camera.width, camera.focal
    a = ((np.arange(w) + 0.5) - 0.5 * w) / f          # camera x / z of each column
    b = (0.5 * h - (np.arange(h) + 0.5)) / f          # camera y / z of each row
    rays = fwd + a[None, :, None] * r + b[:, None, None] * u
    ez = camera.eye[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -ez / rays[..., 2]
    hit = np.isfinite(t) & (t >= camera.near)
    inv = np.where(hit, 1.0 / np.where(hit, t, 1.0), 0.0)
    out = tuple(np.ascontiguousarray(arr) for arr in (rays, inv, eye, basis))
    for arr in out:
        arr.setflags(write=False)
    return out


# -- triangles ------------------------------------------------------------------------------------
def grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Triangles (2 (rows-1)(cols-1), 3) of a rows × cols particle grid (particle r·cols + c).

    Cell (r, c) with corners a = (r, c), b = (r, c+1), c' = (r+1, c), d = (r+1, c+1) gives
    (a, b, c') and (b, d, c'): the same winding, so every normal points to the ``u × v`` side
    (u along columns, v along rows), the cloth's front."""
    rows = check.integer("rows", rows, 2, 4096)
    cols = check.integer("cols", cols, 2, 4096)
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, cp, d = a + 1, a + cols, a + cols + 1
    tri = np.empty((2 * a.size, 3), dtype=np.int64)
    tri[0::2] = np.stack([a, b, cp], 1)
    tri[1::2] = np.stack([b, d, cp], 1)
    return tri


def triangle_springs(springs, tri) -> np.ndarray:
    """Spring index of each triangle edge, (T, 3) (edges p0–p1, p1–p2, p2–p0); raises if an edge
    has no spring. A triangle is intact while its three springs are:
    ``visible = alive[..., idx].min(-1) > 0.5`` (torn cloth shows holes)."""
    springs = np.asarray(springs)
    tri = np.asarray(tri)
    index = {(int(min(a, b)), int(max(a, b))): s for s, (a, b) in enumerate(springs)}
    out = np.empty(tri.shape, dtype=np.int64)
    for t, (p0, p1, p2) in enumerate(tri):
        for k, (a, b) in enumerate(((p0, p1), (p1, p2), (p2, p0))):
            key = (int(min(a, b)), int(max(a, b)))
            if key not in index:
                raise ValueError(f"tri[{t}] edge {key} has no spring in springs")
            out[t, k] = index[key]
    return out


# -- the kernel -----------------------------------------------------------------------------------
@njit_inline
def _edge(px, py, ia, ib, x, y):
    """Edge function of the directed edge ia → ib at (x, y), evaluated in a canonical vertex order
    (lower index first) and negated if needed, so neighbours sharing the edge get exact negatives."""
    if ia < ib:
        lo, hi, s = ia, ib, 1.0
    else:
        lo, hi, s = ib, ia, -1.0
    return s * ((px[hi] - px[lo]) * (y - py[lo]) - (py[hi] - py[lo]) * (x - px[lo]))


@njit_inline
def _ratio_bounds(q, r, z0, z1):
    """Range of q'/z over q' in [q - r, q + r], z in [z0, z1] (0 < z0): attained at the corners."""
    a, b, c, d = (q - r) / z0, (q - r) / z1, (q + r) / z0, (q + r) / z1
    return min(min(a, b), min(c, d)), max(max(a, b), max(c, d))


@njit_inline
def _clear(zbuf, label, ground_inv, use_ground):
    """1. Every pixel on the ground (its inverse depth) or the sky (0)."""
    h, w = zbuf.shape
    for i in range(h):
        for j in range(w):
            g = ground_inv[i, j] if use_ground else 0.0
            zbuf[i, j] = g
            label[i, j] = _GROUND_ID if g > 0.0 else _SKY_ID


@njit_inline
def _sphere_window(qx, qy, qz, r, near, focal, h, w):
    """Pixel rows i0..i1 and columns j0..j1 that the sphere (camera-space centre q, radius r) can
    cover; none (i1 = -1) when it lies wholly in front of the near plane."""
    cx, cy = 0.5 * w, 0.5 * h
    i0, i1, j0, j1 = 0, h - 1, 0, w - 1
    if qz + r <= near:
        i1 = -1  # entirely in front of the near plane: nothing to draw
    elif qz - r > 1e-3 * r:
        ax0, ax1 = _ratio_bounds(qx, r, qz - r, qz + r)  # the sphere's camera-space box
        ay0, ay1 = _ratio_bounds(qy, r, qz - r, qz + r)
        j0 = max(0, int(math.floor(cx + focal * ax0 - 0.5)) - 1)
        j1 = min(w - 1, int(math.ceil(cx + focal * ax1 - 0.5)) + 1)
        i0 = max(0, int(math.floor(cy - focal * ay1 - 0.5)) - 1)
        i1 = min(h - 1, int(math.ceil(cy - focal * ay0 - 0.5)) + 1)
    return i0, i1, j0, j1


@njit_inline
def _draw_sphere(zbuf, label, rays, eye, basis, scx, scy, scz, r, near, focal):
    """2. Ray-cast the sphere (centre (scx, scy, scz), radius r > 0) into the z-buffer, per pixel
    inside its screen bound."""
    h, w = zbuf.shape
    ox, oy, oz = eye[0] - scx, eye[1] - scy, eye[2] - scz
    cterm = ox * ox + oy * oy + oz * oz - r * r
    qx = -(basis[0, 0] * ox + basis[0, 1] * oy + basis[0, 2] * oz)
    qy = -(basis[1, 0] * ox + basis[1, 1] * oy + basis[1, 2] * oz)
    qz = -(basis[2, 0] * ox + basis[2, 1] * oy + basis[2, 2] * oz)
    i0, i1, j0, j1 = _sphere_window(qx, qy, qz, r, near, focal, h, w)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            dx, dy, dz = rays[i, j, 0], rays[i, j, 1], rays[i, j, 2]
            a = dx * dx + dy * dy + dz * dz
            hb = dx * ox + dy * oy + dz * oz
            disc = hb * hb - a * cterm
            if disc >= 0.0:
                sq = math.sqrt(disc)
                t = (-hb - sq) / a
                if t < near:
                    t = (-hb + sq) / a
                if t >= near:
                    inv = 1.0 / t
                    if inv > zbuf[i, j]:
                        zbuf[i, j] = inv
                        label[i, j] = _SPHERE_ID


@njit_inline
def _project(xb, eye, basis, focal, cx, cy, px, py, iz):
    """Screen position (px, py) and inverse camera depth iz of every particle of one cloth
    ``xb`` (N, 3); iz = -1 for particles behind the eye or not finite."""
    ex, ey, ez = eye[0], eye[1], eye[2]
    for p in range(xb.shape[0]):
        vx, vy, vz = xb[p, 0] - ex, xb[p, 1] - ey, xb[p, 2] - ez
        zc = basis[2, 0] * vx + basis[2, 1] * vy + basis[2, 2] * vz
        if zc > 1e-9 and math.isfinite(zc):
            xc = basis[0, 0] * vx + basis[0, 1] * vy + basis[0, 2] * vz
            yc = basis[1, 0] * vx + basis[1, 1] * vy + basis[1, 2] * vz
            px[p] = cx + focal * xc / zc
            py[p] = cy - focal * yc / zc
            iz[p] = 1.0 / zc
            if not (math.isfinite(px[p]) and math.isfinite(py[p])):
                iz[p] = -1.0
        else:
            iz[p] = -1.0  # behind the eye or not finite: its triangles are skipped
            px[p] = 0.0
            py[p] = 0.0


@njit_inline
def _face_shade(xb, a0, a1, a2, eye, light, ambient, shading):
    """Flat Lambert shade of triangle (a0, a1, a2), its normal turned to the camera, signed: + for
    the front face, - for the back."""
    ex, ey, ez = eye[0], eye[1], eye[2]
    e1x = xb[a1, 0] - xb[a0, 0]
    e1y = xb[a1, 1] - xb[a0, 1]
    e1z = xb[a1, 2] - xb[a0, 2]
    e2x = xb[a2, 0] - xb[a0, 0]
    e2y = xb[a2, 1] - xb[a0, 1]
    e2z = xb[a2, 2] - xb[a0, 2]
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    facing = nx * (ex - xb[a0, 0]) + ny * (ey - xb[a0, 1]) + nz * (ez - xb[a0, 2])
    side = 1.0 if facing > 0.0 else -1.0
    lam = 0.0
    if nn > 0.0:
        lam = max(0.0, side * (nx * light[0] + ny * light[1] + nz * light[2]) / nn)
    sh = (ambient + (1.0 - ambient) * lam) if shading else 1.0
    return side * sh


@njit_inline
def _draw_triangles(xb, tri, vis, px, py, iz, inv_near, zbuf, label, tshade, want_rgb, eye, light,
                    ambient, shading):
    """3. Rasterise one cloth's visible triangles into the z-buffer (edge functions, perspective-
    correct depth); ``tshade`` gets each triangle's signed shade (:func:`_face_shade`)."""
    h, w = zbuf.shape
    for t in range(tri.shape[0]):
        tshade[t] = 1.0
        if not vis[t]:
            continue
        a0, a1, a2 = tri[t, 0], tri[t, 1], tri[t, 2]
        z0, z1, z2 = iz[a0], iz[a1], iz[a2]
        if z0 <= 0.0 or z1 <= 0.0 or z2 <= 0.0:
            continue
        if z0 > inv_near and z1 > inv_near and z2 > inv_near:
            continue  # wholly closer than near
        area = _edge(px, py, a0, a1, px[a2], py[a2])
        if area == 0.0:
            continue
        sg = 1.0 if area > 0.0 else -1.0
        xmin = min(px[a0], min(px[a1], px[a2]))
        xmax = max(px[a0], max(px[a1], px[a2]))
        ymin = min(py[a0], min(py[a1], py[a2]))
        ymax = max(py[a0], max(py[a1], py[a2]))
        j0 = max(0, int(math.ceil(xmin - 0.5)))
        j1 = min(w - 1, int(math.floor(xmax - 0.5)))
        i0 = max(0, int(math.ceil(ymin - 0.5)))
        i1 = min(h - 1, int(math.floor(ymax - 0.5)))
        if want_rgb:
            tshade[t] = _face_shade(xb, a0, a1, a2, eye, light, ambient, shading)
        for i in range(i0, i1 + 1):
            yy = i + 0.5
            for j in range(j0, j1 + 1):
                xx = j + 0.5
                w0 = sg * _edge(px, py, a1, a2, xx, yy)
                w1 = sg * _edge(px, py, a2, a0, xx, yy)
                w2 = sg * _edge(px, py, a0, a1, xx, yy)
                if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                    s = w0 + w1 + w2
                    if s > 0.0:
                        inv = (w0 * z0 + w1 * z1 + w2 * z2) / s
                        if inv <= inv_near and inv > zbuf[i, j]:
                            zbuf[i, j] = inv
                            label[i, j] = t


@njit_inline
def _shade(zbuf, label, tshade, rays, eye, scx, scy, scz, r, near, far, dch, want_rgb, shading, palette,
           light, ambient, outb):
    """4. Shade the winner of each pixel and quantise its depth into ``outb`` (H, W, C)."""
    h, w = zbuf.shape
    ex, ey, ez = eye[0], eye[1], eye[2]
    scale = 255.0 / (far - near)
    for i in range(h):
        for j in range(w):
            inv = zbuf[i, j]
            if dch >= 0:
                q = 255.0
                if inv > 0.0:
                    q = min(255.0, max(0.0, (1.0 / inv - near) * scale))
                outb[i, j, dch] = np.uint8(int(q + 0.5))
            if want_rgb:
                lab = label[i, j]
                k = 0
                sh = 1.0
                if lab >= 0:
                    sh = tshade[lab]
                    k = 3 if sh > 0.0 else 4
                    sh = abs(sh)
                elif lab == _GROUND_ID:
                    k = 1
                elif lab == _SPHERE_ID:
                    k = 2
                    if shading:
                        z = 1.0 / inv
                        nx = (ex + z * rays[i, j, 0] - scx) / r
                        ny = (ey + z * rays[i, j, 1] - scy) / r
                        nz = (ez + z * rays[i, j, 2] - scz) / r
                        lam = max(0.0, nx * light[0] + ny * light[1] + nz * light[2])
                        sh = ambient + (1.0 - ambient) * lam
                for c in range(3):
                    outb[i, j, c] = np.uint8(int(min(255.0, palette[k, c] * sh) + 0.5))


@njit_parallel
def _render(x, tri, visible, centers, radii, rays, ground_inv, eye, basis, focal, near, far,
            use_ground, shading, palette, light, ambient, nchan, out):
    """Every cloth of the batch (a ``prange``): ground or sky, sphere, cloth, then shading."""
    nb, n = x.shape[0], x.shape[1]
    h, w = rays.shape[0], rays.shape[1]
    want_rgb = nchan >= 3
    dch = 0 if nchan == 1 else (3 if nchan == 4 else -1)
    for b in prange(nb):
        zbuf = np.empty((h, w))
        label = np.empty((h, w), dtype=np.int32)
        _clear(zbuf, label, ground_inv, use_ground)
        r = radii[b]
        scx, scy, scz = centers[b, 0], centers[b, 1], centers[b, 2]
        if r > 0.0:
            _draw_sphere(zbuf, label, rays, eye, basis, scx, scy, scz, r, near, focal)
        px = np.empty(n)
        py = np.empty(n)
        iz = np.empty(n)
        _project(x[b], eye, basis, focal, 0.5 * w, 0.5 * h, px, py, iz)
        tshade = np.empty(tri.shape[0])
        _draw_triangles(x[b], tri, visible[b], px, py, iz, 1.0 / near, zbuf, label, tshade, want_rgb, eye,
                        light, ambient, shading)
        _shade(zbuf, label, tshade, rays, eye, scx, scy, scz, r, near, far, dch, want_rgb, shading, palette,
               light, ambient, out[b])


# -- public entry points --------------------------------------------------------------------------
def render_batch(camera: Camera, x, tri, sphere_center, sphere_radius, mode: str = "depth", *,
                 visible=None, ground: bool = True, shading: bool = True, out=None) -> np.ndarray:
    """Images of ``B`` cloths (each with its own sphere), one compiled call.

    Args:
        camera: a :class:`Camera`.
        x: particle positions, real array (B, N, 3) (m); non-finite particles hide their triangles.
        tri: int array (T, 3) of particle indices in [0, N) (:func:`grid_triangles`).
        sphere_center: (B, 3) finite (m), or (3,) for every cloth.
        sphere_radius: (B,) finite >= 0 (m; 0 = no sphere), or a scalar for every cloth.
        mode: ``"depth"`` (C = 1), ``"rgb"`` (C = 3) or ``"rgbd"`` (C = 4).
        visible: None (all) or a bool array (B, T): triangles to draw (torn ones off).
        ground: draw the ground plane z = 0 (else sky/background).
        shading: Lambert shading in the colour channels (else flat colours).
        out: optional C-contiguous uint8 array (B, H, W, C) to write into.

    Returns:
        uint8 array (B, H, W, C), channel-last (see the module docstring for depth encoding).
    """
    if not isinstance(camera, Camera):
        raise check.ArgumentTypeError(f"camera must be a Camera, got {check.describe(camera)}")
    check.choice("mode", mode, tuple(MODES))
    x = check.array("x", x, expect="a real array of shape (B, N, 3)")
    if x.ndim != 3 or x.shape[2] != 3 or x.shape[0] < 1:
        raise ValueError(f"x must be a real array of shape (B, N, 3) with B >= 1, got shape {x.shape}")
    nb, n = x.shape[0], x.shape[1]
    tri_a = check._numeric("tri", tri, "an int array of shape (T, 3)")  # noqa: SLF001
    if tri_a.dtype.kind not in "iu":
        raise check.ArgumentTypeError(f"tri must be an int array of shape (T, 3), got dtype {tri_a.dtype}")
    if tri_a.ndim != 2 or tri_a.shape[1] != 3:
        raise ValueError(f"tri must be an int array of shape (T, 3), got shape {tri_a.shape}")
    if tri_a.size and (tri_a.min() < 0 or tri_a.max() >= n):
        raise ValueError(f"tri must hold particle indices in [0, {n - 1}] (x has N = {n}), got values in "
                         f"[{tri_a.min()}, {tri_a.max()}]")
    centers = check.array("sphere_center", sphere_center, finite=True,
                          expect=f"a finite real array of shape ({nb}, 3) or (3,)")
    if centers.shape == (3,):
        centers = np.broadcast_to(centers, (nb, 3))
    if centers.shape != (nb, 3):
        raise ValueError(f"sphere_center must be a finite real array of shape ({nb}, 3) or (3,), "
                         f"got shape {centers.shape}")
    radii = check.array("sphere_radius", sphere_radius, finite=True,
                        expect=f"a finite real array >= 0 of shape ({nb},) or a scalar")
    if radii.ndim == 0:
        radii = np.broadcast_to(radii, (nb,))
    if radii.shape != (nb,) or np.any(radii < 0):
        raise ValueError(f"sphere_radius must be a finite real array >= 0 of shape ({nb},) or a scalar, "
                         f"got {check.describe(sphere_radius)}")
    if visible is None:
        vis = np.ones((nb, tri_a.shape[0]), dtype=np.bool_)
    else:
        vis = check.bool_array("visible", visible, (nb, tri_a.shape[0]))
    ground = check.boolean("ground", ground)
    shading = check.boolean("shading", shading)
    c = MODES[mode]
    shape = (nb, camera.height, camera.width, c)
    if out is None:
        out = np.empty(shape, dtype=np.uint8)
    elif (not isinstance(out, np.ndarray) or out.dtype != np.uint8 or out.shape != shape
          or not out.flags.c_contiguous):
        raise ValueError(f"out must be None or a C-contiguous uint8 array of shape {shape}, "
                         f"got {check.describe(out)}")
    rays, ground_inv, eye, basis = _arrays(camera)
    _render(np.ascontiguousarray(x), np.ascontiguousarray(tri_a, dtype=np.int64), np.ascontiguousarray(vis),
            np.ascontiguousarray(centers, dtype=np.float64), np.ascontiguousarray(radii, dtype=np.float64),
            rays, ground_inv, eye, basis, camera.focal, camera.near, camera.far,
            ground, shading, _PALETTE, _LIGHT, AMBIENT, c, out)
    return out


def render_image(camera: Camera, x, tri, sphere_center, sphere_radius, mode: str = "depth",
                 **kwargs) -> np.ndarray:
    """One cloth: ``x`` (N, 3), sphere (3,) and a scalar radius → (H, W, C) uint8
    (:func:`render_batch` with B = 1; ``visible`` then has shape (T,))."""
    x = check.array("x", x, expect="a real array of shape (N, 3)")
    if x.ndim != 2:
        raise ValueError(f"x must be a real array of shape (N, 3), got shape {x.shape}")
    if kwargs.get("visible") is not None:
        kwargs["visible"] = np.asarray(kwargs["visible"])[None]
    return render_batch(camera, x[None], tri, np.asarray(sphere_center)[None],
                        np.asarray(sphere_radius, dtype=np.float64).reshape(1), mode, **kwargs)[0]
