"""The rendering conventions, pinned down on hand-checked cases.

Every test runs on both renderers (the ``render`` fixture): the reference renderer defines
the conventions and the fast one must obey them too.
"""

import math

import numpy as np
import pytest

import rasterizer as rz
from conftest import screen_camera, screen_scene, window_to_world
from rasterizer.conventions import SAMPLE_PATTERNS
from rasterizer.limits import SAMPLE_COUNTS


def coverage(render, triangles, width, height, **kw):
    """Per-pixel count of how many of the triangles cover each pixel centre, each
    rendered on its own so double coverage is visible."""
    total = np.zeros((height, width), int)
    for tri in triangles:
        frame = render(screen_scene([tri], width, height, **kw), width, height)
        total += frame.object_id >= 0
    return total


# ----------------------------------------------------------------------------- fill rule

def test_single_triangle_hand_checked_grid(render):
    # Right triangle (0,0)-(4,0)-(0,4): centre (j+.5, i+.5) is inside iff j + i + 1 < 4,
    # and the centres exactly on the hypotenuse (j + i + 1 == 4) belong to it only if
    # that edge is top or left -- it is neither (bottom-right), so they are out.
    got = coverage(render, [[(0, 0), (4, 0), (0, 4)]], 5, 5)
    expect = np.array([[1, 1, 1, 0, 0],
                       [1, 1, 0, 0, 0],
                       [1, 0, 0, 0, 0],
                       [0, 0, 0, 0, 0],
                       [0, 0, 0, 0, 0]])
    np.testing.assert_array_equal(got, expect)


def test_both_windings_draw_and_back_culling(render):
    ccw = [(0, 0), (0, 4), (4, 0)]          # counter-clockwise on screen: front-facing
    cw = [(0, 0), (4, 0), (0, 4)]
    for tri in (ccw, cw):
        assert coverage(render, [tri], 5, 5).sum() == 6
    assert coverage(render, [ccw], 5, 5, cull="back").sum() == 6
    assert coverage(render, [cw], 5, 5, cull="back").sum() == 0


def test_vertical_shared_edge_through_centres_goes_to_the_right_triangle(render):
    # The edge x = 2.5 passes through the centres of column 2; it is the left edge of the
    # right triangle, so the right triangle owns that column.
    left = [(0, 0), (2.5, 0), (2.5, 4)]
    right = [(2.5, 0), (5, 4), (2.5, 4)]
    cov_l = coverage(render, [left], 6, 4)
    cov_r = coverage(render, [right], 6, 4)
    assert not np.any(cov_l[:, 2]), "left triangle must not own centres on its right edge"
    assert np.all(cov_r[:, 2] == 1)
    assert not np.any(cov_l & cov_r)


def test_horizontal_shared_edge_through_centres_goes_to_the_lower_triangle(render):
    # The edge y = 1.5 passes through the centres of row 1: top edge of the lower triangle.
    upper = [(0, 0), (4, 0), (0, 1.5)]
    upper2 = [(4, 0), (4, 1.5), (0, 1.5)]
    lower = [(0, 1.5), (4, 1.5), (0, 4)]
    cov_up = coverage(render, [upper, upper2], 4, 4)
    cov_low = coverage(render, [lower], 4, 4)
    assert np.all(cov_low[1] == 1) and not np.any(cov_up[1])
    np.testing.assert_array_equal(cov_up[0], [1, 1, 1, 1])


def test_square_split_along_diagonal_through_centres_covers_each_pixel_once(render):
    # The diagonal from (0,0) to (8,8) passes through every centre (j+.5, j+.5).
    quad = [[(0, 0), (8, 0), (8, 8)], [(0, 0), (8, 8), (0, 8)]]
    np.testing.assert_array_equal(coverage(render, quad, 8, 8), np.ones((8, 8), int))


def test_tiled_rectangle_with_random_interior_vertices_covers_each_centre_once(render):
    rng = np.random.default_rng(7)
    n = 4                                     # 4x4 cells of 3 px on a 12x12 rectangle
    grid = np.stack(np.meshgrid(np.arange(n + 1) * 3.0, np.arange(n + 1) * 3.0), -1)
    grid[1:-1, 1:-1] += rng.uniform(-1.2, 1.2, grid[1:-1, 1:-1].shape)
    # a few vertices exactly on pixel centres or on the 1/256 grid
    grid[1, 1], grid[2, 3] = (3.5, 3.5), (9.5, 6.0)
    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = grid[i, j], grid[i, j + 1], grid[i + 1, j + 1], grid[i + 1, j]
            tris += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    cov = coverage(render, tris, 14, 14)
    np.testing.assert_array_equal(cov[:12, :12], np.ones((12, 12), int))
    assert cov[12:].sum() == 0 and cov[:, 12:].sum() == 0


