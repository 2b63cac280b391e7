"""The headless camera (cloth_env.envs.camera): analytic depths, occlusion, faces, determinism,
batch = single renders, argument checks."""

import numpy as np
import pytest

from cloth_env.envs.camera import (BACK, FRONT, SKY, Camera, decode_depth, grid_triangles, render_batch,
                                   render_image, triangle_springs)

ROWS = COLS = 9
TRI = grid_triangles(ROWS, COLS)
NO_TRI = np.zeros((0, 3), dtype=np.int64)
NO_CLOTH = np.zeros((0, 3))
FAR_AWAY = np.array([0.0, -50.0, 0.0])  # a sphere centre nowhere near the view


def flat_cloth(size=0.5, y=0.0, mirror=False):
    """ClothDrag's layout: particle (r, c) at (c h, y, size - r h), in the x–z plane (front = +y)."""
    h = size / (COLS - 1)
    r, c = np.divmod(np.arange(ROWS * COLS), COLS)
    x = np.stack([c * h, np.full(r.shape, y), size - r * h], 1)
    if mirror:  # reflected about x = size/2: the same square, the other face towards +y
        x[:, 0] = size - x[:, 0]
    return x


def plane_hits(cam, y0=0.0):
    """Camera depth of each pixel's ray on the plane y = y0, and the hit points."""
    rays = cam.rays()
    t = (y0 - cam.eye[1]) / rays[..., 1]
    return t, np.asarray(cam.eye) + t[..., None] * rays


def inside_square(p, size=0.5, margin=1e-6):
    return ((p[..., 0] > margin) & (p[..., 0] < size - margin)
            & (p[..., 2] > margin) & (p[..., 2] < size - margin))


def close_in_steps(img, expected_m, cam):
    """Every pixel within one quantisation step of the analytic depth."""
    diff = np.abs(img.astype(int) - cam.quantise(expected_m).astype(int))
    return int(diff.max()) <= 1


@pytest.mark.parametrize("eye", [(0.25, 1.0, 0.25), (0.6, 0.9, 0.55)], ids=["frontal", "oblique"])
def test_flat_cloth_gives_analytic_depth_and_no_cracks(eye):
    cam = Camera(eye=eye, target=(0.25, 0.0, 0.25), width=48, height=40, near=0.5, far=2.0, fov_y=50.0)
    img = render_batch(cam, flat_cloth()[None], TRI, FAR_AWAY, 0.1, "depth", ground=False)[0, ..., 0]
    t, p = plane_hits(cam)
    inside = inside_square(p)
    assert inside.sum() > 300  # the cloth fills a good part of the view
    # Every pixel whose centre ray hits the square shows the cloth (no cracks between triangles)
    # at its analytic depth; every other pixel is background.
    assert close_in_steps(img[inside], t[inside], cam)
    outside = ~inside_square(p, margin=-1e-6)
    assert np.all(img[outside] == 255)
    if eye[0] == 0.25:  # facing the camera at 1 m: one depth for the whole cloth, (1 - 0.5)/1.5·255 = 85
        assert np.all(img[inside] == 85)


def test_sphere_alone_analytic_depth_and_misses():
    center, r = np.array([0.3, 0.2, 0.4]), 0.15
    eye = (0.3, 1.4, 0.7)
    cam = Camera(eye=eye, target=tuple(center), width=33, height=33, fov_y=30.0, near=0.3, far=2.5)
    depth = render_batch(cam, NO_CLOTH[None], NO_TRI, center, r, "depth", ground=False)[0, ..., 0]
    dist = np.linalg.norm(center - np.array(eye))
    # The centre pixel looks along the optical axis at the sphere's nearest point.
    assert abs(int(depth[16, 16]) - int(cam.quantise(dist - r))) <= 1
    # Analytic ray–sphere depth everywhere (camera z = ray parameter, rays have forward component 1).
    rays = cam.rays()
    o = np.asarray(eye) - center
    a, hb, c = (rays * rays).sum(-1), rays @ o, o @ o - r * r
    disc = hb * hb - a * c
    hit = disc > 1e-3 * a * r * r
    miss = disc < -1e-3 * a * r * r
    t = (-hb - np.sqrt(np.where(hit, disc, 0.0))) / a
    assert hit.sum() > 50 and miss.sum() > 50
    assert close_in_steps(depth[hit], t[hit], cam)
    assert np.all(depth[miss] == 255)
    rgb = render_batch(cam, NO_CLOTH[None], NO_TRI, center, r, "rgb", ground=False)[0]
    assert np.all(rgb[miss] == np.array(SKY, dtype=np.uint8))
    assert not np.any(np.all(rgb[hit] == np.array(SKY, dtype=np.uint8), axis=-1))


