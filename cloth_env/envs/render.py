"""Software renderer for ClothDrag: pygame polygons, painter's algorithm, flat shading.

Chosen over matplotlib/OpenGL because it draws a 16 × 16 cloth in about a millisecond, needs no
display for ``rgb_array`` (plain surfaces; ``SDL_VIDEODRIVER=dummy`` for CI) and is already the
keyboard-play dependency. The cloth is drawn as quads whose four border springs are alive, so
tears show as holes; the front face is blue, the back face orange.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

_EYE = np.array([-0.6, 1.0, 0.7])
_LOOK_AT = np.array([0.25, 0.2, 0.2])
_LIGHT = np.array([0.4, 0.6, 1.0]) / np.linalg.norm([0.4, 0.6, 1.0])
_FRONT, _BACK = np.array([60, 110, 220]), np.array([230, 140, 60])
_SKY, _GROUND, _GRID = (235, 238, 242), (190, 196, 186), (165, 172, 160)


def _import_pygame():
    try:
        import pygame
    except ImportError as e:  # rendering is an optional extra
        raise ImportError("rendering needs pygame: pip install 'cloth-env[render]'") from e
    return pygame


class ClothRenderer:
    def __init__(self, model, cfg, mode: str = "rgb_array", size=(480, 360), fps: int = 20,
                 eye=_EYE, look_at=_LOOK_AT, title: str = "ClothDrag") -> None:
        self.pygame = pg = _import_pygame()
        self.mode, self.size, self.fps = mode, (int(size[0]), int(size[1])), fps
        self.model, self.cfg = model, cfg
        r, c = model.rows, model.cols
        rr, cc = np.meshgrid(np.arange(r - 1), np.arange(c - 1), indexing="ij")
        p0 = (rr * c + cc).ravel()
        self.quads = np.stack([p0, p0 + 1, p0 + c + 1, p0 + c], axis=1)
        index = {(int(a), int(b)): s for s, (a, b) in enumerate(model.springs)}
        edges = lambda q: [index[tuple(sorted((int(q[i]), int(q[(i + 1) % 4]))))] for i in range(4)]  # noqa: E731
        self.quad_springs = np.array([edges(q) for q in self.quads])
        # Camera basis (right, up, forward) and focal length in pixels.
        self.eye = np.asarray(eye, dtype=np.float64)
        f = np.asarray(look_at, dtype=np.float64) - self.eye
        f /= np.linalg.norm(f)
        right = np.cross(f, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        self.basis = np.stack([right, np.cross(right, f), f])
        self.focal = 1.9 * self.size[0] / 2
        # The camera is fixed: project the ground and its grid lines once.
        g = np.linspace(-0.5, 1.1, 9)
        lines = [((a, -0.5, 0.0), (a, 1.1, 0.0)) for a in g] + [((-0.5, a, 0.0), (1.1, a, 0.0)) for a in g]
        self.grid = self.project(np.array(lines, float))[0].tolist()
        ground = np.array([(-0.5, -0.5, 0), (1.1, -0.5, 0), (1.1, 1.1, 0), (-0.5, 1.1, 0)], float)
        self.ground = self.project(ground)[0].tolist()
        self.window = self.clock = None
        if mode == "human":
            pg.display.init()
            self.window = pg.display.set_mode(self.size)
            pg.display.set_caption(title)  # the env's id
            self.clock = pg.time.Clock()
        self.surface = pg.Surface(self.size)

    def project(self, p: np.ndarray):
        """World points (..., 3) → pixel coordinates (..., 2) and depth (...)."""
        q = (np.asarray(p, dtype=np.float64) - self.eye) @ self.basis.T
        depth = np.maximum(q[..., 2], 1e-3)
        w, h = self.size
        xy = np.stack([w / 2 + self.focal * q[..., 0] / depth, h / 2 - self.focal * q[..., 1] / depth], -1)
        return xy, depth

    def draw(self, x: np.ndarray, alive: np.ndarray):
        pg, s, cfg = self.pygame, self.surface, self.cfg
        s.fill(_SKY)
        pg.draw.polygon(s, _GROUND, self.ground)
        for pa, pb in self.grid:
            pg.draw.line(s, _GRID, pa, pb)

        pts, depth = self.project(x)
        keep = np.all(alive[self.quad_springs] > 0.5, axis=1) & np.all(np.isfinite(pts[self.quads]), axis=(1, 2))
        quads = self.quads[keep]
        corners = x[quads]
        n = np.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        facing = (n @ self.basis[2]) < 0  # normal towards the camera: front face
        shade = 0.35 + 0.65 * np.abs(n @ _LIGHT)
        colors = np.where(facing[:, None], _FRONT, _BACK) * shade[:, None]
        qdepth = depth[quads].mean(axis=1)

        center = np.asarray(cfg.sphere_center)
        (sc,), (sd,) = self.project(center[None])
        order = np.argsort(-qdepth, kind="stable")  # painter's algorithm: far to near
        n_behind = int(np.sum(qdepth > sd))  # quads farther than the sphere centre go first
        polys = pts[quads[order]].tolist()  # one conversion, not one per quad
        cols = colors[order].astype(int).tolist()
        for i, (poly, col) in enumerate(zip(polys, cols)):
            if i == n_behind:
                self._sphere(sc, sd)
            pg.draw.polygon(s, col, poly)
        if n_behind >= len(polys):
            self._sphere(sc, sd)
        for p, col in ((self.model.pinned[0], (40, 40, 40)), (self.model.handle, (220, 30, 30))):
            pg.draw.circle(s, col, pts[p].tolist(), 5)

        if self.mode == "human":
            self.window.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        # tobytes + frombuffer is ≈10× faster than surfarray.array3d's per-pixel copy.
        w, h = self.size
        return np.frombuffer(pg.image.tobytes(s, "RGB"), dtype=np.uint8).reshape(h, w, 3).copy()

    def _sphere(self, c, depth):
        pg, r = self.pygame, self.focal * self.cfg.sphere_radius / depth
        # Concentric discs towards the highlight fake a lit sphere.
        for k in range(8):
            t = k / 8
            col = (int(150 + 90 * t), int(50 + 60 * t), int(50 + 60 * t))
            off = np.array([-0.3, -0.35]) * r * t
            pg.draw.circle(self.surface, col, (c + off).tolist(), max(1.0, r * (1 - 0.85 * t)))

    def close(self) -> None:
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None