# ----------------------------------------------------------------------------- multisampling

def msaa(render, triangles, width, height, samples, **kw):
    """Colour (red channel) and coverage of unlit white triangles on black."""
    frame = render(screen_scene(triangles, width, height, **kw), width, height,
                   outputs=("object_id", "coverage"), samples=samples)
    return frame.color[:, :, 0].astype(int), frame.coverage, frame


@pytest.mark.parametrize("samples", SAMPLE_COUNTS[1:])
def test_an_edge_through_a_pixel_covers_the_samples_on_its_side(render, samples):
    # The right edge x = 2.5 + 3/16 of a big triangle: in column 2 exactly the samples with
    # dx < 3/16 are inside (a right edge: a sample on it is outside); the resolved colour
    # is that share of white, columns 0-1 are white, 3+ black. The ids are those of the
    # centre (inside), identical to one sample per pixel.
    x_edge = 2.5 + 3 / 16
    tri = [[(-20, -20), (x_edge, -20), (x_edge, 40)]]
    red, cov, frame = msaa(render, tri, 8, 8, samples)
    k = sum(1 for dx, _ in SAMPLE_PATTERNS[samples] if dx < 3)
    assert 0 < k < samples
    np.testing.assert_array_equal(cov[:, 2], np.full(8, k / samples, np.float32))
    np.testing.assert_array_equal(red[:, 2], np.full(8, math.floor(255 * k / samples + 0.5)))
    assert (red[:, :2] == 255).all() and (cov[:, :2] == 1).all()
    assert (red[:, 3:] == 0).all() and (cov[:, 3:] == 0).all()
    one = render(screen_scene(tri, 8, 8), 8, 8, outputs=("object_id",))
    np.testing.assert_array_equal(frame.object_id, one.object_id)


@pytest.mark.parametrize("samples", SAMPLE_COUNTS[1:])
def test_a_horizontal_top_edge_owns_the_samples_on_it(render, samples):
    # The top edge y = 3.5 + dy/16 through a sample row: samples exactly on it are inside
    # (top-left rule per sample), those above it outside.
    dy = SAMPLE_PATTERNS[samples][0][1]
    y_edge = 3.5 + dy / 16
    tri = [[(-20, y_edge), (40, y_edge), (-20, 40)]]
    _, cov, _ = msaa(render, tri, 8, 8, samples)
    k = sum(1 for _, sy in SAMPLE_PATTERNS[samples] if sy >= dy)
    np.testing.assert_array_equal(cov[3, :4], np.full(4, k / samples, np.float32))


@pytest.mark.parametrize("samples", SAMPLE_COUNTS)
def test_two_triangles_sharing_an_edge_cover_every_sample_once(render, samples):
    # Per sample, exactly one of two triangles sharing a diagonal covers it: their
    # coverages add up to the pair's, which is 1 inside the quad (no gap, no overlap).
    a, b, c, d = (1.25, 1.0), (13.0, 1.5), (12.5, 14.0), (0.5, 12.75)
    _, one, _ = msaa(render, [[a, b, c]], 16, 16, samples)
    _, two, _ = msaa(render, [[a, c, d]], 16, 16, samples)
    red, both, _ = msaa(render, [[a, b, c], [a, c, d]], 16, 16, samples)
    np.testing.assert_array_equal(one + two, both)
    assert (both[3:12, 3:12] == 1).all() and (red[3:12, 3:12] == 255).all()
    assert samples == 1 or ((one > 0) & (one < 1)).sum() > 0   # the diagonal splits pixels


@pytest.mark.parametrize("samples", SAMPLE_COUNTS[1:])
def test_full_coverage_by_one_flat_triangle_resolves_to_the_one_sample_image(render,
                                                                              samples):
    scene = screen_scene([[(-30, -30), (60, -20), (-20, 70)]], 12, 10, shading="flat")
    scene.lights = [rz.PointLight((0.3, 0.5, 1.0), (0.9, 0.7, 0.5))]
    many = render(scene, 12, 10, samples=samples)
    assert many == render(scene, 12, 10)