def test_cloth_behind_the_sphere_is_occluded_and_in_front_occludes_it():
    cam = Camera(eye=(0.25, 1.2, 0.25), target=(0.25, 0.0, 0.25), width=41, height=41, fov_y=40.0,
                 near=0.3, far=2.0)
    center, r = np.array([0.25, 0.5, 0.25]), 0.1  # between the camera and the cloth, on the axis
    cloth = flat_cloth()[None]
    d = render_batch(cam, cloth, TRI, center, r, "depth", ground=False)[0, ..., 0]
    t, p = plane_hits(cam)
    assert abs(int(d[20, 20]) - int(cam.quantise(1.2 - 0.5 - r))) <= 1  # the sphere's near point
    # Sphere pixels are nearer than the cloth; cloth pixels outside the silhouette keep their depth.
    cloth_q = cam.quantise(1.2)
    rays = cam.rays()
    o = np.asarray(cam.eye) - center
    disc = (rays @ o) ** 2 - (rays * rays).sum(-1) * (o @ o - r * r)
    behind = disc > 1e-3
    assert behind.sum() > 30 and np.all(d[behind] < cloth_q - 5)
    free = (disc < -1e-3) & inside_square(p)
    assert free.sum() > 100 and np.all(np.abs(d[free].astype(int) - int(cloth_q)) <= 1)
    # The same cloth in front of the sphere (y = 0.7) hides it where it covers it.
    front = render_batch(cam, flat_cloth(y=0.7)[None], TRI, center, r, "depth", ground=False)[0, ..., 0]
    _, p2 = plane_hits(cam, 0.7)
    covered = inside_square(p2)
    assert covered[20, 20] and np.all(np.abs(front[covered].astype(int) - int(cam.quantise(0.5))) <= 1)


def test_front_and_back_faces_differ_when_the_cloth_is_flipped():
    cam = Camera(eye=(0.25, 1.0, 0.25), target=(0.25, 0.0, 0.25), width=32, height=32, fov_y=40.0)
    both = np.stack([flat_cloth(), flat_cloth(mirror=True)])
    flat = render_batch(cam, both, TRI, FAR_AWAY, 0.1, "rgb", ground=False, shading=False)[:, 16, 16]
    assert np.array_equal(flat[0], np.array(FRONT, dtype=np.uint8))  # the +y face is the front
    assert np.array_equal(flat[1], np.array(BACK, dtype=np.uint8))
    lit = render_batch(cam, both, TRI, FAR_AWAY, 0.1, "rgb", ground=False)[:, 16, 16].astype(int)
    assert lit[0, 2] > lit[0, 0] and lit[1, 0] > lit[1, 2]  # blue vs orange, shaded
    depth = render_batch(cam, both, TRI, FAR_AWAY, 0.1, "depth", ground=False)
    assert np.array_equal(depth[0], depth[1])  # same geometry, same depth


def _scene(b, seed):
    rng = np.random.default_rng(seed)
    x = flat_cloth()[None] + 0.04 * rng.standard_normal((b, ROWS * COLS, 3))
    centers = np.array([0.11, 0.2, 0.12]) + 0.05 * rng.standard_normal((b, 3))
    radii = rng.uniform(0.08, 0.13, b)
    return x, centers, radii


@pytest.mark.parametrize("mode", ["depth", "rgb", "rgbd"])
def test_deterministic_and_batch_equals_single_renders(mode):
    cam = Camera()
    x, centers, radii = _scene(3, 1)
    batch = render_batch(cam, x, TRI, centers, radii, mode)
    assert batch.shape == (3, 64, 64, {"depth": 1, "rgb": 3, "rgbd": 4}[mode]) and batch.dtype == np.uint8
    again = render_batch(cam, x.copy(), TRI, centers.copy(), radii.copy(), mode, out=np.zeros_like(batch))
    assert again.tobytes() == batch.tobytes()
    for i in range(3):
        single = render_image(cam, x[i], TRI, centers[i], radii[i], mode)
        assert np.array_equal(single, batch[i])
    assert not np.array_equal(batch[0], batch[1])  # different cloths, different images
    if mode == "rgbd":  # the channels are the rgb and depth renders
        assert np.array_equal(batch[..., :3], render_batch(cam, x, TRI, centers, radii, "rgb"))
        assert np.array_equal(batch[..., 3:], render_batch(cam, x, TRI, centers, radii, "depth"))