def test_a_piece_missing_the_centre_is_shaded_at_the_mean_of_its_samples(render):
    # A sliver from x = 1.55 to 1.78 (snapped: 397/256 to 456/256) covers, in pixel column
    # 1 at 16x, the samples with dx in {1, 2, 3, 4}/16 but not the centre (x = 1.5). Its
    # unlit vertex colours ramp from 0 at its left edge to 1 at its right, so shaded at
    # the mean of its samples (x = 1.5 + 2.5/16) it is 0.4576 there and the pixel
    # resolves to round(255 * 4/16 * 0.4576) = 29; shaded at the centre (outside the
    # sliver) the ramp would extrapolate below 0, clamp, and give 0.
    xs, ys = (1.55, 1.78, 1.78, 1.55), (-5, -5, 20, 20)
    mesh = rz.Mesh(window_to_world(list(zip(xs, ys)), 4, 4), [[0, 1, 2], [0, 2, 3]],
                   vertex_colors=np.array([[0, 0, 0], [255] * 3, [255] * 3, [0, 0, 0]],
                                          np.uint8))
    scene = rz.Scene(screen_camera(4, 4), objects=[rz.Object(mesh, rz.Material(diffuse=1.0),
                                                             shading="unlit")])
    frame = render(scene, 4, 4, outputs=("object_id", "coverage"), samples=16)
    assert (frame.object_id == -1).all()                # no centre covered
    np.testing.assert_array_equal(frame.coverage[:, 1], np.full(4, 0.25, np.float32))
    np.testing.assert_array_equal(frame.color[:, 1], np.full((4, 3), 29))
    assert (frame.color[:, [0, 2, 3]] == 0).all()


# ----------------------------------------------------------------------------- depth

def quad_object(z, half=1.0, name=None, **kw):
    v = [(-half, -half, z), (half, -half, z), (half, half, z), (-half, half, z)]
    return rz.Object(rz.Mesh(v, [[0, 1, 2], [0, 2, 3]]), rz.Material(diffuse=1.0),
                     shading="unlit", name=name, **kw)


def test_nearer_surface_wins_in_either_order(render):
    cam = screen_camera(8, 8)
    for order in ([-2.0, -1.5], [-1.5, -2.0]):
        scene = rz.Scene(cam, objects=[quad_object(z, half=4) for z in order])
        frame = render(scene, 8, 8)
        near_index = order.index(-1.5)
        assert np.all(frame.object_id == near_index)
        np.testing.assert_allclose(frame.depth, 1.5, rtol=1e-6)


def test_exact_depth_tie_goes_to_the_earlier_object_and_face(render):
    cam = screen_camera(8, 8)
    frame = render(rz.Scene(cam, objects=[quad_object(-2.0, 3), quad_object(-2.0, 3)]), 8, 8)
    assert np.all(frame.object_id == 0)
    # the same face twice in one mesh: the first one wins
    v = [(-3, -3, -2), (3, -3, -2), (3, 3, -2), (-3, 3, -2)]
    obj = rz.Object(rz.Mesh(v, [[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3]]), shading="unlit")
    frame = render(rz.Scene(cam, objects=[obj]), 8, 8)
    assert set(np.unique(frame.face_id)) == {0, 1}


def test_depth_is_distance_along_the_view_axis(render):
    cam = rz.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=60)
    frame = render(rz.Scene(cam, objects=[quad_object(0.0, half=10)]), 16, 16)
    np.testing.assert_allclose(frame.depth, 3.0, rtol=1e-6)   # not the Euclidean distance


# ----------------------------------------------------------------------------- clipping

def test_camera_inside_a_box_sees_walls_everywhere(render):
    import trimesh
    box = rz.Object(trimesh.creation.box(extents=(4, 4, 4)), rz.Material(diffuse=1.0),
                    shading="unlit")
    cam = rz.Camera.look_at((0.3, 0.2, 0.5), (1, 0.5, -1), fov_y_deg=100, near=0.05, far=20)
    frame = render(rz.Scene(cam, objects=[box]), 48, 32)
    assert np.all(frame.object_id == 0)
    assert frame.depth.min() > 0.05 and frame.depth.max() < 2 * math.sqrt(3) * 2


def test_ground_plane_from_behind_the_camera_to_beyond_the_far_plane(render):
    # Camera at height h looking along -Z over the plane y = 0, which runs from 50 units
    # behind the camera to 10^4 ahead (far = 100 clips it). Row i (centre y = i + .5)
    # below the horizon sees the plane at view depth d = h / (t * (2(i+.5)/H - 1)),
    # t = tan(fov/2); rows above the horizon and rows with d > far see nothing.
    h, W, H, far = 1.0, 40, 60, 100.0
    plane = rz.Object(rz.Mesh([(-1e4, 0, 50), (1e4, 0, 50), (1e4, 0, -1e4), (-1e4, 0, -1e4)],
                              [[0, 1, 2], [0, 2, 3]]), rz.Material(diffuse=1.0), shading="unlit")
    cam = rz.Camera.look_at((0, h, 0), (0, h, -1), fov_y_deg=90, near=0.1, far=far)
    frame = render(rz.Scene(cam, objects=[plane]), W, H)
    t = 1.0  # tan(45 deg)
    for i in range(H):
        slope = t * (2 * (i + 0.5) / H - 1)
        if slope <= 0:
            assert np.all(frame.object_id[i] == -1), f"row {i} is above the horizon"
            continue
        d = h / slope
        if d < far * 0.98:
            assert np.all(frame.object_id[i] == 0), f"row {i} should see the plane"
            # snapping vertices to 1/256 px shifts the plane's image by up to ~1/256 px,
            # and near the horizon depth changes by (d/h) * d * 2t/H per pixel
            rtol = max(1e-5, 2 * (d / h) * 2 * t / H / 256)
            np.testing.assert_allclose(frame.depth[i], d, rtol=rtol, err_msg=f"row {i}")
        elif d > far * 1.02:
            assert np.all(frame.object_id[i] == -1), f"row {i} lies beyond the far plane"


def test_vertices_a_million_pixels_off_screen(render):
    # A huge triangle whose vertices are ~10^6 px outside the image covers all of it;
    # a sliver with two vertices far off-screen covers exactly the hand-checked pixels.
    W = H = 16
    big = [(-1e6, -1e6), (1e6, -1e6), (0, 1e6)]
    assert coverage(render, [big], W, H).sum() == W * H
    sliver = [(-1e6, 4.0), (1e6, 4.0), (1e6, 6.0)]      # between y = 4 and a line to y=6
    cov = coverage(render, [sliver], W, H)
    # near x = 0 the lower edge is at y = 4 + 2*(x + 1e6)/2e6 ~ 5.0 -> rows 4 only
    assert np.all(cov[4] == 1) and cov[:4].sum() == 0 and cov[6:].sum() == 0


def test_triangle_behind_the_camera_draws_nothing(render):
    cam = rz.Camera.look_at((0, 0, 0), (0, 0, -1))
    obj = rz.Object(rz.Mesh([(-1, -1, 2), (1, -1, 2), (0, 1, 2)], [[0, 1, 2]]), shading="unlit")
    frame = render(rz.Scene(cam, objects=[obj]), 16, 16)
    assert np.all(frame.object_id == -1)


# ----------------------------------------------------------------------------- perspective

def test_texture_coordinates_are_perspective_correct_at_a_grazing_angle(render):
    # A 20 x 200 plane y = 0 seen from height 1 at a grazing angle, u = x/20 + 0.5 and
    # v = -z/200; a ramp texture maps (u, v) to (red, green) linearly, unlit. At sampled
    # pixels the colour must equal the analytic (u, v) of the ray-plane hit.
    size = 256
    ramp = (np.arange(size) + 0.5) / size
    tex = np.zeros((size, size, 3))
    tex[:, :, 0] = ramp[None, :]
    tex[:, :, 1] = ramp[::-1, None]
    verts = [(-10, 0, 0), (10, 0, 0), (10, 0, -200), (-10, 0, -200)]
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    # bilinear (level 0): the coarse mip levels of a ramp wrap around at its edges
    plane = rz.Object(rz.Mesh(verts, [[0, 1, 2], [0, 2, 3]], uv=uv),
                      rz.Material(diffuse=1.0, texture=tex, filter="bilinear"), shading="unlit")
    W, H = 64, 64
    cam = rz.Camera.look_at((0, 1, 0), (0, 0.6, -10), fov_y_deg=60, near=0.05, far=500)
    frame = render(rz.Scene(cam, objects=[plane]), W, H)
    inv_vp = np.linalg.inv(cam.view_projection(W, H))
    checked = 0
    for i in range(0, H, 5):
        for j in range(0, W, 7):
            if frame.object_id[i, j] != 0:
                continue
            ndc = np.array([2 * (j + 0.5) / W - 1, 1 - 2 * (i + 0.5) / H, 0.0, 1.0])
            p = inv_vp @ ndc
            direction = p[:3] / p[3] - cam.eye
            hit = cam.eye + direction * (-cam.eye[1] / direction[1])
            u, v = hit[0] / 20 + 0.5, -hit[2] / 200
            if not (0.01 < u < 0.99 and 0.01 < v < 0.99):
                continue
            got = frame.color[i, j, :2].astype(float)
            np.testing.assert_allclose(got, [255 * u, 255 * v], atol=1.01,
                                       err_msg=f"pixel {(i, j)}")
            checked += 1
    assert checked >= 30