def test_hidden_and_non_finite_triangles_are_skipped():
    cam = Camera()
    x, centers, radii = _scene(2, 2)
    without = render_batch(cam, x[:, :0], NO_TRI, centers, radii, "rgbd")
    hidden = render_batch(cam, x, TRI, centers, radii, "rgbd", visible=np.zeros((2, len(TRI)), bool))
    assert np.array_equal(hidden, without)
    bad = x.copy()
    bad[:, :] = np.nan
    assert np.array_equal(render_batch(cam, bad, TRI, centers, radii, "rgbd"), without)


def test_grid_winding_springs_and_depth_decoding():
    x = flat_cloth()
    p = x[TRI]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert TRI.shape == (2 * (ROWS - 1) * (COLS - 1), 3) and np.all(n[:, 1] > 0) and np.allclose(n[:, [0, 2]], 0)
    from cloth_env.sim.model import build_grid_cloth
    m = build_grid_cloth(ROWS, COLS)
    idx = triangle_springs(m.springs, TRI)
    ends = np.sort(m.springs[idx], axis=-1)
    edges = np.sort(np.stack([TRI[:, [0, 1]], TRI[:, [1, 2]], TRI[:, [2, 0]]], 1), axis=-1)
    assert np.array_equal(ends, edges)
    cam = Camera()
    q = cam.quantise([cam.near, 1.0, cam.far, np.inf])
    assert q.tolist()[0] == 0 and q.tolist()[2:] == [255, 255]
    assert abs(decode_depth(cam, q)[1] - 1.0) <= cam.depth_step / 2 and decode_depth(cam, q)[3] == np.inf


@pytest.mark.parametrize("kwargs, name, exc", [
    (dict(fov_y=0.0), "fov_y", ValueError), (dict(fov_y=175), "fov_y", ValueError),
    (dict(fov_y="wide"), "fov_y", TypeError), (dict(width=0), "width", ValueError),
    (dict(height=64.0), "height", TypeError), (dict(near=0.0), "near", ValueError),
    (dict(near=1.0, far=0.5), "far", ValueError), (dict(eye=(0.2, 0.02, 0.28)), "target", ValueError),
    (dict(up=(0.6, -0.98, -0.62)), "up", ValueError), (dict(eye=(0, 0)), "eye", ValueError),
    (dict(eye=(0, np.nan, 1)), "eye", ValueError), (dict(up=(0, 0, 0)), "up", ValueError),
])
def test_bad_camera_arguments(kwargs, name, exc):
    with pytest.raises(exc, match=name):
        Camera(**kwargs)


def test_bad_render_arguments():
    cam = Camera(width=16, height=16)
    x, centers, radii = _scene(2, 3)
    good = dict(camera=cam, x=x, tri=TRI, sphere_center=centers, sphere_radius=radii)
    cases = [
        (dict(camera="cam"), "camera", TypeError), (dict(mode="gray"), "mode", ValueError),
        (dict(x=x[0]), "x", ValueError), (dict(x="x"), "x", TypeError),
        (dict(tri=TRI.astype(float)), "tri", TypeError), (dict(tri=TRI[:, :2]), "tri", ValueError),
        (dict(tri=TRI + 1), "tri", ValueError), (dict(sphere_center=centers[:1]), "sphere_center", ValueError),
        (dict(sphere_center=np.full((2, 3), np.inf)), "sphere_center", ValueError),
        (dict(sphere_radius=-radii), "sphere_radius", ValueError),
        (dict(visible=np.ones((2, 3), bool)), "visible", ValueError),
        (dict(visible=np.ones((2, len(TRI)))), "visible", TypeError),
        (dict(ground=1), "ground", TypeError), (dict(out=np.zeros((2, 16, 16, 3), np.uint8)), "out", ValueError),
    ]
    for change, name, exc in cases:
        kw = {"mode": "depth", **good, **change}
        with pytest.raises(exc, match=name):
            render_batch(**kw)
